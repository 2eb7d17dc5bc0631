"""core/gravity/streaming.py pinned exactly on constructed windows (issue 30: time in the
streaming learner, fast enough for mutmut).

Windows lie exactly on an axis under the prior, so the filter's arithmetic is known in
closed form: a z-up window's Jacobian is zero for the x and y parameters, and with the
prior's diagonal covariance their variances change only by the random walk, ``q (t - last)``
per second between used windows. The fading bins, the schedule, the EKF update (with its
Huber and consider states) and the held-variance floor are checked against the formulas of
their docstrings.
"""
import math
from collections import namedtuple
from types import SimpleNamespace

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.gravity import streaming as S
from accel_selfcal.core.gravity.bins import BIN_OUTLIER_G, direction_bin_one
from accel_selfcal.core.gravity.model import MODEL_NOISE_G, WINDOW_NOISE_G
from accel_selfcal.core.gravity.streaming import GravityLearner, _FadingBins

Window = namedtuple('Window', 'start samples mean deviation active')
NOMINAL = CalibrationMap.nominal(4.0)
SENS = float(NOMINAL.sensitivity[0])       # 23.27... counts per g, every axis
RATE = 20.0
HOUR_S = 3600.0
W = 20


def _win(start, g=(0.0, 0.0, 1.0), n=W, dev=0.0, active=False, cal=NOMINAL):
    raw = cal.inverse(np.asarray(g, dtype=float)[None])[0]
    return Window(start, np.tile(raw, (n, 1)), raw, dev, active)


def _at(t_s, n=W):
    """The start index of an n-sample window centred at t_s seconds."""
    return int(round(t_s * RATE - 0.5 * n))


def _tight(**kw):
    kw.setdefault('offset_std_g', 0.001)
    kw.setdefault('gain_std', 0.001)
    return GravityLearner(NOMINAL, rate_hz=RATE, **kw)


# -- the random walk: q (t - last) per second, between used windows ---------------------------
def test_constants_and_process_noise():
    assert (S.DRIFT_OFFSET_G, S.DRIFT_GAIN, S.INNOVATION_GATE) == (0.02, 0.003, 3.0)
    lrn = _tight()
    np.testing.assert_allclose(lrn._q[:3], (0.02 * SENS) ** 2 / 3600.0, rtol=1e-12)
    np.testing.assert_allclose(lrn._q[3:], (0.003 * SENS) ** 2 / 3600.0, rtol=1e-12)
    assert lrn._q_res == pytest.approx((0.02 ** 2 + 0.003 ** 2) / 3600.0, rel=1e-12)
    assert lrn.memory_s == pytest.approx(WINDOW_NOISE_G ** 2 / lrn._q_res, rel=1e-12)
    assert lrn._q_on is True
    still = _tight(drift_offset_g=0.0, drift_gain=0.0)
    assert still._q_on is False and math.isinf(still.memory_s)
    assert _tight(drift_offset_g=0.0)._q_on is True
    assert _tight(drift_gain=0.0)._q_on is True
    assert _tight(memory_s=60).memory_s == 60.0


def test_offset_sd_after_an_hour_gap_is_sqrt_of_prior_plus_q_dt():
    """Two z-up windows an hour apart: the x and y offset sd are sqrt(0.001^2 + 0.02^2 *
    1 h) g exactly; the gains' alike with 0.003 per sqrt(h)."""
    lrn = _tight()
    lrn.on_window(_win(_at(10.0)))
    q = lrn.quality()
    np.testing.assert_allclose(q['offset_sd_g'][:2], 0.001, rtol=1e-9)
    lrn.on_window(_win(_at(10.0 + HOUR_S)))
    q = lrn.quality()
    assert lrn.counts['used'] == 2 and lrn.counts['refits'] == 0
    want = math.sqrt(0.001 ** 2 + 0.02 ** 2)
    np.testing.assert_allclose(q['offset_sd_g'][:2], want, rtol=1e-9)
    np.testing.assert_allclose(q['gain_sd'][:2], math.sqrt(0.001 ** 2 + 0.003 ** 2),
                               rtol=1e-9)
    assert lrn._last_t == pytest.approx(10.0 + HOUR_S) and lrn._first_t == pytest.approx(10.0)


def test_uneven_windows_add_the_time_since_the_last_window():
    """Windows of 20, 20 and 40 samples at 0 h, 1 h and 3 h: the variance gains q * 3 h,
    each step its own gap (not the time since the first window, not one step per window);
    a window's time is its centre, (start + n/2) / rate."""
    lrn = _tight()
    lrn.on_window(_win(0))                                  # t = 0.5 s
    lrn.on_window(_win(int(HOUR_S * RATE)))                 # t = 3600.5 s
    lrn.on_window(_win(int(3 * HOUR_S * RATE), n=40))       # t = 10801 s
    assert lrn._first_t == 0.5 and lrn._last_t == 10801.0
    var = np.array(lrn._cov)[[0, 1], [0, 1]]
    want = (0.001 * SENS) ** 2 + lrn._q[0] * (10801.0 - 0.5)
    np.testing.assert_allclose(var, want, rtol=1e-12)


def test_back_to_back_windows_add_one_window_of_walk_and_a_stale_stamp_none():
    lrn = _tight()
    lrn.on_window(_win(0))
    lrn.on_window(_win(W))                                  # 1 s later
    base = (0.001 * SENS) ** 2
    assert lrn._cov[0, 0] == pytest.approx(base + lrn._q[0] * 1.0, rel=1e-12)
    lrn.on_window(_win(0))                                  # back in time: no walk
    assert lrn._cov[0, 0] == pytest.approx(base + lrn._q[0] * 1.0, rel=1e-12)
    assert lrn._last_t == 0.5
    still = _tight(drift_offset_g=0.0, drift_gain=0.0)
    still.on_window(_win(0))
    still.on_window(_win(int(HOUR_S * RATE)))
    assert still._cov[0, 0] == pytest.approx(base, rel=1e-12)


def test_rate_turns_samples_into_seconds():
    lrn = GravityLearner(NOMINAL, rate_hz=50.0, offset_std_g=0.001, gain_std=0.001)
    lrn.on_window(_win(0))
    lrn.on_window(_win(50 * 3600))
    assert lrn._last_t - lrn._first_t == pytest.approx(3600.0)
    assert lrn._cov[0, 0] == pytest.approx((0.001 * SENS) ** 2 + lrn._q[0] * 3600.0,
                                           rel=1e-12)


def test_a_change_of_rate_counts_time_on_from_where_it_came():
    """An hour at 20 Hz (72 000 samples), then 100 Hz: the next hour is 360 000 samples
    more; the walk grows by the seconds, not by the samples at either rate."""
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, offset_std_g=0.001, gain_std=0.001)
    lrn.on_window(_win(0))
    lrn.set_rate(100.0, int(RATE * 3600))
    assert lrn._clock == (3600.0, 72000) and lrn.rate_hz == 100.0
    lrn.on_window(_win(72000 + 360000 - W // 2, n=W))
    assert lrn._last_t - lrn._first_t == pytest.approx(2 * 3600.0 - 0.5 * W / RATE)
    lrn.set_rate(100.0, 10**9)                       # the same rate: nothing moves
    assert lrn._clock == (3600.0, 72000)
    lrn.set_rate(50, 432000)                         # an int rate: seconds still exact
    assert lrn._clock == (7200.0, 432000) and lrn.rate_hz == 50.0
    assert type(lrn.rate_hz) is float
    for bad in (0.0, -20.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='rate_hz must be positive'):
            lrn.set_rate(bad, 0)
    state = lrn.get_state()
    assert state['clock'] == [7200.0, 432000, 50.0]
    back = GravityLearner(NOMINAL, rate_hz=RATE, offset_std_g=0.001, gain_std=0.001)
    back.set_state(state)
    assert back._clock == (7200.0, 432000) and back.rate_hz == 50.0
    assert back.get_state() == state
    old = {k: v for k, v in state.items() if k != 'clock'}   # saved before: from 0 at 20
    again = GravityLearner(NOMINAL, rate_hz=RATE)
    again.set_state(old)
    assert again._clock == (0.0, 0) and again.rate_hz == RATE
    for clock in ([math.nan, 0, 20.0], [0.0, -1, 20.0], [0.0, 0, 0.0], [0.0, 0, math.inf],
                  [0.0, 0]):
        with pytest.raises(StateError, match='bad gravity learner state'):
            GravityLearner(NOMINAL, rate_hz=RATE).set_state(dict(state, clock=clock))


def test_a_slow_rate_is_a_rate():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.set_rate(0.5, 100)                       # a sample every 2 s: still a rate
    assert lrn.rate_hz == 0.5 and lrn._clock == (5.0, 100)
    state = lrn.get_state()
    back = GravityLearner(NOMINAL, rate_hz=RATE)
    back.set_state(state)
    assert back.rate_hz == 0.5


def test_a_saved_temperature_outside_what_a_sensor_reads_is_a_bad_state():
    """Each saved temperature is range-checked: the running mean, the reference of the
    slopes, the last; a state with no window counted yet (sum count 0) still loads."""
    state = _learned().get_state()
    temp = state['temperature']
    assert temp['sum'][1] > 0 and temp['slopes'] is None
    good = GravityLearner(NOMINAL, rate_hz=RATE)
    good.set_state(state)
    for bad in (dict(temp, sum=[250.0 * temp['sum'][1], temp['sum'][1]]),   # mean 250 degC
                dict(temp, slopes=[[0.0] * 3, [0.0] * 3, 300.0]),            # reference
                dict(temp, last=-150.0)):
        with pytest.raises(StateError, match='bad gravity learner state'):
            GravityLearner(NOMINAL, rate_hz=RATE).set_state(dict(state, temperature=bad))
    ok = dict(temp, slopes=[[0.001] * 3, [0.0001] * 3, 25.0])
    GravityLearner(NOMINAL, rate_hz=RATE).set_state(dict(state, temperature=ok))
    empty = dict(temp, sum=[0.0, 0])                                   # no division by 0
    GravityLearner(NOMINAL, rate_hz=RATE).set_state(dict(state, temperature=empty))


def test_prior_widens_by_the_walk_since_the_first_window():
    lrn = _tight()
    assert lrn._prior_now(100.0) is lrn.prior            # no window yet
    lrn.on_window(_win(_at(100.0)))
    assert lrn._prior_now(100.0) is lrn.prior
    assert lrn._prior_now(50.0) is lrn.prior
    p = lrn._prior_now(100.0 + 4 * HOUR_S)
    np.testing.assert_allclose(p.offset_std_g, math.sqrt(1e-6 + 0.02 ** 2 * 4), rtol=1e-12)
    np.testing.assert_allclose(p.gain_std, math.sqrt(1e-6 + 0.003 ** 2 * 4), rtol=1e-12)
    assert p.mean is lrn.prior.mean and p.source == lrn.prior.source
    still = _tight(drift_offset_g=0.0, drift_gain=0.0)
    still.on_window(_win(0))
    assert still._prior_now(HOUR_S) is still.prior


# -- the fading bins ---------------------------------------------------------------------------
def test_fading_bin_forgets_with_time_and_down_weights_outliers():
    fb = _FadingBins(6, 1.0, 10.0)
    fb.add(5, [0.0, 0.0, 1.0], 0.0)
    assert fb.bins.weight[5] == 1.0 and fb.last[5] == 0.0 and fb.bins.count[5] == 1
    np.testing.assert_array_equal(fb.bins.mean[5], [0.0, 0.0, 1.0])
    assert fb.weight_now(5, 10.0) == pytest.approx(math.exp(-1.0), rel=1e-12)
    assert fb.weight_now(5, -3.0) == 1.0                  # before its visit: as it was
    assert fb.weight_now(4, 10.0) == 0.0
    fb.add(5, [0.0, 0.0, 3.0], 10.0)                      # 2 away: Huber weight 1/2
    keep = math.exp(-1.0)
    total = keep + 0.5
    assert fb.bins.weight[5] == pytest.approx(total, rel=1e-12)
    z = 1.0 + 0.5 / total * 2.0
    np.testing.assert_allclose(fb.bins.mean[5], [0.0, 0.0, z], rtol=1e-12)
    m2 = np.zeros((3, 3))
    m2[2, 2] = 0.5 * 2.0 * (3.0 - z)
    np.testing.assert_allclose(fb.bins.m2[5], m2, rtol=1e-12, atol=1e-15)
    assert fb.bins.count[5] == 2 and fb.last[5] == 10.0
    # a third, near (0.5 away: full weight), later: the scatter fades too
    fb.add(5, [0.0, 0.5, z], 30.0)
    k2 = math.exp(-2.0)
    t2 = total * k2 + 1.0
    assert fb.bins.weight[5] == pytest.approx(t2, rel=1e-12)
    y = 0.5 / t2
    np.testing.assert_allclose(fb.bins.mean[5], [0.0, y, z], rtol=1e-12)
    assert fb.bins.m2[5][2, 2] == pytest.approx(m2[2, 2] * k2, rel=1e-12)
    assert fb.bins.m2[5][1, 1] == pytest.approx(0.5 * (0.5 - y), rel=1e-12)


def test_fading_bin_at_the_same_time_or_without_forgetting_keeps_everything():
    for tau, t in ((10.0, 0.0), (math.inf, 1e6), (10.0, -5.0)):
        fb = _FadingBins(6, 1.0, tau)
        fb.add(0, [1.0, 0.0, 0.0], 0.0)
        fb.add(0, [1.5, 0.0, 0.0], t)
        assert fb.bins.weight[0] == 2.0, tau
        np.testing.assert_allclose(fb.bins.mean[0], [1.25, 0.0, 0.0], rtol=1e-12)
        assert fb.bins.m2[0][0, 0] == pytest.approx(0.125, rel=1e-12)
        assert fb.weight_now(0, t + 1e6) == (2.0 if math.isinf(tau) else
                                             pytest.approx(2.0 * math.exp(-(1e6 + max(t, 0))
                                                                          / tau)))
    fb = _FadingBins(6, 1.0, 10.0)
    fb.add(0, [1.0, 0.0, 0.0], 0.0)
    fb.add(0, [1.0 + 1.0, 0.0, 0.0], 0.0)                  # exactly the outlier scale away
    assert fb.bins.weight[0] == 2.0


def test_for_fit_adds_the_walk_since_each_bin_was_seen():
    fb = _FadingBins(6, 1.0, math.inf)
    fb.add(0, [1.0, 0.0, 0.0], 0.0)
    fb.add(0, [1.0, 0.2, 0.0], 0.0)
    fb.add(9, [0.0, 1.0, 0.0], 50.0)
    fb.add(9, [0.0, 1.0, 0.2], 50.0)
    q = 1e-7
    out = fb.for_fit(100.0, q)
    extra0 = q * 100.0 / WINDOW_NOISE_G ** 2
    extra9 = q * 50.0 / WINDOW_NOISE_G ** 2
    n0, n9 = 1.0 / (0.5 + extra0), 1.0 / (0.5 + extra9)
    np.testing.assert_allclose(out.weight[[0, 9]], [n0, n9], rtol=1e-12)
    np.testing.assert_allclose(out.m2[0], fb.bins.m2[0] * n0 / 2.0, rtol=1e-12)
    np.testing.assert_allclose(out.m2[9], fb.bins.m2[9] * n9 / 2.0, rtol=1e-12)
    np.testing.assert_array_equal(out.mean, fb.bins.mean)
    np.testing.assert_array_equal(out.count, fb.bins.count)
    assert out.bins_per_face == 6 and out.outlier_scale == 1.0
    assert fb.bins.weight[0] == 2.0                        # the learner's bins untouched
    early = fb.for_fit(20.0, q)                            # bin 9 is seen after t: none
    assert early.weight[9] == 2.0
    same = fb.for_fit(100.0, 0.0)
    np.testing.assert_array_equal(same.weight, fb.bins.weight)
    same.weight[0] = 7.0
    same.m2[0] += 1.0
    assert fb.bins.weight[0] == 2.0 and fb.bins.m2[0][0, 0] == 0.0


def test_fading_bins_round_trip_and_refuse_bad_times():
    fb = _FadingBins(6, 1.0, 10.0)
    fb.add(3, [1.0, 0.0, 0.0], 5.0)
    fb.add(40, [0.0, 1.0, 0.0], 7.0)
    data = fb.to_dict()
    assert data['last'] == [5.0, 7.0]
    back = _FadingBins(6, 1.0, 10.0)
    back.load(data)
    np.testing.assert_array_equal(back.last, fb.last)
    np.testing.assert_array_equal(back.bins.weight, fb.bins.weight)
    nested = _FadingBins(6, 1.0, 10.0)
    nested.load(dict(data, last=[[5], [7]]))                # any shape of one per bin
    np.testing.assert_array_equal(nested.last, fb.last)
    assert nested.last.dtype == np.float64
    with pytest.raises(ValueError, match='bins_per_face'):
        _FadingBins(5, 1.0, 10.0).load(data)
    with pytest.raises(ValueError, match='one per bin'):
        back.load(dict(data, last=[5.0]))
    with pytest.raises(ValueError, match='finite'):
        back.load(dict(data, last=[5.0, float('nan')]))


def test_the_learners_bins_fade_with_its_clock():
    """Two windows into one bin memory_s apart: the first weighs 1/e at the second."""
    lrn = _tight()
    lrn.on_window(_win(0))
    lrn.on_window(_win(int(lrn.memory_s * RATE)))
    k = direction_bin_one(0.0, 0.0, 1.0, 6)
    dt = (int(lrn.memory_s * RATE)) / RATE
    assert lrn._bins.bins.weight[k] == pytest.approx(1.0 + math.exp(-dt / lrn.memory_s),
                                                     rel=1e-12)
    assert lrn._bins.tau_s == lrn.memory_s
    assert lrn._bins.bins.outlier_scale == pytest.approx(BIN_OUTLIER_G * SENS, rel=1e-12)
    assert lrn.quality()['bins'] == 1


# -- the measurement and the EKF update ---------------------------------------------------------
def test_measurement_var_is_the_windows_share_of_its_bins_information():
    sw2, sm2 = WINDOW_NOISE_G ** 2, MODEL_NOISE_G ** 2
    assert S.GravityLearner._measurement_var(0.0) == pytest.approx(sw2 + sm2, rel=1e-12)
    for n in (1.0, 2.5, 10.0):
        gain = 1.0 / (sw2 / (n + 1.0) + sm2) - 1.0 / (sw2 / n + sm2)
        assert S.GravityLearner._measurement_var(n) == pytest.approx(1.0 / gain, rel=1e-12)
    assert S.GravityLearner._measurement_var(1e30) == 1e12


def _ekf(theta, cov, vec, var, consider=()):
    x = (np.asarray(vec) - theta[:3]) / theta[3:]
    norm = np.linalg.norm(x)
    h = np.concatenate([-x / (norm * theta[3:]), -x * x / (norm * theta[3:])])
    ph = cov @ h
    s = var + h @ ph
    innov = 1.0 - norm
    z = abs(innov) / math.sqrt(s)
    if z > 3.0 and abs(innov) > 0.02:
        s *= z / 3.0
    k = ph / s
    kk = k.copy()
    kk[list(consider)] = 0.0
    new_cov = cov - np.outer(ph, ph) / s
    for i in consider:
        new_cov[i, i] = cov[i, i]
    return theta + kk * innov, new_cov, z


@pytest.mark.parametrize('g, tight, outlier', [((0.3, -0.4, 0.9), 1.0, False),
                                               ((0.3, -0.4, 0.85), 1.0, False),
                                               ((0.0, 0.8, 0.4), 1e-4, True),
                                               ((0.0, 0.6, 0.8 + 1e-3), 1e-8, False)])
def test_update_is_the_ekf_of_the_windows_norm(g, tight, outlier):
    """The last: z far past the gate but the innovation below 0.02 g: not an outlier."""
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 6))
    cov = tight * (np.diag(lrn.prior.std ** 2) + 0.01 * (a @ a.T))
    lrn._cov = cov.copy()
    vec = NOMINAL.inverse(np.array([g]))[0].tolist()
    var = 1e-4 * tight
    theta, want_cov, want_z = _ekf(lrn._theta.copy(), cov, vec, var)
    z = lrn._update(vec, var)
    assert z == pytest.approx(want_z, rel=1e-12)
    assert (z > 3.0) == (outlier or tight < 1e-5)
    assert lrn.counts['outliers'] == int(outlier)
    np.testing.assert_allclose(lrn._theta, theta, rtol=1e-12)
    np.testing.assert_allclose(lrn._theta_list, theta.tolist(), rtol=1e-12)
    np.testing.assert_allclose(lrn._cov, want_cov, rtol=1e-9, atol=1e-12)


def test_update_holds_consider_states():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    cov = np.diag(lrn.prior.std ** 2) + 0.01 * (a @ a.T)
    lrn._cov = cov.copy()
    lrn._consider = (0, 4)
    vec = NOMINAL.inverse(np.array([[0.3, -0.4, 0.9]]))[0].tolist()
    theta, want_cov, _ = _ekf(lrn._theta.copy(), cov, vec, 1e-4, consider=(0, 4))
    lrn._update(vec, 1e-4)
    np.testing.assert_allclose(lrn._theta, theta, rtol=1e-12)
    assert lrn._theta[0] == 128.0 and lrn._theta[4] == SENS
    np.testing.assert_allclose(lrn._cov, want_cov, rtol=1e-9, atol=1e-12)


def test_update_refuses_a_sign_flip_and_marks_the_map():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn._cov = np.diag([1.0, 1.0, 1.0, 1e6, 1e6, 1e6])
    before = lrn._theta.copy()
    vec = NOMINAL.inverse(np.array([[0.0, 0.0, 1.4]]))[0].tolist()
    lrn._update(vec, 1e-12)
    assert lrn._theta[5] * SENS > 0 or np.array_equal(lrn._theta, before)
    # a map moved by more than 0.1 mg is rebuilt; by less it is kept
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0))
    cal = lrn.calibration()
    assert lrn.calibration() is cal
    lrn._update(NOMINAL.inverse(np.array([[0.0, 0.0, 1.0 + 1e-7]]))[0].tolist(), 1e-4)
    assert lrn.calibration() is cal
    lrn._update(NOMINAL.inverse(np.array([[0.0, 0.0, 1.05]]))[0].tolist(), 1e-4)
    assert lrn.calibration() is not cal


# -- on_window's counters and gates --------------------------------------------------------------
def test_on_window_counts_and_gates():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0, active=True))
    lrn.on_window(Window(0, np.zeros((20, 2)), None, 0.0, False))
    lrn.on_window(Window(0, np.zeros((0, 3)), None, 0.0, False))
    bad = np.tile(NOMINAL.inverse(np.array([[0.0, 0.0, 1.0]])), (20, 1))
    bad[3, 1] = np.nan
    lrn.on_window(Window(0, bad, None, 0.0, False))
    lrn.on_window(Window(0, np.zeros(20), None, 0.0, False))
    lrn.on_window(_win(0, dev=0.06 * SENS))                 # at the motion limit: out
    lrn.on_window(_win(0, g=(0.0, 0.0, 1.5)))               # on the band's edge: out
    lrn.on_window(_win(0, g=(0.0, 0.0, 0.5)))
    c = lrn.counts
    assert (c['windows'], c['passive'], c['rejected_bad'], c['rejected_motion'],
            c['rejected_norm'], c['used']) == (8, 7, 4, 1, 2, 0)
    assert lrn.calibration() is None
    lrn.on_window(Window(0, np.tile(NOMINAL.inverse(np.array([[0.0, 0.0, 1.0]])),
                                    (20, 1)).astype(np.int64), None, 0.059 * SENS, False))
    assert lrn.counts['used'] == 1 and lrn.counts['windows'] == 9
    for g in ((0.0, 0.0, 1.49), (0.0, 0.0, 0.51)):
        inside = GravityLearner(NOMINAL, rate_hz=RATE)
        inside.on_window(_win(0, g=g))
        assert inside.counts['used'] == 1, g
    anyway = GravityLearner(NOMINAL, rate_hz=RATE, max_deviation_g=None)
    anyway.on_window(_win(0, dev=10.0 * SENS))
    assert anyway.counts['used'] == 1
    med = GravityLearner(NOMINAL, rate_hz=RATE, statistic='median')
    samples = np.tile(NOMINAL.inverse(np.array([[0.0, 0.0, 1.0]])), (21, 1))
    samples[:10, 0] += 1.0
    med.on_window(Window(0, samples, None, 0.0, False))
    np.testing.assert_allclose(med._recent_vectors(), samples[10:11])


def test_noise_g_and_recent_windows():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, recent_windows=2)
    np.testing.assert_allclose(lrn.noise_g(), math.sqrt(1.0 / 12.0) / SENS, rtol=1e-12)
    lrn.on_window(_win(0, dev=0.0))
    np.testing.assert_allclose(lrn.noise_g(), math.sqrt(1.0 / 12.0) / SENS, rtol=1e-12)
    lrn.on_window(_win(20, dev=0.2))
    lrn.on_window(_win(40, g=(0.0, 1.0, 0.0), dev=0.4))
    sens = np.abs(lrn._theta[3:])
    np.testing.assert_allclose(lrn.noise_g(), math.sqrt(math.pi / 2) * 0.6 / 3 / sens,
                               rtol=1e-12)
    rec = lrn._recent_vectors()
    assert rec.shape == (2, 3)
    np.testing.assert_allclose(sorted(rec[:, 1]), [128.0, 128.0 + SENS], rtol=1e-12)
    assert lrn.quality()['recent_windows'] == 2
    assert lrn._recent_pos == 1


def test_quality_calls_most_windows_outliers_a_contradiction():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0))
    assert lrn.quality()['accepted'] is True
    lrn.counts.update(used=32, outliers=17)
    q = lrn.quality()
    assert q['accepted'] is False and 'outliers' in q['reason']
    lrn.counts.update(used=32, outliers=16)
    assert lrn.quality()['accepted'] is True and 'reason' not in lrn.quality()
    lrn.counts.update(used=31, outliers=31)
    assert lrn.quality()['accepted'] is True
    lrn._reason = 'gravity: because'
    q = lrn.quality()
    assert q['accepted'] is False and q['reason'] == 'gravity: because'
    assert q['memory_s'] == lrn.memory_s and q['prior_source'] == lrn.prior.source
    assert q['used'] == 31


# -- the schedule and the refits --------------------------------------------------------------
def test_schedule_doubles_then_steps():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    assert (S.FIRST_REFIT_WINDOWS, S.FULL_REFIT_EARLY, S.FULL_REFIT_WINDOWS,
            S.QUICK_REFIT_WINDOWS, S.REFIT_MIN_GAP) == (4, 256, 2048, 128, 16)
    seen = []
    for used in (4, 8, 100, 200, 255, 256, 300):
        lrn.counts['used'] = used
        lrn._refit_wanted = lrn._full_wanted = True
        lrn._schedule(True)
        seen.append((lrn._next_full, lrn._next_refit))
        assert lrn._last_refit == used and lrn._last_full == used
        assert not lrn._refit_wanted and not lrn._full_wanted
    assert seen == [(8, 8), (16, 16), (200, 200), (256, 256), (256, 256), (2304, 384),
                    (2348, 428)]
    lrn.counts['used'] = 1
    lrn._schedule(True)
    assert lrn._next_full == 2
    lrn.counts['used'] = 400
    lrn._full_wanted = True
    lrn._schedule(False)
    assert lrn._next_refit == 2                            # never past the next full one
    lrn._next_full = 1000
    lrn._schedule(False)
    assert lrn._next_refit == 528 and lrn._next_full == 1000 and lrn._full_wanted
    assert lrn._last_full == 1 and lrn._last_refit == 400


def test_first_refits_come_at_four_and_eight_windows():
    rng = np.random.default_rng(1)
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    v = rng.normal(size=(9, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    fulls = []
    for k, g in enumerate(v):
        lrn.on_window(_win(k * W, g=g))
        fulls.append(lrn.counts['refits'])
    assert fulls[:4] == [0, 0, 0, 1] and fulls[7] == 2
    assert lrn._next_full == 16
    assert lrn.calibration().info['accepted'] is True
    assert lrn._chosen in S.MODELS


def test_refit_refused_keeps_the_filter_and_says_why():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, offset_std_g=0.01, gain_std=0.01,
                         drift_offset_g=0.0, drift_gain=0.0)
    far = CalibrationMap(NOMINAL.offset + 0.3 * SENS, NOMINAL.sensitivity)
    dirs = np.vstack([np.eye(3), -np.eye(3)])
    for k, g in enumerate(dirs[:3]):
        lrn.on_window(_win(k * W, g=g, cal=far))
    theta = lrn._theta.copy()
    lrn.refit()
    assert lrn.counts['refits_refused'] >= 1
    q = lrn.quality()
    assert q['accepted'] is False and q['reason'].startswith('gravity: ')
    np.testing.assert_array_equal(lrn._theta, theta)
    empty = GravityLearner(NOMINAL, rate_hz=RATE)
    empty.refit()
    empty._quick_refit()
    assert empty.counts['refits'] == 0 and empty.counts['quick_refits'] == 0
    assert empty._next_full == 1


def test_held_offset_keeps_its_floor_plus_the_walk_since():
    """A profiled (held) offset after a quick refit keeps at least its last full
    posterior's variance plus q (t - t_held), its correlations unchanged."""
    rng = np.random.default_rng(4)
    v = rng.normal(size=(12, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)

    def run(held_var, held_t):
        lrn = GravityLearner(NOMINAL, rate_hz=RATE)
        for k, g in enumerate(v):
            lrn.on_window(_win(k * W, g=g))
        lrn._held, lrn._held_var, lrn._held_t = 0, held_var, held_t
        lrn._consider = (0,)
        lrn._quick_refit()
        return lrn

    free = run(0.0, 1e9)                         # no floor
    t = free._last_t
    base = free._cov[0, 0]
    floored = run(4.0 * base, t - 100.0)
    want = 4.0 * base + floored._q[0] * 100.0
    assert floored._cov[0, 0] == pytest.approx(want, rel=1e-9)
    d_free, d_floor = np.sqrt(np.diag(free._cov)), np.sqrt(np.diag(floored._cov))
    np.testing.assert_allclose(floored._cov / np.outer(d_floor, d_floor),
                               free._cov / np.outer(d_free, d_free), atol=1e-9)
    np.testing.assert_allclose(floored._cov[1:, 1:], free._cov[1:, 1:], rtol=1e-9)
    np.testing.assert_array_equal(floored._theta, free._theta)
    assert free._theta[0] == run(0.0, 1e9)._theta[0]
    below = run(0.25 * base, t)                   # the posterior is above the floor
    assert below._cov[0, 0] == pytest.approx(base, rel=1e-9)
    now = run(2.0 * base, t)                      # held at this very time: no walk
    assert now._cov[0, 0] == pytest.approx(2.0 * base, rel=1e-12)
    later = run(2.0 * base, t + 50.0)             # a stamp after t: no negative walk
    assert later._cov[0, 0] == pytest.approx(2.0 * base, rel=1e-12)
    assert floored.counts['quick_refits'] == free.counts['quick_refits']


# -- temperature --------------------------------------------------------------------------------
def test_temperature_bands_and_reference():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    with pytest.raises(ValueError, match='finite'):
        lrn.set_temperature(float('nan'))
    lrn.set_temperature(25.3)
    assert lrn.temperature == 25.3
    lrn.on_window(_win(0))
    tb = lrn._temp_bins
    assert tb.bands == S.STREAM_BANDS == 48
    assert tb.outlier_scale == pytest.approx(BIN_OUTLIER_G * SENS, rel=1e-12)
    np.testing.assert_array_equal(tb.temperature, np.zeros(tb.capacity))
    assert lrn._temp_base == 25 - 24
    k = direction_bin_one(0.0, 0.0, 1.0, 6)
    assert tb.count[k * 48 + 24] == 1 and lrn._temp_t[k * 48 + 24] == 25.3
    lrn.on_window(_win(20), temperature=[25.0, 26.0])      # the mean: 25.5, same band
    assert lrn._temp_t[k * 48 + 24] == pytest.approx(25.4, rel=1e-12)
    lrn.on_window(_win(40), temperature=90.0)             # past the top: the last band
    lrn.on_window(_win(60), temperature=-40.0)            # below: the first
    assert tb.count[k * 48 + 47] == 1 and tb.count[k * 48] == 1
    lrn.on_window(_win(70), temperature=49.0)             # band 48: the last, 47
    assert tb.count[k * 48 + 47] == 2 and tb.count[(k + 1) * 48] == 0
    lrn.on_window(_win(75), temperature=48.99)            # band 47 itself
    assert tb.count[k * 48 + 47] == 3
    assert lrn._temp_sum == [pytest.approx(25.3 + 25.5 + 90.0 - 40.0 + 49.0 + 48.99), 6]
    assert lrn._temp_last == 48.99
    with pytest.raises(ValueError, match='finite'):
        lrn.on_window(_win(80), temperature=[])
    with pytest.raises(ValueError, match='finite'):
        lrn.on_window(_win(80), temperature=[1.0, float('inf')])
    lrn.set_temperature(None)
    assert lrn.temperature is None


def test_follow_temperature_moves_the_map_by_the_slopes():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    a = np.array([0.1, -0.2, 0.3])
    c = np.array([1e-3, -2e-3, 5e-4])
    lrn._slopes = (a, c, 20.0)
    lrn._slope_sd = np.array([0.01, 0.02, 0.03, 1e-4, 2e-4, 3e-4])
    cov = lrn._cov.copy()
    lrn._follow_temperature(3.0)
    np.testing.assert_allclose(lrn._theta[:3], 128.0 + 3.0 * a, rtol=1e-12)
    np.testing.assert_allclose(lrn._theta[3:], SENS * (1.0 + 3.0 * c), rtol=1e-12)
    add = np.concatenate([lrn._slope_sd[:3] ** 2,
                          (lrn._theta[3:] * lrn._slope_sd[3:]) ** 2]) * 9.0
    np.testing.assert_allclose(np.diag(lrn._cov), np.diag(cov) + add, rtol=1e-12)
    cal = lrn._posterior_map()                             # rebuilt at the moved map
    np.testing.assert_allclose(cal.offset, 128.0 + 3.0 * a, rtol=1e-12)
    now = lrn._theta.copy()
    np.testing.assert_array_equal(lrn._at_reference(20.0)[:6], now)   # no window yet
    lrn._temp_last = 23.0
    back = lrn._at_reference(20.0)
    np.testing.assert_allclose(back[:6], [128.0] * 3 + [SENS] * 3, rtol=1e-12)
    np.testing.assert_array_equal(back[9:12], a)
    np.testing.assert_array_equal(back[12:15], c)
    assert back.size == 15
    lrn._slope_sd = None
    theta = lrn._theta.copy()
    lrn._follow_temperature(-1e6)                          # would flip the gains: refused
    np.testing.assert_array_equal(lrn._theta, theta)
    # on_window follows a temperature change before it learns
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0), temperature=20.0)
    lrn._slopes, lrn._slope_sd = (a, c, 20.0), None
    lrn._update = lambda vec, var: 0.0
    lrn.on_window(_win(20), temperature=20.0)              # no change: not moved
    np.testing.assert_array_equal(lrn._theta[:3], 128.0)
    lrn.on_window(_win(40), temperature=21.0)
    np.testing.assert_allclose(lrn._theta[:3], 128.0 + a, rtol=1e-12)
    np.testing.assert_allclose(lrn._theta[3:], SENS * (1.0 + c), rtol=1e-12)


# -- construction, configuration and state --------------------------------------------------------
def test_constructor_refuses_bad_settings():
    for kw, msg in ((dict(recent_windows=0), 'recent_windows'),
                    (dict(drift_offset_g=-0.01), 'drift_offset_g'),
                    (dict(drift_gain=float('inf')), 'drift_gain'),
                    (dict(rate_hz=0.0), 'rate_hz'), (dict(rate_hz=float('nan')), 'rate_hz'),
                    (dict(bins_per_face=0), 'bins_per_face'),
                    (dict(bins_per_face=17), 'bins_per_face'),
                    (dict(memory_s=0.0), 'memory_s'), (dict(model='nonsense'), ''),
                    (dict(statistic='mode'), '')):
        with pytest.raises(ValueError, match=msg):
            GravityLearner(NOMINAL, **kw)
    ok = GravityLearner(NOMINAL, bins_per_face=16, recent_windows=1, drift_offset_g=0.0)
    assert ok.bins_per_face == 16 and ok.recent_windows == 1


def test_from_config_reads_the_drift_and_rate():
    cfg = SimpleNamespace(offset_std_g=0.05, gain_std=None, drift_offset_g=None,
                          drift_gain=0.01, rate_hz=50.0, gravity_model='offset+gain')
    lrn = GravityLearner.from_config(cfg, NOMINAL)
    assert lrn.drift_offset_g == 0.02 and lrn.drift_gain == 0.01 and lrn.rate_hz == 50.0
    assert lrn.model == 'offset+gain'
    np.testing.assert_allclose(lrn.prior.offset_std_g, 0.05)
    np.testing.assert_allclose(lrn.prior.gain_std, 0.04)
    cfg = SimpleNamespace(offset_std_g=None, gain_std=0.02, drift_offset_g=0.05,
                          drift_gain=None, rate_hz=None, gravity_model=None)
    lrn = GravityLearner.from_config(cfg, NOMINAL)
    assert (lrn.drift_offset_g, lrn.drift_gain, lrn.rate_hz, lrn.model) == \
        (0.05, 0.003, 20.0, 'auto')
    np.testing.assert_allclose(lrn.prior.offset_std_g, 0.275)
    np.testing.assert_allclose(lrn.prior.gain_std, 0.02)
    bare = GravityLearner.from_config(SimpleNamespace(), NOMINAL)
    assert (bare.drift_offset_g, bare.drift_gain, bare.rate_hz, bare.model) == \
        (0.02, 0.003, 20.0, 'auto')


def _learned():
    rng = np.random.default_rng(6)
    v = rng.normal(size=(10, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    for k, g in enumerate(v):
        lrn.on_window(_win(k * W, g=g, dev=0.1), temperature=20.0 + 0.1 * k)
    lrn.quality()                                          # the map snapshot
    return lrn


def test_state_round_trip_is_exact():
    lrn = _learned()
    lrn._held, lrn._held_var, lrn._held_t = 1, 0.5, 3.0
    state = lrn.get_state()
    assert state['version'] == 4 and state['kind'] == 'gravity'
    back = GravityLearner(NOMINAL, rate_hz=RATE)
    back.set_state(state)
    assert back.get_state() == state
    assert back.quality() == lrn.quality()
    assert back._held == 1 and 1 in back._consider
    assert back._consider == tuple(sorted({1} | set(back._fixed)))
    old = dict(state, version=3)
    GravityLearner(NOMINAL, rate_hz=RATE).set_state(old)
    fresh = GravityLearner(NOMINAL, rate_hz=RATE).get_state()
    assert fresh['map'] is None and fresh['temperature'] == {'now': None}


@pytest.mark.parametrize('change', [
    dict(version=5), dict(version=2), dict(kind='median'), dict(model='bogus'),
    dict(held=3), dict(theta=[1.0] * 5), dict(schedule=[0, 4, 0, False, 0, False]),
    dict(schedule=[4, 4, -1, False, 0, False]), dict(last_t=float('nan')),
    dict(held_var=[float('inf'), 0.0]), dict(deviation_sum='x')])
def test_bad_states_raise_state_error(change):
    state = dict(_learned().get_state(), **change)
    with pytest.raises(StateError, match='bad gravity learner state'):
        GravityLearner(NOMINAL, rate_hz=RATE).set_state(state)


def test_bad_state_details_raise_state_error():
    state = _learned().get_state()
    cov = np.array(state['covariance'])
    cov[2, 2] = 0.0
    theta = list(state['theta'])
    theta[3] = -theta[3]
    temp = dict(state['temperature'], now=float('nan'))
    snap = dict(state['map'], theta=[float('nan')] * 6)
    for bad in (dict(covariance=cov.tolist()), dict(theta=theta), dict(temperature=temp),
                dict(map=snap)):
        with pytest.raises(StateError):
            GravityLearner(NOMINAL, rate_hz=RATE).set_state(dict(state, **bad))


# -- the quick refit -----------------------------------------------------------------------------
def _fed(count=12, seed=4, noise_g=0.01):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(count, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    for k, g in enumerate(v):
        lrn.on_window(_win(k * 10 * W, g=g + rng.normal(0.0, noise_g, 3)))
    return lrn


def _quick_by_hand(lrn, base, held=None):
    from accel_selfcal.core.gravity.choice import MODELS, reported
    from accel_selfcal.core.gravity.fit import (_map_fit, _member, _noise_scale,
                                                consider_covariance)
    from accel_selfcal.core.gravity.model import _full
    t = lrn._last_t
    _, weight, mean, cov = lrn._bins.for_fit(t, lrn._q_res).summary()
    pt, ps_free = _full(lrn._prior_now(t))
    ps = ps_free.copy()
    start = np.concatenate([lrn._theta, lrn._cross])
    if held is not None:
        pt = pt.copy()
        pt[held] = start[held]
        ps[held] *= 1e-6
    free = np.asarray(MODELS[base], dtype=np.int64)
    rep = reported(free)
    theta, info, resid, _ = _map_fit(start, pt, ps, mean, cov, weight, max_iter=2, tol=1e-7,
                                     free=free)
    post = consider_covariance(info[np.ix_(rep, rep)], ps_free[rep],
                               _noise_scale(resid, weight), _member(rep, free))[:6, :6]
    return theta, post


@pytest.mark.parametrize('chosen, base', [(None, 'offset+gain+cross'),
                                          ('offset', 'offset'),
                                          ('offset+gain+temperature', 'offset+gain')])
def test_quick_refit_is_a_few_map_steps_of_the_chosen_model(chosen, base):
    lrn = _fed()
    lrn._chosen = chosen
    lrn._theta = lrn._theta + np.array([0.3, -0.2, 0.1, 0.05, 0.0, -0.05])  # off the MAP
    theta, post = _quick_by_hand(lrn, base)
    counts = dict(lrn.counts)
    full = (lrn._next_full, lrn._last_full, lrn._full_wanted)
    lrn._refit_wanted = True
    lrn._quick_refit()
    assert lrn.counts['quick_refits'] == counts['quick_refits'] + 1
    assert lrn.counts['refits'] == counts['refits']
    assert (lrn._next_full, lrn._last_full, lrn._full_wanted) == full
    assert lrn._last_refit == lrn.counts['used'] and not lrn._refit_wanted
    np.testing.assert_allclose(lrn._theta, theta[:6], rtol=1e-12)
    np.testing.assert_allclose(lrn._cross, theta[6:9], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(lrn._cov, 0.5 * (post + post.T), rtol=1e-9, atol=1e-15)
    assert lrn._map is None
    if base == 'offset':
        np.testing.assert_array_equal(lrn._theta[3:], theta[3:6])


def test_quick_refit_holds_a_profiled_offset():
    lrn = _fed()
    lrn._chosen = 'offset+gain'
    lrn._theta = lrn._theta + np.array([0.4, -0.2, 0.1, 0.0, 0.0, 0.0])
    lrn._held, lrn._held_var, lrn._held_t = 1, 0.0, lrn._last_t
    theta, post = _quick_by_hand(lrn, 'offset+gain', held=1)
    before = lrn._theta[1]
    lrn._quick_refit()
    assert abs(lrn._theta[1] - before) < 1e-3
    np.testing.assert_allclose(lrn._theta, theta[:6], rtol=1e-12)
    np.testing.assert_allclose(lrn._cov, 0.5 * (post + post.T), rtol=1e-9, atol=1e-15)


def test_quick_refit_of_one_bin_and_of_none():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0))
    lrn._quick_refit()
    assert lrn.counts['quick_refits'] == 1 and lrn.counts['refits_refused'] == 0
    none = GravityLearner(NOMINAL, rate_hz=RATE)
    none._last_t = 5.0
    none._quick_refit()
    assert none.counts['quick_refits'] == 0


def test_quick_refit_scales_by_the_chi_square_of_noisy_bins():
    """Windows 40 mg off the sphere: the bins' reduced chi-square (> 1) scales Laplace's
    covariance, as in fit_bins."""
    from accel_selfcal.core.gravity.fit import _noise_scale
    lrn = _fed(noise_g=0.04)
    lrn._chosen = 'offset+gain'
    _, weight, mean, cov = lrn._bins.for_fit(lrn._last_t, lrn._q_res).summary()
    theta, post = _quick_by_hand(lrn, 'offset+gain')
    from accel_selfcal.core.gravity.model import _residuals
    assert _noise_scale(_residuals(theta, mean, cov)[0], weight) > 2.0
    lrn._quick_refit()
    np.testing.assert_allclose(lrn._cov, 0.5 * (post + post.T), rtol=1e-9, atol=1e-15)


def test_quick_refit_refused_leaves_the_filter():
    lrn = _fed()
    lrn.counts['refits_refused'] = 2
    theta, cov = lrn._theta.copy(), lrn._cov.copy()
    lrn._prior_sens = -lrn._prior_sens                 # every fit now reads as sign-flipped
    lrn._quick_refit()
    assert lrn.counts['refits_refused'] == 3
    np.testing.assert_array_equal(lrn._theta, theta)
    np.testing.assert_array_equal(lrn._cov, cov)
    lrn = _fed()
    lrn.counts['refits_refused'] = 2
    theta, cov = lrn._theta.copy(), lrn._cov.copy()
    lrn._held, lrn._held_var, lrn._held_t = 0, math.inf, lrn._last_t   # a covariance of inf
    lrn._quick_refit()
    assert lrn.counts['refits_refused'] == 3
    np.testing.assert_array_equal(lrn._theta, theta)
    np.testing.assert_array_equal(lrn._cov, cov)


def test_state_with_slopes_reason_and_flags_round_trips():
    lrn = _learned()
    lrn._slopes = (np.array([0.1, -0.2, 0.3]), np.array([1e-3, -2e-3, 5e-4]), 20.45)
    lrn._slope_sd = np.array([0.01, 0.02, 0.03, 1e-4, 2e-4, 3e-4])
    lrn._reason = 'gravity: a reason'
    lrn._full_wanted, lrn._refit_wanted = True, True
    lrn.set_temperature(21.5)
    state = lrn.get_state()
    assert set(state) == {'version', 'kind', 'prior', 'theta', 'covariance', 'bins',
                          'first_t', 'last_t', 'clock', 'schedule', 'cross', 'held',
                          'held_var', 'reason', 'deviation_sum', 'recent', 'counts', 'map',
                          'model', 'temperature'}
    assert state['prior'] == lrn.prior.to_dict()
    assert state['schedule'][3] is True and state['schedule'][5] is True
    temp = state['temperature']
    assert temp['now'] == 21.5 and temp['slopes'] == [[0.1, -0.2, 0.3],
                                                      [1e-3, -2e-3, 5e-4], 20.45]
    assert temp['slope_sd'] == lrn._slope_sd.tolist()
    assert temp['last'] == lrn._temp_last and temp['base'] == lrn._temp_base
    back = GravityLearner(NOMINAL, rate_hz=RATE)
    back.set_state(state)
    assert back.get_state() == state
    assert back._reason == 'gravity: a reason' and back.quality()['accepted'] is False
    assert back.temperature == 21.5
    for got, want in zip(back._slopes, lrn._slopes):
        np.testing.assert_array_equal(got, want)
    assert isinstance(back._slopes[2], float)
    np.testing.assert_array_equal(back._slope_sd, lrn._slope_sd)
    np.testing.assert_array_equal(back._temp_bins.temperature, np.zeros(6 * 36 * 48))
    np.testing.assert_array_equal(back._temp_t, lrn._temp_t)
    # the filter follows the temperature after a restore as before it
    lrn.on_window(_win(900, g=(0.0, 0.0, 1.0)), temperature=22.0)
    back.on_window(_win(900, g=(0.0, 0.0, 1.0)), temperature=22.0)
    np.testing.assert_array_equal(back._theta, lrn._theta)


@pytest.mark.parametrize('bad', [
    lambda t: t['slopes'][0].__setitem__(1, float('nan')),
    lambda t: t['slopes'][1].__setitem__(0, float('inf')),
    lambda t: t['slopes'].__setitem__(2, float('nan')),
    lambda t: t['slope_sd'].__setitem__(5, float('nan')),
    lambda t: t['slope_sd'].append(1.0),
    lambda t: t['slopes'][0].append(1.0),
    lambda t: t['slopes'][1].append(1.0),
    lambda t: t.__setitem__('now', float('inf')),
    lambda t: t['mean_degc'].__setitem__(0, float('nan')),
    lambda t: t['bins'].__setitem__('bands', 24),
    lambda t: t.__setitem__('last', float('nan'))])
def test_bad_temperature_states_raise_state_error(bad):
    lrn = _learned()
    lrn._slopes = (np.array([0.1, -0.2, 0.3]), np.array([1e-3, -2e-3, 5e-4]), 20.45)
    lrn._slope_sd = np.array([0.01, 0.02, 0.03, 1e-4, 2e-4, 3e-4])
    state = lrn.get_state()
    bad(state['temperature'])
    with pytest.raises(StateError, match='bad gravity learner state'):
        GravityLearner(NOMINAL, rate_hz=RATE).set_state(state)


def test_state_map_snapshot_only_after_a_used_window():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.quality()                                   # a map of the prior, nothing used
    assert lrn.get_state()['map'] is None
    lrn.on_window(_win(0))
    lrn.quality()
    snap = lrn.get_state()['map']
    assert snap['theta'] == lrn._theta.tolist() and len(snap['noise_g']) == 3
    lrn._map = None
    assert lrn.get_state()['map'] is None


def test_state_edges_that_are_accepted():
    lrn = _learned()
    state = lrn.get_state()
    for ok in (dict(held=0), dict(schedule=[1, 1, 0, False, 0, False]),
               dict(first_t=None, last_t=None)):
        back = GravityLearner(NOMINAL, rate_hz=RATE)
        back.set_state(dict(state, **ok))
    assert back._first_t is None and back._last_t is None
    g = CalibrationMap([0.0, 0.0, 0.0], [0.5, 0.5, 0.5])      # a map in g: products < 1
    small = GravityLearner(g, rate_hz=RATE)
    small.on_window(_win(0, cal=g))
    small.quality()
    again = GravityLearner(g, rate_hz=RATE)
    again.set_state(small.get_state())
    assert again.get_state() == small.get_state()
    snap = dict(state['map'], covariance=[[float('nan')] * 6] * 6)
    with pytest.raises(StateError):
        GravityLearner(NOMINAL, rate_hz=RATE).set_state(dict(state, map=snap))


def test_quality_reports_the_errors_by_value():
    from accel_selfcal.core.gravity.posterior import calibration_error
    lrn = _learned()
    q = lrn.quality()
    rec = lrn._recent_vectors()
    assert q['error_before_g'] == calibration_error(rec, NOMINAL)
    assert q['error_after_g'] == calibration_error(rec, lrn.calibration())
    assert q['offset_sd_g'] == lrn.calibration().info['offset_sd_g']
    assert q['gain_sd'] == lrn.calibration().info['gain_sd']
    assert q['learned'] == lrn.calibration().info['learned']
