"""The C export is safe to link: prefixed symbols, and a README whose C example runs.

The example is compiled from the README's own text, the one a user copies.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from fivebar_smc.derivation.models import FIVE_BAR_PARAMETER_NAMES
from fivebar_smc.toolbox.codegen.toolchain import c_compiler, compile_shared
from fivebar_smc.toolbox.dynamics.c_export import BASENAME, PREFIX, export_c
from fivebar_smc.toolbox.dynamics.parameters import FiveBarParameters

UNITS = {"l": "m", "r": "m", "m": "kg", "Iz": "kg m^2"}


@pytest.fixture(scope="module")
def exported(tmp_path_factory, functions):
    out = tmp_path_factory.mktemp("export") / "c"
    export_c(functions, out)
    return out


@pytest.fixture(scope="module")
def cc():
    compiler = c_compiler()
    if compiler is None:
        pytest.skip("no C compiler on this machine")
    return compiler


def _run(cmd, **kw):
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, **kw)
    assert done.returncode == 0, f"{' '.join(map(str, cmd))}: {done.stderr}"
    return done.stdout


def _c_example(readme: str) -> str:
    blocks = re.findall(r"^```c\n(.*?)^```$", readme, flags=re.M | re.S)
    assert len(blocks) == 1, "the README must hold exactly one C example"
    return blocks[0]


def _c_vector(source: str, name: str) -> list[float]:
    m = re.search(rf"\b{name}\[2\] = \{{([^}}]*)\}};", source)
    assert m, f"{name}[2] not found in the example"
    return [float(v) for v in m.group(1).split(",")]


def _defined_globals(binary) -> list[str]:
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm on this machine")
    lines = _run([nm, "-g", "--defined-only", str(binary)]).splitlines()
    return [line.split()[-1] for line in lines if line.strip()]


def test_every_external_symbol_is_prefixed(exported, cc, functions, tmp_path):
    source = exported / f"{BASENAME}.c"
    obj = tmp_path / f"{BASENAME}.o"
    _run([cc, "-O2", "-fPIC", "-c", str(source), "-o", str(obj)])
    lib = compile_shared(source, tmp_path / f"lib{BASENAME}.so")
    for binary in (obj, lib):
        names = _defined_globals(binary)
        # The functions and their companions are there at all: the check proves something.
        for name in functions:
            for suffix in ("", "_work", "_incref", "_decref", "_checkout", "_release", "_n_in"):
                assert f"{PREFIX}{name}{suffix}" in names, (binary.name, name, suffix)
        bare = sorted(n for n in names if not n.startswith(PREFIX))
        assert not bare, f"{binary.name}: global symbols without {PREFIX!r}: {bare}"


def test_the_readme_lists_table_1_in_order(exported):
    readme = (exported / "README.md").read_text()
    rows = re.findall(r"^\| (\d+) \| (\w+) \| ([^|]+) \| ([^|]+) \|$", readme, flags=re.M)
    assert [int(i) for i, *_ in rows] == list(range(17))
    assert tuple(name for _, name, _, _ in rows) == FIVE_BAR_PARAMETER_NAMES
    values = FiveBarParameters().vector()
    assert [float(v) for _, _, v, _ in rows] == values.tolist()
    for _, name, _, unit in rows:
        assert unit.strip() == UNITS[name.rstrip("0123456789")], name


def test_the_readme_example_prints_what_dynamics_json_prints(exported, cc, tmp_path):
    example = _c_example((exported / "README.md").read_text())
    assert "int main(void)" in example
    for name in ("M_a", "C_a"):  # through the work-array API, by the prefixed names
        assert f"{PREFIX}{name}_work(" in example and f"{PREFIX}{name}(arg, res" in example
    (tmp_path / "example.c").write_text(example)
    exe = tmp_path / "example"
    _run(
        [cc, "-O2", "-std=c99", f"-I{exported}", str(tmp_path / "example.c"),
         str(exported / f"{BASENAME}.c"), "-o", str(exe), "-lm"]
    )  # fmt: skip
    printed = {}
    for line in _run([str(exe)]).splitlines():
        key, _, value = line.partition(" = ")
        printed[key] = np.array(json.loads(value))
    assert set(printed) == {"M_a", "C_a"}

    theta, dtheta = _c_vector(example, "theta"), _c_vector(example, "dtheta")
    cli = [sys.executable, "-m", "fivebar_smc.toolbox", "dynamics", "--json",
           "--theta", ",".join(map(repr, theta)), "--dtheta", ",".join(map(repr, dtheta))]  # fmt: skip
    ref = json.loads(_run(cli))
    assert ref["theta"] == theta and ref["dtheta"] == dtheta
    for key, c_name in (("M", "M_a"), ("C", "C_a")):
        want = np.array(ref[key])
        rel = np.abs(printed[c_name] - want).max() / np.abs(want).max()
        assert rel <= 1e-12, f"{c_name}: relative difference {rel:.3g}"
