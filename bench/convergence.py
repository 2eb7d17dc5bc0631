"""Convergence: calibration error against elapsed time, live and for the offline anchors.

Run from the repository root::

    .venv/bin/python bench/convergence.py [--seed 1] [--hours 6] [--anchors] \
        [--plot docs/figures/gravity_convergence.png] [--no-results]

The simulated wearer (showcase, the short waist protocol, then free living) streams
through the package's ``StreamingPipeline`` (both learners at once: the paper's
``gietzelt2008`` and ``gravity``, the pipeline's default settings), once from the factory
calibration and once from the datasheet nominal. At each checkpoint the map in force is
scored on the whole recording (mean absolute error per value against truth, g), so the
figure says how good the calibration known at that time is; beside it the gravity
posterior's mean offset sd (g), and in the figure its band: 2 sd of one calibrated value
(the pipeline's output covariance). With ``--anchors`` actipy's ``calibrate_gravity`` and
wristpy's calibrator get the same cumulative data (in g under the prior) at the same
checkpoints (their venv is made on first use: minutes of pip); a refusal scores as the
prior and is marked. Prints a table per scenario; result files
docs/results/convergence.txt and .json.
"""
import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from _results import Results  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline  # noqa: E402
from accel_selfcal.sim.scenarios import oracle_g, simulate  # noqa: E402

ANCHORS = ('actipy', 'wristpy')


def score(g, truth):
    """Return the mean absolute error per value (mean over axes and samples), g."""
    return float(np.abs(g - truth).mean())


def run(scenario, seed, duration, checkpoints_min, prior_name='factory', anchors=()):
    """Return the convergence rows of one scenario from one prior."""
    rec = simulate(scenario, seed=seed, duration=duration)
    raw, truth = rec.raw, rec.truth_g
    prior = rec.factory if prior_name == 'factory' else CalibrationMap.nominal(4.0)
    factory_err = score(rec.factory.apply(raw), truth)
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
        row = {'minutes': end / rate / 60.0, 'prior': prior_err, 'oracle': floor,
               'factory': factory_err}
        for name, learner in pipe.learners.items():
            cal = learner.calibration()
            row[name] = score((cal or prior).apply(raw), truth)
        quality = pipe.stats().get('gravity_quality', {})
        row['gravity_still_error_before_g'] = quality.get('error_before_g')
        row['gravity_still_error_after_g'] = quality.get('error_after_g')
        row['gravity_offset_sd_g'] = float(np.mean(quality.get('offset_sd_g', [np.nan])))
        row['gravity_gain_sd'] = float(np.mean(quality.get('gain_sd', [np.nan])))
        # the learner's posterior spread of one calibrated value (g): per axis the offset
        # sd and the gain sd at a 1 g component (E[g_a^2] = 1/3 over directions), rms
        off = np.asarray(quality.get('offset_sd_g', [np.nan] * 3), dtype=float)
        gain = np.asarray(quality.get('gain_sd', [np.nan] * 3), dtype=float)
        row['gravity_value_sd_g'] = float(np.sqrt(np.mean(off ** 2 + gain ** 2 / 3.0)))
        acc = prior.apply(raw[:end])
        results = {}
        if anchors:
            from anchors import run_anchors
            results = run_anchors(acc, rate, tools=anchors)
        for tool, res in results.items():
            from anchors import apply_result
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
                          for t in anchors)
              + f"  factory {1000 * factory_err:5.1f}  oracle {1000 * floor:5.1f}  "
              f"offset sd {1000 * row['gravity_offset_sd_g']:5.1f}", flush=True)
    return rows


#: Line style per series of the convergence figure (the live learner first).
SERIES = (('gravity', dict(color='#1f77b4', marker='o', lw=1.8, label='gravity (live)')),
          ('gietzelt2008', dict(color='#d62728', marker='s', lw=0.9, label='gietzelt2008')),
          ('actipy', dict(color='#2ca02c', marker='^', ls='--', lw=1.0, label='actipy')),
          ('wristpy', dict(color='#9467bd', marker='v', ls='--', lw=1.0, label='wristpy')),
          ('prior', dict(color='#bcbd22', ls=':', lw=1.4, label='prior')),
          ('factory', dict(color='#7f7f7f', lw=1.4, label='factory')),
          ('oracle', dict(color='k', ls='--', lw=1.2, label='floor (oracle)')))


def figure(results):
    """Return the convergence Figure: one panel per scenario and prior, log axes.

    Each panel: the error of the map known at each time (the live gravity learner, the
    paper's method, the anchors when run), the prior, the factory map and the floor, and
    the live posterior's band: from the floor to the floor plus 2 sd of one calibrated
    value (g), where the posterior expects the map's error.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from accel_selfcal.plots import log_axis
    nrows = (len(results) + 1) // 2
    height = 4.2 * nrows
    fig, axes = plt.subplots(nrows, 2, figsize=(13, height), squeeze=False)
    fig.subplots_adjust(left=0.07, right=0.98, top=1 - 0.75 / height, bottom=0.55 / height,
                        hspace=0.42, wspace=0.2)
    for ax, (scenario, rows) in zip(axes.flat, results.items()):
        t = [r['minutes'] for r in rows]
        if 'gravity_value_sd_g' in rows[0]:
            floor = [r['oracle'] for r in rows]
            band = [f + 2 * r['gravity_value_sd_g'] for f, r in zip(floor, rows)]
            ax.fill_between(t, floor, band, color='#1f77b4', alpha=0.15, lw=0,
                            label='live posterior: floor + 2 sd')
        for key, style in SERIES:
            if key in rows[0]:
                ax.plot(t, [r[key] for r in rows], markersize=4, **style)
        for tool, marker in (('actipy', '^'), ('wristpy', 'v')):
            if tool not in rows[0]:
                continue
            refused = [(r['minutes'], r[tool]) for r in rows if r[tool + '_status'] != 'ok']
            if refused:
                ax.plot(*zip(*refused), marker, mfc='none', mec='red', markersize=9)
        ax.set_xscale('log')
        log_axis(ax)
        ax.set_xlabel('elapsed time (min)')
        ax.set_ylabel('mean abs error vs truth (g)')
        ax.set_title(scenario + (' (red rings: tool refused, data left as prior)'
                                 if 'actipy' in rows[0] else ''), fontsize=10)
        ax.grid(True, which='both', alpha=0.3)
    for ax in axes.flat[len(results):]:
        ax.set_visible(False)
    # one legend for every panel, above them (inside a panel it hid the data of another)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='upper center', ncols=len(labels), fontsize=9,
               frameon=False, bbox_to_anchor=(0.5, 1.0))
    return fig


def plot(results, path):
    """Write the convergence figure (one panel per scenario and prior)."""
    import matplotlib.pyplot as plt
    fig = figure(results)
    pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None):
    """Run the convergence bench; print tables and one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--hours', type=float, default=6.0, help='free-living length')
    parser.add_argument('--plot', default='docs/figures/gravity_convergence.png')
    parser.add_argument('--anchors', action='store_true',
                        help='also run actipy and wristpy (their venv: minutes of pip)')
    parser.add_argument('--no-results', action='store_true', help='write no result files')
    args = parser.parse_args(argv)
    anchors = ANCHORS if args.anchors else ()
    # (the first checkpoint, 1.2 s in, is the prior: the first 2 s window has not closed)
    plans = {'showcase': (None, [0.02, 1, 2, 5, 10, 20, 30, 49.2]),
             'shortwaist': (None, [0.02, 1, 2, 3, 5, 8, 10, 12.5]),
             'freeliving': (args.hours * 3600.0,
                            [m for m in (0.02, 5, 10, 20, 30, 60, 120, 240, 360, 720, 1440)
                             if m < args.hours * 60] + [args.hours * 60])}
    with Results('convergence', enabled=not args.no_results) as res:
        if not anchors:
            res.skip('actipy, wristpy', 'not asked for (--anchors runs them)')
        results = {}
        for scenario, (duration, checkpoints) in plans.items():
            for prior_name in ('factory', 'nominal'):
                key = f'{scenario} / {prior_name} prior'
                print(f'{key} (seed {args.seed}): error (mg) of the map known at each time')
                results[key] = run(scenario, args.seed, duration, checkpoints, prior_name,
                                   anchors)
        plot(results, args.plot)
        res.figures['plot'] = args.plot
        res.figures['rows'] = results
        res.figures['final_error_g'] = {
            sc: {k: rows[-1][k] for k in ('gravity', 'gietzelt2008', *anchors, 'prior',
                                          'factory', 'oracle')}
            for sc, rows in results.items()}


if __name__ == '__main__':
    main()
