"""Every reported number checked for its value and its unit, not its presence (issue 30).

Posterior and prior spreads in g (the saved calibration's ageing term included), the
cohort's ``errors_g`` in g (not counts), the input-loss estimate and the diagnostics'
``offset_sd_g``: each against a value computed here from its definition.
"""
import ast
import contextlib
import io
import json

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.priors import (datasheet_spread, FACTORY_DELTA_T_C, prior_for,
                                       SENSITIVITY_TC, ZERO_G_TC_G)

SENS = np.array([24.6, 21.9, 23.8])


def _saved(offset_sd_g, gain_sd):
    return CalibrationMap([131.0, 124.5, 133.0], SENS, method='gravity',
                          info={'offset_sd_g': list(offset_sd_g), 'gain_sd': list(gain_sd)})


def test_saved_calibration_prior_ages_by_the_temperature_term():
    """A saved calibration's posterior of 1 mg is not trusted to 1 mg the next day: the
    prior adds, in quadrature, the zero-g temperature drift over half the 2-sigma
    temperature difference (2 mg/degC x 5 degC = 10 mg) and the sensitivity's (0.15 %)."""
    prior = prior_for(_saved([0.001, 0.002, 0.0005], [1e-4, 2e-4, 5e-5]))
    assert prior.source == 'saved calibration'
    age_off = ZERO_G_TC_G * FACTORY_DELTA_T_C / 2
    age_gain = SENSITIVITY_TC * FACTORY_DELTA_T_C / 2
    assert (age_off, age_gain) == pytest.approx((0.010, 0.0015))
    np.testing.assert_allclose(prior.offset_std_g,
                               np.sqrt(np.array([0.001, 0.002, 0.0005]) ** 2 + 0.010 ** 2),
                               rtol=1e-12)
    np.testing.assert_allclose(prior.gain_std,
                               np.sqrt(np.array([1e-4, 2e-4, 5e-5]) ** 2 + 0.0015 ** 2),
                               rtol=1e-12)
    # in raw units: offset sd in counts = g x counts per g
    np.testing.assert_allclose(prior.std[:3], prior.offset_std_g * SENS, rtol=1e-12)
    np.testing.assert_allclose(prior.std[3:], prior.gain_std * SENS, rtol=1e-12)


def test_saved_prior_floors_a_zero_posterior_before_ageing():
    prior = prior_for(_saved([0.0] * 3, [0.0] * 3))
    np.testing.assert_allclose(prior.offset_std_g, np.hypot(1e-4, 0.010), rtol=1e-12)
    np.testing.assert_allclose(prior.gain_std, np.hypot(1e-5, 0.0015), rtol=1e-12)


def test_datasheet_prior_spread_in_g_and_relative():
    """The nominal 4 g map's prior: the datasheet's zero-g and sensitivity ranges at
    2 sigma, in g and relative, whatever the counts per g."""
    nominal = CalibrationMap.nominal(4.0)
    prior = prior_for(nominal)
    off, gain = datasheet_spread(4.0)
    # zero-g 1.485..1.815 V around 1.65 V at 0.3 V/g: +-0.55 g = 2 sigma
    assert off == pytest.approx(0.165 / 0.3 / 2) and gain == pytest.approx(0.024 / 0.3 / 2)
    np.testing.assert_allclose(prior.offset_std_g, off)
    np.testing.assert_allclose(prior.gain_std, gain)
    np.testing.assert_allclose(prior.std[:3], off * np.abs(nominal.sensitivity))


# -- input losses ------------------------------------------------------------------------------
def test_loss_counter_counts_every_other_sample_missing():
    """At 20 Hz with every other sample missing, 200 arrivals (199 steps of 100 ms) lost
    199 samples; a step of 1.5 periods or less loses none; a 1 s gap loses 19."""
    from accel_selfcal.ros.health import LossCounter
    loss = LossCounter(20.0)
    assert sum(loss.step(100_000_000) for _ in range(199)) == 199 == loss.lost
    assert loss.step(75_000_000) == 0 and loss.step(50_000_000) == 0
    assert loss.step(1_000_000_000) == 19 and loss.lost == 218
    assert loss.step(-5_000_000_000) == 0 and loss.lost == 218


@pytest.fixture
def node(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    params = [Parameter('state_file', value=str(tmp_path / 'state.json')),
              Parameter('save_period_s', value=0.0)]
    n = CalibratorNode(context=ros_context, parameter_overrides=params,
                       diagnostics_timer=False)
    yield n
    n.destroy_node()


def _feed(node, stamps_ns, xyz=(131.0, 124.0, 156.0)):
    from rclpy.serialization import serialize_message
    from accel_selfcal.ros.conversions import make_imu
    for t in stamps_ns:
        node._on_raw(serialize_message(make_imu(int(t), 'accel', xyz)))   # noqa: SLF001


def _values(node, which):
    statuses = node.diagnostic_statuses(messages=False)
    (status,) = [s for s in statuses if s[1].endswith(f': {which}')]
    return dict(status[4])


@pytest.mark.ros
def test_node_lost_estimate_with_every_other_sample_missing(node):
    """The calibrator's own count, through its input path and its diagnostics.

    The loss counter measures the rate from the stamps (issue 26 item 11): 40 samples at
    20 Hz show it, then 200 arrive with every other one missing (200 steps of 100 ms).
    """
    steady = 1_000_000_000 + 50_000_000 * np.arange(40)
    _feed(node, np.concatenate([steady, steady[-1] + 100_000_000 * np.arange(1, 201)]))
    assert node.counters()['received'] == 240
    assert node.counters()['lost_estimate'] == 200
    values = _values(node, 'input')
    assert int(values['lost_estimate']) == 200 and int(values['received']) == 240


@pytest.mark.ros
def test_node_diagnostics_offset_sd_in_g_and_in_counts(node):
    """In warm-up the node reports the prior's spread: ``offset_sd_g`` in g (the datasheet's
    0.275 g at 4 g), ``offset_sd`` in input units (counts: 0.275 g x counts per g)."""
    values = _values(node, 'calibration')
    cal = node.calibration
    prior = prior_for(cal)
    sd_g = np.array(ast.literal_eval(values['offset_sd_g']), dtype=float)
    sd_counts = np.array(ast.literal_eval(values['offset_sd']), dtype=float)
    gain_sd = np.array(ast.literal_eval(values['gain_sd']), dtype=float)
    np.testing.assert_allclose(sd_g, prior.offset_std_g, rtol=1e-6)
    assert np.all(sd_g == pytest.approx(0.275, abs=0.001))
    np.testing.assert_allclose(sd_counts, prior.offset_std_g * np.abs(cal.sensitivity),
                               rtol=1e-6)
    np.testing.assert_allclose(gain_sd, prior.gain_std, rtol=1e-6)


# -- the cohort's errors -----------------------------------------------------------------------
@pytest.fixture(scope='module')
def simulated(tmp_path_factory):
    from accel_selfcal.bag import write_recording
    from accel_selfcal.sim.scenarios import simulate
    root = tmp_path_factory.mktemp('sim')
    write_recording(root / 'rec', simulate('showcase', seed=4, duration=120.0))
    return root / 'rec'


def test_cohort_calibrate_errors_g_are_in_g(simulated, tmp_path):
    """A calibrate cohort row's ``errors_g`` is the worst axis's error at rest in g,
    ``|offset error| / sensitivity + |gain error|``, from the row's own map and the
    recording's true one; the summary's figures are made of those."""
    from accel_selfcal.cli import main
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(['calibrate', str(simulated.parent), '--method', 'gravity', '--json',
                     '--jobs', '1', '--summary', str(tmp_path / 's')])
    assert code == 0
    summary = json.loads(out.getvalue())
    (row,) = summary['rows']
    true = row['result']['true_calibration']
    off = np.abs(np.subtract(row['offset'], true['offset']))
    gain = np.abs(np.divide(row['sensitivity'], true['sensitivity']) - 1.0)
    want = float(np.max(off / np.abs(true['sensitivity']) + gain))
    assert row['errors_g']['gravity'] == pytest.approx(want, rel=1e-9)
    assert 0.0 < want < 0.1   # g: a calibrated map is within 0.1 g of the truth
    assert row['offset_error_counts'] == pytest.approx(float(off.max()), rel=1e-9)
    stats = summary['methods']['gravity']
    assert stats['n'] == 1 and stats['mean'] == pytest.approx(want, rel=1e-9)


# -- core/units.py: the numbers every unit conversion is made of -------------------------------
def test_unit_constants_and_conversions_by_value():
    from accel_selfcal.core import units
    assert units.STANDARD_GRAVITY == 9.80665 and units.NOMINAL_ZERO_COUNTS == 128.0
    assert units.ADC_VOLTS_PER_COUNT == pytest.approx(3.3 / 256)
    for code, (g_range, volts) in units.G_RANGES.items():
        assert units.g_range_code(g_range) == code
        assert units.g_range_code(str(g_range)) == code
        assert units.nominal_counts_per_g(g_range) == pytest.approx(volts * 256 / 3.3)
    assert units.g_range_code(4.0 + 1e-12) == 2
    for bad in (3.0, 4.001, 0.0):
        with pytest.raises(ValueError, match='g_range must be one of'):
            units.g_range_code(bad)
    assert units.nominal_counts_per_g() == pytest.approx(0.3 * 256 / 3.3)
    assert units.units_per_g('g') == 1.0 and units.units_per_g('m/s^2') == 9.80665
    for bad in ('counts', 'G', ''):
        with pytest.raises(ValueError, match="needs 'g' or 'm/s\\^2'"):
            units.units_per_g(bad)


@pytest.mark.parametrize('seconds,rate,want', [
    (2.0, 20.0, 40), (2.0, 100.0, 200), (0.05, 20.0, 2), (0.01, 20.0, 2), (0.075, 20.0, 2),
    (0.125, 20.0, 2), (0.175, 20.0, 4), (1000.0, 200.0, 100000), (1000.0, 99.0, 99000),
    (5000.0, 20.0, 100000), (1e-3, 1e3, 2), (2.0, 0.5, 2), (1e7, 1e5, 100000),
    (3600.0, 1e9, 100000)])
def test_window_samples_rounds_and_clamps(seconds, rate, want):
    from accel_selfcal.core.units import window_samples
    assert window_samples(seconds, rate) == want


@pytest.mark.parametrize('seconds,rate', [(0.0, 20.0), (-1.0, 20.0), (2.0, 0.0), (2.0, -5.0),
                                          (1e300, 1e300), (float('nan'), 20.0),
                                          (float('inf'), 20.0), (2.0, float('inf'))])
def test_window_samples_refuses_what_is_not_a_window(seconds, rate):
    from accel_selfcal.core.units import window_samples
    with pytest.raises(ValueError, match='need window_seconds > 0'):
        window_samples(seconds, rate)
