"""Translate sympy expressions into CasADi SX expressions, through common subexpressions.

This is the only place where the symbolic side (sympy) meets the numeric side
(CasADi). The translation walks the expression tree after ``sympy.cse``, so each
shared subexpression is built once in CasADi too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import casadi as ca
import sympy as sp

_UNARY = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.asin: ca.asin,
    sp.acos: ca.acos,
    sp.atan: ca.atan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.tanh: ca.tanh,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
}


def _translate(expr: sp.Expr, env: dict[sp.Basic, ca.SX]) -> ca.SX:
    if expr in env:
        return env[expr]
    if expr.is_Number:
        return ca.SX(float(expr))
    if expr.is_Symbol:
        raise KeyError(f"symbol {expr} has no CasADi counterpart")
    args = [_translate(a, env) for a in expr.args]
    if expr.is_Add:
        out = args[0]
        for a in args[1:]:
            out = out + a
    elif expr.is_Mul:
        out = args[0]
        for a in args[1:]:
            out = out * a
    elif expr.is_Pow:
        exponent = expr.args[1]
        if exponent == sp.Rational(1, 2):
            out = ca.sqrt(args[0])
        elif exponent == -1:
            out = 1 / args[0]
        elif exponent.is_Integer:
            out = ca.constpow(args[0], int(exponent))
        else:
            out = args[0] ** args[1]
    elif expr.func is sp.atan2:
        out = ca.atan2(args[0], args[1])
    elif expr.func in _UNARY:
        out = _UNARY[expr.func](args[0])
    else:
        raise NotImplementedError(f"no CasADi translation for {expr.func.__name__}")
    env[expr] = out
    return out


def to_casadi(
    exprs: Sequence[sp.Expr] | sp.Matrix, symbols: Mapping[sp.Symbol, ca.SX]
) -> list[ca.SX]:
    """Translate sympy expressions into CasADi, sharing common subexpressions.

    Parameters
    ----------
    exprs : sequence of sympy.Expr or sympy.Matrix
        The expressions (a Matrix is read row by row).
    symbols : mapping sympy.Symbol -> casadi.SX
        Scalar CasADi expression standing for every free symbol.

    Returns
    -------
    list of casadi.SX
        One scalar expression per input expression, in order.
    """
    flat = list(exprs)
    replacements, reduced = sp.cse(flat, symbols=sp.numbered_symbols("_x"))
    env: dict[sp.Basic, ca.SX] = dict(symbols)
    for sym, sub in replacements:
        env[sym] = _translate(sub, env)
    return [_translate(e, env) for e in reduced]


def matrix_to_casadi(matrix: sp.Matrix, symbols: Mapping[sp.Symbol, ca.SX]) -> ca.SX:
    """Translate a sympy Matrix into a CasADi SX matrix of the same shape."""
    rows, cols = matrix.shape
    flat = to_casadi(list(matrix), symbols)
    out = ca.SX.zeros(rows, cols)
    for k, e in enumerate(flat):
        out[k // cols, k % cols] = e
    return out
