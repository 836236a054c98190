"""LaTeX of a derived linkage, for the derivation report (sympy only).

Long matrices are shown through common subexpressions (``sympy.cse``), never
through a global ``simplify``.
"""

from __future__ import annotations

import sympy as sp

from derivation.linkage import PlanarLinkage


def _latex_matrix(m: sp.Matrix) -> str:
    return sp.latex(m, mat_delim="(")


def _latex_cse(named: dict[str, sp.Expr], prefix: str) -> dict[str, object]:
    """cse of several named expressions: the shared terms and each reduced entry."""
    names = list(named)
    replacements, reduced = sp.cse(
        [named[n] for n in names], symbols=sp.numbered_symbols(f"{prefix}_"), order="none"
    )
    return {
        "shared": [[sp.latex(sym), sp.latex(expr)] for sym, expr in replacements],
        "entries": [[n, sp.latex(e)] for n, e in zip(names, reduced, strict=True)],
        "operations": int(sum(sp.count_ops(named[n]) for n in names)),
    }


def derivation_report_data(linkage: PlanarLinkage) -> dict[str, object]:
    """The equations of a derived linkage as LaTeX strings.

    Parameters
    ----------
    linkage : PlanarLinkage
        A derived linkage with one or more closures.

    Returns
    -------
    dict
        Keys ``coordinates``, ``actuated``, ``passive``, ``com_positions``,
        ``lagrangian``, ``M``, ``phi``, ``Phi_q``, ``W_passive``, ``M_a``, ``C_a``
        (the last two as cse blocks: ``shared``, ``entries``, ``operations``),
        ``W_dot_operations``.
    """
    q = linkage.q
    passive_rows = list(linkage.passive_index)
    W_p = linkage.W.extract(passive_rows, list(range(linkage.W.shape[1])))
    coms = linkage.com_positions()
    n_a = linkage.M_a.shape[0]
    entry_names = [(i, j) for i in range(n_a) for j in range(n_a)]
    return {
        "coordinates": sp.latex(q.T),
        "actuated": sp.latex(linkage.theta_a.T),
        "passive": sp.latex(sp.Matrix([q[i] for i in passive_rows]).T),
        "com_positions": [[name, _latex_matrix(pos)] for name, pos in coms.items()],
        "lagrangian": sp.latex(sp.expand((linkage.qd.T * linkage.M * linkage.qd)[0] / 2)),
        "M": _latex_matrix(linkage.M),
        "phi": _latex_matrix(linkage.phi),
        "Phi_q": _latex_matrix(linkage.Phi_q),
        "W_passive": _latex_matrix(W_p),
        "M_a": _latex_cse(
            {f"M_{{a,{i + 1}{j + 1}}}": linkage.M_a[i, j] for i, j in entry_names}, "alpha"
        ),
        "C_a": _latex_cse(
            {f"C_{{a,{i + 1}{j + 1}}}": linkage.C_a[i, j] for i, j in entry_names}, "beta"
        ),
        "W_dot_operations": int(sp.count_ops(linkage.W_dot)),
    }
