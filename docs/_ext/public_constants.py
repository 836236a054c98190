"""Docstrings for the constants re-exported by the public namespaces.

A constant's documentation is its ``#:`` comment in the module that defines it, which
autodoc finds only when it documents the constant from that module. The API reference
lists every name under its public namespace instead (``fivebar_smc.toolbox.BUILTIN``), so
this extension finds the defining module (the one under that namespace whose source has a
``#:`` comment for the name) and supplies its comment, then a short form of the value: a
long ``repr`` (a dict of scenarios) would bury the page, so a mapping is shown by its keys.
"""

from __future__ import annotations

import sys

from sphinx.pycode import ModuleAnalyzer

#: The public namespaces the API reference documents names under.
PUBLIC = ("fivebar_smc.toolbox", "fivebar_smc.analysis", "fivebar_smc.derivation")
#: Longest value repr shown whole (characters); longer mappings show their keys.
MAX_REPR = 120


def comment(qualified: str) -> list[str]:
    """The ``#:`` comment of ``package.NAME`` in the module under ``package`` that defines
    it ([] if none has one)."""
    package, name = qualified.rsplit(".", 1)
    for module_name in sorted(sys.modules):
        if not module_name.startswith(package + "."):
            continue
        try:
            docs = ModuleAnalyzer.for_module(module_name).find_attr_docs()
        except Exception:  # a module without source to read (compiled, generated)
            continue
        if ("", name) in docs:
            return list(docs[("", name)])
    return []


def value_lines(obj: object) -> list[str]:
    """The value as reST lines: whole if short, a mapping's keys otherwise."""
    text = repr(obj)
    if len(text) <= MAX_REPR:
        return ["", f"Value: ``{text}``"]
    if isinstance(obj, dict):
        keys = ", ".join(f"``{k!r}``" for k in obj)
        return ["", f"A dict with the keys {keys}."]
    return []


def _is_public_name(name: str) -> bool:
    package, _, short = name.rpartition(".")
    return package in PUBLIC and bool(short)


def _document(app, what, name, obj, options, lines) -> None:
    if what != "data" or not _is_public_name(name):
        return
    # What autodoc found is the value's type's docstring (tuple's, float's) unless the
    # constant was documented from its own module: the ``#:`` comment replaces it.
    lines[:] = comment(name)
    lines.extend(value_lines(obj))


def setup(app) -> dict:
    # Before numpydoc (priority 500), which turns the docstring into its own markup.
    app.connect("autodoc-process-docstring", _document, priority=100)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
