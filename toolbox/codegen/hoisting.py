"""The step's parameter-only values, computed once per rollout (DESIGN §13).

A step ``(x, t, p, r) -> (x_next, y)`` recomputes, every step, whatever depends on the
parameters ``p`` alone: the model's inertia combinations, a runtime gain's products. A
rollout's ``p`` does not change, so :func:`hoist_parameters` splits the step in two:
``prepare_parameters`` ``p -> h``, the values of ``p`` alone that the rest reads, and the
step on ``[p; h]``, which reads them from ``h``. The compiled drivers call the first once
and the second every step; the numbers are the same operations on the same values, so the
hoisted pair gives the bits of the plain step (the virtual machine runs the plain one).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .replay import operand_sources, rebuilt, replay, symbols_like

#: The name of the generated function the drivers call once per rollout.
PREPARE = "prepare_parameters"


@dataclass(frozen=True)
class HoistedStep:
    """A step split by :func:`hoist_parameters`.

    Attributes
    ----------
    prepare : casadi.Function
        ``p -> h``: the values that depend on the parameters alone.
    step : casadi.Function
        The step with its parameter input ``[p; h]`` (``p`` first, so a function that
        reads ``p`` alone can be given the same vector).
    n_hoisted : int
        Entries of ``h``.
    """

    prepare: ca.Function
    step: ca.Function
    n_hoisted: int


def hoist_parameters(fn: ca.Function, index: int = 2) -> HoistedStep:
    """Split ``fn`` (an SX function) into what depends on its input ``index`` alone, and
    the rest.

    Parameters
    ----------
    fn : casadi.Function
        An ``SXFunction``, e.g. a step ``(x, t, p, r) -> (x_next, y)``.
    index : int
        Which input is the parameters.

    Returns
    -------
    HoistedStep
        ``h`` holds each value computed from input ``index`` alone (not a constant, not
        an entry of the input itself) that another operation or an output reads.
    """
    sources = operand_sources(fn)
    reads: list[int] = []  # per instruction: a bit per input it depends on
    for k, src in enumerate(sources):
        if fn.instruction_id(k) == ca.OP_INPUT:
            reads.append(1 << fn.instruction_input(k)[0])
        else:
            mask = 0
            for s in src:
                mask |= reads[s]
            reads.append(mask)
    computed = {ca.OP_INPUT, ca.OP_CONST, ca.OP_OUTPUT}
    alone = [reads[k] == 1 << index and fn.instruction_id(k) not in computed
             for k in range(len(sources))]  # fmt: skip
    frontier = sorted({s for k, src in enumerate(sources) if not alone[k] for s in src if alone[s]})
    inputs = symbols_like(fn)
    _, values = replay(fn, inputs, keep=frontier)
    h = ca.SX.sym("h", len(frontier))
    slot = {k: h[j] for j, k in enumerate(frontier)}
    outputs, _ = replay(fn, inputs, lambda k, op, operands: slot.get(k))
    prepare = ca.Function(PREPARE, [inputs[index]], [ca.vertcat(*(values[k] for k in frontier))],
                          [fn.name_in(index)], ["h"], {"cse": True})  # fmt: skip
    step_inputs = list(inputs)
    step_inputs[index] = ca.vertcat(inputs[index], h)
    return HoistedStep(prepare, rebuilt(fn, step_inputs, outputs), len(frontier))
