"""What the cache holds, and pruning the entries nobody has used for a while.

The cache (:mod:`fivebar_smc.toolbox.storage.cache`) keeps every build it is asked for, keyed by
its inputs, so it only grows: each new version of the toolbox, mechanism or setting adds
entries and none are dropped. :func:`cache_entries` lists what is there, :func:`prune` removes
what has not been used since a given time.

An entry counts as the cache's own only when it is what :func:`~.cache.cached_build` publishes:
a folder ``<name>-<key>`` (``key`` 20 hexadecimal digits) directly in the cache's folder, owned
by this user, not a symbolic link, holding a ``manifest.json`` that names the same key.
Anything else in the folder (a user's file, another tool's folder, an entry being built) is
neither counted nor touched. Each use of an entry sets its folder's modification time
(:func:`~.cache.mark_used`), so an entry's last use is the later of its publication and its
last hit.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from .cache import MANIFEST, cache_root, file_in_the_way, untrusted_reason

#: An entry's folder name: what it holds, a dash and its key.
ENTRY_NAME = re.compile(r"(?P<kind>.+)-(?P<key>[0-9a-f]{20})")
DAY_S = 86400.0


@dataclass(frozen=True)
class CacheEntry:
    """One entry of the cache.

    Attributes
    ----------
    path : Path
        Its folder.
    kind : str
        What it holds (``rollout``, ``run-plan``, ``tuning`` ...): the name it was built under.
    size_bytes : int
        The bytes of its files.
    last_used : float
        Its last use or its publication, whichever is later (POSIX time, s).
    """

    path: Path
    kind: str
    size_bytes: int
    last_used: float


def _own_entry(folder: Path, uid: int) -> CacheEntry | None:
    """``folder`` as an entry of the cache, or None when it is not one the cache published."""
    match = ENTRY_NAME.fullmatch(folder.name)
    if match is None:
        return None
    try:
        st = folder.lstat()
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid:  # a link, a file, someone else's
            return None
        manifest = json.loads((folder / MANIFEST).read_text())
        if not isinstance(manifest, dict) or manifest.get("key") != match["key"]:
            return None
        size = sum(p.lstat().st_size for p in folder.rglob("*") if not p.is_dir())
    except (OSError, ValueError):
        return None
    return CacheEntry(folder, match["kind"], size, st.st_mtime)


def _folder(root: Path | None) -> Path:
    """The cache's folder (default :func:`~.cache.cache_root`), which may not exist yet.

    Raises
    ------
    InputError
        It is something other than a folder.
    """
    root = cache_root() if root is None else Path(root)
    blocked = file_in_the_way(root)
    if blocked == root:
        raise InputError(
            f"cache folder {str(root)!r} is not a folder (set FIVEBAR_SMC_CACHE to one)"
        )
    if blocked is not None:
        raise InputError(f"cache folder {str(root)!r} cannot exist: {str(blocked)!r} is a file "
                         "(set FIVEBAR_SMC_CACHE to a folder)")  # fmt: skip
    return root


def cache_entries(root: Path | None = None) -> list[CacheEntry]:
    """The cache's own entries (see the module's docstring), the least recently used first.

    Parameters
    ----------
    root : Path, optional
        The cache's folder (default :func:`~.cache.cache_root`); one that does not exist holds
        no entries.

    Raises
    ------
    InputError
        ``root`` is something other than a folder.
    """
    root = _folder(root)
    if not root.is_dir():
        return []
    uid = os.geteuid()  # another user's folder in this cache is not this user's to count or remove
    found = (_own_entry(p, uid) for p in root.iterdir())
    return sorted((e for e in found if e is not None), key=lambda e: (e.last_used, e.path.name))


def check_days(days: float) -> float:
    """``days`` as a float if it is a finite number >= 0 (``-0`` as 0).

    Raises
    ------
    InputError
        Naming the value and what is allowed.
    """
    if isinstance(days, bool) or not isinstance(days, int | float) or not 0 <= days < float("inf"):
        raise InputError(f"unused for {days!r} days: needs a number of days >= 0")
    return float(days) + 0.0


def prune(
    unused_days: float, *, root: Path | None = None, dry_run: bool = False, now: float | None = None
) -> list[CacheEntry]:
    """Remove the cache's own entries not used in the last ``unused_days`` days.

    A removed entry is built again when it is next needed, from the same inputs (a run that
    needs it takes its first-run time again). Each entry is moved aside in one rename before
    it is deleted, so a process that looks for it finds it whole or not at all.

    Parameters
    ----------
    unused_days : float
        Keep every entry used (or published) within this many days; 0 removes every entry.
    root : Path, optional
        The cache's folder (default :func:`~.cache.cache_root`).
    dry_run : bool
        Only list what would go.
    now : float, optional
        The current POSIX time (s; default the clock's).

    Returns
    -------
    list of CacheEntry
        The entries removed (or, with ``dry_run``, that would be), least recently used first.

    Raises
    ------
    InputError
        ``unused_days`` not a number >= 0, a cache "folder" that is not one, or one that
        another user could have written (nothing is removed from it).
    """
    days = check_days(unused_days)
    root = _folder(root)
    if root.is_dir() and (why := untrusted_reason(root, contents=False)) is not None:
        raise InputError(f"cache folder not pruned: {why}")
    cutoff = (time.time() if now is None else now) - days * DAY_S
    old = [e for e in cache_entries(root) if e.last_used < cutoff]
    if dry_run:
        return old
    removed = []
    for entry in old:
        try:
            if entry.path.lstat().st_mtime >= cutoff:  # used since it was listed: kept
                continue
        except OSError:  # moved or removed by another process meanwhile
            continue
        aside = Path(tempfile.mkdtemp(prefix=".pruned-", dir=root))
        try:
            entry.path.rename(aside / "entry")
        except OSError:  # moved or removed by another process meanwhile: left as it is
            shutil.rmtree(aside, ignore_errors=True)
            continue
        shutil.rmtree(aside, ignore_errors=True)
        removed.append(entry)
    return removed


def by_kind(entries: list[CacheEntry]) -> dict[str, list[CacheEntry]]:
    """``entries`` grouped by what they hold, each group in the order given."""
    kinds: dict[str, list[CacheEntry]] = {}
    for e in entries:
        kinds.setdefault(e.kind, []).append(e)
    return kinds


def summary_lines(entries: list[CacheEntry], root: Path, *, now: float | None = None) -> list[str]:
    """What :func:`cache_entries` found, by kind: entries, size and the oldest last use.

    Parameters
    ----------
    entries : list of CacheEntry
        The entries to describe.
    root : Path
        The cache's folder (named on the first line).
    now : float, optional
        The current POSIX time (s; default the clock's).
    """
    now = time.time() if now is None else now
    total = sum(e.size_bytes for e in entries)
    lines = [f"cache {root}: {len(entries)} entries, {size_text(total)}"]
    kinds = by_kind(entries)
    width = max((len(k) for k in kinds), default=0)
    for kind, group in sorted(kinds.items(), key=lambda kv: -sum(e.size_bytes for e in kv[1])):
        days = (now - min(e.last_used for e in group)) / DAY_S
        count = f"{len(group)} {'entry' if len(group) == 1 else 'entries'}"
        lines.append(f"  {kind:{width}s} {count:>13s} {size_text(sum(e.size_bytes for e in group)):>9s}"
                     f"   least recently used {days:.1f} days ago")  # fmt: skip
    return lines


def size_text(n: int) -> str:
    """``n`` bytes in B, kB, MB or GB (powers of 1000), as the listing prints them."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"
