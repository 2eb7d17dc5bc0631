"""``accel_selfcal.core`` exports the three calibrations: an (N, 3) array in, a map out."""
import numpy as np

import accel_selfcal.core as core
from accel_selfcal.sim.scenarios import simulate


def _error_g(cal, rec):
    return float(np.abs(cal.apply(rec.raw) - rec.truth_g).mean())


def test_the_three_calibrations_are_exported_and_take_plain_arrays():
    for name in ('calibrate_gietzelt', 'calibrate_gravity', 'calibrate_rotational',
                 'CalibrationMap'):
        assert name in core.__all__ and hasattr(core, name), name
    rec = simulate('showcase', seed=1, duration=900.0)
    raw = np.array(rec.raw, dtype=float)          # a plain array, no Recording needed
    nominal = core.CalibrationMap.nominal(g_range=4.0)
    gravity = core.calibrate_gravity(raw, window_size=40, threshold=1.2, prior=nominal)
    paper = core.calibrate_gietzelt(raw, window_size=40, threshold=1.2, statistic='median')
    for cal, method in ((gravity, 'gravity'), (paper, 'gietzelt2008')):
        assert isinstance(cal, core.CalibrationMap) and cal.method == method
        assert cal.apply(raw).shape == raw.shape
    # the gravity fit beats the datasheet nominal it started from on this sensor
    assert _error_g(gravity, rec) < _error_g(nominal, rec)
    poses = simulate('rotational', seed=1)
    rot = core.calibrate_rotational(np.array(poses.raw, dtype=float), labels=poses.labels)
    assert isinstance(rot, core.CalibrationMap)
    assert _error_g(rot, poses) < _error_g(nominal, poses)
