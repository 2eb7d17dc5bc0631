"""A cohort's ``--apply`` planned by value: each recording's NAME, the outputs made unique,
this run's own outputs left out, the refusals, the key and the reuse rule of a row whose
output was written, and an output's failure kept out of the cache (the runs themselves
are in test/test_apply_faults.py)."""
import hashlib
import io
import os
from pathlib import Path

import pytest

from accel_selfcal import cohort
from accel_selfcal.signal_out import OutputError


def _paths(root, *rels):
    return [str(root / rel) for rel in rels]


def _names(targets, root):
    return {os.path.relpath(p, root): os.path.relpath(t, root) for p, t in targets.items()}


# -- NAME -----------------------------------------------------------------------------------
@pytest.mark.parametrize('path, name', [
    ('d/P01_2024.05.01.csv.gz', 'P01_2024.05.01'),   # only the recording suffix goes
    ('1.5g.csv', '1.5g'),
    ('subj.01.PARQUET', 'subj.01'),                  # in any case
    ('x.tsv.zst', 'x'),                              # the longest suffix, whole
    ('x.csv.gz.csv', 'x.csv.gz'),                    # once
    ('bags/showcase', 'showcase'),                   # a bag folder: its name
    ('notes.txt', 'notes.txt'),
    ('.csv', '.csv'),                                # a suffix alone is a name
    ('/', '/'),
])
def test_a_recordings_name_loses_its_recording_suffix_alone(path, name):
    assert cohort.recording_name(path) == name


# -- the outputs, unique ------------------------------------------------------------------------
def test_unique_names_keep_the_short_name_where_no_other_shares_it(tmp_path):
    paths = _paths(tmp_path, 'a.csv', 'sub/b.csv', 'c.parquet')
    kept, targets, left = cohort.apply_targets(tmp_path / 'out', paths)
    assert (kept, left) == (paths, [])
    assert _names(targets, tmp_path) == {'a.csv': 'out/a.calibrated.parquet',
                                         'sub/b.csv': 'out/b.calibrated.parquet',
                                         'c.parquet': 'out/c.calibrated.parquet'}


def test_unique_names_resolve_the_paths_themselves_or_take_the_callers(tmp_path):
    paths = [str(p) for p in _paths(tmp_path, 'x/s1/a.csv', 'x/s2/a.csv', 'x/c.csv')]
    want = {paths[0]: 's1__a', paths[1]: 's2__a', paths[2]: 'c'}
    assert cohort._unique_names(paths) == want   # noqa: SLF001
    resolved = {p: Path(p).resolve() for p in paths}
    assert cohort._unique_names(paths, resolved) == want   # noqa: SLF001


def test_names_shared_get_the_folders_below_the_common_one_then_the_file_name(tmp_path):
    paths = _paths(tmp_path, 'x/s1/a.csv', 'x/s2/a.csv', 'x/b.csv', 'x/b.csv.gz',
                   'x/s1/b.parquet', 'x/c.csv')
    targets = cohort.apply_targets(tmp_path / 'out', paths)[1]
    # the common folder is x/: its own files have no folder to add, so the file name
    assert _names(targets, tmp_path) == {
        'x/s1/a.csv': 'out/s1__a.calibrated.parquet',
        'x/s2/a.csv': 'out/s2__a.calibrated.parquet',
        'x/b.csv': 'out/b.csv.calibrated.parquet',
        'x/b.csv.gz': 'out/b.csv.gz.calibrated.parquet',
        'x/s1/b.parquet': 'out/s1__b.calibrated.parquet',
        'x/c.csv': 'out/c.calibrated.parquet'}   # (no other c: its short name)


def test_a_pattern_takes_the_name_where_it_says(tmp_path):
    paths = _paths(tmp_path, 's1/a.csv', 's2/a.csv')
    pattern = str(tmp_path / 'o' / '{name}' / 'cal.csv.gz')
    kept, targets, left = cohort.apply_targets(pattern, paths)
    assert _names(targets, tmp_path) == {'s1/a.csv': 'o/s1__a/cal.csv.gz',
                                         's2/a.csv': 'o/s2__a/cal.csv.gz'}
    bag = cohort.apply_targets(str(tmp_path / 'o' / '{name}'), paths[:1])[1]   # bag folders
    assert bag == {paths[0]: str(tmp_path / 'o' / 'a')}


def test_one_recording_by_two_spellings_is_refused(tmp_path):
    (tmp_path / 'a.csv').write_text('x')
    (tmp_path / 'x').mkdir()
    paths = [str(tmp_path / 'a.csv'), os.path.join(str(tmp_path), 'x', '..', 'a.csv')]
    with pytest.raises(cohort.CohortError) as err:
        cohort.apply_targets(tmp_path / 'out', paths)
    assert str(err.value) == (f'{paths[0]} and {paths[1]} would write the same --apply '
                              'output (a.csv): name each recording once')
    assert cohort._unique_names([]) == {}   # noqa: SLF001


def test_no_recording_suffix_ends_another():
    """recording_name takes the first suffix that matches: there is only ever one."""
    for a in cohort.RECORDING_SUFFIXES:
        assert not [b for b in cohort.RECORDING_SUFFIXES if b != a and a.endswith(b)], a


def test_this_runs_outputs_are_left_out_and_the_rest_planned_again(tmp_path):
    paths = _paths(tmp_path, 'a.csv', 'cal/a.calibrated.parquet', 'cal/deep/z.csv', 'b.csv')
    kept, targets, left = cohort.apply_targets(tmp_path / 'cal', paths)
    assert kept == [paths[0], paths[3]] and left == paths[1:3]
    assert _names(targets, tmp_path) == {'a.csv': 'cal/a.calibrated.parquet',
                                         'b.csv': 'cal/b.calibrated.parquet'}
    # beside its recording (a pattern's output, found by the scan of the folder)
    beside = _paths(tmp_path, 'a.csv', 'a.cal.parquet')
    kept, targets, left = cohort.apply_targets(str(tmp_path / '{name}.cal.parquet'), beside)
    assert (kept, left) == (beside[:1], beside[1:])
    assert targets == {beside[0]: str(tmp_path / 'a.cal.parquet')}
    # left out first, then named: the a left has no twin any more (its short name)
    twins = _paths(tmp_path, 'a.csv', 'cal/a.csv')
    kept, targets, _ = cohort.apply_targets(tmp_path / 'cal', twins)
    assert targets == {twins[0]: str(tmp_path / 'cal' / 'a.calibrated.parquet')}


@pytest.mark.parametrize('target, words', [
    ('out/{name}.txt', "--apply out/NAME.txt: name a .csv"),
    ('out/{name}.parquet.gz', 'name a .csv'),
    ('all.csv', "a cohort writes one file per recording: name a folder, or a pattern with "
                "{name} ('out/{name}.csv')"),
    ('all.csv.gz', "('out/{name}.csv.gz')"),
    ('{name}.csv', 'which is a recording of this run'),
])
def test_what_cannot_be_planned_is_refused(tmp_path, monkeypatch, target, words):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(cohort.CohortError) as err:
        cohort.apply_targets(target, ['a.csv', 'b.csv'])
    assert words in str(err.value)


def test_a_folder_with_a_dotted_name_is_a_folder(tmp_path):
    odd = tmp_path / 'run.v2'   # no output format: a folder, made when written
    assert cohort.apply_targets(odd, ['a.csv'])[1] == {'a.csv': str(odd /
                                                                    'a.calibrated.parquet')}
    there = tmp_path / 'cal.parquet'
    there.mkdir()                 # a folder that exists, whatever its name
    assert cohort.apply_targets(there, ['a.csv'])[1] == {'a.csv': str(there /
                                                                      'a.calibrated.parquet')}


# -- the cohort with --apply: its tasks, keys and rows ----------------------------------------
def _cohort(tmp_path, paths, apply, **kw):
    kw.setdefault('jobs', 1)
    kw.setdefault('progress', False)
    kw.setdefault('stream', io.StringIO())
    return cohort.Cohort('calibrate', list(paths), {'method': 'gravity', 'apply': str(apply)},
                         tmp_path / 's', **kw)


def _ok(task, path, size):
    return {'recording': task['path'], 'name': os.path.basename(task['path']),
            'content_sha256': task['content_sha256'], 'key': task['key'],
            'command': 'calibrate', 'status': 'ok', 'error': None, 'error_kind': None,
            'exit': 0, 'seconds': 0.5, 'samples': 3, 'duration_s': None, 'errors_g': {},
            'result': {'apply': {'path': path, 'bytes': size}}}


def test_a_task_carries_its_output_and_its_key_the_outputs_place(tmp_path):
    (tmp_path / 'a.csv').write_bytes(b'aa')
    run = _cohort(tmp_path, [tmp_path / 'a.csv'], tmp_path / 'out')
    (_, task), = run.tasks()[1]
    out = str(tmp_path / 'out' / 'a.calibrated.parquet')
    assert task['apply'] == out and run.targets == {str(tmp_path / 'a.csv'): out}
    digest = hashlib.sha256(b'aa').hexdigest()
    place = hashlib.sha256(str(Path(out).resolve()).encode()).hexdigest()[:8]
    assert task['key'] == f'{digest[:24]}-{run.settings_key}-{place}'
    other = _cohort(tmp_path, [tmp_path / 'a.csv'], tmp_path / 'elsewhere')
    assert other.tasks()[1][0][1]['key'] != task['key']
    plain = cohort.Cohort('calibrate', [tmp_path / 'a.csv'], {'method': 'gravity'},
                          tmp_path / 's', jobs=1)
    assert 'apply' not in plain.tasks()[1][0][1] and plain.targets == {}


def test_a_row_is_reused_only_while_its_output_is_the_file_written(tmp_path):
    (tmp_path / 'a.csv').write_bytes(b'aa')
    run = _cohort(tmp_path, [tmp_path / 'a.csv'], tmp_path / 'out')
    (_, task), = run.tasks()[1]
    out = Path(task['apply'])
    out.parent.mkdir()
    out.write_bytes(b'12345')
    run._store_row(_ok(task, str(out), 5))   # noqa: SLF001
    known, todo = _cohort(tmp_path, [tmp_path / 'a.csv'], tmp_path / 'out').tasks()
    assert todo == [] and known[0]['cached'] is True
    out.write_bytes(b'123')                   # replaced by another file
    assert [i for i, _ in _cohort(tmp_path, [tmp_path / 'a.csv'],
                                  tmp_path / 'out').tasks()[1]] == [0]
    out.unlink()                              # removed
    assert len(_cohort(tmp_path, [tmp_path / 'a.csv'], tmp_path / 'out').tasks()[1]) == 1


@pytest.mark.parametrize('apply, present, size, reused', [
    ({'path': 'P', 'bytes': 5}, True, 5, True),
    ({'path': 'P', 'bytes': None}, True, 9, True),    # a bag folder: no size to compare
    ({'path': 'P'}, True, 9, True),
    ({'path': 'P', 'bytes': 5}, True, 6, False),
    ({'path': 'P', 'bytes': 5}, False, None, False),
    ({'path': 'Q', 'bytes': 5}, True, 5, False),      # another place
    (None, True, 5, False),                          # an ok row that wrote nothing
])
def test_written_by_value(tmp_path, apply, present, size, reused):
    target = tmp_path / 'P'
    if present:
        target.write_bytes(b'x' * size)
    if apply is not None:
        apply = dict(apply, path=str(tmp_path / apply['path']))
    row = {'status': 'ok', 'result': {'apply': apply} if apply is not None else {}}
    assert cohort._written(row, str(target)) is reused   # noqa: SLF001
    assert cohort._written({'status': 'failed', 'result': None}, str(target)) is True   # noqa


def test_a_cohort_of_its_own_outputs_alone_is_refused(tmp_path):
    cal = tmp_path / 'cal'
    with pytest.raises(cohort.CohortError, match='no recording left: every one is an output '
                                                 f'of --apply {cal}'):
        _cohort(tmp_path, [cal / 'a.calibrated.parquet'], cal)


def test_the_outputs_left_out_are_said_and_listed(tmp_path, monkeypatch):
    (tmp_path / 'a.csv').write_bytes(b'aa')
    cal = tmp_path / 'cal'
    left = [cal / f'{k}.calibrated.parquet' for k in 'wxyz']
    stream = io.StringIO()
    run = _cohort(tmp_path, [tmp_path / 'a.csv'] + left, cal, stream=stream)
    monkeypatch.setattr(run, '_compute', lambda todo: iter(
        [(i, _ok(t, t['apply'], None)) for i, t in todo]))
    summary = run.run()
    assert summary['left_out'] == [str(p) for p in left] and summary['recordings'] == 1
    assert (f'calibrate cohort: 4 file(s) left out, outputs of --apply {cal}: '
            f'{left[0]}, {left[1]}, {left[2]} ...\n') in stream.getvalue()
    stream = io.StringIO()   # three: each named, nothing more
    run = _cohort(tmp_path, [tmp_path / 'a.csv'] + left[:3], cal, stream=stream, force=True)
    monkeypatch.setattr(run, '_compute', lambda todo: iter(
        [(i, _ok(t, t['apply'], None)) for i, t in todo]))
    run.run()
    assert (f'calibrate cohort: 3 file(s) left out, outputs of --apply {cal}: '
            f'{left[0]}, {left[1]}, {left[2]}\n') in stream.getvalue()


def test_an_outputs_failure_is_its_own_kind_and_never_stored(tmp_path, monkeypatch):
    def fail(command, path, settings, target=None):
        raise OutputError(f'--apply {target}: Read-only file system')
    monkeypatch.setattr(cohort, '_call_tool', fail)
    task = {'command': 'calibrate', 'path': 'r.csv', 'settings': {'method': 'gravity'},
            'content_sha256': 'd' * 64, 'key': 'k', 'apply': 'o/r.calibrated.parquet'}
    row = cohort.run_one(task)
    assert (row['status'], row['error_kind'], row['exit']) == ('failed', 'output', 2)
    assert row['error'] == '--apply o/r.calibrated.parquet: Read-only file system'
    run = cohort.Cohort('calibrate', [], {'method': 'gravity'}, tmp_path / 's', jobs=1)
    run._store_row(row)   # noqa: SLF001
    assert not (tmp_path / 's' / 'rows').exists()
    seen = []
    monkeypatch.setattr(cohort, '_call_tool', lambda *a: seen.append(a) or {'x': 1})
    cohort.run_one(dict(task, apply=None))
    assert seen == [('calibrate', 'r.csv', {'method': 'gravity'}, None)]


def test_the_worker_makes_the_outputs_folders(tmp_path, monkeypatch):
    """A pattern's folders are made where the output goes, however deep, again and again."""
    seen = []

    class Tool:
        @staticmethod
        def add_arguments(parser):
            parser.add_argument('bag')
            parser.add_argument('--method')
            parser.add_argument('--apply', default=None)

        @staticmethod
        def run(args):
            seen.append(args.apply)
            print('{"ok": 1}')
            return 0
    import importlib
    real = importlib.import_module
    monkeypatch.setattr(importlib, 'import_module',
                        lambda name: Tool if name.endswith('.calibrate') else real(name))
    deep = tmp_path / 'o' / 'a' / 'b' / 'cal.csv'
    for _ in range(2):   # (the second: the folders are there already)
        assert cohort._call_tool('calibrate', 'r.csv', {'method': 'gravity', 'apply': 'x'},   # noqa
                                 str(deep)) == {'ok': 1}
    assert deep.parent.is_dir() and seen == [str(deep)] * 2
