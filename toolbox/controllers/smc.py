"""RBFNN-SMC (Appendix A, (40)-(46)).

``s = e_dot + alpha e``;
``u = -Q^-1 (theta_hat^T Psi - xd_ddot + alpha e_dot + K_V s + K sgn(s))``;
``theta_hat_dot = kappa^-1 Psi s^T`` (the paper gives no law; this is the one that
cancels the weight error in ``V = s^T s / 2 + kappa tr(theta_tilde^T theta_tilde) / 2``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from .adaptation import Adaptation
from .base import ControlContext, require_positive
from .network_smc import NetworkSlidingController
from .rbf import RBFNetwork


@dataclass(frozen=True)
class SMCParams:
    """Table 2: ``alpha = 10``, ``K = 5``, ``K_V = diag(20, 20)``; ``kappa = 0.5``.

    Units: ``s`` is a rate (rad/s); the terms added to ``u_eq`` are accelerations
    (rad/s²).

    Attributes
    ----------
    alpha : float
        alpha > 0, slope of the surface ``s = e_dot + alpha e`` (40) (1/s); 10.
    K : float
        K > 0, gain of the switching term ``u_sw = K sgn(s)`` (45) (rad/s²); 5.
    K_V : tuple of float
        Diagonal of ``K_V`` in the term ``K_V s`` of ``u_eq`` (44), one entry per
        joint, each > 0 (1/s); (20, 20). Its length is checked against the joints
        when the controller's states are built.
    kappa : float
        kappa > 0 of the weight adaptation ``theta_hat_dot = kappa^-1 Psi s^T`` (s²);
        0.5. The paper gives no law for RBFNN-SMC (see the module docstring).
    rbf : RBFNetwork
        The network whose output ``theta_hat^T Psi`` replaces F in (46) (default:
        10 inputs, 7 hidden nodes).
    adaptation : Adaptation
        Robust modifications of the adaptive laws (sigma- and e-modification, a dead zone,
        projection); all off by default, the law as printed
        (:mod:`~fivebar_smc.toolbox.controllers.adaptation`). ``--set adaptation.sigma=0.01``.

    Raises
    ------
    InputError
        A gain that is not a finite number > 0.
    """

    alpha: float = 10.0
    K: float = 5.0
    K_V: tuple[float, ...] = (20.0, 20.0)
    kappa: float = 0.5
    rbf: RBFNetwork = field(default=RBFNetwork())  # frozen: one value, checked once
    adaptation: Adaptation = field(default_factory=Adaptation)

    def __post_init__(self) -> None:
        require_positive("smc", alpha=self.alpha, K=self.K, K_V=tuple(self.K_V), kappa=self.kappa)


@dataclass(frozen=True)
class SMC(NetworkSlidingController):
    """RBFNN-SMC; see the module docstring.

    States: the network weights ``theta_hat`` (``rbf.nodes`` per joint).

    Parameters
    ----------
    params : SMCParams
        Gains and network (default: Table 2).
    name : str
        Label in results, reports and error messages (default ``"smc"``).
    """

    params: SMCParams = field(default_factory=SMCParams)
    name: str = "smc"

    def sliding_variable(self, c: ControlContext) -> ca.SX:
        return c.de + self.params.alpha * c.e  # (40)

    def velocity_term(self, c: ControlContext) -> ca.SX:
        return self.params.alpha * c.de  # (44)

    def switching(self, s: ca.SX) -> ca.SX:
        return self.params.K * ca.sign(s)  # (45)
