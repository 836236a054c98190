"""Parameter-only values hoisted out of the step (toolbox/sim/hoisting.py) and the instruction
replay it shares with the reciprocals (toolbox/sim/replay.py)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox import make_controller
from fivebar_smc.toolbox.codegen.hoisting import hoist_parameters
from fivebar_smc.toolbox.codegen.replay import (
    operand_sources,
    output_sources,
    rebuilt,
    replay,
    symbols_like,
)
from fivebar_smc.toolbox.sim.closed_loop import rk4_step
from fivebar_smc.toolbox.sim.experiment import scenario_loop
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytestmark = pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning")

SPECIAL = (0.0, -0.0, 1.0, -2.5, 1e-300, 1e300, np.inf, -np.inf, np.nan)


def _parameter_only_operations(fn: ca.Function, index: int = 2) -> int:
    """Computed instructions of ``fn`` that read input ``index`` and nothing else."""
    sources, reads, count = operand_sources(fn), [], 0
    for k, src in enumerate(sources):
        op = fn.instruction_id(k)
        mask = 1 << fn.instruction_input(k)[0] if op == ca.OP_INPUT else 0
        for s in src:
            mask |= reads[s]
        reads.append(mask)
        count += mask == 1 << index and op not in (ca.OP_INPUT, ca.OP_CONST, ca.OP_OUTPUT)
    return count


def _same(a, b) -> bool:
    """Equal bit for bit (NaN where NaN, and the sign of zero)."""
    a, b = np.array(a, float).ravel(), np.array(b, float).ravel()
    return a.shape == b.shape and bool(np.all((a.view(np.int64) == b.view(np.int64)) |
                                              (np.isnan(a) & np.isnan(b))))  # fmt: skip


def _hoisted_call(h, x, t, p, r):
    hp = np.concatenate([np.ravel(p), np.array(h.prepare(p), float).ravel()])
    return h.step(x, t, hp, r)


def test_replay_without_rewrites_rebuilds_the_same_instructions():
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    fn = ca.Function("f", [x, p], [ca.vertcat(ca.sin(x[0]) * p[0] / p[1], ca.fmax(x[1], p[0]))])
    inputs = symbols_like(fn)
    again = rebuilt(fn, inputs, replay(fn, inputs)[0])
    assert again.n_instructions() == fn.n_instructions()
    assert all(again.instruction_id(k) == fn.instruction_id(k) for k in range(fn.n_instructions()))


def test_a_replay_cuts_a_graph_where_an_output_is_computed():
    # The export's cut: an intermediate value, given as an output, made an input of the rest;
    # an input instruction can be rewritten too.
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    mid = ca.vertcat(x[0] * p, ca.copysign(x[1], x[1]))
    fn = ca.Function("f", [x, p], [ca.sin(mid[0]) + mid[1] / p, mid], {"cse": True})
    inputs, m = symbols_like(fn), ca.SX.sym("m", 2)
    at = dict(zip(output_sources(fn, 1), ca.vertsplit(m), strict=True))
    assert [fn.instruction_id(k) for k in at] == [ca.OP_MUL, ca.OP_COPYSIGN]
    rest = replay(fn, inputs, lambda k, op, operands: at.get(k))[0][0]
    assert not ca.depends_on(rest, inputs[0]) and ca.depends_on(rest, m)
    cut = ca.Function("rest", [m, inputs[1]], [rest])
    xv, pv = np.array([0.3, -1.7]), 1.9
    assert _same(cut(fn(xv, pv)[1], pv), fn(xv, pv)[0])  # the same operations: the same bits
    first = next(k for k in range(fn.n_instructions()) if fn.instruction_id(k) == ca.OP_INPUT)
    swapped = replay(fn, inputs, lambda k, op, operands: m[0] if k == first else None)[0][1]
    assert ca.depends_on(swapped, m[0])


def test_a_toy_step_computes_its_parameter_only_values_once_with_the_same_bits():
    x, t, p, r = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("p", 3), ca.SX.sym("r")
    k = ca.sqrt(p[0] * p[1]) + p[2] / 3.0  # parameters alone
    c = ca.exp(-p[2])  # parameters alone, read by an output directly
    x_next = ca.vertcat(x[0] + k * x[1] * t, x[1] - c * ca.sin(x[0]) + r)
    fn = ca.Function("rk4_step", [x, t, p, r], [x_next, ca.vertcat(c, p[0] * x[0])],
                     ["x", "t", "p", "r3"], ["x_next", "y"])  # fmt: skip
    h = hoist_parameters(fn)
    assert h.n_hoisted == 2  # k and c: what the rest reads, not the steps within them
    assert _parameter_only_operations(fn) == 6  # p0 p1, sqrt, p2 / 3, +, -p2, exp
    assert _parameter_only_operations(h.step) == 0
    assert h.step.numel_in(2) == 3 + 2 and h.step.name_in() == fn.name_in()
    assert h.step.name() == fn.name() and h.prepare.name() == "prepare_parameters"
    rng = np.random.default_rng(0)
    for _ in range(200):
        args = [rng.choice(SPECIAL, 2), rng.choice(SPECIAL), rng.choice(SPECIAL, 3),
                rng.choice(SPECIAL)]  # fmt: skip
        for want, got in zip(fn(*args), _hoisted_call(h, *args), strict=True):
            assert _same(want, got), args


def test_a_step_without_parameter_only_work_hoists_nothing():
    x, p = ca.SX.sym("x"), ca.SX.sym("p")
    fn = ca.Function("rk4_step", [x, ca.SX.sym("t"), p, ca.SX.sym("r")], [x * p, x + p])
    h = hoist_parameters(fn)
    assert h.n_hoisted == 0 and h.prepare.numel_out(0) == 0
    assert _same(_hoisted_call(h, 2.0, 0.0, 3.0, 0.0)[0], 6.0)


def test_the_ifotsmc_step_hoists_its_parameter_only_work_with_the_same_bits(functions):
    loop = scenario_loop(make_controller("ifotsmc"), BUILTIN["paper"], functions)
    step = rk4_step(loop, 1e-3)
    h = hoist_parameters(step)
    before = _parameter_only_operations(step)
    assert before >= 20 and _parameter_only_operations(h.step) == 0
    assert 0 < h.n_hoisted <= before
    rng = np.random.default_rng(1)
    base = loop.parameter_values
    for _ in range(20):
        p = base * rng.uniform(0.7, 1.3, base.size)  # other plants and models
        x0 = np.concatenate([[2.06, 0.68], rng.normal(0, 0.5, step.numel_in(0) - 2)])
        ref = np.tile(np.concatenate([x0[:2] + rng.normal(0, 0.01, 2), rng.normal(0, 0.3, 4)]), 3)
        t = float(rng.uniform(0, 10))
        for want, got in zip(step(x0, t, p, ref), _hoisted_call(h, x0, t, p, ref), strict=True):
            assert _same(want, got)
