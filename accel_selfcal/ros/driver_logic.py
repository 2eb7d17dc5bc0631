"""The ZSTAR driver's logic, without rclpy or a port: what ``zstar_driver`` decides.

The node (:mod:`accel_selfcal.ros.driver_node`) owns the port, the threads, the timers and
the publishers; everything it decides from numbers is here, as plain functions and one
small state holder, so each rule is tested by value (test/test_driver_logic.py):

- the parameters' checks (:class:`DriverSettings`, :func:`rate_refusal`);
- the reconnect backoff (:func:`next_backoff`) and a poll's answer timeout
  (:func:`poll_timeout`);
- the stamps (:func:`clamp_stamp`: strictly increasing, a clamp counted);
- the accounting of one poll's answer window (:func:`account_answer`) and the pairing rule
  that holds polls while an earlier answer may still come (:class:`LineSync`); the rules
  are docs/zstar.md's;
- the diagnostics' numbers: the sample rate (:func:`sample_rate`), the interval jitter
  (:func:`interval_jitter_ms`), the connection's level over a period (:func:`link_level`)
  and its values (:func:`connection_values`).
"""
from dataclasses import dataclass

from accel_selfcal.core.units import g_range_code
from accel_selfcal.ros import diagnostics as diag
from accel_selfcal.zstar import protocol as proto

#: Upper bound of the reconnect backoff: the device must be back in use within 2 s.
MAX_BACKOFF_S = 1.0
#: A poll's answer may take at most this share of the poll period (off simulated time).
POLL_PERIOD_SHARE = 0.9
#: Seconds without a byte after which the connection is ERROR in diagnostics.
SILENT_ERROR_S = 1.0


@dataclass(frozen=True)
class DriverSettings:
    """The driver's parameters, checked and converted (:meth:`from_parameters`)."""

    port: str
    baud: int
    g_range: float
    g_code: int
    frame_id: str
    poll_cmd: bytes
    rate_hz: float
    read_timeout_s: float
    backoff_s: float
    horizon_s: float
    frozen_warn_s: float

    @classmethod
    def from_parameters(cls, p):
        """Return the settings of the parameter values ``p`` (a dict by name).

        Raises
        ------
        ValueError
            When a structural parameter is invalid: an empty ``port``, a ``g_range`` that
            is none of the device's (the message names the valid ones), a
            ``poll_command`` other than ``'V'`` or ``'v'``.
        """
        port = str(p['port'])
        if not port:
            raise ValueError('parameter port must not be empty')
        g_range = float(p['g_range'])
        g_code = g_range_code(g_range)  # ValueError names the valid ranges
        if p['poll_command'] not in ('V', 'v'):
            raise ValueError(f"parameter poll_command must be 'V' or 'v', "
                             f"not {p['poll_command']!r}")
        return cls(port=port, baud=int(p['baud']), g_range=g_range, g_code=g_code,
                   frame_id=str(p['frame_id']), poll_cmd=p['poll_command'].encode('ascii'),
                   rate_hz=float(p['rate_hz']), read_timeout_s=float(p['read_timeout_s']),
                   backoff_s=float(p['reconnect_backoff_s']),
                   horizon_s=float(p['answer_horizon_s']),
                   frozen_warn_s=float(p['frozen_warn_s']))

    @property
    def frame_kind(self):
        """Return the FrameParser kind of the answers to ``poll_cmd``."""
        return proto.FRAME_SAMPLE_BUTTONS if self.poll_cmd == b'v' else proto.FRAME_SAMPLE


def rate_refusal(params):
    """Return why a runtime parameter change is refused (``rate_hz`` <= 0), or None.

    ``params`` are ``(name, value)`` pairs.
    """
    for name, value in params:
        if name == 'rate_hz' and not value > 0:
            return 'rate_hz must be > 0'
    return None


def next_backoff(backoff, limit=MAX_BACKOFF_S):
    """Return the delay after one more failed connect: twice ``backoff``, at most ``limit``."""
    return min(2.0 * backoff, limit)


def poll_timeout(read_timeout_s, rate_hz, sim):
    """Return how long a poll waits for its answer, in seconds.

    ``read_timeout_s``, capped at :data:`POLL_PERIOD_SHARE` of the poll period; under
    simulated time (``sim``) not capped: the next tick waits for this answer (lockstep),
    so a loaded host must not turn a slow answer into a lost sample.
    """
    if sim:
        return read_timeout_s
    return min(read_timeout_s, POLL_PERIOD_SHARE / rate_hz)


def poll_period_ns(rate_hz):
    """Return the poll timer's period in integer nanoseconds."""
    return int(round(1e9 / rate_hz))


def clamp_stamp(stamp, last):
    """Return ``(stamp, clamped)``: ``stamp``, or ``last + 1`` ns when it is not after ``last``."""
    if stamp <= last:
        return last + 1, True
    return stamp, False


#: :func:`account_answer`'s verdicts: what the node does next.
EMIT = 'emit'                   # publish the sample: this poll's answer
ACCOUNTED = 'accounted'         # the answer came but is not published; the line in sync
UNPROVABLE = 'unprovable'       # bytes after the frame: out of sync, nothing owed
SILENT = 'silent'               # no answer: out of sync, the answer may still come (late)


def account_answer(window, parser, counters, framed=None):
    """Account the bytes one poll's window received; return ``(sample or None, verdict)``.

    ``framed`` is the window's length when a frame ended it (the poll stopped reading
    there and took only what had already arrived behind it), None when it timed out.
    With one poll outstanding and the line in sync, a frame that ends the window with
    nothing behind it is this poll's answer (bytes before it are counted: a resync, and
    the late frames among them). Bytes behind that frame make it unpaired
    (:data:`UNPROVABLE`: which poll they and it belong to is not provable). Otherwise
    the window's frames are late ones, and: an ambiguous answer is an unpaired,
    ambiguous resync (:data:`ACCOUNTED`); else the poll timed out, and a cut answer (one
    byte lost) is a cut answer and a resync (:data:`ACCOUNTED`), anything else
    :data:`SILENT`. ``parser`` is the node's FrameParser (reset after it read); the
    ``counters`` dict is updated in place.
    """
    kind, length = parser.kind, parser.frame_length
    if framed is not None and len(window) > framed:
        counters['late_frames'] += len(parser.feed(window))
        parser.reset()
        counters['unpaired'] += 1
        return None, UNPROVABLE
    sample, why = proto.pair_answer(window, kind)
    if sample is not None:
        if len(window) > length:
            counters['resyncs'] += 1
            counters['late_frames'] += len(parser.feed(window[:-length]))
            parser.reset()
        return sample, EMIT
    counters['late_frames'] += len(parser.feed(window))
    parser.reset()
    if why == proto.PAIR_AMBIGUOUS:
        # an answer came (this poll is accounted) but it may be a cut one completed
        # by a garbage byte: never published
        counters['unpaired'] += 1
        counters['ambiguous'] += 1
        counters['resyncs'] += 1
        return None, ACCOUNTED
    counters['timeouts'] += 1
    if window and proto.is_cut_answer(window, kind):
        # this poll's answer, one byte lost: accounted, the line stays in sync
        counters['cut_answers'] += 1
        counters['resyncs'] += 1
        return None, ACCOUNTED
    return None, SILENT


class LineSync:
    """The pairing rule's state (docs/zstar.md): may a poll be sent, is an answer owed.

    In sync (``doubt_since`` None) a poll's answer is the frame ending its window. Once
    sync is lost, polls are held until the line was quiet for the answer horizon (or the
    owed late answer came whole). Times are the caller's monotonic seconds; the counters
    (``resyncs``, ``stray_bytes``, ``late_frames``) and the parser are the node's.
    """

    def __init__(self, counters, parser):
        self.counters = counters
        self.parser = parser
        self.doubt_since = None   # monotonic time of the last byte since sync was lost
        self.owed = False         # whether a poll's answer is still owed

    @property
    def in_sync(self):
        """Return True when a poll may be sent now."""
        return self.doubt_since is None

    def reset(self):
        """Start in sync (a new connection)."""
        self.doubt_since = None
        self.owed = False

    def lose(self, now, owed):
        """Stop pairing until the line is provably quiet; count one resync per event."""
        if self.doubt_since is None:
            self.counters['resyncs'] += 1
        self.doubt_since = now
        self.owed = owed

    def take_stray(self, data, now):
        """Account bytes that arrived outside a poll's window (at ``now``)."""
        if not data:
            return
        self.counters['stray_bytes'] += len(data)
        frames = self.parser.feed(data)
        self.counters['late_frames'] += len(frames)
        if self.doubt_since is None:
            # nothing was owed: whatever these are, the last pairing is not proven
            self.lose(now, owed=False)
        elif frames and self.owed and self.parser.pending == 0:
            # the owed (late) answer came whole: nothing else can still be on its way
            self.owed = False
            self.doubt_since = None
            self.parser.reset()
            return
        self.doubt_since = now

    def quiet_left(self, now, horizon_s):
        """Return the seconds the line must still stay quiet; 0 puts it back in sync."""
        if self.doubt_since is None:
            return 0.0
        left = self.doubt_since + horizon_s - now
        if left <= 0:
            self.doubt_since = None
            self.owed = False
            self.parser.reset()
            return 0.0
        return left


def sample_rate(stamps, elapsed_s):
    """Return the published rate in Hz over one diagnostics period.

    The samples published (``stamps``, ns) over the period's ``elapsed_s`` seconds; when
    the period is not usable (0 or over 5 s: the clock jumped, the first /clock under
    use_sim_time) from the stamps' own span; 0.0 with fewer than two distinct stamps.
    """
    if 0.0 < elapsed_s < 5.0:
        return len(stamps) / elapsed_s
    if len(stamps) > 1 and stamps[-1] > stamps[0]:
        return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)
    return 0.0


def interval_jitter_ms(stamps, rate_hz):
    """Return ``(mean, max)`` of ``|interval - poll period|`` in ms over ``stamps`` (ns)."""
    period_ms = 1e3 / rate_hz
    jitter = [abs((b - a) * 1e-6 - period_ms) for a, b in zip(stamps, stamps[1:])]
    if not jitter:
        return 0.0, 0.0
    return sum(jitter) / len(jitter), max(jitter)


def counter_delta(now, mark):
    """Return each counter's increase since ``mark`` (a counter absent there counts from 0)."""
    return {k: now[k] - mark.get(k, 0) for k in now}


def link_level(delta, problem, frozen):
    """Return ``(level, message)`` of a connected link over one diagnostics period.

    ``delta``: the counters' increase in the period (:func:`counter_delta`); ``problem``:
    the connect's warning ('' for none); ``frozen``: the node's FrozenRule. ERROR when
    polls were sent and none was published; WARN with the connect's problem, faulty
    answers (timeouts, unpaired, resyncs), bytes outside the polls' answers (stray
    bytes: a late answer, noise on the line) or frozen samples; else OK.
    """
    faults = {k: delta[k] for k in ('timeouts', 'unpaired', 'resyncs') if delta[k]}
    polls = delta['polls']
    if polls and delta['published'] == 0:
        return diag.ERROR, f'no usable answer to {polls} polls ({faults})'
    problems = [problem] if problem else []
    if faults:
        problems.append(f'faulty answers in the last second: {faults}, '
                        f'{delta["published"]} of {polls} polls published')
    if delta.get('stray_bytes'):
        problems.append(f'{delta["stray_bytes"]} bytes outside any answer in the last second '
                        f'({delta.get("polls_held", 0)} polls held until the line is quiet)')
    if frozen.frozen:
        problems.append(f'samples frozen: {frozen.identical + 1} identical in a row '
                        f'(over frozen_warn_s {frozen.seconds:g} s: a stuck stick?)')
    if problems:
        return diag.WARN, '; '.join(problems)
    return diag.OK, 'connected'


def connection_values(connected, settings, device_info, device_g_code, factory, parser_stats,
                      counters, frozen):
    """Return the values of the driver's ``connection`` diagnostics status, by name.

    ``frames_ok`` counts the published and the late frames; ``resyncs`` the node's
    events (one per event, docs/faults.md), not the parser's; ``bytes_discarded`` adds
    the bytes flushed at connect to the parser's.
    """
    stats = dict(parser_stats)
    stats['frames_ok'] = counters['published'] + counters['late_frames']
    # 'resyncs' keeps the parser's place; its value is the counters' (they follow)
    return {
        'state': 'connected' if connected else 'disconnected',
        'port': settings.port,
        'device_info': device_info,
        'g_range_requested': settings.g_range,
        'g_range_device': (proto.range_code_to_g(device_g_code)
                           if device_g_code is not None else 'unknown'),
        'factory_calibration': factory.as_list() if factory else 'none',
        **stats,
        'bytes_discarded': stats['bytes_discarded'] + counters['flushed_bytes'],
        **{k: v for k, v in counters.items() if k != 'flushed_bytes'},
        'identical_samples_in_a_row': frozen.identical,
        'frozen_warn_s': frozen.seconds,
    }
