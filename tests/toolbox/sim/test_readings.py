"""The readings of the paper's units (DESIGN §10): friction and the disturbance as torques
or as accelerations, checked against the mass matrix."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.dynamics.model import FiveBarModel
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.plant import five_bar_plant
from fivebar_smc.toolbox.sim.scenario import (
    Disturbance,
    Friction,
    load_scenario,
    scenario_from_toml,
)

THETA = np.array([2.4637736044465157, 0.6778190491432778])
DTHETA = np.array([0.4, -0.3])
TAU = np.array([0.2, -0.1])


def _accel(functions, sc, t=5.0) -> np.ndarray:
    plant = five_bar_plant(sc, functions)
    a = plant.acceleration(ca.SX(t), ca.SX(ca.DM(THETA)), ca.SX(ca.DM(DTHETA)), ca.SX(ca.DM(TAU)))
    return np.asarray(ca.Function("a", [plant.parameters], [a])(plant.values), float).ravel()


@pytest.mark.parametrize("enters", ["torque", "acceleration"])
def test_the_disturbance_enters_as_the_reading_says(functions, enters):
    base = load_scenario("nominal")
    d = np.array([2.0, -1.0])
    on = replace(base, disturbance=Disturbance(torque_Nm=tuple(d), onset_s=1.0, enters=enters))
    delta = _accel(functions, on) - _accel(functions, base)
    M = FiveBarModel(base.plant, functions).M_a(THETA)
    # As a torque: M delta = d; as an acceleration: delta = d.
    want = np.linalg.solve(M, d) if enters == "torque" else d
    np.testing.assert_allclose(delta, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("enters", ["torque", "acceleration"])
def test_friction_enters_as_the_reading_says(functions, enters):
    base = load_scenario("nominal")
    fr = Friction(model="sign", coulomb_Nm=0.3, viscous_Nms=0.7, enters=enters)
    delta = _accel(functions, replace(base, friction=fr)) - _accel(functions, base)
    f = 0.3 * np.sign(DTHETA) + 0.7 * DTHETA
    M = FiveBarModel(base.plant, functions).M_a(THETA)
    want = -np.linalg.solve(M, f) if enters == "torque" else -f
    np.testing.assert_allclose(delta, want, rtol=1e-12, atol=1e-12)


def test_readings_are_read_from_toml_and_refused_when_unknown(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('[disturbance]\nenters = "acceleration"\n[friction]\nenters = "acceleration"\n')
    sc = scenario_from_toml(path)
    assert sc.disturbance.enters == "acceleration" and sc.friction.enters == "acceleration"
    path.write_text('[friction]\nenters = "force"\n')
    with pytest.raises(InputError, match=r"friction\.enters='force'"):
        scenario_from_toml(path)


def test_mujoco_refuses_a_reading_it_does_not_model():
    sc = replace(load_scenario("paper"), disturbance=Disturbance(enters="acceleration"))
    with pytest.raises(InputError, match="MuJoCo's model applies them as joint torques"):
        run_experiment("ifotsmc", sc, plant="mujoco", duration=0.01)
