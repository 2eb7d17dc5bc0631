"""The field's offline calibrators (actipy, wristpy, skdh), run in a venv of their own.

The package never depends on them. ``ensure_venv()`` makes
``/tmp/accel_selfcal_anchors_venv`` on first use (pip, a few minutes; set
``ACCEL_SELFCAL_ANCHORS_VENV`` to move it) and ``run_anchors()`` calls this same file there
as a worker in a subprocess: it gets still data in g, runs each tool with its defaults
(skdh's ``min_hours`` lowered to the data's length, or it never runs), and returns per
tool ``status`` (``ok``, ``refused`` or ``error``), the reason, the fitted map as
``calibrated = acc * scale + offset`` and the seconds the tool took (detection, fit and
apply); with ``repeats`` the tool is timed warm, best of N, inside the worker.

Usage: ``python bench/anchors.py`` makes the venv and prints its python.
"""
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np

VENV = pathlib.Path(os.environ.get('ACCEL_SELFCAL_ANCHORS_VENV',
                                   '/tmp/accel_selfcal_anchors_venv'))
PINS = ('actipy==3.8.3', 'wristpy==0.2.10', 'scikit-digital-health==0.17.18')
TOOLS = ('actipy', 'wristpy', 'skdh')


def ensure_venv(venv=VENV):
    """Return the anchors' python, creating the venv with the pinned tools if needed."""
    python = pathlib.Path(venv) / 'bin' / 'python'
    check = [str(python), '-c', 'import actipy, wristpy, skdh']
    if python.exists() and subprocess.run(check, capture_output=True).returncode == 0:
        return str(python)
    print(f'anchors: creating {venv} (pip install, a few minutes)', file=sys.stderr)
    subprocess.run([sys.executable, '-m', 'venv', str(venv)], check=True)
    subprocess.run([str(python), '-m', 'pip', 'install', '--quiet', *PINS], check=True)
    return str(python)


def run_anchors(acc_g, rate_hz, tools=TOOLS, timeout_s=1800, repeats=0):
    """Run the anchor tools on ``acc_g`` (N, 3) in g; return ``{tool: result dict}``.

    ``repeats=0``: one call per tool, ``seconds`` its time from the tool's import on.
    ``repeats=N``: timed warm inside the worker: the tool's modules imported and its input
    container (DataFrame, Measurement, time vector) built outside the clock, one warm-up
    call (``warmup_seconds``), then ``N`` calls (``runs_seconds``, ``best_seconds``; and
    ``best_cpu_seconds``, the process's CPU time, which a loaded machine inflates less).
    """
    python = ensure_venv()
    with tempfile.TemporaryDirectory(prefix='accel_selfcal_anchors_') as tmp:
        src = pathlib.Path(tmp) / 'in.npz'
        dst = pathlib.Path(tmp) / 'out.json'
        np.savez(src, acc=np.asarray(acc_g, dtype=np.float64), rate=float(rate_hz))
        proc = subprocess.run([python, __file__, '--worker', str(src), str(dst),
                               f'--repeats={int(repeats)}', *tools],
                              capture_output=True, text=True, timeout=timeout_s)
        if proc.returncode != 0 or not dst.exists():
            reason = (proc.stderr.strip().splitlines() or ['no output'])[-1]
            return {tool: {'status': 'error', 'reason': reason} for tool in tools}
        return json.loads(dst.read_text())


# -- the worker (runs inside the anchors' venv) ---------------------------------------------
# Each tool is split in two: ``_prep_<tool>`` builds the tool's own input container from the
# (N, 3) float64 array in g (a DataFrame, a Measurement, a time vector; outside the clock)
# and ``_run_<tool>`` detects still windows, fits and applies (the timed part).
_MODULES = {'actipy': ('pandas', 'actipy.processing'),
            'wristpy': ('polars', 'wristpy.core.models', 'wristpy.processing.calibration'),
            'skdh': ('skdh.preprocessing',)}


def _prep_actipy(acc, rate):
    import pandas as pd
    index = pd.date_range('2024-01-01', periods=acc.shape[0], freq=pd.Timedelta(
        seconds=1.0 / rate))
    return pd.DataFrame(acc, columns=['x', 'y', 'z'], index=index)


def _run_actipy(frame):
    from actipy import processing
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        _, info = processing.calibrate_gravity(frame)
    ok = int(info.get('CalibOK', 0)) == 1
    out = {'status': 'ok' if ok else 'refused',
           'error_before_mg': info.get('CalibErrorBefore(mg)'),
           'error_after_mg': info.get('CalibErrorAfter(mg)'),
           'windows': info.get('CalibNumSamples')}
    if ok:
        out['scale'] = [float(info.get(f'Calib{a}Slope', 1.0)) for a in 'xyz']
        out['offset'] = [float(info.get(f'Calib{a}Intercept', 0.0)) for a in 'xyz']
    else:
        out['reason'] = ('sphere coverage (+-0.3 g cube) or error >= 10 mg or '
                         'too few still windows')
    return out


def _prep_wristpy(acc, rate):
    import polars as pl
    from wristpy.core import models
    start = np.datetime64('2024-01-01T00:00:00', 'ns')
    step = np.timedelta64(int(round(1e9 / rate)), 'ns')
    times = pl.Series('time', start + step * np.arange(acc.shape[0]))
    return acc, models.Measurement(measurements=acc, time=times)


def _run_wristpy(prep):
    from wristpy.core import exceptions
    from wristpy.processing import calibration
    acc, meas = prep
    cal = calibration.ConstrainedMinimizationCalibration()
    try:
        still = calibration._extract_no_motion(meas, cal.no_motion_threshold)
        lin = cal._closest_point_fit(still)
        _ = acc * lin.scale + lin.offset  # the apply step, timed like the others
    except (exceptions.CalibrationError, exceptions.NoMotionError) as exc:
        return {'status': 'refused', 'reason': f'{type(exc).__name__}: {exc}'}
    return {'status': 'ok', 'scale': [float(v) for v in lin.scale],
            'offset': [float(v) for v in lin.offset], 'windows': int(len(still))}


def _prep_skdh(acc, rate):
    return acc, rate, np.arange(acc.shape[0]) / rate + 1.7e9


def _run_skdh(prep):
    from skdh.preprocessing import CalibrateAccelerometer
    acc, rate, t = prep
    hours = acc.shape[0] / rate / 3600.0
    min_hours = max(min(72.0, hours * 0.999), 1e-3)
    proc = CalibrateAccelerometer(min_hours=min_hours)
    proc.min_hours = min_hours  # its constructor rounds up to a multiple of 12 h
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        res = proc.predict(time=t, accel=acc, fs=rate)  # its result holds the applied 'accel'
    notes = [str(w.message) for w in caught]
    refused = (not res or 'offset' not in res
               or any('not done' in n or 'No Calibration' in n for n in notes))
    if refused:
        return {'status': 'refused', 'reason': (notes[-1] if notes else 'no result')[:200],
                'min_hours': min_hours}
    scale = np.asarray(res['scale'], dtype=float)
    offset = np.asarray(res['offset'], dtype=float)
    return {'status': 'ok', 'scale': scale.tolist(), 'offset': (offset * scale).tolist(),
            'min_hours': min_hours}


_TOOLS = {'actipy': (_prep_actipy, _run_actipy), 'wristpy': (_prep_wristpy, _run_wristpy),
          'skdh': (_prep_skdh, _run_skdh)}


def _actipy(acc, rate):
    return _run_actipy(_prep_actipy(acc, rate))


def _wristpy(acc, rate):
    return _run_wristpy(_prep_wristpy(acc, rate))


def _skdh(acc, rate):
    return _run_skdh(_prep_skdh(acc, rate))


def _timed_warm(tool, acc, rate, repeats):
    """Import outside the clock, one warm-up call, then the best of ``repeats`` calls."""
    import importlib
    prep_fn, run_fn = _TOOLS[tool]
    t0 = time.perf_counter()
    for name in _MODULES[tool]:
        importlib.import_module(name)
    import_s = time.perf_counter() - t0
    prep = prep_fn(acc, rate)
    t0 = time.perf_counter()
    res = run_fn(prep)
    warmup_s = time.perf_counter() - t0
    runs, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run_fn(prep)
        runs.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    res.update(import_seconds=import_s, warmup_seconds=warmup_s, runs_seconds=runs,
               best_seconds=min(runs) if runs else warmup_s,
               best_cpu_seconds=min(cpu) if cpu else None)
    return res


def _worker(src, dst, tools, repeats=0):
    data = np.load(src)
    acc, rate = data['acc'], float(data['rate'])
    out = {}
    for tool in tools:
        t0 = time.perf_counter()
        try:
            if repeats:
                res = _timed_warm(tool, acc, rate, repeats)
            else:
                fn = {'actipy': _actipy, 'wristpy': _wristpy, 'skdh': _skdh}[tool]
                res = fn(acc, rate)
        except Exception as exc:  # noqa: BLE001 - a crash of a tool is a finding, not ours
            res = {'status': 'error', 'reason': f'{type(exc).__name__}: {exc}'[:300]}
        res['seconds'] = time.perf_counter() - t0
        res['samples'] = int(acc.shape[0])
        out[tool] = res
    pathlib.Path(dst).write_text(json.dumps(out))


def apply_result(result, acc_g):
    """Return ``acc_g`` under an anchor's fit, or None when the tool did not calibrate."""
    if result.get('status') != 'ok':
        return None
    return np.asarray(acc_g) * np.asarray(result['scale']) + np.asarray(result['offset'])


if __name__ == '__main__':
    if len(sys.argv) >= 4 and sys.argv[1] == '--worker':
        import logging
        logging.disable(logging.CRITICAL)
        args = sys.argv[4:]
        reps = [int(a.split('=', 1)[1]) for a in args if a.startswith('--repeats=')]
        _worker(sys.argv[2], sys.argv[3], [a for a in args if not a.startswith('--')],
                reps[0] if reps else 0)
    else:
        print(ensure_venv())
