"""Summarise bound_*.json and est_*.json. Run: python3 bench/studies/horizontal_axis/summarise.py"""
import glob, json, os
import numpy as np
def mw(v):
    v = np.asarray(v, float); return f'{np.median(v):6.2f} | {np.max(v):6.2f}'
for s in ('showcase', 'shortwaist', 'drift'):
    try:
        rows = json.load(open(os.environ.get('HBOUND_OUT', '/tmp/hbound') + f'/bound_{s}.json'))
    except FileNotFoundError:
        continue
    g = lambda k: [r[k] for r in rows]
    print(f'== {s} ({len(rows)} seeds)  median | worst')
    print(f'  floor_y mg                         {mw(g("floor_axis_mg"))}')
    print(f'  true offset, const map f(0)        {mw(g("f0"))}   best-offset f_min {mw(g("fmin"))}')
    print(f'  bench trimmed LSQ (hb) ratio       {mw(g("hb_ratio"))}   |e| mg {mw(np.abs(g("e_hb_mg")))}')
    print(f'  trimmed LSQ, T-true map ratio      {mw(g("f_e_hbT"))}   |e| mg {mw(np.abs(g("e_hbT_mg")))}')
    print(f'  rms a_y (g)                        {mw(g("rms_ay"))}   window-norm resid sd at truth mg {mw(g("r0_sd_mg"))}')
    print(f'  window motion in norm rms mg       {mw(g("dyn_rms_mg"))}   noise model per window mg {mw(g("win_noise_mg"))}')
    for k, lab in (('v1', 'V1 window-norm, q as dither'), ('v1d', 'V1d + window motion'),
                   ('v2', 'V2 per-sample quantised'), ('v2d', 'V2d + window motion')):
        print(f'  CRB {lab:28s} sd mg {mw(g("sd_"+k+"_mg"))}  E ratio {mw(g("ratio_"+k))}  E|e|/floor {mw(g("eabs_"+k))}  ratio@2sd {mw(g("ratio_"+k+"_at2sd"))}')
for f in sorted(glob.glob(os.environ.get('HBOUND_OUT', '/tmp/hbound') + '/est_*.json')):
    rows = json.load(open(f))
    print(f'{f}: n={len(rows)} ratio(T-true map) {mw([r["ratio_Tmap"] for r in rows])}  '
          f'ratio(const map) {mw([r["ratio_constmap"] for r in rows])}  |e| mg {mw(np.abs([r["e_hat_mg"] for r in rows]))}')
