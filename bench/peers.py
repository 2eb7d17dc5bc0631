"""The field's calibrators beside ours on identical input (issue 27), in a venv of their own.

``run_peers(jobs)`` runs, in the anchors' venv (bench/anchors.py makes it; scipy comes
with skdh there, so the package needs no scipy), for each job:

- ``sphere6``: the prior-free textbook fit. The still windows are the same ones ours is
  given (the package's detector, plain window means, passed in); 6 parameters (per-axis
  offset and scale) by ``scipy.optimize.least_squares`` on ``|g| - 1``, started at the
  prior's map (a start, not a prior). Windows whose norm is outside 0.5-1.5 g under the
  start are left out, then judged again under the fit (one refit), as ours does.
- ``sphere9``: the same with three symmetric cross-axis terms (Frosio et al. 2009's
  9-parameter model; a 12-parameter full matrix is not identifiable from norms, its
  rotation is free): ``g' = (I + X)(g * scale + offset)``, X symmetric, zero diagonal.
- ``skdh`` (scikit-digital-health ``CalibrateAccelerometer``), ``actipy``
  (``processing.calibrate_gravity``) and ``ggir`` (a port of GGIR's ``g.calibrate``,
  van Hees et al. 2014; R's GGIR is not a Debian package, see :func:`ggir_calibrate`),
  each on the job's samples in g (the raw counts under the prior's map), with their own
  still-window detection, **as shipped** (defaults; a refusal keeps the prior) and
  **forced** (:data:`FORCED_LADDER`: coverage, minimum-hours and acceptance checks off;
  then fewer still windows allowed; then the still SD criterion x2, x4, x8; the
  first step that answers is used and reported).

Every answer is ``g' = M (g * scale + offset)`` on the job's g (``M`` is the identity but
for ``sphere9``). Usage: ``python bench/peers.py`` makes the venv and prints its python.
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

TEXTBOOK = ('sphere6', 'sphere9')
TOOLS = ('skdh', 'actipy', 'ggir')
#: Forced: each step relaxes more, the first that gives an answer is used.
#: ``min_windows`` None keeps the tool's own minimum; ``sd`` multiplies its still SD limit.
FORCED_LADDER = ({'min_windows': None, 'sd': 1.0}, {'min_windows': 2, 'sd': 1.0},
                 {'min_windows': 2, 'sd': 2.0}, {'min_windows': 2, 'sd': 4.0},
                 {'min_windows': 2, 'sd': 8.0})
#: Norm band (g) of a usable still window, as in the package (core/windows.py NORM_BAND_G).
BAND_G = (0.5, 1.5)


def run_peers(jobs, timeout_s=7200):
    """Run every peer on every job in the anchors' venv; return one result dict per job.

    Each job: ``raw`` (N, 3) raw samples, ``offset`` / ``sensitivity`` (3,) the prior's map
    (g = (raw - offset) / sensitivity), ``rate`` (Hz), ``windows`` (M, 3) the still-window
    means in raw units (the textbook fits' input), ``stop`` (fit on raw[:stop]; None: all).
    Result per job: ``{peer: {'shipped': answer, 'forced': answer}}`` (textbook fits have
    ``forced`` only: they have no checks to relax), an answer ``{'status': 'ok' |
    'refused' | 'error', 'scale', 'offset', 'matrix', 'step', 'reason', 'windows'}``.
    """
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
    from anchors import ensure_venv
    python = ensure_venv()
    with tempfile.TemporaryDirectory(prefix='accel_selfcal_peers_') as tmp:
        src = pathlib.Path(tmp) / 'jobs.npz'
        dst = pathlib.Path(tmp) / 'out.json'
        arrays, meta = {}, []
        raws = {}
        for k, job in enumerate(jobs):
            key = id(job['raw'])
            if key not in raws:  # a recording shared by several jobs is written once
                raws[key] = f'raw{len(raws)}'
                arrays[raws[key]] = np.asarray(job['raw'])
            arrays[f'win{k}'] = np.asarray(job['windows'], dtype=float).reshape(-1, 3)
            meta.append({'raw': raws[key], 'offset': np.asarray(job['offset'], float).tolist(),
                         'sensitivity': np.asarray(job['sensitivity'], float).tolist(),
                         'rate': float(job['rate']), 'stop': job.get('stop')})
        np.savez(src, **arrays)
        (pathlib.Path(tmp) / 'jobs.json').write_text(json.dumps(meta))
        proc = subprocess.run([python, __file__, '--worker', tmp], capture_output=True,
                              text=True, timeout=timeout_s,
                              env=dict(os.environ, OPENBLAS_NUM_THREADS='1'))
        if proc.returncode != 0 or not dst.exists():
            reason = (proc.stderr.strip().splitlines() or ['no output'])[-1]
            raise RuntimeError(f'peers worker failed: {reason}')
        return json.loads(dst.read_text())


def apply_answer(answer, g):
    """Return ``g`` (N, 3, in g under the prior) under a peer's answer, or None (refused)."""
    if answer is None or answer.get('status') != 'ok':
        return None
    out = np.asarray(g) * np.asarray(answer['scale']) + np.asarray(answer['offset'])
    matrix = answer.get('matrix')
    return out if matrix is None else out @ np.asarray(matrix).T


# -- the worker (runs inside the anchors' venv: numpy, scipy, skdh, actipy) -----------------
def _ok(scale, offset, matrix=None, **extra):
    out = {'status': 'ok', 'scale': [float(v) for v in scale],
           'offset': [float(v) for v in offset]}
    if matrix is not None:
        out['matrix'] = np.asarray(matrix, float).tolist()
    out.update(extra)
    return out


def _refused(reason, **extra):
    return dict({'status': 'refused', 'reason': str(reason)[:240]}, **extra)


def _cross(x):
    return np.array([[0.0, x[0], x[1]], [x[0], 0.0, x[2]], [x[1], x[2], 0.0]])


def sphere_fit(win_g, cross=False):
    """Fit the textbook least-squares sphere to still-window vectors in g (6 or 9 values)."""
    from scipy.optimize import least_squares
    n_par = 9 if cross else 6

    def model(p, v):
        out = v * p[3:6] + p[:3]
        return out @ (np.eye(3) + _cross(p[6:9])).T if cross else out

    def resid(p, v):
        return np.linalg.norm(model(p, v), axis=1) - 1.0

    p = np.zeros(n_par)
    p[3:6] = 1.0
    norm = np.linalg.norm(win_g, axis=1)
    keep = (norm > BAND_G[0]) & (norm < BAND_G[1])
    for _ in range(2):  # fit, then the band judged under the fit, one refit
        if keep.sum() < n_par:
            return _refused(f'{int(keep.sum())} still windows in the band, fewer than '
                            f'{n_par} parameters', windows=int(keep.sum()))
        p = least_squares(resid, p, args=(win_g[keep],), method='lm').x
        again = np.linalg.norm(model(p, win_g), axis=1)
        again = (again > BAND_G[0]) & (again < BAND_G[1])
        if np.array_equal(again, keep):
            break
        keep = again
    return _ok(p[3:6], p[:3], np.eye(3) + _cross(p[6:9]) if cross else None,
               windows=int(keep.sum()))


def ggir_calibrate(acc, rate, forced=None, minloadcrit=168.0, spherecrit=0.3,
                   sdcriter=0.013):
    """Calibrate as GGIR's ``g.calibrate`` does (a port of its R/g.calibrate.R).

    No temperature column (none of the inputs has one). As in GGIR: 10 s epochs (mean and
    sample SD per axis) over whole hours only (GGIR reads hour blocks; what is left after the
    last whole hour is never used); exact duplicate epochs dropped (3 of the 6 statistics equal
    to the next epoch's, GGIR's rule); more than ``minloadcrit - 21`` epochs needed (GGIR
    compares the epoch count with the hours setting); still = SD < 13 mg on every axis and
    |mean| < 2 g; at least 10 still epochs; every axis below -0.3 g and above +0.3 g somewhere;
    then Zhou Fang's iteratively reweighted closest-point fit (per axis weighted least squares,
    weights min(1 / distance, 100), up to 1000 iterations, tol 1e-10). GGIR's QC text says
    "recalibration done" only with error < 10 mg, lower than before and more than
    ``minloadcrit`` hours (168 h, GGIR 3.x); otherwise "possibly not good enough", but
    g.calibrate returns the fitted coefficients in both cases and they are what this port
    answers (``qc`` says which). Forced (``forced`` a :data:`FORCED_LADDER` step): every whole
    10 s epoch used, no data-length or sphere check, ``min_windows`` / ``sd`` as the step says.
    """
    n = int(round(rate * 10.0))
    if forced:
        usable = acc.shape[0] // n * n
    else:  # whole hours, then whole epochs
        usable = int(acc.shape[0] // (rate * 3600.0) * round(rate * 3600.0)) // n * n
    if usable < n:
        return _refused('recalibration not done because not enough data in the file '
                        '(GGIR uses whole hours)', qc='not enough data')
    ep = acc[:usable].reshape(-1, n, 3)
    feats = np.concatenate([ep.mean(axis=1), ep.std(axis=1, ddof=1)], axis=1)
    same = (feats[:-1] == feats[1:]).sum(axis=1) == 3
    feats = np.concatenate([feats[:-1][~same], feats[-1:]])
    if not forced and feats.shape[0] <= minloadcrit - 21:
        return _refused('recalibration not done because not enough data in the file',
                        qc='not enough data')
    nhours = feats.shape[0] * 10.0 / 3600.0
    feats = feats[1:]
    sd_lim = sdcriter * (forced['sd'] if forced else 1.0)
    still = np.all(feats[:, 3:] < sd_lim, axis=1) & np.all(np.abs(feats[:, :3]) < 2, axis=1)
    need = 10 if not forced or forced['min_windows'] is None else forced['min_windows']
    if still.sum() < max(need, 2):
        return _refused('recalibration not done because no non-movement data available '
                        f'({int(still.sum())} still epochs)', windows=int(still.sum()))
    x = feats[still, :3]
    err_start = round(float(np.mean(np.abs(np.linalg.norm(x, axis=1) - 1))), 5)
    if not forced and not np.all((x.min(axis=0) < -spherecrit) & (x.max(axis=0) > spherecrit)):
        return _refused('recalibration not done because not enough points on all sides of '
                        'the sphere', windows=int(x.shape[0]))
    offset, scale = np.zeros(3), np.ones(3)
    weights = np.ones(x.shape[0])
    res = [np.inf]
    for _ in range(1000):
        curr = (x + offset) * scale
        closest = curr / np.linalg.norm(curr, axis=1, keepdims=True)
        offch, scch = np.zeros(3), np.ones(3)
        sw = np.sqrt(weights)
        for k in range(3):
            design = np.stack([np.ones(x.shape[0]), curr[:, k]], axis=1)
            coef = np.linalg.lstsq(design * sw[:, None], closest[:, k] * sw, rcond=None)[0]
            offch[k], scch[k] = coef
            curr[:, k] = design @ coef
        offset = offset + offch / (scale * scch)
        scale = scale * scch
        res.append(3 * np.mean(weights[:, None] * (curr - closest) ** 2 / weights.sum()))
        weights = np.minimum(1 / np.linalg.norm(curr - closest, axis=1), 1 / 0.01)
        if abs(res[-1] - res[-2]) < 1e-10:
            break
    err_end = round(float(np.mean(np.abs(np.linalg.norm((x + offset) * scale, axis=1) - 1))),
                    5)
    if err_end < err_start and err_end < 0.01 and nhours > minloadcrit:
        qc = 'recalibration done, no problems detected'
    elif err_end > err_start:
        qc = 'recalibration not done because recalibration does not decrease error'
    else:
        qc = 'recalibration attempted with all available data, but possibly not good enough'
    # GGIR's form (acc + offset) * scale, here scale and offset * scale
    return _ok(scale, offset * scale, windows=int(x.shape[0]), qc=qc,
               error_before_mg=1000 * err_start, error_after_mg=1000 * err_end)


def skdh_calibrate(acc, rate, forced=None):
    """Run scikit-digital-health's ``CalibrateAccelerometer``: defaults, or forced.

    Forced: ``min_hours`` set (on the instance: its constructor rounds up to 12 h) just
    under the data's length, ``sphere_crit`` -10 (the coverage test always passes); its
    own result's offset and scale are used even when it calls the calibration invalid (it
    returns them with a warning); ``sd_criteria`` times the step's ``sd``. skdh itself
    needs 2 still windows at least.
    """
    from skdh.preprocessing import CalibrateAccelerometer
    t = np.arange(acc.shape[0]) / rate + 1.7e9
    if forced:
        proc = CalibrateAccelerometer(sphere_crit=-10.0, sd_criteria=0.013 * forced['sd'])
        proc.min_hours = acc.shape[0] / rate / 3600.0 * 0.999
    else:
        proc = CalibrateAccelerometer()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        res = proc.predict(time=t, accel=acc, fs=rate, apply=False)
    notes = [str(w.message) for w in caught if 'skdh' in str(w.filename) or
             'calibrat' in str(w.message).lower() or 'hours' in str(w.message)]
    if not res or 'offset' not in res:
        return _refused(notes[-1] if notes else 'no result')
    scale = np.asarray(res['scale'], float)
    offset = np.asarray(res['offset'], float)
    invalid = any('not done' in m or 'No Calibration' in m for m in notes)
    if not forced and invalid:
        return _refused(notes[-1])
    if np.allclose(scale, 1) and np.allclose(offset, 0) and invalid:
        # its fit never ran (fewer than 2 still windows): nothing to force
        return _refused(notes[-1] if notes else 'no still windows')
    return _ok(scale, offset * scale, note=(notes[-1] if invalid else 'valid')[:200])


def _capture_locals(func, names):
    """Return a dict and a profiler that fills it with ``func``'s ``names`` as it returns."""
    box = {}
    code = func.__code__

    def prof(frame, event, arg):
        if event == 'return' and frame.f_code is code:
            box.update({k: np.copy(frame.f_locals[k]) for k in names if k in frame.f_locals})
    return box, prof


def actipy_calibrate(acc, rate, forced=None):
    """Run actipy's ``processing.calibrate_gravity``: defaults, or forced.

    Forced: ``calib_cube`` -10 (the cube test always passes), ``calib_min_samples`` and
    ``stdtol`` as the step says; when it still rejects the fit (error >= 10 mg, its fixed
    limit), the best coefficients of its own iterations are read from its frame as it
    returns (``best_intercept``, ``best_slope``).
    """
    import pandas as pd
    from actipy import processing
    index = pd.date_range('2024-01-01', periods=acc.shape[0],
                          freq=pd.Timedelta(seconds=1.0 / rate))
    frame = pd.DataFrame(acc, columns=['x', 'y', 'z'], index=index)
    kwargs = {}
    if forced:
        kwargs = {'calib_cube': -10.0, 'stdtol': 0.015 * forced['sd']}
        if forced['min_windows'] is not None:
            kwargs['calib_min_samples'] = forced['min_windows']
    box, prof = _capture_locals(processing.calibrate_gravity,
                                ('best_intercept', 'best_slope', 'best_err'))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        if forced:
            sys.setprofile(prof)
        try:
            _, info = processing.calibrate_gravity(frame, **kwargs)
        finally:
            sys.setprofile(None)
    ok = int(info.get('CalibOK', 0)) == 1
    extra = {'windows': info.get('CalibNumSamples'),
             'error_before_mg': info.get('CalibErrorBefore(mg)'),
             'error_after_mg': info.get('CalibErrorAfter(mg)')}
    if ok:
        return _ok([info.get(f'Calib{a}Slope', 1.0) for a in 'xyz'],
                   [info.get(f'Calib{a}Intercept', 0.0) for a in 'xyz'], **extra)
    if forced and 'best_slope' in box and 'best_err' in box and box['best_err'] < 1e15:
        return _ok(box['best_slope'], box['best_intercept'], note='its error limit '
                   'overridden (best iterate read at return)', **extra)
    return _refused('sphere coverage (+-0.3 g cube), error >= 10 mg or fewer than '
                    f"{kwargs.get('calib_min_samples', 50)} still windows", **extra)


_TOOL_FN = {'skdh': skdh_calibrate, 'actipy': actipy_calibrate, 'ggir': ggir_calibrate}


def _forced(fn, acc, rate):
    last = None
    for step, rung in enumerate(FORCED_LADDER):
        last = fn(acc, rate, forced=rung)
        if last.get('status') == 'ok':
            last['step'] = step
            return last
    last['step'] = None
    return last


def _safe(fn, *args, **kwargs):
    t0 = time.perf_counter()
    try:
        out = fn(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - a crash of a peer is a finding, not ours
        out = {'status': 'error', 'reason': f'{type(exc).__name__}: {exc}'[:300]}
    out['seconds'] = time.perf_counter() - t0
    return out


def _worker(folder):
    import logging
    logging.disable(logging.CRITICAL)
    folder = pathlib.Path(folder)
    data = np.load(folder / 'jobs.npz')
    jobs = json.loads((folder / 'jobs.json').read_text())
    out = []
    for k, job in enumerate(jobs):
        raw = np.asarray(data[job['raw']], dtype=float)
        if job['stop'] is not None:
            raw = raw[:job['stop']]
        off, sens = np.asarray(job['offset']), np.asarray(job['sensitivity'])
        acc = (raw - off) / sens
        win = (np.asarray(data[f'win{k}'], dtype=float) - off) / sens
        res = {'sphere6': {'forced': _safe(sphere_fit, win)},
               'sphere9': {'forced': _safe(sphere_fit, win, cross=True)}}
        for tool, fn in _TOOL_FN.items():
            res[tool] = {'shipped': _safe(fn, acc, job['rate']),
                         'forced': _safe(_forced, fn, acc, job['rate'])}
        out.append(res)
    (folder / 'out.json').write_text(json.dumps(out))


if __name__ == '__main__':
    if len(sys.argv) >= 3 and sys.argv[1] == '--worker':
        _worker(sys.argv[2])
    else:
        sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
        from anchors import ensure_venv
        print(ensure_venv())
