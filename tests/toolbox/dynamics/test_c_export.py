"""The C export compiles with the system compiler and agrees with CasADi to 1e-12."""

from __future__ import annotations

import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.codegen.toolchain import c_compiler, compile_shared
from fivebar_smc.toolbox.dynamics.c_export import BASENAME, PREFIX, export_c
from fivebar_smc.toolbox.dynamics.checks import TOLERANCES


@pytest.fixture(scope="module")
def compiled(tmp_path_factory, functions):
    if c_compiler() is None:
        pytest.skip("no C compiler on this machine")
    out = tmp_path_factory.mktemp("export") / "c"
    export_c(functions, out)
    lib = compile_shared(out / f"{BASENAME}.c", out / f"lib{BASENAME}.so")
    return out, {name: ca.external(PREFIX + name, str(lib)) for name in functions}


def test_export_writes_source_header_and_readme(compiled, functions):
    out, _ = compiled
    names = {f.name for f in out.iterdir()}
    assert {f"{BASENAME}.c", f"{BASENAME}.h", "README.md"} <= names
    header = (out / f"{BASENAME}.h").read_text()
    readme = (out / "README.md").read_text()
    for name in functions:
        assert f"int {PREFIX}{name}(" in header
        assert f"`{PREFIX}{name}`" in readme


def test_compiled_c_agrees_with_casadi(compiled, functions, p, states):
    _, lib = compiled
    worst = 0.0
    for th, dth, tau in zip(states.theta, states.dtheta, states.tau, strict=True):
        P = np.array(functions["fk"](th, p)[0]).ravel()
        args = {"theta": th, "dtheta": dth, "tau": tau, "f": np.array([0.2, -0.3]), "p": p, "P": P}
        for name, fn in functions.items():
            ins = [args[fn.name_in(i)] for i in range(fn.n_in())]
            assert lib[name].class_name() == "External"
            for a, b in zip(fn.call(ins), lib[name].call(ins), strict=True):
                worst = max(worst, float(np.abs(np.array(a) - np.array(b)).max()))
    assert worst <= TOLERANCES["c_vs_casadi"]


def test_export_cli_writes_the_folder(tmp_path):
    out = tmp_path / "export"
    done = subprocess.run(
        [sys.executable, "-m", "fivebar_smc.toolbox", "export", "--out", str(out), "--json"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    assert (out / f"{BASENAME}.c").is_file()


def test_an_export_into_a_users_folder_lists_only_what_it_wrote(tmp_path, functions):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "other.c").write_text("keep")
    files = export_c(functions, out)
    assert sorted(f.name for f in files) == sorted([f"{BASENAME}.c", f"{BASENAME}.h", "README.md"])
    assert (out / "other.c").read_text() == "keep"  # left alone, and not listed


def test_failed_export_leaves_the_previous_one(tmp_path, functions):
    out = tmp_path / "export"
    export_c(functions, out)
    before = (out / f"{BASENAME}.c").read_text()
    from fivebar_smc.toolbox.storage.atomic import publish_folder

    def fail(folder):
        (folder / "half.c").write_text("/* half */")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        publish_folder(out, fail)
    assert (out / f"{BASENAME}.c").read_text() == before
    assert not (out / "half.c").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["export"]  # no temporary folder left
