"""The recordings package by value on constructed files: headers and preambles, units, the
ActiLife clock checks, compressed files cut short, impossible dates, clock gaps.

Every case is a small file in tmp_path read in-process (no subprocess, no node), each
answer pinned exactly: times in int64 ns, values and their unit, the one-line reason.
These are the fast tests bench/mutate.py runs first for accel_selfcal/recordings/.
"""
import bz2
import csv
import datetime
import gzip
import lzma

import numpy as np
import pytest

from accel_selfcal.recordings import (RecordingError, input_kind, load_csv, load_npy,
                                      load_npz, read_input)
from accel_selfcal.recordings import actigraph, common, compression, csvfile, csvrows
from accel_selfcal.recordings.datetimes import _datetimes_ns, _fixed_width_ns, _text

S = 1_000_000_000
G = (0.01, -0.02, 1.0)


def _body(n=20, rate=100, t0=0.0, fmt='{:.2f}', xyz=G, delim=','):
    return [delim.join([fmt.format(t0 + k / rate)] + [f'{v}' for v in xyz]) for k in range(n)]


def _file(tmp_path, lines, name='r.csv', eol='\n'):
    path = tmp_path / name
    path.write_text(eol.join(lines) + eol)
    return path


def _refused(path, *args, **kwargs):
    with pytest.raises(RecordingError) as err:
        load_csv(path, *args, **kwargs)
    return str(err.value)


# -- header and preamble search ---------------------------------------------------------------
def test_header_found_past_blank_comment_and_preamble_lines(tmp_path):
    lines = ['', '# exported', 'Device: wrist', ''] + ['t_s,ax_g,ay_g,az_g'] + _body(12)
    rec = load_csv(_file(tmp_path, lines))
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))
    assert rec.meta['input_units'] == 'g' and rec.meta['reader'] == 'csv'
    assert rec.meta['columns'] == {'time': 't_s', 'axes': ['ax_g', 'ay_g', 'az_g'],
                                   'time_unit': 's'}
    assert rec.rate_hz == pytest.approx(100.0, rel=1e-12)
    assert rec.labels is None and rec.temperature is None


@pytest.mark.parametrize('above,found', [(59, True), (60, False)])
def test_header_is_searched_in_the_first_60_lines(tmp_path, above, found):
    lines = ['Device: wrist'] * above + ['t_s,ax_g,ay_g,az_g'] + _body(12)
    path = _file(tmp_path, lines)
    if found:
        assert len(load_csv(path)) == 12
    else:
        assert _refused(path) == (f'{path}: missing columns: no time column and three '
                                  'acceleration columns found in Device: wrist; give '
                                  '--columns T,X,Y,Z (names, or field positions 1,2,3,4 and '
                                  '--units for a file without a header)')


def test_empty_and_comment_only_files_are_empty(tmp_path):
    for k, text in enumerate(['', '\n\n', '# only\n  \n']):
        path = tmp_path / f'e{k}.csv'
        path.write_text(text)
        assert _refused(path) == f'{path}: empty file (need a header row and samples)'


def test_header_without_rows_says_no_samples(tmp_path):
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'])
    assert _refused(path) == f'{path}: no samples after the header'


def test_ambiguous_header_is_refused_at_once(tmp_path):
    path = _file(tmp_path, ['t,time,ax_g,ay_g,az_g'] + ['0,0,0,0,1'] * 12)
    assert _refused(path) == (f'{path}: ambiguous columns (time: t, time; axes: '
                              'ax_g+ay_g+az_g); give --columns T,X,Y,Z')


@pytest.mark.parametrize('delim', [';', '\t'])
def test_semicolon_and_tab_headers(tmp_path, delim):
    lines = [delim.join(['t_s', 'ax_g', 'ay_g', 'az_g'])] + _body(12, delim=delim)
    rec = load_csv(_file(tmp_path, lines))
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))


def test_semicolons_with_a_decimal_comma(tmp_path):
    rows = [f'{k / 100:.2f};0,01;-0,02;1,0'.replace('.', ',') for k in range(12)]
    rec = load_csv(_file(tmp_path, ['t_s;ax_g;ay_g;az_g'] + rows))
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))


def test_semicolons_with_points_are_not_a_decimal_comma(tmp_path):
    rows = [f'{k / 100:.2f};0.01;-0.02;1.0' for k in range(12)]
    rec = load_csv(_file(tmp_path, ['t_s;ax_g;ay_g;az_g'] + rows))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))
    assert not csvfile._decimal_comma(tmp_path / 'r.csv', 0, [0, 1, 2, 3], 'utf-8')


def test_decimal_comma_decided_by_the_first_row_with_a_fraction(tmp_path):
    rows = [f'{k};0;0;1' for k in range(5)] + ['5;0,5;0;1', '6;0.5;0;1']
    path = _file(tmp_path, ['t;ax;ay;az'] + rows)
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is True
    rows = [f'{k};0;0;1' for k in range(5)] + ['5;0.5;0;1', '6;0,5;0;1']
    path = _file(tmp_path, ['t;ax;ay;az'] + rows)
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is False
    # date-times say nothing (their fraction is the time's); whole numbers neither
    rows = ['2024-01-01 00:00:00.000;0;0;1', '2024-01-01 00:00:00.010;0,5;0;1']
    path = _file(tmp_path, ['t;ax;ay;az'] + rows)
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is True
    path = _file(tmp_path, ['t;ax;ay;az'] + [f'{k};0;0;1' for k in range(5)])
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is False


def test_decimal_comma_search_stops_after_its_rows(tmp_path, monkeypatch):
    monkeypatch.setattr(csvfile, '_DECIMAL_SEARCH_ROWS', 3)
    rows = [f'{k};0;0;1' for k in range(5)] + ['5;0,5;0;1']
    path = _file(tmp_path, ['t;ax;ay;az'] + rows)
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is False
    monkeypatch.setattr(csvfile, '_DECIMAL_SEARCH_ROWS', 5)
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is True


def test_quoted_fields_and_a_byte_order_mark(tmp_path):
    lines = ['\ufeff"t_s","ax_g","ay_g","az_g"'] + [f'"{k / 100:.2f}","0.01","-0.02","1.0"'
                                                    for k in range(12)]
    rec = load_csv(_file(tmp_path, lines))
    assert rec.meta['columns']['time'] == 't_s'
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))


def test_latin1_file_reads(tmp_path):
    path = tmp_path / 'l.csv'
    path.write_bytes('Ger\xe4t: Handgelenk\nt_s,ax_g,ay_g,az_g\n'.encode('latin-1')
                     + '\n'.join(_body(12)).encode() + b'\n')
    rec = load_csv(path)
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))


# -- binary data ------------------------------------------------------------------------------
def _binary_msg(path):
    return (f'{path}: not a text file (binary data); a CSV needs a header row and one row '
            'per sample')


def test_a_nul_byte_is_binary(tmp_path):
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + _body(12))
    path.write_bytes(path.read_bytes() + b'\x00')
    assert _refused(path) == _binary_msg(path)


@pytest.mark.parametrize('count,binary', [(50, False), (51, True)])
def test_control_bytes_past_5_percent_are_binary(tmp_path, count, binary):
    head = ('t_s,ax_g,ay_g,az_g\n' + '\n'.join(_body(12)) + '\n').encode()
    pad = 1000 - len(head) - count
    text = head + b'#' + b'\x01' * count + b'x' * (pad - 2) + b'\n'
    assert len(text) == 1000
    path = tmp_path / 'c.csv'
    path.write_bytes(text)
    if binary:
        assert _refused(path) == _binary_msg(path)
    else:
        assert len(load_csv(path)) == 12


def test_tabs_carriage_returns_and_spaces_are_text(tmp_path):
    """Bytes 9-13 and 32 are text: a tab file of short CRLF rows padded with spaces."""
    lines = ['t_s\tax_g\tay_g\taz_g'] + [f'{k}\t0\t0\t1   ' for k in range(40)]
    path = tmp_path / 't.csv'
    path.write_bytes(('\r\n'.join(lines) + '\r\n').encode())
    rec = load_csv(path)
    np.testing.assert_array_equal(rec.t_ns, S * np.arange(40))
    path.write_bytes(b'\x0b\x0c' * 30 + b'\n' + ('\n'.join(lines) + '\n').encode())
    assert len(load_csv(path)) == 40
    path.write_bytes(b'\x0e' * 30 + b'\n' + ('\n'.join(lines) + '\n').encode())
    assert _refused(path) == _binary_msg(path)
    path.write_bytes(b'\x08' * 30 + b'\n' + ('\n'.join(lines) + '\n').encode())
    assert _refused(path) == _binary_msg(path)
    path.write_bytes(b'\x1f' * 30 + b'\n' + ('\n'.join(lines) + '\n').encode())
    assert _refused(path) == _binary_msg(path)


def test_a_directory_cannot_be_read(tmp_path):
    path = tmp_path / 'd.csv'
    path.mkdir()
    msg = _refused(path)
    assert msg.startswith(f'{path}: cannot read: ') and 'Is a directory' in msg


# -- compressed files without their end ------------------------------------------------------
_COMPRESS = {'.gz': gzip.compress, '.xz': lzma.compress, '.bz2': bz2.compress}
_NAMES = {'.gz': 'gzip', '.xz': 'xz', '.bz2': 'bzip2', '.zst': 'zstd'}


def _compress(suffix, data):
    if suffix == '.zst':
        zstandard = pytest.importorskip('zstandard')
        return zstandard.ZstdCompressor().compress(data)
    return _COMPRESS[suffix](data)


def _long_text(n=4000):
    rng = np.random.default_rng(1)
    xyz = np.round(np.array(G) + rng.normal(0, 0.01, (n, 3)), 4)
    return ('t_s,ax_g,ay_g,az_g\n' + ''.join(f'{k / 100:.2f},{x},{y},{z}\n'
                                             for k, (x, y, z) in enumerate(xyz))).encode(), xyz


@pytest.mark.parametrize('suffix', ['.gz', '.xz', '.bz2', '.zst'])
def test_compressed_files_read_as_the_plain_one(tmp_path, suffix):
    data, xyz = _long_text()
    path = tmp_path / f'r.csv{suffix}'
    path.write_bytes(_compress(suffix, data))
    assert input_kind(path) == 'csv'
    rec = read_input(path)
    np.testing.assert_array_equal(rec.raw, xyz)
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(len(xyz)))
    assert compression.compression_of(path) == _NAMES[suffix]
    compression.check_stream(path)   # whole: no error


@pytest.mark.parametrize('suffix', ['.gz', '.xz', '.bz2', '.zst'])
@pytest.mark.parametrize('keep', [0.3, 0.8])
def test_compressed_files_cut_short_are_named_damaged(tmp_path, suffix, keep):
    data, _ = _long_text()
    whole = _compress(suffix, data)
    path = tmp_path / f'r.csv{suffix}'
    path.write_bytes(whole[:int(len(whole) * keep)])
    msg = _refused(path)
    assert msg.startswith(f'{path}: damaged {_NAMES[suffix]} data ('), msg
    assert msg.endswith(')') and '\n' not in msg
    with pytest.raises(RecordingError) as err:
        compression.check_stream(path)
    assert str(err.value).startswith(f'{path}: damaged {_NAMES[suffix]} data (')


@pytest.mark.parametrize('suffix', ['.gz', '.xz', '.bz2'])
def test_a_compressed_file_with_its_head_cut_is_damaged(tmp_path, suffix):
    data, _ = _long_text(20)
    whole = _compress(suffix, data)
    path = tmp_path / f'r.csv{suffix}'
    path.write_bytes(whole[:12])
    msg = _refused(path)
    assert msg.startswith(f'{path}: damaged {_NAMES[suffix]} data ('), msg


def test_a_gzip_member_with_a_bad_row_inside_names_the_row(tmp_path):
    data, _ = _long_text(30)
    data = data.replace(b'0.10,', b'0.10x,', 1)
    path = tmp_path / 'r.csv.gz'
    path.write_bytes(gzip.compress(data))
    assert _refused(path) == (f"{path}: line 12, column 't_s': '0.10x' is not a number or an "
                              'ISO-8601 date-time (YYYY-MM-DD hh:mm:ss[.fff][Z|+hh:mm]); '
                              'convert the column, or name a numeric one with --columns '
                              'T,X,Y,Z')


def test_compression_names_and_kinds(tmp_path):
    assert compression.compression_of(tmp_path / 'a.CSV.GZ') == 'gzip'
    assert compression.compression_of(tmp_path / 'a.csv') is None
    assert input_kind('a.csv.zip') == 'not-read' and input_kind('a.tsv') == 'csv'
    assert input_kind('a.txt.xz') == 'csv' and input_kind('a.npy') == 'npy'
    assert input_kind('a.npz') == 'npz' and input_kind('a.parquet') == 'parquet'
    assert input_kind('a.cwa') == 'device' and input_kind('a.mcap') == 'bag'
    assert input_kind('a.gz') == 'bag' and input_kind('a.csv.lz4') == 'not-read'
    path = tmp_path / 'a.csv.7z'
    path.write_bytes(b'7z')
    with pytest.raises(RecordingError) as err:
        read_input(path)
    assert str(err.value) == (f'{path}: 7-Zip-compressed text is not read; decompress it, or '
                              'compress it with gzip, xz, bzip2 or zstd (.csv.gz, .csv.xz, '
                              '.csv.bz2, .csv.zst)')
    with pytest.raises(RecordingError) as err:
        read_input(tmp_path / 'none.csv')
    assert str(err.value) == f'no file at {tmp_path / "none.csv"}'


def test_open_text_reads_each_compression(tmp_path):
    for suffix in ('.gz', '.xz', '.bz2', '.zst'):
        path = tmp_path / f'a.txt{suffix}'
        path.write_bytes(_compress(suffix, 'a\r\nb\xe9\n'.encode('latin-1')))
        with compression.open_text(path, 'latin-1') as handle:
            assert handle.read() == 'a\r\nb\xe9\n'
    path = tmp_path / 'a.txt'
    path.write_bytes(b'a\r\nb\n')
    with compression.open_text(path, 'utf-8') as handle:
        assert handle.read() == 'a\r\nb\n'   # newline='': the csv module sees \r\n


# -- units and rates --------------------------------------------------------------------------
@pytest.mark.parametrize('header,unit,scale', [
    ('t_s,ax_g,ay_g,az_g', 'g', 1.0),
    ('t_s,acc_x[m/s^2],acc_y[m/s^2],acc_z[m/s^2]', 'm/s^2', 9.80665),
    ('t_s,raw_x,raw_y,raw_z', 'counts', 100.0),
    ('t_s,x (m/s²),y (m/s²),z (m/s²)', 'm/s^2', 9.80665)])
def test_units_from_the_header(tmp_path, header, unit, scale):
    xyz = tuple(round(v * scale, 5) for v in G)
    rec = load_csv(_file(tmp_path, [header] + _body(12, xyz=xyz)))
    assert rec.meta['input_units'] == unit
    np.testing.assert_array_equal(rec.raw, np.tile(xyz, (12, 1)))


def test_no_unit_in_the_header_asks_for_units(tmp_path):
    path = _file(tmp_path, ['t,ax,ay,az'] + _body(12))
    assert _refused(path) == (f'{path}: the unit of ax, ay, az is not in the header: give '
                              '--units (counts | g | m/s^2)')
    assert load_csv(path, units='g').meta['input_units'] == 'g'
    with pytest.raises(RecordingError) as err:
        load_csv(path, units='furlong')
    assert str(err.value) == "units must be one of counts, g, m/s^2, got 'furlong'"


@pytest.mark.parametrize('norm,units,other', [(5.0, 'g', 'm/s^2'), (20.0, 'g', 'm/s^2'),
                                              (0.5, 'm/s^2', 'g'), (2.0, 'm/s^2', 'g')])
def test_values_in_the_other_unit_are_refused_at_the_bounds(tmp_path, norm, units, other):
    path = _file(tmp_path, ['t,ax,ay,az'] + _body(10, xyz=(0, 0, norm)))
    msg = _refused(path, units=units)
    assert msg == (f'{path}: the median |a| is {norm:.3g}, which is {other}, not {units}: '
                   f'give --units {other} (or fix the header)')


@pytest.mark.parametrize('norm,units', [(4.99, 'g'), (20.01, 'g'), (0.49, 'm/s^2'),
                                        (2.01, 'm/s^2'), (9.8, 'counts')])
def test_values_just_outside_the_bounds_are_read(tmp_path, norm, units):
    path = _file(tmp_path, ['t,ax,ay,az'] + _body(10, xyz=(0, 0, norm)))
    np.testing.assert_array_equal(load_csv(path, units=units).raw[:, 2], np.full(10, norm))


def test_the_unit_check_needs_ten_rows_and_finite_ones(tmp_path):
    path = _file(tmp_path, ['t,ax,ay,az'] + _body(9, xyz=(0, 0, 9.8)))
    assert len(load_csv(path, units='g')) == 9
    raw = np.tile([0, 0, 9.8], (12, 1))
    raw[:5] = np.nan
    with pytest.raises(RecordingError, match='median .a. is 9.8, which is m/s.2'):
        common._check_unit('p', raw, 'g')
    common._check_unit('p', np.full((12, 3), np.nan), 'g')   # nothing finite: no verdict
    long = np.tile([0.0, 0.0, 1.0], (300_000, 1))
    long[::3] = [0, 0, 9.8]   # every third row: the subsample (every 3rd) sees only these
    with pytest.raises(RecordingError, match='median .a. is 9.8'):
        common._check_unit('p', long, 'g')


def test_counts_that_fit_a_byte_are_kept_as_uint8(tmp_path):
    rows = [f'{k / 100:.2f},{k},{255 - k},128' for k in range(12)]
    rec = load_csv(_file(tmp_path, ['t_s,raw_x,raw_y,raw_z'] + rows))
    assert rec.raw.dtype == np.uint8
    np.testing.assert_array_equal(rec.raw[:, 0], np.arange(12))
    for bad in ('256', '-1', '1.5'):
        rows2 = rows[:-1] + [f'0.11,{bad},0,128']
        rec = load_csv(_file(tmp_path, ['t_s,raw_x,raw_y,raw_z'] + rows2, name='b.csv'))
        assert rec.raw.dtype == np.float64 and rec.raw[11, 0] == float(bad)
    ones = [f'{k / 100:.2f},{k % 2},0,1' for k in range(12)]   # (a byte's values, and g's)
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + ones, name='g.csv'), units='g')
    assert rec.raw.dtype == np.float64


def test_rate_and_time_unit_from_the_column_name(tmp_path):
    for name, step, scale in (('t_ms', 10, 1_000_000), ('time_us', 10_000, 1000),
                              ('t_ns', 10_000_000, 1), ('time [s]', 0.01, S),
                              ('Time (ms)', 10, 1_000_000), ('time [sec]', 0.01, S)):
        rows = [f'{k * step},0,0,1' for k in range(12)]
        rec = load_csv(_file(tmp_path, [f'{name},ax_g,ay_g,az_g'] + rows))
        np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12), err_msg=name)
        assert rec.rate_hz == pytest.approx(100.0, rel=1e-12)
        assert rec.meta['columns']['time_unit'] == common._UNIT_OF_SCALE[scale]


def test_time_scale_words():
    assert common._time_scale('t_ms') == (1_000_000, True)
    assert common._time_scale('time [ us ]') == (1000, True)
    assert common._time_scale('Time(NS)') == (1, True)
    assert common._time_scale('time_sec') == (S, True)
    assert common._time_scale('time') == (S, False)
    assert common._time_scale('t', default=1) == (1, False)
    assert common._time_scale('t_ms', 'us') == (1000, True)
    assert common._time_scale('stamps') == (S, False)


def test_a_misread_time_unit_is_refused_with_the_fix(tmp_path):
    rows = [f'{k * 10},0,0,1' for k in range(12)]   # ms written, read as s: 0.1 Hz
    path = _file(tmp_path, ['t,ax_g,ay_g,az_g'] + rows)
    assert _refused(path) == (f"{path}: times in 't' read as s give a sample rate of 0.1 Hz, "
                              'outside 0.5 Hz to 100000 Hz; as ms they give 100 Hz: give '
                              '--time-unit ms')
    assert len(load_csv(path, time_unit='ms')) == 12
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + rows, name='n.csv')
    assert _refused(path) == (f"{path}: times in 't_s' named as s give a sample rate of "
                              '0.1 Hz, outside 0.5 Hz to 100000 Hz; as ms they give 100 Hz: '
                              'give --time-unit ms')


def test_rate_bounds_and_hints():
    common._check_rate('p', 't', 2.0, S, False)          # 0.5 Hz: in
    common._check_rate('p', 't', 10_000, 1, False)       # 100 kHz: in
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 2.0001, S, False)
    assert str(err.value) == ("p: times in 't' read as s give a sample rate of 0.5 Hz, "
                              'outside 0.5 Hz to 100000 Hz; as ms they give 500 Hz: give '
                              '--time-unit ms')
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 9_999, 1, True)
    assert str(err.value) == ("p: times in 't' named as ns give a sample rate of 1e+05 Hz, "
                              'outside 0.5 Hz to 100000 Hz; as us they give 100 Hz: give '
                              '--time-unit us')
    # two units fit, one typical: the typical one (4000 in ms: 0.25 Hz out; in us 250 Hz)
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 4000.0, S, False)
    assert str(err.value).endswith('; as us they give 250 Hz: give --time-unit us')
    # none fits: every unit listed
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 1e13, 1, False)
    assert str(err.value).endswith('; give --time-unit (s | ms | us | ns)')
    # a scale that is no unit's: named in ns
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 1e9, 7, False)
    assert str(err.value) == ("p: times in 't' read as 7 ns give a sample rate of 0.1429 Hz, "
                              'outside 0.5 Hz to 100000 Hz; as ns they give 1 Hz: give '
                              '--time-unit ns')
    # two units fit (s: 0.5 Hz, ms: 500 Hz), one of them typical: that one
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 2.0, 1, False)
    assert str(err.value).endswith('; as ms they give 500 Hz: give --time-unit ms')
    # two fit, both typical-less but one: 10 steps (ms 100 Hz typical, us 1e5 Hz not)
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 10.0, S, False)
    assert str(err.value).endswith('; as ms they give 100 Hz: give --time-unit ms')


def test_times_must_increase_and_be_finite(tmp_path):
    rows = _body(12)
    rows[5] = rows[4]
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + rows)
    assert _refused(path) == f'{path}: times must increase: sample 6 repeated (0.04 after 0.04)'
    rows = _body(12)
    rows[5], rows[6] = rows[6], rows[5]
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + rows)
    assert _refused(path) == (f'{path}: times must increase: sample 7 goes back (0.05 after '
                              '0.06)')
    rows = _body(12)
    rows[3] = 'nan,0.01,-0.02,1.0'
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + rows)
    assert _refused(path) == f'{path}: sample 4: the time is not finite'
    t = np.array([3, 2], dtype=np.uint8)   # unsigned: no wrap-around in the difference
    with pytest.raises(RecordingError, match='sample 2 goes back'):
        common._recording('p', t, np.zeros((2, 3)), 1, 'counts', None, 'x', {'time': 't'})


def test_clock_gaps_are_kept_and_the_rate_is_the_median(tmp_path):
    t = [k / 100 for k in range(12)] + [3600 + k / 100 for k in range(12)]
    rows = [f'{v:.2f},0.01,-0.02,1.0' for v in t]
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + rows))
    np.testing.assert_array_equal(rec.t_ns, np.round(np.array(t) * S).astype(np.int64))
    assert rec.rate_hz == pytest.approx(100.0, rel=1e-9)
    assert rec.t_ns[12] - rec.t_ns[11] == 3600 * S - 110_000_000


def test_one_sample_reads_at_the_default_rate(tmp_path):
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g', '5,0,0,1']))
    assert rec.rate_hz == 20.0 and rec.t_ns.tolist() == [5 * S]


def test_epoch_nanoseconds_read_exactly(tmp_path):
    base = 1_700_000_000_123_456_789
    rows = [f'{base + k * 10_000_000},0.01,-0.02,1.0' for k in range(12)]
    rec = load_csv(_file(tmp_path, ['t_ns,ax_g,ay_g,az_g'] + rows))
    np.testing.assert_array_equal(rec.t_ns, base + 10_000_000 * np.arange(12))
    assert rec.t_ns.dtype == np.int64
    # the numpy path (a comment row inside the body) reads them exactly too
    rows.insert(4, '# pause')
    rec = load_csv(_file(tmp_path, ['t_ns,ax_g,ay_g,az_g'] + rows, name='c.csv'))
    np.testing.assert_array_equal(rec.t_ns, base + 10_000_000 * np.arange(12))
    # a semicolon file with a decimal comma: read exactly past pyarrow too
    rows = [f'{base + k * 10_000_000};0,01;-0,02;1,0' for k in range(12)]
    rec = load_csv(_file(tmp_path, ['t_ns;ax_g;ay_g;az_g'] + rows, name='s.csv'))
    np.testing.assert_array_equal(rec.t_ns, base + 10_000_000 * np.arange(12))


def test_times_that_overflow_nanoseconds_are_refused(tmp_path):
    rows = [f'{1e10 + k / 100:.2f},0,0,1' for k in range(12)]
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + rows)
    assert _refused(path) == (f"{path}: times in 't_s' overflow 64-bit nanoseconds; give "
                              '--time-unit')
    with pytest.raises(RecordingError, match='overflow'):
        common._recording('p', np.array([-1e10, -1e10 + 0.01]), np.zeros((2, 3)), S, 'g',
                          None, 'x', {'time': 't'})
    rec = common._recording('p', np.array([9.2e9, 9.2e9 + 0.01]), np.zeros((2, 3)), S, 'g',
                            None, 'x', {'time': 't'})
    assert rec.t_ns[0] == 9_200_000_000 * S


def test_integer_times_are_scaled_and_kept(tmp_path):
    rec = common._recording('p', np.array([0, 10, 20], dtype=np.int32), np.zeros((3, 3)),
                            1_000_000, 'counts', None, 'npy', {'time': 't'})
    assert rec.t_ns.tolist() == [0, 10_000_000, 20_000_000] and rec.t_ns.dtype == np.int64
    assert rec.rate_hz == 100.0 and rec.meta['columns']['time_unit'] == 'ms'
    assert rec.meta == {'source': 'p', 'reader': 'npy', 'input_units': 'counts',
                        'columns': {'time': 't', 'time_unit': 'ms'}, 'non_finite_raw': 0}
    rec = common._recording('p', np.array([0, 10_000_000, 30_000_000, 40_000_000]),
                            np.zeros((4, 3)), 1, 'counts', None, 'npy', {'time': 't'})
    assert rec.rate_hz == 100.0 and rec.raw.dtype == np.uint8
    raw = np.zeros((3, 3))
    raw[1, 2] = np.inf
    rec = common._recording('p', np.array([0.0, 0.5, 1.0]), raw, S, 'counts', None, 'x',
                            {'time': 't'}, explicit=True)   # (2 Hz: said, not assumed)
    assert rec.meta['non_finite_raw'] == 1 and rec.raw.dtype == np.float64
    assert rec.rate_hz == 2.0


def test_temperature_per_sample(tmp_path):
    rows = [f'{k / 100:.2f},0.01,-0.02,1.0,{20 + k / 10:.1f}' for k in range(12)]
    for name in ('temperature', 'temp', 'Temperature (°C)', 'temp [degC]', 'temperature_c'):
        rec = load_csv(_file(tmp_path, [f't_s,ax_g,ay_g,az_g,{name}'] + rows))
        np.testing.assert_allclose(rec.temperature, 20 + np.arange(12) / 10, rtol=0,
                                   atol=1e-12)
        assert rec.meta['columns']['temperature'] == name
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g,temp,temperature'] + [
        r + ',1' for r in rows]))
    assert rec.temperature is None and 'temperature' not in rec.meta['columns']
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g,temp_f'] + rows))
    assert rec.temperature is None
    assert common.temperature_column(['Temp', 'x']) == 'Temp'
    assert common.temperature_column(['temperature (celsius)']) == 'temperature (celsius)'
    assert common.temperature_column(['temperatures']) is None
    with pytest.raises(RecordingError) as err:
        common._recording('p', np.array([0.0, 1.0]), np.zeros((2, 3)), S, 'g', None, 'x',
                          {'time': 't'}, temperature=[1.0], explicit=True)
    assert str(err.value) == 'p: 1 temperatures for 2 samples'


def test_temperature_with_empty_cells_on_the_numpy_path(tmp_path):
    rows = [f'{k / 100:.2f},0.01,-0.02,1.0,{20 + k}' for k in range(12)]
    rows[3] = '0.03,0.01,-0.02,1.0,'
    rows[6] = '0.06,0.01,,1.0,26'
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g,temp'] + rows))
    assert np.isnan(rec.temperature[3]) and rec.temperature[4] == 24.0
    assert np.isnan(rec.raw[6, 1]) and rec.meta['non_finite_raw'] == 1
    rows[8] = '0.08,0.01,-0.02,1.0,warm'
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g,temp'] + rows, name='w.csv'))
    assert rec.temperature is None and len(rec) == 12


def test_labels_by_row(tmp_path):
    rows = [f'{k / 100:.2f},0.01,-0.02,1.0, {"walk" if k < 6 else "sit"} ' for k in range(12)]
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g,label'] + rows))
    assert rec.labels.tolist() == ['walk'] * 6 + ['sit'] * 6
    rows.insert(3, '')
    rows[7] = '0.06,0.01,,1.0,sit'   # numpy path
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g,label'] + rows, name='n.csv'))
    assert rec.labels.tolist() == ['walk'] * 6 + ['sit'] * 6
    assert rec.labels.dtype == object


# -- the numpy path: bad cells, empty cells, short rows ---------------------------------------
def test_a_bad_cell_names_its_line_and_column(tmp_path):
    rows = _body(12)
    rows[4] = '0.04,0.01,x,1.0'
    path = _file(tmp_path, ['# top', 't_s,ax_g,ay_g,az_g'] + rows)
    assert _refused(path) == f"{path}: line 7, column 'ay_g': 'x' is not a number"


def test_a_text_time_is_told_what_a_time_may_be(tmp_path):
    rows = _body(12)
    rows[2] = '3/1/2024 10:00,0.01,-0.02,1.0'
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + rows)
    assert _refused(path) == (f"{path}: line 4, column 't_s': '3/1/2024 10:00' is not a "
                              'number or an ISO-8601 date-time (YYYY-MM-DD hh:mm:ss[.fff]'
                              '[Z|+hh:mm]); convert the column, or name a numeric one with '
                              '--columns T,X,Y,Z')


def test_a_short_row_is_named(tmp_path):
    rows = _body(12)
    rows[6] = '0.06,0.01'
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g,label'] + [r + ',a' for r in rows[:6]]
                 + [rows[6]] + [r + ',a' for r in rows[7:]])
    assert _refused(path) == (f'{path}: line 8: 2 fields, where the columns read need 4 '
                              '(the header has 5)')


def test_empty_cells_and_blank_lines_are_missing_values(tmp_path):
    rows = _body(12)
    rows[2] = '0.02,,-0.02,1.0'
    rows.insert(5, '')
    rows.insert(6, '   ')
    rows.insert(8, '# note')
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + rows)
    rec = load_csv(path)
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    assert np.isnan(rec.raw[2, 0]) and rec.raw[2, 1] == -0.02
    assert rec.meta['non_finite_raw'] == 1
    assert int(np.isnan(rec.raw).sum()) == 1


def test_rows_of_the_csv_module(tmp_path):
    path = _file(tmp_path, ['h', 'a,b', '', ',,,', '  ', '# c', ' #d,e', 'f,g', ','])
    assert list(csvrows.rows(path, 0, ',', 'utf-8')) == [(2, ['a', 'b']), (4, ['', '', '', '']),
                                                         (8, ['f', 'g']), (9, ['', ''])]
    assert list(csvrows.rows(path, 1, ',', 'utf-8')) == [(4, ['', '', '', '']), (8, ['f', 'g']),
                                                         (9, ['', ''])]
    assert csvrows.split(' a ; b ;c', ';') == ['a', 'b', 'c']
    assert csvrows.split('"a,b",c', ',') == ['a,b', 'c']


def test_a_field_past_the_csv_limit_names_its_line(tmp_path):
    limit = csv.field_size_limit()
    path = _file(tmp_path, ['h', 'a,b', 'c,' + 'x' * (limit + 1)])
    with pytest.raises(RecordingError) as err:
        list(csvrows.rows(path, 0, ',', 'utf-8'))
    assert str(err.value) == (f'{path}: line 3: a field longer than {limit} characters: not a '
                              'row of a recording (cells are numbers or short labels)')
    assert str(csvrows.too_long('p')) == (f'p: a field longer than {limit} characters: not a '
                                          'row of a recording (cells are numbers or short '
                                          'labels)')
    big = _file(tmp_path, ['"' + 'x' * (limit + 10)] + ['t_s,ax_g,ay_g,az_g'] + _body(12),
                name='big.csv')
    assert _refused(big) == str(csvrows.too_long(big))


# -- date-time columns ------------------------------------------------------------------------
def _stamps(n, start='2024-02-28 23:59:59.950', step_ms=10, fmt=None):
    base = datetime.datetime.fromisoformat(start)
    out = []
    for k in range(n):
        when = base + datetime.timedelta(milliseconds=k * step_ms)
        out.append(fmt(when) if fmt else when.isoformat(' ', 'milliseconds'))
    return out


def _ns(text):
    when = datetime.datetime.fromisoformat(text.replace('Z', '+00:00'))
    if when.tzinfo is None:
        when = when.replace(tzinfo=datetime.timezone.utc)
    return int(when.timestamp()) * S + when.microsecond * 1000


def test_date_time_column_reads_exact_nanoseconds(tmp_path):
    cells = _stamps(12)   # across midnight and into Feb 29 of a leap year
    rows = [f'{c},0.01,-0.02,1.0' for c in cells]
    rec = load_csv(_file(tmp_path, ['time,ax_g,ay_g,az_g'] + rows))
    np.testing.assert_array_equal(rec.t_ns, [_ns(c) for c in cells])
    assert rec.meta['columns']['time_format'] == 'date-time'
    assert rec.meta['columns']['time_unit'] == 'ns'
    rows[3] = rows[3].replace('0.01,', ',', 1)   # the numpy path: the same times
    rec = load_csv(_file(tmp_path, ['time,ax_g,ay_g,az_g'] + rows, name='n.csv'))
    np.testing.assert_array_equal(rec.t_ns, [_ns(c) for c in cells])
    with pytest.raises(RecordingError) as err:
        load_csv(tmp_path / 'n.csv', time_unit='ms')
    assert str(err.value) == (f"{tmp_path / 'n.csv'}: 'time' holds date-times, which carry "
                              'their unit; --time-unit is for numeric times')


@pytest.mark.parametrize('cell', ['2023-02-29 10:00:00.000', '2024-04-31 10:00:00.000',
                                  '2024-13-01 10:00:00.000', '2024-00-10 10:00:00.000',
                                  '2024-01-00 10:00:00.000', '2024-01-01 24:00:00.000',
                                  '2024-01-01 10:60:00.000', '2024-01-01 10:00:60.000',
                                  '1900-02-29 10:00:00.000'])
def test_impossible_dates_among_good_rows_name_the_line(tmp_path, cell):
    cells = _stamps(12, '2024-01-01 10:00:00.000')
    cells[7] = cell
    rows = [f'{c},0.01,-0.02,1.0' for c in cells]
    path = _file(tmp_path, ['time,ax_g,ay_g,az_g'] + rows)
    assert _refused(path) == (f"{path}: line 9, column 'time': {cell!r} is not a number or "
                              'an ISO-8601 date-time (YYYY-MM-DD hh:mm:ss[.fff][Z|+hh:mm]); '
                              'convert the column, or name a numeric one with --columns '
                              'T,X,Y,Z')


@pytest.mark.parametrize('cells,want', [
    (['2000-02-29 00:00:00', '2000-03-01 00:00:00'], None),
    (['2024-02-29T12:30:45.5', '2024-02-29T12:30:46.5'], None),
    (['1678-01-01 00:00:00', '2261-12-31 23:59:59'], None),
    (['2024-01-01 10:00:00:500', '2024-01-01 10:00:00:510'],   # GENEActiv: ms after a colon
     [_ns('2024-01-01 10:00:00.500'), _ns('2024-01-01 10:00:00.510')]),
    (['2024-01-01 10:00:00,25', '2024-01-01 10:00:00,50'],
     [_ns('2024-01-01 10:00:00.250'), _ns('2024-01-01 10:00:00.500')]),
    (['2024-01-01 10:00:00.1234567891', '2024-01-01 10:00:00.1234567899'],
     [_ns('2024-01-01 10:00:00') + 123456789] * 2),
    (['2024-01-01T10:00:00Z', '2024-01-01T10:00:01Z'], None),
    (['2024-01-01T10:00:00.5Z', '2024-01-01T10:00:01.25Z'], None),
])
def test_date_times_by_both_parsers(cells, want):
    want = [_ns(c) for c in cells] if want is None else want
    t, bad, why = _datetimes_ns(np.array(cells, dtype='S'))
    assert (t.tolist(), bad, why) == (want, None, None)
    t, bad, why = _datetimes_ns(cells)
    assert (t.tolist(), bad, why) == (want, None, None)
    # row by row (cells of two widths): the same nanoseconds
    t, bad, why = _datetimes_ns([c + ' ' if k else c for k, c in enumerate(cells)])
    assert (t.tolist(), bad, why) == (want, None, None)


def test_lower_case_t_and_z_read_as_upper_case():
    """RFC 3339 allows ``t`` and ``z``: the same instants, in one pass and row by row."""
    upper = ['2024-01-01T10:00:00.5Z', '2024-01-01T10:00:01Z']
    lower = [c.lower() for c in upper]
    want = [_ns('2024-01-01 10:00:00.500'), _ns('2024-01-01 10:00:01')]
    for cells in (upper, lower, [upper[0], lower[1]]):
        assert _datetimes_ns(cells)[0].tolist() == want, cells
        assert _datetimes_ns([c + ' ' for c in cells])[0].tolist() == want, cells
    fixed = np.array(['2024-01-01t10:00:00.500z', '2024-01-01T10:00:01.000z'], dtype='S')
    t, bad, why = _datetimes_ns(fixed)
    assert (t.tolist(), bad, why) == (want, None, None)


@pytest.mark.parametrize('cells,want', [
    (['2024-01-01 10:00:00+01:00', '2024-01-01 10:00:00.5+01:00'],
     [_ns('2024-01-01 09:00:00'), _ns('2024-01-01 09:00:00.500')]),
    (['2024-01-01 10:00:00-05:30', '2024-01-01 10:00:01-0530'],
     [_ns('2024-01-01 15:30:00'), _ns('2024-01-01 15:30:01')]),
    (['2024-01-01 10:00:00+14', '2024-01-01 10:00:01-14:00'],
     [_ns('2023-12-31 20:00:00'), _ns('2024-01-02 00:00:01')]),
])
def test_zones_shift_to_utc(cells, want):
    t, bad, why = _datetimes_ns(cells)
    assert (t.tolist(), bad, why) == (want, None, None)


@pytest.mark.parametrize('cells,bad,why', [
    (['2024-01-01 10:00:00+15:00'], 0, '+15:00 is not a zone (UTC-14:00 to UTC+14:00)'),
    (['2024-01-01 10:00:00', '2024-01-01 10:00:01+00:60'], 1,
     'the column mixes cells with and without a zone; give every cell its zone, or none'),
    (['2024-01-01 10:00:00+00:60'], 0, '+00:60 is not a zone (UTC-14:00 to UTC+14:00)'),
    (['2024-01-01 10:00:00', '1677-12-31 23:59:59'], 1,
     'the year is outside 1678-2261, the span 64-bit nanoseconds since 1970 hold'),
    (['2262-01-01 00:00:00'], 0,
     'the year is outside 1678-2261, the span 64-bit nanoseconds since 1970 hold'),
    (['2024-01-01 10:00:00', 'later'], 1, None),
    (['2024-01-01 10:00:00', '2024-01-01 10:61:00 '], 1, None),
    (['2024-01-01 10:00:00', '2024-01-01 10:00:61 '], 1, None),
    (['2024-01-01 10:00:00', '2024-01-01 25:00:00 '], 1, None),
])
def test_unusable_date_times_are_named(cells, bad, why):
    _, got_bad, got_why = _datetimes_ns(cells)
    assert (got_bad, got_why) == (bad, why)


def test_fixed_width_parser_refuses_what_is_not_a_date():
    def codes(cells):
        return np.array(cells, dtype='S').view(np.uint8).reshape(len(cells), -1)
    ok = ['2024-03-01 10:00:00.125', '2024-03-01 10:00:00.250']
    assert _fixed_width_ns(codes(ok), False).tolist() == [_ns(c) for c in ok]
    assert _fixed_width_ns(codes(['2024-03-01T10:00:00.125']), False).tolist() == [_ns(ok[0])]
    for cell in ('2024/03/01 10:00:00', '2024-03/01 10:00:00', '2024-03-01 10-00:00',
                 '2024-03-01 10:00-00', '2024-03-01_10:00:00', '2024-03-01 10:00:00;5',
                 '2024-03-01 10:00:0x', '2024-03-01 10:00:00.1x', '2024-03-01 10:00:00.',
                 '2024-03-01 10:00:0', '1677-03-01 10:00:00', '2262-03-01 10:00:00',
                 '2024-02-30 10:00:00', '2023-02-29 10:00:00', '2100-02-29 10:00:00',
                 '2024-06-31 10:00:00', '2024-03-01 24:00:00', '2024-03-01 10:60:00',
                 '2024-03-01 10:00:60', '2024-00-01 10:00:00', '2024-03-00 10:00:00'):
        assert _fixed_width_ns(codes([cell]), False) is None, cell
    assert _fixed_width_ns(codes(['2024-03-01 10:00:00X']), True) is None
    # RFC 3339's lower-case t and z read as T and Z; any other letter does not
    for cell in ('2024-03-01t10:00:00Z', '2024-03-01T10:00:00z', '2024-03-01t10:00:00z'):
        assert _fixed_width_ns(codes([cell]), True).tolist() == [
            _ns('2024-03-01 10:00:00')], cell
    assert _fixed_width_ns(codes(['2024-03-01x10:00:00']), False) is None
    assert _fixed_width_ns(codes(['2024-03-01 10:00:00y']), True) is None
    assert _fixed_width_ns(codes(['2024-03-01 10:00:00Z']), True).tolist() == [
        _ns('2024-03-01 10:00:00')]
    assert _fixed_width_ns(codes(['2000-02-29 10:00:00']), False).tolist() == [
        _ns('2000-02-29 10:00:00')]
    assert _fixed_width_ns(codes(['2024-12-31 23:59:59']), False).tolist() == [
        _ns('2024-12-31 23:59:59')]
    assert _fixed_width_ns(codes(['1970-01-01 00:00:00']), False).tolist() == [0]
    assert _fixed_width_ns(codes(['1969-12-31 23:59:59']), False).tolist() == [-S]
    # unicode cells are read the same (uint32 codes)
    u = np.array(ok).view(np.uint32).reshape(2, -1)
    assert _fixed_width_ns(u, False).tolist() == [_ns(c) for c in ok]
    assert _datetimes_ns(np.zeros(0, dtype='S1'))[0].tolist() == []
    assert _text(b'ab\xe9') == 'ab\xe9' and _text(np.bytes_(b'x')) == 'x' and _text(3) == '3'


def test_every_day_of_four_years_reads_as_datetime_does():
    base = datetime.datetime(2023, 1, 1)
    days = [base + datetime.timedelta(days=k) for k in range(0, 4 * 366, 1)]
    days += [datetime.datetime(1700, 3, 1), datetime.datetime(1600 + 400, 2, 29, 5, 6, 7),
             datetime.datetime(1678, 1, 1), datetime.datetime(2261, 12, 31, 23, 59, 59)]
    cells = [d.strftime('%Y-%m-%d %H:%M:%S') for d in days]
    want = [int((d - datetime.datetime(1970, 1, 1)).total_seconds()) * S for d in days]
    assert _datetimes_ns(np.array(cells, dtype='S'))[0].tolist() == want
    assert _datetimes_ns([c + ' ' for c in cells])[0].tolist() == want
    codes = np.array(cells, dtype='S').view(np.uint8).reshape(len(cells), -1)
    assert _fixed_width_ns(codes, False).tolist() == want   # the one-pass parser alone
    for cell in ('2021-02-29 00:00:00', '2023-02-29 00:00:00', '1900-02-29 00:00:00'):
        one = np.array([cell], dtype='S').view(np.uint8).reshape(1, -1)
        assert _fixed_width_ns(one, False) is None, cell


# -- files without a header: fields by position -----------------------------------------------
def test_positions_of_columns():
    assert csvfile._positions(None) is None
    assert csvfile._positions('1,2,3,4') == (0, 1, 2, 3)
    assert csvfile._positions(' 4, 3 ,2,1') == (3, 2, 1, 0)
    assert csvfile._positions('1,2,3') is None and csvfile._positions('t,x,y,z') is None
    assert csvfile._positions('1,2,3,x') is None and csvfile._positions('1,2,3,4,5') is None
    for bad in ('0,1,2,3', '1,1,2,3'):
        with pytest.raises(RecordingError) as err:
            csvfile._positions(bad)
        assert str(err.value) == ('--columns positions count from 1 and name four different '
                                  f'fields, got {bad!r}')


def test_headerless_file_past_a_preamble(tmp_path):
    pre = [f'Device Unique Serial Code:{k}' for k in range(100)] + ['Calibration Data',
                                                                    'x gain:25548']
    cells = _stamps(15, '2013-05-13 10:51:35.000')
    rows = [f'{c.replace(".", ":")},0.01,-0.02,1.0,0,21.5' for c in cells]
    path = _file(tmp_path, pre + rows)
    rec = load_csv(path, columns='1,2,3,4', units='g')
    np.testing.assert_array_equal(rec.t_ns, [_ns(c) for c in cells])
    np.testing.assert_array_equal(rec.raw, np.tile(G, (15, 1)))
    assert rec.meta['columns']['first_data_line'] == 103
    assert rec.meta['columns']['time'] == 'field 1'
    assert rec.meta['columns']['axes'] == ['field 2', 'field 3', 'field 4']
    assert _refused(path, columns='1,2,3,4') == (f'{path}: columns given by position carry '
                                                 'no unit: give --units (counts | g | m/s^2)')
    rec = load_csv(path, columns='1,4,3,2', units='g')
    np.testing.assert_array_equal(rec.raw, np.tile(G[::-1], (15, 1)))


def test_headerless_numbers_past_a_numeric_preamble_line(tmp_path):
    """Numbers above epoch seconds (a calibration line) are preamble: the step is too big."""
    rows = ['25548,0.5,0.5,0.5'] + [f'{1_700_000 + k},0.01,-0.02,1.0' for k in range(15)]
    path = _file(tmp_path, rows)
    rec = load_csv(path, columns='1,2,3,4', units='g', time_unit='s')   # (1 Hz: said)
    assert len(rec) == 15 and rec.meta['columns']['first_data_line'] == 2
    np.testing.assert_array_equal(rec.t_ns, 1_700_000 * S + S * np.arange(15))
    # a first row of the samples' own rhythm is a sample
    rows = ['1699999,0.5,0.5,0.5'] + rows[1:]
    rec = load_csv(_file(tmp_path, rows, name='b.csv'), columns='1,2,3,4', units='g',
                   time_unit='s')
    assert len(rec) == 16 and rec.meta['columns']['first_data_line'] == 1


def test_lead_judged_as_preamble_by_kind_and_step():
    assert not csvfile._lead_is_preamble(['1'])
    assert csvfile._lead_is_preamble(['1', '2024-01-01 00:00:00'])
    assert csvfile._lead_is_preamble(['2024-01-01 00:00:00', '1'])
    assert not csvfile._lead_is_preamble(['0', '1', '2'])          # one step of the rest
    assert not csvfile._lead_is_preamble(['0', '1', '2', '3'])
    assert csvfile._lead_is_preamble(['0', '1001.0001', '1001.0002', '1001.0003'][:1] + [
        '1000.02', '1000.03', '1000.04'])
    # exactly 1000 times the median step is a sample; past it a preamble line
    assert not csvfile._lead_is_preamble(['0', '1000', '1001', '1002'])
    assert csvfile._lead_is_preamble(['0', '1001', '1002', '1003'])
    assert csvfile._lead_is_preamble(['0', '1001', '1002', '1002', '1003'])  # 0-steps left out
    assert not csvfile._lead_is_preamble(['0', '1001', '1002', '1002'])     # one step left
    assert csvfile._lead_is_preamble(['0', '1001', '1002', '1003'][::-1][::-1])
    assert csvfile._lead_is_preamble(['2000', '999', '998', '997'])       # |steps|
    assert csvfile._lead_is_preamble(['0', '1001,5', '1002,5', '1003,5'])
    dated = ['2024-01-01 00:00:00.000', '2024-01-01 01:00:00.000', '2024-01-01 01:00:00.010',
             '2024-01-01 01:00:00.020']
    assert csvfile._lead_is_preamble(dated)
    assert not csvfile._lead_is_preamble(dated[1:] + ['2024-01-01 01:00:00.030'])
    assert not csvfile._lead_is_preamble(['2024-13-01 00:00:00'] + dated[1:])
    assert csvfile._lead_is_preamble(['0', '1001', '1001.001', '1001.002'])


def test_headerless_search_needs_a_run_of_three_rows(tmp_path):
    rows = ['1.0,2,3,4', 'note', '2.0,2,3,4', 'note', 'x'] + [
        f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(12)]
    rec = load_csv(_file(tmp_path, rows), columns='1,2,3,4', units='g')
    assert len(rec) == 12 and rec.meta['columns']['first_data_line'] == 6
    rows = ['1.0,2,3,4', '2.0,2,3,4', 'note'] + [f'{k / 100:.2f},0.01,-0.02,1.0'
                                                 for k in range(12)]
    rec = load_csv(_file(tmp_path, rows, name='b.csv'), columns='1,2,3,4', units='g')
    assert len(rec) == 12 and rec.meta['columns']['first_data_line'] == 4
    # two rows at the end of the file are a run (fewer at the end)
    rec = load_csv(_file(tmp_path, ['x', '0,0,0,1', '1,0,0,1'], name='c.csv'),
                   columns='1,2,3,4', units='g', time_unit='s')
    assert len(rec) == 2 and rec.meta['columns']['first_data_line'] == 2


@pytest.mark.parametrize('at,found', [(999, True), (1000, False)])
def test_headerless_data_are_searched_in_1000_lines(tmp_path, at, found):
    rows = ['preamble'] * at + [f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(12)]
    path = _file(tmp_path, rows)
    if found:
        rec = load_csv(path, columns='1,2,3,4', units='g')
        assert len(rec) == 12 and rec.meta['columns']['first_data_line'] == at + 1
    else:
        assert _refused(path, columns='1,2,3,4', units='g') == (
            f'{path}: no line among the first 1000 has fields 1, 2, 3, 4 with a time in field '
            '1, and rows below it alike (--columns counts fields from 1)')


def test_headerless_delimiter_is_the_one_that_reads_numbers(tmp_path):
    rows = [f'{k / 100:.2f};0,01;-0,02;1,0' for k in range(12)]
    rec = load_csv(_file(tmp_path, rows), columns='1,2,3,4', units='g')
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    rows = [f'{k}\t0\t0\t1' for k in range(12)]
    rec = load_csv(_file(tmp_path, rows, name='t.csv'), columns='1,2,3,4', units='g',
                   time_unit='s')
    np.testing.assert_array_equal(rec.t_ns, S * np.arange(12))
    # a field that is no number: the delimiter splitting the most fields that have a time
    rows = [f'{k},a,b,c' for k in range(12)]
    path = _file(tmp_path, rows, name='x.csv')
    assert _refused(path, columns='1,2,3,4', units='g') == (
        f"{path}: line 1, column 'field 2': 'a' is not a number")
    rows = [f'{k},1,2' for k in range(12)]
    path = _file(tmp_path, rows, name='y.csv')
    assert 'no line among the first 1000 has fields 1, 2, 3, 4' in _refused(
        path, columns='1,2,3,4', units='g')


def test_headerless_short_row_names_the_first_data_row(tmp_path):
    rows = [f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(12)]
    rows[7] = '0.07,0.01'
    path = _file(tmp_path, rows)
    assert _refused(path, columns='1,2,3,4', units='g') == (
        f'{path}: line 8: 2 fields, where the columns read need 4 (the first data row has 4)')


def test_reads_as_data_and_is_time():
    assert csvfile._reads_as_data(['1', '2', '', '3'], (0, 1, 2, 3), ',')
    assert not csvfile._reads_as_data(['1', '2', 'a', '3'], (0, 1, 2, 3), ',')
    assert not csvfile._reads_as_data(['1', '2', '3'], (0, 1, 2, 3), ',')
    assert not csvfile._reads_as_data(['a', '2', '3', '4'], (0, 1, 2, 3), ',')
    assert csvfile._reads_as_data(['1', '2,5', '3', '4'], (0, 1, 2, 3), ';')
    assert not csvfile._reads_as_data(['1', '2,5', '3', '4'], (0, 1, 2, 3), ',')
    assert csvfile._is_time('2024-01-01 00:00:00') and csvfile._is_time('1,5')
    assert not csvfile._is_time('x')
    assert csvfile._reads_number('1,5', ';') and not csvfile._reads_number('1,5', ',')


# -- the time column's kind -------------------------------------------------------------------
def test_dated_is_decided_by_the_first_cell_with_text(tmp_path):
    path = _file(tmp_path, ['t,ax', ',1', '  ,1', '2024-01-01 00:00:00,1'])
    assert csvfile._dated(path, 0, ',', 0, 'utf-8') is True
    path = _file(tmp_path, ['t,ax', ',1', '1,5;1'])
    assert csvfile._dated(path, 0, ',', 0, 'utf-8') is False
    path = _file(tmp_path, ['t,ax', '1,1'])
    assert csvfile._dated(path, 0, ',', 5, 'utf-8') is False
    path = _file(tmp_path, ['t,ax', 'noon,1'])
    assert csvfile._dated(path, 0, ',', 0, 'utf-8') is False
    path = _file(tmp_path, ['t;ax', '1,5;1'])
    assert csvfile._dated(path, 0, ';', 0, 'utf-8') is False


def test_data_line_counts_blank_lines(tmp_path):
    path = _file(tmp_path, ['t,ax', '1,1', '', '2,2', '#', '3,3'])
    assert [csvfile._data_line(path, 0, ',', 'utf-8', k) for k in range(4)] == [2, 4, 6, '?']


def test_mended_lines(tmp_path):
    lines = ['h;h\n', '1,5;\n', '\n', '# c\n', ' ;2,5\r\n']
    assert list(csvfile._mended(iter(lines), 0, ';', True, True, True)) == [
        'h;h\n', '1.5;nan', 'nan;2.5']
    assert list(csvfile._mended(iter(lines), 0, ';', False, False, False)) == lines
    assert list(csvfile._mended(iter(lines), 1, ';', True, False, False)) == [
        'h;h\n', '1,5;\n', '\n', '# c\n', ' ;2.5\r\n']


def test_numpy_and_arrow_paths_agree(tmp_path, monkeypatch):
    rows = [f'{k / 100:.2f},{0.01 * k:.2f},-0.02,1.0,{k % 3},{20 + k}' for k in range(30)]
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g,label,temp'] + rows)
    fast = load_csv(path)
    monkeypatch.setattr(csvfile, '_arrow_body', lambda *a, **k: None)
    slow = load_csv(path)
    for rec in (fast, slow):
        np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(30))
        np.testing.assert_array_equal(rec.raw[:, 0], np.round(0.01 * np.arange(30), 2))
        np.testing.assert_array_equal(rec.temperature, 20.0 + np.arange(30))
        assert rec.labels.tolist() == [str(k % 3) for k in range(30)]
        assert rec.raw.dtype == np.float64 and rec.raw.shape == (30, 3)
    np.testing.assert_array_equal(fast.raw, slow.raw)


def test_growing_array_keeps_every_row():
    grow = csvfile._Growing((3,), capacity=2)
    grow.append(np.ones((2, 3)))
    grow.append(np.full((3, 3), 2.0))
    grow.reserve(1)[...] = 5.0
    out = grow.array()
    assert out.shape == (6, 3) and out[:2].tolist() == [[1.0] * 3] * 2
    assert out[2:5].tolist() == [[2.0] * 3] * 3 and out[5].tolist() == [5.0] * 3
    grow = csvfile._Growing((), np.int64, capacity=0)
    grow.append(np.arange(100_000))
    assert grow.array().tolist() == list(range(100_000))
    assert csvfile._Growing(()).array().shape == (0,)


def test_a_long_plain_file_reads_every_row(tmp_path):
    data, xyz = _long_text(60_000)
    path = tmp_path / 'long.csv'
    path.write_bytes(data)
    rec = load_csv(path)
    np.testing.assert_array_equal(rec.raw, xyz)
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(60_000))


# -- ActiLife ---------------------------------------------------------------------------------
_START = datetime.datetime(2023, 8, 18, 9, 6, 0)
_START_NS = 1_692_349_560_000_000_000


def _actilife(path, rate=100, n=300, drop_first=0, stamped=True, shift_ms=0, fmt='M/d/yyyy',
              epoch='00:00:00', day='8/18/2023', extra=None, tail=()):
    lines = ['------------ Data File Created By ActiGraph GT3X+ ActiLife v6.13.5 Firmware '
             f'v1.7.2 date format {fmt} at {rate} Hz  Filter Normal -----------',
             'Serial Number: TAS1H45190074', 'Start Time 09:06:00', f'Start Date {day}',
             f'Epoch Period (hh:mm:ss) {epoch}', 'Download Time 15:16:26',
             'Download Date 8/30/2023', 'Current Memory Address: 0',
             'Current Battery Voltage: 3.75     Mode = 12',
             '--------------------------------------------------',
             ('Timestamp,' if stamped else '') + 'Accelerometer X,Accelerometer Y,'
             'Accelerometer Z']
    if extra:
        lines = extra(lines)
    for k in range(drop_first, n):
        when = _START + datetime.timedelta(microseconds=round(k * 1e6 / rate) + 1000 * shift_ms)
        date = (f'{when.month}/{when.day}/{when.year}' if fmt == 'M/d/yyyy'
                else f'{when.day:02d}/{when.month:02d}/{when.year}')
        stamp = f'{date} {when:%H:%M:%S}.{when.microsecond // 1000:03d},' if stamped else ''
        lines.append(f'{stamp}0.010,-0.020,1.000')
    lines += list(tail)
    text = ('\r\n'.join(lines) + '\r\n').encode()
    path.write_bytes(gzip.compress(text) if path.suffix == '.gz' else text)
    return path


@pytest.mark.parametrize('name', ['rec.csv.gz', 'rec.csv'])
def test_actilife_gz_missing_its_first_50_rows_is_refused_not_read_half_a_second_off(
        tmp_path, name):
    """Issue 30's survivor: a compressed ActiLife file is not read from its end, so the
    first row's Timestamp is its only check; 50 rows missing at 100 Hz put every stamp
    0.5 s after the preamble's clock, and the file must be refused, not read shifted."""
    path = _actilife(tmp_path / name, n=3000, drop_first=50)
    with pytest.raises(RecordingError) as err:
        read_input(path)
    assert str(err.value) == (f'{path}: row 1 is stamped 8/18/2023 09:06:00.500 but the '
                              "preamble's start and 100 Hz put it +0.500 s away: rows are "
                              'missing or the rate is wrong')
    whole = read_input(_actilife(tmp_path / ('ok_' + name), n=3000))
    np.testing.assert_array_equal(whole.t_ns, _START_NS + 10_000_000 * np.arange(3000))
    np.testing.assert_array_equal(whole.raw, np.tile(G, (3000, 1)))
    assert whole.meta['input_units'] == 'g' and whole.rate_hz == pytest.approx(100.0)
    assert whole.meta['columns']['time_format'] == 'actigraph preamble'
    assert whole.meta['columns']['rate_hz'] == 100.0


@pytest.mark.parametrize('shift_ms,ok', [(6, True), (-6, True), (7, False), (-7, False)])
def test_actilife_first_stamp_tolerance_is_half_a_period_and_a_millisecond(
        tmp_path, shift_ms, ok):
    path = _actilife(tmp_path / 'r.csv.gz', shift_ms=shift_ms)
    if ok:
        np.testing.assert_array_equal(read_input(path).t_ns,
                                      _START_NS + 10_000_000 * np.arange(300))
    else:
        with pytest.raises(RecordingError) as err:
            read_input(path)
        assert 'row 1 is stamped' in str(err.value)
        assert f'put it {shift_ms / 1000:+.3f} s away' in str(err.value)


def _ten_rows_missing(path, **kwargs):
    """An ActiLife file of 300 rows with rows 101-110 cut out: its last stamp 0.1 s late."""
    path = _actilife(path, n=300, **kwargs)
    text = path.read_bytes().split(b'\r\n')
    del text[11 + 100:11 + 110]
    path.write_bytes(b'\r\n'.join(text))
    return path


def _refused_late(path):
    """Assert ``path`` is refused with row 290's stamp 0.1 s after the preamble's clock."""
    with pytest.raises(RecordingError) as err:
        read_input(path)
    assert str(err.value) == (f'{path}: row 290 is stamped 8/18/2023 09:06:02.990 but the '
                              "preamble's start and 100 Hz put it +0.100 s away: rows are "
                              'missing or the rate is wrong')


def test_actilife_plain_file_checks_its_last_stamp(tmp_path):
    path = _ten_rows_missing(tmp_path / 'gap.csv', extra=lambda lines: lines)
    _refused_late(path)
    # the same file gzipped: its last row is read from the tail of its stream, as parsed
    gz = tmp_path / 'gap.csv.gz'
    gz.write_bytes(gzip.compress(path.read_bytes()))
    _refused_late(gz)


def test_actilife_gz_longer_than_its_tail_checks_its_last_row(tmp_path):
    """A stream past the tail's bytes: the tail's first line is a part and left out."""
    whole = _actilife(tmp_path / 'long.csv.gz', n=6000)   # ~220 KB of text
    assert len(read_input(whole)) == 6000
    path = _actilife(tmp_path / 'long.csv', n=6000)
    text = path.read_bytes().split(b'\r\n')
    del text[11 + 3000:11 + 3050]   # 50 rows missing in the middle
    gz = tmp_path / 'gap.csv.gz'
    gz.write_bytes(gzip.compress(b'\r\n'.join(text)))
    with pytest.raises(RecordingError, match=r'row 5950 is stamped 8/18/2023 09:06:59\.990 '
                                             r'.* put it \+0\.500 s away'):
        read_input(gz)


def test_a_counted_stream_keeps_its_last_bytes(monkeypatch):
    import io
    monkeypatch.setattr(csvfile, '_TAIL_BYTES', 8)
    bar = type('Bar', (), {'update': lambda self, n: None})()
    counted = csvfile._Counted(io.BytesIO(b'0123456789abcdef'), bar)
    assert counted.read(5) == b'01234' and (counted.tail, counted.cut) == (b'01234', False)
    assert counted.read(3) == b'567' and (counted.tail, counted.cut) == (b'01234567', False)
    assert counted.read(1) == b'8' and (counted.tail, counted.cut) == (b'12345678', True)
    counted.read()
    assert (counted.tail, counted.cut) == (b'89abcdef', True)


def test_actilife_trailing_empty_rows_and_comments_are_counted_back(tmp_path):
    path = _actilife(tmp_path / 'r.csv', n=300, tail=['# end', ',,,', ''])
    rec = read_input(path)
    assert len(rec) == 301   # the ,,, row is a row (of missing values) after the last stamp
    np.testing.assert_array_equal(rec.t_ns, _START_NS + 10_000_000 * np.arange(301))
    assert np.all(np.isnan(rec.raw[300])) and rec.meta['non_finite_raw'] == 1
    assert actigraph._last_row(path, ',', 'utf-8', 0) == (
        1, ['8/18/2023 09:06:02.990', '0.010', '-0.020', '1.000'])
    assert actigraph._last_row(path, ',', 'utf-8', 7) == (312, [])   # every line


def test_actilife_last_row_found_in_a_long_tail(tmp_path):
    path = _actilife(tmp_path / 'r.csv', n=4000)
    assert actigraph._last_row(path, ',', 'utf-8', 0) == (
        0, ['8/18/2023 09:06:39.990', '0.010', '-0.020', '1.000'])
    assert len(read_input(path)) == 4000


def test_actilife_without_timestamps_and_day_first(tmp_path):
    rec = read_input(_actilife(tmp_path / 'plain.csv', stamped=False))
    np.testing.assert_array_equal(rec.t_ns, _START_NS + 10_000_000 * np.arange(300))
    rec = read_input(_actilife(tmp_path / 'dmy.csv', fmt='dd/MM/yyyy', day='18/08/2023'))
    np.testing.assert_array_equal(rec.t_ns, _START_NS + 10_000_000 * np.arange(300))
    with pytest.raises(RecordingError) as err:
        load_csv(tmp_path / 'dmy.csv', time_unit='s')
    assert str(err.value) == (f"{tmp_path / 'dmy.csv'}: the ActiGraph preamble gives the "
                              'times; --time-unit is for a numeric time column')


def test_actilife_rate_with_a_fraction_and_its_rounding(tmp_path):
    path = _actilife(tmp_path / 'r.csv', rate=30, n=90, stamped=False)
    rec = read_input(path)
    want = _START_NS + np.round(np.arange(90) * (1e9 / 30)).astype(np.int64)
    np.testing.assert_array_equal(rec.t_ns, want)
    assert rec.t_ns[1] - rec.t_ns[0] == 33_333_333 and rec.t_ns[2] - rec.t_ns[0] == 66_666_667
    text = path.read_text().replace('at 30 Hz', 'at 12.5 Hz')
    path.write_text(text)
    rec = read_input(path)
    assert rec.t_ns[1] - rec.t_ns[0] == 80_000_000


def test_actilife_stamp_not_in_its_format(tmp_path):
    path = _actilife(tmp_path / 'r.csv')
    text = path.read_text().replace('8/18/2023 09:06:00.000', '2023-08-18 09:06:00.000')
    path.write_text(text)
    with pytest.raises(RecordingError) as err:
        read_input(path)
    assert str(err.value) == (f"{path}: Timestamp '2023-08-18 09:06:00.000' is not in the "
                              "preamble's date format M/d/yyyy hh:mm:ss.fff")


def test_actilife_first_stamp_may_follow_rows_without_one(tmp_path):
    path = _actilife(tmp_path / 'r.csv')
    text = path.read_text().replace('8/18/2023 09:06:00.000,', ',', 1)
    path.write_text(text)
    np.testing.assert_array_equal(read_input(path).t_ns,
                                  _START_NS + 10_000_000 * np.arange(300))
    text = text.replace('8/18/2023 09:06:00.010,', ',', 1)
    text = text.replace('8/18/2023 09:06:00.020,', '8/18/2023 09:06:00.000,', 1)
    path.write_text(text)
    with pytest.raises(RecordingError, match=r'row 3 is stamped 8/18/2023 09:06:00.000 but .* '
                                             r'-0.020 s away'):
        read_input(path)


@pytest.mark.parametrize('edit,reason', [
    (lambda t: t.replace(' at 100 Hz', ''), 'an ActiGraph preamble without the rate (at N Hz)'),
    (lambda t: t.replace('date format M/d/yyyy ', ''),
     'an ActiGraph preamble without the date format'),
    (lambda t: t.replace('Start Time 09:06:00', 'Start Time 9h'),
     'an ActiGraph preamble without Start Time'),
    (lambda t: t.replace('Start Date 8/18/2023', 'Start Day 8/18/2023'),
     'an ActiGraph preamble without Start Date'),
    (lambda t: t.replace(' at 100 Hz', '').replace('Start Time 09:06:00', ''),
     'an ActiGraph preamble without the rate (at N Hz), Start Time'),
    (lambda t: t.replace('at 100 Hz', 'at 0 Hz'),
     'the ActiGraph preamble gives a rate of 0 Hz, outside 0.5 Hz to 100000 Hz'),
    (lambda t: t.replace('at 100 Hz', 'at 0.499 Hz'),
     'the ActiGraph preamble gives a rate of 0.499 Hz, outside 0.5 Hz to 100000 Hz'),
    (lambda t: t.replace('at 100 Hz', 'at 100001 Hz'),
     'the ActiGraph preamble gives a rate of 100001 Hz, outside 0.5 Hz to 100000 Hz'),
    (lambda t: t.replace('Start Date 8/18/2023', 'Start Date 18.8.2023'),
     "Start Date '18.8.2023' is not in the preamble's date format M/d/yyyy"),
    (lambda t: t.replace('Start Date 8/18/2023', 'Start Date 13/18/2023'),
     "Start Date '13/18/2023' is not in the preamble's date format M/d/yyyy"),
    (lambda t: t.replace('00:00:00\n', '00:01:00\n', 1),
     'an ActiGraph epoch file (activity counts per 00:01:00), not raw acceleration: export '
     'the raw data'),
])
def test_actilife_preamble_faults(tmp_path, edit, reason):
    path = _actilife(tmp_path / 'r.csv')
    path.write_text(edit(path.read_text()))
    with pytest.raises(RecordingError) as err:
        read_input(path)
    assert str(err.value) == f'{path}: {reason}'


def test_actilife_clock_at_either_end_of_the_plausible_range_is_read():
    for rate in ('0.5', '100000'):
        lines = [f'------------ Data File Created By ActiGraph GT3X+ ActiLife v6.13.5 date '
                 f'format M/d/yyyy at {rate} Hz  Filter Normal\n',
                 'Start Time 09:06:00\n', 'Start Date 8/18/2023\n',
                 'Epoch Period (hh:mm:ss) 00:00:00\n']
        assert actigraph.clock('p', lines)['rate_hz'] == float(rate)


def test_actilife_clock_by_value():
    lines = ['\ufeff------------ Data File Created By ActiGraph GT3X+ ActiLife v6.13.5 date '
             'format d/M/yyyy at 30.5 Hz  Filter Normal\n', 'Start Time 9:06:00,,\n',
             'Start Date 18/8/2023,,\n', 'Epoch Period (hh:mm:ss) 00:00:00,,\n']
    want = {'rate_hz': 30.5, 'start_ns': _START_NS, 'date_format': 'd/M/yyyy'}
    assert actigraph.clock('p', lines) == want
    assert actigraph.clock('p', ['\n', ' \n'] + lines) == want
    assert actigraph.clock('p', ['# made by ActiGraph\n'] + lines) is None
    assert actigraph.clock('p', ['x\n', '---- Data File Created By ActiGraph\n']) is None
    assert actigraph.clock('p', []) is None
    # the preamble is read in its first 12 lines
    assert actigraph.clock('p', lines[:1] + ['x\n'] * 9 + lines[1:]) == want
    with pytest.raises(RecordingError, match='without Start Date$'):
        actigraph.clock('p', lines[:1] + ['x\n'] * 10 + lines[1:])
    lower = ['-- data file created by actigraph at 50 Hz, date format M/d/yyyy\n',
             'Start Time 23:59:59\n', 'Start Date 12/31/2023\n']
    assert actigraph.clock('p', lower) == {
        'rate_hz': 50.0, 'start_ns': 1_704_067_199 * S, 'date_format': 'M/d/yyyy'}


def test_actilife_time_formats():
    assert actigraph._actigraph_time('8/18/2023 09:06:00.5', 'M/d/yyyy') == _START_NS + S // 2
    assert actigraph._actigraph_time(' 18/08/2023 9:06:00 ', 'dd/MM/yyyy') == _START_NS
    assert actigraph._actigraph_time('2023-08-18 09:06:00', 'yyyy-MM-dd') == _START_NS
    assert actigraph._actigraph_time('18.08.2023 09:06:00.123456789', 'dd.MM.yyyy') == (
        _START_NS + 123_456_789)
    assert actigraph._actigraph_time('8/18/2023 09:06', 'M/d/yyyy') is None
    assert actigraph._actigraph_time('8-18-2023 09:06:00', 'M/d/yyyy') is None
    assert actigraph._actigraph_time('8/18/23 09:06:00', 'M/d/yy') is None
    assert actigraph._actigraph_time('Aug/18/2023 09:06:00', 'MMM/d/yyyy') is None
    assert actigraph._actigraph_time('2/30/2023 09:06:00', 'M/d/yyyy') is None
    assert actigraph._actigraph_pattern('M/d/yyyy').pattern == (
        r'^\s*(?P<month>\d{1,2})/(?P<day>\d{1,2})/(?P<year>\d{4})'
        r'\s+(?P<hms>\d{1,2}:\d{2}:\d{2})(?:\.(?P<frac>\d{1,9}))?\s*$')


def test_actilife_row_times_without_a_column_or_rows(tmp_path):
    clock = {'rate_hz': 100.0, 'start_ns': 5, 'date_format': 'M/d/yyyy'}
    assert actigraph.row_times(tmp_path / 'none', clock, 3, 0, ',', 'utf-8', None).tolist() == [
        5, 10_000_005, 20_000_005]
    assert actigraph.row_times(tmp_path / 'none', clock, 0, 0, ',', 'utf-8', 0).tolist() == []


# -- NumPy inputs -----------------------------------------------------------------------------
def test_npy_times_and_units(tmp_path):
    arr = np.column_stack([np.arange(12) * 0.01, np.tile(G, (12, 1))])
    np.save(tmp_path / 'a.npy', arr)
    rec = load_npy(tmp_path / 'a.npy', 'g')
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))
    assert rec.meta['columns'] == {'time': 'column 0 (s)', 'axes': ['column 1', 'column 2',
                                                                    'column 3'],
                                   'time_unit': 's'}
    assert rec.meta['reader'] == 'npy'
    ints = np.column_stack([np.arange(12) * 10_000_000, np.tile([0, 0, 100], (12, 1))])
    np.save(tmp_path / 'i.npy', ints.astype(np.int64))
    rec = load_npy(tmp_path / 'i.npy', 'counts')
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    assert rec.meta['columns']['time'] == 'column 0 (ns)'
    rec = load_npy(tmp_path / 'a.npy', 'g', time_unit='s')
    assert rec.meta['columns']['time'] == 'column 0 (s)'
    np.save(tmp_path / 'ms.npy', ints.astype(np.int64) // 1_000_000)
    rec = load_npy(tmp_path / 'ms.npy', 'counts', 'ms')
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    assert rec.meta['columns']['time'] == 'column 0 (ms)'


@pytest.mark.parametrize('arr,reason', [
    (np.zeros((3, 3)), 'need an (N, 4) array [t, x, y, z], got shape (3, 3)'),
    (np.zeros(4), 'need an (N, 4) array [t, x, y, z], got shape (4,)'),
    (np.zeros((0, 4)), 'empty array (no samples)'),
    (np.zeros((3, 4), dtype=bool), 'need numbers, got dtype bool'),
    (np.zeros((3, 4), dtype=complex), 'need numbers, got dtype complex128'),
])
def test_npy_refusals(tmp_path, arr, reason):
    np.save(tmp_path / 'a.npy', arr)
    with pytest.raises(RecordingError) as err:
        load_npy(tmp_path / 'a.npy', 'g')
    assert str(err.value) == f"{tmp_path / 'a.npy'}: {reason}"


def test_npy_without_units_and_not_npy(tmp_path):
    np.save(tmp_path / 'a.npy', np.column_stack([np.arange(12.0), np.zeros((12, 3))]))
    with pytest.raises(RecordingError) as err:
        load_npy(tmp_path / 'a.npy')
    assert str(err.value) == (f"{tmp_path / 'a.npy'}: a .npy file carries no unit: give "
                              '--units (counts | g | m/s^2)')
    (tmp_path / 'b.npy').write_bytes(b'not numpy at all')
    with pytest.raises(RecordingError) as err:
        load_npy(tmp_path / 'b.npy', 'g')
    assert str(err.value).startswith(f"{tmp_path / 'b.npy'}: not a NumPy array file: ")
    np.save(tmp_path / 'o.npy', np.array([[1, 'a', None, 2]], dtype=object))
    with pytest.raises(RecordingError) as err:
        load_npy(tmp_path / 'o.npy', 'g')
    assert str(err.value) == (f"{tmp_path / 'o.npy'}: not a NumPy array file: it holds Python "
                              'objects (or is not a NumPy file at all), not numeric arrays')


def test_npy_header_that_claims_more_than_the_file(tmp_path):
    path = tmp_path / 'a.npy'
    np.save(path, np.zeros((10, 4)))
    path.write_bytes(path.read_bytes()[:-8])
    with pytest.raises(RecordingError) as err:
        load_npy(path, 'g')
    assert str(err.value) == (f'{path}: the array header says shape (10, 4) of float64 (320 '
                              'bytes), but the file holds 312 bytes after it: truncated or not '
                              'a NumPy file')
    np.save(path, np.column_stack([np.arange(10.0), np.zeros((10, 3))]))
    assert len(load_npy(path, 'counts', 's')) == 10   # exactly the bytes: read


def test_npz_names_units_labels_and_acc(tmp_path):
    t = np.arange(12) * 10
    np.savez(tmp_path / 'a.npz', t_ms=t, acc=np.tile(G, (12, 1)), units=np.array('g'),
             labels=np.array(['a'] * 12))
    rec = load_npz(tmp_path / 'a.npz')
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (12, 1)))
    assert rec.meta['input_units'] == 'g' and rec.labels.tolist() == ['a'] * 12
    assert rec.meta['columns'] == {'time': 't_ms', 'axes': ['acc_x', 'acc_y', 'acc_z'],
                                   'time_unit': 'ms'}
    assert rec.meta['reader'] == 'npz'
    rec = load_npz(tmp_path / 'a.npz', units='counts')
    assert rec.meta['input_units'] == 'counts'
    np.savez(tmp_path / 'b.npz', time=t / 1000, ax=np.zeros(12), ay=np.zeros(12),
             az=np.ones(12), label=np.array(['x'] * 11))
    rec = load_npz(tmp_path / 'b.npz', units='g')
    assert rec.labels is None and rec.meta['columns']['time_unit'] == 's'
    rec = load_npz(tmp_path / 'b.npz', units='g', columns='time,az,ay,ax')
    np.testing.assert_array_equal(rec.raw, np.tile([1, 0, 0], (12, 1)))
    rec = load_npz(tmp_path / 'b.npz', units='g', time_unit='ms')
    np.testing.assert_array_equal(rec.t_ns, 10_000 * np.arange(12))


@pytest.mark.parametrize('arrays,reason', [
    ({}, 'empty .npz (no arrays)'),
    ({'t': np.arange(3), 'acc': np.zeros((3, 2))}, '"acc" must have shape (N, 3), got (3, 2)'),
    ({'t': np.arange(3), 'acc': np.zeros(3)}, '"acc" must have shape (N, 3), got (3,)'),
    ({'t': np.arange(3), 'ax_g': np.zeros(3), 'ay_g': np.zeros(3), 'az_g': np.zeros(2)},
     't, ax_g, ay_g, az_g must be 1-D arrays of the same length'),
    ({'t': np.zeros((3, 1)), 'ax_g': np.zeros(3), 'ay_g': np.zeros(3), 'az_g': np.zeros(3)},
     't, ax_g, ay_g, az_g must be 1-D arrays of the same length'),
    ({'t': np.arange(3), 'ax_g': np.array(['a'] * 3), 'ay_g': np.zeros(3),
      'az_g': np.zeros(3)}, "'ax_g' is not numeric (dtype <U1)"),
    ({'t': np.arange(0), 'ax_g': np.zeros(0), 'ay_g': np.zeros(0), 'az_g': np.zeros(0)},
     'no samples'),
])
def test_npz_refusals(tmp_path, arrays, reason):
    np.savez(tmp_path / 'a.npz', **arrays)
    with pytest.raises(RecordingError) as err:
        load_npz(tmp_path / 'a.npz')
    assert str(err.value) == f"{tmp_path / 'a.npz'}: {reason}"


def test_npz_that_is_not_a_zip_and_a_crafted_member(tmp_path):
    (tmp_path / 'a.npz').write_bytes(b'PK junk')
    with pytest.raises(RecordingError) as err:
        load_npz(tmp_path / 'a.npz')
    assert str(err.value).startswith(f"{tmp_path / 'a.npz'}: not a NumPy .npz file: ")
    np.savez(tmp_path / 'b.npz', t=np.zeros((4, 4)))
    import zipfile
    with zipfile.ZipFile(tmp_path / 'b.npz') as z:
        data = z.read('t.npy')
    data = data.replace(b'(4, 4)', b'(9, 4)')
    with zipfile.ZipFile(tmp_path / 'c.npz', 'w') as z:
        z.writestr('t.npy', data)
    with pytest.raises(RecordingError) as err:
        load_npz(tmp_path / 'c.npz')
    assert str(err.value) == (f"{tmp_path / 'c.npz'} (t.npy): the array header says shape "
                              '(9, 4) of float64 (288 bytes), but the file holds 128 bytes '
                              'after it: truncated or not a NumPy file')


# -- column names -----------------------------------------------------------------------------
@pytest.mark.parametrize('name,split', [
    ('acc_x[m/s^2]', ('acc_x', 'm/s^2')), ('ax_g', ('ax', 'g')), (' AX_G ', ('ax', 'g')),
    ('raw_x', ('raw_x', 'counts')), ('raw x', ('raw x', 'counts')),
    ('x (m/s²)', ('x', 'm/s^2')), ('acc_x [ m / s2 ]', ('acc_x', 'm/s^2')),
    ('acc_x [foo]', ('acc_x', 'foo')), ('ax counts', ('ax', 'counts')),
    ('ax_m_s2', ('ax', 'm/s^2')), ('ax_ms-2', ('ax', 'm/s^2')), ('ax_lsb', ('ax', 'counts')),
    ('ax', ('ax', None)), ('x_mps2', ('x', 'm/s^2')), ('x_m_s^2', ('x', 'm/s^2')),
    ('rawx', ('rawx', None)), ('z_count', ('z', 'counts')),
])
def test_split_unit(name, split):
    assert common._split_unit(name) == split


def test_pick_columns_by_name():
    pick = common._pick_columns
    assert pick(['t', 'ax', 'ay', 'az'], None, 'p') == ('t', ('ax', 'ay', 'az'), None)
    assert pick(['Time [s]', 'Acc X (g)', 'Acc Y (g)', 'Acc Z (g)'], None, 'p') == (
        'Time [s]', ('Acc X (g)', 'Acc Y (g)', 'Acc Z (g)'), 'g')
    assert pick(['ts', 'linear_acceleration.x', 'linear_acceleration.y',
                 'linear_acceleration.z'], None, 'p')[1] == (
        'linear_acceleration.x', 'linear_acceleration.y', 'linear_acceleration.z')
    assert pick(['stamp_ns', 'wrist_acc_x', 'wrist_acc_y', 'wrist_acc_z'], None, 'p') == (
        'stamp_ns', ('wrist_acc_x', 'wrist_acc_y', 'wrist_acc_z'), None)
    # a reference triple beside the plain one: the plain one
    assert pick(['t', 'ax_g', 'ay_g', 'az_g', 'ref_acc_x', 'ref_acc_y', 'ref_acc_z'], None,
                'p') == ('t', ('ax_g', 'ay_g', 'az_g'), 'g')
    assert pick(['t', 'gyro_x', 'gyro_y', 'gyro_z', 'x', 'y', 'z'], None, 'p') == (
        't', ('x', 'y', 'z'), None)
    with pytest.raises(RecordingError) as err:
        pick(['t', 'a_acc_x', 'a_acc_y', 'a_acc_z', 'b_acc_x', 'b_acc_y', 'b_acc_z'], None, 'p')
    assert str(err.value) == ('p: ambiguous columns (time: t; axes: a_acc_x+a_acc_y+a_acc_z, '
                              'b_acc_x+b_acc_y+b_acc_z); give --columns T,X,Y,Z')
    assert pick(['ax', 'ay', 'az'], None, 'p', need_time=False) == (
        None, ('ax', 'ay', 'az'), None)
    with pytest.raises(RecordingError) as err:
        pick(['ax', 'ay', 'az'], None, 'p')
    assert str(err.value).startswith('p: missing columns: no time column found in ax, ay, az;')
    with pytest.raises(RecordingError) as err:
        pick(['t', 'ax', 'ay'], None, 'p')
    assert str(err.value).startswith('p: missing columns: no three acceleration columns found '
                                     'in t, ax, ay;')
    with pytest.raises(RecordingError) as err:
        pick([], None, 'p', need_time=False)
    assert str(err.value).startswith('p: missing columns: no three acceleration columns found '
                                     'in an empty header;')
    with pytest.raises(RecordingError) as err:
        pick(['a', 'b'], None, 'p')
    assert str(err.value).startswith('p: missing columns: no time column and three '
                                     'acceleration columns found in a, b;')


def test_pick_columns_given():
    pick = common._pick_columns
    assert pick(['T', 'X', 'Y', 'Z'], ' T , X,Y,Z', 'p') == ('T', ('X', 'Y', 'Z'), None)
    assert pick(['T', 'X_g', 'Y_g', 'Z_g'], 'T,X_g,Y_g,Z_g', 'p') == (
        'T', ('X_g', 'Y_g', 'Z_g'), 'g')
    assert pick(['T', 'X_g', 'Y_g', 'Z'], 'T,X_g,Y_g,Z', 'p')[2] is None
    with pytest.raises(RecordingError) as err:
        pick(['T', 'X', 'Y', 'Z'], 'T,X,Y', 'p')
    assert str(err.value) == "--columns needs four names T,X,Y,Z, got 'T,X,Y'"
    with pytest.raises(RecordingError) as err:
        pick(['T', 'X', 'Y', 'Z'], 'T,X,Q,W', 'p')
    assert str(err.value) == "p: no column 'Q', 'W'; the header has T, X, Y, Z"
    # a name matched but for case (and spaces in the header) picks the header's spelling
    assert pick(['Time', ' X_g', 'Y_g', 'Z_g'], 'time,x_g,Y_G,z_g', 'p') == (
        'Time', (' X_g', 'Y_g', 'Z_g'), 'g')
    # two header names equal but for case: only the exact one is taken
    assert pick(['t', 'T', 'X', 'Y', 'Z'], 'T,x,y,z', 'p') == ('T', ('X', 'Y', 'Z'), None)
    with pytest.raises(RecordingError) as err:
        pick(['time', 'TIME', 'X', 'Y', 'Z'], 'Time,X,Y,Z', 'p')
    assert str(err.value) == "p: no column 'Time'; the header has time, TIME, X, Y, Z"


def test_given_columns_in_a_csv(tmp_path):
    rows = [f'{k},0.01,-0.02,1.0,5' for k in range(12)]
    path = _file(tmp_path, ['when,a,b,c,d'] + rows)
    rec = load_csv(path, units='g', columns='when,c,b,a', time_unit='s')
    np.testing.assert_array_equal(rec.raw, np.tile(G[::-1], (12, 1)))
    np.testing.assert_array_equal(rec.t_ns, S * np.arange(12))
    assert _refused(path, units='g', columns='when,a,b,e') == (
        f"{path}: no column 'e'; the header has when, a, b, c, d")
    again = load_csv(path, units='g', columns='WHEN,C,b,A', time_unit='s')
    np.testing.assert_array_equal(again.raw, rec.raw)
    assert again.meta['columns']['axes'] == ['c', 'b', 'a']


def test_a_csv_of_lower_case_rfc3339_times(tmp_path):
    rows = [f'2024-05-01t10:00:{k:02d}.500z,0.01,-0.02,1.0' for k in range(12)]
    rec = load_csv(_file(tmp_path, ['time,x_g,y_g,z_g'] + rows))
    np.testing.assert_array_equal(rec.t_ns - rec.t_ns[0], S * np.arange(12))
    assert rec.t_ns[0] == _ns('2024-05-01 10:00:00.500')


def test_zstd_reader_ends_with_zero_bytes(tmp_path):
    """The end of a .zst reads as 0 bytes (bounded reads only: an end that said 1 byte
    would make an unbounded read loop)."""
    pytest.importorskip('zstandard')
    path = tmp_path / 'a.csv.zst'
    path.write_bytes(_compress('.zst', b'abc\n'))
    with compression.open_binary(path) as handle:
        assert handle.read(10) == b'abc\n' and handle.read(3) == b''


def test_zstd_frames_read_one_after_another_and_a_cut_frame_is_damaged(tmp_path):
    """zstandard's stream reader ends quietly where a cut file ends: the reader here
    checks that each frame ends, so a cut .zst is "damaged zstd data", never fewer rows."""
    zstandard = pytest.importorskip('zstandard')
    data, xyz = _long_text(3000)
    cut = data.index(b'\n', len(data) // 2) + 1
    zc = zstandard.ZstdCompressor()
    two = zc.compress(data[:cut]) + zc.compress(data[cut:])
    path = tmp_path / 'two.csv.zst'
    path.write_bytes(two)
    np.testing.assert_array_equal(read_input(path).raw, xyz)
    with compression.open_binary(path) as handle:
        assert handle.read() == data
        assert handle.fileobj.tell() == len(two)   # the disk's bytes: the progress bar's
    with compression.open_binary(path) as handle:   # the end is 0 bytes, not one more
        assert handle.read(len(data) + 10) == data and handle.read(5) == b''
    for name, blob in (('cut', two[:-5]), ('cut1', two[:len(two) // 3])):
        path = tmp_path / f'{name}.csv.zst'
        path.write_bytes(blob)
        assert _refused(path) == (f'{path}: damaged zstd data (Compressed file ended before '
                                  'the end-of-stream marker was reached)')
    path = tmp_path / 'junk.csv.zst'
    path.write_bytes(two + b'xyz')
    assert _refused(path).startswith(f'{path}: damaged zstd data (')
    with compression.open_binary(path) as handle:
        assert handle.read(10) == data[:10]
    for size in (1, 7, 4096):
        path = tmp_path / 'two.csv.zst'
        got = bytearray()
        with compression.open_binary(path) as handle:
            while chunk := handle.read(size):
                got += chunk
                if len(got) > 40_000:
                    break
        assert bytes(got) == data[:len(got)] and len(got) > 40_000 - size


# -- survivors of the first mutmut run of csvfile.py --------------------------------------
def test_a_latin1_file_is_read_in_latin1_on_every_path(tmp_path):
    """Every reader of the lines past the header gets the file's encoding: a Windows
    export's 'é' in a label, a preamble or a row before a bad cell is no decoding error."""
    head = 'Gerät: Handgelenk\n'.encode('latin-1')
    body = ''.join(f'{k / 100:.2f},0.01,-0.02,1.0\n' for k in range(12)).encode()
    path = tmp_path / 'h.csv'
    path.write_bytes(head + body)
    rec = load_csv(path, columns='1,2,3,4', units='g')
    assert len(rec) == 12 and rec.meta['columns']['first_data_line'] == 2
    rows = [f'{k / 100:.2f},0.01,-0.02,1.0,caf\xe9' for k in range(12)]
    rows[4] = '0.04,0.01,,1.0,caf\xe9'   # an empty cell: the numpy path reads the labels
    path = tmp_path / 'l.csv'
    path.write_bytes(('t_s,ax_g,ay_g,az_g,label\n' + '\n'.join(rows) + '\n').encode('latin-1'))
    assert load_csv(path).labels.tolist() == ['caf\xe9'] * 12
    cells = _stamps(12, '2024-01-01 10:00:00.000')
    cells[9] = '2024-02-30 10:00:00.090'
    rows = [f'{c},0.01,-0.02,1.0,caf\xe9' for c in cells]
    path = tmp_path / 'd.csv'
    path.write_bytes(('time,ax_g,ay_g,az_g,label\n' + '\n'.join(rows) + '\n').encode('latin-1'))
    assert _refused(path).startswith(f"{path}: line 11, column 'time': '2024-02-30 ")


def test_headerless_rows_ending_in_an_empty_tab_field_are_data(tmp_path):
    """A tab file's last field may be empty ('...\\t'): the line keeps its fields, so the
    data start at its first row, not where the rows happen to end in a number."""
    rows = [f'{k / 100:.2f}\t0.01\t-0.02\t' for k in range(3)] + [
        f'{k / 100:.2f}\t0.01\t-0.02\t1.0' for k in range(3, 12)]
    rec = load_csv(_file(tmp_path, rows), columns='1,2,3,4', units='g')
    assert len(rec) == 12 and rec.meta['columns']['first_data_line'] == 1
    assert np.isnan(rec.raw[:3, 2]).all() and rec.meta['non_finite_raw'] == 3


def test_headerless_data_run_skips_blank_and_comment_lines(tmp_path):
    rows = ['0.00,0.01,-0.02,1.0', '', '  # pause', '0.01,0.01,-0.02,1.0', '   ',
            '\t# c', '0.02,0.01,-0.02,1.0']
    rows += [f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(3, 12)]
    rec = load_csv(_file(tmp_path, rows), columns='1,2,3,4', units='g')
    assert rec.meta['columns']['first_data_line'] == 1
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))


def test_decimal_comma_edge_rows(tmp_path):
    # a row shorter than the columns read says nothing; the next decides
    path = _file(tmp_path, ['t;ax;ay;az', '0;0', '1;0,5;0;1'])
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is True
    # a cell with a comma and a point (thousands) is no decimal comma
    path = _file(tmp_path, ['t;ax;ay;az', '1;1.000,5;0;1'])
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is False
    path = _file(tmp_path, ['t;ax;ay;az', '1;1,5;2.5;1'])
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is True


def test_decimal_comma_search_reads_exactly_its_rows(tmp_path, monkeypatch):
    rows = [f'{k};0;0;1' for k in range(5)] + ['5;0,5;0;1']   # the fraction at row k = 5
    path = _file(tmp_path, ['t;ax;ay;az'] + rows)
    monkeypatch.setattr(csvfile, '_DECIMAL_SEARCH_ROWS', 4)
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is False
    monkeypatch.setattr(csvfile, '_DECIMAL_SEARCH_ROWS', 5)
    assert csvfile._decimal_comma(path, 0, [0, 1, 2, 3], 'utf-8') is True


def test_labels_of_rows_without_a_label_field_are_empty(tmp_path):
    rows = [f'{k / 100:.2f},0.01,-0.02,1.0,walk' for k in range(12)]
    rows[3] = '0.03,0.01,-0.02,1.0'   # no label field: a row of another length
    rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g,label'] + rows))
    assert rec.labels.tolist() == ['walk'] * 3 + [''] + ['walk'] * 8
    path = _file(tmp_path, ['t,a,label'] + ['1,2', '3,4,x'], name='s.csv')
    assert csvfile._labels(path, 0, ',', 2, 2, 'utf-8').tolist() == ['', 'x']
    assert csvfile._labels(path, 0, ',', 2, 3, 'utf-8') is None


def test_rate_hints_at_the_typical_bounds():
    """200 steps: 5 Hz in ms and 5 kHz in us, both typical (bounds included): no unit is
    singled out, every unit is listed."""
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 200.0, 1, False)
    assert str(err.value) == ("p: times in 't' read as ns give a sample rate of 5e+06 Hz, "
                              'outside 0.5 Hz to 100000 Hz; give --time-unit (s | ms | us | ns)')
    # 2e-9 s steps: 5e8 Hz; no unit fits (as ns 5e17 Hz): every unit listed
    with pytest.raises(RecordingError) as err:
        common._check_rate('p', 't', 2e-9, S, False)
    assert str(err.value).endswith('Hz; give --time-unit (s | ms | us | ns)')


def test_date_times_row_by_row_across_hours_days_and_zones():
    cells = ['2024-01-01 09:59:59.999', '2024-01-01 10:00:00', '2024-01-01 10:59:59.5',
             '2024-01-01 11:00:00.25', '2024-01-01 19:00:00', '2024-01-02 01:00:00',
             '2024-02-01 01:00:00', '2025-02-01 01:00:00']
    t, bad, why = _datetimes_ns(cells)
    assert (bad, why) == (None, None)
    assert t.tolist() == [_ns(c) for c in cells]
    zoned = ['2024-01-01 10:00:00+00:59', '2024-01-01 10:00:00.5-00:59', '2024-01-01 10:00Z']
    t, bad, why = _datetimes_ns(zoned[:2])
    assert (bad, why) == (None, None)
    assert t.tolist() == [_ns('2024-01-01 09:01:00'), _ns('2024-01-01 10:59:00.500')]
    t, bad, why = _datetimes_ns(['2024-01-01 10:00:00Z', '2024-01-01 10:00:00.5Z'])
    assert (t.tolist(), bad, why) == ([_ns('2024-01-01 10:00:00'),
                                       _ns('2024-01-01 10:00:00.500')], None, None)
    # a first cell that is no date-time: row by row, named at 0
    assert _datetimes_ns(['noon', '2024-01-01 10:00:00'])[1:] == (0, None)
    assert _datetimes_ns(np.array([b'2024-01-01 10:00:00', b'2024-01-01 10:00:01']))[
        0].tolist() == [_ns('2024-01-01 10:00:00'), _ns('2024-01-01 10:00:01')]
    assert _datetimes_ns(np.array([1, 2]))[1] == 0   # numbers are not date-times


def test_split_unit_prefers_the_longest_word_and_brackets():
    assert common._split_unit('acc_x (m / s^2)') == ('acc_x', 'm/s^2')
    assert common._split_unit('acc_x(count)') == ('acc_x', 'counts')
    assert common._split_unit('acc x g') == ('acc x', 'g')
    assert common._split_unit('acc_x_raw') == ('acc_x', 'counts')
    assert common._split_unit('raw ') == ('raw', None)


def test_axis_triples_stems_and_separators():
    names = ['acc.x', 'acc.y', 'acc.z', 'gyro-x', 'gyro-y', 'gyro-z', 'accel_x_g', 'accel_y_g',
             'accel_z_g', 'foo_x', 'foo_y', 'foo_z', 'ax2', 'xacc_x', 'xacc_y', 'xacc_z']
    got = list(common._axis_triples(names))
    assert got == [('acc', ('acc.x', 'acc.y', 'acc.z'), None),
                   ('accel', ('accel_x_g', 'accel_y_g', 'accel_z_g'), 'g'),
                   ('xacc', ('xacc_x', 'xacc_y', 'xacc_z'), None)]
    assert list(common._axis_triples(['acc_x', 'acc_y'])) == []
    assert list(common._axis_triples(['X', 'Y', 'Z'])) == [('', ('X', 'Y', 'Z'), None)]


def test_read_input_passes_the_arguments_to_each_reader(tmp_path):
    import argparse
    import pathlib
    parser = argparse.ArgumentParser()
    from accel_selfcal.recordings import add_input_arguments
    add_input_arguments(parser)
    rows = [f'{k * 10},0.01,-0.02,1.0' for k in range(12)]
    path = _file(tmp_path, ['when,a,b,c'] + rows)
    args = parser.parse_args(['--units', 'g', '--columns', 'when,c,b,a', '--time-unit', 'ms'])
    rec = read_input(str(path), args)
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    np.testing.assert_array_equal(rec.raw, np.tile(G[::-1], (12, 1)))
    assert parser.parse_args([]).units is None and parser.parse_args([]).columns is None
    assert parser.parse_args([]).time_unit is None
    arr = np.column_stack([np.arange(12) * 10.0, np.tile(G, (12, 1))])
    np.save(tmp_path / 'a.npy', arr)
    rec = read_input(tmp_path / 'a.npy', parser.parse_args(['--units', 'g', '--time-unit',
                                                            'ms']))
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    np.savez(tmp_path / 'a.npz', when=np.arange(12) * 10, q=np.zeros(12), r=np.zeros(12),
             s=np.ones(12))
    rec = read_input(tmp_path / 'a.npz', parser.parse_args(
        ['--units', 'counts', '--columns', 'when,s,r,q', '--time-unit', 'ms']))
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    assert rec.raw[0].tolist() == [1, 0, 0] and rec.meta['input_units'] == 'counts'
    bag = pathlib.Path(__file__).resolve().parent.parent / 'bags' / 'faults'
    rec = read_input(bag)
    assert rec.meta['input_units'] == 'counts'
    rec = read_input(bag, parser.parse_args(['--units', 'g']))
    assert rec.meta['input_units'] == 'g'
    with pytest.raises(RecordingError) as err:
        read_input(tmp_path / 'a.cwa', parser.parse_args(['--units', 'm/s^2']))
    assert 'no file at' in str(err.value)
    (tmp_path / 'a.cwa').write_bytes(b'x' * 10)
    with pytest.raises(RecordingError) as err:
        read_input(tmp_path / 'a.cwa', parser.parse_args(['--units', 'm/s^2']))
    assert str(err.value).startswith(f"{tmp_path / 'a.cwa'}: Axivity CWA files are read in g")


def _no_numpy_path(*args, **kwargs):
    raise AssertionError('the numpy path was taken')


@pytest.mark.parametrize('kind', ['plain', 'blank', 'quoted', 'crlf', 'labels', 'dated',
                                  'gz', 'semicolon', 'actilife', 'big', 'headerless'])
def test_the_strict_pyarrow_path_takes_well_formed_files(tmp_path, monkeypatch, kind):
    """What pyarrow's strict read is for: every well-formed file is read by it (the numpy
    path is only the fallback), with the numpy path's answer."""
    n = 40
    t = 10_000_000 * np.arange(n)
    xyz = np.round(np.array(G) + 0.001 * np.arange(n)[:, None], 3)
    rows = [f'{k / 100:.2f},{x},{y},{z}' for k, (x, y, z) in enumerate(xyz.tolist())]
    header, name, kwargs = 't_s,ax_g,ay_g,az_g', 'r.csv', {}
    labels = temperature = None
    if kind == 'blank':
        rows = rows[:5] + [''] + rows[5:]
    elif kind == 'quoted':
        rows = [','.join(f'"{c}"' for c in r.split(',')) for r in rows]
    elif kind == 'labels':
        header += ',label,temp'
        rows = [r + f',{"ab"[k % 2]},{20 + k / 4}' for k, r in enumerate(rows)]
        labels = ['ab'[k % 2] for k in range(n)]
        temperature = 20 + np.arange(n) / 4
    elif kind == 'dated':
        header = 'time,ax_g,ay_g,az_g'
        cells = _stamps(n, '2024-02-28 23:59:59.950')
        rows = [c + r[r.index(','):] for c, r in zip(cells, rows)]
        t = np.array([_ns(c) for c in cells])
    elif kind == 'semicolon':
        header = header.replace(',', ';')
        rows = [r.replace(',', ';').replace('.', ',') for r in rows]
    elif kind == 'big':
        header = 't_ns,ax_g,ay_g,az_g'
        base = 1_700_000_000_123_456_789
        rows = [f'{base + v}' + r[r.index(','):] for v, r in zip(t, rows)]
        t = base + t
    elif kind == 'headerless':
        header, kwargs = 'Serial: 1', dict(columns='1,2,3,4', units='g')
    text = header + '\n' + '\n'.join(rows) + '\n'
    if kind == 'crlf':
        text = text.replace('\n', '\r\n')
    path = tmp_path / name
    if kind == 'gz':
        path = tmp_path / 'r.csv.gz'
        path.write_bytes(gzip.compress(text.encode()))
    elif kind == 'actilife':
        path = _actilife(tmp_path / 'r.csv', n=n)
        t, xyz = _START_NS + t, np.tile(G, (n, 1))
    else:
        path.write_text(text)
    monkeypatch.setattr(csvfile, '_numpy_body', _no_numpy_path)
    monkeypatch.setattr(csvfile, '_loadtxt', _no_numpy_path)
    rec = load_csv(path, **kwargs)
    np.testing.assert_array_equal(rec.t_ns, t)
    np.testing.assert_array_equal(rec.raw, xyz)
    assert rec.raw.dtype == np.float64 and rec.t_ns.dtype == np.int64
    if labels is not None:
        assert rec.labels.tolist() == labels
        np.testing.assert_array_equal(rec.temperature, temperature)
    else:
        assert rec.labels is None and rec.temperature is None


def test_the_strict_path_gives_way_where_it_must(tmp_path, monkeypatch):
    """Empty cells, a comment row, a row of another length, a zone, a GENEActiv fraction,
    cells of two widths: pyarrow's read says None and the numpy path answers."""
    calls = []
    real = csvfile._numpy_body

    def spy(*args):
        calls.append(1)
        return real(*args)
    monkeypatch.setattr(csvfile, '_numpy_body', spy)
    rows = _body(12)
    for k, edit in enumerate([lambda r: r[:2] + ['0.02,,-0.02,1.0'] + r[3:],
                              lambda r: r[:4] + ['# note'] + r[4:],
                              lambda r: r[:4] + ['0.04,0.01,-0.02,1.0,7'] + r[5:]]):
        calls.clear()
        rec = load_csv(_file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + edit(list(rows)),
                             name=f'{k}.csv'))
        assert calls == [1] and len(rec) == 12
    for k, cells in enumerate([['2024-01-01 10:00:00.000+01:00',
                                '2024-01-01 10:00:00.010+01:00'],
                               ['2013-05-13 10:51:35:500', '2013-05-13 10:51:35:510'],
                               ['2024-01-01 10:00:00.5', '2024-01-01 10:00:00.51'],
                               [' 2024-01-01 10:00:00.5', ' 2024-01-01 10:00:00.6']]):
        calls.clear()
        body = [f'{c},0.01,-0.02,1.0' for c in cells]
        rec = load_csv(_file(tmp_path, ['time,ax_g,ay_g,az_g'] + body, name=f'd{k}.csv'))
        assert calls == [1], cells
        np.testing.assert_array_equal(rec.t_ns, _datetimes_ns([c.strip() for c in cells])[0])


def test_binary_data_are_looked_for_in_the_first_4096_bytes(tmp_path):
    lines = ['t_s,ax_g,ay_g,az_g'] + _body(12)
    text = ('\n'.join(lines) + '\n').encode()
    pad = b'#' + b'x' * (4096 - len(text) - 2) + b'\n'
    path = tmp_path / 'b.csv'
    path.write_bytes(text + pad + b'\x00\n')   # the NUL is byte 4097: a row, not binary
    assert len(text + pad) == 4096
    assert _refused(path) == (f'{path}: line 15: 1 fields, where the columns read need 4 (the '
                              'header has 4)')
    path.write_bytes(text + pad[:-2] + b'\n\x00\n')   # byte 4096: binary
    assert _refused(path) == _binary_msg(path)


def test_epoch_nanoseconds_in_a_later_column_of_a_semicolon_file_read_by_pyarrow(
        tmp_path, monkeypatch):
    """The exact int64 read (past float64's 53 bits) is pyarrow's own, with the file's
    delimiter and the time's column, not the numpy fallback's."""
    base = 1_700_000_000_123_456_789
    rows = [f'{k};{base + k * 10_000_000};0.01;-0.02;1.0' for k in range(12)]
    path = _file(tmp_path, ['n;t_ns;ax_g;ay_g;az_g'] + rows)
    got = csvfile._arrow_int_column(path, 0, ';', 1)
    assert got.dtype == np.int64 and got.tolist() == [base + k * 10_000_000 for k in range(12)]
    monkeypatch.setattr(csvfile, '_loadtxt', _no_numpy_path)
    rec = load_csv(path)
    np.testing.assert_array_equal(rec.t_ns, base + 10_000_000 * np.arange(12))
    assert csvfile._arrow_int_column(path, 0, ';', 2) is None   # 0.01: no int
    assert csvfile._arrow_int_column(tmp_path / 'none.csv', 0, ';', 1) is None


def test_headerless_delimiter_with_the_most_fields_wins(tmp_path):
    """Both ',' and ';' split these rows into the fields asked for with a time first; the
    one giving the most fields (';', 5) is taken, and its second field is then no number."""
    rows = [f'{k},1;a,b,c;d;e;f' for k in range(12)]
    path = _file(tmp_path, rows)
    assert _refused(path, columns='1,2,3,4', units='g') == (
        f"{path}: line 1, column 'field 2': 'a,b,c' is not a number")


def test_headerless_candidate_past_the_top_needs_its_run(tmp_path):
    rows = ['Serial', 'Model', 'Site', '1.0,2,3,4', 'note', 'x'] + [
        f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(12)]
    rec = load_csv(_file(tmp_path, rows), columns='1,2,3,4', units='g')
    assert len(rec) == 12 and rec.meta['columns']['first_data_line'] == 7


def test_headerless_run_of_two_rows_judges_its_lead(tmp_path):
    """Two rows at the end of a file are a run; a number above a date-time is preamble."""
    rows = ['1.5,0,0,1', '2024-01-01 00:00:00,0.01,-0.02,1.0']
    rec = load_csv(_file(tmp_path, rows), columns='1,2,3,4', units='g')
    assert rec.meta['columns']['first_data_line'] == 2
    assert rec.t_ns.tolist() == [_ns('2024-01-01 00:00:00')]
    np.testing.assert_array_equal(rec.raw, [G])


def test_fixed_width_parser_alone_at_its_bounds():
    """The one-pass parser by itself (the row-by-row one gives the same answer where it
    declines, so its own bounds are pinned here): years 1678 and 2261 are read; a digit
    position holding '/' (code -1) or ':' (10) is no digit, even where the sum would fit."""
    def codes(cells):
        return np.array(cells, dtype='S').view(np.uint8).reshape(len(cells), -1)
    for cell in ('1678-01-01 00:00:00', '2261-12-31 23:59:59', '2024-12-31 23:59:59.999999999'):
        want = _datetimes_ns([cell + ' '])[0][0]
        assert _fixed_width_ns(codes([cell]), False).tolist() == [want]
    for cell in ('2024-03-01 10:00:0/', '2024-03-01 10:00:0:', '20/4-03-01 10:00:00',
                 '2024-03-01 10:00:00.1/', '2024-03-01 10:00:00.:', '2024-03-01 1/:00:00'):
        assert _fixed_width_ns(codes([cell]), False) is None, cell


def test_actilife_latin1_semicolons_and_a_padded_comment_at_the_end(tmp_path):
    """A European ActiLife export: Latin-1 in its preamble, ';' and decimal commas, and a
    comment line with a leading space at its end: its clock checks read it as it is."""
    path = _actilife(tmp_path / 'r.csv', n=300, tail=[' # end'])
    text = path.read_bytes().decode()
    text = text.replace('Serial Number: TAS1H45190074', 'Ger\xe4t: TAS1H45190074')
    lines = text.split('\r\n')
    body = [';'.join([line.split(',')[0]] + [c.replace('.', ',') for c in line.split(',')[1:]])
            if k >= 10 and not line.startswith(' #') else line for k, line in enumerate(lines)]
    path.write_bytes('\r\n'.join(body).encode('latin-1'))
    rec = read_input(path)
    np.testing.assert_array_equal(rec.t_ns, _START_NS + 10_000_000 * np.arange(300))
    np.testing.assert_array_equal(rec.raw, np.tile(G, (300, 1)))
    assert actigraph._last_row(path, ';', 'latin-1', 0) == (
        0, ['8/18/2023 09:06:02.990', '0,010', '-0,020', '1,000'])


def test_the_one_pass_date_time_parser_is_taken_for_cells_of_one_width(monkeypatch):
    """Cells of one width, with no zone or a Z on each, are parsed in one pass; the row
    by row parser (strptime) is not reached."""
    from accel_selfcal.recordings import datetimes

    class _NoStrptime:
        class datetime:
            @staticmethod
            def strptime(*args):
                raise AssertionError('the row-by-row parser was taken')
    monkeypatch.setattr(datetimes, 'datetime', _NoStrptime)
    for cells in (['2024-03-01T10:00:00Z', '2024-03-01T10:00:01Z'],
                  ['2024-03-01 10:00:00.125', '2024-03-01 10:00:00.250'],
                  ['2024-03-01 10:00:00.125Z', '2024-03-01 10:00:00.250Z']):
        t, bad, why = _datetimes_ns(np.array(cells, dtype='S'))
        assert (t.tolist(), bad, why) == ([_ns(c) for c in cells], None, None)


def test_actilife_last_stamp_counted_back_past_empty_rows(tmp_path):
    """Rows missing inside, then a row of empty cells after the last stamp: the last stamp
    is row n - 1 - 1, and it is 0.1 s late."""
    _refused_late(_ten_rows_missing(tmp_path / 'gap.csv', tail=[',,,']))


def test_actilife_stamp_tolerance_to_the_nanosecond(tmp_path):
    """Half a period and a millisecond, exactly: 6 ms at 100 Hz is in, 6 ms + 1 ns out."""
    for frac, ok in (('006000000', True), ('006000001', False), ('993999999', False)):
        path = _actilife(tmp_path / f'r{frac}.csv.gz', n=300)
        data = gzip.decompress(path.read_bytes()).replace(
            b'8/18/2023 09:06:00.000,', b'8/18/2023 09:06:0' + (
                b'0.' if frac[0] == '0' else b'0.') + frac.encode() + b',', 1)
        if frac[0] == '9':   # before the start: 09:05:59.993999999 is 6 ms + 1 ns early
            data = data.replace(b'8/18/2023 09:06:00.993999999,', b'8/18/2023 09:05:59.'
                                + frac.encode() + b',', 1)
        path.write_bytes(gzip.compress(data))
        if ok:
            assert read_input(path).t_ns[0] == _START_NS
        else:
            with pytest.raises(RecordingError, match='row 1 is stamped'):
                read_input(path)


def test_actilife_without_stamps_in_a_long_file_reads(tmp_path):
    """A Timestamp column left empty: nothing to check at either end (the tail holds no
    stamped row), the preamble's clock gives the times."""
    path = _actilife(tmp_path / 'r.csv', n=4000)
    text = path.read_bytes().decode().split('\r\n')
    text = text[:11] + [',' + line.split(',', 1)[1] for line in text[11:] if line] + ['']
    path.write_bytes('\r\n'.join(text).encode())
    rec = read_input(path)
    np.testing.assert_array_equal(rec.t_ns, _START_NS + 10_000_000 * np.arange(4000))


def test_actilife_rate_below_one_hertz_is_a_rate(tmp_path):
    path = _actilife(tmp_path / 'r.csv', rate=100, n=20, stamped=False)
    path.write_text(path.read_text().replace('at 100 Hz', 'at 0.5 Hz'))
    rec = read_input(path)
    np.testing.assert_array_equal(rec.t_ns, _START_NS + 2 * S * np.arange(20))


def test_input_arguments_as_the_command_line_shows_them():
    """--units, --columns and --time-unit: their choices, defaults and help, as --help
    prints them (what a user reads to give them)."""
    import argparse
    from accel_selfcal.recordings import add_input_arguments
    parser = argparse.ArgumentParser()
    add_input_arguments(parser)
    got = {a.dest: (a.option_strings, a.choices, a.default, a.metavar, a.help)
           for a in parser._actions if a.dest != 'help'}
    assert got == {
        'units': (['--units'], ('counts', 'g', 'm/s^2'), None, None,
                  'unit of the acceleration in a CSV or NumPy input (default: from the header; '
                  'bags: counts)'),
        'columns': (['--columns'], None, None, 'T,X,Y,Z',
                    'CSV/npz column names of time and the three axes (default: found in the '
                    'header); for a CSV without a header, their 1-based field positions '
                    '(1,2,3,4), with --units'),
        'time_unit': (['--time-unit'], ['ms', 'ns', 's', 'us'], None, None,
                      'unit of the time column of a CSV or NumPy input (default: from its '
                      'name, e.g. t_ms; else s, or ns for integer .npy times)')}
    with pytest.raises(SystemExit):
        parser.parse_args(['--units', 'furlong'])
    with pytest.raises(SystemExit):
        parser.parse_args(['--time-unit', 'h'])


def test_overflow_is_judged_at_both_ends_exactly():
    """Times past 2**63 ns at either end are refused (the ends, as the times increase);
    exactly 2**63 is already past."""
    def rec(t, scale=S):
        return common._recording('p', np.array(t), np.zeros((len(t), 3)), scale, 'counts',
                                 None, 'x', {'time': 't'})
    for t in ([9223372036.83, 9223372036.84, 9223372036.85, 9223372036.86],
              [-9223372036.86, -9223372036.85, -9223372036.84, -9223372036.83]):
        with pytest.raises(RecordingError, match='overflow 64-bit nanoseconds'):
            rec(t)
    with pytest.raises(RecordingError, match='overflow 64-bit nanoseconds'):
        rec([2.0 ** 63 - 2e7, 2.0 ** 63 - 1e7, 2.0 ** 63], scale=1)
    assert rec([9223372036.83, 9223372036.84]).t_ns[-1] == round(9223372036.84 * S)


def test_the_unit_check_reads_every_row_of_a_short_recording():
    raw = np.tile([0.0, 0.0, 1.0], (12, 1))
    raw[1::2] = [0.0, 0.0, 9.8]   # half the rows at 9.8: the median |a| 5.4, which is m/s^2
    with pytest.raises(RecordingError, match=r'the median \|a\| is 5.4, which is m/s\^2'):
        common._check_unit('p', raw, 'g')


def test_axis_stems_lose_every_separator():
    assert list(common._axis_triples(['a__x', 'a__y', 'a__z'])) == [
        ('a', ('a__x', 'a__y', 'a__z'), None)]
    assert list(common._axis_triples(['acc-.x', 'acc-.y', 'acc-.z'])) == [
        ('acc', ('acc-.x', 'acc-.y', 'acc-.z'), None)]


def test_read_input_dispatch_for_parquet_directories_and_progress(tmp_path, capsys):
    import argparse
    import pyarrow as pa
    import pyarrow.parquet as pq
    from accel_selfcal.recordings import add_input_arguments
    parser = argparse.ArgumentParser()
    add_input_arguments(parser)
    pq.write_table(pa.table({'when': np.arange(12) * 10, 'a': np.zeros(12), 'b': np.zeros(12),
                             'c': np.ones(12)}), tmp_path / 'r.parquet')
    rec = read_input(tmp_path / 'r.parquet', parser.parse_args(
        ['--units', 'g', '--columns', 'when,c,b,a', '--time-unit', 'ms']))
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(12))
    assert rec.raw[0].tolist() == [1.0, 0.0, 0.0] and rec.meta['input_units'] == 'g'
    assert input_kind('walk.csv.npy') == 'npy' and input_kind('walk.txt.parquet') == 'parquet'
    # a directory is a bag, whatever its name
    (tmp_path / 'd.csv').mkdir()
    with pytest.raises(ValueError) as err:
        read_input(tmp_path / 'd.csv')
    assert 'no file at' not in str(err.value)
    # the progress bar is asked for, or not
    path = _file(tmp_path, ['t_s,ax_g,ay_g,az_g'] + _body(12))
    capsys.readouterr()
    read_input(path, progress=False)
    assert capsys.readouterr().err == ''
    read_input(path, progress=True)
    assert capsys.readouterr().err != ''


def test_numpy_inputs_name_their_path_unit_and_labels(tmp_path):
    t = np.array([0.0, 10.0, 10.0, 30.0])
    np.save(tmp_path / 'a.npy', np.column_stack([t, np.zeros((4, 3))]))
    with pytest.raises(RecordingError) as err:
        load_npy(tmp_path / 'a.npy', 'g')
    assert str(err.value) == (f"{tmp_path / 'a.npy'}: times must increase: sample 3 repeated "
                              '(10.0 after 10.0)')
    np.save(tmp_path / 'b.npy', np.column_stack([10.0 * np.arange(4), np.zeros((4, 3))]))
    with pytest.raises(RecordingError, match=r"b.npy: times in 'column 0 \(s\)' read as s"):
        load_npy(tmp_path / 'b.npy', 'g')
    with pytest.raises(RecordingError, match=r"b.npy: times in 'column 0 \(s\)' named as s"):
        load_npy(tmp_path / 'b.npy', 'g', 's')
    np.savez(tmp_path / 'c.npz', t_s=10.0 * np.arange(4), ax=np.zeros(4), ay=np.zeros(4),
             az=np.ones(4), label=np.array(list('abcd')))
    with pytest.raises(RecordingError) as err:
        load_npz(tmp_path / 'c.npz')
    assert str(err.value) == (f"{tmp_path / 'c.npz'}: the unit of ax, ay, az is not in the "
                              'header: give --units (counts | g | m/s^2)')
    with pytest.raises(RecordingError, match=r"c.npz: times in 't_s' named as s"):
        load_npz(tmp_path / 'c.npz', 'g')
    np.savez(tmp_path / 'd.npz', t=0.01 * np.arange(4), ax=np.zeros(4), ay=np.zeros(4),
             az=np.ones(4), label=np.array(list('abcd')))
    assert load_npz(tmp_path / 'd.npz', 'g').labels.tolist() == list('abcd')
    np.savez(tmp_path / 'e.npz', t=0.01 * np.arange(4), ax=np.zeros(4))
    with pytest.raises(RecordingError) as err:
        load_npz(tmp_path / 'e.npz', 'g')
    assert str(err.value).startswith(f"{tmp_path / 'e.npz'}: missing columns:")
    np.savez(tmp_path / 'f.npz', t=np.array([0.0, 0.0]), ax=np.zeros(2), ay=np.zeros(2),
             az=np.ones(2))
    with pytest.raises(RecordingError) as err:
        load_npz(tmp_path / 'f.npz', 'g')
    assert str(err.value).startswith(f"{tmp_path / 'f.npz'}: times must increase")


# -- what a reader probe found (2026-12-25): units and clocks misread without a word ----------
def test_milliseconds_at_500_hz_in_an_unnamed_column_are_not_read_as_seconds(tmp_path):
    rows = [f'{2 * k},0.01,-0.02,1.0' for k in range(40)]
    path = _file(tmp_path, ['time,x,y,z'] + rows)
    assert _refused(path, 'g') == (
        f"{path}: times in 'time' read as s (their unit is not named) give 0.5 Hz, outside "
        'the 5-5000 Hz body-worn accelerometers record at; as ms they give 500 Hz: give '
        '--time-unit ms (or --time-unit s if 0.5 Hz is right)')
    assert load_csv(path, 'g', time_unit='ms').rate_hz == 500.0
    assert load_csv(path, 'g', time_unit='s').rate_hz == 0.5   # said: taken as said


def test_microseconds_in_integer_parquet_and_npy_times_are_not_read_as_ns(tmp_path):
    pa = pytest.importorskip('pyarrow')
    import pyarrow.parquet as pq
    from accel_selfcal.recordings import load_npy, load_parquet
    t = np.arange(40, dtype=np.int64) * 10_000   # us, 100 Hz
    pq.write_table(pa.table({'time': t, 'x': np.zeros(40), 'y': np.zeros(40),
                             'z': np.ones(40)}), tmp_path / 'u.parquet')
    with pytest.raises(RecordingError, match=r"read as ns \(their unit is not named\) give "
                                             r'1e\+05 Hz.*as us they give 100 Hz: give '
                                             '--time-unit us'):
        load_parquet(tmp_path / 'u.parquet', 'g')
    assert load_parquet(tmp_path / 'u.parquet', 'g', time_unit='us').rate_hz == 100.0
    np.save(tmp_path / 'u.npy', np.column_stack([t, np.zeros((40, 2)), np.ones(40)]
                                                ).astype(np.int64))
    with pytest.raises(RecordingError, match='give --time-unit us'):
        load_npy(tmp_path / 'u.npy', 'counts')


def test_whole_epoch_milliseconds_in_a_csv_are_exact_nanoseconds(tmp_path):
    start = 1_714_521_600_000
    rows = [f'{start + k},0.01,-0.02,1.0' for k in range(3000)]
    rec = load_csv(_file(tmp_path, ['timestamp,x,y,z'] + rows), 'g', time_unit='ms')
    assert rec.rate_hz == 1000.0
    np.testing.assert_array_equal(rec.t_ns, (start + np.arange(3000)) * 1_000_000)


def test_a_header_naming_mg_and_values_in_mg_are_said_to_be_mg(tmp_path):
    rows = [f'{k / 100:.2f},10,-20,1000' for k in range(40)]
    path = _file(tmp_path, ['t_s,acc_x [mg],acc_y [mg],acc_z [mg]'] + rows)
    assert 'names the unit \'mg\'' in _refused(path)
    assert 'divide by 1000 for g' in _refused(path, 'g')   # given g, the values are not


def test_a_header_repeated_in_the_body_is_named_as_such(tmp_path):
    rows = [f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(40)]
    path = _file(tmp_path, ['t_s,ax,ay,az'] + rows[:20] + ['t_s,ax,ay,az'] + rows[20:])
    assert _refused(path, 'g') == (f'{path}: line 22 repeats the header: two files joined? '
                                   'remove the line (and check the times go on across it)')


@pytest.mark.parametrize('word', ['NA', 'null', 'N/A', '#N/A', '-'])
def test_another_tools_missing_value_gets_a_hint(tmp_path, word):
    rows = [f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(40)]
    rows[5] = f'0.05,{word},-0.02,1.0'
    path = _file(tmp_path, ['t_s,ax,ay,az'] + rows)
    assert _refused(path, 'g') == (f"{path}: line 7, column 'ax': {word!r} is not a number "
                                   '(a missing value is an empty cell or nan)')
    rows[5] = '0.05,abc,-0.02,1.0'
    assert _refused(_file(tmp_path, ['t_s,ax,ay,az'] + rows, name='b.csv'), 'g').endswith(
        "'abc' is not a number")


# -- read_input's dispatch: what each reader is handed -------------------------------------------
def test_read_input_hands_each_reader_its_options_and_the_bar(tmp_path, monkeypatch):
    import argparse
    import accel_selfcal.bag
    import accel_selfcal.recordings as recordings
    seen = {}

    def spy(name):
        def reader(path, *args, **kwargs):
            seen[name] = (args, kwargs)
            return 'REC'
        return reader
    monkeypatch.setattr(recordings, 'load_device', spy('device'))
    monkeypatch.setattr(accel_selfcal.bag, 'read_recording', spy('bag'))
    (tmp_path / 'a.cwa').write_bytes(b'x')
    args = argparse.Namespace(units=None, columns='1,2,3,4', time_unit='ms')
    assert read_input(tmp_path / 'a.cwa', args, progress=True) == 'REC'
    assert seen['device'] == ((None,), {'progress': True, 'columns': '1,2,3,4',
                                        'time_unit': 'ms'})
    (tmp_path / 'b.mcap').write_bytes(b'x')   # a bare .mcap: a bag, though no folder
    assert read_input(tmp_path / 'b.mcap', progress=False) == 'REC'
    assert seen['bag'] == ((), {'progress': False})


def test_read_input_keeps_a_sensor_profile_choice_in_meta_where_given(tmp_path):
    import argparse
    path = _file(tmp_path, ['t,x_g,y_g,z_g'] + _body())
    chosen = argparse.Namespace(units=None, columns=None, time_unit=None,
                                sensor_profile='my_imu', sensors_file='/x/mine.yaml')
    rec = read_input(path, chosen)
    assert (rec.meta['sensor_profile'], rec.meta['sensors_file']) == ('my_imu', '/x/mine.yaml')
    only = argparse.Namespace(units=None, columns=None, time_unit=None,
                              sensor_profile='my_imu', sensors_file='')
    meta = read_input(path, only).meta
    assert meta['sensor_profile'] == 'my_imu' and 'sensors_file' not in meta
    for args in (None, argparse.Namespace(units=None, columns=None, time_unit=None)):
        meta = read_input(path, args).meta
        assert 'sensor_profile' not in meta and 'sensors_file' not in meta


@pytest.mark.parametrize('name', ['r.csv', 'r.csv.gz'])
def test_actilife_trailing_empty_rows_are_counted_back_in_a_gz_too(tmp_path, name):
    path = _actilife(tmp_path / name, n=300, tail=['# end', ',,,', ',,,', ''])
    rec = read_input(path)
    assert len(rec) == 302   # the ,,, rows are rows (of missing values) after the last stamp
    np.testing.assert_array_equal(rec.t_ns, _START_NS + 10_000_000 * np.arange(302))
