"""How many of our files one call enters, and how often it comes back to a file it had left.

The measure of issue 24: ``sys.setprofile`` records the file of every Python call event; the
files of ours (under the three packages) form a sequence with consecutive repeats dropped. A
*re-entry* is a step into a file that appeared earlier in that sequence. An alternation
A-B-A-B-… (a callback called once per item, such as a graph rewriting's per-instruction
hook) counts once: after A-B-A, further steps between the same two files are not new.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = tuple(str(ROOT / p) + "/" for p in ("derivation", "analysis", "toolbox"))


def traced_files(call: Callable[[], object]) -> tuple[list[str], int]:
    """Run ``call()`` under the profiler: ``(the path of ours entered in order, re-entries)``.

    The list holds one entry per step between files (repeats of an alternation removed);
    paths are relative to the repository.
    """
    steps: list[str] = []

    def profile(frame, event, arg):
        if event != "call":
            return
        name = frame.f_code.co_filename
        if not name.startswith(PACKAGES) or (steps and steps[-1] == name):
            return
        if len(steps) >= 3 and steps[-3] == steps[-1] and steps[-2] == name:
            return  # A-B-A then B: the alternation goes on
        steps.append(name)

    sys.setprofile(profile)
    try:
        call()
    finally:
        sys.setprofile(None)
    seen: set[str] = set()
    reentries = 0
    for name in steps:
        reentries += name in seen
        seen.add(name)
    return [str(Path(s).relative_to(ROOT)) for s in steps], reentries
