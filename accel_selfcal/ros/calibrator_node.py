"""CalibratorNode: ``accel/raw`` -> core pipeline -> ``accel/calibrated``, ``accel/active``.

A thin adapter (imu_tools' core / ROS split): every decision about activity and
calibration is the core pipeline's; this node checks the input, feeds the pipeline one
sample per message, publishes, reports diagnostics, serves runtime tuning and keeps the
pipeline's state on disk. See docs/calibrator.md.
"""
import collections
import dataclasses
import math
import struct
import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import Imu, Temperature
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from accel_selfcal.core.calibration import CalibrationMap, check_plausible
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.pipeline import DEFAULT_WINDOW_S, PipelineConfig, StreamingPipeline
from accel_selfcal.core.priors import prior_for
from accel_selfcal.core.units import INPUT_UNITS, STANDARD_GRAVITY, window_samples
from accel_selfcal.profiles import get_profile
from accel_selfcal.ros import params, startup
from accel_selfcal.ros.conversions import (calibrated_qos, LATCHED_QOS, ns_to_stamp,
                                           sensor_sub_qos, WINDOW_QOS)
from accel_selfcal.ros.diagnostics import (DIAGNOSTICS_TOPIC, ERROR, format_value,
                                           frequency_level, input_hardware_id, make_array,
                                           OK, status_message, status_prefix, status_tuple,
                                           WARN)
from accel_selfcal.ros.health import KindThrottle, LossCounter
from accel_selfcal.ros.name_claim import claim_name
from accel_selfcal.state_store import adopt_legacy, default_state_path, StateStore

NODE_NAME = 'accel_calibrator'
#: The stamped per-window activity (docs/interfaces.md): geometry_msgs/Vector3Stamped.
WINDOW_TOPIC = 'accel/activity_window'

#: What a dropped or suspicious input sample is counted as (diagnostics keys).
DROP_KINDS = ('non_finite', 'out_of_range', 'frame_id', 'repeated_stamp', 'backwards_stamp',
              'malformed', 'pipeline_error', 'non_finite_output', 'future_stamp')
#: Events that are counted but do not drop the sample.
EVENT_KINDS = ('gap', 'clock_reset', 'clock_jump')
#: A stamp further ahead of this node's clock is from the far future: dropped, never
#: published (clocks of two hosts may differ; by a minute they are not synchronised).
FUTURE_STAMP_S = 60.0

#: Runtime-tunable parameters and the pipeline setter each one goes to.
_TUNABLE = {'window_size': 'set_window_size', 'threshold': 'set_threshold',
            'method': 'set_method'}
#: Pipeline settings the saved accumulators depend on: a state saved under other values
#: is incompatible.
_STRUCTURAL = ('statistic', 'integer_input', 'input_min', 'input_max', 'horizon_windows',
               'prescale')

_METHODS = ('gietzelt2008', 'gravity')
_STATISTICS = ('median', 'mean')
_UNITS = ('g', 'm/s^2')
#: Accepted stamp steps whose median gives the input rate (window_seconds -> samples).
RATE_PROBE = 8
#: A probe is believed when its median step and its mean step (span / steps) agree within
#: this ratio: a regular stream at any rate passes at once; a probe that holds a stall and
#: the catch-up burst after it (stamps taken on arrival), or a gap, does not.
RATE_PROBE_AGREEMENT = 1.25
#: ... and when it lies within this factor of expected_rate_hz, or agrees (as above) with
#: the probe before it: a probe made only of a burst (a publisher catching up) is regular
#: but far from the expected rate, and a wrong expected_rate_hz costs one probe more.
RATE_PROBE_EXPECTED = 10.0
#: Probes taken before the median of their medians is used anyway (with a warning).
RATE_PROBE_MAX = 5


def _within(a, b, ratio):
    """Return whether two positive values are within ``ratio`` of each other."""
    return max(a, b) <= ratio * min(a, b)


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
                         'switch; both learn all the time)', choices=_METHODS),
        params.ParamSpec('statistic', str(d.get('statistic', 'median')),
                         'per-axis statistic of the self-calibration', choices=_STATISTICS,
                         read_only=True),
        params.ParamSpec('output_units', 'g',
                         'unit of accel/calibrated: g (default, NOT REP-145) or m/s^2 '
                         '(REP-145)', choices=_UNITS, read_only=True),
        params.ParamSpec('horizon_windows', int(d.get('horizon_windows', 0)),
                         'forgetting horizon in windows (0 = remember everything)',
                         min_value=0, max_value=10_000_000, read_only=True),
        params.ParamSpec('warmup_windows', int(d.get('warmup_windows', 0)),
                         'windows to learn from before the learned calibration replaces the '
                         'prior (until then the prior is published, flagged in diagnostics)',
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


class _Cdr:
    """Precompiled struct layouts of the Imu fields the node reads or writes."""

    def __init__(self, order):
        self.u32 = struct.Struct(order + 'I')
        self.vec3 = struct.Struct(order + '3d')
        self.cov = struct.Struct(order + '9d')


_CDR_LE = _Cdr('<')
_CDR_BE = _Cdr('>')
#: sensor_msgs/Imu in CDR: 4-byte encapsulation, stamp (8), frame_id (4 + n + NUL), pad
#: to 8, then 37 doubles: orientation (4), its covariance (9), angular velocity (3) and
#: covariance (9), linear acceleration (3) and covariance (9).
_IMU_TAIL = 37 * 8
_MIN_IMU_CDR = 16 + 1 + _IMU_TAIL
_ACC_FROM_END = 12 * 8
_COV_FROM_END = 9 * 8
_ZERO_COV = bytes(_COV_FROM_END)


class _Layout:
    """A checked message's layout: what the per-message path then reads without checking.

    ``head`` is the frame_id block (its length and bytes, NUL included) from byte 12;
    ``fields`` unpacks stamp and linear_acceleration from byte 4 in one call.
    """

    __slots__ = ('n', 'order', 'head', 'acc', 'cdr', 'fields')

    def __init__(self, data, cdr, flen):
        n = len(data)
        self.n = n
        self.order = data[1]
        self.head = bytes(data[12:16 + flen])
        self.acc = n - _ACC_FROM_END
        self.cdr = cdr
        self.fields = struct.Struct(cdr.u32.format[0] + f'iI{self.acc - 12}x3d')


_TRUE_CDR = serialize_message(Bool(data=True))
_FALSE_CDR = serialize_message(Bool(data=False))


def _flatten(mapping, prefix=''):
    """Yield ``(dotted.key, value)`` for a nested dict (diagnostics key/value pairs)."""
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            yield from _flatten(value, name + '.')
        else:
            yield name, value


def _posterior_sd_values(cal):
    """Return the diagnostics keys of the map's posterior standard deviations (issue 10).

    ``offset_sd`` / ``sensitivity_sd`` in input units (like ``offset``/``sensitivity``),
    ``offset_sd_g`` and ``gain_sd`` (relative); for a map without a posterior (the
    paper's method, the prior in warm-up) the spread its source gives (core/priors.py).
    """
    info = cal.info or {}
    if 'offset_sd_counts' in info:
        off, sens = info['offset_sd_counts'], info['sensitivity_sd_counts']
    else:
        std = prior_for(cal).std
        off, sens = std[:3].tolist(), std[3:].tolist()
    scale = np.abs(cal.sensitivity)
    return {'offset_sd': [float(v) for v in off], 'sensitivity_sd': [float(v) for v in sens],
            'offset_sd_g': (np.asarray(off) / scale).tolist(),
            'gain_sd': (np.asarray(sens) / scale).tolist(),
            'sd_source': 'posterior' if 'offset_sd_counts' in info else 'prior'}


def _same_map(a, b):
    """Return whether two maps have the same offset and sensitivity."""
    return (np.array_equal(a.offset, b.offset) and np.array_equal(a.sensitivity, b.sensitivity))


class CalibratorNode(Node):
    """The calibration node: live calibrated acceleration and activity flag.

    Parameters
    ----------
    diagnostics_timer : bool
        True (default): the node publishes its own statuses on ``/diagnostics`` at 1 Hz.
        False: no timer and no ``/diagnostics`` publisher of its own; whoever hosts the
        node (the fleet) calls :meth:`diagnostic_statuses` once a period and publishes
        them, the same statuses with the same names.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``,
        ``namespace``...).

    Raises
    ------
    ValueError
        If a start-up parameter is invalid (the reason names it).
    """

    def __init__(self, diagnostics_timer=True, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        first = params.declare(self, profile_specs())
        self._units = first['input_units']
        self._profile = get_profile(first['sensor_profile'], self._units,
                                    first['sensors_file'] or None)
        self._specs = parameter_specs(self._profile)
        self._spec_by_name = {s.name: s for s in self._specs}
        p = dict(first, **params.declare(self, self._specs[len(first):]))
        self._expected_hz = p['expected_rate_hz']
        self._window_seconds = p['window_seconds']
        self._rate_hz = None  # measured from the stamps (window_size 0 only)
        self._probe = [] if p['window_size'] == 0 else None
        self._probe_medians = []  # the median step of each rate probe so far (ns)
        window = p['window_size'] or window_samples(self._window_seconds, self._expected_hz)
        self._prior, self._prior_source = self._params_prior(p)
        offset_std_g, gain_std = self._prior_spread(p)
        spread = self._profile.with_prior(self._prior, offset_std_g,
                                          gain_std).pipeline_fields()
        self._config = PipelineConfig(
            window_size=window, threshold=p['threshold'], method=p['method'],
            statistic=p['statistic'], horizon_windows=p['horizon_windows'],
            warmup_windows=p['warmup_windows'], integer_input=p['integer_input'],
            input_min=p['input_min'], input_max=p['input_max'], prescale=p['prescale'],
            min_reference_g=p['min_reference_g'], offset_std_g=spread['offset_std_g'],
            gain_std=spread['gain_std'], rate_hz=float(self._expected_hz))
        self._lo = p['input_min']
        self._hi = p['input_max']
        if not self._lo < self._hi:
            raise ValueError(f'input_min ({self._lo}) must be below input_max ({self._hi})')
        self._scale = STANDARD_GRAVITY if p['output_units'] == 'm/s^2' else 1.0
        self._gap_ns = int(p['gap_periods'] * 1e9 / self._expected_hz)
        self._want_frame = p['frame_id'] or None
        self._set_frame(self._want_frame)
        #: What every map, whatever its source, is checked against (check_plausible):
        #: the sensor profile's own prior (the datasheet nominal for the ZSTAR).
        self._sanity_ref = self._profile.prior
        check_plausible(self._prior, self._sanity_ref, 'prior from parameters')
        self._fq_name = self.get_fully_qualified_name()
        if not p['state_file']:
            adopt_legacy(self._fq_name)
        self._store = StateStore(p['state_file'] or default_state_path(self._fq_name))
        self._lock_state()
        self._claim = self._claim_name()
        self._loss = LossCounter(self._expected_hz)
        #: A stamp step in (0, _quiet_ns] is on time: no loss, no gap, nothing to check.
        self._quiet_ns = min(self._loss.quiet_ns, self._gap_ns)
        self._throttle = KindThrottle(5.0)
        self._lost_mark = 0
        self._last_arrival = time.monotonic()
        self._save_error = None
        self._saves = 0
        self._save_failures = 0

        # Counters, read by diagnostics.
        self._counts = dict.fromkeys(DROP_KINDS + EVENT_KINDS, 0)
        self._received = 0
        self._published = 0
        self._last_t = None
        self._diag_mark = (time.monotonic(), 0, 0)
        self._last_save = None
        self._published_map = None
        self._map_values = None  # (map, its formatted diagnostics values)

        self._pipeline = StreamingPipeline(self._config, self._prior)
        self._restore()

        # Per-message cache of the output covariance's bytes (the input's layout is
        # cached by _set_frame's reset and _learn_layout).
        self._cov_cache = (None, None, None, None, {})

        self._pub_cal = self.create_publisher(Imu, 'accel/calibrated', calibrated_qos())
        self._per_sample = bool(p['active_per_sample'])
        self._pub_active = self.create_publisher(
            Bool, 'accel/active', calibrated_qos() if self._per_sample else LATCHED_QOS)
        self._pub_window = self.create_publisher(Vector3Stamped, WINDOW_TOPIC, WINDOW_QOS)
        self._active = None        # the verdict last published on accel/active
        #: Every verdict published on accel/active (on change), the last 100.
        self.active_changes = collections.deque(maxlen=100)
        self._seen_window = None   # the pipeline's last window already published
        self._win_first = None     # stamp (ns) of the first sample of the window in progress
        #: Messages published on accel/activity_window so far.
        self.windows_published = 0
        if not self._per_sample:
            # the state at start: the restored detector's verdict (passive when fresh)
            self._publish_active(bool(self._pipeline.detector.active))
        self._pub_map = self.create_publisher(Float64MultiArray, 'accel/calibration',
                                              LATCHED_QOS)
        self._pub_diag = (self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
                          if diagnostics_timer else None)
        self._raw_sub = self.create_subscription(
            Imu, 'accel/raw', self._on_raw, sensor_sub_qos(p['input_qos_depth']),
            raw=True)
        self.create_subscription(Float64MultiArray, 'accel/factory_calibration',
                                 self._on_factory, LATCHED_QOS)
        # the sensor's temperature, where a driver publishes one: the gravity estimator's
        # temperature term (issue 28); a bad value is a counted, logged drop
        self._bad_temperature = 0
        self.create_subscription(Temperature, 'accel/temperature', self._on_temperature,
                                 sensor_sub_qos(10))
        self.create_service(Trigger, '~/save_calibration', self._srv_save)
        self.create_service(Trigger, '~/reset_calibration', self._srv_reset)
        # wall-clock timers: saves and diagnostics run whatever the ROS clock does
        if diagnostics_timer:
            startup.wall_timer(self, 1.0, self._on_diagnostics)
        if p['save_period_s'] > 0.0:
            startup.wall_timer(self, p['save_period_s'], self._save_logged)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._publish_map()
        self.get_logger().info(
            f'calibrating accel/raw in {self._units} (profile {self._profile.name}) -> '
            f'accel/calibrated in {p["output_units"]} '
            f'(method {self._config.method}, window {self._window_text()}, threshold '
            f'{self._config.threshold}, prior from {self._prior_source}, state '
            f'{self._store.path})')
        self.get_logger().info(self._prior_text())
        if self._scale == 1.0:
            self.get_logger().warning(
                'accel/calibrated is in g, not REP-145 m/s^2: set output_units:=m/s^2 for '
                'REP-145 consumers')
        startup.warn_unknown_parameters(self)

    # -- start-up ------------------------------------------------------------------------
    def _set_frame(self, frame):
        """Lock the expected frame_id (None: the next sample's frame is adopted)."""
        self._frame = frame
        self._frame_cdr = None if frame is None else frame.encode('utf-8') + b'\x00'
        self._layout = None  # the next message is checked field by field

    def _window_text(self):
        if self._probe is None and self._rate_hz is None:
            return f'{self._config.window_size} samples'
        return (f'{self._window_seconds:g} s = {self._config.window_size} samples at '
                f'{self._rate_hz or self._expected_hz:g} Hz'
                + (' (expected; measured from the stamps next)' if self._probe is not None
                   else ''))

    def _params_prior(self, p):
        offset, sens = p['prior_offset'], p['prior_sensitivity']
        off_sd, sens_sd = p['prior_offset_sd'], p['prior_sensitivity_sd']
        if offset is None and sens is None:
            if off_sd is not None or sens_sd is not None:
                raise ValueError('prior_offset_sd and prior_sensitivity_sd need '
                                 'prior_offset and prior_sensitivity')
            prior = self._profile.prior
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

    def _prior_spread(self, p):
        """Return ``(offset_std_g, gain_std)`` of the prior: given, from its sd, or None.

        ``prior_offset_std_g`` / ``prior_gain_std`` win where set; else a prior given with
        its standard deviations (``prior_offset_sd``, ``prior_sensitivity_sd``, what
        ``calibrate --out`` writes) starts the learners with exactly that spread (floored
        at 0.1 mg and 0.001 %, as core/priors.py floors a saved calibration's); else None
        (the sensor profile's).
        """
        info = self._prior.info or {}
        offset = p['prior_offset_std_g'] or None
        gain = p['prior_gain_std'] or None
        if offset is None and 'offset_sd_g' in info:
            offset = np.maximum(np.asarray(info['offset_sd_g'], dtype=float), 1e-4).tolist()
        if gain is None and 'gain_sd' in info:
            gain = np.maximum(np.asarray(info['gain_sd'], dtype=float), 1e-5).tolist()
        return offset, gain

    def _prior_text(self):
        """Return the log line that says which prior and which spread the node starts from."""
        prior = self._prior
        sd = _posterior_sd_values(prior)
        cfg = self._config
        spread = (f'learners start with offset sd {format_value(cfg.offset_std_g)} g, gain '
                  f'sd {format_value(cfg.gain_std)}')
        what = (f'prior from {self._prior_source} ({prior.method}): offset '
                f'{format_value(prior.offset.tolist())}, sensitivity '
                f'{format_value(prior.sensitivity.tolist())}')
        if sd['sd_source'] == 'posterior':
            return (f'{what}; its posterior sd from the params file: offset '
                    f'{format_value(sd["offset_sd_g"])} g, gain '
                    f'{format_value(sd["gain_sd"])}; {spread}')
        return f'{what}; {spread}'

    def _lock_state(self):
        """Lock the state file (StateLocked: another calibrator uses it; start-up error)."""
        if not self._store.lock():
            self.get_logger().warning(f'cannot lock {self._store.path} (folder not '
                                      f'writable?): saves will fail, nothing is shared')
        elif self._store.removed_tmp:
            self.get_logger().info(f'removed {len(self._store.removed_tmp)} temporary '
                                   f'file(s) of interrupted saves')

    def _claim_name(self):
        """Claim this node's name on the host (NameInUse: another process runs it)."""
        if getattr(self.context, 'accel_selfcal_isolated', False):
            return None   # nothing outside this process reaches its nodes
        try:
            return claim_name('calibrator', self._fq_name, self.context.get_domain_id())
        except StateError:
            self._store.unlock()
            raise

    def _restore(self):
        payload = self._store.load()
        try:
            self._store.check_owner(payload, self._fq_name)   # never another node's state
        except StateError:
            if self._claim is not None:
                self._claim.close()
            raise
        if self._store.last_problem:
            self.get_logger().warning(f'state file unusable, starting fresh: '
                                      f'{self._store.last_problem}')
            return
        if payload is None:
            return
        try:
            state = dict(payload['pipeline'])
            saved = dict(state.get('config') or {})
            for key in _STRUCTURAL:
                if key in saved and saved[key] != getattr(self._config, key):
                    raise StateError(f'saved with {key}={saved[key]!r}, now '
                                     f'{getattr(self._config, key)!r}')
            # Warm-up is a publishing policy, not part of the accumulators: today's wins.
            saved['warmup_windows'] = self._config.warmup_windows
            saved['min_reference_g'] = self._config.min_reference_g
            # So is the prior's spread (the profile, prior_offset_std_g, prior_gain_std):
            # the filter keeps its restored posterior, and its refits use today's prior.
            for key in ('offset_std_g', 'gain_std'):
                value = getattr(self._config, key)
                saved[key] = list(value) if isinstance(value, tuple) else value
            state['config'] = saved
            pipeline = StreamingPipeline(self._config, self._prior)
            pipeline.set_state(state)
            # Parameters given now win over the saved tunables (from the next window on).
            for name, setter in _TUNABLE.items():
                getattr(pipeline, setter)(getattr(self._config, name))
            check_plausible(pipeline.calibration, self._sanity_ref, 'state file calibration')
        except Exception as exc:  # noqa: BLE001 - any unusable state is moved aside, never fatal
            where = self._store.quarantine(str(exc))
            self.get_logger().warning(f'state file incompatible ({exc}); moved aside to '
                                      f'{where}, starting fresh')
            return
        self._pipeline = pipeline
        self.get_logger().info(f'restored calibration state from {self._store.path}')

    # -- the per-message path --------------------------------------------------------------
    def _drop(self, kind, detail):
        self._counts[kind] += 1
        if self._throttle.ready(kind):   # one throttle per kind, not one for all
            self.get_logger().warning(f'dropped input sample ({kind}): {detail} '
                                      f'[{self._counts[kind]} so far]')

    def _on_raw(self, data):
        """Take one serialized ``accel/raw`` Imu (CDR bytes) and publish its results.

        Working on the bytes skips building a Python Imu (three numpy covariance arrays)
        on the way in and converting one back on the way out; the output is the input's
        bytes with linear_acceleration (and its covariance) rewritten, so the header and
        every other field pass through exactly.

        A message laid out like the last one that passed the structure and frame_id
        checks (same length, byte order, frame_id block) is read with one precompiled
        unpack; anything else is checked field by field first (:meth:`_learn_layout`).
        A stamp step within the expected period's slack needs no further look; any other,
        and every stamp while the rate probe runs, goes through :meth:`_stamp_ok`.
        """
        self._received += 1
        lay = self._layout
        if (lay is None or len(data) != lay.n or data[1] != lay.order
                or not data.startswith(lay.head, 12)):
            lay = self._learn_layout(data)
            if lay is None:
                return
        sec, nanosec, x, y, z = lay.fields.unpack_from(data, 4)
        lo, hi = self._lo, self._hi
        if not (lo <= x <= hi and lo <= y <= hi and lo <= z <= hi):
            return self._drop_value(x, y, z)
        if lay is not self._layout:
            self._adopt(lay)
        t = sec * 1_000_000_000 + nanosec
        last = self._last_t
        if (last is None or not 0 < t - last <= self._quiet_ns
                or self._probe is not None or self._loss.learning) \
                and not self._stamp_ok(t, last):
            return
        if self._win_first is None:
            self._win_first = t
        pipe = self._pipeline
        try:
            gx, gy, gz, active = pipe.process_xyz(x, y, z)
        except Exception as exc:  # noqa: BLE001 - one bad sample must never stop the node
            return self._drop('pipeline_error', f'{type(exc).__name__}: {exc}')
        scale = self._scale
        gx *= scale
        gy *= scale
        gz *= scale
        if not (math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)):
            return self._drop('non_finite_output', f'calibrated ({gx}, {gy}, {gz})')
        self._last_t = t
        self._last_arrival = time.monotonic()
        self._pub_cal.publish(b''.join((data[:lay.acc], lay.cdr.vec3.pack(gx, gy, gz),
                                        self._cov_blob(lay, data))))
        if self._per_sample:
            self._pub_active.publish(_TRUE_CDR if active else _FALSE_CDR)
        elif active is not self._active:
            self._publish_active(active)
        if pipe.last_window is not self._seen_window:
            self._publish_window(pipe, t)
        self._published += 1

    def _publish_active(self, active):
        self._active = active
        self.active_changes.append(active)
        self._pub_active.publish(_TRUE_CDR if active else _FALSE_CDR)

    def _publish_window(self, pipe, t):
        """Publish the window that the sample stamped ``t`` closed (accel/activity_window)."""
        win = self._seen_window = pipe.last_window
        first, self._win_first = self._win_first, None
        if win is None:   # a new pipeline (reset, factory prior): nothing closed yet
            return
        msg = Vector3Stamped()
        msg.header.stamp = ns_to_stamp(t)
        msg.header.frame_id = self._frame or ''
        msg.vector.x = 1.0 if win.active else 0.0
        msg.vector.y = float(pipe.last_score)
        msg.vector.z = (t - (first if first is not None else t)) / 1e9
        self._pub_window.publish(msg)
        self.windows_published += 1

    def _drop_value(self, x, y, z):
        """Drop a sample whose value is outside [input_min, input_max] or not finite."""
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            return self._drop('out_of_range', f'({x}, {y}, {z}) outside [{self._lo}, '
                                              f'{self._hi}]')
        return self._drop('non_finite', f'({x}, {y}, {z})')

    def _learn_layout(self, data):
        """Check a message's structure and frame_id; return its layout, or None (dropped).

        The layout (length, byte order, frame_id block, precompiled structs) is kept by
        :meth:`_adopt` once the sample's value has passed too. A message with a wrong
        frame_id is a ``frame_id`` drop whatever its values.
        """
        n = len(data)
        if n < _MIN_IMU_CDR:
            return self._drop('malformed', f'{n} bytes is too short for an Imu')
        cdr = _CDR_LE if data[1:2] == b'\x01' else _CDR_BE
        flen = cdr.u32.unpack_from(data, 12)[0]
        pos = 16 + flen
        end = pos + (-(pos - 4) % 8) + _IMU_TAIL
        if end != n or flen == 0:
            return self._drop('malformed', f'{n} bytes, frame_id length {flen}')
        frame = data[16:pos]
        if self._frame_cdr is not None and frame != self._frame_cdr:
            got = frame[:-1].decode('utf-8', 'replace')
            return self._drop('frame_id', f'{got!r}, expected {self._frame!r}')
        return _Layout(data, cdr, flen)

    def _adopt(self, lay):
        """Keep ``lay`` for the next messages; lock its frame_id if none is locked yet.

        Called once its sample's value passed, so a bad sample never locks the frame.
        """
        self._layout = lay
        if self._frame_cdr is None:
            self._frame_cdr = lay.head[4:]
            self._frame = lay.head[4:-1].decode('utf-8', 'replace')

    def _stamp_ok(self, t, last):
        """Check a stamp beyond an on-time step: drops, gaps, losses, the rate probe.

        Returns False when the sample was dropped (repeated, backwards or future stamp).
        The loss counter measures the rate from these steps while it learns (it learns
        again once a diagnostics period), so losses count at the rate of the stamps.
        """
        now = self.get_clock().now().nanoseconds
        if now > 0 and t > now + FUTURE_STAMP_S * 1e9:
            self._drop('future_stamp', f'stamp {t} ns is {(t - now) / 1e9:.3g} s ahead of '
                                       f'the clock')
            return False
        if last is not None:
            dt = t - last
            if self._loss.learning and self._loss.learn(dt):
                self._quiet_ns = min(self._loss.quiet_ns, self._gap_ns)
            if dt <= 0:
                if dt == 0:
                    self._drop('repeated_stamp', f'stamp {t} ns seen before')
                    return False
                if -dt <= self._gap_ns:
                    self._drop('backwards_stamp', f'stamp {t} ns, {-dt} ns back')
                    return False
                self._event('clock_reset', f'stamps jumped back by {-dt / 1e9:.3f} s')
            else:
                jumps = self._loss.jumps
                # the samples a gap lost count as time for the learners (issue 30): their
                # random walk grows by the gap's duration (a clock jump: by the wall time)
                skipped = self._loss.step(dt, time.monotonic() - self._last_arrival)
                if self._loss.jumps > jumps:
                    self._event('clock_jump', f'stamps jumped ahead by {dt / 1e9:.3f} s',
                                skipped)
                elif dt > self._gap_ns:
                    self._event('gap', f'{dt / 1e9:.3f} s without samples', skipped)
        if self._probe is not None:
            self._probe_rate(t)
        return True

    def _cov_blob(self, lay, data):
        """Return the output's linear_acceleration_covariance as 72 bytes in ``lay``'s order.

        The calibration's own covariance (the parameters' posterior plus the still-window
        sample noise, ``StreamingPipeline.output_covariance``, in the output unit), plus
        the input's covariance (input units^2) carried into the output unit where the
        input has one. Cached per pipeline and map (a reset's new pipeline starts from the
        same prior object, hence the pipeline) and per input covariance, so a steady
        stream computes it once.
        """
        pipe = self._pipeline
        cal = pipe.calibration
        cache = self._cov_cache
        if cache[0] is not pipe or cache[1] is not cal or cache[2] != self._scale:
            own = pipe.output_covariance() * self._scale ** 2
            cache = self._cov_cache = (pipe, cal, self._scale, own, {})
        blobs = cache[4]
        if len(blobs) > 64:   # an input whose covariance changes with every message
            blobs.clear()
        key = (lay.order, data[-_COV_FROM_END:])
        blob = blobs.get(key)
        if blob is None:
            cov = cache[3]
            if key[1] != _ZERO_COV:
                given = np.array(lay.cdr.cov.unpack(key[1])).reshape(3, 3)
                inv = self._scale / cal.sensitivity
                total = given * np.outer(inv, inv) + cov
                if np.all(np.isfinite(total)):  # else the calibration's part, not a wrong sum
                    cov = total
            blob = blobs[key] = lay.cdr.cov.pack(*cov.reshape(-1).tolist())
        return blob

    def _probe_rate(self, t):
        """Collect stamps; after RATE_PROBE steps, size the window from window_seconds.

        The samples taken in so far only probed the rate: the window in progress is
        dropped (their flags stay the prior's passive), and the first real window starts
        at this sample with the size the measured rate gives. A probe whose median step and
        mean step disagree (a stall and the catch-up burst after it when stamps are taken
        on arrival, or a gap), or that is far from ``expected_rate_hz`` and from the probe
        before it (a probe made only of a burst), is not believed: the rate is measured
        again, up to RATE_PROBE_MAX probes, then taken from the median of their medians.
        """
        probe = self._probe
        probe.append(t)
        if len(probe) <= RATE_PROBE:
            return
        steps = np.diff(np.asarray(probe, dtype=np.int64))
        steps = steps[steps > 0]
        if steps.size == 0:
            self._probe = None
            return
        median = float(np.median(steps))
        mean = float(steps.mean())
        previous = self._probe_medians[-1] if self._probe_medians else None
        self._probe_medians.append(median)
        expected = 1e9 / self._expected_hz
        believed = (_within(median, mean, RATE_PROBE_AGREEMENT)
                    and (_within(median, expected, RATE_PROBE_EXPECTED)
                         or (previous is not None
                             and _within(median, previous, RATE_PROBE_AGREEMENT))))
        if not believed:
            if len(self._probe_medians) < RATE_PROBE_MAX:
                # a stall and its catch-up burst, or a gap: measure again from this stamp
                self._probe = [t]
                return
            median = float(np.median(self._probe_medians))
            self.get_logger().warning(
                f'input stamps irregular over {RATE_PROBE_MAX} probes of {RATE_PROBE} steps: '
                'rate from the median of their medians')
        self._probe = None
        self._rate_hz = 1e9 / median
        window = window_samples(self._window_seconds, self._rate_hz)
        if window != self._config.window_size:
            self._pipeline.reset_window()
            self._win_first = None
            self._pipeline.set_window_size(window)
            self._config = dataclasses.replace(self._config, window_size=window)
        self.get_logger().info(f'input rate {self._rate_hz:.3f} Hz from the stamps: window '
                               f'{self._window_text()}')

    def _event(self, kind, detail, skipped=0):
        self._counts[kind] += 1
        self._pipeline.reset_window(skipped)
        self._win_first = None
        if self._throttle.ready(kind):
            self.get_logger().warning(f'{detail}: window in progress reset, calibration '
                                      f'kept [{kind} {self._counts[kind]} so far]')

    def _on_temperature(self, msg):
        try:
            self._pipeline.set_temperature(float(msg.temperature))
        except ValueError as exc:
            self._bad_temperature += 1
            self.get_logger().warning(f'accel/temperature dropped: {exc} '
                                      f'[{self._bad_temperature} so far]',
                                      throttle_duration_sec=10.0)

    # -- factory calibration -------------------------------------------------------------
    def _on_factory(self, msg):
        data = list(msg.data)
        try:
            if len(data) != 6:
                raise ValueError(f'expected 6 values, got {len(data)}')
            factory = CalibrationMap(data[:3], data[3:], method='factory')
            check_plausible(factory, self._sanity_ref, 'accel/factory_calibration')
        except ValueError as exc:
            self.get_logger().warning(f'ignored accel/factory_calibration: {exc}')
            return
        if self._prior_source == 'params':
            self.get_logger().info('accel/factory_calibration received; the prior from '
                                   'parameters stays in force')
            return
        if self._units != 'counts':
            self.get_logger().warning(f'accel/factory_calibration ignored: it is in ZSTAR '
                                      f'counts, the input is in {self._units}',
                                      throttle_duration_sec=60.0)
            return
        if self._prior_source == 'factory' and _same_map(factory, self._prior):
            return
        try:
            pipeline = StreamingPipeline(self._pipeline.config, factory)
            if self._pipeline.detector.samples_seen:
                # Same learned state, new prior: the learners fall back to it where they
                # must. (Before any sample, a fresh pipeline is exactly one started with
                # this prior: the learners' bins and scales derive from it.)
                pipeline.set_state(self._pipeline.get_state())
        except (ValueError, StateError) as exc:
            self.get_logger().warning(f'factory calibration not applied: {exc}')
            return
        self._pipeline = pipeline
        self._prior, self._prior_source = factory, 'factory'
        self.get_logger().info(f'prior from accel/factory_calibration: offset '
                               f'{factory.offset.tolist()}, sensitivity '
                               f'{factory.sensitivity.tolist()}')

    # -- parameters ----------------------------------------------------------------------
    def _on_set_parameters(self, parameters):
        result = params.check_all(self._spec_by_name, parameters)
        if not result.successful:
            return result
        changes = {p.name: p.value for p in parameters if p.name in _TUNABLE}
        if not changes:
            return result
        if changes.get('window_size') == 1:
            return SetParametersResult(successful=False, reason=(
                'window_size must be 0 (from window_seconds) or in the range [2, 100000], '
                'got 1'))
        seconds = changes.get('window_size') == 0
        if seconds:  # back to window_seconds, at the measured (else expected) rate
            changes['window_size'] = window_samples(self._window_seconds,
                                                    self._rate_hz or self._expected_hz)
        try:
            config = dataclasses.replace(self._config, **changes)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        applied = []
        try:
            for name, value in changes.items():
                getattr(self._pipeline, _TUNABLE[name])(value)
                applied.append(name)
        except ValueError as exc:
            for name in applied:  # undo, so a refused request leaves the node as it was
                getattr(self._pipeline, _TUNABLE[name])(getattr(self._config, name))
            return SetParametersResult(successful=False, reason=str(exc))
        self._config = config
        if 'window_size' in changes and not seconds:
            self._probe = None  # samples from now on; a probe in progress is moot
        self.get_logger().info('set ' + ', '.join(f'{k}={v!r}' for k, v in changes.items()))
        return result

    # -- persistence and services --------------------------------------------------------
    def save_state(self):
        """Save the pipeline's state now (atomically); return the file's path.

        Raises
        ------
        OSError, StateError
            If the state cannot be written.
        """
        payload = {'node': self._fq_name,
                   'config': dataclasses.asdict(self._config),
                   'prior': self._prior.to_dict(), 'prior_source': self._prior_source,
                   'pipeline': self._pipeline.get_state()}
        self._store.save(payload)
        self._last_save = time.time()
        return self._store.path

    def _save_logged(self):
        """Save; on failure log (once a minute), count, and raise diagnostics to WARN."""
        try:
            self.save_state()
        except (OSError, StateError) as exc:
            self._save_failures += 1
            self._save_error = str(exc)
            self.get_logger().error(f'could not save the calibration state: {exc}',
                                    throttle_duration_sec=60.0)
            return False, str(exc)
        self._save_error = None
        self._saves += 1
        return True, f'saved to {self._store.path}'

    def _srv_save(self, request, response):
        response.success, response.message = self._save_logged()
        return response

    def _srv_reset(self, request, response):
        self._pipeline = StreamingPipeline(self._config, self._prior)
        self._set_frame(self._want_frame)
        self._win_first = None
        self._last_t = None
        ok, message = self._save_logged()
        self.get_logger().info('calibration reset to the prior')
        response.success = ok
        response.message = 'reset to the prior; ' + message
        return response

    def destroy_node(self):
        """Save the state, release its lock, then destroy the node."""
        self._save_logged()
        self._store.unlock()
        if self._claim is not None:
            self._claim.close()
        return super().destroy_node()

    # -- diagnostics ---------------------------------------------------------------------
    @property
    def calibration(self):
        """Return the CalibrationMap in force (the prior during warm-up)."""
        return self._pipeline.calibration

    @property
    def prior(self):
        """Return ``(prior CalibrationMap, source)``; source is params, factory or nominal."""
        return self._prior, self._prior_source

    def counters(self):
        """Return the input counters: received, published and one per drop/event kind."""
        out = {'received': self._received, 'published': self._published}
        out.update(self._counts)
        out['lost_estimate'] = self._loss.lost
        return out

    def _publish_map(self):
        cal = self._pipeline.calibration
        if cal is self._published_map:
            return
        self._published_map = cal
        msg = Float64MultiArray()
        msg.data = [float(v) for v in cal.offset] + [float(v) for v in cal.sensitivity]
        self._pub_map.publish(msg)

    @staticmethod
    def _map_diagnostics(cal):
        """Return a map's diagnostics values, formatted (once per map, not per period)."""
        values = {'offset': cal.offset.tolist(), 'sensitivity': cal.sensitivity.tolist()}
        if cal.identified is not None:
            values['identified_axes'] = list(cal.identified)
        values.update(_posterior_sd_values(cal))
        return {key: format_value(value) for key, value in values.items()}

    def _on_diagnostics(self):
        self._pub_diag.publish(make_array(self.get_clock().now().to_msg(),
                                          self.diagnostic_statuses()))

    def diagnostic_statuses(self, messages=True):
        """Return this period's statuses: ``<node>: calibration`` and ``<node>: input``.

        The rates in them are over the time since the previous call (one call per
        diagnostics period); the latched ``accel/calibration`` map is republished when it
        changed. ``messages`` False: as ``diagnostics.status_tuple`` tuples (what
        ``diagnostics.encode_array`` serializes), no DiagnosticStatus built.
        """
        self._loss.relearn()   # the loss counter measures the stamps' rate again
        now = time.monotonic()
        t0, received0, dropped0 = self._diag_mark
        dropped = sum(self._counts[k] for k in DROP_KINDS)
        self._diag_mark = (now, self._received, dropped)
        rate = (self._received - received0) / max(now - t0, 1e-9)
        self._publish_map()
        cal = self._pipeline.calibration
        stats = self._pipeline.stats()
        past_warmup = bool(stats.get('warmup_done', False))
        cached = self._map_values
        if cached is None or cached[0] is not cal:
            cached = self._map_values = (cal, self._map_diagnostics(cal))
        by_map = cached[1]
        values = {'method': self._config.method, 'applied': stats.get('applied', cal.method),
                  'offset': by_map['offset'], 'sensitivity': by_map['sensitivity'],
                  'prior_source': self._prior_source, 'past_warmup': past_warmup,
                  'warmup_windows': self._config.warmup_windows,
                  'window_size': self._config.window_size,
                  'window_seconds': self._window_seconds,
                  'rate_from_stamps_hz': self._rate_hz or 'not measured',
                  'threshold': self._config.threshold,
                  'input_units': self._units, 'sensor_profile': self._profile.name}
        values.update(by_map)  # identified_axes, issue 10's posterior sd keys
        for key, value in _flatten(stats):
            values.setdefault(key, value)
        values['state_file'] = str(self._store.path)
        values['last_save_unix_s'] = self._last_save or 'never'
        values.update(saves=self._saves, save_failures=self._save_failures,
                      last_save_error=self._save_error or 'none')
        if past_warmup:
            level, message = OK, f'{cal.method} calibration in force'
        else:
            # a normal phase, not a fault: OK, and the message says how far it is
            learned = (stats.get('windows_learned') or {}).get(self._config.method)
            level, message = OK, (f'warm-up: publishing the prior ({self._prior_source}); '
                                  f'{learned if learned is not None else 0} of '
                                  f'{self._config.warmup_windows} windows learned')
        if self._save_error is not None:
            level, message = max(level, WARN), f'{message}; saves fail: {self._save_error}'
        hw = input_hardware_id(self._raw_sub.topic_name, self._frame)
        prefix = status_prefix(self)
        cal_status = status_tuple(prefix, 'calibration', level, message, hw, values)
        in_level, in_message = frequency_level(rate, self._expected_hz)
        if dropped > dropped0 and in_level == OK:
            in_level, in_message = WARN, f'{in_message}; {dropped - dropped0} samples dropped'
        in_values = {'rate_hz': rate, 'expected_rate_hz': self._expected_hz}
        in_values.update(self.counters())
        lost0, self._lost_mark = self._lost_mark, self._loss.lost
        if self._loss.lost > lost0 and in_level == OK:
            in_level, in_message = WARN, (f'{in_message}; about {self._loss.lost - lost0} '
                                          f'samples lost upstream (stamps)')
        in_status = status_tuple(prefix, 'input', in_level, in_message, hw, in_values)
        if in_level == ERROR and self._received:
            self.get_logger().warning('no input on accel/raw', throttle_duration_sec=30.0)
        if messages:
            return [status_message(cal_status), status_message(in_status)]
        return [cal_status, in_status]


def make_executor(context=None):
    """Return the executor the calibrator runs on: rclpy's EventsExecutor.

    Measured here, it moves about 9 k Imu messages/s in lockstep against about 1.4 k for
    the SingleThreadedExecutor, and costs well under half the CPU per message. Drive it
    with :func:`spin`, not its own ``spin()`` (see there).
    """
    from rclpy.experimental import EventsExecutor
    return EventsExecutor(context=context)


def spin(executor, context=None, period_s=0.5, stop=None):
    """Serve callbacks until the context shuts down or ``stop`` is set (``spin_once`` loop).

    The Jazzy EventsExecutor's own ``spin()`` was seen here to dispatch no subscription
    callback for messages from another process and to starve other Python threads;
    ``spin_once`` with a timeout works, so this loop is what ``main`` uses.
    """
    ctx = context if context is not None else rclpy.get_default_context()
    while ctx.ok() and not (stop is not None and stop.is_set()):
        executor.spin_once(timeout_sec=period_s)


def main(args=None):
    """Run the calibrator node until SIGINT, SIGTERM or SIGHUP (executable ``calibrator``).

    The signals only set a flag that the spin loop checks (within half a second), so the
    node is always destroyed, and its state saved, outside any interrupted code. Returns
    0 on a normal shutdown; a start-up error (a bad parameter, a params file that cannot
    be read, a state file in use or unusable) is one line on standard error and exit 2.
    ``--help`` lists the parameters and returns 0 without starting rclpy.
    """
    if params.wants_help(args):
        specs = parameter_specs()
        sys.stdout.write(params.help_text(
            'calibrator', 'Self-calibrates accel/raw: publishes accel/calibrated (g by '
            'default; output_units:=m/s^2 for REP-145) and accel/active.',
            {sp.name: sp.descriptor() for sp in specs}, {sp.name: sp.default for sp in specs}))
        return 0
    stop = threading.Event()
    previous = startup.stop_on_signals(stop)
    node = None
    try:
        with startup.startup_errors('calibrator'):
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            node = CalibratorNode()
        executor = make_executor()
        executor.add_node(node)
        spin(executor, stop=stop)
    except ExternalShutdownException:
        pass
    except startup.StartupFailed as exc:
        return exc.code
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        startup.restore_signals(previous)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
