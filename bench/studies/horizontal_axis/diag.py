"""Decompose the still-window norm residual at truth. Run: PYTHONPATH=.:bench .venv/bin/python bench/studies/horizontal_axis/diag.py"""
import numpy as np, sys
import bound
from accel_selfcal.sim.scenarios import simulate, sensor_params, temperature_c
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.windows import robust_vectors
W = bound.W
for scen in ('showcase', 'shortwaist'):
  for seed in (1, 2, 3):
    rec = simulate(scen, seed=seed)
    p = sensor_params(rec); temp = temperature_c(rec); tm = temp.mean()
    off, sens = p.offset_at([tm])[0], p.sensitivity_at([tm])[0]
    idx, vec = bound.windows(rec, CalibrationMap(off, sens))
    samp = idx[:, None] * W + np.arange(W)
    C = p.cross_axis; unc = np.linalg.inv(C).T
    offs, sns = p.offset_at(temp), p.sensitivity_at(temp)
    ideal = offs + sns * (rec.truth_g @ C.T)
    rng = np.random.default_rng(5)
    noisy = ideal + rng.standard_normal(ideal.shape) * p.noise_g * sns
    def r(counts, mean=False):
        blk = counts[samp]
        v = blk.mean(axis=1) if mean else robust_vectors(blk)
        o = offs[samp[:, W // 2]]; s = sns[samp[:, W // 2]]
        a = ((v - o) / s) @ unc
        return np.linalg.norm(a, axis=1) - 1
    ry = lambda x: np.sqrt(np.mean(x**2))*1000
    dr = np.abs(((vec - off)/sens) @ unc)[:, 1] / 1
    out = {'ideal_mean': r(ideal, True), 'ideal_midmean': r(ideal), 'noisy_unrounded': r(noisy),
           'rounded_noiseless': r(np.round(ideal)), 'rounded_noisy(new noise)': r(np.round(noisy)),
           'actual_raw': r(np.asarray(rec.raw, float))}
    ay = (((vec - off) / sens) @ unc)[:, 1]
    print(scen, seed, 'rms a_y %.3f mean a_y %.3f' % (np.sqrt(np.mean(ay**2)), ay.mean()),
          ' '.join(f'{k}: rms {ry(v):.1f} mean {1000*v.mean():+.1f} ay-wtd {1000*np.sum(ay*v)/np.sum(ay*ay):+.0f}' for k, v in out.items()))
