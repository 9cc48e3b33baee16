"""Tracking error per time window: how well a long run follows theta_d, window by window.

J2 averages the squared error over a whole run; a run that drifts off the target over a
minute shows it only window by window (docs/STEADY_STATE.md: the transient optimum's error
grows from 0.6 to 3.9 deg RMS over 30 s).
"""

from __future__ import annotations

import math

import numpy as np


def rms_per_window(t: np.ndarray, error: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """(window starts (s), RMS of ``error`` in each window) for samples at times ``t`` (s).

    Window k holds the samples with k window <= t < (k + 1) window (the last sample of a run
    ending on a window boundary is left out); every sample weighs the same, so ``t`` should
    be evenly spaced. Windows without samples are left out.
    """
    if not (math.isfinite(window) and window > 0):
        raise ValueError(f"window must be a positive finite time in s, got {window!r}")
    t = np.asarray(t, dtype=float)
    error = np.asarray(error, dtype=float)
    index = np.floor(t / window * (1.0 + 1e-12)).astype(np.int64)
    last = int(np.floor(t[-1] / window + 1e-9))
    if t[-1] >= window and abs(t[-1] / window - round(t[-1] / window)) < 1e-9:
        last -= 1  # a run ending on a boundary: its last sample would make a window of one sample
    keep = index <= last
    counts = np.bincount(index[keep], minlength=last + 1)
    sums = np.bincount(index[keep], weights=error[keep] ** 2, minlength=last + 1)
    full = counts > 0
    return np.flatnonzero(full) * window, np.sqrt(sums[full] / counts[full])
