"""The defining module's docstring under a public object that refers to it.

Many classes and functions of the public namespaces keep their formulas and the long
story in their module's docstring ("see the module docstring"). The API reference
documents them under the public namespace, with no page per module, so a reader would be
sent to a text the site does not show. This extension appends that module's docstring,
under a rubric naming the module, to the page of every public class or function whose
docstring mentions it.
"""

from __future__ import annotations

import inspect
import sys

#: The public namespaces the API reference documents names under.
PUBLIC = ("fivebar_smc.toolbox", "fivebar_smc.analysis", "fivebar_smc.derivation")
MENTION = "module docstring"


def module_lines(name: str, obj: object) -> list[str]:
    """The reST appended to ``name``'s docstring: [] unless ``name`` is a public class or
    function whose docstring mentions its module's docstring."""
    if name.rpartition(".")[0] not in PUBLIC or MENTION not in (inspect.getdoc(obj) or ""):
        return []
    module = sys.modules.get(getattr(obj, "__module__", ""))
    doc = inspect.getdoc(module) if module is not None else None
    if not doc:
        return []
    return ["", f".. rubric:: The module docstring, from {module.__name__}", "",
            *doc.splitlines(), ""]  # fmt: skip


def _append_module_doc(app, what, name, obj, options, lines) -> None:
    if what in ("class", "function", "exception"):
        lines.extend(module_lines(name, obj))


def setup(app) -> dict:
    # After numpydoc (priority 500): the module's text is reST, appended to reST.
    app.connect("autodoc-process-docstring", _append_module_doc, priority=600)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
