"""Benches write their result files through bench/_results.py and degrade without real data."""
import json
import os
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'bench'))
from _results import Results  # noqa: E402


def test_results_writes_text_json_metadata_and_skips(tmp_path, capsys):
    with Results('demo', directory=tmp_path) as res:
        print('a readable line')
        res.figures['rate'] = float('nan')
        res.figures['n'] = 3
        res.skip('real data', 'absent')
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith('# ') and 'commit' in out[0] and 'cores' in out[0]
    assert json.loads(out[-1]) == {'n': 3, 'rate': None, 'skipped': ['real data']}
    record = json.loads((tmp_path / 'demo.json').read_text())
    assert record['figures'] == {'n': 3, 'rate': None}
    assert record['skipped'] == [{'what': 'real data', 'why': 'absent'}]
    for key in ('command', 'commit', 'date_utc', 'loadavg', 'loadavg_end', 'cores'):
        assert key in record['meta']
    assert 'a readable line' in (tmp_path / 'demo.txt').read_text()


@pytest.mark.slow
def test_a_result_files_command_names_no_scratch_folder_of_this_machine(monkeypatch):
    import _results
    monkeypatch.chdir(REPO)
    monkeypatch.setattr(sys, 'argv', [str(REPO / 'bench' / 'mutate.py'), '--merge',
                                      '/work/wt/mutres/s38/csvfile2/', str(REPO / 'docs'), 'x'])
    assert _results.run_meta()['command'] == 'bench/mutate.py --merge .../csvfile2 docs x'


def test_sweep_without_the_real_recordings_says_what_it_skipped(tmp_path):
    env = dict(os.environ, ACCEL_SELFCAL_SHARED_DATA=str(tmp_path / 'absent'),
               ACCEL_SELFCAL_RESULTS_DIR=str(tmp_path))
    proc = subprocess.run([sys.executable, str(REPO / 'bench' / 'sweep_detector.py')],
                          capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert 'skipped: real mobgap columns' in proc.stdout
    record = json.loads((tmp_path / 'sweep_detector.json').read_text())
    assert record['figures']['real_data'] is False
    assert [s['what'] for s in record['skipped']] == ['real mobgap columns']
    assert record['figures']['chosen']['window_size'] in (10, 20, 40, 60)


def test_every_hand_mutation_still_applies():
    """Each edit of bench/mutations.py finds its target exactly once in today's code.

    A refactor that moves a target makes that mutation "not applicable" and quietly
    shrinks the suite's measured strength; this says which one at once.
    """
    import mutations
    stale = []
    for mutation in mutations.MUTATIONS:
        for path, original, _ in mutation.edits:
            found = (REPO / path).read_text().count(original)
            if found != 1:
                stale.append(f'{mutation.name}: {path} has the target {found} times')
    assert not stale, stale


def test_bench_models_keeps_the_sections_a_partial_run_leaves_out(tmp_path, capsys):
    import bench_models
    figures = {'variants': {'v': 1}, 'coverage': {'c': 2}, 'temperature': {'t': 3},
               'worst_recording': {'w': 4}, 'settings': {}}
    meta = {'command': 'bench/bench_models.py', 'commit': 'abc', 'date_utc': 'then'}
    (tmp_path / 'bench_models.json').write_text(json.dumps({'figures': figures, 'meta': meta}))
    (tmp_path / 'bench_models.txt').write_text(
        '# header\n\n1. variants\n  row one\n\n2. coverage\n  row two\n\n3. temperature\n'
        '  old row three\n\n4. worst\n  row four\n{"json": 1}\n')
    with Results('bench_models', directory=tmp_path) as res:
        carried = bench_models._carried(res, '3')
    assert sorted(carried) == ['coverage', 'variants', 'worst_recording']
    assert carried['coverage'][0] == {'c': 2}
    text = carried['worst_recording'][1]
    assert '4. worst' in text and 'row four' in text and 'json' not in text
    assert 'old row three' not in ''.join(t for _, t in carried.values())
    assert 'carried from the run of then, commit abc' in text
    assert res.figures['settings']['carried']['variants']['commit'] == 'abc'
    # a run of every section carries nothing
    with Results('bench_models', directory=tmp_path, enabled=False) as res:
        assert bench_models._carried(res, '1234') == {}


def test_mutate_merge_keeps_the_newest_row_of_each_listed_module(tmp_path):
    import mutate
    one, two = 'accel_selfcal/core/median.py', 'accel_selfcal/core/metrics.py'

    def results(folder, rows):
        folder.mkdir()
        (folder / 'mutate.json').write_text(json.dumps({'figures': {'modules': rows}}))
        return folder

    a = results(tmp_path / 'a', {one: {'module': one, 'date_utc': '2026-12-24T10:00:00Z'},
                                 two: {'module': two, 'date_utc': '2026-12-24T12:00:00Z'},
                                 'gone.py': {'module': 'gone.py', 'date_utc': '2027'}})
    b = results(tmp_path / 'b', {one: {'module': one, 'date_utc': '2026-12-24T11:00:00Z'},
                                 two: {'module': two, 'date_utc': '2026-12-24T09:00:00Z'}})
    rows = {r['module']: r['date_utc'] for r in mutate.merged_rows([a, b], list(mutate.MODULES))}
    # per module the newest of the folders, whichever folder holds it; an unlisted one left
    assert rows == {one: '2026-12-24T11:00:00Z', two: '2026-12-24T12:00:00Z'}
    assert mutate.merged_rows([a, b], [one]) == [{'module': one,
                                                  'date_utc': '2026-12-24T11:00:00Z'}]
    # the folder merged into takes part: its newer row stays
    target = results(tmp_path / 'target', {two: {'module': two, 'date_utc': '2027-01-01'}})
    rows = {r['module']: r['date_utc']
            for r in mutate.merged_rows([a, b], list(mutate.MODULES), target)}
    assert rows == {one: '2026-12-24T11:00:00Z', two: '2027-01-01'}
    with pytest.raises(ValueError, match='has no mutate.json'):
        mutate.merged_rows([tmp_path / 'absent'], [one])
