"""Tests of the streaming histogram medians (core/median.py)."""
import json

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from accel_selfcal.core.errors import StateError
from accel_selfcal.core.median import HistogramMedian


@settings(max_examples=60, deadline=None)
@given(blocks=st.lists(st.lists(st.tuples(st.integers(0, 255), st.integers(0, 255),
                                          st.integers(0, 255)), min_size=1, max_size=30),
                       min_size=1, max_size=6))
def test_integer_median_equals_numpy_on_every_prefix(blocks):
    med = HistogramMedian(0, 255)
    seen = []
    for block in blocks:
        med.update(np.array(block))
        seen += block
        assert med.median().tolist() == np.median(np.array(seen), axis=0).tolist()


def test_even_count_is_mean_of_two_middle_values():
    med = HistogramMedian(0, 255)
    med.update(np.array([[10, 0, 255], [13, 0, 254], [200, 1, 0], [3, 1, 0]]))
    assert med.median().tolist() == [11.5, 0.5, 127.0]


def test_memory_independent_of_stream_length():
    med = HistogramMedian(0, 255)
    rng = np.random.default_rng(0)
    size = med.counts.nbytes
    for _ in range(50):
        med.update(rng.integers(0, 256, (1000, 3)))
    assert med.counts.nbytes == size and med.total == 50000


def test_float_estimate_within_one_bin_width():
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 1.0, (20001, 3)) * [0.3, 1.0, 0.7] + [0.5, -1.0, 2.0]
    med = HistogramMedian(-4.0, 4.0, integer=False, n_bins=4096)
    for block in np.array_split(x, 7):
        med.update(block)
    err = np.abs(med.median() - np.median(x, axis=0))
    assert np.all(err <= med.width)
    assert med.out_of_range == int(((x < -4) | (x >= 4)).sum())


def test_out_of_range_values_are_clipped_and_counted():
    med = HistogramMedian(0, 255)
    med.update(np.array([[-5, 300, 10]]))
    assert med.out_of_range == 2
    assert med.median().tolist() == [0.0, 255.0, 10.0]


def test_decay_forgets_old_data():
    med = HistogramMedian(0, 255, decay=0.9)
    plain = HistogramMedian(0, 255)
    for value in [100] * 50 + [140] * 60:
        for m in (med, plain):
            m.decay_step()
            m.update(np.full((20, 3), value))
    assert med.median().tolist() == [140.0] * 3
    assert plain.median().tolist() == [140.0] * 3
    assert HistogramMedian(0, 255, decay=0.9).median() is None
    # after 40 windows of 140 following 50 of 100, plain still sits at 100; decayed moved
    a, b = HistogramMedian(0, 255, decay=0.9), HistogramMedian(0, 255)
    for value in [100] * 50 + [140] * 40:
        for m in (a, b):
            m.decay_step()
            m.update(np.full((20, 3), value))
    assert a.median()[0] == 140.0 and b.median()[0] == 100.0


def test_state_round_trip_and_bad_state():
    med = HistogramMedian(0, 255)
    med.update(np.random.default_rng(2).integers(0, 256, (101, 3)))
    back = HistogramMedian.from_state(json.loads(json.dumps(med.get_state())))
    assert back.median().tolist() == med.median().tolist()
    state = med.get_state()
    state['bins'][0] = [999]
    state['counts'][0] = [1.0]
    with pytest.raises(StateError):
        HistogramMedian.from_state(state)
    with pytest.raises(StateError):
        HistogramMedian.from_state({'format': 'nope'})


def test_bad_settings_raise():
    with pytest.raises(ValueError):
        HistogramMedian(5, 5)
    with pytest.raises(ValueError):
        HistogramMedian(0.5, 10)
    with pytest.raises(ValueError):
        HistogramMedian(0, 255, decay=0.0)
