"""core/gravity/fit.py pinned exactly on constructed bins (issue 30: fast tests for mutmut).

Each test builds its bins by hand (known directions, weights and scatter through a known
map) and checks the fit's pieces against an independent computation: the grouped terms
against a dense covariance solve, the covariances against their textbook formulas, the
chi-square scale, the Huber cut and the contradiction checks at their edges.
"""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.gravity import fit as F
from accel_selfcal.core.gravity.bins import BinSet
from accel_selfcal.core.gravity.model import (BAND_NOISE_G, MODEL_NOISE_G, WINDOW_NOISE_G,
                                              _full, _residuals, bin_noise_var)
from accel_selfcal.core.priors import Prior
from gravity_sensor import TRUE, NOMINAL

PRIOR = Prior(NOMINAL, np.full(3, 0.3), np.full(3, 0.1), 'test prior')

#: a prior about the truth, narrow on z's offset: many grid points of its profile weigh
NARROW = Prior(CalibrationMap(TRUE.offset, NOMINAL.sensitivity), np.array([0.3, 0.3, 0.05]),
               np.full(3, 0.1), 'narrow z')

#: 14 directions spread over the sphere: the 6 faces and the 8 corners
DIRS = np.vstack([np.eye(3), -np.eye(3),
                  np.array([[a, b, c] for a in (1, -1) for b in (1, -1) for c in (1, -1)])
                  / np.sqrt(3.0)])


def _binset(cal=TRUE, dirs=DIRS, weight=5.0, shift=None, bands=1, temperature=None):
    """Bins holding ``cal.inverse(dirs)`` (plus ``shift`` g per bin), no scatter."""
    bins = BinSet(6, 1.0, bands=bands)
    n = dirs.shape[0]
    g = dirs if shift is None else dirs * (1.0 + np.asarray(shift, dtype=float))[:, None]
    w = np.broadcast_to(np.asarray(weight, dtype=float), (n,))
    for k in range(n):
        bins.weight[k * bands] = w[k]
        bins.count[k * bands] = int(round(w[k]))
        bins.mean[k * bands] = cal.inverse(g[k][None])[0]
    if temperature is not None:
        bins.temperature = np.zeros(bins.capacity)
    return bins


def _dense_grouped(r, jac, d, group):
    c = np.diag(d) + MODEL_NOISE_G ** 2 * (group[:, None] == group[None, :])
    ci = np.linalg.inv(c)
    return r @ ci @ r, jac.T @ ci @ r, jac.T @ ci @ jac


# -- _grouped_terms: Sherman-Morrison against the dense solve ---------------------------------
@pytest.mark.parametrize('groups', [3, 5])
def test_grouped_terms_equal_the_dense_covariance_solve(groups):
    rng = np.random.default_rng(3)
    group = np.array([0, 0, 1, 2, 2, 2, 1, 0])
    r = rng.normal(0.0, 0.01, group.size)
    jac = rng.normal(size=(group.size, 4))
    d = rng.uniform(1e-5, 4e-4, group.size)
    q, grad, info = F._grouped_terms(r, jac, d, group, groups)
    q0, g0, i0 = _dense_grouped(r, jac, d, group)
    assert q == pytest.approx(q0, rel=1e-10)
    np.testing.assert_allclose(grad, g0, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(info, i0, rtol=1e-9, atol=1e-9)
    q_only = F._grouped_terms(r, None, d, group, groups)
    assert q_only == (q, None, None)
    assert isinstance(q_only[0], float)


def test_grouped_terms_of_single_bins_are_the_diagonal_terms():
    """Every group one bin: r^2 / (d + s2), the shared term being the bin's own."""
    r = np.array([0.01, -0.02, 0.005])
    d = np.array([1e-4, 2e-4, 3e-4])
    q, grad, info = F._grouped_terms(r, np.eye(3), d, np.arange(3), 3)
    var = d + MODEL_NOISE_G ** 2
    assert q == pytest.approx(float(np.sum(r * r / var)), rel=1e-12)
    np.testing.assert_allclose(grad, r / var, rtol=1e-12)
    np.testing.assert_allclose(info, np.diag(1.0 / var), rtol=1e-12)


# -- the chi-square scale --------------------------------------------------------------------
def test_noise_scale_is_one_at_and_below_chi2_min_bins():
    assert F.CHI2_MIN_BINS == 2
    big = np.full(2, 1.0)   # 1 g residuals: an enormous chi-square
    assert F._noise_scale(big, np.ones(2)) == 1.0
    assert F._noise_scale(big[:1], np.ones(1)) == 1.0
    assert F._noise_scale_q(1e6, 2) == 1.0
    assert F._noise_scale_q(1e6, 1) == 1.0


def test_noise_scale_is_the_reduced_chi_square_from_three_bins():
    """3 bins: dof 3 - 18/9 = 1; 10 bins: 10 - 60/16 = 6.25."""
    w = np.array([1.0, 4.0, 9.0])
    var = WINDOW_NOISE_G ** 2 / w + MODEL_NOISE_G ** 2
    r = np.sqrt(var) * np.array([2.0, 3.0, 1.0])        # chi-square 14
    assert F._noise_scale(r, w) == pytest.approx(14.0, rel=1e-12)
    assert F._noise_scale_q(14.0, 3) == pytest.approx(14.0, rel=1e-12)
    w10 = np.full(10, 2.0)
    r10 = np.sqrt(bin_noise_var(w10)) * 2.5             # chi-square 62.5
    assert F._noise_scale(r10, w10) == pytest.approx(62.5 / 6.25, rel=1e-12)
    assert F._noise_scale_q(62.5, 10) == pytest.approx(10.0, rel=1e-12)
    assert F._noise_scale_q(100.0, 4) == pytest.approx(100.0 / (4 - 2.4), rel=1e-12)


def test_noise_scale_goes_up_only():
    w = np.full(10, 2.0)
    r = np.sqrt(bin_noise_var(w)) * 0.5                  # chi-square 2.5 < dof
    assert F._noise_scale(r, w) == 1.0
    assert F._noise_scale_q(2.5, 10) == 1.0
    assert F._noise_scale(np.zeros(5), np.ones(5)) == 1.0


# -- covariances -----------------------------------------------------------------------------
def _spd(rng, n):
    a = rng.normal(size=(n, n))
    return a @ a.T + 0.1 * np.eye(n)


def test_posterior_covariance_is_the_inverse_of_information_plus_prior():
    rng = np.random.default_rng(4)
    info, ps = _spd(rng, 4), np.array([0.5, 2.0, 1.0, 3.0])
    for scale in (1.0, 2.5):
        want = np.linalg.inv(info / scale + np.diag(ps ** -2.0))
        got = F.posterior_covariance(info, ps, scale)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(got, got.T)
    np.testing.assert_allclose(F.posterior_covariance(info, ps),
                               np.linalg.inv(info + np.diag(ps ** -2.0)), rtol=1e-9)


def test_consider_covariance_is_schmidts():
    rng = np.random.default_rng(5)
    info, ps, scale = _spd(rng, 5), np.array([0.5, 2.0, 1.0, 3.0, 0.7]), 1.7
    fitted = np.array([True, False, True, True, False])
    f, c = np.flatnonzero(fitted), np.flatnonzero(~fitted)
    a = info[np.ix_(f, f)] / scale + np.diag(ps[f] ** -2.0)
    b = info[np.ix_(f, c)] / scale
    ai = np.linalg.inv(a)
    pc = np.diag(ps[c] ** 2)
    got = F.consider_covariance(info, ps, scale, fitted)
    np.testing.assert_allclose(got[np.ix_(f, f)], ai + ai @ b @ pc @ b.T @ ai, rtol=1e-9)
    np.testing.assert_allclose(got[np.ix_(f, c)], -ai @ b @ pc, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got[np.ix_(c, f)], (-ai @ b @ pc).T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got[np.ix_(c, c)], pc, rtol=1e-12)
    np.testing.assert_array_equal(got, got.T)
    every = F.consider_covariance(info, ps, scale, np.ones(5, dtype=bool))
    np.testing.assert_allclose(every, F.posterior_covariance(info, ps, scale), rtol=1e-12)
    listed = F.consider_covariance(info, ps, scale, [1, 0, 1, 1, 0])
    np.testing.assert_allclose(listed, got, rtol=1e-12)


def test_member_is_a_mask_of_rep_in_free():
    got = F._member(np.array([0, 3, 6, 7]), np.array([7, 0, 2]))
    assert got.dtype == bool
    np.testing.assert_array_equal(got, [True, False, False, True])


# -- the contradiction checks at their edges ---------------------------------------------------
def test_contradiction_thresholds():
    assert F.CONTRADICTION_RMS_G == 0.05 and F.CONTRADICTION_SIGMAS == 6.0
    th = PRIOR.theta.copy()
    assert F._contradiction(th, PRIOR, 0.0) is None
    assert F._contradiction(th, PRIOR, 0.05) is None
    why = F._contradiction(th, PRIOR, 0.0501)
    assert why is not None and '50 mg rms' in why
    long = np.concatenate([th, [1e9, np.nan]])   # only the first 6 are read
    assert F._contradiction(long, PRIOR, 0.0) is None
    bad = th.copy()
    bad[1] = np.nan
    assert 'diverged' in F._contradiction(bad, PRIOR, 0.0)
    bad = th.copy()
    bad[4] = -bad[4]
    assert 'diverged' in F._contradiction(bad, PRIOR, 0.0)
    std = PRIOR.std
    at = th.copy()
    at[2] += 6.0 * std[2]
    at[4] -= 6.0 * std[4]
    assert F._contradiction(at, PRIOR, 0.0) is None
    for i, name in ((2, 'offset z'), (4, 'sensitivity y'), (0, 'offset x')):
        past = th.copy()
        past[i] += (6.0 + 1e-6) * std[i] * (-1 if i == 4 else 1)
        why = F._contradiction(past, PRIOR, 0.0)
        assert why is not None and why.startswith(name) and '6.0 prior sd' in why, why
        assert 'test prior' in why
    two = th.copy()
    two[0] += 7 * std[0]
    two[5] += 9 * std[5]
    assert F._contradiction(two, PRIOR, 0.01).startswith('offset x, sensitivity z 9.0')


# -- the MAP fit -----------------------------------------------------------------------------
def _fit_inputs(bins):
    idx, weight, mean, cov = bins.summary()
    pt, ps = _full(PRIOR)
    return pt, ps, weight, mean, cov


def test_map_fit_finds_the_map_of_exact_bins():
    """Noise-free bins through TRUE: the MAP is TRUE (the prior's pull is below 1e-4 count
    against 14 bins of weight 50)."""
    pt, ps, weight, mean, cov = _fit_inputs(_binset(weight=50.0))
    theta, info, r, cost = F._map_fit(pt.copy(), pt, ps, mean, cov, weight)
    np.testing.assert_allclose(theta[:3], TRUE.offset, atol=2e-3)
    np.testing.assert_allclose(theta[3:6], TRUE.sensitivity, atol=0.01)
    np.testing.assert_allclose(theta[6:9], 0.0, atol=1e-3)
    assert np.max(np.abs(r)) < 1e-3
    # the returned residuals, information and data cost are those of the returned point
    r0, jac = _residuals(theta, mean, cov)
    np.testing.assert_allclose(r, r0, rtol=1e-12, atol=1e-15)
    var = bin_noise_var(weight)
    np.testing.assert_allclose(info, jac.T @ (jac / var[:, None]), rtol=1e-9, atol=1e-9)
    assert cost == pytest.approx(float(np.sum(0.5 * r0 ** 2 / var)), rel=1e-9)
    # the point is stationary: the gradient of data + prior cost is ~0
    grad = jac.T @ (r0 / var) + (theta - pt) / ps ** 2
    assert np.max(np.abs(grad * ps)) < 1e-3


def test_map_fit_holds_what_is_not_free():
    pt, ps, weight, mean, cov = _fit_inputs(_binset(weight=50.0))
    start = pt.copy()
    start[6:9] = [0.001, -0.002, 0.003]
    free = np.arange(6)
    theta, info, r, _ = F._map_fit(start, pt, ps, mean, cov, weight, free=free)
    np.testing.assert_array_equal(theta[6:9], start[6:9])
    np.testing.assert_allclose(theta[:3], TRUE.offset, atol=0.05)
    assert info.shape == (9, 9)
    # max_iter=0: the start is returned as it is
    same, _, _, _ = F._map_fit(start, pt, ps, mean, cov, weight, max_iter=0)
    np.testing.assert_array_equal(same, start)


def test_huber_cut_caps_an_outlier_bin(monkeypatch):
    """One bin 0.3 g off the sphere: past HUBER_SIGMAS sd its cost is linear, its weight
    cut / |r| of the others'."""
    assert F.HUBER_SIGMAS == 3.0
    shift = np.zeros(DIRS.shape[0])
    shift[7] = 0.3
    pt, ps, weight, mean, cov = _fit_inputs(_binset(weight=50.0, shift=shift))
    theta, info, r, cost = F._map_fit(pt.copy(), pt, ps, mean, cov, weight)
    var = bin_noise_var(weight)
    cut = 3.0 * np.sqrt(var)
    a = np.abs(r)
    assert a[7] > cut[7] and np.all(np.delete(a, 7) < np.delete(cut, 7))
    rho = np.where(a <= cut, 0.5 * r * r, cut * (a - 0.5 * cut))
    assert cost == pytest.approx(float(np.sum(rho / var)), rel=1e-9)
    _, jac = _residuals(theta, mean, cov)
    w = np.where(a <= cut, 1.0, cut / a) / var
    np.testing.assert_allclose(info, jac.T @ (jac * w[:, None]), rtol=1e-9, atol=1e-9)
    # robust: a plain Gaussian fit of the same bins is dragged further from TRUE
    robust = np.max(np.abs(theta[:3] - TRUE.offset))
    monkeypatch.setattr(F, 'HUBER_SIGMAS', 1e9)
    plain, _, _, _ = F._map_fit(pt.copy(), pt, ps, mean, cov, weight)
    assert np.max(np.abs(plain[:3] - TRUE.offset)) > 1.5 * robust


def test_map_fit_grouped_uses_the_shared_model_error():
    """Temperature bands: 2 bands per direction, one group per direction; the data cost
    is half the dense quadratic form with own variances max(noise - s2, 1e-12) + band^2."""
    n = DIRS.shape[0]
    dirs = np.repeat(DIRS, 2, axis=0)
    shift = np.tile([0.004, -0.003], n)
    bins = _binset(dirs=dirs, weight=20.0, shift=shift)
    idx, weight, mean, cov = bins.summary()
    group = np.repeat(np.arange(n), 2)
    pt, ps = _full(PRIOR)
    theta, info, r, cost = F._map_fit(pt.copy(), pt, ps, mean, cov, weight, group=group)
    d = np.maximum(bin_noise_var(weight) - MODEL_NOISE_G ** 2, 1e-12) + BAND_NOISE_G ** 2
    r0, jac = _residuals(theta, mean, cov)
    np.testing.assert_allclose(r, r0, rtol=1e-12, atol=1e-15)
    q0, g0, i0 = _dense_grouped(r0, jac, d, group)
    assert cost == pytest.approx(0.5 * q0, rel=1e-9)
    np.testing.assert_allclose(info, i0, rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(theta[:3], TRUE.offset, atol=0.1)
    np.testing.assert_allclose(theta[3:6], TRUE.sensitivity, atol=0.1)
    # stationary under the grouped objective
    grad = g0 + (theta - pt) / ps ** 2
    assert np.max(np.abs(grad * ps)) < 1e-2


def test_horizontal_axis_edge():
    assert F.HORIZONTAL_G == 0.5
    th = TRUE.offset.tolist() + TRUE.sensitivity.tolist()
    th = np.array(th)
    flat = np.array([[0.49, 0.6, 0.8], [-0.3, -0.95, 0.1], [0.1, 0.2, -0.97]])
    mean = TRUE.inverse(flat)
    assert F._horizontal_axis(th, mean, np.ones(3)) == 0
    over = flat.copy()
    over[0, 0] = 0.51
    assert F._horizontal_axis(th, TRUE.inverse(over), np.ones(3)) is None
    ycol = flat[:, [1, 0, 2]]
    assert F._horizontal_axis(th, TRUE.inverse(ycol), np.ones(3)) == 1


# -- fit_bins ---------------------------------------------------------------------------------
def test_fit_bins_without_bins_returns_the_prior():
    cal = F.fit_bins(BinSet(6, 1.0), PRIOR)
    np.testing.assert_array_equal(cal.offset, NOMINAL.offset)
    np.testing.assert_array_equal(cal.sensitivity, NOMINAL.sensitivity)
    assert cal.method == 'gravity' and cal.identified == (False, False, False)
    info = cal.info
    assert info['bins'] == 0 and info['windows_in_bins'] == 0 and info['noise_scale'] == 1.0
    assert info['bin_capacity'] == 216 and info['accepted'] is True
    assert info['model']['chosen'] == 'prior'
    np.testing.assert_allclose(info['offset_sd_g'], 0.3, rtol=1e-12)
    np.testing.assert_allclose(info['gain_sd'], 0.1, rtol=1e-12)


def test_fit_bins_recovers_exact_bins_and_reports_them():
    bins = _binset(weight=50.0)
    cal = F.fit_bins(bins, PRIOR, model='offset+gain')
    np.testing.assert_allclose(cal.offset, TRUE.offset, atol=0.01)
    np.testing.assert_allclose(cal.sensitivity, TRUE.sensitivity, atol=0.01)
    info = cal.info
    assert cal.identified == (True, True, True)
    assert info['bins'] == 14 and info['windows_in_bins'] == 14 * 50
    assert info['bin_capacity'] == 216
    assert info['rms_residual_g'] < 1e-3
    assert info['noise_scale'] == 1.0
    assert info['model']['chosen'] == 'offset+gain' and info['model']['parameters'] == 6
    assert info['cross_axis_xy_xz_yz'] == [0.0, 0.0, 0.0]
    assert info['cross_axis_sd'] == [0.0, 0.0, 0.0]
    assert info['error_after_g'] < 1e-3 < 0.01 < info['error_before_g']
    assert info['profiled_axis'] is None and info['profile_points'] == 1
    # the posterior sd is Laplace's at the MAP: every offset far below the prior's 0.3 g
    assert np.all(np.array(info['offset_sd_g']) < 0.01)
    assert np.all(np.array(info['learned']) > 0.99)
    # a start is taken as the fit's start: the same answer from near TRUE
    again = F.fit_bins(bins, PRIOR, model='offset+gain',
                       start=np.concatenate([TRUE.offset, TRUE.sensitivity]) + 0.01)
    np.testing.assert_allclose(again.offset, cal.offset, atol=1e-4)


def test_fit_bins_with_cross_axis_reports_its_terms():
    bins = _binset(weight=50.0)
    cal = F.fit_bins(bins, PRIOR, model='offset+gain+cross')
    info = cal.info
    assert info['model']['chosen'] == 'offset+gain+cross'
    assert info['model']['parameters'] == 9
    np.testing.assert_allclose(info['cross_axis_xy_xz_yz'], 0.0, atol=1e-4)
    sd = np.array(info['cross_axis_sd'])
    assert np.all(sd > 0) and np.all(sd < 0.005), sd


def test_fit_bins_scales_the_noise_by_the_bins_chi_square():
    """Bins off the sphere by a pattern no map fits: the scale is the reduced chi-square."""
    rng = np.random.default_rng(8)
    shift = rng.normal(0.0, 0.02, DIRS.shape[0])
    bins = _binset(weight=50.0, shift=shift)
    cal = F.fit_bins(bins, PRIOR, model='offset+gain')
    _, weight, mean, cov = bins.summary()
    theta = np.concatenate([cal.offset, cal.sensitivity, np.zeros(3)])
    r, _ = _residuals(theta, mean, cov)
    b = DIRS.shape[0]
    want = np.sum(r ** 2 / bin_noise_var(weight)) / (b - 6.0 * b / (b + 6.0))
    assert want > 2
    assert cal.info['noise_scale'] == pytest.approx(want, rel=0.02)
    rms = np.sqrt(np.sum(weight * r ** 2) / np.sum(weight))
    assert cal.info['rms_residual_g'] == pytest.approx(rms, rel=0.02)


def test_fit_bins_refuses_contradicting_bins():
    """Offsets 0.2 g from a prior of 0.02 g sd: the prior is contradicted; bins that
    alternate 0.15 g in and out: no map makes them gravity."""
    far = CalibrationMap(NOMINAL.offset + 0.2 * NOMINAL.sensitivity, NOMINAL.sensitivity)
    bins = _binset(weight=50.0, cal=far)
    with pytest.raises(InsufficientDataError, match='gravity: offset x, offset y, offset z '
                       r'\d+\.\d prior sd from the prior'):
        F.fit_bins(bins, PRIOR, model='offset+gain', offset_std_g=0.02)
    assert F.fit_bins(bins, PRIOR, model='offset+gain', offset_std_g=0.2).info['accepted']
    shift = np.where(np.arange(DIRS.shape[0]) % 2 == 0, 0.15, -0.15)
    with pytest.raises(InsufficientDataError, match='mg rms off the best sphere'):
        F.fit_bins(_binset(weight=50.0, shift=shift), PRIOR, model='offset+gain')


def test_fit_bins_vectors_give_the_error_figures():
    bins = _binset(weight=50.0)
    vec = TRUE.inverse(DIRS * 1.01)
    cal = F.fit_bins(bins, PRIOR, vectors=vec, model='offset+gain')
    assert cal.info['error_after_g'] == pytest.approx(0.01, abs=1e-4)


# -- the profile over a near-horizontal offset --------------------------------------------------
def _trunk_bins():
    """12 directions round the horizon, z within 0.3 g: z is the near-horizontal axis."""
    a = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
    dirs = np.stack([np.cos(a), np.sin(a), 0.3 * np.sin(3.0 * a)], 1)
    return _binset(dirs=dirs / np.linalg.norm(dirs, axis=1, keepdims=True), weight=30.0)


@pytest.mark.parametrize('prior', [PRIOR, NARROW])
def test_profile_is_the_evidence_weighted_mixture_of_the_grid(prior):
    """Every grid point fitted on its own (to convergence, from the MAP), weighted by
    exp(-data cost - prior cost) sqrt(det(conditional covariance)): the mixture's mean
    and covariance (plus the grid cell's step^2 / 12) are _profile's. With a narrow
    prior on the profiled offset many points weigh, so the weights themselves are pinned."""
    assert (F.PROFILE_POINTS, F.PROFILE_HALF_WIDTH, F.PROFILE_CUTOFF) == (17, 4.0, 20.0)
    idx, w, mean, cov = _trunk_bins().summary()
    pt, ps = _full(prior)
    free = np.arange(6)
    th, info, _, _ = F._map_fit(pt.copy(), pt, ps, mean, cov, w, free=free)
    assert F._horizontal_axis(th, mean, w) == 2
    mu, post, points = F._profile(2, th, pt, ps, 1.0, mean, cov, w, free=free)
    values = pt[2] + ps[2] * np.linspace(-4.0, 4.0, 17)
    held = ps.copy()
    held[2] *= 1e-6
    logw, thetas, covs = [], [], []
    for v in values:
        start, centre = th.copy(), pt.copy()
        start[2] = centre[2] = v
        t_k, i_k, _, c_k = F._map_fit(start, centre, held, mean, cov, w, free=free,
                                      max_iter=60, tol=1e-13)
        o = [0, 1, 3, 4, 5]
        cond = np.linalg.inv(i_k[np.ix_(o, o)] + np.diag(ps[o] ** -2.0))
        logw.append(-c_k - 0.5 * np.sum(((t_k[:6] - pt[:6]) / ps[:6]) ** 2)
                    + 0.5 * np.linalg.slogdet(cond)[1])
        thetas.append(t_k[:6])
        covs.append(F.consider_covariance(i_k[:6, :6], held[:6], 1.0, np.ones(6, bool)))
    logw = np.array(logw)
    wk = np.exp(logw - logw.max())
    wk /= wk.sum()
    assert 2 <= points <= 17 and np.sum(wk > np.exp(-20.0)) <= points
    want = wk @ np.array(thetas)
    np.testing.assert_allclose(mu[:6], want, rtol=5e-4, atol=2e-3 * ps[2])
    want_cov = sum(k * (c + np.outer(t - want, t - want)) for k, c, t in zip(wk, covs, thetas))
    want_cov[2, 2] += (values[1] - values[0]) ** 2 / 12.0
    np.testing.assert_allclose(post[:6, :6], want_cov, rtol=0.02, atol=1e-4 * ps[2] ** 2)
    np.testing.assert_array_equal(post, post.T)
    # fit_bins reports it: the profiled axis, its points, the mixture's mean
    cal = F.fit_bins(_trunk_bins(), prior, model='offset+gain')
    assert cal.info['profiled_axis'] == 'z' and cal.info['profile_points'] == points
    np.testing.assert_allclose(cal.offset, mu[:3], rtol=1e-9)
    np.testing.assert_allclose(cal.info['covariance'], post[:6, :6], rtol=1e-9, atol=1e-12)


def test_contradiction_reasons_exactly():
    """Unit scales (std 1 count, sensitivity 4 counts/g) so z is exact at the edge."""
    prior = Prior(CalibrationMap([0.0, 0.0, 0.0], [4.0, 4.0, 4.0]), np.full(3, 0.25),
                  np.full(3, 0.25), 'unit')
    np.testing.assert_array_equal(prior.std, 1.0)
    th = prior.theta.copy()
    assert F._contradiction(th, prior, 0.9) == (
        'still windows are 900 mg rms off the best sphere (> 50 mg): they are not gravity '
        'seen through a per-axis map')
    bad = th.copy()
    bad[5] = -4.0
    assert F._contradiction(bad, prior, 0.0) == ('the fit diverged (non-finite or '
                                                 'sign-flipped sensitivity)')
    edge = th.copy()
    edge[0] = 6.0                               # z exactly 6: not past
    assert F._contradiction(edge, prior, 0.0) is None
    edge[1] = -7.0
    edge[3] = 4.0 + 6.5
    assert F._contradiction(edge, prior, 0.0) == (
        'offset y, sensitivity x 7.0 prior sd from the prior (unit): the prior is '
        'contradicted')
    # small sensitivities (a map in g): a product below 1 is still the same sign
    small = Prior(CalibrationMap([0.0, 0.0, 0.0], [0.5, 0.5, 0.5]), np.full(3, 0.1),
                  np.full(3, 0.1), 'g')
    assert F._contradiction(small.theta, small, 0.0) is None


def test_horizontal_axis_at_exactly_half_a_g_is_not():
    th = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    mean = np.array([[0.5, 0.9, 0.1], [-0.25, 0.3, 0.95]])
    assert F._horizontal_axis(th, mean, np.ones(2)) is None
    mean[0, 0] = 0.4375
    assert F._horizontal_axis(th, mean, np.ones(2)) == 0


def test_profile_holds_what_is_not_free_and_reports_rep():
    """Offsets and gains free, cross terms held at the start: every grid point keeps them,
    so the mixture does; with rep the offsets only, the covariance is theirs."""
    idx, w, mean, cov = _trunk_bins().summary()
    pt, ps = _full(PRIOR)
    free = np.arange(6)
    th, _, _, _ = F._map_fit(pt.copy(), pt, ps, mean, cov, w, free=free)
    th[6:9] = [1e-3, -2e-3, 5e-4]
    mu, post, points = F._profile(2, th, pt, ps, 1.0, mean, cov, w, free=free)
    np.testing.assert_allclose(mu[6:9], th[6:9], rtol=1e-13)
    assert post.shape == (6, 6)
    mu3, post3, _ = F._profile(2, th, pt, ps, 1.0, mean, cov, w, free=np.arange(3),
                               rep=np.arange(6))
    np.testing.assert_allclose(mu3[3:9], th[3:9], rtol=1e-13)
    assert post3.shape == (6, 6)
    # the held gains are consider parameters: their prior variance, as the prior's
    np.testing.assert_allclose(np.diag(post3)[3:], ps[3:6] ** 2, rtol=1e-9)
    assert np.all(np.diag(post3)[:3] > 0)


def test_fit_bins_offset_model_profiles_with_the_gains_at_the_prior():
    cal = F.fit_bins(_trunk_bins(), PRIOR, model='offset')
    assert cal.info['profiled_axis'] == 'z' and cal.info['profile_points'] >= 2
    np.testing.assert_array_equal(cal.sensitivity, NOMINAL.sensitivity)
    cov = np.array(cal.info['covariance'])
    np.testing.assert_allclose(np.diag(cov)[3:], (0.1 * NOMINAL.sensitivity) ** 2, rtol=1e-9)
    assert cal.info['model']['parameters'] == 3


def test_fit_bins_auto_chooses_a_nested_model_by_savage_dickey():
    """Exact bins without cross-axis terms: 'auto' fits the richest model once, gives each
    nested one the richest's log evidence plus its Savage-Dickey factor, and refits the
    chosen one (a few steps from the conditional mean): the same map as fitting it alone."""
    from accel_selfcal.core.gravity.choice import MODELS, log_evidence, savage_dickey
    bins = _binset(weight=50.0)
    cal = F.fit_bins(bins, PRIOR)
    info = cal.info['model']
    ev = info['log_evidence']
    assert list(ev) == ['offset+gain+cross', 'offset+gain', 'offset']
    _, weight, mean, cov = bins.summary()
    pt, ps = _full(PRIOR)
    free = np.asarray(MODELS['offset+gain+cross'])
    th, di, r, dc = F._map_fit(pt.copy(), pt, ps, mean, cov, weight, free=free)
    scale = F._noise_scale(r, weight)
    post = F.posterior_covariance(di[np.ix_(free, free)], ps[free], scale)
    rich = log_evidence(dc, scale, th, pt, ps, post, free)
    assert ev['offset+gain+cross'] == pytest.approx(rich, rel=1e-9)
    assert ev['offset+gain'] == pytest.approx(rich + savage_dickey(th, post, pt, ps, free,
                                                                   [6, 7, 8]), rel=1e-9)
    chosen = info['chosen']
    assert chosen != 'offset+gain+cross' and info['parameters'] == len(MODELS[chosen])
    alone = F.fit_bins(bins, PRIOR, model=chosen)
    np.testing.assert_allclose(cal.offset, alone.offset, atol=1e-3)
    np.testing.assert_allclose(cal.sensitivity, alone.sensitivity, atol=1e-3)
    np.testing.assert_allclose(cal.info['offset_sd_g'], alone.info['offset_sd_g'], rtol=1e-3)
    assert cal.info['cross_axis_xy_xz_yz'] == [0.0, 0.0, 0.0]
