"""Tests of the paper's activity detector, batch and streaming (core/detector.py)."""
import json

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from accel_selfcal.core.detector import ActivityDetector, detect_activity
from accel_selfcal.core.errors import StateError


def counts(n=6000, seed=0):
    """Return 8-bit counts alternating still and moving phases (20 Hz)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 20.0
    moving = (np.sin(t / 17.0) > 0.2)[:, None]
    amp = rng.uniform(2.0, 8.0, 3)
    sig = 128.0 + np.array([23.0, 1.0, -3.0]) + moving * amp * np.sin(
        2 * np.pi * 1.8 * t[:, None] + rng.uniform(0, 6, 3))
    return np.clip(np.rint(sig + rng.normal(0, 0.8, (n, 3))), 0, 255).astype(np.uint8)


def stream(det, data, splits):
    flags, closed, pos = [], [], 0
    for cut in list(splits) + [len(data)]:
        f, c = det.update_many(data[pos:cut])
        flags.append(f)
        closed += c
        pos = cut
    return np.concatenate(flags), closed


def test_batch_flags_still_and_moving_windows():
    still = np.full((40, 3), 100.0)
    moving = 100.0 + 10.0 * np.sin(np.arange(60))[:, None] * np.ones(3)
    res = detect_activity(np.vstack([still, moving, still[:7]]), 20, 0.5)
    assert res.n_windows == 5
    assert res.window_active.tolist() == [False, False, True, True, True]
    assert res.sample_active.shape == (107,)
    assert not res.sample_active[100:].any(), 'the trailing partial window is not judged'
    assert res.m == pytest.approx(res.deviation.mean())


def test_deviation_is_mean_absolute_deviation_over_axes():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(30, 3))
    res = detect_activity(x, 10, 0.5)
    w = x.reshape(3, 10, 3)
    expect = np.abs(w - w.mean(axis=1, keepdims=True)).mean(axis=1).mean(axis=1)
    np.testing.assert_allclose(res.deviation, expect, rtol=1e-12)


@pytest.mark.parametrize('dtype', [np.uint8, np.float64])
@settings(max_examples=25, deadline=None)
@given(splits=st.lists(st.integers(0, 6000), max_size=8), window=st.integers(2, 64),
       s=st.floats(0.2, 2.0))
def test_streaming_verdicts_equal_batch_with_m_frozen(dtype, splits, window, s):
    data = counts().astype(dtype)
    batch = detect_activity(data, window, s)
    det = ActivityDetector(window, s, fixed_m=batch.m)
    flags, closed = stream(det, data, sorted(splits))
    assert len(closed) == batch.n_windows
    assert [w.active for w in closed] == batch.window_active.tolist()
    assert np.array_equal([w.deviation for w in closed], batch.deviation)
    # the causal flag: the verdict of the last window closed at or before the sample
    k = np.arange(len(data))
    last = (k + 1) // window - 1
    expect = np.where(last >= 0, batch.window_active[np.maximum(last, 0)], False)
    expect[batch.n_windows * window:] = batch.window_active[-1]
    assert np.array_equal(flags, expect)


def test_streaming_equals_batch_on_non_integer_floats():
    rng = np.random.default_rng(5)
    data = counts() * 0.0314 + rng.normal(0, 1e-3, (6000, 3))
    batch = detect_activity(data, 25, 0.9)
    det = ActivityDetector(25, 0.9, fixed_m=batch.m)
    _, closed = stream(det, data, [7, 500, 501, 3333])
    assert np.array_equal([w.deviation for w in closed], batch.deviation)
    assert [w.active for w in closed] == batch.window_active.tolist()


def test_per_sample_update_equals_block():
    data = counts(2000)
    a = ActivityDetector(20, 0.8)
    b = ActivityDetector(20, 0.8)
    one = np.array([a.update(row) for row in data])
    block, _ = b.update_many(data)
    assert np.array_equal(one, block)
    assert a.m == b.m and a.n_active == b.n_active


@settings(max_examples=30, deadline=None)
@given(scale=st.floats(1e-3, 1e3),
       offset=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
       s=st.floats(0.3, 1.5))
def test_same_threshold_same_flags_for_any_scale_and_offset(scale, offset, s):
    data = counts(3000, seed=1)
    base = detect_activity(data, 20, s)
    moved = detect_activity(data * scale + np.asarray(offset), 20, s)
    assert np.array_equal(base.window_active, moved.window_active)


def test_paper_example_counts_and_plus_minus_4g():
    data = counts(6000, seed=2)
    as_g = data.astype(float) * (8.0 / 255.0) - 4.0
    for s in (0.5, 1.0, 1.2):
        assert np.array_equal(detect_activity(data, 40, s).sample_active,
                              detect_activity(as_g, 40, s).sample_active)


def test_running_m_is_average_of_windows_and_horizon_forgets():
    data = counts(4000)
    det = ActivityDetector(20, 1.0)
    _, closed = det.update_many(data)
    assert det.m == pytest.approx(np.mean([w.deviation for w in closed]), rel=1e-12)
    quiet = np.full((4000, 3), 128.0)
    plain = ActivityDetector(20, 1.0)
    fast = ActivityDetector(20, 1.0, horizon_windows=10)
    for det in (plain, fast):
        det.update_many(data)
        det.update_many(quiet)
    assert fast.m < 0.01 * plain.m


def test_settings_take_effect_from_next_window_and_keep_m():
    data = counts(1000)
    det = ActivityDetector(20, 1.0)
    det.update_many(data[:210])
    m = det.m
    det.set_window_size(50)
    det.set_threshold(0.7)
    assert det.window_size == 50 and det.threshold == 0.7
    _, closed = det.update_many(data[210:400])
    assert det.m != m and det.n_windows == 10 + 1 + 3
    assert [w.samples.shape[0] for w in closed] == [20, 50, 50, 50]
    assert closed[1].start == 220
    with pytest.raises(ValueError, match='window_size'):
        det.set_window_size(1)
    with pytest.raises(ValueError, match='threshold'):
        det.set_threshold(float('nan'))


def test_state_round_trip_continues_identically():
    data = counts(3000)
    det = ActivityDetector(30, 0.9, horizon_windows=50)
    det.update_many(data[:1234])
    other = ActivityDetector(5, 2.0)
    other.set_state(json.loads(json.dumps(det.get_state())))
    fa, ca = det.update_many(data[1234:])
    fb, cb = other.update_many(data[1234:])
    assert np.array_equal(fa, fb)
    assert [w.deviation for w in ca] == [w.deviation for w in cb]


@pytest.mark.parametrize('breakage', [
    {'format': 'x'}, {'window_size': 1}, {'m': -1.0}, {'partial': [[1, 2, 3]] * 40},
    {'n_active': 10 ** 9}, {'threshold': 'big'},
])
def test_bad_state_raises_state_error(breakage):
    det = ActivityDetector(30, 0.9)
    det.update_many(counts(100))
    state = det.get_state()
    state.update(breakage)
    fresh = ActivityDetector(30, 0.9)
    with pytest.raises(StateError):
        fresh.set_state(state)
    with pytest.raises(StateError):
        fresh.set_state({'nothing': 1})


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match='shape'):
        detect_activity(np.zeros((10, 2)), 5, 0.5)
    with pytest.raises(ValueError, match='NaN'):
        detect_activity(np.full((10, 3), np.nan), 5, 0.5)
    with pytest.raises(ValueError, match='threshold'):
        detect_activity(np.zeros((10, 3)), 5, 0)
    det = ActivityDetector(5, 0.5)
    with pytest.raises(ValueError, match='NaN'):
        det.update_many(np.array([[1.0, np.inf, 2.0]]))


def test_constant_input_is_passive_and_never_nan():
    res = detect_activity(np.full((100, 3), 7, dtype=np.uint8), 10, 0.5)
    assert res.m == 0.0 and not res.window_active.any()
    det = ActivityDetector(10, 0.5)
    flags, closed = det.update_many(np.full((100, 3), 7.0))
    assert not flags.any() and all(np.isfinite(w.deviation) for w in closed)


def test_per_sample_nan_is_refused_and_m_stays_finite():
    det = ActivityDetector(4, 0.5)
    det.update_many(counts(40))
    with pytest.raises(ValueError, match='NaN'):
        det.update([1.0, float('nan'), 2.0])
    assert det.samples_seen == 40
    det.update_many(counts(40, seed=3))
    assert np.isfinite(det.m)
