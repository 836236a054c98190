"""The super-twisting algorithm (STA): a continuous second-order sliding-mode law.

Levant's super-twisting algorithm (Levant 1993) on a velocity-level sliding
variable, with the controller's model compensated; per joint ``i``:

* (STA-1) sliding variable ``s = e_dot + lam e``, ``e = theta - theta_d`` (rad/s);
* (STA-2) control acceleration ``v = xd_ddot - lam e_dot - k1 |s|^(1/2) sgn(s) + w``;
* (STA-3) integral term ``w_dot = -k2 sgn(s)``;
* (STA-4) torque ``u = Q^-1 (v - F)`` from the controller's model
  ``x_ddot = F + Q u`` (``ctx.model``), i.e. ``u = -Q^-1 (u_eq + u_sw)`` with
  ``u_eq = F - xd_ddot + lam e_dot`` and ``u_sw = k1 |s|^(1/2) sgn(s) - w``, the
  sign convention of the other laws. The signals are ``s``, this ``u_sw`` and
  ``F_hat = F``.

The discontinuity ``sgn(s)`` acts on ``w_dot`` only, so ``u`` is continuous in
time (Hölder of order 1/2, not Lipschitz, where ``s`` crosses zero): the STA's
advantage over the first-order laws, whose ``u`` switches with ``sgn(s)``.

Closed loop. The plant's acceleration is ``x_ddot = v + Delta``, ``Delta``
lumping what the model misses (its errors in F and Q, friction, disturbance).
With ``x = w + Delta``, per joint,

``s_dot = -k1 |s|^(1/2) sgn(s) + x``,  ``x_dot = -k2 sgn(s) + Delta_dot``,

Moreno & Osorio's perturbed STA with ``rho1 = 0`` and ``rho2 = Delta_dot``. On
the exact model (``Delta = 0``) ``s`` and ``w`` reach zero in finite time; then
``e_dot = -lam e`` and ``e`` decays as ``exp(-lam t)``.

Finite-time convergence. Suppose ``|Delta_dot(t)| <= L`` for all t, per joint (a
perturbation with a Lipschitz bound L, rad/s³). Then ``s = s_dot = 0`` is reached
in finite time and kept if either sufficient condition holds:

* Levant's, as widely quoted for the unit-gain STA (Levant 1998, for the robust
  differentiator; Levant 1993 gives the control form with bounds on an uncertain
  control gain): ``k2 > L`` and ``k1^2 >= 4 L (k2 + L) / (k2 - L)``;
* Moreno & Osorio's (2008, 2012), for ``|rho1| <= delta1 |s|^(1/2)`` and
  ``|rho2| <= delta2``: ``k1 > 2 delta1`` and
  ``k2 > k1 (5 delta1 k1 + 6 delta2 + 4 (delta1 + delta2 / k1)^2) / (2 (k1 - 2 delta1))``;
  here ``delta1 = 0``, ``delta2 = L``: ``k2 > 3 L + 2 L^2 / k1^2``.

Moreno & Osorio's Lyapunov function is the quadratic form

``V = zeta^T P zeta``,  ``zeta = (|s|^(1/2) sgn(s), x)``,
``P = 1/2 [[4 k2 + k1^2, -k1], [-k1, 2]]``,

i.e. ``V = 2 k2 |s| + x^2 / 2 + (k1 |s|^(1/2) sgn(s) - x)^2 / 2``: continuous,
positive definite, differentiable except where ``s = 0``. Along solutions
``zeta_dot = |zeta_1|^-1 A zeta`` with ``A = [[-k1 / 2, 1/2], [-(k2 - omega), 0]]``,
``omega = sgn(s) Delta_dot`` in ``[-L, L]``, so
``V_dot = -|zeta_1|^-1 zeta^T Q zeta`` with ``Q = -(A^T P + P A)``. Where Q is
positive definite for every such omega (both ends of the interval suffice: Q is
affine in omega), ``V_dot <= -gamma V^(1/2)`` with
``gamma = min_omega lambda_min(Q) lambda_min(P)^(1/2) / lambda_max(P)``, and V
reaches zero before ``T = 2 V(0)^(1/2) / gamma``. For this P, Q is positive
definite for all ``|omega| <= L`` exactly when ``k2 > L + 2 L^2 / k1^2`` (the
determinant of Q at ``omega = -L`` is ``(k1^2 k2 - L k1^2 - 2 L^2) / 2``); each
published condition above implies it (checked in this module's tests).

What the theorem does not cover here, so no bound is claimed (``lyapunov_varpi``
is None):

* ``Delta`` is not an external signal. Where the model's inertia is wrong (the
  scenarios' ``r_hat = 0.9 r``), ``Delta`` contains ``(Q M_hat - I) v``, so
  ``Delta_dot`` depends on the law itself (including the unbounded derivative of
  ``|s|^(1/2)`` at ``s = 0``): ``|Delta_dot| <= L`` is an assumption about the
  closed loop, not verified for this plant. Levant (1993) treats a control gain
  known only within bounds; that analysis is not reproduced here.
* The joints are coupled through ``Q M_hat``; each joint's STA treats the other's
  influence as part of ``Delta``.
* Coulomb friction ``sgn(theta_dot)`` (the ``paper`` scenario) and the step
  disturbance make ``Delta`` jump: ``Delta_dot`` is unbounded at those instants,
  outside the Lipschitz class. After a jump the integral term ``w`` re-acquires
  ``-Delta`` at the rate ``k2``.

Sources: A. Levant, "Sliding order and sliding accuracy in sliding mode control",
Int. J. Control 58(6):1247-1263, 1993; A. Levant, "Robust exact differentiation
via sliding mode technique", Automatica 34(3):379-384, 1998; J. A. Moreno and
M. Osorio, "A Lyapunov approach to second-order sliding mode controllers and
observers", 47th IEEE Conference on Decision and Control, 2008; J. A. Moreno and
M. Osorio, "Strict Lyapunov functions for the super-twisting algorithm", IEEE
Trans. Automatic Control 57(4):1035-1040, 2012.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import InputError
from .base import (
    ControlContext,
    Controller,
    per_joint,
    require_length,
    require_positive,
    sig,
)


@dataclass(frozen=True)
class STAParams:
    """Gains of the super-twisting law (STA-1)-(STA-3), one entry per joint.

    Units: ``s`` is a rate (rad/s); ``s_dot``, ``v`` and ``w`` are accelerations
    (rad/s²); ``u`` is torque (N m). Every tuple's length is checked against the
    joints when the controller's states are built.

    Defaults, designed for a perturbation rate ``L = 250`` rad/s³ per joint. With
    these gains, after the first second, ``|Delta_dot|`` (by differences at the
    1 ms step) peaks near 220 rad/s³ on ``paper`` with its Coulomb friction and
    disturbance step removed (viscous friction and model error, the Lipschitz
    part), and near 60 rad/s³ on ``nominal``; part of it is the model's inertia
    error times the law's own ``w_dot = -k2 sgn(s)`` (module docstring), so L is
    not independent of the gains.
    ``k2 = 4 L = 1000`` meets Moreno & Osorio's ``k2 > 3 L + 2 L^2 / k1^2 = 800``,
    and ``k1 = 50`` Levant's ``k1^2 >= 4 L (k2 + L) / (k2 - L) = 1667`` (module
    docstring). ``lam = 10`` is Table 2's surface slope ``alpha`` of RBFNN-SMC.

    Attributes
    ----------
    lam : tuple of float
        lam > 0, slope of the surface ``s = e_dot + lam e`` (STA-1) (1/s); (10, 10).
        On ``s = 0`` the error decays as ``exp(-lam t)``.
    k1 : tuple of float
        k1 > 0, gain of the continuous term ``-k1 |s|^(1/2) sgn(s)`` of ``v``
        (STA-2) (rad^(1/2) s^(-3/2)); (50, 50).
    k2 : tuple of float
        k2 > 0, gain of the integral term ``w_dot = -k2 sgn(s)`` (STA-3) (rad/s³);
        (1000, 1000). Both convergence conditions need ``k2 > L``.
    w0 : tuple of float
        Initial integral term ``w(0)``, one entry per joint (rad/s²), finite;
        empty (default): zeros.

    Raises
    ------
    InputError
        A gain that is not a finite number > 0, a ``w0`` entry that is not a
        finite number, or a field that is not a sequence of numbers.
    """

    lam: tuple[float, ...] = (10.0, 10.0)
    k1: tuple[float, ...] = (50.0, 50.0)
    k2: tuple[float, ...] = (1000.0, 1000.0)
    w0: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for key in ("lam", "k1", "k2", "w0"):
            value = getattr(self, key)
            if not isinstance(value, tuple | list):
                raise InputError(
                    f"sta: {key}={value!r}: needs a sequence of numbers, one per joint"
                )
            object.__setattr__(self, key, tuple(value))
        require_positive("sta", lam=self.lam, k1=self.k1, k2=self.k2)
        for v in self.w0:
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise InputError(f"sta: w0={self.w0!r}: must be finite numbers")


@dataclass(frozen=True)
class STA(Controller):
    """Super-twisting control with the controller's model compensated; see the
    module docstring for the law and its convergence conditions.

    States per joint: the integral term ``w`` (rad/s²).

    Parameters
    ----------
    params : STAParams
        Surface slope, gains and ``w(0)`` (default: ``lam = 10``, ``k1 = 50``,
        ``k2 = 1000`` per joint).
    name : str
        Label in results, reports and error messages (default ``"sta"``).
    """

    params: STAParams = field(default_factory=STAParams)
    name: str = "sta"

    @property
    def lyapunov_varpi(self) -> None:
        """None: the paper's bound ``V_dot <= -varpi |s|`` is not this law's claim."""
        return None

    def state_sizes(self, n: int) -> dict[str, int]:
        for key in ("lam", "k1", "k2"):
            require_length(self.name, key, getattr(self.params, key), n)
        if self.params.w0:
            require_length(self.name, "w0", self.params.w0, n)
        return {"w": n}

    def initial_state(self, n: int) -> np.ndarray:
        sizes = self.state_sizes(n)
        return np.asarray(self.params.w0, float) if self.params.w0 else np.zeros(sizes["w"])

    def _terms(self, c: ControlContext) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """``s``, ``u_sw``, ``u_eq`` and the model's F at the context's state."""
        p = self.params
        w = self.split(c.z, c.theta.numel())["w"]
        s = c.de + per_joint(p.lam) * c.e
        u_sw = per_joint(p.k1) * sig(s, 0.5) - w
        F = c.model.F(c.theta, c.dtheta)
        u_eq = F - c.ddtheta_d + per_joint(p.lam) * c.de
        return s, u_sw, u_eq, F

    def control(self, c: ControlContext) -> ca.SX:
        _, u_sw, u_eq, _ = self._terms(c)
        # u = Q^-1 (v - F), v = xd_ddot - lam e_dot - k1 |s|^(1/2) sgn(s) + w
        return -c.model.Q_inv_times(c.theta, c.dtheta, u_eq + u_sw)

    def update(self, c: ControlContext, u: ca.SX, ddtheta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        s, u_sw, _, F = self._terms(c)
        w_dot = -per_joint(self.params.k2) * ca.sign(s)
        return w_dot, {"s": s, "u_sw": u_sw, "F_hat": F}
