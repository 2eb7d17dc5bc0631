"""The algorithms: numpy and the standard library only (no rclpy, no serial, no file I/O).

The three calibrations, each an ``(N, 3)`` array of raw samples in and a
:class:`CalibrationMap` out: :func:`calibrate_gietzelt` (the paper's, Gietzelt et al.
2008), :func:`calibrate_gravity` (the detector-gated gravity sphere) and
:func:`calibrate_rotational` (six still poses). See docs/algorithm.md and docs/gravity.md
for the exact math.
"""
from typing import Any, TYPE_CHECKING

if TYPE_CHECKING:   # the names below, imported on first use (a calibrate run needs a few)
    from accel_selfcal.core.calibration import CalibrationMap
    from accel_selfcal.core.detector import (ActivityDetector, ActivityResult, detect_activity,
                                             Window)
    from accel_selfcal.core.errors import AccelSelfcalError, InsufficientDataError, StateError
    from accel_selfcal.core.gravity import calibrate_gravity, GravityLearner
    from accel_selfcal.core.median import HistogramMedian
    from accel_selfcal.core.metrics import (detector_agreement, ggir_calibration_error,
                                            mean_abs_error, per_axis_mae)
    from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
    from accel_selfcal.core.rotational import calibrate_rotational
    from accel_selfcal.core.selfcal import calibrate_gietzelt, OnlineSelfCalibrator
    from accel_selfcal.core.types import Recording

#: Where each public name lives (its module under accel_selfcal.core).
_WHERE = {
    'CalibrationMap': 'calibration', 'ActivityDetector': 'detector',
    'ActivityResult': 'detector', 'detect_activity': 'detector', 'Window': 'detector',
    'AccelSelfcalError': 'errors', 'InsufficientDataError': 'errors', 'StateError': 'errors',
    'calibrate_gravity': 'gravity', 'GravityLearner': 'gravity',
    'HistogramMedian': 'median', 'detector_agreement': 'metrics',
    'ggir_calibration_error': 'metrics', 'mean_abs_error': 'metrics',
    'per_axis_mae': 'metrics', 'PipelineConfig': 'pipeline',
    'StreamingPipeline': 'pipeline', 'calibrate_rotational': 'rotational',
    'calibrate_gietzelt': 'selfcal', 'OnlineSelfCalibrator': 'selfcal',
    'Recording': 'types',
}


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562); submodules import as usual."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    import importlib
    value = getattr(importlib.import_module(f'{__name__}.{module}'), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))


__all__ = [
    'AccelSelfcalError',
    'ActivityDetector',
    'ActivityResult',
    'CalibrationMap',
    'GravityLearner',
    'HistogramMedian',
    'InsufficientDataError',
    'OnlineSelfCalibrator',
    'PipelineConfig',
    'Recording',
    'StateError',
    'StreamingPipeline',
    'Window',
    'calibrate_gietzelt',
    'calibrate_gravity',
    'calibrate_rotational',
    'detect_activity',
    'detector_agreement',
    'ggir_calibration_error',
    'mean_abs_error',
    'per_axis_mae',
]
