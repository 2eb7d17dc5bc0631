"""The streaming learner: refits from fading direction bins, an EKF between (``GravityLearner``).

(docs/algorithm.md section 8, "Streaming".)
"""
import math
from typing import Any, Optional, Union

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, FloatArray
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import Window
from accel_selfcal.core.errors import InsufficientDataError, StateError
from accel_selfcal.core.gravity.bins import BIN_OUTLIER_G, BinSet, direction_bin_one
from accel_selfcal.core.gravity.choice import MODELS, candidates, reported
from accel_selfcal.core.gravity.fit import (_map_fit, _member, _noise_scale, consider_covariance,
                                            fit_bins)
from accel_selfcal.core.gravity.model import (_AXIS_NAMES, GAINS, MODEL_NOISE_G,
                                              WINDOW_NOISE_G, _full)
from accel_selfcal.core.gravity.posterior import (_as_prior, calibration_error,
                                                  posterior_info)
from accel_selfcal.core.gravity.temperature import check_temperature
from accel_selfcal.core.priors import Prior
from accel_selfcal.core.windows import NORM_BAND_G, midmean, robust_vectors

#: Random-walk process noise of the streaming filter: std of the offset (g) and of the
#: relative gain after one hour. From the MMA7260Q's typical temperature coefficients
#: (2 mg/degC, 0.03 %/degC) and a body-worn sensor's few degC per hour, times 2 for the
#: sunny-day drift the paper shows (figure VI).
DRIFT_OFFSET_G = 0.02
DRIFT_GAIN = 0.003
#: An innovation larger than this many of its standard deviations (and 0.1 g) is an
#: outlier: down-weighted (Huber on the normalised innovation).
INNOVATION_GATE = 3.0

_STATE_VERSION = 4
#: Older states this build still reads (their model: the 9-parameter one of then).
_STATE_VERSIONS_READ = (3, 4)


#: The streaming learner refits from its bins with the batch fit (:func:`fit_bins`,
#: including the profile over a near-horizontal axis) after this many used still windows at
#: first, doubling up to :data:`FULL_REFIT_EARLY` ...
FIRST_REFIT_WINDOWS = 4
FULL_REFIT_EARLY = 256
#: ... and then after every this many used still windows (about 70 min of still data).
FULL_REFIT_WINDOWS = 2048
#: Between full refits, a conditional MAP refit (the same bins and objective, a
#: profiled offset held where it is, the filter's covariance kept) every this many used
#: still windows, and early when an innovation exceeds INNOVATION_GATE standard deviations
#: (the tracker's linearisation is off), at most once per REFIT_MIN_GAP used windows.
QUICK_REFIT_WINDOWS = 128
REFIT_MIN_GAP = 16
#: Gauss-Newton iterations of a quick refit (warm-started: one or two suffice).
QUICK_REFIT_ITERATIONS = 2
#: Temperature bands (1 degC each, centred on the first temperature seen; the ends take
#: what lies beyond) of the streaming learner's direction x band bins.
STREAM_BANDS = 48


class _FadingBins:
    """Direction bins whose means forget with a time constant, and when each was last seen.

    Bin ``k`` holds the exponentially weighted mean and scatter of its raw vectors (a
    window taken at ``t_i`` weighs ``exp(-(t - t_i) / tau)``; ``tau`` infinite: plain
    sums, the batch fit's bins), its weight as of its last visit ``t_k`` and ``t_k``
    itself. A bin's weight is brought to the present only when it is visited again, so an
    update touches one bin. For a fit, the bin's noise gains the random walk since its
    last visit (:meth:`for_fit`); a bin is never dropped. Times in seconds.
    """

    def __init__(self, bins_per_face: int, outlier_scale: float, tau_s: float) -> None:
        self.bins = BinSet(bins_per_face, outlier_scale)
        self.tau_s = float(tau_s)
        self.last = np.zeros(self.bins.capacity)

    def add(self, index: int, vec: list[float], t: float) -> None:
        """Add one raw vector (3 floats in a list) taken at ``t`` to bin ``index``."""
        bins = self.bins
        old = float(bins.weight[index])
        mean = bins.mean[index]
        m0, m1, m2_ = mean.tolist()
        d0, d1, d2 = vec[0] - m0, vec[1] - m1, vec[2] - m2_
        if old <= 0:
            weight, keep = 1.0, 0.0
        else:
            age = t - float(self.last[index])
            keep = 1.0 if math.isinf(self.tau_s) or age <= 0 else math.exp(-age / self.tau_s)
            old *= keep
            dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            weight = 1.0 if dist <= bins.outlier_scale else bins.outlier_scale / dist
        total = old + weight
        frac = weight / total
        n0, n1, n2 = m0 + frac * d0, m1 + frac * d1, m2_ + frac * d2
        mean[0], mean[1], mean[2] = n0, n1, n2
        e0, e1, e2 = vec[0] - n0, vec[1] - n1, vec[2] - n2
        w0, w1, w2 = weight * d0, weight * d1, weight * d2
        m2 = bins.m2[index]
        if keep != 1.0:
            m2 *= keep
        m2 += ((w0 * e0, w0 * e1, w0 * e2), (w1 * e0, w1 * e1, w1 * e2),
               (w2 * e0, w2 * e1, w2 * e2))
        bins.weight[index] = total
        bins.count[index] += 1
        self.last[index] = t

    def weight_now(self, index: int, t: float) -> float:
        """Return bin ``index``'s weight brought to time ``t`` (0 for an empty bin)."""
        w = float(self.bins.weight[index])
        if w <= 0 or math.isinf(self.tau_s):
            return w
        return w * math.exp(-max(t - float(self.last[index]), 0.0) / self.tau_s)

    def for_fit(self, t: float, q_g2_per_s: float) -> BinSet:
        """Return a BinSet for :func:`fit_bins` at time ``t``.

        Each bin's weight is lowered so that its noise variance gains the random walk since
        the bin was last seen, ``s_w^2 / n' = s_w^2 / n + q (t - t_k)`` (``q`` in g^2 per
        second); its scatter is scaled alike, so its spread of directions is unchanged.
        """
        out = BinSet(self.bins.bins_per_face, self.bins.outlier_scale)
        out.weight = self.bins.weight.copy()
        out.count = self.bins.count.copy()
        out.mean = self.bins.mean.copy()
        out.m2 = self.bins.m2.copy()
        if q_g2_per_s > 0:
            idx = out.occupied
            n = out.weight[idx]
            extra = q_g2_per_s * np.maximum(t - self.last[idx], 0.0) / WINDOW_NOISE_G ** 2
            new = 1.0 / (1.0 / n + extra)
            out.m2[idx] *= (new / n)[:, None, None]
            out.weight[idx] = new
        return out

    def to_dict(self) -> dict[str, Any]:
        """Return the bins and their last-visit times as a JSON-ready dict."""
        out = self.bins.to_dict()
        out['last'] = self.last[self.bins.occupied].tolist()
        return out

    def load(self, data: dict[str, Any]) -> None:
        """Restore :meth:`to_dict`'s dict (ValueError or KeyError when malformed)."""
        bins = BinSet.from_dict(data)
        if bins.bins_per_face != self.bins.bins_per_face:
            raise ValueError('bins_per_face differs from this learner')
        last = np.asarray(data['last'], dtype=float).reshape(-1)
        if last.size != bins.occupied.size or not np.all(np.isfinite(last)):
            raise ValueError('bin times must be finite, one per bin')
        self.bins = bins
        self.last = np.zeros(bins.capacity)
        self.last[bins.occupied] = last


class GravityLearner:
    """Streaming posterior calibration: periodic MAP refits from fading bins, a cheap EKF between.

    The learner protocol of docs/architecture.md. Every used still window goes into a
    bounded set of direction bins (as the batch fit's, but each bin's mean forgets with
    the time ``memory_s`` so that it follows drift) and into an extended Kalman filter over
    the 6 parameters (offsets, sensitivities, raw units), whose measurement is the window's
    calibrated norm, ``h(theta) = |(v - offset) / sensitivity|``, Jacobian ``[-u/s, -u x/s]``,
    with the window's share of its direction's information as its noise (see
    :meth:`_measurement_var`) and a random walk of ``drift_offset_g`` (g) and ``drift_gain``
    (relative) per square-root hour between windows.

    The filter alone linearises wherever it happens to be, which from a wide prior is far
    from the answer. So the batch MAP fit re-estimates from the bins and the filter's mean
    and covariance are reset to its posterior: the full fit (:func:`fit_bins`, with the
    profile over a near-horizontal axis) after 4, 8, 16, ... 256 used windows, then
    every :data:`FULL_REFIT_WINDOWS`, and soon after a direction bin fills for the first
    time (at most once per :data:`REFIT_MIN_GAP` windows or a quarter of the windows used
    so far); in between, every :data:`QUICK_REFIT_WINDOWS` and
    early when an innovation is an outlier, a quick conditional MAP (a few warm-started
    Gauss-Newton steps, the profiled offset held, Laplace's covariance). Each fit uses the
    prior widened by the random walk since the start and each bin's noise widened by the
    random walk since the bin was last seen. Between refits a window costs one robust
    vector, one bin update and one 6x6 rank-one update.

    Parameters
    ----------
    prior : Prior or CalibrationMap
        Where the filter starts (a map gets the spread its ``method`` says).
    statistic : {'midmean', 'median'}
        The window's robust vector.
    bins_per_face : int
        Direction bins per cube face edge.
    offset_std_g, gain_std : array_like, optional
        Replace the prior's spreads (g, relative; 3 values or one).
    max_deviation_g : float or None
        Passive windows moving more than this (g) are not used.
    drift_offset_g, drift_gain : float
        Random-walk process noise: std after one hour (0 for a static sensor).
    rate_hz : float
        Sample rate, to turn samples into hours for the process noise.
    recent_windows : int
        Still windows kept for the live quality figure.
    prior_source : str, optional
        Recorded as the prior's source.
    memory_s : float, optional
        Time constant of the bins' means (s). Default: the time in which the random walk
        moves one window's noise, ``WINDOW_NOISE_G**2 / (drift_offset_g**2 +
        drift_gain**2)`` hours (2.4 min with the defaults); infinite for a static sensor.
    model : str
        ``'auto'``: each full refit chooses the model from the data (:mod:`.choice`); the
        quick refits and the filter keep it (a gain outside it is a consider state: its
        variance enters the others' gains, it is not moved). Or one of
        :data:`~accel_selfcal.core.gravity.choice.MODELS`.

    Temperature: :meth:`on_window` takes the window's ``temperature`` (degC, a value or
    the samples' array) or the last :meth:`set_temperature`. With one, the windows also go
    into direction-by-temperature-band bins (no forgetting), the full refits fit them with
    the temperature models among the candidates, and when one is chosen the filter's map
    follows the temperature between refits by the fitted slopes (a known input in its
    prediction step), the random walk staying for what the temperature does not explain.
    """

    # the filter's mean, as an array and as plain floats (set together by ``_theta``)
    _theta_arr: FloatArray
    _theta_list: list[float]

    def __init__(self, prior: Union[Prior, CalibrationMap], statistic: str = 'midmean',
                 bins_per_face: int = 6, offset_std_g: Optional[ArrayLike] = None,
                 gain_std: Optional[ArrayLike] = None, max_deviation_g: Optional[float] = 0.06,
                 drift_offset_g: float = DRIFT_OFFSET_G, drift_gain: float = DRIFT_GAIN,
                 rate_hz: float = 20.0, recent_windows: int = 256,
                 prior_source: Optional[str] = None, memory_s: Optional[float] = None,
                 model: str = 'auto') -> None:
        self.prior = _as_prior(prior, offset_std_g, gain_std, prior_source)
        candidates(model, True)   # validates model
        self.model = model
        robust_vectors(np.zeros((1, 1, 3)), statistic)  # validates statistic
        if int(recent_windows) < 1:
            raise ValueError('recent_windows must be >= 1')
        for name, value in (('drift_offset_g', drift_offset_g), ('drift_gain', drift_gain)):
            if not (math.isfinite(float(value)) and float(value) >= 0):
                raise ValueError(f'{name} must be finite and >= 0, got {value!r}')
        if not (math.isfinite(float(rate_hz)) and float(rate_hz) > 0):
            raise ValueError(f'rate_hz must be positive, got {rate_hz!r}')
        self.statistic = statistic
        self.bins_per_face = int(bins_per_face)
        if not 1 <= self.bins_per_face <= 16:
            raise ValueError(f'bins_per_face must be in 1..16, got {bins_per_face}')
        self.max_deviation_g = None if max_deviation_g is None else float(max_deviation_g)
        self.drift_offset_g = float(drift_offset_g)
        self.drift_gain = float(drift_gain)
        self.rate_hz = float(rate_hz)
        #: ``(seconds, sample index)`` where :attr:`rate_hz` took over (:meth:`set_rate`):
        #: a window's time is the seconds there plus its samples since at the rate.
        self._clock = (0.0, 0)
        self.recent_windows = int(recent_windows)
        self.prior_source = self.prior.source
        self._scale = float(np.mean(np.abs(self.prior.mean.sensitivity)))
        sens = np.abs(self.prior.mean.sensitivity)
        # random walk: variance per second, g^2 (residual) and raw units^2 (parameters)
        self._q_res = (self.drift_offset_g ** 2 + self.drift_gain ** 2) / 3600.0
        per_hour = np.concatenate([np.full(3, self.drift_offset_g), np.full(3, self.drift_gain)])
        self._q = (per_hour * np.concatenate([sens, sens])) ** 2 / 3600.0
        self._q_on = bool(np.any(self._q > 0))
        if memory_s is None:
            memory_s = (3600.0 * WINDOW_NOISE_G ** 2 / (3600.0 * self._q_res)
                        if self._q_res > 0 else math.inf)
        memory_s = float(memory_s)
        if not memory_s > 0:
            raise ValueError(f'memory_s must be > 0, got {memory_s!r}')
        self.memory_s = memory_s
        self._diag = np.diag_indices(6)
        self._prior_fast = (tuple(self.prior.mean.offset.tolist()),
                            tuple(self.prior.mean.sensitivity.tolist()))
        self._prior_sens = self.prior.mean.sensitivity.copy()
        self._map_scale = np.concatenate([sens, sens])
        self._map_scale_list = self._map_scale.tolist()
        self._h = np.empty(6)
        self._ph = np.empty(6)
        self._reset()

    def _reset(self) -> None:
        self._theta = self.prior.theta.copy()
        self._cov: FloatArray = np.diag(self.prior.std ** 2)
        self._bins = _FadingBins(self.bins_per_face, BIN_OUTLIER_G * self._scale,
                                 self.memory_s)
        self._first_t: Optional[float] = None
        self._last_t: Optional[float] = None
        self._next_refit = FIRST_REFIT_WINDOWS
        self._next_full = FIRST_REFIT_WINDOWS
        self._last_refit = 0
        self._refit_wanted = False
        self._last_full = 0
        self._full_wanted = False
        self._cross: FloatArray = np.zeros(3)
        self._held: Optional[int] = None
        self._held_var, self._held_t = 0.0, 0.0
        self._chosen: Optional[str] = None   # the model of the last full refit
        self._fixed: tuple[int, ...] = ()    # gains outside the model: consider states
        self._consider: tuple[int, ...] = ()
        self._temp_now: Optional[float] = None    # the last temperature given (set_temperature)
        self._temp_last: Optional[float] = None   # the temperature of the last used window
        self._temp_bins: Optional[BinSet] = None  # direction x band bins, once a temperature came
        self._temp_sum: list[float] = [0.0, 0]    # for the reference temperature (their mean)
        # (a raw/degC, c 1/degC, T0) of a temperature model, and their posterior sd (a then c)
        self._slopes: Optional[tuple[FloatArray, FloatArray, float]] = None
        self._slope_sd: Optional[FloatArray] = None
        self._dev_sum = 0.0
        self._map_theta = self._theta.copy()
        self._map_theta_list: list[float] = self._map_theta.tolist()
        self._recent: FloatArray = np.zeros((self.recent_windows, 3))
        self._recent_n = 0
        self._recent_pos = 0
        self._map: Optional[CalibrationMap] = None
        self._reason: Optional[str] = None
        self.counts: dict[str, int] = {
            'windows': 0, 'passive': 0, 'used': 0, 'rejected_motion': 0, 'rejected_norm': 0,
            'rejected_bad': 0, 'outliers': 0, 'refits': 0, 'quick_refits': 0,
            'refits_refused': 0}

    @classmethod
    def from_config(cls, config: Any,
                    prior: Union[Prior, CalibrationMap]) -> 'GravityLearner':
        """Return a learner set up from a ``PipelineConfig``.

        Uses its ``offset_std_g`` and ``gain_std`` (a sensor profile's spread, one value or
        three; None: the spread the prior's source gives), ``drift_offset_g``,
        ``drift_gain`` and ``rate_hz`` when it has them.
        """
        def get(name, default):
            value = getattr(config, name, default)
            return default if value is None else value
        return cls(prior, offset_std_g=getattr(config, 'offset_std_g', None),
                   gain_std=getattr(config, 'gain_std', None),
                   drift_offset_g=float(get('drift_offset_g', DRIFT_OFFSET_G)),
                   drift_gain=float(get('drift_gain', DRIFT_GAIN)),
                   rate_hz=float(get('rate_hz', 20.0)),
                   model=str(get('gravity_model', 'auto')))

    def set_temperature(self, degc: Optional[float]) -> None:
        """Set the sensor temperature (degC) for the windows that follow; None: unknown.

        Raises ValueError for a value that is not a finite number in
        :data:`~accel_selfcal.core.gravity.temperature.TEMPERATURE_RANGE_C`.
        """
        if degc is None:
            self._temp_now = None
            return
        self._temp_now = check_temperature(degc)

    def set_rate(self, rate_hz: float, index: int) -> None:
        """Count time at ``rate_hz`` from sample ``index`` on (the rate the stamps show).

        The learner knows its windows by sample index; their time in seconds (the random
        walk's) is the time at the last change of rate plus the samples since at the
        rate. Raises ValueError unless ``rate_hz`` is positive and finite.

        >>> from accel_selfcal.core.calibration import CalibrationMap
        >>> learner = GravityLearner(CalibrationMap.nominal(), rate_hz=20.0)
        >>> learner.set_rate(100.0, 2000)          # 100 s at 20 Hz, then 100 Hz
        >>> learner._clock, learner.rate_hz
        ((100.0, 2000), 100.0)
        """
        rate = float(rate_hz)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f'rate_hz must be positive, got {rate_hz!r}')
        if rate == self.rate_hz:
            return
        t0, i0 = self._clock
        self._clock = (t0 + (int(index) - i0) / self.rate_hz, int(index))
        self.rate_hz = rate

    @property
    def temperature(self) -> Optional[float]:
        """Return the degC last given by :meth:`set_temperature`; None: unknown."""
        return self._temp_now

    # -- learning ------------------------------------------------------------------------------
    def on_window(self, window: Window, temperature: Optional[ArrayLike] = None) -> None:
        """Learn from one closed window of the detector (active windows are only counted).

        ``temperature``: the window's temperature (degC; a value, or the samples' array,
        whose mean is taken), else the last :meth:`set_temperature`, else none.
        """
        self.counts['windows'] += 1
        if getattr(window, 'active', True):
            return
        self.counts['passive'] += 1
        samples = window.samples
        if not isinstance(samples, np.ndarray) or samples.dtype != np.float64:
            samples = np.asarray(samples, dtype=float)
        if samples.ndim != 2 or samples.shape[1] != 3 or samples.shape[0] < 1 \
                or not np.isfinite(samples).all():
            self.counts['rejected_bad'] += 1
            return
        dev = float(window.deviation)
        if self.max_deviation_g is not None and not dev / self._scale < self.max_deviation_g:
            self.counts['rejected_motion'] += 1
            return
        if self.statistic == 'midmean':   # robust_vectors' midmean, without its checks
            vec = midmean(samples).tolist()
        else:
            vec = robust_vectors(samples[None], self.statistic)[0].tolist()
        (o0, o1, o2), (s0, s1, s2) = self._prior_fast
        g0, g1, g2 = (vec[0] - o0) / s0, (vec[1] - o1) / s1, (vec[2] - o2) / s2
        # the norm band under the current estimate (as the batch fit judges it again under
        # its fit: a datasheet-sized offset puts good windows past the band under the
        # prior); the direction bin under the prior, so a bin stays one direction
        t0, t1, t2, u0, u1, u2 = self._theta_list
        c0, c1, c2 = (vec[0] - t0) / u0, (vec[1] - t1) / u1, (vec[2] - t2) / u2
        norm = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        if not NORM_BAND_G[0] < norm < NORM_BAND_G[1]:
            self.counts['rejected_norm'] += 1
            return
        temp = self._temp_now if temperature is None else self._window_temperature(temperature)
        if temp is not None and self._slopes is not None and self._temp_last is not None \
                and temp != self._temp_last:
            self._follow_temperature(temp - self._temp_last)
        self.counts['used'] += 1
        used = self.counts['used']
        t0, i0 = self._clock
        t = t0 + (int(getattr(window, 'start', 0)) + 0.5 * samples.shape[0] - i0) / self.rate_hz
        if self._first_t is None:
            self._first_t = t
        if self._last_t is not None and self._q_on and t > self._last_t:
            var = self._cov[self._diag]
            grown = var + self._q * (t - self._last_t)
            self._cov[self._diag] = grown
            # the applied map (and its sd) is rebuilt when the walk widened an sd by 0.1 mg
            # (or 1e-4 of a gain), as when the mean moves that much: after a gap the mean
            # need not move for the sd to grow
            if self._map is not None and np.any(np.sqrt(grown) - np.sqrt(np.maximum(var, 0.0))
                                                > 1e-4 * self._map_scale):
                self._map = None
        self._last_t = t
        index = direction_bin_one(g0, g1, g2, self.bins_per_face)
        # the window's share of its direction's information, from the windows ever seen
        # there (a bin's model error is shared by all its windows, however old)
        if self._bins.bins.weight[index] <= 0:
            self._full_wanted = True   # a new direction: the posterior's shape may change
        z = self._update(vec, self._measurement_var(self._bins.weight_now(index, t)))
        self._bins.add(index, vec, t)
        if temp is not None:
            self._add_temperature(index, vec, temp)
        self._dev_sum += dev
        self._recent[self._recent_pos] = vec
        self._recent_pos = (self._recent_pos + 1) % self.recent_windows
        self._recent_n = min(self._recent_n + 1, self.recent_windows)
        if z > INNOVATION_GATE and used - self._last_refit >= REFIT_MIN_GAP:
            self._refit_wanted = True
        if used >= self._next_full or (self._full_wanted and used - self._last_full
                                       >= max(REFIT_MIN_GAP, used // 4)):
            self.refit()
        elif used >= self._next_refit or self._refit_wanted:
            self._quick_refit()

    @staticmethod
    def _window_temperature(temperature: ArrayLike) -> float:
        arr = np.asarray(temperature, dtype=float).reshape(-1)
        if arr.size == 0 or not np.all(np.isfinite(arr)):
            raise ValueError('temperature must be finite (and not empty)')
        return check_temperature(arr.mean())

    def _add_temperature(self, index: int, vec: list[float], temp: float) -> None:
        """Add a used window to the direction x temperature band bins (made at the first)."""
        if self._temp_bins is None:
            self._temp_bins = BinSet(self.bins_per_face, BIN_OUTLIER_G * self._scale,
                                     bands=STREAM_BANDS)
            self._temp_bins.temperature = np.zeros(self._temp_bins.capacity)
            self._temp_base = math.floor(temp) - STREAM_BANDS // 2
            self._temp_t = np.zeros(self._temp_bins.capacity)
        band = int(math.floor(temp)) - self._temp_base
        band = 0 if band < 0 else (STREAM_BANDS - 1 if band >= STREAM_BANDS else band)
        k = index * STREAM_BANDS + band
        bins = self._temp_bins
        bins.add(k, np.asarray(vec, dtype=float))
        self._temp_t[k] += (temp - self._temp_t[k]) / bins.count[k]
        self._temp_sum[0] += temp
        self._temp_sum[1] += 1
        self._temp_last = temp

    def _follow_temperature(self, delta: float) -> None:
        """Move the filter's map by the fitted slopes over a temperature change (degC).

        The slopes' own uncertainty over the change enters the covariance (a known input
        with an uncertain gain: ``P += diag(sd_a^2, (s sd_c)^2) delta^2``).
        """
        a, c, _ = self._slopes  # type: ignore[misc]  # (called with slopes set)
        theta = self._theta.copy()
        theta[:3] += a * delta
        theta[3:] *= 1.0 + c * delta
        if np.all(theta[3:] * self._prior_sens > 0):
            self._theta = theta
            sd = self._slope_sd
            if sd is not None:
                var = np.concatenate([sd[:3] ** 2, (theta[3:] * sd[3:]) ** 2]) * delta ** 2
                self._cov[self._diag] += var
            self._map = None

    @staticmethod
    def _measurement_var(count: float) -> float:
        """Return the noise variance (g^2) of a window that finds ``count`` before it in its bin.

        The window's information is the increase of its bin's information,
        ``1 / (s_w^2 / (n + 1) + s_m^2) - 1 / (s_w^2 / n + s_m^2)``: summed over a bin's
        windows it is the batch fit's ``1 / (s_w^2 / n + s_m^2)``.
        """
        sw2, sm2 = WINDOW_NOISE_G ** 2, MODEL_NOISE_G ** 2
        gain = 1.0 / (sw2 / (count + 1.0) + sm2)
        if count > 0:
            gain -= 1.0 / (sw2 / count + sm2)
        return 1.0 / max(gain, 1e-12)

    def _update(self, vec: list[float], var: float) -> float:
        """One EKF update with one window's norm; return its normalised innovation.

        Plain floats for the 6-vectors, one preallocated 6x6 array for the covariance.
        """
        cov, h, ph = self._cov, self._h, self._ph
        t0, t1, t2, s0, s1, s2 = self._theta_list
        x0, x1, x2 = (vec[0] - t0) / s0, (vec[1] - t1) / s1, (vec[2] - t2) / s2
        norm = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        h0, h1, h2 = -x0 / (norm * s0), -x1 / (norm * s1), -x2 / (norm * s2)
        hs = (h0, h1, h2, h0 * x0, h1 * x1, h2 * x2)
        h[:] = hs
        np.dot(cov, h, out=ph)
        p = ph.tolist()
        s = var + sum(a * b for a, b in zip(hs, p))
        innov = 1.0 - norm
        z = abs(innov) / math.sqrt(s)
        if z > INNOVATION_GATE and abs(innov) > 0.02:
            s *= z / INNOVATION_GATE   # Huber on the normalised innovation
            self.counts['outliers'] += 1
        k = innov / s
        consider = self._consider
        if consider:
            # a profiled offset is a consider state (Schmidt): its uncertainty enters the
            # others' gains, but it is moved only by full refits (its posterior is not
            # Gaussian; a linear update along its second-order measurement misleads);
            # so is a gain outside the chosen model (offsets only)
            keep = [p[i] for i in consider]
            for i in consider:
                p[i] = 0.0
        new = [a + b * k for a, b in zip(self._theta_list, p)]
        if not all(math.isfinite(v) for v in new) or not (
                new[3] * s0 > 0 and new[4] * s1 > 0 and new[5] * s2 > 0):
            self.counts['outliers'] += 1
            return z
        self._theta_list = new
        self._theta[:] = new
        ph *= 1.0 / math.sqrt(s)
        cov -= np.multiply.outer(ph, ph)
        if consider:
            for i, kv in zip(consider, keep):
                cov[i, i] += kv * kv / s
        if self.counts['used'] % 64 == 0:
            cov += cov.T
            cov *= 0.5
            self._map = None
        # the applied map is rebuilt when it moved by 0.1 mg (or every 64 windows)
        if self._map is not None:
            ref = self._map_theta_list
            for a, b, c in zip(new, ref, self._map_scale_list):
                if abs(a - b) > 1e-4 * c:
                    self._map = None
                    break
        return z

    def _prior_now(self, t: float) -> Prior:
        """Return the prior widened by the random walk since the first used window."""
        if not self._q_on or self._first_t is None or t <= self._first_t:
            return self.prior
        hours = (t - self._first_t) / 3600.0
        off = np.sqrt(self.prior.offset_std_g ** 2 + self.drift_offset_g ** 2 * hours)
        gain = np.sqrt(self.prior.gain_std ** 2 + self.drift_gain ** 2 * hours)
        return Prior(self.prior.mean, off, gain, self.prior.source)

    def _schedule(self, full: bool) -> None:
        used = self.counts['used']
        self._last_refit = used
        self._refit_wanted = False
        if full:
            self._full_wanted = False
            self._last_full = used
            self._next_full = (min(2 * used, FULL_REFIT_EARLY) if used < FULL_REFIT_EARLY
                               else used + FULL_REFIT_WINDOWS)
            self._next_full = max(self._next_full, used + 1)
        self._next_refit = min(used + QUICK_REFIT_WINDOWS, self._next_full)

    def refit(self) -> None:
        """Re-estimate from the bins with the batch fit; reset the filter to its posterior.

        Data that contradict the model leave the filter as it is (counted in
        ``refits_refused``, the reason in :meth:`quality`).
        """
        self._schedule(True)
        if self._last_t is None:
            return
        t = self._last_t
        self.counts['refits'] += 1
        warm = self._temperature_refit(t)
        if warm is not None:
            cal, theta, cov = warm
        else:
            bins = self._bins.for_fit(t, self._q_res)
            model = 'auto' if 'temperature' in self.model else self.model
            try:
                cal = fit_bins(bins, self._prior_now(t), start=self._theta, model=model)
            except InsufficientDataError as exc:
                self.counts['refits_refused'] += 1
                self._reason = str(exc)
                return
            theta = np.concatenate([cal.offset, cal.sensitivity])
            cov = np.asarray(cal.info['covariance'], dtype=float)
            self._slopes = None
        self._reason = None
        if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(cov))):
            self.counts['refits_refused'] += 1
            return
        self._theta = theta
        self._cov = 0.5 * (cov + cov.T)
        self._cross = np.asarray(cal.info.get('cross_axis_xy_xz_yz', np.zeros(3)), dtype=float)
        axis = cal.info.get('profiled_axis')
        self._held = None if axis is None else _AXIS_NAMES.index(axis)
        if self._held is not None:
            self._held_var, self._held_t = float(self._cov[self._held, self._held]), t
        self._set_model(cal.info.get('model', {}).get('chosen'))
        self._map = None

    def _set_model(self, chosen: Optional[str]) -> None:
        """Keep a full refit's model: its gains are consider states if outside it."""
        self._chosen = chosen if chosen in MODELS else None
        self._fixed = GAINS if self._chosen == 'offset' else ()
        held = () if self._held is None else (self._held,)
        self._consider = tuple(sorted(set(held) | set(self._fixed)))

    def _temperature_refit(
            self, t: float) -> Optional[tuple[CalibrationMap, FloatArray, FloatArray]]:
        """Return ``(cal, theta now, covariance now)`` of a temperature model, or None.

        The direction x band bins fitted with the temperature models among the candidates
        (reference: the mean temperature of the used windows); None when there are none,
        the data contradict the model, or no temperature model is chosen (the fading bins
        then refit as without a temperature).
        """
        tb = self._temp_bins
        if tb is None or self.model not in ('auto',) and 'temperature' not in self.model:
            return None
        ref = self._temp_sum[0] / max(self._temp_sum[1], 1)
        tb.temperature = self._temp_t - ref
        tb.reference_degc = ref
        start = self._theta if self._slopes is None else self._at_reference(ref)
        try:
            cal = fit_bins(tb, self._prior_now(t), start=start, model=self.model)
        except InsufficientDataError:
            return None
        temp = cal.info.get('temperature') or {}
        if not temp.get('used'):
            return None
        a = np.asarray(temp['offset_slope_counts_per_degc'], dtype=float)
        c = np.asarray(temp['gain_slope_per_degc'], dtype=float)
        full = np.asarray(temp['covariance_map_slopes'], dtype=float)
        d = (self._temp_last if self._temp_last is not None else ref) - ref
        theta = np.concatenate([cal.offset + a * d, cal.sensitivity * (1.0 + c * d)])
        jac = np.zeros((6, 12))
        jac[:3, :3] = np.eye(3)
        jac[:3, 6:9] = d * np.eye(3)
        jac[3:, 3:6] = np.diag(1.0 + c * d)
        jac[3:, 9:12] = np.diag(cal.sensitivity * d)
        self._slopes = (a, c, ref)
        self._slope_sd = np.sqrt(np.clip(np.diag(full)[6:], 0.0, None))
        return cal, theta, jac @ full @ jac.T

    def _at_reference(self, ref: float) -> FloatArray:
        """Return the filter's map brought back to ``ref`` degC by the slopes."""
        a, c, _ = self._slopes  # type: ignore[misc]  # (called with slopes set)
        d = (self._temp_last if self._temp_last is not None else ref) - ref
        theta = self._theta.copy()
        theta[:3] -= a * d
        theta[3:] /= 1.0 + c * d
        return np.concatenate([theta, self._cross, a, c])

    def _quick_refit(self) -> None:
        """Refit from the bins: a few warm-started MAP steps, Laplace's covariance.

        A profiled offset is held where it is (and keeps at least its last full
        posterior's variance). Corrects the tracker's linearisation and follows the bins'
        forgetting means at a fraction of a full refit's cost.
        """
        self._schedule(False)
        if self._last_t is None:
            return
        t = self._last_t
        bins = self._bins.for_fit(t, self._q_res)
        idx, weight, mean, cov = bins.summary()
        if idx.size == 0:
            return
        self.counts['quick_refits'] += 1
        pt, ps_free = _full(self._prior_now(t))
        ps = ps_free
        start = np.concatenate([self._theta, self._cross])
        if self._held is not None:
            pt, ps = pt.copy(), ps_free.copy()
            pt[self._held] = start[self._held]
            ps[self._held] *= 1e-6
        # the model of the last full refit, without its temperature part (the fading bins
        # see the map at the temperature of late)
        base = (self._chosen or 'offset+gain+cross').replace('+temperature', '')
        free = np.asarray(MODELS[base], dtype=np.int64)
        rep = reported(free)
        theta, info, resid, _ = _map_fit(start, pt, ps, mean, cov, weight,
                                         max_iter=QUICK_REFIT_ITERATIONS, tol=1e-7,
                                         free=free)
        if not (np.all(np.isfinite(theta)) and np.all(theta[3:6] * self._prior_sens > 0)):
            self.counts['refits_refused'] += 1
            return
        # Laplace's covariance at the (conditional) MAP, with the noise scale of fit_bins;
        # a held (profiled) offset keeps at least its last full posterior's variance, plus
        # the random walk since, its correlations unchanged
        post = consider_covariance(info[np.ix_(rep, rep)], ps_free[rep],
                                   _noise_scale(resid, weight), _member(rep, free))[:6, :6]
        if self._held is not None:
            a = self._held
            floor = self._held_var + self._q[a] * max(t - self._held_t, 0.0)
            if floor > post[a, a] > 0:
                r = math.sqrt(floor / post[a, a])
                post[a, :] *= r
                post[:, a] *= r
        if not np.all(np.isfinite(post)):
            self.counts['refits_refused'] += 1
            return
        self._theta = theta[:6].copy()
        self._cross = theta[6:9].copy()
        self._cov = 0.5 * (post + post.T)
        self._map = None

    # -- reading ----------------------------------------------------------------------------
    def noise_g(self) -> list[float]:
        """Return the per-axis sample noise (g rms) seen in the used still windows.

        From the windows' mean absolute deviation (the detector's ``m_i``, input units),
        times sqrt(pi / 2) for Gaussian noise; one count's quantisation before any window.
        """
        sens = np.abs(self._theta[3:])
        used = self.counts['used']
        if used == 0 or self._dev_sum <= 0:
            return (np.sqrt(1.0 / 12.0) / sens).tolist()
        return (math.sqrt(math.pi / 2.0) * self._dev_sum / used / sens).tolist()

    def calibration(self) -> Optional[CalibrationMap]:
        """Return the current posterior map, or None before the first used still window.

        (Before any still window the posterior is the prior itself, which the pipeline
        applies as it is.)
        """
        if self.counts['used'] == 0:
            return None
        return self._posterior_map()

    @property
    def _theta(self) -> FloatArray:
        return self._theta_arr

    @_theta.setter
    def _theta(self, value: ArrayLike) -> None:
        self._theta_arr = np.array(value, dtype=float).reshape(6)
        self._theta_list = self._theta_arr.tolist()

    def _posterior_map(self) -> CalibrationMap:
        if self._map is None:
            self._snapshot = (self._theta.copy(), self._cov.copy(), self.noise_g())
            self._map = self._build(*self._snapshot)
            self._map_theta = self._snapshot[0]
            self._map_theta_list = self._map_theta.tolist()
        return self._map

    def _build(self, theta: FloatArray, cov: FloatArray, noise: list[float]) -> CalibrationMap:
        info = posterior_info(self.prior, theta, cov, {'noise_g': list(noise),
                                                       'accepted': True})
        learned = np.asarray(info['learned'])
        identified = tuple(bool(learned[i] > 0.5 and learned[i + 3] > 0.5) for i in range(3))
        return CalibrationMap(theta[:3], theta[3:], method='gravity', identified=identified,
                              info=info)

    def _recent_vectors(self) -> FloatArray:
        return self._recent[:self._recent_n]

    def quality(self) -> dict[str, Any]:
        """Return the live quality figure (JSON-ready dict).

        Keys: ``error_before_g`` (the prior) and ``error_after_g`` (the current map) over
        the recent still windows; ``offset_sd_g``, ``gain_sd`` and ``learned`` per axis
        and parameter; ``prior_source``; ``bins``; the window and refit counters;
        ``accepted``; and ``reason`` when the last refit was refused or most recent
        windows were outliers (the data contradict the model).
        """
        recent = self._recent_vectors()
        cal = self._posterior_map()
        out = {'error_before_g': calibration_error(recent, self.prior.mean),
               'error_after_g': calibration_error(recent, cal),
               'recent_windows': int(recent.shape[0]), 'prior_source': self.prior_source,
               'offset_sd_g': cal.info['offset_sd_g'], 'gain_sd': cal.info['gain_sd'],
               'learned': cal.info['learned'], 'accepted': True,
               'bins': int(self._bins.bins.occupied.size), 'memory_s': self.memory_s}
        out.update(self.counts)
        used = self.counts['used']
        if self._reason is not None:
            out['accepted'] = False
            out['reason'] = self._reason
        elif used >= 32 and self.counts['outliers'] > 0.5 * used:
            out['accepted'] = False
            out['reason'] = ('most still windows are outliers of the model: they are not '
                             'gravity seen through a per-axis map')
        return out

    # -- state --------------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Return everything learned as a JSON-ready dict."""
        return {'version': _STATE_VERSION, 'kind': 'gravity',
                'prior': self.prior.to_dict(), 'theta': self._theta.tolist(),
                'covariance': self._cov.tolist(), 'bins': self._bins.to_dict(),
                'first_t': self._first_t, 'last_t': self._last_t,
                'clock': [self._clock[0], self._clock[1], self.rate_hz],
                'schedule': [self._next_refit, self._next_full, self._last_refit,
                             bool(self._refit_wanted), self._last_full,
                             bool(self._full_wanted)],
                'cross': self._cross.tolist(), 'held': self._held,
                'held_var': [self._held_var, self._held_t],
                'reason': self._reason, 'deviation_sum': self._dev_sum,
                'recent': self._recent_vectors().tolist(), 'counts': dict(self.counts),
                'map': None if self._map is None or self.counts['used'] == 0 else {
                    'theta': self._snapshot[0].tolist(), 'covariance':
                    self._snapshot[1].tolist(), 'noise_g': list(self._snapshot[2])},
                'model': self._chosen, 'temperature': self._temperature_state()}

    def _temperature_state(self) -> dict[str, Any]:
        if self._temp_bins is None:
            return {'now': self._temp_now}
        tb = self._temp_bins
        occ = tb.occupied
        return {'now': self._temp_now, 'last': self._temp_last, 'base': self._temp_base,
                'sum': list(self._temp_sum), 'bins': tb.to_dict(),
                'mean_degc': self._temp_t[occ].tolist(),
                'slopes': None if self._slopes is None else [
                    self._slopes[0].tolist(), self._slopes[1].tolist(),
                    float(self._slopes[2])],
                'slope_sd': None if self._slope_sd is None else self._slope_sd.tolist()}

    def _parse_temperature(self, data: dict[str, Any]) -> dict[str, Any]:
        """Return :meth:`_temperature_state`'s attributes (ValueError, KeyError if bad)."""
        now = data.get('now')
        out: dict[str, Any] = {'_temp_now': None if now is None else check_temperature(now)}
        if 'bins' not in data:
            return out
        big = BinSet.from_dict(dict(data['bins']))
        if big.bins_per_face != self.bins_per_face or big.bands != STREAM_BANDS:
            raise ValueError('temperature bins: bins_per_face or bands differ from this '
                             'learner')
        idx = big.occupied
        temp_t = np.zeros(big.capacity)
        temp_t[idx] = np.asarray(data['mean_degc'], dtype=float).reshape(idx.size)
        big.temperature = np.zeros(big.capacity)
        total, count = (float(v) for v in data['sum'])
        slopes = data.get('slopes')
        if slopes is not None:
            slopes = (np.asarray(slopes[0], dtype=float).reshape(3),
                      np.asarray(slopes[1], dtype=float).reshape(3), float(slopes[2]))
        slope_sd = data.get('slope_sd')
        slope_sd = None if slope_sd is None else np.asarray(slope_sd, dtype=float).reshape(6)
        values = [temp_t, np.array([total, float(data['last']), float(data['base'])])]
        if slopes is not None:
            values += [slopes[0], slopes[1], np.array([slopes[2]])]
        if slope_sd is not None:
            values.append(slope_sd)
        if not all(np.all(np.isfinite(v)) for v in values):
            raise ValueError('temperature values must be finite')
        # degC a sensor can read (a state saved before readings were range-checked may
        # hold -300 or 1e9, and slopes fitted to them): refused, the state moved aside
        degc = np.concatenate([temp_t[idx], [float(data['last'])],
                               [slopes[2]] if slopes else [], [total / count] if count else []])
        for value in (degc.min(), degc.max()):
            check_temperature(value)
        out.update(_temp_bins=big, _temp_t=temp_t, _temp_sum=[total, int(count)],
                   _temp_last=float(data['last']), _temp_base=int(data['base']),
                   _slopes=slopes, _slope_sd=slope_sd)
        return out

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`; raises StateError when it is bad."""
        try:
            if state.get('kind') != 'gravity' or state.get('version') not in \
                    _STATE_VERSIONS_READ:
                raise ValueError('not a gravity learner state of version '
                                 f'{" or ".join(str(v) for v in _STATE_VERSIONS_READ)}')
            chosen = state.get('model', 'offset+gain+cross')
            if chosen is not None and chosen not in MODELS:
                raise ValueError(f'unknown model {chosen!r}')
            warm = self._parse_temperature(dict(state.get('temperature') or {}))
            theta = np.asarray(state['theta'], dtype=float).reshape(6)
            cov = np.asarray(state['covariance'], dtype=float).reshape(6, 6)
            bins = _FadingBins(self.bins_per_face, BIN_OUTLIER_G * self._scale, self.memory_s)
            bins.load(state['bins'])
            dev_sum = float(state['deviation_sum'])
            recent = np.asarray(state['recent'], dtype=float).reshape(-1, 3)
            counts = {k: int(v) for k, v in dict(state['counts']).items()}
            next_refit, next_full, last_refit, wanted, last_full, full_wanted = \
                state['schedule']
            last_full, full_wanted = int(last_full), bool(full_wanted)
            next_refit, next_full = int(next_refit), int(next_full)
            last_refit, wanted = int(last_refit), bool(wanted)
            cross = np.asarray(state['cross'], dtype=float).reshape(3)
            held = state.get('held')
            held = None if held is None else int(held)
            if held is not None and held not in (0, 1, 2):
                raise ValueError('held axis out of range')
            held_var, held_t = (float(v) for v in state['held_var'])
            reason = state.get('reason')
            reason = None if reason is None else str(reason)
            times = [None if state.get(k) is None else float(state[k])
                     for k in ('first_t', 'last_t')]
            clock = state.get('clock')   # absent (saved before): time at rate_hz from 0
            if clock is not None and len(clock) != 3:
                raise ValueError('clock must be [seconds, sample index, rate_hz]')
            clock = ((0.0, 0), self.rate_hz) if clock is None else (
                (float(clock[0]), int(clock[1])), float(clock[2]))
            if not (math.isfinite(clock[0][0]) and clock[0][1] >= 0
                    and math.isfinite(clock[1]) and clock[1] > 0):
                raise ValueError('clock out of range')
            snap = state.get('map')
            if snap is not None:
                snap = (np.asarray(snap['theta'], dtype=float).reshape(6),
                        np.asarray(snap['covariance'], dtype=float).reshape(6, 6),
                        [float(v) for v in snap['noise_g']][:3])
                if not (np.all(np.isfinite(snap[0])) and np.all(np.isfinite(snap[1]))
                        and len(snap[2]) == 3):
                    raise ValueError('map snapshot must be finite')
            arrays = (theta, cov, recent, cross, np.array([dev_sum, held_var, held_t]),
                      np.array([v for v in times if v is not None]))
            if not all(np.all(np.isfinite(a)) for a in arrays):
                raise ValueError('values must be finite')
            if not np.all(theta[3:] * self.prior.theta[3:] > 0) \
                    or np.any(np.diag(cov) <= 0) or min(next_refit, next_full) < 1 \
                    or last_refit < 0:
                raise ValueError('sensitivity sign, covariance or schedule out of range')
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise StateError(f'bad gravity learner state: {exc}') from None
        self._reset()
        self._theta, self._cov, self._bins = theta, 0.5 * (cov + cov.T), bins
        self._dev_sum = dev_sum
        self._first_t, self._last_t = times
        self._clock, self.rate_hz = clock
        self._next_refit, self._next_full = next_refit, next_full
        self._last_refit, self._refit_wanted = last_refit, wanted
        self._last_full, self._full_wanted = last_full, full_wanted
        self._cross, self._held = cross, held
        self._held_var, self._held_t = held_var, held_t
        self._reason = reason
        for name, value in warm.items():
            setattr(self, name, value)
        self._set_model(chosen)
        recent = recent[-self.recent_windows:]
        self._recent[:recent.shape[0]] = recent
        self._recent_n = recent.shape[0]
        self._recent_pos = recent.shape[0] % self.recent_windows
        self.counts.update(counts)
        if snap is not None:
            self._snapshot = snap
            self._map = self._build(*snap)
            self._map_theta = snap[0]
            self._map_theta_list = snap[0].tolist()
