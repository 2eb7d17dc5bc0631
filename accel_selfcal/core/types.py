"""Plain records shared across the package (numpy only)."""
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from accel_selfcal.core.arrays import AnyArray, BoolArray, FloatArray, IntArray
from accel_selfcal.core.calibration import CalibrationMap


@dataclass
class Recording:
    """A triaxial recording with whatever ground truth it carries.

    Attributes
    ----------
    t_ns : ndarray of int64, shape (N,)
        Sample times in integer nanoseconds (bag stamps).
    raw : ndarray, shape (N, 3)
        Raw input: 8-bit counts (uint8 or float) for the ZSTAR, or uncalibrated g.
    truth_g : ndarray of float, shape (N, 3), optional
        True acceleration in g in the sensor's own axes (simulated data).
    labels : ndarray of str (object), shape (N,), optional
        The activity label in force at each sample (``stand``, ``walk``, ``lie:left``...).
    factory : CalibrationMap, optional
        The device's own calibration (ZSTAR ``K`` answer), when it reported one.
    true_calibration : CalibrationMap, optional
        The simulator's true per-axis map (the oracle), when known.
    calibrated : ndarray, shape (N, 3), optional
        ``/accel/calibrated`` as found in a replayed bag.
    active : ndarray of bool, shape (N,), optional
        ``/accel/active`` as found in a replayed bag.
    rate_hz : float
        Nominal sample rate.
    temperature : ndarray of float64, shape (N,), optional
        The sensor's temperature in degC at each sample, where the input carries one
        (device files, a CSV ``temperature`` column); None otherwise.
    meta : dict
        Scenario, seed, source path, anything else worth keeping.
    """

    t_ns: IntArray
    raw: AnyArray
    truth_g: Optional[FloatArray] = None
    labels: Optional[AnyArray] = None
    factory: Optional[CalibrationMap] = None
    true_calibration: Optional[CalibrationMap] = None
    calibrated: Optional[FloatArray] = None
    active: Optional[BoolArray] = None
    rate_hz: float = 20.0
    meta: dict[str, Any] = field(default_factory=dict)
    temperature: Optional[np.ndarray] = None

    def __len__(self) -> int:
        """Return the number of samples."""
        return int(self.raw.shape[0])

    def label_changes(self) -> list[tuple[int, str]]:
        """Return ``[(t_ns, label), ...]`` at every change of label (the bag form)."""
        if self.labels is None or len(self.labels) == 0:
            return []
        labels = np.asarray(self.labels, dtype=object)
        change = np.ones(len(labels), dtype=bool)
        change[1:] = labels[1:] != labels[:-1]
        return [(int(self.t_ns[i]), str(labels[i])) for i in np.flatnonzero(change)]
