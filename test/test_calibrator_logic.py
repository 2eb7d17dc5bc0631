"""The calibrator's logic by value, without a node or an executor (no rclpy spin).

What the node's callbacks use, each module of the re-cut (issue 29) on its own: the
input checks (structure, frame_id, values, stamps, the rate probe), the CDR bytes and
messages published (covariance in g^2 or (m/s^2)^2), the diagnostics values (in g, not
counts), parameter checks and their reasons, the prior and its spreads, the state file.
Fast, so a mutation tool (bench/mutate.py) sees every function here in a few seconds.
"""
import math
import pathlib
import re
import struct

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool

from accel_selfcal.core.calibration import CalibrationMap, ImplausibleCalibration
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
from accel_selfcal.core.priors import prior_for
from accel_selfcal.core.units import STANDARD_GRAVITY, window_samples
from accel_selfcal.profiles import get_profile
from accel_selfcal.ros import calibrator_input as ci
from accel_selfcal.ros import calibrator_node
from accel_selfcal.ros.calibrator_diagnostics import (calibration_level, calibration_values,
                                                      flatten, input_level, map_diagnostics,
                                                      PeriodMarks, posterior_sd_values)
from accel_selfcal.ros.calibrator_input import (Drop, Event, RATE_PROBE, RATE_PROBE_MAX,
                                                RateProbe, read_layout, StampCheck,
                                                value_drop, within)
from accel_selfcal.ros.calibrator_output import (active_cdr, map_message,
                                                 output_covariance,
                                                 window_message)
from accel_selfcal.ros.calibrator_params import (apply_changes, parameter_specs,
                                                 pipeline_config, profile_specs, TUNABLE,
                                                 tunable_changes)
from accel_selfcal.ros.calibrator_prior import (factory_map, prior_from_params, prior_spread,
                                                prior_text, same_map)
from accel_selfcal.ros.calibrator_state import (CalibratorState, restored_pipeline,
                                                state_payload, STRUCTURAL)
from accel_selfcal.ros.conversions import make_imu
from accel_selfcal.ros.diagnostics import ERROR, OK, WARN
from accel_selfcal.ros.imu_cdr import (Cdr, CDR_BE, CDR_LE, Layout, MIN_IMU_CDR,
                                       with_acceleration)
from imu_bytes import imu_cdr

MS = 1_000_000          # ns
PERIOD = 50 * MS        # 20 Hz, the ZSTAR profile's rate
ZSTAR = get_profile('', 'counts')
G2 = STANDARD_GRAVITY ** 2


def defaults(profile=ZSTAR, **over):
    """Return the parameter values the node would have with nothing set (and ``over``)."""
    p = {s.name: s.default for s in parameter_specs(profile)}
    p.update(over)
    return p


class Log:
    """A logger that keeps what it was told (rclpy's signature: throttle keywords)."""

    def __init__(self):
        self.lines = []

    def _keep(self, level):
        return lambda text, **kw: self.lines.append((level, text))

    def __getattr__(self, level):
        return self._keep(level)


# -- the Imu bytes ---------------------------------------------------------------------
def test_hand_built_imu_is_what_rclpy_serializes():
    msg = make_imu(3 * 10**9 + 7, 'accel_link', (1.0, 2.0, 3.0), [0.5] * 9)
    mine = imu_cdr(3 * 10**9 + 7, 'accel_link', (1.0, 2.0, 3.0), [0.5] * 9)
    theirs = serialize_message(msg)
    assert len(mine) == len(theirs) and mine[28:] == theirs[28:]   # byte 27: padding
    assert deserialize_message(mine, Imu) == msg


@pytest.mark.parametrize('order', ['<', '>'])
def test_cdr_structs_read_the_imu_fields_in_their_byte_order(order):
    cdr = Cdr(order)
    assert (cdr.u32.format, cdr.vec3.format, cdr.cov.format) == (order + 'I', order + '3d',
                                                                 order + '9d')
    assert (cdr.u32.size, cdr.vec3.size, cdr.cov.size) == (4, 24, 72)
    assert cdr.u32.unpack(struct.pack(order + 'I', 2**32 - 1)) == (2**32 - 1,)


@pytest.mark.parametrize('order', ['<', '>'])
@pytest.mark.parametrize('frame', ['a', 'abc', 'accel_link', 'x' * 8])
def test_layout_reads_stamp_and_acceleration_in_either_byte_order(order, frame):
    data = imu_cdr(12 * 10**9 + 345, frame, (120.5, -3.0, 255.0), order=order)
    lay = read_layout(data)
    assert isinstance(lay, Layout) and lay.cdr is (CDR_LE if order == '<' else CDR_BE)
    assert lay.fields.unpack_from(data, 4) == (12, 345, 120.5, -3.0, 255.0)
    assert lay.frame_id == frame and lay.frame_cdr == frame.encode() + b'\x00'
    assert lay.matches(data)
    assert not lay.matches(imu_cdr(0, frame + 'y', (0, 0, 0), order=order))
    other = '>' if order == '<' else '<'
    assert not lay.matches(imu_cdr(0, frame, (0, 0, 0), order=other))


def test_with_acceleration_rewrites_only_the_acceleration_and_its_covariance():
    data = serialize_message(make_imu(5 * 10**9 + 1, 'f', (1.0, 2.0, 3.0), [1.0] * 9))
    lay = read_layout(data)
    cov = CDR_LE.cov.pack(*[float(k) for k in range(9)])
    out = with_acceleration(data, lay, 0.5, -0.25, 1.0, cov)
    assert len(out) == len(data) and out[:lay.acc] == data[:lay.acc]
    msg = deserialize_message(out, Imu)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (5, 1, 'f')
    assert (msg.linear_acceleration.x, msg.linear_acceleration.y,
            msg.linear_acceleration.z) == (0.5, -0.25, 1.0)
    assert list(msg.linear_acceleration_covariance) == [float(k) for k in range(9)]
    assert msg.orientation_covariance[0] == -1.0


# -- input checks ----------------------------------------------------------------------
def test_read_layout_drops_malformed_messages_with_their_reason():
    data = imu_cdr(0, 'f', (1, 2, 3))
    short = read_layout(data[:MIN_IMU_CDR - 1])
    assert short == Drop('malformed', f'{MIN_IMU_CDR - 1} bytes is too short for an Imu')
    assert read_layout(data + b'\x00').kind == 'malformed'   # one byte too many
    assert read_layout(data[:-1]).kind == 'malformed'        # one byte too few
    empty = bytearray(imu_cdr(0, 'abcdefg', (1, 2, 3)))
    empty[12:16] = struct.pack('<I', 0)                       # a frame_id of length 0
    assert read_layout(bytes(empty)).kind == 'malformed'
    assert isinstance(read_layout(imu_cdr(0, 'f', (1, 2, 3))[:MIN_IMU_CDR + 3]), Layout)
    assert read_layout(imu_cdr(0, 'f', (1, 2, 3))[:MIN_IMU_CDR + 2]).kind == 'malformed'


def test_read_layout_checks_the_frame_id_only_when_one_is_locked():
    data = imu_cdr(0, 'left', (1, 2, 3))
    assert read_layout(data, b'left\x00', 'left').frame_id == 'left'
    drop = read_layout(data, b'right\x00', 'right')
    assert drop == Drop('frame_id', "'left', expected 'right'")
    assert isinstance(read_layout(data, None, None), Layout)


def test_value_drop_tells_out_of_range_from_non_finite():
    assert value_drop(256.0, 1.0, 2.0, 0.0, 255.0) == Drop(
        'out_of_range', '(256.0, 1.0, 2.0) outside [0.0, 255.0]')
    assert value_drop(1.0, 1.0, -1.0, 0.0, 255.0).kind == 'out_of_range'
    for bad in (math.nan, math.inf, -math.inf):
        assert value_drop(1.0, bad, 2.0, 0.0, 255.0) == Drop('non_finite', f'(1.0, {bad}, 2.0)')
        assert value_drop(1.0, 2.0, bad, 0.0, 255.0).kind == 'non_finite'
        assert value_drop(bad, 2.0, 3.0, 0.0, 255.0).kind == 'non_finite'


def test_stamp_check_limits_at_20_hz():
    sc = StampCheck(20.0, gap_periods=5.0)
    assert sc.gap_ns == 250 * MS and sc.quiet_ns == 75 * MS   # 1.5 periods
    assert StampCheck(20.0, gap_periods=1.5).quiet_ns == 75 * MS
    assert StampCheck(20.0, gap_periods=1.2).quiet_ns == 60 * MS   # the gap, when shorter


def test_stamp_check_first_stamp_passes_and_repeats_and_small_steps_back_drop():
    t = 10**12
    sc = StampCheck(20.0, 5.0)
    assert sc.check(t, None, now_ns=0, wall_dt_s=0.05) is None
    assert sc.check(t, t, 0, 0.05) == Drop('repeated_stamp', f'stamp {t} ns seen before')
    assert sc.check(t - MS, t, 0, 0.05) == Drop('backwards_stamp',
                                                f'stamp {t - MS} ns, {MS} ns back')
    assert sc.check(t - sc.gap_ns, t, 0, 0.05).kind == 'backwards_stamp'


def test_stamp_check_far_back_is_a_clock_reset_that_keeps_the_sample():
    t = 10**12
    sc = StampCheck(20.0, 5.0)
    assert sc.check(t - sc.gap_ns - 1, t, 0, 0.05) == Event(
        'clock_reset', 'stamps jumped back by 0.250 s', 0)
    assert sc.check(t - 3600 * 10**9, t, 0, 0.05).kind == 'clock_reset'
    assert sc.loss.lost == 0


def test_stamp_check_gaps_count_their_lost_samples():
    t = 10**12
    sc = StampCheck(20.0, 5.0)
    assert sc.check(t + sc.gap_ns, t, 0, 1.0) is None        # not longer than a gap
    assert sc.loss.lost == 4
    assert sc.check(t + sc.gap_ns + 1, t, 0, 1.0).kind == 'gap'
    gap = sc.check(t + 10**9, t, 0, 1.0)
    assert gap == Event('gap', '1.000 s without samples', 19)
    assert sc.loss.lost == 4 + 4 + 19


def test_stamp_check_every_other_sample_missing_counts_each_one_lost():
    """Issue 30: lost_estimate with every other sample missing at 20 Hz is not 0."""
    sc = StampCheck(20.0, 5.0)
    t = 10**12
    for _ in range(16):                                        # the rate learned: 20 Hz
        assert sc.check(t + PERIOD, t, 0, 0.05) is None
        t += PERIOD
    assert not sc.loss.learning and sc.loss.lost == 0
    for _ in range(200):
        assert sc.check(t + 2 * PERIOD, t, 0, 0.1) is None
        t += 2 * PERIOD
    assert sc.loss.lost == 200


def test_stamp_check_an_hour_gap_after_an_hour_is_time_but_a_clock_jump_is_not():
    t = 10**12
    hour = 3600 * 10**9
    sc = StampCheck(20.0, 5.0)
    gap = sc.check(t + hour, t, 0, wall_dt_s=3600.0)
    assert gap.kind == 'gap' and gap.skipped == 3600 * 20 - 1
    jump = sc.check(t + 2 * hour + 10**9, t, 0, wall_dt_s=0.05)   # 50 ms of wall time
    assert jump == Event('clock_jump', 'stamps jumped ahead by 7201.000 s', 0)
    jump = sc.check(t + 2 * hour + 10**9, t, 0, wall_dt_s=10.0)   # 10 s of wall time
    assert jump.kind == 'clock_jump' and jump.skipped == 199
    assert sc.loss.jumps == 2


def test_stamp_check_drops_stamps_from_the_far_future_only():
    now = 10**18
    sc = StampCheck(20.0, 5.0)
    ahead = now + 61 * 10**9
    assert sc.check(ahead, None, now, 0.05) == Drop(
        'future_stamp', f'stamp {ahead} ns is 61 s ahead of the clock')
    assert sc.check(now + 60 * 10**9, None, now, 0.05) is None
    assert sc.check(ahead, None, 0, 0.05) is None              # clock unknown
    assert sc.check(ahead, None, -1, 0.05) is None


def test_stamp_check_learns_the_stamps_rate_and_tightens_the_quiet_step():
    sc = StampCheck(20.0, 5.0)
    t = 10**12
    for _ in range(16):                                        # health.LEARN_STEPS
        sc.check(t + 10 * MS, t, 0, 0.01)
        t += 10 * MS
    assert sc.loss.rate_hz == pytest.approx(100.0) and not sc.loss.learning
    assert sc.quiet_ns == 15 * MS
    assert sc.check(t + 20 * MS, t, 0, 0.02) is None and sc.loss.lost == 1


def test_within_is_inclusive_and_symmetric():
    assert within(1.0, 1.25, 1.25) and within(1.25, 1.0, 1.25)
    assert not within(1.0, 1.2501, 1.25) and not within(1.2501, 1.0, 1.25)


def _probe(stamps, expected_hz=20.0):
    probe = RateProbe(expected_hz)
    results = [probe.add(int(t)) for t in stamps]
    return probe, results


def test_rate_probe_measures_a_regular_stream_after_its_steps():
    probe, results = _probe(np.arange(RATE_PROBE + 1) * 10 * MS)
    assert results[:-1] == [None] * RATE_PROBE
    assert results[-1] == ci.ProbeResult(100.0, False) and probe.medians == [10 * MS]


def test_rate_probe_uses_the_median_not_the_mean():
    stamps = np.cumsum([0] + [10 * MS] * 7 + [11 * MS])
    assert _probe(stamps)[1][-1].rate_hz == pytest.approx(100.0)


def test_rate_probe_remeasures_a_stall_and_its_burst():
    stalled = np.cumsum([0, 10 * MS, 10 * MS, 10 * MS, 10 * MS, 10 * MS, MS, MS, 400 * MS])
    probe, results = _probe(stalled)
    assert results[-1] is None and probe.stamps == [int(stalled[-1])]
    regular = stalled[-1] + np.arange(1, RATE_PROBE + 1) * 10 * MS
    assert [probe.add(int(t)) for t in regular][-1] == ci.ProbeResult(100.0, False)
    assert len(probe.medians) == 2


def test_rate_probe_far_from_the_expected_rate_needs_a_second_agreeing_probe():
    burst = np.arange(RATE_PROBE + 1) * MS // 100            # 100 kHz under 20 Hz
    probe, results = _probe(burst)
    assert results[-1] is None
    more = burst[-1] + np.arange(1, RATE_PROBE + 1) * MS // 100
    assert [probe.add(int(t)) for t in more][-1].rate_hz == pytest.approx(100_000.0)


def test_rate_probe_gives_up_on_irregular_stamps_with_the_median_of_its_medians():
    probe = RateProbe(20.0)
    t = 0
    assert probe.add(t) is None
    found = []
    for k in range(RATE_PROBE_MAX):
        step = (10 + k) * MS
        for dt in [step] * (RATE_PROBE - 1) + [100 * step]:   # the mean far from the median
            t += dt
            found.append(probe.add(t))
    assert found[:-1] == [None] * (len(found) - 1)
    assert probe.medians == [(10 + k) * MS for k in range(RATE_PROBE_MAX)]
    assert found[-1] == ci.ProbeResult(1e9 / (12 * MS), True)


def test_rate_probe_of_stamps_that_never_move_forward_has_no_rate():
    _, results = _probe([5 * MS] * (RATE_PROBE + 1))
    assert results[-1] == ci.ProbeResult(None, False)


# -- what is published ---------------------------------------------------------------------
def test_output_covariance_carries_the_input_covariance_into_g_and_m_per_s2():
    own = np.diag([1e-4, 2e-4, 3e-4])
    sens = np.array([20.0, 25.0, -40.0])
    given = np.diag([4.0, 25.0, 16.0])              # counts^2
    np.testing.assert_array_equal(output_covariance(own, None, sens, 1.0), own)
    in_g = output_covariance(own, given, sens, 1.0)
    np.testing.assert_allclose(np.diag(in_g), [0.01 + 1e-4, 0.04 + 2e-4, 0.01 + 3e-4])
    full = np.full((3, 3), 4.0)
    np.testing.assert_allclose(output_covariance(np.zeros((3, 3)), full, sens, 1.0)[0, 2],
                               4.0 / (20.0 * -40.0))
    in_si = output_covariance(own * G2, given, sens, STANDARD_GRAVITY)
    np.testing.assert_allclose(in_si, in_g * G2)
    bad = given.copy()
    bad[1, 1] = math.inf
    np.testing.assert_array_equal(output_covariance(own, bad, sens, 1.0), own)


def test_active_cdr_is_the_serialized_verdict():
    assert deserialize_message(active_cdr(True), Bool).data is True
    assert deserialize_message(active_cdr(False), Bool).data is False
    assert active_cdr(1) == active_cdr(True) and active_cdr(None) == active_cdr(False)


def test_window_message_holds_verdict_score_and_span():
    msg = window_message(7 * 10**9 + 500 * MS, 'left', True, 1.75, first_ns=5 * 10**9)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (7, 500 * MS)
    assert msg.header.frame_id == 'left'
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (1.0, 1.75, 2.5)
    passive = window_message(10**9, None, False, 0.25)
    assert passive.header.frame_id == '' and (passive.vector.x, passive.vector.z) == (0.0, 0.0)


def test_map_message_is_offset_then_sensitivity():
    cal = CalibrationMap([1.0, 2.0, 3.0], [20.0, 21.0, 22.0])
    assert list(map_message(cal).data) == [1.0, 2.0, 3.0, 20.0, 21.0, 22.0]


# -- diagnostics values ----------------------------------------------------------------
def test_posterior_sd_values_are_in_input_units_and_in_g():
    cal = CalibrationMap([128.0] * 3, [20.0, 25.0, -40.0], method='gravity',
                         info={'offset_sd_counts': [2.0, 5.0, 4.0],
                               'sensitivity_sd_counts': [0.2, 0.5, 0.4]})
    sd = posterior_sd_values(cal)
    assert sd['offset_sd'] == [2.0, 5.0, 4.0] and sd['sensitivity_sd'] == [0.2, 0.5, 0.4]
    np.testing.assert_allclose(sd['offset_sd_g'], [0.1, 0.2, 0.1])
    np.testing.assert_allclose(sd['gain_sd'], [0.01, 0.02, 0.01])
    assert sd['sd_source'] == 'posterior'


def test_posterior_sd_values_of_a_map_without_posterior_are_its_priors():
    cal = CalibrationMap.nominal(4.0)
    sd = posterior_sd_values(cal)
    std = prior_for(cal).std
    np.testing.assert_allclose(sd['offset_sd'], std[:3])
    np.testing.assert_allclose(sd['offset_sd_g'], std[:3] / cal.sensitivity)
    np.testing.assert_allclose(sd['gain_sd'], std[3:] / cal.sensitivity)
    assert sd['sd_source'] == 'prior' and sd['offset_sd_g'][0] < sd['offset_sd'][0]


def test_map_diagnostics_are_formatted_once_per_map():
    cal = CalibrationMap([128.0, 127.5, 129.0], [23.25, 23.0, 24.0],
                         identified=(True, True, False),
                         info={'offset_sd_counts': [2.0] * 3,
                               'sensitivity_sd_counts': [0.2] * 3})
    values = map_diagnostics(cal)
    assert values['offset'] == '[128, 127.5, 129]'
    assert values['sensitivity'] == '[23.25, 23, 24]'
    assert values['identified_axes'] == '[True, True, False]'
    assert values['offset_sd_g'] == '[0.0860215, 0.0869565, 0.0833333]'
    assert values['sd_source'] == 'posterior'
    assert 'identified_axes' not in map_diagnostics(CalibrationMap.nominal(4.0))


def test_flatten_dots_nested_keys():
    assert dict(flatten({'a': {'b': {'c': 1}, 'd': 2}, 'e': 3})) == {'a.b.c': 1, 'a.d': 2,
                                                                     'e': 3}


def _config(**kw):
    base = dict(window_size=40, threshold=0.6, warmup_windows=10, gravity_warmup_windows=4)
    return PipelineConfig(**dict(base, **kw))


def test_calibration_values_in_order_and_from_their_sources():
    cal = CalibrationMap.nominal(4.0)
    by_map = map_diagnostics(cal)
    stats = {'applied': 'prior', 'warmup_done': False, 'windows': 3,
             'windows_learned': {'gietzelt2008': 3}, 'offset': 'not this one'}
    state = {'state_file': '/s.json', 'saves': 2}
    values = calibration_values(_config(), stats, cal, by_map, state, prior_source='nominal',
                                window_seconds=2.0, rate_hz=None, input_units='counts',
                                sensor_profile='mma7260q_4g')
    keys = list(values)
    assert keys[:14] == ['method', 'applied', 'offset', 'sensitivity', 'prior_source',
                         'past_warmup', 'warmup_windows', 'gravity_warmup_windows',
                         'window_size', 'window_seconds', 'rate_from_stamps_hz', 'threshold',
                         'input_units', 'sensor_profile']
    assert (values['warmup_windows'], values['gravity_warmup_windows']) == (10, 4)
    assert keys[-2:] == ['state_file', 'saves']
    assert values['offset'] == by_map['offset'] and values['applied'] == 'prior'
    assert values['rate_from_stamps_hz'] == 'not measured' and values['past_warmup'] is False
    assert values['windows_learned.gietzelt2008'] == 3 and values['windows'] == 3
    assert values['offset_sd_g'] == by_map['offset_sd_g']
    measured = calibration_values(_config(), {}, cal, by_map, {}, prior_source='nominal',
                                  window_seconds=2.0, rate_hz=99.5, input_units='counts',
                                  sensor_profile='x')
    assert measured['rate_from_stamps_hz'] == 99.5 and measured['applied'] == 'nominal'


def test_calibration_level_says_how_far_warm_up_is_and_warns_when_saves_fail():
    cal = CalibrationMap.nominal(4.0)
    stats = {'warmup_done': False, 'windows_learned': {'gietzelt2008': 3, 'gravity': 1}}
    assert calibration_level(_config(method='gietzelt2008'), stats, cal, 'nominal') == (
        OK, 'warm-up: publishing the prior (nominal); 3 of 10 windows learned')
    # each method counts against its own warm-up (gravity: gravity_warmup_windows)
    assert calibration_level(_config(method='gravity'), stats, cal, 'factory')[1].endswith(
        '1 of 4 windows learned')
    assert calibration_level(_config(), {}, cal, 'nominal')[1].endswith('0 of 4 windows '
                                                                        'learned')
    learned = CalibrationMap([128.0] * 3, [23.0] * 3, method='gravity')
    assert calibration_level(_config(), {'warmup_done': True}, learned, 'nominal') == (
        OK, 'gravity calibration in force')
    level, message = calibration_level(_config(), {'warmup_done': True}, learned, 'nominal',
                                       'disk full')
    assert level == WARN and message == 'gravity calibration in force; saves fail: disk full'


def test_input_level_warns_about_drops_then_losses_and_errors_without_input():
    assert input_level(20.0, 20.0) == (OK, 'rate 20.00 Hz')
    assert input_level(20.0, 20.0, dropped=3) == (WARN, 'rate 20.00 Hz; 3 samples dropped')
    assert input_level(20.0, 20.0, lost=7) == (
        WARN, 'rate 20.00 Hz; about 7 samples lost upstream (stamps)')
    assert input_level(20.0, 20.0, dropped=1, lost=7) == (WARN, 'rate 20.00 Hz; 1 samples '
                                                                'dropped')
    assert input_level(0.0, 20.0, dropped=5, lost=5) == (ERROR, 'no events')
    assert input_level(10.0, 20.0, dropped=5)[1] == 'rate 10.00 Hz, expected 20.00 Hz'


def test_period_marks_give_the_rate_and_the_news_of_one_period():
    marks = PeriodMarks(now=100.0)
    assert marks.advance(101.0, received=20, dropped=2, lost=1) == (20.0, 2, 1)
    assert marks.advance(103.0, received=30, dropped=2, lost=4) == (5.0, 0, 3)
    rate, _, _ = marks.advance(103.0, received=31, dropped=2, lost=4)   # no time passed
    assert rate == pytest.approx(1e9)


# -- parameters ----------------------------------------------------------------------------
def test_profile_specs_come_first_and_defaults_follow_the_profile():
    names = [s.name for s in parameter_specs()]
    assert names[:3] == [s.name for s in profile_specs()]
    counts = defaults()
    assert counts['integer_input'] is True and counts['expected_rate_hz'] == 20.0
    assert (counts['input_min'], counts['input_max']) == (0.0, 255.0)
    si = defaults(get_profile('', 'm/s^2'))
    assert si['integer_input'] is False and si['expected_rate_hz'] == 100.0
    assert si['input_max'] == pytest.approx(16 * STANDARD_GRAVITY)
    assert all(not spec.read_only for spec in parameter_specs() if spec.name in TUNABLE)
    assert sum(not spec.read_only for spec in parameter_specs()) == len(TUNABLE)


def test_pipeline_config_from_values():
    cfg = pipeline_config(defaults(), {'offset_std_g': 0.05, 'gain_std': 0.02})
    assert cfg.window_size == window_samples(2.0, 20.0) and cfg.rate_hz == 20.0
    assert (cfg.offset_std_g, cfg.gain_std) == (0.05, 0.02) and cfg.integer_input
    cfg = pipeline_config(defaults(window_size=12, expected_rate_hz=100.0),
                          {'offset_std_g': 0.05, 'gain_std': 0.02})
    assert cfg.window_size == 12 and cfg.rate_hz == 100.0
    with pytest.raises(ValueError, match='input_min < input_max'):
        pipeline_config(defaults(input_min=9.0, input_max=9.0),
                        {'offset_std_g': 0.05, 'gain_std': 0.02})


SPECS = {s.name: s for s in parameter_specs()}


def test_tunable_changes_refuse_with_a_reason():
    res, changes, _ = tunable_changes(SPECS, [Parameter('output_units', value='m/s^2')],
                                      2.0, 20.0)
    assert not res.successful and res.reason == 'output_units is read-only: set it at start-up'
    assert changes == {}
    res, _, _ = tunable_changes(SPECS, [Parameter('threshold', value=200.0)], 2.0, 20.0)
    assert not res.successful and 'threshold must be in [0.001, 100.0]' in res.reason
    res, _, _ = tunable_changes(SPECS, [Parameter('method', value='magic')], 2.0, 20.0)
    assert not res.successful and 'one of gietzelt2008, gravity' in res.reason
    res, _, _ = tunable_changes(SPECS, [Parameter('window_size', value=1)], 2.0, 20.0)
    assert not res.successful and res.reason == (
        'window_size must be 0 (from window_seconds) or in the range [2, 100000], got 1')


def test_tunable_changes_resolve_window_size_0_at_the_rate_given():
    res, changes, seconds = tunable_changes(SPECS, [Parameter('window_size', value=0)],
                                            2.0, 100.0)
    assert res.successful and changes == {'window_size': 200} and seconds
    res, changes, seconds = tunable_changes(
        SPECS, [Parameter('window_size', value=30), Parameter('threshold', value=0.8)],
        2.0, 100.0)
    assert changes == {'window_size': 30, 'threshold': 0.8} and not seconds
    res, changes, _ = tunable_changes(SPECS, [Parameter('unknown', value=3)], 2.0, 20.0)
    assert res.successful and changes == {}


class _Setters:
    """A pipeline's setters that record their calls; ``refuse`` names one that raises."""

    def __init__(self, refuse=None):
        self.calls = []
        self.refuse = refuse

    def __getattr__(self, setter):
        def call(value):
            if setter == self.refuse:
                raise ValueError(f'{setter} refused {value!r}')
            self.calls.append((setter, value))
        return call


def test_apply_changes_applies_all_or_nothing():
    cfg = _config()
    pipe = StreamingPipeline(cfg, CalibrationMap.nominal(4.0))
    res, new = apply_changes(pipe, cfg, {'threshold': 0.8, 'window_size': 30})
    assert res.successful and (new.threshold, new.window_size) == (0.8, 30)
    assert (pipe.config.threshold, pipe.config.window_size) == (0.8, 30)
    fake = _Setters(refuse='set_method')
    res, same = apply_changes(fake, cfg, {'threshold': 0.8, 'method': 'gravity'})
    assert not res.successful and res.reason == "set_method refused 'gravity'" and same is cfg
    assert fake.calls == [('set_threshold', 0.8), ('set_threshold', cfg.threshold)]
    res, same = apply_changes(fake, cfg, {'window_size': 1})   # PipelineConfig refuses it
    assert not res.successful and same is cfg and res.reason


# -- the prior -------------------------------------------------------------------------
def test_prior_from_params_defaults_to_the_profiles():
    prior, source = prior_from_params(defaults(), ZSTAR)
    assert prior is ZSTAR.prior and source == 'nominal'
    si = get_profile('', 'm/s^2')
    assert prior_from_params(defaults(si), si) == (si.prior, 'profile')


@pytest.mark.parametrize('given, reason', [
    ({'prior_offset': [128.0] * 3}, 'give both prior_offset and prior_sensitivity'),
    ({'prior_sensitivity': [23.0] * 3}, 'give both prior_offset and prior_sensitivity'),
    ({'prior_offset_sd': [1.0] * 3}, 'need prior_offset and prior_sensitivity'),
    ({'prior_offset': [128.0] * 3, 'prior_sensitivity': [23.0] * 3,
      'prior_offset_sd': [1.0] * 3}, 'give both prior_offset_sd and prior_sensitivity_sd'),
])
def test_prior_from_params_refuses_half_pairs(given, reason):
    with pytest.raises(ValueError, match=reason):
        prior_from_params(defaults(**given), ZSTAR)


def test_prior_from_params_carries_its_posterior_sd_in_g():
    p = defaults(prior_offset=[120.0, 130.0, 125.0], prior_sensitivity=[20.0, -25.0, 40.0],
                 prior_offset_sd=[2.0, 5.0, 4.0], prior_sensitivity_sd=[0.2, 0.5, 0.4],
                 prior_method='gravity')
    prior, source = prior_from_params(p, ZSTAR)
    assert source == 'params' and prior.method == 'gravity'
    assert prior.offset.tolist() == [120.0, 130.0, 125.0]
    np.testing.assert_allclose(prior.info['offset_sd_g'], [0.1, 0.2, 0.1])
    np.testing.assert_allclose(prior.info['gain_sd'], [0.01, 0.02, 0.01])
    assert prior.info['offset_sd_counts'] == [2.0, 5.0, 4.0]
    assert posterior_sd_values(prior)['sd_source'] == 'posterior'
    plain, _ = prior_from_params(defaults(prior_offset=[120.0] * 3,
                                          prior_sensitivity=[20.0] * 3), ZSTAR)
    assert plain.method == 'prior' and not plain.info


def test_prior_spread_given_then_from_the_posterior_sd_floored_then_none():
    p = defaults(prior_offset=[128.0] * 3, prior_sensitivity=[20.0] * 3,
                 prior_offset_sd=[2.0, 0.0, 0.001], prior_sensitivity_sd=[0.2, 0.0, 0.0])
    prior, _ = prior_from_params(p, ZSTAR)
    offset, gain = prior_spread(p, prior)
    np.testing.assert_allclose(offset, [0.1, 1e-4, 1e-4])     # 0.1 mg floor
    np.testing.assert_allclose(gain, [0.01, 1e-5, 1e-5])      # 0.001 % floor
    p.update(prior_offset_std_g=0.3, prior_gain_std=0.05)
    assert prior_spread(p, prior) == (0.3, 0.05)
    assert prior_spread(defaults(), ZSTAR.prior) == (None, None)


def test_prior_text_names_the_source_and_the_spread():
    p = defaults(prior_offset=[128.0] * 3, prior_sensitivity=[20.0] * 3,
                 prior_offset_sd=[2.0] * 3, prior_sensitivity_sd=[0.2] * 3)
    prior, source = prior_from_params(p, ZSTAR)
    cfg = _config(offset_std_g=0.1, gain_std=0.01)
    text = prior_text(prior, source, cfg)
    assert text.startswith('prior from params (prior): offset [128, 128, 128], sensitivity '
                           '[20, 20, 20]; its posterior sd from the params file: offset '
                           '[0.1, 0.1, 0.1] g, gain [0.01, 0.01, 0.01]')
    assert text.endswith('learners start with offset sd 0.1 g, gain sd 0.01')
    assert 'posterior sd' not in prior_text(ZSTAR.prior, 'nominal', cfg)


def test_factory_map_needs_six_plausible_numbers():
    factory = factory_map([126.0, 130.0, 124.0, 23.0, 22.0, 24.0], ZSTAR.prior)
    assert factory.method == 'factory' and factory.sensitivity.tolist() == [23.0, 22.0, 24.0]
    with pytest.raises(ValueError, match='expected 6 values, got 5'):
        factory_map([1.0] * 5, ZSTAR.prior)
    with pytest.raises(ImplausibleCalibration):
        factory_map([128.0] * 3 + [1e-300] * 3, ZSTAR.prior)


def test_same_map_compares_offset_and_sensitivity_only():
    a = CalibrationMap([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], method='factory')
    assert same_map(a, CalibrationMap([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], method='nominal'))
    assert not same_map(a, CalibrationMap([1.0, 2.0, 3.5], [4.0, 5.0, 6.0]))
    assert not same_map(a, CalibrationMap([1.0, 2.0, 3.0], [4.0, 5.0, 6.5]))


# -- the state file --------------------------------------------------------------------
def _learned(cfg, prior, n=400, seed=3):
    pipe = StreamingPipeline(cfg, prior)
    rng = np.random.default_rng(seed)
    for x, y, z in rng.normal([128, 128, 151], 3.0, size=(n, 3)).round():
        pipe.process_xyz(float(x), float(y), float(z))
    return pipe


def test_restored_pipeline_is_the_saved_one_under_todays_tunables():
    prior = CalibrationMap.nominal(4.0)
    cfg = _config(integer_input=True, warmup_windows=0)
    pipe = _learned(cfg, prior)
    payload = state_payload('/a', cfg, prior, 'nominal', pipe)
    assert payload['node'] == '/a' and payload['prior_source'] == 'nominal'
    assert payload['config']['window_size'] == 40 and payload['prior'] == prior.to_dict()
    same = restored_pipeline(payload, cfg, prior, prior)
    assert same.get_state() == pipe.get_state()
    today = _config(integer_input=True, threshold=0.9, window_size=12, warmup_windows=7)
    restored = restored_pipeline(payload, today, prior, prior)
    assert (restored.config.threshold, restored.config.window_size) == (0.9, 12)
    assert restored.config.warmup_windows == 7
    assert restored.stats()['samples'] == pipe.stats()['samples'] == 400


@pytest.mark.parametrize('key, value', [('statistic', 'mean'), ('integer_input', False),
                                        ('horizon_windows', 5), ('prescale', 'all')])
def test_restored_pipeline_refuses_other_structural_settings(key, value):
    assert key in STRUCTURAL
    prior = CalibrationMap.nominal(4.0)
    cfg = _config(integer_input=True)
    payload = state_payload('/a', cfg, prior, 'nominal', _learned(cfg, prior, n=50))
    now = PipelineConfig(**dict(cfg.to_dict(), **{key: value}))
    with pytest.raises(StateError, match=f'saved with {key}='):
        restored_pipeline(payload, now, prior, prior)


def test_calibrator_state_saves_counts_failures_and_restores(tmp_path):
    prior = CalibrationMap.nominal(4.0)
    cfg = _config(integer_input=True)
    pipe = _learned(cfg, prior, n=100)
    log = Log()
    state = CalibratorState('/a', str(tmp_path / 's.json'), log)
    state.lock()
    assert state.values() == {'state_file': str(tmp_path / 's.json'),
                              'last_save_unix_s': 'never', 'saves': 0, 'save_failures': 0,
                              'last_save_error': 'none'}
    assert state.restore(cfg, prior, prior) is None           # no file yet
    ok, message = state.save_logged(lambda: state_payload('/a', cfg, prior, 'nominal', pipe))
    assert ok and message == f'saved to {tmp_path / "s.json"}' and state.saves == 1
    assert isinstance(state.last_save, float)
    restored = state.restore(cfg, prior, prior)
    assert restored.calibration == pipe.calibration
    assert restored.stats() == pipe.stats() and restored.stats()['samples'] == 100
    assert ('info', f'restored calibration state from {tmp_path / "s.json"}') in log.lines
    state.store.path = tmp_path / 'dir'
    (tmp_path / 'dir').mkdir()
    ok, message = state.save_logged(lambda: state_payload('/a', cfg, prior, 'nominal', pipe))
    assert not ok and state.save_failures == 1 and state.save_error == message
    assert state.values()['last_save_error'] == message and state.saves == 1
    assert log.lines[-1][0] == 'error'
    state.store.path = tmp_path / 's.json'
    assert state.save_logged(lambda: {'node': '/a', 'pipeline': pipe.get_state()})[0]
    assert state.save_error is None and state.values()['last_save_error'] == 'none'
    state.unlock()


def test_calibrator_state_lock_cleans_up_refuses_a_second_and_warns_when_it_cannot(tmp_path):
    from accel_selfcal.state_store import StateLocked
    (tmp_path / '.s.json.4242.tmp').write_text('{')
    log = Log()
    first = CalibratorState('/a', str(tmp_path / 's.json'), log)
    first.lock()
    assert log.lines == [('info', 'removed 1 temporary file(s) of interrupted saves')]
    assert not (tmp_path / '.s.json.4242.tmp').exists()
    with pytest.raises(StateLocked):
        CalibratorState('/a', str(tmp_path / 's.json'), Log()).lock()
    first.unlock()
    CalibratorState('/a', str(tmp_path / 's.json'), Log()).lock()   # free again
    (tmp_path / 't.json.lock').mkdir()                               # no lock file possible
    log = Log()
    CalibratorState('/a', str(tmp_path / 't.json'), log).lock()
    assert log.lines == [('warning', f'cannot lock {tmp_path / "t.json"} (folder not '
                                     f'writable?): saves will fail, nothing is shared')]


def test_restored_pipeline_takes_todays_floor_and_prior_spread():
    prior = CalibrationMap.nominal(4.0)
    cfg = _config(integer_input=True, offset_std_g=0.05, gain_std=0.02)
    payload = state_payload('/a', cfg, prior, 'nominal', _learned(cfg, prior, n=100))
    today = _config(integer_input=True, min_reference_g=0.05, offset_std_g=(0.01, 0.02, 0.03),
                    gain_std=(0.001, 0.002, 0.003))
    restored = restored_pipeline(payload, today, prior, prior)
    assert restored.config.min_reference_g == 0.05
    assert tuple(restored.config.offset_std_g) == (0.01, 0.02, 0.03)
    assert tuple(restored.config.gain_std) == (0.001, 0.002, 0.003)


def test_calibrator_state_never_restores_another_nodes_file(tmp_path):
    prior = CalibrationMap.nominal(4.0)
    cfg = _config(integer_input=True)
    path = str(tmp_path / 's.json')
    CalibratorState('/a', path, Log()).save(state_payload('/a', cfg, prior, 'nominal',
                                                          _learned(cfg, prior, n=50)))
    with pytest.raises(StateError, match='holds the calibration of /a, not /b'):
        CalibratorState('/b', path, Log()).restore(cfg, prior, prior)


def test_calibrator_state_moves_an_incompatible_file_aside(tmp_path):
    prior = CalibrationMap.nominal(4.0)
    cfg = _config(integer_input=True)
    path = tmp_path / 's.json'
    CalibratorState('/a', str(path), Log()).save(state_payload('/a', cfg, prior, 'nominal',
                                                               _learned(cfg, prior, n=50)))
    log = Log()
    now = PipelineConfig(**dict(cfg.to_dict(), statistic='mean'))
    assert CalibratorState('/a', str(path), log).restore(now, prior, prior) is None
    assert not path.exists() and list(tmp_path.glob('s.json.corrupt-*'))
    assert log.lines[-1][0] == 'warning' and 'state file incompatible' in log.lines[-1][1]


# -- the node module keeps its names -----------------------------------------------------
def test_calibrator_node_reexports_what_its_importers_use():
    for name in calibrator_node.__all__:
        assert hasattr(calibrator_node, name), name
    assert calibrator_node.DROP_KINDS is ci.DROP_KINDS
    assert calibrator_node.RATE_PROBE == ci.RATE_PROBE
    assert calibrator_node.parameter_specs is parameter_specs


# -- the parameter table of docs/calibrator.md is the specs' -------------------------------
DOC = pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'calibrator.md'


def _number(text):
    text = text.strip()
    if text.startswith('10^'):
        return 10.0 ** int(text[3:])
    return float(text)


def _doc_rows():
    lines = DOC.read_text(encoding='utf-8').splitlines()
    start = lines.index('| name | type | default | constraints | description |') + 2
    rows = []
    for line in lines[start:]:
        if not line.startswith('|'):
            break
        rows.append([cell.strip() for cell in line.strip('|').split('|')])
    return rows


def test_docs_parameter_table_states_each_specs_type_default_range_and_choices():
    specs = {s.name: s for s in parameter_specs()}
    rows = _doc_rows()
    assert len(rows) >= 15
    checked = {'range': 0, 'default': 0, 'choices': 0}
    for names, kind, default, constraints, _ in rows:
        for name in re.findall(r'`(\w+)`', names):
            spec = specs[name]
            assert spec.type_name == kind, name
            assert ('**runtime**' in constraints) == (not spec.read_only), name
            rng = re.search(r'\[([-\d.^]+), ([-\d.^]+)\]', constraints)
            if rng and name != 'window_size':
                assert (spec.min_value, spec.max_value) == tuple(map(_number, rng.groups()))
                checked['range'] += 1
            listed = re.findall(r'`([\w/^]+)`', constraints.split(';')[0])
            if kind == 'string' and listed:
                assert set(listed) == set(spec.choices), name
                checked['choices'] += 1
            given = re.fullmatch(r"(?:PipelineConfig |the profile's )?\(?`?([\w.']*)`?\)?",
                                 default)
            if default == 'not given':
                assert spec.default is None, name
            elif given and ',' not in default:
                value = given.group(1)
                expect = {"''": '', 'true': True, 'false': False}.get(value, value)
                if isinstance(spec.default, (int, float)) and not isinstance(expect, bool):
                    expect = type(spec.default)(float(expect))
                assert spec.default == expect, name
                checked['default'] += 1
    assert checked['range'] >= 7 and checked['choices'] >= 4 and checked['default'] >= 12
    lo, hi = specs['window_size'].min_value, specs['window_size'].max_value
    assert (lo, hi) == (0, 100000)    # "0 or [2, 100000]": 1 is refused by tunable_changes
