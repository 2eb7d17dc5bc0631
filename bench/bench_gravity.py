"""Gravity method: offline throughput beside skdh, and accuracy beside actipy, wristpy, skdh.

Run from the repository root (the anchors' venv is made on first use, see anchors.py)::

    .venv/bin/python bench/bench_gravity.py [--quick] [--seed 1] [--out /tmp/bench_gravity.json]

1. Throughput: 24 h at 20 Hz of simulated free living (1.73 M uint8 samples): detector,
   robust vectors, bins, fit and apply, best of 3 runs; skdh's CalibrateAccelerometer on
   the same data in g, in the same run (its own timing, inside its process).
2. Accuracy, simulator (showcase, freeliving, drift): mean absolute error per axis
   against truth, for the prior alone, the oracle floor (``oracle_g``), the paper's method,
   ours, and actipy / wristpy / skdh fed the prior-calibrated data in g; 'refused' when a
   tool would not calibrate. Per axis the identifiability state of ours.
3. Real data (mobgap lower back, all nine recordings in a row, 100 Hz, in g): GGIR's
   still-window error of the recording as given and after our fit; then an injected
   miscalibration (8-bit counts, offsets +0.08/-0.05/+0.12 g, gains 1.07/0.94/1.02 around
   the datasheet nominal) recovered from the datasheet nominal as prior, against the
   recording's own calibration and its gravity-consistent form (scaled so that still
   windows read 1 g).

Prints tables, then ends with one JSON line.
"""
import argparse
import json
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.errors import InsufficientDataError  # noqa: E402
from accel_selfcal.core.gravity import calibrate_gravity, still_vectors  # noqa: E402
from accel_selfcal.core.gravity import calibration_error  # noqa: E402
from accel_selfcal.core.pipeline import PipelineConfig  # noqa: E402
from accel_selfcal.core.selfcal import calibrate_gietzelt  # noqa: E402
from accel_selfcal.realdata import load_mobgap  # noqa: E402
from accel_selfcal.sim.scenarios import oracle_g, simulate  # noqa: E402
from anchors import apply_result, run_anchors  # noqa: E402

DATA = pathlib.Path(__file__).resolve().parents[2] / 'shared' / 'data'
CFG = PipelineConfig()
W, S = CFG.window_size, CFG.threshold
TOOLS = ('actipy', 'wristpy', 'skdh')
INJECT_OFFSET_G = np.array([0.08, -0.05, 0.12])
INJECT_GAIN = np.array([1.07, 0.94, 1.02])


def mae(g, truth):
    """Return the per-axis mean absolute error."""
    return np.abs(np.asarray(g) - truth).mean(axis=0)


def fmt(values):
    """Format per-axis errors in mg, or a status word."""
    if isinstance(values, str):
        return f'{values:>20s}'
    return ' '.join(f'{1000 * v:6.1f}' for v in values)


def throughput(seed, hours):
    """Return our samples/s and the skdh result on ``hours`` of free living at 20 Hz."""
    rec = simulate('freeliving', seed=seed, duration=hours * 3600.0)
    raw = rec.raw
    prior = rec.factory
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        cal = calibrate_gravity(raw, W, S, prior)
        cal.apply(raw)
        best = min(best, time.perf_counter() - t0)
    ours = raw.shape[0] / best
    anchors = run_anchors(prior.apply(raw), rec.rate_hz, tools=('skdh',))
    sk = anchors['skdh']
    sk_rate = raw.shape[0] / sk['seconds'] if sk.get('seconds') else None
    print(f'throughput: {raw.shape[0]} samples ({hours} h at 20 Hz): ours {ours / 1e6:.2f} M/s '
          f'({best:.3f} s); skdh {sk["status"]} '
          f'{(sk_rate or 0) / 1e6:.2f} M/s ({sk.get("seconds", 0):.2f} s)')
    return ours, sk_rate, sk['status']


def sim_accuracy(seed, quick):
    """Return the simulator accuracy table: {scenario: {tool: per-axis errors or status}}."""
    table, states = {}, {}
    durations = {'showcase': None, 'freeliving': 3600.0 * (1 if quick else 6),
                 'drift': 3600.0 * (1 if quick else 4)}
    for scenario, duration in durations.items():
        rec = simulate(scenario, seed=seed, duration=duration)
        truth = rec.truth_g
        prior = rec.factory
        row = {'oracle': mae(oracle_g(rec), truth), 'prior (factory)': mae(
            prior.apply(rec.raw), truth)}
        row['gietzelt2008'] = mae(calibrate_gietzelt(rec.raw, W, S, 'median').apply(rec.raw),
                                  truth)
        variants = (('gravity', prior, 'offset'),
                    ('gravity (strict)', prior, 'prior'),
                    ('gravity (nominal prior)', CalibrationMap.nominal(4.0), 'offset'))
        for name, pr, partial in variants:
            try:
                cal = calibrate_gravity(rec.raw, W, S, pr, partial=partial)
                row[name] = mae(cal.apply(rec.raw), truth)
                states[f'{scenario}/{name}'] = {
                    'axes': cal.info['axes'], 'prior_source': cal.info['prior_source'],
                    'accepted': cal.info['accepted'], 'identified': list(cal.identified),
                    'still_window_error_before_g': cal.info['error_before_g'],
                    'still_window_error_after_g': cal.info['error_after_g']}
            except InsufficientDataError as exc:
                row[name] = 'refused'
                states[f'{scenario}/{name}'] = {'refused': str(exc)}
        acc = prior.apply(rec.raw)
        for tool, res in run_anchors(acc, rec.rate_hz, tools=TOOLS).items():
            g = apply_result(res, acc)
            row[tool] = res['status'] if g is None else mae(g, truth)
        table[scenario] = row
    return table, states


def mobgap(quick):
    """Return the real-data figures (still-window error and injected recovery)."""
    recs = load_mobgap(DATA / 'mobgap_lower_back')
    if quick:
        recs = recs[:3]
    acc = np.vstack([r['acc_g'] for r in recs])
    rate = recs[0]['rate_hz']
    w = int(round(W / 20.0 * rate))  # the same 2 s window at 100 Hz
    ident = CalibrationMap.identity()
    vec = still_vectors(acc, w, S, ident)
    norm = np.median(np.linalg.norm(vec, axis=1))
    out = {'samples': int(acc.shape[0]), 'still_windows': int(vec.shape[0]),
           'still_norm_median_g': float(norm),
           'still_error_as_given_g': calibration_error(vec, ident)}
    try:
        own_fit = calibrate_gravity(acc, w, S, ident, prior_source='recording')
        out['still_error_after_fit_g'] = calibration_error(vec, own_fit)
        out['own_fit_axes'] = own_fit.info['axes']
    except InsufficientDataError as exc:
        out['own_fit'] = f'refused: {exc}'
    nominal = CalibrationMap.nominal(4.0)
    inj = CalibrationMap(nominal.offset + INJECT_OFFSET_G * nominal.sensitivity,
                         nominal.sensitivity * INJECT_GAIN, method='injected')
    counts = np.clip(np.round(inj.inverse(acc)), 0, 255).astype(np.uint8)
    consistent = acc / norm
    refs = {'own': acc, 'gravity_consistent': consistent}
    rows = {'floor (injected map)': inj.apply(counts), 'prior (nominal)': nominal.apply(counts)}
    rows['gietzelt2008'] = calibrate_gietzelt(counts, w, S, 'median').apply(counts)
    try:
        cal = calibrate_gravity(counts, w, S, nominal)
        rows['gravity'] = cal.apply(counts)
        out['injected_axes'] = cal.info['axes']
    except InsufficientDataError as exc:
        rows['gravity'] = 'refused'
        out['injected_axes'] = str(exc)
    g_nominal = nominal.apply(counts)
    for tool, res in run_anchors(g_nominal, rate, tools=TOOLS).items():
        g = apply_result(res, g_nominal)
        rows[tool] = res['status'] if g is None else g
    table = {}
    for name, g in rows.items():
        table[name] = {ref: (g if isinstance(g, str) else float(np.abs(g - r).mean()))
                       for ref, r in refs.items()}
    out['injected'] = table
    return out


def seed_ratios(seeds):
    """Print and return error / oracle per axis for several sensors (seeds), ours only."""
    print('error / oracle floor per axis (x y z); states: o+g offset+gain, o offset, '
          'p prior')
    out = {}
    for seed in seeds:
        for scenario in ('showcase', 'freeliving', 'drift'):
            rec = simulate(scenario, seed=seed)
            ora = mae(oracle_g(rec), rec.truth_g)
            cells = []
            for pname, prior in (('factory', rec.factory),
                                 ('nominal', CalibrationMap.nominal(4.0))):
                unc = mae(prior.apply(rec.raw), rec.truth_g) / ora
                cell = {'uncalibrated': unc.tolist()}
                for partial in ('offset', 'prior'):
                    try:
                        cal = calibrate_gravity(rec.raw, W, S, prior, partial=partial)
                        ratio = mae(cal.apply(rec.raw), rec.truth_g) / ora
                        states = ','.join({'offset+gain': 'o+g', 'offset': 'o', 'prior': 'p',
                                           'gain': 'g'}[v] for v in cal.info['axes'].values())
                        cell[partial] = {'ratio': ratio.tolist(), 'axes': states,
                                         'accepted': cal.info['accepted']}
                    except InsufficientDataError as exc:
                        cell[partial] = {'refused': str(exc)}
                cells.append((pname, cell))
                out[f'{seed}/{scenario}/{pname}'] = cell
            print(f'  seed {seed} {scenario:10s} ' + ' | '.join(
                f"{p}: unc {np.round(c['uncalibrated'], 2).tolist()} fit "
                f"{np.round(c['offset'].get('ratio', [np.nan] * 3), 2).tolist()} "
                f"[{c['offset'].get('axes', 'refused')}]"
                f"{'' if c['offset'].get('accepted', True) else ' (fit refused: prior)'} "
                f"strict {np.round(c['prior'].get('ratio', [np.nan] * 3), 2).tolist()}"
                for p, c in cells), flush=True)
    return out


def main(argv=None):
    """Run the bench; print tables and one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--quick', action='store_true', help='1 h sims, 3 mobgap files')
    parser.add_argument('--out', default='/tmp/bench_gravity.json')
    parser.add_argument('--seeds', help='only the per-sensor ratio table, e.g. 1,2,3,4')
    args = parser.parse_args(argv)
    if args.seeds:
        ratios = seed_ratios([int(v) for v in args.seeds.split(',')])
        pathlib.Path(args.out).write_text(json.dumps(ratios, indent=1))
        print(json.dumps({'ratios': ratios}))
        return
    print(f'detector: window_size={W} threshold={S} (PipelineConfig defaults)')
    ours, sk_rate, sk_status = throughput(args.seed, 1 if args.quick else 24)
    table, states = sim_accuracy(args.seed, args.quick)
    print('\nMAE vs truth per axis (mg), seed', args.seed)
    for scenario, row in table.items():
        print(f'  {scenario}')
        for tool, val in row.items():
            print(f'    {tool:26s} {fmt(val)}')
        for key, st in states.items():
            if key.startswith(scenario + '/'):
                print(f'    {key.split("/", 1)[1]:26s} axes {st.get("axes", st)}')
    real = mobgap(args.quick)
    print('\nmobgap (real, lower back):', json.dumps({k: v for k, v in real.items()
                                                     if k != 'injected'}))
    print('  injected miscalibration, MAE (mg) vs own calibration / gravity-consistent')
    for name, val in real['injected'].items():
        print(f'    {name:26s} ' + ' / '.join(
            v if isinstance(v, str) else f'{1000 * v:6.1f}' for v in val.values()))
    errors = {}
    for scenario, row in table.items():
        for tool, val in row.items():
            errors.setdefault(tool, {})[scenario] = (
                val if isinstance(val, str) else float(np.mean(val)))
    for name, val in real['injected'].items():
        errors.setdefault(name, {})['mobgap_injected'] = val['gravity_consistent']
    result = {'samples_per_s': ours, 'skdh_samples_per_s': sk_rate,
              'skdh_status': sk_status, 'errors_g': errors,
              'per_axis_g': {sc: {t: (v if isinstance(v, str) else [float(x) for x in v])
                                  for t, v in row.items()} for sc, row in table.items()},
              'gravity_states': states, 'mobgap': real, 'seed': args.seed,
              'window_size': W, 'threshold': S, 'quick': args.quick}
    pathlib.Path(args.out).write_text(json.dumps(result, indent=1))
    print(json.dumps({'samples_per_s': ours, 'skdh_samples_per_s': sk_rate,
                      'errors_g': errors}))


if __name__ == '__main__':
    main()
