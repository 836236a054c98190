"""The API's provenance: run_experiment records the run, rerun makes it again bit for bit."""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import numpy as np

from fivebar_smc.toolbox import BUILTIN, Integration, make_controller, run_experiment, run_sweep
from fivebar_smc.toolbox.sim.experiment import rerun


def test_rerun_equals_the_original_bit_for_bit(functions):
    sc = replace(BUILTIN["smooth-friction"], name="heavier", duration_s=0.8,
                 parameters=(("m12", 1.3),))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = make_controller("tsmc", alpha=1.5, K_V=(30.0, 25.0))
    r = run_experiment(ctrl, sc, integration=Integration(dt=2.5e-4), functions=functions)
    again = rerun(json.loads(json.dumps(r.provenance)), functions=functions)
    for name in ("theta", "dtheta", "u", "s", "F_hat"):
        assert np.array_equal(getattr(r, name), getattr(again, name), equal_nan=True), name
    assert r.provenance["integration"]["dt"] == 2.5e-4
    assert r.provenance["scenario"]["parameters"] == [["m12", 1.3]]


def test_a_sweep_records_its_controller_base_and_seed():
    base = replace(BUILTIN["paper"], duration_s=3.5, uncertainty=(("m11", 0.7, 0.9),))
    res = run_sweep(make_controller("smc", K=6.0), base, 3, seed=11)
    prov = res.provenance
    assert prov["seed"] == 11 and prov["samples"] == 3
    assert prov["controller"]["params"]["K"] == 6.0
    assert prov["scenario"]["uncertainty"] == [["m11", 0.7, 0.9]]
