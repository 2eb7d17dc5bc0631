"""ZSTAR driver node ``zstar_driver``: polls the stick, publishes ``accel/raw``.

Threads: the executor runs the poll timer (it only hands a request to the worker), the
1 Hz diagnostics timer and the parameter services; one worker thread owns the serial
port, does all serial I/O (connect, handshake, poll, reconnect) and publishes directly
(rclpy publishers are thread-safe). So parameter services always answer, whatever the
port does. Stamping, framing and reconnect rules: ``docs/zstar.md``. What the node decides
from numbers (parameter checks, backoff, stamps, the answer accounting and pairing rule,
the diagnostics' rate, jitter, level and values) is :mod:`accel_selfcal.ros.driver_logic`;
this file is the wiring: parameters, timers, the worker thread, the port and publishers.
"""
import collections
import threading
import time

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray
from diagnostic_msgs.msg import DiagnosticArray

from accel_selfcal.ros import diagnostics as diag, startup
from accel_selfcal.ros import driver_logic as logic
from accel_selfcal.ros.driver_logic import MAX_BACKOFF_S
from accel_selfcal.ros.conversions import LATCHED_QOS, make_imu, RAW_QOS
from accel_selfcal.ros.health import FrozenRule
from accel_selfcal.zstar import protocol as proto
from accel_selfcal.zstar.transport import SerialTransport, TransportError

NODE_NAME = 'zstar_driver'

#: How long the connect sequence waits for each answer (N, K, G, I).
HANDSHAKE_TIMEOUT_S = 0.5
#: Seconds without a byte from the stick (while connected) after which the port is reopened.
SILENCE_RECONNECT_S = 2.0
#: Seconds polls may stay held by a line that is never quiet for answer_horizon_s (a
#: babbling stick, noise on the line) before the port is reopened, at least this many
#: horizons: without it no poll would go out again, and nothing would say so.
NOISE_RECONNECT_S = 2.0
NOISE_RECONNECT_HORIZONS = 4
#: Frozen: this many seconds of identical samples in a row makes the connection WARN
#: (parameter frozen_warn_s; far longer than any rest of an 8-bit sensor: health.FrozenRule).
FROZEN_WARN_S = FrozenRule.DEFAULT_S

_DEFAULTS = {
    'port': '/dev/ttyACM0',
    'baud': 115200,
    'rate_hz': 20.0,
    'g_range': 4.0,
    'frame_id': 'accel_link',
    'read_timeout_s': 0.03,
    'reconnect_backoff_s': 0.1,
    'poll_command': 'V',
    'answer_horizon_s': 0.3,
    'frozen_warn_s': FROZEN_WARN_S,
}


class _ConnectError(TransportError):
    """The device did not complete the connect sequence."""


def _descriptors():
    def fr(lo, hi):
        return [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    d = ParameterType
    return {
        'port': ParameterDescriptor(
            type=d.PARAMETER_STRING, read_only=True,
            description='serial device path (a udev symlink, a pty) or a pyserial URL '
                        '(loop://, socket://host:port, rfc2217://...)'),
        'baud': ParameterDescriptor(
            type=d.PARAMETER_INTEGER, read_only=True,
            description='baud rate (the USB CDC stick ignores it)',
            integer_range=[IntegerRange(from_value=1200, to_value=4000000, step=0)]),
        'rate_hz': ParameterDescriptor(
            type=d.PARAMETER_DOUBLE, floating_point_range=fr(1.0, 1000.0),
            description='polling rate in Hz (the stick answers from its cache, so this '
                        'is the sample rate); may be changed at runtime'),
        'g_range': ParameterDescriptor(
            type=d.PARAMETER_DOUBLE, read_only=True, floating_point_range=fr(1.5, 6.0),
            additional_constraints='one of 1.5, 2.0, 4.0, 6.0',
            description="g-range 1.5, 2.0, 4.0 or 6.0: sent with 'g' at each connect and "
                        "verified with 'G'"),
        'frame_id': ParameterDescriptor(
            type=d.PARAMETER_STRING, read_only=True,
            description='header.frame_id of accel/raw'),
        'read_timeout_s': ParameterDescriptor(
            type=d.PARAMETER_DOUBLE, floating_point_range=fr(0.001, 1.0),
            description='how long a poll waits for its answer (capped at 0.9 of the poll '
                        'period, except under use_sim_time); an unanswered poll counts '
                        'as a timeout'),
        'reconnect_backoff_s': ParameterDescriptor(
            type=d.PARAMETER_DOUBLE, floating_point_range=fr(0.01, MAX_BACKOFF_S),
            description='first reconnect delay after the device went away; doubles on '
                        f'each failure up to {MAX_BACKOFF_S} s'),
        'poll_command': ParameterDescriptor(
            type=d.PARAMETER_STRING, read_only=True,
            additional_constraints="one of 'V', 'v'",
            description="'V' (6-byte samples) or 'v' (8 bytes, with the buttons)"),
        'frozen_warn_s': ParameterDescriptor(
            type=d.PARAMETER_DOUBLE, floating_point_range=fr(1.0, 86400.0),
            description='seconds of identical samples on every axis after which the '
                        'connection WARNs "samples frozen" (a stuck stick); far above the '
                        'minutes an 8-bit sensor at rest repeats its counts; runtime'),
        'answer_horizon_s': ParameterDescriptor(
            type=d.PARAMETER_DOUBLE, read_only=True, floating_point_range=fr(0.01, 5.0),
            description='longest a late answer is assumed to take: after a poll without a '
                        'clean answer, no poll is sent until the line was quiet this long '
                        '(or the late answer came), so no answer is paired with the wrong '
                        'poll (docs/zstar.md)'),
    }


class ZstarDriverNode(Node):
    """Driver of the Freescale ZSTAR USB stick: ``accel/raw`` at ``rate_hz``.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).

    Raises
    ------
    ValueError
        When a structural parameter is invalid (``g_range``, ``poll_command``, ``port``).
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        descs = _descriptors()
        for name, default in _DEFAULTS.items():
            self.declare_parameter(name, default, descs[name])
        p = {name: self.get_parameter(name).value for name in _DEFAULTS}
        settings = logic.DriverSettings.from_parameters(p)   # ValueError: says which
        self._settings = settings
        self._port = settings.port
        self._baud = settings.baud
        self._g_range = settings.g_range
        self._g_code = settings.g_code
        self._frame_id = settings.frame_id
        self._poll_cmd = settings.poll_cmd
        self._rate_hz = settings.rate_hz
        self._read_timeout_s = settings.read_timeout_s
        self._backoff_s = settings.backoff_s
        self._horizon_s = settings.horizon_s

        self._raw_pub = self.create_publisher(Imu, 'accel/raw', RAW_QOS)
        self._factory_pub = self.create_publisher(Float64MultiArray,
                                                  'accel/factory_calibration', LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, diag.DIAGNOSTICS_TOPIC, 10)

        # state shared with the worker (ints and references: atomic under the GIL)
        self.counters = dict.fromkeys(
            ('polls', 'published', 'timeouts', 'unpaired', 'late_frames', 'polls_skipped',
             'stamps_clamped', 'connect_attempts', 'connects', 'disconnects',
             'flushed_bytes', 'resyncs', 'cut_answers', 'ambiguous', 'stray_bytes',
             'polls_held', 'frozen_runs'), 0)
        self.connected = False
        self.device_info = ''
        self.factory = None
        self.device_g_code = None
        self._problem = 'not connected yet'
        self._parser = proto.FrameParser(settings.frame_kind)
        self._transport = None
        self._last_stamp = -1
        self._last_poll_stamp = -1
        self._last_counts = None
        self._frozen = FrozenRule(settings.frozen_warn_s, self._rate_hz)
        self._silent = 0
        # pairing rule (docs/zstar.md): in sync, or held until the line was quiet
        self._line = logic.LineSync(self.counters, self._parser)
        self._last_rx = time.monotonic()
        self._diag_mark = dict(self.counters)
        self._window = collections.deque(maxlen=20000)  # stamps (ns) since last diagnostics
        self._window_lock = threading.Lock()
        self._diag_prev_ns = self.get_clock().now().nanoseconds
        self._cond = threading.Condition()
        self._poll_pending = False
        self._stopping = False
        self._stop_event = threading.Event()   # wakes the backoff sleep at destroy
        self._failing = False

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._poll_timer = self.create_timer(1.0 / self._rate_hz, self._on_poll_timer)
        # wall clock: diagnostics go out (and say why nothing is polled) without /clock
        self._diag_timer = startup.wall_timer(self, 1.0, self._publish_diagnostics)
        self._worker = threading.Thread(target=self._run, name='zstar_driver_io', daemon=True)
        self._worker.start()
        startup.warn_unknown_parameters(self)

    # -- parameters ---------------------------------------------------------------------
    def _on_set_parameters(self, params):
        why = logic.rate_refusal((param.name, param.value) for param in params)
        if why is not None:
            return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params):
        for param in params:
            if param.name == 'rate_hz':
                self._rate_hz = float(param.value)
                self._frozen.rate_hz = self._rate_hz
                self._poll_timer.timer_period_ns = logic.poll_period_ns(self._rate_hz)
            elif param.name == 'frozen_warn_s':
                self._frozen.seconds = float(param.value)
            elif param.name == 'read_timeout_s':
                self._read_timeout_s = float(param.value)
            elif param.name == 'reconnect_backoff_s':
                self._backoff_s = float(param.value)

    # -- executor side ------------------------------------------------------------------
    def _on_poll_timer(self):
        with self._cond:
            if self._poll_pending and self.connected:
                self.counters['polls_skipped'] += 1
            self._poll_pending = True
            self._cond.notify()

    def destroy_node(self):
        """Stop the worker, close the port, then destroy the node."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._stop_event.set()
        if self._worker.is_alive() and self._worker is not threading.current_thread():
            self._worker.join(timeout=3.0)
        if self._transport is not None:
            self._transport.close()
        return super().destroy_node()

    # -- worker: connection -------------------------------------------------------------
    def _run(self):
        backoff = self._backoff_s
        while not self._stopping and self.context.ok():
            if not self.connected:
                self.counters['connect_attempts'] += 1
                try:
                    self._connect()
                except Exception as exc:  # noqa: BLE001  any failure: retry with backoff
                    if self._stopping or not self.context.ok():
                        return
                    self._problem = str(exc)
                    if not self._failing:
                        self.get_logger().error(
                            f'{self._port}: {exc}; retrying every <= {MAX_BACKOFF_S} s')
                        self._failing = True
                    self._sleep(backoff)
                    backoff = logic.next_backoff(backoff)
                    continue
                self._failing = False
                backoff = self._backoff_s
                continue
            with self._cond:
                if not self._poll_pending and not self._stopping:
                    self._cond.wait(0.25)
                pending, self._poll_pending = self._poll_pending, False
            if not pending or self._stopping:
                continue
            try:
                self._poll_once()
            except TransportError as exc:
                self._lose_connection(f'device lost: {exc}')
                backoff = self._backoff_s
            except Exception as exc:  # noqa: BLE001  never let the worker die
                if self._stopping or not self.context.ok():
                    return
                self._lose_connection(f'unexpected error: {exc!r}')

    def _sleep(self, seconds):
        self._stop_event.wait(seconds)

    def _lose_connection(self, reason):
        self.connected = False
        self._failing = True
        self._problem = reason
        self.counters['disconnects'] += 1
        if self._transport is not None:
            self._transport.close()
        self.get_logger().error(f'{self._port}: {reason}; reconnecting')

    def _read_until(self, transport, done, timeout):
        """Read into a buffer until ``done(buffer)`` is truthy or ``timeout``; return both."""
        buf = bytearray()
        deadline = time.monotonic() + timeout
        while True:
            result = done(buf)
            if result:
                return result, buf
            left = deadline - time.monotonic()
            if left <= 0 or self._stopping:
                return None, buf
            buf += transport.read(timeout=min(left, 0.05))

    def _connect(self):
        transport = SerialTransport(self._port, self._baud)
        transport.open()
        try:
            self.counters['flushed_bytes'] += transport.flush_input()
            self._handshake(transport)
            factory = self._read_factory(transport)
            g_code = self._set_range(transport)
            info = self._read_info(transport)
            self.counters['flushed_bytes'] += transport.flush_input()
        except (TransportError, _ConnectError):
            transport.close()
            raise
        self._transport = transport
        self.factory = factory
        self.device_g_code = g_code
        self.device_info = info
        self._parser.reset()
        self._silent = 0
        self._line.reset()
        self._last_rx = time.monotonic()
        self.counters['connects'] += 1
        problems = []
        if factory is None:
            problems.append('no valid factory calibration (K)')
        else:
            msg = Float64MultiArray()
            msg.data = factory.as_list()
            self._publish(self._factory_pub, msg)
        if g_code != self._g_code:
            problems.append(f'g-range not confirmed (G answered {g_code!r}, '
                            f'expected {self._g_code})')
        self._problem = '; '.join(problems)
        with self._cond:
            self._poll_pending = False
        self.connected = True
        self.get_logger().info(
            f'connected to {self._port}: {info or "no info text"}; factory '
            f'{factory.as_list() if factory else None}'
            + (f'; WARNING {self._problem}' if self._problem else ''))

    def _handshake(self, transport):
        for _ in range(3):
            transport.write(proto.CMD_HANDSHAKE)
            found, _ = self._read_until(transport, lambda b: proto.ANSWER_HANDSHAKE in b,
                                        HANDSHAKE_TIMEOUT_S)
            if found:
                return
        raise _ConnectError("no 'N' answer to the handshake 'R'")

    def _read_factory(self, transport):
        for _ in range(2):
            self.counters['flushed_bytes'] += transport.flush_input()
            transport.write(proto.CMD_FACTORY)
            found, _ = self._read_until(transport, proto.find_factory, HANDSHAKE_TIMEOUT_S)
            if found:
                factory, _ = found
                return factory if factory.is_valid() else None
        return None

    def _set_range(self, transport):
        transport.write(proto.encode_set_range(self._g_code))
        code = None
        for _ in range(2):
            self.counters['flushed_bytes'] += transport.flush_input()
            transport.write(proto.CMD_GET_RANGE)
            _, buf = self._read_until(transport, len, HANDSHAKE_TIMEOUT_S)
            try:
                code = proto.parse_range(bytes(buf[-1:]))
            except proto.ProtocolError:
                continue
            if code == self._g_code:
                break
        return code

    def _read_info(self, transport):
        transport.write(proto.CMD_INFO)
        _, buf = self._read_until(transport, lambda b: b'\n' in b, HANDSHAKE_TIMEOUT_S)
        return proto.parse_info(buf)

    # -- worker: polling ------------------------------------------------------------------
    def _poll_once(self):
        transport = self._transport
        self._take_stray(transport.read_available())
        if not self._sync(transport):
            return
        clock = self.get_clock()
        stamp = clock.now().nanoseconds
        sim = clock.ros_time_is_active
        if sim and stamp <= self._last_poll_stamp:
            # Simulated time has not moved since the last poll: a second request at the
            # same instant (a tick handed over while the worker was busy and served after
            # the clock had caught up). The sample of this instant is taken already;
            # polling again would stamp it +1 ns and take the next instant's sample.
            self.counters['polls_skipped'] += 1
            return
        self._last_poll_stamp = stamp
        transport.write(self._poll_cmd)
        self.counters['polls'] += 1
        # not capped at 0.9 of the period under simulated time (lockstep): driver_logic
        deadline = time.monotonic() + logic.poll_timeout(self._read_timeout_s, self._rate_hz,
                                                         sim)
        window = bytearray()
        kind = self._parser.kind
        framed = None
        while True:
            left = deadline - time.monotonic()
            data = transport.read(timeout=max(0.0, left))
            if data:
                self._last_rx = time.monotonic()
                window += data
                if proto.frame_at_end(window, kind) is not None:
                    framed = len(window)
                    window += transport.read_available()   # more behind it: not provable
                    break
            elif left <= 0:
                break
        sample, verdict = logic.account_answer(window, self._parser, self.counters, framed)
        if verdict == logic.EMIT:
            self._silent = 0
            self._emit(stamp, sample)
        elif verdict == logic.UNPROVABLE:
            self._lose_sync(owed=False)
        elif verdict == logic.SILENT:
            # nothing, or bytes that are no answer: the answer may still come (late)
            self._silent += 1
            self._lose_sync(owed=True)
            self._check_silence()

    def _lose_sync(self, owed):
        """Stop pairing until the line is provably quiet (``_sync``); count one resync."""
        self._line.lose(time.monotonic(), owed)

    def _take_stray(self, data):
        """Account bytes that arrived outside a poll's window."""
        if not data:
            return
        self._last_rx = now = time.monotonic()
        self._line.take_stray(data, now)

    def _sync(self, transport):
        """Return True when a poll may be sent: no earlier poll's answer can still arrive.

        Out of sync, drain the line until it was quiet for ``answer_horizon_s`` (or the
        owed answer came whole); the pending poll waits, so under simulated time the
        lockstep goes on, and its stamp is taken when it is sent. A line never quiet that
        long for :data:`NOISE_RECONNECT_S` (or :data:`NOISE_RECONNECT_HORIZONS` horizons)
        is a lost device (TransportError): the port is reopened, and the connection
        status says why.
        """
        if self._line.in_sync:
            return True
        self.counters['polls_held'] += 1
        held = time.monotonic()
        limit = max(NOISE_RECONNECT_S, NOISE_RECONNECT_HORIZONS * self._horizon_s)
        stray = self.counters['stray_bytes']
        while not self._line.in_sync:
            if self._stopping:
                return False
            now = time.monotonic()
            left = self._line.quiet_left(now, self._horizon_s)
            if left <= 0:
                break
            if now - held >= limit:
                raise TransportError(
                    f'the line was never quiet for answer_horizon_s {self._horizon_s:g} s '
                    f'in {now - held:.1f} s ({self.counters["stray_bytes"] - stray} stray '
                    'bytes): noise on the line or a babbling stick')
            self._check_silence()
            self._take_stray(transport.read(timeout=min(left, 0.05)))
        return True

    def _check_silence(self):
        silent = time.monotonic() - self._last_rx
        if silent >= SILENCE_RECONNECT_S:
            raise TransportError(f'no byte from the stick for {silent:.1f} s')

    def _emit(self, stamp, sample):
        stamp, clamped = logic.clamp_stamp(stamp, self._last_stamp)
        if clamped:
            self.counters['stamps_clamped'] += 1
        self._last_stamp = stamp
        counts = sample.counts
        frozen = self._frozen
        before = frozen.runs
        frozen.update(counts)
        if frozen.runs != before:
            self.counters['frozen_runs'] += 1
        self._last_counts = counts
        self._publish(self._raw_pub, make_imu(stamp, self._frame_id, counts))
        self.counters['published'] += 1
        with self._window_lock:
            self._window.append(stamp)

    def _publish(self, publisher, msg):
        try:
            publisher.publish(msg)
        except Exception:  # noqa: BLE001  the context may be shutting down under us
            if self.context.ok() and not self._stopping:
                raise

    # -- diagnostics --------------------------------------------------------------------
    def _publish_diagnostics(self):
        now = self.get_clock().now()
        now_ns = now.nanoseconds
        elapsed = (now_ns - self._diag_prev_ns) * 1e-9
        self._diag_prev_ns = now_ns
        with self._window_lock:
            stamps = list(self._window)
            self._window.clear()
        actual = logic.sample_rate(stamps, elapsed)
        level, message = diag.frequency_level(actual, self._rate_hz)
        jitter_mean, jitter_max = logic.interval_jitter_ms(stamps, self._rate_hz)
        prefix = diag.status_prefix(self)
        hw = diag.port_hardware_id(self._port, self.device_info,
                                   self.factory.as_list() if self.factory else None)
        rate = diag.make_status(prefix, 'sample rate', level, message, hw, {
            'actual_hz': actual, 'expected_hz': self._rate_hz,
            'interval_jitter_mean_ms': jitter_mean, 'interval_jitter_max_ms': jitter_max})
        values = logic.connection_values(self.connected, self._settings, self.device_info,
                                         self.device_g_code, self.factory,
                                         self._parser.stats(), self.counters, self._frozen)
        level, message = self._link_level()
        if message.startswith('use_sim_time'):
            self.get_logger().warning(message, throttle_duration_sec=10.0)
        conn = diag.make_status(prefix, 'connection', level, message, hw, values)
        self._publish(self._diag_pub, diag.make_array(now.to_msg(), [conn, rate]))

    def _link_level(self):
        """Return (level, message) of the connection over the last diagnostics period."""
        now = dict(self.counters)
        delta = logic.counter_delta(now, self._diag_mark)
        self._diag_mark = now
        if not self.connected:
            return diag.ERROR, f'disconnected: {self._problem}'
        clock = self.get_clock()
        if clock.ros_time_is_active and clock.now().nanoseconds == 0:
            return diag.ERROR, ('use_sim_time is true and no /clock has been received: not '
                                'polling (publish /clock or set use_sim_time:=false)')
        silent = time.monotonic() - self._last_rx
        if silent >= logic.SILENT_ERROR_S:
            return diag.ERROR, f'no byte from the stick for {silent:.1f} s'
        return logic.link_level(delta, self._problem, self._frozen)


def main(args=None):
    """Run ``zstar_driver`` until SIGINT, SIGTERM or SIGHUP (``--help``: parameters).

    Returns 0 on a normal shutdown; a start-up error (a bad parameter, an rcl argument
    or params file that cannot be read) is one line on standard error and exit 2.
    """
    import sys
    from accel_selfcal.ros import params
    if params.wants_help(args):
        sys.stdout.write(params.help_text(
            'zstar_driver', 'Polls a Freescale ZSTAR USB stick and publishes accel/raw '
            '(sensor_msgs/Imu, raw 8-bit counts).', _descriptors(), _DEFAULTS))
        return 0
    return startup.run('zstar_driver', ZstarDriverNode, SingleThreadedExecutor, _spin, args)


def _spin(executor, stop):
    """Serve the driver's callbacks until the context shuts down or ``stop`` is set."""
    while rclpy.ok() and not stop.is_set():
        executor.spin_once(timeout_sec=0.25)


if __name__ == '__main__':
    raise SystemExit(main())
