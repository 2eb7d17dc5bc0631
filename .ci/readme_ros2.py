r"""Run every ``ros2`` command line of the README, as written, and check what each prints.

Run by .ci/run inside the colcon workspace it built (``install/setup.sh`` sourced, the
venv with the Jazzy wheels and the vendored ros2 tools first on PATH). Every line of a
README code block that starts with ``ros2`` (with its ``\\`` continuations) is a command;
each one either matches a check below, is run through ``sh -c`` exactly as the README
writes it and has its output checked, or carries a ``# not run by CI: <reason>`` comment
in the README. A README ``ros2`` line that is neither fails the run, so a new line must
be checked here or marked there.

What is not the user's machine is substituted, and said so in the output: the README's
``/dev/ttyACM0`` and ``/dev/ttyACM1`` are two emulated sticks (pseudo-terminals), its
``my.bag`` the installed ``bags/showcase``; the robot IMU driver the README's comment
names ("your driver ... publishes imu/data_raw") is a publisher in this process. Lines of
one code block share what they start: a long-running command (``ros2 launch``, a node, a
topic echo without ``--once``) runs until its output passes its check; the next
long-running one stops it first, and the end of the block stops all. The ros2 daemon
that ``ros2 param``/``topic``/``service`` start is stopped at the end (``ros2 daemon
stop``, same environment).

Prints one line per command and the counts; exit 0 when every command passed.
"""
import argparse
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
NOT_RUN = re.compile(r'#\s*not run by CI:\s*(.+)$')
#: What a ros2 verb prints when the graph has not caught up yet (discovery on a loaded
#: machine): such a command is run again, up to RETRIES times, RETRY_S apart.
NOT_YET = re.compile(r'Node not found|Waiting for service|service not available|'
                     r'Could not determine the type', re.I)
RETRIES = 5
RETRY_S = 3.0


class Check:
    """How one README command is run and what its output must show.

    ``pattern`` matches the command text; ``background`` commands keep running (their
    output is polled until every regex in ``expect`` matched); the others run to the end
    (``timeout_s``; a command that runs until stopped, such as ``ros2 topic hz``, is
    stopped with SIGINT then) and their whole output is checked.
    """

    def __init__(self, pattern, expect, background=False, timeout_s=60.0, needs=(),
                 cwd=None, stop_after_s=None):
        self.pattern = re.compile(pattern)
        self.expect = [re.compile(e, re.M) for e in expect]
        self.background = background
        self.timeout_s = timeout_s
        self.needs = needs
        self.cwd = cwd
        self.stop_after_s = stop_after_s


CHECKS = [
    Check(r'^ros2 run accel_selfcal zstar_driver ', [r'connected to /dev/'], background=True),
    Check(r'^ros2 launch accel_selfcal accel_selfcal\.launch\.py port:=\S+ output_units:=m/s\^2$',
          [r'connected to /dev/', r'accel/calibrated in m/s\^2'], background=True),
    Check(r'^ros2 param set /accel_calibrator threshold 1\.5\b', [r'Set parameter successful']),
    Check(r'^ros2 param get /accel_calibrator threshold\b', [r'Double value is: 1\.5\b']),
    Check(r'^ros2 service call /accel_calibrator/save_calibration std_srvs/srv/Trigger\b',
          [r'success=True']),
    Check(r'^ros2 topic echo --once /accel/raw\b',
          [r'frame_id: accel_link', r'linear_acceleration:\s*\n\s*x: \d+\.0\b']),
    Check(r'^ros2 topic echo --once /accel/active\b', [r'^data: (true|false)$']),
    Check(r'^ros2 topic hz /accel/calibrated\b', [r'average rate: (1[5-9]|2[0-5])\.\d+'],
          timeout_s=12.0, stop_after_s=8.0),
    Check(r'^ros2 launch accel_selfcal accel_selfcal\.launch\.py '
          r'calibrator_params_file:=prior\.yaml$',
          [r'prior from params', r'accel/calibrated in g\b'], background=True),
    Check(r'^ros2 run accel_selfcal calibrator --ros-args -r accel/raw:=imu/data_raw ',
          [r'calibrating accel/raw in m/s\^2 .*-> accel/calibrated in m/s\^2'],
          background=True, needs=('imu',)),
    Check(r'^ros2 topic echo accel/calibrated\b',
          [r'linear_acceleration:\s*\n\s*x: ', r'frame_id: imu_link'], timeout_s=15.0,
          stop_after_s=5.0, needs=('imu',)),
    Check(r'^ros2 launch accel_selfcal accel_selfcal\.launch\.py driver:=false '
          r'input_topic:=imu/data_raw calibrator_params_file:=.+/calibrator_imu\.yaml$',
          [r'calibrating accel/raw in m/s\^2 .*-> accel/calibrated in m/s\^2'],
          background=True, needs=('imu',)),
    # 1 g on z in m/s^2: the calibrator_imu.yaml's output_units stands (no launch default)
    Check(r'^ros2 topic echo --once --field linear_acceleration\.z accel/calibrated\b',
          [r'^(9\.[4-9]|10\.[0-2])\d*$'], needs=('imu',)),
    Check(r'^ros2 run accel_selfcal fleet --sensors config/fleet\.yaml --check\b',
          [r'ward3/bed1', r'ward3/bed3'], cwd=REPO),
    Check(r'^ros2 run accel_selfcal fleet --sensors config/fleet\.yaml(\s+#.*)?$',
          [r'ward3\.bed3\.accel_calibrator\]: calibrating accel/raw'], background=True,
          cwd=REPO),
]


def readme_commands(path):
    """Return ``[(block index, line number, command, not-run reason or None)]``."""
    out = []
    block = None
    n_blocks = 0
    lines = path.read_text(encoding='utf-8').splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith('```'):
            block = None if block is not None else n_blocks
            n_blocks += block is not None
            i += 1
            continue
        start = i
        if block is not None and line.lstrip().startswith('ros2 '):
            text = line.strip()
            while text.endswith('\\') and i + 1 < len(lines):
                i += 1
                text = text[:-1].rstrip() + ' ' + lines[i].strip()
            reason = NOT_RUN.search(text)   # (a trailing comment is run too: sh skips it)
            out.append((block, start + 1, text, reason.group(1).strip() if reason else None))
        i += 1
    return out


def substitute(command, ports, bag):
    """Return the command with the README's device and bag names replaced."""
    command = command.replace('/dev/ttyACM0', ports[0]).replace('/dev/ttyACM1', ports[1])
    return command.replace('my.bag', str(bag))


class Running:
    """A background command: its process group and its output file."""

    def __init__(self, command, env, cwd, log):
        self.command = command
        self.log = log
        self.handle = open(log, 'w')
        self.proc = subprocess.Popen(['sh', '-c', command], env=env, cwd=cwd,
                                     stdout=self.handle, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    def output(self):
        return pathlib.Path(self.log).read_text(errors='replace')

    def stop(self):
        if self.proc.poll() is None:
            for sig, wait in ((signal.SIGINT, 15), (signal.SIGTERM, 5), (signal.SIGKILL, 5)):
                try:
                    os.killpg(self.proc.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    self.proc.wait(timeout=wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        self.handle.close()


def run_foreground(command, env, cwd, check):
    """Run a command to its end (or stop it after ``stop_after_s``); return its output."""
    proc = subprocess.Popen(['sh', '-c', command], env=env, cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                            start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=check.stop_after_s or check.timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
    return out


class ImuDriver:
    """The README's 'your driver': Imu in m/s^2 on /imu/data_raw at 50 Hz, 1 g on z."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from accel_selfcal.ros.conversions import make_imu, RAW_QOS
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('readme_imu_driver', context=self.ctx)
        self.pub = self.node.create_publisher(make_imu(0, '', (0, 0, 0)).__class__,
                                              '/imu/data_raw', RAW_QOS)
        self.make_imu = make_imu
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        import numpy as np
        rng = np.random.default_rng(0)
        while not self.stop_event.is_set():
            xyz = rng.normal(0.0, 0.03, 3) + (0.0, 0.0, 9.80665)
            self.pub.publish(self.make_imu(time.time_ns(), 'imu_link', xyz))
            self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        self.stop_event.set()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.ctx.try_shutdown()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--readme', default=str(REPO / 'README.md'))
    parser.add_argument('--share', required=True, help='install/accel_selfcal/share/accel_selfcal')
    parser.add_argument('--logs', default=None, help='folder for each command\'s output')
    args = parser.parse_args()
    for var in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                'FASTRTPS_DEFAULT_PROFILES_FILE'):
        if not os.environ.get(var):
            sys.exit(f'readme_ros2: set {var} (DDS stays on loopback)')
    from accel_selfcal.zstar.emulator import ZstarEmulator
    logs = pathlib.Path(args.logs or tempfile.mkdtemp(prefix='readme_ros2_'))
    logs.mkdir(parents=True, exist_ok=True)
    work = pathlib.Path(tempfile.mkdtemp(prefix='readme_ros2_cwd_'))
    env = dict(os.environ, ROS_HOME=str(work / 'ros_home'), PYTHONUNBUFFERED='1',
               RCUTILS_COLORIZED_OUTPUT='0')
    sticks = [ZstarEmulator().start(), ZstarEmulator().start()]
    ports = [s.port_path for s in sticks]
    bag = pathlib.Path(args.share) / 'bags' / 'showcase'
    print(f'readme_ros2: substitutions: /dev/ttyACM0 -> {ports[0]}, /dev/ttyACM1 -> '
          f'{ports[1]} (emulated sticks), my.bag -> {bag}; working directory {work} '
          f'(fleet lines: the clone), logs in {logs}', flush=True)
    commands = readme_commands(pathlib.Path(args.readme))
    # Non-ros2 lines the ros2 lines depend on: the prior that `calibrate --out` writes.
    setup = subprocess.run([sys.executable, '-m', 'accel_selfcal', 'calibrate', str(bag),
                            '--method', 'gravity',
                            '--out', 'prior.yaml'], cwd=work, env=env, capture_output=True,
                           text=True, timeout=300)
    if setup.returncode != 0:
        sys.exit(f'readme_ros2: accel-selfcal calibrate ... --out prior.yaml failed: '
                 f'{setup.stderr.strip()}')
    ran = passed = marked = 0
    failures = []
    running = []
    imu = None
    current_block = None
    try:
        for k, (block, line, command, reason) in enumerate(commands, 1):
            if block != current_block:
                for r in running:
                    r.stop()
                running = []
                if imu is not None:
                    imu.close()
                    imu = None
                current_block = block
            if reason is not None:
                marked += 1
                print(f'[{k}] README:{line} not run by CI ({reason}): {command}', flush=True)
                continue
            check = next((c for c in CHECKS if c.pattern.search(command)), None)
            if check is None:
                failures.append(f'README:{line}: no check for `{command}` (add one to '
                                '.ci/readme_ros2.py or mark the line "# not run by CI: why")')
                print(f'[{k}] README:{line} UNCHECKED: {command}', flush=True)
                continue
            if 'imu' in check.needs and imu is None:
                imu = ImuDriver()
            text = substitute(command, ports, bag)
            cwd = check.cwd or work
            ran += 1
            t0 = time.monotonic()
            if check.background:
                for r in running:
                    r.stop()
                r = Running(text, env, cwd, logs / f'{k:02d}.log')
                running = [r]
                deadline = time.monotonic() + check.timeout_s
                while time.monotonic() < deadline:
                    out = r.output()
                    if all(e.search(out) for e in check.expect) or r.proc.poll() is not None:
                        break
                    time.sleep(0.5)
                out = r.output()
            else:
                for attempt in range(RETRIES):
                    out = run_foreground(text, env, cwd, check)
                    if all(e.search(out) for e in check.expect) or not NOT_YET.search(out):
                        break
                    print(f'[{k}] README:{line} not discovered yet ({attempt + 1}), again '
                          f'in {RETRY_S:g} s', flush=True)
                    time.sleep(RETRY_S)
                (logs / f'{k:02d}.log').write_text(out)
            missing = [e.pattern for e in check.expect if not e.search(out)]
            took = time.monotonic() - t0
            if missing:
                tail = '\n    '.join(out.strip().splitlines()[-15:])
                failures.append(f'README:{line}: `{command}` did not print {missing}:\n    '
                                f'{tail}')
                print(f'[{k}] README:{line} FAILED ({took:.1f} s): {command}', flush=True)
            else:
                passed += 1
                print(f'[{k}] README:{line} ok ({took:.1f} s): {command}', flush=True)
    finally:
        for r in running:
            r.stop()
        if imu is not None:
            imu.close()
        subprocess.run(['ros2', 'daemon', 'stop'], env=env, capture_output=True, timeout=60)
        for s in sticks:
            s.stop()
    print(f'readme_ros2: {len(commands)} ros2 command lines in the README: {ran} run, '
          f'{passed} passed their checks, {marked} marked not run by CI', flush=True)
    for f in failures:
        print('readme_ros2: ' + f, file=sys.stderr)
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
