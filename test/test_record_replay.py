"""record and replay: the Recorder node and the replay engine, in-process, bounded waits.

The recorder records topics a peer node publishes (relative, latched, and one whose type
only the graph knows) and the bag is read back. The replay runs a short simulated bag
through the real CalibratorNode and the output is checked message by message against
the core's StreamingPipeline on the same raw input.
"""
import json
import math
import os
import signal
import struct
import subprocess
import sys

import numpy as np
import pytest
import rclpy
import rclpy.duration
import rclpy.time
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64, Float64MultiArray, String

from accel_selfcal import cli
from accel_selfcal.bag import read_metadata_records, read_recording, schema, write_recording
from accel_selfcal.bag.writer import typestore
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
from accel_selfcal.ros.calibrator_node import make_executor
from accel_selfcal.ros.conversions import calibrated_qos, LATCHED_QOS, make_imu, RAW_QOS
from accel_selfcal.ros.recorder import header_stamp_ns, open_bag_writer, Recorder
from accel_selfcal.ros.replayer import (calibrator_parameters, parse_overrides, replay_bag,
                                        ReplayError)
from accel_selfcal.sim.scenarios import simulate
from spinning import wait_for

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PERIOD_NS = 50_000_000
T0_NS = 1_000_000_000


def read_bag(path):
    """Return {topic: (msgtype, [(bag time, bytes)])} of a bag, in file order."""
    out = {}
    with AnyReader([path], default_typestore=typestore()) as reader:
        for conn, stamp, data in reader.messages():
            out.setdefault(conn.topic, (conn.msgtype, []))[1].append((stamp, bytes(data)))
    return out


# -- -p parsing ---------------------------------------------------------------------------
def test_overrides_are_read_as_yaml_and_typed_by_the_calibrator_specs():
    values = parse_overrides(['window_size:=25', 'threshold:=1', 'method:=gravity',
                              'prior_offset:=[128, 127.5, 131]'])
    assert values == {'window_size': 25, 'threshold': 1, 'method': 'gravity',
                      'prior_offset': [128, 127.5, 131]}
    params = {p.name: p for p in calibrator_parameters(values)}
    assert params['threshold'].value == 1.0 and isinstance(params['threshold'].value, float)
    assert params['prior_offset'].value == [128.0, 127.5, 131.0]
    assert params['window_size'].value == 25


@pytest.mark.parametrize('item', ['window_size=25', ':=3', 'threshold:=[1, 2'])
def test_bad_override_syntax_is_refused(item):
    with pytest.raises(ReplayError):
        parse_overrides([item])


def test_unknown_or_mistyped_parameter_is_refused():
    with pytest.raises(ReplayError, match='unknown'):
        calibrator_parameters({'windowsize': 3})
    with pytest.raises(ReplayError):
        calibrator_parameters({'window_size': 'wide'})


# -- record -------------------------------------------------------------------------------
def test_recorder_records_live_topics_with_types_and_stamps(ros_context, tmp_path):
    ns = '/rec'
    peer = rclpy.create_node('peer', namespace=ns, context=ros_context)
    raw_pub = peer.create_publisher(Imu, 'accel/raw', RAW_QOS)
    factory_pub = peer.create_publisher(Float64MultiArray, 'accel/factory_calibration',
                                        LATCHED_QOS)
    label_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
    label_pub = peer.create_publisher(String, '/activity/label', label_qos)
    extra_pub = peer.create_publisher(Float64, 'extra/temperature', 10)
    # Latched before the recorder exists: it must still be caught.
    factory_pub.publish(Float64MultiArray(data=[128.0, 127.0, 131.0, 23.0, 24.0, 22.0]))
    label_pub.publish(String(data='stand'))

    bag = tmp_path / 'rec'
    recorder = Recorder(bag, topics=['accel/raw', 'accel/factory_calibration',
                                     '/activity/label', 'extra/temperature'],
                        context=ros_context, namespace=ns)
    executor = make_executor(ros_context)
    executor.add_node(recorder)
    executor.add_node(peer)
    try:
        wait_for(executor, lambda: len(recorder.subscribed()) == 4
                 and raw_pub.get_subscription_count() > 0
                 and extra_pub.get_subscription_count() > 0, what='subscriptions')
        wait_for(executor, lambda: recorder.counts()[f'{ns}/accel/factory_calibration'] == 1
                 and recorder.counts()['/activity/label'] == 1, what='latched messages')
        n = 60
        raw = np.column_stack([np.arange(n) % 256, np.full(n, 127.0), np.full(n, 150.0)])
        # Stamped like a live driver: by the same (wall) clock the recorder's receipt
        # times come from, so the label (bag time = receipt) precedes the samples.
        start = recorder.get_clock().now().nanoseconds
        stamps = start + PERIOD_NS * np.arange(n)
        for i in range(n):
            raw_pub.publish(make_imu(int(stamps[i]), 'accel_link', raw[i]))
            extra_pub.publish(Float64(data=float(i)))
            if i % 4 == 3:  # the publisher's best-effort depth is 5: let the reader keep up
                wait_for(executor, lambda: recorder.counts()[f'{ns}/accel/raw'] > i - 2,
                         what='raw messages')
        wait_for(executor, lambda: recorder.counts()[f'{ns}/accel/raw'] == n
                 and recorder.counts()[f'{ns}/extra/temperature'] == n, what='all messages')
        summary = recorder.close()
    finally:
        executor.remove_node(recorder)
        executor.remove_node(peer)
        recorder.destroy_node()
        peer.destroy_node()
        executor.shutdown()

    assert summary['messages'] == 2 * n + 2
    assert summary['topics'][f'{ns}/extra/temperature']['type'] == 'std_msgs/msg/Float64'
    got = read_bag(bag)
    assert got[f'{ns}/accel/raw'][0] == schema.IMU_TYPE
    assert got[f'{ns}/accel/factory_calibration'][0] == schema.FLOAT64_ARRAY_TYPE
    assert got['/activity/label'][0] == schema.STRING_TYPE
    assert got[f'{ns}/extra/temperature'][0] == 'std_msgs/msg/Float64'
    imu = got[f'{ns}/accel/raw'][1]
    # Imu at their header stamp: exactly the stamps published, in order.
    assert [t for t, _ in imu] == stamps.tolist()
    assert [header_stamp_ns(d) for _, d in imu] == stamps.tolist()
    store = typestore()
    temps = [store.deserialize_cdr(d, 'std_msgs/msg/Float64').data
             for _, d in got[f'{ns}/extra/temperature'][1]]
    assert temps == [float(i) for i in range(n)]
    rec = read_recording(bag)  # the package's own reader takes it too
    np.testing.assert_array_equal(rec.t_ns, stamps)
    np.testing.assert_array_equal(rec.raw, raw)
    assert rec.factory is not None and rec.factory.offset.tolist() == [128.0, 127.0, 131.0]
    assert set(rec.labels) == {'stand'}


def test_recorder_stamps_receipt_by_the_sim_clock(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    peer = rclpy.create_node('sim_peer', context=ros_context)
    clock_pub = peer.create_publisher(Clock, '/clock', 10)
    imu_pub = peer.create_publisher(Imu, '/sim/accel/raw', calibrated_qos())
    text_pub = peer.create_publisher(String, '/sim/note', calibrated_qos())
    bag = tmp_path / 'sim'
    recorder = Recorder(bag, topics=['/sim/accel/raw', '/sim/note'], header_stamps=False,
                        context=ros_context,
                        parameter_overrides=[Parameter('use_sim_time', value=True)])
    executor = make_executor(ros_context)
    executor.add_node(recorder)
    executor.add_node(peer)
    sim_ns = 42 * 1_000_000_000
    try:
        wait_for(executor, lambda: imu_pub.get_subscription_count() > 0
                 and text_pub.get_subscription_count() > 0
                 and clock_pub.get_subscription_count() > 0, what='subscriptions')
        clock_pub.publish(Clock(clock=rclpy.time.Time(nanoseconds=sim_ns).to_msg()))
        wait_for(executor, lambda: recorder.get_clock().now().nanoseconds == sim_ns,
                 what='the sim clock')
        imu_pub.publish(make_imu(7 * 1_000_000_000, 'accel_link', (1.0, 2.0, 3.0)))
        text_pub.publish(String(data='hello'))
        wait_for(executor, lambda: sum(recorder.counts().values()) == 2, what='messages')
        recorder.close()
    finally:
        executor.remove_node(recorder)
        executor.remove_node(peer)
        recorder.destroy_node()
        peer.destroy_node()
        executor.shutdown()
    got = read_bag(bag)
    # --receipt-stamps: the Imu too is stored at receipt on the sim clock, not at 7 s.
    assert [t for t, _ in got['/sim/accel/raw'][1]] == [sim_ns]
    assert [t for t, _ in got['/sim/note'][1]] == [sim_ns]


def test_recorder_refuses_an_existing_bag(ros_context, tmp_path):
    (tmp_path / 'there').mkdir()
    with pytest.raises(ValueError, match='exists|cannot create'):
        Recorder(tmp_path / 'there', context=ros_context)
    with pytest.raises(ValueError, match='invalid topic'):
        Recorder(tmp_path / 'new', topics=['not a topic!'], context=ros_context)
    assert not (tmp_path / 'new').exists()


def test_record_command_stops_cleanly_on_sigint(ros_context, tmp_path):
    bag = tmp_path / 'cli_rec'
    proc = subprocess.Popen([sys.executable, '-m', 'accel_selfcal', 'record', '--out', str(bag),
                             '--topics', '/clirec/accel/raw', '--json'],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    peer = rclpy.create_node('cli_peer', context=ros_context)
    pub = peer.create_publisher(Imu, '/clirec/accel/raw', calibrated_qos())
    executor = make_executor(ros_context)
    executor.add_node(peer)
    try:
        wait_for(executor, lambda: pub.get_subscription_count() > 0, timeout=20.0,
                 what='the record command to subscribe')
        for i in range(20):
            pub.publish(make_imu(T0_NS + PERIOD_NS * i, 'accel_link', (1.0, 2.0, 3.0)))
            executor.spin_once(timeout_sec=0.01)
        assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.remove_node(peer)
        peer.destroy_node()
        executor.shutdown()
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary['path'] == str(bag)
    assert summary['topics']['/clirec/accel/raw']['count'] == 20
    assert len(read_bag(bag)['/clirec/accel/raw'][1]) == 20


# -- replay -------------------------------------------------------------------------------
def _simulated_bag(tmp_path_factory, scenario, duration, name):
    rec = simulate(scenario, seed=1, duration=duration)
    path = tmp_path_factory.mktemp('replay') / name
    write_recording(path, rec)
    return path, rec


@pytest.fixture(scope='module')
def showcase(tmp_path_factory):
    """The first ten minutes of a simulated showcase bag (standing, sitting, walking)."""
    return _simulated_bag(tmp_path_factory, 'showcase', 600, 'showcase')


@pytest.fixture(scope='module')
def waist(tmp_path_factory):
    """A shorter simulated bag (2 550 messages, not 12 000): standing, then walking."""
    return _simulated_bag(tmp_path_factory, 'shortwaist', 127.5, 'waist')


def _reference(rec, **changes):
    """Return what the core pipeline gives on the raw input (the node's defaults)."""
    prior = rec.factory
    pipeline = StreamingPipeline(PipelineConfig(**changes), prior)
    g, active = pipeline.process(np.asarray(rec.raw, dtype=float))
    return g, active, pipeline.calibration


def _decode_imus(items):
    store = typestore()
    out = [store.deserialize_cdr(d, schema.IMU_TYPE) for _, d in items]
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in out]
    xyz = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                     m.linear_acceleration.z] for m in out])
    return stamps, xyz


def test_replay_matches_the_core_pipeline_message_by_message(showcase, tmp_path):
    path, rec = showcase
    out = tmp_path / 'out'
    result = replay_bag(path, out)
    n = len(rec)
    g, active, final = _reference(rec)
    changes = [False] + [bool(b) for a, b in zip(active, active[1:]) if a != b]
    assert (result.messages_in, result.calibrated_out) == (n, n)
    assert result.active_out == len(changes) and result.windows_out > n // 100
    assert result.lost == 0 and result.undecodable == 0
    assert result.msgs_per_s > 0

    got = read_bag(out)
    for topic in (schema.RAW_TOPIC, schema.TRUTH_TOPIC, schema.LABEL_TOPIC,
                  schema.FACTORY_TOPIC):  # every input topic copied as it was
        assert got[topic] == read_bag(path)[topic]
    raw_items = got[schema.RAW_TOPIC][1]
    cal_stamps, cal = _decode_imus(got[schema.CALIBRATED_TOPIC][1])
    assert got[schema.ACTIVE_TOPIC][0] == schema.BOOL_TYPE
    assert got[schema.WINDOW_TOPIC][0] == schema.VECTOR3_STAMPED_TYPE
    assert len(cal_stamps) == n
    assert cal_stamps == rec.t_ns.tolist()  # one each, in order, same stamps
    assert [t for t, _ in got[schema.CALIBRATED_TOPIC][1]] == [t for t, _ in raw_items]
    # accel/active: the verdict at start, then each change (on change, latched)
    assert [bool(d[4]) for _, d in got[schema.ACTIVE_TOPIC][1]] == changes
    # each window is written at the bag time of the sample that closed it
    stamp_time = dict(zip(rec.t_ns.tolist(), [t for t, _ in raw_items]))
    for when, data in got[schema.WINDOW_TOPIC][1]:
        sec, nsec = struct.unpack_from('<iI', data, 4)
        assert when == stamp_time[sec * 10**9 + nsec]

    assert np.isfinite(cal).all()
    np.testing.assert_allclose(cal, g, rtol=0, atol=1e-12)
    assert 0 < active.sum() < n  # the check could fail: both kinds of flag occur

    records = read_metadata_records(out)
    record = records[schema.CALIBRATION_RECORD]
    assert json.loads(record['offset']) == pytest.approx(final.offset.tolist())
    assert json.loads(record['sensitivity']) == pytest.approx(final.sensitivity.tolist())
    np.testing.assert_allclose(result.calibration.offset, final.offset)
    back = read_recording(out)
    np.testing.assert_allclose(back.calibrated, g, atol=1e-12)
    # every sample's flag, rebuilt by the reader from the stamped windows
    np.testing.assert_array_equal(back.active, active)
    assert back.meta['final_calibration'] is not None


def test_replay_with_the_per_sample_flag_keeps_the_old_form(waist, tmp_path):
    """active_per_sample: one Bool after each calibrated message, paired by order."""
    path, rec = waist
    out = tmp_path / 'old'
    result = replay_bag(path, out, overrides=parse_overrides(['active_per_sample:=true']))
    n = len(rec)
    assert (result.messages_in, result.calibrated_out, result.active_out) == (n, n, n)
    got = read_bag(out)
    raw_items = got[schema.RAW_TOPIC][1]
    active_items = got[schema.ACTIVE_TOPIC][1]
    assert [t for t, _ in active_items] == [t for t, _ in raw_items]
    flags = np.array([d[4] for _, d in active_items]).astype(bool)
    _, active, _ = _reference(rec)
    assert 0 < active.sum() < n   # both kinds of flag to compare
    np.testing.assert_array_equal(flags, active)
    np.testing.assert_array_equal(read_recording(out).active, active)


def test_replay_with_another_window_changes_the_flags(waist, tmp_path):
    path, rec = waist
    code = cli.main(['replay', str(path), '--out', str(tmp_path / 'w10'), '--no-progress',
                     '-p', 'window_size:=10', '-p', 'threshold:=0.8'])
    assert code == 0
    back = read_recording(tmp_path / 'w10')
    _, default_flags, _ = _reference(rec)
    _, flags, _ = _reference(rec, window_size=10, threshold=0.8)
    np.testing.assert_array_equal(back.active, flags)
    assert not np.array_equal(back.active, default_flags)


def _raw_bag(bag, t_ns, raw, truncated_after=None):
    """Write ``/accel/raw`` of ``raw`` at ``t_ns`` to the bag ``bag``; return its path.

    ``truncated_after``: after that message, a copy of it cut to 40 bytes.
    """
    rows = schema.encode_imu_block(t_ns, raw)
    writer = open_bag_writer(bag)
    conn = writer.add_connection(schema.RAW_TOPIC, schema.IMU_TYPE, typestore=typestore())
    for i in range(len(rows)):
        writer.write(conn, int(t_ns[i]), rows[i].tobytes())
        if i == truncated_after:
            writer.write(conn, int(t_ns[i]), rows[i].tobytes()[:40])  # truncated
    writer.close()
    return bag


def test_replay_survives_bad_input_and_counts_it(tmp_path):
    n = 400
    rng = np.random.default_rng(3)
    raw = np.clip(np.round(128 + rng.normal(0, 8, (n, 3))), 0, 255)
    raw[50] = (np.nan, 128, 128)
    raw[60] = (300.0, 128, 128)
    raw[70] = (np.inf, -np.inf, 1.0)
    t_ns = T0_NS + PERIOD_NS * np.arange(n)
    t_ns[100] = t_ns[99]  # a repeated stamp
    bag = _raw_bag(tmp_path / 'faults', t_ns, raw, truncated_after=200)

    result = replay_bag(bag, tmp_path / 'out', overrides={'window_size': 10})
    assert result.undecodable == 1 and result.lost == 0
    assert result.messages_in == n
    assert result.counters['non_finite'] == 2
    assert result.counters['out_of_range'] == 1
    assert result.counters['repeated_stamp'] == 1
    assert result.calibrated_out == n - 4
    assert result.windows_out == (n - 4) // 10   # every closed window of 10, stamped
    back = read_recording(tmp_path / 'out')
    stream = back.meta['calibrated_stream']
    assert np.isfinite(stream['calibrated']).all()
    assert len(stream['calibrated']) == n - 4
    assert stream['active'] is not None and len(stream['active']) == n - 4
    assert all(math.isfinite(v) for v in result.calibration.offset)


def test_replay_reads_a_bare_mcap(waist, tmp_path):
    path, rec = waist   # a bag's .mcap alone, without its metadata.yaml
    result = replay_bag(next(path.glob('*.mcap')), tmp_path / 'bare_out')
    assert result.calibrated_out == len(rec) and result.windows_out > len(rec) // 100
    _, active, _ = _reference(rec)
    assert 0 < active.sum() < len(rec)   # both kinds of flag to compare
    np.testing.assert_array_equal(read_recording(tmp_path / 'bare_out').active, active)


def test_replay_refuses_unreadable_input_and_bad_syntax(tmp_path, capsys):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not a bag at all')
    with pytest.raises(ReplayError):
        replay_bag(junk, tmp_path / 'o1')
    assert not (tmp_path / 'o1').exists()
    assert cli.main(['replay', str(junk), '--out', str(tmp_path / 'o2')]) == 2
    assert cli.main(['replay', str(tmp_path / 'nothing'), '--out', str(tmp_path / 'o3')]) == 2
    no_raw = tmp_path / 'no_raw'
    writer = open_bag_writer(no_raw)
    conn = writer.add_connection(schema.LABEL_TOPIC, schema.STRING_TYPE, typestore=typestore())
    writer.write(conn, T0_NS, typestore().serialize_cdr(String(data='sit'), schema.STRING_TYPE))
    writer.close()
    assert cli.main(['replay', str(no_raw), '--out', str(tmp_path / 'o4')]) == 2
    assert cli.main(['replay', str(junk), '--out', str(tmp_path / 'o5'),
                     '-p', 'window_size=3']) == 2
    err = capsys.readouterr().err
    assert 'NAME:=VALUE' in err and 'not a readable bag' in err


def test_replay_starts_only_once_the_calibrator_sees_the_replayer(tmp_path, monkeypatch):
    # a subscription can see its publisher before the publisher sees it: the replay waits
    # until the calibrator's answer publishers match too (accel/active on change keeps one
    # message for a late joiner, so a verdict changed before that would lose the start)
    from rclpy.publisher import Publisher
    answers = ('accel/calibrated', 'accel/active', 'accel/activity_window')
    asked = {}
    real = Publisher.get_subscription_count

    def late(self):
        name = self.topic_name.split('/', 2)[-1]   # /<the replay's namespace>/accel/...
        if name in answers:
            asked[name] = asked.get(name, 0) + 1
            if asked[name] <= 3:   # not yet matched, three times over
                return 0
        return real(self)
    monkeypatch.setattr(Publisher, 'get_subscription_count', late)
    n = 200
    rng = np.random.default_rng(5)
    raw = np.clip(np.round(128 + rng.normal(0, 8, (n, 3))), 0, 255)
    t_ns = T0_NS + PERIOD_NS * np.arange(n)
    bag = _raw_bag(tmp_path / 'short', t_ns, raw)
    result = replay_bag(bag, tmp_path / 'out', overrides={'window_size': 10})
    assert result.calibrated_out == n
    assert set(asked) == set(answers) and all(k > 3 for k in asked.values()), asked
