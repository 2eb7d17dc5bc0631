"""bound.py's CRBs on the still windows whose count range (max-min, any axis) <= MAXRANGE.

Run: MAXRANGE=2 PYTHONPATH=.:bench .venv/bin/python bench/studies/horizontal_axis/crb_trim.py shortwaist
"""
import json, os, sys
import numpy as np
import bound
W = bound.W
MAXR = int(os.environ.get('MAXRANGE', '2'))
_orig = bound.windows
_last = {}
def windows(rec, cal):
    idx, vec = _orig(rec, cal)
    samp = idx[:, None] * W + np.arange(W)
    raw = np.asarray(rec.raw, float)[samp]
    keep = (raw.max(1) - raw.min(1)).max(1) <= MAXR
    _last['vec'] = vec[keep]
    return idx[keep], vec[keep]
bound.windows = windows
bound.still_vectors = lambda *a, **k: _last['vec']
scen = sys.argv[1]
rows = [r for r in (bound.run(scen, s, bound.bg.SCENARIOS[scen]) for s in range(1, 21)) if r]
json.dump(rows, open(os.environ.get('HBOUND_OUT', '/tmp/hbound') + f'/bound_{scen}_r{MAXR}.json', 'w'), indent=1)
for k in ('windows', 'dyn_rms_mg', 'r0_sd_mg', 'sd_v2_mg', 'ratio_v2', 'ratio_v2_at2sd', 'sd_v2d_mg', 'ratio_v2d', 'ratio_v2d_at2sd', 'eabs_v2d', 'f_e_hbT', 'e_hbT_mg'):
    v = np.array([r[k] for r in rows]); v = np.abs(v) if k.startswith('e_') else v
    print(f'{scen} r<={MAXR} {k:16s} median {np.median(v):8.3f} worst {np.max(v):8.3f}')
