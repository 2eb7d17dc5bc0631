"""Gietzelt 2008 automatic self-calibration (paper section III.A): batch and streaming.

The three steps, over the active samples only (the detector's verdict):

1. determination: ``m = mean`` (or ``median``) per axis, ``a' = a - m``;
2. prescaling: ``L = mean ||a'||`` (equation 1), ``a'' = a' / (2 L)``;
3. relative location: with ``m_x >= m_y >= m_z`` (x, y, z distinct axes),
   ``off_x = (m_x - m_y) / (m_x - m_z)``, ``off_y = 0``, ``off_z = -(m_y - m_z) / (m_x - m_z)``,
   ``a''' = a'' + off``.

As an affine map (interfaces.md): ``offset = m - 2 L off``, ``sensitivity = 2 L`` on every
axis (:meth:`CalibrationMap.from_paper`).
"""
from typing import Any, Callable, Optional

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, FloatArray, IntArray
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import detect_activity, Window
from accel_selfcal.core.errors import InsufficientDataError, StateError
from accel_selfcal.core.median import HistogramMedian

METHOD = 'gietzelt2008'
STATISTICS = ('mean', 'median')
PRESCALES = ('active', 'all')
_STATE_FORMAT = 'accel_selfcal.selfcal'
_STATE_VERSION = 1


def relative_offset(means: ArrayLike) -> FloatArray:
    """Return the paper's relative-location offset vector for per-axis ``means``.

    The middle-ranked axis gets 0, the largest ``(m_x - m_y) / (m_x - m_z)`` and the
    smallest ``-(m_y - m_z) / (m_x - m_z)``. Ties rank in axis order; when all three means
    are equal the offset is zero.

    Examples
    --------
    >>> relative_offset([151.0, 128.0, 127.0]).round(4).tolist()
    [0.9583, 0.0, -0.0417]
    """
    m = np.asarray(means, dtype=float).reshape(3)
    order = np.argsort(-m, kind='stable')
    x, y, z = (int(v) for v in order)
    span = m[x] - m[z]
    off = np.zeros(3)
    if span > 0.0:
        off[x] = (m[x] - m[y]) / span
        off[z] = -(m[y] - m[z]) / span
    return off


def _check_prescale(prescale):
    if prescale not in PRESCALES:
        raise ValueError(f"prescale must be 'active' or 'all', got {prescale!r}")
    return prescale


def _check_statistic(statistic):
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be 'mean' or 'median', got {statistic!r}")
    return statistic


def _integer_median(values):
    """Exact per-axis median of integer data by histogram (equals numpy.median)."""
    lo = int(values.min())
    hi = int(values.max())
    if hi - lo > 1 << 16:
        return np.median(values, axis=0)
    med = HistogramMedian(lo, max(hi, lo + 1))
    for axis in range(3):
        col = values[:, axis]
        if lo:
            col = col.astype(np.int64) - lo
        med.counts[axis] = np.bincount(col, minlength=med.n_bins)[:med.n_bins]
    med.total = float(values.shape[0])
    return med.median()


def _mean_length(sel, means):
    """Return mean ||a - m|| over the rows of ``sel`` (lookup tables for 8-bit input)."""
    if sel.dtype == np.uint8:
        grid = np.arange(256.0)
        sq = np.empty(sel.shape[0])
        np.take((grid - means[0]) ** 2, sel[:, 0], out=sq)
        sq += np.take((grid - means[1]) ** 2, sel[:, 1])
        sq += np.take((grid - means[2]) ** 2, sel[:, 2])
    else:
        dev = sel.astype(np.float64) - means
        sq = np.einsum('ij,ij->i', dev, dev)
    np.sqrt(sq, out=sq)
    return float(sq.mean())


def paper_map(means: ArrayLike, half_length: float, method: str = METHOD,
              **info: Any) -> CalibrationMap:
    """Return the map of the paper's steps 2-3 for ``means`` and mean length ``L``.

    Raises
    ------
    InsufficientDataError
        When ``L`` is not positive (no motion at all).
    """
    if not np.isfinite(half_length) or half_length <= 0.0:
        raise InsufficientDataError('the active data do not move (mean length of a\' is 0)')
    return CalibrationMap.from_paper(means, half_length, relative_offset(means), method=method,
                                     info=info)


def calibrate_gietzelt(raw: ArrayLike, window_size: int, threshold: float,
                       statistic: str = 'mean', active: Optional[ArrayLike] = None,
                       prescale: str = 'active') -> CalibrationMap:
    """Self-calibrate a whole recording by the paper's method (batch form).

    Parameters
    ----------
    raw : array_like, shape (N, 3)
        Raw input (8-bit counts or any unit).
    window_size, threshold
        The activity detector's settings (used when ``active`` is None).
    statistic : {'mean', 'median'}
        Step 1's per-axis statistic over the active samples.
    active : array_like of bool, shape (N,), optional
        Which samples are active; default :func:`detect_activity` (its ``sample_active``).
    prescale : {'active', 'all'}
        Over which samples step 2 averages ``||a'||``: the active ones (default, as the
        issue reads the paper) or all ``n`` samples of the data set (equation 1's ``n`` is
        not defined in the paper; docs/algorithm.md compares the two readings).

    Returns
    -------
    CalibrationMap
        ``method='gietzelt2008'``; ``info`` has ``active_samples``, ``means``,
        ``mean_length``, ``statistic``.

    Raises
    ------
    InsufficientDataError
        When no sample is active or the active samples do not move.
    ValueError
        On bad input or settings.
    """
    _check_statistic(statistic)
    _check_prescale(prescale)
    arr = np.asarray(raw)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f'raw must have shape (N, 3), got {arr.shape}')
    if active is None:
        res = detect_activity(arr, window_size, threshold)
        w = res.window_size
        # select whole windows (contiguous blocks): much faster than a per-sample mask
        sel = arr[:res.n_windows * w].reshape(-1, w, 3)[res.window_active].reshape(-1, 3)
    else:
        active = np.asarray(active, dtype=bool)
        if active.shape != (arr.shape[0],):
            raise ValueError(f'active must have shape ({arr.shape[0]},), got {active.shape}')
        sel = arr[active]
    n = sel.shape[0]
    if n < 2:
        raise InsufficientDataError(f'{n} active samples: the detector found no activity to '
                                    f'calibrate from (try a lower threshold)')
    if statistic == 'mean':
        means = sel.sum(axis=0, dtype=np.float64) / n
    elif sel.dtype.kind in 'iu':
        means = _integer_median(sel)
    else:
        means = np.median(sel, axis=0)
    length = _mean_length(sel if prescale == 'active' else arr, means)
    return paper_map(means, length, active_samples=int(n), stat_means=means.tolist(),
                     mean_length=length, statistic=statistic, prescale=prescale)


class JointCounts:
    """Sparse weighted counts of quantised triples, to evaluate ``mean ||a - m||`` at any m.

    Each sample is binned per axis on a grid (one bin per integer for integer input), the
    three bin indices packed into one code. Memory is bounded by the number of distinct
    occupied cells (12 bytes each), not by the stream length. Weights support exponential
    forgetting through a global scale (no per-entry work per step).
    """

    _MERGE_AT = 8192

    def __init__(self, n_bins: int) -> None:
        """Start empty on a grid of ``n_bins`` per axis."""
        self.n_bins = int(n_bins)
        self.codes = np.zeros(0, dtype=np.int64)
        self.weights = np.zeros(0)
        self._pend_codes: list[IntArray] = []
        self._pend_weights: list[float] = []
        self._pend_n = 0
        self.scale = 1.0

    def encode(self, idx: IntArray) -> IntArray:
        """Pack bin indices of shape (N, 3) into codes (N,)."""
        n = self.n_bins
        idx = idx.astype(np.int64, copy=False)
        return (idx[:, 0] * n + idx[:, 1]) * n + idx[:, 2]

    def decode(self, codes: IntArray) -> IntArray:
        """Unpack codes into bin indices of shape (N, 3)."""
        n = self.n_bins
        return np.stack([codes // (n * n), (codes // n) % n, codes % n], axis=1)

    def add(self, codes: IntArray) -> None:
        """Add one sample (weight 1 now) per code."""
        self._pend_codes.append(codes)
        self._pend_weights.append(1.0 / self.scale)
        self._pend_n += len(codes)
        if self._pend_n >= self._MERGE_AT:
            self.merge()

    def decay(self, factor: float) -> None:
        """Multiply every weight by ``factor`` (lazily, through the global scale)."""
        self.scale *= factor
        if self.scale < 1e-100:
            self.merge()
            self.weights *= self.scale
            self.scale = 1.0
            keep = self.weights > 1e-12
            self.codes, self.weights = self.codes[keep], self.weights[keep]

    def merge(self) -> None:
        """Fold the pending samples into the sorted arrays."""
        if not self._pend_codes:
            return
        new = np.concatenate(self._pend_codes)
        neww = np.concatenate([np.full(len(c), w)
                               for c, w in zip(self._pend_codes, self._pend_weights)])
        codes = np.concatenate([self.codes, new])
        weights = np.concatenate([self.weights, neww])
        uniq, inv = np.unique(codes, return_inverse=True)
        self.codes = uniq
        self.weights = np.asarray(np.bincount(inv, weights=weights, minlength=len(uniq)),
                                  dtype=np.float64)
        self._pend_codes, self._pend_weights, self._pend_n = [], [], 0

    def __len__(self) -> int:
        """Return the number of distinct cells held (after merging)."""
        self.merge()
        return int(self.codes.size)

    def weighted_length_sum(self, centres: Callable[[IntArray], FloatArray],
                            m: FloatArray) -> float:
        """Return ``sum_w ||c - m||`` over the held cells, ``centres`` mapping bin -> value."""
        self.merge()
        if self.codes.size == 0:
            return 0.0
        vals = centres(self.decode(self.codes)) - m
        norms = np.sqrt(np.einsum('ij,ij->i', vals, vals))
        return float(norms @ self.weights) * self.scale

    def get_state(self) -> dict[str, Any]:
        """Return a JSON-ready dict."""
        self.merge()
        return {'n_bins': self.n_bins, 'scale': self.scale, 'codes': self.codes.tolist(),
                'weights': self.weights.tolist()}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> 'JointCounts':
        """Rebuild from :meth:`get_state` (raise ValueError/KeyError/TypeError if bad)."""
        joint = cls(int(state['n_bins']))
        joint.scale = float(state['scale'])
        joint.codes = np.asarray(state['codes'], dtype=np.int64).reshape(-1)
        joint.weights = np.asarray(state['weights'], dtype=float).reshape(-1)
        n3 = joint.n_bins ** 3
        if (joint.codes.shape != joint.weights.shape or not np.isfinite(joint.scale)
                or joint.scale <= 0 or np.any(joint.weights < 0)
                or not np.all(np.isfinite(joint.weights))
                or (joint.codes.size and (joint.codes.min() < 0 or joint.codes.max() >= n3))
                or np.any(np.diff(joint.codes) <= 0)):
            raise ValueError('joint counts out of range')
        return joint


class OnlineSelfCalibrator:
    """Streaming Gietzelt 2008 learner: learns from the detector's active windows.

    Implements the learner protocol of docs/architecture.md (``on_window``,
    ``calibration``, ``get_state``, ``set_state``).

    Step 1 uses an online statistic: the exact histogram median for integer input (equal to
    ``numpy.median`` over the same samples), a grid-histogram median for float input
    (within one bin width, ``(input_max - input_min) / 4096``), or the running mean.
    Step 2's mean length is kept as ``S / n`` with ``S = sum ||q(a) - m_c||`` at a cached
    statistic ``m_c``: new windows add their lengths at ``m_c``; whenever the statistic has
    moved more than ``length_tol`` from ``m_c`` (any change of an integer median),
    ``S`` is re-evaluated exactly at the new statistic from the sparse joint counts of the
    quantised triples (:class:`JointCounts`). As ``| ||a - m|| - ||a - m'|| | <= ||m - m'||``,
    the length is within ``length_tol`` of the exact one at the current statistic; for
    integer input ``q`` is the identity, for float input ``q`` rounds to a grid of
    ``joint_bins`` per axis (error <= sqrt(3)/2 grid steps).

    Parameters
    ----------
    statistic : {'median', 'mean'}
    integer_input : bool
        Inputs are integers in ``[input_min, input_max]`` (8-bit counts).
    input_min, input_max : float
        Input range (values outside are clipped in the histograms and counted).
    horizon_windows : int
        0: no forgetting; ``H > 0``: every statistic decays by ``1 - 1/H`` per learned
        window, so the calibration follows drift with a horizon of about ``H`` windows.
    warmup_windows : int
        Active windows to learn before :meth:`calibration` returns a map.
    length_tol : float, optional
        Tolerance of the mean length in input units; default ``2e-4`` of the input range.
    prescale : {'active', 'all'}
        Samples whose mean length is step 2's ``L`` (see :func:`calibrate_gietzelt`).
    """

    def __init__(self, statistic: str = 'median', integer_input: bool = True,
                 input_min: float = 0.0, input_max: float = 255.0, horizon_windows: int = 0,
                 warmup_windows: int = 1, length_tol: Optional[float] = None,
                 n_bins: int = 4096, joint_bins: int = 1024, prescale: str = 'active') -> None:
        """Validate the settings and start empty."""
        self.statistic = _check_statistic(statistic)
        self.prescale = _check_prescale(prescale)
        self.integer_input = bool(integer_input)
        lo, hi = float(input_min), float(input_max)
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ValueError(f'need finite input_min < input_max, got [{lo}, {hi}]')
        if int(horizon_windows) != horizon_windows or horizon_windows < 0:
            raise ValueError(f'horizon_windows must be an integer >= 0, got {horizon_windows!r}')
        if int(warmup_windows) != warmup_windows or warmup_windows < 1:
            raise ValueError(f'warmup_windows must be an integer >= 1, got {warmup_windows!r}')
        self.input_min, self.input_max = lo, hi
        self.horizon_windows = int(horizon_windows)
        self.warmup_windows = int(warmup_windows)
        self.decay = 1.0 - 1.0 / self.horizon_windows if self.horizon_windows else 1.0
        self.length_tol = 2e-4 * (hi - lo) if length_tol is None else float(length_tol)
        if self.integer_input:
            lo_i, hi_i = np.floor(lo), np.ceil(hi)
            self._median = HistogramMedian(lo_i, hi_i, integer=True, decay=self.decay)
            self._joint = JointCounts(self._median.n_bins)
        else:
            self._median = HistogramMedian(lo, hi, integer=False, n_bins=n_bins,
                                           decay=self.decay)
            self._joint = JointCounts(joint_bins)
        self._reset_sums()

    @classmethod
    def from_config(cls, config: Any, prior: Any = None) -> 'OnlineSelfCalibrator':
        """Build from a :class:`~accel_selfcal.core.pipeline.PipelineConfig` (prior unused)."""
        return cls(statistic=config.statistic, integer_input=config.integer_input,
                   input_min=config.input_min, input_max=config.input_max,
                   horizon_windows=config.horizon_windows,
                   warmup_windows=max(1, config.warmup_windows),
                   prescale=getattr(config, 'prescale', 'active'))

    def _reset_sums(self):
        self.sum = np.zeros(3)
        self.weight = 0.0
        self.len_weight = 0.0
        self.length_sum = 0.0
        self.m_cached = None
        self.active_windows = 0
        self.passive_windows = 0
        self.recomputes = 0
        self._map = None
        self._stat = None
        self._dirty = False

    # -- the grid used for the joint counts -------------------------------------------
    def _joint_idx(self, samples):
        if self.integer_input:
            idx = np.rint(samples - self._median.lo)
            return np.clip(idx, 0, self._median.n_bins - 1).astype(np.int64)
        step = (self.input_max - self.input_min) / self._joint.n_bins
        idx = np.floor((samples - self.input_min) / step)
        return np.clip(idx, 0, self._joint.n_bins - 1).astype(np.int64)

    def _centres(self, idx):
        if self.integer_input:
            return self._median.lo + idx.astype(float)
        step = (self.input_max - self.input_min) / self._joint.n_bins
        return self.input_min + (idx + 0.5) * step

    # -- learning ---------------------------------------------------------------------
    def on_window(self, window: Window) -> None:
        """Learn from one closed detector window.

        Passive windows are only counted, except with ``prescale='all'`` where they enter
        the mean length (step 2) but never the statistic (step 1).
        """
        active = bool(window.active)
        if not active:
            self.passive_windows += 1
            if self.prescale != 'all':
                return
        samples = np.asarray(window.samples, dtype=np.float64)
        if self.decay < 1.0:
            self._median.decay_step()
            self._joint.decay(self.decay)
            self.sum *= self.decay
            self.weight *= self.decay
            self.length_sum *= self.decay
            self.len_weight *= self.decay
        if active:
            midx = self._median.bin_index(samples)
            self._median.update_bins(midx)
            self.sum += samples.sum(axis=0)
            self.weight += samples.shape[0]
            self.active_windows += 1
            self._stat = self.current_statistic()
        jidx = self._joint_idx(samples)
        self._joint.add(self._joint.encode(jidx))
        self.len_weight += samples.shape[0]
        stat = self._stat
        if stat is None:
            pass  # nothing active yet: the length is evaluated at the first statistic
        elif self.m_cached is not None and np.max(np.abs(stat - self.m_cached)) <= \
                self.length_tol:
            diff = self._centres(jidx) - self.m_cached
            self.length_sum += float(np.sqrt(np.einsum('ij,ij->i', diff, diff)).sum())
        else:
            self.length_sum = self._joint.weighted_length_sum(self._centres, stat)
            self.m_cached = stat
            self.recomputes += 1
        self._dirty = True

    @property
    def windows_learned(self) -> int:
        """Return the number of active windows learned from."""
        return self.active_windows

    def current_statistic(self) -> Optional[FloatArray]:
        """Return step 1's per-axis statistic now (None before any active sample)."""
        if self.weight <= 0.0:
            return None
        if self.statistic == 'median':
            return self._median.median()
        return self.sum / self.weight

    def mean_length(self) -> Optional[float]:
        """Return step 2's mean length ``L`` (None before any active sample)."""
        if self.weight <= 0.0 or self.len_weight <= 0.0:
            return None
        return self.length_sum / self.len_weight

    def calibration(self) -> Optional[CalibrationMap]:
        """Return the current map, or None during warm-up or without motion."""
        if self.active_windows < self.warmup_windows or self.weight <= 0.0:
            return None
        if self._dirty or self._map is None:
            self._dirty = False
            stat = self._stat if self._stat is not None else self.current_statistic()
            length = self.mean_length()
            if stat is None or length is None or not length > 0.0:
                self._map = None
            else:
                self._map = CalibrationMap.from_paper(
                    stat, length, relative_offset(stat), method=METHOD,
                    info={'active_windows': self.active_windows,
                          'statistic': self.statistic, 'mean_length': length})
        return self._map

    def stats(self) -> dict[str, Any]:
        """Return counters for diagnostics."""
        return {'active_windows': self.active_windows, 'passive_windows': self.passive_windows,
                'warmup_done': self.active_windows >= self.warmup_windows,
                'joint_cells': len(self._joint), 'length_recomputes': self.recomputes}

    # -- state ------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Return the learner's accumulators as a JSON-ready dict."""
        return {
            'format': _STATE_FORMAT, 'version': _STATE_VERSION,
            'statistic': self.statistic, 'integer_input': self.integer_input,
            'input_min': self.input_min, 'input_max': self.input_max,
            'horizon_windows': self.horizon_windows, 'warmup_windows': self.warmup_windows,
            'length_tol': self.length_tol, 'prescale': self.prescale,
            'len_weight': self.len_weight,
            'sum': self.sum.tolist(), 'weight': self.weight, 'length_sum': self.length_sum,
            'm_cached': None if self.m_cached is None else self.m_cached.tolist(),
            'active_windows': self.active_windows, 'passive_windows': self.passive_windows,
            'median': self._median.get_state(), 'joint': self._joint.get_state(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s dict; raise StateError when it is unusable."""
        try:
            if state.get('format') != _STATE_FORMAT or state.get('version') != _STATE_VERSION:
                raise StateError(f'not a self-calibration state of version {_STATE_VERSION}')
            fresh = OnlineSelfCalibrator(
                state['statistic'], state['integer_input'], state['input_min'],
                state['input_max'], state['horizon_windows'], state['warmup_windows'],
                state['length_tol'], n_bins=int(state['median']['n_bins']),
                joint_bins=int(state['joint']['n_bins']), prescale=state['prescale'])
            median = HistogramMedian.from_state(state['median'])
            joint = JointCounts.from_state(state['joint'])
            total = np.asarray(state['sum'], dtype=float).reshape(3)
            weight = float(state['weight'])
            len_weight = float(state['len_weight'])
            length_sum = float(state['length_sum'])
            cached = state['m_cached']
            cached = None if cached is None else np.asarray(cached, dtype=float).reshape(3)
            n_act = int(state['active_windows'])
            n_pas = int(state['passive_windows'])
        except StateError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise StateError(f'bad self-calibration state: {exc}') from None
        if (median.n_bins != fresh._median.n_bins or median.integer != fresh.integer_input
                or joint.n_bins != fresh._joint.n_bins
                or not np.all(np.isfinite(total)) or not np.isfinite(weight) or weight < 0
                or not np.isfinite(len_weight) or len_weight < 0
                or not np.isfinite(length_sum) or length_sum < 0 or n_act < 0 or n_pas < 0
                or (cached is not None and not np.all(np.isfinite(cached)))):
            raise StateError('bad self-calibration state: values out of range')
        fresh._median, fresh._joint = median, joint
        fresh.sum, fresh.weight, fresh.length_sum, fresh.m_cached = total, weight, length_sum, \
            cached
        fresh.active_windows, fresh.passive_windows = n_act, n_pas
        fresh.len_weight = len_weight
        fresh._stat = None
        fresh._dirty = True
        self.__dict__.update(fresh.__dict__)
