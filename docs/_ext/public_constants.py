"""Docstrings for the constants re-exported by ``fivebar_smc.toolbox``.

A constant's documentation is its ``#:`` comment in the module that defines it, which
autodoc finds only when it documents the constant from that module. The API reference
lists every name under the public namespace instead (``fivebar_smc.toolbox.BUILTIN``), so
this extension finds the defining module (the one whose source has the ``#:`` comment for
that name) and supplies its comment, then a short form of the value: a long ``repr`` (a
dict of scenarios) would bury the page, so a mapping is shown by its keys.
"""

from __future__ import annotations

import sys

from sphinx.pycode import ModuleAnalyzer

PUBLIC = "fivebar_smc.toolbox"
#: Longest value repr shown whole (characters); longer mappings show their keys.
MAX_REPR = 120


def _comment(name: str) -> list[str]:
    """The ``#:`` comment of ``name`` in the toolbox module that defines it (or [])."""
    for module_name in sorted(sys.modules):
        if not module_name.startswith(PUBLIC + "."):
            continue
        try:
            docs = ModuleAnalyzer.for_module(module_name).find_attr_docs()
        except Exception:  # a compiled or generated module has no source to read
            continue
        if ("", name) in docs:
            return list(docs[("", name)])
    return []


def _value_lines(obj: object) -> list[str]:
    text = repr(obj)
    if len(text) <= MAX_REPR:
        return ["", f"Value: ``{text}``"]
    if isinstance(obj, dict):
        keys = ", ".join(f"``{k!r}``" for k in obj)
        return ["", f"A dict with the keys {keys}."]
    return []


def _document(app, what, name, obj, options, lines) -> None:
    if what != "data" or not name.startswith(PUBLIC + ".") or name.count(".") != 2:
        return
    # What autodoc found is the value's type's docstring (tuple's, float's) unless the
    # constant was documented from its own module: the ``#:`` comment replaces it.
    lines[:] = _comment(name.rsplit(".", 1)[1])
    lines.extend(_value_lines(obj))


def setup(app) -> dict:
    # Before numpydoc (priority 500), which turns the docstring into its own markup.
    app.connect("autodoc-process-docstring", _document, priority=100)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
