"""core/detector.py by value on constructed windows (from make mutate's survivors).

Windows of 4 uint8 samples whose ``m_i`` are known exactly (0, 1/3, 2/3, ...): every
flag, verdict, count, window start and mean pinned, the three streaming entries
(``update_many`` however the stream is cut, ``update_window``, ``update_xyz``) equal
sample for sample, settings changed mid-stream, gaps, and every bound of a saved state.
"""
import itertools

import numpy as np
import pytest

from accel_selfcal.core import detector
from accel_selfcal.core.detector import ActivityDetector, detect_activity
from accel_selfcal.core.errors import StateError


def windows_of(devs_x2):
    """Windows of 4 samples on x: 128, 128 + d, 128, 128 + d (m_i = d / 6 for d even)."""
    out = np.full((4 * len(devs_x2), 3), 128, dtype=np.uint8)
    for i, d in enumerate(devs_x2):
        out[4 * i + 1:4 * i + 4:2, 0] = 128 + d
    return out


RAW = windows_of([0, 2, 4, 0, 6, 2, 0, 0, 12, 2])   # m_i = 0, 1/3, 2/3, 0, 1, 1/3, ...
DEV = [0.0, 1 / 3, 2 / 3, 0.0, 1.0, 1 / 3, 0.0, 0.0, 2.0, 1 / 3]


def reference(devs, s, horizon=0, fixed_m=None, min_m=0.0):
    """Verdicts by the paper's rule on a running (or forgetting) mean, written out."""
    m, out = 0.0, []
    for n, d in enumerate(devs, 1):
        if fixed_m is None:
            m += (d - m) / (min(n, horizon) if horizon else n)
            ref = max(m, min_m)
        else:
            ref = fixed_m
        out.append(bool(ref > 0 and d / ref >= s))
    return out


def per_sample(det, raw, how):
    flags, closed = [], []
    for row in raw:
        if how == 'xyz':
            flag, win = det.update_xyz(float(row[0]), float(row[1]), float(row[2]))
        else:
            flag, win = det.update_window(row)
        flags.append(flag)
        if win is not None:
            closed.append(win)
    return np.array(flags, dtype=bool), closed


def cut(det, raw, sizes):
    flags, closed, pos = [], [], 0
    for size in itertools.cycle(sizes):
        if pos >= raw.shape[0]:
            break
        f, c = det.update_many(raw[pos:pos + size])
        assert f.dtype == bool and f.shape == (min(size, raw.shape[0] - pos),)
        flags.append(f)
        closed += c
        pos += size
    return np.concatenate(flags), closed


def same_windows(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.start == y.start and x.deviation == y.deviation and x.active == y.active
        assert np.array_equal(x.samples, y.samples) and np.array_equal(x.mean, y.mean)


def expected_flags(verdicts, w=4):
    """Each sample carries the last verdict at or before it; the closing one its own."""
    flags, last = [], False
    for v in verdicts:
        flags += [last] * (w - 1) + [v]
        last = v
    return flags


@pytest.mark.parametrize('s', [1.0, 2.0, 0.5, 3.0])
@pytest.mark.timeout(10)   # a stream that never ends fails here, in seconds (ms when well)
def test_streaming_flags_and_windows_pinned(s):
    det = ActivityDetector(4, s)
    flags, closed = det.update_many(RAW)
    want = reference(DEV, s)
    assert [w.deviation for w in closed] == DEV
    assert [w.active for w in closed] == want
    assert [w.start for w in closed] == list(range(0, 40, 4))
    assert flags.tolist() == expected_flags(want)
    assert closed[1].mean.tolist() == [129.0, 128.0, 128.0]
    assert closed[8].mean.tolist() == [134.0, 128.0, 128.0]
    assert closed[2].samples.dtype == np.float64
    assert closed[1].samples[:, 0].tolist() == [128.0, 130.0, 128.0, 130.0]
    assert det.n_windows == 10 and det.n_active == sum(want) and det.active is want[-1]
    assert det.m == pytest.approx(np.mean(DEV), rel=1e-15) and det.samples_seen == 40


@pytest.mark.parametrize('sizes', [(1,), (3,), (4,), (5,), (7, 1, 2), (40,), (2, 9, 4, 11),
                                   (6, 3)])
@pytest.mark.timeout(10)
def test_every_entry_and_every_cut_gives_the_same_stream(sizes):
    ref_flags, ref_closed = ActivityDetector(4, 1.0).update_many(RAW)
    for how in ('xyz', 'window'):
        flags, closed = per_sample(ActivityDetector(4, 1.0), RAW, how)
        assert flags.tolist() == ref_flags.tolist()
        same_windows(closed, ref_closed)
    det = ActivityDetector(4, 1.0)
    flags, closed = cut(det, RAW, sizes)
    assert flags.tolist() == ref_flags.tolist()
    same_windows(closed, ref_closed)
    assert det.n_windows == 10 and det.samples_seen == 40
    tail, _ = det.update_many(RAW[:3])   # a partial window: carries the last verdict
    assert tail.tolist() == [ref_flags[-1]] * 3 and det.samples_seen == 43


@pytest.mark.parametrize('horizon', [1, 2, 3, 5])
def test_forgetting_horizon_and_floor(horizon):
    det = ActivityDetector(4, 1.0, horizon_windows=horizon)
    _, closed = det.update_many(RAW)
    assert [w.active for w in closed] == reference(DEV, 1.0, horizon=horizon)
    m = 0.0
    for n, d in enumerate(DEV, 1):
        m += (d - m) / min(n, horizon)
    assert det.m == pytest.approx(m, rel=1e-12)
    for min_m in (0.5, 1.0, 2.0):
        det = ActivityDetector(4, 1.0, min_m=min_m)
        _, closed = det.update_many(RAW)
        assert [w.active for w in closed] == reference(DEV, 1.0, min_m=min_m)
    det = ActivityDetector(4, 1.0, fixed_m=0.5)
    _, closed = det.update_many(RAW)
    assert [w.active for w in closed] == reference(DEV, 1.0, fixed_m=0.5) and det.m == 0.5
    assert ActivityDetector(4, 1.0, fixed_m=0.0).update_many(RAW)[0].any() == False  # noqa
    assert det.last_score == pytest.approx(DEV[-1] / 0.5)


def test_settings_and_their_bounds():
    det = ActivityDetector(4, 1.0)
    assert det.m == 0.0 and det.n_active == 0 and det.n_windows == 0 and not det.active
    for bad in (2.5, -1, True):
        with pytest.raises(ValueError, match='horizon_windows'):
            ActivityDetector(4, 1.0, horizon_windows=bad)
    assert ActivityDetector(4, 1.0, horizon_windows=np.int64(3)).get_state()[
        'horizon_windows'] == 3
    for bad in (float('nan'), -1e-9, float('inf')):
        with pytest.raises(ValueError, match='fixed_m'):
            ActivityDetector(4, 1.0, fixed_m=bad)
        with pytest.raises(ValueError, match='min_m'):
            ActivityDetector(4, 1.0, min_m=bad)
    assert ActivityDetector(4, 1.0, fixed_m=0.0).m == 0.0


@pytest.mark.timeout(10)
def test_settings_change_at_a_window_boundary():
    # at rest (no window in progress) a new size or threshold applies at once
    det = ActivityDetector(4, 1.0)
    det.set_window_size(6)
    det.set_threshold(3.0)
    assert det.window_size == 6 and det.threshold == 3.0
    assert det.get_state()['pending_window_size'] is None
    assert det.get_state()['pending_threshold'] is None
    _, closed = det.update_many(RAW[:12])
    assert [len(w.samples) for w in closed] == [6, 6]
    # mid-window: the window in progress closes as begun
    det = ActivityDetector(4, 1.0)
    det.update_many(RAW[:6])
    det.set_window_size(8)
    det.set_threshold(0.5)
    assert det.window_size == 8 and det.threshold == 0.5
    state = det.get_state()
    assert state['window_size'] == 4 and state['pending_window_size'] == 8
    assert state['threshold'] == 1.0 and state['pending_threshold'] == 0.5
    _, closed = det.update_many(RAW[6:])
    assert [len(w.samples) for w in closed] == [4, 8, 8, 8, 8]
    assert [w.start for w in closed] == [4, 8, 16, 24, 32]
    assert det.get_state()['pending_window_size'] is None
    # the same by single samples
    det2 = ActivityDetector(4, 1.0)
    per_sample(det2, RAW[:6], 'xyz')
    det2.set_window_size(8)
    det2.set_threshold(0.5)
    _, closed2 = per_sample(det2, RAW[6:], 'xyz')
    same_windows(closed2, closed)


def test_a_gap_drops_the_window_in_progress_and_counts_the_time():
    det = ActivityDetector(4, 1.0)
    det.update_many(RAW[:6])           # one window closed, two samples in progress
    det.set_window_size(5)
    det.reset_window(7)
    assert det.samples_seen == 6 + 7 and det.window_size == 5
    assert det.get_state()['partial'] == []
    _, closed = det.update_many(RAW[:5])
    assert closed[0].start == 13 and len(closed[0].samples) == 5
    det = ActivityDetector(4, 1.0)
    det.update_many(RAW[:2])
    det.reset_window()
    assert det.samples_seen == 2
    det.reset_window(-5)
    assert det.samples_seen == 2
    _, closed = det.update_many(RAW[:4])
    assert closed[0].start == 2


@pytest.mark.filterwarnings('ignore:invalid value encountered')   # inf + -inf
def test_non_finite_samples_are_refused_and_not_taken_in():
    for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf], [np.inf, -np.inf, 0]):
        for how in ('xyz', 'window'):
            det = ActivityDetector(4, 1.0)
            det.update([1.0, 2.0, 3.0])
            with pytest.raises(ValueError, match='NaN or infinite'):
                if how == 'xyz':
                    det.update_xyz(*bad)
                else:
                    det.update_window(np.array(bad, dtype=float))
            assert det.samples_seen == 1 and det.get_state()['partial'] == [[1.0, 2.0, 3.0]]
            _, win = det.update_window([1.0, 2.0, 3.0])
            assert win is None
        with pytest.raises(ValueError, match='NaN or infinite'):
            ActivityDetector(4, 1.0).update_many(np.array([bad] * 4, dtype=float))


def test_update_many_refuses_bad_blocks():
    det = ActivityDetector(4, 1.0)
    for bad, match in ((np.zeros((4, 4)), r'shape \(N, 3\)'), (np.zeros(3), r'shape \(N, 3\)'),
                       (np.zeros((4, 3), dtype=bool), 'numeric'),
                       (np.zeros((4, 3), dtype=complex), 'numeric')):
        with pytest.raises(ValueError, match=match):
            det.update_many(bad)
    flags, closed = det.update_many(np.zeros((0, 3)))
    assert flags.shape == (0,) and closed == []


def test_batch_detect_pinned():
    res = detect_activity(RAW, 4, 1.0)
    assert res.deviation.tolist() == DEV and res.m == pytest.approx(np.mean(DEV), rel=1e-15)
    want = [d / res.m >= 1.0 for d in DEV]
    assert res.window_active.tolist() == want and res.window_active.dtype == bool
    assert res.sample_active.dtype == bool
    assert res.sample_active.tolist() == [v for v in want for _ in range(4)]
    assert res.window_size == 4 and res.threshold == 1.0 and res.n_windows == 10
    tail = detect_activity(np.vstack([RAW, RAW[:3]]), 4, 1.0)
    assert tail.sample_active[-3:].tolist() == [False] * 3
    short = detect_activity(RAW[:3], 4, 1.0)
    assert short.m == 0.0 and short.n_windows == 0 and short.sample_active.tolist() == [False] * 3
    for m, ok in ((0.0, True), (0.5, True), (2.0, True), (-1e-9, False),
                  (float('nan'), False), (float('inf'), False)):
        if ok:
            res = detect_activity(RAW, 4, 1.0, m=m)
            assert res.m == m
            assert res.window_active.tolist() == ([False] * 10 if m == 0 else
                                                  [d / m >= 1.0 for d in DEV])
        else:
            with pytest.raises(ValueError, match='m must be finite'):
                detect_activity(RAW, 4, 1.0, m=m)


def state_of(**changes):
    det = ActivityDetector(4, 1.0, horizon_windows=3, fixed_m=None)
    det.update_many(RAW[:10])
    state = det.get_state()
    state.update(changes)
    return state


def test_state_round_trip_with_pending_settings_and_a_fixed_m():
    for make in (lambda: ActivityDetector(4, 1.0, horizon_windows=3),
                 lambda: ActivityDetector(4, 1.0, fixed_m=0.25)):
        det = make()
        det.update_many(RAW[:10])
        det.set_window_size(8)
        det.set_threshold(0.5)
        state = det.get_state()
        assert set(state) == {'format', 'version', 'window_size', 'pending_window_size',
                              'threshold', 'pending_threshold', 'horizon_windows', 'fixed_m',
                              'm', 'n_windows', 'n_active', 'last_active', 'index', 'partial'}
        back = ActivityDetector(2, 9.0)
        back.set_state(state)
        assert back.get_state() == state
        assert back.window_size == 8 and back.threshold == 0.5 and back.m == det.m
        a, b = det.update_many(RAW[10:]), back.update_many(RAW[10:])
        assert a[0].tolist() == b[0].tolist()
        same_windows(a[1], b[1])
    det = ActivityDetector(4, 0.1)
    det.update_many(RAW[:8])
    assert det.active
    back = ActivityDetector(4, 0.1)
    back.set_state(det.get_state())
    assert back.active is True and back.n_active == det.n_active


@pytest.mark.parametrize('changes', [
    {}, {'horizon_windows': 0}, {'n_windows': 0, 'n_active': 0}, {'n_active': 2},
    {'index': 0}, {'m': 0.0}, {'fixed_m': 0.0}, {'fixed_m': 2.0},
    {'partial': [[1, 2, 3]] * 3}, {'partial': []}, {'pending_window_size': 6},
    {'pending_threshold': 0.5}])
def test_state_bounds_accepted(changes):
    ActivityDetector(4, 1.0).set_state(state_of(**changes))


def test_state_at_the_largest_window_is_accepted():
    big = detector._MAX_STATE_WINDOW
    ActivityDetector(4, 1.0).set_state(state_of(window_size=big, partial=[]))
    ActivityDetector(4, 1.0).set_state(state_of(pending_window_size=big))


@pytest.mark.parametrize('changes', [
    {'horizon_windows': -1}, {'n_windows': -1, 'n_active': 0}, {'n_active': -1},
    {'n_active': 3}, {'index': -1}, {'m': -1e-12}, {'m': float('nan')},
    {'fixed_m': -1.0}, {'fixed_m': float('nan')}, {'fixed_m': float('inf')},
    {'partial': [[1, 2, 3]] * 4}, {'partial': [[1, 2, float('nan')]]},
    {'partial': [['a', 'b', 'c']]}, {'window_size': detector._MAX_STATE_WINDOW + 1},
    {'pending_window_size': detector._MAX_STATE_WINDOW + 1}, {'pending_window_size': 1},
    {'pending_threshold': 0.0}, {'fixed_m': 'x'}, {'version': 2}, {'last_active': None}])
def test_state_bounds_refused(changes):
    state = state_of(**changes)
    if changes == {'last_active': None}:
        del state['last_active']
    det = ActivityDetector(4, 1.0)
    before = det.get_state()
    with pytest.raises(StateError):
        det.set_state(state)
    assert det.get_state() == before


def exact_stats(block):
    """Window mean and m_i of one (W, 3) block of integer values, exactly.

    ``m_i(axis) = sum |W a - S| / W^2`` in integers, one division at the end.
    """
    from fractions import Fraction
    a = np.asarray(block).astype(np.int64)
    w = a.shape[0]
    sums = a.sum(axis=0)
    dev = sum(int(v) for v in np.abs(w * a - sums).ravel())   # Python ints: no overflow
    return ([float(Fraction(int(v), w)) for v in sums], float(Fraction(dev, 3 * w * w)))


@pytest.mark.parametrize('dtype, lo, hi', [
    (np.uint8, 0, 255), (np.int8, -128, 127), (np.uint16, 0, 65535),
    (np.int16, -32768, 32767), (np.int32, -2 ** 31, 2 ** 31 - 1), (np.int64, -2 ** 40, 2 ** 40),
    (np.float32, -1000, 1000), (np.float64, -2 ** 20, 2 ** 20)])
@pytest.mark.parametrize('w', [2, 3, 127, 128, 129, 257, 16384, 16385])
def test_window_stats_exact_at_the_extremes_of_every_dtype(dtype, lo, hi, w):
    # the integer paths choose an int16, int32 or int64 work array by W and the span:
    # the extremes (lo, hi alternating, and one lone extreme) show any overflow
    from accel_selfcal.core.deviation import window_stats
    alt = np.where(np.arange(w) % 2 == 0, lo, hi)
    lone = np.full(w, lo)
    lone[w // 2] = hi
    ramp = np.linspace(lo, hi, w).round()
    block = np.stack([alt, lone, ramp], axis=1).astype(dtype)
    two = np.stack([block, block[::-1]])
    means, devs = window_stats(two)
    assert means.dtype == np.float64 and devs.dtype == np.float64
    assert means.shape == (2, 3) and devs.shape == (2,)
    want_mean, want_dev = exact_stats(block)
    # 8- and 16-bit integers: exact (integer arithmetic); the rest in float64, to the
    # rounding of a sum of W values
    exact = np.dtype(dtype).kind in 'iu' and np.dtype(dtype).itemsize <= 2
    atol = 0 if exact else 1e-12 * hi * w
    np.testing.assert_allclose(means[0], want_mean, rtol=1e-15, atol=atol)
    np.testing.assert_allclose(means[1], want_mean, rtol=1e-15, atol=atol)
    np.testing.assert_allclose(devs, [want_dev, want_dev], rtol=1e-12, atol=atol)


@pytest.mark.timeout(10)
def test_pending_settings_of_a_restored_state_apply_after_its_first_window():
    # a saved state may hold a pending size and threshold with no sample in progress:
    # the first window still closes at the old size, the next ones at the new
    det = ActivityDetector(4, 1.0)
    det.update_many(RAW[:8])
    state = det.get_state()
    state.update(pending_window_size=8, pending_threshold=0.5)
    ref_flags, ref_closed = [], []
    for entry in ('many', 'xyz'):
        back = ActivityDetector(4, 1.0)
        back.set_state(state)
        if entry == 'many':
            flags, closed = back.update_many(RAW[8:])
        else:
            flags, closed = per_sample(back, RAW[8:], 'xyz')
        assert [len(w.samples) for w in closed] == [4, 8, 8, 8]
        assert [w.start for w in closed] == [8, 12, 20, 28]
        assert back.threshold == 0.5 and back.window_size == 8
        if entry == 'many':
            ref_flags, ref_closed = flags, closed
        else:
            assert flags.tolist() == ref_flags.tolist()
            same_windows(closed, ref_closed)
    for pending in ({'pending_window_size': 8}, {'pending_threshold': 0.5}):
        state2 = dict(state, pending_window_size=None, pending_threshold=None)
        state2.update(pending)
        a, b = ActivityDetector(4, 1.0), ActivityDetector(4, 1.0)
        a.set_state(state2)
        b.set_state(state2)
        fa, ca = a.update_many(RAW[8:])
        fb, cb = per_sample(b, RAW[8:], 'window')
        assert fa.tolist() == fb.tolist()
        same_windows(ca, cb)


def test_last_score_is_the_last_windows_m_i_over_m():
    det = ActivityDetector(4, 1.0)
    assert det.last_score == 0.0
    det.update_many(np.full((4, 3), 128.0))     # m_i = 0, m = 0: no score
    assert det.last_score == 0.0 and det.m == 0.0
    det.update_many(RAW[4:8])                   # m_i = 1/3, m = 1/6
    assert det.last_score == pytest.approx(2.0, rel=1e-15)


@pytest.mark.timeout(10)
def test_flags_of_blocks_inside_a_window_carry_the_last_verdict():
    det = ActivityDetector(4, 0.1)
    det.update_many(RAW[:8])
    assert det.active is True
    for a, b in ((8, 9), (9, 11)):          # the window in progress is not completed
        assert det.update_many(RAW[a:b])[0].tolist() == [True] * (b - a)
    state = det.get_state()
    state.update(partial=[], pending_window_size=8)
    back = ActivityDetector(4, 0.1)
    back.set_state(state)
    flags, closed = back.update_many(RAW[8:12])   # exactly one window, a size pending
    assert flags[:3].tolist() == [True] * 3 and len(closed) == 1


@pytest.mark.parametrize('dtype', [np.float32, np.float64])
def test_window_stats_of_fractional_floats(dtype):
    # floats never take the integer path: a fraction would be cut off there
    from accel_selfcal.core.deviation import window_stats
    block = np.array([[0.25, 1.5, -2.75], [0.75, 1.0, -2.25], [0.5, 2.0, -2.5],
                      [0.5, 1.5, -2.5]], dtype=dtype)
    means, devs = window_stats(block[None])
    assert means.tolist() == [[0.5, 1.5, -2.5]]
    assert devs.tolist() == [(0.125 + 0.25 + 0.125) / 3]
