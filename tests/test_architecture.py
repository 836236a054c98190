"""The package layout: one import name, imports one way, no cycles, a lazy public API.

Every module of the three packages is read as source (its AST), so the test sees
imports inside functions too and needs nothing imported.
"""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("derivation", "analysis", "toolbox")

#: What each part may import of ours (besides itself). ``analysis`` reads results by
#: attribute and imports no toolbox code; ``app`` may import anything and is imported by no one.
ALLOWED: dict[str, set[str]] = {
    "derivation": set(),
    "analysis": set(),
    "toolbox.errors": set(),
    "toolbox.storage": {"toolbox.errors"},
    "toolbox.codegen": {"toolbox.errors", "toolbox.storage"},
    "toolbox.dynamics": {"toolbox.errors", "toolbox.storage", "toolbox.codegen", "derivation"},
    "toolbox.controllers": {"toolbox.errors", "toolbox.storage", "toolbox.dynamics"},
    "toolbox.sim": {
        "toolbox.errors",
        "toolbox.storage",
        "toolbox.codegen",
        "toolbox.dynamics",
        "toolbox.controllers",
        "derivation",
        "analysis",
    },
    "toolbox.studies": {
        "toolbox.errors",
        "toolbox.storage",
        "toolbox.codegen",
        "toolbox.dynamics",
        "toolbox.controllers",
        "toolbox.sim",
        "derivation",
        "analysis",
    },
    "toolbox.interop": {
        "toolbox.errors",
        "toolbox.storage",
        "toolbox.codegen",
        "toolbox.dynamics",
        "toolbox.controllers",
        "toolbox.sim",
        "derivation",
    },
    "toolbox.app": {
        "toolbox.errors",
        "toolbox.storage",
        "toolbox.dynamics",
        "toolbox.controllers",
        "toolbox.codegen",
        "toolbox.sim",
        "toolbox.studies",
        "toolbox.interop",
        "derivation",
        "analysis",
    },
    "toolbox.__main__": {"toolbox.app"},
    "toolbox": set(),  # the package's __init__: lazy re-exports by name only
}
#: Optional dependencies, the only imports allowed inside function bodies (besides CLI start-up).
OPTIONAL = {"mujoco", "distributed", "dask", "numba", "jax", "rosbags"}
#: Heavy imports a module defers to the function that needs them, so that importing it (for
#: a name beside them, or through the summary ``simulate`` computes) stays cheap (issue 26).
START_UP = {("analysis.stability", "sympy"), ("analysis.stability", "control"),
            # a scenario's mechanism (parsed by sympy) is loaded where its ranges are checked
            ("toolbox.sim.scenario", "toolbox"),
            # what derives (the parser, the derivation, the generators: sympy) is imported
            # where an entry is built; a cached mechanism and its functions load without it
            ("toolbox.dynamics.mechanism", "derivation"), ("toolbox.dynamics.mechanism", "toolbox"),
            ("toolbox.dynamics.model", "derivation"), ("toolbox.dynamics.model", "toolbox"),
            # the checks' sympy and models where they run: a warm report reads their verdicts
            ("toolbox.dynamics.checks", "sympy"), ("toolbox.dynamics.checks", "derivation"),
            ("toolbox.dynamics.checks", "toolbox"),
            ("toolbox.dynamics.mechanism_checks", "sympy"),
            ("toolbox.dynamics.mechanism_checks", "derivation"),
            ("toolbox.dynamics.mechanism_checks", "toolbox"),
            # a described mechanism's MuJoCo layout evaluates its expressions where it is made
            ("toolbox.dynamics.mujoco_mechanism", "derivation"),
            # the version is read from the package metadata on first use, not by `--help`
            ("toolbox", "importlib"),
            # the installed controllers' entry points are read only for a name not built in
            ("toolbox.controllers", "importlib"),
            # a version no dist-info folder's name gives (an egg, a zip) from the metadata
            ("toolbox.storage.provenance", "importlib")}  # fmt: skip


def _modules() -> dict[str, Path]:
    """``{dotted name without the fivebar_smc prefix: path}`` for every module."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _part(module: str) -> str:
    """The layer a module belongs to: the longest key of :data:`ALLOWED` it falls under."""
    for key in sorted(ALLOWED, key=len, reverse=True):
        if module == key or module.startswith(key + "."):
            return key
    raise AssertionError(f"{module}: in no layer")


def _imports(module: str, path: Path) -> list[tuple[str, int, bool]]:
    """``(imported module of ours, line, inside a function)`` for every import in ``path``;
    bare top-level names (``toolbox.x``) are returned as ``"BARE:toolbox.x"``."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    package = module.split(".") if is_pkg else module.split(".")[:-1]
    found = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inside = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            if isinstance(child, ast.Import):
                for alias in child.names:
                    found.append((alias.name, child.lineno, in_function))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package[: len(package) - child.level + 1]
                    target = "fivebar_smc." + ".".join(
                        [*base, child.module] if child.module else base
                    )
                else:
                    target = child.module or ""
                # ``from . import x`` may name a module: keep each name, _resolve trims it.
                for alias in child.names:
                    found.append((f"{target}.{alias.name}", child.lineno, in_function))
            visit(child, inside)

    visit(tree, False)
    out = []
    for name, line, inner in found:
        top = name.split(".")[0]
        if name.startswith("fivebar_smc."):
            out.append((name.removeprefix("fivebar_smc."), line, inner))
        elif top in PACKAGES:
            out.append((f"BARE:{name}", line, inner))
        elif inner:
            out.append((f"EXTERNAL:{name}", line, inner))
    return out


def _resolve(name: str) -> str:
    """The module an import refers to (``from .x import f`` names ``x``, or ``f`` if a module)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name


GRAPH = {
    m: {(_resolve(n), line, inner) for n, line, inner in _imports(m, p) if ":" not in n}
    for m, p in MODULES.items()
}


def test_every_module_is_in_a_layer():
    for m in MODULES:
        _part(m)


def test_no_import_by_the_bare_names():
    bad = [f"{MODULES[m].relative_to(ROOT)}:{line}: {n}"
           for m, p in MODULES.items() for n, line, _ in _imports(m, p) if n.startswith("BARE:")]  # fmt: skip
    assert not bad, "\n".join(bad)


def test_imports_point_one_way():
    bad = []
    for m, deps in GRAPH.items():
        part = _part(m)
        for dep, line, _ in deps:
            other = _part(dep)
            if other != part and other not in ALLOWED[part]:
                bad.append(f"{MODULES[m].relative_to(ROOT)}:{line}: {part} imports {dep} ({other})")
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    edges = {m: {d for d, _, _ in deps if d != m} for m, deps in GRAPH.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(edges[m]):
            # A package's __init__ is loaded before its submodules; an import of the package
            # from inside it is not an edge.
            if m.startswith(d + "."):
                continue
            if state.get(d) == 1:
                cycle = [*stack[stack.index(d) :], d]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)


def test_imports_inside_functions_only_for_optional_dependencies_and_cli_start_up():
    bad = []
    for m, p in MODULES.items():
        if m == "toolbox.app.cli" or m.startswith("toolbox.app.cli."):
            continue  # CLI start-up: `fivebar-smc --help` loads nothing it does not need
        if m == "toolbox.sim.experiment":
            continue  # a planned run builds nothing: the setup is imported where a run is built
        for name, line, inner in _imports(m, p):
            top = name.removeprefix("EXTERNAL:").split(".")[0]
            if inner and top not in OPTIONAL and (m, top) not in START_UP:
                bad.append(f"{p.relative_to(ROOT)}:{line}: {name}")
    assert not bad, "\n".join(bad)


def test_app_is_imported_by_no_one():
    bad = [f"{m} imports {d}" for m, deps in GRAPH.items() for d, _, _ in deps
           if _part(d) == "toolbox.app" and _part(m) not in ("toolbox.app", "toolbox.__main__")]  # fmt: skip
    assert not bad


def _matplotlib_imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every ``import matplotlib...`` and ``from matplotlib... import``
    in ``path``, inside functions too."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        else:
            continue
        found += [(node.lineno, n) for n in names if n.split(".")[0] == "matplotlib"]
    return found


def test_only_the_app_imports_matplotlib():
    # Results and analyses return data; figures are built in the app (toolbox/app/figures.py),
    # so a user who never plots never loads matplotlib.
    bad = [f"{p.relative_to(ROOT)}:{line}: {name}" for m, p in MODULES.items()
           if _part(m) != "toolbox.app" for line, name in _matplotlib_imports(p)]  # fmt: skip
    assert not bad, "\n".join(bad)
    assert _matplotlib_imports(MODULES["toolbox.app.figures"])  # the scan sees an import


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True,
                          timeout=300)  # fmt: skip


def test_nothing_is_installed_under_the_bare_names(tmp_path):
    for name in PACKAGES:
        r = _run(f"import {name}", tmp_path)
        assert r.returncode != 0 and "ModuleNotFoundError" in r.stderr, (name, r.stderr)


def test_public_names_resolve_lazily(tmp_path):
    # Importing a package loads none of its modules; every name in __all__ then resolves,
    # to the object itself (not a module of the same name).
    code = """
import sys, types
import fivebar_smc.toolbox as t, fivebar_smc.analysis as a, fivebar_smc.derivation as d
heavy = [m for m in ("casadi", "sympy", "matplotlib", "scipy", "control") if m in sys.modules]
assert not heavy, heavy
for pkg in (t, a, d):
    for name in pkg.__all__:
        obj = getattr(pkg, name)
        assert not isinstance(obj, types.ModuleType), (pkg.__name__, name)
import fivebar_smc.analysis.summary  # loads the metric modules; the functions stay functions
from fivebar_smc.analysis import chattering, sliding_dynamics
assert callable(chattering) and callable(sliding_dynamics)
assert t.__version__[0].isdigit()
"""
    r = _run(code, tmp_path)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("package", PACKAGES)
def test_public_api_is_curated(package):
    import importlib

    mod = importlib.import_module(f"fivebar_smc.{package}")
    assert mod.__all__ and len(mod.__all__) == len(set(mod.__all__))
    assert all(not n.startswith("_") or n == "__version__" for n in mod.__all__)


def test_nothing_runs_the_packages_by_their_bare_names():
    # Running the bare package from the repository root would import the source folder under
    # its bare name: it runs, but not as a user's installed copy does.
    pattern = re.compile(
        r"""["']-m["'],\s*["'](toolbox|analysis|derivation)\b|-m (toolbox|analysis|derivation)\b"""
    )
    files = [*sorted((ROOT / "tests").rglob("*.py")), *MODULES.values(), ROOT / "README.md",
             *sorted((ROOT / "docs").rglob("*.md")), ROOT / ".ci" / "run"]  # fmt: skip
    bad = [f"{p.relative_to(ROOT)}:{i}" for p in files
           for i, line in enumerate(p.read_text().splitlines(), 1)
           if pattern.search(line) and "|-m (toolbox" not in line]  # fmt: skip
    assert not bad, bad


@pytest.mark.slow
def test_the_wheel_installs_one_namespace_and_nothing_under_the_bare_names(tmp_path):
    # What a user gets from `pip install fivebar-smc`: every module under fivebar_smc/, which
    # has no __init__.py (a namespace), the C driver as package data, no bare top-level names.
    import zipfile

    # Built from a copy of the tracked files, so no build/ folder appears in the checkout.
    src = tmp_path / "src"
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True,
                           check=True).stdout.split()  # fmt: skip
    for name in files:
        if (ROOT / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp_path), str(src)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = tmp_path.glob("fivebar_smc-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    extra = tops - {"fivebar_smc"}
    assert len(extra) == 1 and extra.pop().endswith(".dist-info"), tops
    assert "fivebar_smc/__init__.py" not in names
    assert "fivebar_smc/toolbox/codegen/c/rollout_driver.c" in names
    for name in MODULES:
        path = name.replace(".", "/")
        assert f"fivebar_smc/{path}.py" in names or f"fivebar_smc/{path}/__init__.py" in names, name


#: The longest a function may be, its docstring included (a longer one holds several steps
#: that deserve names of their own).
MAX_FUNCTION_LINES = 100


def test_no_function_is_longer_than_a_page():
    long = []
    for path in MODULES.values():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(
                        f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {lines} lines"
                    )
    assert not long, "\n".join(long)


def test_the_code_generation_layer_knows_no_robots():
    # codegen sits below dynamics: CasADi functions in, compiled rollouts out (DESIGN §2).
    bad = [f"{m} imports {d}" for m, deps in GRAPH.items() if _part(m) == "toolbox.codegen"
           for d, _, _ in deps if _part(d) not in ("toolbox.codegen", "toolbox.storage",
                                                   "toolbox.errors")]  # fmt: skip
    assert not bad, bad
