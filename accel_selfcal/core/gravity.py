"""Gravity-sphere calibration gated by the activity detector, with an identifiability guard.

The still ("passive") windows of the paper's activity detector each give one robust vector
in raw units. Those vectors are kept in a bounded set of direction bins on the sphere (a
cube map of ``6 * bins_per_face**2`` cells, found after the prior is applied), each bin a
weighted running mean and scatter, so memory is bounded and no orientation dominates. A
per-axis offset and sensitivity are then fitted so that the bins lie on the 1 g sphere:
maximum a posteriori, by damped Gauss-Newton with robust (Huber) weights, under a Gaussian
prior centred on the prior calibration (0.1 g offset, 5 % gain by default).

Only what the data identifies is estimated. The fit's information matrix, whitened by the
prior, says per axis how much the data adds to the prior: an axis whose offset and gain are
both well determined (and that saw gravity both ways, GGIR's +-0.3 g rule) is estimated in
full; an axis that only fixes its offset with the gain held (it saw gravity one way only,
like a trunk sensor's vertical axis) gets its offset; anything else keeps the prior exactly.
A fit that leaves the still-window error (GGIR's calibration error, the mean of
``abs(norm(g) - 1)`` over still windows) larger than the prior's is never accepted.

See docs/gravity.md for the model, the rules and the measured results.

References
----------
van Hees V. T. et al. (2014), Autocalibration of accelerometer data for free-living
physical activity assessment using local gravity and temperature. J. Appl. Physiol. 117.
Gietzelt M. et al. (2008), Automatic self-calibration of body worn triaxial-accelerometers
for application in healthcare. Pervasive Health.
"""
import math

import numpy as np

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError, StateError
# The still-window front end lives in core/windows.py; re-exported here for callers.
from accel_selfcal.core.windows import (NORM_BAND_G, passive_windows,  # noqa: F401
                                        robust_vectors, still_vectors)

#: Prior standard deviation of each offset, in g (a datasheet-sized zero-g error).
OFFSET_STD_G = 0.1
#: Prior standard deviation of each sensitivity, relative (5 %).
GAIN_STD = 0.05
#: Information (in units of the prior's) needed to call a parameter identified: the
#: posterior variance is then at most 1 / (1 + 10) of the prior variance.
MIN_INFORMATION = 10.0
#: GGIR's sphere-coverage rule: an axis must see gravity above +0.3 g and below -0.3 g.
COVERAGE_G = 0.3
#: Noise of one window's norm (g) and the model's floor (g) in the likelihood.
WINDOW_NOISE_G = 0.01
MODEL_NOISE_G = 0.003
#: Huber constant of the robust weights on bin residuals (g).
HUBER_G = 0.01
#: A window further than this from its bin's mean (g) is down-weighted (Huber).
BIN_OUTLIER_G = 0.05
#: Windows (summed over bins) needed beyond 0.3 g on one side of an axis to count it seen.
MIN_COVERAGE_WINDOWS = 3

_STATE_VERSION = 1
_AXIS_NAMES = ('x', 'y', 'z')


# -- direction bins ------------------------------------------------------------------------
def direction_bin(g, bins_per_face):
    """Return the cube-map bin index (0 .. 6 n^2 - 1) of each vector of ``g`` (N, 3)."""
    g = np.atleast_2d(np.asarray(g, dtype=float))
    n = int(bins_per_face)
    mag = np.abs(g)
    face_axis = np.argmax(mag, axis=1)
    rows = np.arange(g.shape[0])
    major = g[rows, face_axis]
    safe = np.where(np.abs(major) > 0, np.abs(major), 1.0)
    face = 2 * face_axis + (major < 0)
    other1 = g[rows, (face_axis + 1) % 3] / safe
    other2 = g[rows, (face_axis + 2) % 3] / safe
    cell1 = np.clip(((other1 + 1.0) * 0.5 * n).astype(int), 0, n - 1)
    cell2 = np.clip(((other2 + 1.0) * 0.5 * n).astype(int), 0, n - 1)
    return (face * n + cell1) * n + cell2


def direction_bin_one(gx, gy, gz, bins_per_face):
    """Return :func:`direction_bin` of one vector, in plain Python (same index, ~10x faster).

    >>> direction_bin_one(0.1, -0.2, 0.97, 6) == int(direction_bin([[0.1, -0.2, 0.97]], 6)[0])
    True
    """
    g = (gx, gy, gz)
    mags = (abs(gx), abs(gy), abs(gz))
    axis = 0 if mags[0] >= mags[1] and mags[0] >= mags[2] else (1 if mags[1] >= mags[2] else 2)
    major = g[axis]
    safe = mags[axis] if mags[axis] > 0 else 1.0
    n = int(bins_per_face)
    cells = []
    for other in (g[(axis + 1) % 3], g[(axis + 2) % 3]):
        cell = int((other / safe + 1.0) * 0.5 * n)
        cells.append(0 if cell < 0 else (n - 1 if cell > n - 1 else cell))
    face = 2 * axis + (1 if major < 0 else 0)
    return (face * n + cells[0]) * n + cells[1]


class BinSet:
    """Bounded direction bins, each a weighted running mean and scatter of raw vectors.

    Parameters
    ----------
    bins_per_face : int
        Cells along each edge of the cube map; the set holds at most ``6 * n**2`` bins.
    outlier_scale : float
        Distance from a bin's mean (input units) past which a new vector is down-weighted
        (Huber weight ``outlier_scale / distance``).
    """

    def __init__(self, bins_per_face=6, outlier_scale=1.0):
        self.bins_per_face = int(bins_per_face)
        if not 1 <= self.bins_per_face <= 16:
            raise ValueError(f'bins_per_face must be in 1..16, got {bins_per_face}')
        self.outlier_scale = float(outlier_scale)
        size = self.capacity
        self.weight = np.zeros(size)
        self.count = np.zeros(size, dtype=np.int64)
        self.mean = np.zeros((size, 3))
        self.m2 = np.zeros((size, 3, 3))

    @property
    def capacity(self):
        """Return the maximum number of bins."""
        return 6 * self.bins_per_face ** 2

    @property
    def occupied(self):
        """Return the indices of the bins that hold data."""
        return np.flatnonzero(self.weight > 0)

    def decay(self, factor):
        """Multiply every bin's weight (and scatter) by ``factor`` (forgetting)."""
        self.weight *= factor
        self.m2 *= factor
        tiny = self.weight < 1e-6
        if np.any(tiny & (self.count > 0)):
            self.weight[tiny] = 0.0
            self.count[tiny] = 0
            self.m2[tiny] = 0.0

    def add(self, index, vector):
        """Add one raw vector to bin ``index`` (weighted Welford update); return True if new."""
        new = self.weight[index] <= 0
        if new:
            weight = 1.0
        else:
            dist = float(np.linalg.norm(vector - self.mean[index]))
            weight = 1.0 if dist <= self.outlier_scale else self.outlier_scale / dist
        total = self.weight[index] + weight
        delta = vector - self.mean[index]
        self.mean[index] += (weight / total) * delta
        self.m2[index] += weight * np.outer(delta, vector - self.mean[index])
        self.weight[index] = total
        self.count[index] += 1
        return bool(new)

    def add_many(self, indices, vectors):
        """Add many vectors at once (batch form: two passes, robust to outliers per bin)."""
        indices = np.asarray(indices, dtype=np.int64)
        vectors = np.asarray(vectors, dtype=float)
        if indices.size == 0:
            return
        size = self.capacity
        ones = np.ones(indices.size)
        for _ in range(2):
            wsum = np.bincount(indices, weights=ones, minlength=size)
            mean = np.stack([np.bincount(indices, weights=ones * vectors[:, k],
                                         minlength=size) for k in range(3)], axis=1)
            mean /= np.where(wsum > 0, wsum, 1.0)[:, None]
            dist = np.linalg.norm(vectors - mean[indices], axis=1)
            ones = np.where(dist <= self.outlier_scale, 1.0,
                            self.outlier_scale / np.maximum(dist, 1e-300))
        centred = vectors - mean[indices]
        m2 = np.zeros((size, 3, 3))
        for a in range(3):
            for b in range(a, 3):
                vals = np.bincount(indices, weights=ones * centred[:, a] * centred[:, b],
                                   minlength=size)
                m2[:, a, b] = vals
                m2[:, b, a] = vals
        self.weight = wsum
        self.count = np.bincount(indices, minlength=size).astype(np.int64)
        self.mean = mean
        self.m2 = m2

    def summary(self):
        """Return ``(index, weight, mean, covariance)`` of the occupied bins."""
        idx = self.occupied
        w = self.weight[idx]
        cov = self.m2[idx] / w[:, None, None]
        return idx, w, self.mean[idx].copy(), cov

    def to_dict(self):
        """Return the occupied bins as a JSON-ready dict."""
        idx = self.occupied
        return {'bins_per_face': self.bins_per_face, 'outlier_scale': self.outlier_scale,
                'index': idx.tolist(), 'weight': self.weight[idx].tolist(),
                'count': self.count[idx].tolist(), 'mean': self.mean[idx].tolist(),
                'm2': self.m2[idx].reshape(-1, 9).tolist()}

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; raises ValueError or KeyError on bad data."""
        out = cls(int(data['bins_per_face']), float(data['outlier_scale']))
        idx = np.asarray(data['index'], dtype=np.int64).reshape(-1)
        k = idx.size
        weight = np.asarray(data['weight'], dtype=float).reshape(k)
        count = np.asarray(data['count'], dtype=np.int64).reshape(k)
        mean = np.asarray(data['mean'], dtype=float).reshape(k, 3)
        m2 = np.asarray(data['m2'], dtype=float).reshape(k, 3, 3)
        if np.any(idx < 0) or np.any(idx >= out.capacity) or len(set(idx.tolist())) != k:
            raise ValueError('bin indices out of range or repeated')
        if not (np.all(np.isfinite(weight)) and np.all(np.isfinite(mean))
                and np.all(np.isfinite(m2)) and np.all(weight > 0)):
            raise ValueError('bin values must be finite with positive weights')
        out.weight[idx] = weight
        out.count[idx] = count
        out.mean[idx] = mean
        out.m2[idx] = m2
        return out


# -- the fit ---------------------------------------------------------------------------------
def _residuals(theta, mean, cov):
    """Return sphere residuals (g) of the bins and their Jacobian (B, 6)."""
    offset, sens = theta[:3], theta[3:]
    x = (mean - offset) / sens
    norm = np.linalg.norm(x, axis=1)
    norm = np.maximum(norm, 1e-9)
    u = x / norm[:, None]
    # second-order correction for the spread of directions inside a bin: the mean of
    # norm(x) over the bin is norm(mean x) + tr(P C P) / (2 norm), P = I - u u^T
    cov_x = cov / np.outer(sens, sens)[None, :, :]
    trace = np.trace(cov_x, axis1=1, axis2=2)
    radial = np.einsum('bi,bij,bj->b', u, cov_x, u)
    resid = norm - 1.0 + 0.5 * (trace - radial) / norm
    jac = np.empty((mean.shape[0], 6))
    jac[:, :3] = -u / sens
    jac[:, 3:] = -u * x / sens
    return resid, jac


def _map_fit(theta0, prior_theta, prior_std, free, mean, cov, bin_weight,
             max_iter=30, tol=1e-9):
    """Return the MAP estimate, the data information matrix and the final residuals."""
    theta = theta0.copy()
    theta[~free] = prior_theta[~free]
    prior_prec = 1.0 / prior_std ** 2
    noise_var = WINDOW_NOISE_G ** 2 / bin_weight + MODEL_NOISE_G ** 2

    def objective(th):
        r, _ = _residuals(th, mean, cov)
        a = np.abs(r)
        rho = np.where(a <= HUBER_G, 0.5 * r * r, HUBER_G * (a - 0.5 * HUBER_G))
        return float(np.sum(rho / noise_var)
                     + 0.5 * np.sum(prior_prec * (th - prior_theta) ** 2))

    damping = 1e-3
    cost = objective(theta)
    fidx = np.flatnonzero(free)
    for _ in range(max_iter):
        r, jac = _residuals(theta, mean, cov)
        a = np.abs(r)
        robust = np.where(a <= HUBER_G, 1.0, HUBER_G / np.maximum(a, 1e-300))
        w = robust / noise_var
        jf = jac[:, fidx]
        hess = jf.T @ (jf * w[:, None]) + np.diag(prior_prec[fidx])
        grad = jf.T @ (w * r) + prior_prec[fidx] * (theta[fidx] - prior_theta[fidx])
        improved = False
        for _ in range(10):
            step = np.linalg.solve(hess + damping * np.diag(np.diag(hess)), -grad)
            trial = theta.copy()
            trial[fidx] += step
            if np.all(trial[3:] * prior_theta[3:] > 0):
                trial_cost = objective(trial)
                if trial_cost <= cost:
                    improved = True
                    break
            damping *= 10.0
        if not improved:
            break
        converged = cost - trial_cost <= tol * max(cost, 1.0)
        theta, cost = trial, trial_cost
        damping = max(damping / 10.0, 1e-9)
        if converged:
            break
    r, jac = _residuals(theta, mean, cov)
    a = np.abs(r)
    w = np.where(a <= HUBER_G, 1.0, HUBER_G / np.maximum(a, 1e-300)) / noise_var
    info = jac.T @ (jac * w[:, None])
    return theta, info, r


def calibration_error(raw_vectors, cal):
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
    return float(np.mean(np.abs(np.linalg.norm(cal.apply(vec), axis=1) - 1.0)))


def bins_error(bins, cal):
    """Return GGIR's calibration error (g) of the windows summarised in ``bins`` under ``cal``.

    Each bin counts with its weight; its mean ``abs(norm - 1)`` is taken at the bin's mean
    with the second-order correction for the spread of directions inside it.
    """
    idx, weight, mean, cov = bins.summary()
    if idx.size == 0:
        return 0.0
    theta = np.concatenate([cal.offset, cal.sensitivity])
    resid, _ = _residuals(theta, mean, cov)
    return float(np.sum(weight * np.abs(resid)) / np.sum(weight))


def _coverage(g, weight):
    """Return per-axis ``(sees above +0.3 g, sees below -0.3 g)`` as two bool arrays.

    A side counts as seen when the bins beyond 0.3 g on it hold at least
    ``MIN_COVERAGE_WINDOWS`` windows together.
    """
    weight = np.asarray(weight, dtype=float)[:, None]
    pos = np.sum(weight * (g > COVERAGE_G), axis=0) >= MIN_COVERAGE_WINDOWS
    neg = np.sum(weight * (g < -COVERAGE_G), axis=0) >= MIN_COVERAGE_WINDOWS
    return pos, neg


def select_free(white_info, coverage_pos, coverage_neg, min_information=MIN_INFORMATION):
    """Return which of the 6 parameters (3 offsets, 3 sensitivities) the data identifies.

    Coverage first (GGIR's rule, per axis): an offset needs the axis to have seen gravity
    beyond 0.3 g one way, a sensitivity both ways. Then, in prior-whitened coordinates,
    the marginal posterior variance of every candidate, ``diag((F + I)^-1)``, must be at
    most ``1 / (1 + min_information)``; the worst candidate is pinned to the prior and the
    rest re-examined (pinning one parameter can make another identifiable, such as an
    offset once its gain is held), until every free parameter passes.

    Parameters
    ----------
    white_info : ndarray, shape (6, 6)
        The data's information matrix scaled by the prior std on both sides.
    coverage_pos, coverage_neg : array_like of 3 bool
        Per axis: saw gravity above +0.3 g / below -0.3 g.
    min_information : float

    Returns
    -------
    ndarray of bool, shape (6,)
    """
    pos = np.asarray(coverage_pos, dtype=bool)
    neg = np.asarray(coverage_neg, dtype=bool)
    free = np.concatenate([pos | neg, pos & neg])
    limit = 1.0 / (1.0 + float(min_information))
    while np.any(free):
        fidx = np.flatnonzero(free)
        var = np.diag(np.linalg.inv(white_info[np.ix_(fidx, fidx)] + np.eye(fidx.size)))
        worst = int(np.argmax(var))
        if var[worst] <= limit:
            break
        free[fidx[worst]] = False
    return free


def fit_bins(bins, prior, vectors=None, offset_std_g=OFFSET_STD_G, gain_std=GAIN_STD,
             min_information=MIN_INFORMATION, prior_source=None, start=None,
             partial='offset'):
    """Fit offset and sensitivity to the bins, keeping unidentified parameters at the prior.

    Parameters
    ----------
    bins : BinSet
    prior : CalibrationMap
        The calibration to start from and fall back to.
    vectors : array_like, shape (K, 3), optional
        Still-window vectors (raw units) to judge the fit on (GGIR calibration error);
        default the bins themselves (:func:`bins_error`).
    offset_std_g, gain_std : float
        Prior standard deviations: offset in g, sensitivity relative.
    min_information : float
        Data information, in units of the prior's, that makes a parameter identified.
    prior_source : str, optional
        Where the prior came from (``factory``, ``nominal``, ``saved``...); defaults to the
        prior's ``method``.
    start : ndarray, shape (6,), optional
        Initial parameters (a previous fit), else the prior.
    partial : {'offset', 'prior'}
        An axis whose offset is identified only with its gain held at the prior (it saw
        gravity one way only): ``offset`` estimates that offset (default), ``prior`` keeps
        the whole axis at the prior (strict).

    Returns
    -------
    CalibrationMap
        ``method='gravity'``, ``identified`` per axis (offset and gain both estimated),
        ``info`` with the per-parameter state, posterior std, coverage, errors before and
        after, and whether the fit was accepted (if not, the prior's values are returned).

    Raises
    ------
    InsufficientDataError
        When there are no bins or the data identifies no parameter at all.
    """
    idx, weight, mean, cov = bins.summary()
    source = prior_source or prior.method
    if idx.size == 0:
        raise InsufficientDataError('gravity: no still windows to calibrate from')
    prior_theta = np.concatenate([prior.offset, prior.sensitivity])
    scale = np.abs(prior.sensitivity)
    prior_std = np.concatenate([offset_std_g * scale, gain_std * scale])
    eff = weight
    all_free = np.ones(6, dtype=bool)
    theta0 = prior_theta if start is None else np.asarray(start, dtype=float)
    theta, info, _ = _map_fit(theta0, prior_theta, prior_std, all_free, mean, cov, eff)
    white = info * np.outer(prior_std, prior_std)
    # coverage needs MIN_COVERAGE_WINDOWS windows beyond +-0.3 g, under the prior and the
    # unconstrained fit alike (a lone odd window or a wandering fit cannot open an axis)
    pos_p, neg_p = _coverage(prior.apply(mean), weight)
    pos_f, neg_f = _coverage(CalibrationMap(theta[:3], theta[3:]).apply(mean), weight)
    pos, neg = pos_p & pos_f, neg_p & neg_f
    free = select_free(white, pos, neg, min_information)
    if partial == 'prior':
        free[:3] &= free[3:]
    elif partial != 'offset':
        raise ValueError(f"partial must be 'offset' or 'prior', not {partial!r}")
    state = []
    for axis in range(3):
        state.append({(True, True): 'offset+gain', (True, False): 'offset',
                      (False, True): 'gain', (False, False): 'prior'}[
                          (bool(free[axis]), bool(free[axis + 3]))])
    if not np.any(free):
        raise InsufficientDataError(
            'gravity: the still windows identify no offset or sensitivity '
            f'(bins={idx.size}, coverage +{pos.tolist()} -{neg.tolist()})')

    def judge(th):
        ok = (np.all(np.isfinite(th))
              and np.all(np.abs(th[3:] / prior_theta[3:] - 1.0) < 0.5)
              and np.all(np.abs(th[:3] - prior_theta[:3]) < 1.0 * scale))
        if not ok:
            return False, math.inf
        cand = CalibrationMap(th[:3], th[3:])
        err = bins_error(bins, cand) if vectors is None else calibration_error(vectors, cand)
        return True, err

    before = bins_error(bins, prior) if vectors is None else calibration_error(vectors, prior)
    stage1 = theta
    theta, info, resid = _map_fit(stage1, prior_theta, prior_std, free, mean, cov, eff)
    sane, after = judge(theta)
    post = np.zeros(6)
    fidx = np.flatnonzero(free)
    cov_post = np.linalg.inv(info[np.ix_(fidx, fidx)] + np.diag(1.0 / prior_std[fidx] ** 2))
    post[fidx] = np.sqrt(np.clip(np.diag(cov_post), 0.0, None))
    post[~free] = prior_std[~free]
    accepted = bool(sane and after <= before)
    info_out = {
        'prior_source': source,
        'prior_offset': prior.offset.tolist(),
        'prior_sensitivity': prior.sensitivity.tolist(),
        'axes': {name: state[i] for i, name in enumerate(_AXIS_NAMES)},
        'offset_estimated': [bool(v) for v in free[:3]],
        'sensitivity_estimated': [bool(v) for v in free[3:]],
        'offset_std_counts': post[:3].tolist(),
        'sensitivity_std_counts': post[3:].tolist(),
        'coverage_pos': pos.tolist(), 'coverage_neg': neg.tolist(),
        'bins': int(idx.size), 'bin_capacity': int(bins.capacity),
        'windows_in_bins': int(bins.count[idx].sum()),
        'rms_residual_g': float(np.sqrt(np.mean(resid ** 2))),
        'error_before_g': before,
        'error_after_g': after if math.isfinite(after) else None,
        'accepted': accepted,
    }
    if not accepted:
        info_out['reason'] = ('fit out of bounds' if not sane else
                              'fit would raise the still-window error: prior kept')
        return CalibrationMap(prior.offset, prior.sensitivity, method='gravity',
                              identified=(False, False, False), info=info_out)
    identified = tuple(s == 'offset+gain' for s in state)
    return CalibrationMap(theta[:3], theta[3:], method='gravity', identified=identified,
                          info=info_out)


# -- batch -------------------------------------------------------------------------------------
def calibrate_gravity(raw, window_size, threshold, prior, statistic='midmean',
                      bins_per_face=6, offset_std_g=OFFSET_STD_G, gain_std=GAIN_STD,
                      min_information=MIN_INFORMATION, max_deviation_g=0.06,
                      prior_source=None, partial='offset'):
    """Calibrate a whole recording on the 1 g sphere from its still windows.

    Parameters
    ----------
    raw : array_like, shape (N, 3)
        Raw input (8-bit counts or uncalibrated g), finite.
    window_size : int
        The activity detector's window, in samples.
    threshold : float
        The detector's threshold ``s`` (paper equation 3).
    prior : CalibrationMap
        The calibration to fall back to where the data identifies nothing: the device's
        factory calibration when known, else the datasheet nominal, else the last saved.
    statistic : {'midmean', 'median'}
        Robust vector of a window (see :func:`robust_vectors`).
    bins_per_face : int
        Direction bins per cube face edge (at most ``6 * bins_per_face**2`` bins).
    offset_std_g, gain_std : float
        The Gaussian prior: offset std in g, sensitivity std relative.
    min_information : float
        Information, in units of the prior's, for a parameter to count as identified.
    max_deviation_g : float or None
        Passive windows moving more than this (mean absolute deviation, g) are not used.
    prior_source : str, optional
        Recorded in ``info['prior_source']`` (defaults to ``prior.method``).
    partial : {'offset', 'prior'}
        Policy for an axis that saw gravity one way only (see :func:`fit_bins`).

    Returns
    -------
    CalibrationMap
        ``method='gravity'``; ``identified`` per axis; ``info`` says which parameters were
        estimated, their posterior std, the prior used and the errors before and after.

    Raises
    ------
    InsufficientDataError
        No usable still window, or nothing identifiable.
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
    if not isinstance(prior, CalibrationMap):
        raise ValueError('prior must be a CalibrationMap')
    vec = still_vectors(raw, window_size, threshold, prior, statistic, max_deviation_g)
    if vec.shape[0] == 0:
        raise InsufficientDataError('gravity: no usable still window in the data')
    bins = BinSet(bins_per_face, BIN_OUTLIER_G * float(np.mean(np.abs(prior.sensitivity))))
    bins.add_many(direction_bin(prior.apply(vec), bins_per_face), vec)
    cal = fit_bins(bins, prior, vec, offset_std_g, gain_std, min_information, prior_source,
                   partial=partial)
    cal.info['still_windows'] = int(vec.shape[0])
    return cal


# -- streaming ---------------------------------------------------------------------------------
class GravityLearner:
    """Streaming gravity calibration: the learner protocol of docs/architecture.md.

    Learns from passive windows only; each costs one robust vector and one bin update
    (O(window_size)), and a refit (bounded: at most ``6 * bins_per_face**2`` bins, a few
    Gauss-Newton steps) falls due every ``refit_every`` used windows at first, then at an
    interval that grows with the data (an eighth of the windows used so far, at most
    ``max_refit_every``), and whenever a new bin fills. A due refit runs when the map is
    next asked for (:meth:`calibration`, :meth:`quality`), so a learner whose method is not
    the one applied costs only its bin updates.

    Parameters
    ----------
    prior : CalibrationMap
        The calibration to start from and fall back to.
    statistic, bins_per_face, offset_std_g, gain_std, min_information, max_deviation_g
        As in :func:`calibrate_gravity`.
    refit_every : int
        Used windows between refits at first.
    max_refit_every : int
        The longest interval between refits, in used windows (bounds the lag of a drift).
    recent_windows : int
        Still windows kept for the live quality figure and the acceptance test.
    horizon_windows : int
        Forgetting: bin weights decay by ``exp(-1 / horizon)`` per passive window (0: off).
    prior_source : str, optional
        Recorded in the result (defaults to ``prior.method``).
    partial : {'offset', 'prior'}
        As in :func:`fit_bins`.
    """

    def __init__(self, prior, statistic='midmean', bins_per_face=6, offset_std_g=OFFSET_STD_G,
                 gain_std=GAIN_STD, min_information=MIN_INFORMATION, max_deviation_g=0.06,
                 refit_every=16, recent_windows=256, horizon_windows=0, prior_source=None,
                 partial='offset', max_refit_every=128):
        if not isinstance(prior, CalibrationMap):
            raise ValueError('prior must be a CalibrationMap')
        robust_vectors(np.zeros((1, 1, 3)), statistic)  # validates statistic
        if int(refit_every) < 1 or int(recent_windows) < 1 or int(horizon_windows) < 0:
            raise ValueError('refit_every, recent_windows >= 1 and horizon_windows >= 0')
        self.prior = prior
        self.statistic = statistic
        self.offset_std_g = float(offset_std_g)
        self.gain_std = float(gain_std)
        self.min_information = float(min_information)
        self.max_deviation_g = None if max_deviation_g is None else float(max_deviation_g)
        self.refit_every = int(refit_every)
        self.max_refit_every = max(self.refit_every, int(max_refit_every))
        self.recent_windows = int(recent_windows)
        self.horizon_windows = int(horizon_windows)
        self.prior_source = prior_source or prior.method
        if partial not in ('offset', 'prior'):
            raise ValueError(f"partial must be 'offset' or 'prior', not {partial!r}")
        self.partial = partial
        self._scale = float(np.mean(np.abs(prior.sensitivity)))
        self._bins = BinSet(bins_per_face, BIN_OUTLIER_G * self._scale)
        self._reset_counters()

    def _reset_counters(self):
        self._recent = np.zeros((self.recent_windows, 3))
        self._recent_n = 0
        self._recent_pos = 0
        self._since_fit = 0
        self._dirty = False
        self._due = False
        self._current = None
        self._last = None
        self.counts = {'windows': 0, 'passive': 0, 'used': 0, 'rejected_motion': 0,
                       'rejected_norm': 0, 'rejected_bad': 0, 'fits': 0,
                       'fits_refused': 0}

    @classmethod
    def from_config(cls, config, prior):
        """Return a learner set up from a ``PipelineConfig`` (horizon and prior spread)."""
        return cls(prior, horizon_windows=int(getattr(config, 'horizon_windows', 0) or 0),
                   offset_std_g=getattr(config, 'offset_std_g', OFFSET_STD_G),
                   gain_std=getattr(config, 'gain_std', GAIN_STD))

    # -- learning ------------------------------------------------------------------------------
    def on_window(self, window):
        """Learn from one closed window of the detector (active windows are only counted)."""
        self.counts['windows'] += 1
        if getattr(window, 'active', True):
            return
        self.counts['passive'] += 1
        samples = np.asarray(window.samples, dtype=float)
        if samples.ndim != 2 or samples.shape[1] != 3 or samples.shape[0] < 1 \
                or not np.all(np.isfinite(samples)):
            self.counts['rejected_bad'] += 1
            return
        if self.max_deviation_g is not None:
            dev = float(window.deviation)
            if not dev / self._scale < self.max_deviation_g:
                self.counts['rejected_motion'] += 1
                return
        vec = robust_vectors(samples[None], self.statistic)[0]
        g = self.prior.apply(vec)
        norm = float(np.linalg.norm(g))
        if not NORM_BAND_G[0] < norm < NORM_BAND_G[1]:
            self.counts['rejected_norm'] += 1
            return
        self.counts['used'] += 1
        if self.horizon_windows:
            self._bins.decay(math.exp(-1.0 / self.horizon_windows))
        index = direction_bin_one(g[0], g[1], g[2], self._bins.bins_per_face)
        self._dirty |= self._bins.add(index, vec)
        self._recent[self._recent_pos] = vec
        self._recent_pos = (self._recent_pos + 1) % self.recent_windows
        self._recent_n = min(self._recent_n + 1, self.recent_windows)
        self._since_fit += 1
        self._due = self._due or self._dirty or self._since_fit >= self._refit_interval()

    def _refit_interval(self):
        return min(self.max_refit_every, max(self.refit_every, self.counts['used'] // 8))

    def _refit_if_due(self):
        if self._due:
            self.refit()

    def refit(self):
        """Refit now from the bins; keep the result only if it is accepted."""
        self._since_fit = 0
        self._dirty = False
        self._due = False
        start = None
        if self._current is not None:
            start = np.concatenate([self._current.offset, self._current.sensitivity])
        self.counts['fits'] += 1
        try:
            cal = fit_bins(self._bins, self.prior, None, self.offset_std_g, self.gain_std,
                           self.min_information, self.prior_source, start, self.partial)
        except InsufficientDataError as exc:
            self.counts['fits_refused'] += 1
            self._last = {'accepted': False, 'reason': str(exc)}
            self._current = None
            return
        self._last = cal.info
        if cal.info.get('accepted'):
            self._current = cal
            return
        self.counts['fits_refused'] += 1
        # keep the map in force while it is still no worse than the prior on what is known
        if (self._current is not None
                and bins_error(self._bins, self._current) > cal.info['error_before_g']):
            self._current = None

    def _recent_vectors(self):
        return self._recent[:self._recent_n]

    # -- reading ----------------------------------------------------------------------------
    def calibration(self):
        """Return the current accepted map, or None (not enough data, or fit refused)."""
        self._refit_if_due()
        return self._current

    def quality(self):
        """Return the live quality figure (JSON-ready dict).

        Keys: ``error_before_g`` (the prior) and ``error_after_g`` (the current map, or the
        prior's when there is none) over the recent still windows; ``identified`` per axis
        (``offset+gain``, ``offset`` or ``prior``); ``recent_windows``, ``bins``,
        ``bin_capacity``, the window counters and ``accepted``.
        """
        self._refit_if_due()
        recent = self._recent_vectors()
        before = calibration_error(recent, self.prior)
        cal = self._current
        after = calibration_error(recent, cal) if cal is not None else before
        axes = (cal.info['axes'] if cal is not None else
                {name: 'prior' for name in _AXIS_NAMES})
        out = {'error_before_g': before, 'error_after_g': after, 'identified': dict(axes),
               'recent_windows': int(recent.shape[0]), 'bins': int(self._bins.occupied.size),
               'bin_capacity': int(self._bins.capacity), 'prior_source': self.prior_source,
               'accepted': cal is not None}
        out.update(self.counts)
        if self._last is not None and not out['accepted'] and 'reason' in self._last:
            out['reason'] = self._last['reason']
        return out

    # -- state --------------------------------------------------------------------------------
    def get_state(self):
        """Return everything learned as a JSON-ready dict."""
        return {'version': _STATE_VERSION, 'kind': 'gravity',
                'prior': self.prior.to_dict(), 'bins': self._bins.to_dict(),
                'recent': self._recent_vectors().tolist(),
                'counts': dict(self.counts), 'since_fit': int(self._since_fit),
                'due': bool(self._due),
                'current': None if self._current is None else self._current.to_dict()}

    def set_state(self, state):
        """Restore a state from :meth:`get_state`; raises StateError when it is bad."""
        try:
            if state.get('kind') != 'gravity' or state.get('version') != _STATE_VERSION:
                raise ValueError('not a gravity learner state of version '
                                 f'{_STATE_VERSION}')
            bins = BinSet.from_dict(state['bins'])
            if bins.bins_per_face != self._bins.bins_per_face:
                raise ValueError('bins_per_face differs from this learner')
            recent = np.asarray(state['recent'], dtype=float).reshape(-1, 3)
            if not np.all(np.isfinite(recent)):
                raise ValueError('recent vectors must be finite')
            current = state.get('current')
            current = None if current is None else CalibrationMap.from_dict(current)
            counts = {k: int(v) for k, v in dict(state['counts']).items()}
            since_fit = int(state.get('since_fit', 0))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise StateError(f'bad gravity learner state: {exc}') from None
        self._bins = bins
        self._reset_counters()
        recent = recent[-self.recent_windows:]
        self._recent[:recent.shape[0]] = recent
        self._recent_n = recent.shape[0]
        self._recent_pos = recent.shape[0] % self.recent_windows
        self.counts.update(counts)
        self._since_fit = max(0, since_fit)
        self._due = bool(state.get('due', False))
        self._current = current
