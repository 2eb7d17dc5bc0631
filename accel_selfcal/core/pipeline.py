"""The streaming pipeline: detector + every learner + apply, one sample or a block at a time.

Every closed window goes to all learners (the paper's ``gietzelt2008`` and, when its
module is present, ``gravity``), so switching ``method`` at runtime loses nothing. Sample
``k`` is calibrated with the map in force after sample ``k`` was taken in: a sample that
closes a window is calibrated with the map learned from that window. Block and per-sample
calls therefore give identical outputs on any split of the stream.
"""
from dataclasses import asdict, dataclass, fields, replace
import math
from typing import Any, Optional, Union

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, BoolArray, FloatArray
from accel_selfcal.core.calibration import (CalibrationMap, check_plausible,
                                            ImplausibleCalibration)
from accel_selfcal.core.detector import ActivityDetector
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.priors import Prior
from accel_selfcal.core.selfcal import OnlineSelfCalibrator

METHODS = ('gietzelt2008', 'gravity')
#: The detector window in seconds that the default ``window_size`` (40) is at 20 Hz: the
#: calibrator and the offline tools size the window from it at any other rate.
DEFAULT_WINDOW_S = 2.0
_STATE_FORMAT = 'accel_selfcal.pipeline'
_STATE_VERSION = 1


def _is_int(value):
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of :class:`StreamingPipeline` (validated on construction).

    Attributes
    ----------
    window_size : int
        Detector window in samples (default 40: 2 s at 20 Hz; chosen by
        bench/sweep_detector.py, see docs/algorithm.md).
    threshold : float
        Detector threshold ``s`` of equation (3) (default chosen by the same sweep).
    method : {'gietzelt2008', 'gravity'}
        Whose map is applied (default ``gravity``: the most accurate method that does not
        refuse on every data set of bench/bench_gravity.py, see docs/gravity.md; the
        paper's method runs beside it and can be switched to at runtime).
    statistic : {'median', 'mean'}
        Step 1 statistic of the paper's learner (median: the paper's online choice).
    horizon_windows : int
        Forgetting horizon in windows (0: none).
    warmup_windows : int
        Active windows the paper's learner must have learned from before its map replaces
        the prior (its median of a few windows is noise).
    gravity_warmup_windows : int
        Still windows the gravity learner must have used before its map replaces the prior
        (default 0: its map is a posterior that carries the prior, with the sd saying how
        sure it is, so it is applied from the first still window on; a short session, such
        as a 46 s six-position recording, is then calibrated too).
    integer_input : bool
        Inputs are integer counts (exact histogram medians).
    input_min, input_max : float
        Input range.
    min_reference_g : float
        Floor under the detector's reference deviation ``m``, in g (converted with the
        prior's sensitivity): keeps rest passive at the start of a stream that has shown
        no activity yet (0 gives the paper's detector; see docs/algorithm.md).
    prescale : {'active', 'all'}
        Samples averaged by the paper's step 2 (an addition: 'active' is the issue's
        reading; 'all' the other reading of equation 1, see docs/algorithm.md).
    offset_std_g, gain_std : float, tuple of 3 float or None
        The gravity estimator's prior spread: offset std in g, sensitivity std relative
        (one value for all axes, or three). A sensor profile sets them; None (default):
        the spread the prior's source gives (core/priors.py: the MMA7260Q datasheet for
        ``nominal``, the factory spread for ``factory``, a saved map's own posterior).
    drift_offset_g, drift_gain : float
        The gravity filter's random-walk process noise: offset std (g) and relative gain
        std after one hour (0: a static sensor). See docs/gravity.md.
    rate_hz : float
        Nominal sample rate: turns samples into hours for the process noise.
    """

    window_size: int = 40
    threshold: float = 1.2
    method: str = 'gravity'
    statistic: str = 'median'
    horizon_windows: int = 0
    warmup_windows: int = 30
    gravity_warmup_windows: int = 0
    integer_input: bool = True
    input_min: float = 0.0
    input_max: float = 255.0
    prescale: str = 'active'
    min_reference_g: float = 0.02
    offset_std_g: object = None
    gain_std: object = None
    drift_offset_g: float = 0.02
    drift_gain: float = 0.003
    rate_hz: float = 20.0

    def __post_init__(self) -> None:
        """Raise ValueError with a reason when a field is invalid."""
        if not _is_int(self.window_size) or not 2 <= self.window_size <= 100000:
            raise ValueError(f'window_size must be an integer in [2, 100000], '
                             f'got {self.window_size!r}')
        if isinstance(self.threshold, bool) or not isinstance(self.threshold,
                                                              (int, float, np.floating)) \
                or not np.isfinite(self.threshold) or not 0.0 < self.threshold <= 100.0:
            raise ValueError(f'threshold must be a number in (0, 100], got {self.threshold!r}')
        if self.method not in METHODS:
            raise ValueError(f'method must be one of {METHODS}, got {self.method!r}')
        if self.statistic not in ('median', 'mean'):
            raise ValueError(f"statistic must be 'median' or 'mean', got {self.statistic!r}")
        if not _is_int(self.horizon_windows) or self.horizon_windows < 0:
            raise ValueError(f'horizon_windows must be an integer >= 0 (0: no forgetting), '
                             f'got {self.horizon_windows!r}')
        for name in ('warmup_windows', 'gravity_warmup_windows'):
            if not _is_int(getattr(self, name)) or getattr(self, name) < 0:
                raise ValueError(f'{name} must be an integer >= 0, '
                                 f'got {getattr(self, name)!r}')
        if not isinstance(self.integer_input, (bool, np.bool_)):
            raise ValueError(f'integer_input must be a bool, got {self.integer_input!r}')
        lo, hi = self.input_min, self.input_max
        if not all(isinstance(v, (int, float, np.floating, np.integer))
                   and not isinstance(v, bool) and np.isfinite(v) for v in (lo, hi)) \
                or not lo < hi:
            raise ValueError(f'need finite input_min < input_max, got [{lo!r}, {hi!r}]')
        if isinstance(self.min_reference_g, bool) or not isinstance(
                self.min_reference_g, (int, float, np.floating)) \
                or not np.isfinite(self.min_reference_g) or not 0.0 <= self.min_reference_g <= 1.0:
            raise ValueError(f'min_reference_g must be a number in [0, 1] g, '
                             f'got {self.min_reference_g!r}')
        if self.prescale not in ('active', 'all'):
            raise ValueError(f"prescale must be 'active' or 'all', got {self.prescale!r}")
        for name in ('offset_std_g', 'gain_std'):
            value = getattr(self, name)
            if value is None:
                continue
            scalar = isinstance(value, (int, float, np.floating)) and not isinstance(
                value, bool)
            try:
                vals = (float(value),) if scalar else tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f'{name} must be None, a number or 3 numbers, '
                                 f'got {value!r}') from None
            if len(vals) not in (1, 3) or not all(math.isfinite(v) and 0.0 < v <= 10.0
                                                  for v in vals):
                raise ValueError(f'{name} must be 1 or 3 numbers in (0, 10], got {value!r}')
            object.__setattr__(self, name, vals[0] if scalar else vals)
        for name in ('drift_offset_g', 'drift_gain', 'rate_hz'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not math.isfinite(value) or value < 0 \
                    or (name == 'rate_hz' and value <= 0):
                raise ValueError(f'{name} must be a finite number >= 0 (rate_hz > 0), '
                                 f'got {value!r}')
        if self.integer_input and hi - lo > 65535:
            raise ValueError(f'integer_input needs a range of at most 65536 values, '
                             f'got [{lo}, {hi}]')

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict (tuples as lists, as JSON gives them back)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> 'PipelineConfig':
        """Build from :meth:`to_dict` (unknown keys are ignored; ValueError when invalid)."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in dict(data).items() if k in names})


def _make_detector(config, prior):
    min_m = config.min_reference_g * float(np.mean(np.abs(prior.sensitivity)))
    return ActivityDetector(config.window_size, config.threshold, config.horizon_windows,
                            min_m=min_m)


def apply_map(cal: CalibrationMap, raw: ArrayLike) -> FloatArray:
    """Return ``cal.apply(raw)`` for an (N, 3) block, computed in place (same bits, faster).

    Converts once into a fresh float64 output and divides in place, avoiding the
    temporaries of :meth:`CalibrationMap.apply`; about 2x faster on 8-bit counts. The
    per-axis part is bit-identical to :meth:`CalibrationMap.apply`; a ``matrix`` is applied
    with explicit per-element sums instead of BLAS, so the result of a row never depends on
    how many rows the block has (within 1 ulp of :meth:`CalibrationMap.apply`).
    """
    arr = np.asarray(raw)
    out = np.empty(arr.shape, dtype=np.float64)
    np.subtract(arr, cal.offset, out=out)
    np.divide(out, cal.sensitivity, out=out)
    if cal.matrix is not None:
        mat = cal.matrix
        x0, x1, x2 = out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy()
        for i in range(3):
            out[:, i] = mat[i, 0] * x0 + mat[i, 1] * x1 + mat[i, 2] * x2
    return out


def _output_covariance(cal, gravity):
    """Return the 3x3 output covariance (g^2) of ``cal`` (see ``output_covariance``)."""
    cov = cal.info.get('covariance') if cal.info else None
    sens = np.asarray(cal.sensitivity, dtype=float)
    if cov is None:
        if gravity is not None and hasattr(gravity, 'prior'):
            std = gravity.prior.std   # the prior's spread, as the learner was given it
        else:
            from accel_selfcal.core.priors import prior_for
            std = prior_for(cal).std
        cov = np.diag(std ** 2)
    cov = np.asarray(cov, dtype=float).reshape(6, 6)
    noise = cal.info.get('noise_g') if cal.info else None
    if noise is None and gravity is not None and hasattr(gravity, 'noise_g'):
        noise = gravity.noise_g()
    noise = np.zeros(3) if noise is None else np.asarray(noise, dtype=float).reshape(3)
    out = cov[:3, :3] + np.diag(np.diag(cov)[3:] / 3.0)
    out = out / np.outer(sens, sens) + np.diag(noise ** 2)
    out = 0.5 * (out + out.T)
    if not np.all(np.isfinite(out)) or np.any(np.diag(out) <= 0):
        out = np.diag(np.full(3, (1.0 / 23.27) ** 2 / 12.0))   # one count's quantisation
    return out


def _gravity_class():
    """Return GravityLearner, or None while accel_selfcal.core.gravity is not available."""
    try:
        from accel_selfcal.core.gravity import GravityLearner
    except ImportError:
        return None
    return GravityLearner


class StreamingPipeline:
    """Detector, learners and the applied map, for one stream.

    Parameters
    ----------
    config : PipelineConfig
    prior : CalibrationMap or Prior
        Applied until the chosen method's learner is past warm-up. A
        :class:`~accel_selfcal.core.priors.Prior` also gives the gravity estimator its
        spread (else the map's source gives it, and ``PipelineConfig.offset_std_g``
        / ``gain_std`` override either).

    Examples
    --------
    >>> pipe = StreamingPipeline(PipelineConfig(), CalibrationMap.nominal())
    >>> g, active = pipe.process(np.full((5, 3), 128.0))
    >>> g.shape, bool(active.any()), pipe.stats()['applied']
    ((5, 3), False, 'prior')
    """

    def __init__(self, config: PipelineConfig, prior: Union[CalibrationMap, Prior]) -> None:
        """Build the detector and the learners."""
        if not isinstance(config, PipelineConfig):
            raise ValueError('config must be a PipelineConfig')
        self._gravity_prior = prior
        prior = getattr(prior, 'mean', prior)   # a Prior's map
        if not isinstance(prior, CalibrationMap):
            raise ValueError('prior must be a CalibrationMap')
        self._gravity_cls = _gravity_class()
        if config.method == 'gravity' and self._gravity_cls is None:
            raise ValueError('gravity method unavailable')
        self.config = config
        self.prior = prior
        self._detector = _make_detector(config, prior)
        self._learners = self._make_learners()
        self._samples = 0
        self._windows = 0
        self.last_window = None
        self.last_score = 0.0
        self._active_windows = 0
        self._map = prior
        #: Learned maps refused by :func:`check_plausible` (the previous map stayed).
        self.implausible_learned = 0
        self.last_implausible: Optional[str] = None
        self._cov_g2: Optional[FloatArray] = None
        self._refresh()

    def _make_learners(self):
        learners = {'gietzelt2008': OnlineSelfCalibrator.from_config(self.config, self.prior)}
        if self._gravity_cls is not None:
            learners['gravity'] = self._gravity_cls.from_config(self.config,
                                                                self._gravity_prior)
        return learners

    # -- reading ----------------------------------------------------------------------
    @property
    def calibration(self) -> CalibrationMap:
        """Return the map in force now (the prior during warm-up)."""
        return self._map

    @property
    def temperature(self) -> Optional[float]:
        """Return the degC the learners hold (:meth:`set_temperature`).

        None: unknown, or no learner takes one.
        """
        for learner in self._learners.values():
            value = getattr(learner, 'temperature', None)
            if value is not None:
                return float(value)
        return None

    @property
    def detector(self) -> ActivityDetector:
        """Return the ActivityDetector, for reading only (never feed it directly)."""
        return self._detector

    @property
    def learners(self) -> dict[str, Any]:
        """Return the learners by method name (read-only use)."""
        return dict(self._learners)

    def _learned(self, name):
        learner = self._learners[name]
        count = getattr(learner, 'windows_learned', None)
        if count is None and hasattr(learner, 'counts'):
            count = learner.counts.get('used')
        if count is None and hasattr(learner, 'active_windows'):
            count = learner.active_windows
        return count

    def _warm(self, name):
        learner = self._learners.get(name)
        if learner is None:
            return False, None
        cal = learner.calibration()
        if cal is None:
            return False, None
        count = self._learned(name)
        need = (self.config.gravity_warmup_windows if name == 'gravity'
                else self.config.warmup_windows)
        if count is not None and count < need:
            return False, None
        return True, cal

    def _refresh(self):
        warm, cal = self._warm(self.config.method)
        if warm and cal is not self._map:
            try:
                check_plausible(cal, self.prior, f'learned {self.config.method} calibration')
            except ImplausibleCalibration as exc:
                # the one sanity rule: an absurd learned map never replaces the one in force
                self.implausible_learned += 1
                self.last_implausible = str(exc)
                warm, cal = True, self._map
        new = cal if warm else self.prior
        if new is not self._map or self._cov_g2 is None:
            self._cov_g2 = None
        self._map = new
        self._fast = (tuple(float(v) for v in self._map.offset),
                      tuple(float(v) for v in self._map.sensitivity))

    def output_covariance(self) -> FloatArray:
        """Return the covariance (3x3, g^2) of one calibrated sample under the map in force.

        The parameters' posterior covariance carried to the output, averaged over the
        orientations of 1 g (``E[g_i g_j] = delta_ij / 3``), plus the sample noise seen in
        still windows: ``C_ij = (S_oo_ij + delta_ij S_ss_ii / 3) / (s_i s_j) + delta_ij n_i^2``.
        Computed once per map (cached), so a message costs only the lookup. A map without
        a posterior (the paper's method, the prior) gets its prior's spread (core/priors.py).
        """
        if self._cov_g2 is None:
            self._cov_g2 = _output_covariance(self._map, self._learners.get('gravity'))
        return self._cov_g2

    def stats(self) -> dict[str, Any]:
        """Return counters for diagnostics (JSON-ready)."""
        warm, _ = self._warm(self.config.method)
        learned = {name: self._learned(name) for name in self._learners}
        out = {'samples': self._samples, 'windows': self._windows,
               'active_windows': self._active_windows,
               'passive_windows': self._windows - self._active_windows,
               'windows_learned': learned, 'warmup_done': bool(warm),
               'method': self.config.method,
               'applied': self.config.method if warm else 'prior',
               'm': self._detector.m, 'window_size': self._detector.window_size,
               'threshold': self._detector.threshold,
               'methods_available': sorted(self._learners),
               'implausible_learned': self.implausible_learned}
        grav = self._learners.get('gravity')
        if grav is not None and hasattr(grav, 'quality'):
            try:
                out['gravity_quality'] = grav.quality()
            except Exception as exc:  # noqa: BLE001 - diagnostics must never crash the stream
                out['gravity_quality'] = {'error': str(exc)}
        return out

    # -- processing -------------------------------------------------------------------
    def _apply(self, raw):
        return apply_map(self._map, raw)

    def process(self, block: ArrayLike) -> tuple[FloatArray, BoolArray]:
        """Calibrate a block and flag its activity.

        Parameters
        ----------
        block : array_like, shape (N, 3) or (3,)
            Raw samples (finite; ValueError otherwise).

        Returns
        -------
        g : ndarray, shape (N, 3)
            Calibrated samples, each with the map in force after it was taken in.
        active : ndarray of bool, shape (N,)
            The detector's causal flag per sample.
        """
        arr = np.asarray(block)
        if arr.shape == (3,) or arr.shape == (1, 3):
            return self._process_one(arr.reshape(3))
        base = self._detector.samples_seen
        flags, closed = self._detector.update_many(arr)
        n = arr.shape[0]
        out = np.empty((n, 3))
        pos = 0
        for win in closed:
            end = win.start + win.samples.shape[0] - 1 - base
            if end > pos:
                out[pos:end] = self._apply(arr[pos:end])
                pos = end
            self._take_window(win)
        if pos < n:
            out[pos:] = self._apply(arr[pos:])
        self._samples += n
        return out, flags

    def _take_window(self, win):
        """Hand a closed window to every learner, count it and refresh the map in force."""
        for learner in self._learners.values():
            learner.on_window(win)
        #: The last closed window and its detector score m_i / m (the node publishes them).
        self.last_window = win
        self.last_score = self._detector.last_score
        self._windows += 1
        self._active_windows += bool(win.active)
        self._refresh()

    def _process_one(self, row):
        """Fast path of :meth:`process` for one sample (same results, less overhead)."""
        if row.dtype.kind not in 'iuf':
            raise ValueError(f'raw must be numeric, got dtype {row.dtype}')
        x0, x1, x2 = float(row[0]), float(row[1]), float(row[2])
        if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(x2)):
            raise ValueError('raw contains NaN or infinite values')
        flag, win = self._detector.update_window(row)
        if win is not None:
            self._take_window(win)
        self._samples += 1
        cal = self._map
        if cal.matrix is not None:
            return apply_map(cal, row.reshape(1, 3)), np.array([flag])
        off, sens = self._fast
        g = np.array([[(x0 - off[0]) / sens[0], (x1 - off[1]) / sens[1],
                       (x2 - off[2]) / sens[2]]])
        return g, np.array([flag])

    def process_xyz(self, x: float, y: float, z: float) -> tuple[float, float, float, bool]:
        """Calibrate one sample given as three floats: return ``(gx, gy, gz, active)``.

        The same numbers as :meth:`process` on that one sample (bit for bit), without
        building an array on the way in or out: the calibrator node's per-message path.
        Raises ValueError on a non-finite value (nothing is taken in).
        """
        flag, win = self._detector.update_xyz(x, y, z)
        if win is not None:
            self._take_window(win)
        self._samples += 1
        cal = self._map
        if cal.matrix is not None:
            g = apply_map(cal, np.array([[x, y, z]], dtype=float))[0].tolist()
            return g[0], g[1], g[2], flag
        off, sens = self._fast
        return ((x - off[0]) / sens[0], (y - off[1]) / sens[1], (z - off[2]) / sens[2],
                flag)

    def set_temperature(self, degc: Optional[float]) -> None:
        """Give the learners that take one the sensor temperature (degC) from now on.

        None: unknown. The gravity learner then fits a temperature term where the data
        support one (docs/gravity.md). Raises ValueError for a value that is not finite.
        """
        for learner in self._learners.values():
            setter = getattr(learner, 'set_temperature', None)
            if setter is not None:
                setter(degc)

    def set_rate(self, rate_hz: float) -> None:
        """Tell the learners that count time the stream's rate from the next sample on.

        The rate measured from the stamps, once at start and again when it moves (the
        calibrator node): their time in seconds follows the stream's, not
        :attr:`PipelineConfig.rate_hz`. Raises ValueError unless positive and finite.
        """
        for learner in self._learners.values():
            setter = getattr(learner, 'set_rate', None)
            if setter is not None:
                setter(rate_hz, self._detector.samples_seen)

    def reset_window(self, skipped: int = 0) -> None:
        """Drop the detector's window in progress (after a gap); nothing learned is lost.

        ``skipped``: the samples the gap lost at the nominal rate, so the learners' clock
        (window starts over the rate) runs through the gap: the gravity learner's random
        walk grows by the gap's duration, not by nothing.
        """
        self._detector.reset_window(skipped)

    # -- tuning -----------------------------------------------------------------------
    def set_window_size(self, window_size: int) -> None:
        """Change the window size from the next window on (ValueError with a reason)."""
        config = replace(self.config, window_size=window_size)
        self._detector.set_window_size(window_size)
        self.config = config

    def set_threshold(self, threshold: float) -> None:
        """Change the threshold from the next window on (ValueError with a reason)."""
        config = replace(self.config, threshold=threshold)
        self._detector.set_threshold(threshold)
        self.config = config

    def set_method(self, method: str) -> None:
        """Switch the applied method now; every learner keeps what it learned."""
        if method == 'gravity' and 'gravity' not in self._learners:
            raise ValueError('gravity method unavailable')
        self.config = replace(self.config, method=method)
        self._refresh()

    # -- state ------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Return the whole state (config, detector, every learner) as a JSON-ready dict."""
        return {'format': _STATE_FORMAT, 'version': _STATE_VERSION,
                'config': self.config.to_dict(), 'prior': self.prior.to_dict(),
                'samples': self._samples, 'windows': self._windows,
                'active_windows': self._active_windows,
                'detector': self._detector.get_state(),
                'learners': {name: lr.get_state() for name, lr in self._learners.items()}}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s dict; raise StateError and change nothing when bad.

        The saved config (including window size, threshold and method) replaces the
        current one; the prior stays the one this pipeline was built with.
        """
        try:
            if state.get('format') != _STATE_FORMAT or state.get('version') != _STATE_VERSION:
                raise StateError(f'not a pipeline state of version {_STATE_VERSION}')
            config = PipelineConfig.from_dict(state['config'])
            samples = int(state['samples'])
            windows = int(state['windows'])
            active = int(state['active_windows'])
            learner_states = dict(state['learners'])
            det_state = state['detector']
        except StateError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise StateError(f'bad pipeline state: {exc}') from None
        if samples < 0 or not 0 <= active <= windows:
            raise StateError('bad pipeline state: counters out of range')
        if config.method == 'gravity' and self._gravity_cls is None:
            raise StateError('saved state uses the gravity method, which is unavailable')
        trial = StreamingPipeline.__new__(StreamingPipeline)
        trial._gravity_cls = self._gravity_cls
        trial._gravity_prior = self._gravity_prior
        trial.config = config
        trial.prior = self.prior
        trial._detector = _make_detector(config, self.prior)
        trial._detector.set_state(det_state)
        trial._learners = trial._make_learners()
        for name, learner in trial._learners.items():
            if name in learner_states:
                learner.set_state(learner_states[name])
        trial._samples, trial._windows, trial._active_windows = samples, windows, active
        trial._map = self.prior
        trial.implausible_learned = self.implausible_learned
        trial.last_implausible = self.last_implausible
        trial._cov_g2 = None
        trial._refresh()
        self.__dict__.update(trial.__dict__)
