"""The readers' one-pass checks and the Parquet reader's direct copies (issue 28's speed).

``common._step_bounds`` checks the times block by block (no array of every step) and
``_median_step`` takes a regular clock's step as the median without sorting;
``_recording`` counts non-finite rows only when the sum says there are some;
``load_parquet`` copies the common time types straight into their array, row group by row
group, and reads the column again whole when it meets a null. Each is pinned here against
the plain numpy form it replaces.
"""
import numpy as np
import pytest

from accel_selfcal.recordings import common, read_input, RecordingError

pa = pytest.importorskip('pyarrow')
pq = pytest.importorskip('pyarrow.parquet')


def _time_steps(t):
    """The first bad step, else the median step, as ``_checked_times`` takes them."""
    bad, low, high = common._step_bounds(t)
    return (bad, None) if low is None else (None, common._median_step(t, low, high))


def _reference_steps(t):
    t = t.astype(np.int64, copy=False) if t.dtype.kind in 'iu' else t
    dt = np.diff(t)
    if dt.size and not np.all(dt > 0):
        return int(np.flatnonzero(dt <= 0)[0]), None
    return None, (np.median(dt) if dt.size else None)


@pytest.mark.parametrize('kind', ['regular', 'jitter', 'float', 'uint', 'short'])
def test_time_steps_equal_the_numpy_form(monkeypatch, kind):
    monkeypatch.setattr(common, '_STEP_BLOCK', 1000)   # many blocks, one partial
    rng = np.random.default_rng(4)
    n = 1 if kind == 'short' else 5_321
    t = {'regular': np.arange(n, dtype=np.int64) * 10_000_000,
         'jitter': np.cumsum(rng.integers(9, 12, n)).astype(np.int64),
         'float': np.cumsum(rng.uniform(0.009, 0.011, n)),
         'uint': np.arange(n, dtype=np.uint16) * 3,
         'short': np.array([5], dtype=np.int64)}[kind]
    got = _time_steps(t)
    want = _reference_steps(t)
    assert got[0] is want[0] is None
    assert got[1] == want[1] and (got[1] is None or np.asarray(got[1]).dtype == np.float64)


@pytest.mark.parametrize('at', [0, 999, 1000, 1001, 4000, 5319])   # across block edges
@pytest.mark.parametrize('repeat', [True, False])
def test_time_steps_find_the_first_bad_step(monkeypatch, at, repeat):
    monkeypatch.setattr(common, '_STEP_BLOCK', 1000)
    t = np.arange(5_321, dtype=np.int64) * 10
    t[at + 1] = t[at] if repeat else t[at] - 3
    if at + 2 < t.size:
        t[at + 2:] -= 100   # a later bad step too: the first one is reported
    assert _time_steps(t) == _reference_steps(t) == (at, None)


def test_bad_time_message_says_repeated_or_goes_back(tmp_path):
    for bad, word in ((5, 'repeated'), (4, 'goes back')):
        t = np.arange(50, dtype=np.int64) * 10_000_000
        t[7] = t[6] if bad == 5 else t[6] - 1
        with pytest.raises(RecordingError, match=f'sample 8 {word}'):
            common._recording('x', t, np.zeros((50, 3)) + [0, 0, 1], 1, 'g', None, 'test',
                              {'time': 't_ns'})


@pytest.mark.filterwarnings('ignore:overflow:RuntimeWarning')   # the unit check's norm
def test_non_finite_rows_are_counted_and_huge_finite_values_are_not():
    t = np.arange(100, dtype=np.int64) * 10_000_000
    xyz = np.zeros((100, 3)) + [0.0, 0.0, 1.0]
    xyz[[3, 9, 9, 40], [0, 1, 2, 2]] = [np.nan, np.inf, -np.inf, np.nan]
    rec = common._recording('x', t, xyz, 1, 'g', None, 'test', {'time': 't_ns'})
    assert rec.meta['non_finite_raw'] == 3
    huge = np.zeros((100, 3)) + [0.0, 0.0, 1.0]
    huge[10:20] = 1e308   # finite, but their sum overflows: counted row by row, none
    rec = common._recording('x', t, huge, 1, 'g', None, 'test', {'time': 't_ns'})
    assert rec.meta['non_finite_raw'] == 0


def _write(path, t, xyz, row_group_size=700):
    table = pa.table({'time': t, 'ax_g': xyz[:, 0], 'ay_g': xyz[:, 1], 'az_g': xyz[:, 2]})
    pq.write_table(table, path, row_group_size=row_group_size)


@pytest.mark.parametrize('kind', ['timestamp_ns', 'timestamp_ms', 't_ns', 't_s', 'int32'])
def test_parquet_times_of_every_type_read_alike(tmp_path, kind):
    rng = np.random.default_rng(8)
    n = 3_000
    xyz = rng.normal(0.0, 0.01, (n, 3)) + [0.0, 0.0, 1.0]
    ns = np.arange(n, dtype=np.int64) * 10_000_000 + 1_700_000_000_000_000_000
    t = {'timestamp_ns': pa.array(ns, pa.timestamp('ns')),
         'timestamp_ms': pa.array(ns // 1_000_000, pa.timestamp('ms')),
         't_ns': pa.array(ns), 't_s': pa.array(ns / 1e9),
         'int32': pa.array((np.arange(n) * 10).astype(np.int32))}[kind]
    path = tmp_path / 'rec.parquet'
    table = pa.table({'t_ms' if kind == 'int32' else ('t_ns' if kind == 't_ns' else 'time'):
                      t, 'ax_g': xyz[:, 0], 'ay_g': xyz[:, 1], 'az_g': xyz[:, 2]})
    pq.write_table(table, path, row_group_size=700)
    rec = read_input(path)
    np.testing.assert_array_equal(rec.raw, xyz)
    if kind == 't_s':
        want = np.round(ns / 1e9 * 1e9).astype(np.int64)
    elif kind == 'int32':
        want = np.arange(n, dtype=np.int64) * 10_000_000
    else:
        want = ns
    np.testing.assert_array_equal(rec.t_ns, want)
    assert rec.rate_hz == pytest.approx(100.0, rel=1e-4)


@pytest.mark.parametrize('kind', ['timestamp_ns', 't_s'])
def test_parquet_time_null_in_a_later_row_group_is_refused(tmp_path, kind):
    n = 3_000
    xyz = np.zeros((n, 3)) + [0.0, 0.0, 1.0]
    ns = np.arange(n, dtype=np.int64) * 10_000_000
    mask = np.zeros(n, bool)
    mask[2_100] = True   # the fourth row group: three were copied already
    t = (pa.array(ns, pa.timestamp('ns'), mask=mask) if kind == 'timestamp_ns'
         else pa.array(ns / 1e9, mask=mask))
    path = tmp_path / 'rec.parquet'
    pq.write_table(pa.table({'time': t, 'ax_g': xyz[:, 0], 'ay_g': xyz[:, 1],
                             'az_g': xyz[:, 2]}), path, row_group_size=700)
    with pytest.raises(RecordingError, match=(r'sample 2101: the time is not finite'
                                              if kind == 'timestamp_ns'
                                              else "'time' has empty times")):
        read_input(path)
