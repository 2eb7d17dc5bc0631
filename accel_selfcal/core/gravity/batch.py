"""Batch calibration of a whole recording from its still windows (``calibrate_gravity``)."""
from typing import Optional, Union

import numpy as np

from accel_selfcal.core import kernels
from accel_selfcal.core.arrays import ArrayLike
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.gravity.bins import BIN_OUTLIER_G, BinSet, direction_bin
from accel_selfcal.core.detector import _check_threshold, _verdicts
from accel_selfcal.core.gravity.choice import candidates
from accel_selfcal.core.gravity.fit import fit_bins
from accel_selfcal.core.gravity.posterior import _as_prior
from accel_selfcal.core.priors import Prior
from accel_selfcal.core.gravity.temperature import (apply_temperature, bands_of,
                                                    window_temperatures)
from accel_selfcal.core.windows import NORM_BAND_G, scan_windows, still_vectors


def calibrate_gravity(raw: ArrayLike, window_size: int, threshold: float,
                      prior: Union[Prior, CalibrationMap], statistic: str = 'midmean',
                      bins_per_face: int = 6, offset_std_g: Optional[ArrayLike] = None,
                      gain_std: Optional[ArrayLike] = None,
                      max_deviation_g: Optional[float] = 0.06,
                      prior_source: Optional[str] = None,
                      temperature: Optional[ArrayLike] = None,
                      model: str = 'auto') -> CalibrationMap:
    """Calibrate a whole recording on the 1 g sphere from its still windows.

    Parameters
    ----------
    raw : array_like, shape (N, 3)
        Raw input (8-bit counts or uncalibrated g), finite.
    window_size : int
        The activity detector's window, in samples.
    threshold : float
        The detector's threshold ``s`` (paper equation 3).
    prior : Prior or CalibrationMap
        The prior; a map (the factory calibration when known, else the datasheet nominal,
        else the last saved) gets the spread its ``method`` says (:mod:`priors`).
    statistic : {'midmean', 'median'}
        Robust vector of a window (see :func:`robust_vectors`).
    bins_per_face : int
        Direction bins per cube face edge (at most ``6 * bins_per_face**2`` bins).
    offset_std_g, gain_std : array_like, optional
        Replace the prior's spread: offset std in g, sensitivity std relative.
    max_deviation_g : float or None
        Passive windows moving more than this (mean absolute deviation, g) are not used.
    prior_source : str, optional
        Recorded as the prior's source.
    temperature : array_like, shape (N,), optional
        The sensor's temperature (degC) at each sample, when the recording has it: the
        still windows are then binned by temperature band too and the temperature term
        (per-axis offset and gain slopes, :mod:`.temperature`) is a candidate model. None:
        no temperature term.
    model : str
        ``'auto'`` (default): the model is chosen from the data by its evidence
        (:mod:`.choice`; the choice and the reason in ``info['model']``), or one of
        :data:`~accel_selfcal.core.gravity.choice.MODELS`.

    Returns
    -------
    CalibrationMap
        ``method='gravity'``; every parameter estimated; ``info`` holds the posterior
        standard deviations and covariance (:func:`posterior_info`).

    Raises
    ------
    InsufficientDataError
        No usable still window at all, or the still windows contradict the model (the
        reason says how).
    ValueError
        Malformed input.

    Examples
    --------
    >>> from accel_selfcal.core.calibration import CalibrationMap
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(size=(200, 3)); u /= np.linalg.norm(u, axis=1)[:, None]
    >>> still = np.repeat(u * 1.1 + 0.2, 20, axis=0) + rng.normal(0, 0.005, (4000, 3))
    >>> moving = still + rng.normal(0, 0.3, still.shape)  # walking between the poses
    >>> raw = np.stack([still.reshape(200, 20, 3), moving.reshape(200, 20, 3)], 1)
    >>> raw = raw.reshape(-1, 3)
    >>> cal = calibrate_gravity(raw, 20, 0.5, CalibrationMap.identity())
    >>> np.round(cal.offset, 2).tolist(), cal.identified
    ([0.2, 0.2, 0.2], (True, True, True))
    """
    prior = _as_prior(prior, offset_std_g, gain_std, prior_source)
    candidates(model, temperature is not None)   # validates model before the pass
    # every passive, quiet window; the norm band is judged below, under the best map known
    if temperature is None:
        cand = still_vectors(raw, window_size, threshold, prior.mean, statistic,
                             max_deviation_g, norm_band=None)
        temps = None
    else:
        cand, temps = _still_with_temperature(raw, window_size, threshold, prior.mean,
                                              statistic, max_deviation_g, temperature)
    keep = _in_band(cand, prior.mean)
    if not keep.any():
        # nothing to calibrate from at all (the CLI's exit 3); any still window is used
        raise InsufficientDataError('gravity: no usable still window in the data')
    ref = None if temps is None else float(np.mean(np.asarray(temperature, dtype=float)))
    cal = _fit_windows(cand[keep], prior, bins_per_face, temps=_take(temps, keep),
                       reference_degc=ref, model=model)
    refits = 0
    # The band (not free fall, not clipped) is a statement about the true norm. Under the
    # prior's mean a datasheet-sized offset on a vertical axis (2 sd: 0.55 g) puts a still
    # window's norm past 1.5 g, so the prior's band drops good windows; judged again under
    # the posterior map it keeps them (and drops what the posterior says is not gravity).
    for _ in range(BAND_REFITS):
        again = _in_band(cand, cal, temps)
        if np.array_equal(again, keep) or not again.any():
            break
        keep = again
        cal = _fit_windows(cand[keep], prior, bins_per_face, start=_start_of(cal),
                           temps=_take(temps, keep), reference_degc=ref, model=model)
        refits += 1
    cal.info['still_windows'] = int(np.count_nonzero(keep))
    cal.info['band_refits'] = refits
    return cal


def _take(temps, keep):
    return None if temps is None else temps[keep]


def _start_of(cal):
    """Return a fit's parameters as the start of the next (temperature slopes included)."""
    start = [cal.offset, cal.sensitivity]
    temp = (cal.info or {}).get('temperature')
    if temp:
        start += [np.asarray((cal.info or {}).get('cross_axis_xy_xz_yz', np.zeros(3))),
                  np.asarray(temp['offset_slope_counts_per_degc']),
                  np.asarray(temp['gain_slope_per_degc'])]
    return np.concatenate(start)


def _still_with_temperature(raw, window_size, threshold, prior, statistic, max_deviation_g,
                            temperature):
    """Return :func:`still_vectors`'s candidates (no norm band) and their windows' degC."""
    s = _check_threshold(threshold)
    scale = float(np.mean(np.abs(prior.sensitivity)))
    limit = np.inf if max_deviation_g is None else float(max_deviation_g)
    if max_deviation_g is None:
        scale = 1.0
    scan = scan_windows(raw, window_size, statistic, scale, limit)
    passive = ~_verdicts(scan.deviation, scan.m, s)
    take = passive[scan.index]
    temps = window_temperatures(temperature, scan.index[take], scan.window_size,
                                scan.n_samples)
    return scan.vectors[take], temps


#: Times the norm band is judged again under the fitted map in :func:`calibrate_gravity`
#: (each a refit when the kept set changed; the set is stable after one in practice).
BAND_REFITS = 2


def _in_band(vec, cal, temps=None):
    """Return which raw vectors have a norm within :data:`NORM_BAND_G` under ``cal``.

    With ``temps`` (degC per vector) the map at each vector's temperature.
    """
    if vec.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    g = cal.apply(vec) if temps is None else apply_temperature(cal, vec, temps)
    norm = kernels.row_norms(g)
    return (norm > NORM_BAND_G[0]) & (norm < NORM_BAND_G[1])


def _fit_windows(vec, prior, bins_per_face, start=None, temps=None, reference_degc=None,
                 model='auto'):
    """Return :func:`fit_bins` of still-window vectors binned by direction under the prior.

    With ``temps`` (degC per vector) each direction is split into temperature bands
    (:func:`.temperature.bands_of`) and the bins carry their mean temperature.
    """
    scale = BIN_OUTLIER_G * float(np.mean(np.abs(prior.mean.sensitivity)))
    index = direction_bin(prior.mean.apply(vec), bins_per_face)
    if temps is None:
        bins = BinSet(bins_per_face, scale)
        bins.add_many(index, vec)
    else:
        band, bands, ref = bands_of(temps, reference_degc)
        bins = BinSet(bins_per_face, scale, bands=bands)
        index = index * bands + band
        bins.add_many(index, vec)
        bins.add_temperatures(index, temps, ref)
    return fit_bins(bins, prior, vec, start=start, model=model)
