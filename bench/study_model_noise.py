"""Study (issue 27): is the fixed model-error floor what holds the gravity fit back?

Not a bench with a result file: a record of a negative result, and the script that
measures it again. Run from the repository root::

    .venv/bin/python bench/study_model_noise.py [--seeds 10] [--sensors 60]
        [--sections floor,tau,coverage,fixed,seeds]

Sections:

- ``floor``: the freeliving factory batch row of bench_gravity's side-by-side (6 h,
  seeds 1..N; error / floor over all values, the row's statistic) with
  ``MODEL_NOISE_G`` set to each of :data:`FLOORS` instead of 8 mg.
- ``tau``: the model error estimated from the recording itself, the random-effects
  (Paule-Mandel) moment estimate: at the fit with the fixed floor, ``tau^2 >= 0`` solves
  ``sum_b r_b^2 / (s_w^2 / n_b + tau^2) = B - 6B/(B+6)`` (the degrees of freedom
  :func:`fit._noise_scale` uses); the fit is then repeated with ``s_m = tau`` (optionally
  ``max(tau, --tau-floor)``). Accuracy on that row.
- ``coverage``: bench_gravity's coverage (share of the 6 parameters within 2 posterior
  sd, sensors drawn from the prior) with the fixed floor and with ``tau`` from the data.
- ``fixed``: the true per-axis map at the recording's mean temperature, scored like ours
  (what any single map can reach on that row).
- ``seeds``: the three "never worse than the prior" cells (showcase factory streaming,
  drift factory batch, shortwaist factory streaming): the medians per axis at 10, 20 and
  30 seeds, and the paired statistics of the y axis (seeds where ours is worse, mean log
  ratio) -- is the posterior biased on the near-horizontal axis, or is it a coin toss?

Measured on 2026-12-24 (commit 99b7aba, 2 shared cores; the row's 10-seed figures agree
with docs/results/bench_gravity.txt): see docs/gravity.md, "The model-error floor".

- floor (10 seeds; median | worst): 3 mg 1.116 | 1.220, 5 mg 1.103 | 1.182,
  6 mg 1.099 | 1.171, **8 mg 1.077 | 1.154 (shipped)**, 10 mg 1.065 | 1.152,
  12 mg 1.067 | 1.164, 16 mg 1.112 | 1.204. actipy forced: 1.01 | 1.46.
  No floor reaches 1.01, and lower floors are worse, not better.
- tau from the data: it estimates 2.0-9.4 mg (median 2.9) on the 10 recordings; the row
  becomes 1.088 | 1.183 (worse), and coverage (60 sensors) falls: freeliving factory
  0.933 -> 0.825, freeliving nominal 0.947 -> 0.847, drift nominal 0.917 -> 0.864,
  showcase factory 0.958 -> 0.953. Moment estimates from 7-9 degrees of freedom are
  low as often as high, and an underestimated tau is an overconfident sd.
- fixed: the true map at the mean temperature scores 1.006 (worst 1.032) on the row:
  the ~7 % gap of ours (1.077) is estimation error, not a model limit.
- seeds: drift factory batch, y median prior / ours: 10 seeds 1.318 / 1.322, 20 seeds
  1.315 / 1.322, 30 seeds 1.390 / 1.370; y worse in 15 of 30 seeds, mean log ratio
  +0.002; the y offset moves by -0.020 +- 0.058 counts (posterior sd 0.436, the
  prior's), 14 of 30 moves positive, correlation with the needed correction +0.27.
  showcase factory streaming: 1.167 / 1.183, 1.293 / 1.288, 1.236 / 1.236 (14 of 30
  worse, mean log -0.010). shortwaist factory streaming: 1.089 / 1.111, 1.271 / 1.263,
  1.174 / 1.152 (13 of 30 worse, mean log -0.005). No systematic wrong-way move: on an
  axis the data hardly inform, the posterior moves by a fraction of its sd either way,
  and a 10-seed median then flips by 0.3-2 % with the seeds drawn.
"""
import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import bench_gravity as bg  # noqa: E402
from accel_selfcal.core.calibration import CalibrationMap  # noqa: E402
from accel_selfcal.core.errors import InsufficientDataError  # noqa: E402
from accel_selfcal.core.gravity import batch as gbatch  # noqa: E402
from accel_selfcal.core.gravity import calibrate_gravity  # noqa: E402
from accel_selfcal.core.gravity import fit as gfit  # noqa: E402
from accel_selfcal.core.gravity import model as gmodel  # noqa: E402
from accel_selfcal.core.gravity import streaming as gstream  # noqa: E402

FLOORS = (0.003, 0.005, 0.006, 0.008, 0.010, 0.012, 0.016)
SHIPPED = gmodel.MODEL_NOISE_G


def set_floor(value):
    """Set the model-error floor everywhere it was imported by name."""
    gmodel.MODEL_NOISE_G = gfit.MODEL_NOISE_G = gstream.MODEL_NOISE_G = value


def paule_mandel(resid, weight):
    """Return the moment estimate of tau (g): ``sum r^2 / (s_w^2/n + tau^2) = dof``."""
    bins = resid.size
    dof = max(bins - 6.0 * bins / (bins + 6.0), 1.0)
    vw = gmodel.WINDOW_NOISE_G ** 2 / np.asarray(weight, dtype=float)

    def excess(t2):
        return float(np.sum(resid ** 2 / (vw + t2))) - dof

    lo, hi = 0.0, 1.0
    if excess(0.0) > 0.0:
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if excess(mid) > 0.0 else (lo, mid)
    return float(np.sqrt(lo))


class DataTau:
    """Patch the batch fit: tau from the recording (two passes), then restore on exit."""

    def __init__(self, floor_g=0.0):
        self.floor_g, self.taus, self._cap = floor_g, [], []

    def __enter__(self):
        self._fit, self._scale = gbatch.fit_bins, gfit._noise_scale

        def spy(resid, weight):
            self._cap.append((resid.copy(), np.asarray(weight, dtype=float).copy()))
            return self._scale(resid, weight)

        def fit(*args, **kwargs):
            self._cap.clear()
            set_floor(SHIPPED)
            first = self._fit(*args, **kwargs)
            if not self._cap:   # grouped (temperature) bins or no bins: unchanged
                return first
            tau = max(paule_mandel(*self._cap[0]), self.floor_g, 1e-4)
            self.taus.append(tau)
            set_floor(tau)
            try:
                return self._fit(*args, **kwargs)
            finally:
                set_floor(SHIPPED)

        gfit._noise_scale, gbatch.fit_bins = spy, fit
        return self

    def __exit__(self, *exc):
        gbatch.fit_bins, gfit._noise_scale = self._fit, self._scale
        set_floor(SHIPPED)


def row(scenario, seeds, prior_name='factory'):
    """Return (median, worst) of ours' batch error / floor over all values."""
    ratios = []
    for seed in seeds:
        rec = bg.simulate(scenario, seed=seed, duration=bg.SCENARIOS[scenario])
        floor = bg.mae(bg.oracle_g(rec), rec.truth_g)
        cal, _ = bg.ours_batch(rec, prior_name, bg.W)
        prior = bg.priors_of(rec)[prior_name]
        err = bg.mae((cal if cal is not None else prior).apply(rec.raw), rec.truth_g)
        ratios.append(err.mean() / floor.mean())
    return float(np.median(ratios)), float(np.max(ratios))


def coverage(scenario, prior_name, sensors):
    """Return bench_gravity's batch coverage of one cell."""
    hits = []
    for k in range(sensors):
        seed = 1000 + k
        rec = bg.simulate(scenario, seed=seed, duration=bg.COVERAGE_DURATION[scenario])
        prior, true = bg._drawn_prior(rec, prior_name, np.random.default_rng([seed, 7]))
        try:
            hits.append(bg._hits(calibrate_gravity(rec.raw, bg.W, bg.S, prior), true))
        except InsufficientDataError:
            hits.append(np.zeros(6, bool))
    return float(np.mean(hits))


def fixed_map(scenario, seeds):
    """Return (median, worst) of the true map at the mean temperature, error / floor."""
    ratios = []
    for seed in seeds:
        rec = bg.simulate(scenario, seed=seed, duration=bg.SCENARIOS[scenario])
        floor = bg.mae(bg.oracle_g(rec), rec.truth_g)
        params = bg.sensor_params(rec)
        temp = float(bg.temperature_c(rec).mean())
        true = CalibrationMap(params.offset_at([temp])[0], params.sensitivity_at([temp])[0])
        ratios.append(bg.mae(true.apply(rec.raw), rec.truth_g).mean() / floor.mean())
    return float(np.median(ratios)), float(np.max(ratios))


def paired(scenario, form, seeds):
    """Print the never-worse cell's per-axis medians at 10/20/30 seeds and y's pairing."""
    prior_r, ours_r = [], []
    for seed in seeds:
        rec = bg.simulate(scenario, seed=seed, duration=bg.SCENARIOS[scenario])
        truth = rec.truth_g
        prior = bg.priors_of(rec)['factory']
        if form == 'batch':
            floor = bg.mae(bg.oracle_g(rec), truth)
            prior_r.append(bg.mae(prior.apply(rec.raw), truth) / floor)
            cal, _ = bg.ours_batch(rec, 'factory', bg.W)
            ours_r.append(bg.mae((cal or prior).apply(rec.raw), truth) / floor)
        else:
            half = len(rec) // 2
            floor = bg.mae(bg.oracle_g(rec)[half:], truth[half:])
            prior_r.append(bg.mae(prior.apply(rec.raw[half:]), truth[half:]) / floor)
            g, _ = bg.stream(rec.raw, prior)
            ours_r.append(bg.mae(g[half:], truth[half:]) / floor)
    p, o = np.asarray(prior_r), np.asarray(ours_r)
    for k in sorted({min(10, len(p)), min(20, len(p)), len(p)}):
        mp, mo = np.median(p[:k], axis=0), np.median(o[:k], axis=0)
        print(f'  {scenario} factory {form}, seeds 1..{k}: median x y z prior '
              + ' '.join(f'{v:.3f}' for v in mp) + ' ours ' + ' '.join(f'{v:.3f}' for v in mo)
              + f'; never worse {bool(np.all(mo <= mp + 1e-9))}; y worse in '
              f'{int(np.sum(o[:k, 1] > p[:k, 1]))}/{k}, mean log(ours/prior) y '
              f'{float(np.mean(np.log(o[:k, 1] / p[:k, 1]))):+.4f}', flush=True)


def main(argv=None):
    """Run the chosen sections and print their figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=10)
    parser.add_argument('--paired-seeds', type=int, default=30)
    parser.add_argument('--sensors', type=int, default=60)
    parser.add_argument('--tau-floor', type=float, default=0.0, help='g; 0: none')
    parser.add_argument('--sections', default='floor,tau,coverage,fixed,seeds')
    args = parser.parse_args(argv)
    sections = set(args.sections.split(','))
    seeds = range(1, args.seeds + 1)
    t0 = time.perf_counter()
    if 'floor' in sections:
        print(f'freeliving factory batch, {args.seeds} seeds, error / floor median | worst')
        for value in FLOORS:
            set_floor(value)
            try:
                med, worst = row('freeliving', seeds)
            finally:
                set_floor(SHIPPED)
            print(f'  model-error floor {1000 * value:4.1f} mg: {med:.3f} | {worst:.3f}',
                  flush=True)
    if 'tau' in sections:
        with DataTau(args.tau_floor) as tau:
            med, worst = row('freeliving', seeds)
        print(f'  tau from the data (Paule-Mandel, floor {1000 * args.tau_floor:.1f} mg): '
              f'{med:.3f} | {worst:.3f}; tau mg min/median/max '
              + ' '.join(f'{1000 * v:.1f}' for v in np.percentile(tau.taus, [0, 50, 100])),
              flush=True)
    if 'coverage' in sections:
        print(f'coverage, {args.sensors} sensors per cell: fixed floor -> tau from the data')
        for scenario, prior_name in (('freeliving', 'factory'), ('freeliving', 'nominal'),
                                     ('drift', 'nominal'), ('showcase', 'factory')):
            fixed = coverage(scenario, prior_name, args.sensors)
            with DataTau(args.tau_floor):
                data = coverage(scenario, prior_name, args.sensors)
            print(f'  {scenario:10s} {prior_name:8s} {fixed:.3f} -> {data:.3f}', flush=True)
    if 'fixed' in sections:
        med, worst = fixed_map('freeliving', seeds)
        print(f'true map at the mean temperature, freeliving: {med:.3f} | {worst:.3f}')
    if 'seeds' in sections:
        print('never worse than the prior: the three cells at more seeds')
        pseeds = range(1, args.paired_seeds + 1)
        for scenario, form in (('drift', 'batch'), ('showcase', 'stream'),
                               ('shortwaist', 'stream')):
            paired(scenario, form, pseeds)
    print(f'({time.perf_counter() - t0:.0f} s)')


if __name__ == '__main__':
    main()
