"""The paper's equations 2 and 3 on whole windows: the deviation ``m_i`` and the verdict.

Shared by the streaming detector (:mod:`accel_selfcal.core.detector`) and the batch pass
(:mod:`accel_selfcal.core.windows`); the formulas and why the arithmetic is exact are in
detector.py's docstring and docs/algorithm.md.
"""
from typing import Any

import numpy as np

from accel_selfcal.core.arrays import AnyArray, BoolArray, FloatArray


def check_window_size(window_size: Any) -> int:
    """Return ``window_size`` as an int; ValueError unless an integer >= 2."""
    if isinstance(window_size, bool) or not isinstance(window_size, (int, np.integer)):
        raise ValueError(f'window_size must be an integer, got {window_size!r}')
    if window_size < 2:
        raise ValueError(f'window_size must be at least 2 samples, got {window_size}')
    return int(window_size)


def check_threshold(threshold: Any) -> float:
    """Return ``threshold`` as a float; ValueError unless finite and > 0."""
    try:
        value = float(threshold)
    except (TypeError, ValueError):
        raise ValueError(f'threshold must be a number, got {threshold!r}') from None
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f'threshold must be finite and > 0, got {threshold!r}')
    return value


def window_stats(windows: AnyArray) -> tuple[FloatArray, FloatArray]:
    """Return the per-window means and deviations of a stack of windows.

    Parameters
    ----------
    windows : ndarray, shape (K, W, 3)
        ``K`` windows of ``W`` samples (any numeric dtype).

    Returns
    -------
    mean : ndarray of float64, shape (K, 3)
        Window means per axis.
    deviation : ndarray of float64, shape (K,)
        ``m_i``: the mean over axes of the mean absolute deviation from the window mean.
    """
    k, w, _ = windows.shape
    if windows.dtype.kind in 'iu' and windows.dtype.itemsize <= 2:
        # Exact integer arithmetic on an axis-major copy (contiguous reductions are fast):
        # |W a - S| fits int16 for 8-bit input and W <= 128, else int32 / int64.
        span = 255 if windows.dtype.itemsize == 1 and windows.dtype.kind == 'u' else 65535
        work: type[np.signedinteger[Any]]
        if w * span < 1 << 15 and windows.dtype.kind == 'u':
            work = np.int16
        elif w * span * 2 < 1 << 31:
            work = np.int32
        else:
            work = np.int64
        axis_major: AnyArray = np.ascontiguousarray(windows.transpose(2, 0, 1)).astype(work)
        sums_t = axis_major.sum(axis=2, dtype=work)
        axis_major *= work(w)
        axis_major -= sums_t[:, :, None]
        np.abs(axis_major, out=axis_major)
        dev_sum = axis_major.sum(axis=2, dtype=np.int64).T.astype(np.float64)
        sums = sums_t.T.astype(np.float64)
    else:
        wide = windows.astype(np.float64, copy=False)
        sums = wide.sum(axis=1)
        dev_sum = np.abs(w * wide - sums[:, None, :]).sum(axis=1)
    ww = float(w) * float(w)
    dev_axis = dev_sum / ww
    deviation = (dev_axis[:, 0] + dev_axis[:, 1] + dev_axis[:, 2]) / 3.0
    return sums / float(w), deviation


def verdicts(deviation: FloatArray, m: float, threshold: float) -> BoolArray:
    """Return the active verdict per window: ``m_i / m >= s`` (none active when ``m`` is 0)."""
    if m > 0.0:
        return ~(deviation / m < threshold)
    # A perfectly constant recording: nothing moves, every window passive.
    return np.zeros(deviation.shape, dtype=bool)
