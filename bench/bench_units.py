"""Real recordings in their own units and rate through the running calibrator node.

mobgap's lower-back recordings (nine in one stream, 100 Hz) in g and in m/s^2, and
imucal's six-position session (204.8 Hz) in m/s^2, with the generic_mems profile's typical
miscalibration injected (realdata.GENERIC_INJECT_*), written as CSV, read with
recordings.read_input and replayed through the real CalibratorNode (replay_bag). Figures:
error of the final calibration against each recording's own gravity-consistent
calibration, the floor of what the data identifies (realdata.identifiable_floor) and the
ratio (target <= 1.3); the uncalibrated error; the largest relative difference between
the calibrated outputs of the g and the m/s^2 runs (target <= 1e-9).

Run (about a minute)::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=12 .venv/bin/python bench/bench_units.py
"""
import pathlib
import sys
import tempfile

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'bench'))
from accel_selfcal.realdata import shared_data_dir  # noqa: E402
DATA = shared_data_dir()  # $ACCEL_SELFCAL_SHARED_DATA, else shared/data beside the clone

from _results import Results  # noqa: E402


def replay_csv(tmp, name, t_s, raw, units, **overrides):
    """CSV -> read_input -> bag -> the real node; return (recording, result, output)."""
    from accel_selfcal.bag import read_recording, write_recording
    from accel_selfcal.recordings import read_input
    from accel_selfcal.ros.replayer import replay_bag
    csv = tmp / f'{name}.csv'
    header = ','.join(['t_s'] + [f'acc_{a}[{units}]' for a in 'xyz'])
    np.savetxt(csv, np.column_stack([t_s, raw]), delimiter=',', header=header, comments='',
               fmt='%.17g')
    rec = read_input(csv)
    write_recording(tmp / f'{name}_in', rec)
    params = dict(input_units=units, state_file=str(tmp / f'{name}.json'), **overrides)
    result = replay_bag(tmp / f'{name}_in', tmp / f'{name}_out', overrides=params)
    return rec, result, read_recording(tmp / f'{name}_out')


def judge(rec, result, ref):
    """Return the error figures of one run, in mg."""
    from accel_selfcal.core import metrics
    from accel_selfcal.profiles import get_profile
    from accel_selfcal.realdata import identifiable_floor
    cal = result.calibration
    axes = [cal.info.get('axes', {}).get(a, 'prior') for a in 'xyz']
    prior = get_profile('', rec.meta['input_units']).prior
    floor = identifiable_floor(rec.raw, ref, prior, axes)
    err = metrics.mean_abs_error(cal.apply(rec.raw), ref)
    floor_err = metrics.mean_abs_error(floor.apply(rec.raw), ref)
    # the same in hindsight with every offset known, whatever the data identify: what
    # the ratio would be judged against if no axis were left to the prior
    known = [a if a != 'prior' else 'offset' for a in axes]
    known_err = metrics.mean_abs_error(
        identifiable_floor(rec.raw, ref, prior, known).apply(rec.raw), ref)
    learned = cal.info.get('learned')
    return {'error_mg': 1000 * err, 'floor_mg': 1000 * floor_err, 'ratio': err / floor_err,
            'floor_offsets_known_mg': 1000 * known_err,
            'ratio_offsets_known': err / known_err,
            'learned_offsets': None if learned is None else [round(float(v), 2)
                                                             for v in learned[:3]],
            'uncalibrated_mg': 1000 * metrics.mean_abs_error(prior.apply(rec.raw), ref),
            'axes': axes, 'rate_hz': rec.rate_hz, 'lost': result.lost,
            'messages': result.calibrated_out}


def main():
    from accel_selfcal.core.units import STANDARD_GRAVITY
    from accel_selfcal.realdata import (gravity_consistent, inject, load_imucal_session,
                                        load_mobgap)
    with Results('bench_units', enabled='--no-results' not in sys.argv) as res:
        if not DATA.is_dir():
            res.skip('real recordings in g and m/s^2 through the node',
                     f'{DATA} is not present')
            return
        tmp = pathlib.Path(tempfile.mkdtemp(prefix='bench_units_'))
        recs = load_mobgap(DATA / 'mobgap_lower_back')
        parts, t0 = [], 0.0
        for r in recs:
            parts.append(r['t_s'] - r['t_s'][0] + t0)
            t0 = parts[-1][-1] + 10.0
        ref, _ = gravity_consistent(np.vstack([r['acc_g'] for r in recs]), 200)
        t_s = np.concatenate(parts)
        outs = {}
        for units, per_g in (('g', 1.0), ('m/s^2', STANDARD_GRAVITY)):
            rec, result, out = replay_csv(tmp, units.replace('/', '_'), t_s,
                                          inject(ref, per_g), units)
            fig = judge(rec, result, ref)
            outs[units] = out
            print(f'mobgap lower back, {fig["rate_hz"]:.1f} Hz, in {units}: error '
                  f'{fig["error_mg"]:.1f} mg vs floor {fig["floor_mg"]:.1f} mg (ratio '
                  f'{fig["ratio"]:.2f}, target <= 1.3; uncalibrated {fig["uncalibrated_mg"]:.1f}'
                  f' mg; axes {fig["axes"]}, offsets learned {fig["learned_offsets"]}; '
                  f'{fig["messages"]} messages, {fig["lost"]} lost); with every offset known '
                  f'in hindsight the floor would be {fig["floor_offsets_known_mg"]:.1f} mg '
                  f'(ratio {fig["ratio_offsets_known"]:.2f})')
            tag = 'g' if units == 'g' else 'si'
            for key in ('error_mg', 'floor_mg', 'ratio', 'uncalibrated_mg',
                        'floor_offsets_known_mg', 'ratio_offsets_known'):
                res.figures[f'mobgap_{tag}_{key}'] = round(float(fig[key]), 4)
        a, b = np.asarray(outs['g'].calibrated), np.asarray(outs['m/s^2'].calibrated)
        rel = float(np.max(np.abs(a - b)) / np.max(np.abs(a)))
        same_flags = bool(np.array_equal(outs['g'].active, outs['m/s^2'].active))
        print(f'mobgap: calibrated output in g vs from m/s^2 input: largest difference '
              f'{rel:.2e} relative (target <= 1e-9); flags identical: {same_flags}')
        res.figures['mobgap_g_vs_si_max_rel_diff'] = rel
        res.figures['mobgap_g_vs_si_flags_identical'] = same_flags
        data = load_imucal_session(DATA / 'imucal_six_position')
        rec, result, out = replay_csv(tmp, 'imucal', data['t_s'],
                                      inject(data['nominal_g'], STANDARD_GRAVITY), 'm/s^2',
                                      window_seconds=0.5)
        fig = judge(rec, result, data['ref_g'])
        print(f'imucal six-position, {fig["rate_hz"]:.1f} Hz, in m/s^2 (window_seconds 0.5): '
              f'error {fig["error_mg"]:.1f} mg vs floor {fig["floor_mg"]:.1f} mg (ratio '
              f'{fig["ratio"]:.2f}; uncalibrated {fig["uncalibrated_mg"]:.1f} mg; axes '
              f'{fig["axes"]})')
        for key in ('error_mg', 'floor_mg', 'ratio', 'uncalibrated_mg'):
            res.figures[f'imucal_si_{key}'] = round(float(fig[key]), 4)


if __name__ == '__main__':
    main()
