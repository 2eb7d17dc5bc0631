"""Tests of the six-position (rotational) calibration (core/rotational.py)."""
import numpy as np
import pytest

from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.rotational import calibrate_rotational, find_poses, POSES
from accel_selfcal.realdata import load_imucal_session

FS = 204.8


def six_poses(offset, sens, n=300, turn=80, seed=0, noise=0.3):
    """Return (raw, labels) of six held poses with turns between them."""
    rng = np.random.default_rng(seed)
    raws, labels = [], []
    for pose in POSES:
        g = np.zeros(3)
        g['xyz'.index(pose[0])] = 1.0 if pose.endswith('up') else -1.0
        raws.append(offset + sens * g + rng.normal(0, noise, (n, 3)))
        labels += [pose] * n
        raws.append(offset + sens * rng.normal(0, 0.6, (turn, 3)))
        labels += ['turn'] * turn
    return np.vstack(raws), np.array(labels, dtype=object)


def test_recovers_offset_and_sensitivity():
    off, sens = np.array([130.0, 126.0, 129.5]), np.array([23.4, 22.1, 24.0])
    raw, labels = six_poses(off, sens)
    cal = calibrate_rotational(raw, labels)
    np.testing.assert_allclose(cal.offset, off, atol=0.1)
    np.testing.assert_allclose(cal.sensitivity, sens, rtol=0.005)
    assert cal.method == 'rotational'
    auto = calibrate_rotational(raw, None)
    np.testing.assert_allclose(auto.offset, off, atol=0.1)
    # labels that name no pose (a numeric column, say) are ignored: the poses are found
    numeric = calibrate_rotational(raw, np.arange(len(labels)) % 7)
    np.testing.assert_array_equal(numeric.offset, auto.offset)


def test_least_squares_model_reads_one_g_in_every_pose():
    rng = np.random.default_rng(1)
    mix = np.eye(3) + rng.normal(0, 0.02, (3, 3))
    off, sens = np.array([130.0, 126.0, 129.5]), np.array([23.4, 22.1, 24.0])
    raw, labels = six_poses(off, sens, noise=0.05)
    raw = (raw - off) @ mix.T + off
    cal = calibrate_rotational(raw, labels, least_squares=True)
    g = cal.apply(raw)
    # Every component, not only the one along gravity (the cross-axis terms live in the
    # others). Derived bound: the model is exact, so what is left is the noise of a pose
    # mean, 0.05 counts / sqrt(300 samples) / 22.1 counts per g = 1.3e-4 g per axis; 6 sigma.
    tol = 6 * 0.05 / np.sqrt(300) / sens.min()
    for pose in POSES:
        target = np.zeros(3)
        target['xyz'.index(pose[0])] = 1.0 if pose.endswith('up') else -1.0
        np.testing.assert_allclose(g[labels == pose].mean(axis=0), target, rtol=0, atol=tol)
    assert cal.matrix is not None
    # without its matrix the same map misses the cross-axis terms by ~0.02 g (the mix)
    plain = cal.replace(matrix=None).apply(raw)
    assert any(np.abs(plain[labels == p].mean(axis=0) - cal.apply(raw[labels == p]).mean(
        axis=0)).max() > 10 * tol for p in POSES)


def test_missing_pose_is_refused():
    raw, labels = six_poses(np.full(3, 128.0), np.full(3, 23.0))
    labels = np.where(labels == 'z_down', 'turn', labels)
    with pytest.raises(InsufficientDataError, match='z_down'):
        calibrate_rotational(raw, labels)


def test_real_imucal_session_matches_reference(shared_data):
    data = load_imucal_session(shared_data / 'imucal_six_position')
    ref = data['reference']
    for labels in (data['labels'], None):
        cal = calibrate_rotational(data['counts'], labels, fs=FS)
        offset_mg = (cal.offset - ref['offset_counts']) / ref['counts_per_g'] * 1000.0
        sens_pct = (cal.sensitivity / ref['counts_per_g'] - 1.0) * 100.0
        print('offset error mg', offset_mg.round(3), 'sensitivity error %', sens_pct.round(3))
        assert np.all(np.abs(offset_mg) < 1.0)
        assert np.all(np.abs(sens_pct) < 0.1)


def test_find_poses_on_real_session(shared_data):
    data = load_imucal_session(shared_data / 'imucal_six_position')
    found = find_poses(data['counts'], FS)
    for pose in POSES:
        got = found == pose
        assert got.sum() > FS  # at least a second
        assert np.mean(data['labels'][got] == pose) > 0.95
