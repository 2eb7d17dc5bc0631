"""Tests of ZstarDriverNode against the in-process emulator on a pty (no launch)."""
import time

import numpy as np
import pytest

from spinning import spin_for, spin_until

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from accel_selfcal.ros import diagnostics as diag  # noqa: E402
from accel_selfcal.ros.conversions import (imu_xyz, LATCHED_QOS, SENSOR_SUB_QOS,  # noqa: E402
                                           stamp_to_ns)
from accel_selfcal.ros.driver_node import ZstarDriverNode  # noqa: E402
from accel_selfcal.zstar import protocol as proto  # noqa: E402
from accel_selfcal.zstar.emulator import FaultRates, synthetic_recording, ZstarEmulator  # noqa

pytestmark = [pytest.mark.ros, pytest.mark.pty]


class Harness:
    """Driver + listener node on one executor, with bounded spinning."""

    def __init__(self, context, port, **params):
        overrides = [Parameter('port', value=port)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.driver = ZstarDriverNode(context=context, parameter_overrides=overrides)
        self.listener = rclpy.create_node('listener', context=context)
        self.raw, self.factory, self.diags = [], [], []
        self.listener.create_subscription(
            Imu, 'accel/raw', lambda m: self.raw.append(
                (stamp_to_ns(m.header.stamp), imu_xyz(m), m.header.frame_id)), SENSOR_SUB_QOS)
        self.listener.create_subscription(
            Float64MultiArray, 'accel/factory_calibration',
            lambda m: self.factory.append(list(m.data)), LATCHED_QOS)
        self.listener.create_subscription(
            DiagnosticArray, '/diagnostics', self.diags.append, 10)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.driver)
        self.executor.add_node(self.listener)
        self.published = []            # what the driver handed to its publisher, in order
        self.leftover = []             # sample frames still unread in the port at stop
        self.leftover_parser = None
        emit = self.driver._emit

        def spy(stamp, sample):
            self.published.append(sample.counts)
            emit(stamp, sample)
        self.driver._emit = spy        # no poll runs before the executor spins

    def spin_until(self, predicate, timeout):
        return spin_until(self.executor, predicate, timeout)

    def spin_for(self, seconds):
        spin_for(self.executor, seconds)

    def stop(self, emulator=None, other_answers=0, other_length=None):
        """Stop the driver; with ``emulator``, also collect the answers it never read.

        ``other_answers``: sample answers served to someone else than the driver's polls,
        each ``other_length`` bytes long (None: unknown).
        """
        transport = self.driver._transport if emulator is not None else None
        if transport is not None:
            real_close, transport.close = transport.close, lambda: None
        self.driver.destroy_node()     # joins the worker: no poll after this
        if transport is not None:
            try:
                self._read_leftover(emulator, transport, other_answers, other_length)
            finally:
                real_close()
        # deliver what is in flight: every sample published reached the listener (or,
        # one lost on the way, the wait ends after 0.5 s)
        published = self.driver.counters['published']
        self.spin_until(lambda: len(self.raw) >= published, 0.5)
        self.executor.shutdown(timeout_sec=1.0)
        self.listener.destroy_node()

    def _read_leftover(self, emulator, transport, other_answers, other_length):
        # every poll written was answered (or dropped by a 'missing' fault): wait for the
        # answers a loaded emulator has not written yet, then read what is in the port
        polls = self.driver.counters['polls'] + other_answers
        deadline = time.monotonic() + 5.0
        while (len(emulator.served) + emulator.counters['missing'] < polls
               and time.monotonic() < deadline):
            time.sleep(0.01)
        self.leftover_parser = parser = proto.FrameParser(self.driver._parser.kind)
        # read until 0.2 s of quiet, or as soon as every byte the emulator served (when
        # known) is in a counted frame or counted as discarded (nothing more can come:
        # the emulator writes nothing else unasked)
        n = parser.frame_length
        expected = None
        if not other_answers or other_length is not None:
            expected = (served_bytes(emulator, n)
                        + other_answers * ((other_length or n) - n))
        while expected is None or self._bytes_read(parser) < expected:
            data = transport.read(timeout=0.2)
            if not data:
                break
            self.leftover += parser.feed(data)

    def _bytes_read(self, left):
        """Return the bytes the driver and ``left`` took in, as check_accounting counts.

        Framed (published, late, left over), discarded or pending.
        """
        c, node_parser = self.driver.counters, self.driver._parser
        frames = c['published'] + c['late_frames'] + len(self.leftover)
        return (left.frame_length * frames + node_parser.bytes_discarded
                + left.bytes_discarded + left.pending)

    def counts(self):
        return np.array([xyz for _, xyz, _ in self.raw]).reshape(-1, 3)

    def status(self, name):
        for arr in reversed(self.diags):
            for st in arr.status:
                if st.name.endswith(name):
                    return st
        return None


def fast_diagnostics(node, period_s=0.1):
    """Fire ``node``'s 1 Hz diagnostics timer every ``period_s`` from now on.

    For a test of what a status says (disconnected, cannot open), not of its period,
    which is no parameter: the same timer and callback, without waiting up to a second.
    """
    node._diag_timer.timer_period_ns = int(period_s * 1e9)
    node._diag_timer.reset()       # (a new period applies from the next call on)


def level(status):
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def values(status):
    return {kv.key: kv.value for kv in status.values}


def is_subsequence(sub, seq):
    it = iter(seq)
    return all(any(np.array_equal(a, b) for b in it) for a in sub)


def served_bytes(emu, n):
    """Return the bytes of the sample answers ``emu`` wrote (``n``-byte frames, some cut)."""
    intact = sum(1 for _, ok in emu.served if ok)
    cut = len(emu.served) - intact
    return n * intact + (n - 1) * cut + emu.counters['garbage_bytes']


def check_accounting(h, emu):
    """Assert nothing misframed was published and every served answer is accounted for.

    ``h.stop(emu)`` must have run. Holds however late a loaded host delivers answers:
    an answer that misses its poll's window is a timeout, and is later read as a late
    frame (or is left in the port at stop), never a published misframe.
    """
    node, c = h.driver, h.driver.counters
    n = node._parser.frame_length
    intact = [tuple(row) for row in emu.served_counts(intact_only=True).tolist()]
    cut = sum(1 for _, ok in emu.served if not ok)
    published = [tuple(counts) for counts in h.published]
    # nothing misframed: every published sample is an intact served one, in order
    assert is_subsequence(published, intact)
    assert c['published'] == len(published)
    assert is_subsequence(h.counts(), np.array(published, dtype=float))  # what arrived
    # every poll was answered in its window, counted as a timeout, or its answer could
    # not be proven to be its own (unpaired: never published)
    assert c['polls'] == c['published'] + c['timeouts'] + c['unpaired']
    assert len(emu.served) + emu.counters['missing'] == c['polls']
    # every byte served is in a counted frame or counted as discarded
    left = h.leftover_parser
    frames = c['published'] + c['late_frames'] + len(h.leftover)
    assert served_bytes(emu, n) == (n * frames + node._parser.bytes_discarded
                                    + left.bytes_discarded + left.pending)
    # every intact answer not published was counted late (or left unread at stop); a
    # frame counted late beyond them can only be made of a cut answer's bytes
    assert 0 <= frames - len(intact) <= cut
    return intact, published


@pytest.fixture
def emulator():
    emu = ZstarEmulator(synthetic_recording(n=2000)).start()
    yield emu
    emu.stop()


def test_every_sample_published_in_order_at_20_hz(ros_context, emulator):
    h = Harness(ros_context, emulator.port_path)
    try:
        # 25 samples (1.2 s at 20 Hz) and diagnostics sent after the first 5 arrived (of
        # a connected period: the 1 Hz timer's first tick may come before the connect)
        assert h.spin_until(lambda: len(h.raw) >= 5, 10.0)
        n_diags = len(h.diags)
        assert h.spin_until(lambda: len(h.raw) >= 25 and len(h.diags) > n_diags, 10.0)
        first, last = h.raw[0][0], h.raw[-1][0]
        assert h.status('sample rate') is not None
    finally:
        h.stop(emulator)
    intact, published = check_accounting(h, emulator)
    got = h.counts()
    assert len(got) >= 25 and len(intact) == len(emulator.served)
    # a loaded host may deliver an answer after its window: it is then a timeout and a
    # late frame, never a gap in the published order nor a discarded byte
    c = h.driver.counters
    assert c['timeouts'] == c['late_frames'] + len(h.leftover)
    assert h.driver._parser.bytes_discarded == 0
    stamps = np.array([t for t, _, _ in h.raw])
    assert np.all(np.diff(stamps) > 0)
    rate = (len(h.raw[:25]) - 1) / ((h.raw[24][0] - first) * 1e-9) if last > first else 0
    assert 10.0 < rate < 30.0
    assert {f for _, _, f in h.raw} == {'accel_link'}
    assert h.factory == [[126.0, 130.0, 124.0, 23.0, 22.0, 24.0]]
    conn = h.status('connection')
    assert level(conn) == diag.OK
    v = values(conn)
    assert v['device_info'] == emulator.info_text and v['g_range_device'] == '4'
    assert int(v['timeouts']) <= c['timeouts']
    # a late answer (load) costs the line its sync once, never more than once a timeout;
    # with no timeout the line never lost it
    assert int(v['resyncs']) <= c['timeouts'] and (c['timeouts'] or v['resyncs'] == '0')
    assert level(h.status('sample rate')) in (diag.OK, diag.WARN)


def test_garbage_and_lost_bytes_never_misframe(ros_context):
    faults = FaultRates(garbage=0.25, lost=0.25, seed=11)
    with ZstarEmulator(synthetic_recording(n=2000), faults=faults) as emu:
        h = Harness(ros_context, emu.port_path, rate_hz=50.0, read_timeout_s=0.01)
        try:
            # until 30 published and the faults met: 5 cut answers, 5 behind garbage
            assert h.spin_until(lambda: len(h.published) >= 30
                                and emu.counters['lost_bytes'] >= 5
                                and emu.counters['garbage_bytes'] >= 20, 15.0)
        finally:
            h.stop(emu)
        intact, published = check_accounting(h, emu)
        lost = emu.counters['lost_bytes']
        garbage = emu.counters['garbage_bytes']
    assert lost >= 5 and garbage >= 20 and len(published) >= 30
    # every cut answer is a timeout (its 5 bytes frame nothing); the other timeouts are
    # intact answers that came after the window and were counted late
    c = h.driver.counters
    assert c['timeouts'] >= lost
    assert h.driver._parser.stats()['resyncs'] >= 1


def test_cut_answer_left_before_the_next_one_is_not_misframed(ros_context, emulator):
    h = Harness(ros_context, emulator.port_path)
    cut = bytes([0x78, 1, 0x79, 2, 0x7A])        # an earlier answer that lost its last byte
    try:
        assert h.spin_until(lambda: len(h.published) >= 3, 5.0)
        emulator.inject_garbage(3, data=cut)       # ... right before the next 3 answers
        n = len(emulator.served)
        assert h.spin_until(lambda: len(h.published) >= n + 8, 5.0)
    finally:
        h.stop(emulator)
    _, published = check_accounting(h, emulator)   # no (1, 2, 'x') sample published
    assert (1, 2, 0x78) not in published
    assert emulator.counters['garbage_bytes'] == 15


def test_unplug_and_replug_recovers(ros_context, tmp_path):
    link = str(tmp_path / 'ttyZSTAR')
    with ZstarEmulator(synthetic_recording(n=2000), link=link) as emu:
        h = Harness(ros_context, link)
        fast_diagnostics(h.driver)
        try:
            assert h.spin_until(lambda: len(h.raw) >= 10, 10.0)
            emu.unplug(60.0)               # out until the driver has said so (below)
            n_before = len(h.raw)
            assert h.spin_until(lambda: not h.driver.connected, 2.0)
            h.spin_until(lambda: (h.status('connection') is not None
                                  and level(h.status('connection')) == diag.ERROR), 2.0)
            assert level(h.status('connection')) == diag.ERROR
            emu.unplug(0.0)                # plugged in again now
            assert h.spin_until(lambda: emu.connected, 3.0)
            back = time.monotonic()
            assert h.spin_until(lambda: len(h.raw) > n_before + 5, 5.0)
            resumed_after = time.monotonic() - back
        finally:
            h.stop()
        served = emu.served_counts()
    assert resumed_after < 2.0 + 0.5   # the issue: within 2 s of return (+ 5 polls)
    assert h.driver.counters['connects'] == 2 and h.driver.counters['disconnects'] == 1
    assert len(h.factory) == 2          # K read and published again
    got = h.counts()
    assert len(served) - len(got) <= 2
    assert all(tuple(row) in {tuple(s) for s in served} for row in got.astype(int))
    stamps = [t for t, _, _ in h.raw]
    assert stamps == sorted(stamps)


def test_a_line_never_quiet_reconnects_and_says_why(ros_context, tmp_path):
    """Noise that never stops (a byte every 10 ms, shorter than answer_horizon_s) holds
    every poll: the driver says so (WARN), reopens the port after NOISE_RECONNECT_S, and
    polls again once the line is quiet."""
    link = str(tmp_path / 'ttyZSTAR')
    with ZstarEmulator(synthetic_recording(n=2000), link=link) as emu:
        h = Harness(ros_context, link)
        fast_diagnostics(h.driver)
        reasons = []
        lose = h.driver._lose_connection
        h.driver._lose_connection = lambda reason: (reasons.append(reason), lose(reason))
        try:
            assert h.spin_until(lambda: len(h.raw) >= 10, 10.0)
            emu.babble(60.0, every_s=0.01)
            assert h.spin_until(lambda: h.driver.counters['disconnects'] >= 1, 10.0)
            warned = [s for a in h.diags for s in a.status if s.name.endswith('connection')
                      and level(s) == diag.WARN and 'bytes outside any answer' in s.message]
            assert warned, 'no WARN while polls were held'
            assert reasons[0].startswith('device lost: the line was never quiet for '
                                         'answer_horizon_s 0.3 s in 2.0 s ('), reasons
            emu.babble(0.0)                # quiet again
            n_before = len(h.raw)
            assert h.spin_until(lambda: len(h.raw) > n_before + 5, 10.0)
        finally:
            h.stop()
    assert emu.counters['babble_bytes'] > 100
    assert h.driver.counters['connects'] >= 2


@pytest.mark.parametrize('g_answer', ['ascii', 'binary'])
def test_g_range_verified_with_either_answer(ros_context, g_answer):
    with ZstarEmulator(synthetic_recording(n=100), g_answer=g_answer, g_range=1.5) as emu:
        h = Harness(ros_context, emu.port_path, g_range=6.0)
        try:
            assert h.spin_until(lambda: h.driver.connected, 5.0)
            assert emu.g_code == 3 and h.driver.device_g_code == 3
            assert h.driver._problem == ''
        finally:
            h.stop()


def test_parameter_services_answer_while_polling_and_while_disconnected(ros_context):
    emu = ZstarEmulator(synthetic_recording(n=500)).start()
    h = Harness(ros_context, emu.port_path)
    client = h.listener.create_client(GetParameters, '/zstar_driver/get_parameters')

    def get(names):
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(GetParameters.Request(names=names))
        assert h.spin_until(future.done, 3.0)
        return [v.double_value or v.string_value for v in future.result().values]

    try:
        assert h.spin_until(lambda: len(h.raw) >= 5, 5.0)
        assert get(['rate_hz', 'port']) == [20.0, emu.port_path]
        emu.stop()                     # the device is gone for good
        assert h.spin_until(lambda: not h.driver.connected, 3.0)
        assert get(['g_range']) == [4.0]
        result = h.driver.set_parameters([Parameter('port', value='/dev/null')])
        assert not result[0].successful            # read-only
        result = h.driver.set_parameters([Parameter('rate_hz', value=5000.0)])
        assert not result[0].successful            # out of range
        assert h.driver.set_parameters([Parameter('rate_hz', value=10.0)])[0].successful
        assert h.driver._poll_timer.timer_period_ns == 100_000_000
    finally:
        h.stop()


def test_missing_device_stays_up_with_error(ros_context, tmp_path):
    h = Harness(ros_context, str(tmp_path / 'nothing_here'), reconnect_backoff_s=0.05)
    fast_diagnostics(h.driver)
    try:
        h.spin_until(lambda: h.status('connection') is not None, 3.0)
        conn = h.status('connection')
        assert level(conn) == diag.ERROR and 'cannot open' in conn.message
        assert level(h.status('sample rate')) == diag.ERROR
    finally:
        h.stop()


@pytest.mark.parametrize('name,value', [('g_range', 3.0), ('poll_command', 'X'),
                                        ('port', '')])
def test_bad_structural_parameters_raise(ros_context, name, value):
    overrides = [Parameter(name, value=value)]
    with pytest.raises(ValueError, match=name if name != 'g_range' else 'g_range'):
        ZstarDriverNode(context=ros_context, parameter_overrides=overrides)


def test_sim_time_lockstep_gives_exact_stamps_and_matching_truth(ros_context):
    from rosgraph_msgs.msg import Clock  # noqa: F401  (message package present)
    from std_msgs.msg import String
    from accel_selfcal.ros.emulator_bridge import EmulatorBridge
    rec = synthetic_recording(n=3000)
    # the activity changes after 100 samples (not 200): the run below meets it sooner
    rec.labels = np.array(['stand' if (i // 100) % 2 == 0 else 'walk'
                           for i in range(len(rec))], dtype=object)
    with ZstarEmulator(rec) as emu:
        h = Harness(ros_context, emu.port_path, use_sim_time=True)
        truth, labels = [], []
        h.listener.create_subscription(
            Imu, '/accel/truth', lambda m: truth.append((stamp_to_ns(m.header.stamp),
                                                         imu_xyz(m))), 100)
        h.listener.create_subscription(String, '/activity/label',
                                       lambda m: labels.append(m.data), 10)
        bridge = EmulatorBridge(emu, context=ros_context)
        h.executor.add_node(bridge)
        assert h.spin_until(lambda: h.driver.connected, 5.0)
        bridge.start()
        try:
            assert h.spin_until(lambda: len(h.raw) >= 120 and len(truth) >= 120, 20.0)
        finally:
            bridge.stop()
            h.stop()
            bridge.destroy_node()
    stamps = np.array([t for t, _, _ in h.raw])
    steps = np.diff(stamps)
    assert np.all(steps > 0) and np.all(steps % bridge.period_ns == 0)
    assert np.mean(steps == bridge.period_ns) > 0.95     # exact 20 Hz stamps
    raw_by_stamp = {t: xyz for t, xyz, _ in h.raw}
    served = [i for i, _ in emu.served]
    by_stamp = dict(zip(bridge.stamps, served))
    matched = [t for t, _ in truth if t in raw_by_stamp]
    assert len(matched) >= 100
    for t, g in truth[:100]:
        assert np.allclose(g, rec.truth_g[by_stamp[t] % len(rec)])
        if t in raw_by_stamp:
            assert np.array_equal(raw_by_stamp[t], rec.raw[by_stamp[t] % len(rec)])
    assert labels[:2] == ['stand', 'walk']


def test_late_missing_and_frozen_answers(ros_context):
    faults = FaultRates(late=0.1, late_s=0.05, missing=0.1, freeze=0.1, seed=5)
    with ZstarEmulator(synthetic_recording(n=2000), faults=faults) as emu:
        h = Harness(ros_context, emu.port_path, rate_hz=50.0, read_timeout_s=0.01)
        try:
            # until 20 published and 3 answers of each fault met
            assert h.spin_until(lambda: len(h.published) >= 20 and all(
                emu.counters[k] >= 3 for k in ('late', 'missing', 'frozen')), 15.0)
        finally:
            h.stop(emu)
        intact, published = check_accounting(h, emu)
        c = dict(emu.counters)
    node = h.driver.counters
    assert c['late'] >= 3 and c['missing'] >= 3 and c['frozen'] >= 3
    # nothing is cut here: every answer served was published, counted late or left
    # unread at stop, and a poll times out exactly when its answer is missing or late
    assert len(intact) == node['published'] + node['late_frames'] + len(h.leftover)
    assert node['timeouts'] == c['missing'] + node['late_frames'] + len(h.leftover)


def test_zstar3_stick_left_in_16_bit_mode_with_leftover_bytes(ros_context):
    from accel_selfcal.zstar.transport import SerialTransport
    with ZstarEmulator(synthetic_recording(n=500), zstar3=True) as emu:
        with SerialTransport(emu.port_path) as other_program:
            # held until the driver polls (released below), however long it takes to start
            emu.delay_answers(2, seconds=600.0)
            other_program.write(b'rVV')           # 16-bit mode, two 9-byte answers pending
            assert other_program.read(timeout=1.0) == b'z'
        h = Harness(ros_context, emu.port_path, rate_hz=50.0)
        try:
            assert h.spin_until(lambda: len(h.published) >= 3, 10.0)
            emu.release_delayed()                 # they arrive while the driver polls
            assert h.spin_until(lambda: sum(i in (0, 1) for i, _ in emu.served) == 2
                                and len(h.published) >= 15, 10.0)
        finally:
            h.stop(emu, other_answers=2, other_length=9)   # 16-bit answers
        served = [(i, ok) for i, ok in emu.served]
    late = [k for k, (i, _) in enumerate(served) if i in (0, 1)]
    assert len(late) == 2 and late[0] > 0               # they came after the driver's polls
    expected = [tuple(emu.counts(i)) for i, _ in served if i not in (0, 1)]
    c = h.driver.counters
    # the two 9-byte answers are never published; each of the driver's own answers is
    # published (in order) or counted late, or was left unread at stop
    assert is_subsequence(h.published, expected)
    assert len(expected) == c['published'] + c['late_frames'] + len(h.leftover)
    assert is_subsequence(h.counts(), np.array(h.published, dtype=float))
    left = h.leftover_parser
    assert (h.driver._parser.stats()['bytes_discarded'] + left.bytes_discarded
            + left.pending) >= 18


def test_poll_command_v_with_buttons(ros_context, emulator):
    h = Harness(ros_context, emulator.port_path, poll_command='v', rate_hz=50.0)
    try:
        assert h.spin_until(lambda: len(h.published) >= 10, 10.0)
    finally:
        h.stop(emulator)
    assert h.driver._parser.frame_length == 8
    intact, published = check_accounting(h, emulator)
    assert len(published) >= 10 and len(intact) == len(emulator.served)


def test_outage_is_logged_once_and_retried(ros_context, tmp_path, capfd):
    h = Harness(ros_context, str(tmp_path / 'absent'), reconnect_backoff_s=0.01)
    try:
        # (attempts after 0.01, 0.02, 0.04, 0.08, 0.16 s ...: retried, logged once)
        h.spin_until(lambda: h.driver.counters['connect_attempts'] >= 6, 5.0)
    finally:
        h.stop()
    err = capfd.readouterr().err
    assert h.driver.counters['connect_attempts'] >= 4
    assert err.count('retrying every') == 1


def test_context_shutdown_under_the_worker_is_tolerated(ros_context, emulator):
    import threading
    errors = []
    old_hook = threading.excepthook
    threading.excepthook = errors.append
    try:
        h = Harness(ros_context, emulator.port_path)
        assert h.spin_until(lambda: len(h.raw) >= 3, 5.0)
        for _ in range(3):                 # keep the worker polling during the shutdown
            h.driver._on_poll_timer()
        ros_context.try_shutdown()
        for _ in range(50):
            h.driver._on_poll_timer()
            time.sleep(0.01)
        h.driver._worker.join(timeout=3.0)
        assert not h.driver._worker.is_alive()
        h.driver.destroy_node()
    finally:
        threading.excepthook = old_hook
    assert errors == []


def test_config_file_lists_every_parameter_with_its_default():
    import pathlib
    import yaml
    from accel_selfcal.ros.driver_node import _DEFAULTS
    path = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'zstar_driver.yaml'
    params = yaml.safe_load(path.read_text())['/**']['ros__parameters']
    assert params == _DEFAULTS
    assert all(type(params[k]) is type(v) for k, v in _DEFAULTS.items())
