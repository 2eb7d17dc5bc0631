"""Fault accounting shared by the nodes (no rclpy): per-kind log throttle, input loss.

See docs/faults.md for what each counter means and which test proves it.
"""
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


class LossCounter:
    """Samples lost upstream, estimated from the stamps and the expected rate.

    Each stamp step ``dt`` longer than 1.5 nominal periods counts ``round(dt / period) -
    1`` samples lost (a gap's samples included: they never arrived either). Steps back
    (a clock reset) count nothing. Stamp jitter above half a period can over-count by one.

    >>> loss = LossCounter(20.0)
    >>> [loss.step(int(dt * 1e9)) for dt in (0.05, 0.06, 0.1, 0.5)]
    [0, 0, 1, 9]
    >>> loss.lost
    10
    """

    def __init__(self, expected_hz):
        self.period_ns = 1e9 / float(expected_hz)
        #: The longest step that loses nothing (1.5 periods).
        self.quiet_ns = 1.5 * self.period_ns
        self.lost = 0

    def step(self, dt_ns):
        """Return how many samples a stamp difference of dt_ns says were lost; add them up."""
        if dt_ns <= self.quiet_ns:
            return 0
        missing = int(round(dt_ns / self.period_ns)) - 1
        self.lost += missing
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
