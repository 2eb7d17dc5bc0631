"""Convergence: calibration error against elapsed time, live and for the offline anchors.

Run from the repository root::

    .venv/bin/python bench/convergence.py [--seed 1] [--hours 6] \
        [--plot docs/figures/gravity_convergence.png] [--out /tmp/convergence.json]

The simulated wearer (showcase, then free living) streams through the package's
``StreamingPipeline`` (both learners at once: the paper's ``gietzelt2008`` and ``gravity``,
factory calibration as prior, the pipeline's default settings). At each checkpoint the map
in force is scored on the whole recording (mean absolute error per value against truth, g),
so the figure says how good the calibration known at that time is. actipy's
``calibrate_gravity`` and wristpy's calibrator get the same cumulative data (in g under the
prior) at the same checkpoints; a refusal scores as the prior (they return the data
unchanged) and is marked. Prints a table per scenario and ends with one JSON line.
"""
import argparse
import json
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline  # noqa: E402
from accel_selfcal.sim.scenarios import oracle_g, simulate  # noqa: E402
from anchors import apply_result, run_anchors  # noqa: E402

ANCHORS = ('actipy', 'wristpy')


def score(g, truth):
    """Return the mean absolute error per value (mean over axes and samples), g."""
    return float(np.abs(g - truth).mean())


def run(scenario, seed, duration, checkpoints_min):
    """Return the convergence rows of one scenario."""
    rec = simulate(scenario, seed=seed, duration=duration)
    raw, truth, prior = rec.raw, rec.truth_g, rec.factory
    rate = rec.rate_hz
    pipe = StreamingPipeline(PipelineConfig(method='gravity'), prior)
    ends = sorted({min(len(rec), int(round(m * 60 * rate))) for m in checkpoints_min})
    rows, pos = [], 0
    prior_err = score(prior.apply(raw), truth)
    floor = score(oracle_g(rec), truth)
    for end in ends:
        block = 2000
        while pos < end:
            step = min(block, end - pos)
            pipe.process(raw[pos:pos + step])
            pos += step
        row = {'minutes': end / rate / 60.0, 'prior': prior_err, 'oracle': floor}
        for name, learner in pipe.learners.items():
            cal = learner.calibration()
            row[name] = score((cal or prior).apply(raw), truth)
        quality = pipe.stats().get('gravity_quality', {})
        row['gravity_still_error_before_g'] = quality.get('error_before_g')
        row['gravity_still_error_after_g'] = quality.get('error_after_g')
        row['gravity_axes'] = quality.get('identified')
        acc = prior.apply(raw[:end])
        for tool, res in run_anchors(acc, rate, tools=ANCHORS).items():
            fit = apply_result(res, np.zeros((1, 3)))
            if fit is None:
                row[tool] = prior_err
                row[tool + '_status'] = res['status']
            else:
                row[tool] = score(apply_result(res, prior.apply(raw)), truth)
                row[tool + '_status'] = 'ok'
        rows.append(row)
        print(f"  {row['minutes']:7.1f} min  prior {1000 * prior_err:6.1f}  "
              f"paper {1000 * row['gietzelt2008']:6.1f}  gravity {1000 * row['gravity']:6.1f}  "
              + '  '.join(f"{t} {1000 * row[t]:6.1f}"
                          f"{'' if row[t + '_status'] == 'ok' else '(' + row[t + '_status'] + ')'}"
                          for t in ANCHORS)
              + f"  oracle {1000 * floor:5.1f}  axes {row['gravity_axes']}", flush=True)
    return rows


def plot(results, path):
    """Write the convergence figure (one panel per scenario)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 4.2), squeeze=False)
    for ax, (scenario, rows) in zip(axes[0], results.items()):
        t = [r['minutes'] for r in rows]
        for key, style in (('gravity', 'o-'), ('gietzelt2008', 's-'), ('actipy', '^--'),
                           ('wristpy', 'v--'), ('prior', 'k:'), ('oracle', 'k-.')):
            ax.plot(t, [1000 * r[key] for r in rows], style, label=key, markersize=4)
        for tool, marker in (('actipy', '^'), ('wristpy', 'v')):
            refused = [(r['minutes'], 1000 * r[tool]) for r in rows
                       if r[tool + '_status'] != 'ok']
            if refused:
                ax.plot(*zip(*refused), marker, mfc='none', mec='red', markersize=9)
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xlabel('elapsed time (min)')
        ax.set_ylabel('mean abs error vs truth (mg)')
        ax.set_title(f'{scenario} (red rings: tool refused, data left as prior)')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv=None):
    """Run the convergence bench; print tables and one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--hours', type=float, default=6.0, help='free-living length')
    parser.add_argument('--plot', default='docs/figures/gravity_convergence.png')
    parser.add_argument('--out', default='/tmp/convergence.json')
    args = parser.parse_args(argv)
    plans = {'showcase': (None, [1, 2, 5, 10, 20, 30, 49.2]),
             'freeliving': (args.hours * 3600.0,
                            [m for m in (5, 10, 20, 30, 60, 120, 240, 360, 720, 1440)
                             if m < args.hours * 60] + [args.hours * 60])}
    results = {}
    for scenario, (duration, checkpoints) in plans.items():
        print(f'{scenario} (seed {args.seed}): error (mg) of the map known at each time')
        results[scenario] = run(scenario, args.seed, duration, checkpoints)
    plot(results, args.plot)
    pathlib.Path(args.out).write_text(json.dumps(results, indent=1))
    final = {sc: {k: rows[-1][k] for k in ('gravity', 'gietzelt2008', *ANCHORS, 'prior',
                                           'oracle')} for sc, rows in results.items()}
    print(json.dumps({'plot': args.plot, 'final_error_g': final,
                      'minutes': {sc: [r['minutes'] for r in rows]
                                  for sc, rows in results.items()}}))


if __name__ == '__main__':
    main()
