"""A mechanism description's text and the rules that need no algebra (DESIGN §15).

Where a description comes from (:func:`description_text`: a built-in mechanism by name,
or a user's ``.toml`` file, read as data and never run), the error every problem with one
raises (:class:`DescriptionError`, naming the key) and the rule a link's values obey
(:func:`check_link`). :mod:`fivebar_smc.derivation.description` parses the text into a
linkage with sympy; these parts use the standard library alone, so a run on a mechanism
whose description is already cached reads and checks it without importing sympy.
"""

from __future__ import annotations

import functools
import math
import os
import stat
from pathlib import Path


class DescriptionError(ValueError):
    """A mechanism description that cannot be built; the message names the key."""


def description_error(key: str, message: str) -> DescriptionError:
    """The error about ``key``: ``"KEY: message"`` on one line."""
    # A key read from the file may hold a newline or a control character: escaped, the
    # message stays one line.
    shown = key if key.isprintable() else key.encode("unicode_escape").decode("ascii")
    return DescriptionError(f"{shown}: {message}")


def check_link(key: str, at: dict[str, float], shown: dict, where: str) -> None:
    """Refuse a link whose ``length``, ``mass`` or ``inertia`` is not > 0, or whose centre of
    mass leaves it, at the values ``at`` (``where``: "at the defaults", "at these parameters").

    Parameters
    ----------
    key : str
        The link's key, ``chains[i].links[k]``.
    at : dict of str -> float
        ``length``, ``com``, ``mass``, ``inertia`` at those values.
    shown : dict
        What the message shows for each field (the description's text).
    where : str
        Which values these are.

    Raises
    ------
    DescriptionError
        Naming the field.
    """
    # The length, mass and inertia first: a centre of mass weighted by masses is not finite
    # where they sum to 0, and that sum is what the message must name.
    for k in ("length", "mass", "inertia"):
        check_finite(f"{key}.{k}", at[k], shown[k], where)
        if not at[k] > 0:
            raise description_error(
                f"{key}.{k}", f"{_valued(shown[k], at[k])} {where}: must be > 0"
            )
    check_finite(f"{key}.com", at["com"], shown["com"], where)
    if not 0 <= at["com"] <= at["length"]:
        raise description_error(f"{key}.com", f"{_valued(shown['com'], at['com'])} {where}: the "
                                "centre of mass must lie on the link, 0 <= com <= length = "
                                f"{at['length']:g}")  # fmt: skip


def check_finite(key: str, value: float, shown: object, where: str) -> None:
    """Refuse a description's value ``key`` that is not finite at the values ``where`` names
    (a division by zero, an overflow there), showing its text ``shown``.

    Raises
    ------
    DescriptionError
        ``KEY: 'TEXT' = inf WHERE: needs a finite value``.
    """
    if not math.isfinite(value):
        raise description_error(key, f"{_valued(shown, value)} {where}: needs a finite value")


def _valued(shown: object, value: float) -> str:
    """``'m1 / 2' = 0.4``, or the number alone where the description wrote that number."""
    try:
        same = float(shown) == value  # a literal: 0, 0.9, "0.900000000000000"
    except (TypeError, ValueError):
        same = False
    return f"{value:g}" if same else f"{shown!r} = {value:g}"


#: Largest description file read (bytes): a real one is a few kB.
MAX_DESCRIPTION_BYTES = 2**20

#: Folder of the built-in mechanisms' descriptions, ``NAME.toml`` each.
BUILTIN_FOLDER = Path(__file__).resolve().parent / "mechanisms"


@functools.cache
def builtin_mechanisms() -> tuple[str, ...]:
    """Names of the built-in mechanisms (``five-bar``, ``two-link-arm`` ...)."""
    return tuple(sorted(p.stem for p in BUILTIN_FOLDER.glob("*.toml")))


@functools.cache
def _builtin_text(name: str) -> str:
    return (BUILTIN_FOLDER / f"{name}.toml").read_text(encoding="utf-8")


def builtin_source(name: str) -> str:
    """Where the built-in description ``name`` comes from, as a mechanism's ``source`` says it
    (``"built-in NAME"``; a file's is its path)."""
    return f"built-in {name}"


def description_text(name_or_path: str | Path) -> tuple[str, str]:
    """The TOML text of a built-in mechanism by name, or of a file by path, and where it came
    from (``"built-in NAME"`` or the path).

    Parameters
    ----------
    name_or_path : str or Path
        A name of :func:`builtin_mechanisms`, or the path of a ``.toml`` description.

    Raises
    ------
    DescriptionError
        Neither a built-in name nor a readable ``.toml`` file.
    """
    text = str(name_or_path)
    if text in builtin_mechanisms():
        return _builtin_text(text), builtin_source(text)
    if not text.endswith(".toml"):
        raise DescriptionError(f"mechanism {text!r}: allowed {', '.join(builtin_mechanisms())} "
                               "or a FILE.toml")  # fmt: skip
    try:
        # Not a regular file (a FIFO, a device, a folder): reading would block or mean nothing.
        if not stat.S_ISREG(os.stat(text).st_mode):
            raise DescriptionError(f"mechanism file {text!r}: not a regular file")
        with open(text, "rb") as fh:
            raw = fh.read(MAX_DESCRIPTION_BYTES + 1)
    except OSError as exc:
        raise DescriptionError(
            f"mechanism file {text!r}: cannot be read ({exc.strerror})"
        ) from None
    if len(raw) > MAX_DESCRIPTION_BYTES:
        raise DescriptionError(f"mechanism file {text!r}: larger than "
                               f"{MAX_DESCRIPTION_BYTES // 2**20} MiB; not a description")  # fmt: skip
    try:
        return raw.decode("utf-8"), text
    except UnicodeDecodeError as exc:
        raise DescriptionError(
            f"mechanism file {text!r}: not UTF-8 text (byte {exc.start})"
        ) from None
