"""The evaluation of a recording: the paper's figures and ours, as numbers (no I/O).

For each method (``gietzelt2008`` and ``gravity`` in batch over the whole recording, and
``streaming``: the bag's own ``/accel/calibrated`` when it has one, else the core
StreamingPipeline run over the raw samples as the calibrator node runs it) this gives the
mean absolute error per triaxial value (:func:`accel_selfcal.core.metrics.mean_abs_error`,
``mode='norm'`` by default) against the truth and against the rotational reference, per
activity label (the paper's Table I), in the lying phase, GGIR's still-window gravity
error, and the activity detector's agreement with the labels. A figure the recording
cannot give (no truth, no reference, no label) is None.

``tools/evaluate.py`` is the command line over :func:`evaluate_recording`, and
``plots.py`` draws the :class:`Evaluation`'s series.
"""
from dataclasses import dataclass, field

import numpy as np

from accel_selfcal.core import metrics
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.types import Recording
from accel_selfcal.core.units import STANDARD_GRAVITY

#: The methods evaluated by default, in report order.
DEFAULT_METHODS = ('gietzelt2008', 'gravity', 'streaming')
#: Every method name understood (the last three are baselines and the simulator's oracle).
METHODS = DEFAULT_METHODS + ('rotational', 'nominal', 'factory', 'oracle')
#: GGIR's still window: 10 s.
STILL_WINDOW_S = 10.0
#: Labels of the six-position poses (the turns between them are not judged).
_TURN_LABELS = ('turn', 'transition')
#: Samples per block of the in-process stream (the output is the same for any split); the
#: posterior's spread is read once per block.
_STREAM_BLOCK = 2048


@dataclass
class Evaluation:
    """What :func:`evaluate_recording` found.

    Attributes
    ----------
    report : dict
        The ``evaluate --json`` object (interfaces.md schema plus details).
    t_s : ndarray, shape (K,)
        Time of the evaluated (finite) samples, in s from the first.
    raw : ndarray, shape (K, 3)
        The evaluated raw samples.
    labels : ndarray of str or None
        Base label (before the colon) per evaluated sample.
    detector_active : ndarray of bool or None
        The batch detector's per-sample verdict.
    outputs : dict
        Method name -> calibrated output (K, 3) in g.
    truth_g : ndarray or None
        Truth for the evaluated samples.
    reference_g : ndarray or None
        The rotational reference applied to the evaluated samples.
    calibrations : dict
        Method name -> CalibrationMap (the final one for ``streaming``).
    output_sd_g : dict
        Method name -> (K,) the spread (g) of one calibrated sample the method stated while
        it ran: for ``streaming``, the square root of the trace of
        :meth:`StreamingPipeline.output_covariance` (the posterior of the map in force plus
        the still-window noise; the prior's spread before anything is learned), read at
        the start of each block. Filled where known (see ``posterior``).
    floor_g : ndarray or None
        The floor: the simulator's true map at each sample's temperature applied to the raw
        samples (:func:`accel_selfcal.sim.scenarios.oracle_g`), for simulated recordings.
    """

    report: dict
    t_s: np.ndarray
    raw: np.ndarray
    labels: object = None
    detector_active: object = None
    outputs: dict = field(default_factory=dict)
    truth_g: object = None
    reference_g: object = None
    calibrations: dict = field(default_factory=dict)
    output_sd_g: dict = field(default_factory=dict)
    floor_g: object = None


def default_settings(rate_hz=None, window_size=None, threshold=None):
    """Return ``(window_size, threshold)``: the calibrator's defaults (PipelineConfig).

    With ``rate_hz`` the window is the calibrator's 2 s (``DEFAULT_WINDOW_S``) at that
    rate, as the node sizes it from the stamps (40 samples at 20 Hz, 200 at 100 Hz).
    ``window_size`` and ``threshold``, where given (the command line's), replace them.
    """
    from accel_selfcal.core.pipeline import DEFAULT_WINDOW_S, PipelineConfig
    from accel_selfcal.core.units import window_samples
    config = PipelineConfig()
    if window_size is None:
        window_size = int(config.window_size) if rate_hz is None else \
            window_samples(DEFAULT_WINDOW_S, rate_hz)
    return window_size, float(config.threshold) if threshold is None else threshold


def input_units(recording):
    """Return the unit of a recording's raw samples: ``counts`` (default), ``g``, ``m/s^2``."""
    return str(recording.meta.get('input_units') or 'counts')


def profile_of(recording):
    """Return the SensorProfile of a recording: ``--sensor-profile`` or its unit's default."""
    from accel_selfcal.profiles import get_profile
    return get_profile(recording.meta.get('sensor_profile') or '', input_units(recording),
                       recording.meta.get('sensors_file') or None)


def pipeline_config(recording, **changes):
    """Return the PipelineConfig the calibrator would run this recording with.

    The input range, integer input and prior spread are the default sensor profile's for
    the recording's unit (:func:`input_units`; config/sensors.yaml), so a recording in g
    or m/s^2 is streamed as the node streams it with ``input_units`` set.
    """
    from accel_selfcal.core.pipeline import PipelineConfig
    fields = profile_of(recording).pipeline_fields()
    fields.update(changes)
    return PipelineConfig(**fields)


def base_labels(labels):
    """Return the label before the colon per sample (``lie:left`` -> ``lie``), as str."""
    labels = np.asarray(labels, dtype=object)
    if labels.size == 0:
        return labels.astype(str)
    uniq, inverse = label_codes(labels)
    base = np.asarray([str(u).split(':', 1)[0] for u in uniq], dtype=object)
    return base[inverse]


def label_codes(labels):
    """Return ``(unique labels, code per sample)`` like ``np.unique(..., return_inverse)``.

    Labels come in runs, so only the run heads are sorted (a recording's 72 000 labels are
    a few hundred runs): much faster than sorting every sample's string.
    """
    labels = np.asarray(labels, dtype=object).reshape(-1)
    if labels.size == 0:
        return np.asarray([], dtype=object), np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.concatenate(([True], labels[1:] != labels[:-1])))
    heads = np.asarray([str(v) for v in labels[starts]], dtype=object)
    uniq, head_codes = np.unique(heads.astype(str), return_inverse=True)
    codes = np.repeat(head_codes.reshape(-1), np.diff(np.append(starts, labels.size)))
    return uniq.astype(object), codes


def reference_calibration(reference):
    """Return the rotational reference calibration of a six-position Recording.

    A CalibrationMap is returned unchanged. Poses come from the labels when the
    recording has them, else they are found in the data.

    Raises
    ------
    InsufficientDataError
        When a pose is missing.
    """
    from accel_selfcal.core.rotational import calibrate_rotational

    if reference is None or isinstance(reference, CalibrationMap):
        return reference
    raw, keep = _finite(reference.raw)
    labels = None if reference.labels is None else np.asarray(reference.labels)[keep]
    return calibrate_rotational(raw, labels, fs=reference.rate_hz)


def evaluate_recording(recording, reference=None, methods=DEFAULT_METHODS, window_size=None,
                       threshold=None, statistic='mean', mode='norm', name=None,
                       progress=None, posterior=False):
    """Evaluate the calibration methods on a recording.

    Parameters
    ----------
    recording : Recording
        The recording to calibrate; truth, labels, factory calibration and a replayed
        ``calibrated`` stream are used where present.
    reference : Recording or CalibrationMap, optional
        A six-position recording of the same sensor (its rotational calibration is the
        reference), or the reference calibration itself.
    methods : sequence of str
        Any of :data:`METHODS`.
    window_size, threshold : optional
        The detector's settings; default the calibrator's (PipelineConfig).
    statistic : {'mean', 'median'}
        Step 1's statistic of the paper's method.
    mode : {'norm', 'sum'}
        How a triaxial error becomes one number (:func:`metrics.mean_abs_error`).
    name : str, optional
        What to call the recording in the report (``bag``); default its source.
    progress : Progress, optional
        Advanced once per streamed sample (when ``streaming`` runs the pipeline).
    posterior : bool
        Also give ``output_sd_g['streaming']`` when the stream is the bag's own (the core
        pipeline run over the raw samples for its posterior: one more pass, for a plot).

    Returns
    -------
    Evaluation

    Raises
    ------
    InsufficientDataError
        When no method could calibrate, or the reference's poses are missing.
    ValueError
        On an unknown method or bad settings.
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f'unknown method(s) {", ".join(unknown)}; choose from '
                         f'{", ".join(METHODS)}')
    if mode not in metrics.MODES:
        raise ValueError(f"mode must be 'norm' or 'sum', got {mode!r}")
    window_size, threshold = default_settings(recording.rate_hz, window_size, threshold)
    raw, keep = _finite(recording.raw)
    n = raw.shape[0]
    if n == 0:
        raise InsufficientDataError('the recording has no finite raw sample')
    t_ns = np.asarray(recording.t_ns)[keep]
    truth = _subset(recording.truth_g, keep)
    labels = None if recording.labels is None else base_labels(np.asarray(recording.labels)[keep])
    ref_cal = reference_calibration(reference)
    ref_g = None if ref_cal is None else ref_cal.apply(raw)

    from accel_selfcal.core.detector import detect_activity
    detection = detect_activity(raw, window_size, threshold)
    evaluation = Evaluation(report={}, t_s=(t_ns - t_ns[0]) / 1e9, raw=raw, labels=labels,
                            detector_active=detection.sample_active, truth_g=truth,
                            reference_g=ref_g, floor_g=_floor(recording, keep))
    entries = {}
    streaming_active = None
    for method in methods:
        try:
            cal, g, active, sd = _run_method(method, recording, raw, keep, window_size,
                                             threshold, statistic, ref_cal, progress,
                                             posterior)
        except InsufficientDataError as exc:
            entries[method] = _empty_entry(str(exc))
            continue
        if method == 'streaming':
            streaming_active = active
        if sd is not None:
            evaluation.output_sd_g[method] = sd
        evaluation.outputs[method] = g
        if cal is not None:
            evaluation.calibrations[method] = cal
        entries[method] = _entry(g, truth, ref_g, labels, mode, recording.rate_hz, cal)
    if entries and all(e['error'] for e in entries.values()):
        reasons = '; '.join(f'{m}: {e["error"]}' for m, e in entries.items())
        raise InsufficientDataError(f'no method could calibrate this recording ({reasons})')

    report = {
        'bag': str(name if name is not None else recording.meta.get('source', '')),
        'samples': int(len(recording)),
        'evaluated_samples': int(n),
        'duration_s': float((t_ns[-1] - t_ns[0]) / 1e9) if n > 1 else 0.0,
        'window_size': int(window_size),
        'threshold': float(threshold),
        'error_mode': mode,
        'reference_vs_truth_g': _mae(ref_g, truth, mode),
        'reference_on_own_recording_vs_truth_g': _reference_own_error(reference, ref_cal,
                                                                      mode),
        'reference': None if ref_cal is None else ref_cal.to_dict(),
        'streaming_source': None if 'streaming' not in methods else
        ('bag' if recording.calibrated is not None else 'pipeline'),
        # what ran, so a table can say it: the paper's step 1 statistic, and whether the
        # rotational reference came from a six-position recording given with --reference
        'statistic': statistic,
        'reference_used': ref_cal is not None,
        'method_labels': {m: method_label(m, statistic, recording.calibrated is not None)
                          for m in methods},
        'methods': entries,
        'detector': _detector_report(detection, labels, streaming_active),
        'segments': _segments(evaluation, mode),
    }
    evaluation.report = _finite_or_none(report)
    return evaluation


# -- methods ------------------------------------------------------------------------------
def method_label(method, statistic='mean', streaming_from_bag=False):
    """Return a row label that says what ran (which statistic, pipeline or node).

    >>> method_label('gietzelt2008', 'median')
    'gietzelt2008 (median)'
    >>> method_label('streaming', streaming_from_bag=True)
    "streaming (node: the bag's /accel/calibrated)"
    >>> method_label('streaming')
    'streaming (pipeline, in process)'
    """
    if method == 'gietzelt2008':
        return f'gietzelt2008 ({statistic})'
    if method == 'streaming':
        return ("streaming (node: the bag's /accel/calibrated)" if streaming_from_bag
                else 'streaming (pipeline, in process)')
    return method


def _run_method(method, recording, raw, keep, window_size, threshold, statistic, ref_cal,
                progress, posterior=False):
    """Return ``(calibration or None, output g (K, 3), active flags or None, sd or None)``."""
    if method == 'streaming':
        return _streaming(recording, raw, keep, window_size, threshold, progress, posterior)
    return (*_run_batch(method, recording, raw, keep, window_size, threshold, statistic,
                        ref_cal), None)


def _run_batch(method, recording, raw, keep, window_size, threshold, statistic, ref_cal):
    """Return ``(calibration, output g, None)`` of a method that is not ``streaming``."""
    if method == 'gietzelt2008':
        from accel_selfcal.core.selfcal import calibrate_gietzelt
        cal = calibrate_gietzelt(raw, window_size, threshold, statistic)
        return cal, cal.apply(raw), None
    if method == 'gravity':
        from accel_selfcal.core.gravity import calibrate_gravity
        from accel_selfcal.core.gravity.temperature import apply_temperature
        temp = getattr(recording, 'temperature', None)
        temp = None if temp is None else np.asarray(temp, dtype=float)[keep]
        cal = calibrate_gravity(raw, window_size, threshold, gravity_prior_of(recording),
                                temperature=temp)
        return cal, (cal.apply(raw) if temp is None else apply_temperature(cal, raw, temp)), None
    if method == 'rotational':
        if ref_cal is None:
            raise InsufficientDataError('rotational needs a reference recording')
        return ref_cal, ref_cal.apply(raw), None
    if method == 'nominal':
        cal = CalibrationMap.nominal()
        return cal, cal.apply(raw), None
    if method == 'factory':
        if recording.factory is None:
            raise InsufficientDataError('the recording has no factory calibration')
        return recording.factory, recording.factory.apply(raw), None
    if recording.true_calibration is None:  # oracle
        raise InsufficientDataError('the recording has no true calibration')
    cal = recording.true_calibration
    return cal, cal.apply(raw), None


def prior_of(recording):
    """Return the prior a calibrator would start from: factory if known, else the profile's.

    The profile is the one chosen (``--sensor-profile``, :func:`profile_of`), else the
    default one of the recording's unit: the MMA7260Q nominal for counts, the driver's own
    scaling (offset 0, 1 g = 1 g or 9.80665 m/s^2) for SI.
    """
    if recording.factory is not None:
        return recording.factory
    if input_units(recording) == 'counts' and not recording.meta.get('sensor_profile'):
        return CalibrationMap.nominal()
    return profile_of(recording).prior


def gravity_prior_of(recording):
    """Return the gravity estimator's prior: :func:`prior_of` with its honest spread.

    In counts, the spread its source gives (``core/priors.py``: factory or datasheet);
    in g or m/s^2, the profile's spread (``config/sensors.yaml``: the chosen one, else the
    default of that unit).
    """
    from accel_selfcal.core.priors import Prior, prior_for
    cal = prior_of(recording)
    if input_units(recording) == 'counts':
        return prior_for(cal)
    prof = profile_of(recording)
    if prof.offset_std_g is None or prof.gain_std is None:
        return prior_for(cal)
    return Prior(cal, prof.offset_std_g, prof.gain_std, f'profile {prof.name}')


def _streaming(recording, raw, keep, window_size, threshold, progress, posterior=False):
    if recording.calibrated is not None:
        g = np.asarray(recording.calibrated, dtype=float)[keep]
        if not np.all(np.isfinite(g)):
            raise InsufficientDataError("the bag's /accel/calibrated has non-finite values")
        g = _to_g(g)
        active = None if recording.active is None else np.asarray(recording.active)[keep]
        sd = _stream(recording, raw, window_size, threshold, keep=keep)[3] if posterior \
            else None
        return recording.meta.get('final_calibration'), g, active, sd
    pipeline, out, active, sd = _stream(recording, raw, window_size, threshold, progress,
                                        keep=keep)
    return pipeline.calibration, out, active, sd


def _stream(recording, raw, window_size, threshold, progress=None, keep=None):
    """Run the core pipeline over ``raw``; return ``(pipeline, g, active, sd per sample)``.

    A bag's ``/accel/temperature`` messages are given to the pipeline where the replay
    gives them to the calibrator node (:func:`temperature_steps`), so the two agree.
    """
    from accel_selfcal.core.pipeline import StreamingPipeline
    config = _with_settings(pipeline_config(recording), window_size, threshold)
    pipeline = StreamingPipeline(config, gravity_prior_of(recording))
    out = np.empty((raw.shape[0], 3))
    active = np.empty(raw.shape[0], dtype=bool)
    sd = np.empty(raw.shape[0])
    steps = temperature_steps(recording, keep)
    for start in range(0, raw.shape[0], _STREAM_BLOCK):
        end = min(start + _STREAM_BLOCK, raw.shape[0])
        sd[start:end] = np.sqrt(max(float(np.trace(pipeline.output_covariance())), 0.0))
        lo = start
        while lo < end:
            while steps and steps[0][0] <= lo:
                pipeline.set_temperature(steps.pop(0)[1])
            hi = min(end, steps[0][0]) if steps else end
            out[lo:hi], active[lo:hi] = pipeline.process(raw[lo:hi])
            lo = hi
        if progress is not None:
            progress.update(end - start)
    return pipeline, out, active, sd


def temperature_steps(recording, keep=None):
    """Return ``[(sample, degC)]``: where a bag's temperature messages reach the pipeline.

    A message at bag time T applies from the first raw sample after T in bag order, as
    the replay publishes it (:mod:`accel_selfcal.ros.replayer`); ``sample`` counts the
    samples ``keep`` keeps. [] when the recording has no ``temperature_messages``
    (``read_recording`` of a bag with ``/accel/temperature``).
    """
    msgs = (recording.meta or {}).get('temperature_messages')
    if not msgs or msgs.get('sample_index') is None:
        return []
    index = np.asarray(msgs['sample_index'], dtype=np.int64)
    kept = np.ones(len(recording), dtype=bool) if keep is None else np.asarray(keep, bool)
    before = np.concatenate([[0], np.cumsum(kept)])   # kept samples before each index
    pos = before[np.clip(index, 0, kept.shape[0])]
    return list(zip(pos.tolist(), np.asarray(msgs['degc'], dtype=float).tolist()))


def _floor(recording, keep):
    """Return the simulator's oracle output (the floor) for the kept samples, else None."""
    if recording.truth_g is None:
        return None
    try:
        from accel_selfcal.sim.scenarios import oracle_g
        return np.asarray(oracle_g(recording), dtype=float)[keep]
    except (ValueError, KeyError, TypeError, AttributeError):
        return None


def _with_settings(config, window_size, threshold):
    import dataclasses
    if dataclasses.is_dataclass(config):
        return dataclasses.replace(config, window_size=int(window_size),
                                   threshold=float(threshold))
    config.window_size = int(window_size)
    config.threshold = float(threshold)
    return config


def _to_g(g):
    """Return g; a stream published in m/s^2 (``output_units``) is converted."""
    norm = np.median(np.linalg.norm(g, axis=1)) if g.shape[0] else 1.0
    if norm > 0.5 * STANDARD_GRAVITY:
        return g / STANDARD_GRAVITY
    return g


# -- figures --------------------------------------------------------------------------------
def _entry(g, truth, ref_g, labels, mode, rate_hz, cal):
    per_label = None
    lying = None
    target = truth if truth is not None else ref_g
    if labels is not None and target is not None:
        err = _errors(g, target, mode)
        uniq, inverse = label_codes(labels)
        sums = np.bincount(inverse, weights=err, minlength=len(uniq))
        counts = np.bincount(inverse, minlength=len(uniq))
        per_label = {str(u): float(s / c) for u, s, c in zip(uniq, sums, counts) if c}
        lying = per_label.get('lie')
    window = max(2, int(round(STILL_WINDOW_S * float(rate_hz))))
    return {
        'error_vs_truth_g': _mae(g, truth, mode),
        'error_vs_reference_g': _mae(g, ref_g, mode),
        'lying_error_g': lying,
        'still_window_error_g': metrics.ggir_calibration_error(g, window_size=window),
        'per_label': per_label,
        'per_label_against': None if per_label is None else
        ('truth' if truth is not None else 'reference'),
        'calibration': None if cal is None else cal.to_dict(),
        'error': None,
    }


def _segments(evaluation, mode):
    """Return the paper's Table I: one row per run of a base label, errors per method.

    Errors are against the truth where there is one, else the reference; None without
    labels or without either.
    """
    labels = evaluation.labels
    target = evaluation.truth_g if evaluation.truth_g is not None else evaluation.reference_g
    if labels is None or labels.size == 0:
        return None
    change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [labels.size]])
    errors = {}
    if target is not None:
        for name, g in evaluation.outputs.items():
            csum = np.concatenate([[0.0], np.cumsum(_errors(g, target, mode))])
            errors[name] = (csum[stops] - csum[starts]) / (stops - starts)
    t_s = evaluation.t_s
    rows = []
    for k, (a, b) in enumerate(zip(starts, stops)):
        end = t_s[b] if b < t_s.size else t_s[-1] + (t_s[-1] - t_s[0]) / max(1, t_s.size - 1)
        rows.append({'label': str(labels[a]), 'begin_s': float(t_s[a]), 'end_s': float(end),
                     'samples': int(b - a),
                     'errors_g': {name: float(err[k]) for name, err in errors.items()}})
    return rows


def _empty_entry(reason):
    return {'error_vs_truth_g': None, 'error_vs_reference_g': None, 'lying_error_g': None,
            'still_window_error_g': None, 'per_label': None, 'per_label_against': None,
            'calibration': None, 'error': reason}


def _errors(g, ref, mode):
    diff = g - ref
    if mode == 'norm':
        return np.sqrt(np.einsum('ij,ij->i', diff, diff))
    return np.abs(diff).sum(axis=1)


def _mae(g, ref, mode):
    if g is None or ref is None:
        return None
    return metrics.mean_abs_error(g, ref, mode=mode)


def _reference_own_error(reference, ref_cal, mode):
    """Return the paper's 0.052 g: the reference on its own recording vs truth, no turns."""
    if not isinstance(reference, Recording) or reference.truth_g is None:
        return None
    raw, keep = _finite(reference.raw)
    truth = np.asarray(reference.truth_g, dtype=float)[keep]
    mask = np.ones(raw.shape[0], dtype=bool)
    if reference.labels is not None:
        labels = base_labels(np.asarray(reference.labels)[keep])
        mask = ~np.isin(labels, _TURN_LABELS)
    if not mask.any():
        return None
    return metrics.mean_abs_error(ref_cal.apply(raw), truth, mode=mode, mask=mask)


def _detector_report(detection, labels, streaming_active):
    out = {'agreement_with_labels': None, 'balanced_accuracy': None, 'sensitivity': None,
           'specificity': None, 'active_fraction': float(detection.sample_active.mean()),
           'windows': int(detection.n_windows), 'streaming_agreement_with_labels': None}
    if labels is None:
        return out
    score = metrics.detector_agreement(detection.sample_active, labels)
    out.update(agreement_with_labels=score['accuracy'],
               balanced_accuracy=score['balanced_accuracy'],
               sensitivity=score['sensitivity'], specificity=score['specificity'])
    if streaming_active is not None:
        out['streaming_agreement_with_labels'] = metrics.detector_agreement(
            streaming_active, labels)['accuracy']
    return out


def _finite_or_none(value):
    """Return ``value`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _finite(raw):
    arr = np.asarray(raw)
    if arr.dtype.kind == 'f':
        keep = np.isfinite(arr).all(axis=1)
        if not keep.all():
            return arr[keep], keep
    return arr, np.ones(arr.shape[0], dtype=bool)


def _subset(values, keep):
    if values is None:
        return None
    arr = np.asarray(values, dtype=float)[keep]
    return arr if np.all(np.isfinite(arr)) else None
