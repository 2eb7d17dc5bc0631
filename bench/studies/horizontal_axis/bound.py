"""Cramer-Rao-type bounds on the near-horizontal (y) offset with all else known.

Run: PYTHONPATH=.:bench .venv/bin/python bench/studies/horizontal_axis/bound.py [scen ...]
Writes /tmp/hbound/bound_<scenario>.json (per seed rows) and prints medians.
"""
import json
import os
import math
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
import bench_gravity as bg  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.windows import scan_windows, _verdicts, still_vectors  # noqa: E402
from accel_selfcal.sim.scenarios import oracle_g, sensor_params, simulate, temperature_c  # noqa

W, S = bg.W, bg.S
OUT = pathlib.Path(os.environ.get('HBOUND_OUT', '/tmp/hbound'))
_erfc = np.vectorize(math.erfc, otypes=[float])


def q_upper(x):
    """P(Z > x)."""
    return 0.5 * _erfc(x / math.sqrt(2.0))


def phi(x):
    return np.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)


def jq(mu, sig):
    """Fisher information about mu (1/count^2) of one sample round(mu + N(0, sig^2))."""
    mu = np.asarray(mu, float)
    sig = np.asarray(sig, float)
    c = np.round(mu)
    total = np.zeros(mu.shape)
    for dk in range(-5, 6):
        k = c + dk
        a = (k - 0.5 - mu) / sig
        b = (k + 0.5 - mu) / sig
        # P = Phi(b) - Phi(a) computed stably
        p = np.where(a > 0, q_upper(a) - q_upper(b),
                     np.where(b < 0, q_upper(-b) - q_upper(-a), 1 - q_upper(b) - q_upper(-a)))
        dp = (phi(a) - phi(b)) / sig
        ok = p > 1e-300
        total += np.where(ok, dp * dp / np.where(ok, p, 1.0), 0.0)
    return total


def windows(rec, cal):
    """Return (window indices, robust vectors) of the used still windows (as still_vectors)."""
    scale = float(np.mean(np.abs(cal.sensitivity)))
    scan = scan_windows(rec.raw, W, 'midmean', scale, 0.06)
    passive = ~_verdicts(scan.deviation, scan.m, S)
    keep = passive[scan.index]
    idx, vec = scan.index[keep], scan.vectors[keep]
    norm = np.linalg.norm(cal.apply(vec), axis=1)
    band = (norm > 0.5) & (norm < 1.5)
    return idx[band], vec[band]


def mae_curve(d, grid):
    """Mean |d - e| for each e of grid."""
    d = np.sort(d)
    cs = np.concatenate([[0.0], np.cumsum(d)])
    n = d.size
    k = np.searchsorted(d, grid)
    return ((grid * k - cs[k]) + (cs[n] - cs[k] - grid * (n - k))) / n


def trimmed_grid(vec, off, sens, uncross, axis, temp_off=None):
    grid = np.arange(-0.15, 0.15 + 0.0005, 0.001)
    cost = []
    base = off if temp_off is None else temp_off
    for d in grid:
        o = base.copy()
        o[..., axis] += d * sens[..., axis]
        r = np.linalg.norm(((vec - o) / sens) @ uncross, axis=1) - 1.0
        cost.append(float(np.sum(np.minimum(r * r, 0.03 ** 2))))
    return grid[int(np.argmin(cost))]


def run(scenario, seed, duration):
    rec = simulate(scenario, seed=seed, duration=duration)
    truth = rec.truth_g
    floor = bg.mae(oracle_g(rec), truth)
    params = sensor_params(rec)
    temp = temperature_c(rec)
    tm = float(np.mean(temp))
    off, sens = params.offset_at([tm])[0], params.sensitivity_at([tm])[0]
    cal = CalibrationMap(off, sens)
    idx, vec = windows(rec, cal)
    assert np.allclose(vec, still_vectors(rec.raw, W, S, cal))
    if vec.shape[0] == 0:
        return None
    reach = np.abs(cal.apply(vec)).max(axis=0)
    axis = int(np.argmin(reach))
    if reach[axis] >= 0.5:
        return None
    C = params.cross_axis
    uncross = np.linalg.inv(C).T
    raw = np.asarray(rec.raw, float)
    # output error curve of the mean-temperature map with offset error e (g) on axis
    d = cal.apply(raw)[:, axis] - truth[:, axis]
    grid = np.arange(-0.2, 0.2 + 1e-9, 0.0005)
    f = mae_curve(d, grid) / floor[axis]
    f0 = float(np.interp(0.0, grid, f))
    fT = mae_curve(oracle_g(rec)[:, axis] - truth[:, axis], grid) / floor[axis]
    # the bench's trimmed fit (reproduced) and its ratio
    e_hb = trimmed_grid(vec, off, sens, uncross, axis)
    hb = bg.horizontal_bound(rec, floor)
    # with the temperature-true map per window (removes temperature mismatch)
    wt = temp[idx * W + W // 2]
    off_w, sens_w = params.offset_at(wt), params.sensitivity_at(wt)
    e_hbT = trimmed_grid(vec, off_w, sens_w, uncross, axis, temp_off=off_w)
    # window level quantities (temperature-true map)
    a = ((vec - off_w) / sens_w) @ uncross          # calibrated g
    nrm = np.linalg.norm(a, axis=1)
    uhat = a / nrm[:, None]
    ey = np.zeros(3)
    ey[axis] = 1.0
    dr = -(uhat * (ey @ uncross)).sum(axis=1)        # d r / d e  (e in g)
    r0 = nrm - 1.0
    e_lin = float(-np.sum(dr * r0) / np.sum(dr * dr))
    # per-sample truth in windows
    samp = (idx[:, None] * W + np.arange(W)[None, :])            # (K, W)
    g = truth[samp]                                              # (K, W, 3)
    mixed = g @ C.T                                              # C @ truth
    gbar = mixed.mean(axis=1)
    gvar = mixed.var(axis=1)
    # --- V1: window norm, quantisation as uniform dither, plus the window's motion -------
    noise = params.noise_g
    sig_axis2 = (noise ** 2 + (1.0 / 12.0) / sens_w ** 2) / W                  # g^2
    tn = np.linalg.norm(g.mean(axis=1), axis=1) - 1.0            # true accel in the norm
    dyn2 = float(np.mean(tn ** 2))
    sig_r2 = (uhat ** 2 * sig_axis2).sum(axis=1)
    info_v1 = float(np.sum(dr ** 2 / sig_r2))
    info_v1d = float(np.sum(dr ** 2 / (sig_r2 + dyn2)))
    # --- V2: per-sample quantised Gaussian, in-window motion as Gaussian dither -----------
    mu = off_w + sens_w * gbar                                   # counts
    sig = sens_w * np.sqrt(noise ** 2 + gvar)                    # counts
    J = W * jq(mu, sig)                                          # (K, 3) info on mean count
    # nuisance direction: tangent basis of unit u (in C-mixed units: mu = o + s*(C u))
    u = gbar / np.linalg.norm(gbar, axis=1, keepdims=True)
    info_v2 = 0.0
    info_v2d = 0.0
    t1 = np.cross(u, np.array([0.0, 0.0, 1.0]))
    bad = np.linalg.norm(t1, axis=1) < 0.3
    t1[bad] = np.cross(u[bad], np.array([1.0, 0.0, 0.0]))
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(u, t1)
    # u here is already C-mixed direction of gravity: treat mixed vector on sphere (C ~ I,
    # a second-order difference); jacobian in counts
    ge = sens_w * ey                                             # d mu / d e
    G1, G2 = sens_w * t1, sens_w * t2
    for Dd, name in ((J, 'v2'), (1.0 / (1.0 / J + (sens_w ** 2) * dyn2 / 3.0), 'v2d')):
        Mee = (ge * Dd * ge).sum(1)
        M1e, M2e = (G1 * Dd * ge).sum(1), (G2 * Dd * ge).sum(1)
        M11, M22, M12 = (G1 * Dd * G1).sum(1), (G2 * Dd * G2).sum(1), (G1 * Dd * G2).sum(1)
        det = M11 * M22 - M12 ** 2
        schur = Mee - (M22 * M1e ** 2 - 2 * M12 * M1e * M2e + M11 * M2e ** 2) / det
        if name == 'v2':
            info_v2 = float(np.sum(schur))
        else:
            info_v2d = float(np.sum(schur))

    def expected_ratio(sd):
        w = np.exp(-0.5 * (grid / sd) ** 2)
        return float(np.sum(w * fT) / np.sum(w))

    row = {'seed': seed, 'axis': axis, 'windows': int(vec.shape[0]),
           'floor_axis_mg': 1000 * float(floor[axis]), 'f0': f0, 'fmin': float(f.min()),
           'e_best_mg': 1000 * float(grid[np.argmin(f)]),
           'hb_ratio': float(hb[1][axis]), 'e_hb_mg': 1000 * float(e_hb),
           'f_e_hb': float(np.interp(e_hb, grid, f)),
           'e_hbT_mg': 1000 * float(e_hbT), 'f_e_hbT': float(np.interp(e_hbT, grid, f)),
           'e_lin_mg': 1000 * e_lin, 'f_e_lin': float(np.interp(e_lin, grid, f)),
           'rms_ay': float(np.sqrt(np.mean(dr ** 2))), 'dyn_rms_mg': 1000 * math.sqrt(dyn2),
           'r0_sd_mg': 1000 * float(np.std(r0)),
           'win_noise_mg': 1000 * float(np.sqrt(np.median(sig_r2)))}
    for key, info in (('v1', info_v1), ('v1d', info_v1d), ('v2', info_v2), ('v2d', info_v2d)):
        sd = 1.0 / math.sqrt(info)
        row[f'sd_{key}_mg'] = 1000 * sd
        row[f'ratio_{key}'] = expected_ratio(sd)
        row[f'ratio_{key}_at2sd'] = float(np.interp(2 * sd, grid, fT))
        row[f'eabs_{key}'] = sd * math.sqrt(2 / math.pi) / float(floor[axis])
    return row


def main():
    scen = sys.argv[1:] or ['showcase', 'shortwaist', 'drift']
    for s in scen:
        duration = bg.SCENARIOS[s]
        rows = []
        for seed in range(1, 21):
            r = run(s, seed, duration)
            if r is None:
                print(s, seed, 'no near-horizontal axis', flush=True)
                continue
            rows.append(r)
            print(s, seed, ' '.join(f'{k}={v:.3g}' if isinstance(v, float) else f'{k}={v}'
                                    for k, v in r.items()), flush=True)
        (OUT / f'bound_{s}.json').write_text(json.dumps(rows, indent=1))
        keys = [k for k in rows[0] if k not in ('seed', 'axis')]
        print(f'== {s}: {len(rows)} seeds; median | worst(max)')
        for k in keys:
            v = np.array([r[k] for r in rows])
            print(f'   {k:14s} {np.median(v):9.3f} | {np.max(v):9.3f}')


if __name__ == '__main__':
    main()
