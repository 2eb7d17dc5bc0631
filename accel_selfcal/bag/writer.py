"""Write a Recording as a rosbag2 bag in MCAP storage (zstd-compressed chunks).

rosbags' Writer makes the bag (the directory, metadata.yaml, message definitions, QoS,
rosbag2's own ``rosbag2`` metadata record); the .mcap inside is written by the mcap
library through a storage plugin of rosbags' ``StorageWriter`` protocol, so the same pass
also writes our MCAP metadata records (``accel_selfcal.recording``, and any given, such as
``accel_selfcal.calibration``), which rosbags' own MCAP storage cannot.
"""
import functools
import json
import math
import os
from pathlib import Path

import numpy as np

from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2 import WriterError
from rosbags.typesys import get_typestore, Stores

from accel_selfcal.bag import schema
from accel_selfcal.bag.schema import BagError

_TYPESTORE = None


def typestore():
    """Return the ROS 2 Jazzy message types of rosbags (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def calibration_record(calibration, **extra):
    """Return an MCAP metadata record (str -> str) describing a calibration.

    Keys: ``method``, ``offset`` and ``sensitivity`` (JSON lists), ``json`` (the whole
    :meth:`CalibrationMap.to_dict`), plus ``extra`` (JSON-encoded unless already str).
    Use it as ``metadata={CALIBRATION_RECORD: calibration_record(cal)}``.
    """
    out = {'method': str(calibration.method),
           'offset': json.dumps([float(v) for v in calibration.offset]),
           'sensitivity': json.dumps([float(v) for v in calibration.sensitivity]),
           'json': json.dumps(calibration.to_dict())}
    out.update(_stringify(extra))
    return out


def write_recording(path, recording, calibrated=None, active=None, metadata=None,
                    frame_id=schema.DEFAULT_FRAME_ID):
    """Write ``recording`` as a rosbag2 MCAP bag directory at ``path``.

    Parameters
    ----------
    path : str or Path
        The bag directory to create; it must not exist.
    recording : Recording
        ``raw`` goes to ``/accel/raw`` (counts as floats), ``truth_g`` to
        ``/accel/truth``, ``labels`` to ``/activity/label`` (at every change),
        ``factory`` to ``/accel/factory_calibration`` (once, at the first stamp).
    calibrated : array_like, shape (N, 3), optional
        ``/accel/calibrated`` (same stamps as raw); defaults to ``recording.calibrated``.
    active : array_like of bool, shape (N,), optional
        ``/accel/active`` (one after each calibrated message); defaults to
        ``recording.active``; needs ``calibrated``.
    metadata : dict, optional
        Extra MCAP metadata records: name -> {key: value}; values that are not str are
        JSON-encoded. ``accel_selfcal.recording`` (rate, frame, the recording's meta, the
        true and factory calibrations) is always written.
    frame_id : str
        header.frame_id of the Imu messages.

    Returns
    -------
    Path
        The bag directory.

    Raises
    ------
    BagError
        When ``path`` exists or the arrays do not fit together.
    """
    path = Path(path)
    if path.exists():
        raise BagError(f'{path} exists already; not overwriting')
    t_ns = np.asarray(recording.t_ns, dtype=np.int64).reshape(-1)
    n = t_ns.shape[0]
    raw = _array(recording.raw, (n, 3), 'raw')
    truth = _array(recording.truth_g, (n, 3), 'truth_g')
    calibrated = _array(recording.calibrated if calibrated is None else calibrated,
                        (n, 3), 'calibrated')
    active = _array(recording.active if active is None else active, (n,), 'active')
    if active is not None and calibrated is None:
        raise BagError('/accel/active pairs with /accel/calibrated: give calibrated too')
    labels = recording.label_changes() if recording.labels is not None else []
    if recording.labels is not None and len(recording.labels) != n:
        raise BagError(f'{len(recording.labels)} labels for {n} samples')
    try:
        rows = {schema.RAW_TOPIC: schema.encode_imu_block(t_ns, raw, frame_id)}
        if truth is not None:
            rows[schema.TRUTH_TOPIC] = schema.encode_imu_block(t_ns, truth, frame_id)
        if calibrated is not None:
            rows[schema.CALIBRATED_TOPIC] = schema.encode_imu_block(t_ns, calibrated, frame_id)
    except ValueError as exc:
        raise BagError(str(exc)) from None

    records = {schema.RECORDING_RECORD: _recording_record(recording, frame_id)}
    for name, record in (metadata or {}).items():
        records[str(name)] = _stringify(record)

    with BagWriter(path, records) as writer:
        _write_messages(writer, t_ns, rows, labels, recording.factory, active)
    return path


class BagWriter:
    """Write a rosbag2 MCAP bag message by message (the ``record`` and ``replay`` tools).

    Topics are added by name and type; messages are given serialized (CDR bytes, as an
    rclpy ``raw=True`` subscription delivers them, or as rosbags serializes them). MCAP
    metadata records given (or set before closing) are written at close.

    Parameters
    ----------
    path : str or Path
        The bag directory to create; it must not exist.
    metadata : dict, optional
        name -> {key: value} MCAP metadata records (values JSON-encoded unless str).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / 'bag'
    >>> with BagWriter(path) as bag:
    ...     bag.add_topic('/activity/label', 'std_msgs/msg/String')
    ...     bag.write('/activity/label', 0, bytes([0, 1, 0, 0, 4, 0, 0, 0, 115, 105, 116, 0]))
    >>> sorted(p.name for p in path.iterdir())
    ['bag.mcap', 'metadata.yaml']
    """

    def __init__(self, path, metadata=None):
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path} exists already; not overwriting')
        self.records = {str(k): _stringify(v) for k, v in (metadata or {}).items()}
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        # An instance attribute shadows the class's plugin table: this writer's MCAP
        # storage is ours, and it writes self.records (the same dict) at close.
        self._writer.STORAGE_PLUGINS = {
            StoragePlugin.MCAP: functools.partial(_McapStorage, records=self.records)}
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._connections = {}
        self._open = False

    def open(self):
        """Create the bag directory and its .mcap."""
        try:
            self._writer.open()
        except WriterError as exc:
            raise BagError(f'{self.path}: {exc}') from None
        self._open = True
        return self

    def add_topic(self, topic, msgtype, qos=None):
        """Register ``topic`` of ``msgtype`` (e.g. ``sensor_msgs/msg/Imu``).

        ``qos``: the offered QoS written in the bag's metadata, a dict with
        ``reliability`` (``reliable``/``best_effort``), ``durability``
        (``volatile``/``transient_local``) and ``depth``; default the package's profile
        for its own topics (interfaces.md), else reliable, volatile, 10.
        """
        if not self._open:
            raise BagError('BagWriter: open() it first (or use it as a context manager)')
        if topic in self._connections:
            raise BagError(f'topic {topic} added twice')
        if qos is None:
            offered = schema.OFFERED_QOS.get(topic) or schema.make_qos()
        else:
            offered = schema.make_qos(**qos)
        try:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=typestore(), offered_qos_profiles=[offered])
        except (WriterError, KeyError) as exc:
            raise BagError(f'cannot add {topic} ({msgtype}): {exc}') from None

    def write(self, topic, t_ns, data):
        """Write one serialized message of ``topic`` at bag time ``t_ns`` (int ns)."""
        try:
            conn = self._connections[topic]
        except KeyError:
            raise BagError(f'topic {topic} was not added') from None
        self._writer.write(conn, int(t_ns), data)

    def set_metadata(self, name, record):
        """Set (or replace) an MCAP metadata record written at close."""
        self.records[str(name)] = _stringify(record)

    def close(self):
        """Write the index, the metadata records and metadata.yaml."""
        if self._open:
            self._open = False
            try:
                self._writer.close()
            except WriterError as exc:
                raise BagError(f'{self.path}: {exc}') from None

    def abort(self):
        """Stop without finishing the bag (what is on disk is not a readable bag)."""
        if self._open:
            self._open = False
            self._writer.abort()

    def __enter__(self):
        """Open the bag."""
        return self.open()

    def __exit__(self, exc_type, exc, tb):
        """Close the bag, or abort it on an exception."""
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


class _McapStorage:
    """rosbags' StorageWriter protocol over the mcap library's Writer.

    The file rosbags' own MCAP storage would write (profile ``ros2``, one schema per
    message type, channels carrying ``offered_qos_profiles``, the ``rosbag2`` metadata
    record at close), plus the metadata records given.
    """

    def __init__(self, path, compression, records=None):
        from mcap.writer import CompressionType, Writer as McapWriter

        self.path = path / f'{path.name}.mcap'
        self.stream = self.path.open('xb')
        zstd = compression == CompressionMode.STORAGE
        # data-section CRC too: it is the only check over the metadata records
        # (true_calibration...), which no chunk CRC covers (bag/reader.py check_mcap_crcs)
        self.writer = McapWriter(self.stream, chunk_size=1024 * 1024,
                                 compression=CompressionType.ZSTD if zstd
                                 else CompressionType.NONE, enable_data_crcs=True)
        self.writer.start(profile='ros2', library='accel_selfcal (mcap, rosbags)')
        self.records = records if records is not None else {}  # read at close
        self.schema_ids = {}
        self.channel_ids = {}

    def add_msgtype(self, connection):
        from rosbags.interfaces import MessageDefinitionFormat

        encoding = ('ros2msg' if connection.msgdef.format == MessageDefinitionFormat.MSG
                    else 'ros2idl')
        self.schema_ids[connection.msgtype] = self.writer.register_schema(
            connection.msgtype, encoding, connection.msgdef.data.encode('utf-8'))

    def add_connection(self, connection, offered_qos_profiles):
        self.channel_ids[connection.id] = self.writer.register_channel(
            connection.topic, connection.ext.serialization_format,
            self.schema_ids[connection.msgtype],
            metadata={'offered_qos_profiles': offered_qos_profiles})

    def write(self, connection, timestamp, data):
        self.writer.add_message(self.channel_ids[connection.id], timestamp, bytes(data),
                                timestamp)

    def close(self, version, metadata):
        self.writer.add_metadata('rosbag2', {'serialized_metadata': metadata})
        for name, data in self.records.items():
            self.writer.add_metadata(name, data)
        self.writer.finish()
        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()

    def abort(self):
        self.stream.close()


def add_metadata_records(mcap_path, records):
    """Add MCAP metadata records to an existing .mcap file (rewritten in place, atomically).

    ``records`` maps a record name to a {str: str} dict. Messages, schemas, channels and
    existing metadata records (rosbag2's own) are kept as they are.
    """
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer as McapWriter

    mcap_path = Path(mcap_path)
    tmp = mcap_path.with_name(mcap_path.name + '.tmp')
    with open(mcap_path, 'rb') as src, open(tmp, 'wb') as dst:
        reader = make_reader(src)
        header = reader.get_header()
        summary = reader.get_summary()
        out = McapWriter(dst, compression=CompressionType.ZSTD, enable_data_crcs=True)
        out.start(profile=header.profile, library=header.library)
        schema_ids = {}
        channel_ids = {}
        for sid, sch in sorted(summary.schemas.items()):
            schema_ids[sid] = out.register_schema(sch.name, sch.encoding, sch.data)
        for cid, chan in sorted(summary.channels.items()):
            channel_ids[cid] = out.register_channel(
                chan.topic, chan.message_encoding, schema_ids.get(chan.schema_id, 0),
                metadata=dict(chan.metadata))
        for _, channel, message in reader.iter_messages(log_time_order=False):
            out.add_message(channel_ids[channel.id], message.log_time, message.data,
                            message.publish_time, message.sequence)
        for record in reader.iter_metadata():
            if record.name not in records:
                out.add_metadata(record.name, dict(record.metadata))
        for name, data in records.items():
            out.add_metadata(name, _stringify(data))
        out.finish()
        dst.flush()
        os.fsync(dst.fileno())
    os.replace(tmp, mcap_path)


def _write_messages(writer, t_ns, rows, labels, factory, active):
    store = typestore()
    n = t_ns.shape[0]
    if factory is not None:
        Float64MultiArray = store.types[schema.FLOAT64_ARRAY_TYPE]
        Layout = store.types['std_msgs/msg/MultiArrayLayout']
        data = np.concatenate([factory.offset, factory.sensitivity]).astype(np.float64)
        msg = Float64MultiArray(layout=Layout(dim=[], data_offset=0), data=data)
        writer.add_topic(schema.FACTORY_TOPIC, schema.FLOAT64_ARRAY_TYPE)
        writer.write(schema.FACTORY_TOPIC, int(t_ns[0]) if n else 0,
                     store.serialize_cdr(msg, schema.FLOAT64_ARRAY_TYPE))
    if labels:
        writer.add_topic(schema.LABEL_TOPIC, schema.STRING_TYPE)
    String = store.types[schema.STRING_TYPE]
    label_at = {}
    for stamp, text in labels:
        label_at.setdefault(stamp, []).append(
            store.serialize_cdr(String(data=text), schema.STRING_TYPE))
    imu = []
    for topic in (schema.RAW_TOPIC, schema.TRUTH_TOPIC, schema.CALIBRATED_TOPIC):
        if topic in rows:
            writer.add_topic(topic, schema.IMU_TYPE)
            imu.append((topic, rows[topic]))
    if active is not None:
        writer.add_topic(schema.ACTIVE_TOPIC, schema.BOOL_TYPE)
    bools = (b'\x00\x01\x00\x00\x00', b'\x00\x01\x00\x00\x01')
    flags = None if active is None else np.asarray(active, dtype=bool).tolist()
    stamps = t_ns.tolist()
    write = writer.write
    for i in range(n):
        stamp = stamps[i]
        if stamp in label_at:
            for data in label_at.pop(stamp):
                write(schema.LABEL_TOPIC, stamp, data)
        for topic, block in imu:
            write(topic, stamp, block[i].tobytes())
        if flags is not None:
            write(schema.ACTIVE_TOPIC, stamp, bools[flags[i]])
    for stamp, datas in label_at.items():  # only with stamps out of order
        for data in datas:
            write(schema.LABEL_TOPIC, stamp, data)


def _array(values, shape, name):
    if values is None:
        return None
    arr = np.asarray(values)
    if arr.shape != shape:
        raise BagError(f'{name} has shape {arr.shape}, expected {shape}')
    return arr


def _recording_record(recording, frame_id):
    record = {'format': '1', 'samples': str(len(recording)),
              'rate_hz': repr(float(recording.rate_hz)), 'frame_id': frame_id}
    meta = {}
    for key, value in (recording.meta or {}).items():
        value = _plain(value)
        if value is not _SKIP:
            meta[str(key)] = value
    record['meta'] = json.dumps(meta)
    if recording.true_calibration is not None:
        record['true_calibration'] = json.dumps(recording.true_calibration.to_dict())
    if recording.factory is not None:
        record['factory_calibration'] = json.dumps(recording.factory.to_dict())
    return record


_SKIP = object()
#: Arrays larger than this in ``Recording.meta`` are left out of the metadata record.
_MAX_ARRAY = 100_000


def _plain(value):
    """Return a JSON-ready form of ``value``, or _SKIP (large arrays, other objects)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.ndarray):
        value = value.tolist() if value.size <= _MAX_ARRAY else _SKIP
    if isinstance(value, (list, tuple)):
        items = [_plain(v) for v in value]
        return _SKIP if any(v is _SKIP for v in items) else items
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            item = _plain(item)
            if item is not _SKIP:
                out[str(key)] = item
        return out
    if hasattr(value, 'to_dict'):
        return _plain(value.to_dict())
    return _SKIP


def _stringify(record):
    out = {}
    for key, value in dict(record).items():
        if isinstance(value, str):
            out[str(key)] = value
        else:
            plain = _plain(value)
            out[str(key)] = json.dumps(None if plain is _SKIP else plain)
    return out
