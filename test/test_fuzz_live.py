"""Live fuzz (issue 26): bad Imu messages, stamps from the far future and past, bursts.

A seeded stream of accel/raw messages, good ones at the expected rate mixed with every
kind of damage, goes into the calibrator (its subscription callback, with the bytes DDS
would hand it, and once over DDS itself). What is held after every message: no exception
leaves the callback; every sample received is published or counted in one drop kind;
nothing published is not finite; ``lost_estimate`` never exceeds the samples the good
stream's stamps span (the counters are bounded, whatever the stamps say).
"""
import math
import random
import struct
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

RATE = 20.0
PERIOD = int(1e9 / RATE)


def _good(t_ns, xyz=(128.0, 128.0, 151.0), frame='accel_link'):
    from rclpy.serialization import serialize_message
    from accel_selfcal.ros.conversions import make_imu
    return serialize_message(make_imu(int(t_ns), frame, xyz))


def _with_stamp(data, sec, nanosec):
    data = bytearray(data)
    order = '<' if data[1] == 1 else '>'
    struct.pack_into(order + 'iI', data, 4, sec, nanosec)
    return bytes(data)


def _bad(rng, t_ns, good):
    """Return (kind, message bytes) of one damaged message near stamp ``t_ns``."""
    kind = rng.choice(['bytes', 'truncated', 'extended', 'frame', 'nan', 'inf', 'range',
                       'huge', 'future', 'past', 'zero', 'negative', 'nanosec', 'repeat',
                       'back', 'flip', 'empty', 'big_endian_junk'])
    if kind == 'bytes':
        return kind, bytes(rng.randrange(256) for _ in range(rng.randrange(0, 400)))
    if kind == 'truncated':
        return kind, good[:rng.randrange(len(good))]
    if kind == 'extended':
        return kind, good + bytes(rng.randrange(1, 64))
    if kind == 'frame':
        return kind, _good(t_ns, frame=rng.choice(['other', '', 'x' * 300, 'accel_lin']))
    if kind == 'nan':
        return kind, _good(t_ns, (math.nan, 128.0, 128.0))
    if kind == 'inf':
        return kind, _good(t_ns, (128.0, -math.inf, 128.0))
    if kind == 'range':
        return kind, _good(t_ns, (rng.choice([-1.0, 256.0, 1e6]), 128.0, 128.0))
    if kind == 'huge':
        return kind, _good(t_ns, (1e308, 1e308, -1e308))
    if kind == 'future':
        return kind, _with_stamp(good, 2147483647, rng.randrange(10**9))
    if kind == 'past':
        return kind, _with_stamp(good, rng.choice([0, 1, 86400]), 0)
    if kind == 'zero':
        return kind, _with_stamp(good, 0, 0)
    if kind == 'negative':
        return kind, _with_stamp(good, -rng.randrange(1, 2**31), 0)
    if kind == 'nanosec':
        return kind, _with_stamp(good, t_ns // 10**9, 4294967295)
    if kind == 'repeat':
        return kind, _good(t_ns - PERIOD)
    if kind == 'back':
        return kind, _good(t_ns - PERIOD * rng.randint(2, 5))
    if kind == 'flip':
        data = bytearray(good)
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        return kind, bytes(data)
    if kind == 'empty':
        return kind, b''
    return kind, b'\x00\x00\x00\x00' + bytes(rng.randrange(256) for _ in range(330))


def _node(ctx, tmp_path, **params):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    params.setdefault('state_file', str(tmp_path / 's.json'))
    params.setdefault('expected_rate_hz', RATE)
    return CalibratorNode(context=ctx, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])


def _check(node, published):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu
    from accel_selfcal.ros.calibrator_node import DROP_KINDS
    c = node.counters()
    dropped = sum(c[k] for k in DROP_KINDS)
    assert c['received'] == c['published'] + dropped, c
    assert c['published'] == len(published)
    for data in published[-50:]:
        acc = deserialize_message(data, Imu).linear_acceleration
        assert all(math.isfinite(v) for v in (acc.x, acc.y, acc.z))
    return c


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_live_fuzz_every_sample_published_or_counted(ros_context, tmp_path, seed):
    rng = random.Random(seed)
    node = _node(ros_context, tmp_path)
    published = []
    node._pub_cal.publish = published.append
    node._pub_active.publish = lambda data: None
    try:
        t = time.time_ns() - 3600 * 10**9
        t_first = t
        kinds = {}
        for n in range(3000):
            if rng.random() < 0.02:   # a burst at 10x the rate, 100 samples
                for _ in range(100):
                    t += PERIOD // 10
                    node._on_raw(_good(t))
            roll = rng.random()
            if roll < 0.25:
                kind, data = _bad(rng, t, _good(t))
                kinds[kind] = kinds.get(kind, 0) + 1
                node._on_raw(data)
            else:
                t += PERIOD * (1 if roll < 0.95 else rng.randint(2, 40))   # some lost
                node._on_raw(_good(t))
            if n % 200 == 0:
                node.diagnostic_statuses(messages=False)
                _check(node, published)
        c = _check(node, published)
        span = (t - t_first) // (PERIOD // 10) + 10   # at the burst rate, the most there is
        assert 0 <= c['lost_estimate'] <= span
        assert c['future_stamp'] >= kinds.get('future', 0)
        assert len(kinds) >= 15
    finally:
        node.destroy_node()


def test_live_stamps_far_future_and_past_bounded(ros_context, tmp_path):
    node = _node(ros_context, tmp_path)
    published = []
    node._pub_cal.publish = published.append
    node._pub_active.publish = lambda data: None
    try:
        t = time.time_ns() - 100 * 10**9
        for k in range(200):
            t += PERIOD
            node._on_raw(_good(t))
            if k % 20 == 5:
                node._on_raw(_with_stamp(_good(t), 2147483647, 0))    # 2038
            if k % 20 == 10:
                node._on_raw(_with_stamp(_good(t), 0, 1))             # 1970
        c = _check(node, published)
        assert c['future_stamp'] == 10
        # a 1970 stamp is a clock reset (kept: a replayed bag is in the past), and the
        # return to now a jump, not decades of loss
        assert c['lost_estimate'] <= 10 and c['clock_jump'] == 10
    finally:
        node.destroy_node()


def test_live_burst_at_10x_over_dds_published_or_counted(ros_context, tmp_path):
    """2000 samples stamped at 10x the expected rate, in bursts of 200 over DDS.

    The calibrator spins in its own thread, as it does live, its input queue 50 deep;
    what DDS drops when a burst outruns the queue is counted from the stamps, at the
    stamps' rate (each burst ends with the queue's run of consecutive samples).
    """
    import threading
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Imu
    from accel_selfcal.ros.calibrator_node import DROP_KINDS
    from accel_selfcal.ros.conversions import make_imu, sensor_sub_qos
    node = _node(ros_context, tmp_path, input_qos_depth=50)
    src = rclpy.create_node('burst_src', context=ros_context)
    pub = src.create_publisher(Imu, 'accel/raw', sensor_sub_qos(2000))
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.02)
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        n = 2000
        t0 = time.time_ns() - 10**9
        msgs = [make_imu(t0 + k * PERIOD // 10, 'accel_link', (128, 128, 151))
                for k in range(n)]
        for k, msg in enumerate(msgs):   # bursts of 200 back to back, 0.1 s apart
            pub.publish(msg)
            if k % 200 == 199:
                time.sleep(0.1)
        idle = time.monotonic()
        before = -1
        while time.monotonic() - idle < 1.0:
            time.sleep(0.05)
            now = node.counters()['received']
            if now != before:
                before, idle = now, time.monotonic()
        stop.set()
        thread.join(5)
        c = node.counters()
        assert c['received'] == c['published'] + sum(c[k] for k in DROP_KINDS)
        assert c['received'] >= 200
        lost = n - c['received']
        # what DDS dropped is counted from the stamps (the first sample may come late)
        assert lost - 5 - lost // 10 <= c['lost_estimate'] <= lost + 5, (lost, c)
    finally:
        stop.set()
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        src.destroy_node()


def test_live_counters_bounded_under_random_stamps(ros_context, tmp_path):
    rng = np.random.default_rng(26)
    node = _node(ros_context, tmp_path)
    node._pub_cal.publish = lambda data: None
    node._pub_active.publish = lambda data: None
    try:
        for _ in range(2000):
            sec = int(rng.integers(-2**31, 2**31 - 1))
            node._on_raw(_with_stamp(_good(0), sec, int(rng.integers(0, 2**32 - 1))))
        c = node.counters()
        assert c['received'] == 2000
        # random stamps carry no samples lost: every step is a jump or a reset
        assert c['lost_estimate'] <= 2000 * 3
    finally:
        node.destroy_node()
