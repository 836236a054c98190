"""The structure RBFNN-SMC and RBFNN-TSMC share (Appendices A and B).

``u = -Q^-1 (theta_hat^T Psi - xd_ddot + velocity_term + K_V s + switching(s))`` with
the network's weights adapting as ``theta_hat_dot = kappa^-1 Psi s^T`` (with the options of
``params.adaptation``, :mod:`~fivebar_smc.toolbox.controllers.adaptation`); each law gives its
surface ``s``, its velocity term and its switching term.
"""

from __future__ import annotations

from abc import abstractmethod

import casadi as ca
import numpy as np

from .adaptation import used_weights, weight_rate
from .base import ControlContext, Controller, per_joint, require_length
from .rbf import network_input


class NetworkSlidingController(Controller):
    """Base of the RBF-network sliding-mode laws; subclasses hold ``params`` with
    ``K_V``, ``kappa``, ``rbf`` and ``adaptation``."""

    #: Per-joint gain vectors of ``params`` whose length must match the joints.
    vector_gains: tuple[str, ...] = ("K_V",)

    @abstractmethod
    def sliding_variable(self, c: ControlContext) -> ca.SX:
        """``s`` (40) or (47)."""

    @abstractmethod
    def velocity_term(self, c: ControlContext) -> ca.SX:
        """The term that cancels the surface's velocity dependence in ``s_dot``."""

    @abstractmethod
    def switching(self, s: ca.SX) -> ca.SX:
        """The discontinuous reaching term."""

    def state_sizes(self, n: int) -> dict[str, int]:
        for key in self.vector_gains:
            require_length(self.name, key, getattr(self.params, key), n)
        return self.params.adaptation.with_states({"theta_hat": self.params.rbf.nodes * n})

    def initial_state(self, n: int) -> np.ndarray:
        return self.params.adaptation.with_initial_values(super().initial_state(n))

    def _terms(self, c: ControlContext) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        n = c.theta.numel()
        s = self.sliding_variable(c)
        zin = network_input(c.e, c.de, c.theta_d, c.dtheta_d, c.ddtheta_d)
        parts = self.split(c.z, n)
        theta_hat = used_weights(
            self.params.adaptation, parts["theta_hat"], parts.get("adaptation")
        )
        return s, zin, self.params.rbf.output(theta_hat, zin, n), theta_hat

    def control(self, c: ControlContext) -> ca.SX:
        s, _, F_hat, _ = self._terms(c)
        v = (
            F_hat
            - c.ddtheta_d
            + self.velocity_term(c)
            + per_joint(self.params.K_V) * s
            + self.switching(s)
        )
        return -c.model.Q_inv_times(c.theta, c.dtheta, v)

    def update(self, c: ControlContext, u: ca.SX, ddtheta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        s, zin, F_hat, theta_hat = self._terms(c)
        p, parts = self.params, self.split(c.z, c.theta.numel())
        v = parts.get("adaptation")
        rate = weight_rate(
            p.adaptation, parts["theta_hat"], p.rbf.weight_rate(zin, s, p.kappa), s, v
        )
        if v is not None:
            rate = ca.vertcat(rate, ca.SX.zeros(v.numel()))
        signals = {
            "s": s,
            "u_sw": self.switching(s),
            "F_hat": F_hat,
            "theta_hat_norm": ca.norm_fro(theta_hat),
        }
        return rate, signals
