"""The code-generation layer on its own: a fixed step of a small ODE, no mechanism, no law.

`toolbox.codegen` knows CasADi functions ``(x, t, p, r) -> (x_next, y)`` and nothing about
robots; these tests build such a step by hand (a damped, driven pendulum with a division in
it) and check what every backend promises: the passes keep the numbers, the compiled C gives
the virtual machine's bits, the lanes equal the scalar run to rounding, and the validity rule
finds the first sample that is not finite.
"""

from __future__ import annotations

import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.codegen.graph_index import graph_key
from fivebar_smc.toolbox.codegen.lanes import compile_lanes, lane_isa
from fivebar_smc.toolbox.codegen.passes import lowered
from fivebar_smc.toolbox.codegen.rollout import (
    FixedStep,
    Validity,
    VMRollout,
    compile_rollout,
    fixed_step_rollout,
)
from fivebar_smc.toolbox.codegen.toolchain import c_compiler
from fivebar_smc.toolbox.errors import InputError

DT = 1e-2
STEPS = 500


def _pendulum(grow: bool = False) -> FixedStep:
    """RK4 of ``q'' = -(g / l) sin q - c q' / m + r`` with ``p = (g, l, c, m)``; ``r`` the drive at
    the step's start. With ``grow``, the state doubles each step (it overflows to inf)."""
    x, t, p, r = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("p", 4), ca.SX.sym("r", 1)

    def f(x):
        return ca.vertcat(x[1], -(p[0] / p[1]) * ca.sin(x[0]) - p[2] * x[1] / p[3] + r[0])

    k1 = f(x)
    k2 = f(x + DT / 2 * k1)
    k3 = f(x + DT / 2 * k2)
    k4 = f(x + DT * k3)
    x_next = 2 * x if grow else x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    y = ca.vertcat(ca.cos(x[0]) / p[1], x[1])
    step = ca.Function("toy_step", [x, t, p, r], [x_next, y], ["x", "t", "p", "r"], ["x_next", "y"])
    final = ca.Function("final_outputs", [t, x, p, r], [y], ["t", "x", "p", "r"], ["y"])
    return FixedStep(step, final, DT)


def _inputs(rng, runs: int = 1):
    x0 = rng.normal(0, 0.5, (2, runs))
    p = np.vstack([np.full(runs, 9.81), rng.uniform(0.5, 1.5, runs), rng.uniform(0, 0.3, runs),
                   rng.uniform(0.5, 2, runs)])  # fmt: skip
    ref = np.sin(np.arange(STEPS) * DT)[None, :]
    return x0, p, ref, np.zeros((1, 1))


def test_the_passes_keep_the_numbers_and_take_out_divisions():
    fixed = _pendulum()
    low = lowered(fixed.step)
    assert lowered(fixed.step) is low  # built once a process per step function

    def divisions(fn):
        return sum(
            fn.instruction_id(k) in (ca.OP_DIV, ca.OP_INV) for k in range(fn.n_instructions())
        )

    assert divisions(low.step) < divisions(fixed.step)
    rng = np.random.default_rng(1)
    for _ in range(10):
        args = (rng.normal(size=2), 0.0, [9.81, rng.uniform(0.5, 1.5), 0.2, 1.3], [0.4])
        for a, b in zip(fixed.step(*args), low.step(*args), strict=True):
            np.testing.assert_allclose(np.array(b), np.array(a), rtol=1e-14, atol=1e-15)
    # Pass 2: the parameter-only values (g / l, c / m ...) go to the prepare function.
    assert low.hoisted.n_hoisted >= 2


@pytest.mark.skipif(c_compiler() is None, reason="needs a C compiler")
def test_compiled_c_gives_the_virtual_machine_s_bits():
    fixed = _pendulum()
    times = fixed.times(STEPS)
    assert times[-1] == pytest.approx(STEPS * DT) and len(times) == STEPS + 1
    machine = fixed_step_rollout(fixed.step, fixed.final, times)
    compiled = compile_rollout(fixed.step, fixed.final, times)
    assert compiled is not None and compiled.n_hoisted >= 2
    x0, p, ref, ref_end = _inputs(np.random.default_rng(2))
    xs_vm, ys_vm = (v.full() for v in machine(x0, p, ref, ref_end))
    xs_c, ys_c = compiled(x0, p, ref, ref_end)
    assert np.array_equal(xs_c, xs_vm) and np.array_equal(ys_c, ys_vm)
    # Every 5th sample kept: the same samples.
    kept = compile_rollout(fixed.step, fixed.final, times, every=5)
    xs_k, _ = kept(x0, p, ref, ref_end)
    assert np.array_equal(xs_k, xs_vm[:, ::5])


def _refused(what: str):
    """A stand-in for a build step that fails the test if it is called."""

    def refuse(*args, **kwargs):
        raise AssertionError(f"{what} was generated again")

    return refuse


@pytest.mark.skipif(c_compiler() is None, reason="needs a C compiler")
def test_a_library_is_found_by_its_graphs_without_generating_its_c_again(monkeypatch, tmp_path):
    import shutil

    from fivebar_smc.toolbox.codegen import rollout
    from fivebar_smc.toolbox.storage.memo import clear_caches

    # A cache of its own: the test removes an entry that other tests' workers may be loading.
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    clear_caches()
    fixed = _pendulum()
    times = fixed.times(STEPS)
    first = compile_rollout(fixed.step, fixed.final, times)
    clear_caches()  # a new process: only the disk holds the library and its index
    with monkeypatch.context() as m:
        m.setattr(rollout, "_built_library", _refused("the graphs' C"))
        # The same graph built anew (another Function object): found by its serialisation.
        again = compile_rollout(_pendulum().step, _pendulum().final, times)
    assert again.library == first.library and again.n_hoisted == first.n_hoisted
    x0, p, ref, ref_end = _inputs(np.random.default_rng(3))
    assert all(np.array_equal(a, b) for a, b in
               zip(first(x0, p, ref, ref_end), again(x0, p, ref, ref_end), strict=True))  # fmt: skip
    # An index whose library left the cache builds the library again.
    shutil.rmtree(first.library.parent)
    clear_caches()
    rebuilt = compile_rollout(fixed.step, fixed.final, times)
    assert rebuilt.library.exists()
    # Another graph (the growing step) is another key.
    keys = {graph_key((f.step, f.final), "cc", ()) for f in (fixed, _pendulum(grow=True))}
    assert len(keys) == 2


@pytest.mark.skipif(lane_isa() is None, reason="needs vector lanes")
def test_lanes_are_found_by_their_graphs_without_generating_their_c_again(monkeypatch, tmp_path):
    from fivebar_smc.toolbox.codegen import lanes
    from fivebar_smc.toolbox.storage.memo import clear_caches

    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    fixed = _pendulum()
    times = fixed.times(STEPS)
    first = compile_lanes(fixed.step, fixed.final, times)
    clear_caches()
    with monkeypatch.context() as m:
        m.setattr(lanes, "lane_source", _refused("the lanes' C"))
        again = compile_lanes(_pendulum().step, _pendulum().final, times)
    assert again.library == first.library and again.n_hoisted == first.n_hoisted


@pytest.mark.skipif(c_compiler() is None, reason="needs a C compiler")
def test_the_validity_rule_finds_the_first_sample_that_is_not_finite():
    fixed = _pendulum(grow=True)
    times = fixed.times(1100)
    roll = compile_rollout(fixed.step, fixed.final, times)
    x0 = np.array([[1.0], [1.0]])
    p = np.array([[9.81], [1.0], [0.1], [1.0]])
    ref, ref_end = np.zeros((1, 1100)), np.zeros((1, 1))
    # No margin row checked: only finiteness (tolerance unused).
    xs, ys, first = roll.checked(x0, p, ref, ref_end, validity=Validity((1,), None, 0.0))
    expected = int(np.argmax(~np.isfinite(xs[0])))
    assert first == expected and 1000 < first < 1100  # 2**1024 overflows
    # The margin rule: the first row (cos(q) / l = cos(2^k) ...) below a tolerance.
    xs, ys, first = roll.checked(x0, p, ref, ref_end, validity=Validity((), 0, -0.5))
    assert first == int(np.argmax(~(ys[0] >= -0.5)))


@pytest.mark.skipif(c_compiler() is None, reason="needs a C compiler")
def test_a_batch_reduces_each_run_with_its_own_function_or_one_for_all():
    fixed = _pendulum()
    times = fixed.times(STEPS)
    x0s, ps, ref, ref_end = _inputs(np.random.default_rng(4), runs=3)
    runs = [(x0s[:, [k]], ps[:, [k]], ref, ref_end) for k in range(3)]
    for roll in (compile_rollout(fixed.step, fixed.final, times),
                 VMRollout(fixed_step_rollout(fixed.step, fixed.final, times))):  # fmt: skip
        whole = roll.batch(runs)
        # One per run: each sees its own run (the k-th adds k), on the threads or in the map.
        mine = roll.batch(runs, reduce=[lambda out, k=k: out[0][0, -1] + k for k in range(3)])
        assert mine == [whole[k][0][0, -1] + k for k in range(3)]
        assert roll.batch(runs, reduce=lambda out: out[0][0, -1]) == [w[0][0, -1] for w in whole]
        with pytest.raises(InputError, match=r"batch: 2 reductions for 3 runs"):
            roll.batch(runs, reduce=[len, len])


@pytest.mark.skipif(lane_isa() is None, reason="needs AVX2, libmvec and a C compiler")
def test_lanes_equal_the_scalar_runs_to_rounding():
    fixed = _pendulum()
    times = fixed.times(STEPS)
    lanes = compile_lanes(fixed.step, fixed.final, times)
    scalar = compile_rollout(fixed.step, fixed.final, times)
    assert lanes is not None
    x0s, ps, ref, ref_end = _inputs(np.random.default_rng(3), runs=11)  # not a lane multiple
    runs = [(x0s[:, [k]], ps[:, [k]], ref, ref_end) for k in range(11)]
    for (xs_l, ys_l), (xs_s, ys_s) in zip(lanes.batch(runs), scalar.batch(runs), strict=True):
        np.testing.assert_allclose(xs_l, xs_s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ys_l, ys_s, rtol=1e-12, atol=1e-12)


def test_the_layer_loads_nothing_about_robots():
    code = (
        "import sys\n"
        "import fivebar_smc.toolbox.codegen.lanes, fivebar_smc.toolbox.codegen.rollout\n"
        "ours = sorted(m for m in sys.modules if m.startswith('fivebar_smc.'))\n"
        "bad = [m for m in ours if not m.startswith(('fivebar_smc.toolbox.codegen', "
        "'fivebar_smc.toolbox.storage', 'fivebar_smc.toolbox.errors')) "
        "and m != 'fivebar_smc.toolbox']\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
