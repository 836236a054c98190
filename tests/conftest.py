"""Shared fixtures, and the suite's build cache.

The cache is kept between runs of one checkout, in ``.cache/tests/`` beside ``tests/``
(ignored by git): a contributor's next run builds only what changed (the quick tests spent
about a third of their CPU time in gcc on a fresh cache). A clean clone, as CI runs, starts it
empty, so CI builds everything cold; ``FIVEBAR_SMC_TEST_FRESH_CACHE=1`` gives one run a fresh
folder of its own, removed at its end, as does a checkout whose folder cannot be written.
Entries unused for 14 days are pruned when a run starts (only entries the cache published).
It never is a user's cache. A test that needs an empty cache, or that removes entries, makes
its own (``monkeypatch.setenv("FIVEBAR_SMC_CACHE", ...)``). pytest-xdist's workers (``-n 2``)
share their controller's folder, since the cache publishes every build with one atomic rename
and two workers building one entry both succeed (``toolbox/storage/cache``)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from fivebar_smc.derivation.models import five_bar, five_bar_kinematics
from fivebar_smc.toolbox.dynamics.checks import sample_states
from fivebar_smc.toolbox.dynamics.model import FiveBarModel, load_functions
from fivebar_smc.toolbox.dynamics.parameters import FiveBarParameters
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.storage.cache_usage import prune

#: The folder kept between runs, and how long an entry unused stays in it.
KEPT_CACHE = Path(__file__).resolve().parents[1] / ".cache" / "tests"
KEPT_DAYS = 14


def _suite_cache() -> str:
    """The suite's cache folder: the controller's (``FIVEBAR_SMC_TEST_CACHE``, which its
    workers inherit), else the kept one pruned, else a fresh one removed at the end."""
    if "PYTEST_XDIST_WORKER" in os.environ and "FIVEBAR_SMC_TEST_CACHE" in os.environ:
        return os.environ["FIVEBAR_SMC_TEST_CACHE"]
    if os.environ.get("FIVEBAR_SMC_TEST_FRESH_CACHE", "") in ("", "0"):
        try:
            KEPT_CACHE.mkdir(parents=True, exist_ok=True, mode=0o700)
            prune(KEPT_DAYS, root=KEPT_CACHE)
            if os.access(KEPT_CACHE, os.W_OK):
                return str(KEPT_CACHE)
        except (OSError, InputError):  # not writable, or others may write it: not kept
            pass
    folder = tempfile.mkdtemp(prefix="fivebar-smc-test-cache-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


os.environ["FIVEBAR_SMC_CACHE"] = os.environ["FIVEBAR_SMC_TEST_CACHE"] = _suite_cache()


@pytest.fixture(scope="session")
def functions():
    return load_functions()


@pytest.fixture(scope="session")
def params():
    return FiveBarParameters()


@pytest.fixture(scope="session")
def p(params):
    return params.vector()


@pytest.fixture(scope="session")
def model(functions, params):
    return FiveBarModel(params, functions)


@pytest.fixture(scope="session")
def states(functions, p):
    return sample_states(functions, p, n=200, seed=0)


@pytest.fixture(scope="session")
def linkage():
    return five_bar().derive()


@pytest.fixture(scope="session")
def kinematics():
    return five_bar_kinematics()


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def smooth_controller():
    """A law whose closed loop is analytic: a linear surface (mu = 1), sgn(s) fixed over a
    short horizon by u_sw0, the exact model; so RK4 is fourth order and solvers agree."""
    from fivebar_smc.toolbox.controllers import make_controller

    return make_controller(
        "ifotsmc-model", surface="full-order", u_sw0=(1.0, -1.0), mu1=1.0, mu2=1.0
    )


@pytest.fixture(scope="session")
def short_report(tmp_path_factory):
    """The report on its shortest horizon, built once per session (``tests/short_report.py``)."""
    from short_report import build_short_report

    return build_short_report(tmp_path_factory.mktemp("short-report") / "reports")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    """A test that reads the short report is slow: building it runs the whole report.

    First, so that ``-m "not slow"`` sees the mark."""
    for item in items:
        if "short_report" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)


def pytest_terminal_summary(terminalreporter):
    """The fuzz suite's case count per reader (``tests/fuzz_cases.py``), when it ran."""
    from fuzz_cases import CASES

    if CASES:
        total = sum(tally[0] for tally in CASES.values())
        seconds = sum(tally[2] for tally in CASES.values())
        terminalreporter.write_line(f"fuzzed readers: {total} cases in {seconds:.1f} s")
        for reader, (n, refused, s, slowest) in sorted(CASES.items()):
            terminalreporter.write_line(
                f"  {reader}: {n} cases ({refused} refused, {n - refused} read) in {s:.1f} s, "
                f"the slowest {slowest * 1e3:.0f} ms"
            )
