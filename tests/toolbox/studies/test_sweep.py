"""Monte-Carlo sweeps: seeded sampling, TOML ranges, bounded outputs, Dask equals local."""

from __future__ import annotations

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from fivebar_smc.toolbox.app.cli import main
from fivebar_smc.toolbox.app.sweep_output import write_sweep
from fivebar_smc.toolbox.codegen.lanes import batch_arithmetic
from fivebar_smc.toolbox.codegen.rollout import SCALAR_ARITHMETIC
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.hardware import Actuator, Sampling, Sensors
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN, ENVIRONMENT_RANGES, scenario_from_toml
from fivebar_smc.toolbox.studies.sweep import METRICS, run_sweep, sample_scenarios, sweep_ranges

SHORT = replace(BUILTIN["paper"], duration_s=3.5, uncertainty=(("m11", 0.6, 1.0), ("coulomb_Nm", 0.0, 0.3),
                                                                ("disturbance_Nm", 0.0, 2.0), ("onset_s", 2.5, 3.0)))  # fmt: skip


def test_sampling_is_seeded_and_inside_the_ranges():
    a, va, names = sample_scenarios(SHORT, 50, seed=7)
    _, vb, _ = sample_scenarios(SHORT, 50, seed=7)
    _, vc, _ = sample_scenarios(SHORT, 50, seed=8)
    assert np.array_equal(va, vb) and not np.array_equal(va, vc)
    assert names == ["m11", "coulomb_Nm", "disturbance_Nm", "onset_s"]
    assert all(0.6 <= s.plant.m11 <= 1.0 and 0.0 <= s.friction.coulomb_Nm <= 0.3 for s in a)
    assert all(s.disturbance.torque_Nm[0] == s.disturbance.torque_Nm[1] for s in a)
    assert [s.plant.m11 for s in a] == list(va[:, 0])


@pytest.mark.parametrize(
    ("base", "duration", "drawn"),
    [("paper", 10.0, {"coulomb_Nm", "viscous_Nms", "disturbance_Nm", "onset_s"}),
     ("paper", 3.0, {"coulomb_Nm", "viscous_Nms", "disturbance_Nm", "onset_s"}),  # some act
     ("paper", 2.5, {"coulomb_Nm", "viscous_Nms"}),  # every onset at or after the end
     ("nominal", 10.0, {"disturbance_Nm", "onset_s"}),  # no friction model
     ("nominal", 2.0, set())],
)  # fmt: skip
def test_the_default_ranges_draw_only_what_can_act(base, duration, drawn):
    sc = replace(BUILTIN[base], duration_s=duration)
    _, _, names = sample_scenarios(sc, 2, seed=0)
    assert {n for n, *_ in ENVIRONMENT_RANGES} & set(names) == drawn
    assert "m11" in names  # the mechanism's own are drawn whatever the horizon


def test_default_ranges_cover_masses_inertias_com_friction_and_disturbance():
    base = BUILTIN["paper"]
    ranges = sweep_ranges(base, run_setup(base))
    names = {n for n, *_ in ranges}
    assert {"m11", "Iz22", "r12", "coulomb_Nm", "viscous_Nms", "disturbance_Nm", "onset_s"} <= names
    assert not any(n.startswith("l") for n in names)
    # The five-bar's: +-10 % of Table 1 on every mass, inertia and centre of mass, written out.
    table1 = base.plant.as_dict()
    written = [(n, v * 0.9, v * 1.1) for n, v in table1.items() if not n.startswith("l")]
    assert ranges == (*written, *ENVIRONMENT_RANGES)


def test_toml_uncertainty_table(tmp_path):
    path = tmp_path / "u.toml"
    path.write_text("[uncertainty]\nm11 = [0.7, 0.9]\ncoulomb_Nm = [0, 0.3]\n")
    assert scenario_from_toml(path).uncertainty == (("m11", 0.7, 0.9), ("coulomb_Nm", 0.0, 0.3))


@pytest.mark.parametrize(
    ("text", "match"),
    [("[uncertainty]\nl11 = [0.1, 0.2]", "lengths change the mechanism"),
     ("[uncertainty]\nmass = [1, 2]", "uncertainty.mass: allowed"),
     ("[uncertainty]\nm11 = [0.9, 0.7]", r"needs finite low <= high"),
     ("[uncertainty]\nm11 = [0.9]", "needs a list of 2 numbers"),
     ("uncertainty = 3", "needs a table")],
)  # fmt: skip
def test_bad_uncertainty_is_an_input_error(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(InputError, match=match):
        scenario_from_toml(path)


@pytest.mark.parametrize(
    ("disturbance", "uncertainty", "match"),
    [("torque_Nm = 0.0", "onset_s = [1, 2]", r"onset_s: has no effect: the disturbance's torque is 0"),
     ("torque_Nm = 1.0", "onset_s = [4, 5]", r"onset_s=\[4, 5\]: has no effect: every onset is at or after the 3 s horizon"),
     ("torque_Nm = 1.0\nonset_s = 3.0", "disturbance_Nm = [0.5, 1]", r"disturbance_Nm: has no effect: the disturbance starts at onset_s = 3 s")],
    ids=["onset-of-no-torque", "onsets-after-the-horizon", "torque-after-the-horizon"],
)  # fmt: skip
def test_a_disturbance_range_that_cannot_act_is_refused_before_any_run(
    tmp_path, disturbance, uncertainty, match, monkeypatch
):
    # As a friction range on a frictionless scenario: every sample would run one plant.
    path = tmp_path / "u.toml"
    path.write_text(f'base = "nominal"\nduration_s = 3.0\n[disturbance]\n{disturbance}\n'
                    f"[uncertainty]\n{uncertainty}\n")  # fmt: skip
    monkeypatch.setattr("fivebar_smc.toolbox.studies.sweep.build_batch_rollout", None)
    with pytest.raises(InputError, match=match):
        run_sweep(make_controller("ctc"), scenario_from_toml(path), samples=3)


@pytest.fixture(scope="module")
def local_sweep():
    return run_sweep(make_controller("smc"), SHORT, samples=12, seed=3, chunk=5)


def test_sweep_rows_summary_and_files(local_sweep, tmp_path):
    assert len(local_sweep.rows) == 12
    summary = local_sweep.summary()
    assert 0.0 <= summary["diverged_fraction"] <= 1.0
    for m in METRICS:
        st = summary[m]
        assert {"mean", "std", "min", "p50", "p95", "max", "mean_ci", "p50_ci", "p95_ci"} <= set(st)
        # 12 samples give no bootstrap interval of the mean (it would cover far less than
        # 95 %): not a number, the reason; the median's exact interval holds.
        assert st["mean_ci"] is None and "12 samples; needs at least 20" in st["why_no_ci"]["mean"]
        assert st["p50_ci"][0] <= st["p50"] <= st["p50_ci"][1]
        # 12 samples cannot bound the 95 % quantile: not a number, the reason.
        assert (
            st["p95_ci"] is None and "needs at least 72 samples; has 12" in st["why_no_ci"]["p95"]
        )
    files = {p.name for p in write_sweep(local_sweep, tmp_path / "sw")}
    assert files == {"samples.csv", "summary.json", "histograms.png"}
    lines = (tmp_path / "sw" / "samples.csv").read_text().splitlines()
    assert len(lines) == 13 and lines[0].startswith("sample,m11,coulomb_Nm")


def test_sweep_rows_match_single_runs(local_sweep):
    from fivebar_smc.toolbox.sim.experiment import run_experiment

    scenarios, _, _ = sample_scenarios(SHORT, 12, seed=3)
    for k in (0, 7):
        r = run_experiment("smc", scenarios[k], on_divergence="return")
        # The sample's own steady window, [1, onset) s with its drawn onset (DESIGN §7).
        e = np.abs(r.e[(r.t >= 1.0) & (r.t < scenarios[k].disturbance.onset_s)]).max()
        assert local_sweep.rows[k]["steady_max_joint_error_rad"] == pytest.approx(e, rel=1e-12)


def test_a_sweep_records_the_arithmetic_its_runs_took(local_sweep, monkeypatch):
    assert local_sweep.provenance["arithmetic"] == batch_arithmetic()
    assert all("arithmetic" not in row for row in local_sweep.rows)  # the rows are figures
    monkeypatch.setenv("FIVEBAR_SMC_LANES", "off")
    scalar = run_sweep(make_controller("smc"), SHORT, samples=3, seed=3)
    assert scalar.provenance["arithmetic"] == SCALAR_ARITHMETIC


@pytest.mark.dask
@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_numbers(local_sweep):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = run_sweep(
            make_controller("smc"),
            SHORT,
            samples=12,
            seed=3,
            chunk=5,
            scheduler=cluster.scheduler_address,
        )
    # json.dumps compares NaN (an empty window) with NaN as equal; every figure must match exactly.
    assert json.dumps(remote.rows) == json.dumps(local_sweep.rows)
    assert remote.provenance["arithmetic"] == local_sweep.provenance["arithmetic"]


def test_sweep_cli_json(capsys):
    code = main(
        [
            "sweep",
            "--controller",
            "smc",
            "--samples",
            "4",
            "--scenario",
            "nominal",
            "--quiet",
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert (
        code == 0
        and set(out) >= {"samples", "wall_s", "sims_per_s", "metrics"}
        and out["samples"] == 4
    )
    # The scenario names no ranges: the JSON says the defaults were drawn, and which.
    assert out["ranges"]["from"] == "defaults"
    assert {r[0] for r in out["ranges"]["drawn"]} >= {"m11", "disturbance_Nm"}


def test_sweep_says_whether_it_drew_the_default_ranges_or_the_scenario_s(capsys, tmp_path):
    own = tmp_path / "own.toml"
    own.write_text('base = "nominal"\nduration_s = 2.0\n[uncertainty]\nm11 = [0.7, 0.9]\n')
    for scenario, source in (("nominal", "defaults"), (str(own), "scenario")):
        argv = ["sweep", "--controller", "smc", "--samples", "3", "--scenario", scenario, "--quiet"]
        assert main([*argv, "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["ranges"]["from"] == source
        assert main(argv) == 0
        said = capsys.readouterr().out
        # The text names what the JSON says was drawn, and from where.
        assert ("ranges: the defaults" in said) == (source == "defaults")
        assert ("ranges: the scenario's [uncertainty]: m11 [0.7, 0.9]" in said) == (
            source == "scenario"
        )
        assert all(f"{n} [" in said for n, _, _ in out["ranges"]["drawn"])
        assert ("coulomb_Nm" in said) == any(n == "coulomb_Nm" for n, *_ in out["ranges"]["drawn"])
    assert out["ranges"]["drawn"] == [["m11", 0.7, 0.9]]


ARM = """
base = "nominal"
mechanism = "two-link-arm"
duration_s = 2.0
[trajectory]
kind = "figure-eight"
centre_m = [0.35, -0.2]
size_m = [0.08, 0.05]
period_s = 4.0
"""


def test_a_sweep_runs_on_a_described_mechanism_and_its_rows_are_its_runs(tmp_path):
    # The ranges name the description's own parameters; each row is what a single run of
    # its sampled scenario gives (the lanes equal the scalar step to rounding).
    from fivebar_smc.toolbox.sim.experiment import run_experiment
    from fivebar_smc.toolbox.studies.sweep import sample_scenarios

    path = tmp_path / "arm.toml"
    # (A disturbance_Nm range is refused here: the 2 s run ends before the 3 s onset.)
    path.write_text(ARM + "[uncertainty]\nm2 = [0.6, 1.0]\nm1 = [0.9, 1.1]\n")
    base = scenario_from_toml(path)
    result = run_sweep(make_controller("smc"), base, samples=6, seed=1)
    assert result.names == ["m2", "m1"] and len(result.rows) == 6
    scenarios, values, _ = sample_scenarios(base, 6, 1)
    assert dict(scenarios[2].parameters)["m2"] == values[2, 0]
    single = run_experiment("smc", scenarios[2])
    steady = max(np.abs(single.e[(single.t >= 1.0) & (single.t < 3.0)]).max(axis=0))
    assert result.rows[2]["steady_max_joint_error_rad"] == pytest.approx(steady, rel=1e-9)
    # Without ranges: +-10 % on every parameter but the lengths and gravity.
    path.write_text(ARM)
    default = run_sweep(make_controller("smc"), scenario_from_toml(path), samples=2, seed=0)
    assert {"m1", "m2", "r1", "Iz2"} <= set(default.names)
    assert not {"l1", "l2", "g"} & set(default.names)


@pytest.mark.parametrize(
    ("line", "match"),
    [("l1 = [0.2, 0.3]", "uncertainty.l1: lengths change the mechanism's structure"),
     ("g = [9, 10]", "uncertainty.g: gravity is not among what a sweep varies; allowed"),
     ("m11 = [0.7, 0.9]", "uncertainty.m11: allowed")],
)  # fmt: skip
def test_a_described_mechanism_s_ranges_name_its_own_parameters(tmp_path, line, match):
    path = tmp_path / "arm.toml"
    path.write_text(ARM + f"[uncertainty]\n{line}\n")
    with pytest.raises(InputError, match=match):
        run_sweep(make_controller("smc"), scenario_from_toml(path), samples=2)


@pytest.mark.parametrize(
    "mechanism", ["four-bar", pytest.param("three-link-arm", marks=pytest.mark.slow)]
)
def test_sweeps_and_tuning_run_on_one_and_three_joints(tmp_path, mechanism):
    # The laws' default gains are the five-bar's two-joint ones: a sweep and a tuning take
    # them for the mechanism's joints, as a single run does.
    from fivebar_smc.toolbox.studies.tuning import tune

    path = tmp_path / "sc.toml"
    path.write_text(f'base = "nominal"\nmechanism = "{mechanism}"\nduration_s = 1.5\n')
    sc = scenario_from_toml(path)
    result = run_sweep(make_controller("smc"), sc, samples=4, seed=0)
    assert len(result.rows) == 4
    assert all(np.isfinite(r["steady_max_joint_error_rad"]) for r in result.rows)
    tuned = tune(make_controller("ctc"), sc, budget=21, seed=0)
    assert tuned.best is not None and tuned.best["objective"] <= tuned.baseline["objective"]


def test_sweep_chooses_its_sample_count_from_a_target_interval_width(capsys, tmp_path):
    """A pilot of 20, then the count whose 95 % interval of the mean TV(u)/s is 30 % of the
    pilot's mean, at most 40; the record's achieved width is the summary's interval's."""
    path = tmp_path / "short.toml"
    path.write_text('base = "paper"\nduration_s = 1.2\n')
    code = main(["sweep", "--controller", "smc", "--samples", "20", "--scenario", str(path),
                 "--ci-width", "30%", "--ci-metric", "tv_per_s", "--max-samples", "40",
                 "--quiet", "--json"])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    chosen = out["samples_chosen"]
    assert code == 0 and out["samples"] == chosen["samples"] and 20 <= chosen["samples"] <= 40
    assert chosen["pilot"] == 20 and chosen["rounds"][0] == 20
    low, high = out["metrics"]["tv_per_s"]["mean_ci"]
    assert chosen["achieved_width"] == pytest.approx(high - low, rel=1e-12)
    assert chosen["reached"] == (chosen["achieved_width"] <= chosen["width"])


def _normal_sweeps(sigma: float):
    """``run(n)``: a synthetic sweep of n Normal(1, sigma) figures (seeded by n)."""
    from fivebar_smc.toolbox.studies.sweep import SweepResult

    def run(n: int) -> SweepResult:
        v = np.random.default_rng(n).normal(1.0, sigma, n)
        rows = [{"diverged_at_s": None, **dict.fromkeys(METRICS, float(x))} for x in v]
        return SweepResult("law", n, 0, [], np.zeros((n, 0)), rows, 0.0)

    return run


def test_the_width_search_runs_rounds_until_the_interval_is_narrow_enough():
    """Normal(1, 0.5): a 0.05-wide 95 % interval needs about (2 · 1.96 · 0.5 / 0.05)² = 1537."""
    from fivebar_smc.toolbox.studies.sweep import sweep_for_width

    result, chosen = sweep_for_width(_normal_sweeps(0.5), 20, 0.05, "tv_per_s")
    assert chosen["reached"] and chosen["achieved_width"] <= 0.05
    assert chosen["rounds"][0] == 20 and chosen["samples"] == result.samples == chosen["rounds"][-1]
    assert 0.75 * 1537 <= result.samples <= 1.3 * 1537
    assert chosen["why"].startswith("tv_per_s: 20 samples gave a 95 % interval")
    # Relative: 5 % of the pilot's mean (about 1), the same order of samples.
    _, rel = sweep_for_width(_normal_sweeps(0.5), 20, 0.05, "tv_per_s", relative=True)
    assert rel["width"] == pytest.approx(
        0.05 * abs(_normal_sweeps(0.5)(20).metric("tv_per_s").mean())
    )


def test_the_width_search_stops_at_the_cap_and_says_it_fell_short():
    from fivebar_smc.toolbox.studies.sweep import sweep_for_width

    result, chosen = sweep_for_width(_normal_sweeps(0.5), 20, 0.01, "tv_per_s", max_samples=200)
    assert result.samples == 200 and not chosen["reached"]
    assert chosen["why"].endswith(f"200 samples give {chosen['achieved_width']:.3g}, not 0.01: "
                                  "--max-samples reached")  # fmt: skip
    # Already narrow enough: the pilot is the sweep.
    result, chosen = sweep_for_width(_normal_sweeps(1e-3), 20, 1.0, "tv_per_s")
    assert result.samples == 20 and chosen["rounds"] == [20] and chosen["reached"]
    # A width no count reaches: the count said is the cap, not the 1/sqrt(n) arithmetic's.
    _, tiny = sweep_for_width(_normal_sweeps(0.5), 20, 1e-30, "tv_per_s", max_samples=200)
    assert "samples (more than 200: 200) for 1e-30" in tiny["why"] and len(tiny["why"]) < 400
    # A pilot too small for an interval of its mean is refused, naming the count needed.
    with pytest.raises(InputError, match=r"measured tv_per_s 10 times; needs at least 20"):
        sweep_for_width(_normal_sweeps(0.5), 10, 0.05, "tv_per_s")


@pytest.mark.parametrize(
    "flags, message",
    [(["--ci-width", "0"], "--ci-width: '0': allowed a number > 0"),
     (["--ci-width", "x%"], "--ci-width: 'x%': allowed a number > 0"),
     (["--ci-width", "10%", "--ci-metric", "speed"], "--ci-metric 'speed': allowed steady_max")],
)  # fmt: skip
def test_a_bad_interval_target_is_refused_before_any_run(capsys, flags, message):
    from cli_runs import run

    code, _, err = run(capsys, "sweep", "--controller", "smc", "--samples", "4", "--quiet", *flags)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_a_compared_law_that_is_not_one_is_refused_before_any_sweep(capsys, monkeypatch):
    from cli_runs import run

    from fivebar_smc.toolbox.studies import sweep

    def refuse(*args, **kwargs):
        raise AssertionError("a sweep ran before --compare was checked")

    monkeypatch.setattr(sweep, "run_sweep", refuse)
    code, _, err = run(capsys, "sweep", "--controller", "smc", "--samples", "4", "--quiet",
                       "--compare", "bogus")  # fmt: skip
    assert code == 2 and "controller 'bogus'" in err and len(err.strip().splitlines()) == 1


def test_sweep_compare_pairs_two_laws_on_the_same_plants(capsys, tmp_path):
    """--compare: B swept over A's plants; each metric's paired difference is the one
    compare_means gives on the two sweeps run through the API."""
    from fivebar_smc.analysis.intervals import compare_means
    from fivebar_smc.toolbox.sim.scenario import load_scenario

    path = tmp_path / "short.toml"
    path.write_text('base = "paper"\nduration_s = 1.2\n')
    code = main(["sweep", "--controller", "smc", "--compare", "tsmc", "--samples", "20",
                 "--scenario", str(path), "--seed", "2", "--quiet", "--json"])  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["compared"]["controller"] == "tsmc"
    sc = load_scenario(str(path))
    a = run_sweep(make_controller("smc"), sc, 20, seed=2).metric("tv_per_s")
    b = run_sweep(make_controller("tsmc"), sc, 20, seed=2).metric("tv_per_s")
    want = compare_means(a, b, names=("smc", "tsmc"), paired=True, seed=2).to_json()
    assert out["compared"]["metrics"]["tv_per_s"] == json.loads(json.dumps(want))


class _Failed:
    """A Dask future whose result raises ``exc``."""

    def __init__(self, exc: Exception) -> None:
        self.exc = exc

    def result(self):
        raise self.exc


@pytest.mark.parametrize(
    "exc",
    [RuntimeError("Error during deserialization of the task graph. This frequently occurs if "
                  "the Scheduler and Client have different environments."),
     ModuleNotFoundError("No module named 'my_laws'")],
    ids=["scheduler", "worker"],
)  # fmt: skip
def test_a_chunk_the_cluster_cannot_load_is_one_line_naming_what_it_needs(exc):
    from fivebar_smc.toolbox.errors import ComputationError
    from fivebar_smc.toolbox.studies.chunks import _result

    with pytest.raises(ComputationError) as info:
        _result(_Failed(exc), "tcp://10.0.0.5:8786")
    message = str(info.value)
    assert "\n" not in message and "tcp://10.0.0.5:8786" in message
    assert "importable on the scheduler and on every worker" in message


def test_another_failure_of_a_chunk_is_not_mistaken_for_a_missing_module():
    from fivebar_smc.toolbox.studies.chunks import _result

    with pytest.raises(RuntimeError, match="out of memory"):
        _result(_Failed(RuntimeError("out of memory")), "tcp://x:1")


def test_a_draw_the_mechanism_refuses_between_allowed_ends_is_named_by_its_index_and_values(
    tmp_path,
):
    # 0.5 + sin(20 m2) is > 0 at both ends, 2.5 and 2.9, and < 0 for m2 in about (2.70, 2.85):
    # the refusal names the draw as the user knows it (index, seed, values), before any run,
    # not the sample scenario's inner name 'arm#0'.
    from fivebar_smc.derivation.description_files import description_text

    text = description_text("two-link-arm")[0].replace(
        'mass = "m2"', 'mass = "m2*(0.5 + sin(20*m2))"'
    )
    (tmp_path / "mine.toml").write_text(text)
    (tmp_path / "arm.toml").write_text(
        ARM.replace('"two-link-arm"', '"mine.toml"') + "[uncertainty]\nm2 = [2.5, 2.9]\n"
    )
    base = scenario_from_toml(tmp_path / "arm.toml")
    with pytest.raises(InputError) as caught:
        sample_scenarios(base, 8, 0)
    message = str(caught.value)
    k = int(message.split("sample ")[1].split()[0])
    draws = np.random.default_rng(0).uniform(2.5, 2.9, 8)  # the sweep's draw, one range
    first = np.flatnonzero(0.5 + np.sin(20 * draws) <= 0)[0]
    m2 = draws[first]
    assert k == first
    assert message.startswith(f"uncertainty of 'arm': sample {k} of 8 (seed 0) draws m2 = {m2:.6g}, "
                              "which is refused: parameters: chains[0].links[1].mass: "
                              "'m2*(0.5 + sin(20*m2))' = -")  # fmt: skip
    assert "arm#" not in message


#: A slow controller on a real robot: 20 Hz over 1 ms plant steps, a one-sample delay, a 16-bit
#: encoder, differences, 5 N m motors with a 2 ms lag.
SLOW = {
    "sampling": Sampling(control_rate_hz=20, plant_dt_s=1e-3, delay_samples=1),
    "sensors": Sensors(encoder_counts_per_rev=2**16, estimator="difference"),
    "actuator": Actuator(torque_limit_Nm=(5.0,), lag_s=0.002),
}


def test_a_sweep_at_a_slow_rate_measures_what_its_samples_can_and_says_why_not_the_rest():
    # At 20 Hz the samples' Nyquist frequency (10 Hz) is below the chattering cut-off (50 Hz):
    # no run's high-frequency share is measured, the sweep says why, and a run that diverges
    # part-way still has its valid part's TV(u)/s (this once raised the analysis' strict
    # refusal of the cut-off as an internal error).
    law = make_controller("ifotsmc", mu2=2 / 3)
    result = run_sweep(law, replace(BUILTIN["paper"], **SLOW), samples=8, seed=0)
    parted = [r for r in result.rows if r["diverged_at_s"] is not None and r["diverged_at_s"] > 1]
    assert parted, "expected runs that diverge part-way (measured: 5 of 8)"
    assert all(np.isfinite(r["tv_per_s"]) for r in parted)
    assert all(np.isnan(r["hf_power_fraction"]) for r in result.rows)
    assert result.summary()["hf_power_fraction"] == {}
    assert result.not_measured == {
        "hf_power_fraction": "the cut-off 50 Hz is not below the data's Nyquist frequency 10 Hz"
    }


def test_at_a_rate_whose_nyquist_frequency_is_the_cut_off_sweep_and_simulate_agree():
    # 100 Hz: a Nyquist frequency of 50 Hz, the cut-off itself, which is not below it; the
    # sweep once computed a share there that `simulate` refused (a comparison without the
    # analysis' tolerance).
    from fivebar_smc.analysis import chattering
    from fivebar_smc.toolbox import run_experiment

    base = replace(BUILTIN["paper"], duration_s=2.0,
                   **{**SLOW, "sampling": Sampling(control_rate_hz=100, plant_dt_s=1e-3)})  # fmt: skip
    result = run_sweep(make_controller("ifotsmc"), base, samples=4, seed=0)
    assert all(np.isnan(r["hf_power_fraction"]) for r in result.rows)
    assert "Nyquist frequency 50 Hz" in result.not_measured["hf_power_fraction"]
    one = chattering(run_experiment("ifotsmc", base), cutoff_hz=49.0)  # just below: measured
    assert all(v is not None for v in one.hf_power_fraction)


def test_every_metric_has_its_unit_for_the_figures():
    from fivebar_smc.toolbox.studies.sweep import METRIC_UNITS

    assert tuple(METRIC_UNITS) == METRICS
    assert all(unit.strip() for unit in METRIC_UNITS.values())


def test_a_sweep_that_would_not_fit_in_memory_is_refused_before_anything_is_drawn(
    capsys, monkeypatch
):
    # --samples 1000000000 drew scenarios until the system killed the process (24 GB).
    from cli_runs import run

    from fivebar_smc.toolbox.sim import prepared_run
    from fivebar_smc.toolbox.studies import sweep

    monkeypatch.setattr(prepared_run, "available_bytes", lambda: 8 * 2**30)
    monkeypatch.setattr(sweep, "_drawn", lambda *a: pytest.fail("drew before the check"))
    code, _, err = run(capsys, "sweep", "--controller", "smc", "--samples", "1000000000")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "samples=1000000000: about 3.7 TiB, more than the 6.4 GiB that can be used here" in err
    # What fits is drawn as before.
    assert sweep.BYTES_PER_SAMPLE * 10_000 < 0.8 * 8 * 2**30


def test_the_studies_take_a_law_and_a_scenario_by_name_as_a_run_does():
    # run_sweep("ctc", ...) raised AttributeError ('str' object has no attribute
    # 'state_sizes'); a count of NumPy's integer type was refused as not a whole number.
    from fivebar_smc.toolbox.sim.scenario import load_scenario

    sc = replace(load_scenario("nominal"), duration_s=0.5)
    by_name = run_sweep("ctc", sc, np.int64(3))
    by_object = run_sweep(make_controller("ctc"), sc, 3)
    assert type(by_name.samples) is int and by_name.samples == 3
    for m in METRICS:
        np.testing.assert_array_equal(by_name.metric(m), by_object.metric(m), err_msg=m)
    with pytest.raises(InputError, match=r"controller=3: needs a Controller"):
        run_sweep(3, sc, 3)


def test_a_histogram_that_shows_fewer_than_all_the_samples_says_how_many():
    # A sweep whose disturbance starts after the horizon in most samples showed 2 of 8 in
    # its 'disturbed' panels with nothing to say the other 6 had no value.
    from fivebar_smc.toolbox.app.sweep_output import panel_title

    assert panel_title("tv_per_s", 8, 8) == "tv_per_s"
    assert panel_title("disturbed_max_joint_error_rad", 2, 8) == (
        "disturbed_max_joint_error_rad\n2 of 8 shown (the rest 0 or no value)"
    )


@pytest.mark.parametrize("seed", ["x", -1, 2.5, True, None])
def test_a_bad_seed_is_refused_naming_it_before_anything_is_drawn(seed):
    # The trial's case: "x" and -1 raised NumPy's own errors, naming no value.
    from fivebar_smc.toolbox.errors import InputError

    with pytest.raises(
        InputError, match=rf"^seed={re.escape(repr(seed))}: needs a whole number >= 0$"
    ):
        run_sweep(make_controller("smc"), "nominal", 2, seed=seed)


def test_a_sample_count_too_large_for_a_float_is_refused_in_one_short_line():
    with pytest.raises(
        InputError,
        match=r"^samples=100000000000\.\.\. \(401 digits, beyond a float\): about 2\*\*60 bytes or more",
    ):
        run_sweep(make_controller("smc"), "nominal", 10**400)
