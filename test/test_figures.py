"""Every figure the docs quote agrees with its result file (bench/update_docs.py markers).

The docs quote figures through markers (``<!-- fig:NAME:PATH:FORMAT -->VALUE<!-- /fig -->``
and generated blocks ``<!-- figures:GENERATOR:begin -->`` ... ``:end -->``) that
``bench/update_docs.py`` fills from docs/results/NAME.json. This test fails when a quoted
figure and its result file disagree, when a marker names a missing file or figure, and
(once :data:`REQUIRE_README_MARKERS` is True) when README.md quotes no figure that way.
"""
import importlib.util
import json
import pathlib
import warnings

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]

#: Flip to True once README.md carries figure markers: then a README without any fails.
REQUIRE_README_MARKERS = True


def _update_docs():
    spec = importlib.util.spec_from_file_location('update_docs', REPO / 'bench' / 'update_docs.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ud = _update_docs()


def test_every_quoted_figure_agrees_with_its_result_file():
    problems = []
    found = {}
    for path in ud.doc_files(REPO):
        found[path.relative_to(REPO).as_posix()] = ud.markers(path.read_text())
        problems += ud.disagreements(path)
    assert not problems, '\n'.join(problems + ['(fix: .venv/bin/python bench/update_docs.py)'])
    if REQUIRE_README_MARKERS:
        assert found.get('README.md'), 'README.md quotes no figure through a marker'
    if not any(found.values()):
        warnings.warn('no figure marker in README.md or docs/*.md: nothing was checked')


def test_every_result_file_carries_its_run_metadata():
    """Command, commit, UTC date, load and cores beside the figures of every result file."""
    files = sorted((REPO / 'docs' / 'results').glob('*.json'))
    assert files, 'no result file in docs/results'
    for path in files:
        record = json.loads(path.read_text())
        meta = record['meta']
        for key in ('command', 'commit', 'date_utc', 'loadavg', 'cores'):
            assert meta.get(key) not in (None, ''), f'{path.name}: no {key}'
        assert isinstance(record['figures'], dict) and record['figures'], path.name


def _results(tmp_path, figures):
    record = {'name': 'demo', 'figures': figures, 'skipped': [],
              'meta': {'command': 'bench/demo.py', 'commit': 'abc', 'date_utc': 'today',
                       'loadavg': [0.5, 0.5, 0.5], 'cores': 2}}
    (tmp_path / 'demo.json').write_text(json.dumps(record))
    return tmp_path


def test_inline_marker_filled_scaled_and_checked(tmp_path):
    results = _results(tmp_path, {'rate': 40012345.0, 'nested': {'rows': [{'g': 0.0494}]},
                                  'none': None})
    text = ('speed <!-- fig:demo:rate:1e-6*.1f -->3.0<!-- /fig --> M/s, error '
            '<!-- fig:demo:nested.rows.0.g -->0.049<!-- /fig --> g, '
            '<!-- fig:demo:none:.2f -->x<!-- /fig -->, run <!-- fig:demo:meta.commit -->'
            '<!-- /fig -->')
    new, problems = ud.render(text, results)
    assert not problems
    assert 'speed <!-- fig:demo:rate:1e-6*.1f -->40.0<!-- /fig --> M/s' in new
    assert '0.049<!-- /fig --> g' in new and '-->-<!-- /fig -->' in new
    assert new.endswith('-->abc<!-- /fig -->')
    doc = tmp_path / 'doc.md'
    doc.write_text(text)
    found = ud.disagreements(doc, results)
    assert any("quotes '3.0', the result file gives '40.0'" in p for p in found)
    doc.write_text(new)
    assert ud.disagreements(doc, results) == []


def test_marker_naming_a_missing_file_or_figure_is_a_problem(tmp_path):
    results = _results(tmp_path, {'rate': 1.0})
    for text in ('<!-- fig:nothere:rate -->1<!-- /fig -->',
                 '<!-- fig:demo:rat -->1<!-- /fig -->',
                 '<!-- figures:no_generator:begin -->\nx\n<!-- figures:no_generator:end -->'):
        doc = tmp_path / 'doc.md'
        doc.write_text(text)
        assert ud.disagreements(doc, results), text


def test_generated_block_replaced_and_checked(tmp_path):
    results = _results(tmp_path, {})
    record = json.loads((results / 'demo.json').read_text())
    record['figures'] = {'scope': 'targeted', 'mutations': 1, 'caught': 1, 'missed': 0,
                         'not_applicable': 0, 'results': [
                             {'name': 'm1', 'from_issue': True, 'what': 'w', 'verdict': 'caught'}]}
    (results / 'mutations.json').write_text(json.dumps(record))
    text = 'before\n<!-- figures:mutations:begin -->\nstale\n<!-- figures:mutations:end -->\n'
    new, problems = ud.render(text, results)
    assert not problems
    assert '| m1 | issue 17 | w | caught |' in new and 'stale' not in new
    assert new.startswith('before\n<!-- figures:mutations:begin -->\n|')
    doc = tmp_path / 'doc.md'
    doc.write_text(text)
    assert any('block differs' in p for p in ud.disagreements(doc, results))
    doc.write_text(new)
    assert ud.disagreements(doc, results) == []
    assert ud.render(new, results)[0] == new


@pytest.mark.parametrize('generator', sorted(ud.GENERATORS))
def test_each_generator_renders_from_the_committed_results(generator):
    """The repository's own result files feed every generator (no stale schema)."""
    body = ud.GENERATORS[generator]()
    assert body.startswith('| ')
    if generator != 'results_index':  # the index is the list of sources itself
        assert 'Source: `docs/results/' in body


def test_the_peers_table_sets_ours_against_a_peer_on_every_row():
    """Where ours wins, the row names the best forced peer and the same-seed ratio to it,
    not ours against itself."""
    rows = [line for line in ud.gen_gravity_peers().splitlines()[2:] if line.startswith('| ')]
    assert rows
    for line in rows:
        who = line.rstrip(' |').rsplit('| ', 1)[1]
        assert 'ours / ours' not in who, line
        winner, why = who.split(': ', 1)
        assert 'paired over the' in why, line
        if winner == 'ours':
            peer = why.split(' next, median ', 1)[0]
            assert peer in ud.load('bench_gravity')['figures']['side_by_side']['columns']
            assert peer != 'ours' and f'ours / {peer} ' in why, line
