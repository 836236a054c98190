"""Every study stage on one mechanism of each kind (issue 25): the paper's five-bar stood
upright (a described closed chain with gravity), the 3R arm (serial, 3 joints) and the
four-bar (closed, 1 joint), with a law defined here, as a user writes one."""

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pytest
from mechanism_scenarios import SCENARIOS, described_scenario

from fivebar_smc.toolbox.controllers import Controller
from fivebar_smc.toolbox.controllers.gains import GainRange
from fivebar_smc.toolbox.sim.experiment import run_batch, run_experiment
from fivebar_smc.toolbox.sim.scenario import scenario_mechanism
from fivebar_smc.toolbox.studies.sensitivity import sensitivity
from fivebar_smc.toolbox.studies.sweep import run_sweep
from fivebar_smc.toolbox.studies.tuning import tune


@dataclass(frozen=True)
class DampedPDParams:
    kp: float = 300.0  # 1/s²
    kd: float = 35.0  # 1/s


@dataclass(frozen=True)
class DampedPD(Controller):
    """Computed torque with PD feedback on the controller's model, a user's law."""

    Params = DampedPDParams
    params: DampedPDParams = field(default_factory=DampedPDParams)
    name = "damped-pd"
    SEARCH_SPACE = (GainRange("kp", 50.0, 800.0), GainRange("kd", 5.0, 80.0))

    def state_sizes(self, n):
        return {}

    def control(self, c):
        v = (
            c.ddtheta_d
            - self.params.kd * c.de
            - self.params.kp * c.e
            - c.model.F(c.theta, c.dtheta)
        )
        return c.model.Q_inv_times(c.theta, c.dtheta, v)

    def update(self, c, u, ddtheta):
        return ca.SX(0, 1), {"s": c.de + self.params.kd / 2 * c.e}


pytestmark = pytest.mark.slow
MECHANISMS = sorted(SCENARIOS)


@pytest.mark.parametrize("mechanism", MECHANISMS)
def test_a_batch_is_its_single_runs_to_the_bit(tmp_path, mechanism):
    sc = described_scenario(tmp_path, mechanism, 0.4)
    mech = scenario_mechanism(sc)
    k = next(i for i, n in enumerate(mech.parameter_names) if n.startswith("m"))  # a mass
    mass = float(mech.values(dict(sc.parameters))[k])
    heavier = [sc, sc.with_parameters(**{mech.parameter_names[k]: 1.05 * mass})]
    batch = run_batch(DampedPD(), heavier)
    assert not np.array_equal(batch[0].theta, batch[1].theta)  # the mass is in the run
    for scenario, b in zip(heavier, batch, strict=True):
        one = run_experiment(DampedPD(), scenario, on_divergence="return")
        assert np.array_equal(b.theta, one.theta) and not one.diverged


@pytest.mark.parametrize("mechanism", MECHANISMS)
def test_a_sweep_tuning_and_sensitivity_run_with_a_users_law(tmp_path, mechanism):
    sc = described_scenario(tmp_path, mechanism, 1.5)
    swept = run_sweep(DampedPD(), sc, samples=4, seed=0)
    assert len(swept.rows) == 4
    assert all(np.isfinite(r["steady_max_joint_error_rad"]) for r in swept.rows)
    tuned = tune(DampedPD(), sc, budget=21, seed=0)
    assert tuned.best is not None and tuned.best["objective"] <= tuned.baseline["objective"]
    s = sensitivity(DampedPD(), sc, ("kp", "kd"), transient_s=0.5)
    assert s.names == ("kp", "kd") and np.all(np.isfinite(s.gradient)) and s.surrogate > 0


@pytest.mark.parametrize("mechanism", MECHANISMS)
def test_mujocos_plant_runs_a_users_law_close_to_ours(tmp_path, mechanism):
    pytest.importorskip("mujoco")
    sc = described_scenario(tmp_path, mechanism, 0.5)
    ours = run_experiment(DampedPD(), sc, on_divergence="return")
    theirs = run_experiment(DampedPD(), sc, on_divergence="return", plant="mujoco")
    assert not ours.diverged and not theirs.diverged
    # Two integrations of the same dynamics (ours: RK4 on the derived model; MuJoCo's: its
    # own, controller sampled at the step) agree to a small fraction of the motion.
    # MuJoCo holds u over each step (a sampled controller) where ours is continuous: the two
    # agree to the effect of that hold, not to rounding (as on the 2R arm).
    assert np.abs(ours.theta - theirs.theta).max() < 2e-3
