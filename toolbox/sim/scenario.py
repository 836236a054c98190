"""The experiment's scenario (DESIGN §4): plant, model error, friction, disturbance,
desired circle, initial state, horizon and step.

Built-in scenarios: ``paper`` (the default), ``nominal`` (no friction, no
disturbance, still r_hat = 0.9 r) and ``smooth-friction`` (``tanh`` friction,
the paper's disturbance). Any field can be overridden from a TOML file, which may
start from a built-in one with ``base = "NAME"``::

    base = "paper"
    name = "heavier-left-arm"
    duration_s = 5.0
    [plant]
    m11 = 0.9
    [friction]
    model = "tanh"
    [disturbance]
    torque_Nm = [1.0, 1.0]

The ``[sampling]``, ``[sensors]`` and ``[actuator]`` tables describe the real robot's
controller clock, encoders and motors (:mod:`fivebar_smc.toolbox.sim.hardware`); with any
of them set the loop runs sampled-data. Unknown keys and wrong types are :class:`~fivebar_smc.toolbox.errors.InputError` naming the key.
"""

from __future__ import annotations

import functools
import json
import math
import numbers
import os
import typing
from collections.abc import Collection
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from fivebar_smc.analysis.tracking import TRACKING_TUBE_RAD, disturbance_onset
from fivebar_smc.derivation.description_files import DescriptionError, description_text

from ..dynamics.parameters import FiveBarParameters
from ..errors import InputError
from ..storage.memo import memo, value_or_identity
from ..storage.reading import parse_toml, read_settings_text
from ..storage.records import checked_number, coerce, from_record, number_tuple, to_record
from .desired_path import Trajectory
from .hardware import Actuator, Hardware, Sampling, Sensors

if TYPE_CHECKING:
    from ..dynamics.mechanism import Mechanism

#: How friction and the disturbance may act on the joints (DESIGN §10).
ENTERS = ("torque", "acceleration")


@dataclass(frozen=True)
class Friction:
    """Joint friction on both active joints (39): ``f = Fc sgn(w) + Fv w``.

    ``model``: ``"sign"`` as printed, ``"tanh"`` (``Fc tanh(w / epsilon) + Fv w``)
    or ``"none"``.

    Attributes
    ----------
    model : {"sign", "tanh", "none"}
        Friction law, ``w`` being the joint rate (default ``"sign"``); ``"none"``
        gives no friction whatever the coefficients.
    coulomb_Nm : float
        Coulomb coefficient ``Fc`` (N m), >= 0; the paper's 0.3.
    viscous_Nms : float
        Viscous coefficient ``Fv`` (N m s/rad), >= 0; the paper's 0.7.
    epsilon_rad_s : float
        Rate scale ``epsilon`` of the ``"tanh"`` law (rad/s), > 0; default 0.01.
        Unused by the other laws.
    enters : {"torque", "acceleration"}
        How ``f`` acts (DESIGN §10, the paper's ambiguous units): as a joint torque,
        through ``M^-1`` (default, ``M theta_ddot = tau - C theta_dot - f``); or as an
        acceleration added to ``theta_ddot`` (then the coefficients read as rad/s² and
        1/s, whatever their names say).
    """

    model: Literal["sign", "tanh", "none"] = "sign"
    coulomb_Nm: float = 0.3
    viscous_Nms: float = 0.7
    epsilon_rad_s: float = 0.01
    enters: Literal["torque", "acceleration"] = "torque"

    def __post_init__(self) -> None:
        if self.model not in ("sign", "tanh", "none"):
            raise InputError(f"friction.model={self.model!r}: allowed 'sign', 'tanh', 'none'")
        if self.enters not in ENTERS:
            raise InputError(f"friction.enters={self.enters!r}: allowed 'torque', 'acceleration'")
        checked_number("friction.coulomb_Nm", self.coulomb_Nm, nonnegative=True)
        checked_number("friction.viscous_Nms", self.viscous_Nms, nonnegative=True)
        checked_number("friction.epsilon_rad_s", self.epsilon_rad_s, positive=True)
        if self.model == "none":
            for key in ("coulomb_Nm", "viscous_Nms"):
                if getattr(self, key):
                    raise InputError(
                        f"friction.{key}={getattr(self, key)!r} has no effect with "
                        "friction.model='none'; set model = 'sign' or 'tanh', or leave it at 0"
                    )


@dataclass(frozen=True)
class Disturbance:
    """A step of external torque ``torque_Nm`` on the active joints from ``onset_s`` on.

    Attributes
    ----------
    torque_Nm : tuple of float
        The step ``d_a = (d_a1, d_a2, ...)`` added to the actuator torques (N m), one
        value per actuated joint or one for all; the paper's (2, 2).
    onset_s : float
        Time the step starts (s), >= 0; the paper's 3.0. Zero before it.
    enters : {"torque", "acceleration"}
        How the step acts (DESIGN §10): as a torque at the active joints, through
        ``M^-1`` (default); or as an acceleration added to ``theta_ddot``, the ``d`` of
        the paper's second-order form (1) (then ``torque_Nm`` reads as rad/s²).
    """

    torque_Nm: tuple[float, ...] = (2.0, 2.0)
    onset_s: float = 3.0
    enters: Literal["torque", "acceleration"] = "torque"

    def __post_init__(self) -> None:
        if self.enters not in ENTERS:
            raise InputError(
                f"disturbance.enters={self.enters!r}: allowed 'torque', 'acceleration'"
            )
        torque = number_tuple("disturbance.torque_Nm", self.torque_Nm, per_joint=True)
        object.__setattr__(self, "torque_Nm", torque)
        checked_number("disturbance.onset_s", self.onset_s, nonnegative=True)

    @property
    def metrics_onset_s(self) -> float | None:
        """The onset the metrics measure from (s): ``onset_s`` when the step has a torque,
        None when it has none (the summary then has no disturbed window, no re-reaching)."""
        return disturbance_onset(self.torque_Nm, self.onset_s)


#: A scenario's groups of settings, each a dataclass (a dict of its fields reads as one).
_GROUPS = {"friction": Friction, "disturbance": Disturbance, "sampling": Sampling,
           "sensors": Sensors, "actuator": Actuator, "trajectory": Trajectory}  # fmt: skip


def controller_table(value: object) -> tuple[tuple[str, object], ...]:
    """A ``[controller]`` table (a dict with its law's ``name`` and parameters) as a scenario
    keeps it: pairs of a key and its value, lists as tuples.

    Raises
    ------
    InputError
        Not a table, or one without a ``name``.
    """
    if not isinstance(value, dict) or not isinstance(value.get("name"), str):
        raise InputError(f"controller={value!r}: needs a table [controller] with name = "
                         "\"NAME\" (or \"package.module:Class\") and its parameters")  # fmt: skip
    return tuple((str(k), tuple(v) if isinstance(v, list) else v) for k, v in value.items())


@dataclass(frozen=True)
class Scenario:
    """Everything one run of the experiment needs except the controller.

    Attributes
    ----------
    name : str
        Label in results and reports (default ``"paper"``).
    mechanism : str
        The mechanism: ``"five-bar"`` (default) or another built-in, or a description
        ``FILE.toml`` (:func:`~fivebar_smc.toolbox.dynamics.mechanism.load_mechanism`); a
        relative path in a scenario file is relative to that file.
    mechanism_text : str, optional
        The description's TOML text itself, used instead of reading ``mechanism`` (which then
        only names it): how a run's record travels to another folder or machine (``simulate
        --from``). Parsed as data, as a file is. None (default): read ``mechanism``.
    parameters : tuple of (str, float)
        The true plant: values of the mechanism's own parameters (a ``[parameters]`` table,
        by the description's names) that differ from its defaults; the five-bar's defaults
        are Table 1 (``m11``, ``r21``, ``Iz12`` …). Empty (default): the defaults. An old
        file's ``[plant]`` table reads as this one.
    estimate_com_scale : float
        The controllers' model uses every centre-of-mass distance times this
        (the paper: 0.9).
    friction : Friction
        Joint friction of the true plant (default: the paper's (39)).
    disturbance : Disturbance
        External torque step (default: (2, 2) N m from 3 s).
    trajectory : Trajectory, optional
        The desired path (:mod:`fivebar_smc.toolbox.sim.desired_path`): a circle, a line, a
        figure-eight, waypoints, or joint-space sinusoids or points. None (default): the
        mechanism's own, the default circle (DESIGN §4) where its task space is square,
        else joint sinusoids of 0.3 rad at 0.25 Hz about its example configuration
        (:func:`~fivebar_smc.toolbox.sim.run_setup.default_joint_path`). An old file's
        ``[circle]`` table reads as ``kind = "circle"`` with its fields.
    tracking_tube_rad : float
        The tube about the desired path (rad, > 0): a run whose joint error leaves it has
        lost tracking, which its summary reports apart from a numerical divergence
        (:func:`~fivebar_smc.analysis.tracking.tracking_lost_at`; default 0.5 rad).
    initial_theta_rad : tuple of float, optional
        Actuated angles at t = 0 (rad), one per joint. None (default): from
        ``initial_position_m``.
    initial_position_m : tuple of float, optional
        End-effector start (x, y) (m), mapped to the actuated angles by the true plant's
        inverse kinematics. None (default): the mechanism's own start where it has one
        (the five-bar: 1 cm above the default circle's top, (0.066, 0.21)), else the
        desired path's start.
    initial_velocity_rad_s : tuple of float
        Actuated joint rates at t = 0 (rad/s), one per joint or one for all; default 0.
    controller : tuple of (str, object), optional
        The controller ``simulate`` runs when no ``--controller`` is given (a ``[controller]``
        table: ``name = "NAME"`` or ``"package.module:Class"``, then its parameters); None
        (default): none. A run's record names the controller it ran either way.
    duration_s : float
        Horizon (s), > 0; default 10.
    dt_s : float
        Fixed step and output sampling interval (s), > 0 and at most
        ``duration_s``, with at most 1e7 steps; default 0.001, the paper's step.
    uncertainty : tuple of (str, float, float), optional
        Ranges ``(name, low, high)`` that a sweep samples uniformly (see
        :mod:`fivebar_smc.toolbox.studies.sweep`; in TOML ``NAME = [low, high]``, or
        ``NAME = 0.1`` for +-10 % about the nominal value). None (default): the sweep's
        default ranges (:func:`~fivebar_smc.toolbox.studies.sweep.sweep_ranges`).
    sampling, sensors, actuator : Sampling, Sensors, Actuator
        The controller's clock, the sensors it reads through and the motors it drives
        (:mod:`fivebar_smc.toolbox.sim.hardware`); ideal by default, as in the paper.

    Raises
    ------
    InputError
        A value that is not finite, or out of the ranges above.
    """

    name: str = "paper"
    estimate_com_scale: float = 0.9
    friction: Friction = field(default_factory=Friction)
    disturbance: Disturbance = field(default_factory=Disturbance)
    initial_position_m: tuple[float, float] | None = None
    initial_velocity_rad_s: tuple[float, ...] = (0.0, 0.0)
    duration_s: float = 10.0
    dt_s: float = 0.001
    #: Ranges ``(name, low, high)`` that ``fivebar-smc sweep`` samples (see :mod:`fivebar_smc.toolbox.studies.sweep`).
    uncertainty: tuple[tuple[str, float, float], ...] | None = None
    sampling: Sampling = field(default_factory=Sampling)
    sensors: Sensors = field(default_factory=Sensors)
    actuator: Actuator = field(default_factory=Actuator)
    trajectory: Trajectory | None = None
    mechanism: str = "five-bar"
    mechanism_text: str | None = None
    tracking_tube_rad: float = TRACKING_TUBE_RAD
    parameters: tuple[tuple[str, float], ...] = ()
    initial_theta_rad: tuple[float, ...] | None = None
    controller: tuple[tuple[str, object], ...] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        # A group given as a dict of its fields (as a TOML table gives it) is read as its
        # class; any other type is refused naming the field.
        for name, cls in _GROUPS.items():
            value = getattr(self, name)
            if isinstance(value, dict):
                set_(self, name, from_record(cls, value, f"{name}."))
            elif not isinstance(value, cls) and not (name == "trajectory" and value is None):
                raise InputError(
                    f"{name}={value!r}: needs a {cls.__name__} (or a dict of its fields)"
                )
        if self.controller is not None and not isinstance(self.controller, tuple):
            set_(self, "controller", controller_table(self.controller))  # a dict, else refused
        checked_number("estimate_com_scale", self.estimate_com_scale, positive=True)
        checked_number("tracking_tube_rad", self.tracking_tube_rad, positive=True)
        # Lists and arrays kept as the tuples the fields declare (a scenario hashes by value).
        if self.uncertainty is not None:  # the names: by the sweep, against the mechanism
            set_(self, "uncertainty", check_ranges(self.uncertainty, allowed=None))
        for name, size in (("initial_position_m", 2), ("initial_velocity_rad_s", None),
                           ("initial_theta_rad", None)):  # fmt: skip
            if getattr(self, name) is not None:
                per_joint = name == "initial_velocity_rad_s"  # one rate for every joint
                set_(self, name, number_tuple(name, getattr(self, name), size, per_joint=per_joint))
        if isinstance(self.mechanism, os.PathLike):  # a Path names its file as a string does
            set_(self, "mechanism", os.fspath(self.mechanism))
        if not isinstance(self.mechanism, str) or not self.mechanism:
            raise InputError(f"mechanism={self.mechanism!r}: needs a built-in name or a FILE.toml")
        if self.mechanism_text is not None and not isinstance(self.mechanism_text, str):
            raise InputError("mechanism_text: needs the description's TOML text, or none")
        # A dict of values, or pairs of a name and a value.
        pairs = self.parameters.items() if isinstance(self.parameters, dict) else self.parameters
        for k, pair in enumerate(pairs):
            if not isinstance(pair, tuple | list) or len(pair) != 2 or not isinstance(pair[0], str):
                raise InputError(
                    f"parameters[{k}]={pair!r}: needs a parameter's name and its value"
                )
            checked_number(f"parameters.{pair[0]}", pair[1])
        # By name: the same table, however it was written, is the same scenario.
        set_(self, "parameters", tuple(sorted(dict(pairs).items())))
        checked_number("duration_s", self.duration_s, positive=True)
        checked_number("dt_s", self.dt_s, positive=True)
        if self.dt_s > self.duration_s:
            raise InputError(f"dt_s={self.dt_s!r}: must not exceed duration_s={self.duration_s!r}")
        steps = self.duration_s / self.dt_s
        if steps > 10_000_000:
            raise InputError(f"duration_s / dt_s = {steps:.3g} steps: at most 1e7 allowed")
        # A horizon the steps do not fill would end short of it (at round(steps) dt) while the
        # run says it simulated the whole: the same rule as a sampled loop's periods below.
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise InputError(
                f"dt_s={self.dt_s!r}: needs to divide duration_s={self.duration_s!r} "
                f"(a whole number of steps; here {steps:.6g})"
            )
        if not self.hardware.ideal:
            h, substeps = self.hardware.plant_substeps(self.dt_s)  # a plant step that fits
            period = self.hardware.control_period(self.dt_s)
            periods = self.duration_s / period
            if period > self.duration_s or abs(periods - round(periods)) > 1e-9 * periods:
                raise InputError(
                    f"duration_s={self.duration_s!r}: needs a whole number of control periods "
                    f"of {period:g} s (sampling.control_rate_hz={1 / period:g})"
                )
            if round(periods) * substeps > 10_000_000:  # the rollout's calls, as for dt_s above
                raise InputError(
                    f"duration_s={self.duration_s!r}: {round(periods) * substeps:.3g} plant steps "
                    f"of {h:g} s, at most 1e7 allowed (the plant step: sampling.plant_dt_s, else "
                    "dt_s or the largest step below it that divides the control period)"
                )

    @property
    def as_torques(self) -> bool:
        """Whether friction and the disturbance both act as torques (the default reading; the
        only one MuJoCo's model and the peer ports implement)."""
        return self.friction.enters == "torque" and self.disturbance.enters == "torque"

    @functools.cached_property
    def hardware(self) -> Hardware:
        """The sampling, sensors and actuator together."""
        return Hardware(self.sampling, self.sensors, self.actuator)

    @functools.cached_property
    def steps(self) -> int:
        """Number of fixed steps over the horizon."""
        return round(self.duration_s / self.dt_s)

    @functools.cached_property
    def loop_steps(self) -> int:
        """Steps of the simulated loop over the horizon: :attr:`steps`, or the control
        periods of a sampled loop (:mod:`fivebar_smc.toolbox.sim.sampled_loop`)."""
        if self.hardware.ideal:
            return self.steps
        return round(self.duration_s / self.hardware.control_period(self.dt_s))

    @property
    def plant(self) -> FiveBarParameters:
        """The five-bar's true parameters as :class:`FiveBarParameters` (Table 1 with
        :attr:`parameters` applied), for the five-bar's own ports (NumPy, Numba, JAX, C)."""
        return replace(FiveBarParameters(), **dict(self.parameters))

    def estimated_plant(self) -> FiveBarParameters:
        """The five-bar's model parameters as :class:`FiveBarParameters` (r_hat = scale r)."""
        return self.plant.with_com_scale(self.estimate_com_scale)

    def with_parameters(self, **values: float) -> Scenario:
        """A copy whose :attr:`parameters` also set ``values``.

        Parameters
        ----------
        **values : float
            Parameter values by the mechanism's names (e.g. ``m11=0.9`` on the five-bar).
        """
        return replace(self, parameters=tuple({**dict(self.parameters), **values}.items()))


#: The built-in scenarios by name: ``"paper"`` (the default: friction (39), the disturbance
#: step, ``r_hat = 0.9 r``), ``"nominal"`` (no friction, no disturbance) and
#: ``"smooth-friction"`` (``tanh`` friction, the paper's disturbance).
BUILTIN: dict[str, Scenario] = {
    "paper": Scenario(),
    "nominal": Scenario(
        name="nominal",
        friction=Friction(model="none", coulomb_Nm=0.0, viscous_Nms=0.0),
        disturbance=Disturbance(torque_Nm=(0.0, 0.0)),
    ),
    "smooth-friction": Scenario(name="smooth-friction", friction=Friction(model="tanh")),
}


def _override(obj: object, table: dict, prefix: str) -> object:
    hints = typing.get_type_hints(type(obj))
    names = {f.name for f in fields(obj)}
    uncertainty = None
    if isinstance(obj, Scenario):
        table = _legacy_table(table)
        uncertainty = table.pop("uncertainty", None)  # last: its spans read the nominal values
    changes = {}
    for key, value in table.items():
        full = f"{prefix}{key}"
        if key not in names:
            raise InputError(f"unknown scenario key {full!r}; allowed: {', '.join(sorted(names))}")
        current = getattr(obj, key)
        if key == "trajectory" and isinstance(obj, Scenario) and current is None:
            current = Trajectory()  # a table sets the fields it names, the rest their defaults
        if key == "controller" and isinstance(obj, Scenario):
            changes[key] = controller_table(value)
        elif key == "parameters" and isinstance(obj, Scenario):
            if not isinstance(value, dict):
                raise InputError(
                    f"parameters={value!r}: needs a table [parameters] of NAME = value"
                )
            given = {**dict(obj.parameters), **{str(k): coerce(f"parameters.{k}", v, float)
                                                  for k, v in value.items()}}  # fmt: skip
            changes[key] = tuple(given.items())
        elif hasattr(current, "__dataclass_fields__"):
            if not isinstance(value, dict):
                raise InputError(f"{full}={value!r}: needs a table [{full}]")
            changes[key] = _override(current, value, f"{full}.")
        else:
            changes[key] = coerce(full, value, hints[key])
    try:
        out = replace(obj, **changes)
    except InputError:
        raise
    except (TypeError, ValueError) as exc:
        raise InputError(f"{prefix.rstrip('.') or 'scenario'}: {exc}") from None
    if uncertainty is not None:
        out = replace(out, uncertainty=_uncertainty(uncertainty, out))
    return out


#: The fields of an old file's ``[circle]`` table, now those of ``kind = "circle"``.
_CIRCLE_FIELDS = ("centre_m", "radius_m", "rate_rad_s", "start_angle_rad")


def _legacy_table(table: dict, record: bool = False) -> dict:
    """An old scenario table (a file's or a record's) on today's fields: ``plant`` (the
    five-bar's Table 1) is the one parameter table, ``circle`` the circle kind's fields.

    In a record, where every field was written, the values that meant "not set" then read
    as not set now: the five-bar's start (0.066, 0.21), an empty list, the default path.
    A record's circle beside another kind of path had no effect, and is dropped; a file's
    is refused (it names a table that does nothing).
    """
    if "plant" not in table and "circle" not in table:
        return table
    out = dict(table)
    plant = out.pop("plant", None)
    if plant is not None:
        if not isinstance(plant, dict):
            raise InputError(f"plant={plant!r}: needs a table [plant] of NAME = value")
        table1 = FiveBarParameters().as_dict()
        unknown = sorted(set(plant) - set(table1))
        if unknown:
            raise InputError(f"unknown scenario key 'plant.{unknown[0]}'; allowed: "
                             f"{', '.join(sorted(table1))}")  # fmt: skip
        # A record wrote all of Table 1: only what differs from it was set.
        own = {k: v for k, v in plant.items() if not (record and table1.get(k) == v)}
        given = out.get("parameters", {})
        try:
            given = dict(given)  # a file's table, or a record's [[NAME, value], ...]
        except (TypeError, ValueError):
            raise InputError(f"parameters={given!r}: needs NAME = value pairs") from None
        out["parameters"] = {**own, **given} if not record else [[k, v] for k, v in
                                                                   {**own, **given}.items()]  # fmt: skip
    circle = out.pop("circle", None)
    if circle is not None:
        if not isinstance(circle, dict) or set(circle) - set(_CIRCLE_FIELDS):
            raise InputError(f"circle={circle!r}: needs a table [circle] of "
                             f"{', '.join(_CIRCLE_FIELDS)}")  # fmt: skip
        path = out.get("trajectory")
        path = dict(path) if isinstance(path, dict) else {}
        default = to_record(Trajectory())
        unset = record and {**default, **path} == default
        if path.get("kind", "circle") == "circle":
            circle = {k: v for k, v in circle.items() if not (record and v == default[k])}
            if not (unset and not circle):
                out["trajectory"] = {**path, **circle}
            elif "trajectory" in out:
                out["trajectory"] = None
        elif not record and circle:
            raise InputError(f"circle: read only by trajectory.kind='circle', not "
                             f"{path['kind']!r}; remove [circle]")  # fmt: skip
    if record:
        if out.get("initial_position_m") in ([0.066, 0.21], (0.066, 0.21)):
            out["initial_position_m"] = None  # the five-bar's start, written as if set
        for key in ("initial_theta_rad", "uncertainty", "controller"):
            if out.get(key) in ([], ()):
                out[key] = None
    return out


#: The default span of a mechanism's parameter in a sweep: +-10 % of its value.
RELATIVE_UNCERTAINTY = 0.1
#: What a sweep varies besides a mechanism's parameters: friction and the disturbance, over
#: the spans the report's robustness map covers.
ENVIRONMENT_RANGES: tuple[tuple[str, float, float], ...] = (
    ("coulomb_Nm", 0.0, 0.3),
    ("viscous_Nms", 0.5, 0.9),
    ("disturbance_Nm", 0.0, 2.0),
    ("onset_s", 2.5, 3.5),
)


def check_ranges(
    ranges,
    allowed: Collection[str] | None = None,
    structural: Collection[str] = (),
    gravity: Collection[str] = (),
) -> tuple[tuple[str, float, float], ...]:
    """Validate ``(name, low, high)`` triples; raise :class:`InputError` naming the bad one.

    Parameters
    ----------
    ranges : iterable of (str, float, float)
        The ranges.
    allowed : collection of str, optional
        The names a range may have (the sweep's, from the mechanism); None (default): any
        (checked later, against the mechanism the sweep runs on).
    structural : collection of str
        Parameters that fix the kinematics, refused with that reason.
    gravity : collection of str
        Parameters that are gravity alone, refused saying so.
    """
    out = []
    if isinstance(ranges, dict):  # NAME: (low, high), as a table gives them
        ranges = [(name, *span) if isinstance(span, list | tuple) else (name, span)
                  for name, span in ranges.items()]  # fmt: skip
    for k, triple in enumerate(ranges):
        if (
            not isinstance(triple, list | tuple)
            or len(triple) != 3
            or not isinstance(triple[0], str)
        ):
            raise InputError(
                f"uncertainty[{k}]={triple!r}: needs a parameter's name, a low and a high value"
            )
        name, lo, hi = triple
        if any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in (lo, hi)):
            raise InputError(f"uncertainty.{name}=[{lo!r}, {hi!r}]: needs a low and a high number")
        if allowed is not None and name not in allowed:
            what = ""
            if name in structural:
                what = "lengths change the mechanism's structure and cannot be swept; "
            elif name in gravity:
                what = "gravity is not among what a sweep varies; "
            raise InputError(f"uncertainty.{name}: {what}allowed {', '.join(sorted(allowed))}")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise InputError(f"uncertainty.{name}=[{lo!r}, {hi!r}]: needs finite low <= high")
        out.append((name, float(lo), float(hi)))
    return tuple(out)


def _uncertainty(table: object, sc: Scenario) -> tuple[tuple[str, float, float], ...]:
    """A ``[uncertainty]`` table as ranges for ``sc``: ``NAME = [low, high]``, or ``NAME = r``
    for +-``r`` about the nominal value (:func:`relative_span`), checked against its
    mechanism."""
    if not isinstance(table, dict):
        raise InputError(f"uncertainty={table!r}: needs a table [uncertainty] of NAME = "
                         "[low, high], or NAME = 0.1 for +-10 %")  # fmt: skip
    nominal: dict[str, float] | None = None
    triples = []
    for name, v in table.items():
        if isinstance(v, int | float) and not isinstance(v, bool):
            nominal = nominal_values(sc) if nominal is None else nominal
            triples.append((name, *relative_span(name, v, nominal)))
        else:
            triples.append((name, *coerce(f"uncertainty.{name}", v, tuple[float, float])))
    return check_uncertainty(triples, scenario_mechanism(sc))


def relative_span(name: str, r: float, nominal: dict[str, float]) -> tuple[float, float]:
    """``(low, high)`` of ``NAME = r``: ``nominal[name] (1 -+ r)``, in order.

    Parameters
    ----------
    name : str
        The parameter's or the environment's name (:func:`nominal_values`).
    r : float
        The relative span, in (0, 1) (0.1: +-10 %).
    nominal : dict of str -> float
        The nominal values, e.g. :func:`nominal_values` of the scenario.

    Raises
    ------
    InputError
        ``r`` not in (0, 1), no nominal value of that name, or a nominal value of 0 (whose
        relative span is empty).
    """
    if not 0 < r < 1:
        raise InputError(f"uncertainty.{name}={r!r}: a relative span must be in (0, 1) "
                         "(0.1 for +-10 % about the nominal value), or give [low, high]")  # fmt: skip
    if name not in nominal:
        raise InputError(f"uncertainty.{name}={r!r}: no nominal value to span; allowed "
                         f"{', '.join(nominal)}, or give [low, high]")  # fmt: skip
    v = nominal[name]
    if v == 0:
        raise InputError(f"uncertainty.{name}={r!r}: its nominal value is 0, so a relative "
                         "span is empty; give [low, high]")  # fmt: skip
    lo, hi = sorted((v * (1 - r), v * (1 + r)))
    return lo, hi


def nominal_values(sc: Scenario) -> dict[str, float]:
    """The nominal value of every name a range may have: the mechanism's parameters (its
    defaults with ``sc.parameters``) and the environment's (:data:`ENVIRONMENT_RANGES`;
    ``disturbance_Nm`` only where every joint's step is the same).

    Parameters
    ----------
    sc : Scenario
        The scenario whose values are nominal.

    Raises
    ------
    InputError
        The mechanism cannot be read, or its parameters are not valid.
    """
    mechanism = scenario_mechanism(sc)
    values = dict(zip(mechanism.parameter_names,
                      map(float, mechanism.values(dict(sc.parameters))), strict=True))  # fmt: skip
    torques = set(sc.disturbance.torque_Nm)
    return {**values, "coulomb_Nm": sc.friction.coulomb_Nm, "viscous_Nms": sc.friction.viscous_Nms,
            "onset_s": sc.disturbance.onset_s,
            **({"disturbance_Nm": torques.pop()} if len(torques) == 1 else {})}  # fmt: skip


def scenario_mechanism(sc: Scenario) -> Mechanism:
    """The mechanism ``sc`` runs on: its ``mechanism_text`` where it holds one (a record's),
    else the built-in or file ``sc.mechanism`` names.

    Parameters
    ----------
    sc : Scenario
        The scenario.

    Raises
    ------
    InputError
        An unknown mechanism, a file that cannot be read or a description that is not valid.
    """
    # Here, not at the top: a description is parsed by sympy, which reading a scenario without
    # ranges (and a planned run) does not need.
    from ..dynamics.mechanism import load_mechanism, mechanism_from_text

    if sc.mechanism_text is None:
        return load_mechanism(sc.mechanism)
    return mechanism_from_text(sc.mechanism_text, scenario_mechanism_source(sc))


def scenario_mechanism_source(sc: Scenario) -> str:
    """The :attr:`~fivebar_smc.toolbox.dynamics.mechanism.Mechanism.source` of
    :func:`scenario_mechanism`'s mechanism, without reading its record: enough to tell the
    paper's five-bar (``is_papers_mechanism``), and it loads no CasADi (a warm ``simulate``
    printed as text took CasADi's import for this alone, to decide on its path line).

    Raises
    ------
    InputError
        As :func:`scenario_mechanism`: neither a built-in name nor a readable description file.
    """
    if sc.mechanism_text is not None:
        return f"{sc.mechanism} (as recorded)"
    try:
        return description_text(sc.mechanism)[1]
    except DescriptionError as exc:
        raise InputError(str(exc)) from None


def check_uncertainty(ranges, mechanism: Mechanism) -> tuple[tuple[str, float, float], ...]:
    """``ranges`` checked against what a sweep on ``mechanism`` may vary: its
    :attr:`~fivebar_smc.toolbox.dynamics.mechanism.Mechanism.uncertain_names` and the
    environment's (:data:`ENVIRONMENT_RANGES`); a length or base is refused as structural.

    Parameters
    ----------
    ranges : iterable of (str, float, float)
        ``(name, low, high)``.
    mechanism : Mechanism
        The mechanism the ranges vary.

    Raises
    ------
    InputError
        A name the sweep cannot vary, or a range that is not finite low <= high.
    """
    names = mechanism.parameter_names
    structural = {names[i] for i in mechanism.geometry_index}
    gravity = {names[i] for i in mechanism.gravity_index}
    allowed = {*mechanism.uncertain_names, *(r[0] for r in ENVIRONMENT_RANGES)}
    return check_ranges(ranges, allowed, structural, gravity)


def scenario_record(scenario: Scenario) -> dict:
    """Every value of ``scenario``, JSON-ready (see :func:`scenario_from_record`).

    Parameters
    ----------
    scenario : Scenario
        The resolved scenario of a run.
    """
    try:  # a run's provenance records its scenario every run: kept by value, as JSON
        text = _RECORDS.get(scenario)
    except TypeError:  # a field that does not hash
        return to_record(scenario)
    if text is None:
        text = _RECORDS[scenario] = json.dumps(to_record(scenario))
    return json.loads(text)  # a fresh copy each time: the caller may change it


def scenario_key(scenario: Scenario) -> object:
    """What a process keeps a thing computed from ``scenario`` under (a run's plan key): the
    scenario itself where it is a value all the way down
    (:func:`~fivebar_smc.toolbox.storage.memo.is_value`), otherwise its identity with its
    record as it is now: a ``[controller]`` table that holds a table (a law's adaptation
    options) is a dict, which does not hash.
    """
    return value_or_identity(scenario, lambda s: json.dumps(to_record(s), sort_keys=True))


#: Scenario records as JSON, by the scenario's value (:func:`scenario_record`).
_RECORDS = memo("scenario records", 64)


def scenario_from_record(record: dict) -> Scenario:
    """The scenario :func:`scenario_record` wrote, value for value.

    Parameters
    ----------
    record : dict
        Every field of :class:`Scenario` (absent ones take their defaults).

    Raises
    ------
    InputError
        An unknown key or a value of the wrong type or out of range, naming it.
    """
    if not isinstance(record, dict):
        raise InputError(f"scenario={record!r}: needs a table of fields")
    sc = from_record(Scenario, _legacy_table(record, record=True), "scenario.")
    if sc.uncertainty:  # its ranges' names, against its mechanism
        check_uncertainty(sc.uncertainty, scenario_mechanism(sc))
    return sc


def scenario_from_toml(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The TOML file. Its keys override those of the built-in scenario named by
        ``base`` (default ``"paper"``); ``name`` defaults to the file's stem.

    Returns
    -------
    Scenario

    Raises
    ------
    InputError
        The file cannot be read or parsed, names an unknown built-in or key, or
        gives a value of the wrong type or out of range.
    """
    path = Path(path)
    what = f"scenario file {str(path)!r}"
    table = parse_toml(read_settings_text(path, "scenario file"), what)
    if "chains" in table and "base" not in table:  # a mechanism's description, given for a scenario
        raise InputError(
            f"{what}: is a mechanism description (it has [[chains]]), not a scenario; name it "
            f'in a scenario (mechanism = "{path.name}"), or give it as --mechanism to the '
            "commands that take one (simulate, derive, dynamics, export)"
        )
    base_name = table.pop("base", "paper")
    if not isinstance(base_name, str) or base_name not in BUILTIN:
        raise InputError(f"base={base_name!r}: allowed {', '.join(BUILTIN)}")
    table.setdefault("name", path.stem)
    mechanism = table.get("mechanism")
    if (
        isinstance(mechanism, str)
        and mechanism.endswith(".toml")
        and not Path(mechanism).is_absolute()
    ):
        table["mechanism"] = str(path.parent / mechanism)  # relative to the scenario file
    return _override(BUILTIN[base_name], table, "")


def as_scenario(scenario: Scenario | str | os.PathLike) -> Scenario:
    """``scenario`` itself, or the one its name or TOML path loads (:func:`load_scenario`):
    what every function that runs a scenario takes.

    Raises
    ------
    InputError
        An unknown name, a file :func:`scenario_from_toml` refuses, or neither a scenario
        nor a name or a path.
    """
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def load_scenario(name_or_path: str | os.PathLike) -> Scenario:
    """A built-in scenario by name, or a TOML file by path (ending in ``.toml``).

    Parameters
    ----------
    name_or_path : str or path
        A key of :data:`BUILTIN` (``"paper"``, ``"nominal"``, ``"smooth-friction"``)
        or the path of a ``.toml`` file (see :func:`scenario_from_toml`).

    Returns
    -------
    Scenario

    Raises
    ------
    InputError
        Neither a built-in name nor a ``.toml`` path, or a file
        :func:`scenario_from_toml` refuses.
    """
    if isinstance(name_or_path, os.PathLike):
        name_or_path = os.fspath(name_or_path)
    if not isinstance(name_or_path, str):
        raise InputError(f"scenario {name_or_path!r}: needs a name ({', '.join(BUILTIN)}) or "
                         "the path of a FILE.toml")  # fmt: skip
    if name_or_path in BUILTIN:
        return BUILTIN[name_or_path]
    if name_or_path.endswith(".toml"):
        return scenario_from_toml(name_or_path)
    raise InputError(f"scenario {name_or_path!r}: allowed {', '.join(BUILTIN)} or a FILE.toml")
