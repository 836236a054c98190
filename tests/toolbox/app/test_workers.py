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
