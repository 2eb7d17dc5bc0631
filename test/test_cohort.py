"""Cohort runs of ``evaluate`` and ``calibrate``: bad recordings, resume, Dask (issue 13)."""
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from accel_selfcal import cohort
from accel_selfcal.cli import main

SETTINGS = cohort.command_settings('evaluate')  # what `evaluate DIR` uses


def _simulate(path, seed, duration):
    from accel_selfcal.bag import write_recording
    from accel_selfcal.sim.scenarios import simulate
    write_recording(path, simulate('showcase', seed=seed, duration=duration))


@pytest.fixture(scope='module')
def kernels_loaded():
    """numba's kernels loaded in this process before any cohort forks its workers.

    As in a process that calibrated a recording before: each forked worker inherits them
    instead of loading its own (about 0.7 CPU-s a worker, two workers a run, every run).
    What the workers compute is the same (the kernels are the same cached ones).
    """
    from accel_selfcal.core import kernels
    kernels.preload()
    kernels.finish_preload()


@pytest.fixture(scope='module')
def mixed(tmp_path_factory, kernels_loaded):
    """Three good recordings, a corrupt bag, an empty file and a 1 s recording."""
    root = tmp_path_factory.mktemp('mixed')
    for seed in (1, 2, 3):
        _simulate(root / f'good{seed}', seed, 300.0)
    good = (root / 'good1' / 'good1.mcap').read_bytes()
    (root / 'corrupt.mcap').write_bytes(good[:len(good) // 3])
    (root / 'empty.mcap').write_bytes(b'')
    _simulate(root / 'short', 9, 1.0)
    return root


def _cli(*argv):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main([str(a) for a in argv])
    return code, out.getvalue()


def _by_name(summary):
    return {row['name']: row for row in summary['rows']}


def test_bad_recordings_are_rows_with_reasons(mixed, tmp_path):
    code, out = _cli('evaluate', mixed, '--jobs', 2, '--json', '--summary', tmp_path / 's',
                     '--methods', 'gietzelt2008', 'gravity')
    assert code == 0
    lines = out.splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert isinstance(summary['rows'], list) and all(isinstance(r, dict)
                                                     for r in summary['rows'])
    rows = _by_name(summary)
    assert sorted(rows) == ['corrupt.mcap', 'empty.mcap', 'good1', 'good2', 'good3', 'short']
    assert (summary['ok'], summary['failed'], summary['computed']) == (3, 3, 6)
    for name in ('good1', 'good2', 'good3'):
        assert rows[name]['status'] == 'ok' and rows[name]['error'] is None
        assert 0.0 < rows[name]['errors_g']['gravity'] < 0.2
        assert rows[name]['result']['samples'] == 6000
    assert rows['empty.mcap']['error_kind'] == 'unreadable'
    assert 'empty' in rows['empty.mcap']['error']
    assert rows['corrupt.mcap']['error_kind'] == 'unreadable'
    assert 'not a readable bag' in rows['corrupt.mcap']['error']
    assert rows['short']['error_kind'] == 'insufficient'
    assert 'no method could calibrate' in rows['short']['error']
    # The three summary files, and the file equals what was printed.
    on_disk = json.loads((tmp_path / 's' / 'cohort.json').read_text())
    assert on_disk['rows'] == summary['rows']
    assert (tmp_path / 's' / 'errors.png').read_bytes()[:4] == b'\x89PNG'
    table = (tmp_path / 's' / 'summary.txt').read_text()
    assert 'corrupt.mcap' in table and 'insufficient' in table
    assert summary['methods']['gravity']['n'] == 3


def test_calibrate_cohort_short_recording_has_its_reason(mixed, tmp_path):
    code, out = _cli('calibrate', mixed, '--method', 'gravity', '--summary', tmp_path / 's')
    assert code == 0
    assert 'failed' in out and 'short' in out
    summary = json.loads((tmp_path / 's' / 'cohort.json').read_text())
    rows = _by_name(summary)
    assert rows['short']['status'] == 'failed'
    assert rows['short']['error_kind'] == 'insufficient'
    assert 'still window' in rows['short']['error']
    good = rows['good2']  # (good1's 300 s: the gravity fit is refused, also a reason)
    assert good['status'] == 'ok' and good['result']['method'] == 'gravity'
    assert len(good['offset']) == 3 and good['offset_error_counts'] < 3.0


def test_evaluate_cohort_keeps_per_method_reasons(mixed, tmp_path):
    code, out = _cli('evaluate', mixed / 'short', mixed / 'good1', '--json', '--jobs', 1,
                     '--summary', tmp_path / 's')
    assert code == 0
    rows = _by_name(json.loads(out))
    # streaming publishes the prior, so the recording is evaluated; the batch methods say
    # why they could not calibrate it.
    assert rows['short']['status'] == 'ok'
    assert set(rows['short']['method_errors']) == {'gietzelt2008', 'gravity'}
    assert rows['good1']['method_errors'] == {}


def test_every_recording_failing_is_exit_3(mixed, tmp_path, capsys):
    listing = tmp_path / 'bad.list'
    listing.write_text(f'# two bad ones\n{mixed / "empty.mcap"}\n{mixed / "corrupt.mcap"}\n'
                       'missing.mcap\n')
    code, out = _cli('evaluate', listing, '--json', '--summary', tmp_path / 's')
    assert code == 3
    lines = out.splitlines()
    assert len(lines) == 1  # the command line's one error object
    failure = json.loads(lines[0])
    assert failure['exit_code'] == 3 and 'every recording failed (3' in failure['error']
    rows = json.loads((tmp_path / 's' / 'cohort.json').read_text())['rows']
    assert len(rows) == 3 and all(r['status'] == 'failed' for r in rows)
    assert 'No such file' in rows[2]['error']
    assert '3 failed' in capsys.readouterr().err
    code, out = _cli('calibrate', listing, '--method', 'gravity', '--summary', tmp_path / 'c')
    assert code == 3 and 'empty.mcap' in out  # the table, then the reason on stderr


def test_expand_globs_dirs_and_lists(mixed, tmp_path):
    assert [os.path.basename(p) for p in cohort.expand([str(mixed / 'good*')])] == \
        ['good1', 'good2', 'good3']
    found = cohort.expand([str(mixed)])
    assert len(found) == 6
    listing = tmp_path / 'list.txt'  # any name with @; a bare .txt is a CSV recording
    listing.write_text(f'{mixed / "good2"}\n\n{mixed / "good1"}  # first\n')
    assert [os.path.basename(p) for p in cohort.expand([f'@{listing}'])] == ['good2', 'good1']
    assert cohort.expand([str(listing)]) == [str(listing)]
    with pytest.raises(cohort.CohortError, match='no list file'):
        cohort.expand(['@' + str(tmp_path / 'none.list')])
    with pytest.raises(cohort.CohortError):
        cohort.expand([str(tmp_path / 'nothing*')])
    # One bag directory is one recording, not a cohort; a folder of them is.
    assert not cohort._is_collection(str(mixed / 'good1'))
    assert cohort._is_collection(str(mixed))


def test_content_hash_follows_the_data_not_the_name(mixed, tmp_path):
    import shutil
    shutil.copytree(mixed / 'good1', tmp_path / 'renamed')
    assert cohort.content_hash(mixed / 'good1') == cohort.content_hash(tmp_path / 'renamed')
    assert cohort.content_hash(mixed / 'good1') != cohort.content_hash(mixed / 'good2')


def test_settings_change_recomputes(mixed, tmp_path):
    out = tmp_path / 's'
    code, _ = _cli('evaluate', mixed / 'good1', mixed / 'good2', '--summary', out)
    assert code == 0
    code, text = _cli('evaluate', mixed / 'good1', mixed / 'good2', '--summary', out, '--json')
    assert json.loads(text)['reused'] == 2
    code, text = _cli('evaluate', mixed / 'good1', mixed / 'good2', '--summary', out, '--json',
                      '--threshold', '1.5')
    summary = json.loads(text)
    assert (summary['reused'], summary['computed']) == (0, 2)
    code, text = _cli('evaluate', mixed / 'good1', '--summary', out, '--json', '--force')
    assert json.loads(text)['computed'] == 1


def test_resume_after_a_kill_recomputes_nothing_written(tmp_path, kernels_loaded):
    root = tmp_path / 'cohort'
    root.mkdir()
    # 6 recordings of 5 min (a row takes a tenth of a second or more, the poll below 10 ms):
    # the kill lands after 3 rows, 3 are left to resume
    n = 6
    for seed in range(n):
        _simulate(root / f'rec{seed:02d}', seed, 300.0)
    out = tmp_path / 'summary'
    cmd = [sys.executable, '-m', 'accel_selfcal', 'evaluate', str(root), '--jobs', '1',
           '--summary', str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    rows_dir = out / 'rows'
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            done = list(rows_dir.glob('*.json')) if rows_dir.is_dir() else []
            if len(done) >= 3:
                break
            if proc.poll() is not None:
                pytest.fail('the cohort run ended before it could be killed')
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    written = {p.name: (p.stat().st_mtime_ns, p.read_bytes())
               for p in rows_dir.glob('*.json')}
    assert 3 <= len(written) < n, 'the kill did not land in the middle'
    assert not (out / 'cohort.json').exists()
    assert not [p for p in rows_dir.iterdir() if not p.name.endswith('.json')
                and not p.name.startswith('.')]
    for _, (_, data) in written.items():
        assert json.loads(data)['status'] == 'ok'  # no torn row

    # the resumed run in this process (what is under test is the killed one's leftovers;
    # its workers fork from here, the kernels already loaded)
    code, text = _cli(*cmd[3:], '--json')
    assert code == 0
    summary = json.loads(text)
    assert summary['reused'] == len(written)
    assert summary['computed'] == n - len(written)
    assert summary["ok"] == n, [r["error"] for r in summary["rows"] if r["error"]]
    for name, (mtime, data) in written.items():
        path = rows_dir / name
        assert path.stat().st_mtime_ns == mtime and path.read_bytes() == data
    reused = [r for r in summary['rows'] if r['cached']]
    assert sorted(f'{r["key"]}.json' for r in reused) == sorted(written)


# slow by nature: a distributed cluster's scheduler and two worker processes start, each
# importing numpy, dask and the package (12 CPU-seconds, a tenth of make test's budget)
@pytest.mark.slow
def test_dask_cluster_gives_the_local_result(mixed, tmp_path):
    pytest.importorskip('distributed')
    import psutil
    paths = cohort.expand([str(mixed)])
    local = cohort.Cohort('evaluate', paths, SETTINGS, tmp_path / 'local', jobs=2,
                          progress=False, stream=io.StringIO()).run()
    cluster = cohort.local_cluster(2)
    try:
        me = psutil.Process()
        listening = [c.laddr.ip for p in [me] + me.children(recursive=True)
                     for c in p.net_connections(kind='inet') if c.status == 'LISTEN']
        assert listening and set(listening) <= {'127.0.0.1'}, listening
        code, out = _cli('evaluate', mixed, '--scheduler', cluster.scheduler_address,
                         '--json', '--summary', tmp_path / 'dask')
        worker_pids = {p.pid for p in me.children(recursive=True)}
    finally:
        cluster.close()
    assert code == 0
    remote = json.loads(out)
    assert remote['engine'] == 'dask' and remote['computed'] == 6

    def comparable(summary):
        return [{k: v for k, v in r.items() if k not in ('worker_pid', 'seconds', 'cached')}
                for r in summary['rows']]

    assert comparable(remote) == comparable(local)
    assert remote['methods'] == local['methods']
    ran_on = {r['worker_pid'] for r in remote['rows'] if 'worker_pid' in r}
    assert os.getpid() not in ran_on and ran_on <= worker_pids  # the cluster's processes


def test_out_and_plot_are_refused_in_a_cohort(mixed, tmp_path, capsys):
    code, _ = _cli('calibrate', mixed, '--method', 'gravity', '--out', tmp_path / 'x.yaml')
    assert code == 2
    assert 'cohort.json' in capsys.readouterr().err


def test_single_recording_is_unchanged(mixed):
    code, out = _cli('evaluate', mixed / 'good1', '--json')
    assert code == 0
    report = json.loads(out)
    assert 'rows' not in report and report['samples'] == 6000


def test_csv_and_npy_recordings_go_through_the_loaders(mixed, tmp_path):
    import numpy as np
    from accel_selfcal.bag import read_recording
    rec = read_recording(mixed / 'good2')
    t_s = (np.asarray(rec.t_ns) - rec.t_ns[0]) / 1e9
    raw = np.asarray(rec.raw, dtype=float)
    folder = tmp_path / 'mixed_formats'
    folder.mkdir()
    rows = '\n'.join(f'{t:.3f},{x:.0f},{y:.0f},{z:.0f}' for t, (x, y, z) in zip(t_s, raw))
    (folder / 'wrist.csv').write_text('t_s,raw_x,raw_y,raw_z\n' + rows + '\n')
    np.save(folder / 'ankle.npy', np.column_stack([t_s, raw]))
    (folder / 'notes.txt').write_text('not a recording: a bare .txt is not scanned\n')
    code, out = _cli('calibrate', folder, '--method', 'gravity', '--units', 'counts',
                     '--json', '--summary', tmp_path / 's')
    assert code == 0
    rows = _by_name(json.loads(out))
    assert set(rows) == {'wrist.csv', 'ankle.npy'}
    assert all(r['status'] == 'ok' for r in rows.values()), rows
    # the same calibration whatever the format
    assert rows['wrist.csv']['offset'] == pytest.approx(rows['ankle.npy']['offset'])
