"""``accel-selfcal demo`` (``make demo``): the whole system at work on the embedded default.

An emulated ZSTAR stick on a pseudo-terminal serves ``bags/showcase``'s ``/accel/raw``
(the simulator's showcase while the bag is not there); the real ``ZstarDriverNode`` polls
it, the real ``CalibratorNode`` calibrates, and an ``EmulatorBridge`` drives simulated
time in lockstep (``/clock``, ``/accel/truth``, ``/activity/label``), all in this one
process over real rclpy topics. A live status line goes to standard error, a summary
table (or ``--json``) to standard output, and a PNG of the run is written. See
docs/demo.md.
"""
import json
import os
from pathlib import Path
import signal
import sys
import tempfile
import threading
import time

import numpy as np

from accel_selfcal.tools.argtypes import non_negative_float, positive_float

#: The bundled bag the demo serves (found by accel_selfcal.resources.bundled_bag).
DEFAULT_BAG = Path('bags') / 'showcase'
#: The PNG written when ``--plot`` is not given (in the cwd, else in the temp dir).
DEFAULT_PLOT = 'accel_selfcal_demo.png'
#: Real seconds without a new calibrated sample after which the run is declared stalled.
STALL_S = 10.0
#: Samples behind the newest after which a missing one no longer holds up the error.
HORIZON_SAMPLES = 40
#: Samples the lockstep may run ahead of the calibrated output (accel/raw keeps 5).
FLOW_WINDOW = 3
#: Real seconds the lockstep waits for the calibrator before going on regardless.
GATE_TIMEOUT_S = 2.0
#: Real seconds for in-flight messages to arrive at the end.
GRACE_S = 1.0
#: Real seconds the driver and calibrator get to connect and exchange the factory map.
CONNECT_S = 10.0
#: Methods evaluated at the end (the live output is ``streaming`` in the report).
EVAL_METHODS = ('nominal', 'factory', 'streaming', 'gietzelt2008', 'gravity')
#: Methods drawn in the plot.
PLOT_METHODS = ('factory', 'streaming', 'gietzelt2008', 'gravity')


def add_arguments(parser):
    """Register the arguments of ``demo``."""
    parser.add_argument('--bag', metavar='PATH', default=None,
                        help='bag whose /accel/raw the emulated stick serves (default '
                             'bags/showcase, else the simulator\'s showcase, seed 0)')
    parser.add_argument('--speed', type=non_negative_float, default=0.0, metavar='X',
                        help='simulated seconds per real second; 0 (default) as fast as the '
                             'lockstep runs, 1 real time')
    parser.add_argument('--duration', type=positive_float, default=None, metavar='S',
                        help='simulated seconds to run (default: the whole recording)')
    parser.add_argument('--method', choices=('gietzelt2008', 'gravity'), default=None,
                        help="calibration the calibrator publishes (default: the node's "
                             'default; both methods learn all the time)')
    parser.add_argument('--plot', metavar='FILE.png', default=None,
                        help=f'PNG to write (default ./{DEFAULT_PLOT}, or in the temp dir '
                             'when the cwd is not writable)')
    parser.add_argument('--json', action='store_true',
                        help='print exactly one JSON object on standard output')
    parser.add_argument('--no-status', action='store_true',
                        help='no live status line on standard error')
    parser.add_argument('--visible', action='store_true',
                        help='join the ROS graph of ROS_DOMAIN_ID (so `ros2 topic echo` '
                             'sees the demo); default: a private graph no other process '
                             'can disturb')


def run(args):
    """Run the demo; return the exit status (0 on success, 1 if samples were lost).

    DDS stays on 127.0.0.1: the loopback Fast DDS profile unless
    FASTRTPS_DEFAULT_PROFILES_FILE is set (``=`` empty: none, every interface).
    """
    from accel_selfcal.resources import use_loopback_profile
    use_loopback_profile()
    recording, source = load_demo_recording(args.bag)
    if args.duration is not None:
        recording = truncate(recording, args.duration)
    plot = args.plot or default_plot_path()
    status = _status_writer(enabled=not args.no_status)
    try:
        summary = run_demo(recording, source=source, speed=args.speed, method=args.method,
                           plot=plot, status=status, visible=args.visible)
    except KeyboardInterrupt:
        sys.stderr.write('accel-selfcal demo: interrupted, shut down cleanly\n')
        return 130
    if args.json:
        sys.stdout.write(json.dumps(summary, allow_nan=False) + '\n')
    else:
        from accel_selfcal.demo_status import format_summary
        sys.stdout.write(format_summary(summary))
    sys.stdout.flush()
    if summary['samples']['lost']:
        sys.stderr.write(f'accel-selfcal demo: {summary["samples"]["lost"]} samples lost\n')
        return 1
    return 0


# -- the source ---------------------------------------------------------------------------
def load_demo_recording(bag=None):
    """Return ``(recording, source)``: ``bag``, else ``bags/showcase``, else the simulator.

    Raises
    ------
    BagError
        When ``bag`` is given and unreadable (a ValueError: exit status 2).
    """
    from accel_selfcal.bag import read_recording
    if bag is not None:
        return _checked(read_recording(bag), str(bag)), str(bag)
    from accel_selfcal.resources import bundled_bag
    why = 'not found'
    found = bundled_bag(DEFAULT_BAG.name)   # share/accel_selfcal/bags or the clone
    for path in [found] if found is not None else []:
        try:
            return _checked(read_recording(path), str(path)), str(path)
        except ValueError as exc:     # BagError: half written, say
            why = f'unreadable ({exc})'
    from accel_selfcal.sim.scenarios import simulate
    sys.stderr.write(f'accel-selfcal demo: {DEFAULT_BAG} {why}; serving the '
                     'simulator\'s showcase (seed 0) instead\n')
    return simulate('showcase', seed=0), 'simulator showcase (seed 0)'


def _checked(recording, name):
    raw = np.asarray(recording.raw, dtype=float)
    if len(recording) == 0 or not np.all(np.isfinite(raw)):
        raise ValueError(f'{name}: /accel/raw must be non-empty and finite for the '
                         'emulated stick')
    return recording


def truncate(recording, duration_s):
    """Return the first ``duration_s`` seconds of a recording (at least one sample)."""
    from dataclasses import replace
    n = max(1, min(len(recording), int(round(float(duration_s) * recording.rate_hz))))

    def cut(values):
        return None if values is None else values[:n]
    return replace(recording, t_ns=recording.t_ns[:n], raw=recording.raw[:n],
                   truth_g=cut(recording.truth_g), labels=cut(recording.labels),
                   calibrated=cut(recording.calibrated), active=cut(recording.active))


def default_plot_path():
    """Return ``./accel_selfcal_demo.png`` when the cwd is writable, else one in /tmp."""
    if os.access(os.getcwd(), os.W_OK):
        return os.path.join(os.getcwd(), DEFAULT_PLOT)
    return os.path.join(tempfile.gettempdir(), DEFAULT_PLOT)


# -- the run --------------------------------------------------------------------------------
def run_demo(recording, source='', speed=0.0, method=None, plot=None, status=None,
             visible=False, stall_s=STALL_S):
    """Run the emulator, driver, calibrator and bridge over ``recording``; return a summary.

    Parameters
    ----------
    recording : Recording
        What the stick serves, once (raw counts; truth and labels for the figures).
    source : str
        What to call it in the summary.
    speed : float
        Simulated seconds per real second (0: as fast as the lockstep runs).
    method : str, optional
        The calibrator's ``method`` parameter.
    plot : str, optional
        PNG to write (None: none).
    status : StatusWriter, optional
        Live status line (None: none).
    visible : bool
        Join the ROS graph of ROS_DOMAIN_ID instead of a private one.
    stall_s : float
        Real seconds without progress after which the run stops (the rest counts as lost).

    Returns
    -------
    dict
        The ``--json`` object: ``source``, ``samples`` (requested, served, published_raw,
        received, calibrated, lost), ``timing``, ``calibrations``, ``driver``,
        ``evaluation`` (an ``evaluate`` report), ``plot``.

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C or SIGTERM, after a clean shutdown.
    RuntimeError
        When the driver cannot connect to the emulated stick.
    """
    n = len(recording)
    run = _Run(recording, speed, method, visible)
    previous = _install_sigterm()
    try:
        run.start()
        run.wait(status, stall_s)
    finally:
        run.stop()
        if status is not None:
            status.close()
        _restore_sigterm(previous)
    return _summarise(run, recording, source, n, plot)


class _Run:
    """The nodes of one demo run and the monitor that collects their output."""

    def __init__(self, recording, speed, method, visible):
        self.recording = recording
        self.n = len(recording)
        self.speed = float(speed)
        self.method = method
        self.visible = visible
        self.period_ns = int(round(1e9 / float(recording.rate_hz or 20.0)))
        from accel_selfcal.demo_status import LiveError
        self.live = LiveError(self.n)
        # the trace of each accel/calibrated message's linear_acceleration_covariance (the
        # calibrator's posterior for that sample, in the output unit squared); NaN: unknown
        self.variance = np.full(self.n, np.nan)
        self.active_log = []            # accel/active values (on change) in arrival order
        self.windows = []               # (run index of its last sample, verdict) per window
        self.calibrated_order = []      # run index of each accel/calibrated, in order
        self.unpaired = 0               # calibrated or truth stamps outside the run
        self.labels_seen = []
        self.calibration = None         # latest accel/calibration [offset..., sens...]
        self.t_real = None
        self.t_real_end = None
        self.ctx = self.emulator = None
        self.executors, self._spins = [], []
        self._stopping = False
        self._progress = threading.Condition()
        self.gate_timeouts = 0
        self.driver = self.calibrator = self.bridge = self.monitor = None
        self._state_dir = None
        self.final_calibration = None
        self.driver_counters = {}
        self.calibrator_counters = {}
        self.served = 0
        self.bridge_timeouts = 0

    # -- start ------------------------------------------------------------------------
    def start(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from accel_selfcal.ros.calibrator_node import CalibratorNode
        from accel_selfcal.ros.driver_node import ZstarDriverNode
        from accel_selfcal.ros.emulator_bridge import EmulatorBridge
        from accel_selfcal.zstar.emulator import ZstarEmulator

        from accel_selfcal.ros.context import private_context
        self.ctx = private_context(isolated=not self.visible, signal_handlers=False)
        self.emulator = ZstarEmulator(self.recording).start()
        self._state_dir = tempfile.mkdtemp(prefix='accel_selfcal_demo_')
        self.driver = ZstarDriverNode(context=self.ctx, parameter_overrides=[
            Parameter('port', value=self.emulator.port_path),
            Parameter('rate_hz', value=float(self.recording.rate_hz or 20.0)),
            Parameter('use_sim_time', value=True),
            # the longest wait for an answer the driver allows (it caps it at 0.9 of the
            # period, 45 ms at 20 Hz): on a loaded machine 30 ms lost a few samples
            Parameter('read_timeout_s', value=1.0)])
        overrides = [Parameter('state_file',
                               value=os.path.join(self._state_dir, 'calibrator_state.json')),
                     Parameter('save_period_s', value=0.0),
                     Parameter('expected_rate_hz', value=float(self.recording.rate_hz))]
        if self.method:
            overrides.append(Parameter('method', value=self.method))
        self.calibrator = CalibratorNode(context=self.ctx, parameter_overrides=overrides)
        self.monitor = self._make_monitor(rclpy)
        # serves the run's samples once; after each one the flow control may hold it
        self.bridge = EmulatorBridge(self.emulator, speed=self.speed, context=self.ctx,
                                     max_samples=self.n, on_sample=self._on_bridge_sample)
        # Two executors, each spun by its own thread: the lockstep path (the driver's
        # /clock subscription and poll timer) never queues behind the calibrator's and the
        # monitor's callbacks, which roughly doubles the lockstep rate.
        self.executors = [SingleThreadedExecutor(context=self.ctx) for _ in range(2)]
        for node in (self.driver, self.bridge):
            self.executors[0].add_node(node)
        for node in (self.calibrator, self.monitor):
            self.executors[1].add_node(node)
        self._spins = [threading.Thread(target=self._spin_loop, args=(ex,), daemon=True,
                                        name=f'demo_executor_{i}')
                       for i, ex in enumerate(self.executors)]
        for thread in self._spins:
            thread.start()
        self._wait_connected()
        self.t_real = time.monotonic()
        self.bridge.start()

    def _spin_loop(self, executor):
        while self.ctx.ok() and not self._stopping:
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001  the context went away under the executor
                if self.ctx.ok() and not self._stopping:
                    raise
                return

    def _wait_connected(self):
        deadline = time.monotonic() + CONNECT_S
        while time.monotonic() < deadline:
            if self.driver.connected and _prior_ready(self.calibrator, self.driver.factory):
                return
            time.sleep(0.02)
        if not self.driver.connected:
            raise RuntimeError(f'the driver did not connect to the emulated stick at '
                               f'{self.emulator.port_path} within {CONNECT_S:.0f} s')

    def _make_monitor(self, rclpy):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Imu
        from std_msgs.msg import Bool, Float64MultiArray, String
        from accel_selfcal.ros.conversions import calibrated_qos, LATCHED_QOS

        node = rclpy.create_node('accel_selfcal_demo', context=self.ctx)
        node.create_subscription(Imu, 'accel/calibrated', self._on_calibrated,
                                 calibrated_qos())
        from geometry_msgs.msg import Vector3Stamped
        node.create_subscription(Bool, 'accel/active', self._on_active, QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        node.create_subscription(Vector3Stamped, 'accel/activity_window', self._on_window,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        node.create_subscription(Imu, '/accel/truth', self._on_truth, calibrated_qos())
        node.create_subscription(Float64MultiArray, 'accel/calibration',
                                 self._on_calibration, LATCHED_QOS)
        node.create_subscription(String, '/activity/label', self._on_label, QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        return node

    # -- monitor callbacks (executor thread) --------------------------------------------
    def _index(self, stamp):
        t = stamp.sec * 1_000_000_000 + stamp.nanosec - self.bridge.start_ns
        k, rem = divmod(t, self.period_ns)
        if rem or not 0 <= k < self.n:
            self.unpaired += 1
            return None
        return k

    def _store(self, msg, values, seen):
        """Put an Imu's acceleration at its sample's row; return the row (None: unpaired)."""
        k = self._index(msg.header.stamp)
        if k is not None:
            acc = msg.linear_acceleration
            values[k] = (acc.x, acc.y, acc.z)
            seen[k] = True
        return k

    def _on_calibrated(self, msg):
        k = self._store(msg, self.live.calibrated, self.live.has_calibrated)
        if k is None:
            return
        cov = msg.linear_acceleration_covariance
        self.variance[k] = float(cov[0]) + float(cov[4]) + float(cov[8])
        with self._progress:
            self.calibrated_order.append(k)
            self._progress.notify_all()

    def _on_active(self, msg):
        self.active_log.append(bool(msg.data))

    def _on_window(self, msg):
        k = self._index(msg.header.stamp)
        if k is not None:
            self.windows.append((k, msg.vector.x == 1.0))

    def _on_truth(self, msg):
        self._store(msg, self.live.truth, self.live.has_truth)

    def _on_calibration(self, msg):
        if len(msg.data) == 6:
            self.calibration = list(msg.data)

    def _on_label(self, msg):
        self.labels_seen.append(msg.data)

    def _on_bridge_sample(self, t_ns, index):
        """Hold the lockstep after a served sample while the calibrator lags (bridge hook).

        ``accel/raw`` is best effort, keep last 5, so a lockstep that ran ahead of the
        calibrator's executor would overwrite samples. The last sample is not held: the
        bridge's loop ends right after it (``max_samples``).
        """
        steps = len(self.bridge.stamps)
        if steps < self.n:
            self._gate(steps)

    def _gate(self, steps):
        """Block the lockstep while more than FLOW_WINDOW samples await calibration."""
        deadline = time.monotonic() + GATE_TIMEOUT_S
        with self._progress:
            while steps - len(self.calibrated_order) > FLOW_WINDOW and not self._stopping:
                left = deadline - time.monotonic()
                if left <= 0:
                    self.gate_timeouts += 1
                    return
                self._progress.wait(min(left, 0.1))

    # -- wait -----------------------------------------------------------------------------
    def done(self):
        """Return the number of samples seen calibrated."""
        return len(self.calibrated_order)

    def wait(self, status, stall_s):
        """Run until every sample is seen calibrated, the bridge is done, or a stall."""
        last_done, last_progress = 0, time.monotonic()
        mark = (time.monotonic(), 0)
        while True:
            done = self.done()
            now = time.monotonic()
            if done != last_done:
                last_done, last_progress = done, now
            if done >= self.n or now - last_progress > stall_s:
                break
            if self.bridge.done.is_set() and now - last_progress > GRACE_S:
                break     # the last /clock step was answered; what is missing is lost
            if status is not None and status.due():
                rate = (done - mark[1]) / max(now - mark[0], 1e-9)
                mark = (now, done)
                status.write(self.status_line(rate))
            time.sleep(0.02)
        self.t_real_end = time.monotonic()
        if status is not None and status.enabled:
            elapsed = max(self.t_real_end - self.t_real, 1e-9)
            status.write(self.status_line(self.done() / elapsed))

    def status_line(self, rate):
        """Return the status line now (``rate``: samples per real second lately)."""
        from accel_selfcal.demo_status import format_status
        cal = self.calibration
        done = self.done()
        horizon = self._horizon()
        lost = max(0, horizon - int(self.live.has_calibrated[:max(0, horizon)].sum()))
        return format_status(done * self.period_ns / 1e9, self.n * self.period_ns / 1e9,
                             rate, self.active_log[-1] if self.active_log else None,
                             None if cal is None else cal[:3],
                             None if cal is None else cal[3:], self.live.update(horizon),
                             lost=lost)

    def _horizon(self):
        """Return the index before which a sample still missing is taken as lost."""
        order = self.calibrated_order
        return (order[-1] - HORIZON_SAMPLES) if order else 0

    # -- stop ---------------------------------------------------------------------------
    def stop(self):
        """Stop everything in order; safe after a partial start and after Ctrl-C."""
        if self.bridge is not None:
            self.bridge.stop()                 # no /clock step, hence no poll, after this
            self.bridge_timeouts = self.bridge.timeouts
        if self.driver is not None:
            self._drain()
            self.driver_counters = dict(self.driver.counters)
        if self.calibrator is not None:
            from accel_selfcal.ros.replayer import node_calibration
            self.final_calibration = node_calibration(self.calibrator)
            self.calibrator_counters = self.calibrator.counters()
        self._stopping = True
        for thread in self._spins:
            thread.join(timeout=3.0)
        for executor in self.executors:
            executor.shutdown(timeout_sec=1.0)
        # the driver first: it joins its worker, so nothing publishes after this
        for node in (self.driver, self.calibrator, self.monitor, self.bridge):
            if node is not None:
                node.destroy_node()
        if self.ctx is not None:
            self.ctx.try_shutdown()
        if self.emulator is not None:
            self.served = len(self.emulator.served)
            self.emulator.stop()
        if self._state_dir is not None:
            import shutil
            shutil.rmtree(self._state_dir, ignore_errors=True)

    def _drain(self):
        """Wait briefly for the calibrated output of what the driver published."""
        deadline = time.monotonic() + GRACE_S
        while time.monotonic() < deadline and self._spins and self.ctx.ok():
            published = self.driver.counters['published']
            if self.done() >= min(self.n, published) and (
                    len(self.windows) >= self.calibrator.windows_published):
                return
            time.sleep(0.01)


def _prior_ready(calibrator, factory):
    """Return whether the calibrator took the driver's factory calibration as its prior."""
    if factory is None:
        return True      # the stick gave none: the calibrator stays on its nominal prior
    prior, source = calibrator.prior
    if source == 'params':
        return True      # a prior from parameters: the factory calibration does not replace it
    data = factory.as_list()
    return (np.array_equal(prior.offset, data[:3])
            and np.array_equal(prior.sensitivity, data[3:]))


# -- the summary ----------------------------------------------------------------------------
def _summarise(run, recording, source, n, plot):
    from accel_selfcal.core.types import Recording
    from accel_selfcal.evaluation import evaluate_recording

    live = run.live
    live.finish()
    got = live.has_calibrated.copy()
    # each sample's flag: the verdict of the last window closed at or before it (the
    # stamped accel/activity_window; accel/active itself is published on change)
    ends = np.array(sorted(run.windows), dtype=int).reshape(-1, 2)
    last = np.searchsorted(ends[:, 0], np.arange(n), side='right') - 1
    active = np.where(last >= 0, ends[np.maximum(last, 0), 1] == 1, False) if len(ends) \
        else np.zeros(n, dtype=bool)
    has_active = got.copy()
    calibrated = int(got.sum())
    real_s = max((run.t_real_end or time.monotonic()) - (run.t_real or time.monotonic()),
                 1e-9)
    sim_s = calibrated * run.period_ns / 1e9
    final = run.final_calibration
    calibrations = {'live calibrator': None if final is None else _cal_dict(final)}
    summary = {
        'source': source,
        'samples': {'requested': n, 'served': int(run.served),
                    'published_raw': int(run.driver_counters.get('published', 0)),
                    'received': int(run.calibrator_counters.get('received', 0)),
                    'calibrated': calibrated,
                    'lost': int(n - calibrated),
                    'active_flags': int(len(run.active_log)),
                    'activity_windows': int(len(run.windows)),
                    'dropped_by_calibrator': {k: int(v) for k, v in
                                              run.calibrator_counters.items()
                                              if k not in ('received', 'published') and v},
                    'unpaired_stamps': int(run.unpaired)},
        'timing': {'sim_s': sim_s, 'real_s': real_s, 'samples_per_s': calibrated / real_s,
                   'speedup': sim_s / real_s, 'speed': run.speed,
                   'bridge_timeouts': int(run.bridge_timeouts),
                   'flow_control_timeouts': int(run.gate_timeouts)},
        'driver': {k: int(v) for k, v in run.driver_counters.items()},
        'calibrations': calibrations,
        'evaluation': None,
        'plot': None,
    }
    keep = got & has_active
    if keep.any():
        idx = np.flatnonzero(keep)
        rec = Recording(
            t_ns=recording.t_ns[idx], raw=np.asarray(recording.raw)[idx],
            truth_g=live.truth[idx] if live.has_truth[idx].all() else None,
            labels=None if recording.labels is None else np.asarray(recording.labels)[idx],
            factory=recording.factory, calibrated=live.calibrated[idx], active=active[idx],
            rate_hz=recording.rate_hz, meta={'source': source, 'final_calibration': final})
        evaluation = evaluate_recording(rec, methods=EVAL_METHODS, name=source)
        _add_live_posterior(evaluation, run.variance[idx], rec.calibrated)
        _add_floor(evaluation, recording, idx)
        summary['evaluation'] = evaluation.report
        if rec.truth_g is not None:
            summary['error_over_time'] = _error_over_time(recording, rec, idx)
        for name in ('factory', 'gietzelt2008', 'gravity'):
            cal = evaluation.calibrations.get(name)
            calibrations[name] = None if cal is None else _cal_dict(cal)
        if plot:
            summary['plot'] = _plot(evaluation, plot, source, active[idx])
    return summary


def _add_live_posterior(evaluation, variance, calibrated):
    """Give the live output the spread its messages stated (sqrt of the covariance trace).

    In g whatever the output unit (as ``evaluate`` reads the stream); left out when a
    message stated none (an all-zero covariance: unknown, REP-145).
    """
    from accel_selfcal.core.units import STANDARD_GRAVITY
    variance = np.asarray(variance, dtype=float)
    if variance.size == 0 or not np.all(np.isfinite(variance)) or np.any(variance <= 0.0):
        return
    norm = float(np.median(np.linalg.norm(np.asarray(calibrated, dtype=float), axis=1)))
    scale = STANDARD_GRAVITY if norm > 0.5 * STANDARD_GRAVITY else 1.0
    evaluation.output_sd_g['streaming'] = np.sqrt(variance) / scale


def _add_floor(evaluation, recording, idx):
    """Give the plot its floor: the simulator's oracle on the samples evaluated."""
    if evaluation.floor_g is not None or evaluation.truth_g is None:
        return
    try:
        from accel_selfcal.sim.scenarios import oracle_g
        evaluation.floor_g = oracle_g(recording)[idx]
    except (ValueError, KeyError, TypeError, AttributeError):
        pass


def _error_over_time(recording, rec, idx):
    """Return the live output's error against time beside the factory map and the floor.

    The floor is the simulator's oracle (the true per-axis map at each sample's
    temperature), when the recording carries the simulator's meta.
    """
    from accel_selfcal.demo_status import error_over_time
    t_s = (np.asarray(rec.t_ns, dtype=np.int64) - int(rec.t_ns[0])) / 1e9
    outputs = {'live calibrator': rec.calibrated}
    if recording.factory is not None:
        outputs['factory'] = recording.factory.apply(np.asarray(rec.raw, dtype=float))
    try:
        from accel_selfcal.sim.scenarios import oracle_g
        outputs['oracle floor'] = oracle_g(recording)[idx]
    except ValueError:
        pass
    return error_over_time(t_s, rec.truth_g, outputs, bins=8)


def _cal_dict(cal):
    out = {'offset': [float(v) for v in cal.offset],
           'sensitivity': [float(v) for v in cal.sensitivity], 'method': str(cal.method)}
    if not all(np.isfinite(out['offset'] + out['sensitivity'])):
        raise RuntimeError(f'non-finite calibration {out}')
    return out


def _plot(evaluation, path, source, live_active):
    """Draw the run: the live accel/active flags as the detector bar, a few methods."""
    from accel_selfcal.plots import plot_evaluation
    return plot_evaluation(demo_view(evaluation, live_active), path,
                           title=f'accel-selfcal demo: {source}')


def demo_view(evaluation, live_active):
    """Return the Evaluation the demo draws: :data:`PLOT_METHODS`, the live output renamed.

    ``streaming`` (the calibrator's accel/calibrated, with the spread its messages stated)
    becomes ``live calibrator``; the detector bar shows the live accel/active flags.
    """
    from dataclasses import replace

    def live(name):
        return 'live calibrator' if name == 'streaming' else name
    outputs = {live(k): v for k, v in evaluation.outputs.items() if k in PLOT_METHODS}
    sd = {live(k): v for k, v in evaluation.output_sd_g.items()}
    return replace(evaluation, outputs=outputs, detector_active=live_active, output_sd_g=sd)


# -- signals and small helpers --------------------------------------------------------------
def _install_sigterm():
    if threading.current_thread() is not threading.main_thread():
        return None

    def interrupt(signum, frame):
        raise KeyboardInterrupt
    return signal.signal(signal.SIGTERM, interrupt)


def _restore_sigterm(previous):
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def _status_writer(enabled):
    from accel_selfcal.demo_status import StatusWriter
    return StatusWriter(sys.stderr, enabled=enabled)
