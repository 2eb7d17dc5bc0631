"""What the calibrator publishes, built from values: calibrated Imu bytes, activity, the map.

- ``accel/calibrated``: the input's CDR bytes with linear_acceleration in the output unit
  and its covariance (:class:`OutputCovariance`; ros/imu_cdr.py rewrites the bytes);
- ``accel/active``: a std_msgs/Bool, serialized once (:func:`active_cdr`);
- ``accel/activity_window``: one geometry_msgs/Vector3Stamped per closed window
  (:func:`window_message`: x the verdict, y the score m_i / m, z the window's span in s);
- ``accel/calibration``: the map in force as six numbers (:func:`map_message`).

No Node here: the node decides when, these functions what.
"""
import numpy as np
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import serialize_message
from std_msgs.msg import Bool, Float64MultiArray

from accel_selfcal.ros.conversions import ns_to_stamp
from accel_selfcal.ros.imu_cdr import COV_FROM_END, ZERO_COV

_TRUE_CDR = serialize_message(Bool(data=True))
_FALSE_CDR = serialize_message(Bool(data=False))

#: Input covariances kept per calibration before the cache starts over (an input whose
#: covariance changes with every message must not grow it without bound).
MAX_INPUT_COVARIANCES = 64


def active_cdr(active):
    """Return the serialized std_msgs/Bool of a verdict (built once, shared)."""
    return _TRUE_CDR if active else _FALSE_CDR


def output_covariance(own, input_cov, sensitivity, scale):
    """Return the output's 3x3 linear_acceleration_covariance in the output unit.

    ``own`` is the calibration's covariance already in the output unit (the parameters'
    posterior plus the still-window sample noise); ``input_cov`` the input's 3x3
    covariance in input units^2, or None where the input has none (all zero): it is
    carried into the output unit, ``scale / sensitivity`` per axis, and added. A sum that
    is not finite gives ``own`` (never a NaN published).
    """
    if input_cov is None:
        return own
    inv = scale / np.asarray(sensitivity, dtype=float)
    total = np.asarray(input_cov, dtype=float) * np.outer(inv, inv) + own
    return total if np.all(np.isfinite(total)) else own


class OutputCovariance:
    """The output's linear_acceleration_covariance as 72 bytes, cached.

    Cached per pipeline and map (a reset's new pipeline starts from the same prior
    object, hence the pipeline), per output scale and per input covariance, so a steady
    stream computes it once.
    """

    def __init__(self):
        self._cache = (None, None, None, None, {})

    def blob(self, pipe, scale, lay, data):
        """Return the covariance bytes for message ``data`` (layout ``lay``) in ``lay``'s order.

        ``pipe`` is the StreamingPipeline in force (``output_covariance()`` in g^2),
        ``scale`` the output unit per g (1 for g, 9.80665 for m/s^2).
        """
        cal = pipe.calibration
        cache = self._cache
        if cache[0] is not pipe or cache[1] is not cal or cache[2] != scale:
            own = pipe.output_covariance() * scale ** 2
            cache = self._cache = (pipe, cal, scale, own, {})
        blobs = cache[4]
        if len(blobs) > MAX_INPUT_COVARIANCES:
            blobs.clear()
        key = (lay.order, data[-COV_FROM_END:])
        blob = blobs.get(key)
        if blob is None:
            given = (None if key[1] == ZERO_COV
                     else np.array(lay.cdr.cov.unpack(key[1])).reshape(3, 3))
            cov = output_covariance(cache[3], given, cal.sensitivity, scale)
            blob = blobs[key] = lay.cdr.cov.pack(*cov.reshape(-1).tolist())
        return blob


def window_message(t_ns, frame_id, active, score, first_ns=None):
    """Return the ``accel/activity_window`` message of a window closed at stamp ``t_ns``.

    ``vector.x`` is 1.0 (active) or 0.0, ``vector.y`` the detector's score m_i / m,
    ``vector.z`` the time from the window's first sample ``first_ns`` to ``t_ns`` in
    seconds (0 when the first is unknown).
    """
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_stamp(t_ns)
    msg.header.frame_id = frame_id or ''
    msg.vector.x = 1.0 if active else 0.0
    msg.vector.y = float(score)
    msg.vector.z = (t_ns - (first_ns if first_ns is not None else t_ns)) / 1e9
    return msg


def map_message(cal):
    """Return the ``accel/calibration`` message: offset then sensitivity, input units."""
    msg = Float64MultiArray()
    msg.data = [float(v) for v in cal.offset] + [float(v) for v in cal.sensitivity]
    return msg
