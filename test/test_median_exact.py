"""HistogramMedian pinned on constructed cases: range ends, weights, decay, interpolation, state.

Written from the survivors of ``make mutate`` on core/median.py (docs/testing.md): each
test states a rule of the module's docstring and checks it with values computed by hand.
"""
import numpy as np
import pytest

from accel_selfcal.core.errors import StateError
from accel_selfcal.core.median import HistogramMedian


def test_defaults_are_one_bin_per_8_bit_count():
    med = HistogramMedian()
    assert (med.lo, med.hi, med.n_bins, med.width, med.axes) == (0.0, 255.0, 256, 1.0, 3)
    assert med.decay == 1.0 and med.integer
    assert HistogramMedian(0, 1, integer=False).n_bins == 4096
    assert HistogramMedian(-128, 127).n_bins == 256


def test_bin_counts_limits_are_exact():
    assert HistogramMedian(0, 1, integer=False, n_bins=2).n_bins == 2
    with pytest.raises(ValueError, match='n_bins must be >= 2'):
        HistogramMedian(0, 1, integer=False, n_bins=1)
    assert HistogramMedian(0, 1, integer=False, n_bins=1 << 20, axes=1).n_bins == 1 << 20
    with pytest.raises(ValueError, match='too many'):
        HistogramMedian(0, 1, integer=False, n_bins=(1 << 20) + 1, axes=1)
    with pytest.raises(ValueError, match='too many'):
        HistogramMedian(0, 1 << 20)        # 2^20 + 1 integer bins
    assert HistogramMedian(0, (1 << 20) - 1, axes=1).n_bins == 1 << 20
    assert HistogramMedian(decay=1.0).decay == 1.0
    for bad in (0.0, 1.0000001, 2.0, -0.5):
        with pytest.raises(ValueError, match='decay'):
            HistogramMedian(decay=bad)


def test_range_ends_are_in_range_and_one_beyond_is_clipped_and_counted():
    med = HistogramMedian(-128, 127, axes=1)
    idx = med.bin_index(np.array([-128, 127, -127, 0]))
    assert idx.tolist() == [0, 255, 1, 128] and med.out_of_range == 0
    idx = med.bin_index(np.array([-129, 128, 500]))
    assert idx.tolist() == [0, 255, 255] and med.out_of_range == 3
    med.update(np.array([[-129], [128], [127]]))
    assert med.counts[0, 255] == 2 and med.counts[0, 0] == 1 and med.out_of_range == 5
    f = HistogramMedian(0.0, 1.0, integer=False, n_bins=4, axes=1)
    assert f.bin_index(np.array([0.0, 0.2499, 0.25, 0.9999])).tolist() == [0, 0, 1, 3]
    assert f.out_of_range == 0
    assert f.bin_index(np.array([1.0, -1e-9])).tolist() == [3, 0] and f.out_of_range == 2


def test_float32_input_is_binned_in_float64():
    """float32 samples (a .npy recording) are binned as their float64 values: -3.902344
    is in bin 1048 of [-8, 8) in 4096 bins; float32 arithmetic would put it in 1049."""
    med = HistogramMedian(-8.0, 8.0, integer=False, axes=1)
    v = np.float32(-3.902344)
    assert np.floor((np.float64(v) + 8.0) / (16 / 4096)) == 1048
    assert med.bin_index(np.array([v])).tolist() == [1048]


def test_weights_and_totals_of_update_and_update_bins():
    a = HistogramMedian(0, 9)
    b = HistogramMedian(0, 9)
    x = np.array([[1, 2, 3], [1, 5, 9], [4, 5, 6]])
    a.update(x)
    a.update(x[:1], weight=2.5)
    b.update_bins(b.bin_index(x))
    b.update_bins(b.bin_index(x[:1]), 2.5)
    for med in (a, b):
        assert med.total == 5.5
        assert med.counts[0].tolist() == [0, 4.5, 0, 0, 1, 0, 0, 0, 0, 0]
        assert med.counts[2, 3] == 3.5 and med.counts.sum() == 3 * 5.5
    c = HistogramMedian(0, 9)
    c.update_bins(c.bin_index(x))
    assert c.total == 3.0 and c.counts.sum() == 9.0    # the default weight is 1
    c.update(np.empty((0, 3)))
    assert c.total == 3.0


def test_decay_step_scales_counts_and_total():
    med = HistogramMedian(0, 9, axes=1, decay=0.5)
    med.update(np.array([[2], [2], [7]]))
    med.decay_step()
    assert med.total == 1.5 and med.counts[0, 2] == 1.0 and med.counts[0, 7] == 0.5
    med.update(np.array([[7], [7]]))        # 1 at 2, 2.5 at 7: the weighted median is 7
    assert med.total == 3.5 and med.median().tolist() == [7.0]
    still = HistogramMedian(0, 9, axes=1)
    still.update(np.array([[2]]))
    still.decay_step()
    assert still.total == 1.0 and still.counts[0, 2] == 1.0


def test_weighted_half_within_rounding_is_the_even_split():
    """Weights that should tie at half but differ by rounding (1000 decayed by 0.9 fourteen
    times against 1000 * 0.9**14 computed once): the tolerance is relative to the total,
    so it is still the even-split rule, the mean of the two values."""
    med = HistogramMedian(0, 9, axes=1, decay=0.9)
    med.update(np.array([[1]]), 1000.0)
    for _ in range(14):
        med.decay_step()
    med.update(np.array([[2]]), 1000.0 * 0.9 ** 14)
    cum = np.cumsum(med.counts[0])
    assert cum[1] != 0.5 * cum[-1]   # the constructed rounding difference
    assert med.median().tolist() == [1.5]


def _float_med(counts_by_bin, n_bins=4, lo=0.0, hi=4.0):
    med = HistogramMedian(lo, hi, integer=False, n_bins=n_bins, axes=1)
    for b, w in counts_by_bin.items():
        med.update(np.array([[lo + (b + 0.5) * (hi - lo) / n_bins]]), weight=w)
    return med.median()[0]


@pytest.mark.parametrize('bins,want', [
    ({0: 4.0}, 0.5),                 # all in bin 0: half of its weight at its middle
    ({0: 1.0, 1: 3.0}, 1 + 1 / 3),   # half (2) is 1 into bin 1's 3
    ({0: 1.0, 1: 1.0, 2: 2.0}, 2.0),  # exactly at the edge of bins 1 and 2
    ({0: 0.25, 1: 0.5}, 1.25),       # weights below 1 (decayed)
    ({1: 0.3, 3: 0.1}, 1 + 0.2 / 0.3),
    ({0: 1.0, 2: 0.5, 3: 0.5}, 1.0),
    ({0: 0.5, 1: 0.25, 2: 0.75}, 2 + 0.0 / 0.75),
    ({0: 1.0, 1: 1.0, 2: 4.0}, 2.25),  # two bins below the one holding half
])
def test_float_median_interpolates_linearly_inside_its_bin(bins, want):
    assert _float_med(bins) == pytest.approx(want, abs=1e-12)
    # the same with an offset range and other bin width
    assert _float_med(bins, lo=-2.0, hi=6.0) == pytest.approx(-2.0 + 2 * want, abs=1e-12)


def _state(**changes):
    med = HistogramMedian(0, 9, axes=2, decay=0.75)
    med.update(np.array([[1, 2], [3, 9]]))
    med.bin_index(np.array([12]))
    state = med.get_state()
    state.update(changes)
    return state


def test_state_round_trip_keeps_every_field():
    back = HistogramMedian.from_state(_state())
    assert (back.decay, back.out_of_range, back.total, back.axes) == (0.75, 1, 2.0, 2)
    np.testing.assert_array_equal(back.median(), [2.0, 5.5])
    f = HistogramMedian(0.0, 1.0, integer=False, n_bins=10, axes=1)
    f.update(np.array([[0.55]]))
    g = HistogramMedian.from_state(f.get_state())
    assert g.n_bins == 10 and g.width == pytest.approx(0.1) and not g.integer
    assert g.median()[0] == pytest.approx(f.median()[0])
    empty = HistogramMedian.from_state(HistogramMedian().get_state())
    assert empty.median() is None and empty.total == 0.0


@pytest.mark.parametrize('changes', [
    {'version': 2}, {'version': 0}, {'format': 'other'}, {'bins': [[1, 10], [2, 9]]},
    {'bins': [[1, -1], [2, 9]]}, {'counts': [[1.0, -1.0], [1.0, 1.0]]},
    {'counts': [[1.0, float('nan')], [1.0, 1.0]]}, {'total': -1.0}, {'total': float('inf')},
    {'bins': [[1], [2, 9]]},
])
def test_bad_states_are_refused(changes):
    with pytest.raises(StateError):
        HistogramMedian.from_state(_state(**changes))
