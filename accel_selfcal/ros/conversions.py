"""Message <-> numpy conversions, stamps and the QoS profiles of interfaces.md.

Message types only: no Node here.
"""
from builtin_interfaces.msg import Time
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, qos_profile_sensor_data,
                       ReliabilityPolicy)
from sensor_msgs.msg import Imu

#: ``accel/raw`` as the driver publishes it: the system-default reliability and durability
#: (reliable, volatile; keep last 10), as REP-2003 asks of sensor drivers, so a default
#: (reliable) subscriber such as ``ros2 topic echo`` connects as well as a sensor-data one.
RAW_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

#: What subscribers of sensor streams use: best effort accepts both best-effort and
#: reliable publishers, so bag playback and drivers of either kind connect.
SENSOR_SUB_QOS = qos_profile_sensor_data


def calibrated_qos(depth=200):
    """Return the ``accel/calibrated`` / ``accel/active`` QoS: reliable, a few seconds deep."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


#: ``accel/activity_window``: reliable, volatile, 100 windows deep (200 s of 2 s windows).
WINDOW_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)

#: ``accel/factory_calibration``: transient local so a late subscriber still gets it.
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def ns_to_stamp(t_ns):
    """Return a builtin_interfaces/Time for integer nanoseconds."""
    t_ns = int(t_ns)
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def stamp_to_ns(stamp):
    """Return integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def make_imu(t_ns, frame_id, xyz, covariance=None):
    """Return an accelerometer-only Imu (orientation and angular velocity not measured).

    ``linear_acceleration`` is ``xyz`` in whatever unit the topic documents (counts on
    ``accel/raw``, g or m/s^2 on ``accel/calibrated``); covariances follow REP-145:
    ``orientation_covariance[0] = angular_velocity_covariance[0] = -1``, and an all-zero
    ``linear_acceleration_covariance`` means unknown.
    """
    msg = Imu()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity_covariance[0] = -1.0
    acc = msg.linear_acceleration
    acc.x, acc.y, acc.z = float(xyz[0]), float(xyz[1]), float(xyz[2])
    if covariance is not None:
        msg.linear_acceleration_covariance = [float(v) for v in covariance]
    return msg


def imu_xyz(msg):
    """Return ``(x, y, z)`` of an Imu's linear_acceleration as floats."""
    acc = msg.linear_acceleration
    return float(acc.x), float(acc.y), float(acc.z)


def sensor_sub_qos(depth):
    """Return the sensor-data subscription QoS (best effort, volatile) with ``depth``."""
    return QoSProfile(depth=int(depth), history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
