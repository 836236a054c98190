"""Divisions as products (toolbox/sim/reciprocals.py): the RK4 step rebuilt with each division
by a constant, and each shared denominator, made a multiplication by one reciprocal."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox import make_controller
from fivebar_smc.toolbox.codegen.passes import lowered
from fivebar_smc.toolbox.codegen.reciprocals import divisions_as_products
from fivebar_smc.toolbox.sim.closed_loop import rk4_step
from fivebar_smc.toolbox.sim.experiment import scenario_loop
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytestmark = pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning")


def _count(fn: ca.Function, op: int) -> int:
    return sum(fn.instruction_id(k) == op for k in range(fn.n_instructions()))


def test_shared_denominators_become_one_reciprocal_each_with_the_same_special_values():
    x, y, z = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("z")
    fn = ca.Function("f", [x, y, z], [ca.vertcat(x / y, z / y, x / (y + z), x / 4.0)])
    out = divisions_as_products(fn)
    assert _count(out, ca.OP_DIV) == 1  # x / (y + z) divides once: left as it is
    assert _count(out, ca.OP_INV) == 1  # one 1 / y for x / y and z / y
    for args in [(2.0, 3.0, 5.0), (1.0, 0.0, -1.0), (1.0, -0.0, 1.0), (-1.0, np.inf, 2.0),
                 (1.0, np.nan, 1.0), (0.0, 0.0, 1.0)]:  # fmt: skip
        want, got = np.array(fn(*args)).ravel(), np.array(out(*args)).ravel()
        assert np.array_equal(np.isnan(want), np.isnan(got)), args
        ok = ~np.isnan(want)
        assert np.array_equal(np.signbit(want[ok]), np.signbit(got[ok])), args
        np.testing.assert_allclose(got[ok], want[ok], rtol=2.3e-16, atol=0)


def test_the_ifotsmc_step_keeps_its_numbers_with_a_third_of_its_divisions(functions):
    loop = scenario_loop(make_controller("ifotsmc"), BUILTIN["paper"], functions)
    raw = rk4_step(loop, 1e-3)
    step = lowered(raw).step  # what every backend runs
    divisions = lambda fn: _count(fn, ca.OP_DIV) + _count(fn, ca.OP_INV)  # noqa: E731
    assert divisions(raw) >= 80 and divisions(step) <= divisions(raw) / 2.5
    rng = np.random.default_rng(0)
    p = loop.parameter_values
    for _ in range(20):
        x0 = np.concatenate([[2.06, 0.68], rng.normal(0, 0.5, step.numel_in(0) - 2)])
        x0[:2] += rng.normal(0, 0.05, 2)
        ref = np.tile(np.concatenate([x0[:2] + rng.normal(0, 0.01, 2), rng.normal(0, 0.3, 4)]), 3)
        a = [np.array(v).ravel() for v in raw(x0, 0.0, p, ref)]
        b = [np.array(v).ravel() for v in step(x0, 0.0, p, ref)]
        for u, v in zip(a, b, strict=True):
            finite = np.isfinite(u)
            assert np.array_equal(finite, np.isfinite(v))
            np.testing.assert_allclose(v[finite], u[finite], rtol=1e-13, atol=1e-13)
