"""Gravity-sphere calibration: a posterior estimator over every offset and gain.

The still ("passive") windows of the paper's activity detector each give one robust vector
in raw units. On the 1 g sphere their calibrated norm must be 1. Every offset and every
sensitivity (6 values) is estimated from that, under a Gaussian prior whose width comes from
where the prior came from (:mod:`accel_selfcal.core.priors`: datasheet, factory ``K``,
saved calibration). Nothing is pinned: what the data does not determine stays near the
prior, and the posterior standard deviation of each parameter says how much was learned.

- Batch (:func:`calibrate_gravity`, :func:`fit_bins`): windows are summed into a bounded
  set of direction bins; the maximum a posteriori estimate by damped Gauss-Newton with
  Huber weights; the posterior covariance by Laplace's approximation (inverse Hessian),
  with a noise model per bin (window noise over the count plus a model-error floor,
  inflated by the reduced chi-square when the residuals say the floor is too small). The
  still windows' norm band is judged under the prior's mean, then again under the fit.
- Streaming (:class:`GravityLearner`): the same bins, each forgetting with a time
  constant set by the drift spec, refitted by the batch MAP now and then; an extended
  Kalman filter over the 6 values (one still window's norm per update, random-walk
  process noise) tracks between refits and is reset to each refit's posterior.

Refusal is only for data that contradicts the model (still windows that lie on no
ellipsoid the prior allows), never for data that is merely thin. See docs/gravity.md
and docs/algorithm.md section 8 for the math and the measured results.

References
----------
van Hees V. T. et al. (2014), Autocalibration of accelerometer data for free-living
physical activity assessment using local gravity and temperature. J. Appl. Physiol. 117.
Gietzelt M. et al. (2008), Automatic self-calibration of body worn triaxial-accelerometers
for application in healthcare. Pervasive Health.
"""
import math

import numpy as np

from accel_selfcal.core import kernels
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError, StateError
from accel_selfcal.core.priors import Prior, prior_for
# The still-window front end lives in core/windows.py; re-exported here for callers.
from accel_selfcal.core.windows import (NORM_BAND_G, midmean,  # noqa: F401
                                        passive_windows, robust_vectors, still_vectors)

#: Noise of one still window's norm, g (8-bit quantisation and sensor noise after the
#: robust mean of a window, measured on the simulator's still windows: about 3 mg).
WINDOW_NOISE_G = 0.004
#: Model error of one direction, g: what a per-axis map cannot fit (cross-axis terms,
#: temperature within the session). Windows in the same direction share it, so a bin's
#: information saturates at 1 / MODEL_NOISE_G**2 (chosen for calibrated coverage,
#: bench/bench_gravity.py).
MODEL_NOISE_G = 0.008
#: Prior std of each symmetric cross-axis term: the MMA7260Q datasheet's cross-axis
#: sensitivity of +-5 % as 2 sigma for each of E_ab, E_ba, halved in variance by the
#: symmetrisation (a nuisance: estimated, marginalised, not applied).
CROSS_AXIS_STD = 0.025 / math.sqrt(2.0)
#: The bins' reduced chi-square scales the noise model (up only) with more bins than this:
#: from 3 bins on its degrees of freedom ``B - 6B/(B+6)`` are at least one. (It was 6;
#: a drifting sensor on a table fills 3-5 bins, and there the unscaled floor was
#: overconfident: coverage 0.90 from the nominal prior, 0.91 with the scale.)
CHI2_MIN_BINS = 2
#: Huber constant of the robust weights on bin residuals, in their standard deviations.
HUBER_SIGMAS = 3.0
#: A window further than this from its bin's mean (g) is down-weighted (Huber).
BIN_OUTLIER_G = 0.05
#: The data contradict the model when the still windows' rms distance from the fitted
#: sphere (g) exceeds this: no per-axis map makes them gravity.
CONTRADICTION_RMS_G = 0.05
#: ... or when the fit lies this many prior standard deviations from the prior.
CONTRADICTION_SIGMAS = 6.0
#: Random-walk process noise of the streaming filter: std of the offset (g) and of the
#: relative gain after one hour. From the MMA7260Q's typical temperature coefficients
#: (2 mg/degC, 0.03 %/degC) and a body-worn sensor's few degC per hour, times 2 for the
#: sunny-day drift the paper shows (figure VI).
DRIFT_OFFSET_G = 0.02
DRIFT_GAIN = 0.003
#: An innovation larger than this many of its standard deviations (and 0.1 g) is an
#: outlier: down-weighted (Huber on the normalised innovation).
INNOVATION_GATE = 3.0

_STATE_VERSION = 3
_AXIS_NAMES = ('x', 'y', 'z')


# -- direction bins ------------------------------------------------------------------------
def direction_bin(g, bins_per_face):
    """Return the cube-map bin index (0 .. 6 n^2 - 1) of each vector of ``g`` (N, 3)."""
    g = np.atleast_2d(np.asarray(g, dtype=float))
    n = int(bins_per_face)
    nk = kernels.compiled(g.shape[0]) if g.ndim == 2 and g.shape[1] == 3 else None
    if nk is not None and np.isfinite(g).all():  # the same indices, compiled (kernels.py)
        out = np.empty(g.shape[0], dtype=np.int64)
        nk.direction_bins(g, n, out)
        return out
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
        nk = kernels.compiled(indices.size)
        if (nk is not None and vectors.shape == (indices.size, 3)
                and 0 <= indices.min() and indices.max() < size
                and np.isfinite(vectors).all()):
            # the same sums, in the same order, in one compiled pass (core/kernels.py)
            self.weight, self.count, self.mean, self.m2 = nk.bin_sums(
                indices, vectors, size, self.outlier_scale)
            return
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
def _full(prior):
    """Return the prior mean and std of all 9 parameters (6 of the map, 3 cross-axis)."""
    return (np.concatenate([prior.theta, np.zeros(3)]),
            np.concatenate([prior.std, np.full(3, CROSS_AXIS_STD)]))


def _residuals(theta, mean, cov, with_jacobian=True):
    """Return sphere residuals (g) of the bins and their Jacobian (B, 9).

    ``theta`` = offsets, sensitivities (raw units) and the symmetric cross-axis terms
    ``(S_xy, S_xz, S_yz)``: the norm of ``(I + E)^-1 x`` is ``|x| - x^T S x / |x|`` to
    first order in ``E``, with ``S = (E + E^T) / 2`` (the antisymmetric part is a
    rotation, invisible in norms). ``with_jacobian=False`` returns ``(residuals, None)``
    (a line search's trial costs need no Jacobian).
    """
    offset, sens = theta[:3], theta[3:6]
    full = len(theta) >= 9   # 6 values: no cross-axis
    x = (mean - offset) / sens
    norm = np.sqrt(np.einsum('bi,bi->b', x, x))
    norm = np.maximum(norm, 1e-9)
    u = x / norm[:, None]
    # second-order correction for the spread of directions inside a bin: the mean of
    # norm(x) over the bin is norm(mean x) + tr(P C P) / (2 norm), P = I - u u^T, with
    # C the bin's covariance in calibrated units (cov / (s s^T)): tr C - u^T C u
    inv = 1.0 / sens
    v = u * inv
    trace = np.diagonal(cov, axis1=1, axis2=2) @ (inv * inv)
    radial = np.einsum('bi,bij,bj->b', v, cov, v)
    pairs = np.stack([x[:, 0] * x[:, 1], x[:, 0] * x[:, 2], x[:, 1] * x[:, 2]], axis=1)
    resid = norm - 1.0 + 0.5 * (trace - radial) / norm
    if full:
        resid -= 2.0 * (pairs @ theta[6:9]) / norm
    if not with_jacobian:
        return resid, None
    jac = np.empty((mean.shape[0], 9 if full else 6))
    jac[:, :3] = -v
    jac[:, 3:6] = -v * x
    if full:
        jac[:, 6:] = -2.0 * pairs / norm[:, None]
    return resid, jac


def bin_noise_var(weight, window_noise_g=None, model_noise_g=None):
    """Return the variance (g^2) of a bin's mean residual: ``s_w^2 / n + s_m^2``.

    The noise defaults are the module's :data:`WINDOW_NOISE_G` and :data:`MODEL_NOISE_G`.
    """
    sw = WINDOW_NOISE_G if window_noise_g is None else window_noise_g
    sm = MODEL_NOISE_G if model_noise_g is None else model_noise_g
    return sw ** 2 / np.maximum(np.asarray(weight, dtype=float), 1e-9) + sm ** 2


def _map_fit(theta0, prior_theta, prior_std, mean, cov, bin_weight, max_iter=40, tol=1e-10):
    """Return ``(theta, data information (6, 6), residuals, noise variance)`` at the MAP."""
    theta = np.asarray(theta0, dtype=float).copy()
    prior_prec = 1.0 / prior_std ** 2
    noise_var = bin_noise_var(bin_weight)
    cut = HUBER_SIGMAS * np.sqrt(noise_var)

    def objective(th):
        r, _ = _residuals(th, mean, cov, with_jacobian=False)
        a = np.abs(r)
        rho = np.where(a <= cut, 0.5 * r * r, cut * (a - 0.5 * cut))
        return float(np.sum(rho / noise_var)
                     + 0.5 * np.sum(prior_prec * (th - prior_theta) ** 2))

    def weights(r):
        a = np.abs(r)
        return np.where(a <= cut, 1.0, cut / np.maximum(a, 1e-300)) / noise_var

    damping = 1e-3
    cost = objective(theta)
    for _ in range(max_iter):
        r, jac = _residuals(theta, mean, cov)
        w = weights(r)
        hess = jac.T @ (jac * w[:, None]) + np.diag(prior_prec)
        grad = jac.T @ (w * r) + prior_prec * (theta - prior_theta)
        improved = False
        for _ in range(12):
            step = np.linalg.solve(hess + damping * np.diag(np.diag(hess)), -grad)
            trial = theta + step
            if np.all(trial[3:6] * prior_theta[3:6] > 0):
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
    w = weights(r)
    info = jac.T @ (jac * w[:, None])
    a = np.abs(r)
    data_cost = float(np.sum(np.where(a <= cut, 0.5 * r * r, cut * (a - 0.5 * cut))
                             / noise_var))
    return theta, info, r, data_cost


#: An axis whose calibrated reading stays within this (g) in every bin is "near
#: horizontal": its offset is profiled (see :func:`_profile`).
HORIZONTAL_G = 0.5
#: The profile grid: points, and its half-width in prior standard deviations.
PROFILE_POINTS = 17
PROFILE_HALF_WIDTH = 4.0


def _horizontal_axis(theta, mean, weight):
    """Return the axis whose reading stays nearest 0 g in every bin, if below HORIZONTAL_G."""
    g = (mean - theta[:3]) / theta[3:6]
    reach = np.max(np.abs(g), axis=0)
    axis = int(np.argmin(reach))
    return axis if reach[axis] < HORIZONTAL_G else None


def _profile(axis, theta, pt, ps, scale, mean, cov, bin_weight):
    """Return ``(mean, covariance, points)`` of the posterior, marginalised over one offset.

    The offset of ``axis`` takes each value of a grid (``PROFILE_POINTS`` over +-
    ``PROFILE_HALF_WIDTH`` prior sd about the prior); the other 8 parameters are fitted
    with it held (warm-started from the neighbour), each point weighted by its Laplace
    evidence ``exp(-cost) sqrt(det(conditional covariance))``. The posterior is the
    mixture of these conditionals: mean ``sum w_k theta_k``, covariance
    ``sum w_k (C_k + (theta_k - mean)(theta_k - mean)^T)``. None if no point fits.
    """
    values = pt[axis] + ps[axis] * np.linspace(-PROFILE_HALF_WIDTH, PROFILE_HALF_WIDTH,
                                               PROFILE_POINTS)
    order = np.argsort(np.abs(values - theta[axis]))
    held_std = ps.copy()
    held_std[axis] = ps[axis] * 1e-6
    fits = {}
    for k in order:
        near = [j for j in fits if abs(j - k) == 1]
        start = fits[near[0]][0].copy() if near else theta.copy()
        start[axis] = values[k]
        centre = pt.copy()
        centre[axis] = values[k]
        th, info, _, data_cost = _map_fit(start, centre, held_std, mean, cov, bin_weight,
                                          max_iter=8, tol=1e-7)
        if not np.all(np.isfinite(th)) or not np.all(th[3:6] * pt[3:6] > 0):
            continue
        post = posterior_covariance(info, held_std, scale)
        _, logdet = np.linalg.slogdet(post / np.outer(held_std, held_std))
        prior_cost = 0.5 * float(np.sum(((th - pt) / ps) ** 2))
        fits[k] = (th, post, -data_cost / scale - prior_cost + 0.5 * logdet)
    if not fits:
        return None
    keys = sorted(fits)
    logw = np.array([fits[k][2] for k in keys])
    w = np.exp(logw - logw.max())
    w /= w.sum()
    thetas = np.array([fits[k][0] for k in keys])
    mu = w @ thetas
    out = np.zeros((pt.size, pt.size))
    for wk, k in zip(w, keys):
        d = fits[k][0] - mu
        out += wk * (fits[k][1] + np.outer(d, d))
    # the grid's own resolution: a point stands for a cell of its width
    out[axis, axis] += (values[1] - values[0]) ** 2 / 12.0
    return mu, 0.5 * (out + out.T), len(keys)


def posterior_covariance(info, prior_std, scale=1.0):
    """Return Laplace's posterior covariance ``inv(info / scale + diag(prior_std)^-2)``."""
    white = info * np.outer(prior_std, prior_std) / scale + np.eye(prior_std.size)
    inv = np.linalg.inv(white)
    inv = 0.5 * (inv + inv.T)
    return inv * np.outer(prior_std, prior_std)


def _as_prior(prior, offset_std_g=None, gain_std=None, prior_source=None):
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
    return float(np.mean(np.abs(kernels.row_norms(cal.apply(vec)) - 1.0)))


def bins_error(bins, cal):
    """Return GGIR's calibration error (g) of the windows summarised in ``bins`` under ``cal``.

    Each bin counts with its weight; its mean ``abs(norm - 1)`` is taken at the bin's mean
    with the second-order correction for the spread of directions inside it.
    """
    idx, weight, mean, cov = bins.summary()
    if idx.size == 0:
        return 0.0
    theta = np.concatenate([cal.offset, cal.sensitivity, np.zeros(3)])
    resid, _ = _residuals(theta, mean, cov, with_jacobian=False)
    return float(np.sum(weight * np.abs(resid)) / np.sum(weight))


def posterior_info(prior, theta, cov, extra=None):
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


def _contradiction(theta, prior, rms):
    """Return why ``theta`` with residual ``rms`` (g) contradicts the model, or None."""
    theta = theta[:6]
    if not np.all(np.isfinite(theta)) or not np.all(theta[3:] * prior.mean.sensitivity > 0):
        return 'the fit diverged (non-finite or sign-flipped sensitivity)'
    if rms > CONTRADICTION_RMS_G:
        return (f'still windows are {1000 * rms:.0f} mg rms off the best sphere (> '
                f'{1000 * CONTRADICTION_RMS_G:.0f} mg): they are not gravity seen through '
                'a per-axis map')
    z = np.abs(theta - prior.theta) / prior.std
    if np.any(z > CONTRADICTION_SIGMAS):
        names = [f'{"offset" if i < 3 else "sensitivity"} {_AXIS_NAMES[i % 3]}'
                 for i in np.flatnonzero(z > CONTRADICTION_SIGMAS)]
        return (f'{", ".join(names)} {float(np.max(z)):.1f} prior sd from the prior '
                f'({prior.source}): the prior is contradicted')
    return None


def _noise_scale(resid, weight):
    """Return the noise model's scale: the bins' reduced chi-square where it exceeds 1.

    Only with more than :data:`CHI2_MIN_BINS` bins; degrees of freedom ``B - 6B/(B+6)``.
    """
    bins = resid.size
    if bins <= CHI2_MIN_BINS:
        return 1.0
    dof = max(bins - 6.0 * bins / (bins + 6.0), 1.0)
    return max(1.0, float(np.sum(resid ** 2 / bin_noise_var(weight)) / dof))


def fit_bins(bins, prior, vectors=None, start=None, offset_std_g=None, gain_std=None,
             prior_source=None):
    """Return the posterior calibration of the bins: MAP estimate and Laplace covariance.

    Parameters
    ----------
    bins : BinSet
    prior : Prior or CalibrationMap
        A map gets its honest spread from its ``method`` (:func:`priors.prior_for`).
    vectors : array_like, shape (K, 3), optional
        Still-window vectors (raw units) to report the GGIR error on; default the bins.
    start : ndarray, shape (6,), optional
        Initial parameters (a previous fit), else the prior's mean.
    offset_std_g, gain_std : array_like, optional
        Replace the prior's spreads (g, relative; 3 values or one).
    prior_source : str, optional
        Recorded as the prior's source.

    Returns
    -------
    CalibrationMap
        ``method='gravity'``; ``identified`` per axis: the offset and gain both learned
        more than half their prior variance; ``info`` from :func:`posterior_info` plus the
        fit's facts (bins, residual, errors before and after, ``accepted``). With no bins
        the prior itself is returned with the prior's spread (nothing learned).

    Raises
    ------
    InsufficientDataError
        When the data contradict the model (the reason says how); thin data never do.
    """
    prior = _as_prior(prior, offset_std_g, gain_std, prior_source)
    idx, weight, mean, cov = bins.summary()
    if idx.size == 0:
        cov0 = np.diag(prior.std ** 2)
        info = posterior_info(prior, prior.theta, cov0, {
            'bins': 0, 'bin_capacity': int(bins.capacity), 'windows_in_bins': 0,
            'accepted': True, 'noise_scale': 1.0})
        return CalibrationMap(prior.mean.offset, prior.mean.sensitivity, method='gravity',
                              identified=(False, False, False), info=info)
    pt, ps = _full(prior)
    theta0 = pt.copy()
    if start is not None:
        start = np.asarray(start, dtype=float).reshape(-1)
        theta0[:start.size] = start
    theta, data_info, resid, data_cost = _map_fit(theta0, pt, ps, mean, cov, weight)
    scale = _noise_scale(resid, weight)
    rms = float(np.sqrt(np.sum(weight * resid ** 2) / np.sum(weight)))
    reason = _contradiction(theta, prior, rms)
    if reason is not None:
        raise InsufficientDataError(f'gravity: {reason}')
    # an axis that stays near horizontal sees its offset only in second order, through
    # (v - offset)^2, and that offset trades with the other axes' gains along a curved
    # valley: there the posterior is far from Gaussian, and it is marginalised on a grid
    # (judged under the fit and, when the fit says no, under the prior's mean: a MAP in
    # the valley's far branch reads the axis away from 0 g, the case most in need of it)
    horizontal = _horizontal_axis(theta, mean, weight)
    if horizontal is None:
        horizontal = _horizontal_axis(pt, mean, weight)
    modes = 1
    if horizontal is not None:
        grid = _profile(horizontal, theta, pt, ps, scale, mean, cov, weight)
        if grid is not None:
            theta, post, modes = grid
        else:
            post = posterior_covariance(data_info, ps, scale)
    else:
        post = posterior_covariance(data_info, ps, scale)
    cross, cross_sd = theta[6:9], np.sqrt(np.clip(np.diag(post)[6:9], 0.0, None))
    theta, post = theta[:6], post[:6, :6]
    cal = CalibrationMap(theta[:3], theta[3:])
    before = bins_error(bins, prior.mean) if vectors is None else \
        calibration_error(vectors, prior.mean)
    after = bins_error(bins, cal) if vectors is None else calibration_error(vectors, cal)
    info = posterior_info(prior, theta, post, {
        'bins': int(idx.size), 'bin_capacity': int(bins.capacity),
        'windows_in_bins': int(bins.count[idx].sum()), 'rms_residual_g': rms,
        'noise_scale': scale, 'profiled_axis': None if horizontal is None else
        _AXIS_NAMES[horizontal], 'profile_points': modes,
        'error_before_g': before, 'error_after_g': after, 'accepted': True,
        'cross_axis_xy_xz_yz': cross.tolist(), 'cross_axis_sd': cross_sd.tolist()})
    learned = np.asarray(info['learned'])
    identified = tuple(bool(learned[i] > 0.5 and learned[i + 3] > 0.5) for i in range(3))
    return CalibrationMap(theta[:3], theta[3:], method='gravity', identified=identified,
                          info=info)


# -- batch -------------------------------------------------------------------------------------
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


# -- streaming ---------------------------------------------------------------------------------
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


class _FadingBins:
    """Direction bins whose means forget with a time constant, and when each was last seen.

    Bin ``k`` holds the exponentially weighted mean and scatter of its raw vectors (a
    window taken at ``t_i`` weighs ``exp(-(t - t_i) / tau)``; ``tau`` infinite: plain
    sums, the batch fit's bins), its weight as of its last visit ``t_k`` and ``t_k``
    itself. A bin's weight is brought to the present only when it is visited again, so an
    update touches one bin. For a fit, the bin's noise gains the random walk since its
    last visit (:meth:`for_fit`); a bin is never dropped. Times in seconds.
    """

    def __init__(self, bins_per_face, outlier_scale, tau_s):
        self.bins = BinSet(bins_per_face, outlier_scale)
        self.tau_s = float(tau_s)
        self.last = np.zeros(self.bins.capacity)

    def add(self, index, vec, t):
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

    def weight_now(self, index, t):
        """Return bin ``index``'s weight brought to time ``t`` (0 for an empty bin)."""
        w = float(self.bins.weight[index])
        if w <= 0 or math.isinf(self.tau_s):
            return w
        return w * math.exp(-max(t - float(self.last[index]), 0.0) / self.tau_s)

    def for_fit(self, t, q_g2_per_s):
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

    def to_dict(self):
        """Return the bins and their last-visit times as a JSON-ready dict."""
        out = self.bins.to_dict()
        out['last'] = self.last[self.bins.occupied].tolist()
        return out

    def load(self, data):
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
    """

    def __init__(self, prior, statistic='midmean', bins_per_face=6, offset_std_g=None,
                 gain_std=None, max_deviation_g=0.06, drift_offset_g=DRIFT_OFFSET_G,
                 drift_gain=DRIFT_GAIN, rate_hz=20.0, recent_windows=256,
                 prior_source=None, memory_s=None):
        self.prior = _as_prior(prior, offset_std_g, gain_std, prior_source)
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

    def _reset(self):
        self._theta = self.prior.theta.copy()
        self._cov = np.diag(self.prior.std ** 2)
        self._bins = _FadingBins(self.bins_per_face, BIN_OUTLIER_G * self._scale,
                                 self.memory_s)
        self._first_t = None
        self._last_t = None
        self._next_refit = FIRST_REFIT_WINDOWS
        self._next_full = FIRST_REFIT_WINDOWS
        self._last_refit = 0
        self._refit_wanted = False
        self._last_full = 0
        self._full_wanted = False
        self._cross = np.zeros(3)
        self._held = None
        self._held_var, self._held_t = 0.0, 0.0
        self._dev_sum = 0.0
        self._map_theta = self._theta.copy()
        self._map_theta_list = self._map_theta.tolist()
        self._recent = np.zeros((self.recent_windows, 3))
        self._recent_n = 0
        self._recent_pos = 0
        self._map = None
        self._reason = None
        self.counts = {'windows': 0, 'passive': 0, 'used': 0, 'rejected_motion': 0,
                       'rejected_norm': 0, 'rejected_bad': 0, 'outliers': 0, 'refits': 0,
                       'quick_refits': 0, 'refits_refused': 0}

    @classmethod
    def from_config(cls, config, prior):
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
                   rate_hz=float(get('rate_hz', 20.0)))

    # -- learning ------------------------------------------------------------------------------
    def on_window(self, window):
        """Learn from one closed window of the detector (active windows are only counted)."""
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
        self.counts['used'] += 1
        used = self.counts['used']
        t = (int(getattr(window, 'start', 0)) + 0.5 * samples.shape[0]) / self.rate_hz
        if self._first_t is None:
            self._first_t = t
        if self._last_t is not None and self._q_on and t > self._last_t:
            self._cov[self._diag] += self._q * (t - self._last_t)
        self._last_t = t
        index = direction_bin_one(g0, g1, g2, self.bins_per_face)
        # the window's share of its direction's information, from the windows ever seen
        # there (a bin's model error is shared by all its windows, however old)
        if self._bins.bins.weight[index] <= 0:
            self._full_wanted = True   # a new direction: the posterior's shape may change
        z = self._update(vec, self._measurement_var(self._bins.weight_now(index, t)))
        self._bins.add(index, vec, t)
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
    def _measurement_var(count):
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

    def _update(self, vec, var):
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
        held = self._held
        if held is not None:
            # a profiled offset is a consider state (Schmidt): its uncertainty enters the
            # others' gains, but it is moved only by full refits (its posterior is not
            # Gaussian; a linear update along its second-order measurement misleads)
            keep = p[held]
            p[held] = 0.0
        new = [a + b * k for a, b in zip(self._theta_list, p)]
        if not all(math.isfinite(v) for v in new) or not (
                new[3] * s0 > 0 and new[4] * s1 > 0 and new[5] * s2 > 0):
            self.counts['outliers'] += 1
            return z
        self._theta_list = new
        self._theta[:] = new
        ph *= 1.0 / math.sqrt(s)
        cov -= np.multiply.outer(ph, ph)
        if held is not None:
            cov[held, held] += keep * keep / s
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

    def _prior_now(self, t):
        """Return the prior widened by the random walk since the first used window."""
        if not self._q_on or self._first_t is None or t <= self._first_t:
            return self.prior
        hours = (t - self._first_t) / 3600.0
        off = np.sqrt(self.prior.offset_std_g ** 2 + self.drift_offset_g ** 2 * hours)
        gain = np.sqrt(self.prior.gain_std ** 2 + self.drift_gain ** 2 * hours)
        return Prior(self.prior.mean, off, gain, self.prior.source)

    def _schedule(self, full):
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

    def refit(self):
        """Re-estimate from the bins with the batch fit; reset the filter to its posterior.

        Data that contradict the model leave the filter as it is (counted in
        ``refits_refused``, the reason in :meth:`quality`).
        """
        self._schedule(True)
        if self._last_t is None:
            return
        t = self._last_t
        self.counts['refits'] += 1
        bins = self._bins.for_fit(t, self._q_res)
        try:
            cal = fit_bins(bins, self._prior_now(t), start=self._theta)
        except InsufficientDataError as exc:
            self.counts['refits_refused'] += 1
            self._reason = str(exc)
            return
        self._reason = None
        theta = np.concatenate([cal.offset, cal.sensitivity])
        cov = np.asarray(cal.info['covariance'], dtype=float)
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
        self._map = None

    def _quick_refit(self):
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
        theta, info, resid, _ = _map_fit(start, pt, ps, mean, cov, weight,
                                         max_iter=QUICK_REFIT_ITERATIONS, tol=1e-7)
        if not (np.all(np.isfinite(theta)) and np.all(theta[3:6] * self._prior_sens > 0)):
            self.counts['refits_refused'] += 1
            return
        # Laplace's covariance at the (conditional) MAP, with the noise scale of fit_bins;
        # a held (profiled) offset keeps at least its last full posterior's variance, plus
        # the random walk since, its correlations unchanged
        post = posterior_covariance(info, ps_free, _noise_scale(resid, weight))[:6, :6]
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
    def noise_g(self):
        """Return the per-axis sample noise (g rms) seen in the used still windows.

        From the windows' mean absolute deviation (the detector's ``m_i``, input units),
        times sqrt(pi / 2) for Gaussian noise; one count's quantisation before any window.
        """
        sens = np.abs(self._theta[3:])
        used = self.counts['used']
        if used == 0 or self._dev_sum <= 0:
            return (np.sqrt(1.0 / 12.0) / sens).tolist()
        return (math.sqrt(math.pi / 2.0) * self._dev_sum / used / sens).tolist()

    def calibration(self):
        """Return the current posterior map, or None before the first used still window.

        (Before any still window the posterior is the prior itself, which the pipeline
        applies as it is.)
        """
        if self.counts['used'] == 0:
            return None
        return self._posterior_map()

    @property
    def _theta(self):
        return self._theta_arr

    @_theta.setter
    def _theta(self, value):
        self._theta_arr = np.array(value, dtype=float).reshape(6)
        self._theta_list = self._theta_arr.tolist()

    def _posterior_map(self):
        if self._map is None:
            self._snapshot = (self._theta.copy(), self._cov.copy(), self.noise_g())
            self._map = self._build(*self._snapshot)
            self._map_theta = self._snapshot[0]
            self._map_theta_list = self._map_theta.tolist()
        return self._map

    def _build(self, theta, cov, noise):
        info = posterior_info(self.prior, theta, cov, {'noise_g': list(noise),
                                                       'accepted': True})
        learned = np.asarray(info['learned'])
        identified = tuple(bool(learned[i] > 0.5 and learned[i + 3] > 0.5) for i in range(3))
        return CalibrationMap(theta[:3], theta[3:], method='gravity', identified=identified,
                              info=info)

    def _recent_vectors(self):
        return self._recent[:self._recent_n]

    def quality(self):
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
    def get_state(self):
        """Return everything learned as a JSON-ready dict."""
        return {'version': _STATE_VERSION, 'kind': 'gravity',
                'prior': self.prior.to_dict(), 'theta': self._theta.tolist(),
                'covariance': self._cov.tolist(), 'bins': self._bins.to_dict(),
                'first_t': self._first_t, 'last_t': self._last_t,
                'schedule': [self._next_refit, self._next_full, self._last_refit,
                             bool(self._refit_wanted), self._last_full,
                             bool(self._full_wanted)],
                'cross': self._cross.tolist(), 'held': self._held,
                'held_var': [self._held_var, self._held_t],
                'reason': self._reason, 'deviation_sum': self._dev_sum,
                'recent': self._recent_vectors().tolist(), 'counts': dict(self.counts),
                'map': None if self._map is None or self.counts['used'] == 0 else {
                    'theta': self._snapshot[0].tolist(), 'covariance':
                    self._snapshot[1].tolist(), 'noise_g': list(self._snapshot[2])}}

    def set_state(self, state):
        """Restore a state from :meth:`get_state`; raises StateError when it is bad."""
        try:
            if state.get('kind') != 'gravity' or state.get('version') != _STATE_VERSION:
                raise ValueError('not a gravity learner state of version '
                                 f'{_STATE_VERSION}')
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
        self._next_refit, self._next_full = next_refit, next_full
        self._last_refit, self._refit_wanted = last_refit, wanted
        self._last_full, self._full_wanted = last_full, full_wanted
        self._cross, self._held = cross, held
        self._held_var, self._held_t = held_var, held_t
        self._reason = reason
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
