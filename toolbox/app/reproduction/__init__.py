"""``fivebar-smc report``: the paper reproduction, ``reports/reproduction.md`` (the main job).

It runs the paper's experiment for every controller on every built-in scenario,
analyses each run, and writes the report with its figures. Every verdict in the
claims table is computed from the measured figures with the thresholds of
:mod:`.claims`; nothing is tuned to look like the paper.

One concept per module: :mod:`.runs` runs the experiments (and the studies beside them,
in background workers) and collects their data; :mod:`.claims` judges the paper's claims
and gathers the evidence; :mod:`.render` writes the Markdown from both; :mod:`.build`
puts them in order, draws the figures and publishes the report atomically.
"""

from __future__ import annotations

from .build import build_report
from .claims import Claim, evaluate_claims
from .runs import RUNS, SCENARIOS, run_all

__all__ = ["RUNS", "SCENARIOS", "Claim", "build_report", "evaluate_claims", "run_all"]
