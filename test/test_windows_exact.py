"""core/windows.py by value on constructed vectors (from make mutate's survivors).

What the chunked pass must keep whatever the cut: every sample (a window completed by the
last sample of the last chunk, a tail after it, an empty stream), the chunk bound it is
given (one block never holds more whole windows than ``chunk_samples`` allow), the outputs
sized once for an array; the paper's verdicts pinned on windows whose ``m_i`` are known
exactly, ties included; what counts as one array and what as a stream of chunks.
"""
import numpy as np
import pytest

from accel_selfcal.core import windows
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.windows import (apply_chunks, is_chunk_stream, iter_chunks, midmean,
                                        passive_windows, robust_vectors, scan_windows)


def three_windows(extra=0):
    """Windows of 4 uint8 samples with m_i = 0, 1/3, 2/3 exactly (m = 1/3), and a tail."""
    raw = np.full((12 + extra, 3), 128, dtype=np.uint8)
    raw[4:8, 0] = [128, 130, 128, 130]   # x mean absolute deviation 1: m_1 = 1/3
    raw[8:12, 0] = [128, 132, 128, 132]  # 2: m_2 = 2/3
    raw[12:, 1] = 200                     # the partial window: never judged
    return raw


@pytest.mark.parametrize('extra', [0, 3])
def test_passive_windows_pins_the_verdicts_and_the_tie(extra):
    raw = three_windows(extra)
    passive, dev = passive_windows(raw, 4, 1.0)
    assert dev.dtype == np.float64 and dev.tolist() == [0.0, 1 / 3, 2 / 3]
    # m_1 / m == s exactly: active (eq. 3 is m_i / m >= s), as the core detector says
    assert passive.dtype == bool and passive.tolist() == [True, False, False]
    assert passive_windows(raw, 4, 1.5)[0].tolist() == [True, True, False]
    assert passive_windows(raw, 4, 2.0)[0].tolist() == [True, True, False]
    assert passive_windows(raw, 4, 2.01)[0].tolist() == [True, True, True]
    assert passive_windows(raw, 4, 0.01)[0].tolist() == [True, False, False]
    # in chunks that cut windows: the same
    chunks = (np.array(raw[a:b]) for a, b in ((0, 3), (3, 9), (9, raw.shape[0])))
    p2, d2 = passive_windows(chunks, 4, 1.0)
    assert p2.tolist() == [True, False, False] and d2.tolist() == dev.tolist()
    # a constant recording: m = 0, every window passive
    flat = np.full((8, 3), 7.0)
    assert passive_windows(flat, 4, 1.0)[0].tolist() == [True, True]
    for bad in (0.0, -1.0, float('nan')):
        with pytest.raises(ValueError, match='threshold'):
            passive_windows(raw, 4, bad)
    with pytest.raises(ValueError, match='window_size'):
        passive_windows(raw, 1, 1.0)


def blocks_of(source, w, chunk_samples=None):
    """Return the block lengths ``_whole_window_blocks`` yields and the tail it returns."""
    gen = windows._whole_window_blocks(source, w, chunk_samples)
    sizes = []
    while True:
        try:
            sizes.append(next(gen).shape[0])
        except StopIteration as stop:
            return sizes, stop.value


def test_array_blocks_are_whole_windows_within_the_chunk_bound():
    arr = np.zeros((43, 3))
    assert blocks_of(arr, 4, 8)[0] == [8] * 5
    assert blocks_of(arr, 4, 11)[0] == [8] * 5            # rounded down to whole windows
    assert blocks_of(arr, 4, 1)[0] == [4] * 10             # at least one window
    assert blocks_of(arr, 4, 3)[0] == [4] * 10
    sizes, tail = blocks_of(arr, 4)
    assert sizes == [40] and tail.shape == (3, 3)
    big = np.zeros((windows.CHUNK_SAMPLES + 8, 3), dtype=np.uint8)
    assert blocks_of(big, 8)[0] == [windows.CHUNK_SAMPLES, 8]


def test_stream_blocks_keep_every_sample():
    rows = lambda n: np.zeros((n, 3))   # noqa: E731
    # a window completed exactly by the next chunk, and by the last chunk
    assert blocks_of(iter([rows(1), rows(3)]), 4)[0] == [4]
    assert blocks_of(iter([rows(1), rows(3), rows(4)]), 4)[0] == [4, 4]
    assert blocks_of(iter([rows(1), rows(1), rows(1), rows(1)]), 4)[0] == [4]
    sizes, tail = blocks_of(iter([rows(1), rows(1), rows(1), rows(1), rows(2)]), 4)
    assert sizes == [4] and tail.shape == (2, 3)
    # no carry after a chunk of whole windows: the next chunk's windows in one block
    assert blocks_of(iter([rows(4), rows(8)]), 4)[0] == [4, 8]
    sizes, tail = blocks_of(iter([rows(5), rows(8)]), 4)
    assert sizes == [4, 4, 4] and tail.shape == (1, 3)
    sizes, tail = blocks_of(iter([]), 4)
    assert sizes == [] and tail.shape == (0, 3)
    sizes, tail = blocks_of(iter([rows(3)]), 4)
    assert sizes == [] and tail.shape == (3, 3)


@pytest.mark.parametrize('kernel', [False, None])
def test_scan_counts_every_sample_of_a_stream(kernel):
    raw = three_windows(extra=3).astype(np.float64)
    for cuts in ((1, 4, 8, 11, 12), (3, 5, 6, 7, 12), (12,), (1, 2, 3)):
        bounds = [0, *cuts, raw.shape[0]]
        chunks = [raw[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
        scan = scan_windows(iter(chunks), 4, kernel=kernel)
        assert scan.n_samples == 15 and scan.deviation.tolist() == [0.0, 1 / 3, 2 / 3]
        assert scan.index.tolist() == [0, 1, 2]
    # a window completed by the last sample of the last chunk is judged
    scan = scan_windows(iter([raw[:1], raw[1:4]]), 4, kernel=kernel)
    assert scan.deviation.tolist() == [0.0] and scan.n_samples == 4
    empty = scan_windows(iter([]), 4, kernel=kernel)
    assert empty.n_samples == 0 and empty.deviation.shape == (0,) and empty.m == 0.0
    assert empty.vectors.shape == (0, 3)
    tail_only = scan_windows(iter([raw[:3]]), 4, kernel=kernel)
    assert tail_only.n_samples == 3 and tail_only.deviation.shape == (0,)
    with pytest.raises(ValueError, match='NaN or infinite'):
        scan_windows(iter([raw[:4], np.full((2, 3), np.nan)]), 4, kernel=kernel)


@pytest.mark.parametrize('kernel', [False, None])
def test_scan_limit_is_in_g_at_the_given_scale(kernel):
    raw = three_windows().astype(np.float64)
    # default scale 1: a candidate is m_i < limit, strictly
    assert scan_windows(raw, 4, limit=1 / 3, kernel=kernel).index.tolist() == [0]
    assert scan_windows(raw, 4, limit=0.34, kernel=kernel).index.tolist() == [0, 1]
    assert scan_windows(raw, 4, kernel=kernel).index.tolist() == [0, 1, 2]
    assert scan_windows(raw, 4, limit=-np.inf, kernel=kernel).index.tolist() == []
    # scale 2: m_i / 2 < limit
    assert scan_windows(raw, 4, scale=2.0, limit=1 / 3, kernel=kernel).index.tolist() == \
        [0, 1]
    scan = scan_windows(raw, 4, limit=0.34, kernel=kernel)
    np.testing.assert_array_equal(scan.vectors, [[128.0] * 3, [129.0, 128.0, 128.0]])


def test_scan_outputs_are_sized_once_for_an_array(monkeypatch):
    def no_growth(*args):
        raise AssertionError('outputs grown for an array input')
    monkeypatch.setattr(windows, '_grown', no_growth)
    for n in (8, 12, 15, 4000):
        raw = np.zeros((n, 3))
        for chunk in (None, 4, 7):
            assert scan_windows(raw, 4, chunk_samples=chunk, kernel=False).deviation.shape \
                == (n // 4,)
            assert scan_windows(raw, 4, chunk_samples=chunk).deviation.shape == (n // 4,)


def test_scan_honours_the_chunk_bound(monkeypatch):
    seen = []
    real = windows.window_stats

    def record(stack):
        seen.append(stack.shape[0])
        return real(stack)
    monkeypatch.setattr(windows, 'window_stats', record)
    raw = np.zeros((100, 3))
    scan = scan_windows(raw, 4, chunk_samples=40, kernel=False)
    assert seen == [10, 10, 5] and scan.deviation.shape == (25,)


@pytest.mark.parametrize('kernel', [False, None])
def test_median_statistic_is_the_per_axis_median(kernel):
    raw = np.array([[1, 10, 5], [2, 30, 5], [9, 20, 6], [4, 40, 100]], dtype=np.float64)
    scan = scan_windows(raw, 4, statistic='median', kernel=kernel)
    assert scan.vectors.tolist() == [[3.0, 25.0, 5.5]]
    mid = scan_windows(raw, 4, kernel=kernel)   # midmean: mean of the middle two of four
    assert mid.vectors.tolist() == [[3.0, 25.0, 5.5]]
    raw8 = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3], [4, 4, 4], [5, 5, 5],
                     [6, 6, 6], [100, 100, 100]], dtype=np.float64)
    assert scan_windows(raw8, 8, statistic='median', kernel=kernel).vectors.tolist() == \
        [[3.5] * 3]
    # midmean of 8: the central half, sorted samples 2..5
    assert scan_windows(raw8, 8, kernel=kernel).vectors.tolist() == [[3.5] * 3]
    raw8[7] = 7.0
    raw8[0] = -93.0
    assert scan_windows(raw8, 8, kernel=kernel).vectors.tolist() == [[3.5] * 3]
    # where they differ: sorted 0 0 0 1 2 9 9 9: median 1.5, midmean (0 + 1 + 2 + 9) / 4
    skew = np.tile(np.array([0.0, 9.0, 0.0, 1.0, 9.0, 2.0, 0.0, 9.0])[:, None], (1, 3))
    assert scan_windows(skew, 8, statistic='median', kernel=kernel).vectors.tolist() == \
        [[1.5] * 3]
    assert scan_windows(skew, 8, kernel=kernel).vectors.tolist() == [[3.0] * 3]
    assert scan_windows(skew, 8, statistic='midmean', kernel=kernel).vectors.tolist() == \
        [[3.0] * 3]


def test_robust_vectors_shapes_statistics_and_default():
    blocks = np.array([[[1, 10, 5], [2, 30, 5], [9, 20, 5], [4, 40, 100], [3, 0, 0]]],
                      dtype=np.float64)
    assert robust_vectors(blocks).tolist() == [[3.0, 20.0, 5.0]]   # midmean: cut 1 a side
    assert robust_vectors(blocks, 'median').tolist() == [[3.0, 20.0, 5.0]]
    skew = np.array([[[1.0] * 3, [2.0] * 3, [9.0] * 3, [5.0] * 3, [3.0] * 3]])
    assert robust_vectors(skew, 'median').tolist() == [[3.0] * 3]
    np.testing.assert_allclose(robust_vectors(skew), [[10 / 3] * 3], rtol=1e-15)
    even = blocks[:, :4]
    assert robust_vectors(even, 'median').tolist() == [[3.0, 25.0, 5.0]]
    one = np.array([[[7, 8, 9]], [[1, 2, 3]]])
    assert robust_vectors(one).tolist() == [[7.0, 8.0, 9.0], [1.0, 2.0, 3.0]]
    assert robust_vectors(one, 'median').tolist() == [[7.0, 8.0, 9.0], [1.0, 2.0, 3.0]]
    for bad in (np.zeros((2, 3)), np.zeros((1, 4, 4)), np.zeros((1, 4, 2)),
                np.zeros((1, 0, 3)), np.zeros((1, 2, 3, 1))):
        with pytest.raises(ValueError, match=r'shape \(K, W, 3\)'):
            robust_vectors(bad)
    for bad in ('mean', 'MEDIAN', ''):
        with pytest.raises(ValueError, match='statistic'):
            robust_vectors(blocks, bad)
        with pytest.raises(ValueError, match='statistic'):
            scan_windows(np.zeros((8, 3)), 4, statistic=bad)


def test_midmean_default_axis_is_the_first():
    samples = np.array([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0], [30.0, 40.0]])
    assert midmean(samples).tolist() == [1.5, 11.5]
    assert midmean(samples, axis=1).tolist() == [5.0, 6.0, 7.0, 35.0]


class ArrayLikeIterable:
    """An array-like that can also be iterated (as pandas and xarray objects can)."""

    def __init__(self, arr):
        self.arr = arr

    def __array__(self, dtype=None, copy=None):
        return self.arr

    def __iter__(self):
        return iter(self.arr)

    def __len__(self):
        return len(self.arr)


def test_what_is_one_array_and_what_is_a_stream(tmp_path):
    arr = np.zeros((8, 3))
    np.save(tmp_path / 'a.npy', arr)
    mm = np.load(tmp_path / 'a.npy', mmap_mode='r')
    for one in (arr, mm, arr.tolist(), tuple(map(tuple, arr)), ArrayLikeIterable(arr), 5,
                None):
        assert is_chunk_stream(one) is False, type(one)
    for stream in (iter([arr]), (c for c in [arr]), [arr].__iter__(), {1: arr}.values(),
                   range(3)):
        assert is_chunk_stream(stream) is True, type(stream)
    # an iterable array-like is one array: its rows are not chunks
    like = ArrayLikeIterable(three_windows().astype(float))
    assert scan_windows(like, 4).deviation.tolist() == [0.0, 1 / 3, 2 / 3]
    assert scan_windows(three_windows().tolist(), 4).deviation.tolist() == [0.0, 1 / 3,
                                                                            2 / 3]


def test_iter_chunks_and_apply_chunks_cut_where_asked():
    arr = np.arange(300, dtype=np.float64).reshape(100, 3)
    assert [c.shape[0] for c in iter_chunks(arr, 40)] == [40, 40, 20]
    assert [c.shape[0] for c in iter_chunks(arr, 1)] == [1] * 100
    assert [c.shape[0] for c in iter_chunks(arr, 0)] == [100]   # 0: the default
    assert [c.shape[0] for c in iter_chunks(arr)] == [100]
    big = np.zeros((windows.CHUNK_SAMPLES + 5, 3), dtype=np.uint8)
    assert [c.shape[0] for c in iter_chunks(big)] == [windows.CHUNK_SAMPLES, 5]
    assert [c.shape[0] for c in iter_chunks(big, 7)][:2] == [7, 7]
    cal = CalibrationMap([1.0, 2.0, 3.0], [2.0, 4.0, -8.0])
    out = list(apply_chunks(cal, arr, 30))
    assert [c.shape[0] for c in out] == [30, 30, 30, 10]
    np.testing.assert_array_equal(np.concatenate(out), cal.apply(arr))
    assert [c.shape[0] for c in apply_chunks(cal, arr, 1)] == [1] * 100
    assert [c.shape[0] for c in apply_chunks(cal, arr)] == [100]
    stream = list(apply_chunks(cal, iter([arr[:7], arr[7:]]), 2))   # a stream: as given
    assert [c.shape[0] for c in stream] == [7, 93]
    listed = list(apply_chunks(cal, arr.tolist(), 50))   # a list of rows is one array
    assert [c.shape[0] for c in listed] == [50, 50]
    with pytest.raises(ValueError, match=r'shape \(N, 3\)'):
        list(apply_chunks(cal, np.zeros((4, 2))))
    with pytest.raises(ValueError, match='numeric'):
        list(iter_chunks(np.zeros((4, 3), dtype=bool)))


def test_scan_says_its_window_size():
    for w in (2, 4, 7):
        assert scan_windows(np.zeros((20, 3)), w).window_size == w
        assert scan_windows(iter([np.zeros((20, 3))]), w, kernel=False).window_size == w
