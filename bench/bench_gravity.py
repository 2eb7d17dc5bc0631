"""Gravity posterior estimator: accuracy over many sensors, coverage of its uncertainty, drift.

Run from the repository root (about 6 minutes on 2 shared cores with the defaults)::

    .venv/bin/python bench/bench_gravity.py [--seeds 20] [--sensors 200] [--quick]
        [--no-results] [--no-peers] [--no-7day] [--no-throughput] [--no-coverage]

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

5. Side by side (issue 27): on identical input, every scenario x prior x form above and
   the real recordings (mobgap lower back, imucal's six-position session, each as 8-bit
   counts under the same injected miscalibrations as 4, nominal prior): ours through
   ``calibrate_recording(..., 'gravity', ...)`` (the function ``calibrate --method
   gravity`` runs) and the streaming pipeline, beside gietzelt2008 and the field's
   calibrators in their own venv (bench/peers.py: the prior-free 6- and 9-parameter
   sphere fits on the same still-window vectors, skdh, actipy and a port of GGIR's
   g.calibrate, as shipped and forced): error / floor over all values, median and worst
   seed, refusals counted as the prior kept; who wins each row and, where a peer does,
   why (the axis and how much of it ours learned). ``--no-peers`` leaves it out; the peers'
   venv is made on first use (``make peers-venv`` makes it ahead).

Prints tables; the result files are docs/results/bench_gravity.txt and .json.
"""
import argparse
import pathlib
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from _paired import paired_ratio, paired_text, won_text  # noqa: E402
from _results import Results  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.errors import InsufficientDataError  # noqa: E402
from accel_selfcal.core.gravity import calibrate_gravity, still_vectors  # noqa: E402
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline  # noqa: E402
from accel_selfcal.core.priors import datasheet_prior, Prior, prior_for  # noqa: E402
from accel_selfcal.realdata import shared_data_dir  # noqa: E402
from accel_selfcal.core.selfcal import calibrate_gietzelt  # noqa: E402
from accel_selfcal.core.types import Recording  # noqa: E402
from accel_selfcal.tools.calibrate import calibrate_recording  # noqa: E402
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


def accuracy(seeds, quick, sbs=None):
    """Return {scenario: {prior: {...ratios per seed...}}} and print the table.

    ``sbs`` (a :class:`SideBySide`) receives every seed, prior and form for the peers.
    """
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
            try:  # the paper's method fitted on the first half (the peers' streaming form)
                paper2 = mae(calibrate_gietzelt(rec.raw[:half], W, S, 'median').apply(
                    rec.raw[half:]), truth[half:])
            except InsufficientDataError:
                paper2 = None
            hb = horizontal_bound(rec, floor)
            if hb is not None:
                bound.setdefault(hb[0], []).append(hb[1])
            for pname, prior in priors_of(rec).items():
                c = cells.setdefault(pname, {'prior': [], 'batch': [], 'stream': [],
                                             'prior_2nd': [], 'paper': [], 'refused': 0})
                c['prior'].append(mae(prior.apply(rec.raw), truth) / floor)
                c['prior_2nd'].append(mae(prior.apply(rec.raw[half:]), truth[half:]) / floor2)
                c['paper'].append(paper / floor)
                cal, _ = ours_batch(rec, pname, W)  # calibrate --method gravity's function
                if cal is not None:
                    c['batch'].append(mae(cal.apply(rec.raw), truth) / floor)
                else:
                    c['refused'] += 1
                    c['batch'].append(c['prior'][-1])
                g, _ = stream(rec.raw, prior)
                c['stream'].append(mae(g[half:], truth[half:]) / floor2)
                if sbs is not None:
                    learned = None if cal is None else cal.info.get('learned')
                    sbs.add((scenario, pname, 'batch'), rec.raw, prior, rec.rate_hz, W,
                            truth, floor, ours=None if cal is None else c['batch'][-1] * floor,
                            paper=paper, prior_err=c['prior'][-1] * floor, learned=learned)
                    sbs.add((scenario, pname, 'streaming 2nd half'), rec.raw, prior,
                            rec.rate_hz, W, truth[half:], floor2, stop=half,
                            score=slice(half, None), ours=c['stream'][-1] * floor2,
                            paper=paper2, prior_err=c['prior_2nd'][-1] * floor2,
                            learned=learned)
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
            # paired over the seeds, axis by axis (see vs_prior): a tie is not a loss
            for form, base in (('batch', 'prior'), ('stream', 'prior_2nd')):
                summary[f'{form}_vs_prior_paired'] = [
                    vs_prior(row[form][:, a], row[base][:, a]) for a in range(3)]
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
            for form in ('batch', 'stream'):
                pv = summ[f'{form}_vs_prior_paired']
                worse = ''.join('xyz'[a] for a, v in enumerate(pv) if v['worse'])
                print(f'  {pname:8s}   paired over the seeds, {form}: ours / prior per axis '
                      + '  '.join(f"{'xyz'[a]} {v['paired_gmean']:.3f} ({v['paired_lo']:.3f}-"
                                  f"{v['paired_hi']:.3f})" for a, v in enumerate(pv))
                      + ': ' + (f'WORSE on {worse}' if worse else 'worse on no axis'))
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


def _end_hits(rec, prior, pipe):
    """Return which of the 6 parameters ``pipe``'s streaming map holds within 2 sd at the end.

    The truth is the sensor's at the last sample's temperature; before its first used still
    window the learner has no map and its posterior is the prior.
    """
    end = sensor_params(rec)
    t_end = float(temperature_c(rec)[-1])
    true_end = np.concatenate([end.offset_at([t_end])[0], end.sensitivity_at([t_end])[0]])
    cal = pipe.learners['gravity'].calibration()
    return (_hits(cal, true_end) if cal is not None else
            np.abs(prior.theta - true_end) <= 2.0 * prior.std)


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
                    stream_hits.append(_end_hits(rec, prior, pipe))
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


# -- side by side with the field's calibrators (issue 27) ---------------------------------
#: The columns of the side-by-side table: ours, then every peer (bench/peers.py); a peer's
#: refusal keeps the prior (its error is the prior's, and it is counted).
PEER_COLUMNS = ('gietzelt2008', 'sphere6', 'sphere9', 'skdh shipped', 'skdh forced',
                'actipy shipped', 'actipy forced', 'ggir shipped', 'ggir forced')
#: The peers a row's winner is chosen among (forced or with no checks to relax).
FORCED_PEERS = ('gietzelt2008', 'sphere6', 'sphere9', 'skdh forced', 'actipy forced',
                'ggir forced')
#: Why a peer of each kind can beat ours, said in the row (with the axis it wins on).
PEER_WHY = {
    'sphere6': 'no prior: it moves every parameter as far as the windows say, where ours '
               'shrinks a weakly seen one toward the prior',
    'sphere9': 'no prior, and its cross-axis terms are applied to the output; ours '
               'estimates them as nuisance and applies a per-axis map (the floor\'s form)',
    'gietzelt2008': "the paper's per-axis extremes",
    'skdh forced': 'no prior (van Hees closest-point fit on its own 10 s windows)',
    'actipy forced': 'no prior (van Hees closest-point fit on its own 10 s windows)',
    'ggir forced': 'no prior (van Hees closest-point fit on its own 10 s windows)',
}
PEER_NOTE = ('ggir: a Python port of GGIR g.calibrate (bench/peers.py; R is installable '
             'from Debian but GGIR is not a Debian package); skdh 0.17.18 and actipy 3.8.3 '
             'in their own venv (bench/anchors.py); sphere6 / sphere9: scipy least squares '
             'on the still-window vectors ours is given. "shipped": defaults, a refusal '
             'keeps the prior; "forced": coverage, length and acceptance checks off, then '
             'fewer windows, then the still SD limit x2, x4, x8, until it answers. Streaming '
             'form: ours is the streaming pipeline over the second half; every peer (and '
             'gietzelt2008) is fitted on the first half and applied to the second.')


def ours_batch(rec, prior_name, window_size):
    """Ours through the public calibrate API (``calibrate --method gravity``'s function).

    Returns ``(map or None, reason)``: None when it refuses (the prior is kept), as the CLI
    does for a refused fit.
    """
    use = rec if prior_name == 'factory' else Recording(
        t_ns=rec.t_ns, raw=rec.raw, rate_hz=rec.rate_hz, meta=dict(rec.meta))
    try:
        cal, _ = calibrate_recording(use, 'gravity', window_size, S)
    except InsufficientDataError as exc:
        return None, str(exc)
    if cal.info.get('accepted') is False:
        return None, str(cal.info.get('reason', 'refused'))
    return cal, ''


def _err(g, truth):
    """Per-axis mean absolute error (g)."""
    return np.abs(np.asarray(g, dtype=float) - truth).mean(axis=0)


class SideBySide:
    """Collects per-seed errors of ours and the peers for the rows of one scenario."""

    def __init__(self):
        self.jobs, self.pending, self.rows = [], [], {}

    def add(self, key, raw, prior_map, rate, window_size, truth, floor_axes, stop=None,
            score=slice(None), ours=None, paper=None, prior_err=None, learned=None):
        """Queue one seed of row ``key``: the peers' job and the errors already known.

        ``stop``: the peers fit on ``raw[:stop]``; ``score``: the samples scored (g vs
        ``truth``, which covers ``raw[score]``); ``ours`` / ``paper`` / ``prior_err``:
        per-axis errors (g) of ours, gietzelt2008 and the prior on the scored samples.
        """
        fit = raw if stop is None else raw[:stop]
        win = still_vectors_plain(fit, window_size, prior_map)
        self.jobs.append({'raw': raw, 'offset': prior_map.offset,
                          'sensitivity': prior_map.sensitivity, 'rate': rate,
                          'windows': win, 'stop': stop})
        self.pending.append((key, prior_map, raw, score, truth, floor_axes,
                             {'ours': ours, 'gietzelt2008': paper, 'prior': prior_err},
                             learned))

    def run(self, res=None):
        """Run the peers on every queued job; fill :attr:`rows` with per-seed errors."""
        import peers
        try:
            answers = peers.run_peers(self.jobs) if self.jobs else []
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            if res is not None:
                res.skip('peers', f'their venv could not be made or run: {exc}')
            answers = [{} for _ in self.jobs]
        for (key, prior_map, raw, score, truth, floor_axes, known, learned), ans in zip(
                self.pending, answers):
            row = self.rows.setdefault(key, {'floor': [], 'cells': {}, 'learned': []})
            row['floor'].append(floor_axes)
            row['learned'].append(learned)
            g = prior_map.apply(raw[score])
            for name, e in known.items():
                row['cells'].setdefault(name, {'err': [], 'refused': 0, 'steps': []})
                cell = row['cells'][name]
                if e is None:  # refused: the prior kept
                    cell['refused'] += 1
                    e = known['prior']
                cell['err'].append(np.asarray(e, dtype=float))
            for peer, modes in ans.items():
                for mode, answer in modes.items():
                    name = peer if peer in peers.TEXTBOOK else f'{peer} {mode}'
                    cell = row['cells'].setdefault(name, {'err': [], 'refused': 0,
                                                          'steps': [], 'reasons': []})
                    out = peers.apply_answer(answer, g)
                    if out is None:
                        cell['refused'] += 1
                        cell.setdefault('reasons', []).append(answer.get('reason', ''))
                        cell['err'].append(np.asarray(known['prior'], dtype=float))
                    else:
                        cell['err'].append(_err(out, truth))
                    cell['steps'].append(answer.get('step'))
        self.jobs, self.pending = [], []


def still_vectors_plain(raw, window_size, prior_map):
    """Return the still-window vectors ours starts from (detector-passive, no norm test)."""
    from accel_selfcal.core.windows import still_vectors as sv
    return sv(raw, window_size, S, prior_map, norm_band=None)


def summarise_rows(rows, meta_of):
    """Return the side-by-side rows: per cell median and worst seed of error / floor."""
    out = []
    for key, row in rows.items():
        floor = np.asarray(row['floor'])                  # (seeds, 3)
        cells = {}
        for name, cell in row['cells'].items():
            err = np.asarray(cell['err'])                 # (seeds, 3)
            ratio = err.mean(axis=1) / floor.mean(axis=1)  # all values: error / floor
            cells[name] = {'median': float(np.median(ratio)), 'worst': float(np.max(ratio)),
                           'refused': int(cell['refused']), 'seeds': int(ratio.size),
                           'per_seed': ratio.tolist(),
                           'axes_median': np.median(err / floor, axis=0).tolist()}
            steps = [s for s in cell.get('steps', []) if s is not None]
            if cell.get('steps'):
                cells[name]['forced_steps'] = sorted(set(steps))
            if cell.get('reasons'):
                cells[name]['refusal'] = sorted(set(r[:120] for r in cell['reasons']))[0]
        entry = dict(meta_of(key), cells=cells)
        entry.update(verdict(cells, row['learned']))
        entry['vs_prior'] = vs_prior(cells['ours']['per_seed'], cells['prior']['per_seed'])
        out.append(entry)
    return out


def vs_prior(ours, prior):
    """Return ours against the prior it started from, strictly and paired over the seeds.

    Strict: the row's median and worst seed at or below the prior's (``median_ok``,
    ``worst_ok``). Paired: the same seed's error ratio ours / prior, as a geometric mean
    with a 95 % interval of its log (a seeded bootstrap over the seeds, 10 000 resamples
    of the mean); ``worse`` only when the
    whole interval lies above 1. On an axis the recording hardly informs, the posterior
    moves a fraction of its sd either way from the prior, so a strict median over 10-20
    seeds reads "worse" about half the time on a tie; the paired interval tells a tie from
    a loss. ``seeds_worse``: how many seeds ours is above the prior on.
    """
    ours, prior = np.asarray(ours, dtype=float), np.asarray(prior, dtype=float)
    gmean, lo, hi = paired_ratio(ours, prior)
    return {'median_ok': bool(np.median(ours) <= np.median(prior) + 1e-9),
            'worst_ok': bool(ours.max() <= prior.max() + 1e-9),
            'paired_gmean': gmean, 'paired_lo': lo, 'paired_hi': hi, 'worse': bool(lo > 1.0),
            'seeds_worse': int(np.sum(ours > prior + 1e-12)), 'seeds': int(ours.size)}


def vs_prior_text(v):
    """Return one row's comparison with its prior in a line."""
    return (f"vs prior: median {'<=' if v['median_ok'] else '>'}, worst seed "
            f"{'<=' if v['worst_ok'] else '>'}; paired ours / prior {v['paired_gmean']:.3f} "
            f"(95 % {v['paired_lo']:.3f}-{v['paired_hi']:.3f}), above the prior on "
            f"{v['seeds_worse']} of {v['seeds']} seeds: "
            + ('WORSE' if v['worse'] else 'not worse'))


def verdict(cells, learned):
    """Return who wins a row and, when a peer does, why (the axis, what ours kept)."""
    ours = cells['ours']
    peers_here = [p for p in FORCED_PEERS if p in cells]
    if not peers_here:
        return {'winner': 'ours', 'why': 'no peer ran', 'best_peer': None}
    best = min(peers_here, key=lambda p: cells[p]['median'])
    worst_best = min(peers_here, key=lambda p: cells[p]['worst'])
    med_ok = ours['median'] <= cells[best]['median'] + 1e-9
    worst_ok = ours['worst'] <= cells[best]['worst'] + 1e-9
    if med_ok and worst_ok:
        return {'winner': 'ours', 'best_peer': best, 'best_worst_peer': worst_best,
                'why': won_text(ours, cells[best], best)}
    if np.allclose(ours['per_seed'], cells['prior']['per_seed']):
        return {'winner': best, 'best_peer': best, 'best_worst_peer': worst_best,
                'why': f"{best} {cells[best]['median']:.2f} < ours {ours['median']:.2f}: "
                       'ours kept the prior on every seed (the streaming pipeline applies '
                       'the gravity map after PipelineConfig.gravity_warmup_windows used '
                       f'still windows, {CFG.gravity_warmup_windows} here: none was used)'}
    axes = np.asarray(ours['axes_median']) - np.asarray(cells[best]['axes_median'])
    axis = int(np.argmax(axes))
    what = 'median' if not med_ok else 'worst seed'
    why = (f"{best} {what} {cells[best]['median' if not med_ok else 'worst']:.2f} < ours "
           f"{ours['median' if not med_ok else 'worst']:.2f}; axis {'xyz'[axis]} "
           f"(ours {ours['axes_median'][axis]:.2f}, {best} "
           f"{cells[best]['axes_median'][axis]:.2f} x floor)")
    known = [np.asarray(v) for v in learned if v is not None]
    if known:
        lr = np.median(np.asarray(known), axis=0)
        why += (f"; ours learned {100 * lr[axis]:.0f} % of {'xyz'[axis]}'s offset and "
                f"{100 * lr[axis + 3]:.0f} % of its gain prior variance")
    why += f': {PEER_WHY.get(best, "")}'
    why += '; ' + paired_text(ours['per_seed'], cells[best]['per_seed'], best)
    return {'winner': best, 'why': why, 'best_peer': best, 'best_worst_peer': worst_best}


def closing_note(rows):
    """Return the closing note: how many rows ours wins, and each row a peer wins, why."""
    lost = [r for r in rows if r['winner'] != 'ours']
    text = (f'ours at or below the best forced peer (median and worst seed) in '
            f'{len(rows) - len(lost)} of {len(rows)} rows')
    if lost:
        text += '; a peer wins: ' + '; '.join(
            f"{r['where']} {r.get('prior', '')} {r['form']}: {r['winner']} ({r['why']})"
            for r in lost)
    vp = [r for r in rows if r.get('vs_prior')]
    strict = [r for r in vp if r['vs_prior']['median_ok'] and r['vs_prior']['worst_ok']]
    worse = [r for r in vp if r['vs_prior']['worse']]
    text += (f'. Against the prior it started from: median and worst seed at or below it in '
             f'{len(strict)} of {len(vp)} rows; paired over the seeds, worse in {len(worse)}')
    others = [r for r in vp if r not in strict]
    if others:
        text += ' (' + '; '.join(f"{r['where']} {r.get('prior', '')} {r['form']}: "
                                 f"{vs_prior_text(r['vs_prior'])}" for r in others) + ')'
    return text


def _short(v):
    """Return a ratio in at most 5 characters."""
    return f'{v:.2f}' if v < 100 else (f'{v:.0f}' if v < 1e4 else '>1e4')


def print_side_by_side(rows):
    """Print the side-by-side table (median | worst seed of error / floor)."""
    cols = ('prior', 'ours') + PEER_COLUMNS
    print('\nside by side (issue 27): error / floor over all values, median | worst seed; '
          '(k) = refusals (prior kept)')
    print('  ' + f'{"row":34s}' + ''.join(f'{c:>16s}' for c in cols) + '  winner')
    for r in rows:
        label = f"{r['where']} {r.get('prior', '')} {r['form']}"
        parts = []
        for c in cols:
            cell = r['cells'].get(c)
            if cell is None:
                parts.append(f'{"-":>16s}')
                continue
            txt = f"{_short(cell['median'])}|{_short(cell['worst'])}"
            if cell['refused']:
                txt += f"({cell['refused']})"
            parts.append(f'{txt:>16s}')
        print(f'  {label:34s}' + ''.join(parts) + f"  {r['winner']}")
        if r['why']:
            print(f"      why: {r['why']}")
        v = r.get('vs_prior')
        if v and not (v['median_ok'] and v['worst_ok']):
            print(f'      {vs_prior_text(v)}')
    print('  ' + PEER_NOTE)


def real_recordings(res, draws, quick):
    """Return ``{name: (reference g, rate, what it is)}`` of the real recordings present.

    mobgap lower back (the nine recordings in a row, made gravity-consistent as in
    :func:`mobgap`) and imucal's six-position session (its own reference calibration
    applied, every face 1.000 g): each turned into 8-bit counts by injected
    miscalibrations as :func:`mobgap` does.
    """
    from accel_selfcal.realdata import load_imucal_session, load_mobgap
    out = {}
    folder = DATA / 'mobgap_lower_back'
    if folder.exists():
        recs = load_mobgap(folder)[:3 if quick else None]
        acc = np.vstack([r['acc_g'] for r in recs])
        rate = recs[0]['rate_hz']
        w = int(round(W / 20.0 * rate))
        vec = still_vectors_plain(acc, w, CalibrationMap.identity())
        vec = vec[(np.linalg.norm(vec, axis=1) > 0.5) & (np.linalg.norm(vec, axis=1) < 1.5)]
        out['mobgap_lower_back'] = (acc / float(np.median(np.linalg.norm(vec, axis=1))),
                                    rate, f'{len(recs)} recordings in a row')
    else:
        res.skip('side by side: mobgap', f'{folder} is absent')
    folder = DATA / 'imucal_six_position'
    if folder.exists():
        data = load_imucal_session(folder)
        rate = float(1.0 / np.median(np.diff(data['t_s'])))
        out['imucal_six_position'] = (data['ref_g'], rate, 'six poses and three turns')
    else:
        res.skip('side by side: imucal', f'{folder} is absent')
    return out


def real_side_by_side(sbs, res, draws, quick):
    """Queue every real recording x injection (batch and streaming forms) for the peers."""
    nominal = CalibrationMap.nominal(4.0)
    sheet = datasheet_prior(4.0)
    found = real_recordings(res, draws, quick)
    for name, (ref, rate, _) in found.items():
        w = int(round(W / 20.0 * rate))
        config = PipelineConfig(window_size=w, rate_hz=float(rate))
        rng = np.random.default_rng(2024)  # the injections of mobgap()
        injections = [(INJECT_OFFSET_G, INJECT_GAIN)]
        for _ in range(draws):
            injections.append((rng.standard_normal(3) * sheet.offset_std_g,
                               1.0 + rng.standard_normal(3) * sheet.gain_std))
        half = ref.shape[0] // 2
        for off, gain in injections:
            inj = CalibrationMap(nominal.offset + off * nominal.sensitivity,
                                 nominal.sensitivity * gain, method='injected')
            counts = np.clip(np.round(inj.inverse(ref)), 0, 255).astype(np.uint8)
            t_ns = np.round(np.arange(counts.shape[0]) * 1e9 / rate).astype(np.int64)
            rec = Recording(t_ns=t_ns, raw=counts, rate_hz=float(rate))
            cal, _ = ours_batch(rec, 'nominal', w)
            try:
                paper = _err(calibrate_gietzelt(counts, w, S, 'median').apply(counts), ref)
            except InsufficientDataError:
                paper = None
            try:
                paper2 = _err(calibrate_gietzelt(counts[:half], w, S, 'median').apply(
                    counts[half:]), ref[half:])
            except InsufficientDataError:
                paper2 = None
            g, _ = stream(counts, nominal, config)
            learned = None if cal is None else cal.info.get('learned')
            sbs.add((name, 'nominal', 'batch'), counts, nominal, rate, w, ref,
                    _err(inj.apply(counts), ref),
                    ours=None if cal is None else _err(cal.apply(counts), ref), paper=paper,
                    prior_err=_err(nominal.apply(counts), ref), learned=learned)
            sbs.add((name, 'nominal', 'streaming 2nd half'), counts, nominal, rate, w,
                    ref[half:], _err(inj.apply(counts[half:]), ref[half:]), stop=half,
                    score=slice(half, None), ours=_err(g[half:], ref[half:]), paper=paper2,
                    prior_err=_err(nominal.apply(counts[half:]), ref[half:]),
                    learned=learned)
    return {k: {'rate_hz': v[1], 'what': v[2], 'samples': int(v[0].shape[0])}
            for k, v in found.items()}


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
    parser.add_argument('--no-7day', action='store_true',
                        help="leave out throughput's 7-day memory run (bench/throughput.py "
                             'alone writes it into bench_throughput.json)')
    parser.add_argument('--no-peers', action='store_true',
                        help='leave out the side-by-side with the field (bench/peers.py)')
    parser.add_argument('--no-coverage', action='store_true',
                        help='leave out the coverage section (development)')
    parser.add_argument('--no-throughput', action='store_true',
                        help='leave out the speed comparison (bench/throughput.py)')
    args = parser.parse_args(argv)
    # the bench-local modules imported now: a long run uses the code it started with
    import peers  # noqa: F401
    import throughput
    with Results('bench_gravity', enabled=not args.no_results) as res:
        print(f'detector: window_size={W} threshold={S} (PipelineConfig defaults); '
              f'seeds 1..{args.seeds}')
        sbs = SideBySide() if not args.no_peers else None
        res.figures['accuracy'] = accuracy(list(range(1, args.seeds + 1)), args.quick, sbs)
        if sbs is not None:
            real = real_side_by_side(sbs, res, args.mobgap_draws, args.quick)
            t0 = time.perf_counter()
            sbs.run(res)
            rows = summarise_rows(sbs.rows,
                                  lambda k: {'where': k[0], 'prior': k[1], 'form': k[2]})
            print_side_by_side(rows)
            closing = closing_note(rows)
            print(f'  {closing}\n  (peers: {time.perf_counter() - t0:.0f} s)')
            res.figures['side_by_side'] = {
                'rows': rows, 'columns': ['prior', 'ours', *PEER_COLUMNS],
                'forced_peers': list(FORCED_PEERS), 'note': PEER_NOTE, 'real': real,
                'closing': closing,
                'ours_wins_every_row': all(r['winner'] == 'ours' for r in rows)}
        else:
            res.skip('side by side', '--no-peers')
        res.figures['horizontal_bound'] = BOUND
        if args.no_coverage:
            res.skip('coverage', '--no-coverage')
        else:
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
            throughput.run(res, quick=args.quick, long_run=not args.no_7day)


if __name__ == '__main__':
    main()
