"""Bench of zstar_driver on the emulator's pty: exact rate, CPU, highest poll rate held.

The driver runs as its own process (``python -m accel_selfcal.ros.driver_node``), so its
CPU time is read from /proc alone; the emulator and a listener run in this process.
Prints figures and ends with one JSON line; both go to docs/results/bench_driver.txt and
.json (``bench/_results.py``; ``--no-results``: none). Run (about 1.5 min):

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=24 \
        .venv/bin/python bench/bench_driver.py [--duration 60]
"""
import argparse
import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import Imu

from accel_selfcal.ros.conversions import SENSOR_SUB_QOS, stamp_to_ns
from accel_selfcal.zstar.emulator import synthetic_recording, ZstarEmulator

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _results import Results  # noqa: E402

TICKS = os.sysconf('SC_CLK_TCK')


def cpu_seconds(pid):
    """Return user + system CPU seconds of a process."""
    with open(f'/proc/{pid}/stat') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


def run(rate_hz, duration, warmup=3.0):
    """Run the driver at ``rate_hz``; return a dict of figures over ``duration`` s."""
    emu = ZstarEmulator(synthetic_recording(n=20000)).start()
    driver = subprocess.Popen(
        [sys.executable, '-m', 'accel_selfcal.ros.driver_node', '--ros-args',
         '-p', f'port:={emu.port_path}', '-p', f'rate_hz:={float(rate_hz)}',
         '--log-level', 'warn'])
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_listener', context=ctx)
    stamps, arrivals = [], []

    def on_raw(msg):
        stamps.append(stamp_to_ns(msg.header.stamp))
        arrivals.append(time.monotonic())

    node.create_subscription(Imu, 'accel/raw', on_raw, SENSOR_SUB_QOS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 20.0
        while not stamps and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        end_warmup = time.monotonic() + warmup
        while time.monotonic() < end_warmup:
            executor.spin_once(timeout_sec=0.05)
        n0, served0 = len(stamps), len(emu.served)
        cpu0, t0 = cpu_seconds(driver.pid), time.monotonic()
        while time.monotonic() - t0 < duration:
            executor.spin_once(timeout_sec=0.05)
        cpu1, t1 = cpu_seconds(driver.pid), time.monotonic()
        n1, served1 = len(stamps), len(emu.served)
    finally:
        driver.terminate()
        driver.wait(timeout=10)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()
        emu.stop()
    window = np.array(stamps[n0:n1], dtype=np.int64)
    if len(window) < 2:
        return {'rate_hz': rate_hz, 'actual_hz': 0.0, 'cpu_percent': 0.0}
    dt_ms = np.diff(window) * 1e-6
    return {
        'rate_hz': rate_hz,
        'actual_hz': float((len(window) - 1) / ((window[-1] - window[0]) * 1e-9)),
        'received_hz': (n1 - n0) / (t1 - t0),
        'served_hz': (served1 - served0) / (t1 - t0),
        'cpu_percent': 100.0 * (cpu1 - cpu0) / (t1 - t0),
        'interval_mean_ms': float(dt_ms.mean()),
        'interval_std_ms': float(dt_ms.std()),
        'interval_max_ms': float(dt_ms.max()),
    }


def main():
    """Run the bench and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0, help='20 Hz run (s)')
    parser.add_argument('--sweep-duration', type=float, default=5.0, help='per rate (s)')
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 200.0, 500.0, 1000.0])
    parser.add_argument('--no-results', action='store_true', help='write no result file')
    args = parser.parse_args()
    with Results('bench_driver', enabled=not args.no_results) as out:
        measure(args, out)


def measure(args, out):
    """Run the 20 Hz run and the rate sweep; fill ``out.figures``."""
    base = run(20.0, args.duration)
    print(f"20 Hz over {args.duration:.0f} s: stamps {base['actual_hz']:.3f} Hz, "
          f"received {base['received_hz']:.3f} Hz, driver CPU {base['cpu_percent']:.2f} %, "
          f"interval {base['interval_mean_ms']:.2f} +- {base['interval_std_ms']:.2f} ms "
          f"(max {base['interval_max_ms']:.2f} ms)")
    sweep, held = [], 20.0
    for rate in args.rates:
        res = run(rate, args.sweep_duration, warmup=2.0)
        ok = bool(res['actual_hz'] >= 0.95 * rate)
        res['held'] = ok
        sweep.append(res)
        print(f"{rate:7.1f} Hz requested: {res['actual_hz']:8.2f} Hz published, "
              f"CPU {res['cpu_percent']:6.1f} %, {'held' if ok else 'NOT held'}")
        if ok:
            held = rate
        else:
            break
    out.figures.update({'bench': 'driver', 'rate_20hz': base['actual_hz'],
                        'rate_error_percent': 100.0 * abs(base['actual_hz'] - 20.0) / 20.0,
                        'cpu_percent_20hz': base['cpu_percent'],
                        'interval_std_ms': base['interval_std_ms'],
                        'max_held_rate_hz': held,
                        'max_held_published_hz': next((r['actual_hz'] for r in sweep
                                                       if r['rate_hz'] == held), None),
                        'sweep': sweep})


if __name__ == '__main__':
    main()
