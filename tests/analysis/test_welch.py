"""The batched Welch PSD of the chattering figures, against SciPy's."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as sps

from fivebar_smc.analysis.chatter import welch


@pytest.mark.parametrize("n, segment", [(10001, 1024), (1500, 1024), (500, 500), (257, 256),
                                        (1001, 255)])  # fmt: skip
def test_the_batched_welch_is_scipy_s(rng, n, segment):
    """One FFT over every segment of every column gives SciPy's Welch PSD (its defaults)."""
    u = rng.normal(size=(n, 2, 3))
    f0, p0 = sps.welch(u, fs=1000.0, nperseg=segment, axis=0, detrend="constant")
    f1, p1 = welch(u, 1000.0, segment)
    np.testing.assert_array_equal(f1, f0)
    np.testing.assert_allclose(p1, p0, rtol=1e-12, atol=1e-15 * np.abs(p0).max())
