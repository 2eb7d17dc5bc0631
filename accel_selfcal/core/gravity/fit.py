"""The batch fit of the bins: MAP by damped Gauss-Newton, Laplace's posterior, the profile.

(docs/algorithm.md section 8, "Batch: MAP and posterior".)
"""
from typing import Any, Optional, Union

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, FloatArray
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.gravity.bins import BinSet
from accel_selfcal.core.gravity.model import (BAND_NOISE_G, MODEL_NOISE_G, _AXIS_NAMES, _full,
                                              _residuals, bin_noise_var)
from accel_selfcal.core.gravity.choice import (MODELS, candidates, choose, log_evidence,
                                               reported, savage_dickey)
from accel_selfcal.core.gravity.model import CROSS
from accel_selfcal.core.gravity.posterior import (_as_prior, bins_error, calibration_error,
                                                  posterior_info)
from accel_selfcal.core.gravity.temperature import temperature_info
from accel_selfcal.core.priors import Prior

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


def _grouped_terms(r, jac, d, group, groups):
    """Return ``(q, grad, info)`` of residuals sharing the model error within a group.

    Bin ``i`` of direction group ``g`` has its own variance ``d_i`` and shares
    ``MODEL_NOISE_G**2`` (``s2``) with the group's other bins (the temperature bands of one
    direction: what a per-axis map cannot fit there is the same at every temperature).
    The group's covariance ``D + s2 1 1^T`` inverts by Sherman-Morrison:
    ``r^T C^-1 r = sum r_i^2 / d_i - k_g (sum r_i / d_i)^2``, ``k_g = s2 / (1 + s2 sum 1/d_i)``.
    ``jac`` None: ``q`` only.
    """
    s2 = MODEL_NOISE_G ** 2
    inv_d = 1.0 / d
    kappa = s2 / (1.0 + s2 * np.bincount(group, weights=inv_d, minlength=groups))
    rd = np.bincount(group, weights=r * inv_d, minlength=groups)
    q = float(np.sum(r * r * inv_d) - np.sum(kappa * rd * rd))
    if jac is None:
        return q, None, None
    jd = jac * inv_d[:, None]
    agg = np.zeros((groups, jac.shape[1]))
    np.add.at(agg, group, jd)
    grad = jac.T @ (r * inv_d) - agg.T @ (kappa * rd)
    info = jd.T @ jac - (agg * kappa[:, None]).T @ agg
    return q, grad, info


def _map_fit(theta0, prior_theta, prior_std, mean, cov, bin_weight, max_iter=40, tol=1e-10,
             free=None, dt=None, group=None):
    """Return ``(theta, data information, residuals, data cost)`` at the MAP.

    ``free``: the indices fitted (default all; the others stay at ``theta0``). ``dt``: each
    bin's temperature less the reference (a 15-value ``theta``); ``group``: each bin's
    direction group (0..G-1) when a direction is split into temperature bands, whose bins
    then share the model error (:func:`_grouped_terms`). The information is over every
    parameter of ``theta`` (the caller takes the block it needs).
    """
    theta = np.asarray(theta0, dtype=float).copy()
    n = theta.size
    free = np.arange(n) if free is None else np.asarray(free, dtype=np.int64)
    prior_prec = 1.0 / prior_std ** 2
    noise_var = bin_noise_var(bin_weight)
    cut = HUBER_SIGMAS * np.sqrt(noise_var)
    groups = 0 if group is None else int(np.max(group)) + 1
    sm2 = MODEL_NOISE_G ** 2

    def prior_cost(th):
        return 0.5 * np.sum(prior_prec * (th - prior_theta) ** 2)

    def own_var(r):
        # grouped bins: Gaussian (no Huber weights: a direction's common misfit is the
        # shared model error's, and reweighting the bins' own parts made the fit wander
        # from a far start); each bin's windows were already robustly averaged; plus the
        # band's own quantisation staircase (BAND_NOISE_G)
        return np.maximum(noise_var - sm2, 1e-12) + BAND_NOISE_G ** 2

    def cost_of(th, r, d=None):
        if group is not None:
            return float(0.5 * _grouped_terms(r, None, d, group, groups)[0] + prior_cost(th))
        a = np.abs(r)
        rho = np.where(a <= cut, 0.5 * r * r, cut * (a - 0.5 * cut))
        return float(np.sum(rho / noise_var) + prior_cost(th))

    def weights(r):
        a = np.abs(r)
        return np.where(a <= cut, 1.0, cut / np.maximum(a, 1e-300)) / noise_var

    damping = 1e-3
    prior_diag = np.diag(prior_prec)
    # the residuals and Jacobian of the point in hand: a trial is evaluated with its
    # Jacobian, which the next step (or the information at the end) then reuses
    r, jac = _residuals(theta, mean, cov, dt=dt)
    d = None if group is None else own_var(r)
    cost = cost_of(theta, r, d)
    sub = np.ix_(free, free)
    for _ in range(max_iter):
        if group is None:
            w = weights(r)
            hess = jac.T @ (jac * w[:, None]) + prior_diag
            grad = jac.T @ (w * r) + prior_prec * (theta - prior_theta)
        else:
            _, grad, hess = _grouped_terms(r, jac, d, group, groups)
            hess = hess + prior_diag
            grad = grad + prior_prec * (theta - prior_theta)
        hess, grad = hess[sub], grad[free]
        # at the optimum already (a warm start): the Gauss-Newton step's predicted gain is
        # below the tolerance, and a line search would only try twelve dampings in vain
        full_step = np.linalg.solve(hess, -grad)
        if -(grad @ full_step + 0.5 * full_step @ hess @ full_step) <= tol * max(cost, 1.0):
            break
        improved = False
        for _ in range(12):
            step = np.linalg.solve(hess + damping * np.diag(np.diag(hess)), -grad)
            trial = theta.copy()
            trial[free] += step
            if np.all(trial[3:6] * prior_theta[3:6] > 0):
                trial_r, trial_jac = _residuals(trial, mean, cov, dt=dt)
                trial_cost = cost_of(trial, trial_r, d)
                if trial_cost <= cost:
                    improved = True
                    break
            damping *= 10.0
        if not improved:
            break
        converged = cost - trial_cost <= tol * max(cost, 1.0)
        theta, cost, r, jac = trial, trial_cost, trial_r, trial_jac
        damping = max(damping / 10.0, 1e-9)
        if converged:
            break
    if group is not None:
        q, _, info = _grouped_terms(r, jac, own_var(r), group, groups)
        return theta, info, r, 0.5 * q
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
#: A side of the grid is left once a point there weighs less than exp(-this) of the best
#: so far (the points are visited from the MAP outward and the weight falls off
#: monotonically beyond; each point skipped weighed less than 1e-9 of the mixture).
PROFILE_CUTOFF = 20.0
#: Relative cost change at which a profile point's fit stops (its weight is then right to
#: about 1e-3 of a nat at the costs seen: a few to a few hundred).
PROFILE_TOL = 1e-5


def _horizontal_axis(theta, mean, weight):
    """Return the axis whose reading stays nearest 0 g in every bin, if below HORIZONTAL_G."""
    g = (mean - theta[:3]) / theta[3:6]
    reach = np.max(np.abs(g), axis=0)
    axis = int(np.argmin(reach))
    return axis if reach[axis] < HORIZONTAL_G else None


def _profile(axis, theta, pt, ps, scale, mean, cov, bin_weight, free=None, rep=None, dt=None,
             group=None):
    """Return ``(mean, covariance, points)`` of the posterior, marginalised over one offset.

    The offset of ``axis`` takes each value of a grid (``PROFILE_POINTS`` over +-
    ``PROFILE_HALF_WIDTH`` prior sd about the prior); the model's other free parameters
    (``free``, default all) are fitted with it held (warm-started from the neighbour), each
    point weighted by its Laplace evidence ``exp(-cost) sqrt(det(conditional
    covariance))`` over the reported parameters ``rep`` (default ``free``). The posterior
    is the mixture of these conditionals: mean ``sum w_k theta_k``, covariance ``sum w_k
    (C_k + (theta_k - mean)(theta_k - mean)^T)`` (over ``rep``, in its order). None if no
    point fits.
    """
    n = pt.size
    free = np.arange(n) if free is None else np.asarray(free, dtype=np.int64)
    rep = free if rep is None else np.asarray(rep, dtype=np.int64)
    sub = np.ix_(rep, rep)
    at = int(np.flatnonzero(rep == axis)[0])
    values = pt[axis] + ps[axis] * np.linspace(-PROFILE_HALF_WIDTH, PROFILE_HALF_WIDTH,
                                               PROFILE_POINTS)
    order = np.argsort(np.abs(values - theta[axis]))
    held_std = ps.copy()
    held_std[axis] = ps[axis] * 1e-6
    fits: dict[int, tuple[FloatArray, FloatArray, float]] = {}
    centre_k = int(order[0])
    done = set()   # the sides of the grid whose weight has fallen off
    best = -np.inf
    for k in order:
        side = int(np.sign(k - centre_k))
        if side in done:
            continue
        near = [j for j in fits if abs(j - k) == 1]
        start = fits[near[0]][0].copy() if near else theta.copy()
        start[axis] = values[k]
        centre = pt.copy()
        centre[axis] = values[k]
        th, info, _, data_cost = _map_fit(start, centre, held_std, mean, cov, bin_weight,
                                          max_iter=8, tol=PROFILE_TOL, free=free, dt=dt,
                                          group=group)
        if not np.all(np.isfinite(th)) or not np.all(th[3:6] * pt[3:6] > 0):
            continue
        post = consider_covariance(info[sub], held_std[rep], scale, _member(rep, free))
        _, logdet = np.linalg.slogdet(post / np.outer(held_std[rep], held_std[rep]))
        prior_cost = 0.5 * float(np.sum(((th[rep] - pt[rep]) / ps[rep]) ** 2))
        logw = -data_cost / scale - prior_cost + 0.5 * logdet
        fits[k] = (th, post, logw)
        best = max(best, logw)
        if side and logw < best - PROFILE_CUTOFF:
            done.add(side)   # further out on this side weighs less than e^-CUTOFF
    if not fits:
        return None
    keys = sorted(fits)
    logw = np.array([fits[k][2] for k in keys])
    w = np.exp(logw - logw.max())
    w /= w.sum()
    thetas = np.array([fits[k][0] for k in keys])
    mu = w @ thetas
    out = np.zeros((rep.size, rep.size))
    for wk, k in zip(w, keys):
        d = fits[k][0][rep] - mu[rep]
        out += wk * (fits[k][1] + np.outer(d, d))
    # the grid's own resolution: a point stands for a cell of its width
    out[at, at] += (values[1] - values[0]) ** 2 / 12.0
    return mu, 0.5 * (out + out.T), len(keys)


def posterior_covariance(info: FloatArray, prior_std: FloatArray,
                         scale: float = 1.0) -> FloatArray:
    """Return Laplace's posterior covariance ``inv(info / scale + diag(prior_std)^-2)``."""
    white = info * np.outer(prior_std, prior_std) / scale + np.eye(prior_std.size)
    inv = np.linalg.inv(white)
    inv = 0.5 * (inv + inv.T)
    return inv * np.outer(prior_std, prior_std)


#: Gauss-Newton steps of a chosen nested model's fit, from R's conditional posterior mean
#: (the nested MAP of a linear Gaussian model): its information and residuals at the
#: polished point are what the posterior needs; more steps moved the values by < 1e-6.
NESTED_ITERATIONS = 3


def _member(rep, free):
    """Return which of ``rep`` are in ``free`` (a mask; ``np.isin`` costs a millisecond)."""
    keep = set(int(k) for k in free)
    return np.array([int(k) in keep for k in rep], dtype=bool)


def consider_covariance(info: FloatArray, prior_std: FloatArray, scale: float,
                        fitted: ArrayLike) -> FloatArray:
    """Return the posterior covariance when only ``fitted`` (a mask) of the values were fitted.

    The others (a gain outside the chosen model) stay at their prior's mean and keep its
    variance ``P_c``; they enter the fitted values' covariance as consider parameters
    (Schmidt): ``S_ff = A^-1 + A^-1 B P_c B^T A^-1``, ``S_fc = -A^-1 B P_c``, with ``A``
    the fitted block of ``info / scale + diag(prior_std)^-2`` and ``B`` its cross block.
    All fitted: :func:`posterior_covariance`.
    """
    fitted = np.asarray(fitted, dtype=bool)
    if fitted.all():
        return posterior_covariance(info, prior_std, scale)
    f, c = np.flatnonzero(fitted), np.flatnonzero(~fitted)
    s_ff = posterior_covariance(info[np.ix_(f, f)], prior_std[f], scale)
    p_c = np.diag(prior_std[c] ** 2)
    gain = s_ff @ (info[np.ix_(f, c)] / scale)      # A^-1 B
    out = np.zeros(info.shape)
    out[np.ix_(f, f)] = s_ff + gain @ p_c @ gain.T
    out[np.ix_(f, c)] = -gain @ p_c
    out[np.ix_(c, f)] = out[np.ix_(f, c)].T
    out[np.ix_(c, c)] = p_c
    return 0.5 * (out + out.T)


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


def fit_bins(bins: BinSet, prior: Union[Prior, CalibrationMap],
             vectors: Optional[ArrayLike] = None, start: Optional[ArrayLike] = None,
             offset_std_g: Optional[ArrayLike] = None, gain_std: Optional[ArrayLike] = None,
             prior_source: Optional[str] = None, model: str = 'auto') -> CalibrationMap:
    """Return the posterior calibration of the bins: MAP estimate and Laplace covariance.

    Parameters
    ----------
    bins : BinSet
        With temperature bands (``bins.temperature`` set) the temperature models are
        candidates too.
    prior : Prior or CalibrationMap
        A map gets its honest spread from its ``method`` (:func:`priors.prior_for`).
    vectors : array_like, shape (K, 3), optional
        Still-window vectors (raw units) to report the GGIR error on; default the bins.
    start : ndarray, optional
        Initial parameters (a previous fit: 6 values or more), else the prior's mean.
    offset_std_g, gain_std : array_like, optional
        Replace the prior's spreads (g, relative; 3 values or one).
    prior_source : str, optional
        Recorded as the prior's source.
    model : str
        ``'auto'``: the model is chosen from the data (:mod:`.choice`); or one of
        :data:`~accel_selfcal.core.gravity.choice.MODELS` (``'offset+gain+cross'`` is the
        estimator of earlier releases).

    Returns
    -------
    CalibrationMap
        ``method='gravity'``; ``identified`` per axis: the offset and gain both learned
        more than half their prior variance; ``info`` from :func:`posterior_info` plus the
        fit's facts (bins, residual, errors before and after, ``accepted``, ``model``: the
        chosen model, its reason and every candidate's log evidence; ``temperature``
        with a temperature model). With no bins the prior itself is returned with the
        prior's spread (nothing learned).

    Raises
    ------
    InsufficientDataError
        When the data contradict the model (the reason says how); thin data never do.
    """
    prior = _as_prior(prior, offset_std_g, gain_std, prior_source)
    idx, weight, mean, cov = bins.summary()
    warm = bins.temperature is not None and bins.bands > 1
    names = candidates(model, warm)
    if idx.size == 0:
        cov0 = np.diag(prior.std ** 2)
        info = posterior_info(prior, prior.theta, cov0, {
            'bins': 0, 'bin_capacity': int(bins.capacity), 'windows_in_bins': 0,
            'accepted': True, 'noise_scale': 1.0,
            'model': {'chosen': 'prior', 'reason': 'no still window in the bins'}})
        return CalibrationMap(prior.mean.offset, prior.mean.sensitivity, method='gravity',
                              identified=(False, False, False), info=info)
    dt = bins.temperature[idx] if warm else None   # type: ignore[index]  # warm: not None
    group = bins.groups(idx) if warm else None
    pt, ps = _full(prior, temperature=warm)
    theta0 = pt.copy()
    if start is not None:
        start = np.asarray(start, dtype=float).reshape(-1)[:pt.size]
        theta0[:start.size] = start
    # the richest candidate is fitted; a nested one's evidence is the richest's plus its
    # Savage-Dickey log Bayes factor (no second fit), and it is fitted only when chosen
    rich = names[0]
    free = np.asarray(MODELS[rich], dtype=np.int64)
    start_m = pt.copy()
    start_m[free] = theta0[free]
    theta, data_info, resid, data_cost = _map_fit(start_m, pt, ps, mean, cov, weight,
                                                  free=free, dt=dt, group=group)
    scale = (_noise_scale(resid, weight) if group is None else
             _noise_scale_q(2.0 * data_cost, resid.size))
    rms = float(np.sqrt(np.sum(weight * resid ** 2) / np.sum(weight)))
    reason = _contradiction(theta, prior, rms)
    if reason is not None:
        raise InsufficientDataError(f'gravity: {reason}')
    post_rich = posterior_covariance(data_info[np.ix_(free, free)], ps[free], scale)
    evidence = {rich: log_evidence(data_cost, scale, theta, pt, ps, post_rich, free)}
    for name in names[1:]:
        restricted = [k for k in MODELS[rich] if k not in MODELS[name]]
        evidence[name] = evidence[rich] + savage_dickey(theta, post_rich, pt, ps, free,
                                                        restricted)
    chosen, why = choose(evidence)
    if chosen != rich:
        keep = np.asarray(MODELS[chosen], dtype=np.int64)
        # start at R's posterior conditioned on the left-out terms at their prior means
        # (the nested MAP of a linear Gaussian model): a step or two from the answer
        at = {int(k): i for i, k in enumerate(free)}
        f_at = [at[int(k)] for k in keep]
        c_at = [at[int(k)] for k in free if int(k) not in set(keep.tolist())]
        c_idx = free[c_at]
        shift = post_rich[np.ix_(f_at, c_at)] @ np.linalg.solve(
            post_rich[np.ix_(c_at, c_at)], pt[c_idx] - theta[c_idx])
        start_m = pt.copy()
        start_m[keep] = theta[keep] + shift
        if not np.all(start_m[3:6] * pt[3:6] > 0):
            start_m[keep] = theta[keep]
        theta, data_info, resid, _ = _map_fit(start_m, pt, ps, mean, cov, weight, free=keep,
                                              dt=dt, group=group, tol=1e-7,
                                              max_iter=NESTED_ITERATIONS)
    free = np.asarray(MODELS[chosen], dtype=np.int64)
    rep = reported(free)
    sub = np.ix_(rep, rep)
    # an axis that stays near horizontal sees its offset only in second order, through
    # (v - offset)^2, and that offset trades with the other axes' gains along a curved
    # valley: there the posterior is far from Gaussian, and it is marginalised on a grid
    # (judged under the fit and, when the fit says no, under the prior's mean: a MAP in
    # the valley's far branch reads the axis away from 0 g, the case most in need of it)
    horizontal = _horizontal_axis(theta, mean, weight)
    if horizontal is None:
        horizontal = _horizontal_axis(pt, mean, weight)
    modes = 1
    grid = None
    if horizontal is not None:
        grid = _profile(horizontal, theta, pt, ps, scale, mean, cov, weight, free=free,
                        rep=rep, dt=dt, group=group)
    if grid is not None:
        theta, post, modes = grid
    else:
        post = consider_covariance(data_info[sub], ps[rep], scale,
                                   _member(rep, free))
    where = {int(k): i for i, k in enumerate(rep)}
    extra: dict[str, Any] = {'model': {'chosen': chosen, 'reason': why,
                                       'parameters': int(free.size), 'log_evidence': evidence}}
    if 6 in where:
        cross_at = [where[k] for k in CROSS]
        extra['cross_axis_xy_xz_yz'] = theta[6:9].tolist()
        extra['cross_axis_sd'] = np.sqrt(np.clip(np.diag(post)[cross_at], 0.0, None)).tolist()
    else:
        extra['cross_axis_xy_xz_yz'] = [0.0, 0.0, 0.0]
        extra['cross_axis_sd'] = [0.0, 0.0, 0.0]
    if warm:
        extra['temperature'] = temperature_info(  # (set with bins.temperature)
            theta, post, rep, bins.reference_degc)  # type: ignore[arg-type]
    theta_all, post = theta, post[:6, :6]
    theta = theta_all[:6]
    cal = CalibrationMap(theta[:3], theta[3:])
    before = bins_error(bins, prior.mean) if vectors is None else \
        calibration_error(vectors, prior.mean)
    if warm:   # the windows' error under the map at their own temperatures
        after = bins_error(bins, cal, theta_all)
    else:
        after = bins_error(bins, cal) if vectors is None else calibration_error(vectors, cal)
    rms = float(np.sqrt(np.sum(weight * resid ** 2) / np.sum(weight)))
    info = posterior_info(prior, theta, post, dict(extra, **{
        'bins': int(idx.size), 'bin_capacity': int(bins.capacity),
        'windows_in_bins': int(bins.count[idx].sum()), 'rms_residual_g': rms,
        'noise_scale': scale, 'profiled_axis': None if horizontal is None else
        _AXIS_NAMES[horizontal], 'profile_points': modes,
        'error_before_g': before, 'error_after_g': after, 'accepted': True}))
    learned = np.asarray(info['learned'])
    identified = tuple(bool(learned[i] > 0.5 and learned[i + 3] > 0.5) for i in range(3))
    return CalibrationMap(theta[:3], theta[3:], method='gravity', identified=identified,
                          info=info)


def _noise_scale_q(q, bins):
    """Return :func:`_noise_scale` from a quadratic form ``q`` (grouped bins)."""
    if bins <= CHI2_MIN_BINS:
        return 1.0
    dof = max(bins - 6.0 * bins / (bins + 6.0), 1.0)
    return max(1.0, float(q / dof))
