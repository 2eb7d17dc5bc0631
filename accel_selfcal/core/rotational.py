"""Six-position ("rotational measurement") calibration: the paper's reference method.

Each axis is held once pointing up (+1 g) and once down (-1 g). Per axis ``a``, with
``up_a`` and ``down_a`` the robust reading of axis ``a`` in its two poses::

    offset_a = (up_a + down_a) / 2        sensitivity_a = (up_a - down_a) / 2

The robust reading is the median of the still part of the pose (samples whose local
spread is near the pose's quietest level), so a hand touching the sensor or the start of
the turn does not pull it. Optionally the 12-parameter model of imu_calib
(``g = A raw + c``, a 3x3 matrix and a bias, least squares over every still sample of the
six poses) rides in :attr:`CalibrationMap.matrix`.
"""
from typing import Any, Iterable, Optional

import numpy as np

from accel_selfcal.core.arrays import AnyArray, ArrayLike
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError

POSES = ('x_up', 'x_down', 'y_up', 'y_down', 'z_up', 'z_down')
_GRAVITY = {'x_up': (0, 1.0), 'x_down': (0, -1.0), 'y_up': (1, 1.0), 'y_down': (1, -1.0),
            'z_up': (2, 1.0), 'z_down': (2, -1.0)}


def _moving_std(x, half):
    """Per-sample max-over-axes standard deviation in a centred window of 2*half+1."""
    n = x.shape[0]
    c1 = np.vstack([np.zeros((1, 3)), np.cumsum(x, axis=0)])
    c2 = np.vstack([np.zeros((1, 3)), np.cumsum(x * x, axis=0)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    cnt = (hi - lo)[:, None]
    mean = (c1[hi] - c1[lo]) / cnt
    var = np.maximum((c2[hi] - c2[lo]) / cnt - mean * mean, 0.0)
    return np.sqrt(var).max(axis=1)


def _still_mask(x, half):
    """Return the samples whose local spread is within 3x the quietest level of this segment."""
    spread = _moving_std(x, half)
    floor = np.percentile(spread, 10)
    return spread <= 3.0 * floor + 1e-9 * (1.0 + np.abs(x).max())


def _segments(mask):
    """Return (start, stop) of each run of True in ``mask``."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def find_poses(raw: ArrayLike, fs: Optional[float] = None,
               min_still_s: float = 1.0) -> AnyArray:
    """Label the six poses of an unlabelled six-position recording.

    Still runs (local spread near the recording's noise floor, at least ``min_still_s``
    long) are grouped; each run is assigned to the axis whose median reading is farthest
    from the recording's mid-range and to the side (up/down) of that deviation; for each
    pose the longest run is kept.

    Returns
    -------
    ndarray of object, shape (N,)
        ``x_up`` ... ``z_down`` on the kept runs, ``''`` elsewhere.

    Raises
    ------
    InsufficientDataError
        When fewer than six distinct poses are found.
    """
    x = np.asarray(raw, dtype=float)
    fs = 20.0 if fs is None else float(fs)
    half = max(2, int(round(0.25 * fs)))
    if x.ndim != 2 or np.count_nonzero(np.all(np.isfinite(x), axis=1)) <= 2 * half:
        raise InsufficientDataError('six-position recording has too few finite samples to '
                                    'find its poses')
    spread = _moving_std(x, half)
    floor = np.percentile(spread, 25)
    still = spread <= 3.0 * floor + 1e-12
    runs = [(a, b) for a, b in _segments(still) if (b - a) >= min_still_s * fs]
    if not runs:
        raise InsufficientDataError('no still segment found: not a six-position recording')
    meds = np.array([np.median(x[a:b], axis=0) for a, b in runs])
    centre = 0.5 * (meds.max(axis=0) + meds.min(axis=0))
    best: dict[Any, Any] = {}
    for (a, b), med in zip(runs, meds):
        dev = med - centre
        axis = int(np.argmax(np.abs(dev)))
        pose = 'xyz'[axis] + ('_up' if dev[axis] > 0 else '_down')
        if pose not in best or (b - a) > (best[pose][1] - best[pose][0]):
            best[pose] = (a, b)
    missing = [p for p in POSES if p not in best]
    if missing:
        raise InsufficientDataError(f'six-position recording lacks poses {missing}')
    labels = np.full(x.shape[0], '', dtype=object)
    for pose, (a, b) in best.items():
        labels[a:b] = pose
    return labels


def calibrate_rotational(raw: ArrayLike, labels: Optional[Iterable[Any]] = None,
                         fs: Optional[float] = None,
                         least_squares: bool = False) -> CalibrationMap:
    """Calibrate from a six-position recording (the paper's rotational measurement).

    Parameters
    ----------
    raw : array_like, shape (N, 3)
        Raw input in any unit.
    labels : array_like of str, shape (N,), optional
        ``x_up`` ... ``z_down`` per sample (``turn`` and anything else ignored); a label
        detail after a colon is ignored. Default, and when no label names a pose (a
        numeric or an activity column): poses found by :func:`find_poses`.
    fs : float, optional
        Sample rate in Hz (sets the still-detection window; default 20).
    least_squares : bool
        Also fit imu_calib's 12-parameter model ``g = A raw + c``; then ``offset`` is that
        model's zero point ``-inv(A) c``, ``sensitivity`` stays the per-axis six-position
        value and ``matrix = A diag(sensitivity)``, so :meth:`CalibrationMap.apply` gives
        exactly ``A raw + c``.

    Returns
    -------
    CalibrationMap
        ``method='rotational'``; ``info`` holds the per-pose readings and sample counts.

    Raises
    ------
    InsufficientDataError
        When a pose is missing, or up and down read the same on an axis.
    """
    x = np.asarray(raw, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f'raw must have shape (N, 3), got {x.shape}')
    if labels is not None:
        labels = np.asarray([str(v).split(':', 1)[0] for v in labels], dtype=object)
        if not set(labels.tolist()) & set(POSES):
            labels = None   # labels of another kind (numbers, activities): find the poses
    if labels is None:
        labels = np.asarray(find_poses(x, fs), dtype=object)
    if labels.shape != (x.shape[0],):
        raise ValueError(f'labels must have shape ({x.shape[0]},), got {labels.shape}')
    fs = 20.0 if fs is None else float(fs)
    half = max(2, int(round(0.25 * fs)))
    reading, used, still_parts = {}, {}, {}
    for pose in POSES:
        idx = np.flatnonzero(labels == pose)
        if idx.size < 3:
            raise InsufficientDataError(f'pose {pose} is missing from the recording')
        seg = x[idx]
        keep = _still_mask(seg, half) if idx.size > 2 * half + 1 else np.ones(idx.size, bool)
        still_parts[pose] = seg[keep]
        reading[pose] = np.median(seg[keep], axis=0)
        used[pose] = int(keep.sum())
    up = np.array([reading[f'{a}_up'][i] for i, a in enumerate('xyz')])
    down = np.array([reading[f'{a}_down'][i] for i, a in enumerate('xyz')])
    sens = 0.5 * (up - down)
    if np.any(sens <= 0) or not np.all(np.isfinite(sens)):
        raise InsufficientDataError(f'up and down poses do not bracket zero: '
                                    f'up {up.tolist()}, down {down.tolist()}')
    offset = 0.5 * (up + down)
    info = {'poses': {p: reading[p].tolist() for p in POSES}, 'still_samples': used}
    if not least_squares:
        return CalibrationMap(offset, sens, method='rotational', info=info)
    rows, targets = [], []
    for pose in POSES:
        part = still_parts[pose]
        axis, sign = _GRAVITY[pose]
        g = np.zeros(3)
        g[axis] = sign
        # weight each pose equally whatever its length
        w = 1.0 / np.sqrt(part.shape[0])
        rows.append(w * np.hstack([part, np.ones((part.shape[0], 1))]))
        targets.append(w * np.tile(g, (part.shape[0], 1)))
    sol, *_ = np.linalg.lstsq(np.vstack(rows), np.vstack(targets), rcond=None)
    mat_a = sol[:3].T
    bias = sol[3]
    if abs(np.linalg.det(mat_a)) < 1e-12 * np.prod(1.0 / sens):
        raise InsufficientDataError('the 12-parameter fit is singular')
    zero = -np.linalg.solve(mat_a, bias)
    info['least_squares'] = {'A': mat_a.tolist(), 'c': bias.tolist()}
    return CalibrationMap(zero, sens, method='rotational', matrix=mat_a * sens[None, :],
                          info=info)
