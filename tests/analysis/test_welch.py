"""The batched Welch PSD of the chattering figures (numpy alone), against SciPy's."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sps

from fivebar_smc.analysis.chatter import welch


@pytest.mark.parametrize("n, segment", [(10001, 1024), (1500, 1024), (500, 500), (257, 256),
                                        (1001, 255)])  # fmt: skip
@pytest.mark.parametrize("detrend", ["constant", "linear"])
def test_the_batched_welch_is_scipy_s(rng, n, segment, detrend):
    """One FFT over every segment of every column gives SciPy's Welch PSD (its defaults, and
    its linear detrend), on data with a slope for the detrending to remove."""
    u = rng.normal(size=(n, 2, 3)) + np.linspace(0.0, 3.0, n)[:, None, None]
    f0, p0 = sps.welch(u, fs=1000.0, nperseg=segment, axis=0, detrend=detrend)
    f1, p1 = welch(u, 1000.0, segment, detrend)
    np.testing.assert_array_equal(f1, f0)
    np.testing.assert_allclose(p1, p0, rtol=1e-12, atol=1e-15 * np.abs(p0).max())
