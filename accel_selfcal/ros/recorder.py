"""Recorder: live topics -> a rosbag2 MCAP bag (rclpy raw subscriptions, rosbags' writer).

Messages arrive as CDR bytes (``raw=True``: nothing is deserialized) and go straight
into rosbags' :class:`~rosbags.rosbag2.Writer` (bag version 9, MCAP storage, zstd chunk
compression, so the .mcap stays readable by every MCAP reader). Reusable in-process: the
``record`` tool, the demo and the tests create a :class:`Recorder`, spin it on their
executor and call :meth:`Recorder.close` (or ``destroy_node``) at the end. See
docs/replay.md.

Choices:

- **Types**: from :mod:`accel_selfcal.bag.schema` for this package's topics, else from
  the ROS graph.
- **QoS** (rosbag2's rule): a topic is subscribed once a publisher of it is seen (the
  graph is looked at every ``graph_period_s`` of wall time), with the QoS that matches
  every publisher then (:func:`adapted_qos`): reliable when all are reliable, so nothing
  is lost, else best effort; transient local when all are, so a latched
  ``accel/factory_calibration`` or ``/activity/label`` is caught; 1000 deep. A publisher
  that joins later with an incompatible QoS (best effort on a topic subscribed reliable)
  is not recorded; rclpy logs the incompatibility.
- **Record time**: the node clock at receipt (sim time with ``use_sim_time``); for
  ``sensor_msgs/msg/Imu`` and ``sensor_msgs/msg/Temperature`` the header stamp by default
  (``header_stamps=True``), which is what the sample means and, under sim time from the
  driver, exactly 20 Hz (a zero stamp falls back to receipt time).
- **Offered QoS** stored in the bag's metadata: what the graph says each publisher
  offers (reliability, durability; the graph gives no depth, so it is stored as 0 with
  history unknown, as rosbag2 stores it).
"""
import functools
import importlib
import struct

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2 import WriterError

from accel_selfcal.bag import schema
from accel_selfcal.bag import writer as bag_writer
from accel_selfcal.bag.schema import BagError
from accel_selfcal.bag.writer import typestore

NODE_NAME = 'accel_recorder'

#: Recorded when no topics are given (relative: resolved in the recorder's namespace).
DEFAULT_TOPICS = ('accel/raw', 'accel/calibrated', 'accel/active', 'accel/activity_window',
                  'accel/factory_calibration', 'accel/truth', 'activity/label',
                  'accel/temperature')

#: Types recorded at their header stamp (``header_stamps=True``): the sensor streams.
HEADER_STAMPED_TYPES = (schema.IMU_TYPE, schema.TEMPERATURE_TYPE)

#: Reader history depth: seconds of a 20 Hz stream, and bursts of a fast replay.
SUB_DEPTH = 1000

_NS = 1_000_000_000
_ZERO = QosTime(sec=0, nsec=0)


def open_bag_writer(path, records=False):
    """Return an open rosbags Writer for a rosbag2 v9 MCAP bag with zstd chunks.

    With ``records=True`` the .mcap is written by the storage of
    :mod:`accel_selfcal.bag.writer` (the mcap library under rosbags' Writer, as
    ``write_recording`` does), so MCAP metadata records can be added before closing
    (:func:`put_records`) instead of rewriting the file afterwards.

    Raises
    ------
    BagError
        If ``path`` exists or the bag cannot be created.
    """
    try:
        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        storage = getattr(bag_writer, '_McapStorage', None) if records else None
        if storage is not None:
            writer.STORAGE_PLUGINS = {StoragePlugin.MCAP: functools.partial(storage,
                                                                            records={})}
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
    except (WriterError, OSError) as exc:
        raise BagError(f'{path}: cannot create the bag ({exc})') from None
    return writer


def put_records(writer, records):
    """Queue MCAP metadata records {name: {str: str}} to be written at ``writer.close()``.

    Returns False when the writer's storage cannot take them (then add them after closing
    with :func:`accel_selfcal.bag.add_metadata_records`).
    """
    pending = getattr(writer.storage, 'records', None)
    if not isinstance(pending, dict):
        return False
    pending.update(records)
    return True


def rosbags_qos(profile):
    """Return the rosbags Qos record of an rclpy QoSProfile (for offered_qos_profiles)."""
    def _time(duration):
        ns = int(getattr(duration, 'nanoseconds', 0) or 0)
        if ns <= 0 or ns >= 2 ** 63 - 1:
            return _ZERO
        return QosTime(sec=ns // _NS, nsec=ns % _NS)

    def _enum(kind, value, default):
        try:
            return kind(int(value))
        except (ValueError, TypeError):
            return default

    return Qos(history=_enum(QosHistory, profile.history, QosHistory.KEEP_LAST),
               depth=int(profile.depth),
               reliability=_enum(QosReliability, profile.reliability,
                                 QosReliability.RELIABLE),
               durability=_enum(QosDurability, profile.durability, QosDurability.VOLATILE),
               deadline=_time(profile.deadline), lifespan=_time(profile.lifespan),
               liveliness=_enum(QosLiveliness, profile.liveliness, QosLiveliness.AUTOMATIC),
               liveliness_lease_duration=_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=False)


def adapted_qos(offered):
    """Return the subscription QoS that matches every offered QoSProfile (as rosbag2 does).

    Reliable if every publisher is reliable, else best effort; transient local if every
    publisher is (a latched message is then caught), else volatile; :data:`SUB_DEPTH`
    deep, keep last.
    """
    offered = list(offered)
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(depth=SUB_DEPTH, history=HistoryPolicy.KEEP_LAST,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def message_class(msgtype):
    """Return the rclpy message class of ``pkg/msg/Name``; raise ValueError if unknown."""
    parts = str(msgtype).split('/')
    if len(parts) != 3 or not all(parts):
        raise ValueError(f'not a message type: {msgtype!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f'message type {msgtype} is not installed') from None


def header_stamp_ns(data):
    """Return the header stamp (ns) at the start of a CDR message with a std_msgs/Header.

    Returns 0 when the bytes are too short or the nanoseconds are out of range.
    """
    if len(data) < 12:
        return 0
    order = '<' if data[1] & 1 else '>'
    sec, nsec = struct.unpack_from(order + 'iI', data, 4)
    if nsec >= _NS or sec < 0:
        return 0
    return sec * _NS + nsec


class _Topic:
    """One recorded topic: its type, subscription, bag connection and count."""

    __slots__ = ('name', 'relative', 'msgtype', 'subscription', 'connection', 'count',
                 'skipped')

    def __init__(self, name, relative):
        self.name = name
        self.relative = relative
        self.msgtype = None
        self.subscription = None
        self.connection = None
        self.count = 0
        self.skipped = None  # why the topic cannot be recorded, if so


class Recorder(Node):
    """Record live topics into a rosbag2 MCAP bag.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (must not exist).
    topics : sequence of str, optional
        Topics to record, relative (resolved in the node's namespace, with remaps) or
        absolute; :data:`DEFAULT_TOPICS` when None. Stored with a leading slash.
    header_stamps : bool
        Record sensor_msgs/msg/Imu and Temperature at their header stamp (True) or, like
        every other type, at the node clock's time of receipt (False).
    graph_period_s : float
        Wall-clock period of the look at the graph for topics still to subscribe.
    node_name : str
        Name of the node.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``,
        ``parameter_overrides`` such as ``use_sim_time``...).

    Raises
    ------
    BagError
        If the bag cannot be created.
    ValueError
        If a topic name is invalid.
    """

    def __init__(self, path, topics=None, header_stamps=True, graph_period_s=0.1,
                 node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._header_stamps = bool(header_stamps)
        self._topics = {}
        self.path = path
        self._closed = False
        try:
            for topic in (DEFAULT_TOPICS if topics is None else topics):
                name = self._resolve(topic)
                # One of this package's topics (under any namespace): its type is known.
                relative = next((t for t in DEFAULT_TOPICS if name.endswith('/' + t)), None)
                self._topics.setdefault(name, _Topic(name, relative))
            self._writer = open_bag_writer(path)
        except (BagError, ValueError):
            super().destroy_node()
            raise
        for info in self._topics.values():
            known = '/' + info.relative if info.relative else None
            if known in schema.TOPIC_TYPES:
                info.msgtype = schema.TOPIC_TYPES[known]
        self.poll_graph()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._graph_timer = self.create_timer(graph_period_s, self.poll_graph, clock=steady)

    def _resolve(self, topic):
        try:
            return self.resolve_topic_name(str(topic).strip())
        except Exception as exc:  # rclpy raises its own name-validation errors
            raise ValueError(f'invalid topic name {topic!r}: {exc}') from None

    # -- subscriptions -------------------------------------------------------------------
    def poll_graph(self):
        """Subscribe to every topic whose type and publishers allow it now."""
        if self._closed:
            return
        pending = [t for t in self._topics.values()
                   if t.subscription is None and t.skipped is None]
        if not pending:
            return
        for info in pending:
            publishers = self.get_publishers_info_by_topic(info.name)
            if not publishers:
                continue  # subscribe once there is a publisher whose QoS to adapt to
            types = sorted({p.topic_type for p in publishers if p.topic_type})
            if len(types) > 1:
                self._skip(info, f'several types on the graph: {", ".join(types)}')
                continue
            if types:
                info.msgtype = types[0]
            if info.msgtype is None:
                continue
            self._subscribe(info, publishers)

    def _subscribe(self, info, publishers):
        try:
            cls = message_class(info.msgtype)
        except ValueError as exc:
            self._skip(info, str(exc))
            return
        qos = adapted_qos([p.qos_profile for p in publishers])
        try:
            info.connection = self._writer.add_connection(
                info.name, info.msgtype, typestore=typestore(), serialization_format='cdr',
                offered_qos_profiles=[rosbags_qos(publishers[0].qos_profile)])
        except Exception as exc:  # rosbags: a type its store does not know, and the like
            self._skip(info, f'cannot store {info.msgtype}: {exc}')
            return
        by_header = self._header_stamps and info.msgtype in HEADER_STAMPED_TYPES
        info.subscription = self.create_subscription(
            cls, info.name, self._callback(info, by_header), qos, raw=True)
        kind = ('reliable' if qos.reliability == ReliabilityPolicy.RELIABLE
                else 'best effort')
        if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            kind += ', transient local'
        self.get_logger().info(f'recording {info.name} ({info.msgtype}, {kind})')

    def _skip(self, info, reason):
        info.skipped = reason
        self.get_logger().warning(f'not recording {info.name}: {reason}')

    def _callback(self, info, by_header):
        clock = self.get_clock()
        write = self._writer.write

        def on_message(data):
            if self._closed:
                return
            stamp = header_stamp_ns(data) if by_header else 0
            if stamp == 0:
                stamp = clock.now().nanoseconds
            write(info.connection, stamp, data)
            info.count += 1
        return on_message

    # -- results -------------------------------------------------------------------------
    def counts(self):
        """Return {topic: messages recorded} for every requested topic."""
        return {name: info.count for name, info in self._topics.items()}

    def subscribed(self):
        """Return the topics subscribed so far."""
        return [name for name, info in self._topics.items() if info.subscription is not None]

    def summary(self):
        """Return a JSON-ready summary: path, total and per-topic type, count and state."""
        topics = {}
        for name, info in self._topics.items():
            entry = {'type': info.msgtype, 'count': info.count,
                     'subscribed': info.subscription is not None}
            if info.skipped:
                entry['skipped'] = info.skipped
            topics[name] = entry
        return {'path': str(self.path), 'messages': sum(self.counts().values()),
                'topics': topics}

    def close(self):
        """Stop recording and close the bag (idempotent); return :meth:`summary`."""
        if not self._closed:
            self._closed = True
            for info in self._topics.values():
                if info.subscription is not None:
                    self.destroy_subscription(info.subscription)
            self._writer.close()
        return self.summary()

    def destroy_node(self):
        """Close the bag, then destroy the node."""
        self.close()
        return super().destroy_node()
