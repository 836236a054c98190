"""Chunks of runs, here or on a Dask cluster: what the sweep and the tuner share.

:func:`chunk_runner` opens the place the chunks run once (a local loop, or a client of a
Dask distributed scheduler) and gives a function that runs ``fn(*args)`` for each
chunk's ``args`` and returns the results in order. On a cluster every chunk runs on
one worker thread (``threads=1`` is passed), since the cluster spreads the chunks;
locally each chunk uses every core.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from ..errors import ComputationError, InputError

#: What a cluster needs to run a chunk, said when it could not load one.
CLUSTER_NEEDS = ("fivebar-smc at this version, and every module a law or a mechanism of the run "
                 "is imported from, importable on the scheduler and on every worker")  # fmt: skip

#: ``run(fn, chunks, on_done=None) -> results``: ``on_done(k)`` after chunk ``k`` finishes.
ChunkRun = Callable[..., list]


def take_arithmetic(rows: list[dict], taken: set[str]) -> list[dict]:
    """``rows`` without their ``arithmetic`` (what rounded each: its rollout's, in this
    process or on a Dask worker), which is added to ``taken``; the result's provenance
    names the set (:func:`arithmetic_taken`)."""
    taken.update(row.pop("arithmetic") for row in rows)
    return rows


def arithmetic_taken(taken: set[str]) -> str:
    """The ``provenance["arithmetic"]`` of a result whose runs took ``taken``:
    ``"avx512 lanes"``, ``"scalar"``, or both joined by ``" and "``."""
    return " and ".join(sorted(taken))


@contextmanager
def chunk_runner(scheduler: str | None = None) -> Iterator[ChunkRun]:
    """A runner of chunks, here (``scheduler`` None) or on the cluster at ``scheduler``.

    Parameters
    ----------
    scheduler : str, optional
        Address of a Dask distributed scheduler, e.g. ``"tcp://10.0.0.5:8786"``.

    Raises
    ------
    InputError
        Dask not installed, or a scheduler that cannot be reached.
    """
    if not scheduler:

        def run_here(fn: Callable, chunks: list[tuple], on_done=None) -> list:
            results = []
            for k, args in enumerate(chunks):
                results.append(fn(*args))
                if on_done:
                    on_done(k)
            return results

        yield run_here
        return
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("--scheduler needs Dask: pip install 'dask[distributed]'") from None
    try:
        client = Client(scheduler, timeout=10)
    except OSError as exc:
        raise InputError(f"--scheduler {scheduler!r}: cannot connect ({exc})") from None

    def run_there(fn: Callable, chunks: list[tuple], on_done=None) -> list:
        futures = [client.submit(fn, *args, threads=1, pure=False) for args in chunks]
        index = {f.key: k for k, f in enumerate(futures)}
        done: dict[int, object] = {}
        for f in as_completed(futures):
            done[index[f.key]] = _result(f, scheduler)
            if on_done:
                on_done(index[f.key])
        return [done[k] for k in range(len(chunks))]

    with client:
        yield run_there


def _result(future, scheduler: str) -> object:
    """A chunk's result; a chunk the cluster could not load (a module missing on the
    scheduler or a worker: Dask's own error is a traceback about deserialisation) is one
    line that says what the cluster needs."""
    try:
        return future.result()
    except ImportError as exc:
        raise ComputationError(f"--scheduler {scheduler!r}: a worker could not load a chunk "
                               f"({exc}); the cluster needs {CLUSTER_NEEDS}") from None  # fmt: skip
    except RuntimeError as exc:
        if "deserializ" not in str(exc).lower():
            raise
        raise ComputationError(f"--scheduler {scheduler!r}: the scheduler could not load a "
                               f"chunk; the cluster needs {CLUSTER_NEEDS}") from None  # fmt: skip
