"""The published posterior: its ``info`` dict, the priors it starts from, GGIR's error."""
from typing import Any, Optional, Union

import numpy as np

from accel_selfcal.core import kernels
from accel_selfcal.core.arrays import ArrayLike, FloatArray
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity.bins import BinSet
from accel_selfcal.core.gravity.model import _AXIS_NAMES, _residuals
from accel_selfcal.core.priors import Prior, prior_for


def _as_prior(prior: Union[Prior, CalibrationMap], offset_std_g: Optional[ArrayLike] = None,
              gain_std: Optional[ArrayLike] = None, prior_source: Optional[str] = None) -> Prior:
    if isinstance(prior, Prior):
        out = prior
        if offset_std_g is not None or gain_std is not None:
            out = out.with_std(offset_std_g, gain_std, prior_source or 'config')
        elif prior_source:
            out = Prior(out.mean, out.offset_std_g, out.gain_std, prior_source)
        return out
    if not isinstance(prior, CalibrationMap):
        raise ValueError('prior must be a CalibrationMap or a Prior')
    return prior_for(prior, offset_std_g, gain_std, prior_source)


def calibration_error(raw_vectors: ArrayLike, cal: CalibrationMap) -> float:
    """Return GGIR's calibration error: mean ``abs(norm(g) - 1)`` of vectors under ``cal``.

    Parameters
    ----------
    raw_vectors : array_like, shape (K, 3)
        Still-window vectors in raw units.
    cal : CalibrationMap

    Returns
    -------
    float
        In g; NaN is never returned (0.0 for no vectors).
    """
    vec = np.asarray(raw_vectors, dtype=float).reshape(-1, 3)
    if vec.shape[0] == 0:
        return 0.0
    return float(np.mean(np.abs(kernels.row_norms(cal.apply(vec)) - 1.0)))


def bins_error(bins: BinSet, cal: CalibrationMap, theta: Optional[FloatArray] = None) -> float:
    """Return GGIR's calibration error (g) of the windows summarised in ``bins`` under ``cal``.

    Each bin counts with its weight; its mean ``abs(norm - 1)`` is taken at the bin's mean
    with the second-order correction for the spread of directions inside it. ``theta``
    (15 values, with temperature slopes) evaluates each bin at its own temperature
    (``bins.temperature``); the cross-axis terms are not applied either way.
    """
    idx, weight, mean, cov = bins.summary()
    if idx.size == 0:
        return 0.0
    dt = None
    if theta is not None and len(theta) >= 15 and bins.temperature is not None:
        theta = np.asarray(theta, dtype=float).copy()
        theta[6:9] = 0.0
        dt = bins.temperature[idx]
    else:
        theta = np.concatenate([cal.offset, cal.sensitivity, np.zeros(3)])
    resid, _ = _residuals(theta, mean, cov, with_jacobian=False, dt=dt)
    return float(np.sum(weight * np.abs(resid)) / np.sum(weight))


def posterior_info(prior: Prior, theta: FloatArray, cov: FloatArray,
                   extra: Optional[dict[str, Any]] = None) -> dict[str, Any]:
    """Return the ``info`` dict of a posterior map: its standard deviations and covariance.

    Keys: ``offset_sd_counts`` / ``sensitivity_sd_counts`` (raw units, like ``offset`` and
    ``sensitivity``), ``offset_sd_g`` and ``gain_sd`` (relative), ``covariance`` (6x6, raw
    units, order offset xyz then sensitivity xyz), ``learned`` per parameter (1 - posterior
    variance / prior variance: 0 = the prior only, 1 = the data only), the prior and its
    source, and ``axes``: per axis, what the data determined (a summary of ``learned``).
    """
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    sens = np.abs(theta[3:])
    prior_var = prior.std ** 2
    out = {'prior_source': prior.source,
           'prior_offset': prior.mean.offset.tolist(),
           'prior_sensitivity': prior.mean.sensitivity.tolist(),
           'prior_offset_sd_g': prior.offset_std_g.tolist(),
           'prior_gain_sd': prior.gain_std.tolist(),
           'offset_sd_counts': sd[:3].tolist(), 'sensitivity_sd_counts': sd[3:].tolist(),
           'offset_sd_g': (sd[:3] / sens).tolist(), 'gain_sd': (sd[3:] / sens).tolist(),
           'learned': np.clip(1.0 - np.diag(cov) / prior_var, 0.0, 1.0).tolist(),
           'covariance': cov.tolist()}
    # a per-axis summary of what the data determined (more than half the prior variance
    # removed): 'offset+gain', 'offset', 'gain' or 'prior'. Descriptive only: every
    # parameter is estimated whatever its axis's summary says.
    learned = out['learned']
    out['axes'] = {name: {(True, True): 'offset+gain', (True, False): 'offset',
                          (False, True): 'gain', (False, False): 'prior'}[
                              (learned[i] > 0.5, learned[i + 3] > 0.5)]
                   for i, name in enumerate(_AXIS_NAMES)}
    if extra:
        out.update(extra)
    return out
