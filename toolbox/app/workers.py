"""Report stages spread over fresh worker interpreters, one per core.

A stage whose groups each build and compile their own loops (the real-robot matrix,
the tuned comparison) runs its groups in ``python -m MODULE`` processes: the workers
compile in parallel, and CasADi, which releases the GIL and whose graphs may not be
built from two threads at once, stays in one thread per process. Each worker is a
fresh interpreter that reads its job on stdin (JSON) and writes one JSON line per
finished group, so nothing depends on how the caller's own script is written
(multiprocessing's spawn would re-run an unguarded script).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Hashable
from concurrent.futures import ThreadPoolExecutor

from ..errors import ComputationError

#: How much a worker yields the CPU to its caller (Unix niceness) by default: the report's
#: critical path is its main thread (the paper's runs, MuJoCo's Python loop, the robustness
#: map), which the workers' C builds would otherwise crowd off the two cores.
WORKER_NICENESS = 5


def read_job() -> dict:
    """A worker's job, read from stdin (JSON); the worker first lowers its own priority by the
    job's ``niceness`` (:func:`run_in_workers`'s; where the system allows it)."""
    job = json.loads(sys.stdin.read())
    try:
        os.nice(int(job.get("niceness", WORKER_NICENESS)))
    except (AttributeError, OSError):  # not on this platform: run at the caller's priority
        pass
    return job


def worker_count(groups: int, workers: int | None = None) -> int:
    """Worker processes for ``groups`` groups: ``workers``, or one per core, at most 4."""
    return min(workers or min(4, os.cpu_count() or 1), groups)


def dealt(
    groups: list, workers: int, together: Callable[[object], Hashable] | None = None
) -> list[list]:
    """``groups`` dealt to ``workers`` shares: round-robin, but the groups with one
    ``together`` key go to one share, in their order.

    A worker builds its loops' graphs in memory (CasADi graphs are not cached on disk), so
    groups that run the same loops save those builds in one process: the real-robot matrix's
    two scenarios of one law run on the same loops, and dealt together its cold matrix took
    22.8 s of CPU against 26.8 s round-robin (2026-12-25, two processes, fresh memos). Each
    key's groups go to the share with the fewest groups so far (the first of those on a tie),
    so without ``together`` the deal is plain round-robin.

    Parameters
    ----------
    groups : list
        The groups, in the order each share runs them.
    workers : int
        Shares, >= 1.
    together : callable(group) -> hashable, optional
        The key of the groups that share their loops (default: every group its own).

    Returns
    -------
    list of list
        ``workers`` shares (some empty where there are fewer keys than workers).
    """
    buckets: dict[Hashable, list] = {}
    for k, group in enumerate(groups):
        buckets.setdefault(k if together is None else together(group), []).append(group)
    shares: list[list] = [[] for _ in range(workers)]
    for bucket in buckets.values():
        min(shares, key=len).extend(bucket)  # min returns the first of the shortest
    return shares


def run_in_workers(
    module: str, groups: list, job: dict, collect: Callable[[dict], None], workers: int,
    *, niceness: int = WORKER_NICENESS, together: Callable[[object], Hashable] | None = None,
) -> None:  # fmt: skip
    """Run ``groups`` in ``workers`` fresh ``python -m module`` processes.

    Parameters
    ----------
    module : str
        The worker's module; its ``__main__`` reads ``{"groups": [...], **job}`` on stdin
        and prints one JSON object per finished group.
    groups : list
        JSON-ready descriptions of the groups, dealt round-robin to the workers.
    job : dict
        What every worker also reads (e.g. the horizon).
    collect : callable(dict)
        Called with each printed object, from the worker's reader thread.
    workers : int
        Worker processes, >= 1.
    niceness : int
        How far each worker lowers its priority (:data:`WORKER_NICENESS` by default; 0: the
        caller's, for a worker that is itself on the critical path).
    together : callable(group) -> hashable, optional
        Groups with one key run in one worker (:func:`dealt`).

    Raises
    ------
    ComputationError
        A worker failed (its last error line is included).
    """

    def worker(share: list) -> None:
        # stderr to a file, not a pipe: a worker that warns a lot must not block on a full
        # pipe while this thread reads its stdout.
        with (
            tempfile.TemporaryFile("w+") as err,
            subprocess.Popen(
                [sys.executable, "-m", module], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=err, text=True,
            ) as proc,
        ):  # fmt: skip
            proc.stdin.write(json.dumps({"groups": share, **job, "niceness": niceness}))
            proc.stdin.close()
            for line in proc.stdout:
                collect(json.loads(line))
            proc.wait()
            err.seek(0)
            text = err.read().strip()
        if proc.returncode:
            last = text.splitlines()[-1] if text else f"exit code {proc.returncode}"
            raise ComputationError(f"{module}: a worker failed: {last}")

    with ThreadPoolExecutor(workers) as pool:
        for done in [pool.submit(worker, s) for s in dealt(groups, workers, together) if s]:
            done.result()


def run_rows(
    module: str,
    groups: list[list],
    job: dict,
    run_group: Callable[[list], dict],
    describe: Callable[[list], str],
    progress: Callable[[int, int, str], None],
    workers: int,
    *,
    niceness: int = WORKER_NICENESS,
) -> tuple[dict[tuple, dict], int]:
    """Every group's row, in this process or in worker interpreters, and how many were built.

    Parameters
    ----------
    module : str
        The module whose ``__main__`` runs groups in a worker (:func:`run_in_workers`).
    groups : list of list
        JSON-ready groups.
    job : dict
        What every worker also reads.
    run_group : callable(group) -> dict
        Runs one group here: ``{"group", "row", "built"}``, as a worker prints it.
    describe : callable(group) -> str
        The progress line of a finished group.
    progress : callable(k, n, what)
        Called as each group finishes.
    workers : int
        0: in this process; more: in that many worker interpreters.
    niceness : int
        The workers' (:func:`run_in_workers`).

    Returns
    -------
    rows : dict
        ``{tuple(group): row}``, in the order of ``groups``.
    built : int
        Rows computed anew (the others came from the cache).
    """
    rows, lock, built = {}, threading.Lock(), [0]

    def collect(item: dict) -> None:
        with lock:
            rows[tuple(item["group"])] = item["row"]
            built[0] += item["built"]
            progress(len(rows), len(groups), describe(item["group"]))

    if workers == 0:
        for group in groups:
            collect(run_group(group))
    else:
        run_in_workers(module, groups, job, collect, workers, niceness=niceness)
    return {tuple(g): rows[tuple(g)] for g in groups}, built[0]
