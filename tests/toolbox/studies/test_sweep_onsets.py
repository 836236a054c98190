"""A sweep measures each sample over its own scenario's windows (DESIGN §7): steady
[1, onset) s and disturbed [onset, end] with the sample's own disturbance onset, as
``simulate`` measures that scenario, on every path (the lanes' reduction in C, the
scalar compiled rollout, CasADi's virtual machine)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fivebar_smc.analysis.summary import summarize
from fivebar_smc.toolbox.codegen.lanes import lane_isa
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim import backend
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.scenario import BUILTIN
from fivebar_smc.toolbox.studies import sweep
from fivebar_smc.toolbox.studies.sweep import run_sweep, sample_scenarios, sweep_chunk

pytestmark = pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning")

#: Onsets drawn from 1.5 - 2.8 s, all before the fixed windows' 3 s: a steady window [1, 3)
#: would hold each sample's disturbance (the bug this file guards against). A short horizon
#: and CTC (no adaptation) keep the runs quick.
ONSETS = replace(BUILTIN["paper"], duration_s=3.2, uncertainty=(
    ("m11", 0.75, 0.85), ("disturbance_Nm", 1.5, 2.0), ("onset_s", 1.5, 2.8)))  # fmt: skip
SAMPLES, SEED = 6, 1
PAIRS = (("steady", "joint"), ("disturbed", "joint"), ("steady", "ee"), ("disturbed", "ee"))


def _simulated(sc) -> dict:
    """The steady and disturbed figures of ``sc``'s own run as ``simulate`` prints them
    (``run_summary``'s windows: ``metrics_onset_s``)."""
    r = run_experiment("ctc", sc, on_divergence="return")
    tracking = summarize(r, disturbance_onset_s=sc.disturbance.metrics_onset_s)["tracking"]
    out = {}
    for window, key in PAIRS:
        w = tracking.get(window)
        v = None if w is None else (max(w["max_joint_error_rad"]) if key == "joint"
                                    else w["max_ee_error_m"])  # fmt: skip
        out[f"{window}_max_{key}_error_{'rad' if key == 'joint' else 'm'}"] = v
    return out


def _assert_rows_are_the_runs(rows: list[dict], scenarios: list, rel: float) -> None:
    for row, sc in zip(rows, scenarios, strict=True):
        assert row["scenario"] == sc.name and row["diverged_at_s"] is None
        for name, want in _simulated(sc).items():
            if want is None:  # a window the scenario does not have: not measured
                assert math.isnan(row[name]), (sc.name, name)
            else:
                assert row[name] == pytest.approx(want, rel=rel, abs=0.0), (sc.name, name)


@pytest.fixture(scope="module")
def scenarios():
    drawn = sample_scenarios(ONSETS, SAMPLES, SEED)[0]
    onsets = [sc.disturbance.onset_s for sc in drawn]
    assert len(set(onsets)) == SAMPLES and max(onsets) < 3.0  # each its own, all before 3 s
    return drawn


@pytest.mark.skipif(lane_isa() is None, reason="needs AVX2, libmvec and a C compiler")
def test_the_lanes_measure_each_sample_over_its_own_onset(scenarios):
    # Six runs of six onsets share lane groups (4 or 8 a group): the C reads each lane's own
    # windows. The lanes equal the scalar step to rounding (libmvec's transcendental
    # functions, DESIGN §13), and the C takes the path error as the root of the largest
    # squared distance: to rounding (measured: 4e-15), not to the bit.
    result = run_sweep(make_controller("ctc"), ONSETS, SAMPLES, seed=SEED)
    _assert_rows_are_the_runs(result.rows, scenarios, rel=1e-12)


def test_the_scalar_rollout_measures_each_sample_over_its_own_onset(scenarios, monkeypatch):
    # Where no lanes run (no AVX2, another OS): the compiled scalar rollout, the single run's
    # arithmetic (DESIGN §13: single runs and the scalar batch give the same bits), and the
    # figures by the same tracking_errors over the same windows: the same bits.
    monkeypatch.setattr(sweep, "build_batch_rollout", backend.build_rollout)
    monkeypatch.setattr(sweep, "_LEAN", {})  # no lanes rollout built by another test
    rows = sweep_chunk(make_controller("ctc"), scenarios, threads=2)
    assert [roll.backend for _, roll, _ in sweep._LEAN.values()] == ["compiled"]
    _assert_rows_are_the_runs(rows, scenarios, rel=0.0)


def test_casadi_s_virtual_machine_measures_each_sample_over_its_own_onset(monkeypatch):
    # The last fallback (no C compiler): one CasADi map over the chunk, then each run's
    # figures over its own windows. Two short runs keep the virtual machine quick.
    def vm(loop, steps, *, integration, names=()):
        return backend.build_rollout(loop, steps, integration=replace(integration, backend="vm"),
                                     names=names)  # fmt: skip

    base = replace(ONSETS, duration_s=2.4, uncertainty=(("onset_s", 1.4, 2.2),))
    drawn = sample_scenarios(base, 2, SEED)[0]
    monkeypatch.setattr(sweep, "build_batch_rollout", vm)
    monkeypatch.setattr(sweep, "_LEAN", {})
    rows = sweep_chunk(make_controller("ctc"), drawn)
    assert [roll.backend for _, roll, _ in sweep._LEAN.values()] == ["vm"]
    _assert_rows_are_the_runs(rows, drawn, rel=0.0)  # the same bits, as the compiled path


def test_a_sample_without_a_disturbance_has_no_disturbed_window(scenarios):
    # As `simulate` has it: no step (zero torque), so steady runs to the end and the
    # disturbed figures are not measured (NaN), on whichever path this machine takes.
    calm = [replace(sc, name=f"{sc.name}-calm", disturbance=replace(sc.disturbance, torque_Nm=(0.0, 0.0)))
            for sc in scenarios[:2]]  # fmt: skip
    rows = sweep_chunk(make_controller("ctc"), [*calm, *scenarios[:2]])
    _assert_rows_are_the_runs(rows, [*calm, *scenarios[:2]], rel=1e-9)
    assert all(math.isnan(r["disturbed_max_joint_error_rad"]) for r in rows[:2])


def test_the_spans_are_the_masks_of_tracking_errors():
    # sweep_spans is where the lanes' windows come from: the samples start <= t < end.
    t = np.round(np.arange(0, 3201) * 1e-3, 12)
    for onset, torque in ((2.3456, (2.0, 2.0)), (0.5, (2.0, 2.0)), (3.0, (0.0, 0.0))):
        sc = replace(ONSETS, disturbance=replace(ONSETS.disturbance, onset_s=onset,
                                                 torque_Nm=torque))  # fmt: skip
        windows = sweep.scenario_windows(sc)
        spans = sweep.sweep_spans(sc, t)
        for k, name in enumerate(("steady", "disturbed")):
            if name not in windows:
                assert tuple(spans[k]) == (0, 0)
                continue
            a, b = windows[name]
            mask = (t >= a) & ((t < b) if b is not None else True)
            assert np.array_equal(np.flatnonzero(mask), np.arange(*spans[k]))


@pytest.mark.skipif(lane_isa() is None, reason="needs AVX2, libmvec and a C compiler")
def test_lane_spans_that_do_not_fit_are_refused_before_the_c_reads_them():
    from fivebar_smc.toolbox.codegen.lanes import _lane_spans

    good = np.array([[[0, 5], [5, 9]]])
    assert _lane_spans(good, 1, 9, 4).shape == (4, 4)
    for bad, match in ((None, "needs each run's spans"), (good.astype(float), "whole numbers"),
                       (good[:, :1], r"allowed \(1, 2, 2\)"), (good + 1, "<= 9"),
                       (good[:, :, ::-1].copy(), "start <= stop")):  # fmt: skip
        with pytest.raises(InputError, match=match):
            _lane_spans(bad, 1, 9, 4)


def test_the_summary_says_over_how_many_samples_a_figure_is(capsys, tmp_path, monkeypatch):
    # Onsets drawn before and after 1 s: only the later ones have a steady window.
    from cli_runs import run

    monkeypatch.chdir(tmp_path)
    (tmp_path / "early.toml").write_text(
        'base = "paper"\nduration_s = 2.0\n[uncertainty]\nonset_s = [0.2, 1.6]\n'
    )
    code, out, err = run(capsys, "sweep", "--controller", "smc", "--samples", "6", "--scenario",
                         "early.toml", "--quiet")  # fmt: skip
    assert code == 0, err
    from fivebar_smc.toolbox.sim.scenario import scenario_from_toml

    base = scenario_from_toml(tmp_path / "early.toml")
    summary = run_sweep(make_controller("smc"), base, 6, seed=0).summary()
    n = summary["steady_max_joint_error_rad"]["n"]
    assert 0 < n < 6
    line = next(x for x in out.splitlines() if "steady_max_joint_error_rad" in x)
    assert line.endswith(f"(of {n} of the 6 samples)")
    assert not next(x for x in out.splitlines() if "disturbed_max_joint_error_rad" in x).endswith(
        "samples)")  # every sample has a disturbed window  # fmt: skip
