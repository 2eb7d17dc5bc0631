"""The sensor the gravity estimator's tests calibrate, and the window they cut.

``TRUE`` is an 8-bit sensor's map (offsets in counts near 128, about 23 counts per g, each
axis its own), ``NOMINAL`` the datasheet's map at the 4 g range the estimator starts from;
``W`` samples a window at a detector threshold of ``S``.
"""
import numpy as np

from accel_selfcal.core.calibration import CalibrationMap

W = 20
S = 0.5
TRUE = CalibrationMap([131.0, 124.5, 133.0], [24.6, 21.9, 23.8])
NOMINAL = CalibrationMap.nominal(4.0)


def unit(v):
    """Return ``v`` scaled to length 1 along its last axis."""
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)
