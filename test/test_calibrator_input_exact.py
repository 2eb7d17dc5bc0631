"""calibrator_input by value: what moved out of the node (issue 30) and its accounting.

The input counters and ``lost_estimate`` (the issue's survivor: 199 -> 0 with every other
sample missing at 20 Hz), the range check, the on-time stamp step the node skips checking,
and the window a finished rate probe gives. No node, no rclpy: constructed stamps and
values, exact counts.
"""
import math

import pytest

from accel_selfcal.ros.calibrator_input import (Drop, DROP_KINDS, Event, EVENT_KINDS, in_range,
                                                InputCounters, probe_window, ProbeResult,
                                                RATE_PROBE, RateProbe, read_layout,
                                                StampCheck)
from accel_selfcal.ros.health import LEARN_STEPS
from accel_selfcal.ros.imu_cdr import Layout, MIN_IMU_CDR
from imu_bytes import imu_cdr

MS = 1_000_000
PERIOD = 50 * MS     # 20 Hz


def _learned(sc, t=10**12):
    """Feed 20 Hz steps until the loss counter has learned the rate; return the last stamp.

    Bounded: the counter learns from LEARN_STEPS steps, never more.
    """
    for _ in range(LEARN_STEPS):
        assert sc.check(t + PERIOD, t, 0, 0.05) is None
        t += PERIOD
    assert not sc.loss.learning
    return t


# -- counters and lost_estimate ----------------------------------------------------------
def test_lost_estimate_with_every_other_sample_missing_at_20_hz_is_199():
    """Issue 30's survivor: 200 arrivals at 20 Hz with every other sample missing are 199
    steps of 100 ms, each one sample lost: ``lost_estimate`` 199, not 0, next to the
    counts the input status shows (received 200 + the learning ones, published, drops 0)."""
    sc, n = StampCheck(20.0, gap_periods=5.0), InputCounters()
    t = _learned(sc)
    assert sc.loss.lost == 0
    for _ in range(199):
        assert not sc.on_time(t + 2 * PERIOD, t)          # 1.5 periods < 100 ms: checked
        assert sc.check(t + 2 * PERIOD, t, 0, 0.1) is None
        t += 2 * PERIOD
        n.received += 1
        n.published += 1
    out = n.as_dict(sc.loss.lost)
    assert out['lost_estimate'] == 199
    assert out['received'] == 199 and out['published'] == 199
    assert n.dropped() == 0


def test_samples_that_arrived_and_were_dropped_are_not_lost():
    """A step over samples dropped on arrival (a NaN, another frame) spans them as time
    (the value returned) but loses none of them; one more missing than arrived counts."""
    sc = StampCheck(20.0, gap_periods=5.0)
    t = _learned(sc)
    assert sc.check(t + 2 * PERIOD, t, 0, 0.1, arrived=1) is None
    assert sc.loss.lost == 0
    assert sc.loss.step(4 * PERIOD, 0.2, arrived=1) == 3 and sc.loss.lost == 2
    assert sc.loss.step(4 * PERIOD, 0.2, arrived=5) == 3 and sc.loss.lost == 2
    gap = sc.check(t + 12 * PERIOD, t, 0, 0.6, arrived=4)
    assert gap == Event('gap', '0.600 s without samples', 11) and sc.loss.lost == 9


def test_a_start_up_burst_is_not_the_rate_the_losses_count_at():
    """Sixteen steps of 1 us (a publisher's backlog) are not believed as the rate at 20
    Hz: the next 20 Hz steps lose nothing; a second agreeing measurement is believed."""
    sc = StampCheck(20.0, gap_periods=5.0)
    t = 10**12
    for _ in range(LEARN_STEPS):
        sc.check(t + 1000, t, 0, 0.0)
        t += 1000
    assert not sc.loss.learning and sc.loss.period_ns == PERIOD
    for _ in range(20):
        sc.check(t + PERIOD, t, 0, 0.05)
        t += PERIOD
    assert sc.loss.lost == 0
    # a 2 kHz stream under the 20 Hz profile: believed from its second measurement
    loss = StampCheck(20.0, 5.0).loss
    for k in range(2 * LEARN_STEPS):
        if k == LEARN_STEPS:
            assert loss.period_ns == PERIOD     # one measurement 100x off: not yet
            loss.relearn()
        loss.learn(500_000)
    assert loss.period_ns == 500_000 and loss.rate_hz == 2000.0
    # within 10x of the expected rate: believed at once
    near = StampCheck(20.0, 5.0).loss
    for _ in range(LEARN_STEPS):
        near.learn(5 * MS)
    assert near.period_ns == 5 * MS


def test_a_change_of_rate_confirmed_twice_is_followed_and_its_steps_counted_again():
    """50 Hz learned, then 20 Hz: the first 20 Hz measurement is outvoted by the memory
    (the steps counted one loss each meanwhile), the second agrees with it: the period
    follows at once and those losses are taken back; losses at 20 Hz count again after."""
    from accel_selfcal.ros.health import LossCounter
    loss = LossCounter(20.0)
    fast, slow = 20 * MS, PERIOD
    for _ in range(3):
        for _ in range(LEARN_STEPS):
            loss.learn(fast)
        loss.relearn()
    assert loss.period_ns == fast
    for k in range(2):
        for _ in range(LEARN_STEPS):
            changed = loss.learn(slow)
            loss.step(slow)                      # 2.5 periods of 20 ms: 1 "lost" (round 2)
        loss.relearn()
        if k == 0:
            assert not changed and loss.period_ns == fast and loss.lost == LEARN_STEPS
    assert changed and loss.period_ns == slow
    assert loss.lost == 0
    assert loss.step(3 * slow) == 2 and loss.lost == 2
    # a one-measurement burst in between is still outvoted
    for _ in range(LEARN_STEPS):
        loss.learn(1000)
    loss.relearn()
    assert loss.period_ns == slow


def test_input_counters_start_at_zero_with_one_key_per_kind_in_order():
    n = InputCounters()
    assert n.received == 0 and n.published == 0 and n.dropped() == 0
    out = n.as_dict(lost=0)
    assert list(out) == ['received', 'published', *DROP_KINDS, *EVENT_KINDS, 'lost_estimate']
    assert set(out.values()) == {0}


def test_input_counters_count_each_kind_and_drops_exclude_events():
    n = InputCounters()
    assert [n.count('frame_id') for _ in range(3)] == [1, 2, 3]
    assert n.count('gap') == 1 and n.count('clock_jump') == 1 and n.count('clock_reset') == 1
    assert n.count('future_stamp') == 1 and n.count('non_finite_output') == 1
    assert n.dropped() == 5                                 # 3 + 1 + 1; events drop nothing
    out = n.as_dict(lost=7)
    assert out['frame_id'] == 3 and out['gap'] == 1 and out['future_stamp'] == 1
    assert out['lost_estimate'] == 7 and out['received'] == 0
    with pytest.raises(KeyError):
        n.count('no_such_kind')


def test_input_counters_dropped_sums_every_drop_kind():
    n = InputCounters()
    for i, kind in enumerate(DROP_KINDS):
        for _ in range(i + 1):
            n.count(kind)
    assert n.dropped() == sum(range(1, len(DROP_KINDS) + 1))
    for kind in EVENT_KINDS:
        n.count(kind)
    assert n.dropped() == sum(range(1, len(DROP_KINDS) + 1))


def test_lost_estimate_of_a_gap_and_a_clock_reset():
    """A 1 s gap at 20 Hz loses 19 samples; a clock reset back loses none."""
    sc = StampCheck(20.0, 5.0)
    t = _learned(sc)
    ev = sc.check(t + 1000 * MS, t, 0, 1.0)
    assert ev.kind == 'gap' and ev.skipped == 19 and sc.loss.lost == 19
    ev = sc.check(t - 10_000 * MS, t + 1000 * MS, 0, 0.05)
    assert ev.kind == 'clock_reset' and sc.loss.lost == 19
    assert InputCounters().as_dict(sc.loss.lost)['lost_estimate'] == 19


# -- the on-time step --------------------------------------------------------------------
def test_on_time_is_a_forward_step_up_to_the_quiet_step_once_the_rate_is_learned():
    sc = StampCheck(20.0, 5.0)
    t = 10**12
    assert not sc.on_time(t + PERIOD, t)                    # learning: every step checked
    assert not sc.on_time(t, None)                          # the first stamp
    t = _learned(sc)
    assert sc.quiet_ns == 75 * MS
    assert sc.on_time(t + PERIOD, t)
    assert sc.on_time(t + 1, t)
    assert sc.on_time(t + 75 * MS, t)                       # the quiet step itself
    assert not sc.on_time(t + 75 * MS + 1, t)
    assert not sc.on_time(t, t)                             # repeated
    assert not sc.on_time(t - 1, t)                         # backwards
    assert not sc.on_time(t + PERIOD, None)
    sc.loss.relearn()
    assert sc.loss.learning and not sc.on_time(t + PERIOD, t)


def test_on_time_follows_a_quiet_step_learned_from_the_stamps():
    """At 100 Hz under a 20 Hz expectation the quiet step becomes 15 ms."""
    sc = StampCheck(20.0, 5.0)
    t = 10**12
    for _ in range(LEARN_STEPS):
        sc.check(t + 10 * MS, t, 0, 0.01)
        t += 10 * MS
    assert sc.quiet_ns == 15 * MS
    assert sc.on_time(t + 15 * MS, t) and not sc.on_time(t + 16 * MS, t)


# -- the range check ---------------------------------------------------------------------
def test_in_range_is_inclusive_on_every_axis():
    assert in_range(0.0, 255.0, 128.0, 0.0, 255.0)
    assert in_range(5.0, 5.0, 5.0, 5.0, 5.0)
    for bad in ((-0.5, 1, 1), (1, -0.5, 1), (1, 1, -0.5),
                (255.5, 1, 1), (1, 255.5, 1), (1, 1, 255.5)):
        assert not in_range(*bad, 0.0, 255.0), bad


def test_in_range_refuses_nan_and_infinities_on_every_axis():
    for bad in (math.nan, math.inf, -math.inf):
        assert not in_range(bad, 1.0, 1.0, -1e300, 1e300)
        assert not in_range(1.0, bad, 1.0, -1e300, 1e300)
        assert not in_range(1.0, 1.0, bad, -1e300, 1e300)


# -- the window a rate probe gives -------------------------------------------------------
def test_probe_window_is_window_seconds_at_the_measured_rate():
    assert probe_window(ProbeResult(50.0, False), 2.0, 40) == 100
    assert probe_window(ProbeResult(1000.0, True), 2.0, 40) == 2000
    assert probe_window(ProbeResult(20.0, False), 1.5, 40) == 30


def test_probe_window_is_none_when_the_size_stays_or_no_rate_was_found():
    assert probe_window(ProbeResult(20.0, False), 2.0, 40) is None
    assert probe_window(ProbeResult(20.2, False), 2.0, 40) is None    # rounds to 40
    assert probe_window(ProbeResult(None, False), 2.0, 40) is None


def test_probe_window_from_a_probe_of_a_100_hz_stream():
    probe = RateProbe(20.0)
    found = [probe.add(k * 10 * MS) for k in range(RATE_PROBE + 1)][-1]
    assert found == ProbeResult(100.0, False)
    assert probe_window(found, 2.0, 40) == 200


def test_rate_probe_exactly_ten_times_the_expected_rate_is_believed_at_once():
    """200 Hz under a 20 Hz expectation: the median step is a tenth of the expected one,
    exactly at RATE_PROBE_EXPECTED's bound, so the first probe gives the rate."""
    probe = RateProbe(20.0)
    assert probe.expected_ns == 50_000_000.0
    found = [probe.add(10**12 + k * 5 * MS) for k in range(RATE_PROBE + 1)]
    assert found[:-1] == [None] * RATE_PROBE and found[-1] == ProbeResult(200.0, False)
    slow = RateProbe(20.0)                       # 2 Hz: ten times slower, believed too
    assert [slow.add(k * 500 * MS) for k in range(RATE_PROBE + 1)][-1] == ProbeResult(
        2.0, False)


def test_rate_probe_of_one_nanosecond_steps_is_measured_not_empty():
    """Steps of 1 ns are steps forward: the probe measures them (too far from the expected
    rate to be believed alone, so it probes again) instead of finding no rate."""
    probe = RateProbe(20.0)
    found = [probe.add(k) for k in range(RATE_PROBE + 1)]
    assert found == [None] * (RATE_PROBE + 1)
    assert probe.medians == [1.0] and probe.stamps == [RATE_PROBE]
    again = [probe.add(RATE_PROBE + k) for k in range(1, RATE_PROBE + 1)]
    assert again[-1] == ProbeResult(1e9, False)  # agrees with the probe before it


def test_a_stamp_one_nanosecond_past_a_minute_ahead_is_from_the_future():
    """The bound is exactly FUTURE_STAMP_S = 60 s past the clock, for any clock > 0 ns."""
    now = 10**18
    sc = StampCheck(20.0, 5.0)
    assert sc.check(now + 60 * 10**9, None, now, 0.05) is None
    assert sc.check(now + 60 * 10**9 + 1, None, now, 0.05).kind == 'future_stamp'
    assert sc.check(60 * 10**9 + 2, None, 1, 0.05).kind == 'future_stamp'  # a clock of 1 ns
    assert sc.check(60 * 10**9 + 1, None, 1, 0.05) is None


def test_a_one_nanosecond_step_forward_is_kept_and_far_future_says_how_far():
    sc = StampCheck(20.0, 5.0)
    t = 10**12
    assert sc.check(t + 1, t, 0, 0.05) is None                # forward, however short
    now = 10**18
    far = sc.check(now + 999_500_000_000, None, now, 0.05)    # 999.5 s -> '1e+03'
    assert far.detail == f'stamp {now + 999_500_000_000} ns is 1e+03 s ahead of the clock'


def test_the_loss_counter_learns_only_while_learning():
    """Once the rate is learned, checked steps count losses and teach the counter nothing:
    16 steps of 100 ms after a learned 20 Hz are 16 samples lost, the quiet step stays."""
    sc = StampCheck(20.0, 5.0)
    t = _learned(sc)
    for _ in range(40):
        sc.check(t + 2 * PERIOD, t, 0, 0.1)
        t += 2 * PERIOD
    assert sc.loss.lost == 40 and sc.quiet_ns == 75 * MS and not sc.loss.learning


# -- the details a drop or an event is logged with, to the last digit shown ---------------
def test_event_details_give_the_step_in_seconds_to_the_millisecond():
    step = 2_062_500_001                                       # 2.0625000010 s: '2.063'
    sc = StampCheck(20.0, 5.0)
    t = _learned(sc)
    assert sc.check(t + step, t, 0, 3.0) == Event('gap', '2.063 s without samples', 40)
    t += step
    assert sc.check(t - step, t, 0, 0.05) == Event(
        'clock_reset', 'stamps jumped back by 2.063 s', 0)
    hours = 7_200_000_500_001                                  # 7200.0005 s: '7200.001'
    jump = sc.check(t + hours, t, 0, wall_dt_s=0.05)   # beyond MAX_LATENCY_S: a jump
    assert jump.kind == 'clock_jump'
    assert jump.detail == 'stamps jumped ahead by 7200.001 s'


def test_gap_bound_in_nanoseconds_at_a_slow_expected_rate():
    assert StampCheck(0.01, 5.0).gap_ns == 500_000_000_000
    assert StampCheck(20.0, 5.0).gap_ns == 250_000_000
    assert StampCheck(3.0, 1.5).gap_ns == 500_000_000


def test_read_layout_of_a_message_just_long_enough_for_the_size_check():
    n = MIN_IMU_CDR
    data = imu_cdr(0, '', (1, 2, 3))[:n]
    assert read_layout(data) == Drop('malformed', f'{n} bytes, frame_id length 1')


def test_read_layout_takes_an_empty_frame_id():
    data = imu_cdr(0, '', (1, 2, 3))
    lay = read_layout(data)
    assert isinstance(lay, Layout) and lay.frame_id == '' and lay.n == len(data)


def test_a_frame_id_that_is_not_utf8_is_shown_with_replacement_characters():
    data = bytearray(imu_cdr(0, 'ab', (1, 2, 3)))
    data[16:18] = b'\xff\xfe'
    drop = read_layout(bytes(data), b'ab\x00', 'ab')
    assert drop == Drop('frame_id', "'\ufffd\ufffd', expected 'ab'")
