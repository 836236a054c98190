"""The default closed loop in plain NumPy: the benchmark's baseline and a cross-check.

ARBFNN-IFOTSMC with the full-order surface on a scenario's five-bar, written
from the equations (DESIGN §5) with NumPy only: the dynamics come from the
sympy derivation through ``sympy.lambdify`` (not from CasADi), the law and the
adaptive laws are written out below, and a Python loop takes fixed RK4 steps.
The desired trajectory is input data (sampled once from the trajectory function).
"""

from __future__ import annotations

import numpy as np

from fivebar_smc.derivation.models import five_bar, five_bar_kinematics

from ..dynamics.checks import sympy_backend
from ..sim.scenario import Scenario


def _sig(x: np.ndarray, mu: float) -> np.ndarray:
    return np.sign(x) * np.abs(x) ** mu


class NumpyClosedLoop:
    """ARBFNN-IFOTSMC (full-order) on the five-bar of ``scenario``, in NumPy.

    Parameters
    ----------
    scenario : Scenario
    params : IFOTSMCParams
        The controller's parameters (surface must be ``"full-order"``).
    """

    def __init__(self, scenario: Scenario, params) -> None:

        if params.surface != "full-order":
            raise ValueError("the NumPy reference implements the full-order surface")
        if not scenario.as_torques:
            raise ValueError("the NumPy reference applies friction and the disturbance as torques")
        self.sc, self.cp = scenario, params
        self.f = sympy_backend(five_bar().derive(), five_bar_kinematics())
        self.p = scenario.plant.vector()
        self.p_hat = scenario.estimated_plant().vector()
        self.centres = params.rbf.centres()
        self.nodes = params.rbf.nodes

    def _q(self, theta: np.ndarray, p: np.ndarray) -> tuple:
        pas = self.f["passive"](*theta, *p)
        return (theta[0], pas[0], theta[1], pas[1])

    def _plant(self, t: float, theta, dtheta, tau) -> np.ndarray:
        fr, dist = self.sc.friction, self.sc.disturbance
        q = self._q(theta, self.p)
        M = np.asarray(self.f["M_a"](*q, *self.p), float)
        C = np.asarray(self.f["C_a"](*q, *dtheta, *self.p), float)
        if fr.model == "sign":
            f = fr.coulomb_Nm * np.sign(dtheta) + fr.viscous_Nms * dtheta
        elif fr.model == "tanh":
            f = fr.coulomb_Nm * np.tanh(dtheta / fr.epsilon_rad_s) + fr.viscous_Nms * dtheta
        else:
            f = np.zeros(2)
        d = np.asarray(dist.torque_Nm) if t >= dist.onset_s else np.zeros(2)
        return np.linalg.solve(M, tau + d - C @ dtheta - f)

    def rhs(self, t: float, x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Closed-loop derivative; ``x = (theta, dtheta, F_hat, theta_hat (column-major), u_sw, Pi_hat)``,
        ``ref = (theta_d, dtheta_d, ddtheta_d)``."""
        cp, k = self.cp, self.nodes
        theta, dtheta = x[0:2], x[2:4]
        F_hat, W, u_sw, Pi_hat = (
            x[4:6],
            x[6 : 6 + 2 * k].reshape(k, 2, order="F"),
            x[6 + 2 * k : 8 + 2 * k],
            x[8 + 2 * k :],
        )
        th_d, dth_d, ddth_d = ref[0:2], ref[2:4], ref[4:6]
        e, de = theta - th_d, dtheta - dth_d
        term = cp.omega2 * _sig(de, cp.mu2) + cp.omega1 * _sig(e, cp.mu1)
        M_hat = np.asarray(self.f["M_a"](*self._q(theta, self.p_hat), *self.p_hat), float)
        u = -M_hat @ (F_hat - ddth_d + term + u_sw)  # (22), (23) full-order
        dd = self._plant(t, theta, dtheta, u)
        s = dd - ddth_d + term
        z = np.concatenate([e, de, th_d, dth_d, ddth_d])
        psi = np.exp(-np.sum((z[None, :] - self.centres) ** 2, axis=1) / (2 * cp.rbf.width**2))
        return np.concatenate([
            dtheta, dd,
            W.T @ psi,  # (18)
            (np.outer(psi, s) / cp.kappa).ravel(order="F"),  # (26)
            (Pi_hat + cp.varpi) * np.sign(s),  # (24)
            np.abs(s) / cp.gamma,  # (25)
        ])  # fmt: skip

    def simulate(self, x0: np.ndarray, refs: np.ndarray, dt: float) -> np.ndarray:
        """Fixed RK4; ``refs`` of shape (steps, 3, 6): the reference at t, t + dt/2, t + dt."""
        x = np.asarray(x0, float).copy()
        for k in range(refs.shape[0]):
            t = k * dt
            r0, rh, r1 = refs[k]
            k1 = self.rhs(t, x, r0)
            k2 = self.rhs(t + dt / 2, x + dt / 2 * k1, rh)
            k3 = self.rhs(t + dt / 2, x + dt / 2 * k2, rh)
            k4 = self.rhs(t + dt, x + dt * k3, r1)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x


def reference_samples(trajectory, steps: int, dt: float) -> np.ndarray:
    """The desired (theta_d, dtheta_d, ddtheta_d) at t, t + dt/2, t + dt of every step, (steps, 3, 6)."""
    t = dt * np.arange(steps)
    parts = []
    for offset in (0.0, dt / 2, dt):
        s = trajectory.sample(t + offset)
        parts.append(np.hstack([s["theta_d"], s["dtheta_d"], s["ddtheta_d"]]))
    return np.stack(parts, axis=1)
