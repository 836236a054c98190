"""The JAX port of the default closed loop against our simulator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.interop.jax_loop import JaxClosedLoop, jax_available
from fivebar_smc.toolbox.interop.numpy_loop import reference_samples
from fivebar_smc.toolbox.sim.experiment import run_batch, run_experiment
from fivebar_smc.toolbox.sim.plant import five_bar_control_model, five_bar_plant
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN

jax = pytest.importorskip("jax")  # the module imports without it; building a loop needs it

SCENARIO = replace(BUILTIN["paper"], duration_s=1.0)


@pytest.fixture(scope="module")
def ctrl():
    return make_controller("ifotsmc")


@pytest.fixture(scope="module")
def loop(ctrl):
    return JaxClosedLoop(SCENARIO, ctrl.params)


@pytest.fixture(scope="module")
def refs(functions):
    traj = run_setup(SCENARIO, functions).trajectory
    return reference_samples(traj, SCENARIO.steps, SCENARIO.dt_s)


def _x0(result, ctrl) -> np.ndarray:
    return np.concatenate([result.theta[0], result.dtheta[0], ctrl.initial_state(2)])


def test_building_turns_on_float64(loop):
    # The documented process-wide side effect, without which the port would run in float32.
    assert jax_available()
    assert jax.config.jax_enable_x64


@pytest.mark.slow  # XLA compiles the scan
def test_jax_single_run_agrees_with_ours(functions, ctrl, loop, refs):
    r = run_experiment(ctrl, SCENARIO, functions=functions)
    x = loop.simulate(_x0(r, ctrl), refs, SCENARIO.dt_s)
    assert x.shape == (loop.nx,)
    assert np.abs(x[:2] - r.theta[-1]).max() <= 1e-12  # measured 1.1e-16 rad
    assert np.abs(x[2:4] - r.dtheta[-1]).max() <= 1e-12  # measured 3.1e-16 rad/s
    assert loop.compile_s["simulate"] > 0


@pytest.mark.slow  # XLA compiles the batch
def test_jax_batch_agrees_with_ours(functions, ctrl, loop, refs):
    # Four plants with the link masses scaled by 0.9 to 1.1: each run its own plant and model.
    p = SCENARIO.plant
    scenarios = [
        SCENARIO.with_parameters(m11=p.m11 * a, m12=p.m12 * b, m21=p.m21 * c, m22=p.m22 * d)
        for a, b, c, d in [(0.9, 1.1, 1.0, 0.95), (1.1, 0.9, 1.05, 1.0), (1.0, 1.0, 0.9, 1.1), (0.95, 1.05, 1.1, 0.9)]
    ]  # fmt: skip
    ours = run_batch(ctrl, scenarios, functions=functions)
    x0s = np.array([_x0(r, ctrl) for r in ours])
    plants = np.array([five_bar_plant(sc, functions).values for sc in scenarios])
    models = np.array([five_bar_control_model(sc, functions).values for sc in scenarios])
    xs = loop.simulate_batch(x0s, plants, models, refs, SCENARIO.dt_s)
    assert xs.shape == (4, loop.nx)
    theta = np.array([r.theta[-1] for r in ours])
    dtheta = np.array([r.dtheta[-1] for r in ours])
    assert np.abs(xs[:, :2] - theta).max() <= 1e-12  # measured 4.4e-16 rad
    assert np.abs(xs[:, 2:4] - dtheta).max() <= 1e-12  # measured 4.4e-16 rad/s
    assert loop.compile_s["simulate_batch"] > 0


def test_jax_loop_refuses_the_printed_surface_and_bad_shapes(ctrl, loop, refs):
    with pytest.raises(ValueError, match="full-order"):
        JaxClosedLoop(SCENARIO, replace(ctrl.params, surface="printed"))
    with pytest.raises(ValueError, match="x0"):
        loop.simulate(np.zeros(loop.nx + 1), refs, SCENARIO.dt_s)
    with pytest.raises(ValueError, match="refs"):
        loop.simulate(np.zeros(loop.nx), refs[:, :2], SCENARIO.dt_s)
    with pytest.raises(ValueError, match="plants"):
        loop.simulate_batch(
            np.zeros((2, loop.nx)), np.zeros((3, 23)), np.zeros((2, 17)), refs, 1e-3
        )


def test_spreading_over_cores_is_refused_once_jax_has_started(loop):
    # XLA reads its device count when JAX starts: too late here, and said so.
    from fivebar_smc.toolbox.interop.jax_loop import spread_over_cores

    assert not spread_over_cores(2)


_TWO_DEVICES = """
import sys
import numpy as np
from dataclasses import replace
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.interop.jax_loop import JaxClosedLoop, spread_over_cores
from fivebar_smc.toolbox.sim.scenario import BUILTIN

assert spread_over_cores(2)
import jax

sc = replace(BUILTIN["paper"], duration_s=0.02)
loop = JaxClosedLoop(sc, make_controller("ifotsmc").params)
refs = np.zeros((sc.steps, 3, 6))
x0 = np.zeros(loop.nx)
x0[:2] = (2.46, 0.68)
xs = loop.simulate_batch(np.tile(x0, (4, 1)), np.tile(loop.plant_values, (4, 1)),
                         np.tile(loop.model_values, (4, 1)), refs, sc.dt_s)
one = loop.simulate(x0, refs, sc.dt_s)
print(jax.device_count(), float(np.abs(xs - one).max()))
"""


@pytest.mark.slow  # a fresh process compiles the batch over two devices
def test_a_batch_split_over_two_devices_equals_single_runs(tmp_path):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    r = subprocess.run([sys.executable, "-c", _TWO_DEVICES], capture_output=True, text=True,
                       env=env, cwd=tmp_path, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    devices, difference = r.stdout.split()
    assert devices == "2"
    assert float(difference) <= 1e-12
