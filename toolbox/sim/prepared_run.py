"""One prepared rollout call and what it returns read as a result (DESIGN §6): the
divergence rule, and the memory a run will hold, checked before it starts.

:func:`~fivebar_smc.toolbox.sim.simulation.prepare_run` builds a :class:`PreparedRun`; a
stored run plan (:mod:`fivebar_smc.toolbox.sim.run_plan`) loads one. Either runs here,
with nothing of the loop's construction (its dynamics, its law's graph) imported.
"""

from __future__ import annotations

import functools
import re
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..codegen.rollout import Rollout, Validity, first_invalid_sample
from ..errors import ComputationError, InputError, SimulationDivergedError
from .integration import MAX_SOLVER_STEPS
from .result import SimulationResult


def check_on_divergence(mode: str) -> None:
    """Refuse an ``on_divergence`` other than ``"raise"`` or ``"return"``."""
    if mode not in ("raise", "return"):
        raise InputError(f"on_divergence={mode!r}: allowed 'raise', 'return'")


@dataclass(frozen=True)
class PreparedRun:
    """One rollout call and how to read what it returns: what :func:`simulate` runs, and
    what a stored run plan holds (:mod:`fivebar_smc.toolbox.sim.run_plan`).

    Attributes
    ----------
    rollout : VMRollout or CompiledRollout
        The rollout over the whole horizon.
    x0 : ndarray, shape (nx,)
        The loop's initial state (the plant's, the law's and any hardware's).
    p : ndarray, shape (n_p,)
        The loop's parameters for this run.
    args : tuple of ndarray
        The per-step inputs and the last sample's (``LoopInputs.args``).
    validity : Validity
        The divergence rule on the stacked outputs (:func:`output_validity`).
    layout : tuple of (str, int)
        The output signals in row order and the rows each takes.
    desired : dict of str -> ndarray
        The desired path at every sample (before ``every`` is applied).
    times : ndarray, shape (steps + 1,)
        The sample times (s).
    n : int
        Joints.
    every : int
        Keep every ``every``-th sample.
    method : str
        The integrator's name, stored in the result.
    margin_tolerance : float
        The singularity measure's least valid value.
    labels : dict
        Names stored in the result (``controller``, ``scenario``, ``provenance`` ...).
    """

    rollout: Rollout
    x0: np.ndarray
    p: np.ndarray
    args: tuple[np.ndarray, ...]
    validity: Validity
    layout: tuple[tuple[str, int], ...]
    desired: dict[str, np.ndarray]
    times: np.ndarray
    n: int
    every: int
    method: str
    margin_tolerance: float
    labels: dict

    @functools.cached_property
    def call(self) -> Callable[[], tuple[np.ndarray, np.ndarray, int | None]]:
        """The rollout's call on this run's inputs, made once (a plan runs again and again):
        states (the plant's alone: a result holds no controller state), outputs and the first
        invalid sample."""
        return self.rollout.bind(self.x0, self.p, *self.args, validity=self.validity,
                                 states=2 * self.n)  # fmt: skip

    def own_labels(self) -> dict:
        """A copy of :attr:`labels` for one result: its provenance is the caller's to change,
        and a plan's labels serve every run of it."""
        return _copied(self.labels)

    @property
    def kept_rows(self) -> int:
        """Rows the rollout keeps per sample: its states and its output signals (what
        :func:`signal_rows` projects before the loop is built)."""
        return len(self.x0) + sum(rows for _, rows in self.layout)


def _copied(value: object) -> object:
    """A copy of JSON data (dicts, lists and scalars): a third of a JSON round trip's time."""
    if isinstance(value, dict):
        return {k: _copied(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copied(v) for v in value]
    return value


def run_prepared(run: PreparedRun, on_divergence: str = "raise") -> SimulationResult:
    """The result of ``run``'s rollout call, cut where it stops being valid (raised or
    returned as ``on_divergence`` says; see :func:`simulate`)."""
    n, every = run.n, run.every
    start = time.perf_counter()
    try:
        xs, ys, first = run.call()
    except RuntimeError as exc:  # SUNDIALS gives up; RK4 cannot fail this way
        raise _solver_gave_up(exc, run.method, float(run.times[1] - run.times[0])) from None
    wall = time.perf_counter() - start
    signals = {**{k: v[::every] for k, v in run.desired.items()}, **split_outputs(ys, run.layout)}
    result = SimulationResult.from_arrays(
        run.times[::every],
        xs[:n].T,
        xs[n : 2 * n].T,
        signals,
        n,
        run.own_labels(),
        run.method,
        wall,
    )
    return cut_at_invalid(result, first, xs, signals, run.margin_tolerance, on_divergence)


def split_outputs(ys: np.ndarray, layout: tuple[tuple[str, int], ...]) -> dict[str, np.ndarray]:
    """Stacked outputs ``(ny, samples)`` -> ``{signal: (samples, rows)}`` by ``layout``."""
    out, k = {}, 0
    for name, size in layout:
        out[name] = ys[k : k + size].T
        k += size
    return out


def _solver_gave_up(exc: RuntimeError, method: str, dt: float) -> ComputationError:
    """The error a variable-step solver's failure becomes, with SUNDIALS' code and the fix."""
    code = re.search(r'"([A-Z_]+)"', str(exc))
    detail = code.group(1) if code else str(exc).strip().splitlines()[-1][:120]
    return ComputationError(
        f"the {method} solver gave up ({detail}: more than {MAX_SOLVER_STEPS} "
        f"steps within one {dt:g} s output step): the law's sgn(s) or sign friction "
        "makes the right-hand side discontinuous; use integrator rk4"
    )


#: Bytes a run holds per step of its horizon (the desired path at the RK4 stages, and
#: its sampling) and per kept sample per signal row (states, outputs, result, metrics),
#: measured on the five-bar (``simulate`` of 200 s at save_every 1 and 100).
BYTES_PER_STEP = 500
BYTES_PER_KEPT_ROW = 12


def signal_rows(controller, n: int) -> int:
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
    check_fits(projected_bytes(rows, steps, every), f"{steps} steps keeping every {every}",
               "keep fewer samples (--save-every N, Integration(save_every=N)) or shorten the "
               "horizon")  # fmt: skip


def check_fits(need: float, what: str, fix: str) -> None:
    """Refuse ``what`` (a run, a sweep) when the ``need`` bytes it will hold, about, pass 80 %
    of the memory available now: one line with both figures and ``fix``, before anything
    is built (a run that does not fit is otherwise killed by the system, or swaps the
    machine to a halt).

    Raises
    ------
    InputError
        Naming what, the figures and what to change.
    """
    if need < 2**28:  # under 256 MiB: not worth reading /proc/meminfo every time
        return
    free = available_bytes()
    if free is not None and need > 0.8 * free:
        raise InputError(
            f"{what}: about {_size(need)}, more than the {_size(0.8 * free)} that can be used "
            f"here; {fix}"
        )


def _size(n: float) -> str:
    if n >= 2**60:  # a huge count's need, an int too large for a float
        return "2**60 bytes or more"
    if n >= 2**40:
        return f"{n / 2**40:.1f} TiB"
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


#: The divergence rule (DESIGN §6), here alone: a sample is valid when every state and
#: every one of these signals the run keeps is finite, and the singularity measure
#: ``margin`` is at least the plant's tolerance. The compiled loop checks it as it writes
#: (:class:`~fivebar_smc.toolbox.codegen.rollout.Validity`, from
#: :func:`~fivebar_smc.toolbox.sim.simulation.output_validity`); a
#: kept run is checked by :func:`first_divergence`. The exported ``closed_loop.c`` applies
#: it in C (:mod:`fivebar_smc.toolbox.interop.c_controller`: the command, the law's ``s``
#: and the robot's acceleration, each cut from the loop's graph), so a signal added here
#: wants its cut there too (its tests hold this tuple to the three).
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
