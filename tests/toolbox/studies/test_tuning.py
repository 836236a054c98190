"""Tuning gains (``fivebar-smc tune``, DESIGN §14): budgets, seeds, and re-running the result."""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import replace

import numpy as np
import pytest
from cli_runs import run

from fivebar_smc.analysis import load_saved
from fivebar_smc.toolbox.codegen.lanes import batch_arithmetic
from fivebar_smc.toolbox.codegen.rollout import SCALAR_ARITHMETIC
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.controllers.gains import GainRange, with_gains
from fivebar_smc.toolbox.errors import InputError, TheoryWarning
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.scenario import load_scenario
from fivebar_smc.toolbox.studies.tuning import (
    DIVERGED,
    INFEASIBLE,
    TuningProblem,
    TuningSettings,
    evaluate_gains,
    rerun_figures,
    tune,
)

SHORT = replace(load_scenario("nominal"), duration_s=1.5)
SETTINGS = TuningSettings(torque_limit_Nm=5.0, tv_limit_Nm_s=40.0)


@pytest.fixture(scope="module")
def ctc_tuned():
    return tune(make_controller("ctc"), SHORT, settings=SETTINGS, budget=81, seed=4)


def test_tuning_keeps_to_its_budget_and_beats_or_keeps_the_baseline(ctc_tuned):
    r = ctc_tuned
    assert r.evaluations <= 81 and r.evaluations == 1 + 20 * r.generations
    assert r.best is not None and r.best["feasible"]
    assert r.best["objective"] <= r.baseline["objective"]  # the baseline is the first member
    assert r.best["peak_abs_u_Nm"] <= 5.0 and r.best["max_tv_per_s"] <= 40.0
    for g in r.space:
        assert g.low <= r.best_params[g.field] <= g.high


def test_the_same_seed_gives_the_same_result(ctc_tuned):
    again = tune(make_controller("ctc"), SHORT, settings=SETTINGS, budget=81, seed=4)
    assert again.best_params == ctc_tuned.best_params and again.best == ctc_tuned.best


def test_the_tuned_figures_are_those_of_a_plain_run_with_those_gains(ctc_tuned):
    """The batched (SIMD) loop with runtime gains measures what run_experiment's scalar loop
    with the gains as constants gives, to rounding."""
    for params, fig in ((ctc_tuned.best_params, ctc_tuned.best),
                        (ctc_tuned.baseline_params, ctc_tuned.baseline)):  # fmt: skip
        r = run_experiment(with_gains(make_controller("ctc"), params), SHORT)
        again = rerun_figures(r, SETTINGS)
        for key in ("objective", "surrogate", "peak_abs_u_Nm", "max_tv_per_s"):
            assert again[key] == pytest.approx(fig[key], rel=1e-9), key
        assert again["feasible"] == fig["feasible"]


def test_a_tuning_records_the_arithmetic_its_runs_took(ctc_tuned, monkeypatch):
    """The lanes and the scalar path round apart and a search amplifies it, so a result names
    its arithmetic; on the scalar path its figures are a plain run's to the bit."""
    assert ctc_tuned.provenance["arithmetic"] == batch_arithmetic()
    monkeypatch.setenv("FIVEBAR_SMC_LANES", "off")
    scalar = tune(make_controller("ctc"), SHORT, settings=SETTINGS, budget=41, seed=4)
    assert scalar.provenance["arithmetic"] == SCALAR_ARITHMETIC
    r = run_experiment(with_gains(make_controller("ctc"), scalar.best_params), SHORT)
    again = rerun_figures(r, SETTINGS)
    for key in ("objective", "surrogate", "peak_abs_u_Nm", "max_tv_per_s"):
        assert again[key] == scalar.best[key], key


def test_tuned_gains_rerun_through_simulate_set_give_the_same_objective(capsys, tmp_path):
    code, out, err = run(capsys, "tune", "--controller", "sta", "--scenario", "nominal",
                         "--duration", "1.5", "--budget", "61", "--torque-limit", "5",
                         "--seed", "2", "--json", "--quiet")  # fmt: skip
    assert code == 0 and err == ""
    d = json.loads(out)
    assert set(d) >= {"controller", "scenario", "objective", "best", "baseline", "evaluations",
                      "wall_s"}  # fmt: skip
    assert d["controller"] == "sta" and d["objective"] == "max" and d["evaluations"] <= 61
    sets = [x for k, v in d["best"]["params"].items() for x in ("--set", f"{k}={v!r}")]
    code, _, _ = run(capsys, "simulate", "--controller", "sta", "--scenario", "nominal",
                     "--duration", "1.5", *sets, "--out", str(tmp_path / "run"), "--quiet")  # fmt: skip
    assert code == 0
    saved = load_saved(tmp_path / "run" / "result.npz")
    again = rerun_figures(saved, TuningSettings(torque_limit_Nm=5.0))
    assert again["objective"] == pytest.approx(d["best"]["objective"], rel=1e-9)
    assert again["peak_abs_u_Nm"] == pytest.approx(d["best"]["peak_abs_u_Nm"], rel=1e-9)


def test_diverged_and_infeasible_runs_rank_below_every_feasible_one():
    problem = TuningProblem(make_controller("ctc"), SHORT, (GainRange("Kp", 10.0, 1e4),),
                            TuningSettings(torque_limit_Nm=2.0))  # fmt: skip
    rows = evaluate_gains(problem, np.array([[900.0], [1e4]]))
    values = problem.penalised(
        [
            *rows,
            {
                "objective": float("nan"),
                "feasible": False,
                "peak_abs_u_Nm": float("nan"),
                "max_tv_per_s": float("nan"),
                "surrogate": float("nan"),
            },
        ]
    )
    assert rows[0]["feasible"] and not rows[1]["feasible"]  # 1e4 needs more than 2 N m
    assert values[0] == rows[0]["objective"] < 1.0
    assert INFEASIBLE < values[1] < DIVERGED and values[2] == DIVERGED


def test_a_baseline_outside_the_space_searched_is_compared_but_never_returned(capsys):
    # ctc's Kp of 900 lies outside [20, 40]: the tuned gains are the best of [20, 40] even
    # where 900 does better, and the printout says so.
    space = (GainRange("Kp", 20.0, 40.0),)
    r = tune(make_controller("ctc"), SHORT, space=space, budget=21, population=10)
    assert r.baseline_params["Kp"] == 900.0 and 20.0 <= r.best_params["Kp"] <= 40.0
    assert r.baseline["objective"] < r.best["objective"]
    code, out, _ = run(capsys, "tune", "--controller", "ctc", "--scenario", "nominal", "--gain",
                       "Kp=20:40", "--budget", "21", "--population", "10", "--quiet")  # fmt: skip
    assert code == 0
    assert "the baseline, outside the bounds, beats every tuned candidate" in out
    # Where every candidate diverges and there are no budgets, the line says just that.
    code, out, _ = run(capsys, "tune", "--controller", "ctc", "--gain", "Kp=1:2", "--budget",
                       "21", "--population", "10", "--quiet")  # fmt: skip
    assert code == 0
    assert "tuned     no feasible candidate: each diverged (there are no budgets)" in out


def test_a_law_outside_the_budget_is_no_best():
    r = tune(make_controller("ctc"), SHORT, space=(GainRange("Kp", 5e3, 1e4),),
             settings=TuningSettings(torque_limit_Nm=0.5), budget=11, population=10)  # fmt: skip
    assert r.best is None and r.best_params is None
    assert r.to_json()["best"] is None


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"budget": 20}, r"budget=20: needs a whole number >= 21"),
        ({"budget": 2.5}, r"budget=2.5"),
        ({"seed": -1}, r"seed=-1"),
        ({"population": 0}, r"population=0"),
        ({"population": 1, "budget": 5}, r"budget=5: needs a whole number >= 6"),
        ({"space": ()}, "search space is empty"),
        ({"space": (GainRange("Kp", 1, 2), GainRange("Kp", 1, 3))}, "appears twice"),
        ({"space": (GainRange("Kq", 1, 2),)}, "'Kq' is not a numeric gain"),
        ({"space": (GainRange("Kp", -1, 2, "linear"),)}, "bound -1 is not allowed"),
        ({"settings": TuningSettings(transient_s=2.0)}, "must be below the horizon"),
    ],
)
def test_bad_tuning_input_is_refused_before_any_build(kwargs, message, monkeypatch):
    import fivebar_smc.toolbox.studies.tuning as tuning

    monkeypatch.setattr(tuning, "evaluate_gains", lambda *a, **k: pytest.fail("built"))
    with pytest.raises(InputError, match=message):
        tune(make_controller("ctc"), SHORT, **kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"objective": "median"}, "allowed 'max', 'rms'"),
        ({"transient_s": -1.0}, "transient_s=-1.0"),
        ({"torque_limit_Nm": 0.0}, "torque_limit_Nm=0.0"),
        ({"tv_limit_Nm_s": float("nan")}, "tv_limit_Nm_s=nan"),
    ],
)
def test_bad_settings_are_refused_naming_the_value(kwargs, message):
    with pytest.raises(InputError, match=message):
        TuningSettings(**kwargs)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--gain", "Kq=1:2"], "'Kq' is not a numeric gain"),
        (["--gain", "Kp=5"], "needs FIELD=LOW:HIGH"),
        (["--gain", "Kp=a:b"], "LOW and HIGH must be finite numbers"),
        (["--gain", "Kp=2:1"], "need finite low < high"),
        (["--budget", "5"], "budget=5: needs a whole number >= 21"),
        (["--transient", "20"], "must be below the horizon"),
        (["--torque-limit", "-1"], "needs a finite number > 0"),
        (["--objective", "mean"], "invalid choice"),
    ],
)
def test_tune_cli_refuses_bad_input_in_one_line_with_exit_2(capsys, argv, message):
    code, out, err = run(capsys, "tune", "--controller", "ctc", *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err


def test_tune_cli_prints_the_table_the_budget_figures_and_the_rerun_line(capsys, tmp_path):
    code, out, _ = run(capsys, "tune", "--controller", "ctc", "--scenario", "nominal",
                       "--duration", "1.5", "--budget", "41", "--quiet", "--out", str(tmp_path / "t"))  # fmt: skip
    assert code == 0
    assert "simulations in" in out and "sims/s" in out
    assert "re-run: fivebar-smc simulate --controller ctc --scenario nominal --duration 1.5" in out
    saved = json.loads((tmp_path / "t" / "tuning.json").read_text())
    assert saved["provenance"]["tuning"]["budget"] == 41
    assert saved["provenance"]["scenario"]["duration_s"] == 1.5


@pytest.mark.dask
@pytest.mark.slow
def test_tuning_on_a_dask_cluster_gives_the_same_result(ctc_tuned):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:  # fmt: skip
        remote = tune(make_controller("ctc"), SHORT, settings=SETTINGS, budget=81, seed=4,
                      scheduler=cluster.scheduler_address)  # fmt: skip
    assert remote.best_params == ctc_tuned.best_params and remote.best == ctc_tuned.best


def test_a_sampled_data_scenario_tunes_its_sampled_loop():
    """The tuner runs the loop the scenario describes, hardware included."""
    from fivebar_smc.toolbox.sim.hardware import Sampling, Sensors

    sc = replace(SHORT, sampling=Sampling(control_rate_hz=500.0),
                 sensors=Sensors(encoder_counts_per_rev=2**16, estimator="difference"))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        r = tune(make_controller("ctc"), sc, budget=21)
        plain = run_experiment(with_gains(make_controller("ctc"), r.baseline_params), sc)
    assert rerun_figures(plain, TuningSettings())["objective"] == pytest.approx(
        r.baseline["objective"], rel=1e-9
    )


def test_a_small_population_is_scipy_s_minimum_of_five_and_counted_as_run():
    r = tune(make_controller("ctc"), SHORT, budget=16, population=1)
    assert r.generations == 3 and r.evaluations == 1 + 5 * 3


def test_tuning_runs_on_a_described_mechanism_and_its_figures_are_plain_runs(tmp_path):
    # A 2R arm with gravity: the tuned law's figures are those of run_experiment with its
    # gains (rerun_figures), so the tuner measured the mechanism it names.
    from fivebar_smc.toolbox.sim.scenario import scenario_from_toml

    path = tmp_path / "arm.toml"
    path.write_text('base = "nominal"\nmechanism = "two-link-arm"\nduration_s = 2.0\n'
                    '[trajectory]\nkind = "figure-eight"\ncentre_m = [0.35, -0.2]\n'
                    'size_m = [0.08, 0.05]\nperiod_s = 4.0\n')  # fmt: skip
    sc = scenario_from_toml(path)
    r = tune(make_controller("smc"), sc, settings=SETTINGS, budget=41, seed=1)
    assert r.best is not None and r.best["objective"] <= r.baseline["objective"]
    plain = run_experiment(with_gains(make_controller("smc"), r.best_params), sc)
    again = rerun_figures(plain, SETTINGS)
    assert again["objective"] == pytest.approx(r.best["objective"], rel=1e-9)


def test_a_budget_for_the_initial_population_only_says_so_before_the_runs(capsys):
    # The trial's case: 3 gains (sta's) at population 10 are 30 runs a generation, so a
    # budget of 60 buys the baseline and the initial population: a random search, said on
    # stderr; 61 buys a generation of evolution and says nothing.
    def tune_sta(budget):
        return run(capsys, "tune", "--controller", "sta", "--scenario", "paper", "--duration",
                   "0.2", "--transient", "0.1", "--budget", str(budget), "--quiet", "--json")  # fmt: skip

    with pytest.warns(UserWarning) as seen:  # the CLI shows it as one stderr line
        code, out, err = tune_sta(60)
    assert code == 0, err
    assert json.loads(out)["generations"] == 1
    (message,) = [str(w.message) for w in seen if "pays for" in str(w.message)]
    assert message.startswith("budget=60 pays for the baseline and the initial population "
                              "only (30 runs: 10 per tuned gain, 3 gain(s))")  # fmt: skip
    assert message.endswith("needs budget >= 61 (or a smaller population)")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        code, out, err = tune_sta(61)
    assert code == 0 and json.loads(out)["generations"] == 2


@pytest.mark.slow
def test_a_search_that_converges_early_reports_the_generations_it_ran(capsys):
    # The trial's case: a budget of 20000 planned 499 generations of smc's two-gain search
    # (40 runs each); SciPy stopped when the population's objectives were all equal, and
    # the result said 499 where fewer had run.
    code, out, err = run(capsys, "tune", "--controller", "smc", "--duration", "1.5",
                         "--budget", "20000", "--quiet")  # fmt: skip
    assert code == 0, err
    head = out.splitlines()[0]
    evaluations, generations = (
        int(x) for x in re.findall(r"(\d+) (?:simulations|generations)", head)
    )
    assert evaluations == 1 + 40 * generations and generations < 499
    assert f"converged after {generations} of the 499 generations" in out.splitlines()[1]
