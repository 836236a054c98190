"""Computed-torque control (inverse dynamics with PD or PID): the model-based baseline.

The law, on the controllers' model ``x_ddot = F(x) + Q(x) u`` (:class:`ControlModel`),
with ``e = theta - theta_d`` and, per joint, gains ``Kp``, ``Kd`` and ``Ki``::

    a = xd_ddot - Kd e_dot - Kp e - Ki int e dt      (outer loop: the commanded acceleration)
    u = Q^-1 (a - F)                                 (inner loop: the model's inverse)

For a mechanism, ``Q^-1 = M_hat`` and ``F = -M_hat^-1 C_hat theta_dot``, so
``u = M_hat a + C_hat theta_dot``: the model's inverse dynamics at the commanded
acceleration (Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, Wiley
2006, §8.3, "Inverse Dynamics"; Siciliano, Sciavicco, Villani & Oriolo, *Robotics:
Modelling, Planning and Control*, Springer 2009, §8.5.2, "Inverse dynamics control").

Exact model (``M_hat = M``, ``C_hat = C``, no friction, no disturbance).
    The plant's acceleration is ``a`` itself, so every joint obeys the linear error
    equation ``e_ddot + Kd e_dot + Kp e = 0`` (with ``Ki = 0``), exponentially stable
    for ``Kp, Kd > 0`` (SHV 2006 §8.3; Siciliano et al. 2009 §8.5.2). A Lyapunov
    function, per joint, is ``V = 1/2 x^T P x`` with ``x = (e, e_dot)`` and ``P`` the
    solution of ``A^T P + P A = -I`` for ``A = [[0, 1], [-Kp, -Kd]]``
    (:func:`pd_lyapunov_matrix`)::

        P = [[(1 + Kp) / (2 Kd) + Kd / (2 Kp),  1 / (2 Kp)],
             [1 / (2 Kp),                      (1 + Kp) / (2 Kp Kd)]]

    ``P > 0`` exactly when ``Kp, Kd > 0``, and ``V_dot = -|x|^2 / 2 <= -V / lambda_max(P)``:
    exponential convergence at rate at least ``1 / (2 lambda_max(P))`` in ``|x|``
    (Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall 2002, Theorem 4.6 and
    Theorem 4.10). With ``Ki > 0`` the error obeys
    ``e''' + Kd e_ddot + Kp e_dot + Ki e = 0``, Hurwitz exactly when
    ``0 < Ki < Kp Kd`` (Routh-Hurwitz); a ``Ki >= Kp Kd`` warns.

Model error (here ``r_hat = 0.9 r``, unmodelled friction, the disturbance step).
    The error equation becomes ``e_ddot + Kd e_dot + Kp e = eta`` with
    ``eta = (M^-1 M_hat - I) a + M^-1 (C_hat - C) theta_dot - M^-1 (f - d)``
    (SHV 2006 §8.4.1, "Robust inverse dynamics"). No longer exact; if ``eta`` is bounded,
    ``|eta| <= gamma |x| + delta`` with ``gamma < 1 / (2 |P B|)`` (B = (0, 1)), the
    perturbed exponentially stable system is uniformly ultimately bounded with an
    ultimate bound proportional to ``delta`` (Khalil 2002, §9.2, Lemma 9.2; SHV 2006
    §8.4.1; Siciliano et al. 2009 §8.5.3). Larger gains shrink the bound; the
    integral action removes the constant part of ``eta`` (e.g. a torque step seen
    through a slowly varying ``M^-1``). No finite-time or exact tracking is claimed:
    :attr:`CTC.lyapunov_varpi` is None.

The signals a loop reports (:mod:`fivebar_smc.toolbox.sim.closed_loop`):

* ``s = e_dot + (Kp e + Ki int e dt) / Kd`` (rad/s) per joint: the PD (PID) feedback
  divided by ``Kd``, so that ``a = xd_ddot - Kd s`` and ``u = -Q^-1 (F - xd_ddot + Kd s)``,
  the structure of the sliding-mode laws' ``u_eq + K_V s`` without a switching term.
  ``s = 0`` is the line ``e_dot = -(Kp / Kd) e`` (``Ki = 0``), first-order decay at
  ``Kp / Kd`` (``omega_n / 2`` for the critically damped defaults); it is a
  *sliding-like* signal for comparison only: nothing drives ``s`` to zero in finite time.
* ``u_sw = 0``: there is no switching term.
* ``F_hat``: the model's ``F(theta, theta_dot)``.

>>> from fivebar_smc.toolbox.controllers.ctc import CTC, CTCParams
>>> CTC().params
CTCParams(Kp=(900.0, 900.0), Kd=(60.0, 60.0), Ki=(0.0, 0.0))
>>> CTC(params=CTCParams(Ki=(9000.0, 9000.0))).state_sizes(2)
{'integral': 2}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import InputError
from ..storage.records import joint_values
from .base import (
    ControlContext,
    Controller,
    per_joint,
    require_length,
    require_positive,
    warn_theory,
)

#: Natural frequency (rad/s) of the default critically damped error dynamics: 30 rad/s
#: (4.8 Hz, ~200 samples per period at the 1 ms step; RK4's ``h lambda = 0.03``).
OMEGA_N = 30.0


def pd_lyapunov_matrix(Kp: float, Kd: float) -> np.ndarray:
    """``P`` solving ``A^T P + P A = -I`` for ``A = [[0, 1], [-Kp, -Kd]]`` (one joint).

    ``V = 1/2 x^T P x``, ``x = (e, e_dot)``, gives ``V_dot = -|x|^2 / 2`` along
    ``e_ddot + Kd e_dot + Kp e = 0`` (see the module docstring).

    Parameters
    ----------
    Kp : float
        Proportional gain (1/s²), > 0.
    Kd : float
        Derivative gain (1/s), > 0.

    Returns
    -------
    ndarray, shape (2, 2)
        Symmetric and positive definite (units: ``P[0, 0]`` s, ``P[0, 1]`` s², ``P[1, 1]`` s³).

    Raises
    ------
    InputError
        ``Kp`` or ``Kd`` not a finite number > 0 (then no such ``P > 0`` exists).
    """
    require_positive("ctc", Kp=Kp, Kd=Kd)
    return np.array(
        [
            [(1 + Kp) / (2 * Kd) + Kd / (2 * Kp), 1 / (2 * Kp)],
            [1 / (2 * Kp), (1 + Kp) / (2 * Kp * Kd)],
        ]
    )


@dataclass(frozen=True)
class CTCParams:
    """Computed-torque gains, one entry per joint.

    Defaults: the critically damped pair ``Kp = omega_n²``, ``Kd = 2 omega_n`` at
    ``omega_n = 30 rad/s`` (:data:`OMEGA_N`), no integral action. Units: ``s`` is a
    rate (rad/s); ``Kd s`` and every feedback term are accelerations (rad/s²).

    Attributes
    ----------
    Kp : tuple of float
        Proportional gains, each > 0 (1/s²); (900, 900). With ``Kd`` they set the
        exact-model error dynamics ``e_ddot + Kd e_dot + Kp e = 0``: natural
        frequency ``sqrt(Kp)`` (rad/s).
    Kd : tuple of float
        Derivative gains, each > 0 (1/s); (60, 60). Damping ratio
        ``Kd / (2 sqrt(Kp))``: 1 by default.
    Ki : tuple of float
        Integral gains on ``int e dt``, each >= 0 (1/s³); (0, 0): no integral
        action and no controller state. With any entry > 0 the controller carries
        ``int e dt`` (n states) and the error obeys
        ``e''' + Kd e_ddot + Kp e_dot + Ki e = 0``, Hurwitz for ``Ki < Kp Kd``.

    The lengths are checked against the joints when the controller's states are
    built (:meth:`CTC.state_sizes`).

    Raises
    ------
    InputError
        A ``Kp`` or ``Kd`` entry that is not a finite number > 0, a ``Ki`` entry that
        is not a finite number >= 0, a gain that is not a tuple or list, or
        ``Kp``, ``Kd`` and ``Ki`` of different lengths.

    Warns
    -----
    TheoryWarning
        ``Ki >= Kp Kd`` on some joint: the exact-model error dynamics are not
        Hurwitz (Routh-Hurwitz), exponential stability is lost.
    """

    Kp: tuple[float, ...] = (OMEGA_N**2, OMEGA_N**2)
    Kd: tuple[float, ...] = (2 * OMEGA_N, 2 * OMEGA_N)
    Ki: tuple[float, ...] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for key in ("Kp", "Kd", "Ki"):
            value = getattr(self, key)
            if not isinstance(value, tuple | list):
                raise InputError(f"ctc: {key}={value!r}: needs one number per joint")
            object.__setattr__(self, key, tuple(value))
        require_positive("ctc", Kp=self.Kp, Kd=self.Kd)
        for v in self.Ki:
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v < 0
            ):
                raise InputError(f"ctc: Ki={self.Ki!r}: must be a finite number >= 0")
        # One value (or values all equal) serves every joint (for_joints); the others must agree.
        joints = max(len(self.Kp), len(self.Kd), len(self.Ki))
        gains = [joint_values(f"ctc: {k}", getattr(self, k), joints) for k in ("Kp", "Kd", "Ki")]
        for j, (kp, kd, ki) in enumerate(zip(*gains, strict=True)):
            if ki >= kp * kd:
                warn_theory(
                    "ctc",
                    f"Ki[{j}]={ki!r} >= Kp[{j}] Kd[{j}] = {kp * kd:.6g}: the error dynamics "
                    "e''' + Kd e'' + Kp e' + Ki e = 0 are not Hurwitz (Routh-Hurwitz)",
                )

    @property
    def integral(self) -> bool:
        """Whether the law has integral action (some ``Ki > 0``)."""
        return any(k > 0 for k in self.Ki)


@dataclass(frozen=True)
class CTC(Controller):
    """Computed-torque control ``u = Q^-1 (xd_ddot - Kd e_dot - Kp e - Ki int e dt - F)``;
    see the module docstring.

    States: none, or ``integral`` (``int e dt``, n entries, rad s) when some ``Ki > 0``.

    Parameters
    ----------
    params : CTCParams
        Gains (default: critically damped at ``omega_n = 30 rad/s``, ``Ki = 0``).
    name : str
        Label in results, reports and error messages (default ``"ctc"``).
    """

    params: CTCParams = field(default_factory=CTCParams)
    name: str = "ctc"

    def state_sizes(self, n: int) -> dict[str, int]:
        for key in ("Kp", "Kd", "Ki"):
            require_length(self.name, key, getattr(self.params, key), n)
        return {"integral": n} if self.params.integral else {}

    def sliding_variable(self, c: ControlContext) -> ca.SX:
        """``s = e_dot + (Kp e + Ki int e dt) / Kd`` (rad/s), the feedback over ``Kd``."""
        p = self.params
        feedback = per_joint(p.Kp) * c.e
        if p.integral:
            feedback = feedback + per_joint(p.Ki) * self.split(c.z, c.theta.numel())["integral"]
        return c.de + feedback / per_joint(p.Kd)

    def acceleration(self, c: ControlContext) -> ca.SX:
        """The commanded acceleration ``a = xd_ddot - Kd e_dot - Kp e - Ki int e dt`` (rad/s²)."""
        p = self.params
        a = c.ddtheta_d - per_joint(p.Kd) * c.de - per_joint(p.Kp) * c.e
        if p.integral:
            a = a - per_joint(p.Ki) * self.split(c.z, c.theta.numel())["integral"]
        return a

    def control(self, c: ControlContext) -> ca.SX:
        F = c.model.F(c.theta, c.dtheta)
        return c.model.Q_inv_times(c.theta, c.dtheta, self.acceleration(c) - F)

    def update(self, c: ControlContext, u: ca.SX, ddtheta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        n = c.theta.numel()
        zdot = c.e if self.params.integral else ca.SX.zeros(0)
        signals = {
            "s": self.sliding_variable(c),
            "u_sw": ca.SX.zeros(n),
            "F_hat": c.model.F(c.theta, c.dtheta),
        }
        return zdot, signals
