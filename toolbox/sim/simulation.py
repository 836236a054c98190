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

import re
import time

import numpy as np

from ..codegen.rollout import Rollout, Validity, check_save_every, first_invalid_sample
from ..controllers.base import Controller
from ..controllers.model import ControlModel
from ..errors import ComputationError, InputError, SimulationDivergedError
from ..storage.memo import by_identity, memo
from .backend import build_rollout
from .closed_loop import MAX_SOLVER_STEPS, ClosedLoop, build_closed_loop
from .hardware import Hardware
from .integration import Integration
from .joint_trajectory import JointTrajectory
from .plant import Plant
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
    if on_divergence not in ("raise", "return"):
        raise InputError(f"on_divergence={on_divergence!r}: allowed 'raise', 'return'")
    dt = integration.dt
    steps, every = _horizon(duration, integration, hardware)
    check_memory(signal_rows(controller, plant.n), steps, every)
    loop, rollout = loop_and_rollout(
        plant, controller, model, trajectory=trajectory, steps=steps, integration=integration,
        hardware=hardware, cache_key=cache_key,
    )  # fmt: skip
    n = loop.n
    x0 = np.asarray(x0, float)
    x0 = loop.initial_state(controller, x0[:n], x0[n : 2 * n])
    p = loop.parameters(plant.values, model.values, hardware)  # this call's parameters
    inputs = loop.inputs(steps, dt, hardware)
    validity = output_validity(loop, rollout.ny, plant.margin_tolerance)
    start = time.perf_counter()
    try:
        # The plant's state alone is kept: the result holds no controller state.
        xs, ys, first = rollout.checked(x0, p, *inputs.args, validity=validity, states=2 * n)
    except RuntimeError as exc:  # SUNDIALS gives up; RK4 cannot fail this way
        raise _solver_gave_up(exc, integration) from None
    wall = time.perf_counter() - start
    signals = {**{k: v[::every] for k, v in inputs.desired.items()}, **loop.split(ys)}
    result = SimulationResult.from_arrays(
        inputs.times[::every],
        xs[:n].T,
        xs[n : 2 * n].T,
        signals,
        n,
        labels or {},
        integration.method,
        wall,
    )
    return cut_at_invalid(result, first, xs, signals, plant.margin_tolerance, on_divergence)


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


def _solver_gave_up(exc: RuntimeError, integration: Integration) -> ComputationError:
    """The error a variable-step solver's failure becomes, with SUNDIALS' code and the fix."""
    code = re.search(r'"([A-Z_]+)"', str(exc))
    detail = code.group(1) if code else str(exc).strip().splitlines()[-1][:120]
    return ComputationError(
        f"the {integration.method} solver gave up ({detail}: more than {MAX_SOLVER_STEPS} "
        f"steps within one {integration.dt:g} s output step): the law's sgn(s) or sign friction "
        "makes the right-hand side discontinuous; use integrator rk4"
    )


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


#: Bytes a run holds per step of its horizon (the desired path at the RK4 stages, and
#: its sampling) and per kept sample per signal row (states, outputs, result, metrics),
#: measured on the five-bar (``simulate`` of 200 s at save_every 1 and 100).
BYTES_PER_STEP = 500
BYTES_PER_KEPT_ROW = 12


def signal_rows(controller: Controller, n: int) -> int:
    """Rows a rollout keeps per sample: the plant's and the controller's states and the
    signals of ``LOOP_SIGNALS`` (``P``, ``margin`` and one row per joint for the rest)."""
    return 2 * n + sum(controller.state_sizes(n).values()) + 2 + 1 + 1 + 6 * n


def projected_bytes(rows: int, steps: int, every: int = 1) -> int:
    """What a run of ``steps`` steps keeping every ``every``-th sample will hold, about.

    Parameters
    ----------
    rows : int
        Rows kept per sample (:func:`signal_rows`).
    steps : int
        Steps of the horizon.
    every : int
        Keep every ``every``-th sample.
    """
    return int(steps * BYTES_PER_STEP + (steps // every + 1) * rows * BYTES_PER_KEPT_ROW)


def available_bytes() -> int | None:
    """Memory available to a new run now (``MemAvailable`` of ``/proc/meminfo``), or None
    where the system does not say."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_memory(rows: int, steps: int, every: int = 1) -> None:
    """Refuse, before it starts, a run that would not fit in the memory available now
    (the arguments are those of :func:`projected_bytes`).

    Raises
    ------
    InputError
        The projected figure and what is available, with what to change.
    """
    need = projected_bytes(rows, steps, every)
    if need < 2**28:  # under 256 MiB: not worth reading /proc/meminfo on every run
        return
    free = available_bytes()
    if free is not None and need > 0.8 * free:
        raise InputError(
            f"{steps} steps keeping every {every}: about {_size(need)}, more than the "
            f"{_size(0.8 * free)} that can be used here; keep fewer samples "
            "(--save-every N, Integration(save_every=N)) or shorten the horizon"
        )


def _size(n: float) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


#: The divergence rule (DESIGN §6), here alone: a sample is valid when every state and
#: every one of these signals the run keeps is finite, and the singularity measure
#: ``margin`` is at least the plant's tolerance. The compiled loop checks it as it writes
#: (:class:`~fivebar_smc.toolbox.codegen.rollout.Validity`, from :func:`output_validity`); a
#: kept run is checked by :func:`first_divergence`.
FINITE_SIGNALS = ("u", "s", "ddtheta")


def first_divergence(xs: np.ndarray, signals: dict, tolerance: float) -> int | None:
    """The first sample that breaks the divergence rule, or None.

    Parameters
    ----------
    xs : ndarray, shape (nx, N)
        The states at the samples.
    signals : dict of str -> ndarray
        The run's kept signals, each shape (N,) or (N, m); ``margin`` among them.
    tolerance : float
        The singularity measure's least valid value.
    """
    finite = [signals[name] for name in FINITE_SIGNALS if name in signals]
    return first_invalid_sample(xs.T, finite, signals["margin"], tolerance)


#: Each built loop's :func:`output_validity`, by the loop's identity.
_VALIDITY = memo("rows a valid sample needs", 64)


def output_validity(loop: ClosedLoop | SampledLoop, ny: int, tolerance: float) -> Validity:
    """Which of a rollout's ``ny`` stacked output rows a valid sample needs finite
    (:data:`FINITE_SIGNALS`), the singularity measure's row and its ``tolerance``."""

    def build() -> Validity:
        # The loop's own split says where each signal sits: split the row numbers.
        index = np.arange(ny, dtype=float)[:, None]
        rows = {k: v.ravel().astype(int) for k, v in loop.split(index).items()}
        finite = tuple(int(r) for name in FINITE_SIGNALS if name in rows for r in rows[name])
        return Validity(finite, int(rows["margin"][0]), tolerance)

    return by_identity(_VALIDITY, loop, (ny, tolerance), build)


def check_divergence(
    result: SimulationResult, xs: np.ndarray, signals: dict, tolerance: float, mode: str
):
    """Cut ``result`` at its first non-finite or out-of-workspace sample; raise or return it
    (:func:`cut_at_invalid` at :func:`first_divergence`)."""
    k = first_divergence(xs, signals, tolerance)
    return cut_at_invalid(result, k, xs, signals, tolerance, mode)


def cut_at_invalid(
    result: SimulationResult,
    k: int | None,
    xs: np.ndarray,
    signals: dict,
    tolerance: float,
    mode: str,
):
    """``result`` cut at its first invalid sample ``k`` (None: the whole result); with
    ``mode`` ``"raise"``, raised in a :class:`SimulationDivergedError` instead.

    Parameters
    ----------
    result : SimulationResult
        The run.
    k : int or None
        Its first invalid sample (:func:`~fivebar_smc.toolbox.codegen.rollout.first_invalid_sample`).
    xs : ndarray, shape (nx, N)
        The states at the samples.
    signals : dict of str -> ndarray
        The signals, ``margin`` and :data:`FINITE_SIGNALS` among them.
    tolerance : float
        The singularity measure's least valid value.
    mode : {"raise", "return"}
        What to do with a cut result.
    """
    if k is None:
        return result
    margin = signals["margin"].ravel()
    finite_k = bool(np.all(np.isfinite(xs[:, k])) and all(
        np.all(np.isfinite(signals[name][k])) for name in FINITE_SIGNALS))  # fmt: skip
    if np.isfinite(margin[k]) and margin[k] < tolerance:
        reason = f"left the workspace (singularity measure {margin[k]:.3g} < {tolerance})"
    else:
        reason = "non-finite state or signal"
    # The state where it failed, or the last finite one before a non-finite sample.
    state = xs[: 2 * result.n, k if finite_k else max(k - 1, 0)]
    partial = result.truncated(k, diverged_at_s=float(result.t[k]), reason=reason)
    if mode == "return":
        return partial
    label = f"{result.controller}" + (f" ({result.surface})" if result.surface else "")
    raise SimulationDivergedError(
        f"{label} on {result.scenario or 'the plant'} diverged at t = {result.t[k]:.4g} s: {reason}; "
        f"(theta, dtheta) = {np.round(state, 6).tolist()}",
        time=float(result.t[k]),
        state=state.tolist(),
        reason=reason,
        result=partial,
    )
