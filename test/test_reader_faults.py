"""The reader's faults of issue 26 (items 1, 7, 9): each a clear exit 2, never a crash.

Each case runs the command line in a subprocess, as a user would: a segfault or a
traceback is then seen as what it is (exit 139 or 1), not swallowed by the test.
"""
import json
import struct
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from accel_selfcal.recordings import RecordingError, read_input


def _calibrate(path, *extra):
    proc = subprocess.run([sys.executable, '-m', 'accel_selfcal', 'calibrate', str(path),
                           '--method', 'gravity', '--json', *extra],
                          capture_output=True, text=True, timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


def _assert_refused(path, words, *extra):
    code, out, err = _calibrate(path, *extra)
    assert code == 2, (code, err[-2000:])
    assert 'Traceback' not in err
    assert err.strip().count('\n') == 0, err   # one line
    body = json.loads(out)
    assert body['exit_code'] == 2
    for word in words:
        assert word in body['error'], body['error']
    return body['error']


def _dated_rows(n, start='2024-02-28 10:00:00'):
    base = np.datetime64(start.replace(' ', 'T'), 'ms')
    return [str(base + np.timedelta64(10 * i, 'ms')).replace('T', ' ') for i in range(n)]


@pytest.mark.parametrize('cell', ['2024-02-30 10:08:20.000', '2024-13-01 10:08:20.000',
                                  '2023-02-29 10:08:20.000', '2024-02-28 25:08:20.000'])
def test_26_1_impossible_date_among_good_rows_is_exit_2(tmp_path, cell):
    """numpy 2.4's bytes -> datetime64 cast segfaulted on such a cell in a long column."""
    times = _dated_rows(1000)
    rows = [f'{t},0.0,0.0,1.0' for t in times]
    rows.insert(500, f'{cell},0.0,0.0,1.0')
    path = tmp_path / 'baddate.csv'
    path.write_text('t,ax,ay,az\n' + '\n'.join(rows) + '\n')
    error = _assert_refused(path, ['line 502', repr(cell)], '--units', 'g')
    assert 'ISO-8601' in error


def test_26_1_good_dates_still_read_exactly(tmp_path):
    """The one-pass date parser gives numpy's answer on valid cells (leap day included)."""
    times = _dated_rows(3000, '2024-02-28 23:59:00')   # over 29 February
    path = tmp_path / 'good.csv'
    path.write_text('t,ax,ay,az\n' + ''.join(f'{t},0.0,0.0,1.0\n' for t in times))
    rec = read_input(path, _Args(units='g'))
    expected = np.array([np.datetime64(t.replace(' ', 'T'), 'ns') for t in times]).astype(
        np.int64)
    np.testing.assert_array_equal(rec.t_ns, expected)


@pytest.mark.parametrize('where', ['header', 'headerless', 'label'])
def test_26_7_field_over_128_kib_is_exit_2(tmp_path, where):
    big = 'x' * 200_000
    path = tmp_path / f'{where}.csv'
    good = ''.join(f'{0.01 * i:.2f},0,0,1\n' for i in range(1, 200))
    extra = ['--units', 'g']
    if where == 'header':    # in the header search: a preamble line
        path.write_text(f'# {big}\n"{big}",b\nt,ax,ay,az\n' + good)
    elif where == 'headerless':
        path.write_text(f'"{big}",1,2\n' + good)
        extra += ['--columns', '1,2,3,4']
    else:   # the label column, read by the csv module (a comment row: the numpy path)
        body = ''.join(f'{0.01 * i:.2f},0,0,1,still\n' for i in range(1, 100))
        path.write_text('t,ax,ay,az,label\n# a note\n' + body + f'1.00,0,0,1,"{big}"\n')
        _assert_refused(path, ['line 102: a field longer than 131072 characters'], *extra)
        # pyarrow's body parser has no field limit: the long label is a label (exit 3: a
        # second of still data supports no fit), never a traceback
        path.write_text('t,ax,ay,az,label\n' + body + f'1.00,0,0,1,"{big}"\n')
        code, out, err = _calibrate(path, *extra)
        assert code == 3 and 'Traceback' not in err, err
        return
    _assert_refused(path, ['a field longer than 131072 characters'], *extra)


def _npy_header(shape, dtype='<f8'):
    header = repr({'descr': dtype, 'fortran_order': False, 'shape': shape}).encode('latin1')
    header += b' ' * ((64 - (10 + len(header) + 1) % 64) % 64) + b'\n'
    return b'\x93NUMPY\x01\x00' + struct.pack('<H', len(header)) + header


def test_26_9_crafted_npy_header_is_exit_2_before_allocating(tmp_path):
    path = tmp_path / 'huge.npy'
    path.write_bytes(_npy_header((100_000_000_000, 4)) + b'\x00' * 64)
    _assert_refused(path, ['(100000000000, 4)', 'holds 64 bytes'], '--units', 'g')


def test_26_9_crafted_npz_member_is_exit_2(tmp_path):
    path = tmp_path / 'huge.npz'
    with zipfile.ZipFile(path, 'w') as archive:
        archive.writestr('acc.npy', _npy_header((100_000_000_000, 3)) + b'\x00' * 64)
        archive.writestr('t.npy', _npy_header((100_000_000_000,)) + b'\x00' * 64)
    _assert_refused(path, ['100000000000'], '--units', 'g')


def test_a_good_npy_still_reads_memory_mapped(tmp_path):
    t = np.arange(500) * 0.01
    arr = np.column_stack([t, np.zeros(500), np.zeros(500), np.ones(500)])
    np.save(tmp_path / 'ok.npy', arr)
    rec = read_input(tmp_path / 'ok.npy', _Args(units='g'))
    np.testing.assert_array_equal(rec.raw, arr[:, 1:])
    with pytest.raises(RecordingError, match='holds'):
        (tmp_path / 'cut.npy').write_bytes((tmp_path / 'ok.npy').read_bytes()[:1000])
        read_input(tmp_path / 'cut.npy', _Args(units='g'))


class _Args:
    def __init__(self, units=None, columns=None, time_unit=None):
        self.units, self.columns, self.time_unit = units, columns, time_unit


def test_npy_header_cut_short_is_exit_2_with_one_reason(tmp_path):
    """A .npy whose header dict lost its closing brace (numpy: tokenize.TokenError).

    Found by the fuzz harness (issue 26): it was a traceback, exit 1.
    """
    good = tmp_path / 'good.npy'
    np.save(good, np.zeros((10, 4)))
    data = bytearray(good.read_bytes())
    end = data.index(b'}')
    data[end] = ord(' ')
    bad = tmp_path / 'bad.npy'
    bad.write_bytes(bytes(data))
    proc = subprocess.run([sys.executable, '-m', 'accel_selfcal', 'calibrate', str(bad),
                           '--units', 'counts', '--method', 'gietzelt2008'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'not a NumPy array file' in lines[0]
    assert lines[0].count('not a NumPy array file') == 1
