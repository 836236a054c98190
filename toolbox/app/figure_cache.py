"""Figures cached by what they show: a report whose data did not change copies its figures.

A figure's key hashes the data it is drawn from (every array to the bit, every number, label
and setting passed to its drawing function), the function's name, the code that draws it
(``figures.py`` and the computing sources whose measures it plots), matplotlib's version
and its settings (``rcParams``: a user's style draws another picture). The same key is the same picture: the entry is the PNG that drawing made, copied
into place instead of drawn again. Anything the key cannot read exactly (an object that is
not data, a drawing function without a module-level name) is drawn every time, never guessed
at.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import math
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib import rcParams

from ..storage.cache import cached_build, hash_key
from ..storage.provenance import package_version, sources_digest
from . import figures

#: Fields of a result that record how it was made, not what it shows (the wall time of the
#: run, its provenance stamp): left out of a figure's key, which would otherwise change with
#: every run of identical numbers.
NOT_DRAWN = frozenset({"wall_s", "provenance"})


class _Digest:
    """Digests of the data a figure is drawn from, each array and result hashed once."""

    def __init__(self) -> None:
        self._by_id: dict[int, tuple[object, str]] = {}

    def of(self, obj: object) -> str:
        """A hex digest of ``obj``: arrays, numbers, strings, None, sequences, dicts and
        dataclass instances (fields but :data:`NOT_DRAWN`), nested.

        Raises
        ------
        TypeError
            Anything else (its contents cannot be read exactly).
        """
        if isinstance(obj, np.ndarray) or _is_record(obj):
            hit = self._by_id.get(id(obj))
            if hit is not None and hit[0] is obj:  # the object itself, alive: not a reused id
                return hit[1]
            digest = self._array(obj) if isinstance(obj, np.ndarray) else self._fields(obj)
            self._by_id[id(obj)] = (obj, digest)
            return digest
        return _hash(self._token(obj))

    def _token(self, obj: object) -> bytes:
        if obj is None or isinstance(obj, bool | str):
            return f"{type(obj).__name__}:{obj!r}".encode()
        if isinstance(obj, int | np.integer):
            return f"int:{int(obj)}".encode()
        if isinstance(obj, float | np.floating):
            value = float(obj)  # repr is exact: the same float, the same text, NaN included
            return f"float:{value!r}".encode() if not math.isnan(value) else b"float:nan"
        if isinstance(obj, Path):
            return f"path:{obj}".encode()
        if isinstance(obj, list | tuple | range):
            return b"seq:" + b",".join(self.of(x).encode() for x in obj)
        if isinstance(obj, dict):
            items = sorted((self.of(k), self.of(v)) for k, v in obj.items())
            return b"dict:" + b",".join(f"{k}={v}".encode() for k, v in items)
        raise TypeError(f"{type(obj).__qualname__} is not data a figure's key can read")

    @staticmethod
    def _array(a: np.ndarray) -> str:
        if a.dtype.hasobject:  # its bytes are addresses, not the values
            raise TypeError("an array of Python objects is not data a figure's key can read")
        head = f"array:{a.dtype.str}:{a.shape}:".encode()
        return _hash(head + np.ascontiguousarray(a).tobytes())

    def _fields(self, obj: object) -> str:
        parts = [f"{type(obj).__module__}.{type(obj).__qualname__}".encode()]
        for f in dataclasses.fields(obj):
            if f.name not in NOT_DRAWN:
                parts.append(f"{f.name}=".encode() + self.of(getattr(obj, f.name)).encode())
        return _hash(b";".join(parts))


def _identity(draw: Callable[..., object]) -> str | None:
    """The drawing function's module and name (through any ``functools.wraps``), or None
    for a function without a name of its own: a lambda or one defined inside another, of
    which two differ by what they close over under the same name."""
    fn = inspect.unwrap(draw)
    name = getattr(fn, "__qualname__", "")
    if not name or "<locals>" in name or "<lambda>" in name:
        return None
    return f"{fn.__module__}.{name}"


def _style() -> str:
    """A digest of matplotlib's settings but the backend (which draws no pixel of a saved
    PNG; read through ``rcParams[...]`` it would load pyplot to resolve it)."""
    settings = sorted((k, v) for k, v in dict.items(rcParams) if not k.startswith("backend"))
    return _hash(repr(settings).encode())


def _is_record(obj: object) -> bool:
    """A dataclass instance (not a dataclass itself)."""
    return dataclasses.is_dataclass(obj) and not isinstance(obj, type)


def _hash(data: bytes) -> str:
    return hashlib.blake2b(data, digest_size=20).hexdigest()


class FigureCache:
    """Draws each figure into one folder, or copies it from the cache when its key is known.

    Parameters
    ----------
    folder : Path
        Where the figures are written.
    cached_only : bool
        Skip a figure whose key cannot be known (it would be drawn again where it is used):
        for drawing ahead into the cache.

    Attributes
    ----------
    drawn : list of str
        The files drawn by this object (not found in the cache), in order.
    copied : list of str
        The files copied from the cache.
    """

    def __init__(self, folder: Path, *, cached_only: bool = False) -> None:
        self.folder = Path(folder)
        self.cached_only = cached_only
        self.drawn: list[str] = []
        self.copied: list[str] = []
        self._digest = _Digest()
        self._code = {"sources": sources_digest(), "matplotlib": package_version("matplotlib"),
                      "style": _style()}  # fmt: skip

    def __call__(
        self, draw: Callable[..., object], *args: object, name: str, **options: object
    ) -> Path:
        """Write ``draw(*args, path, **options)`` as ``folder / name``, drawn or copied.

        Parameters
        ----------
        draw : callable
            A figure function of :mod:`~fivebar_smc.toolbox.app.figures`: its last argument
            is the path it saves to.
        *args
            Its other arguments: the data it is drawn from.
        name : str
            The file name (``.png``).
        **options
            Its keyword arguments (part of the key too).

        Returns
        -------
        Path
            The written figure (not written: a figure skipped by ``cached_only``).
        """
        path = self.folder / name
        identity = _identity(draw)
        try:
            data = None if identity is None else self._digest.of([list(args), options])
        except TypeError:  # not data the key can read
            data = None
        if data is None and self.cached_only:
            return path
        if data is None:  # drawn every time, never guessed
            draw(*args, path, **options)
            self.drawn.append(name)
            return path
        key = hash_key({"figure": identity, "data": data, **self._code},
                       [Path(figures.__file__)])  # fmt: skip
        entry, built = cached_build(
            "figure", key, lambda folder: draw(*args, folder / "figure.png", **options)
        )
        shutil.copyfile(entry / "figure.png", path)
        (self.drawn if built else self.copied).append(name)
        return path
