"""Streaming per-axis medians with memory independent of the stream length.

:class:`HistogramMedian` keeps one fixed histogram per axis.

* Integer input (``integer=True``, the 8-bit counts of the ZSTAR): one bin per integer
  value in ``[lo, hi]`` (256 bins for 0..255). The median is **exact** and equals
  ``numpy.median`` on the same values, including the even-count rule (the mean of the two
  middle values). Update cost is one ``bincount`` per block, query cost a cumulative sum
  over the bins: both independent of how many samples were seen.
* Float input (``integer=False``): ``n_bins`` equal bins over ``[lo, hi]``; values outside
  are clipped into the end bins and counted in :attr:`out_of_range`. The median is
  interpolated linearly inside its bin, so the estimate is within one bin width
  ``(hi - lo) / n_bins`` of the exact median of the (clipped) data.

Optional exponential forgetting: ``decay`` in (0, 1] multiplies every count by ``decay``
each time :meth:`decay_step` is called (the learners call it once per learned window), so
old data fades with a horizon of about ``1 / (1 - decay)`` steps; the median then becomes
the weighted median (same tie rule with the weights).
"""
from typing import Any, Optional

import numpy as np
import numpy.typing as npt

from accel_selfcal.core.arrays import ArrayLike, FloatArray
from accel_selfcal.core.errors import StateError

_STATE_FORMAT = 'accel_selfcal.median'
_STATE_VERSION = 1
# Relative tolerance when deciding that a cumulative weight sits exactly on half the total.
_HALF_RTOL = 1e-12


class HistogramMedian:
    """Per-axis streaming median over a fixed histogram.

    Parameters
    ----------
    lo, hi : float
        The input range (integers when ``integer`` is True).
    integer : bool
        One bin per integer value (exact median) instead of ``n_bins`` equal bins.
    n_bins : int
        Number of bins for float input (ignored when ``integer``).
    axes : int
        Number of axes (3 for triaxial data).
    decay : float
        Forgetting factor per :meth:`decay_step` (1.0: no forgetting).

    Examples
    --------
    >>> med = HistogramMedian(0, 255)
    >>> med.update(np.array([[1, 2, 3], [4, 5, 6]]))
    >>> med.median().tolist()
    [2.5, 3.5, 4.5]
    """

    def __init__(self, lo: float = 0, hi: float = 255, integer: bool = True,
                 n_bins: int = 4096, axes: int = 3, decay: float = 1.0) -> None:
        """Validate the range and allocate the histograms."""
        lo, hi = float(lo), float(hi)
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ValueError(f'need finite lo < hi, got [{lo}, {hi}]')
        if not 0.0 < float(decay) <= 1.0:
            raise ValueError(f'decay must be in (0, 1], got {decay!r}')
        self.integer = bool(integer)
        if self.integer:
            if lo != round(lo) or hi != round(hi):
                raise ValueError(f'integer bins need integer lo, hi; got [{lo}, {hi}]')
            n = int(hi - lo) + 1
            width = 1.0
        else:
            n = int(n_bins)
            if n < 2:
                raise ValueError(f'n_bins must be >= 2, got {n_bins!r}')
            width = (hi - lo) / n
        if n > 1 << 20:
            raise ValueError(f'{n} bins is too many')
        self.lo, self.hi, self.n_bins, self.width = lo, hi, n, width
        self.axes = int(axes)
        self.decay = float(decay)
        self.counts = np.zeros((self.axes, n))
        self.total = 0.0
        self.out_of_range = 0

    def bin_index(self, values: ArrayLike) -> npt.NDArray[np.intp]:
        """Return the bin index of each value (clipped into range), shape as ``values``."""
        vals = np.asarray(values, dtype=np.float64)
        if self.integer:
            idx = np.rint(vals - self.lo)
        else:
            idx = np.floor((vals - self.lo) / self.width)
        bad = (idx < 0) | (idx >= self.n_bins)
        if bad.any():
            self.out_of_range += int(bad.sum())
            idx = np.clip(idx, 0, self.n_bins - 1)
        return idx.astype(np.intp)

    def update(self, values: ArrayLike, weight: float = 1.0) -> None:
        """Add samples of shape (N, axes) (or (axes,)), each with ``weight``."""
        idx = self.bin_index(values).reshape(-1, self.axes)
        if idx.shape[0] == 0:
            return
        n = self.n_bins
        flat = (idx + np.arange(self.axes) * n).ravel()
        self.counts += weight * np.bincount(flat, minlength=self.axes * n).reshape(self.axes, n)
        self.total += weight * idx.shape[0]

    def update_bins(self, idx: npt.NDArray[np.intp], weight: float = 1.0) -> None:
        """Add samples already turned into bin indices with :meth:`bin_index`."""
        n = self.n_bins
        flat = (idx + np.arange(self.axes) * n).ravel()
        self.counts += weight * np.bincount(flat, minlength=self.axes * n).reshape(self.axes, n)
        self.total += weight * idx.shape[0]

    def decay_step(self) -> None:
        """Multiply every count by ``decay`` (one step of forgetting)."""
        if self.decay < 1.0:
            self.counts *= self.decay
            self.total *= self.decay

    def median(self) -> Optional[FloatArray]:
        """Return the per-axis medians as an array of shape (axes,), or None when empty."""
        if self.total <= 0.0:
            return None
        cum = np.cumsum(self.counts, axis=1)
        totals = cum[:, -1]
        half = 0.5 * totals
        tol = _HALF_RTOL * totals
        first = np.argmax(cum >= half[:, None] - tol[:, None], axis=1)
        rows = np.arange(self.axes)
        at_half = np.abs(cum[rows, first] - half) <= tol
        if self.integer:
            value = self.lo + first.astype(float)
            for ax in np.flatnonzero(at_half):
                # even count, split between bins: the mean of the two middle values
                nxt = np.flatnonzero(self.counts[ax, first[ax] + 1:] > 0)
                if nxt.size:
                    value[ax] = 0.5 * (value[ax] + value[ax] + 1 + nxt[0])
            return value
        # float grid: linear interpolation inside the bin holding the half weight
        below = np.where(first > 0, cum[rows, np.maximum(first - 1, 0)], 0.0)
        inside = self.counts[rows, first]
        frac = np.where(inside > 0, (half - below) / np.where(inside > 0, inside, 1.0), 0.5)
        return self.lo + (first + np.clip(frac, 0.0, 1.0)) * self.width

    # -- state ------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Return a JSON-ready dict of the histograms (sparse)."""
        nz = [np.flatnonzero(row).tolist() for row in self.counts]
        return {'format': _STATE_FORMAT, 'version': _STATE_VERSION,
                'lo': self.lo, 'hi': self.hi, 'integer': self.integer, 'n_bins': self.n_bins,
                'axes': self.axes, 'decay': self.decay, 'total': self.total,
                'out_of_range': self.out_of_range,
                'bins': nz, 'counts': [row[i].tolist() for row, i in zip(self.counts, nz)]}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> 'HistogramMedian':
        """Rebuild from :meth:`get_state`; raise StateError if it is unusable."""
        try:
            if state.get('format') != _STATE_FORMAT or state.get('version') != _STATE_VERSION:
                raise StateError(f'not a median state of version {_STATE_VERSION}')
            med = cls(state['lo'], state['hi'], state['integer'], state['n_bins'],
                      state['axes'], state['decay'])
            for ax, (bins, vals) in enumerate(zip(state['bins'], state['counts'])):
                bins = np.asarray(bins, dtype=np.intp)
                vals = np.asarray(vals, dtype=float)
                if bins.shape != vals.shape or (bins.size and (
                        bins.min() < 0 or bins.max() >= med.n_bins)):
                    raise StateError('bad median state: bins out of range')
                med.counts[ax, bins] = vals
            med.total = float(state['total'])
            med.out_of_range = int(state['out_of_range'])
        except StateError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise StateError(f'bad median state: {exc}') from None
        if not (np.all(np.isfinite(med.counts)) and np.all(med.counts >= 0)
                and np.isfinite(med.total) and med.total >= 0):
            raise StateError('bad median state: negative or non-finite counts')
        return med
