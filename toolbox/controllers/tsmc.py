"""RBFNN-TSMC (Appendix B, (47)-(54)).

``s = e + beta^-1 e_dot^[alpha]``;
``u = -Q^-1 (theta_hat^T Psi - xd_ddot + beta alpha^-1 e_dot^[2 - alpha] + K_V s + (Xi + varpi) sgn(s))``;
``theta_hat_dot = kappa^-1 Psi s^T``.

Table 2's ``alpha = 0.8`` contradicts the appendix's own ``1 < alpha < 2``; the law
is still computable, so the default follows the table and a
:class:`~fivebar_smc.toolbox.errors.TheoryWarning` says finite-time convergence is then not
guaranteed (DESIGN §5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from .adaptation import Adaptation
from .base import ControlContext, per_joint, require_positive, sig, warn_theory
from .network_smc import NetworkSlidingController
from .rbf import RBFNetwork


@dataclass(frozen=True)
class TSMCParams:
    """Table 2: ``alpha = 0.8``, ``beta^-1 = diag(2, 2)``, ``K_V = diag(20, 20)``,
    ``varpi = 0.1``, ``Xi = 5``; ``kappa = 0.5``.

    Units: ``s`` is an angle (rad); the terms added to ``u_eq`` are accelerations
    (rad/s²). The lengths of ``beta_inv`` and ``K_V`` are checked against the
    joints when the controller's states are built.

    Attributes
    ----------
    alpha : float
        alpha > 0, exponent of the surface ``s = e + beta^-1 e_dot^[alpha]`` (47);
        Appendix B requires ``1 < alpha < 2``; 0.8 as Table 2 prints.
    beta_inv : tuple of float
        Diagonal of ``beta^-1`` in (47), one entry per joint, each > 0
        (rad^(1 - alpha) s^alpha); (2, 2). The velocity term of ``u_eq`` is
        ``beta alpha^-1 e_dot^[2 - alpha]`` (52).
    K_V : tuple of float
        Diagonal of ``K_V`` in the term ``K_V s`` of ``u_eq`` (52), one entry per
        joint, each > 0 (s^-2); (20, 20).
    varpi : float
        varpi > 0, added to ``Xi`` in the switching term
        ``u_sw = (Xi + varpi) sgn(s)`` (53) (rad/s²); 0.1.
    Xi : float
        Xi > 0, the part of the switching gain in (53) meant to bound the lumped
        disturbance ``|D|`` (rad/s²); 5.
    kappa : float
        kappa > 0 of the weight adaptation ``theta_hat_dot = kappa^-1 Psi s^T`` (s³);
        0.5.
    rbf : RBFNetwork
        The network whose output ``theta_hat^T Psi`` replaces F in (54) (default:
        10 inputs, 7 hidden nodes).
    adaptation : Adaptation
        Robust modifications of the adaptive laws (sigma- and e-modification, a dead zone,
        projection); all off by default, the law as printed
        (:mod:`~fivebar_smc.toolbox.controllers.adaptation`). ``--set adaptation.sigma=0.01``.

    Raises
    ------
    InputError
        A gain that is not a finite number > 0.

    Warns
    -----
    TheoryWarning
        ``alpha`` outside (1, 2): the default 0.8 warns.
    """

    alpha: float = 0.8
    beta_inv: tuple[float, ...] = (2.0, 2.0)
    K_V: tuple[float, ...] = (20.0, 20.0)
    varpi: float = 0.1
    Xi: float = 5.0
    kappa: float = 0.5
    rbf: RBFNetwork = field(default=RBFNetwork())  # frozen: one value, checked once
    adaptation: Adaptation = field(default_factory=Adaptation)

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
class TSMC(NetworkSlidingController):
    """RBFNN-TSMC; see the module docstring.

    States: the network weights ``theta_hat`` (``rbf.nodes`` per joint).

    Parameters
    ----------
    params : TSMCParams
        Gains and network (default: Table 2).
    name : str
        Label in results, reports and error messages (default ``"tsmc"``).
    vector_gains : tuple of str
        Fields of ``params`` that hold one gain per joint, whose lengths must
        equal the number of joints (default ``("K_V", "beta_inv")``).
    """

    params: TSMCParams = field(default_factory=TSMCParams)
    name: str = "tsmc"
    vector_gains: tuple[str, ...] = ("K_V", "beta_inv")

    def sliding_variable(self, c: ControlContext) -> ca.SX:
        return c.e + per_joint(self.params.beta_inv) * sig(c.de, self.params.alpha)  # (47)

    def velocity_term(self, c: ControlContext) -> ca.SX:
        p = self.params
        return (1 / per_joint(p.beta_inv)) / p.alpha * sig(c.de, 2 - p.alpha)  # (52)

    def switching(self, s: ca.SX) -> ca.SX:
        return (self.params.Xi + self.params.varpi) * ca.sign(s)  # (53)
