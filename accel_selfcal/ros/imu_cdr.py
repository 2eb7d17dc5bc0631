"""sensor_msgs/Imu as serialized CDR bytes: its layout, read and rewritten without a message.

The calibrator takes ``accel/raw`` raw (``raw=True``) and publishes the same bytes with
``linear_acceleration`` and its covariance rewritten, so no Python Imu (three numpy
covariance arrays) is built on the way in or out. This module knows where the fields lie;
ros/calibrator_input.py checks a message before its :class:`Layout` is trusted.
"""
import struct


class Cdr:
    """Precompiled struct layouts of the Imu fields the calibrator reads or writes."""

    def __init__(self, order):
        self.u32 = struct.Struct(order + 'I')
        self.vec3 = struct.Struct(order + '3d')
        self.cov = struct.Struct(order + '9d')


CDR_LE = Cdr('<')
CDR_BE = Cdr('>')
#: sensor_msgs/Imu in CDR: 4-byte encapsulation, stamp (8), frame_id (4 + n + NUL), pad
#: to 8, then 37 doubles: orientation (4), its covariance (9), angular velocity (3) and
#: covariance (9), linear acceleration (3) and covariance (9).
IMU_TAIL = 37 * 8
#: The shortest Imu: a frame_id of one character (with its NUL).
MIN_IMU_CDR = 16 + 1 + IMU_TAIL
ACC_FROM_END = 12 * 8
COV_FROM_END = 9 * 8
#: An all-zero covariance: "unknown" (REP-145).
ZERO_COV = bytes(COV_FROM_END)


def cdr_of(data):
    """Return the :class:`Cdr` of a message's byte order (its encapsulation's second byte)."""
    return CDR_LE if data[1:2] == b'\x01' else CDR_BE


def frame_block_end(data, cdr):
    """Return ``(frame_id length with its NUL, where the message must end)`` of an Imu."""
    flen = cdr.u32.unpack_from(data, 12)[0]
    pos = 16 + flen
    return flen, pos + (-(pos - 4) % 8) + IMU_TAIL


class Layout:
    """A checked message's layout: what the per-message path then reads without checking.

    ``head`` is the frame_id block (its length and bytes, NUL included) from byte 12;
    ``fields`` unpacks stamp and linear_acceleration from byte 4 in one call.
    """

    __slots__ = ('n', 'order', 'head', 'acc', 'cdr', 'fields')

    def __init__(self, data, cdr, flen):
        n = len(data)
        self.n = n
        self.order = data[1]
        self.head = bytes(data[12:16 + flen])
        self.acc = n - ACC_FROM_END
        self.cdr = cdr
        self.fields = struct.Struct(cdr.u32.format[0] + f'iI{self.acc - 12}x3d')

    def matches(self, data):
        """Return whether ``data`` has this layout (length, byte order, frame_id block)."""
        return (len(data) == self.n and data[1] == self.order
                and data.startswith(self.head, 12))

    @property
    def frame_cdr(self):
        """Return the frame_id's bytes with their NUL."""
        return self.head[4:]

    @property
    def frame_id(self):
        """Return the frame_id as text."""
        return self.head[4:-1].decode('utf-8', 'replace')


def with_acceleration(data, lay, x, y, z, cov_blob):
    """Return ``data`` with linear_acceleration ``(x, y, z)`` and its covariance ``cov_blob``.

    Every other byte (header, orientation, angular velocity) passes through exactly;
    ``cov_blob`` is 72 bytes in ``lay``'s byte order.
    """
    return b''.join((data[:lay.acc], lay.cdr.vec3.pack(x, y, z), cov_blob))
