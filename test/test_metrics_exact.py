"""core/metrics.py on constructed inputs: integer and 0/1 inputs, masks, window edges, label
details and every score against its hand count (from make mutate's survivors)."""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.metrics import (agreement_from_masks, base_labels,
                                        calibration_distance, detector_agreement,
                                        ggir_calibration_error, mean_abs_error,
                                        per_axis_mae, still_window_means)


def test_8_bit_inputs_are_subtracted_as_numbers_not_wrapped():
    a = np.array([[10, 0, 255]], dtype=np.uint8)
    b = np.array([[13, 4, 0]], dtype=np.uint8)
    assert mean_abs_error(a, b, mode='sum') == 3 + 4 + 255
    assert mean_abs_error(a, b) == pytest.approx(np.sqrt(9 + 16 + 255 ** 2))
    np.testing.assert_array_equal(per_axis_mae(a, b), [3, 4, 255])


def test_shapes_are_checked_each_on_its_own():
    good = np.zeros((4, 3))
    for a, b in ((good, np.zeros((4, 2))), (np.zeros((4, 2)), np.zeros((4, 2))),
                 (np.zeros(3), np.zeros(3)), (np.zeros((2, 2, 3)), np.zeros((2, 2, 3))),
                 (good, np.zeros((5, 3)))):
        with pytest.raises(ValueError, match='need two'):
            mean_abs_error(a, b)


def test_masks_given_as_0_and_1_select_samples():
    g = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0], [0.0, 0.0, 4.0]])
    ref = np.zeros((3, 3))
    assert mean_abs_error(g, ref, mask=[1, 0, 1]) == 2.5
    assert mean_abs_error(g, ref, mask=np.array([0, 1, 0])) == 2.0
    np.testing.assert_array_equal(per_axis_mae(g, ref, mask=[0, 0, 1]), [0, 0, 4])
    with pytest.raises(ValueError, match='no samples'):
        per_axis_mae(g, ref, mask=[0, 0, 0])
    np.testing.assert_array_equal(per_axis_mae(g[:1], ref[:1]), [0, 0, 1])
    with pytest.raises(ValueError, match='mask must have shape'):
        per_axis_mae(g, ref, mask=[1, 1])
    four = np.vstack([g, [[1.0, 0.0, 0.0]]])
    np.testing.assert_array_equal(per_axis_mae(four, np.zeros((4, 3)), mask=[0, 0, 1, 1]),
                                  [0.5, 0, 2])
    # two maps differing in gain: the distance grows with the raw value, so the mask counts
    raw = np.array([[128.0, 128.0, 151.0], [128.0, 128.0, 174.0], [128.0, 128.0, 105.0]])
    a = CalibrationMap([128.0] * 3, [23.0] * 3)
    b = CalibrationMap([128.0] * 3, [23.0, 23.0, 46.0])
    assert calibration_distance(a, b, raw, mask=[1, 0, 0]) == pytest.approx(0.5)
    assert calibration_distance(a, b, raw, mask=[0, 1, 0]) == pytest.approx(1.0)
    assert calibration_distance(a, b, raw) == pytest.approx(2 / 3)
    assert calibration_distance(a, b, raw, mode='sum', mask=[0, 1, 1]) == pytest.approx(0.75)


def test_still_windows_edges():
    rng = np.random.default_rng(1)
    still = np.tile([0.0, 0.0, 1.0], (8, 1)) + rng.normal(0, 0.001, (8, 3))
    assert still_window_means(still, 2).shape == (4, 3)
    assert still_window_means(still[:3], 3).shape == (1, 3)
    assert still_window_means(still[:1], 2).shape == (0, 3)
    with pytest.raises(ValueError, match='window_size'):
        still_window_means(still, 1)
    # one axis moving makes only its window not still
    x = still.copy()
    x[4:6, 0] += [0.0, 0.1]
    means = still_window_means(x, 2)
    assert means.shape == (3, 3)
    np.testing.assert_allclose(means, still.reshape(4, 2, 3).mean(axis=1)[[0, 1, 3]])
    # exactly at the sd threshold is not still; a mean of exactly 2 g is not still
    edge = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.03125]])   # sd exactly 2^-6
    assert still_window_means(edge, 2, sd_threshold=0.015625).shape == (0, 3)
    assert still_window_means(edge, 2, sd_threshold=0.0157).shape == (1, 3)
    two = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 2.0], [0.0, 0.0, 1.9], [0.0, 0.0, 1.9]])
    np.testing.assert_allclose(still_window_means(two, 2), [[0.0, 0.0, 1.9]])
    big = np.array([[0.0, 0.0, 2.5]] * 2)
    assert still_window_means(big, 2).shape == (0, 3)


def test_ggir_error_by_hand():
    means = [[0.0, 0.0, 1.02], [0.0, 0.99, 0.0]]
    assert ggir_calibration_error(window_means=means) == pytest.approx(0.015)
    assert ggir_calibration_error(window_means=np.array(means).ravel()) == pytest.approx(0.015)
    assert ggir_calibration_error(window_means=np.zeros((0, 3))) is None
    g = np.vstack([np.tile([0.0, 0.0, 1.01], (200, 1)), np.tile([0.0, 0.0, 1.03], (200, 1)),
                   np.tile([0.0, 0.0, 1.0], (10, 1))])
    assert ggir_calibration_error(g) == pytest.approx(0.02)   # two 200-sample windows
    noisy = g + np.where(np.arange(410)[:, None] % 2, 0.01, -0.01) * [1, 0, 0]
    assert ggir_calibration_error(noisy) == pytest.approx(0.02)   # sd 10 mg: still
    assert ggir_calibration_error(noisy, sd_threshold=0.005) is None


def test_base_labels_details_and_runs():
    assert base_labels([]).size == 0
    assert base_labels(['walk']).tolist() == ['walk']
    assert base_labels(['lie:left']).tolist() == ['lie']
    assert base_labels(np.array([['lie:left', 'lie:left'], ['sit', 'sit:a:b']])).tolist() \
        == ['lie', 'lie', 'sit', 'sit']
    assert base_labels(['a:b:c', 'a:b:c', 'x', 'a:b:c']).tolist() == ['a', 'a', 'x', 'a']
    assert base_labels([1, 1, 2]).tolist() == ['1', '1', '2']
    assert base_labels(['walk', 'walk', 'sit', 'sit', 'sit']).tolist() == \
        ['walk', 'walk', 'sit', 'sit', 'sit']
    assert base_labels(['lie:l', 'lie:r', 'walk']).tolist() == ['lie', 'lie', 'walk']


def test_agreement_counts_by_hand_with_0_1_inputs():
    active = [1, 1, 0, 0, 1, 0, 1]
    labels = ['walk', 'walk:fast', 'walk', 'sit', 'stand', 'lie:left', 'transition']
    r = detector_agreement(active, labels)
    assert (r['n_active_label'], r['n_passive_label']) == (3, 3)
    assert r['sensitivity'] == pytest.approx(2 / 3)
    assert r['specificity'] == pytest.approx(2 / 3)
    assert r['balanced_accuracy'] == pytest.approx(2 / 3)
    assert r['accuracy'] == pytest.approx(4 / 6)
    r = agreement_from_masks([1, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0])
    assert r == {'sensitivity': 0.5, 'specificity': 1.0, 'balanced_accuracy': 0.75,
                 'accuracy': pytest.approx(2 / 3), 'n_active_label': 2, 'n_passive_label': 1}
    r = agreement_from_masks([1, 1], [1, 1], [0, 0])
    assert r['specificity'] is None and r['balanced_accuracy'] is None
    assert r['accuracy'] == 1.0 and r['sensitivity'] == 1.0
    r = agreement_from_masks([0, 1], [0, 0], [0, 0])
    assert r['accuracy'] is None and r['sensitivity'] is None
    with pytest.raises(ValueError, match='differ in shape'):
        detector_agreement([1, 0], ['walk'])
