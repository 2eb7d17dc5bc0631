"""``load_parquet`` on small constructed Parquet files: exact times, values, metadata, errors.

Each file has 12 rows in row groups of 4 (three groups), so the row-group-by-row-group
copy, a null met in the first or a later group, and the whole-column re-read after it are
all reached. Times are chosen exact in every type (100 Hz in integers, 1/64 s in floats),
so ``t_ns`` is compared by value. Errors are compared whole: each names the file.
A spy on ``pyarrow.parquet.ParquetFile`` pins which reads are made: the columns asked for,
Arrow's threads, and the whole time column read again only after a null in a fast-path type.
"""
import numpy as np
import pytest

from accel_selfcal.recordings import RecordingError
from accel_selfcal.recordings.parquetfile import load_parquet

pa = pytest.importorskip('pyarrow')
pq = pytest.importorskip('pyarrow.parquet')

N = 12
GROUP = 4
T0 = 1_700_000_000_000_000_000          # ns since the epoch, a multiple of 1 s
STEP = 10_000_000                       # 100 Hz
NS = T0 + np.arange(N, dtype=np.int64) * STEP
#: the values: exact in float64, |a| ~ 1 g
XYZ = np.stack([np.arange(N) * 0.015625, -np.arange(N) * 0.03125,
                1.0 + np.arange(N) * 0.0078125], axis=1)
AXES = ['ax_g', 'ay_g', 'az_g']
UNITS_HINT = 'give --units (counts | g | m/s^2)'


def _write(path, cols, row_group_size=GROUP):
    table = pa.table(cols)
    pq.write_table(table, path, row_group_size=row_group_size)
    return path


def _axes(xyz=XYZ, names=AXES):
    return {name: xyz[:, k] for k, name in enumerate(names)}


def _file(tmp_path, time_name='time', time=None, extra=None, first=True, name='rec.parquet'):
    cols = {time_name: pa.array(NS, pa.timestamp('ns')) if time is None else time}
    rest = dict(_axes(), **(extra or {}))
    cols = dict(cols, **rest) if first else dict(rest, **cols)
    return _write(tmp_path / name, cols)


class _Spy:
    """Records the reads a ParquetFile is asked for (monkeypatched into pyarrow.parquet)."""

    def __init__(self, monkeypatch):
        self.groups, self.reads = [], []
        spy, base = self, pq.ParquetFile

        class ParquetFile(base):
            def read_row_group(self, i, columns=None, use_threads=True, **kw):
                spy.groups.append((i, None if columns is None else list(columns),
                                   use_threads))
                return super().read_row_group(i, columns=columns, use_threads=use_threads,
                                              **kw)

            def read(self, columns=None, use_threads=True, **kw):
                spy.reads.append((None if columns is None else list(columns), use_threads))
                return super().read(columns=columns, use_threads=use_threads, **kw)

        monkeypatch.setattr(pq, 'ParquetFile', ParquetFile)

    def each_group(self, wanted):
        return [(i, wanted, True) for i in range(N // GROUP)]


F_S = 1000.0 + np.arange(N) * 0.015625      # seconds, 64 Hz: exact in float32 and float64
F_NS = 1_000_000_000_000 + np.arange(N, dtype=np.int64) * 15_625_000

#: kind: (column name, column, expected t_ns, time unit read, rate in Hz)
TIMES = {
    'timestamp[ns]': ('time', pa.array(NS, pa.timestamp('ns')), NS, 'ns', 100.0),
    'timestamp[us]': ('time', pa.array(NS // 1_000, pa.timestamp('us')), NS, 'ns', 100.0),
    'timestamp[ms]': ('time', pa.array(NS // 1_000_000, pa.timestamp('ms')), NS, 'ns', 100.0),
    'timestamp[ns, UTC]': ('time', pa.array(NS, pa.timestamp('ns', tz='UTC')), NS, 'ns',
                           100.0),
    'timestamp[ms, Berlin]': ('stamp', pa.array(NS // 1_000_000, pa.timestamp(
        'ms', tz='Europe/Berlin')), NS, 'ns', 100.0),
    'int64 t_ns': ('t_ns', pa.array(NS, pa.int64()), NS, 'ns', 100.0),
    'int64 time': ('time', pa.array(NS, pa.int64()), NS, 'ns', 100.0),   # default ns
    'int64 t_ms': ('t_ms', pa.array(np.arange(N) * 10, pa.int64()),
                   np.arange(N, dtype=np.int64) * STEP, 'ms', 100.0),
    'int32 t_ms': ('t_ms', pa.array(np.arange(N) * 10, pa.int32()),
                   np.arange(N, dtype=np.int64) * STEP, 'ms', 100.0),
    'uint16 t_us': ('t_us', pa.array(np.arange(N) * 5_000, pa.uint16()),
                    np.arange(N, dtype=np.int64) * 5_000_000, 'us', 200.0),
    'float64 time': ('time', pa.array(F_S, pa.float64()), F_NS, 's', 64.0),  # default s
    'float32 time_s': ('time_s', pa.array(F_S, pa.float32()), F_NS, 's', 64.0),
    'float64 t_ms': ('t_ms', pa.array(F_S * 1000.0, pa.float64()), F_NS, 'ms', 64.0),
}


@pytest.mark.parametrize('kind', list(TIMES))
def test_times_of_each_type_are_read_exactly(tmp_path, kind):
    name, col, want, unit, rate = TIMES[kind]
    path = _file(tmp_path, name, col)
    rec = load_parquet(path)
    assert rec.t_ns.dtype == np.int64
    np.testing.assert_array_equal(rec.t_ns, want)
    np.testing.assert_array_equal(rec.raw, XYZ)
    assert rec.raw.dtype == np.float64
    assert rec.rate_hz == rate
    assert rec.meta == {'source': str(path), 'reader': 'parquet', 'input_units': 'g',
                        'columns': {'time': name, 'axes': AXES, 'time_unit': unit},
                        'non_finite_raw': 0}
    assert rec.labels is None and rec.temperature is None


def test_time_unit_given_wins_over_the_name_and_the_default(tmp_path):
    path = _file(tmp_path, 't_ms', pa.array(np.arange(N) * 10_000, pa.int64()))
    rec = load_parquet(path, time_unit='us')
    np.testing.assert_array_equal(rec.t_ns, np.arange(N, dtype=np.int64) * STEP)
    assert rec.meta['columns']['time_unit'] == 'us'
    path = _file(tmp_path, 'time', pa.array(F_S * 1000.0), name='f.parquet')
    rec = load_parquet(path, time_unit='ms')
    np.testing.assert_array_equal(rec.t_ns, F_NS)
    assert rec.meta['columns']['time_unit'] == 'ms'


@pytest.mark.parametrize('kind, word, unit, rate', [
    ('timestamp', 'named', 'ns', '1e+06'),     # an Arrow timestamp says its unit
    ('t_ns', 'named', 'ns', '1e+06'),          # the name does
    ('time', 'read', 'ns', '1e+06'),           # integers assumed ns
    ('float', 'read', 's', '1e-06')])          # floats assumed s
def test_an_implausible_rate_says_whether_the_unit_was_named(tmp_path, kind, word, unit,
                                                             rate):
    ticks = np.arange(N, dtype=np.int64) * 1_000
    col = {'timestamp': pa.array(ticks, pa.timestamp('ns')), 't_ns': pa.array(ticks),
           'time': pa.array(ticks), 'float': pa.array(ticks * 1e3)}[kind]
    name = 't_ns' if kind == 't_ns' else 'time'
    path = _file(tmp_path, name, col)
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value).startswith(
        f'{path}: times in {name!r} {word} as {unit} give a sample rate of {rate} Hz, '
        'outside 0.5 Hz to 100000 Hz')


@pytest.mark.parametrize('kind', ['timestamp[ns]', 'int64 t_ns', 'float64 time'])
def test_fast_types_are_copied_group_by_group_and_not_read_again(tmp_path, monkeypatch,
                                                                 kind):
    name, col, want, _, _ = TIMES[kind]
    path = _file(tmp_path, name, col, extra={'label': ['walk'] * N,
                                             'temperature': np.full(N, 25.5)})
    spy = _Spy(monkeypatch)
    rec = load_parquet(path)
    np.testing.assert_array_equal(rec.t_ns, want)
    assert spy.groups == spy.each_group([name, *AXES, 'label', 'temperature'])
    assert spy.reads == []


@pytest.mark.parametrize('kind', ['timestamp[ms]', 'timestamp[ns, UTC]', 'int32 t_ms',
                                  'float32 time_s'])
def test_other_types_are_gathered_with_the_groups_not_read_again(tmp_path, monkeypatch, kind):
    name, col, want, _, _ = TIMES[kind]
    path = _file(tmp_path, name, col)
    spy = _Spy(monkeypatch)
    rec = load_parquet(path)
    np.testing.assert_array_equal(rec.t_ns, want)
    assert spy.groups == spy.each_group([name, *AXES])
    assert spy.reads == []


def _with_null(values, typ, row):
    mask = np.zeros(N, bool)
    mask[row] = True
    return pa.array(values, typ, mask=mask)


@pytest.mark.parametrize('row', [1, 9])    # the first group, the last one
@pytest.mark.parametrize('kind, typ, values, name, fast', [
    ('timestamp[ns]', pa.timestamp('ns'), NS, 'time', True),
    ('timestamp[ms]', pa.timestamp('ms'), NS // 1_000_000, 'time', False),
    ('timestamp[ns, UTC]', pa.timestamp('ns', tz='UTC'), NS, 'time', False)])
def test_a_null_timestamp_is_a_time_that_is_not_finite(tmp_path, monkeypatch, row, kind,
                                                       typ, values, name, fast):
    # the time column last in the file: a re-read of the wrong column would be seen
    path = _file(tmp_path, name, _with_null(values, typ, row), first=False,
                 extra={'label': ['sit'] * N})
    spy = _Spy(monkeypatch)
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == f'{path}: sample {row + 1}: the time is not finite'
    assert spy.groups == spy.each_group([name, *AXES, 'label'])
    assert spy.reads == ([([name], True)] if fast else [])


@pytest.mark.parametrize('row', [0, 5, 11])
@pytest.mark.parametrize('typ, values, name, fast', [
    (pa.int64(), NS, 't_ns', True), (pa.float64(), F_S, 'time', True),
    (pa.int32(), np.arange(N) * 10, 't_ms', False),
    (pa.float32(), F_S, 'time_s', False)])
def test_a_null_number_time_is_refused_as_empty(tmp_path, monkeypatch, row, typ, values,
                                                name, fast):
    path = _file(tmp_path, name, _with_null(values, typ, row), first=False)
    spy = _Spy(monkeypatch)
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == f'{path}: {name!r} has empty times'
    assert spy.reads == ([([name], True)] if fast else [])


def test_null_values_are_nan_and_their_rows_counted(tmp_path):
    mask_x = np.zeros(N, bool)
    mask_x[[2, 9]] = True
    mask_z = np.zeros(N, bool)
    mask_z[[9, 10]] = True
    counts = np.array([[100, 128, 140]] * N) + np.arange(N)[:, None]
    cols = {'t_ns': pa.array(NS),
            'x_counts': pa.array(counts[:, 0].astype(float), mask=mask_x),
            'y_counts': pa.array(counts[:, 1], pa.int16()),
            'z_counts': pa.array(counts[:, 2], pa.int64(), mask=mask_z)}
    path = _write(tmp_path / 'nulls.parquet', cols)
    rec = load_parquet(path)
    want = counts.astype(float)
    want[mask_x, 0] = np.nan
    want[mask_z, 2] = np.nan
    np.testing.assert_array_equal(rec.raw, want)
    assert rec.raw.dtype == np.float64
    assert rec.meta['non_finite_raw'] == 3 and rec.meta['input_units'] == 'counts'
    # no nulls, bytes: the 8-bit counts the ZSTAR gives
    cols = {'t_ns': pa.array(NS), 'x_counts': pa.array(counts[:, 0], pa.uint8()),
            'y_counts': pa.array(counts[:, 1], pa.int64()),
            'z_counts': pa.array(counts[:, 2], pa.float32())}
    rec = load_parquet(_write(tmp_path / 'bytes.parquet', cols))
    np.testing.assert_array_equal(rec.raw, counts)
    assert rec.raw.dtype == np.uint8


def test_int64_values_beyond_float_precision(tmp_path):
    """Without a null a group is copied as numpy converts it; with one Arrow's cast checks."""
    big = 2 ** 53 + 1
    x = np.full(N, big, np.int64)
    cols = {'t_ns': pa.array(NS), 'x_counts': pa.array(x), 'y_counts': pa.array(x),
            'z_counts': pa.array(x)}
    rec = load_parquet(_write(tmp_path / 'big.parquet', cols))
    np.testing.assert_array_equal(rec.raw, np.full((N, 3), float(2 ** 53)))
    mask = np.zeros(N, bool)
    mask[6] = True
    cols['y_counts'] = pa.array(x, mask=mask)
    path = _write(tmp_path / 'bignull.parquet', cols)
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value).startswith(
        f'{path}: cannot read: Integer value {big} not in range')


def test_labels_are_read_as_strings(tmp_path):
    labels = ['stand'] * 4 + ['walk'] * 5 + [None] + ['lie:left'] * 2
    for kind, col in (('string', pa.array(labels)),
                      ('dictionary', pa.array(labels).dictionary_encode()),
                      ('large', pa.array(labels, pa.large_string()))):
        path = _file(tmp_path, extra={'label': col}, name=f'{kind}.parquet')
        rec = load_parquet(path)
        assert rec.labels.dtype == object and rec.labels.shape == (N,)
        assert rec.labels.tolist() == labels
        assert rec.meta['columns'] == {'time': 'time', 'axes': AXES, 'time_unit': 'ns'}
    rec = load_parquet(_file(tmp_path, extra={'Label': ['walk'] * N}, name='case.parquet'))
    assert rec.labels is None    # the name is 'label', as in a CSV


@pytest.mark.parametrize('name, col, want', [
    ('temperature', pa.array(np.arange(N) * 0.5 + 20.0), np.arange(N) * 0.5 + 20.0),
    ('temp', pa.array(np.arange(N, dtype=np.int16) + 20), np.arange(N) + 20.0),
    ('temp_c', pa.array(np.arange(N) + 20.0, pa.float32(),
                        mask=np.arange(N) % 5 == 4), np.where(np.arange(N) % 5 == 4,
                                                              np.nan, np.arange(N) + 20.0)),
    ('temperature', pa.array(np.arange(N) + 20, pa.int64(), mask=np.arange(N) == 0),
     np.where(np.arange(N) == 0, np.nan, np.arange(N) + 20.0))])
def test_a_temperature_column_is_read_in_degc(tmp_path, name, col, want):
    path = _file(tmp_path, extra={name: col, 'label': ['walk'] * N})
    rec = load_parquet(path)
    assert rec.temperature.dtype == np.float64
    np.testing.assert_array_equal(rec.temperature, want)
    assert rec.meta['columns'] == {'time': 'time', 'axes': AXES, 'temperature': name,
                                   'time_unit': 'ns'}
    assert rec.labels.dtype == object and rec.labels.tolist() == ['walk'] * N  # no None


def test_two_temperature_columns_are_not_guessed_between(tmp_path):
    path = _file(tmp_path, extra={'temp': np.full(N, 20.0), 'temperature': np.full(N, 21.0)})
    rec = load_parquet(path)
    assert rec.temperature is None and 'temperature' not in rec.meta['columns']


def test_units_from_the_names_from_the_caller_or_an_error(tmp_path):
    rec = load_parquet(_file(tmp_path))
    assert rec.meta['input_units'] == 'g'
    rec = load_parquet(_file(tmp_path), units='counts')      # the caller's word wins
    assert rec.meta['input_units'] == 'counts'
    path = _write(tmp_path / 'plain.parquet', dict({'time': pa.array(NS)},
                                                   **_axes(names=['ax', 'ay', 'az'])))
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == f'{path}: the unit of ax, ay, az is not in the header: ' \
                             f'{UNITS_HINT}'
    rec = load_parquet(path, units='g')
    np.testing.assert_array_equal(rec.raw, XYZ)
    assert rec.meta['columns']['axes'] == ['ax', 'ay', 'az']
    with pytest.raises(RecordingError) as err:
        load_parquet(path, units='furlongs')
    assert str(err.value) == "units must be one of counts, g, m/s^2, got 'furlongs'"


def test_columns_selects_the_four_named(tmp_path):
    cols = dict({'time': pa.array(NS), 'stamp_ns': pa.array(NS + 5)}, **_axes(),
                **_axes(XYZ * 2, ['ref_x', 'ref_y', 'ref_z']))
    path = _write(tmp_path / 'two.parquet', cols)
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == (f'{path}: ambiguous columns (time: time, stamp_ns; axes: '
                              'ax_g+ay_g+az_g); give --columns T,X,Y,Z')
    rec = load_parquet(path, columns='stamp_ns, ref_x,ref_y,ref_z', units='g')
    np.testing.assert_array_equal(rec.t_ns, NS + 5)
    np.testing.assert_array_equal(rec.raw, XYZ * 2)
    assert rec.meta['columns'] == {'time': 'stamp_ns', 'axes': ['ref_x', 'ref_y', 'ref_z'],
                                   'time_unit': 'ns'}
    rec = load_parquet(path, columns='time,ax_g,ay_g,az_g')
    np.testing.assert_array_equal(rec.raw, XYZ)
    assert rec.meta['input_units'] == 'g'
    with pytest.raises(RecordingError) as err:
        load_parquet(path, columns='time,ax_g,ay_g,nope')
    assert str(err.value) == (f"{path}: no column 'nope'; the header has time, stamp_ns, "
                              'ax_g, ay_g, az_g, ref_x, ref_y, ref_z')
    with pytest.raises(RecordingError) as err:
        load_parquet(path, columns='time,ax_g')
    assert str(err.value) == "--columns needs four names T,X,Y,Z, got 'time,ax_g'"


def test_missing_columns_name_the_file(tmp_path):
    path = _write(tmp_path / 'notime.parquet', _axes())
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == (
        f'{path}: missing columns: no time column found in ax_g, ay_g, az_g; give --columns '
        'T,X,Y,Z (names, or field positions 1,2,3,4 and --units for a file without a header)')
    path = _write(tmp_path / 'noaxes.parquet', {'time': pa.array(NS), 'ax_g': XYZ[:, 0]})
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value).startswith(f'{path}: missing columns: no three acceleration '
                                     'columns found in time, ax_g;')


def test_columns_of_the_wrong_type_are_refused(tmp_path):
    path = _file(tmp_path, time=pa.array([str(v) for v in NS]))
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == f"{path}: 'time' is string, not numbers or timestamps"
    path = _file(tmp_path, time=pa.array([True] * N), name='b.parquet')
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == f"{path}: 'time' is bool, not numbers or timestamps"
    cols = dict({'time': pa.array(NS)}, **_axes())
    cols['ay_g'] = pa.array([str(v) for v in XYZ[:, 1]])
    path = _write(tmp_path / 's.parquet', cols)
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == f"{path}: 'ay_g' is string, not numbers"


def test_no_rows_one_row_and_not_parquet(tmp_path):
    path = _write(tmp_path / 'empty.parquet', {'time': pa.array([], pa.int64()),
                                               'ax_g': pa.array([], pa.float64()),
                                               'ay_g': pa.array([], pa.float64()),
                                               'az_g': pa.array([], pa.float64())})
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value) == f'{path}: no samples'
    path = _write(tmp_path / 'one.parquet', {'time': pa.array(NS[:1]), 'ax_g': XYZ[:1, 0],
                                             'ay_g': XYZ[:1, 1], 'az_g': XYZ[:1, 2]})
    rec = load_parquet(path)
    np.testing.assert_array_equal(rec.t_ns, NS[:1])
    np.testing.assert_array_equal(rec.raw, XYZ[:1])
    assert rec.rate_hz == 20.0
    path = tmp_path / 'text.parquet'
    path.write_text('time,ax_g,ay_g,az_g\n')
    with pytest.raises(RecordingError) as err:
        load_parquet(path)
    assert str(err.value).startswith(f'{path}: not a Parquet file: ')


def test_a_path_given_as_str_is_reported_as_given(tmp_path):
    path = _file(tmp_path)
    rec = load_parquet(str(path))
    assert rec.meta['source'] == str(path)
    np.testing.assert_array_equal(rec.t_ns, NS)


#: the time types load_parquet copies into an array of its own (_direct_time)
OWNED = {'timestamp[ns]', 'int64 t_ns', 'int64 time', 'int64 t_ms', 'float64 time',
         'float64 t_ms'}


@pytest.mark.parametrize('kind', list(TIMES))
def test_the_times_array_of_its_own_is_given_to_the_nanoseconds(tmp_path, monkeypatch, kind):
    """times_owned: only the array load_parquet made (the direct types) may become the
    nanoseconds in place; Arrow's own arrays (any other type) are never written."""
    from accel_selfcal.recordings import common
    name, col, want, _, rate = TIMES[kind]
    seen, real = [], common._checked_times

    def spy(path, t, scale, tname, explicit=False, clock=None, owned=False):
        seen.append((t, owned))
        return real(path, t, scale, tname, explicit, clock, owned)
    monkeypatch.setattr(common, '_checked_times', spy)
    rec = load_parquet(_file(tmp_path, name, col))
    [(t, owned)] = seen
    assert owned is (kind in OWNED)
    np.testing.assert_array_equal(rec.t_ns, want)
    assert rec.rate_hz == rate
    if t.dtype.kind == 'f':   # float64 times become their ns in the array itself
        assert np.shares_memory(rec.t_ns, t) is (kind in OWNED)
