"""``fivebar-smc cache``: what the build cache holds, and pruning what was not used for a while.
Only entries the cache published are counted or removed; a use keeps an entry."""

from __future__ import annotations

import json
import os
import time

import pytest
from cli_runs import run

from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.storage import cache
from fivebar_smc.toolbox.storage.cache_usage import DAY_S, cache_entries, prune

KEY_A, KEY_B, KEY_C = "a" * 20, "b" * 20, "c" * 20


@pytest.fixture
def root(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(folder))
    return folder


def _build(name: str, key: str, text: str = "x" * 1000, age_days: float = 0.0):
    entry, built = cache.cached_build(name, key, lambda d: (d / "lib.so").write_text(text))
    assert built
    when = time.time() - age_days * DAY_S
    os.utime(entry, (when, when))
    return entry


def _foreign(root):
    """What a user or another tool keeps in the cache's folder: none of it is the cache's."""
    (root / "notes.txt").write_text("mine")
    (root / "my-results").mkdir()
    (root / "my-results" / "thesis.tex").write_text("mine too")
    lookalike = root / f"rollout-{'d' * 20}"  # the name of an entry, without its manifest
    lookalike.mkdir()
    (lookalike / "data.csv").write_text("1,2")
    wrong = root / f"rollout-{'e' * 20}"  # a manifest naming another key
    wrong.mkdir()
    (wrong / cache.MANIFEST).write_text(json.dumps({"key": "f" * 20, "files": {}}))
    target = root / "my-results"
    (root / f"tuning-{'9' * 20}").symlink_to(target, target_is_directory=True)
    old = time.time() - 400 * DAY_S
    for p in (root / "notes.txt", root / "my-results", lookalike, wrong):
        os.utime(p, (old, old))
    return {p.name for p in root.iterdir()} - {f"rollout-{KEY_A}", f"tuning-{KEY_B}"}


def test_prune_removes_the_cache_s_entries_unused_that_long_and_nothing_else(root):
    old = _build("rollout", KEY_A, age_days=40)
    recent = _build("tuning", KEY_B, age_days=2)
    kept = _foreign(root)
    assert [e.path for e in cache_entries(root)] == [old, recent]  # least recently used first
    gone = prune(30, root=root)
    assert [e.path for e in gone] == [old]
    assert not old.exists() and recent.exists()
    assert {p.name for p in root.iterdir()} == kept | {recent.name}
    assert (root / "my-results" / "thesis.tex").read_text() == "mine too"
    assert [e.path for e in prune(0, root=root)] == [recent]
    assert {p.name for p in root.iterdir()} == kept  # 0 days: every entry, still nothing else


def test_a_hit_keeps_an_entry_and_a_pruned_entry_is_built_again(root):
    entry = _build("rollout", KEY_A, age_days=40)
    found, built = cache.cached_build("rollout", KEY_A, lambda d: pytest.fail("rebuilt"))
    assert (found, built) == (entry, False)
    assert time.time() - entry.stat().st_mtime < 60  # the hit is its last use
    assert prune(30, root=root) == []
    os.utime(entry, (0, 0))
    assert cache.cached_entry("rollout", KEY_A) == entry  # a lookup is a use too
    assert prune(30, root=root) == []
    os.utime(entry, (0, 0))
    assert [e.path for e in prune(30, root=root)] == [entry]
    again, built = cache.cached_build("rollout", KEY_A, lambda d: (d / "lib.so").write_text("y"))
    assert built and (again / "lib.so").read_text() == "y"


def test_a_dry_run_lists_and_removes_nothing(root):
    entry = _build("rollout", KEY_A, text="z" * 5000, age_days=40)
    listed = prune(30, root=root, dry_run=True)
    assert [e.path for e in listed] == [entry] and listed[0].size_bytes > 5000
    assert entry.exists()


@pytest.mark.parametrize("days", [-1, float("nan"), float("inf"), "30", None, True])
def test_a_bad_number_of_days_is_refused(root, days):
    _build("rollout", KEY_A, age_days=40)
    with pytest.raises(InputError, match="days >= 0"):
        prune(days, root=root)
    assert len(cache_entries(root)) == 1


def test_a_cache_folder_others_can_write_is_not_pruned(root):
    entry = _build("rollout", KEY_A, age_days=40)
    root.chmod(0o777)
    try:
        with pytest.raises(InputError, match="not pruned"):
            prune(0, root=root)
    finally:
        root.chmod(0o700)
    assert entry.exists()


def test_no_cache_folder_holds_no_entries(tmp_path):
    assert cache_entries(tmp_path / "absent") == []
    assert prune(0, root=tmp_path / "absent") == []


def test_the_command_reports_the_cache_and_prunes_it(root, capsys):
    _build("rollout", KEY_A, age_days=40)
    _build("rollout", KEY_C, age_days=40)
    _build("tuning", KEY_B, age_days=1)
    kept = _foreign(root) - {f"rollout-{KEY_C}"}
    code, out, _ = run(capsys, "cache", "--json")
    record = json.loads(out)
    assert code == 0 and record["entries"] == 3
    assert (
        record["by_kind"]["rollout"]["entries"] == 2 and record["by_kind"]["tuning"]["entries"] == 1
    )
    code, out, _ = run(capsys, "cache")
    assert code == 0 and "3 entries" in out and "2 entries" in out and "1 entry" in out
    code, out, _ = run(capsys, "cache", "--prune", "30", "--dry-run", "--json")
    assert code == 0 and sorted(json.loads(out)["removed"]) == [
        f"rollout-{KEY_A}",
        f"rollout-{KEY_C}",
    ]
    assert len(cache_entries(root)) == 3
    code, out, _ = run(capsys, "cache", "--prune", "30", "--dry-run")
    listed, summary = out.strip().splitlines()[:-1], out.strip().splitlines()[-1]
    assert code == 0 and sorted(line.split()[0] for line in listed) == [
        f"rollout-{KEY_A}",
        f"rollout-{KEY_C}",
    ]
    assert summary.startswith("would remove the entries unused for 30 days: 2 (")
    code, out, _ = run(capsys, "cache", "--prune", "30")
    assert code == 0 and out.startswith("removed the entries unused for 30 days: 2 (")
    assert {p.name for p in root.iterdir()} == kept | {f"tuning-{KEY_B}"}


@pytest.mark.parametrize("value", ["-1", "x", "nan", "inf"])
def test_the_command_refuses_a_bad_number_of_days_in_one_line(root, capsys, value):
    entry = _build("rollout", KEY_A, age_days=40)
    code, out, err = run(capsys, "cache", "--prune", value)
    assert code == 2 and out == ""
    [line] = err.strip().splitlines()
    assert repr(value) in line and "days >= 0" in line
    assert entry.exists()


def test_a_dry_run_without_prune_is_refused(root, capsys):
    entry = _build("rollout", KEY_A, age_days=40)
    code, out, err = run(capsys, "cache", "--dry-run")
    assert code == 2 and out == "" and "--prune" in err and len(err.strip().splitlines()) == 1
    assert entry.exists()


def test_a_cache_path_that_is_a_file_is_refused_and_kept(tmp_path, monkeypatch, capsys):
    path = tmp_path / "cache"
    path.write_text("my file")
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(path))
    for argv in (["cache"], ["cache", "--prune", "0"]):
        code, out, err = run(capsys, *argv)
        assert code == 2 and out == "" and "is not a folder" in err
    assert path.read_text() == "my file"


def test_a_cache_below_a_file_is_refused_and_a_fallback_cache_goes_with_its_process(tmp_path):
    # A cache that cannot exist (a file stands above it): the command says so; a run falls
    # back to a private temporary folder, names the file in its warning, and removes the
    # folder when it exits.
    import subprocess
    import sys

    (tmp_path / "afile").write_text("mine")
    env = {**os.environ, "FIVEBAR_SMC_CACHE": str(tmp_path / "afile" / "sub")}
    probe = (
        "import warnings\n"
        "from fivebar_smc.toolbox.storage import cache\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    entry, _ = cache.cached_build('probe', 'a' * 20, lambda d: (d / 'x').write_text('1'))\n"
        "print(entry.parent)\n"
        "print(w[0].message)\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True,
                         timeout=600, check=True).stdout.splitlines()  # fmt: skip
    folder, message = out[0], out[1]
    assert "fivebar-smc-cache-" in folder and not os.path.exists(folder)
    assert "cannot be made" in message and "afile" in message and "is a file" in message
    cli = subprocess.run([sys.executable, "-m", "fivebar_smc.toolbox", "cache"], env=env,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert cli.returncode == 2 and cli.stdout == "" and "cannot exist" in cli.stderr
    assert (tmp_path / "afile").read_text() == "mine"


def test_an_entry_used_after_it_was_listed_is_kept(root, monkeypatch):
    # A run that uses an entry while prune goes through the list keeps it.
    from fivebar_smc.toolbox.storage import cache_usage

    entry = _build("rollout", KEY_A, age_days=40)
    listed = cache_usage.cache_entries

    def listing_then_use(r):
        found = listed(r)
        cache.cached_entry("rollout", KEY_A)  # another process's hit, between list and removal
        return found

    monkeypatch.setattr(cache_usage, "cache_entries", listing_then_use)
    assert prune(30, root=root) == [] and entry.exists()
