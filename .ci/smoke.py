"""CI smoke run of the colcon-installed executables: emulator -> driver -> calibrator.

Executes ``zstar_emulator``, ``zstar_driver`` and ``calibrator`` from the install tree
directly, as ``ros2 run`` does (their ``#!/usr/bin/env python3`` shebang picks the python3
on PATH), and waits (bounded) until ``accel/calibrated``, the current verdict on
``accel/active`` (transient local: a late subscriber gets it) and a closed window on
``accel/activity_window`` arrive. Run
in a sourced workspace (``. install/setup.sh``) with the ROS Python first on PATH.
"""
import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--lib', required=True, help='install/accel_selfcal/lib/accel_selfcal')
    parser.add_argument('--messages', type=int, default=40)
    parser.add_argument('--timeout', type=float, default=40.0)
    args = parser.parse_args()
    lib = pathlib.Path(args.lib)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    state = tempfile.mkdtemp(prefix='accel_selfcal_smoke_')
    procs = []
    try:
        emu = subprocess.Popen([str(lib / 'zstar_emulator'), '--rate', '20'],
                               stdout=subprocess.PIPE, text=True, env=env)
        procs.append(emu)
        port = emu.stdout.readline().strip()
        print(f'emulator serves {port}', flush=True)
        procs.append(subprocess.Popen(
            [str(lib / 'zstar_driver'), '--ros-args', '-p', f'port:={port}'],
            env=env))
        procs.append(subprocess.Popen(
            [str(lib / 'calibrator'), '--ros-args',
             '-p', f'state_file:={state}/state.json'], env=env))
        return _wait_for_output(args.messages, args.timeout)
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()


def _wait_for_output(count, timeout):
    import rclpy
    from sensor_msgs.msg import Imu
    from geometry_msgs.msg import Vector3Stamped
    from std_msgs.msg import Bool

    from accel_selfcal.ros.conversions import calibrated_qos, LATCHED_QOS

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('ci_smoke', context=ctx)
    got = {'cal': [], 'active': [], 'windows': 0}
    node.create_subscription(Imu, 'accel/calibrated',
                             lambda m: got['cal'].append(m.linear_acceleration), calibrated_qos())
    # the current verdict: published at start and on change, transient local (depth 1)
    node.create_subscription(Bool, 'accel/active', lambda m: got['active'].append(m.data),
                             LATCHED_QOS)
    node.create_subscription(Vector3Stamped, 'accel/activity_window',
                             lambda m: got.__setitem__('windows', got['windows'] + 1),
                             calibrated_qos())
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    deadline = time.monotonic() + timeout

    def done():
        return len(got['cal']) >= count and got['active'] and got['windows'] >= 1
    while time.monotonic() < deadline and not done():
        executor.spin_once(timeout_sec=0.1)
    ok = bool(done())
    last = got['cal'][-1] if got['cal'] else None
    print(f"smoke: {len(got['cal'])} calibrated, verdicts {got['active']}, "
          f"{got['windows']} closed windows"
          + (f', last ({last.x:.3f}, {last.y:.3f}, {last.z:.3f})' if last else ''))
    node.destroy_node()
    ctx.try_shutdown()
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
