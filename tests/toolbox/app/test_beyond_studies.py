"""The report's sweeps and tuned comparisons beyond the five-bar: cached by their inputs, on a
short horizon, and their computed verdicts."""

from __future__ import annotations

import uuid

import pytest

from fivebar_smc.toolbox.app import beyond_studies as bs

#: A short horizon and small budgets: one generation of each law beyond its baseline.
DURATION, SAMPLES, BUDGET = 1.5, 6, 51


@pytest.mark.slow
def test_the_studies_are_cached_by_their_inputs_and_read_back_equal(monkeypatch):
    # A format of this test's own: the first call computes every group, whatever the session
    # cache holds; the second reads every one and gives the same figures.
    monkeypatch.setattr(bs, "CACHE_FORMAT", f"test-{uuid.uuid4()}")
    lines = []
    first = bs.run_studies(DURATION, workers=0, samples=SAMPLES, budget=BUDGET,
                           progress=lambda k, n, what: lines.append((k, n, what)))  # fmt: skip
    made = (first.sweeps_recomputed, first.tunings_recomputed)
    assert made == (len(bs.CASES), len(bs.CASES) * len(bs.LAWS))
    assert len(lines) == bs.group_count() and all("(from the cache)" not in w for *_, w in lines)
    assert any("(tuned anew)" in w for *_, w in lines)
    lines.clear()
    again = bs.run_studies(DURATION, workers=0, samples=SAMPLES, budget=BUDGET,
                           progress=lambda k, n, what: lines.append((k, n, what)))  # fmt: skip
    assert (again.sweeps_recomputed, again.tunings_recomputed) == (0, 0)
    assert all("(from the cache)" in w for *_, w in lines)
    assert again.sweeps == first.sweeps and again.tuned == first.tuned
    for case in bs.CASES:
        sweep = first.sweeps[case]
        assert sweep["samples"] == SAMPLES and sweep["seed"] == bs.SEED
        assert 0.0 <= sweep["summary"]["diverged_fraction"] <= 1.0
        # The ranges name the mechanism's own parameters (the arm's m1, the five-bar's m11).
        names = {r[0] for r in sweep["ranges"]}
        assert ("m1" if case == "three-link-arm" else "m11") in names
        for label, _, _ in bs.LAWS:
            r = first.tuned[(case, label)]
            assert r["evaluations"] <= BUDGET
            assert r["settings"]["torque_limit_Nm"] == bs.TORQUE_LIMITS_NM[case]
            if r["best"]:  # the tuned figures respect the budgets and beat (or equal) the baseline
                assert r["best"]["peak_abs_u_Nm"] <= bs.TORQUE_LIMITS_NM[case]
                if r["baseline"]["feasible"]:
                    assert r["best"]["objective"] <= r["baseline"]["objective"]
    assert first.run_count() == 2 * SAMPLES + sum(r["evaluations"] for r in first.tuned.values())
    text = "\n".join(bs.render(first, DURATION))
    assert text.count("| three-link-arm |") == len(bs._SWEPT) == text.count("| upright five-bar |")
    assert f"{SAMPLES}, {SAMPLES} samples" in text and f"{BUDGET} simulations" in text
    # A changed input (the samples) is another study: computed anew.
    third = bs.run_studies(DURATION, workers=0, samples=SAMPLES + 1, budget=BUDGET)
    assert (third.sweeps_recomputed, third.tunings_recomputed) == (len(bs.CASES), 0)


def _studies(objectives: dict[str, float | None]) -> bs.Studies:
    """Studies whose tuned errors on every case are ``objectives`` (None: no feasible gains)."""
    tuned = {}
    for case in bs.CASES:
        for label, obj in objectives.items():
            best = None if obj is None else {"params": {"k": 1.0}, "objective": obj,
                                             "peak_abs_u_Nm": 1.0, "max_tv_per_s": 1.0, "feasible": True}  # fmt: skip
            tuned[(case, label)] = {"best": best, "baseline": {"params": {"k": 2.0}, "objective": 1.0,
                                    "peak_abs_u_Nm": 1.0, "max_tv_per_s": 1.0, "feasible": True},
                                    "space": [], "evaluations": 1}  # fmt: skip
    return bs.Studies({}, tuned, 0, 0)


@pytest.mark.parametrize(("objectives", "expected"), [
    ({"IFOTSMC full-order": 0.01, "RBFNN-SMC": 0.05, "RBFNN-TSMC": 0.1}, "is **IFOTSMC full-order** (0.01 rad, ×5 below RBFNN-SMC)"),
    ({"IFOTSMC full-order": 0.011, "RBFNN-SMC": 0.01, "RBFNN-TSMC": 0.1}, "RBFNN-SMC (0.01 rad) and IFOTSMC full-order (0.011 rad) are **not distinguished**"),
    ({"IFOTSMC full-order": None, "RBFNN-SMC": None, "RBFNN-TSMC": None}, "no law has feasible tuned gains"),
    ({"IFOTSMC full-order": 0.9, "RBFNN-SMC": None, "RBFNN-TSMC": 2.0}, "no tuned law tracks: the best, IFOTSMC full-order, leaves the 0.5 rad tube"),
    ({"IFOTSMC full-order": 0.02, "RBFNN-SMC": None, "RBFNN-TSMC": 0.1}, "No feasible gains found for RBFNN-SMC."),
])  # fmt: skip
def test_the_verdict_names_a_winner_only_by_a_clear_margin(objectives, expected):
    studies = _studies(objectives)
    for case in bs.CASES:
        assert expected in bs.verdict(studies, case)


def test_the_report_renders_the_studies_in_the_section_beyond_the_five_bar():
    from fivebar_smc.toolbox.app.reproduction import render
    from fivebar_smc.toolbox.app.reproduction.runs import Experiments

    studies = _studies({"IFOTSMC full-order": 0.01, "RBFNN-SMC": 0.05, "RBFNN-TSMC": None})
    measured = {"n": 3, "mean": 0.1, "mean_ci": [0.05, 0.15], "p50": 0.1, "p50_ci": None,
                "p95": 0.2, "p95_ci": [0.1, 0.3], "max": 0.3}  # fmt: skip
    summary = {"diverged_fraction": 0.25, **{m: measured for m, _ in bs._SWEPT}}
    summary["tv_per_s"] = {}  # no sample measured it
    for r in studies.tuned.values():
        r["provenance"] = {"tuning": {"budget": 600}}
    sweeps = {
        c: {"samples": 200, "ranges": [["m1", 0.9, 1.1]], "summary": summary} for c in bs.CASES
    }
    studies = bs.Studies(sweeps, studies.tuned, 0, 0)
    lines = render._background_sections(Experiments(None, {}, {}, beyond_studies=studies), {})
    text = "\n".join(lines)
    assert "### Monte-Carlo and a tuned comparison on the 3R arm and the upright five-bar" in text
    assert (
        "| three-link-arm | max \\|e\\| from 1 s to the onset (rad) | 0.1 [0.05, 0.15] | 0.1 — | 0.2 [0.1, 0.3] | 0.3 | 25% |"
        in text
    )
    assert (
        "| upright five-bar | TV(u)/s (N m/s) | not measured: no run gave a finite value | — | — | — | 25% |"
        in text
    )
    assert "600 simulations" in text and "200, 200 samples" in text
    assert text.count("| RBFNN-TSMC, tuned | — | no feasible gains found | — | — |") == len(
        bs.CASES
    )
    for block in text.split("\n\n"):  # every table row has its header's columns
        rows = [r for r in block.splitlines() if r.startswith("|")]
        assert len({r.count("|") - r.count("\\|") for r in rows}) <= 1, block
