"""RBFNN-SMC (Appendix A, (40)-(46)).

``s = e_dot + alpha e``;
``u = -Q^-1 (theta_hat^T Psi - xd_ddot + alpha e_dot + K_V s + K sgn(s))``;
``theta_hat_dot = kappa^-1 Psi s^T`` (the paper gives no law; this is the one that
cancels the weight error in ``V = s^T s / 2 + kappa tr(theta_tilde^T theta_tilde) / 2``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from toolbox.controllers.base import ControlContext, Controller, require_length, require_positive
from toolbox.controllers.rbf import RBFNetwork, network_input


@dataclass(frozen=True)
class SMCParams:
    """Table 2: ``alpha = 10``, ``K = 5``, ``K_V = diag(20, 20)``; ``kappa = 0.5``."""

    alpha: float = 10.0
    K: float = 5.0
    K_V: tuple[float, ...] = (20.0, 20.0)
    kappa: float = 0.5
    rbf: RBFNetwork = field(default_factory=RBFNetwork)

    def __post_init__(self) -> None:
        require_positive("smc", alpha=self.alpha, K=self.K, K_V=tuple(self.K_V), kappa=self.kappa)


@dataclass(frozen=True)
class SMC(Controller):
    """RBFNN-SMC; see the module docstring."""

    params: SMCParams = field(default_factory=SMCParams)
    name: str = "smc"

    def state_sizes(self, n: int) -> dict[str, int]:
        require_length("smc", "K_V", self.params.K_V, n)
        return {"theta_hat": self.params.rbf.nodes * n}

    def _terms(self, c: ControlContext) -> tuple[ca.SX, ca.SX, ca.SX]:
        n = c.theta.numel()
        s = c.de + self.params.alpha * c.e
        zin = network_input(c.e, c.de, c.theta_d, c.dtheta_d, c.ddtheta_d)
        return s, zin, self.params.rbf.output(self.split(c.z, n)["theta_hat"], zin, n)

    def control(self, c: ControlContext) -> ca.SX:
        p = self.params
        s, _, F_hat = self._terms(c)
        u_sw = p.K * ca.sign(s)
        v = F_hat - c.ddtheta_d + p.alpha * c.de + ca.DM(p.K_V) * s + u_sw
        return -c.model.Q_inv_times(c.theta, c.dtheta, v)

    def update(self, c: ControlContext, u: ca.SX, ddtheta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        p = self.params
        s, zin, F_hat = self._terms(c)
        theta_hat = self.split(c.z, c.theta.numel())["theta_hat"]
        signals = {
            "s": s,
            "u_sw": p.K * ca.sign(s),
            "F_hat": F_hat,
            "theta_hat_norm": ca.norm_fro(theta_hat),
        }
        return p.rbf.weight_rate(zin, s, p.kappa), signals
