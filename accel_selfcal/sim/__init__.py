"""Pure-numpy simulator of a torso-worn 8-bit ZSTAR (MMA7260Q at 4 g), seeded.

``simulate(scenario, seed)`` returns a :class:`~accel_selfcal.core.types.Recording` with
counts, ground truth, labels, the factory and the true calibration; see
docs/simulator.md.
"""
from accel_selfcal.sim.scenarios import (
    POSES, SCENARIOS, SHOWCASE_TABLE, oracle_g, sensor_params, simulate, temperature_c)
from accel_selfcal.sim.sensor import SensorParams, T_REF_DEGC, draw_sensor, measure

__all__ = [
    'POSES',
    'SCENARIOS',
    'SHOWCASE_TABLE',
    'SensorParams',
    'T_REF_DEGC',
    'draw_sensor',
    'measure',
    'oracle_g',
    'sensor_params',
    'simulate',
    'temperature_c',
]
