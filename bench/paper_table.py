"""The paper's figures on the simulated showcase, beside the paper's own numbers.

Simulates ``showcase`` (the schedule of the paper's Table I, 2950 s at 20 Hz) and
``rotational`` (six poses) with the same seed, so the same sensor, and computes:

- self-calibration against the rotational measurement (paper: 0.093 g),
- the rotational measurement against the real values, on its own six-position recording
  with the turns left out, as the paper did (paper: 0.052 g), and on the showcase,
- self-calibration against the real values (the paper could not measure it),
- self-calibration against the real values in the lying phase (paper: 0.009 g),

for the paper's method in batch (``gietzelt2008``), the streaming pipeline as the
calibrator node runs it, and the gravity-sphere method, as a markdown table (errors are
mean absolute errors per triaxial value in g; ``--mode norm``: length of the error
vector, ``sum``: sum of the absolute component errors). Several seeds give the median
and the range (each seed's value is in the result file). The paper's method runs with
``--statistic`` (default ``mean``, as ``evaluate``; the calibrator node's default is
``median``), once as the issue reads equation (1) (``prescale='active'``) and once with
``prescale='all'``; ``streaming`` is the in-process StreamingPipeline (the calibrator
node's core, not the node). Ends with one JSON line; the output and the figures go to
docs/results/paper_table.txt and .json (``bench/_results.py``).

Run: ``.venv/bin/python bench/paper_table.py [--seeds 0 1 2] [--mode norm|sum]
[--statistic mean|median]``.
"""
import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _results import Results  # noqa: E402

PAPER = {'vs_reference': 0.093, 'reference_vs_truth': 0.052, 'lying': 0.009}
METHODS = ('gietzelt2008', 'streaming', 'gravity')
#: The paper's method with prescale='all' (the other reading of equation 1), column name.
PRESCALE_ALL = 'gietzelt2008_prescale_all'
COLUMNS = METHODS[:1] + (PRESCALE_ALL,) + METHODS[1:]
TITLES = {'gietzelt2008': 'gietzelt2008 (paper, batch, prescale active)',
          PRESCALE_ALL: 'gietzelt2008 (prescale all)',
          'streaming': 'streaming pipeline (gravity, in process)', 'gravity': 'gravity (batch)'}
ROWS = (
    ('vs_reference', 'self-calibration vs rotational measurement'),
    ('reference_vs_truth', 'rotational vs truth (six-position recording, turns left out)'),
    ('reference_vs_truth_showcase', 'rotational vs truth (on the showcase)'),
    ('vs_truth', 'self-calibration vs truth'),
    ('lying', 'lying phase: self-calibration vs truth'),
)


def figures(seed, mode='norm', statistic='mean'):
    """Return {row: {column: value}} for one seed."""
    from accel_selfcal.core.metrics import mean_abs_error
    from accel_selfcal.core.selfcal import calibrate_gietzelt
    from accel_selfcal.evaluation import base_labels, evaluate_recording, reference_calibration
    from accel_selfcal.sim.scenarios import simulate
    show = simulate('showcase', seed=seed)
    rot = simulate('rotational', seed=seed)
    evaluation = evaluate_recording(show, reference=rot, methods=METHODS, mode=mode,
                                    statistic=statistic)
    report = evaluation.report
    out = {key: {} for key, _ in ROWS}
    cal = calibrate_gietzelt(show.raw, report['window_size'], report['threshold'], statistic,
                             prescale='all')
    g = cal.apply(show.raw)
    ref_g = reference_calibration(rot).apply(show.raw)
    lie = base_labels(show.labels) == 'lie'
    out['vs_reference'][PRESCALE_ALL] = mean_abs_error(g, ref_g, mode)
    out['vs_truth'][PRESCALE_ALL] = mean_abs_error(g, show.truth_g, mode)
    out['lying'][PRESCALE_ALL] = mean_abs_error(g, show.truth_g, mode, mask=lie)
    for method in METHODS:
        entry = report['methods'][method]
        out['vs_reference'][method] = entry['error_vs_reference_g']
        out['vs_truth'][method] = entry['error_vs_truth_g']
        out['lying'][method] = entry['lying_error_g']
        out['reference_vs_truth'][method] = report['reference_on_own_recording_vs_truth_g']
        out['reference_vs_truth_showcase'][method] = report['reference_vs_truth_g']
    return out


def _stats(values):
    """Return the median, min and max of the non-None values (None if there is none)."""
    values = [v for v in values if v is not None]
    if not values:
        return None
    return {'median': float(np.median(values)), 'min': float(min(values)),
            'max': float(max(values))}


def _cell(values):
    st = _stats(values)
    if st is None:
        return '-'
    if len([v for v in values if v is not None]) == 1:
        return f'{st["median"]:.3f}'
    return f'{st["median"]:.3f} ({st["min"]:.3f}-{st["max"]:.3f})'


def main(argv=None):
    """Print the table and end with one JSON line; write the result file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    parser.add_argument('--mode', choices=('norm', 'sum'), default='norm')
    parser.add_argument('--statistic', choices=('mean', 'median'), default='mean',
                        help="the paper's step 1 statistic (default mean)")
    parser.add_argument('--no-results', action='store_true', help='write no result file')
    args = parser.parse_args(argv)
    name = 'paper_table' if (args.mode, args.statistic) == ('norm', 'mean') else \
        f'paper_table_{args.mode}_{args.statistic}'
    with Results(name, enabled=not args.no_results) as res:
        table(args, res)


def table(args, res):
    """Compute every seed, print the markdown table, fill ``res.figures``."""
    per_seed = [figures(seed, args.mode, args.statistic) for seed in args.seeds]
    print(f'Simulated showcase + rotational, seeds {" ".join(map(str, args.seeds))}; mean '
          f'absolute error per triaxial value in g ({args.mode}); median (range) over seeds; '
          f"the paper's method with the {args.statistic} statistic.\n")
    shared = ('reference_vs_truth', 'reference_vs_truth_showcase')
    print('| figure | paper | ' + ' | '.join(TITLES[c] for c in COLUMNS) + ' |')
    print('| --- | --- | ' + ' | '.join('---' for _ in COLUMNS) + ' |')
    summary = {}
    for key, title in ROWS:
        paper = PAPER.get(key)
        cells = []
        for column in COLUMNS:
            values = [fig[key].get(column) for fig in per_seed]
            if key in shared and column != COLUMNS[0]:
                cells.append('')
                continue
            if all(v is None for v in values):
                cells.append('-')
                continue
            summary.setdefault(key, {})[column] = dict(
                _stats(values), seeds={str(s): None if v is None else round(v, 5)
                                       for s, v in zip(args.seeds, values)})
            cells.append(_cell(values))
        print(f'| {title} | {"-" if paper is None else f"{paper:.3f}"} | '
              + ' | '.join(cells) + ' |')
    print('\nThe rotational rows do not depend on the method (one value, first column). The '
          "paper's counts (29 226 triaxial values over about 2950 s) imply about 10 values "
          'per second; the simulator gives 20, and the errors are per value either way.')
    print('per seed: ' + '; '.join(
        f'{key} {col} ' + ' '.join(f'{s}:{v}' for s, v in st['seeds'].items())
        for key, cols in summary.items() for col, st in cols.items()))
    res.figures.update({'seeds': args.seeds, 'mode': args.mode, 'statistic': args.statistic,
                        'streaming_source': 'pipeline', 'paper': PAPER, 'figures': summary})


if __name__ == '__main__':
    main()
