"""Values computed only under the conditions a call fixes (toolbox/codegen/guards.py): under
every assignment of the conditions, the blocks that run compute exactly the values the outputs
then need, each after its operands, and the compiled step and lanes give the bits of the
virtual machine with each condition either way."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fivebar_smc.toolbox.codegen.guards import MAX_BITS, guarded_blocks
from fivebar_smc.toolbox.codegen.lanes import compile_lanes, lane_isa
from fivebar_smc.toolbox.codegen.rollout import (
    VMRollout,
    compile_rollout,
    fixed_step_rollout,
    sample_times,
)
from fivebar_smc.toolbox.codegen.schedule import depth_first_order


@st.composite
def graphs(draw):
    """A random instruction list: inputs (some fixed per call), sums of earlier values,
    selects ``c ? a : 0`` and negations, with some values stored to output 0 (always wanted)
    and to outputs 1 and 2 (optional)."""
    size = draw(st.integers(1, 40))
    operands: list[tuple[int, ...]] = []
    selects, negations, per_call = set(), {}, set()
    for k in range(size):
        kind = draw(st.sampled_from(["input", "sum", "select", "not"]) if k else st.just("input"))
        if kind == "input":
            operands.append(())
            if draw(st.booleans()):
                per_call.add(k)
        elif kind == "not":
            negations[k] = draw(st.integers(0, k - 1))
            operands.append((negations[k],))
        else:
            operands.append((draw(st.integers(0, k - 1)), draw(st.integers(0, k - 1))))
            if kind == "select":
                selects.add(k)
    stores: dict[int, set[int]] = {}
    for k in draw(st.lists(st.integers(0, size - 1), min_size=1, max_size=6)):
        stores.setdefault(k, set()).add(draw(st.integers(0, 2)))
    return operands, stores, selects, negations, per_call


def _needed(operands, stores, selects, negations, per_call, guarded, g: int) -> set[int]:
    """What the outputs wanted under ``g`` read, walked from them: a select whose condition
    is one of the guarded's inputs (or a negation of one) does not read its value where the
    condition does not hold. Computed from the graph, not from the blocks."""
    bit = {b: i for i, b in enumerate(guarded.bits)}
    holds = lambda b: bool(g >> bit[b] & 1)  # noqa: E731
    wanted = [k for k, outs in stores.items()
              if any(o == 0 or (("output", o) in bit and holds(("output", o))) for o in outs)]  # fmt: skip
    seen: set[int] = set()
    while wanted:
        k = wanted.pop()
        if k in seen:
            continue
        seen.add(k)
        reads = list(operands[k])
        if k in selects:
            c = operands[k][0]
            if ("input", c) in bit and not holds(("input", c)):
                reads = [c]
            elif (
                c in negations and ("input", negations[c]) in bit and holds(("input", negations[c]))
            ):
                reads = [c]
        wanted += reads
    return seen


@settings(max_examples=300, deadline=None)
@given(graphs())
def test_the_blocks_that_run_compute_what_the_outputs_need_and_nothing_else(graph):
    operands, stores, selects, negations, per_call = graph
    order = depth_first_order(operands, sorted(stores))
    guarded = guarded_blocks(operands, order, stores, optional_outputs={1, 2},
                             per_call_inputs=per_call, selects=selects, negations=negations)  # fmt: skip
    assert len(guarded.bits) <= MAX_BITS
    where = {k: b for b, (_, values) in enumerate(guarded.blocks) for k in values}
    listed = [k for _, values in guarded.blocks for k in values]
    assert len(listed) == len(set(listed)) and set(listed) <= set(order)
    for g in range(1 << len(guarded.bits)):
        runs = [k for need, values in guarded.blocks if need is None or need >> g & 1
                for k in values]  # fmt: skip
        assert set(runs) == _needed(operands, stores, selects, negations, per_call, guarded, g)
        done: set[int] = set()
        for k in runs:  # each operand computed before it is read, or declared (as zero)
            for o in operands[k]:
                assert o in done or o in guarded.declared
            done.add(k)
    for k, b in where.items():  # a guarded block's value read by another block is declared
        for o in operands[k]:
            if o not in where or (where[o] != b and guarded.blocks[where[o]][0] is not None):
                assert o in guarded.declared


def _flagged_step():
    """A step whose state takes a costly value where the flag ``r[1]`` is 1 and holds it
    where it is 0 (a sampled loop's law), with outputs the state does not need, and a
    parameter that switches a term (a parameter fixed for the call)."""
    x, t, p, r = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("p", 2), ca.SX.sym("r", 2)
    law = ca.tanh(3 * x[0] - x[1]) * ca.exp(-0.1 * t) + ca.sin(r[0]) * p[0]
    held = ca.if_else(r[1], law, x[1])
    switched = ca.if_else(p[1], ca.cos(x[0]) * 0.2, -0.1 * x[0])
    x_next = ca.vertcat(x[0] + 0.01 * (held + switched), held)
    y = ca.vertcat(ca.atan2(x[0], 1 + x[1] ** 2), law * law, held)
    step = ca.Function("toy_step", [x, t, p, r], [x_next, y], ["x", "t", "p", "r"], ["x_next", "y"])
    final = ca.Function("final_outputs", [t, x, p, r], [y], ["t", "x", "p", "r"], ["y"])
    return step, final


@pytest.mark.parametrize("every", [1, 3])
@pytest.mark.parametrize("switch", [0.0, 1.0, np.nan])
def test_a_compiled_step_skips_its_guarded_blocks_with_the_same_bits(every, switch):
    step, final = _flagged_step()
    steps = 12
    times = sample_times(steps, 0.05)
    compiled = compile_rollout(step, final, times, every=every)
    if compiled is None:
        pytest.skip("no C compiler")
    text = (compiled.library.parent / "generated.c").read_text()
    assert text.count(">> g) & 1) {") >= 2  # the law's values, and the outputs' own
    vm = VMRollout(fixed_step_rollout(step, final, times), every)
    x0, p = np.array([0.3, -0.2]), np.array([0.7, switch])
    flags = np.arange(steps) % 3 == 0
    ref = np.vstack([np.linspace(0, 1, steps), flags.astype(float)])
    for got, want in zip(compiled(x0, p, ref, [0.0, 1.0]), vm(x0, p, ref, [0.0, 1.0]),
                         strict=True):  # fmt: skip
        np.testing.assert_array_equal(got, want)
    # Where the flag is 0 the state holds its value: the law was not needed there.
    xs, _ = compiled(x0, p, ref, [0.0, 1.0])
    if every == 1:
        np.testing.assert_array_equal(xs[1, 2:4], xs[1, 1])


@pytest.mark.skipif(lane_isa() is None, reason="no SIMD lanes on this machine")
def test_the_lanes_skip_their_guarded_blocks_with_the_scalar_bits_but_libmvec():
    step, final = _flagged_step()
    steps = 12
    times = sample_times(steps, 0.05)
    lanes = compile_lanes(step, final, times, every=4)
    scalar = compile_rollout(step, final, times, every=4)
    assert lanes is not None and scalar is not None
    assert (lanes.library.parent / "lanes.c").read_text().count(">> g) & 1) {") >= 1
    ref = np.vstack([np.linspace(0, 1, steps), (np.arange(steps) % 2 == 0).astype(float)])
    x0s = np.array([[0.3, -0.2], [0.1, 0.4], [-0.5, 0.0]]).T
    ps = np.array([[0.7, 0.0], [0.2, 1.0], [-0.4, 0.0]]).T
    xs, ys = lanes.run_lanes(x0s, ps, ref, np.array([0.0, 1.0]))
    for k in range(x0s.shape[1]):
        want_x, want_y = scalar(x0s[:, k], ps[:, k], ref, [0.0, 1.0])
        # libmvec's tanh, exp, sin, cos and atan2 are within 4 ulp of glibc's scalar ones.
        np.testing.assert_allclose(xs[k], want_x, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(ys[k], want_y, rtol=1e-14, atol=1e-15)
