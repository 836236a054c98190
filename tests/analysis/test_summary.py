"""``run_summary``: the ``simulate --json`` object from a result and plain values."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from cli_runs import run

from fivebar_smc.analysis.reaching import REACH_THRESHOLD
from fivebar_smc.analysis.summary import run_summary, summarize

KEYS = ["controller", "surface", "scenario", "diverged", "diverged_at_s", "divergence_reason",
        "tracking_lost", "tracking_lost_at_s", "tracking_tube_rad",
        "tracking", "ee_error_units", "chattering", "reaching_time_s", "reaching_status",
        "rereaching_time_s", "rereaching_status", "reach_threshold", "disturbance_onset_s", "window", "lyapunov", "actuator", "integrator", "simulated_s", "wall_s", "provenance"]  # fmt: skip


def _fake(n_samples: int = 2001, u_scale: float = 1.0) -> SimpleNamespace:
    """A run's attributes, no simulator: two joints, a decaying error."""
    t = np.linspace(0.0, 2.0, n_samples)
    e = np.exp(-3 * t)[:, None] * np.array([[0.1, -0.05]])
    u = u_scale * np.cos(2 * np.pi * t)[:, None] * np.array([[2.0, 1.0]])
    return SimpleNamespace(t=t, u=u, u_cmd=u, s=e, e=e, ee_error=None, varpi=None,
                           controller="fake", surface=None, scenario="none", diverged=False,
                           diverged_at_s=None, divergence_reason=None, wall_s=0.5,
                           provenance={"made": "by hand"})  # fmt: skip


def test_every_key_in_order_from_plain_values():
    result = _fake()
    out = run_summary(result, integrator="rk4", disturbance_onset_s=1.0,
                      torque_limit_Nm=(1.5, math.inf), lag_s=0.01)  # fmt: skip
    assert list(out) == KEYS
    assert out["integrator"] == "rk4" and out["simulated_s"] == 2.0 and out["wall_s"] == 0.5
    assert out["provenance"] == {"made": "by hand"} and out["controller"] == "fake"
    metrics = summarize(result, disturbance_onset_s=1.0, reach_threshold=REACH_THRESHOLD)
    assert {k: out[k] for k in metrics} == metrics
    act = out["actuator"]
    assert act["lag_s"] == 0.01 and act["peak_abs_u_Nm"] == [2.0, 1.0]
    assert act["saturated_fraction"][0] > 0 and act["saturated_fraction"][1] == 0
    json.dumps(out)  # JSON-ready


def test_a_run_too_short_to_measure_says_so():
    out = run_summary(_fake(n_samples=1), integrator="cvodes")
    assert "not_measured" in out and "tracking" not in out
    assert out["simulated_s"] == 0.0 and out["integrator"] == "cvodes"
    empty = _fake(n_samples=1)
    empty.t, empty.u, empty.u_cmd = empty.t[:0], empty.u[:0], empty.u_cmd[:0]
    out = run_summary(empty, integrator="rk4")
    assert set(out["actuator"]) == {"not_measured"} and out["simulated_s"] == 0.0


def test_the_same_as_simulate_json(capsys):
    from fivebar_smc.toolbox.controllers import make_controller
    from fivebar_smc.toolbox.sim.experiment import run_experiment
    from fivebar_smc.toolbox.sim.scenario import load_scenario

    code, out, err = run(capsys, "simulate", "--controller", "smc", "--scenario", "nominal",
                         "--duration", "0.2", "--json")  # fmt: skip
    assert code == 0, err
    cli = json.loads(out)
    scenario = load_scenario("nominal")
    result = run_experiment(make_controller("smc"), scenario, duration=0.2,
                            on_divergence="return")  # fmt: skip
    api = run_summary(result, integrator="rk4", disturbance_onset_s=scenario.disturbance.metrics_onset_s,
                      reach_threshold=REACH_THRESHOLD,
                      torque_limit_Nm=scenario.actuator.limits(result.n),
                      lag_s=scenario.actuator.lag_s)  # fmt: skip
    api = json.loads(json.dumps(api))  # as printed: tuples become lists
    # nominal has no disturbance: no re-reaching
    assert list(api) == list(cli) == [k for k in KEYS if "rereaching" not in k]
    assert {k: v for k, v in api.items() if k != "wall_s"} == {
        k: v for k, v in cli.items() if k != "wall_s"
    }


def test_tracking_is_lost_where_the_error_first_leaves_the_tube():
    from fivebar_smc.analysis.signals import SignalError
    from fivebar_smc.analysis.tracking import tracking_lost_at

    t = np.arange(1001) * 1e-3
    e = np.column_stack([0.01 * np.ones_like(t), np.where(t < 0.4, 0.0, 2.0 * (t - 0.4))])
    # |e_2| = 2 (t - 0.4) > 0.5 from t = 0.65 on (the first sample strictly above)
    assert tracking_lost_at(t=t, e=e, tube_rad=0.5) == pytest.approx(0.651)
    assert tracking_lost_at(t=t, e=e, tube_rad=5.0) is None
    assert tracking_lost_at(t=t, e=-e, tube_rad=0.5) == pytest.approx(0.651)  # |e|, either sign
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(SignalError, match="tube_rad"):
            tracking_lost_at(t=t, e=e, tube_rad=bad)


def _with_scenario(torque, onset_s: float, seconds: float = 5.0) -> SimpleNamespace:
    """A result whose provenance records a scenario with a disturbance step of ``torque``
    from ``onset_s``: the error jumps there, so a window that runs past it sees the jump."""
    t = np.linspace(0.0, seconds, int(seconds * 1000) + 1)
    e = np.where(t >= onset_s, 0.5, 1e-3)[:, None] * np.array([[1.0, 1.0]])
    record = {"scenario": {"disturbance": {"torque_Nm": list(torque), "onset_s": onset_s}}}
    return SimpleNamespace(t=t, u=np.cos(t)[:, None] * np.ones((1, 2)), s=e, e=e,
                           ee_error=None, varpi=None, provenance=record)  # fmt: skip


@pytest.mark.parametrize("onset_s", [1.5, 2.0, 4.0])
def test_a_result_is_measured_in_the_windows_of_its_own_scenario(onset_s):
    from fivebar_smc.analysis.tracking import tracking_errors

    r = _with_scenario((1.0, 0.0), onset_s)
    windows = tracking_errors(r)
    assert windows["steady"].max_joint_error_rad == [1e-3, 1e-3]  # [1, onset): before the jump
    assert windows["disturbed"].max_joint_error_rad == [0.5, 0.5]
    assert windows["steady"].samples == round((onset_s - 1.0) * 1000)
    m = summarize(r)
    assert m["disturbance_onset_s"] == onset_s
    assert m["tracking"]["steady"]["max_joint_error_rad"] == [1e-3, 1e-3]
    # Given explicitly, the onset is the caller's; 3.0 s is the paper's step.
    assert summarize(r, disturbance_onset_s=3.0)["disturbance_onset_s"] == 3.0


def test_a_result_without_a_disturbance_has_no_disturbed_window():
    from fivebar_smc.analysis.tracking import tracking_errors

    r = _with_scenario((0.0, 0.0), 2.0)
    assert set(tracking_errors(r)) == {"transient", "steady"}
    m = summarize(r)
    assert m["disturbance_onset_s"] is None and "rereaching_time_s" not in m
    assert "disturbed" not in m["tracking"]


def test_a_result_that_records_no_scenario_is_measured_from_the_papers_step():
    from fivebar_smc.analysis.tracking import WINDOWS, tracking_errors

    r = _with_scenario((1.0, 1.0), 2.0)
    r.provenance = {}
    assert summarize(r)["disturbance_onset_s"] == 3.0
    assert {k: w.samples for k, w in tracking_errors(r).items()} == {
        k: w.samples for k, w in tracking_errors(r, windows=WINDOWS).items()
    }
    with pytest.raises(Exception, match=r'disturbance_onset_s=.*"recorded"'):
        summarize(r, disturbance_onset_s="bogus")


def test_a_run_and_its_saved_files_are_measured_from_the_scenarios_onset(tmp_path):
    from dataclasses import replace

    from fivebar_smc.analysis import load_saved
    from fivebar_smc.toolbox import make_controller, run_experiment
    from fivebar_smc.toolbox.sim.scenario import BUILTIN, Disturbance

    sc = replace(BUILTIN["paper"], duration_s=2.5,
                 disturbance=Disturbance(torque_Nm=(1.0, 1.0), onset_s=2.0))  # fmt: skip
    r = run_experiment(make_controller("ctc"), sc)
    m = summarize(r)
    assert m["disturbance_onset_s"] == 2.0
    assert m["tracking"]["disturbed"]["samples"] == int(np.sum(r.t >= 2.0))
    saved = summarize(load_saved(r.to_npz(tmp_path / "run.npz")))
    assert saved["disturbance_onset_s"] == 2.0
    assert saved["tracking"] == m["tracking"]
    nominal = run_experiment(make_controller("ctc"), "nominal", duration=3.5)
    assert "disturbed" not in summarize(nominal)["tracking"]
