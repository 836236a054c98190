"""The README's Python examples run as written, as a user's script would run them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


#: The one command that builds the documentation site (the README names it; CI runs it).
DOCS_BUILD = (
    '.venv/bin/pip install -e ".[docs]" && '
    ".venv/bin/python -m sphinx -W --keep-going -b html docs docs/_build/html"
)


def test_ci_installs_as_the_readme_says():
    # The README's first command is CI's: the same extras (with `bench`, so that the numba
    # and JAX ports' tests run in CI rather than skip); then, after the tests, the site's
    # build adds the `docs` extra.
    first = re.search(r"```bash\n(.*?)\n", README.read_text()).group(1)
    installs = [line for line in (ROOT / ".ci" / "run").read_text().splitlines()
                if "pip install" in line and not line.startswith("#")]  # fmt: skip
    assert installs == [first, DOCS_BUILD]
    assert '".[test,bench]"' in first


def test_ci_builds_the_site_after_the_tests_and_checks_it():
    ci = _ci_commands()
    assert ci.index(DOCS_BUILD) > ci.index(".venv/bin/python -m pytest -q")
    after = ci[ci.index(DOCS_BUILD) + 1 :]
    assert after == [
        ".venv/bin/python docs/_ext/runnable_blocks.py docs",
        ".venv/bin/python docs/_ext/internal_links.py docs/_build/html",
    ]


def test_readme_has_examples():
    assert len(BLOCKS) >= 3


def test_readme_examples_use_the_public_api_only():
    # Module paths may move; the packages' __all__ is the contract.
    allowed = {"fivebar_smc.toolbox", "fivebar_smc.analysis", "fivebar_smc.derivation"}
    for block in BLOCKS:
        for module in re.findall(r"^from (fivebar_smc\S*) import", block, flags=re.M):
            assert module in allowed, module


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs_beside_the_users_own_modules(index, tmp_path):
    # A user's script folder with its own analysis.py, toolbox.py and derivation.py: the
    # example must import ours, never theirs (theirs fail loudly if imported).
    for name in ("analysis", "toolbox", "derivation"):
        (tmp_path / f"{name}.py").write_text(
            f"raise RuntimeError('the user\\'s own {name}.py was imported')\n"
        )
    script = tmp_path / "example.py"
    script.write_text(BLOCKS[index])
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]


# --------------------------------------------------------------------------- the commands
CI = README.parent / ".ci" / "run"
COMMANDS = [
    line.strip()
    for block in re.findall(r"```bash\n(.*?)```", README.read_text(), flags=re.S)
    for line in block.splitlines()
    if line.strip()
]


def _ci_commands() -> list[str]:
    return [line.strip() for line in CI.read_text().splitlines()
            if line.strip() and not line.lstrip().startswith("#")]  # fmt: skip


def test_the_readme_gives_a_quick_test_command_and_a_full_one():
    tests = [c for c in COMMANDS if " -m pytest" in c]
    assert tests == [
        '.venv/bin/python -m pytest -q -m "not slow"',
        ".venv/bin/python -m pytest -q",
    ]


def test_ci_runs_the_readme_s_install_and_full_test_commands_and_deselects_nothing():
    ci = _ci_commands()
    install = next(c for c in COMMANDS if "pip install" in c)
    assert install in ci
    full = ".venv/bin/python -m pytest -q"
    assert full in COMMANDS and full in ci
    # Nothing is dropped from CI: no test run there selects by mark, keyword or path.
    assert [c for c in ci if " -m pytest" in c] == [full]


def test_the_quick_command_deselects_a_marker_the_suite_declares():
    import tomllib

    pyproject = tomllib.loads((README.parent / "pyproject.toml").read_text())
    markers = pyproject["tool"]["pytest"]["ini_options"]["markers"]
    assert "--strict-markers" in pyproject["tool"]["pytest"]["ini_options"]["addopts"]
    assert any(m.startswith("slow:") for m in markers)
