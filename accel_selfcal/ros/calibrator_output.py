"""What the calibrator publishes, built from values: calibrated Imu bytes, activity, the map.

- ``accel/calibrated``: the input's CDR bytes with linear_acceleration in the output unit
  and its covariance (:class:`OutputCovariance`; ros/imu_cdr.py rewrites the bytes);
- ``accel/active``: a std_msgs/Bool, serialized once (:func:`active_cdr`);
- ``accel/activity_window``: one geometry_msgs/Vector3Stamped per closed window
  (:func:`window_message`: x the verdict, y the score m_i / m, z the window's span in s);
- ``accel/calibration``: the map in force as six numbers (:func:`map_message`).

No Node here: :class:`ActiveLatch`, :class:`WindowSpan` and :class:`MapLatch` say when
(on a change of verdict, of window, of map), the functions what; the node publishes.
"""
import collections
import math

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


def scaled(gx, gy, gz, scale):
    """Return the calibrated sample in the output unit (``scale`` per g), or None if not finite.

    None: the sample is a ``non_finite_output`` drop, never published.

    >>> scaled(0.5, -1.0, 2.0, 2.0)
    (1.0, -2.0, 4.0)
    >>> scaled(0.5, float('inf'), 2.0, 1.0) is None
    True
    """
    gx *= scale
    gy *= scale
    gz *= scale
    if math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz):
        return gx, gy, gz
    return None


class ActiveLatch:
    """When ``accel/active`` is published: after every sample, or on a change of verdict.

    ``per_sample`` True (active_per_sample): every calibrated sample's verdict, nothing
    kept. False: the verdict when it differs from the last one published (the first
    always), each kept in :attr:`changes` (the last 100).

    >>> latch = ActiveLatch(per_sample=False)
    >>> [latch.publishes(v) for v in (False, False, True, True, False)]
    [True, False, True, False, True]
    >>> list(latch.changes), latch.last
    ([False, True, False], False)
    """

    def __init__(self, per_sample):
        self.per_sample = bool(per_sample)
        #: The verdict last published on change (None: none yet).
        self.last = None
        #: Every verdict published on change, the last 100.
        self.changes = collections.deque(maxlen=100)

    def publishes(self, active):
        """Return whether the verdict ``active`` of this sample is published."""
        if self.per_sample:
            return True
        if active is self.last:
            return False
        self.last = active
        self.changes.append(active)
        return True


class WindowSpan:
    """The window in progress: its first stamp, and which of the pipeline's windows is out.

    :meth:`sample` takes each published sample's stamp and the pipeline; when the
    pipeline closed a window since the last call it returns that window's
    ``accel/activity_window`` message (the span from the window's first sample).
    :meth:`restart` forgets the window in progress (a gap, a reset, a new size).
    """

    def __init__(self):
        #: The pipeline's last window already published (or seen).
        self.seen = None
        #: Stamp (ns) of the first sample of the window in progress, None before one.
        self.first = None

    def restart(self):
        """Forget the window in progress: the next sample starts the next window."""
        self.first = None

    def start(self, t):
        """Take the stamp ``t`` of a sample that entered the pipeline."""
        if self.first is None:
            self.first = t

    def closed(self, pipe, t, frame_id):
        """Return the message of the window the sample stamped ``t`` closed, or None."""
        win = pipe.last_window
        if win is self.seen:
            return None
        self.seen = win
        first, self.first = self.first, None
        if win is None:   # a new pipeline (reset, factory prior): nothing closed yet
            return None
        return window_message(t, frame_id, win.active, pipe.last_score, first)


def active_cdr(active):
    """Return the serialized std_msgs/Bool of a verdict (built once, shared)."""
    return _TRUE_CDR if active else _FALSE_CDR


def output_covariance(own, input_cov, sensitivity, scale):
    """Return the output's 3x3 linear_acceleration_covariance in the output unit.

    ``own`` is the calibration's covariance already in the output unit (the parameters'
    posterior plus the still-window sample noise); ``input_cov`` the input's 3x3
    covariance in input units^2, or None where the input has none (all zero): it is
    carried into the output unit, ``scale / sensitivity`` per axis, and added. A sum that
    is not finite gives ``own`` (never a NaN published), and so does an input matrix that
    is no covariance (not symmetric, or an eigenvalue below zero beyond rounding: a
    negative variance, REP-145's -1 "no estimate" among them), which is then ignored.
    """
    if input_cov is None:
        return own
    given = np.asarray(input_cov, dtype=float)
    inv = scale / np.asarray(sensitivity, dtype=float)
    total = given * np.outer(inv, inv) + own
    if not (np.all(np.isfinite(total)) and is_covariance(given)):
        return own
    return total


def is_covariance(matrix):
    """Return whether a finite 3x3 ``matrix`` is a covariance, to rounding.

    Symmetric (to 1e-9 of its largest entry) and no eigenvalue below -1e-9 times the
    largest (a positive semi-definite matrix written in decimals rounds a little).

    >>> is_covariance([[1, 0.5, 0], [0.5, 1, 0], [0, 0, 0]])
    True
    >>> is_covariance([[-1, 0, 0], [0, 0, 0], [0, 0, 0]]), is_covariance([[1, 2], [0, 1]])
    (False, False)
    """
    m = np.asarray(matrix, dtype=float)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or not np.all(np.isfinite(m)):
        return False
    top = float(np.abs(m).max(initial=0.0))
    if top == 0.0:
        return True
    m = m / top   # (1e308 entries: no overflow below)
    if np.any(np.abs(m - m.T) > 1e-9):
        return False
    try:
        low = np.linalg.eigvalsh((m + m.T) / 2).min()
    except np.linalg.LinAlgError:   # a guard: a finite matrix scaled to 1 converges
        low = -np.inf
    return bool(low >= -1e-9)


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


class MapLatch:
    """Publishes ``accel/calibration`` (latched) only when the map in force is another one.

    >>> latch, a, b = MapLatch(), object(), object()
    >>> latch.changed(a), latch.changed(a), latch.changed(b)
    (True, False, True)
    """

    def __init__(self):
        #: The map last published (None: none yet).
        self.published = None

    def changed(self, cal):
        """Return whether ``cal`` is not the map last published (and take it as published)."""
        if cal is self.published:
            return False
        self.published = cal
        return True


def map_message(cal):
    """Return the ``accel/calibration`` message: offset then sensitivity, input units."""
    msg = Float64MultiArray()
    msg.data = [float(v) for v in cal.offset] + [float(v) for v in cal.sensitivity]
    return msg
