"""The content-addressed cache: reuse, corruption, staleness and concurrent builders."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import stat
import time
from pathlib import Path

import pytest

from fivebar_smc.toolbox.storage import cache


@pytest.fixture()
def root(tmp_path, monkeypatch):
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path))
    return tmp_path


def _writer(counter: list):
    def build(folder: Path) -> None:
        counter.append(1)
        (folder / "data.txt").write_text("payload")

    return build


def test_builds_once_then_reuses(root):
    calls: list = []
    entry, built = cache.cached_build("x", "k1", _writer(calls))
    assert built and (entry / "data.txt").read_text() == "payload"
    entry2, built2 = cache.cached_build("x", "k1", _writer(calls))
    assert entry2 == entry and not built2 and len(calls) == 1


def test_a_new_key_is_a_new_entry(root):
    calls: list = []
    a, _ = cache.cached_build("x", "k1", _writer(calls))
    b, built = cache.cached_build("x", "k2", _writer(calls))
    assert a != b and built


@pytest.mark.parametrize(
    "damage",
    [
        lambda e: (e / "data.txt").write_text("payloaX"),  # corrupt content
        lambda e: (e / "data.txt").write_text(""),  # truncated
        lambda e: (e / "data.txt").unlink(),  # missing file
        lambda e: (e / "manifest.json").write_text("{not json"),  # corrupt manifest
        lambda e: (e / "manifest.json").write_text(
            json.dumps({"key": "other", "files": {}})
        ),  # stale
    ],
)
def test_damaged_entries_are_rebuilt_not_trusted(root, damage):
    calls: list = []
    entry, _ = cache.cached_build("x", "k1", _writer(calls))
    damage(entry)
    assert not cache.entry_is_valid(entry, "k1")
    entry2, built = cache.cached_build("x", "k1", _writer(calls))
    assert built and cache.entry_is_valid(entry2, "k1")
    assert (entry2 / "data.txt").read_text() == "payload"


def test_failed_build_publishes_nothing(root):
    def fail(folder: Path) -> None:
        (folder / "data.txt").write_text("half")
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        cache.cached_build("x", "k1", fail)
    assert list(root.iterdir()) == []


def _slow_build(root: str, out: multiprocessing.Queue, log_path: str) -> None:
    import os

    os.environ["FIVEBAR_SMC_CACHE"] = root

    def build(folder: Path) -> None:
        with open(log_path, "a") as log:  # one line per build made
            log.write(f"{os.getpid()}\n")
        time.sleep(0.3)
        (folder / "data.txt").write_text("payload")

    entry, _ = cache.cached_build("x", "same", build)
    out.put((entry / "data.txt").read_text())


def test_two_processes_building_at_once_both_succeed(root, tmp_path_factory):
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    log = tmp_path_factory.mktemp("builds") / "builds.txt"
    procs = [ctx.Process(target=_slow_build, args=(str(root), q, str(log))) for _ in range(2)]
    for pr in procs:
        pr.start()
    for pr in procs:
        pr.join(60)
    assert [pr.exitcode for pr in procs] == [0, 0]
    assert [q.get(timeout=5), q.get(timeout=5)] == ["payload", "payload"]
    assert [p.name for p in root.iterdir()] == ["x-same"]  # no lock file left either
    if cache.fcntl is not None:  # the second waited for the first's build and loaded it
        assert len(log.read_text().splitlines()) == 1


def test_a_build_waits_only_for_the_same_entry(root):
    # Threads of one process (a Dask worker's): one entry built once, another alongside.
    import threading

    calls: list = []

    def build(folder: Path) -> None:
        calls.append(folder.name)
        time.sleep(0.2)
        (folder / "data.txt").write_text("payload")

    threads = [threading.Thread(target=cache.cached_build, args=("x", k, build))
               for k in ("a", "a", "b")]  # fmt: skip
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert sorted(p.name for p in root.iterdir()) == ["x-a", "x-b"]
    if cache.fcntl is not None:
        assert len(calls) == 2  # a once, b once


def test_corrupt_generated_function_is_rebuilt(root):
    from fivebar_smc.toolbox.dynamics.model import functions_entry, load_functions

    entry, _ = functions_entry()
    target = entry / "M_a.casadi"
    target.write_bytes(target.read_bytes()[: len(target.read_bytes()) // 2])
    functions = load_functions()  # must not load the truncated file
    assert functions["M_a"].n_in() == 2
    assert cache.entry_is_valid(entry, entry.name.split("-")[-1])


def test_key_changes_with_source_content(tmp_path):
    f = tmp_path / "a.py"
    f.write_text("x = 1")
    k1 = cache.hash_key({"v": 1}, [f])
    f.write_text("x = 2")
    assert cache.hash_key({"v": 1}, [f]) != k1
    assert cache.hash_key({"v": 2}, [f]) != cache.hash_key({"v": 1}, [f])


def test_an_entry_published_while_building_is_kept_not_pulled_from_its_readers(root):
    # Another process publishes the same inputs while this one builds (made deterministic
    # here by publishing from inside the build): its entry, which a reader may hold already,
    # stays where it is; this build is dropped.
    held = {}

    def first(folder: Path) -> None:
        (folder / "data.txt").write_text("first")

    def second(folder: Path) -> None:
        (folder / "data.txt").write_text("second")
        held["entry"], _ = cache.cached_build("x", "k1", first)
        held["inode"] = (held["entry"] / "data.txt").stat().st_ino

    entry, built = cache.cached_build("x", "k1", second)
    assert entry == held["entry"] and not built
    assert (entry / "data.txt").read_text() == "first"
    assert (entry / "data.txt").stat().st_ino == held["inode"]
    assert [p.name for p in root.iterdir()] == ["x-k1"]  # no temporary left behind


# ---------------------------------------------------------------- a cache that trusts no one


def _entry(root: Path) -> tuple[Path, list]:
    calls: list = []
    entry, built = cache.cached_build("lib", "k1", _writer(calls))
    assert built and entry.parent == root
    return entry, calls


def _refused(root: Path, calls: list, tampered: Path) -> Path:
    """Build ``lib``/``k1`` again: the tampered entry must be neither loaded nor touched."""
    before = {p: p.read_bytes() for p in tampered.rglob("*") if p.is_file()}
    with pytest.warns(cache.UntrustedCacheWarning, match="not"):
        again, built = cache.cached_build("lib", "k1", _writer(calls))
    assert built and len(calls) == 2, "the untrusted entry was loaded"
    assert not again.is_relative_to(root), "rebuilt inside the untrusted place"
    assert cache.untrusted_reason(again) is None and again.parent.stat().st_mode & 0o077 == 0
    assert {p: p.read_bytes() for p in tampered.rglob("*") if p.is_file()} == before
    return again


def test_a_new_cache_folder_is_private(tmp_path, monkeypatch):
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "new" / "cache"))
    entry, _ = cache.cached_build("lib", "k1", _writer([]))
    assert (entry.parent.stat().st_mode & 0o777) == 0o700
    assert (entry.stat().st_mode & 0o077) == 0


@pytest.mark.parametrize(
    "tamper",
    [
        lambda e: e.chmod(0o777),  # the entry's folder writable by everyone
        lambda e: e.chmod(0o770),  # ... or by its group
        lambda e: (e / "data.txt").chmod(0o666),  # one file writable by others
        lambda e: (e / "sub").mkdir(mode=0o777) or (e / "sub").chmod(0o777),  # a folder inside
    ],
    ids=["entry-o+w", "entry-g+w", "file-o+w", "subfolder-o+w"],
)
def test_an_entry_others_can_write_is_not_loaded(root, tamper):
    entry, calls = _entry(root)
    tamper(entry)
    _refused(root, calls, entry)


def test_a_replaced_library_with_its_manifest_rewritten_is_not_loaded(root):
    # The attack of the issue: in a folder others can write, a file swapped for another and
    # the manifest's hash rewritten to match, so that the hash check alone passes.
    entry, calls = _entry(root)
    entry.chmod(0o777)
    (entry / "data.txt").write_text("evil")
    manifest = json.loads((entry / "manifest.json").read_text())
    manifest["files"]["data.txt"] = cache._sha256(entry / "data.txt")
    (entry / "manifest.json").write_text(json.dumps(manifest))
    assert cache.entry_is_valid(entry, "k1")  # the hashes agree: only the permissions tell
    again = _refused(root, calls, entry)
    assert (again / "data.txt").read_text() == "payload"


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a file to another user needs root")
def test_an_entry_owned_by_another_user_is_not_loaded(root):
    entry, calls = _entry(root)
    os.chown(entry / "data.txt", 65534, 65534)  # nobody
    _refused(root, calls, entry)


def test_a_symbolic_link_for_an_entry_is_not_followed(root, tmp_path_factory):
    elsewhere = tmp_path_factory.mktemp("elsewhere")
    entry, calls = _entry(root)
    shutil.move(str(entry), str(elsewhere / "real"))
    entry.symlink_to(elsewhere / "real")
    _refused(root, calls, elsewhere / "real")
    assert entry.is_symlink()  # left as it was


def test_a_cache_folder_others_can_write_is_not_used(root):
    entry, calls = _entry(root)
    root.chmod(0o777)
    try:
        with pytest.warns(cache.UntrustedCacheWarning, match="can be written by others"):
            again, built = cache.cached_build("lib", "k1", _writer(calls))
        assert built and not again.is_relative_to(root) and (entry / "data.txt").exists()
    finally:
        root.chmod(0o700)


def test_a_folder_anyone_can_write_above_the_cache_is_refused(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)  # not sticky: anyone could rename the cache away and plant theirs
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(shared / "cache"))
    with pytest.warns(cache.UntrustedCacheWarning, match="above the cache"):
        entry, _ = cache.cached_build("lib", "k1", _writer([]))
    assert not entry.is_relative_to(shared)
    shared.chmod(0o777 | stat.S_ISVTX)  # sticky, like /tmp: only owners may rename
    assert cache.untrusted_reason(shared / "cache", contents=False, ancestors=True) is None


def test_builds_stay_trusted_under_a_group_writable_umask(root):
    old = os.umask(0o002)
    try:
        calls: list = []
        cache.cached_build("lib", "k1", _writer(calls))
        entry, built = cache.cached_build("lib", "k1", _writer(calls))
    finally:
        os.umask(old)
    assert not built and len(calls) == 1
    assert all(p.stat().st_mode & 0o022 == 0 for p in [entry, *entry.rglob("*")])


def test_an_untrusted_entry_warns_once_per_process(root):
    entry, calls = _entry(root)
    entry.chmod(0o777)
    with pytest.warns(cache.UntrustedCacheWarning) as caught:
        for _ in range(3):
            cache.cached_build("lib", "k1", _writer(calls))
    assert len(caught) == 1 and len(calls) == 2  # built once in the private folder, then reused
    assert cache.is_cached("lib", "k1")  # there, for this process
    (root / "other-k2").mkdir()  # a trusted entry beside it is still found in the cache
    assert not cache.is_cached("other", "k2")
    cache.cached_build("other", "k2", _writer(calls))
    assert cache.is_cached("other", "k2") and (root / "other-k2" / "data.txt").exists()


def test_a_cache_folder_linked_to_a_private_one_is_used_there(tmp_path, monkeypatch):
    real = tmp_path / "disk" / "cache"
    real.mkdir(parents=True, mode=0o700)
    (tmp_path / "home").mkdir()
    (tmp_path / "home" / "cache").symlink_to(real)
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "home" / "cache"))
    entry, _ = cache.cached_build("lib", "k1", _writer([]))
    assert entry.parent == real.resolve()
    (tmp_path / "disk").chmod(0o777)  # now anyone could swap the folder it points to
    try:
        with pytest.warns(cache.UntrustedCacheWarning, match="above the cache"):
            again, _ = cache.cached_build("lib", "k1", _writer([]))
        assert not again.is_relative_to(tmp_path)
    finally:
        (tmp_path / "disk").chmod(0o700)
