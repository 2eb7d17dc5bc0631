"""Bench the fleet: how many sensors one process holds at 20 Hz and at 100 Hz, nothing lost.

Three processes per trial: the fleet under test (``accel_selfcal.ros.fleet.Fleet`` from a
generated fleet file: N calibrators, one namespace each, one context, one EventsExecutor),
the load generator (N publishers of ``<ns>/accel/raw`` at the rate, absolute deadlines,
and N subscribers of ``<ns>/accel/calibrated``, in a process of its own) and this one,
which reads the fleet's CPU time from /proc. A trial holds when, over its duration, every
sample sent (a 1 s warm-up included) came back calibrated (``lost`` = sent - calibrated
received, after a drain) and the generator kept its pace (a sample more than a period late
is skipped, as the driver skips a late poll; at most 5 % may be). The search per rate
is bounded: double N from a start while trials hold (up to a cap), then bisect between
the last that held and the first that did not.

The single-node figure is measured in the same run: today's ``calibrator`` executable
(``calibrator_node.main``: one CalibratorNode, its own process) fed one stream at the
aggregate rate of the reference fleet (50 sensors x 20 Hz = 1 kHz), against that fleet,
like with like: the same messages per second into the process measured (the
generator's CPU is in neither; its single stream may fall as far behind as the fleet's
streams, a 20 Hz period, before it skips a sample, so both processes get the same
samples), the same serialized Imu input, and the same
detector window in samples (:data:`COMPARE_WINDOW`; by default a window is 2 s, 2000
samples at 1 kHz against 40 at 20 Hz, which would give each fleet message 50 times the
window-closing work of a single-node message). The pair runs :data:`COMPARE_PAIRS`
times, single and fleet alternating, so both sides see the shared machine's load alike;
``cpu_per_msg_ratio_vs_single`` is the median over the pairs of fleet CPU per message /
single-node CPU per message, whole processes. What still differs is per sensor rather
than per message: each calibrator's 1 Hz diagnostics (50 sets of statuses a second in
the fleet, one for the single node). The fleet measures that CPU itself
(``Fleet.diagnostics_cpu_s``); ``cpu_per_msg_ratio_excl_diagnostics`` takes it out of
the fleet, and one node's share out of the single node.

Latency: raw stamp (set right before publishing) to the calibrated message's arrival in
the generator (two hops and both executors), p99 over the trials that held at the
targets (50 at 20 Hz, 10 at 100 Hz).

The machine is shared: the load average is recorded before every trial.

Run (60 s trials, some 25 minutes; ``--duration 5`` for development; ``--compare-only``
runs the single-node comparison alone, into docs/results/bench_fleet_compare.*)::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=13 nice .venv/bin/python \\
        bench/bench_fleet.py
"""
import argparse
import json
import os
import pathlib
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'bench'))
from _proc import loadavg as _loadavg, log as _log  # noqa: E402

CLK_TCK = os.sysconf('SC_CLK_TCK')
#: (rate Hz, target sensors, start of the doubling, cap)
RATES = ((20.0, 50, 50, 400), (100.0, 10, 10, 80))
#: A trial offers at least 95 % of N x rate: the generator may skip 5 % of its samples for
#: being late (the machine is shared; each trial records its skip fraction and load).
MAX_SKIPPED = 0.05
#: accel/raw queue of each fleet calibrator (``input_qos_depth``; the single node keeps its
#: default, 200 samples: 0.2 s at 1 kHz against 2.5 s for a fleet calibrator at 20 Hz).
FLEET_QUEUE_DEPTH = 50
#: Detector window (samples) of both sides of the CPU-per-message comparison: the default
#: 2 s at 20 Hz. Left to window_seconds, the node at 1 kHz would close a window every 2000
#: samples and each fleet calibrator every 40: 50 times the window-closing work per
#: message in the fleet, which is the configuration's, not the executor model's.
COMPARE_WINDOW = 40
#: Alternating single/fleet pairs of the CPU-per-message comparison (the median is quoted).
COMPARE_PAIRS = 3
_STAMP = struct.Struct('<iI')


def _namespaces(n):
    return [f'/fleet_bench/s{k:03d}' for k in range(n)]


# -- child: the fleet under test --------------------------------------------------------
def serve_fleet(n, rate_hz, workdir, window=0):
    """Run N calibrators in this process (the fleet) until 'quit' on stdin.

    ``stats`` on stdin prints the calibrators' summed counters and the CPU seconds the
    fleet's diagnostics timer used so far (``diagnostics_cpu_s``).
    """
    import rclpy
    from accel_selfcal.ros.calibrator_node import make_executor, spin
    from accel_selfcal.ros.fleet import Fleet, load_fleet

    path = pathlib.Path(workdir) / f'fleet_{n}.yaml'
    lines = ['fleet:', f'  state_dir: {workdir}/state_{n}', '  calibrator:',
             '    parameters:', f'      expected_rate_hz: {float(rate_hz)}',
             '      save_period_s: 0.0', f'      input_qos_depth: {FLEET_QUEUE_DEPTH}',
             f'      window_size: {int(window)}', 'sensors:']
    lines += [f'  - namespace: {ns}' for ns in _namespaces(n)]
    path.write_text('\n'.join(lines) + '\n')
    rclpy.init(args=['--ros-args', '--log-level', 'error'])
    _, sensors = load_fleet(path)
    fleet = Fleet(sensors, skip_bad=False)
    executor = make_executor()
    fleet.add_to(executor)
    stop = threading.Event()

    def commands():
        for line in sys.stdin:
            if line.strip() == 'stats':
                totals = {}
                for node in fleet.calibrators.values():
                    for key, value in node.counters().items():
                        totals[key] = totals.get(key, 0) + value
                totals['diagnostics_cpu_s'] = fleet.diagnostics_cpu_s
                totals['diagnostics_calls'] = fleet.diagnostics_calls
                print(json.dumps(totals), flush=True)
            elif line.strip() == 'quit':
                break
        stop.set()

    threading.Thread(target=commands, daemon=True).start()
    print('ready', flush=True)
    spin(executor, stop=stop, period_s=0.1)
    executor.shutdown()
    fleet.destroy()
    rclpy.try_shutdown()


# -- child: the load generator --------------------------------------------------------------
def generate(namespaces, rate_hz, seconds, late_s=0.0):
    """Publish accel/raw into each namespace at rate_hz; collect accel/calibrated.

    A sample more than ``late_s`` late (0: one period) is skipped.
    """
    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu

    from accel_selfcal.ros.calibrator_node import make_executor
    from accel_selfcal.ros.conversions import calibrated_qos, make_imu, RAW_QOS

    rclpy.init()
    node = rclpy.create_node('fleet_bench_generator')
    rng = np.random.default_rng(0)
    pubs, bufs, subs = [], [], []
    received = [0] * len(namespaces)
    latencies = []
    record = [False]

    def on_cal(k):
        def callback(data):
            received[k] += 1
            if record[0]:
                sec, nsec = _STAMP.unpack_from(data, 4)
                latencies.append(time.time_ns() - (sec * 1_000_000_000 + nsec))
        return callback

    for k, ns in enumerate(namespaces):
        pubs.append(node.create_publisher(Imu, f'{ns}/accel/raw', RAW_QOS))
        xyz = np.clip(np.round(128 + rng.normal(0, 4, 3) + [0, 0, 23]), 0, 255)
        bufs.append(bytearray(serialize_message(make_imu(1, 'accel_link', xyz))))
        subs.append(node.create_subscription(Imu, f'{ns}/accel/calibrated', on_cal(k),
                                             calibrated_qos(), raw=True))
    executor = make_executor()
    executor.add_node(node)
    deadline = time.monotonic() + 60.0
    while not all(p.get_subscription_count() > 0 for p in pubs) or \
            not all(s.get_publisher_count() > 0 for s in subs):
        if time.monotonic() > deadline:
            print(json.dumps({'error': 'discovery timed out'}), flush=True)
            return
        executor.spin_once(timeout_sec=0.05)
    print('ready', flush=True)
    if sys.stdin.readline().strip() != 'go':  # the bench is gone
        return

    def spin_until(t):
        while True:
            left = t - time.perf_counter()
            if left <= 0:
                return
            executor.spin_once(timeout_sec=left)

    period = 1.0 / rate_hz
    late_limit = late_s or period
    # Sensors are not in phase: sensor k publishes k/N of a period after sensor 0. A
    # sample more than a period late is skipped, as the driver skips a late poll (a
    # sensor cannot catch up on time gone by): counted, not sent.
    offsets = [k * period / len(pubs) for k in range(len(pubs))]

    warm = int(rate_hz)  # 1 s of warm-up: sent and counted, not in the latency figures
    ticks = warm + int(round(seconds * rate_hz))
    sent = skipped = 0
    behind = []
    t0 = time.perf_counter()
    for tick in range(ticks):
        if tick == warm:
            record[0] = True
        for pub, buf, offset in zip(pubs, bufs, offsets):
            due = t0 + tick * period + offset
            spin_until(due)
            late = time.perf_counter() - due
            if tick >= warm:
                behind.append(late)
            if late > late_limit:
                skipped += 1
                continue
            sec, nsec = divmod(time.time_ns(), 1_000_000_000)
            _STAMP.pack_into(buf, 4, sec, nsec)
            pub.publish(bytes(buf))
            sent += 1
    wall = time.perf_counter() - t0
    spin_until(time.perf_counter() + 1.5)  # drain
    record[0] = False
    got = sum(received)
    behind = np.asarray(behind) * 1e3
    lat = np.asarray(latencies, dtype=float) / 1e6
    print(json.dumps({
        'sent': sent, 'received': int(got), 'skipped': skipped,
        'latency_p50_ms': float(np.percentile(lat, 50)) if lat.size else None,
        'latency_p99_ms': float(np.percentile(lat, 99)) if lat.size else None,
        'latency_max_ms': float(lat.max()) if lat.size else None,
        'latency_n': int(lat.size),
        'behind_p99_ms': float(np.percentile(behind, 99)),
        'behind_max_ms': float(behind.max()), 'wall_s': wall}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


# -- the parent ---------------------------------------------------------------------------
def _cpu_s(pid):
    with open(f'/proc/{pid}/stat') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _spawn(args, stdin=True):
    return subprocess.Popen([sys.executable, __file__] + args, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, start_new_session=True)


def _expect_ready(proc, what, timeout=120.0):
    result = {}

    def read():
        result['line'] = proc.stdout.readline()
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout)
    if result.get('line', '').strip() != 'ready':
        raise RuntimeError(f'{what} did not start: {result.get("line")!r}')


def _stop(proc):
    if proc.poll() is None:
        try:
            proc.stdin.write('quit\n')
            proc.stdin.flush()
            proc.wait(timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def _stats(server):
    server.stdin.write('stats\n')
    server.stdin.flush()
    return json.loads(server.stdout.readline())


def trial(kind, n, rate_hz, seconds, workdir, window=0, late_s=0.0, barrier=None):
    """Run one trial; return its figures (``held``: nothing lost, the pace kept).

    ``window``: the calibrators' ``window_size`` (0: from window_seconds, the default);
    ``late_s``: the generator skips a sample more than this late (0: one period);
    ``barrier``: a threading.Barrier the trial waits at before it starts sending (so two
    trials run at the same time measure the same seconds).
    """
    load = _loadavg()
    if kind == 'fleet':
        server = _spawn(['--serve-fleet', str(n), '--rate', str(rate_hz),
                         '--workdir', workdir, '--window', str(int(window))])
        namespaces = _namespaces(n)
    else:  # today's calibrator executable, one node in its own process
        server = subprocess.Popen(
            [sys.executable, '-m', 'accel_selfcal.ros.calibrator_node', '--ros-args',
             '-r', '__ns:=/fleet_bench/single', '-p', f'expected_rate_hz:={float(rate_hz)}',
             '-p', f'state_file:={workdir}/single_state.json', '-p', 'save_period_s:=0.0',
             '-p', f'window_size:={int(window)}',
             '--log-level', 'error'],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
            start_new_session=True)
        namespaces = ['/fleet_bench/single']
    gen = None
    try:
        if kind == 'fleet':
            _expect_ready(server, f'fleet of {n}')
        gen = _spawn(['--generate', ','.join(namespaces), '--rate', str(rate_hz),
                      '--seconds', str(seconds), '--late', str(late_s)])
        _expect_ready(gen, 'generator')
        stats0 = _stats(server) if kind == 'fleet' else None
        if barrier is not None:
            barrier.wait(timeout=300)
        c0, w0 = _cpu_s(server.pid), time.monotonic()
        g0 = _cpu_s(gen.pid)
        gen.stdin.write('go\n')
        gen.stdin.flush()
        line = gen.stdout.readline()
        c1, w1 = _cpu_s(server.pid), time.monotonic()
        g1 = _cpu_s(gen.pid)
        res = json.loads(line)
        stats = None
        if kind == 'fleet':
            stats = _stats(server)
            # the diagnostics' CPU during the trial (the last call may be just after it)
            stats['diagnostics_cpu_s'] -= stats0['diagnostics_cpu_s']
            stats['diagnostics_calls'] -= stats0['diagnostics_calls']
        gen.wait(timeout=30)
    finally:
        if gen is not None and gen.poll() is None:
            os.killpg(gen.pid, signal.SIGKILL)
            gen.wait()
        if kind == 'fleet':
            _stop(server)
        else:
            server.send_signal(signal.SIGINT)
            try:
                server.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(server.pid, signal.SIGKILL)
                server.wait()
    lost = res['sent'] - res['received']
    kept_pace = res['skipped'] <= MAX_SKIPPED * (res['sent'] + res['skipped'])
    out = dict(res, kind=kind, sensors=n, rate_hz=rate_hz, msgs_per_s=n * rate_hz,
               lost=lost, kept_pace=kept_pace, held=lost == 0 and kept_pace,
               server_cpu_s=c1 - c0, server_cpu_fraction=(c1 - c0) / (w1 - w0),
               generator_cpu_fraction=(g1 - g0) / (w1 - w0),
               cpu_us_per_msg=1e6 * (c1 - c0) / max(res['received'], 1),
               window_size=window,
               loadavg_before=load, fleet_counters=stats)
    if stats is not None:
        _log(f'  {res["sent"]} sent, fleet received {stats["received"]}, '
             f'published {stats["published"]}, {res["received"]} came back; '
             + ', '.join(f'{k} {v}' for k, v in stats.items()
                         if v and k not in ('received', 'published', 'diagnostics_cpu_s',
                                            'diagnostics_calls'))
             + f'; diagnostics {stats["diagnostics_cpu_s"]:.3f} s CPU in '
               f'{stats["diagnostics_calls"]} periods')
    _log(f'{kind:6s} {n:4d} x {rate_hz:5.0f} Hz: lost {lost} of {res["sent"]} '
         f'({res["skipped"]} skipped late), generator late p99 {res["behind_p99_ms"]:.1f} '
         f'ms, {out["cpu_us_per_msg"]:.0f} us CPU/msg '
         f'({100 * out["server_cpu_fraction"]:.0f}% of a core; generator '
         f'{100 * out["generator_cpu_fraction"]:.0f}%), latency p99 '
         f'{res["latency_p99_ms"] or float("nan"):.2f} ms, load {load[0]:.2f} -> '
         f'{"held" if out["held"] else "NOT held"}')
    return out


def search(rate_hz, start, cap, seconds, workdir, trials):
    """Return the most sensors held at ``rate_hz``: doubling, then bisection (bounded)."""
    best, worst = 0, None
    n = start
    while n <= cap:
        res = trial('fleet', n, rate_hz, seconds, workdir)
        trials.append(res)
        if not res['held']:
            worst = n
            break
        best = n
        n *= 2
    if worst is None:
        return best, True  # held up to the cap
    lo, hi = best, worst
    while hi - lo > max(1, lo // 8):  # within about 12 %
        mid = (lo + hi) // 2
        res = trial('fleet', mid, rate_hz, seconds, workdir)
        trials.append(res)
        if res['held']:
            lo = mid
        else:
            hi = mid
    return lo, False


def _trial_rows(trials):
    keys = ('kind', 'sensors', 'rate_hz', 'window_size', 'sent', 'lost', 'held',
            'cpu_us_per_msg', 'server_cpu_fraction', 'latency_p99_ms', 'behind_p99_ms',
            'skipped')
    return [{k: t[k] for k in keys} | {'load': t['loadavg_before'][0]} for t in trials]


def compare_single(seconds, workdir, trials, pairs, together=True):
    """Return the CPU-per-message figures: one calibrator at 1 kHz vs 50 x 20 Hz, paired.

    ``together``: each pair's two trials run at the same time (each with its own
    generator, the same seconds measured), so both see the same load of the shared
    machine; else one after the other.
    """
    ratios, ratios_excl, rows = [], [], []
    for k in range(pairs):
        # late as the fleet's generator may be (a 20 Hz period), so both get every sample
        args = dict(window=COMPARE_WINDOW, late_s=1.0 / 20.0)
        if together:
            box, barrier = {}, threading.Barrier(2)
            other = threading.Thread(target=lambda: box.update(single=trial(
                'single', 1, 1000.0, seconds, workdir, barrier=barrier, **args)))
            other.start()
            ref = trial('fleet', 50, 20.0, seconds, workdir, window=COMPARE_WINDOW,
                        barrier=barrier)
            other.join()
            single = box['single']
        else:
            single = trial('single', 1, 1000.0, seconds, workdir, **args)
            ref = trial('fleet', 50, 20.0, seconds, workdir, window=COMPARE_WINDOW)
        trials += [single, ref]
        counters = ref['fleet_counters']
        diag_s = counters['diagnostics_cpu_s']
        # one calibrator's diagnostics for one period, as the fleet measured them
        per_node_period = diag_s / max(counters['diagnostics_calls'], 1) / ref['sensors']
        fleet_excl = ref['cpu_us_per_msg'] - 1e6 * diag_s / max(ref['received'], 1)
        single_diag_us = 1e6 * per_node_period * (seconds + 1.0) / max(single['received'], 1)
        single_excl = single['cpu_us_per_msg'] - single_diag_us
        ratio = ref['cpu_us_per_msg'] / single['cpu_us_per_msg']
        ratios.append(ratio)
        ratios_excl.append(fleet_excl / single_excl)
        rows.append({'single_cpu_us_per_msg': round(single['cpu_us_per_msg'], 1),
                     'fleet_cpu_us_per_msg': round(ref['cpu_us_per_msg'], 1),
                     'fleet_diagnostics_us_per_msg': round(
                         ref['cpu_us_per_msg'] - fleet_excl, 1),
                     'single_diagnostics_us_per_msg_est': round(single_diag_us, 2),
                     'ratio': round(ratio, 3), 'ratio_excl_diagnostics':
                     round(fleet_excl / single_excl, 3),
                     'load': [single['loadavg_before'][0], ref['loadavg_before'][0]]})
        when = ' (at the same time)' if together else ''
        _log(f'pair {k + 1}/{pairs}{when}: CPU per message fleet of 50 x 20 Hz '
             f'{ref["cpu_us_per_msg"]:.0f} us (diagnostics '
             f'{rows[-1]["fleet_diagnostics_us_per_msg"]:.1f}), '
             f'one calibrator at 1 kHz {single["cpu_us_per_msg"]:.0f} us: ratio {ratio:.2f} '
             f'({ratios_excl[-1]:.2f} without the per-sensor diagnostics)')
    mid = int(np.argsort(ratios)[len(ratios) // 2])  # the median pair (odd count)
    _log(f'CPU per message, median of {pairs} pairs: ratio {float(np.median(ratios)):.2f}, '
         f'{float(np.median(ratios_excl)):.2f} without the per-sensor diagnostics')
    return {'cpu_per_msg_ratio_vs_single': round(float(np.median(ratios)), 3),
            'cpu_per_msg_ratio_excl_diagnostics': round(float(np.median(ratios_excl)), 3),
            'fleet_cpu_us_per_msg': rows[mid]['fleet_cpu_us_per_msg'],
            'single_cpu_us_per_msg': rows[mid]['single_cpu_us_per_msg'],
            'fleet_diagnostics_us_per_msg': rows[mid]['fleet_diagnostics_us_per_msg'],
            'compare_window_samples': COMPARE_WINDOW, 'compare_pairs': rows,
            'compare_together': together}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--serve-fleet', type=int)
    parser.add_argument('--generate')
    parser.add_argument('--rate', type=float, default=20.0)
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--workdir')
    parser.add_argument('--window', type=int, default=0)
    parser.add_argument('--late', type=float, default=0.0)
    parser.add_argument('--duration', type=float, default=60.0,
                        help='seconds per trial (default 60; e.g. 5 for development)')
    parser.add_argument('--no-results', action='store_true')
    parser.add_argument('--pairs', type=int, default=COMPARE_PAIRS,
                        help='single/fleet pairs of the CPU comparison (odd; default 3)')
    parser.add_argument('--one-after-the-other', action='store_true',
                        help='run each comparison pair one trial after the other (default: '
                        'both at the same time)')
    parser.add_argument('--compare-only', action='store_true',
                        help='run the CPU-per-message comparison alone '
                        '(docs/results/bench_fleet_compare.*)')
    args = parser.parse_args()
    if args.serve_fleet:
        return serve_fleet(args.serve_fleet, args.rate, args.workdir, args.window)
    if args.generate:
        return generate(args.generate.split(','), args.rate, args.seconds, args.late)
    if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') != 'LOCALHOST' or \
            'ROS_DOMAIN_ID' not in os.environ:
        sys.exit('set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID')
    from _results import Results

    workdir = tempfile.mkdtemp(prefix='bench_fleet_')
    trials = []
    name = 'bench_fleet_compare' if args.compare_only else 'bench_fleet'
    with Results(name, enabled=not args.no_results) as res:
        _log(f'{args.duration:g} s per trial; load average {_loadavg()}')
        # Single node vs the reference fleet at the same aggregate rate, side by side.
        compare = compare_single(args.duration, workdir, trials, args.pairs,
                                 together=not args.one_after_the_other)
        res.figures.update(compare)
        if args.compare_only:
            res.figures['loadavg_per_trial'] = [t['loadavg_before'][0] for t in trials]
            res.figures['trials'] = _trial_rows(trials)
            return
        found = {}
        for rate, target, start, cap in RATES:
            best, capped = search(rate, start, cap, args.duration, workdir, trials)
            found[rate] = best
            _log(f'{rate:g} Hz: {best} sensors held{" (the cap)" if capped else ""} '
                 f'(target {target})')
        at_target = [t for t in trials if t['kind'] == 'fleet' and
                     (t['rate_hz'], t['sensors']) in ((20.0, 50), (100.0, 10))]
        lat = [t['latency_p99_ms'] for t in at_target if t['latency_p99_ms'] is not None]
        best_trials = [t for t in trials if t['kind'] == 'fleet' and t['held'] and
                       t['sensors'] == found.get(t['rate_hz'])]
        res.figures.update({
            'sensors_20hz': found[20.0], 'sensors_100hz': found[100.0],
            'target_20hz': 50, 'target_100hz': 10,
            'latency_p99_ms': round(max(lat), 3) if lat else None,
            'latency_p99_ms_at_max': {str(t['rate_hz']): round(t['latency_p99_ms'], 3)
                                      for t in best_trials if t['latency_p99_ms']},
            # every trial at a target count, held or not
            'lost': int(sum(t['lost'] for t in at_target)) if at_target else None,
            'lost_at_max': {str(t['rate_hz']): t['lost'] for t in best_trials},
            'trial_seconds': args.duration, 'max_skipped_fraction': MAX_SKIPPED,
            'fleet_input_queue_depth': FLEET_QUEUE_DEPTH,
            'loadavg_per_trial': [t['loadavg_before'][0] for t in trials],
            'trials': _trial_rows(trials),
        })
        if not at_target:
            res.skip('latency_p99_ms and lost at the targets',
                     'no trial ran at 50 x 20 Hz or 10 x 100 Hz')


if __name__ == '__main__':
    main()
