"""The API reference lists every public name, and the pages users read first say everything.

``docs/api/index.md`` is written by hand (grouped like python-control's reference), so a
name added to ``fivebar_smc.toolbox.__all__`` must be added there too; this test says so.
"""

from __future__ import annotations

import pytest

pytest.importorskip(
    "sphinx", reason='the site\'s tests need the docs extra: pip install -e ".[docs]"'
)

import dataclasses
import inspect
import re

from numpydoc.docscrape import ClassDoc
from site_extensions import DOCS

import fivebar_smc.analysis as analysis
import fivebar_smc.derivation as derivation
import fivebar_smc.toolbox as toolbox
from fivebar_smc.toolbox import ControlContext, SimulationResult, Trajectory

#: Each public namespace and the reference page that lists it.
PAGES = {toolbox: DOCS / "api" / "index.md", analysis: DOCS / "api" / "analysis.md",
         derivation: DOCS / "api" / "derivation.md"}  # fmt: skip


def _listed(page) -> list[str]:
    """The names of the page's autosummary tables, in order."""
    names = []
    for table in re.findall(r"\.\. autosummary::\n((?:   .*\n|\n)+)", page.read_text()):
        names += [line.strip() for line in table.splitlines()
                  if line.strip() and not line.strip().startswith(":")]  # fmt: skip
    return names


@pytest.mark.parametrize("package", PAGES, ids=lambda p: p.__name__)
def test_every_public_name_is_in_the_reference_once(package):
    page = PAGES[package]
    listed = _listed(page)
    public = set(package.__all__) - {"__version__"}
    assert sorted(public - set(listed)) == [], f"add these to {page.name}"
    assert sorted(set(listed) - public) == [], f"not in {package.__name__}.__all__"
    assert len(listed) == len(set(listed)), "listed twice"
    assert f".. currentmodule:: {package.__name__}" in page.read_text()


def test_the_version_is_named():
    assert "__version__" in PAGES[toolbox].read_text()


def _attributes(cls) -> dict[str, str]:
    """Attribute name -> its type and description, from the numpydoc Attributes section
    (a line ``a, b : T`` documents both)."""
    out = {}
    for entry in ClassDoc(cls, config={"show_class_members": False})["Attributes"]:
        for name in entry.name.split(","):
            out[name.strip()] = entry.type + " " + " ".join(entry.desc)
    return out


def _fields_and_properties(cls) -> set[str]:
    names = {f.name for f in dataclasses.fields(cls)}
    return names | {
        n for n, v in inspect.getmembers(cls) if isinstance(v, property | type(SimulationResult.e))
    }


@pytest.mark.parametrize("cls", [SimulationResult, ControlContext])
def test_every_attribute_and_property_is_documented(cls):
    documented = _attributes(cls)
    assert sorted(_fields_and_properties(cls) - set(documented)) == []
    for name, text in documented.items():
        if "ndarray" in text or "SX" in text:
            assert "shape (" in text, f"{cls.__name__}.{name}: no shape"


@pytest.mark.parametrize("cls", [SimulationResult, ControlContext])
def test_the_errors_sign_and_units_are_stated(cls):
    documented = _attributes(cls)
    assert "theta - theta_d" in documented["e"] and "(rad)" in documented["e"]
    for name in ("theta", "theta_d", "t"):
        assert re.search(r"\((rad|s)\b", documented[name]), name
    if cls is ControlContext:
        assert "dtheta - dtheta_d" in documented["de"] and "(rad/s)" in documented["de"]


def test_the_figure_eight_size_is_half_widths():
    doc = " ".join(_attributes(Trajectory)["size_m"].split())
    assert "half-widths" in doc and "2 a" in doc and "(m)" in doc
