"""The algorithms: numpy and the standard library only (no rclpy, no serial, no file I/O).

See docs/algorithm.md for the exact math.
"""
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import AccelSelfcalError, InsufficientDataError, StateError
from accel_selfcal.core.types import Recording

__all__ = [
    'AccelSelfcalError',
    'CalibrationMap',
    'InsufficientDataError',
    'Recording',
    'StateError',
]
