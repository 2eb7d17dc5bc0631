"""Tests of the simulator (accel_selfcal.sim): determinism, schedules, body, sensor."""
import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from accel_selfcal.core.units import nominal_counts_per_g
from accel_selfcal.sim import (
    POSES, SHOWCASE_TABLE, SensorParams, draw_sensor, measure, oracle_g, sensor_params,
    simulate, temperature_c)
from accel_selfcal.sim import body
from accel_selfcal.sim.body import transform

RATE = 20.0
STILL = ('stand', 'sit', 'lie:supine', 'lie:prone', 'lie:left', 'lie:right', 'lie:table')


@pytest.fixture(scope='module')
def showcase():
    return simulate('showcase', seed=7)


@pytest.fixture(scope='module')
def rotational():
    return simulate('rotational', seed=7)


@pytest.fixture(scope='module')
def freeliving():
    return simulate('freeliving', seed=7)


def _runs(labels, name):
    """Return [(start, stop)] of the runs of ``name`` in ``labels``."""
    mask = np.r_[0, (labels == name).astype(int), 0]
    return np.flatnonzero(np.diff(mask)).reshape(-1, 2)


def _peak_hz(x, rate, lo, hi):
    x = x - x.mean()
    n = 1 << 16
    f = np.fft.rfftfreq(n, 1.0 / rate)
    power = np.abs(np.fft.rfft(x * np.hanning(len(x)), n)) ** 2
    band = (f > lo) & (f < hi)
    return f[band][np.argmax(power[band])]


# -- determinism and the seed --------------------------------------------------------

def test_same_seed_same_recording():
    a = simulate('freeliving', seed=11, duration=900)
    b = simulate('freeliving', seed=11, duration=900)
    np.testing.assert_array_equal(a.raw, b.raw)
    np.testing.assert_array_equal(a.truth_g, b.truth_g)
    assert list(a.labels) == list(b.labels)
    assert a.meta == b.meta


def test_same_seed_is_the_same_sensor_in_every_scenario(showcase, rotational):
    drift = simulate('drift', seed=7, duration=600)
    assert showcase.meta['sensor'] == rotational.meta['sensor'] == drift.meta['sensor']
    # (CalibrationMap's own == compares arrays ambiguously: compare the dicts)
    assert showcase.true_calibration.to_dict() == rotational.true_calibration.to_dict()
    assert showcase.factory.to_dict() == rotational.factory.to_dict()
    # ... but the wearer's doings differ
    assert not np.array_equal(showcase.truth_g[:12000], drift.truth_g[:12000])


def test_different_seeds_differ():
    params = [draw_sensor(seed) for seed in range(5)]
    offsets = np.array([p.offset_counts for p in params])
    assert len({tuple(np.round(o, 6)) for o in offsets}) == 5
    a = simulate('showcase', seed=1, duration=60)
    b = simulate('showcase', seed=2, duration=60)
    assert not np.array_equal(a.truth_g, b.truth_g)


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ValueError, match='scenario'):
        simulate('jogging')
    for seed in (-1, 1.5, 'x', float('inf')):
        with pytest.raises(ValueError, match='seed'):
            simulate('showcase', seed=seed, duration=10)
    for duration in (0, -5, float('nan'), 'long'):
        with pytest.raises(ValueError, match='duration'):
            simulate('freeliving', duration=duration)
    with pytest.raises(ValueError, match='longer'):
        simulate('showcase', duration=3000)
    with pytest.raises(ValueError, match='longer'):
        simulate('rotational', duration=5000)
    for rate in (0, -20, float('nan'), 5000):
        with pytest.raises(ValueError, match='rate_hz'):
            simulate('showcase', duration=10, rate_hz=rate)


# -- the showcase schedule -----------------------------------------------------------

def test_showcase_length_and_stamps(showcase):
    assert len(showcase) == 59000
    assert showcase.t_ns.dtype == np.int64
    np.testing.assert_array_equal(showcase.t_ns, np.arange(59000, dtype=np.int64) * 50_000_000)
    assert showcase.truth_g.shape == (59000, 3)
    assert showcase.rate_hz == RATE


def test_showcase_follows_table_one(showcase):
    labels = showcase.labels
    for i, (begin, end, label) in enumerate(SHOWCASE_TABLE):
        lo, hi = int(begin * RATE), int(end * RATE)
        # a posture change of 2-4 s opens every segment after the first
        head = int(4 * RATE) if i else 0
        assert set(labels[lo + head:hi]) == {label}, label
        if i:
            assert labels[lo] == 'transition'
            assert labels[lo + int(2 * RATE) - 1] == 'transition'
    assert set(labels) == {'stand', 'sit', 'walk', 'lie:supine', 'transition'}
    for lo, hi in _runs(labels, 'transition'):
        assert 2 * RATE <= hi - lo <= 4 * RATE + 1


def test_showcase_truncates():
    rec = simulate('showcase', seed=3, duration=250.0)
    assert len(rec) == 5000
    assert rec.labels[0] == 'stand' and rec.labels[-1] == 'sit'
    full = simulate('showcase', seed=3)
    np.testing.assert_array_equal(rec.truth_g[:3900], full.truth_g[:3900])


# -- counts, truth, the body ---------------------------------------------------------

def test_counts_are_uint8_near_the_nominal_scale(showcase):
    assert showcase.raw.dtype == np.uint8 and showcase.raw.shape == (59000, 3)
    assert showcase.raw.min() > 64 and showcase.raw.max() < 192  # no clipping in walking
    cal = showcase.true_calibration
    assert np.all(np.abs(cal.offset - 128.0) <= 0.3 * nominal_counts_per_g() + 1e-9)
    assert np.all(np.abs(cal.sensitivity / nominal_counts_per_g() - 1.0) <= 0.08 + 1e-9)


def test_truth_is_one_g_when_still(showcase, freeliving):
    for rec in (showcase, freeliving):
        norm = np.linalg.norm(rec.truth_g, axis=1)
        for label in set(rec.labels) & set(STILL):
            err = np.abs(norm[rec.labels == label] - 1.0)
            assert np.median(err) < 0.01, label
            assert err.mean() < 0.03, label
        walking = norm[rec.labels == 'walk']
        assert 0.05 < walking.std() < 0.4          # walking is not still
        assert abs(walking.mean() - 1.0) < 0.05


def test_postures_point_the_right_way(freeliving):
    truth, labels = freeliving.truth_g, freeliving.labels
    expected = {'stand': (0, 1), 'walk': (0, 1), 'sit': (0, 1), 'lie:supine': (2, 1),
                'lie:prone': (2, -1), 'lie:left': (1, 1), 'lie:right': (1, -1)}
    for label, (axis, sign) in expected.items():
        mean = truth[labels == label].mean(axis=0)
        assert sign * mean[axis] > 0.8, (label, mean)
    # sitting reclines backward: the forward axis turns up
    assert 0.03 < truth[labels == 'sit', 2].mean() < 0.5


def test_freeliving_covers_daily_life(freeliving):
    labels = set(freeliving.labels)
    assert {'stand', 'sit', 'walk', 'transition', 'lie:supine', 'lie:prone', 'lie:left',
            'lie:right'} <= labels
    assert labels <= {'stand', 'sit', 'walk', 'transition', 'lie:supine', 'lie:prone',
                      'lie:left', 'lie:right'}
    assert len(freeliving) == 6 * 3600 * 20
    short = simulate('freeliving', seed=7, duration=1800)
    assert len(short) == 36000


def test_walking_cadence_and_stride(showcase):
    for seed in (0, 1, 2):
        rec = showcase if seed == 0 else simulate('showcase', seed=seed, duration=620)
        lo, hi = _runs(rec.labels, 'walk')[0]
        seg = rec.truth_g[lo + 40:hi - 40]
        step = _peak_hz(seg[:, 0], RATE, 1.2, 3.0)
        assert 1.55 <= step <= 2.15, step
        stride = _peak_hz(seg[:, 1], RATE, 0.5, 1.2)   # medio-lateral: stride frequency
        assert abs(stride - step / 2.0) < 0.08, (stride, step)
        rms = seg.std(axis=0)
        assert np.all((rms > 0.06) & (rms < 0.25)), rms


def test_walk_generator_honours_the_cadence():
    rng = np.random.default_rng(0)
    for cadence in (1.6, 1.85, 2.1):
        _, dyn = body.walk(rng, 4000, 100.0, cadence)
        assert abs(_peak_hz(dyn[:, 0], 100.0, 1.2, 3.0) - cadence) < 0.06
    with pytest.raises(ValueError, match='cadence'):
        body.walk(rng, 100, 20.0, 9.0)


def test_rotational_poses(rotational):
    labels = rotational.labels
    order = [label for _, label in rotational.label_changes() if label != 'turn']
    assert order == list(POSES)
    assert len(_runs(labels, 'turn')) == 5
    for name in POSES:
        axis, sign = 'xyz'.index(name[0]), 1.0 if name.endswith('up') else -1.0
        runs = _runs(labels, name)
        assert len(runs) == 1
        lo, hi = runs[0]
        assert 95 * RATE - 1 <= hi - lo <= 105 * RATE + 1
        mean = rotational.truth_g[lo:hi].mean(axis=0)
        assert sign * mean[axis] > 0.998
        tilt = np.degrees(np.arccos(min(1.0, sign * mean[axis] / np.linalg.norm(mean))))
        assert 0.9 <= tilt <= 3.1, (name, tilt)


def test_slerp_handles_opposite_vectors():
    frac = np.linspace(0.0, 1.0, 11)
    path = body.slerp([1.0, 0, 0], [-1.0, 0, 0], frac)
    np.testing.assert_allclose(np.linalg.norm(path, axis=1), 1.0)
    np.testing.assert_allclose(path[0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(path[-1], [-1, 0, 0], atol=1e-12)


# -- sensor, calibrations, oracle ------------------------------------------------------

def test_oracle_is_at_the_quantisation_floor(showcase, rotational):
    for rec in (showcase, rotational):
        err = np.abs(oracle_g(rec) - rec.truth_g).mean()
        full = np.abs(oracle_g(rec, cross_axis=True) - rec.truth_g).mean()
        lsb = 1.0 / rec.true_calibration.sensitivity.mean()
        assert 0.2 * lsb < full < 0.35 * lsb          # uniform rounding: LSB / 4
        assert 0.2 * lsb < err < 0.025                  # plus the cross-axis terms


def test_true_and_factory_calibration(showcase):
    params = sensor_params(showcase)
    truth, factory = showcase.true_calibration, showcase.factory
    assert truth.method == 'truth' and factory.method == 'factory'
    np.testing.assert_allclose(truth.offset, params.offset_counts)
    zero = params.offset_at([params.factory_temp_degc])[0]
    sens = params.sensitivity_at([params.factory_temp_degc])[0]
    assert np.all(np.abs(factory.offset - zero) <= 0.02 * sens + 0.5 + 1e-9)
    assert np.all(np.abs(factory.sensitivity - sens) <= 0.01 * sens + 1.0 + 1e-9)
    assert np.all(factory.offset == np.round(factory.offset))   # the K answer: bytes
    assert not np.allclose(factory.offset, truth.offset)


def test_meta_is_json_ready_and_round_trips(showcase):
    text = json.dumps(showcase.meta)
    meta = json.loads(text)
    params = SensorParams.from_dict(meta['sensor'])
    assert params.to_dict() == showcase.meta['sensor']
    assert meta['scenario'] == 'showcase' and meta['seed'] == 7
    with pytest.raises(ValueError):
        SensorParams.from_dict({'offset_counts': [1, 2]})


def test_oracle_refuses_a_foreign_recording(showcase):
    from accel_selfcal.core.types import Recording
    rec = Recording(t_ns=showcase.t_ns[:10], raw=showcase.raw[:10])
    with pytest.raises(ValueError, match='simulated'):
        oracle_g(rec)


def test_drift_follows_temperature():
    rec = simulate('drift', seed=4, duration=4 * 3600)
    temp = temperature_c(rec)
    assert temp.max() - temp.min() > 10.0
    params = sensor_params(rec)
    table = rec.labels == 'lie:table'
    assert table.mean() > 0.6 and (rec.labels == 'walk').any()
    cold = table & (temp < np.percentile(temp[table], 10))
    hot = table & (temp > np.percentile(temp[table], 90))
    # the still sensor's counts move as its offsets do (within the rounding)
    moved = rec.raw[hot].mean(axis=0) - rec.raw[cold].mean(axis=0)
    expect = (params.offset_at(temp[hot]).mean(axis=0) - params.offset_at(temp[cold]).mean(axis=0)
              + (params.sensitivity_at(temp[hot]).mean(axis=0)
                 - params.sensitivity_at(temp[cold]).mean(axis=0)) * rec.truth_g[table].mean(0))
    np.testing.assert_allclose(moved, expect, atol=0.6)
    # the oracle knows the temperature: it beats the map at the reference temperature
    err_ref = np.abs(rec.true_calibration.apply(rec.raw[hot]) - rec.truth_g[hot]).mean()
    assert np.abs(oracle_g(rec)[hot] - rec.truth_g[hot]).mean() <= err_ref + 1e-3


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-50.0, 50.0), min_size=3, max_size=30),
       st.integers(0, 1000), st.floats(-20.0, 70.0))
def test_measure_always_gives_valid_counts(values, seed, temp):
    truth = np.resize(np.asarray(values), (len(values) // 3, 3))
    params = draw_sensor(seed)
    counts = measure(params, truth, temp, np.random.default_rng(seed))
    assert counts.dtype == np.uint8 and counts.shape == truth.shape
    # Where the noiseless reading lies beyond the ADC's ends by more than 6 sigma of the
    # noise (plus the rounding), the count must be saturated: derived from this sensor's
    # own offset, sensitivity and cross-axis mixing, not from a fixed g figure.
    temps = np.full(truth.shape[0], temp)
    sens = params.sensitivity_at(temps)
    clean = params.offset_at(temps) + sens * transform(truth, params.cross_axis)
    margin = 6.0 * params.noise_g * sens + 0.5
    assert np.all(counts[clean < -margin] == 0)
    assert np.all(counts[clean > 255.0 + margin] == 255)


def test_measure_rejects_bad_truth():
    params = draw_sensor(0)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match='finite'):
        measure(params, [[np.nan, 0.0, 1.0]], 25.0, rng)
    with pytest.raises(ValueError, match='shape'):
        measure(params, [1.0, 0.0, 0.0], 25.0, rng)


def test_drift_on_table_faces_shows_every_axis_both_ways():
    plain = simulate('drift', seed=3, duration=3600)
    rec = simulate('drift', seed=3, duration=3600, table_faces=True)
    assert 'table_faces' not in plain.meta and rec.meta['table_faces'] is True
    table = rec.labels == 'lie:table'
    g = rec.truth_g[table]
    assert np.all(g.max(axis=0) > 0.9) and np.all(g.min(axis=0) < -0.9)
    # as drawn, the table sensor lies z up on every rest
    assert np.all(plain.truth_g[plain.labels == 'lie:table'][:, 2] > 0.9)
    # the same schedule apart from the table rests: they last what they lasted
    assert len(rec) == len(plain)
    assert abs(table.mean() - (plain.labels == 'lie:table').mean()) < 0.01
    with pytest.raises(ValueError, match='table_faces'):
        simulate('showcase', seed=3, table_faces=True)
