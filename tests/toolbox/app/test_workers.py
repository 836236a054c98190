"""The report's worker interpreters: the job they read and the priority they take."""

from __future__ import annotations

import io
import json

from fivebar_smc.toolbox.app import long_horizons, workers


def test_a_worker_takes_the_niceness_its_job_names_and_the_default_otherwise(monkeypatch):
    taken = []
    monkeypatch.setattr(workers.os, "nice", taken.append)
    for job in ({"groups": [1], "niceness": 0}, {"groups": [2]}):
        monkeypatch.setattr(workers.sys, "stdin", io.StringIO(json.dumps(job)))
        assert workers.read_job()["groups"] == job["groups"]
    assert taken == [0, workers.WORKER_NICENESS]


def test_the_long_horizons_worker_runs_at_the_caller_s_priority(monkeypatch):
    """Its rows, in sequence, are a critical path of the report: it does not yield."""
    seen = {}

    def fake_run_in_workers(module, groups, job, collect, n, *, niceness):
        seen.update(module=module, niceness=niceness, n=n)
        for g in groups:
            collect({"group": g, "row": {}, "built": False})

    monkeypatch.setattr(workers, "run_in_workers", fake_run_in_workers)
    long_horizons.run_section(1.0, workers=1)
    assert seen == {"module": long_horizons.__name__, "niceness": 0, "n": 1}


def test_groups_are_dealt_round_robin_unless_they_run_together():
    groups = list(range(7))
    assert workers.dealt(groups, 2) == [groups[0::2], groups[1::2]]
    assert workers.dealt(groups, 3) == [groups[0::3], groups[1::3], groups[2::3]]
    # Keyed by k // 2: each pair in one share, in order, the pairs to the shortest share.
    assert workers.dealt(groups, 2, together=lambda k: k // 2) == [[0, 1, 4, 5], [2, 3, 6]]
    # Fewer keys than workers: the others get nothing to run.
    assert workers.dealt(groups, 3, together=lambda k: k % 2) == [[0, 2, 4, 6], [1, 3, 5], []]


def test_the_real_robot_matrix_runs_a_law_s_scenarios_in_one_worker(monkeypatch):
    from fivebar_smc.toolbox.app import hardware_matrix

    shares = []

    def fake_run_in_workers(module, groups, job, collect, n, *, together):
        shares.extend(workers.dealt(groups, n, together))

    monkeypatch.setattr(hardware_matrix, "run_in_workers", fake_run_in_workers)
    hardware_matrix.run_matrix(workers=2)
    assert sum(len(s) for s in shares) == len(hardware_matrix.SCENARIOS) * len(
        hardware_matrix.CONTROLLERS
    )
    for label, _, _ in hardware_matrix.CONTROLLERS:
        holding = [k for k, s in enumerate(shares) if any(g[1] == label for g in s)]
        assert len(holding) == 1, label
