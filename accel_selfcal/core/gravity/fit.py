"""The batch fit of the bins: MAP by damped Gauss-Newton, Laplace's posterior, the profile.

(docs/algorithm.md section 8, "Batch: MAP and posterior".)
"""
import numpy as np

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.gravity.model import _AXIS_NAMES, _full, _residuals, bin_noise_var
from accel_selfcal.core.gravity.posterior import (_as_prior, bins_error, calibration_error,
                                                  posterior_info)

#: The bins' reduced chi-square scales the noise model (up only) with more bins than this:
#: from 3 bins on its degrees of freedom ``B - 6B/(B+6)`` are at least one. (It was 6;
#: a drifting sensor on a table fills 3-5 bins, and there the unscaled floor was
#: overconfident: coverage 0.90 from the nominal prior, 0.91 with the scale.)
CHI2_MIN_BINS = 2
#: Huber constant of the robust weights on bin residuals, in their standard deviations.
HUBER_SIGMAS = 3.0
#: The data contradict the model when the still windows' rms distance from the fitted
#: sphere (g) exceeds this: no per-axis map makes them gravity.
CONTRADICTION_RMS_G = 0.05
#: ... or when the fit lies this many prior standard deviations from the prior.
CONTRADICTION_SIGMAS = 6.0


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
