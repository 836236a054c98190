"""Stability of each controller's sliding dynamics (DESIGN §5, §7).

For a surface ``s(e)`` we derive, in sympy, the error dynamics on ``s = 0``
(differentiating once where ``s`` holds an integral, so that the integral
disappears), linearise by setting every exponent ``mu = 1`` (``x^[1] = x``),
read the characteristic polynomial by substituting ``e = exp(lambda t)``, and
judge it by the Routh–Hurwitz criterion. python-control gives the poles and
their damping as a cross-check.

The printed IFOTSM surface (4) yields ``lambda^3 + w2 lambda + w1``: no
``lambda^2`` term, so it is never Hurwitz.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # sympy and python-control (which loads SciPy) load when a check runs
    import sympy as sp


@cache
def _symbols():
    """``(t, tau, lambda, e, sig)``: time, the integration variable, the Laplace variable,
    the error ``e(t)`` and the signed power ``sig(x, mu) = |x|^mu sgn(x)``, kept unevaluated
    until linearisation."""
    import sympy as sp

    return (*sp.symbols("t tau lambda"), sp.Function("e"), sp.Function("sig"))


def _linearise(expr: sp.Expr) -> sp.Expr:
    return expr.replace(_symbols()[4], lambda x, mu: x)


@dataclass(frozen=True)
class SlidingDynamics:
    """The sliding dynamics of one surface and their linear stability.

    Attributes
    ----------
    name : str
        Label of the surface, e.g. ``"SMC (40)"``.
    surface_latex, dynamics_latex, polynomial_latex : str
        ``s``, the error dynamics on ``s = 0``, and the characteristic polynomial.
    coefficients : list of float
        Characteristic polynomial, highest power first, at the given gains.
    roots : list of complex
        Roots of the characteristic polynomial (the poles of the linearised dynamics).
    routh_first_column : list of float
        First column of the Routh array.
    stable : bool
        Routh–Hurwitz verdict (all first-column entries positive).
    damping : list of float
        Damping ratio of each pole (python-control).
    """

    name: str
    surface_latex: str
    dynamics_latex: str
    polynomial_latex: str
    coefficients: list[float]
    roots: list[complex]
    routh_first_column: list[float]
    stable: bool
    damping: list[float]

    def as_dict(self) -> dict:
        """JSON-ready (complex roots as [re, im])."""
        d = asdict(self)
        d["roots"] = [[float(r.real), float(r.imag)] for r in self.roots]
        return d


def routh_hurwitz(coefficients: list[float]) -> tuple[bool, list[float]]:
    """Routh–Hurwitz test of a real polynomial (highest power first).

    Parameters
    ----------
    coefficients : list of float
        Coefficients, highest power first; leading zeros are dropped.

    Returns
    -------
    stable : bool
        True if every root has a negative real part: all first-column entries > 0
        (after making the leading coefficient positive). A zero in the first
        column means a root on or across the imaginary axis: not stable.
    first_column : list of float
        First column of the Routh array (up to the zero where it stopped).
    """
    c = np.trim_zeros(np.asarray(coefficients, float), "f")
    if c[0] < 0:
        c = -c
    n = len(c)
    cols = (n + 1) // 2
    rows = [np.zeros(cols), np.zeros(cols)]
    rows[0][: len(c[0::2])] = c[0::2]
    rows[1][: len(c[1::2])] = c[1::2]
    for _ in range(n - 2):
        a, b = rows[-2], rows[-1]
        if b[0] == 0:
            return False, [float(r[0]) for r in rows]
        new = np.zeros(cols)
        for j in range(cols - 1):
            new[j] = (b[0] * a[j + 1] - a[0] * b[j + 1]) / b[0]
        rows.append(new)
    first = [float(r[0]) for r in rows[:n]]
    return bool(all(x > 0 for x in first)), first


def sliding_dynamics(name: str, surface: sp.Expr, gains: dict[sp.Symbol, float]) -> SlidingDynamics:
    """Derive, linearise and judge the dynamics on ``surface = 0``.

    Parameters
    ----------
    name : str
        Label stored in the result.
    surface : sympy.Expr
        ``s`` in terms of ``e(t)``, its derivatives, ``sig(x, mu)`` and integrals over ``tau``.
    gains : dict
        Numeric values of the gain symbols.

    Returns
    -------
    SlidingDynamics
    """
    import control
    import sympy as sp

    t, _, lam, e, _ = _symbols()
    dynamics = surface.diff(t) if surface.has(sp.Integral) else surface
    dynamics = sp.simplify(dynamics.doit())
    linear = _linearise(dynamics)
    poly_expr = sp.simplify(linear.subs(e(t), sp.exp(lam * t)).doit() / sp.exp(lam * t))
    poly = sp.Poly(sp.expand(poly_expr), lam)
    coeffs = [float(c.subs(gains)) for c in poly.all_coeffs()]
    stable, first = routh_hurwitz(coeffs)
    sys = control.tf([1.0], coeffs)
    _, zeta, _ = control.damp(sys, doprint=False)
    return SlidingDynamics(
        name=name,
        surface_latex=sp.latex(surface),
        dynamics_latex=sp.latex(sp.Eq(dynamics, 0)),
        polynomial_latex=sp.latex(poly.as_expr()),
        coefficients=coeffs,
        roots=[complex(r) for r in np.roots(coeffs)],
        routh_first_column=first,
        stable=stable,
        damping=[float(z) for z in zeta],
    )


def controller_surfaces(params: dict[str, dict] | None = None) -> list[SlidingDynamics]:
    """The sliding dynamics of every controller's surface at Table-2 gains (or ``params``).

    Parameters
    ----------
    params : dict of str -> dict, optional
        Overrides of Table 2's gains: ``"ifotsmc"``, ``"smc"``, ``"tsmc"`` map to
        dicts with the keys ``omega1, omega2, mu1, mu2`` / ``alpha`` /
        ``alpha, beta_inv`` (scalars); keys not given keep their defaults
        (``20, 7, 0.5, 0.6`` / ``10`` / ``0.8, 2``). The linearisation sets every
        exponent to 1, so only ``omega1``, ``omega2``, SMC's ``alpha`` and
        ``beta_inv`` change the polynomials.

    Returns
    -------
    list of SlidingDynamics
        The printed IFOTSM surface (4), the full-order surface, SMC's (40) and
        TSMC's (47), in that order.
    """
    p = {"ifotsmc": {"omega1": 20.0, "omega2": 7.0, "mu1": 0.5, "mu2": 0.6},
         "smc": {"alpha": 10.0}, "tsmc": {"alpha": 0.8, "beta_inv": 2.0}}  # fmt: skip
    for k, v in (params or {}).items():
        p[k] = {**p[k], **v}
    import sympy as sp

    t, tau, _, e, sig = _symbols()
    w1, w2, m1, m2, a = sp.symbols("omega_1 omega_2 mu_1 mu_2 alpha", positive=True)
    b = sp.Symbol(r"\beta^{-1}", positive=True)
    E = e(t)
    integrand = (w1 * sig(e(tau), m1) + w2 * sig(e(tau).diff(tau), m2)).subs(tau, tau)
    printed = E.diff(t, 2) + sp.Integral(integrand, (tau, 0, t))
    full = E.diff(t, 2) + w2 * sig(E.diff(t), m2) + w1 * sig(E, m1)
    gi = {w1: p["ifotsmc"]["omega1"], w2: p["ifotsmc"]["omega2"]}
    return [
        sliding_dynamics("IFOTSM, printed (4)", printed, gi),
        sliding_dynamics("full-order TSM (Feng, Han & Yu)", full, gi),
        sliding_dynamics("SMC (40)", E.diff(t) + a * E, {a: p["smc"]["alpha"]}),
        sliding_dynamics("NFTSM (47)", E + b * sig(E.diff(t), a), {b: p["tsmc"]["beta_inv"]}),
    ]
