"""``accel-selfcal calibrate INPUT --method METHOD``: offline calibration of a recording.

INPUT is a bag, a CSV (compressed too), a Parquet, ``.npy`` / ``.npz`` or a device file
(Axivity ``.cwa``, ActiGraph ``.gt3x``, GENEActiv ``.bin``), or a folder of them (a
cohort: :mod:`accel_selfcal.cohort`). The text output says, beside the map, how good it
is (the still-window error before and after) and what the data could not give.

``--json`` prints one object, ``CalibrationMap.to_dict()`` (``method``, ``offset``,
``sensitivity``; for gravity ``identified`` and the posterior standard deviations
``offset_sd`` / ``sensitivity_sd`` (input units), ``offset_sd_g`` / ``gain_sd`` and
``prior_source``; ``model``: the model the data chose and why; ``temperature``: the
temperature slopes when that term was chosen) plus ``bag``, ``samples``, the settings
and, for a CSV or NumPy input, ``columns`` (the columns read; ``first_data_line`` for a
CSV without a header);
``--out FILE.yaml`` writes a params file giving the result as the calibrator's prior.
``--apply OUT`` writes the calibrated signal (:mod:`accel_selfcal.signal_out`: CSV,
compressed CSV, Parquet, or an MCAP bag with ``/accel/calibrated``) and adds ``apply``
(where, what) and actipy's ``error_before_mg`` / ``error_after_mg`` / ``still_windows``
(which every method but gravity, whose ``info`` holds its own, reports without it too).
Every input also reports ``input_units``, ``rate_hz`` and ``start`` (the first sample's
date-time; null where the times run from 0, with no date); a device file ``device``
(format, model, configured rate, range, the device's own calibration, damage read
around); a recording with a temperature ``temperature_c`` (min, median, max). Exit 3
with a reason when the data cannot support the method.
"""
import json
import sys
from pathlib import Path

import numpy as np
from accel_selfcal import cohort
from accel_selfcal.recordings import add_input_arguments, read_input
from accel_selfcal.tools.argtypes import add_detector_options, add_profile_options

METHODS = ('gietzelt2008', 'gravity', 'rotational')
_AXES = 'xyz'
#: What the gravity fit's per-axis state means, said truthfully (issue 15 item 8).
_AXIS_STATE = {'offset+gain': 'identified',
               'offset': 'offset estimated, sensitivity kept from the prior',
               'gain': 'sensitivity estimated, offset kept from the prior',
               'prior': 'kept from the prior'}


def add_arguments(parser):
    """Register the arguments of ``calibrate``."""
    parser.add_argument('bag', metavar='INPUT',
                        help='a bag (directory or .mcap with /accel/raw), a .csv (.gz, .xz, '
                             '.bz2, .zst), .parquet, .npy or .npz recording, a device file '
                             '(.cwa, .gt3x, .bin), or a folder or pattern of them '
                             '(docs/sensors.md, docs/cohort.md)')
    add_input_arguments(parser)
    parser.add_argument('--method', required=True, choices=METHODS,
                        help="the paper's self-calibration, the gravity sphere, or the "
                             'six-position (rotational) reference')
    parser.add_argument('--json', action='store_true',
                        help='print exactly one JSON object on standard output')
    cohort.add_arguments(parser)  # a directory, glob or list file: accel_selfcal/cohort.py
    parser.add_argument('--out', metavar='FILE.yaml',
                        help='write a ROS 2 params file (input_units, prior_offset, '
                             'prior_sensitivity: the result as the calibrator\'s prior)')
    parser.add_argument('--apply', metavar='OUT',
                        help='write the calibrated signal: t_ns, ax_g, ay_g, az_g (and '
                             'temperature_c) to OUT.csv[.gz|.xz|.bz2|.zst], OUT.parquet, or '
                             'OUT.mcap (/accel/raw and /accel/calibrated); in a cohort run a '
                             'folder, one file per recording (docs/calibrator.md)')
    add_detector_options(parser)
    add_profile_options(parser)
    parser.add_argument('--least-squares', action='store_true',
                        help='rotational: also fit the 12-parameter model (adds "matrix")')


def run(args):
    """Calibrate the bag and report; return the exit status."""
    if cohort.wanted(args):
        return cohort.run_cli('calibrate', args)
    from accel_selfcal.evaluation import default_settings

    from accel_selfcal.progress import cli_progress
    progress = cli_progress(args.json)   # bars on a terminal's stderr, not under --json
    if getattr(args, 'apply', None):
        from accel_selfcal.signal_out import check_target
        check_target(args.apply, [args.bag])   # a bad OUT is exit 2 before a long read
    # numba's import and first kernel load beside the read (its decode and copies release
    # the GIL): the same kernels, about 0.8 s of CPU no longer after the read
    from accel_selfcal.core import kernels
    kernels.preload()
    # a Parquet file the gravity fit calibrates and writes: read in passes, never whole
    from accel_selfcal.streamed import open_streamed
    streamed = open_streamed(args)
    fitted = streamed.calibrate(args.window_size, args.threshold, progress) \
        if streamed else None
    if fitted is not None:
        cal, used, window_size, threshold = fitted
        recording = streamed.head
        check_result(cal, recording.meta['input_units'], args.sensor_profile,
                     args.sensors_file or None)
    else:
        streamed = None
        recording = read_input(args.bag, args, progress=progress)
        window_size, threshold = default_settings(recording.rate_hz, args.window_size,
                                                  args.threshold)
        cal, used = calibrate_recording(recording, args.method, window_size, threshold,
                                        args.statistic, args.least_squares)
    if args.method == 'gravity' and cal.info.get('accepted') is False:
        from accel_selfcal.core.errors import InsufficientDataError
        raise InsufficientDataError(
            'gravity: the fit was refused (it would not lower the still-window error); '
            'the prior stays the best calibration: ' + str(cal.info.get('reason', '')).strip())
    result = cal.to_dict()
    info = result.get('info', {})
    if 'offset_sd_counts' in info:   # the gravity posterior (issue 10)
        result.update(offset_sd=info['offset_sd_counts'],
                      sensitivity_sd=info['sensitivity_sd_counts'],
                      offset_sd_g=info['offset_sd_g'], gain_sd=info['gain_sd'],
                      prior_source=info['prior_source'])
        if 'model' in info:   # the model the data chose, and why (issue 27)
            result['model'] = {k: info['model'][k] for k in ('chosen', 'reason')
                               if k in info['model']}
        if (info.get('temperature') or {}).get('used'):   # issue 28's temperature term
            result['temperature'] = {k: v for k, v in info['temperature'].items()
                                     if k != 'covariance_map_slopes'}
    result.update(bag=str(args.bag), samples=int(len(recording)), used_samples=used)
    if recording.meta.get('columns'):   # a CSV or NumPy input: which columns were read
        result['columns'] = recording.meta['columns']
    if args.method != 'rotational':
        result.update(window_size=int(window_size), threshold=float(threshold))
    if args.method == 'gietzelt2008':
        result['statistic'] = args.statistic
    if recording.true_calibration is not None:
        result['true_calibration'] = recording.true_calibration.to_dict()
    result.update(describe_input(recording))
    if getattr(args, 'apply', None):
        result.update(streamed.apply(cal, args.apply, progress) if streamed else
                      apply_calibration(recording, cal, args.apply, progress))
    elif args.method != 'gravity' and not streamed:
        # the gravity fit reports its own still-window error (info); the other methods get
        # actipy's, as --apply gives it: a map that makes the data worse is seen
        result.update(still_window_error(recording, cal))
    if args.out:
        _write_text(args.out, cal.to_params_yaml(
            input_units=recording.meta.get('input_units') or 'counts'))
    if args.json:
        sys.stdout.write(json.dumps(result, allow_nan=False) + '\n')
    else:
        sys.stdout.write(summary(result, args.out))
    return 0


def describe_input(recording):
    """Return what the JSON says about the input: units, rate, start, device, temperature."""
    out = {'input_units': recording.meta.get('input_units') or 'counts',
           'rate_hz': float(recording.rate_hz)}
    if len(recording):
        from accel_selfcal.recordings.devices import _iso
        t0 = int(recording.t_ns[0])
        # times from 0 (seconds since the recording began) carry no date: no start
        out['start'] = _iso(t0) if t0 >= ABSOLUTE_TIME_NS else None
    if recording.meta.get('device'):
        out['device'] = recording.meta['device']
    temp = recording.temperature
    if temp is not None and np.any(np.isfinite(temp)):
        ok = np.asarray(temp)[np.isfinite(temp)]
        out['temperature_c'] = {'min': float(ok.min()), 'median': float(np.median(ok)),
                                'max': float(ok.max()), 'samples': int(ok.size)}
    return out


def apply_calibration(recording, cal, out_path, progress=None):
    """Write the calibrated signal; return ``apply`` and actipy's errors for the JSON."""
    from accel_selfcal.evaluation import prior_of
    from accel_selfcal.signal_out import calibration_error_mg, write_calibrated
    # the error's pass (compiled, without the GIL where numba is) beside the write (Arrow's
    # encoding and the compressors release it too): on 2 cores the error costs no wall time
    import concurrent.futures
    with concurrent.futures.ThreadPoolExecutor(
            1, thread_name_prefix='calibration-error') as pool:
        errors = pool.submit(calibration_error_mg, recording, prior_of(recording), cal,
                             finite_rows(recording))
        written = write_calibrated(out_path, recording, cal, progress=progress)
        before, after, windows = errors.result()
    return {'apply': written, 'error_before_mg': before, 'error_after_mg': after,
            'still_windows': windows}


def still_window_error(recording, cal):
    """Return actipy's ``error_before_mg`` / ``error_after_mg`` / ``still_windows`` of a map.

    The prior as found (:func:`~accel_selfcal.evaluation.prior_of`) against ``cal`` on
    ``recording``; the errors are None where no 10 s window is still.
    """
    from accel_selfcal.evaluation import prior_of
    from accel_selfcal.signal_out import calibration_error_mg
    before, after, windows = calibration_error_mg(recording, prior_of(recording), cal,
                                                  finite_rows(recording))
    return {'error_before_mg': before, 'error_after_mg': after, 'still_windows': windows}


def finite_rows(recording):
    """Return the mask of the rows with three finite values, or None when all are finite.

    The readers count the rows that are not (``meta['non_finite_raw']``): a count of 0
    needs no pass over the samples; integer samples are finite.
    """
    raw = np.asarray(recording.raw)
    if raw.dtype.kind != 'f' or recording.meta.get('non_finite_raw') == 0:
        return None
    keep = np.isfinite(raw).all(axis=1)
    return None if keep.all() else keep


def calibrate_recording(recording, method, window_size, threshold, statistic='mean',
                        least_squares=False):
    """Return ``(CalibrationMap, samples used)`` of one method on a whole recording.

    Non-finite raw samples are left out (and counted in the second value's complement).

    Raises
    ------
    InsufficientDataError
        When the data cannot support the method.
    """
    from accel_selfcal.core.errors import InsufficientDataError
    from accel_selfcal.evaluation import gravity_prior_of

    raw = np.asarray(recording.raw)
    keep = finite_rows(recording)
    if keep is None:   # all finite: no copy of a long recording
        keep = np.ones(len(raw), bool)
    else:
        raw = raw[keep]
    if raw.shape[0] == 0:
        raise InsufficientDataError('the bag has no finite raw sample')
    if method == 'gietzelt2008':
        from accel_selfcal.core.selfcal import calibrate_gietzelt
        cal = calibrate_gietzelt(raw, window_size, threshold, statistic)
    elif method == 'gravity':
        from accel_selfcal.core.gravity import calibrate_gravity
        # the recording's temperature (degC per sample) where it has one: the temperature
        # term is then a candidate model (docs/gravity.md)
        temp = getattr(recording, 'temperature', None)
        temp = None if temp is None else np.asarray(temp, dtype=float)[keep]
        cal = calibrate_gravity(raw, window_size, threshold, gravity_prior_of(recording),
                                temperature=temp)
    elif method == 'rotational':
        from accel_selfcal.core.rotational import calibrate_rotational
        labels = None if recording.labels is None else np.asarray(recording.labels)[keep]
        cal = calibrate_rotational(raw, labels, fs=recording.rate_hz,
                                   least_squares=least_squares)
    else:
        raise ValueError(f'unknown method {method!r}; choose from {", ".join(METHODS)}')
    check_result(cal, recording.meta.get('input_units') or 'counts',
                 recording.meta.get('sensor_profile') or '',
                 recording.meta.get('sensors_file') or None)
    return cal, int(raw.shape[0])


def check_result(cal, input_units, profile='', sensors_file=None):
    """Refuse a result the calibrator would refuse to start from (exit 3, never written).

    The calibrator checks every map against its sensor profile's prior (the ZSTAR's
    datasheet nominal for counts: ``check_plausible``); a result outside that rule, such
    as the paper's method on too short a recording (a sensitivity of 0.7 counts/g), is
    InsufficientDataError with the rule's reason.
    """
    from accel_selfcal.core.calibration import check_plausible, ImplausibleCalibration
    from accel_selfcal.core.errors import InsufficientDataError
    from accel_selfcal.profiles import get_profile
    try:
        check_plausible(cal, get_profile(profile, input_units, sensors_file).prior,
                        f'{cal.method} result')
    except ImplausibleCalibration as exc:
        raise InsufficientDataError(f'{exc}; not written (the calibrator would refuse it '
                                    'as its prior)') from None


#: A first time at or past this (1973-03-03, 1e17 ns since 1970) is a date; an earlier one
#: is a recording's own clock from 0 (seconds since it began), and ``start`` is null.
ABSOLUTE_TIME_NS = 10**17

#: Fewer still windows than this (the six poses of a six-position session) and the text
#: output says the result rests on few of them.
THIN_STILL_WINDOWS = 6


def summary(result, out=None):
    """Return the human-readable form of a ``calibrate`` result."""
    lines = [f'recording: {result["bag"]} ({result["samples"]} samples, '
             f'{result["used_samples"]} used)',
             f'method: {result["method"]}' + _settings(result),
             '',
             'axis  offset (input units at 0 g)  sensitivity (input units per g)']
    identified = result.get('identified')
    axes = (result.get('info') or {}).get('axes') or {}
    sd_off, sd_sens = result.get('offset_sd'), result.get('sensitivity_sd')
    for i, axis in enumerate(_AXES):
        note = ''
        if sd_off is not None:
            note = (f'  (posterior sd {sd_off[i]:.3f} / {sd_sens[i]:.3f}; learned '
                    f'{100 * result["info"]["learned"][i]:.0f} % / '
                    f'{100 * result["info"]["learned"][i + 3]:.0f} % of the prior variance)')
        elif identified is not None:
            note = '  ' + _AXIS_STATE.get(axes.get(axis), 'identified' if identified[i]
                                          else 'kept from the prior')
        lines.append(f'{axis:4}  {result["offset"][i]:27.3f}  {result["sensitivity"][i]:31.3f}'
                     f'{note}')
    if sd_off is not None:
        lines.append(f'prior: {result["prior_source"]}')
    if result.get('model'):
        lines.append(f'model: {result["model"].get("reason", result["model"]["chosen"])}')
        if 'cross' in str(result['model'].get('chosen', '')):
            lines.append('  (the cross-axis terms are marginalised, not applied: the map '
                         'written and applied is the per-axis one above)')
    if 'matrix' in result:
        lines.append('matrix (applied after the per-axis map):')
        lines.extend('  ' + '  '.join(f'{v:9.5f}' for v in row) for row in result['matrix'])
    true = result.get('true_calibration')
    if true is not None:
        off = np.asarray(result['offset']) - np.asarray(true['offset'])
        gain = np.asarray(result['sensitivity']) / np.asarray(true['sensitivity']) - 1.0
        lines.append('')
        lines.append('against the simulator\'s true calibration: offset '
                     + ' '.join(f'{v:+.2f}' for v in off) + ' counts, sensitivity '
                     + ' '.join(f'{100 * v:+.1f}%' for v in gain))
    notes = quality_notes(result)
    if notes:
        lines.append('')
        lines.extend(notes)
    written = result.get('apply')
    if out or written:
        lines.append('')
    if out:
        lines.append(f'wrote {out}')
    if written:
        before, after = result.get('error_before_mg'), result.get('error_after_mg')
        if before is None or after is None:
            error = (f'; no still-window error: {result.get("still_windows", 0)} 10 s '
                     'windows still enough (sd under 13 mg)')
        else:
            error = (f'; error before {before:.1f} mg, after {after:.1f} mg over '
                     f'{result["still_windows"]} still windows')
        lines.append(f'wrote the calibrated signal to {written["path"]} '
                     f'({written["samples"]} samples{error})')
    return '\n'.join(lines) + '\n'


def quality_notes(result):
    """Return the lines that say how good a result is and what the data could not give.

    The still-window error before (the prior) and after (the map) over the windows the
    gravity fit used; an axis the data left at the prior; a fit resting on fewer than
    :data:`THIN_STILL_WINDOWS` still windows; a map that raises the error; a device file
    read around damaged blocks.
    """
    info = result.get('info') or {}
    lines = []
    errors = cohort.still_errors(result)   # the fit's own, else actipy's 10 s windows
    own = info.get('error_before_g') is not None and info.get('error_after_g') is not None
    windows = info.get('still_windows')   # the fit's still windows (gravity)
    if errors is not None:
        shown, kind = (windows, 'still window') if own else (result.get('still_windows'),
                                                             'still 10 s window')
        over = '' if shown is None else f' over {shown} {kind}{"" if shown == 1 else "s"}'
        lines.append(f'still-window error: {1000 * errors["before"]:.1f} mg with the prior, '
                     f'{1000 * errors["after"]:.1f} mg with this map{over}')
        if errors['after'] > errors['before']:
            lines.append('note: this map raises the still-window error: keep the prior')
    elif 'still_windows' in result and 'apply' not in result:
        lines.append('note: no 10 s window is still enough (sd under 13 mg on every axis) to '
                     'measure how good this map is')
    if windows is not None and windows < THIN_STILL_WINDOWS:
        lines.append(f'note: the fit rests on {windows} still window'
                     f'{"" if windows == 1 else "s"}: record longer, or still in more '
                     'orientations, for a calibration to trust')
    axes = info.get('axes') or {}
    left = [axis for axis in _AXES if axes.get(axis) == 'prior']
    if left:
        lines.append(f'note: {", ".join(left)} not identified by the still windows: '
                     '{} on the prior (record in more orientations)'.format(
                         'it leans' if len(left) == 1 else 'they lean'))
    damage = (result.get('device') or {}).get('damage')
    if damage:
        lines.append(f'note: {len(damage)} damaged block{"" if len(damage) == 1 else "s"} '
                     f'read around (the times have gaps there): {damage[0]}')
    return lines


def _settings(result):
    parts = []
    if 'window_size' in result:
        parts.append(f'window {result["window_size"]}')
        parts.append(f'threshold {result["threshold"]:g}')
    if 'statistic' in result:
        parts.append(f'statistic {result["statistic"]}')
    return f' ({", ".join(parts)})' if parts else ''


def _write_text(path, text):
    """Write ``text`` to ``path`` atomically (temp file in the same folder, rename)."""
    from accel_selfcal.state_store import write_text_atomic
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f'--out {path} is a directory')
    write_text_atomic(path, text)
