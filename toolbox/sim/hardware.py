"""What stands between a control law and a real robot: sampling, sensors, actuators (DESIGN §12).

Three frozen tables of a scenario, each ideal by default, so the paper's
experiment (a continuous controller that reads the exact state and the exact
joint acceleration, and unlimited torque) is unchanged unless one is set::

    [sampling]
    control_rate_hz = 500      # the controller runs every 2 ms, zero-order hold
    delay_samples = 1          # its torque is applied one sample late
    plant_dt_s = 0.0005        # the plant is integrated (RK4) at 0.5 ms
    [sensors]
    encoder_counts_per_rev = 65536
    noise_rad = 1e-5
    estimator = "levant"       # velocity and acceleration from the positions
    [actuator]
    torque_limit_Nm = 5.0      # or one per joint: [5.0, 4.0]
    lag_s = 0.002              # first-order motor lag

A scenario with any of them set runs as a sampled-data loop
(:mod:`fivebar_smc.toolbox.sim.sampled_loop`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

from ..errors import InputError
from ..storage.records import shown

#: The longest RK4 step, in time constants, that keeps a first-order lag's decay stable: RK4's
#: stability polynomial reaches |R(z)| = 1 on the negative real axis at z = -2.78529.
RK4_STABLE_LAG = 2.785
#: How a law gets the joint velocity and acceleration it reads.
ESTIMATORS = ("ideal", "difference", "filtered", "levant")


def _number(key: str, value: object, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{key}={value!r}: needs a finite number")
    if value < 0 or (positive and value == 0):
        raise InputError(f"{key}={value!r}: must be {'> 0' if positive else '>= 0'}")
    return float(value)


@dataclass(frozen=True)
class Sampling:
    """The controller's clock.

    Attributes
    ----------
    control_rate_hz : float, optional
        Rate at which the law runs (Hz), > 0; its torque is held (zero-order hold)
        between samples and its own states (integrals, adaptive laws, the switching
        term) are updated once a sample (explicit Euler over the period). ``None``:
        ``1 / dt_s`` when the sensors or the actuator make the loop a sampled one,
        else the continuous controller of the paper.
    delay_samples : int
        0 (default) or 1: the torque computed from the sample at ``t_k`` is applied
        from ``t_k`` on, or from ``t_(k+1)`` on (one period of computation delay).
    plant_dt_s : float, optional
        The plant's RK4 step (s); it must divide the control period. ``None``: the
        scenario's ``dt_s`` when that divides the period, else the period.
    """

    control_rate_hz: float | None = None
    delay_samples: int = 0
    plant_dt_s: float | None = None

    def __post_init__(self) -> None:
        if self.control_rate_hz is not None:
            _number("sampling.control_rate_hz", self.control_rate_hz, positive=True)
        if self.delay_samples not in (0, 1) or isinstance(self.delay_samples, bool):
            raise InputError(f"sampling.delay_samples={self.delay_samples!r}: allowed 0, 1")
        if self.plant_dt_s is not None:
            _number("sampling.plant_dt_s", self.plant_dt_s, positive=True)

    @functools.cached_property
    def ideal(self) -> bool:
        """Whether this is the paper's continuous controller."""
        return self.control_rate_hz is None and self.delay_samples == 0 and self.plant_dt_s is None


@dataclass(frozen=True)
class Sensors:
    """Joint encoders and the estimators a law reads through.

    Attributes
    ----------
    encoder_counts_per_rev : int, optional
        Encoder resolution: a measured angle is the nearest multiple of
        ``2 pi / counts`` (rad). ``None`` (default): exact angles.
    noise_rad : float
        Standard deviation of a zero-mean Gaussian noise added to each measured angle
        before quantisation (rad), >= 0; default 0.
    noise_seed : int
        Seed of that noise (NumPy's ``default_rng``); the same seed gives the same run.
    estimator : {"ideal", "difference", "filtered", "levant"}
        Where the law's joint velocity and acceleration come from:
        ``"ideal"`` (default): the plant's exact velocity and acceleration;
        ``"difference"``: backward differences of the measured angles;
        ``"filtered"``: those differences through ``filter_order`` first-order
        low-pass sections of cut-off ``filter_cutoff_hz``;
        ``"levant"``: Levant's robust exact differentiator of second order
        (:mod:`fivebar_smc.toolbox.sim.estimators`).
    filter_cutoff_hz : float
        Cut-off of each low-pass section (Hz), > 0 and below half the control rate;
        default 50.
    filter_order : int
        Number of first-order sections, 1 to 4; default 2.
    levant_lipschitz : float
        Levant's ``L``: a bound on the third derivative of the joint angle
        (rad/s³), > 0; default 1e4. It must bound the closed loop's jerk, not only the
        desired path's (about 10 rad/s³ on the paper's circle): with a 16-bit encoder
        at 1 kHz on ``nominal``, 1e4 is the smallest of 30, 100, ... 1e4 with which
        none of the SMC, STA, CTC and IFOTSMC laws diverges (the report's "Levant's L"
        panel shows the trade: a larger L amplifies the quantisation).
    """

    encoder_counts_per_rev: int | None = None
    noise_rad: float = 0.0
    noise_seed: int = 0
    estimator: Literal["ideal", "difference", "filtered", "levant"] = "ideal"
    filter_cutoff_hz: float = 50.0
    filter_order: int = 2
    levant_lipschitz: float = 1e4

    def __post_init__(self) -> None:
        counts = self.encoder_counts_per_rev
        if counts is not None and (
            isinstance(counts, bool) or not isinstance(counts, int) or not 2 <= counts <= 2**53
        ):
            raise InputError(
                f"sensors.encoder_counts_per_rev={shown(counts)}: needs a whole number from 2 to 2**53 "
                "(or leave it out: exact angles)"
            )
        _number("sensors.noise_rad", self.noise_rad)
        if (
            isinstance(self.noise_seed, bool)
            or not isinstance(self.noise_seed, int)
            or self.noise_seed < 0
        ):
            raise InputError(f"sensors.noise_seed={self.noise_seed!r}: needs a whole number >= 0")
        if self.estimator not in ESTIMATORS:
            raise InputError(
                f"sensors.estimator={self.estimator!r}: allowed {', '.join(ESTIMATORS)}"
            )
        _number("sensors.filter_cutoff_hz", self.filter_cutoff_hz, positive=True)
        if self.filter_order not in (1, 2, 3, 4) or isinstance(self.filter_order, bool):
            raise InputError(f"sensors.filter_order={self.filter_order!r}: allowed 1, 2, 3, 4")
        _number("sensors.levant_lipschitz", self.levant_lipschitz, positive=True)

    @property
    def quantum_rad(self) -> float:
        """One encoder count (rad); 0 for exact angles."""
        return (
            0.0
            if self.encoder_counts_per_rev is None
            else 2 * math.pi / self.encoder_counts_per_rev
        )

    @functools.cached_property
    def ideal(self) -> bool:
        """Whether the law reads the exact state and acceleration."""
        return (
            self.encoder_counts_per_rev is None
            and self.noise_rad == 0
            and self.estimator == "ideal"
        )


@dataclass(frozen=True)
class Actuator:
    """The motors between the law's torque command and the joints.

    Attributes
    ----------
    torque_limit_Nm : tuple of float, optional
        Saturation of the command on each joint (N m), each > 0; ``None`` (default):
        unlimited. A TOML number applies to every joint.
    lag_s : float
        Time constant of a first-order motor lag ``tau' = (sat(u) - tau) / lag_s`` (s),
        >= 0; 0 (default): the joints get the saturated command at once.
    """

    torque_limit_Nm: tuple[float, ...] | None = None
    lag_s: float = 0.0

    def __post_init__(self) -> None:
        limit = self.torque_limit_Nm
        if isinstance(limit, int | float) and not isinstance(limit, bool):
            object.__setattr__(self, "torque_limit_Nm", (float(limit),))  # one for every joint
        if self.torque_limit_Nm is not None:
            if isinstance(self.torque_limit_Nm, str) or not hasattr(
                self.torque_limit_Nm, "__iter__"
            ):
                raise InputError(
                    f"actuator.torque_limit_Nm={self.torque_limit_Nm!r}: needs a list of numbers"
                )
            # A list or an array kept as the tuple the field declares (it hashes by value).
            object.__setattr__(self, "torque_limit_Nm", tuple(self.torque_limit_Nm))
            one = len(self.torque_limit_Nm) == 1  # one value for every joint: named as written
            for k, v in enumerate(self.torque_limit_Nm):
                where = "" if one else f"[{k}]"
                _number(f"actuator.torque_limit_Nm{where}", v, positive=True)
        _number("actuator.lag_s", self.lag_s)

    def limits(self, n: int) -> tuple[float, ...]:
        """The limit of each of ``n`` joints (N m; ``inf`` where unlimited).

        Raises
        ------
        InputError
            A limit list of another length than ``n``.
        """
        if self.torque_limit_Nm is None:
            return (math.inf,) * n
        limits = self.torque_limit_Nm
        if len(limits) == 1:
            return limits * n
        if len(limits) != n:
            raise InputError(
                f"actuator.torque_limit_Nm={list(limits)!r}: needs 1 value (every joint) or {n}"
            )
        return limits

    @functools.cached_property
    def ideal(self) -> bool:
        """Whether the joints get the law's torque, unlimited and at once."""
        return self.torque_limit_Nm is None and self.lag_s == 0


@dataclass(frozen=True)
class Hardware:
    """A scenario's sampling, sensors and actuator together (see the module docstring).

    Attributes
    ----------
    sampling : Sampling
        The controller's clock.
    sensors : Sensors
        The encoders and the estimator.
    actuator : Actuator
        The motors.
    """

    sampling: Sampling
    sensors: Sensors
    actuator: Actuator

    @functools.cached_property
    def ideal(self) -> bool:
        """Whether the loop is the paper's continuous one."""
        return self.sampling.ideal and self.sensors.ideal and self.actuator.ideal

    def structure(self) -> tuple:
        """What a built loop depends on besides the hardware's parameter values (the encoder
        quantum, the estimator's settings, the limits and the lag are values)."""
        if self.ideal:
            return ("continuous",)
        sensors, actuator = self.sensors, self.actuator
        return ("sampled", self.sampling, sensors.estimator, sensors.filter_order,
                actuator.torque_limit_Nm is not None, actuator.lag_s > 0)  # fmt: skip

    def control_period(self, dt: float) -> float:
        """The controller's period (s): ``1 / control_rate_hz``, or ``dt`` when no rate is set."""
        rate = self.sampling.control_rate_hz
        return dt if rate is None else 1.0 / rate

    def plant_substeps(self, dt: float) -> tuple[float, int]:
        """The plant's RK4 step (s) and how many of them fill one control period.

        The step is ``sampling.plant_dt_s``, else ``dt`` where it divides the period, else the
        largest step below ``dt`` that does (``period / ceil(period / dt)``): never coarser
        than the scenario's step.

        Raises
        ------
        InputError
            A plant step that does not divide the period, a filter cut-off at or above half
            the control rate, or a motor lag the step would integrate unstably (a step above
            :data:`RK4_STABLE_LAG` times ``actuator.lag_s``).
        """
        period = self.control_period(dt)
        step = self.sampling.plant_dt_s
        if step is None:
            ratio = period / dt
            step = period / (round(ratio) if _divides(dt, period) else max(1, math.ceil(ratio)))
        if not _divides(step, period):
            raise InputError(
                f"sampling.plant_dt_s={step!r}: must divide the control period {period:g} s "
                f"(control_rate_hz={1 / period:g})"
            )
        if self.sensors.estimator == "filtered" and self.sensors.filter_cutoff_hz >= 0.5 / period:
            default = (
                " (the default)" if self.sensors.filter_cutoff_hz == _DEFAULT_CUTOFF_HZ else ""
            )
            raise InputError(
                f"sensors.filter_cutoff_hz={self.sensors.filter_cutoff_hz!r}{default}: must be "
                f"below half the control rate ({0.5 / period:g} Hz)"
            )
        substeps = round(period / step)
        h, lag = period / substeps, self.actuator.lag_s
        if lag > 0 and h > RK4_STABLE_LAG * lag:
            raise InputError(
                f"actuator.lag_s={lag!r}: the plant's RK4 step {h:g} s is {h / lag:.3g} times it, "
                f"and RK4 integrates a first-order lag stably only up to {RK4_STABLE_LAG:g} "
                f"times; set sampling.plant_dt_s to at most {RK4_STABLE_LAG * lag:.3g} s"
            )
        return h, substeps


#: The filtered estimator's cut-off where a scenario sets none (Hz).
_DEFAULT_CUTOFF_HZ = Sensors.__dataclass_fields__["filter_cutoff_hz"].default


def _divides(step: float, period: float) -> bool:
    ratio = period / step
    return ratio >= 1 - 1e-9 and abs(ratio - round(ratio)) < 1e-9 * max(1.0, ratio)
