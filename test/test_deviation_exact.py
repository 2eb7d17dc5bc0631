"""core/deviation.py by value: eq. 2's m_i where the work array could overflow, floats that
could be cut to integers, and what counts as a window size or a threshold.

``window_stats`` picks an int16, int32 or int64 work array for 8- and 16-bit counts from
``W`` and the span. It must be wide enough for ``|W a - S| <= (W - 1) * span`` (the sums
wrap modulo 2^bits otherwise and the result is garbage); a wider one gives the same
integers. These tests pin the values where a narrower choice would overflow.
"""
from fractions import Fraction

import numpy as np
import pytest

from accel_selfcal.core.deviation import (check_threshold, check_window_size, verdicts,
                                          window_stats)


def exact(block):
    """Means and m_i of one (W, 3) integer block in Python integers (no overflow)."""
    a = np.asarray(block).astype(np.int64)   # |W a - S| < 2^33 and its sum < 2^53 here
    w = a.shape[0]
    sums = a.sum(axis=0)
    dev = int(np.abs(w * a - sums).sum())
    return [float(Fraction(int(s), w)) for s in sums], float(Fraction(dev, 3 * w * w))


@pytest.mark.parametrize('dtype, lo, hi', [(np.int16, -32768, 32767), (np.uint16, 0, 65535),
                                           (np.int8, -128, 127)])
def test_sixteen_bit_windows_past_the_int32_bound_are_exact(dtype, lo, hi):
    # W = 40000: one extreme among 39999 of the other gives |W a - S| = 39999 * span,
    # about 2.6e9 for 16 bits: past int32 (2.1e9), so these need the int64 work array
    w = 40000
    col = np.full(w, lo, dtype=np.int64)
    col[0] = hi
    block = np.stack([col, col[::-1], np.where(np.arange(w) % 2 == 0, lo, hi)], axis=1)
    means, devs = window_stats(block.astype(dtype)[None])
    want_mean, want_dev = exact(block)
    assert means.dtype == np.float64 and devs.dtype == np.float64
    np.testing.assert_allclose(means[0], want_mean, rtol=1e-15, atol=0)
    np.testing.assert_allclose(devs, [want_dev], rtol=1e-14, atol=0)
    # the lone extreme's axis by itself: 2 (W - 1) span / W^2 for the mean absolute
    # deviation of one value in W, in counts
    solo = np.stack([col, np.full(w, lo), np.full(w, lo)], axis=1).astype(dtype)
    dev_solo = window_stats(solo[None])[1][0]
    assert dev_solo == pytest.approx(2 * (w - 1) * (hi - lo) / w ** 2 / 3, rel=1e-14)


@pytest.mark.parametrize('w', [2, 3, 128, 129, 16384, 16385, 32768, 32769])
def test_uint8_and_int16_at_every_work_bound(w):
    # the work-array bounds: uint8 int16 up to W = 128, 16-bit int32 up to 16384 (twice
    # the margin); either side of each and past 2^15, the lone extreme gives the exact m_i
    for dtype, lo, hi in ((np.uint8, 0, 255), (np.int16, -32768, 32767)):
        col = np.full(w, hi, dtype=np.int64)
        col[w // 3] = lo
        block = np.stack([col, col[::-1], np.full(w, lo)], axis=1)
        means, devs = window_stats(block.astype(dtype)[None])
        want_mean, want_dev = exact(block)
        assert means[0].tolist() == want_mean
        assert devs[0] == pytest.approx(want_dev, rel=1e-15, abs=0)


@pytest.mark.parametrize('dtype', [np.float16, np.float32, np.float64])
def test_fractional_floats_of_every_width_keep_their_fractions(dtype):
    # float16 is 2 bytes like int16: it must still take the float path (an integer work
    # array would cut 0.25 to 0)
    block = np.array([[0.25, 1.5, -2.75], [0.75, 1.0, -2.25], [0.5, 2.0, -2.5],
                      [0.5, 1.5, -2.5]], dtype=dtype)
    means, devs = window_stats(np.stack([block, block + dtype(0.5)]))
    assert means.dtype == np.float64
    assert means.tolist() == [[0.5, 1.5, -2.5], [1.0, 2.0, -2.0]]
    assert devs.tolist() == [(0.125 + 0.25 + 0.125) / 3] * 2


def test_integer_and_float_inputs_of_the_same_counts_agree_bit_for_bit():
    rng = np.random.default_rng(7)
    raw = rng.integers(0, 256, size=(5, 40, 3))
    ref = window_stats(raw.astype(np.float64))
    for dtype in (np.uint8, np.int16, np.uint16, np.int32, np.int64):
        got = window_stats(raw.astype(dtype))
        assert got[0].tolist() == ref[0].tolist() and got[1].tolist() == ref[1].tolist()


def test_the_input_is_left_as_it_was():
    raw = np.arange(24, dtype=np.uint8).reshape(2, 4, 3)
    keep = raw.copy()
    fl = raw.astype(np.float64)
    keep_fl = fl.copy()
    window_stats(raw)
    window_stats(fl)
    assert np.array_equal(raw, keep) and np.array_equal(fl, keep_fl)


@pytest.mark.parametrize('bad', [40.0, 2.5, '40', None, True, False, [40]])
def test_window_size_must_be_an_integer(bad):
    with pytest.raises(ValueError, match='integer'):
        check_window_size(bad)


@pytest.mark.parametrize('bad', [1, 0, -4, np.int64(1)])
def test_window_size_must_be_at_least_two(bad):
    with pytest.raises(ValueError, match='at least 2'):
        check_window_size(bad)


def test_window_size_of_numpy_integers_is_a_python_int():
    for good in (2, np.int32(40), np.uint16(7), 100000):
        got = check_window_size(good)
        assert type(got) is int and got == int(good)


@pytest.mark.parametrize('bad', [0, 0.0, -1.2, float('nan'), float('inf'), 'x', None, [1]])
def test_threshold_must_be_finite_and_positive(bad):
    with pytest.raises(ValueError):
        check_threshold(bad)


def test_threshold_is_a_float():
    for good, want in ((1, 1.0), ('1.5', 1.5), (np.float32(0.5), 0.5), (1e-9, 1e-9)):
        got = check_threshold(good)
        assert type(got) is float and got == want


def test_verdicts_at_the_tie_and_with_no_reference():
    dev = np.array([0.0, 0.5, 1.0, 1.5])
    assert verdicts(dev, 0.5, 2.0).tolist() == [False, False, True, True]   # 1.0 / 0.5 == 2
    assert verdicts(dev, 0.0, 2.0).tolist() == [False] * 4
    assert verdicts(dev, 0.0, 2.0).dtype == bool
