"""The documentation site's own modules (``docs/_ext``), importable from the tests."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"


def load(name: str):
    """``docs/_ext/NAME.py`` as a module (the folder Sphinx's conf.py puts on the path)."""
    folder = str(DOCS / "_ext")
    if folder not in sys.path:
        sys.path.insert(0, folder)
    return importlib.import_module(name)
