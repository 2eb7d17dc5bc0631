"""The frozen-stream rule: silent on a sensor at rest, loud on a stuck stick.

An 8-bit sensor at rest repeats its counts for minutes (its noise is below one count), so
the rule (accel_selfcal.ros.health.FrozenRule, the driver's ``frozen_warn_s``, 600 s)
must not fire on the bundled recordings, whose longest runs of identical samples last up
to 179 s; and it must fire on an emulated stick that repeats its last answer for ever.
"""
import pathlib
import time

import numpy as np
import pytest

from accel_selfcal.bag import read_recording
from accel_selfcal.ros.health import FrozenRule

REPO = pathlib.Path(__file__).resolve().parents[1]
BAGS = sorted(p for p in (REPO / 'bags').iterdir() if (p / 'metadata.yaml').is_file())


def _longest_run_s(raw, rate_hz):
    same = np.all(raw[1:] == raw[:-1], axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], same.astype(np.int8), [0]))))
    runs = edges[1::2] - edges[::2]
    return (int(runs.max()) + 1 if runs.size else 1) / rate_hz


@pytest.mark.parametrize('bag', BAGS, ids=lambda p: p.name)
def test_the_default_rule_is_silent_on_the_bundled_bags(bag):
    rec = read_recording(bag)
    raw = np.asarray(rec.raw)
    rule = FrozenRule(rate_hz=rec.rate_hz)
    frozen = [rule.update(tuple(row)) for row in raw.tolist()]
    assert not any(frozen) and rule.runs == 0
    # ... and the check could fail: the rest runs are long, a 2 s rule fires on them
    if _longest_run_s(raw, rec.rate_hz) > 10.0:
        short = FrozenRule(2.0, rec.rate_hz)
        assert any(short.update(tuple(row)) for row in raw.tolist())


def test_the_rule_fires_on_a_stream_that_repeats_for_ever():
    rule = FrozenRule(rate_hz=20.0)
    out = [rule.update((128.0, 128.0, 151.0)) for _ in range(int(600 * 20) + 5)]
    assert out.index(True) == 600 * 20 and rule.runs == 1
    assert rule.update((128.0, 128.0, 152.0)) is False and not rule.frozen


@pytest.mark.ros
@pytest.mark.pty
def test_a_stuck_stick_warns_and_a_moving_one_does_not(ros_context):
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.driver_node import ZstarDriverNode
    from accel_selfcal.zstar.emulator import synthetic_recording, ZstarEmulator
    stick = ZstarEmulator(synthetic_recording(n=4000)).start()   # noisy: never repeats long
    node = ZstarDriverNode(context=ros_context, parameter_overrides=[
        Parameter('port', value=stick.port_path), Parameter('frozen_warn_s', value=1.0)])
    # its 1 Hz diagnostics every 0.1 s (the frozen rule counts samples, not periods; the
    # period is no parameter): a stuck stick is said as soon as the rule fires
    node._diag_timer.timer_period_ns = 100_000_000
    node._diag_timer.reset()
    peer = rclpy.create_node('frozen_probe', context=ros_context)
    got = []
    peer.create_subscription(DiagnosticArray, '/diagnostics', got.append, 50)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)

    def connection_messages(seconds, until=None):
        # spin ``seconds`` (or until a message ``until`` accepts has come: then no longer)
        del got[:]
        deadline, out = time.monotonic() + seconds, []
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            out = [(s.level, s.message) for a in got for s in a.status
                   if s.name.endswith('zstar_driver: connection')]
            if until is not None and any(until(*m) for m in out):
                break
        return out
    try:
        deadline = time.monotonic() + 10
        while not node.connected and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert node.connected
        # 2.1 s moving: over twice frozen_warn_s, many diagnostics periods
        moving = connection_messages(2.1)
        assert moving and not any('frozen' in m for _, m in moving), moving
        stick.freeze(10 ** 6)            # the stick repeats its last answer from now on

        def warned(level, message):
            return level == b'\x01' and 'samples frozen' in message
        stuck = connection_messages(6.0, until=warned)
        assert any(warned(*m) for m in stuck), stuck
        assert node.counters['frozen_runs'] >= 1
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        peer.destroy_node()
        stick.stop()
