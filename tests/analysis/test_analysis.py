"""Metrics on synthetic signals with known answers (no simulation)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fivebar_smc.analysis.chatter import chattering, power_spectrum, total_variation
from fivebar_smc.analysis.lyapunov import lyapunov_decay
from fivebar_smc.analysis.reaching import reaching_time
from fivebar_smc.analysis.saved import SavedResultError, load_saved
from fivebar_smc.analysis.stability import controller_surfaces, routh_hurwitz
from fivebar_smc.analysis.summary import summarize
from fivebar_smc.analysis.tracking import tracking_errors

DT = 1e-3
T = np.arange(0, 10 + DT / 2, DT)


@pytest.mark.parametrize(
    ("A", "f", "duration"), [(1.0, 5.0, 2.0), (0.3, 40.0, 1.0), (2.0, 1.0, 10.0)]
)
def test_total_variation_of_a_sine_is_4AfT(A, f, duration):
    t = np.arange(0, duration + DT / 2, DT)
    u = A * np.sin(2 * np.pi * f * t)
    # Sampling can miss a peak by half a step: the sampled TV is short of 4AfT by at most
    # a factor 1 - cos(pi f dt), and never above it.
    rel = 1 - np.cos(np.pi * f * DT) + 1e-9
    tv = total_variation(u)[0]
    assert 4 * A * f * duration * (1 - rel) <= tv <= 4 * A * f * duration * (1 + 1e-9)
    ch = chattering(t=t, u=u[:, None])
    assert ch.tv_per_s[0] == pytest.approx(4 * A * f, rel=rel)


def test_psd_of_a_sum_of_sines_peaks_at_their_frequencies_with_their_power():
    u = 2.0 * np.sin(2 * np.pi * 10 * T) + 1.0 * np.sin(2 * np.pi * 125 * T)
    f, psd = power_spectrum(T, u)
    df = f[1] - f[0]
    p = psd[:, 0]
    lo, hi = (np.abs(f - 10) <= 3 * df), (np.abs(f - 125) <= 3 * df)
    assert f[np.argmax(p)] == pytest.approx(10, abs=df)
    power_lo, power_hi = p[lo].sum() * df, p[hi].sum() * df
    assert power_lo == pytest.approx(
        2.0**2 / 2, rel=0.05
    )  # a sine of amplitude A has power A^2 / 2
    assert power_hi == pytest.approx(1.0**2 / 2, rel=0.05)
    ch = chattering(t=T, u=u[:, None], cutoff_hz=50.0)
    assert ch.hf_power_fraction[0] == pytest.approx(0.5 / (0.5 + 2.0), rel=0.02)
    assert ch.dominant_hf_hz[0] == pytest.approx(125, abs=df)


def test_a_switching_control_jumps_a_continuous_one_does_not():
    smooth = np.sin(2 * np.pi * T)[:, None]
    switching = np.sign(np.sin(2 * np.pi * 200 * T + 0.1))[:, None]
    assert chattering(t=T, u=smooth).max_step_jump[0] < 0.01
    assert chattering(t=T, u=switching).max_step_jump[0] == pytest.approx(2.0)


@pytest.mark.parametrize("eps", [1e-1, 1e-2, 1e-3])
def test_reaching_time_of_an_exponential(eps):
    s = np.column_stack([np.exp(-T), 2 * np.exp(-T)])
    got = reaching_time(t=T, s=s, threshold=eps)
    assert abs(got[0] - np.log(1 / eps)) <= DT
    assert abs(got[1] - np.log(2 / eps)) <= DT


def test_reaching_time_is_none_when_s_leaves_the_band_again():
    s = np.exp(-T)
    s[-10:] = 1.0
    assert reaching_time(t=T, s=s[:, None], threshold=1e-2) == [None]


def test_re_reaching_after_a_disturbance():
    s = np.where(T < 3, np.exp(-5 * T), np.exp(-5 * (T - 3)))
    got = reaching_time(t=T, s=s[:, None], threshold=1e-2, start=3.0)
    assert abs(got[0] - np.log(100) / 5) <= DT


def test_lyapunov_check_accepts_a_law_that_keeps_the_bound():
    # |s| falling linearly at rate 1 > varpi = 0.1: V_dot = -|s| <= -varpi |s|.
    s = np.clip(1.0 - T, 0, None)[:, None]
    d = lyapunov_decay(t=T, s=s, varpi=0.1, threshold=1e-8)
    assert d.bound_holds is True and d.bound_violation_fraction == 0.0
    assert d.finite_time_estimate_s == pytest.approx(10.0)
    assert d.time_below_threshold_s == pytest.approx(1.0, abs=2 * DT)
    assert d.norm_decay_rate == pytest.approx(1.0, rel=1e-2)


def test_lyapunov_check_flags_a_signal_that_breaks_the_bound():
    # |s| falling at rate 0.05 < varpi = 0.1 breaks V_dot <= -varpi |s| everywhere.
    s = np.clip(1.0 - 0.05 * T, 0, None)[:, None]
    d = lyapunov_decay(t=T, s=s, varpi=0.1)
    assert d.bound_holds is False and d.bound_violation_fraction == pytest.approx(1.0)
    flat = lyapunov_decay(t=T, s=np.ones((len(T), 2)), varpi=0.1)
    assert flat.bound_holds is False and flat.time_below_threshold_s is None


@pytest.mark.parametrize(
    ("coeffs", "stable"),
    [([1, 7, 20], True), ([1, 0, 7, 20], False), ([1, 6, 11, 6], True), ([1, 1, -2], False),
     ([1, 2, 3, 4, 5], False), ([2, 1], True), ([-1, -3, -2], True)],
)  # fmt: skip
def test_routh_hurwitz_verdicts(coeffs, stable):
    verdict, _ = routh_hurwitz(coeffs)
    assert verdict is stable
    assert verdict == bool(np.all(np.roots(coeffs).real < 0))


def test_printed_surface_sliding_dynamics_are_unstable():
    printed, full, smc, tsmc = controller_surfaces()
    assert printed.coefficients == [1.0, 0.0, 7.0, 20.0]  # lambda^3 + w2 lambda + w1
    assert printed.stable is False
    assert max(r.real for r in printed.roots) == pytest.approx(
        0.946, abs=5e-3
    )  # DESIGN §5: ≈ +0.95
    assert "\\lambda^{3}" in printed.polynomial_latex
    assert full.coefficients == [1.0, 7.0, 20.0] and full.stable
    assert smc.coefficients == [1.0, 10.0] and smc.stable
    assert tsmc.stable  # linearised at alpha = 1: beta^-1 lambda + 1
    assert min(full.damping) == pytest.approx(3.5 / np.sqrt(20), rel=1e-9)


def test_tracking_windows_from_plain_arrays():
    e = np.column_stack([np.where(T < 1, 1.0, 0.01), np.zeros_like(T)])
    w = tracking_errors(t=T, e=e)
    assert w["transient"].max_joint_error_rad == [1.0, 0.0]
    assert w["steady"].max_joint_error_rad == [0.01, 0.0] and w["steady"].samples == 2000
    assert w["disturbed"].samples == len(T) - 3000


def test_analyze_reads_a_foreign_csv(tmp_path):
    path = tmp_path / "foreign.csv"
    u = np.sin(2 * np.pi * 3 * T)
    s = np.exp(-T)
    np.savetxt(
        path, np.column_stack([T, u, -u, s, s]), delimiter=",", header="t,u1,u2,s1,s2", comments=""
    )
    res = load_saved(path)
    m = summarize(res)
    assert m["chattering"]["tv_per_s"][0] == pytest.approx(12.0, rel=1e-3)
    assert abs(m["reaching_time_s"][0] - np.log(100)) <= DT
    assert "tracking" not in m
    json.dumps(m)


@pytest.mark.parametrize(
    ("content", "name", "match"),
    [("t,u1\n0,1\n0.1,2\n", "a.csv", r"missing columns \['s'\]"), ("x", "a.txt", "allowed .npz or .csv"),
     ("t,u,s\n0,a,b\n", "b.csv", "not numeric CSV")],
)  # fmt: skip
def test_bad_saved_files_are_clear_errors(tmp_path, content, name, match):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(SavedResultError, match=match):
        load_saved(path)


@pytest.mark.parametrize(
    ("header", "match"),
    [("t,u1,u1,s1,s1", r"columns \['s1', 'u1'\] appear twice"),
     ("t,u1,u3,s1,s2", r"columns u1, u3: numbered with a gap; needs u1 … un"),
     ("t,u1,u2,s1", r"columns per joint differ \(u 2, s 1\)"),
     ("t,u1,u2,s1,s2,e1", r"columns per joint differ \(u 2, s 2, e 1\)"),
     ("t,u1,U2,s1", r"column 'U2': names are case-sensitive; the u columns are named u"),
     ("T,u,s", r"column 'T': names are case-sensitive; the time column is named t"),
     ("t,u,s,p_1,p_2", r"column 'p_1': names are case-sensitive; the P columns")],
)  # fmt: skip
def test_a_csv_whose_columns_would_be_misread_is_refused_naming_them(tmp_path, header, match):
    # The trial's cases: each was read, a column silently left out or a joint count mixed.
    names = header.split(",")
    data = np.column_stack([T] + [np.sin((k + 1) * T) for k in range(len(names) - 1)])
    path = tmp_path / "mine.csv"
    np.savetxt(path, data, delimiter=",", header=header, comments="")
    with pytest.raises(SavedResultError, match=match):
        load_saved(path)


def test_a_csv_of_simulate_keeps_reading(tmp_path):
    from fivebar_smc.toolbox import make_controller, run_experiment

    r = run_experiment(make_controller("smc"), "nominal", duration=0.3)
    saved = load_saved(r.to_csv(tmp_path / "result.csv"))
    assert saved.u.shape == r.u.shape and np.array_equal(saved.e, r.e)


def test_a_lyapunov_function_that_does_not_move_decays_at_zero_not_minus_zero():
    import math

    d = lyapunov_decay(t=T, s=np.full((len(T), 2), 0.5))
    assert d.decay_rate_per_s == 0.0 and math.copysign(1.0, d.decay_rate_per_s) == 1.0
    assert math.copysign(1.0, d.norm_decay_rate) == 1.0
