"""The true plant's friction: a scenario without friction shares the graph of one with it."""

import dataclasses

import casadi as ca
import numpy as np

from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.sim import run_plan
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN


def test_no_friction_is_the_frictionless_dynamics_to_the_bit():
    setup = run_setup(BUILTIN["nominal"])
    plant, fd = setup.plant(), setup.functions["forward_dynamics"]
    t, th, w, tau = ca.SX.sym("t"), ca.SX.sym("th", 2), ca.SX.sym("w", 2), ca.SX.sym("tau", 2)
    acc = ca.Function("a", [t, th, w, tau, plant.parameters],
                      [plant.acceleration(t, th, w, tau)])  # fmt: skip
    rng = np.random.default_rng(1)
    for _ in range(20):
        theta = setup.initial_state()[0] + rng.normal(0, 0.05, 2)
        # Rates of both signs and exact zeros, where sgn(w) is 0.
        rate, torque = rng.choice([-1.0, 0.0, 1.0], 2) * rng.uniform(0, 3, 2), rng.normal(size=2)
        got = np.asarray(acc(5.0, theta, rate, torque, plant.values)).ravel()
        want = np.asarray(fd(theta, rate, torque, np.zeros(2), setup.p_true)).ravel()
        np.testing.assert_array_equal(got, want)


def test_a_scenario_without_friction_runs_on_the_compiled_loop_of_one_with_it():
    law, integration = make_controller("smc"), Integration()
    libraries = []
    for name in ("nominal", "paper"):
        sc = dataclasses.replace(BUILTIN[name], duration_s=0.05)
        run_experiment(law, sc, on_divergence="return")
        key = run_plan.plan_key(law, sc, dataclasses.replace(integration, dt=sc.dt_s), "model")
        libraries.append(run_plan.stored_run(key).rollout.library)
    assert libraries[0] == libraries[1]
