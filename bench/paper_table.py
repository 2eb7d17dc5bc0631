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
vector, ``sum``: sum of the absolute component errors). Several seeds give the mean and
the range. Ends with one JSON line of the figures.

Run: ``.venv/bin/python bench/paper_table.py [--seeds 0 1 2] [--mode norm|sum]``.
"""
import argparse
import json

import numpy as np

PAPER = {'vs_reference': 0.093, 'reference_vs_truth': 0.052, 'lying': 0.009}
METHODS = ('gietzelt2008', 'streaming', 'gravity')
ROWS = (
    ('vs_reference', 'self-calibration vs rotational measurement'),
    ('reference_vs_truth', 'rotational vs truth (six-position recording, turns left out)'),
    ('reference_vs_truth_showcase', 'rotational vs truth (on the showcase)'),
    ('vs_truth', 'self-calibration vs truth'),
    ('lying', 'lying phase: self-calibration vs truth'),
)


def figures(seed, mode='norm'):
    """Return {row: {method: value}} for one seed."""
    from accel_selfcal.evaluation import evaluate_recording
    from accel_selfcal.sim.scenarios import simulate
    show = simulate('showcase', seed=seed)
    rot = simulate('rotational', seed=seed)
    report = evaluate_recording(show, reference=rot, methods=METHODS, mode=mode).report
    out = {key: {} for key, _ in ROWS}
    for method in METHODS:
        entry = report['methods'][method]
        out['vs_reference'][method] = entry['error_vs_reference_g']
        out['vs_truth'][method] = entry['error_vs_truth_g']
        out['lying'][method] = entry['lying_error_g']
        out['reference_vs_truth'][method] = report['reference_on_own_recording_vs_truth_g']
        out['reference_vs_truth_showcase'][method] = report['reference_vs_truth_g']
    return out


def _cell(values):
    values = [v for v in values if v is not None]
    if not values:
        return '-'
    if len(values) == 1:
        return f'{values[0]:.3f}'
    return f'{np.mean(values):.3f} ({min(values):.3f}-{max(values):.3f})'


def main(argv=None):
    """Print the table and end with one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    parser.add_argument('--mode', choices=('norm', 'sum'), default='norm')
    args = parser.parse_args(argv)
    per_seed = [figures(seed, args.mode) for seed in args.seeds]
    print(f'Simulated showcase + rotational, seeds {" ".join(map(str, args.seeds))}; mean '
          f'absolute error per triaxial value in g ({args.mode}); mean (range) over seeds.\n')
    shared = ('reference_vs_truth', 'reference_vs_truth_showcase')
    print('| figure | paper | ' + ' | '.join(METHODS) + ' |')
    print('| --- | --- | ' + ' | '.join('---' for _ in METHODS) + ' |')
    summary = {}
    for key, title in ROWS:
        paper = PAPER.get(key)
        cells = []
        for method in METHODS:
            values = [fig[key][method] for fig in per_seed]
            summary.setdefault(key, {})[method] = [None if v is None else round(v, 5)
                                                   for v in values]
            cells.append(_cell(values) if key not in shared or method == METHODS[0] else '')
        print(f'| {title} | {"-" if paper is None else f"{paper:.3f}"} | '
              + ' | '.join(cells) + ' |')
    print('\nThe rotational rows do not depend on the method (one value, first column). The '
          "paper's counts (29 226 triaxial values over about 2950 s) imply about 10 values "
          'per second; the simulator gives 20, and the errors are per value either way.')
    print(json.dumps({'seeds': args.seeds, 'mode': args.mode, 'paper': PAPER,
                      'figures': summary}))


if __name__ == '__main__':
    main()
