"""Fault accounting shared by the nodes (no rclpy): per-kind log throttle, input loss.

See docs/faults.md for what each counter means and which test proves it.
"""
import collections
import time


class KindThrottle:
    """A log throttle per kind: a second kind within the period is still logged.

    rclpy's ``throttle_duration_sec`` is keyed by the call site, so one ``_drop`` helper
    throttles every drop kind together; this keeps one clock per kind.

    >>> t = KindThrottle(5.0, clock=iter([0.0, 1.0, 2.0, 6.0]).__next__)
    >>> [t.ready('a'), t.ready('b'), t.ready('a'), t.ready('a')]
    [True, True, False, True]
    """

    def __init__(self, period_s=5.0, clock=time.monotonic):
        self.period_s = float(period_s)
        self._clock = clock
        self._last = {}

    def ready(self, kind):
        """Return True when ``kind`` may be logged now (and start its period)."""
        now = self._clock()
        last = self._last.get(kind)
        if last is not None and now - last < self.period_s:
            return False
        self._last[kind] = now
        return True


#: Stamp steps per rate measurement of :class:`LossCounter` (their lower quartile: with
#: up to three samples in four lost, a quarter of the steps are still one period).
LEARN_STEPS = 16
#: Measurements whose median is the period in force (a burst of one second is outvoted).
LEARN_MEMORY = 5
#: A rate measurement this far from the expected rate (a factor) is believed only when
#: the next one agrees with it within LEARN_AGREEMENT (calibrator_input's RateProbe
#: rule, for the same reason: a burst is regular, and not the stream's rate).
LEARN_EXPECTED = 10.0
LEARN_AGREEMENT = 1.25
#: A forward stamp step longer than the time since the previous sample arrived plus this
#: is a jump of the sender's clock, not samples lost: no queue holds a sample for an hour,
#: and a bag replayed faster than real time keeps its gaps shorter than that.
MAX_LATENCY_S = 3600.0


#: Counted steps kept per measurement, to be counted again when the rate changed.
RECOUNT_STEPS = 4096


def _recent():
    return collections.deque(maxlen=RECOUNT_STEPS)


def within(a, b, ratio):
    """Return whether two positive values are within ``ratio`` of each other."""
    return max(a, b) <= ratio * min(a, b)


class LossCounter:
    """Samples lost upstream, estimated from the stamps and the rate measured from them.

    Each stamp step ``dt`` longer than 1.5 periods spans ``round(dt / period) - 1``
    samples, lost but for those that arrived and were dropped (a gap's samples included:
    they never arrived either). The period is the median of the last
    :data:`LEARN_MEMORY` measurements, each the lower quartile of :data:`LEARN_STEPS`
    steps (the expected rate until the first believed): a stream at 2 kHz under a 20 Hz
    profile is counted at 2 kHz, and a burst is outvoted. A measurement is believed
    within :data:`LEARN_EXPECTED` of the expected rate, or when it agrees with the one
    before it (within :data:`LEARN_AGREEMENT`): a start-up burst (a publisher catching
    up, stamps 1 ns apart) is not the rate of the stream. Two measurements in a row that
    agree with each other and not with the period in force are a change of rate (a
    driver's ``rate_hz`` set at runtime): the period follows the newer at once, and the
    steps counted since the first of the two are counted again at it (they were not
    losses at the new rate). The owner feeds
    steps to :meth:`learn` while :attr:`learning` and calls :meth:`relearn` now and then
    (the calibrator: once a diagnostics period). Steps back (a clock reset) count
    nothing, and a step forward longer than the wall time since the previous arrival
    plus :data:`MAX_LATENCY_S` (a clock jump, or one stamp from the far future) counts
    only what the wall time allows.
    Stamp jitter above half a period can over-count by one.

    >>> loss = LossCounter(20.0)
    >>> [loss.step(int(dt * 1e9)) for dt in (0.05, 0.06, 0.1, 0.5)]
    [0, 0, 1, 9]
    >>> loss.lost
    10
    >>> loss.step(2**31 * 10**9, wall_dt_s=0.05)   # 68 years ahead, 50 ms after the last
    0
    """

    def __init__(self, expected_hz):
        self._expected_ns = 1e9 / float(expected_hz)
        self._set_period(self._expected_ns)
        self.lost = 0
        #: Forward steps taken for clock jumps (not counted as losses).
        self.jumps = 0
        #: True while steps are collected for a rate measurement.
        self.learning = True
        self._steps = []
        self._medians = []
        #: ``(dt_ns, arrived, counted)`` of the steps counted since the measurement before
        #: the last ended (``_counted[0]``) and since the last ended (``_counted[1]``), the
        #: newest :data:`RECOUNT_STEPS` of each (an owner that never calls relearn).
        self._counted = (_recent(), _recent())

    def _set_period(self, period_ns):
        self.period_ns = float(period_ns)
        #: The longest step that loses nothing (1.5 periods).
        self.quiet_ns = 1.5 * self.period_ns

    @property
    def rate_hz(self):
        """Return the rate in force (measured, or the expected one before)."""
        return 1e9 / self.period_ns

    def learn(self, dt_ns):
        """Take one stamp step into the measurement; return True when the period changed."""
        if dt_ns > 0:
            self._steps.append(dt_ns)
        if len(self._steps) < LEARN_STEPS:
            return False
        self._steps.sort()
        self._medians = (self._medians + [self._steps[LEARN_STEPS // 4]])[-LEARN_MEMORY:]
        self._steps = []
        self.learning = False
        last = self._medians[-1]
        agrees = len(self._medians) > 1 and within(last, self._medians[-2], LEARN_AGREEMENT)
        counted = self._counted
        self._counted = (counted[1], _recent())
        if not (agrees or within(last, self._expected_ns, LEARN_EXPECTED)):
            return False
        if agrees and not within(last, self.period_ns, LEARN_AGREEMENT):
            # the rate changed: follow it now, and count again what it made look lost
            self._medians = self._medians[-2:]
            self._set_period(last)
            for dt_ns, arrived, was in (*counted[0], *counted[1]):
                self.lost += self._missing(dt_ns, arrived) - was
            return True
        period = sorted(self._medians)[len(self._medians) // 2]
        if period == self.period_ns:
            return False
        self._set_period(period)
        return True

    def _missing(self, dt_ns, arrived):
        """Return the samples a step of ``dt_ns`` (over ``arrived`` dropped) lost."""
        if dt_ns <= self.quiet_ns:
            return 0
        return max(0, int(round(dt_ns / self.period_ns)) - 1 - int(arrived))

    def relearn(self):
        """Start the next rate measurement (with the next stamp steps)."""
        self.learning = True

    def step(self, dt_ns, wall_dt_s=None, arrived=0):
        """Return how many samples a stamp difference of dt_ns spans; add up the lost.

        ``wall_dt_s``: the wall time since the previous sample arrived (None: unknown);
        a step beyond it plus :data:`MAX_LATENCY_S` is a clock jump, counted by
        :attr:`jumps`, and only the samples the wall time could have held count.
        ``arrived``: samples that came within the step and were dropped (a NaN, another
        frame): they are not lost, but still time the caller did not use.
        """
        if dt_ns <= self.quiet_ns:
            return 0
        if wall_dt_s is not None and dt_ns > (wall_dt_s + MAX_LATENCY_S) * 1e9:
            self.jumps += 1
            dt_ns = wall_dt_s * 1e9
            if dt_ns <= self.quiet_ns:
                return 0
        missing = int(round(dt_ns / self.period_ns)) - 1
        lost = self._missing(dt_ns, arrived)
        self.lost += lost
        self._counted[1].append((dt_ns, arrived, lost))
        return missing


class FrozenRule:
    """A stream is frozen when every axis repeated the same value for ``seconds``.

    An 8-bit sensor at rest repeats its counts for minutes (its noise is below one count:
    the bundled bags hold runs of up to 179 s), so only a run far longer than any rest
    is called frozen: a stuck stick repeats its last answer for ever. The default, 600 s,
    is 3.4 times the longest run of identical samples in the bundled bags; a wearer who
    keeps that still for ten minutes is worth a look as well. ``seconds`` is the driver's
    ``frozen_warn_s`` and the rate its ``rate_hz`` (in samples: at least 2).

    >>> rule = FrozenRule(1.0, rate_hz=4.0)
    >>> [rule.update((1, 2, 3)) for _ in range(6)]
    [False, False, False, False, True, True]
    >>> rule.update((1, 2, 4)), rule.runs
    (False, 1)
    """

    DEFAULT_S = 600.0

    def __init__(self, seconds=DEFAULT_S, rate_hz=20.0):
        self.seconds = float(seconds)
        self.rate_hz = float(rate_hz)
        self.identical = 0   # samples equal to the one before, in a row
        self.runs = 0        # runs that reached the threshold
        self._last = None

    @property
    def limit(self):
        """Return the repeats in a row that make the stream frozen (at least 2)."""
        return max(2, int(self.seconds * self.rate_hz))

    @property
    def frozen(self):
        """Return whether the current run is long enough to call the stream frozen."""
        return self.identical >= self.limit

    def update(self, values):
        """Take one sample's values; return whether the stream is frozen now."""
        self.identical = self.identical + 1 if values == self._last else 0
        self._last = values
        if self.identical == self.limit:
            self.runs += 1
        return self.identical >= self.limit
