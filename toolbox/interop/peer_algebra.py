"""The five-bar's dynamics as Python source for the bench's compiled peers (numba, JAX).

What a competent user of numba or JAX writes from the sympy derivation, with the algebra
our generated step uses (DESIGN §13): the passive angles enter only through their sines
and cosines, read off the geometry (the unit vectors from the elbows to P, no ``atan2``);
every sine or cosine of a sum of angles is expanded by angle addition, so a right-hand
side evaluates ``sin`` and ``cos`` of the two actuated angles only; and every value of the
parameters alone (inertia combinations, squared lengths, reciprocals) is computed once per
run by a separate ``prepare`` function, not every step.

:func:`dynamics_source` gives the source of two functions, printed with bare function names
(``sqrt``) so that one text compiles for numba (``math``) and for JAX (``jax.numpy``):

* ``prepare(p) -> h``, a tuple of the parameter-only values, ``p`` the 17 parameters of
  :data:`fivebar_smc.derivation.FIVE_BAR_PARAMETER_NAMES`;
* ``evaluate(s11, c11, s21, c21, w1, w2, h) -> (M00, M01, M10, M11[, C00, C01, C10, C11])``:
  the reduced mass matrix ``M_a`` (and, with ``coriolis``, ``C_a``) row-major, at the
  actuated angles given by their sines and cosines and the actuated velocities ``w``
  (rad/s; unused without ``coriolis``).

Both are plain arithmetic on scalars or on arrays of runs alike. :func:`rbf_constants`
gives the network's layer in the form our step computes it (two ``exp`` a call), and
:func:`activations` computes it from them (the JAX port; the numba port writes the same
recurrence as a loop over preallocated nodes).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from fivebar_smc.derivation.models import five_bar, five_bar_kinematics

from ..controllers.ifotsmc import IFOTSMCParams

#: Names of ``evaluate``'s leading arguments (then ``h``).
STATE_ARGUMENTS = ("s11", "c11", "s21", "c21", "w1", "w2")


def _angle_free(exprs: list[sp.Expr], sin_cos: dict[sp.Symbol, tuple[sp.Expr, sp.Expr]]) -> list:
    """``exprs`` with every sine and cosine of an integer combination of the angles in
    ``sin_cos`` (angle -> (its sine, its cosine) as expressions) expanded by angle addition
    into those sines and cosines; raises if an angle is left anywhere else."""
    atoms = set().union(*(e.atoms(sp.sin, sp.cos) for e in exprs))
    expanded = {a: sp.expand_trig(a) for a in atoms}
    trig = {}
    for q, (s, c) in sin_cos.items():
        trig[sp.sin(q)], trig[sp.cos(q)] = s, c
    out = [e.xreplace(expanded).xreplace(trig) for e in exprs]
    left = set().union(*(e.free_symbols for e in out)) & set(sin_cos)
    if left:
        raise ValueError(f"angles left outside sin/cos after expansion: {sorted(map(str, left))}")
    return out


def _hoist(expr: sp.Expr, params: frozenset, hoisted: dict[sp.Expr, sp.Symbol]) -> sp.Expr:
    """``expr`` with each largest part that depends on ``params`` alone replaced by a symbol
    ``h[i]`` (recorded in ``hoisted``, part -> symbol); in a sum or product the terms or
    factors of the parameters alone are grouped into one such part."""

    def alone(e: sp.Expr) -> bool:
        return not e.is_Number and e.free_symbols <= params

    def slot(e: sp.Expr) -> sp.Symbol:
        if e not in hoisted:
            hoisted[e] = sp.Symbol(f"h[{len(hoisted)}]")
        return hoisted[e]

    if expr.is_Atom and not alone(expr):
        return expr
    if alone(expr):
        return slot(expr)
    if expr.is_Add or expr.is_Mul:
        fixed = [a for a in expr.args if alone(a)]
        rest = [_hoist(a, params, hoisted) for a in expr.args if not alone(a)]
        if fixed:
            rest.append(slot(expr.func(*fixed)))
        return expr.func(*rest)
    return expr.func(*(_hoist(a, params, hoisted) for a in expr.args))


class _Printer(PythonCodePrinter):
    """Python source with bare function names (``sqrt``, not ``math.sqrt``) and ``h[i]``."""

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        return expr.name

    def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
        base, exp = expr.args
        if exp == sp.Rational(1, 2):
            return f"sqrt({self._print(base)})"
        if exp == sp.Rational(-1, 2):
            return f"(1.0 / sqrt({self._print(base)}))"
        if exp == -1:
            return f"(1.0 / {self.parenthesize(base, 1000)})"
        if exp.is_Integer and 2 <= exp <= 4:  # products: pow() costs several multiplications
            b = self.parenthesize(base, 1000)
            return "(" + " * ".join([b] * int(exp)) + ")"
        return super()._print_Pow(expr, rational)


@functools.cache
def dynamics_source(coriolis: bool) -> str:
    """The source of ``prepare`` and ``evaluate`` (see the module docstring).

    Parameters
    ----------
    coriolis : bool
        Whether ``evaluate`` also returns ``C_a`` (the plant needs it, the controller's
        model only ``M_a``).

    Returns
    -------
    str
        Python source defining ``prepare(p)`` and ``evaluate(s11, c11, s21, c21, w1, w2, h)``;
        it calls ``sqrt`` and nothing else, to be bound by the caller's namespace.
    """
    linkage, kin = five_bar().derive(), five_bar_kinematics()
    q = {s.name: s for s in linkage.q}
    s11, c11, s21, c21, w1, w2 = sp.symbols(STATE_ARGUMENTS, real=True)
    t11, t21 = kin.theta_a
    base = {t11: (s11, c11), t21: (s21, c21)}
    # The passive angles' cosines and sines: the unit vectors from the elbows to P.
    (cos12, sin12), (cos22, sin22) = (
        _angle_free(list(kin.passive_directions.row(i)), base) for i in range(2)
    )
    mats = [linkage.M_a, linkage.C_a] if coriolis else [linkage.M_a]
    flat = [e for m in mats for e in m]
    flat = [
        e.xreplace(dict(zip(linkage.dtheta_a, (w1, w2), strict=True)))
        for e in _angle_free(flat, {q["theta11"]: (s11, c11), q["theta21"]: (s21, c21)})
    ]
    # The passive angles' sines and cosines as symbols, so that the elbow geometry is
    # computed once a call and shared by every entry.
    sc = sp.symbols("sin12 cos12 sin22 cos22", real=True)
    flat = _angle_free(flat, {q["theta12"]: (sc[0], sc[1]), q["theta22"]: (sc[2], sc[3])})
    params = frozenset(linkage.parameters)
    hoisted: dict[sp.Expr, sp.Symbol] = {}
    geometry = [_hoist(e, params, hoisted) for e in (sin12, cos12, sin22, cos22)]
    flat = [_hoist(e, params, hoisted) for e in flat]
    return _render(linkage.parameters, hoisted, geometry, flat, sc)


def _render(parameters, hoisted, geometry, outs, sc) -> str:
    """The two functions' text: ``prepare`` computes the ``hoisted`` values (part ->
    ``h[i]``), ``evaluate`` the passive angles' sines and cosines (``geometry``, bound to
    the symbols ``sc``) and then ``outs``; each through common subexpressions."""
    printer = _Printer({"fully_qualified_modules": False})
    lines = ["def prepare(p):"]
    lines += [f"    {s.name} = p[{i}]" for i, s in enumerate(parameters)]
    shared, values = sp.cse(list(hoisted), symbols=sp.numbered_symbols("_p"))
    lines += [f"    {s} = {printer.doprint(e)}" for s, e in shared]
    lines.append(f"    return ({', '.join(printer.doprint(e) for e in values)},)")
    lines.append("")
    lines.append(f"def evaluate({', '.join(STATE_ARGUMENTS)}, h):")
    shared, values = sp.cse(geometry, symbols=sp.numbered_symbols("_g"))
    lines += [f"    {s} = {printer.doprint(e)}" for s, e in shared]
    lines += [f"    {s.name} = {printer.doprint(e)}" for s, e in zip(sc, values, strict=True)]
    shared, values = sp.cse(outs, symbols=sp.numbered_symbols("_x"))
    lines += [f"    {s} = {printer.doprint(e)}" for s, e in shared]
    lines.append(f"    return ({', '.join(printer.doprint(e) for e in values)},)")
    return "\n".join(lines) + "\n"


def rbf_constants(params: IFOTSMCParams) -> tuple:
    """The network's layer as the ports compute it, as our step does (DESIGN §5).

    Every node's centre is one value ``c_j`` in all ``n`` inputs, evenly spaced, so
    ``Psi_j = exp(scale (|z|^2 - 2 c_j sum z + n c_j^2))`` with ``scale = -1 / (2 d^2)``, and
    neighbouring nodes differ by a factor: ``Psi_(a+k) = Psi_(a+k-1) A G_k`` above the middle
    node ``a`` and ``Psi_(a-k) = Psi_(a-k+1) G_k / A`` below, ``A = exp(beta)`` (``beta``
    clipped to +-700) and ``G_k`` constants: two ``exp`` a call.

    Returns
    -------
    tuple
        ``(shared, scale, n, line, a, h, g)``: whether the nodes share the two ``exp``
        (:meth:`~fivebar_smc.toolbox.controllers.rbf.RBFNetwork.shares_exponentials`; else
        each takes its own), ``scale`` (1 / unit²), the inputs ``n``, the centres ``line``
        (shape (nodes,)), the middle node ``a``, the spacing ``h`` and ``g`` (shape (nodes,),
        ``g[k] = G_k``; ``g[0]`` unused).
    """
    net = params.rbf
    line = np.ascontiguousarray(net.centres()[:, 0], float)
    scale = -1.0 / (2 * net.width**2)
    a = len(line) // 2
    h = float(line[1] - line[0]) if len(line) > 1 else 0.0
    shared = bool(net.shares_exponentials())
    # The factors only where the nodes share the exponentials (else they may overflow unused).
    g = np.array([np.exp(scale * net.inputs * h * h * (2 * k - 1)) if shared else 0.0
                  for k in range(len(line))])  # fmt: skip
    return (shared, scale, float(net.inputs), line, a, h, g)


def activations(rbf: tuple, squares, total, exp: Callable, clip: Callable) -> list:
    """The network's activations ``Psi_j`` from ``|z|^2`` and ``sum z`` (:func:`rbf_constants`),
    on scalars or arrays of runs alike.

    Parameters
    ----------
    rbf : tuple
        :func:`rbf_constants`'s.
    squares, total : float or array
        ``|z|^2`` and ``sum z`` of the network's input (units of ``z`` squared, and of ``z``).
    exp, clip : callable
        The array library's ``exp`` and ``clip`` (``numpy``'s, ``jax.numpy``'s).

    Returns
    -------
    list
        One activation per node, each of the shape of ``squares``.
    """
    shared, scale, n_in, line, mid, spacing, g = rbf
    k = line.size
    if not shared:
        return [exp(scale * (squares - 2 * c * total + n_in * c * c)) for c in line]
    c = float(line[mid])
    psi = {mid: exp(scale * (squares - 2 * c * total + n_in * c * c))}
    up = exp(clip(scale * (2 * n_in * c * spacing - 2 * spacing * total), -700.0, 700.0))
    down = 1.0 / up
    for j in range(1, max(mid, k - 1 - mid) + 1):
        if mid + j < k:
            psi[mid + j] = psi[mid + j - 1] * (up * g[j])
        if mid - j >= 0:
            psi[mid - j] = psi[mid - j + 1] * (down * g[j])
    return [psi[j] for j in range(k)]
