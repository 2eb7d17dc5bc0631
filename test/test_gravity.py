"""Tests of the gravity-sphere calibration (core/gravity.py) on synthetic recordings."""
import json

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import ActivityDetector, detect_activity
from accel_selfcal.core.errors import InsufficientDataError, StateError
from accel_selfcal.core.gravity import (BinSet, calibrate_gravity, calibration_error,
                                        direction_bin, GravityLearner, robust_vectors,
                                        still_vectors)

W = 20
S = 0.5
TRUE = CalibrationMap([131.0, 124.5, 133.0], [24.6, 21.9, 23.8])
NOMINAL = CalibrationMap.nominal(4.0)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def full_sphere_poses(rng, count):
    """Return random still orientations all over the sphere (a wrist)."""
    return _unit(rng.normal(size=(count, 3)))


def trunk_poses(rng, count):
    """Return trunk orientations: x is vertical and never points down.

    Upright with a few degrees of sway, reclined sitting, lying supine and prone (z = -+1)
    and on either side (y = +-1).
    """
    kinds = rng.integers(0, 6, size=count)
    out = np.empty((count, 3))
    for i, kind in enumerate(kinds):
        tilt = np.radians(rng.uniform(-8, 8, size=2))
        if kind == 0:
            v = [1.0, tilt[0], tilt[1]]
        elif kind == 1:
            a = np.radians(rng.uniform(10, 40))
            v = [np.cos(a), tilt[0], np.sin(a)]
        elif kind == 2:
            v = [tilt[0], tilt[1], -1.0]
        elif kind == 3:
            v = [tilt[0], tilt[1], 1.0]
        elif kind == 4:
            v = [tilt[0], 1.0, tilt[1]]
        else:
            v = [tilt[0], -1.0, tilt[1]]
        out[i] = v
    return _unit(out)


def make_raw(poses, rng, cal=TRUE, windows_per_pose=3, noise_g=0.01, quantise=True):
    """Return raw counts: each pose held still for some windows, then a window of walking."""
    blocks, truth = [], []
    for u in poses:
        still = np.repeat(u[None], windows_per_pose * W, axis=0)
        walk = u + np.outer(np.sin(np.arange(W) * 0.9), [0.3, 0.1, 0.2])
        g = np.vstack([still, walk])
        blocks.append(g)
        truth.append(g)
    truth = np.vstack(truth)
    raw = cal.inverse(truth + rng.normal(0.0, noise_g, truth.shape))
    if quantise:
        raw = np.clip(np.round(raw), 0, 255)
    return raw, truth


def window_stream(raw, m):
    """Return the streaming detector's closed windows, judged against a fixed ``m``."""
    det = ActivityDetector(W, S, fixed_m=m)
    _, closed = det.update_many(raw)
    return closed


# -- batch --------------------------------------------------------------------------------------
def test_recovers_offset_and_gain_on_full_sphere():
    rng = np.random.default_rng(1)
    raw, _ = make_raw(full_sphere_poses(rng, 150), rng)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert cal.method == 'gravity'
    assert cal.identified == (True, True, True)
    assert cal.info['accepted']
    np.testing.assert_allclose(cal.offset, TRUE.offset, atol=0.25)
    np.testing.assert_allclose(cal.sensitivity, TRUE.sensitivity, rtol=0.01)
    assert cal.info['error_after_g'] < cal.info['error_before_g']
    # the posterior std it reports covers the actual error
    err = np.abs(cal.offset - TRUE.offset)
    assert np.all(err < 5 * np.asarray(cal.info['offset_std_counts']) + 0.05)


def test_trunk_reports_vertical_axis_unidentified_and_keeps_prior():
    rng = np.random.default_rng(2)
    raw, _ = make_raw(trunk_poses(rng, 150), rng)
    cal = calibrate_gravity(raw, W, S, NOMINAL, prior_source='nominal')
    assert cal.identified == (False, True, True)
    assert cal.info['axes']['x'] != 'offset+gain'
    assert cal.info['coverage_neg'][0] is False
    # the gain of the axis that never sees -1 g stays exactly at the prior
    assert cal.sensitivity[0] == NOMINAL.sensitivity[0]
    assert cal.info['sensitivity_estimated'][0] is False
    assert cal.info['prior_source'] == 'nominal'
    np.testing.assert_allclose(cal.offset[1:], TRUE.offset[1:], atol=0.3)
    np.testing.assert_allclose(cal.sensitivity[1:], TRUE.sensitivity[1:], rtol=0.015)


def test_strict_policy_keeps_the_one_way_axis_wholly_at_the_prior():
    rng = np.random.default_rng(2)
    raw, _ = make_raw(trunk_poses(rng, 150), rng)
    cal = calibrate_gravity(raw, W, S, NOMINAL, partial='prior')
    assert cal.info['axes']['x'] == 'prior'
    assert cal.offset[0] == NOMINAL.offset[0] and cal.sensitivity[0] == NOMINAL.sensitivity[0]
    assert cal.identified == (False, True, True)
    with pytest.raises(ValueError):
        calibrate_gravity(raw, W, S, NOMINAL, partial='maybe')


def test_in_the_streaming_pipeline():
    from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
    rng = np.random.default_rng(15)
    raw, truth = make_raw(full_sphere_poses(rng, 100), rng)
    pipe = StreamingPipeline(PipelineConfig(window_size=W, threshold=S, method='gravity',
                                            warmup_windows=5), NOMINAL)
    out, _ = pipe.process(raw)
    assert pipe.calibration.method == 'gravity'
    tail = slice(len(raw) // 2, None)
    assert np.abs(out[tail] - truth[tail]).mean() < np.abs(NOMINAL.apply(raw) - truth).mean()
    assert 'error_after_g' in pipe.stats()['gravity_quality']


def test_one_odd_window_does_not_open_an_axis():
    rng = np.random.default_rng(2)
    poses = np.vstack([trunk_poses(rng, 150), [[-1.0, 0.0, 0.0]]])  # once upside down
    raw, _ = make_raw(poses, rng, windows_per_pose=1)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert cal.info['coverage_neg'][0] is False
    assert cal.info['axes']['x'] != 'offset+gain'


def test_axis_that_never_sees_gravity_keeps_whole_prior():
    rng = np.random.default_rng(3)
    poses = trunk_poses(rng, 200)
    poses = poses[np.abs(poses[:, 1]) < 0.2]  # never on the sides: y stays near 0 g
    raw, _ = make_raw(poses, rng)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert cal.info['axes']['y'] == 'prior'
    assert cal.offset[1] == NOMINAL.offset[1]
    assert cal.sensitivity[1] == NOMINAL.sensitivity[1]
    assert cal.identified[1] is False


def test_refuses_without_still_windows():
    rng = np.random.default_rng(4)
    moving = 128.0 + rng.normal(0.0, 15.0, size=(4000, 3))
    with pytest.raises(InsufficientDataError):
        calibrate_gravity(np.zeros((10, 3)), W, S, NOMINAL)
    # every window as active as the next: none is passive at s = 0.5
    with pytest.raises(InsufficientDataError):
        calibrate_gravity(moving, W, S, NOMINAL)


def test_refuses_when_nothing_is_identifiable():
    # still only at 0 g on every axis's view (free-fall-like readings are dropped too)
    raw = np.full((2000, 3), 128.0)
    raw[::40] += 30.0
    with pytest.raises(InsufficientDataError):
        calibrate_gravity(raw, W, S, NOMINAL)


@pytest.mark.parametrize('seed', [5, 6, 7])
def test_never_worse_than_a_perfect_prior(seed):
    rng = np.random.default_rng(seed)
    raw, _ = make_raw(trunk_poses(rng, 60), rng, quantise=False, noise_g=0.02)
    vec = still_vectors(raw, W, S, TRUE)
    cal = calibrate_gravity(raw, W, S, TRUE)
    assert calibration_error(vec, cal) <= calibration_error(vec, TRUE) + 1e-12


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError):
        calibrate_gravity(np.full((100, 3), np.nan), W, S, NOMINAL)
    with pytest.raises(ValueError):
        calibrate_gravity(np.zeros((100, 2)), W, S, NOMINAL)
    with pytest.raises(ValueError):
        calibrate_gravity(np.zeros((100, 3)), W, S, prior=None)
    with pytest.raises(ValueError):
        robust_vectors(np.zeros((2, 4, 3)), statistic='mode')


def test_midmean_resolves_below_one_count_and_resists_outliers():
    rng = np.random.default_rng(8)
    true = 128.3
    samples = np.round(true + rng.normal(0, 0.7, size=(400, 40, 3)))
    samples[:, :2, :] = 255.0  # a tenth of each window are spikes, both ways
    samples[:, 2:4, :] = 0.0
    err_mid = np.abs(robust_vectors(samples, 'midmean') - true).mean()
    err_med = np.abs(robust_vectors(samples, 'median') - true).mean()
    assert err_mid < 0.7 * err_med
    assert err_mid < 0.15


def test_direction_bins_cover_every_cell_once():
    n = 4
    rng = np.random.default_rng(9)
    idx = direction_bin(full_sphere_poses(rng, 20000), n)
    assert idx.min() >= 0 and idx.max() < 6 * n * n
    assert np.unique(idx).size == 6 * n * n


# -- streaming ----------------------------------------------------------------------------------
def _learner_on(raw, prior=NOMINAL, **kw):
    m = detect_activity(raw, W, S).m
    learner = GravityLearner(prior, **kw)
    for win in window_stream(raw, m):
        learner.on_window(win)
    return learner


def test_streaming_agrees_with_batch():
    rng = np.random.default_rng(10)
    raw, _ = make_raw(full_sphere_poses(rng, 120), rng)
    batch = calibrate_gravity(raw, W, S, NOMINAL)
    learner = _learner_on(raw)
    learner.refit()
    stream = learner.calibration()
    assert stream is not None and stream.identified == batch.identified
    # stated tolerance: 0.1 count offset, 0.2 % sensitivity (in-bin robust weights differ)
    np.testing.assert_allclose(stream.offset, batch.offset, atol=0.1)
    np.testing.assert_allclose(stream.sensitivity, batch.sensitivity, rtol=0.002)
    q = learner.quality()
    assert q['error_after_g'] < q['error_before_g']
    assert q['identified'] == {'x': 'offset+gain', 'y': 'offset+gain', 'z': 'offset+gain'}
    assert q['passive'] <= q['windows'] and q['used'] <= q['passive']
    json.dumps(q)


def test_learner_has_no_calibration_before_data_and_counts_bad_windows():
    learner = GravityLearner(NOMINAL)
    assert learner.calibration() is None
    bad = np.full((W, 3), np.nan)
    learner.on_window(type('Win', (), {'samples': bad, 'active': False, 'deviation': 0.0})())
    assert learner.counts['rejected_bad'] == 1
    q = learner.quality()
    assert q['accepted'] is False and q['error_before_g'] == 0.0


def test_state_round_trip_and_continuation():
    rng = np.random.default_rng(11)
    raw, _ = make_raw(trunk_poses(rng, 80), rng)
    m = detect_activity(raw, W, S).m
    windows = window_stream(raw, m)
    half = len(windows) // 2
    a = GravityLearner(NOMINAL)
    for win in windows[:half]:
        a.on_window(win)
    state = json.loads(json.dumps(a.get_state()))
    b = GravityLearner(NOMINAL)
    b.set_state(state)
    assert b.quality() == a.quality()
    for win in windows[half:]:
        a.on_window(win)
        b.on_window(win)
    np.testing.assert_allclose(b.calibration().offset, a.calibration().offset, atol=1e-9)
    np.testing.assert_allclose(b.calibration().sensitivity, a.calibration().sensitivity,
                               rtol=1e-12)


@pytest.mark.parametrize('mutate', [
    lambda s: s.update(version=99),
    lambda s: s.update(kind='selfcal'),
    lambda s: s['bins'].update(index=[10 ** 6]),
    lambda s: s['bins'].update(mean='junk'),
    lambda s: s.update(recent=[[float('nan'), 0.0, 0.0]]),
    lambda s: s.pop('bins'),
])
def test_bad_state_raises_state_error(mutate):
    rng = np.random.default_rng(12)
    raw, _ = make_raw(full_sphere_poses(rng, 30), rng)
    state = _learner_on(raw).get_state()
    mutate(state)
    fresh = GravityLearner(NOMINAL)
    with pytest.raises(StateError):
        fresh.set_state(state)
    assert fresh.calibration() is None  # unchanged


def test_memory_is_bounded_by_the_bins():
    rng = np.random.default_rng(13)
    learner = GravityLearner(NOMINAL, bins_per_face=3, recent_windows=32, refit_every=500)
    sizes = []
    for chunk in range(3):
        for u in full_sphere_poses(rng, 1500):
            samples = NOMINAL.inverse(u + rng.normal(0, 0.01, (W, 3)))
            learner.on_window(type('Win', (), {'samples': samples, 'active': False,
                                               'deviation': 0.1})())
        sizes.append(len(json.dumps(learner.get_state())))
    q = learner.quality()
    assert q['bins'] <= q['bin_capacity'] == 54
    assert q['recent_windows'] == 32
    assert sizes[-1] < 1.2 * sizes[0]


def test_forgetting_follows_a_drifting_offset():
    rng = np.random.default_rng(14)
    poses = full_sphere_poses(rng, 120)
    first, _ = make_raw(poses, rng)
    moved = TRUE.replace(offset=TRUE.offset + [2.0, -2.0, 1.0])
    second, _ = make_raw(poses, rng, cal=moved)
    raw = np.vstack([first, second, second])
    m = detect_activity(raw, W, S).m
    keep = GravityLearner(NOMINAL)
    forget = GravityLearner(NOMINAL, horizon_windows=100)
    for win in window_stream(raw, m):
        keep.on_window(win)
        forget.on_window(win)
    err_keep = np.abs(keep.calibration().offset - moved.offset).max()
    err_forget = np.abs(forget.calibration().offset - moved.offset).max()
    assert err_forget < 0.5 < err_keep


def test_bins_from_dict_rejects_repeats():
    bins = BinSet(2)
    bins.add(3, np.ones(3))
    data = bins.to_dict()
    data['index'] = data['index'] * 2
    data['weight'] = data['weight'] * 2
    data['count'] = data['count'] * 2
    data['mean'] = data['mean'] * 2
    data['m2'] = data['m2'] * 2
    with pytest.raises(ValueError):
        BinSet.from_dict(data)


def test_direction_bin_one_equals_the_vectorised_bins():
    from accel_selfcal.core.gravity import direction_bin, direction_bin_one
    rng = np.random.default_rng(3)
    vecs = np.concatenate([rng.normal(size=(2000, 3)), np.eye(3), -np.eye(3),
                           [[1.0, 1.0, 0.0], [0.0, -1.0, -1.0], [1.0, 1.0, 1.0]],
                           np.round(rng.normal(size=(500, 3)), 1)])
    for n in (1, 3, 6):
        expected = direction_bin(vecs, n)
        got = [direction_bin_one(*v, n) for v in vecs]
        assert got == expected.tolist()
