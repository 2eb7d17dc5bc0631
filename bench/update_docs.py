"""Fill the figures the docs quote from docs/results/*.json; ``--check`` says where they differ.

One way figures get into the docs: a bench writes docs/results/NAME.json
(``bench/_results.py``), and the docs quote it through markers this script fills:

- inline, one figure: ``<!-- fig:NAME:PATH:FORMAT -->VALUE<!-- /fig -->``. ``NAME`` is the
  result file (docs/results/NAME.json), ``PATH`` a dotted path into its ``figures``
  (``meta.date_utc`` reaches the run's metadata; a list index is a number), ``FORMAT`` an
  optional ``[SCALE*]SPEC``: the value times SCALE, formatted with the Python format SPEC
  (``1e-6*.1f`` prints 40012345.0 as ``40.0``; default ``.3f`` for floats). A None value
  prints ``-``. Example: ``<!-- fig:bench_core:batch_samples_per_s:1e-6*.1f -->40.0<!-- /fig -->``.
- a generated block: ``<!-- figures:GENERATOR:begin -->`` ... ``<!-- figures:GENERATOR:end -->``;
  everything between is replaced by :data:`GENERATORS`' ``GENERATOR`` (tables made from
  one or more result files; each says which file it quotes).

``python bench/update_docs.py`` rewrites every doc in :func:`doc_files` in place;
``--check`` changes nothing, prints every disagreement and exits 1 if there is one
(test/test_figures.py runs the same check).
"""
import argparse
import json
import pathlib
import re
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
RESULTS = REPO / 'docs' / 'results'

INLINE = re.compile(r'<!-- fig:(?P<name>[A-Za-z0-9_.-]+):(?P<path>[^:>]+?)'
                    r'(?::(?P<fmt>[^\s>]*))? -->(?P<value>.*?)<!-- /fig -->', re.S)
BLOCK = re.compile(r'(?P<open><!-- figures:(?P<gen>[A-Za-z0-9_-]+):begin -->)(?P<body>.*?)'
                   r'(?P<close><!-- figures:(?P=gen):end -->)', re.S)


class FigureError(Exception):
    """A marker that cannot be filled (no result file, no such figure, bad format)."""


def doc_files(repo=REPO):
    """Return the docs that may quote figures: README.md, docs/**.md, bags/README.md."""
    files = [repo / 'README.md', repo / 'bags' / 'README.md']
    files += sorted((repo / 'docs').rglob('*.md'))
    return [f for f in files if f.is_file()]


def load(name, results=RESULTS):
    """Return the parsed docs/results/NAME.json."""
    path = pathlib.Path(results) / f'{name}.json'
    if not path.is_file():
        raise FigureError(f'no result file {path}')
    return json.loads(path.read_text())


def lookup(record, path):
    """Return the value at dotted ``path`` in a result record (``figures`` or ``meta.``)."""
    node = record['meta'] if path.startswith('meta.') else record['figures']
    parts = path.split('.')[1:] if path.startswith('meta.') else path.split('.')
    for part in parts:
        if isinstance(node, list):
            try:
                node = node[int(part)]
            except (ValueError, IndexError):
                raise FigureError(f'{path}: no item {part!r}') from None
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            raise FigureError(f'{path}: no key {part!r}')
    return node


def fmt(value, spec=None):
    """Format a figure: ``[SCALE*]SPEC``; None is ``-``."""
    if value is None:
        return '-'
    scale = None
    if spec and '*' in spec:
        scale, spec = spec.split('*', 1)
    if scale is not None:
        value = float(value) * float(scale)
    if not spec:
        spec = '.3f' if isinstance(value, float) else ''
    try:
        return format(value, spec)
    except (TypeError, ValueError) as exc:
        raise FigureError(f'cannot format {value!r} with {spec!r}: {exc}') from None


# -- generated blocks ----------------------------------------------------------------------
def _table(head, rows):
    out = ['| ' + ' | '.join(head) + ' |', '| ' + ' | '.join('---' for _ in head) + ' |']
    out += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(out)


def _source(name, record):
    m = record['meta']
    return (f'Source: `docs/results/{name}.json` (`{m["command"]}`, commit {m["commit"]}, '
            f'{m["date_utc"]}, load {m["loadavg"][0]:.2f} on {m["cores"]} cores).')


def _median_range(st):
    if st is None:
        return '-'
    if st['min'] == st['max']:
        return f'{st["median"]:.3f}'
    return f'{st["median"]:.3f} ({st["min"]:.3f}-{st["max"]:.3f})'


def gen_paper_table(results=RESULTS):
    """Return the table of the paper's figures on the simulated showcase (paper_table)."""
    record = load('paper_table', results)
    fig = record['figures']
    cols = [('gietzelt2008', f"gietzelt2008 (paper's method, batch, {fig['statistic']})"),
            ('gietzelt2008_prescale_all', "gietzelt2008, prescale 'all'"),
            ('streaming', 'streaming pipeline (gravity, in process)'),
            ('gravity', 'gravity (batch)')]
    rows_def = [('vs_reference', 'self-calibration vs rotational measurement'),
                ('reference_vs_truth', 'rotational measurement vs truth (its own poses)'),
                ('lying', 'lying phase: self-calibration vs truth')]
    rows = []
    for key, title in rows_def:
        paper = fig['paper'].get(key)
        cells = [_median_range(fig['figures'].get(key, {}).get(c)) if
                 (key != 'reference_vs_truth' or c == 'gietzelt2008') else ''
                 for c, _ in cols]
        rows.append([title, '-' if paper is None else f'{paper:.3f}'] + cells)
    seeds = ', '.join(str(s) for s in fig['seeds'])
    return (_table(['figure', 'paper'] + [t for _, t in cols], rows)
            + f'\n\nMedian (range) over seeds {seeds}; error in g ({fig["mode"]}). '
            + _source('paper_table', record))


def gen_bags(results=RESULTS):
    """Return the table of the bundled bags' evaluation (eval_bags), a row per what ran."""
    record = load('eval_bags', results)
    rows = []
    for bag, entry in record['figures']['bags'].items():
        for label, row in entry['rows'].items():
            rows.append([bag, label, fmt(row['error_vs_truth_g']),
                         fmt(row['error_vs_reference_g']), fmt(row['lying_error_g']),
                         fmt(row['still_window_error_g']), fmt(row['detector_agreement'])])
    refs = '; '.join(f'{bag} {fmt(e["reference_vs_truth_g"])} g'
                     for bag, e in record['figures']['bags'].items())
    return (_table(['bag', 'method (what ran)', 'vs truth', 'vs rotational reference',
                    'lying phase', 'still-window (GGIR)', 'detector vs labels'], rows)
            + '\n\nEvery row with `--reference bags/rotational`; the reference itself against '
            f'the truth: {refs}. `streaming (pipeline)`: the core StreamingPipeline in '
            'process; `streaming (node)`: the bag replayed through the real calibrator node. '
            + _source('eval_bags', record))


def gen_mutations(results=RESULTS):
    """Return the table of the mutation suite's verdicts (bench/mutations.py)."""
    record = load('mutations', results)
    fig = record['figures']

    def source(flag):
        return 'own' if not flag else f'issue {17 if flag is True else flag}'
    rows = [[r['name'], source(r.get('from_issue')), r.get('what', ''),
             r['verdict']] for r in fig['results']]
    return (_table(['mutation', 'from', 'what it breaks', 'verdict'], rows)
            + f'\n\nCaught {fig["caught"]} of {fig["mutations"]} ({fig["scope"]}, '
            f'`-m "not linter"`); missed {fig["missed"]}; not applicable '
            f'{fig["not_applicable"]}. ' + _source('mutations', record))


def gen_mutate(results=RESULTS):
    """Return the per-module table of the tool's mutation run (bench/mutate.py)."""
    record = load('mutate', results)
    fig = record['figures']
    rows = []
    for mod, r in fig['modules'].items():
        share = r['killed_share_non_equivalent']
        rows.append([f'`{mod}`', r['mutants'], r['killed'], r['timeout'], r['survived'],
                     r['no_tests'], r['equivalent'],
                     '-' if share is None else f'{100 * share:.1f} %',
                     'yes' if r['complete'] else f'no ({r["not_checked"]} not run)',
                     r['seconds'], r['commit']])
    return (_table(['module', 'mutants', 'killed', 'timeout', 'survived', 'no tests',
                    'equivalent', 'killed of non-equivalent', 'complete', 's', 'commit'], rows)
            + f'\n\n{fig["tool"]}; {fig["modules_complete"]} of {fig["modules_listed"]} '
            f'listed modules complete, {fig["modules_at_90"]} of them at 90 % or more. '
            + _source('mutate', record))


def gen_results_index(results=RESULTS):
    """Return the table of every result file: its command, commit, date, load, skips."""
    rows = []
    for path in sorted(pathlib.Path(results).glob('*.json')):
        record = json.loads(path.read_text())
        m = record['meta']
        skipped = '; '.join(s['what'] for s in record.get('skipped') or []) or '-'
        rows.append([f'[{path.stem}]({path.stem}.txt)', f'`{m["command"]}`', m['commit'],
                     m['date_utc'], ' '.join(f'{v:.2f}' for v in m['loadavg']), m['cores'],
                     skipped])
    return _table(['result', 'command', 'commit', 'date (UTC)', 'load (1, 5, 15 min)',
                   'cores', 'skipped'], rows)


def _axes(values):
    return ' '.join(f'{v:.2f}' for v in values)


def gen_gravity(results=RESULTS):
    """Return the gravity estimator's accuracy and coverage tables (bench_gravity)."""
    record = load('bench_gravity', results)
    fig = record['figures']
    rows = []
    for scenario, cells in fig['accuracy'].items():
        for prior, cell in cells.items():
            cov = fig.get('coverage', {}).get(scenario, {}).get(prior, {})
            cov_text = fmt(cov.get('batch'), '.0%') if cov else '-'
            if cov.get('streaming') is not None:
                cov_text += f" (streaming {fmt(cov['streaming'], '.0%')})"
            never = ('yes' if cell['batch_never_worse_than_prior'] else 'no') + ' / ' + (
                'yes' if cell['stream_never_worse_than_prior'] else 'no')
            if 'batch_vs_prior_paired' in cell:
                worse = [any(v['worse'] for v in cell[f'{f}_vs_prior_paired'])
                         for f in ('batch', 'stream')]
                never += '; paired: ' + ' / '.join('worse' if w else 'not worse'
                                                   for w in worse)
            rows.append([scenario, prior, _axes(cell['prior']['median']),
                         _axes(cell['batch']['median']), _axes(cell['batch']['worst']),
                         _axes(cell['stream']['median']), _axes(cell['paper']['median']),
                         never, cov_text])
    settings = fig.get('settings', {})
    return (_table(['scenario', 'prior', 'prior alone', 'batch, median', 'batch, worst seed',
                    'streaming 2nd half, median', 'gietzelt2008, median',
                    'never worse than the prior (batch / streaming: median per axis; '
                    'paired over the seeds)',
                    'within 2 sd (coverage)'], rows)
            + f"\n\nPer-axis error (x y z) as a ratio to the oracle floor (the true map on the "
            f"same counts), over {settings.get('seeds', '?')} simulated sensors per cell; "
            f"coverage: the share of the 6 parameters within 2 posterior sd over "
            f"{settings.get('sensors', '?')} sensors drawn from the prior (target 90-98 %). "
            "Never worse than the prior: strictly, each axis's median over the seeds at or "
            "below the prior's; paired, the geometric mean of the same seed's ratio ours / "
            "prior with its 95 % interval, worse only when the whole interval lies above 1 "
            "(an axis the recording hardly informs, such as one that stays horizontal, "
            "moves a fraction of its sd either way, and its strict median reads worse on "
            "about half of the ties). "
            + _source('bench_gravity', record))


def gen_gravity_peers(results=RESULTS):
    """Return the side-by-side table of ours and the field's calibrators (bench_gravity)."""
    record = load('bench_gravity', results)
    fig = record['figures'].get('side_by_side')
    if not fig:
        raise FigureError('bench_gravity.json has no side_by_side (run without --no-peers)')
    cols = fig['columns']

    def cell(c):
        if c is None:
            return '-'

        def short(v):
            return f'{v:.2f}' if v < 100 else (f'{v:.0f}' if v < 1e4 else '>1e4')
        text = f"{short(c['median'])} / {short(c['worst'])}"
        return text + (f" ({c['refused']} refused)" if c['refused'] else '')
    rows = []
    for r in fig['rows']:
        why = r.get('why') or ''
        # the peer ours is set against: the winner, or where ours wins the best forced peer
        other = r['winner'] if r['winner'] != 'ours' else r.get('best_peer')
        if other in r['cells'] and 'paired over' not in why:
            # a result file from before bench_gravity wrote it: the same words, from its
            # per-seed errors
            here = str(pathlib.Path(__file__).resolve().parent)
            if here not in sys.path:   # imported by test_figures from its file
                sys.path.insert(0, here)
            from _paired import paired_text, won_text
            ours, peer = r['cells']['ours'], r['cells'][other]
            why = (won_text(ours, peer, other) if other != r['winner'] else
                   why + '; ' + paired_text(ours['per_seed'], peer['per_seed'], other))
        rows.append([r['where'], r.get('prior', ''), r['form'],
                     str(r['cells']['ours']['seeds'])]
                    + [cell(r['cells'].get(c)) for c in cols]
                    + [r['winner'] + (f": {why}" if why else '')])
    return (_table(['recording', 'prior', 'form', 'seeds'] + cols + ['who wins (why)'], rows)
            + '\n\nError / floor over all values (median / worst seed); a refusal keeps the '
            'prior (its error is counted). ' + fig['note'] + ' '
            + (fig['closing'][:1].upper() + fig['closing'][1:] + '. ' if fig.get('closing')
               else '')
            + _source('bench_gravity', record))


def gen_convergence(results=RESULTS):
    """Return the final error of each convergence run (convergence), in mg."""
    record = load('convergence', results)
    rows = []
    for run, e in record['figures']['final_error_g'].items():
        rows.append([run] + [f'{1000 * e[k]:.1f}' if e.get(k) is not None else '-'
                             for k in ('gravity', 'prior', 'factory', 'oracle', 'gietzelt2008')])
    return (_table(['run', 'gravity', 'prior it started from', 'factory map', 'oracle floor',
                    'gietzelt2008'], rows)
            + '\n\nError of the final map, scored on the whole recording, mg; the error at each '
            'elapsed time is in `docs/results/convergence.txt` and the figure. '
            + _source('convergence', record))


GENERATORS = {'paper_table': gen_paper_table, 'bags': gen_bags, 'mutations': gen_mutations,
              'mutate': gen_mutate,
              'gravity': gen_gravity, 'gravity_peers': gen_gravity_peers,
              'convergence': gen_convergence,
              'results_index': gen_results_index}


# -- filling and checking ---------------------------------------------------------------
def render(text, results=RESULTS):
    """Return ``(text with every marker filled, [problems])``; problems name each marker."""
    problems = []
    cache = {}

    def record_of(name):
        if name not in cache:
            cache[name] = load(name, results)
        return cache[name]

    def inline(match):
        try:
            value = fmt(lookup(record_of(match['name']), match['path']), match['fmt'])
        except FigureError as exc:
            problems.append(f'fig:{match["name"]}:{match["path"]}: {exc}')
            return match.group(0)
        head = match.group(0)[:match.start('value') - match.start(0)]
        return f'{head}{value}<!-- /fig -->'

    def block(match):
        gen = GENERATORS.get(match['gen'])
        if gen is None:
            problems.append(f'figures:{match["gen"]}: no such generator '
                            f'({", ".join(GENERATORS)})')
            return match.group(0)
        try:
            body = gen(results)
        except FigureError as exc:
            problems.append(f'figures:{match["gen"]}: {exc}')
            return match.group(0)
        return f'{match["open"]}\n{body}\n{match["close"]}'

    text = BLOCK.sub(block, text)
    text = INLINE.sub(inline, text)
    return text, problems


def markers(text):
    """Count the inline and block figure markers of a text."""
    return len(INLINE.findall(text)) + len(BLOCK.findall(text))


def disagreements(path, results=RESULTS):
    """Return the problems of one doc: markers that cannot be filled, figures that differ."""
    text = pathlib.Path(path).read_text()
    new, problems = render(text, results)
    out = [f'{path}: {p}' for p in problems]
    if new != text:
        for a, b in zip(INLINE.finditer(text), INLINE.finditer(new)):
            if a['value'] != b['value']:
                out.append(f'{path}: fig:{a["name"]}:{a["path"]} quotes {a["value"]!r}, the '
                           f'result file gives {b["value"]!r}')
        for a, b in zip(BLOCK.finditer(text), BLOCK.finditer(new)):
            if a['body'] != b['body']:
                out.append(f'{path}: figures:{a["gen"]} block differs from its result file '
                           '(run bench/update_docs.py)')
        if len(out) == len(problems):
            out.append(f'{path}: differs from what bench/update_docs.py writes')
    return out


def main(argv=None):
    """Fill (or with ``--check`` only compare) every doc's figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true', help='change nothing; exit 1 on '
                        'any disagreement')
    parser.add_argument('files', nargs='*', help='docs to treat (default: README.md, docs/, '
                        'bags/README.md)')
    args = parser.parse_args(argv)
    files = [pathlib.Path(f) for f in args.files] or doc_files()
    bad = 0
    for path in files:
        if args.check:
            problems = disagreements(path)
            for p in problems:
                print(p)
            bad += len(problems)
            continue
        text = path.read_text()
        new, problems = render(text)
        for p in problems:
            print(f'{path}: {p}')
        bad += len(problems)
        if new != text:
            path.write_text(new)
            print(f'updated {path} ({markers(new)} markers)')
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
