"""Divisions as multiplications by shared reciprocals (DESIGN §13).

Binding the link lengths to their values (:func:`~fivebar_smc.toolbox.sim.closed_loop.bind_structural`)
leaves ``x / 0.18`` wherever the derived kinematics divide by a length, and the dynamics
divide several numerators by one determinant or distance: CasADi folds ``x * (1 / y)``
into ``x / y`` when it builds the graph. A division costs 4–16 times a multiplication (a
whole vector of them in the SIMD lanes); in the five-bar's RK4 step 80 of its 152 divisions
are by a constant (a length, its square, ``gamma``), and of the rest most share their
denominator with three to six others.

:func:`divisions_as_products` rebuilds a function from its instruction list
(:func:`~fivebar_smc.toolbox.codegen.replay.replay`) with each ``x / c`` made ``x * (1 / c)``,
the reciprocal computed once, here; and each ``x / y`` whose ``y`` divides more than one
numerator made ``x * r`` with one ``r = copysign(1 / y, y)`` per ``y`` (the same number as
``1 / y``, NaN and signed zeros included; CasADi does not fold it back). A result differs
from the division by at most one rounding of the reciprocal; both the virtual machine and
the compiled C run the rebuilt function, so they still agree bit for bit.
"""

from __future__ import annotations

from collections import Counter

import casadi as ca

from .replay import operand_sources, rebuilt, replay, symbols_like


def divisions_as_products(fn: ca.Function) -> ca.Function:
    """``fn`` (an SX function) with every division by a constant, and every division by a
    denominator that divides more than one numerator, made a multiplication.

    Parameters
    ----------
    fn : casadi.Function
        An ``SXFunction``; its inputs, outputs and names are kept (and ``cse`` set).

    Returns
    -------
    casadi.Function
        The same function of the same inputs.
    """
    sources = operand_sources(fn)
    ops = [fn.instruction_id(k) for k in range(fn.n_instructions())]
    constant = {k: fn.instruction_constant(k) for k, op in enumerate(ops) if op == ca.OP_CONST}
    # How many numerators each computed denominator divides.
    uses = Counter(sources[k][1] for k, op in enumerate(ops) if op == ca.OP_DIV)
    reciprocal: dict[int, ca.SX] = {}

    def rewrite(k: int, op: int, operands: list[ca.SX]) -> ca.SX | None:
        if op != ca.OP_DIV:
            return None
        x, y = operands
        d = sources[k][1]  # the instruction that computed the denominator
        if d in constant:
            return x * ca.SX(1.0 / constant[d]) if constant[d] != 0 else None
        if uses[d] < 2:
            return None
        if d not in reciprocal:
            reciprocal[d] = ca.SX.binary(ca.OP_COPYSIGN, ca.SX.unary(ca.OP_INV, y), y)
        return x * reciprocal[d]

    inputs = symbols_like(fn)
    outputs, _ = replay(fn, inputs, rewrite)
    return rebuilt(fn, inputs, outputs)
