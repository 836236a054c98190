"""
A controller of your own
========================

A control law is a small frozen class written once in CasADi symbols (see
:doc:`/controllers`). Here a reader writes a sliding-mode law with a boundary layer, the
classic remedy for chattering: the switching term ``K sign(s)`` becomes ``K sat(s / φ)``.
It runs beside the built-in RBFNN-SMC, whose switching term is discontinuous, without
friction and disturbance and on the paper's scenario, and the chattering of both is
measured.
"""

# %%
# The law
# -------
# The context ``c`` holds the measured angles ``c.theta`` (rad) and rates ``c.dtheta``
# (rad/s), the desired ``c.theta_d``, ``c.dtheta_d``, ``c.ddtheta_d``, and the errors
# ``c.e = theta - theta_d`` (rad) and ``c.de = dtheta - dtheta_d`` (rad/s), each a CasADi
# column of shape (n, 1). ``c.model`` is the controller's model of the plant,
# ``θ̈ = F + Q u``, built with the paper's model error (every centre of mass × 0.9).
# ``control`` returns the torque (N m, shape (n, 1)); ``update`` the derivatives of the
# law's own states (none here) and its signals, of which the sliding variable ``s`` is
# required.
from dataclasses import dataclass, field, replace

import casadi as ca
import matplotlib.pyplot as plt
import numpy as np

from fivebar_smc.analysis import chattering, tracking_errors
from fivebar_smc.toolbox import BUILTIN, Controller, run_experiment


@dataclass(frozen=True)
class BoundaryLayerParams:
    lam: float = 20.0  # 1/s: the surface s = de + lam e
    # rad/s²: the switching gain, above the disturbance's acceleration.
    K: float = 200.0
    # rad/s: the boundary layer's half-width; K / phi times the 1 ms
    # step stays well below 1, or the saturated term oscillates from one
    # step to the next.
    phi: float = 0.5


@dataclass(frozen=True)
class BoundaryLayerSMC(Controller):
    """Sliding-mode control on s = de + λe, its switching saturated."""

    Params = BoundaryLayerParams
    params: BoundaryLayerParams = field(
        default_factory=BoundaryLayerParams
    )
    name = "bl-smc"

    def state_sizes(self, n):
        return {}

    def _s(self, c):
        return c.de + self.params.lam * c.e

    def control(self, c):
        p = self.params
        sat = ca.fmin(ca.fmax(self._s(c) / p.phi, -1), 1)
        v = (
            c.ddtheta_d
            - p.lam * c.de
            - c.model.F(c.theta, c.dtheta)
            - p.K * sat
        )
        return c.model.Q_inv_times(c.theta, c.dtheta, v)

    def update(self, c, u, ddtheta):
        return ca.SX(0, 1), {"s": self._s(c)}


# %%
# Both laws on two scenarios
# --------------------------
# ``nominal`` (no friction, no disturbance) and ``paper`` (the paper's friction and its
# 2 N m disturbance from 3 s), over 5 s instead of 10: the chattering window below ends
# at 3 s and the disturbed window runs from 3 s to the end.
laws = {
    "boundary-layer SMC (ours)": BoundaryLayerSMC(),
    "RBFNN-SMC (built-in)": "smc",
}
runs = {
    (scenario, label): run_experiment(
        law, replace(BUILTIN[scenario], duration_s=5.0)
    )
    for scenario in ("nominal", "paper")
    for label, law in laws.items()
}

# %%
# Chattering and tracking
# -----------------------
# :func:`~fivebar_smc.analysis.chattering` over [1, 3) s: the total variation of ``u``
# per second (N m/s), the share of its power at and above 50 Hz, and the largest change
# of ``u`` from one 1 ms step to the next (N m), per joint. The tracking errors are the
# largest joint errors (rad) in the windows ``transient`` [0, 1) s, ``steady`` [1, 3) s
# and ``disturbed`` [3 s, end), after the disturbance's onset on ``paper`` (on ``nominal``
# simply the rest of the run).
for (scenario, label), r in runs.items():
    ch = chattering(r, window=(1.0, 3.0))
    windows = tracking_errors(r)
    errors = ", ".join(
        f"{w} {max(x.max_joint_error_rad):.2e}"
        for w, x in windows.items()
    )
    print(f"{label} on {scenario}")
    print("  TV(u)/s:", np.round(ch.tv_per_s, 1), "N m/s")
    print("  power >= 50 Hz:", np.round(ch.hf_power_fraction, 4))
    print("  largest step of u:", np.round(ch.max_step_jump, 4), "N m")
    print(f"  max |e| (rad): {errors}")

# %%
# Left, the torque of joint 1 over 0.2 s on ``nominal``: the built-in law's discontinuous
# switching term makes it jump by up to 0.2 N m every few milliseconds, the boundary layer
# keeps it smooth. Right, the error of joint 1 on ``paper``.
fig, (ax0, ax1) = plt.subplots(
    1, 2, figsize=(10, 4), layout="constrained"
)
for label in laws:
    r = runs[("nominal", label)]
    zoom = (r.t >= 1.0) & (r.t < 1.2)
    ax0.plot(r.t[zoom], r.u[zoom, 0], lw=1, label=label)
    r = runs[("paper", label)]
    ax1.semilogy(r.t, np.abs(r.e[:, 0]) + 1e-16, lw=1, label=label)
ax0.set(
    title="torque of joint 1, nominal",
    xlabel="t (s)",
    ylabel="u₁ (N m)",
)
ax1.set(
    title="error of joint 1, paper (disturbance from 3 s)",
    xlabel="t (s)",
    ylabel="|e₁| (rad)",
)
ax0.legend(fontsize="small")
ax1.legend(fontsize="small")
