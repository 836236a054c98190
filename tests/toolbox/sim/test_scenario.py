"""Scenarios: built-ins, TOML overrides that change only what they name, clear errors."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest

from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN, Scenario, load_scenario, scenario_from_toml


def test_paper_defaults_are_design_section_4():
    s = BUILTIN["paper"]
    assert s.estimate_com_scale == 0.9
    assert (s.friction.model, s.friction.coulomb_Nm, s.friction.viscous_Nms) == ("sign", 0.3, 0.7)
    assert s.disturbance.torque_Nm == (2.0, 2.0) and s.disturbance.onset_s == 3.0
    # Not set: the mechanism's own path and start (the five-bar's circle, 1 cm above its top).
    assert s.trajectory is None and s.initial_position_m is None and s.initial_theta_rad is None
    setup = run_setup(s)
    circle = setup.path.circle
    assert circle.centre_m == (0.066, 0.17) and circle.radius_m == 0.03
    assert math.isclose(circle.rate_rad_s, math.pi) and math.isclose(
        circle.start_angle_rad, math.pi / 2
    )
    assert setup.mechanism.implementation.start_position_m == (0.066, 0.21)
    theta0, dtheta0 = setup.initial_state()
    np.testing.assert_allclose(setup.mechanism.model(setup.p_true).fk(theta0), (0.066, 0.21),
                               atol=1e-12)  # fmt: skip
    assert s.initial_velocity_rad_s == (0.0, 0.0) and not dtheta0.any()
    assert (s.duration_s, s.dt_s, s.steps) == (10.0, 0.001, 10000)


def test_nominal_and_smooth_friction():
    n, sm = BUILTIN["nominal"], BUILTIN["smooth-friction"]
    assert (
        n.friction.model == "none"
        and n.disturbance.torque_Nm == (0.0, 0.0)
        and n.estimate_com_scale == 0.9
    )
    assert sm.friction.model == "tanh" and sm.disturbance == BUILTIN["paper"].disturbance


def _flat(s: Scenario) -> dict:
    out = {}
    for f in fields(s):
        v = getattr(s, f.name)
        if hasattr(v, "__dataclass_fields__"):
            out.update({f"{f.name}.{k}": x for k, x in _flat(v).items()})
        else:
            out[f.name] = v
    return out


def test_toml_override_changes_what_it_names_and_nothing_else(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(
        'base = "paper"\nduration_s = 5\n[plant]\nm11 = 0.9\n[friction]\ncoulomb_Nm = 0.1\n'
        "[disturbance]\ntorque_Nm = [1.0, -1.0]\n"
    )
    s = scenario_from_toml(path)
    before, after = _flat(BUILTIN["paper"]), _flat(s)
    changed = {k for k in before if before[k] != after[k]}
    assert changed == {
        "name",
        "duration_s",
        "parameters",
        "friction.coulomb_Nm",
        "disturbance.torque_Nm",
    }
    assert s.parameters == (("m11", 0.9),)  # an old file's [plant]: the one parameter table
    assert s.name == "mine" and s.plant.m11 == 0.9 and s.disturbance.torque_Nm == (1.0, -1.0)


def test_toml_may_start_from_another_builtin(tmp_path):
    path = tmp_path / "n.toml"
    path.write_text('base = "nominal"\nname = "short"\nduration_s = 2.0\n')
    s = load_scenario(str(path))
    assert s.friction.model == "none" and s.name == "short" and s.duration_s == 2.0


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("durationn_s = 5", "unknown scenario key 'durationn_s'"),
        ("[friction]\ncoulomb = 1", "unknown scenario key 'friction.coulomb'"),
        ("[plant]\nmass = 1", "unknown scenario key 'plant.mass'"),
        ('duration_s = "ten"', "duration_s='ten': needs a number"),
        ("duration_s = true", "duration_s=True: needs a number"),
        (
            "[friction]\nmodel = 'viscous'",
            "friction.model='viscous': allowed 'sign', 'tanh', 'none'",
        ),
        (
            '[disturbance]\ntorque_Nm = [1.0, "x"]',
            r"disturbance.torque_Nm\[1\]='x': needs a number",
        ),
        ("friction = 3", "friction=3: needs a table"),
        ('base = "papr"', "base='papr': allowed paper, nominal, smooth-friction"),
        ("dt_s = 0.0", "dt_s=0.0: must be > 0"),
        ("dt_s = -0.001", "dt_s=-0.001: must be > 0"),
        ("duration_s = 0.0005", "dt_s=0.001: must not exceed duration_s=0.0005"),
        ("[parameters]\nm11 = nan", "parameters.m11=nan: must be finite"),
        ("[circle]\nradius_m = 0", "trajectory.radius_m=0.0: must be > 0"),
        ("[circle]\nradius = 0.1", "circle=.*needs a table \\[circle\\] of centre_m"),
        (
            '[circle]\nradius_m = 0.02\n[trajectory]\nkind = "line"',
            "circle: read only by trajectory.kind='circle', not 'line'",
        ),
        ("duration_s = nan", "duration_s=nan: must be finite"),
        # TOML reads digits as an int, one too large for a float:
        (
            "duration_s = 10000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
            r"duration_s=100000000000\.\.\. \(401 digits, beyond a float\)",
        ),
        (
            "[parameters]\nm11 = 10000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
            r"parameters\.m11=100000000000\.\.\. \(401 digits",
        ),
        (
            "[circle]\nradius_m = 10000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
            r"trajectory\.radius_m=100000000000\.\.\. \(401 digits",
        ),
        (
            "[sensors]\nencoder_counts_per_rev = 10000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
            r"sensors\.encoder_counts_per_rev=100000000000\.\.\. \(401 digits, beyond a float\): needs a whole number from 2 to 2\*\*53",
        ),
        ("duration_s = = 3", "not valid TOML"),
    ],
)
def test_bad_toml_names_the_key(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(InputError, match=match):
        scenario_from_toml(path)


def test_missing_file_and_unknown_name():
    with pytest.raises(InputError, match="cannot be read"):
        load_scenario("/nonexistent/x.toml")
    with pytest.raises(
        InputError, match="scenario 'papers': allowed paper, nominal, smooth-friction"
    ):
        load_scenario("papers")


def test_scenario_records_are_every_value_each_a_fresh_copy():
    from fivebar_smc.toolbox.sim.scenario import scenario_from_record, scenario_record
    from fivebar_smc.toolbox.storage.records import to_record

    for sc in BUILTIN.values():
        first = scenario_record(sc)
        assert first == to_record(sc)  # kept as JSON: the same values, tuples as lists
        assert scenario_from_record(first) == sc
        first["name"] = "changed by a caller"
        first["friction"]["coulomb_Nm"] = -1.0
        assert scenario_record(sc) == to_record(sc)  # what the caller changed is not kept


def test_a_scenario_made_in_python_from_lists_arrays_and_a_dict_is_the_same_value():
    # What a user writes in Python (lists, arrays, a dict of parameters) is kept as the
    # tuples the fields declare: the scenario hashes (a list once raised "unhashable type"
    # in the first run) and equals the one written with tuples.
    from fivebar_smc.toolbox.sim.hardware import Actuator
    from fivebar_smc.toolbox.sim.scenario import Disturbance

    as_python = Scenario(
        initial_theta_rad=[1.9, 1.1], initial_velocity_rad_s=np.zeros(2),
        parameters={"m11": 0.5}, disturbance=Disturbance(torque_Nm=[1.0, 1.0]),
        actuator=Actuator(torque_limit_Nm=[5.0]), uncertainty=[["m11", 0.4, 0.6]],
    )  # fmt: skip
    as_tuples = Scenario(
        initial_theta_rad=(1.9, 1.1), initial_velocity_rad_s=(0.0, 0.0),
        parameters=(("m11", 0.5),), disturbance=Disturbance(torque_Nm=(1.0, 1.0)),
        actuator=Actuator(torque_limit_Nm=(5.0,)), uncertainty=(("m11", 0.4, 0.6),),
    )  # fmt: skip
    assert as_python == as_tuples and hash(as_python) == hash(as_tuples)
    from pathlib import Path

    assert Scenario(mechanism=Path("my-arm.toml")).mechanism == "my-arm.toml"
    # One number is one value for every joint, as in a TOML file.
    assert Disturbance(torque_Nm=1.0) == Disturbance(torque_Nm=(1.0,))
    assert Actuator(torque_limit_Nm=5).torque_limit_Nm == (5.0,)
    assert Scenario(initial_velocity_rad_s=0.1).initial_velocity_rad_s == (0.1,)


@pytest.mark.parametrize(
    ("changes", "match"),
    [({"parameters": ["m11"]}, r"parameters\[0\]='m11': needs a parameter's name and its value"),
     ({"parameters": {"m11": "x"}}, r"parameters.m11='x': needs a number"),
     ({"initial_theta_rad": [1.9, "a"]}, r"initial_theta_rad\[1\]='a': needs a number"),
     ({"initial_position_m": [0.1]}, r"initial_position_m=\[0.1\]: needs a list of 2 numbers")],
)  # fmt: skip
def test_a_bad_sequence_or_table_in_python_is_refused_naming_it(changes, match):
    with pytest.raises(InputError, match=match):
        Scenario(**changes)


def test_a_scenario_whose_controller_table_holds_a_table_is_keyed_by_its_contents(tmp_path):
    # A [controller] table with a table in it (a law's adaptation options) is a dict, which
    # does not hash: such a scenario is kept by its identity and its record as it is now.
    from fivebar_smc.toolbox.sim.scenario import scenario_key

    (tmp_path / "sc.toml").write_text('base = "paper"\n[controller]\nname = "smc"\n'
                                      'adaptation = { sigma = 0.1 }\n')  # fmt: skip
    sc = load_scenario(str(tmp_path / "sc.toml"))
    first = scenario_key(sc)
    hash(first)
    assert first == scenario_key(sc)
    dict(sc.controller)["adaptation"]["sigma"] = 0.2  # changed in place
    assert scenario_key(sc) != first
    assert scenario_key(BUILTIN["paper"]) is BUILTIN["paper"]


def test_a_group_given_as_a_dict_reads_as_its_class_as_a_toml_table_does():
    from fivebar_smc.toolbox.sim.desired_path import Trajectory
    from fivebar_smc.toolbox.sim.scenario import Friction

    sc = Scenario(friction={"model": "tanh"}, trajectory={"kind": "circle", "radius_m": 0.02},
                  controller={"name": "ctc"}, uncertainty={"m11": (0.7, 0.9)})  # fmt: skip
    assert sc.friction == Friction(model="tanh")
    assert sc.trajectory == Trajectory(kind="circle", radius_m=0.02)
    assert sc.controller == (("name", "ctc"),) and sc.uncertainty == (("m11", 0.7, 0.9),)
    hash(sc)


@pytest.mark.parametrize(
    ("changes", "match"),
    [({"friction": "sign"}, r"friction='sign': needs a Friction \(or a dict of its fields\)"),
     ({"disturbance": (1.0, 1.0)}, r"disturbance=\(1.0, 1.0\): needs a Disturbance"),
     ({"sensors": 3}, r"sensors=3: needs a Sensors"),
     ({"trajectory": {"kind": "bogus"}}, r"trajectory.kind='bogus': allowed"),
     ({"friction": {"modle": "tanh"}}, r"unknown key friction.'modle' for Friction"),
     ({"controller": "ctc"}, r"controller='ctc': needs a table \[controller\] with name"),
     ({"uncertainty": {"m11": "x"}}, r"uncertainty\[0\]=\('m11', 'x'\): needs a parameter's name"),
     ({"uncertainty": [("m11", "a", 1)]}, r"uncertainty.m11=\['a', 1\]: needs a low and a high")],
)  # fmt: skip
def test_a_group_of_another_type_is_refused_naming_it(changes, match):
    with pytest.raises(InputError, match=match):
        Scenario(**changes)
