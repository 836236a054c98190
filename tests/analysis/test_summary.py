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
