"""The layout's measure (``bench layout``): files entered and re-entries, on calls whose
answer is known."""

from __future__ import annotations

import numpy as np

from fivebar_smc.analysis.chatter import total_variation
from fivebar_smc.analysis.reaching import band_threshold
from fivebar_smc.analysis.signals import nyquist_hz
from fivebar_smc.toolbox.app.call_trace import bench_layout, traced_files
from fivebar_smc.toolbox.app.cli import main

T = np.arange(100) * 1e-3
U = np.sin(T)[:, None]


def test_an_alternation_counts_once():
    def calls():
        for _ in range(5):  # signals, chatter, signals, chatter, ...
            nyquist_hz(T)
            total_variation(U)

    steps, reentries = traced_files(calls)
    assert steps == ["analysis/signals.py", "analysis/chatter.py", "analysis/signals.py"]
    assert reentries == 1


def test_a_return_to_a_file_left_is_a_re_entry_and_the_caller_is_not_counted():
    steps, reentries = traced_files(lambda: (nyquist_hz(T), band_threshold(2)))
    assert steps == ["analysis/signals.py", "analysis/reaching.py"] and reentries == 0
    steps, reentries = traced_files(lambda: (nyquist_hz(T), band_threshold(2), nyquist_hz(T)))
    assert steps == ["analysis/signals.py", "analysis/reaching.py", "analysis/signals.py"]
    assert reentries == 1


def test_the_bench_line_traces_the_whole_command():
    figures = bench_layout(main)
    assert figures["files"] == len(set(figures["steps"])) > 10
    assert "toolbox/codegen/rollout.py" in figures["steps"]  # the rollout ran
    assert figures["steps"][0] == "toolbox/app/cli/__init__.py"
    assert "target <= 22" in figures["lines"][1]
