"""A run's plan, stored by a key computed from its inputs (DESIGN §6): a hit gives the same
result to the bit without building anything, and any change of an input misses."""

import copy
import dataclasses
import textwrap

import numpy as np
import pytest
from user_laws import PD_MODULE

from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.errors import SimulationDivergedError
from fivebar_smc.toolbox.sim import run_plan
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.scenario import load_scenario, scenario_from_toml
from fivebar_smc.toolbox.storage.memo import clear_caches


def _arrays(result) -> dict:
    return {f.name: getattr(result, f.name) for f in dataclasses.fields(result)
            if isinstance(getattr(result, f.name), np.ndarray)}  # fmt: skip


def _same(a, b) -> None:
    left, right = _arrays(a), _arrays(b)
    assert left.keys() == right.keys() and left
    for name in left:
        np.testing.assert_array_equal(left[name], right[name], err_msg=name)
    assert (a.diverged_at_s, a.controller, a.scenario, a.n) == (
        b.diverged_at_s, b.controller, b.scenario, b.n)  # fmt: skip
    keep = {k: v for k, v in a.provenance.items() if k != "git_commit"}
    assert keep == {k: v for k, v in b.provenance.items() if k != "git_commit"}


def _built_nothing(monkeypatch) -> None:
    """Make every setup and build step fail: a run that succeeds then used its plan."""

    def refuse(*args, **kwargs):
        raise AssertionError("the planned run built something")

    from fivebar_smc.toolbox.sim import run_setup, simulation

    monkeypatch.setattr(run_setup, "run_setup", refuse)
    monkeypatch.setattr(simulation, "prepare_run", refuse)


def _key(controller, scenario, integration=None) -> str | None:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    integration = integration or Integration(dt=sc.dt_s)
    return run_plan.plan_key(controller, sc, dataclasses.replace(integration, dt=sc.dt_s), "model")


@pytest.mark.parametrize("law", ["ifotsmc", "smc", "ctc"])
def test_a_planned_run_equals_the_built_one_to_the_bit_from_disk_and_from_memory(monkeypatch, law):
    built = run_experiment(law, "paper", duration=0.3, on_divergence="return")
    in_memory = run_experiment(law, "paper", duration=0.3, on_divergence="return")
    clear_caches()  # only the disk holds the plan now
    with monkeypatch.context() as m:
        _built_nothing(m)
        from_disk = run_experiment(law, "paper", duration=0.3, on_divergence="return")
    _same(built, in_memory)
    _same(built, from_disk)


@pytest.mark.parametrize("setting", ["Kp=1000", "Kp=1000,900"], ids=["once", "per-joint"])
def test_a_gain_given_once_or_per_joint_runs_from_its_plan(monkeypatch, setting):
    # A gain given once stands for every joint: the plan's run takes it for the plan's joints
    # as the build did (it once raised "needs 2 numbers, one per joint" on the second run).
    from fivebar_smc.toolbox.controllers import parse_settings

    law = make_controller("ctc", **parse_settings("ctc", [setting]))
    built = run_experiment(law, "nominal", duration=0.1)
    with monkeypatch.context() as m:
        _built_nothing(m)
        planned = run_experiment(law, "nominal", duration=0.1)
    _same(built, planned)


def test_a_sampled_data_run_and_a_thinned_one_are_planned_alike(monkeypatch, tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('base = "paper"\nduration_s = 0.2\n[sampling]\ncontrol_rate_hz = 500.0\n'
                    "[sensors]\nencoder_counts_per_rev = 4096\nnoise_rad = 1e-4\n")  # fmt: skip
    sc = scenario_from_toml(path)
    thin = Integration(save_every=5)
    first = [run_experiment("ifotsmc", sc), run_experiment("smc", "paper", duration=0.2,
                                                           integration=thin)]  # fmt: skip
    clear_caches()
    with monkeypatch.context() as m:
        _built_nothing(m)
        again = [run_experiment("ifotsmc", sc), run_experiment("smc", "paper", duration=0.2,
                                                               integration=thin)]  # fmt: skip
    for a, b in zip(first, again, strict=True):
        _same(a, b)
    assert len(first[1].t) == 0.2 / 1e-3 / 5 + 1


def test_a_diverging_run_diverges_the_same_from_its_plan(monkeypatch):
    law = make_controller("ctc", Kp=(1e9, 1e9), Kd=(1.0, 1.0))
    first = run_experiment(law, "paper", duration=0.5, on_divergence="return")
    assert first.diverged
    clear_caches()
    with monkeypatch.context() as m:
        _built_nothing(m)
        again = run_experiment(law, "paper", duration=0.5, on_divergence="return")
        with pytest.raises(SimulationDivergedError):
            run_experiment(law, "paper", duration=0.5)
    _same(first, again)


def test_a_described_mechanism_is_keyed_by_its_text(tmp_path):
    from fivebar_smc.derivation.description_files import description_text

    text, _ = description_text("two-link-arm")
    mech = tmp_path / "arm.toml"
    mech.write_text(text)
    scen = tmp_path / "arm-run.toml"
    scen.write_text(
        textwrap.dedent(f"""
        base = "nominal"
        mechanism = "{mech}"
        duration_s = 0.2
        [trajectory]
        kind = "figure-eight"
        centre_m = [0.35, -0.2]
        size_m = [0.08, 0.05]
        period_s = 4.0
    """)
    )
    sc = scenario_from_toml(scen)
    before = _key(make_controller("ifotsmc"), sc)
    result = run_experiment("ifotsmc", sc)
    assert before is not None and not result.diverged
    mech.write_text(text.replace("name =", "# edited\nname =", 1))
    clear_caches()
    assert _key(make_controller("ifotsmc"), sc) != before


def test_every_input_of_a_run_is_in_its_key():
    base = _key(make_controller("ifotsmc"), "paper")
    sc = load_scenario("paper")
    others = [
        _key(make_controller("ifotsmc", mu2=2 / 3), "paper"),
        _key(make_controller("ifotsmc", surface="printed"), "paper"),
        _key(make_controller("smc"), "paper"),
        _key(make_controller("ifotsmc"), "nominal"),
        _key(make_controller("ifotsmc"), dataclasses.replace(sc, duration_s=5.0)),
        _key(make_controller("ifotsmc"), dataclasses.replace(sc, dt_s=5e-4)),
        _key(make_controller("ifotsmc"), "paper", Integration(save_every=2)),
    ]
    assert base is not None and None not in others
    assert len({base, *others}) == len(others) + 1
    # What is not planned: the virtual machine, a variable-step solver, MuJoCo's plant.
    ctrl, integration = make_controller("ifotsmc"), Integration(dt=sc.dt_s)
    assert _key(ctrl, sc, Integration(backend="vm")) is None
    assert _key(ctrl, sc, Integration(method="cvodes")) is None
    assert run_plan.plan_key(ctrl, sc, integration, "mujoco") is None


def test_a_users_law_is_keyed_by_its_file(tmp_path, monkeypatch):
    module = tmp_path / "my_plan_laws.py"
    law = PD_MODULE.replace("SIGNAL", '"s"')
    module.write_text(law)
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    mod = importlib.import_module("my_plan_laws")
    first = _key(mod.PD(), "paper")
    module.write_text(law.replace("kp: float = 400.0", "kp: float = 400.0  # tuned"))
    clear_caches()
    assert first is not None and _key(mod.PD(), "paper") != first


def test_a_planned_run_s_provenance_is_its_own():
    # A plan serves every run of it: a result's provenance changed by its caller must not
    # reach the next result.
    run_experiment("smc", "nominal", duration=0.1)  # built, and its plan kept
    planned = run_experiment("smc", "nominal", duration=0.1)
    expected = copy.deepcopy(planned.provenance)
    planned.provenance["note"] = "mine"
    planned.provenance["controller"]["params"]["alpha"] = -1.0
    again = run_experiment("smc", "nominal", duration=0.1)
    assert again.provenance == expected


# A user's law whose parameters are not frozen: ``eq=False`` hashes them by identity (a law
# changed in place kept its old key), a plain dataclass does not hash at all (a run raised
# "unhashable type").
_MUTABLE_PARAMS = {
    "identity-hashed": PD_MODULE.replace('SIGNAL', '"s"').replace(
        "@dataclass(frozen=True)\nclass PDParams", "@dataclass(eq=False)\nclass PDParams"),
    "unhashable": PD_MODULE.replace('SIGNAL', '"s"').replace(
        "@dataclass(frozen=True)\nclass PDParams", "@dataclass\nclass PDParams").replace(
        "@dataclass(frozen=True)\nclass PD(", "@dataclass\nclass PD("),
}  # fmt: skip


@pytest.mark.parametrize("kind", list(_MUTABLE_PARAMS))
@pytest.mark.parametrize("backend", ["compiled", "vm"])
def test_a_law_changed_in_place_after_a_run_runs_as_it_is_now(tmp_path, monkeypatch, kind, backend):
    text = _MUTABLE_PARAMS[kind]
    assert text != PD_MODULE.replace("SIGNAL", '"s"')
    (tmp_path / f"mutable_laws_{kind.replace('-', '_')}.py").write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    mod = importlib.import_module(f"mutable_laws_{kind.replace('-', '_')}")
    vm = Integration(backend=backend)
    law = mod.PD()
    before = run_experiment(law, "nominal", duration=0.2, integration=vm)
    law.params.kp = 40.0
    after = run_experiment(law, "nominal", duration=0.2, integration=vm)
    fresh = run_experiment(mod.PD(mod.PDParams(kp=40.0)), "nominal", duration=0.2, integration=vm)
    np.testing.assert_array_equal(after.theta, fresh.theta)
    assert np.abs(after.theta - before.theta).max() > 1e-6
    assert after.provenance["controller"]["params"]["kp"] == 40.0


def test_a_plan_whose_library_left_the_cache_is_built_again(monkeypatch, tmp_path):
    import shutil

    # A cache of its own: the suite's workers share theirs, and removing its libraries once
    # made a test on the other worker, which runs a plan between its two runs, build again.
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    clear_caches()
    first = run_experiment("tsmc", "paper", duration=0.2)
    key = _key(make_controller("tsmc"), dataclasses.replace(load_scenario("paper"), duration_s=0.2))
    shutil.rmtree(run_plan.stored_run(key).rollout.library.parent)
    clear_caches()
    assert run_plan.stored_run(key) is None
    again = run_experiment("tsmc", "paper", duration=0.2)
    _same(first, again)
    assert run_plan.stored_run(key).rollout.library.parent.is_dir()


@pytest.mark.parametrize("law", ["ifotsmc", "smc", "ctc", "sta"])
def test_a_plan_keeps_the_rows_its_build_projected(law):
    # The memory check of a planned run reads the plan's rows: the same number as the law's
    # projection before the build, on the continuous loop.
    from fivebar_smc.toolbox.controllers import for_joints
    from fivebar_smc.toolbox.sim.prepared_run import signal_rows

    controller = make_controller(law)
    run_experiment(controller, "nominal", duration=0.05)
    sc = dataclasses.replace(load_scenario("nominal"), duration_s=0.05)
    planned = run_plan.stored_run(_key(controller, sc))
    assert planned is not None
    assert planned.kept_rows == signal_rows(for_joints(controller, planned.n), planned.n)


def test_a_plan_over_the_size_limit_is_kept_in_the_process_only(monkeypatch):
    # A long horizon's plan (214 MB for 1000 s at 1 ms) is not written: here the limit is
    # lowered below a 0.3 s run's plan instead of running 1000 s.
    monkeypatch.setattr(run_plan, "PLAN_MAX_BYTES", 10_000)
    sc = dataclasses.replace(load_scenario("paper"), duration_s=0.31)
    law = make_controller("sta")
    key = _key(law, sc)
    assert key is not None
    built = run_experiment(law, sc, on_divergence="return")
    assert run_plan.stored_run(key) is not None  # kept in this process ...
    with monkeypatch.context() as m:
        _built_nothing(m)
        _same(built, run_experiment(law, sc, on_divergence="return"))
    clear_caches()
    assert run_plan.stored_run(key) is None  # ... and not on disk
