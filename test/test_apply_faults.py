"""``calibrate --apply OUT`` where the output is the problem: OUT the input, OUT that cannot
be written, a write stopped by a signal, and, in a cohort, outputs planned so that no two
recordings write one file, no output is calibrated again as a recording, and no reused row
points at a file that is not its own."""
import contextlib
import errno
import io
import json
import os
import signal

import numpy as np
import pytest

from accel_selfcal import signal_out
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.recordings import read_input

N = 3000   # 30 s at 100 Hz, six still poses: a gravity fit has the sphere to go on
POSES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
TRUE = CalibrationMap(offset=[0.03, -0.02, 0.05], sensitivity=[1.04, 0.97, 1.02])


def _write_csv(path, n=N, seed=7):
    """Write a recording of ``n`` samples (each ``n`` its own content); return the path."""
    rng = np.random.default_rng(seed)
    g = np.repeat(POSES, -(-n // 6), axis=0)[:n] + rng.normal(0, 0.003, (n, 3))
    raw = TRUE.inverse(g)
    rows = [f'{k / 100:.2f},{x:.6f},{y:.6f},{z:.6f}' for k, (x, y, z) in enumerate(raw)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('t_s,ax_g,ay_g,az_g\n' + '\n'.join(rows) + '\n')
    return path


def _calibrate(*argv, json_out=True):
    """Run ``accel-selfcal calibrate ARGV`` in this process: (exit code, stdout, stderr)."""
    from accel_selfcal import cli
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(['calibrate', *map(str, argv)] + (['--json'] if json_out else []))
    text = out.getvalue()
    return code, (json.loads(text) if json_out else text), err.getvalue()


# -- one recording ---------------------------------------------------------------------------
@pytest.mark.parametrize('spelling', ['same', 'dotted', 'parquet'])
def test_apply_onto_its_own_input_is_refused_before_any_read(tmp_path, spelling):
    path = _write_csv(tmp_path / 'rec.csv')
    if spelling == 'parquet':
        import pyarrow as pa
        import pyarrow.parquet as pq
        rec = read_input(path)
        path = tmp_path / 'rec.parquet'
        pq.write_table(pa.table({'t_ns': rec.t_ns, 'ax_g': rec.raw[:, 0],
                                 'ay_g': rec.raw[:, 1], 'az_g': rec.raw[:, 2]}), path)
    out = tmp_path / '..' / tmp_path.name / path.name if spelling == 'dotted' else path
    before = path.read_bytes()
    code, body, _ = _calibrate(path, '--method', 'gravity', '--apply', out)
    assert code == 2 and 'is the input' in body['error'] and 'raw recording' in body['error']
    assert path.read_bytes() == before


def test_a_write_the_disk_refuses_names_out_not_its_temporary_file(tmp_path, monkeypatch):
    path = _write_csv(tmp_path / 'rec.csv')

    def refused(tmp, *args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(tmp))
    monkeypatch.setattr(signal_out, '_write_csv', refused)
    out = tmp_path / 'cal.csv'
    code, body, _ = _calibrate(path, '--method', 'gravity', '--apply', out)
    assert code == 2
    assert body['error'].endswith(f'--apply {out}: Read-only file system')
    assert '.part' not in body['error'] and sorted(os.listdir(tmp_path)) == ['rec.csv']


def test_a_read_error_inside_the_write_is_not_said_of_out(tmp_path):
    gone = OSError(errno.ENOENT, 'No such file or directory', str(tmp_path / 'in.parquet'))
    assert not signal_out._writing_error(gone, tmp_path / '.x.part', tmp_path / 'x.csv')
    full = OSError(errno.ENOSPC, 'No space left on device')
    assert signal_out._writing_error(full, tmp_path / '.x.part', tmp_path / 'x.csv')
    assert not signal_out._writing_error(ValueError('x'), tmp_path / '.x.part', tmp_path)


def test_sigterm_mid_write_leaves_nothing_and_says_so_in_its_one_json(tmp_path, monkeypatch):
    path = _write_csv(tmp_path / 'rec.csv')
    real = signal_out._chunks

    def chunks(*args, **kwargs):
        for k, chunk in enumerate(real(*args, **kwargs)):
            if k == 0:
                os.kill(os.getpid(), signal.SIGTERM)   # (the handler runs here: main thread)
            yield chunk
    monkeypatch.setattr(signal_out, '_chunks', chunks)
    before = signal.getsignal(signal.SIGTERM)
    code, body, _ = _calibrate(path, '--method', 'gravity', '--apply', tmp_path / 'cal.csv')
    assert code == 143 and body == {'error': 'accel-selfcal calibrate: terminated (SIGTERM)',
                                    'exit_code': 143, 'command': 'calibrate'}
    assert sorted(os.listdir(tmp_path)) == ['rec.csv']   # no OUT, no temporary file
    assert signal.getsignal(signal.SIGTERM) == before    # the handler put back


def test_a_temporary_file_of_a_killed_writer_is_removed_and_a_live_ones_kept(tmp_path):
    path = _write_csv(tmp_path / 'rec.csv')
    host = signal_out._HOST
    dead_pid = 2 ** 22 + 12345   # above Linux's pid_max default: no such process
    dead = tmp_path / f'.cal.csv.{host}.{dead_pid}.part'
    live = tmp_path / f'.cal.csv.{host}.{os.getppid()}.part'
    other_host = tmp_path / f'.cal.csv.elsewhere.{dead_pid}.part'
    other_file = tmp_path / f'.cal2.csv.{host}.{dead_pid}.part'
    for leftover in (dead, live, other_host, other_file):
        leftover.write_text('half')
    code, body, _ = _calibrate(path, '--method', 'gravity', '--apply', tmp_path / 'cal.csv')
    assert code == 0, body
    assert not dead.exists() and live.exists() and other_host.exists() and other_file.exists()
    assert body['apply']['bytes'] == (tmp_path / 'cal.csv').stat().st_size


@pytest.mark.parametrize('name, tab', [('exp.tsv_copy.csv', False), ('x.tsv.gz', True),
                                       ('x.TSV', True), ('tsv.csv', False)])
def test_tabs_only_where_the_format_suffix_is_tsv(tmp_path, name, tab):
    path = _write_csv(tmp_path / 'rec.csv')
    code, body, _ = _calibrate(path, '--method', 'gravity', '--apply', tmp_path / name)
    assert code == 0, body
    head = read_input(tmp_path / name)   # (read back through the package's own reader)
    assert len(head) == N
    import gzip
    opener = gzip.open if name.endswith('.gz') else open
    with opener(tmp_path / name, 'rt') as handle:
        first = handle.readline()
    assert ('\t' in first) is tab and (',' in first) is not tab


def test_the_text_summary_says_where_the_signal_went(tmp_path):
    path = _write_csv(tmp_path / 'rec.csv', 4 * N)   # 20 s a pose: still 10 s windows
    code, text, _ = _calibrate(path, '--method', 'gravity', '--apply', tmp_path / 'c.parquet',
                               json_out=False)
    assert code == 0
    line = text.strip().splitlines()[-1]
    assert line.startswith(f'wrote the calibrated signal to {tmp_path / "c.parquet"} '
                           f'({4 * N} samples; error before ')
    assert line.endswith(' still windows)') and ' mg, after ' in line
    short = _write_csv(tmp_path / 'short.csv')   # 5 s a pose: no still window, no error
    code, text, _ = _calibrate(short, '--method', 'gravity', '--apply', tmp_path / 's.csv',
                               json_out=False)
    assert code == 0 and text.strip().splitlines()[-1] == (
        f'wrote the calibrated signal to {tmp_path / "s.csv"} ({N} samples; no still-window '
        'error: 0 10 s windows still enough (sd under 13 mg))')


# -- a cohort ---------------------------------------------------------------------------------
@pytest.mark.parametrize('target, words', [
    ('{root}/out/{name}.txt', 'name a .csv'),
    ('{root}/all.csv', 'one file per recording'),
    ('{root}/{name}.csv', 'which is a recording of this run'),
])
def test_outputs_that_cannot_be_are_refused_before_any_work(tmp_path, target, words):
    path = _write_csv(tmp_path / 'a.csv')
    (tmp_path / 'b.csv').write_text(path.read_text())
    summary = tmp_path / 'summary'
    code, body, _ = _calibrate(tmp_path, '--method', 'gravity', '--jobs', 1, '--summary',
                               summary, '--apply',
                               target.replace('{root}', str(tmp_path)))
    assert code == 2 and words in body['error'], body
    assert not summary.exists()   # refused before a row was computed


def _cohort_run(folder, out, summary, *extra):
    code, body, err = _calibrate(folder, '--method', 'gravity', '--jobs', 1, '--summary',
                                 summary, '--apply', out, *extra)
    assert code == 0, (body, err)
    return body, err


def test_a_cohort_writes_each_recording_to_its_own_file_and_reuses_only_its_own(tmp_path):
    study = tmp_path / 'study'
    sizes = {'s1/a.csv': N, 's2/a.csv': N - 60, 'b.csv': N - 120, 'b.csv.gz': N - 180}
    for k, (rel, n) in enumerate(sizes.items()):
        _write_csv(study / rel, n, seed=k)
    import gzip
    gz = study / 'b.csv.gz'
    gz.write_bytes(gzip.compress(gz.read_bytes()))
    out, summary = study / 'cal', tmp_path / 'summary'   # (the outputs inside the input)
    body, _ = _cohort_run(study, out, summary)
    rows = {os.path.relpath(r['recording'], study): r for r in body['rows']}
    assert sorted(rows) == sorted(sizes) and body['left_out'] == []
    for rel, row in rows.items():
        written = row['result']['apply']['path']
        assert len(read_input(written)) == sizes[rel] == row['result']['apply']['samples']
    assert len(set(r['result']['apply']['path'] for r in rows.values())) == len(sizes)
    # again: the outputs inside the scanned folder are left out, every row reused
    body, err = _cohort_run(study, out, summary)
    assert body['recordings'] == len(sizes) and body['reused'] == len(sizes)
    assert sorted(body['left_out']) == sorted(str(p) for p in out.iterdir())
    assert f'{len(sizes)} file(s) left out, outputs of --apply {out}' in err
    # an output removed: that recording alone is written again
    gone = rows['s2/a.csv']['result']['apply']['path']
    os.remove(gone)
    body, _ = _cohort_run(study, out, summary)
    assert (body['computed'], body['reused']) == (1, len(sizes) - 1)
    assert len(read_input(gone)) == sizes['s2/a.csv']


def test_an_output_that_could_not_be_written_is_not_cached(tmp_path):
    folder = tmp_path / 'one'
    _write_csv(folder / 'd.csv')
    _write_csv(folder / 'e.csv', N - 60)
    blocked = tmp_path / 'blk' / 'd.parquet'
    blocked.mkdir(parents=True)   # a folder where d's output goes: a bag's name, refused
    pattern = str(tmp_path / 'blk' / '{name}.parquet')
    body, _ = _cohort_run(folder, pattern, tmp_path / 'sum')
    failed = [r for r in body['rows'] if r['status'] == 'failed']
    assert [(r['name'], r['error_kind'], r['exit']) for r in failed] == [('d.csv', 'output', 2)]
    assert 'exists already' in failed[0]['error']
    blocked.rmdir()
    body, _ = _cohort_run(folder, pattern, tmp_path / 'sum')
    assert (body['ok'], body['computed'], body['reused']) == (2, 1, 1)
    assert len(read_input(blocked)) == N
