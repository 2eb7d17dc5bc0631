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

from _timing import best_of as _best_of, paired_medians  # noqa: E402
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
    """bench/_timing.py's ``best_of`` with this bench's repeats."""
    return _best_of(fn, repeats, cpu)


def _with_ratios(cell):
    """Add skdh's time over ours (``ratio``, wall; ``cpu_ratio``) to ``cell``; return it."""
    cell.update(ratio=cell['skdh_s'] / cell['ours_s'],
                cpu_ratio=cell['skdh_cpu_s'] / cell['ours_cpu_s'])
    return cell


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


#: A second process that keeps one core busy (``--busy``): a pure CPU loop, no memory traffic.
SPINNER = 'while True:\n    pass\n'


def busy_comparison(res, acc, rounds):
    """Paired rounds of ours and skdh as found and with the other core kept busy.

    Each round measures both conditions back to back (their order alternating between
    rounds): ours (best of 3 in this process) and skdh (best of 3 in its worker), wall
    clock and CPU time. ``stretch`` = wall / CPU of the best call: 1.0 when the call ran
    alone on its core, 2.0 when it got half of one. Fills ``busy_*`` figures: the median
    of the paired rounds' ratios, per condition, wall and CPU.
    """
    from anchors import run_anchors  # noqa: E402 - bench-local helper
    n = acc.shape[0]

    def measure(cond, r):
        spinner = (subprocess.Popen([sys.executable, '-c', SPINNER])
                   if cond == 'busy' else None)
        try:
            time.sleep(0.2 if spinner else 0.0)
            load = os.getloadavg()[0]
            cpu = []
            with _Threads(None):
                _, wall, _ = best_of(lambda: ours_once(acc), cpu=cpu)
            sk = run_anchors(acc, 20.0, tools=('skdh',), repeats=REPEATS).get('skdh', {})
        finally:
            if spinner is not None:
                spinner.kill()
                spinner.wait()
        if sk.get('status') != 'ok' or not sk.get('best_cpu_seconds'):
            res.skip('busy comparison', f"skdh did not run: {sk.get('reason')}")
            return None
        cell = _with_ratios({'load': load, 'ours_s': wall, 'ours_cpu_s': cpu[0],
                             'skdh_s': sk['best_seconds'], 'skdh_cpu_s': sk['best_cpu_seconds']})
        cell.update(ours_stretch=cell['ours_s'] / cell['ours_cpu_s'],
                    skdh_stretch=cell['skdh_s'] / cell['skdh_cpu_s'])
        print(f"busy-test round {r + 1} {cond:8s} (load {load:.2f}): ours "
              f"{1000 * wall:.1f} ms (CPU {1000 * cpu[0]:.1f}, stretch "
              f"{cell['ours_stretch']:.2f}), skdh {1000 * cell['skdh_s']:.1f} ms (CPU "
              f"{1000 * cell['skdh_cpu_s']:.1f}, stretch {cell['skdh_stretch']:.2f}): "
              f"{cell['ratio']:.2f}x wall, {cell['cpu_ratio']:.2f}x CPU", flush=True)
        return cell
    out = paired_medians(('as_found', 'busy'), rounds, measure)
    if out is None:
        return
    for cond, cut in out.items():
        med = cut['median']
        print(f'busy-test {cond:8s}: median of {len(cut["rounds"])} paired rounds '
              f'{med["ratio"]:.2f}x wall, {med["cpu_ratio"]:.2f}x CPU; ours '
              f'{n / med["ours_s"] / 1e6:.1f} M/s (stretch {med["ours_stretch"]:.2f}), skdh '
              f'{n / med["skdh_s"] / 1e6:.1f} M/s (stretch {med["skdh_stretch"]:.2f}); load '
              f'{med["load"]:.2f}')
    res.figures['busy_comparison'] = out
    res.figures['busy_speedup_vs_skdh_median_round'] = out['busy']['median']['ratio']
    res.figures['busy_speedup_vs_skdh_cpu_median_round'] = out['busy']['median']['cpu_ratio']
    res.figures['as_found_speedup_vs_skdh_median_round'] = out['as_found']['median']['ratio']


def _thp_state():
    """Return the transparent huge page mode and the kernel's THP fault counters."""
    out = {}
    try:
        mode = pathlib.Path('/sys/kernel/mm/transparent_hugepage/enabled').read_text()
        out['thp_enabled'] = mode.split('[')[1].split(']')[0] if '[' in mode else mode.strip()
        defrag = pathlib.Path('/sys/kernel/mm/transparent_hugepage/defrag').read_text()
        out['thp_defrag'] = defrag.split('[')[1].split(']')[0] if '[' in defrag else defrag
    except (OSError, IndexError):
        out['thp_enabled'] = 'unknown'
    try:
        for line in pathlib.Path('/proc/vmstat').read_text().splitlines():
            key, _, value = line.partition(' ')
            if key in ('thp_fault_alloc', 'thp_fault_fallback', 'compact_stall'):
                out[key] = int(value)
    except OSError:
        pass
    return out


def _child_pair(hours):
    """Ours (best of 3, wall, CPU, page faults) then skdh in its worker: one JSON line.

    Run in a fresh process so that ``NUMPY_MADVISE_HUGEPAGE`` (read by numpy at import,
    inherited by the skdh worker) decides whether large arrays get huge pages.
    """
    from anchors import run_anchors  # noqa: E402 - bench-local helper
    acc = wrist_like(hours, 20.0, seed=1)
    ours_once(acc)
    before, thp0 = resource.getrusage(resource.RUSAGE_SELF), _thp_state()
    cpu = []
    _, wall, _ = best_of(lambda: ours_once(acc), cpu=cpu)
    after, thp1 = resource.getrusage(resource.RUSAGE_SELF), _thp_state()
    sk = run_anchors(acc, 20.0, tools=('skdh',), repeats=REPEATS).get('skdh', {})
    print(json.dumps({
        'ours_s': wall, 'ours_cpu_s': cpu[0], 'load': os.getloadavg()[0],
        'ours_minor_faults_per_call': (after.ru_minflt - before.ru_minflt) / (REPEATS + 1),
        'ours_thp_faults_per_call': (thp1.get('thp_fault_alloc', 0)
                                     - thp0.get('thp_fault_alloc', 0)) / (REPEATS + 1),
        'skdh_s': sk.get('best_seconds'), 'skdh_cpu_s': sk.get('best_cpu_seconds'),
        'skdh_status': sk.get('status')}))


def hugepage_comparison(res, hours, rounds):
    """Paired rounds in fresh processes: numpy's huge pages on (its default) and off.

    The output of ``apply`` is a new array (41 MB at 24 h): with transparent huge pages
    it is faulted in about 20 huge pages, without them in 10 000 small ones, each zeroed
    by the kernel. This measures what that costs each tool, so that a machine where huge
    pages are not in effect (THP ``never``, or none free) is recognised in the result file.
    """
    def measure(hp, r):
        cmd = [sys.executable, __file__, '--child-pair', str(hours)]
        env = dict(os.environ, OPENBLAS_NUM_THREADS='1',
                   NUMPY_MADVISE_HUGEPAGE='1' if hp == 'on' else '0')
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, env=env)
        if proc.returncode != 0:
            res.skip('huge-page comparison', proc.stderr.strip()[-300:])
            return None
        cell = json.loads(proc.stdout.strip().splitlines()[-1])
        if cell.get('skdh_status') != 'ok':
            res.skip('huge-page comparison', f"skdh: {cell.get('skdh_status')}")
            return None
        _with_ratios(cell)
        print(f"huge pages {hp:3s} round {r + 1} (load {cell['load']:.2f}): ours "
              f"{1000 * cell['ours_s']:.1f} ms (CPU {1000 * cell['ours_cpu_s']:.1f}, "
              f"{cell['ours_minor_faults_per_call']:.0f} page faults a call, "
              f"{cell['ours_thp_faults_per_call']:.0f} huge), skdh "
              f"{1000 * cell['skdh_s']:.1f} ms (CPU {1000 * cell['skdh_cpu_s']:.1f}): "
              f"{cell['ratio']:.2f}x wall, {cell['cpu_ratio']:.2f}x CPU", flush=True)
        return cell
    out = paired_medians(('on', 'off'), rounds, measure)
    if out is None:
        return
    for hp, cut in out.items():
        med = cut['median']
        print(f"huge pages {hp:3s}: median of {len(cut['rounds'])} rounds {med['ratio']:.2f}x "
              f"wall, {med['cpu_ratio']:.2f}x CPU; ours CPU {1000 * med['ours_cpu_s']:.1f} ms, "
              f"skdh CPU {1000 * med['skdh_cpu_s']:.1f} ms")
    res.figures['hugepage_comparison'] = out
    res.figures['thp'] = _thp_state()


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


def run(res, quick=False, rounds=3, long_run=True, busy_rounds=0, hugepage_rounds=0):
    """Fill ``res.figures`` (a bench/_results.py ``Results``) with the throughput figures.

    ``busy_rounds``: that many paired rounds of :func:`busy_comparison`;
    ``hugepage_rounds``: of :func:`hugepage_comparison` (0: none).
    """
    hours = 13 if quick else 24  # skdh wants >= 12 h
    res.figures['thp'] = _thp_state()
    comparison(res, hours, 1 if quick else rounds)
    if busy_rounds:
        busy_comparison(res, wrist_like(hours, 20.0, seed=1), busy_rounds)
    if hugepage_rounds:
        hugepage_comparison(res, hours, hugepage_rounds)
    if not long_run:
        res.skip('7-day run', '--no-7day')
    elif quick:
        seven_day(res, days=1.0, rate=100.0, prefix_hours=6.0)
    else:
        seven_day(res)
    note = contention_finding(res.figures)
    if note:
        print('finding: ' + note)
        res.figures['contention_finding'] = note


def contention_finding(fig):
    """Return what the paired rounds say about contention and huge pages, in words."""
    parts = []
    busy = fig.get('busy_comparison')
    if busy:
        a, b = busy['as_found']['median'], busy['busy']['median']
        parts.append(
            f"other core kept busy by a second process: median of paired rounds "
            f"{b['ratio']:.2f}x wall ({b['cpu_ratio']:.2f}x CPU) against {a['ratio']:.2f}x "
            f"({a['cpu_ratio']:.2f}x) as found; stretch (wall / CPU of the best call) ours "
            f"{b['ours_stretch']:.2f}, skdh {b['skdh_stretch']:.2f} busy, "
            f"{a['ours_stretch']:.2f} and {a['skdh_stretch']:.2f} as found (load "
            f"{b['load']:.1f} / {a['load']:.1f}): "
            + ('ours is stretched no more than skdh here; ' if b['ours_stretch']
               <= b['skdh_stretch'] * 1.05 else 'ours is stretched more than skdh; ')
            + f"CPU per call ours {1000 * a['ours_cpu_s']:.1f} -> {1000 * b['ours_cpu_s']:.1f} "
            f"ms, skdh {1000 * a['skdh_cpu_s']:.1f} -> {1000 * b['skdh_cpu_s']:.1f} ms (the "
            'wall-clock loss is waiting for a core, not more work)')
    huge = fig.get('hugepage_comparison')
    if huge:
        on, off = huge['on']['median'], huge['off']['median']
        parts.append(
            f"without huge pages (NUMPY_MADVISE_HUGEPAGE=0) ours' CPU per call goes "
            f"{1000 * on['ours_cpu_s']:.1f} -> {1000 * off['ours_cpu_s']:.1f} ms and skdh's "
            f"{1000 * on['skdh_cpu_s']:.1f} -> {1000 * off['skdh_cpu_s']:.1f} ms, the CPU ratio "
            f"{on['cpu_ratio']:.2f}x -> {off['cpu_ratio']:.2f}x (wall {on['ratio']:.2f}x -> "
            f"{off['ratio']:.2f}x): the new output array is faulted in 4 kB pages "
            f"({off['ours_minor_faults_per_call']:.0f} faults a call against "
            f"{on['ours_minor_faults_per_call']:.0f}), each zeroed by the kernel, a cost as "
            'large as our whole scan and a smaller share of skdh\'s slower pass. A machine '
            'where transparent huge pages are not in effect (THP never, or none free when '
            f"memory is fragmented) shows ours' ratio near the 'off' figure; this one: THP "
            f"{fig.get('thp', {}).get('thp_enabled', '?')}, "
            f"{fig.get('thp', {}).get('thp_fault_fallback', '?')} fallbacks since boot")
    return '; '.join(parts)


def main(argv=None):
    """Run the bench alone; write docs/results/bench_throughput.{txt,json}."""
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == '--child-pair':
        return _child_pair(float(argv[1]))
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
    parser.add_argument('--busy', type=int, default=0, metavar='ROUNDS',
                        help='also ROUNDS paired rounds of ours and skdh as found and with '
                             'the other core kept busy by a second process')
    parser.add_argument('--hugepages', type=int, default=0, metavar='ROUNDS',
                        help="also ROUNDS paired rounds with numpy's huge pages on and off "
                             '(fresh processes)')
    parser.add_argument('--no-results', action='store_true', help='write no result files')
    args = parser.parse_args(argv)
    from _results import Results
    with Results('bench_throughput', enabled=not args.no_results) as res:
        run(res, quick=args.quick, rounds=args.rounds, long_run=not args.no_7day,
            busy_rounds=args.busy, hugepage_rounds=args.hugepages)


if __name__ == '__main__':
    main()
