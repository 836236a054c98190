"""The report's studies beyond the five-bar (issue 25, item 6): on the 3R arm and on the
paper's five-bar stood upright, a seeded Monte-Carlo sweep of the proposed law over the
mechanism's default uncertainty and a tuned comparison of three laws, computed as the
five-bar's are (DESIGN §15).

The sweep is :func:`~fivebar_smc.toolbox.studies.sweep.run_sweep` (lanes where the machine
has them) of the full-order IFOTSMC, :data:`SWEEP_SAMPLES` samples, seed :data:`SEED`; the
tuning is :func:`~fivebar_smc.toolbox.studies.tuning.tune` with the five-bar's objective,
search, seed, population and budget (:mod:`~fivebar_smc.toolbox.app.fair_comparison`), each
law over its declared space, under a motor limit that can hold the mechanism against its
gravity (:data:`TORQUE_LIMITS_NM`). Both run on each mechanism's ``paper friction``
condition (no disturbance step; the sweep draws one, DESIGN §7).

Each study is cached, keyed by everything it is made from (law, scenario with the
description's whole text, the mechanism's functions, samples or settings, space, budget,
seed, population, the simulation's sources, the libraries' versions), so a warm report
recomputes none; the groups run in one worker process
(:mod:`~fivebar_smc.toolbox.app.workers`) beside the report's other stages.
"""

from __future__ import annotations

import json
import math
import threading
import warnings
from dataclasses import asdict, dataclass, replace

from fivebar_smc.derivation.description_files import description_text

from ..controllers import controller_record, make_controller
from ..controllers.gains import search_space
from ..errors import TheoryWarning
from ..sim.desired_path import Trajectory
from ..sim.run_setup import scenario_mechanism
from ..sim.scenario import BUILTIN, Scenario, scenario_record
from ..studies.sweep import run_sweep
from ..studies.tuning import TuningSettings, tune
from . import fair_comparison as fair
from .progress import ProgressFn, no_progress
from .report_tables import ci_text
from .stage_cache import cached_record
from .workers import read_job, run_in_workers

#: The paper's five-bar stood upright: its description with gravity along -y (m/s²) (the
#: text the tests' upright five-bar has, so that they share its derived functions).
UPRIGHT_FIVE_BAR = description_text("five-bar")[0].replace(
    'name = "five-bar"', 'name = "upright"\ngravity_m_s2 = [0.0, -9.81]'
)
#: The upright five-bar's path: joint sinusoids of 0.2 rad at 0.25 Hz about the angles of the
#: paper's circle centre (0.066, 0.17) m (rad), spanning about what the circle spans. A path
#: in joint space, because the circle on this closed chain is sampled through its numeric
#: inverse kinematics compiled to C, a build of about 30 s CPU that no other stage shares.
UPRIGHT_PATH = Trajectory(kind="joint", offset_rad=(2.4638, 0.6778), amplitude_rad=(0.2,),
                          frequency_hz=(0.25,))  # fmt: skip
#: The mechanisms: label -> the scenario changes of its ``paper friction`` condition. The arm
#: follows the other mechanisms' section's circle (whose compiled path that section builds);
#: the upright five-bar :data:`UPRIGHT_PATH`; each starts on its path.
CASES = {
    "three-link-arm": {"mechanism": "three-link-arm",
                       "trajectory": Trajectory(kind="circle", centre_m=(0.4, 0.1), radius_m=0.05,
                                                rate_rad_s=1.0)},
    "upright five-bar": {"mechanism": "upright.toml", "mechanism_text": UPRIGHT_FIVE_BAR,
                         "trajectory": UPRIGHT_PATH},
}  # fmt: skip
#: The laws compared: (label, controller name, surface); the first is swept.
LAWS = (("IFOTSMC full-order", "ifotsmc", "full-order"), ("RBFNN-SMC", "smc", None),
        ("RBFNN-TSMC", "tsmc", None))  # fmt: skip
SWEEP_SAMPLES = 200
SEED = fair.SEED
#: The motor limit a law is tuned under (N m). The five-bar's 5 N m cannot hold the arm: its
#: gravity torque at the shoulder, stretched horizontal, is sum m_i g d_i = 7.3 N m, so the
#: arm gets a 10 N m motor. The upright five-bar's gravity needs under 4 N m at the paper's gains.
TORQUE_LIMITS_NM = {"three-link-arm": 10.0, "upright five-bar": fair.TORQUE_LIMIT_NM}
#: A tuned law is named the winner where its error is below the next one's by more than this
#: factor; closer, the laws are "not distinguished" (the search's spread over its seed is not
#: measured here, so a small lead is not taken for a difference).
DISTINCT_RATIO = 1.25
#: The layout of a cached record; part of its key, so a new layout never reads an old one.
CACHE_FORMAT = 1


def scenario(case: str, duration: float | None = None) -> Scenario:
    """The ``paper friction`` scenario of ``case`` (:data:`CASES`): ``nominal`` with the
    paper's friction (39), over ``duration`` (s; default the scenario's 10 s)."""
    base = replace(BUILTIN["nominal"], friction=BUILTIN["paper"].friction,
                   name=f"{case} paper friction", **CASES[case])  # fmt: skip
    return replace(base, duration_s=duration) if duration else base


def settings(case: str) -> TuningSettings:
    """The tuning settings of ``case``: the five-bar's, with the case's motor limit."""
    return replace(fair.settings(), torque_limit_Nm=TORQUE_LIMITS_NM[case])


def _controller(label: str):
    _, name, surface = next(law for law in LAWS if law[0] == label)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)  # Table 2's mu2 = 0.6, reported in §5
        return make_controller(name, surface=surface)


def _parts(controller, sc: Scenario, **parts) -> dict:
    return {"controller": controller_record(controller), "scenario": scenario_record(sc),
            "format": CACHE_FORMAT, "mechanism": scenario_mechanism(sc).functions_key(), **parts}  # fmt: skip


def sweep_group(case: str, duration: float | None, samples: int = SWEEP_SAMPLES) -> dict:
    """The proposed law's sweep on ``case``, from the cache or anew (``recomputed`` says which).

    Returns
    -------
    dict
        ``kind``, ``case``, ``recomputed`` and ``result``: ``controller``, ``samples``,
        ``seed``, ``ranges`` (``[name, low, high]`` drawn), ``summary``
        (:meth:`~fivebar_smc.toolbox.studies.sweep.SweepResult.summary`), ``wall_s``.
    """
    controller, sc = _controller(LAWS[0][0]), scenario(case, duration)
    parts = _parts(controller, sc, samples=samples, seed=SEED)

    def compute() -> dict:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TheoryWarning)
            r = run_sweep(controller, sc, samples, seed=SEED)
        return {"controller": r.controller, "samples": r.samples, "seed": r.seed,
                "ranges": r.provenance["ranges"], "summary": r.summary(), "wall_s": r.wall_s}  # fmt: skip

    result, built = cached_record("beyond-sweep", parts, compute, batches=True)
    return {"kind": "sweep", "case": case, "recomputed": built, "result": result}


def tuned_group(case: str, label: str, duration: float | None, budget: int = fair.BUDGET) -> dict:
    """Law ``label`` tuned on ``case``, from the cache or anew (``recomputed`` says which);
    ``result`` is :meth:`~fivebar_smc.toolbox.studies.tuning.TuningResult.to_json`'s."""
    controller, sc = _controller(label), scenario(case, duration)
    space = search_space(controller)
    parts = _parts(controller, sc, settings=asdict(settings(case)),
                   space=[asdict(g) for g in space], budget=budget, seed=SEED,
                   population=fair.POPULATION)  # fmt: skip

    def compute() -> dict:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TheoryWarning)
            result = tune(controller, sc, space=space, settings=settings(case), budget=budget,
                          seed=SEED, population=fair.POPULATION)  # fmt: skip
        return result.to_json()

    result, built = cached_record("beyond-tuning", parts, compute, batches=True)
    return {"kind": "tuned", "case": case, "label": label, "recomputed": built, "result": result}


def groups() -> list[dict]:
    """The studies' groups, the upright five-bar's first (its derivation is the longest step,
    and the arm's is made meanwhile by the other mechanisms' section)."""
    cases = sorted(CASES, key=lambda c: c != "upright five-bar")
    return [g for case in cases for g in ({"kind": "sweep", "case": case},
            *({"kind": "tuned", "case": case, "label": lb} for lb, _, _ in LAWS))]  # fmt: skip


def group_count() -> int:
    """How many groups (progress stages) the studies have."""
    return len(groups())


def _run(group: dict, job: dict) -> dict:
    if group["kind"] == "sweep":
        return sweep_group(group["case"], job["duration"], job["samples"])
    return tuned_group(group["case"], group["label"], job["duration"], job["budget"])


@dataclass(frozen=True)
class Studies:
    """The studies' data.

    Attributes
    ----------
    sweeps : dict of str -> dict
        ``case ->`` :func:`sweep_group`'s ``result``.
    tuned : dict of (str, str) -> dict
        ``(case, law label) ->`` the tuning result.
    sweeps_recomputed, tunings_recomputed : int
        How many were computed anew (the others came from the cache).
    """

    sweeps: dict
    tuned: dict
    sweeps_recomputed: int
    tunings_recomputed: int

    def run_count(self) -> int:
        """Simulations behind the studies: every sweep's samples and tuning's evaluations."""
        return (sum(s["samples"] for s in self.sweeps.values())
                + sum(r["evaluations"] for r in self.tuned.values()))  # fmt: skip


def run_studies(
    duration: float | None = None,
    *,
    workers: int = 1,
    progress: ProgressFn = no_progress,
    samples: int = SWEEP_SAMPLES,
    budget: int = fair.BUDGET,
) -> Studies:
    """Every group of the studies (see the module docstring).

    Parameters
    ----------
    duration : float, optional
        Horizon of every run (s); the scenarios' 10 s by default.
    workers : int
        0: in this process; more: in that many worker interpreters (default 1: one beside
        the report's other stages, which keep the other core busy).
    progress : callable ``(k, n, what)``
        Called as each group finishes, saying whether it was computed anew or read.
    samples, budget : int
        Samples of each sweep and simulations of each tuning (the report's defaults; a test
        passes smaller ones).
    """
    todo, job = groups(), {"duration": duration, "samples": samples, "budget": budget}
    sweeps, tuned, lock, finished, made = {}, {}, threading.Lock(), [0], {"sweep": 0, "tuned": 0}

    def collect(row: dict) -> None:
        with lock:
            finished[0] += 1
            made[row["kind"]] += bool(row["recomputed"])
            if row["kind"] == "sweep":
                sweeps[row["case"]] = row["result"]
                how = "swept anew" if row["recomputed"] else "from the cache"
                what = f"beyond the five-bar: sweep on {row['case']} ({how})"
            else:
                tuned[(row["case"], row["label"])] = row["result"]
                how = "tuned anew" if row["recomputed"] else "from the cache"
                what = f"beyond the five-bar: {row['label']} tuned on {row['case']} ({how})"
            progress(finished[0], len(todo), what)

    if workers == 0:
        for g in todo:
            collect(_run(g, job))
    else:
        run_in_workers(__name__, todo, job, collect, workers)
    return Studies(sweeps, tuned, made["sweep"], made["tuned"])


def _worker_main() -> None:
    """A worker of :func:`run_studies`: groups on stdin (JSON), one JSON line per group out."""
    job = read_job()
    for g in job["groups"]:
        print(json.dumps(_run(g, job)), flush=True)


# ------------------------------------------------------------------ rendering
#: A sample's steady window is its own: from 1 s to its drawn disturbance onset.
_SWEPT = (("steady_max_joint_error_rad", "max \\|e\\| from 1 s to the onset (rad)"),
          ("disturbed_max_joint_error_rad", "max \\|e\\| after the disturbance (rad)"),
          ("steady_max_ee_error_m", "max \\|P − P_d\\| from 1 s to the onset (m)"),
          ("tv_per_s", "TV(u)/s (N m/s)"))  # fmt: skip


def sweep_lines(studies: Studies) -> list[str]:
    """The sweeps' summary table: per mechanism and measure, mean, median, 95 % and max, and
    the diverged share."""
    rows = ["| mechanism | measure | mean [95 % interval] | median [95 % interval] | 95 % below [95 % interval] | max | diverged |",
            "|---|---|---|---|---|---|---|"]  # fmt: skip
    for case in CASES:
        s = studies.sweeps[case]["summary"]
        for metric, name in _SWEPT:
            st = s[metric]
            cells = (" | ".join(f"{fair._e(st.get(q))} {ci_text(st.get(f'{q}_ci'))}"
                                for q in ("mean", "p50", "p95")) + f" | {fair._e(st.get('max'))}"
                     if st.get("n") else "not measured: no run gave a finite value | — | — | —")  # fmt: skip
            rows.append(f"| {case} | {name} | {cells} | {s['diverged_fraction']:.0%} |")
    return rows


def tuned_lines(studies: Studies, case: str) -> list[str]:
    """Table 2's gains against the tuned ones on ``case``, with their figures."""
    rows = ["| controller | gains | max \\|e\\| after 1 s (rad) | peak \\|u\\| (N m) | TV(u)/s (N m/s) |",
            "|---|---|---|---|---|"]  # fmt: skip
    for label, _, _ in LAWS:
        r = studies.tuned[(case, label)]
        rows.append(f"| {label}, Table 2 | {fair._gains(r['baseline']['params'])} | "
                    f"{fair._figures(r['baseline'])} |")  # fmt: skip
        best = r["best"]
        gains = fair._gains(best["params"] if best else None, r["space"])
        rows.append(f"| {label}, tuned | {gains} | {fair._figures(best)} |")
    return rows


def verdict(studies: Studies, case: str) -> str:
    """Which tuned law tracks most closely on ``case``, or that they are not distinguished."""
    measured = {lb: b["objective"] for lb, _, _ in LAWS
                if (b := studies.tuned[(case, lb)]["best"]) and math.isfinite(b["objective"])}  # fmt: skip
    missing = [lb for lb, _, _ in LAWS if lb not in measured]
    tail = f" No feasible gains found for {', '.join(missing)}." if missing else ""
    if not measured:
        return f"On the {case}, no law has feasible tuned gains."
    order = sorted(measured, key=measured.get)
    top = order[0]
    tube = scenario(case).tracking_tube_rad
    if measured[top] > tube:
        return (f"On the {case}, no tuned law tracks: the best, {top}, leaves the "
                f"{tube:g} rad tube ({fair._e(measured[top])} rad).{tail}")  # fmt: skip
    if len(order) > 1 and measured[order[1]] <= DISTINCT_RATIO * measured[top]:
        return (f"On the {case}, {top} ({fair._e(measured[top])} rad) and {order[1]} "
                f"({fair._e(measured[order[1]])} rad) are **not distinguished** (within "
                f"×{DISTINCT_RATIO:g}).{tail}")  # fmt: skip
    lead = f", ×{measured[order[1]] / measured[top]:.3g} below {order[1]}" if len(order) > 1 else ""
    return f"On the {case}, the most accurate tuned law is **{top}** ({fair._e(measured[top])} rad{lead}).{tail}"


def render(studies: Studies, duration: float | None) -> list[str]:
    """The studies' Markdown lines, for the section "Beyond the five-bar"."""
    horizon = f"{duration:g} s" if duration else "10 s"
    ranges = "; ".join(
        f"{case}: " + ", ".join(f"{n} {lo:.3g} – {hi:.3g}" for n, lo, hi in studies.sweeps[case]["ranges"])
        for case in CASES
    )  # fmt: skip
    limits = ", ".join(f"{TORQUE_LIMITS_NM[c]:g} N m on the {c}" for c in CASES)
    # The figures as recorded with the results (a test's report runs smaller ones).
    samples = ", ".join(f"{studies.sweeps[c]['samples']}" for c in CASES)
    budgets = sorted({r["provenance"]["tuning"]["budget"] for r in studies.tuned.values()})
    lines = ["### Monte-Carlo and a tuned comparison on the 3R arm and the upright five-bar", "",
             "The paper's five-bar stood upright is its own description with "
             "`gravity_m_s2 = [0, -9.81]` (a described closed chain, derived from the text); it "
             "follows joint sinusoids of 0.2 rad at 0.25 Hz about the angles of the paper's "
             "circle centre (about the span of the circle, whose sampling through this chain's "
             "numeric inverse kinematics would add a 30 s C build), the arm the circle above, "
             "each from a start on its path. Both mechanisms run their "
             "`paper friction` condition (`nominal` with the paper's friction (39)).", "",
             f"**Monte-Carlo** (`fivebar-smc sweep`, seed {SEED}, the mechanism's default ranges: "
             f"±10 % on every parameter that fixes neither the kinematics nor gravity, and the "
             f"friction and disturbance spans; {ranges}): {samples} samples of {horizon} of "
             f"{LAWS[0][0]} at Table 2's gains (in the order of the table).", "", *sweep_lines(studies), "",
             f"**Tuned comparison**, as the five-bar's (`fivebar-smc tune`: differential "
             f"evolution, seed {SEED}, {' or '.join(map(str, budgets))} simulations of {horizon}, {fair.POPULATION} "
             f"runs per generation per gain, each law over its declared space, the max joint error "
             f"after 1 s minimised under TV(u)/s ≤ {fair.TV_LIMIT_NM_S:g} N m/s), with a motor of "
             f"{limits}: the five-bar's 5 N m cannot hold the arm, whose gravity torque at the "
             f"shoulder reaches 7.3 N m. † marks a tuned gain at a bound of its space. A law "
             f"is named the winner where its error is below the next by more than ×"
             f"{DISTINCT_RATIO:g}. {fair.arithmetic_line(studies.tuned.values())}", ""]  # fmt: skip
    for case in CASES:
        lines += [f"#### {case}", "", *tuned_lines(studies, case), ""]
    lines += ["**Verdict (computed).**", "", *(f"- {verdict(studies, c)}" for c in CASES), ""]
    return lines


if __name__ == "__main__":
    _worker_main()
