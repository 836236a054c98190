"""The report's section "Long horizons": every law over 1000 s, the drift of the adaptive
estimates, and the standard remedies for it (DESIGN §16).

Each row is one run of :data:`HORIZON_S` seconds at the scenario's 1 ms RK4 step, keeping
every :data:`SAVE_EVERY`-th sample (so its memory stays bounded), and the same law's 10 s
run for the figures the rest of the report reads. Rows are cached, keyed by the
controller, the scenario, the horizon, the simulation's sources and the library versions,
so a warm report recomputes none.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, replace

import numpy as np

from ..controllers import Adaptation, controller_record, make_controller
from ..errors import TheoryWarning
from ..sim.experiment import run_experiment
from ..sim.integration import Integration
from ..sim.scenario import BUILTIN, scenario_record
from .laws import ALL_LAWS as LAWS
from .laws import PAPER_LAWS
from .progress import ProgressFn, no_progress
from .report_tables import fmt, metric_row
from .stage_cache import cached_record
from .workers import read_job, run_rows

#: The long horizon (s), the samples kept (every SAVE_EVERY-th of the 1 ms grid) and the
#: tail over which the final control is measured (s).
HORIZON_S, SAVE_EVERY, TAIL_S = 1000.0, 10, 100.0
SCENARIOS = ("nominal", "paper")
#: The law the remedies are tried on (the paper's, with the surface whose sliding dynamics
#: are stable) and each remedy at its documented setting (DESIGN §16).
PROPOSED = "IFOTSMC full-order"
REMEDIES = (
    ("sigma-modification, sigma = 0.1 /s", Adaptation(sigma=0.1, every_term=True)),
    ("e-modification, nu = 0.01 s²/rad", Adaptation(e_mod=1e-2, every_term=True)),
    ("dead zone, no adaptation while |s| ≤ 10 rad/s²", Adaptation(dead_zone=10.0, every_term=True)),
    ("projection, Π̂ ≤ 2000 rad/s³ and ‖θ̂‖ ≤ 50", Adaptation(gain_bound=2e3, weight_bound=50.0, every_term=True)),
    ("decreasing gain inside the band |s| < 10 rad/s²", Adaptation(band=10.0, every_term=True)),
)  # fmt: skip
AS_PRINTED = "as printed"
#: An estimate still grows at the end of a run when its fitted rate over the last quarter
#: is positive and it rose by more than this share over that quarter.
STILL_GROWING = 0.1
#: Points of each estimate's history kept for the figure.
SERIES_POINTS = 1000
#: The format of a cached row: a change in what a row holds invalidates it.
CACHE_FORMAT = 2


@dataclass(frozen=True)
class Section:
    """The section's rows, ``rows[(law, remedy, scenario)]`` (see :func:`long_row`), their
    horizon (s) and how many were recomputed."""

    rows: dict[tuple[str, str, str], dict]
    horizon_s: float
    recomputed: int


def groups() -> list[list[str]]:
    """Every row's ``[law, remedy, scenario]``, in the order a worker beside the report runs
    them: the remedies and the laws the report's own runs do not build first, so that by the
    time the worker reaches the others their compiled rollouts are in the cache (a rollout
    is compiled by its structure, whatever its horizon)."""
    remedies = [[PROPOSED, label] for label, _ in REMEDIES]
    built_by_the_report = {label for label, _, _ in PAPER_LAWS}
    laws = sorted(([label, AS_PRINTED] for label, _, _ in LAWS),
                  key=lambda g: g[0] in built_by_the_report)  # fmt: skip
    return [[*g, sc] for g in remedies + laws for sc in SCENARIOS]


def _controller(law: str, remedy: str):
    _, name, surface = next(c for c in LAWS if c[0] == law)
    extra = {} if remedy == AS_PRINTED else {"adaptation": dict(REMEDIES)[remedy]}
    return make_controller(name, surface=surface, **extra)


def _fit_rate(t: np.ndarray, x: np.ndarray) -> float | None:
    """Least-squares slope of ``x(t)`` (per s); None where ``x`` is not finite throughout."""
    if len(t) < 2 or not np.isfinite(x).all():
        return None
    return float(np.polyfit(t - t[0], x, 1)[0])


def _estimates(r) -> dict[str, np.ndarray]:
    """The adaptive estimates a run reports: ``Pi_hat`` (largest over the joints) and
    ``theta_hat_norm``, where the law has them (not NaN)."""
    out = {}
    if np.isfinite(r.Pi_hat).any():
        out["Pi_hat"] = np.max(r.Pi_hat, axis=1)
    if np.isfinite(r.theta_hat_norm).any():
        out["theta_hat_norm"] = np.asarray(r.theta_hat_norm, float)
    return out


def _tail(horizon_s: float) -> float:
    """The tail measured at the end of a run: :data:`TAIL_S`, or a tenth of a shorter horizon."""
    return min(TAIL_S, horizon_s / 10)


def long_row(r, short, horizon_s: float = HORIZON_S) -> dict:
    """The figures of one long run ``r`` and its 10 s run ``short``, JSON-ready.

    ``rate`` is each estimate's fitted rate over the run (per s) and ``late_rate`` over its
    last quarter; ``half``, ``late`` and ``end`` its value half-way, three quarters of the way
    and at the end; ``peak_u_tail`` and
    ``tv_per_s_tail`` the largest ``|u|`` (N m) and TV(u)/s (N m/s, mean over the joints)
    over the last :data:`TAIL_S` s that ran (a tenth of a shorter ``horizon_s``), at the kept samples (every 10 ms: a lower
    bound on the 1 ms signal's); ``series`` each estimate at up to :data:`SERIES_POINTS`
    times, for the figure; ``short`` the 10 s run's :func:`metric_row`.
    """
    t = r.t
    tail = t >= t[-1] - _tail(horizon_s)
    quarter = t >= t[0] + 0.75 * (t[-1] - t[0])
    step = max(1, len(t) // SERIES_POINTS)
    row = {"left_at_s": r.diverged_at_s, "reason": r.divergence_reason, "ran_s": float(t[-1]),
           "peak_u_tail": float(np.max(np.abs(r.u[tail]))),
           "tv_per_s_tail": float(np.mean(np.abs(np.diff(r.u[tail], axis=0)).sum(axis=0))
                                  / max(t[tail][-1] - t[tail][0], 1e-12)),
           "estimates": {}, "series": {"t": t[::step].tolist()}, "short": metric_row(short)}  # fmt: skip
    for name, x in _estimates(r).items():
        row["estimates"][name] = {"rate": _fit_rate(t, x), "late_rate": _fit_rate(t[quarter], x[quarter]),
                                  "half": float(x[len(x) // 2]),
                                  "late": float(x[quarter][0]), "end": float(x[-1])}  # fmt: skip
        row["series"][name] = x[::step].tolist()
    return row


def _row(law: str, remedy: str, scenario: str, horizon_s: float) -> tuple[dict, bool]:
    controller = _controller(law, remedy)
    short_sc = BUILTIN[scenario]
    long_sc = replace(short_sc, duration_s=horizon_s)
    parts = {"controller": controller_record(controller), "scenario": scenario_record(long_sc),
             "save_every": SAVE_EVERY, "tail_s": TAIL_S, "format": CACHE_FORMAT}  # fmt: skip

    def compute() -> dict:
        long = run_experiment(controller, long_sc, integration=Integration(save_every=SAVE_EVERY),
                              on_divergence="return")  # fmt: skip
        short = run_experiment(controller, short_sc, on_divergence="return")
        return long_row(long, short, horizon_s)

    return cached_record("long-horizon", parts, compute)


def run_group(group: list, horizon_s: float = HORIZON_S) -> dict:
    """One row: ``group = [law, remedy, scenario]`` -> ``{"group", "row", "built"}``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)  # the report lists them elsewhere
        row, built = _row(*group, horizon_s)
    return {"group": group, "row": row, "built": built}


def run_section(
    horizon_s: float = HORIZON_S, *, progress: ProgressFn = no_progress, workers: int = 0
) -> Section:
    """Run (or load) every row of the section.

    Parameters
    ----------
    horizon_s : float
        The long horizon (s); the report's is :data:`HORIZON_S`, a short report's shorter.
    progress : callable (k, n, what), optional
        Called as each row is done.
    workers : int
        0 (default): in this process; more: in that many worker interpreters (CasADi graphs
        may not be built from two threads; one worker keeps the 1000 s path, sampled once,
        for every row).
    """
    # Its one worker runs at the caller's priority: its rows, one after another, are the
    # report's other critical path (they ended a cold report alone on a core when the worker
    # yielded to every other one).
    rows, built = run_rows(__name__, groups(), {"horizon_s": horizon_s},
                           lambda group: run_group(group, horizon_s),
                           lambda g: f"long horizons: {g[0]} ({g[1]}) on {g[2]}", progress, workers,
                           niceness=0)  # fmt: skip
    return Section(rows, horizon_s, built)


def run_count() -> int:
    """Rows the section makes (or loads): each a long run and a 10 s run."""
    return len(groups())


def still_growing(estimate: dict) -> bool:
    """Whether an estimate was still growing at the end of its run (see :data:`STILL_GROWING`)."""
    rate, late, end = estimate["late_rate"], estimate["late"], estimate["end"]
    return rate is not None and rate > 0 and end > (1 + STILL_GROWING) * abs(late)


def bounded_verdict(section: Section, remedy: str = AS_PRINTED) -> tuple[str, str]:
    """Theorem 3's claim that the estimates stay bounded, for the proposed law with
    ``remedy``: ``(verdict, evidence)``, computed from its rows on every scenario."""
    evidence, broken = [], False
    for sc in SCENARIOS:
        row = section.rows[(PROPOSED, remedy, sc)]
        growing = [n for n, e in row["estimates"].items() if still_growing(e)]
        left = row["left_at_s"]
        broken |= bool(growing) or left is not None
        parts = [
            f"left the workspace at {left:.1f} s" if left is not None else "tracked to the end"
        ]
        parts += [f"{_name(n)} still growing at {fmt(row['estimates'][n]['late_rate'])}/s "
                  f"(from {fmt(row['estimates'][n]['late'])} at three quarters of the run to "
                  f"{fmt(row['estimates'][n]['end'])})"
                  for n in growing]  # fmt: skip
        evidence.append(f"`{sc}`: " + ", ".join(parts))
    verdict = "does not hold" if broken else f"holds over {section.horizon_s:g} s"
    return verdict, "; ".join(evidence)


def _name(estimate: str) -> str:
    return {"Pi_hat": "Π̂", "theta_hat_norm": "‖θ̂‖"}[estimate]


def _estimate_cells(row: dict) -> list[str]:
    cells = []
    for name in ("Pi_hat", "theta_hat_norm"):
        e = row["estimates"].get(name)
        cells.append("—" if e is None else
                     f"{fmt(e['end'])} ({fmt(e['rate'])}/s{', growing' if still_growing(e) else ''})")  # fmt: skip
    return cells


def _cell(text: str) -> str:
    """Text for a Markdown table cell: its bars escaped."""
    return text.replace("|", "\\|")


def table_lines(section: Section, rows: list[tuple[str, str]]) -> list[str]:
    """The Markdown table of ``(law, remedy)`` rows on every scenario."""
    T, tail = f"{section.horizon_s:g} s", f"last {_tail(section.horizon_s):g} s"
    lines = [f"| law | adaptation | scenario | over {T} | Π̂ at the end (rate fitted over the run) "
             f"| ‖θ̂‖ at the end (rate) | peak \\|u\\|, {tail} (N m) | TV(u)/s, {tail} (N m/s) "
             "| 10 s run: max joint error [1, 3) s / after the disturbance (rad) | 10 s run: TV(u)/s |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for law, remedy in rows:
        for sc in SCENARIOS:
            row = section.rows[(law, remedy, sc)]
            left = row["left_at_s"]
            over = "tracked to the end" if left is None else f"left the workspace at {left:.1f} s"
            short = row["short"]
            ten = ("diverged at " + fmt(short["diverged_at_s"]) + " s"
                   if short["diverged_at_s"] is not None
                   else f"{fmt(short['steady_joint'])} / {fmt(short['disturbed_joint'])}")  # fmt: skip
            lines.append(f"| {law} | {_cell(remedy)} | `{sc}` | {over} | " + " | ".join(_estimate_cells(row))
                         + f" | {fmt(row['peak_u_tail'])} | {fmt(row['tv_per_s_tail'])} | {ten} "
                         f"| {fmt(short['tv_per_s'])} |")  # fmt: skip
    return lines


def render(section: Section, figure: str) -> list[str]:
    """The section's Markdown lines (``figure``: the path of :func:`figures.long_horizons`)."""
    verdict, evidence = bounded_verdict(section)
    remedied = [(label, *bounded_verdict(section, label)) for label, _ in REMEDIES]
    return [
        "## Long horizons",
        "",
        f"Every law ran {section.horizon_s:g} s (the paper shows 10 s) on `nominal` and `paper`, at the "
        f"same 1 ms RK4 step, keeping every {SAVE_EVERY}th sample (`fivebar-smc simulate --duration "
        f"{section.horizon_s:g} --save-every {SAVE_EVERY}`). The paper's laws adapt by pure integration, "
        "Π̂' = γ⁻¹|s| (25) and θ̂' = κ⁻¹Ψsᵀ (26): wherever s is not exactly zero the estimates move, "
        "and Π̂ can only grow (DESIGN §16). Each estimate's rate is a least-squares slope over the run; "
        f"one is *growing* when its slope over the run's last quarter is positive and it rose by more than "
        f"{STILL_GROWING:.0%} over that quarter. The last columns measure the law's 10 s run as "
        "the rest of the report does, so the reader sees what a remedy costs in accuracy and chattering. "
        "The control figures of the long run are read at the kept samples (every 10 ms): lower bounds on "
        "the 1 ms signal's.",
        "",
        *table_lines(section, [(label, AS_PRINTED) for label, _, _ in LAWS]),
        "",
        f"![long horizons]({figure})",
        "",
        f"**Theorem 3 (the estimates stay bounded), computed for {PROPOSED} as printed: {verdict}.** "
        f"{evidence}.",
        "",
        f"### The standard remedies, on {PROPOSED}",
        "",
        "Each is an option of every adaptive law (`--set adaptation.sigma=0.1` …, off by default; "
        "`toolbox/controllers/adaptation.py`), at the setting in the table:",
        "",
        *table_lines(section, [(PROPOSED, label) for label, _ in REMEDIES]),
        "",
        *(f"- {label}: boundedness **{v}**; {ev}." for label, v, ev in remedied),
        "",
    ]


def _worker_main() -> None:
    """A worker of :func:`run_section`: groups on stdin (JSON), one JSON line per group out."""
    job = read_job()
    for group in job["groups"]:
        print(json.dumps(run_group(group, job["horizon_s"])), flush=True)


if __name__ == "__main__":
    _worker_main()
