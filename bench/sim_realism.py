"""Compare the simulator's walking with real lower-back walking (mobgap, 100 Hz).

Usage: ``.venv/bin/python bench/sim_realism.py [--seeds 4] [--data PATH]``

For every walking bout (real: the reference bouts of ``../shared/data/mobgap_lower_back``,
at least 4 s, 0.5 s trimmed at each end; simulated: the ``walk`` segments of
``freeliving`` recordings at 100 Hz, in 15 s pieces, 1.5 s trimmed at each end) it
measures the dominant step frequency, the per-axis rms of the dynamic part (minus the
mean), the harmonic ratio per axis (stride windows; even/odd for vertical and
antero-posterior, odd/even for medio-lateral), the share of dynamic power at the stride
harmonics (1st, 2nd, 3rd-4th, 5th-10th, and between harmonics) and the step regularity
(autocorrelation of the vertical at one step). It prints the medians side by side at
100 Hz and at 20 Hz (the real data subsampled by 5, the simulator run at 20 Hz), and ends
with one JSON line (which also holds the generation speed of every scenario at its
default length, ``generation_samples_per_s``, best of three runs).
"""
import argparse
import pathlib
import sys
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from accel_selfcal.realdata import load_mobgap, shared_data_dir  # noqa: E402
from accel_selfcal.sim import simulate  # noqa: E402

sys.path.insert(0, str(REPO / 'bench'))
from _results import Results  # noqa: E402

AXES = ('V', 'ML', 'AP')


def axis_order(acc, walking, rate):
    """Return the column indices (vertical, medio-lateral, antero-posterior) of ``acc``.

    Vertical: the column whose mean is nearest 1 g in magnitude. Of the two others, the
    medio-lateral one has the larger ratio of power near the stride frequency (0.6-1.1 Hz)
    to power near the step frequency (1.3-2.2 Hz) over the walking samples.
    """
    v = int(np.argmax(np.abs(acc.mean(axis=0))))
    rest = [i for i in range(3) if i != v]
    if not np.any(walking):
        return [v] + rest
    seg = acc[walking] - acc[walking].mean(axis=0)
    f = np.fft.rfftfreq(len(seg), 1.0 / rate)
    power = np.abs(np.fft.rfft(seg, axis=0)) ** 2
    stride = power[(f > 0.6) & (f < 1.1)].sum(axis=0)
    step = np.maximum(power[(f > 1.3) & (f < 2.2)].sum(axis=0), 1e-18)
    ratio = stride / step
    ml = max(rest, key=lambda i: ratio[i])
    return [v, ml] + [i for i in rest if i != ml]


def step_frequency(dyn, rate):
    """Return the spectral peak (Hz) of vertical + antero-posterior in 1.3-2.6 Hz."""
    n = max(8192, 1 << int(np.ceil(np.log2(len(dyn) * 4))))
    win = np.hanning(len(dyn))
    f = np.fft.rfftfreq(n, 1.0 / rate)
    power = sum(np.abs(np.fft.rfft(dyn[:, c] * win, n)) ** 2 for c in (0, 2))
    band = (f > 1.3) & (f < 2.6)
    return float(f[band][np.argmax(power[band])])


def harmonic_stats(dyn, rate, f_step):
    """Return (harmonic ratio per axis (3,), power shares per axis (3, 5))."""
    stride = int(round(2.0 * rate / f_step))
    kmax = min(10, stride // 2 - 1)
    ratios, shares = [], []
    for start in range(0, len(dyn) - 2 * stride + 1, stride):
        one = np.abs(np.fft.rfft(dyn[start:start + stride], axis=0))[1:kmax + 1]
        odd, even = one[0::2].sum(axis=0), one[1::2].sum(axis=0)
        ratio = even / np.maximum(odd, 1e-12)
        ratio[1] = odd[1] / max(even[1], 1e-12)
        ratios.append(ratio)
        two = np.abs(np.fft.rfft(dyn[start:start + 2 * stride], axis=0)) ** 2
        two[0] = 0.0
        total = np.maximum(two.sum(axis=0), 1e-18)
        harm = two[2::2]  # bins 2, 4, 6... = stride harmonics 1, 2, 3...
        parts = [harm[0], harm[1], harm[2:4].sum(axis=0), harm[4:10].sum(axis=0)]
        parts.append(total - sum(parts))
        shares.append(np.array(parts).T / total[:, None])
    if not ratios:
        return np.full(3, np.nan), np.full((3, 5), np.nan)
    return np.median(ratios, axis=0), np.mean(shares, axis=0)


def step_regularity(v, rate, f_step):
    """Return the unbiased autocorrelation of the vertical at one step lag."""
    lag = int(round(rate / f_step))
    v = v - v.mean()
    if len(v) <= lag + 1 or not np.any(v):
        return float('nan')
    return float(np.dot(v[:-lag], v[lag:]) / (len(v) - lag) / np.var(v))


def bout_metrics(acc, rate):
    """Return a dict of metrics for one walking bout (acc in V, ML, AP order, g)."""
    dyn = acc - acc.mean(axis=0)
    f_step = step_frequency(dyn, rate)
    hr, shares = harmonic_stats(dyn, rate, f_step)
    return {'f_step': f_step, 'rms': np.sqrt((dyn ** 2).mean(axis=0)), 'hr': hr,
            'shares': shares, 'regularity': step_regularity(dyn[:, 0], rate, f_step)}


def real_bouts(folder, decimate=1):
    """Yield (acc V/ML/AP, rate) for every reference walking bout of at least 4 s."""
    for rec in load_mobgap(folder):
        rate = rec['rate_hz']
        acc = rec['acc_g'][:, axis_order(rec['acc_g'], rec['walking'], rate)]
        walking = rec['walking'].astype(int)
        edges = np.flatnonzero(np.diff(np.r_[0, walking, 0])).reshape(-1, 2)
        trim = int(0.5 * rate)
        for lo, hi in edges:
            if hi - lo < 4 * rate:
                continue
            yield acc[lo + trim:hi - trim:decimate], rate / decimate


def sim_bouts(seeds, rate, piece_s=15.0, duration=7200.0):
    """Yield (truth V/ML/AP, rate) for 15 s pieces of the simulator's walking bouts."""
    for seed in range(seeds):
        rec = simulate('freeliving', seed=seed, duration=duration, rate_hz=rate)
        walking = (rec.labels == 'walk').astype(int)
        edges = np.flatnonzero(np.diff(np.r_[0, walking, 0])).reshape(-1, 2)
        trim, piece = int(1.5 * rate), int(piece_s * rate)
        for lo, hi in edges:
            for start in range(lo + trim, hi - trim - piece + 1, piece):
                yield rec.truth_g[start:start + piece], rate


def summarise(bouts):
    """Return medians over bouts of every metric (and the count)."""
    rows = [bout_metrics(acc, rate) for acc, rate in bouts]
    out = {'bouts': len(rows)}
    for key in ('f_step', 'rms', 'hr', 'shares', 'regularity'):
        out[key] = np.nanmedian(np.array([r[key] for r in rows]), axis=0)
    return out


def table(real, sim, rate):
    """Return the side-by-side table as text."""
    lines = [f'--- {rate:g} Hz: real {real["bouts"]} bouts, simulated {sim["bouts"]} pieces'
             ' (medians)',
             f'{"figure":<34}{"real":>10}{"sim":>10}{"sim/real":>10}']

    def row(name, a, b):
        ratio = b / a if a else float('nan')
        lines.append(f'{name:<34}{a:>10.3f}{b:>10.3f}{ratio:>10.2f}')

    row('step frequency (Hz)', real['f_step'], sim['f_step'])
    for i, axis in enumerate(AXES):
        row(f'rms dynamic {axis} (g)', real['rms'][i], sim['rms'][i])
    for i, axis in enumerate(AXES):
        row(f'harmonic ratio {axis}', real['hr'][i], sim['hr'][i])
    names = ('stride k=1', 'step k=2', 'k=3-4', 'k=5-10', 'between')
    for i, axis in enumerate(AXES):
        for j, name in enumerate(names):
            row(f'power share {axis} {name}', real['shares'][i, j], sim['shares'][i, j])
    row('step regularity V', real['regularity'], sim['regularity'])
    return '\n'.join(lines)


def _json_ready(summary):
    return {k: (np.round(v, 4).tolist() if isinstance(v, np.ndarray) else
                (round(float(v), 4) if not isinstance(v, int) else v))
            for k, v in summary.items()}


def main(argv=None):
    """Run the comparison, print the tables and one JSON line, write the result file.

    Without the real recordings the comparison is skipped (said so) and only the
    generation speed is measured.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=4)
    parser.add_argument('--data', default=str(shared_data_dir() / 'mobgap_lower_back'))
    parser.add_argument('--no-results', action='store_true', help='write no result file')
    args = parser.parse_args(argv)
    with Results('sim_realism', enabled=not args.no_results) as res:
        result = res.figures
        if pathlib.Path(args.data).is_dir():
            for rate, decimate in ((100.0, 1), (20.0, 5)):
                real = summarise(real_bouts(args.data, decimate))
                sim = summarise(sim_bouts(args.seeds, rate))
                print(table(real, sim, rate))
                result[f'{rate:g}hz'] = {'real': _json_ready(real), 'sim': _json_ready(sim)}
        else:
            res.skip('real vs simulated walking bouts', f'no folder {args.data} (set '
                     'ACCEL_SELFCAL_SHARED_DATA or --data)')
        speed = generation_speed()
        for name, value in speed.items():
            print(f'generation {name:<15} {value / 1e6:6.2f} M samples/s')
        result['generation_samples_per_s'] = speed


def generation_speed(repeats=3):
    """Return samples per second of :func:`simulate` per scenario (best of ``repeats``).

    Wall clock (``<name>``) and process CPU time (``<name>_cpu``: what the machine's
    other users cannot take away).
    """
    out = {}
    for name in ('showcase', 'rotational', 'drift', 'freeliving'):
        wall = cpu = float('inf')
        for seed in range(repeats):
            start, start_cpu = time.perf_counter(), time.process_time()
            rec = simulate(name, seed=seed)
            wall = min(wall, time.perf_counter() - start)
            cpu = min(cpu, time.process_time() - start_cpu)
        out[name] = round(len(rec) / wall)
        out[f'{name}_cpu'] = round(len(rec) / max(cpu, 1e-9))
    return out


if __name__ == '__main__':
    main()
