"""Tests of the Gietzelt 2008 self-calibration, batch and streaming (core/selfcal.py)."""
import itertools
import json

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import ActivityDetector, detect_activity
from accel_selfcal.core.errors import InsufficientDataError, StateError
from accel_selfcal.core.metrics import calibration_distance
from accel_selfcal.core.selfcal import (calibrate_gietzelt, OnlineSelfCalibrator,
                                        relative_offset)


def paper_setting(n=8000, zero=128.0, sens=23.0, seed=0, still=True):
    """Upright wearer in the paper's own setting: equal zero points and sensitivities, the
    transversal axis (y) at zero mean, walking whose dynamic part has mean length 0.5 g
    (so 2 L is exactly the sensitivity). Returns (float counts (N, 3), moving mask)."""
    t = np.arange(n) / 20.0
    moving = (np.arange(n) // 400) % 2 == 1 if still else np.ones(n, bool)
    phase = 2 * np.pi * 1.8 * t
    dyn = 0.5 * np.stack([np.cos(phase), np.zeros(n), np.sin(phase)], axis=1)
    g = np.array([1.0, 0.0, 0.0]) + moving[:, None] * dyn
    return zero + sens * g, moving


def quantised(n=20000, seed=0):
    rng = np.random.default_rng(seed)
    x, moving = paper_setting(n)
    x = x + rng.normal(0, 0.8, x.shape) + [3.0, -2.0, 1.0]
    return np.clip(np.rint(x), 0, 255).astype(np.uint8), moving


@pytest.mark.parametrize('perm', list(itertools.permutations(range(3))))
def test_relative_offset_general_formula_any_order(perm):
    m = np.empty(3)
    m[list(perm)] = [150.0, 130.0, 110.0]   # perm[0] largest, perm[1] middle, perm[2] least
    off = relative_offset(m)
    assert off[perm[1]] == 0.0
    assert off[perm[0]] == pytest.approx((150 - 130) / 40)
    assert off[perm[2]] == pytest.approx(-(130 - 110) / 40)


def test_relative_offset_degenerate_means():
    assert relative_offset([5.0, 5.0, 5.0]).tolist() == [0.0, 0.0, 0.0]
    off = relative_offset([7.0, 5.0, 5.0])
    assert np.all(np.isfinite(off)) and off[0] == 1.0


@pytest.mark.parametrize('statistic', ['mean', 'median'])
def test_exact_in_the_papers_own_setting(statistic):
    x, moving = paper_setting()
    cal = calibrate_gietzelt(x, 20, 0.5, statistic=statistic, active=moving)
    np.testing.assert_allclose(cal.offset, [128.0] * 3, atol=1e-6)
    np.testing.assert_allclose(cal.sensitivity, [23.0] * 3, rtol=1e-9)
    # and with the detector finding the walking by itself
    cal = calibrate_gietzelt(x, 20, 0.5, statistic=statistic)
    np.testing.assert_allclose(cal.offset, [128.0] * 3, atol=1e-6)


def test_map_reproduces_the_three_steps():
    rng = np.random.default_rng(4)
    raw = rng.normal(128, 9, (500, 3)) + [20, 0, -5]
    active = rng.random(500) < 0.6
    cal = calibrate_gietzelt(raw, 20, 0.5, statistic='mean', active=active)
    m = raw[active].mean(axis=0)
    a1 = raw - m
    length = np.linalg.norm(a1[active], axis=1).mean()
    a3 = a1 / (2 * length) + relative_offset(m)
    np.testing.assert_allclose(cal.apply(raw), a3, atol=1e-12)
    assert cal.method == 'gietzelt2008' and cal.info['active_samples'] == int(active.sum())


def test_insufficient_data():
    flat = np.full((400, 3), 128, dtype=np.uint8)
    with pytest.raises(InsufficientDataError, match='active'):
        calibrate_gietzelt(flat, 20, 0.5)
    with pytest.raises(InsufficientDataError, match='move'):
        calibrate_gietzelt(flat, 20, 0.5, active=np.ones(400, bool))
    with pytest.raises(ValueError, match='statistic'):
        calibrate_gietzelt(flat, 20, 0.5, statistic='mode')


def learn(raw, window, threshold, learner, fixed_m=None, blocks=7):
    det = ActivityDetector(window, threshold, fixed_m=fixed_m)
    for block in np.array_split(raw, blocks):
        for win in det.update_many(block)[1]:
            learner.on_window(win)
    return learner


def test_streaming_median_and_length_match_batch_on_same_samples():
    raw, _ = quantised()
    res = detect_activity(raw, 20, 0.8)
    sel = raw[res.sample_active]
    learner = learn(raw, 20, 0.8, OnlineSelfCalibrator(warmup_windows=1), fixed_m=res.m)
    assert learner.current_statistic().tolist() == np.median(sel, axis=0).tolist()
    batch = calibrate_gietzelt(raw, 20, 0.8, statistic='median')
    # integer input: the length is re-evaluated exactly whenever the median moves
    assert learner.mean_length() == pytest.approx(batch.info['mean_length'], rel=1e-9)
    cal = learner.calibration()
    np.testing.assert_allclose(cal.offset, batch.offset, rtol=1e-9)
    np.testing.assert_allclose(cal.sensitivity, batch.sensitivity, rtol=1e-9)


def test_streaming_mean_length_within_tolerance():
    raw, _ = quantised(seed=1)
    res = detect_activity(raw, 20, 0.8)
    learner = learn(raw, 20, 0.8, OnlineSelfCalibrator('mean'), fixed_m=res.m)
    batch = calibrate_gietzelt(raw, 20, 0.8, statistic='mean')
    np.testing.assert_allclose(learner.current_statistic(), batch.info['stat_means'], rtol=1e-12)
    assert abs(learner.mean_length() - batch.info['mean_length']) <= learner.length_tol


def test_streaming_float_input_within_stated_error():
    raw, _ = quantised(seed=2)
    as_g = raw.astype(float) * (8.0 / 255.0) - 4.0 + 1e-3
    res = detect_activity(as_g, 20, 0.8)
    learner = learn(as_g, 20, 0.8, OnlineSelfCalibrator(
        integer_input=False, input_min=-4.0, input_max=4.0), fixed_m=res.m)
    batch = calibrate_gietzelt(as_g, 20, 0.8, statistic='median')
    width = 8.0 / 4096
    assert np.all(np.abs(learner.current_statistic() - batch.info['stat_means']) <= width)
    bound = learner.length_tol + 0.5 * np.sqrt(3) * 8.0 / 1024 + width
    assert abs(learner.mean_length() - batch.info['mean_length']) <= bound


def test_whole_stream_converges_to_batch_on_stationary_data():
    raw, _ = quantised(40000, seed=3)
    learner = learn(raw, 20, 0.8, OnlineSelfCalibrator(warmup_windows=1))
    batch = calibrate_gietzelt(raw, 20, 0.8, statistic='median')
    dist = calibration_distance(learner.calibration(), batch, raw)
    print(f'streaming vs batch on a stationary stream: {dist:.5f} g')
    assert dist < 0.01


def test_forgetting_follows_drift():
    raw, _ = quantised(20000, seed=4)
    drifted = np.clip(raw.astype(int) + [6, 0, 0], 0, 255).astype(np.uint8)
    data = np.vstack([raw, drifted])
    keep = learn(data, 20, 0.8, OnlineSelfCalibrator(warmup_windows=1))
    forget = learn(data, 20, 0.8, OnlineSelfCalibrator(warmup_windows=1, horizon_windows=50))
    late = calibrate_gietzelt(drifted, 20, 0.8, statistic='median')
    assert abs(forget.calibration().offset[0] - late.offset[0]) < 0.5
    assert abs(keep.calibration().offset[0] - late.offset[0]) > 2.0


def test_warmup_and_passive_windows():
    learner = OnlineSelfCalibrator(warmup_windows=5)
    raw, _ = quantised(4000)
    det = ActivityDetector(20, 0.8)
    seen = 0
    for win in det.update_many(raw)[1]:
        learner.on_window(win)
        seen += win.active
        assert (learner.calibration() is None) == (seen < 5)
    assert learner.passive_windows + learner.active_windows == det.n_windows


def test_state_round_trip_and_bad_state():
    raw, _ = quantised(8000)
    learner = learn(raw[:5000], 20, 0.8, OnlineSelfCalibrator(warmup_windows=1))
    copy = OnlineSelfCalibrator()
    copy.set_state(json.loads(json.dumps(learner.get_state())))
    det = ActivityDetector(20, 0.8)
    for win in det.update_many(raw[5000:])[1]:
        learner.on_window(win)
        copy.on_window(win)
    assert learner.calibration().to_dict() == copy.calibration().to_dict()
    state = learner.get_state()
    state['joint']['codes'] = [5, 3]
    state['joint']['weights'] = [1.0, 1.0]
    with pytest.raises(StateError):
        OnlineSelfCalibrator().set_state(state)
    with pytest.raises(StateError):
        OnlineSelfCalibrator().set_state({'format': 'other'})


def test_from_config_reads_the_pipeline_fields():
    from accel_selfcal.core.pipeline import PipelineConfig
    cfg = PipelineConfig(statistic='mean', horizon_windows=7, warmup_windows=3)
    learner = OnlineSelfCalibrator.from_config(cfg, CalibrationMap.nominal())
    assert (learner.statistic, learner.horizon_windows, learner.warmup_windows) == \
        ('mean', 7, 3)


def test_prescale_all_streaming_equals_batch_on_same_windows():
    raw, _ = quantised(seed=5)
    res = detect_activity(raw, 20, 0.8)
    learner = learn(raw, 20, 0.8, OnlineSelfCalibrator(prescale='all'), fixed_m=res.m)
    batch = calibrate_gietzelt(raw[:res.n_windows * 20], 20, 0.8, statistic='median',
                               prescale='all')
    other = calibrate_gietzelt(raw, 20, 0.8, statistic='median')
    assert learner.mean_length() == pytest.approx(batch.info['mean_length'], rel=1e-9)
    assert batch.info['mean_length'] != pytest.approx(other.info['mean_length'], rel=1e-3)
    with pytest.raises(ValueError, match='prescale'):
        calibrate_gietzelt(raw, 20, 0.8, prescale='some')
