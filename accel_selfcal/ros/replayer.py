"""Replay engine: a bag's ``/accel/raw`` through the real CalibratorNode, nothing lost.

One process, one executor (the calibrator's own, :func:`make_executor`), a private rclpy
context with discovery off (``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF`` while it is created:
the nodes talk inside the process and nothing outside sees or disturbs them), and a
namespace of its own. A small replay node publishes the bag's raw CDR bytes as they are
(``publisher.publish(bytes)``) and subscribes, raw, to what the calibrator answers.

Flow control: at most ``window`` raw messages are in flight, counted against the
calibrator's ``counters()['received']``; the window is below the depth of the
calibrator's best-effort subscription (5), so its reader history never overflows. The
replay publisher is reliable and deep (a best-effort subscriber accepts it). The answers
(``accel/calibrated``, ``accel/active``: reliable, 200 deep) are drained before more than
:data:`MAX_OUTPUT_BACKLOG` are outstanding, so their writer history never overwrites an
unread one. A message that is still missing after ``stall_s`` is counted in
``lost`` (none is, in practice) and the replay goes on.

Temperature (issue 28): a bag's ``/accel/temperature`` (sensor_msgs/Temperature) is
published on the calibrator's ``accel/temperature`` too, in bag order with the raw
messages: a temperature message at bag time T reaches the calibrator after every raw
message at or before T has been taken and before the first one after T (the replay
waits for the raw in flight, publishes it, and waits until the calibrator holds the
value), so a replay is deterministic and the core pipeline given the same temperatures
at the same samples (:func:`accel_selfcal.evaluation.evaluate_recording`'s
``streaming``) gives the same numbers.

The output bag holds every input topic (``/accel/calibrated`` and ``/accel/active``
of the input are replaced), the calibrator's answers at the bag time of the raw message
they answer, and the MCAP metadata record ``accel_selfcal.calibration`` with the
calibration the replay ended with. See docs/replay.md.
"""
import collections
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import shutil
import struct
import tempfile
import time

from geometry_msgs.msg import Vector3Stamped
import numpy as np
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, Temperature
from std_msgs.msg import Bool, Float64MultiArray
import yaml

from accel_selfcal.bag import add_metadata_records, calibration_record, schema
from accel_selfcal.bag.schema import BagError
from accel_selfcal.bag.writer import typestore
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.progress import Progress
from accel_selfcal.ros.calibrator_node import CalibratorNode, make_executor, parameter_specs
from accel_selfcal.ros.context import private_context
from accel_selfcal.ros.conversions import LATCHED_QOS, SENSOR_SUB_QOS
from accel_selfcal.ros.recorder import header_stamp_ns, open_bag_writer, put_records

#: Raw messages in flight at most: below the calibrator's best-effort reader depth.
DEFAULT_WINDOW = max(1, min(4, int(SENSOR_SUB_QOS.depth) - 1))
#: Answers outstanding at most: below the depth (200) of the calibrator's publishers.
MAX_OUTPUT_BACKLOG = 100
#: Depth of the replay node's publisher and subscriptions.
DEPTH = 1000

_RELIABLE = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: accel/active on change: transient local (the state at start was published before this
#: subscriber existed), deep enough that no change is overwritten before it is read.
_LATCHED_DEEP = QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ReplayError(BagError):
    """A replay that cannot run: unreadable bag, bad parameter, nodes that never connect.

    A ValueError (through BagError), so the command line answers exit status 2.
    """


@dataclass
class ReplayResult:
    """What a replay did.

    Attributes
    ----------
    in_path, out_path : Path
    messages_in : int
        Raw messages published to the calibrator.
    calibrated_out, active_out : int
        Messages the calibrator answered with (written to the output bag).
    temperatures_in : int
        ``/accel/temperature`` messages published to the calibrator (one that does not
        decode, or is not finite, is copied but not published).
    temperatures_held : int
        Of those, the ones the calibrator was seen to hold before the next raw message
        (its gravity learner's temperature); fewer when it has no such learner or did
        not take one within 2 s.
    copied : int
        Input messages copied to the output (every topic, raw included).
    undecodable : int
        Raw messages that are not an Imu (not published; copied as they are).
    lost : int
        Raw messages or answers still missing after the stall timeout (0 when nothing
        was lost).
    elapsed_s : float
        Wall time of the message loop (first publish to last answer).
    msgs_per_s : float
        ``messages_in / elapsed_s``.
    calibration : CalibrationMap
        The calibration in force when the replay ended.
    counters : dict
        The calibrator's input counters (received, published, drops by kind).
    parameters : dict
        The calibrator parameters given (``-p``).
    not_copied : list of str
        Input topics whose type could not be written to the output (their messages are
        left out).
    """

    in_path: Path
    out_path: Path
    messages_in: int = 0
    calibrated_out: int = 0
    active_out: int = 0
    windows_out: int = 0
    temperatures_in: int = 0
    temperatures_held: int = 0
    copied: int = 0
    undecodable: int = 0
    lost: int = 0
    elapsed_s: float = 0.0
    msgs_per_s: float = 0.0
    calibration: CalibrationMap = None
    counters: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    not_copied: list = field(default_factory=list)

    def to_dict(self):
        """Return a JSON-ready dict (what ``replay --json`` prints)."""
        return {'in': str(self.in_path), 'out': str(self.out_path),
                'messages_in': self.messages_in, 'calibrated_out': self.calibrated_out,
                'active_out': self.active_out, 'windows_out': self.windows_out,
                'temperatures_in': self.temperatures_in,
                'temperatures_held': self.temperatures_held, 'copied': self.copied,
                'undecodable': self.undecodable, 'lost': self.lost,
                'elapsed_s': round(self.elapsed_s, 4), 'msgs_per_s': round(self.msgs_per_s, 1),
                'counters': dict(self.counters), 'parameters': _jsonable(self.parameters),
                'not_copied': list(self.not_copied),
                'calibration': None if self.calibration is None else self.calibration.to_dict()}


# -- parameters ---------------------------------------------------------------------------
def parse_overrides(items):
    """Return {name: value} of ``NAME:=VALUE`` strings, values read as YAML (as ros2 does).

    Raises
    ------
    ReplayError
        On an item without ``:=``, an empty name or a value YAML cannot read.
    """
    out = {}
    for item in items or ():
        name, sep, text = str(item).partition(':=')
        name = name.strip()
        if not sep or not name:
            raise ReplayError(f'bad parameter {item!r}: expected NAME:=VALUE')
        try:
            value = yaml.safe_load(text) if text.strip() else ''
        except yaml.YAMLError as exc:
            first = str(exc).splitlines()[0] if str(exc) else 'invalid YAML'
            raise ReplayError(f'bad value for {name}: {text!r} ({first})') from None
        out[name] = value
    return out


def calibrator_parameters(overrides):
    """Return rclpy Parameters for the calibrator from {name: value}, typed by its specs.

    Integers are accepted for doubles and double arrays (``threshold:=1``,
    ``prior_offset:=[128, 127, 131]``).

    Raises
    ------
    ReplayError
        On a name the calibrator does not have or a value of the wrong kind.
    """
    specs = {s.name: s for s in parameter_specs()}
    out = []
    for name, value in (overrides or {}).items():
        spec = specs.get(name)
        if spec is None:
            known = ', '.join(sorted(specs))
            raise ReplayError(f'unknown calibrator parameter {name!r} (known: {known})')
        value = _coerce(spec, value)
        try:
            out.append(Parameter(name, spec.type, value))
        except (TypeError, ValueError) as exc:
            raise ReplayError(f'bad value for {name}: {value!r} ({exc})') from None
    return out


def _coerce(spec, value):
    kind = spec.type
    if kind == Parameter.Type.DOUBLE and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind == Parameter.Type.DOUBLE_ARRAY and isinstance(value, (list, tuple)):
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]
    if kind == Parameter.Type.STRING and not isinstance(value, str) and value is not None:
        return str(value)
    return value


# -- reading the input --------------------------------------------------------------------
def _open_reader(path):
    from rosbags.highlevel import AnyReader
    try:
        reader = AnyReader([Path(path)], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # rosbags' reader errors share no useful base class
        raise ReplayError(f'{path}: not a readable bag ({type(exc).__name__}: {exc})') \
            from None
    return reader


def _find_raw(reader, path):
    types = {c.topic: c.msgtype for c in reader.connections}
    if types.get(schema.RAW_TOPIC) == schema.IMU_TYPE:
        return schema.RAW_TOPIC
    candidates = sorted(t for t, k in types.items()
                        if t.endswith(schema.RAW_TOPIC) and k == schema.IMU_TYPE)
    if len(candidates) != 1:
        listed = ', '.join(sorted(types)) or 'none'
        raise ReplayError(f'{path}: no {schema.RAW_TOPIC} (sensor_msgs/msg/Imu) in the bag '
                          f'(topics: {listed})')
    return candidates[0]


def _imu_ok(data):
    """Return whether ``data`` is an Imu the calibrator's subscription can take."""
    if len(data) >= 16 and data[0] == 0 and data[1] == 1:
        (length,) = struct.unpack_from('<I', data, 12)
        if (len(data) == schema.imu_message_size(length)
                and struct.unpack_from('<I', data, 8)[0] < 1_000_000_000):
            return True
    try:
        typestore().deserialize_cdr(bytes(data), schema.IMU_TYPE)
    except Exception:  # malformed: counted, copied, never published
        return False
    return True


def _temperature_value(data):
    """Return the degC of a serialized sensor_msgs/Temperature, or None (bad, not finite)."""
    try:
        value = float(typestore().deserialize_cdr(bytes(data),
                                                  schema.TEMPERATURE_TYPE).temperature)
    except Exception:  # malformed: copied, never published
        return None
    return value if math.isfinite(value) else None


def node_temperature(node):
    """Return ``(observable, degC)``: the temperature a CalibratorNode's learners hold.

    ``observable`` is False when the node shows none (a node without the public
    ``temperature`` property); the replay then does not wait for one.
    """
    if not hasattr(type(node), 'temperature'):
        return False, None
    return True, node.temperature


def _factory_map(data):
    """Return the CalibrationMap a factory message carries, or None if the node rejects it."""
    try:
        msg = typestore().deserialize_cdr(bytes(data), schema.FLOAT64_ARRAY_TYPE)
        values = np.asarray(msg.data, dtype=float)
        if values.shape != (6,):
            return None
        return CalibrationMap(values[:3], values[3:], method='factory')
    except Exception:  # a malformed message: the calibrator ignores it too
        return None


# -- the engine ---------------------------------------------------------------------------
class _Replay:
    """The nodes, executor, output bag and bookkeeping of one replay."""

    def __init__(self, ctx, in_path, out_path, overrides, window, stall_s):
        self.ctx = ctx
        self.window = int(window)
        self.stall_s = float(stall_s)
        self.result = ReplayResult(Path(in_path), Path(out_path),
                                   parameters=dict(overrides or {}))
        self._state_dir = None
        self.nodes = []
        self.executor = None
        self.writer = None
        self.reader = None
        self.pending = collections.deque()  # (header stamp, bag time) of raw in flight
        self.cal_times = []  # bag time of each answer on accel/calibrated, in order
        self.actives = collections.deque()  # Bool bytes waiting for their calibrated
        self.cal_stamps = {}  # header stamp -> bag time of recent answers (windows' times)
        self.first_time = None  # bag time of the first raw message sent
        self.lost_out = 0
        self.temperatures = collections.deque()  # (bag time, CDR) not yet published
        self.temp_pub = None

    # setup
    def open(self, parameters):
        self.reader = _open_reader(self.result.in_path)
        self.raw_topic = _find_raw(self.reader, self.result.in_path)
        prefix = self.raw_topic[:-len(schema.RAW_TOPIC)]
        self.cal_topic = prefix + schema.CALIBRATED_TOPIC
        self.active_topic = prefix + schema.ACTIVE_TOPIC
        self.window_topic = prefix + schema.WINDOW_TOPIC
        factory_topics = (prefix + schema.FACTORY_TOPIC, schema.FACTORY_TOPIC)
        conns = self.reader.connections
        self.factory_topic = next(
            (t for t in factory_topics if any(c.topic == t and c.msgtype ==
                                              schema.FLOAT64_ARRAY_TYPE for c in conns)), None)
        temp_topics = (prefix + schema.TEMPERATURE_TOPIC, schema.TEMPERATURE_TOPIC)
        self.temperature_topic = next(
            (t for t in temp_topics if any(c.topic == t and c.msgtype ==
                                           schema.TEMPERATURE_TYPE for c in conns)), None)
        self.total_raw = sum(c.msgcount for c in conns if c.topic == self.raw_topic)
        if self.total_raw == 0:
            raise ReplayError(f'{self.result.in_path}: {self.raw_topic} has no messages')

        names = {p.name for p in parameters}
        if 'state_file' not in names:
            self._state_dir = tempfile.mkdtemp(prefix='accel_selfcal_replay_')
            parameters = list(parameters) + [
                Parameter('state_file', Parameter.Type.STRING,
                          os.path.join(self._state_dir, 'state.json'))]
        namespace = f'/accel_selfcal_replay_{os.getpid()}'
        try:
            self.cal = CalibratorNode(context=self.ctx, namespace=namespace,
                                      parameter_overrides=parameters)
        except Exception as exc:  # ValueError and rclpy's parameter exceptions
            raise ReplayError(f'bad calibrator parameters: {exc}') from None
        self.nodes.append(self.cal)
        node = rclpy.create_node('accel_selfcal_replay', namespace=namespace,
                                 context=self.ctx)
        self.nodes.append(node)
        self.raw_pub = node.create_publisher(Imu, 'accel/raw', _RELIABLE)
        self.factory_pub = node.create_publisher(Float64MultiArray,
                                                 'accel/factory_calibration', LATCHED_QOS)
        if self.temperature_topic is not None:
            self.temp_pub = node.create_publisher(Temperature, 'accel/temperature', _RELIABLE)
        # accel/active: one Bool per answer (active_per_sample) or the verdict on change
        self.per_sample = self.cal._per_sample
        flag_qos = _RELIABLE if self.per_sample else _LATCHED_DEEP
        self.subs = [node.create_subscription(Imu, 'accel/calibrated', self._on_calibrated,
                                              _RELIABLE, raw=True),
                     node.create_subscription(Bool, 'accel/active', self._on_active,
                                              flag_qos, raw=True),
                     node.create_subscription(Vector3Stamped, 'accel/activity_window',
                                              self._on_window, _RELIABLE, raw=True)]
        self.executor = make_executor(self.ctx)
        for n in self.nodes:
            self.executor.add_node(n)
        self.writer = open_bag_writer(self.result.out_path, records=True)
        self.out_conns = {}
        replaced = (self.cal_topic, self.active_topic, self.window_topic)
        same = {}  # a topic split over connections (several files) is one connection out
        for conn in conns:
            if conn.topic in replaced:
                continue
            ext = conn.ext
            key = (conn.topic, conn.msgtype, ext.serialization_format,
                   repr(ext.offered_qos_profiles))
            if key not in same:
                try:
                    same[key] = self.writer.add_connection(
                        conn.topic, conn.msgtype, typestore=self.reader.typestore,
                        serialization_format=ext.serialization_format,
                        offered_qos_profiles=list(ext.offered_qos_profiles))
                except Exception as exc:  # rosbags: a definition it cannot store
                    if conn.topic == self.raw_topic:
                        raise ReplayError(f'cannot write {conn.topic}: {exc}') from None
                    self.result.not_copied.append(conn.topic)
                    self.cal.get_logger().warning(f'replay: not copying {conn.topic}: {exc}')
                    continue
            self.out_conns[conn.id] = same[key]
        store = typestore()
        self.cal_conn = self.writer.add_connection(
            self.cal_topic, schema.IMU_TYPE, typestore=store,
            offered_qos_profiles=[schema.OFFERED_QOS[schema.CALIBRATED_TOPIC]])
        self.active_conn = self.writer.add_connection(
            self.active_topic, schema.BOOL_TYPE, typestore=store,
            offered_qos_profiles=[schema.OFFERED_QOS[schema.ACTIVE_TOPIC] if self.per_sample
                                  else schema.ACTIVE_ON_CHANGE_QOS])
        self.window_conn = self.writer.add_connection(
            self.window_topic, schema.VECTOR3_STAMPED_TYPE, typestore=store,
            offered_qos_profiles=[schema.OFFERED_QOS[schema.WINDOW_TOPIC]])
        # (the bag is open first: the start state may arrive during this wait)
        # both ends of every link matched: a subscription may see its publisher before the
        # publisher sees it, and accel/active on change keeps one message for a late
        # joiner (a verdict changed before the match would overwrite the start state)
        answers = (self.cal._pub_cal, self.cal._pub_active, self.cal._pub_window)
        self._wait(lambda: (self.raw_pub.get_subscription_count() > 0
                            and self.factory_pub.get_subscription_count() > 0
                            and (self.temp_pub is None
                                 or self.temp_pub.get_subscription_count() > 0)
                            and all(s.get_publisher_count() > 0 for s in self.subs)
                            and all(p.get_subscription_count() > 0 for p in answers)),
                   10.0, 'the calibrator to connect', fatal=True)

    def _wait(self, cond, timeout, what, fatal=False):
        deadline = time.monotonic() + timeout
        spin = self.executor.spin_once
        while not cond():
            if time.monotonic() > deadline:
                if fatal:
                    raise ReplayError(f'timed out waiting for {what}')
                return False
            spin(timeout_sec=0.05)
        return True

    # answers
    def _on_calibrated(self, data):
        t = header_stamp_ns(data)
        pending = self.pending
        bag_time = t
        for k, (stamp, when) in enumerate(pending):
            if stamp == t:
                # Raw messages before it got no answer (the calibrator dropped them).
                for _ in range(k + 1):
                    pending.popleft()
                bag_time = when
                break
        self.writer.write(self.cal_conn, bag_time, data)
        self.cal_times.append(bag_time)
        if not self.per_sample:
            stamps = self.cal_stamps
            stamps[t] = bag_time
            if len(stamps) > 4 * MAX_OUTPUT_BACKLOG:   # windows arrive right after theirs
                for key in list(stamps)[:len(stamps) // 2]:
                    del stamps[key]
        self._flush_actives()

    def _on_active(self, data):
        if not self.per_sample:
            # the verdict on change: at the bag time of the latest answer (the sample
            # that changed it; the state at start: the first raw message's time)
            when = self.cal_times[-1] if self.cal_times else (self.first_time or 0)
            self.writer.write(self.active_conn, when, data)
            self.result.active_out += 1
            return
        self.actives.append(data)
        self._flush_actives()

    def _on_window(self, data):
        stamp = header_stamp_ns(data)
        when = self.cal_stamps.get(stamp)
        if when is None:
            when = self.cal_times[-1] if self.cal_times else (self.first_time or 0)
        self.writer.write(self.window_conn, when, data)
        self.result.windows_out += 1

    def _flush_actives(self):
        # accel/active #k pairs with accel/calibrated #k (order, interfaces.md).
        while self.per_sample and self.actives and \
                self.result.active_out < len(self.cal_times):
            self.writer.write(self.active_conn, self.cal_times[self.result.active_out],
                              self.actives.popleft())
            self.result.active_out += 1

    # the loop
    def _messages(self, path):
        """Yield the input bag's messages; a damaged chunk is a ReplayError (exit 2)."""
        try:
            yield from self.reader.messages()
        except Exception as exc:  # rosbags' ReaderError, zstd/lz4 errors: no common base
            raise ReplayError(f'{path}: damaged bag, stopped reading: '
                              f'{type(exc).__name__}: {exc}') from None

    def run(self, progress):
        res = self.result
        cal = self.cal
        counters = cal.counters
        window = self.window
        spin = self.executor.spin_once
        publish = self.raw_pub.publish
        write = self.writer.write
        sent = 0
        base = counters()['received']  # answers counted from here (0 for a fresh node)
        t0 = time.monotonic()
        with Progress(self.total_raw, f'replay {res.in_path.name}', enabled=progress) as bar:
            for conn, bag_time, data in self._messages(res.in_path):
                out = self.out_conns.get(conn.id)
                if out is None:
                    continue
                write(out, bag_time, data)
                res.copied += 1
                topic = conn.topic
                if topic == self.raw_topic:
                    bar.update(1)
                    if not _imu_ok(data):
                        res.undecodable += 1
                        continue
                    if self.temperatures and self.temperatures[0][0] < bag_time:
                        base = self._publish_temperatures(bag_time, sent, base)
                    # Flow control: a window of raw messages, a bounded answer backlog.
                    last = (counters()['received'], len(self.cal_times), time.monotonic())
                    while (sent - (counters()['received'] - base) >= window
                           or counters()['published'] - len(self.cal_times) - self.lost_out
                           >= MAX_OUTPUT_BACKLOG):
                        spin(timeout_sec=0.05)
                        last, base = self._check_stall(last, sent, base)
                    self.pending.append((header_stamp_ns(data), bag_time))
                    if self.first_time is None:
                        self.first_time = bag_time
                    publish(bytes(data))
                    sent += 1
                elif topic == self.factory_topic:
                    self._publish_factory(data)
                elif topic == self.temperature_topic:
                    self.temperatures.append((bag_time, data))
            if self.temperatures:
                base = self._publish_temperatures(None, sent, base)
            self._drain(sent, base)
        res.elapsed_s = time.monotonic() - t0
        res.messages_in = sent
        res.calibrated_out = len(self.cal_times)
        res.msgs_per_s = sent / res.elapsed_s if res.elapsed_s > 0 else 0.0
        res.lost += self.lost_out
        res.counters = dict(counters())
        res.calibration = node_calibration(cal)

    def _check_stall(self, last, sent, base):
        """Count as lost what has not moved for ``stall_s``; return (last, base)."""
        now = time.monotonic()
        mark = (self.cal.counters()['received'], len(self.cal_times))
        if mark != last[:2]:
            return (*mark, now), base
        if now - last[2] < self.stall_s:
            return last, base
        received = mark[0] - base
        missing = sent - received
        if missing > 0:  # raw messages that never reached the calibrator
            self.result.lost += missing
            base -= missing
        backlog = self.cal.counters()['published'] - len(self.cal_times) - self.lost_out
        if backlog > 0:  # answers that never came back
            self.lost_out += backlog
        self.cal.get_logger().warning(f'replay: {missing} raw messages and {backlog} answers '
                                      f'lost after {self.stall_s} s without progress')
        return (*mark, now), base

    def _drain(self, sent, base):
        counters = self.cal.counters
        res = self.result

        def done():
            flags = (res.active_out >= len(self.cal_times) if self.per_sample
                     else res.windows_out >= self.cal.windows_published)
            return (counters()['received'] - base >= sent
                    and counters()['published'] <= len(self.cal_times) + self.lost_out
                    and flags)

        last = (counters()['received'], len(self.cal_times), time.monotonic())
        while not done():
            self.executor.spin_once(timeout_sec=0.05)
            before = res.lost + self.lost_out
            last, base = self._check_stall(last, sent, base)
            if res.lost + self.lost_out > before:
                # Nothing moved for stall_s: what is still missing is lost.
                if self.per_sample:
                    res.lost += len(self.cal_times) - res.active_out
                break

    def _publish_temperatures(self, before, sent, base):
        """Publish the held temperatures older than bag time ``before`` (all if None).

        First every raw message sent is taken by the calibrator, then each temperature
        goes out and the replay waits (2 s at most) until the calibrator holds its value,
        so it applies from the next raw message on. Returns the flow control's ``base``.
        """
        counters = self.cal.counters
        last = (counters()['received'], len(self.cal_times), time.monotonic())
        while counters()['received'] - base < sent:
            self.executor.spin_once(timeout_sec=0.05)
            before_lost = self.result.lost
            last, base = self._check_stall(last, sent, base)
            if self.result.lost > before_lost:
                break
        while self.temperatures and (before is None or self.temperatures[0][0] < before):
            _, data = self.temperatures.popleft()
            value = _temperature_value(data)
            if value is None:
                continue
            seen, now = node_temperature(self.cal)
            self.temp_pub.publish(bytes(data))
            self.result.temperatures_in += 1
            if seen and now != value:
                cal = self.cal
                seen = self._wait(lambda: node_temperature(cal)[1] == value, 2.0,
                                  'the temperature')
            self.result.temperatures_held += int(seen)
        return base

    def _publish_factory(self, data):
        factory = _factory_map(data)
        self.factory_pub.publish(bytes(data))
        if factory is None:
            return
        # The calibrator takes a new prior before the raw messages that follow it.
        cal = self.cal
        self._wait(lambda: _prior_matches(cal, factory), 2.0, 'the factory calibration')

    def close(self):
        """Destroy the nodes, close the bags, remove the temporary state."""
        try:
            if self.executor is not None:
                for n in self.nodes:
                    self.executor.remove_node(n)
            for n in self.nodes:
                n.destroy_node()
            if self.executor is not None:
                self.executor.shutdown()
        finally:
            if self.reader is not None:
                self.reader.close()
            if self.writer is not None:
                self.writer.close()
            if self._state_dir is not None:
                shutil.rmtree(self._state_dir, ignore_errors=True)


def node_calibration(node):
    """Return the calibration a CalibratorNode has in force."""
    return node.calibration


def _prior_matches(node, factory):
    """Return whether the calibrator's prior is ``factory`` (or a prior from parameters)."""
    prior, source = node.prior
    if source == 'params':
        return True
    return (np.array_equal(prior.offset, factory.offset)
            and np.array_equal(prior.sensitivity, factory.sensitivity))


def replay_bag(in_path, out_path, overrides=None, progress=False, window=DEFAULT_WINDOW,
               context=None, stall_s=5.0):
    """Run a bag's ``/accel/raw`` through the real CalibratorNode; write the output bag.

    Parameters
    ----------
    in_path : str or Path
        A rosbag2 bag directory or a bare .mcap with ``/accel/raw`` (or ``<ns>/accel/raw``).
    out_path : str or Path
        Bag directory to write (must not exist): every input topic, plus
        ``/accel/calibrated`` and ``/accel/active`` (replacing the input's) and the
        ``accel_selfcal.calibration`` MCAP metadata record. The input's
        ``/accel/temperature``, if any, is published to the calibrator as well.
    overrides : dict, optional
        Calibrator parameters {name: value} (see :func:`parse_overrides`). ``state_file``
        defaults to a temporary directory removed afterwards (never ``~/.ros``).
    progress : bool or None
        Progress bar on standard error: True, False, or None (when it is a terminal).
    window : int
        Raw messages in flight at most (flow control).
    context : rclpy.Context, optional
        An initialised context to run in (left initialised); by default a private one with
        discovery off, shut down at the end.
    stall_s : float
        Seconds without progress after which a missing message is counted as lost.

    Returns
    -------
    ReplayResult

    Raises
    ------
    ReplayError
        On an unreadable or unsuitable input bag, an existing output, a bad parameter,
        or nodes that do not connect.
    """
    in_path, out_path = Path(in_path), Path(out_path)
    if not in_path.exists():
        raise ReplayError(f'no bag at {in_path}')
    if out_path.exists() or out_path.is_symlink():
        raise ReplayError(f'{out_path} exists already; not overwriting')
    parent = out_path.absolute().parent
    if not parent.is_dir():
        raise ReplayError(f'cannot write {out_path}: {parent} is not a folder')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ReplayError(f'cannot write {out_path}: {parent} is not writable')
    if not 1 <= int(window) < int(SENSOR_SUB_QOS.depth):
        raise ReplayError(f'window must be in 1..{SENSOR_SUB_QOS.depth - 1}, got {window}')
    parameters = calibrator_parameters(overrides)
    own = context is None
    ctx = private_context() if own else context
    replay = _Replay(ctx, in_path, out_path, overrides, window, stall_s)
    written = False
    late = None
    try:
        replay.open(parameters)
        replay.run(progress)
        record = _final_record(replay.result)
        if not put_records(replay.writer, {schema.CALIBRATION_RECORD: record}):
            late = record
        written = True
    finally:
        try:
            replay.close()
        finally:
            if own:
                ctx.try_shutdown()
            if not written and replay.writer is not None:
                shutil.rmtree(out_path, ignore_errors=True)
    if late is not None:
        for mcap in sorted(out_path.glob('*.mcap')):
            add_metadata_records(mcap, {schema.CALIBRATION_RECORD: late})
    return replay.result


def _final_record(result):
    """Return the ``accel_selfcal.calibration`` record of a replay."""
    return calibration_record(result.calibration, source='replay',
                              input=str(result.in_path), messages_in=result.messages_in,
                              calibrated_out=result.calibrated_out, lost=result.lost,
                              parameters=_jsonable(result.parameters))


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)
