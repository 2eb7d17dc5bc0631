"""Bayesian Cramer-Rao (van Trees) bound with every parameter free, cross-axis terms too.

Where bound.py frees only the near-horizontal offset (all else true), this frees the six
offsets and gains and the six cross-axis terms ``C_ab`` together, adds the prior's
information (factory ``K`` or datasheet nominal, the spreads ``prior_for`` gives; the
cross-axis terms the simulator's own N(0, 1.2 %)) and turns the bound's covariance into
output error / oracle floor per axis by a Monte Carlo around the best per-axis map (which
absorbs the part of the cross-axis terms that is affine in its own axis, and so can beat
the oracle).

Optimistic by construction: each sample a rounded Gaussian exactly as the simulator makes
it (near a rounding edge one such sample says far more than a window mean), the motion
inside a still window Gaussian dither of known variance, the noise level known, the drift
scenario's temperature law known. And the Monte Carlo is not a strict bound on a mean
absolute error (that metric is piecewise linear in an offset error). So it answers "is the
information there?", not "can a robust estimator reach it?".

Run: PYTHONPATH=.:bench .venv/bin/python bench/studies/horizontal_axis/joint_bound.py
     [--cross SD] [scenario ...]   (default showcase shortwaist drift; --cross 0: C known)
"""
import math

import numpy as np

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.priors import prior_for
from accel_selfcal.core.windows import NORM_BAND_G, _verdicts, scan_windows, still_vectors
from accel_selfcal.sim.scenarios import oracle_g, sensor_params, temperature_c

#: Prior std of each cross-axis term C_ab: the simulator's N(0, 1.2 %) (sim/sensor.py).
SIM_CROSS_AXIS_STD = 0.012
#: Parameter-error draws of the Monte Carlo that turns the covariance into output error.
DRAWS = 400
#: Samples of the output (every k-th) the Monte Carlo averages over, at most.
OUTPUT_SAMPLES = 20000

_erfc = np.vectorize(math.erfc, otypes=[float])


def _upper(x):
    """Return P(Z > x) of a standard normal Z."""
    return 0.5 * _erfc(x / math.sqrt(2.0))


def rounded_gaussian_information(mu, sigma):
    """Return the Fisher information (1 / count^2) about ``mu`` of ``round(mu + N(0, sigma^2))``.

    ``sum_c (phi(a_c) - phi(b_c))^2 / (sigma^2 P(c))`` over the counts ``c`` within
    ``6 sigma + 1`` of ``round(mu)`` (the rest carries under 1e-8 of it), with
    ``a_c, b_c = (c -+ 1/2 - mu) / sigma``. Large ``sigma``: about ``1 / (sigma^2 + 1/12)``;
    small: far more near a rounding edge, far less between.
    """
    mu = np.asarray(mu, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    centre = np.round(mu)
    total = np.zeros(np.broadcast(mu, sigma).shape)
    reach = int(math.ceil(6.0 * float(np.max(sigma, initial=0.0)))) + 1
    for dk in range(-reach, reach + 1):
        a = (centre + dk - 0.5 - mu) / sigma
        b = (centre + dk + 0.5 - mu) / sigma
        # P(a < Z < b) without cancellation on either tail
        p = np.where(a > 0, _upper(a) - _upper(b),
                     np.where(b < 0, _upper(-b) - _upper(-a), 1.0 - _upper(b) - _upper(-a)))
        dp = (np.exp(-0.5 * a * a) - np.exp(-0.5 * b * b)) / (math.sqrt(2 * math.pi) * sigma)
        ok = p > 1e-300
        total += np.where(ok, dp * dp / np.where(ok, p, 1.0), 0.0)
    return total


def _still_windows(rec, window_size, threshold):
    """Return ``(true map, first sample of each still window)``: the windows that
    :func:`still_vectors` keeps under the true map at the mean temperature."""
    params = sensor_params(rec)
    temp = float(np.mean(temperature_c(rec)))
    true = CalibrationMap(params.offset_at([temp])[0], params.sensitivity_at([temp])[0])
    scale = float(np.mean(np.abs(true.sensitivity)))
    scan = scan_windows(rec.raw, window_size, 'midmean', scale, 0.06, kernel=False)
    keep = ~_verdicts(scan.deviation, scan.m, threshold)[scan.index]
    index, vec = scan.index[keep], scan.vectors[keep]
    norm = np.linalg.norm(true.apply(vec), axis=1)
    band = (norm > NORM_BAND_G[0]) & (norm < NORM_BAND_G[1])
    if not np.allclose(vec[band], still_vectors(rec.raw, window_size, threshold, true)):
        raise RuntimeError('the bound\'s still windows differ from still_vectors\'')
    return true, index[band] * window_size


#: The cross-axis terms ``C_ab`` in the order of the bound's parameters 6..11.
PAIRS = tuple((a, b) for a in range(3) for b in range(3) if a != b)


def bound_covariance(rec, prior, window_size, threshold, cross_axis_std=SIM_CROSS_AXIS_STD):
    """Return ``(covariance, true map, windows)`` of the bound.

    The covariance is over ``[offset x3, sensitivity x3]`` (raw units) and, unless
    ``cross_axis_std`` is 0 (the cross-axis terms known), the six ``C_ab`` of
    :data:`PAIRS`. ``prior`` is what the estimator starts from (a map or
    :class:`Prior`, its spread from :func:`prior_for`).
    """
    params = sensor_params(rec)
    true, index = _still_windows(rec, window_size, threshold)
    sens = true.sensitivity
    temp = temperature_c(rec)
    w = window_size
    mid = temp[np.minimum(index + w // 2, temp.size - 1)]
    off_w, sens_w = params.offset_at(mid), params.sensitivity_at(mid)
    C = params.cross_axis
    samples = index[:, None] + np.arange(w)[None, :]
    g = rec.truth_g[samples]                                  # (K, W, 3) true, in g
    mixed = g @ C.T
    gbar, gvar = mixed.mean(axis=1), mixed.var(axis=1)
    mu = off_w + sens_w * gbar                                # counts
    sigma = sens_w * np.sqrt(params.noise_g ** 2 + gvar)
    info = w * rounded_gaussian_information(mu, sigma)        # (K, 3) about each mean count
    u = g.mean(axis=1)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    t1 = np.cross(u, [0.0, 0.0, 1.0])
    flat = np.linalg.norm(t1, axis=1) < 0.3
    t1[flat] = np.cross(u[flat], [1.0, 0.0, 0.0])
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(u, t1)
    free = 12 if cross_axis_std > 0 else 6
    jac = np.zeros((index.size, 3, free + 2))
    for a in range(3):
        jac[:, a, a] = 1.0                                    # d mu_a / d offset_a
        jac[:, a, 3 + a] = gbar[:, a] * sens_w[:, a] / sens[a]  # d mu_a / d sensitivity_a
        jac[:, a, free] = sens_w[:, a] * (t1 @ C.T)[:, a]     # the direction's two angles
        jac[:, a, free + 1] = sens_w[:, a] * (t2 @ C.T)[:, a]
    if free == 12:
        for j, (a, b) in enumerate(PAIRS):                    # d mu_a / d C_ab
            jac[:, a, 6 + j] = sens_w[:, a] * u[:, b]
    fisher = np.einsum('kai,ka,kaj->kij', jac, info, jac)
    fgg, fgn, fnn = fisher[:, :free, :free], fisher[:, :free, free:], fisher[:, free:, free:]
    data = np.sum(fgg - fgn @ np.linalg.solve(fnn, np.swapaxes(fgn, 1, 2)), axis=0)
    spread = prior_for(prior)
    std = np.concatenate([spread.offset_std_g * sens, spread.gain_std * sens])
    if free == 12:
        std = np.concatenate([std, np.full(6, cross_axis_std)])
    return np.linalg.inv(data + np.diag(1.0 / std ** 2)), true, int(index.size)


def best_map_gradient(rec, true):
    """Return ``(G (6, 12), shift (6,))``: the best per-axis map as the parameters move.

    A per-axis map cannot undo the cross-axis terms, but it can absorb their part that is
    affine in its own axis over the recording: with ``g_b ~ alpha_ab + gamma_ab g_a`` (least
    squares over the true accelerations), the best map is the true one shifted by
    ``d offset_a = s_a sum_b C_ab alpha_ab`` and ``d sensitivity_a = s_a sum_b C_ab
    gamma_ab``. An estimator may aim at it and beat the oracle, so the bound is on it:
    ``G`` is its gradient in the bound's 12 parameters, ``shift`` its distance from the
    true map at the true ``C``.
    """
    g = rec.truth_g[::max(1, rec.truth_g.shape[0] // OUTPUT_SAMPLES)]
    C = sensor_params(rec).cross_axis
    sens = true.sensitivity
    grad = np.zeros((6, 12))
    grad[:, :6] = np.eye(6)
    shift = np.zeros(6)
    for j, (a, b) in enumerate(PAIRS):
        gamma, alpha = np.polyfit(g[:, a], g[:, b], 1)
        grad[a, 6 + j] = sens[a] * alpha
        grad[3 + a, 6 + j] = sens[a] * gamma
        shift[a] += sens[a] * C[a, b] * alpha
        shift[3 + a] += sens[a] * C[a, b] * gamma
    return grad, shift


def expected_ratio(rec, cov, true, rng):
    """Return per axis ``E[mae(output) / floor]`` of the best per-axis map's estimate.

    The estimate is the best map (:func:`best_map_gradient`) plus an error drawn from the
    bound's covariance carried to it; an error ``(d_offset, d_sensitivity)`` moves output
    axis ``a`` by ``-(d_offset_a + g_a d_sensitivity_a) / sensitivity_a``. The floor is the
    oracle's (the true map), as in bench_gravity.py.
    """
    truth = rec.truth_g
    step = max(1, truth.shape[0] // OUTPUT_SAMPLES)
    base = (oracle_g(rec) - truth)[::step]
    g = truth[::step]
    floor = np.abs(base).mean(axis=0)
    grad, shift = best_map_gradient(rec, true)
    if cov.shape[0] == 6:       # the cross-axis terms known: the best map known with them
        grad = grad[:, :6]
    draws = shift + rng.multivariate_normal(np.zeros(6), grad @ cov @ grad.T, size=DRAWS)
    out = np.empty(3)
    for a in range(3):
        err = -(draws[:, a, None] + g[None, :, a] * draws[:, 3 + a, None]) / true.sensitivity[a]
        out[a] = np.mean(np.abs(base[None, :, a] + err).mean(axis=1)) / floor[a]
    return out


def bound_ratio(rec, prior, window_size, threshold, seed=0,
                cross_axis_std=SIM_CROSS_AXIS_STD):
    """Return the per-axis bound on error / oracle floor of ``rec`` from ``prior``."""
    cov, true, _ = bound_covariance(rec, prior, window_size, threshold, cross_axis_std)
    return expected_ratio(rec, cov, true, np.random.default_rng(seed))


def main():
    import argparse
    import bench_gravity as bg
    from accel_selfcal.sim.scenarios import simulate
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cross', type=float, default=SIM_CROSS_AXIS_STD)
    ap.add_argument('scenarios', nargs='*', default=['showcase', 'shortwaist', 'drift'])
    args = ap.parse_args()
    for scen in args.scenarios:
        rows = {'factory': [], 'nominal': []}
        for seed in range(1, 21):
            rec = simulate(scen, seed=seed, duration=bg.SCENARIOS[scen])
            for name, prior in (('factory', rec.factory),
                                ('nominal', CalibrationMap.nominal(4.0))):
                rows[name].append(bound_ratio(rec, prior, bg.W, bg.S, seed, args.cross))
        for name, v in rows.items():
            v = np.asarray(v)
            print(f'{scen:10s} {name:8s} cross sd {args.cross:g}: bound on error / floor x y z,'
                  ' median ' + ' '.join(f'{x:.2f}' for x in np.median(v, axis=0))
                  + ' | worst ' + ' '.join(f'{x:.2f}' for x in v.max(axis=0)), flush=True)


if __name__ == '__main__':
    main()
