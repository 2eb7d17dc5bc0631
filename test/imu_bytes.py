"""A sensor_msgs/Imu serialized by hand, byte by byte, in either CDR byte order.

The calibrator reads its input's raw CDR bytes (accel_selfcal/ros/imu_cdr.py); the tests
that check that reading build their messages here, independently of rclpy's serializer,
so a layout mistake in the package cannot be mirrored by the test.
"""
import struct


def imu_cdr(t_ns, frame, xyz, cov=None, order='<'):
    """Return a serialized Imu: stamp ``t_ns``, ``frame``, acceleration ``xyz`` and its
    covariance ``cov`` (9 floats, zeros if None); ``order`` '<' little- or '>' big-endian.

    The orientation is the identity with covariance[0] -1 (none), the angular velocity
    zero with covariance[0] -1, as the ZSTAR driver publishes.
    """
    head = b'\x00\x01\x00\x00' if order == '<' else b'\x00\x00\x00\x00'
    name = frame.encode() + b'\x00'
    out = head + struct.pack(order + 'iI', t_ns // 10**9, t_ns % 10**9)
    out += struct.pack(order + 'I', len(name)) + name
    out += bytes(-(len(out) - 4) % 8)
    doubles = [0.0, 0.0, 0.0, 1.0] + [-1.0] + [0.0] * 8 + [0.0] * 3 + [-1.0] + [0.0] * 8
    doubles += list(xyz) + list(cov if cov is not None else [0.0] * 9)
    return out + struct.pack(order + '37d', *doubles)
