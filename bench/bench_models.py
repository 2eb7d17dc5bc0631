"""Model choice, cross-axis variants, the temperature term, the worst real recording.

Run from the repository root (niced; about 25 min on 2 shared cores with the defaults)::

    nice .venv/bin/python bench/bench_models.py [--seeds 8] [--sensors 40] [--draws 20]
        [--quick] [--no-results]

1. Cross-axis variants (issue 27): each simulator scenario (showcase, shortwaist,
   freeliving 1 h, rotational) with the sensor's cross-axis terms as drawn (x1), absent
   (x0) and their spread doubled (x2); factory and nominal priors; the batch fit with the
   model chosen from the data (``model='auto'``) beside the 9-parameter fit of earlier
   releases (``'offset+gain+cross'``): median and worst seed of the error / oracle floor
   per axis, and which model the data chose.
2. Coverage with model choice on: sensors drawn from the prior (as bench_gravity.py
   section 2: truth = prior mean + prior sd x N(0, 1) at the recording's mean
   temperature), every scenario, both priors, cross-axis x0 / x1 / x2; the share of the 6
   parameters within 2 posterior sd (target 0.90-0.98); the streaming learner's final
   map on shortwaist too. 2b: the lowest cell again over 100 sensors, with the model
   chosen and held at 9 parameters.
3. Temperature (issue 28): the drift scenario (4 h, a 14-20 degC sunny-day cycle) with
   its temperature channel: the one-map batch against the batch with the temperature
   term (map applied at each sample's temperature), per axis and seed; the target: at
   most 1.2x the floor wherever the one-map batch is 1.5x or more; per cell also the true
   map at the mean temperature (a perfect one-map: where it is under 1.5x the excess is not
   the temperature's). Again on the same recordings with the table sensor laid on its six
   faces in turn (``simulate(table_faces=True)``, batch only). Coverage with the
   temperature on (drift 1 h, sensors drawn from the prior; the slopes against the
   sensor's true temperature coefficients too), as drawn and on six faces.
4. The worst real recording (mobgap lower back, 8-bit counts with injected datasheet
   miscalibrations, nominal prior, as bench_gravity.py section 4): per injection the
   ratio to the floor, the windows kept against those the injected (true) map keeps,
   the bins, the band refits, the model chosen, and the near-horizontal axis's offset
   error in its own posterior sd.
5. CPU (``--sections 5``; its own result file, bench_models_cpu), CPU time, as ratios in
   one run: the streaming pipeline per sample against the same pipeline
   without the gravity learner (bench_core.py's span, interleaved, best of each over 9
   rounds); and the estimator's share of the offline pass on a 24 h 20 Hz
   recording (throughput.py's wrist-like day: calibrate_gravity with its still-window
   pass answered at once, over the whole calibrate_gravity plus apply; each the best of
   its calls in 3 interleaved rounds).

Prints tables; the result files are docs/results/bench_models.txt and .json (a run of some
of sections 1-4 keeps the others' figures and text from the file in place, each saying
which run made it), and for
section 5 (``nice .venv/bin/python bench/bench_models.py --sections 5``)
docs/results/bench_models_cpu.txt and .json.
"""
import argparse
import json
import pathlib
import sys
import time
from collections import Counter

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from _results import Results  # noqa: E402
# the prior drawn around the truth and the 2-sd hits: the same as bench_gravity's coverage
from bench_gravity import (_drawn_prior as _drawn, _end_hits, _hits, mae,  # noqa: E402
                           priors_of)
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.errors import InsufficientDataError  # noqa: E402
from accel_selfcal.core.gravity import calibrate_gravity, still_vectors  # noqa: E402
from accel_selfcal.core.gravity.temperature import apply_temperature  # noqa: E402
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline  # noqa: E402
from accel_selfcal.core.priors import datasheet_prior  # noqa: E402
from accel_selfcal.realdata import shared_data_dir  # noqa: E402
from accel_selfcal.sim.scenarios import (oracle_g, sensor_params, simulate,  # noqa: E402
                                         temperature_c)

CFG = PipelineConfig()
W, S = CFG.window_size, CFG.threshold
VARIANTS = (('showcase', None), ('shortwaist', None), ('freeliving', 3600.0),
            ('rotational', None))
COVERAGE = (('showcase', None), ('shortwaist', None), ('freeliving', 3600.0),
            ('drift', 3600.0))
CROSS = (0.0, 1.0, 2.0)
FORCED = 'offset+gain+cross'


def _fit(raw, prior, **kw):
    try:
        return calibrate_gravity(raw, W, S, prior, **kw)
    except InsufficientDataError:
        return None


def _per_cell(table, quick, fill):
    """Return {scenario: {'x<cross>': fill(scenario, duration, cross)}} over ``table`` x CROSS.

    ``quick``: every scenario with a duration runs 30 min. Each cell's seconds are printed
    after it.
    """
    out = {}
    for scenario, duration in table:
        if quick and duration:
            duration = 1800.0
        out[scenario] = {}
        for cross in CROSS:
            t0 = time.perf_counter()
            out[scenario][f'x{cross:g}'] = fill(scenario, duration, cross)
            print(f'    [{time.perf_counter() - t0:.0f} s]', flush=True)
    return out


def variants(seeds, quick):
    """Section 1: {scenario: {cross: {prior: {auto, forced, chosen}}}}."""
    print('\n1. cross-axis variants: batch error / oracle floor per axis x y z, median | '
          f'worst of {len(seeds)} seeds; model chosen by the data (auto) beside {FORCED}')

    def fill(scenario, duration, cross):
        cells = {}
        for seed in seeds:
            rec = simulate(scenario, seed=seed, duration=duration, cross_axis=cross)
            floor = mae(oracle_g(rec), rec.truth_g)
            for pname, prior in priors_of(rec).items():
                c = cells.setdefault(pname, {'auto': [], 'forced': [], 'chosen': []})
                for key, model in (('auto', 'auto'), ('forced', FORCED)):
                    cal = _fit(rec.raw, prior, model=model)
                    use = prior if cal is None else cal
                    c[key].append(mae(use.apply(rec.raw), rec.truth_g) / floor)
                    if key == 'auto':
                        c['chosen'].append('refused' if cal is None else
                                           cal.info['model']['chosen'])
        row = {}
        for pname, c in cells.items():
            row[pname] = {k: {'median': np.median(c[k], axis=0).tolist(),
                              'worst': np.max(c[k], axis=0).tolist()}
                          for k in ('auto', 'forced')}
            row[pname]['chosen'] = dict(Counter(c['chosen']))
            a, f = row[pname]['auto'], row[pname]['forced']
            print(f'  {scenario:10s} x{cross:g} {pname:8s} auto '
                  + ' '.join(f'{v:5.2f}' for v in a['median']) + ' | '
                  + ' '.join(f'{v:5.2f}' for v in a['worst']) + f'   {FORCED} '
                  + ' '.join(f'{v:5.2f}' for v in f['median']) + ' | '
                  + ' '.join(f'{v:5.2f}' for v in f['worst'])
                  + f'   chosen {row[pname]["chosen"]}')
        return row
    return _per_cell(VARIANTS, quick, fill)


def _stream(raw, prior, temperature=None):
    pipe = StreamingPipeline(CFG, prior)
    learner = pipe.learners['gravity']
    out = np.empty(raw.shape)
    step = 400   # 20 s blocks: the temperature changes little within one
    for start in range(0, raw.shape[0], step):
        if temperature is not None:
            learner.set_temperature(float(np.mean(temperature[start:start + step])))
        out[start:start + step], _ = pipe.process(raw[start:start + step])
    return out, pipe


def coverage(sensors, quick):
    """Section 2: {scenario: {cross: {prior: share}}} with model choice on."""
    print(f'\n2. coverage with model choice on: share of the 6 parameters within 2 '
          f'posterior sd, {sensors} sensors drawn from the prior per cell (target 0.90-0.98)')

    def fill(scenario, duration, cross):
        row = {}
        for pname in ('factory', 'nominal'):
            hits, stream_hits, chosen = [], [], Counter()
            for k in range(sensors):
                seed = 1000 + k
                rec = simulate(scenario, seed=seed, duration=duration, cross_axis=cross)
                prior, true = _drawn(rec, pname, np.random.default_rng([seed, 7]))
                cal = _fit(rec.raw, prior)
                hits.append(np.zeros(6, bool) if cal is None else _hits(cal, true))
                chosen['refused' if cal is None else cal.info['model']['chosen']] += 1
                if scenario == 'shortwaist':
                    _, pipe = _stream(rec.raw, prior)
                    stream_hits.append(_end_hits(rec, prior, pipe))
            cell = {'batch': float(np.mean(hits)), 'sensors': sensors,
                    'per_parameter': np.mean(hits, axis=0).tolist(),
                    'chosen': dict(chosen)}
            if stream_hits:
                cell['streaming'] = float(np.mean(stream_hits))
            row[pname] = cell
            print(f'  {scenario:10s} x{cross:g} {pname:8s} batch {cell["batch"]:.3f}'
                  + (f'  streaming {cell["streaming"]:.3f}' if stream_hits else '')
                  + f'  chosen {dict(chosen)}', flush=True)
        return row
    out = _per_cell(COVERAGE, quick, fill)
    cells = [(c[k], sc, cross, pname, k) for sc, rows in out.items()
             for cross, row in rows.items() for pname, c in row.items()
             for k in ('batch', 'streaming') if k in c]
    low = min(cells)
    out['range'] = [float(low[0]), float(max(cells)[0])]
    out['all_within_target'] = bool(0.90 <= low[0] and max(cells)[0] <= 0.98)
    print(f'  every cell: {out["range"][0]:.3f} .. {out["range"][1]:.3f}; within 0.90-0.98: '
          f'{out["all_within_target"]}')
    out['lowest_again'] = lowest_again(low, 100 if not quick else 4, quick)
    return out


def lowest_again(low, sensors, quick):
    """Section 2b: the lowest coverage cell again over more sensors, model chosen and held.

    40 sensors give a share to about +-0.02 (one sd); this says whether the lowest cell is
    below the target or its draw, and whether model choice moves it.
    """
    _, scenario, cross, pname, kind = low
    duration = dict(COVERAGE)[scenario]
    if quick and duration:
        duration = 1800.0
    hits = {'auto': [], FORCED: []}
    for k in range(sensors):
        seed = 1000 + k
        rec = simulate(scenario, seed=seed, duration=duration, cross_axis=float(cross[1:]))
        prior, true = _drawn(rec, pname, np.random.default_rng([seed, 7]))
        if kind == 'streaming':
            end = sensor_params(rec)
            t_end = float(temperature_c(rec)[-1])
            true = np.concatenate([end.offset_at([t_end])[0], end.sensitivity_at([t_end])[0]])
        for model in hits:
            if kind == 'streaming':
                pipe = StreamingPipeline(CFG, prior)
                pipe.learners['gravity'].model = model
                for start in range(0, rec.raw.shape[0], 400):
                    pipe.process(rec.raw[start:start + 400])
                cal = pipe.learners['gravity'].calibration()
            else:
                cal = _fit(rec.raw, prior, model=model)
            if cal is not None:
                hits[model].append(_hits(cal, true))
            elif kind == 'streaming':   # no still window yet: the posterior is the prior
                hits[model].append(np.abs(prior.theta - true) <= 2.0 * prior.std)
            else:
                hits[model].append(np.zeros(6, bool))
    out = {'cell': [scenario, cross, pname, kind], 'sensors': sensors,
           'auto': float(np.mean(hits['auto'])), 'forced': float(np.mean(hits[FORCED]))}
    print(f'  2b. the lowest cell ({scenario} {cross} {pname} {kind}) over {sensors} sensors: '
          f"model chosen {out['auto']:.3f}, held at {FORCED} {out['forced']:.3f}", flush=True)
    return out


def _perfect_one_map(rec, temp):
    """Return the sensor's true map at the recording's mean temperature (no slopes)."""
    p = sensor_params(rec)
    ref = float(np.mean(temp))
    return CalibrationMap(p.offset_at([ref])[0], p.sensitivity_at([ref])[0])


def _temperature_cells(seeds, duration, faces):
    """Return {prior: {...}}: one map against the temperature term, per seed and axis.

    ``faces``: the table sensor on its six faces in turn (``simulate(table_faces=True)``);
    then without the streaming learner (the batch is the target).
    """
    cells = {}
    for seed in seeds:
        rec = simulate('drift', seed=seed, duration=duration, table_faces=faces)
        temp = temperature_c(rec)
        floor = mae(oracle_g(rec), rec.truth_g)
        perfect = mae(_perfect_one_map(rec, temp).apply(rec.raw), rec.truth_g) / floor
        for pname, prior in priors_of(rec).items():
            one = _fit(rec.raw, prior)
            warm = _fit(rec.raw, prior, temperature=temp)
            r1 = mae((prior if one is None else one).apply(rec.raw), rec.truth_g) / floor
            r2 = mae(prior.apply(rec.raw) if warm is None else
                     apply_temperature(warm, rec.raw, temp), rec.truth_g) / floor
            c = cells.setdefault(pname, {'one': [], 'temperature': [], 'chosen': [],
                                         'perfect': [], 'stream': [],
                                         'stream_temperature': []})
            c['one'].append(r1)
            c['temperature'].append(r2)
            c['perfect'].append(perfect)
            if not faces:
                # the streaming learner, second half, without and with the temperature input
                half = len(rec) // 2
                floor2 = mae(oracle_g(rec)[half:], rec.truth_g[half:])
                for key, t_in in (('stream', None), ('stream_temperature', temp)):
                    g, _ = _stream(rec.raw, prior, t_in)
                    c[key].append(mae(g[half:], rec.truth_g[half:]) / floor2)
            c['chosen'].append('refused' if warm is None else warm.info['model']['chosen'])
            print(f'  seed {seed:2d} {pname:8s} ' + ' '.join(f'{v:5.2f}' for v in r1)
                  + ' | ' + ' '.join(f'{v:5.2f}' for v in r2) + ' | '
                  + ' '.join(f'{v:5.2f}' for v in perfect) + f'  ({c["chosen"][-1]})',
                  flush=True)
    out = {}
    for pname, c in cells.items():
        one, warm = np.asarray(c['one']), np.asarray(c['temperature'])
        perfect = np.asarray(c['perfect'])
        target = one >= 1.5
        # the cells where the temperature is what puts a one-map at 1.5x: the true map at
        # the mean temperature is 1.5x or more too; in the others the one-map's excess is
        # the map the still windows leave open (an axis seen along one direction or none)
        caused = target & (perfect >= 1.5)
        out[pname] = {
            'one_map': {'median': np.median(one, axis=0).tolist(),
                        'worst': one.max(axis=0).tolist()},
            'temperature': {'median': np.median(warm, axis=0).tolist(),
                            'worst': warm.max(axis=0).tolist()},
            'perfect_one_map': {'median': np.median(perfect, axis=0).tolist()},
            'chosen': dict(Counter(c['chosen'])),
            'target_cells': int(target.sum()),
            'target_met': int(np.sum(warm[target] <= 1.2)),
            'target_cells_temperature': warm[target].tolist(),
            'target_cells_axis': np.nonzero(target)[1].tolist(),
            'temperature_caused_cells': int(caused.sum()),
            'temperature_caused_met': int(np.sum(warm[caused] <= 1.2))}
        o = out[pname]
        if c['stream']:
            o['stream'] = {'median': np.median(c['stream'], axis=0).tolist()}
            o['stream_temperature'] = {'median': np.median(c['stream_temperature'],
                                                           axis=0).tolist()}
        one_med = ' '.join(f'{v:5.2f}' for v in o['one_map']['median'])
        warm_med = ' '.join(f'{v:5.2f}' for v in o['temperature']['median'])
        streaming = ''
        if c['stream']:
            s_med = ' '.join(f'{v:5.2f}' for v in o['stream']['median'])
            sw_med = ' '.join(f'{v:5.2f}' for v in o['stream_temperature']['median'])
            streaming = f'; streaming 2nd half {s_med} | with temperature {sw_med}'
        print(f'  {pname:8s} median one map {one_med}  with temperature {warm_med}'
              + streaming
              + f"; cells (seed x axis) where one map >= 1.5: {o['target_cells']}, at "
              f"<= 1.2 with temperature: {o['target_met']} (axes "
              f"{Counter('xyz'[a] for a in o['target_cells_axis'])}); of them with the "
              f"true map at the mean temperature >= 1.5 too (the temperature's doing): "
              f"{o['temperature_caused_cells']}, met {o['temperature_caused_met']}")
    return out


def _temperature_coverage(sensors, faces):
    """Return {prior: {...}}: coverage of the map and the slopes, temperature term on."""
    t0 = time.perf_counter()
    cov = {}
    for pname in ('factory', 'nominal'):
        hits, slope_hits = [], []
        for k in range(sensors):
            seed = 2000 + k
            rec = simulate('drift', seed=seed, duration=3600.0, table_faces=faces)
            temp = temperature_c(rec)
            prior, true = _drawn(rec, pname, np.random.default_rng([seed, 7]))
            cal = _fit(rec.raw, prior, temperature=temp)
            if cal is None:
                hits.append(np.zeros(6, bool))
                continue
            hits.append(_hits(cal, true))
            info = cal.info.get('temperature') or {}
            if info.get('used'):
                p = sensor_params(rec)
                ref = info['reference_degc']
                a = p.offset_tc_g_per_degc * p.sensitivity
                c_true = p.sensitivity_tc_per_degc * p.sensitivity / p.sensitivity_at([ref])[0]
                est = np.concatenate([info['offset_slope_counts_per_degc'],
                                      info['gain_slope_per_degc']])
                sd = np.concatenate([info['offset_slope_sd_counts_per_degc'],
                                     info['gain_slope_sd_per_degc']])
                slope_hits.append(np.abs(est - np.concatenate([a, c_true])) <= 2 * sd)
        cov[pname] = {'batch': float(np.mean(hits)), 'sensors': sensors,
                      'slopes': float(np.mean(slope_hits)) if slope_hits else None,
                      'with_temperature_term': len(slope_hits)}
        print(f'  coverage with temperature, drift 1 h{", on six faces" if faces else ""}, '
              f'{pname:8s}: map {cov[pname]["batch"]:.3f}, slopes '
              + ('-' if not slope_hits else f"{cov[pname]['slopes']:.3f}")
              + f' ({len(slope_hits)} of {sensors} chose the temperature term)', flush=True)
    print(f'    [{time.perf_counter() - t0:.0f} s]')
    return cov


def temperature(seeds, sensors, quick):
    """Section 3: the temperature term on the drift scenario; its coverage.

    Twice: the scenario as it is (the table sensor z up on every rest, worn upright: y
    horizontal all day, x seen along +x only) and with the table sensor laid on its six
    faces in turn (``table_faces``: the sphere populated at several temperatures, the
    precondition of van Hees et al. 2014 and GGIR). Per cell also the true map at the
    mean temperature (a perfect one-map): where it is under 1.5x, the one-map's excess is
    not the temperature's. bench/studies/temperature_cells.py takes the failing cells apart.
    """
    duration = 3600.0 if quick else 4 * 3600.0
    print(f'\n3. temperature: drift scenario ({duration / 3600:g} h), batch error / floor per '
          'axis x y z: one map | with the temperature term (the model chosen) | the true '
          'map at the mean temperature')
    out = {'duration_s': duration}
    out.update(_temperature_cells(seeds, duration, faces=False))
    print('  the same, the table sensor laid on its six faces in turn (table_faces)')
    out['faces'] = _temperature_cells(seeds, duration, faces=True)
    # coverage with the temperature term: the map at the reference temperature (the
    # recording's mean) and the slopes
    out['coverage'] = _temperature_coverage(sensors, faces=False)
    out['faces']['coverage'] = _temperature_coverage(sensors, faces=True)
    return out


def worst_recording(res, draws):
    """Section 4: what makes a mobgap injection end far above its floor."""
    folder = shared_data_dir() / 'mobgap_lower_back'
    if not folder.exists():
        res.skip('mobgap', f'{folder} is absent (section 4 needs it)')
        return None
    from accel_selfcal.realdata import load_mobgap
    recs = load_mobgap(folder)
    acc = np.vstack([r['acc_g'] for r in recs])
    rate = recs[0]['rate_hz']
    w = int(round(W / 20.0 * rate))
    vec = still_vectors(acc, w, S, CalibrationMap.identity())
    norm = float(np.median(np.linalg.norm(vec, axis=1)))
    consistent = acc / norm
    nominal = CalibrationMap.nominal(4.0)
    sheet = datasheet_prior(4.0)
    rng = np.random.default_rng(2024)   # the draws of bench_gravity.py section 4
    injections = [('fixed', np.array([0.08, -0.05, 0.12]), np.array([1.07, 0.94, 1.02]))]
    for k in range(draws):
        injections.append((f'draw {k + 1}', rng.standard_normal(3) * sheet.offset_std_g,
                           1.0 + rng.standard_normal(3) * sheet.gain_std))
    print(f'\n4. the worst real recording: mobgap ({acc.shape[0] / rate / 60:.1f} min), '
          'injected miscalibration, nominal prior, batch')
    rows = []
    for name, off, gain in injections:
        inj = CalibrationMap(nominal.offset + off * nominal.sensitivity,
                             nominal.sensitivity * gain, method='injected')
        counts = np.clip(np.round(inj.inverse(acc)), 0, 255).astype(np.uint8)
        floor = float(np.abs(inj.apply(counts) - consistent).mean())
        kept_true = int(still_vectors(counts, w, S, inj).shape[0])
        row = {'name': name, 'kept_by_true_map': kept_true}
        for model in ('auto', FORCED):
            cal = calibrate_gravity(counts, w, S, nominal, model=model)
            err = np.abs(cal.apply(counts) - consistent).mean(axis=0)
            key = 'auto' if model == 'auto' else 'forced'
            row[key] = {'ratio': float(err.mean() / floor),
                        'axes_mg': (1000 * err).tolist()}
            if model == 'auto':
                info = cal.info
                axis = info.get('profiled_axis')
                row.update(kept=info['still_windows'], bins=info['bins'],
                           band_refits=info['band_refits'], chosen=info['model']['chosen'],
                           profiled_axis=axis)
                if axis is not None:
                    a = 'xyz'.index(axis)
                    # the offset that makes the still windows 1 g in the consistent form
                    true_off = inj.offset[a]
                    row['horizontal_offset_error_sd'] = float(
                        (cal.offset[a] - true_off) / info['offset_sd_counts'][a])
        rows.append(row)
        print(f"  {name:8s} {row['auto']['ratio']:5.2f}x (forced {row['forced']['ratio']:5.2f}x)"
              f"  kept {row['kept']} (true map {kept_true})  bins {row['bins']}  band refits "
              f"{row['band_refits']}  {row['chosen']}  {row.get('profiled_axis')} offset "
              f"error {row.get('horizontal_offset_error_sd', float('nan')):+.2f} sd", flush=True)
    ratios = np.array([r['auto']['ratio'] for r in rows])
    worst = rows[int(np.argmax(ratios))]
    z = np.array([abs(r.get('horizontal_offset_error_sd', 0.0)) for r in rows])
    corr = float(np.corrcoef(ratios, z)[0, 1])
    out = {'rows': rows, 'ratio_median': float(np.median(ratios)),
           'ratio_worst': float(ratios.max()), 'worst': worst['name'],
           'horizontal_error_within_2sd': int(np.sum(z <= 2.0)),
           'ratio_vs_horizontal_error_corr': corr}
    print(f"  median {out['ratio_median']:.2f}x, worst {out['ratio_worst']:.2f}x "
          f"({worst['name']}); near-horizontal offset within 2 posterior sd in "
          f"{out['horizontal_error_within_2sd']} of {len(rows)}; correlation of the ratio "
          f"with that error (in sd): {corr:.2f}")
    return out


def cpu(rounds=9):
    """Section 5: the streaming ratio and the estimator's share of the offline pass.

    CPU time of this process (``time.process_time``), not wall-clock: the machine is
    shared, and another process's turn is not ours (wall-clock rounds spread 1.2-2.1x
    under a load of 13 on 2 cores). Best of ``rounds`` interleaved rounds each.
    """
    import bench_core
    import throughput
    import accel_selfcal.core.gravity.batch as batch_module
    raw, source = bench_core.day_of_counts()
    with_g, without = [], []
    for _ in range(rounds):
        with_g.append(bench_core.stream_span(raw, CFG, True, time.process_time))
        without.append(bench_core.stream_span(raw, CFG, False, time.process_time))
    ratio = min(with_g) / min(without)
    print(f'\n5. CPU time: streaming pipeline {min(with_g):.2f} us a sample, without the '
          f'gravity learner {min(without):.2f} us (best of {rounds} interleaved rounds, '
          f'{source}): {ratio:.2f}x (target <= 2); rounds {[round(v, 2) for v in with_g]} / '
          f'{[round(v, 2) for v in without]}')
    acc = throughput.wrist_like(24.0, 20.0, seed=0)
    prior = CalibrationMap.identity()

    def best(fn, n):
        fn()
        times = []
        for _ in range(n):
            t0 = time.process_time()
            fn()
            times.append(time.process_time() - t0)
        return min(times)
    vec = still_vectors(acc, W, S, prior)
    real = batch_module.still_vectors
    whole, est = [], []
    for _ in range(3):   # interleaved: each best of its own calls
        whole.append(best(lambda: calibrate_gravity(acc, W, S, prior).apply(acc), 3))
        batch_module.still_vectors = lambda *args, **kwargs: vec
        try:
            est.append(best(lambda: calibrate_gravity(acc, W, S, prior), 10))
        finally:
            batch_module.still_vectors = real
    share = min(est) / min(whole)
    print(f'   offline 24 h at 20 Hz ({acc.shape[0]} samples): calibrate_gravity + apply '
          f'{min(whole) * 1000:.0f} ms, the estimator (bins, model choice, fit) '
          f'{min(est) * 1000:.1f} ms: {100 * share:.1f} % (target <= 20 %)')
    return {'stream_us_per_sample': min(with_g), 'stream_without_gravity_us': min(without),
            'stream_ratio': ratio, 'rounds_with': with_g, 'rounds_without': without,
            'offline_s': min(whole), 'estimator_s': min(est), 'estimator_share': share,
            'still_windows': int(vec.shape[0]), 'clock': 'process_time'}


def main(argv=None):
    """Run the bench; print tables and write the result files."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=8, help='sensors per accuracy cell')
    parser.add_argument('--sensors', type=int, default=40,
                        help='sensors drawn from the prior per coverage cell')
    parser.add_argument('--draws', type=int, default=20, help='mobgap injections')
    parser.add_argument('--sections', default='1234',
                        help='which sections to run (5, the CPU times, writes its own result '
                             'file, bench_models_cpu)')
    parser.add_argument('--quick', action='store_true', help='shorter simulations')
    parser.add_argument('--no-results', action='store_true', help='write no result files')
    args = parser.parse_args(argv)
    seeds = list(range(1, args.seeds + 1))
    if args.sections == '5':
        with Results('bench_models_cpu', enabled=not args.no_results) as res:
            res.figures['cpu'] = cpu()
        return
    with Results('bench_models', enabled=not args.no_results) as res:
        res.figures['settings'] = {'seeds': args.seeds, 'sensors': args.sensors,
                                   'draws': args.draws, 'quick': args.quick,
                                   'sections': args.sections}
        carried = _carried(res, args.sections)
        runs = {'1': lambda: variants(seeds, args.quick),
                '2': lambda: coverage(args.sensors, args.quick),
                '3': lambda: temperature(seeds, args.sensors, args.quick),
                '4': lambda: worst_recording(res, args.draws)}
        for number, key in SECTION_KEYS.items():
            if number in args.sections:
                res.figures[key] = runs[number]()
            elif key in carried:
                res.figures[key], text = carried[key]
                print(text)


#: The result file's key of each section.
SECTION_KEYS = {'1': 'variants', '2': 'coverage', '3': 'temperature', '4': 'worst_recording'}


def _carried(res, sections):
    """Return {key: (figures, text)} of the sections not run, from the result file in place.

    A run of some sections (``--sections 3``) keeps the others' figures and text from the
    last run that made them (each block says which run: its commit and date), so the
    result file always holds all four. Nothing when the file is absent or results are off.
    """
    path = res.directory / 'bench_models.json'
    if not res.enabled or not path.exists():
        return {}
    record = json.loads(path.read_text())
    # (the blocks are printed in section order by the caller)
    figures = record.get('figures', {})
    settings = figures.get('settings', {})
    runs = settings.get('carried', {})
    meta = record.get('meta', {})
    text = (res.directory / 'bench_models.txt').read_text().splitlines()
    blocks, number = {}, None
    for line in text[1:]:
        head = line.split('.', 1)[0]
        if head in SECTION_KEYS and line[len(head):len(head) + 2] == '. ':
            number = head
        elif line.startswith('{') or line.startswith('  (carried from'):
            continue
        if number is not None:
            blocks.setdefault(number, []).append(line)
    out, where = {}, {}
    for number, key in SECTION_KEYS.items():
        if number in sections or key not in figures:
            continue
        where[key] = runs.get(key) or {'commit': meta.get('commit'),
                                       'date_utc': meta.get('date_utc'),
                                       'command': meta.get('command')}
        lines = blocks.get(number, [f'{number}. {key}'])
        while lines and not lines[-1].strip():
            lines = lines[:-1]
        out[key] = (figures[key], '\n'.join(['', *lines]) + (
            f"\n  (carried from the run of {where[key]['date_utc']}, commit "
            f"{where[key]['commit']}: {where[key]['command']})"))
    res.figures.setdefault('settings', {})['carried'] = where
    return out


if __name__ == '__main__':
    main()
