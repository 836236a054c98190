"""Write files and folders so that a reader sees the old version or the new, never half."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from ..errors import InputError
from .outputs import check_folder, check_namesake, check_report_namesake, written_by


def writable_folder(dest: Path) -> Path:
    """Create the folder that will hold ``dest`` if needed and return it.

    Raises
    ------
    InputError
        The folder cannot be created or written.
    """
    parent = Path(dest).absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(
            f"output {str(dest)!r}: cannot create folder {str(parent)!r} ({exc.strerror}); "
            "give a writable path"
        ) from None
    if not os.access(parent, os.W_OK):
        raise InputError(f"output {str(dest)!r}: folder {str(parent)!r} is not writable")
    return parent


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _public(path: Path, folder: bool) -> None:
    """tempfile makes private (0600/0700) files; give the result the usual umask mode."""
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


def write_text_atomic(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` in one rename.

    Raises
    ------
    InputError
        ``path`` cannot be written.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"output {str(path)!r}: is a folder, a file path is needed")
    parent = writable_folder(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        _public(Path(tmp), folder=False)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def check_output_folder(
    dest: Path, writes: tuple[str, ...] = (), made_by: str | None = None
) -> Path:
    """Refuse, before any computation, an output folder that cannot be written.

    The check is a trial, not a reading of permission bits (which say yes to root on
    ``/proc``, and nothing of a read-only mount): an existing ``dest`` must take a new
    file; for a ``dest`` that does not exist yet, the folders it needs are made inside a
    temporary folder beside its nearest existing ancestor, under the same names. Only
    what the trial made is removed; nothing else is created or touched. What ``dest``
    already holds is kept: see :func:`publish_folder`.

    Parameters
    ----------
    dest : Path
        The output folder a command will write into.
    writes : tuple of str
        What the command writes inside it: file names, and folder names ending in ``/``;
        one that exists must be of that kind, and not written by another command than
        ``made_by`` (:func:`~fivebar_smc.toolbox.storage.outputs.check_namesake`).
    made_by : str, optional
        The command (``"simulate"``, ``"sweep"`` ...).

    Returns
    -------
    Path
        ``dest``.

    Raises
    ------
    InputError
        ``dest`` is a file, lies below one, or cannot be created or written; or something
        it writes exists as the other kind.
    """
    dest = Path(dest)
    if dest.exists():
        if not dest.is_dir():
            raise InputError(f"output {str(dest)!r}: exists and is not a folder")
        _try_writing(dest, dest, ())
        for name in writes:
            target = dest / name.rstrip("/")
            if name.endswith("/") and target.exists() and not target.is_dir():
                raise InputError(f"output {str(target)!r}: exists and is not a folder; "
                                 f"{str(dest)!r} needs a folder there")  # fmt: skip
            if not name.endswith("/") and target.is_dir():
                raise InputError(f"output {str(target)!r}: is a folder, a file is written there")
            if name.endswith(".md") and name != "README.md":  # a generated report, stamped
                check_report_namesake(target)  # (derive's and report's alike)
            else:
                check_namesake(target, made_by)
        check_folder(dest, made_by)
        return dest
    probe = dest.absolute().parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(
            f"output {str(dest)!r}: cannot create folder {str(dest)!r} ({str(probe)!r} is a "
            "file); give a writable path"
        )
    _try_writing(dest, probe, dest.absolute().relative_to(probe).parts)
    return dest


def _try_writing(dest: Path, folder: Path, missing: tuple[str, ...]) -> None:
    """Make a temporary folder in ``folder`` and the ``missing`` folders inside it, then remove
    what was made; :class:`InputError` naming ``dest`` if any of it fails."""
    try:
        trial = Path(tempfile.mkdtemp(prefix=".fivebar-smc-write-trial-", dir=folder))
    except OSError as exc:
        raise InputError(f"output {str(dest)!r}: cannot write in {str(folder)!r} "
                         f"({exc.strerror}); give a writable path") from None  # fmt: skip
    try:
        if missing:
            trial.joinpath(*missing).mkdir(parents=True)
    except OSError as exc:
        raise InputError(f"output {str(dest)!r}: cannot create folder {str(dest)!r} "
                         f"({exc.strerror}); give a writable path") from None  # fmt: skip
    finally:
        shutil.rmtree(trial, ignore_errors=True)


def publish_folder(dest: Path, fill: Callable[[Path], object]) -> list[Path]:
    """Build the files of a folder with ``fill(tmp)`` beside ``dest``, then move them into it.

    A new ``dest`` appears whole, in one rename. Into an existing ``dest`` each
    file ``fill`` wrote replaces its namesake in one rename (a reader sees the old
    file or the new one, never half), unless the folder holds another command's files or
    the namesake tells of no command
    (:func:`~fivebar_smc.toolbox.storage.outputs.check_folder` and ``check_namesake``: then
    nothing is written); everything else in ``dest`` is left as it is: nothing this call
    did not write is ever deleted. A failure in ``fill``
    removes the temporary folder and leaves ``dest`` as it was.

    Parameters
    ----------
    dest : Path
        The output folder.
    fill : callable (Path) -> object
        Writes the files (and subfolders) into the temporary folder it is given.

    Returns
    -------
    list of Path
        What ``fill`` wrote, as it now is in ``dest`` (its top-level files and folders),
        sorted: not what ``dest`` held already.

    Raises
    ------
    InputError
        ``dest`` cannot be written.
    """
    dest = Path(dest)
    check_output_folder(dest)
    parent = writable_folder(dest)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.new-", dir=parent))
    try:
        fill(tmp)
        makers = set()
        for item in tmp.iterdir():  # a namesake another command wrote is never replaced
            makers.add(maker := written_by(item))
            check_namesake(dest / item.name, maker, new=item)
        for maker in makers - {None}:  # nor mixed with another command's files
            check_folder(dest, maker)
        _public(tmp, folder=True)
        written = sorted(dest / p.name for p in tmp.iterdir())
        if not dest.exists():
            try:
                os.replace(tmp, dest)
                return written
            except OSError:  # another process made it meanwhile: merge into it
                pass
        _merge(tmp, dest)
        return written
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _merge(src: Path, dest: Path) -> None:
    """Move every file of ``src`` onto its namesake in ``dest``, recursively; keep the rest."""
    dest.mkdir(exist_ok=True)
    for item in sorted(src.iterdir()):
        target = dest / item.name
        if item.is_dir():
            if target.exists() and not target.is_dir():
                raise InputError(f"output {str(target)!r}: exists and is not a folder")
            _merge(item, target)
        else:
            if target.is_dir():
                raise InputError(f"output {str(target)!r}: is a folder, a file is written there")
            os.replace(item, target)
