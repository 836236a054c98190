"""The gallery's scripts (``examples/``) are in sphinx-gallery's format and script with the
public API only.

The docs build in CI runs every script and embeds its figures, with warnings as errors, so
a script that fails fails the build; running them here too would run them twice. What the
build does not check is checked here, quickly: a title and a paragraph for the gallery's
page, cells a reader can follow, a figure, and imports of public names only, so that a
reader who copies a script copies nothing that may move.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
SCRIPTS = sorted(EXAMPLES.glob("plot_*.py"))
#: The widest code line the site's column shows without a scroll bar (examples/ruff.toml
#: formats to it; comments and strings are left to this check).
CODE_COLUMNS = 72
#: Modules a script may import from although they have no ``__all__``, and why.
DOCUMENTED_MODULES: dict[str, set[str]] = {}


def _rst_title(text: str) -> tuple[str, list[str]]:
    """The title of an RST text that starts with one (over an underline of ``=``), and the
    lines after it."""
    lines = text.strip().splitlines()
    assert len(lines) >= 3, "needs a title, its underline and a paragraph"
    title, underline = lines[0].strip(), lines[1].strip()
    assert title, "the first line is the title"
    assert set(underline) == {"="} and len(underline) >= len(title), (
        f"the title {title!r} needs an underline of '=' at least as long"
    )
    return title, lines[2:]


def test_the_gallery_has_its_scripts_and_its_page():
    assert len(SCRIPTS) >= 6, [p.name for p in SCRIPTS]
    _, rest = _rst_title((EXAMPLES / "README.txt").read_text())
    assert any(line.strip() for line in rest), "README.txt needs a paragraph under its title"


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_a_script_is_a_gallery_page(path):
    source = path.read_text()
    tree = ast.parse(source)
    doc = ast.get_docstring(tree)
    assert doc, f"{path.name}: needs a module docstring with an RST title"
    _, rest = _rst_title(doc)
    assert any(line.strip() for line in rest), f"{path.name}: a paragraph under the title"
    lines = source.splitlines()
    cells = [i for i, line in enumerate(lines) if line.strip() == "# %%"]
    assert len(cells) >= 2, f"{path.name}: code cells separated by '# %%' blocks"
    for i in cells:  # each cell opens with text for the reader, in RST comments
        assert i + 1 < len(lines) and lines[i + 1].startswith("# ") and lines[i + 1][2:].strip(), (
            f"{path.name}:{i + 2}: a '# %%' block starts with a comment of text"
        )
    calls = {
        node.func.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
    }
    assert calls & {"subplots", "figure"}, f"{path.name}: draws no matplotlib figure"


def _code_lines(path: Path) -> list[tuple[int, str]]:
    """``(number, line)`` of the lines the site shows as code: all but the docstring and
    the text blocks (a ``# %%`` line and the comment lines after it)."""
    source = path.read_text()
    doc_end = ast.parse(source).body[0].end_lineno
    out, text = [], False
    for number, line in enumerate(source.splitlines(), 1):
        if line.strip() == "# %%":
            text = True
        elif not (text and line.startswith("#")):
            text = False
            if number > doc_end:
                out.append((number, line))
    return out


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_a_script_s_code_fits_the_page(path):
    wide = [f"{path.name}:{n}: {len(line)} columns" for n, line in _code_lines(path)
            if len(line) > CODE_COLUMNS]  # fmt: skip
    assert not wide, wide


def test_the_width_check_sees_code_and_not_text(tmp_path):
    script = tmp_path / "plot_x.py"
    script.write_text('"""T\n=\n\np\n"""\n\n# %%\n# text\nx = 1  # code\n# code too\n')
    assert _code_lines(script) == [(6, ""), (9, "x = 1  # code"), (10, "# code too")]


def _imports(path: Path) -> list[tuple[int, str, str | None]]:
    """``(line, module, name)`` of every import of ours; ``name`` None for ``import x``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("fivebar_smc"):
            out += [(node.lineno, node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [
                (node.lineno, a.name, None) for a in node.names if a.name.startswith("fivebar_smc")
            ]
    return out


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_a_script_imports_only_public_names(path):
    imports = _imports(path)
    assert imports, f"{path.name}: uses nothing of the toolbox"
    bad = []
    for line, module, name in imports:
        where = f"{path.name}:{line}: {module}"
        if name is None:
            bad.append(f"{where}: import names from the package (from {module} import ...)")
            continue
        public = getattr(importlib.import_module(module), "__all__", None)
        allowed = DOCUMENTED_MODULES.get(module, set()) if public is None else set(public)
        if name not in allowed:
            bad.append(f"{where}: {name} is not among its public names")
    assert not bad, bad


def test_the_public_check_refuses_a_private_import(tmp_path):
    # The check above can fail for the right reason: a module path and a name not exported.
    script = tmp_path / "plot_bad.py"
    script.write_text(
        "from fivebar_smc.toolbox.sim.experiment import run_prepared\n"
        "from fivebar_smc.toolbox import make_controller\n"
        "import fivebar_smc.analysis\n"
    )
    found = _imports(script)
    assert found == [
        (1, "fivebar_smc.toolbox.sim.experiment", "run_prepared"),
        (2, "fivebar_smc.toolbox", "make_controller"),
        (3, "fivebar_smc.analysis", None),
    ]
    with pytest.raises(AssertionError, match="run_prepared is not among its public names"):
        test_a_script_imports_only_public_names(script)
