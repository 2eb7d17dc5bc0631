"""Model choice and the temperature term of the gravity estimator (core/gravity/choice.py,
core/gravity/temperature.py), and the simulator's cross-axis variants (issues 27, 28)."""
import json

import numpy as np
import pytest

from accel_selfcal.core.errors import StateError
from accel_selfcal.core.gravity import BinSet, GravityLearner, calibrate_gravity, fit_bins
from accel_selfcal.core.gravity.choice import MODELS, savage_dickey
from accel_selfcal.core.gravity.fit import _map_fit, posterior_covariance
from accel_selfcal.core.gravity.model import _full
from accel_selfcal.core.gravity.temperature import apply_temperature
from accel_selfcal.core.priors import prior_for
from gravity_sensor import W, S, TRUE, NOMINAL, unit


def recording(rng, poses, offset, sens, cross=np.eye(3), temp=None, slope_g=0.0,
              gain_slope=0.0, noise_g=0.01, per_pose=3):
    """Return (raw counts, per-sample degC): still poses with a window of walking after each.

    The sensor: ``raw = offset(T) + sens(T) * (cross @ g)``, ``offset(T) = offset + slope_g
    sens (T - 25)``, ``sens(T) = sens (1 + gain_slope (T - 25))``; ``temp`` the
    temperature of each pose (degC), else 25.
    """
    blocks, temps = [], []
    temp = np.full(len(poses), 25.0) if temp is None else np.asarray(temp, dtype=float)
    for u, t in zip(poses, temp):
        still = np.repeat(u[None], per_pose * W, axis=0)
        walk = u + np.outer(np.sin(np.arange(W) * 0.9), [0.3, 0.1, 0.2])
        g = np.vstack([still, walk]) @ cross.T
        g = g + rng.normal(0.0, noise_g, g.shape)
        s = np.asarray(sens) * (1.0 + gain_slope * (t - 25.0))
        o = np.asarray(offset) + slope_g * np.asarray(sens) * (t - 25.0)
        blocks.append(o + s * g)
        temps.append(np.full(g.shape[0], t))
    raw = np.clip(np.round(np.vstack(blocks)), 0, 255)
    return raw, np.concatenate(temps)


def test_the_model_is_chosen_from_the_data_and_reported():
    rng = np.random.default_rng(3)
    poses = unit(rng.normal(size=(150, 3)))
    # strong cross-axis terms on a full sphere: the 9-parameter model is kept
    cross = np.eye(3) + np.array([[0, 0.05, 0.04], [0.05, 0, -0.05], [0.04, -0.05, 0]])
    raw, _ = recording(rng, poses, TRUE.offset, TRUE.sensitivity, cross=cross)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    model = cal.info['model']
    assert model['chosen'] == 'offset+gain+cross', model
    assert set(model['log_evidence']) == {'offset', 'offset+gain', 'offset+gain+cross'}
    assert 'log Bayes factor' in model['reason']
    # gains exactly at the prior's mean, seen in every direction: the data say the gains
    # need no estimate (positive evidence for the offsets-only model), and the gains'
    # published sd is then the prior's (a consider parameter, not learned)
    sens = NOMINAL.sensitivity
    raw, _ = recording(rng, poses, TRUE.offset, sens)
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert cal.info['model']['chosen'] == 'offset', cal.info['model']
    np.testing.assert_allclose(cal.sensitivity, sens)
    np.testing.assert_allclose(cal.info['gain_sd'], prior_for(NOMINAL).gain_std, rtol=1e-6)
    assert np.all(np.abs(cal.offset - TRUE.offset) < 3 * np.asarray(cal.info['offset_sd_counts']))
    # gains off the prior's mean by 5 %: not the offsets-only model
    raw, _ = recording(rng, poses, TRUE.offset, sens * [1.05, 0.95, 1.04])
    cal = calibrate_gravity(raw, W, S, NOMINAL)
    assert cal.info['model']['chosen'] != 'offset'
    assert np.all(np.abs(cal.sensitivity / (sens * [1.05, 0.95, 1.04]) - 1) < 0.01)


def test_a_model_can_be_set_and_bad_models_are_refused():
    rng = np.random.default_rng(4)
    raw, temp = recording(rng, unit(rng.normal(size=(60, 3))), TRUE.offset, TRUE.sensitivity)
    cal = calibrate_gravity(raw, W, S, NOMINAL, model='offset+gain')
    assert cal.info['model']['chosen'] == 'offset+gain'
    assert cal.info['cross_axis_sd'] == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match='model must be one of'):
        calibrate_gravity(raw, W, S, NOMINAL, model='twelve')
    with pytest.raises(ValueError, match='needs a temperature'):
        calibrate_gravity(raw, W, S, NOMINAL, model='offset+gain+temperature')
    with pytest.raises(ValueError, match='one value per sample'):
        calibrate_gravity(raw, W, S, NOMINAL, temperature=temp[:-5])
    bad = temp.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match='finite'):
        calibrate_gravity(raw, W, S, NOMINAL, temperature=bad)
    with pytest.raises(ValueError, match='model must be one of'):
        GravityLearner(NOMINAL, model='nine')


def test_savage_dickey_matches_the_nested_fit():
    """The one-fit evidence of a nested model is within 0.3 of its own fit's (Laplace)."""
    rng = np.random.default_rng(5)
    raw, _ = recording(rng, unit(rng.normal(size=(120, 3))), TRUE.offset,
                       TRUE.sensitivity * [1.02, 0.98, 1.0])
    prior = prior_for(NOMINAL)
    from accel_selfcal.core.gravity import direction_bin, still_vectors
    vec = still_vectors(raw, W, S, NOMINAL)
    bins = BinSet(6, 0.05 * 23.3)
    bins.add_many(direction_bin(NOMINAL.apply(vec), 6), vec)
    _, weight, mean, cov = bins.summary()
    pt, ps = _full(prior)
    from accel_selfcal.core.gravity.choice import log_evidence
    ev = {}
    fits = {}
    for name in ('offset+gain+cross', 'offset+gain'):
        free = np.asarray(MODELS[name])
        th, info, _, cost = _map_fit(pt, pt, ps, mean, cov, weight, free=free)
        post = posterior_covariance(info[np.ix_(free, free)], ps[free])
        ev[name] = log_evidence(cost, 1.0, th, pt, ps, post, free)
        fits[name] = (th, post, free)
    th, post, free = fits['offset+gain+cross']
    sd = savage_dickey(th, post, pt, ps, free, [6, 7, 8])
    assert abs((ev['offset+gain'] - ev['offset+gain+cross']) - sd) < 0.3


def _warm_recording(rng, slope_g, gain_slope, count=240):
    poses = unit(rng.normal(size=(count, 3)))
    temp = np.linspace(15.0, 40.0, count)          # warming through the recording
    return recording(rng, poses, TRUE.offset, TRUE.sensitivity, temp=temp, slope_g=slope_g,
                     gain_slope=gain_slope, noise_g=0.006)


def test_the_temperature_term_recovers_the_slopes_and_the_signal():
    rng = np.random.default_rng(6)
    slope = np.array([0.003, -0.004, 0.002])      # g per degC
    gain_slope = np.array([0.0004, -0.0003, 0.0002])
    raw, temp = _warm_recording(rng, slope, gain_slope)
    one = calibrate_gravity(raw, W, S, NOMINAL)
    cal = calibrate_gravity(raw, W, S, NOMINAL, temperature=temp)
    assert 'temperature' in cal.info['model']['chosen'], cal.info['model']
    info = cal.info['temperature']
    assert info['used'] and abs(info['reference_degc'] - temp.mean()) < 1e-9
    est = np.asarray(info['offset_slope_g_per_degc'])
    sd = np.asarray(info['offset_slope_sd_g_per_degc'])
    assert np.all(np.abs(est - slope) < 3 * sd + 2e-4), (est, sd)
    assert np.all(sd > 0) and np.all(np.asarray(info['gain_slope_sd_per_degc']) > 0)
    # the map at each sample's temperature against the truth
    s_t = TRUE.sensitivity * (1.0 + gain_slope * (temp[:, None] - 25.0))
    o_t = TRUE.offset + slope * TRUE.sensitivity * (temp[:, None] - 25.0)
    truth = (raw - o_t) / s_t
    warm_err = np.abs(apply_temperature(cal, raw, temp) - truth).mean()
    one_err = np.abs(one.apply(raw) - truth).mean()
    assert warm_err < 0.5 * one_err, (warm_err, one_err)
    # the published map is the one at the reference temperature
    ref = info['reference_degc']
    true_ref = TRUE.offset + slope * TRUE.sensitivity * (ref - 25.0)
    assert np.all(np.abs(cal.offset - true_ref) < 3 * np.asarray(cal.info['offset_sd_counts'])
                  + 0.3)


def test_no_temperature_term_where_the_data_show_none():
    rng = np.random.default_rng(7)
    raw, temp = _warm_recording(rng, 0.0, 0.0)
    cal = calibrate_gravity(raw, W, S, NOMINAL, temperature=temp)
    assert 'temperature' not in cal.info['model']['chosen'], cal.info['model']
    assert cal.info['temperature']['used'] is False
    np.testing.assert_array_equal(apply_temperature(cal, raw, temp), cal.apply(raw))


class _Win:
    def __init__(self, samples, start):
        self.samples = samples
        self.start = start
        self.active = False
        self.deviation = float(np.abs(samples - samples.mean(axis=0)).mean())


def _windows(raw, temp):
    n = raw.shape[0] // W
    for k in range(n):
        block = raw[k * W:(k + 1) * W].astype(float)
        yield _Win(block, k * W), temp[k * W:(k + 1) * W]


def test_streaming_learner_carries_the_model_and_the_temperature():
    rng = np.random.default_rng(8)
    slope = np.array([0.004, -0.003, 0.003])
    raw, temp = _warm_recording(rng, slope, np.zeros(3), count=400)
    learner = GravityLearner(NOMINAL, drift_offset_g=0.0, drift_gain=0.0)
    half = None
    for k, (win, t) in enumerate(_windows(raw, temp)):
        if win.samples.std(axis=0).max() > 2.0:   # the walking windows
            win.active = True
        learner.on_window(win, temperature=t)
        if k == 1200:
            half = learner.get_state()
    assert learner._chosen is not None and 'temperature' in learner._chosen
    assert learner._slopes is not None
    got = learner._slopes[0] / TRUE.sensitivity
    assert np.all(np.abs(got - slope) < 0.0015), got
    # the map in force follows the temperature: at the end, the truth at the last degC
    t_end = temp[-1]
    cal = learner.calibration()
    true_end = TRUE.offset + slope * TRUE.sensitivity * (t_end - 25.0)
    assert np.all(np.abs(cal.offset - true_end) < 0.6), (cal.offset, true_end)
    # the state (JSON) round trip, temperature bins and slopes included
    state = json.loads(json.dumps(learner.get_state()))
    again = GravityLearner(NOMINAL, drift_offset_g=0.0, drift_gain=0.0)
    again.set_state(state)
    np.testing.assert_allclose(again.calibration().offset, cal.offset)
    np.testing.assert_allclose(again._slopes[0], learner._slopes[0])
    assert again._chosen == learner._chosen
    # a state half way restores and continues like the original
    other = GravityLearner(NOMINAL, drift_offset_g=0.0, drift_gain=0.0)
    other.set_state(json.loads(json.dumps(half)))
    assert other.counts['used'] == half['counts']['used']
    with pytest.raises(ValueError):
        learner.set_temperature(float('nan'))
    bad = json.loads(json.dumps(state))
    bad['temperature']['mean_degc'][0] = 'x'
    with pytest.raises(StateError):
        again.set_state(bad)
    bad = json.loads(json.dumps(state))
    bad['model'] = 'offset+twelve'
    with pytest.raises(StateError):
        again.set_state(bad)


def test_a_version_3_state_is_still_read():
    rng = np.random.default_rng(9)
    raw, temp = recording(rng, unit(rng.normal(size=(60, 3))), TRUE.offset, TRUE.sensitivity)
    learner = GravityLearner(NOMINAL)
    for win, _ in _windows(raw, temp):
        learner.on_window(win)
    state = learner.get_state()
    state['version'] = 3
    for key in ('model', 'temperature'):
        state.pop(key)
    again = GravityLearner(NOMINAL)
    again.set_state(state)
    assert again._chosen == 'offset+gain+cross'
    np.testing.assert_allclose(again.calibration().offset, learner.calibration().offset)


def test_offsets_only_model_holds_the_gains_in_the_filter():
    """A learner whose full refit chose offsets only does not move the gains."""
    rng = np.random.default_rng(10)
    poses = unit(rng.normal(size=(200, 3)))
    raw, temp = recording(rng, poses, TRUE.offset, NOMINAL.sensitivity)
    learner = GravityLearner(NOMINAL, drift_offset_g=0.0, drift_gain=0.0)
    seen = []
    for win, _ in _windows(raw, temp):
        if win.samples.std(axis=0).max() > 2.0:
            win.active = True
        learner.on_window(win)
        if learner._chosen == 'offset':
            seen.append(learner.calibration().sensitivity.copy())
    assert seen, 'the offsets-only model was never chosen'
    np.testing.assert_allclose(seen[-1], seen[0], rtol=0, atol=1e-9)


def test_fit_bins_without_bins_reports_the_prior():
    cal = fit_bins(BinSet(6, 1.0), NOMINAL)
    assert cal.info['model']['chosen'] == 'prior'


def test_simulator_cross_axis_variants():
    from accel_selfcal.sim.scenarios import sensor_params, simulate
    base = sensor_params(simulate('showcase', seed=3, duration=60.0))
    none = sensor_params(simulate('showcase', seed=3, duration=60.0, cross_axis=0))
    double = sensor_params(simulate('showcase', seed=3, duration=60.0, cross_axis=2))
    np.testing.assert_array_equal(none.cross_axis, np.eye(3))
    off = 1 - np.eye(3)
    np.testing.assert_allclose(double.cross_axis * off, 2 * base.cross_axis * off)
    np.testing.assert_array_equal(np.diag(double.cross_axis), np.ones(3))
    np.testing.assert_array_equal(none.offset_counts, base.offset_counts)
    with pytest.raises(ValueError, match='cross_axis'):
        simulate('showcase', seed=3, duration=60.0, cross_axis=-1)


def test_on_a_populated_sphere_the_temperature_term_reaches_the_floor():
    # issue 28's target on one drift recording whose table sensor is laid on its six
    # faces (every axis at +-1 g at several temperatures): where the one map is 1.5x the
    # floor or more, the map with the temperature term is within 1.2x
    from accel_selfcal.sim.scenarios import oracle_g, simulate, temperature_c
    rec = simulate('drift', seed=6, duration=4 * 3600.0, table_faces=True)
    temp = temperature_c(rec)
    floor = np.abs(oracle_g(rec) - rec.truth_g).mean(axis=0)
    one = calibrate_gravity(rec.raw, W, S, rec.factory)
    cal = calibrate_gravity(rec.raw, W, S, rec.factory, temperature=temp)
    r1 = np.abs(one.apply(rec.raw) - rec.truth_g).mean(axis=0) / floor
    r2 = np.abs(apply_temperature(cal, rec.raw, temp) - rec.truth_g).mean(axis=0) / floor
    assert 'temperature' in cal.info['model']['chosen'], cal.info['model']
    assert np.any(r1 >= 1.5), r1
    assert np.all(r2[r1 >= 1.5] <= 1.2), (r1, r2)
