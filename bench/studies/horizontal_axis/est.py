"""Oracle-aided per-sample quantised-likelihood fit of the near-horizontal axis's offset.

All else true (temperature-true offsets/sensitivities per window, cross-axis matrix, sensor
noise). Per still window: counts histogram per axis; model round(mu + N(0, sig^2)) with
mu = o(T) + e*s_y*y + s(T)*(C u), u unit (nuisance, profiled out by Fisher scoring), sig from
the sensor noise plus the window's within-window motion ('oracle' = from truth, 'data' =
from the counts' sample variance minus 1/12 (Sheppard), floored at the sensor noise).
Profile log-likelihood over e on a grid, argmax.

Run: PYTHONPATH=.:bench .venv/bin/python bench/studies/horizontal_axis/est.py SCEN [dither]
Writes /tmp/hbound/est_<scen>_<dither>.json
"""
import json
import math
import os
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
import bench_gravity as bg  # noqa: E402
import bound  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.sim.scenarios import oracle_g, sensor_params, simulate, temperature_c  # noqa

W = bg.W
SQ2 = math.sqrt(2.0)
SPAN = 3  # histogram bins c-SPAN..c+SPAN around each window's median count


def erfc(x):
    """Numerical Recipes erfcc (fractional error < 1.2e-7), vectorised."""
    z = np.abs(x)
    t = 1.0 / (1.0 + 0.5 * z)
    r = t * np.exp(-z * z - 1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (
        0.09678418 + t * (-0.18628806 + t * (0.27886807 + t * (-1.13520398 + t * (
            1.48851587 + t * (-0.82215223 + t * 0.17087277)))))))))
    return np.where(x >= 0, r, 2.0 - r)


def qup(x):
    return 0.5 * erfc(x / SQ2)


def phi(x):
    return np.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)


def cell_terms(mu, sig, ks):
    """log P_k, dlogP/dmu for bins ks (..., B) given mu, sig (..., 1)."""
    a = (ks - 0.5 - mu) / sig
    b = (ks + 0.5 - mu) / sig
    p = np.where(a > 0, qup(a) - qup(b), np.where(b < 0, qup(-b) - qup(-a),
                                                   1.0 - qup(b) - qup(-a)))
    p = np.maximum(p, 1e-300)
    dp = (phi(a) - phi(b)) / sig
    return np.log(p), dp / p


def prepare(rec, dither):
    params = sensor_params(rec)
    temp = temperature_c(rec)
    tm = float(np.mean(temp))
    off, sens = params.offset_at([tm])[0], params.sensitivity_at([tm])[0]
    idx, vec = bound.windows(rec, CalibrationMap(off, sens))
    reach = np.abs(CalibrationMap(off, sens).apply(vec)).max(axis=0)
    axis = int(np.argmin(reach))
    if reach[axis] >= 0.5:
        return None
    samp = idx[:, None] * W + np.arange(W)[None, :]
    raw = np.asarray(rec.raw, float)[samp]                       # (K, W, 3)
    maxrange = int(os.environ.get('MAXRANGE', '99'))             # data-observable trim
    keep = (raw.max(axis=1) - raw.min(axis=1)).max(axis=1) <= maxrange
    idx, vec, samp, raw = idx[keep], vec[keep], samp[keep], raw[keep]
    wt = temp[samp].mean(axis=1)
    o, s = params.offset_at(wt), params.sensitivity_at(wt)      # (K, 3)
    c = np.median(raw, axis=1)                                   # (K, 3)
    ks = c[:, :, None] + np.arange(-SPAN, SPAN + 1)[None, None, :]   # (K, 3, B)
    n = (raw[:, :, :, None] == ks[:, None, :, :]).sum(axis=1).astype(float)  # (K, 3, B)
    C = params.cross_axis
    if dither == 'oracle':
        mixed = rec.truth_g[samp] @ C.T
        tau2 = mixed.var(axis=1)
        sig = s * np.sqrt(params.noise_g ** 2 + tau2)
    elif dither.startswith('const'):
        tau = float(dither[5:] or 2.5) / 1000.0   # e.g. const2.5: fixed 2.5 mg motion rms
        sig = s * np.sqrt(params.noise_g ** 2 + tau ** 2)
    else:
        var = raw.var(axis=1, ddof=1) - 1.0 / 12.0
        sig = np.sqrt(np.maximum(var, (params.noise_g * s) ** 2))
    return dict(axis=axis, ks=ks, n=n, o=o, s=s, sig=sig, C=C, vec=vec, idx=idx)


def profile(d, e, u0, iters=8):
    """Return (max over u of window log-lik (K,), u) at offset error e (g)."""
    axis, ks, n, o, s, sig, C = (d[k] for k in ('axis', 'ks', 'n', 'o', 's', 'sig', 'C'))
    ey = np.zeros(3)
    ey[axis] = 1.0
    base = o + e * s * ey
    u = u0.copy()
    sg = sig[:, :, None]
    ll = None
    step = 1.0
    for it in range(iters + 1):
        mu = base + s * (u @ C.T)
        lp, sc = cell_terms(mu[:, :, None], sg, ks)
        ll_new = (n * lp).sum(axis=(1, 2))
        if ll is not None:
            worse = ll_new < ll - 1e-9
            if np.any(worse):     # reject the step for those windows
                u[worse] = u_old[worse]
                mu = base + s * (u @ C.T)
                lp, sc = cell_terms(mu[:, :, None], sg, ks)
                ll_new = (n * lp).sum(axis=(1, 2))
        ll = ll_new
        if it == iters:
            break
        g = (n * sc).sum(axis=2)                                 # dl/dmu (K, 3)
        D = (n * sc * sc).sum(axis=2) + 1e-6                     # (K, 3) empirical info
        t1 = np.cross(u, np.array([0.0, 0.0, 1.0]))
        bad = np.linalg.norm(t1, axis=1) < 0.3
        t1[bad] = np.cross(u[bad], np.array([1.0, 0.0, 0.0]))
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        t2 = np.cross(u, t1)
        G1, G2 = s * (t1 @ C.T), s * (t2 @ C.T)                  # dmu/dalpha (K, 3)
        g1, g2 = (g * G1).sum(1), (g * G2).sum(1)
        M11 = (G1 * D * G1).sum(1) + 1e-3
        M22 = (G2 * D * G2).sum(1) + 1e-3
        M12 = (G1 * D * G2).sum(1)
        det = M11 * M22 - M12 ** 2
        da = (M22 * g1 - M12 * g2) / det
        db = (M11 * g2 - M12 * g1) / det
        lim = 0.01  # rad per step
        sc_ = np.minimum(1.0, lim / np.maximum(np.hypot(da, db), 1e-12))
        u_old = u.copy()
        u = u + step * sc_[:, None] * (da[:, None] * t1 + db[:, None] * t2)
        u /= np.linalg.norm(u, axis=1, keepdims=True)
    return ll, u


def start_u(d, e):
    ey = np.zeros(3)
    ey[d['axis']] = 1.0
    a = ((d['vec'] - d['o'] - e * d['s'] * ey) / d['s']) @ np.linalg.inv(d['C']).T
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def fit(d, half=0.15, step=0.003):
    grid = np.arange(-half, half + step / 2, step)
    tot = np.array([profile(d, e, start_u(d, e), iters=6)[0].sum() for e in grid])
    k = int(np.argmax(tot))
    fine = np.arange(grid[k] - step, grid[k] + step + 1e-9, 0.0005)
    tf = np.array([profile(d, e, start_u(d, e), iters=10)[0].sum() for e in fine])
    return float(fine[int(np.argmax(tf))]), grid, tot


def run(scen, seed, dither):
    rec = simulate(scen, seed=seed, duration=bg.SCENARIOS[scen])
    truth = rec.truth_g
    floor = bg.mae(oracle_g(rec), truth)
    d = prepare(rec, dither)
    if d is None:
        return None
    axis = d['axis']
    e_hat, grid, tot = fit(d)
    g = oracle_g(rec)
    ratio_T = float(np.abs(g[:, axis] - e_hat - truth[:, axis]).mean() / floor[axis])
    params = sensor_params(rec)
    tm = float(np.mean(temperature_c(rec)))
    off, sens = params.offset_at([tm])[0], params.sensitivity_at([tm])[0]
    o = off.copy()
    o[axis] += e_hat * sens[axis]
    ratio_c = float(bg.mae(CalibrationMap(o, sens).apply(rec.raw), truth)[axis] / floor[axis])
    # curvature of the profile log-lik (observed information) at the peak
    k = int(np.argmax(tot))
    curv = None
    if 0 < k < len(tot) - 1:
        h = grid[1] - grid[0]
        c2 = (tot[k + 1] - 2 * tot[k] + tot[k - 1]) / h ** 2
        curv = 1000 / math.sqrt(-c2) if c2 < 0 else None
    return {'seed': seed, 'axis': axis, 'e_hat_mg': 1000 * e_hat, 'ratio_Tmap': ratio_T,
            'ratio_constmap': ratio_c, 'obs_sd_mg': curv}


def main():
    scen = sys.argv[1]
    dither = sys.argv[2] if len(sys.argv) > 2 else 'oracle'
    seeds = [int(v) for v in sys.argv[3].split(',')] if len(sys.argv) > 3 else range(1, 21)
    rows = []
    for seed in seeds:
        r = run(scen, seed, dither)
        if r is None:
            continue
        rows.append(r)
        print(scen, dither, r, flush=True)
    pathlib.Path(os.environ.get('HBOUND_OUT', '/tmp/hbound') + f'/est_{scen}_{dither}' + (f"_r{os.environ['MAXRANGE']}" if 'MAXRANGE' in os.environ else '') + '.json').write_text(json.dumps(rows, indent=1))
    for key in ('ratio_Tmap', 'ratio_constmap'):
        v = np.array([r[key] for r in rows])
        print(f'== {scen} {dither} {key}: median {np.median(v):.2f} worst {np.max(v):.2f} '
              f'(n={len(v)})')
    v = np.abs([r['e_hat_mg'] for r in rows])
    print(f'== |e_hat| mg median {np.median(v):.1f} worst {np.max(v):.1f}')


if __name__ == '__main__':
    main()
