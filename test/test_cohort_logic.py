"""The cohort's logic by value, without its process pool or real recordings: the rows a
recording, an error or a dead worker gives (``errors_g`` in g), the resume cache (what is
stored, what is reused, what is refused: a worker's death never), the local workers on a
trivial task, the Dask path on a stand-in client, the summary and the command line's exit
codes (issue 30; the runs over real recordings are in test/test_cohort.py).

No rclpy or launch here: the cohort forks its workers (see test/test_launch_run.py)."""
import argparse
import contextlib
import hashlib
import io
import json
import math
import os
import signal
import sys
import threading
import time
import types

import pytest

from accel_selfcal import __version__, cohort
from accel_selfcal.tools import calibrate, evaluate   # noqa: F401 - imported once, not per test
from accel_selfcal.core.errors import InsufficientDataError

TOOLS = 'accel_selfcal.tools.'


class _Os(types.SimpleNamespace):
    """The ``os`` the cohort module sees, with some calls replaced (pytest keeps the real)."""

    def __getattr__(self, name):
        return getattr(os, name)


def _fake_os(monkeypatch, **calls):
    fake = _Os(**calls)
    monkeypatch.setattr(cohort, 'os', fake)
    return fake


def _task(path='/data/rec.csv', command='calibrate', key='k1', digest='d' * 64,
          settings=None):
    return {'command': command, 'path': str(path), 'settings': settings or {'method': 'm'},
            'content_sha256': digest, 'key': key}


def _calibrate_result(off_err=1.0, sens=22.0):
    return {'samples': 10, 'method': 'gravity', 'offset': [128.0 + off_err, 128.0, 128.0],
            'sensitivity': [sens, sens, sens],
            'true_calibration': {'offset': [128.0] * 3, 'sensitivity': [sens] * 3}}


def _ok_row(task, errors=None, duration=None):
    return {'recording': task['path'], 'name': os.path.basename(task['path']),
            'content_sha256': task['content_sha256'], 'key': task['key'],
            'command': task['command'], 'status': 'ok', 'error': None, 'error_kind': None,
            'exit': 0, 'result': {'x': 1}, 'seconds': 0.5, 'samples': 3,
            'duration_s': duration, 'errors_g': dict(errors or {})}


class _FakeTool(types.ModuleType):
    """A stand-in ``accel_selfcal.tools.<command>``: records its args, prints ``lines``."""

    def __init__(self, name, lines=('{"a": 1}',), status=0, exc=None):
        super().__init__(name)
        self.lines, self.status, self.exc, self.seen = list(lines), status, exc, []

    def add_arguments(self, parser):
        parser.add_argument('bag')
        if self.__name__.endswith('calibrate'):
            parser.add_argument('--method', required=True)
        for opt in ('--plot', '--out', '--extra'):
            parser.add_argument(opt, default='given')
        parser.add_argument('--apply', default=None)
        parser.add_argument('--json', action='store_true')

    def run(self, args):
        self.seen.append(argparse.Namespace(**vars(args)))
        if self.exc is not None:
            raise self.exc
        for line in self.lines:
            print(line)
        return self.status


def _fake_tool(monkeypatch, command='calibrate', **kw):
    tool = _FakeTool(TOOLS + command, **kw)
    monkeypatch.setitem(sys.modules, TOOLS + command, tool)
    return tool


# -- the options ----------------------------------------------------------------------------
def test_cohort_options_defaults_and_help():
    parser = argparse.ArgumentParser()
    parser.add_argument('bag')
    cohort.add_arguments(parser)
    ns = parser.parse_args(['b'])
    assert (ns.more_bags, ns.jobs, ns.summary, ns.scheduler, ns.force) == (
        [], None, None, None, False)
    ns = parser.parse_args(['b', 'c', 'd', '--jobs', '3', '--summary', 'S', '--scheduler',
                            'tcp://h:1', '--force'])
    assert (ns.more_bags, ns.jobs, ns.summary, ns.scheduler, ns.force) == (
        ['c', 'd'], 3, 'S', 'tcp://h:1', True)
    with contextlib.redirect_stderr(io.StringIO()), pytest.raises(SystemExit):
        parser.parse_args(['b', '--jobs', '0'])
    helps = {a.dest: (a.help, a.metavar) for a in parser._actions}   # noqa: SLF001
    assert helps['more_bags'] == ('more recordings, directories, globs or list files: a '
                                  'cohort', 'MORE')
    assert helps['jobs'] == ('worker processes (default: the cores)', 'N')
    assert helps['summary'] == ('summary folder: rows, summary.txt, cohort.json, errors.png '
                                '(default: ./cohort_<command>)', 'DIR')
    assert helps['scheduler'] == ('run on this Dask distributed scheduler (tcp://host:port) '
                                  'instead of local processes (pip install '
                                  'accel_selfcal[dask])', 'ADDRESS')
    assert helps['force'][0] == ('recompute every recording (default: reuse rows already '
                                 'written)')
    group = [g for g in parser._action_groups if g.title == 'cohort'][0]   # noqa: SLF001
    assert group.description == (
        'BAG may be a directory of recordings, a glob or a list file (.list, or @FILE); '
        'then every recording is run and one summary written (docs/cohort.md)')


def test_a_list_file_names_paths_relative_to_itself_or_home(tmp_path, monkeypatch):
    monkeypatch.setenv('HOME', str(tmp_path / 'home'))
    (tmp_path / 'home').mkdir()
    (tmp_path / 'home' / 'h.csv').write_text('x')
    (tmp_path / 'lists').mkdir()
    (tmp_path / 'lists' / 'r.csv').write_text('x')
    listing = tmp_path / 'lists' / 'a.LST'
    listing.write_text('~/h.csv\nr.csv#c#d\n  # only a comment\n' + str(tmp_path / 'x.npy')
                       + '\n')
    assert cohort.expand([listing]) == [str(tmp_path / 'home' / 'h.csv'),
                                        str(tmp_path / 'lists' / 'r.csv'),
                                        str(tmp_path / 'x.npy')]
    assert cohort._list_path('plain.csv') is None          # noqa: SLF001
    assert cohort._list_path('@x') == cohort.Path('x')     # noqa: SLF001
    assert cohort._list_path(str(tmp_path / 'no.list')) is None   # noqa: SLF001 - not a file
    assert not cohort._is_collection(str(tmp_path / 'lists' / 'r.csv'))   # noqa: SLF001
    assert cohort._is_collection(str(tmp_path / 'lists'))   # noqa: SLF001
    assert not cohort.is_recording_dir(tmp_path)
    (tmp_path / 'metadata.yaml').mkdir()                   # a folder of that name: no bag
    assert not cohort.is_recording_dir(tmp_path)


def test_command_settings_are_the_commands_own_defaults_and_hash_pins_the_version():
    got = cohort.command_settings('calibrate', ['--method', 'gravity', '--window-size', '30'])
    assert got['method'] == 'gravity' and got['window_size'] == 30
    assert 'bag' not in got and 'json' not in got and 'more_bags' not in got
    assert cohort.command_settings('evaluate')['methods'] == ['gietzelt2008', 'gravity',
                                                              'streaming']
    settings = {'b': 1, 'a': [1, 2]}
    text = json.dumps({'command': 'evaluate', 'settings': settings, 'version': __version__,
                       'schema': cohort.SCHEMA_VERSION}, sort_keys=True, default=str)
    assert cohort.settings_hash('evaluate', settings) == \
        hashlib.sha256(text.encode()).hexdigest()[:16]


# -- one recording's row ----------------------------------------------------------------------
def test_run_one_gives_the_tools_json_and_the_row_figures(monkeypatch, tmp_path):
    tool = _fake_tool(monkeypatch, lines=['noise', json.dumps(_calibrate_result())])
    monkeypatch.setenv('ACCEL_SELFCAL_PROGRESS', '1')
    task = _task(tmp_path / 'wrist.csv', settings={'method': 'gravity', 'extra': 5})
    row = cohort.run_one(task)
    assert os.environ['ACCEL_SELFCAL_PROGRESS'] == '0'
    seconds = row.pop('seconds')
    assert 0.0 <= seconds < 5.0 and seconds == round(seconds, 4)
    assert row == {'recording': str(tmp_path / 'wrist.csv'), 'name': 'wrist.csv',
                   'content_sha256': 'd' * 64, 'key': 'k1', 'command': 'calibrate',
                   'status': 'ok', 'error': None, 'error_kind': None, 'exit': 0,
                   'worker_pid': os.getpid(), 'result': _calibrate_result(),
                   'samples': 10, 'duration_s': None, 'method': 'gravity',
                   'offset': [129.0, 128.0, 128.0], 'sensitivity': [22.0] * 3,
                   'offset_error_counts': 1.0, 'sensitivity_error': 0.0,
                   'errors_g': {'gravity': 1.0 / 22.0}, 'still_error_g': None}
    (args,) = tool.seen
    assert (args.bag, args.method, args.extra, args.json, args.cohort_item) == (
        str(tmp_path / 'wrist.csv'), 'gravity', 5, True, True)
    assert (args.plot, args.out, args.apply) == (None, None, None)


def test_a_calibrate_rows_errors_g_is_in_g_not_counts():
    """issue 30: 1 count of offset error at 49.3 counts/g is 0.0203 g (not 0.5, not 1)."""
    result = {'samples': 5, 'method': 'gravity', 'offset': [128.5, 127.0, 128.0],
              'sensitivity': [49.3, 49.3, 49.3],
              'true_calibration': {'offset': [128.0, 128.0, 128.0],
                                   'sensitivity': [49.3, 49.3, 49.3]}}
    out = cohort._figures('calibrate', result)   # noqa: SLF001
    assert out['errors_g'] == {'gravity': pytest.approx(1.0 / 49.3, rel=1e-12)}
    assert out['offset_error_counts'] == 1.0 and out['sensitivity_error'] == 0.0
    # a negative sensitivity (an axis mounted the other way) is still an error in g > 0
    flipped = dict(result, true_calibration={'offset': [128.0] * 3,
                                             'sensitivity': [-49.3, 49.3, 49.3]},
                   sensitivity=[-49.3, 49.3, 49.3])
    assert cohort._figures('calibrate', flipped)['errors_g']['gravity'] == \
        pytest.approx(1.0 / 49.3, rel=1e-12)   # noqa: SLF001
    # gain error adds at 1 g: 2 % on x with no offset error
    gain = dict(result, offset=[128.0] * 3, sensitivity=[49.3 * 1.02, 49.3, 49.3 * 0.99])
    out = cohort._figures('calibrate', gain)   # noqa: SLF001
    assert out['errors_g']['gravity'] == pytest.approx(0.02, rel=1e-9)
    assert out['sensitivity_error'] == pytest.approx(0.02, rel=1e-9)
    # and the summary's statistics are those figures, in g
    run = cohort.Cohort('calibrate', [], {'method': 'gravity'}, '/nonexistent/s', jobs=1)
    rows = [dict(_ok_row(_task()), **cohort._figures('calibrate', result))]   # noqa: SLF001
    stats = run.summarise(rows, 1.0)['methods']['gravity']
    assert stats == {'n': 1, 'mean': pytest.approx(1 / 49.3), 'median': pytest.approx(1 / 49.3),
                     'p90': pytest.approx(1 / 49.3), 'max': pytest.approx(1 / 49.3)}


def test_figures_of_evaluate_take_the_first_against_and_skip_empty_entries():
    result = {'samples': 4, 'duration_s': 2.0, 'methods': {
        'a': None, 'b': {'error_vs_reference_g': 0.2}, 'c': {'error_vs_truth_g': 0.1},
        'd': {'error': 'no'}}}
    out = cohort._figures('evaluate', result)   # noqa: SLF001
    assert out == {'samples': 4, 'duration_s': 2.0, 'error_against': 'reference',
                   'method_errors': {'d': 'no'},
                   'errors_g': {'a': None, 'b': 0.2, 'c': 0.1, 'd': None}}
    assert cohort._figures('evaluate', {'samples': 1, 'methods': None}) == {   # noqa: SLF001
        'samples': 1, 'duration_s': None, 'error_against': None, 'method_errors': {},
        'errors_g': {}}
    assert cohort._figures('evaluate', {}) == {'samples': None, 'duration_s': None,   # noqa
                                               'errors_g': {}}
    assert cohort._method_error({'error_vs_truth_g': 0.0}) == (0.0, 'truth')   # noqa: SLF001
    assert cohort._method_error({'still_window_error_g': 0.3}) == (0.3, 'still windows')   # noqa
    assert cohort._method_error({'x': 1}) == (None, None)   # noqa: SLF001


@pytest.mark.parametrize('exc,kind,code,reason', [
    (InsufficientDataError('too short'), 'insufficient', 3, 'too short'),
    (OSError('gone'), 'unreadable', 2, 'gone'),
    (ValueError(' bad header \n'), 'unreadable', 2, 'bad header'),
    (EOFError(), 'unreadable', 2, 'EOFError'),
    (KeyError('k'), 'crash', 1, "KeyError: 'k'"),
    (ZeroDivisionError(), 'crash', 1, 'ZeroDivisionError: ZeroDivisionError'),
])
def test_run_one_turns_each_error_into_its_kind_and_exit(monkeypatch, exc, kind, code, reason):
    _fake_tool(monkeypatch, exc=exc)
    row = cohort.run_one(_task())
    assert (row['status'], row['error_kind'], row['exit'], row['error']) == (
        'failed', kind, code, reason)
    assert row['result'] is None and row['errors_g'] == {} and row['samples'] is None
    assert row['key'] == 'k1' and row['worker_pid'] == os.getpid()


def test_call_tool_refuses_a_status_or_no_json(monkeypatch):
    _fake_tool(monkeypatch, status=3)
    row = cohort.run_one(_task())
    assert (row['error_kind'], row['error']) == ('crash',
                                                 'RuntimeError: calibrate exited with status 3')
    _fake_tool(monkeypatch, lines=['  ', ''])
    row = cohort.run_one(_task())
    assert row['error'] == 'RuntimeError: calibrate printed no JSON'
    tool = _fake_tool(monkeypatch, 'evaluate', lines=['{"samples": 7}', '{"samples": 8}'])
    row = cohort.run_one(_task(command='evaluate', settings={'extra': 1}))
    assert row['status'] == 'ok' and row['result'] == {'samples': 8} and row['samples'] == 8
    assert tool.seen[0].extra == 1


def test_call_tool_gives_each_recording_its_own_output_and_no_plot(monkeypatch, tmp_path):
    tool = _fake_tool(monkeypatch)
    out = cohort._call_tool('calibrate', tmp_path / 'in' / 'wrist.csv.gz',   # noqa: SLF001
                            {'method': 'gravity', 'apply': str(tmp_path / 'cal')})
    assert out == {'a': 1}
    (args,) = tool.seen
    assert args.plot is None and args.out is None
    assert args.apply == str(tmp_path / 'cal' / 'wrist.calibrated.parquet')
    assert (tmp_path / 'cal').is_dir()
    cohort._call_tool('calibrate', 'r.csv', {'method': 'gravity', 'apply': None})   # noqa
    assert tool.seen[1].apply is None


def test_a_real_recording_runs_through_the_command_in_process(tmp_path):
    rec = tmp_path / 'still.csv'
    rows = ''.join(f'{k * 0.05:.2f},0,0,1\n' for k in range(40))
    rec.write_text('t,ax_g,ay_g,az_g\n' + rows)
    task = _task(rec, command='evaluate', settings=cohort.command_settings('evaluate'))
    row = cohort.run_one(task)
    assert row['status'] == 'ok' and row['samples'] == 40
    assert row['duration_s'] == pytest.approx(1.95)
    assert set(row['errors_g']) == {'gietzelt2008', 'gravity', 'streaming'}
    assert 'gietzelt2008' in row['method_errors']


# -- the rows the parent makes ------------------------------------------------------------------
def test_a_dead_workers_row_and_an_unreadable_row():
    task = _task('/d/x.csv', command='evaluate')
    row = cohort._dead_worker_row(task, 'why')   # noqa: SLF001
    assert row == {'recording': '/d/x.csv', 'name': 'x.csv', 'content_sha256': 'd' * 64,
                   'key': 'k1', 'command': 'evaluate', 'status': 'failed', 'error': 'why',
                   'error_kind': 'worker', 'exit': 1, 'result': None, 'seconds': None,
                   'samples': None, 'duration_s': None, 'errors_g': {}}
    lost = cohort._worker_row(task, KeyError('w'))   # noqa: SLF001
    assert lost['error'] == "the worker process died: KeyError: 'w'"
    assert lost['error_kind'] == 'worker'
    run = cohort.Cohort('evaluate', [], {}, '/nonexistent/s', jobs=1)
    row = run._unreadable_row('/d/y.csv', OSError(13, 'Permission denied'))   # noqa: SLF001
    assert row == {'recording': '/d/y.csv', 'name': 'y.csv', 'content_sha256': None,
                   'key': None, 'command': 'evaluate', 'status': 'failed',
                   'error': 'cannot read /d/y.csv: Permission denied',
                   'error_kind': 'unreadable', 'exit': 2, 'result': None, 'seconds': 0.0,
                   'cached': False, 'samples': None, 'duration_s': None, 'errors_g': {}}
    assert run._unreadable_row('z', OSError('plain'))['error'] == \
        'cannot read z: plain'   # noqa: SLF001 - no strerror: the text
    assert run._unreadable_row('z', ValueError('v'))['error'] == 'cannot read z: v'   # noqa
    assert cohort._name('/a/b/') == 'b' and cohort._name('/') == '/'   # noqa: SLF001


def test_death_reasons_name_the_signal_or_the_status():
    def proc(code):
        return types.SimpleNamespace(exitcode=code)
    assert cohort._death_reason(proc(-9)) == (   # noqa: SLF001
        'the worker process running this recording was killed by SIGKILL (the recording '
        'was not read; the other recordings are not affected)')
    assert 'killed by signal 99 (' in cohort._death_reason(proc(-99))   # noqa: SLF001
    assert cohort._death_reason(proc(7)) == (   # noqa: SLF001
        'the worker process running this recording exited with status 7 before it gave a row')
    assert 'exited with status None before' in cohort._death_reason(proc(None))   # noqa
    assert 'exited with status 0 before' in cohort._death_reason(proc(0))   # noqa: SLF001


# -- the resume cache ---------------------------------------------------------------------------
def _cohort(tmp_path, paths=(), command='calibrate', **kw):
    kw.setdefault('jobs', 1)
    kw.setdefault('progress', False)
    kw.setdefault('stream', io.StringIO())
    return cohort.Cohort(command, list(paths), {'method': 'gravity'}, tmp_path / 's', **kw)


def test_a_worker_death_row_is_never_stored(tmp_path):
    """issue 30: a row of a dead worker is not the recording's result: never cached."""
    run = _cohort(tmp_path)
    run._store_row(cohort._dead_worker_row(_task(key='kdead'), 'killed'))   # noqa: SLF001
    assert not (tmp_path / 's' / 'rows').exists()
    run._store_row(dict(_ok_row(_task(key=None))))     # noqa: SLF001 - no key: nothing
    assert not (tmp_path / 's' / 'rows').exists()
    failed = dict(_ok_row(_task(key='kfail')), status='failed', error='x',
                  error_kind='insufficient', result=None)
    run._store_row(failed)   # noqa: SLF001 - the recording's own failure is its result
    assert [p.name for p in (tmp_path / 's' / 'rows').iterdir()] == ['kfail.json']


def test_a_stored_row_is_reused_only_while_it_is_intact(tmp_path):
    run = _cohort(tmp_path)
    row = dict(_ok_row(_task(key='k1')), cached=False, row_sha256='stale', errors_g={'g': 0.5})
    run._store_row(row)   # noqa: SLF001
    path = tmp_path / 's' / 'rows' / 'k1.json'
    text = path.read_text()
    stored = json.loads(text)
    assert 'cached' not in stored and stored['row_sha256'] == cohort._row_digest(stored)   # noqa
    assert text == json.dumps(stored, sort_keys=True)   # canonical: sorted, one line
    body = {k: v for k, v in stored.items() if k != 'row_sha256'}
    assert stored['row_sha256'] == hashlib.sha256(
        json.dumps(body, sort_keys=True).encode()).hexdigest()
    want = {k: v for k, v in row.items() if k not in ('cached', 'row_sha256')}
    assert run._load_row('k1') == want and run.rejected == 0   # noqa: SLF001
    assert run._load_row('k2') is None and run.rejected == 0   # noqa: SLF001 - absent
    # one changed byte: refused (and counted)
    path.write_text(text.replace('"samples": 3', '"samples": 4'))
    assert run._load_row('k1') is None and run.rejected == 1   # noqa: SLF001
    for bad in ('{"key": "k1", "x": NaN}', '[' * 100000, 'not json', '[]'):
        path.write_text(bad)
        assert run._load_row('k1') is None   # noqa: SLF001
    assert run.rejected == 5
    with pytest.raises(ValueError, match='NaN in a cached row'):
        cohort._refuse_constant('NaN')   # noqa: SLF001
    # another key's row under this name, or the other command's: refused
    run._store_row(dict(_ok_row(_task(key='k3'))))   # noqa: SLF001
    os.replace(tmp_path / 's' / 'rows' / 'k3.json', path)
    assert run._load_row('k1') is None   # noqa: SLF001
    run._store_row(dict(_ok_row(_task(key='k1'))))   # noqa: SLF001
    other = _cohort(tmp_path, command='evaluate')
    assert other._load_row('k1') is None and other.rejected == 1   # noqa: SLF001


def test_tasks_reuse_the_cache_unless_forced(tmp_path):
    (tmp_path / 'a.csv').write_bytes(b'aa')
    (tmp_path / 'b.csv').write_bytes(b'bb')
    paths = [tmp_path / 'a.csv', tmp_path / 'gone.csv', tmp_path / 'b.csv']
    run = _cohort(tmp_path, paths)
    known, todo = run.tasks()
    assert list(known) == [1] and known[1]['error_kind'] == 'unreadable'
    key_a = hashlib.sha256(b'aa').hexdigest()[:24] + '-' + run.settings_key
    assert [i for i, _ in todo] == [0, 2]
    assert todo[0][1] == {'command': 'calibrate', 'path': str(paths[0]),
                          'settings': {'method': 'gravity'},
                          'content_sha256': hashlib.sha256(b'aa').hexdigest(), 'key': key_a}
    run._store_row(_ok_row(todo[0][1]))   # noqa: SLF001
    (tmp_path / 'moved.csv').write_bytes(b'aa')      # the same content under another name
    again = _cohort(tmp_path, [tmp_path / 'moved.csv', paths[2]])
    known, todo = again.tasks()
    assert [i for i, _ in todo] == [1] and list(known) == [0]
    assert known[0]['cached'] is True and known[0]['key'] == key_a
    assert known[0]['recording'] == str(tmp_path / 'moved.csv')
    assert known[0]['name'] == 'moved.csv'
    forced = _cohort(tmp_path, [tmp_path / 'moved.csv'], force=True)
    known, todo = forced.tasks()
    assert known == {} and [i for i, _ in todo] == [0]


def test_the_cohort_object_keeps_its_settings(tmp_path, monkeypatch):
    with pytest.raises(cohort.CohortError, match="no cohort run for 'bogus'"):
        cohort.Cohort('bogus', [], {}, tmp_path)
    monkeypatch.setattr(cohort, 'default_jobs', lambda: 5)
    settings = {'method': 'gravity'}
    run = cohort.Cohort('calibrate', (p for p in ['x']), settings, str(tmp_path / 's'),
                        force=1)
    settings['method'] = 'changed'
    assert run.paths == ['x'] and run.settings == {'method': 'gravity'}
    assert run.jobs == 5 and run.force is True and run.scheduler is None
    assert run.summary_dir == tmp_path / 's' and run.rows_dir == tmp_path / 's' / 'rows'
    assert run.stream is sys.stderr and run.progress is None
    assert (run.computed, run.reused, run.rejected) == (0, 0, 0)
    assert run.settings_key == cohort.settings_hash('calibrate', {'method': 'gravity'})
    assert cohort.Cohort('evaluate', [], {}, tmp_path, jobs='3').jobs == 3


# -- a whole run, its workers replaced by an in-process stand-in --------------------------------
def _in_process(monkeypatch, rows_of):
    """Replace the process pool: each task's row is ``rows_of(task)``, yielded in reverse."""
    calls = []

    def compute(todo, jobs):
        calls.append(([i for i, _ in todo], jobs))
        for index, task in reversed(list(todo)):
            yield index, rows_of(task)
    monkeypatch.setattr(cohort, 'compute_isolated', compute)
    monkeypatch.setattr('accel_selfcal.cohort_plots.plot_cohort',
                        lambda summary, path: open(path, 'wb').write(b'PNG'))
    return calls


def test_a_run_computes_stores_and_resumes_in_order(tmp_path, monkeypatch):
    for name in 'abc':
        (tmp_path / f'{name}.csv').write_bytes(name.encode())
    paths = [tmp_path / f'{n}.csv' for n in 'abc'] + [tmp_path / 'gone.csv']

    def rows_of(task):
        if task['path'].endswith('b.csv'):
            return cohort._dead_worker_row(task, 'killed')   # noqa: SLF001
        return _ok_row(task, {'gravity': 0.01 if 'a.csv' in task['path'] else 0.03},
                       duration=3600.0)
    calls = _in_process(monkeypatch, rows_of)
    stream = io.StringIO()
    run = _cohort(tmp_path, paths, jobs=2, stream=stream)
    summary = run.run()
    assert calls == [([0, 1, 2], 2)]
    assert [r['name'] for r in summary['rows']] == ['a.csv', 'b.csv', 'c.csv', 'gone.csv']
    assert [r['status'] for r in summary['rows']] == ['ok', 'failed', 'ok', 'failed']
    assert [r['cached'] for r in summary['rows']] == [False] * 4
    assert (summary['computed'], summary['reused'], summary['ok'], summary['failed']) == (
        3, 0, 2, 2)
    assert summary['hours_of_data'] == 2.0
    assert summary['methods']['gravity']['n'] == 2
    assert summary['methods']['gravity']['mean'] == pytest.approx(0.02)
    stored = sorted(p.name for p in (tmp_path / 's' / 'rows').iterdir())
    assert len(stored) == 2 and not [s for s in stored if 'b.csv' in s]   # b's death: not kept
    on_disk = json.loads((tmp_path / 's' / 'cohort.json').read_text())
    assert on_disk == summary
    assert (tmp_path / 's' / 'summary.txt').read_text() == cohort.format_table(summary)
    assert (tmp_path / 's' / 'errors.png').read_bytes() == b'PNG'
    assert stream.getvalue().splitlines()[-1] == (
        f'calibrate cohort: 4 recordings, 2 ok, 2 failed; 3 computed, 0 reused in '
        f'{summary["wall_s"]:.1f} s; summary in {tmp_path / "s"}')

    # again: a and c reused, b (the dead worker's) computed again
    calls.clear()
    rows_again = _in_process(monkeypatch, lambda task: _ok_row(task, {'gravity': 0.05}))
    again = _cohort(tmp_path, paths, jobs=2)
    summary = again.run()
    assert rows_again == [([1], 2)]
    assert [r['cached'] for r in summary['rows']] == [True, False, True, False]
    assert (summary['computed'], summary['reused'], summary['ok']) == (1, 2, 3)
    assert summary['methods']['gravity']['max'] == 0.05

    # a damaged row is said on the stream and computed again; nothing to do: nothing computed
    first = sorted((tmp_path / 's' / 'rows').iterdir())[0]
    first.write_text(first.read_text().replace('"ok"', '"failed"'))
    stream = io.StringIO()
    third = _cohort(tmp_path, paths, jobs=2, stream=stream)
    summary = third.run()
    assert (summary['computed'], summary['reused']) == (1, 2)
    assert stream.getvalue().splitlines()[0] == (
        f'calibrate cohort: 1 cached row(s) in {tmp_path / "s" / "rows"} damaged: computed '
        'again')
    calls = _in_process(monkeypatch, lambda task: pytest.fail('nothing to compute'))
    summary = _cohort(tmp_path, paths[:1]).run()
    assert calls == [] and summary['reused'] == 1 and summary['computed'] == 0


def test_a_run_refuses_another_users_summary_folder(tmp_path, monkeypatch):
    _in_process(monkeypatch, _ok_row)
    (tmp_path / 's').mkdir()
    (tmp_path / 's' / 'rows').write_text('a file')
    with pytest.raises(cohort.CohortError, match='rows exists and is not a folder'):
        _cohort(tmp_path, [tmp_path / 'x']).run()


def test_summary_of_still_window_errors_counts_the_ok_rows_that_have_them(tmp_path):
    run = _cohort(tmp_path)
    rows = [dict(_ok_row(_task(key='1')), still_error_g={'before': 0.04, 'after': 0.002}),
            dict(_ok_row(_task(key='2')), still_error_g={'before': 0.02, 'after': 0.004}),
            dict(_ok_row(_task(key='3')), still_error_g=None),
            dict(_ok_row(_task(key='4')), status='failed',
                 still_error_g={'before': 9.0, 'after': 9.0})]
    got = run.summarise(rows, 1.0)['still_window_error_g']
    assert got['before'] == {'n': 2, 'mean': pytest.approx(0.03), 'median': pytest.approx(0.03),
                             'p90': pytest.approx(0.038), 'max': 0.04}
    assert got['after'] == {'n': 2, 'mean': pytest.approx(0.003),
                            'median': pytest.approx(0.003), 'p90': pytest.approx(0.0038),
                            'max': 0.004}


def test_summary_of_constructed_rows(tmp_path):
    run = _cohort(tmp_path, jobs=3)
    rows = [_ok_row(_task(key='1'), {'g': 0.1, 'm': None}, duration=1800.0),
            _ok_row(_task(key='2'), {'g': 0.3}, duration=None),
            dict(_ok_row(_task(key='3'), {'g': 9.0}, duration=7200.0), status='failed')]
    run.computed, run.reused = 2, 1
    got = run.summarise(rows, 1.23456)
    assert got == {
        'schema': 'accel_selfcal/cohort', 'version': 1, 'command': 'calibrate',
        'settings': {'method': 'gravity'}, 'settings_key': run.settings_key,
        'recordings': 3, 'ok': 2, 'failed': 1, 'computed': 2, 'reused': 1,
        'engine': 'processes', 'scheduler': None, 'jobs': 3, 'wall_s': 1.235,
        'hours_of_data': 0.5,
        'methods': {'g': {'n': 2, 'mean': pytest.approx(0.2), 'median': pytest.approx(0.2),
                          'p90': pytest.approx(0.28), 'max': 0.3},
                    'm': {'n': 0, 'mean': None, 'median': None, 'p90': None, 'max': None}},
        'still_window_error_g': {when: {'n': 0, 'mean': None, 'median': None, 'p90': None,
                                        'max': None} for when in ('before', 'after')},
        'left_out': [],
        'summary_dir': str(tmp_path / 's'),
        'files': {'table': str(tmp_path / 's' / 'summary.txt'),
                  'json': str(tmp_path / 's' / 'cohort.json'),
                  'plot': str(tmp_path / 's' / 'errors.png')},
        'rows': rows}
    dask = _cohort(tmp_path, scheduler='tcp://127.0.0.1:1')
    got = dask.summarise([dict(rows[0], errors_g=None)], 0.0)
    assert (got['engine'], got['scheduler'], got['jobs'], got['methods']) == (
        'dask', 'tcp://127.0.0.1:1', None, {})
    assert round(1 / 3, 4) == run.summarise([_ok_row(_task(), duration=1200.0)],
                                            0)['hours_of_data']
    assert run.summarise([_ok_row(_task(), duration=1.0)], 0)['hours_of_data'] == \
        round(1 / 3600, 4)
    weird = cohort.Cohort('evaluate', [], {'p': cohort.Path('/x')}, tmp_path, jobs=1)
    assert weird.summarise([], 0)['settings'] == {'p': '/x'}


def test_write_summary_writes_the_three_files(tmp_path, monkeypatch):
    drawn = []
    monkeypatch.setattr('accel_selfcal.cohort_plots.plot_cohort',
                        lambda summary, path: drawn.append((summary, path)))
    run = _cohort(tmp_path / 'deep' / 'er')
    summary = run.summarise([_ok_row(_task(), {'g': 0.25})], 0.5)
    run.write_summary(summary)
    folder = tmp_path / 'deep' / 'er' / 's'
    text = (folder / 'cohort.json').read_text()
    assert json.loads(text) == summary and text.endswith('}\n') and '\n "schema"' in text
    assert (folder / 'summary.txt').read_text() == cohort.format_table(summary)
    assert drawn == [(summary, folder / 'errors.png')]


# -- the Dask path, on a stand-in client ----------------------------------------------------------
class _Future:
    def __init__(self, fn, arg):
        self.fn, self.arg = fn, arg

    def result(self):
        return self.fn(self.arg)


def _fake_distributed(monkeypatch, fail_connect=None):
    seen = {'submits': [], 'closed': 0}

    class Client:
        def __init__(self, address, **kw):
            if fail_connect is not None:
                raise fail_connect
            seen['client'] = (address, kw)
            self.loop = 'LOOP'

        def submit(self, fn, task, **kw):
            seen['submits'].append((fn, task['path'], kw))
            return _Future(fn, task)

        def close(self):
            seen['closed'] += 1

    def as_completed(futures, loop=None):
        seen['loop'] = loop
        return list(reversed(futures))

    def local_cluster(**kw):
        seen['cluster'] = kw
        return 'CLUSTER'
    mod = types.ModuleType('distributed')
    mod.Client, mod.as_completed, mod.LocalCluster = Client, as_completed, local_cluster
    monkeypatch.setitem(sys.modules, 'distributed', mod)
    return seen


def test_the_dask_path_submits_each_task_once_and_names_a_lost_worker(tmp_path, monkeypatch):
    seen = _fake_distributed(monkeypatch)

    def run_one(task):
        if task['path'] == 'b':
            raise OSError('worker lost')
        return {'row': task['path']}
    monkeypatch.setattr(cohort, 'run_one', run_one)
    run = _cohort(tmp_path, scheduler='tcp://127.0.0.1:9')
    got = list(run._compute([(0, _task('a', key='ka')), (3, _task('b', key='kb'))]))   # noqa
    assert got[0] == (3, cohort._worker_row(_task('b', key='kb'), OSError('worker lost')))   # noqa
    assert got[1] == (0, {'row': 'a'})
    assert seen['client'] == ('tcp://127.0.0.1:9', {'timeout': 30, 'set_as_default': False})
    assert [(p, kw) for _, p, kw in seen['submits']] == [
        ('a', {'key': 'accel-selfcal-ka-0', 'pure': False, 'retries': 1}),
        ('b', {'key': 'accel-selfcal-kb-3', 'pure': False, 'retries': 1})]
    assert seen['submits'][0][0] is run_one
    assert seen['loop'] == 'LOOP' and seen['closed'] == 1
    assert list(run._compute([])) == []   # noqa: SLF001 - nothing to do: no client
    assert seen['closed'] == 1
    assert cohort.local_cluster(3) == 'CLUSTER'
    assert seen['cluster'] == {'n_workers': 3, 'threads_per_worker': 1, 'processes': True,
                               'host': '127.0.0.1', 'dashboard_address': '127.0.0.1:0',
                               'worker_dashboard_address': None, 'silence_logs': 40}


def test_the_dask_path_says_what_is_missing(tmp_path, monkeypatch):
    run = _cohort(tmp_path, scheduler='tcp://127.0.0.1:9')
    _fake_distributed(monkeypatch, fail_connect=TimeoutError('no answer'))
    with pytest.raises(cohort.CohortError, match='cannot reach the Dask scheduler '
                       'tcp://127.0.0.1:9: no answer'):
        list(run._compute([(0, _task())]))   # noqa: SLF001
    _fake_distributed(monkeypatch, fail_connect=OSError('refused'))
    with pytest.raises(cohort.CohortError, match='refused'):
        list(run._compute([(0, _task())]))   # noqa: SLF001
    monkeypatch.setitem(sys.modules, 'distributed', None)
    with pytest.raises(cohort.CohortError, match='--scheduler needs Dask'):
        list(run._compute([(0, _task())]))   # noqa: SLF001


# -- the local workers, on a trivial task ------------------------------------------------------
def _trivial(task):
    """A worker's task: exit, die of a signal, print, or give a row naming its process."""
    what = os.path.basename(task['path'])
    if what == 'exit7':
        os._exit(7)
    if what == 'kill':
        os.kill(os.getpid(), signal.SIGKILL)
    if what == 'print':
        os.write(1, b'stray output\n')   # at the descriptor, as a library's C code does
    if what == 'late':        # gives its row, then dies before its next task
        threading.Timer(0.05, os._exit, args=(3,)).start()
    return {'path': task['path'], 'pid': os.getpid(),
            'sigint': signal.getsignal(signal.SIGINT) == signal.SIG_IGN}


def _bounded(fn, limit=3.0):
    """Return ``fn()`` run in a thread, failing the test when it takes over ``limit`` s.

    The whole use of a pool goes in one ``fn``: a worker asks to die with the thread that
    started it (PR_SET_PDEATHSIG follows the thread), so the pool lives in that thread."""
    out = []
    thread = threading.Thread(target=lambda: out.append(fn()), daemon=True)
    thread.start()
    thread.join(limit)
    if thread.is_alive():
        pytest.fail(f'the worker pool did not finish in {limit} s')
    return out[0]


def test_local_workers_isolate_a_death_and_take_one_task_each(monkeypatch, capfd):
    import multiprocessing
    monkeypatch.setattr(cohort, 'run_one', _trivial)
    names = ['ok0', 'exit7', 'ok2', 'kill', 'print', 'ok5']
    todo = [(i, _task(n)) for i, n in enumerate(names)]
    got = _bounded(lambda: dict(cohort.compute_isolated(todo, 2)))
    assert sorted(got) == list(range(6))
    for i in (0, 2, 4, 5):
        assert got[i]['path'] == names[i] and got[i]['sigint'] is True
        assert got[i]['pid'] != os.getpid()
    assert got[1] == cohort._dead_worker_row(todo[1][1], (   # noqa: SLF001
        'the worker process running this recording exited with status 7 before it gave a row'))
    assert got[3]['error_kind'] == 'worker' and 'killed by SIGKILL' in got[3]['error']
    # two at a time: workers are reused, a dead one replaced
    assert len({got[i]['pid'] for i in (0, 2, 4, 5)}) <= 4
    out, err = capfd.readouterr()
    assert 'stray output' not in out and 'stray output' in err   # never in the --json
    assert not multiprocessing.active_children()
    assert _bounded(lambda: dict(cohort.compute_isolated([(0, _task('a'))], 0)))[0][
        'path'] == 'a'   # at least one job
    assert list(cohort.compute_isolated([], 2)) == []


def _arrow_threads(task):
    import pyarrow
    return {'path': task['path'], 'arrow_threads': pyarrow.cpu_count(),
            'omp': os.environ.get('OMP_NUM_THREADS')}


def test_several_workers_each_decode_on_one_arrow_thread_and_a_lone_one_on_all(monkeypatch):
    pyarrow = pytest.importorskip('pyarrow')
    monkeypatch.delenv('OMP_NUM_THREADS', raising=False)
    monkeypatch.setattr(cohort, 'run_one', _arrow_threads)
    mine = pyarrow.cpu_count()
    todo = [(i, _task(f'r{i}')) for i in range(2)]
    many = _bounded(lambda: dict(cohort.compute_isolated(todo, 2)))
    assert [many[i]['arrow_threads'] for i in (0, 1)] == [1, 1]
    assert [many[i]['omp'] for i in (0, 1)] == ['1', '1']
    lone = _bounded(lambda: dict(cohort.compute_isolated(todo, 1)))
    assert [lone[i]['arrow_threads'] for i in (0, 1)] == [mine, mine]
    assert [lone[i]['omp'] for i in (0, 1)] == [None, None]
    assert pyarrow.cpu_count() == mine and 'OMP_NUM_THREADS' not in os.environ


def test_one_arrow_thread_sizes_an_imported_arrow_and_one_imported_later(monkeypatch):
    sized = []
    monkeypatch.setitem(sys.modules, 'pyarrow',
                        types.SimpleNamespace(set_cpu_count=sized.append))
    monkeypatch.setenv('OMP_NUM_THREADS', '8')
    cohort._one_arrow_thread()   # noqa: SLF001
    assert sized == [1] and os.environ['OMP_NUM_THREADS'] == '1'
    monkeypatch.delitem(sys.modules, 'pyarrow')
    monkeypatch.delenv('OMP_NUM_THREADS')
    cohort._one_arrow_thread()   # noqa: SLF001 - not imported: the size its import takes
    assert sized == [1] and os.environ['OMP_NUM_THREADS'] == '1'


def test_a_worker_of_several_sizes_arrow_before_its_first_task(monkeypatch):
    import multiprocessing
    done = []

    class Exit(Exception):
        pass
    monkeypatch.setattr(cohort.signal, 'signal', lambda s, h: None)
    monkeypatch.setattr(cohort, '_die_with_parent', lambda p: done.append('parent'))
    monkeypatch.setattr(cohort, '_one_arrow_thread', lambda: done.append('one thread'))
    _fake_os(monkeypatch, _exit=lambda code: (_ for _ in ()).throw(Exit()),
             dup2=lambda a, b: None)
    for one_core, want in ((True, ['parent', 'one thread']), (False, ['parent'])):
        done.clear()
        parent, child = multiprocessing.Pipe()
        parent.close()
        with pytest.raises(Exit):
            cohort._worker_main(child, 1, one_core)   # noqa: SLF001
        assert done == want
    done.clear()
    parent, child = multiprocessing.Pipe()
    parent.close()
    with pytest.raises(Exit):
        cohort._worker_main(child, 1)   # noqa: SLF001 - one worker: Arrow as it is
    assert done == ['parent']


class _FinalizedIn:
    """Cyclic garbage that records, in a file, the process its finalizer ran in."""

    def __init__(self, path):
        self.path = path
        self.me = self   # a cycle: only the collector frees it

    def __del__(self):
        with open(self.path, 'a') as f:
            f.write(f'{os.getpid()}\n')


def _collecting(task):
    import gc
    gc.collect()
    return {'path': task['path'], 'pid': os.getpid()}


def test_a_worker_never_collects_the_garbage_it_inherited(monkeypatch, tmp_path):
    # the parent's uncollected garbage (an undestroyed ROS node, in the suite: SIGSEGV in
    # the worker's collector) is frozen out of the workers' collections, not finalized there
    import gc
    monkeypatch.setattr(cohort, 'run_one', _collecting)
    marker = tmp_path / 'finalized'
    gc.disable()
    try:
        _FinalizedIn(marker)
        got = _bounded(lambda: dict(cohort.compute_isolated(
            [(i, _task(f'r{i}')) for i in range(3)], 2)))
        assert len(got) == 3 and all(r['pid'] != os.getpid() for r in got.values())
        assert not marker.exists()   # no worker ran its finalizer
        assert not gc.get_freeze_count()   # the parent is unfrozen after each start
        gc.collect()
    finally:
        gc.enable()
    assert marker.read_text() == f'{os.getpid()}\n'   # the parent collected it, once


def test_one_job_runs_tasks_one_after_another_in_one_worker(monkeypatch):
    import multiprocessing
    monkeypatch.setattr(cohort, 'run_one', _trivial)

    def one_job():
        gen = cohort.compute_isolated([(i, _task(f'r{i}')) for i in range(3)], 1)
        got = [next(gen) for _ in range(3)]
        gen.close()
        return got, multiprocessing.active_children()
    got, left = _bounded(one_job)
    assert [i for i, _ in got] == [0, 1, 2] and [r['path'] for _, r in got] == [
        'r0', 'r1', 'r2']
    assert len({r['pid'] for _, r in got}) == 1
    assert left == []

    def closed_early():   # its workers are stopped; while they run they are daemons
        gen = cohort.compute_isolated([(i, _task(f'r{i}')) for i in range(4)], 2)
        next(gen)
        workers = multiprocessing.active_children()
        gen.close()
        return [w.daemon for w in workers], multiprocessing.active_children()
    assert _bounded(closed_early) == ([True, True], [])


def test_a_worker_that_died_idle_is_replaced_before_its_next_task(monkeypatch):
    import multiprocessing
    monkeypatch.setattr(cohort, 'run_one', _trivial)

    def late():
        gen = cohort.compute_isolated([(0, _task('late')), (1, _task('next'))], 1)
        first = next(gen)
        time.sleep(0.3)    # it has died since: the task cannot be sent to it
        return first, next(gen), list(gen), multiprocessing.active_children()
    first, second, rest, left = _bounded(late)
    assert first[0] == 0 and first[1]['path'] == 'late'
    assert second[0] == 1 and second[1]['path'] == 'next'
    assert second[1]['pid'] != first[1]['pid']
    assert rest == [] and left == []


def _wait_for(*paths, limit=3.0):
    end = time.monotonic() + limit
    while not all(os.path.exists(p) for p in paths) and time.monotonic() < end:
        time.sleep(0.005)


def _gated(task):
    """A worker's task: die or give its row when told, or hold (files beside its path)."""
    where, what = os.path.split(task['path'])
    if what in ('die', 'row'):
        _wait_for(os.path.join(where, 'start'))
    if what == 'die':
        open(os.path.join(where, 'died'), 'w').close()
        os._exit(7)
    if what == 'hold':
        _wait_for(os.path.join(where, 'go'))
    if what == 'row':
        open(os.path.join(where, 'rowed'), 'w').close()
    return {'path': what, 'pid': os.getpid()}


def test_a_death_seen_with_other_rows_leaves_no_row_waiting_for_a_new_worker(monkeypatch,
                                                                             tmp_path):
    # one wait sees a worker dead and another's row: both are taken before the next task is
    # sent, so it goes to the worker that is idle again instead of a newly forked one
    monkeypatch.setattr(cohort, 'run_one', _gated)
    names = ['quick', 'die', 'row', 'hold', 'next']
    todo = [(i, _task(tmp_path / n)) for i, n in enumerate(names)]

    def run():
        gen = cohort.compute_isolated(todo, 3)
        got = [next(gen)]                  # quick: the other two wait for it
        (tmp_path / 'start').write_text('')
        _wait_for(tmp_path / 'died', tmp_path / 'rowed')
        time.sleep(0.2)                    # the death and the row are both at the pipes
        got += [next(gen), next(gen)]      # (hold holds its worker meanwhile)
        (tmp_path / 'go').write_text('')
        return got + list(gen)
    got = dict(_bounded(run))
    assert sorted(got) == [0, 1, 2, 3, 4] and 'pid' not in got[1]
    assert [got[i]['path'] for i in (0, 2, 3, 4)] == ['quick', 'row', 'hold', 'next']
    assert got[3]['pid'] == got[0]['pid'] and got[4]['pid'] == got[2]['pid']
    assert len({got[i]['pid'] for i in (0, 2, 3, 4)}) == 2


def test_without_fork_the_workers_are_spawned(monkeypatch):
    import multiprocessing
    asked = []
    real = multiprocessing.get_context

    def get_context(method=None):
        asked.append(method)
        if method == 'fork':
            raise ValueError('no fork here')
        return real('fork')       # (spawned workers would not see the stand-in task)
    monkeypatch.setattr(multiprocessing, 'get_context', get_context)
    monkeypatch.setattr(cohort, 'run_one', _trivial)
    got = _bounded(lambda: list(cohort.compute_isolated([(0, _task('a'))], 1)))
    assert asked == ['fork', 'spawn'] and got[0][1]['path'] == 'a'


def test_a_worker_serves_until_its_pipe_closes(monkeypatch):
    """The worker's loop in this process (its exits and its set-up recorded, not done)."""
    import multiprocessing
    done = []

    class Exit(BaseException):
        pass

    def fake_exit(code):
        done.append(('exit', code))
        raise Exit
    fake = _fake_os(monkeypatch, _exit=fake_exit, dup2=lambda a, b: done.append(('dup2', a, b)))
    monkeypatch.setattr(cohort.signal, 'signal', lambda s, h: done.append(('signal', s, h)))
    monkeypatch.setattr(cohort, '_die_with_parent', lambda p: done.append(('parent', p)))
    monkeypatch.setattr(cohort, 'run_one', lambda task: {'did': task['path']})
    parent, child = multiprocessing.Pipe()
    parent.send(_task('one'))
    parent.send(_task('two'))
    parent.close()
    with pytest.raises(Exit):
        cohort._worker_main(child, 4242)   # noqa: SLF001
    assert done == [('signal', signal.SIGINT, signal.SIG_IGN), ('parent', 4242),
                    ('dup2', 2, 1), ('exit', 0)]
    # the rows went back; a parent gone when the row is sent: exit 0 too
    parent, child = multiprocessing.Pipe()
    parent.send(_task('three'))
    done.clear()

    class Gone:
        def recv(self):
            return child.recv()

        def send(self, row):
            done.append(('sent', row))
            raise OSError('broken pipe')
    with pytest.raises(Exit):
        cohort._worker_main(Gone(), 1)   # noqa: SLF001
    assert done[-2:] == [('sent', {'did': 'three'}), ('exit', 0)]
    fake.dup2 = lambda a, b: (_ for _ in ()).throw(OSError())
    parent, child = multiprocessing.Pipe()
    parent.close()
    with pytest.raises(Exit):
        cohort._worker_main(child, 1)   # noqa: SLF001 - no dup2: serves all the same


def test_a_worker_asks_to_die_with_its_parent(monkeypatch):
    import ctypes
    calls = []

    class Libc:
        def prctl(self, *args):
            calls.append(args)
    monkeypatch.setattr(ctypes, 'CDLL', lambda name, use_errno: calls.append(
        ('cdll', name, use_errno)) or Libc())
    _fake_os(monkeypatch, _exit=lambda code: calls.append(('exit', code)))
    cohort._die_with_parent(os.getppid())   # noqa: SLF001
    assert calls == [('cdll', None, True), (1, int(signal.SIGKILL), 0, 0, 0)]
    calls.clear()
    cohort._die_with_parent(os.getppid() + 100000)   # noqa: SLF001 - already gone
    assert calls[-1] == ('exit', 0)
    calls.clear()
    monkeypatch.setattr(ctypes, 'CDLL', lambda name, use_errno: (_ for _ in ()).throw(
        OSError()))
    cohort._die_with_parent(os.getppid())   # noqa: SLF001 - no libc: carries on
    assert calls == []
    monkeypatch.setattr(cohort.sys, 'platform', 'darwin')
    monkeypatch.setattr(ctypes, 'CDLL', lambda *a, **k: pytest.fail('no prctl off Linux'))
    cohort._die_with_parent(os.getppid())   # noqa: SLF001


def test_reap_closes_and_kills_only_a_live_worker():
    calls = []

    class Proc:
        def __init__(self, alive):
            self.alive = alive

        def is_alive(self):
            return self.alive

        def kill(self):
            calls.append('kill')

        def join(self, timeout):
            calls.append(('join', timeout))

    class Conn:
        def __init__(self, exc=None):
            self.exc = exc

        def close(self):
            calls.append('close')
            if self.exc:
                raise self.exc
    cohort._reap(Proc(True), Conn())   # noqa: SLF001
    assert calls == ['close', 'kill', ('join', 5.0)]
    calls.clear()
    cohort._reap(Proc(False), Conn(OSError()))   # noqa: SLF001
    assert calls == ['close', ('join', 5.0)]


# -- checks of a cached row and of the summary folder ---------------------------------------------
def test_valid_row_checks_every_field_the_summary_reads():
    good = dict(_ok_row(_task(key='k')), errors_g={'g': 0.1, 'h': None}, duration_s=2.0,
                method_errors={'x': 'y'})
    assert cohort.valid_row(good, 'k', 'calibrate')
    assert cohort.valid_row({k: v for k, v in good.items() if k != 'command'}, 'k',
                            'calibrate')
    failed = dict(good, status='failed', error='e', error_kind='crash', result=None)
    assert cohort.valid_row(failed, 'k', 'calibrate')
    assert cohort.valid_row(dict(good, method_errors=None), 'k', 'calibrate')
    assert cohort.valid_row(dict(good, samples=None, seconds=None, duration_s=None,
                                 error='ok text'), 'k', 'calibrate')
    bad = [('key', 'other'), ('command', 'evaluate'), ('status', 'maybe'),
           ('errors_g', None), ('errors_g', [0.1]), ('errors_g', {1: 0.1}),
           ('errors_g', {'g': 'x'}), ('errors_g', {'g': True}), ('errors_g', {'g': math.inf}),
           ('samples', 1.5), ('samples', True), ('samples', '3'), ('duration_s', math.nan),
           ('duration_s', '2'), ('seconds', -math.inf), ('error', 3), ('error_kind', 1),
           ('result', None), ('result', [1]), ('method_errors', ['x'])]
    for field, value in bad:
        assert not cohort.valid_row(dict(good, **{field: value}), 'k', 'calibrate'), field
    assert not cohort.valid_row(dict(failed, error_kind=None), 'k', 'calibrate')
    assert not cohort.valid_row([good], 'k', 'calibrate')
    assert not cohort.valid_row({k: v for k, v in good.items() if k != 'status'}, 'k',
                                'calibrate')
    assert cohort._finite_or_none(0) and cohort._finite_or_none(-2.5)   # noqa: SLF001
    assert not cohort._finite_or_none(False)   # noqa: SLF001


def _foreign(path, monkeypatch, uid=12345):
    """Make ``path`` another user's: chown it as root, else pretend to be someone else."""
    if os.geteuid() == 0:
        os.lchown(path, uid, uid)
    else:
        real = os.geteuid()
        _fake_os(monkeypatch, geteuid=lambda: real + uid)


def test_the_summary_folder_must_be_this_users(tmp_path, monkeypatch):
    cohort._check_own_folder(tmp_path / 'absent')   # noqa: SLF001 - made later
    cohort._check_own_folder(tmp_path)   # noqa: SLF001
    (tmp_path / 'link').symlink_to(tmp_path)
    cohort._check_own_folder(tmp_path / 'link')   # noqa: SLF001 - this user's own link
    (tmp_path / 'file').write_text('x')
    with pytest.raises(cohort.CohortError, match='file exists and is not a folder'):
        cohort._check_own_folder(tmp_path / 'file')   # noqa: SLF001
    (tmp_path / 'dangling').symlink_to(tmp_path / 'nowhere')
    with pytest.raises(cohort.CohortError, match='cannot use .*dangling: No such file'):
        cohort._check_own_folder(tmp_path / 'dangling')   # noqa: SLF001
    with pytest.raises(cohort.CohortError, match='cannot use .*: Not a directory'):
        cohort._check_own_folder(tmp_path / 'file' / 'sub')   # noqa: SLF001
    (tmp_path / 'theirs').mkdir()
    (tmp_path / 'theirlink').symlink_to(tmp_path / 'theirs')
    if os.geteuid() == 0:
        os.lchown(tmp_path / 'theirs', 1, 1)     # uid 1: not root, not this user
        with pytest.raises(cohort.CohortError, match='theirs belongs to uid 1: give'):
            cohort._check_own_folder(tmp_path / 'theirs')   # noqa: SLF001
        os.lchown(tmp_path / 'theirlink', 1, 1)
        with pytest.raises(cohort.CohortError, match='theirlink is a symlink of uid 1: never'):
            cohort._check_own_folder(tmp_path / 'theirlink')   # noqa: SLF001
    else:
        _foreign(tmp_path / 'theirs', monkeypatch)
        with pytest.raises(cohort.CohortError, match='is a symlink of uid'):
            cohort._check_own_folder(tmp_path / 'theirlink')   # noqa: SLF001
        with pytest.raises(cohort.CohortError, match='belongs to uid'):
            cohort._check_own_folder(tmp_path / 'theirs')   # noqa: SLF001


def test_a_cached_file_is_read_only_when_it_is_this_users_own(tmp_path, monkeypatch):
    f = tmp_path / 'r.json'
    f.write_bytes('{"é": 1}'.encode())
    assert cohort._read_own_file(f) == '{"é": 1}'   # noqa: SLF001
    assert cohort._read_own_file(tmp_path / 'absent') is None   # noqa: SLF001
    (tmp_path / 'link.json').symlink_to(f)
    assert cohort._read_own_file(tmp_path / 'link.json') is None   # noqa: SLF001
    assert cohort._read_own_file(tmp_path) is None   # noqa: SLF001 - a folder
    (tmp_path / 'latin.json').write_bytes(b'\xe9')
    assert cohort._read_own_file(tmp_path / 'latin.json') is None   # noqa: SLF001
    big = tmp_path / 'big.json'
    with open(big, 'wb') as handle:
        handle.truncate((64 << 20) + 1)        # sparse: nothing written
    assert cohort._read_own_file(big) is None   # noqa: SLF001
    with open(big, 'wb') as handle:
        handle.truncate(64 << 20)
    assert len(cohort._read_own_file(big)) == 64 << 20   # noqa: SLF001
    big.unlink()
    _foreign(f, monkeypatch)
    assert cohort._read_own_file(f) is None   # noqa: SLF001


def test_default_jobs_are_the_usable_cores(monkeypatch):
    fake = _fake_os(monkeypatch, sched_getaffinity=lambda pid: {0, 3, 5} if pid == 0 else {0})
    assert cohort.default_jobs() == 3
    fake.sched_getaffinity = lambda pid: set()
    assert cohort.default_jobs() == 1

    def no_affinity(pid):
        raise OSError
    fake.sched_getaffinity = no_affinity
    fake.cpu_count = lambda: 6
    assert cohort.default_jobs() == 6
    fake.cpu_count = lambda: None
    assert cohort.default_jobs() == 1

    def absent(pid):
        raise AttributeError('sched_getaffinity')
    fake.sched_getaffinity, fake.cpu_count = absent, lambda: 0
    assert cohort.default_jobs() == 1
    fake.cpu_count = lambda: 4
    assert cohort.default_jobs() == 4


def test_table_lists_methods_and_failures_exactly():
    stats = cohort._stats([0.01, 0.02, 0.03])   # noqa: SLF001
    summary = {'command': 'calibrate', 'recordings': 1, 'ok': 1, 'failed': 0, 'computed': 0,
               'reused': 1, 'hours_of_data': 0.04, 'wall_s': 0.05, 'engine': 'dask',
               'methods': {'gravity': stats, 'none': cohort._stats([])},   # noqa: SLF001
               'rows': [{'name': 'longer-name', 'status': 'ok', 'samples': 5,
                         'duration_s': 36.0, 'errors_g': None}]}
    lines = cohort.format_table(summary).split('\n')
    assert lines == [
        'calibrate cohort: 1 recordings, 1 ok, 0 failed (0 computed, 1 reused; 0.0 h of data;'
        ' 0.1 s on dask)',
        '',
        'recording    status  samples  hours  gravity  none',
        'longer-name  ok      5        0.01   -        -   ',
        '',
        'error in g per method over the recordings (against truth where the recording has '
        'it, else the reference, else GGIR\'s still windows):',
        '  method        n     mean    median  p90     max',
        '  gravity       3     0.020   0.020   0.028   0.030',
        '  none          0     -       -       -       -',
        '']
    bare = dict(summary, methods={}, rows=[])
    assert cohort.format_table(bare).split('\n')[2:] == [
        'recording  status  samples  hours', '']


# -- the command line ---------------------------------------------------------------------------
def _args(bag, **kw):
    base = dict(bag=str(bag), more_bags=[], jobs=1, scheduler=None, summary=None,
                force=False, json=False, out=None, plot=None, method='gravity')
    base.update(kw)
    return argparse.Namespace(**base)


def test_run_cli_prints_one_json_or_the_table_and_exits_3_when_all_fail(tmp_path, monkeypatch):
    _in_process(monkeypatch, lambda task: _ok_row(task, {'gravity': 0.02}))
    (tmp_path / 'a.csv').write_bytes(b'a')
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cohort.run_cli('calibrate', _args(
            tmp_path / 'a.csv', json=True, more_bags=[str(tmp_path / 'gone.csv')],
            summary=str(tmp_path / 's')))
    assert code == 0
    (line,) = out.getvalue().splitlines()
    summary = json.loads(line)
    assert [r['name'] for r in summary['rows']] == ['a.csv', 'gone.csv']
    assert summary['settings'] == {'method': 'gravity'} and summary['jobs'] == 1
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cohort.run_cli('calibrate', _args(tmp_path / 'a.csv', force=True))
    assert code == 0 and out.getvalue() == (tmp_path / 'cohort_calibrate' /
                                            'summary.txt').read_text()
    assert json.loads((tmp_path / 'cohort_calibrate' / 'cohort.json').read_text())[
        'computed'] == 1
    # every one failed: exit 3 with the reasons; the table first unless --json
    for as_json in (False, True):
        out = io.StringIO()
        with contextlib.redirect_stdout(out), pytest.raises(InsufficientDataError) as err:
            cohort.run_cli('evaluate', _args(tmp_path / 'x.csv', json=as_json,
                                             more_bags=[str(tmp_path / 'y.csv')],
                                             summary=str(tmp_path / 'f')))
        assert str(err.value) == (f'every recording failed (2: unreadable); the rows and '
                                  f'their reasons are in {tmp_path / "f" / "cohort.json"}')
        assert (out.getvalue() == '') is as_json
        if not as_json:
            assert out.getvalue().startswith('evaluate cohort: 2 recordings, 0 ok, 2 failed')
    for bad, match in (({'out': 'x.yaml'}, '--out names one params file'),
                       ({'plot': 'p.png'}, '--plot draws one recording')):
        with pytest.raises(cohort.CohortError, match=match):
            cohort.run_cli('calibrate', _args(tmp_path / 'a.csv', **bad))
    with pytest.raises(cohort.CohortError, match='matches nothing'):
        cohort.run_cli('calibrate', _args(tmp_path / 'missing*'))


# -- what make mutate's first run of this file left (issue 30) --------------------------------
def test_jobs_of_one_is_the_least():
    assert cohort._positive_int('1') == 1   # noqa: SLF001
    assert cohort._positive_int(' 2 ') == 2   # noqa: SLF001


def test_a_summary_folder_in_a_scanned_folder_is_skipped_whole(tmp_path):
    for name in ('old/rows/k.json', 'old/cohort.json', 'old/wrist.calibrated.csv',
                 'rowsonly/rows/k.json', 'rowsonly/a.csv', 'jsononly/cohort.json',
                 'jsononly/b.csv', 'filerows/rows', 'filerows/cohort.json', 'filerows/c.csv'):
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text('x')
    got = [p[len(str(tmp_path)) + 1:] for p in cohort.expand([tmp_path])]
    assert got == ['filerows/c.csv', 'jsononly/b.csv', 'rowsonly/a.csv']


def test_a_rows_seconds_are_its_own_run_time_to_a_tenth_of_a_millisecond(monkeypatch):
    _fake_tool(monkeypatch)
    clock = iter([100.0, 100.123456])
    monkeypatch.setattr(cohort, 'time', types.SimpleNamespace(perf_counter=lambda: next(clock)))
    row = cohort.run_one(_task())
    assert row['seconds'] == 0.1235 and isinstance(row['seconds'], float)


def test_a_run_draws_its_bar_where_asked_and_times_itself(tmp_path, monkeypatch):
    for name in 'ab':
        (tmp_path / f'{name}.csv').write_bytes(name.encode())
    _in_process(monkeypatch, _ok_row)
    clock = iter([50.0, 52.5, 53.0])
    monkeypatch.setattr(cohort, 'time', types.SimpleNamespace(perf_counter=lambda: next(clock)))
    stream = io.StringIO()
    paths = [tmp_path / 'a.csv', tmp_path / 'b.csv', tmp_path / 'gone.csv']
    summary = _cohort(tmp_path, paths, progress=True, stream=stream).run()
    assert summary['wall_s'] == 2.5
    text = stream.getvalue()
    assert 'calibrate cohort: 100%' in text and '| 3/3 [' in text, text
    assert '4/3' not in text and '5/3' not in text
    quiet = io.StringIO()
    clock = iter([0.0, 1.0])
    _cohort(tmp_path, paths, progress=False, stream=quiet).run()
    assert '%|' not in quiet.getvalue()


def test_a_cached_row_with_a_nan_or_without_its_digest_is_refused(tmp_path):
    run = _cohort(tmp_path)
    run._store_row(_ok_row(_task(key='k1')))   # noqa: SLF001
    path = tmp_path / 's' / 'rows' / 'k1.json'
    text = path.read_text()
    assert '"result": {"x": 1}' in text
    for constant in ('NaN', 'Infinity', '-Infinity'):
        path.write_text(text.replace('"result": {"x": 1}', f'"result": {{"x": {constant}}}'))
        assert run._load_row('k1') is None   # noqa: SLF001
    stored = json.loads(text)
    del stored['row_sha256']
    path.write_text(json.dumps(stored))
    assert run._load_row('k1') is None and run.rejected == 4   # noqa: SLF001


def test_the_summary_never_holds_a_nan(tmp_path, monkeypatch):
    monkeypatch.setattr('accel_selfcal.cohort_plots.plot_cohort', lambda summary, path: None)
    run = _cohort(tmp_path)
    summary = run.summarise([_ok_row(_task())], 0.5)
    with pytest.raises(ValueError):
        run.write_summary(dict(summary, wall_s=math.nan))
    assert not (tmp_path / 's' / 'cohort.json').exists()


def test_a_local_cluster_has_two_workers_by_default(monkeypatch):
    seen = _fake_distributed(monkeypatch)
    cohort.local_cluster()
    assert seen['cluster']['n_workers'] == 2


class _Conn:
    """A worker's end of the pipe: ``tasks`` to receive, then EOF; ``send`` may fail."""

    def __init__(self, tasks, send_error=None):
        self.tasks, self.sent, self.send_error = list(tasks), [], send_error

    def recv(self):
        if not self.tasks:
            raise EOFError
        return self.tasks.pop(0)

    def send(self, row):
        if self.send_error is not None:
            raise self.send_error
        self.sent.append(row)


def test_a_worker_exits_0_at_the_end_of_its_pipe_or_when_its_row_cannot_go(monkeypatch):
    exits = []

    class Exit(BaseException):
        pass

    def fake_exit(code):
        exits.append(code)
        raise Exit
    _fake_os(monkeypatch, _exit=fake_exit, dup2=lambda a, b: None)
    monkeypatch.setattr(cohort.signal, 'signal', lambda s, h: None)
    monkeypatch.setattr(cohort, '_die_with_parent', lambda parent: None)
    monkeypatch.setattr(cohort, 'run_one', lambda task: {'did': task['path']})
    conn = _Conn([_task('a'), _task('b')])
    with pytest.raises(Exit):
        cohort._worker_main(conn, 1)   # noqa: SLF001
    assert conn.sent == [{'did': 'a'}, {'did': 'b'}] and exits == [0]
    for error in (OSError('gone'), ValueError('cannot pickle')):
        exits.clear()
        conn = _Conn([_task('c'), _task('d')], send_error=error)
        with pytest.raises(Exit):
            cohort._worker_main(conn, 1)   # noqa: SLF001
        assert exits == [0] and conn.tasks == [_task('d')]   # stopped at the first


def test_the_table_shows_hours_and_lists_each_failure():
    summary = {'command': 'evaluate', 'recordings': 2, 'ok': 1, 'failed': 1, 'computed': 2,
               'reused': 0, 'hours_of_data': 50.0, 'wall_s': 1.0, 'engine': 'processes',
               'methods': {},
               'rows': [{'name': 'long', 'status': 'ok', 'samples': 9,
                         'duration_s': 180000.0, 'errors_g': {}},
                        {'name': 'bad', 'status': 'failed', 'samples': None,
                         'duration_s': None, 'errors_g': {}, 'error': 'no file',
                         'error_kind': 'unreadable'}]}
    lines = cohort.format_table(summary).split('\n')
    assert lines[3].split() == ['long', 'ok', '9', '50.00']
    assert lines[5:] == ['', 'failed:', '  bad: [unreadable] no file', '']


def test_run_cli_passes_its_options_to_the_cohort(tmp_path, monkeypatch):
    _in_process(monkeypatch, lambda task: _ok_row(task, {'gravity': 0.02}))
    (tmp_path / 'a.csv').write_bytes(b'a')
    monkeypatch.chdir(tmp_path)
    bare = argparse.Namespace(bag=str(tmp_path / 'a.csv'), more_bags=None, jobs=2,
                              scheduler=None, summary=None, force=False, json=True)

    def cli(args):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            assert cohort.run_cli('calibrate', args) == 0
        return json.loads(out.getvalue())
    summary = cli(bare)    # no --out or --plot options at all: nothing refused
    assert summary['summary_dir'] == str(tmp_path / 'cohort_calibrate')
    assert (summary['jobs'], summary['computed'], summary['settings']) == (2, 1, {})
    assert cli(bare)['reused'] == 1
    assert cli(argparse.Namespace(**dict(vars(bare), force=True)))['computed'] == 1
    seen = _fake_distributed(monkeypatch)
    monkeypatch.setattr(cohort, 'run_one', lambda task: _ok_row(task))
    remote = cli(argparse.Namespace(**dict(vars(bare), scheduler='tcp://127.0.0.1:7',
                                           force=True)))
    assert remote['engine'] == 'dask' and seen['client'][0] == 'tcp://127.0.0.1:7'
