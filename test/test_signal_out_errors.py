"""``calibrate --apply``'s error before and after (actipy's): the compiled pass against numpy.

``signal_out.calibration_error_mg`` takes one compiled pass where numba is installed
(``_kernels_numba.still_window_means``); ``signal_out._still_window_means`` is its numpy
reference, chunk by chunk. Both are run here on constructed recordings: still windows and
movement, windows that are still under one map and not the other, rows left out by the
finite mask (so the windows shift), several chunks with a partial window at each end, a
map with a cross-axis matrix, and 8-bit counts.
"""
import numpy as np
import pytest

from accel_selfcal import signal_out
from accel_selfcal.core import kernels
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.types import Recording

RATE = 10.0           # 10 s windows of 100 samples: many windows in a short recording
W = 100
AFTER = CalibrationMap(offset=[0.03, -0.02, 0.05], sensitivity=[1.04, 0.97, 1.02])
BEFORE = CalibrationMap(offset=[0.0, 0.0, 0.0], sensitivity=[1.0, 1.0, 1.0])


@pytest.fixture
def numba_loaded():
    pytest.importorskip('numba')
    assert kernels.compiled() is not None, kernels.status()


def _recording(n, seed=3, counts=False):
    """Still poses (2 mg) and movement (0.3 g) in 10 s segments, raw = AFTER's inverse."""
    rng = np.random.default_rng(seed)
    poses = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1],
                      [0.6, 0.8, 0]], float)
    g = np.empty((n, 3))
    for lo in range(0, n, 230):   # segments not aligned with the windows
        pose = poses[rng.integers(len(poses))]
        noise = 0.3 if rng.random() < 0.3 else 0.002
        g[lo:lo + 230] = pose + rng.normal(0.0, noise, (min(230, n - lo), 3))
    if counts:   # 8-bit counts about 128, 23 counts per g
        cal = CalibrationMap(offset=[128.0, 127.0, 129.0], sensitivity=[23.0, 22.0, 24.0])
        raw = np.clip(np.round(cal.inverse(g)), 0, 255).astype(np.uint8)
    else:
        raw = AFTER.inverse(g)
    t = np.arange(n, dtype=np.int64) * int(1e9 / RATE)
    return Recording(t_ns=t, raw=raw, rate_hz=RATE, meta={})


def _reference(rec, before, after, keep):
    step = max(W, (signal_out.CHUNK // W) * W)
    got_after, got_before = signal_out._still_window_means(rec, before, after, keep, W, step)

    def error(m):
        return float(np.mean(np.abs(np.linalg.norm(m, axis=1) - 1.0)) * 1000.0)
    if got_after.shape[0] == 0:
        return None, None, 0
    return error(got_before), error(got_after), got_after.shape[0]


def _kernel_means(rec, before, after, keep):
    nk = kernels.compiled()
    raw = np.asarray(rec.raw)
    size = raw.shape[0] // W + 1
    out_a, out_b = np.empty((size, 3)), np.empty((size, 3))
    step = max(W, (signal_out.CHUNK // W) * W)
    mask = keep if keep is not None else np.zeros(0, bool)
    c = nk.still_window_means(raw, mask, keep is not None, W, step,
                              *signal_out._map_args(after), *signal_out._map_args(before),
                              signal_out.STILL_SD_G, out_a, out_b)
    return out_a[:c], out_b[:c]


@pytest.mark.parametrize('chunk', [1 << 18, 1000, 250])   # one chunk; several, partial ends
def test_compiled_means_equal_the_numpy_reference(numba_loaded, monkeypatch, chunk):
    monkeypatch.setattr(signal_out, 'CHUNK', chunk)
    rec = _recording(20_000)
    step = max(W, (chunk // W) * W)
    ref_a, ref_b = signal_out._still_window_means(rec, BEFORE, AFTER, None, W, step)
    got_a, got_b = _kernel_means(rec, BEFORE, AFTER, None)
    assert 20 < ref_a.shape[0] < 200 - 20   # still windows and moving ones
    np.testing.assert_array_equal(got_a, ref_a)
    np.testing.assert_array_equal(got_b, ref_b)
    assert signal_out.calibration_error_mg(rec, BEFORE, AFTER) == _reference(
        rec, BEFORE, AFTER, None)


@pytest.mark.filterwarnings('ignore:invalid value:RuntimeWarning')   # the reference on inf
def test_finite_mask_shifts_the_windows_as_the_reference(numba_loaded, monkeypatch):
    monkeypatch.setattr(signal_out, 'CHUNK', 1000)
    rec = _recording(12_000, seed=5)
    rng = np.random.default_rng(1)
    bad = rng.choice(12_000, 700, replace=False)
    rec.raw[bad[:350], 1] = np.nan
    rec.raw[bad[350:], 2] = np.inf
    keep = np.isfinite(rec.raw).all(axis=1)
    step = (1000 // W) * W
    ref_a, ref_b = signal_out._still_window_means(rec, BEFORE, AFTER, keep, W, step)
    got_a, got_b = _kernel_means(rec, BEFORE, AFTER, keep)
    assert ref_a.shape[0] > 10
    np.testing.assert_array_equal(got_a, ref_a)
    np.testing.assert_array_equal(got_b, ref_b)
    got = signal_out.calibration_error_mg(rec, BEFORE, AFTER, keep)
    assert got == _reference(rec, BEFORE, AFTER, keep)
    assert np.isfinite(got[0]) and np.isfinite(got[1])
    # without the mask the windows holding a NaN are not still; an inf one neither
    unmasked = signal_out.calibration_error_mg(rec, BEFORE, AFTER)
    assert unmasked == _reference(rec, BEFORE, AFTER, None)
    assert unmasked[2] < got[2]


def test_matrix_maps_and_counts_agree_with_the_reference(numba_loaded):
    tilted = AFTER.replace(matrix=np.eye(3) + 0.002 * np.array([[0, 1, 2], [1, 0, 3],
                                                                [2, 3, 0]]))
    rec = _recording(15_000, seed=9)
    got = signal_out.calibration_error_mg(rec, tilted, AFTER)
    ref = _reference(rec, tilted, AFTER, None)
    assert got[2] == ref[2] > 10
    np.testing.assert_allclose(got[:2], ref[:2], rtol=1e-12)
    counts = _recording(15_000, seed=11, counts=True)
    nominal = CalibrationMap(offset=[128.0, 128.0, 128.0], sensitivity=[23.0, 23.0, 23.0])
    fit = CalibrationMap(offset=[128.0, 127.0, 129.0], sensitivity=[23.0, 22.0, 24.0])
    got = signal_out.calibration_error_mg(counts, nominal, fit)
    ref = _reference(counts, nominal, fit, None)
    assert got[2] == ref[2] > 10
    np.testing.assert_allclose(got[:2], ref[:2], rtol=1e-12)
    # 8-bit steps of 1/23 g: the still windows' error is far from zero before and after,
    # and the fit's map lowers it
    assert got[1] < got[0]


def test_numpy_path_when_the_kernels_are_off(monkeypatch):
    rec = _recording(12_000, seed=2)
    with_kernel = signal_out.calibration_error_mg(rec, BEFORE, AFTER)
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    without = signal_out.calibration_error_mg(rec, BEFORE, AFTER)
    assert without == with_kernel == _reference(rec, BEFORE, AFTER, None)
    # the miscalibration (offsets of 20-50 mg, gains of 2-4 %) is seen before, gone after
    assert without[0] > 20 and without[1] < 1.0


def test_no_still_window_is_none():
    rec = _recording(3_000)
    rng = np.random.default_rng(0)
    rec.raw[:] = rng.normal(0.0, 0.5, rec.raw.shape)
    assert signal_out.calibration_error_mg(rec, BEFORE, AFTER) == (None, None, 0)
