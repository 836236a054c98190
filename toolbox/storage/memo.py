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

import dataclasses
import enum
import numbers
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


class Identity:
    """A key that hashes and compares by the identity of the object it holds (and holds it,
    so that its ``id`` cannot pass to another object while the key lives)."""

    __slots__ = ("obj",)

    def __init__(self, obj: object) -> None:
        self.obj = obj

    def __hash__(self) -> int:
        return id(self.obj)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Identity) and other.obj is self.obj


#: What :func:`is_value` takes as it is (numbers: NumPy's scalars among them).
_SCALARS = (type(None), numbers.Number, str, bytes, enum.Enum)


def is_value(obj: object) -> bool:
    """Whether ``obj`` is an immutable value all the way down: None, a number, a string or
    bytes, an enum member, or a tuple, frozenset or frozen dataclass (every field compared)
    of such values.

    Only such an object can key a table by its hash: a frozen dataclass that holds a
    mutable object hashes that object by its identity (or not at all), so a change to it
    after a table kept something under it would go unseen.
    """
    if isinstance(obj, _SCALARS):
        return True
    if isinstance(obj, tuple | frozenset):
        return all(is_value(v) for v in obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        # A field left out of comparison would let two objects that differ share a key.
        return obj.__dataclass_params__.frozen and all(
            f.compare and is_value(getattr(obj, f.name)) for f in dataclasses.fields(obj)
        )
    return False


#: Verdicts of :func:`is_value`, by identity: a value cannot change, nor can an object that
#: is not one become one (its type and its frozen fields stay what they are).
_VALUES = memo("objects found to be values or not", 256)


def value_or_identity(obj: object, snapshot: Callable[[object], Any]) -> Any:
    """What a table keeps a thing built from ``obj`` under: ``obj`` itself when it is a value
    (:func:`is_value`), otherwise its :class:`Identity` with ``snapshot(obj)`` (hashable:
    what it holds now), so a change to it after the build builds again.

    Parameters
    ----------
    obj : object
        What the build was made from.
    snapshot : callable
        ``obj ->`` a hashable record of its contents (a JSON string, say).
    """
    if by_identity(_VALUES, obj, (), lambda: is_value(obj)):
        return obj
    return Identity(obj), snapshot(obj)


def clear_caches() -> None:
    """Empty every in-process memo table (built loops, compiled rollouts, sampled paths).

    The next run rebuilds what it needs; the on-disk cache is untouched.
    """
    for table in _TABLES.values():
        table.clear()


def cache_info() -> dict[str, tuple[int, int]]:
    """``{table name: (entries, capacity)}`` for every in-process memo table."""
    return {name: (len(t), t.capacity) for name, t in _TABLES.items()}
