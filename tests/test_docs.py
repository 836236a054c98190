"""Docs that run and say what they should: doctests, documented parameters, design citations."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import re
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("fivebar_smc.derivation", "fivebar_smc.analysis", "fivebar_smc.toolbox")


def _module_names() -> list[str]:
    names = []
    for pkg in PACKAGES:
        names.append(pkg)
        mod = importlib.import_module(pkg)
        for info in pkgutil.walk_packages(mod.__path__, pkg + "."):
            if not info.name.endswith("__main__"):
                names.append(info.name)
    return names


MODULES = _module_names()


# --------------------------------------------------------------------------- doctests
# pytest's own --doctest-modules would import the mapped folders by their paths, under the
# bare names (toolbox.sim.result ...), a second copy of every module; the installed modules
# are run here instead, with the same finder and flags.
@pytest.mark.parametrize("name", MODULES)
def test_doctests(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # examples may write files
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for test in finder.find(module, name, globs={}):
            runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


def test_the_public_packages_have_examples():
    # The doctests above must not pass by finding nothing.
    finder = doctest.DocTestFinder(exclude_empty=True)
    for pkg in PACKAGES:
        examples = sum(len(t.examples) for t in finder.find(importlib.import_module(pkg)))
        assert examples > 0, pkg


# --------------------------------------------------------------------------- numpydoc
def _documented(doc: str, section: str) -> set[str]:
    """Names listed in a numpydoc section (``name : type`` or ``a, b : type`` lines)."""
    m = re.search(
        rf"^([ \t]*){section}\n[ \t]*-+\n(.*?)(?=^[ \t]*\w[\w ]*\n[ \t]*-{{3,}}\n|\Z)",
        doc,
        re.M | re.S,
    )
    if not m:
        return set()
    indent = len(m.group(1))
    names = set()
    for line in m.group(2).splitlines():
        if line.strip() and len(line) - len(line.lstrip()) == indent:
            head = line.strip().split(" : ")[0]
            for part in head.split(","):
                names.add(part.strip().lstrip("*"))
    return names


def _public_objects():
    for pkg in PACKAGES:
        mod = importlib.import_module(pkg)
        for name in mod.__all__:
            obj = getattr(mod, name)
            if inspect.isfunction(obj) or inspect.isclass(obj):
                yield f"{pkg}.{name}", obj


PUBLIC = dict(_public_objects())


@pytest.mark.parametrize("name", sorted(PUBLIC))
def test_every_public_parameter_is_documented(name):
    obj = PUBLIC[name]
    doc = inspect.getdoc(obj)
    assert doc, f"{name} has no docstring"
    if inspect.isclass(obj) and issubclass(obj, BaseException | Warning):
        return  # an error's parameters are its message (and the attributes it documents)
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return
    params = [p for n, p in sig.parameters.items() if n not in ("self", "cls")]
    wanted = {p.name for p in params if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
    wanted |= {p.name for p in params if p.kind is p.VAR_KEYWORD and p.name != "kwargs"}
    if not wanted:
        return
    listed = _documented(doc, "Parameters") | _documented(doc, "Attributes")
    missing = sorted(n for n in wanted if n not in listed)
    assert not missing, f"{name}: undocumented parameter(s) {missing}"


@pytest.mark.parametrize("name", sorted(n for n, o in PUBLIC.items() if inspect.isfunction(o)))
def test_public_functions_take_options_by_keyword(name):
    # At most three positional parameters; the rest are keyword-only.
    sig = inspect.signature(PUBLIC[name])
    positional = [p for p in sig.parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]  # fmt: skip
    assert len(positional) <= 3, f"{name}: {len(positional)} positional parameters"


# --------------------------------------------------------------------------- design notes
DESIGN = ROOT / "docs" / "design.md"
CITATION = re.compile(r"DESIGN\s*§\s*(\d+)")


def _cited_files() -> list[Path]:
    files = [ROOT / "README.md", *sorted((ROOT / "reports").glob("*.md")),
             *sorted((ROOT / "docs").rglob("*.md"))]  # fmt: skip
    for pkg in ("derivation", "analysis", "toolbox"):
        files += sorted((ROOT / pkg).rglob("*.py"))
    return files


def test_every_cited_design_section_exists():
    sections = set(re.findall(r"^## (\d+)\. \S", DESIGN.read_text(), flags=re.M))
    assert {"1", "2", "5", "8", "9"} <= sections  # the notes are there at all
    cited = {}
    for path in _cited_files():
        for number in CITATION.findall(path.read_text()):
            cited.setdefault(number, []).append(path.relative_to(ROOT).as_posix())
    assert cited, "no DESIGN § citation found: the test would prove nothing"
    missing = {n: sorted(set(f)) for n, f in cited.items() if n not in sections}
    assert not missing, f"cited sections absent from docs/design.md: {missing}"


def test_license_matches_the_package_metadata():
    import tomllib

    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["license"]["text"]
    text = (ROOT / "LICENSE").read_text()
    assert declared == "MIT" and text.startswith("MIT License")
    assert "Permission is hereby granted, free of charge" in text


def test_design_section_2_lists_every_module():
    # DESIGN §2's table has a row for every module (a row may group several of one package).
    import re

    root = Path(__file__).resolve().parent.parent
    text = (root / "docs" / "design.md").read_text()
    section = text[text.index("## 2. Layout") : text.index("\n## 3.")]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    missing = []
    for folder in ("derivation", "analysis", "toolbox"):
        for path in sorted((root / folder).rglob("*.py")):
            parts = path.relative_to(root / folder).with_suffix("").parts
            if parts[-1] == "__init__":
                continue  # a package's API (its modules are listed) or an empty package file
            stem = parts[-1]
            where = "/".join(parts[:-1])  # "" for a top-level module of the folder
            word = re.compile(rf"(^|[`/ (,]){re.escape(stem)}([`/ ),]|$)")
            if not any(
                word.search(r) and (not where or f"{where}/" in r.split("|")[1]) for r in rows
            ):
                missing.append(f"{folder}/{'/'.join(parts)}.py")
    assert not missing, f"DESIGN §2 does not list: {missing}"
