"""Sphinx configuration of the fivebar-smc documentation site (DESIGN §19).

Build with ``python -m sphinx -W --keep-going -b html docs docs/_build/html`` after
``pip install -e ".[docs]"``. What the build generates lives in gitignored folders:
``api/generated/`` (autosummary) and ``auto_examples/`` (sphinx-gallery).
"""

from __future__ import annotations

import os
import sys
from importlib.metadata import version as _version
from pathlib import Path

# The gallery's figures are files, never windows; set before any example imports pyplot.
os.environ.setdefault("MPLBACKEND", "Agg")

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))  # the site's own extensions (cli_reference)

project = "fivebar-smc"
author = "fivebar-smc contributors"
copyright = "fivebar-smc contributors"
# One place for the version: pyproject.toml, read back from the installed package.
release = _version("fivebar-smc")
version = ".".join(release.split(".")[:2])

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "cli_reference",
    "public_constants",
    "module_notes",
    "public_xrefs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "**/.ipynb_checkpoints", "auto_examples/*.ipynb"]
templates_path = ["_templates"]
# A fence without a language is text (the design notes' folder trees, TOML in docstrings):
# guessing Python colours words like "in" and "else" in prose.
highlight_language = "text"

# Unresolved Python references stay plain text (type names in docstrings such as ``ndarray``
# or ``casadi.SX`` have no target without intersphinx, and there is no network for it), but
# every other warning, an unresolved page link included, fails the -W build.
nitpicky = False

# --------------------------------------------------------------------------- MyST
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath", "amsmath"]
# design.md's "§6"-style links point at headings: anchors for levels 1-3.
myst_heading_anchors = 3

# --------------------------------------------------------------------------- API
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"member-order": "bysource"}
# The signature of a dataclass with thirty fields is unreadable in the heading; the
# parameters are listed (with units) in the docstring instead.
autodoc_class_signature = "separated"
autodoc_typehints = "none"
autodoc_preserve_defaults = True

numpydoc_show_class_members = True
numpydoc_show_inherited_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False

# --------------------------------------------------------------------------- gallery
sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "examples"),
    "gallery_dirs": str(HERE / "auto_examples"),
    "filename_pattern": r".*\.py$",  # every example runs, not only plot_*.py
    "ignore_pattern": r"(^|/)_",  # helpers the examples import
    "image_scrapers": ("matplotlib",),
    "abort_on_example_error": False,
    "only_warn_on_example_error": False,  # a failing example is a build error (with -W)
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "write_computation_times": True,
    "show_memory": False,
    "plot_gallery": "True",
}

# --------------------------------------------------------------------------- HTML
html_theme = "pydata_sphinx_theme"
html_title = f"fivebar-smc {release}"
html_theme_options = {
    "navbar_align": "left",
    "header_links_before_dropdown": 7,
    "show_toc_level": 2,
    "navigation_with_keys": False,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
# An example's page is its code and output at full width: the gallery's index and each
# page's Previous/Next links navigate between examples.
# Pages without sections of their own (the design notes, the CLI reference) have no section
# navigation to show either.
html_sidebars = {"auto_examples/*": [], "index": [], "cli": [], "design": [], "benchmarks": [],
                 "changelog": []}  # fmt: skip
html_show_sourcelink = False
html_static_path = ["_static"]
html_css_files = ["fivebar.css"]

# --------------------------------------------------------------------------- linkcheck
# No network here: the link check is of internal links (pages, anchors) only.
linkcheck_ignore = [r"https?://.*", r"mailto:.*"]
linkcheck_anchors = True


# --------------------------------------------------------------------------- bases
def _public(bases: list) -> list:
    """Each private base replaced by its own bases, recursively (``_IFOTSMCBase`` by
    ``Controller``); ``object`` left out: it tells a reader nothing."""
    out = []
    for b in bases:
        for c in _public(list(b.__bases__)) if b.__name__.startswith("_") else [b]:
            if c is not object and c not in out:
                out.append(c)
    return out


def _public_bases(app, name, obj, options, bases) -> None:
    """A class page names the bases a reader can look up."""
    bases[:] = _public(list(bases))


def _drop_empty_bases(app, doctree) -> None:
    """autodoc writes "Bases:" even when no base is left to name; drop that line."""
    from docutils import nodes

    for paragraph in list(doctree.findall(nodes.paragraph)):
        if paragraph.astext().strip() == "Bases:":
            paragraph.parent.remove(paragraph)


def setup(app) -> None:
    app.connect("autodoc-process-bases", _public_bases)
    app.connect("doctree-read", _drop_empty_bases)
