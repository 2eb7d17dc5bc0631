"""Offline calibration throughput beside skdh, actipy and wristpy; the 7-day memory bound.

Run from the repository root (the anchors' venv is made on first use, see anchors.py)::

    .venv/bin/python bench/throughput.py [--quick] [--rounds 3] [--no-7day] [--no-results]

1. The same input for every tool: 24 h at 20 Hz of a wrist-like recording (still poses
   all over the sphere, arm movement between them, a miscalibrated sensor; float64 in g,
   1.73 M samples). Ours: ``calibrate_gravity`` (identity prior) + ``apply`` into a new
   array, in this process; each anchor in its own venv (anchors.py's worker). Every tool:
   imports and input containers outside the clock, one warm-up call, best of 3 calls;
   ``--rounds`` repeats the whole side-by-side comparison (the machine is shared), the
   figures are each tool's best over all calls and the ratios per round are printed
   (with the load average before each round and each tool's spread, slowest over fastest
   of its timed calls); ours runs on one thread (the package's default) and, beside it,
   on numba's threads (``ACCEL_SELFCAL_THREADS=0``, ``threaded_samples_per_s``);
   beside the wall-clock figures, the same calls' CPU time (``time.process_time``, single
   threads: OPENBLAS_NUM_THREADS=1), which other processes on the machine inflate less.
2. 7 days at 100 Hz (60.5 M samples, 1.45 GB float64) written to a temporary ``.npy``;
   in a fresh subprocess each: the calibration plus a chunked apply streamed to an output
   file, from the array loaded in memory and from the memory-mapped file; peak RSS
   (``ru_maxrss``) over the input's size. On its first 24 h: the chunked, compiled result
   against the whole array at once through the numpy reference (one chunk), in g.

Closing JSON (figures): ``samples_per_s``, ``skdh_samples_per_s``,
``actipy_samples_per_s``, ``wristpy_samples_per_s``, ``speedup_vs_skdh``,
``peak_rss_ratio`` (7-day run, array in memory), ``peak_rss_ratio_memmap``,
``equal_to_whole_array`` (max difference in g <= 1e-9), ``cpu_samples_per_s``,
``cpu_skdh_samples_per_s``, ``speedup_vs_skdh_cpu``, ...
``run(res)`` fills a ``Results`` (bench/_results.py) for a caller such as bench_gravity.py.
"""
import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

# Every tool single-threaded in BLAS (the anchors' worker inherits it): 2 shared cores.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from accel_selfcal.core import kernels, windows  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.gravity import calibrate_gravity  # noqa: E402
from accel_selfcal.core.pipeline import PipelineConfig  # noqa: E402
from accel_selfcal.core.windows import apply_chunks, still_vectors  # noqa: E402

CFG = PipelineConfig()
W20, S = CFG.window_size, CFG.threshold  # 2 s windows at 20 Hz
TOOLS = ('skdh', 'actipy', 'wristpy')
REPEATS = 3
#: The simulated sensor's miscalibration (g): what every tool should find.
TRUE_OFFSET_G = np.array([0.03, -0.02, 0.04])
TRUE_GAIN = np.array([1.03, 0.98, 1.01])
WHOLE_ARRAY_TOL_G = 1e-9


# -- input ----------------------------------------------------------------------------------
def _segments(n, rate, rng):
    """Yield (start, stop, kind, pose_from, pose_to) covering n samples."""
    pos = 0
    pose = _unit(rng)
    while pos < n:
        hold = int(rate * float(np.clip(rng.lognormal(np.log(60.0), 1.0), 4.0, 1200.0)))
        yield pos, min(n, pos + hold), 'still', pose, pose
        pos += hold
        if pos >= n:
            break
        nxt = _unit(rng)
        move = int(rate * float(rng.uniform(2.0, 30.0)))
        yield pos, min(n, pos + move), 'move', pose, nxt
        pos += move
        pose = nxt


def _unit(rng):
    u = rng.normal(size=3)
    return u / np.linalg.norm(u)


def wrist_like(hours, rate, seed=0, out=None):
    """Return (or write into ``out``) a wrist-like recording in g, float64 (N, 3).

    Still poses drawn uniformly on the sphere (4 s to 20 min, median 1 min) with arm
    movement between them (2 to 30 s: the pose turning into the next plus a 1-3 Hz swing
    of up to 0.4 g and 0.05 g noise); 4 mg sensor noise; the sensor's miscalibration
    ``TRUE_GAIN``, ``TRUE_OFFSET_G``. Rendered segment by segment (into a memmap too).
    """
    n = int(round(hours * 3600.0 * rate))
    rng = np.random.default_rng(seed)
    if out is None:
        out = np.empty((n, 3))
    for a, b, kind, p0, p1 in _segments(n, rate, rng):
        m = b - a
        if kind == 'still':
            g = p0 + rng.normal(0.0, 0.004, (m, 3))
        else:
            f = np.linspace(0.0, 1.0, m)[:, None]
            pose = (1 - f) * p0 + f * p1
            pose /= np.maximum(np.linalg.norm(pose, axis=1), 1e-6)[:, None]
            t = np.arange(m) / rate
            swing = rng.uniform(0.1, 0.4) * np.sin(2 * np.pi * rng.uniform(1, 3) * t)
            g = pose + swing[:, None] * _unit(rng) + rng.normal(0.0, 0.05, (m, 3))
        out[a:b] = g * TRUE_GAIN + TRUE_OFFSET_G
    return out


# -- ours -----------------------------------------------------------------------------------
def ours_once(acc, w=W20):
    """Calibrate ``acc`` (g) on the sphere from the identity prior and apply it."""
    cal = calibrate_gravity(acc, w, S, CalibrationMap.identity())
    return cal, cal.apply(acc)


def best_of(fn, repeats=REPEATS, cpu=None):
    """Return (first call s, best of ``repeats`` further calls s, all calls).

    ``cpu`` (a list) receives the best CPU time of the calls (``time.process_time``).
    """
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    runs, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        runs.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    if cpu is not None:
        cpu.append(min(cpus))
    return first, min(runs), runs


def breakdown(acc):
    """Return best-of seconds of the stages of ours and of the numpy reference."""
    prior = CalibrationMap.identity()
    cal, _ = ours_once(acc)
    out = {'still_vectors': best_of(lambda: still_vectors(acc, W20, S, prior))[1],
           'calibrate_gravity': best_of(lambda: calibrate_gravity(acc, W20, S, prior))[1],
           'apply_new_array': best_of(lambda: cal.apply(acc))[1]}
    # the estimator alone: calibrate_gravity with its still-window pass answered at once
    # where calibrate_gravity looks still_vectors up
    import accel_selfcal.core.gravity.batch as gravity_module
    vec = still_vectors(acc, W20, S, prior)
    real = gravity_module.still_vectors
    gravity_module.still_vectors = lambda *args, **kwargs: vec
    try:
        out['estimator'] = best_of(lambda: calibrate_gravity(acc, W20, S, prior))[1]
    finally:
        gravity_module.still_vectors = real
    buf = np.empty_like(acc)
    out['apply_into_out'] = best_of(lambda: cal.apply(acc, out=buf))[1]
    out['numpy_sum_floor'] = best_of(lambda: acc.sum(axis=0))[1]
    saved = os.environ.get('ACCEL_SELFCAL_KERNEL')
    os.environ['ACCEL_SELFCAL_KERNEL'] = 'numpy'
    try:
        out['numpy_reference_total'] = best_of(lambda: ours_once(acc))[1]
    finally:
        if saved is None:
            del os.environ['ACCEL_SELFCAL_KERNEL']
        else:
            os.environ['ACCEL_SELFCAL_KERNEL'] = saved
    return out


class _Threads:
    """``ACCEL_SELFCAL_THREADS`` set for the block (``None``: the package's default, 1)."""

    def __init__(self, value):
        self.value, self.saved = value, os.environ.get('ACCEL_SELFCAL_THREADS')

    def __enter__(self):
        if self.value is None:
            os.environ.pop('ACCEL_SELFCAL_THREADS', None)
        else:
            os.environ['ACCEL_SELFCAL_THREADS'] = str(self.value)

    def __exit__(self, *exc):
        if self.saved is None:
            os.environ.pop('ACCEL_SELFCAL_THREADS', None)
        else:
            os.environ['ACCEL_SELFCAL_THREADS'] = self.saved


def _spread(runs):
    """Return (slowest - fastest) / fastest of the timed calls."""
    return (max(runs) - min(runs)) / min(runs) if runs else None


def comparison(res, hours, rounds):
    """Side-by-side throughput on one input; fills ``res.figures``.

    ``samples_per_s`` counts rows (one sample = 3 axes) per second of wall-clock time.
    """
    from anchors import run_anchors  # noqa: E402 - bench-local helper
    acc = wrist_like(hours, 20.0, seed=1)
    n = acc.shape[0]
    with _Threads(None):
        default_status = kernels.status()
    with _Threads(0):
        n_threads = kernels.threads()
    print(f'input: {hours} h at 20 Hz wrist-like, float64 g, {n} samples (rows of 3 axes); '
          f'W={W20} s={S}; kernels: {default_status}; "ours {n_threads}t": the same with '
          f'ACCEL_SELFCAL_THREADS=0 ({n_threads} numba threads)')
    best = {}
    first = {}
    statuses = {}
    ratios = []
    cal = None
    best_cpu = {}
    spreads = {}
    loads = []
    no_anchors = False
    threaded = f'ours {n_threads}t'
    for r in range(rounds):
        loads.append(os.getloadavg()[0])
        cpu = []
        with _Threads(None):
            f, b, runs = best_of(lambda: ours_once(acc), cpu=cpu)
        first.setdefault('ours', f)
        best['ours'] = min(best.get('ours', np.inf), b)
        best_cpu['ours'] = min(best_cpu.get('ours', np.inf), cpu[0])
        spreads.setdefault('ours', []).append(_spread(runs))
        row = {'ours': b}
        if n_threads > 1:
            with _Threads(0):
                f, b, runs = best_of(lambda: ours_once(acc))
            best[threaded] = min(best.get(threaded, np.inf), b)
            spreads.setdefault(threaded, []).append(_spread(runs))
            row[threaded] = b
        anchors = {}
        if not no_anchors:
            try:
                anchors = run_anchors(acc, 20.0, tools=TOOLS, repeats=REPEATS)
            except (OSError, subprocess.SubprocessError) as exc:
                res.skip('anchor tools', f'their venv could not be made or run: {exc}')
                no_anchors = True
        for tool, a in anchors.items():
            statuses[tool] = a.get('status')
            if a.get('status') != 'ok' or 'best_seconds' not in a:
                # a refusal stops early: its time is not a calibration's
                statuses[tool] = f"{a.get('status')}: {a.get('reason', '')}"[:200]
                continue
            first.setdefault(tool, a['warmup_seconds'])
            best[tool] = min(best.get(tool, np.inf), a['best_seconds'])
            if a.get('best_cpu_seconds'):
                best_cpu[tool] = min(best_cpu.get(tool, np.inf), a['best_cpu_seconds'])
            row[tool] = a['best_seconds']
            spreads.setdefault(tool, []).append(_spread(a.get('runs_seconds') or []))
        if 'skdh' in row:
            ratios.append(row['skdh'] / row['ours'])
        print(f'round {r + 1} (load {loads[-1]:.2f}): best of {REPEATS} (s): ' + ', '.join(
            f'{k} {v:.4f}' for k, v in row.items())
            + (f'; ours / skdh {ratios[-1]:.2f}x' if 'skdh' in row else ''), flush=True)
    cal, _ = ours_once(acc)
    err_g = float(np.abs(cal.offset - TRUE_OFFSET_G).max())
    gain_err = float(np.abs(cal.sensitivity - TRUE_GAIN).max())
    print(f'ours: offset error {1000 * err_g:.2f} mg, gain error {gain_err:.4f} '
          f'(axes {cal.info.get("axes")})')
    print(f'{"tool":8s} {"status":9s} {"M samples/s":>12s} {"best s":>8s} {"warm-up s":>10s} '
          f'{"CPU M/s":>8s} {"best CPU s":>10s} {"spread":>7s}')
    for tool in ('ours',) + TOOLS + ((threaded,) if threaded in best else ()):
        rate = n / best[tool] if tool in best else None
        crate = n / best_cpu[tool] if tool in best_cpu else None
        key = 'samples_per_s' if tool == 'ours' else f'{tool}_samples_per_s'
        if tool == threaded:
            key = 'threaded_samples_per_s'
        res.figures[key] = rate
        if tool != threaded:
            res.figures['cpu_' + key] = crate
        default = 'ok' if tool.startswith('ours') else 'not run'
        spread = max((v for v in spreads.get(tool, []) if v is not None), default=np.nan)
        print(f'{tool:8s} {str(statuses.get(tool, default)).split(":")[0]:9s} '
              f'{(rate or 0) / 1e6:12.2f} {best.get(tool, np.nan):8.4f} '
              f'{first.get(tool, np.nan):10.4f} {(crate or 0) / 1e6:8.2f} '
              f'{best_cpu.get(tool, np.nan):10.4f} {100 * spread:6.1f}%')
    for tool in TOOLS:
        res.figures[f'{tool}_status'] = statuses.get(tool, 'not run')
        if statuses.get(tool) not in ('ok', None):
            print(f'  {tool}: {statuses.get(tool)}')
    cold = _subprocess('--child-cold', str(hours))
    print(f'ours in a fresh process: first call {cold["first_s"]:.3f} s (numba imported, '
          f'compiled code loaded from its cache), second {cold["second_s"]:.3f} s')
    res.figures['ours_fresh_process_first_call_s'] = cold['first_s']
    with _Threads(None):
        stages = breakdown(acc)
    print('ours by stage, best of 3 (M samples/s): ' + ', '.join(
        f'{k} {n / v / 1e6:.1f}' for k, v in stages.items()))
    est = stages['estimator']
    print(f'  the estimator (calibrate_gravity on the still vectors: bins and fit): '
          f'{1000 * est:.1f} ms, {100 * est / best["ours"]:.0f} % of ours; '
          f'{n / stages["still_vectors"] / 1e6:.1f} M samples/s for the pass and selection')
    res.figures.update({
        'input_samples': n, 'input_hours': hours, 'rate_hz': 20.0, 'dtype': 'float64',
        'repeats': REPEATS, 'rounds': rounds, 'kernels': kernels.status(),
        'ours_first_call_s': first['ours'], 'threads': 1, 'threaded_threads': n_threads,
        'speedup_vs_skdh_threaded': (best['skdh'] / best[threaded])
        if 'skdh' in best and threaded in best else None,
        'timing_spread': {k: max((x for x in v if x is not None), default=None)
                          for k, v in spreads.items()},
        'load_average_per_round': loads, 'estimator_seconds': est,
        'skdh_warmup_s': first.get('skdh'),
        'speedup_vs_skdh': (best['skdh'] / best['ours']) if 'skdh' in best else None,
        'speedup_vs_skdh_cpu': (best_cpu['skdh'] / best_cpu['ours'])
        if 'skdh' in best_cpu else None,
        'speedup_vs_skdh_per_round': ratios,
        'speedup_vs_skdh_median_round': float(np.median(ratios)) if ratios else None,
        'stage_samples_per_s': {k: n / v for k, v in stages.items()},
        'ours_offset_error_g': err_g, 'ours_gain_error': gain_err})
    if 'skdh' in best:
        print(f"speedup vs skdh (best vs best): {res.figures['speedup_vs_skdh']:.2f}x; "
              f"per round {[round(v, 2) for v in ratios]} "
              f"(median {res.figures['speedup_vs_skdh_median_round']:.2f}x); "
              f"CPU time best vs best {res.figures['speedup_vs_skdh_cpu'] or 0:.2f}x")


# -- 7 days ---------------------------------------------------------------------------------
def _subprocess(*args, timeout=3600):
    cmd = [sys.executable, __file__, *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, OPENBLAS_NUM_THREADS='1'))
    if proc.returncode != 0:
        raise RuntimeError(f'{" ".join(args)}: {proc.stderr.strip()[-400:]}')
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _child_cold(hours):
    """The first call in a fresh process: numba's import and its on-disk cache included."""
    acc = wrist_like(hours, 20.0, seed=1)
    t0 = time.perf_counter()
    ours_once(acc)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    ours_once(acc)
    print(json.dumps({'first_s': first, 'second_s': time.perf_counter() - t0}))


def _child_generate(path, days, rate):
    n = int(round(days * 24 * 3600 * rate))
    mm = np.lib.format.open_memmap(path, mode='w+', dtype=np.float64, shape=(n, 3))
    wrist_like(days * 24, rate, seed=7, out=mm)
    mm.flush()
    print(json.dumps({'samples': n}))


def _child_measure(path, mode, rate):
    """Calibrate and apply (streamed to a file) the recording at ``path``; peak RSS."""
    kernels.scan_kernel()  # numba and the compiled code loaded: the baseline
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    t0 = time.perf_counter()
    if mode == 'memmap':
        raw = np.load(path, mmap_mode='r')
    else:
        raw = np.load(path)
    load_s = time.perf_counter() - t0
    w = int(round(W20 / 20.0 * rate))
    t0 = time.perf_counter()
    cal = calibrate_gravity(raw, w, S, CalibrationMap.identity())
    cal_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    with tempfile.NamedTemporaryFile(dir=os.path.dirname(path), suffix='.npy') as f:
        np.lib.format.write_array_header_1_0(
            f, {'descr': '<f8', 'fortran_order': False, 'shape': raw.shape})
        for chunk in apply_chunks(cal, raw):
            chunk.tofile(f)
        f.flush()
        written = f.tell()
    apply_s = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({'mode': mode, 'samples': int(raw.shape[0]), 'input_bytes': raw.nbytes,
                      'peak_rss_bytes': peak, 'baseline_rss_bytes': base, 'load_s': load_s,
                      'calibrate_s': cal_s,
                      'apply_to_file_s': apply_s, 'written_bytes': written,
                      'offset': cal.offset.tolist(), 'sensitivity': cal.sensitivity.tolist(),
                      'windows': cal.info.get('still_windows'), 'kernels': kernels.status()}))


def _child_prefix(path, hours, rate):
    """Chunked + compiled on the memmap vs the whole array at once (numpy), first hours."""
    n = int(round(hours * 3600 * rate))
    w = int(round(W20 / 20.0 * rate))
    mapped = np.load(path, mmap_mode='r')[:n]
    chunked = calibrate_gravity(mapped, w, S, CalibrationMap.identity())
    g_chunked = np.concatenate(list(apply_chunks(chunked, mapped)))
    whole = np.array(mapped)
    os.environ['ACCEL_SELFCAL_KERNEL'] = 'numpy'
    windows.CHUNK_SAMPLES = n  # the whole array in one piece
    ref = calibrate_gravity(whole, w, S, CalibrationMap.identity())
    g_ref = ref.apply(whole)
    diff = {'offset_g': float(np.abs((chunked.offset - ref.offset) / ref.sensitivity).max()),
            'sensitivity_rel': float(np.abs(chunked.sensitivity / ref.sensitivity - 1).max()),
            'applied_g': float(np.abs(g_chunked - g_ref).max())}
    print(json.dumps({'samples': n, 'diff': diff, 'bit_identical': bool(
        np.array_equal(chunked.offset, ref.offset)
        and np.array_equal(chunked.sensitivity, ref.sensitivity)
        and np.array_equal(g_chunked, g_ref))}))


def seven_day(res, days=7.0, rate=100.0, prefix_hours=24.0):
    """The long-recording run: memory bound and the equality on a 24 h prefix."""
    tmpdir = os.environ.get('ACCEL_SELFCAL_BENCH_TMP', tempfile.gettempdir())
    path = os.path.join(tmpdir, f'accel_selfcal_throughput_{os.getpid()}.npy')
    try:
        t0 = time.perf_counter()
        gen = _subprocess('--child-generate', path, str(days), str(rate))
        print(f'{days:g} days at {rate:g} Hz: {gen["samples"]} samples written in '
              f'{time.perf_counter() - t0:.1f} s ({os.path.getsize(path) / 1e9:.2f} GB)')
        runs = {}
        for mode in ('inmemory', 'memmap'):
            r = _subprocess('--child-measure', path, mode, str(rate))
            runs[mode] = r
            ratio = r['peak_rss_bytes'] / r['input_bytes']
            print(f'  {mode:8s}: peak RSS {r["peak_rss_bytes"] / 1e9:.2f} GB = {ratio:.3f} x '
                  f'input (interpreter, numpy, numba before loading: '
                  f'{r["baseline_rss_bytes"] / 1e9:.2f} GB); calibrate {r["calibrate_s"]:.2f} s '
                  f'({r["samples"] / r["calibrate_s"] / 1e6:.1f} M/s), apply to file '
                  f'{r["apply_to_file_s"]:.2f} s, load {r["load_s"]:.2f} s', flush=True)
        same = runs['inmemory']['offset'] == runs['memmap']['offset'] and \
            runs['inmemory']['sensitivity'] == runs['memmap']['sensitivity']
        pre = _subprocess('--child-prefix', path, str(prefix_hours), str(rate))
        worst = max(pre['diff']['offset_g'], pre['diff']['applied_g'],
                    pre['diff']['sensitivity_rel'])
        print(f'  first {prefix_hours:g} h: chunked+compiled vs whole array (numpy): '
              f'{json.dumps(pre["diff"])}; bit-identical {pre["bit_identical"]}')
        mem = runs['inmemory']
        res.figures.update({
            'peak_rss_ratio': mem['peak_rss_bytes'] / mem['input_bytes'],
            'peak_rss_ratio_memmap': (runs['memmap']['peak_rss_bytes']
                                      / runs['memmap']['input_bytes']),
            'baseline_rss_bytes': mem['baseline_rss_bytes'],
            'seven_day_samples': mem['samples'], 'seven_day_input_bytes': mem['input_bytes'],
            'seven_day_calibrate_samples_per_s': mem['samples'] / mem['calibrate_s'],
            'seven_day_memmap_calibrate_samples_per_s': (
                runs['memmap']['samples'] / runs['memmap']['calibrate_s']),
            'seven_day_apply_to_file_s': mem['apply_to_file_s'],
            'seven_day_memmap_equals_inmemory': same,
            'equal_to_whole_array': worst <= WHOLE_ARRAY_TOL_G,
            'whole_array_max_diff': worst, 'whole_array_bit_identical': pre['bit_identical'],
            'prefix_hours': prefix_hours})
    finally:
        if os.path.exists(path):
            os.remove(path)


def run(res, quick=False, rounds=3, long_run=True):
    """Fill ``res.figures`` (a bench/_results.py ``Results``) with the throughput figures."""
    comparison(res, 13 if quick else 24, 1 if quick else rounds)  # skdh wants >= 12 h
    if not long_run:
        res.skip('7-day run', '--no-7day')
    elif quick:
        seven_day(res, days=1.0, rate=100.0, prefix_hours=6.0)
    else:
        seven_day(res)


def main(argv=None):
    """Run the bench alone; write docs/results/bench_throughput.{txt,json}."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == '--child-cold':
        return _child_cold(float(argv[1]))
    if argv and argv[0] == '--child-generate':
        return _child_generate(argv[1], float(argv[2]), float(argv[3]))
    if argv and argv[0] == '--child-measure':
        return _child_measure(argv[1], argv[2], float(argv[3]))
    if argv and argv[0] == '--child-prefix':
        return _child_prefix(argv[1], float(argv[2]), float(argv[3]))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='13 h input, 1 day long run')
    parser.add_argument('--rounds', type=int, default=3, help='side-by-side repeats')
    parser.add_argument('--no-7day', action='store_true', help='skip the long run')
    parser.add_argument('--no-results', action='store_true', help='write no result files')
    args = parser.parse_args(argv)
    from _results import Results
    with Results('bench_throughput', enabled=not args.no_results) as res:
        run(res, quick=args.quick, rounds=args.rounds, long_run=not args.no_7day)


if __name__ == '__main__':
    main()
