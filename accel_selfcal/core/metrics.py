"""Error figures: the paper's mean absolute error, GGIR's still-window error, detector scores.

The paper sums "the absolute error" over its triaxial values and divides by their number
(0.093 g = 2727.32 g / 29226). It does not say how a triaxial error becomes one number; we
offer both readings and default to ``mode='norm'`` (the length of the error vector): it is
the error of the acceleration as a vector, independent of the sensor's axis directions,
and it is what a user of the calibrated vector sees. ``mode='sum'`` (the sum of the three
absolute component errors) is up to sqrt(3) times larger.
"""
from typing import Any, Optional

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, AnyArray, FloatArray
from accel_selfcal.core.calibration import CalibrationMap

MODES = ('norm', 'sum')
ACTIVE_LABELS = ('walk',)
PASSIVE_LABELS = ('lie', 'sit', 'stand')


def _pair(a, b):
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f'need two (N, 3) arrays of one shape, got {a.shape} and {b.shape}')
    return a, b


def _select(n, mask):
    if mask is None:
        return slice(None)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (n,):
        raise ValueError(f'mask must have shape ({n},), got {mask.shape}')
    return mask


def mean_abs_error(g: ArrayLike, ref: ArrayLike, mode: str = 'norm',
                   mask: Optional[ArrayLike] = None) -> float:
    """Return the paper's mean absolute error per triaxial value, in the unit of the input.

    Parameters
    ----------
    g, ref : array_like, shape (N, 3)
        Calibrated output and the reference (truth or another calibration's output).
    mode : {'norm', 'sum'}
        ``'norm'``: mean of ``||g - ref||``; ``'sum'``: mean of ``sum |g - ref|``.
    mask : array_like of bool, shape (N,), optional
        Only these samples.

    Returns
    -------
    float
        NaN is never returned: an empty selection raises ValueError.

    Examples
    --------
    >>> round(mean_abs_error([[0.0, 0.0, 1.0]], [[0.0, 0.3, 1.4]]), 6)
    0.5
    >>> round(mean_abs_error([[0.0, 0.0, 1.0]], [[0.0, 0.3, 1.4]], mode='sum'), 6)
    0.7
    """
    a, b = _pair(g, ref)
    if mode not in MODES:
        raise ValueError(f"mode must be 'norm' or 'sum', got {mode!r}")
    diff = (a - b)[_select(a.shape[0], mask)]
    if diff.shape[0] == 0:
        raise ValueError('no samples to average')
    if mode == 'norm':
        return float(np.sqrt(np.einsum('ij,ij->i', diff, diff)).mean())
    return float(np.abs(diff).sum(axis=1).mean())


def per_axis_mae(g: ArrayLike, ref: ArrayLike, mask: Optional[ArrayLike] = None) -> FloatArray:
    """Return the mean absolute error per axis, shape (3,)."""
    a, b = _pair(g, ref)
    diff = (a - b)[_select(a.shape[0], mask)]
    if diff.shape[0] == 0:
        raise ValueError('no samples to average')
    return np.abs(diff).mean(axis=0)


def calibration_distance(cal_a: CalibrationMap, cal_b: CalibrationMap, raw: ArrayLike,
                         mode: str = 'norm', mask: Optional[ArrayLike] = None) -> float:
    """Return the mean absolute error between two calibrations applied to the same ``raw``."""
    return mean_abs_error(cal_a.apply(raw), cal_b.apply(raw), mode=mode, mask=mask)


def still_window_means(g: ArrayLike, window_size: int,
                       sd_threshold: float = 0.013) -> FloatArray:
    """Return the means (K, 3) of the still windows of calibrated data ``g`` (in g).

    A window (tumbling, ``window_size`` samples; GGIR uses 10 s) is still when the standard
    deviation of every axis is below ``sd_threshold`` g (GGIR: 13 mg) and every absolute
    mean is below 2 g.
    """
    x = np.asarray(g, dtype=float)
    w = int(window_size)
    if w < 2:
        raise ValueError(f'window_size must be >= 2, got {window_size!r}')
    k = x.shape[0] // w
    if k == 0:
        return np.zeros((0, 3))
    win = x[:k * w].reshape(k, w, 3)
    sd = win.std(axis=1)
    mean = win.mean(axis=1)
    still = np.all(sd < sd_threshold, axis=1) & np.all(np.abs(mean) < 2.0, axis=1)
    return mean[still]


def ggir_calibration_error(g: Optional[ArrayLike] = None, window_size: int = 200,
                           sd_threshold: float = 0.013,
                           window_means: Optional[ArrayLike] = None) -> Optional[float]:
    """Return GGIR's calibration error: mean ``|norm(window mean) - 1|`` over still windows.

    Give either calibrated data ``g`` (in g; still windows found by
    :func:`still_window_means`) or ``window_means`` (K, 3) directly.

    Returns
    -------
    float or None
        None when there is no still window.
    """
    if window_means is None:
        if g is None:
            raise ValueError('give g or window_means')
        window_means = still_window_means(g, window_size, sd_threshold)
    means = np.asarray(window_means, dtype=float).reshape(-1, 3)
    if means.shape[0] == 0:
        return None
    return float(np.abs(np.linalg.norm(means, axis=1) - 1.0).mean())


def detector_agreement(active: ArrayLike, labels: ArrayLike) -> dict[str, Any]:
    """Score activity flags against labels: walking active, lying/sitting/standing passive.

    ``transition`` and any other label is ignored; a label detail after a colon is ignored.

    Returns
    -------
    dict
        ``sensitivity`` (walk samples flagged active), ``specificity`` (still samples flagged
        passive), ``balanced_accuracy``, ``accuracy`` and the counts ``n_active_label``,
        ``n_passive_label``; a rate is None when its class is absent.
    """
    act = np.asarray(active, dtype=bool)
    lab = base_labels(labels)
    if act.shape != lab.shape:
        raise ValueError(f'active {act.shape} and labels {lab.shape} differ in shape')
    pos = np.isin(lab, ACTIVE_LABELS)
    neg = np.isin(lab, PASSIVE_LABELS)
    return agreement_from_masks(act, pos, neg)


def base_labels(labels: ArrayLike) -> AnyArray:
    """Return the labels without their detail (``lie:left`` -> ``lie``), as an object array.

    Labels come in runs (a label holds for a whole activity), so each run is split once.

    >>> base_labels(['lie:left', 'lie:left', 'walk']).tolist()
    ['lie', 'lie', 'walk']
    """
    lab = np.asarray(labels, dtype=object).reshape(-1)
    if lab.size == 0:
        return lab
    starts = np.flatnonzero(np.concatenate(([True], lab[1:] != lab[:-1])))
    heads = np.array([str(v).split(':', 1)[0] for v in lab[starts]], dtype=object)
    return np.repeat(heads, np.diff(np.append(starts, lab.size)))


def agreement_from_masks(active: ArrayLike, positive: ArrayLike,
                         negative: ArrayLike) -> dict[str, Any]:
    """Score flags against boolean truth masks (``positive`` should be active)."""
    act = np.asarray(active, dtype=bool)
    pos = np.asarray(positive, dtype=bool)
    neg = np.asarray(negative, dtype=bool)
    n_pos, n_neg = int(pos.sum()), int(neg.sum())
    sens = float(act[pos].mean()) if n_pos else None
    spec = float((~act[neg]).mean()) if n_neg else None
    bal = None if sens is None or spec is None else 0.5 * (sens + spec)
    acc = (float((act[pos].sum() + (~act[neg]).sum()) / (n_pos + n_neg))
           if n_pos + n_neg else None)
    return {'sensitivity': sens, 'specificity': spec, 'balanced_accuracy': bal,
            'accuracy': acc, 'n_active_label': n_pos, 'n_passive_label': n_neg}
