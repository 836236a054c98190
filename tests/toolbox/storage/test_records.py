"""Dataclasses to JSON-ready records and back: the same values, to the bit, or a named error."""

from __future__ import annotations

import json
import warnings

import pytest

from fivebar_smc.toolbox import (
    BUILTIN,
    CONTROLLERS,
    InputError,
    Integration,
    Scenario,
    make_controller,
)
from fivebar_smc.toolbox.controllers import controller_from_record, controller_record
from fivebar_smc.toolbox.sim.scenario import scenario_from_record, scenario_record
from fivebar_smc.toolbox.storage.records import from_record, to_record


def _json(record):
    return json.loads(json.dumps(record))  # what a file holds


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_scenarios_round_trip(name):
    sc = BUILTIN[name]
    back = scenario_from_record(_json(scenario_record(sc)))
    assert back == sc and hash(back) == hash(sc)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_controllers_round_trip_with_every_parameter(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = make_controller(name)
        back = controller_from_record(_json(controller_record(ctrl)))
    assert back == ctrl and hash(back) == hash(ctrl)  # hashable: it keys the built loops


def test_floats_survive_json_to_the_bit():
    i = Integration(dt=1 / 3000, rtol=1e-13 / 7)
    back = from_record(Integration, _json(to_record(i)))
    assert back == i and back.dt.hex() == i.dt.hex()


@pytest.mark.parametrize(
    ("record", "match"),
    [
        ({"dt_s": "fast"}, "scenario.dt_s"),
        ({"plant": {"m99": 1.0}}, "m99"),
        ({"plant": {"m11": 0.9}, "parameters": [[1, 2, 3]]}, "parameters=.*needs NAME = value"),
        ({"friction": {"model": "glue"}}, "friction.model"),
        ({"circle": {"centre_m": [0.1]}}, "trajectory.centre_m"),  # an old record's circle
        ({"uncertainty": [["l0", 0.1, 0.2]]}, "l0"),
        ({"color": "red"}, "color"),
        ({"dt_s": float("nan")}, "dt_s"),
    ],
)
def test_a_bad_scenario_record_names_the_key(record, match):
    with pytest.raises(InputError, match=match):
        scenario_from_record(record)


def test_a_bad_controller_record_names_the_key():
    with pytest.raises(InputError, match="'nope'"):
        controller_from_record({"name": "nope", "params": {}})
    with pytest.raises(InputError, match=r"params\.rbf\.nodes"):
        controller_from_record({"name": "smc", "params": {"rbf": {"nodes": 2.5}}})
    with pytest.raises(InputError, match="omega9"):
        controller_from_record({"name": "ifotsmc", "params": {"omega9": 1}})
    assert isinstance(scenario_from_record({}), Scenario)
