"""The temperature term (van Hees et al. 2014): per-axis offset and gain slopes in degC.

With a temperature input, the map of a sample at ``T`` degC is

    offset(T) = offset + a (T - T0),   sensitivity(T) = sensitivity (1 + c (T - T0)),

``T0`` the recording's mean temperature (``info['temperature']['reference_degc']``), ``a``
in raw units per degC, ``c`` relative per degC. The published ``offset`` and
``sensitivity`` are the map at ``T0``; :func:`apply_temperature` applies the map at each
sample's own temperature. Whether the term is used is chosen from the data
(:mod:`.choice`).
"""
from typing import Any, Iterable, Optional

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, FloatArray, IntArray
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity.model import TEMP_GAINS, TEMP_OFFSETS

#: Width (degC) of a temperature band: the still windows of one direction are binned by
#: band, so that the bins see the slopes (a band's spread, +-0.5 degC at 5 mg/degC, moves
#: a bin by 2.5 mg, under the 8 mg model error).
TEMPERATURE_BAND_C = 1.0
#: At most this many bands (a wider range gets wider bands).
MAX_BANDS = 48
#: The temperatures (degC) a sensor can report: an accelerometer works from -40 to 125
#: degC at the most; a value outside this range is no reading (a wrong unit, Kelvin or
#: Fahrenheit beyond it, or garbage), refused like a NaN.
TEMPERATURE_RANGE_C = (-100.0, 200.0)


def check_temperature(degc: float) -> float:
    """Return ``degc`` as float; ValueError unless finite and in :data:`TEMPERATURE_RANGE_C`."""
    value = float(degc)
    lo, hi = TEMPERATURE_RANGE_C
    if not lo <= value <= hi:   # NaN fails too
        raise ValueError(f'temperature must be a finite degC in [{lo:g}, {hi:g}], '
                         f'got {degc!r}')
    return value


def temperature_at(t_ns: ArrayLike, stamps: ArrayLike, degc: ArrayLike) -> FloatArray:
    """Return the temperature at each of ``t_ns`` from readings at ``stamps`` (int64 ns).

    Linear interpolation between the readings (ordered by stamp), the first and last value
    held before and after them; a long gap between two readings is bridged the same way
    (a reader says how long its longest is). Offsets from the first sample keep float64
    exact to well under a microsecond for any recording length. A bag's
    ``/accel/temperature`` and a device file's temperature series both go through here.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    order = np.argsort(stamps, kind='stable')
    at = np.asarray(stamps, np.int64)[order]
    values = np.asarray(degc, np.float64)[order]
    t0 = int(t[0]) if t.size else 0
    return np.interp((t - t0).astype(np.float64), (at - t0).astype(np.float64), values)


def window_temperatures(temperature: ArrayLike, index: ArrayLike, window_size: int,
                        n: int) -> FloatArray:
    """Return the mean temperature (degC) of each window ``index`` of ``window_size`` samples.

    Raises ValueError unless ``temperature`` is finite, one value per sample (``n``).
    """
    temp = np.asarray(temperature, dtype=float).reshape(-1)
    if temp.size != n:
        raise ValueError(f'temperature must have one value per sample ({n}), got {temp.size}')
    if not np.all(np.isfinite(temp)):
        raise ValueError('temperature must be finite (NaN or inf found)')
    lo, hi = TEMPERATURE_RANGE_C
    if temp.size and not (lo <= temp.min() and temp.max() <= hi):
        raise ValueError(f'temperature must lie in [{lo:g}, {hi:g}] degC, got '
                         f'{temp.min():g} to {temp.max():g}')
    w = int(window_size)
    whole = (n // w) * w
    means = temp[:whole].reshape(-1, w).mean(axis=1)
    return means[np.asarray(index, dtype=np.int64)]


def bands_of(temps: ArrayLike,
             reference_degc: Optional[float] = None) -> tuple[IntArray, int, float]:
    """Return ``(band per window, bands, reference degC)`` for window temperatures."""
    temps = np.asarray(temps, dtype=float)
    lo, hi = float(temps.min()), float(temps.max())
    width = max(TEMPERATURE_BAND_C, (hi - lo) / MAX_BANDS + 1e-9)
    bands = int(np.floor((hi - lo) / width)) + 1
    band = np.clip(np.floor((temps - lo) / width).astype(np.int64), 0, bands - 1)
    ref = float(np.mean(temps)) if reference_degc is None else float(reference_degc)
    return band, bands, ref


def temperature_info(theta: FloatArray, post: FloatArray, rep: Iterable[int],
                     reference_degc: float) -> dict[str, Any]:
    """Return the ``info['temperature']`` dict: the slopes and their sd (or 0 if unused)."""
    rep = [int(k) for k in rep]
    on = TEMP_OFFSETS[0] in rep
    sd = np.sqrt(np.clip(np.diag(post), 0.0, None))

    def get(ix):
        if not on:
            return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        return ([float(theta[k]) for k in ix], [float(sd[rep.index(k)]) for k in ix])
    a, a_sd = get(TEMP_OFFSETS)
    c, c_sd = get(TEMP_GAINS)
    sens = np.abs(theta[3:6])
    return {'used': bool(on), 'reference_degc': float(reference_degc),
            'offset_slope_counts_per_degc': a, 'offset_slope_sd_counts_per_degc': a_sd,
            'offset_slope_g_per_degc': (np.asarray(a) / sens).tolist(),
            'offset_slope_sd_g_per_degc': (np.asarray(a_sd) / sens).tolist(),
            'gain_slope_per_degc': c, 'gain_slope_sd_per_degc': c_sd,
            'covariance_map_slopes': _map_slopes_cov(post, rep, on)}


def _map_slopes_cov(post, rep, on):
    """Return the 12x12 covariance of (offsets, sensitivities, a, c) (None if unused)."""
    if not on:
        return None
    at = [rep.index(k) for k in tuple(range(6)) + TEMP_OFFSETS + TEMP_GAINS]
    return np.asarray(post)[np.ix_(at, at)].tolist()


def apply_temperature(cal: CalibrationMap, raw: ArrayLike,
                      temperature_degc: ArrayLike) -> FloatArray:
    """Return ``raw`` (N, 3) in g under ``cal`` at each sample's temperature.

    A map without a used temperature term (``cal.info['temperature']['used']``) is applied
    as it is (``cal.apply``).
    """
    info = (cal.info or {}).get('temperature') or {}
    if not info.get('used'):
        return cal.apply(raw)
    raw = np.asarray(raw, dtype=float)
    dt = np.asarray(temperature_degc, dtype=float).reshape(-1, 1) - info['reference_degc']
    # a sample without a temperature reading gets the map at the reference temperature
    # (the published one), never a NaN
    dt = np.where(np.isfinite(dt), dt, 0.0)
    offset = cal.offset + np.asarray(info['offset_slope_counts_per_degc']) * dt
    sens = cal.sensitivity * (1.0 + np.asarray(info['gain_slope_per_degc']) * dt)
    return (raw - offset) / sens
