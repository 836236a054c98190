"""The defining module's docstring under a public object that refers to it.

Many classes and functions of ``fivebar_smc.toolbox`` keep their formulas and the long
story in their module's docstring ("see the module docstring"). The API reference
documents them under the public namespace, with no page per module, so a reader would be
sent to a text the site does not show. This extension appends that module's docstring,
under a rubric naming the module, to the page of every public class or function whose
docstring mentions it.
"""

from __future__ import annotations

import inspect
import sys

PUBLIC = "fivebar_smc.toolbox"
MENTION = "module docstring"


def _append_module_doc(app, what, name, obj, options, lines) -> None:
    if what not in ("class", "function", "exception") or name.count(".") != 2:
        return
    if not name.startswith(PUBLIC + ".") or MENTION not in (inspect.getdoc(obj) or ""):
        return
    module = sys.modules.get(getattr(obj, "__module__", ""))
    doc = inspect.getdoc(module) if module is not None else None
    if not doc:
        return
    lines.extend(["", f".. rubric:: The module docstring, from {module.__name__}", ""])
    lines.extend(doc.splitlines())
    lines.append("")


def setup(app) -> dict:
    # After numpydoc (priority 500): the module's text is reST, appended to reST.
    app.connect("autodoc-process-docstring", _append_module_doc, priority=600)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
