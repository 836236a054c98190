"""``bench mechanisms`` on a tiny budget: its structure and its arithmetic, not its timings."""

from __future__ import annotations

import math

import pytest

from fivebar_smc.toolbox.app.mechanism_bench import MECHANISMS, TARGETS, bench_mechanisms


@pytest.mark.slow
def test_the_mechanism_bench_prints_each_figure_with_its_target_and_ratio():
    calls = []
    out = bench_mechanisms(1, duration=1.5, sweep_samples=6, tune_budget=51,
                           progress=lambda k, n, what: calls.append((k, n)))  # fmt: skip
    assert calls == [(k, 1 + 3 * len(MECHANISMS)) for k in range(1, 2 + 3 * len(MECHANISMS))]
    rows = {r["mechanism"]: r for r in out["mechanisms"]}
    assert set(rows) == set(MECHANISMS) and out["targets"] == TARGETS
    assert rows["three-link-arm"]["joints"] == 3 and rows["four-bar"]["joints"] == 1
    steps = round(1.5 / 0.001)
    for r in rows.values():
        assert math.isclose(r["per_joint_step_s"], r["rollout_s"] / (steps * r["joints"]))
        assert math.isclose(
            r["run_ratio"], r["per_joint_step_s"] / out["five_bar"]["per_joint_step_s"]
        )
        assert math.isclose(r["sweep_runs_per_s"], 6 / r["sweep_s"])
        assert 0 < r["tune_evaluations"] <= 51 and r["tune_s"] > 0
    text = "\n".join(out["lines"])
    assert text.count("target <=") == 2 * len(MECHANISMS) and text.count("target >=") == len(
        MECHANISMS
    )
    assert text.count("ratio") == 3 * len(MECHANISMS)
