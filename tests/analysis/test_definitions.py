"""The chattering definitions (DESIGN §7) against analytic signals, windows and refusals."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.signal as sps

from fivebar_smc.analysis.chatter import (
    MAIN_LOBE_BINS,
    band_start,
    chattering,
    power_spectrum,
)
from fivebar_smc.analysis.signals import SignalError
from fivebar_smc.analysis.summary import summarize

FS = 1000.0
T = np.arange(0, 10, 1 / FS)  # 10 s at 1 kHz, as the paper's runs
DF = FS / 1024  # the bin spacing of the default segment


def tone(A, f, t=T, phase=0.3):
    return A * np.sin(2 * np.pi * f * t + phase)


@pytest.mark.parametrize("f0", [50.0, 50.3, 51.0, 73.1, 200.0])
def test_a_tone_at_or_above_the_cutoff_counts_whole_with_its_amplitude(f0):
    ch = chattering(t=T, u=tone(0.1, f0)[:, None], cutoff_hz=50.0)
    # All of its power but the Hann window's side lobes below the band edge (< 0.05 %).
    assert ch.hf_power_fraction[0] == pytest.approx(1.0, abs=5e-4)
    assert ch.dominant_hf_hz[0] == pytest.approx(f0, abs=0.1 * DF)
    assert ch.dominant_hf_amplitude[0] == pytest.approx(0.1, rel=2e-3)


def test_the_issue_s_50_hz_tone_beside_slow_content_is_counted_whole():
    # 0.04 N m at 50 Hz on a 1 N m, 5 Hz motion: analytic share 0.04^2 / (0.04^2 + 1).
    u = tone(1.0, 5.0) + tone(0.04, 50.0)
    ch = chattering(t=T, u=u[:, None])
    share = 0.04**2 / (0.04**2 + 1.0)
    assert ch.hf_power_fraction[0] == pytest.approx(share, rel=5e-3)
    assert ch.dominant_hf_hz[0] == pytest.approx(50.0, abs=0.1 * DF)
    assert ch.dominant_hf_amplitude[0] == pytest.approx(0.04, rel=5e-3)


@pytest.mark.parametrize("f0", [45.0, 30.0, 5.0])
def test_a_tone_below_the_band_edge_counts_not_at_all_and_is_not_dominant(f0):
    assert f0 <= 50.0 - 2 * MAIN_LOBE_BINS * DF  # below the transition of the main lobe
    ch = chattering(t=T, u=tone(0.1, f0)[:, None], cutoff_hz=50.0)
    assert ch.hf_power_fraction[0] < 5e-4
    assert ch.dominant_hf_hz[0] is None and ch.dominant_hf_amplitude[0] is None


@pytest.mark.parametrize(
    "signal, detrend",
    [(np.full_like(T, 0.5), "constant"), (np.zeros_like(T), "constant"),
     (0.1 * T + 0.3, "linear")],
    ids=["constant", "zero", "ramp-detrended-linearly"],
)  # fmt: skip
def test_a_signal_with_no_power_after_detrending_has_no_high_frequency_share(signal, detrend):
    # 0 / 0: not a share of 0 that reads as "no chattering", but not measured, and said why;
    # beside it, a tone keeps its share.
    u = np.column_stack([signal, tone(0.1, 120.0)])
    ch = chattering(t=T, u=u, cutoff_hz=50.0, detrend=detrend)
    assert ch.hf_power_fraction[0] is None
    assert ch.hf_power_fraction[1] == pytest.approx(1.0, abs=5e-4)
    assert ch.spectrum_not_measured.startswith("u1: no power above round-off")
    assert ch.tv[0] == pytest.approx(np.abs(np.diff(signal)).sum())


def test_a_ramp_detrended_by_its_mean_keeps_its_share():
    ch = chattering(t=T, u=(0.1 * T)[:, None], cutoff_hz=50.0, detrend="constant")
    assert ch.hf_power_fraction[0] is not None and ch.hf_power_fraction[0] < 1e-3
    assert ch.spectrum_not_measured is None


def test_the_band_edge_is_the_main_lobe_below_the_cutoff():
    f = np.fft.rfftfreq(1024, 1 / FS)
    k = band_start(f, 50.0)
    assert f[k] > 50.0 - MAIN_LOBE_BINS * DF >= f[k - 1]


def test_a_chirp_counts_the_share_of_its_sweep_above_the_cutoff_and_has_no_dominant():
    # A linear sweep of constant amplitude spends (80 - 50) / (80 - 20) of its time above 50 Hz.
    u = sps.chirp(T, f0=20.0, t1=T[-1], f1=80.0)
    ch = chattering(t=T, u=u[:, None])
    assert ch.hf_power_fraction[0] == pytest.approx(0.5, abs=0.02)
    assert ch.dominant_hf_hz[0] is None


def test_white_noise_has_its_density_its_share_of_bins_and_no_dominant(rng):
    sigma = 0.2
    u = sigma * rng.normal(size=(len(T), 3))
    f, psd = power_spectrum(T, u)
    level = 2 * sigma**2 / FS  # one-sided density of white noise of variance sigma^2
    assert psd[1:-1].mean() == pytest.approx(level, rel=0.02)
    ch = chattering(t=T, u=u)
    share = (len(f) - band_start(f, 50.0)) / len(f)  # flat: the band's share of the bins
    # Each bin's share of a flat spectrum; the estimate's scatter (18 segments) is 0.005.
    assert ch.hf_power_fraction == pytest.approx([share] * 3, abs=0.02)
    assert ch.dominant_hf_hz == [None, None, None]


def test_a_tone_in_noise_gives_its_amplitude_above_the_floor(rng):
    u = tone(0.05, 120.0) + 0.05 * rng.normal(size=len(T))
    ch = chattering(t=T, u=u[:, None])
    assert ch.dominant_hf_hz[0] == pytest.approx(120.0, abs=0.2 * DF)
    assert ch.dominant_hf_amplitude[0] == pytest.approx(0.05, rel=0.05)


def test_a_tone_under_a_slow_drift_keeps_its_amplitude_and_detrending_sets_the_share():
    drift = 2.0 * T / T[-1]  # 2 N m over the run
    u = (tone(0.1, 60.0) + drift)[:, None]
    for detrend in ("constant", "linear"):
        ch = chattering(t=T, u=u, detrend=detrend)
        assert ch.dominant_hf_hz[0] == pytest.approx(60.0, abs=0.1 * DF)
        assert ch.dominant_hf_amplitude[0] == pytest.approx(0.1, rel=5e-3)
    # A line is removed whole by the linear detrend: the tone alone is left.
    assert chattering(t=T, u=u, detrend="linear").hf_power_fraction[0] == pytest.approx(1, abs=1e-3)
    # The mean leaves each segment's ramp c = k - (N - 1) / 2 times the slope per sample; its
    # Hann-weighted power sum(c^2 w^2) / sum(w^2) enters the total, beside the tone's A^2 / 2.
    c, w = np.arange(1024) - 511.5, 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(1024) / 1024)
    ramp_power = (2.0 / T[-1] / FS) ** 2 * (c**2 * w**2).sum() / (w**2).sum()
    lower = chattering(t=T, u=u).hf_power_fraction[0]
    assert lower < 0.9 and lower == pytest.approx(0.005 / (0.005 + ramp_power), rel=1e-3)


def test_a_floor_of_1e_9_of_the_power_is_no_oscillation(rng):
    # The issue's case: a slow motion and a noise floor holding ~1e-9 of the power above the
    # cut-off. Its first bin is no peak; no bin stands 10 times above its neighbours.
    u = tone(1.0, 1.0) + 3e-5 * rng.normal(size=len(T))
    ch = chattering(t=T, u=u[:, None])
    assert 1e-10 < ch.hf_power_fraction[0] < 1e-8 and ch.dominant_hf_hz[0] is None


# -------------------------------------------------------------------- windows, reasons
def _run(t=T, u=None, s=None):
    u = np.column_stack([tone(0.1, 50.0, t), tone(1.0, 2.0, t)]) if u is None else u
    s = np.column_stack([np.exp(-5 * t), np.exp(-5 * t) + (t > 5)]) if s is None else s
    return SimpleNamespace(t=t, u=u, s=s, e=s, ee_error=None, varpi=None)


def test_a_window_gives_every_figure_of_its_samples_only():
    run = _run()
    m = summarize(run, window=(1.0, 3.0))
    keep = (T >= 1.0) & (T < 3.0)
    ch = chattering(t=T[keep], u=run.u[keep])
    assert m["chattering"]["tv"] == pytest.approx(ch.tv, rel=1e-12)
    assert m["chattering"]["hf_power_fraction"] == pytest.approx(ch.hf_power_fraction, rel=1e-12)
    assert list(m["tracking"]) == ["window"] and m["window"] == [1.0, 3.0]
    assert m["tracking"]["window"]["samples"] == keep.sum()
    assert m["reaching_time_s"] == [0.0, 0.0]  # from 1 s, |s| < 0.01 throughout


def test_without_a_disturbance_there_is_no_disturbed_window_nor_re_reaching():
    m = summarize(_run(), disturbance_onset_s=None)
    assert list(m["tracking"]) == ["transient", "steady"]
    assert "rereaching_time_s" not in m
    assert list(summarize(_run())["tracking"]) == ["transient", "steady", "disturbed"]


def test_not_reached_and_not_measured_say_what_they_mean():
    m = summarize(_run(t=T[:2500], u=_run().u[:2500], s=_run().s[:2500]), disturbance_onset_s=3.0)
    assert m["reaching_status"] == ["reached", "reached"]
    assert m["rereaching_status"] == ["not measured", "not measured"]
    m = summarize(_run())
    assert m["reaching_status"] == ["reached", "not reached"]  # joint 2 leaves at 5 s for good


def test_uneven_steps_refuse_the_spectrum_only():
    t = T.copy()
    t[5000:] += 0.4 / FS
    ch = chattering(t=t, u=_run().u)
    assert ch.hf_power_fraction == [None, None] and "not evenly spaced" in ch.spectrum_not_measured
    assert ch.tv[0] > 0
    with pytest.raises(SignalError, match="not evenly spaced"):
        power_spectrum(t, _run().u)


def test_the_nyquist_comparison_has_a_tolerance():
    t = np.arange(0, 2, 0.01)  # 100 Hz: the computed Nyquist frequency is 50.000000000001 Hz
    u = np.sin(2 * np.pi * 3 * t)[:, None]
    with pytest.raises(
        SignalError, match=r"^cutoff_hz=50: .* Nyquist frequency 50 Hz .*\(50 Hz is at it\)$"
    ):
        chattering(t=t, u=u, cutoff_hz=50.0)
    with pytest.raises(
        SignalError, match=r"^cutoff_hz=60: .* Nyquist frequency 50 Hz .*\(60 Hz is above it\)$"
    ):
        chattering(t=t, u=u, cutoff_hz=60.0)
    assert chattering(t=t, u=u, cutoff_hz=49.0).hf_power_fraction[0] is not None


def test_a_path_error_with_an_orientation_is_not_labelled_in_m():
    run = _run()
    run.ee_error = np.zeros((len(T), 3))
    assert summarize(run)["ee_error_units"] == "m and rad"
    run.ee_error = np.zeros((len(T), 2))
    assert summarize(run)["ee_error_units"] == "m"


def test_analyze_window_and_onset_none(tmp_path, capsys):
    from fivebar_smc.toolbox.app.cli import main

    run = _run()
    path = tmp_path / "r.npz"
    np.savez(path, t=run.t, u=run.u, s=run.s, theta=run.s, theta_d=np.zeros_like(run.s),
             metadata=json.dumps({"controller": "test"}))  # fmt: skip
    code = main(["analyze", str(path), "--window", "1:3", "--onset", "none", "--json"])
    m = json.loads(capsys.readouterr().out)
    assert code == 0 and m["window"] == [1.0, 3.0] and "rereaching_time_s" not in m
    # The onset used, and where it came from: the flag.
    assert m.pop("disturbance_onset_from") == "--onset" and m["disturbance_onset_s"] is None
    # The actuator's figures of the window; the file records no limit, so no share at it.
    assert m.pop("actuator")["saturation_not_measured"] == "the file records no torque limit"
    assert m == json.loads(json.dumps(summarize(run, window=(1.0, 3.0), disturbance_onset_s=None)))
    with pytest.raises(SystemExit) as exc:
        main(["analyze", str(path), "--window", "3:1"])
    assert exc.value.code == 2 and "--window: '3:1': needs A:B" in capsys.readouterr().err
    assert main(["analyze", str(path), "--window", "1:"]) == 0
    out = capsys.readouterr().out
    assert (
        "over [1, end) s" in out
        and "dominant oscillation = [50 Hz of amplitude 0.09999 N m, no dominant oscillation]"
        in out
    )


def test_importing_and_running_the_summary_loads_neither_scipy_nor_sympy():
    code = (
        "import sys, numpy as np\n"
        "from types import SimpleNamespace\n"
        "import fivebar_smc.analysis.summary as m\n"
        "t = np.arange(0, 4, 1e-3); x = np.column_stack([np.sin(50 * t), np.exp(-t)])\n"
        "r = SimpleNamespace(t=t, u=x, s=x, e=x, ee_error=None, varpi=0.1, u_cmd=x,\n"
        "    controller='c', surface=None, scenario='s', diverged=False, diverged_at_s=None,\n"
        "    divergence_reason=None, wall_s=0.0, provenance={})\n"
        "m.run_summary(r, integrator='rk4')\n"
        "import fivebar_smc.analysis.stability\n"
        "print(sorted({k.split('.')[0] for k in sys.modules} & {'scipy', 'sympy'}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_tracking_windows_follow_the_scenario_s_onset():
    from fivebar_smc.analysis.tracking import WINDOWS, tracking_windows

    assert tracking_windows(3.0) == WINDOWS
    assert tracking_windows(2.5) == {
        "transient": (0.0, 1.0),
        "steady": (1.0, 2.5),
        "disturbed": (2.5, None),
    }
    assert tracking_windows(0.5) == {"transient": (0.0, 0.5), "disturbed": (0.5, None)}
    assert tracking_windows(None) == {"transient": (0.0, 1.0), "steady": (1.0, None)}


@pytest.mark.parametrize(("torque", "windows"), [([0.0, 0.0], ["transient", "steady"]),
                                                 ([2.0, 2.0], ["transient", "steady", "disturbed"])])  # fmt: skip
def test_analyze_takes_the_windows_of_the_scenario_the_file_records(
    tmp_path, capsys, torque, windows
):
    from fivebar_smc.analysis.saved import load_saved
    from fivebar_smc.toolbox.app.cli import main

    run = _run()
    meta = {
        "controller": "test",
        "provenance": {"scenario": {"disturbance": {"torque_Nm": torque, "onset_s": 2.5}}},
    }
    path = tmp_path / "r.npz"
    np.savez(path, t=run.t, u=run.u, s=run.s, theta=run.s, theta_d=np.zeros_like(run.s),
             metadata=json.dumps(meta))  # fmt: skip
    assert load_saved(path).disturbance_onset_s == (2.5 if any(torque) else None)
    assert main(["analyze", str(path), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert list(m["tracking"]) == windows and ("rereaching_time_s" in m) == any(torque)
    if any(torque):
        assert m["tracking"]["steady"]["samples"] == 1500  # [1, 2.5) s at 1 kHz
    assert main(["analyze", str(path), "--onset", "3", "--json"]) == 0  # a given onset wins
    assert list(json.loads(capsys.readouterr().out)["tracking"]) == [
        "transient",
        "steady",
        "disturbed",
    ]
