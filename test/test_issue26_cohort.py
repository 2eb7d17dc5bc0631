"""Issue 26 items 2, 8 and 12: cohort workers isolated, cached rows checked, no orphans.

A crash inside a worker is made on purpose (the recording's name says how the worker
dies), in a subprocess, so a failure here never takes pytest down with it.
"""
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from accel_selfcal import cohort

# A cohort run in a subprocess whose run_one dies as the recording's name says; the
# others give a row made from their name (the workers are forked, so they run this one).
SCRIPT = r'''
import json, os, signal, sys, time
from accel_selfcal import cohort

def run_one(task):
    name = os.path.basename(task['path'])
    if name.startswith('segv'):
        os.kill(os.getpid(), signal.SIGSEGV)
    if name.startswith('exit'):
        os._exit(7)
    if name.startswith('slow'):
        time.sleep(120)
    return {'recording': task['path'], 'name': name, 'key': task['key'], 'status': 'ok',
            'command': 'calibrate', 'error': None, 'error_kind': None, 'exit': 0,
            'content_sha256': task['content_sha256'], 'worker_pid': os.getpid(),
            'result': {'n': len(name)}, 'seconds': 0.0, 'samples': len(name),
            'duration_s': 1.0, 'errors_g': {}}

cohort.run_one = run_one
# the summary's figure of these made-up rows is not under test here (test_cohort's and
# test_cohort_plots' are): matplotlib's import and a plot were 0.7 of each run's 1 CPU-s
import accel_selfcal.cohort_plots
accel_selfcal.cohort_plots.plot_cohort = lambda summary, path: None
paths, jobs, summary = json.loads(sys.argv[1])
print('parent', os.getpid(), flush=True)
c = cohort.Cohort('calibrate', paths, {'method': 'gietzelt2008'}, summary, jobs=jobs,
                  progress=False)
out = c.run()
print(json.dumps({r['name']: [r['status'], r['error_kind'], r['error']]
                  for r in out['rows']}), flush=True)
'''


def _cohort(tmp_path, names, jobs, timeout=120):
    paths = []
    for name in names:
        path = tmp_path / name
        path.write_text(name)
        paths.append(str(path))
    proc = subprocess.run([sys.executable, '-c', SCRIPT,
                           json.dumps([paths, jobs, str(tmp_path / 'summary')])],
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.mark.parametrize('jobs', [1, 2])
def test_2_a_worker_killed_by_a_signal_fails_only_its_recording(tmp_path, jobs):
    names = [f'good{k}.csv' for k in range(6)] + ['segv.csv'] + \
        [f'more{k}.csv' for k in range(6)]
    rows = _cohort(tmp_path, names, jobs)
    assert rows['segv.csv'][:2] == ['failed', 'worker']
    assert 'SIGSEGV' in rows['segv.csv'][2]
    assert all(rows[n][0] == 'ok' for n in names if n != 'segv.csv')


def test_2_two_crashes_and_an_exit_each_fail_alone(tmp_path):
    names = ['a.csv', 'segv1.csv', 'b.csv', 'exit.csv', 'segv2.csv', 'c.csv']
    rows = _cohort(tmp_path, names, 2)
    failed = [n for n in names if rows[n][0] == 'failed']
    assert failed == ['segv1.csv', 'exit.csv', 'segv2.csv']
    assert 'status 7' in rows['exit.csv'][2]


def test_2_crash_rows_are_not_cached_and_good_ones_are(tmp_path):
    _cohort(tmp_path, ['good.csv', 'segv.csv'], 2)
    stored = [json.loads(p.read_text()) for p in (tmp_path / 'summary' / 'rows').iterdir()]
    assert [r['name'] for r in stored] == ['good.csv']


def _children(pid):
    out = []
    for entry in pathlib.Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid):
    try:
        state = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def test_12_kill_9_of_the_parent_leaves_no_worker(tmp_path):
    paths = []
    for name in ('slow1.csv', 'slow2.csv', 'slow3.csv'):
        (tmp_path / name).write_text(name)
        paths.append(str(tmp_path / name))
    proc = subprocess.Popen([sys.executable, '-c', SCRIPT,
                             json.dumps([paths, 2, str(tmp_path / 'summary')])],
                            stdout=subprocess.PIPE, text=True)
    try:
        parent = int(proc.stdout.readline().split()[1])
        deadline = time.monotonic() + 60
        workers = []
        while len(workers) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
            workers = _children(parent)
        assert len(workers) == 2
        os.kill(parent, signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers)
    finally:
        if proc.poll() is None:
            proc.kill()


# -- item 8: cached rows are checked before they are trusted ------------------------------
@pytest.mark.parametrize('damage', [
    {'status': None}, {'status': 'weird'}, {'errors_g': 'bad'}, {'errors_g': {'m': 'x'}},
    {'errors_g': {'m': float('nan')}}, {'samples': 'many'}, {'result': None},
    {'duration_s': float('inf')}, {'error_kind': 3}, {'method_errors': []},
])
def test_8_damaged_cached_rows_are_computed_again(tmp_path, damage):
    good = {'key': 'K', 'status': 'ok', 'command': 'calibrate', 'errors_g': {'m': 0.01},
            'samples': 10, 'duration_s': 1.0, 'seconds': 0.1, 'error': None,
            'error_kind': None, 'result': {'offset': [1, 2, 3]}}
    assert cohort.valid_row(good, 'K', 'calibrate')
    row = dict(good)
    for k, v in damage.items():
        if v is None and k == 'status':
            row.pop('status')
        else:
            row[k] = v
    assert not cohort.valid_row(json.loads(json.dumps(row)), 'K', 'calibrate')


def _one_recording(tmp_path):
    import numpy as np
    from accel_selfcal.sim.scenarios import simulate
    rec = simulate('showcase', seed=3, duration=60.0)
    t = (rec.t_ns - rec.t_ns[0]) / 1e9
    path = tmp_path / 'rec.csv'
    np.savetxt(path, np.column_stack([t, rec.raw]), delimiter=',', header='t_s,ax,ay,az',
               comments='', fmt=['%.6f', '%d', '%d', '%d'])
    return path


def _calibrate_cli(*argv):
    # gravity: the paper's method on one minute is implausible, exit 3 (issue 25's rule)
    return subprocess.run([sys.executable, '-m', 'accel_selfcal', 'calibrate', *map(str, argv),
                           '--units', 'counts', '--method', 'gravity', '--json'],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_8_resume_over_damaged_rows_gives_the_fresh_numbers(tmp_path):
    path = _one_recording(tmp_path)
    summary = tmp_path / 's'
    first = _calibrate_cli(path, '--summary', summary, '--jobs', 1)
    assert first.returncode == 0, first.stderr
    fresh = json.loads(first.stdout)['rows'][0]['result']
    (row_file,) = (summary / 'rows').iterdir()
    stored = json.loads(row_file.read_text())
    for damage in ({'status': None}, {'errors_g': 'x'}, {'samples': float('nan')},
                   {'result': dict(fresh, offset=[0.0, 0.0, 0.0])}):
        bad = {k: v for k, v in stored.items() if k != 'status'} if 'status' in damage \
            else dict(stored, **damage)
        row_file.write_text(json.dumps(bad))    # NaN written as the bare constant
        again = _calibrate_cli(path, '--summary', summary, '--jobs', 1)
        assert again.returncode == 0, again.stderr
        assert 'Traceback' not in again.stderr and 'damaged' in again.stderr
        out = json.loads(again.stdout)
        assert out['computed'] == 1 and out['rows'][0]['result'] == fresh
        rewritten = json.loads(row_file.read_text())      # rewritten whole
        assert rewritten['status'] == 'ok' and rewritten['result'] == stored['result']


def test_8_a_symlinked_or_foreign_row_is_not_read(tmp_path):
    row = tmp_path / 'row.json'
    row.write_text('{}')
    link = tmp_path / 'link.json'
    link.symlink_to(row)
    assert cohort._read_own_file(row) == '{}'
    assert cohort._read_own_file(link) is None
    if os.geteuid() == 0:
        os.chown(row, 54321, 54321)
        assert cohort._read_own_file(row) is None


def test_8_summary_folder_of_another_user_is_refused(tmp_path):
    target = tmp_path / 'mine'
    target.mkdir()
    (tmp_path / 'link').symlink_to(target)
    cohort._check_own_folder(tmp_path / 'link')     # this user's link: followed
    (tmp_path / 'file').write_text('x')
    with pytest.raises(cohort.CohortError, match='not a folder'):
        cohort._check_own_folder(tmp_path / 'file')
    if os.geteuid() == 0:
        os.lchown(tmp_path / 'link', 54321, 54321)
        with pytest.raises(cohort.CohortError, match='symlink of uid 54321'):
            cohort._check_own_folder(tmp_path / 'link')
        os.chown(target, 54321, 54321)
        with pytest.raises(cohort.CohortError, match='belongs to uid 54321'):
            cohort._check_own_folder(target)


def test_8_a_changed_byte_in_a_cached_row_is_never_reused(tmp_path):
    c = cohort.Cohort('calibrate', [], {'method': 'gietzelt2008'}, tmp_path / 's',
                      jobs=1, progress=False)
    row = {'key': 'K', 'status': 'ok', 'command': 'calibrate', 'errors_g': {},
           'samples': 10, 'duration_s': 1.0, 'seconds': 0.1, 'error': None,
           'error_kind': None, 'result': {'offset': [134.25, 2.0, 3.0]}}
    c._store_row(row)
    assert c._load_row('K') == row and c.rejected == 0
    path = c._row_path('K')
    path.write_text(path.read_text().replace('134.25', '154.25'))   # still a valid row
    assert c._load_row('K') is None and c.rejected == 1
    path.write_text(path.read_text().replace('"offset"', '"offzet"'))
    assert c._load_row('K') is None
