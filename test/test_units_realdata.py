"""Real recordings that are not ZSTAR counts, in their own units and rate, through the node.

mobgap's lower-back recordings (100 Hz, g) and imucal's six-position session (204.8 Hz,
here in m/s^2) get a miscalibration typical of the ``generic_mems`` profile injected
(:data:`accel_selfcal.realdata.GENERIC_INJECT_OFFSET_G`, ``GENERIC_INJECT_GAIN``), are
written as CSV files with the unit in the header, read back with
:func:`accel_selfcal.recordings.read_input`, and replayed through the running
CalibratorNode (``replay_bag``: real publishers and subscribers) with ``input_units`` set.
The calibration the node ends with is judged against each recording's own
gravity-consistent calibration: within 1.3x the floor of what the data identifies
(:func:`accel_selfcal.realdata.identifiable_floor`). The same data in g and in m/s^2 must
give the same calibrated output (1e-9 relative) and the same flags.
"""
import numpy as np
import pytest

from accel_selfcal.bag import read_recording, write_recording
from accel_selfcal.core import metrics
from accel_selfcal.core.units import STANDARD_GRAVITY
from accel_selfcal.profiles import get_profile
from accel_selfcal.realdata import (GENERIC_INJECT_OFFSET_G, gravity_consistent,
                                    identifiable_floor, inject, load_imucal_session,
                                    load_mobgap)
from accel_selfcal.recordings import read_input
from accel_selfcal.ros.replayer import replay_bag

FLOOR_FACTOR = 1.3


def _mobgap(shared_data):
    recs = load_mobgap(shared_data / 'mobgap_lower_back')
    parts, t0 = [], 0.0
    for rec in recs:  # one stream: each recording 10 s after the previous one (a gap)
        parts.append(rec['t_s'] - rec['t_s'][0] + t0)
        t0 = parts[-1][-1] + 10.0
    acc = np.vstack([r['acc_g'] for r in recs])
    ref, _ = gravity_consistent(acc, 200)
    return np.concatenate(parts), ref


def _replay(tmp_path, name, t_s, raw, units, **overrides):
    csv = tmp_path / f'{name}.csv'
    header = ','.join(['t_s'] + [f'acc_{a}[{units}]' for a in 'xyz'])
    np.savetxt(csv, np.column_stack([t_s, raw]), delimiter=',', header=header, comments='',
               fmt='%.17g')
    rec = read_input(csv)
    assert rec.meta['input_units'] == units
    np.testing.assert_array_equal(rec.raw, raw)  # the CSV round trip is exact
    write_recording(tmp_path / f'{name}_in', rec)
    params = {'input_units': units, 'state_file': str(tmp_path / f'{name}.json')}
    params.update(overrides)
    result = replay_bag(tmp_path / f'{name}_in', tmp_path / f'{name}_out', overrides=params)
    out = read_recording(tmp_path / f'{name}_out')
    assert result.lost == 0 and result.calibrated_out == len(rec)
    return rec, result, out


def _judge(rec, result, ref):
    cal = result.calibration
    axes = [cal.info['axes'][a] for a in 'xyz']
    prior = get_profile('', rec.meta['input_units']).prior
    floor = identifiable_floor(rec.raw, ref, prior, axes)
    err = metrics.mean_abs_error(cal.apply(rec.raw), ref)
    floor_err = metrics.mean_abs_error(floor.apply(rec.raw), ref)
    prior_err = metrics.mean_abs_error(prior.apply(rec.raw), ref)
    return err, floor_err, prior_err, axes


@pytest.fixture(scope='module')
def mobgap_runs(tmp_path_factory):
    from conftest import SHARED_DATA as shared_data
    if not shared_data.is_dir():
        pytest.skip('../shared/data is not present')
    tmp = tmp_path_factory.mktemp('mobgap_units')
    t_s, ref = _mobgap(shared_data)
    runs = {}
    for units in ('g', 'm/s^2'):
        per_g = 1.0 if units == 'g' else STANDARD_GRAVITY
        runs[units] = _replay(tmp, units.replace('/', '_'), t_s, inject(ref, per_g), units)
    return ref, runs


@pytest.mark.slow  # two whole replays of nine real recordings through the node (12 s)
@pytest.mark.parametrize('units', ['g', 'm/s^2'])
def test_mobgap_in_its_units_through_the_node_reaches_the_floor(mobgap_runs, units):
    ref, runs = mobgap_runs
    rec, result, out = runs[units]
    assert abs(rec.rate_hz - 100.0) < 0.01
    assert result.counters['gap'] == 8  # nine recordings in one stream
    err, floor_err, prior_err, axes = _judge(rec, result, ref)
    assert result.calibration.method == 'gravity', axes
    assert err <= FLOOR_FACTOR * floor_err, (err, floor_err, axes)
    assert err < 0.5 * prior_err, (err, prior_err)  # the injected error was undone
    # the floor leaves an axis to the prior where the posterior says the data leave it
    # there: that must be honest, the injected offset within 2 posterior sd of each
    # estimate (the lower back's medio-lateral offset: about 0.04 g of a 0.05 g prior)
    cal = result.calibration
    truth = np.asarray(GENERIC_INJECT_OFFSET_G)
    sd = np.asarray(cal.info['offset_sd_g'])
    per_g = 1.0 if units == 'g' else STANDARD_GRAVITY
    assert np.all(np.abs(cal.offset / per_g - truth) <= 2 * sd), (cal.offset, truth, sd)
    # and an axis said to be learned moved most of the way from the prior (0) to the truth
    for i, state in enumerate(axes):
        if state != 'prior':
            assert abs(cal.offset[i] / per_g - truth[i]) < 0.5 * abs(truth[i]), (i, cal.offset)


@pytest.mark.slow
def test_mobgap_g_and_si_give_the_same_calibrated_output(mobgap_runs):
    _, runs = mobgap_runs
    (_, res_g, out_g), (_, res_si, out_si) = runs['g'], runs['m/s^2']
    a, b = np.asarray(out_g.calibrated), np.asarray(out_si.calibrated)
    assert a.shape == b.shape and np.all(np.isfinite(a))
    assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(a))
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(out_g.active, out_si.active)
    cal_g, cal_si = res_g.calibration, res_si.calibration
    np.testing.assert_allclose(cal_si.offset, cal_g.offset * STANDARD_GRAVITY, rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(cal_si.sensitivity, cal_g.sensitivity * STANDARD_GRAVITY,
                               rtol=1e-9)


def test_imucal_session_in_si_at_its_rate_reaches_the_floor(shared_data, tmp_path):
    data = load_imucal_session(shared_data / 'imucal_six_position')
    ref = data['ref_g']  # imucal's reference calibration: every face reads 1.000 g
    raw = inject(data['nominal_g'], STANDARD_GRAVITY)
    # Its poses last about 5 s: half-second windows give each pose several still windows.
    rec, result, out = _replay(tmp_path, 'imucal', data['t_s'], raw, 'm/s^2',
                               window_seconds=0.5)
    assert abs(rec.rate_hz - 204.8) < 0.5
    err, floor_err, prior_err, axes = _judge(rec, result, ref)
    assert axes == ['offset+gain'] * 3
    assert err <= FLOOR_FACTOR * floor_err, (err, floor_err)
    assert err < 0.3 * prior_err, (err, prior_err)
