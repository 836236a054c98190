"""Simulate a closed loop over a horizon and return its result (DESIGN §6).

Integrators:

* ``"rk4"`` (default): fixed-step classical Runge-Kutta at ``dt``, like
  Simulink's fixed-step solvers. The whole horizon is one call: compiled C
  (:mod:`fivebar_smc.toolbox.codegen.rollout`) or, in CasADi's virtual machine, one ``mapaccum``.
  The desired path enters as data sampled at every stage
  (:func:`~fivebar_smc.toolbox.sim.joint_trajectory.stage_reference`).
* ``"cvodes"`` / ``"idas"``: SUNDIALS variable-step with ``rtol``/``atol``, on the
  same output grid, for checking.

A run that produces non-finite values or leaves the workspace stops with
:class:`~fivebar_smc.toolbox.errors.SimulationDivergedError` naming the time and the state;
its ``result`` holds the valid part of the run.
"""

from __future__ import annotations

import numpy as np

from ..codegen.rollout import Rollout, Validity, check_save_every
from ..controllers.base import Controller
from ..controllers.model import ControlModel
from ..errors import InputError
from ..storage.memo import by_identity, memo
from .backend import build_rollout
from .closed_loop import ClosedLoop, build_closed_loop
from .hardware import Hardware
from .integration import Integration
from .joint_trajectory import JointTrajectory
from .plant import Plant
from .prepared_run import (
    FINITE_SIGNALS,
    PreparedRun,
    check_memory,
    check_on_divergence,
    run_prepared,
    signal_rows,
)
from .result import SimulationResult
from .sampled_loop import SampledLoop, build_sampled_loop

#: Built loops by structural key, so repeated runs in one process skip the build.
_LOOPS = memo("built closed loops", 32)
_ROLLOUTS = memo("rollouts of built loops, by horizon and settings", 32)


def loop_and_rollout(
    plant: Plant,
    controller: Controller,
    model: ControlModel,
    *,
    trajectory: JointTrajectory,
    steps: int,
    integration: Integration,
    hardware: Hardware | None = None,
    cache_key: tuple | None = None,
) -> tuple[ClosedLoop | SampledLoop, Rollout]:
    """The closed loop of these parts and its rollout over ``steps`` steps.

    Parameters
    ----------
    plant, controller, model, trajectory
        The parts of the loop.
    steps : int
        Steps of the horizon: of ``integration.dt``, or control periods of a sampled loop.
    integration : Integration
        Method, step (required here), tolerances and backend.
    hardware : Hardware, optional
        Sampling, sensors and actuator; unless ideal, the loop is the sampled-data one
        (:mod:`fivebar_smc.toolbox.sim.sampled_loop`), integrated by RK4.
    cache_key : tuple, optional
        Hashable identity of the loop's structure; with it, the built pair is kept
        in this process (:func:`~fivebar_smc.toolbox.storage.memo.clear_caches`
        empties it) and a later call with the same key and settings reuses it. A call
        whose structural parameters (the link lengths) differ from the kept loop's
        builds anew.

    Returns
    -------
    loop : ClosedLoop or SampledLoop
    rollout : VMRollout or CompiledRollout
        ``(x0, p, ref, ref_end) -> (x, y)`` on NumPy arrays.
    """
    sampled = hardware is not None and not hardware.ideal

    def build_loop() -> ClosedLoop | SampledLoop:
        if sampled:
            return build_sampled_loop(plant, controller, model, trajectory=trajectory,
                                      hardware=hardware, dt=integration.dt)  # fmt: skip
        return build_closed_loop(plant, controller, model, trajectory=trajectory)

    def build() -> tuple[ClosedLoop | SampledLoop, Rollout]:
        loop = build_loop()
        return loop, build_rollout(loop, steps, integration=integration)

    if cache_key is None:
        return build()
    # The loop is kept by its structure alone, its rollout also by the horizon and the
    # integration settings: a run of another horizon reuses the loop, and through it the
    # compiled step (:func:`~fivebar_smc.toolbox.codegen.rollout.build_rollout`).
    key = (*cache_key, *(("sampled", integration.dt, *hardware.structure()) if sampled else ()))
    p = np.concatenate([plant.values, model.values])
    # A cached loop is shared by every run of the same structure; one built for other
    # structural values (a key that left one out) is replaced.
    if key not in _LOOPS or not _LOOPS[key].binds(p):
        _LOOPS[key] = build_loop()
    loop = _LOOPS[key]
    rollout = by_identity(_ROLLOUTS, loop, (steps, *integration.key()),
                          lambda: build_rollout(loop, steps, integration=integration))  # fmt: skip
    return loop, rollout


def simulate(
    plant: Plant,
    controller: Controller,
    model: ControlModel,
    *,
    trajectory: JointTrajectory,
    x0: np.ndarray,
    duration: float,
    integration: Integration,
    on_divergence: str = "raise",
    labels: dict[str, str] | None = None,
    cache_key: tuple | None = None,
    hardware: Hardware | None = None,
) -> SimulationResult:
    """Simulate the closed loop over ``[0, duration]``.

    Parameters
    ----------
    plant : Plant
        The true dynamics the controller acts on.
    controller : Controller
        The control law; it starts from its ``initial_state``.
    model : ControlModel
        What the controller believes about the plant.
    trajectory : JointTrajectory
        The desired path.
    x0 : ndarray, shape (2 n,)
        Initial ``(theta, dtheta)`` of the plant (rad, rad/s).
    duration : float
        Horizon (s).
    integration : Integration
        Method, step ``dt`` (required; also the output grid of the variable-step
        solvers), tolerances and backend.
    on_divergence : {"raise", "return"}
        Raise :class:`~fivebar_smc.toolbox.errors.SimulationDivergedError` (default)
        or return the valid part with ``diverged_at_s`` set.
    labels : dict, optional
        ``controller``, ``surface``, ``scenario`` names stored in the result.
    cache_key : tuple, optional
        See :func:`loop_and_rollout`.
    hardware : Hardware, optional
        Sampling, sensors and actuator (default: ideal, the continuous loop). Otherwise
        the loop is sampled-data (:mod:`fivebar_smc.toolbox.sim.sampled_loop`): the
        result's samples are the controller's, every control period, and the plant is
        integrated by RK4 at its own step, ``dt`` unless ``hardware`` sets one.

    Returns
    -------
    SimulationResult

    Raises
    ------
    InputError
        A horizon or step that is not a finite number > 0, or a step longer than the
        horizon; a sampled loop with a variable-step method, or whose horizon is not a
        whole number of control periods.
    ComputationError
        A variable-step solver gave up.
    SimulationDivergedError
        With ``on_divergence="raise"``, where the run stops being valid.
    """
    check_on_divergence(on_divergence)
    prepared = prepare_run(plant, controller, model, trajectory=trajectory, x0=x0,
                           duration=duration, integration=integration, labels=labels,
                           cache_key=cache_key, hardware=hardware)  # fmt: skip
    return run_prepared(prepared, on_divergence)


def prepare_run(
    plant: Plant,
    controller: Controller,
    model: ControlModel,
    *,
    trajectory: JointTrajectory,
    x0: np.ndarray,
    duration: float,
    integration: Integration,
    labels: dict[str, str] | None = None,
    cache_key: tuple | None = None,
    hardware: Hardware | None = None,
) -> PreparedRun:
    """Everything :func:`simulate` needs for its one rollout call, built and checked
    (the arguments and the errors are :func:`simulate`'s)."""
    dt = integration.dt
    steps, every = _horizon(duration, integration, hardware)
    check_memory(signal_rows(controller, plant.n), steps, every)
    loop, rollout = loop_and_rollout(
        plant, controller, model, trajectory=trajectory, steps=steps, integration=integration,
        hardware=hardware, cache_key=cache_key,
    )  # fmt: skip
    n = loop.n
    x0 = np.asarray(x0, float)
    inputs = loop.inputs(steps, dt, hardware)
    return PreparedRun(
        rollout=rollout,
        x0=loop.initial_state(controller, x0[:n], x0[n : 2 * n]),
        p=loop.parameters(plant.values, model.values, hardware),  # this call's parameters
        args=tuple(inputs.args),
        validity=output_validity(loop, rollout.ny, plant.margin_tolerance),
        layout=output_layout(loop, rollout.ny),
        desired=inputs.desired,
        times=inputs.times,
        n=n,
        every=every,
        method=integration.method,
        margin_tolerance=plant.margin_tolerance,
        labels=labels or {},
    )


def output_layout(loop: ClosedLoop | SampledLoop, ny: int) -> tuple[tuple[str, int], ...]:
    """The loop's output signals in row order, each with the rows it takes (its own
    ``split`` asked of the row numbers)."""
    index = np.arange(ny, dtype=float)[:, None]
    return tuple((name, v.size) for name, v in loop.split(index).items())


def _horizon(
    duration: float, integration: Integration, hardware: Hardware | None
) -> tuple[int, int]:
    """``(steps, every)`` of a run of ``duration`` s: its steps (control periods of a sampled
    loop) and the kept samples' stride, each checked.

    Raises
    ------
    InputError
        No step, a horizon that is not a finite number > 0 or shorter than the step, a
        sampled loop that cannot run as asked, a ``save_every`` that does not divide the steps.
    """
    dt = integration.dt
    if dt is None:
        raise InputError("integration.dt=None: simulate needs the step, e.g. Integration(dt=1e-3)")
    if not (isinstance(duration, int | float) and np.isfinite(duration) and duration > 0):
        raise InputError(f"duration={duration!r}: must be a finite number > 0")
    if dt > duration:
        raise InputError(f"dt={dt!r}: must not exceed duration={duration!r}")
    sampled = hardware is not None and not hardware.ideal
    period = hardware.control_period(dt) if sampled else dt
    if sampled:
        _check_sampled(hardware, integration, duration, period)
    steps = round(duration / period)
    return steps, check_save_every(integration.save_every, steps)


def _check_sampled(
    hardware: Hardware, integration: Integration, duration: float, period: float
) -> None:
    """Refuse a sampled loop that cannot run as asked, naming the value."""
    if integration.method != "rk4":
        raise InputError(
            f"integrator {integration.method!r}: a sampled-data loop (a scenario with [sampling], "
            "[sensors] or [actuator]) integrates its plant by rk4 at sampling.plant_dt_s"
        )
    if period > duration:
        raise InputError(f"control period {period:g} s: must not exceed the horizon {duration:g} s")
    if abs(duration / period - round(duration / period)) > 1e-9 * duration / period:
        raise InputError(
            f"duration {duration:g} s: needs a whole number of control periods of {period:g} s"
        )


#: Each built loop's :func:`output_validity`, by the loop's identity.
_VALIDITY = memo("rows a valid sample needs", 64)


def output_validity(loop: ClosedLoop | SampledLoop, ny: int, tolerance: float) -> Validity:
    """Which of a rollout's ``ny`` stacked output rows a valid sample needs finite
    (:data:`FINITE_SIGNALS`), the singularity measure's row and its ``tolerance``."""

    def build() -> Validity:
        rows, k = {}, 0
        for name, size in output_layout(loop, ny):
            rows[name] = range(k, k + size)
            k += size
        finite = tuple(r for name in FINITE_SIGNALS if name in rows for r in rows[name])
        return Validity(finite, rows["margin"][0], tolerance)

    return by_identity(_VALIDITY, loop, (ny, tolerance), build)
