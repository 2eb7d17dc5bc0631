"""The C firmware pinned exactly to the core on constructed vectors (issue 30).

test/test_firmware.py compares on natural vectors within a count; here the cases natural
data rarely hit are built on purpose and compared for equality: a window exactly at the
threshold (``m_i / m == s`` is active, as the core's ``not (m_i / m < s)``), samples split
half and half across a coarse-bin boundary (the median is the mean of the two middle
values, as numpy's), and half-count medians (2 x median kept exactly, no rounding).
"""
import pathlib
import shutil
import sys

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'firmware' / 'tools'))

import fwlib  # noqa: E402

W = 8


@pytest.fixture(scope='module')
def lib():
    if shutil.which('gcc') is None or shutil.which('make') is None:
        pytest.skip('gcc or make is not installed: the firmware host build needs both')
    fwlib.build_host()
    return fwlib.load_lib(fwlib.LIB)


def _two_level(a, b, windows=40, seed=0):
    """Windows of W samples, each axis half ``a`` and half ``b`` in a shuffled order.

    Every window has the same deviation D_i, so m (their running mean) equals D_i and
    ``m_i / m`` is exactly 1 in every window.
    """
    rng = np.random.default_rng(seed)
    out = np.empty((windows * W, 3), dtype=np.uint8)
    for k in range(windows):
        for ax in range(3):
            col = np.array([a[ax]] * (W // 2) + [b[ax]] * (W // 2))
            out[k * W:(k + 1) * W, ax] = rng.permutation(col)
    return out


def _settings(threshold):
    return fwlib.Settings(window=W, threshold=threshold, warmup=1, min_reference_g=0.0)


def test_a_window_exactly_at_the_threshold_is_active_in_both(lib):
    raw = _two_level((100, 110, 90), (140, 150, 130))
    settings = _settings(1.0)
    assert (settings.s_num, settings.s_den) == (1, 1)
    host = fwlib.run_host(lib, settings, raw)
    ref = fwlib.run_python(settings, raw)
    assert ref['window_active'].all()            # the core: not (1.0 < 1.0)
    np.testing.assert_array_equal(host['window_active'], ref['window_active'])
    np.testing.assert_array_equal(host['flags'], ref['flags'])
    # just above the tie every window is passive in both
    settings = _settings(1.001)
    host = fwlib.run_host(lib, settings, raw)
    ref = fwlib.run_python(settings, raw)
    assert not ref['window_active'].any()
    np.testing.assert_array_equal(host['window_active'], ref['window_active'])


@pytest.mark.parametrize('a,b', [
    ((100, 110, 90), (140, 150, 130)),     # two coarse bins apart (32-count bins)
    ((103, 96, 80), (137, 131, 112)),      # either side of a boundary
    ((101, 111, 91), (140, 150, 130)),     # odd gap: the median is a half count
    ((110, 118, 100), (130, 123, 105)),    # inside one coarse bin
])
def test_half_and_half_medians_equal_the_cores_exactly(lib, a, b):
    raw = _two_level(a, b)
    settings = _settings(1.0)
    host = fwlib.run_host(lib, settings, raw)
    ref = fwlib.run_python(settings, raw)
    warm = np.flatnonzero(np.isfinite(ref['med']).all(axis=1) & host['window_active'])
    assert warm.size >= 30
    want2 = 2 * ref['med'][warm]
    np.testing.assert_array_equal(want2, np.add(a, b)[None].repeat(warm.size, 0))
    np.testing.assert_array_equal(host['med2'][warm], want2)
    assert host['exact'][warm].min() == 7   # exact on every axis (bit per axis)
