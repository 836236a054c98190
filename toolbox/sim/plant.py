"""Plants and the controllers' models, as CasADi expressions.

A :class:`Plant` gives the true acceleration ``theta_ddot = a(t, theta, dtheta, tau)``;
a :class:`ControlModel` gives what a controller believes, in the paper's form (1)
``x_ddot = F(x) + Q(x) u``. Both carry their numeric parameters as a CasADi symbol
vector with values, so one built simulation serves many parameter sets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..controllers.model import ControlModel
from ..dynamics.mechanism import FIVE_BAR, load_mechanism
from ..dynamics.model import SINGULARITY_TOLERANCE
from ..storage.records import joint_values
from .scenario import Friction, Scenario


@dataclass(frozen=True)
class Plant:
    """The plant a controller acts on.

    Attributes
    ----------
    n : int
        Number of actuated joints.
    acceleration : callable (t, theta, dtheta, tau) -> SX
        True joint accelerations.
    parameters : SX
        Symbols the expressions depend on; their values are ``values``.
    values : ndarray, shape (len(parameters),)
        Numeric values of ``parameters``.
    margin : callable (theta) -> SX, optional
        Distance to the workspace boundary/singularities; the run stops where it
        falls below ``margin_tolerance``.
    margin_tolerance : float
        Smallest allowed ``margin`` (default 0.0; the five-bar uses
        ``SINGULARITY_TOLERANCE``).
    end_effector : callable (theta) -> SX, optional
        Task-space position, shape (2,).
    structural : tuple of int
        Indices into ``parameters`` that fix the loop's structure (the five-bar's
        link lengths). A built loop binds them to their values, so that the plant's
        and the model's kinematics, which then coincide, are computed once per
        evaluation; a run with other values needs a new build.
    """

    n: int
    acceleration: Callable[[ca.SX, ca.SX, ca.SX, ca.SX], ca.SX]
    parameters: ca.SX
    values: np.ndarray
    margin: Callable[[ca.SX], ca.SX] | None = None
    margin_tolerance: float = 0.0
    end_effector: Callable[[ca.SX], ca.SX] | None = None
    structural: tuple[int, ...] = ()


def friction_torque(friction: Friction, dtheta: ca.SX, p_env: ca.SX) -> ca.SX:
    """``Fc sgn(w) + Fv w`` (model ``sign``), ``Fc tanh(w / eps) + Fv w`` (``tanh``) or 0.

    ``p_env[0:3]`` are ``(Fc, Fv, eps)``. Model ``none`` is the ``sign`` expression with both
    coefficients zero (:func:`environment_values`): a scenario without friction then has the
    graph of one with it, and shares its compiled loop instead of compiling its own (the
    values are the same: ``x - (0 sgn(w) + 0 w)`` is ``x``).
    """
    fc, fv, eps = p_env[0], p_env[1], p_env[2]
    if friction.model == "tanh":
        return fc * ca.tanh(dtheta / eps) + fv * dtheta
    return fc * ca.sign(dtheta) + fv * dtheta


def environment_values(scenario: Scenario, n: int = 2) -> np.ndarray:
    """What the world adds to the control, as the vector
    ``p_env = (Fc, Fv, eps, d_1 .. d_n, onset)`` for ``n`` actuated joints."""
    fr, dist = scenario.friction, scenario.disturbance
    d = joint_values("disturbance.torque_Nm", dist.torque_Nm, n)
    # No friction: zero coefficients in the sign model's expression (friction_torque).
    fc, fv = (0.0, 0.0) if fr.model == "none" else (fr.coulomb_Nm, fr.viscous_Nms)
    return np.array([fc, fv, fr.epsilon_rad_s, *d, dist.onset_s], float)


def disturbance_torque(t: ca.SX, p_env: ca.SX) -> ca.SX:
    """The disturbance step: ``(d_1 .. d_n)`` from ``onset`` on, zero before."""
    n = p_env.numel() - 4
    return ca.if_else(t >= p_env[3 + n], p_env[3 : 3 + n], ca.SX.zeros(n))


def mechanism_plant(
    scenario: Scenario,
    functions: dict[str, ca.Function],
    values: np.ndarray,
    *,
    structural: tuple[int, ...] = (),
    serial_margin: bool = False,
) -> Plant:
    """The true mechanism of ``scenario``: its parameters ``values``, friction, disturbance step.

    ``M_a theta_ddot + C_a theta_dot + G_a + f(theta_dot) = tau + d(t)``, with
    ``d(t) = torque_Nm`` for ``t >= onset_s``; where the scenario says friction or the
    disturbance ``enters`` as an acceleration, it is added to ``theta_ddot`` instead.

    Parameters
    ----------
    scenario : Scenario
        Gives the friction and the disturbance.
    functions : dict of str -> casadi.Function
        The mechanism's generated functions (``forward_dynamics``, ``singularity``, ``fk``).
    values : ndarray, shape (n_p,)
        The true parameters.
    structural : tuple of int
        Indices of ``values`` that fix the kinematics (:attr:`Plant.structural`).
    serial_margin : bool
        Whether the run also stops near a serial (type-1) singularity. The dynamics stay
        valid there (only the inverse kinematics does not), so by default a run stops only
        where they do not: the loop cannot close or a parallel (type-2) singularity, where
        M_a is unbounded. The five-bar stops at both, its workspace of DESIGN §3.

    Returns
    -------
    Plant
        Its ``values`` are ``values`` followed by ``(Fc, Fv, epsilon, d_1 .. d_n, onset)``;
        the margin is the singularity measure the run keeps above the tolerance, -1 where
        the loop cannot close.
    """
    n = functions["forward_dynamics"].numel_in(0)
    p = ca.SX.sym("p_plant", len(values))
    env = ca.SX.sym("p_env", n + 4)  # Fc, Fv, eps, d_1 .. d_n, onset
    fr = scenario.friction
    by_torque = {"friction": fr.enters == "torque",
                 "disturbance": scenario.disturbance.enters == "torque"}  # fmt: skip

    def acceleration(t: ca.SX, theta: ca.SX, dtheta: ca.SX, tau: ca.SX) -> ca.SX:
        d, f = disturbance_torque(t, env), friction_torque(fr, dtheta, env)
        zero = ca.SX.zeros(n)
        a = functions["forward_dynamics"](theta, dtheta, tau + d if by_torque["disturbance"] else tau,
                                          f if by_torque["friction"] else zero, p)  # fmt: skip
        # The readings of (1) where they act as accelerations, past M^-1 (DESIGN §10).
        if not by_torque["disturbance"]:
            a = a + d
        if not by_torque["friction"]:
            a = a - f
        return a

    def margin(theta: ca.SX) -> ca.SX:
        t1, t2 = functions["singularity"](theta, p)
        gap = functions["fk"](theta, p)[2]
        return ca.if_else(gap < 0, -1, ca.fmin(t1, t2) if serial_margin else t2)

    task = functions["fk"].numel_out(0)
    return Plant(
        n=n,
        acceleration=acceleration,
        parameters=ca.vertcat(p, env),
        values=np.concatenate([values, environment_values(scenario, n)]),
        margin=margin,
        margin_tolerance=SINGULARITY_TOLERANCE,
        # The position only: an orientation (a 3-DOF arm's) is not a point of the task plane.
        end_effector=(lambda theta: functions["fk"](theta, p)[0][:2]) if task >= 2 else None,
        structural=tuple(structural),
    )


def mechanism_control_model(
    functions: dict[str, ca.Function],
    values: np.ndarray,
    structural: tuple[int, ...] = (),
    *,
    gravity: bool = True,
) -> ControlModel:
    """A controller's model of a mechanism with parameters ``values``, no friction:
    ``F = -M_a^-1 (C_a dtheta + G_a)``, ``Q = M_a^-1`` (the paper's (38) without the
    disturbance term; ``G_a`` is zero without gravity).

    Parameters
    ----------
    functions : dict of str -> casadi.Function
        The mechanism's generated functions (``mass_coriolis``, ``gravity``).
    values : ndarray, shape (n_p,)
        The model's parameters (e.g. the estimated ones, r_hat = 0.9 r).
    structural : tuple of int
        Indices of ``values`` a built loop binds (:attr:`ControlModel.structural`).
    gravity : bool
        Whether the model holds ``G_a`` (the mechanism's
        :attr:`~fivebar_smc.toolbox.dynamics.mechanism.Implementation.model_gravity`).
    """
    return ControlModel.from_mass_coriolis(functions["mass_coriolis"], values, structural,
                                           gravity=functions["gravity"] if gravity else None)  # fmt: skip


def five_bar_plant(scenario: Scenario, functions: dict[str, ca.Function]) -> Plant:
    """The true five-bar of ``scenario`` (:func:`mechanism_plant` with Table 1's parameters,
    its link lengths structural).

    Parameters
    ----------
    scenario : Scenario
        Gives the true parameters (``parameters`` over Table 1), the friction and the disturbance.
    functions : dict of str -> casadi.Function
        The five-bar's generated functions, e.g. from
        :func:`~fivebar_smc.toolbox.dynamics.model.load_functions`.

    Returns
    -------
    Plant
        ``n = 2``; its ``values`` are the 17 Table-1 parameters followed by
        ``(Fc, Fv, epsilon, d1, d2, onset)``.
    """
    five_bar = load_mechanism(FIVE_BAR)  # its parameters' roles and its implementation's stop
    return mechanism_plant(scenario, functions, five_bar.values(dict(scenario.parameters)),
                           structural=five_bar.geometry_index,
                           serial_margin=five_bar.implementation.serial_margin)  # fmt: skip


def five_bar_control_model(scenario: Scenario, functions: dict[str, ca.Function]) -> ControlModel:
    """The controllers' estimated five-bar (r_hat = ``estimate_com_scale`` r), no friction.

    Parameters
    ----------
    scenario : Scenario
        Gives the parameters (``parameters`` over Table 1) and ``estimate_com_scale``.
    functions : dict of str -> casadi.Function
        The five-bar's generated functions (``mass_coriolis``).

    Returns
    -------
    ControlModel
        ``F = -M_a^-1 C_a dtheta`` and ``Q = M_a^-1`` of the estimated parameters,
        the paper's (38) without the disturbance term.
    """
    five_bar = load_mechanism(FIVE_BAR)
    values = five_bar.estimated(five_bar.values(dict(scenario.parameters)),
                                scenario.estimate_com_scale)  # fmt: skip
    return mechanism_control_model(functions, values, five_bar.geometry_index,
                                   gravity=five_bar.implementation.model_gravity)  # fmt: skip
