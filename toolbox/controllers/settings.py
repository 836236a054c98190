"""A controller's parameters as text: ``KEY=VALUE`` settings read by their types, and the
table of every field with its type, default and meaning.

The command line's ``--set`` and ``--list-params`` are these functions; the Python API can
use them to read settings from any text source (a form, a config line).

>>> from fivebar_smc.toolbox.controllers import parse_settings
>>> parse_settings("smc", ["K=2/3", "K_V=20,20", "rbf.width=2", "adaptation.gain_bound=none"])
{'K': 0.6666666666666666, 'K_V': (20.0, 20.0), 'rbf': {'width': 2.0}, 'adaptation': {'gain_bound': None}}
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import types
import typing
import warnings
from collections.abc import Iterable

from ..errors import InputError
from . import ImportPolicy, controller_classes

#: What an optional field takes for "unset".
_UNSET = ("none", "off")
#: What a true/false field takes, as in TOML.
_BOOLS = {"true": True, "false": False}


def parse_number(key: str, text: str) -> float:
    """A finite number, or a fraction ``a/b`` (``mu2=2/3``), read from ``text``.

    Parameters
    ----------
    key : str
        The setting's name, for the message.
    text : str
        The value as written.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        Not a finite number or fraction; the message names ``key`` and ``text``.

    Examples
    --------
    >>> from fivebar_smc.toolbox.controllers.settings import parse_number
    >>> parse_number("mu2", "2/3")
    0.6666666666666666
    """
    num, slash, den = text.strip().partition("/")
    try:
        v = float(num) / float(den) if slash else float(num)
    except (ValueError, ZeroDivisionError):
        v = math.nan
    if not math.isfinite(v):
        raise ValueError(f"--set {key}={text!r}: needs a finite number or a fraction like 2/3")
    return v


def _unwrap_optional(hint: object) -> tuple[object, bool]:
    """``(T, True)`` for ``T | None``, else ``(hint, False)``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        return next(a for a in args if a is not type(None)), True
    return hint, False


def _setting(key: str, text: str, hint: object) -> object:
    """One ``KEY=VALUE`` read by the field's type: an enum by name, a true/false, a scalar
    from one number, a per-joint field from one number (every joint) or one per joint (their
    count is checked against the mechanism's joints when the controller is built,
    :func:`~fivebar_smc.toolbox.controllers.for_joints`); an optional field takes ``none``
    (or ``off``) for unset."""
    hint, optional = _unwrap_optional(hint)
    if optional and text.strip().lower() in _UNSET:
        return None
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    parts = text.split(",")
    try:
        if origin is typing.Literal:
            if text not in args:
                raise ValueError(f"--set {key}={text!r}: allowed {', '.join(map(str, args))}")
            return text
        # Per joint, checked against the mechanism's joints when built; a bare ``tuple``
        # annotation too (a user's law may leave out the ``[float, ...]``).
        if origin is tuple or hint is tuple:
            return tuple(parse_number(key, v) for v in parts)
        if hint is bool:  # before the numbers: a bool is an int to Python, not to the user
            if text.strip().lower() not in _BOOLS:
                raise ValueError(f"--set {key}={text!r}: needs true or false")
            return _BOOLS[text.strip().lower()]
        if len(parts) != 1:
            raise ValueError(f"--set {key}={text!r}: {key} is one number, not a list")
        if hint is int:
            v = parse_number(key, text)
            if not v.is_integer():
                raise ValueError(f"--set {key}={text!r}: needs a whole number")
            return int(v)
        return parse_number(key, text)
    except ValueError as exc:
        raise InputError(str(exc)) from None


def _groups(pcls: type) -> dict[str, dict[str, object]]:
    """``{group: its fields' type hints}`` for every field of ``pcls`` that is itself a
    dataclass (``rbf``, ``adaptation``)."""
    hints = typing.get_type_hints(pcls)
    return {k: typing.get_type_hints(h) for k, h in hints.items() if dataclasses.is_dataclass(h)}


def parse_settings(
    controller: str, items: Iterable[str], *, allow_import: ImportPolicy = True
) -> dict[str, object]:
    """``KEY=VALUE`` settings of a controller's parameters, each read by its field's type.

    Parameters
    ----------
    controller : str
        The controller's name, as for
        :func:`~fivebar_smc.toolbox.controllers.controller_classes`.
    items : iterable of str
        ``KEY=VALUE`` (``mu2=2/3``, ``K_V=20,20``, ``surface=printed``) or
        ``GROUP.FIELD=VALUE`` for a field of a parameter group (``rbf.width=2``,
        ``adaptation.sigma=0.1``). A number may be a fraction; a per-joint field takes one
        number (every joint) or one per joint; an optional field takes ``none`` (or
        ``off``) for unset; a true/false field takes ``true`` or ``false``; an enum field
        takes one of its names.
    allow_import : bool or collection of str
        Whether a ``package.module:Class`` name may import its module
        (:func:`~fivebar_smc.toolbox.controllers.controller_classes`; default True: a
        name the user gave).

    Returns
    -------
    dict
        Keyword arguments for :func:`~fivebar_smc.toolbox.controllers.make_controller`:
        each known field's value, a group's fields as a dict (which ``make_controller``
        reads into the group's dataclass), and an unknown key's text as given, for
        ``make_controller`` to refuse naming what is allowed.

    Raises
    ------
    InputError
        An item that is not ``KEY=VALUE``, an unknown group or group field, a value its
        field's type does not take, or settings for a controller that takes none; the
        message names the item.
    """
    pcls = controller_classes(controller, allow_import)[1]
    items = list(items)
    if pcls is None:
        if items:
            raise InputError(f"--set: controller {controller!r} takes no parameters")
        return {}
    hints, groups = typing.get_type_hints(pcls), _groups(pcls)
    params: dict[str, object] = {}
    sub: dict[str, dict[str, object]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise InputError(f"--set {item!r}: needs KEY=VALUE, e.g. --set mu2=2/3")
        head, dot, field = key.partition(".")
        if dot:
            if head not in groups:
                raise InputError(f"--set {key}: {controller} has no parameter group {head!r}"
                                 + (f"; allowed: {', '.join(groups)}" if groups else ""))  # fmt: skip
            if field not in groups[head]:
                raise InputError(f"--set {key}: unknown; allowed: "
                                 + ", ".join(f"{head}.{f}" for f in groups[head]))  # fmt: skip
            sub.setdefault(head, {})[field] = _setting(key, text, groups[head][field])
        elif key in hints and key not in groups:
            params[key] = _setting(key, text, hints[key])
        else:
            params[key] = text  # unknown or a group: make_controller names what is allowed
    params.update(sub)  # a group as a table: make_controller reads it as its dataclass
    return params


def field_docs(cls: type) -> dict[str, str]:
    """The description of each field in a class's numpydoc ``Attributes`` or ``Parameters``
    section, its lines joined into one.

    Parameters
    ----------
    cls : type
        A class with a numpydoc docstring (its own or inherited).

    Returns
    -------
    dict
        ``{field: description}``; ``""`` for a field listed without one. A line
        ``a, b : float`` lists both fields.
    """
    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    for section in ("Attributes", "Parameters"):
        m = re.search(rf"^{section}\n-+\n(.*?)(?=^\w[\w ]*\n-{{3,}}|\Z)", doc, re.M | re.S)
        if not m:
            continue
        names: list[str] = []
        for line in m.group(1).splitlines():
            if line and not line.startswith(" "):
                names = [n.strip() for n in line.split(" : ")[0].split(",")]
                for name in names:
                    out.setdefault(name, "")
            elif line.strip():
                for name in names:
                    out[name] = (out[name] + " " + line.strip()).strip()
    return out


def _kind(hint: object) -> str:
    """What a field takes, in words (the table's ``type``)."""
    if typing.get_origin(hint) is typing.Literal:
        return "one of " + ", ".join(map(str, typing.get_args(hint)))
    if typing.get_origin(hint) is tuple:
        return "per joint: 1 or n numbers"
    return getattr(hint, "__name__", str(hint))


def parameter_table(controller: str, *, allow_import: ImportPolicy = True) -> list[dict]:
    """Every field :func:`parse_settings` takes for ``controller``, with its type, default
    and meaning (what ``simulate --list-params`` shows).

    Parameters
    ----------
    controller : str
        The controller's name, as for
        :func:`~fivebar_smc.toolbox.controllers.controller_classes`.
    allow_import : bool or collection of str
        Whether a ``package.module:Class`` name may import its module (default True).

    Returns
    -------
    list of dict
        One row per field, in the parameter class's order, each group's fields after the
        others: ``name`` (``GROUP.FIELD`` for a group's), ``type`` (in words), ``default``
        (the value as the class holds it, a tuple for a per-joint field) and
        ``description`` (from the class's docstring; ``""`` if it has none).

    Raises
    ------
    InputError
        An unknown controller, or one that takes no parameters.

    Examples
    --------
    >>> from fivebar_smc.toolbox.controllers import parameter_table
    >>> rows = parameter_table("smc")
    >>> next(r for r in rows if r["name"] == "rbf.width")["type"]
    'float'
    """
    pcls = controller_classes(controller, allow_import)[1]
    if pcls is None:
        raise InputError(f"--list-params: controller {controller!r} takes no parameters")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Table 2's defaults warn; listing them should not
        defaults = pcls()
    groups = _groups(pcls)
    rows = []
    for cls, obj, prefix in (
        (pcls, defaults, ""),
        *((type(getattr(defaults, g)), getattr(defaults, g), f"{g}.") for g in groups),
    ):
        docs, hints = field_docs(cls), typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name in groups and cls is pcls:
                continue
            rows.append({"name": prefix + f.name, "type": _kind(hints[f.name]),
                         "default": getattr(obj, f.name), "description": docs.get(f.name, "")})  # fmt: skip
    return rows
