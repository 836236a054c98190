"""The [sampling], [sensors] and [actuator] tables (DESIGN §12): defaults, validation, records."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.hardware import Actuator, Hardware, Sampling, Sensors
from fivebar_smc.toolbox.sim.scenario import (
    BUILTIN,
    load_scenario,
    scenario_from_record,
    scenario_record,
)


def test_every_builtin_scenario_is_the_ideal_continuous_loop():
    for sc in BUILTIN.values():
        assert sc.hardware.ideal and sc.loop_steps == sc.steps
        assert sc.hardware.structure() == ("continuous",)


def test_a_scenario_file_sets_all_three_tables(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(
        'base = "paper"\n[sampling]\ncontrol_rate_hz = 500\ndelay_samples = 1\nplant_dt_s = 0.0005\n'
        "[sensors]\nencoder_counts_per_rev = 4096\nnoise_rad = 1e-5\nnoise_seed = 3\n"
        'estimator = "filtered"\nfilter_cutoff_hz = 40\nfilter_order = 3\n'
        "[actuator]\ntorque_limit_Nm = [5, 4]\nlag_s = 0.002\n"
    )
    sc = load_scenario(str(path))
    assert sc.sampling == Sampling(500.0, 1, 0.0005)
    assert sc.sensors == Sensors(4096, 1e-5, 3, "filtered", 40.0, 3)
    assert sc.actuator == Actuator((5.0, 4.0), 0.002)
    assert sc.sensors.quantum_rad == 2 * math.pi / 4096
    assert sc.hardware.plant_substeps(sc.dt_s) == (0.0005, 4)
    assert sc.loop_steps == 5000 and not sc.hardware.ideal
    assert scenario_from_record(scenario_record(sc)) == sc  # provenance keeps every value


def test_one_torque_limit_applies_to_every_joint():
    assert Actuator(torque_limit_Nm=(5.0,)).limits(2) == (5.0, 5.0)
    assert Actuator().limits(2) == (math.inf, math.inf)
    with pytest.raises(InputError, match=r"torque_limit_Nm=\[1.0, 2.0, 3.0\]: needs 1 value"):
        Actuator(torque_limit_Nm=(1.0, 2.0, 3.0)).limits(2)
    # A scenario's list is checked against its mechanism's joints as the run is set up (the
    # scenario alone does not know them), before anything is built.
    from fivebar_smc.toolbox.sim.run_setup import run_setup

    three = replace(BUILTIN["paper"], actuator=Actuator(torque_limit_Nm=(1.0, 2.0, 3.0)))
    with pytest.raises(InputError, match=r"needs 1 value \(every joint\) or 2$"):
        run_setup(three)


def test_the_plant_step_defaults_to_dt_or_the_largest_step_below_it_that_divides_the_period():
    hw = Hardware(Sampling(control_rate_hz=200), Sensors(), Actuator())
    assert hw.plant_substeps(1e-3) == pytest.approx((1e-3, 5))
    # 1/300 s is no multiple of 1 ms: four steps of 1/1200 s, never one of 1/300 s (coarser
    # than the step asked for, as it once was)
    hw = Hardware(Sampling(control_rate_hz=300), Sensors(), Actuator())
    step, k = hw.plant_substeps(1e-3)
    assert k == 4 and step == pytest.approx(1 / 1200)
    # A step longer than the period: the plant steps once a period
    hw = Hardware(Sampling(control_rate_hz=2000), Sensors(), Actuator())
    assert hw.plant_substeps(1e-3) == pytest.approx((5e-4, 1))


@pytest.mark.parametrize(("lag", "refused"), [(4e-4, False), (3.6e-4, False), (3.5e-4, True)])
def test_a_motor_lag_the_plant_step_would_integrate_unstably_is_refused(lag, refused):
    # RK4 keeps exp(-t / lag) decaying while |R(-h / lag)| <= 1, R its stability polynomial:
    # at a 1 ms step, lags down to 0.36 ms.
    def R(z):
        return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24

    assert (abs(R(-1e-3 / lag)) > 1) == refused
    hw = Hardware(Sampling(control_rate_hz=50), Sensors(), Actuator(lag_s=lag))
    if not refused:
        assert hw.plant_substeps(1e-3) == pytest.approx((1e-3, 20))
        return
    with pytest.raises(InputError, match=r"^actuator.lag_s=0.00035: the plant's RK4 step 0.001 s "
                                         r"is 2.86 times it, .* at most 0.000975 s$"):  # fmt: skip
        hw.plant_substeps(1e-3)


@pytest.mark.parametrize(
    ("make", "pattern"),
    [
        (lambda: Sampling(control_rate_hz=0.0), r"sampling.control_rate_hz=0.0: must be > 0"),
        (lambda: Sampling(control_rate_hz=math.nan), r"control_rate_hz=nan: needs a finite"),
        (lambda: Sampling(delay_samples=2), r"sampling.delay_samples=2: allowed 0, 1"),
        (lambda: Sampling(plant_dt_s=-1e-3), r"sampling.plant_dt_s=-0.001: must be > 0"),
        (lambda: Sensors(encoder_counts_per_rev=1), r"encoder_counts_per_rev=1: needs a whole number from 2 to 2\*\*53"),
        (lambda: Sensors(encoder_counts_per_rev=4096.0), r"encoder_counts_per_rev=4096.0"),
        (lambda: Sensors(noise_rad=-1e-6), r"sensors.noise_rad=-1e-06: must be >= 0"),
        (lambda: Sensors(estimator="kalman"), r"sensors.estimator='kalman': allowed ideal"),
        (lambda: Sensors(filter_order=5), r"sensors.filter_order=5: allowed 1, 2, 3, 4"),
        (lambda: Sensors(levant_lipschitz=0.0), r"levant_lipschitz=0.0: must be > 0"),
        # One value is the limit of every joint, named as the file writes it; one of several by
        # its index.
        (lambda: Actuator(torque_limit_Nm=(0.0,)), r"actuator.torque_limit_Nm=0.0: must be > 0"),
        (lambda: Actuator(torque_limit_Nm=(5.0, -1.0)), r"torque_limit_Nm\[1\]=-1.0: must be > 0"),
        (lambda: Actuator(lag_s=-0.1), r"actuator.lag_s=-0.1: must be >= 0"),
    ],
)  # fmt: skip
def test_bad_values_name_the_key(make, pattern):
    with pytest.raises(InputError, match=pattern):
        make()


@pytest.mark.parametrize(
    ("changes", "pattern"),
    [
        ({"sampling": Sampling(control_rate_hz=500, plant_dt_s=3e-4)},
         r"plant_dt_s=0.0003: must divide the control period 0.002 s"),
        ({"sampling": Sampling(control_rate_hz=0.15)}, r"needs a whole number of control periods"),
        ({"sampling": Sampling(control_rate_hz=300)}, r"needs a whole number of control periods"),
        ({"sensors": Sensors(estimator="filtered", filter_cutoff_hz=600.0)},
         r"filter_cutoff_hz=600.0: must be below half the control rate \(500 Hz\)"),
        # A cut-off the file never wrote is said to be the default.
        ({"sensors": Sensors(estimator="filtered"), "sampling": Sampling(control_rate_hz=20)},
         r"^sensors.filter_cutoff_hz=50.0 \(the default\): must be below half the control "
         r"rate \(10 Hz\)$"),
        ({"sampling": Sampling(control_rate_hz=1, plant_dt_s=5e-7)},
         r"duration_s=10.0: 2e\+07 plant steps of 5e-07 s, at most 1e7 allowed"),
    ],
)  # fmt: skip
def test_a_scenario_refuses_hardware_that_cannot_run(changes, pattern):
    base = replace(BUILTIN["paper"], duration_s=10.0 if "300" not in str(changes) else 1.001)
    with pytest.raises(InputError, match=pattern):
        replace(base, **changes)
