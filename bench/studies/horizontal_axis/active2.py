"""All else known (temperature-true map, cross-axis undone): y offset from walking-bout means
found by the detector (runs >= 10 active windows, 1 window trimmed each end; joint.bouts).
Per bout: mean raw -> true map at the bout's mean temperature -> a; r0 = |a| - 1; e = -sum(a_y r0)/sum(a_y^2).
Fisher sd per seed: sigma_b / sqrt(sum a_y^2), sigma_b = 1.5 mg (the rms r0 seen with labelled bouts).
Run: PYTHONPATH=.:bench .venv/bin/python bench/studies/horizontal_axis/active2.py
"""
import json
import os, math
import numpy as np
import bench_gravity as bg
import joint
from accel_selfcal.core.windows import passive_windows
from accel_selfcal.sim.scenarios import simulate, sensor_params, temperature_c, oracle_g
W = bg.W
res = {}
for scen in ('showcase', 'shortwaist', 'drift'):
    rows = []
    for seed in range(1, 21):
        rec = simulate(scen, seed=seed, duration=bg.SCENARIOS[scen])
        raw = np.asarray(rec.raw, float); p = sensor_params(rec); temp = temperature_c(rec)
        passive, _ = passive_windows(raw, W, bg.S)
        act = ~passive
        edges = np.flatnonzero(np.diff(np.r_[0, act.astype(int), 0]))
        A, R = [], []
        unc = np.linalg.inv(p.cross_axis).T
        for k0, k1 in zip(edges[::2], edges[1::2]):
            if k1 - k0 < joint.MIN_RUN:
                continue
            sl = slice((k0 + 1) * W, (k1 - 1) * W)
            tb = temp[sl].mean()
            a = ((raw[sl].mean(0) - p.offset_at([tb])[0]) / p.sensitivity_at([tb])[0]) @ unc
            n = np.linalg.norm(a); A.append(a[1] / n); R.append(n - 1)
        A, R = np.asarray(A), np.asarray(R)
        e = -np.sum(A * R) / np.sum(A * A)
        g = oracle_g(rec); fl = bg.mae(g, rec.truth_g)[1]
        ratio = float(np.abs(g[:, 1] - e - rec.truth_g[:, 1]).mean() / fl)
        sd = 0.0015 / math.sqrt(np.sum(A * A))
        grid = np.linspace(-4 * sd, 4 * sd, 41); wts = np.exp(-0.5 * (grid / sd) ** 2)
        exp_ratio = float(sum(w * np.abs(g[:, 1] - x - rec.truth_g[:, 1]).mean() for w, x in zip(wts, grid)) / wts.sum() / fl)
        rows.append({'seed': seed, 'bouts': int(A.size), 'e_mg': 1000 * e, 'ratio': ratio,
                     'r0_rms_mg': 1000 * float(np.sqrt(np.mean(R ** 2))), 'sum_ay2': float(np.sum(A * A)),
                     'sd_mg': 1000 * sd, 'exp_ratio': exp_ratio})
        print(scen, rows[-1], flush=True)
    res[scen] = rows
    for k in ('ratio', 'exp_ratio', 'sd_mg', 'r0_rms_mg', 'bouts'):
        v = np.array([r[k] for r in rows]); print(f'== {scen} {k}: median {np.median(v):.2f} worst {np.max(v):.2f}')
    json.dump(res, open(os.environ.get('HBOUND_OUT', '/tmp/hbound') + '/active2.json', 'w'), indent=1)
