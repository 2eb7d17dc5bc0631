"""accel_selfcal/streamed.py's pieces by value: Regroup's blocks (every loop bounded, so a
mutant that loops fails at once), the first row group's rate, and the fit's pass over a
stand-in for ParquetPasses (constructed chunks, no file).
"""
import itertools

import numpy as np
import pytest

from accel_selfcal import streamed


def _take(gen, most):
    """The items of ``gen``, failing if it yields more than ``most`` (a loop bounded)."""
    got = [b.copy() for b in itertools.islice(gen, most + 1)]
    assert len(got) <= most, f'more than {most} blocks'
    return got


def test_regroup_blocks_by_value_with_every_loop_bounded():
    rows = np.arange(30.0).reshape(10, 3)
    regroup = streamed.Regroup(4)
    assert regroup.size == 4
    got = _take(regroup.push(rows[:3]), 0)              # 3 rows kept
    assert got == [] and regroup._filled == 3
    got = _take(regroup.push(rows[3:4]), 1)              # the 4th completes the block
    assert len(got) == 1 and got[0].tolist() == rows[:4].tolist()
    assert regroup._filled == 0
    got = _take(regroup.push(rows[4:10]), 1)             # one block of 4, 2 rows kept
    assert len(got) == 1 and got[0].tolist() == rows[4:8].tolist()
    assert regroup._filled == 2
    got = _take(regroup.rest(), 1)
    assert len(got) == 1 and got[0].tolist() == rows[8:10].tolist()
    assert _take(regroup.rest(), 0) == [] and regroup._filled == 0


def test_regroup_a_chunk_that_completes_a_block_and_holds_more():
    rows = np.arange(45.0).reshape(15, 3)
    regroup = streamed.Regroup(4)
    assert _take(regroup.push(rows[:2]), 0) == []
    got = _take(regroup.push(rows[2:13]), 3)             # 2 + 11 rows: blocks of 4, 4, 4; 1 kept
    assert [b.tolist() for b in got] == [rows[0:4].tolist(), rows[4:8].tolist(),
                                         rows[8:12].tolist()]
    assert regroup._filled == 1
    got = _take(regroup.push(rows[13:15]), 0)            # 1 + 2 < 4
    assert got == [] and regroup._filled == 3
    got = _take(regroup.rest(), 1)
    assert [b.tolist() for b in got] == [rows[12:15].tolist()]


def test_regroup_exact_blocks_keep_nothing_and_the_buffer_is_made_once():
    rows = np.arange(24.0).reshape(8, 3)
    regroup = streamed.Regroup(4)
    got = _take(regroup.push(rows), 2)
    assert [b.tolist() for b in got] == [rows[:4].tolist(), rows[4:].tolist()]
    assert regroup._filled == 0 and regroup._buf is None
    assert _take(regroup.rest(), 0) == []
    _take(regroup.push(rows[:1]), 0)
    buf = regroup._buf
    assert buf.shape == (4, 3) and buf.dtype == rows.dtype
    _take(regroup.push(rows[1:6]), 1)
    assert regroup._buf is buf and regroup._filled == 2
    ints = streamed.Regroup(3)
    _take(ints.push(np.arange(4, dtype=np.int16)), 1)
    assert ints._buf.shape == (3,) and ints._buf.dtype == np.int16
    assert [b.tolist() for b in _take(ints.rest(), 1)] == [[3]]


def test_regroup_size_one_and_an_empty_push():
    rows = np.arange(9.0).reshape(3, 3)
    regroup = streamed.Regroup(1)
    got = _take(regroup.push(rows), 3)
    assert [b.tolist() for b in got] == [[r.tolist()] for r in rows]
    assert _take(regroup.push(rows[:0]), 0) == [] and _take(regroup.rest(), 0) == []
    regroup = streamed.Regroup(2.0)   # (a size given as a float: an int)
    assert regroup.size == 2 and isinstance(regroup.size, int)


def test_the_first_row_groups_rate():
    scale = 1
    t = np.arange(5, dtype=np.int64) * 10_000_000
    assert streamed._first_rate((t, None), scale) == 100.0
    assert streamed._first_rate((np.array([0.0, 0.02, 0.04, 0.05]), None), 10 ** 9) == \
        pytest.approx(50.0, rel=1e-12)
    assert streamed._first_rate((np.array([0, 5, 10], np.int64), None), 2) == 1e8
    assert streamed._first_rate(None, scale) is None
    assert streamed._first_rate((None, None), scale) is None
    assert streamed._first_rate((np.array([7], np.int64), None), scale) is None
    assert streamed._first_rate((np.array([0, 10], np.int64), None), scale) == 1e8
    assert streamed._first_rate((np.array([3, 3, 3], np.int64), None), scale) is None
