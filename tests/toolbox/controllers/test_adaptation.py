"""Robust adaptation: each option's rate as documented, the paper's law untouched by default,
projection exact in every run, sigma-modification bounded over 1000 s, every backend alike."""

from __future__ import annotations

import json
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from cli_runs import run
from hypothesis import given, settings
from hypothesis import strategies as st

from fivebar_smc.toolbox import Adaptation, InputError, make_controller, run_experiment
from fivebar_smc.toolbox.controllers.adaptation import (
    gain_rate,
    used_gain,
    used_weights,
    weight_rate,
)
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytestmark = pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning")

X, R, S = ca.SX.sym("x", 2), ca.SX.sym("r", 2), ca.SX.sym("s", 2)


def _gain(a: Adaptation, x, r, s) -> np.ndarray:
    f = ca.Function("f", [X, R, S], [gain_rate(a, X, R, S)])
    return np.asarray(f(x, r, s)).ravel()


def test_with_every_option_off_the_law_is_the_paper_s_expression_for_expression():
    a = Adaptation()
    assert a.active == ()
    assert gain_rate(a, X, R, S) is R and used_gain(a, X) is X
    assert weight_rate(a, X, R, S) is R and used_weights(a, X) is X


def test_each_option_changes_the_gain_rate_as_documented():
    x, r, s = [3.0, 0.0], [2.0, 0.5], [4.0, -0.25]
    np.testing.assert_allclose(_gain(Adaptation(sigma=0.1), x, r, s), [2.0 - 0.3, 0.5])
    np.testing.assert_allclose(_gain(Adaptation(e_mod=0.5), x, r, s), [2.0 - 0.5 * 4 * 3, 0.5])
    np.testing.assert_array_equal(_gain(Adaptation(dead_zone=1.0), x, r, s), [2.0, 0.0])
    # Inside the band the gain shrinks at its own rate, but never below zero.
    np.testing.assert_array_equal(_gain(Adaptation(band=1.0), x, r, s), [2.0, 0.0])
    np.testing.assert_array_equal(_gain(Adaptation(band=1.0), [3.0, 1.0], r, s), [2.0, -0.5])
    # Projection: no rate outward at the bound, inward allowed.
    np.testing.assert_array_equal(_gain(Adaptation(gain_bound=3.0), x, r, s), [0.0, 0.5])
    np.testing.assert_array_equal(
        _gain(Adaptation(gain_bound=3.0, sigma=1.0), x, r, s), [2.0 - 3.0, 0.5]
    )


def test_the_weights_projection_removes_only_the_outward_part_on_the_ball():
    w, rw = ca.SX.sym("w", 4), ca.SX.sym("rw", 4)
    a = Adaptation(weight_bound=2.0)
    f = ca.Function("f", [w, rw, S], [weight_rate(a, w, rw, S), used_weights(a, w)])
    on = np.array([2.0, 0.0, 0.0, 0.0])  # on the sphere ||w|| = 2
    out, used = (np.asarray(v).ravel() for v in f(on, [1.0, 1.0, 0.0, -1.0], [1.0, 1.0]))
    np.testing.assert_allclose(out, [0.0, 1.0, 0.0, -1.0])  # tangent: the radial part removed
    out, _ = (np.asarray(v).ravel() for v in f(on, [-1.0, 1.0, 0.0, 0.0], [1.0, 1.0]))
    np.testing.assert_allclose(out, [-1.0, 1.0, 0.0, 0.0])  # inward: kept
    out, used = (np.asarray(v).ravel() for v in f(np.zeros(4), [1.0, 0, 0, 0], [1.0, 1.0]))
    assert np.isfinite(out).all() and np.isfinite(used).all()  # a zero start divides by nothing
    _, used = (np.asarray(v).ravel() for v in f([3.0, 4.0, 0.0, 0.0], np.zeros(4), [1.0, 1.0]))
    assert np.linalg.norm(used) == pytest.approx(2.0, rel=1e-15)
    dz = Adaptation(dead_zone=0.5)
    g = ca.Function("g", [w, rw, S], [weight_rate(dz, w, rw, S)])  # 2 nodes x 2 joints
    np.testing.assert_array_equal(np.asarray(g(np.zeros(4), [1, 2, 3, 4], [1.0, 0.2])).ravel(),
                                  [1, 2, 0, 0])  # fmt: skip


@pytest.mark.parametrize(
    "bad", [{"sigma": -1.0}, {"e_mod": float("nan")}, {"dead_zone": float("inf")},
            {"gain_bound": 0.0}, {"weight_bound": -2.0}, {"band": True}],
)  # fmt: skip
def test_bad_settings_are_refused_naming_them(bad):
    key = next(iter(bad))
    with pytest.raises(InputError, match=rf"adaptation\.{key}="):
        Adaptation(**bad)


@settings(max_examples=12, deadline=None, derandomize=True, database=None)
@given(
    gamma=st.floats(0.01, 1.0),
    gain_bound=st.floats(0.5, 500.0),
    weight_bound=st.floats(0.05, 20.0),
    scenario=st.sampled_from(["nominal", "paper", "smooth-friction"]),
    law=st.sampled_from(["ifotsmc", "smc", "tsmc"]),
)
def test_projection_keeps_the_estimates_within_their_bounds_exactly(
    gamma, gain_bound, weight_bound, scenario, law
):
    a = Adaptation(gain_bound=gain_bound, weight_bound=weight_bound)
    extra = {"gamma": gamma} if law == "ifotsmc" else {}
    controller = make_controller(law, adaptation=a, **extra)
    r = run_experiment(controller, scenario, duration=1.5, integration=Integration(backend="vm"),
                       on_divergence="return")  # fmt: skip
    if law == "ifotsmc":
        assert np.nanmax(r.Pi_hat) <= gain_bound and np.nanmin(r.Pi_hat) >= 0
    assert np.nanmax(r.theta_hat_norm) <= weight_bound * (1 + 1e-14)


def _long(controller, scenario: str) -> dict:
    from fivebar_smc.toolbox.app.long_horizons import long_row

    long = run_experiment(controller, replace(BUILTIN[scenario], duration_s=1000.0),
                          integration=Integration(save_every=10), on_divergence="return")  # fmt: skip
    return long_row(long, run_experiment(controller, scenario, on_divergence="return"))


@pytest.mark.slow
def test_sigma_modification_keeps_the_paper_s_law_bounded_over_1000_s():
    from fivebar_smc.toolbox.app.long_horizons import still_growing

    controller = make_controller("ifotsmc", adaptation=Adaptation(sigma=0.1))
    for scenario in ("nominal", "paper"):
        row = _long(controller, scenario)
        assert row["left_at_s"] is None, scenario
        assert not [n for n, e in row["estimates"].items() if still_growing(e)], (scenario, row)
    # Over the same 1000 s the paper's law itself grows: the option is what bounds it.
    row = _long(make_controller("ifotsmc"), "nominal")
    assert still_growing(row["estimates"]["Pi_hat"])


def test_an_adaptive_option_runs_alike_compiled_and_in_the_virtual_machine():
    a = Adaptation(sigma=0.1, e_mod=0.01, dead_zone=0.05, gain_bound=200.0, weight_bound=5.0,
                   band=0.1)  # fmt: skip
    controller = make_controller("ifotsmc", adaptation=a)
    vm = run_experiment(controller, "paper", duration=2.0, integration=Integration(backend="vm"))
    compiled = run_experiment(controller, "paper", duration=2.0)
    np.testing.assert_array_equal(vm.theta, compiled.theta)
    np.testing.assert_array_equal(vm.Pi_hat, compiled.Pi_hat)
    assert np.nanmax(compiled.Pi_hat) <= 200.0


def test_the_options_are_set_recorded_and_rerun_from_the_command_line(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", "--controller", "ifotsmc", "--scenario", "paper",
                         "--duration", "1", "--set", "adaptation.sigma=0.1",
                         "--set", "adaptation.gain_bound=50", "--out", str(tmp_path / "run"),
                         "--json")  # fmt: skip
    assert code == 0, err
    params = json.loads(out)["provenance"]["controller"]["params"]
    assert params["adaptation"]["sigma"] == 0.1 and params["adaptation"]["gain_bound"] == 50.0
    code, out2, err = run(capsys, "simulate", "--from", str(tmp_path / "run"), "--json")
    assert code == 0, err
    assert json.loads(out2)["tracking"] == json.loads(out)["tracking"]
    code, _, err = run(capsys, "simulate", "--controller", "ifotsmc", "--set",
                       "adaptation.sigma=-1", "--duration", "0.1")  # fmt: skip
    assert code == 2 and "adaptation.sigma=-1.0" in err
    code, out, _ = run(capsys, "simulate", "--controller", "smc", "--list-params", "--json")
    names = [r["name"] for r in json.loads(out)["params"]]
    assert "adaptation.sigma" in names and "rbf.width" in names
    code, _, err = run(capsys, "simulate", "--controller", "smc", "--set",
                       "adaptation.gain_bound=none", "--duration", "0.1")  # fmt: skip
    assert code == 0, err


def test_the_options_neutral_values_leave_the_paper_s_law_to_the_last_bit():
    # Any option on computes every option's term; at their neutral values (0, a bound no
    # estimate reaches) the run is the paper's law bit for bit.
    for law in ("ifotsmc", "smc"):
        printed = run_experiment(make_controller(law), "paper", duration=2.0)
        a = Adaptation(gain_bound=1e299, weight_bound=1e299, every_term=True)
        neutral = make_controller(law, adaptation=a)
        assert neutral.params.adaptation.active
        r = run_experiment(neutral, "paper", duration=2.0)
        np.testing.assert_array_equal(r.theta, printed.theta)
        np.testing.assert_array_equal(r.u, printed.u)


def test_one_compiled_loop_serves_every_setting_of_the_options(functions):
    from fivebar_smc.toolbox.sim.run_setup import run_identity
    from fivebar_smc.toolbox.sim.simulation import loop_and_rollout

    def library(a):
        c = make_controller("ifotsmc", adaptation=a)
        r = run_experiment(c, "paper", duration=0.5, functions=functions)
        sc = replace(BUILTIN["paper"], duration_s=0.5)
        from fivebar_smc.toolbox.sim.plant import five_bar_control_model, five_bar_plant

        _, roll = loop_and_rollout(
            five_bar_plant(sc, functions), c, five_bar_control_model(sc, functions),
            trajectory=run_setup(sc, functions).trajectory,
            steps=sc.steps, integration=Integration(dt=sc.dt_s), cache_key=run_identity(sc).loop(c),
        )  # fmt: skip
        return getattr(roll, "library", None), r

    one, r1 = library(Adaptation(sigma=0.1, every_term=True))
    other, r2 = library(Adaptation(dead_zone=10.0, gain_bound=50.0, every_term=True))
    if one is None:
        pytest.skip("needs a C compiler")
    assert one == other  # the values are constant states: no new build
    assert not np.array_equal(r1.Pi_hat, r2.Pi_hat)


def test_a_scenario_file_may_set_the_options_as_a_table(capsys, tmp_path):
    (tmp_path / "sc.toml").write_text('base = "paper"\nduration_s = 1.0\n[controller]\n'
                                      'name = "smc"\nadaptation = { sigma = 0.1, weight_bound = 5.0 }\n')  # fmt: skip
    code, out, err = run(capsys, "simulate", "--scenario", str(tmp_path / "sc.toml"), "--json")
    assert code == 0, err
    adaptation = json.loads(out)["provenance"]["controller"]["params"]["adaptation"]
    assert adaptation["sigma"] == 0.1 and adaptation["weight_bound"] == 5.0


@pytest.mark.parametrize(
    "option", [{"sigma": 0.1}, {"e_mod": 0.01}, {"dead_zone": 0.5}, {"band": 0.5},
               {"gain_bound": 100.0, "weight_bound": 5.0}],
)  # fmt: skip
def test_every_term_gives_the_same_bits_as_the_options_alone(option):
    # The report's study builds one loop for every remedy (every_term); a user's --set of one
    # option builds only its terms: the same run, bit for bit.
    alone = run_experiment(make_controller("ifotsmc", adaptation=Adaptation(**option)), "paper",
                           duration=2.0)  # fmt: skip
    every = run_experiment(
        make_controller("ifotsmc", adaptation=Adaptation(**option, every_term=True)),
        "paper",
        duration=2.0,
    )
    np.testing.assert_array_equal(alone.theta, every.theta)
    np.testing.assert_array_equal(alone.Pi_hat, every.Pi_hat)
