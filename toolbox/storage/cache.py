"""A content-addressed cache of generated artefacts, safe against corruption and races.

An entry is a folder ``<root>/<name>-<key>`` whose ``manifest.json`` lists every
file with its SHA-256. The key is a hash of everything the artefacts were made
from. An entry is trusted only when its manifest parses, names the same key and
every file matches its hash; otherwise it is rebuilt. A build is written into a
private temporary folder and published with one atomic ``rename``, so a reader
never sees half an entry and two processes building at once both succeed.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path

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


_FALLBACK = memo("temporary cache folders in use", 8)


def usable_cache_root() -> Path:
    """:func:`cache_root` if it can be created and written, else a private temporary folder,
    with one :class:`CacheFallbackWarning` naming both (a read-only home, say)."""
    root = cache_root()
    try:
        root.mkdir(parents=True, exist_ok=True)
        if os.access(root, os.W_OK | os.X_OK):
            return root
    except OSError:
        pass
    if str(root) not in _FALLBACK:
        _FALLBACK[str(root)] = Path(tempfile.mkdtemp(prefix="fivebar-smc-cache-"))
        warnings.warn(
            f"cache folder {str(root)!r} cannot be written; using {str(_FALLBACK[str(root)])!r} "
            "for this process (set FIVEBAR_SMC_CACHE to a writable folder to keep builds)",
            CacheFallbackWarning,
            stacklevel=3,
        )
    return _FALLBACK[str(root)]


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


def is_cached(name: str, key: str) -> bool:
    """Whether a valid entry ``name`` for ``key`` is in the cache (nothing is built).

    Parameters
    ----------
    name : str
        What the entry holds, as given to :func:`cached_build`.
    key : str
        Hash of the inputs.
    """
    return entry_is_valid(cache_root() / f"{name}-{key}", key)


def cached_build(
    name: str, key: str, build: Callable[[Path], None], force: bool = False
) -> tuple[Path, bool]:
    """Return the folder of a valid cache entry, building it if needed.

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
    root = usable_cache_root()
    entry = root / f"{name}-{key}"
    if not force and entry_is_valid(entry, key):
        return entry, False
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    try:
        build(tmp)
        files = {p.name: _sha256(p) for p in sorted(tmp.iterdir()) if p.is_file()}
        (tmp / MANIFEST).write_text(json.dumps({"key": key, "files": files}, indent=1))
        if not force and entry_is_valid(entry, key):
            # Another process published the same inputs while this one built: keep theirs,
            # which a reader may hold already (moving it aside would pull it from under them).
            return entry, False
        if entry.exists():  # stale or corrupt: move it aside, then drop it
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
            if not entry_is_valid(entry, key):
                raise
        return entry, True
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
