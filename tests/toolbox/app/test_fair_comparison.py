"""The report's "Which reading reproduces the paper": its runs and their cache (DESIGN §14)."""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.toolbox.app import fair_comparison as fc


@pytest.mark.parametrize("label", [fc.READINGS[0][0], fc.READINGS[-1][0]])
def test_a_reading_runs_in_the_virtual_machine_with_the_compiled_figures(
    functions, monkeypatch, tmp_path, label
):
    """The readings run in the VM (each structure once); their figures must be those of the
    compiled rollout, to the bit, on both surfaces and both ways the terms enter."""
    from dataclasses import replace

    from fivebar_smc.toolbox.controllers import make_controller
    from fivebar_smc.toolbox.sim.experiment import run_experiment
    from fivebar_smc.toolbox.sim.integration import Integration

    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    monkeypatch.setattr(fc, "READING_AFTER_S", 0.3)
    assert fc.READING_RUN.backend == "vm"
    row = fc.reading_group(label, 0.6)
    assert row["recomputed"] and row["max_ee_error_m"] is not None
    _, d, f, surface = next(r for r in fc.READINGS if r[0] == label)
    base = fc._scenario("paper", 0.6)
    sc = replace(base, disturbance=replace(base.disturbance, enters=d),
                 friction=replace(base.friction, enters=f))  # fmt: skip
    with pytest.warns():  # Table 2's mu2, which the report lists
        controller = make_controller("ifotsmc", surface=surface)
    runs = [run_experiment(controller, sc, integration=i, on_divergence="return")
            for i in (fc.READING_RUN, Integration(backend="compiled"))]  # fmt: skip
    np.testing.assert_array_equal(runs[0].theta, runs[1].theta)
    np.testing.assert_array_equal(runs[0].u, runs[1].u)
    after = runs[1].t >= 0.3 - 1e-9
    assert row["max_ee_error_m"] == float(np.linalg.norm(runs[1].ee_error[after], axis=1).max())
    assert row["max_joint_error_rad"] == float(np.abs(runs[1].e[after]).max())


def test_a_reading_is_cached_by_its_inputs(monkeypatch, tmp_path):
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    monkeypatch.setattr(fc, "READING_AFTER_S", 0.3)
    label = fc.READINGS[1][0]
    first = fc.reading_group(label, 0.5)
    again = fc.reading_group(label, 0.5)
    assert first["recomputed"] and not again["recomputed"]
    assert {k: v for k, v in again.items() if k != "recomputed"} == {
        k: v for k, v in first.items() if k != "recomputed"
    }
    assert fc.reading_group(label, 0.6)["recomputed"]  # another horizon: run again
    monkeypatch.setattr(fc, "READING_AFTER_S", 0.2)  # another window: run again, measured in it
    moved = fc.reading_group(label, 0.5)
    assert moved["recomputed"] and moved["max_joint_error_rad"] >= first["max_joint_error_rad"]
