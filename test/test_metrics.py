"""Tests of the error figures (core/metrics.py)."""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.metrics import (calibration_distance, detector_agreement,
                                        ggir_calibration_error, mean_abs_error, per_axis_mae,
                                        still_window_means)


def test_norm_and_sum_modes():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    d = a - b
    assert mean_abs_error(a, b) == pytest.approx(np.linalg.norm(d, axis=1).mean())
    assert mean_abs_error(a, b, mode='sum') == pytest.approx(np.abs(d).sum(axis=1).mean())
    assert mean_abs_error(a, b) <= mean_abs_error(a, b, mode='sum')
    np.testing.assert_allclose(per_axis_mae(a, b), np.abs(d).mean(axis=0))
    mask = np.arange(100) < 10
    assert mean_abs_error(a, b, mask=mask) == pytest.approx(
        np.linalg.norm(d[:10], axis=1).mean())
    with pytest.raises(ValueError):
        mean_abs_error(a, b, mode='max')
    with pytest.raises(ValueError):
        mean_abs_error(a, b, mask=np.zeros(100, bool))


def test_calibration_distance():
    raw = np.random.default_rng(1).integers(0, 256, (50, 3))
    a = CalibrationMap([128] * 3, [23.0] * 3)
    b = CalibrationMap([128 + 2.3, 128, 128], [23.0] * 3)
    assert calibration_distance(a, b, raw) == pytest.approx(0.1)
    assert calibration_distance(a, a, raw) == 0.0


def test_ggir_error_is_zero_on_the_sphere_and_grows_off_it():
    rng = np.random.default_rng(2)
    dirs = rng.normal(size=(30, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    g = np.repeat(dirs, 50, axis=0) + rng.normal(0, 0.002, (1500, 3))
    assert ggir_calibration_error(g, 50) < 0.003
    assert ggir_calibration_error(g * 1.05, 50) == pytest.approx(0.05, abs=0.004)
    moving = g + np.sin(np.arange(1500))[:, None] * 0.3
    assert still_window_means(moving, 50).shape == (0, 3)
    assert ggir_calibration_error(moving, 50) is None
    assert ggir_calibration_error(window_means=[[0, 0, 1.1]]) == pytest.approx(0.1)


def test_detector_agreement():
    labels = np.array(['walk'] * 4 + ['lie:left'] * 3 + ['sit'] * 2 + ['transition'] * 5)
    active = np.array([1, 1, 1, 0] + [0, 0, 1] + [0, 0] + [1] * 5, dtype=bool)
    out = detector_agreement(active, labels)
    assert out['sensitivity'] == 0.75
    assert out['specificity'] == pytest.approx(4 / 5)
    assert out['balanced_accuracy'] == pytest.approx(0.775)
    assert out['n_active_label'] == 4 and out['n_passive_label'] == 5
    none = detector_agreement(np.zeros(2, bool), np.array(['sit', 'stand']))
    assert none['sensitivity'] is None and none['balanced_accuracy'] is None
