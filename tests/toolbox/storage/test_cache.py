"""The content-addressed cache: reuse, corruption, staleness and concurrent builders."""

from __future__ import annotations

import json
import multiprocessing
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


def _slow_build(root: str, out: multiprocessing.Queue) -> None:
    import os

    os.environ["FIVEBAR_SMC_CACHE"] = root

    def build(folder: Path) -> None:
        time.sleep(0.3)
        (folder / "data.txt").write_text("payload")

    entry, _ = cache.cached_build("x", "same", build)
    out.put((entry / "data.txt").read_text())


def test_two_processes_building_at_once_both_succeed(root):
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    procs = [ctx.Process(target=_slow_build, args=(str(root), q)) for _ in range(2)]
    for pr in procs:
        pr.start()
    for pr in procs:
        pr.join(60)
    assert [pr.exitcode for pr in procs] == [0, 0]
    assert [q.get(timeout=5), q.get(timeout=5)] == ["payload", "payload"]
    assert [p.name for p in root.iterdir()] == ["x-same"]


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
