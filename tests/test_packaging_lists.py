"""pyproject.toml lists every package of the source tree (a wheel holds only those listed)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = {"derivation": "fivebar_smc.derivation", "analysis": "fivebar_smc.analysis",
           "toolbox": "fivebar_smc.toolbox"}  # fmt: skip


def test_every_source_package_is_listed():
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = set()
    for folder, name in FOLDERS.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            parts = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *parts)))
        # a folder of modules without __init__.py would be left out of the wheel silently
        for module in (ROOT / folder).rglob("*.py"):
            assert (module.parent / "__init__.py").exists() or module.parent == ROOT / folder, (
                module
            )
    assert found == listed, f"missing {sorted(found - listed)}, extra {sorted(listed - found)}"
