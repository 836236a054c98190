"""RBFNN-TSMC (Appendix B, (47)-(54)).

``s = e + beta^-1 e_dot^[alpha]``;
``u = -Q^-1 (theta_hat^T Psi - xd_ddot + beta alpha^-1 e_dot^[2 - alpha] + K_V s + (Xi + varpi) sgn(s))``;
``theta_hat_dot = kappa^-1 Psi s^T``.

Table 2's ``alpha = 0.8`` contradicts the appendix's own ``1 < alpha < 2``; the law
is still computable, so the default follows the table and a
:class:`~toolbox.errors.TheoryWarning` says finite-time convergence is then not
guaranteed (DESIGN §5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from toolbox.controllers.base import (
    ControlContext,
    Controller,
    require_length,
    require_positive,
    sig,
    warn_theory,
)
from toolbox.controllers.rbf import RBFNetwork, network_input


@dataclass(frozen=True)
class TSMCParams:
    """Table 2: ``alpha = 0.8``, ``beta^-1 = diag(2, 2)``, ``K_V = diag(20, 20)``,
    ``varpi = 0.1``, ``Xi = 5``; ``kappa = 0.5``."""

    alpha: float = 0.8
    beta_inv: tuple[float, ...] = (2.0, 2.0)
    K_V: tuple[float, ...] = (20.0, 20.0)
    varpi: float = 0.1
    Xi: float = 5.0
    kappa: float = 0.5
    rbf: RBFNetwork = field(default_factory=RBFNetwork)

    def __post_init__(self) -> None:
        require_positive(
            "tsmc", alpha=self.alpha, beta_inv=tuple(self.beta_inv), K_V=tuple(self.K_V),
            varpi=self.varpi, Xi=self.Xi, kappa=self.kappa,
        )  # fmt: skip
        if not 1 < self.alpha < 2:
            warn_theory(
                "tsmc",
                f"alpha={self.alpha!r} is outside (1, 2) required by Appendix B: the law is "
                "computable but finite-time convergence is not guaranteed (Table 2 prints 0.8)",
            )


@dataclass(frozen=True)
class TSMC(Controller):
    """RBFNN-TSMC; see the module docstring."""

    params: TSMCParams = field(default_factory=TSMCParams)
    name: str = "tsmc"

    def state_sizes(self, n: int) -> dict[str, int]:
        require_length("tsmc", "K_V", self.params.K_V, n)
        require_length("tsmc", "beta_inv", self.params.beta_inv, n)
        return {"theta_hat": self.params.rbf.nodes * n}

    def _terms(self, c: ControlContext) -> tuple[ca.SX, ca.SX, ca.SX]:
        p, n = self.params, c.theta.numel()
        s = c.e + ca.DM(p.beta_inv) * sig(c.de, p.alpha)
        zin = network_input(c.e, c.de, c.theta_d, c.dtheta_d, c.ddtheta_d)
        return s, zin, p.rbf.output(self.split(c.z, n)["theta_hat"], zin, n)

    def control(self, c: ControlContext) -> ca.SX:
        p = self.params
        s, _, F_hat = self._terms(c)
        beta = 1 / ca.DM(p.beta_inv)
        v = (
            F_hat - c.ddtheta_d + beta / p.alpha * sig(c.de, 2 - p.alpha)
            + ca.DM(p.K_V) * s + (p.Xi + p.varpi) * ca.sign(s)
        )  # fmt: skip
        return -c.model.Q_inv_times(c.theta, c.dtheta, v)

    def update(self, c: ControlContext, u: ca.SX, ddtheta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        p = self.params
        s, zin, F_hat = self._terms(c)
        theta_hat = self.split(c.z, c.theta.numel())["theta_hat"]
        signals = {
            "s": s,
            "u_sw": (p.Xi + p.varpi) * ca.sign(s),
            "F_hat": F_hat,
            "theta_hat_norm": ca.norm_fro(theta_hat),
        }
        return p.rbf.weight_rate(zin, s, p.kappa), signals
