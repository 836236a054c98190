"""The suite's own build cache (``tests/conftest.py``): kept between runs of a checkout and
pruned, fresh where asked or where the checkout cannot keep it, the controller's in a worker."""

from __future__ import annotations

import os
import time
from pathlib import Path

import conftest
import pytest

from fivebar_smc.toolbox.storage import cache
from fivebar_smc.toolbox.storage.cache_usage import DAY_S


@pytest.fixture
def controller(monkeypatch):
    """The environment of the process that starts a run (not one of its workers)."""
    monkeypatch.delenv("PYTEST_XDIST_WORKER", raising=False)
    monkeypatch.delenv("FIVEBAR_SMC_TEST_FRESH_CACHE", raising=False)
    return monkeypatch


def _entry(monkeypatch, root: Path, key: str, age_days: float) -> Path:
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(root))
    entry, built = cache.cached_build("rollout", key, lambda d: (d / "lib.so").write_text("x"))
    assert built
    when = time.time() - age_days * DAY_S
    os.utime(entry, (when, when))
    return entry


def test_a_worker_takes_its_controller_s_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("PYTEST_XDIST_WORKER", "gw1")
    monkeypatch.setenv("FIVEBAR_SMC_TEST_CACHE", str(tmp_path))
    assert conftest._suite_cache() == str(tmp_path)


def test_the_kept_folder_is_used_and_pruned_of_what_went_unused(controller, tmp_path):
    kept = tmp_path / "checkout" / ".cache" / "tests"
    controller.setattr(conftest, "KEPT_CACHE", kept)
    controller.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "elsewhere"))
    kept.mkdir(parents=True, mode=0o700)
    old = _entry(controller, kept, "a" * 20, conftest.KEPT_DAYS + 1)
    recent = _entry(controller, kept, "b" * 20, conftest.KEPT_DAYS - 1)
    (kept / "notes.txt").write_text("not the cache's")
    assert conftest._suite_cache() == str(kept)
    assert not old.exists() and recent.exists() and (kept / "notes.txt").exists()


def test_a_fresh_folder_where_asked_or_where_the_checkout_cannot_keep_one(controller, tmp_path):
    controller.setattr(conftest, "KEPT_CACHE", tmp_path / "kept")
    controller.setenv("FIVEBAR_SMC_TEST_FRESH_CACHE", "1")
    fresh = Path(conftest._suite_cache())
    assert fresh.is_dir() and fresh != tmp_path / "kept" and not (tmp_path / "kept").exists()
    controller.delenv("FIVEBAR_SMC_TEST_FRESH_CACHE")
    (tmp_path / "file").write_text("a file, where the folder would go")
    controller.setattr(conftest, "KEPT_CACHE", tmp_path / "file" / ".cache" / "tests")
    other = Path(conftest._suite_cache())
    assert other.is_dir() and other not in (fresh, conftest.KEPT_CACHE)
