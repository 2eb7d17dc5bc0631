"""Gravity posterior estimator: accuracy over many sensors, coverage of its uncertainty, drift.

Run from the repository root (about 6 minutes on 2 shared cores with the defaults)::

    .venv/bin/python bench/bench_gravity.py [--seeds 20] [--sensors 200] [--quick]
        [--no-results]

1. Accuracy (simulator; scenarios showcase, freeliving 6 h, drift 4 h and shortwaist; seeds
   1..N, each a sensor of ``draw_sensor``; factory ``K`` prior and datasheet nominal prior):
   mean absolute error per axis against truth as a ratio to the oracle floor (the true
   per-axis map at each sample's temperature), for the prior alone, the batch fit on the
   whole recording, and the streaming pipeline over the second half of the run. Median
   and worst seed per axis; whether every axis's median is no worse than the prior's; the
   paper's method (``gietzelt2008``, unchanged) beside it. 1b: what the still windows
   say about a near-horizontal axis's offset at best: the true map (cross-axis matrix
   included) with only that offset fitted to the still-window norms (trimmed least
   squares on a 1 mg grid), as error / floor per axis (:func:`horizontal_bound`).
2. Coverage: per scenario and prior, N sensors drawn from that prior (true parameters =
   prior mean + prior std x N(0, 1), at the recording's mean temperature); the share of
   the 6 N parameters within 2 posterior sd of the truth (batch; target 90-98 %), and the
   same for the streaming filter's final map on shortwaist (against the truth at the
   last sample's temperature). freeliving and drift run 1 h here to keep the bench short.
3. Drift: the streaming second-half ratio on the drift scenario (from 1) and on the bundled
   drift bag (bags/drift), factory and nominal priors.
4. Real data (mobgap lower back, the nine recordings in a row, 100 Hz, about 10 min):
   8-bit counts with an injected datasheet-sized miscalibration (the fixed one of earlier
   rounds, then N draws from the datasheet prior), recovered from the datasheet nominal;
   error per value against the recording's gravity-consistent form (scaled so that still
   windows read 1 g), beside the floor (the injected map itself). Skipped, and said so,
   when the real recordings are absent.

Prints tables; the result files are docs/results/bench_gravity.txt and .json.
"""
import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from _results import Results  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.errors import InsufficientDataError  # noqa: E402
from accel_selfcal.core.gravity import calibrate_gravity, still_vectors  # noqa: E402
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline  # noqa: E402
from accel_selfcal.core.priors import datasheet_prior, Prior, prior_for  # noqa: E402
from accel_selfcal.realdata import shared_data_dir  # noqa: E402
from accel_selfcal.core.selfcal import calibrate_gietzelt  # noqa: E402
from accel_selfcal.sim.scenarios import (oracle_g, sensor_params, simulate,  # noqa: E402
                                         temperature_c)

REPO = pathlib.Path(__file__).resolve().parents[1]
DATA = shared_data_dir()  # $ACCEL_SELFCAL_SHARED_DATA, else shared/data beside the clone
CFG = PipelineConfig()
W, S = CFG.window_size, CFG.threshold
SCENARIOS = {'showcase': None, 'freeliving': 6 * 3600.0, 'drift': 4 * 3600.0,
             'shortwaist': None}
COVERAGE_DURATION = {'showcase': None, 'freeliving': 3600.0, 'drift': 3600.0,
                     'shortwaist': None}
STREAM_COVERAGE = ('shortwaist',)
INJECT_OFFSET_G = np.array([0.08, -0.05, 0.12])
INJECT_GAIN = np.array([1.07, 0.94, 1.02])


def mae(g, truth):
    """Return the per-axis mean absolute error."""
    return np.abs(np.asarray(g) - truth).mean(axis=0)


def stream(raw, prior, config=CFG):
    """Return the streaming pipeline's output over ``raw`` and the final map."""
    pipe = StreamingPipeline(config, prior)
    out = np.empty(raw.shape)
    for start in range(0, raw.shape[0], 4096):
        out[start:start + 4096], _ = pipe.process(raw[start:start + 4096])
    return out, pipe


def priors_of(rec):
    """Return the two priors of the accuracy tables for a recording."""
    return {'factory': rec.factory, 'nominal': CalibrationMap.nominal(4.0)}


def accuracy(seeds, quick):
    """Return {scenario: {prior: {...ratios per seed...}}} and print the table."""
    out = {}
    for scenario, duration in SCENARIOS.items():
        if quick and duration:
            duration = 3600.0
        out[scenario] = {}
        cells = {}
        bound = {}
        t0 = time.perf_counter()
        for seed in seeds:
            rec = simulate(scenario, seed=seed, duration=duration)
            truth = rec.truth_g
            floor = mae(oracle_g(rec), truth)
            half = len(rec) // 2
            floor2 = mae(oracle_g(rec)[half:], truth[half:])
            paper = mae(calibrate_gietzelt(rec.raw, W, S, 'median').apply(rec.raw), truth)
            hb = horizontal_bound(rec, floor)
            if hb is not None:
                bound.setdefault(hb[0], []).append(hb[1])
            for pname, prior in priors_of(rec).items():
                c = cells.setdefault(pname, {'prior': [], 'batch': [], 'stream': [],
                                             'prior_2nd': [], 'paper': [], 'refused': 0})
                c['prior'].append(mae(prior.apply(rec.raw), truth) / floor)
                c['prior_2nd'].append(mae(prior.apply(rec.raw[half:]), truth[half:]) / floor2)
                c['paper'].append(paper / floor)
                try:
                    cal = calibrate_gravity(rec.raw, W, S, prior)
                    c['batch'].append(mae(cal.apply(rec.raw), truth) / floor)
                except InsufficientDataError:
                    c['refused'] += 1
                    c['batch'].append(c['prior'][-1])
                g, _ = stream(rec.raw, prior)
                c['stream'].append(mae(g[half:], truth[half:]) / floor2)
        for pname, c in cells.items():
            row = {k: np.asarray(v) for k, v in c.items() if k != 'refused'}
            summary = {k: {'median': np.median(v, axis=0).tolist(),
                           'worst': np.max(v, axis=0).tolist()} for k, v in row.items()}
            summary['refused'] = c['refused']
            summary['batch_never_worse_than_prior'] = bool(np.all(
                np.median(row['batch'], axis=0) <= np.median(row['prior'], axis=0) + 1e-9))
            summary['stream_never_worse_than_prior'] = bool(np.all(
                np.median(row['stream'], axis=0) <= np.median(row['prior_2nd'], axis=0)
                + 1e-9))
            out[scenario][pname] = summary
        print(f'\n{scenario} ({len(seeds)} seeds, {time.perf_counter() - t0:.0f} s): error '
              '/ oracle floor per axis x y z, median | worst seed')
        for pname, summ in out[scenario].items():
            for key in ('prior', 'batch', 'stream', 'paper'):
                med, worst = summ[key]['median'], summ[key]['worst']
                label = {'prior': 'prior alone', 'batch': 'gravity batch',
                         'stream': 'gravity streaming, 2nd half',
                         'paper': 'gietzelt2008 (batch)'}[key]
                print(f'  {pname:8s} {label:28s} ' + ' '.join(f'{v:5.2f}' for v in med)
                      + ' | ' + ' '.join(f'{v:5.2f}' for v in worst))
            print(f'  {pname:8s} never worse than the prior (median, every axis): batch '
                  f"{summ['batch_never_worse_than_prior']}, streaming "
                  f"{summ['stream_never_worse_than_prior']}; refused {summ['refused']}")
        BOUND[scenario] = {}
        for axis, rows in sorted(bound.items()):
            rows = np.asarray(rows)
            BOUND[scenario]['xyz'[axis]] = {'seeds': int(rows.shape[0]),
                                            'median': np.median(rows, axis=0).tolist(),
                                            'worst': np.max(rows, axis=0).tolist()}
            print(f"  oracle-aided: only {'xyz'[axis]}'s offset fitted, all else true "
                  f'({rows.shape[0]} seeds with {"xyz"[axis]} near horizontal) '
                  + ' '.join(f'{v:5.2f}' for v in np.median(rows, axis=0)) + ' | '
                  + ' '.join(f'{v:5.2f}' for v in np.max(rows, axis=0)))
    return out


#: Section 1b (filled by :func:`accuracy`): {scenario: {axis: {median, worst, seeds}}}.
BOUND = {}


#: Half-width (g) and step of the grid of the oracle-aided horizontal offset (section 1b).
BOUND_HALF_G, BOUND_STEP_G = 0.15, 0.001
#: Residuals past this (g) count as this in its least squares (a trimmed fit).
BOUND_TRIM_G = 0.03


def horizontal_bound(rec, floor):
    """Return the oracle-aided error of the near-horizontal axis, or None when none is.

    The true map at the recording's mean temperature, cross-axis matrix included, with
    only the offset of the axis that stays nearest 0 g (below 0.5 g in every still
    window) left free and fitted by trimmed least squares of the still windows' norms
    on a 1 mg grid: what the still-window norms say about that offset when nothing else
    is unknown. Returns ``(axis, per-axis error / floor)`` of that map.
    """
    params = sensor_params(rec)
    temp = float(np.mean(temperature_c(rec)))
    off, sens = params.offset_at([temp])[0], params.sensitivity_at([temp])[0]
    true = CalibrationMap(off, sens)
    vec = still_vectors(rec.raw, W, S, true)
    if vec.shape[0] == 0:
        return None
    reach = np.abs(true.apply(vec)).max(axis=0)
    axis = int(np.argmin(reach))
    if reach[axis] >= 0.5:
        return None
    uncross = np.linalg.inv(params.cross_axis).T
    grid = np.arange(-BOUND_HALF_G, BOUND_HALF_G + BOUND_STEP_G / 2, BOUND_STEP_G)
    cost = []
    for d in grid:
        o = off.copy()
        o[axis] += d * sens[axis]
        r = np.linalg.norm(((vec - o) / sens) @ uncross, axis=1) - 1.0
        cost.append(float(np.sum(np.minimum(r * r, BOUND_TRIM_G ** 2))))
    o = off.copy()
    o[axis] += grid[int(np.argmin(cost))] * sens[axis]
    return axis, mae(CalibrationMap(o, sens).apply(rec.raw), rec.truth_g) / floor


def _drawn_prior(rec, pname, rng):
    """Return ``(prior, true theta)``: a prior whose mean is the truth minus a prior draw."""
    params = sensor_params(rec)
    temp = float(temperature_c(rec).mean())
    true = np.concatenate([params.offset_at([temp])[0], params.sensitivity_at([temp])[0]])
    base = prior_for(rec.factory if pname == 'factory' else CalibrationMap.nominal(4.0))
    mean = true - rng.standard_normal(6) * base.std
    method = 'factory' if pname == 'factory' else 'nominal'
    prior = Prior(CalibrationMap(mean[:3], mean[3:], method=method), base.offset_std_g,
                  base.gain_std, base.source)
    return prior, true


def _hits(cal, true):
    sd = np.asarray(cal.info['offset_sd_counts'] + cal.info['sensitivity_sd_counts'])
    est = np.concatenate([cal.offset, cal.sensitivity])
    return np.abs(est - true) <= 2.0 * sd


def coverage(sensors, quick):
    """Return {scenario: {prior: share within 2 sd}} over sensors drawn from the prior."""
    out = {}
    print(f'\ncoverage: share of parameters within 2 posterior sd of the truth, {sensors} '
          'sensors drawn from the prior per cell (target 0.90-0.98)')
    for scenario, duration in COVERAGE_DURATION.items():
        if quick and duration:
            duration = 1800.0
        out[scenario] = {}
        for pname in ('factory', 'nominal'):
            hits, stream_hits, t0 = [], [], time.perf_counter()
            for k in range(sensors):
                seed = 1000 + k
                rec = simulate(scenario, seed=seed, duration=duration)
                prior, true = _drawn_prior(rec, pname, np.random.default_rng([seed, 7]))
                try:
                    hits.append(_hits(calibrate_gravity(rec.raw, W, S, prior), true))
                except InsufficientDataError:
                    hits.append(np.zeros(6, bool))
                if scenario in STREAM_COVERAGE:
                    _, pipe = stream(rec.raw, prior)
                    end = sensor_params(rec)
                    t_end = float(temperature_c(rec)[-1])
                    true_end = np.concatenate([end.offset_at([t_end])[0],
                                               end.sensitivity_at([t_end])[0]])
                    cal = pipe.learners['gravity'].calibration()
                    # no map before its first used still window: the posterior is the prior
                    stream_hits.append(_hits(cal, true_end) if cal is not None else
                                       np.abs(prior.theta - true_end) <= 2.0 * prior.std)
            hits = np.asarray(hits)
            cell = {'batch': float(hits.mean()), 'batch_per_parameter':
                    hits.mean(axis=0).tolist(), 'sensors': sensors}
            if stream_hits:
                cell['streaming'] = float(np.mean(stream_hits))
            out[scenario][pname] = cell
            print(f'  {scenario:10s} {pname:8s} batch {cell["batch"]:.3f} (per parameter '
                  f'ox oy oz sx sy sz: ' + ' '.join(f'{v:.2f}' for v in
                                                    cell['batch_per_parameter'])
                  + ')' + (f'  streaming {cell["streaming"]:.3f}' if stream_hits else '')
                  + f'  [{time.perf_counter() - t0:.0f} s]', flush=True)
    return out


def drift_bag(res):
    """Return the streaming second-half ratio on the bundled drift bag (bags/drift)."""
    path = REPO / 'bags' / 'drift'
    if not path.exists():
        res.skip('drift bag', f'{path} is absent')
        return None
    from accel_selfcal.bag.reader import read_recording
    rec = read_recording(str(path))
    truth = rec.truth_g
    half = len(rec.raw) // 2
    floor2 = mae(oracle_g(rec)[half:], truth[half:])
    out = {}
    print('\nbundled drift bag (1 h, temperature cycle): error / floor, 2nd half, x y z')
    for pname, prior in (('factory', rec.factory), ('nominal', CalibrationMap.nominal(4.0))):
        raw = np.asarray(rec.raw, dtype=float)
        g, pipe = stream(raw, prior)
        ratio = mae(g[half:], truth[half:]) / floor2
        try:
            cal = calibrate_gravity(raw, W, S, prior)
            batch = (mae(cal.apply(raw[half:]), truth[half:]) / floor2).tolist()
        except InsufficientDataError as exc:
            batch = f'refused: {exc}'
        prior_ratio = mae(prior.apply(raw[half:]), truth[half:]) / floor2
        out[pname] = {'streaming': ratio.tolist(), 'batch': batch,
                      'prior': prior_ratio.tolist()}
        print(f'  {pname:8s} streaming ' + ' '.join(f'{v:5.2f}' for v in ratio)
              + '   prior ' + ' '.join(f'{v:5.2f}' for v in prior_ratio)
              + '   batch (one map) ' + (batch if isinstance(batch, str) else
                                         ' '.join(f'{v:5.2f}' for v in batch)))
    return out


def mobgap(res, draws, quick):
    """Return the real-data figures (injected miscalibration, nominal prior)."""
    folder = DATA / 'mobgap_lower_back'
    if not folder.exists():
        res.skip('mobgap', f'{folder} is absent (the real-data section needs it)')
        return None
    from accel_selfcal.realdata import load_mobgap
    recs = load_mobgap(folder)
    if quick:
        recs = recs[:3]
    acc = np.vstack([r['acc_g'] for r in recs])
    rate = recs[0]['rate_hz']
    w = int(round(W / 20.0 * rate))  # the same 2 s window at 100 Hz
    ident = CalibrationMap.identity()
    vec = still_vectors(acc, w, S, ident)
    norm = float(np.median(np.linalg.norm(vec, axis=1)))
    consistent = acc / norm
    nominal = CalibrationMap.nominal(4.0)
    config = PipelineConfig(window_size=w, rate_hz=float(rate))
    sheet = datasheet_prior(4.0)
    rng = np.random.default_rng(2024)
    injections = [('fixed', INJECT_OFFSET_G, INJECT_GAIN)]
    for k in range(draws):
        injections.append((f'draw {k + 1}', rng.standard_normal(3) * sheet.offset_std_g,
                           1.0 + rng.standard_normal(3) * sheet.gain_std))
    rows = []
    for name, off, gain in injections:
        inj = CalibrationMap(nominal.offset + off * nominal.sensitivity,
                             nominal.sensitivity * gain, method='injected')
        counts = np.clip(np.round(inj.inverse(acc)), 0, 255).astype(np.uint8)

        def err(g):
            return float(np.abs(g - consistent).mean())
        row = {'name': name, 'floor': err(inj.apply(counts)),
               'prior': err(nominal.apply(counts))}
        try:
            row['batch'] = err(calibrate_gravity(counts, w, S, nominal).apply(counts))
        except InsufficientDataError as exc:
            row['batch'] = f'refused: {exc}'
        g, _ = stream(counts, nominal, config)
        half = len(g) // 2
        row['stream_2nd_half'] = float(np.abs(g[half:] - consistent[half:]).mean())
        row['floor_2nd_half'] = float(np.abs(inj.apply(counts[half:])
                                             - consistent[half:]).mean())
        rows.append(row)
    print(f'\nmobgap lower back, {len(recs)} recordings in a row '
          f'({acc.shape[0] / rate / 60:.1f} min at {rate:g} Hz), injected miscalibration, '
          'nominal prior: mean error per value vs gravity-consistent (mg)')
    for row in rows:
        batch = row['batch']
        print(f"  {row['name']:8s} floor {1000 * row['floor']:5.1f}  prior "
              f"{1000 * row['prior']:6.1f}  batch "
              + (batch if isinstance(batch, str) else f'{1000 * batch:5.1f} '
                 f'({batch / row["floor"]:.2f}x)')
              + f"  streaming 2nd half {1000 * row['stream_2nd_half']:5.1f} "
              f"({row['stream_2nd_half'] / row['floor_2nd_half']:.2f}x)")
    ratios = [r['batch'] / r['floor'] for r in rows if not isinstance(r['batch'], str)]
    sratios = [r['stream_2nd_half'] / r['floor_2nd_half'] for r in rows]
    summary = {'rows': rows, 'still_norm_median_g': norm, 'minutes': acc.shape[0] / rate / 60,
               'batch_ratio_median': float(np.median(ratios)) if ratios else None,
               'batch_ratio_worst': float(np.max(ratios)) if ratios else None,
               'stream_ratio_median': float(np.median(sratios)),
               'stream_ratio_worst': float(np.max(sratios))}
    print(f"  batch / floor: median {summary['batch_ratio_median']:.2f}, worst "
          f"{summary['batch_ratio_worst']:.2f}; streaming 2nd half / floor: median "
          f"{summary['stream_ratio_median']:.2f}, worst {summary['stream_ratio_worst']:.2f}")
    return summary


def main(argv=None):
    """Run the bench; print tables and write the result files."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=20, help='sensors per accuracy cell')
    parser.add_argument('--sensors', type=int, default=200,
                        help='sensors drawn from the prior per coverage cell')
    parser.add_argument('--mobgap-draws', type=int, default=20)
    parser.add_argument('--quick', action='store_true',
                        help='1 h / 30 min sims and 3 mobgap files (development)')
    parser.add_argument('--no-results', action='store_true', help='write no result files')
    parser.add_argument('--no-throughput', action='store_true',
                        help='leave out the speed comparison (bench/throughput.py)')
    args = parser.parse_args(argv)
    with Results('bench_gravity', enabled=not args.no_results) as res:
        print(f'detector: window_size={W} threshold={S} (PipelineConfig defaults); '
              f'seeds 1..{args.seeds}')
        res.figures['accuracy'] = accuracy(list(range(1, args.seeds + 1)), args.quick)
        res.figures['horizontal_bound'] = BOUND
        res.figures['coverage'] = coverage(args.sensors, args.quick)
        res.figures['drift_bag'] = drift_bag(res)
        res.figures['mobgap'] = mobgap(res, args.mobgap_draws, args.quick)
        res.figures['settings'] = {'seeds': args.seeds, 'sensors': args.sensors,
                                   'quick': args.quick, 'window_size': W, 'threshold': S}
        if args.no_throughput:
            res.skip('throughput', '--no-throughput')
        else:
            # the fair side-by-side speed comparison (bench/throughput.py; alone it writes
            # docs/results/bench_throughput.*): samples_per_s, skdh_samples_per_s,
            # actipy_samples_per_s, peak_rss_ratio in this file's closing JSON too
            import throughput
            throughput.run(res, quick=args.quick)


if __name__ == '__main__':
    main()
