"""core/gravity/streaming.py's refits, schedule triggers, reported numbers and state, pinned
on constructed windows (issue 30; fast enough for mutmut).

The full refit and the temperature refit are replayed by hand from the same bins (the
documented steps: the fading bins widened by the walk since each bin was seen, the prior
widened since the first window, the model's rule, the slopes moving the map to the last
window's temperature and the Jacobian of that move on the covariance), so every number the
learner keeps is checked against its formula, exactly. Windows in a map in g (offset 0,
sensitivity 1) make norms, deviations and the map's move thresholds exact in floating
point, so each boundary is checked on its value.
"""
import json
import math
from collections import namedtuple
from types import SimpleNamespace

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity import streaming as S
from accel_selfcal.core.gravity.bins import direction_bin_one
from accel_selfcal.core.gravity.choice import MODELS
from accel_selfcal.core.gravity.fit import fit_bins
from accel_selfcal.core.gravity.model import GAINS
from accel_selfcal.core.gravity.streaming import GravityLearner, _FadingBins

Window = namedtuple('Window', 'start samples mean deviation active')
NOMINAL = CalibrationMap.nominal(4.0)
SENS = float(NOMINAL.sensitivity[0])
G_MAP = CalibrationMap([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])    # raw units are g
RATE = 20.0
W = 20


def _win(start, g=(0.0, 0.0, 1.0), n=W, dev=0.0, cal=NOMINAL):
    raw = cal.inverse(np.asarray(g, dtype=float)[None])[0]
    return Window(start, np.tile(raw, (n, 1)), raw, dev, False)


def _sphere(seed, count):
    v = np.random.default_rng(seed).normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _no_refits(lrn):
    """Stop on_window's refits (the learner is fed, then refitted by the test)."""
    lrn._next_full = lrn._next_refit = 10 ** 9
    lrn._full_wanted = False
    lrn.refit = lambda: None


def _warm(model='auto', count=40, seed=3):
    """A learner fed windows whose offsets and gains follow the temperature."""
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, model=model)
    lrn._schedule = lambda full: None
    _no_refits(lrn)
    for k, g in enumerate(_sphere(seed, count)):
        temp = 10.0 + 0.5 * k
        d = temp - 20.0
        cal = CalibrationMap(NOMINAL.offset + 0.01 * SENS * d * np.array([1.0, -1.0, 0.5]),
                             NOMINAL.sensitivity * (1.0 + 0.002 * d))
        lrn.on_window(_win(k * W * 10, g=g, cal=cal), temperature=temp)
    del lrn._schedule, lrn.refit
    return lrn


# -- the temperature refit --------------------------------------------------------------------
def _temperature_by_hand(lrn, start):
    tb = lrn._temp_bins
    ref = lrn._temp_sum[0] / lrn._temp_sum[1]
    tb.temperature = lrn._temp_t - ref
    tb.reference_degc = ref
    cal = fit_bins(tb, lrn._prior_now(lrn._last_t), start=start, model=lrn.model)
    temp = cal.info['temperature']
    a = np.array(temp['offset_slope_counts_per_degc'])
    c = np.array(temp['gain_slope_per_degc'])
    full = np.array(temp['covariance_map_slopes'])
    d = lrn._temp_last - ref
    theta = np.concatenate([cal.offset + a * d, cal.sensitivity * (1.0 + c * d)])
    jac = np.zeros((6, 12))
    jac[:3, :3] = np.eye(3)
    jac[:3, 6:9] = d * np.eye(3)
    jac[3:, 3:6] = np.diag(1.0 + c * d)
    jac[3:, 9:12] = np.diag(cal.sensitivity * d)
    return cal, theta, jac @ full @ jac.T, a, c, ref, np.sqrt(np.diag(full)[6:])


@pytest.mark.parametrize('model', ['auto', 'offset+gain+temperature'])
def test_temperature_refit_moves_the_fit_to_the_last_temperature(model):
    lrn = _warm(model)
    lrn._slopes = None
    ref = sum(10.0 + 0.5 * k for k in range(40)) / 40
    assert lrn._temp_sum == [pytest.approx(ref * 40, rel=1e-12), 40]
    want = _temperature_by_hand(lrn, lrn._theta.copy())
    assert want[0].info['temperature']['used'] is True
    got = lrn._temperature_refit(lrn._last_t)
    assert got is not None
    cal, theta, cov = got
    np.testing.assert_array_equal(cal.offset, want[0].offset)
    np.testing.assert_array_equal(theta, want[1])
    np.testing.assert_array_equal(cov, want[2])
    a, c, t0 = lrn._slopes
    np.testing.assert_array_equal(a, want[3])
    np.testing.assert_array_equal(c, want[4])
    assert t0 == want[5] == pytest.approx(ref, rel=1e-12)
    np.testing.assert_array_equal(lrn._slope_sd, want[6])
    assert np.all(lrn._slope_sd[3:] < 0.01)                  # a gain slope's sd: 1/degC
    tb = lrn._temp_bins
    assert tb.reference_degc == want[5]
    np.testing.assert_array_equal(tb.temperature, lrn._temp_t - want[5])
    # the slopes found are the constructed ones (counts per degC, 1 per degC)
    np.testing.assert_allclose(a, 0.01 * SENS * np.array([1.0, -1.0, 0.5]), rtol=0.1)
    assert np.all(c > 0)                            # the gains grow with the heat
    # the last window (29.5 degC) is 9.75 degC above the reference: the map is moved there
    assert lrn._temp_last - want[5] == pytest.approx(9.75, rel=1e-12)
    # with slopes known, the fit starts from the map brought back to the reference
    start = lrn._at_reference(want[5])
    again = _temperature_by_hand(lrn, start)
    got = lrn._temperature_refit(lrn._last_t)
    np.testing.assert_array_equal(got[1], again[1])
    np.testing.assert_array_equal(got[2], again[2])


def test_temperature_refit_is_none_without_a_temperature_model():
    lrn = _warm('offset+gain')
    assert lrn._temperature_refit(lrn._last_t) is None
    cold = GravityLearner(NOMINAL, rate_hz=RATE)
    cold.on_window(_win(0))
    assert cold._temp_bins is None and cold._temperature_refit(cold._last_t) is None
    # one window: the reference is its temperature (the sum over a count of 1)
    one = GravityLearner(NOMINAL, rate_hz=RATE)
    one.on_window(_win(0), temperature=25.3)
    one._temperature_refit(one._last_t)
    assert one._temp_bins.reference_degc == 25.3


def test_full_refit_takes_the_temperature_fit_when_one_is_chosen():
    lrn = _warm('offset+gain+temperature')
    lrn._slopes = None
    lrn.counts['refits'] = 3
    want = _temperature_by_hand(lrn, lrn._theta.copy())
    lrn._slopes = None
    lrn.refit()
    assert lrn.counts['refits'] == 4
    np.testing.assert_array_equal(lrn._theta, want[1])
    np.testing.assert_array_equal(lrn._cov, 0.5 * (want[2] + want[2].T))
    assert lrn._slopes is not None and lrn._chosen == want[0].info['model']['chosen']
    assert 'temperature' in lrn._chosen


# -- the full refit ---------------------------------------------------------------------------
def _fed(model='offset+gain+cross', dirs=None, seed=4, noise_g=0.01):
    rng = np.random.default_rng(seed)
    dirs = _sphere(seed, 12) if dirs is None else dirs
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, model=model)
    _no_refits(lrn)
    for k, g in enumerate(dirs):
        lrn.on_window(_win(k * 10 * W, g=g + rng.normal(0.0, noise_g, 3)))
    del lrn.refit
    return lrn


def _refit_by_hand(lrn, model):
    t = lrn._last_t
    return fit_bins(lrn._bins.for_fit(t, lrn._q_res), lrn._prior_now(t), start=lrn._theta,
                    model=model)


@pytest.mark.parametrize('model, fit_model', [('offset+gain+cross', 'offset+gain+cross'),
                                              ('offset+gain+temperature', 'auto')])
def test_full_refit_is_fit_bins_of_the_fading_bins(model, fit_model):
    """Without a temperature a temperature model's learner fits as 'auto'."""
    lrn = _fed(model)
    lrn._theta = lrn._theta + np.array([0.3, -0.2, 0.1, 0.05, 0.0, -0.05])
    lrn._slopes = (np.zeros(3), np.zeros(3), 20.0)
    lrn._reason = 'gravity: before'
    cal = _refit_by_hand(lrn, fit_model)
    lrn.refit()
    np.testing.assert_array_equal(lrn._theta, np.concatenate([cal.offset, cal.sensitivity]))
    cov = np.array(cal.info['covariance'])
    np.testing.assert_array_equal(lrn._cov, 0.5 * (cov + cov.T))
    np.testing.assert_array_equal(lrn._cross, cal.info['cross_axis_xy_xz_yz'])
    assert lrn._chosen == cal.info['model']['chosen']
    assert lrn._slopes is None and lrn._reason is None
    assert lrn.quality()['accepted'] is True and 'reason' not in lrn.quality()
    assert lrn._map is None or lrn._map.offset.tolist() == lrn._theta[:3].tolist()
    if model == 'offset+gain+cross':
        assert np.any(lrn._cross != 0.0)


def test_full_refit_of_a_horizontal_axis_holds_its_offset():
    """Windows turned about y only: y stays horizontal, its offset is profiled and held."""
    ang = np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False)
    dirs = np.stack([np.cos(ang), np.zeros_like(ang), np.sin(ang)], axis=1)
    lrn = _fed('offset+gain', dirs=dirs, noise_g=0.003)
    cal = _refit_by_hand(lrn, 'offset+gain')
    assert cal.info['profiled_axis'] == 'y'
    lrn.refit()
    assert lrn._held == 1 and 1 in lrn._consider
    assert lrn._held_var == lrn._cov[1, 1] and lrn._held_t == lrn._last_t


def test_full_refit_of_empty_bins_keeps_no_cross_and_no_model():
    """A restored state with a time but no bins: fit_bins answers with the prior."""
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn._last_t = 5.0
    lrn._cross = np.array([1.0, 2.0, 3.0])
    lrn._chosen = 'offset'
    lrn.refit()
    np.testing.assert_array_equal(lrn._cross, np.zeros(3))
    assert lrn._cross.shape == (3,) and lrn._chosen is None and lrn._held is None
    assert lrn._fixed == () and lrn._consider == ()


def test_refused_refits_are_counted_one_by_one(monkeypatch):
    lrn = _fed()
    lrn.counts['refits_refused'] = 5
    good = _refit_by_hand(lrn, 'offset+gain+cross')
    info = dict(good.info, covariance=np.full((6, 6), np.inf).tolist())
    bad = CalibrationMap(good.offset, good.sensitivity, method='gravity', info=info)
    monkeypatch.setattr(S, 'fit_bins', lambda *a, **k: bad)
    theta, cov = lrn._theta.copy(), lrn._cov.copy()
    lrn.refit()                                  # a finite map, a covariance of inf
    assert lrn.counts['refits_refused'] == 6
    np.testing.assert_array_equal(lrn._theta, theta)
    np.testing.assert_array_equal(lrn._cov, cov)

    def refuse(*a, **k):
        raise S.InsufficientDataError('gravity: too few')
    monkeypatch.setattr(S, 'fit_bins', refuse)
    lrn.refit()
    assert lrn.counts['refits_refused'] == 7 and lrn._reason == 'gravity: too few'


def test_set_model_keeps_the_chosen_gains_as_consider_states():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn._set_model('bogus')
    assert lrn._chosen is None and lrn._fixed == () and lrn._consider == ()
    lrn._set_model('offset')
    assert lrn._chosen == 'offset' and lrn._fixed == GAINS
    assert lrn._consider == tuple(sorted(GAINS))
    lrn._held = 1
    lrn._set_model('offset+gain')
    assert lrn._fixed == () and lrn._consider == (1,)
    for name in MODELS:
        lrn._set_model(name)
        assert lrn._chosen == name


# -- the EKF update: the sign of each gain, the outlier count, the map's move -------------------
@pytest.mark.parametrize('axis', [0, 1, 2])
def test_update_refuses_a_sign_flip_on_any_one_axis(axis):
    """A prior with the y sensitivity negative (a sensor mounted the other way): a step
    that would flip one axis' gain is refused and counted, whichever axis it is."""
    prior = CalibrationMap([0.0, 0.0, 0.0], [0.5, -0.5, 0.5])
    lrn = GravityLearner(prior, rate_hz=RATE)
    lrn.counts['outliers'] = 5
    cov = np.diag([1e-6] * 6)
    cov[3 + axis, 3 + axis] = 1e6
    lrn._cov = cov
    g = np.zeros(3)
    g[axis] = 0.3                          # the gain's step to a norm of 1 passes zero
    vec = prior.inverse(g[None])[0].tolist()
    before = lrn._theta.copy()
    lrn._update(vec, 1e-12)
    assert lrn.counts['outliers'] == 6
    np.testing.assert_array_equal(lrn._theta, before)
    # a small step keeps every sign: gains of 0.5 (products below 1) are accepted
    ok = GravityLearner(prior, rate_hz=RATE)
    ok._cov = np.diag([1e-6, 1e-6, 1e-6, 1e-3, 1e-3, 1e-3])
    g[axis] = 1.01
    ok._update(prior.inverse(g[None])[0].tolist(), 1e-4)
    assert ok.counts['outliers'] == 0
    assert not np.array_equal(ok._theta, prior.offset.tolist() + prior.sensitivity.tolist())
    assert np.all(np.abs(ok._theta[3:]) < 1.0)


def test_update_symmetrises_every_64th_window():
    for used, sym in ((64, True), (128, True), (65, False), (1, False)):
        lrn = GravityLearner(G_MAP, rate_hz=RATE)
        lrn.quality()
        lrn.counts['used'] = used
        lrn._cov[0, 1] += 1e-9
        lrn._update([0.0, 0.0, 1.0], 1e-4)
        assert np.array_equal(lrn._cov, lrn._cov.T) is sym, used
        assert (lrn._map is None) is sym, used


def test_the_map_is_kept_within_0_1_mg_of_its_snapshot():
    """A window on the sphere does not move the mean; the map's snapshot 1e-4 g away is
    kept (exactly 1e-4: not more than), 2e-4 g away it is rebuilt."""
    for away, kept in ((1e-4, True), (0.5e-4, True), (2e-4, False)):
        lrn = GravityLearner(G_MAP, rate_hz=RATE)
        cal = lrn._posterior_map()
        lrn.counts['used'] = 1
        lrn._map_theta_list = [-away, 0.0, 0.0, 1.0, 1.0, 1.0]
        lrn._update([0.0, 0.0, 1.0], 1e-4)
        assert lrn._theta_list == [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]
        assert (lrn._map is cal) is kept, away
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)           # counts: 1e-4 of 23.3 per g
    cal = lrn._posterior_map()
    lrn.counts['used'] = 1
    lrn._map_theta_list = (lrn._theta + np.array([0.5e-4 * SENS, 0, 0, 0, 0, 0])).tolist()
    lrn._update(NOMINAL.inverse(np.array([[0.0, 0.0, 1.0]]))[0].tolist(), 1e-4)
    assert lrn._map is cal


def test_the_walk_rebuilds_the_map_only_past_0_1_mg_of_sd():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, offset_std_g=0.001, gain_std=0.001)
    lrn.on_window(_win(0))
    cal = lrn.calibration()
    lrn.on_window(_win(W))                   # 1 s: the sd grows by 0.06 mg: kept
    assert lrn.calibration() is cal
    lrn.on_window(_win(W + int(3600 * RATE)))  # an hour: rebuilt
    assert lrn.calibration() is not cal


# -- on_window: the window's fields, the gates by value, the triggers -------------------------
def test_on_window_reads_missing_fields_as_active_and_at_zero():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    raw = NOMINAL.inverse(np.array([[0.0, 0.0, 1.0]]))
    lrn.on_window(SimpleNamespace(samples=np.tile(raw, (W, 1)), deviation=0.0))
    assert lrn.counts['passive'] == 0 and lrn.counts['windows'] == 1
    lrn.on_window(SimpleNamespace(samples=np.tile(raw, (W, 1)), deviation=0.0,
                                  active=False))
    assert lrn.counts['used'] == 1 and lrn._last_t == 0.5 * W / RATE


def test_on_window_takes_lists_float32_and_one_sample():
    rng = np.random.default_rng(5)
    raw = NOMINAL.inverse(np.array([[0.1, 0.2, 0.97]])) + rng.normal(0.0, 0.3, (W, 3))
    raw32 = raw.astype(np.float32)
    a = GravityLearner(NOMINAL, rate_hz=RATE)
    a.on_window(Window(0, raw32.astype(np.float64).tolist(), None, 0.0, False))
    b = GravityLearner(NOMINAL, rate_hz=RATE)
    b.on_window(Window(0, raw32, None, 0.0, False))
    assert a.counts['used'] == b.counts['used'] == 1
    np.testing.assert_array_equal(a._recent_vectors(), b._recent_vectors())
    want = np.sort(raw32.astype(np.float64), axis=0)[5:15].mean(axis=0)
    np.testing.assert_array_equal(b._recent_vectors()[0], want)
    one = GravityLearner(NOMINAL, rate_hz=RATE)
    one.on_window(Window(0, raw[:1], None, 0.0, False))
    assert one.counts['used'] == 1 and one._last_t == 0.5 / RATE


def test_on_window_gates_on_their_exact_edges():
    """In a map in g the norm and the deviation are exact: 0.5 and 1.5 g are outside the
    band, as a deviation of exactly the limit is outside the motion gate."""
    lrn = GravityLearner(G_MAP, rate_hz=RATE, max_deviation_g=0.5)
    for g in ((0.0, 0.0, 0.5), (0.0, 0.0, 1.5), (0.0, 0.0, 0.25)):
        lrn.on_window(_win(0, g=g, cal=G_MAP))
    lrn.on_window(_win(0, dev=0.5, cal=G_MAP))
    lrn.on_window(_win(0, dev=0.75, cal=G_MAP))
    assert lrn.counts['rejected_norm'] == 3 and lrn.counts['rejected_motion'] == 2
    assert lrn.counts['used'] == 0
    for g, dev in (((0.0, 0.0, 0.5 + 2 ** -20), 0.5 - 2 ** -20),
                   ((0.0, 0.0, 1.5 - 2 ** -20), 0.0)):
        inside = GravityLearner(G_MAP, rate_hz=RATE, max_deviation_g=0.5)
        inside.on_window(_win(0, g=g, dev=dev, cal=G_MAP))
        assert inside.counts['used'] == 1, g


def test_on_window_bins_each_direction_under_the_prior():
    for axis in range(3):
        g = np.zeros(3)
        g[axis] = 1.0
        lrn = GravityLearner(NOMINAL, rate_hz=RATE)
        lrn.on_window(_win(0, g=g))
        want = direction_bin_one(*g.tolist(), 6)
        assert lrn._bins.bins.occupied.tolist() == [want], axis


def test_a_new_direction_wants_a_full_refit_a_revisit_does_not():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0))
    assert lrn._full_wanted is True
    lrn._full_wanted = False
    lrn.on_window(_win(W))                    # the same bin, weight about 1
    assert lrn._full_wanted is False
    lrn.on_window(_win(2 * W, g=(1.0, 0.0, 0.0)))
    assert lrn._full_wanted is True


def test_recent_windows_are_kept_in_order_in_a_ring():
    lrn = GravityLearner(G_MAP, rate_hz=RATE, recent_windows=3)
    dirs = [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0)]
    for k, g in enumerate(dirs[:2]):
        lrn.on_window(_win(k * W, g=g, cal=G_MAP))
    np.testing.assert_array_equal(lrn._recent_vectors(), dirs[:2])
    assert lrn._recent_pos == 2
    for k, g in enumerate(dirs[2:]):
        lrn.on_window(_win((k + 2) * W, g=g, cal=G_MAP))
    assert lrn._recent_pos == 1
    np.testing.assert_array_equal(lrn._recent, [dirs[3], dirs[1], dirs[2]])


def _triggered(used, last_refit=0, next_refit=10 ** 6, wanted=False, last_full=0,
               full_wanted=False, outlier=False):
    """Return (full, quick) refits one window causes after ``used`` used windows."""
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, offset_std_g=0.001, gain_std=0.001)
    lrn.on_window(_win(0))
    calls = []
    lrn.refit = lambda: calls.append('full')
    lrn._quick_refit = lambda: calls.append('quick')
    lrn.counts['used'] = used - 1
    lrn._last_refit, lrn._next_refit, lrn._refit_wanted = last_refit, next_refit, wanted
    lrn._last_full, lrn._next_full, lrn._full_wanted = last_full, 10 ** 6, full_wanted
    g = (0.0, 0.0, 1.2) if outlier else (0.0, 0.0, 1.0)
    lrn.on_window(_win(W, g=g))
    return calls.count('full'), calls.count('quick')


def test_an_outlier_brings_the_quick_refit_forward_past_the_gap():
    assert _triggered(20, outlier=True) == (0, 1)
    assert _triggered(20) == (0, 0)
    assert _triggered(20, last_refit=10, outlier=True) == (0, 0)   # 10 since: too soon
    assert _triggered(26, last_refit=10, outlier=True) == (0, 1)   # 16 since: at the gap
    assert _triggered(25, last_refit=10, outlier=True) == (0, 0)


def test_the_quick_refit_comes_when_due_or_wanted():
    assert _triggered(50, next_refit=50) == (0, 1)
    assert _triggered(50, next_refit=51) == (0, 0)
    assert _triggered(50, wanted=True) == (0, 1)


def test_a_new_direction_brings_the_full_refit_after_a_quarter_of_the_windows():
    # at 101 used: a quarter is 25 (floor), more than the 16 windows' gap
    assert _triggered(101, last_full=76, full_wanted=True) == (1, 0)
    assert _triggered(101, last_full=77, full_wanted=True) == (0, 0)
    assert _triggered(100, last_full=80, full_wanted=True) == (0, 0)
    assert _triggered(100, last_full=75, full_wanted=True) == (1, 0)
    assert _triggered(40, last_full=24, full_wanted=True) == (1, 0)   # the gap: 16
    assert _triggered(40, last_full=25, full_wanted=True) == (0, 0)
    assert _triggered(101, last_full=0) == (0, 0)


# -- the fading bins at their edges -------------------------------------------------------------
def test_fading_bins_fade_by_exp_of_the_age_even_under_a_second():
    bins = _FadingBins(6, 1.0, 100.0)
    bins.add(3, [0.0, 0.0, 1.0], 10.0)
    bins.add(3, [0.0, 0.0, 1.0], 10.5)
    assert bins.bins.weight[3] == math.exp(-0.5 / 100.0) + 1.0
    assert bins.weight_now(3, 10.5) == bins.bins.weight[3]
    assert bins.weight_now(3, 30.5) == bins.bins.weight[3] * math.exp(-20.0 / 100.0)
    assert bins.weight_now(4, 30.5) == 0.0


def test_for_fit_without_a_walk_is_the_bins_themselves():
    bins = _FadingBins(6, 0.25, math.inf)
    for k in range(49):                         # 1 / (1 / 49) is not 49 in floating point
        bins.add(5, [0.0, 0.01 * (k % 3), 1.0], float(k))
    out = bins.for_fit(100.0, 0.0)
    assert out.outlier_scale == 0.25 and out.bins_per_face == 6
    np.testing.assert_array_equal(out.weight, bins.bins.weight)
    np.testing.assert_array_equal(out.m2, bins.bins.m2)
    assert out.weight[5] == 49.0


# -- the reported numbers: map, quality, state --------------------------------------------------
def test_the_map_is_gravity_and_identifies_the_axes_it_learned():
    """z up and down only: the z offset and gain are learned, y's stay at the prior."""
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, model='offset+gain')
    for k in range(6):
        lrn.on_window(_win(k * W, g=(0.0, 0.0, (-1.0) ** k)))
    cal = lrn.calibration()
    learned = np.array(cal.info['learned'])
    assert cal.method == 'gravity'
    assert cal.identified == tuple(bool(learned[i] > 0.5 and learned[i + 3] > 0.5)
                                   for i in range(3))
    assert cal.identified[2] is True and cal.identified[1] is False
    assert cal.info['noise_g'] == lrn.noise_g() and cal.info['accepted'] is True
    # learned offsets but not gains: not identified
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    cov = np.diag(lrn.prior.std ** 2)
    for i in range(3):
        cov[i, i] *= 1e-4
    cal = lrn._build(lrn._theta.copy(), cov, [0.01] * 3)
    learned = np.array(cal.info['learned'])
    assert np.all(learned[:3] > 0.5) and np.all(learned[3:] < 0.5)
    assert cal.identified == (False, False, False)
    cov = np.diag(lrn.prior.std ** 2)
    cov[[3, 4, 5], [3, 4, 5]] *= 1e-4
    cal = lrn._build(lrn._theta.copy(), cov, [0.01] * 3)
    assert cal.identified == (False, False, False)
    cal = lrn._build(lrn._theta.copy(), np.diag(lrn.prior.std ** 2) * 1e-4, [0.01] * 3)
    assert cal.identified == (True, True, True)


def test_quality_keys_and_the_outlier_reason():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0))
    q = lrn.quality()
    assert set(q) == {'error_before_g', 'error_after_g', 'recent_windows', 'prior_source',
                      'offset_sd_g', 'gain_sd', 'learned', 'accepted', 'bins',
                      'memory_s'} | set(lrn.counts)
    assert q['bins'] == 1
    lrn.counts.update(used=40, outliers=21)
    assert lrn.quality()['reason'] == ('most still windows are outliers of the model: they '
                                       'are not gravity seen through a per-axis map')


def _integral(x):
    """A JSON writer that drops '.0': integral floats become ints."""
    if isinstance(x, bool) or x is None:
        return x
    if isinstance(x, float) and x.is_integer():
        return int(x)
    if isinstance(x, dict):
        return {k: _integral(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_integral(v) for v in x]
    return x


def test_a_state_written_with_integers_restores_to_the_same_floats():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    for k, g in enumerate(_sphere(6, 6)):
        lrn.on_window(_win(k * W, g=g, dev=0.1), temperature=20.0 + k)
    lrn._theta = [128.0, 127.0, 129.0, 23.0, 24.0, 22.0]
    lrn._cov = np.diag([4.0, 4.0, 4.0, 1.0, 1.0, 1.0])
    lrn._map = None
    lrn.quality()
    lrn._cross = np.zeros(3)
    lrn._slopes = (np.array([1.0, -2.0, 3.0]), np.array([0.0, 1.0, 0.0]), 20.0)
    lrn._slope_sd = np.array([1.0, 2.0, 3.0, 0.0, 1.0, 0.0])
    state = json.loads(json.dumps(lrn.get_state()))
    text = json.dumps(state, sort_keys=True)
    back = GravityLearner(NOMINAL, rate_hz=RATE)
    back.set_state(_integral(state))
    assert json.dumps(back.get_state(), sort_keys=True) == text
    assert isinstance(back._slopes[2], float) and back._slopes[0].dtype == np.float64


def test_a_state_with_slopes_and_reason_reads_each_field():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    for k, g in enumerate(_sphere(6, 6)):
        lrn.on_window(_win(k * W, g=g, dev=0.1), temperature=20.0 + k)
    lrn._slopes = (np.array([0.1, 0.2, 0.3]), np.array([4e-4, 5e-4, 6e-4]), 22.5)
    lrn._slope_sd = np.array([0.01, 0.02, 0.03, 1e-4, 2e-4, 3e-4])
    lrn._reason = 'gravity: kept'
    state = lrn.get_state()
    temp = state['temperature']
    assert set(temp) == {'now', 'last', 'base', 'sum', 'bins', 'mean_degc', 'slopes',
                         'slope_sd'}
    assert temp['slopes'] == [[0.1, 0.2, 0.3], [4e-4, 5e-4, 6e-4], 22.5]
    assert state['reason'] == 'gravity: kept'
    back = GravityLearner(NOMINAL, rate_hz=RATE)
    back.set_state(state)
    assert back._reason == 'gravity: kept'
    np.testing.assert_array_equal(back._slopes[0], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(back._slopes[1], [4e-4, 5e-4, 6e-4])
    assert back._slopes[2] == 22.5
    np.testing.assert_array_equal(back._slope_sd, lrn._slope_sd)
    assert back._recent_pos == 6 and back._recent_n == 6
    none = dict(state, reason=None, temperature=dict(temp, slopes=None, slope_sd=None))
    back.set_state(none)
    assert back._reason is None and back._slopes is None and back._slope_sd is None
    assert back.get_state()['temperature']['slopes'] is None
    # nothing but a temperature now: no bins
    back.set_state(dict(state, temperature={'now': 21.0}))
    assert back._temp_bins is None and back.temperature == 21.0
    # a state older than the model key reads as the full 9-parameter model
    old = {k: v for k, v in state.items() if k != 'model'}
    back.set_state(old)
    assert back._chosen == 'offset+gain+cross'


def test_a_restored_map_keeps_following_as_the_original():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    for k, g in enumerate(_sphere(7, 5)):
        lrn.on_window(_win(k * W, g=g))
    lrn.quality()
    state = lrn.get_state()
    noise = state['map']['noise_g']
    back = GravityLearner(NOMINAL, rate_hz=RATE)
    back.set_state(dict(state, map=dict(state['map'], noise_g=noise + [0.5])))
    assert back._snapshot[2] == noise                    # the first three noise values
    assert back._map_theta_list == state['map']['theta']
    for one in (lrn, back):
        one.on_window(_win(10 * W))
    assert (back._map is None) == (lrn._map is None)
    np.testing.assert_array_equal(back._theta, lrn._theta)
    theta = list(state['theta'])
    theta[4] = 0.0                                       # a gain of zero: no sign
    with pytest.raises(S.StateError):
        GravityLearner(NOMINAL, rate_hz=RATE).set_state(dict(state, theta=theta))


def test_a_fresh_learner_reports_its_starting_state():
    lrn = GravityLearner(NOMINAL)
    assert lrn.rate_hz == 20.0 and lrn.recent_windows == 256
    state = lrn.get_state()
    assert state['schedule'] == [4, 4, 0, False, 0, False]
    assert state['held_var'] == [0.0, 0.0] and state['held'] is None
    assert state['model'] is None and state['reason'] is None
    assert state['cross'] == [0.0, 0.0, 0.0] and state['first_t'] is None
    assert GravityLearner(NOMINAL, prior_source='factory').prior.source == 'factory'
    assert GravityLearner(NOMINAL, prior_source='factory').prior_source == 'factory'
    # the smallest settings allowed
    small = GravityLearner(NOMINAL, rate_hz=0.5, bins_per_face=1, memory_s=0.5)
    assert (small.rate_hz, small.bins_per_face, small.memory_s) == (0.5, 1, 0.5)
    for kw, msg in ((dict(drift_offset_g=-1.0), '^drift_offset_g must'),
                    (dict(drift_gain=-1.0), '^drift_gain must')):
        with pytest.raises(ValueError, match=msg):
            GravityLearner(NOMINAL, **kw)


def test_a_learner_with_slopes_and_no_sd_follows_and_saves():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0), temperature=20.0)
    assert lrn.get_state()['temperature']['slope_sd'] is None
    assert lrn.get_state()['temperature']['slopes'] is None
    lrn._slopes = (np.array([0.5, 0.0, 0.0]), np.zeros(3), 20.0)
    cov = lrn._cov.copy()
    lrn._follow_temperature(2.0)
    assert lrn._theta[0] == 129.0
    np.testing.assert_array_equal(lrn._cov, cov)          # no sd: no widening
    g = GravityLearner(CalibrationMap([0.0] * 3, [0.5] * 3), rate_hz=RATE)
    g._slopes = (np.array([0.01, 0.0, 0.0]), np.array([0.1, 0.0, 0.0]), 20.0)
    g._follow_temperature(1.0)                             # gains of 0.55: products < 1
    np.testing.assert_allclose(g._theta, [0.01, 0.0, 0.0, 0.55, 0.5, 0.5], rtol=1e-12)


def test_noise_after_one_window_is_its_deviation():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    lrn.on_window(_win(0, dev=0.2))
    np.testing.assert_allclose(lrn.noise_g(), math.sqrt(math.pi / 2.0) * 0.2 / SENS,
                               rtol=1e-9)


def test_huber_outliers_and_quick_refits_are_counted_one_by_one():
    lrn = GravityLearner(NOMINAL, rate_hz=RATE, offset_std_g=0.001, gain_std=0.001)
    lrn.counts['outliers'] = 5
    lrn._update(NOMINAL.inverse(np.array([[0.0, 0.0, 1.2]]))[0].tolist(), 1e-6)
    assert lrn.counts['outliers'] == 6
    lrn.on_window(_win(0))
    lrn.counts['quick_refits'] = 7
    lrn._quick_refit()
    assert lrn.counts['quick_refits'] == 8


def test_quick_refit_in_g_units_and_refusing_a_nan(monkeypatch):
    lrn = GravityLearner(CalibrationMap([0.0] * 3, [0.5] * 3), rate_hz=RATE)
    half = CalibrationMap([0.0] * 3, [0.5] * 3)
    for k, g in enumerate(_sphere(8, 8)):
        lrn.on_window(_win(k * W, g=g, cal=half))
    theta = lrn._theta.copy()
    lrn.counts['refits_refused'] = 0
    lrn._theta = theta + np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    lrn._quick_refit()                                     # gains of 0.5: accepted
    assert lrn.counts['refits_refused'] == 0
    assert not np.array_equal(lrn._theta, theta + np.array([0.01, 0, 0, 0, 0, 0]))
    from accel_selfcal.core.gravity import fit as F

    def nan_fit(*a, **k):
        out = F._map_fit(*a, **k)
        theta = out[0].copy()
        theta[0] = np.nan
        return (theta,) + tuple(out[1:])
    monkeypatch.setattr(S, '_map_fit', nan_fit)
    before = lrn._theta.copy()
    lrn._quick_refit()
    assert lrn.counts['refits_refused'] == 1
    np.testing.assert_array_equal(lrn._theta, before)


_INTS = ('schedule', 'counts', 'index', 'count', 'bins_per_face', 'bands')


def _strings(x):
    """A writer that quotes its floats (YAML, a hand edit): '0.25' for 0.25."""
    if isinstance(x, bool) or x is None:
        return x
    if isinstance(x, float):
        return repr(x)
    if isinstance(x, dict):
        return {k: v if k in _INTS else _strings(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_strings(v) for v in x]
    return x


def test_a_state_with_its_numbers_quoted_restores_to_the_same_floats():
    """Every number of a state is read through float() or a float array, so a number
    written as its decimal string is read as its value, in every field alike."""
    lrn = GravityLearner(NOMINAL, rate_hz=RATE)
    for k, g in enumerate(_sphere(6, 6)):
        lrn.on_window(_win(k * W, g=g, dev=0.1), temperature=20.0 + k)
    lrn.quality()
    lrn._slopes = (np.array([1.5, -2.0, 3.0]), np.array([0.0, 1e-3, 0.0]), 20.0)
    lrn._slope_sd = np.array([1.0, 2.0, 3.0, 0.0, 1.0, 0.0])
    state = lrn.get_state()
    text = json.dumps(state, sort_keys=True)
    back = GravityLearner(NOMINAL, rate_hz=RATE)
    back.set_state(_strings(state))
    assert json.dumps(back.get_state(), sort_keys=True) == text
    assert back._bins.last.dtype == np.float64 and back._cross.dtype == np.float64
    # a window's temperature alike (as set_temperature's float() reads it)
    back.on_window(_win(40 * W), temperature=['25.5', '26.5'])
    assert back._temp_last == 26.0
