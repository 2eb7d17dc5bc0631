"""Sweep the activity detector's window_size and threshold; print a table and the choice.

Scores per setting (walking active; lying, sitting, standing passive; transitions
ignored): balanced accuracy on the simulator (showcase seeds 0-2 and freeliving seed 0,
6 h) and on the real mobgap lower-back recordings (100 Hz in g, resampled to 20 Hz by
5-sample means and quantised to 8-bit counts at 23.25 counts/g around 128; walking =
inside a reference bout, everything else counts as passive, which includes some
non-walking movement; pooled over the recordings), plus the paper's self-calibration
error vs truth on the showcase.

Without the real recordings (``ACCEL_SELFCAL_SHARED_DATA``, default ../shared/data) the
real columns are skipped, said so, and the choice is made on the simulator alone.

Run: ``.venv/bin/python bench/sweep_detector.py`` (a few seconds). Ends with one JSON line;
the table and the figures go to docs/results/sweep_detector.txt and .json
(``bench/_results.py``; ``--no-results``: none).
"""
import math
import pathlib
import sys

import numpy as np

from accel_selfcal.core.detector import detect_activity
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.metrics import agreement_from_masks, detector_agreement, mean_abs_error
from accel_selfcal.core.selfcal import calibrate_gietzelt
from accel_selfcal.realdata import load_mobgap, shared_data_dir
from accel_selfcal.sim.scenarios import simulate

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _results import bench_main  # noqa: E402

WINDOWS = (10, 20, 40, 60)
THRESHOLDS = (0.3, 0.5, 0.8, 1.0, 1.2, 1.5, 2.0)
MOBGAP = shared_data_dir() / 'mobgap_lower_back'


def mobgap_counts():
    """Return [(counts uint8 (N, 3), walking (N,) bool)] at 20 Hz."""
    out = []
    for rec in load_mobgap(MOBGAP):
        n = rec['acc_g'].shape[0] // 5
        g = rec['acc_g'][:n * 5].reshape(n, 5, 3).mean(axis=1)
        walk = rec['walking'][:n * 5].reshape(n, 5).mean(axis=1) > 0.5
        counts = np.clip(np.rint(128.0 + 23.25 * g), 0, 255).astype(np.uint8)
        out.append((counts, walk))
    return out


def main(argv=None):
    """Run the sweep, print the table, write the result file."""
    return bench_main('sweep_detector', __doc__, sweep, argv)


def sweep(res):
    """Score every setting; fill ``res.figures``."""
    sims = [simulate('showcase', seed=s) for s in (0, 1, 2)]
    sims.append(simulate('freeliving', seed=0))
    real = mobgap_counts() if MOBGAP.is_dir() else []
    if not real:
        res.skip('real mobgap columns', f'no mobgap_lower_back in {MOBGAP.parent} (set '
                 'ACCEL_SELFCAL_SHARED_DATA); the choice uses the simulator alone')
    rows = []
    print(f'{"W":>4} {"s":>5} {"sim_sens":>8} {"sim_spec":>8} {"sim_bal":>8} '
          f'{"real_sens":>9} {"real_spec":>9} {"real_bal":>8} {"cal_err_g":>9}', )
    for w in WINDOWS:
        for s in THRESHOLDS:
            sim_scores = [detector_agreement(detect_activity(r.raw, w, s).sample_active,
                                             r.labels) for r in sims]
            sens = float(np.mean([a['sensitivity'] for a in sim_scores]))
            spec = float(np.mean([a['specificity'] for a in sim_scores]))
            if real:
                # pooled over the recordings (some are walking only)
                flags = np.concatenate([detect_activity(c, w, s).sample_active
                                        for c, _ in real])
                walk = np.concatenate([wk for _, wk in real])
                rs = agreement_from_masks(flags, walk, ~walk)
                rsens, rspec = rs['sensitivity'], rs['specificity']
            else:
                rsens = rspec = float('nan')
            errs = []
            for r in sims[:3]:
                try:
                    cal = calibrate_gietzelt(r.raw, w, s, 'median')
                    errs.append(mean_abs_error(cal.apply(r.raw), r.truth_g))
                except InsufficientDataError:
                    errs.append(float('nan'))
            row = {'window_size': w, 'threshold': s, 'sim_sens': sens, 'sim_spec': spec,
                   'sim_bal': 0.5 * (sens + spec), 'real_sens': rsens, 'real_spec': rspec,
                   'real_bal': 0.5 * (rsens + rspec), 'cal_err_g': float(np.mean(errs))}
            rows.append(row)
            print(f'{w:>4} {s:>5.2f} {sens:>8.3f} {spec:>8.3f} {row["sim_bal"]:>8.3f} '
                  f'{rsens:>9.3f} {rspec:>9.3f} {row["real_bal"]:>8.3f} '
                  f'{row["cal_err_g"]:>9.4f}', )
    # the choice: best mean of simulated and real balanced accuracy, ties to the smaller
    # window (shorter lag) and then to the lower threshold

    def score(r):
        both = 0.5 * (r['sim_bal'] + r['real_bal'])
        return round(both if math.isfinite(both) else r['sim_bal'], 3)
    best = max(rows, key=lambda r: (score(r), -r['window_size'], -r['threshold']))
    print(f'chosen: window_size={best["window_size"]} threshold={best["threshold"]}'
          + ('' if real else ' (simulator only)'))
    res.figures.update({'chosen': {'window_size': best['window_size'],
                                   'threshold': best['threshold']},
                        'real_data': bool(real), 'rows': rows})


if __name__ == '__main__':
    main()
