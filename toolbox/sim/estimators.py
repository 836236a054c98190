"""Joint velocity and acceleration from sampled, quantised angles (DESIGN §12).

Each estimator runs once per control period ``T`` on the measured angles
``y_k`` (one per joint, elementwise) and keeps a small state between samples:

``"difference"``
    Backward differences: ``v_k = (y_k - y_(k-1)) / T``, ``a_k = (v_k - v_(k-1)) / T``.
``"filtered"``
    The same differences, each passed through ``order`` first-order low-pass
    sections of cut-off ``f_c``, discretised exactly for an input held over the
    period: ``w <- w + alpha (x - w)``, ``alpha = 1 - exp(-2 pi f_c T)`` (unit DC
    gain, about ``1 / (2 pi f_c)`` of delay per section). The acceleration is
    the difference of the filtered velocity, filtered the same way.
``"levant"``
    Levant's robust exact differentiator of second order, in its recursive form
    (A. Levant, "Higher-order sliding modes, differentiation and output-feedback
    control", Int. J. Control 76 (9-10), 924-941, 2003, eq. (5) with n = 2 and
    the gains given there, lambda_0, lambda_1, lambda_2 = 1.1, 1.5, 2)::

        v0 = z1 - 2.0 L^(1/3) |z0 - y|^(2/3) sgn(z0 - y)
        v1 = z2 - 1.5 L^(1/2) |z1 - v0|^(1/2) sgn(z1 - v0)
        z0' = v0,  z1' = v1,  z2' = -1.1 L sgn(z2 - v1)

    integrated by explicit Euler over the period (the discrete form Levant
    analyses: its errors are of order ``L T^3``, ``L T^2``, ``L T`` for the angle,
    velocity and acceleration). ``L`` bounds ``|y'''|``; the estimates read at
    ``t_k`` are ``z1``, ``z2`` from the samples before ``t_k``.

The estimators start from the known initial state (the robot's angles and
rates at ``t = 0``, zero acceleration), so the first samples read no start-up
transient.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..controllers.base import sig
from .hardware import Sensors

#: Levant's (2003) gains for the second-order differentiator, lambda_0, lambda_1, lambda_2.
LEVANT_GAINS = (1.1, 1.5, 2.0)
#: The estimator's numeric settings in a loop's parameter vector, in order.
ESTIMATOR_PARAMETERS = ("filter_alpha", "levant_lipschitz")


def state_size(sensors: Sensors, n: int) -> int:
    """Numbers of estimator state for ``n`` joints (0 for the ideal estimator)."""
    return {"ideal": 0, "difference": 2, "filtered": 2 + 2 * sensors.filter_order,
            "levant": 3}[sensors.estimator] * n  # fmt: skip


def initial_state(sensors: Sensors, theta0, dtheta0, period: float):
    """The estimator's state at ``t = 0`` for a robot at ``(theta0, dtheta0)`` (rad, rad/s).

    Numbers give an ndarray; CasADi symbols give the same expression in SX (for the
    exported controller's ``init``).
    """
    symbolic = isinstance(theta0, ca.SX) or isinstance(dtheta0, ca.SX)
    if not symbolic:
        theta0, dtheta0 = np.asarray(theta0, float), np.asarray(dtheta0, float)
    zero = ca.SX.zeros(theta0.shape[0]) if symbolic else np.zeros_like(theta0)
    kind, order = sensors.estimator, sensors.filter_order
    if kind == "ideal":
        parts = []
    elif kind == "difference":
        parts = [theta0 - period * dtheta0, dtheta0]
    elif kind == "filtered":
        parts = [theta0 - period * dtheta0, *[dtheta0] * order, dtheta0, *[zero] * order]
    else:
        parts = [theta0, dtheta0, zero]
    if symbolic:
        return ca.vertcat(*parts) if parts else ca.SX.zeros(0)
    return np.concatenate(parts) if parts else np.zeros(0)


def parameter_values(sensors: Sensors, period: float) -> np.ndarray:
    """Values of :data:`ESTIMATOR_PARAMETERS` for ``sensors`` at the control ``period`` (s)."""
    alpha = 1.0 - math.exp(-2.0 * math.pi * sensors.filter_cutoff_hz * period)
    return np.array([alpha, sensors.levant_lipschitz])


def estimate(
    sensors: Sensors, y: ca.SX, state: ca.SX, period: float, settings: ca.SX
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """One sample of the estimator: ``(velocity, acceleration, next state)``.

    Parameters
    ----------
    sensors : Sensors
        Which estimator, and its filter order (not ``"ideal"``).
    y : SX, shape (n,)
        The measured angles at this sample (rad).
    state : SX, shape (state_size,)
        The estimator's state (see :func:`initial_state`).
    period : float
        The control period ``T`` (s).
    settings : SX, shape (2,)
        :data:`ESTIMATOR_PARAMETERS`: the filter's ``alpha`` and Levant's ``L`` (rad/s³).

    Returns
    -------
    dtheta_hat, ddtheta_hat : SX, shape (n,)
        Estimated joint velocity (rad/s) and acceleration (rad/s²).
    next_state : SX
    """
    n = y.numel()
    parts = [state[k * n : (k + 1) * n] for k in range(state.numel() // n)]
    if sensors.estimator == "difference":
        y_prev, v_prev = parts
        v = (y - y_prev) / period
        a = (v - v_prev) / period
        return v, a, ca.vertcat(y, v)
    if sensors.estimator == "filtered":
        order, alpha = sensors.filter_order, settings[0]
        y_prev, vf, vf_prev, af = (
            parts[0],
            parts[1 : 1 + order],
            parts[1 + order],
            parts[2 + order :],
        )
        vf = _low_pass((y - y_prev) / period, vf, alpha)
        af = _low_pass((vf[-1] - vf_prev) / period, af, alpha)
        return vf[-1], af[-1], ca.vertcat(y, *vf, vf[-1], *af)
    if sensors.estimator == "levant":
        z0, z1, z2 = parts
        lam0, lam1, lam2 = LEVANT_GAINS
        L = settings[1]
        v0 = z1 - lam2 * L ** (1 / 3) * sig(z0 - y, 2 / 3)
        v1 = z2 - lam1 * L ** (1 / 2) * sig(z1 - v0, 1 / 2)
        dz2 = -lam0 * L * ca.sign(z2 - v1)
        return z1, z2, ca.vertcat(z0 + period * v0, z1 + period * v1, z2 + period * dz2)
    raise ValueError(f"estimator {sensors.estimator!r} has no state to step")


def _low_pass(x: ca.SX, sections: list[ca.SX], alpha: ca.SX) -> list[ca.SX]:
    """The cascade's section outputs after one sample of input ``x``."""
    out = []
    for w in sections:
        x = w + alpha * (x - w)
        out.append(x)
    return out
