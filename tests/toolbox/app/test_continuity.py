"""The report's continuity test (the step-halving runs): its runs and its cache."""

from __future__ import annotations

from fivebar_smc.toolbox.app.reproduction import runs
from fivebar_smc.toolbox.sim.integration import Integration


def test_the_ratios_in_the_virtual_machine_are_the_compiled_ones_and_are_cached(
    functions, monkeypatch, tmp_path
):
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    assert runs.CONTINUITY_RUN.backend == "vm"
    calls = []
    real = runs.run_experiment
    monkeypatch.setattr(runs, "run_experiment", lambda *a, **k: calls.append(k) or real(*a, **k))
    vm = runs.continuity_ratios(0.6)
    assert len(calls) == 6 and {c["integration"].backend for c in calls} == {"vm"}
    assert sorted(vm) == sorted(label for label, _, _ in runs.RUNS[1:4])
    assert runs.continuity_ratios(0.6) == vm and len(calls) == 6  # read back, nothing run
    monkeypatch.setattr(runs, "CONTINUITY_RUN", Integration(backend="compiled"))
    assert runs.continuity_ratios(0.6) == vm  # another backend: run again, the same bits
    assert len(calls) == 12
    runs.continuity_ratios(0.5)
    assert len(calls) == 18  # another horizon: run again
