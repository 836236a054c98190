"""Reading files that someone else may have written: bounded in size, parsed as data only.

Scenario files and result records travel between people; each reader here turns every way
such a file can be wrong (unreadable, not UTF-8, too large, not valid TOML or JSON, nested
past the parser's recursion limit) into one :class:`~fivebar_smc.toolbox.errors.InputError`
line naming the file. Nothing read is ever evaluated.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from ..errors import InputError

#: Largest settings file (a scenario, a record) read, in bytes: real ones are a few kB.
MAX_SETTINGS_BYTES = 4 * 2**20


def read_settings_text(path: Path, what: str) -> str:
    """The text of a small settings file (a scenario, a record), at most
    :data:`MAX_SETTINGS_BYTES`.

    Parameters
    ----------
    path : Path
        The file.
    what : str
        What it is, for the message (``"scenario file"``).

    Raises
    ------
    InputError
        Cannot be read, too large or not UTF-8, naming the file.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SETTINGS_BYTES + 1)
    except OSError as exc:
        raise InputError(f"{what} {str(path)!r}: cannot be read ({exc.strerror})") from None
    if len(raw) > MAX_SETTINGS_BYTES:
        raise InputError(f"{what} {str(path)!r}: larger than {MAX_SETTINGS_BYTES // 2**20} MiB; "
                         "not a settings file")  # fmt: skip
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{what} {str(path)!r}: not UTF-8 text (byte {exc.start})") from None


def parse_toml(text: str, what: str) -> dict:
    """``text`` as TOML; :class:`InputError` naming ``what`` if it is not valid TOML or is
    nested too deep for the parser."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{what}: not valid TOML ({exc})") from None
    except RecursionError:
        raise InputError(f"{what}: nested too deep to read") from None


def parse_json(text: str, what: str) -> object:
    """``text`` as JSON; :class:`InputError` naming ``what`` if it is not valid JSON or is
    nested too deep for the parser."""
    try:
        return json.loads(text)
    except RecursionError:
        raise InputError(f"{what}: nested too deep to read") from None
    except ValueError as exc:
        raise InputError(f"{what}: not valid JSON: {exc}") from None  # exc ends "(char N)"
