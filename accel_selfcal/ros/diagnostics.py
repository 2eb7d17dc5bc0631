"""DiagnosticArray helpers in diagnostic_updater's conventions (it is not a wheel here).

As diagnostic_updater names them, a status is ``"<node>: <task>"`` with ``<node>`` the
node's fully qualified name without its leading slash: ``zstar_driver: connection`` at
the root, ``left/zstar_driver: connection`` under the namespace ``/left``, so two
renamed or namespaced nodes never publish the same name. ``hardware_id`` names the
device the status is about, stable across restarts and re-plugs where it can be:

- driver: the stick's ``/dev/serial/by-id/...`` link (it carries the USB serial number),
  else the stick's identity (its ``I`` answer and the board's factory calibration ``K``,
  which differs from board to board) once connected, else the port as given;
- calibrator: the sensor it calibrates, that is its resolved input topic and the
  samples' frame_id (``/left/accel/raw frame accel_link``).
"""
import functools
import glob
import os
import struct

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def _level_int(level):
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


#: Levels as plain ints (the message constants are one-byte ``bytes`` in rclpy).
OK = _level_int(DiagnosticStatus.OK)
WARN = _level_int(DiagnosticStatus.WARN)
ERROR = _level_int(DiagnosticStatus.ERROR)
STALE = _level_int(DiagnosticStatus.STALE)

#: The topic every node publishes its status on, at about 1 Hz.
DIAGNOSTICS_TOPIC = '/diagnostics'


def _fmt(value):
    if isinstance(value, str):
        return value
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_fmt(v) for v in value) + ']'
    return str(value)


#: How a status value becomes its KeyValue text (floats to 6 significant digits, lists in
#: brackets, the rest ``str``); text passes as it is.
format_value = _fmt


#: Where udev puts the stable links to USB serial devices.
SERIAL_BY_ID = '/dev/serial/by-id'


def status_prefix(node):
    """Return diagnostic_updater's name prefix for ``node``: its FQN without the ``/``."""
    return node.get_fully_qualified_name().lstrip('/')


def serial_by_id(port, by_id_dir=None):
    """Return the ``/dev/serial/by-id`` link that points at ``port``, or None."""
    by_id_dir = SERIAL_BY_ID if by_id_dir is None else by_id_dir
    if not port or '://' in port:
        return None
    if os.path.dirname(port) == by_id_dir:
        return port
    try:
        target = os.path.realpath(port)
        for link in sorted(glob.glob(os.path.join(by_id_dir, '*'))):
            if os.path.realpath(link) == target:
                return link
    except OSError:
        return None
    return None


def port_hardware_id(port, device_info='', factory=None, by_id_dir=None):
    """Return the driver's hardware_id: by-id link, else the stick's identity, else port.

    ``factory`` is the board's factory calibration (a list of six numbers) or None.
    """
    link = serial_by_id(port, by_id_dir)
    if link:
        return link
    if device_info or factory:
        ident = ' '.join(str(device_info).split()) or 'ZSTAR'
        if factory:
            ident += ' K[' + ','.join(f'{v:g}' for v in factory) + ']'
        return ident
    return str(port)


def input_hardware_id(topic, frame_id):
    """Return a calibrator's hardware_id: the resolved input topic and the frame_id."""
    return f'{topic} frame {frame_id}' if frame_id else str(topic)


def status_tuple(node_name, name, level, message, hardware_id='', values=None):
    """Return what :func:`make_status` holds as a plain tuple, no message built.

    ``(level int, "<node>: <name>", message, hardware_id, [(key, text), ...])``, the values
    formatted as in the message; :func:`encode_array` serializes such tuples.
    """
    return (_level_int(level), f'{node_name}: {name}', str(message), str(hardware_id),
            [(str(k), _fmt(v)) for k, v in (values or {}).items()])


def status_message(status):
    """Return the DiagnosticStatus of a :func:`status_tuple`."""
    level, name, message, hardware_id, values = status
    msg = DiagnosticStatus()
    msg.level = bytes([level])
    msg.name = name
    msg.message = message
    msg.hardware_id = hardware_id
    msg.values = [KeyValue(key=k, value=v) for k, v in values]
    return msg


def make_status(node_name, name, level, message, hardware_id='', values=None):
    """Return a DiagnosticStatus named ``"<node>: <name>"`` with key/value pairs.

    ``node_name`` is :func:`status_prefix` of the node (or any fixed prefix).
    """
    return status_message(status_tuple(node_name, name, level, message, hardware_id, values))


_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
#: CDR encapsulation header: little-endian plain CDR.
_CDR_LE_HEADER = b'\x00\x01\x00\x00'


@functools.lru_cache(maxsize=4096)
def _cdr_string(text):
    """Return ``(CDR string padded to 4 bytes, the padding)``: length, UTF-8, NUL, pad.

    Cached: the keys, and most values, are the same from one period and node to the next.
    """
    data = text.encode('utf-8')
    n = len(data) + 1
    pad = -n % 4
    return _U32.pack(n) + data + bytes(1 + pad), pad


def encode_array(sec, nanosec, statuses):
    """Return a DiagnosticArray of :func:`status_tuple` statuses as serialized CDR bytes.

    What ``rclpy.serialization.serialize_message`` gives for the same message (empty
    frame_id): it deserializes to that message (test/test_fleet.py checks), and a
    publisher takes it as it is, without the message's many KeyValue objects being built
    and converted first. The fleet publishes every calibrator's statuses this way.
    """
    out = bytearray(_CDR_LE_HEADER)
    out += _STAMP.pack(sec, nanosec)
    out += b'\x01\x00\x00\x00\x00\x00\x00\x00'  # frame_id '' (length 1: the NUL), pad
    out += _U32.pack(len(statuses))
    string = _cdr_string
    for level, name, message, hardware_id, values in statuses:
        out.append(level)
        out.extend(bytes(-(len(out) - 4) % 4))  # the name's length is 4-aligned
        out += string(name)[0]
        out += string(message)[0]
        out += string(hardware_id)[0]
        out += _U32.pack(len(values))
        pad = 0
        for key, value in values:
            out += string(key)[0]
            chunk, pad = string(value)
            out += chunk
        if pad:  # nothing after the last value needs it (a level byte, or the end)
            del out[-pad:]
    return bytes(out)


def make_array(stamp, statuses):
    """Return a DiagnosticArray with a header stamp and the given statuses."""
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = list(statuses)
    return arr


def frequency_level(actual_hz, expected_hz, tolerance=0.1):
    """Return (level, message) as diagnostic_updater's FrequencyStatus would.

    ERROR with no events, WARN when off by more than ``tolerance`` (fraction), else OK.
    """
    if actual_hz <= 0.0:
        return ERROR, 'no events'
    if expected_hz > 0 and abs(actual_hz - expected_hz) > tolerance * expected_hz:
        return WARN, f'rate {actual_hz:.2f} Hz, expected {expected_hz:.2f} Hz'
    return OK, f'rate {actual_hz:.2f} Hz'
