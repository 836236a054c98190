"""Bad input to the metrics and to ``fivebar-smc analyze``: one clear error, never a wrong number.

Every class of bad data (non-finite samples, unsorted or repeated time, unevenly spaced
samples for a spectrum, too few samples, lengths that differ, an empty window, an option
out of range) ends in :class:`SignalError` with a one-line message naming the value, and
in ``analyze`` in exit 2 with one stderr line. Figures the data cannot give are None.
"""

from __future__ import annotations

import json
import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fivebar_smc.analysis import (
    SavedResultError,
    SignalError,
    chattering,
    load_saved,
    lyapunov_decay,
    power_spectrum,
    reaching_time,
    summarize,
    total_variation,
    tracking_errors,
)
from fivebar_smc.toolbox.app.cli import main

DT = 1e-3
T = np.arange(0, 2 + DT / 2, DT)
S = np.column_stack([np.exp(-5 * T), 2 * np.exp(-5 * T)])
U = np.column_stack([np.sin(2 * np.pi * 3 * T), np.cos(2 * np.pi * 3 * T)])


def run_of(t=T, u=U, s=S, e=None, varpi=0.1):
    """A result-like object: what the metrics read by attribute."""
    return SimpleNamespace(t=t, u=u, s=s, e=S if e is None else e, ee_error=None, varpi=varpi)


#: Each metric with the arrays it reads by keyword (name of the signal it reads).
METRICS = {
    "tracking_errors": (lambda t, x: tracking_errors(t=t, e=x), "e"),
    "chattering": (lambda t, x: chattering(t=t, u=x), "u"),
    "power_spectrum": (lambda t, x: power_spectrum(t, x), "u"),
    "reaching_time": (lambda t, x: reaching_time(t=t, s=x), "s"),
    "lyapunov_decay": (lambda t, x: lyapunov_decay(t=t, s=x, varpi=0.1), "s"),
    "summarize": (lambda t, x: summarize(run_of(t=t, u=x, s=x, e=x)), None),
}


def one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and msg
    return msg


# --------------------------------------------------------------------------- the API
@pytest.mark.parametrize("metric", sorted(METRICS))
def test_a_nan_sample_names_the_signal_the_index_and_the_time(metric):
    call, name = METRICS[metric]
    x = S.copy()
    x[501, 1] = np.nan
    with pytest.raises(SignalError, match=r"\[501, 1\] = nan at t = 0\.501 s: not finite") as exc:
        call(T, x)
    msg = one_line(exc)
    assert name is None or msg.startswith(f"{name}[501, 1]")


def test_total_variation_names_a_nan_sample_by_its_index():
    x = U.copy()
    x[12, 1] = np.nan
    with pytest.raises(SignalError, match=r"^u\[12, 1\] = nan: not finite") as exc:
        total_variation(x)
    one_line(exc)


@pytest.mark.parametrize("metric", sorted(METRICS))
@pytest.mark.parametrize("bad", [np.inf, -np.inf])
def test_an_infinite_sample_is_refused(metric, bad):
    x = S.copy()
    x[7, 0] = bad
    with pytest.raises(SignalError, match=r"\[7, 0\] = -?inf at t = 0\.007 s"):
        METRICS[metric][0](T, x)


def test_the_issue_s_nan_reaching_time_and_bound_are_no_longer_numbers():
    # Was: a reaching time of 0.501 s and bound_holds=True on a signal holding NaN.
    s = S.copy()
    s[400:, :] = np.nan
    with pytest.raises(SignalError, match=r"s\[400, 0\] = nan at t = 0\.4 s"):
        reaching_time(t=T, s=s)
    with pytest.raises(SignalError, match=r"s\[400, 0\] = nan"):
        lyapunov_decay(t=T, s=s, varpi=0.1)


@pytest.mark.parametrize("metric", sorted(METRICS))
def test_a_nan_time_names_its_index(metric):
    t = T.copy()
    t[3] = np.nan
    with pytest.raises(SignalError, match=r"^t\[3\] = nan: not a finite time") as exc:
        METRICS[metric][0](t, S)
    one_line(exc)


@pytest.mark.parametrize("metric", sorted(METRICS))
def test_unsorted_time_names_the_index(metric):
    t = T.copy()
    t[10], t[11] = t[11], t[10]
    with pytest.raises(SignalError, match=r"^t\[11\] = 0\.01 s comes before t\[10\] = 0\.011 s: "
                                          "time must increase strictly") as exc:  # fmt: skip
        METRICS[metric][0](t, S)
    one_line(exc)


@pytest.mark.parametrize("metric", sorted(METRICS))
def test_a_repeated_time_stamp_names_the_index(metric):
    t = T.copy()
    t[21] = t[20]
    with pytest.raises(SignalError, match=r"^t\[21\] = 0\.02 s repeats t\[20\] = 0\.02 s"):
        METRICS[metric][0](t, S)


def test_unevenly_spaced_samples_are_refused_by_the_spectra_and_kept_elsewhere():
    t = T.copy()
    t[100:] += 0.5 * DT  # one step of 1.5 ms
    with pytest.raises(SignalError, match=r"^t is not evenly spaced: t\[100\] - t\[99\] = 0\.0015 s, "
                                          r"the median step is 0\.001 s") as exc:  # fmt: skip
        power_spectrum(t, U)
    one_line(exc)
    # The chattering keeps its total variation and step jumps and says why it has no
    # spectrum; the summary keeps every other metric.
    ch = chattering(t=t, u=U)
    assert ch.hf_power_fraction == [None, None] and ch.dominant_hf_hz == [None, None]
    assert ch.spectrum_not_measured.startswith("t is not evenly spaced: t[100] - t[99]")
    assert ch.tv == pytest.approx(total_variation(U).tolist(), rel=1e-12)
    m = summarize(run_of(t=t))
    assert m["chattering"]["hf_power_fraction"] == [None, None]
    assert "not evenly spaced" in m["chattering"]["spectrum_not_measured"]
    assert m["reaching_time_s"][0] is not None and m["lyapunov"]["V0"] is not None
    # Metrics that need no spectrum take such data.
    assert reaching_time(t=t, s=S)[0] is not None
    assert lyapunov_decay(t=t, s=S, varpi=0.1).V0 == pytest.approx(2.5)
    assert tracking_errors(t=t, e=S)["transient"].samples > 0
    # Jitter within 1 % of the step (e.g. rounded time stamps) is even spacing.
    jitter = T + 0.004 * DT * np.sin(np.arange(len(T)))
    assert power_spectrum(jitter, U)[1].shape[1] == 2


@pytest.mark.parametrize(
    ("call", "pattern"),
    [(lambda: total_variation(np.array([1.0])), r"^u has 1 sample; total variation needs at least 2$"),
     (lambda: power_spectrum(T[:10], U[:10]), r"^u has 10 samples; a spectrum needs at least 16$"),
     (lambda: chattering(t=T[:1], u=U[:1]), r"^u has 1 sample; chattering .* needs at least 2$"),
     (lambda: chattering(t=T, u=U, window=(1.0, 1.0005)), r"^u has 1 sample in the window; .* at least 2$"),
     (lambda: lyapunov_decay(t=T[:1], s=S[:1], varpi=0.1), r"^s has 1 sample; the Lyapunov .* at least 2$"),
     (lambda: summarize(run_of(t=T[:1], u=U[:1], s=S[:1], e=S[:1])), r"has 1 sample; .* at least 2$"),
     (lambda: tracking_errors(t=T[:0], e=S[:0]), r"no window holds a sample: e has 0 samples")],
)  # fmt: skip
def test_too_few_samples_say_how_many_there_are_and_are_needed(call, pattern):
    with pytest.raises(SignalError, match=pattern) as exc:
        call()
    one_line(exc)


def test_a_single_sample_is_no_verdict():
    # Was: bound_holds=True from one sample.
    with pytest.raises(SignalError, match="has 1 sample"):
        lyapunov_decay(t=T[:1], s=S[:1], varpi=0.1)
    with pytest.raises(SignalError, match="has 1 sample"):
        summarize(run_of(t=T[:1], u=U[:1], s=S[:1], e=S[:1]))


@pytest.mark.parametrize("metric", sorted(METRICS))
def test_lengths_that_differ_name_both(metric):
    call, name = METRICS[metric]
    with pytest.raises(SignalError, match=r"has 2000 samples, t has 2001") as exc:
        call(T, S[:-1])
    msg = one_line(exc)
    assert name is None or msg.startswith(f"{name} has 2000 samples")
    with pytest.raises(SignalError, match=r"has 2001 samples, t has 2000"):
        call(T[:-1], S)


def test_a_signal_of_a_wrong_shape_or_kind_is_a_signal_error():
    with pytest.raises(SignalError, match=r"u has shape \(2001, 2, 1\)"):
        chattering(t=T, u=U[:, :, None])
    with pytest.raises(SignalError, match=r"t has shape \(2001, 2\)"):
        reaching_time(t=np.column_stack([T, T]), s=S)
    with pytest.raises(SignalError, match="not an array of numbers"):
        total_variation(["a", "b"])
    with pytest.raises(SignalError, match="needs a result with t and u"):
        chattering()
    with pytest.raises(SignalError, match="needs a result with t and s"):
        reaching_time(SimpleNamespace(t=T))


def test_an_empty_window_names_the_window():
    with pytest.raises(SignalError, match=r"^window \[1\.0002, 1\.0008\) s holds no sample "
                                          r"\(the data cover t = 0 … 2 s\)$") as exc:  # fmt: skip
        chattering(t=T, u=U, window=(1.0002, 1.0008))
    one_line(exc)
    with pytest.raises(SignalError, match=r"^window \[5, end\) s starts after the last sample"):
        chattering(t=T, u=U, window=(5.0, None))
    with pytest.raises(SignalError, match=r"^window \[-3, -1\) s holds no sample"):
        reaching_time(t=T, s=S, start=-3.0, end=-1.0)


def test_every_window_of_tracking_empty_is_an_error_one_empty_is_not_measured():
    w = tracking_errors(t=T, e=S)  # 2 s: the disturbed window [3, end) is empty
    assert w["disturbed"].samples == 0
    assert w["disturbed"].as_dict()["max_joint_error_rad"] == [None, None]
    assert all(math.isnan(v) for v in w["disturbed"].max_joint_error_rad)
    with pytest.raises(
        SignalError, match=r"^no window holds a sample: a \[5, 6\) s, b \[7, end\) s"
    ):
        tracking_errors(t=T, e=S, windows={"a": (5.0, 6.0), "b": (7.0, None)})


@pytest.mark.parametrize(
    ("call", "pattern"),
    [(lambda: chattering(t=T, u=U, cutoff_hz=600.0),
      r"^cutoff_hz=600: allowed above 0 and below the Nyquist frequency 500 Hz of the data \(600 Hz is above it\)$"),
     (lambda: chattering(t=T, u=U, cutoff_hz=500.0), r"^cutoff_hz=500: allowed above 0 and below"),
     (lambda: chattering(t=T, u=U, cutoff_hz=0.0), r"^cutoff_hz=0: allowed above 0"),
     (lambda: chattering(t=T, u=U, cutoff_hz=-5.0), r"^cutoff_hz=-5: allowed above 0"),
     (lambda: chattering(t=T, u=U, cutoff_hz=np.nan), r"^cutoff_hz=nan: allowed above 0"),
     (lambda: reaching_time(t=T, s=S, threshold=-0.1), r"^threshold=-0\.1: allowed a finite number >= 0$"),
     (lambda: reaching_time(t=T, s=S, threshold=np.inf), r"^threshold=inf: allowed a finite number >= 0$"),
     (lambda: reaching_time(t=T, s=S, threshold=[0.1, 0.1, 0.1]),
      r"^threshold=\[0\.1, 0\.1, 0\.1\]: allowed one number, or one per joint \(2\)$"),
     (lambda: reaching_time(t=T, s=S, start=2.5),
      r"^window \[2\.5, end\) s starts after the last sample \(the data cover t = 0 … 2 s\); "
      r"allowed a start <= 2 s$"),
     (lambda: reaching_time(t=T, s=S, start=np.nan), r"^start=nan: allowed a finite number$"),
     (lambda: reaching_time(t=T, s=S, start=1.0, end=0.5), r"^window=\(1, 0\.5\): allowed start < end$"),
     (lambda: chattering(t=T, u=U, window=(1.0, 1.0)), r"^window=\(1, 1\): allowed start < end$"),
     (lambda: chattering(t=T, u=U, window=(np.nan, 1.0)), r"^window start=nan: allowed a finite number$"),
     (lambda: tracking_errors(t=T, e=S, windows={"w": (2.0, 1.0)}), r"^windows\['w'\]=\(2, 1\): allowed start < end$"),
     (lambda: lyapunov_decay(t=T, s=S, threshold=-1.0), r"^threshold=-1: allowed a finite number >= 0$"),
     (lambda: lyapunov_decay(t=T, s=S, varpi=0.0), r"^varpi=0: allowed a finite number > 0$"),
     (lambda: lyapunov_decay(t=T, s=S, varpi=np.nan), r"^varpi=nan: allowed a finite number > 0$"),
     (lambda: power_spectrum(T, U, segment=8), r"^segment=8: allowed a whole number >= 16$"),
     (lambda: power_spectrum(T, U, segment=100.5), r"^segment=100\.5: allowed a whole number >= 16$"),
     (lambda: summarize(run_of(), reach_threshold=-1.0), r"^reach_threshold=-1: allowed a finite number >= 0$"),
     (lambda: summarize(run_of(), v_threshold=np.nan), r"^v_threshold=nan: allowed a finite number >= 0$"),
     (lambda: summarize(run_of(), disturbance_onset_s=np.inf), r'^disturbance_onset_s=inf: allowed a finite number, None or "recorded"$'),
     (lambda: summarize(run_of(), cutoff_hz=0.0), r"^cutoff_hz=0: allowed a finite number > 0$")],
)  # fmt: skip
def test_an_option_out_of_range_names_the_value_and_what_is_allowed(call, pattern):
    with pytest.raises(SignalError, match=pattern) as exc:
        call()
    one_line(exc)
    if not one_line(exc).startswith(("window ", "window=")):
        assert exc.value.parameter is not None


# --------------------------------------------------------------------------- not measured
def test_the_lyapunov_bound_is_not_judged_without_samples_above_the_threshold():
    # Was: bound_holds=True (a verdict) with nothing to judge.
    d = lyapunov_decay(t=T, s=np.zeros((len(T), 2)), varpi=0.1)
    assert d.bound_holds is None and d.bound_violation_fraction is None
    assert d.time_below_threshold_s == 0.0 and d.settled_below_threshold_s == 0.0
    assert d.decay_rate_per_s is None  # V(0) = 0: no rate
    none = lyapunov_decay(t=T, s=S)  # no varpi: nothing claimed, nothing judged
    assert none.bound_holds is None and none.finite_time_estimate_s is None
    assert none.varpi is None


def test_summarize_marks_what_it_cannot_measure_as_none():
    m = summarize(run_of(), disturbance_onset_s=3.0)  # the run ends at 2 s
    assert m["rereaching_time_s"] == [None, None]
    assert m["tracking"]["disturbed"]["max_joint_error_rad"] == [None, None]
    assert m["reaching_time_s"][0] == pytest.approx(np.log(100) / 5, abs=DT)
    json.dumps(m, allow_nan=False)


def test_summarize_of_a_coarse_run_does_not_measure_power_above_its_nyquist():
    # 100 Hz sampling: nothing above 50 Hz can be seen. chattering() refuses the cut-off;
    # summarize, which simulate runs on every result, says "not measured" instead.
    t = np.arange(0, 2, 0.01)
    run = run_of(t=t, u=np.sin(t)[:, None], s=np.exp(-t)[:, None], e=np.exp(-t)[:, None])
    with pytest.raises(SignalError, match=r"^cutoff_hz=50: allowed above 0 and below .* 50 Hz"):
        chattering(run)
    ch = summarize(run)["chattering"]
    assert ch["hf_power_fraction"] == [None] and ch["dominant_hf_hz"] == [None]
    assert ch["tv_per_s"][0] > 0 and ch["cutoff_hz"] == 50.0
    assert summarize(run, cutoff_hz=10.0)["chattering"]["hf_power_fraction"][0] is not None


def test_a_short_window_has_no_spectrum_but_its_other_figures():
    ch = chattering(t=T[:10], u=U[:10])
    assert ch.hf_power_fraction == [None, None] and ch.dominant_hf_hz == [None, None]
    assert all(v > 0 for v in ch.tv) and ch.duration_s == pytest.approx(9 * DT)


def test_a_diverged_run_truncated_at_its_divergence_is_analysed():
    # simulate cuts a diverged run's arrays before the first bad sample: all finite.
    k = 1450
    run = run_of(t=T[:k], u=U[:k] * np.exp(T[:k, None]), s=S[:k] + T[:k, None], e=S[:k])
    m = summarize(run)
    assert m["rereaching_time_s"] == [None, None]
    assert m["lyapunov"]["bound_holds"] is False  # |s| grows: the bound is broken, measured
    assert m["tracking"]["disturbed"]["samples"] == 0
    assert all(v is not None for v in m["chattering"]["hf_power_fraction"])
    json.dumps(m, allow_nan=False)


def test_an_end_effector_error_of_nan_throughout_means_not_applicable():
    nan = np.full((len(T), 2), np.nan)
    w = tracking_errors(t=T, e=S, ee_error=nan)
    assert math.isnan(w["transient"].max_ee_error_m)
    part = np.zeros((len(T), 2))
    part[5, 1] = np.nan
    with pytest.raises(SignalError, match=r"^ee_error\[5, 1\] = nan at t = 0\.005 s"):
        tracking_errors(t=T, e=S, ee_error=part)


def test_saved_result_errors_are_signal_errors(tmp_path):
    assert issubclass(SavedResultError, SignalError) and issubclass(SignalError, ValueError)
    with pytest.raises(SignalError, match="no such file"):
        load_saved(tmp_path / "missing.npz")
    with pytest.raises(SavedResultError, match=r"a folder without result\.npz"):
        load_saved(tmp_path)
    (tmp_path / "broken.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(SavedResultError, match=r"broken\.npz': not a result NPZ \(BadZipFile"):
        load_saved(tmp_path / "broken.npz")
    # A text file NumPy would unpickle: said so, without NumPy's advice to load it unsafely.
    (tmp_path / "text.npz").write_text("t,u,s\n0,1,2\n")
    with pytest.raises(
        SavedResultError,
        match=r"^'[^']*text\.npz': not an NPZ archive, and "
        r"NumPy would read it as a pickle, which is never loaded$",
    ):
        load_saved(tmp_path / "text.npz")
    # Another program's NPZ: the arrays it lacks, by name.
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(
        SavedResultError,
        match=r"other\.npz': holds no metadata, t, u, s, "
        r"theta, theta_d; not a result that simulate --out or to_npz wrote$",
    ):
        load_saved(tmp_path / "other.npz")


# --------------------------------------------------------------------------- the CLI
def write_npz(path, t=T, u=U, s=S, meta=None):
    """What ``SimulationResult.to_npz`` writes, as far as ``load_saved`` reads it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    n = np.shape(s)[0]
    np.savez(path, t=t, u=u, s=s, theta=np.zeros((n, 2)), theta_d=np.zeros((n, 2)),
             metadata=json.dumps(meta or {"controller": "test", "varpi": 0.1}))  # fmt: skip
    return path


def write_csv(path, t=T, u=U, s=S):
    data = np.column_stack([t, u, s])
    np.savetxt(path, data, delimiter=",", header="t,u_1,u_2,s_1,s_2", comments="", fmt="%.17g")
    return path


def analyze(capsys, *argv) -> tuple[int, str, str]:
    try:
        code = main(["analyze", *map(str, argv)])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("fivebar-smc analyze: error: "), err
    return lines[0]


def test_analyze_reads_the_folder_simulate_out_made(tmp_path, capsys):
    write_npz(tmp_path / "run" / "result.npz")
    code, out, err = analyze(capsys, tmp_path / "run", "--json")
    assert code == 0 and err == ""
    m = json.loads(out)
    assert m["rereaching_time_s"] == [None, None]  # the default onset, 3 s, is past a 2 s run
    code, out, err = analyze(capsys, tmp_path / "run")
    assert code == 0 and "after the disturbance = not measured" in out
    code, out, err = analyze(capsys, tmp_path)
    assert code == 2 and "a folder without result.npz" in error_line(err)


def _nan_t(t):
    t = t.copy()
    t[3] = np.nan
    return t


def _swap(t):
    t = t.copy()
    t[10], t[11] = t[11], t[10]
    return t


def _repeat(t):
    t = t.copy()
    t[21] = t[20]
    return t


def _nan_at(x, k, j=0, value=np.nan):
    x = x.copy()
    x[k, j] = value
    return x


#: Bad data as written to a file, and what the error line says. A CSV's columns have one
#: length, so lengths that differ are an NPZ's; a one-row CSV is refused when it is read.
BAD_FILES = [
    ("npz", {"s": _nan_at(S, 501, 1)}, r"s\[501, 1\] = nan at t = 0\.501 s: not finite"),
    ("csv", {"s": _nan_at(S, 501, 1)}, r"s\[501, 1\] = nan at t = 0\.501 s: not finite"),
    ("npz", {"u": _nan_at(U, 7)}, r"u\[7, 0\] = nan at t = 0\.007 s"),
    ("csv", {"u": _nan_at(U, 7, 1, -np.inf)}, r"u\[7, 1\] = -inf at t = 0\.007 s"),
    ("npz", {"t": _nan_t(T)}, r"t\[3\] = nan: not a finite time"),
    ("csv", {"t": _nan_t(T)}, r"t\[3\] = nan: not a finite time"),
    ("npz", {"t": _swap(T)}, r"t\[11\] = 0\.01 s comes before t\[10\] = 0\.011 s"),
    ("csv", {"t": _swap(T)}, r"t\[11\] = 0\.01 s comes before t\[10\] = 0\.011 s"),
    ("npz", {"t": _repeat(T)}, r"t\[21\] = 0\.02 s repeats t\[20\] = 0\.02 s"),
    ("csv", {"t": _repeat(T)}, r"t\[21\] = 0\.02 s repeats t\[20\] = 0\.02 s"),
    ("npz", {"t": T[:1], "u": U[:1], "s": S[:1]}, r"u has 1 sample; chattering .* needs at least 2$"),
    ("csv", {"t": T[:1], "u": U[:1], "s": S[:1]}, r"needs at least 2 rows of data$"),
    ("npz", {"t": T[:-1]}, r"u has 2001 samples, t has 2000"),
    ("npz", {"s": S[:-1]}, r"e has 2000 samples, t has 2001"),
]  # fmt: skip


@pytest.mark.parametrize(("kind", "arrays", "pattern"), BAD_FILES)
def test_analyze_exits_2_with_one_line_on_bad_data(tmp_path, capsys, kind, arrays, pattern):
    write = write_npz if kind == "npz" else write_csv
    path = write(tmp_path / f"bad.{kind}", **arrays)
    code, out, err = analyze(capsys, path)
    assert code == 2 and out == ""
    line = error_line(err)
    assert re.search(pattern, line), line


@pytest.mark.parametrize(
    ("flags", "pattern"),
    [(["--cutoff", "600"], r"--cutoff 600: allowed above 0 and below the Nyquist frequency 500 Hz"),
     (["--cutoff", "0"], r"argument --cutoff: '0': needs a finite number > 0"),
     (["--cutoff", "-5"], r"argument --cutoff: '-5': needs a finite number > 0"),
     (["--reach-threshold", "-1"], r"argument --reach-threshold: '-1': needs a finite number > 0"),
     (["--reach-threshold", "nan"], r"argument --reach-threshold: 'nan': needs a finite number > 0"),
     (["--onset", "2.5"], r"--onset 2\.5: past the end of the data \(t ends at 2 s\); allowed at most 2"),
     (["--onset", "3"], r"--onset 3: past the end of the data"),
     (["--onset", "nan"], r"argument --onset: 'nan': needs a finite time in s, or none"),
     (["--onset=-inf"], r"argument --onset: '-inf': needs a finite time in s, or none"),
     (["--onset", "inf"], r"argument --onset: 'inf': needs a finite time in s, or none")],
)  # fmt: skip
def test_analyze_exits_2_on_an_option_out_of_range(tmp_path, capsys, flags, pattern):
    path = write_npz(tmp_path / "run" / "result.npz")
    code, out, err = analyze(capsys, path, *flags)
    assert code == 2 and out == ""
    line = error_line(err)
    assert re.search(pattern, line), line


def test_analyze_exits_2_on_joint_arrays_of_different_shapes(tmp_path, capsys):
    path = tmp_path / "shapes.npz"
    np.savez(path, t=T, u=U, s=S, theta=np.zeros((len(T), 2)), theta_d=np.zeros((len(T), 3)),
             metadata=json.dumps({}))  # fmt: skip
    code, out, err = analyze(capsys, path)
    assert out == ""
    assert code == 2
    assert "theta has shape (2001, 2), theta_d has (2001, 3); needs one shape" in error_line(err)


def test_analyze_s_defaults_past_the_data_are_not_measured_given_values_are_errors(
    tmp_path, capsys
):
    t = np.arange(0, 2, 0.01)  # 100 Hz for 2 s: the default cut-off 50 Hz and onset 3 s lie past it
    x = np.column_stack([np.sin(t), np.cos(t)])
    path = write_npz(tmp_path / "coarse.npz", t=t, u=x, s=x)
    code, out, err = analyze(capsys, path)
    assert code == 0 and err == ""
    assert (
        "spectrum: not measured (the cut-off 50 Hz is not below the data's Nyquist frequency 50 Hz)"
        in out
        and "after the disturbance = not measured" in out
    )
    code, out, err = analyze(capsys, path, "--cutoff", "50")
    assert code == 2
    assert error_line(err).endswith(
        "--cutoff 50: allowed above 0 and below the Nyquist frequency 50 Hz of the data (50 Hz is at it)"
    )
    code, out, err = analyze(capsys, path, "--onset", "3")
    assert code == 2 and "--onset 3: past the end of the data (t ends at 1.99 s)" in error_line(err)
    code, out, err = analyze(capsys, path, "--cutoff", "20", "--onset", "1")
    assert code == 0 and "power at and above 20 Hz = [" in out


def test_analyze_prints_not_measured_not_a_verdict(tmp_path, capsys):
    # s identically 0: no sample above the threshold, so the bound is not judged.
    path = write_npz(tmp_path / "zero.npz", s=np.zeros_like(S))
    code, out, err = analyze(capsys, path)
    assert code == 0 and err == ""
    assert "holds: not measured" in out
    code, out, err = analyze(capsys, path, "--json")
    assert json.loads(out)["lyapunov"]["bound_holds"] is None
    code, out, err = analyze(capsys, path, "--onset", "1")
    assert code == 0 and "after the disturbance = [0, 0] s" in out


# --------------------------------------------------------------------------- properties
@st.composite
def data(draw):
    """Random ``t`` and a signal: random lengths, shuffled or repeated time, NaN and inf.

    About half the draws are good data (so the figures are checked too), the rest break
    one rule or several.
    """
    n = draw(st.sampled_from([0, 1, 2, 5, 16, 17, 40, 60]) | st.integers(0, 60))
    kinds = ["uniform"] * 4 + ["jittered", "sorted", "shuffled", "repeated", "raw"]
    kind = draw(st.sampled_from(kinds))
    step = draw(st.sampled_from([1e-3, 0.01, 0.5]))
    t = np.arange(n) * step + draw(st.floats(-1, 1))
    if kind == "raw":
        t = np.array(draw(st.lists(st.floats(-10, 10), min_size=n, max_size=n)), float)
    elif kind == "jittered":  # within the 1 % a spectrum allows
        t = t + np.array(draw(st.lists(st.floats(0, 0.004 * step), min_size=n, max_size=n)))
    elif kind == "sorted":  # increasing, unevenly spaced
        t = np.sort(t + np.array(draw(st.lists(st.floats(0, step), min_size=n, max_size=n))))
    elif kind == "shuffled" and n > 1:
        t = t[np.array(draw(st.permutations(range(n))))]
    elif kind == "repeated" and n > 1:
        k = draw(st.integers(1, n - 1))
        t[k] = t[k - 1]
    m = max(n + draw(st.sampled_from([0] * 8 + [-1, 1])), 0)
    cols = draw(st.integers(1, 3))
    x = np.array(draw(st.lists(st.floats(-1e3, 1e3), min_size=m * cols, max_size=m * cols)))
    x = x.reshape(m, cols)
    special = st.sampled_from([np.nan, np.inf, -np.inf, 1e200])
    if m and draw(st.sampled_from([False] * 3 + [True])):
        x[draw(st.integers(0, m - 1)), draw(st.integers(0, cols - 1))] = draw(special)
    if n and draw(st.sampled_from([False] * 5 + [True])):
        t[draw(st.integers(0, n - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    return t, x


def finite_or_none(v) -> bool:
    """Every number in ``v`` finite, or None ("not measured")."""
    if v is None or isinstance(v, bool | str | int):
        return True
    if isinstance(v, dict):
        return all(finite_or_none(x) for x in v.values())
    if isinstance(v, list | tuple):
        return all(finite_or_none(x) for x in v)
    if hasattr(v, "as_dict"):
        return finite_or_none(v.as_dict())
    return bool(np.all(np.isfinite(np.asarray(v, float))))


PROPERTY = settings(derandomize=True, max_examples=50, deadline=None)
#: A threshold, cut-off, varpi or window start: mostly allowed, sometimes not.
OPTION = st.floats(1e-3, 20) | st.sampled_from([1e-2, 0.5, 5.0, np.nan, np.inf, 0.0, -1.0, 600.0])


@pytest.mark.parametrize("metric", sorted(METRICS))
@PROPERTY
@given(arrays=data(), option=OPTION)
def test_a_metric_gives_finite_figures_or_a_signal_error(metric, arrays, option):
    t, x = arrays
    calls = {
        "tracking_errors": lambda: tracking_errors(t=t, e=x, windows={"w": (option, None)}),
        "chattering": lambda: chattering(t=t, u=x, cutoff_hz=option),
        "power_spectrum": lambda: power_spectrum(t, x),
        "reaching_time": lambda: reaching_time(t=t, s=x, threshold=option, start=float(np.nan_to_num(t[:1].sum()))),
        "lyapunov_decay": lambda: lyapunov_decay(t=t, s=x, varpi=option, threshold=abs(option)),
        "summarize": lambda: summarize(run_of(t=t, u=x, s=x, e=x), cutoff_hz=abs(option) or 1.0),
    }  # fmt: skip
    try:
        out = calls[metric]()
    except SignalError as exc:
        assert "\n" not in str(exc) and str(exc)
        return
    assert finite_or_none(out), out


@PROPERTY
@given(arrays=data())
def test_total_variation_gives_finite_figures_or_a_signal_error(arrays):
    _, x = arrays
    try:
        tv = total_variation(x)
    except SignalError:
        return
    assert np.all(np.isfinite(tv)) and np.all(tv >= 0)


@PROPERTY
@given(arrays=data())
def test_load_saved_and_analyze_give_figures_or_exit_2(tmp_path_factory, arrays):
    t, x = arrays
    path = tmp_path_factory.mktemp("prop") / "result.npz"
    write_npz(path, t=t, u=x, s=x)
    try:
        m = summarize(load_saved(path))
    except SignalError:
        return
    assert finite_or_none(m)


def test_the_spectrum_figures_take_a_power_spectrum_as_it_comes_and_refuse_a_bad_cutoff():
    # The trial's cases: power_spectrum of a 1-D u gives psd (F, 1), which crashed
    # dominant_oscillation; a cut-off above Nyquist, inf or nan gave a share of 0, and a
    # negative one a share of 1, read as verdicts.
    from fivebar_smc.analysis.chatter import (
        dominant_oscillation,
        high_frequency_fraction,
        power_spectrum,
    )

    t = np.arange(0, 2, 1e-3)
    f, psd = power_spectrum(t, 0.05 * np.sin(2 * np.pi * 150 * t))
    assert psd.shape == (513, 1)
    freq, amplitude = dominant_oscillation(f, psd, 50.0)
    assert abs(freq - 150.0) < 0.01 and abs(amplitude - 0.05) < 1e-4
    assert dominant_oscillation(f, psd[:, 0], 50.0) == (freq, amplitude)
    for cutoff in (600.0, 500.0, np.inf, np.nan, -5.0, 0.0):
        for figure in (high_frequency_fraction, dominant_oscillation):
            with pytest.raises(SignalError, match=r"^cutoff_hz=.*: allowed a finite number > 0 "
                                                  r"below the spectrum's last bin, 500 Hz$"):  # fmt: skip
                figure(f, psd, cutoff)
    with pytest.raises(SignalError, match=r"^f of shape \(510,\) and psd of shape \(513, 1\)"):
        dominant_oscillation(f[:-3], psd, 50.0)
    with pytest.raises(SignalError, match=r"^psd of shape \(513, 2\): allowed one column"):
        dominant_oscillation(f, np.hstack([psd, psd]), 50.0)
