"""Issue 28: compressed and Parquet inputs, CSV temperature, and ``calibrate --apply OUT``."""
import bz2
import contextlib
import gzip
import io
import json
import lzma

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity.temperature import apply_temperature
from accel_selfcal.recordings import read_input
from accel_selfcal.recordings import csvfile

N = 6000   # 60 s at 100 Hz: six still poses, so a gravity fit has the sphere to go on
POSES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
TRUE = CalibrationMap(offset=[0.03, -0.02, 0.05], sensitivity=[1.04, 0.97, 1.02])


def _csv_text(temperature=True):
    rng = np.random.default_rng(7)
    g = np.repeat(POSES, N // 6, axis=0) + rng.normal(0, 0.003, (N, 3))
    raw = TRUE.inverse(g)
    t = np.arange(N) * 0.01
    temp = 20.0 + 5.0 * np.arange(N) / N
    head = 't_s,ax_g,ay_g,az_g' + (',temperature_c' if temperature else '') + '\n'
    rows = [f'{a:.2f},{x:.6f},{y:.6f},{z:.6f}' + (f',{c:.3f}' if temperature else '')
            for a, (x, y, z), c in zip(t, raw, temp)]
    return head + '\n'.join(rows) + '\n', raw, temp


@pytest.fixture
def plain(tmp_path):
    text, raw, temp = _csv_text()
    path = tmp_path / 'rec.csv'
    path.write_text(text)
    return path, raw, temp


@pytest.mark.parametrize('suffix, pack', [('.gz', gzip.compress), ('.xz', lzma.compress),
                                          ('.bz2', bz2.compress), ('.zst', None)])
def test_compressed_csv_reads_as_the_plain_file(plain, suffix, pack):
    path, raw, _ = plain
    if pack is None:
        zstandard = pytest.importorskip('zstandard')
        pack = zstandard.ZstdCompressor().compress
    packed = path.with_name(path.name + suffix)
    packed.write_bytes(pack(path.read_bytes()))
    a, b = read_input(path), read_input(packed)
    np.testing.assert_array_equal(a.raw, b.raw)
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    np.testing.assert_array_equal(a.temperature, b.temperature)


def test_damaged_xz_is_named(plain, tmp_path):
    path, _, _ = plain
    body = lzma.compress(path.read_bytes())
    (tmp_path / 'cut.csv.xz').write_bytes(body[:len(body) // 2])
    code, body, _ = _calibrate(tmp_path / 'cut.csv.xz', '--method', 'gravity')
    assert code == 2 and 'damaged xz data' in body['error']


def test_csv_temperature_column_is_read_per_sample(plain):
    path, _, temp = plain
    rec = read_input(path)
    assert rec.meta['columns']['temperature'] == 'temperature_c'
    np.testing.assert_array_equal(rec.temperature, [float(f'{c:.3f}') for c in temp])
    text, _, _ = _csv_text(temperature=False)
    path.write_text(text)
    assert read_input(path).temperature is None


def test_pyarrow_body_and_numpy_reference_agree_bit_for_bit(plain, monkeypatch):
    path, _, _ = plain
    fast = read_input(path)
    monkeypatch.setattr(csvfile, '_arrow_body', lambda *a, **k: None)
    slow = read_input(path)
    for name in ('raw', 't_ns', 'temperature'):
        assert np.array_equal(getattr(fast, name), getattr(slow, name)), name


def test_parquet_input_reads_as_the_csv(plain, tmp_path):
    pa = pytest.importorskip('pyarrow')
    import pyarrow.parquet as pq
    path, raw, temp = plain
    rec = read_input(path)
    table = pa.table({'t_ns': rec.t_ns, 'ax_g': rec.raw[:, 0], 'ay_g': rec.raw[:, 1],
                      'az_g': rec.raw[:, 2], 'temperature': rec.temperature})
    pq.write_table(table, tmp_path / 'rec.parquet')
    back = read_input(tmp_path / 'rec.parquet')
    np.testing.assert_array_equal(back.raw, rec.raw)
    np.testing.assert_array_equal(back.t_ns, rec.t_ns)
    np.testing.assert_array_equal(back.temperature, rec.temperature)


def _calibrate(*argv):
    """Run ``accel-selfcal calibrate ARGV --json`` in this process (the command line's own
    main: its exit code, its one JSON object, its stderr), without an interpreter's start
    and imports per call (test_cli_entry runs the installed entry point itself)."""
    from accel_selfcal import cli
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(['calibrate', *map(str, argv), '--json'])
    return code, json.loads(out.getvalue()), err.getvalue()


@pytest.mark.parametrize('out_name', ['cal.csv.gz', 'cal.parquet', 'cal.csv'])
def test_apply_writes_the_calibrated_signal_that_reads_back(plain, tmp_path, out_name):
    path, raw, temp = plain
    out = tmp_path / out_name
    code, body, err = _calibrate(path, '--method', 'gravity', '--apply', out)
    assert code == 0, err
    assert err == ''   # --json: no progress bar on stderr
    assert body['apply']['samples'] == N and body['apply']['path'] == str(out)
    assert body['apply']['columns'] == ['t_ns', 'ax_g', 'ay_g', 'az_g', 'temperature_c']
    # actipy's error before and after: the miscalibration seen, then mostly removed
    assert body['error_before_mg'] > 20 and body['error_after_mg'] < body['error_before_mg'] / 4
    assert body['still_windows'] >= 5
    back = read_input(out)
    # the map at each sample's temperature where the data chose the temperature term
    # (issue 28; the JSON's 'temperature' gives its slopes), else the one map
    cal = CalibrationMap(offset=body['offset'], sensitivity=body['sensitivity'],
                         info={'temperature': body.get('temperature') or {'used': False}})
    rec = read_input(path)
    np.testing.assert_array_equal(back.t_ns, rec.t_ns)
    np.testing.assert_allclose(back.raw, apply_temperature(cal, rec.raw, rec.temperature),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.temperature, rec.temperature, atol=1e-12)
    assert not any(p.name.endswith('.part') for p in tmp_path.iterdir())


def test_apply_writes_an_mcap_with_accel_calibrated_for_a_bag(tmp_path):
    from accel_selfcal.bag import read_recording
    from conftest import BAGS
    out = tmp_path / 'cal.mcap'
    code, body, err = _calibrate(BAGS / 'showcase', '--method', 'gravity', '--apply', out)
    assert code == 0, err
    got = read_recording(out)
    src = read_recording(BAGS / 'showcase')
    np.testing.assert_array_equal(got.t_ns, src.t_ns)
    # the bag carries /accel/temperature (issue 28): the map at each sample's temperature
    from accel_selfcal.core.gravity.temperature import apply_temperature
    assert src.temperature is not None
    cal = CalibrationMap.from_dict(body)
    np.testing.assert_allclose(got.calibrated, apply_temperature(cal, src.raw, src.temperature),
                               atol=1e-12)


def test_apply_refuses_a_bad_name_before_reading(plain, tmp_path):
    path, _, _ = plain
    code, body, _ = _calibrate(path, '--method', 'gravity', '--apply', tmp_path / 'x.xlsx')
    assert code == 2 and '--apply' in body['error']
    code, body, _ = _calibrate(path, '--method', 'gravity', '--apply',
                               tmp_path / 'nofolder' / 'x.csv')
    assert code == 2 and 'no folder' in body['error']


def test_cohort_apply_writes_one_file_per_recording(plain, tmp_path, monkeypatch):
    path, _, _ = plain
    folder = tmp_path / 'cohort'
    folder.mkdir()
    for name in ('a', 'b'):
        (folder / f'{name}.csv').write_text(path.read_text())
    out = tmp_path / 'signals'
    monkeypatch.chdir(tmp_path)   # (the cohort's summary folder is made in the cwd)
    code, _, err = _calibrate(folder, '--method', 'gravity', '--apply', out)
    assert code == 0, err
    written = sorted(p.name for p in out.iterdir())
    assert written == ['a.calibrated.parquet', 'b.calibrated.parquet']
    assert len(read_input(out / 'a.calibrated.parquet')) == N


def test_progress_bar_draws_rate_and_eta_when_enabled(plain, capsys):
    path, _, _ = plain
    csvfile.load_csv(path, progress=True)
    err = capsys.readouterr().err
    assert f'reading {path.name}' in err and 'B/s' in err
    csvfile.load_csv(path, progress=False)
    assert capsys.readouterr().err == ''


def test_apply_computes_the_error_beside_the_write_and_fails_as_either_fails(
        plain, tmp_path, monkeypatch):
    import threading
    from accel_selfcal import signal_out
    from accel_selfcal.evaluation import default_settings, prior_of
    from accel_selfcal.tools import calibrate
    path, _, _ = plain
    rec = read_input(path)
    cal, _ = calibrate.calibrate_recording(rec, 'gravity', *default_settings(rec.rate_hz))
    want = signal_out.calibration_error_mg(rec, prior_of(rec), cal,
                                           calibrate.finite_rows(rec))
    seen = []
    real = signal_out.calibration_error_mg

    def error_pass(*args):
        seen.append(threading.current_thread().name)
        return real(*args)
    monkeypatch.setattr(signal_out, 'calibration_error_mg', error_pass)
    got = calibrate.apply_calibration(rec, cal, tmp_path / 'out.parquet')
    assert (got['error_before_mg'], got['error_after_mg'], got['still_windows']) == want
    assert got['apply']['samples'] == len(rec)
    assert len(seen) == 1 and seen[0].startswith('calibration-error')

    def broken_write(*args, **kw):
        raise OSError('disk full')
    monkeypatch.setattr(signal_out, 'write_calibrated', broken_write)
    with pytest.raises(OSError, match='disk full'):
        calibrate.apply_calibration(rec, cal, tmp_path / 'never.parquet')
    assert len(seen) == 2   # the error's pass ran and was joined before the write's error
    assert not [t for t in threading.enumerate() if t.name.startswith('calibration-error')]
    monkeypatch.undo()

    def broken_pass(*args):
        raise ValueError('no windows')
    monkeypatch.setattr(signal_out, 'calibration_error_mg', broken_pass)
    with pytest.raises(ValueError, match='no windows'):
        calibrate.apply_calibration(rec, cal, tmp_path / 'out2.parquet')


def test_writes_run_one_at_a_time_in_order_beside_the_next_chunk():
    import threading
    import time
    from accel_selfcal import signal_out
    events, active = [], []

    def chunks():
        for i in range(5):
            events.append(('made', i, threading.current_thread().name))
            yield i

    def write(i):
        active.append(i)
        assert len(active) == 1   # never two writes at once
        time.sleep(0.01)
        events.append(('wrote', i, threading.current_thread().name))
        active.remove(i)
    signal_out._written_beside(write, chunks())   # noqa: SLF001
    wrote = [e for e in events if e[0] == 'wrote']
    assert [e[1] for e in wrote] == list(range(5))
    assert all(e[2].startswith('apply-write') for e in wrote)
    assert all(e[2] == threading.current_thread().name for e in events if e[0] == 'made')
    # chunk i+1 is made before write i is waited for: the next is made beside the last
    assert events.index(('made', 1, threading.current_thread().name)) < \
        events.index(wrote[0])

    def failing(i):
        if i == 2:
            raise OSError('disk full')
        events.append(('late', i))
    events.clear()
    with pytest.raises(OSError, match='disk full'):
        signal_out._written_beside(failing, chunks())   # noqa: SLF001
    assert ('late', 3) not in events and ('late', 4) not in events   # no write after it
    assert not [t for t in threading.enumerate() if t.name.startswith('apply-write')]


def test_a_calibrated_chunk_stays_valid_while_the_next_is_made(plain):
    from accel_selfcal import signal_out
    from accel_selfcal.progress import Progress
    rec = read_input(plain[0])
    cal = CalibrationMap(offset=[0.1, 0.2, 0.3], sensitivity=[1.1, 0.9, 1.0])
    old, signal_out.CHUNK = signal_out.CHUNK, 1000
    try:
        with Progress(len(rec), 'x', enabled=False) as bar:
            it = signal_out._chunks(rec, cal, bar)   # noqa: SLF001
            _, first, _ = next(it)
            kept = first.copy()
            _, second, _ = next(it)
            np.testing.assert_array_equal(first, kept)   # two buffers: not overwritten yet
            assert not np.shares_memory(first, second)
            _, third, _ = next(it)
            assert np.shares_memory(first, third)         # the first buffer's turn again
    finally:
        signal_out.CHUNK = old
