"""Still-window front end of the batch calibrations: detector verdicts and window vectors.

The per-sample pass over a recording: the paper's activity detector on tumbling windows,
then one robust vector (raw units) per usable still window. Everything after it (the
gravity estimator) works on those few vectors. See docs/algorithm.md and docs/gravity.md.
"""
import numpy as np

from accel_selfcal.core.detector import detect_activity

#: Windows whose norm under the prior is outside this band are not gravity (g).
NORM_BAND_G = (0.5, 1.5)


def robust_vectors(blocks, statistic='midmean'):
    """Return one robust vector per window of ``blocks`` (shape (K, W, 3)).

    Parameters
    ----------
    blocks : ndarray, shape (K, W, 3)
        Samples of K windows.
    statistic : {'midmean', 'median'}
        ``median`` is the per-axis median; ``midmean`` (default) the mean of the central
        half of the sorted samples, a median-family estimator as robust to a quarter of
        outliers on either side but not stuck on the 8-bit count grid.

    Returns
    -------
    ndarray, shape (K, 3)
    """
    blocks = np.asarray(blocks, dtype=float)
    if blocks.ndim != 3 or blocks.shape[2] != 3 or blocks.shape[1] < 1:
        raise ValueError(f'blocks must have shape (K, W, 3), got {blocks.shape}')
    if statistic == 'median':
        return np.median(blocks, axis=1)
    if statistic != 'midmean':
        raise ValueError(f"statistic must be 'midmean' or 'median', not {statistic!r}")
    width = blocks.shape[1]
    cut = width // 4
    ordered = np.sort(blocks, axis=1)
    return ordered[:, cut:width - cut, :].mean(axis=1)


def passive_windows(raw, window_size, threshold):
    """Return the paper's detector verdicts on the tumbling windows of ``raw``.

    A thin view of :func:`accel_selfcal.core.detector.detect_activity` (the trailing
    partial window is left out).

    Returns
    -------
    passive : ndarray of bool, shape (K,)
    deviation : ndarray of float, shape (K,)
        ``m_i`` per window, in input units.
    """
    result = detect_activity(raw, window_size, threshold)
    return ~result.window_active, result.deviation


def still_vectors(raw, window_size, threshold, prior, statistic='midmean',
                  max_deviation_g=0.06):
    """Return the robust vectors (raw units) of the usable still windows of ``raw``.

    A window is used when the paper's detector calls it passive, its mean absolute
    deviation is below ``max_deviation_g`` under the prior, and its norm under the prior
    is within 0.5..1.5 g (not free fall, not a clipped or saturated reading).
    """
    raw = np.asarray(raw)
    passive, deviation = passive_windows(raw, window_size, threshold)
    if max_deviation_g is not None:
        passive &= deviation / np.mean(np.abs(prior.sensitivity)) < max_deviation_g
    w = int(window_size)
    starts = np.flatnonzero(passive) * w
    if starts.size == 0:
        return np.zeros((0, 3))
    blocks = raw[:(raw.shape[0] // w) * w].reshape(-1, w, 3)[passive]
    vec = robust_vectors(blocks, statistic)
    norm = np.linalg.norm(prior.apply(vec), axis=1)
    return vec[(norm > NORM_BAND_G[0]) & (norm < NORM_BAND_G[1])]
