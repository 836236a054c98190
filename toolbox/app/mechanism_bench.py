"""``fivebar-smc bench mechanisms``: issue 25's targets on mechanisms other than the five-bar.

On the 3R arm (3 joints, gravity) and the four-bar (1 joint), with the full-order IFOTSMC
at Table 2's gains on ``nominal`` with the paper's friction:

- one 10 s run (1 ms, RK4, compiled, its plan loaded after a first run): the rollout's time
  per joint-count-weighted step against the five-bar's, target ratio <= 1.5;
- a 1000-run sweep over the mechanism's default ranges (lanes where the machine has them,
  after a small sweep that builds them): runs per second, target >= 300;
- a tuning of 600 simulations (the report's settings, after a one-generation tuning that
  builds its rollout): wall time, target <= 10 s.

Figures, not assertions: they depend on the machine and its load.
"""

from __future__ import annotations

import statistics
import time
import warnings
from dataclasses import replace

from ..controllers import make_controller
from ..controllers.gains import search_space
from ..errors import TheoryWarning
from ..sim.desired_path import Trajectory
from ..sim.experiment import run_experiment
from ..sim.run_setup import run_setup
from ..sim.scenario import BUILTIN, Scenario
from ..studies.sweep import run_sweep
from ..studies.tuning import population_size, tune
from . import fair_comparison
from .progress import ProgressFn, no_progress

TARGETS = {"run_ratio_to_five_bar": 1.5, "sweep_runs_per_s": 300.0, "tune_600_s": 10.0}
#: The mechanisms: name -> the scenario changes (a path each can follow).
MECHANISMS = {
    "three-link-arm": {"trajectory": Trajectory(kind="circle", centre_m=(0.4, 0.1), radius_m=0.05,
                                                rate_rad_s=1.0)},
    "four-bar": {"trajectory": Trajectory(kind="joint", offset_rad=(1.0,), amplitude_rad=(0.5,),
                                          frequency_hz=(0.5,))},
}  # fmt: skip


def _scenario(mechanism: str, duration: float) -> Scenario:
    base = replace(BUILTIN["nominal"], friction=BUILTIN["paper"].friction, duration_s=duration,
                   name=f"{mechanism} paper friction")  # fmt: skip
    # The yardstick, the five-bar, keeps the paper's path: it is not among MECHANISMS.
    return replace(base, mechanism=mechanism, **MECHANISMS.get(mechanism, {}))


def _controller():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)  # Table 2's mu2 = 0.6
        return make_controller("ifotsmc", surface="full-order")


def _per_joint_step_s(sc: Scenario, repeats: int) -> tuple[float, float, int]:
    """Median rollout time of ``repeats`` runs of ``sc`` after a first (s), that time per
    joint-count-weighted step (s), and the joint count."""
    controller, times = _controller(), []
    for k in range(repeats + 1):  # the first builds the run (or loads its plan)
        r = run_experiment(controller, sc, on_divergence="return")
        if k:
            times.append(r.wall_s)
    n = run_setup(sc).n
    median = statistics.median(times)
    return median, median / (sc.loop_steps * n), n


def _sweep_rate(sc: Scenario, samples: int) -> tuple[float, float]:
    """Wall time (s) and runs per second of a ``samples``-run sweep of ``sc``, after a small
    one that builds its rollout."""
    controller = _controller()
    run_sweep(controller, sc, 4, seed=1)
    start = time.perf_counter()
    run_sweep(controller, sc, samples, seed=0)
    wall = time.perf_counter() - start
    return wall, samples / wall


def _tune_time(sc: Scenario, budget: int) -> tuple[float, int]:
    """Wall time (s) and simulations of a ``budget``-simulation tuning of ``sc`` with the
    report's settings, after a one-generation tuning that builds its rollout."""
    controller, settings = _controller(), fair_comparison.settings()
    space = search_space(controller)
    one = 1 + population_size(space, fair_comparison.POPULATION)
    with warnings.catch_warnings():  # one generation on purpose: it builds, it does not search
        warnings.filterwarnings("ignore", message=r"budget=\d+ pays for the baseline")
        tune(controller, sc, settings=settings, budget=one, seed=1,
             population=fair_comparison.POPULATION)  # fmt: skip
    start = time.perf_counter()
    result = tune(controller, sc, settings=settings, budget=budget, seed=0,
                  population=fair_comparison.POPULATION)  # fmt: skip
    return time.perf_counter() - start, result.evaluations


def bench_mechanisms(
    repeats: int = 5,
    *,
    progress: ProgressFn = no_progress,
    duration: float = 10.0,
    sweep_samples: int = 1000,
    tune_budget: int = 600,
) -> dict[str, object]:
    """Issue 25's three figures on each mechanism of :data:`MECHANISMS` (module docstring).

    Parameters
    ----------
    repeats : int
        Runs timed after the first for the run's median (>= 1).
    progress : callable ``(k, n, what)``
        Called as each measurement starts.
    duration : float
        Horizon of every run (s; default 10, the targets'; a test passes less).
    sweep_samples, tune_budget : int
        The sweep's runs and the tuning's simulations (default the targets' 1000 and 600).

    Returns
    -------
    dict
        ``five_bar`` (``rollout_s``, ``per_joint_step_s``), ``mechanisms`` (one row per
        mechanism: ``joints``, ``rollout_s``, ``per_joint_step_s``, ``run_ratio``,
        ``sweep_s``, ``sweep_runs_per_s``, ``tune_s``, ``tune_evaluations``), ``targets``
        (:data:`TARGETS`), ``lines`` (the printed table).
    """
    repeats = max(1, int(repeats))
    steps = 1 + 3 * len(MECHANISMS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        progress(1, steps, "a run on the five-bar")
        five_s, five_step, _ = _per_joint_step_s(_scenario("five-bar", duration), repeats)
        rows, k = [], 1
        for name in MECHANISMS:
            sc = _scenario(name, duration)
            progress(k + 1, steps, f"a run on {name}")
            rollout, per_step, n = _per_joint_step_s(sc, repeats)
            progress(k + 2, steps, f"a {sweep_samples}-run sweep on {name}")
            sweep_s, rate = _sweep_rate(sc, sweep_samples)
            progress(k + 3, steps, f"a {tune_budget}-simulation tuning on {name}")
            tune_s, evaluations = _tune_time(sc, tune_budget)
            k += 3
            rows.append({"mechanism": name, "joints": n, "rollout_s": rollout,
                         "per_joint_step_s": per_step, "run_ratio": per_step / five_step,
                         "sweep_s": sweep_s, "sweep_runs": sweep_samples, "sweep_runs_per_s": rate,
                         "tune_s": tune_s, "tune_evaluations": evaluations})  # fmt: skip
    return {"five_bar": {"rollout_s": five_s, "per_joint_step_s": five_step}, "mechanisms": rows,
            "targets": TARGETS, "repeats": repeats,
            "lines": _lines(five_s, five_step, rows, duration, repeats)}  # fmt: skip


def _lines(
    five_s: float, five_step: float, rows: list[dict], duration: float, repeats: int
) -> list[str]:
    t = TARGETS
    lines = [f"five-bar: {duration:g} s run, rollout {five_s * 1e3:.2f} ms "
             f"({five_step * 1e9:.1f} ns per joint-step; median of {repeats})"]  # fmt: skip
    for r in rows:
        name = f"{r['mechanism']} ({r['joints']} joint{'s' if r['joints'] > 1 else ''})"
        lines += [
            f"{name}: {duration:g} s run, rollout {r['rollout_s'] * 1e3:.2f} ms, "
            f"{r['per_joint_step_s'] * 1e9:.1f} ns per joint-step   target <= "
            f"{t['run_ratio_to_five_bar']:g}x the five-bar's  ratio {r['run_ratio']:.2f}",
            f"{name}: {r['sweep_runs']}-run sweep in {r['sweep_s']:.2f} s, "
            f"{r['sweep_runs_per_s']:.0f} runs/s   target >= {t['sweep_runs_per_s']:g} runs/s  "
            f"ratio {r['sweep_runs_per_s'] / t['sweep_runs_per_s']:.2f}",
            f"{name}: tune of {r['tune_evaluations']} simulations in {r['tune_s']:.2f} s   "
            f"target <= {t['tune_600_s']:g} s  ratio {r['tune_s'] / t['tune_600_s']:.2f}",
        ]
    lines.append("(IFOTSMC full-order at Table 2's gains on `nominal` with the paper's friction, "
                 "1 ms RK4; each after a first run that builds it; figures, not assertions)")  # fmt: skip
    return lines
