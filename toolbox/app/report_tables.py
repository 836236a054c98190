"""The metrics table the reproduction report prints, one row per run, shared by its sections
(the paper's experiment and the runs beyond the five-bar)."""

from __future__ import annotations

import numpy as np

from fivebar_smc.analysis.chatter import chattering
from fivebar_smc.analysis.intervals import IntervalError, compare_means, describe
from fivebar_smc.analysis.signals import SignalError
from fivebar_smc.analysis.summary import summarize
from fivebar_smc.analysis.tracking import (
    TRACKING_TUBE_RAD,
    WINDOWS,
    tracking_errors,
    tracking_lost_at,
)

from ..studies.sweep import paired_figures
from . import figures as figs

#: Chattering is measured in the steady window, away from the start and the disturbance.
CHATTER_WINDOW = (1.0, 3.0)
#: The report measures every scenario in the paper's windows (:data:`WINDOWS`), ``nominal``
#: too, so that rows of different scenarios compare: re-reaching is timed from this onset.
REPORT_ONSET_S = WINDOWS["disturbed"][0]


def report_metrics(r) -> dict:
    """:func:`~fivebar_smc.analysis.summary.summarize` of run ``r`` in the report's windows
    (the disturbance onset :data:`REPORT_ONSET_S` whatever the scenario)."""
    return summarize(r, disturbance_onset_s=REPORT_ONSET_S)


def fmt(x, unit: str = "") -> str:
    """A figure as the report prints it: 3 significant digits, "—" for none, yes/no."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{x:.3g}{unit}"


def window_max(r, key: str, window: str, windows: dict = WINDOWS) -> float | None:
    """The largest joint error (``key="joint"``, rad) or end-effector error (``"ee"``, m) of
    run ``r`` in a window of :func:`~fivebar_smc.analysis.tracking.tracking_errors` (of
    ``windows``; default the report's own, :data:`~fivebar_smc.analysis.tracking.WINDOWS`);
    None where it cannot be measured."""
    w = tracking_errors(r, windows=windows)[window]
    v = max(w.max_joint_error_rad) if key == "joint" else w.max_ee_error_m
    return None if v is None or not np.isfinite(v) else float(v)


def lost_at(r) -> float | None:
    """When run ``r`` lost tracking (s; None: it did not, or too few samples to say), in the
    tube its scenario set (:func:`~fivebar_smc.analysis.tracking.tracking_lost_at`)."""
    tube = (r.provenance or {}).get("scenario", {}).get("tracking_tube_rad", TRACKING_TUBE_RAD)
    try:
        return tracking_lost_at(r, tube_rad=tube)
    except SignalError:
        return None


def metric_row(r, m: dict | None = None) -> dict:
    """The figures of one run for :func:`metrics_lines`, JSON-ready (``m``: its
    :func:`report_metrics`, computed when omitted)."""
    m = m if m is not None else report_metrics(r)
    ch = chattering(r, window=figs.chattering_window(r, CHATTER_WINDOW))
    reach = [x for x in m["reaching_time_s"] if x is not None]
    rereaching = m.get("rereaching_time_s") or []  # none without a disturbance
    rereach = [x for x in rereaching if x is not None]
    return {
        "diverged_at_s": r.diverged_at_s,
        "lost_at_s": lost_at(r),
        "steady_joint": window_max(r, "joint", "steady"),
        "disturbed_joint": window_max(r, "joint", "disturbed"),
        "steady_ee": window_max(r, "ee", "steady"),
        "tv_per_s": float(np.mean(ch.tv_per_s)),
        "hf_fraction": float(max(ch.hf_power_fraction)),
        "max_step": float(max(ch.max_step_jump)),
        "reaching_s": max(reach) if len(reach) == len(m["reaching_time_s"]) else "not reached",
        "rereaching_s": max(rereach) if rereach and len(rereach) == len(rereaching) else None,
        "lyapunov_bound_holds": m["lyapunov"]["bound_holds"],
    }


def metrics_lines(rows: list[tuple[str, str, dict]]) -> list[str]:
    """The Markdown table of ``(scenario, controller, metric_row)`` rows."""
    head = ("| scenario | controller | diverged at (s) | tracking lost at (s) | steady max abs(e) (rad) "
            "| after-disturbance max abs(e) (rad) "
            "| steady max abs(P−Pd) (m) | TV(u)/s (N m/s) | power ≥ 50 Hz | largest step of u (N m) "
            "| reaching (s) | re-reaching (s) | V̇ ≤ −ϖ·abs(s) holds |")  # fmt: skip
    lines = [head, "|" + "---|" * 13]
    for sc, lb, row in rows:
        reach = row["reaching_s"]
        lines.append(
            f"| {sc} | {lb} | {fmt(row['diverged_at_s'])} | {fmt(row['lost_at_s'])} "
            f"| {fmt(row['steady_joint'])} "
            f"| {fmt(row['disturbed_joint'])} | {fmt(row['steady_ee'])} | {fmt(row['tv_per_s'])} "
            f"| {fmt(row['hf_fraction'])} | {fmt(row['max_step'])} "
            f"| {reach if isinstance(reach, str) else fmt(reach)} | {fmt(row['rereaching_s'])} "
            f"| {fmt(row['lyapunov_bound_holds'])} |"
        )
    return lines


def ci_text(ci: list[float] | None, unit: str = "") -> str:
    """A 95 % interval as the report prints it, "—" where it could not be computed."""
    return "—" if ci is None else f"[{fmt(ci[0])}, {fmt(ci[1])}]{unit}"


def sweep_comparison_lines(
    sweeps: dict[str, object], metric: str, unit: str, what: str = ""
) -> list[str]:
    """The laws' sweeps compared on ``metric``: each law's mean, median and 95 % quantile with
    their 95 % intervals, then each pair's difference of means and computed verdict.

    Parameters
    ----------
    sweeps : dict of str -> SweepResult
        By law's label, in the order to print.
    metric : str
        One of the sweep's metrics (``steady_max_joint_error_rad`` …).
    unit : str
        Its unit, for the header.
    what : str
        The metric in words for the header (default: its name). Lower is taken as better.
    """
    lines = [f"| law | samples | mean {what or metric} ({unit}) [95 % CI] | median [95 % CI] | p95 [95 % CI] |",
             "|---|---|---|---|---|"]  # fmt: skip
    for label, sw in sweeps.items():
        st = describe(sw.metric(metric), seed=sw.seed)
        if not st["n"]:
            lines.append(f"| {label} | 0 of {sw.samples} measured | — | — | — |")
            continue
        lines.append(f"| {label} | {st['n']} of {sw.samples} | {fmt(st['mean'])} {ci_text(st['mean_ci'])} "
                     f"| {fmt(st['p50'])} {ci_text(st['p50_ci'])} | {fmt(st['p95'])} {ci_text(st['p95_ci'])} |")  # fmt: skip
    labels = list(sweeps)
    pairs = [(x, y) for i, x in enumerate(labels) for y in labels[i + 1 :]]
    if not pairs:
        return lines
    lines += ["", f"| A vs B | pairs | mean(A) − mean(B) ({unit}) [95 % CI] | intervals of the means overlap "
                  "| verdict (lower is better) |", "|---|---|---|---|---|"]  # fmt: skip
    for x, y in pairs:
        va, vb, paired = paired_figures(sweeps[x], sweeps[y], metric)
        try:
            c = compare_means(va, vb, names=(x, y), paired=paired, seed=sweeps[x].seed)
        except IntervalError as exc:
            lines.append(f"| {x} vs {y} | — | — | — | not computed: {exc} |")
            continue
        d = c.difference
        lines.append(f"| {x} vs {y} | {'paired (same plants)' if paired else 'unpaired'} "
                     f"| {fmt(d.estimate)} {ci_text([d.low, d.high])} | {fmt(c.overlap)} | {c.verdict} |")  # fmt: skip
    return lines
