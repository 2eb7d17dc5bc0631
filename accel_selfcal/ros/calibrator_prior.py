"""The prior the calibrator starts from: from its parameters, the sensor profile or the driver.

Plain values in and out (no Node): :func:`prior_from_params` reads the ``prior_*``
parameters (what ``calibrate --out`` writes) or falls back to the sensor profile's prior;
:func:`prior_spread` says with which spread the learners start; :func:`factory_map` checks
the driver's ``accel/factory_calibration``. Which prior wins at runtime (parameters over
the driver's over the profile's) is the node's rule, docs/calibrator.md.
"""
import numpy as np

from accel_selfcal.core.calibration import CalibrationMap, check_plausible
from accel_selfcal.core.pipeline import StreamingPipeline
from accel_selfcal.ros.calibrator_diagnostics import posterior_sd_values
from accel_selfcal.ros.diagnostics import format_value

#: Floors under a spread taken from a prior's posterior sd (as core/priors.py floors a
#: saved calibration's): 0.1 mg of offset, 0.001 % of gain.
MIN_OFFSET_SD_G = 1e-4
MIN_GAIN_SD = 1e-5


def prior_from_params(p, profile):
    """Return ``(CalibrationMap, source)`` of the prior the parameters ``p`` give.

    ``p`` maps the parameter names to their values (None: not given); ``profile`` is the
    SensorProfile in use. Without ``prior_offset`` and ``prior_sensitivity`` the prior is
    the profile's (source ``nominal`` or ``profile``); with them, source ``params``, and
    with ``prior_offset_sd`` and ``prior_sensitivity_sd`` as well the map carries that
    posterior sd (diagnostics show ``sd_source`` posterior).

    Raises
    ------
    ValueError
        If only one of a pair is given, or an sd without its prior.
    """
    offset, sens = p['prior_offset'], p['prior_sensitivity']
    off_sd, sens_sd = p['prior_offset_sd'], p['prior_sensitivity_sd']
    if offset is None and sens is None:
        if off_sd is not None or sens_sd is not None:
            raise ValueError('prior_offset_sd and prior_sensitivity_sd need '
                             'prior_offset and prior_sensitivity')
        prior = profile.prior
        return prior, ('nominal' if prior.method == 'nominal' else 'profile')
    if offset is None or sens is None:
        raise ValueError('give both prior_offset and prior_sensitivity, or neither')
    if (off_sd is None) != (sens_sd is None):
        raise ValueError('give both prior_offset_sd and prior_sensitivity_sd, or neither')
    method = p['prior_method'] or 'prior'
    info = {}
    if off_sd is not None:
        # the file's posterior sd: what diagnostics report (sd_source posterior)
        scale = np.abs(np.asarray(sens, dtype=float))
        info = {'offset_sd_counts': [float(v) for v in off_sd],
                'sensitivity_sd_counts': [float(v) for v in sens_sd],
                'offset_sd_g': (np.asarray(off_sd) / scale).tolist(),
                'gain_sd': (np.asarray(sens_sd) / scale).tolist(),
                'prior_source': 'params file'}
    return CalibrationMap(offset, sens, method=method, info=info), 'params'


def prior_spread(p, prior):
    """Return ``(offset_std_g, gain_std)`` of the prior: given, from its sd, or None.

    ``prior_offset_std_g`` / ``prior_gain_std`` win where set; else a prior given with
    its standard deviations (``prior_offset_sd``, ``prior_sensitivity_sd``, what
    ``calibrate --out`` writes) starts the learners with exactly that spread (floored at
    :data:`MIN_OFFSET_SD_G` and :data:`MIN_GAIN_SD`); else None (the sensor profile's).
    """
    info = prior.info or {}
    offset = p['prior_offset_std_g'] or None
    gain = p['prior_gain_std'] or None
    if offset is None and 'offset_sd_g' in info:
        offset = np.maximum(np.asarray(info['offset_sd_g'], dtype=float),
                            MIN_OFFSET_SD_G).tolist()
    if gain is None and 'gain_sd' in info:
        gain = np.maximum(np.asarray(info['gain_sd'], dtype=float), MIN_GAIN_SD).tolist()
    return offset, gain


def prior_text(prior, source, config):
    """Return the log line that says which prior and which spread the node starts from."""
    sd = posterior_sd_values(prior)
    own = f'the {source} prior\'s own'   # None: the spread the prior's source gives
    offset = own if config.offset_std_g is None else f'{format_value(config.offset_std_g)} g'
    gain = own if config.gain_std is None else format_value(config.gain_std)
    spread = f'learners start with offset sd {offset}, gain sd {gain}'
    what = (f'prior from {source} ({prior.method}): offset '
            f'{format_value(prior.offset.tolist())}, sensitivity '
            f'{format_value(prior.sensitivity.tolist())}')
    if sd['sd_source'] == 'posterior':
        return (f'{what}; its posterior sd from the params file: offset '
                f'{format_value(sd["offset_sd_g"])} g, gain '
                f'{format_value(sd["gain_sd"])}; {spread}')
    return f'{what}; {spread}'


def factory_map(data, sanity_ref):
    """Return the CalibrationMap of an ``accel/factory_calibration`` message's data.

    Six numbers: offset per axis then sensitivity per axis, ZSTAR counts.

    Raises
    ------
    ValueError
        If there are not six numbers or the map is implausible next to ``sanity_ref``.
    """
    data = list(data)
    if len(data) != 6:
        raise ValueError(f'expected 6 values, got {len(data)}')
    factory = CalibrationMap(data[:3], data[3:], method='factory')
    check_plausible(factory, sanity_ref, 'accel/factory_calibration')
    return factory


def same_map(a, b):
    """Return whether two maps have the same offset and sensitivity."""
    return (np.array_equal(a.offset, b.offset) and np.array_equal(a.sensitivity, b.sensitivity))


#: Why an accel/factory_calibration map is not taken (factory_refusal's kinds).
FACTORY_KEEP_PARAMS = 'params'
FACTORY_WRONG_UNITS = 'units'
FACTORY_SAME = 'same'


def factory_refusal(factory, prior, prior_source, input_units):
    """Return why the driver's (checked) map ``factory`` does not become the prior, or None.

    The rule (docs/calibrator.md): a prior from the parameters stays in force
    (``'params'``); the driver's map is in ZSTAR counts, so an input in other units keeps
    its prior (``'units'``); the driver's map already in force changes nothing
    (``'same'``). None: it becomes the prior.
    """
    if prior_source == 'params':
        return FACTORY_KEEP_PARAMS
    if input_units != 'counts':
        return FACTORY_WRONG_UNITS
    if prior_source == 'factory' and same_map(factory, prior):
        return FACTORY_SAME
    return None


def with_prior(pipeline, prior):
    """Return a new StreamingPipeline under ``prior`` that keeps what ``pipeline`` learned.

    Same configuration; once a sample was seen, the learned state is carried over (the
    learners fall back to the new prior where they must). Before any sample, a fresh
    pipeline is exactly one started with this prior (the learners' bins and scales derive
    from it), so nothing is carried.

    Raises
    ------
    ValueError, StateError
        If the state does not fit the new prior.
    """
    new = StreamingPipeline(pipeline.config, prior)
    if pipeline.detector.samples_seen:
        new.set_state(pipeline.get_state())
    return new
