"""The calibrator's parameters: their specs, the pipeline settings they give, runtime sets.

Plain values in and out (no Node): the node declares :func:`profile_specs` (which choose
the sensor profile) then :func:`parameter_specs`, builds its PipelineConfig with
:func:`pipeline_config`, and answers a set request with :func:`tunable_changes` then
:func:`apply_changes`. ros/params.py is the ParamSpec machinery every node shares; the
prior the ``prior_*`` parameters give is ros/calibrator_prior.py's.
"""
import dataclasses

from rclpy.parameter import Parameter
from rcl_interfaces.msg import SetParametersResult

from accel_selfcal.core.pipeline import DEFAULT_WINDOW_S, PipelineConfig
from accel_selfcal.core.units import INPUT_UNITS, STANDARD_GRAVITY, window_samples
from accel_selfcal.profiles import get_profile
from accel_selfcal.ros import params
from accel_selfcal.ros.calibrator_input import RATE_PROBE

#: Runtime-tunable parameters and the pipeline setter each one goes to.
TUNABLE = {'window_size': 'set_window_size', 'threshold': 'set_threshold',
           'method': 'set_method'}

METHODS = ('gietzelt2008', 'gravity')
STATISTICS = ('median', 'mean')
OUTPUT_UNITS = ('g', 'm/s^2')


def _pipeline_defaults():
    """Return PipelineConfig's field defaults (the core chooses them; not repeated here)."""
    out = {}
    for field in dataclasses.fields(PipelineConfig):
        if field.default is not dataclasses.MISSING:
            out[field.name] = field.default
        elif field.default_factory is not dataclasses.MISSING:
            out[field.name] = field.default_factory()
    return out


def profile_specs():
    """Return the ParamSpecs that choose the sensor profile (declared before the others)."""
    return (
        params.ParamSpec('input_units', 'counts',
                         'unit of accel/raw: counts (ADC counts, the ZSTAR), g, or m/s^2 (an '
                         'IMU driver\'s imu/data_raw, REP-145)', choices=INPUT_UNITS,
                         read_only=True),
        params.ParamSpec('sensor_profile', '',
                         'sensor profile from the sensors file: prior, its spread, input '
                         'range, rate (empty: mma7260q_4g for counts, generic_mems for g '
                         'and m/s^2; docs/sensors.md)', read_only=True),
        params.ParamSpec('sensors_file', '',
                         'a YAML file of extra sensor profiles, added to the bundled '
                         'config/sensors.yaml (empty: the bundled ones only)', read_only=True),
    )


def parameter_specs(profile=None):
    """Return the calibrator's ParamSpecs.

    Detector defaults come from PipelineConfig; the input range, integer input and the
    expected rate from ``profile`` (a SensorProfile; default the ZSTAR at 4 g, whose values
    are the release-1 defaults). The profile-choosing specs (:func:`profile_specs`) come
    first.
    """
    d = _pipeline_defaults()
    if profile is None:
        profile = get_profile('', 'counts')
    da = Parameter.Type.DOUBLE_ARRAY
    return profile_specs() + (
        params.ParamSpec('window_size', 0,
                         'activity detector observation window in samples; 0 (default): '
                         'window_seconds at the rate measured from the stamps (runtime, '
                         'takes effect from the next window)', min_value=0, max_value=100000),
        params.ParamSpec('window_seconds', float(DEFAULT_WINDOW_S),
                         'detector window in seconds, used when window_size is 0 (the rate '
                         f'is the median of {RATE_PROBE} stamp steps, measured again while '
                         'it disagrees with their mean: a burst or a gap)',
                         min_value=0.01, max_value=3600.0, read_only=True),
        params.ParamSpec('threshold', float(d['threshold']),
                         'detector threshold s of equation (3): a window is passive when '
                         'm_i / m < s (runtime, from the next window)',
                         min_value=0.001, max_value=100.0),
        params.ParamSpec('method', str(d['method']),
                         'calibration published: gietzelt2008 (the paper) or gravity (runtime '
                         'switch; both learn all the time)', choices=METHODS),
        params.ParamSpec('statistic', str(d.get('statistic', 'median')),
                         'per-axis statistic of the self-calibration', choices=STATISTICS,
                         read_only=True),
        params.ParamSpec('output_units', 'g',
                         'unit of accel/calibrated: g (default, NOT REP-145) or m/s^2 '
                         '(REP-145)', choices=OUTPUT_UNITS, read_only=True),
        params.ParamSpec('horizon_windows', int(d.get('horizon_windows', 0)),
                         'forgetting horizon in windows (0 = remember everything)',
                         min_value=0, max_value=10_000_000, read_only=True),
        params.ParamSpec('warmup_windows', int(d.get('warmup_windows', 0)),
                         'active windows the paper\'s method learns from before its map '
                         'replaces the prior (until then the prior is published, flagged in '
                         'diagnostics)',
                         min_value=0, max_value=10_000_000, read_only=True),
        params.ParamSpec('gravity_warmup_windows', int(d.get('gravity_warmup_windows', 0)),
                         'still windows the gravity learner uses before its map replaces the '
                         'prior (0: from the first; its posterior carries the prior and its '
                         'sd says how sure it is)',
                         min_value=0, max_value=10_000_000, read_only=True),
        params.ParamSpec('prior_offset', None,
                         'prior offset per axis in input units (empty: the driver\'s '
                         'accel/factory_calibration, else the datasheet nominal)',
                         type=da, length=3, read_only=True),
        params.ParamSpec('prior_sensitivity', None,
                         'prior sensitivity per axis in input units per g (empty: as '
                         'prior_offset)', type=da, length=3, nonzero=True, read_only=True),
        params.ParamSpec('prior_offset_sd', None,
                         'standard deviation of prior_offset per axis in input units (the '
                         'posterior sd that `calibrate --out` writes); empty: the spread of '
                         'prior_offset_std_g or the profile', type=da, length=3,
                         min_value=0.0, max_value=1e9, read_only=True),
        params.ParamSpec('prior_sensitivity_sd', None,
                         'standard deviation of prior_sensitivity per axis in input units '
                         'per g (as prior_offset_sd)', type=da, length=3, min_value=0.0,
                         max_value=1e9, read_only=True),
        params.ParamSpec('prior_method', '',
                         'the model the prior comes from, as `calibrate --out` writes it '
                         '(gietzelt2008, gravity, rotational); shown in the log and '
                         'diagnostics', read_only=True),
        params.ParamSpec('prior_offset_std_g', 0.0,
                         'spread of the prior offsets in g (0: the sensor profile\'s)',
                         min_value=0.0, max_value=10.0, read_only=True),
        params.ParamSpec('prior_gain_std', 0.0,
                         'relative spread of the prior sensitivities (0: the sensor '
                         'profile\'s)', min_value=0.0, max_value=10.0, read_only=True),
        params.ParamSpec('prescale', str(d['prescale']),
                         "samples the paper's prescale length (equation 1) averages over: "
                         "active (the issue's reading) or all (the other reading)",
                         choices=('active', 'all'), read_only=True),
        params.ParamSpec('min_reference_g', float(d['min_reference_g']),
                         "floor under the detector's reference deviation m, in g (keeps a "
                         "resting start passive; 0 = the paper's detector)",
                         min_value=0.0, max_value=1.0, read_only=True),
        params.ParamSpec('integer_input', bool(profile.integer_input),
                         'input values are integer counts (exact histogram medians; default: '
                         'the sensor profile\'s)', read_only=True),
        params.ParamSpec('input_min', float(profile.input_min),
                         'smallest valid input value in input units; samples below are '
                         'dropped and counted (default: the sensor profile\'s)',
                         min_value=-1e9, max_value=1e9, read_only=True),
        params.ParamSpec('input_max', float(profile.input_max),
                         'largest valid input value in input units; samples above are '
                         'dropped and counted (default: the sensor profile\'s)',
                         min_value=-1e9, max_value=1e9, read_only=True),
        params.ParamSpec('expected_rate_hz', float(profile.rate_hz),
                         'nominal input rate: diagnostics frequency check, gap detection, '
                         'first window (default: the sensor profile\'s)',
                         min_value=0.01, max_value=100000.0, read_only=True),
        params.ParamSpec('gap_periods', 5.0,
                         'a stamp step longer than this many nominal periods is a gap: the '
                         'window in progress is reset, what was learned is kept',
                         min_value=1.5, max_value=1e6, read_only=True),
        params.ParamSpec('frame_id', '',
                         'expected header.frame_id of accel/raw (empty: the first one seen); '
                         'samples of another frame are dropped and counted', read_only=True),
        params.ParamSpec('state_file', '',
                         'calibration state file (empty: '
                         '$ROS_HOME/accel_selfcal/<node>_state.json)', read_only=True),
        params.ParamSpec('save_period_s', 60.0,
                         'period of state saves in seconds (0: only at shutdown and on the '
                         '~/save_calibration service)', min_value=0.0, max_value=86400.0,
                         read_only=True),
        params.ParamSpec('active_per_sample', False,
                         'accel/active as before release 3: one Bool after every calibrated '
                         'sample (reliable, volatile, paired by order) instead of the '
                         'current verdict on change (reliable, transient local, depth 1); '
                         'accel/activity_window is published either way', read_only=True),
        params.ParamSpec('input_qos_depth', 200,
                         'queue depth of the best-effort accel/raw subscription (a burst '
                         'deeper than this loses samples; counted in diagnostics lost_estimate)',
                         min_value=1, max_value=100000, read_only=True),
    )


#: Why a window_size of 1 is refused, at start-up and at runtime alike.
WINDOW_SIZE_1 = 'window_size must be 0 (from window_seconds) or in the range [2, 100000], got 1'


def pipeline_config(p, spread):
    """Return the PipelineConfig the parameter values ``p`` give.

    ``spread`` holds the learners' ``offset_std_g`` and ``gain_std`` (the sensor
    profile's with the prior's, ``SensorProfile.pipeline_fields``). A window_size of 0
    gives window_seconds at expected_rate_hz until the rate is measured.

    Raises
    ------
    ValueError
        If the values do not make a valid configuration (PipelineConfig's reason: an
        input_min not below input_max, say).
    """
    if p['window_size'] == 1:
        raise ValueError(WINDOW_SIZE_1)
    window = p['window_size'] or window_samples(p['window_seconds'], p['expected_rate_hz'])
    config = PipelineConfig(
        window_size=window, threshold=p['threshold'], method=p['method'],
        statistic=p['statistic'], horizon_windows=p['horizon_windows'],
        warmup_windows=p['warmup_windows'],
        gravity_warmup_windows=p['gravity_warmup_windows'], integer_input=p['integer_input'],
        input_min=p['input_min'], input_max=p['input_max'], prescale=p['prescale'],
        min_reference_g=p['min_reference_g'], offset_std_g=spread['offset_std_g'],
        gain_std=spread['gain_std'], rate_hz=float(p['expected_rate_hz']))
    return config


def _refused(reason):
    return SetParametersResult(successful=False, reason=reason)


def tunable_changes(specs_by_name, parameters, window_seconds, rate_hz):
    """Check a set request; return ``(result, changes, from_seconds)``.

    ``result`` is the SetParametersResult (a reason when refused); ``changes`` maps each
    runtime-tunable parameter asked for to its value, a window_size of 0 resolved to
    ``window_seconds`` at ``rate_hz`` (the measured rate, else the expected one), and
    ``from_seconds`` says that it was. Parameters that are not tunable pass the checks
    of their specs and change nothing here.
    """
    result = params.check_all(specs_by_name, parameters)
    if not result.successful:
        return result, {}, False
    changes = {p.name: p.value for p in parameters if p.name in TUNABLE}
    if not changes:
        return result, changes, False
    if changes.get('window_size') == 1:
        return _refused(WINDOW_SIZE_1), {}, False
    seconds = changes.get('window_size') == 0
    if seconds:  # back to window_seconds, at the measured (else expected) rate
        changes['window_size'] = window_samples(window_seconds, rate_hz)
    return result, changes, seconds


def output_scale(output_units):
    """Return the output unit per g of ``output_units``: 9.80665 for m/s^2, 1 for g."""
    return STANDARD_GRAVITY if output_units == 'm/s^2' else 1.0


def ends_probe(changes, from_seconds):
    """Return whether an applied set request ends a rate probe in progress.

    A window_size given in samples does: the window no longer depends on the rate. A
    window_size of 0 (``from_seconds``, resolved at the rate known so far) does not: the
    probe still sizes the window from the measured rate.
    """
    return 'window_size' in changes and not from_seconds


def window_text(window_size, window_seconds, rate_hz, expected_hz, probing):
    """Return how the log names the window in force.

    ``rate_hz`` is the rate measured from the stamps (None: not measured), ``probing``
    whether the rate probe still runs; without either the window was given in samples.

    >>> window_text(40, 2.0, None, 20.0, probing=True)
    '2 s = 40 samples at 20 Hz (expected; measured from the stamps next)'
    >>> window_text(50, 2.0, None, 20.0, probing=False)
    '50 samples'
    """
    if not probing and rate_hz is None:
        return f'{window_size} samples'
    return (f'{window_seconds:g} s = {window_size} samples at {rate_hz or expected_hz:g} Hz'
            + (' (expected; measured from the stamps next)' if probing else ''))


def apply_changes(pipeline, config, changes):
    """Apply tunable ``changes`` to ``pipeline``; return ``(result, the config now)``.

    All or nothing: a change the configuration or the pipeline refuses undoes those
    already applied, so a refused request leaves the pipeline and ``config`` as they were.
    """
    try:
        new = dataclasses.replace(config, **changes)
    except ValueError as exc:
        return _refused(str(exc)), config
    applied = []
    try:
        for name, value in changes.items():
            getattr(pipeline, TUNABLE[name])(value)
            applied.append(name)
    except ValueError as exc:
        for name in applied:  # undo, so a refused request leaves the node as it was
            getattr(pipeline, TUNABLE[name])(getattr(config, name))
        return _refused(str(exc)), config
    return SetParametersResult(successful=True), new
