"""Frozen dataclasses to and from JSON-ready records, for results that say how they were made.

A record is what :func:`to_record` makes of a dataclass: a dict of its fields,
tuples as lists, nested dataclasses as dicts, floats as they are (JSON keeps
every bit of a float: Python writes the shortest repr that reads back to it).
:func:`from_record` rebuilds the dataclass from a record, checking every key
and coercing every value by the field's type, so a record edited by hand is
refused with the key it got wrong rather than half-read.

>>> from dataclasses import dataclass
>>> from fivebar_smc.toolbox.storage.records import from_record, to_record
>>> @dataclass(frozen=True)
... class Step:
...     dt: float = 1e-3
...     shape: tuple[float, ...] = (1.0, 2.0)
>>> to_record(Step())
{'dt': 0.001, 'shape': [1.0, 2.0]}
>>> from_record(Step, {"dt": 5e-4, "shape": [3, 4]})
Step(dt=0.0005, shape=(3.0, 4.0))
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from typing import Any, Literal

import numpy as np

from ..errors import InputError

#: What :func:`to_record` keeps as it is without looking further.
_LEAVES = (str, int, float, type(None))


def to_record(obj: Any) -> Any:
    """``obj`` as JSON-ready data: dataclasses as dicts, tuples as lists, recursively.

    Parameters
    ----------
    obj : dataclass instance, tuple, list, dict or scalar
        What to record.

    Returns
    -------
    dict, list or scalar
    """
    if isinstance(obj, _LEAVES):  # most of a record, and the cheapest test: first
        return obj
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_record(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_record(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_record(v) for k, v in obj.items()}
    return obj


def from_record(cls: type, data: Any, where: str = "") -> Any:
    """Rebuild the dataclass ``cls`` from ``data`` (see :func:`to_record`).

    Parameters
    ----------
    cls : type
        A dataclass.
    data : dict
        Its record; keys absent take the field's default.
    where : str
        Prefix of the key names in error messages (e.g. ``"scenario."``).

    Returns
    -------
    instance of ``cls``

    Raises
    ------
    InputError
        A key ``cls`` does not have, or a value of the wrong type, naming the key.
    """
    if not isinstance(data, dict):
        raise InputError(f"{where.rstrip('.') or cls.__name__}={data!r}: needs a table of fields")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        raise InputError(
            f"unknown key {where}{unknown[0]!r} for {cls.__name__}; allowed: {', '.join(sorted(names))}"
        )
    values = {k: coerce(f"{where}{k}", v, hints[k]) for k, v in data.items()}
    try:
        return cls(**values)
    except InputError:
        raise
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where.rstrip('.') or cls.__name__}: {exc}") from None


def coerce(key: str, value: Any, hint: Any) -> Any:
    """``value`` checked against the type ``hint`` of field ``key`` and returned in that type.

    Nested dataclasses, ``Literal``, optional (``X | None``), tuples (fixed length, or
    ``tuple[X, ...]``, which also takes one bare value as a tuple of one), ``float``,
    ``int`` and ``str`` are checked; anything else passes as it is.

    Parameters
    ----------
    key : str
        The field's name in error messages.
    value : object
        As read from JSON or TOML.
    hint : type
        The field's type annotation.

    Raises
    ------
    InputError
        Naming ``key``, the value and what is allowed.
    """
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return from_record(hint, value, f"{key}.")
    if origin is Literal:
        if value not in args:
            raise InputError(f"{key}={value!r}: allowed {', '.join(map(repr, args))}")
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return coerce(key, value, inner[0]) if len(inner) == 1 else value
    if origin is tuple:
        variadic = len(args) == 2 and args[1] is Ellipsis
        if variadic and not isinstance(value, list | tuple):
            value = [value]  # one value for every entry
        what = " numbers" if float in args else ""
        if not isinstance(value, list | tuple):
            raise InputError(f"{key}={value!r}: needs a list of {len(args)}{what}")
        if variadic:
            return tuple(coerce(f"{key}[{i}]", v, args[0]) for i, v in enumerate(value))
        if len(value) != len(args):
            raise InputError(f"{key}={value!r}: needs a list of {len(args)}{what}")
        return tuple(
            coerce(f"{key}[{i}]", v, a) for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{key}={value!r}: needs a number")
        if not _finite(value):
            raise InputError(f"{key}={shown(value)}: must be finite")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{key}={value!r}: needs a whole number")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise InputError(f"{key}={value!r}: needs a string")
        return value
    return value


def joint_values(key: str, values: tuple[float, ...], n: int) -> tuple[float, ...]:
    """A per-joint setting for ``n`` joints: one value per joint as given, or one value (or
    values all equal, like the defaults written for the five-bar's two joints) for every joint.

    Parameters
    ----------
    key : str
        The setting's name in the error message.
    values : tuple of float
        As given.
    n : int
        Number of joints.

    Raises
    ------
    InputError
        Unequal values of another count than ``n``, naming ``key``.
    """
    values = tuple(values)
    if len(values) == n:
        return values
    if values and all(v == values[0] for v in values):
        return (values[0],) * n
    rule = "1 value (one joint)" if n == 1 else f"1 value (every joint) or {n} (one per joint)"
    raise InputError(f"{key}={list(values)!r}: needs {rule}")


def checked_seed(seed: object, key: str = "seed") -> int:
    """``seed`` as a random generator's seed: a whole number >= 0 (NumPy's integers too);
    else :class:`InputError` naming ``key`` (the one check of a sweep's and a tuning's)."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InputError(f"{key}={seed!r}: needs a whole number >= 0")
    return int(seed)


def _finite(value: float | int) -> bool:
    """Whether a number is finite as a float: an integer too large for one (TOML reads
    ``1e400`` written out in digits as an int) is not."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def shown(value: object) -> str:
    """``value`` for a message: an integer of hundreds of digits by its size."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:12]}... ({len(text)} digits, beyond a float)"


def checked_number(
    key: str, value: object, positive: bool = False, nonnegative: bool = False
) -> float:
    """``value`` as a finite float, > 0 or >= 0 where asked; else :class:`InputError` naming
    ``key`` (the one check of every scenario and path number).

    Parameters
    ----------
    key : str
        The setting's name in the error message.
    value : object
        A number (bool is refused).
    positive, nonnegative : bool
        Require > 0, or >= 0.
    """
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InputError(f"{key}={value!r}: needs a number")
    if not _finite(value):
        raise InputError(f"{key}={shown(value)}: must be finite")
    value = float(value)
    if positive and value <= 0:
        raise InputError(f"{key}={value!r}: must be > 0")
    if nonnegative and value < 0:
        raise InputError(f"{key}={value!r}: must be >= 0")
    return value


def number_tuple(
    key: str, value: object, size: int | None = None, *, per_joint: bool = False, **sign: bool
) -> tuple[float, ...]:
    """``value`` (a list, tuple or array) as a tuple of numbers each checked by
    :func:`checked_number` (``sign``: ``positive`` or ``nonnegative``), ``size`` of them if
    given; else :class:`InputError` naming ``key``. A frozen dataclass keeps the tuple its
    field declares, so it hashes and compares by value whatever sequence it was given.

    With ``per_joint``, one number is one value for every joint, as a TOML file may write it.
    """
    if per_joint and isinstance(value, int | float | np.floating | np.integer):
        value = (value,)
    if not isinstance(value, list | tuple | np.ndarray):
        raise InputError(
            f"{key}={value!r}: needs a list of {size or ''}{' ' if size else ''}numbers"
        )
    if size is not None and len(value) != size:
        raise InputError(f"{key}={value!r}: needs a list of {size} numbers")
    return tuple(checked_number(f"{key}[{i}]", v, **sign) for i, v in enumerate(value))
