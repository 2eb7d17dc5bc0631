"""recordings/csvfile.py by value on constructed files: which path reads what (pyarrow's
strict read or the numpy reference path), the arrays reserved for a plain file's rows, the
progress bar's bytes, the date-time columns pyarrow may parse, and the numpy path's reads.

Every case is a small file in tmp_path read in-process; where the two paths give the same
answer the test also pins which one took the file (a spy on ``_numpy_body``), as that is
what the strict options decide. These are the fast tests bench/mutate.py runs first for
accel_selfcal/recordings/csvfile.py (test_recordings_exact.py follows them).
"""
import datetime
import gzip
import lzma

import numpy as np
import pytest

from accel_selfcal.recordings import RecordingError, load_csv, csvfile
from accel_selfcal.recordings.datetimes import _datetimes_ns
from bars import StepBar

pa = pytest.importorskip('pyarrow')

G = (0.01, -0.02, 1.0)
HEADER = 't_s,ax_g,ay_g,az_g'


def _rows(n=20, extra=lambda k: ''):
    return [f'{k / 100:.2f},0.01,-0.02,1.0{extra(k)}' for k in range(n)]


#: An ActiLife CSV's header (its preamble and column names), as ActiLife v6 writes it.
ACTILIFE_HEADER = [
    '------------ Data File Created By ActiGraph GT3X+ ActiLife v6.13.5 Firmware '
    'v1.7.2 date format M/d/yyyy at 100 Hz  Filter Normal -----------',
    'Serial Number: TAS1H45190074', 'Start Time 09:06:00', 'Start Date 8/18/2023',
    'Epoch Period (hh:mm:ss) 00:00:00', 'Download Time 15:16:26', 'Download Date 8/30/2023',
    'Current Memory Address: 0', 'Current Battery Voltage: 3.75     Mode = 12',
    '--------------------------------------------------',
    'Accelerometer X,Accelerometer Y,Accelerometer Z']


def _file(tmp_path, lines, name='r.csv', enc='utf-8'):
    path = tmp_path / name
    path.write_bytes(('\n'.join(lines) + '\n').encode(enc))
    return path


def _spy(monkeypatch):
    calls = []
    real = csvfile._numpy_body

    def spy(*args):
        calls.append(1)
        return real(*args)
    monkeypatch.setattr(csvfile, '_numpy_body', spy)
    return calls


def _no_arrow(monkeypatch):
    monkeypatch.setattr(csvfile, '_arrow_body', lambda *a, **k: None)


# -- which path reads the file --------------------------------------------------------------------
def test_latin1_labels_are_read_by_pyarrow_in_latin1(tmp_path, monkeypatch):
    calls = _spy(monkeypatch)
    rows = _rows(12, lambda k: ',' + ('café' if k % 2 else 'thé'))
    path = _file(tmp_path, [HEADER + ',label'] + rows,
                 enc='latin-1')
    rec = load_csv(path)
    assert calls == []
    assert rec.labels.tolist() == ['thé', 'café'] * 6
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))


def test_a_doubled_quote_inside_a_label_is_one_quote(tmp_path, monkeypatch):
    calls = _spy(monkeypatch)
    path = _file(tmp_path, [HEADER + ',label'] + _rows(12, lambda k: ',"say ""hi"""'))
    rec = load_csv(path)
    assert calls == []
    assert rec.labels.tolist() == ['say "hi"'] * 12


def test_quoted_numbers_are_read_by_pyarrow(tmp_path, monkeypatch):
    calls = _spy(monkeypatch)
    lines = [HEADER] + [','.join(f'"{c}"' for c in r.split(',')) for r in _rows(12)]
    rec = load_csv(_file(tmp_path, lines))
    assert calls == []
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))


def test_a_newline_in_a_quoted_label_at_a_block_boundary_gives_way(tmp_path, monkeypatch):
    """pyarrow is told values hold no newline: where one lies across a block boundary its
    read gives way, and the numpy path reads the label whole, as pyarrow does elsewhere."""
    monkeypatch.setattr(csvfile, '_BLOCK_BYTES', 128)
    calls = _spy(monkeypatch)
    taken = []
    for j in range(12):
        rows = _rows(40, lambda k: ',a')
        rows[j] = rows[j][:-1] + '"x\ny"'
        calls.clear()
        rec = load_csv(_file(tmp_path, [HEADER + ',label'] + rows, name=f'{j}.csv'))
        assert rec.labels.tolist() == ['a'] * j + ['x\ny'] + ['a'] * (39 - j)
        taken.append(len(calls))
    assert 0 < sum(taken) < 12, taken


@pytest.mark.parametrize('quoted', [False, True])
def test_an_extra_column_of_mixed_kinds_is_not_read(tmp_path, monkeypatch, quoted):
    """Only the columns read are converted: a note column of numbers, then text in a later
    block, leaves the strict read alone, chunk by chunk and streamed (a quote: the stream
    infers a column's type from its first block)."""
    monkeypatch.setattr(csvfile, '_BLOCK_BYTES', 256)
    calls = _spy(monkeypatch)
    rows = _rows(60, lambda k: f',{k}' if k < 40 else (',"text"' if quoted else ',text'))
    rec = load_csv(_file(tmp_path, [HEADER + ',note'] + rows))
    assert calls == []
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(60))


def test_only_an_empty_cell_is_a_null(tmp_path, monkeypatch):
    """'nan' in an axis is a number (NaN, counted downstream) read by pyarrow; an empty
    temperature cell is a missing temperature, NaN, read by pyarrow too."""
    calls = _spy(monkeypatch)
    rows = _rows(12, lambda k: ',' + ('' if k == 3 else f'{20 + k}'))
    rows[5] = '0.05,nan,-0.02,1.0,25'
    rec = load_csv(_file(tmp_path, [HEADER + ',temperature'] + rows))
    assert calls == []
    want = 20.0 + np.arange(12)
    want[3] = np.nan
    np.testing.assert_array_equal(rec.temperature, want)
    assert rec.temperature.dtype == np.float64


def test_an_empty_label_is_empty_text_by_pyarrow(tmp_path, monkeypatch):
    calls = _spy(monkeypatch)
    rows = _rows(12, lambda k: ',' + ('' if k == 2 else 'walk'))
    rec = load_csv(_file(tmp_path, [HEADER + ',label'] + rows))
    assert calls == []
    assert rec.labels.tolist() == ['walk', 'walk', ''] + ['walk'] * 9


def test_a_quoted_empty_cell_is_a_missing_value_as_an_empty_one(tmp_path, monkeypatch):
    """A quoted "" is never a null for pyarrow: its read gives way, and the numpy path
    reads it as the empty cell it is (NaN: missing), in the temperature and in an axis.
    (It was refused with loadtxt's "could not convert string '' to float64 at row 3".)"""
    calls = _spy(monkeypatch)
    rows = _rows(12, lambda k: ',' + ('""' if k == 5 else f'{20 + k}'))
    rec = load_csv(_file(tmp_path, [HEADER + ',temperature'] + rows))
    assert calls == [1]
    want = 20.0 + np.arange(12)
    want[5] = np.nan
    np.testing.assert_array_equal(rec.temperature, want)
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))
    rows[3] = '0.03,"",-0.02,1.0,23'
    calls.clear()
    rec = load_csv(_file(tmp_path, [HEADER + ',temperature'] + rows, name='a.csv'))
    assert calls == [1]
    raw = np.tile(G, (12, 1))
    raw[3, 0] = np.nan
    np.testing.assert_array_equal(rec.raw, raw)
    np.testing.assert_array_equal(rec.temperature, want)
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))


def test_a_plain_file_is_read_by_arrow_from_the_disk_not_through_python(tmp_path, monkeypatch):
    def refuse(*args):
        raise AssertionError('a plain file read through _Counted')
    monkeypatch.setattr(csvfile, '_Counted', refuse)
    calls = _spy(monkeypatch)
    rec = load_csv(_file(tmp_path, [HEADER] + _rows(30)))
    assert calls == [] and len(rec) == 30


# -- the arrays reserved for a plain file ---------------------------------------------------------
def _reserved(monkeypatch):
    made = []

    class Spy(csvfile._Growing):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append((self._a.shape, self._a.dtype))
    monkeypatch.setattr(csvfile, '_Growing', Spy)
    return made


@pytest.mark.parametrize('n,rows', [(15, 1 << 16), (16, int(16 / 0.75)), (40, int(40 / 0.75))])
def test_rows_reserved_from_the_body_sample(tmp_path, monkeypatch, n, rows):
    made = _reserved(monkeypatch)
    rec = load_csv(_file(tmp_path, [HEADER] + _rows(n)))
    assert len(rec) == n
    # data (3 axes), the numeric time, no temperature (one row: nothing to reserve)
    assert made == [((rows, 3), np.float64), ((rows,), np.float64), ((1,), np.float64)]


def test_labels_are_taken_into_one_reserved_array_plain_and_compressed(tmp_path, monkeypatch):
    """A labelled body's labels go batch by batch into one object array reserved like the
    others (no list of parts joined at the end); a compressed file's grows as it reads,
    its new rows written before they are read."""
    import gzip
    made = _reserved(monkeypatch)
    monkeypatch.setattr(csvfile, '_BLOCK_BYTES', 64)   # many batches
    lines = [HEADER + ',label'] + _rows(40, lambda k: f',{"walk" if k % 3 else "rest"}')
    want = ['rest' if k % 3 == 0 else 'walk' for k in range(40)]
    rec = load_csv(_file(tmp_path, lines))
    assert made[2] == ((int(40 / 0.75),), np.dtype(object))
    assert rec.labels.dtype == object and rec.labels.tolist() == want
    made.clear()
    monkeypatch.setattr(csvfile, '_BLOCK_BYTES', 1 << 16)   # (a few dozen batches here)
    path = tmp_path / 'r.csv.gz'
    path.write_bytes(gzip.compress(('\n'.join([HEADER + ',label'] + _rows(
        70_000, lambda k: f',{"walk" if k % 3 else "rest"}')) + '\n').encode()))
    rec = load_csv(path)   # (past the 65 536 rows reserved unknowing: grown)
    assert made[2] == ((1 << 16,), np.dtype(object))
    assert len(rec) == 70_000 and rec.labels.dtype == object
    assert rec.labels.tolist() == ['rest' if k % 3 == 0 else 'walk' for k in range(70_000)]


def test_rows_reserved_past_a_long_sample_scale_with_the_file(tmp_path, monkeypatch):
    monkeypatch.setattr(csvfile, '_SAMPLE_BYTES', 400)
    made = _reserved(monkeypatch)
    lines = [HEADER + ',note'] + _rows(100, lambda k: ',' + 'n' * (k // 10))   # rows lengthen
    path = _file(tmp_path, lines)
    start = len(HEADER) + 6
    sample = path.read_bytes()[start:start + 400]
    cap = int((path.stat().st_size - start) / (0.75 * len(sample) / sample.count(b'\n')))
    assert len(load_csv(path)) == 100
    assert made[0] == ((cap, 3), np.float64) and made[1] == ((cap,), np.float64)


def test_rows_reserved_for_dates_temperature_and_a_preamble_clock(tmp_path, monkeypatch):
    made = _reserved(monkeypatch)
    base = datetime.datetime(2024, 1, 1, 10)
    cells = [(base + datetime.timedelta(milliseconds=10 * k)).isoformat(' ', 'milliseconds')
             for k in range(40)]
    rows = [f'{c},0.01,-0.02,1.0,{20 + k}' for k, c in enumerate(cells)]
    rec = load_csv(_file(tmp_path, ['time,ax_g,ay_g,az_g,temp'] + rows))
    assert rec.temperature.tolist() == [20.0 + k for k in range(40)]
    assert made == [((53, 3), np.float64), ((53,), np.int64), ((53,), np.float64)]
    made.clear()
    path = tmp_path / 'act.csv'
    lines = ACTILIFE_HEADER + ['0.010,-0.020,1.000'] * 40
    path.write_text('\r\n'.join(lines) + '\r\n')
    assert len(load_csv(path)) == 40
    assert made == [((53, 3), np.float64), ((1,), np.int64), ((1,), np.float64)]


def test_a_compressed_file_reserves_the_default_rows(tmp_path, monkeypatch):
    made = _reserved(monkeypatch)
    path = tmp_path / 'r.csv.gz'
    path.write_bytes(gzip.compress(('\n'.join([HEADER] + _rows(40)) + '\n').encode()))
    assert len(load_csv(path)) == 40
    assert made[0] == ((1 << 16, 3), np.float64)


def test_growing_array_grows_by_a_quarter_and_only_when_full():
    g = csvfile._Growing((2,), capacity=8)
    g.reserve(8)[...] = 1.0
    assert g._a.shape == (8, 2)
    g.append(np.full((1, 2), 2.0))
    assert g._a.shape == (10, 2)
    g.append(np.full((9, 2), 3.0))
    assert g._a.shape == (18, 2)
    out = g.array()
    assert out.shape == (18, 2)
    np.testing.assert_array_equal(out[:, 0], [1.0] * 8 + [2.0] + [3.0] * 9)
    assert csvfile._Growing((), capacity=0)._a.shape == (1,)
    assert csvfile._Growing(())._a.shape == (1 << 16,)


# -- the progress bar -----------------------------------------------------------------------------
def test_progress_bar_names_the_file_and_counts_its_bytes(tmp_path, monkeypatch, recorded_bars):
    bars = recorded_bars
    monkeypatch.setattr(csvfile, '_BLOCK_BYTES', 256)   # batch by batch
    path = _file(tmp_path, [HEADER] + _rows(40))
    size = path.stat().st_size
    load_csv(path, progress=True)
    assert len(bars) == 1 and bars[0].args == (size, 'reading r.csv', True, 'B')
    # the file's position after each batch: the bar ends at the file's size
    assert sum(bars[0].steps) == size and len(bars[0].steps) > 1


@pytest.mark.parametrize('suffix,comp', [('.gz', gzip.compress), ('.xz', lzma.compress)])
def test_counted_reader_advances_by_the_bytes_on_disk(tmp_path, suffix, comp):
    text = ('\n'.join([HEADER] + _rows(400)) + '\n').encode()
    path = tmp_path / f'r.csv{suffix}'
    path.write_bytes(comp(text))
    bar = StepBar()
    with csvfile.open_binary(path) as handle:
        counted = csvfile._Counted(handle, bar)
        assert counted.readable() is True and counted.closed is False
        first = counted.read(7)
        assert first == text[:7]
        got = first + counted.read()
        counted.close()
        assert counted.closed is True
    assert got == text
    assert sum(bar.steps) == path.stat().st_size
    assert all(s >= 0 for s in bar.steps)


def test_counted_reader_without_a_disk_handle_counts_the_stream():
    import io
    bar = StepBar()
    counted = csvfile._Counted(io.BytesIO(b'abcdefgh'), bar)   # no disk: nothing drawn
    assert counted.read(3) == b'abc' and counted.read(5) == b'defgh'
    assert bar.steps == []

    class NoDiskTell:
        def tell(self):
            raise OSError('no position')
    stream = io.BytesIO(b'abcdefgh')
    stream.fileobj = NoDiskTell()
    bar = StepBar()
    counted = csvfile._Counted(stream, bar)   # the disk cannot tell: the stream's position
    assert counted.read(3) == b'abc' and counted.read(5) == b'defgh'
    assert bar.steps == [3, 5]

    class NoTell(io.BytesIO):
        def tell(self):
            raise OSError('no position')
    bar = StepBar()
    counted = csvfile._Counted(NoTell(b'abc'), bar)
    assert counted.read(2) == b'ab' and bar.steps == []


# -- date-time columns pyarrow may parse ----------------------------------------------------------
def _ns(cells):
    return _datetimes_ns(list(cells))[0]


CELLS = ['2024-01-01 10:00:00.500', '2024-01-01 10:00:00.510', '2024-01-01 10:00:00.520',
         '2024-01-01 10:00:00.530']


def test_arrow_datetimes_of_a_sliced_and_a_chunked_column():
    arr = pa.array(CELLS)
    np.testing.assert_array_equal(csvfile._arrow_datetimes(arr.slice(1)), _ns(CELLS[1:]))
    np.testing.assert_array_equal(csvfile._arrow_datetimes(arr.slice(1, 2)), _ns(CELLS[1:3]))
    chunked = pa.chunked_array([pa.array(CELLS[:2]), pa.array([], pa.string()),
                                pa.array(CELLS[2:])])
    out = csvfile._arrow_datetimes(chunked)
    np.testing.assert_array_equal(out, _ns(CELLS))
    assert out.dtype == np.int64
    empty = csvfile._arrow_datetimes(pa.chunked_array([pa.array([], pa.string())]))
    assert empty.dtype == np.int64 and empty.shape == (0,)


def test_arrow_datetimes_looks_only_at_its_slice():
    """A comma fraction outside the slice (before or after it) is not the slice's."""
    cells = ['2024-01-01 10:00:00,500'] + CELLS[1:3] + ['2024-01-01 10:00:00,530']
    arr = pa.array(cells)
    np.testing.assert_array_equal(csvfile._arrow_datetimes(arr.slice(1, 2)), _ns(CELLS[1:3]))
    assert csvfile._arrow_datetimes(arr) is None


def test_arrow_datetimes_refuses_cells_of_other_widths_and_forms():
    # one width by the total alone (19 + 22 + 16 = 3 * 19) is not one width
    assert csvfile._arrow_datetimes(pa.array(['2024-01-01 10:00:00', '2024-01-01 10:00:00.50',
                                              '2024-01-01 10:00'])) is None
    assert csvfile._arrow_datetimes(pa.array(['2024-01-01 10:00:00.5',
                                              '2024-01-01 10:00:00.51'])) is None
    assert csvfile._arrow_datetimes(pa.array(['2024-01-01 10:00:00:500'] * 2)) is None
    assert csvfile._arrow_datetimes(pa.array(['2024-01-01 10:00:00Z'] * 2)) is None
    assert csvfile._arrow_datetimes(pa.array([' 2024-01-01 10:00:00'] * 2)) is None
    assert csvfile._arrow_datetimes(pa.array(['# note', '2024-01-01 10:00:00'])) is None
    whole = ['2024-01-01 10:00:00', '2024-01-01 10:00:01']
    np.testing.assert_array_equal(csvfile._arrow_datetimes(pa.array(whole)), _ns(whole))


def test_a_comment_line_first_in_a_dated_body_is_read_by_the_numpy_path(tmp_path,
                                                                        monkeypatch):
    calls = _spy(monkeypatch)
    rows = ['# note,0,0,0'] + [f'{c},0.01,-0.02,1.0' for c in CELLS]
    rec = load_csv(_file(tmp_path, ['time,ax_g,ay_g,az_g'] + rows))
    assert calls == [1]
    np.testing.assert_array_equal(rec.t_ns, _ns(CELLS))


# -- the exact integer column ---------------------------------------------------------------------
def test_arrow_int_column_gives_way_to_pyarrow_errors_only(tmp_path, monkeypatch):
    path = _file(tmp_path, ['t_ns,ax_g,ay_g,az_g', '1,0,0,1', '2,0,0,1'])
    np.testing.assert_array_equal(csvfile._arrow_int_column(path, 0, ',', 0),
                                  [1, 2])
    import pyarrow.csv as pacsv

    def raise_(exc):
        def read_csv(*args, **kwargs):
            raise exc
        return read_csv
    monkeypatch.setattr(pacsv, 'read_csv', raise_(pa.ArrowNotImplementedError('no')))
    assert csvfile._arrow_int_column(path, 0, ',', 0) is None
    monkeypatch.setattr(pacsv, 'read_csv', raise_(RuntimeError('a bug')))
    with pytest.raises(RuntimeError, match='a bug'):
        csvfile._arrow_int_column(path, 0, ',', 0)


# -- the numpy path -------------------------------------------------------------------------------
def test_numpy_path_reads_quoted_fields_and_inline_comments(tmp_path, monkeypatch):
    _no_arrow(monkeypatch)
    lines = [HEADER] + [','.join(f'"{c}"' for c in r.split(',')) for r in _rows(12)]
    rec = load_csv(_file(tmp_path, lines))
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))
    rows = _rows(12)
    rows[4] += ' # bump'
    rec = load_csv(_file(tmp_path, [HEADER] + rows, name='c.csv'))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))
    assert rec.labels is None and rec.temperature is None


def _numpy_body(path, header, delim=',', decimal_comma=False, dated=False, time_col=0,
                label_col=None, temp_col=None, line_no=0):
    names = header.split(delim)
    idx = [time_col] + [i for i in range(len(names)) if names[i].startswith('a')][:3]
    num_idx = idx[1:] if dated else idx
    return csvfile._numpy_body(path, 'utf-8-sig', line_no, delim, decimal_comma, names,
                               names[time_col], idx, num_idx, dated, label_col, temp_col)


def test_numpy_body_reads_a_clean_file_once(tmp_path):
    path = _file(tmp_path, [HEADER] + _rows(12))
    data, cells, labels, temperature, mended = _numpy_body(path, HEADER)
    assert mended is False and cells is None and labels is None and temperature is None
    np.testing.assert_array_equal(data[:, 0], np.arange(12) / 100)
    semi = _file(tmp_path, [HEADER.replace(',', ';')] +
                 [r.replace(',', ';').replace('.', ',') for r in _rows(12)], name='s.csv')
    data, _, _, _, mended = _numpy_body(semi, HEADER.replace(',', ';'), ';', True)
    assert mended is False
    np.testing.assert_array_equal(data[:, 1:], np.tile(G, (12, 1)))
    header = 'time,ax_g,ay_g,az_g,label'
    dated = _file(tmp_path, [header] + [f'{c},0.01,-0.02,1.0,x' for c in CELLS], name='d.csv')
    data, cells, labels, _, mended = _numpy_body(dated, header, dated=True, label_col=4)
    assert mended is False and labels.tolist() == ['x'] * 4
    assert cells.tolist() == [c.encode() for c in CELLS]
    np.testing.assert_array_equal(data, np.tile(G, (4, 1)))


def test_numpy_body_with_empty_cells_is_mended(tmp_path):
    rows = _rows(12)
    rows[3] = '0.03,,-0.02,1.0'
    path = _file(tmp_path, [HEADER] + rows)
    data, _, _, _, mended = _numpy_body(path, HEADER)
    assert mended is True and np.isnan(data[3, 1]) and data.shape == (12, 4)


def test_numpy_body_temperature_with_a_decimal_comma_and_latin1(tmp_path):
    header = 't_s;ax_g;ay_g;az_g;temperature'
    rows = [f'{k / 100:.2f};0,01;-0,02;1,0;{20 + k / 2}'.replace('.', ',') for k in range(12)]
    path = _file(tmp_path, [header] + rows)
    _, _, _, temperature, _ = _numpy_body(path, header, ';', True, temp_col=4)
    np.testing.assert_array_equal(temperature, 20 + np.arange(12) / 2)
    header = 't_s,ax_g,ay_g,az_g,temperature,label'
    rows = _rows(12, lambda k: f',{20 + k},thé')
    path = _file(tmp_path, [header] + rows, name='l.csv', enc='latin-1')
    out = csvfile._numpy_body(path, 'latin-1', 0, ',', False, header.split(','), 't_s',
                              [0, 1, 2, 3], [0, 1, 2, 3], False, 5, 4)
    np.testing.assert_array_equal(out[3], 20.0 + np.arange(12))
    assert out[2].tolist() == ['thé'] * 12


def test_a_temperature_column_with_text_is_left_out(tmp_path, monkeypatch):
    rows = _rows(12, lambda k: ',' + ('X' if k == 5 else f'{20 + k}'))
    rec = load_csv(_file(tmp_path, [HEADER + ',temperature'] + rows))
    assert rec.temperature is None
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))


def test_numbers_numpy_reads_and_python_does_not_name_the_line(tmp_path):
    """A cell Python's float reads and loadtxt does not (1_000): loadtxt's own reason."""
    rows = _rows(12)
    rows[6] = '0.06,1_000,-0.02,1.0'
    rows[2] = '0.02,,-0.02,1.0'
    path = _file(tmp_path, [HEADER] + rows)
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    msg = str(err.value)
    assert msg.startswith(f'{path}: ') and "'1_000'" in msg and '\n' not in msg
    try:
        np.loadtxt(csvfile._mended(open(path), 0, ',', False, True, True), delimiter=',',
                   skiprows=1, usecols=[0, 1, 2, 3], ndmin=2, quotechar='"', comments='#')
    except ValueError as exc:
        assert msg == f'{path}: {str(exc).splitlines()[0]}'


def test_an_actilife_bad_axis_cell_is_not_a_number(tmp_path):
    path = tmp_path / 'act.csv'
    lines = ACTILIFE_HEADER + ['0.010,-0.020,1.000'] * 40
    lines[20] = 'oops,-0.020,1.000'
    path.write_text('\r\n'.join(lines) + '\r\n')
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    assert str(err.value) == (f"{path}: line 21, column 'Accelerometer X': 'oops' is not "
                              'a number')


def test_read_cells_bytes_where_ascii_text_where_not(tmp_path):
    header = 'ax_g,ay_g,az_g,time,label'
    rows = [f'0.01,-0.02,1.0,{c},thé' for c in CELLS]
    path = _file(tmp_path, [header] + rows, enc='latin-1')
    cells = csvfile._read_cells(path, 'latin-1', 0, ',', 3, False, False)
    assert cells.dtype.kind == 'S' and cells.tolist() == [c.encode() for c in CELLS]
    rows[2] = '0.01,-0.02,1.0,2024-01-01 10:00:0€,x'   # not Latin-1: text, not bytes
    path = _file(tmp_path, [header] + rows, name='u.csv')
    for mended in (False, True):
        cells = csvfile._read_cells(path, 'utf-8-sig', 0, ',', 3, False, mended)
        assert cells.dtype.kind == 'U'
        assert cells.tolist() == CELLS[:2] + ['2024-01-01 10:00:0€'] + CELLS[3:]
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    assert str(err.value).startswith(f"{path}: line 4, column 'time': '2024-01-01 10:00:0€'")


def test_read_cells_with_a_decimal_comma_reads_a_point(tmp_path):
    header = 'time;ax_g;ay_g;az_g'
    rows = [f'{c.replace(".", ",")};0,01;-0,02;1,0' for c in CELLS]
    path = _file(tmp_path, [header] + rows)
    cells = csvfile._read_cells(path, 'utf-8-sig', 0, ';', 0, True, False)
    assert cells.tolist() == [c.encode() for c in CELLS]
    out = _numpy_body(path, header, ';', True, dated=True)
    assert out[1].tolist() == [c.encode() for c in CELLS]


def test_dated_skips_rows_too_short_for_the_time_column(tmp_path):
    path = _file(tmp_path, ['ax_g,ay_g,az_g,time', '0.01,-0.02,1.0', '0.01,-0.02,1.0,',
                            f'0.01,-0.02,1.0,{CELLS[0]}'])
    assert csvfile._dated(path, 0, ',', 3, 'utf-8-sig') is True
    path = _file(tmp_path, ['ax_g,ay_g,az_g,time', '0.01,-0.02,1.0', '0.01,-0.02,1.0,0,5'],
                 name='n.csv')
    assert csvfile._dated(path, 0, ',', 3, 'utf-8-sig') is False


def test_headerless_lead_rows_are_judged_within_twice_the_window(tmp_path):
    """The search reads 2 * _LEAD_ROWS rows past a candidate: 30 rows of a numeric preamble
    (each step ten times the next) are dropped only while those rows leave two steps to
    judge the lead by, so the data are taken to start at the 18th of them (line 19)."""
    lines = (['Serial: 1'] + [f'{10.0 ** (30 - k):.0e},0.01,-0.02,1.0' for k in range(30)]
             + [f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(20)])
    path = _file(tmp_path, lines)
    line_no, delim, names, t_name, axes, unit = csvfile._find_data(path, 'utf-8-sig',
                                                                   (0, 1, 2, 3))
    assert (line_no, delim, names.first_line, t_name, axes, unit) == (
        17, ',', 19, 'field 1', ('field 2', 'field 3', 'field 4'), None)
    assert list(names) == ['field 1', 'field 2', 'field 3', 'field 4']


def test_headerless_search_reads_its_lines_and_twice_the_window_past_them(tmp_path):
    """The top read is _DATA_SEARCH_LINES + 2 * _LEAD_ROWS lines (1024): a numeric preamble
    with 46 blank lines after each row has 22 rows in them (the 23rd is line 1036), so the
    lead search ends among those 22, at the 16th (line 707)."""
    lines = ['Serial: 1']
    for k in range(30):
        lines += [f'{10.0 ** (30 - k):.0e},0.01,-0.02,1.0'] + [''] * 46
    found = csvfile._find_data(_file(tmp_path, lines), 'utf-8-sig', (0, 1, 2, 3))
    assert (found[0], found[2].first_line) == (705, 707)


def test_an_empty_date_time_among_mended_rows_is_named_empty(tmp_path):
    rows = [f'{c},0.01,-0.02,1.0' for c in CELLS]
    rows[1] = '2024-01-01 10:00:00.510,,-0.02,1.0'   # an empty axis cell: rows mended
    rows[2] = ',0.01,-0.02,1.0'
    path = _file(tmp_path, ['time,ax_g,ay_g,az_g'] + rows)
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    assert str(err.value).startswith(f"{path}: line 4, column 'time': ''"), str(err.value)


def test_a_date_time_beyond_latin1_with_a_decimal_comma_is_named_with_a_point(tmp_path):
    rows = [f'{c.replace(".", ",")};0,01;-0,02;1,0' for c in CELLS]
    rows[2] = '2024-01-01 10:00:00,52€;0,01;-0,02;1,0'
    path = _file(tmp_path, ['time;ax_g;ay_g;az_g'] + rows)
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    assert str(err.value).startswith(f"{path}: line 4, column 'time': "
                                     "'2024-01-01 10:00:00.52€'"), str(err.value)


def test_headerless_semicolons_with_a_decimal_comma_beat_more_comma_fields(tmp_path):
    rows = [f'{k},5;0,01;-0,02;1,0' for k in range(12)]
    rec = load_csv(_file(tmp_path, ['Serial: 1'] + rows), columns='1,2,3,4', units='g',
                   time_unit='s')
    np.testing.assert_array_equal(rec.t_ns, 1_000_000_000 * np.arange(12) + 500_000_000)
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))


def test_a_labelled_header_without_rows_says_no_samples(tmp_path):
    path = _file(tmp_path, [HEADER + ',label'])
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    assert str(err.value) == f'{path}: no samples after the header'


def test_a_reservation_the_system_refuses_is_grown_as_needed(tmp_path):
    g = csvfile._Growing((3,), capacity=1 << 40)   # 26 TB: MemoryError
    assert g._a.shape == (1 << 16, 3)
    for dtype in (np.int64, object):   # (the type asked for, in the fallback too)
        assert csvfile._Growing((), dtype, capacity=1 << 44)._a.dtype == dtype
    g.append(np.ones((2, 3)))
    np.testing.assert_array_equal(g.array(), np.ones((2, 3)))
    assert csvfile._size(tmp_path / 'gone.csv') == 0


# -- what each form of the times gives the Recording --------------------------------------------
def _dated_lines(step_s, n=40, extra=lambda k: ''):
    base = datetime.datetime(2024, 1, 1, 10)
    return ['time,ax_g,ay_g,az_g' + extra(None)] + [
        f'{(base + datetime.timedelta(seconds=step_s * k)).isoformat(" ", "milliseconds")},'
        f'0.01,-0.02,1.0{extra(k)}' for k in range(n)]


def _labelled(k):
    return ',label,temperature' if k is None else f',{"ab"[k % 2]},{20 + k / 10}'


def test_date_times_and_a_preamble_clock_keep_labels_temperature_and_provenance(tmp_path):
    dated = _file(tmp_path, _dated_lines(0.01, extra=_labelled), 'dated.csv')
    act = tmp_path / 'act.csv'
    act.write_text('\r\n'.join(
        ACTILIFE_HEADER[:-1] + ['Accelerometer X,Accelerometer Y,Accelerometer Z,label,'
                                'temperature']
        + [f'0.010,-0.020,1.000{_labelled(k)}' for k in range(40)]) + '\r\n')
    for path, form in ((dated, 'date-time'), (act, 'actigraph preamble')):
        rec = load_csv(path)
        assert rec.rate_hz == 100.0 and rec.meta['columns']['time_format'] == form
        assert (rec.meta['source'], rec.meta['reader'], rec.meta['input_units']) == (
            str(path), 'csv', 'g')
        assert rec.labels.tolist() == ['a', 'b'] * 20
        np.testing.assert_array_equal(rec.temperature, 20 + np.arange(40) / 10)
        np.testing.assert_array_equal(rec.raw, np.tile(G, (40, 1)))


def test_date_times_at_an_implausible_rate_give_no_time_unit_hint(tmp_path):
    path = _file(tmp_path, _dated_lines(4.0))   # 4 s apart: 0.25 Hz
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    assert str(err.value) == (
        f"{path}: the date-times in 'time' give a sample rate of 0.25 Hz, outside 0.5 Hz to "
        '100000 Hz: date-times carry their unit (--time-unit is for numeric times)')
    with pytest.raises(RecordingError, match='carry their unit; --time-unit is for numeric'):
        load_csv(path, time_unit='s')   # (and the hint's flag is refused for them)


def test_a_latin1_file_keeps_the_time_unit_and_the_progress_bar(tmp_path, recorded_bars):
    bars = recorded_bars
    rows = [f'{10 * k},0.01,-0.02,1.0,{"é" if k % 2 else "e"}' for k in range(12)]
    path = _file(tmp_path, ['t,ax_g,ay_g,az_g,label'] + rows, enc='latin-1')
    rec = load_csv(path, time_unit='ms', progress=True)   # UTF-8 first, then Latin-1
    assert rec.t_ns.tolist() == [10_000_000 * k for k in range(12)] and rec.rate_hz == 100.0
    assert rec.labels.tolist() == ['e', 'é'] * 6
    assert [bar.args[2] for bar in bars] == [True]   # (the UTF-8 try fails before its bar)


# -- the header search, the streamed body, the exact integers ------------------------------------
def test_an_ambiguous_header_is_refused_before_a_later_line_is_tried(tmp_path):
    path = _file(tmp_path, ['time,t_s,ax_g,ay_g,az_g', HEADER] + _rows(10))
    with pytest.raises(RecordingError, match='ambiguous columns'):
        load_csv(path)


def test_one_row_without_a_final_newline_is_read_by_the_chunks(tmp_path, monkeypatch):
    calls = _spy(monkeypatch)
    path = tmp_path / 'one.csv'
    path.write_bytes(b'  \n' + (HEADER + '\n0.00,0.01,-0.02,1.0').encode())
    rec = load_csv(path)
    assert calls == [] and rec.t_ns.tolist() == [0] and rec.raw.tolist() == [list(G)]


def test_a_quote_in_the_header_alone_leaves_the_body_to_the_chunks(tmp_path, monkeypatch):
    import pyarrow.csv as pacsv
    streamed = []
    real = pacsv.open_csv
    monkeypatch.setattr(pacsv, 'open_csv', lambda *a, **k: streamed.append(1) or real(*a, **k))
    quoted = '"t_s","ax_g","ay_g","az_g"'
    assert len(load_csv(_file(tmp_path, [quoted] + _rows(30)))) == 30 and streamed == []
    path = tmp_path / 'empty.csv'
    path.write_bytes(b'')
    with open(path, 'rb') as raw:   # (nothing to map: no quote)
        assert csvfile._holds_quote(raw, 0) is False


def test_a_streamed_body_counts_its_bytes_and_keeps_its_delimiter(tmp_path, monkeypatch,
                                                                  recorded_bars):
    bars = recorded_bars
    monkeypatch.setattr(csvfile, '_BLOCK_BYTES', 256)   # batch by batch
    calls = _spy(monkeypatch)
    rows = [r.replace(',', ';') + (';"walk"' if k == 50 else ';rest')
            for k, r in enumerate(_rows(80))]
    path = _file(tmp_path, [HEADER.replace(',', ';') + ';label'] + rows)
    rec = load_csv(path, progress=True)   # a quote: streamed by open_csv
    assert calls == [] and rec.labels[50] == 'walk' and rec.labels[49] == 'rest'
    steps = [n for bar in bars for n in bar.steps]
    assert sum(steps) == path.stat().st_size and len(steps) > 2 and min(steps) >= 0


@pytest.mark.parametrize('top', [2 ** 53 - 1, 2 ** 53, -(2 ** 53) - 1001])
def test_integer_times_are_read_exactly_from_2_53_either_side_of_zero(
        tmp_path, monkeypatch, top):
    # (float64 holds every integer up to 2^53: the exact read is for times past it)
    asked = []
    real = csvfile._arrow_int_column
    monkeypatch.setattr(csvfile, '_arrow_int_column',
                        lambda *a: asked.append(1) or real(*a))
    t = [top - 10_000_000 * (39 - k) for k in range(40)] if top > 0 else [
        top + 10_000_000 * k for k in range(40)]
    path = _file(tmp_path, ['t_ns,ax_g,ay_g,az_g'] + [f'{v},0.01,-0.02,1.0' for v in t])
    rec = load_csv(path)
    assert rec.t_ns.tolist() == t and rec.rate_hz == 100.0
    assert asked == ([] if top == 2 ** 53 - 1 else [1])


def test_epoch_nanoseconds_in_a_latin1_body_with_a_comment_are_exact(tmp_path):
    # the comment line sends pyarrow's integer read to numpy's, in the file's encoding
    t = [2 ** 53 + 1 + 10_000_000 * k for k in range(12)]   # odd: not a float64
    rows = [f'{v},0.01,-0.02,1.0,{"é" if k % 2 else "e"}' for k, v in enumerate(t)]
    path = _file(tmp_path, ['t_ns,ax_g,ay_g,az_g,label', '# a note'] + rows, enc='latin-1')
    rec = load_csv(path)
    assert rec.t_ns.tolist() == t and rec.labels.tolist() == ['e', 'é'] * 6


def test_damage_that_reads_as_a_bad_header_is_named_as_the_stream_s(tmp_path):
    # stored (level 0) blocks: a changed byte decompresses as text; only the CRC tells
    text = ('\n'.join([HEADER] + _rows(3000)) + '\n').encode()   # (past the head)
    raw = bytearray(gzip.compress(text, compresslevel=0))
    raw[raw.index(b't_s')] = ord('x')   # the header's time column no longer a time
    path = tmp_path / 'r.csv.gz'
    path.write_bytes(bytes(raw))
    with pytest.raises(RecordingError, match=r'r\.csv\.gz: damaged gzip data \(CRC check'):
        load_csv(path)
    path.write_bytes(gzip.compress(text.replace(b't_s', b'x_s', 1), compresslevel=0))
    with pytest.raises(RecordingError, match='missing columns: no time column'):
        load_csv(path)   # (the same text, undamaged: the header's own error)


def test_integer_times_past_2_53_written_as_floats_are_read_as_floats(tmp_path):
    # one '.0' sends the column through float64 (2 ns apart there): read, not refused
    t = [2 ** 53 + 10_000_000 * k for k in range(12)]
    path = _file(tmp_path, ['t_ns,ax_g,ay_g,az_g'] + [f'{v}.0,0.01,-0.02,1.0' for v in t])
    rec = load_csv(path)
    assert rec.t_ns.tolist() == [int(float(v)) for v in t] and rec.rate_hz == 100.0


def test_numeric_times_become_nanoseconds_in_the_reader_s_own_array(tmp_path, monkeypatch):
    from accel_selfcal.recordings import common
    given = []
    real = common._float_ns
    monkeypatch.setattr(common, '_float_ns',
                        lambda t, scale, out=None: given.append(out is not None)
                        or real(t, scale, out))
    rec = load_csv(_file(tmp_path, [HEADER] + _rows(20)))
    assert given == [True] and rec.t_ns.tolist() == [10_000_000 * k for k in range(20)]


def test_a_date_time_out_of_the_nanosecond_span_says_why(tmp_path):
    cells = [f'2024-01-01 10:00:00.{k:02d}0' for k in range(20)]
    cells[7] = '1500-01-01 10:00:00.070'
    path = _file(tmp_path, ['time,ax_g,ay_g,az_g'] + [f'{c},0.01,-0.02,1.0' for c in cells])
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    assert str(err.value).startswith(
        f"{path}: line 9, column 'time': '1500-01-01 10:00:00.070': the year is outside ")


def test_a_latin1_date_time_cell_beyond_ascii_is_named_in_latin1(tmp_path):
    cells = [f'2024-01-01 10:00:00.{k:02d}0' for k in range(20)]
    cells[5] = 'vorbei é'
    path = _file(tmp_path, ['time,ax_g,ay_g,az_g'] + [f'{c},0.01,-0.02,1.0' for c in cells],
                 enc='latin-1')
    with pytest.raises(RecordingError) as err:
        load_csv(path)
    assert str(err.value).startswith(f"{path}: line 7, column 'time': 'vorbei é' is not ")
