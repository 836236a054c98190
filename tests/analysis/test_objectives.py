"""Tuning objectives and budgets over batches of runs (against per-run definitions)."""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.analysis import total_variation
from fivebar_smc.analysis.objectives import after_transient, feasible, tuning_figures
from fivebar_smc.analysis.signals import SignalError


def _runs(rng, runs=5, k=201, n=2):
    t = np.linspace(0.0, 2.0, k)
    return t, rng.normal(size=(runs, k, n)), rng.normal(size=(runs, k, n))


def test_batch_figures_equal_per_run_definitions(rng):
    t, e, u = _runs(rng)
    valid = np.array([True, True, False, True, True])
    for objective in ("max", "rms"):
        f = tuning_figures(t, e, u, valid=valid, transient_s=0.5, objective=objective)
        w = t >= 0.5
        for j in range(len(e)):
            if not valid[j]:
                assert all(np.isnan(f[k][j]) for k in f)
                continue
            ej = e[j][w]
            want = np.abs(ej).max() if objective == "max" else np.sqrt(np.mean(ej**2))
            assert f["objective"][j] == pytest.approx(want, rel=1e-14)
            assert f["surrogate"][j] == pytest.approx((ej**2).sum() * (t[1] - t[0]), rel=1e-13)
            assert f["peak_abs_u_Nm"][j] == np.abs(u[j]).max()
            tv = total_variation(u[j]).max() / (t[-1] - t[0])
            assert f["max_tv_per_s"][j] == pytest.approx(tv, rel=1e-13)


def test_feasibility_is_each_budget_and_never_a_diverged_run(rng):
    t, e, u = _runs(rng, runs=3)
    f = tuning_figures(t, e, u, valid=np.array([True, True, False]), transient_s=0.0)
    assert feasible(f).tolist() == [True, True, False]
    peak = f["peak_abs_u_Nm"]
    limit = float(np.nanmin(peak))
    assert feasible(f, torque_limit_Nm=limit).tolist() == [bool(peak[0] <= limit),
                                                          bool(peak[1] <= limit), False]  # fmt: skip
    assert not feasible(f, tv_limit_Nm_s=1e-9).any()


def test_a_window_past_the_end_and_an_unknown_objective_are_refused(rng):
    t, e, u = _runs(rng)
    with pytest.raises(SignalError, match="no sample after it"):
        after_transient(t, 5.0)
    with pytest.raises(SignalError, match="allowed 'max', 'rms'"):
        tuning_figures(t, e, u, valid=np.ones(5, bool), transient_s=0.0, objective="mean")
    assert after_transient(t, 2.0) == slice(200, 201)
