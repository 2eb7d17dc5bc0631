"""driver_logic.py by value: the ZSTAR driver's decisions on constructed inputs, no node,
no port (issue 30). Parameter checks, backoff, poll timeout, stamps, one window's answer
accounting (every verdict of docs/zstar.md's pairing rule), the rule's held state, and
the diagnostics' rate, jitter, level and values, each by exact value and unit."""
import pytest

from accel_selfcal.ros import diagnostics as diag
from accel_selfcal.ros import driver_logic as logic
from accel_selfcal.ros.driver_logic import (account_answer, clamp_stamp, connection_values,
                                            counter_delta, DriverSettings,
                                            interval_jitter_ms, LineSync, link_level,
                                            next_backoff, poll_period_ns, poll_timeout,
                                            rate_refusal, sample_rate)
from accel_selfcal.ros.health import FrozenRule
from accel_selfcal.zstar import protocol as proto
from accel_selfcal.zstar.protocol import encode_sample, encode_sample_buttons, FrameParser

PARAMS = {'port': '/dev/ttyACM0', 'baud': 115200, 'rate_hz': 20.0, 'g_range': 4.0,
          'frame_id': 'accel_link', 'read_timeout_s': 0.03, 'reconnect_backoff_s': 0.1,
          'poll_command': 'V', 'answer_horizon_s': 0.3, 'frozen_warn_s': 600.0}
COUNTERS = ('polls', 'published', 'timeouts', 'unpaired', 'late_frames', 'polls_skipped',
            'stamps_clamped', 'connect_attempts', 'connects', 'disconnects', 'flushed_bytes',
            'resyncs', 'cut_answers', 'ambiguous', 'stray_bytes', 'polls_held', 'frozen_runs')


def _params(**changes):
    return {**PARAMS, **changes}


#: Counters of a node that has run a while: every count adds to what is there.
BASE = 10


def _counters(base=BASE):
    return dict.fromkeys(COUNTERS, base)


def _changed(counters):
    return {k: v - BASE for k, v in counters.items() if v != BASE}


# -- parameters ------------------------------------------------------------------------------
def test_settings_are_the_parameters_checked_and_converted():
    s = DriverSettings.from_parameters(_params(baud=9600.0, rate_hz=50, g_range=6,
                                               read_timeout_s=1, reconnect_backoff_s=1,
                                               answer_horizon_s=2, frozen_warn_s=5,
                                               frame_id=7, port='loop://'))
    assert s == DriverSettings(port='loop://', baud=9600, g_range=6.0, g_code=3,
                               frame_id='7', poll_cmd=b'V', rate_hz=50.0, read_timeout_s=1.0,
                               backoff_s=1.0, horizon_s=2.0, frozen_warn_s=5.0)
    assert [type(v) for v in (s.baud, s.g_range, s.rate_hz, s.read_timeout_s, s.backoff_s,
                              s.horizon_s, s.frozen_warn_s)] == [int] + [float] * 6
    assert s.frame_kind == proto.FRAME_SAMPLE
    v = DriverSettings.from_parameters(_params(poll_command='v', g_range=1.5))
    assert (v.poll_cmd, v.g_code, v.frame_kind) == (b'v', 0, proto.FRAME_SAMPLE_BUTTONS)
    assert [DriverSettings.from_parameters(_params(g_range=g)).g_code
            for g in (1.5, 2.0, 4.0, 6.0)] == [0, 1, 2, 3]


@pytest.mark.parametrize('changes,message', [
    (dict(port=''), 'parameter port must not be empty'),
    (dict(poll_command='X'), "parameter poll_command must be 'V' or 'v', not 'X'"),
    (dict(poll_command='VV'), "parameter poll_command must be 'V' or 'v', not 'VV'"),
    (dict(g_range=3.0), 'g_range must be one of 1.5, 2, 4, 6, not 3.0'),
])
def test_structural_parameters_are_refused_by_their_whole_message(changes, message):
    with pytest.raises(ValueError) as exc:
        DriverSettings.from_parameters(_params(**changes))
    assert str(exc.value) == message


def test_runtime_rate_must_stay_positive():
    assert rate_refusal([('rate_hz', 0.0)]) == 'rate_hz must be > 0'
    assert rate_refusal([('frozen_warn_s', 5.0), ('rate_hz', -1.0)]) == 'rate_hz must be > 0'
    assert rate_refusal([('rate_hz', 1e-9), ('read_timeout_s', 0.0)]) is None
    assert rate_refusal([('frozen_warn_s', 0.0)]) is None
    assert rate_refusal([]) is None


def test_poll_period_is_integer_nanoseconds_rounded():
    assert poll_period_ns(20.0) == 50_000_000
    assert poll_period_ns(3.0) == 333_333_333
    assert poll_period_ns(0.75e9) == 1                      # 1.33 ns rounds down
    assert poll_period_ns(0.6e9) == 2                       # 1.67 ns rounds up
    assert type(poll_period_ns(7.0)) is int


# -- backoff, timeout, stamps ------------------------------------------------------------------
def test_backoff_doubles_up_to_one_second():
    assert logic.MAX_BACKOFF_S == 1.0
    delays, b = [], 0.1
    for _ in range(6):
        b = next_backoff(b)
        delays.append(b)
    assert delays == pytest.approx([0.2, 0.4, 0.8, 1.0, 1.0, 1.0], abs=0)
    assert next_backoff(0.5) == 1.0 and next_backoff(0.3, limit=0.5) == 0.5
    assert next_backoff(0.01) == 0.02


def test_poll_timeout_is_capped_at_0_9_of_the_period_except_under_sim_time():
    assert poll_timeout(0.03, 20.0, sim=False) == 0.03          # 0.045 s cap not reached
    assert poll_timeout(0.03, 100.0, sim=False) == pytest.approx(0.009, rel=1e-15)
    assert poll_timeout(0.5, 2.0, sim=False) == 0.45
    assert poll_timeout(0.045, 20.0, sim=False) == 0.045
    assert poll_timeout(0.5, 100.0, sim=True) == 0.5
    assert logic.POLL_PERIOD_SHARE == 0.9


def test_stamps_strictly_increase_and_a_clamp_is_reported():
    assert clamp_stamp(100, 99) == (100, False)
    assert clamp_stamp(100, 100) == (101, True)
    assert clamp_stamp(50, 100) == (101, True)
    assert clamp_stamp(0, -1) == (0, False)


# -- one window's accounting -----------------------------------------------------------------
def test_a_clean_answer_is_published_and_counts_nothing():
    parser, c = FrameParser(), _counters()
    frame = encode_sample(1, 2, 3)
    sample, verdict = account_answer(bytearray(frame), parser, c, framed=6)
    assert (sample, verdict) == (proto.Sample(1, 2, 3), logic.EMIT)
    assert _changed(c) == {}
    assert parser.stats() == {'frames_ok': 0, 'resyncs': 0, 'bytes_discarded': 0}


def test_garbage_and_a_late_frame_before_the_answer_count_one_resync():
    parser, c = FrameParser(), _counters()
    window = bytearray(b'\x00\x01' + encode_sample(4, 5, 6) + encode_sample(1, 2, 3))
    sample, verdict = account_answer(window, parser, c, framed=len(window))
    assert (sample, verdict) == (proto.Sample(1, 2, 3), logic.EMIT)
    assert _changed(c) == {'resyncs': 1, 'late_frames': 1}
    assert parser.stats()['bytes_discarded'] == 2 and parser.pending == 0
    parser, c = FrameParser(), _counters()
    window = bytearray(b'\x01x\x05' + encode_sample(1, 2, 3))      # a partial frame before
    assert account_answer(window, parser, c, framed=9) == (proto.Sample(1, 2, 3), logic.EMIT)
    assert _changed(c) == {'resyncs': 1} and parser.pending == 0
    assert parser.stats()['bytes_discarded'] == 3


def test_buttons_frames_are_answers_of_v_polls():
    parser, c = FrameParser(proto.FRAME_SAMPLE_BUTTONS), _counters()
    window = bytearray(encode_sample_buttons(7, 8, 9, 2))
    assert account_answer(window, parser, c, framed=8) == (proto.Sample(7, 8, 9, 2),
                                                           logic.EMIT)
    window = bytearray(b'\x00' + encode_sample_buttons(7, 8, 9, 1))
    assert account_answer(window, parser, c, framed=9)[0] == proto.Sample(7, 8, 9, 1)
    assert _changed(c) == {'resyncs': 1}


def test_bytes_behind_the_frame_make_it_unpaired():
    for behind in (b'\x00', b'x', encode_sample(9, 9, 9), encode_sample(9, 9, 9)[:5]):
        parser, c = FrameParser(), _counters()
        window = bytearray(encode_sample(1, 2, 3) + behind)
        sample, verdict = account_answer(window, parser, c, framed=6)
        assert (sample, verdict) == (None, logic.UNPROVABLE), behind
        whole = 2 if len(behind) == 6 else 1
        assert _changed(c) == {'unpaired': 1, 'late_frames': whole}, behind
        assert parser.pending == 0
    # a frame that ended the window when it was read, with nothing after: the answer
    parser, c = FrameParser(), _counters()
    window = bytearray(encode_sample(1, 2, 3))
    assert account_answer(window, parser, c, framed=6)[1] == logic.EMIT


def test_an_ambiguous_answer_is_accounted_never_published():
    cut = encode_sample(9, 2, 3)[:1] + encode_sample(9, 2, 3)[2:]   # the 9 was lost
    parser, c = FrameParser(), _counters()
    window = bytearray(b'\x00x' + cut)
    sample, verdict = account_answer(window, parser, c, framed=len(window))
    assert (sample, verdict) == (None, logic.ACCOUNTED)
    assert _changed(c) == {'unpaired': 1, 'ambiguous': 1, 'resyncs': 1, 'late_frames': 1}
    assert parser.pending == 0


def test_a_cut_answer_is_a_timeout_that_keeps_the_line_in_sync():
    frame = encode_sample(9, 2, 3)
    for cut in (frame[:1] + frame[2:], frame[:3] + frame[4:], frame[:5]):
        parser, c = FrameParser(), _counters()
        sample, verdict = account_answer(bytearray(cut), parser, c)
        assert (sample, verdict) == (None, logic.ACCOUNTED), cut
        assert _changed(c) == {'timeouts': 1, 'cut_answers': 1, 'resyncs': 1}, cut
        assert parser.pending == 0 and parser.stats()['bytes_discarded'] == 5


def test_nothing_or_no_answer_is_a_silent_timeout():
    for window in (b'', b'\x00\x01\x02', b'x', b'xxxxxxx\x00'):
        parser, c = FrameParser(), _counters()
        sample, verdict = account_answer(bytearray(window), parser, c)
        assert (sample, verdict) == (None, logic.SILENT), window
        assert _changed(c) == {'timeouts': 1}, window
        assert parser.pending == 0
    # a late whole frame inside an otherwise answerless window: counted as late
    parser, c = FrameParser(), _counters()
    window = bytearray(encode_sample(1, 2, 3) + b'\x00')
    assert account_answer(window, parser, c) == (None, logic.SILENT)
    assert _changed(c) == {'timeouts': 1, 'late_frames': 1}


# -- the pairing rule's held state --------------------------------------------------------------
def test_losing_sync_counts_one_resync_per_event():
    c = _counters()
    line = LineSync(c, FrameParser())
    assert line.in_sync and (line.doubt_since, line.owed) == (None, False)
    line.lose(10.0, owed=True)
    assert (line.doubt_since, line.owed, _changed(c)) == (10.0, True, {'resyncs': 1})
    assert not line.in_sync
    line.lose(11.0, owed=False)                 # the same event goes on: no second resync
    assert (line.doubt_since, line.owed, _changed(c)) == (11.0, False, {'resyncs': 1})
    line.reset()
    assert line.in_sync and line.owed is False


def test_quiet_for_the_horizon_puts_the_line_back_in_sync():
    c = _counters()
    parser = FrameParser()
    line = LineSync(c, parser)
    assert line.quiet_left(5.0, 0.3) == 0.0 and line.in_sync
    line.lose(10.0, owed=True)
    parser.feed(b'x\x01')                        # a partial frame is buffered
    assert line.quiet_left(10.1, 0.3) == pytest.approx(0.2, abs=1e-12)
    assert not line.in_sync and parser.pending == 2 and line.owed
    assert line.quiet_left(10.3, 0.3) == 0.0
    assert line.in_sync and line.owed is False and parser.pending == 0
    line.lose(20.0, owed=True)
    assert line.quiet_left(20.5, 0.3) == 0.0 and line.in_sync


def test_stray_bytes_in_sync_put_the_line_out_of_sync_owing_nothing():
    c = _counters()
    parser = FrameParser()
    line = LineSync(c, parser)
    line.take_stray(b'', 1.0)
    assert line.in_sync and _changed(c) == {}
    line.take_stray(bytearray(encode_sample(1, 2, 3) + b'\x00'), 2.0)
    assert _changed(c) == {'stray_bytes': 7, 'late_frames': 1, 'resyncs': 1}
    assert (line.doubt_since, line.owed) == (2.0, False)
    line.take_stray(encode_sample(1, 2, 3), 3.0)   # nothing owed: the doubt only moves on
    assert (line.doubt_since, line.owed) == (3.0, False)
    assert _changed(c) == {'stray_bytes': 13, 'late_frames': 2, 'resyncs': 1}


def test_the_owed_late_answer_arriving_whole_ends_the_doubt():
    c = _counters()
    parser = FrameParser()
    line = LineSync(c, parser)
    line.lose(1.0, owed=True)
    frame = encode_sample(1, 2, 3)
    line.take_stray(frame[:4], 1.1)               # not whole yet
    assert (line.doubt_since, line.owed) == (1.1, True)
    line.take_stray(frame[4:], 1.2)
    assert line.in_sync and line.owed is False and parser.pending == 0
    assert _changed(c) == {'resyncs': 1, 'stray_bytes': 6, 'late_frames': 1}
    # a whole frame with a partial one behind it: something else may still come
    line.lose(2.0, owed=True)
    line.take_stray(frame + b'x', 2.5)
    assert (line.doubt_since, line.owed) == (2.5, True) and parser.pending == 1
    # a whole frame when nothing is owed does not end the doubt either
    line.reset()
    line.lose(3.0, owed=False)
    parser.reset()
    line.take_stray(frame, 3.5)
    assert (line.doubt_since, line.owed) == (3.5, False)


# -- diagnostics' numbers ---------------------------------------------------------------------
def test_sample_rate_over_the_period_or_from_the_stamps():
    stamps = [1_798_000_000_000_000_000 + k * 50_000_000 for k in range(20)]
    assert sample_rate(stamps, 1.0) == 20.0
    assert sample_rate(stamps, 0.5) == 40.0
    assert sample_rate(stamps[:10], 4.999) == 10 / 4.999
    # the period is unusable (0, negative, 5 s or more: a clock jump): from the stamps
    for elapsed in (0.0, -1.0, 5.0, 100.0):
        assert sample_rate(stamps, elapsed) == pytest.approx(20.0, rel=1e-12)
    assert sample_rate([0, 2_000_000_000], 0.0) == 0.5
    assert sample_rate([3_000_000_000, 5_000_000_000, 7_000_000_000], 0.0) == 0.5
    assert sample_rate([7, 7], 0.0) == 0.0
    assert sample_rate([7], 0.0) == 0.0 and sample_rate([], 10.0) == 0.0
    assert sample_rate([], 1.0) == 0.0


def test_interval_jitter_in_milliseconds():
    assert interval_jitter_ms([0, 50_000_000, 100_000_000], 20.0) == (0.0, 0.0)
    mean, worst = interval_jitter_ms([0, 60_000_000, 100_000_000, 150_000_000], 20.0)
    assert mean == pytest.approx(20.0 / 3, abs=1e-9)
    assert worst == pytest.approx(10.0, abs=1e-9)
    assert interval_jitter_ms([0, 12_000_000], 100.0) == pytest.approx((2.0, 2.0), abs=1e-9)
    assert interval_jitter_ms([5], 20.0) == (0.0, 0.0)
    assert interval_jitter_ms([], 20.0) == (0.0, 0.0)


def test_counter_delta_counts_from_the_mark_or_zero():
    assert counter_delta({'a': 5, 'b': 3}, {'a': 2}) == {'a': 3, 'b': 3}
    assert counter_delta({'a': 5}, {'a': 5, 'c': 1}) == {'a': 0}


def _delta(**values):
    out = dict.fromkeys(('polls', 'published', 'timeouts', 'unpaired', 'resyncs'), 0)
    out.update(values)
    return out


def test_link_level_by_exact_message():
    quiet = FrozenRule(600.0, 20.0)
    assert link_level(_delta(polls=20, published=20), '', quiet) == (diag.OK, 'connected')
    assert link_level(_delta(), '', quiet) == (diag.OK, 'connected')
    assert link_level(_delta(polls=20, published=0, timeouts=20), '', quiet) == (
        diag.ERROR, "no usable answer to 20 polls ({'timeouts': 20})")
    assert link_level(_delta(polls=3), 'x', quiet) == (diag.ERROR,
                                                       'no usable answer to 3 polls ({})')
    assert link_level(_delta(polls=20, published=18, timeouts=1, unpaired=1, resyncs=2), '',
                      quiet) == (diag.WARN, "faulty answers in the last second: "
                                 "{'timeouts': 1, 'unpaired': 1, 'resyncs': 2}, 18 of 20 "
                                 "polls published")
    assert link_level(_delta(polls=20, published=20), 'no valid factory calibration (K)',
                      quiet) == (diag.WARN, 'no valid factory calibration (K)')
    frozen = FrozenRule(2.0, 20.0)
    frozen.identical = 40
    assert link_level(_delta(polls=20, published=19, resyncs=1), 'g-range not confirmed',
                      frozen) == (diag.WARN, "g-range not confirmed; faulty answers in the "
                                  "last second: {'resyncs': 1}, 19 of 20 polls published; "
                                  "samples frozen: 41 identical in a row (over frozen_warn_s "
                                  "2 s: a stuck stick?)")
    frozen.identical = 39
    assert link_level(_delta(polls=20, published=20), '', frozen) == (diag.OK, 'connected')
    # bytes outside the answers (noise on the line) WARN, even while no poll goes out
    assert link_level(_delta(stray_bytes=100, polls_held=1), '', quiet) == (
        diag.WARN, '100 bytes outside any answer in the last second (1 polls held until '
                   'the line is quiet)')
    assert link_level(_delta(polls=20, published=20, stray_bytes=0), '', quiet) == (
        diag.OK, 'connected')
    assert link_level(_delta(polls=20, published=20, stray_bytes=3), '', quiet) == (
        diag.WARN, '3 bytes outside any answer in the last second (0 polls held until the '
                   'line is quiet)')


def test_connection_values_by_name_and_value():
    settings = DriverSettings.from_parameters(_params(port='loop://', g_range=2.0))
    c = _counters(0)
    c.update(published=10, late_frames=2, resyncs=3, flushed_bytes=5, timeouts=1)
    frozen = FrozenRule(7.0, 20.0)
    frozen.identical = 4
    factory = proto.FactoryCalibration((128, 129, 130), (190, 191, 192))
    got = connection_values(True, settings, 'ZSTAR v1', 1, factory,
                            {'frames_ok': 99, 'resyncs': 98, 'bytes_discarded': 7}, c, frozen)
    want = {'state': 'connected', 'port': 'loop://', 'device_info': 'ZSTAR v1',
            'g_range_requested': 2.0, 'g_range_device': 2.0,
            'factory_calibration': [128.0, 129.0, 130.0, 62.0, 62.0, 62.0],
            'frames_ok': 12, 'resyncs': 3, 'bytes_discarded': 12,
            **{k: v for k, v in c.items() if k != 'flushed_bytes'},
            'identical_samples_in_a_row': 4, 'frozen_warn_s': 7.0}
    assert got == want and 'flushed_bytes' not in got
    assert list(got)[:9] == ['state', 'port', 'device_info', 'g_range_requested',
                             'g_range_device', 'factory_calibration', 'frames_ok', 'resyncs',
                             'bytes_discarded']
    off = connection_values(False, settings, '', None, None,
                            {'frames_ok': 0, 'resyncs': 0, 'bytes_discarded': 0},
                            _counters(0), FrozenRule())
    assert (off['state'], off['g_range_device'], off['factory_calibration']) == (
        'disconnected', 'unknown', 'none')
    assert off['frozen_warn_s'] == 600.0
    assert connection_values(True, settings, '', 0, None, {'frames_ok': 0, 'resyncs': 0,
                                                           'bytes_discarded': 0},
                             _counters(0), frozen)['g_range_device'] == 1.5


def test_a_cut_answer_of_a_buttons_poll_is_a_cut_answer():
    frame = encode_sample_buttons(9, 2, 3, 1)
    for lost in range(1, 8, 2):                 # each data byte (and the buttons) lost once
        cut = frame[:lost] + frame[lost + 1:]
        parser, c = FrameParser(proto.FRAME_SAMPLE_BUTTONS), _counters()
        assert account_answer(bytearray(cut), parser, c) == (None, logic.ACCOUNTED), lost
        assert _changed(c) == {'timeouts': 1, 'cut_answers': 1, 'resyncs': 1}, lost
