"""The field's offline calibrators (actipy, wristpy, skdh), run in a venv of their own.

The package never depends on them. ``ensure_venv()`` makes
``/tmp/accel_selfcal_anchors_venv`` on first use (pip, a few minutes; set
``ACCEL_SELFCAL_ANCHORS_VENV`` to move it) and ``run_anchors()`` calls this same file there
as a worker in a subprocess: it gets still data in g, runs each tool with its defaults
(skdh's ``min_hours`` lowered to the data's length, or it never runs), and returns per
tool ``status`` (``ok``, ``refused`` or ``error``), the reason, the fitted map as
``calibrated = acc * scale + offset`` and the seconds the tool took (detection, fit and
apply).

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


def run_anchors(acc_g, rate_hz, tools=TOOLS, timeout_s=1800):
    """Run the anchor tools on ``acc_g`` (N, 3) in g; return ``{tool: result dict}``."""
    python = ensure_venv()
    with tempfile.TemporaryDirectory(prefix='accel_selfcal_anchors_') as tmp:
        src = pathlib.Path(tmp) / 'in.npz'
        dst = pathlib.Path(tmp) / 'out.json'
        np.savez(src, acc=np.asarray(acc_g, dtype=np.float64), rate=float(rate_hz))
        proc = subprocess.run([python, __file__, '--worker', str(src), str(dst), *tools],
                              capture_output=True, text=True, timeout=timeout_s)
        if proc.returncode != 0 or not dst.exists():
            reason = (proc.stderr.strip().splitlines() or ['no output'])[-1]
            return {tool: {'status': 'error', 'reason': reason} for tool in tools}
        return json.loads(dst.read_text())


# -- the worker (runs inside the anchors' venv) ---------------------------------------------
def _actipy(acc, rate):
    import pandas as pd
    from actipy import processing
    index = pd.date_range('2024-01-01', periods=acc.shape[0], freq=pd.Timedelta(
        seconds=1.0 / rate))
    frame = pd.DataFrame(acc, columns=['x', 'y', 'z'], index=index)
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


def _wristpy(acc, rate):
    import polars as pl
    from wristpy.core import exceptions, models
    from wristpy.processing import calibration
    start = np.datetime64('2024-01-01T00:00:00', 'ns')
    step = np.timedelta64(int(round(1e9 / rate)), 'ns')
    times = pl.Series('time', start + step * np.arange(acc.shape[0]))
    meas = models.Measurement(measurements=acc, time=times)
    cal = calibration.ConstrainedMinimizationCalibration()
    try:
        still = calibration._extract_no_motion(meas, cal.no_motion_threshold)
        lin = cal._closest_point_fit(still)
        _ = acc * lin.scale + lin.offset  # the apply step, timed like the others
    except (exceptions.CalibrationError, exceptions.NoMotionError) as exc:
        return {'status': 'refused', 'reason': f'{type(exc).__name__}: {exc}'}
    return {'status': 'ok', 'scale': [float(v) for v in lin.scale],
            'offset': [float(v) for v in lin.offset], 'windows': int(len(still))}


def _skdh(acc, rate):
    from skdh.preprocessing import CalibrateAccelerometer
    hours = acc.shape[0] / rate / 3600.0
    min_hours = max(min(72.0, hours * 0.999), 1e-3)
    proc = CalibrateAccelerometer(min_hours=min_hours)
    t = np.arange(acc.shape[0]) / rate + 1.7e9
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        res = proc.predict(time=t, accel=acc, fs=rate)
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


def _worker(src, dst, tools):
    data = np.load(src)
    acc, rate = data['acc'], float(data['rate'])
    out = {}
    for tool in tools:
        fn = {'actipy': _actipy, 'wristpy': _wristpy, 'skdh': _skdh}[tool]
        t0 = time.perf_counter()
        try:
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
        _worker(sys.argv[2], sys.argv[3], sys.argv[4:])
    else:
        print(ensure_venv())
