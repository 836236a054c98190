"""The system's C compiler: finding it and building a shared library with it."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from ..errors import ComputationError


def c_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``cc``/``gcc``/``clang`` on the PATH, else None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


def compile_shared(
    source: Path, library: Path, flags: tuple[str, ...] = ("-O2",), libraries: tuple[str, ...] = ()
) -> Path:
    """Compile ``source`` into the shared library ``library``, linked with ``-lm`` and
    ``libraries`` (after the source, where linkers look for them).

    Raises
    ------
    ComputationError
        No C compiler is found, or it fails (its message is included).
    """
    cc = c_compiler()
    if cc is None:
        raise ComputationError("no C compiler found (set CC, or install cc/gcc/clang)")
    cmd = [cc, *flags, "-fPIC", "-shared", str(source), "-o", str(library), "-lm", *libraries]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise ComputationError(f"{' '.join(cmd)} failed: {done.stderr.strip()[:2000]}")
    return library
