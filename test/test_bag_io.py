"""Bag I/O: write -> read roundtrips, the numpy Imu decode against rosbags, bad bags."""
import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from accel_selfcal.bag import (add_metadata_records, BagError, CALIBRATION_RECORD,
                               calibration_record, read_metadata_records, read_recording,
                               RECORDING_RECORD, write_recording)
from accel_selfcal.bag import schema
from accel_selfcal.bag.reader import _json, decode_imus
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.types import Recording

TS = get_typestore(Stores.ROS2_JAZZY)
IMU = TS.types['sensor_msgs/msg/Imu']
HEADER = TS.types['std_msgs/msg/Header']
TIME = TS.types['builtin_interfaces/msg/Time']
QUAT = TS.types['geometry_msgs/msg/Quaternion']
VEC = TS.types['geometry_msgs/msg/Vector3']


def _imu_msg(t_ns, frame_id, xyz, lin_cov=None):
    cov = np.zeros(9)
    cov_m = cov.copy()
    cov_m[0] = -1.0
    return IMU(header=HEADER(stamp=TIME(sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9)),
                             frame_id=frame_id),
               orientation=QUAT(x=0.0, y=0.0, z=0.0, w=0.0), orientation_covariance=cov_m,
               angular_velocity=VEC(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=cov_m,
               linear_acceleration=VEC(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
               linear_acceleration_covariance=cov if lin_cov is None else lin_cov)


def _recording(n=300, seed=0):
    rng = np.random.default_rng(seed)
    t_ns = 1_700_000_000 * 10**9 + np.arange(n, dtype=np.int64) * 50_000_000
    raw = rng.integers(90, 170, size=(n, 3)).astype(np.uint8)
    truth = rng.normal(0.0, 0.5, size=(n, 3))
    labels = np.array(['stand'] * (n // 3) + ['walk'] * (n // 3)
                      + ['lie:left'] * (n - 2 * (n // 3)), dtype=object)
    return Recording(t_ns=t_ns, raw=raw, truth_g=truth, labels=labels,
                     factory=CalibrationMap([128.0, 127.0, 129.0], [23.0, 23.5, 22.5],
                                            method='factory'),
                     true_calibration=CalibrationMap([127.5, 126.0, 130.25], [23.2, 23.9, 22.1],
                                                     method='truth'),
                     meta={'scenario': 'unit', 'seed': seed, 'knots': list(range(200))})


@pytest.fixture(scope='module')
def full_bag(tmp_path_factory):
    rec = _recording()
    rng = np.random.default_rng(1)
    calibrated = rng.normal(size=(len(rec), 3))
    active = rng.random(len(rec)) > 0.5
    path = tmp_path_factory.mktemp('bags') / 'full'
    final = CalibrationMap([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], method='gietzelt2008')
    write_recording(path, rec, calibrated=calibrated, active=active,
                    metadata={CALIBRATION_RECORD: calibration_record(final, note='unit')})
    return path, rec, calibrated, active, final


@pytest.mark.parametrize('bare', [False, True])
def test_roundtrip_every_topic(full_bag, bare):
    path, rec, calibrated, active, final = full_bag
    got = read_recording(path / 'full.mcap' if bare else path)
    assert got.raw.dtype == np.uint8
    np.testing.assert_array_equal(got.raw, rec.raw)
    np.testing.assert_array_equal(got.t_ns, rec.t_ns)
    np.testing.assert_array_equal(got.truth_g, rec.truth_g)
    np.testing.assert_array_equal(got.calibrated, calibrated)
    np.testing.assert_array_equal(got.active, active)
    assert list(got.labels) == list(rec.labels)
    assert got.factory.to_dict() == rec.factory.to_dict()
    assert got.true_calibration.to_dict() == rec.true_calibration.to_dict()
    assert got.meta['final_calibration'].to_dict() == final.to_dict()
    assert got.meta['scenario'] == 'unit' and got.meta['knots'] == list(range(200))
    assert got.meta['frame_id'] == schema.DEFAULT_FRAME_ID
    assert got.rate_hz == pytest.approx(20.0)
    assert all(v == 0 for v in got.meta['dropped'].values())


def test_bag_matches_rosbags_deserialize(full_bag):
    """What we wrote is what rosbags reads, message for message (first few of each topic)."""
    path, rec, calibrated, active, _ = full_bag
    seen = {}
    with AnyReader([path], default_typestore=TS) as reader:
        # every topic but the per-window activity, which only replay and record write,
        # and the temperature, which only recorded bags carry (test_bag_temperature.py)
        assert {c.topic for c in reader.connections} == set(schema.TOPIC_TYPES) - {
            schema.WINDOW_TOPIC, schema.TEMPERATURE_TOPIC}
        for conn, stamp, data in reader.messages():
            k = seen.get(conn.topic, 0)
            seen[conn.topic] = k + 1
            if k >= 5:
                continue
            msg = reader.deserialize(data, conn.msgtype)
            if conn.msgtype == schema.IMU_TYPE:
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == rec.t_ns[k]
                assert msg.header.frame_id == 'accel_link'
                assert msg.orientation_covariance[0] == -1.0
                assert msg.angular_velocity_covariance[0] == -1.0
                assert not np.any(msg.linear_acceleration_covariance)
                want = {schema.RAW_TOPIC: rec.raw, schema.TRUTH_TOPIC: rec.truth_g,
                        schema.CALIBRATED_TOPIC: calibrated}[conn.topic][k]
                acc = msg.linear_acceleration
                np.testing.assert_array_equal([acc.x, acc.y, acc.z], want)
            elif conn.topic == schema.ACTIVE_TOPIC:
                assert msg.data == bool(active[k])
            elif conn.topic == schema.LABEL_TOPIC:
                assert msg.data == ['stand', 'walk', 'lie:left'][k]
            elif conn.topic == schema.FACTORY_TOPIC:
                np.testing.assert_array_equal(msg.data, [128, 127, 129, 23, 23.5, 22.5])
                assert stamp == rec.t_ns[0]
    assert seen[schema.RAW_TOPIC] == len(rec)
    assert seen[schema.LABEL_TOPIC] == 3
    assert seen[schema.FACTORY_TOPIC] == 1


def test_offered_qos_and_metadata_records(full_bag):
    path = full_bag[0]
    text = (path / 'metadata.yaml').read_text()
    assert 'storage_identifier: mcap' in text and 'compression_mode: ' in text
    records = read_metadata_records(path)
    assert {'rosbag2', RECORDING_RECORD, CALIBRATION_RECORD} <= set(records)
    cal = records[CALIBRATION_RECORD]
    assert json.loads(cal['offset']) == [1.0, 2.0, 3.0] and cal['note'] == 'unit'
    assert json.loads(records[RECORDING_RECORD]['true_calibration'])['method'] == 'truth'
    with AnyReader([path], default_typestore=TS) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert qos[schema.FACTORY_TOPIC].durability.name == 'TRANSIENT_LOCAL'
    # as the driver offers it since release 2 (interfaces.md): reliable, keep last 10
    assert qos[schema.RAW_TOPIC].reliability.name == 'RELIABLE'
    assert qos[schema.RAW_TOPIC].depth == 10


def test_numpy_decode_equals_rosbags_on_varied_frame_ids():
    rng = np.random.default_rng(7)
    datas, expect = [], []
    for i in range(240):
        frame = 'f' * int(rng.integers(0, 19))
        t_ns = int(rng.integers(0, 2**31 - 1)) * 10**9 + int(rng.integers(0, 10**9))
        xyz = rng.normal(0, 100, 3)
        cov = rng.normal(size=9) if i % 5 == 0 else None
        msg = _imu_msg(t_ns, frame, xyz, cov)
        little = i % 17 != 3  # a few big-endian messages go through the fallback
        datas.append(bytes(TS.serialize_cdr(msg, schema.IMU_TYPE, little_endian=little)))
        expect.append((t_ns, xyz))
    t_ns, xyz, frame_id, bad = decode_imus(datas)
    assert bad == 0
    for k, data in enumerate(datas):
        msg = TS.deserialize_cdr(data, schema.IMU_TYPE)
        assert t_ns[k] == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert t_ns[k] == expect[k][0]
        acc = msg.linear_acceleration
        np.testing.assert_array_equal(xyz[k], [acc.x, acc.y, acc.z])
    assert frame_id == TS.deserialize_cdr(datas[0], schema.IMU_TYPE).header.frame_id


def test_malformed_messages_are_counted_not_fatal():
    good = bytes(TS.serialize_cdr(_imu_msg(5, 'a', (1, 2, 3)), schema.IMU_TYPE))
    t_ns, xyz, _, bad = decode_imus([good, good[:40], b'', good])
    assert bad == 2 and t_ns.tolist() == [5, 5] and xyz.tolist() == [[1, 2, 3]] * 2


@settings(max_examples=40, deadline=None)
@given(frame=st.text(max_size=12),
       values=st.lists(st.floats(allow_nan=False, width=64), min_size=3, max_size=3),
       sec=st.integers(0, 2**31 - 1), nsec=st.integers(0, 10**9 - 1))
def test_encode_imu_block_is_rosbags_serialize(frame, values, sec, nsec):
    t_ns = sec * 10**9 + nsec
    ours = schema.encode_imu_block([t_ns], [values], frame)[0].tobytes()
    theirs = bytes(TS.serialize_cdr(_imu_msg(t_ns, frame, values), schema.IMU_TYPE))
    assert ours == theirs
    t_back, xyz, _, bad = decode_imus([ours])
    assert bad == 0 and t_back[0] == t_ns
    np.testing.assert_array_equal(xyz[0], values)


def test_float_raw_and_unpaired_streams(tmp_path):
    rec = _recording(60)
    rec.raw = rec.raw.astype(float) + 0.25
    rec.raw[10] = np.nan  # bad input is stored as is, and counted when read
    path = write_recording(tmp_path / 'f', rec, calibrated=np.zeros((60, 3)))
    got = read_recording(path)
    assert got.raw.dtype == np.float64 and got.meta['non_finite_raw'] == 1
    np.testing.assert_array_equal(got.raw[:10], rec.raw[:10])
    assert got.active is None


def _other_mcap(path, n, compression='ZSTD', chunk_size=4096, topic='/accel/raw',
                x=lambda k: k):
    """Write ``n`` Imu messages at 100 Hz as another tool does (the mcap library)."""
    from mcap.writer import CompressionType, Writer as McapWriter
    msgdef, _ = TS.generate_msgdef(schema.IMU_TYPE, ros_version=2)
    with open(path, 'wb') as handle:
        if compression == 'UNCHUNKED':  # no chunk index: the fast path gives way
            writer = McapWriter(handle, use_chunking=False)
        else:
            writer = McapWriter(handle, compression=getattr(CompressionType, compression),
                                chunk_size=chunk_size)
        writer.start(profile='ros2', library='someone else')
        sid = writer.register_schema(schema.IMU_TYPE, 'ros2msg', msgdef.encode())
        cid = writer.register_channel(topic, 'cdr', sid)
        for k in range(n):
            data = bytes(TS.serialize_cdr(_imu_msg(k * 10**7, 'imu', (x(k), 2 * k, 3)),
                                          schema.IMU_TYPE))
            writer.add_message(cid, k * 10**7, data, k * 10**7)
        writer.finish()
    return path


@pytest.mark.parametrize('compression', ['ZSTD', 'LZ4', 'NONE', 'UNCHUNKED'])
def test_namespaced_topics_and_other_recorders_mcap(tmp_path, compression):
    """A bare .mcap written by another tool (mcap library, a namespace) is read too."""
    path = _other_mcap(tmp_path / 'other.mcap', 50, compression, topic='/robot/accel/raw')
    got = read_recording(path)
    assert got.meta['reader'] == ('iterating' if compression == 'UNCHUNKED' else 'numpy-mcap')
    assert len(got) == 50 and got.raw[:, 0].tolist() == list(range(50))
    assert got.rate_hz == pytest.approx(100.0) and got.truth_g is None and got.labels is None
    slow = read_recording(path, fast=False)
    np.testing.assert_array_equal(slow.raw, got.raw)
    np.testing.assert_array_equal(slow.t_ns, got.t_ns)


def test_a_chunk_failing_its_crc_is_a_bag_error(tmp_path):
    """A flipped byte in a stored value is refused by the fast reader, not read as data."""
    import struct
    path = _other_mcap(tmp_path / 'flipped.mcap', 50, 'NONE',
                       x=lambda k: 12345.678 if k == 25 else float(k))
    assert read_recording(path).raw[25, 0] == 12345.678
    blob = bytearray(path.read_bytes())
    at = blob.find(struct.pack('<d', 12345.678))
    assert at > 0 and blob.find(struct.pack('<d', 12345.678), at + 1) < 0
    blob[at] ^= 0x01   # the value changes in its last bit; every record still parses
    path.write_bytes(bytes(blob))
    with pytest.raises(BagError, match='fails its CRC check'):
        read_recording(path)
    with pytest.raises(BagError):   # the iterating path (rosbags) refuses it as well
        read_recording(path, fast=False)


def _records(blob, start, end):
    """Yield ``(position, opcode)`` of the MCAP records in ``blob[start:end]``."""
    import struct
    pos = start
    while pos < end:
        yield pos, blob[pos]
        pos += 9 + struct.unpack_from('<Q', blob, pos + 1)[0]


def test_damaged_indexes_are_never_read_as_data(tmp_path):
    """Indexes lie outside the chunks' CRCs: a flipped index byte must not move or hide data."""
    import struct
    path = _other_mcap(tmp_path / 'indexed.mcap', 200, chunk_size=2048)
    good = read_recording(path)
    assert good.meta['reader'] == 'numpy-mcap' and len(good) == 200
    blob = path.read_bytes()
    summary_start = struct.unpack_from('<Q', blob, len(blob) - 8 - 20)[0]
    # a log time in a Message Index record (after its chunk): read the messages' own
    first_index = next(p for p, op in _records(blob, 8, summary_start) if op == 0x07)
    moved = bytearray(blob)
    moved[first_index + 15 + 16 * 2 + 5] ^= 0x40   # entry 2's log time, by about 70 s
    (tmp_path / 'moved.mcap').write_bytes(bytes(moved))
    got = read_recording(tmp_path / 'moved.mcap')
    assert got.meta['reader'] == 'iterating'
    np.testing.assert_array_equal(got.t_ns, good.t_ns)
    np.testing.assert_array_equal(got.raw, good.raw)
    # a Chunk Index record of the summary made unknown: its chunk would vanish unread
    chunk_index = next(p for p, op in _records(blob, summary_start, len(blob) - 8 - 29)
                       if op == 0x08)
    hidden = bytearray(blob)
    hidden[chunk_index] = 0xF7
    (tmp_path / 'hidden.mcap').write_bytes(bytes(hidden))
    # the summary's CRC catches it first (issue 26); without one, the counts do
    with pytest.raises(BagError, match='summary fails its CRC|messages could be read of '
                                       'the 200 the bag counts'):
        read_recording(tmp_path / 'hidden.mcap')


def test_a_stale_metadata_count_is_not_damage(tmp_path):
    """metadata.yaml is written apart from the data: a count off by one still reads."""
    import re
    n = 300
    write_recording(tmp_path / 'bag', Recording(t_ns=np.arange(n, dtype=np.int64) * 50_000_000,
                                                raw=np.full((n, 3), 128, dtype=np.uint8)))
    meta = tmp_path / 'bag' / 'metadata.yaml'
    text = meta.read_text()
    assert f'message_count: {n}' in text
    meta.write_text(re.sub(f'message_count: {n}\\b', f'message_count: {n + 1}', text))
    for fast in (True, False):
        assert len(read_recording(tmp_path / 'bag', fast=fast)) == n


def test_fast_and_iterating_paths_agree(full_bag):
    path = full_bag[0]
    fast, slow = read_recording(path), read_recording(path, fast=False)
    assert fast.meta['reader'] == 'numpy-mcap' and slow.meta['reader'] == 'iterating'
    for name in ('t_ns', 'raw', 'truth_g', 'calibrated', 'active'):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
    assert list(fast.labels) == list(slow.labels)


def test_add_metadata_records_keeps_the_bag(full_bag, tmp_path):
    import shutil
    path = tmp_path / 'copy'
    shutil.copytree(full_bag[0], path)
    add_metadata_records(path / 'full.mcap', {'extra': {'k': 'v'}})
    records = read_metadata_records(path)
    assert records['extra'] == {'k': 'v'} and RECORDING_RECORD in records
    got = read_recording(path)
    np.testing.assert_array_equal(got.raw, full_bag[1].raw)
    assert got.meta['reader'] == 'numpy-mcap'


def test_partial_calibrated_stream_is_kept_by_index(tmp_path):
    rec = _recording(40)
    path = tmp_path / 'p'
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer:
        raw = writer.add_connection(schema.RAW_TOPIC, schema.IMU_TYPE, typestore=TS)
        cal = writer.add_connection(schema.CALIBRATED_TOPIC, schema.IMU_TYPE, typestore=TS)
        for k, t in enumerate(rec.t_ns):
            data = schema.encode_imu_block([t], [rec.raw[k]])[0].tobytes()
            writer.write(raw, int(t), data)
            if k % 2 == 0:
                writer.write(cal, int(t), schema.encode_imu_block([t], [[k, 0, 0]])[0].tobytes())
    got = read_recording(path)
    assert got.calibrated is None
    stream = got.meta['calibrated_stream']
    assert stream['raw_index'].tolist() == list(range(0, 40, 2))
    assert stream['calibrated'][:, 0].tolist() == list(range(0, 40, 2))


def test_bag_errors(tmp_path, full_bag):
    with pytest.raises(BagError, match='no bag at'):
        read_recording(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='not a readable bag'):
        read_recording(tmp_path / 'empty')
    (tmp_path / 'junk.mcap').write_bytes(b'not an mcap at all')
    with pytest.raises(BagError, match='not a readable bag'):
        read_recording(tmp_path / 'junk.mcap')
    path = tmp_path / 'labels_only'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(schema.LABEL_TOPIC, schema.STRING_TYPE, typestore=TS)
        writer.write(conn, 1, bytes(TS.serialize_cdr(TS.types[schema.STRING_TYPE](data='sit'),
                                                     schema.STRING_TYPE)))
    with pytest.raises(BagError, match='no /accel/raw'):
        read_recording(path)
    with pytest.raises(BagError, match='exists'):
        write_recording(full_bag[0], full_bag[1])
    with pytest.raises(BagError, match='shape'):
        write_recording(tmp_path / 'bad', full_bag[1], calibrated=np.zeros((3, 3)))
    assert issubclass(BagError, ValueError)


@pytest.mark.parametrize('keep', [0.5, 0.98])
def test_truncated_bag_is_a_bag_error(full_bag, tmp_path, keep):
    import shutil
    path = tmp_path / 'cut'
    shutil.copytree(full_bag[0], path)
    mcap = path / 'full.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    for target in (path, mcap):
        with pytest.raises(BagError):
            read_recording(target)


def test_batched_reads_agree(full_bag, monkeypatch):
    """Decoding batch by batch (bounded memory) gives what one batch gives."""
    from accel_selfcal.bag import reader
    path = full_bag[0]
    whole = read_recording(path)
    monkeypatch.setattr(reader, '_BATCH_BYTES', 1)  # every chunk its own batch
    monkeypatch.setattr(reader, '_BATCH_MESSAGES', 7)
    for fast in (True, False):
        got = read_recording(path, fast=fast)
        for name in ('t_ns', 'raw', 'truth_g', 'calibrated', 'active'):
            np.testing.assert_array_equal(getattr(got, name), getattr(whole, name))
        assert list(got.labels) == list(whole.labels)


def test_bag_writer_message_by_message(tmp_path):
    from accel_selfcal.bag import BagWriter
    path = tmp_path / 'rec'
    with BagWriter(path, metadata={'extra': {'n': 3}}) as bag:
        bag.add_topic(schema.RAW_TOPIC, schema.IMU_TYPE)
        bag.add_topic('/diagnostics_like', schema.STRING_TYPE,
                      qos={'reliability': 'best_effort', 'durability': 'volatile', 'depth': 3})
        with pytest.raises(BagError, match='twice'):
            bag.add_topic(schema.RAW_TOPIC, schema.IMU_TYPE)
        with pytest.raises(BagError, match='not added'):
            bag.write('/nope', 0, b'')
        for k in range(30):
            bag.write(schema.RAW_TOPIC, k * 50_000_000,
                      schema.encode_imu_block([k * 50_000_000], [[k, 1, 2]])[0].tobytes())
        bag.set_metadata(CALIBRATION_RECORD, calibration_record(CalibrationMap.nominal()))
    got = read_recording(path)
    assert got.raw[:, 0].tolist() == list(range(30))
    assert got.meta['final_calibration'].method == 'nominal'
    assert json.loads(read_metadata_records(path)['extra']['n']) == 3
    with AnyReader([path], default_typestore=TS) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert qos['/diagnostics_like'].reliability.name == 'BEST_EFFORT'
    assert qos['/diagnostics_like'].depth == 3
    with pytest.raises(BagError, match='exists'):
        BagWriter(path)


def test_labels_follow_bag_time_not_header_stamps(tmp_path):
    """A recorder on another clock: labels still land on the right samples."""
    from accel_selfcal.bag import BagWriter
    string = TS.types[schema.STRING_TYPE]
    path = tmp_path / 'clocks'
    wall = 1_765_000_000 * 10**9
    with BagWriter(path) as bag:
        bag.add_topic(schema.RAW_TOPIC, schema.IMU_TYPE)
        bag.add_topic(schema.LABEL_TOPIC, schema.STRING_TYPE)
        for k in range(40):
            if k in (10, 25):
                text = 'walk' if k == 10 else 'sit'
                bag.write(schema.LABEL_TOPIC, wall + k * 50_000_000,
                          bytes(TS.serialize_cdr(string(data=text), schema.STRING_TYPE)))
            data = schema.encode_imu_block([k * 50_000_000], [[k, 0, 0]])[0].tobytes()
            bag.write(schema.RAW_TOPIC, wall + k * 50_000_000, data)
    got = read_recording(path)
    assert got.t_ns[0] == 0  # header stamps kept
    assert list(got.labels) == [''] * 10 + ['walk'] * 15 + ['sit'] * 15


def test_a_metadata_record_nested_past_the_json_decoders_depth_is_no_record():
    """json raises RecursionError, not ValueError, on deep nesting: read as the default."""
    assert _json('[' * 100_000 + ']' * 100_000, 'none') == 'none'
    assert _json('not json', None) is None and _json(None, 3) == 3
    assert _json('{"a": [1]}', None) == {'a': [1]}
