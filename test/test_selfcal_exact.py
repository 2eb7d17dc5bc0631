"""The paper's method (core/selfcal.py) on constructed data, computed here by hand: the
relative offset's ranks and ties, the means, medians and mean length over the active
samples, both prescale readings, and the errors (from make mutate's survivors)."""
import numpy as np
import pytest

from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.selfcal import (calibrate_gietzelt, paper_map, relative_offset)


@pytest.mark.parametrize('means,want', [
    ([151.0, 128.0, 127.0], [23 / 24, 0.0, -1 / 24]),
    ([127.0, 151.0, 128.0], [-1 / 24, 23 / 24, 0.0]),
    ([128.0, 127.0, 151.0], [0.0, -1 / 24, 23 / 24]),
    ([10.0, 10.0, 4.0], [0.0, 0.0, -1.0]),        # a tie ranks in axis order: x first
    ([4.0, 10.0, 10.0], [-1.0, 0.0, 0.0]),
    ([10.0, 4.0, 10.0], [0.0, -1.0, 0.0]),
    ([5.0, 5.0, 5.0], [0.0, 0.0, 0.0]),
    ([-1.0, 2.0, 0.5], [-0.5, 0.5, 0.0]),
])
def test_relative_offset_by_rank(means, want):
    np.testing.assert_allclose(relative_offset(means), want, atol=1e-15)
    np.testing.assert_allclose(relative_offset(np.array(means)[None]), want, atol=1e-15)


def _raw(active_rows, still_rows):
    return np.vstack([active_rows, still_rows]).astype(np.uint8)


ACTIVE = np.array([[140, 120, 100], [150, 130, 104], [160, 126, 101], [141, 122, 99]])
STILL = np.array([[128, 128, 151]] * 4)


@pytest.mark.parametrize('dtype', [np.uint8, np.int32, np.float64])
def test_batch_mean_and_length_over_the_active_samples_by_hand(dtype):
    raw = np.vstack([ACTIVE, STILL]).astype(dtype)
    active = np.array([1, 1, 1, 1, 0, 0, 0, 0], dtype=bool)
    cal = calibrate_gietzelt(raw, 4, 1.0, active=active)
    m = ACTIVE.mean(axis=0)
    length = np.linalg.norm(ACTIVE - m, axis=1).mean()
    off = relative_offset(m)
    np.testing.assert_allclose(cal.offset, m - 2 * length * off, rtol=1e-12)
    np.testing.assert_allclose(cal.sensitivity, 2 * length, rtol=1e-12)
    assert cal.info['active_samples'] == 4 and cal.info['statistic'] == 'mean'
    np.testing.assert_allclose(cal.info['stat_means'], m)
    assert cal.info['mean_length'] == pytest.approx(length, rel=1e-12)
    assert cal.info['prescale'] == 'active' and cal.method == 'gietzelt2008'
    # prescale over all samples: the still ones count in L
    every = calibrate_gietzelt(raw, 4, 1.0, active=active, prescale='all')
    full = np.linalg.norm(np.vstack([ACTIVE, STILL]) - m, axis=1).mean()
    assert every.info['mean_length'] == pytest.approx(full, rel=1e-12)
    np.testing.assert_allclose(every.sensitivity, 2 * full, rtol=1e-12)


@pytest.mark.parametrize('dtype', [np.uint8, np.int16, np.float64])
def test_batch_median_is_numpys_median_of_the_active_samples(dtype):
    rng = np.random.default_rng(3)
    act = rng.integers(90, 170, size=(10, 3))        # an even count: the mean of two
    raw = np.vstack([act, STILL]).astype(dtype)
    active = np.r_[np.ones(10, bool), np.zeros(4, bool)]
    cal = calibrate_gietzelt(raw, 4, 1.0, statistic='median', active=active)
    med = np.median(act, axis=0)
    np.testing.assert_array_equal(cal.info['stat_means'], med)
    length = np.linalg.norm(act - med, axis=1).mean()
    assert cal.info['mean_length'] == pytest.approx(length, rel=1e-12)
    np.testing.assert_allclose(cal.sensitivity, 2 * length, rtol=1e-12)
    low = np.vstack([act - 80, STILL - 80]).astype(np.int64)   # values from 10 up
    cal = calibrate_gietzelt(low, 4, 1.0, statistic='median', active=active)
    np.testing.assert_array_equal(cal.info['stat_means'], med - 80)
    wide = np.vstack([act * 1000, STILL]).astype(np.int64)      # a span over 2^16
    cal = calibrate_gietzelt(wide, 4, 1.0, statistic='median', active=active)
    np.testing.assert_array_equal(cal.info['stat_means'], np.median(act * 1000, axis=0))


def test_batch_with_the_detector_selects_its_active_windows():
    rng = np.random.default_rng(5)
    still = np.clip(np.round(np.array([128, 128, 151]) + rng.normal(0, 0.3, (40, 3))), 0, 255)
    moving = np.clip(np.round(np.array([128, 128, 151]) + rng.normal(0, 12, (40, 3))), 0, 255)
    raw = np.vstack([still, moving, still, moving]).astype(np.uint8)
    cal = calibrate_gietzelt(raw, 20, 1.0)
    mv = np.vstack([moving, moving]).astype(float)
    assert cal.info['active_samples'] == 80
    np.testing.assert_allclose(cal.info['stat_means'], mv.mean(axis=0), rtol=1e-12)


def test_refusals():
    raw = np.vstack([ACTIVE, STILL]).astype(np.uint8)
    with pytest.raises(InsufficientDataError, match='1 active samples'):
        calibrate_gietzelt(raw, 4, 1.0, active=np.eye(1, 8, dtype=bool)[0])
    with pytest.raises(InsufficientDataError, match='do not move'):
        calibrate_gietzelt(raw, 4, 1.0, active=np.r_[np.zeros(4, bool), np.ones(4, bool)])
    two = np.zeros(8, bool)
    two[[0, 7]] = True     # two samples are enough
    assert calibrate_gietzelt(raw, 4, 1.0, active=two).info['active_samples'] == 2
    for kw, match in ((dict(statistic='mode'), "statistic must be 'mean' or 'median'"),
                      (dict(prescale='some'), "prescale must be 'active' or 'all'"),
                      (dict(active=np.ones(7, bool)), r'active must have shape \(8,\)')):
        with pytest.raises(ValueError, match=match):
            calibrate_gietzelt(raw, 4, 1.0, **kw)
    with pytest.raises(ValueError, match=r'raw must have shape \(N, 3\)'):
        calibrate_gietzelt(raw[:, :2], 4, 1.0)
    for bad in (0.0, -1.0, float('nan'), float('inf')):
        with pytest.raises(InsufficientDataError, match='do not move'):
            paper_map([1.0, 2.0, 3.0], bad)
    cal = paper_map([151.0, 128.0, 127.0], 11.5, method='x', source='t')
    assert cal.method == 'x' and cal.info == {'source': 't'}
    np.testing.assert_allclose(cal.offset, np.array([151.0, 128.0, 127.0])
                               - 23.0 * relative_offset([151.0, 128.0, 127.0]))


# -- the streaming learner against the batch method, window by window ------------------------
def _windows(seed=8, n=12, w=6):
    from accel_selfcal.core.detector import Window
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        active = bool(k % 3)
        spread = 20 if active else 1
        s = np.clip(np.round(np.array([130, 126, 150]) + rng.normal(0, spread, (w, 3))),
                    0, 255)
        out.append(Window(k * w, s, s.mean(axis=0), float(spread), active))
    return out


@pytest.mark.parametrize('statistic', ['median', 'mean'])
@pytest.mark.parametrize('prescale', ['active', 'all'])
def test_online_learner_equals_the_batch_method_on_the_same_windows(statistic, prescale):
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    wins = _windows()
    learner = OnlineSelfCalibrator(statistic=statistic, prescale=prescale, warmup_windows=3)
    seen = []
    for k, win in enumerate(wins):
        learner.on_window(win)
        seen.append(win)
        n_active = sum(w.active for w in seen)
        cal = learner.calibration()
        if n_active < 3:
            assert cal is None, k
            continue
        raw = np.vstack([w.samples for w in seen]).astype(np.uint8)
        active = np.concatenate([np.full(len(w.samples), w.active) for w in seen])
        batch = calibrate_gietzelt(raw, 6, 1.0, statistic=statistic, active=active,
                                   prescale=prescale)
        np.testing.assert_allclose(learner.current_statistic(), batch.info['stat_means'],
                                   rtol=1e-12)
        assert learner.mean_length() == pytest.approx(batch.info['mean_length'], abs=0.06)
        np.testing.assert_allclose(cal.offset, batch.offset, atol=0.2)
        np.testing.assert_allclose(cal.sensitivity, batch.sensitivity, atol=0.12)
        assert cal.info['active_windows'] == n_active and cal.method == 'gietzelt2008'
    st = learner.stats()
    assert (st['active_windows'], st['passive_windows']) == (8, 4) and st['warmup_done']


def test_online_learner_checks_its_settings():
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    for kw, match in ((dict(input_min=5, input_max=5), 'need finite input_min < input_max'),
                      (dict(horizon_windows=-1), 'horizon_windows must be an integer >= 0'),
                      (dict(horizon_windows=2.5), 'horizon_windows must be an integer'),
                      (dict(warmup_windows=0), 'warmup_windows must be an integer >= 1'),
                      (dict(statistic='mode'), 'statistic must be'),
                      (dict(prescale='x'), 'prescale must be')):
        with pytest.raises(ValueError, match=match):
            OnlineSelfCalibrator(**kw)
    learner = OnlineSelfCalibrator(horizon_windows=4)
    assert learner.decay == 0.75 and OnlineSelfCalibrator().decay == 1.0
    assert learner.length_tol == pytest.approx(2e-4 * 255)
    assert learner.current_statistic() is None and learner.mean_length() is None
    assert learner.calibration() is None


# -- the learner's state ----------------------------------------------------------------------
def _learned(**kw):
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    learner = OnlineSelfCalibrator(warmup_windows=2, **kw)
    for win in _windows():
        learner.on_window(win)
    return learner


@pytest.mark.parametrize('kw', [{}, dict(integer_input=False, input_min=-8.0, input_max=300.0,
                                         n_bins=512, joint_bins=256, length_tol=0.5,
                                         statistic='mean', horizon_windows=5)])
def test_state_round_trip_continues_exactly(kw):
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    a = _learned(**kw)
    b = OnlineSelfCalibrator()
    b.set_state(a.get_state())
    assert (b.length_tol, b.horizon_windows, b.integer_input) == (a.length_tol,
                                                                  a.horizon_windows,
                                                                  a.integer_input)
    assert b._median.n_bins == a._median.n_bins and b._joint.n_bins == a._joint.n_bins
    assert b.calibration() == a.calibration()
    for win in _windows(seed=9, n=4):
        a.on_window(win)
        b.on_window(win)
    np.testing.assert_array_equal(b.calibration().offset, a.calibration().offset)
    np.testing.assert_array_equal(b.calibration().sensitivity, a.calibration().sensitivity)
    st = a.stats()
    assert set(st) == {'active_windows', 'passive_windows', 'warmup_done', 'joint_cells',
                       'length_recomputes'}
    assert st['joint_cells'] == len(a._joint) > 0 and st['length_recomputes'] >= 1
    fresh = OnlineSelfCalibrator(warmup_windows=2)
    assert not fresh.stats()['warmup_done']
    fresh.on_window(_windows()[1])
    assert not fresh.stats()['warmup_done']
    fresh.on_window(_windows()[2])
    assert fresh.stats()['warmup_done']   # exactly warmup_windows active windows


def _bad(change):
    state = _learned().get_state()
    change(state)
    return state


@pytest.mark.parametrize('change', [
    lambda s: s.update(version=2), lambda s: s.update(format='x'),
    lambda s: s.update(weight=-1.0), lambda s: s.update(len_weight=float('nan')),
    lambda s: s.update(length_sum=-0.5), lambda s: s.update(active_windows=-1),
    lambda s: s.update(passive_windows=-2), lambda s: s.update(sum=[1.0, 2.0]),
    lambda s: s.update(m_cached=[1.0, float('inf'), 2.0]),
    lambda s: s['joint'].update(scale=0.0), lambda s: s['joint'].update(scale=float('nan')),
    lambda s: s['joint'].update(weights=[-1.0] + s['joint']['weights'][1:]),
    lambda s: s['joint'].update(weights=[float('nan')] + s['joint']['weights'][1:]),
    lambda s: s['joint'].update(codes=[-1] + s['joint']['codes'][1:]),
    lambda s: s['joint'].update(codes=s['joint']['codes'][:-1] + [256 ** 3]),
    lambda s: s['joint'].update(codes=s['joint']['codes'][:1] * 2 + s['joint']['codes'][2:]),
    lambda s: s['joint'].update(weights=s['joint']['weights'][:-1]),
    lambda s: s['joint'].update(n_bins=128),
    lambda s: s['median'].update(integer=False),
])
def test_bad_learner_states_are_refused(change):
    from accel_selfcal.core.errors import StateError
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    with pytest.raises(StateError):
        OnlineSelfCalibrator().set_state(_bad(change))


def test_joint_counts_state_edges():
    from accel_selfcal.core.selfcal import JointCounts
    j = JointCounts(4)
    j.add(j.encode(np.array([[0, 0, 0], [3, 3, 3], [1, 2, 3]])))
    back = JointCounts.from_state(j.get_state())
    np.testing.assert_array_equal(back.codes, [0, 27, 63])
    np.testing.assert_array_equal(back.decode(back.codes), [[0, 0, 0], [1, 2, 3], [3, 3, 3]])
    state = j.get_state()
    state['weights'] = [0.0, 1.0, 1.0]          # a faded cell of weight 0 is allowed
    assert JointCounts.from_state(state).weights.tolist() == [0.0, 1.0, 1.0]
    state['codes'] = [0, 27, 64]                # one past the last cell
    with pytest.raises(ValueError):
        JointCounts.from_state(state)
    state['codes'] = [[0, 27, 63]]              # any shape, read flat
    assert JointCounts.from_state(state).codes.tolist() == [0, 27, 63]
    assert JointCounts.from_state(dict(state, codes=[0.0, 27.0, 63.0])).codes.dtype == np.int64


@pytest.mark.parametrize('lo, hi', [(0, 1000), (300, 900), (-500, 20), (7, 7), (0, 1 << 16),
                                    (0, (1 << 16) + 1), (-70000, 70000)])
def test_integer_median_equals_numpys_over_any_integer_range(lo, hi):
    from accel_selfcal.core.selfcal import _integer_median
    rng = np.random.default_rng(lo & 0xFFFF)
    for n in (1, 2, 5, 6):
        values = rng.integers(lo, hi + 1, (n, 3))
        values[0] = lo
        values[-1] = hi
        got = _integer_median(values)
        np.testing.assert_array_equal(got, np.median(values, axis=0))


def test_joint_counts_decay_is_lazy_then_folded_and_pruned():
    from accel_selfcal.core.selfcal import JointCounts
    j = JointCounts(4)
    j.add(j.encode(np.array([[0, 0, 0], [1, 2, 3], [1, 2, 3]])))
    j.decay(0.5)
    assert j.scale == 0.5 and len(j) == 2 and j.weights.tolist() == [1.0, 2.0]
    j.decay(0.5)
    assert j.scale == 0.25 and j.weights.tolist() == [1.0, 2.0]
    j.add(j.encode(np.array([[3, 3, 3]])))   # weight 1 now: 1 / scale held
    assert len(j) == 3 and j.weights.tolist() == [1.0, 2.0, 4.0]
    # the scale folds into the weights when it would underflow (under 1e-100), and the
    # cells whose weight is then under 1e-12 are dropped
    j.decay(1e-100)
    assert j.scale == 1.0 and j.codes.size == 0 and j.weights.size == 0 and len(j) == 0
    k = JointCounts(4)
    k.add(k.encode(np.array([[1, 1, 1], [2, 2, 2], [3, 3, 3]])))
    k.merge()
    k.weights = np.array([2e89, 0.5e89, 3e100])   # after a fold by 1e-101: 2e-12, 5e-13, 3e-1
    k.decay(1e-101)
    assert k.scale == 1.0
    assert k.codes.tolist() == k.encode(np.array([[1, 1, 1], [3, 3, 3]])).tolist()
    np.testing.assert_allclose(k.weights, [2e-12, 0.3], rtol=1e-12)
    assert k.weighted_length_sum(lambda idx: idx.astype(float), np.zeros(3)) == \
        pytest.approx(2e-12 * np.sqrt(3) + 0.3 * np.sqrt(27), rel=1e-12)


def _win(samples, active=True):
    from accel_selfcal.core.detector import Window
    arr = np.asarray(samples, dtype=float)
    return Window(0, arr, arr.mean(axis=0), 1.0, active)


def test_online_grid_indices_and_centres_with_clipping():
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    ints = OnlineSelfCalibrator(input_min=10.0, input_max=20.0)
    samples = np.array([[5.0, 10.0, 10.4], [10.6, 15.0, 20.0], [25.0, 19.5, 19.4]])
    idx = ints._joint_idx(samples)
    assert idx.dtype == np.int64
    assert idx.tolist() == [[0, 0, 0], [1, 5, 10], [10, 10, 9]]
    assert ints._centres(idx).tolist() == [[10.0, 10.0, 10.0], [11.0, 15.0, 20.0],
                                           [20.0, 20.0, 19.0]]
    floats = OnlineSelfCalibrator(integer_input=False, input_min=-2.0, input_max=2.0,
                                  joint_bins=8)           # step 0.5
    samples = np.array([[-3.0, -2.0, -1.9], [0.0, 0.26, 1.99], [2.0, 5.0, -0.01]])
    idx = floats._joint_idx(samples)
    assert idx.dtype == np.int64
    assert idx.tolist() == [[0, 0, 0], [4, 4, 7], [7, 7, 3]]
    assert floats._centres(idx).tolist() == [[-1.75, -1.75, -1.75], [0.25, 0.25, 1.75],
                                             [1.75, 1.75, -0.25]]


def test_online_forgetting_scales_every_sum_by_the_decay():
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    learner = OnlineSelfCalibrator(statistic='mean', horizon_windows=4)   # decay 0.75
    a = np.array([[100.0, 120.0, 140.0]] * 2 + [[110.0, 130.0, 150.0]] * 2)
    learner.on_window(_win(a))
    assert learner.weight == 4.0 and learner.len_weight == 4.0
    learner.on_window(_win(a + 10.0))
    assert learner.weight == 0.75 * 4 + 4 and learner.len_weight == 0.75 * 4 + 4
    np.testing.assert_allclose(learner.sum, 0.75 * a.sum(axis=0) + (a + 10).sum(axis=0),
                               rtol=1e-15)
    np.testing.assert_allclose(learner.current_statistic(), learner.sum / 7.0, rtol=1e-15)
    keep = OnlineSelfCalibrator(statistic='mean')
    keep.on_window(_win(a))
    keep.on_window(_win(a + 10.0))
    assert keep.weight == 8.0 and keep.sum.tolist() == (2 * a.sum(axis=0) + 40).tolist()


def test_online_calibration_info_and_warmup():
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    learner = OnlineSelfCalibrator(warmup_windows=2)
    assert learner.calibration() is None and learner.mean_length() is None
    assert learner.get_state()['m_cached'] is None       # a fresh learner's state
    a = np.array([[100, 120, 140], [104, 120, 140], [100, 126, 140], [100, 120, 148]])
    learner.on_window(_win(a))
    assert learner.calibration() is None                 # one window of two
    learner.on_window(_win(a, active=False))
    assert learner.calibration() is None                 # passive: not counted
    learner.on_window(_win(a))
    cal = learner.calibration()
    stat = np.median(np.vstack([a, a]), axis=0)
    length = float(np.linalg.norm(np.vstack([a, a]) - stat, axis=1).mean())
    assert cal.method == 'gietzelt2008'
    assert cal.info == {'active_windows': 2, 'statistic': 'median',
                        'mean_length': pytest.approx(length, rel=1e-12)}
    np.testing.assert_allclose(cal.sensitivity, [2 * length] * 3, rtol=1e-12)
    assert learner.calibration() is cal                  # not rebuilt while unchanged
    learner.on_window(_win(a + 1))
    assert learner.calibration() is not cal
    still = OnlineSelfCalibrator()
    still.on_window(_win(np.full((4, 3), 128.0)))
    assert still.calibration() is None                   # no motion: length 0


def test_online_from_config_and_zero_state_bounds():
    from types import SimpleNamespace
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    cfg = SimpleNamespace(statistic='mean', integer_input=False, input_min=-4.0,
                          input_max=4.0, horizon_windows=7, warmup_windows=0)
    learner = OnlineSelfCalibrator.from_config(cfg)
    assert (learner.statistic, learner.integer_input, learner.input_min, learner.input_max,
            learner.horizon_windows, learner.warmup_windows, learner.prescale) == \
        ('mean', False, -4.0, 4.0, 7, 1, 'active')
    cfg.prescale, cfg.warmup_windows = 'all', 3
    learner = OnlineSelfCalibrator.from_config(cfg)
    assert learner.prescale == 'all' and learner.warmup_windows == 3
    # zero sums and counts are a valid state (a fresh learner's)
    fresh = OnlineSelfCalibrator()
    state = fresh.get_state()
    assert (state['weight'], state['len_weight'], state['length_sum'],
            state['active_windows'], state['passive_windows']) == (0.0, 0.0, 0.0, 0, 0)
    back = OnlineSelfCalibrator(statistic='mean')
    back.set_state(state)
    assert back.get_state() == state and back.calibration() is None
    from accel_selfcal.core.errors import StateError
    for change in (dict(len_weight=-1.0), dict(weight=float('nan')),
                   dict(length_sum=float('inf'))):
        with pytest.raises(StateError):
            OnlineSelfCalibrator().set_state(dict(state, **change))
    other = dict(state, joint=dict(state['joint'], n_bins=2048))
    with pytest.raises(StateError):
        OnlineSelfCalibrator().set_state(other)


def test_joint_counts_merge_at_the_bound_and_one_cell():
    from accel_selfcal.core.selfcal import JointCounts
    j = JointCounts(4)
    assert j._pend_n == 0 and j.codes.dtype == np.int64
    assert j.weighted_length_sum(lambda idx: idx.astype(float), np.zeros(3)) == 0.0
    j.add(np.zeros(JointCounts._MERGE_AT - 1, dtype=np.int64))
    assert j._pend_n == JointCounts._MERGE_AT - 1 and j.codes.size == 0   # still pending
    j.add(np.array([63], dtype=np.int64))                                  # at the bound
    assert j._pend_n == 0 and j._pend_codes == [] and j.codes.tolist() == [0, 63]
    assert j.weights.tolist() == [JointCounts._MERGE_AT - 1.0, 1.0]
    j.add(np.array([63, 21], dtype=np.int64))
    assert j._pend_n == 2 and len(j) == 3 and j._pend_n == 0
    one = JointCounts(4)
    one.add(one.encode(np.array([[1, 2, 2]])))
    assert one.weighted_length_sum(lambda idx: idx.astype(float), np.zeros(3)) == 3.0


def test_online_defaults_and_ranges():
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator
    d = OnlineSelfCalibrator()
    assert d.warmup_windows == 1 and d.stats()['length_recomputes'] == 0
    assert d.current_statistic() is None and d.mean_length() is None
    m = OnlineSelfCalibrator(statistic='mean')
    assert m.current_statistic() is None
    f = OnlineSelfCalibrator(integer_input=False, input_min=-8.0, input_max=300.0)
    assert f._median.n_bins == 4096 and f._joint.n_bins == 1024 and not f._median.integer
    assert f.length_tol == pytest.approx(2e-4 * 308.0, rel=1e-15)
    wide = OnlineSelfCalibrator(input_min=0.0, input_max=1000.0)
    assert wide._median.integer and wide._median.n_bins == 1001 and wide._joint.n_bins == 1001
    a = np.array([[900.0, 10.0, 500.0], [950.0, 12.0, 510.0], [990.0, 14.0, 505.0],
                  [920.0, 16.0, 515.0]])
    wide.on_window(_win(a))
    assert wide.current_statistic().tolist() == np.median(a, axis=0).tolist()
    h = OnlineSelfCalibrator(horizon_windows=2)            # the median forgets too
    assert h._median.decay == 0.5


def test_batch_refuses_a_bad_shape():
    with pytest.raises(ValueError, match=r'\(N, 3\)'):
        calibrate_gietzelt(np.zeros((40, 4)), 4, 1.0)
    with pytest.raises(ValueError, match=r'\(N, 3\)'):
        calibrate_gietzelt(np.zeros(40), 4, 1.0)


def test_relative_offset_in_g_and_of_unsigned_means():
    np.testing.assert_allclose(relative_offset([0.5, 0.2, 0.0]), [0.6, 0.0, -0.4], atol=1e-15)
    np.testing.assert_allclose(relative_offset([0.01, 0.03, 0.02]), [-0.5, 0.5, 0.0],
                               atol=1e-12)
    u8 = np.array([151, 128, 127], dtype=np.uint8)      # -m of uint8 would wrap
    np.testing.assert_allclose(relative_offset(u8), [23 / 24, 0.0, -1 / 24], atol=1e-15)


def test_batch_active_as_ints_and_float32_means():
    raw = np.vstack([ACTIVE, STILL]).astype(np.float64)
    as_bool = calibrate_gietzelt(raw, 4, 1.0, active=np.array([1] * 4 + [0] * 4, bool))
    as_int = calibrate_gietzelt(raw, 4, 1.0, active=[1, 1, 1, 1, 0, 0, 0, 0])
    assert as_int == as_bool and as_int.info['active_samples'] == 4
    rng = np.random.default_rng(8)
    r32 = (128 + rng.normal(0, 20, (4000, 3))).astype(np.float32)
    act = np.ones(4000, bool)
    got = calibrate_gietzelt(r32, 4, 1.0, statistic='mean', active=act)
    want = r32.astype(np.float64).sum(axis=0) / 4000
    np.testing.assert_array_equal(got.info['stat_means'], want)
