"""DiagnosticArray helpers in diagnostic_updater's naming (it is not a wheel here)."""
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
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_fmt(v) for v in value) + ']'
    return str(value)


def make_status(node_name, name, level, message, hardware_id='', values=None):
    """Return a DiagnosticStatus named ``"<node>: <name>"`` with key/value pairs."""
    status = DiagnosticStatus()
    status.level = bytes([_level_int(level)])
    status.name = f'{node_name}: {name}'
    status.message = str(message)
    status.hardware_id = str(hardware_id)
    status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in (values or {}).items()]
    return status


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
