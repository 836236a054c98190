"""Which command wrote a file of an output folder, as the file itself tells, so that a folder
holds one command's files: a command never writes into a folder holding another command's
files, nor replaces a namesake that tells of no command (the user's own, whatever its name),
and a folder's run is the one ``simulate --from`` and ``analyze`` read.

Every file such a command writes tells its maker by what it holds, not by its name: a
record's keys, a CSV's header, the members of a run's NPZ, a PNG's ``Software`` text
(:func:`png_software`), a C file's first comment (:func:`c_header`), a README's first line.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

from ..errors import InputError

#: The files only one command writes, by name: such a file is that command's only where
#: what it holds says so too.
_BY_NAME = {
    "result.npz": "simulate", "result.csv": "simulate", "result.png": "simulate",
    "samples.csv": "sweep", "histograms.png": "sweep", "tuning.json": "tune",
    "provenance.json": "export --controller", "closed_loop.c": "export --controller",
}  # fmt: skip
#: The largest record read to tell its maker (a command's own is a few kB).
_MAX_RECORD_BYTES = 1 << 22
#: What a file's first bytes must say to tell its maker: the text chunks ahead of a PNG's
#: pixels (a C file's first line is read from its first 512).
_HEAD_BYTES = 1 << 16
_SOFTWARE = "fivebar-smc "
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


#: How a generated report's stamp starts (:func:`~fivebar_smc.toolbox.storage.provenance.stamp`).
STAMP_PREFIX = "Made by fivebar-smc "
#: The whole stamp, wherever it stands in a line (a mechanism report's is mid-sentence); the
#: machine's description has commas of its own, so it ends at the first ", in S s".
STAMP = re.compile(re.escape(STAMP_PREFIX) + r".*?, in [0-9.]+ s(?: \([^)]*\))?\.")


def check_report_namesake(path: Path) -> None:
    """Refuse to replace ``path`` with a generated report (Markdown: ``derive``'s, ``report``'s)
    unless it is one: a file there without a stamp line is the user's own.

    Raises
    ------
    InputError
        Naming the file and what to do.
    """
    path = Path(path)
    if not path.exists():
        return
    try:
        stamped = path.is_file() and STAMP.search(_head(path, _MAX_RECORD_BYTES).decode("utf-8"))
    except (OSError, UnicodeDecodeError):
        stamped = None
    if not stamped:
        raise InputError(
            f"output {str(path)!r}: is not a report fivebar-smc wrote (it has no "
            f"'{STAMP_PREFIX.strip()}' line), and this command would replace it; give another "
            "--out folder"
        )


def png_software(command: str) -> dict[str, str]:
    """The PNG metadata a command's figure carries (Matplotlib's ``savefig(metadata=...)``):
    its ``Software`` text names the command, which :func:`written_by` reads back."""
    return {"Software": _SOFTWARE + command}


def c_header(command: str) -> str:
    """The first line of every C file a command writes, which :func:`written_by` reads back."""
    return f"/* Written by {_SOFTWARE}{command}: generated code, do not edit; {command} again. */\n"


def write_generated_c(generate: Callable[[str], object], folder: Path, command: str) -> None:
    """Write the C files ``generate(prefix)`` makes (CasADi's ``CodeGenerator.generate``) into
    ``folder``, each headed by :func:`c_header`.

    They are generated in a private temporary folder first: CasADi refuses a path that holds
    one of its file names (an output folder named ``build_arm_dynamics.c``, say).
    """
    with tempfile.TemporaryDirectory(prefix="fivebar-smc-c-") as tmp:
        generate(tmp + os.sep)
        for made in sorted(Path(tmp).iterdir()):
            text = made.read_text(encoding="utf-8")
            (Path(folder) / made.name).write_text(c_header(command) + text, encoding="utf-8")


def written_by(path: Path) -> str | None:
    """The command that wrote ``path`` (``"simulate"``, ``"sweep"``, ``"tune"``, ``"export"``,
    ``"export --controller"``, or ``"report"`` for its figures), as what it holds tells; None where it does not tell (a
    file of the user's, whatever its name, or one no such command writes). A file named as
    one command's (``result.csv`` ...) is that command's only where its content says so."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        told = _told(path)
    except (OSError, UnicodeDecodeError, ValueError, RecursionError, zipfile.BadZipFile):
        return None  # unreadable, or not what its kind holds: it tells of no command
    named = _BY_NAME.get(path.name)
    return told if named is None or told == named else None


def _head(path: Path, size: int = _HEAD_BYTES) -> bytes:
    with path.open("rb") as f:
        return f.read(size)


def _told(path: Path) -> str | None:
    """The maker ``path``'s content names, by its kind (see the module)."""
    suffix = path.suffix
    if suffix == ".npz":
        with zipfile.ZipFile(path) as z:  # a run's arrays and its metadata (storage.saved)
            names = set(z.namelist())
        return "simulate" if {"metadata.npy", "t.npy", "u.npy"} <= names else None
    if suffix == ".png":
        return _png_command(_head(path))
    if suffix in (".c", ".h"):
        first = _head(path, 512).decode("utf-8").split("\n", 1)[0]
        for command in ("export --controller", "export"):  # the longer name first
            if first.startswith(f"/* Written by {_SOFTWARE}{command}:"):
                return command
        return None
    if suffix == ".csv":  # its first line whole: a run's metadata grows with its description
        with path.open("rb") as f:
            first = f.readline(_MAX_RECORD_BYTES).decode("utf-8").rstrip("\r\n")
        if first.startswith("# {"):  # a run's CSV: its metadata as JSON on the first line
            record = json.loads(first[2:])
            return "simulate" if _made_here(record) and "integrator" in record else None
        columns = first.split(",")
        return "sweep" if columns[0] == "sample" and SWEEP_COLUMNS <= set(columns) else None
    if path.name == "README.md":
        lines = _head(path, 4096).decode("utf-8").split("\n", 3)
        first, said = lines[0], " ".join(lines[1:3]).strip()
        if ": C code of " in first and said.startswith("Generated by `fivebar-smc export` "):
            return "export"
        if ": a deployable " in first and said.startswith(
            "Generated by `fivebar-smc export --controller "
        ):
            return "export --controller"
        return None
    if suffix != ".json":
        return None
    record = json.loads(_head(path, _MAX_RECORD_BYTES).decode("utf-8"))
    if not _made_here(record):
        return None
    if "simulated_s" in record and "integrator" in record:
        return "simulate"
    if "samples" in record and "summary" in record:
        return "sweep"
    if {"space", "best", "baseline"} <= set(record):
        return "tune"
    return "export --controller" if {"estimator", "controller"} <= set(record) else None


#: Columns every sweep's ``samples.csv`` has besides its drawn parameters (a test holds them
#: to the sweep's own).
SWEEP_COLUMNS = frozenset({"diverged_at_s", "steady_max_joint_error_rad", "tv_per_s",
                           "hf_power_fraction"})  # fmt: skip


def _made_here(record: object) -> bool:
    """Whether a record carries this package's provenance: its version, at the top (an
    export's ``provenance.json``) or under ``provenance`` (every other record)."""
    if not isinstance(record, dict):
        return False
    provenance = record.get("provenance", record)
    return isinstance(provenance, dict) and isinstance(provenance.get("fivebar_smc"), str)


def _png_command(head: bytes) -> str | None:
    """The command a PNG's ``Software`` text names (:func:`png_software`), read from the text
    chunks ahead of its pixels; None where there is none."""
    if not head.startswith(_PNG_SIGNATURE):
        return None
    at = len(_PNG_SIGNATURE)
    while at + 8 <= len(head):
        length, kind = int.from_bytes(head[at : at + 4], "big"), head[at + 4 : at + 8]
        if kind in (b"IDAT", b"IEND"):
            return None
        data = head[at + 8 : at + 8 + length]
        if kind == b"tEXt" and data.startswith(b"Software\0"):
            text = data[len(b"Software\0") :].decode("latin-1")
            return text[len(_SOFTWARE) :] if text.startswith(_SOFTWARE) else None
        at += 12 + length
    return None


#: The commands whose files tell their maker (:func:`written_by`).
TELLING = frozenset(_BY_NAME.values()) | {"export", "report"}


def check_namesake(existing: Path, maker: str | None, new: Path | None = None) -> None:
    """Refuse to replace ``existing`` with a file ``maker`` writes when another command wrote
    it, or when it does not tell that a command wrote it at all (:func:`written_by`: a file of
    the user's own, whatever its name). A file ``maker``'s does not tell (None) replaces its
    namesake, as does a command's own; but an export's ``README.md`` (given as ``new``)
    replaces only the README of the same export: a folder holds one export.

    Raises
    ------
    InputError
        Naming the file, who wrote it and what to do.
    """
    if maker not in TELLING or not existing.is_file():  # files that tell of no maker: replaced
        return
    found = written_by(existing)
    if found == maker and new is not None and existing.name == "README.md":
        theirs, ours = _export_name(existing), _export_name(new)
        if theirs != ours:
            raise InputError(
                f"output {str(existing.parent)!r}: holds the {found} of {theirs}, and {maker} "
                f"of {ours} would mix its files with them; give it another folder (a folder "
                "holds one export)"
            )
    if found == maker:
        return
    who = f"was written by {found}" if found else "is not a file a fivebar-smc command wrote"
    raise InputError(
        f"output {str(existing.parent)!r}: its {existing.name} {who}, and {maker} would replace "
        f"it; give {maker} another folder (a folder holds one command's files)"
    )


def _export_name(readme: Path) -> str:
    """The C basename an export's README is of: its heading's ``# NAME:``."""
    return _head(readme, 4096).decode("utf-8").split("\n", 1)[0].removeprefix("# ").split(":")[0]


def check_folder(dest: Path, maker: str | None) -> None:
    """Refuse to write ``maker``'s files into ``dest`` when it holds another command's (as
    their files tell, :func:`written_by`): a folder holds one command's files, so
    ``simulate --from`` and ``analyze`` of it read one run. Files that do not tell (the
    user's own) are no obstacle.

    Raises
    ------
    InputError
        Naming the folder, the other command and one of its files.
    """
    if maker not in TELLING or not Path(dest).is_dir():
        return
    for f in sorted(Path(dest).iterdir()):
        found = written_by(f) if f.is_file() else None
        if found is not None and found != maker:
            raise InputError(
                f"output {str(dest)!r}: holds {found}'s files ({f.name}), and {maker} would "
                f"mix its own with them; give {maker} another folder (a folder holds one "
                "command's files)"
            )
