"""A rollout's compiler flags (toolbox/codegen/rollout.py): built for AVX2 and FMA where the CPU
has them, with the same bits as the baseline build, and keyed by what they are."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fivebar_smc.toolbox import make_controller
from fivebar_smc.toolbox.codegen import rollout
from fivebar_smc.toolbox.codegen.toolchain import c_compiler, cpu_features
from fivebar_smc.toolbox.sim.backend import build_rollout
from fivebar_smc.toolbox.sim.experiment import batch_inputs, scenario_loop
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytestmark = pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning")


@pytest.mark.parametrize(
    ("features", "with_isa"),
    [({"avx2", "fma", "sse2"}, True), ({"avx2", "sse2"}, False), ({"fma"}, False), (set(), False)],
)
def test_the_isa_flags_come_with_avx2_and_fma_only(monkeypatch, features, with_isa):
    monkeypatch.setattr(rollout, "cpu_features", lambda: frozenset(features))
    flags = rollout.rollout_flags()
    assert flags[: len(rollout.FLAGS)] == rollout.FLAGS
    assert (flags[len(rollout.FLAGS) :] == rollout.ISA_FLAGS) is with_isa
    assert with_isa or flags == rollout.FLAGS
    # The flags are part of what a library is keyed by.
    if c_compiler() is not None:
        assert " ".join(flags) in rollout.compiler_identity(c_compiler())


def test_the_keys_name_casadis_own_version_without_loading_it(monkeypatch):
    # Read off CasADi's dist-info folder (a warm command never loads CasADi): the string
    # CasADi itself reports, so that what was built before keeps its key.
    import casadi as ca

    from fivebar_smc.toolbox.codegen import toolchain
    from fivebar_smc.toolbox.dynamics.model import derivation_versions

    assert rollout.compiler_identity("cc", ()).endswith(f" casadi {ca.__version__}")
    assert derivation_versions()["casadi"] == ca.__version__
    # Where no folder names it (an install without dist-info), CasADi's own attribute.
    monkeypatch.setattr(toolchain, "package_version", lambda dist: None)
    assert toolchain.casadi_version() == ca.__version__
    assert rollout.compiler_identity("cc", ()).endswith(f" casadi {ca.__version__}")


@pytest.mark.skipif(not {"avx2", "fma"} <= cpu_features(), reason="no AVX2 and FMA on this CPU")
@pytest.mark.skipif(c_compiler() is None, reason="no C compiler")
def test_the_avx2_build_gives_the_baseline_builds_bits(functions, monkeypatch):
    ctrl, sc = make_controller("ifotsmc"), replace(BUILTIN["paper"], duration_s=0.5)
    loop = scenario_loop(ctrl, sc, functions)
    x0s, ps = batch_inputs(ctrl, [sc], functions, loop)
    args = (x0s[:, 0], ps[:, 0], *loop.inputs(sc.steps, sc.dt_s).args)
    outputs, libraries = {}, set()
    for name, features in (("baseline", frozenset()), ("avx2", cpu_features())):
        monkeypatch.setattr(rollout, "cpu_features", lambda f=features: f)
        rollout._LIBRARIES.clear()  # the process's memo of built libraries, by graph
        built = build_rollout(loop, sc.steps, integration=Integration(dt=sc.dt_s))
        libraries.add(built.library)
        outputs[name] = built(*args)
    assert len(libraries) == 2  # two builds, not one library read twice
    for u, v in zip(outputs["baseline"], outputs["avx2"], strict=True):
        assert u.shape == v.shape and np.array_equal(u.view(np.int64), v.view(np.int64))
