"""Read the arrays an analysis needs from a result object or from plain arrays."""

from __future__ import annotations

import numpy as np


def get_time_and(result, t, name: str, value) -> tuple[np.ndarray, np.ndarray]:
    """``(t, x)`` with ``x`` of shape (N, k): from ``result.<name>`` or the given arrays."""
    if result is not None:
        t, value = result.t, getattr(result, name)
    if t is None or value is None:
        raise ValueError(f"needs a result, or t and {name}")
    t = np.asarray(t, float).ravel()
    x = np.asarray(value, float)
    x = x.reshape(len(t), -1) if x.ndim == 1 else x
    if x.shape[0] != len(t):
        raise ValueError(f"{name} has {x.shape[0]} samples, t has {len(t)}")
    return t, x


def window_mask(t: np.ndarray, window: tuple[float, float | None] | None) -> np.ndarray:
    """Samples in ``[start, end)`` (``end`` None: to the last sample)."""
    if window is None:
        return np.ones_like(t, bool)
    a, b = window
    return (t >= a) & ((t < b) if b is not None else True)
