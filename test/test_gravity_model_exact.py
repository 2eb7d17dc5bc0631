"""core/gravity/model.py and posterior.py by value: the sphere residuals of constructed bins
against an independent form, their Jacobian against finite differences, the noise model, the
prior vector, and the published posterior's numbers (value and unit)."""
import math

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity import bins as gbins
from accel_selfcal.core.gravity import model, posterior
from accel_selfcal.core.gravity.bins import BinSet
from accel_selfcal.core.gravity.model import _full, _residuals, bin_noise_var
from accel_selfcal.core.priors import Prior, prior_for

SENS = np.array([24.0, 22.0, 25.0])
OFF = np.array([130.0, 126.0, 128.0])


def _means():
    """Return 5 bin means (raw counts) near the sphere in different directions."""
    dirs = np.array([[1.0, 0.1, -0.2], [-0.3, 0.9, 0.2], [0.2, -0.4, -0.9],
                     [0.6, 0.6, 0.5], [-0.7, -0.1, 0.7]])
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    scale = np.array([1.02, 0.97, 1.05, 0.99, 1.01])[:, None]
    return OFF + dirs * scale * SENS


def _covs(k=5):
    """Return k different full (non-diagonal) bin covariances, counts^2."""
    rng = np.random.default_rng(3)
    out = []
    for _ in range(k):
        a = rng.normal(0, 0.6, (3, 3))
        out.append(a @ a.T + np.diag([0.2, 0.3, 0.4]))
    return np.array(out)


def _reference(theta, mean, cov, dt=None):
    """Return the residuals written out bin by bin (the docstring's formulas)."""
    out = []
    for b in range(mean.shape[0]):
        off, sens = theta[:3].copy(), theta[3:6].copy()
        if dt is not None and len(theta) >= 15:
            off = off + theta[9:12] * dt[b]
            sens = sens * (1.0 + theta[12:15] * dt[b])
        x = (mean[b] - off) / sens
        n = math.sqrt(float(x @ x))
        u = x / n
        c = cov[b] / np.outer(sens, sens)          # calibrated units
        p = np.eye(3) - np.outer(u, u)
        r = n - 1.0 + np.trace(p @ c @ p) / (2.0 * n)
        if len(theta) >= 9:
            s = np.array([[0.0, theta[6], theta[7]], [theta[6], 0.0, theta[8]],
                          [theta[7], theta[8], 0.0]])
            r -= float(x @ s @ x) / n
        out.append(r)
    return np.array(out)


THETA9 = np.concatenate([OFF, SENS, [0.004, -0.006, 0.003]])
THETA15 = np.concatenate([THETA9, [0.3, -0.2, 0.1], [4e-4, -3e-4, 2e-4]])
DT = np.array([-3.0, 1.5, 0.0, 2.5, -0.5])


@pytest.mark.parametrize('theta, dt', [(THETA9[:6], None), (THETA9, None), (THETA15, DT),
                                       (THETA15, None)])
def test_residuals_equal_the_written_out_formula(theta, dt):
    mean, cov = _means(), _covs()
    want = _reference(theta if dt is not None or len(theta) < 15 else theta[:9], mean, cov, dt)
    got, jac = _residuals(theta, mean, cov, dt=dt)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    assert jac.shape == (5, 6 if len(theta) == 6 else len(theta))
    only, none = _residuals(theta, mean, cov, with_jacobian=False, dt=dt)
    assert none is None and np.array_equal(only, got)


def test_fifteen_values_without_temperatures_are_the_nine_value_model():
    mean, cov = _means(), _covs()
    r15, j15 = _residuals(THETA15, mean, cov)
    r9, j9 = _residuals(THETA9, mean, cov)
    np.testing.assert_array_equal(r15, r9)
    np.testing.assert_array_equal(j15[:, :9], j9)
    assert np.all(j15[:, 9:] == 0.0)


def test_six_values_ignore_no_cross_terms_and_a_zero_cross_changes_nothing():
    mean, cov = _means(), _covs()
    r6, j6 = _residuals(THETA9[:6], mean, cov)
    r9, _ = _residuals(np.concatenate([THETA9[:6], np.zeros(3)]), mean, cov)
    np.testing.assert_array_equal(r6, r9)
    assert j6.shape == (5, 6)


def test_the_cross_axis_term_is_the_first_order_norm_of_the_inverse_map():
    # the norm of (I + E)^-1 x is |x| - x^T S x / |x| to first order in E, S = (E + E^T)/2
    mean = _means()
    e = np.array([[0.0, 3e-4, -2e-4], [1e-4, 0.0, 4e-4], [-4e-4, 2e-4, 0.0]])
    s = 0.5 * (e + e.T)
    theta = np.concatenate([OFF, SENS, [s[0, 1], s[0, 2], s[1, 2]]])
    r, _ = _residuals(theta, mean, np.zeros((5, 3, 3)))
    x = (mean - OFF) / SENS
    exact = np.linalg.norm(np.linalg.solve(np.eye(3) + e, x.T).T, axis=1) - 1.0
    np.testing.assert_allclose(r, exact, rtol=0, atol=1e-6)


def test_the_spread_term_is_the_mean_norm_of_the_bins_windows():
    # windows m +- d e_k (6 per bin): their mean norm is |m| + tr(P C P) / (2 |m|) + O(d^4)
    mean = _means()
    d = np.array([0.3, 0.5, 0.4])     # counts
    theta = np.concatenate([OFF, SENS])
    cov = np.array([np.diag(d ** 2 / 3.0)] * 5)
    r, _ = _residuals(theta, mean, cov)
    for b in range(5):
        pts = [mean[b] + sgn * d[k] * np.eye(3)[k] for k in range(3) for sgn in (1, -1)]
        avg = np.mean([np.linalg.norm((p - OFF) / SENS) for p in pts]) - 1.0
        plain = np.linalg.norm((mean[b] - OFF) / SENS) - 1.0
        assert abs(r[b] - avg) < 1e-7 < 0.01 * abs(avg - plain)


def _fd(theta, mean, cov, dt, k, h):
    up, dn = theta.copy(), theta.copy()
    up[k] += h
    dn[k] -= h
    ru, _ = _residuals(up, mean, cov, with_jacobian=False, dt=dt)
    rd, _ = _residuals(dn, mean, cov, with_jacobian=False, dt=dt)
    return (ru - rd) / (2 * h)


@pytest.mark.parametrize('theta, dt', [(THETA9[:6], None), (THETA9, None), (THETA15, DT)])
def test_jacobian_equals_finite_differences(theta, dt):
    # the Gauss-Newton Jacobian is that of |x| and of the cross term: exact where the bins
    # have no spread and the cross terms are 0 (the columns of the cross terms are exact
    # anywhere: the residual is linear in them)
    mean = _means()
    zero = np.zeros((5, 3, 3))
    flat = theta.copy()
    if len(flat) >= 9:
        flat[6:9] = 0.0
    _, jac = _residuals(flat, mean, zero, dt=dt)
    for k in range(len(theta)):
        h = 1e-6 * max(1.0, abs(flat[k]))
        np.testing.assert_allclose(jac[:, k], _fd(flat, mean, zero, dt, k, h), rtol=1e-6,
                                   atol=1e-9, err_msg=f'column {k}')
    if len(theta) >= 9:
        cov = _covs()
        _, jac = _residuals(theta, mean, cov, dt=dt)
        for k in (6, 7, 8):
            np.testing.assert_allclose(jac[:, k], _fd(theta, mean, cov, dt, k, 1e-4),
                                       rtol=1e-7, atol=1e-12)


def test_a_bin_at_the_offset_gives_a_finite_residual():
    # a mean exactly at the offset: the norm is held at 1e-9, never a division by zero
    mean = np.array([OFF, OFF + SENS * [0.0, 0.0, 1.0]])
    r, jac = _residuals(np.concatenate([OFF, SENS]), mean, np.zeros((2, 3, 3)))
    assert r[0] == pytest.approx(1e-9 - 1.0, abs=1e-15) and r[1] == pytest.approx(0.0, abs=1e-15)
    assert np.all(np.isfinite(jac))


def test_bin_noise_var_is_window_noise_over_weight_plus_model_noise():
    w = np.array([1.0, 4.0, 100.0])
    np.testing.assert_allclose(bin_noise_var(w), 0.004 ** 2 / w + 0.008 ** 2, rtol=1e-15)
    np.testing.assert_allclose(bin_noise_var(w, 0.01, 0.002), 1e-4 / w + 4e-6, rtol=1e-15)
    np.testing.assert_allclose(bin_noise_var(w, window_noise_g=0.01),
                               1e-4 / w + 0.008 ** 2, rtol=1e-15)
    np.testing.assert_allclose(bin_noise_var(w, model_noise_g=0.0), 0.004 ** 2 / w,
                               rtol=1e-15)
    # an empty bin's weight is held at 1e-9 (a huge but finite variance)
    assert bin_noise_var([0.0])[0] == pytest.approx(0.004 ** 2 / 1e-9 + 0.008 ** 2, rel=1e-12)
    assert bin_noise_var(3)[()] == pytest.approx(0.004 ** 2 / 3 + 0.008 ** 2, rel=1e-15)
    # float32 weights: the variance in float64 all the same
    w32 = np.array([3.0, 7.0], dtype=np.float32)
    got = bin_noise_var(w32)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, 0.004 ** 2 / np.array([3.0, 7.0]) + 0.008 ** 2)


def test_constants_are_the_documented_ones():
    # docs/algorithm.md section 8: sigma_w 4 mg, sigma_m 8 mg, cross terms 0.025 / sqrt 2,
    # a band's own error 12 mg (one 8-bit count at 4 g over sqrt 12), slopes' prior sd
    # 4 mg/degC and 0.06 %/degC, a bin's outlier distance 50 mg
    assert model.WINDOW_NOISE_G == 0.004 and model.MODEL_NOISE_G == 0.008
    assert model.CROSS_AXIS_STD == 0.025 / math.sqrt(2.0)
    count_g = 1.0 / float(np.mean(CalibrationMap.nominal(4.0).sensitivity))
    assert model.BAND_NOISE_G == pytest.approx(count_g / math.sqrt(12.0), abs=0.0006)
    assert model.TEMP_OFFSET_STD_G == 0.004 and model.TEMP_GAIN_STD == 0.0006
    assert gbins.BIN_OUTLIER_G == 0.05
    assert model._AXIS_NAMES == ('x', 'y', 'z')
    assert (model.OFFSETS, model.GAINS, model.CROSS) == ((0, 1, 2), (3, 4, 5), (6, 7, 8))
    assert (model.TEMP_OFFSETS, model.TEMP_GAINS) == ((9, 10, 11), (12, 13, 14))


def _prior():
    return Prior(CalibrationMap(OFF, -SENS), np.array([0.1, 0.2, 0.3]),
                 np.array([0.02, 0.03, 0.04]), 'test')


def test_full_prior_vector_without_and_with_temperature():
    prior = _prior()
    mean, std = _full(prior)
    np.testing.assert_array_equal(mean, np.concatenate([OFF, -SENS, np.zeros(3)]))
    np.testing.assert_allclose(std, np.concatenate([[0.1, 0.2, 0.3] * SENS,
                                                    [0.02, 0.03, 0.04] * SENS,
                                                    [0.025 / math.sqrt(2.0)] * 3]),
                               rtol=1e-15)
    mean15, std15 = _full(prior, temperature=True)
    np.testing.assert_array_equal(mean15, np.concatenate([mean, np.zeros(6)]))
    np.testing.assert_array_equal(std15[:9], std)
    # the offset slopes in raw units per degC (|sensitivity|: a negative one too)
    np.testing.assert_allclose(std15[9:], np.concatenate([0.004 * SENS, [0.0006] * 3]),
                               rtol=1e-15)
    assert _full(prior, temperature=False)[0].shape == (9,)


# --- posterior.py ---------------------------------------------------------------------

def test_as_prior_keeps_overrides_or_builds_from_a_map():
    prior = _prior()
    assert posterior._as_prior(prior) is prior
    same = posterior._as_prior(prior, prior_source='saved')
    assert same.source == 'saved' and same.mean is prior.mean
    np.testing.assert_array_equal(same.offset_std_g, prior.offset_std_g)
    np.testing.assert_array_equal(same.gain_std, prior.gain_std)
    wide = posterior._as_prior(prior, offset_std_g=[0.5, 0.5, 0.5])
    assert wide.source == 'config'
    np.testing.assert_array_equal(wide.offset_std_g, [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(wide.gain_std, prior.gain_std)
    gains = posterior._as_prior(prior, gain_std=0.07, prior_source='cli')
    assert gains.source == 'cli'
    np.testing.assert_array_equal(gains.gain_std, [0.07] * 3)
    np.testing.assert_array_equal(gains.offset_std_g, prior.offset_std_g)
    cal = CalibrationMap(OFF, SENS)
    built = posterior._as_prior(cal, [0.1, 0.1, 0.1], [0.01, 0.01, 0.01], 'x')
    want = prior_for(cal, [0.1, 0.1, 0.1], [0.01, 0.01, 0.01], 'x')
    assert built.source == want.source == 'x'
    np.testing.assert_array_equal(built.std, want.std)
    with pytest.raises(ValueError):
        posterior._as_prior([1, 2, 3])


def test_calibration_error_is_the_mean_absolute_norm_error():
    cal = CalibrationMap(OFF, SENS)
    g = np.array([[1.1, 0.0, 0.0], [0.0, -0.95, 0.0], [0.6, 0.0, 0.8], [0.0, 0.0, 1.0]])
    raw = cal.inverse(g)
    assert posterior.calibration_error(raw, cal) == pytest.approx((0.1 + 0.05) / 4, abs=1e-14)
    assert posterior.calibration_error(raw.reshape(-1), cal) == pytest.approx(0.0375, abs=1e-14)
    assert posterior.calibration_error(np.zeros((0, 3)), cal) == 0.0
    assert isinstance(posterior.calibration_error(np.zeros((0, 3)), cal), float)


def test_bins_error_is_the_weighted_residual_of_each_bin():
    bins = BinSet(2, 10.0)
    cal = CalibrationMap(OFF, SENS)
    g = np.array([[1.1, 0.0, 0.0], [1.1, 0.0, 0.0], [0.0, 0.0, -0.97], [0.0, 0.8, 0.6]])
    raw = cal.inverse(g)
    bins.add_many([0, 0, 5, 9], raw)
    # weights 2, 1, 1; no spread inside a bin: |norm - 1| = 0.1, 0.03, 0
    assert posterior.bins_error(bins, cal) == pytest.approx((2 * 0.1 + 0.03) / 4, abs=1e-13)
    assert posterior.bins_error(BinSet(2), cal) == 0.0
    # 15 values with bin temperatures: each bin at its temperature, the cross terms dropped
    bins.add_temperatures([0, 0, 5, 9], [25.0, 25.0, 30.0, 25.0], 25.0)
    theta = np.concatenate([OFF, SENS, [0.3, 0.3, 0.3], [0.0, 0.0, SENS[2] * 0.01],
                            [0.0, 0.0, 0.0]])
    # bin 5 at dt = 5: z offset + 0.05 g, so its norm is 0.97 + 0.05 = 1.02 -> 0.02
    assert posterior.bins_error(bins, cal, theta) == pytest.approx((0.2 + 0.02) / 4, abs=1e-12)
    # without bin temperatures (or with 9 values) the map's own offsets and gains
    assert posterior.bins_error(bins, cal, theta[:9]) == pytest.approx(0.23 / 4, abs=1e-13)
    bins.temperature = None
    assert posterior.bins_error(bins, cal, theta) == pytest.approx(0.23 / 4, abs=1e-13)
    assert theta[6] == 0.3   # the caller's theta is not changed


def test_bins_error_with_slopes_evaluates_each_bin_at_its_degc_without_cross_terms():
    cal = CalibrationMap(OFF, SENS)
    g = np.array([[0.6, 0.7, 0.3], [-0.5, 0.6, -0.6], [0.3, -0.5, 0.8]])
    g /= np.linalg.norm(g, axis=1)[:, None]
    g *= np.array([1.03, 0.98, 1.01])[:, None]
    raw = cal.inverse(g)
    bins = BinSet(2, 10.0)
    index = [1, 9, 17]
    bins.add_many(index, raw)
    bins.add_temperatures(index, [22.0, 27.0, 31.0], 25.0)
    slopes_a, slopes_c = np.array([0.2, -0.3, 0.25]), np.array([4e-4, -3e-4, 5e-4])
    theta = np.concatenate([OFF, SENS, [0.02, -0.03, 0.04], slopes_a, slopes_c])
    want = []
    for r, dt in zip(raw, (-3.0, 2.0, 6.0)):
        x = (r - OFF - slopes_a * dt) / (SENS * (1.0 + slopes_c * dt))
        want.append(abs(np.linalg.norm(x) - 1.0))
    got = posterior.bins_error(bins, cal, theta)
    assert got == pytest.approx(np.mean(want), rel=1e-12)
    assert got > 0.005


def test_posterior_info_numbers_and_units():
    prior = _prior()
    theta = np.concatenate([OFF, -SENS])
    var = np.array([0.04, 0.09, 0.16, 0.25, 0.36, 0.49]) * np.concatenate([SENS, SENS]) ** 2
    var[1] = (0.2 * SENS[1]) ** 2 * 0.4           # 60 % of the y offset's variance removed
    var[4] = (0.03 * SENS[1]) ** 2 * 0.7          # 30 % of the y gain's
    var[3] = (0.02 * SENS[0]) ** 2 * 0.1
    cov = np.diag(var)
    cov[0, 3] = cov[3, 0] = 0.01
    info = posterior.posterior_info(prior, theta, cov, extra={'k': 1})
    sd = np.sqrt(var)
    assert info['prior_source'] == 'test' and info['k'] == 1
    assert info['prior_offset'] == OFF.tolist() and info['prior_sensitivity'] == (-SENS).tolist()
    assert info['prior_offset_sd_g'] == [0.1, 0.2, 0.3]
    assert info['prior_gain_sd'] == [0.02, 0.03, 0.04]
    np.testing.assert_allclose(info['offset_sd_counts'], sd[:3], rtol=1e-15)
    np.testing.assert_allclose(info['sensitivity_sd_counts'], sd[3:], rtol=1e-15)
    np.testing.assert_allclose(info['offset_sd_g'], sd[:3] / SENS, rtol=1e-15)
    np.testing.assert_allclose(info['gain_sd'], sd[3:] / SENS, rtol=1e-15)
    learned = 1.0 - var / prior.std ** 2
    np.testing.assert_allclose(info['learned'], np.clip(learned, 0.0, 1.0), rtol=1e-12)
    assert info['learned'][1] == pytest.approx(0.6) and info['learned'][4] == pytest.approx(0.3)
    assert info['learned'][0] == 0.0      # more than the prior's variance: clipped to 0
    assert info['covariance'] == cov.tolist()
    assert info['axes'] == {'x': 'gain', 'y': 'offset', 'z': 'prior'}
    both = np.diag(np.concatenate([prior.std[:3], prior.std[3:]]) ** 2 * 0.5)
    both[2, 2] *= 0.5
    both[5, 5] *= 0.5
    axes = posterior.posterior_info(prior, theta, both)['axes']
    assert axes == {'x': 'prior', 'y': 'prior', 'z': 'offset+gain'}
    # a negative variance (round-off) gives sd 0 and learned 1, never a NaN
    neg = cov.copy()
    neg[2, 2] = -1e-12
    info = posterior.posterior_info(prior, theta, neg)
    assert info['offset_sd_counts'][2] == 0.0 and info['learned'][2] == 1.0
    assert 'k' not in posterior.posterior_info(prior, theta, cov, extra={})
