"""Rebuilding an SX function from its instruction list (DESIGN §13).

An SX function is a flat list of instructions, each writing one work variable from
others. The rewrites of the compiled step replay that list in SX symbols and change
some instructions on the way: divisions made products of shared reciprocals
(:mod:`fivebar_smc.toolbox.codegen.reciprocals`), the values that depend on the
parameters alone read from a vector computed once per rollout
(:mod:`fivebar_smc.toolbox.codegen.hoisting`). Every other instruction is rebuilt as it
was, so the rebuilt function does the same operations on the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import casadi as ca

#: ``rewrite(k, op, operands)``: instruction ``k`` (its CasADi op code, its operands'
#: values) as another value, or None to rebuild it as it is.
Rewrite = Callable[[int, int, "list[ca.SX]"], "ca.SX | None"]


def operand_sources(fn: ca.Function) -> list[tuple[int, ...]]:
    """For each instruction of ``fn``, the instructions whose results it reads (an input
    or a constant reads none), in the order of its operands."""
    writer: dict[int, int] = {}  # work variable -> the instruction that last wrote it
    sources = []
    for k in range(fn.n_instructions()):
        op, o, i = fn.instruction_id(k), fn.instruction_output(k), fn.instruction_input(k)
        if op in (ca.OP_INPUT, ca.OP_CONST):
            sources.append(())
        else:
            sources.append(tuple(writer[j] for j in (i[:1] if op == ca.OP_OUTPUT else i)))
        if op != ca.OP_OUTPUT:
            writer[o[0]] = k
    return sources


def output_sources(fn: ca.Function, index: int) -> list[int]:
    """For each nonzero of ``fn``'s output ``index``, the instruction whose result it is."""
    sources = operand_sources(fn)
    found: dict[int, int] = {}
    for k in range(fn.n_instructions()):
        o = fn.instruction_output(k)
        if fn.instruction_id(k) == ca.OP_OUTPUT and o[0] == index:
            found[o[1]] = sources[k][0]
    return [found[j] for j in range(fn.nnz_out(index))]


def replay(
    fn: ca.Function, inputs: list[ca.SX], rewrite: Rewrite | None = None, keep: Iterable[int] = ()
) -> tuple[list[ca.SX], dict[int, ca.SX]]:
    """``fn``'s outputs on the SX ``inputs``, rebuilt instruction by instruction.

    Parameters
    ----------
    fn : casadi.Function
        An ``SXFunction``.
    inputs : list of casadi.SX
        One per input of ``fn``, of its sparsity.
    rewrite : callable, optional
        ``rewrite(k, op, operands)`` -> the value of instruction ``k`` instead, or None
        (see :data:`Rewrite`); an input or a constant is offered with no operands, an
        output is not offered.
    keep : iterable of int
        Instructions whose values to return as well.

    Returns
    -------
    outputs : list of casadi.SX
        One per output of ``fn``.
    kept : dict of int -> casadi.SX
        The value of each instruction of ``keep``.
    """
    keep = set(keep)
    outputs = [ca.SX(fn.sparsity_out(i)) for i in range(fn.n_out())]
    work: dict[int, ca.SX] = {}
    kept: dict[int, ca.SX] = {}
    for k in range(fn.n_instructions()):
        op, o, i = fn.instruction_id(k), fn.instruction_output(k), fn.instruction_input(k)
        if op == ca.OP_OUTPUT:
            outputs[o[0]].nz[o[1]] = work[i[0]]
            continue
        operands = [] if op in (ca.OP_INPUT, ca.OP_CONST) else [work[j] for j in i]
        value = rewrite(k, op, operands) if rewrite else None
        if value is None:
            if op == ca.OP_INPUT:
                value = inputs[i[0]].nz[i[1]]
            elif op == ca.OP_CONST:
                value = ca.SX(fn.instruction_constant(k))
            else:
                value = (ca.SX.unary(op, operands[0]) if len(i) == 1
                         else ca.SX.binary(op, operands[0], operands[1]))  # fmt: skip
        work[o[0]] = value
        if k in keep:
            kept[k] = value
    return outputs, kept


def symbols_like(fn: ca.Function) -> list[ca.SX]:
    """Fresh SX symbols for ``fn``'s inputs, with their names and sparsities."""
    return [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]


def rebuilt(fn: ca.Function, inputs: list[ca.SX], outputs: list[ca.SX]) -> ca.Function:
    """A function with ``fn``'s name and input and output names, on ``inputs`` and
    ``outputs``, with common subexpressions merged (``cse``)."""
    return ca.Function(fn.name(), inputs, outputs, fn.name_in(), fn.name_out(), {"cse": True})
