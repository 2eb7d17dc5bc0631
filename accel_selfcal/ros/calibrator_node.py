"""CalibratorNode: ``accel/raw`` -> core pipeline -> ``accel/calibrated``, ``accel/active``.

A thin adapter (imu_tools' core / ROS split): every decision about activity and
calibration is the core pipeline's; this node wires the topics, services and timers and
runs the callback path. What the callbacks use lives apart, as plain values and functions:

- ros/calibrator_params.py: the parameters' specs, the PipelineConfig, runtime sets;
- ros/calibrator_prior.py: the prior from the parameters (or the profile, the driver);
- ros/calibrator_state.py: the state file's lock, restore and saves;
- ros/calibrator_input.py: structure, frame_id, value and stamp checks, the rate probe;
- ros/imu_cdr.py and ros/calibrator_output.py: the bytes and messages published;
- ros/calibrator_diagnostics.py: the two statuses' values and levels.

See docs/calibrator.md.
"""
import dataclasses
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import Imu, Temperature
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from accel_selfcal.core.calibration import check_plausible
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.pipeline import StreamingPipeline
from accel_selfcal.profiles import get_profile
from accel_selfcal.ros import params, startup
from accel_selfcal.ros.calibrator_diagnostics import (calibration_level, calibration_values,
                                                      input_level, input_values, MapValues,
                                                      PeriodMarks, posterior_sd_values,
                                                      warns_no_input)
from accel_selfcal.ros.calibrator_input import (Drop, DROP_KINDS, EVENT_KINDS, FUTURE_STAMP_S,
                                                in_range, InputCounters, probe_window,
                                                RATE_PROBE, RATE_PROBE_MAX, RateProbe,
                                                read_layout, StampCheck, value_drop,
                                                within)
from accel_selfcal.ros.calibrator_output import (active_cdr, ActiveLatch, map_message,
                                                 MapLatch, OutputCovariance, scaled,
                                                 WindowSpan)
from accel_selfcal.ros.calibrator_params import (apply_changes, ends_probe, output_scale,
                                                 parameter_specs, pipeline_config,
                                                 profile_specs, tunable_changes, window_text)
from accel_selfcal.ros.calibrator_prior import (FACTORY_KEEP_PARAMS, FACTORY_WRONG_UNITS,
                                                factory_map, factory_refusal,
                                                prior_from_params, prior_spread, prior_text,
                                                with_prior)
from accel_selfcal.ros.calibrator_state import CalibratorState, state_payload
from accel_selfcal.ros.conversions import (calibrated_qos, LATCHED_QOS, sensor_sub_qos,
                                           WINDOW_QOS)
from accel_selfcal.ros.diagnostics import (DIAGNOSTICS_TOPIC, input_hardware_id,
                                           make_array, status_message, status_prefix,
                                           status_tuple)
from accel_selfcal.ros.health import KindThrottle
from accel_selfcal.ros.imu_cdr import with_acceleration
from accel_selfcal.ros.name_claim import claim_name

#: Imported from here by tests, tools and benches (they live in the modules named above).
__all__ = ['CalibratorNode', 'DROP_KINDS', 'EVENT_KINDS', 'FUTURE_STAMP_S', 'main',
           'make_executor', 'NODE_NAME', 'parameter_specs', 'posterior_sd_values',
           'profile_specs', 'RATE_PROBE', 'spin', 'WINDOW_TOPIC']

NODE_NAME = 'accel_calibrator'
#: Drops of a sample sent twice or out of order: they fill no stamp step (InputCounters).
_DUPLICATES = ('repeated_stamp', 'backwards_stamp')
#: A window given in seconds is sized again when the loss counter's rate (measured once a
#: diagnostics period) leaves the rate it was sized at by more than this factor.
RATE_FOLLOW = 1.25
#: The stamped per-window activity (docs/interfaces.md): geometry_msgs/Vector3Stamped.
WINDOW_TOPIC = 'accel/activity_window'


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
        #: The window is given in seconds (window_size 0): it follows the input's rate.
        self._from_seconds = p['window_size'] == 0
        self._probe = RateProbe(self._expected_hz) if self._from_seconds else None
        #: The loss counter's rate when the last probe ended (None: none ended yet).
        self._probed_at = None
        self._prior, self._prior_source = prior_from_params(p, self._profile)
        offset_std_g, gain_std = prior_spread(p, self._prior)
        spread = self._profile.with_prior(self._prior, offset_std_g,
                                          gain_std).pipeline_fields()
        self._config = pipeline_config(p, spread)
        self._lo = p['input_min']
        self._hi = p['input_max']
        self._scale = output_scale(p['output_units'])
        self._stamps = StampCheck(self._expected_hz, p['gap_periods'])
        self._want_frame = p['frame_id'] or None
        self._set_frame(self._want_frame)
        #: What every map, whatever its source, is checked against (check_plausible):
        #: the sensor profile's own prior (the datasheet nominal for the ZSTAR).
        self._sanity_ref = self._profile.prior
        check_plausible(self._prior, self._sanity_ref, 'prior from parameters')
        self._fq_name = self.get_fully_qualified_name()
        self._state = CalibratorState(self._fq_name, p['state_file'], self.get_logger())
        self._store = self._state.store
        self._state.lock()
        self._claim = self._claim_name()
        self._throttle = KindThrottle(5.0)
        self._last_arrival = time.monotonic()

        # Counters, read by diagnostics.
        self._n = InputCounters()
        self._last_t = None
        #: Samples dropped since the last one published but for duplicates (repeated or
        #: backward stamps): they arrived, so a stamp step over them lost none of them.
        self._dropped_since = 0
        self._marks = PeriodMarks(time.monotonic())
        self._map_latch = MapLatch()
        self._map_values = MapValues()

        self._pipeline = StreamingPipeline(self._config, self._prior)
        self._restore()

        # The output covariance's bytes, cached (the input's layout is cached by
        # _set_frame's reset and _learn_layout).
        self._cov = OutputCovariance()

        self._pub_cal = self.create_publisher(Imu, 'accel/calibrated', calibrated_qos())
        self._latch = ActiveLatch(p['active_per_sample'])
        self._per_sample = self._latch.per_sample   # read by the tests' harness
        self._pub_active = self.create_publisher(
            Bool, 'accel/active', calibrated_qos() if self._latch.per_sample else LATCHED_QOS)
        self._pub_window = self.create_publisher(Vector3Stamped, WINDOW_TOPIC, WINDOW_QOS)
        #: Every verdict published on accel/active (on change), the last 100.
        self.active_changes = self._latch.changes
        self._span = WindowSpan()
        #: Messages published on accel/activity_window so far.
        self.windows_published = 0
        if not self._latch.per_sample:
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
            f'{self._state.path})')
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
        return window_text(self._config.window_size, self._window_seconds, self._rate_hz,
                           self._expected_hz, self._probe is not None)

    def _prior_text(self):
        """Return the log line that says which prior and which spread the node starts from."""
        return prior_text(self._prior, self._prior_source, self._config)

    def _claim_name(self):
        """Claim this node's name on the host (NameInUse: another process runs it)."""
        if getattr(self.context, 'accel_selfcal_isolated', False):
            return None   # nothing outside this process reaches its nodes
        try:
            return claim_name('calibrator', self._fq_name, self.context.get_domain_id())
        except StateError:
            self._state.unlock()
            raise

    def _restore(self):
        try:
            pipeline = self._state.restore(self._config, self._prior, self._sanity_ref)
        except StateError:
            if self._claim is not None:
                self._claim.close()
            raise
        if pipeline is not None:
            self._pipeline = pipeline

    # -- the per-message path --------------------------------------------------------------
    def _drop(self, kind, detail):
        so_far = self._n.count(kind)
        if kind not in _DUPLICATES:
            self._dropped_since += 1
        if self._throttle.ready(kind):   # one throttle per kind, not one for all
            self.get_logger().warning(f'dropped input sample ({kind}): {detail} '
                                      f'[{so_far} so far]')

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
        self._n.received += 1
        lay = self._layout
        if (lay is None or len(data) != lay.n or data[1] != lay.order   # Layout.matches,
                or not data.startswith(lay.head, 12)):                  # inlined
            lay = self._learn_layout(data)
            if lay is None:
                return
        sec, nanosec, x, y, z = lay.fields.unpack_from(data, 4)
        lo, hi = self._lo, self._hi
        if not in_range(x, y, z, lo, hi):
            return self._drop(*value_drop(x, y, z, lo, hi))
        if lay is not self._layout:
            self._adopt(lay)
        t = sec * 1_000_000_000 + nanosec
        last = self._last_t
        if (self._probe is not None or not self._stamps.on_time(t, last)) \
                and not self._stamp_ok(t, last):
            return
        self._span.start(t)
        pipe = self._pipeline
        try:
            gx, gy, gz, active = pipe.process_xyz(x, y, z)
        except Exception as exc:  # noqa: BLE001 - one bad sample must never stop the node
            return self._drop('pipeline_error', f'{type(exc).__name__}: {exc}')
        scale = self._scale
        out = scaled(gx, gy, gz, scale)
        if out is None:
            return self._drop('non_finite_output',
                              f'calibrated ({gx * scale}, {gy * scale}, {gz * scale})')
        self._last_t = t
        self._dropped_since = 0
        self._last_arrival = time.monotonic()
        self._pub_cal.publish(with_acceleration(data, lay, *out,
                                                self._cov.blob(pipe, scale, lay, data)))
        if self._latch.publishes(active):
            self._pub_active.publish(active_cdr(active))
        msg = self._span.closed(pipe, t, self._frame)
        if msg is not None:
            self._pub_window.publish(msg)
            self.windows_published += 1
        self._n.published += 1

    def _publish_active(self, active):
        if self._latch.publishes(active):
            self._pub_active.publish(active_cdr(active))

    def _learn_layout(self, data):
        """Check a message's structure and frame_id; return its layout, or None (dropped).

        The layout (length, byte order, frame_id block, precompiled structs) is kept by
        :meth:`_adopt` once the sample's value has passed too.
        """
        lay = read_layout(data, self._frame_cdr, self._frame)
        if type(lay) is Drop:
            return self._drop(*lay)
        return lay

    def _adopt(self, lay):
        """Keep ``lay`` for the next messages; lock its frame_id if none is locked yet.

        Called once its sample's value passed, so a bad sample never locks the frame.
        """
        self._layout = lay
        if self._frame_cdr is None:
            self._frame_cdr = lay.frame_cdr
            self._frame = lay.frame_id

    def _stamp_ok(self, t, last):
        """Check a stamp beyond an on-time step: drops, gaps, losses, the rate probe.

        Returns False when the sample was dropped (repeated, backwards or future stamp).
        The loss counter measures the rate from these steps while it learns (it learns
        again once a diagnostics period), so losses count at the rate of the stamps.
        """
        found = self._stamps.check(t, last, self.get_clock().now().nanoseconds,
                                   time.monotonic() - self._last_arrival,
                                   self._dropped_since)
        if found is not None:
            if type(found) is Drop:
                self._drop(*found)
                return False
            self._event(*found)
        if self._probe is not None:
            self._probe_rate(t)
        elif self._from_seconds and self._probed_at is not None \
                and not within(self._stamps.loss.rate_hz, self._probed_at, RATE_FOLLOW):
            # the stamps' rate moved (a driver's rate_hz set at runtime): measure it again
            self.get_logger().info(
                f'input rate now about {self._stamps.loss.rate_hz:.3f} Hz from the stamps '
                f'(the window was sized at {self._rate_hz or self._expected_hz:.3f} Hz): '
                'measuring it again')
            self._probe = RateProbe(self._stamps.loss.rate_hz)
        return True

    def _probe_rate(self, t):
        """Take a stamp into the rate probe; once it is done, size the window from the rate.

        The samples taken in so far only probed the rate: the window in progress is
        dropped (their flags stay the prior's passive), and the first real window starts
        at this sample with the size the measured rate gives (calibrator_input.RateProbe).
        """
        found = self._probe.add(t)
        if found is None:
            return
        self._probe = None
        self._probed_at = self._stamps.loss.rate_hz   # the loss counter's rate by then
        if found.rate_hz is None:
            return
        if found.irregular:
            self.get_logger().warning(
                f'input stamps irregular over {RATE_PROBE_MAX} probes of {RATE_PROBE} steps: '
                'rate from the median of their medians')
        self._rate_hz = found.rate_hz
        self._pipeline.set_rate(found.rate_hz)   # the learners' seconds follow the stamps
        window = probe_window(found, self._window_seconds, self._config.window_size)
        if window is not None:
            self._pipeline.reset_window()
            self._span.restart()
            self._pipeline.set_window_size(window)
            self._config = dataclasses.replace(self._config, window_size=window)
        self.get_logger().info(f'input rate {self._rate_hz:.3f} Hz from the stamps: window '
                               f'{self._window_text()}')

    def _event(self, kind, detail, skipped=0):
        so_far = self._n.count(kind)
        self._pipeline.reset_window(skipped)
        self._span.restart()
        if self._throttle.ready(kind):
            self.get_logger().warning(f'{detail}: window in progress reset, calibration '
                                      f'kept [{kind} {so_far} so far]')

    def _on_temperature(self, msg):
        """Take the sensor's temperature; a value that is no reading is a counted drop."""
        try:
            self._pipeline.set_temperature(float(msg.temperature))
        except ValueError as exc:
            self._bad_temperature += 1
            self.get_logger().warning(f'accel/temperature dropped: {exc} '
                                      f'[{self._bad_temperature} so far]',
                                      throttle_duration_sec=10.0)

    # -- factory calibration -------------------------------------------------------------
    def _on_factory(self, msg):
        try:
            factory = factory_map(msg.data, self._sanity_ref)
        except ValueError as exc:
            self.get_logger().warning(f'ignored accel/factory_calibration: {exc}')
            return
        refused = factory_refusal(factory, self._prior, self._prior_source, self._units)
        if refused == FACTORY_KEEP_PARAMS:
            self.get_logger().info('accel/factory_calibration received; the prior from '
                                   'parameters stays in force')
        elif refused == FACTORY_WRONG_UNITS:
            self.get_logger().warning(f'accel/factory_calibration ignored: it is in ZSTAR '
                                      f'counts, the input is in {self._units}',
                                      throttle_duration_sec=60.0)
        if refused is not None:
            return
        try:
            pipeline = with_prior(self._pipeline, factory)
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
        result, changes, seconds = tunable_changes(self._spec_by_name, parameters,
                                                   self._window_seconds,
                                                   self._rate_hz or self._expected_hz)
        if not result.successful or not changes:
            return result
        result, self._config = apply_changes(self._pipeline, self._config, changes)
        if not result.successful:
            return result
        if ends_probe(changes, seconds):
            self._probe = None  # samples from now on; a probe in progress is moot
        if 'window_size' in changes:
            self._from_seconds = seconds
        self.get_logger().info('set ' + ', '.join(f'{k}={v!r}' for k, v in changes.items()))
        return result

    # -- persistence and services --------------------------------------------------------
    def _payload(self):
        return state_payload(self._fq_name, self._config, self._prior, self._prior_source,
                             self._pipeline)

    def save_state(self):
        """Save the pipeline's state now (atomically); return the file's path.

        Raises
        ------
        OSError, StateError
            If the state cannot be written.
        """
        return self._state.save(self._payload())

    def _save_logged(self):
        """Save; on failure log (once a minute), count, and raise diagnostics to WARN."""
        return self._state.save_logged(self._payload)

    @property
    def _saves(self):
        return self._state.saves          # read by bench/soak.py

    @property
    def _save_failures(self):
        return self._state.save_failures  # read by bench/soak.py

    def _srv_save(self, request, response):
        response.success, response.message = self._save_logged()
        return response

    def _srv_reset(self, request, response):
        self._pipeline = StreamingPipeline(self._config, self._prior)
        if self._rate_hz:   # the rate the stamps showed, not expected_rate_hz
            self._pipeline.set_rate(self._rate_hz)
        self._set_frame(self._want_frame)
        self._span.restart()
        self._last_t = None
        self._dropped_since = 0
        ok, message = self._save_logged()
        self.get_logger().info('calibration reset to the prior')
        response.success = ok
        response.message = 'reset to the prior; ' + message
        return response

    def destroy_node(self):
        """Save the state, release its lock, then destroy the node."""
        self._save_logged()
        self._state.unlock()
        if self._claim is not None:
            self._claim.close()
        return super().destroy_node()

    # -- diagnostics ---------------------------------------------------------------------
    @property
    def calibration(self):
        """Return the CalibrationMap in force (the prior during warm-up)."""
        return self._pipeline.calibration

    @property
    def temperature(self):
        """Return the sensor's last degC accepted on accel/temperature, or None."""
        return self._pipeline.temperature

    @property
    def prior(self):
        """Return ``(prior CalibrationMap, source)``; source is params, factory or nominal."""
        return self._prior, self._prior_source

    def counters(self):
        """Return the input counters: received, published and one per drop/event kind."""
        return self._n.as_dict(self._stamps.loss.lost)

    def _publish_map(self):
        cal = self._pipeline.calibration
        if self._map_latch.changed(cal):
            self._pub_map.publish(map_message(cal))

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
        loss = self._stamps.loss
        loss.relearn()   # the loss counter measures the stamps' rate again
        rate, dropped, lost = self._marks.advance(time.monotonic(), self._n.received,
                                                  self._n.dropped(), loss.lost)
        self._publish_map()
        cal = self._pipeline.calibration
        stats = self._pipeline.stats()
        values = calibration_values(
            self._config, stats, cal, self._map_values.of(cal), self._state.values(),
            prior_source=self._prior_source, window_seconds=self._window_seconds,
            rate_hz=self._rate_hz, input_units=self._units,
            sensor_profile=self._profile.name)
        level, message = calibration_level(self._config, stats, cal, self._prior_source,
                                           self._state.save_error)
        hw = input_hardware_id(self._raw_sub.topic_name, self._frame)
        prefix = status_prefix(self)
        cal_status = status_tuple(prefix, 'calibration', level, message, hw, values)
        in_level, in_message = input_level(rate, self._expected_hz, dropped, lost)
        counts = dict(self.counters(), temperature_dropped=self._bad_temperature)
        in_values = input_values(rate, self._expected_hz, counts)
        in_status = status_tuple(prefix, 'input', in_level, in_message, hw, in_values)
        if warns_no_input(in_level, self._n.received):
            self.get_logger().warning(f'no input on {self._raw_sub.topic_name}',
                                      throttle_duration_sec=30.0)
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
    return startup.run('calibrator', CalibratorNode, make_executor,
                       lambda executor, stop: spin(executor, stop=stop), args)


if __name__ == '__main__':
    raise SystemExit(main())
