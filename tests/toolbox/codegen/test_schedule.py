"""The compiled step's statements reordered to keep fewer values live (toolbox/sim/schedule.py):
the same operations, so the same bits, in an order with fewer values held at once."""

from __future__ import annotations

import tempfile

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox import make_controller
from fivebar_smc.toolbox.codegen.rollout import VMRollout, compile_rollout, sample_times
from fivebar_smc.toolbox.codegen.schedule import _order, _parse, function_body, scheduled_source
from fivebar_smc.toolbox.sim.closed_loop import fixed_step_rollout, rk4_step
from fivebar_smc.toolbox.sim.experiment import scenario_loop
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytestmark = pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning")


def _generated(*functions: ca.Function) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("generated.c", {"with_header": False})
        for fn in functions:
            gen.add(fn)
        gen.generate(tmp + "/")
        with open(f"{tmp}/generated.c") as fh:
            return fh.read()


def _same_bits(u: np.ndarray, v: np.ndarray) -> bool:
    """NaN where NaN, and every other number equal bit for bit (signed zeros too)."""
    nan = np.isnan(u)
    return np.array_equal(nan, np.isnan(v)) and np.array_equal(
        u[~nan].view(np.int64), v[~nan].view(np.int64)
    )


def test_the_ifotsmc_step_is_reordered_with_fewer_values_live(functions):
    loop = scenario_loop(make_controller("ifotsmc"), BUILTIN["paper"], functions)
    step = rk4_step(loop, 1e-3)
    source = _generated(step)
    text, scheduled = scheduled_source(source, "rk4_step")
    assert scheduled and "reordered by fivebar_smc.toolbox.codegen.schedule" in text
    statements, outputs = statements_of(source, "rk4_step")
    assert len(outputs) == step.nnz_out(0) + step.nnz_out(1)
    casadi_order = peak_live(list(range(len(statements))), statements, outputs)
    ours = peak_live(_order(statements, outputs), statements, outputs)
    assert ours < casadi_order
    assert text.count("  const casadi_real v") == len(statements)  # every value, once


def test_a_body_of_an_unknown_form_is_left_as_it_is():
    x = ca.SX.sym("x")
    source = _generated(ca.Function("toy_step", [x], [ca.sin(x) * x]))
    odd = source.replace("  return 0;\n}", "  w[0] = 1;\n  return 0;\n}", 1)
    assert scheduled_source(odd, "toy_step") == (odd, False)
    assert scheduled_source(source, "no_such_function") == (source, False)
    assert scheduled_source(source, "toy_step")[1]


def test_every_operation_keeps_its_bits_when_reordered():
    # A step with each kind of operation the loops use, run compiled (reordered) and in the
    # virtual machine over inputs that reach NaN, infinities and signed zeros.
    x, t, p, r = ca.SX.sym("x", 3), ca.SX.sym("t"), ca.SX.sym("p", 2), ca.SX.sym("r", 2)
    a, b, c = x[0], x[1], x[2]
    parts = [a + b, a - c, a * b, a / (b + r[0]), ca.sqrt(ca.fabs(c)), ca.sin(a), ca.cos(b),
             ca.exp(-ca.fabs(c)), ca.fabs(a) ** 0.6, ca.sign(b), ca.fmin(a, c), ca.fmax(b, c),
             ca.if_else(a < b, c, a), ca.if_else(b <= c, 2 * a, -b), a**2, 1 / (c + p[1]),
             ca.atan2(a, b), ca.tanh(c), ca.floor(b * 3.7), ca.logic_not(a > c) * b]  # fmt: skip
    mix = sum(parts[1:], parts[0])
    x_next = ca.vertcat(0.9 * x[1] + 1e-3 * mix * p[0], x[2] + r[1], x[0] - 1e-3 * parts[16])
    y = ca.vertcat(*parts)
    step = ca.Function("toy_step", [x, t, p, r], [x_next, y], ["x", "t", "p", "r"], ["x_next", "y"])
    final = ca.Function("final_outputs", [t, x, p, r], [y], ["t", "x", "p", "r"], ["y"])
    steps = 6
    times = sample_times(steps, 0.1)
    compiled = compile_rollout(step, final, times)
    if compiled is None:
        pytest.skip("no C compiler")
    assert "reordered by" in (compiled.library.parent / "generated.c").read_text()
    vm = VMRollout(fixed_step_rollout(step, final, times))
    rng = np.random.default_rng(7)
    special = np.array([0.0, -0.0, 1.5, -2.0, 1e-310, 1e300, np.inf, -np.inf, np.nan])
    for _ in range(40):
        x0 = rng.choice(special, 3)
        ref = rng.choice(special, (2, steps))
        args = (x0, np.array([1.0, float(rng.choice(special))]), ref, rng.choice(special, 2))
        for u, v in zip(compiled(*args), vm(*args), strict=True):
            assert _same_bits(u, v), args


# What the test measures the schedule by (the pass itself needs neither).
def statements_of(source: str, function: str) -> tuple[list, list] | None:
    """The parsed body of the generated ``function`` (see :func:`scheduled_source`), or None."""
    span = function_body(source, function)
    if span is None:
        return None
    return _parse(source.split("\n")[span[0] : span[1]])


def peak_live(order: list[int], statements: list, outputs: list) -> int:
    """The most computed values live at once when ``statements`` run in ``order`` (a value
    lives from its statement to its last use, an output's store included; loads of inputs
    and constants, which a compiler reloads instead of keeping, are not counted)."""
    position = {k: i for i, k in enumerate(order)}
    last = {k: position[k] for k in order}
    for k in order:
        for o in statements[k].operands:
            last[o] = max(last[o], position[k])
    ends = [0] * (len(order) + 1)
    computed = [k for k in order if statements[k].operands]
    for k in computed:
        ends[last[k]] += 1
    live = peak = 0
    for i, k in enumerate(order):
        live += bool(statements[k].operands)
        peak = max(peak, live)
        live -= ends[i]
    return peak
