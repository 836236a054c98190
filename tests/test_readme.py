"""The README's commands are CI's: its install line and its two test commands (its Python
examples moved to the user guide, whose runnable blocks tests/test_guide.py runs)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"


#: The one command that builds the documentation site (the README names it; CI runs it).
DOCS_BUILD = (
    '.venv/bin/pip install -e ".[docs]" && '
    ".venv/bin/python -m sphinx -W --keep-going -b html docs docs/_build/html"
)


def test_ci_installs_as_the_readme_says():
    # The README's first command is CI's first install: the same extras (with `bench`, so
    # that the numba and JAX ports' tests run in CI rather than skip). The only later install
    # is the site's build, which adds `.[docs]` to that environment after the tests.
    first = re.search(r"```bash\n(.*?)\n", README.read_text()).group(1)
    installs = [line for line in (ROOT / ".ci" / "run").read_text().splitlines()
                if "pip install" in line and not line.startswith("#")]  # fmt: skip
    assert installs == [first, DOCS_BUILD]
    assert '".[test,bench]"' in first


def test_ci_builds_and_checks_the_site_then_runs_every_test():
    # The site first: its docs extra is then installed for the tests of its extensions, which
    # skip (and say so) where it is not.
    ci = _ci_commands()
    at = ci.index(DOCS_BUILD)
    assert ci[at + 1 :] == [
        ".venv/bin/python docs/_ext/runnable_blocks.py docs",
        ".venv/bin/python docs/_ext/internal_links.py docs/_build/html",
        ".venv/bin/python -m pytest -q -n 2",
    ]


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
        '.venv/bin/python -m pytest -q -m "not slow" -n 2',
        ".venv/bin/python -m pytest -q -n 2",
    ]


def test_ci_runs_the_readme_s_install_and_full_test_commands_and_deselects_nothing():
    ci = _ci_commands()
    install = next(c for c in COMMANDS if "pip install" in c)
    assert install in ci
    full = ".venv/bin/python -m pytest -q -n 2"
    assert full in COMMANDS and full in ci
    # Nothing is dropped from CI: no test run there selects by mark, keyword or path.
    assert [c for c in ci if " -m pytest" in c] == [full]


def test_the_quick_command_deselects_a_marker_the_suite_declares():
    import tomllib

    pyproject = tomllib.loads((README.parent / "pyproject.toml").read_text())
    markers = pyproject["tool"]["pytest"]["ini_options"]["markers"]
    assert "--strict-markers" in pyproject["tool"]["pytest"]["ini_options"]["addopts"]
    assert any(m.startswith("slow:") for m in markers)


# --------------------------------------------------------------------------- the front door


def test_the_readme_names_the_one_command_that_builds_the_site():
    # The command CI builds the site with (warnings as errors), given once, in a bash block.
    assert COMMANDS.count(DOCS_BUILD) == 1


def test_the_readme_is_a_front_door():
    # Short, with one figure that exists, and links to guide pages that exist: the rest of
    # what it held lives in the user guide (docs/guide/) and the design notes.
    text = README.read_text()
    assert len(text.splitlines()) <= 150
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(figures) == 1 and (ROOT / figures[0]).is_file()
    pages = set(re.findall(r"\]\((docs/guide/[\w-]+\.md)\)", text))
    assert {f"docs/guide/{p}.md" for p in ("index", "install", "main-job", "mechanism",
                                           "controller", "analysis", "sweeps", "real-robot",
                                           "export")} <= pages  # fmt: skip
    assert all((ROOT / p).is_file() for p in pages)
