"""The recording readers and the calibrated signal written out (issue 28): speed and memory.

Run from the repository root::

    .venv/bin/python bench/bench_devices.py [--rows 4320000] [--days 7] [--rounds 3]
                                            [--no-peers] [--no-e2e] [--no-results]

1. **CSV read.** Three generated CSVs of ``--rows`` rows (4.32 M: 12 h at 100 Hz), read by
   main's reader before this change (``git show MAIN_READER:accel_selfcal/recordings.py``,
   run as it was: "today's reader" of issue 28) and by ``read_input`` now, each in a fresh
   process (its VmHWM at the end of the read the peak memory: the digests below are
   after it), best of ``--rounds``; the two must give the
   same times, values, labels and temperatures bit for bit (sha256 of the arrays).

   - ``issue.csv``, **the issue's shape**: ``t_s,ax,ay,az,label``, the time in seconds with
     three decimals, g with six, a 0/1 label (walking bouts): the columns, digits and label
     of the recordings users hold (mobgap_lower_back's CSVs have exactly these; imucal's
     the same with more columns), 4.32 M rows of it are about 160 MiB (the issue: "a
     4.32 M-row, 160 MB file"). It is the one that gives the issue's figures with main's
     reader: after ``np.loadtxt`` its label column is read there again by Python's csv
     module, row by row, which doubles main's time (4.7 s with the label, 2.2 s for the
     same file without it, in one run here), so a 160 MB file takes the 5.4 s the issue
     measured where the date-time file below, 199 MB, takes 2.8 s. Figures
     ``csv_read_*_issue``: the must-show's 8x is judged on it.
   - ``dated.csv``: an ISO date-time, three axes with four decimals (199 MB; figures
     without a suffix, as before).
   - ``numeric.csv``: a ``t_s`` time with two decimals, the same axes (133 MB;
     ``*_numeric``).

   Beside both readers, **pyarrow alone**: its ``read_csv`` of the whole file on every
   core, given the column types (the label a dictionary), the table made and nothing
   more (no column converted to numpy, no check), pyarrow's import timed (ours imports it
   inside its read): the parse every reader above pyarrow does, so main's time over it
   (``csv_read_ceiling``) is the most such a reader reaches with pyarrow's threads; and
   the same on **one thread** (``use_threads=False``), whose CPU time is the floor of any
   such reader in CPU time: main's CPU time over it (``csv_read_cpu_ceiling``) is the most
   such a reader gains in CPU time, and wall time past that only by more than one free
   core. CPU time (every thread) is printed beside wall time: on a shared
   machine the threads get what is left of the cores, and wall time then says more
   about the load than about the reader.
2. **End to end** on a simulated ``--days`` recording at 100 Hz (still poses and movement,
   a known miscalibration), written as CSV.gz (``time`` ISO date-time, ``x, y, z`` in g) and
   as Parquet: read, calibrate, write the calibrated signal in the input's format.
   Ours: ``accel-selfcal calibrate IN --method gravity --json --apply OUT``. actipy 3.8.3:
   its CSV route as its docs give it (``pandas.read_csv(parse_dates=['time'],
   index_col='time')``, ``actipy.process(..., calibrate_gravity=True)`` with no filter,
   resampling or non-wear pass) and the frame written by pandas; scikit-digital-health
   0.17.18: ``skdh.io.ReadCSV`` then ``CalibrateAccelerometer`` (``min_hours`` lowered to the
   data's length) and pandas to write. Neither reads Parquet itself: ``pandas.read_parquet``
   is their route there. Peers run in their own venv (bench/anchors.py); every run is a
   fresh process timed by wall clock and ``ru_maxrss`` (``os.wait4``), best of ``--rounds``,
   byte code cached (warm; this machine's ``PYTHONDONTWRITEBYTECODE`` is dropped for them).
   Beside them on the Parquet the **floor**: pyarrow alone reading the input and writing
   the same table back (uncompressed, no dictionary: Arrow's fastest), a fresh process
   like the others: no reader above pyarrow can be faster, so when the faster peer's time
   over the floor's is under 3 the 3x target cannot be met by any tool that reads and
   writes through pyarrow. And **actipy's read alone** on the
   Parquet (``import actipy``, pandas' read, the time index).

Closing JSON (figures): ``csv_read_speedup_issue`` (main's reader / ours, wall, the
issue's file), ``csv_read_cpu_speedup_issue``, ``csv_read_identical_issue``,
``csv_read_peak_rss_bytes_issue``, the same without a suffix for the date-time file and
with ``_numeric``; ``--no-e2e`` writes them alone to docs/results/bench_devices_csv;
``e2e_<fmt>_<tool>_s`` and ``..._rss_bytes``, ``e2e_<fmt>_speedup_vs_best_peer``,
``e2e_<fmt>_rss_ratio_vs_best_peer`` (ours / the faster peer's), ``e2e_days``,
``e2e_<fmt>_floor_s``, ``e2e_<fmt>_floor_speedup_vs_best_peer`` (the most any tool
reading and writing through pyarrow could reach), ``e2e_<fmt>_ours_over_floor``,
``e2e_parquet_actipy_read_s``. Result file: ``bench_devices`` (everything),
``bench_devices_csv`` (``--no-e2e``), ``bench_devices_e2e`` (``--no-csv``),
``bench_devices_e2e_parquet`` (``--no-csv --formats parquet``) or ``bench_devices_e2e_csv``
(``--no-csv --formats csv``: the 7-day CSV.gz run, about an hour and a half a round here,
the peers' pandas reads most of it).
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _results import Results  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[1]
#: main's commit before the reader was replaced: "today's reader" of the issue.
MAIN_READER = 'aef889b'
RATE = 100.0
TRUE_OFFSET = (0.03, -0.02, 0.05)      # g: the simulated miscalibration
TRUE_GAIN = (1.04, 0.97, 1.02)

# -- measuring a process -----------------------------------------------------------------------


#: Runs a command in this interpreter and, at exit, writes its own peak RSS (VmHWM) to the
#: file named by $BENCH_HWM. (A forked child's ru_maxrss starts at its parent's RSS, so
#: os.wait4 would report the bench's own size; VmHWM belongs to the exec'd image alone.)
_HWM = (
    "import atexit, os, runpy, sys\n"
    "def _hwm():\n"
    "    for line in open('/proc/self/status'):\n"
    "        if line.startswith('VmHWM:'):\n"
    "            open(os.environ['BENCH_HWM'], 'w').write(str(int(line.split()[1]) * 1024))\n"
    "atexit.register(_hwm)\n"
    "kind, target = sys.argv[1], sys.argv[2]\n"
    "sys.argv = [target] + sys.argv[3:]\n"
    "runpy.run_module(target, run_name='__main__', alter_sys=True) if kind == 'module' "
    "else runpy.run_path(target, run_name='__main__')\n")


def timed(cmd, env=None):
    """Run ``[python, ('module'|'path'), target, args...]``; return its measures.

    ``(wall s, peak RSS bytes, stdout, returncode)``; the peak is the child's own VmHWM
    (:data:`_HWM`). The page cache's dirty pages are written first (``os.sync``), so no
    run pays for the writing of the file the run before it wrote (each writes up to 2 GB;
    this machine flushes from 10 % of its memory dirty and holds dirty pages 10 minutes).
    """
    os.sync()
    env = dict(os.environ if env is None else env)
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err, \
            tempfile.NamedTemporaryFile(prefix='hwm_') as hwm:
        env['BENCH_HWM'] = hwm.name
        t0 = time.perf_counter()
        proc = subprocess.run([cmd[0], '-c', _HWM, *cmd[1:]], stdout=out, stderr=err,
                              env=env, cwd=REPO)
        wall = time.perf_counter() - t0
        out.seek(0)
        err.seek(0)
        text, problem = out.read().decode(), err.read().decode(errors='replace')
        try:
            rss = int(pathlib.Path(hwm.name).read_text() or 0)
        except (OSError, ValueError):
            rss = 0
    if proc.returncode != 0:
        sys.stderr.write(problem[-2000:])
    return wall, rss, text, proc.returncode


def best(runs):
    """Return the run with the least wall time (``(wall, rss, out, code)``)."""
    ok = [r for r in runs if r[3] == 0]
    return min(ok, key=lambda r: r[0]) if ok else None


# -- part 1: the CSV read ----------------------------------------------------------------------
_READ_CHILD = r'''
import hashlib, importlib.util, json, sys, time
path, which = sys.argv[1], sys.argv[2]
if which == 'main':
    spec = importlib.util.spec_from_file_location('main_recordings', sys.argv[3])
    mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
    read = mod.read_input
elif which == 'ours':
    from accel_selfcal.recordings import read_input as read
else:   # pyarrow alone: its read_csv given the types, the table alone (nothing converted)
    import numpy as np
class Args: units = 'g'; columns = None; time_unit = None
t0, c0 = time.perf_counter(), time.process_time()
if which in ('arrow', 'arrow1'):   # (its import timed, as ours imports it in its read)
    import pyarrow as pa, pyarrow.csv as pacsv
    with open(path) as head:
        names = head.readline().strip().split(',')
    kinds = {n: pa.float64() for n in names}
    kinds[names[0]] = pa.timestamp('ns') if names[0] == 'timestamp' else pa.float64()
    if 'label' in kinds:
        kinds['label'] = pa.dictionary(pa.int32(), pa.string())
    table = pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(column_types=kinds),
                           read_options=pacsv.ReadOptions(use_threads=which == 'arrow'),
                           memory_pool=pa.system_memory_pool())
    t = table.column(0)
else:
    rec = read(path, Args) if which == 'main' else read(path, Args, progress=False)
seconds, cpu = time.perf_counter() - t0, time.process_time() - c0   # cpu: every thread
with open('/proc/self/status') as status:   # the peak of the read (the digests add theirs)
    peak = [int(line.split()[1]) * 1024 for line in status if line.startswith('VmHWM:')][0]
if which in ('arrow', 'arrow1'):
    print(json.dumps({'seconds': seconds, 'cpu_seconds': cpu, 'samples': len(t), 't': '',
                      'raw': '', 'labels': '', 'temperature': '', 'peak_rss': peak}))
    sys.exit(0)
def digest(values):   # (no copy of the arrays: their bytes as they are)
    if values is None:
        return None
    h = hashlib.sha256(values.dtype.str.encode())
    if values.dtype == object:   # labels: their text, one a line
        for lo in range(0, len(values), 1 << 16):
            h.update(''.join(f'{v}\n' for v in values[lo:lo + (1 << 16)]).encode())
    else:
        h.update(memoryview(values.reshape(-1) if values.flags.c_contiguous
                            else values.copy().reshape(-1)).cast('B'))
    return h.hexdigest()
print(json.dumps({'seconds': seconds, 'cpu_seconds': cpu, 'samples': len(rec),
                  't': digest(rec.t_ns), 'raw': digest(rec.raw),
                  'labels': digest(rec.labels), 'peak_rss': peak,
                  'temperature': digest(getattr(rec, 'temperature', None))}))
'''

#: The CSV-read bench's files: name -> (result figures' suffix, what it is).
CSV_FILES = {
    'issue.csv': ('_issue', "the issue's shape: t_s (3 decimals), ax, ay, az in g "
                  '(6 decimals), label'),
    'dated.csv': ('', 'ISO date-time, x, y, z (4 decimals)'),
    'numeric.csv': ('_numeric', 't_s (2 decimals), x, y, z (4 decimals)'),
}


def write_csv_file(path, rows, shape):
    """Write one of the CSV-read bench's files (:data:`CSV_FILES`; ``shape`` its name)."""
    rng = np.random.default_rng(28)
    base = np.datetime64('2024-03-01T00:00:00.000', 'ms')
    header = {'issue.csv': 't_s,ax,ay,az,label', 'dated.csv': 'timestamp,x,y,z',
              'numeric.csv': 't_s,x,y,z'}[shape]
    with open(path, 'w') as out:
        out.write(header + '\n')
        for lo in range(0, rows, 500_000):
            k = min(500_000, rows - lo)
            acc = rng.normal(0.0, 0.3, (k, 3)) + (0.0, 0.0, 1.0)
            if shape == 'dated.csv':
                t = np.char.replace((base + np.arange(lo, lo + k) * np.timedelta64(10, 'ms'))
                                    .astype(str), 'T', ' ')
            else:
                t = np.char.mod('%.3f' if shape == 'issue.csv' else '%.2f',
                                np.arange(lo, lo + k) * 0.01)
            digits = '%.6f' if shape == 'issue.csv' else '%.4f'
            cols = [t] + [np.char.mod(digits, acc[:, i]) for i in range(3)]
            if shape == 'issue.csv':   # 30 s walking bouts (1) between 60 s of rest (0)
                cols.append(np.char.mod('%d', (np.arange(lo, lo + k) // 3000) % 3 == 1))
            lines = cols[0]
            for col in cols[1:]:
                lines = np.char.add(np.char.add(lines, ','), col)
            out.write('\n'.join(lines.tolist()))
            out.write('\n')


def csv_read(res, tmp, rows, rounds):
    """Part 1; fills ``res.figures``."""
    main_src = tmp / 'main_recordings.py'
    got = subprocess.run(['git', '-C', str(REPO), 'show',
                          f'{MAIN_READER}:accel_selfcal/recordings.py'],
                         capture_output=True, text=True)
    if got.returncode != 0:
        res.skip('csv read', f'main\'s reader ({MAIN_READER}) not in this clone\'s history')
        return
    main_src.write_text(got.stdout)
    child = tmp / 'read_child.py'
    child.write_text(_READ_CHILD)
    for shape, (key, what) in CSV_FILES.items():
        path = tmp / shape
        t0 = time.perf_counter()
        write_csv_file(path, rows, shape)
        print(f'{path.name} ({what}): {rows} rows, {path.stat().st_size / 1e6:.1f} MB '
              f'(written in {time.perf_counter() - t0:.1f} s)', flush=True)
        runs = {'main': [], 'ours': [], 'arrow': [], 'arrow1': []}
        for _ in range(rounds):   # alternating, so all see the same load
            for which in runs:
                runs[which].append(timed([sys.executable, 'path', str(child), str(path),
                                          which, str(main_src)]))
        out = {}
        for which, rs in runs.items():
            b = best(rs)
            if b is None:
                res.skip(f'csv read {which}', 'the reader failed')
                return
            body = json.loads(b[2].strip().splitlines()[-1])
            bodies = [json.loads(r[2].strip().splitlines()[-1]) for r in rs if r[3] == 0]
            # the peak at the end of the read (VmHWM then), else the process's own
            out[which] = dict(body, rss=body.get('peak_rss') or b[1],
                              all_seconds=[x['seconds'] for x in bodies],
                              cpu_seconds=min(x['cpu_seconds'] for x in bodies))
        for which in out:
            out[which]['seconds'] = min(out[which]['all_seconds'])
        ceiling = out['main']['seconds'] / out['arrow']['seconds']
        cpu_ratio = out['main']['cpu_seconds'] / out['ours']['cpu_seconds']
        same = all(out['main'][k] == out['ours'][k]
                   for k in ('t', 'raw', 'labels', 'temperature'))
        ratio = out['main']['seconds'] / out['ours']['seconds']
        print(f'  main\'s reader: {out["main"]["seconds"]:.3f} s (runs '
              f'{", ".join(f"{s:.2f}" for s in out["main"]["all_seconds"])}), peak RSS '
              f'{out["main"]["rss"] / 1e6:.0f} MB')
        print(f'  ours (pyarrow): {out["ours"]["seconds"]:.3f} s (runs '
              f'{", ".join(f"{s:.2f}" for s in out["ours"]["all_seconds"])}), peak RSS '
              f'{out["ours"]["rss"] / 1e6:.0f} MB')
        print(f'  speedup {ratio:.2f}x wall, {cpu_ratio:.2f}x CPU time (main '
              f'{out["main"]["cpu_seconds"]:.2f} s, ours {out["ours"]["cpu_seconds"]:.2f} s, '
              f'every thread); same times, values and labels bit for bit: {same}')
        print(f'  pyarrow alone (read_csv given the types, the table alone): '
              f'{out["arrow"]["seconds"]:.3f} s (runs '
              f'{", ".join(f"{s:.2f}" for s in out["arrow"]["all_seconds"])}), peak RSS '
              f'{out["arrow"]["rss"] / 1e6:.0f} MB: main\'s reader / it = {ceiling:.2f}x, the '
              f'most a reader above pyarrow reaches here; ours at '
              f'{out["ours"]["seconds"] / out["arrow"]["seconds"]:.2f}x its time; its CPU '
              f'time {out["arrow"]["cpu_seconds"]:.2f} s', flush=True)
        cpu_ceiling = out['main']['cpu_seconds'] / out['arrow1']['cpu_seconds']
        print(f'  pyarrow alone on one thread (the same, use_threads=False): CPU time '
              f'{out["arrow1"]["cpu_seconds"]:.2f} s (wall {out["arrow1"]["seconds"]:.2f} s): '
              f'main\'s CPU time / it = {cpu_ceiling:.2f}x, the most any reader above '
              f'pyarrow reaches in CPU time (past it only by more than one core)', flush=True)
        res.figures.update({
            f'csv_read_speedup{key}': ratio, f'csv_read_identical{key}': same,
            f'csv_read_cpu_speedup{key}': cpu_ratio,
            f'csv_read_main_cpu_s{key}': out['main']['cpu_seconds'],
            f'csv_read_ours_cpu_s{key}': out['ours']['cpu_seconds'],
            f'csv_read_main_s{key}': out['main']['seconds'],
            f'csv_read_ours_s{key}': out['ours']['seconds'],
            f'csv_read_peak_rss_bytes{key}': out['ours']['rss'],
            f'csv_read_main_peak_rss_bytes{key}': out['main']['rss'],
            f'csv_read_arrow_s{key}': out['arrow']['seconds'],
            f'csv_read_arrow_peak_rss_bytes{key}': out['arrow']['rss'],
            f'csv_read_ceiling{key}': ceiling,
            f'csv_read_arrow_cpu_s{key}': out['arrow']['cpu_seconds'],
            f'csv_read_arrow1_cpu_s{key}': out['arrow1']['cpu_seconds'],
            f'csv_read_arrow1_s{key}': out['arrow1']['seconds'],
            f'csv_read_cpu_ceiling{key}': cpu_ceiling,
            f'csv_read_file_bytes{key}': path.stat().st_size, 'csv_read_rows': rows})
        path.unlink()


# -- part 2: end to end ------------------------------------------------------------------------
def simulate(days, seed=28):
    """Yield ``(t ns, acc g (k, 3))`` chunks of a ``days`` recording at 100 Hz, miscalibrated.

    Still poses (30-300 s, one of 26 orientations, 2 mg noise) alternate with movement
    (0.3 g noise about the last pose); the raw signal is ``g * gain + offset``.
    """
    rng = np.random.default_rng(seed)
    n = int(round(days * 86400 * RATE))
    t0 = np.datetime64('2024-01-01T00:00:00', 'ns').astype(np.int64)
    dirs = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)
                     if (x, y, z) != (0, 0, 0)], dtype=float)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    gain, offset = np.asarray(TRUE_GAIN), np.asarray(TRUE_OFFSET)
    chunk = 1 << 20
    pos = 0
    segment_left, pose, moving = 0, dirs[0], False
    while pos < n:
        k = min(chunk, n - pos)
        acc = np.empty((k, 3))
        i = 0
        while i < k:
            if segment_left == 0:
                moving = not moving and rng.random() < 0.4
                pose = dirs[rng.integers(len(dirs))]
                segment_left = int(rng.integers(30, 300) * RATE)
            m = min(segment_left, k - i)
            acc[i:i + m] = pose + rng.normal(0.0, 0.3 if moving else 0.002, (m, 3))
            i += m
            segment_left -= m
        t = t0 + (np.arange(pos, pos + k) * (1e9 / RATE)).astype(np.int64)
        yield t, acc * gain + offset
        pos += k


def write_inputs(tmp, days, formats=('csv', 'parquet')):
    """Write the simulated recording as CSV.gz and Parquet; return ``{format: path}``."""
    import contextlib
    import gzip
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq
    paths = {'csv': tmp / 'week.csv.gz', 'parquet': tmp / 'week.parquet'}
    schema = pa.schema([('time', pa.timestamp('ns')), ('x', pa.float64()),
                        ('y', pa.float64()), ('z', pa.float64())])
    options = pacsv.WriteOptions(quoting_style='none')
    with contextlib.ExitStack() as stack:
        writers = []
        if 'csv' in formats:
            sink = stack.enter_context(gzip.open(paths['csv'], 'wb', compresslevel=6))
            writers.append(stack.enter_context(pacsv.CSVWriter(sink, schema,
                                                               write_options=options)))
        if 'parquet' in formats:
            writers.append(stack.enter_context(pq.ParquetWriter(str(paths['parquet']), schema,
                                                                compression='zstd')))
        for t, acc in simulate(days):
            table = pa.table([pa.array(t.view('datetime64[ns]')), acc[:, 0], acc[:, 1],
                              acc[:, 2]], schema=schema)
            for writer in writers:
                writer.write_table(table)
    return {fmt: path for fmt, path in paths.items() if fmt in formats}


_PEER_CHILD = r'''
import json, sys, time, warnings
tool, fmt, src, dst = sys.argv[1:5]
import numpy as np, pandas as pd
t0 = time.perf_counter()
warnings.simplefilter('ignore')
if tool == 'actipy':
    import actipy
    if fmt == 'csv':
        data = pd.read_csv(src, parse_dates=['time'], index_col='time')
    else:
        data = pd.read_parquet(src).set_index('time')
    data, info = actipy.process(data, 100, lowpass_hz=None, calibrate_gravity=True,
                                detect_nonwear=False, resample_hz=None, verbose=False)
    extra = {'error_before_mg': info.get('CalibErrorBefore(mg)'),
             'error_after_mg': info.get('CalibErrorAfter(mg)'),
             'ok': int(info.get('CalibOK', 0))}
    frame = data
else:
    from skdh.preprocessing import CalibrateAccelerometer
    if fmt == 'csv':
        from skdh.io import ReadCSV
        got = ReadCSV(time_col_name='time', column_names={'accel': ['x', 'y', 'z']}).predict(
            file=src)
        time_s, accel, fs = got['time'], got['accel'], got.get('fs', 100.0)
    else:
        frame = pd.read_parquet(src)
        time_s = frame['time'].to_numpy().astype('datetime64[ns]').astype(np.int64) / 1e9
        accel, fs = frame[['x', 'y', 'z']].to_numpy(), 100.0
    hours = accel.shape[0] / fs / 3600.0
    cal = CalibrateAccelerometer(min_hours=max(min(72.0, hours * 0.999), 1e-3))
    out = cal.predict(time=time_s, accel=accel, fs=fs)
    extra = {'ok': int('offset' in out)}
    frame = pd.DataFrame(out.get('accel', accel), columns=['x', 'y', 'z'])
    frame.insert(0, 'time', pd.to_datetime(np.asarray(time_s) * 1e9))
if fmt == 'csv':
    frame.to_csv(dst, compression='gzip')
else:
    frame.to_parquet(dst)
print(json.dumps(dict(extra, seconds=time.perf_counter() - t0)))
'''

#: The floor under any reader above pyarrow: the Parquet input read by pyarrow, as it is,
#: and the same table written back uncompressed without dictionaries (Arrow's fastest),
#: nothing else (the CSV.gz form is kept for reference: there it is no floor). And
#: actipy's own route stopped after its read (``import actipy``, pandas' read, the index).
_FLOOR_CHILD = r'''
import json, sys, time
which, fmt, src, dst = sys.argv[1:5]
t0 = time.perf_counter()
if which == 'arrow':
    import pyarrow as pa
    if fmt == 'parquet':
        import pyarrow.parquet as pq
        table = pq.read_table(src)
        pq.write_table(table, dst, compression='none', use_dictionary=False)
    else:
        import gzip
        import pyarrow.csv as pacsv
        table = pacsv.read_csv(src, convert_options=pacsv.ConvertOptions(
            column_types={'time': pa.timestamp('ns')}))
        with gzip.open(dst, 'wb', compresslevel=1) as sink:
            pacsv.write_csv(table, sink)
else:
    import warnings
    warnings.simplefilter('ignore')
    import pandas as pd, actipy
    if fmt == 'parquet':
        data = pd.read_parquet(src).set_index('time')
    else:
        data = pd.read_csv(src, parse_dates=['time'], index_col='time')
print(json.dumps({'seconds': time.perf_counter() - t0}))
'''


def end_to_end(res, tmp, days, rounds, peers, formats=('csv', 'parquet')):
    """Part 2 on the ``formats`` asked for; fills ``res.figures``."""
    t0 = time.perf_counter()
    paths = write_inputs(tmp, days, formats)
    n = int(round(days * 86400 * RATE))
    sizes = ', '.join(f'{"CSV.gz" if fmt == "csv" else "Parquet"} '
                      f'{path.stat().st_size / 1e6:.0f} MB' for fmt, path in paths.items())
    print(f'\nend to end: {days:g} days at 100 Hz ({n} samples); {sizes} (written in '
          f'{time.perf_counter() - t0:.0f} s)', flush=True)
    res.figures['e2e_days'] = days
    res.figures['e2e_samples'] = n
    python = None
    if peers:
        try:
            from anchors import ensure_venv
            python = ensure_venv()
        except (OSError, subprocess.SubprocessError) as exc:
            res.skip('peers', f'their venv could not be made: {exc}')
    peer_child = tmp / 'peer_child.py'
    peer_child.write_text(_PEER_CHILD)
    floor_child = tmp / 'floor_child.py'
    floor_child.write_text(_FLOOR_CHILD)
    env = dict(os.environ, ACCEL_SELFCAL_PROGRESS='0', OPENBLAS_NUM_THREADS='1')
    # warm: every tool's byte code cached, as an installed package has it (this machine
    # sets PYTHONDONTWRITEBYTECODE, which would compile our editable sources every run)
    env.pop('PYTHONDONTWRITEBYTECODE', None)
    for fmt, src in paths.items():
        ext = '.csv.gz' if fmt == 'csv' else '.parquet'
        cmds = {'ours': [sys.executable, 'module', 'accel_selfcal', 'calibrate', str(src),
                         '--method', 'gravity', '--units', 'g', '--json', '--apply', None]}
        if fmt == 'parquet':   # (a CSV.gz read whole by pyarrow is no floor: ours streams
            # it and was faster, 42.6 s against 54.2 s at 1.43 GB in the 1-day run)
            cmds['floor'] = [sys.executable, 'path', str(floor_child), 'arrow', fmt, str(src),
                             None]
        if python:
            cmds['actipy'] = [python, 'path', str(peer_child), 'actipy', fmt, str(src), None]
            cmds['skdh'] = [python, 'path', str(peer_child), 'skdh', fmt, str(src), None]
            if fmt == 'parquet':   # (its CSV read is most of its CSV run: not needed)
                cmds['actipy_read'] = [python, 'path', str(floor_child), 'actipy', fmt,
                                       str(src), None]
        runs = {tool: [] for tool in cmds}
        notes = {}
        for r in range(rounds):
            for tool, cmd in cmds.items():
                dst = tmp / f'out_{tool}{ext}'
                if dst.exists():
                    dst.unlink()
                got = timed(cmd[:-1] + [str(dst)], env=env)
                runs[tool].append(got)
                if got[3] == 0:
                    note = json.loads(got[2].strip().splitlines()[-1])
                    notes[tool] = {k: note.get(k) for k in ('error_before_mg',
                                                            'error_after_mg')}
                failed = '' if got[3] == 0 else f' (exit {got[3]})'
                print(f'  {fmt} round {r + 1} {tool}: {got[0]:.1f} s, peak RSS '
                      f'{(got[1] or 0) / 1e9:.2f} GB{failed}', flush=True)
        line = []
        for tool, rs in runs.items():
            b = best(rs)
            if b is None:
                res.skip(f'e2e {fmt} {tool}', 'every run failed')
                continue
            res.figures[f'e2e_{fmt}_{tool}_s'] = b[0]
            res.figures[f'e2e_{fmt}_{tool}_rss_bytes'] = b[1]
            line.append(f'{tool} {b[0]:.1f} s / {b[1] / 1e9:.2f} GB')
        ours = res.figures.get(f'e2e_{fmt}_ours_s')
        peer_times = {t: res.figures[f'e2e_{fmt}_{t}_s'] for t in ('actipy', 'skdh')
                      if f'e2e_{fmt}_{t}_s' in res.figures}
        if ours and peer_times:
            fastest = min(peer_times, key=peer_times.get)
            res.figures[f'e2e_{fmt}_fastest_peer'] = fastest
            res.figures[f'e2e_{fmt}_speedup_vs_best_peer'] = peer_times[fastest] / ours
            res.figures[f'e2e_{fmt}_rss_ratio_vs_best_peer'] = (
                res.figures[f'e2e_{fmt}_ours_rss_bytes']
                / res.figures[f'e2e_{fmt}_{fastest}_rss_bytes'])
            line.append(f'speedup vs {fastest} {peer_times[fastest] / ours:.2f}x, RSS ratio '
                        f'{res.figures[f"e2e_{fmt}_rss_ratio_vs_best_peer"]:.2f}')
            floor = res.figures.get(f'e2e_{fmt}_floor_s')
            if floor:
                res.figures[f'e2e_{fmt}_floor_speedup_vs_best_peer'] = peer_times[fastest] / floor
                res.figures[f'e2e_{fmt}_ours_over_floor'] = ours / floor
                print(f'  {fmt} floor: pyarrow\'s read and write alone (a fresh process, '
                      f'import included) {floor:.2f} s = {peer_times[fastest] / floor:.2f}x '
                      f'faster than {fastest}: 3x needs ours at most '
                      f'{peer_times[fastest] / 3:.2f} s, the floor is '
                      f'{3 * floor / peer_times[fastest]:.2f} of that; ours is '
                      f'{ours / floor:.2f}x the floor', flush=True)
            if res.figures.get(f'e2e_{fmt}_actipy_read_s'):
                print(f'  {fmt} actipy\'s read alone (import actipy, pandas\' read, the time '
                      f'index): {res.figures[f"e2e_{fmt}_actipy_read_s"]:.2f} s of its '
                      f'{peer_times.get("actipy", float("nan")):.2f} s', flush=True)
        for tool, note in notes.items():
            for k in ('error_before_mg', 'error_after_mg'):
                if note.get(k) is not None:
                    res.figures[f'e2e_{fmt}_{tool}_{k}'] = note[k]
        print(f'  {fmt} best of {rounds}: ' + '; '.join(line), flush=True)


def main(argv=None):
    """Run the bench; return the exit status."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--rows', type=int, default=4_320_000)
    ap.add_argument('--days', type=float, default=7.0)
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--no-peers', action='store_true')
    ap.add_argument('--no-e2e', action='store_true')
    ap.add_argument('--no-csv', action='store_true')
    ap.add_argument('--no-results', action='store_true')
    ap.add_argument('--formats', default='csv,parquet',
                    help='end to end on these inputs (csv, parquet; default both)')
    args = ap.parse_args(argv)
    if args.no_results:
        os.environ['ACCEL_SELFCAL_RESULTS_DIR'] = '-'
    formats = tuple(f.strip() for f in args.formats.split(','))
    # one result file per part run alone (a full run: bench_devices); the Parquet end to
    # end alone (minutes) and the CSV.gz one alone (hours at 7 days) have their own
    e2e = {('parquet',): 'bench_devices_e2e_parquet', ('csv',): 'bench_devices_e2e_csv'}.get(
        formats, 'bench_devices_e2e')
    name = 'bench_devices_csv' if args.no_e2e else e2e if args.no_csv else 'bench_devices'
    with Results(name) as res, tempfile.TemporaryDirectory(
            prefix='accel_selfcal_bench_devices_') as tmp:
        tmp = pathlib.Path(tmp)
        if not args.no_csv:
            csv_read(res, tmp, args.rows, args.rounds)
        if not args.no_e2e:
            end_to_end(res, tmp, args.days, args.rounds, not args.no_peers, formats)
    return 0


if __name__ == '__main__':
    sys.exit(main())
