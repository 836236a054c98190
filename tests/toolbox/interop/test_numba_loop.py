"""The numba port of the default closed loop against our simulator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.interop.numba_loop import NumbaClosedLoop, numba_available
from fivebar_smc.toolbox.interop.numpy_loop import reference_samples
from fivebar_smc.toolbox.sim.experiment import run_batch, run_experiment
from fivebar_smc.toolbox.sim.plant import five_bar_control_model, five_bar_plant
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN

numba = pytest.importorskip("numba")  # the module imports without it; its loops need it


def _refs(sc, functions):
    traj = run_setup(sc, functions).trajectory
    return reference_samples(traj, sc.steps, sc.dt_s)


def _x0(ctrl, r):
    return np.concatenate([r.theta[0], r.dtheta[0], ctrl.initial_state(2)])


@pytest.fixture(scope="module")
def paper_loop():
    # One loop for the tests on `paper`, so that each kernel compiles once.
    return NumbaClosedLoop(BUILTIN["paper"], make_controller("ifotsmc").params)


def test_numba_is_reported_available():
    assert numba_available()


@pytest.mark.slow  # numba compiles the loop: 5-20 s each
@pytest.mark.parametrize("scenario", ["paper", "nominal", "smooth-friction"])
def test_numba_loop_agrees_with_ours(functions, paper_loop, scenario):
    # Sign, no and tanh friction over 1 s.
    sc = replace(BUILTIN[scenario], duration_s=1.0)
    ctrl = make_controller("ifotsmc")
    r = run_experiment(ctrl, sc, functions=functions)
    loop = paper_loop if scenario == "paper" else NumbaClosedLoop(sc, ctrl.params)
    x = loop.simulate(_x0(ctrl, r), _refs(sc, functions), sc.dt_s)
    assert x.shape == (loop.nx,)
    assert np.abs(x[:2] - r.theta[-1]).max() <= 1e-12
    assert np.abs(x[2:4] - r.dtheta[-1]).max() <= 1e-12
    assert loop.compile_s["simulate"] > 0


@pytest.mark.slow  # numba compiles the parallel loop
def test_numba_batch_agrees_with_ours_per_plant(functions, paper_loop):
    # Four plants (masses and friction values +-10 %) in one parallel call over 1 s.
    base = replace(BUILTIN["paper"], duration_s=1.0)
    ctrl = make_controller("ifotsmc")
    rng = np.random.default_rng(3)
    scenarios = []
    for f in rng.uniform(0.9, 1.1, (4, 6)):
        pl, fr = base.plant, base.friction
        masses = base.with_parameters(
            m11=pl.m11 * f[0], m12=pl.m12 * f[1], m21=pl.m21 * f[2], m22=pl.m22 * f[3]
        )
        friction = replace(fr, coulomb_Nm=fr.coulomb_Nm * f[4], viscous_Nms=fr.viscous_Nms * f[5])
        scenarios.append(replace(masses, friction=friction))
    ours = run_batch(ctrl, scenarios, functions=functions)
    x0s = np.array([_x0(ctrl, r) for r in ours])
    plants = np.array([five_bar_plant(sc, functions).values for sc in scenarios])
    models = np.array([five_bar_control_model(sc, functions).values for sc in scenarios])
    xs = paper_loop.simulate_batch(x0s, plants, models, _refs(base, functions), base.dt_s)
    assert xs.shape == (4, paper_loop.nx)
    for x, r in zip(xs, ours, strict=True):
        assert np.abs(x[:2] - r.theta[-1]).max() <= 1e-12
        assert np.abs(x[2:4] - r.dtheta[-1]).max() <= 1e-12
    assert paper_loop.compile_s["simulate_batch"] > 0


def test_numba_loop_refuses_what_it_does_not_implement():
    sc = BUILTIN["paper"]
    with pytest.raises(ValueError, match="full-order"):
        NumbaClosedLoop(sc, make_controller("ifotsmc", surface="printed").params)
    with pytest.raises(ValueError, match="full-order"):
        NumbaClosedLoop(sc, make_controller("ifotsmc-model").params)
