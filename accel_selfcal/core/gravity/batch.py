"""Batch calibration of a whole recording from its still windows (``calibrate_gravity``)."""
import numpy as np

from accel_selfcal.core import kernels
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.gravity.bins import BIN_OUTLIER_G, BinSet, direction_bin
from accel_selfcal.core.gravity.fit import fit_bins
from accel_selfcal.core.gravity.posterior import _as_prior
from accel_selfcal.core.windows import NORM_BAND_G, still_vectors


def calibrate_gravity(raw, window_size, threshold, prior, statistic='midmean',
                      bins_per_face=6, offset_std_g=None, gain_std=None, max_deviation_g=0.06,
                      prior_source=None):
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
    # every passive, quiet window; the norm band is judged below, under the best map known
    cand = still_vectors(raw, window_size, threshold, prior.mean, statistic, max_deviation_g,
                         norm_band=None)
    keep = _in_band(cand, prior.mean)
    if not keep.any():
        # nothing to calibrate from at all (the CLI's exit 3); any still window is used
        raise InsufficientDataError('gravity: no usable still window in the data')
    cal = _fit_windows(cand[keep], prior, bins_per_face)
    refits = 0
    # The band (not free fall, not clipped) is a statement about the true norm. Under the
    # prior's mean a datasheet-sized offset on a vertical axis (2 sd: 0.55 g) puts a still
    # window's norm past 1.5 g, so the prior's band drops good windows; judged again under
    # the posterior map it keeps them (and drops what the posterior says is not gravity).
    for _ in range(BAND_REFITS):
        again = _in_band(cand, cal)
        if np.array_equal(again, keep) or not again.any():
            break
        keep = again
        cal = _fit_windows(cand[keep], prior, bins_per_face,
                           start=np.concatenate([cal.offset, cal.sensitivity]))
        refits += 1
    cal.info['still_windows'] = int(np.count_nonzero(keep))
    cal.info['band_refits'] = refits
    return cal


#: Times the norm band is judged again under the fitted map in :func:`calibrate_gravity`
#: (each a refit when the kept set changed; the set is stable after one in practice).
BAND_REFITS = 2


def _in_band(vec, cal):
    """Return which raw vectors have a norm within :data:`NORM_BAND_G` under ``cal``."""
    if vec.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    norm = kernels.row_norms(cal.apply(vec))
    return (norm > NORM_BAND_G[0]) & (norm < NORM_BAND_G[1])


def _fit_windows(vec, prior, bins_per_face, start=None):
    """Return :func:`fit_bins` of still-window vectors binned by direction under the prior."""
    bins = BinSet(bins_per_face, BIN_OUTLIER_G * float(np.mean(np.abs(
        prior.mean.sensitivity))))
    bins.add_many(direction_bin(prior.mean.apply(vec), bins_per_face), vec)
    return fit_bins(bins, prior, vec, start=start)
