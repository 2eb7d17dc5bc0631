"""Benchmark of the core: batch throughput, streaming cost, memory, and the paper's figures.

Run: ``.venv/bin/python bench/bench_core.py`` (about a minute on 2 shared cores).
Prints readable figures and ends with one JSON line; both go to docs/results/bench_core.txt
and .json (``bench/_results.py``; ``--no-results`` writes none):

- ``batch_samples_per_s``: detector + self-calibration (median) + apply on 24 h at 20 Hz of
  uint8 counts (1.728 M samples), best of 3 (target >= 20 M/s);
- ``stream_us_per_sample``: :class:`StreamingPipeline.process` of one sample at a time,
  all learners on (target <= 20 us); ``detector_us_per_sample`` the detector alone;
  ``stream_us_per_sample_without_gravity`` the same span with the gravity learner left
  out (side by side: what the gravity learner adds);
- ``gravity_windows``: the gravity learner's cost per closed window over the first 6 h
  (mean, median, worst: a full refit, in us), amortised per sample, and its refit counts;
- ``block_samples_per_s``: the detector's ``update_many`` on 1000-sample blocks (target
  >= 1 M/s); ``pipeline_block_samples_per_s`` the whole pipeline on the same blocks, with
  all learners and with the paper's learner only;
- ``rss_growth_bytes``: resident memory growth of a pipeline between 10 k and 1.728 M
  streamed samples (target < 1 MB);
- ``paper``: the paper's figures on the simulated showcase (see docs/algorithm.md);
- ``real_mobgap``: errors on the real mobgap recordings made into miscalibrated counts
  (skipped, and said so, where the recordings are absent: ``ACCEL_SELFCAL_SHARED_DATA``).
"""
from dataclasses import replace
import pathlib
import sys
import time

import numpy as np

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import ActivityDetector
from accel_selfcal.core.metrics import mean_abs_error
from accel_selfcal.core.pipeline import apply_map, PipelineConfig, StreamingPipeline
from accel_selfcal.core.rotational import calibrate_rotational
from accel_selfcal.core.selfcal import calibrate_gietzelt

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _proc import rss_bytes  # noqa: E402
from _results import bench_main  # noqa: E402

N_DAY = 24 * 3600 * 20


def log(*args):
    """Print a readable line (stdout: the result file keeps it)."""
    print(*args, flush=True)


def day_of_counts():
    """Return 24 h of uint8 counts at 20 Hz (the simulator, else an inline stand-in)."""
    try:
        from accel_selfcal.sim.scenarios import simulate
        return simulate('freeliving', seed=0, duration=N_DAY / 20.0).raw, 'sim freeliving'
    except ImportError:
        rng = np.random.default_rng(0)
        t = np.arange(N_DAY) / 20.0
        moving = ((t // 300) % 4 == 0)[:, None]
        sig = 128 + np.array([23.0, 0.0, -2.0]) + moving * 6 * np.sin(
            2 * np.pi * 1.8 * t[:, None] + [0.0, 1.0, 2.0])
        raw = np.clip(np.rint(sig + rng.normal(0, 0.8, sig.shape)), 0, 255)
        return raw.astype(np.uint8), 'inline'


def bench_batch(raw, cfg):
    best = float('inf')
    for _ in range(3):
        t0 = time.perf_counter()
        cal = calibrate_gietzelt(raw, cfg.window_size, cfg.threshold, statistic='median')
        out = apply_map(cal, raw)
        best = min(best, time.perf_counter() - t0)
        assert np.all(np.isfinite(out))
    return raw.shape[0] / best


def stream_span(raw, cfg, gravity=True, clock=time.perf_counter):
    """Return the cost (us of ``clock``) a sample of the streaming pipeline over ``raw``.

    20000 samples in one block first (past warm-up, every learner running), then the next
    20000 one at a time, timed. ``gravity=False``: the paper's method alone, the gravity
    learner left out.
    """
    if gravity:
        pipe = StreamingPipeline(cfg, CalibrationMap.nominal())
    else:
        pipe = StreamingPipeline(replace(cfg, method='gietzelt2008'), CalibrationMap.nominal())
        pipe._learners.pop('gravity', None)
    pipe.process(raw[:20000])
    rows = raw[20000:40000]
    t0 = clock()
    for row in rows:
        pipe.process(row)
    return (clock() - t0) / len(rows) * 1e6


def bench_stream(raw, cfg):
    """Return the pipeline's and the activity detector's cost a sample (us), one at a time."""
    per_sample = stream_span(raw, cfg)
    rows = raw[20000:40000]
    det = ActivityDetector(cfg.window_size, cfg.threshold)
    rowsf = rows.astype(float)
    t0 = time.perf_counter()
    for row in rowsf:
        det.update(row)
    det_sample = (time.perf_counter() - t0) / len(rows) * 1e6
    return per_sample, det_sample


def bench_stream_without_gravity(raw, cfg):
    """Return :func:`bench_stream`'s pipeline figure with the gravity learner left out."""
    return stream_span(raw, cfg, gravity=False)


def bench_gravity_windows(raw, cfg, n=6 * 3600 * 20):
    """Return the gravity learner's cost per closed window over the first 6 h.

    The pipeline is fed in blocks; mean, median and worst (a full refit) in us, the
    amortised cost per sample, and its refit counts.
    """
    pipe = StreamingPipeline(cfg, CalibrationMap.nominal())
    learner = pipe.learners['gravity']
    take, times = learner.on_window, []

    def timed(window):
        t0 = time.perf_counter()
        take(window)
        times.append(time.perf_counter() - t0)
    learner.on_window = timed
    data = raw[:n]
    for i in range(0, data.shape[0], 1000):
        pipe.process(data[i:i + 1000])
    t = np.asarray(times) * 1e6
    return {'windows': int(t.size), 'mean_us': float(t.mean()), 'median_us': float(np.median(t)),
            'max_us': float(t.max()), 'us_per_sample': float(t.sum() / data.shape[0]),
            'refits': int(learner.counts.get('refits', 0)),
            'quick_refits': int(learner.counts.get('quick_refits', 0))}


def bench_block(raw, cfg, n=400000, block=1000):
    data = raw[:n]
    det = ActivityDetector(cfg.window_size, cfg.threshold)
    t0 = time.perf_counter()
    for i in range(0, n, block):
        det.update_many(data[i:i + block])
    det_rate = n / (time.perf_counter() - t0)
    rates = {}
    for label, gravity in (('all_learners', True), ('gietzelt2008_only', False)):
        pipe = StreamingPipeline(cfg, CalibrationMap.nominal())
        if not gravity:
            pipe._learners.pop('gravity', None)
        t0 = time.perf_counter()
        for i in range(0, n, block):
            pipe.process(data[i:i + block])
        rates[label] = n / (time.perf_counter() - t0)
    return det_rate, rates


def bench_rss(raw, cfg, block=1000):
    pipe = StreamingPipeline(cfg, CalibrationMap.nominal())
    pipe.process(raw[:10000])
    start = rss_bytes()
    for i in range(10000, raw.shape[0], block):
        pipe.process(raw[i:i + block])
    return rss_bytes() - start, pipe


def paper_figures(cfg, seed=0):
    """Return the paper's figures on the simulated showcase (norm and sum modes)."""
    try:
        from accel_selfcal.sim.scenarios import oracle_g, simulate
    except ImportError:
        return None
    show = simulate('showcase', seed=seed)
    rot = simulate('rotational', seed=seed)
    selfcal = calibrate_gietzelt(show.raw, cfg.window_size, cfg.threshold, statistic='median')
    selfcal_all = calibrate_gietzelt(show.raw, cfg.window_size, cfg.threshold,
                                     statistic='median', prescale='all')
    reference = calibrate_rotational(rot.raw, rot.labels)
    pipe = StreamingPipeline(cfg, CalibrationMap.nominal())
    g_stream, _ = pipe.process(show.raw)
    g_self = selfcal.apply(show.raw)
    g_all = selfcal_all.apply(show.raw)
    g_ref = reference.apply(show.raw)
    g_rot = reference.apply(rot.raw)
    still = np.isin(rot.labels, ['x_up', 'x_down', 'y_up', 'y_down', 'z_up', 'z_down'])
    lie = np.array([str(v).startswith('lie') for v in show.labels])
    out = {}
    for mode in ('norm', 'sum'):
        out[mode] = {
            'selfcal_vs_truth_g': mean_abs_error(g_self, show.truth_g, mode),
            'selfcal_vs_rotational_g': mean_abs_error(g_self, g_ref, mode),
            'rotational_vs_truth_g': mean_abs_error(g_ref, show.truth_g, mode),
            'rotational_on_its_poses_vs_truth_g': mean_abs_error(g_rot, rot.truth_g, mode,
                                                                 mask=still),
            'lying_selfcal_vs_truth_g': mean_abs_error(g_self, show.truth_g, mode, mask=lie),
            'selfcal_prescale_all_vs_truth_g': mean_abs_error(g_all, show.truth_g, mode),
            'selfcal_prescale_all_vs_rotational_g': mean_abs_error(g_all, g_ref, mode),
            'lying_selfcal_prescale_all_vs_truth_g': mean_abs_error(g_all, show.truth_g, mode,
                                                                    mask=lie),
            # the in-process pipeline (default method: gravity) as it streamed
            'streaming_pipeline_gravity_vs_truth_g': mean_abs_error(g_stream, show.truth_g,
                                                                    mode),
            # the paper's method, its streaming learner's final map vs the batch map (same
            # statistic): the gap is the detector's running m (test_pipeline.py)
            'gietzelt2008_streaming_vs_batch_g': mean_abs_error(
                pipe.learners['gietzelt2008'].calibration().apply(show.raw), g_self, mode),
            'nominal_vs_truth_g': mean_abs_error(CalibrationMap.nominal().apply(show.raw),
                                                 show.truth_g, mode),
            'oracle_vs_truth_g': mean_abs_error(oracle_g(show), show.truth_g, mode),
        }
    out['paper_g'] = {'selfcal_vs_rotational_g': 0.093, 'rotational_vs_truth_g': 0.052,
                      'lying_selfcal_vs_truth_g': 0.009}
    out['statistic'] = 'median'
    out['samples'] = len(show)
    out['seed'] = seed
    return out


MISCAL_OFFSET_G = np.array([0.08, -0.05, 0.12])
MISCAL_GAIN = np.array([1.07, 0.94, 1.02])


def real_figures(cfg):
    """Return errors on the real mobgap recordings made into miscalibrated 8-bit counts.

    Each recording (100 Hz, g) is resampled to 20 Hz (5-sample means) and turned into counts
    ``128 + 23.25 * gain * (g + offset)`` (offsets +0.08/-0.05/+0.12 g, gains
    1.07/0.94/1.02); the error of each calibration is against the recording's own g.
    """
    from accel_selfcal.realdata import load_mobgap, shared_data_dir
    folder = shared_data_dir() / 'mobgap_lower_back'
    if not folder.is_dir():
        return None
    sens = 23.25 * MISCAL_GAIN
    true_cal = CalibrationMap(128.0 - sens * MISCAL_OFFSET_G, sens)
    errs = {'nominal': [], 'selfcal_active': [], 'selfcal_all': [], 'true_map_floor': []}
    for rec in load_mobgap(folder):
        n = rec['acc_g'].shape[0] // 5
        g = rec['acc_g'][:n * 5].reshape(n, 5, 3).mean(axis=1)
        raw = np.clip(np.rint(true_cal.inverse(g)), 0, 255).astype(np.uint8)
        errs['nominal'].append(mean_abs_error(CalibrationMap.nominal().apply(raw), g))
        errs['true_map_floor'].append(mean_abs_error(true_cal.apply(raw), g))
        for key, pre in (('selfcal_active', 'active'), ('selfcal_all', 'all')):
            try:
                cal = calibrate_gietzelt(raw, cfg.window_size, cfg.threshold, 'median',
                                         prescale=pre)
                errs[key].append(mean_abs_error(cal.apply(raw), g))
            except Exception:  # noqa: BLE001 - a refusal is a finding, recorded as None
                errs[key].append(None)
    return {k: float(np.mean([v for v in vals if v is not None])) if any(
        v is not None for v in vals) else None for k, vals in errs.items()}


def main(argv=None):
    """Run every benchmark; print the figures and the JSON line, write the result file."""
    return bench_main('bench_core', __doc__, run, argv)


def run(res):
    """Measure and fill ``res.figures``."""
    cfg = PipelineConfig()
    raw, source = day_of_counts()
    log(f'data: {raw.shape[0]} samples of {raw.dtype} ({source}); '
        f'window_size={cfg.window_size} threshold={cfg.threshold}')
    batch = bench_batch(raw, cfg)
    log(f'batch detector+calibration+apply: {batch / 1e6:.1f} M samples/s (target >= 20)')
    per_sample, det_sample = bench_stream(raw, cfg)
    log(f'streaming, one sample: pipeline {per_sample:.1f} us, detector {det_sample:.2f} us '
        f'(target <= 20 us)')
    paper_only = bench_stream_without_gravity(raw, cfg)
    log(f'streaming, one sample, the same span without the gravity learner: '
        f'{paper_only:.1f} us (gravity adds {per_sample - paper_only:.1f} us)')
    gw = bench_gravity_windows(raw, cfg)
    log(f"gravity learner per closed window over 6 h: mean {gw['mean_us']:.0f} us, median "
        f"{gw['median_us']:.0f} us, worst {gw['max_us'] / 1000:.1f} ms (a full refit); "
        f"{gw['us_per_sample']:.2f} us per sample amortised; {gw['refits']} full and "
        f"{gw['quick_refits']} quick refits in {gw['windows']} windows")
    det_rate, rates = bench_block(raw, cfg)
    log(f'blocks of 1000: detector {det_rate / 1e6:.2f} M samples/s (target >= 1); pipeline '
        + ', '.join(f'{k} {v / 1e6:.3f} M/s' for k, v in rates.items()))
    growth, pipe = bench_rss(raw, cfg)
    log(f'RSS growth 10 k -> {raw.shape[0]} streamed samples: {growth} bytes (target < 1 MB); '
        f'joint cells held: {pipe.learners["gietzelt2008"].stats()["joint_cells"]}')
    paper = paper_figures(cfg)
    if paper is not None:
        log("paper figures on the simulated showcase, one seed (0), the paper's method with the "
            'median statistic (bench/paper_table.py: median and range over seeds), mean '
            'error per triaxial value:')
        for key, value in paper['norm'].items():
            log(f'  {key:<36} norm {value:.3f} g   sum {paper["sum"][key]:.3f} g'
                + (f'   paper {paper["paper_g"][key]} g' if key in paper['paper_g'] else ''))
    else:
        res.skip('paper', 'the simulator (accel_selfcal.sim) is not importable')
    real = real_figures(cfg)
    if real is not None:
        log('real mobgap lower-back walks, miscalibrated 8-bit counts, mean error vs the '
            'recording (norm): ' + ', '.join(f'{k} {v:.3f} g' for k, v in real.items()
                                             if v is not None))
    else:
        from accel_selfcal.realdata import shared_data_dir
        res.skip('real_mobgap', f'no mobgap_lower_back in {shared_data_dir()} '
                 '(set ACCEL_SELFCAL_SHARED_DATA)')
    res.figures.update({'batch_samples_per_s': batch, 'batch_source': source,
                        'stream_us_per_sample': per_sample,
                        'stream_us_per_sample_without_gravity': paper_only,
                        'gravity_windows': gw,
                        'detector_us_per_sample': det_sample, 'block_samples_per_s': det_rate,
                        'pipeline_block_samples_per_s': rates, 'rss_growth_bytes': growth,
                        'paper': paper, 'real_mobgap': real})


if __name__ == '__main__':
    main()
