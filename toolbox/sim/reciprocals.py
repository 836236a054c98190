"""Divisions by constants as multiplications by their reciprocals (DESIGN §13).

Binding the link lengths to their values (:func:`~fivebar_smc.toolbox.sim.closed_loop.bind_structural`)
leaves ``x / 0.18`` wherever the derived kinematics divide by a length: CasADi folds
``x * (1 / l)`` into ``x / l`` when it builds the graph, and the substitution keeps the
division. A division costs 4–16 times a multiplication (a whole vector of them in the SIMD
lanes); in the five-bar's RK4 step 80 of its 152 divisions are by a constant (a length,
its square, ``gamma``).

:func:`reciprocal_constants` rebuilds a function from its instruction list with each such
``x / c`` made ``x * (1 / c)``, the reciprocal computed once, here. The result differs from
the division by at most one rounding of ``1 / c``; both the virtual machine and the
compiled C run the rebuilt function, so they still agree bit for bit.
"""

from __future__ import annotations

import casadi as ca


def reciprocal_constants(fn: ca.Function) -> ca.Function:
    """``fn`` (an SX function) with every division by a constant made a multiplication.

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
    work: dict[int, ca.SX] = {}
    constant: dict[int, float] = {}  # work variables that hold a constant, and its value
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
        elif len(i) == 1:
            value = ca.SX.unary(op, work[i[0]])
        else:
            value = ca.SX.binary(op, work[i[0]], work[i[1]])
        work[o[0]] = value
        if op == ca.OP_CONST:
            constant[o[0]] = fn.instruction_constant(k)
        else:
            constant.pop(o[0], None)  # the work variable is reused for something else
    names_in = [fn.name_in(i) for i in range(fn.n_in())]
    names_out = [fn.name_out(i) for i in range(fn.n_out())]
    return ca.Function(fn.name(), inputs, outputs, names_in, names_out, {"cse": True})
