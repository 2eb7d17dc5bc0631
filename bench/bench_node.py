"""Bench the calibrator node against a bare relay, side by side in one run.

Each node under test runs in a child process of its own on the EventsExecutor, with the
QoS and message type of the real topics; this process drives it (publishes accel/raw,
subscribes to what comes back) and reads the child's CPU time and resident memory from
/proc. Figures:

- CPU per message at 1 kHz input, the calibrator (8-bit counts, and an SI input in m/s^2
  with the generic_mems profile) vs the relays (all kinds in turn, seven rounds, every
  other round in reverse order, so load from elsewhere hits all alike), per message that
  came back on accel/calibrated (the best-effort input may lose some); the ratios are the
  median over the rounds of each round's ratio (a calibrator and its relay minutes apart
  at most), the per-round ratios printed beside it. The driver and the node under test
  run pinned to a core each (the same two for every kind; ``--no-pin`` leaves them to the
  scheduler). The fair baselines: the bytes relay (subscribes the serialized bytes and
  republishes them, as the calibrator reads them) and the bytes relay that also publishes
  the Bool flag (the per-sample calibrator's floor: the same two publishes; every relay
  subscribes with the calibrator's input QoS, sensor data, input_qos_depth deep); the message relay
  (deserialises and re-serialises in Python) is kept for comparison;
- the calibrator as it is by default (accel/active on change, accel/activity_window per
  window: the same publishes as the bytes relay but one per window) and with
  ``active_per_sample`` (the old Bool per sample: the same publishes as the bytes relay
  with the flag), each against the bytes relay;
- raw -> calibrated latency p50 / p99 at 100 Hz and 1 kHz (stamp set right before publishing,
  read in the subscriber callback of this process: two hops and both executors), for the
  calibrator and the relays in the same run, and as a ratio to the bytes relay;
- resident memory growth of the calibrator over 200 k messages (flow-controlled, as
  fast as it goes), with the growth per message;
- the pipeline's per-sample cost and the node's per-message callback cost in-process.

Run (about 12 minutes)::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=25 .venv/bin/python bench/bench_node.py

Writes docs/results/bench_node.txt and .json (bench/_results.py); the last line of the
output is one JSON object with the figures.
"""
import argparse
import faulthandler
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'bench'))
from _proc import log as _log  # noqa: E402

CLK_TCK = os.sysconf('SC_CLK_TCK')
#: The nodes benched: the bare relay (the yardstick), the relay that also publishes a
#: Bool per message (the cost of the second topic), a relay of serialized bytes (the
#: floor of the calibrator's bytes path) and the calibrator.
KINDS = ('relay', 'raw_relay', 'raw_flag_relay', 'calibrator', 'calibrator_per_sample',
         'calibrator_si')
#: Kinds whose latency is measured, and the yardstick of the ratios.
LATENCY_KINDS = ('raw_relay', 'raw_flag_relay', 'calibrator', 'calibrator_per_sample',
                 'calibrator_si')
#: The rates latency is measured at (the 1 kHz one is the target's).
LATENCY_RATES = (100.0, 1000.0)
BASELINE = 'raw_relay'
PAGE = os.sysconf('SC_PAGE_SIZE')


# -- the child: one node under test ----------------------------------------------------------
def serve(kind, namespace, state_dir):
    """Run the relay or the calibrator node in this process until killed."""
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu

    from accel_selfcal.ros.calibrator_node import CalibratorNode, make_executor, spin
    from accel_selfcal.ros.calibrator_node import parameter_specs
    from accel_selfcal.ros.conversions import calibrated_qos, sensor_sub_qos

    # the relays subscribe as the calibrator does (sensor data, its input_qos_depth), so
    # a loaded machine drops no more of their input than of the calibrator's
    depth = next(p.default for p in parameter_specs() if p.name == 'input_qos_depth')
    SENSOR_SUB_QOS = sensor_sub_qos(depth)

    from std_msgs.msg import Bool

    class RelayNode(Node):
        """A bare relay: accel/raw -> accel/calibrated (and, with_flag, accel/active)."""

        def __init__(self, with_flag=False, raw=False, **kwargs):
            super().__init__('relay', **kwargs)
            self._pub = self.create_publisher(Imu, 'accel/calibrated', calibrated_qos())
            if raw and with_flag:  # bytes through, and the flag as bytes: the true floor
                from rclpy.serialization import serialize_message
                self._flag_pub = self.create_publisher(Bool, 'accel/active', calibrated_qos())
                self._flag_cdr = serialize_message(Bool(data=False))
                self.create_subscription(Imu, 'accel/raw', self._relay_bytes, SENSOR_SUB_QOS,
                                         raw=True)
            elif raw:  # serialized bytes straight through, as the calibrator reads them
                self.create_subscription(Imu, 'accel/raw', self._pub.publish, SENSOR_SUB_QOS,
                                         raw=True)
            elif with_flag:
                self._flag_pub = self.create_publisher(Bool, 'accel/active', calibrated_qos())
                self._flag = Bool()
                self.create_subscription(Imu, 'accel/raw', self._relay, SENSOR_SUB_QOS)
            else:
                self.create_subscription(Imu, 'accel/raw', self._pub.publish, SENSOR_SUB_QOS)

        def _relay(self, msg):
            self._pub.publish(msg)
            self._flag_pub.publish(self._flag)

        def _relay_bytes(self, data):
            self._pub.publish(data)
            self._flag_pub.publish(self._flag_cdr)

    rclpy.init()
    if kind == 'relay':
        node = RelayNode(namespace=namespace)
    elif kind == 'flag_relay':
        node = RelayNode(with_flag=True, namespace=namespace)
    elif kind == 'raw_relay':
        node = RelayNode(raw=True, namespace=namespace)
    elif kind == 'raw_flag_relay':
        node = RelayNode(raw=True, with_flag=True, namespace=namespace)
    else:
        extra = [Parameter('input_units', value='m/s^2')] if kind == 'calibrator_si' else []
        if kind == 'calibrator_per_sample':   # the old accel/active: a Bool per sample
            extra = [Parameter('active_per_sample', value=True)]
        node = CalibratorNode(namespace=namespace, parameter_overrides=[
            Parameter('expected_rate_hz', value=1000.0),
            Parameter('state_file', value=os.path.join(state_dir, f'{kind}_state.json'))]
            + extra)
    executor = make_executor()
    executor.add_node(node)

    print('ready', flush=True)
    spin(executor)  # until the bench kills us


# -- the driver ---------------------------------------------------------------------------
def pinning():
    """Return (driver CPUs, child CPUs): two cores apart, or None where that is not possible.

    The driver (this process) and the node under test each get a core of their own, the
    same for every kind, so that the scheduler's placement of the two busy processes
    (and their DDS threads) is not part of what is compared.
    """
    if not hasattr(os, 'sched_setaffinity'):
        return None
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None
    return {cpus[-2]}, {cpus[-1]}


class Child:
    """A node under test in its own process."""

    def __init__(self, kind, namespace, state_dir, cpus=None):
        self.proc = subprocess.Popen(
            [sys.executable, __file__, '--serve', kind, '--ns', namespace,
             '--state-dir', state_dir],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True)
        if cpus is not None:
            os.sched_setaffinity(self.proc.pid, cpus)   # its threads start after this
        line = self.proc.stdout.readline()
        if line.strip() != 'ready':
            raise RuntimeError(f'{kind} child did not start: {line!r}')

    def cpu_s(self):
        with open(f'/proc/{self.proc.pid}/stat') as handle:
            fields = handle.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK

    def rss_bytes(self):
        with open(f'/proc/{self.proc.pid}/statm') as handle:
            return int(handle.read().split()[1]) * PAGE

    def stop(self):
        self.proc.kill()  # a bench child: no state worth a clean shutdown
        self.proc.wait()


class Driver:
    """Publishes accel/raw into a namespace and collects what comes back."""

    def __init__(self, node, namespace, executor, si=False):
        from sensor_msgs.msg import Imu
        from std_msgs.msg import Bool

        from geometry_msgs.msg import Vector3Stamped

        from accel_selfcal.ros.conversions import calibrated_qos, make_imu, RAW_QOS, WINDOW_QOS
        self.node = node
        self.make_imu = make_imu
        self.pub = node.create_publisher(Imu, f'{namespace}/accel/raw', RAW_QOS)
        self.received = 0
        self.latencies = None
        self.subs = [
            node.create_subscription(Imu, f'{namespace}/accel/calibrated', self._on_cal,
                                     calibrated_qos()),
            node.create_subscription(Bool, f'{namespace}/accel/active', lambda m: None,
                                     calibrated_qos()),
            node.create_subscription(Vector3Stamped, f'{namespace}/accel/activity_window',
                                     lambda m: None, WINDOW_QOS)]
        rng = np.random.default_rng(0)
        self.samples = np.clip(np.round(128 + rng.normal(0, 6, (4096, 3))), 0, 255)
        if si:  # an IMU driver's m/s^2: gravity on z, noise and motion
            self.samples = rng.normal(0, 1.5, (4096, 3)) + [0.0, 0.0, 9.80665]
        self.msgs = [make_imu(0, 'accel_link', s) for s in self.samples]
        self.executor = executor

    def _on_cal(self, msg):
        if self.latencies is not None:
            stamp = msg.header.stamp
            self.latencies.append(time.time_ns() - (stamp.sec * 1_000_000_000
                                                    + stamp.nanosec))
        self.received += 1

    def wait_connected(self, timeout=10.0):
        deadline = time.monotonic() + timeout
        while self.pub.get_subscription_count() == 0 or \
                self.subs[0].get_publisher_count() == 0:
            if time.monotonic() > deadline:
                raise RuntimeError('the node under test did not connect')
            self.executor.spin_once(timeout_sec=0.05)
        self.spin_until(time.perf_counter() + 0.5)  # let the reliable handshake settle

    def _send(self, i):
        msg = self.msgs[i % len(self.msgs)]
        t = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
        self.pub.publish(msg)

    def spin_until(self, deadline):
        """Dispatch callbacks until ``deadline`` (perf_counter seconds)."""
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=left)

    def paced(self, rate_hz, n, start_index=0):
        """Publish ``n`` messages at ``rate_hz`` (absolute deadlines), serving callbacks."""
        period = 1.0 / rate_hz
        t0 = time.perf_counter()
        for k in range(n):
            self.spin_until(t0 + k * period)
            self._send(start_index + k)
        return start_index + n

    def lockstep(self, n, window=4, start_index=0):
        """Publish ``n`` messages with at most ``window`` in flight; return losses."""
        lost = 0
        base = self.received
        for k in range(n):
            waited = time.perf_counter()
            while k - (self.received - base) - lost >= window:
                self.executor.spin_once(timeout_sec=0.01)
                if time.perf_counter() - waited > 0.05:  # best effort: call it lost
                    lost = k - (self.received - base)
            self._send(start_index + k)
        self.spin_until(time.perf_counter() + 0.2)
        return lost


def cpu_phase(driver, child, rate_hz, seconds):
    n = int(rate_hz * seconds)
    driver.paced(rate_hz, int(rate_hz))  # 1 s of warm-up
    before_rx = driver.received
    c0, w0 = child.cpu_s(), time.monotonic()
    driver.paced(rate_hz, n)
    driver.spin_until(time.perf_counter() + 0.2)
    c1, w1 = child.cpu_s(), time.monotonic()
    got = driver.received - before_rx
    # Per message that went through (a best-effort input may lose some under load).
    return {'sent': n, 'received': got, 'cpu_s': c1 - c0, 'wall_s': w1 - w0,
            'cpu_us_per_msg': 1e6 * (c1 - c0) / max(got, 1)}


def in_process_costs():
    """Return the pipeline's per-sample cost and the node callback's, in microseconds."""
    from accel_selfcal.core.calibration import CalibrationMap
    from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
    rng = np.random.default_rng(1)
    data = np.clip(np.round(128 + rng.normal(0, 6, (20000, 3))), 0, 255)
    pipe = StreamingPipeline(PipelineConfig(), CalibrationMap.nominal(4.0))
    block = np.zeros((1, 3))
    t0 = time.perf_counter()
    for row in data:
        block[0] = row
        pipe.process(block)
    per_sample = 1e6 * (time.perf_counter() - t0) / len(data)
    pipe = StreamingPipeline(PipelineConfig(), CalibrationMap.nominal(4.0))
    rows = data.tolist()
    t0 = time.perf_counter()
    for x, y, z in rows:
        pipe.process_xyz(x, y, z)
    per_sample_xyz = 1e6 * (time.perf_counter() - t0) / len(data)
    return per_sample, per_sample_xyz


def callback_cost(state_dir):
    """Return the CalibratorNode callback cost in us per serialized message (no peers)."""
    import rclpy
    from rclpy.parameter import Parameter

    from rclpy.serialization import serialize_message

    from accel_selfcal.ros.calibrator_node import CalibratorNode
    from accel_selfcal.ros.conversions import make_imu
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = CalibratorNode(context=ctx, namespace='/cb_cost', parameter_overrides=[
            Parameter('expected_rate_hz', value=1000.0),
            Parameter('state_file', value=os.path.join(state_dir, 'cb_state.json'))])
        rng = np.random.default_rng(2)
        msgs = [serialize_message(make_imu(1_000_000 * (i + 1), 'accel_link',
                                           np.clip(np.round(128 + rng.normal(0, 6, 3)), 0,
                                                   255)))
                for i in range(20000)]
        t0 = time.perf_counter()
        for msg in msgs:
            node._on_raw(msg)
        cost = 1e6 * (time.perf_counter() - t0) / len(msgs)
        node.destroy_node()
    finally:
        ctx.try_shutdown()
    return cost


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--serve', choices=KINDS)
    parser.add_argument('--ns', default='/bench')
    parser.add_argument('--state-dir', default=None)
    parser.add_argument('--cpu-seconds', type=float, default=10.0)
    parser.add_argument('--rounds', type=int, default=7,
                        help='CPU rounds over every kind (median; at least 2)')
    parser.add_argument('--latency-seconds', type=float, default=20.0)
    parser.add_argument('--rss-messages', type=int, default=200_000)
    parser.add_argument('--no-results', action='store_true',
                        help='write no docs/results files')
    parser.add_argument('--no-pin', action='store_true',
                        help='leave the driver and the node under test to the scheduler')
    args = parser.parse_args()
    if os.environ.get('BENCH_DEBUG'):
        faulthandler.dump_traceback_later(float(os.environ['BENCH_DEBUG']), exit=True)
    if args.serve:
        return serve(args.serve, args.ns, args.state_dir)
    for var, want in (('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),):
        if os.environ.get(var) != want or 'ROS_DOMAIN_ID' not in os.environ:
            sys.exit('set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID')

    from _results import Results
    with Results('bench_node', enabled='--no-results' not in sys.argv) as res:
        measure(args, res)


def measure(args, res):
    """Run every phase; put the figures in ``res.figures``."""
    import rclpy
    from accel_selfcal.ros.calibrator_node import make_executor

    state_dir = tempfile.mkdtemp(prefix='bench_node_')
    pins = None if args.no_pin else pinning()
    _log('pinning: ' + ('none' if pins is None else
                        f'driver on CPU {sorted(pins[0])}, node under test on CPU '
                        f'{sorted(pins[1])}'))
    per_sample_us, per_xyz_us = in_process_costs()
    callback_us = callback_cost(state_dir)
    _log(f'pipeline.process, one sample (1, 3): {per_sample_us:.1f} us; process_xyz (the '
         f'node\'s path): {per_xyz_us:.1f} us; CalibratorNode callback (checks, process_xyz, '
         f'two publishes): {callback_us:.1f} us')

    if pins is not None:
        os.sched_setaffinity(0, pins[0])
    rclpy.init()
    node = rclpy.create_node('bench_driver')
    executor = make_executor()
    # Entities are made before the node joins the executor: creating them under a
    # spinning EventsExecutor from another thread deadlocks here.
    rounds = max(2, args.rounds)
    drivers = {(rnd, kind): Driver(node, f'/{kind}_{rnd}', executor,
                                   si=kind == 'calibrator_si')
               for rnd in range(rounds) for kind in KINDS}
    executor.add_node(node)

    cpu = {kind: [] for kind in KINDS}
    latency = {}
    lat_rounds = {}   # kind -> [1 kHz figures of each round]
    rss = {}
    for rnd in range(rounds):
        # every other round in the reverse order: a load that rises or falls during a
        # round hits the relays and the calibrators alike
        for kind in (KINDS if rnd % 2 == 0 else KINDS[::-1]):
            ns = f'/{kind}_{rnd}'
            child = Child(kind, ns, state_dir, None if pins is None else pins[1])
            driver = drivers[rnd, kind]
            try:
                driver.wait_connected()
                r = cpu_phase(driver, child, 1000.0, args.cpu_seconds)
                cpu[kind].append(r)
                _log(f'{kind:14s} round {rnd}: {r["cpu_us_per_msg"]:.1f} us CPU/msg at '
                     f'1 kHz ({r["received"]}/{r["sent"]} came back)')
                if kind in LATENCY_KINDS:
                    # 1 kHz in every round (paired ratios, as the CPU), 100 Hz in round 1
                    for rate in LATENCY_RATES if rnd == 1 else LATENCY_RATES[1:]:
                        driver.latencies = []
                        driver.paced(rate, int(rate * args.latency_seconds))
                        driver.spin_until(time.perf_counter() + 0.2)
                        lat = np.array(driver.latencies[int(rate // 2):]) / 1e6
                        driver.latencies = None
                        key = kind if rate == 100.0 else f'{kind}@1k'
                        figs = {'p50_ms': float(np.percentile(lat, 50)),
                                'p99_ms': float(np.percentile(lat, 99)),
                                'max_ms': float(lat.max()), 'n': int(lat.size)}
                        if rate != 100.0:
                            lat_rounds.setdefault(kind, []).append(figs)
                        if rate == 100.0 or rnd == 1:
                            latency[key] = figs
                        _log(f'{kind:14s} latency at {rate:g} Hz: p50 '
                             f'{figs["p50_ms"]:.3f} ms, p99 {figs["p99_ms"]:.3f} ms, max '
                             f'{figs["max_ms"]:.3f} ms (n={lat.size})')
                if rnd == 1 and kind == 'calibrator':
                    warm = 20_000
                    driver.lockstep(warm)
                    r0 = child.rss_bytes()
                    t0 = time.monotonic()
                    lost = driver.lockstep(args.rss_messages - warm, start_index=warm)
                    wall = time.monotonic() - t0
                    r1 = child.rss_bytes()
                    n = args.rss_messages - warm
                    rss = {'rss_start_bytes': r0, 'rss_end_bytes': r1,
                           'rss_growth_bytes': r1 - r0, 'messages': n,
                           'growth_per_msg_bytes': (r1 - r0) / n, 'lost': lost,
                           'msgs_per_s': n / wall}
                    _log(f'calibrator RSS over {n} messages after {warm} of warm-up: '
                         f'{r0 / 1e6:.2f} -> {r1 / 1e6:.2f} MB ({r1 - r0} bytes, '
                         f'{(r1 - r0) / n:.3f} bytes/msg; {n / wall:.0f} msg/s, '
                         f'{lost} lost)')
            finally:
                child.stop()

    # The median over the rounds: a round that another job on the machine hit is outvoted.
    mean = {kind: float(np.median([r['cpu_us_per_msg'] for r in cpu[kind]]))
            for kind in KINDS}
    _log(f'CPU per message at 1 kHz, median of {rounds} rounds: '
         + ', '.join(f'{k} {v:.1f} us' for k, v in mean.items()))
    base, floor = mean[BASELINE], mean['raw_flag_relay']
    figures = res.figures

    def paired(kind, ref):
        """Per-round ratios kind / ref (the two ran minutes apart at most) and their median."""
        per = [a['cpu_us_per_msg'] / b['cpu_us_per_msg'] for a, b in zip(cpu[kind], cpu[ref])]
        return float(np.median(per)), per

    for kind in ('calibrator', 'calibrator_per_sample', 'calibrator_si'):
        tag = {'calibrator': '', 'calibrator_si': '_si'}.get(kind, '_per_sample')
        r_raw, per_raw = paired(kind, BASELINE)
        r_flag, per_flag = paired(kind, 'raw_flag_relay')
        r_msg, _ = paired(kind, 'relay')
        _log(f'{kind}: CPU/msg {mean[kind]:.1f} us; median of the per-round ratios '
             f'{r_raw:.2f}x the bytes relay ({base:.1f} us; target <= 1.3; rounds '
             + ', '.join(f'{v:.2f}' for v in per_raw) + f'), {r_flag:.2f}x the bytes relay '
             f'with the flag ({floor:.1f} us; rounds ' + ', '.join(f'{v:.2f}' for v in per_flag)
             + f'), {r_msg:.2f}x the message relay ({mean["relay"]:.1f} us)')
        figures[f'cpu_ratio{tag}_vs_raw_relay'] = round(r_raw, 3)
        figures[f'cpu_ratio{tag}_vs_raw_relay_per_round'] = [round(v, 3) for v in per_raw]
        figures[f'cpu_ratio{tag}_vs_raw_relay_range'] = [round(min(per_raw), 3),
                                                         round(max(per_raw), 3)]
        figures[f'cpu_ratio{tag}_vs_raw_flag_relay'] = round(r_flag, 3)
        figures[f'cpu_ratio{tag}_vs_raw_flag_relay_per_round'] = [round(v, 3)
                                                                  for v in per_flag]
        figures[f'cpu_ratio{tag}_vs_relay'] = round(r_msg, 3)
        figures[f'calibrator{tag}_cpu_us_per_msg'] = round(mean[kind], 1)
    for kind in ('relay', 'raw_relay', 'raw_flag_relay'):
        figures[f'{kind}_cpu_us_per_msg'] = round(mean[kind], 1)
    for key, lat in latency.items():
        kind, _, at = key.partition('@')
        suffix = '_1khz' if at else ''
        name = {'calibrator': '', 'calibrator_si': 'si_'}.get(kind, kind + '_')
        base_key = BASELINE + ('@1k' if at else '')
        figures[f'{name}latency{suffix}_p50_ms'] = round(lat['p50_ms'], 4)
        figures[f'{name}latency{suffix}_p99_ms'] = round(lat['p99_ms'], 4)
        if kind != BASELINE:
            for q in ('p50', 'p99'):
                figures[f'{name}latency{suffix}_{q}_ratio_vs_raw_relay'] = round(
                    lat[f'{q}_ms'] / latency[base_key][f'{q}_ms'], 3)
    for kind in ('calibrator', 'calibrator_per_sample', 'calibrator_si'):
        for key, target in ((kind, ''), (kind + '@1k', '; target at 1 kHz <= 1.5x')):
            lat, ref = latency[key], latency[BASELINE + key[len(kind):]]
            _log(f'{key} latency p50 {lat["p50_ms"]:.3f} ms '
                 f'({lat["p50_ms"] / ref["p50_ms"]:.2f}x the bytes relay), p99 '
                 f'{lat["p99_ms"]:.3f} ms ({lat["p99_ms"] / ref["p99_ms"]:.2f}x{target})')
    # p99 at 1 kHz against the bytes relay: the median of the per-round ratios
    for kind in LATENCY_KINDS:
        if kind == BASELINE:
            continue
        pairs = zip(lat_rounds[kind], lat_rounds[BASELINE])
        per = [a['p99_ms'] / b['p99_ms'] for a, b in pairs]
        name = {'calibrator': '', 'calibrator_si': 'si_'}.get(kind, kind + '_')
        figures[f'{name}latency_1khz_p99_ratio_median'] = round(float(np.median(per)), 3)
        figures[f'{name}latency_1khz_p99_ratio_per_round'] = [round(v, 3) for v in per]
        figures[f'{name}latency_1khz_p99_ms_median'] = round(float(np.median(
            [r['p99_ms'] for r in lat_rounds[kind]])), 3)
        _log(f'{kind} p99 at 1 kHz, median over {len(per)} rounds of the ratio to the bytes '
             f'relay: {np.median(per):.2f}x (target <= 1.5; rounds '
             + ', '.join(f'{v:.2f}' for v in per) + ')')
    figures['raw_relay_latency_1khz_p99_ms_median'] = round(float(np.median(
        [r['p99_ms'] for r in lat_rounds[BASELINE]])), 3)
    figures.update({
        'pinned': pins is not None,
        'rss_growth_bytes': int(rss['rss_growth_bytes']),
        'rss_growth_per_msg_bytes': round(rss['growth_per_msg_bytes'], 4),
        'pipeline_us_per_sample': round(per_sample_us, 2),
        'pipeline_xyz_us_per_sample': round(per_xyz_us, 2),
        'cpu_rounds': rounds,
        'callback_us_per_msg': round(callback_us, 2),
        'lockstep_msgs_per_s': round(rss['msgs_per_s']),
    })
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
