"""``open_passes`` / ``ParquetPasses`` on small constructed Parquet files, by value.

12 rows in row groups of 4 (three groups, then a smaller last one where said): which
files are taken, the times of the first pass (a view of one array, every type taken), the
samples in one buffer reused, a null time met, the checked head, the columns each pass
reads and in which thread, and the footer's row count held against the groups read.
"""
import threading

import numpy as np
import pytest

from accel_selfcal.recordings import RecordingError
from accel_selfcal.recordings import parquetfile
from accel_selfcal.recordings.parquetfile import ParquetPasses, open_passes

pa = pytest.importorskip('pyarrow')
pq = pytest.importorskip('pyarrow.parquet')

N = 12
GROUP = 4
T0 = 1_700_000_000_000_000_000
STEP = 10_000_000
NS = T0 + np.arange(N, dtype=np.int64) * STEP
XYZ = np.stack([np.arange(N) * 0.015625, -np.arange(N) * 0.03125,
                1.0 + np.arange(N) * 0.0078125], axis=1)
AXES = ['ax_g', 'ay_g', 'az_g']


def _write(path, time=None, time_name='time', extra=None, xyz=XYZ, group=GROUP):
    cols = {time_name: pa.array(NS, pa.timestamp('ns')) if time is None else time}
    cols.update({name: xyz[:, k] for k, name in enumerate(AXES)})
    cols.update(extra or {})
    pq.write_table(pa.table(cols), path, row_group_size=group)
    return path


def _pass(passes):
    """One pass: [(times copy or None, samples copy)], and the sample arrays as yielded."""
    got, arrays = [], []
    for times, samples in passes.chunks():
        got.append((None if times is None else times.copy(), samples.copy()))
        arrays.append(samples)
    return got, arrays


@pytest.mark.parametrize('name, time, dtype, t_ns, rate', [
    ('time', pa.array(NS, pa.timestamp('ns')), np.int64, NS, 100.0),
    ('t_ns', pa.array(NS, pa.int64()), np.int64, NS, 100.0),
    ('t_ms', pa.array(np.arange(N) * 10, pa.int64()), np.int64,
     np.arange(N, dtype=np.int64) * STEP, 100.0),
    ('time', pa.array(1000.0 + np.arange(N) * 0.015625, pa.float64()), np.float64,
     1_000_000_000_000 + np.arange(N, dtype=np.int64) * 15_625_000, 64.0),
])
def test_the_first_pass_gives_the_times_and_the_head_checks_them(
        tmp_path, name, time, dtype, t_ns, rate):
    passes = open_passes(_write(tmp_path / 'r.parquet', time, name))
    assert isinstance(passes, ParquetPasses) and passes.rows == N
    assert passes.t is None and passes.null_time is False
    got, _ = _pass(passes)
    assert len(got) == 3 and not passes.null_time
    for g, (times, samples) in enumerate(got):
        assert times.dtype == dtype and samples.dtype == np.float64
        np.testing.assert_array_equal(samples, XYZ[g * GROUP:(g + 1) * GROUP])
    held = np.asarray(time.cast(pa.int64()) if dtype == np.int64 else time)
    np.testing.assert_array_equal(np.concatenate([t for t, _ in got]), held)
    assert passes.t.dtype == dtype
    np.testing.assert_array_equal(passes.t, held)
    again, _ = _pass(passes)   # a later pass: the samples alone, the same
    assert [t for t, _ in again] == [None] * 3
    np.testing.assert_array_equal(np.concatenate([s for _, s in again]), XYZ)
    head = passes.head()
    np.testing.assert_array_equal(head.t_ns, t_ns)
    assert head.t_ns.dtype == np.int64 and head.rate_hz == rate
    unit = {'time': 'ns' if dtype == np.int64 else 's', 't_ns': 'ns', 't_ms': 'ms'}[name]
    assert head.meta == {'source': str(tmp_path / 'r.parquet'), 'reader': 'parquet',
                         'input_units': 'g',
                         'columns': {'time': name, 'axes': AXES, 'time_unit': unit},
                         'non_finite_raw': None}
    assert head.raw.shape == (N, 3) and np.isnan(head.raw).all()
    assert not head.raw.flags.writeable
    assert head.labels is None and head.temperature is None


def test_the_times_are_views_of_one_array_and_the_samples_one_buffer(tmp_path):
    passes = open_passes(_write(tmp_path / 'r.parquet'))
    times, arrays = [], []
    for t, samples in passes.chunks():
        times.append(t)
        arrays.append(samples)
    assert all(np.shares_memory(t, passes.t) for t in times)
    assert all(np.shares_memory(a, arrays[0]) for a in arrays)
    # a last group smaller than the first: the same buffer; a larger one: a new buffer
    passes = open_passes(_write(tmp_path / 's.parquet', group=5))   # 5, 5, 2
    got, arrays = _pass(passes)
    assert [s.shape[0] for _, s in got] == [5, 5, 2]
    assert all(np.shares_memory(a, arrays[0]) for a in arrays)
    np.testing.assert_array_equal(np.concatenate([s for _, s in got]), XYZ)


def test_an_implausible_rate_in_the_head_is_the_reads_error(tmp_path):
    src = _write(tmp_path / 'r.parquet', pa.array(np.arange(N) * 10, pa.int64()), 't_s')
    passes = open_passes(src)
    _pass(passes)
    with pytest.raises(RecordingError) as err:
        passes.head()
    assert "times in 't_s' named as s give a sample rate of 0.1 Hz" in str(err.value)
    src = _write(tmp_path / 'u.parquet', pa.array(np.arange(N) * 10, pa.int64()), 'time')
    passes = open_passes(src, time_unit='s')
    _pass(passes)
    with pytest.raises(RecordingError, match="'time' named as s give"):
        passes.head()
    slow = pa.array(np.arange(N) * 4.0, pa.float64())
    passes = open_passes(_write(tmp_path / 'v.parquet', slow))
    _pass(passes)
    with pytest.raises(RecordingError, match="'time' read as s give a sample rate of 0.25 Hz"):
        passes.head()


@pytest.mark.parametrize('row', [0, 5, 11])
def test_a_null_time_is_met_and_the_pass_gives_no_more_times(tmp_path, row):
    ts = [None if i == row else v for i, v in enumerate(NS.tolist())]
    passes = open_passes(_write(tmp_path / 'r.parquet', pa.array(ts, pa.timestamp('ns'))))
    got, _ = _pass(passes)
    bad = row // GROUP
    for g, (times, samples) in enumerate(got):
        np.testing.assert_array_equal(samples, XYZ[g * GROUP:(g + 1) * GROUP])
        if g < bad:
            np.testing.assert_array_equal(times, NS[g * GROUP:(g + 1) * GROUP])
        else:
            assert times is None
    assert passes.null_time is True and passes.t is None


@pytest.mark.parametrize('kind', ['temperature', 'counts', 'int32', 'float32', 'timestamp[ms]'])
def test_what_is_read_whole_gives_no_passes(tmp_path, kind):
    time, extra, units = None, None, None
    if kind == 'temperature':
        extra = {'temperature': np.linspace(20, 30, N)}
    elif kind == 'counts':
        units = 'counts'
    elif kind == 'int32':
        time = pa.array(np.arange(N) * 10, pa.int32())
    elif kind == 'float32':
        time = pa.array(np.arange(N) * 0.01, pa.float32())
    else:
        time = pa.array(NS // 1_000_000, pa.timestamp('ms'))
    assert open_passes(_write(tmp_path / 'r.parquet', time, extra=extra), units) is None
    assert open_passes(_write(tmp_path / 'l.parquet', extra={'label': ['a'] * N})) is not None


def test_the_callers_units_columns_and_time_unit_are_taken(tmp_path):
    src = _write(tmp_path / 'r.parquet', pa.array(np.arange(N) * 10, pa.int64()), 'stamp')
    passes = open_passes(src, 'm/s^2', 'stamp,az_g,ay_g,ax_g', 'ms')
    f = passes.file
    want = ('m/s^2', 'stamp', ['az_g', 'ay_g', 'ax_g'], 1_000_000, True)
    assert (f.units, f.t_name, f.axes, f.scale, f.named) == want
    got, _ = _pass(passes)
    np.testing.assert_array_equal(np.concatenate([s for _, s in got]), XYZ[:, ::-1])
    assert passes.head().rate_hz == 100.0
    with pytest.raises(RecordingError, match='no column'):
        open_passes(src, None, 'stamp,a,b,c')


class _Reads:
    """Records each read_row_group's (index, columns, use_threads, thread name)."""

    def __init__(self, monkeypatch, rows=None):
        self.calls = []
        spy, real = self, pq.ParquetFile.read_row_group

        def read_row_group(handle, i, columns=None, use_threads=True, **kw):
            spy.calls.append((i, list(columns), use_threads,
                              threading.current_thread().name))
            table = real(handle, i, columns=columns, use_threads=use_threads, **kw)
            if rows is not None:
                table = rows(i, table)
            return table
        monkeypatch.setattr(pq.ParquetFile, 'read_row_group', read_row_group)


def test_each_pass_reads_its_columns_a_group_at_a_time_in_the_reading_thread(
        tmp_path, monkeypatch):
    passes = open_passes(_write(tmp_path / 'r.parquet'))
    reads = _Reads(monkeypatch)
    _pass(passes)
    assert [c[:3] for c in reads.calls] == [(i, ['time', *AXES], True) for i in range(3)]
    assert {c[3] for c in reads.calls} == {'parquet-pass_0'}
    reads.calls.clear()
    _pass(passes)
    assert [c[:3] for c in reads.calls] == [(i, AXES, True) for i in range(3)]


def test_a_pass_left_early_reads_no_more_groups(tmp_path, monkeypatch):
    passes = open_passes(_write(tmp_path / 'r.parquet', group=2))   # 6 groups
    reads = _Reads(monkeypatch)
    chunks = passes.chunks()
    next(chunks)
    chunks.close()
    assert [c[0] for c in reads.calls] in ([0], [0, 1])   # the one read ahead at most
    assert passes.t is None


@pytest.mark.parametrize('change, words', [
    (lambda i, t: t.slice(0, 3) if i == 1 else t, '11 rows where the footer says 12'),
    (lambda i, t: pa.concat_tables([t, t]) if i == 2 else t, 'more rows than the footer says'),
    (lambda i, t: pa.concat_tables([t, t.slice(0, 1)]) if i == 2 else t,
     'more rows than the footer says'),
])
def test_the_groups_rows_are_held_against_the_footer(tmp_path, monkeypatch, change, words):
    src = _write(tmp_path / 'r.parquet')
    passes = open_passes(src)
    _Reads(monkeypatch, change)
    with pytest.raises(RecordingError) as err:
        _pass(passes)
    assert str(err.value) == f'{src}: cannot read: {words}'


@pytest.mark.parametrize('change, words', [
    (lambda i, t: t.slice(0, 3) if i == 1 else t, '11 rows where the footer says 12'),
    (lambda i, t: pa.concat_tables([t, t]) if i == 2 else t, 'more rows than the footer says'),
    (lambda i, t: (_ for _ in ()).throw(pa.ArrowInvalid('broken')) if i == 1 else t,
     'broken'),
])
def test_the_whole_read_holds_its_groups_to_the_footer_alike(tmp_path, monkeypatch, change,
                                                             words):
    """load_parquet reads the same groups (in its own thread, none ahead) and says the same
    reason, once: not wrapped a second time by its own read errors' clause."""
    src = _write(tmp_path / 'r.parquet')
    reads = _Reads(monkeypatch, change)
    with pytest.raises(RecordingError) as err:
        parquetfile.load_parquet(src)
    assert str(err.value) == f'{src}: cannot read: {words}'
    assert {c[3] for c in reads.calls} == {threading.current_thread().name}


def test_an_exact_footer_count_passes(tmp_path, monkeypatch):
    passes = open_passes(_write(tmp_path / 'r.parquet'))
    _Reads(monkeypatch, lambda i, t: t.slice(0, 3) if i == 0 else (
        pa.concat_tables([t, t.slice(0, 1)]) if i == 2 else t))   # 3 + 4 + 5 = 12
    got, _ = _pass(passes)
    assert [s.shape[0] for _, s in got] == [3, 4, 5]


@pytest.mark.parametrize('exc', [OSError('disk'), ValueError('bad'),
                                 pa.ArrowInvalid('broken')])
def test_a_failed_group_read_is_a_read_error(tmp_path, monkeypatch, exc):
    src = _write(tmp_path / 'r.parquet')
    passes = open_passes(src)

    def fail(i, t):
        if i == 1:
            raise exc
        return t
    _Reads(monkeypatch, fail)
    with pytest.raises(RecordingError) as err:
        _pass(passes)
    assert str(err.value) == f'{src}: cannot read: {exc}'


def test_the_direct_time_types(tmp_path):
    assert parquetfile._direct_time(pa, pa.float64()) is np.float64
    assert parquetfile._direct_time(pa, pa.int64()) is np.int64
    assert parquetfile._direct_time(pa, pa.timestamp('ns')) is np.int64
    for other in (pa.float32(), pa.int32(), pa.uint64(), pa.timestamp('us'),
                  pa.timestamp('ns', tz='UTC')):
        assert parquetfile._direct_time(pa, other) is None


def test_a_null_sample_is_nan_in_its_pass(tmp_path):
    ay = [None if i in (2, 9) else v for i, v in enumerate(XYZ[:, 1].tolist())]
    path = tmp_path / 'r.parquet'
    pq.write_table(pa.table({'time': pa.array(NS, pa.timestamp('ns')), 'ax_g': XYZ[:, 0],
                             'ay_g': pa.array(ay, pa.float64()), 'az_g': XYZ[:, 2]}), path,
                   row_group_size=GROUP)
    want = XYZ.copy()
    want[[2, 9], 1] = np.nan
    passes = open_passes(path)
    for _ in range(2):
        got, _ = _pass(passes)
        np.testing.assert_array_equal(np.concatenate([s for _, s in got]), want)


def test_no_group_past_the_last_is_read_ahead(tmp_path, monkeypatch):
    import time
    passes = open_passes(_write(tmp_path / 'r.parquet'))
    reads = _Reads(monkeypatch)
    for pass_ in range(2):
        reads.calls.clear()
        for k, _ in enumerate(passes.chunks()):
            if k == 2:          # the last group: time for a read ahead of it to start
                time.sleep(0.2)
        assert [c[0] for c in reads.calls] == [0, 1, 2]
