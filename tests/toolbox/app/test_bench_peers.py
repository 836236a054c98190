"""The peers' bench: a port is timed only when it reproduces our run, and every ratio is
printed with both of its figures and the issue's target (no timing is asserted)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from fivebar_smc.toolbox.app import bench
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.sim.scenario import BUILTIN

NX = 24


@dataclass
class _Port:
    """A stand-in port: returns ``final`` plus ``error`` (rad) on the angles."""

    final: np.ndarray
    error: float = 0.0
    batch_error: float = 0.0
    compile_s: dict = field(default_factory=dict)

    def simulate(self, x0, refs, dt):
        self.compile_s.setdefault("simulate", 0.1)
        return self.final + np.r_[self.error, self.error, np.zeros(NX - 2)]

    def simulate_batch(self, x0s, plants, models, refs, dt):
        self.compile_s.setdefault("simulate_batch", 0.2)
        return np.tile(self.final, (x0s.shape[0], 1)) + self.batch_error


def _row(error=0.0, batch_error=0.0, batch=6):
    final = np.linspace(0.1, 1.0, NX)
    single = {"x0": np.zeros(NX), "refs": np.zeros((3, 3, 6)), "final": final[:4]}
    ours = {"x0s": np.zeros((NX, batch)), "ps": np.zeros((40, batch)), "finals": [final] * batch}
    port = _Port(final, error, batch_error)
    return bench._time_peer(lambda sc, params: port, BUILTIN["paper"],
                            make_controller("ifotsmc"), single, ours, 3, batch)  # fmt: skip


def test_a_port_that_agrees_is_timed():
    row = _row(error=5e-13)
    assert row["agreement_rad"] == pytest.approx(5e-13)
    assert "skipped" not in row and row["batch_runs_per_s"] > 0 and row["single"]["min_s"] > 0


@pytest.mark.parametrize(
    "error, batch_error, what", [(3e-12, 0.0, "one run"), (0.0, 2e-9, "its batch")]
)
def test_a_port_that_disagrees_is_not_timed_and_says_by_how_much(error, batch_error, what):
    row = _row(error, batch_error)
    assert row["skipped"].startswith(what) and "not timed" in row["skipped"]
    assert f"{max(error, batch_error):.3g} rad" in row["skipped"]
    assert "batch_runs_per_s" not in row


def _figures():
    ours = {"single": {"min_s": 0.0065, "median_s": 0.0070}, "rollout": {"min_s": 0.0062, "median_s": 0.0063},
            "outside_rollout_ms": 0.7, "batch_scalar_runs_per_s": 300.0, "batch_lanes_runs_per_s": 1500.0, "lanes": "avx2",
            "lanes_vs_scalar_rad": 1e-13}  # fmt: skip
    peer = {"agreement_rad": 2e-14, "batch_agreement_rad": 3e-14, "compile_s": {"simulate": 1.0}}
    peers = {
        "numba": {
            **peer,
            "single": {"min_s": 0.0084, "median_s": 0.0086},
            "batch_runs_per_s": 206.0,
        },
        "jax": {**peer, "single": {"min_s": 0.05, "median_s": 0.06}, "batch_runs_per_s": 295.0},
    }
    return ours, peers


def test_ratios_come_from_both_figures():
    ours, peers = _figures()
    r = bench._peer_ratios(ours, peers)
    assert r["single_vs_numba"] == pytest.approx(0.0086 / 0.0070)
    assert r["best_batch_peer"] == "jax"
    assert r["batch_vs_best_peer"] == pytest.approx(1500.0 / 295.0)
    assert r["per_peer"]["numba"]["batch"] == pytest.approx(1500.0 / 206.0)
    assert r["outside_rollout_ms"] == pytest.approx(0.7)


def test_lines_print_each_ratio_with_both_figures_and_the_targets():
    ours, peers = _figures()
    text = "\n".join(bench._peers_lines(ours, peers, bench._peer_ratios(ours, peers), 1000, 7))
    assert "ours 7.00 ms against its 8.60 ms (medians), x1.23" in text
    assert "ours 1500.0 against its 295.0 runs/s, x5.08" in text
    assert "outside it 0.70 ms, the median of 41 warm runs, target <= 0.3 ms" in text
    assert "one run against numba x1.23 (target >= x1.4)" in text
    assert "batch against the best peer (jax) x5.08 (target >= x5)" in text


def test_lines_say_what_was_not_timed():
    ours, _ = _figures()
    peers = {"numba": {"skipped": "numba is not installed (pip install '.[bench]')"},
             "jax": {"skipped": "one run disagrees with ours by 3e-12 rad (allowed 1e-12): not timed"}}  # fmt: skip
    text = "\n".join(bench._peers_lines(ours, peers, bench._peer_ratios(ours, peers), 1000, 7))
    assert (
        "numba: skipped: numba is not installed" in text
        and "jax: skipped: one run disagrees" in text
    )
    assert "one run against numba (not timed)" in text and "(none timed)" in text


def test_runs_timed_in_turn_alternate_and_give_the_median_of_the_pairs_ratios(monkeypatch):
    # On a fake clock our call takes 1 s and the peer's 3 s: the ratio is 3 whatever the
    # order, and the order alternates (ours first, then the peer first).
    calls, now = [], [0.0]

    def call(who, seconds):
        def run():
            calls.append(who)
            now[0] += seconds

        return run

    monkeypatch.setattr(bench.time, "perf_counter", lambda: now[0])
    out = bench._in_turn(call("o", 1.0), call("t", 3.0), 4)
    assert calls == ["o", "t", "t", "o", "o", "t", "t", "o"]
    assert out["ratio"] == pytest.approx(3.0)
    assert out["ours"]["median_s"] == pytest.approx(1.0)
    assert out["theirs"]["median_s"] == pytest.approx(3.0)


def test_a_paired_ratio_is_the_one_printed_and_judged():
    ours, peers = _figures()
    # The pairs' median ratio differs from the ratio of the medians: the pairs' one is used.
    peers["numba"]["paired"] = {"ours": {"min_s": 0.0068, "median_s": 0.0071},
                                "theirs": {"min_s": 0.0099, "median_s": 0.0101}, "ratio": 1.45}  # fmt: skip
    r = bench._peer_ratios(ours, peers)
    assert r["single_vs_numba"] == pytest.approx(1.45)
    text = "\n".join(bench._peers_lines(ours, peers, r, 1000, 7))
    assert ("ours 7.10 ms against its 10.10 ms (medians of 7 runs each, timed in turn), x1.45 "
            "(the median of the pairs' ratios)") in text  # fmt: skip
    assert "one run against numba x1.45 (target >= x1.4)" in text


def test_a_timed_port_is_timed_in_turn_with_our_run():
    final = np.linspace(0.1, 1.0, NX)
    single = {"x0": np.zeros(NX), "refs": np.zeros((3, 3, 6)), "final": final[:4]}
    ours = {"x0s": np.zeros((NX, 6)), "ps": np.zeros((40, 6)), "finals": [final] * 6}
    ran = []
    row = bench._time_peer(lambda sc, params: _Port(final), BUILTIN["paper"],
                           make_controller("ifotsmc"), single, ours, 3, 6,
                           our_run=lambda: ran.append(1))  # fmt: skip
    assert len(ran) == 3 and row["paired"]["ratio"] > 0


def test_a_peers_batch_is_timed_in_turn_with_ours_and_its_paired_ratio_is_the_one_judged():
    final = np.linspace(0.1, 1.0, NX)
    single = {"x0": np.zeros(NX), "refs": np.zeros((3, 3, 6)), "final": final[:4]}
    ran = []
    ours = {"x0s": np.zeros((NX, 6)), "ps": np.zeros((40, 6)), "finals": [final] * 6,
            "run": lambda: ran.append(1)}  # fmt: skip
    row = bench._time_peer(lambda sc, params: _Port(final), BUILTIN["paper"],
                           make_controller("ifotsmc"), single, ours, 3, 6)  # fmt: skip
    assert len(ran) == bench.BATCH_PAIRS and row["batch_paired"]["ratio"] > 0
    assert row["batch_runs_per_s"] > 0 and row["batch_agreement_rad"] == 0.0
    figures, peers = _figures()
    peers["numba"]["batch_paired"] = {"ours": {"min_s": 0.6, "median_s": 0.7},
                                      "theirs": {"min_s": 4.0, "median_s": 4.9}, "ratio": 7.2,
                                      "batches": 3, "ours_runs_per_s": 1428.6}  # fmt: skip
    peers["numba"]["batch_runs_per_s"] = 1000 / 4.9
    peers["jax"]["batch_runs_per_s"] = 150.0
    r = bench._peer_ratios(figures, peers)
    assert r["best_batch_peer"] == "numba" and r["batch_vs_best_peer"] == pytest.approx(7.2)
    text = "\n".join(bench._peers_lines(figures, peers, r, 1000, 7))
    assert ("ours 1428.6 against its 204.1 runs/s (medians of 3 batches each, timed in turn), "
            "x7.20 (the median of the pairs' ratios)") in text  # fmt: skip
    assert "batch against the best peer (numba) x7.20 (target >= x5)" in text
