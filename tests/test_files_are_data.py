"""Nothing in the package turns text into running code (issue: files from elsewhere are data).

Every module's source is read as an AST, so calls inside functions count too. Text from a
file, a record or the command line reaches sympy only through the expression grammar
(``derivation/expressions.py``), which builds expressions itself.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("derivation", "analysis", "toolbox")

#: Calls that evaluate text or unpickle bytes, by the name they are called with.
FORBIDDEN_CALLS = {
    "sympify": "evaluates text as Python",
    "S": "sympy.S(text) is sympify",
    "parse_expr": "evaluates text as Python",
    "eval": "evaluates text as Python",
    "exec": "runs text as Python",
    "__import__": "imports a module named by text",
    "literal_eval": "not needed: TOML and JSON readers parse data",
}
#: Modules whose loading functions run code hidden in the bytes.
FORBIDDEN_MODULES = {"pickle", "cPickle", "dill", "cloudpickle", "marshal", "shelve", "yaml"}

#: The only exceptions, each with why it is safe.
ALLOWED = {
    # The bench's numba and JAX peers compile Python source that peer_algebra prints itself
    # from the derived sympy expressions (printer.doprint of our own objects); no outside
    # text reaches it.
    ("toolbox/interop/numba_loop.py", "exec"),
    ("toolbox/interop/jax_loop.py", "exec"),
}


def _modules():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def _called_name(call: ast.Call) -> str | None:
    func = call.func
    if isinstance(func, ast.Name):
        return func.id
    if isinstance(func, ast.Attribute):
        return func.attr
    return None


def _findings(source: str, rel: str) -> list[str]:
    """What in ``source`` (the module at ``rel``, relative to the repository) breaks the rules."""
    tree = ast.parse(source, filename=rel)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            name = _called_name(node)
            if name in FORBIDDEN_CALLS and (rel, name) not in ALLOWED:
                found.append(f"{rel}:{node.lineno}: {name}() {FORBIDDEN_CALLS[name]}")
            if name == "import_module" and rel != "toolbox/controllers/__init__.py":
                found.append(f"{rel}:{node.lineno}: import_module() outside the controller "
                             "registry (which imports only what the user allowed)")  # fmt: skip
            if name == "load" and isinstance(node.func, ast.Attribute):
                owner = node.func.value
                if isinstance(owner, ast.Name) and owner.id in ("np", "numpy"):
                    pickle = [k for k in node.keywords if k.arg == "allow_pickle"]
                    if not pickle or not (
                        isinstance(pickle[0].value, ast.Constant) and pickle[0].value.value is False
                    ):
                        found.append(f"{rel}:{node.lineno}: np.load without allow_pickle=False")
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
            for name in names:
                if name and name.split(".")[0] in FORBIDDEN_MODULES:
                    found.append(f"{rel}:{node.lineno}: imports {name}")
    return found


def test_no_module_evaluates_text_or_unpickles():
    found = [f for path in _modules()
             for f in _findings(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))]  # fmt: skip
    assert not found, "\n".join(found)


@pytest.mark.parametrize(
    "source, what",
    [
        ("import sympy as sp\nsp.sympify(text)", "sympify"),
        ("from sympy import S\nS(text)", "S()"),
        ("eval(text)", "eval"),
        ("exec(text)", "exec"),
        ("import pickle\npickle.loads(b)", "imports pickle"),
        ("import numpy as np\nnp.load(path)", "allow_pickle"),
        ("import numpy as np\nnp.load(path, allow_pickle=True)", "allow_pickle"),
        ("import importlib\nimportlib.import_module(name)", "import_module"),
    ],
)
def test_the_scan_finds_each_kind(source, what):
    # The scan is only as good as what it catches: each forbidden form, in a module of ours.
    found = _findings(source, "toolbox/sim/planted.py")
    assert any(what in f for f in found), found
