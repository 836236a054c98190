"""Integral full-order terminal sliding-mode control: the paper's method and its baseline.

* :class:`IFOTSMC` — ARBFNN-IFOTSMC, (22)-(26): the model term F is learned by an
  RBF network, ``F_hat = int theta_hat^T Psi dt``, ``theta_hat_dot = kappa^-1 Psi s^T``,
  and the switching gain adapts, ``Pi_hat_dot = gamma^-1 |s|``.
* :class:`IFOTSMCModel` — Theorem 1, (8)-(10): the controller's model gives F, the
  switching gain is the fixed ``Xi``; the baseline that shows what the network adds.

Both share ``u = -Q^-1 (u_eq + u_sw)``, ``u_sw_dot = (gain + varpi) sgn(s)`` and the surface:

* ``surface="printed"`` (4): ``s = e_ddot + int (w1 e^[mu1] + w2 e_dot^[mu2]) dt`` and
  ``u_eq = F - xd_ddot + int (...) dt``. On ``s = 0`` this gives
  ``e''' = -w1 e^[mu1] - w2 e_dot^[mu2]``, characteristic polynomial
  ``l^3 + w2 l + w1`` for mu = 1: no ``l^2`` term, never Hurwitz (DESIGN §5).
* ``surface="full-order"`` (Feng, Han & Yu, Automatica 2014): ``s = e_ddot +
  w2 e_dot^[mu2] + w1 e^[mu1]``, ``u_eq = F - xd_ddot + w2 e_dot^[mu2] + w1 e^[mu1]``;
  its sliding dynamics converge in finite time for ``mu2 = 2 mu1 / (1 + mu1)``.

With the model exact, either surface gives ``s = D - u_sw`` (11), so ``s`` is
driven to zero by ``u_sw`` alone; ``u_sw0`` sets its initial value.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np

from ..errors import InputError
from .adaptation import Adaptation, gain_rate, used_gain, used_weights, weight_rate
from .base import (
    ControlContext,
    Controller,
    check_full_order_exponents,
    require_length,
    require_positive,
    sig,
)
from .rbf import RBFNetwork, network_input

SURFACES = ("printed", "full-order")


@dataclass(frozen=True)
class SurfaceParams:
    """The integral full-order terminal surface's gains and exponents (Table 2)."""

    surface: Literal["printed", "full-order"] = "full-order"
    omega1: float = 20.0
    omega2: float = 7.0
    mu1: float = 0.5
    mu2: float = 0.6
    varpi: float = 0.1
    u_sw0: tuple[float, ...] = ()

    def check(self, name: str) -> None:
        if self.surface not in SURFACES:
            raise InputError(
                f"{name}: surface={self.surface!r}: allowed {', '.join(map(repr, SURFACES))}"
            )
        require_positive(
            name,
            omega1=self.omega1,
            omega2=self.omega2,
            mu1=self.mu1,
            mu2=self.mu2,
            varpi=self.varpi,
        )
        if self.u_sw0:
            for v in self.u_sw0:
                if not np.isfinite(v):
                    raise InputError(f"{name}: u_sw0={self.u_sw0!r}: must be finite")
        check_full_order_exponents(name, self.mu1, self.mu2)


def surface_term(p: SurfaceParams, e: ca.SX, de: ca.SX, integral: ca.SX | None) -> ca.SX:
    """What ``s`` adds to ``e_ddot`` and ``u_eq`` adds to ``F - xd_ddot``."""
    if p.surface == "printed":
        return integral
    return p.omega2 * sig(de, p.mu2) + p.omega1 * sig(e, p.mu1)


def integral_rate(p: SurfaceParams, e: ca.SX, de: ca.SX) -> ca.SX:
    """``w1 e^[mu1] + w2 e_dot^[mu2]``, the integrand of the printed surface."""
    return p.omega1 * sig(e, p.mu1) + p.omega2 * sig(de, p.mu2)


#: The fields and checks every IFOTSMC parameter class shares (:class:`SurfaceParams`),
#: written once and put into each class's docstring by :func:`_surface_doc`.
_SURFACE_FIELDS = """Units: ``s``, ``u_eq`` and ``u_sw`` are accelerations (rad/s²), ``u`` is
torque (N m). ``omega1`` and ``omega2`` carry the units that make their terms
rad/s² (rad/s³ inside the printed surface's integral): s^-2 and s^-1 (s^-3
and s^-2) for ``mu = 1``.

Attributes
----------
surface : {"printed", "full-order"}
    ``"printed"``: the published surface (4),
    ``s = e_ddot + int (omega1 e^[mu1] + omega2 e_dot^[mu2]) dt``, whose sliding
    dynamics are never Hurwitz; ``"full-order"`` (default): Feng, Han & Yu's
    ``s = e_ddot + omega2 e_dot^[mu2] + omega1 e^[mu1]`` (see the module docstring).
omega1 : float
    omega_1 > 0, gain of the position-error term ``e^[mu1]``; 20.
omega2 : float
    omega_2 > 0, gain of the velocity-error term ``e_dot^[mu2]``; 7.
mu1 : float
    mu_1 > 0, exponent of the position-error term; finite-time convergence
    needs ``0 < mu1 < 1``; 0.5.
mu2 : float
    mu_2 > 0, exponent of the velocity-error term; the surface's theorem needs
    ``mu2 = 2 mu1 / (1 + mu1)`` (2/3 for ``mu1 = 0.5``); 0.6 as Table 2 prints.
varpi : float
    varpi > 0 of the switching law ``u_sw_dot = (gain + varpi) sgn(s)`` and of
    the claimed bound ``V_dot <= -varpi |s|`` (rad/s³); 0.1.
u_sw0 : tuple of float
    Initial switching term ``u_sw(0)``, one entry per joint (rad/s²), finite;
    empty (default): zeros. Its length is checked against the joints when the
    controller's states are built.
"""
_SURFACE_CHECKS = """Raises
------
InputError
    An unknown surface, a gain or exponent that is not a finite number > 0, or
    a ``u_sw0`` entry that is not finite.

Warns
-----
TheoryWarning
    ``mu1`` outside (0, 1), or ``mu2`` other than ``2 mu1 / (1 + mu1)``: the
    default ``mu2 = 0.6`` warns.
"""


def _surface_doc(cls: type) -> type:
    for mark, text in (
        ("{surface_fields}", _SURFACE_FIELDS),
        ("{surface_checks}", _SURFACE_CHECKS),
    ):
        cls.__doc__ = cls.__doc__.replace(f"    {mark}", textwrap.indent(text, "    ").rstrip())
    return cls


@_surface_doc
@dataclass(frozen=True)
class IFOTSMCParams(SurfaceParams):
    """ARBFNN-IFOTSMC: surface, ``varpi``, ``gamma`` (25), ``kappa`` (26) and the network.

    The gains' defaults are the paper's Table 2. The switching law is (24),
    ``u_sw_dot = (Pi_hat + varpi) sgn(s)``.

    {surface_fields}
    gamma : float
        gamma > 0 of the gain adaptation ``Pi_hat_dot = gamma^-1 |s|`` (25) (s²);
        0.05. A smaller ``gamma`` makes the switching gain grow faster.
    kappa : float
        kappa > 0 of the weight adaptation ``theta_hat_dot = kappa^-1 Psi s^T`` (26)
        (s²); 0.5, Table 2's ``0.5 I`` as one scalar for every node.
    rbf : RBFNetwork
        The network whose output ``F_hat = int theta_hat^T Psi dt`` (18) replaces
        the model term F (default: 10 inputs, 7 hidden nodes).
    adaptation : Adaptation
        Robust modifications of the adaptive laws (sigma- and e-modification, a dead zone,
        projection, a decreasing gain inside a band); all off by default, the law as printed
        (:mod:`~fivebar_smc.toolbox.controllers.adaptation`). ``--set adaptation.sigma=0.01``.

    {surface_checks}"""

    gamma: float = 0.05
    kappa: float = 0.5
    rbf: RBFNetwork = field(default=RBFNetwork())  # frozen: one value, checked once
    adaptation: Adaptation = field(default_factory=Adaptation)

    def __post_init__(self) -> None:
        self.check("ifotsmc")
        require_positive("ifotsmc", gamma=self.gamma, kappa=self.kappa)


@_surface_doc
@dataclass(frozen=True)
class IFOTSMCModelParams(SurfaceParams):
    """Model-based IFOTSMC (Theorem 1): surface, ``varpi`` and the fixed gain ``Xi``.

    The surface's defaults are those of :class:`IFOTSMCParams` (Table 2); the
    switching law is (10), ``u_sw_dot = (Xi + varpi) sgn(s)``.

    {surface_fields}
    Xi : float
        Xi > 0, the assumed bound ``|D_dot| <= Xi`` (3) on the rate of the lumped
        disturbance, used as the fixed switching gain (rad/s³); 5 (Table 2's value
        for RBFNN-TSMC).

    {surface_checks}"""

    Xi: float = 5.0

    def __post_init__(self) -> None:
        self.check("ifotsmc-model")
        require_positive("ifotsmc-model", Xi=self.Xi)


class _IFOTSMCBase(Controller):
    params: SurfaceParams

    @property
    def surface(self) -> str:  # type: ignore[override]
        return self.params.surface

    @property
    def lyapunov_varpi(self) -> float:
        """Theorems 1 and 2 claim ``V_dot <= -varpi |s|`` (14), (34)."""
        return self.params.varpi

    def initial_state(self, n: int) -> np.ndarray:
        z = np.zeros(sum(self.state_sizes(n).values()))
        if self.params.u_sw0:
            require_length(self.name, "u_sw0", self.params.u_sw0, n)
            k = list(self.state_sizes(n)).index("u_sw")
            start = sum(list(self.state_sizes(n).values())[:k])
            z[start : start + n] = self.params.u_sw0
        return z

    def _integral(self, parts: dict) -> ca.SX | None:
        return parts.get("integral")

    def _u(self, c: ControlContext, F_hat: ca.SX, parts: dict) -> ca.SX:
        term = surface_term(self.params, c.e, c.de, self._integral(parts))
        u_eq = F_hat - c.ddtheta_d + term
        return -c.model.Q_inv_times(c.theta, c.dtheta, u_eq + parts["u_sw"])

    def _s(self, c: ControlContext, ddtheta: ca.SX, parts: dict) -> ca.SX:
        return (ddtheta - c.ddtheta_d) + surface_term(self.params, c.e, c.de, self._integral(parts))


@dataclass(frozen=True)
class IFOTSMC(_IFOTSMCBase):
    """ARBFNN-IFOTSMC (22)-(26); see the module docstring.

    States per joint: ``F_hat``, the network weights ``theta_hat`` (``rbf.nodes``
    per joint), ``u_sw``, ``Pi_hat`` and, on the printed surface, the integral.

    Parameters
    ----------
    params : IFOTSMCParams
        Gains, surface and network (default: Table 2).
    name : str
        Label in results, reports and error messages (default ``"ifotsmc"``).
    """

    params: IFOTSMCParams = field(default_factory=IFOTSMCParams)
    name: str = "ifotsmc"

    def state_sizes(self, n: int) -> dict[str, int]:
        sizes = {"F_hat": n, "theta_hat": self.params.rbf.nodes * n, "u_sw": n, "Pi_hat": n}
        if self.params.surface == "printed":
            sizes["integral"] = n
        return self.params.adaptation.with_states(sizes)  # the options' values, constant states

    def initial_state(self, n: int) -> np.ndarray:
        return self.params.adaptation.with_initial_values(super().initial_state(n))

    def control(self, c: ControlContext) -> ca.SX:
        parts = self.split(c.z, c.theta.numel())
        return self._u(c, parts["F_hat"], parts)

    def update(self, c: ControlContext, u: ca.SX, ddtheta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        p, n = self.params, c.theta.numel()
        a = p.adaptation  # robust options; with none set, every rate is the paper's
        parts = self.split(c.z, n)
        v = parts.get("adaptation")  # the options' values (constant states), if any is on
        s = self._s(c, ddtheta, parts)
        zin = network_input(c.e, c.de, c.theta_d, c.dtheta_d, c.ddtheta_d)
        weights, gain = used_weights(a, parts["theta_hat"], v), used_gain(a, parts["Pi_hat"], v)
        rates = {
            "F_hat": p.rbf.output(weights, zin, n),  # (18)
            "theta_hat": weight_rate(
                a, parts["theta_hat"], p.rbf.weight_rate(zin, s, p.kappa), s, v
            ),  # (26)
            "u_sw": (gain + p.varpi) * ca.sign(s),  # (24)
            "Pi_hat": gain_rate(a, parts["Pi_hat"], ca.fabs(s) / p.gamma, s, v),  # (25)
        }
        if v is not None:
            rates["adaptation"] = ca.SX.zeros(v.numel())
        if p.surface == "printed":
            rates["integral"] = integral_rate(p, c.e, c.de)
        zdot = ca.vertcat(*[rates[k] for k in self.state_sizes(n)])
        signals = {
            "s": s,
            "u_sw": parts["u_sw"],
            "F_hat": parts["F_hat"],
            "Pi_hat": gain,
            "theta_hat_norm": ca.norm_fro(weights),
        }
        return zdot, signals


@dataclass(frozen=True)
class IFOTSMCModel(_IFOTSMCBase):
    """Model-based IFOTSMC, Theorem 1 (8)-(10), with the controller's model as F.

    States per joint: ``u_sw`` and, on the printed surface, the integral.

    Parameters
    ----------
    params : IFOTSMCModelParams
        Gains, surface and ``Xi`` (default: Table 2).
    name : str
        Label in results, reports and error messages (default ``"ifotsmc-model"``).
    """

    params: IFOTSMCModelParams = field(default_factory=IFOTSMCModelParams)
    name: str = "ifotsmc-model"

    def state_sizes(self, n: int) -> dict[str, int]:
        sizes = {"u_sw": n}
        if self.params.surface == "printed":
            sizes["integral"] = n
        return sizes

    def control(self, c: ControlContext) -> ca.SX:
        parts = self.split(c.z, c.theta.numel())
        return self._u(c, c.model.F(c.theta, c.dtheta), parts)

    def update(self, c: ControlContext, u: ca.SX, ddtheta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        p, n = self.params, c.theta.numel()
        parts = self.split(c.z, n)
        s = self._s(c, ddtheta, parts)
        rates = {"u_sw": (p.Xi + p.varpi) * ca.sign(s)}  # (10)
        if p.surface == "printed":
            rates["integral"] = integral_rate(p, c.e, c.de)
        zdot = ca.vertcat(*[rates[k] for k in self.state_sizes(n)])
        return zdot, {"s": s, "u_sw": parts["u_sw"], "F_hat": c.model.F(c.theta, c.dtheta)}
