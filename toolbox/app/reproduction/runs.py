"""The reproduction report's experiments: every run it reads, and the stages that make them.

The paper's experiment (every law of :data:`RUNS` on every scenario of :data:`SCENARIOS`),
the same on the MuJoCo plant, the robustness grid, the Monte-Carlo sweep and the
step-halving runs of the continuity test run here; the sections "Toward the real robot",
the tuned comparison, "beyond the five-bar" and the long horizons run in background
threads (their worker processes) beside them. :func:`run_experiments` returns all of it
as one :class:`Experiments`.
"""

from __future__ import annotations

import threading
import warnings
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor, as_completed
from dataclasses import dataclass, replace
from functools import partial

from fivebar_smc.analysis.chatter import chattering

from ...controllers import controller_record, make_controller
from ...dynamics.model import load_functions
from ...errors import TheoryWarning
from ...sim.experiment import run_experiment
from ...sim.integration import Integration
from ...sim.result import SimulationResult
from ...sim.scenario import BUILTIN, Disturbance, scenario_record
from ...studies.sweep import SweepResult, run_sweep, sweep_chunk
from .. import beyond_studies, fair_comparison, hardware_matrix, long_horizons, other_mechanisms
from ..derivation_report import checks_entry
from ..laws import PAPER_LAWS
from ..progress import ProgressFn, no_progress
from ..report_tables import CHATTER_WINDOW
from ..stage_cache import cached_record, cached_result
from ..workers import worker_count

#: (label, controller, surface) of every run, in the report's order.
RUNS = PAPER_LAWS
SCENARIOS = ["paper", "nominal", "smooth-friction"]
#: Scenarios run on both plants for the model-vs-MuJoCo comparison.
PLANT_SCENARIOS = ["paper", "nominal"]
#: The robustness map's grid (DESIGN: disturbance 0 - 2 N m x Coulomb friction 0 - 0.3 N m).
MAP_DISTURBANCES = (0.0, 0.5, 1.0, 1.5, 2.0)
MAP_COULOMBS = (0.0, 0.1, 0.2, 0.3)
#: Samples of the report's Monte-Carlo line (default uncertainty ranges, seed 0).
REPORT_SWEEP_SAMPLES = 100  # at least 72: the 95th percentile's exact 95 % interval needs them
#: The laws the report sweeps over the same drawn plants (one seed), so their figures pair:
#: the proposed method and the paper's two baselines.
SWEPT_LAWS = [
    law for law in PAPER_LAWS if law[0] in ("IFOTSMC full-order", "RBFNN-SMC", "RBFNN-TSMC")
]
#: Stages of the report besides the runs of :func:`run_all` and :func:`run_mujoco` and the
#: groups of the background sections: the dynamics, the robustness map, the sweep, and the
#: report's own metrics and claims, figures, writing.
_OTHER_STAGES = 6

#: ``{(scenario, label): result}`` of one set of runs.
Runs = dict[tuple[str, str], SimulationResult]


def run_all(duration: float | None = None, *, progress: ProgressFn = no_progress) -> Runs:
    """Every controller of :data:`RUNS` on every scenario of :data:`SCENARIOS`.

    ``progress(k, n, what)`` is called as each of the ``n = len(RUNS) * len(SCENARIOS)``
    runs starts. Each run loads its plan where an earlier report made it
    (:mod:`fivebar_smc.toolbox.sim.run_plan`).
    """
    runs = {}
    n = len(RUNS) * len(SCENARIOS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)  # the report lists them instead
        for sc in SCENARIOS:
            for label, name, surface in RUNS:
                progress(len(runs) + 1, n, f"running {label} on {sc}")
                runs[(sc, label)] = run_experiment(
                    name,
                    sc,
                    surface=surface,
                    duration=duration,
                    on_divergence="return",
                )
    return runs


def mujoco_available() -> bool:
    """Whether MuJoCo imports (the model-vs-MuJoCo comparison runs only then)."""
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def run_mujoco(
    duration: float | None, functions: dict, *, progress: ProgressFn = no_progress
) -> tuple[Runs | None, int]:
    """Every controller on :data:`PLANT_SCENARIOS` against the MuJoCo five-bar (None without
    MuJoCo), and how many of the runs this call made (the others are kept from an earlier
    report, by their inputs: :func:`~fivebar_smc.toolbox.app.stage_cache.cached_result`).

    ``progress(k, n, what)`` is called as each of the ``n = len(RUNS) * len(PLANT_SCENARIOS)``
    runs ends.
    """
    if not mujoco_available():
        return None, 0
    runs, made = {}, 0
    n = len(RUNS) * len(PLANT_SCENARIOS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for sc in PLANT_SCENARIOS:
            scenario = (
                BUILTIN[sc] if duration is None else replace(BUILTIN[sc], duration_s=duration)
            )
            for label, name, surface in RUNS:
                # MuJoCo's loop runs in Python: kept by its inputs, made once.
                parts = {"controller": name, "surface": surface, "plant": "mujoco",
                         "scenario": scenario_record(scenario)}  # fmt: skip
                run = partial(run_experiment, name, scenario, surface=surface, functions=functions,
                              on_divergence="return", plant="mujoco")  # fmt: skip
                runs[(sc, label)], computed = cached_result("mujoco-run", parts, run)
                made += computed
                again = "" if computed else " (kept from an earlier report)"
                progress(len(runs), n, f"MuJoCo comparison: {label} on {sc}{again}")
    return runs, made


def robustness_grid(duration: float | None) -> dict[tuple[str, float, float], dict]:
    """Each controller's figures over the disturbance x Coulomb grid, batched per controller."""

    base = BUILTIN["paper"] if duration is None else replace(BUILTIN["paper"], duration_s=duration)
    cells = [(d, c) for d in MAP_DISTURBANCES for c in MAP_COULOMBS]
    scenarios = [replace(base, name=f"d{d}-c{c}", friction=replace(base.friction, coulomb_Nm=c),
                         disturbance=Disturbance(torque_Nm=(d, d), onset_s=base.disturbance.onset_s))
                 for d, c in cells]  # fmt: skip
    grid = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for label, name, surface in RUNS:
            rows = sweep_chunk(make_controller(name, surface=surface), scenarios)
            grid.update({(label, d, c): row for (d, c), row in zip(cells, rows, strict=True)})
    return grid


def report_sweeps(duration: float | None) -> dict[str, SweepResult]:
    """Seeded Monte-Carlo sweeps of :data:`SWEPT_LAWS` over the default uncertainty, one seed
    for all (the same plants, so the laws' figures pair), by label."""

    base = BUILTIN["paper"] if duration is None else replace(BUILTIN["paper"], duration_s=duration)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        return {label: run_sweep(make_controller(name, surface=surface), base, REPORT_SWEEP_SAMPLES,
                                 seed=0) for label, name, surface in SWEPT_LAWS}  # fmt: skip


#: The continuity test's runs: in the virtual machine (the half step is a structure of its
#: own, run once a report, where a C build would cost more than its run; the same bits), and
#: the layout of its cached record (part of its key).
CONTINUITY_RUN = Integration(backend="vm")
CONTINUITY_FORMAT = 1


def continuity_ratios(horizon: float) -> dict[str, float]:
    """Largest step change of u at dt / 2 over that at dt, on ``paper`` in [1, 3) s (or the horizon).

    Cached by its inputs (the laws, the scenario, the steps, the window), so a warm report
    reads it.

    Parameters
    ----------
    horizon : float
        Horizon of the report's runs (s); the step-halving runs stop at 3 s or there.

    Returns
    -------
    dict of str -> float
        The ratio (dimensionless) per label: the full-order IFOTSMC, RBFNN-SMC and RBFNN-TSMC
        (``RUNS[1:4]``).
    """

    duration = min(3.0, float(horizon))
    window = (min(CHATTER_WINDOW[0], duration / 3), duration)
    steps = (1e-3, 5e-4)
    scenario = replace(BUILTIN["paper"], duration_s=duration)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        laws = {label: make_controller(name, surface=surface) for label, name, surface in RUNS[1:4]}

    def compute() -> dict[str, float]:
        out = {}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TheoryWarning)
            for label, controller in laws.items():
                jumps = []
                for dt in steps:
                    r = run_experiment(controller, scenario,
                                       integration=replace(CONTINUITY_RUN, dt=dt),
                                       on_divergence="return")  # fmt: skip
                    jumps.append(max(chattering(r, window=window).max_step_jump))
                out[label] = jumps[1] / jumps[0]
        return out

    parts = {"laws": {lb: controller_record(c) for lb, c in laws.items()},
             "scenario": scenario_record(scenario), "steps_s": list(steps), "window_s": list(window),
             "integration": list(CONTINUITY_RUN.key()), "format": CONTINUITY_FORMAT}  # fmt: skip
    return cached_record("continuity", parts, compute)[0]


@dataclass(frozen=True)
class Experiments:
    """Everything the report's experiments produced; a section is None where it did not run.

    Attributes
    ----------
    duration : float or None
        Horizon of the paper's runs (s); None: the scenarios' own (10 s).
    functions : dict
        The derived five-bar dynamics the runs used (CasADi functions).
    runs : dict
        :func:`run_all`'s ``{(scenario, label): result}``.
    mj_runs : dict or None
        :func:`run_mujoco`'s (None: MuJoCo is not installed).
    grid : dict or None
        :func:`robustness_grid`'s ``{(label, disturbance N m, Coulomb N m): figures}``.
    sweep : SweepResult or None
        The proposed method's sweep of :func:`report_sweeps`.
    robot : hardware_matrix.Matrix or None
        :func:`~fivebar_smc.toolbox.app.hardware_matrix.run_matrix`'s (its cells and how many
        groups were recomputed).
    fair : FairComparison or None
        :func:`~fivebar_smc.toolbox.app.fair_comparison.run_comparison`'s.
    beyond : other_mechanisms.Section or None
        :func:`~fivebar_smc.toolbox.app.other_mechanisms.run_section`'s.
    beyond_studies : beyond_studies.Studies or None
        :func:`~fivebar_smc.toolbox.app.beyond_studies.run_studies`'s.
    long : long_horizons.Section or None
        :func:`~fivebar_smc.toolbox.app.long_horizons.run_section`'s.
    sweeps : dict of str -> SweepResult, or None
        Every law's sweep of :func:`report_sweeps` (``sweep`` among them), by label.
    mujoco_recomputed : int
        How many of ``mj_runs`` this report ran (the others were kept from an earlier one).
    """

    duration: float | None
    functions: dict
    runs: Runs
    mj_runs: Runs | None = None
    grid: dict[tuple[str, float, float], dict] | None = None
    sweep: SweepResult | None = None
    robot: hardware_matrix.Matrix | None = None
    fair: fair_comparison.FairComparison | None = None
    beyond: other_mechanisms.Section | None = None
    beyond_studies: beyond_studies.Studies | None = None
    long: long_horizons.Section | None = None
    sweeps: dict[str, SweepResult] | None = None
    mujoco_recomputed: int = 0

    def run_count(self) -> int:
        """How many simulations the report stands on (the provenance line's count; the
        six step-halving runs of the continuity test are not counted)."""
        return (len(self.runs) + (len(self.mj_runs) if self.mj_runs else 0) + len(self.grid)
                + sum(sw.samples for sw in (self.sweeps or {"": self.sweep}).values())
                + hardware_matrix.run_count()
                + fair_comparison.run_count(self.fair) + other_mechanisms.run_count()
                + (self.beyond_studies.run_count() if self.beyond_studies else 0)
                + 2 * long_horizons.run_count())  # fmt: skip


class Stages:
    """The report's progress: numbers each stage as it starts, whichever thread starts it.

    Parameters
    ----------
    total : int
        Number of stages (:func:`stage_count`); the last call is stage ``total``.
    progress : callable ``(k, n, what)``
        Called as stage ``k`` of ``n = total`` starts.
    """

    def __init__(self, total: int, progress: ProgressFn) -> None:
        self.total = total
        self._progress = progress
        # The background sections report from their own threads.
        self._started, self._lock = 0, threading.Lock()

    def __call__(self, what: str) -> None:
        """Start the next stage, described by ``what``."""
        with self._lock:
            self._started += 1
            self._progress(self._started, self.total, what)

    def run(self, _k: int, _n: int, what: str) -> None:
        """A ``progress`` for the runners: each of their runs (or groups) is one stage."""
        self(what)


def stage_count(with_mujoco: bool) -> int:
    """Stages of the whole report: one per run of :func:`run_all` and of :func:`run_mujoco`
    (one for the MuJoCo comparison when MuJoCo is missing), one per group of the background
    sections, and :data:`_OTHER_STAGES`."""
    n_mujoco = len(RUNS) * len(PLANT_SCENARIOS) if with_mujoco else 1
    n_robot = len(hardware_matrix.SCENARIOS) * len(hardware_matrix.CONTROLLERS)
    return (len(RUNS) * len(SCENARIOS) + n_mujoco + n_robot + fair_comparison.group_count()
            + other_mechanisms.run_count() + beyond_studies.group_count()
            + long_horizons.run_count() + _OTHER_STAGES)  # fmt: skip


def _start_background(pool: ThreadPoolExecutor, duration: float | None,
                      progress: ProgressFn) -> dict[str, Future]:  # fmt: skip
    """Submit the sections that run in worker processes once the five-bar's dynamics are there
    (the other mechanisms' section starts before); ``{Experiments field: future}``."""
    # A short report (the tests') runs the long horizons over 10 of its horizons.
    horizon = long_horizons.HORIZON_S if duration is None else 10 * duration
    # Processes even on one core (where one worker would mean this process): CasADi graphs
    # may not be built from two threads at once, and this process's main thread builds them.
    procs = max(2, worker_count(4))  # one a core, at most 4, at least 2
    return {
        "robot": pool.submit(
            hardware_matrix.run_matrix, duration, progress=progress, workers=procs
        ),
        "fair": pool.submit(
            fair_comparison.run_comparison, duration, progress=progress, workers=procs
        ),
        "long": pool.submit(long_horizons.run_section, horizon, progress=progress, workers=1),
        "beyond_studies": pool.submit(beyond_studies.run_studies, duration, progress=progress),
    }


def run_experiments(
    duration: float | None,
    stage: Stages,
    with_mujoco: bool,
    *,
    while_waiting: Callable[[Runs, dict, dict], None] | None = None,
    on_section: Callable[[str, object], None] | None = None,
) -> Experiments:
    """Every run of the report, as the stages of :func:`stage_count` before its own three.

    Parameters
    ----------
    duration : float or None
        Horizon of the paper's runs (s); the scenarios' own (10 s) by default.
    stage : Stages
        The report's progress.
    with_mujoco : bool
        Whether to run the MuJoCo comparison (:func:`mujoco_available`).
    while_waiting : callable(runs, functions, grid), optional
        Called with :func:`run_all`'s runs, the five-bar's functions and the robustness map
        (:func:`robustness_grid`'s) once this thread has nothing left but to wait for the
        background sections (the report judges the claims and draws the figures of these
        then, on a core the sections would otherwise leave idle at the end).
    on_section : callable(name, section), optional
        Called in this thread with each background section (its :class:`Experiments` field
        name and value) as it finishes, in the order they finish (the report draws its
        figure then, while the others still run).
    """
    with ThreadPoolExecutor(5) as background:
        # From the start, in a worker process on the other core: the other mechanisms
        # derive their own dynamics while this process derives (or loads) the five-bar's.
        early = background.submit(other_mechanisms.run_section, duration, progress=stage.run,
                                  workers=1)  # fmt: skip
        stage("deriving the dynamics (or loading them from the cache)")
        functions = load_functions()
        # The real-robot matrix's and the tuned comparison's worker processes run beside the
        # stages below, which leave a core idle much of the time (MuJoCo's Python loop,
        # single-threaded C builds); they need only the derived dynamics, cached by now.
        futures = {"beyond": early, **_start_background(background, duration, stage.run)}
        runs = run_all(duration, progress=stage.run)
        if with_mujoco:
            mj_runs, mj_made = run_mujoco(duration, functions, progress=stage.run)
        else:
            stage("MuJoCo comparison: skipped, MuJoCo is not installed")
            mj_runs, mj_made = None, 0
        stage("robustness map")
        grid = robustness_grid(duration)
        stage("Monte-Carlo sweeps")
        sweeps = report_sweeps(duration)
        # The derivation report's checks (cached) while the workers still run: this thread is
        # otherwise idle until they finish, and the report ends by writing that report.
        checks_entry()
        if while_waiting is not None:
            while_waiting(runs, functions, grid)
        names = {future: name for name, future in futures.items()}
        sections = {}
        for future in as_completed(names):
            sections[names[future]] = future.result()
            if on_section is not None:
                on_section(names[future], sections[names[future]])
    return Experiments(duration, functions, runs, mj_runs, grid, sweeps["IFOTSMC full-order"],
                       **sections, sweeps=sweeps, mujoco_recomputed=mj_made)  # fmt: skip
