"""The report's "Toward the real robot": every controller as a real controller would run it.

From one baseline (the law sampled at 1 kHz with a zero-order hold, ideal sensors,
unlimited torque) one factor changes at a time (DESIGN §12):

* the control rate: 1000, 500, 200 Hz;
* the encoder: 2^12 ... 2^20 counts per revolution and exact angles, the velocity and
  acceleration by backward differences (what a practitioner does first);
* the estimator, on a 16-bit encoder: ideal (exact rate and acceleration),
  differences, the filtered differences, Levant's differentiator;
* a torque limit: none, 10, 5, 2.5 and 1.5 N m (the last below the 2 N m disturbance).

Each run gives the max joint error after the transient and TV(u)/s, both over
``[1 s, end]``. The matrix spans about 50 loop structures (a rate, an estimator, a
limit, per controller; ``nominal`` runs on the loops of ``paper``, its friction zero), each
run 2 to 12 times: they run in CasADi's virtual machine (:data:`INTEGRATION`), where a C build
of each would cost more than its runs. Each (scenario, controller) group's cells are cached,
keyed by what they are made from (:func:`cached_group`), so a warm report reads them. The
groups run in worker processes, one per core (:mod:`fivebar_smc.toolbox.app.workers`: fresh
``python -m fivebar_smc.toolbox.app.hardware_matrix`` interpreters, one JSON line per group),
a law's two scenarios in one worker, which builds their shared loops once.
"""

from __future__ import annotations

import json
import threading
import warnings
from dataclasses import asdict, dataclass, replace

import numpy as np

from fivebar_smc.analysis.chatter import total_variation

from ..controllers import controller_record, make_controller
from ..errors import InputError, TheoryWarning
from ..sim.experiment import run_experiment
from ..sim.hardware import Actuator, Sampling, Sensors
from ..sim.integration import Integration
from ..sim.scenario import BUILTIN, Scenario, scenario_record
from .laws import ALL_LAWS
from .progress import ProgressFn, no_progress
from .stage_cache import cached_record
from .workers import read_job, run_in_workers, worker_count

#: (label, controller, surface): the report's laws and the two modern baselines.
CONTROLLERS = ALL_LAWS
SCENARIOS = ("nominal", "paper")
#: The factors and their levels: (factor, level label, hardware).
BASE_RATE_HZ = 1000.0
RATES_HZ = (1000, 500, 200)
ENCODER_BITS = (12, 14, 16, 18, 20, None)
ESTIMATOR_BITS = 16
ESTIMATORS = ("ideal", "difference", "filtered", "levant")
TORQUE_LIMITS_NM = (None, 10.0, 5.0, 2.5, 1.5)
#: Levant's L (rad/s³) on the 16-bit encoder: it must bound the closed loop's jerk, not only
#: the desired path's, and the laws differ in how much they need.
LEVANT_LIPSCHITZ = (1e3, 3e3, 1e4, 3e4)
#: The verdict's tolerances: a law "holds" its accuracy within a decade of its ideal-sensor
#: error, and its smoothness within twice its ideal-sensor TV(u)/s.
HOLDS_ACCURACY = 10.0
HOLDS_SMOOTHNESS = 2.0
#: Where the figures start: after the transient.
AFTER_S = 1.0
#: The matrix's runs in CasADi's virtual machine: the same bits as the compiled rollout, and
#: on a cold cache the whole matrix took 27.0 s of CPU against 55.2 s compiled (2026-12-25,
#: one process, fresh caches), because about 50 structures of 2 to 12 runs each paid a gcc
#: build of about 0.8 s for runs of 0.09 s.
INTEGRATION = Integration(backend="vm")
#: The layout and the measure of a cached group's cells (:func:`measure`); part of its key,
#: so a change to either never reads an old entry.
CACHE_FORMAT = 1


def _hardware(rate=BASE_RATE_HZ, counts=None, estimator="ideal", limit=None, **sensors) -> dict:
    return {
        "sampling": Sampling(control_rate_hz=float(rate)),
        "sensors": Sensors(encoder_counts_per_rev=counts, estimator=estimator, **sensors),
        "actuator": Actuator(torque_limit_Nm=None if limit is None else (limit,)),
    }


def levels() -> list[tuple[str, str, dict]]:
    """Every (factor, level, hardware) of the matrix, the baseline repeated where it belongs."""
    out = [("rate", f"{r} Hz", _hardware(rate=r)) for r in RATES_HZ]
    out += [("encoder", "exact" if b is None else f"2^{b}",
             _hardware(counts=None if b is None else 2**b, estimator="difference"))
            for b in ENCODER_BITS]  # fmt: skip
    out += [("estimator", e, _hardware(counts=2**ESTIMATOR_BITS, estimator=e)) for e in ESTIMATORS]
    out += [("Levant's L", f"{v:.0e}".replace("e+0", "e"),
             _hardware(counts=2**ESTIMATOR_BITS, estimator="levant", levant_lipschitz=v))
            for v in LEVANT_LIPSCHITZ]  # fmt: skip
    out += [("torque limit", "none" if v is None else f"{v:g} N m", _hardware(limit=v))
            for v in TORQUE_LIMITS_NM]  # fmt: skip
    return out


@dataclass(frozen=True)
class Cell:
    """One run's figures (None: not measured, the run diverged before ``AFTER_S`` or in it)."""

    max_error_rad: float | None
    tv_per_s: float | None
    diverged_at_s: float | None
    saturated_fraction: float | None = None


def measure(r, limit: float | None) -> Cell:
    """Max joint error and mean TV(u)/s over ``[AFTER_S, end]`` of a result."""
    m = r.t >= AFTER_S
    if r.diverged or m.sum() < 2:
        return Cell(None, None, r.diverged_at_s)
    span = float(r.t[m][-1] - r.t[m][0])
    tv = float(np.mean(total_variation(r.u[m]))) / span
    sat = None if limit is None else float(np.mean(np.abs(r.u_cmd[m]) > limit))
    return Cell(float(np.abs(r.e[m]).max()), tv, None, sat)


def _group(scenario: str, label: str, duration: float | None) -> tuple[str, str | None, Scenario]:
    """A group's controller name and surface and its base scenario (its horizon set)."""
    found = [(n, s) for lb, n, s in CONTROLLERS if lb == label]
    if not found:
        raise InputError(
            f"no controller labelled {label!r}; allowed: {', '.join(lb for lb, *_ in CONTROLLERS)}"
        )
    name, surface = found[0]
    base: Scenario = BUILTIN[scenario]
    return name, surface, base if duration is None else replace(base, duration_s=duration)


def run_group(scenario: str, label: str, duration: float | None) -> dict[tuple[str, str], Cell]:
    """Every level of the matrix for one controller on one scenario: ``{(factor, level): Cell}``,
    computed (:func:`cached_group` reads it from the cache where it was computed before)."""
    name, surface, base = _group(scenario, label, duration)
    cells, done = {}, {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for factor, level, hw in levels():
            key = _key(hw)
            if key not in done:  # the baseline and 2^16 with differences recur
                r = run_experiment(
                    name,
                    replace(base, **hw),
                    surface=surface,
                    integration=INTEGRATION,
                    on_divergence="return",
                )
                limit = hw["actuator"].torque_limit_Nm
                done[key] = measure(r, None if limit is None else limit[0])
            cells[(factor, level)] = done[key]
    return cells


def _cells_to_json(cells: dict[tuple[str, str], Cell]) -> list:
    """A group's cells as JSON-ready ``[[factor, level], fields]`` pairs (its cache entry and a
    worker's line); :func:`_cells_from_json` reads them back."""
    return [[list(k), asdict(c)] for k, c in cells.items()]


def _cells_from_json(rows: list) -> dict[tuple[str, str], Cell]:
    """The cells of :func:`_cells_to_json`'s pairs."""
    return {tuple(k): Cell(**c) for k, c in rows}


def cached_group(
    scenario: str, label: str, duration: float | None
) -> tuple[dict[tuple[str, str], Cell], bool]:
    """:func:`run_group`'s cells from the cache, or computed and cached, and whether they were
    computed (a top-level function, so a worker process can run it).

    The key hashes what the cells are made from: the law's record, every level's scenario
    (the base with its hardware), the integration, the window :data:`AFTER_S`, the
    :data:`CACHE_FORMAT`, the computing sources and the library versions
    (:func:`~fivebar_smc.toolbox.app.stage_cache.stage_key`).
    """
    name, surface, base = _group(scenario, label, duration)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)  # Table 2's mu2, listed in the report
        controller = make_controller(name, surface=surface)
    parts = {"controller": controller_record(controller),
             "levels": [[f, lv, scenario_record(replace(base, **hw))] for f, lv, hw in levels()],
             "integration": list(INTEGRATION.key()), "after_s": AFTER_S, "format": CACHE_FORMAT}  # fmt: skip
    rows, built = cached_record(
        "real-robot", parts, lambda: _cells_to_json(run_group(scenario, label, duration))
    )
    return _cells_from_json(rows), built


@dataclass(frozen=True)
class Matrix:
    """The matrix: ``cells`` ``{(scenario, controller label, factor, level): Cell}``, and how
    many (scenario, controller) groups were ``recomputed`` (the others came from the cache)."""

    cells: dict[tuple[str, str, str, str], Cell]
    recomputed: int


def run_matrix(
    duration: float | None = None, *, workers: int | None = None,
    progress: ProgressFn = no_progress,
) -> Matrix:  # fmt: skip
    """The whole matrix, each group from the cache or computed (:func:`cached_group`).

    Parameters
    ----------
    duration : float, optional
        Horizon of every run (s); the scenarios' own by default.
    workers : int, optional
        Worker processes (default: one per core, at most 4); 1 runs in this process.
    progress : callable ``(k, n, what)``
        Called as each (scenario, controller) group finishes.

    Raises
    ------
    ComputationError
        A worker failed (its last error line is included).
    """
    # A law's scenarios run on the same loops (``nominal`` on those of ``paper``): one worker
    # runs them one after the other and builds the loops once.
    groups = [(sc, label) for label, _, _ in CONTROLLERS for sc in SCENARIOS]
    workers = worker_count(len(groups), workers)
    table, lock, finished, made = {}, threading.Lock(), [0], [0]

    def collect(sc: str, label: str, cells: dict, built: bool) -> None:
        with lock:
            table.update({(sc, label, *key): c for key, c in cells.items()})
            finished[0] += 1
            made[0] += built
            how = "run anew" if built else "from the cache"
            progress(finished[0], len(groups), f"toward the real robot: {label} on {sc} ({how})")

    if workers == 1:
        for sc, label in groups:
            collect(sc, label, *cached_group(sc, label, duration))
        return Matrix(table, made[0])

    def on_row(row: dict) -> None:
        collect(row["scenario"], row["label"], _cells_from_json(row["cells"]), row["recomputed"])

    run_in_workers(__name__, groups, {"duration": duration}, on_row, workers,
                   together=lambda group: group[1])  # fmt: skip
    return Matrix(table, made[0])


def _worker_main() -> None:
    """A worker of :func:`run_matrix`: groups on stdin (JSON), one JSON line per group out."""
    job = read_job()
    for sc, label in job["groups"]:
        cells, built = cached_group(sc, label, job["duration"])
        row = {"scenario": sc, "label": label, "recomputed": built,
               "cells": _cells_to_json(cells)}  # fmt: skip
        print(json.dumps(row), flush=True)


# ------------------------------------------------------------------ verdict
@dataclass(frozen=True)
class Standing:
    """One controller on one scenario, ideal sensors against a 16-bit encoder."""

    label: str
    ideal: Cell
    best_estimator: str | None
    real: Cell | None
    holds_accuracy: bool
    holds_smoothness: bool


def standings(table: dict, scenario: str) -> list[Standing]:
    """Each controller's ideal-sensor cell against its best estimator on a 16-bit encoder."""
    out = []
    for label, _, _ in CONTROLLERS:
        ideal = table[(scenario, label, "rate", f"{RATES_HZ[0]} Hz")]
        real = {e: table[(scenario, label, "estimator", e)] for e in ESTIMATORS if e != "ideal"}
        measured = {e: c for e, c in real.items() if c.max_error_rad is not None}
        best = min(measured, key=lambda e: measured[e].max_error_rad) if measured else None
        cell = measured.get(best)
        ok = ideal.max_error_rad is not None and cell is not None
        acc = ok and cell.max_error_rad <= HOLDS_ACCURACY * ideal.max_error_rad
        smooth = ok and cell.tv_per_s <= HOLDS_SMOOTHNESS * ideal.tv_per_s
        out.append(Standing(label, ideal, best, cell, acc, smooth))
    return out


#: The paper's proposed method, named in the verdict whatever its rank.
PROPOSED = "IFOTSMC full-order"


def verdict(table: dict) -> list[str]:
    """The section's computed verdict, one bullet per finding."""
    lines = []
    for sc in SCENARIOS:
        st = {s.label: s for s in standings(table, sc)}
        ranked = sorted((s for s in st.values() if s.real is not None),
                        key=lambda s: s.real.max_error_rad)  # fmt: skip
        if not ranked:
            lines.append(f"On `{sc}` every law diverged with every estimator on a 16-bit encoder.")
            continue
        top, own = ranked[0], st[PROPOSED]
        text = (f"On `{sc}`, with a 16-bit encoder at 1 kHz, the most accurate is **{top.label}**: "
                f"{_e(top.real.max_error_rad)} rad with {top.best_estimator} "
                f"({_e(top.ideal.max_error_rad)} rad with ideal sensors).")  # fmt: skip
        if own is not top and own.real is not None and own.ideal.max_error_rad is not None:
            text += (f" The proposed {PROPOSED} goes from {_e(own.ideal.max_error_rad)} to "
                     f"{_e(own.real.max_error_rad)} rad (×{own.real.max_error_rad / own.ideal.max_error_rad:.2g}, "
                     f"best with {own.best_estimator}).")  # fmt: skip
        both = [f"{s.label} (at {_e(s.real.max_error_rad)} rad)" for s in st.values()
                if s.holds_accuracy and s.holds_smoothness]  # fmt: skip
        text += (f" Holding both their accuracy (within ×{HOLDS_ACCURACY:g}) and their smoothness "
                 f"(TV(u)/s within ×{HOLDS_SMOOTHNESS:g}): " + (", ".join(both) if both else "none") + ".")  # fmt: skip
        lines.append(text)
    low = f"{TORQUE_LIMITS_NM[-1]:g} N m"
    paper = [table[("paper", lb, "torque limit", low)] for lb, _, _ in CONTROLLERS]
    errs = [c.max_error_rad for c in paper if c.max_error_rad is not None]
    if errs:
        lines.append(
            f"With {low} of torque, below the 2 N m disturbance, no law can reject it on `paper`: "
            f"the smallest max error is {_e(min(errs))} rad "
            f"({sum(c.max_error_rad is None for c in paper)} of {len(paper)} runs diverge)."
        )
    slow = [lb for lb, _, _ in CONTROLLERS
            if (x := _ratio(table, "nominal", lb, ("rate", "200 Hz"), ("rate", "1000 Hz"))) is not None
            and x <= HOLDS_ACCURACY]  # fmt: skip
    lines.append(
        f"At 200 Hz on `nominal`, within ×{HOLDS_ACCURACY:g} of their 1 kHz error: "
        + (", ".join(slow) if slow else "none")
        + "."
    )
    return lines


def standings_lines(table: dict, scenario: str) -> list[str]:
    """Ideal sensors against a 16-bit encoder with each law's best estimator, on ``scenario``."""
    rows = ["| controller | max \\|e\\| ideal (rad) | max \\|e\\| 16-bit (rad) | best estimator | × "
            "| TV(u)/s ideal → 16-bit (N m/s) | holds accuracy / smoothness |",
            "|---|---|---|---|---|---|---|"]  # fmt: skip
    yes = {True: "yes", False: "no"}
    for s in standings(table, scenario):
        i, r = s.ideal, s.real
        if i.max_error_rad is None:
            rows.append(f"| {s.label} | {_cell_text(i)} | — | — | — | — | — |")
        elif r is None:
            rows.append(f"| {s.label} | {_e(i.max_error_rad)} | every estimator diverged | — | — "
                        f"| {i.tv_per_s:.3g} → — | no / no |")  # fmt: skip
        else:
            rows.append(
                f"| {s.label} | {_e(i.max_error_rad)} | {_e(r.max_error_rad)} | {s.best_estimator} | "
                f"{r.max_error_rad / i.max_error_rad:.3g} | {i.tv_per_s:.3g} → {r.tv_per_s:.3g} | "
                f"{yes[s.holds_accuracy]} / {yes[s.holds_smoothness]} |"
            )
    return rows


def _ratio(table, sc, label, a, b) -> float | None:
    x, y = table[(sc, label, *a)].max_error_rad, table[(sc, label, *b)].max_error_rad
    return None if x is None or y is None or y == 0 else x / y


def _e(x: float | None) -> str:
    return "—" if x is None else f"{x:.2g}"


def _cell_text(c: Cell) -> str:
    if c.max_error_rad is None:
        return f"div. {c.diverged_at_s:.2g} s" if c.diverged_at_s is not None else "—"
    return f"{c.max_error_rad:.2g} / {c.tv_per_s:.3g}"


# ------------------------------------------------------------------ rendering
def table_lines(table: dict, scenario: str) -> list[str]:
    """One Markdown table: a row per controller, a column per level, ``error / TV`` cells."""
    cols = [(f, lv) for f, lv, _ in levels()]
    cols = [c for i, c in enumerate(cols) if c not in cols[:i]]
    head = "| controller | " + " | ".join(f"{f}: {lv}" for f, lv in cols) + " |"
    rows = [head, "|---" * (len(cols) + 1) + "|"]
    for label, _, _ in CONTROLLERS:
        cells = [_cell_text(table[(scenario, label, f, lv)]) for f, lv in cols]
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    return rows


def _key(hw: dict) -> tuple:
    return (hw["sampling"], hw["sensors"], hw["actuator"])


def run_count() -> int:
    """Runs the matrix makes (a level that recurs, the baseline among them, runs once)."""
    return len(SCENARIOS) * len(CONTROLLERS) * len({_key(hw) for _, _, hw in levels()})


def factors() -> dict[str, list[str]]:
    """Each factor's levels, in order (for the figures)."""
    out: dict[str, list[str]] = {}
    for factor, level, _ in levels():
        out.setdefault(factor, [])
        if level not in out[factor]:
            out[factor].append(level)
    return out


def render(table: dict, figures: dict[str, str], duration: float | None) -> list[str]:
    """The section's Markdown lines; ``figures`` maps each scenario to its figure's path."""
    T, d = duration or 10.0, Sensors()
    lines = [
        "## Toward the real robot",
        "",
        "The paper's controllers are continuous, read the exact state and the exact joint acceleration (which its "
        "full-order surface needs and no robot measures) and have unlimited torque. Here every controller, the two "
        f"modern baselines included, runs as a sampled-data controller ({T:g} s, DESIGN §12): from 1 kHz with a "
        "zero-order hold and ideal sensors, one factor changes at a time — the control rate; the encoder "
        "resolution with the velocity and acceleration by backward differences; the estimator on a 16-bit "
        f"encoder (ideal, differences, differences through {d.filter_order} first-order {d.filter_cutoff_hz:g} Hz "
        f"low-passes, Levant's second-order differentiator with L = {d.levant_lipschitz:g} rad/s³); Levant's L; "
        "a torque limit. Figures over [1 s, end]: the max joint error and TV(u)/s (mean over the joints).",
        "",
        "**Verdict** (computed; tolerances in `toolbox/app/hardware_matrix.py`):",
        "",
        *[f"* {v}" for v in verdict(table)],
        "",
    ]
    for sc in SCENARIOS:
        lines += [f"On `{sc}`, ideal sensors against a 16-bit encoder at 1 kHz:", "",
                  *standings_lines(table, sc), ""]  # fmt: skip
    for sc in SCENARIOS:
        lines += [f"![toward the real robot, {sc}]({figures[sc]})", ""]
    for sc in SCENARIOS:
        lines += [
            f"<details><summary>Every figure on <code>{sc}</code>: max |e| (rad) / TV(u)/s (N m/s)</summary>",
            "",
            *table_lines(table, sc),
            "",
            "</details>",
            "",
        ]
    return lines


if __name__ == "__main__":
    _worker_main()
