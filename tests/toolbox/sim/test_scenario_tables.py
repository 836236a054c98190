"""A scenario's one parameter table and one desired path, "not set" as None, old files and
records read onto them, and the relative span of ``[uncertainty]`` (issue 25, item 1)."""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from cli_runs import run

from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.desired_path import Trajectory
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import (
    BUILTIN,
    Scenario,
    scenario_from_record,
    scenario_from_toml,
    scenario_record,
)

#: Records written by ``scenario_record`` at f86cb18, before this table and path existed.
LEGACY = json.loads((Path(__file__).parent / "legacy_scenario_records.json").read_text())["records"]
#: Each legacy record's scenario, in today's fields (TOML text; base "paper" unless given).
TODAY = {
    "paper-ifotsmc": "",
    "nominal-ifotsmc": 'base = "nominal"',
    "plant-ifotsmc": """
        name = "heavier"
        duration_s = 3.0
        initial_position_m = [0.07, 0.205]
        [parameters]
        m11 = 0.9
        r21 = 0.05
        [trajectory]
        kind = "line"
        start_m = [0.05, 0.18]
        end_m = [0.09, 0.2]
        period_s = 2.0
    """,
    "arm-ifotsmc": """
        name = "arm"
        mechanism = "two-link-arm"
        duration_s = 3.0
        [parameters]
        m1 = 1.2
        [uncertainty]
        m1 = [1.0, 1.4]
    """,
    "arm3-tsmc": 'base = "nominal"\nname = "arm3"\nmechanism = "three-link-arm"\nduration_s = 2.0',
    "fourbar-smc": 'name = "fourbar"\nmechanism = "four-bar"\nduration_s = 2.0',
    "hw-ifotsmc": 'name = "hw"\nduration_s = 2.0\n[sampling]\ncontrol_rate_hz = 500.0',
}


def _toml(tmp_path: Path, text: str, name: str = "s") -> Scenario:
    path = tmp_path / f"{name}.toml"
    lines = [line.strip() for line in text.strip().splitlines()]
    path.write_text("\n".join(lines) + "\n")
    return scenario_from_toml(path)


def test_what_may_be_unset_is_none_by_default():
    sc = Scenario()
    unset = {f.name for f in fields(sc) if getattr(sc, f.name) is None}
    assert {"trajectory", "initial_position_m", "initial_theta_rad", "uncertainty",
            "controller", "mechanism_text"} <= unset  # fmt: skip
    assert sc.parameters == ()  # the mechanism's defaults: Table 1 for the five-bar
    np.testing.assert_array_equal(run_setup(sc).p_true, run_setup(sc).mechanism.defaults)


@pytest.mark.parametrize("key", sorted(LEGACY))
def test_old_records_read_as_the_same_scenario_in_todays_fields(tmp_path, key):
    text = TODAY[key]
    if key.split("-")[0] in ("paper", "nominal"):
        today = BUILTIN[key.split("-")[0]]
    else:
        today = _toml(tmp_path, text, key.split("-")[0])
    old = scenario_from_record(LEGACY[key])
    assert old == today
    # and today's record reads back value for value
    assert scenario_from_record(scenario_record(old)) == old


def test_an_old_record_runs_bit_for_bit_as_todays_scenario(tmp_path):
    for key, controller in (("plant-ifotsmc", "ifotsmc"), ("arm-ifotsmc", "smc")):
        old = scenario_from_record(LEGACY[key])
        today = _toml(tmp_path, TODAY[key], key.split("-")[0])
        a = run_experiment(controller, old, duration=0.3)
        b = run_experiment(controller, today, duration=0.3)
        np.testing.assert_array_equal(a.theta, b.theta)
        assert a.theta.shape == (301, 2)


def test_an_old_files_plant_and_circle_tables_are_the_parameters_and_the_circle(tmp_path):
    old = _toml(tmp_path, "[plant]\nm12 = 1.3\n[circle]\nradius_m = 0.02\nrate_rad_s = 2.0", "a")
    new = _toml(tmp_path, '[parameters]\nm12 = 1.3\n[trajectory]\nkind = "circle"\n'
                "radius_m = 0.02\nrate_rad_s = 2.0", "a")  # fmt: skip
    assert old == new and old.parameters == (("m12", 1.3),)
    assert old.trajectory.circle.radius_m == 0.02 and old.trajectory.circle.centre_m == (
        0.066,
        0.17,
    )
    assert run_setup(old).p_true[run_setup(old).mechanism.parameter_names.index("m12")] == 1.3
    with pytest.raises(InputError, match=r"mass: 'm12' = -1\.17 at these parameters: must be > 0"):
        run_setup(_toml(tmp_path, "[plant]\nm12 = -1.17", "b"))
    with pytest.raises(InputError, match=r"parameters\.m11: not a parameter of two-link-arm"):
        run_setup(_toml(tmp_path, 'mechanism = "two-link-arm"\n[plant]\nm11 = 1.0', "c"))


def test_the_parameter_table_is_the_same_however_written():
    a = Scenario(parameters=(("m11", 0.9), ("r21", 0.05)))
    b = Scenario(parameters=(("r21", 0.05), ("m11", 0.9)))
    assert a == b and a.with_parameters(m11=1.0).parameters == (("m11", 1.0), ("r21", 0.05))


def test_a_path_set_to_the_default_circle_runs_as_the_unset_one():
    set_, unset = Scenario(trajectory=Trajectory()), Scenario()
    a = run_experiment("smc", set_, duration=0.2)
    b = run_experiment("smc", unset, duration=0.2)
    np.testing.assert_array_equal(a.theta, b.theta)
    # on a mechanism without inverse kinematics the unset path is the joint default
    assert run_setup(Scenario(mechanism="four-bar")).path.kind == "joint"


@pytest.mark.parametrize(
    ("text", "name", "span"),
    [
        ("[uncertainty]\nm11 = 0.1", "m11", (0.72, 0.88)),
        ("[parameters]\nm11 = 1.0\n[uncertainty]\nm11 = 0.25", "m11", (0.75, 1.25)),
        ("[uncertainty]\ncoulomb_Nm = 0.5", "coulomb_Nm", (0.15, 0.45)),
        ("[uncertainty]\nonset_s = 0.1", "onset_s", (2.7, 3.3)),
        ("[uncertainty]\ndisturbance_Nm = 0.5", "disturbance_Nm", (1.0, 3.0)),
        ('mechanism = "two-link-arm"\n[parameters]\nm1 = 1.2\n[uncertainty]\nm1 = 0.1', "m1",
         (1.08, 1.32)),
    ],
)  # fmt: skip
def test_a_relative_span_is_plus_minus_about_the_nominal_value(tmp_path, text, name, span):
    sc = _toml(tmp_path, text)
    ((got, lo, hi),) = sc.uncertainty
    assert got == name and math.isclose(lo, span[0]) and math.isclose(hi, span[1])
    assert scenario_from_record(scenario_record(sc)) == sc  # the record holds the range


def test_ranges_and_spans_mix_and_a_sweep_draws_inside_them(tmp_path):
    from fivebar_smc.toolbox.studies.sweep import sample_scenarios

    sc = _toml(tmp_path, "[uncertainty]\nm11 = 0.1\nm12 = [1.0, 1.1]")
    assert [r[0] for r in sc.uncertainty] == ["m11", "m12"]
    drawn, values, names = sample_scenarios(sc, 20, seed=2)
    assert names == ["m11", "m12"]
    assert (values[:, 0] >= 0.72).all() and (values[:, 0] <= 0.88).all()
    assert all(dict(s.parameters)["m11"] == v for s, v in zip(drawn, values[:, 0], strict=True))


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ("-0.1", r"uncertainty\.m11=-0\.1: a relative span must be in \(0, 1\)"),
        ("0", r"uncertainty\.m11=0: a relative span must be in \(0, 1\)"),
        ("1.0", r"uncertainty\.m11=1\.0: a relative span must be in \(0, 1\)"),
        ("1.5", r"uncertainty\.m11=1\.5: a relative span must be in \(0, 1\)"),
        ("true", r"uncertainty\.m11=True: needs a list of 2 numbers"),
    ],
)
def test_a_relative_span_outside_zero_one_is_refused(tmp_path, value, match):
    with pytest.raises(InputError, match=match):
        _toml(tmp_path, f"[uncertainty]\nm11 = {value}")


def test_a_span_without_a_nominal_value_is_refused(tmp_path):
    with pytest.raises(InputError, match=r"uncertainty\.coulomb_Nm=0\.1: its nominal value is 0"):
        _toml(tmp_path, 'base = "nominal"\n[uncertainty]\ncoulomb_Nm = 0.1')
    with pytest.raises(InputError, match=r"uncertainty\.mass=0\.1: no nominal value to span"):
        _toml(tmp_path, "[uncertainty]\nmass = 0.1")


@pytest.mark.parametrize("value", ["-0.1", "1.0"])
def test_the_command_line_refuses_a_bad_span_in_one_line_exit_2(tmp_path, capsys, value):
    path = tmp_path / "bad.toml"
    path.write_text(f"[uncertainty]\nm11 = {value}\n")
    code, out, err = run(capsys, "sweep", "--controller", "smc", "--samples", "4",
                         "--scenario", str(path))  # fmt: skip
    assert code == 2 and out == ""
    assert err.strip().count("\n") == 0 and "a relative span must be in (0, 1)" in err
