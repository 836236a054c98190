"""The report's section "Beyond the five-bar": the proposed controller and RBFNN-SMC on the
3R arm in a vertical plane (gravity) and on the five-bar along a figure-eight, without
friction and with the paper's, measured as the paper's experiment is (DESIGN §15).

Each run's figure row is cached, keyed by the controller, the scenario, the mechanism's
description, the simulation's source files and the library versions, so a warm report
recomputes none; the section says how many it recomputed.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, replace

from ..controllers import controller_record, make_controller
from ..dynamics.mechanism import load_mechanism
from ..errors import TheoryWarning
from ..sim.desired_path import Trajectory
from ..sim.experiment import run_experiment
from ..sim.integration import Integration
from ..sim.scenario import BUILTIN, Scenario, scenario_record
from .progress import ProgressFn, no_progress
from .report_tables import metric_row, metrics_lines
from .stage_cache import cached_record
from .workers import read_job, run_rows

#: The mechanisms and paths: (label, mechanism, scenario changes).
CASES = (
    ("three-link-arm, circle", "three-link-arm",
     {"trajectory": Trajectory(kind="circle", centre_m=(0.4, 0.1), radius_m=0.05, rate_rad_s=1.0)}),
    ("five-bar, figure-eight", "five-bar",
     {"trajectory": Trajectory(kind="figure-eight", centre_m=(0.066, 0.17), size_m=(0.03, 0.015),
                               period_s=4.0)}),
)  # fmt: skip
#: The conditions: ``nominal``, and ``nominal`` with the paper's friction (39) (no disturbance,
#: so that the figures measure tracking under gravity and friction alone).
CONDITIONS = (("nominal", BUILTIN["nominal"]),
              ("paper friction", replace(BUILTIN["nominal"], friction=BUILTIN["paper"].friction)))  # fmt: skip
#: The controllers: (label, name, surface).
CONTROLLERS = (("IFOTSMC full-order", "ifotsmc", "full-order"), ("RBFNN-SMC", "smc", None))
#: The record's format: a change in what a cached row holds invalidates it.
CACHE_FORMAT = 1


@dataclass(frozen=True)
class Section:
    """The section's figures: ``rows[(case, condition, controller)]`` (see
    :func:`~fivebar_smc.toolbox.app.report_tables.metric_row`) and how many were recomputed."""

    rows: dict[tuple[str, str, str], dict]
    recomputed: int


def scenarios(duration: float | None = None) -> dict[tuple[str, str], Scenario]:
    """Every (case, condition) scenario of the section, named for the report."""
    out = {}
    for case, mechanism, changes in CASES:
        for condition, base in CONDITIONS:
            sc = replace(base, mechanism=mechanism, name=f"{mechanism} {condition}", **changes)
            out[(case, condition)] = replace(sc, duration_s=duration) if duration else sc
    return out


def _row(sc: Scenario, name: str, surface: str | None) -> tuple[dict, bool]:
    controller = make_controller(name, surface=surface)
    mechanism = load_mechanism(sc.mechanism)
    parts = {"controller": controller_record(controller), "scenario": scenario_record(sc),
             "mechanism": mechanism.functions_key(), "format": CACHE_FORMAT}  # fmt: skip

    def compute() -> dict:
        # The virtual machine: each of these structures runs once, where a C build would cost
        # more than the run.
        result = run_experiment(controller, sc, integration=Integration(backend="vm"),
                                on_divergence="return")  # fmt: skip
        return metric_row(result)

    return cached_record("beyond-five-bar", parts, compute)


def run_section(
    duration: float | None = None, *, progress: ProgressFn = no_progress, workers: int = 0
) -> Section:
    """Run (or load) every row of the section.

    Parameters
    ----------
    duration : float, optional
        Horizon of every run (s; default the scenarios' 10 s).
    progress : callable (k, n, what), optional
        Called as each row is done.
    workers : int
        0 (default): in this process; more: in that many fresh worker interpreters
        (:mod:`~fivebar_smc.toolbox.app.workers`: CasADi graphs may not be built from two
        threads, so the report runs the section beside its other stages in one).
    """
    groups = [[case, condition, label] for case, _, _ in CASES for condition, _ in CONDITIONS
              for label, _, _ in CONTROLLERS]  # fmt: skip
    rows, built = run_rows(__name__, groups, {"duration": duration},
                           lambda group: run_group(group, duration),
                           lambda g: f"beyond the five-bar: {g[2]} on {g[0]}, {g[1]}", progress, workers)  # fmt: skip
    return Section(rows, built)


def run_group(group: list, duration: float | None) -> dict:
    """One row: ``group = [case, condition, controller label]`` -> ``{"group", "row", "built"}``."""
    case, condition, label = group
    sc = scenarios(duration)[(case, condition)]
    _, name, surface = next(c for c in CONTROLLERS if c[0] == label)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)  # the report lists them elsewhere
        row, built = _row(sc, name, surface)
    return {"group": group, "row": row, "built": built}


def run_count() -> int:
    """Runs the section makes (or loads)."""
    return len(CASES) * len(CONDITIONS) * len(CONTROLLERS)


def verdicts(section: Section) -> list[str]:
    """Per case and condition, which law tracks more closely in the steady window (computed)."""
    proposed, baseline = CONTROLLERS[0][0], CONTROLLERS[1][0]
    out = []
    for case, _, _ in CASES:
        parts = []
        for condition, _ in CONDITIONS:
            a = section.rows[(case, condition, proposed)]["steady_joint"]
            b = section.rows[(case, condition, baseline)]["steady_joint"]
            if a is None or b is None:
                parts.append(f"{condition}: not measured (a run diverged)")
                continue
            better = proposed if a < b else baseline
            parts.append(f"{condition}: {better} (×{max(a, b) / min(a, b):.3g})")
        out.append(f"- {case}, the closer tracking (steady max abs(e)): " + "; ".join(parts) + ".")
    return out


def render(section: Section) -> list[str]:
    """The section's Markdown lines."""
    table = [
        (f"{case}, {condition}", label, row)
        for (case, condition, label), row in section.rows.items()
    ]
    return [
        "## Beyond the five-bar",
        "",
        "The same laws, with Table 2's gains and the same measures, on a 3R serial arm in a "
        "vertical plane (gravity 9.81 m/s², `reports/mechanisms/three-link-arm.md`; a circle of "
        "radius 5 cm about (0.4, 0.1) m at 1 rad/s, the last link held horizontal; the "
        "network's input grows to 5n = 15) and on the five-bar along a figure-eight "
        "(half-widths 3 cm × 1.5 cm about the paper's circle centre, one eight in 4 s), each "
        "without friction (`nominal`) and with the paper's friction (39); no disturbance; "
        "the controllers' model has r̂ = 0.9 r and, for the arm, its gravity. The arm starts on "
        "its path; the five-bar where the paper's does, (0.066, 0.21) m, 4 cm above the "
        "figure-eight's start at its centre. Each row: "
        "`fivebar-smc simulate --scenario FILE.toml` with `mechanism` and `[trajectory]` "
        "(DESIGN §15).",
        "",
        *metrics_lines(table),
        "",
        *verdicts(section),
        "",
    ]  # what was recomputed changes from run to run: the command's output says it, not the text


def _worker_main() -> None:
    """A worker of :func:`run_section`: groups on stdin (JSON), one JSON line per group out."""
    job = read_job()
    for group in job["groups"]:
        print(json.dumps(run_group(group, job["duration"])), flush=True)


if __name__ == "__main__":
    _worker_main()
