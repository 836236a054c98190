"""Desired trajectories: joint-space paths with exact derivatives (automatic differentiation).

A :class:`JointTrajectory` wraps one CasADi function of time,
``t -> (theta_d, dtheta_d, ddtheta_d, P_d)``, whose derivatives come from
differentiating the position expression, never from finite differences.
:func:`circle_trajectory` maps the paper's task-space circle through the
five-bar's inverse kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from toolbox.errors import TrajectoryError
from toolbox.five_bar_model import SINGULARITY_TOLERANCE
from toolbox.scenario import Circle


@dataclass(frozen=True)
class JointTrajectory:
    """A desired joint path ``theta_d(t)`` and its task-space image ``P_d(t)``.

    Attributes
    ----------
    function : casadi.Function
        ``(t) -> (theta_d[n], dtheta_d[n], ddtheta_d[n], P_d[2])``.
    """

    function: ca.Function

    @classmethod
    def from_expression(cls, t: ca.SX, theta_d: ca.SX, P_d: ca.SX | None = None) -> JointTrajectory:
        """Build from an expression ``theta_d(t)``; derivatives by AD."""
        dtheta_d = ca.jacobian(theta_d, t)
        ddtheta_d = ca.jacobian(dtheta_d, t)
        P = P_d if P_d is not None else ca.SX.zeros(2)
        fn = ca.Function(
            "trajectory",
            [t],
            [theta_d, dtheta_d, ddtheta_d, P],
            ["t"],
            ["theta_d", "dtheta_d", "ddtheta_d", "P_d"],
        )
        return cls(fn)

    def __call__(self, t: ca.SX | float) -> tuple:
        """``(theta_d, dtheta_d, ddtheta_d, P_d)`` at ``t`` (symbolic or numeric)."""
        return self.function(t)

    def sample(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Numeric samples, each of shape (len(times), n)."""
        out = self.function.map(len(times))(np.asarray(times, float)[None, :])
        names = ("theta_d", "dtheta_d", "ddtheta_d", "P_d")
        return {n: np.array(v).T for n, v in zip(names, out, strict=True)}


def circle_trajectory(
    circle: Circle, functions: dict[str, ca.Function], p: np.ndarray
) -> JointTrajectory:
    """The desired circle of DESIGN §4 mapped to the five-bar's actuated angles.

    Parameters
    ----------
    circle : Circle
        Centre, radius, angular rate and start angle.
    functions : dict of casadi.Function
        The five-bar's generated functions (``ik``, ``fk``).
    p : ndarray, shape (17,)
        The geometry used for inverse kinematics (the lengths are known exactly).
    """
    t = ca.SX.sym("t")
    phi = circle.start_angle_rad + circle.rate_rad_s * t
    P_d = ca.vertcat(
        circle.centre_m[0] + circle.radius_m * ca.cos(phi),
        circle.centre_m[1] + circle.radius_m * ca.sin(phi),
    )
    return JointTrajectory.from_expression(t, functions["ik"](P_d, p), P_d)


def validate_five_bar_path(
    trajectory: JointTrajectory,
    functions: dict[str, ca.Function],
    p: np.ndarray,
    duration: float,
    dt: float,
) -> None:
    """Refuse a path that leaves the workspace or comes near a singularity.

    The path is checked at every step of the horizon.

    Raises
    ------
    TrajectoryError
        Naming the first time and point where the path is unreachable, or where
        a singularity measure falls below ``SINGULARITY_TOLERANCE``.
    """
    times = np.linspace(0.0, duration, round(duration / dt) + 1)
    s = trajectory.sample(times)
    theta, P = s["theta_d"], s["P_d"]
    bad = ~np.all(np.isfinite(theta), axis=1) | ~np.all(np.isfinite(s["ddtheta_d"]), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise TrajectoryError(
            f"desired path leaves the workspace at t = {times[k]:.4g} s, P = ({P[k, 0]:.4g}, {P[k, 1]:.4g}) m"
        )
    n = len(times)
    gap = np.array(functions["fk"].map(n)(theta.T, p)[2]).ravel()
    t1, t2 = (np.array(v).ravel() for v in functions["singularity"].map(n)(theta.T, p))
    margin = np.minimum(t1, t2)
    bad = (margin < SINGULARITY_TOLERANCE) | (gap < 0)
    if bad.any():
        k = int(np.argmax(bad))
        kind = "type-1" if t1[k] <= t2[k] else "type-2"
        raise TrajectoryError(
            f"desired path comes near a {kind} singularity at t = {times[k]:.4g} s, "
            f"P = ({P[k, 0]:.4g}, {P[k, 1]:.4g}) m: measure {margin[k]:.3g} < {SINGULARITY_TOLERANCE}"
        )
