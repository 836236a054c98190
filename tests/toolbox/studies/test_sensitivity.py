"""Gradients of the tracking surrogate by AD through the rollout, against central differences."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fivebar_smc.analysis.objectives import tuning_figures
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.controllers.gains import SEARCH_SPACES, gain_values
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.hardware import Sampling
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.scenario import load_scenario
from fivebar_smc.toolbox.studies.sensitivity import sensitivity, surrogate_function


@pytest.mark.parametrize(
    "name, scenario",
    [("ctc", "nominal"), ("ctc", "smooth-friction"), ("ifotsmc", "smooth-friction"),
     ("smc", "smooth-friction")],
)  # fmt: skip
def test_ad_gradient_matches_central_differences(name, scenario):
    """Where J is well above its rounding (on `nominal` the adaptive laws track to 1e-7 rad,
    J ~ 1e-13, and the differences are rounding), AD and central differences agree."""
    sc = replace(load_scenario(scenario), duration_s=2.0)
    s = sensitivity(make_controller(name), sc, central_differences=True)
    assert s.names == tuple(g.field for g in SEARCH_SPACES[name])
    assert s.surrogate > 0 and np.all(np.isfinite(s.gradient))
    np.testing.assert_allclose(s.gradient, s.central_differences, rtol=1e-4)
    assert s.disagreement < 1e-4


@pytest.mark.parametrize("hardware", [{}, {"sampling": Sampling(control_rate_hz=250)}],
                         ids=["continuous", "sampled, 4 plant steps a period"])  # fmt: skip
def test_the_surrogate_is_the_sum_the_tuner_measures(hardware):
    """J from the AD function equals the rectangle-rule sum of |e|^2 over a plain run (a
    sampled loop's samples alone, not the plant steps between)."""
    sc = replace(load_scenario("nominal"), duration_s=1.5, **hardware)
    c = make_controller("ctc")
    names = ("Kp", "Kd")
    gradient, value = surrogate_function(c, sc, names, transient_s=0.5)
    J, _ = gradient(gain_values(c, names))
    assert float(value(gain_values(c, names))) == float(J)
    r = run_experiment(c, sc, integration=Integration(backend="vm"))
    f = tuning_figures(r.t, r.e[None], r.u[None], valid=np.array([True]), transient_s=0.5)
    assert float(J) == pytest.approx(f["surrogate"][0], rel=1e-12)


def test_a_kink_on_the_path_is_reported_as_disagreement():
    """STA's |s|^(1/2) has an infinite slope at s = 0: where the run sits on it the AD
    gradient is not a sensitivity, and the disagreement with differences says so."""
    sc = replace(load_scenario("smooth-friction"), duration_s=2.0)
    s = sensitivity(make_controller("sta"), sc, central_differences=True)
    assert s.disagreement is not None and not s.disagreement < 1e-3  # measured: 1.04


def test_the_gradient_on_a_described_mechanism_matches_central_differences(tmp_path):
    # The 2R arm with gravity and smooth friction: the sensitivities of its own loop.
    from fivebar_smc.toolbox.sim.scenario import scenario_from_toml

    path = tmp_path / "arm.toml"
    path.write_text('base = "smooth-friction"\nmechanism = "two-link-arm"\nduration_s = 2.0\n'
                    '[trajectory]\nkind = "figure-eight"\ncentre_m = [0.35, -0.2]\n'
                    'size_m = [0.08, 0.05]\nperiod_s = 4.0\n')  # fmt: skip
    s = sensitivity(make_controller("ctc"), scenario_from_toml(path), central_differences=True)
    assert s.surrogate > 0 and np.all(np.isfinite(s.gradient))
    np.testing.assert_allclose(s.gradient, s.central_differences, rtol=1e-4)


def test_the_differences_are_one_batch_of_the_tuner_s_runs(monkeypatch):
    """The check does not share the AD graph: its 2k runs are one call of the tuner's
    batch, at the gains stepped up and down one at a time, and J is the tuner's surrogate."""
    from fivebar_smc.toolbox.studies import sensitivity as module

    calls = []
    real = module.evaluate_gains
    monkeypatch.setattr(module, "evaluate_gains", lambda p, g: calls.append((p, g)) or real(p, g))
    sc = replace(load_scenario("nominal"), duration_s=1.5)
    s = sensitivity(make_controller("ctc"), sc, ("Kp", "Kd"), central_differences=True)
    [(problem, gains)] = calls
    assert problem.names == ("Kp", "Kd") and gains.shape == (4, 2)
    h = module.FD_STEP * np.abs(s.values)
    np.testing.assert_array_equal(gains[:, 1][:2], [s.values[1]] * 2)  # one gain at a time
    np.testing.assert_allclose(gains[:, 0], s.values[0] + h[0] * np.array([1, -1, 0, 0]), rtol=0)
    np.testing.assert_allclose(s.gradient, s.central_differences, rtol=1e-4)
