"""Which command wrote a file of an output folder, as far as the file itself tells, so that
a folder holds one command's files: a command never writes into a folder holding another
command's files, nor replaces a namesake that tells of no command (the user's own), and a
folder's run is the one ``simulate --from`` and ``analyze`` read."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError

#: Files only one command writes, by name.
_BY_NAME = {
    "result.npz": "simulate", "result.csv": "simulate", "result.png": "simulate",
    "samples.csv": "sweep", "histograms.png": "sweep", "tuning.json": "tune",
    "provenance.json": "export --controller", "closed_loop.c": "export --controller",
}  # fmt: skip
#: The largest record read to tell its maker (a command's own is a few kB).
_MAX_RECORD_BYTES = 1 << 22


def written_by(path: Path) -> str | None:
    """The command that wrote ``path`` (``"simulate"``, ``"sweep"``, ``"tune"``, ``"export"``
    or ``"export --controller"``), told by its name or, for the names two commands write
    (``summary.json``, ``README.md``), by what it holds; None where it does not tell (a file of
    the user's, or one no command writes)."""
    path = Path(path)
    if path.name in _BY_NAME:
        return _BY_NAME[path.name]
    if path.name not in ("summary.json", "README.md") or not path.is_file():
        return None
    try:
        with path.open("rb") as f:
            text = f.read(_MAX_RECORD_BYTES).decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    if path.name == "README.md":
        first = text.split("\n", 1)[0]
        if ": C code of " in first and first.endswith("dynamics"):
            return "export"
        return "export --controller" if ": a deployable " in first else None
    try:
        record = json.loads(text)
    except (ValueError, RecursionError):  # not JSON, or nested too deep to read
        return None
    if not isinstance(record, dict):
        return None
    if "simulated_s" in record and "integrator" in record:
        return "simulate"
    return "sweep" if "samples" in record and "summary" in record else None


#: The commands whose files tell their maker (:func:`written_by`).
TELLING = frozenset(_BY_NAME.values()) | {"export"}


def check_namesake(existing: Path, maker: str | None) -> None:
    """Refuse to replace ``existing`` with a file ``maker`` writes when another command wrote
    it, or when it does not tell that a command wrote it at all (:func:`written_by`: a
    ``README.md`` or ``summary.json`` of the user's own). A file ``maker``'s does not tell
    (None) replaces its namesake, as does a command's own.

    Raises
    ------
    InputError
        Naming the file, who wrote it and what to do.
    """
    if maker not in TELLING or not existing.is_file():  # files that tell of no maker: replaced
        return
    found = written_by(existing)
    if found == maker:
        return
    who = f"was written by {found}" if found else "is not a file a fivebar-smc command wrote"
    raise InputError(
        f"output {str(existing.parent)!r}: its {existing.name} {who}, and {maker} would replace "
        f"it; give {maker} another folder (a folder holds one command's files)"
    )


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
