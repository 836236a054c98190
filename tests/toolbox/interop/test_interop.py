"""python-control and the independent NumPy loop against our simulator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN


def test_python_control_input_output_response_agrees(functions, smooth_controller):
    import control

    from fivebar_smc.toolbox.interop.python_control import closed_loop_iosystem
    from fivebar_smc.toolbox.sim.plant import five_bar_control_model, five_bar_plant

    ctrl = smooth_controller
    sc = BUILTIN["nominal"]
    ours = run_experiment(
        ctrl,
        sc,
        duration=0.15,
        functions=functions,
        integration=Integration(method="cvodes", rtol=1e-12, atol=1e-12),
    )
    sys = closed_loop_iosystem(
        five_bar_plant(sc, functions), ctrl, five_bar_control_model(sc, functions),
        trajectory=run_setup(sc, functions).trajectory,
    )  # fmt: skip
    assert sys.output_labels == ["theta1", "theta2", "dtheta1", "dtheta2", "u1", "u2"]
    x0 = np.concatenate([ours.theta[0], ours.dtheta[0], ctrl.initial_state(2)])
    resp = control.input_output_response(
        sys, ours.t, 0, x0, solve_ivp_method="RK45", solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12}
    )
    assert np.abs(resp.outputs[:2].T - ours.theta).max() <= 1e-8  # measured 1.8e-10 rad
    assert np.abs(resp.outputs[4:].T - ours.u).max() <= 1e-6


@pytest.mark.parametrize("scenario", ["nominal", "paper"])
def test_independent_numpy_closed_loop_agrees(functions, scenario):
    # The default loop written from the equations in NumPy (sympy-lambdified dynamics,
    # the law by hand, a Python RK4 loop) against the CasADi rollout: measured 0 and 1.2e-16 rad.
    from fivebar_smc.toolbox.interop.numpy_loop import NumpyClosedLoop, reference_samples

    sc = replace(BUILTIN[scenario], duration_s=1.0)
    ctrl = make_controller("ifotsmc")
    r = run_experiment(ctrl, sc, functions=functions)
    refs = reference_samples(run_setup(sc, functions).trajectory, sc.steps, sc.dt_s)
    x0 = np.concatenate([r.theta[0], r.dtheta[0], ctrl.initial_state(2)])
    xN = NumpyClosedLoop(sc, ctrl.params).simulate(x0, refs, sc.dt_s)
    assert np.abs(xN[:2] - r.theta[-1]).max() <= 1e-12
    assert np.abs(xN[2:4] - r.dtheta[-1]).max() <= 1e-11
