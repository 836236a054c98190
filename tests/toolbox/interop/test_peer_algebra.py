"""The peers' five-bar dynamics and network layer against ours and against the definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.controllers.ifotsmc import IFOTSMCParams
from fivebar_smc.toolbox.controllers.rbf import RBFNetwork
from fivebar_smc.toolbox.dynamics.parameters import FiveBarParameters
from fivebar_smc.toolbox.interop.peer_algebra import activations, dynamics_source, rbf_constants


def _compiled(coriolis: bool) -> dict:
    namespace = {"sqrt": math.sqrt}
    exec(dynamics_source(coriolis), namespace)
    return namespace


@pytest.mark.parametrize("coriolis", [True, False])
def test_prepared_dynamics_equal_ours(functions, coriolis):
    # Independent of the ports: plain Python floats against the CasADi M_a and C_a, at
    # random states near the workspace and parameters scaled by 0.8 to 1.2 (lengths too).
    f = _compiled(coriolis)
    rng = np.random.default_rng(7)
    base = FiveBarParameters().vector()
    theta0 = np.array(functions["ik"](np.array([0.066, 0.17]), base)).ravel()
    worst = 0.0
    for _ in range(20):
        p = base * rng.uniform(0.8, 1.2, base.size)
        theta = theta0 + rng.uniform(-0.1, 0.1, 2)
        w = rng.uniform(-3, 3, 2)
        h = f["prepare"](p)
        got = f["evaluate"](math.sin(theta[0]), math.cos(theta[0]), math.sin(theta[1]),
                            math.cos(theta[1]), w[0], w[1], h)  # fmt: skip
        M = np.array(functions["M_a"](theta, p)).ravel()
        want = [*M, *np.array(functions["C_a"](theta, w, p)).ravel()] if coriolis else list(M)
        assert len(got) == len(want)
        worst = max(worst, float(np.max(np.abs(np.subtract(got, want)) / np.abs(want).max())))
    assert worst <= 1e-13  # measured 9.9e-16 (relative to the largest entry)


def test_the_step_reads_the_parameters_only_through_prepared_values():
    # What hoisting promises: `evaluate` reads no parameter and calls no trigonometric
    # function (the caller gives the actuated angles' sines and cosines); `prepare` reads
    # the parameters alone.
    source = dynamics_source(True)
    prepare, evaluate = source.split("def evaluate")
    assert "p[" not in evaluate and "h[" not in prepare
    assert not any(f"{name}(" in source for name in ("sin", "cos", "atan2", "acos", "pow"))
    # Every parameter-only value is computed once: no line of `evaluate` is made of h alone.
    body = [line.split(" = ", 1)[1] for line in evaluate.splitlines()[1:] if " = " in line]
    assert all(any(v in expr for v in ("s11", "c11", "s21", "c21", "w1", "w2", "_g", "_x",
                                       "sin12", "cos12", "sin22", "cos22")) for expr in body)  # fmt: skip


@pytest.mark.parametrize("rbf", [RBFNetwork(), RBFNetwork(nodes=6, centre_span=2.0),
                                 RBFNetwork(nodes=3, centre_span=30.0, width=1.0)])  # fmt: skip
def test_network_layer_equals_its_definition(rbf):
    # Two exp a call (or one per node where the centres are wide) against
    # exp(-|z - c_j|^2 / (2 d^2)) node by node.
    params = IFOTSMCParams(rbf=rbf)
    constants = rbf_constants(params)
    assert constants[0] == rbf.shares_exponentials()
    rng = np.random.default_rng(2)
    for z in rng.uniform(-2, 2, (20, rbf.inputs)):
        got = activations(constants, float(z @ z), float(z.sum()), np.exp, np.clip)
        want = np.exp(-np.sum((z - rbf.centres()) ** 2, axis=1) / (2 * rbf.width**2))
        assert np.allclose(got, want, rtol=1e-12, atol=1e-300)


def test_the_default_law_shares_the_exponentials():
    assert rbf_constants(make_controller("ifotsmc").params)[0]
