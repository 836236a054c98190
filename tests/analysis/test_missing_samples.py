"""Figures from samples with some missing, or from round-off: said, never passed off as a verdict.

* every N-th sample kept (``save_every``): no largest step and no spectrum, TV a lower bound;
* a dominant oscillation that is float64 round-off of a tone exact on its bins: none;
* a gap in a CSV's ``t``: a note naming it, TV a lower bound, the jump across it no step;
* ``analyze --resample`` of a CSV: resampled, as a log is;
* the disturbance onset ``analyze`` took, and where from, in text and JSON;
* a tracking window the data start or end inside of, or never reach: said, with its samples.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from cli_runs import run

from fivebar_smc.analysis.chatter import (
    PEAK_MIN_RELATIVE,
    chattering,
    dominant_oscillation,
    power_spectrum,
    samples_kept_every,
    total_variation,
)
from fivebar_smc.analysis.saved import SavedResultError, load_saved
from fivebar_smc.analysis.signals import SignalError, resample_even, time_notes
from fivebar_smc.analysis.summary import run_summary, summarize
from fivebar_smc.analysis.tracking import tracking_errors


def _csv(path, t, u, s=None, meta: dict | None = None):
    """A CSV of ``t``, ``u1…`` and ``s1…`` (s: a decaying surface), with a ``#`` metadata line."""
    s = np.exp(-np.column_stack([t, 2 * t])) if s is None else s
    lines = [] if meta is None else ["# " + json.dumps(meta)]
    lines.append("t,u1,u2,s1,s2")
    lines += [",".join(f"{x:.17g}" for x in row) for row in np.column_stack([t, u, s])]
    path.write_text("\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------- 1. every N-th sample kept
def _switching(n: int = 4000, dt: float = 1e-3):
    """A control switching sign at every step, and a slow one: ``(t, u)``, u in N m."""
    t = np.arange(n) * dt
    return t, np.column_stack([(-1.0) ** np.arange(n), np.sin(2 * np.pi * t)])


def test_every_second_sample_kept_hides_the_switching_so_nothing_reads_as_smooth():
    t, u = _switching()
    full = chattering(t=t, u=u)
    assert full.max_step_jump[0] == pytest.approx(2.0) and full.save_every == 1
    assert full.tv_lower_bound is None and full.max_step_not_measured is None
    # Every 2nd sample of (-1)^k is constant: TV 0, no step, no power above any cut-off.
    kept = chattering(t=t[::2], u=u[::2], save_every=2)
    assert kept.max_step_jump == [None, None]
    assert kept.max_step_not_measured == (
        "every 2nd sample kept (save_every 2): a step between kept samples spans 2 steps of "
        "the control"
    )
    assert kept.spectrum_not_measured.startswith("every 2nd sample kept (save_every 2): the "
                                                 "control's power above the kept samples' "
                                                 "Nyquist frequency 250 Hz folds")  # fmt: skip
    assert kept.hf_power_fraction == [None, None] and kept.dominant_hf_hz == [None, None]
    # TV over a subsequence is a lower bound (the triangle inequality), and said to be one.
    assert kept.tv_lower_bound == "over every 2nd sample only (save_every 2)"
    assert all(a <= b for a, b in zip(kept.tv, full.tv, strict=True))
    assert kept.tv[0] == 0.0


def test_a_result_says_its_save_every_through_its_provenance_or_its_own_field():
    t, u = _switching(dt=1e-4)  # kept every 10th: 1 kHz, a 50 Hz cut-off below its Nyquist
    result = SimpleNamespace(t=t[::10], u=u[::10], s=u[::10], e=u[::10],
                             provenance={"integration": {"save_every": 10}})  # fmt: skip
    assert samples_kept_every(result) == 10
    assert chattering(result).max_step_jump == [None, None]
    assert chattering(result, save_every=1).max_step_jump[0] == 0.0  # the caller's word wins
    ch = summarize(result, disturbance_onset_s=None)["chattering"]
    assert ch["save_every"] == 10 and ch["max_step_jump"] == [None, None]
    assert "every 10th sample kept (save_every 10)" in ch["max_step_not_measured"]
    assert samples_kept_every(SimpleNamespace(t=t, u=u)) == 1  # no record: every sample
    for bad in (0, 2.5, True, "10"):
        with pytest.raises(SignalError, match=r"save_every=.*allowed a whole number >= 1"):
            samples_kept_every(SimpleNamespace(provenance={"integration": {"save_every": bad}}))


def test_simulate_json_of_a_run_that_kept_every_tenth_sample(capsys):
    """The ``simulate --json`` object (``run_summary``) reads the run's provenance too."""
    t, u = _switching()
    fake = SimpleNamespace(t=t[::10], u=u[::10], u_cmd=u[::10], s=u[::10], e=u[::10],
                           ee_error=None, varpi=None, controller="c", surface=None, scenario="s",
                           diverged_at_s=None, divergence_reason=None, wall_s=0.1,
                           provenance={"integration": {"save_every": 10}})  # fmt: skip
    ch = run_summary(fake, integrator="rk4", disturbance_onset_s=None)["chattering"]
    assert ch["max_step_jump"] == [None, None] and ch["hf_power_fraction"] == [None, None]
    assert ch["tv_lower_bound"] == "over every 10th sample only (save_every 10)"


def test_simulate_save_every_end_to_end(capsys):
    """``simulate --save-every 10 --json``: the figures from every 10th sample say so."""
    code, out, err = run(capsys, "simulate", "--controller", "smc", "--scenario", "nominal",
                         "--duration", "0.2", "--save-every", "10", "--json")  # fmt: skip
    assert code == 0, err
    ch = json.loads(out)["chattering"]
    assert ch["save_every"] == 10 and ch["max_step_jump"] == [None, None]
    assert ch["spectrum_not_measured"].startswith("every 10th sample kept (save_every 10)")
    assert ch["tv_lower_bound"] == "over every 10th sample only (save_every 10)"


def test_analyze_a_saved_file_that_kept_every_tenth_sample(tmp_path, capsys):
    t, u = _switching()
    meta = {"controller": "c", "provenance": {"integration": {"save_every": 10}}}
    path = _csv(tmp_path / "run.csv", t[::10], u[::10], meta=meta)
    assert load_saved(path).save_every == 10
    code, out, err = run(capsys, "analyze", str(path), "--onset", "none")
    assert code == 0, err
    assert ("largest step = not measured (every 10th sample kept (save_every 10): a step between "
            "kept samples spans 10 steps of the control)") in out  # fmt: skip
    assert "N m/s (a lower bound: over every 10th sample only (save_every 10))" in out
    assert "  spectrum: not measured (every 10th sample kept (save_every 10)" in out
    bad = _csv(tmp_path / "bad.csv", t, u, meta={"provenance": {"integration": {"save_every": 0}}})
    with pytest.raises(SavedResultError, match=r"bad.csv.*save_every=0: allowed a whole number"):
        load_saved(bad)
    code, _, err = run(capsys, "analyze", str(bad))
    assert code == 2 and err.count("\n") == 1 and "save_every=0" in err


# ------------------------------------------------------- 2. round-off is no oscillation
@pytest.mark.parametrize(("scale", "offset"), [(0.5, 0.0), (0.5, 100.0), (1e-20, 0.0), (1e3, 5e3)])
def test_a_tone_exact_on_its_bins_has_no_dominant_oscillation_above_the_cut_off(scale, offset):
    """A 0.5 Hz cosine over 2 s at 200 Hz (one period per segment): every bin but its own
    holds round-off alone, whose peaks stand out of a floor of round-off (62.21 Hz of
    amplitude 1.4e-16 N m, before the relative floor)."""
    t = np.arange(400) / 200.0
    u = (offset + scale * np.cos(np.pi * t))[:, None]
    if (scale, offset) == (0.5, 0.0):  # the robot's joint 2: round-off's peak, unfloored
        f, psd = power_spectrum(t, u)
        assert dominant_oscillation(f, psd[:, 0], 50.0) is not None
    ch = chattering(t=t, u=u)
    assert ch.dominant_hf_hz == [None] and ch.dominant_hf_amplitude == [None]


def test_a_small_real_oscillation_above_the_round_off_floor_is_still_found():
    t = np.arange(400) / 200.0
    tiny = 1e-6  # N m: 2e-6 of the 0.5 N m tone, far above round-off, far below the tone
    u = (0.5 * np.cos(np.pi * t) + tiny * np.sin(2 * np.pi * 70 * t))[:, None]
    ch = chattering(t=t, u=u)
    assert ch.dominant_hf_hz[0] == pytest.approx(70, abs=0.5)
    assert ch.dominant_hf_amplitude[0] == pytest.approx(tiny, rel=0.05)
    f, psd = power_spectrum(t, u)
    floor = 2 * tiny / PEAK_MIN_RELATIVE  # a floor above the tone's amplitude hides it
    assert dominant_oscillation(f, psd[:, 0], 50.0, min_amplitude=floor) is None


# -------------------------------------------------------------------- 3. a gap in a CSV
def _robot(t):
    """A 70 Hz square wave of 0.2 N m on joint 1, a 0.5 Hz cosine on joint 2."""
    return np.column_stack([0.2 * np.sign(np.sin(2 * np.pi * 70 * t + 0.1)),
                            0.5 * np.cos(np.pi * t)])  # fmt: skip


def test_a_gap_in_a_csv_is_a_note_and_its_jump_is_no_step(tmp_path):
    full = np.arange(1200) * 0.005  # 200 Hz, 6 s
    t = full[(full < 1.0 - 1e-9) | (full > 1.5 - 1e-9)]  # 1.0 … 1.495 s removed: 100 rows
    path = _csv(tmp_path / "gap.csv", t, _robot(t))
    saved = load_saved(path)
    assert saved.notes == ("t: 1 gap(s) in the rows (a step above 1.5 × the median 5 ms) after "
                           "t = 0.995 s (505 ms, 100 missing)",)  # fmt: skip
    ch = chattering(saved)
    steps = np.abs(np.diff(saved.u, axis=0))
    gap = int(np.argmax(np.diff(t)))
    # The jump across the gap is the change over 0.5 s: left out of the largest step ...
    assert ch.max_step_jump == np.delete(steps, gap, axis=0).max(axis=0).tolist()
    assert ch.max_step_jump[1] < 0.01 < steps[gap, 1]  # the cosine's step, not the jump of 0.5
    assert ch.max_step_lower_bound == ("the largest recorded step; the jump across the gap left "
                                       "out")  # fmt: skip
    # ... and kept in TV, which stays a lower bound: |u(b) - u(a)| <= TV over [a, b].
    assert ch.tv == total_variation(saved.u).tolist()
    assert ch.tv[1] <= total_variation(_robot(full))[1][()] + 1e-12
    assert ch.tv_lower_bound == "spans a gap in t after t = 0.995 s (505 ms, 100 missing)"
    even = chattering(t=full, u=_robot(full))
    assert even.tv_lower_bound is None and even.max_step_lower_bound is None


def test_analyze_says_where_a_csv_s_gap_is(tmp_path, capsys):
    full = np.arange(1200) * 0.005
    t = np.delete(full, np.arange(200, 300))
    code, out, err = run(capsys, "analyze", str(_csv(tmp_path / "gap.csv", t, _robot(t))))
    assert code == 0, err
    assert ("  log: t: 1 gap(s) in the rows (a step above 1.5 × the median 5 ms) after "
            "t = 0.995 s (505 ms, 100 missing)\n") in out  # fmt: skip
    assert "N m/s (a lower bound: spans a gap in t after t = 0.995 s" in out
    assert "N m (a lower bound: the largest recorded step; the jump across the gap left out)" in out
    # Resampling fills no gap (it is refused on one): the spectrum asks for a window instead.
    assert "within 1% of it (analyze a span without a gap (--window))" in out
    code, out, _ = run(capsys, "analyze", str(tmp_path / "gap.csv"), "--json")
    assert json.loads(out)["log_notes"][0].startswith("t: 1 gap(s) in the rows")


def test_a_tracking_window_a_gap_falls_in_says_where(tmp_path, capsys):
    # 1.0 ... 1.495 s missing: in the steady window [1, 3) alone, straddling its start.
    full = np.arange(1200) * 0.005
    t = full[(full < 1.0 - 1e-9) | (full > 1.5 - 1e-9)]
    e = np.column_stack([np.where(np.abs(t - 2.0) < 0.1, 0.3, 0.01), 0.02 + 0 * t])
    w = tracking_errors(t=t, e=e)
    where = "after t = 0.995 s (505 ms, 100 missing)"
    assert (w["transient"].gaps, w["steady"].gaps, w["disturbed"].gaps) == (None, where, None)
    assert w["steady"].max_joint_error_rad == [0.3, 0.02]  # of the recorded samples
    assert tracking_errors(t=full, e=np.ones((len(full), 2)))["steady"].gaps is None
    # A gap inside the window's span and one between two windows' samples alike.
    inner = np.delete(full, np.arange(900, 950))  # 4.5 ... 4.745 s, the disturbed window
    assert [k for k, v in tracking_errors(t=inner, e=np.ones((len(inner), 2))).items()
            if v.gaps] == ["disturbed"]  # fmt: skip
    path = tmp_path / "gap.csv"
    rows = np.column_stack([t, _robot(t), np.exp(-np.column_stack([t, 2 * t])), e])
    path.write_text("t,u1,u2,s1,s2,e1,e2\n"
                    + "\n".join(",".join(f"{x:.17g}" for x in r) for r in rows) + "\n")  # fmt: skip
    code, out, err = run(capsys, "analyze", str(path))
    assert code == 0, err
    steady = next(ln for ln in out.splitlines() if ln.startswith("  tracking steady"))
    assert steady.endswith(f" (of the recorded samples: gap {where})")
    assert "recorded samples" not in next(
        ln for ln in out.splitlines() if ln.startswith("  tracking transient"))  # fmt: skip
    code, out, _ = run(capsys, "analyze", str(path), "--json")
    assert json.loads(out)["tracking"]["steady"]["gaps"] == where


def test_a_gap_at_a_chosen_window_s_edge_or_over_a_whole_window_is_said(tmp_path, capsys):
    # The window's own samples cannot show a gap that straddles its edge: the whole record does.
    full = np.arange(1200) * 0.005
    t = full[(full < 0.95 - 1e-9) | (full > 1.05 - 1e-9)]  # 0.95 ... 1.045 s missing
    e = np.column_stack([np.where(np.abs(t - 1.0) < 0.1, 0.3, 0.01), 0.02 + 0 * t])
    u = _robot(t)
    where = "after t = 0.945 s (105 ms, 20 missing)"
    m = summarize(SimpleNamespace(t=t, u=u, s=u, e=e), window=(1.0, 2.0))
    assert m["tracking"]["window"]["gaps"] == where
    edge = f"a gap in t at the window's edge ({where})"
    assert m["chattering"]["tv_lower_bound"] == edge
    assert m["chattering"]["max_step_lower_bound"] == edge
    inside = summarize(SimpleNamespace(t=t, u=u, s=u, e=e), window=(1.5, 2.0))["chattering"]
    assert inside["tv_lower_bound"] is None and inside["max_step_lower_bound"] is None
    # A gap over the whole steady window: not measured, and why.
    swallowed = full[(full < 0.9 + 1e-9) | (full > 3.1 - 1e-9)]
    w = tracking_errors(t=swallowed, e=np.ones((len(swallowed), 2)))["steady"]
    assert w.samples == 0 and w.gaps == "after t = 0.9 s (2200 ms, 439 missing)"
    rows = np.column_stack([swallowed, _robot(swallowed), _robot(swallowed),
                            np.ones((len(swallowed), 2))])  # fmt: skip
    path = tmp_path / "swallowed.csv"
    path.write_text("t,u1,u2,s1,s2,e1,e2\n"
                    + "\n".join(",".join(f"{x:.17g}" for x in r) for r in rows) + "\n")  # fmt: skip
    code, out, err = run(capsys, "analyze", str(path))
    assert code == 0, err
    assert ("  tracking steady    max |e| = not measured (a gap in t covers the window: after "
            "t = 0.9 s (2200 ms, 439 missing))") in out.splitlines()  # fmt: skip


def test_a_log_stamped_from_a_later_clock_says_so_and_times_reaching_from_its_start(
    tmp_path, capsys
):
    late = 100.0 + np.arange(1200) * 0.005
    s = np.exp(-np.column_stack([late - 100.0, 2 * (late - 100.0)]))  # the same surface
    shifted = summarize(load_saved(_csv(tmp_path / "late.csv", late, _robot(late), s)))
    early = summarize(load_saved(_csv(tmp_path / "early.csv", late - 100.0, _robot(late), s)))
    # Reached when |s| falls into the band, timed from the data's start on both clocks.
    assert shifted["reaching_time_s"] == pytest.approx(early["reaching_time_s"], abs=1e-9)
    code, out, err = run(capsys, "analyze", str(tmp_path / "late.csv"))
    assert code == 0, err
    assert ("  log: t starts at 100 s: the windows (transient from 0 s, steady from 1 s, disturbed "
            "from the onset) and the onset are times of t") in out  # fmt: skip
    code, out, _ = run(capsys, "analyze", str(tmp_path / "early.csv"))
    assert "t starts at" not in out


def test_time_notes_leave_bad_stamps_to_the_metrics_and_jitter_apart_from_gaps():
    assert time_notes("t", np.array([0.0, 1.0, np.nan, 3.0])) == []
    assert time_notes("t", np.array([0.0, 2.0, 1.0, 3.0])) == []
    t = np.delete(np.arange(100) * 0.01, 50)  # the sample at 0.5 s lost, no jitter
    assert time_notes("/u", t) == ["/u: 1 dropped message(s) (a step above 1.5 × the median "
                                   "10 ms) after t = 0.49 s (20 ms, 1 missing)"]  # fmt: skip
    jittered = t + np.r_[0.0, 3e-4, -3e-4, np.zeros(len(t) - 3)]
    notes = time_notes("t", jittered, "gap(s) in the rows")
    assert notes[0].startswith("t: 1 gap(s) in the rows") and "stamps uneven" in notes[1]
    # The gap is no jitter: its 20 ms step is not among the uneven steps' range.
    assert "steps 9.4 – 10.3 ms" in notes[1]


# ------------------------------------------------------------- 4. --resample of a CSV
def test_resample_even_puts_signals_on_the_median_step_and_refuses_what_it_would_spread():
    t = np.array([0.0, 0.011, 0.019, 0.031, 0.04])
    grid, out, h = resample_even(t, {"u": np.column_stack([t, 2 * t]), "e": None})
    assert h == pytest.approx(0.01) and out["e"] is None
    np.testing.assert_allclose(np.diff(grid), h)
    np.testing.assert_allclose(out["u"], np.column_stack([grid, 2 * grid]), atol=1e-15)
    with pytest.raises(SignalError, match=r"u\[2, 0\] = nan at t = 0.019 s: not finite"):
        resample_even(t, {"u": np.array([0.0, 1.0, np.nan, 2.0, 3.0])})


def test_analyze_resample_of_a_jittered_csv_measures_the_spectrum_and_says_so(tmp_path, capsys):
    rng = np.random.default_rng(3)
    t = np.arange(1200) * 0.005 + rng.uniform(-1e-3, 1e-3, 1200)  # ±20 % of the step
    path = _csv(tmp_path / "jitter.csv", t, _robot(t))
    code, out, err = run(capsys, "analyze", str(path), "--json")
    assert code == 0, err
    assert json.loads(out)["chattering"]["hf_power_fraction"] == [None, None]
    code, out, err = run(capsys, "analyze", str(path), "--resample", "--json")
    assert code == 0, err
    got = json.loads(out)
    assert all(x is not None for x in got["chattering"]["hf_power_fraction"])
    assert got["chattering"]["dominant_hf_hz"][0] == pytest.approx(70, abs=1)
    assert any(n.startswith("every signal resampled onto an even") and "smooths" in n
               for n in got["log_notes"])  # fmt: skip
    assert any("stamps uneven" in n and n.endswith("resampled (next)") for n in got["log_notes"])
    saved = load_saved(path, resample=True)
    np.testing.assert_allclose(np.diff(saved.t), np.median(np.diff(t)), rtol=1e-9)


def test_resample_refuses_a_gap_and_leaves_even_stamps_as_they_are(tmp_path, capsys):
    t = np.arange(1000) * 0.005
    gap = np.r_[t[:200], t[300:]]  # 0.5 s of rows missing
    path = _csv(tmp_path / "gap.csv", gap, _robot(gap))
    # A straight line across the gap would be read as data by every figure: refused.
    with pytest.raises(SavedResultError, match=r"--resample: t has 1 gap\(s\) in the rows "
                       r"\(after t = 0.995 s \(505 ms, 100 missing\)\)"):  # fmt: skip
        load_saved(path, resample=True)
    code, _, err = run(capsys, "analyze", str(path), "--resample")
    assert code == 2 and "--window A:B" in err
    # Even stamps: a new grid would only move the samples (and the windows' edges).
    even = _csv(tmp_path / "even.csv", t, _robot(t))
    saved = load_saved(even, resample=True)
    assert np.array_equal(saved.t, load_saved(even).t)
    assert saved.notes == ("t already evenly spaced: not resampled",)


# ------------------------------------------------------- 5. the onset analyze took, said
def test_analyze_says_the_onset_it_assumed_and_where_it_came_from(tmp_path, capsys):
    t = np.arange(1200) * 0.005
    plain = _csv(tmp_path / "plain.csv", t, _robot(t))
    code, out, err = run(capsys, "analyze", str(plain))
    assert code == 0, err
    assert ("  disturbance onset = 3 s (assumed: the paper's, as the file records no scenario; "
            "--onset S or none sets it)\n") in out  # fmt: skip
    code, out, _ = run(capsys, "analyze", str(plain), "--json")
    got = json.loads(out)
    assert (got["disturbance_onset_s"], got["disturbance_onset_from"]) == (3.0, "assumed")
    code, out, _ = run(capsys, "analyze", str(plain), "--onset", "2", "--json")
    got = json.loads(out)
    assert (got["disturbance_onset_s"], got["disturbance_onset_from"]) == (2.0, "--onset")
    code, out, _ = run(capsys, "analyze", str(plain), "--onset", "none")
    assert "  disturbance onset = none (given: --onset)\n" in out
    scenario = {"provenance": {"scenario": {"disturbance": {"torque_Nm": [0.0, 0.0],
                                                            "onset_s": 3.0}}}}  # fmt: skip
    recorded = _csv(tmp_path / "recorded.csv", t, _robot(t), meta=scenario)
    assert load_saved(recorded).disturbance_onset_from == "scenario"
    code, out, _ = run(capsys, "analyze", str(recorded))
    assert "  disturbance onset = none (the scenario the file records)\n" in out
    assert "after the disturbance" not in out


def test_a_window_the_data_stop_short_of_says_so_and_how_many_samples_it_has(capsys):
    t = np.arange(1501) * 1e-3  # 0 ... 1.5 s: inside steady [1, 3), before disturbed [3, end)
    w = tracking_errors(t=t, e=np.ones((len(t), 2)))
    assert w["transient"].covers is None  # [0, 1) covered whole, to its last step
    assert w["steady"].covers == "the data end at t = 1.5 s, inside the window"
    assert w["disturbed"].covers == "the data end at t = 1.5 s, before the window starts"
    late = t + 0.5  # 0.5 ... 2 s: a log that started late
    w = tracking_errors(t=late, e=np.ones((len(late), 2)))
    assert w["transient"].covers == "the data start at t = 0.5 s, inside the window"
    assert w["steady"].covers == "the data end at t = 2 s, inside the window"
    whole = np.arange(10001) * 1e-3
    assert all(v.covers is None for v in tracking_errors(t=whole, e=np.ones((10001, 2))).values())
    # A run that ends at the onset: its "disturbed" window is the one sample where it starts.
    at_onset = np.arange(3001) * 1e-3
    w = tracking_errors(t=at_onset, e=np.ones((3001, 2)))["disturbed"]
    assert (w.samples, w.covers) == (1, "the data end at t = 3 s, where the window starts")
    assert (
        tracking_errors(t=np.arange(3002) * 1e-3, e=np.ones((3002, 2)))["disturbed"].covers is None
    )
    # A 1 s run: its "steady" figure is of one sample, and the line says so.
    code, out, err = run(capsys, "simulate", "--controller", "smc", "--duration", "1")
    assert code == 0, err
    assert "(the data end at t = 1 s, inside the window: 1 sample)" in out.splitlines()[2]
    assert out.splitlines()[3].endswith("(the data end at t = 1 s, before the window starts)")
    code, out, _ = run(capsys, "simulate", "--controller", "smc", "--duration", "1", "--json")
    steady = json.loads(out)["tracking"]["steady"]
    assert (steady["samples"], steady["covers"]) == (
        1,
        "the data end at t = 1 s, inside the window",
    )
