"""Joint 6-parameter fit from the datasheet-nominal prior: still windows +/- walking-bout means.

Bouts are found from data only: runs of >= MIN_RUN consecutive windows the paper's detector
calls active (W=40, s=1.2), one window trimmed at each end; each gives the mean of its raw
counts (gait dithers the 8-bit quantisation, so the mean is unbiased). Still windows: the
bench's still_vectors under the nominal map. Model: per-axis map a = (v - o) / s (cross-axis
ignored, or known with --cross), residual |a| - 1; Gauss-Newton with the datasheet prior,
Huber weights (3 sigma). sigma_still, sigma_bout in g.

Run: PYTHONPATH=.:bench .venv/bin/python bench/studies/horizontal_axis/\
        joint.py SCEN [--cross] [--sig-still 0.01] [--sig-bout 0.0015]
"""
import argparse
import json
import os

import numpy as np

import bench_gravity as bg
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity import still_vectors
from accel_selfcal.core.priors import datasheet_prior
from accel_selfcal.core.windows import passive_windows
from accel_selfcal.sim.scenarios import oracle_g, sensor_params, simulate

W, S = bg.W, bg.S
MIN_RUN = 10


def bouts(raw):
    passive, _ = passive_windows(raw, W, S)
    act = ~passive
    edges = np.flatnonzero(np.diff(np.r_[0, act.astype(int), 0]))
    out, lens = [], []
    for k0, k1 in zip(edges[::2], edges[1::2]):
        if k1 - k0 >= MIN_RUN:
            seg = raw[(k0 + 1) * W:(k1 - 1) * W]
            out.append(seg.mean(axis=0))
            lens.append(seg.shape[0])
    return np.asarray(out).reshape(-1, 3), lens


def fit(vs, sig, prior, unc):
    """Gauss-Newton over theta = (o, s) counts; vs list of (K,3) arrays, sig list of g."""
    o0, s0 = prior.mean.offset.astype(float), prior.mean.sensitivity.astype(float)
    th = np.concatenate([o0, s0])
    pstd = np.concatenate([prior.offset_std_g * s0, prior.gain_std * s0])
    v = np.vstack(vs)
    sd = np.concatenate([np.full(len(x), s) for x, s in zip(vs, sig)])

    def res(t):
        a = ((v - t[:3]) / t[3:]) @ unc
        return np.linalg.norm(a, axis=1) - 1.0

    for it in range(30):
        r = res(th)
        z = np.abs(r) / sd
        w = np.where(z > 3.0, 3.0 / np.maximum(z, 1e-12), 1.0)
        J = np.empty((r.size, 6))
        for k in range(6):
            dt = np.zeros(6)
            dt[k] = 1e-4 * max(abs(th[k]), 1.0)
            J[:, k] = (res(th + dt) - r) / dt[k]
        Wt = w / sd ** 2
        H = J.T @ (J * Wt[:, None]) + np.diag(1 / pstd ** 2)
        g = J.T @ (Wt * r) + (th - np.concatenate([o0, s0])) / pstd ** 2
        step = np.linalg.solve(H, g)
        th = th - step
        if np.max(np.abs(step)) < 1e-6:
            break
    cov = np.linalg.inv(H)
    return th, cov


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('scen')
    ap.add_argument('--cross', action='store_true', help='cross-axis matrix known (oracle)')
    ap.add_argument('--sig-still', type=float, default=0.01)
    ap.add_argument('--sig-bout', type=float, default=0.0015)
    ap.add_argument('--seeds', type=int, default=20)
    args = ap.parse_args()
    prior = datasheet_prior(4.0)
    nominal = CalibrationMap.nominal(4.0)
    rows = []
    for seed in range(1, args.seeds + 1):
        rec = simulate(args.scen, seed=seed, duration=bg.SCENARIOS[args.scen])
        raw = np.asarray(rec.raw, float)
        truth = rec.truth_g
        floor = bg.mae(oracle_g(rec), truth)
        params = sensor_params(rec)
        unc = np.linalg.inv(params.cross_axis).T if args.cross else np.eye(3)
        sv = still_vectors(rec.raw, W, S, nominal)
        bm, lens = bouts(raw)
        row = {'seed': seed, 'n_bouts': len(lens), 'bout_samples': int(sum(lens))}
        for name, vs, sig in (('still', [sv], [args.sig_still]),
                              ('still+bouts', [sv, bm], [args.sig_still, args.sig_bout]),
                              ('bouts', [bm], [args.sig_bout])):
            th, cov = fit(vs, sig, prior, unc)
            ratio = bg.mae(CalibrationMap(th[:3], th[3:]).apply(rec.raw), truth) / floor
            row[name] = ratio.tolist()
        rows.append(row)
        print(args.scen, seed, row['n_bouts'], row['bout_samples'],
              ' | '.join(f"{k} " + ' '.join(f'{v:.2f}' for v in row[k])
                         for k in ('still', 'still+bouts', 'bouts')), flush=True)
    tag = f"{args.scen}{'_cross' if args.cross else ''}_s{args.sig_still}_b{args.sig_bout}"
    json.dump(rows, open(os.environ.get('HBOUND_OUT', '/tmp/hbound') + f'/joint_{tag}.json', 'w'), indent=1)
    for k in ('still', 'still+bouts', 'bouts'):
        v = np.array([r[k] for r in rows])
        print(f'== {tag} {k:12s} median x y z ' + ' '.join(f'{x:.2f}' for x in np.median(v, 0))
              + ' | worst ' + ' '.join(f'{x:.2f}' for x in np.max(v, 0)))


if __name__ == '__main__':
    main()
