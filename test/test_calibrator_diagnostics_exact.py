"""calibrator_diagnostics by value: each reported number with its unit (issue 30).

``offset_sd_g`` in g, never in counts (the issue's survivor: 6.4 instead of 0.275 for
the ZSTAR's datasheet prior), the input status's values and counters, the per-map cache,
the warm-up verdicts when the pipeline's stats lack a key. No node, no rclpy spin.
"""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.pipeline import PipelineConfig
from accel_selfcal.ros.calibrator_diagnostics import (calibration_level, calibration_values,
                                                      input_level, input_values,
                                                      map_diagnostics, MapValues,
                                                      PeriodMarks, posterior_sd_values,
                                                      UNIT_SUSPECT_WINDOWS,
                                                      unusable_still_windows, warns_no_input)
from accel_selfcal.ros.calibrator_input import InputCounters, StampCheck
from accel_selfcal.ros.diagnostics import ERROR, OK, STALE, WARN

MS = 1_000_000


def _config(**kw):
    base = dict(window_size=40, threshold=0.6, warmup_windows=10, gravity_warmup_windows=4)
    return PipelineConfig(**dict(base, **kw))


# -- offset_sd_g in g ----------------------------------------------------------------------
def test_offset_sd_g_of_the_zstar_prior_is_0_275_g_not_6_4_counts():
    """Issue 30's survivor: the datasheet prior at 4 g (23.27 counts/g) has an offset sd
    of 6.4 counts = 0.275 g; ``offset_sd_g`` says 0.275, ``offset_sd`` 6.4 (counts)."""
    cal = CalibrationMap.nominal(4.0)
    sd = posterior_sd_values(cal)
    assert sd['offset_sd_g'] == pytest.approx([0.275] * 3, abs=1e-12)
    assert sd['offset_sd'] == pytest.approx([6.4] * 3, abs=1e-12)
    assert sd['gain_sd'] == pytest.approx([0.04] * 3, abs=1e-12)
    assert sd['sensitivity_sd'] == pytest.approx([0.04 * 256 / 11] * 3, abs=1e-12)
    assert sd['sd_source'] == 'prior'
    shown = map_diagnostics(cal)
    assert shown['offset_sd_g'] == '[0.275, 0.275, 0.275]'
    assert shown['offset_sd'] == '[6.4, 6.4, 6.4]'
    assert shown['gain_sd'] == '[0.04, 0.04, 0.04]'


def test_offset_sd_g_divides_by_the_magnitude_of_a_negative_sensitivity():
    cal = CalibrationMap([0.0] * 3, [-20.0, 40.0, -8.0],
                         info={'offset_sd_counts': [2.0, 2.0, 2.0],
                               'sensitivity_sd_counts': [0.4, 0.4, 0.4]})
    sd = posterior_sd_values(cal)
    assert sd['offset_sd_g'] == [0.1, 0.05, 0.25]
    assert sd['gain_sd'] == [0.02, 0.01, 0.05]
    assert sd['offset_sd'] == [2.0, 2.0, 2.0] and sd['sd_source'] == 'posterior'


# -- the map's values, once per map ------------------------------------------------------------
def test_map_values_are_the_maps_diagnostics_computed_once_per_map():
    cache = MapValues()
    a = CalibrationMap.nominal(4.0)
    first = cache.of(a)
    assert first == map_diagnostics(a)
    assert cache.of(a) is first                           # the same map: from the cache
    b = CalibrationMap([120.0] * 3, [20.0] * 3)
    other = cache.of(b)
    assert other == map_diagnostics(b) and other['offset'] == '[120, 120, 120]'
    assert cache.of(a) == first and cache.of(a) is not first   # back to a: computed again


# -- the input status --------------------------------------------------------------------------
def test_input_values_are_the_rates_then_the_counters_in_order():
    n = InputCounters()
    n.received, n.published = 240, 238
    n.count('frame_id')
    n.count('gap')
    values = input_values(19.5, 20.0, n.as_dict(lost=200))
    keys = list(values)
    assert keys[:4] == ['rate_hz', 'expected_rate_hz', 'received', 'published']
    assert keys[-1] == 'lost_estimate'
    assert values['rate_hz'] == 19.5 and values['expected_rate_hz'] == 20.0
    assert values['received'] == 240 and values['published'] == 238
    assert values['frame_id'] == 1 and values['gap'] == 1 and values['lost_estimate'] == 200


def test_a_period_with_every_other_sample_missing_warns_with_the_losses():
    """The input status of a period in which 199 of 398 samples were lost upstream."""
    sc, n, marks = StampCheck(20.0, 5.0), InputCounters(), PeriodMarks(now=0.0)
    t = 10**12
    while sc.loss.learning:
        sc.check(t + 50 * MS, t, 0, 0.05)
        t += 50 * MS
    rate, dropped, lost = marks.advance(1.0, n.received, n.dropped(), sc.loss.lost)
    for _ in range(199):
        sc.check(t + 100 * MS, t, 0, 0.1)
        t += 100 * MS
        n.received += 1
    rate, dropped, lost = marks.advance(20.9, n.received, n.dropped(), sc.loss.lost)
    assert (rate, dropped, lost) == (pytest.approx(10.0), 0, 199)
    assert input_level(20.0, 20.0, dropped, lost) == (
        WARN, 'rate 20.00 Hz; about 199 samples lost upstream (stamps)')
    assert input_values(rate, 20.0, n.as_dict(sc.loss.lost))['lost_estimate'] == 199


def test_input_level_one_loss_or_one_drop_is_a_warning():
    assert input_level(20.0, 20.0, lost=1) == (
        WARN, 'rate 20.00 Hz; about 1 samples lost upstream (stamps)')
    assert input_level(20.0, 20.0, dropped=1) == (WARN, 'rate 20.00 Hz; 1 samples dropped')
    assert input_level(20.0, 20.0, dropped=0, lost=0) == (OK, 'rate 20.00 Hz')


def test_warns_no_input_only_for_an_error_after_samples_arrived():
    assert warns_no_input(ERROR, 1)
    assert warns_no_input(ERROR, 500)
    assert not warns_no_input(ERROR, 0)
    assert not warns_no_input(WARN, 10) and not warns_no_input(OK, 10)
    assert not warns_no_input(STALE, 10)


# -- warm-up with stats that lack a key ---------------------------------------------------------
def test_past_warmup_is_false_without_the_key_and_true_with_it():
    cal = CalibrationMap.nominal(4.0)
    by_map = map_diagnostics(cal)
    kw = dict(prior_source='nominal', window_seconds=2.0, rate_hz=None,
              input_units='counts', sensor_profile='x')
    assert calibration_values(_config(), {}, cal, by_map, {}, **kw)['past_warmup'] is False
    done = calibration_values(_config(), {'warmup_done': True}, cal, by_map, {}, **kw)
    assert done['past_warmup'] is True
    one = calibration_values(_config(), {'warmup_done': 1}, cal, by_map, {}, **kw)
    assert one['past_warmup'] is True


def test_calibration_level_without_stats_is_warm_up():
    cal = CalibrationMap.nominal(4.0)
    assert calibration_level(_config(method='gietzelt2008'), {}, cal, 'nominal') == (
        OK, 'warm-up: publishing the prior (nominal); 0 of 10 windows learned')
    assert calibration_level(_config(), {'warmup_done': True}, cal, 'nominal') == (
        OK, 'nominal calibration in force')
    # gravity_warmup_windows 0 (the g and m/s^2 profiles): no "0 of 0"
    zero = _config(gravity_warmup_windows=0)
    assert calibration_level(zero, {'windows_learned': {'gravity': 0}}, cal, 'profile') == (
        OK, 'warm-up: publishing the prior (profile) until the first still window')
    assert calibration_level(_config(), {'windows_learned': {'gravity': 2}}, cal, 'p') == (
        OK, 'warm-up: publishing the prior (p); 2 of 4 windows learned')


def _quality(**counts):
    return {'gravity_quality': counts}


def test_unusable_still_windows_counts_both_refusals_when_none_was_used():
    assert UNIT_SUSPECT_WINDOWS == 10
    q = unusable_still_windows
    assert q(_quality(passive=12, used=0, rejected_norm=7, rejected_motion=3)) == (7, 3)
    assert q(_quality(passive=10, used=0, rejected_motion=10)) == (0, 10)
    assert q(_quality(passive=10, used=0, rejected_norm=10)) == (10, 0)
    assert q(_quality(passive=20, used=0, rejected_norm=10)) == (10, 0)   # half: enough
    assert q(_quality(passive=21, used=0, rejected_norm=10)) is None      # under half
    assert q(_quality(passive=12, used=0, rejected_norm=9)) is None       # under ten
    assert q(_quality(passive=12, used=1, rejected_norm=11)) is None      # one was used
    assert q(_quality(rejected_norm=6, rejected_motion=4)) == (6, 4)      # counts absent: 0
    assert q(_quality(passive=9, rejected_norm=3, rejected_motion=8)) == (3, 8)
    assert q({}) is None and q({'gravity_quality': None}) is None
    assert q({'gravity_quality': {'error': 'x'}}) is None


def test_calibration_level_warns_in_warm_up_when_no_still_window_was_usable():
    cal = CalibrationMap.nominal(4.0)
    stats = _quality(passive=12, used=0, rejected_norm=11, rejected_motion=1)
    assert calibration_level(_config(), stats, cal, 'profile') == (
        WARN, 'warm-up: publishing the prior (profile); 0 of 4 windows learned; no still '
              'window usable (11 far from 1 g under the prior, 1 moving too much): is '
              'input_units right?')
    # after warm-up the learner's own checks speak; a failing save adds its reason
    assert calibration_level(_config(), dict(stats, warmup_done=True), cal, 'profile') == (
        OK, 'nominal calibration in force')
    assert calibration_level(_config(), stats, cal, 'profile', save_error='disk full')[0] \
        == WARN


def test_period_marks_start_at_zero_counts():
    marks = PeriodMarks(now=10.0)
    assert (marks.received, marks.dropped, marks.lost, marks.time) == (0, 0, 0, 10.0)
    assert marks.advance(12.0, received=10, dropped=3, lost=2) == (5.0, 3, 2)
    assert (marks.received, marks.dropped, marks.lost, marks.time) == (10, 3, 2, 12.0)


def test_offset_sd_values_are_lists_of_floats():
    cal = CalibrationMap([0.0] * 3, [10.0] * 3,
                         info={'offset_sd_counts': [1, 2, 3],
                               'sensitivity_sd_counts': [1, 1, 1]})
    sd = posterior_sd_values(cal)
    assert all(type(v) is float for v in sd['offset_sd'] + sd['sensitivity_sd'])
    assert sd['offset_sd_g'] == [0.1, 0.2, 0.3]
    np.testing.assert_array_equal(sd['gain_sd'], [0.1, 0.1, 0.1])
