"""``calibrate IN.parquet --method gravity --apply OUT`` in passes: the whole read's answers.

Each case runs the command twice in this process, streamed (the default for such a file)
and with :func:`accel_selfcal.streamed.open_streamed` turned off (the whole read), and
compares the exit code, the JSON and the written file byte for byte. ``signal_out.CHUNK``
is made small, so blocks cross row groups and the still-error windows cross blocks.
"""
import contextlib
import gzip
import io
import json

import numpy as np
import pytest

from accel_selfcal import signal_out, streamed
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.recordings import parquetfile

pa = pytest.importorskip('pyarrow')
pq = pytest.importorskip('pyarrow.parquet')

RATE = 100.0
POSES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1],
                  [0.6, 0.8, 0], [0, -0.6, 0.8]], float)
TRUE = CalibrationMap(offset=[0.03, -0.02, 0.05], sensitivity=[1.04, 0.97, 1.02])
PER_POSE = 2500          # 25 s still, then 5 s moving
T0 = 1_700_000_000_000_000_000


def _samples(seed=3):
    rng = np.random.default_rng(seed)
    parts = []
    for pose in POSES:
        parts.append(pose + rng.normal(0, 0.002, (PER_POSE, 3)))
        parts.append(pose + rng.normal(0, 0.3, (500, 3)))
    return TRUE.inverse(np.concatenate(parts))


def _write(path, raw, t_ns=None, group=1700, extra=None, time=None):
    n = raw.shape[0]
    t_ns = T0 + np.arange(n, dtype=np.int64) * 10_000_000 if t_ns is None else t_ns
    cols = {'time': pa.array(t_ns, pa.timestamp('ns')) if time is None else time,
            'ax_g': raw[:, 0], 'ay_g': raw[:, 1], 'az_g': raw[:, 2], **(extra or {})}
    pq.write_table(pa.table(cols), path, row_group_size=group)
    return path


def _run(argv, monkeypatch, whole=False):
    from accel_selfcal import cli
    with monkeypatch.context() as m:
        if whole:
            m.setattr(streamed, 'open_streamed', lambda args: None)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(['calibrate', *map(str, argv), '--json'])
    return code, json.loads(out.getvalue())


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(signal_out, 'CHUNK', 1024)   # (not a multiple of the 1000-row window)


class _Passes:
    """Counts the passes over the samples (``ParquetPasses.chunks`` calls)."""

    def __init__(self, monkeypatch):
        self.count = 0
        real = parquetfile.ParquetPasses.chunks
        spy = self

        def chunks(passes):
            spy.count += 1
            return real(passes)
        monkeypatch.setattr(parquetfile.ParquetPasses, 'chunks', chunks)


def _same_both_ways(tmp_path, monkeypatch, src, *opts, out_name='out.parquet'):
    """Run streamed and whole; assert the same exit, JSON and file; return (code, body)."""
    outs = []
    results = []
    for whole in (False, True):
        out = tmp_path / f'{"whole" if whole else "streamed"}-{out_name}'
        code, body = _run([src, '--method', 'gravity', *opts, '--apply', out], monkeypatch,
                          whole=whole)
        if code == 0:
            assert body['apply'].pop('path') == str(out)
        outs.append(out)
        results.append((code, body))
    assert results[0] == results[1]
    if results[0][0] == 0:   # (gzip's header names the file and its time: the text then)
        read = gzip.decompress if out_name.endswith('.gz') else bytes
        assert read(outs[0].read_bytes()) == read(outs[1].read_bytes())
    else:
        assert not outs[0].exists() and not outs[1].exists()
    return results[0]


@pytest.mark.parametrize('out_name', ['out.parquet', 'out.csv.gz'])
def test_a_regular_recording_gives_the_whole_reads_json_and_file(
        tmp_path, monkeypatch, small_chunks, out_name):
    src = _write(tmp_path / 'rec.parquet', _samples())
    spy = _Passes(monkeypatch)
    code, body = _same_both_ways(tmp_path, monkeypatch, src, out_name=out_name)
    assert code == 0
    assert spy.count == 2   # streamed: the fit's pass, the write's pass; none for the whole
    assert body['samples'] == body['used_samples'] == 8 * 3000
    assert body['still_windows'] > 10 and body['error_after_mg'] < body['error_before_mg']
    assert body['rate_hz'] == RATE and body['window_size'] == 200


def test_the_streamed_run_never_reads_the_file_whole(tmp_path, monkeypatch):
    src = _write(tmp_path / 'rec.parquet', _samples())

    def whole(*args, **kw):
        raise AssertionError('read whole')
    monkeypatch.setattr(parquetfile, 'load_parquet', whole)
    monkeypatch.setattr('accel_selfcal.recordings.load_parquet', whole)
    code, body = _run([src, '--method', 'gravity', '--apply', tmp_path / 'o.parquet'],
                      monkeypatch)
    assert code == 0 and body['apply']['samples'] == 8 * 3000


def test_non_finite_rows_are_left_out_as_the_whole_read_leaves_them(tmp_path, monkeypatch,
                                                                    small_chunks):
    raw = _samples()
    raw[[5, 1023, 1024, 5000, 9999], 1] = np.nan
    raw[7000, 2] = np.inf
    src = _write(tmp_path / 'rec.parquet', raw)
    code, body = _same_both_ways(tmp_path, monkeypatch, src)
    assert code == 0 and body['used_samples'] == 8 * 3000 - 6


def test_a_clock_whose_first_row_group_runs_at_another_rate_is_scanned_again(
        tmp_path, monkeypatch, small_chunks):
    raw = _samples()
    steps = np.full(raw.shape[0] - 1, 10_000_000, np.int64)
    steps[:1699] = 20_000_000        # the first row group at 50 Hz, the rest at 100 Hz
    t_ns = T0 + np.concatenate([[0], np.cumsum(steps)])
    src = _write(tmp_path / 'rec.parquet', raw, t_ns=t_ns)
    spy = _Passes(monkeypatch)
    code, body = _same_both_ways(tmp_path, monkeypatch, src)
    assert code == 0 and body['rate_hz'] == RATE and body['window_size'] == 200
    assert spy.count == 3   # scanned at 50 Hz's window, again at 100 Hz's, then written
    spy.count = 0
    code, body = _same_both_ways(tmp_path, monkeypatch, src, '--window-size', '50',
                                 '--threshold', '0.1')
    assert code == 0 and body['window_size'] == 50 and spy.count == 2   # no default taken


@pytest.mark.parametrize('case, code, words', [
    ('back', 2, 'times must increase: sample 3001 goes back'),
    ('ms2', 2, 'which is m/s^2, not g'),
    ('nan', 3, 'no finite raw sample'),
    ('null', 2, 'sample 4001: the time is not finite'),   # streamed gives way to the whole read
])
def test_a_bad_file_is_the_whole_reads_error(tmp_path, monkeypatch, case, code, words):
    raw, t_ns, time = _samples(), None, None
    if case == 'back':
        t_ns = T0 + np.arange(raw.shape[0], dtype=np.int64) * 10_000_000
        t_ns[3000] = t_ns[2998]
    elif case == 'ms2':
        raw = raw * 9.80665
    elif case == 'nan':
        raw = np.full_like(raw, np.nan)
    else:
        ts = T0 + np.arange(raw.shape[0], dtype=np.int64) * 10_000_000
        time = pa.array([None if i == 4000 else v for i, v in enumerate(ts.tolist())],
                        pa.timestamp('ns'))
    src = _write(tmp_path / 'bad.parquet', raw, t_ns=t_ns, time=time)
    got, body = _same_both_ways(tmp_path, monkeypatch, src)
    assert got == code and words in body['error'], body


@pytest.mark.parametrize('kind', ['temperature', 'counts', 'float32 time', 'mcap', 'rotational'])
def test_what_the_passes_do_not_take_is_read_whole(tmp_path, monkeypatch, kind):
    raw = _samples()
    extra, time, opts, out = None, None, ['--method', 'gravity'], tmp_path / 'o.parquet'
    if kind == 'temperature':
        extra = {'temperature': np.linspace(20, 30, raw.shape[0])}
    elif kind == 'counts':
        opts += ['--units', 'counts']
        raw = np.round(raw * 20 + 128)
    elif kind == 'float32 time':
        time = pa.array(np.arange(raw.shape[0], dtype=np.float32) * 0.01)
    elif kind == 'mcap':
        out = tmp_path / 'o.mcap'
    else:
        opts = ['--method', 'rotational']
    src = _write(tmp_path / 'rec.parquet', raw, extra=extra, time=time)

    class Args:
        bag, apply, units, columns, time_unit = src, out, None, None, None
        method = opts[1]
    if kind == 'counts':
        Args.units = 'counts'
    assert streamed.open_streamed(Args) is None


def test_regroup_hands_on_every_row_in_order_in_blocks_of_its_size():
    rng = np.random.default_rng(0)
    rows = rng.normal(size=(10_007, 3))
    for size in (1, 7, 1000, 4096, 20_000):
        cut = np.sort(rng.choice(np.arange(1, rows.shape[0]), 40, replace=False))
        regroup = streamed.Regroup(size)
        got = []
        for part in np.split(rows, cut):
            for block in regroup.push(part):
                got.append(block.copy())
        got += [block.copy() for block in regroup.rest()]
        assert all(b.shape[0] == size for b in got[:-1]) and 0 < got[-1].shape[0] <= size
        np.testing.assert_array_equal(np.concatenate(got), rows)
        assert list(regroup.rest()) == []
    # a block inside one chunk is a view of it, not a copy
    regroup = streamed.Regroup(4)
    whole = np.arange(24.0).reshape(8, 3)
    blocks = list(regroup.push(whole))
    assert len(blocks) == 2 and all(np.shares_memory(b, whole) for b in blocks)


def test_a_damaged_row_group_is_a_read_error_naming_the_file(tmp_path, monkeypatch):
    src = _write(tmp_path / 'rec.parquet', _samples())
    real = pq.ParquetFile.read_row_group

    def broken(self, i, *args, **kw):
        if i == 3:
            raise OSError('Corrupt snappy compressed data.')
        return real(self, i, *args, **kw)
    monkeypatch.setattr(pq.ParquetFile, 'read_row_group', broken)
    code, body = _same_both_ways(tmp_path, monkeypatch, src)
    assert code == 2 and body['error'].endswith(
        f'{src}: cannot read: Corrupt snappy compressed data.')
