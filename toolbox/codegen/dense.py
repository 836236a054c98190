"""Functions whose every output is dense, for the C a user calls: CasADi's generated code
writes an output's structural nonzeros only, in column-compressed order, so an output with a
structural zero (a Jacobian's entry that is zero by its form, a rate that is constant by
construction) would leave slots of the caller's array unwritten and the others shifted."""

from __future__ import annotations

import casadi as ca


def dense_outputs(fn: ca.Function, name: str | None = None) -> ca.Function:
    """``fn`` (named ``name``, default its own) with every input and output dense: the same
    algorithm, a structural zero of an output written as 0, so an output of ``r x c`` fills
    ``r c`` numbers column by column (and an input reads as many, the entries outside its
    structure unused). An SX function is rebuilt as SX; a function already dense under its
    name is returned as it is."""
    name = name or fn.name()
    sparsities = [fn.sparsity_in(i) for i in range(fn.n_in())]
    sparsities += [fn.sparsity_out(j) for j in range(fn.n_out())]
    if all(sp.is_dense() for sp in sparsities) and name == fn.name():
        return fn
    sym = ca.SX.sym if fn.is_a("SXFunction") else ca.MX.sym
    x = [sym(fn.name_in(i), fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())]
    args = [ca.project(v, fn.sparsity_in(i)) for i, v in enumerate(x)]
    outs = [ca.densify(o) for o in fn.call(args)]
    return ca.Function(name, x, outs, fn.name_in(), fn.name_out())
