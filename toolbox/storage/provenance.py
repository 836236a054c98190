"""What a generated report says about where it came from (DESIGN §2)."""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import re
import shlex
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

from .atomic import write_text_atomic
from .outputs import STAMP, STAMP_PREFIX, check_report_namesake


def package_version(dist: str) -> str | None:
    """Installed version of distribution ``dist``, or None."""
    found = _version_from_folder_name(dist)
    if found is not None:
        return found
    # importlib.metadata parses the METADATA file with the email package: ~20 ms of imports,
    # which is why it is the fallback (an egg or a zip install), not the first way.
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _version_from_folder_name(dist: str) -> str | None:
    """The version in the name of ``dist``'s ``NAME-VERSION.dist-info`` folder on ``sys.path``
    (the wheel and editable installs' layout, PEP 427 and PEP 660), or None when there is none."""
    return _dist_info_versions().get(_normalised(dist))


def _normalised(dist: str) -> str:
    """A distribution's name as its ``dist-info`` folder may spell it, compared alike (PEP 503
    runs of ``-_.`` as one ``_``, lower case)."""
    return re.sub(r"[-_.]+", "_", dist).lower()


@functools.cache
def _dist_info_versions() -> dict[str, str]:
    """Every ``NAME-VERSION.dist-info`` folder's version on ``sys.path`` by its normalised
    name, the first on the path for each: the folders listed once for all distributions."""
    found: dict[str, str] = {}
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for name in names:
            if name.endswith(".dist-info") and "-" in name:
                dist, version = name[: -len(".dist-info")].split("-", 1)
                found.setdefault(_normalised(dist), version)
    return found


#: What a run's code is made of, relative to the repository: a change here is ``+dirty``.
SOURCES = ("derivation", "toolbox", "analysis", "pyproject.toml")


#: The folder holding the three packages (the source tree, or site-packages/fivebar_smc).
_PACKAGES = Path(__file__).resolve().parents[2]
#: The parts of ``toolbox`` a computed number depends on (not the app, the CLI or the ports).
_COMPUTING_PARTS = ("codegen", "controllers", "dynamics", "sim", "storage", "studies", "errors.py")


def computing_sources() -> tuple[Path, ...]:
    """The files every computed result is made from: the modules and C drivers of the numeric
    layers, the analysis, the derivation and the built-in descriptions (not the app, the
    command line or the reports). Part of the key of every cached result, so that a change to
    any of them recomputes what it made."""
    toolbox = _PACKAGES / "toolbox"
    found = [p for part in _COMPUTING_PARTS
             for p in ((toolbox / part).rglob("*") if (toolbox / part).is_dir() else [toolbox / part])
             if p.suffix in (".py", ".c", ".h")]  # fmt: skip
    found += [*(_PACKAGES / "analysis").rglob("*.py"), *(_PACKAGES / "derivation").rglob("*.py"),
              *(_PACKAGES / "derivation").rglob("*.toml")]  # fmt: skip
    return tuple(sorted(p for p in found if "__pycache__" not in p.parts))


@functools.cache
def sources_digest() -> str:
    """A hash of :func:`computing_sources` (names, relative to the packages, and bytes), read
    once per process."""
    h = hashlib.sha256()
    for path in computing_sources():
        h.update(str(path.relative_to(_PACKAGES)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:20]


@functools.cache
def git_commit() -> str | None:
    """The commit of the checkout the package runs from (see :func:`commit_of`), or None.

    None for an installed copy (no ``.git`` beside the package's folders) or without git.
    """
    return commit_of(Path(__file__).resolve().parents[2])  # toolbox/storage/ -> the repository


def commit_of(root: Path) -> str | None:
    """The commit checked out at ``root``, with ``+dirty`` when :data:`SOURCES` there have
    changes (untracked files included): a regenerated report is not a change of the code that
    made it. None without a repository there, or without git."""
    if not (root / ".git").exists():
        return None
    try:
        # One git process, not two (rev-parse and status): the branch header names the commit,
        # the other lines are the sources' changes.
        lines = subprocess.run(["git", "-C", str(root), "status", "--porcelain=v2", "--branch",
                                "--", *SOURCES], capture_output=True, text=True, timeout=10,
                               check=True).stdout.splitlines()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    head = next((line.split()[2] for line in lines if line.startswith("# branch.oid ")), None)
    if head is None or head == "(initial)":  # no commit yet
        return None
    dirty = any(not line.startswith("#") for line in lines)
    return head + ("+dirty" if dirty else "")


def software() -> dict[str, str | None]:
    """Versions of the package (and its git commit) and of the libraries a run depends on."""
    return dict(_software())


@functools.cache
def _software() -> dict[str, str | None]:
    # Read once per process: each metadata look-up parses a file.
    return {
        "fivebar_smc": package_version("fivebar-smc"),
        "git_commit": git_commit(),
        "python": platform.python_version(),
        **{name: package_version(name) for name in ("casadi", "numpy", "sympy", "mujoco")},
    }


def machine_description() -> str:
    """CPU model, core count, OS and Python version, on one line."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}, "
        f"Python {platform.python_version()}"
    )


def stamp(seconds: float, note: str = "") -> str:
    """'Made by fivebar-smc V on DATE, on MACHINE, in S s (note).'"""
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    version = package_version("fivebar-smc") or "(not installed)"
    extra = f" ({note})" if note else ""
    return (
        f"{STAMP_PREFIX}{version} on {when}, on {machine_description()}, in {seconds:.2f} s{extra}."
    )


def regenerate_command(*words: object, out: Path | str = "reports", **options: object) -> str:
    """The command that writes a report again: ``fivebar-smc`` and ``words``, then ``--out``
    unless it is the default folder ``reports``, then each option given (not None), each
    word quoted for a shell where it needs to be."""
    argv = ["fivebar-smc", *map(str, words)]
    if Path(out) != Path("reports"):
        argv += ["--out", str(out)]
    for name, value in options.items():
        if value is not None:
            argv += [
                f"--{name.replace('_', '-')}",
                f"{value:g}" if isinstance(value, float) else str(value),
            ]
    return " ".join(shlex.quote(w) for w in argv)


def write_report(path: Path, text: str) -> bool:
    """Write a generated report, unless ``path`` already holds the same text but for its
    stamp lines (:func:`stamp`): a report regenerated from unchanged code leaves its file,
    and so a checkout, untouched; the stamp then says when that content was made.

    Parameters
    ----------
    path : Path
        The report's file.
    text : str
        Its new text, stamp included.

    Returns
    -------
    bool
        Whether the file was written.

    Raises
    ------
    InputError
        ``path`` cannot be written, or holds a file that is not a report this package wrote
        (no stamp line): a file of the user's is never replaced.
    """
    path = Path(path)
    try:
        old = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        old = None
    except (OSError, UnicodeDecodeError):
        old = ""  # there, but not a report's text: refused as a file of the user's
    if old is not None:
        check_report_namesake(path, old)
    if old is not None and _without_stamp(old) == _without_stamp(text):
        return False
    write_text_atomic(Path(path), text)
    return True


def _without_stamp(text: str) -> list[str]:
    return [STAMP.sub("", line) for line in text.splitlines()]
