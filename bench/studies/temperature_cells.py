"""Study: why the temperature term misses the 1.2x target on the drift scenario (issue 28).

Run from the repository root (niced; prints only, writes nothing)::

    nice .venv/bin/python bench/studies/temperature_cells.py [--seeds 1-8] [--hours 4]
        [--prior factory,nominal]

For each seed and prior of bench_models.py section 3 (drift, 4 h), per axis x y z, the
batch error over the oracle floor (the sensor's true map at each sample's temperature):

- ``one``: the one-map batch (no temperature input), as section 3;
- ``a``: with the temperature input, the model chosen from the data (section 3's figure);
- ``c``: the temperature model forced on (``offset+gain+cross+temperature``);
- ``b``: that model with the true slopes given (prior on the 6 slopes at the truth, 1e-6 of
  their sd): estimation of the slopes against the model's own limits;
- ``e``: that model with the true map at the reference temperature given, the slopes
  estimated: what the slopes alone cost;
- ``d``: the oracle: the true map at the reference temperature and the true slopes
  applied through ``apply_temperature`` (the model family holds the truth: 1.00 up to
  rounding), and ``d0``: the true map at the reference temperature without the slopes
  (what the temperature costs a perfect one-map).

Then what the scenario shows each axis: the range of the still windows' calibrated
reading (g) and the temperatures at which the axis reads beyond +-0.5 g. ``--faces``: the
same on ``simulate('drift', table_faces=True)`` (the table sensor on its six faces in turn).
``--slope-prior-scale 0.5``: the slopes' prior halved. ``--band-noise``: the band bins'
residuals at the true map (what BAND_NOISE_G stands for).
"""
import argparse
import contextlib
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from bench_gravity import mae, priors_of  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.errors import InsufficientDataError  # noqa: E402
from accel_selfcal.core.gravity import calibrate_gravity, still_vectors  # noqa: E402
from accel_selfcal.core.gravity import fit as fit_module  # noqa: E402
from accel_selfcal.core.gravity.temperature import (apply_temperature,  # noqa: E402
                                                    window_temperatures)
from accel_selfcal.core.pipeline import PipelineConfig  # noqa: E402
from accel_selfcal.sim.scenarios import (oracle_g, sensor_params, simulate,  # noqa: E402
                                         temperature_c)

CFG = PipelineConfig()
W, S = CFG.window_size, CFG.threshold
RICH = 'offset+gain+cross+temperature'


@contextlib.contextmanager
def held(values):
    """Hold parameters of the 15-value temperature prior at ``values`` {index: value}."""
    orig = fit_module._full

    def full(prior, temperature=False):
        mean, std = orig(prior, temperature)
        if temperature:
            mean, std = mean.copy(), std.copy()
            for k, v in values.items():
                mean[k] = v
                std[k] *= 1e-6
        return mean, std
    fit_module._full = full
    try:
        yield
    finally:
        fit_module._full = orig


def truth_at(rec, ref):
    """Return the true (offset, sensitivity, a, c) at the reference temperature ``ref``."""
    p = sensor_params(rec)
    off = p.offset_at([ref])[0]
    sens = p.sensitivity_at([ref])[0]
    a = p.offset_tc_g_per_degc * p.sensitivity
    c = p.sensitivity_tc_per_degc * p.sensitivity / sens
    return off, sens, a, c


def ratio(cal, rec, temp, floor):
    if cal is None:
        return np.full(3, np.nan)
    g = apply_temperature(cal, rec.raw, temp) if temp is not None else cal.apply(rec.raw)
    return mae(g, rec.truth_g) / floor


def fit(rec, prior, **kw):
    try:
        return calibrate_gravity(rec.raw, W, S, prior, **kw)
    except InsufficientDataError:
        return None


def coverage_of(rec, temp, off, sens):
    """Print each axis's still-window reading range and the degC where it reads > 0.5 g."""
    truth = CalibrationMap(off, sens)
    vec = still_vectors(rec.raw, W, S, truth)
    g = truth.apply(vec)
    lines = []
    for a in range(3):
        lines.append(f'{"xyz"[a]} {g[:, a].min():+.2f}..{g[:, a].max():+.2f} g')
    # the windows' temperature: recompute from the scan (still windows of the whole record)
    from accel_selfcal.core.windows import scan_windows
    from accel_selfcal.core.detector import _verdicts
    scan = scan_windows(rec.raw, W, 'midmean', float(np.mean(np.abs(sens))), 0.06)
    passive = ~_verdicts(scan.deviation, scan.m, S)
    take = passive[scan.index]
    tw = window_temperatures(temp, scan.index[take], scan.window_size, scan.n_samples)
    gw = truth.apply(scan.vectors[take])
    spans = []
    for a in range(3):
        for sign in (1, -1):
            m = sign * gw[:, a] > 0.5
            spans.append(f'{"+-"[sign < 0]}{"xyz"[a]} ' + (
                f'{m.sum():4d} w {tw[m].min():4.1f}-{tw[m].max():4.1f} C' if m.any() else
                '   0 w'))
    return '; '.join(lines), ', '.join(spans), (float(temp.min()), float(temp.max()))


def band_noise(seeds, hours, faces):
    """Print the band bins' residuals at the true map (slopes too) about their direction's mean.

    What BAND_NOISE_G (12 mg, independent from band to band) stands for: the rms scatter
    of the bins of >= 5 windows, the windows' own noise part (sigma_w / sqrt(n)), and the
    median lag-1 correlation of a direction's band residuals in temperature order.
    """
    from accel_selfcal.core.gravity import batch
    from accel_selfcal.core.gravity.bins import BIN_OUTLIER_G, BinSet, direction_bin
    from accel_selfcal.core.gravity.model import WINDOW_NOISE_G, _residuals
    from accel_selfcal.core.gravity.temperature import bands_of
    scatter, own, lag = [], [], []
    for seed in seeds:
        rec = simulate('drift', seed=seed, duration=hours * 3600.0, table_faces=faces)
        temp = temperature_c(rec)
        ref = float(np.mean(temp))
        off, sens, a, c = truth_at(rec, ref)
        truth = CalibrationMap(off, sens)
        cand, temps = batch._still_with_temperature(rec.raw, W, S, truth, 'midmean', 0.06,
                                                    temp)
        info = {'used': True, 'reference_degc': ref,
                'offset_slope_counts_per_degc': a.tolist(), 'gain_slope_per_degc': c.tolist()}
        keep = batch._in_band(cand, CalibrationMap(off, sens, info={'temperature': info}),
                              temps)
        vec, tw = cand[keep], temps[keep]
        index = direction_bin(truth.apply(vec), 6)
        band, bands, _ = bands_of(tw, ref)
        bins = BinSet(6, BIN_OUTLIER_G * float(np.mean(np.abs(sens))), bands=bands)
        bins.add_many(index * bands + band, vec)
        bins.add_temperatures(index * bands + band, tw, ref)
        idx, weight, mean, cov = bins.summary()
        theta = np.concatenate([off, sens, np.zeros(3), a, c])
        dt = bins.temperature[idx]
        r, _ = _residuals(theta, mean, cov, with_jacobian=False, dt=dt)
        group = bins.groups(idx)
        for g in np.unique(group):
            m = group == g
            if m.sum() < 4:
                continue
            big = weight[m] >= 5
            scatter.append((r[m] - np.average(r[m], weights=weight[m]))[big])
            own.append(WINDOW_NOISE_G / np.sqrt(weight[m][big]))
            x = r[m][np.argsort(dt[m])]
            if x.size > 5:
                lag.append(np.corrcoef(x[:-1], x[1:])[0, 1])
    rr, oo = np.concatenate(scatter), np.concatenate(own)
    print(f'band bins at the true map{" (six faces)" if faces else ""}: scatter about their '
          f'direction {1000 * np.sqrt(np.mean(rr ** 2)):.1f} mg rms, of it the windows\' own '
          f'{1000 * np.sqrt(np.mean(oo ** 2)):.1f} mg; lag-1 correlation in temperature order '
          f'{np.median(lag):.2f} (median of {len(lag)} directions)')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='1-8')
    parser.add_argument('--hours', type=float, default=4.0)
    parser.add_argument('--prior', default='factory,nominal')
    parser.add_argument('--faces', action='store_true',
                        help="the table sensor on each of its six faces in turn (simulate's "
                        'table_faces)')
    parser.add_argument('--slope-prior-scale', type=float, default=1.0,
                        help="scale the slopes' prior sd (model.TEMP_OFFSET_STD_G, "
                             'TEMP_GAIN_STD) for the whole run: 0.5 is the datasheet\'s '
                             'typical values as one sd')
    parser.add_argument('--band-noise', action='store_true',
                        help='only the band bins\' residuals at the true map (band_noise)')
    parser.add_argument('--all', action='store_true',
                        help='every cell, not only those where one map >= 1.5x')
    args = parser.parse_args(argv)
    lo, _, hi = args.seeds.partition('-')
    seeds = range(int(lo), int(hi or lo) + 1)
    from accel_selfcal.core.gravity import model
    model.TEMP_OFFSET_STD_G *= args.slope_prior_scale   # _full reads them at each call
    model.TEMP_GAIN_STD *= args.slope_prior_scale
    if args.band_noise:
        band_noise(seeds, args.hours, args.faces)
        return
    cols = ('one', 'a', 'c', 'b', 'e', 'd', 'd0')
    rows = []
    print('cell           ' + ' '.join(f'{c:>5s}' for c in cols) + '   chosen / slopes '
          '(est - true in posterior sd: a c)')
    for seed in seeds:
        rec = simulate('drift', seed=seed, duration=args.hours * 3600.0,
                       table_faces=args.faces)
        temp = temperature_c(rec)
        ref = float(np.mean(temp))
        floor = mae(oracle_g(rec), rec.truth_g)
        off, sens, a_true, c_true = truth_at(rec, ref)
        axes, spans, (tmin, tmax) = coverage_of(rec, temp, off, sens)
        print(f'seed {seed}: {tmin:.1f}-{tmax:.1f} C (ref {ref:.1f}); true a '
              f'{np.round(a_true / sens * 1000, 2).tolist()} mg/C, c '
              f'{np.round(c_true * 100, 3).tolist()} %/C; still {axes}\n    {spans}')
        for pname, prior in priors_of(rec).items():
            if pname not in args.prior.split(','):
                continue
            r = {}
            one = fit(rec, prior)
            r['one'] = ratio(one, rec, None, floor)
            auto = fit(rec, prior, temperature=temp)
            r['a'] = ratio(auto, rec, temp, floor)
            forced = fit(rec, prior, temperature=temp, model=RICH)
            r['c'] = ratio(forced, rec, temp, floor)
            slopes = dict(zip(range(9, 15), np.concatenate([a_true, c_true])))
            with held(slopes):
                r['b'] = ratio(fit(rec, prior, temperature=temp, model=RICH), rec, temp,
                               floor)
            with held(dict(zip(range(6), np.concatenate([off, sens])))):
                r['e'] = ratio(fit(rec, prior, temperature=temp, model=RICH), rec, temp,
                               floor)
            info = {'used': True, 'reference_degc': ref,
                    'offset_slope_counts_per_degc': a_true.tolist(),
                    'gain_slope_per_degc': c_true.tolist()}
            oracle = CalibrationMap(off, sens, info={'temperature': info})
            r['d'] = ratio(oracle, rec, temp, floor)
            r['d0'] = ratio(CalibrationMap(off, sens), rec, None, floor)
            ti = forced.info['temperature'] if forced is not None else None
            z = ''
            if ti:
                est = np.concatenate([ti['offset_slope_counts_per_degc'],
                                      ti['gain_slope_per_degc']])
                sd = np.concatenate([ti['offset_slope_sd_counts_per_degc'],
                                     ti['gain_slope_sd_per_degc']])
                z = ' '.join(f'{v:+.1f}' for v in (est - np.concatenate([a_true, c_true]))
                             / sd)
            chosen = 'refused' if auto is None else auto.info['model']['chosen']
            zmap = {}
            for key, cal in (('one', one), ('a', auto)):
                if cal is not None:
                    zmap[key] = (cal.offset - off) / np.asarray(cal.info['offset_sd_counts'])
            for axis in range(3):
                if not args.all and r['one'][axis] < 1.5:
                    continue
                rows.append((pname, seed, axis, r))
                print(f'  {pname:8s} s{seed} {"xyz"[axis]} '
                      + ' '.join(f'{r[c][axis]:5.2f}' for c in cols)
                      + f'   {chosen.replace("offset+gain", "og")} / {z}'
                      + ''.join(f'; {k} offset err {v[axis]:+.1f} sd' for k, v in zmap.items()),
                      flush=True)
    for pname in args.prior.split(','):
        sel = [(ax, r) for p, _, ax, r in rows if p == pname and r['one'][ax] >= 1.5]
        if not sel:
            continue
        met = {c: sum(r[c][ax] <= 1.2 for ax, r in sel) for c in cols}
        print(f'{pname}: {len(sel)} cells with one map >= 1.5x; at <= 1.2x: '
              + ', '.join(f'{c} {met[c]}' for c in cols))


if __name__ == '__main__':
    main()
