"""The install-time warm-up of the numba kernels (accel_selfcal.core.warmup)."""
import numpy as np

from accel_selfcal.core import warmup


def test_inputs_cover_the_layouts_readers_hand_the_kernels():
    for dtype in warmup.DTYPES:
        c, f, strided, frozen = warmup._inputs(dtype, 100)
        for raw in (c, f, strided, frozen):
            assert raw.shape == (100, 3) and raw.dtype == np.dtype(dtype)
            np.testing.assert_array_equal(raw, c)
        assert c.flags.c_contiguous and f.flags.f_contiguous and not f.flags.c_contiguous
        assert not strided.flags.c_contiguous and not strided.flags.f_contiguous
        assert not frozen.flags.writeable and c.flags.writeable


def test_nothing_is_warmed_when_the_numpy_reference_is_asked_for(monkeypatch):
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    assert warmup.warm() == (0, 0.0)


def test_the_thread_setting_is_restored(monkeypatch):
    monkeypatch.setenv('ACCEL_SELFCAL_THREADS', '3')
    calls, seconds = warmup.warm(n=512)       # small: the serial kernels, from the cache
    import os
    assert os.environ['ACCEL_SELFCAL_THREADS'] == '3'
    if calls:                                 # numba installed
        # per thread count, dtype and layout: 4 kernels; per dtype and layout the
        # still-window errors' kernel; then one estimator run
        layouts = len(warmup._inputs(np.uint8, 512))
        assert calls == (2 * 4 + 1) * len(warmup.DTYPES) * layouts + 1 and seconds > 0
