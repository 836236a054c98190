"""The signals' median, which every step, rate and gap of the analysis is measured from, is
NumPy's to the bit (a second method) without loading ``numpy.ma``."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from fivebar_smc.analysis.signals import median, median_step

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=400, deadline=None)
@given(st.lists(ANY_FLOAT, min_size=1, max_size=40))
@example([1.0, 2.0])  # even: the mean of the middle two
@example([math.inf, -math.inf])  # their mean is NaN, as np.median's is
@example([3.0, math.nan, 1.0])
@example([1e308, 1e308])  # the sum of the middle two overflows in np.median too
def test_the_median_is_numpy_s_to_the_bit(values):
    x = np.array(values)
    with np.errstate(all="ignore"):
        want = float(np.median(x))
    got = median(x)
    assert (math.isnan(got) and math.isnan(want)) or got == want, (values, got, want)
    assert math.copysign(1, got) == math.copysign(1, want) or math.isnan(got)


def test_the_median_step_of_a_log_s_integer_stamps_is_numpy_s():
    ns = np.cumsum(np.random.default_rng(0).integers(900_000, 1_100_000, 1001)).astype(np.int64)
    assert median_step(ns) == float(np.median(np.diff(ns)))
    assert math.isnan(median_step(ns[:1]))  # no step to take the median of


def test_measuring_a_run_s_steps_does_not_load_numpy_ma():
    probe = (
        "import sys, numpy as np\n"
        "from fivebar_smc.analysis.signals import gap_steps, median, sampling_rate_hz\n"
        "t = np.arange(0, 1, 1e-3)\n"
        "gap_steps(t); sampling_rate_hz(t); median(np.ones(4))\n"
        "print('numpy.ma' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
