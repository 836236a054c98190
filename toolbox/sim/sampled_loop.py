"""The closed loop as a real controller runs it: sampled, through sensors, into motors (DESIGN §12).

Once every control period ``T`` (sample ``k``, time ``t_k = k T``):

1. the encoders read ``y_k = Q(theta(t_k) + n_k)``: the true angles plus seeded
   noise, rounded to the encoder's count (:class:`~fivebar_smc.toolbox.sim.hardware.Sensors`);
2. the estimator gives the law its velocity and acceleration
   (:mod:`fivebar_smc.toolbox.sim.estimators`); the ideal one passes the plant's
   exact rate and its exact acceleration under the torque now applied;
3. the law computes ``u_k`` from ``y_k``, the estimates and its own states, which
   it then advances by explicit Euler over the period (``z_(k+1) = z_k + T z'``);
4. the actuator holds ``u_k`` (or ``u_(k-1)`` with a one-sample delay), saturated
   per joint, over the period, through a first-order lag if one is set;
5. the plant is integrated over the period by RK4 at its own step (several steps
   of ``plant_dt_s`` per period), with the held command.

Where the plant takes one step a period, the whole period is one CasADi function
``(x, t, p, w) -> (x_next, y)`` of the same shape as
:func:`~fivebar_smc.toolbox.sim.closed_loop.rk4_step`, so the compiled rollout, the lanes
and the virtual machine run it unchanged. ``x`` is
``(theta, dtheta, [motor torque], controller states, estimator states, [held u])``;
``p`` the plant's, the model's and the hardware's parameters (the encoder count, the
estimator's settings, the torque limits and the lag are values, so one build
serves every value); ``w`` the desired path at ``t_k`` and the noise ``n_k``.

Where it takes several (``substeps`` plant steps of ``h`` a period), the function is one
plant step instead, called ``substeps`` times a period at ``t_k + j h``, the way a
fixed-step multirate simulator runs a slower block on its sample hits: ``w`` carries a
last entry, 1 at a sample and 0 between; the law's states and the command are taken
anew at a sample and kept between; and ``x`` ends with the command the plant holds.
Unrolled into one function, the period's steps made its C grow with them (the first 2 s
run at 20 Hz with 1 ms plant steps took 17.5 s); one plant step builds alike at every rate
(1.0 s; DESIGN §12). The numbers are those of the unrolled period, a zero's sign aside
(a kept value is ``v + 0``; :meth:`SampledLoop.unrolled_step` gives that period).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import casadi as ca
import numpy as np

from ..codegen.rollout import FixedStep, sample_times
from ..controllers.base import ControlContext, Controller, for_joints
from ..controllers.model import ControlModel
from . import estimators
from .closed_loop import (
    LAW_SIGNALS,
    LOOP_SIGNALS,
    BindsStructure,
    LoopInputs,
    bind_structural,
    checked_law,
    plant_signals,
    runtime_gains,
    structural_entries,
)
from .hardware import Hardware
from .joint_trajectory import JointTrajectory, path_samples
from .plant import Plant

#: The signals a sampled loop computes: those of the continuous loop, ``u`` being the
#: torque at the joints, and ``u_cmd``, the law's command.
SAMPLED_SIGNALS = (*LOOP_SIGNALS, "u_cmd")


@dataclass(frozen=True)
class SampledLoop(BindsStructure):
    """The sampled-data closed loop as CasADi functions (see the module docstring).

    Attributes
    ----------
    step : casadi.Function
        ``(x, t, p, w) -> (x_next, y)``: one control period from ``t``, or one plant step
        where :attr:`substeps` > 1 (see the module); ``y`` the stacked signals
        :data:`SAMPLED_SIGNALS` at ``t`` (at a sample).
    final : casadi.Function
        ``(t, x, p, w) -> y`` at the last sample.
    measure : casadi.Function
        ``(theta, noise, p) -> y``: the encoders' reading of the angles (rad).
    controller_step : casadi.Function
        ``(t, y, dtheta_true, r, c, a_true, p) -> (u, c_next, u_law, s, u_sw, F_hat,
        Pi_hat, theta_hat_norm)``: the controller alone at one sample. ``y`` the
        readings, ``r`` the desired ``(theta_d, dtheta_d, ddtheta_d)``, ``c`` the law's
        states, then the estimator's, then the held command; ``u`` the (held, saturated)
        command to the motors, ``u_law`` the law's own torque this sample. ``dtheta_true``
        and ``a_true`` are read only by the ideal estimator.
    plant_step : casadi.Function
        ``(t, x, u, p) -> x_next``: the plant (``theta, dtheta`` and the motor torque
        with a lag) over one period from ``t`` under the held command ``u`` (built when
        first asked for where a period has several plant steps).
    cut_step : casadi.Function
        ``(x, t, p, w) -> (x_next, y, y_meas, u_applied)``: :attr:`step` with two of its
        values as outputs too, the encoders' reading (rad, ``(n,)``) and the command the
        plant holds (N m, ``(n,)``): the graph of :attr:`step`, with the same operations,
        where the deployed controller's C is cut from it
        (:mod:`fivebar_smc.toolbox.interop.c_controller`).
    period_functions : callable
        ``() -> (plant_step, step, final)``: the whole period unrolled into one function
        (:meth:`unrolled_step`), built once, when first asked for where a period has several
        plant steps.
    trajectory : JointTrajectory
    n : int
        Joints.
    period : float
        Control period (s).
    substeps : int
        Plant RK4 steps per period.
    parameter_values : ndarray
        Values of ``p``.
    n_states : int
        Size of ``x``.
    layout : dict of str -> slice
        Where ``theta``, ``dtheta``, ``tau``, ``z``, ``estimator``, ``held`` and
        ``applied`` (the command the plant holds, where :attr:`substeps` > 1) sit in ``x``.
    hardware : Hardware
        What the loop was built for (its structure; the values of a run may differ).
    names : tuple of str
        The signals ``y`` stacks, in order.
    bound : tuple of int
        Entries of ``p`` bound to their values at build (the structural ones).
    tuned : tuple of str
        The controller's gains that are runtime parameters, the last entries of ``p``.
    """

    step: ca.Function
    final: ca.Function
    measure: ca.Function
    controller_step: ca.Function
    cut_step: ca.Function
    period_functions: Callable[[], tuple[ca.Function, ...]] = field(repr=False, compare=False)
    trajectory: JointTrajectory
    n: int
    period: float
    substeps: int
    parameter_values: np.ndarray
    n_states: int
    layout: dict
    hardware: Hardware
    names: tuple[str, ...] = SAMPLED_SIGNALS
    bound: tuple[int, ...] = ()
    tuned: tuple[str, ...] = ()

    #: A sampled loop has no variable-step form: its plant steps by RK4 within the period.
    always_fixed_step: ClassVar[bool] = True

    @property
    def plant_step(self) -> ca.Function:
        """See the class's attributes."""
        return self.period_functions()[0]

    def unrolled_step(self) -> FixedStep:
        """The whole period as one step, its plant steps unrolled: what :meth:`fixed_step`
        gives where a period has one plant step, and the form a period of several had before
        it took one plant step a call (the same samples; the bench builds both)."""
        step, final = self.period_functions()[1:]
        return FixedStep(step, final, self.period)

    def fixed_step(self, dt: float, names: tuple[str, ...] = ()) -> FixedStep:
        """The loop's own step: one control period, or one plant step where a period has
        several (``dt`` and ``names`` are fixed by the loop's hardware and the signals it was
        built with)."""
        return FixedStep(self.step, self.final, self.period, self.substeps)

    def signal_slices(self, names: tuple[str, ...] = ()) -> dict[str, slice]:
        """Where each signal sits in the stacked outputs ``y`` (``names`` as for :meth:`split`)."""
        out, k = {}, 0
        for name in names or self.names:
            size = 2 if name == "P" else 1 if name in ("theta_hat_norm", "margin") else self.n
            out[name] = slice(k, k + size)
            k += size
        return out

    def split(self, y: np.ndarray, names: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
        """Stacked outputs (rows: signals, columns: samples) -> ``{signal: (samples, size)}``
        (``names`` must be the loop's own, as for :meth:`ClosedLoop.split`)."""
        return {name: y[rows].T for name, rows in self.signal_slices(names).items()}

    def initial_state(self, controller: Controller, theta0, dtheta0) -> np.ndarray:
        """``x`` at ``t = 0``: the robot at ``(theta0, dtheta0)`` (rad, rad/s), the motors at
        zero torque, the law at its initial state, the estimator started from the known state."""
        n, hw = self.n, self.hardware
        parts = [np.asarray(theta0, float), np.asarray(dtheta0, float)]
        if hw.actuator.lag_s > 0:
            parts.append(np.zeros(n))
        parts.append(controller.initial_state(n))
        parts.append(estimators.initial_state(hw.sensors, theta0, dtheta0, self.period))
        if hw.sampling.delay_samples:
            parts.append(np.zeros(n))
        if self.substeps > 1:
            parts.append(np.zeros(n))  # the held command: the first sample sets it
        return np.concatenate(parts)

    def parameters(
        self, plant_values, model_values, hardware: Hardware | None = None
    ) -> np.ndarray:
        """``p`` of one run: the plant's values, the model's, those of ``hardware`` (default:
        the loop's own; one of the same structure may differ in its values), the built gains."""
        hw = hardware_values(hardware or self.hardware, self.n, self.period)
        return self.with_default_gains(np.concatenate([plant_values, model_values, hw]))

    def inputs(
        self, steps: int, dt: float | None = None, hardware: Hardware | None = None
    ) -> LoopInputs:
        """The desired path at ``t_k`` and the encoder noise over ``steps`` control periods
        (``dt`` is unused: the period is the loop's).

        The noise is that of ``hardware`` (default: the loop's own): NumPy's
        ``default_rng(noise_seed)``, standard deviation ``noise_rad``, drawn sample by
        sample, joint by joint; ``w`` is ``(4 n, steps)``, ``w_end`` ``(4 n,)``
        (where :attr:`substeps` > 1, ``(4 n + 1, steps * substeps)`` and ``(4 n + 1,)``:
        each period's column at each of its plant steps, and 1 at a sample, 0 between).
        """
        n, sensors = self.n, (hardware or self.hardware).sensors
        times = sample_times(steps, self.period)
        # The path at t_k, sampled once per process for every run of it (no RK4 stages:
        # the law reads the path at its samples alone).
        ref = path_samples(self.trajectory, steps, self.period)
        noise = np.zeros((steps + 1, n))
        if sensors.noise_rad > 0:
            rng = np.random.default_rng(sensors.noise_seed)
            noise = sensors.noise_rad * rng.standard_normal((steps + 1, n))
        w = np.hstack([ref["theta_d"], ref["dtheta_d"], ref["ddtheta_d"], noise])
        if self.substeps > 1:  # each period's column at each of its plant steps, 1 at a sample
            # Written in place, column-major as the rollout reads it: no temporary the size of
            # the horizon's plant steps (a long horizon's largest array).
            per_step = np.empty((w.shape[1] + 1, steps * self.substeps), order="F")
            calls = per_step.T.reshape(steps, self.substeps, w.shape[1] + 1)  # a view
            calls[:, :, :-1] = w[:-1, None, :]
            calls[:, :, -1] = 0.0
            calls[:, 0, -1] = 1.0
            return LoopInputs((per_step, np.append(w[-1], 1.0)), ref, times)
        return LoopInputs((np.asfortranarray(w[:-1].T), np.ascontiguousarray(w[-1])), ref, times)


def hardware_values(hardware: Hardware, n: int, period: float) -> np.ndarray:
    """The hardware's entries of ``p``: encoder quantum (rad), the estimator's settings,
    the torque limit of each joint (N m) and the motor lag (s)."""
    return np.concatenate([
        [hardware.sensors.quantum_rad],
        estimators.parameter_values(hardware.sensors, period),
        hardware.actuator.limits(n),
        [hardware.actuator.lag_s],
    ])  # fmt: skip


def build_sampled_loop(
    plant: Plant,
    controller: Controller,
    model: ControlModel,
    *,
    trajectory: JointTrajectory,
    hardware: Hardware,
    dt: float,
    names: tuple[str, ...] = (),
    tuned: tuple[str, ...] = (),
) -> SampledLoop:
    """Assemble the sampled-data closed loop.

    Parameters
    ----------
    plant : Plant
        The true dynamics.
    controller : Controller
        The control law.
    model : ControlModel
        What the controller believes about the plant.
    trajectory : JointTrajectory
        The desired path.
    hardware : Hardware
        Sampling, sensors and actuator.
    dt : float
        The scenario's step (s): the control period when no rate is set, and the
        plant's step when none is set and it divides the period.
    names : tuple of str
        The signals the loop outputs (default all of :data:`SAMPLED_SIGNALS`).
    tuned : tuple of str
        Gains of ``controller`` to take at runtime, the last entries of ``p`` (default none).

    Returns
    -------
    SampledLoop

    Raises
    ------
    InputError
        A plant step that does not divide the period, too many of them
        (:meth:`~fivebar_smc.toolbox.sim.hardware.Hardware.plant_substeps`), or a
        torque-limit list of the wrong length.
    """
    n = plant.n
    controller, gains, gain_defaults = runtime_gains(for_joints(controller, n), tuned)
    period = hardware.control_period(dt)
    h, substeps = hardware.plant_substeps(dt)
    lagged = hardware.actuator.lag_s > 0
    delayed = hardware.sampling.delay_samples == 1
    nz = sum(controller.state_sizes(n).values())
    ne = estimators.state_size(hardware.sensors, n)
    held_form = substeps > 1  # one plant step a call (see the module)
    layout, nx = _state_layout({"theta": n, "dtheta": n, "tau": n if lagged else 0, "z": nz,
                                "estimator": ne, "held": n if delayed else 0,
                                "applied": n if held_form else 0})  # fmt: skip

    # p = (plant, model, hardware, runtime gains): the hardware's values are symbols, so
    # one build serves every encoder count, estimator setting, torque limit and lag.
    hw_values = hardware_values(hardware, n, period)
    p_values = np.concatenate([plant.values, model.values, hw_values, gain_defaults])
    p_hw = ca.SX.sym("p_hw", len(hw_values))
    p = ca.vertcat(plant.parameters, model.parameters, p_hw, gains)
    quantum, settings, limits, lag = p_hw[0], p_hw[1:3], p_hw[3 : 3 + n], p_hw[3 + n]
    t = ca.SX.sym("t")

    measure = _measure_function(n, p, quantum)
    controller_step = _controller_function(controller, model, hardware, t, p, (n, nz, ne),
                                           period=period, settings=settings, limits=limits)  # fmt: skip
    fixed = structural_entries(plant, model)
    names = names or SAMPLED_SIGNALS
    parts, options = (plant, measure, controller_step), {"lagged": lagged, "names": names,
                                                         "bound": (p_values, fixed)}  # fmt: skip

    def unrolled_period() -> tuple[ca.Function, ...]:
        # The period's state is x without the held command, its last part.
        plant_step = _plant_function(plant, t, p, lagged=lagged, lag=lag, h=h, substeps=substeps)
        step, final, cut = _period_functions(*parts, plant_step, t, p, layout,
                                             layout["applied"].start, **options)  # fmt: skip
        return plant_step, step, final, cut

    if held_form:  # the unrolled period only where asked for (the bench; its SX takes seconds)
        one_step = _plant_function(plant, t, p, lagged=lagged, lag=lag, h=h, substeps=1)
        step, final, cut = _period_functions(*parts, one_step, t, p, layout, nx, held=True,
                                             **options)  # fmt: skip
        unrolled = functools.cache(lambda: unrolled_period()[:3])
    else:
        plant_step, step, final, cut = unrolled_period()
        unrolled = lambda: (plant_step, step, final)  # noqa: E731
    return SampledLoop(step, final, measure, controller_step, cut, unrolled, trajectory, n,
                       period, substeps, p_values, nx, layout, hardware, tuple(names),
                       tuple(fixed), tuned)  # fmt: skip


def _state_layout(sizes: dict[str, int]) -> tuple[dict[str, slice], int]:
    """Where each part of ``x`` sits, the parts stacked in the order of ``sizes``, and the
    length of ``x``."""
    layout, k = {}, 0
    for name, size in sizes.items():
        layout[name] = slice(k, k + size)
        k += size
    return layout, k


def _measure_function(n: int, p: ca.SX, quantum: ca.SX) -> ca.Function:
    """The encoders: ``(theta, noise, p) -> y``, what the controller reads of the angles
    (rad, shape ``(n,)`` each), rounded to ``quantum`` (rad, an entry of ``p``)."""
    theta_s, noise_s = ca.SX.sym("theta", n), ca.SX.sym("noise", n)
    return ca.Function("measure", [theta_s, noise_s, p], [_quantised(theta_s + noise_s, quantum)],
                       ["theta", "noise", "p"], ["y"])  # fmt: skip


def _controller_function(
    controller: Controller,
    model: ControlModel,
    hardware: Hardware,
    t: ca.SX,
    p: ca.SX,
    sizes: tuple[int, int, int],
    *,
    period: float,
    settings: ca.SX,
    limits: ca.SX,
) -> ca.Function:
    """The controller with its estimator, what a deployed controller computes at one sample:
    :attr:`SampledLoop.controller_step`.

    Parameters
    ----------
    controller, model : Controller, ControlModel
        The law (for the plant's joints, its runtime gains as symbols) and what it believes
        about the plant.
    hardware : Hardware
        The estimator, the delay and whether the torque is limited.
    t, p : SX
        The sample's time (s) and the loop's parameters, shape ``(len(p),)``.
    sizes : tuple of int
        ``(n, nz, ne)``: joints, sizes of the law's and of the estimator's states.
    period : float
        Control period ``T`` (s): the law's states advance by explicit Euler over it.
    settings, limits : SX
        The entries of ``p`` with the estimator's settings and the torque limits (N m, ``(n,)``).
    """
    n, nz, ne = sizes
    sensors, delayed = hardware.sensors, hardware.sampling.delay_samples == 1
    y, r = ca.SX.sym("y", n), ca.SX.sym("r", 3 * n)
    dtheta_true, a_true = ca.SX.sym("dtheta_true", n), ca.SX.sym("a_true", n)
    c = ca.SX.sym("c", nz + ne + (n if delayed else 0))
    z, est, held = c[:nz], c[nz : nz + ne], c[nz + ne :]
    if sensors.estimator == "ideal":
        v, a, est_next = dtheta_true, a_true, ca.SX.zeros(0)
    else:
        v, a, est_next = estimators.estimate(sensors, y, est, period, settings)
    ctx = ControlContext(t, y, v, r[:n], r[n : 2 * n], r[2 * n :], z, model)
    u, _, zdot, signals = checked_law(controller, ctx, n, lambda u: a)
    applied = held if delayed else u
    limited = hardware.actuator.torque_limit_Nm is not None
    command = ca.fmin(ca.fmax(applied, -limits), limits) if limited else applied
    c_next = ca.vertcat(z + period * zdot, est_next, u if delayed else ca.SX.zeros(0))
    return ca.Function(
        "controller_step", [t, y, dtheta_true, r, c, a_true, p],
        [command, c_next, u, *signals.values()],
        ["t", "y", "dtheta_true", "r", "c", "a_true", "p"],
        ["u", "c_next", "u_law", *LAW_SIGNALS],
    )  # fmt: skip


def _plant_function(
    plant: Plant, t: ca.SX, p: ca.SX, *, lagged: bool, lag: ca.SX, h: float, substeps: int
) -> ca.Function:
    """The plant (and motor) over one period under the held command:
    :attr:`SampledLoop.plant_step`, ``substeps`` RK4 steps of ``h`` (s) from ``t``; the motor
    torque a first-order lag of time constant ``lag`` (s, an entry of ``p``) when ``lagged``."""
    n = plant.n
    xp0, held_cmd = ca.SX.sym("xp", 2 * n + (n if lagged else 0)), ca.SX.sym("u", n)

    def f(tt: ca.SX, xp: ca.SX) -> ca.SX:
        th, dth = xp[:n], xp[n : 2 * n]
        if lagged:
            tau = xp[2 * n :]
            return ca.vertcat(dth, plant.acceleration(tt, th, dth, tau), (held_cmd - tau) / lag)
        return ca.vertcat(dth, plant.acceleration(tt, th, dth, held_cmd))

    xp = xp0
    for j in range(substeps):
        tj = t + j * h
        k1 = f(tj, xp)
        k2 = f(tj + h / 2, xp + h / 2 * k1)
        k3 = f(tj + h / 2, xp + h / 2 * k2)
        k4 = f(tj + h, xp + h * k3)
        xp = xp + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("plant_step", [t, xp0, held_cmd, p], [xp], ["t", "x", "u", "p"],
                       ["x_next"])  # fmt: skip


def _period_functions(
    plant: Plant,
    measure: ca.Function,
    controller_step: ca.Function,
    plant_step: ca.Function,
    t: ca.SX,
    p: ca.SX,
    layout: dict[str, slice],
    nx: int,
    *,
    lagged: bool,
    names: tuple[str, ...],
    bound: tuple[np.ndarray, list[int]],
    held: bool = False,
) -> tuple[ca.Function, ca.Function, ca.Function]:
    """One period of the whole loop, the encoders, the controller and the plant in turn:
    :attr:`SampledLoop.step`, :attr:`SampledLoop.final` and :attr:`SampledLoop.cut_step`;
    or, ``held``, one plant step of it (where a period has several; see the module).

    Parameters
    ----------
    plant : Plant
        The true dynamics (the acceleration at the sample and the plant's signals).
    measure, controller_step, plant_step : casadi.Function
        The three parts (:func:`_measure_function`, :func:`_controller_function`,
        :func:`_plant_function`); ``plant_step`` over one period, or one plant step if ``held``.
    t, p : SX
        The time (s) and the loop's parameters the parts were built on.
    layout : dict of str -> slice
        Where each part sits in ``x``, of size ``nx`` (the held command last if ``held``).
    lagged : bool
        Whether the torque at the joints is the motors' state (else the command).
    names : tuple of str
        The signals ``y`` stacks.
    bound : tuple of (ndarray, list of int)
        The values of ``p`` and the entries of it bound to them at build (the structural ones).
    held : bool
        One plant step, the law run where ``w``'s last entry is 1 (a sample): there its
        operations are the period's; between, the law's states and the command are the
        state's own, each taken by ``if_else``, ``(c ? a : 0) + (!c ? b : 0)``: the value, a
        zero's sign aside.
    """
    n = plant.n
    x, w = ca.SX.sym("x", nx), ca.SX.sym("w", 4 * n + (1 if held else 0))
    # The acceleration the ideal estimator reads, substituted below once it is known.
    a_true = ca.SX.sym("a_true", n)
    theta, dtheta = x[layout["theta"]], x[layout["dtheta"]]
    c_in = ca.vertcat(x[layout["z"]], x[layout["estimator"]], x[layout["held"]])
    y_k = _handed_over(measure(theta, w[3 * n : 4 * n], p))
    command_k, c_next_k, u_k, *sig_k = controller_step(t, y_k, dtheta, w[: 3 * n], c_in, a_true, p)
    command_k = _handed_over(command_k)
    if held:  # the command of the last sample between samples
        command_k = ca.if_else(w[4 * n], command_k, x[layout["applied"]])
    tau_k = x[layout["tau"]] if lagged else command_k  # the torque at the joints now
    accel_k = plant.acceleration(t, theta, dtheta, tau_k)
    # The ideal estimator reads the true acceleration under that torque (no loop: the
    # command does not depend on it).
    c_next_k, *sig_k = ca.substitute([c_next_k, *sig_k], [a_true], [accel_k])
    sig = dict(zip(LAW_SIGNALS, sig_k, strict=True))
    xp_next = plant_step(t, ca.vertcat(theta, dtheta, x[layout["tau"]]), command_k, p)
    if held:
        x_next = ca.vertcat(xp_next, ca.if_else(w[4 * n], c_next_k, c_in), command_k)
    else:
        x_next = ca.vertcat(xp_next, c_next_k)

    outputs = {"u": tau_k, "ddtheta": accel_k, **sig, **plant_signals(plant, theta), "u_cmd": u_k}
    y_out = ca.vertcat(*(outputs[k] for k in names))

    p_values, fixed = bound
    x_next, y_out, y_k, command_k = bind_structural([x_next, y_out, y_k, command_k], p,
                                                    p_values, fixed)  # fmt: skip
    # cse: the first plant stage and the ideal acceleration share their dynamics.
    step = ca.Function(
        "sampled_step",
        [x, t, p, w],
        [x_next, y_out],
        ["x", "t", "p", "w"],
        ["x_next", "y"],
        {"cse": True},
    )
    final = ca.Function("final_outputs", [t, x, p, w], [y_out], ["t", "x", "p", "w"], ["y"],
                        {"cse": True})  # fmt: skip
    # The reading and the command are values of the step's graph already: as outputs they add
    # no operation, so the passes of the step (codegen.passes) decide alike on both functions.
    cut = ca.Function("sampled_cut_step", [x, t, p, w],
                      [x_next, y_out, ca.densify(y_k), ca.densify(command_k)],
                      ["x", "t", "p", "w"], ["x_next", "y", "y_meas", "u_applied"], {"cse": True})  # fmt: skip
    return step, final, cut


def _handed_over(v: ca.SX) -> ca.SX:
    """``v`` as it passes between the robot and the controller: the same numbers
    (``copysign(v, v)`` is ``v``, signed zeros and NaN included), through an operation CasADi's
    simplifier does not look through. Without it, building the period would let the plant's
    operations read the law's last operands (``s + (-a)`` built as ``s - a``) and the graph
    would not pass through the command, where the deployed controller's C is cut from it."""
    return ca.copysign(v, v)


def _quantised(y: ca.SX, quantum: ca.SX) -> ca.SX:
    """``y`` rounded to the nearest multiple of ``quantum`` (``y`` itself where it is 0)."""
    q = ca.if_else(quantum > 0, quantum, 1)
    return ca.if_else(quantum > 0, q * ca.floor(y / q + 0.5), y)
