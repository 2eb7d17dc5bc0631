"""The fleet: many calibrators (and ZSTAR drivers) in one process, from one YAML (issue 13)."""
import json
import pathlib
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool

from accel_selfcal.ros.calibrator_node import make_executor
from accel_selfcal.ros.conversions import calibrated_qos, make_imu, RAW_QOS
from accel_selfcal.ros.fleet import Fleet, FleetConfigError, load_fleet, main
from spinning import wait_for

pytestmark = [pytest.mark.ros]
REPO = pathlib.Path(__file__).resolve().parents[1]


def _write(path, text):
    path.write_text(text)
    return path


def _fleet_file(tmp_path, namespaces, extra=''):
    sensors = ''.join(f'  - namespace: {ns}\n    calibrator:\n      parameters:\n'
                      f'        window_size: {20 + 10 * k}\n        warmup_windows: 1\n'
                      for k, ns in enumerate(namespaces))
    return _write(tmp_path / 'fleet.yaml',
                  f'fleet:\n  state_dir: {tmp_path / "state"}\n  calibrator:\n'
                  f'    params_file: {REPO / "config" / "calibrator.yaml"}\n'
                  f'    parameters:\n      save_period_s: 0.0\n{extra}sensors:\n{sensors}')


class Peer:
    """Publishes into each namespace and collects what comes back, on one executor."""

    def __init__(self, ctx, fleet, namespaces):
        self.node = rclpy.create_node('fleet_peer', context=ctx)
        self.pubs = {ns: self.node.create_publisher(Imu, f'/{ns}/accel/raw', RAW_QOS)
                     for ns in namespaces}
        self.cal = {ns: [] for ns in namespaces}
        self.active = {ns: [] for ns in namespaces}
        self.diag = []
        for ns in namespaces:
            self.node.create_subscription(Imu, f'/{ns}/accel/calibrated', self.cal[ns].append,
                                          calibrated_qos())
            self.node.create_subscription(Bool, f'/{ns}/accel/active', self.active[ns].append,
                                          calibrated_qos())
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append, 10)
        self.executor = make_executor(ctx)
        fleet.add_to(self.executor)
        self.executor.add_node(self.node)
        self.wait(lambda: all(p.get_subscription_count() > 0 for p in self.pubs.values()),
                  what='discovery')

    def wait(self, cond, timeout=10.0, what='condition'):
        wait_for(self.executor, cond, timeout, what)

    def feed(self, fleet, ns, n, seed):
        rng = np.random.default_rng(seed)
        node = fleet.calibrators[f'/{ns}']
        for i in range(n):
            before = node.counters()['received']
            self.pubs[ns].publish(make_imu(50_000_000 * (i + 1), 'accel_link',
                                           np.clip(np.round(128 + rng.normal(0, 3, 3)
                                                            + [0, 0, 23]), 0, 255)))
            self.wait(lambda: node.counters()['received'] > before, what=f'{ns} sample {i}')

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


def test_two_sensors_own_namespaces_params_state_and_diagnostics(ros_context, tmp_path):
    _, sensors = load_fleet(_fleet_file(tmp_path, ['ward/a', 'ward/b']))
    fleet = Fleet(sensors, context=ros_context, skip_bad=False)
    peer = Peer(ros_context, fleet, ['ward/a', 'ward/b'])
    try:
        a, b = fleet.calibrators['/ward/a'], fleet.calibrators['/ward/b']
        assert a.get_fully_qualified_name() == '/ward/a/accel_calibrator'
        assert (a.get_parameter('window_size').value, b.get_parameter('window_size').value) \
            == (20, 30)
        # from the shared params file, and the fleet's own override of it
        assert a.get_parameter('method').value == 'gravity'
        assert b.get_parameter('save_period_s').value == 0.0
        peer.feed(fleet, 'ward/a', 120, seed=1)
        peer.feed(fleet, 'ward/b', 70, seed=2)
        # accel/active is on change (release 3); every closed window is stamped
        peer.wait(lambda: len(peer.cal['ward/a']) == 120 and len(peer.cal['ward/b']) == 70
                  and b.windows_published == 70 // 30, what='outputs')
        assert a.counters()['published'] == 120 and b.counters()['published'] == 70

        def statuses():
            return {s.name: {kv.key: kv.value for kv in s.values}
                    for arr in peer.diag for s in arr.status}
        peer.wait(lambda: {'ward/a/accel_calibrator: calibration',
                           'ward/b/accel_calibrator: calibration',
                           'ward/a/accel_calibrator: input'} <= set(statuses()),
                  timeout=5.0, what='diagnostics of both')
        st = statuses()
        assert st['ward/a/accel_calibrator: calibration']['window_size'] == '20'
        assert st['ward/b/accel_calibrator: calibration']['window_size'] == '30'
        files = {st[f'ward/{s}/accel_calibrator: calibration']['state_file'] for s in 'ab'}
        assert files == {str(tmp_path / 'state' / 'ward_a_accel_calibrator_state.json'),
                         str(tmp_path / 'state' / 'ward_b_accel_calibrator_state.json')}
    finally:
        peer.close()
        fleet.destroy()
    for s in 'ab':
        payload = json.loads((tmp_path / 'state' / f'ward_{s}_accel_calibrator_state.json')
                             .read_text())['payload']
        assert payload['node'] == f'/ward/{s}/accel_calibrator'


def test_removing_and_adding_a_sensor_touches_no_other_state(ros_context, tmp_path):
    state = tmp_path / 'state'
    _, sensors = load_fleet(_fleet_file(tmp_path, ['a', 'b']))
    fleet = Fleet(sensors, context=ros_context, skip_bad=False)
    peer = Peer(ros_context, fleet, ['a', 'b'])
    try:
        peer.feed(fleet, 'a', 100, seed=3)
        peer.feed(fleet, 'b', 60, seed=4)
    finally:
        peer.close()
        fleet.destroy()
    file_a, file_b = (state / 'a_accel_calibrator_state.json',
                      state / 'b_accel_calibrator_state.json')
    b_before = (file_b.stat().st_mtime_ns, file_b.read_bytes())
    seen_a = json.loads(file_a.read_text())['payload']['pipeline']

    # b removed, c added: a resumes from its own file, b's file is left as it was.
    _, sensors = load_fleet(_fleet_file(tmp_path, ['a', 'c']))
    fleet = Fleet(sensors, context=ros_context, skip_bad=False)
    try:
        restored = fleet.calibrators['/a']._pipeline.get_state()
        assert json.dumps(restored, sort_keys=True) == json.dumps(seen_a, sort_keys=True)
        assert fleet.calibrators['/c']._pipeline.detector.samples_seen == 0
        assert set(fleet.calibrators) == {'/a', '/c'}
    finally:
        fleet.destroy()
    assert (file_b.stat().st_mtime_ns, file_b.read_bytes()) == b_before
    assert (state / 'c_accel_calibrator_state.json').is_file()


def test_zstar_stick_with_its_driver_in_the_fleet(ros_context, tmp_path):
    from accel_selfcal.zstar.emulator import synthetic_recording, ZstarEmulator
    with ZstarEmulator(synthetic_recording(n=2000)) as emu:
        path = _write(tmp_path / 'fleet.yaml', f"""
fleet:
  state_dir: {tmp_path}
  driver:
    params_file: {REPO / 'config' / 'zstar_driver.yaml'}
sensors:
  - namespace: stick
    driver:
      parameters: {{port: {emu.port_path}, rate_hz: 50.0}}
  - namespace: other
""")
        _, sensors = load_fleet(path)
        fleet = Fleet(sensors, context=ros_context, skip_bad=False)
        peer = Peer(ros_context, fleet, ['stick', 'other'])
        try:
            assert set(fleet.drivers) == {'/stick'}
            peer.wait(lambda: len(peer.cal['stick']) >= 40, timeout=15.0,
                      what='calibrated samples from the stick')
            assert fleet.calibrators['/stick'].prior[1] == 'factory'
            assert peer.cal['other'] == []
            peer.wait(lambda: any(s.name == 'stick/zstar_driver: connection'
                                  for arr in peer.diag for s in arr.status),
                      timeout=5.0, what='driver diagnostics')
        finally:
            peer.close()
            fleet.destroy()


def test_a_sensor_with_bad_parameters_leaves_the_others_running(ros_context, tmp_path):
    path = _fleet_file(tmp_path, ['good'])
    text = path.read_text() + ('  - namespace: bad\n    calibrator:\n      parameters:\n'
                               '        threshold: -1.0\n')
    _, sensors = load_fleet(_write(path, text))
    fleet = Fleet(sensors, context=ros_context)
    try:
        assert set(fleet.calibrators) == {'/good'}
        assert 'threshold' in fleet.failed['/bad']
    finally:
        fleet.destroy()


@pytest.mark.parametrize('text, reason', [
    ('sensors:\n  - namespace: a\n  - namespace: /a/\n', 'listed twice'),
    ('sensors:\n  - namespace: 1a\n', 'not a valid ROS name'),
    ('sensors:\n  - namespace: a\n    calibrater: {}\n', 'unknown key'),
    ('sensors:\n  - namespace: a\n    calibrator: {parameter: {}}\n', 'unknown key'),
    ('sensor:\n  - namespace: a\n', 'needs a "sensors:" list'),
    ('sensors:\n  - namespace: a\n    enabled: false\n', 'no sensor enabled'),
    ('sensors:\n  - namespace: a\n    calibrator: {parameters: {state_file: /tmp/x.json}}\n'
     '  - namespace: b\n    calibrator: {parameters: {state_file: /tmp/x.json}}\n',
     'also /a'),
    ('sensors:\n  - namespace: a\n    calibrator: {params_file: nowhere.yaml}\n',
     'nowhere.yaml'),
])
def test_bad_fleet_files_are_refused_by_name(tmp_path, text, reason):
    with pytest.raises(FleetConfigError, match=reason):
        load_fleet(_write(tmp_path / 'f.yaml', text))


def test_per_node_params_file_sections(tmp_path):
    params = _write(tmp_path / 'p.yaml', '/**:\n  ros__parameters:\n    window_size: 11\n'
                    '    threshold: 1.5\n/ward/x/accel_calibrator:\n  ros__parameters:\n'
                    '    window_size: 22\n')
    path = _write(tmp_path / 'f.yaml', 'sensors:\n'
                  '  - namespace: ward/x\n    calibrator: {params_file: p.yaml}\n'
                  '  - namespace: ward/y\n    calibrator: {params_file: p.yaml,'
                  ' parameters: {threshold: 2.0}}\n')
    assert params.is_file()
    _, sensors = load_fleet(path)
    x, y = sensors
    assert x.calibrator == {'window_size': 22, 'threshold': 1.5}
    assert y.calibrator == {'window_size': 11, 'threshold': 2.0}


def test_example_file_checks(capsys):
    assert main(['--sensors', str(REPO / 'config' / 'fleet.yaml'), '--check']) == 0
    nodes = json.loads(capsys.readouterr().out)
    assert set(nodes) == {'/ward3/bed1', '/ward3/bed2', '/ward3/bed3'}
    assert nodes['/ward3/bed2']['calibrator']['method'] == 'gietzelt2008'
    assert nodes['/ward3/bed1']['driver']['port'] == '/dev/ttyACM0'
    assert nodes['/ward3/bed3']['driver'] is None
    assert main(['--sensors', str(REPO / 'config' / 'missing.yaml')]) == 2


def test_help_starts_nothing(capsys):
    with pytest.raises(SystemExit) as exc:
        main(['--help'])
    assert exc.value.code == 0
    assert '--sensors' in capsys.readouterr().out


def _wait_for_nodes(context, names, timeout):
    """Wait until every node in ``names`` is in the ROS graph; return whether they are."""
    probe = rclpy.create_node('fleet_readiness_probe', context=context)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            have = {f"{ns.rstrip('/')}/{name}"
                    for name, ns in probe.get_node_names_and_namespaces()}
            if set(names) <= have:
                return True
            time.sleep(0.1)
        return False
    finally:
        probe.destroy_node()


def test_fleet_executable_saves_every_state_on_sigint(ros_context, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    path = _fleet_file(tmp_path, ['p', 'q'])
    # A per-node params file on the command line, as for any node: its section for /q's
    # calibrator applies to that node only.
    cmdline = _write(tmp_path / 'q.yaml', '/q/accel_calibrator:\n  ros__parameters:\n'
                     '    threshold: 1.7\n')
    proc = subprocess.Popen([sys.executable, '-m', 'accel_selfcal.ros.fleet', '--sensors',
                             str(path), '--ros-args', '--log-level', 'warn',
                             '--params-file', str(cmdline)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    try:
        # SIGINT once both calibrators are up (the fleet's handler is set before it makes
        # them), not after a guessed start-up time
        up = _wait_for_nodes(ros_context, ['/p/accel_calibrator', '/q/accel_calibrator'],
                             timeout=60.0)
        assert up and proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    for ns in 'pq':
        saved = json.loads((tmp_path / 'state' / f'{ns}_accel_calibrator_state.json')
                           .read_text())
        assert saved['payload']['node'] == f'/{ns}/accel_calibrator'
        assert saved['payload']['config']['threshold'] == (1.7 if ns == 'q' else 1.2)


def test_input_qos_depth_sets_the_raw_subscription(ros_context, tmp_path):
    path = _fleet_file(tmp_path, ['deep', 'plain'])
    text = path.read_text().replace('        window_size: 20\n',
                                    '        window_size: 20\n        input_qos_depth: 50\n')
    _, sensors = load_fleet(_write(path, text))
    fleet = Fleet(sensors, context=ros_context, skip_bad=False)
    try:
        depth = {ns: [s.qos_profile.depth for s in node.subscriptions
                      if s.topic_name.endswith('accel/raw')][0]
                 for ns, node in fleet.calibrators.items()}
    finally:
        fleet.destroy()
    assert depth == {'/deep': 50, '/plain': 200}


def test_command_line_has_the_last_word(tmp_path):
    from accel_selfcal.ros.fleet import apply_command_line, command_line_params
    argv = ['fleet', '--sensors', 'x', '--ros-args', '-p', 'threshold:=1.4',
            '-p', '/ward/y/accel_calibrator:window_size:=12', '--log-level', 'warn']
    assert command_line_params(argv) == [('param', None, 'threshold', 1.4),
                                         ('param', '/ward/y/accel_calibrator',
                                          'window_size', 12)]
    _, sensors = load_fleet(_fleet_file(tmp_path, ['ward/x', 'ward/y']))
    x, y = apply_command_line(sensors, argv)
    assert (x.calibrator['threshold'], y.calibrator['threshold']) == (1.4, 1.4)
    assert (x.calibrator['window_size'], y.calibrator['window_size']) == (20, 12)


def test_encode_array_deserializes_to_the_message():
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message, serialize_message

    from accel_selfcal.ros.diagnostics import (encode_array, make_array, status_message,
                                               status_tuple)
    # names, messages and values of every length mod 4 (the CDR padding), UTF-8, empty
    # strings, a status without values between two with, every level
    statuses = [status_tuple('ward/a/accel_calibrator', 'calibration', 1, 'warm-up é', 'hw',
                             {'offset': [127.5, 128.0, 104.25], 'n': 3, 'past': False,
                              'e': '', 'abc': 'x' * 7}),
                status_tuple('b', 'input', 0, '', '', {}),
                status_tuple('c' * 5, 'in', 2, 'ab', 'h' * 6,
                             {'k' * k: 'v' * (9 - k) for k in range(1, 9)}),
                status_tuple('d', 'x', 3, 'μ', 'y', {'z': 1e-9})]
    for chosen in ([], statuses, statuses[1:], statuses[:1], statuses[::-1]):
        msg = make_array(Time(sec=1700000000, nanosec=999_999_999),
                         [status_message(s) for s in chosen])
        data = encode_array(1700000000, 999_999_999, chosen)
        assert deserialize_message(data, DiagnosticArray) == msg
        assert len(data) == len(serialize_message(msg))


def test_fleet_publishes_every_calibrators_statuses_from_one_timer(
        ros_context, tmp_path, monkeypatch):
    from rclpy.serialization import deserialize_message

    from accel_selfcal.ros import fleet as fleet_mod
    monkeypatch.setattr(fleet_mod, 'DIAG_NODES_PER_ARRAY', 2)
    _, sensors = load_fleet(_fleet_file(tmp_path, ['a', 'b', 'c']))
    fleet = Fleet(sensors, context=ros_context, skip_bad=False)
    try:
        nodes = list(fleet.calibrators.values())
        assert all(node._pub_diag is None for node in nodes)  # no timer, no array of its own
        sent = []
        fleet._pub_diag.publish = sent.append
        fleet.publish_diagnostics()
        arrays = [deserialize_message(data, DiagnosticArray) for data in sent]
        assert [len(arr.status) for arr in arrays] == [4, 2]  # 2 calibrators an array
        got = [s for arr in arrays for s in arr.status]
        assert [s.name for s in got] == [f'{ns}/accel_calibrator: {task}'
                                         for ns in 'abc' for task in ('calibration', 'input')]
        for ns, node in zip('abc', nodes):
            cal = {kv.key: kv.value for kv in got['abc'.index(ns) * 2].values}
            assert cal['window_size'] == str(node.get_parameter('window_size').value)
            assert cal['state_file'] == str(tmp_path / 'state' /
                                            f'{ns}_accel_calibrator_state.json')
            assert got['abc'.index(ns) * 2].hardware_id == f'/{ns}/accel/raw'
        assert fleet.diagnostics_calls == 1 and fleet.diagnostics_cpu_s > 0.0
    finally:
        fleet.destroy()
    # the node alone keeps its own timer and array
    alone = Fleet(sensors[:1], context=ros_context, skip_bad=False, shared_diagnostics=False)
    try:
        node = alone.calibrators['/a']
        sent = []
        node._pub_diag.publish = sent.append
        node._on_diagnostics()
        assert [s.name for s in sent[0].status] == ['a/accel_calibrator: calibration',
                                                    'a/accel_calibrator: input']
    finally:
        alone.destroy()
