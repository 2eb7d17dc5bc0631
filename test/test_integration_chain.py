"""The whole chain in one process: emulator -> driver -> calibrator -> recorder.

One private context (discovery off), the real nodes on one executor, simulated time in
lockstep from the EmulatorBridge, bounded waits (every step must complete within a few
seconds of wall time). Also the regression tests of the sim-time stamping glitch: a
second poll request at the same simulated instant, and a slow answer on a loaded host.
"""

import numpy as np
import pytest

from spinning import spin_until

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from accel_selfcal.bag import read_recording  # noqa: E402
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline  # noqa: E402
from accel_selfcal.evaluation import temperature_steps  # noqa: E402
from accel_selfcal.ros.conversions import ns_to_stamp, SENSOR_SUB_QOS, stamp_to_ns  # noqa
from accel_selfcal.ros.driver_node import ZstarDriverNode  # noqa: E402
from accel_selfcal.sim.scenarios import simulate  # noqa: E402
from accel_selfcal.tools import make_bags  # noqa: E402
from accel_selfcal.zstar.emulator import synthetic_recording, ZstarEmulator  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.pty]

PERIOD_NS = make_bags.PERIOD_NS
T0_NS = make_bags.START_NS


def test_every_source_sample_is_recorded_raw_calibrated_and_active(tmp_path):
    # 15 s of the showcase (300 samples: the lockstep's cost is per sample; the first
    # windows close, the detector judges them and the pipeline applies its map)
    source = simulate('showcase', seed=make_bags.SEED, duration=15.0)
    out = tmp_path / 'chain'
    result = make_bags.record_pipeline(
        source, out, step_timeout_s=5.0,
        calibrator={'state_file': str(tmp_path / 'state.json')})
    n = len(source)
    assert result['samples'] == n and result['bridge_timeouts'] == 0
    assert result['driver']['published'] == n and result['driver']['stamps_clamped'] == 0
    assert result['calibrator']['published'] == n
    assert result['recorded']['/accel/calibrated'] == n
    # accel/active on change (the state at start, then changes), every window stamped
    assert 1 <= result['recorded']['/accel/active'] < n
    assert result['recorded']['/accel/activity_window'] >= n // 100

    rec = read_recording(out)
    assert len(rec) == n
    assert np.array_equal(rec.t_ns, T0_NS + np.arange(n, dtype=np.int64) * PERIOD_NS)
    assert np.array_equal(np.asarray(rec.raw, dtype=float), source.raw.astype(float))
    assert not rec.meta.get('truth_unpaired')
    assert np.allclose(rec.truth_g, source.truth_g, rtol=0, atol=1e-12)
    assert np.array_equal(rec.labels, source.labels)
    # calibrated and active: one each per raw sample, paired by stamp and by order
    assert rec.calibrated is not None and rec.calibrated.shape == (n, 3)
    assert rec.active is not None and rec.active.shape == (n,)
    assert np.all(np.isfinite(rec.calibrated))
    # ... and exactly what the core pipeline gives on the same input, factory prior and
    # temperatures (the bridge's accel/temperature, 1 Hz, reaches the calibrator live)
    steps = temperature_steps(rec)
    assert len(steps) == 15
    pipeline = StreamingPipeline(PipelineConfig(), rec.factory)
    raw = np.asarray(source.raw, dtype=float)
    g, active = np.empty(raw.shape), np.empty(n, dtype=bool)
    bounds = [k for k, _ in steps] + [n]
    g[:bounds[0]], active[:bounds[0]] = pipeline.process(raw[:bounds[0]])
    for (k, degc), end in zip(steps, bounds[1:]):
        pipeline.set_temperature(degc)
        g[k:end], active[k:end] = pipeline.process(raw[k:end])
    assert pipeline.temperature == steps[-1][1]
    assert np.allclose(rec.calibrated, g, rtol=0, atol=1e-9)
    assert np.array_equal(rec.active, active)
    # the factory calibration the driver read with K was recorded at t_0
    assert np.allclose(rec.factory.offset, np.rint(source.factory.offset))


class SimClockHarness:
    """The driver under use_sim_time with a test node that owns /clock."""

    def __init__(self, context, port, **params):
        overrides = [Parameter('port', value=port), Parameter('use_sim_time', value=True)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.driver = ZstarDriverNode(context=context, parameter_overrides=overrides)
        self.node = rclpy.create_node('sim_clock', context=context)
        self.raw = []
        self.node.create_subscription(
            Imu, 'accel/raw', lambda m: self.raw.append(stamp_to_ns(m.header.stamp)),
            SENSOR_SUB_QOS)
        self.clock_pub = self.node.create_publisher(Clock, '/clock', 10)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.driver)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout):
        return spin_until(self.executor, predicate, timeout, period=0.01)

    def set_clock(self, t_ns):
        msg = Clock()
        msg.clock = ns_to_stamp(t_ns)
        self.clock_pub.publish(msg)
        return self.spin_until(lambda: self.driver.get_clock().now().nanoseconds == t_ns,
                               3.0)

    def stop(self):
        self.driver.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def test_a_second_poll_request_at_the_same_sim_instant_takes_no_sample(ros_context):
    # The glitch: a poll request handed over while the worker was busy, and served after
    # the clock had caught up, polled a second time at the same simulated instant; that
    # sample was stamped +1 ns and the next instant got the sample after it.
    with ZstarEmulator(synthetic_recording(n=200)) as emu:
        h = SimClockHarness(ros_context, emu.port_path)
        try:
            assert h.spin_until(lambda: h.driver.connected, 5.0)
            assert h.set_clock(T0_NS)
            assert h.spin_until(lambda: len(h.raw) == 1, 3.0)
            skipped = h.driver.counters['polls_skipped']
            h.driver._on_poll_timer()       # the stale request, at the same instant
            h.spin_until(lambda: len(h.raw) > 1, 0.5)
            assert h.raw == [T0_NS]
            assert len(emu.served) == 1
            assert h.driver.counters['polls_skipped'] == skipped + 1
            assert h.set_clock(T0_NS + PERIOD_NS)
            assert h.spin_until(lambda: len(h.raw) == 2, 3.0)
            h.spin_until(lambda: len(h.raw) > 2, 0.3)
        finally:
            h.stop()
    assert h.raw == [T0_NS, T0_NS + PERIOD_NS]
    assert h.driver.counters['stamps_clamped'] == 0
    assert [i for i, _ in emu.served] == [0, 1]      # sample k is stamped t_k


def test_a_slow_answer_under_sim_time_is_waited_for(ros_context):
    # The other half: on a loaded host an answer took longer than 0.9 of a 50 ms period,
    # the poll counted a timeout, the bridge paired the served sample's truth with a stamp
    # that had no raw sample. Under sim time the driver waits read_timeout_s in full.
    with ZstarEmulator(synthetic_recording(n=200)) as emu:
        h = SimClockHarness(ros_context, emu.port_path, read_timeout_s=1.0)
        try:
            assert h.spin_until(lambda: h.driver.connected, 5.0)
            emu.delay_answers(1, 0.2)
            assert h.set_clock(T0_NS)
            assert h.spin_until(lambda: len(h.raw) == 1, 3.0)
        finally:
            h.stop()
    assert h.raw == [T0_NS]
    assert h.driver.counters['timeouts'] == 0 and h.driver.counters['late_frames'] == 0


def test_bag_check_fails_loudly_on_a_bad_recording(tmp_path):
    # The check that every recorded bag passes: it must catch what the glitch did.
    from accel_selfcal.bag import write_recording
    source = simulate('rotational', seed=make_bags.SEED, duration=20.0)
    bad = simulate('rotational', seed=make_bags.SEED, duration=20.0)
    bad.t_ns = T0_NS + np.arange(len(bad), dtype=np.int64) * PERIOD_NS
    bad.t_ns[100] = bad.t_ns[99] + 1                  # the 1 ns stamp
    write_recording(tmp_path / 'bad', bad)
    with pytest.raises(make_bags.BagCheckError, match='off the 20 Hz grid'):
        make_bags.check_recorded(tmp_path / 'bad', source)
