"""``accumulated``: a step repeated N times, as CasADi's ``mapaccum`` builds it (the same calls
in the same order, so the same bits, and the same derivatives) without the block one size up
that ``mapaccum`` builds and never calls."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.codegen.rollout import accumulated
from fivebar_smc.toolbox.errors import InputError


def _step() -> ca.Function:
    """A nonlinear step ``(x, t, p, r) -> (x_next, y)`` whose rounding depends on the order."""
    x, t, p, r = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("p", 2), ca.SX.sym("r", 3)
    x_next = ca.vertcat(x[0] + 1e-3 * (ca.sin(x[1]) * p[0] + r[0] - t),
                        x[1] + 1e-3 * (ca.exp(-x[0] ** 2) * p[1] + r[1] * r[2]))  # fmt: skip
    y = ca.vertcat(x[0] * x[1], ca.sqrt(1 + x[1] ** 2))
    return ca.Function("step", [x, t, p, r], [x_next, y], ["x", "t", "p", "r"], ["x_next", "y"])


def _inputs(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    return (rng.normal(size=2), 1e-3 * np.arange(n)[None, :], rng.normal(size=(2, n)),
            rng.normal(size=(3, n)))  # fmt: skip


@pytest.mark.parametrize("steps", [1, 2, 9, 10, 11, 100, 101, 1234, 10000])
def test_the_same_bits_as_casadi_s_mapaccum(steps):
    step = _step()
    ours, theirs = accumulated(step, steps, "roll"), step.mapaccum("roll", steps, [0], [0])
    args = _inputs(steps)
    for a, b in zip(ours(*args), theirs(*args), strict=True):
        assert a.shape == b.shape == (2, steps)
        assert np.array_equal(a.full(), b.full())


def test_the_same_derivatives_as_casadi_s_mapaccum():
    # A reverse sweep through every step, as the sensitivities take it.
    step, steps = _step(), 1234
    x0, t, p, r = _inputs(steps, seed=1)
    g = ca.MX.sym("g", 2)
    grads = []
    for roll in (accumulated(step, steps, "roll"), step.mapaccum("roll", steps, [0], [0])):
        xs, _ = roll(x0, ca.DM(t), ca.repmat(g, 1, steps), ca.DM(r))
        J = ca.sumsqr(xs[:, -1])
        grads.append(ca.Function("grad", [g], [J, ca.gradient(J, g)])(p[:, 0]))
    for a, b in zip(*grads, strict=True):
        assert np.array_equal(a.full(), b.full())


def test_no_block_beyond_the_horizon_is_built(monkeypatch):
    # The longest block has at most as many steps as the horizon: mapaccum(10000) built one
    # of 100,000 (0.46 of the 0.49 s its 10 s, 1 ms rollout took to build).
    sizes = []
    real = ca.Function

    def counting(name, *args, **kwargs):
        f = real(name, *args, **kwargs)
        sizes.append(f.size2_out(0))
        return f

    monkeypatch.setattr(ca, "Function", counting)
    accumulated(_step(), 10000, "roll")
    assert max(sizes) == 10000 and sizes.count(10000) == 2  # the block, and the whole


def test_a_horizon_of_no_step_is_refused():
    with pytest.raises(InputError, match="steps=0"):
        accumulated(_step(), 0, "roll")
