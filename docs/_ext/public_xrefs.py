"""Cross-references by a module path resolved to the public name's page.

Docstrings refer to objects by where they are defined
(``:func:`~fivebar_smc.toolbox.sim.experiment.rerun```), which is right for a reader of the
source; the API reference documents them under the public namespace
(``fivebar_smc.toolbox.rerun``), so such a reference would find no target and stay plain
text. When Sphinx finds no target, this extension looks for the same object among the
public names and links to its page (a method or attribute after the class's name, too).
"""

from __future__ import annotations

import importlib
import sys

#: The public namespaces the API reference documents names under.
PUBLIC = ("fivebar_smc.toolbox", "fivebar_smc.analysis", "fivebar_smc.derivation")


def _lookup(path: str) -> object | None:
    """The object at a dotted ``path`` (a module's attribute), or None."""
    module_name, _, attr = path.rpartition(".")
    if not module_name.startswith("fivebar_smc."):
        return None
    try:
        module = importlib.import_module(module_name)
    except ImportError:
        return None
    return getattr(module, attr, None)


def public_target(target: str) -> str | None:
    """The public name of ``target`` (``fivebar_smc.toolbox.sim.result.SimulationResult.e``
    becomes ``fivebar_smc.toolbox.SimulationResult.e``), or None if it has none.

    Parameters
    ----------
    target : str
        A dotted reference target.

    Returns
    -------
    str or None
    """
    parts = target.split(".")
    for k in range(len(parts), 2, -1):
        obj = _lookup(".".join(parts[:k]))
        if obj is None or isinstance(obj, type(sys)):
            continue
        name = parts[k - 1]
        for package in PUBLIC:
            module = sys.modules.get(package) or importlib.import_module(package)
            if name in getattr(module, "__all__", ()) and getattr(module, name, None) is obj:
                return ".".join([package, name, *parts[k:]])
        return None
    return None


def _resolve(app, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    target = public_target(node.get("reftarget", ""))
    if target is None or target == node.get("reftarget"):
        return None
    domain = env.get_domain("py")
    return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], target,
                               node, contnode)  # fmt: skip


def setup(app) -> dict:
    app.connect("missing-reference", _resolve)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
