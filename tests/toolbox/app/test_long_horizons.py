"""The long-horizon study's measures and verdicts, on rows whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.toolbox.app import long_horizons as lh


def _estimate(x: np.ndarray, t: np.ndarray) -> dict:
    quarter = t >= 0.75 * t[-1]
    return {"rate": lh._fit_rate(t, x), "late_rate": lh._fit_rate(t[quarter], x[quarter]),
            "half": float(x[len(x) // 2]), "late": float(x[quarter][0]), "end": float(x[-1])}  # fmt: skip


T = np.linspace(0.0, 1000.0, 10_001)


def test_the_fitted_rate_is_the_slope_of_a_line():
    assert lh._fit_rate(T, 3.0 + 0.25 * T) == pytest.approx(0.25, rel=1e-12)
    assert lh._fit_rate(T, np.where(T > 500, np.nan, T)) is None  # not finite throughout


@pytest.mark.parametrize(
    "x, growing",
    [
        (3.0 + 15.5 * T, True),  # the paper's gain on nominal: linear growth
        (1e3 * (1 - np.exp(-T / 20)), False),  # sigma-modification: settles
        (np.minimum(4 * T, 2000.0), False),  # projection: held at its bound
        (0.5 + 1e-3 * np.sin(T), False),  # bounded, oscillating
        (np.zeros_like(T), False),  # never adapts (a dead zone it never leaves)
        (np.exp(T / 200), True),  # exponential growth
    ],
    ids=["linear", "settling", "at-a-bound", "oscillating", "zero", "exponential"],
)
def test_still_growing_tells_drift_from_a_bounded_estimate(x, growing):
    assert lh.still_growing(_estimate(x, T)) is growing


def test_the_boundedness_verdict_is_computed_on_every_scenario():
    bounded = {
        "left_at_s": None,
        "estimates": {"Pi_hat": _estimate(1e3 * (1 - np.exp(-T / 20)), T)},
    }
    drifting = {"left_at_s": None, "estimates": {"Pi_hat": _estimate(3.0 + 15.5 * T, T)}}
    left = {"left_at_s": 284.5, "estimates": {"Pi_hat": _estimate(1e3 * (1 - np.exp(-T / 20)), T)}}

    def section(nominal, paper):
        rows = {(lh.PROPOSED, lh.AS_PRINTED, "nominal"): nominal,
                (lh.PROPOSED, lh.AS_PRINTED, "paper"): paper}  # fmt: skip
        return lh.Section(rows, 1000.0, 0)

    verdict, evidence = lh.bounded_verdict(section(bounded, bounded))
    assert verdict == "holds over 1000 s" and "tracked to the end" in evidence
    verdict, evidence = lh.bounded_verdict(section(bounded, drifting))
    assert verdict == "does not hold" and "`paper`: tracked to the end, Π̂ still growing" in evidence
    verdict, evidence = lh.bounded_verdict(section(left, bounded))
    assert verdict == "does not hold" and "left the workspace at 284.5 s" in evidence


def test_the_remedies_share_one_loop_and_every_law_runs_both_scenarios():
    groups = lh.groups()
    assert len(groups) == lh.run_count() == (len(lh.LAWS) + len(lh.REMEDIES)) * len(lh.SCENARIOS)
    assert all(a.every_term and a.active for _, a in lh.REMEDIES)
    # The laws the report builds itself come last, so a worker finds their loops compiled.
    report_laws = {label for label, _, _ in lh.PAPER_LAWS}
    kinds = [g[0] in report_laws and g[1] == lh.AS_PRINTED for g in groups]
    assert kinds == sorted(kinds)
