"""The calibrator's input checks: message structure, frame_id, values, stamps, the rate probe.

Plain values in, a verdict out (no Node, no clock of its own): each check returns a
:class:`Drop` (the sample is dropped and counted under its kind), an :class:`Event`
(counted, the window in progress reset, the sample kept) or None (nothing to say). The
calibrator node counts and logs them; docs/faults.md says what each kind means.
"""
import collections
import math

import numpy as np

from accel_selfcal.core.units import window_samples
from accel_selfcal.ros.health import LossCounter, within
from accel_selfcal.ros.imu_cdr import cdr_of, frame_block_end, Layout, MIN_IMU_CDR

#: What a dropped or suspicious input sample is counted as (diagnostics keys).
DROP_KINDS = ('non_finite', 'out_of_range', 'frame_id', 'repeated_stamp', 'backwards_stamp',
              'malformed', 'pipeline_error', 'non_finite_output', 'future_stamp')
#: Events that are counted but do not drop the sample.
EVENT_KINDS = ('gap', 'clock_reset', 'clock_jump')
#: A stamp further ahead of this node's clock is from the far future: dropped, never
#: published (clocks of two hosts may differ; by a minute they are not synchronised).
FUTURE_STAMP_S = 60.0

#: Accepted stamp steps whose median gives the input rate (window_seconds -> samples).
RATE_PROBE = 8
#: A probe is believed when its median step and its mean step (span / steps) agree within
#: this ratio: a regular stream at any rate passes at once; a probe that holds a stall and
#: the catch-up burst after it (stamps taken on arrival), or a gap, does not.
RATE_PROBE_AGREEMENT = 1.25
#: ... and when it lies within this factor of expected_rate_hz, or agrees (as above) with
#: the probe before it: a probe made only of a burst (a publisher catching up) is regular
#: but far from the expected rate, and a wrong expected_rate_hz costs one probe more.
RATE_PROBE_EXPECTED = 10.0
#: Probes taken before the median of their medians is used anyway (with a warning).
RATE_PROBE_MAX = 5

#: A sample dropped: its kind (one of DROP_KINDS) and what was wrong, for the log.
Drop = collections.namedtuple('Drop', 'kind detail')
#: A counted event (one of EVENT_KINDS): the sample is kept, the window in progress reset;
#: ``skipped`` samples were lost in it (what the learners count as time).
Event = collections.namedtuple('Event', 'kind detail skipped')
#: A finished rate probe: the rate in Hz (None: no stamp moved forward) and whether the
#: probes stayed irregular, so the rate is the median of their medians.
ProbeResult = collections.namedtuple('ProbeResult', 'rate_hz irregular')


def in_range(x, y, z, lo, hi):
    """Return whether all three values lie in ``[lo, hi]`` (False for NaN: no comparison holds)."""
    return lo <= x <= hi and lo <= y <= hi and lo <= z <= hi


def value_drop(x, y, z, lo, hi):
    """Return the :class:`Drop` of a sample outside ``[lo, hi]`` or not finite."""
    if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
        return Drop('out_of_range', f'({x}, {y}, {z}) outside [{lo}, {hi}]')
    return Drop('non_finite', f'({x}, {y}, {z})')


def read_layout(data, frame_cdr=None, frame=None):
    """Check a serialized Imu's structure and frame_id; return its Layout, or a Drop.

    ``frame_cdr`` is the expected frame_id's bytes with their NUL (None: any frame, the
    first is adopted by the caller), ``frame`` the same as text for the message. A
    message with a wrong frame_id is a ``frame_id`` drop whatever its values.
    """
    n = len(data)
    if n < MIN_IMU_CDR:
        return Drop('malformed', f'{n} bytes is too short for an Imu')
    cdr = cdr_of(data)
    flen, end = frame_block_end(data, cdr)
    if end != n or flen == 0:
        return Drop('malformed', f'{n} bytes, frame_id length {flen}')
    got = data[16:16 + flen]
    if frame_cdr is not None and got != frame_cdr:
        return Drop('frame_id', f'{got[:-1].decode("utf-8", "replace")!r}, expected {frame!r}')
    return Layout(data, cdr, flen)


class StampCheck:
    """Stamp steps beyond an on-time one: drops, gaps, clock resets and jumps, losses.

    A step in ``(0, quiet_ns]`` is on time (the caller need not ask); any other goes to
    :meth:`check`. The :class:`~accel_selfcal.ros.health.LossCounter` ``loss`` measures
    the rate from the steps it sees while it learns, and counts the samples each longer
    step lost.

    >>> sc = StampCheck(20.0, gap_periods=5.0)
    >>> sc.check(1_000_000_000, 1_000_000_000, now_ns=0, wall_dt_s=0.05).kind
    'repeated_stamp'
    >>> sc.check(2_000_000_000, 1_000_000_000, now_ns=0, wall_dt_s=1.0)
    Event(kind='gap', detail='1.000 s without samples', skipped=19)
    """

    def __init__(self, expected_hz, gap_periods):
        self.loss = LossCounter(expected_hz)
        #: A forward step longer than this is a gap (the window in progress is reset).
        self.gap_ns = int(gap_periods * 1e9 / expected_hz)
        #: A stamp step in (0, quiet_ns] is on time: no loss, no gap, nothing to check.
        self.quiet_ns = min(self.loss.quiet_ns, self.gap_ns)

    def on_time(self, t, last):
        """Return whether stamp ``t`` after ``last`` needs no :meth:`check` (a quiet step).

        Never while the loss counter learns the rate (it must see every step) and never
        for the first stamp (``last`` None).
        """
        return (last is not None and 0 < t - last <= self.quiet_ns
                and not self.loss.learning)

    def check(self, t, last, now_ns, wall_dt_s, arrived=0):
        """Return the Drop or Event of stamp ``t`` after ``last`` (None: the first), or None.

        ``now_ns``: this node's clock (0 or less: unknown, no future check);
        ``wall_dt_s``: wall time since the previous sample arrived (tells a clock jump
        from samples lost); ``arrived``: samples dropped since ``last`` (not lost).
        """
        if now_ns > 0 and t > now_ns + FUTURE_STAMP_S * 1e9:
            return Drop('future_stamp', f'stamp {t} ns is {(t - now_ns) / 1e9:.3g} s ahead '
                                        f'of the clock')
        if last is None:
            return None
        dt = t - last
        if self.loss.learning and self.loss.learn(dt):
            self.quiet_ns = min(self.loss.quiet_ns, self.gap_ns)
        if dt <= 0:
            if dt == 0:
                return Drop('repeated_stamp', f'stamp {t} ns seen before')
            if -dt <= self.gap_ns:
                return Drop('backwards_stamp', f'stamp {t} ns, {-dt} ns back')
            return Event('clock_reset', f'stamps jumped back by {-dt / 1e9:.3f} s', 0)
        jumps = self.loss.jumps
        # the samples a gap lost count as time for the learners (issue 30): their random
        # walk grows by the gap's duration (a clock jump: by the wall time)
        skipped = self.loss.step(dt, wall_dt_s, arrived)
        if self.loss.jumps > jumps:
            return Event('clock_jump', f'stamps jumped ahead by {dt / 1e9:.3f} s', skipped)
        if dt > self.gap_ns:
            return Event('gap', f'{dt / 1e9:.3f} s without samples', skipped)
        return None


class RateProbe:
    """The input rate measured from the stamps, to size a window given in seconds.

    After :data:`RATE_PROBE` steps the probe's median step is the rate, when it is
    believed: its median and mean step agree (no stall and catch-up burst when stamps
    are taken on arrival, no gap), and it lies near ``expected_hz`` or agrees with the
    probe before it (a probe made only of a burst is regular but far from the expected
    rate). Otherwise the rate is measured again from the next stamp, up to
    :data:`RATE_PROBE_MAX` probes, then taken from the median of their medians.

    >>> probe = RateProbe(20.0)
    >>> [probe.add(k * 10_000_000) for k in range(RATE_PROBE + 1)][-2:]
    [None, ProbeResult(rate_hz=100.0, irregular=False)]
    """

    def __init__(self, expected_hz):
        self.expected_ns = 1e9 / expected_hz
        #: The stamps (ns) of the probe in progress.
        self.stamps = []
        #: The median step (ns) of each probe so far.
        self.medians = []

    def add(self, t):
        """Take stamp ``t``; return None while probing, else the :class:`ProbeResult`."""
        probe = self.stamps
        probe.append(t)
        if len(probe) <= RATE_PROBE:
            return None
        steps = np.diff(np.asarray(probe, dtype=np.int64))
        steps = steps[steps > 0]
        if steps.size == 0:
            return ProbeResult(None, False)
        median = float(np.median(steps))
        mean = float(steps.mean())
        previous = self.medians[-1] if self.medians else None
        self.medians.append(median)
        believed = (within(median, mean, RATE_PROBE_AGREEMENT)
                    and (within(median, self.expected_ns, RATE_PROBE_EXPECTED)
                         or (previous is not None
                             and within(median, previous, RATE_PROBE_AGREEMENT))))
        if believed:
            return ProbeResult(1e9 / median, False)
        if len(self.medians) < RATE_PROBE_MAX:
            # a stall and its catch-up burst, or a gap: measure again from this stamp
            self.stamps = [t]
            return None
        return ProbeResult(1e9 / float(np.median(self.medians)), True)


class InputCounters:
    """The input's counts: received, published, one per drop and event kind.

    What the ``input`` status reports (with the losses a
    :class:`~accel_selfcal.ros.health.LossCounter` estimated from the stamps).

    >>> n = InputCounters()
    >>> n.received = 3
    >>> n.count('gap'), n.count('frame_id'), n.count('frame_id'), n.dropped()
    (1, 1, 2, 2)
    >>> d = n.as_dict(lost=5)
    >>> d['received'], d['published'], d['frame_id'], d['gap'], d['lost_estimate']
    (3, 0, 2, 1, 5)
    """

    def __init__(self):
        self.received = 0
        self.published = 0
        #: One count per DROP_KINDS and EVENT_KINDS entry.
        self.counts = dict.fromkeys(DROP_KINDS + EVENT_KINDS, 0)

    def count(self, kind):
        """Count one ``kind`` (a drop or an event); return its count so far."""
        self.counts[kind] += 1
        return self.counts[kind]

    def dropped(self):
        """Return the samples dropped so far (every DROP_KINDS count; events drop none)."""
        return sum(self.counts[k] for k in DROP_KINDS)

    def as_dict(self, lost):
        """Return the counters as the ``input`` status shows them; ``lost``: lost_estimate."""
        out = {'received': self.received, 'published': self.published}
        out.update(self.counts)
        out['lost_estimate'] = lost
        return out


def probe_window(found, window_seconds, window_size):
    """Return the window size a finished rate probe gives, or None (the window stays).

    ``found`` is :meth:`RateProbe.add`'s ProbeResult; ``window_size`` the one in force.
    None when the probe found no rate or its rate gives the same size.

    >>> probe_window(ProbeResult(50.0, False), 2.0, 40)
    100
    >>> probe_window(ProbeResult(20.0, False), 2.0, 40) is None
    True
    """
    if found.rate_hz is None:
        return None
    window = window_samples(window_seconds, found.rate_hz)
    return None if window == window_size else window
