"""Tests of the gravity posterior estimator (core/gravity/, core/priors.py)."""
import json

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import ActivityDetector, detect_activity
from accel_selfcal.core.errors import InsufficientDataError, StateError
from accel_selfcal.core.gravity import (BinSet, calibrate_gravity, calibration_error,
                                        direction_bin, fit_bins, GravityLearner,
                                        robust_vectors, still_vectors)
from accel_selfcal.core.priors import datasheet_prior, datasheet_spread, Prior, prior_for
from gravity_sensor import W, S, TRUE, NOMINAL, unit


def full_sphere_poses(rng, count):
    """Return random still orientations all over the sphere (a wrist)."""
    return unit(rng.normal(size=(count, 3)))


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
    return unit(out)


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


# -- priors -------------------------------------------------------------------------------------
def test_datasheet_prior_is_the_datasheet_at_two_sigma():
    off, gain = datasheet_spread(4.0)
    # zero-g 1.485..1.815 V at 300 mV/g: +-0.55 g as 2 sigma; 276..324 mV/g: +-8 %
    assert off == pytest.approx(0.275) and gain == pytest.approx(0.04)
    assert datasheet_spread(1.5)[0] == pytest.approx(0.165 / 0.8 / 2)
    prior = prior_for(NOMINAL)
    assert 'datasheet' in prior.source
    # the same spread in counts at every range (a voltage spread)
    assert prior.std[0] == pytest.approx(0.0825 / (3.3 / 256), rel=1e-6)
    factory = prior_for(CalibrationMap([128, 127, 129], [23, 24, 22], method='factory'))
    assert np.all(factory.offset_std_g < 0.05) and np.all(factory.gain_std < 0.03)
    assert np.all(factory.offset_std_g > 0.01)
    given = prior_for(NOMINAL, offset_std_g=[0.1, 0.2, 0.3], gain_std=[0.02])
    assert given.offset_std_g.tolist() == [0.1, 0.2, 0.3] and given.source == 'config'
    assert np.all(given.gain_std == 0.02)
    assert Prior.from_dict(json.loads(json.dumps(given.to_dict()))).std.tolist() == \
        given.std.tolist()
    with pytest.raises(ValueError):
        Prior(NOMINAL, [0.1, -1, 0.1], 0.01)


# -- batch --------------------------------------------------------------------------------------
def test_recovers_offset_and_gain_on_full_sphere():
    rng = np.random.default_rng(1)
    raw, _ = make_raw(full_sphere_poses(rng, 150), rng)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert cal.method == 'gravity'
    assert cal.identified == (True, True, True)
    np.testing.assert_allclose(cal.offset, TRUE.offset, atol=0.25)
    np.testing.assert_allclose(cal.sensitivity, TRUE.sensitivity, rtol=0.01)
    assert cal.info['error_after_g'] < cal.info['error_before_g']
    sd = np.asarray(cal.info['offset_sd_counts'] + cal.info['sensitivity_sd_counts'])
    assert np.all(np.isfinite(sd)) and np.all(sd > 0)
    assert np.all(np.asarray(cal.info['learned']) > 0.9)
    # the posterior std it reports covers the actual error
    err = np.abs(np.concatenate([cal.offset - TRUE.offset,
                                 cal.sensitivity - TRUE.sensitivity]))
    assert np.all(err < 3 * sd)


def test_no_parameter_is_pinned_on_a_trunk():
    """The axis that never sees -1 g still gets its estimate, shrunk toward the prior."""
    rng = np.random.default_rng(2)
    raw, _ = make_raw(trunk_poses(rng, 150), rng)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert np.all(cal.offset != NOMINAL.offset)
    assert np.all(cal.sensitivity != NOMINAL.sensitivity)
    learned = np.asarray(cal.info['learned'])
    assert np.all(learned > 0) and np.all(learned <= 1)
    err = np.abs(np.concatenate([cal.offset - TRUE.offset,
                                 cal.sensitivity - TRUE.sensitivity]))
    sd = np.asarray(cal.info['offset_sd_counts'] + cal.info['sensitivity_sd_counts'])
    assert np.all(err < 3 * sd)
    assert np.abs(cal.offset - TRUE.offset).max() < np.abs(NOMINAL.offset - TRUE.offset).max()


def test_second_order_offset_of_a_horizontal_axis_is_found():
    """y never leaves the horizontal: its 0 g offset is seen in the norms (second order)."""
    rng = np.random.default_rng(3)
    poses = trunk_poses(rng, 300)
    poses = poses[np.abs(poses[:, 1]) < 0.2]
    true = TRUE.replace(offset=[131.0, 128.0 - 8.0, 133.0])
    raw, _ = make_raw(poses, rng, cal=true, noise_g=0.003)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert abs(cal.offset[1] - true.offset[1]) < 0.5 * abs(NOMINAL.offset[1] - true.offset[1])
    assert cal.info['learned'][4] < 0.5   # y's gain: the data say little, and it says so


def test_norm_band_is_judged_under_the_posterior_not_the_prior():
    """A 2-sd datasheet offset on the vertical axis puts still norms past 1.5 g under the
    nominal map; those windows are gravity under the fitted map and are used."""
    rng = np.random.default_rng(13)
    poses = trunk_poses(rng, 200)
    poses = poses[poses[:, 0] > 0.6]               # upright and reclined: x up
    shift = 0.52 * NOMINAL.sensitivity[0]          # +0.52 g on x: 1.9 prior sd
    true = TRUE.replace(offset=[NOMINAL.offset[0] + shift, 126.0, 130.0],
                        sensitivity=NOMINAL.sensitivity * [1.0, 1.02, 0.98])
    raw, _ = make_raw(poses, rng, cal=true, noise_g=0.004)
    vec = still_vectors(raw, W, S, NOMINAL, norm_band=None)
    under_prior = np.linalg.norm(NOMINAL.apply(vec), axis=1)
    dropped = np.mean(under_prior >= 1.5)
    assert 0.3 < dropped < 0.9                      # the prior's band drops many of them
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert cal.info['still_windows'] == vec.shape[0]   # all kept under the posterior
    assert cal.info['band_refits'] >= 1
    err_g = np.abs(cal.offset - true.offset) / true.sensitivity
    assert err_g[0] < 0.04                         # 0.09 g with the prior's band alone
    assert np.all(np.abs(cal.offset - true.offset) < 3 * np.asarray(
        cal.info['offset_sd_counts']))


def test_few_bins_still_scale_the_noise_model_by_their_chi_square():
    """Upright poses whose norms disagree by +-20 mg in turn (more than the 8 mg floor
    allows) fill only 4 bins: the posterior still widens by the bins' reduced chi-square."""
    rng = np.random.default_rng(21)
    base = unit(np.array([[1.0, 0.05, 0.1], [1.0, 0.05, 0.3], [1.0, 0.05, 0.5],
                          [1.0, 0.25, 0.1], [1.0, 0.25, 0.3], [1.0, 0.25, 0.5]]))
    poses = np.repeat(base * (1 + 0.02 * np.array([1, -1, 1, -1, 1, -1]))[:, None], 10,
                      axis=0)
    raw, _ = make_raw(poses, rng, noise_g=0.004, quantise=False)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert 3 <= cal.info['bins'] <= 6
    assert cal.info['noise_scale'] > 2.0          # 1.0 when only more than 6 bins counted


def test_thin_data_is_not_refused():
    # no still window at all: nothing to calibrate from (exit 3); the bins' posterior is
    # then the prior, with the prior's spread
    with pytest.raises(InsufficientDataError, match='no usable still window'):
        calibrate_gravity(np.zeros((10, 3)), W, S, NOMINAL)
    cal = fit_bins(BinSet(6), NOMINAL)
    np.testing.assert_array_equal(cal.offset, NOMINAL.offset)
    assert cal.info['learned'] == [0.0] * 6
    np.testing.assert_allclose(cal.info['offset_sd_g'], datasheet_spread(4.0)[0])
    # one pose only: estimated, nothing refused
    rng = np.random.default_rng(4)
    raw, _ = make_raw(np.repeat([[0.98, 0.1, 0.17]], 5, axis=0), rng)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert cal.info['still_windows'] > 0 and max(cal.info['learned']) < 1


def test_refuses_only_data_that_contradict_the_model():
    rng = np.random.default_rng(5)
    poses = full_sphere_poses(rng, 80)
    # still windows whose norm is 1.3 g in some directions and 0.8 g in others: no
    # per-axis map makes that gravity
    poses = poses * np.where(rng.random(80) < 0.5, 1.3, 0.8)[:, None]
    raw, _ = make_raw(poses, rng, quantise=False)
    with pytest.raises(InsufficientDataError, match='not gravity'):
        calibrate_gravity(raw, W, S, NOMINAL)
    # a wrong g-range is a contradicted prior
    raw, _ = make_raw(full_sphere_poses(rng, 80), rng, cal=CalibrationMap([128] * 3,
                                                                          [30.0] * 3))
    with pytest.raises(InsufficientDataError, match='prior'):
        calibrate_gravity(raw, W, S, NOMINAL)


@pytest.mark.parametrize('seed', [5, 6, 7])
def test_never_worse_than_a_perfect_prior(seed):
    rng = np.random.default_rng(seed)
    raw, _ = make_raw(trunk_poses(rng, 60), rng, quantise=False, noise_g=0.02)
    vec = still_vectors(raw, W, S, TRUE)
    cal = calibrate_gravity(raw, W, S, TRUE)
    assert calibration_error(vec, cal) <= calibration_error(vec, TRUE) + 2e-3


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError):
        calibrate_gravity(np.full((100, 3), np.nan), W, S, NOMINAL)
    with pytest.raises(ValueError):
        calibrate_gravity(np.zeros((100, 2)), W, S, NOMINAL)
    with pytest.raises(ValueError):
        calibrate_gravity(np.zeros((100, 3)), W, S, prior=None)
    with pytest.raises(ValueError):
        robust_vectors(np.zeros((2, 4, 3)), statistic='mode')


def test_posterior_coverage_on_simulated_sensors_drawn_from_the_prior():
    """Over 60 sensors drawn from the datasheet prior (360 parameters), 2 sd covers 85-99 %.

    (The bench checks 90-98 % over 200 sensors per scenario and prior.)
    """
    prior = datasheet_prior(4.0)
    rng = np.random.default_rng(21)
    hits = []
    for _ in range(60):
        off = prior.mean.offset + rng.normal(0, 1, 3) * prior.std[:3]
        sens = prior.mean.sensitivity + rng.normal(0, 1, 3) * prior.std[3:]
        true = CalibrationMap(off, sens)
        raw, _ = make_raw(trunk_poses(rng, 40), rng, cal=true, noise_g=0.004)
        cal = calibrate_gravity(raw, W, S, prior)
        sd = np.asarray(cal.info['offset_sd_counts'] + cal.info['sensitivity_sd_counts'])
        err = np.concatenate([cal.offset - off, cal.sensitivity - sens])
        hits.append(np.abs(err) <= 2 * sd)
    rate = float(np.mean(hits))
    assert 0.85 <= rate <= 0.99, rate


# -- streaming ----------------------------------------------------------------------------------
def _learner_on(raw, prior=NOMINAL, **kw):
    m = detect_activity(raw, W, S).m
    learner = GravityLearner(prior, **kw)
    for win in window_stream(raw, m):
        learner.on_window(win)
    return learner


def test_in_the_streaming_pipeline_with_a_published_covariance():
    from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
    rng = np.random.default_rng(15)
    raw, truth = make_raw(full_sphere_poses(rng, 100), rng)
    pipe = StreamingPipeline(PipelineConfig(window_size=W, threshold=S, method='gravity',
                                            warmup_windows=5), NOMINAL)
    cov0 = pipe.output_covariance()
    out, _ = pipe.process(raw)
    assert pipe.calibration.method == 'gravity'
    tail = slice(len(raw) // 2, None)
    assert np.abs(out[tail] - truth[tail]).mean() < np.abs(NOMINAL.apply(raw) - truth).mean()
    q = pipe.stats()['gravity_quality']
    assert 'error_after_g' in q and len(q['offset_sd_g']) == 3
    cov = pipe.output_covariance()
    for c in (cov0, cov):
        assert c.shape == (3, 3) and np.all(np.isfinite(c))
        assert np.all(np.linalg.eigvalsh(c) > 0)
    assert np.trace(cov) < 0.5 * np.trace(cov0)   # learning shrank it


def test_streaming_agrees_with_batch():
    rng = np.random.default_rng(10)
    raw, _ = make_raw(full_sphere_poses(rng, 120), rng)
    batch = calibrate_gravity(raw, W, S, NOMINAL)
    stream = _learner_on(raw, drift_offset_g=0.0, drift_gain=0.0).calibration()
    np.testing.assert_allclose(stream.offset, batch.offset, atol=0.3)
    np.testing.assert_allclose(stream.sensitivity, batch.sensitivity, rtol=0.01)
    sd_b = np.asarray(batch.info['offset_sd_counts'])
    sd_s = np.asarray(stream.info['offset_sd_counts'])
    assert np.all(sd_s < 3 * sd_b) and np.all(sd_s > sd_b / 3)


def test_learner_starts_at_the_prior_and_counts_bad_windows():
    learner = GravityLearner(NOMINAL)
    assert learner.calibration() is None   # nothing learned: the pipeline applies the prior
    q0 = learner.quality()
    assert q0['learned'] == [0.0] * 6
    np.testing.assert_allclose(q0['offset_sd_g'], datasheet_spread(4.0)[0])
    bad = np.full((W, 3), np.nan)
    learner.on_window(type('Win', (), {'samples': bad, 'active': False, 'deviation': 0.0})())
    assert learner.counts['rejected_bad'] == 1
    q = learner.quality()
    assert q['accepted'] is True and q['error_before_g'] == 0.0
    json.dumps(q)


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
    lambda s: s.update(theta=[1.0, 2.0]),
    lambda s: s.update(covariance='junk'),
    lambda s: s.update(recent=[[float('nan'), 0.0, 0.0]]),
    lambda s: s.pop('bins'),
    lambda s: s['bins'].update(last=[float('nan')] * len(s['bins']['last'])),
])
def test_bad_state_raises_state_error(mutate):
    rng = np.random.default_rng(12)
    raw, _ = make_raw(full_sphere_poses(rng, 30), rng)
    state = _learner_on(raw).get_state()
    mutate(state)
    fresh = GravityLearner(NOMINAL)
    with pytest.raises(StateError):
        fresh.set_state(state)
    assert fresh.counts['used'] == 0  # unchanged


def test_memory_is_bounded():
    rng = np.random.default_rng(13)
    learner = GravityLearner(NOMINAL, bins_per_face=3, recent_windows=32)
    sizes = []
    for chunk in range(3):
        for u in full_sphere_poses(rng, 1500):
            samples = NOMINAL.inverse(u + rng.normal(0, 0.01, (W, 3)))
            learner.on_window(type('Win', (), {'samples': samples, 'active': False,
                                               'deviation': 0.1, 'start': 0})())
        sizes.append(len(json.dumps(learner.get_state())))
    assert learner.quality()['recent_windows'] == 32
    assert sizes[-1] < 1.2 * sizes[0]


def test_random_walk_follows_a_drifting_offset():
    rng = np.random.default_rng(14)
    poses = trunk_poses(rng, 200)
    first, _ = make_raw(poses, rng, windows_per_pose=10)
    moved = TRUE.replace(offset=TRUE.offset + [2.0, -2.0, 1.5])
    second, _ = make_raw(poses, rng, cal=moved, windows_per_pose=10)
    raw = np.vstack([first, second])
    m = detect_activity(raw, W, S).m
    # the model held (the 9-parameter one) so that only the random walk differs
    kw = {'model': 'offset+gain+cross'}
    static = GravityLearner(NOMINAL, drift_offset_g=0.0, drift_gain=0.0, **kw)
    drifting = GravityLearner(NOMINAL, drift_offset_g=0.2, drift_gain=0.01, **kw)
    for win in window_stream(raw, m):
        static.on_window(win)
        drifting.on_window(win)
    err_static = np.abs(static.calibration().offset - moved.offset).max()
    err_drift = np.abs(drifting.calibration().offset - moved.offset).max()
    assert err_drift < 0.6 * err_static, (err_drift, err_static)


def test_learner_takes_the_spread_from_config():
    from accel_selfcal.core.pipeline import PipelineConfig
    cfg = PipelineConfig(offset_std_g=(0.05, 0.06, 0.07), gain_std=(0.01,),
                         drift_offset_g=0.0)
    learner = GravityLearner.from_config(cfg, NOMINAL)
    assert learner.prior.offset_std_g.tolist() == [0.05, 0.06, 0.07]
    assert learner.prior.gain_std.tolist() == [0.01] * 3 and learner.drift_offset_g == 0.0
    with pytest.raises(ValueError):
        PipelineConfig(gain_std=(0.01, 0.02))
    with pytest.raises(ValueError):
        PipelineConfig(drift_gain=-1.0)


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


def test_shortwaist_scenario_and_its_posterior():
    """The short scripted waist protocol: 10-15 min, y near horizontal, nominal prior."""
    from accel_selfcal.sim.scenarios import oracle_g, simulate
    rec = simulate('shortwaist', seed=4)
    minutes = len(rec) / rec.rate_hz / 60
    assert 10 <= minutes <= 15
    labels = set(str(v).split(':')[0] for v in np.unique(rec.labels))
    assert {'stand', 'sit', 'lie', 'walk', 'stairs'} <= labels
    still = np.isin([str(v).split(':')[0] for v in rec.labels], ('stand', 'sit', 'lie'))
    assert np.percentile(np.abs(rec.truth_g[still, 1]), 99) < 0.3
    cal = calibrate_gravity(rec.raw, 40, 1.2, NOMINAL)
    err = np.abs(cal.apply(rec.raw) - rec.truth_g).mean(axis=0)
    prior = np.abs(NOMINAL.apply(rec.raw) - rec.truth_g).mean(axis=0)
    floor = np.abs(oracle_g(rec) - rec.truth_g).mean(axis=0)
    assert err[0] < prior[0] and err[2] < prior[2] and np.all(err > 0.9 * floor)
    assert cal.info['profiled_axis'] == 'y'
    assert cal.info['learned'][1] < cal.info['learned'][0]   # y's offset: second order
    # whatever y's estimate, its sd says how far it may be (truth at the mean temperature)
    from accel_selfcal.sim.scenarios import sensor_params, temperature_c
    true_y = sensor_params(rec).offset_at([temperature_c(rec).mean()])[0][1]
    assert abs(cal.offset[1] - true_y) < 3 * cal.info['offset_sd_counts'][1]


# -- streaming: refits from the bins ------------------------------------------------------------
def _windows(poses, rng, cal=TRUE, per_pose=3, start=0, step=None, noise_g=0.004):
    """Return still windows (objects with samples, start, deviation) of ``poses``."""
    step = W if step is None else step
    out = []
    for u in poses:
        for _ in range(per_pose):
            g = u + rng.normal(0.0, noise_g, (W, 3))
            out.append(type('Win', (), {'samples': cal.inverse(g), 'active': False,
                                        'deviation': 0.1, 'start': start})())
            start += step
    return out, start


def test_refits_give_the_batch_posterior_of_the_same_windows():
    """From the datasheet prior on trunk data, the learner ends at the batch fit of the same
    windows: its mean, and its posterior sd within a factor 1.5 (the refit resets the
    tracker to the batch posterior)."""
    import accel_selfcal.core.gravity as gravity
    rng = np.random.default_rng(31)
    wins, _ = _windows(trunk_poses(rng, 120), rng)
    learner = GravityLearner(NOMINAL, drift_offset_g=0.0, drift_gain=0.0)
    for win in wins:
        learner.on_window(win)
    assert learner.counts['refits'] >= 5 and learner.counts['refits_refused'] == 0
    vec = np.array([w.samples.mean(axis=0) for w in wins])
    bins = BinSet(6, gravity.BIN_OUTLIER_G * 23.27)
    bins.add_many(direction_bin(NOMINAL.apply(vec), 6), vec)
    batch = fit_bins(bins, NOMINAL)
    cal = learner.calibration()
    np.testing.assert_allclose(cal.offset, batch.offset, atol=0.5)
    np.testing.assert_allclose(cal.sensitivity, batch.sensitivity, rtol=0.01)
    for key in ('offset_sd_counts', 'sensitivity_sd_counts'):
        ratio = np.asarray(cal.info[key]) / np.asarray(batch.info[key])
        assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), (key, ratio)


def test_an_old_direction_still_counts_with_the_random_walk_since():
    """Two hours in one pose after a whole sphere: nothing learned is dropped, but the
    posterior widens by the drift that may have happened since (honest, not forgotten)."""
    rng = np.random.default_rng(32)
    learner = GravityLearner(NOMINAL)
    wins, start = _windows(full_sphere_poses(rng, 60), rng)
    for win in wins:
        learner.on_window(win)
    sd_then = np.array(learner.quality()['offset_sd_g'])
    pose = np.array([[0.0, 0.0, 1.0]])
    rest, _ = _windows(pose, rng, per_pose=3600, start=start)   # 2 h at 20 Hz, W = 20
    for win in rest:
        learner.on_window(win)
    q = learner.quality()
    assert min(q['learned']) > 0.5, q['learned']
    assert np.all(np.array(q['offset_sd_g']) > sd_then)
    assert q['bins'] >= 20 and q['refits'] + q['quick_refits'] >= 10
    assert learner.memory_s == pytest.approx(3600 * 0.004 ** 2 / (0.02 ** 2 + 0.003 ** 2))
    assert GravityLearner(NOMINAL, drift_offset_g=0.0, drift_gain=0.0).memory_s == float('inf')
