"""The report's sweep comparison: intervals and verdicts on small synthetic sweeps."""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.analysis.intervals import compare_means, mean_interval, quantile_interval
from fivebar_smc.toolbox.app.report_tables import ci_text, fmt, sweep_comparison_lines
from fivebar_smc.toolbox.studies.sweep import METRICS, SweepResult

M = "steady_max_joint_error_rad"


def _sweep(label: str, values: np.ndarray, figures: np.ndarray, seed: int) -> SweepResult:
    rows = [{"diverged_at_s": None, M: float(x)} for x in figures]
    return SweepResult(label, len(figures), seed, ["m11"], values, rows, 0.0)


def test_two_laws_on_the_same_plants_are_compared_paired_with_a_computed_verdict():
    r = np.random.default_rng(0)
    plants = r.uniform(0.9, 1.1, (100, 1))
    base = np.exp(r.normal(-8, 1, 100))  # the plant sets most of the error
    a, b = base, base * 1.05 + 1e-6
    lines = sweep_comparison_lines({"A": _sweep("A", plants, a, 0), "B": _sweep("B", plants, b, 0)},
                                   M, "rad")  # fmt: skip
    ci = mean_interval(a, seed=0)
    p50, p95 = quantile_interval(a, 0.5), quantile_interval(a, 0.95)
    assert lines[2] == (f"| A | 100 of 100 | {fmt(a.mean())} {ci_text([ci.low, ci.high])} | "
                        f"{fmt(np.median(a))} {ci_text([p50.low, p50.high])} "
                        f"| {fmt(p95.estimate)} {ci_text([p95.low, p95.high])} |")  # fmt: skip
    c = compare_means(a, b, names=("A", "B"), paired=True, seed=0)
    assert c.verdict == "A < B (95 % CI of the difference excludes 0)" and c.overlap
    assert lines[-1] == (f"| A vs B | paired (same plants) | {fmt(c.difference.estimate)} "
                         f"{ci_text([c.difference.low, c.difference.high])} | yes | {c.verdict} |")  # fmt: skip


def test_sweeps_of_different_plants_are_compared_unpaired_and_may_not_be_distinguished():
    r = np.random.default_rng(1)
    a, b = r.exponential(1.0, 60), r.exponential(1.0, 60)
    sweeps = {"A": _sweep("A", r.uniform(size=(60, 1)), a, 0),
              "B": _sweep("B", r.uniform(size=(60, 1)), b, 1)}  # fmt: skip
    lines = sweep_comparison_lines(sweeps, M, "rad")
    assert "| unpaired |" in lines[-1]
    assert lines[-1].endswith(f"| {compare_means(a, b, names=('A', 'B'), seed=0).verdict} |")
    assert lines[2].endswith(" — |")  # 60 samples cannot bound the 95 % quantile (needs 72)


def test_a_law_that_measured_nothing_is_said_so_and_not_compared():
    r = np.random.default_rng(2)
    plants = r.uniform(size=(10, 1))
    lines = sweep_comparison_lines({"A": _sweep("A", plants, r.uniform(size=10), 0),
                                    "B": _sweep("B", plants, np.full(10, np.nan), 0)}, M, "rad")  # fmt: skip
    assert "| B | 0 of 10 measured | — | — | — |" in lines
    assert lines[-1].startswith("| A vs B | — | — | — | not computed:")


@pytest.mark.parametrize("ci, text", [(None, "—"), ([1e-3, 2.5e-3], "[0.001, 0.0025]")])
def test_intervals_print_as_the_report_does(ci, text):
    assert ci_text(ci) == text


def test_the_monte_carlo_paragraph_gives_intervals_and_the_laws_compared():
    from fivebar_smc.toolbox.app.reproduction.render import monte_carlo

    r = np.random.default_rng(3)
    plants = r.uniform(size=(100, 1))
    base = np.exp(r.normal(-3, 0.5, 100))
    sweeps = {"IFOTSMC full-order": _sweep("IFOTSMC full-order", plants, base, 0),
              "RBFNN-SMC": _sweep("RBFNN-SMC", plants, 2 * base, 0)}  # fmt: skip
    for sw in sweeps.values():  # the summary reads every metric; these are not under test
        for row in sw.rows:
            row.update({m: row[M] for m in METRICS if m != M})
    lines = monte_carlo(sweeps["IFOTSMC full-order"], sweeps)
    p50, p95 = quantile_interval(base, 0.5), quantile_interval(base, 0.95)
    assert (f"median {fmt(p50.estimate)} rad {ci_text([p50.low, p50.high])} (95 % below "
            f"{fmt(p95.estimate)} {ci_text([p95.low, p95.high])})") in lines[0]  # fmt: skip
    assert lines[-2].endswith(
        "| IFOTSMC full-order < RBFNN-SMC (95 % CI of the difference excludes 0) |"
    )
    assert "| paired (same plants) |" in lines[-2]
    assert monte_carlo(sweeps["IFOTSMC full-order"], None) == lines[:2]  # one law: no comparison
