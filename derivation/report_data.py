"""LaTeX of a derived linkage, for the derivation report (sympy only).

Long matrices are shown through common subexpressions (``sympy.cse``), never
through a global ``simplify``.
"""

from __future__ import annotations

import sympy as sp

from .linkage import PlanarLinkage


def _symbol_names(linkage: PlanarLinkage) -> dict[sp.Symbol, str]:
    """Readable LaTeX names: velocities as dotted angles, Iz11 as I_{z,11}."""
    names = {v: r"\dot{\theta}_{" + v.name.removeprefix("dtheta") + "}" for v in linkage.qd}
    for s in linkage.parameters:
        if s.name.startswith("Iz"):
            names[s] = r"I_{z," + s.name.removeprefix("Iz") + "}"
    return names


def derivation_report_data(linkage: PlanarLinkage) -> dict[str, object]:
    """The equations of a derived linkage as LaTeX strings.

    Parameters
    ----------
    linkage : PlanarLinkage
        A derived linkage, open or closed.

    Returns
    -------
    dict
        Keys ``coordinates``, ``actuated``, ``passive``, ``com_positions``,
        ``lagrangian`` (the kinetic energy), ``potential``, ``gravity``, ``M``, ``phi``,
        ``Phi_q``, ``W_passive``, ``M_a``, ``C_a``, ``G_a`` (the last three as cse blocks:
        ``shared``, ``entries``, ``operations``), ``W_dot_operations``.
    """
    names = _symbol_names(linkage)

    def tex(e: sp.Basic) -> str:
        return sp.latex(e, symbol_names=names, mat_delim="(")

    def tex_cse(named: dict[str, sp.Expr], prefix: str) -> dict[str, object]:
        """cse of several named expressions: the shared terms and each reduced entry."""
        keys = list(named)
        replacements, reduced = sp.cse(
            [named[k] for k in keys], symbols=sp.numbered_symbols(f"{prefix}_"), order="none"
        )
        return {
            "shared": [[tex(sym), tex(expr)] for sym, expr in replacements],
            "entries": [[k, tex(e)] for k, e in zip(keys, reduced, strict=True)],
            "operations": int(sum(sp.count_ops(named[k]) for k in keys)),
        }

    q = linkage.q
    passive_rows = list(linkage.passive_index)
    W_p = linkage.W.extract(passive_rows, list(range(linkage.W.shape[1])))
    coms = linkage.com_positions()
    n_a = linkage.M_a.shape[0]
    entry_names = [(i, j) for i in range(n_a) for j in range(n_a)]
    return {
        "coordinates": tex(q.T),
        "actuated": tex(linkage.theta_a.T),
        "passive": tex(sp.Matrix([q[i] for i in passive_rows]).T),
        "com_positions": [[name, tex(pos)] for name, pos in coms.items()],
        "lagrangian": tex(sp.expand((linkage.qd.T * linkage.M * linkage.qd)[0] / 2)),
        "M": tex(linkage.M),
        "phi": tex(linkage.phi),
        "Phi_q": tex(linkage.Phi_q),
        "W_passive": tex(W_p),
        "M_a": tex_cse(
            {f"M_{{a,{i + 1}{j + 1}}}": linkage.M_a[i, j] for i, j in entry_names}, "alpha"
        ),
        "C_a": tex_cse(
            {f"C_{{a,{i + 1}{j + 1}}}": linkage.C_a[i, j] for i, j in entry_names}, "beta"
        ),
        "W_dot_operations": int(sp.count_ops(linkage.W_dot)),
        "potential": tex(linkage.potential_energy),
        "gravity": tex(sp.Matrix(linkage.gravity).T),
        "G_a": tex_cse({f"G_{{a,{i + 1}}}": linkage.G_a[i] for i in range(n_a)}, "gamma"),
    }
