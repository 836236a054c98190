"""In-process memo tables: the one home of the toolbox's hidden caches.

Building a closed loop, compiling its rollout, sampling a desired path or
checking it costs far more than running it, so a process keeps what it built,
keyed by everything the build depends on. Every such table is a :class:`Memo`
made here with :func:`memo`, bounded (the oldest entry is dropped first), and
listed by :func:`cache_info`; :func:`clear_caches` empties them all.

These tables live only as long as the process. Artefacts kept on disk across
processes (generated functions, compiled libraries, check figures) are the
content-addressed cache of :mod:`fivebar_smc.toolbox.storage.cache`, which
:func:`clear_caches` does not touch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

_TABLES: dict[str, Memo] = {}


class Memo(dict):
    """A dict that holds at most ``capacity`` entries, dropping the oldest first.

    Parameters
    ----------
    name : str
        What the table holds (shown by :func:`cache_info`).
    capacity : int
        Largest number of entries kept.
    """

    def __init__(self, name: str, capacity: int) -> None:
        super().__init__()
        self.name = name
        self.capacity = capacity

    def __setitem__(self, key: Any, value: Any) -> None:
        if key not in self and len(self) >= self.capacity:
            self.pop(next(iter(self)))
        super().__setitem__(key, value)


def memo(name: str, capacity: int) -> Memo:
    """A new process-wide memo table, registered under ``name`` for :func:`clear_caches`.

    Parameters
    ----------
    name : str
        A unique description, e.g. ``"built closed loops"``.
    capacity : int
        Largest number of entries kept.
    """
    if name in _TABLES:
        raise ValueError(f"memo table {name!r} exists already")
    table = _TABLES[name] = Memo(name, capacity)
    return table


def by_identity(table: Memo, owner: object, key: tuple, build: Callable[[], Any]) -> Any:
    """``build()``, kept in ``table`` under ``owner``'s identity and ``key``.

    ``owner`` (an object that hashes poorly, e.g. a dict of CasADi functions) is kept with
    the value, so its ``id`` cannot pass to another object while the entry lives.
    """
    full = (id(owner), *key)
    entry = table.get(full)
    if entry is None or entry[0] is not owner:
        entry = table[full] = (owner, build())
    return entry[1]


def clear_caches() -> None:
    """Empty every in-process memo table (built loops, compiled rollouts, sampled paths).

    The next run rebuilds what it needs; the on-disk cache is untouched.
    """
    for table in _TABLES.values():
        table.clear()


def cache_info() -> dict[str, tuple[int, int]]:
    """``{table name: (entries, capacity)}`` for every in-process memo table."""
    return {name: (len(t), t.capacity) for name, t in _TABLES.items()}
