"""The report's "Toward the real robot" (DESIGN §12): its matrix, figures and computed verdict."""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.toolbox.app import hardware_matrix as rr
from fivebar_smc.toolbox.app.hardware_matrix import Cell
from fivebar_smc.toolbox.errors import ComputationError


def synthetic(errors: dict[str, tuple[float | None, float | None]]) -> dict:
    """A table where each controller has ``(ideal error, 16-bit error)``; TV(u)/s 1 everywhere,
    except CTC's, which doubles and a half with the real sensor."""
    table = {}
    for sc in rr.SCENARIOS:
        for label, _, _ in rr.CONTROLLERS:
            ideal, real = errors.get(label, (1e-3, 1e-3))
            for factor, level, _ in rr.levels():
                err, tv = ideal, 1.0
                if factor == "estimator" and level != "ideal":
                    err, tv = real, 2.5 if label == "CTC" else 1.0
                cell = Cell(err, None if err is None else tv, 1.5 if err is None else None)
                table[(sc, label, factor, level)] = cell
    return table


def test_the_verdict_reads_the_figures():
    table = synthetic({"IFOTSMC full-order": (1e-7, 1e-3), "STA": (1e-5, 2e-5), "CTC": (1e-4, 1e-4),
                       "IFOTSMC printed": (None, None)})  # fmt: skip
    v = rr.verdict(table)
    assert "the most accurate is **STA**: 2e-05 rad" in v[0]
    assert "goes from 1e-07 to 0.001 rad (×1e+04" in v[0]
    both = v[0].split("Holding both")[1]
    assert "STA (at 2e-05 rad)" in both and "CTC" not in both  # CTC's TV grew ×2.5
    assert "IFOTSMC full-order" not in both and "IFOTSMC printed" not in both
    st = {s.label: s for s in rr.standings(table, "nominal")}
    assert st["IFOTSMC printed"].real is None and not st["IFOTSMC printed"].holds_accuracy
    assert st["CTC"].holds_accuracy and not st["CTC"].holds_smoothness


def test_every_level_is_in_the_table_and_recurring_levels_run_once():
    lv = rr.levels()
    factors = rr.factors()
    assert list(factors) == ["rate", "encoder", "estimator", "Levant's L", "torque limit"]
    assert factors["torque limit"][-1] == "1.5 N m"  # below the 2 N m disturbance
    assert factors["encoder"] == ["2^12", "2^14", "2^16", "2^18", "2^20", "exact"]
    assert rr.run_count() < len(rr.SCENARIOS) * len(rr.CONTROLLERS) * len(lv)


def test_the_matrix_runs_in_the_virtual_machine_with_the_compiled_bits(functions):
    """The matrix runs in the VM (a C build of each structure costs more than its runs), so
    its cells must be those of the compiled rollout: every loop kind it builds, bit for bit."""
    from dataclasses import replace

    from fivebar_smc.toolbox.sim.experiment import run_experiment
    from fivebar_smc.toolbox.sim.integration import Integration
    from fivebar_smc.toolbox.sim.scenario import BUILTIN

    assert rr.INTEGRATION.backend == "vm"
    kinds = {"1000 Hz", "500 Hz", "levant", "filtered", "2^12", "1.5 N m"}
    chosen = [hw for _, level, hw in rr.levels() if level in kinds]
    assert len(chosen) == len(kinds)
    base = replace(BUILTIN["paper"], duration_s=0.5)
    for hw in chosen:
        runs = [run_experiment("sta", replace(base, **hw), integration=i, on_divergence="return")
                for i in (rr.INTEGRATION, Integration(backend="compiled"))]  # fmt: skip
        vm, compiled = runs
        assert vm.provenance["integration"]["backend"] == "vm"
        np.testing.assert_array_equal(vm.theta, compiled.theta)
        np.testing.assert_array_equal(vm.u, compiled.u)
        np.testing.assert_array_equal(vm.dtheta, compiled.dtheta)


def test_a_group_is_cached_by_its_inputs(monkeypatch, tmp_path):
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    cells, built = rr.cached_group("nominal", "CTC", 0.5)
    assert built and cells == rr.run_group("nominal", "CTC", 0.5)
    again, built = rr.cached_group("nominal", "CTC", 0.5)
    assert not built and again == cells
    assert rr.cached_group("nominal", "CTC", 0.6)[1]  # another horizon: computed
    monkeypatch.setattr(rr, "AFTER_S", 0.25)  # another window: computed, and measured in it
    moved, built = rr.cached_group("nominal", "CTC", 0.5)
    assert built and moved != cells


@pytest.mark.slow
def test_a_group_measures_each_level(functions):
    cells = rr.run_group("nominal", "CTC", 2.0)
    assert set(cells) == {(f, lv) for f, lv, _ in rr.levels()}
    base = cells[("rate", "1000 Hz")]
    assert cells[("torque limit", "none")] == base  # the same run
    coarse, fine = cells[("encoder", "2^12")], cells[("encoder", "2^20")]
    assert coarse.tv_per_s > 10 * fine.tv_per_s  # quantisation through differences chatters
    assert cells[("torque limit", "1.5 N m")].saturated_fraction is not None
    assert base.saturated_fraction is None


@pytest.mark.slow
def test_workers_give_what_one_process_gives(monkeypatch, tmp_path):
    # Two worker processes against this process, on a short horizon and two groups.
    monkeypatch.setattr(rr, "SCENARIOS", ("nominal",))
    monkeypatch.setattr(rr, "CONTROLLERS", [("CTC", "ctc", None), ("STA", "sta", None)])
    calls = []
    # Each in a cache of its own, so that both compute; the workers' (fresh interpreters)
    # look the patched groups' labels up.
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "here"))
    here = rr.run_matrix(1.5, workers=1)
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "there"))
    there = rr.run_matrix(1.5, workers=2, progress=lambda k, n, w: calls.append((k, n, w)))
    assert [k for k, _, _ in calls] == [1, 2]
    assert here.recomputed == there.recomputed == 2
    assert all(w.endswith("(run anew)") for _, _, w in calls)
    assert here.cells == there.cells and len(here.cells) == len(rr.levels()) * 2
    assert np.isfinite(here.cells[("nominal", "CTC", "rate", "1000 Hz")].max_error_rad)
    # Again on the workers' cache: every group read back, the same cells.
    calls.clear()
    again = rr.run_matrix(1.5, workers=2, progress=lambda k, n, w: calls.append((k, n, w)))
    assert again.recomputed == 0 and again.cells == there.cells
    assert all(w.endswith("(from the cache)") for _, _, w in calls)


@pytest.mark.slow
def test_a_failing_worker_is_an_error_naming_its_reason(monkeypatch):
    monkeypatch.setattr(rr, "SCENARIOS", ("nominal",))
    monkeypatch.setattr(rr, "CONTROLLERS", [("no such law", "pid", None), ("CTC", "ctc", None)])
    with pytest.raises(
        ComputationError, match=r"a worker failed: .*no controller labelled 'no such law'"
    ):
        rr.run_matrix(1.5, workers=2)
