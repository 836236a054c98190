"""Divisions as multiplications by shared reciprocals (DESIGN §13).

Binding the link lengths to their values (:func:`~fivebar_smc.toolbox.sim.closed_loop.bind_structural`)
leaves ``x / 0.18`` wherever the derived kinematics divide by a length, and the dynamics
divide several numerators by one determinant or distance: CasADi folds ``x * (1 / y)``
into ``x / y`` when it builds the graph. A division costs 4–16 times a multiplication (a
whole vector of them in the SIMD lanes); in the five-bar's RK4 step 80 of its 152 divisions
are by a constant (a length, its square, ``gamma``), and of the rest most share their
denominator with three to six others.

:func:`divisions_as_products` rebuilds a function from its instruction list with each
``x / c`` made ``x * (1 / c)``, the reciprocal computed once, here; and each ``x / y``
whose ``y`` divides more than one numerator made ``x * r`` with one ``r =
copysign(1 / y, y)`` per ``y`` (the same number as ``1 / y``, NaN and signed zeros
included; CasADi does not fold it back). A result differs from the division by at most one
rounding of the reciprocal; both the virtual machine and the compiled C run the rebuilt
function, so they still agree bit for bit.
"""

from __future__ import annotations

import casadi as ca


def _shared_denominators(fn: ca.Function) -> set[tuple[int, int]]:
    """The non-constant denominators of ``fn``'s divisions that divide more than one
    numerator, as (work variable, how often it had been written)."""
    version: dict[int, int] = {}
    constant: set[int] = set()
    uses: dict[tuple[int, int], int] = {}
    for k in range(fn.n_instructions()):
        op, o, i = fn.instruction_id(k), fn.instruction_output(k), fn.instruction_input(k)
        if op == ca.OP_DIV and i[1] not in constant:
            key = (i[1], version.get(i[1], 0))
            uses[key] = uses.get(key, 0) + 1
        if op == ca.OP_OUTPUT:
            continue
        version[o[0]] = version.get(o[0], 0) + 1
        (constant.add if op == ca.OP_CONST else constant.discard)(o[0])
    return {key for key, count in uses.items() if count > 1}


def divisions_as_products(fn: ca.Function) -> ca.Function:
    """``fn`` (an SX function) with every division by a constant, and every division by a
    denominator that divides more than one numerator, made a multiplication.

    Parameters
    ----------
    fn : casadi.Function
        An ``SXFunction``; its inputs, outputs, names and options (``cse``) are kept.

    Returns
    -------
    casadi.Function
        The same function of the same inputs.
    """
    inputs = [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    outputs = [ca.SX(fn.sparsity_out(i)) for i in range(fn.n_out())]
    shared = _shared_denominators(fn)
    work: dict[int, ca.SX] = {}
    version: dict[int, int] = {}  # how often each work variable has been written
    constant: dict[int, float] = {}  # work variables that hold a constant, and its value
    reciprocal: dict[tuple[int, int], ca.SX] = {}
    for k in range(fn.n_instructions()):
        op, o, i = fn.instruction_id(k), fn.instruction_output(k), fn.instruction_input(k)
        if op == ca.OP_INPUT:
            value = inputs[i[0]].nz[i[1]]
        elif op == ca.OP_OUTPUT:
            outputs[o[0]].nz[o[1]] = work[i[0]]
            continue
        elif op == ca.OP_CONST:
            value = ca.SX(fn.instruction_constant(k))
        elif op == ca.OP_DIV and i[1] in constant and constant[i[1]] != 0:
            value = work[i[0]] * ca.SX(1.0 / constant[i[1]])
        elif op == ca.OP_DIV and (i[1], version.get(i[1], 0)) in shared:
            key = (i[1], version.get(i[1], 0))
            if key not in reciprocal:
                y = work[i[1]]
                reciprocal[key] = ca.SX.binary(ca.OP_COPYSIGN, ca.SX.unary(ca.OP_INV, y), y)
            value = work[i[0]] * reciprocal[key]
        elif len(i) == 1:
            value = ca.SX.unary(op, work[i[0]])
        else:
            value = ca.SX.binary(op, work[i[0]], work[i[1]])
        work[o[0]] = value
        version[o[0]] = version.get(o[0], 0) + 1
        if op == ca.OP_CONST:
            constant[o[0]] = fn.instruction_constant(k)
        else:
            constant.pop(o[0], None)  # the work variable is reused for something else
    names_in = [fn.name_in(i) for i in range(fn.n_in())]
    names_out = [fn.name_out(i) for i in range(fn.n_out())]
    return ca.Function(fn.name(), inputs, outputs, names_in, names_out, {"cse": True})
