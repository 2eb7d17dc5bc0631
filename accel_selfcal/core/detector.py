"""The paper's activity detector (Gietzelt et al. 2008, section III.B), batch and streaming.

Per tumbling window ``i`` of ``W`` samples and per axis, the deviation is the mean absolute
difference from the window mean (equation 2's integral divided by the window length)::

    m_i(axis) = (1 / W) * sum_k |a_axis(k) - mean_i(axis)|
    m_i = (m_i(x) + m_i(y) + m_i(z)) / 3
    m = average of m_i over the windows        (the printed formula omits the 1/N)
    passive  <=>  m_i / m < s                  (equation 3)

The arithmetic is written as ``sum_k |W a(k) - S_i| / W**2`` (``S_i`` the window sum), which
is exact for integer-valued input in any dtype and any summation order; so batch and
streaming verdicts are identical bit for bit (see docs/algorithm.md).

References
----------
M. Gietzelt, K.-H. Wolf, M. Marschollek, R. Haux, "Automatic self-calibration of body worn
triaxial-accelerometers for application in healthcare", Pervasive Health 2008.
"""
from dataclasses import dataclass
import math
from typing import Any, NamedTuple, Optional

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, BoolArray, FloatArray
from accel_selfcal.core.deviation import (check_threshold as _check_threshold,
                                          check_window_size as _check_window_size,
                                          verdicts as _verdicts, window_stats)
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.windows import scan_windows

_STATE_FORMAT = 'accel_selfcal.detector'
_STATE_VERSION = 1


#: The largest window a saved state may hold (PipelineConfig allows 100 000).
_MAX_STATE_WINDOW = 1_000_000


def _as_block(raw):
    arr = np.asarray(raw)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f'raw must have shape (N, 3), got {arr.shape}')
    if arr.dtype.kind not in 'iuf':
        raise ValueError(f'raw must be numeric, got dtype {arr.dtype}')
    if arr.dtype.kind == 'f' and not np.all(np.isfinite(arr)):
        raise ValueError('raw contains NaN or infinite values')
    return arr


@dataclass(frozen=True)
class ActivityResult:
    """What :func:`detect_activity` found.

    Attributes
    ----------
    deviation : ndarray, shape (K,)
        ``m_i`` per full window.
    m : float
        The reference deviation ``m`` (data-set average of ``m_i``, or the one given).
    window_active : ndarray of bool, shape (K,)
        ``m_i / m >= s`` per window.
    sample_active : ndarray of bool, shape (N,)
        Each sample gets its window's verdict; samples of a trailing partial window
        (``N % W`` of them) are never judged and read False.
    window_size : int
        ``W``.
    threshold : float
        ``s``.
    """

    deviation: FloatArray
    m: float
    window_active: BoolArray
    sample_active: BoolArray
    window_size: int
    threshold: float

    @property
    def n_windows(self) -> int:
        """Return the number of full windows judged."""
        return int(self.deviation.shape[0])


def detect_activity(raw: ArrayLike, window_size: int, threshold: float,
                    m: Optional[float] = None) -> ActivityResult:
    """Flag the active windows of a recording (paper section III.B, batch form).

    Parameters
    ----------
    raw : array_like, shape (N, 3)
        Raw input in any units (8-bit counts, g...); the verdict is unit-free.
    window_size : int
        ``W``, samples per tumbling window (>= 2).
    threshold : float
        ``s`` of equation (3); a window is passive where ``m_i / m < s``.
    m : float, optional
        Reference deviation; default the average of ``m_i`` over the full windows.

    Returns
    -------
    ActivityResult

    Raises
    ------
    ValueError
        On a bad shape, non-finite input or a bad setting.

    Examples
    --------
    >>> still = np.full((40, 3), 128.0)
    >>> moving = 128.0 + 20 * np.sin(np.arange(40))[:, None] * np.ones(3)
    >>> res = detect_activity(np.vstack([still, moving]), 20, 0.5)
    >>> res.window_active.tolist()
    [False, False, True, True]
    """
    w = _check_window_size(window_size)
    s = _check_threshold(threshold)
    # One chunked pass (compiled where numba is installed; bit-identical to window_stats).
    arr = np.asarray(raw)
    deviation = scan_windows(arr, w, limit=-np.inf).deviation
    n = arr.shape[0]
    k = deviation.shape[0]
    if m is None:
        m_ref = float(deviation.mean()) if k else 0.0
    else:
        m_ref = float(m)
        if not np.isfinite(m_ref) or m_ref < 0.0:
            raise ValueError(f'm must be finite and >= 0, got {m!r}')
    win = _verdicts(deviation, m_ref, s)
    sample = np.zeros(n, dtype=bool)
    sample[:k * w] = np.repeat(win, w)
    return ActivityResult(deviation, m_ref, win, sample, w, s)


class Window(NamedTuple):
    """One closed window of the streaming detector.

    Attributes
    ----------
    start : int
        Stream index of the window's first sample.
    samples : ndarray of float64, shape (W, 3)
        The window's samples (do not modify).
    mean : ndarray, shape (3,)
        Per-axis window mean.
    deviation : float
        ``m_i``.
    active : bool
        The verdict ``m_i / m >= s``.
    """

    start: int
    samples: FloatArray
    mean: FloatArray
    deviation: float
    active: bool


class ActivityDetector:
    """Streaming form of the paper's detector: one sample or a block at a time.

    Every closed window is judged against ``m``, the running average of the ``m_i`` of the
    windows closed so far (this one included), or an exponentially weighted average with a
    horizon of ``horizon_windows`` windows. Each sample gets a causal flag on arrival: the
    verdict of the last window closed at or before it (False before the first one closes).
    A sample that closes a window therefore carries that window's verdict; the other
    samples of window ``i`` carry window ``i - 1``'s (a lag of 1 to ``W - 1`` samples).

    Parameters
    ----------
    window_size : int
        ``W`` (>= 2).
    threshold : float
        ``s`` (> 0).
    horizon_windows : int
        0: ``m`` is the plain average of every window; ``H > 0``: exponential forgetting,
        ``m += (m_i - m) / min(n, H)``.
    fixed_m : float, optional
        Judge against this constant ``m`` instead (used to prove batch equality).
    min_m : float
        A floor under the reference: windows are judged against ``max(m, min_m)``
        (input units; 0, the default, is the paper's detector). An addition for the
        streaming start: while a stream has shown only rest, ``m`` is the rest's own
        noise and half of the rest would be flagged active; a floor of a few tens of mg
        keeps rest passive until real activity has set ``m``.

    Examples
    --------
    >>> det = ActivityDetector(4, 0.5)
    >>> flags, closed = det.update_many(np.zeros((8, 3)))
    >>> len(closed), bool(flags.any())
    (2, False)
    """

    def __init__(self, window_size: int, threshold: float, horizon_windows: int = 0,
                 fixed_m: Optional[float] = None, min_m: float = 0.0) -> None:
        """Validate the settings and start empty."""
        self._w = _check_window_size(window_size)
        self._pending_w: Optional[int] = None
        self._s = _check_threshold(threshold)
        self._pending_s: Optional[float] = None
        if isinstance(horizon_windows, bool) or int(horizon_windows) != horizon_windows \
                or horizon_windows < 0:
            raise ValueError(f'horizon_windows must be an integer >= 0, got {horizon_windows!r}')
        self._horizon = int(horizon_windows)
        if fixed_m is not None and (not np.isfinite(fixed_m) or fixed_m < 0):
            raise ValueError(f'fixed_m must be finite and >= 0, got {fixed_m!r}')
        self._fixed_m = None if fixed_m is None else float(fixed_m)
        if not (np.isfinite(min_m) and min_m >= 0):
            raise ValueError(f'min_m must be finite and >= 0, got {min_m!r}')
        self._min_m = float(min_m)
        self._m = 0.0
        self._n_windows = 0
        self._n_active = 0
        self._last = False
        self.last_score = 0.0
        self._index = 0
        self._buf = np.empty((self._w, 3))
        self._fill = 0

    # -- settings ---------------------------------------------------------------------
    @property
    def window_size(self) -> int:
        """Return the window size that applies to the next window to start."""
        return self._w if self._pending_w is None else self._pending_w

    @property
    def threshold(self) -> float:
        """Return the threshold that judges the next window to close."""
        return self._s if self._pending_s is None else self._pending_s

    @property
    def m(self) -> float:
        """Return the current reference deviation ``m`` (0 before the first window)."""
        return self._m if self._fixed_m is None else self._fixed_m

    @property
    def n_windows(self) -> int:
        """Return how many windows have closed."""
        return self._n_windows

    @property
    def n_active(self) -> int:
        """Return how many of them were active."""
        return self._n_active

    @property
    def samples_seen(self) -> int:
        """Return how many samples have been taken in (dropped ones included)."""
        return self._index + self._fill

    @property
    def active(self) -> bool:
        """Return the current causal flag (verdict of the last closed window)."""
        return self._last

    def set_window_size(self, window_size: int) -> None:
        """Use ``window_size`` from the next window on (the current one closes as begun)."""
        w = _check_window_size(window_size)
        if self._fill == 0:
            self._resize(w)
        else:
            self._pending_w = w

    def set_threshold(self, threshold: float) -> None:
        """Use ``threshold`` from the next window on; ``m`` is kept."""
        s = _check_threshold(threshold)
        if self._fill == 0:
            self._s = s
        else:
            self._pending_s = s

    def _resize(self, w):
        self._w = w
        self._pending_w = None
        self._buf = np.empty((w, 3))

    def reset_window(self, skipped: int = 0) -> None:
        """Drop the samples of the window in progress (after a gap); ``m`` is kept.

        ``skipped``: samples the gap lost (counted as seen), so that the next window's
        ``start`` keeps counting time and a learner that turns it into seconds sees the gap.
        """
        self._index += self._fill + max(int(skipped), 0)
        self._fill = 0
        self._apply_pending()

    def _apply_pending(self):
        if self._pending_w is not None:
            self._resize(self._pending_w)
        if self._pending_s is not None:
            self._s = self._pending_s
            self._pending_s = None

    # -- streaming --------------------------------------------------------------------
    def _judge(self, deviation):
        self._n_windows += 1
        if self._fixed_m is None:
            if self._horizon and self._n_windows > self._horizon:
                self._m += (deviation - self._m) / self._horizon
            else:
                self._m += (deviation - self._m) / self._n_windows
            m = self._m if self._m > self._min_m else self._min_m
        else:
            m = self._fixed_m
        #: The last closed window's score m_i / m (what is compared with s; 0 while m is 0).
        self.last_score = deviation / m if m > 0.0 else 0.0
        active = bool(m > 0.0 and not (deviation / m < self._s))
        self._n_active += active
        self._last = active
        return active

    def update(self, sample: ArrayLike) -> bool:
        """Take in one sample (shape (3,)) and return its causal activity flag."""
        return self.update_window(sample)[0]

    def update_window(self, sample: ArrayLike) -> tuple[bool, Optional['Window']]:
        """Take in one finite sample; return ``(flag, closed Window or None)``.

        Raises ValueError on a non-finite sample (nothing is taken in).
        """
        buf = self._buf
        row = buf[self._fill]
        row[:] = sample
        if not math.isfinite(row[0] + row[1] + row[2]):
            raise ValueError('raw contains NaN or infinite values')
        self._fill += 1
        if self._fill == self._w:
            win = self._close(buf.copy())
            return self._last, win
        return self._last, None

    def update_xyz(self, x: float, y: float, z: float) -> tuple[bool, Optional['Window']]:
        """Take in one finite sample given as three floats: :meth:`update_window`'s result.

        The per-message path of the calibrator node (no array is built for the sample).
        Raises ValueError on a non-finite value (nothing is taken in).
        """
        if not math.isfinite(x + y + z):
            raise ValueError('raw contains NaN or infinite values')
        buf = self._buf
        fill = self._fill
        buf[fill, 0] = x
        buf[fill, 1] = y
        buf[fill, 2] = z
        fill += 1
        self._fill = fill
        if fill == self._w:
            win = self._close(buf.copy())  # first: the closing sample carries its verdict
            return self._last, win
        return self._last, None

    def _close(self, samples):
        mean, dev = window_stats(samples[None])
        start = self._index
        self._index += self._w
        self._fill = 0
        win = Window(start, samples, mean[0], float(dev[0]), self._judge(float(dev[0])))
        self._apply_pending()
        return win

    def update_many(self, block: ArrayLike) -> tuple[BoolArray, list['Window']]:
        """Take in a block of samples.

        Parameters
        ----------
        block : array_like, shape (N, 3)

        Returns
        -------
        flags : ndarray of bool, shape (N,)
            The causal flag of each sample (as :meth:`update` would give).
        closed : list of Window
            The windows closed by this block, in order.
        """
        arr = _as_block(block)
        n = arr.shape[0]
        flags = np.empty(n, dtype=bool)
        closed = []
        pos = 0
        while pos < n:
            w = self._w
            if self._fill:
                take = min(w - self._fill, n - pos)
                self._buf[self._fill:self._fill + take] = arr[pos:pos + take]
                self._fill += take
                if self._fill < w:
                    flags[pos:pos + take] = self._last
                    pos += take
                    break
                flags[pos:pos + take - 1] = self._last
                closed.append(self._close(self._buf.copy()))
                flags[pos + take - 1] = self._last
                pos += take
                continue
            k = (n - pos) // w
            if self._pending_w is None and self._pending_s is None and k:
                seg = np.array(arr[pos:pos + k * w], dtype=np.float64)
                stack = seg.reshape(k, w, 3)
                means, devs = window_stats(arr[pos:pos + k * w].reshape(k, w, 3))
                verdicts = np.empty(k, dtype=bool)
                prev = self._last
                fl = flags[pos:pos + k * w].reshape(k, w)
                for j in range(k):
                    dev = float(devs[j])
                    act = self._judge(dev)
                    verdicts[j] = act
                    closed.append(Window(self._index, stack[j], means[j], dev, act))
                    self._index += w
                fl[:, :w - 1] = np.concatenate(([prev], verdicts[:-1]))[:, None]
                fl[:, w - 1] = verdicts
                pos += k * w
                continue
            # fewer than W samples left: start a new window
            take = min(w, n - pos)
            self._buf[:take] = arr[pos:pos + take]
            self._fill = take
            if take == w:
                flags[pos:pos + take - 1] = self._last
                closed.append(self._close(self._buf.copy()))
                flags[pos + take - 1] = self._last
            else:
                flags[pos:pos + take] = self._last
            pos += take
        return flags, closed

    # -- state ------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Return the detector's full state as a JSON-ready dict."""
        return {
            'format': _STATE_FORMAT, 'version': _STATE_VERSION,
            'window_size': self._w, 'pending_window_size': self._pending_w,
            'threshold': self._s, 'pending_threshold': self._pending_s,
            'horizon_windows': self._horizon, 'fixed_m': self._fixed_m,
            'm': self._m, 'n_windows': self._n_windows, 'n_active': self._n_active,
            'last_active': self._last, 'index': self._index,
            'partial': self._buf[:self._fill].tolist(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`; raise StateError if it is unusable."""
        try:
            if state.get('format') != _STATE_FORMAT or state.get('version') != _STATE_VERSION:
                raise StateError(f'not a detector state of version {_STATE_VERSION}')
            w = _check_window_size(state['window_size'])
            s = _check_threshold(state['threshold'])
            pw = state.get('pending_window_size')
            pw = None if pw is None else _check_window_size(pw)
            ps = state.get('pending_threshold')
            ps = None if ps is None else _check_threshold(ps)
            horizon = int(state['horizon_windows'])
            fixed = state.get('fixed_m')
            fixed = None if fixed is None else float(fixed)
            m = float(state['m'])
            n_win = int(state['n_windows'])
            n_act = int(state['n_active'])
            index = int(state['index'])
            partial = np.asarray(state['partial'], dtype=float).reshape(-1, 3)
            last = bool(state['last_active'])
        except StateError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise StateError(f'bad detector state: {exc}') from None
        if (w > _MAX_STATE_WINDOW or (pw is not None and pw > _MAX_STATE_WINDOW)
                or horizon < 0 or n_win < 0 or not 0 <= n_act <= n_win or index < 0
                or not np.isfinite(m) or m < 0 or partial.shape[0] >= w
                or not np.all(np.isfinite(partial))
                or (fixed is not None and not (np.isfinite(fixed) and fixed >= 0))):
            raise StateError('bad detector state: values out of range')
        self._w, self._pending_w, self._s, self._pending_s = w, pw, s, ps
        self._horizon, self._fixed_m, self._m = horizon, fixed, m
        self._n_windows, self._n_active, self._index, self._last = n_win, n_act, index, last
        self._buf = np.empty((w, 3))
        self._fill = partial.shape[0]
        self._buf[:self._fill] = partial
