"""A content-addressed cache of generated artefacts, safe against corruption and races.

An entry is a folder ``<root>/<name>-<key>`` whose ``manifest.json`` lists every
file with its SHA-256. The key is a hash of everything the artefacts were made
from. An entry is trusted only when its manifest parses, names the same key and
every file matches its hash; otherwise it is rebuilt. A build is written into a
private temporary folder and published with one atomic ``rename``, so a reader
never sees half an entry and two processes building at once both succeed; where the system
has ``flock`` (Linux, macOS), the second waits on a lock file beside the entry while the
first builds and then loads its entry, so a build of minutes is not made twice (test
workers, the threads of a Dask worker, two terminals).

The cache holds compiled libraries that a run loads into its process, so it trusts
no one else (the rules of :func:`untrusted_reason`): its folder is created private to
the user (mode 0700), and a folder or entry that another user owns or can write is
never loaded, whatever its manifest says; the process then builds in a private
temporary folder instead, with one :class:`UntrustedCacheWarning`. The hashes catch
corruption; the permissions, tampering.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import os
import shutil
import stat
import tempfile
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # Windows: no flock; concurrent builds still both succeed
    fcntl = None

from .memo import memo

MANIFEST = "manifest.json"


def cache_root() -> Path:
    """The cache folder: ``$FIVEBAR_SMC_CACHE``, else ``$XDG_CACHE_HOME/fivebar-smc``,
    else ``~/.cache/fivebar-smc``."""
    env = os.environ.get("FIVEBAR_SMC_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "fivebar-smc"


class CacheFallbackWarning(UserWarning):
    """The cache folder cannot be written; a temporary one is used (rebuilt every process)."""


class UntrustedCacheWarning(CacheFallbackWarning):
    """The cache folder or an entry can be changed by someone else; it is not loaded, and the
    build happens in a private temporary folder."""


_FALLBACK = memo("temporary cache folders in use", 8)
_WARNED = memo("untrusted cache paths warned about", 64)


def untrusted_reason(path: Path, contents: bool = True, ancestors: bool = False) -> str | None:
    """Why ``path`` (a cache folder or entry, with everything in it) could have been changed
    by someone other than this user, or None if it could not.

    A folder or file is trusted when this user owns it, it is not a symbolic link, and
    neither its group nor others may write it (the cache's own builds are made so,
    whatever the umask). With ``ancestors``, each folder above ``path`` must also be owned
    by this user or by root, and not writable by everyone unless it is sticky (like
    ``/tmp``): otherwise anyone could swap ``path`` for their own. A group-writable folder
    above is allowed (a umask of 002 makes ``~/.cache`` so, for the user's own group).

    Parameters
    ----------
    path : Path
        An existing cache folder or entry.
    contents : bool
        Check everything inside ``path`` too, recursively (for an entry).
    ancestors : bool
        Check the folders above ``path`` too (for the cache's root).

    Returns
    -------
    str or None
        One line naming the path and the rule it breaks.
    """
    uid = os.geteuid()
    try:
        inside = contents and path.is_dir() and not path.is_symlink()
        for item in [path, *(path.rglob("*") if inside else ())]:
            st = item.lstat()
            if stat.S_ISLNK(st.st_mode):
                return f"{str(item)!r} is a symbolic link"
            if st.st_uid != uid:
                return f"{str(item)!r} is owned by user {st.st_uid}, not by this user ({uid})"
            if st.st_mode & 0o022:
                return f"{str(item)!r} can be written by others (mode {stat.S_IMODE(st.st_mode):o})"
        for folder in path.absolute().parents if ancestors else ():
            st = folder.stat()
            if st.st_uid not in (uid, 0):
                return f"{str(folder)!r}, above the cache, is owned by user {st.st_uid}"
            if st.st_mode & 0o002 and not st.st_mode & stat.S_ISVTX:
                return (f"{str(folder)!r}, above the cache, can be written by anyone and is not "
                        f"sticky (mode {stat.S_IMODE(st.st_mode):o})")  # fmt: skip
    except OSError as exc:
        return f"{str(path)!r} cannot be inspected ({exc.strerror})"
    return None


def _private_fallback(root: Path, why: str, category: type[Warning]) -> Path:
    """This process's private temporary cache folder in place of ``root``, with one warning;
    removed when the process exits (its builds were for this process alone)."""
    if str(root) not in _FALLBACK:
        folder = Path(tempfile.mkdtemp(prefix="fivebar-smc-cache-"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        _FALLBACK[str(root)] = folder
    if (str(root), why) not in _WARNED:
        _WARNED[(str(root), why)] = True
        warnings.warn(f"{why}; using {str(_FALLBACK[str(root)])!r} for this process (set "
                      "FIVEBAR_SMC_CACHE to a folder of your own to keep builds)", category,
                      stacklevel=4)  # fmt: skip
    return _FALLBACK[str(root)]


def file_in_the_way(path: Path) -> Path | None:
    """The first of ``path`` and the folders above it that exists, if it is not a folder (a
    file where the cache, or a folder above it, would be); else None."""
    for candidate in (path, *path.absolute().parents):
        if os.path.lexists(candidate):
            return None if candidate.is_dir() else candidate
    return None


def usable_cache_root() -> Path:
    """:func:`cache_root`, created private to the user (mode 0700) if it does not exist, when
    it can be written and is trusted (:func:`untrusted_reason`); else a private temporary
    folder, with one :class:`CacheFallbackWarning` (a read-only home, say) or
    :class:`UntrustedCacheWarning` naming both."""
    root = cache_root()
    try:
        root.parent.mkdir(parents=True, exist_ok=True)
        root.mkdir(mode=0o700, exist_ok=True)
        writable = os.access(root, os.W_OK | os.X_OK)
    except OSError:
        writable = False
    if not writable:
        blocked = file_in_the_way(root)
        if blocked is None:
            why = "cannot be written"
        elif blocked == root:
            why = "is not a folder"
        else:
            why = f"cannot be made ({str(blocked)!r} is a file)"
        return _private_fallback(root, f"cache folder {str(root)!r} {why}",
                                 CacheFallbackWarning)  # fmt: skip
    why = untrusted_reason(root, contents=False, ancestors=True)
    if why is not None and root.is_symlink():
        # A cache folder linked elsewhere (another disk, say): trusted if the link's own
        # folders and the folder it points to both are.
        target = root.resolve()
        why = untrusted_reason(root.parent, contents=False, ancestors=True) or untrusted_reason(
            target, contents=False, ancestors=True)  # fmt: skip
        if why is None:
            return target
    if why is not None:
        return _private_fallback(root, f"cache folder {str(root)!r} is not trusted: {why}",
                                 UntrustedCacheWarning)  # fmt: skip
    return root


def hash_key(parts: dict[str, object], files: Iterable[Path] = ()) -> str:
    """A short stable hash of JSON-serialisable ``parts`` and the bytes of ``files``."""
    h = hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode())
    for f in sorted(Path(x) for x in files):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:20]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def entry_is_valid(entry: Path, key: str) -> bool:
    """True if ``entry`` holds a complete, uncorrupted build for ``key``."""
    try:
        manifest = json.loads((entry / MANIFEST).read_text())
        if manifest.get("key") != key or not isinstance(manifest.get("files"), dict):
            return False
        return all(_sha256(entry / name) == digest for name, digest in manifest["files"].items())
    except (OSError, ValueError):
        return False


def _seal(folder: Path) -> None:
    """Take the write bits of group and others off everything in ``folder`` (a umask of 002
    would leave a build group-writable, and so untrusted)."""
    for item in folder.rglob("*"):
        if not item.is_symlink():
            item.chmod(stat.S_IMODE(item.lstat().st_mode) & ~0o022)


def _loadable(entry: Path, key: str) -> bool:
    """A trusted entry (:func:`untrusted_reason`) with a valid build for ``key``."""
    return untrusted_reason(entry) is None and entry_is_valid(entry, key)


def _entry_path(name: str, key: str) -> Path:
    """Where the entry ``name`` for ``key`` lives for this process: in the cache, or in this
    process's private folder when the cache or that entry is not trusted (one warning)."""
    root = usable_cache_root()
    entry = root / f"{name}-{key}"
    why = untrusted_reason(entry) if os.path.lexists(entry) else None
    if why is None:
        return entry
    fallback = _private_fallback(root, f"cache entry {entry.name!r} is not loaded: {why}",
                                 UntrustedCacheWarning)  # fmt: skip
    return fallback / entry.name


def cached_entry(name: str, key: str) -> Path | None:
    """The folder of a valid, trusted entry ``name`` for ``key`` for this process, or None
    (nothing is built).

    Parameters
    ----------
    name : str
        What the entry holds, as given to :func:`cached_build`.
    key : str
        Hash of the inputs.
    """
    entry = _entry_path(name, key)
    if not _loadable(entry, key):
        return None
    mark_used(entry)
    return entry


def is_cached(name: str, key: str) -> bool:
    """Whether :func:`cached_entry` finds the entry ``name`` for ``key``."""
    return cached_entry(name, key) is not None


def cached_build(
    name: str, key: str, build: Callable[[Path], None], force: bool = False
) -> tuple[Path, bool]:
    """Return the folder of a valid cache entry, building it if needed.

    An entry that someone else owns or can write is never loaded nor touched: the build goes
    to this process's private temporary folder, with one :class:`UntrustedCacheWarning`.

    Parameters
    ----------
    name : str
        What the entry holds, e.g. ``"five-bar"``; part of the folder name.
    key : str
        Hash of the inputs (see :func:`hash_key`).
    build : callable(Path) -> None
        Writes the artefacts into the folder it is given.
    force : bool
        Build and publish anew even if a valid entry exists.

    Returns
    -------
    entry : Path
        The published folder.
    built : bool
        Whether this call built it (False: a valid entry was already there).
    """
    entry = _entry_path(name, key)
    if not force and _loadable(entry, key):
        mark_used(entry)
        return entry, False
    with _building(entry):
        if not force and _loadable(entry, key):  # built by another process while this waited
            mark_used(entry)
            return entry, False
        return _build_and_publish(entry, name, key, build, force)


def mark_used(entry: Path) -> None:
    """Set the entry's folder time to now: its last use, what
    :func:`~fivebar_smc.toolbox.storage.cache_usage.prune` keeps recent entries by (one system
    call; a cache on a read-only disk keeps its times)."""
    with contextlib.suppress(OSError):
        os.utime(entry)


#: The entries this thread is building (:func:`_building`): a build that asks for its own
#: entry again does not wait on itself.
_HELD = threading.local()


@contextlib.contextmanager
def _building(entry: Path) -> Iterator[None]:
    """Hold the build lock of ``entry`` (a ``flock`` on ``.NAME-KEY.lock`` beside it) while
    the block runs. The lock file goes when the build is done; a process that opened it
    before then finds the entry published once it holds the lock."""
    held = getattr(_HELD, "entries", None)
    if held is None:
        held = _HELD.entries = set()
    if fcntl is None or entry in held:
        yield
        return
    lock = entry.parent / f".{entry.name}.lock"
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:  # a folder this process cannot write a lock in: build unlocked
        yield
        return
    held.add(entry)
    try:
        with contextlib.suppress(OSError):  # a file system without locks: build unlocked
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        held.discard(entry)
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)  # releases the lock


def _build_and_publish(
    entry: Path, name: str, key: str, build: Callable[[Path], None], force: bool
) -> tuple[Path, bool]:
    """Build into a private temporary folder and publish it as ``entry`` (one rename); as
    :func:`cached_build` returns."""
    root = entry.parent
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    try:
        build(tmp)
        files = {p.name: _sha256(p) for p in sorted(tmp.iterdir()) if p.is_file()}
        (tmp / MANIFEST).write_text(json.dumps({"key": key, "files": files}, indent=1))
        _seal(tmp)
        if not force and _loadable(entry, key):
            # Another process published the same inputs while this one built: keep theirs,
            # which a reader may hold already (moving it aside would pull it from under them).
            return entry, False
        if entry.exists():  # stale or corrupt (and ours: trusted above): move it aside, drop it
            stale = Path(tempfile.mkdtemp(prefix=f".{name}-stale-", dir=root))
            try:
                os.replace(entry, stale / "entry")
            except OSError:
                pass  # another process moved it first
            shutil.rmtree(stale, ignore_errors=True)
        try:
            os.replace(tmp, entry)
        except OSError:
            # Another process published first (rename onto a non-empty folder fails);
            # its entry was built from the same inputs.
            if not _loadable(entry, key):
                raise
        return entry, True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
