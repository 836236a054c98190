"""What a scenario's run is made of: its mechanism's functions and parameters, the desired
path in the actuated angles, the initial state, the plant and the controllers' model
(DESIGN §15).

One home for what every entry point builds (:func:`run_experiment`, the loops of
sweeps and tuning), the same way for every mechanism: its functions and model from its
:class:`~fivebar_smc.toolbox.dynamics.mechanism.Mechanism` (which says how they are made),
its parameters from the description's defaults and the scenario's ``[parameters]``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..controllers import law_key
from ..controllers.model import ControlModel
from ..dynamics.mechanism import Mechanism, is_papers_mechanism
from ..errors import ComputationError, InputError, TrajectoryError
from ..storage.memo import by_identity, memo
from ..storage.records import joint_values
from .desired_path import Trajectory
from .joint_trajectory import JointTrajectory, desired_path, validate_path
from .plant import Plant, environment_values, mechanism_control_model, mechanism_plant
from .scenario import Scenario, scenario_mechanism, scenario_mechanism_source


@dataclass(frozen=True)
class RunSetup:
    """A scenario resolved against its mechanism.

    Attributes
    ----------
    scenario : Scenario
        The scenario.
    mechanism : Mechanism
        Its mechanism (the five-bar's description for the five-bar).
    functions : dict of str -> casadi.Function
        The mechanism's generated functions.
    p_true : ndarray, shape (n_p,)
        The true plant's parameters.
    path : Trajectory
        The kind of desired path the run follows (the scenario's, or
        :func:`default_joint_path`).
    """

    scenario: Scenario
    mechanism: Mechanism
    functions: dict[str, ca.Function]
    p_true: np.ndarray
    path: Trajectory

    @functools.cached_property
    def trajectory(self) -> JointTrajectory:
        """The desired path in the actuated angles (not yet validated), built when first read:
        a batch's initial states do not need it."""
        return desired_path(self.path, functions=self.functions, p=self.p_true,
                            ik_iterates=self.mechanism.implementation.ik_iterates)  # fmt: skip

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return self.mechanism.n

    @functools.cached_property
    def identity(self) -> RunIdentity:
        """The run's :class:`RunIdentity` (what its loop and initial state are kept under)."""
        return _identity(self.scenario, self.mechanism, self.p_true)

    def plant(self) -> Plant:
        """The true plant: parameters, friction, disturbance (kept per mechanism, parameters,
        friction and disturbance: a plant is immutable, and repeated runs reuse it)."""
        sc = self.scenario

        def build() -> Plant:
            return mechanism_plant(sc, self.functions, self.p_true,
                                   structural=self.mechanism.geometry_index,
                                   serial_margin=self.mechanism.implementation.serial_margin)  # fmt: skip

        return self._kept(_PARTS, ("plant", self.p_true.tobytes(), sc.friction, sc.disturbance),
                          build)  # fmt: skip

    def model(self) -> ControlModel:
        """The controllers' model: every centre-of-mass distance times ``estimate_com_scale``
        (kept like :meth:`plant`)."""
        sc = self.scenario

        def build() -> ControlModel:
            return mechanism_control_model(self.functions, self.model_values(),
                                           self.mechanism.geometry_index,
                                           gravity=self.mechanism.implementation.model_gravity)  # fmt: skip

        return self._kept(_PARTS, ("model", self.p_true.tobytes(), sc.estimate_com_scale), build)

    def plant_values(self) -> np.ndarray:
        """The values :meth:`plant`'s parameters take, without building it (what a batch of
        scenarios needs): the true parameters, then ``(Fc, Fv, epsilon, d_1 … d_n, onset)``."""
        return np.concatenate([self.p_true, environment_values(self.scenario, self.n)])

    def model_values(self) -> np.ndarray:
        """The values :meth:`model`'s parameters take, without building it: the true
        parameters with every centre-of-mass distance times ``estimate_com_scale``."""
        return self.mechanism.estimated(self.p_true, self.scenario.estimate_com_scale)

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(theta0, dtheta0)`` (rad, rad/s), validated: from ``initial_theta_rad``, else the
        inverse kinematics of ``initial_position_m``, else of the mechanism's own start
        (:attr:`~fivebar_smc.toolbox.dynamics.mechanism.Implementation.start_position_m`),
        else the desired path's start.

        It depends on the kinematics alone, so it is kept per mechanism, geometry, path and
        initial settings (a sweep's samples, which differ in masses and friction, share it).

        Raises
        ------
        InputError
            An unreachable or singular start, or per-joint values of the wrong count.
        """
        sc = self.scenario
        key = (self.identity.kinematics, sc.initial_theta_rad, sc.initial_position_m,
               sc.initial_velocity_rad_s)  # fmt: skip
        theta0, dtheta0 = self._kept(_INITIAL, key, self._initial_state)
        return theta0.copy(), dtheta0.copy()

    def _kept(self, table, key: tuple, build):
        """``build()``, kept in ``table`` under ``key`` and these functions' identity."""
        return by_identity(table, self.functions, key, build)

    def _initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        sc, n = self.scenario, self.n
        dtheta0 = np.array(joint_values("initial_velocity_rad_s", sc.initial_velocity_rad_s, n))
        model = self.mechanism.model(self.p_true, self.functions)
        start = sc.initial_position_m or self.mechanism.implementation.start_position_m
        try:
            if sc.initial_theta_rad is not None:
                key = f"initial_theta_rad={list(sc.initial_theta_rad)!r}"
                theta0 = np.array(sc.initial_theta_rad, float)
                model.check_configuration(theta0)
            elif start is not None:
                key = f"initial_position_m={list(start)!r}"
                point = list(start)
                if self.mechanism.task_size == 3:  # with the orientation the path holds
                    point.append(self.path.orientation_rad)
                theta0 = model.ik(point)  # checked there
            else:
                key = "the desired path's start"
                theta0 = np.array(self.trajectory(0.0)[0]).ravel()
                model.check_configuration(theta0)
        except ComputationError as exc:
            raise InputError(f"{key}: {exc}") from None
        return theta0, dtheta0


#: Initial states by what they depend on (:meth:`RunSetup.initial_state`).
_INITIAL = memo("initial states", 256)
#: Plants and models by what they are built from (:meth:`RunSetup.plant`, :meth:`RunSetup.model`).
_PARTS = memo("plants and models", 64)


def run_setup(sc: Scenario, functions: dict | None = None) -> RunSetup:
    """Resolve ``sc`` against its mechanism (the generated functions are cached).

    Parameters
    ----------
    sc : Scenario
        The scenario.
    functions : dict, optional
        The mechanism's functions, to use instead of loading them (e.g. the five-bar's a
        caller holds); None (default): :meth:`~fivebar_smc.toolbox.dynamics.mechanism.Mechanism.functions`.

    Raises
    ------
    InputError
        An unknown mechanism or parameter, or a path the mechanism cannot follow.
    """
    mechanism = scenario_mechanism(sc)
    # The per-joint settings against the joints, before anything is built or sampled.
    joint_values("disturbance.torque_Nm", sc.disturbance.torque_Nm, mechanism.n)
    joint_values("initial_velocity_rad_s", sc.initial_velocity_rad_s, mechanism.n)
    sc.actuator.limits(mechanism.n)  # one torque limit, or one per joint
    if sc.initial_theta_rad is not None and len(sc.initial_theta_rad) != mechanism.n:
        raise InputError(f"initial_theta_rad={list(sc.initial_theta_rad)!r}: needs "
                         f"{mechanism.n} angles, one per joint")  # fmt: skip
    functions = functions or mechanism.functions()
    p_true = scenario_values(sc, mechanism)
    return RunSetup(sc, mechanism, functions, p_true, scenario_path(sc, mechanism, functions))


def scenario_values(sc: Scenario, mechanism: Mechanism) -> np.ndarray:
    """The true plant's parameters: ``mechanism``'s with ``sc.parameters`` applied.

    Raises
    ------
    InputError
        A name the mechanism does not have, or values its links refuse, naming the scenario.
    """
    try:
        return mechanism.values(dict(sc.parameters))
    except InputError as exc:
        raise InputError(f"scenario {sc.name!r}: {exc}") from None


def scenario_path(sc: Scenario, mechanism: Mechanism, functions: dict) -> Trajectory:
    """The path ``sc`` follows: its ``trajectory``, else the default circle where the
    mechanism has inverse kinematics, else :func:`default_joint_path`."""
    if sc.trajectory is not None:
        return sc.trajectory
    return Trajectory() if "ik" in functions else default_joint_path(mechanism)


def check_path(setup: RunSetup, trajectory: JointTrajectory, duration: float, dt: float) -> None:
    """:func:`~.joint_trajectory.validate_path` of ``setup``'s desired path (``trajectory``,
    over ``duration`` s at ``dt`` s); where the scenario gives no ``[trajectory]`` and the path
    is the default circle (the paper's, made for the five-bar), the error says so: on another
    mechanism it is rarely in the workspace, and nothing else would tell the user whose path
    it is.

    Raises
    ------
    TrajectoryError
        As :func:`~.joint_trajectory.validate_path`, naming the default path where it is one.
    """
    try:
        validate_path(trajectory, setup.functions, setup.p_true, duration, dt)
    except TrajectoryError as exc:
        if setup.scenario.trajectory is not None or setup.path != Trajectory():
            raise
        raise TrajectoryError(
            f"{exc}; scenario {setup.scenario.name!r} gives no [trajectory], so this is "
            f"{_default_path_words(setup)}: give a [trajectory] for mechanism "
            f"{setup.mechanism.name!r}"
        ) from None


def default_path_note(sc: Scenario) -> str | None:
    """Which default path a run of ``sc`` follows, in words, where ``sc`` gives no
    ``[trajectory]`` and its mechanism is not the five-bar the default circle was made for;
    else None. A run that succeeds says nothing else of whose path it tracked.

    Raises
    ------
    InputError
        As :func:`run_setup`.
    """
    if sc.trajectory is not None or is_papers_mechanism(scenario_mechanism_source(sc)):
        return None
    return f"{_default_path_words(run_setup(sc))} (scenario {sc.name!r} gives no [trajectory])"


def _default_path_words(setup: RunSetup) -> str:
    path = setup.path
    if path == Trajectory():
        held = (f", the orientation held at {path.orientation_rad:g} rad"
                if setup.mechanism.task_size == 3 else "")  # fmt: skip
        return (f"the default path, the paper's circle of radius {path.radius_m:g} m about "
                f"({path.centre_m[0]:g}, {path.centre_m[1]:g}) m{held}")  # fmt: skip
    offset = ", ".join(f"{v:.3g}" for v in path.offset_rad)
    amplitude, frequency = path.amplitude_rad[0], path.frequency_hz[0]
    about = ("the description's ik_seed_rad" if setup.mechanism.record.ik_seed
             else "0.5 rad each, the description giving no ik_seed_rad")  # fmt: skip
    return (
        f"the default joint path, every joint {amplitude:g} rad either side of "
        f"[{offset}] rad ({about}) at {frequency:g} Hz"
    )


def default_joint_path(mechanism: Mechanism) -> Trajectory:
    """The path a scenario without a ``[trajectory]`` gives a mechanism that cannot follow the
    circle (its task space is not square, e.g. the four-bar's 1 DOF): every actuated joint
    0.3 rad either side of the description's example configuration, at 0.25 Hz."""
    return Trajectory(kind="joint", offset_rad=mechanism.example_theta(), amplitude_rad=(0.3,),
                      frequency_hz=(0.25,))  # fmt: skip


@dataclass(frozen=True)
class RunIdentity:
    """What a run is besides its parameter values (DESIGN §6): the one home of the keys that
    built loops, rollouts, initial states, sweeps and tunings are kept under.

    Attributes
    ----------
    kinematics : tuple
        The mechanism (its functions' key), the desired path and the geometry (the structural parameters' values): what the initial state depends on.
    readings : tuple
        The friction model and where friction and disturbance enter.
    hardware : tuple
        The hardware's structure (:meth:`~fivebar_smc.toolbox.sim.hardware.Hardware.structure`).
    horizon : tuple
        The duration (s), the step (s) and the encoder noise (rad, seed): what the per-step
        inputs of a batch share.
    """

    kinematics: tuple
    readings: tuple
    hardware: tuple
    horizon: tuple

    def loop(self, controller: object) -> tuple:
        """The key of a built loop of ``controller``: a law (kept under its
        :func:`~fivebar_smc.toolbox.controllers.law_key`), a key made for one already (a
        str), or None (any controller)."""
        law = (
            controller if controller is None or isinstance(controller, str) else law_key(controller)
        )
        mechanism, *rest = self.kinematics
        return (mechanism, law, *rest, *self.readings, self.hardware)

    def batch(self, controller: object = None) -> tuple:
        """The key of a batch's rollout: the loop's and the horizon."""
        return (*self.loop(controller), *self.horizon)


def run_identity(sc: Scenario) -> RunIdentity:
    """The :class:`RunIdentity` of ``sc``."""
    described = scenario_mechanism(sc)
    return _identity(sc, described, described.values(dict(sc.parameters)))


def _identity(sc: Scenario, mechanism: Mechanism, values: np.ndarray) -> RunIdentity:
    geometry = tuple(values[list(mechanism.geometry_index)])
    return RunIdentity(
        kinematics=(mechanism.functions_key(), sc.trajectory, geometry),
        readings=(sc.friction.model, sc.friction.enters, sc.disturbance.enters),
        hardware=sc.hardware.structure(),
        horizon=(sc.duration_s, sc.dt_s, sc.sensors.noise_rad, sc.sensors.noise_seed),
    )
