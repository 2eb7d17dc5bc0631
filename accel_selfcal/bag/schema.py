"""Bag topics, message types, offered QoS and the wire layout of sensor_msgs/msg/Imu.

(sensor_msgs/msg/Temperature has the same header, then two float64:
:func:`decode_temperature_at`.)

The topics are those of ``interfaces.md`` (absolute names, as in evaluation bags). The
Imu layout is what makes reading fast: an Imu in little-endian CDR is

====================  =========================================================
bytes                 content
====================  =========================================================
0..3                  encapsulation header ``00 01 00 00`` (CDR, little endian)
4..7, 8..11           header.stamp.sec (int32), header.stamp.nanosec (uint32)
12..15                frame_id length L, counting its NUL (uint32)
16..16+L-1            frame_id bytes and NUL, then zero padding so the payload
                      offset (from byte 4) is a multiple of 8
then 37 float64       orientation (4), orientation_covariance (9),
                      angular_velocity (3), angular_velocity_covariance (9),
                      linear_acceleration (3), linear_acceleration_covariance (9)
====================  =========================================================

so for one frame_id length the layout is fixed and a block of messages is decoded with
``np.frombuffer`` (:func:`decode_imu_block`); :func:`encode_imu_block` is its inverse.
Both are checked against rosbags' own (de)serializer in the tests.
"""
import numpy as np

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime

#: Topic names in bags.
RAW_TOPIC = '/accel/raw'
TRUTH_TOPIC = '/accel/truth'
LABEL_TOPIC = '/activity/label'
FACTORY_TOPIC = '/accel/factory_calibration'
CALIBRATED_TOPIC = '/accel/calibrated'
ACTIVE_TOPIC = '/accel/active'
#: The stamped per-window verdict (interfaces.md): in bags written by replay and record.
WINDOW_TOPIC = '/accel/activity_window'
#: The body temperature beside the sensor (degC), where a recording has one (issue 28).
TEMPERATURE_TOPIC = '/accel/temperature'

IMU_TYPE = 'sensor_msgs/msg/Imu'
STRING_TYPE = 'std_msgs/msg/String'
FLOAT64_ARRAY_TYPE = 'std_msgs/msg/Float64MultiArray'
BOOL_TYPE = 'std_msgs/msg/Bool'
VECTOR3_STAMPED_TYPE = 'geometry_msgs/msg/Vector3Stamped'
TEMPERATURE_TYPE = 'sensor_msgs/msg/Temperature'

#: topic -> message type of every topic this package writes.
TOPIC_TYPES = {
    RAW_TOPIC: IMU_TYPE,
    TRUTH_TOPIC: IMU_TYPE,
    LABEL_TOPIC: STRING_TYPE,
    FACTORY_TOPIC: FLOAT64_ARRAY_TYPE,
    CALIBRATED_TOPIC: IMU_TYPE,
    ACTIVE_TOPIC: BOOL_TYPE,
    WINDOW_TOPIC: VECTOR3_STAMPED_TYPE,
    TEMPERATURE_TOPIC: TEMPERATURE_TYPE,
}

DEFAULT_FRAME_ID = 'accel_link'

#: MCAP metadata record names (shown by Foxglove under "Metadata").
RECORDING_RECORD = 'accel_selfcal.recording'
CALIBRATION_RECORD = 'accel_selfcal.calibration'

_ZERO = QosTime(sec=0, nsec=0)


def make_qos(reliability='reliable', durability='volatile', depth=10):
    """Return a rosbags Qos (keep last ``depth``) from names: offered QoS in bag metadata.

    ``reliability``: ``reliable`` or ``best_effort``; ``durability``: ``volatile`` or
    ``transient_local``.
    """
    try:
        rel = QosReliability[str(reliability).upper()]
        dur = QosDurability[str(durability).upper()]
    except KeyError:
        raise ValueError(f'unknown QoS {reliability!r}/{durability!r}') from None
    return _qos(rel, dur, int(depth))


def _qos(reliability, durability, depth):
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=reliability,
               durability=durability, deadline=_ZERO, lifespan=_ZERO,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=_ZERO,
               avoid_ros_namespace_conventions=False)


#: Offered QoS written in the bag's metadata (what ``ros2 bag play`` publishes with):
#: ``/accel/raw`` as the driver offers it now (reliable, volatile, keep last 10;
#: interfaces.md; it was best effort before), ``/accel/temperature`` the same.
OFFERED_QOS = {
    RAW_TOPIC: _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 10),
    TRUTH_TOPIC: _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 200),
    LABEL_TOPIC: _qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1),
    FACTORY_TOPIC: _qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1),
    CALIBRATED_TOPIC: _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 200),
    # the per-sample form (write_recording's): one Bool after each calibrated message
    ACTIVE_TOPIC: _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 200),
    WINDOW_TOPIC: _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 100),
    TEMPERATURE_TOPIC: _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 10),
}
#: ``/accel/active`` as the calibrator publishes it by default: on change, latched.
ACTIVE_ON_CHANGE_QOS = _qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1)

_ENCAPSULATION_LE = bytes((0, 1, 0, 0))
_N_FLOATS = 37
#: Offsets, in float64s after the frame_id padding, of the fields we use.
_ORIENTATION_COV = 4
_ANGULAR_COV = 16
_LINEAR = 25
_LINEAR_COV = 28
_NS = 1_000_000_000


class BagError(ValueError):
    """A bag that is missing, unreadable or lacks what is asked of it.

    A ValueError, so the command line answers exit status 2 with the message.
    """


def imu_payload_offset(frame_id_length):
    """Return the byte offset of the first float64 for a frame_id of that encoded length.

    ``frame_id_length`` counts the terminating NUL (the CDR length field). The offset is
    from the start of the message, encapsulation header included.
    """
    end = 12 + int(frame_id_length)  # payload offset of the byte after the string
    return 4 + ((end + 7) // 8) * 8


def imu_message_size(frame_id_length):
    """Return the size in bytes of an Imu whose frame_id has that encoded length."""
    return imu_payload_offset(frame_id_length) + 8 * _N_FLOATS


def split_ns(t_ns):
    """Return ``(sec, nanosec)`` int64 arrays of integer nanoseconds (floor division)."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    return t_ns // _NS, t_ns % _NS


def encode_imu_block(t_ns, xyz, frame_id=DEFAULT_FRAME_ID, linear_covariance=None):
    """Return the CDR bytes of accelerometer-only Imu messages, one per row.

    Parameters
    ----------
    t_ns : array_like of int, shape (N,)
        header.stamp of each message in integer nanoseconds (0 <= sec < 2**31).
    xyz : array_like of float, shape (N, 3)
        linear_acceleration of each message.
    frame_id : str
        header.frame_id of every message.
    linear_covariance : array_like, shape (9,), optional
        linear_acceleration_covariance of every message; all zero (unknown) when None.

    Returns
    -------
    ndarray of uint8, shape (N, size)
        Row k is message k (``rows[k].tobytes()`` is what a bag stores). The orientation
        and angular velocity are zero with covariance[0] = -1 (not measured, REP-145).
    """
    t_ns = np.asarray(t_ns, dtype=np.int64).reshape(-1)
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    if xyz.shape[0] != t_ns.shape[0]:
        raise ValueError(f'{t_ns.shape[0]} stamps for {xyz.shape[0]} samples')
    sec, nsec = split_ns(t_ns)
    if t_ns.size and (sec.min() < 0 or sec.max() >= 2 ** 31):
        raise ValueError('stamps must lie in [0, 2**31) s for an int32 header.stamp.sec')
    name = frame_id.encode('utf-8') + b'\0'
    offset = imu_payload_offset(len(name))
    prefix = bytearray(offset)
    prefix[0:4] = _ENCAPSULATION_LE
    prefix[12:16] = np.uint32(len(name)).tobytes()
    prefix[16:16 + len(name)] = name
    floats = np.zeros((t_ns.shape[0], _N_FLOATS), dtype='<f8')
    floats[:, _ORIENTATION_COV] = -1.0
    floats[:, _ANGULAR_COV] = -1.0
    floats[:, _LINEAR:_LINEAR + 3] = xyz
    if linear_covariance is not None:
        floats[:, _LINEAR_COV:_LINEAR_COV + 9] = np.asarray(linear_covariance, float).reshape(9)
    rows = np.empty((t_ns.shape[0], offset + 8 * _N_FLOATS), dtype=np.uint8)
    rows[:, :offset] = np.frombuffer(bytes(prefix), dtype=np.uint8)
    rows[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(-1, 4)
    rows[:, 8:12] = nsec.astype('<u4').view(np.uint8).reshape(-1, 4)
    rows[:, offset:] = floats.view(np.uint8).reshape(t_ns.shape[0], -1)
    return rows


def decode_imu_block(rows):
    """Decode same-sized little-endian Imu messages stacked as rows of bytes.

    Parameters
    ----------
    rows : ndarray of uint8, shape (N, size)
        One message per row, all of the same size.

    Returns
    -------
    t_ns : ndarray of int64, shape (N,)
        header.stamp in nanoseconds.
    xyz : ndarray of float64, shape (N, 3)
        linear_acceleration.
    ok : ndarray of bool, shape (N,)
        False where a row is not a little-endian Imu of that layout (another frame_id
        length, a big-endian encapsulation, a bad nanosec): decode those another way.
    """
    rows = np.ascontiguousarray(rows, dtype=np.uint8)
    n, size = rows.shape
    return decode_imu_at(rows.reshape(-1), np.arange(n, dtype=np.int64) * size, size)


def _take(buf, starts, offset, count):
    """Return the ``count`` bytes at ``starts + offset`` of ``buf`` as rows, (N, count).

    A sliding-window view indexed by row copies one short run per message (no index
    array of N * count elements).
    """
    windows = np.lib.stride_tricks.sliding_window_view(buf, count)
    return windows[starts + offset]


def decode_imu_at(buf, starts, size):
    """Decode Imu messages of ``size`` bytes starting at ``starts`` in the buffer ``buf``.

    Only the bytes that matter are gathered (header, stamp, frame_id length, the
    acceleration): about 40 of the message's 300-odd. Returns what
    :func:`decode_imu_block` returns.
    """
    return _decode_stamped_at(buf, starts, size, imu_message_size,
                              lambda length: imu_payload_offset(length) + 8 * _LINEAR, 3)


def _decode_stamped_at(buf, starts, size, message_size, values_at, count):
    """Decode little-endian messages with a header: stamps and ``count`` float64s each.

    ``message_size(frame_id_length)`` is the size a message of the type has, and
    ``values_at(frame_id_length)`` the offset of its float64s; only messages of ``size``
    bytes with a little-endian encapsulation and a valid stamp are ``ok``. Returns
    ``(t_ns, values (N, count), ok)``; only the header and those values are gathered.
    """
    buf = np.asarray(buf, dtype=np.uint8).reshape(-1)
    starts = np.asarray(starts, dtype=np.int64).reshape(-1)
    n = starts.shape[0]
    t_ns = np.zeros(n, dtype=np.int64)
    values = np.zeros((n, count), dtype=np.float64)
    ok = np.zeros(n, dtype=bool)
    if n == 0 or size < 16:
        return t_ns, values, ok
    head = _take(buf, starts, 0, 16)
    header_ok = np.all(head[:, 0:4] == np.frombuffer(_ENCAPSULATION_LE, np.uint8), axis=1)
    str_len = head[:, 12:16].copy().view('<u4').reshape(n).astype(np.int64)
    for length in np.unique(str_len[header_ok]):
        if message_size(length) != size:
            continue
        sel = np.flatnonzero(header_ok & (str_len == length))
        sec = head[sel, 4:8].copy().view('<i4').reshape(-1).astype(np.int64)
        nsec = head[sel, 8:12].copy().view('<u4').reshape(-1).astype(np.int64)
        vals = _take(buf, starts[sel], values_at(length), 8 * count).view('<f8')
        t_ns[sel] = sec * _NS + nsec
        values[sel] = vals.reshape(-1, count)
        ok[sel] = nsec < _NS
    return t_ns, values, ok


def temperature_message_size(frame_id_length):
    """Return the size in bytes of a sensor_msgs/Temperature with that frame_id length.

    The header is laid out as an Imu's; then two float64, ``temperature`` and ``variance``.
    """
    return imu_payload_offset(frame_id_length) + 16


def decode_temperature_at(buf, starts, size):
    """Decode sensor_msgs/Temperature messages of ``size`` bytes starting at ``starts``.

    Returns ``(t_ns, degc, variance, ok)``: header stamps (int64 ns), the two float64
    fields, and False where a message is not a little-endian Temperature of that layout
    (decode those with rosbags' deserializer). rosbags takes about 4.6 us a message, so
    a week of a 1 Hz thermometer (605 k messages) would add 2.8 s to a read; this takes
    the bytes of all of them in one gather.
    """
    t_ns, values, ok = _decode_stamped_at(buf, starts, size, temperature_message_size,
                                          imu_payload_offset, 2)
    return t_ns, values[:, 0], values[:, 1], ok
