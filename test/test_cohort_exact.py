"""The cohort's pure parts by value: what a folder, glob or list expands to, the content hash,
the settings and their hash, the figures of a row, the statistics and the table (from
make mutate's survivors; the runs themselves are in test/test_cohort.py)."""
import argparse
import hashlib
import math

import pytest

from accel_selfcal import cohort


def _touch(path, data=b'x'):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def test_expand_a_folder_scans_recordings_in_order(tmp_path):
    root = tmp_path / 'data'
    for name in ('b.csv', 'a.mcap', 'c.npy', 'notes.txt', '.hidden.csv', 'd.CSV.GZ',
                 'sub/e.tsv', 'sub/.dot/f.csv', 'bag1/metadata.yaml', 'bag1/x.db3',
                 'old/rows/r.json', 'old/cohort.json', 'keep/rows/r.csv'):
        _touch(root / name)
    got = cohort.expand([root])
    rel = [str(p)[len(str(root)) + 1:] for p in got]
    # a folder's bags and files, then its subfolders (sorted); hidden entries and cohort
    # summary folders (rows/ beside cohort.json) skipped
    assert rel == ['bag1', 'a.mcap', 'b.csv', 'c.npy', 'd.CSV.GZ', 'keep/rows/r.csv',
                   'sub/e.tsv'], rel
    assert cohort.expand([root / 'bag1']) == [str(root / 'bag1')]


def test_expand_lists_globs_duplicates_and_missing(tmp_path):
    a = _touch(tmp_path / 'a.csv')
    b = _touch(tmp_path / 'x' / 'b.csv')
    listing = tmp_path / 'my.list'
    listing.write_text(f'# a comment\n a.csv  # trailing\n\n{b}\nx/b.csv\n')
    assert cohort.expand([listing]) == [str(a), str(b)]          # once each
    other = tmp_path / 'names.txt'
    other.write_text('a.csv\n')
    assert cohort.expand([f'@{other}', a]) == [str(a)]
    assert cohort.expand([tmp_path / '*.csv']) == [str(a)]
    assert cohort.expand([str(tmp_path / '?')]) == [str(b)]       # a glob hit that is a folder
    assert cohort.expand([tmp_path / 'gone.csv']) == [str(tmp_path / 'gone.csv')]
    with pytest.raises(cohort.CohortError, match='matches nothing'):
        cohort.expand([tmp_path / 'z*.csv'])
    with pytest.raises(cohort.CohortError, match='no list file'):
        cohort.expand(['@' + str(tmp_path / 'absent.list')])
    (tmp_path / 'empty').mkdir()
    with pytest.raises(cohort.CohortError, match='no recording found in'):
        cohort.expand([tmp_path / 'empty'])


def test_what_counts_as_a_cohort(tmp_path):
    def args(bag, **kw):
        base = dict(bag=str(bag), more_bags=[], jobs=None, scheduler=None, summary=None)
        base.update(kw)
        return argparse.Namespace(**base)
    one = _touch(tmp_path / 'one.csv')
    assert not cohort.wanted(args(one))
    assert cohort.wanted(args(one, more_bags=['x']))
    assert cohort.wanted(args(one, jobs=1))
    assert cohort.wanted(args(one, scheduler='tcp://x'))
    assert cohort.wanted(args(one, summary='s'))
    assert not cohort.wanted(args(one, summary='s', cohort_item=True))
    assert cohort.wanted(args(tmp_path))
    _touch(tmp_path / 'bag' / 'metadata.yaml')
    assert not cohort.wanted(args(tmp_path / 'bag'))
    assert cohort.wanted(args(tmp_path / '*.csv'))
    assert not cohort.wanted(args(tmp_path / 'missing.csv'))
    lst = _touch(tmp_path / 'r.LIST', b'one.csv\n')
    assert cohort.wanted(args(lst))
    assert cohort.wanted(args('@whatever'))
    assert not cohort.wanted(args('@'))


def test_positive_int_option():
    assert cohort._positive_int('3') == 3   # noqa: SLF001 - the --jobs type
    for bad, match in (('0', 'must be >= 1'), ('-2', 'must be >= 1'), ('x', 'not an integer')):
        with pytest.raises(argparse.ArgumentTypeError, match=match):
            cohort._positive_int(bad)   # noqa: SLF001


def test_content_hash_of_files_and_folders(tmp_path):
    data = bytes(range(256)) * 5000     # more than one read block
    f = _touch(tmp_path / 'f.bin', data)
    assert cohort.content_hash(f) == hashlib.sha256(data).hexdigest()
    bag = tmp_path / 'bag'
    _touch(bag / 'metadata.yaml', b'm')
    _touch(bag / 'd' / 'x.db3', b'dd')
    want = hashlib.sha256()
    for rel, content in (('d/x.db3', b'dd'), ('metadata.yaml', b'm')):
        want.update(rel.encode() + b'\0')
        want.update(content)
    assert cohort.content_hash(bag) == want.hexdigest()
    moved = tmp_path / 'elsewhere'
    bag.rename(moved)
    assert cohort.content_hash(moved) == want.hexdigest()
    with pytest.raises(OSError):
        cohort.content_hash(tmp_path / 'absent')


def test_settings_exclude_the_cohorts_own_options():
    ns = argparse.Namespace(jobs=2, summary='s', scheduler=None, force=True, more_bags=[],
                            json=True, plot=None, bag='b', out=None, _run=print,
                            command='calibrate', cohort_item=False, method='gravity',
                            window_size=40, _private=1, func=len)
    assert cohort.settings_of(ns) == {'method': 'gravity', 'window_size': 40}
    a = cohort.settings_hash('calibrate', {'method': 'gravity', 'window_size': 40})
    assert len(a) == 16 and int(a, 16) >= 0
    assert a == cohort.settings_hash('calibrate', {'window_size': 40, 'method': 'gravity'})
    assert a != cohort.settings_hash('evaluate', {'method': 'gravity', 'window_size': 40})
    assert a != cohort.settings_hash('calibrate', {'method': 'gravity', 'window_size': 41})


def test_figures_of_an_evaluate_result():
    result = {'samples': 100, 'duration_s': 5.0, 'methods': {
        'gravity': {'error_vs_truth_g': 0.01, 'error_vs_reference_g': 0.5},
        'gietzelt2008': {'error_vs_reference_g': 0.02},
        'nominal': {'still_window_error_g': 0.03},
        'broken': {'error': 'could not', 'error_vs_truth_g': 9.0},
        'empty': {}}}
    out = cohort._figures('evaluate', result)   # noqa: SLF001
    assert out['samples'] == 100 and out['duration_s'] == 5.0
    assert out['errors_g'] == {'gravity': 0.01, 'gietzelt2008': 0.02, 'nominal': 0.03,
                               'broken': None, 'empty': None}
    assert out['error_against'] == 'truth'
    assert out['method_errors'] == {'broken': 'could not'}
    out = cohort._figures('evaluate', {'methods': {'g': {'error_vs_reference_g': 0.2}}})
    assert out['error_against'] == 'reference'
    assert cohort._figures('calibrate', None) == {'samples': None, 'duration_s': None,
                                                  'errors_g': {}}


def test_figures_of_a_calibrate_result_in_g():
    result = {'samples': 10, 'method': 'gravity', 'offset': [129.0, 127.0, 128.0],
              'sensitivity': [23.0, 24.2, 22.0],
              'true_calibration': {'offset': [128.0, 128.0, 128.0],
                                   'sensitivity': [23.0, 22.0, 22.0]}}
    out = cohort._figures('calibrate', result)   # noqa: SLF001
    assert out['offset_error_counts'] == 1.0
    assert out['sensitivity_error'] == pytest.approx(0.1)
    # worst axis: y, 1/22 g + 10 %
    assert out['errors_g'] == {'gravity': pytest.approx(1 / 22 + 0.1)}
    assert (out['method'], out['offset'], out['sensitivity']) == (
        'gravity', result['offset'], result['sensitivity'])
    bare = cohort._figures('calibrate', {'samples': 3, 'method': 'gravity', 'offset': [0] * 3,
                                         'sensitivity': [1] * 3})
    assert bare['errors_g'] == {} and 'offset_error_counts' not in bare
    assert bare['duration_s'] is None and bare['still_error_g'] is None


def test_figures_of_a_real_calibrate_result_are_its_still_window_errors():
    result = {'samples': 17400, 'rate_hz': 100.0, 'method': 'gravity', 'offset': [0] * 3,
              'sensitivity': [1] * 3, 'info': {'error_before_g': 0.048, 'error_after_g': 0.003}}
    out = cohort._figures('calibrate', result)   # noqa: SLF001
    assert out['still_error_g'] == {'before': 0.048, 'after': 0.003}
    assert out['duration_s'] == 174.0 and out['errors_g'] == {}
    # no fit of its own (another method): --apply's actipy errors, mg to g
    applied = dict(result, info={}, error_before_mg=12.5, error_after_mg=2.0)
    assert cohort.still_errors(applied) == {'before': 0.0125, 'after': 0.002}
    assert cohort.still_errors(dict(applied, error_after_mg=None)) is None
    assert cohort.still_errors({'info': {'error_before_g': 0.1}}) is None
    assert cohort._figures('calibrate', dict(result, rate_hz=0))['duration_s'] is None


def test_a_cached_row_with_a_damaged_still_error_is_not_trusted():
    row = {'key': 'k', 'status': 'ok', 'errors_g': {}, 'result': {}, 'samples': 3,
           'still_error_g': {'before': 0.01, 'after': 0.002}}
    assert cohort.valid_row(row, 'k', 'calibrate')
    for bad in ({'before': 0.01}, {'before': 'x', 'after': 0.1}, [0.01, 0.002],
                {'before': 0.01, 'after': float('nan')}):
        assert not cohort.valid_row(dict(row, still_error_g=bad), 'k', 'calibrate'), bad
    assert cohort.valid_row(dict(row, still_error_g=None), 'k', 'calibrate')


def test_statistics_skip_missing_and_non_finite():
    st = cohort._stats([0.1, None, float('nan'), 0.3, float('inf'), 0.2, 0.4])   # noqa: SLF001
    assert st['n'] == 4
    assert st['mean'] == pytest.approx(0.25) and st['median'] == pytest.approx(0.25)
    assert st['p90'] == pytest.approx(0.37) and st['max'] == pytest.approx(0.4)
    assert cohort._stats([None]) == {'n': 0, 'mean': None, 'median': None, 'p90': None,
                                     'max': None}


def test_table_of_a_summary():
    summary = {'command': 'evaluate', 'recordings': 2, 'ok': 1, 'failed': 1, 'computed': 1,
               'reused': 1, 'hours_of_data': 1.5, 'wall_s': 2.25, 'engine': 'processes',
               'methods': {'gravity': cohort._stats([0.0123])},   # noqa: SLF001
               'rows': [{'name': 'a', 'status': 'ok', 'cached': True, 'samples': 7200,
                         'duration_s': 5400.0, 'errors_g': {'gravity': 0.0123}},
                        {'name': 'bb', 'status': 'failed', 'samples': None,
                         'duration_s': None, 'error': 'no data', 'error_kind': 'unreadable',
                         'errors_g': {}}]}
    text = cohort.format_table(summary)
    lines = text.splitlines()
    assert lines[0] == ('evaluate cohort: 2 recordings, 1 ok, 1 failed (1 computed, 1 reused;'
                        ' 1.5 h of data; 2.2 s on processes)')
    row = [ln for ln in lines if ln.startswith('a ')][0].split()
    assert row == ['a', 'ok', '(reused)', '7200', '1.50', '0.012']
    row = [ln for ln in lines if ln.startswith('bb ')][0].split()
    assert row[:5] == ['bb', 'failed', '-', '-', '-']
    assert '  bb: [unreadable] no data' in lines
    assert not math.isnan(summary['methods']['gravity']['mean'])


def test_table_of_a_cohort_without_truth_has_the_still_window_errors():
    rows = [{'name': 'a', 'status': 'ok', 'samples': 100, 'duration_s': 3600.0,
             'errors_g': {}, 'still_error_g': {'before': 0.0482, 'after': 0.0031}},
            {'name': 'b', 'status': 'ok', 'samples': 100, 'duration_s': None,
             'errors_g': {}, 'still_error_g': None}]
    summary = {'command': 'calibrate', 'recordings': 2, 'ok': 2, 'failed': 0, 'computed': 2,
               'reused': 0, 'hours_of_data': 1.0, 'wall_s': 1.0, 'engine': 'processes',
               'methods': {}, 'rows': rows,
               'still_window_error_g': {'before': cohort._stats([0.0482]),   # noqa: SLF001
                                        'after': cohort._stats([0.0031])}}   # noqa: SLF001
    lines = cohort.format_table(summary).splitlines()
    assert lines[2].split() == ['recording', 'status', 'samples', 'hours', 'still', 'mg',
                                'prior', 'still', 'mg', 'map']
    assert [ln for ln in lines if ln.startswith('a ')][0].split() == [
        'a', 'ok', '100', '1.00', '48.2', '3.1']
    assert [ln for ln in lines if ln.startswith('b ')][0].split() == [
        'b', 'ok', '100', '-', '-', '-']
    assert lines[-5:-2] == [
        '', 'still-window error in mg (| |m| - 1 g | over the still windows, no truth '
        'needed) over the recordings:', '  with          n     mean    median  p90     max']
    assert lines[-2].split() == ['the', 'prior', '1', '48.2', '48.2', '48.2', '48.2']
    assert lines[-1].split() == ['the', 'map', '1', '3.1', '3.1', '3.1', '3.1']
    # without any: no such columns and no such block
    bare = dict(summary, rows=[dict(rows[1])], still_window_error_g={
        'before': cohort._stats([]), 'after': cohort._stats([])})   # noqa: SLF001
    assert 'still' not in cohort.format_table(bare)


def test_a_recording_that_cannot_be_read_is_a_row_that_says_so(tmp_path):
    run = cohort.Cohort('calibrate', [tmp_path / 'gone.csv'], {'method': 'gravity'},
                        tmp_path / 's', jobs=1, progress=False)
    known, todo = run.tasks()
    assert todo == [] and list(known) == [0]
    row = known[0]
    assert row == {'recording': str(tmp_path / 'gone.csv'), 'name': 'gone.csv',
                   'content_sha256': None, 'key': None, 'command': 'calibrate',
                   'status': 'failed',
                   'error': f'cannot read {tmp_path / "gone.csv"}: No such file or directory',
                   'error_kind': 'unreadable', 'exit': 2, 'result': None, 'seconds': 0.0,
                   'cached': False, 'samples': None, 'duration_s': None, 'errors_g': {}}
    other = run._unreadable_row('x.csv', ValueError('bad bytes'))   # noqa: SLF001
    assert other['error'] == 'cannot read x.csv: bad bytes'
    bare = run._unreadable_row('y.csv', OSError())   # noqa: SLF001 - no strerror
    assert bare['error'] == 'cannot read y.csv: '
