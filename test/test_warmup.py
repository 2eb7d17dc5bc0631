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


def test_the_sizes_reach_every_layout_and_the_threaded_kernels():
    from accel_selfcal.core import kernels, windows
    small, large = warmup.SIZES
    # handed over whole, as one block of whole 40-sample windows: Fortran order kept
    assert small % 40 == 0 and small <= windows.CHUNK_SAMPLES
    assert small < kernels.MIN_PARALLEL_SAMPLES
    f = warmup._inputs(np.float64, small)[1]
    blocks = list(windows._whole_window_blocks(f, 40, None))   # noqa: SLF001
    assert len(blocks) == 1 and blocks[0].flags.f_contiguous
    # its whole windows are enough rows for the threaded kernels (one thread below that)
    assert (large // 40) * 40 >= kernels.MIN_PARALLEL_SAMPLES


def test_every_size_is_warmed_unless_one_is_given(monkeypatch):
    seen = []
    monkeypatch.setattr(warmup, '_warm_size', lambda n: seen.append(n) or 2)
    monkeypatch.setattr(warmup.kernels, 'scan_kernel', lambda: object())
    calls, seconds = warmup.warm()
    assert seen == list(warmup.SIZES) and calls == 2 * len(warmup.SIZES) and seconds >= 0
    seen.clear()
    assert warmup.warm(n=100)[0] == 2 and seen == [100]
