"""The report's "A fair comparison" and "Which reading reproduces the paper" (DESIGN §14).

**A fair comparison.** Every controller is tuned the same way
(:func:`~fivebar_smc.toolbox.studies.tuning.tune`: the same budget of simulations, seed,
population and constraints, each over its declared space) on ``smooth-friction`` and
on ``paper``, and its tuned figures stand beside those at its Table 2 gains. The
sensitivities of the smooth surrogate to every gain (by AD) at the tuned gains on
``smooth-friction`` show which gains matter.

**Which reading reproduces the paper.** The paper's units are ambiguous (DESIGN §10):
its 2 N m disturbance and its friction coefficients may be torques or accelerations,
and its printed surface is not the full-order one. The proposed controller, at Table 2's
gains, runs on ``paper`` under every combination, and the max end-effector error after
4 s is held against the paper's 1e-6 to 1e-7 m.

Tuning results are cached, keyed by everything they are made from (controller,
scenario, settings, space, budget, seed, population, software versions), so a warm
report reads them; each group says on the progress line whether it was recomputed.
The groups run in worker processes (:mod:`fivebar_smc.toolbox.app.workers`).
"""

from __future__ import annotations

import json
import math
import threading
import warnings
from collections.abc import Iterable
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..controllers import controller_record, make_controller
from ..controllers.gains import GainRange, search_space, with_gains
from ..errors import TheoryWarning
from ..sim.experiment import run_experiment
from ..sim.integration import Integration
from ..sim.scenario import BUILTIN, scenario_record
from ..studies.sensitivity import sensitivity
from ..studies.tuning import TuningSettings, tune
from .hardware_matrix import CONTROLLERS
from .progress import ProgressFn, no_progress
from .stage_cache import cached_record
from .workers import read_job, run_in_workers, worker_count

SCENARIOS = ("smooth-friction", "paper")
#: The constraints every law is tuned under: a motor's peak torque and a smoothness budget
#: (ten times the proposed law's TV(u)/s at Table 2's gains on ``paper``, about 4 N m/s).
TORQUE_LIMIT_NM = 5.0
TV_LIMIT_NM_S = 50.0
#: Simulations per tuning: 12 generations of the five-gain laws, 30 of CTC's two.
BUDGET = 600
SEED = 0
POPULATION = 10
#: The accuracy the paper reports: 1e-6 (joint, rad) and 1e-6 to 1e-7 (end-effector, m).
PAPER_ERROR = 1e-6
#: The readings' window starts here (the paper's figures show the error after 4 s).
READING_AFTER_S = 4.0
PROPOSED = "IFOTSMC full-order"
#: The layout of a cached tuning record; part of its key, so a new layout never reads an old one.
CACHE_FORMAT = 2
#: The readings' runs, and the layout of a cached reading (part of its key).
READING_RUN = Integration(backend="vm")
READING_FORMAT = 1
#: A gradient is shown where AD and central differences agree this closely (relative).
GRADIENT_AGREEMENT = 1e-3
#: The readings: (label, disturbance enters, friction enters, surface).
READINGS = [
    (f"d as {d}, f as {f}, {s} surface", d, f, s)
    for s in ("printed", "full-order")
    for d in ("torque", "acceleration")
    for f in ("torque", "acceleration")
]


def settings() -> TuningSettings:
    """The report's tuning settings: max joint error after 1 s, within the budgets above."""
    return TuningSettings("max", 1.0, TORQUE_LIMIT_NM, TV_LIMIT_NM_S)


def _scenario(name: str, duration: float | None):
    sc = BUILTIN[name]
    return replace(sc, duration_s=duration) if duration else sc


def _controller(label: str):
    _, name, surface = next(c for c in CONTROLLERS if c[0] == label)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)  # Table 2's mu2 = 0.6, reported in §5
        return make_controller(name, surface=surface)


def tuned_group(scenario: str, label: str, duration: float | None) -> dict:
    """One law tuned on one scenario, from the cache or anew (``recomputed`` says which),
    with its sensitivities at the tuned gains on ``smooth-friction``."""
    controller, sc = _controller(label), _scenario(scenario, duration)
    space = search_space(controller)
    parts = {
        "controller": controller_record(controller), "scenario": scenario_record(sc),
        "settings": asdict(settings()), "space": [asdict(g) for g in space],
        "budget": BUDGET, "seed": SEED, "population": POPULATION, "format": CACHE_FORMAT,
    }  # fmt: skip

    def compute() -> dict:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TheoryWarning)
            result = tune(controller, sc, space=space, settings=settings(), budget=BUDGET,
                          seed=SEED, population=POPULATION)  # fmt: skip
            out = result.to_json()
            out["sensitivity"] = None
            if scenario == "smooth-friction" and result.best_params:
                s = sensitivity(controller_with(controller, result.best_params), sc,
                                tuple(result.best_params), transient_s=settings().transient_s,
                                central_differences=True)  # fmt: skip
                out["sensitivity"] = {"names": list(s.names), "surrogate": s.surrogate,
                                      "gradient": s.gradient.tolist(),
                                      "central_differences": s.central_differences.tolist(),
                                      "disagreement": s.disagreement,
                                      "elasticity": s.elasticity.tolist()}  # fmt: skip
        return out

    result, built = cached_record("tuning", parts, compute, batches=True)
    return {"kind": "tuned", "scenario": scenario, "label": label, "recomputed": built,
            "result": result}  # fmt: skip


def controller_with(controller, params: dict):
    """``controller`` at the gains ``params`` (a per-joint gain on every joint)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        return with_gains(controller, params)


def reading_group(label: str, duration: float | None) -> dict:
    """The proposed law at Table 2's gains on ``paper`` under one reading of its units, from
    the cache or run anew (in the virtual machine: each reading's structure runs once, where
    a C build would cost more than its run; the same bits)."""
    _, d, f, surface = next(r for r in READINGS if r[0] == label)
    base = _scenario("paper", duration)
    sc = replace(base, name=f"paper ({label})",
                 disturbance=replace(base.disturbance, enters=d),
                 friction=replace(base.friction, enters=f))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        controller = make_controller("ifotsmc", surface=surface)
    parts = {"controller": controller_record(controller), "scenario": scenario_record(sc),
             "integration": list(READING_RUN.key()), "after_s": READING_AFTER_S,
             "format": READING_FORMAT}  # fmt: skip

    def compute() -> dict:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TheoryWarning)
            r = run_experiment(controller, sc, integration=READING_RUN, on_divergence="return")
        after = r.t >= READING_AFTER_S - 1e-9
        measured = bool(after.any()) and not r.diverged
        ee = float(np.linalg.norm(r.ee_error[after], axis=1).max()) if measured else None
        joint = float(np.abs(r.e[after]).max()) if measured else None
        return {"max_ee_error_m": ee, "max_joint_error_rad": joint,
                "diverged_at_s": r.diverged_at_s, "horizon_s": float(r.t[-1]) if len(r.t) else 0.0}  # fmt: skip

    row, built = cached_record("reading", parts, compute)
    return {"kind": "reading", "label": label, "recomputed": built, **row}


def _run(group: dict, duration: float | None) -> dict:
    if group["kind"] == "tuned":
        return tuned_group(group["scenario"], group["label"], duration)
    return reading_group(group["label"], duration)


def groups() -> list[dict]:
    """The section's groups: every law on every scenario, then every reading."""
    return [{"kind": "tuned", "scenario": sc, "label": lb} for sc in SCENARIOS
            for lb, _, _ in CONTROLLERS] + [{"kind": "reading", "label": r[0]} for r in READINGS]  # fmt: skip


def group_count() -> int:
    """How many groups (progress stages) the section has."""
    return len(groups())


def run_count(data: FairComparison) -> int:
    """Simulations behind the sections: every tuning's evaluations and the readings' runs."""
    return sum(r["evaluations"] for r in data.tuned.values()) + len(data.readings)


@dataclass(frozen=True)
class FairComparison:
    """The section's data.

    Attributes
    ----------
    tuned : dict of (str, str) -> dict
        ``(scenario, label) ->`` the tuning result (``TuningResult.to_json()`` with
        ``sensitivity``).
    readings : dict of str -> dict
        ``reading label ->`` its figures.
    recomputed : int
        Tuning results computed anew (the others came from the cache).
    readings_recomputed : int
        Readings run anew (the others came from the cache).
    """

    tuned: dict
    readings: dict
    recomputed: int
    readings_recomputed: int = 0


def run_comparison(
    duration: float | None = None, *, workers: int | None = None, progress: ProgressFn = no_progress
) -> FairComparison:
    """Every group of the section, in worker processes (one per core, at most 4).

    Parameters
    ----------
    duration : float, optional
        Horizon of every run (s); the scenarios' own by default.
    workers : int, optional
        Worker processes; 1 runs in this process.
    progress : callable ``(k, n, what)``
        Called as each group finishes.
    """
    todo = groups()
    tuned, readings, lock, finished = {}, {}, threading.Lock(), [0]
    made = {"tuned": 0, "reading": 0}  # groups computed anew, by kind

    def collect(row: dict) -> None:
        with lock:
            finished[0] += 1
            made[row["kind"]] += bool(row["recomputed"])
            if row["kind"] == "tuned":
                tuned[(row["scenario"], row["label"])] = row["result"]
                how = "tuned anew" if row["recomputed"] else "tuning read from the cache"
                what = f"fair comparison: {row['label']} on {row['scenario']} ({how})"
            else:
                readings[row["label"]] = row
                how = "run anew" if row["recomputed"] else "from the cache"
                what = f"which reading reproduces the paper: {row['label']} ({how})"
            progress(finished[0], len(todo), what)

    n = worker_count(len(todo), workers)
    if n == 1:
        for g in todo:
            collect(_run(g, duration))
    else:
        run_in_workers(__name__, todo, {"duration": duration}, collect, n)
    return FairComparison(tuned, readings, made["tuned"], made["reading"])


def _worker_main() -> None:
    """A worker of :func:`run_comparison`: groups on stdin (JSON), one JSON line per group out."""
    job = read_job()
    for g in job["groups"]:
        print(json.dumps(_run(g, job["duration"])), flush=True)


# ------------------------------------------------------------------ rendering
def _e(x: float | None) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.2g}"


def _gains(params: dict | None, space: list[dict] | None = None) -> str:
    """``k = v`` pairs; with ``space``, a value within 1 % (of the range) of a bound is marked †."""
    if not params:
        return "—"
    bounds = {g["field"]: GainRange(**g) for g in space or []}

    def mark(k: str, v: float) -> str:
        return " †" if k in bounds and bounds[k].at_bound(v, 0.01) else ""

    return ", ".join(f"{k} = {v:.3g}{mark(k, v)}" for k, v in params.items())


def _figures(fig: dict | None) -> str:
    if fig is None:
        return "no feasible gains found | — | —"
    if not math.isfinite(fig["objective"]):
        return "diverged | — | —"
    mark = "" if fig["feasible"] else " (outside the budgets)"
    return f"{_e(fig['objective'])}{mark} | {fig['peak_abs_u_Nm']:.3g} | {fig['max_tv_per_s']:.3g}"


def table_lines(data: FairComparison, scenario: str) -> list[str]:
    """Table 2's gains against the tuned ones, with their figures, on ``scenario``."""
    rows = ["| controller | gains | max \\|e\\| after 1 s (rad) | peak \\|u\\| (N m) | TV(u)/s (N m/s) |",
            "|---|---|---|---|---|"]  # fmt: skip
    for label, _, _ in CONTROLLERS:
        r = data.tuned[(scenario, label)]
        rows.append(
            f"| {label}, Table 2 | {_gains(r['baseline']['params'])} | {_figures(r['baseline'])} |"
        )
        best = r["best"]
        gains = _gains(best["params"] if best else None, r["space"])
        rows.append(f"| {label}, tuned | {gains} | {_figures(best)} |")
    return rows


def _best(data: FairComparison, scenario: str, label: str) -> float | None:
    best = data.tuned[(scenario, label)]["best"]
    return best["objective"] if best else None


def verdict(data: FairComparison) -> list[str]:
    """The section's computed verdicts."""
    lines = []
    for sc in SCENARIOS:
        own = _best(data, sc, PROPOSED)
        others = {lb: _best(data, sc, lb) for lb in ("RBFNN-SMC", "RBFNN-TSMC")}
        measured = {lb: x for lb, _, _ in CONTROLLERS if (x := _best(data, sc, lb)) is not None}
        top = min(measured, key=measured.get) if measured else None
        if own is None:
            text = f"On `{sc}`, tuning found no feasible gains for {PROPOSED}."
        else:
            beats = [lb for lb, x in others.items() if x is None or own < x]
            holds = len(beats) == len(others)
            text = (f"On `{sc}`, tuned, {PROPOSED} reaches {_e(own)} rad against RBFNN-SMC "
                    f"{_e(others['RBFNN-SMC'])} and RBFNN-TSMC {_e(others['RBFNN-TSMC'])}: the paper's "
                    f"\"better than both\" **{'holds' if holds else 'does not hold'}** under fair tuning.")  # fmt: skip
        if top:
            text += f" The most accurate tuned law is **{top}** ({_e(measured[top])} rad)."
        lines.append(text)
    paper = {lb: x for lb, _, _ in CONTROLLERS if (x := _best(data, "paper", lb)) is not None}
    reach = [lb for lb, x in paper.items() if x <= PAPER_ERROR]
    lines.append(
        f"Under the paper's conditions (`paper`), within {TORQUE_LIMIT_NM:g} N m and "
        f"{TV_LIMIT_NM_S:g} N m/s, " + (f"{', '.join(reach)} reach {PAPER_ERROR:g} rad."
        if reach else f"no controller reaches {PAPER_ERROR:g} rad: the best tuned error is "
        f"{_e(min(paper.values())) if paper else '—'} rad.")
    )  # fmt: skip
    return lines


def sensitivity_lines(data: FairComparison) -> list[str]:
    """Elasticities ``(g / J) dJ/dg`` of the surrogate at the tuned gains on ``smooth-friction``."""
    rows = ["| controller | (g / J) dJ/dg at the tuned gains, by AD (J = ∫ \\|e\\|² dt after 1 s) |",
            "|---|---|"]  # fmt: skip
    for label, _, _ in CONTROLLERS:
        s = data.tuned[("smooth-friction", label)].get("sensitivity")
        if not s:
            rows.append(f"| {label} | not measured: no feasible tuned gains |")
            continue
        if not s["disagreement"] <= GRADIENT_AGREEMENT:
            rows.append(f"| {label} | not measured: AD and central differences disagree "
                        f"(×{s['disagreement']:.2g}); the run crosses kinks of the law |")  # fmt: skip
            continue
        order = np.argsort(-np.abs(s["elasticity"]))
        cells = ", ".join(f"{s['names'][k]} {s['elasticity'][k]:+.2g}" for k in order)
        rows.append(f"| {label} | {cells} (AD = FD within {s['disagreement']:.1g}) |")
    return rows


def reading_lines(data: FairComparison) -> list[str]:
    """The readings' matrix: max end-effector and joint error after 4 s."""
    rows = ["| disturbance as | friction as | surface | max \\|P − P_d\\| after 4 s (m) | max \\|e\\| after 4 s (rad) | within the paper's 1e-6 m |",
            "|---|---|---|---|---|---|"]  # fmt: skip
    for label, d, f, s in READINGS:
        r = data.readings[label]
        if r["diverged_at_s"] is not None:
            ee, joint, ok = f"diverged at {r['diverged_at_s']:.3g} s", "—", "no"
        elif r["max_ee_error_m"] is None:
            ee, joint, ok = f"not measured: the run ends at {r['horizon_s']:g} s", "—", "—"
        else:
            ee, joint = _e(r["max_ee_error_m"]), _e(r["max_joint_error_rad"])
            ok = "yes" if r["max_ee_error_m"] <= PAPER_ERROR else "no"
        rows.append(f"| {d} | {f} | {s} | {ee} | {joint} | {ok} |")
    return rows


def reading_verdict(data: FairComparison) -> str:
    """Which readings, if any, give the paper's accuracy."""
    measured = {lb: r for lb, r in data.readings.items() if r["max_ee_error_m"] is not None}
    if not measured:
        return f"Not measured: the runs end before {READING_AFTER_S:g} s."
    come_out = [lb for lb, r in measured.items() if r["max_ee_error_m"] <= PAPER_ERROR]
    best = min(measured, key=lambda lb: measured[lb]["max_ee_error_m"])
    if come_out:
        return (f"The paper's 1e-6 m comes out under: {'; '.join(come_out)}. "
                f"The closest reading is {best} ({_e(measured[best]['max_ee_error_m'])} m).")  # fmt: skip
    return (f"**No reading** gives the paper's 1e-6 to 1e-7 m: the closest is {best}, at "
            f"{_e(measured[best]['max_ee_error_m'])} m.")  # fmt: skip


def arithmetic_line(records: Iterable[dict]) -> str:
    """What rounded the searches' runs, read off tuning ``records`` (``TuningResult.to_json()``
    dicts: their ``provenance``), and why it matters: a search amplifies rounding, so another
    arithmetic can end elsewhere."""
    named = [r["provenance"].get("arithmetic") for r in records]
    unnamed = sum(not a for a in named)
    if unnamed == len(named):
        first = "The tuning records do not name the arithmetic their runs took."
    else:
        tail = f"; {unnamed} of {len(named)} records name none" if unnamed else ""
        first = (f"The searches' runs took the {' and the '.join(sorted(set(filter(None, named))))} "
                 f"arithmetic (each record's `provenance.arithmetic`{tail}).")  # fmt: skip
    return (f"{first} The SIMD lanes round glibc's vector functions a few ulp "
            "apart from the scalar path's, and the search's selections amplify that: on another "
            "arithmetic (another CPU, or `FIVEBAR_SMC_LANES=off`) a law can end at other tuned "
            "gains, so compare tuned rows made on the same one (DESIGN §14).")  # fmt: skip


def render(data: FairComparison, duration: float | None) -> list[str]:
    """The two sections' Markdown lines."""
    horizon = f"{duration:g} s" if duration else "10 s"
    lines = ["## A fair comparison", "",
             f"Every law tuned the same way (`fivebar-smc tune`): differential evolution, seed {SEED}, "
             f"{BUDGET} simulations of {horizon} each, {POPULATION} runs per generation per gain, over "
             f"its declared space (DESIGN §14), minimising the max joint error after 1 s subject to "
             f"peak |u| ≤ {TORQUE_LIMIT_NM:g} N m and TV(u)/s ≤ {TV_LIMIT_NM_S:g} N m/s (a diverged "
             "run is infeasible). Table 2's gains are shown with their figures under the same "
             "measure; outside the budgets they are marked. † marks a tuned gain at a bound of "
             "the space: the search wanted more, so that law's figure is what these bounds allow.",
             "", arithmetic_line(data.tuned.values()), ""]  # fmt: skip
    for sc in SCENARIOS:
        lines += [f"### `{sc}`", "", *table_lines(data, sc), ""]
    lines += ["**Verdict (computed).**", "", *(f"- {x}" for x in verdict(data)), "",
              "**Which gains matter** (on `smooth-friction`, at the tuned gains; a gradient by CasADi's "
              "reverse mode through the rollout, checked in this run against central differences with "
              f"a relative step of 1e-6 and shown where they agree within {GRADIENT_AGREEMENT:g}):",
              "", *sensitivity_lines(data), ""]  # fmt: skip
    lines += ["## Which reading reproduces the paper", "",
              "The proposed law at Table 2's gains on `paper`, under each reading of the paper's "
              "ambiguous units (DESIGN §10): the 2 N m step and the friction coefficients as torques "
              "(through M⁻¹) or as accelerations added to θ̈ (the d of the paper's form (1)), on the "
              "printed surface or the full-order one.", "", *reading_lines(data), "",
              f"**Verdict (computed).** {reading_verdict(data)}", ""]  # fmt: skip
    return lines


if __name__ == "__main__":
    _worker_main()
