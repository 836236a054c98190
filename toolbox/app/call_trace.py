"""How many of our files one command enters, and how often it comes back to a file it left.

A measure of the layout (``fivebar-smc bench layout``): ``sys.setprofile`` records the file of
every Python call event; the files of ours (under the three packages) form a sequence with
consecutive repeats dropped. A *re-entry* is a step into a file that appeared earlier in that
sequence. An alternation A-B-A-B-… (a callback called once per item, such as a graph
rewriting's per-instruction hook) counts once: after A-B-A, further steps between the same
two files are not new. A call that bounces between modules shows as re-entries; a module
entered that the command does not need shows in the files.
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Callable
from pathlib import Path

#: The folder holding the three packages (the source tree, or site-packages/fivebar_smc).
ROOT = Path(__file__).resolve().parents[2]
PACKAGES = tuple(str(ROOT / p) + "/" for p in ("derivation", "analysis", "toolbox"))
#: The command measured: a warm run of the paper's law on its scenario, as a user types it.
COMMAND = ("simulate", "--controller", "ifotsmc", "--scenario", "paper")
#: The layout's targets for :data:`COMMAND` (issue 24).
TARGETS = {"files": 22, "reentries": 50}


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
        if not name.startswith(PACKAGES) or name == __file__ or (steps and steps[-1] == name):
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


def bench_layout(main: Callable[[list[str]], int]) -> dict[str, object]:
    """Trace :data:`COMMAND` warm (run once first, untraced): the files it enters and its
    re-entries, against :data:`TARGETS`.

    Parameters
    ----------
    main : callable
        The command line's entry point (:func:`fivebar_smc.toolbox.app.cli.main`), given by
        the CLI so that this module does not import it back.

    Returns
    -------
    dict
        ``files``, ``reentries``, ``steps`` (the files in order) and ``lines`` to print.
    """
    sink = io.StringIO()

    def run() -> None:
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            main(list(COMMAND))

    run()  # warm: the cache and this process's memo tables hold what the command builds
    steps, reentries = traced_files(run)
    files = len(set(steps))
    lines = [
        f"layout: `fivebar-smc {' '.join(COMMAND)}` (warm, traced in process)",
        f"  files of ours entered: {files} (target <= {TARGETS['files']})",
        f"  re-entries into a file already left: {reentries} (target <= {TARGETS['reentries']})",
    ]
    return {"files": files, "reentries": reentries, "steps": steps, "lines": lines}
