"""signal_out by value: every output format's name and file (each compression read back),
OUT's checks, the chunks, the write thread, the calibrated values, the MCAP bag, and the
error before and after against a plain reference (from its mutation run's survivors)."""
import errno
import json
import os
import threading

import numpy as np
import pytest

from accel_selfcal import signal_out as so
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.types import Recording

pa = pytest.importorskip('pyarrow')

BEFORE = CalibrationMap([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
AFTER = CalibrationMap([0.03, -0.02, 0.05], [1.04, 0.97, 1.02])
POSES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


def _rec(n=1200, temperature=False, rate=100.0, seed=3, frame=None):
    rng = np.random.default_rng(seed)
    g = np.repeat(POSES, -(-n // 6), axis=0)[:n] + rng.normal(0, 0.004, (n, 3))
    raw = AFTER.inverse(g)
    t = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * int(1e9 / rate)
    temp = 20.0 + np.arange(n) / n if temperature else None
    meta = {'input_units': 'g'}
    if frame:
        meta['frame_id'] = frame
    return Recording(t_ns=t, raw=raw, rate_hz=rate, meta=meta, temperature=temp)


# -- names ----------------------------------------------------------------------------------------
@pytest.mark.parametrize('name, want', [
    ('a.csv', ('csv', None)), ('a.tsv', ('csv', None)), ('A.CSV.GZ', ('csv', 'gzip')),
    ('a.csv.xz', ('csv', 'xz')), ('a.csv.bz2', ('csv', 'bz2')), ('a.tsv.zst', ('csv', 'zstd')),
    ('a.parquet', ('parquet', None)), ('a.mcap', ('mcap', None)), ('bagdir', ('mcap', None)),
])
def test_a_names_format_and_compression(name, want):
    assert so.output_format(name) == want


@pytest.mark.parametrize('name', ['a.xlsx', 'a.parquet.gz', 'a.gz', 'a.mcap.xz', 'a.json'])
def test_a_name_of_no_format_is_refused(name):
    with pytest.raises(so.OutputError, match=rf'--apply {name}: name a \.csv'):
        so.output_format(name)


def test_out_checked_before_any_read(tmp_path):
    (tmp_path / 'x.csv').mkdir()   # a folder under a file's name
    with pytest.raises(so.OutputError, match='exists already; not overwriting'):
        so.check_target(tmp_path / 'x.csv')
    (tmp_path / 'b.mcap').write_bytes(b'')   # an existing bag file
    with pytest.raises(so.OutputError, match='exists already'):
        so.check_target(tmp_path / 'b.mcap')
    (tmp_path / 'old.csv').write_text('x')   # an existing CSV: replaced
    assert so.check_target(tmp_path / 'old.csv') == ('csv', None)
    assert so.check_target(tmp_path / 'new.parquet', [tmp_path / 'in.csv']) == ('parquet', None)
    with pytest.raises(so.OutputError, match='is the input'):
        so.check_target(tmp_path / 'old.csv', [tmp_path / 'in.csv', tmp_path / 'old.csv'])


def test_same_path_by_the_file_or_by_its_name(tmp_path, monkeypatch):
    a = tmp_path / 'a.csv'
    a.write_text('x')
    os.link(a, tmp_path / 'hard.csv')
    assert so.same_path(a, tmp_path / 'hard.csv')                  # one file, two names
    assert not so.same_path(a, tmp_path / 'missing.csv')          # one there, one not
    assert so.same_path(tmp_path / 'n.csv', tmp_path / 'x' / '..' / 'n.csv')   # none there
    assert not so.same_path(tmp_path / 'n.csv', tmp_path / 'm.csv')

    def refused(*args):
        raise OSError(errno.EACCES, 'denied')
    monkeypatch.setattr(os.path, 'samefile', refused)
    assert so.same_path(a, a) is False


# -- the files written ----------------------------------------------------------------------------
def _read_csv(path):
    """Read a CSV written, through the package's own decompression (Arrow reads no xz)."""
    import pyarrow.csv as pacsv
    from accel_selfcal.recordings.compression import open_binary
    delimiter = '\t' if '.tsv' in path.name else ','
    with open_binary(path) as handle:
        return pacsv.read_csv(handle, parse_options=pacsv.ParseOptions(delimiter=delimiter))


@pytest.mark.parametrize('name, fmt', [
    ('o.csv', 'csv'), ('o.tsv', 'csv'), ('o.csv.gz', 'csv+gzip'), ('o.csv.xz', 'csv+xz'),
    ('o.csv.bz2', 'csv+bz2'), ('o.csv.zst', 'csv+zstd'), ('o.parquet', 'parquet')])
@pytest.mark.parametrize('temperature', [False, True])
def test_each_format_holds_the_calibrated_samples_and_their_times(tmp_path, name, fmt,
                                                                  temperature, recorded_bars):
    rec = _rec(temperature=temperature)
    out = tmp_path / name
    got = so.write_calibrated(out, rec, AFTER, progress=True)
    names = ['t_ns', 'ax_g', 'ay_g', 'az_g'] + (['temperature_c'] if temperature else [])
    assert got == {'path': str(out), 'format': fmt, 'samples': len(rec), 'columns': names,
                   'bytes': out.stat().st_size}
    if fmt == 'parquet':
        import pyarrow.parquet as pq
        table = pq.read_table(str(out))
    else:
        table = _read_csv(out)
    assert table.column_names == names
    np.testing.assert_array_equal(table.column('t_ns').to_numpy(), rec.t_ns)
    want = so._apply(AFTER, rec.raw, rec.temperature)   # noqa: SLF001
    g = np.column_stack([table.column(c).to_numpy() for c in names[1:4]])
    np.testing.assert_array_equal(g, want)   # (the CSV writer's shortest round trip)
    if temperature:
        np.testing.assert_array_equal(table.column('temperature_c').to_numpy(), rec.temperature)
    assert [b.args for b in recorded_bars] == [(len(rec), f'writing {name}', True, 'it')]
    assert sum(recorded_bars[0].steps) == len(rec)
    assert not [p for p in os.listdir(tmp_path) if p.endswith('.part')]


def test_a_csv_has_one_header_no_quotes_and_its_delimiter(tmp_path):
    import gzip
    rec = _rec(n=30)
    so.write_calibrated(tmp_path / 'o.tsv.gz', rec, AFTER)
    lines = gzip.open(tmp_path / 'o.tsv.gz', 'rt').read().splitlines()
    assert lines[0] == 't_ns\tax_g\tay_g\taz_g' and len(lines) == 31
    assert '"' not in ''.join(lines) and lines[1].split('\t')[0] == str(rec.t_ns[0])


def test_the_compressors_are_the_fast_settings(tmp_path, monkeypatch):
    import gzip
    import lzma
    seen = []
    real_gzip, real_lzma = gzip.GzipFile, lzma.open
    monkeypatch.setattr(gzip, 'GzipFile', lambda *a, **k: seen.append(
        ('gzip', {n: v for n, v in k.items() if n != 'fileobj'})) or real_gzip(*a, **k))
    monkeypatch.setattr(lzma, 'open', lambda *a, **k: seen.append(('xz', a[1:], k))
                        or real_lzma(*a, **k))
    rec = _rec(n=30)
    so.write_calibrated(tmp_path / 'a.csv.gz', rec, AFTER)
    so.write_calibrated(tmp_path / 'a.csv.xz', rec, AFTER)
    assert seen == [('gzip', {'filename': '', 'mode': 'wb', 'compresslevel': 1, 'mtime': 0}),
                    ('xz', ('wb',), {'preset': 1})]


def test_a_csv_gz_is_the_same_bytes_whatever_its_name_and_hour(tmp_path, monkeypatch):
    import time
    rec = _rec(n=300)
    so.write_calibrated(tmp_path / 'a.csv.gz', rec, AFTER)
    monkeypatch.setattr(time, 'time', lambda: 2e9)   # (gzip's own clock, were it read)
    so.write_calibrated(tmp_path / 'other.csv.gz', rec, AFTER)
    data = (tmp_path / 'a.csv.gz').read_bytes()
    assert data == (tmp_path / 'other.csv.gz').read_bytes()
    assert data[4:8] == b'\0\0\0\0' and data[3] & 0x08 == 0   # no time, no name


def test_parquet_row_groups_are_chunks_and_encodings_as_said(tmp_path, monkeypatch):
    import pyarrow.parquet as pq
    monkeypatch.setattr(so, 'CHUNK', 500)
    rec = _rec(n=1200, temperature=True)
    so.write_calibrated(tmp_path / 'o.parquet', rec, AFTER)
    meta = pq.ParquetFile(str(tmp_path / 'o.parquet')).metadata
    assert [meta.row_group(i).num_rows for i in range(meta.num_row_groups)] == [500, 500, 200]
    columns = {meta.row_group(0).column(i).path_in_schema: meta.row_group(0).column(i)
               for i in range(meta.num_columns)}
    assert columns['t_ns'].physical_type == 'INT64'
    for name, want in so.PARQUET_ENCODING.items():
        assert want in columns[name].encodings, name
    assert columns['ax_g'].compression == 'SNAPPY'
    assert columns['t_ns'].statistics is not None and columns['ax_g'].statistics is None


def test_blocks_given_are_what_is_written(tmp_path):
    rec = _rec(n=40)
    head = Recording(t_ns=rec.t_ns, raw=np.broadcast_to(np.full(3, np.nan), (40, 3)),
                     rate_hz=100.0, meta=rec.meta)   # (as streamed's head: NaN stand-ins)
    blocks = [(rec.t_ns[:25], rec.raw[:25], None), (rec.t_ns[25:], rec.raw[25:], None)]
    for name in ('b.csv', 'b.parquet'):
        so.write_calibrated(tmp_path / name, head, AFTER, blocks=iter(blocks))
    import pyarrow.parquet as pq
    for table in (_read_csv(tmp_path / 'b.csv'), pq.read_table(str(tmp_path / 'b.parquet'))):
        np.testing.assert_array_equal(table.column('ax_g').to_numpy(),
                                      AFTER.apply(rec.raw)[:, 0])
    with pytest.raises(so.OutputError, match='a bag is written from a recording read whole'):
        so.write_calibrated(tmp_path / 'b.mcap', head, AFTER, blocks=iter(blocks))


@pytest.mark.parametrize('name', ['o.mcap', 'o.MCAP', 'bagdir'])
def test_a_bag_holds_raw_and_calibrated_in_the_recordings_frame(tmp_path, name):
    from accel_selfcal.bag import read_recording
    rec = _rec(n=60, frame='wrist_link')
    got = so.write_calibrated(tmp_path / name, rec, AFTER)
    out = tmp_path / name
    assert got['format'] == 'mcap' and got['columns'] == ['/accel/raw', '/accel/calibrated']
    assert out.is_file() == (name != 'bagdir') and out.exists()
    assert got['bytes'] == (out.stat().st_size if out.is_file() else None)
    back = read_recording(out)
    np.testing.assert_array_equal(back.raw, rec.raw)
    np.testing.assert_allclose(back.calibrated, AFTER.apply(rec.raw), rtol=0, atol=0)
    assert back.meta.get('frame_id') == 'wrist_link'
    assert not [p for p in os.listdir(tmp_path) if p.endswith('.part')]


def test_a_bag_without_a_frame_gets_the_default_frame(tmp_path):
    from accel_selfcal.bag import read_recording, schema
    so.write_calibrated(tmp_path / 'o.mcap', _rec(n=30), AFTER)
    assert read_recording(tmp_path / 'o.mcap').meta.get('frame_id') == schema.DEFAULT_FRAME_ID


# -- the pieces -----------------------------------------------------------------------------
def test_blocks_are_chunks_of_int64_times_and_float64_temperatures(monkeypatch):
    monkeypatch.setattr(so, 'CHUNK', 7)
    rec = Recording(t_ns=np.arange(16, dtype=np.int32), raw=np.zeros((16, 3)), rate_hz=1.0,
                    meta={}, temperature=np.arange(16, dtype=np.float32))
    parts = list(so._blocks(rec))   # noqa: SLF001
    assert [p[0].tolist() for p in parts] == [list(range(0, 7)), list(range(7, 14)),
                                              [14, 15]]
    assert all(p[0].dtype == np.int64 and p[2].dtype == np.float64 for p in parts)


def test_chunks_alternate_two_buffers_and_count_the_samples(monkeypatch):
    monkeypatch.setattr(so, 'CHUNK', 4)
    rec = _rec(n=10)
    bar = type('Bar', (), {'update': lambda self, k: steps.append(k)})()
    steps = []
    chunks = list((t.copy(), g, temp) for t, g, temp in so._chunks(rec, AFTER, bar))   # noqa
    assert steps == [4, 4, 2]
    assert chunks[0][1].base is chunks[2][1].base is not chunks[1][1].base   # two, in turn


@pytest.mark.parametrize('matrix', [False, True])
@pytest.mark.parametrize('temperature', [False, True])
@pytest.mark.parametrize('out', [False, True])
def test_apply_is_the_maps_own_into_out(matrix, temperature, out):
    cal = CalibrationMap([0.03, -0.02, 0.05], [1.04, 0.97, 1.02],
                         matrix=np.array([[1, 0.01, 0], [0, 1, 0.02], [0, 0, 1.0]])
                         if matrix else None)
    rec = _rec(n=50, temperature=temperature)
    raw = rec.raw.astype(np.float32) if not temperature else rec.raw
    buf = np.empty((3, 50)).T if out else None
    got = so._apply(cal, raw, rec.temperature, buf)   # noqa: SLF001
    if temperature:
        from accel_selfcal.core.gravity.temperature import apply_temperature
        want = apply_temperature(cal, raw, rec.temperature)
    else:
        want = cal.apply(raw)
    np.testing.assert_array_equal(got, want)
    if out:
        assert got is buf or np.shares_memory(got, buf)
        np.testing.assert_array_equal(buf, want)


def test_the_writes_run_one_at_a_time_in_order_in_one_thread():
    active, order, threads = [0], [], set()
    lock = threading.Lock()

    def write(chunk):
        with lock:
            active[0] += 1
            assert active[0] == 1   # never two at once
        threads.add(threading.current_thread().name)
        order.append(chunk)
        with lock:
            active[0] -= 1
    so._written_beside(write, iter(range(6)))   # noqa: SLF001
    assert order == list(range(6)) and len(threads) == 1
    assert next(iter(threads)).startswith('apply-write')
    so._written_beside(write, iter([]))   # (nothing: nothing)

    def failing(chunk):
        if chunk == 0:
            raise OSError(errno.ENOSPC, 'full')
    with pytest.raises(OSError, match='full'):
        so._written_beside(failing, iter(range(3)))   # noqa: SLF001


def test_a_writing_error_is_one_naming_out_or_its_temporary_file(tmp_path):
    tmp, out = tmp_path / '.o.csv.h.1.part', tmp_path / 'o.csv'
    assert so._writing_error(OSError(errno.EIO, 'x', str(tmp)), tmp, out)   # noqa: SLF001
    assert so._writing_error(OSError(errno.EIO, 'x', str(out)), tmp, out)   # noqa: SLF001
    assert so._writing_error(OSError(errno.EIO, 'x', str(tmp / 'o' / 'o.mcap')), tmp, out)
    assert so._writing_error(OSError(errno.EXDEV, 'x', 'src', None, str(out)), tmp, out)   # 2nd
    assert not so._writing_error(OSError(errno.ENOENT, 'x', 'in.parquet'), tmp, out)   # noqa
    for code in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EACCES,
                 errno.EPERM):
        assert so._writing_error(OSError(code, 'x'), tmp, out)   # noqa: SLF001
    assert not so._writing_error(OSError(errno.EIO, 'x'), tmp, out)   # noqa: SLF001
    assert not so._writing_error(OSError('no errno'), tmp, out)   # noqa: SLF001


def test_alive_asks_signal_0_and_counts_another_users_process(monkeypatch):
    assert so._alive(os.getpid()) is True   # noqa: SLF001
    calls = []

    def kill(pid, sig):
        calls.append((pid, sig))
        if pid == 1:
            raise PermissionError
        if pid == 2:
            raise ProcessLookupError
    monkeypatch.setattr(os, 'kill', kill)
    assert so._alive(1) is True and so._alive(2) is False and so._alive(3) is True   # noqa
    assert calls == [(1, 0), (2, 0), (3, 0)]


# -- the error before and after (actipy's), against a plain reference -------------------------
def _reference(rec, before, after, keep=None):
    """Still 10 s windows cut per block of ``step`` finite samples, as the docstring says."""
    from accel_selfcal.core.gravity.temperature import apply_temperature
    w, step = so.error_windows(rec.rate_hz)
    bef, aft = [], []
    for lo in range(0, len(rec), step):
        raw = np.asarray(rec.raw[lo:lo + step], float)
        temp = None if rec.temperature is None else rec.temperature[lo:lo + step]
        if keep is not None:
            raw = raw[keep[lo:lo + step]]
            temp = None if temp is None else temp[keep[lo:lo + step]]
        for k in range(raw.shape[0] // w):
            part = raw[k * w:(k + 1) * w]
            g = after.apply(part) if temp is None else apply_temperature(
                after, part, temp[k * w:(k + 1) * w])
            if np.all(g.std(axis=0) < so.STILL_SD_G) and np.all(np.abs(g.mean(axis=0)) < 2):
                aft.append(g.mean(axis=0))
                bef.append(before.apply(part).mean(axis=0))
    if not aft:
        return None, None, 0

    def err(m):
        return float(np.mean(np.abs(np.linalg.norm(np.array(m), axis=1) - 1.0)) * 1000)
    return err(bef), err(aft), len(aft)


def _still_rec(n=24_000, rate=100.0, temperature=False):
    """Four minutes at 100 Hz: rests of 30 s in turn on each face, a moving stretch between."""
    rng = np.random.default_rng(11)
    g = np.repeat(POSES, -(-n // 6), axis=0)[:n] + rng.normal(0, 0.002, (n, 3))
    g[3000:3600] += rng.normal(0, 0.3, g[3000:3600].shape)   # moving: no still window there
    temp = 20.0 + np.arange(n) / n if temperature else None
    return Recording(t_ns=np.arange(n, dtype=np.int64) * 10_000_000, raw=AFTER.inverse(g),
                     rate_hz=rate, meta={}, temperature=temp)


@pytest.mark.parametrize('compiled', [True, False])
@pytest.mark.parametrize('damaged', [False, True])
def test_the_error_is_the_references(monkeypatch, compiled, damaged):
    from accel_selfcal.core import kernels
    if compiled and not kernels.supports(np.dtype(np.float64)):
        pytest.skip('numba is not installed: the numpy path alone')
    if not compiled:
        monkeypatch.setattr(kernels, 'supports', lambda dtype: False)
    monkeypatch.setattr(so, 'CHUNK', 5000)   # several blocks, windows cut in each
    rec = _still_rec()
    keep = None
    if damaged:
        rec.raw[[5, 7000, 7001, 15_000]] = np.nan
        keep = np.isfinite(rec.raw).all(axis=1)
    got = so.calibration_error_mg(rec, BEFORE, AFTER, keep)
    want = _reference(rec, BEFORE, AFTER, keep)
    assert got[2] == want[2] > 10
    np.testing.assert_allclose(got[:2], want[:2], rtol=1e-9)
    blocks = so.BlockErrors(rec.rate_hz, len(rec), BEFORE, AFTER, finite=not damaged)
    _, step = so.error_windows(rec.rate_hz)
    for lo in range(0, len(rec), step):
        blocks.block(np.asarray(rec.raw[lo:lo + step]))
    assert blocks.result()[2] == got[2]
    np.testing.assert_allclose(blocks.result()[:2], got[:2], rtol=1e-12)


def test_the_error_with_a_temperature_is_the_references(monkeypatch):
    monkeypatch.setattr(so, 'CHUNK', 5000)
    rec = _still_rec(temperature=True)
    got = so.calibration_error_mg(rec, BEFORE, AFTER)
    want = _reference(rec, BEFORE, AFTER)
    assert got[2] == want[2] > 10
    np.testing.assert_allclose(got[:2], want[:2], rtol=1e-9)


def test_no_still_window_is_no_error():
    rng = np.random.default_rng(2)
    rec = Recording(t_ns=np.arange(3000, dtype=np.int64) * 10_000_000,
                    raw=rng.normal(0, 0.5, (3000, 3)), rate_hz=100.0, meta={})
    assert so.calibration_error_mg(rec, BEFORE, AFTER) == (None, None, 0)
    assert so.BlockErrors(100.0, 3000, BEFORE, AFTER).result() == (None, None, 0)
    assert so._block_means(np.zeros((5, 3)), None, BEFORE, AFTER, 10)[0].shape == (0, 3)   # noqa


@pytest.mark.parametrize('rate, want', [(100.0, (1000, 262000)), (20.0, (200, 262000)),
                                        (None, (200, 262000)), (0.1, (2, 262144)),
                                        (30_000.0, (300_000, 300_000))])
def test_error_windows(rate, want):
    assert so.error_windows(rate) == want


def test_map_args_give_the_compiled_apply_its_map():
    off, sens, mat, has = so._map_args(AFTER)   # noqa: SLF001
    assert off.tolist() == [0.03, -0.02, 0.05] and sens.tolist() == [1.04, 0.97, 1.02]
    assert mat.tolist() == np.eye(3).tolist() and has is False
    assert all(a.dtype == np.float64 for a in (off, sens, mat))
    m = np.array([[1, 0.1, 0], [0, 1, 0], [0, 0, 1.0]])
    _, _, mat, has = so._map_args(CalibrationMap([0, 0, 0], [1, 1, 1], matrix=m))   # noqa
    assert mat.tolist() == m.tolist() and has is True


def test_json_is_strict_and_floats_numpy():
    assert so._json({'a': np.float32(0.5)}) == json.dumps({'a': 0.5})   # noqa: SLF001
    with pytest.raises(ValueError):
        so._json({'a': float('nan')})   # noqa: SLF001


# -- what the mutation run of signal_out left, pinned ---------------------------------------
def _temperature_map():
    """A map with a used temperature term: the signal depends on each sample's temperature."""
    return CalibrationMap([0.03, -0.02, 0.05], [1.04, 0.97, 1.02], info={'temperature': {
        'used': True, 'reference_degc': 20.0, 'offset_slope_counts_per_degc': [0.01, 0, 0],
        'gain_slope_per_degc': [0.0, 0.002, 0.0]}})


def test_without_pyarrow_csv_and_parquet_are_refused_and_a_bag_is_written(tmp_path,
                                                                          monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, 'pyarrow', None)
    rec = _rec(n=30)
    for name in ('o.csv', 'o.parquet'):
        with pytest.raises(so.OutputError, match='written by pyarrow: pip install pyarrow'):
            so.write_calibrated(tmp_path / name, rec, AFTER)
    assert so.write_calibrated(tmp_path / 'o.mcap', rec, AFTER)['samples'] == 30


def test_the_bag_holds_its_records_and_every_chunk_in_its_rows(tmp_path, monkeypatch):
    from mcap.reader import make_reader
    from accel_selfcal.bag import read_recording, schema
    monkeypatch.setattr(so, 'CHUNK', 25)   # three chunks: each chunk's raw rows its own
    rec = _rec(n=60, frame='wrist_link')
    so.write_calibrated(tmp_path / 'o.mcap', rec, AFTER)
    back = read_recording(tmp_path / 'o.mcap')
    np.testing.assert_array_equal(back.raw, rec.raw)
    records = back.meta['mcap_metadata']
    assert json.loads(records['accel_selfcal.calibration']['calibration']) == AFTER.to_dict()
    assert schema.RECORDING_RECORD in records
    with open(tmp_path / 'o.mcap', 'rb') as handle:
        frames = {channel.topic: message.data for _, channel, message in
                  make_reader(handle).iter_messages()}
    assert b'wrist_link' in frames['/accel/calibrated'] and b'wrist_link' in frames['/accel/raw']


def test_a_temperature_term_is_applied_at_each_samples_temperature(monkeypatch):
    from accel_selfcal.core.gravity.temperature import apply_temperature
    monkeypatch.setattr(so, 'CHUNK', 5000)
    rec = _still_rec(temperature=True)
    rec = Recording(t_ns=rec.t_ns, raw=rec.raw, rate_hz=rec.rate_hz, meta={},
                    temperature=20.0 + 10.0 * np.arange(len(rec)) / len(rec))
    cal = _temperature_map()
    got = so.calibration_error_mg(rec, BEFORE, cal)
    want = _reference(rec, BEFORE, cal)
    assert got[2] == want[2] > 10
    np.testing.assert_allclose(got[:2], want[:2], rtol=1e-9)
    flat = so.calibration_error_mg(Recording(t_ns=rec.t_ns, raw=rec.raw, rate_hz=100.0,
                                             meta={}), BEFORE, AFTER)
    assert got[1] != pytest.approx(flat[1], rel=1e-6)   # (the temperature moved it)
    keep = np.ones(len(rec), bool)
    keep[[3, 4000]] = False
    got = so.calibration_error_mg(rec, BEFORE, cal, keep)
    np.testing.assert_allclose(got[:2], _reference(rec, BEFORE, cal, keep)[:2], rtol=1e-9)
    g = so._apply(cal, rec.raw[:10], rec.temperature[:10], np.empty((10, 3)))   # noqa: SLF001
    np.testing.assert_array_equal(g, apply_temperature(cal, rec.raw[:10],
                                                       rec.temperature[:10]))


def test_the_compiled_pass_is_taken_where_it_can_be(monkeypatch):
    """Numba's one pass for a recording without temperature; the numpy one with it."""
    from accel_selfcal.core import kernels
    if not kernels.supports(np.dtype(np.float64)):
        pytest.skip('numba is not installed: the numpy path alone')
    used = []
    real_c, real_n = so._compiled_means, so._still_window_means   # noqa: SLF001
    monkeypatch.setattr(so, '_compiled_means', lambda *a: used.append('compiled') or real_c(*a))
    monkeypatch.setattr(so, '_still_window_means',
                        lambda *a: used.append('numpy') or real_n(*a))
    monkeypatch.setattr(so, '_block_means', lambda *a, real=so._block_means: used.append(
        'block') or real(*a))
    rec = _still_rec(n=3000)
    so.calibration_error_mg(rec, BEFORE, AFTER)
    so.calibration_error_mg(_still_rec(n=3000, temperature=True), BEFORE, AFTER)
    blocks = so.BlockErrors(100.0, 3000, BEFORE, AFTER)
    blocks.block(np.asarray(rec.raw))
    assert used[0] == 'compiled' and used[1] == 'numpy' and used[-1] == 'compiled'


def test_one_window_a_short_last_block_and_windows_out_of_range(monkeypatch):
    from accel_selfcal.core import kernels
    monkeypatch.setattr(kernels, 'supports', lambda dtype: False)   # the numpy reference
    monkeypatch.setattr(so, 'CHUNK', 5000)
    rng = np.random.default_rng(4)
    n = 20_500   # blocks of 5000, the last one 500: shorter than a window
    g = np.tile([0.0, 0.0, 1.0], (n, 1)) + rng.normal(0, 0.002, (n, 3))
    g[1000:2000, 0] += rng.normal(0, 0.02, 1000)   # one axis moving: not still
    g[6000:7000] = [2.5, 0.0, 0.0]                 # saturated: beyond 2 g, not a window
    rec = Recording(t_ns=np.arange(n, dtype=np.int64) * 10_000_000, raw=AFTER.inverse(g),
                    rate_hz=100.0, meta={})
    got = so.calibration_error_mg(rec, BEFORE, AFTER)
    assert got[2] == _reference(rec, BEFORE, AFTER)[2] == 18   # 20 whole windows, 2 out
    np.testing.assert_allclose(got[:2], _reference(rec, BEFORE, AFTER)[:2], rtol=1e-9)
    one = Recording(t_ns=rec.t_ns[:1500], raw=rec.raw[2000:3500], rate_hz=100.0,
                    meta={})   # 1500 samples: one whole window, in one block
    assert so.calibration_error_mg(one, BEFORE, AFTER)[2] == 1
