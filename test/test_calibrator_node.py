"""CalibratorNode in-process: equivalence with the core, tuning, persistence, bad input.

Launch-free: the node under test and a peer node (publisher, subscribers, parameter
client) share one executor on the private ``ros_context``; every wait is bounded and
waits on a condition, never on a sleep.
"""
import json
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
from accel_selfcal.ros.calibrator_node import (CalibratorNode, DROP_KINDS, make_executor,
                                               parameter_specs)
from accel_selfcal.ros.conversions import calibrated_qos, LATCHED_QOS, make_imu, RAW_QOS
from spinning import wait_for

pytestmark = pytest.mark.ros

PERIOD_NS = 50_000_000  # 20 Hz, the node's default expected rate
W = 10
S = 0.6


def counts_stream(n, seed=0):
    """Return (n, 3) uint8-valued floats: still and moving stretches in several poses."""
    rng = np.random.default_rng(seed)
    poses = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    g = np.empty((n, 3))
    seg = 60
    for start in range(0, n, seg):
        k = start // seg
        pose = poses[k % len(poses)]
        part = np.tile(pose, (min(seg, n - start), 1))
        if k % 2:  # moving: a 2 Hz gait-like swing
            t = np.arange(part.shape[0]) / 20.0
            part = part + 0.5 * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.array([1, 0.5, 0.8])
        g[start:start + part.shape[0]] = part
    g += rng.normal(0, 0.02, g.shape)
    return np.clip(np.round(np.array([131.0, 126.0, 132.0]) + 23.0 * g), 0, 255)


def base_overrides(tmp_path, **extra):
    # active_per_sample: most tests compare every sample's flag with the core's (the old
    # per-sample form); test_activity_on_change_and_per_window checks the default form
    values = {'window_size': W, 'threshold': S, 'warmup_windows': 2, 'save_period_s': 0.0,
              'state_file': str(tmp_path / 'state.json'), 'active_per_sample': True}
    values.update(extra)
    return [Parameter(k, value=v) for k, v in values.items()]


def reference_config(**changes):
    cfg = dict(window_size=W, threshold=S, warmup_windows=2)
    cfg.update(changes)
    return PipelineConfig(**cfg)


class Harness:
    """The node under test plus a peer node on one executor."""

    def __init__(self, ctx, overrides):
        self.ctx = ctx
        self.closed = False
        self.node = CalibratorNode(context=ctx, parameter_overrides=overrides)
        self.peer = rclpy.create_node('peer', context=ctx)
        self.pub = self.peer.create_publisher(Imu, 'accel/raw', RAW_QOS)
        self.factory_pub = self.peer.create_publisher(Float64MultiArray,
                                                      'accel/factory_calibration', LATCHED_QOS)
        self.cal, self.active, self.diag, self.maps, self.windows = [], [], [], [], []
        self.peer.create_subscription(Vector3Stamped, 'accel/activity_window',
                                      self.windows.append, 100)
        self.peer.create_subscription(Imu, 'accel/calibrated', self.cal.append,
                                      calibrated_qos())
        # per sample: reliable, volatile; else on change, transient local (the first, the
        # state at start, was published before this subscriber existed)
        flag_qos = calibrated_qos() if self.node._per_sample else QoSProfile(
            depth=200, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.peer.create_subscription(Bool, 'accel/active', self.active.append, flag_qos)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, 10)
        self.peer.create_subscription(Float64MultiArray, 'accel/calibration', self.maps.append,
                                      LATCHED_QOS)
        self.executor = make_executor(ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.wait(lambda: self.pub.get_subscription_count() > 0
                  and self.node._pub_active.get_subscription_count() > 0, what='discovery')

    def wait(self, cond, timeout=10.0, what='condition'):
        wait_for(self.executor, cond, timeout, what)

    def call(self, client, request):
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(request)
        self.wait(future.done, what='service answer')
        return future.result()

    def feed(self, raw, t_ns, frames=None):
        """Publish samples in lockstep with the node (one in flight), then drain outputs."""
        for i in range(len(raw)):
            before = self.node.counters()['received']
            frame = 'accel_link' if frames is None else frames[i]
            self.pub.publish(make_imu(int(t_ns[i]), frame, raw[i]))
            self.wait(lambda: self.node.counters()['received'] > before, what=f'sample {i}')
        published = self.node.counters()['published']
        flags = published if self.node._per_sample else 0
        self.wait(lambda: len(self.active) >= flags and len(self.cal) >= published,
                  what='outputs')

    def outputs(self):
        g = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                       m.linear_acceleration.z] for m in self.cal]).reshape(-1, 3)
        return g, np.array([m.data for m in self.active], dtype=bool)

    def set_params(self, *params):
        client = self.peer.create_client(SetParameters, '/accel_calibrator/set_parameters')
        req = SetParameters.Request(parameters=list(params))
        return self.call(client, req).results

    def get_param(self, name):
        client = self.peer.create_client(GetParameters, '/accel_calibrator/get_parameters')
        return self.call(client, GetParameters.Request(names=[name])).values[0]

    def close(self):
        if self.closed:
            return
        self.closed = True
        self.executor.remove_node(self.node)
        self.executor.remove_node(self.peer)
        self.node.destroy_node()
        self.peer.destroy_node()
        self.executor.shutdown()


@pytest.fixture
def harness_factory(ros_context):
    made = []

    def make(overrides):
        h = Harness(ros_context, overrides)
        made.append(h)
        return h
    yield make
    for h in made:
        h.close()


def stamps(n, start=1_000_000_000):
    return start + PERIOD_NS * np.arange(n, dtype=np.int64)


def int_param(name, value):
    return ParameterMsg(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_INTEGER, integer_value=value))


def double_param(name, value):
    return ParameterMsg(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=value))


def string_param(name, value):
    return ParameterMsg(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=value))


def test_published_equals_core_pipeline(harness_factory, tmp_path):
    raw = counts_stream(480)  # two rounds of the four poses: enough for a gravity fit
    h = harness_factory(base_overrides(tmp_path))
    h.feed(raw, stamps(len(raw)))
    g, active = h.outputs()
    ref_g, ref_active = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0)) \
        .process(raw)
    assert g.shape == ref_g.shape
    np.testing.assert_allclose(g, ref_g, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(active, ref_active)
    assert active.any() and not active.all()
    # Headers pass through unchanged; REP-145 markers set.
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in h.cal] == \
        stamps(len(raw)).tolist()
    assert h.cal[0].orientation_covariance[0] == -1.0
    # The learned map differs from the prior by now, and is on the latched topic.
    h.wait(lambda: h.maps and list(h.maps[-1].data) != list(
        CalibrationMap.nominal(4.0).offset) + list(CalibrationMap.nominal(4.0).sensitivity),
        what='latched calibration')


def test_activity_on_change_and_per_window(harness_factory, tmp_path):
    """The default accel/active (on change, latched) and accel/activity_window."""
    raw = counts_stream(480)
    t = stamps(len(raw))
    h = harness_factory(base_overrides(tmp_path, active_per_sample=False))
    h.feed(raw, t)
    _, ref_active = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0)) \
        .process(raw)
    h.wait(lambda: len(h.windows) >= len(raw) // W, what='windows')
    ends = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in h.windows])
    verdict = np.array([m.vector.x for m in h.windows]) == 1.0
    assert len(h.windows) == len(raw) // W
    np.testing.assert_array_equal(ends, t[W - 1::W])          # stamped by its last sample
    for m in h.windows:                                         # the span of W samples
        assert m.vector.z == pytest.approx((W - 1) * (t[1] - t[0]) / 1e9)
        assert (m.vector.y >= S) == (m.vector.x == 1.0)         # score against s
        assert m.header.frame_id == 'accel_link'
    # per-sample flags rebuilt from the windows by stamp (what message_filters pairs)
    k = np.searchsorted(ends, t, side='right') - 1
    rebuilt = np.where(k >= 0, verdict[np.maximum(k, 0)], False)
    np.testing.assert_array_equal(rebuilt, ref_active)
    # accel/active: the state at start, then each change, nothing else
    changes = [bool(ref_active[0])] + [bool(b) for a, b in zip(ref_active, ref_active[1:])
                                       if a != b]
    if changes[0]:
        changes.insert(0, False)
    assert list(h.node.active_changes) == changes
    # what a subscriber gets: changes only (depth 1: a busy reader may miss one between
    # two, never the present state), ending with the present state
    h.wait(lambda: h.active and h.active[-1].data == changes[-1], what='flag changes')
    got = [m.data for m in h.active]
    assert all(a != b for a, b in zip(got, got[1:])) and len(got) <= len(changes)
    # a late subscriber gets the present state (transient local, depth 1)
    late = []
    h.peer.create_subscription(Bool, 'accel/active', late.append, LATCHED_QOS)
    h.wait(lambda: late, what='latched flag')
    assert [m.data for m in late] == [bool(ref_active[-1])]


def test_output_units_m_s2(harness_factory, tmp_path):
    raw = counts_stream(60)
    h = harness_factory(base_overrides(tmp_path, output_units='m/s^2'))
    h.feed(raw, stamps(len(raw)))
    g, _ = h.outputs()
    ref_g, _ = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0)).process(raw)
    np.testing.assert_allclose(g, ref_g * 9.80665, rtol=1e-12)


def test_runtime_tuning_through_parameter_services(harness_factory, tmp_path):
    raw = counts_stream(480, seed=1)
    t = stamps(len(raw))
    h = harness_factory(base_overrides(tmp_path))
    cut = 235  # mid-window: the change applies from the next window
    h.feed(raw[:cut], t[:cut])
    results = h.set_params(int_param('window_size', 16), double_param('threshold', 0.9))
    assert all(r.successful for r in results), [r.reason for r in results]
    h.feed(raw[cut:], t[cut:])
    _, active = h.outputs()

    ref = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0))
    _, a1 = ref.process(raw[:cut])
    ref.set_window_size(16)
    ref.set_threshold(0.9)
    _, a2 = ref.process(raw[cut:])
    np.testing.assert_array_equal(active, np.concatenate([a1, a2]))
    untuned = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0))
    _, a_old = untuned.process(raw)
    assert not np.array_equal(active[cut:], a_old[cut:]), 'the tuning changed nothing'
    np.testing.assert_array_equal(active[:cut], a_old[:cut])
    assert h.get_param('window_size').integer_value == 16


@pytest.mark.parametrize('param, expect', [
    (string_param('window_size', 'big'), 'type'),
    (double_param('window_size', 12.0), 'type'),
    (int_param('window_size', 1), 'range'),
    (int_param('window_size', -5), 'range'),
    (double_param('threshold', -0.5), 'range'),
    (double_param('threshold', float('nan')), ''),
    (int_param('threshold', 1), 'type'),
    (string_param('method', 'magic'), 'gietzelt2008'),
    (string_param('output_units', 'm/s^2'), 'read-only'),
])
def test_invalid_values_refused_and_old_value_stays(harness_factory, tmp_path, param, expect):
    h = harness_factory(base_overrides(tmp_path))
    before = {name: h.node.get_parameter(name).value
              for name in ('window_size', 'threshold', 'method', 'output_units')}
    (result,) = h.set_params(param)
    assert not result.successful
    assert result.reason and expect.lower() in result.reason.lower(), result.reason
    after = {name: h.node.get_parameter(name).value for name in before}
    assert after == before
    assert h.node._config.window_size == W and h.node._config.threshold == S
    # The node still answers with the old flags afterwards.
    raw = counts_stream(40)
    h.feed(raw, stamps(40))
    _, active = h.outputs()
    _, ref = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0)).process(raw)
    np.testing.assert_array_equal(active, ref)


def test_method_switch_keeps_learning(harness_factory, tmp_path):
    raw = counts_stream(300, seed=2)
    t = stamps(len(raw))
    h = harness_factory(base_overrides(tmp_path, method='gietzelt2008'))
    h.feed(raw[:150], t[:150])
    (res,) = h.set_params(string_param('method', 'gravity'))
    assert res.successful, res.reason
    h.feed(raw[150:], t[150:])
    g, _ = h.outputs()
    ref = StreamingPipeline(reference_config(method='gietzelt2008'),
                            CalibrationMap.nominal(4.0))
    g1, _ = ref.process(raw[:150])
    ref.set_method('gravity')
    g2, _ = ref.process(raw[150:])
    np.testing.assert_allclose(g, np.concatenate([g1, g2]), rtol=0, atol=1e-12)


def test_restart_with_state_file_continues(harness_factory, tmp_path):
    raw = counts_stream(400, seed=3)
    t = stamps(len(raw))
    h1 = harness_factory(base_overrides(tmp_path))
    h1.feed(raw[:200], t[:200])
    g1, a1 = h1.outputs()
    h1.close()  # destroy_node saves
    state = tmp_path / 'state.json'
    assert json.loads(state.read_text())['payload']['pipeline']
    h2 = harness_factory(base_overrides(tmp_path))
    h2.feed(raw[200:], t[200:])
    g2, a2 = h2.outputs()
    ref_g, ref_a = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0)) \
        .process(raw)
    np.testing.assert_allclose(np.concatenate([g1, g2]), ref_g, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.concatenate([a1, a2]), ref_a)
    fresh_g, _ = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0)) \
        .process(raw[200:])
    assert not np.allclose(g2, fresh_g), 'the restart started over'


def test_corrupt_state_file_survived(harness_factory, tmp_path):
    state = tmp_path / 'state.json'
    state.write_text('{"format": "accel_selfcal/calibrator_state", "version": 1, "payl')
    raw = counts_stream(120)
    h = harness_factory(base_overrides(tmp_path))
    assert list(tmp_path.glob('state.json.corrupt-*'))
    h.feed(raw, stamps(len(raw)))
    g, _ = h.outputs()
    ref_g, _ = StreamingPipeline(reference_config(), CalibrationMap.nominal(4.0)).process(raw)
    np.testing.assert_allclose(g, ref_g, rtol=0, atol=1e-12)
    # Incompatible (a valid envelope holding a state the pipeline rejects) is survived too.
    h.close()
    payload = json.loads(state.read_text())
    payload['payload']['pipeline'] = {'format': 'something else'}
    state.write_text(json.dumps(payload))
    h2 = harness_factory(base_overrides(tmp_path))
    assert len(list(tmp_path.glob('state.json.corrupt-*'))) == 2
    h2.feed(raw[:20], stamps(20))
    assert h2.node.counters()['published'] == 20


@pytest.mark.parametrize('path, value', [
    (('detector', 'window_size'), 10 ** 12),   # would allocate a terabyte window
    (('detector', 'm'), 1e308 * 10),           # inf after JSON: not a valid deviation
])
def test_state_with_absurd_numbers_is_moved_aside(harness_factory, tmp_path, path, value):
    raw = counts_stream(120)
    h = harness_factory(base_overrides(tmp_path))
    h.feed(raw, stamps(len(raw)))
    h.close()  # saves a real state
    state = tmp_path / 'state.json'
    payload = json.loads(state.read_text())
    node = payload['payload']['pipeline']
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    state.write_text(json.dumps(payload))
    h2 = harness_factory(base_overrides(tmp_path))   # must start, not raise
    assert list(tmp_path.glob('state.json.corrupt-*'))
    h2.feed(raw[:20], stamps(20))
    assert h2.node.counters()['published'] == 20


def test_save_and_reset_services(harness_factory, tmp_path):
    raw = counts_stream(480)  # two rounds of the four poses: enough for a gravity fit
    h = harness_factory(base_overrides(tmp_path))
    h.feed(raw, stamps(len(raw)))
    save = h.peer.create_client(Trigger, '/accel_calibrator/save_calibration')
    reset = h.peer.create_client(Trigger, '/accel_calibrator/reset_calibration')
    res = h.call(save, Trigger.Request())
    assert res.success and 'state.json' in res.message
    learned = h.node.calibration
    assert learned is h.node._pipeline.calibration
    assert learned.offset.tolist() != CalibrationMap.nominal(4.0).offset.tolist()
    res = h.call(reset, Trigger.Request())
    assert res.success
    assert h.node._pipeline.calibration.offset.tolist() == \
        CalibrationMap.nominal(4.0).offset.tolist()
    saved = json.loads((tmp_path / 'state.json').read_text())['payload']['pipeline']
    assert saved == h.node._pipeline.get_state()


def test_params_prior_and_factory_prior(harness_factory, tmp_path):
    prior = CalibrationMap([130.0, 126.0, 131.0], [23.5, 22.5, 24.0])
    h = harness_factory(base_overrides(tmp_path, prior_offset=prior.offset.tolist(),
                                       prior_sensitivity=prior.sensitivity.tolist()))
    raw = counts_stream(8)  # before any window closes: the prior is published
    h.feed(raw, stamps(8))
    g, _ = h.outputs()
    np.testing.assert_allclose(g, prior.apply(raw), atol=1e-12)
    h.close()

    h2 = harness_factory(base_overrides(tmp_path / 'b'))
    msg = Float64MultiArray(data=[127.0, 129.0, 125.0, 23.0, 24.0, 22.0])
    h2.factory_pub.publish(msg)
    h2.wait(lambda: h2.node.prior[1] == 'factory', what='factory calibration')
    h2.feed(raw, stamps(8))
    g, _ = h2.outputs()
    np.testing.assert_allclose(g, CalibrationMap.from_factory(
        [127.0, 129.0, 125.0], [150.0, 153.0, 147.0]).apply(raw), atol=1e-12)


def test_bad_input_counted_never_published(harness_factory, tmp_path):
    rng = np.random.default_rng(7)
    good = counts_stream(300, seed=4)
    t = stamps(len(good)).tolist()
    rows, times, frames, expect = [], [], [], dict.fromkeys(DROP_KINDS, 0)
    good_rows = []
    last = None
    for i in range(len(good)):
        kind = rng.choice(['ok'] * 6 + ['nan', 'inf', 'range', 'frame', 'repeat', 'back'])
        if kind == 'ok' or last is None:
            good_rows.append(len(rows))
            rows.append(good[i])
            times.append(t[i])
            frames.append('accel_link')
            last = t[i]
            continue
        bad = good[i].copy()
        when, frame = t[i], 'accel_link'
        if kind == 'nan':
            bad[rng.integers(3)] = math.nan
            expect['non_finite'] += 1
        elif kind == 'inf':
            bad[rng.integers(3)] = -math.inf
            expect['non_finite'] += 1
        elif kind == 'range':
            bad[rng.integers(3)] = rng.choice([-1.0, 256.0, 1e9])
            expect['out_of_range'] += 1
        elif kind == 'frame':
            frame = 'other_link'
            expect['frame_id'] += 1
        elif kind == 'repeat':
            when = last
            expect['repeated_stamp'] += 1
        else:
            when = last - PERIOD_NS // 2
            expect['backwards_stamp'] += 1
        rows.append(bad)
        times.append(when)
        frames.append(frame)
    # Two gaps: counted, windows reset, samples kept.
    gap_at = [good_rows[len(good_rows) // 3], good_rows[2 * len(good_rows) // 3]]
    times = np.array(times, dtype=np.int64)
    for k in gap_at:
        times[k:] += 10 * PERIOD_NS
    # A gap is judged on the accepted stream: a run of dropped samples makes one too.
    kept = np.array(times)[good_rows]
    expect_gap = int(np.sum(np.diff(kept) > 5 * PERIOD_NS))
    assert expect_gap >= 2
    h = harness_factory(base_overrides(tmp_path))
    h.feed(np.array(rows), times, frames)
    g, active = h.outputs()
    counts = h.node.counters()
    for kind in DROP_KINDS:
        assert counts[kind] == expect[kind], kind
    assert counts['gap'] == expect_gap
    assert counts['received'] == len(rows)
    assert counts['published'] == len(rows) - sum(expect.values()) == len(g) == len(active)
    assert np.all(np.isfinite(g))
    assert all(m.header.frame_id == 'accel_link' for m in h.cal)
    # Diagnostics report the counters.
    h.wait(lambda: any(s.name.endswith('input') for a in h.diag for s in a.status),
           timeout=5.0, what='diagnostics')
    status = [s for a in h.diag for s in a.status if s.name.endswith('input')][-1]
    values = {kv.key: kv.value for kv in status.values}
    assert int(values['non_finite']) == expect['non_finite']
    assert status.hardware_id == '/accel/raw frame accel_link'
    cal = [s for a in h.diag for s in a.status if s.name == 'accel_calibrator: calibration'][-1]
    cal_values = {kv.key: kv.value for kv in cal.values}
    for key in ('offset', 'sensitivity', 'method', 'past_warmup', 'active_windows',
                'passive_windows', 'gravity_quality.error_after_g'):
        assert key in cal_values, key


def test_malformed_bytes_counted(harness_factory, tmp_path):
    from rclpy.serialization import serialize_message
    h = harness_factory(base_overrides(tmp_path))
    good = serialize_message(make_imu(10**9, 'accel_link', (128.0, 128.0, 151.0)))
    bad = [good[:40], good[:-8], good + b'\x00' * 8, b'\x00\x01\x00\x00' + b'\xff' * 400]
    for i, data in enumerate(bad):
        h.pub.publish(data)
        h.wait(lambda: h.node.counters()['received'] > i, what=f'malformed {i}')
    assert h.node.counters()['malformed'] == len(bad)
    h.feed(counts_stream(5), stamps(5, start=2 * 10**9))
    assert h.node.counters()['published'] == 5
    assert np.all(np.isfinite(h.outputs()[0]))


def test_input_covariance_carried_into_output_units(harness_factory, tmp_path):
    h = harness_factory(base_overrides(tmp_path, output_units='m/s^2'))
    cov = np.diag([4.0, 9.0, 1.0]).reshape(-1).tolist()
    before = h.node.counters()['received']
    h.pub.publish(make_imu(10**9, 'accel_link', (128.0, 128.0, 151.0), covariance=cov))
    h.wait(lambda: len(h.cal) == 1 and h.node.counters()['received'] > before)
    sens = CalibrationMap.nominal(4.0).sensitivity
    carried = np.diag([4.0, 9.0, 1.0]) * np.outer(9.80665 / sens, 9.80665 / sens)
    # plus the calibration's own covariance (the prior's spread during warm-up)
    own = h.node._pipeline.output_covariance() * 9.80665 ** 2
    np.testing.assert_allclose(np.array(h.cal[0].linear_acceleration_covariance).reshape(3, 3),
                               carried + own, rtol=1e-12)
    assert h.cal[0].angular_velocity_covariance[0] == -1.0


def _big_endian(le):
    """Re-encode a little-endian Imu CDR message as big-endian CDR (same values)."""
    import struct
    sec, nanosec, flen = struct.unpack_from('<iII', le, 4)
    tail = struct.unpack_from('<37d', le, len(le) - 37 * 8)
    return (b'\x00\x00\x00\x00' + struct.pack('>iII', sec, nanosec, flen)
            + le[16:len(le) - 37 * 8] + struct.pack('>37d', *tail))


def test_per_message_caches_follow_each_message(harness_factory, tmp_path):
    """The layout and covariance caches: a change of covariance or byte order is seen."""
    from rclpy.serialization import serialize_message
    h = harness_factory(base_overrides(tmp_path, output_units='m/s^2'))
    sens = CalibrationMap.nominal(4.0).sensitivity
    inv = 9.80665 / sens
    covs = [np.diag([4.0, 9.0, 1.0]), np.zeros((3, 3)), np.diag([1.0, 1.0, 16.0]),
            np.diag([4.0, 9.0, 1.0])]
    sent = []
    for i, cov in enumerate(covs * 2):
        le = serialize_message(make_imu((i + 1) * PERIOD_NS, 'accel_link',
                                        (120.0 + i, 128.0, 151.0),
                                        covariance=cov.reshape(-1).tolist()))
        sent.append(le if i < len(covs) else _big_endian(le))
    for i, data in enumerate(sent):
        h.pub.publish(data)
        h.wait(lambda: len(h.cal) > i, what=f'message {i}')
    own = h.node._pipeline.output_covariance() * 9.80665 ** 2
    for i, msg in enumerate(h.cal):
        cov = covs[i % len(covs)]
        np.testing.assert_allclose(np.array(msg.linear_acceleration_covariance).reshape(3, 3),
                                   cov * np.outer(inv, inv) + own, rtol=1e-12)
        assert msg.linear_acceleration.x == pytest.approx(
            (120.0 + i - 128.0) / sens[0] * 9.80665, rel=1e-12)
    assert h.node.counters()['malformed'] == 0


def test_a_dropped_sample_never_locks_the_frame(harness_factory, tmp_path):
    """With no frame_id parameter the first sample that passes locks it, not a bad one."""
    h = harness_factory(base_overrides(tmp_path))
    raw = np.array([[np.nan, 128.0, 151.0], [300.0, 128.0, 151.0], [128.0, 128.0, 151.0],
                    [128.0, 128.0, 151.0], [128.0, 128.0, 151.0]])
    frames = ['stray_link', 'stray_link', 'accel_link', 'stray_link', 'accel_link']
    h.feed(raw, stamps(len(raw)), frames)
    counts = h.node.counters()
    assert (counts['non_finite'], counts['out_of_range'], counts['frame_id']) == (1, 1, 1)
    assert [m.header.frame_id for m in h.cal] == ['accel_link', 'accel_link']


def test_covariance_is_published_from_the_posterior(harness_factory, tmp_path):
    """An unknown (all-zero) input covariance gets the calibration's: finite, positive."""
    h = harness_factory(base_overrides(tmp_path))
    raw = counts_stream(400, seed=5)
    h.feed(raw, stamps(len(raw)))
    first = np.array(h.cal[0].linear_acceleration_covariance).reshape(3, 3)
    last = np.array(h.cal[-1].linear_acceleration_covariance).reshape(3, 3)
    for cov in (first, last):
        assert np.all(np.isfinite(cov)) and np.allclose(cov, cov.T)
        assert np.all(np.linalg.eigvalsh(cov) > 0)
    # it is the pipeline's covariance of the map in force, in g^2 here
    np.testing.assert_allclose(last, h.node._pipeline.output_covariance(), rtol=1e-12)
    # and the diagnostics carry the posterior sd of every parameter
    h.wait(lambda: any(any(kv.key == 'offset_sd_g' for kv in st.values)
                       for arr in h.diag for st in arr.status), timeout=5.0,
           what='sd diagnostics')


def test_bad_start_parameters_raise(ros_context, tmp_path):
    with pytest.raises(ValueError, match='prior'):
        CalibratorNode(context=ros_context, parameter_overrides=base_overrides(
            tmp_path, prior_offset=[128.0, 128.0, 128.0]))
    with pytest.raises(ValueError, match='input_min'):
        CalibratorNode(context=ros_context, parameter_overrides=base_overrides(
            tmp_path, input_min=10.0, input_max=5.0))


def test_yaml_defaults_match_the_declared_ones():
    import pathlib
    import yaml
    path = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'calibrator.yaml'
    doc = yaml.safe_load(path.read_text())
    values = doc['/**']['ros__parameters']
    specs = {s.name: s for s in parameter_specs()}
    for name, value in values.items():
        assert name in specs, name
        assert type(value) is type(specs[name].default), name
        assert value == specs[name].default, name
    missing = {n for n, s in specs.items() if s.default is not None} - set(values)
    assert not missing


def test_main_loads_params_file_and_saves_at_sigint(tmp_path):
    import os
    import pathlib
    import signal
    import subprocess
    import sys
    repo = pathlib.Path(__file__).resolve().parents[1]
    code = 'import sys; from accel_selfcal.ros.calibrator_node import main; sys.exit(main())'
    env = dict(os.environ, ROS_HOME=str(tmp_path / 'ros_home'), PYTHONUNBUFFERED='1')
    bad = subprocess.run([sys.executable, '-c', code, '--ros-args', '-p', 'threshold:=-1.0'],
                         env=env, cwd=repo, capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2 and 'threshold' in bad.stderr
    proc = subprocess.Popen(
        [sys.executable, '-c', code, '--ros-args', '--params-file',
         str(repo / 'config' / 'calibrator.yaml'), '-p', 'window_size:=30'],
        env=env, cwd=repo, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20
        lines = []
        while not lines or 'REP-145' not in lines[-1]:  # the constructor's last log line
            assert time.monotonic() < deadline, 'the node did not start'
            lines.append(proc.stderr.readline())
            assert lines[-1] or proc.poll() is None, 'the node exited'
        assert any('window 30' in line for line in lines)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    state = tmp_path / 'ros_home' / 'accel_selfcal' / 'accel_calibrator_state.json'
    assert json.loads(state.read_text())['payload']['config']['window_size'] == 30
