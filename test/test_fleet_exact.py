"""fleet.py by value, without a node spinning: the Fleet's bookkeeping with stand-in nodes,
its shared diagnostics array by array, ``main``'s paths with rclpy's entry points stubbed,
and the fleet file's precedence and refusals by exact value (issue 30, make mutate's
survivors). Each test is well under a second."""
import json
import signal
import threading
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message

import accel_selfcal.ros.calibrator_node as calibrator_node
import accel_selfcal.ros.driver_node as driver_node
from accel_selfcal.core.errors import StateError
from accel_selfcal.ros import fleet as fleet_mod
from accel_selfcal.ros.fleet import (apply_command_line, build_parser, command_line_params,
                                     DIAG_NODES_PER_ARRAY, Fleet, FleetConfigError,
                                     load_fleet, params_from_file, SensorSpec)


def _write(path, text):
    path.write_text(text)
    return path


class _Pub:
    def __init__(self, kind, topic, depth):
        self.kind, self.topic, self.depth, self.sent = kind, topic, depth, []

    def publish(self, msg):
        self.sent.append(msg)


class _Now:
    def seconds_nanoseconds(self):
        return 12, 34


class _Clock:
    def now(self):
        return _Now()


class _Node:
    """Stands in for CalibratorNode and ZstarDriverNode: records how it was made."""

    made = []
    refuse = {}          # namespace -> exception its constructor raises

    def __init__(self, namespace, context, parameter_overrides, **kwargs):
        if namespace in self.refuse and self.kind in self.refuse[namespace]:
            raise self.refuse[namespace][self.kind]
        self.namespace, self.context, self.kwargs = namespace, context, kwargs
        self.overrides = {p.name: p.value for p in parameter_overrides}
        self.destroyed = 0
        self.pubs, self.timers = [], []
        self.fail_diag = False
        _Node.made.append(self)

    def destroy_node(self):
        self.destroyed += 1

    def create_publisher(self, kind, topic, depth):
        self.pubs.append(_Pub(kind, topic, depth))
        return self.pubs[-1]

    def create_timer(self, period, callback, clock=None):
        self.timers.append((period, callback, clock))

    def get_clock(self):
        return _Clock()

    def diagnostic_statuses(self, messages=True):
        if messages is not False or self.fail_diag:
            raise RuntimeError('no statuses')
        return [(0, f'{self.namespace}: a', 'ok', 'hw', [('k', '1')]),
                (1, f'{self.namespace}: b', 'warn', 'hw', [])]


class _Calibrator(_Node):
    kind = 'calibrator'


class _Driver(_Node):
    kind = 'driver'


@pytest.fixture
def nodes(monkeypatch):
    monkeypatch.setattr(calibrator_node, 'CalibratorNode', _Calibrator)
    monkeypatch.setattr(driver_node, 'ZstarDriverNode', _Driver)
    _Node.made = []
    _Node.refuse = {}
    return _Node


def _specs(n, drivers=()):
    return [SensorSpec(f'/s{k}', {'window_size': 20 + k, 'threshold': 1.5},
                       {'port': f'/dev/tty{k}'} if k in drivers else None) for k in range(n)]


def test_each_sensor_gets_its_nodes_with_its_own_parameters(nodes):
    ctx = object()
    fleet = Fleet(_specs(3, drivers=(1,)), context=ctx)
    assert list(fleet.calibrators) == ['/s0', '/s1', '/s2'] and list(fleet.drivers) == ['/s1']
    assert fleet.failed == {}
    for k, (ns, node) in enumerate(fleet.calibrators.items()):
        assert node.namespace == ns and node.context is ctx
        assert node.overrides == {'window_size': 20 + k, 'threshold': 1.5}
        assert node.kwargs == {'diagnostics_timer': False}
    drv = fleet.drivers['/s1']
    assert drv.overrides == {'port': '/dev/tty1'} and drv.context is ctx and drv.kwargs == {}
    # the driver is made before its calibrator; nodes() lists drivers first
    assert nodes.made.index(drv) < nodes.made.index(fleet.calibrators['/s1'])
    assert fleet.nodes() == [drv] + list(fleet.calibrators.values())
    added = []

    class Executor:
        def add_node(self, node):
            added.append(node)
    fleet.add_to(Executor())
    assert added == fleet.nodes()
    everything = fleet.nodes()
    fleet.destroy()
    assert [n.destroyed for n in everything] == [1, 1, 1, 1]
    assert fleet.calibrators == {} and fleet.drivers == {} and fleet.nodes() == []


def test_one_timer_and_one_publisher_on_the_first_calibrator(nodes):
    from rclpy.clock import ClockType
    fleet = Fleet(_specs(2))
    host = fleet.calibrators['/s0']
    (pub,) = host.pubs
    assert (pub.kind, pub.topic, pub.depth) == (DiagnosticArray, '/diagnostics', 10)
    (timer,) = host.timers
    assert timer[0] == 1.0 and timer[1] == fleet.publish_diagnostics
    assert timer[2].clock_type == ClockType.STEADY_TIME
    assert fleet.calibrators['/s1'].pubs == [] and fleet.calibrators['/s1'].timers == []
    assert (fleet.diagnostics_calls, fleet.diagnostics_cpu_s) == (0, 0.0)


def test_without_shared_diagnostics_each_calibrator_keeps_its_own_timer(nodes):
    fleet = Fleet(_specs(2), shared_diagnostics=False)
    assert all(n.kwargs == {'diagnostics_timer': True} and n.pubs == [] and n.timers == []
               for n in fleet.calibrators.values())
    fleet.publish_diagnostics()       # nothing to publish on: no array, no call counted
    assert fleet.diagnostics_calls == 0


@pytest.mark.parametrize('exc', [ValueError('bad window'), TypeError('bad type'),
                                 StateError('state locked')])
def test_a_refused_sensor_is_left_out_and_its_driver_destroyed(nodes, exc):
    nodes.refuse = {'/s1': {'calibrator': exc}}
    fleet = Fleet(_specs(3, drivers=(1, 2)))
    assert list(fleet.calibrators) == ['/s0', '/s2'] and list(fleet.drivers) == ['/s2']
    assert fleet.failed == {'/s1': str(exc)}
    orphan = [n for n in nodes.made if n.kind == 'driver' and n.namespace == '/s1']
    assert len(orphan) == 1 and orphan[0].destroyed == 1
    assert all(n.destroyed == 0 for n in fleet.nodes())


def test_a_refused_driver_leaves_its_calibrator_out_too(nodes):
    from rclpy.exceptions import InvalidParameterValueException
    nodes.refuse = {'/s0': {'driver': InvalidParameterValueException('port', '', 'empty')}}
    fleet = Fleet(_specs(2, drivers=(0,)))
    assert list(fleet.calibrators) == ['/s1'] and fleet.drivers == {}
    assert list(fleet.failed) == ['/s0']


def test_skip_bad_false_destroys_what_was_made_and_raises(nodes):
    nodes.refuse = {'/s1': {'calibrator': ValueError('bad window')}}
    with pytest.raises(ValueError, match='bad window'):
        Fleet(_specs(3, drivers=(0, 1)), skip_bad=False)
    assert sorted((n.kind, n.namespace, n.destroyed) for n in nodes.made) == [
        ('calibrator', '/s0', 1), ('driver', '/s0', 1), ('driver', '/s1', 1)]


def test_other_errors_are_not_taken_for_bad_parameters(nodes):
    nodes.refuse = {'/s0': {'calibrator': RuntimeError('bug')}}
    with pytest.raises(RuntimeError, match='bug'):
        Fleet(_specs(2))


def test_no_calibrator_started_means_no_diagnostics_publisher(nodes):
    nodes.refuse = {'/s0': {'calibrator': ValueError('x')}}
    fleet = Fleet(_specs(1))
    assert fleet.calibrators == {} and fleet._pub_diag is None
    fleet.publish_diagnostics()
    assert fleet.diagnostics_calls == 0


def _arrays(pub):
    return [deserialize_message(raw, DiagnosticArray) for raw in pub.sent]


def test_diagnostics_go_out_in_arrays_of_at_most_25_calibrators(nodes):
    assert DIAG_NODES_PER_ARRAY == 25
    fleet = Fleet(_specs(60))
    pub = fleet.calibrators['/s0'].pubs[0]
    fleet.publish_diagnostics()
    arrays = _arrays(pub)
    assert [len(a.status) for a in arrays] == [50, 50, 20]
    assert all((a.header.stamp.sec, a.header.stamp.nanosec) == (12, 34) for a in arrays)
    names = [s.name for a in arrays for s in a.status]
    assert names == [f'/s{k}: {x}' for k in range(60) for x in 'ab']
    first = arrays[0].status[0]
    assert (first.level, first.message, first.hardware_id) == (b'\x00', 'ok', 'hw')
    assert [(v.key, v.value) for v in first.values] == [('k', '1')]
    assert fleet.diagnostics_calls == 1 and 0.0 < fleet.diagnostics_cpu_s < 1.0
    fleet.publish_diagnostics()
    assert fleet.diagnostics_calls == 2 and len(pub.sent) == 6


def test_a_calibrator_whose_statuses_fail_is_left_out_of_that_period(nodes):
    fleet = Fleet(_specs(3))
    pub = fleet.calibrators['/s0'].pubs[0]
    fleet.calibrators['/s1'].fail_diag = True
    fleet.publish_diagnostics()
    (array,) = _arrays(pub)
    assert [s.name for s in array.status] == ['/s0: a', '/s0: b', '/s2: a', '/s2: b']
    assert fleet.diagnostics_calls == 1


def test_exactly_25_calibrators_share_one_array(nodes):
    fleet = Fleet(_specs(26))
    pub = fleet.calibrators['/s0'].pubs[0]
    fleet.publish_diagnostics()
    assert [len(a.status) for a in _arrays(pub)] == [50, 2]


# -- main, with rclpy's entry points stubbed ------------------------------------------------
class _FakeFleet:
    made = []
    calibrators_of = {'/a': 'node'}
    failed_of = {}
    raise_on_init = None

    def __init__(self, sensors):
        if self.raise_on_init is not None:
            raise self.raise_on_init
        self.sensors = sensors
        self.calibrators = dict(self.calibrators_of)
        self.failed = dict(self.failed_of)
        self.added, self.destroyed = [], 0
        _FakeFleet.made.append(self)

    def add_to(self, executor):
        self.added.append(executor)

    def destroy(self):
        self.destroyed += 1


@pytest.fixture
def stubbed(monkeypatch):
    import rclpy
    seen = {'init': [], 'shutdown': 0, 'spin': []}
    executor = object()

    def init(**kwargs):
        seen['init'].append(kwargs)

    def try_shutdown():
        seen['shutdown'] += 1

    def spin(ex, stop=None):
        assert isinstance(stop, threading.Event) and not stop.is_set()
        for sig in (signal.SIGINT, signal.SIGTERM):
            stop.clear()
            signal.getsignal(sig)(sig, None)   # the handler main installed
            assert stop.is_set()
        seen['spin'].append(ex)
        if seen.get('raise_in_spin'):
            raise seen['raise_in_spin']
    monkeypatch.setattr(rclpy, 'init', init)
    monkeypatch.setattr(rclpy, 'try_shutdown', try_shutdown)
    monkeypatch.setattr(calibrator_node, 'make_executor', lambda: executor)
    monkeypatch.setattr(calibrator_node, 'spin', spin)
    monkeypatch.setattr(fleet_mod, 'Fleet', _FakeFleet)
    _FakeFleet.made = []
    _FakeFleet.calibrators_of = {'/a': 'node'}
    _FakeFleet.failed_of = {}
    _FakeFleet.raise_on_init = None
    seen['executor'] = executor
    return seen


def _file(tmp_path):
    return _write(tmp_path / 'fleet.yaml',
                  'sensors:\n  - {namespace: a, calibrator: {parameters: {window_size: 5}}}\n')


def _handlers():
    return {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}


def test_main_runs_the_fleet_until_stopped_and_restores_the_signals(tmp_path, stubbed):
    from rclpy.signals import SignalHandlerOptions
    before = _handlers()
    args = ['--sensors', str(_file(tmp_path)), '--ros-args', '-p', 'window_size:=7']
    assert fleet_mod.main(args) == 0
    assert stubbed['init'] == [{'args': ['fleet'] + args,
                                'signal_handler_options': SignalHandlerOptions.NO}]
    (made,) = _FakeFleet.made
    assert [s.namespace for s in made.sensors] == ['/a']
    assert made.sensors[0].calibrator == {'window_size': 7}    # the command line applied
    assert made.added == [stubbed['executor']] and stubbed['spin'] == [stubbed['executor']]
    assert made.destroyed == 1 and stubbed['shutdown'] == 1
    assert _handlers() == before


def test_main_without_args_reads_sys_argv(tmp_path, stubbed, monkeypatch, capsys):
    path = _file(tmp_path)
    monkeypatch.setattr('sys.argv', ['/usr/bin/fleet', '--sensors', str(path)])
    assert fleet_mod.main() == 0
    assert stubbed['init'][0]['args'] == ['/usr/bin/fleet', '--sensors', str(path)]
    monkeypatch.setattr('sys.argv', ['fleet', '--sensors', str(path), '--check'])
    assert fleet_mod.main() == 0
    assert json.loads(capsys.readouterr().out) == {
        '/a': {'calibrator': {'window_size': 5}, 'driver': None}}


def test_main_refuses_when_no_sensor_could_start(tmp_path, stubbed, capsys):
    before = _handlers()
    _FakeFleet.calibrators_of = {}
    _FakeFleet.failed_of = {'/a': 'bad window', '/b': 'state locked'}
    assert fleet_mod.main(['--sensors', str(_file(tmp_path))]) == 2
    assert capsys.readouterr().err == ('fleet: no sensor could start: /a: bad window; '
                                       '/b: state locked\n')
    assert stubbed['spin'] == [] and _FakeFleet.made[0].destroyed == 1
    assert stubbed['shutdown'] == 1 and _handlers() == before


def test_main_shut_down_from_outside_is_a_normal_exit(tmp_path, stubbed):
    from rclpy.executors import ExternalShutdownException
    before = _handlers()
    stubbed['raise_in_spin'] = ExternalShutdownException()
    assert fleet_mod.main(['--sensors', str(_file(tmp_path))]) == 0
    assert _FakeFleet.made[0].destroyed == 1 and stubbed['shutdown'] == 1
    _FakeFleet.raise_on_init = ExternalShutdownException()     # before any fleet exists
    assert fleet_mod.main(['--sensors', str(_file(tmp_path))]) == 0
    assert stubbed['shutdown'] == 2 and _handlers() == before


def test_main_check_prints_exact_json_and_starts_nothing(tmp_path, stubbed, capsys):
    path = _write(tmp_path / 'fleet.yaml',
                  'sensors:\n  - namespace: a\n    calibrator: {parameters: {when: 2020-01-02}}'
                  '\n    driver: {parameters: {port: /dev/x}}\n')
    assert fleet_mod.main(['--sensors', str(path), '--check']) == 0
    out = capsys.readouterr().out
    want = {'/a': {'calibrator': {'when': '2020-01-02'}, 'driver': {'port': '/dev/x'}}}
    assert out == json.dumps(want, indent=1) + '\n'
    assert stubbed['init'] == [] and _FakeFleet.made == []


def test_main_refuses_a_bad_file_with_one_line(tmp_path, stubbed, capsys):
    path = _write(tmp_path / 'fleet.yaml', 'sensors: 3\n')
    assert fleet_mod.main(['--sensors', str(path)]) == 2
    assert capsys.readouterr().err == f'fleet: fleet file {path}: needs a "sensors:" list\n'
    assert stubbed['init'] == []
    with pytest.raises(SystemExit) as exc:
        fleet_mod.main([])                       # --sensors is required
    assert exc.value.code == 2


def test_the_parser_by_its_words():
    parser = build_parser()
    assert parser.prog == 'fleet'
    assert parser.description == ('Many calibrators (and ZSTAR drivers) in one process, one '
                                  'namespace each, from one YAML file (docs/fleet.md).')
    acts = {a.dest: a for a in parser._actions}
    s, c = acts['sensors'], acts['check']
    assert (s.option_strings, s.required, s.metavar, s.help) == (
        ['--sensors'], True, 'FLEET.yaml',
        'the fleet file: the sensors, their namespaces and parameters')
    assert (c.option_strings, c.default, c.help) == (
        ['--check'], False, "check the file and print each node's parameters; start nothing")
    assert parser.parse_args(['--sensors', 'f', '--check']).check is True
    assert parser.parse_args(['--sensors', 'f']).check is False


# -- the file: precedence and refusals by exact value -----------------------------------------
def test_state_file_precedence_sensor_over_fleet_file_over_state_dir(tmp_path):
    _write(tmp_path / 'p.yaml', '/**:\n  ros__parameters: {state_file: /from/params.json}\n')
    text = ('fleet:\n  state_dir: states\n  calibrator: {params_file: p.yaml}\nsensors:\n'
            '  - {namespace: a}\n'
            '  - {namespace: b, calibrator: {parameters: {state_file: /own.json}}}\n')
    state_dir, (a, b) = load_fleet(_write(tmp_path / 'f.yaml', text))
    assert state_dir == tmp_path / 'states'
    assert a.calibrator['state_file'] == '/from/params.json'
    assert b.calibrator['state_file'] == '/own.json'
    text = ('fleet: {state_dir: states}\nsensors:\n  - {namespace: x/y}\n'
            '  - {namespace: b, calibrator: {parameters: {state_file: ""}}}\n')
    _, (a, b) = load_fleet(_write(tmp_path / 'g.yaml', text))
    assert a.calibrator == {'state_file': str(tmp_path / 'states' /
                                              'x_y_accel_calibrator_state.json')}
    # an empty state_file is no choice: the state_dir default fills it
    assert b.calibrator == {'state_file': str(tmp_path / 'states' /
                                              'b_accel_calibrator_state.json')}
    _, (a,) = load_fleet(_write(tmp_path / 'h.yaml', 'fleet: {state_dir: ""}\nsensors:\n'
                                '  - {namespace: a}\n'))
    assert a.calibrator == {}


def test_two_sensors_on_one_state_file_are_refused_by_name(tmp_path):
    text = ('sensors:\n  - {namespace: a, calibrator: {parameters: {state_file: /s.json}}}\n'
            '  - {namespace: b, calibrator: {parameters: {state_file: /s.json}}}\n')
    with pytest.raises(FleetConfigError) as exc:
        load_fleet(_write(tmp_path / 'f.yaml', text))
    assert str(exc.value) == "sensor /b: state_file /s.json is also /a's"
    # without any state_file each calibrator keeps its own default: no clash
    _, sensors = load_fleet(_write(tmp_path / 'g.yaml', 'sensors:\n  - {namespace: a}\n'
                                   '  - {namespace: b}\n'))
    assert [s.calibrator for s in sensors] == [{}, {}]


def test_params_files_are_found_relative_to_the_fleet_file_or_home(tmp_path, monkeypatch):
    home = tmp_path / 'home'
    (home / 'cfg').mkdir(parents=True)
    (tmp_path / 'sub').mkdir()
    monkeypatch.setenv('HOME', str(home))
    _write(home / 'cfg' / 'd.yaml', '/**:\n  ros__parameters: {port: /dev/home}\n')
    _write(tmp_path / 'sub' / 'c.yaml', '/**/accel_calibrator:\n  ros__parameters:\n'
           '    nest: {a: 1}\n')
    text = ('fleet:\n  driver: {params_file: ~/cfg/d.yaml}\nsensors:\n'
            '  - namespace: a\n    calibrator: {params_file: c.yaml, parameters: {x: {y: 2}}}\n'
            '    driver: {params_file: "", parameters: {}}\n')
    _, (a,) = load_fleet(_write(tmp_path / 'sub' / 'f.yaml', text))
    assert a.calibrator == {'nest.a': 1, 'x.y': 2}
    assert a.driver == {'port': '/dev/home'}
    with pytest.raises(FleetConfigError) as exc:
        load_fleet(_write(tmp_path / 'g.yaml', 'sensors:\n  - namespace: a\n'
                          '    calibrator: {params_file: c.yaml}\n'))
    assert str(exc.value).startswith(f'params file {tmp_path / "c.yaml"}: ')


def test_fleet_level_driver_parameters_reach_only_sensors_with_a_driver(tmp_path):
    text = ('fleet:\n  calibrator: {parameters: {w: 1}}\n  driver: {parameters: {p: 1}}\n'
            'sensors:\n  - {namespace: a, driver: {}}\n  - {namespace: b}\n'
            '  - {namespace: c, driver: {parameters: {p: 2}}, calibrator: {parameters: {w: 3}}}\n')
    _, (a, b, c) = load_fleet(_write(tmp_path / 'f.yaml', text))
    assert (a.driver, b.driver, c.driver) == ({'p': 1}, None, {'p': 2})
    assert (a.calibrator, b.calibrator, c.calibrator) == ({'w': 1}, {'w': 1}, {'w': 3})
    text = 'fleet:\nsensors:\n  - {namespace: a, enabled: 0}\n'
    _, (a,) = load_fleet(_write(tmp_path / 'g.yaml', text))   # only false leaves it out
    assert a.namespace == '/a'


@pytest.mark.parametrize('text,message', [
    ('sensors: [3]\n', 'sensors[0]: expected a mapping with a namespace'),
    ('sensors:\n  - {namespace: a}\n  - {namespace: b, z: 1, y: 2}\n',
     'sensors[1]: unknown key(s) y, z (allowed: calibrator, driver, enabled, namespace)'),
    ('sensors:\n  - {namespace: a, calibrator: {b: 1, a: 2}}\n',
     'sensor /a: calibrator: unknown key(s) a, b (allowed: parameters, params_file)'),
    ('sensors:\n  - {namespace: a, driver: 3}\n',
     'sensor /a: driver: expected a mapping with params_file and/or parameters'),
    ('fleet: {driver: {parameters: [1]}}\nsensors:\n  - {namespace: a, driver: {}}\n',
     'fleet.driver.parameters: expected a mapping of name: value'),
    ('fleet: {calibrator: 3}\nsensors:\n  - {namespace: a}\n',
     'fleet.calibrator: expected a mapping with params_file and/or parameters'),
    ('fleet: {x: 1}\nsensors:\n  - {namespace: a}\n',
     'fleet: allowed keys are calibrator, driver, state_dir'),
    ('sensors:\n  - {namespace: a}\nb: 1\na: 2\n', 'fleet file {path}: unknown key(s) a, b'),
    ('sensors:\n  - {namespace: a}\n  - {namespace: a/}\n',
     'sensor /a: listed twice (each sensor its own namespace)'),
    ('[1]\n', 'fleet file {path}: needs a "sensors:" list'),
    ('sensors:\n  - {namespace: a, enabled: false}\n', 'fleet file {path}: no sensor enabled'),
])
def test_fleet_file_refusals_by_their_whole_message(tmp_path, text, message):
    path = _write(tmp_path / 'f.yaml', text)
    with pytest.raises(FleetConfigError) as exc:
        load_fleet(path)
    assert str(exc.value) == message.format(path=path)


def test_an_unreadable_fleet_file_is_refused(tmp_path):
    with pytest.raises(FleetConfigError) as exc:
        load_fleet(tmp_path / 'absent.yaml')
    assert str(exc.value).startswith(f'fleet file {tmp_path / "absent.yaml"}: ')
    with pytest.raises(FleetConfigError) as exc:
        load_fleet(_write(tmp_path / 'bad.yaml', 'a: [1\n'))
    assert str(exc.value).startswith(f'fleet file {tmp_path / "bad.yaml"}: ')


def test_params_file_refusals_and_the_sections_read(tmp_path):
    fqn = '/w/a/accel_calibrator'
    for text, message in (('3\n', 'not a ROS 2 params file'),
                          ('/**: {other: 1}\n', "section '/**' has no ros__parameters mapping"),
                          ('accel_calibrator: 3\n',
                           "section 'accel_calibrator' has no ros__parameters mapping"),
                          ('/**: {ros__parameters: 3}\n',
                           "section '/**' has no ros__parameters mapping")):
        path = _write(tmp_path / 'p.yaml', text)
        with pytest.raises(FleetConfigError) as exc:
            params_from_file(path, fqn)
        assert str(exc.value) == f'params file {path}: {message}'
    path = _write(tmp_path / 'q.yaml', '/**/zstar_driver:\n  ros__parameters: {a: 1}\n'
                  'other:\n  ros__parameters: {b: 2}\n/**: null\n')
    assert params_from_file(path, fqn) == {}
    assert params_from_file(path, '/w/a/zstar_driver') == {'a': 1}


def test_command_line_rules_in_order_with_the_node_they_name():
    assert command_line_params(['--ros-args', '--params-file', 'a.yaml', '-p', 'x:=1']) == [
        ('file', 'a.yaml'), ('param', None, 'x', 1)]
    assert command_line_params(['--ros-args', '-p', 'n:x:=a:=b', '-p', 'ns/n:y:=[1]']) == [
        ('param', 'n', 'x', 'a:=b'), ('param', 'ns/n', 'y', [1])]
    assert command_line_params(['f', '--ros-args', '--params-file', '-p', 'x:=1']) == [
        ('file', '-p')]
    assert command_line_params(['f', '--ros-args', '-p', 'x', '-p', 'y:=1']) == [
        ('param', None, 'y', 1)]
    assert command_line_params(['f', '--params-file', 'a.yaml', '-p', 'x:=1']) == []
    assert command_line_params(['f', '--ros-args', '-p', 'x:=1', '--', '--ros-args',
                                '--params-file', 'b.yaml']) == [('param', None, 'x', 1),
                                                                ('file', 'b.yaml')]


def test_command_line_matches_a_node_by_name_or_full_name_only(tmp_path):
    specs = [SensorSpec('/w/a', {}, {}), SensorSpec('/w/b', {})]
    apply_command_line(specs, ['f', '--ros-args', '-p', 'accel_calibrator:k:=1',
                               '-p', '/w/a/zstar_driver:p:=2', '-p', 'w/b/accel_calibrator:q:=3',
                               '-p', 'w/a:r:=4', '-p', '/w/a/accel_calibrator/x:s:=5',
                               '-p', 'a/accel_calibrator:t:=6'])
    assert specs[0].calibrator == {'k': 1}
    assert specs[0].driver == {'p': 2}
    assert specs[1].calibrator == {'k': 1, 'q': 3} and specs[1].driver is None
    p = _write(tmp_path / 'p.yaml', '/w/b/accel_calibrator:\n  ros__parameters: {k: 9}\n'
               'zstar_driver:\n  ros__parameters: {d: 1}\n')
    apply_command_line(specs, ['f', '--ros-args', '--params-file', str(p), '-p', 'k:=0'])
    assert specs[0].calibrator == {'k': 0} and specs[1].calibrator == {'k': 0, 'q': 3}
    assert specs[0].driver == {'p': 2, 'd': 1, 'k': 0}
    assert apply_command_line(specs, []) is specs


def test_a_full_name_and_its_form_without_the_slash_both_reach_the_node():
    spec = SensorSpec('/w/a', {})
    apply_command_line([spec], ['f', '--ros-args', '-p', '/w/a/accel_calibrator:a:=1',
                                '-p', 'w/a/accel_calibrator:b:=2'])
    assert spec.calibrator == {'a': 1, 'b': 2}
    assert Path(spec.calibrator_fqn).name == 'accel_calibrator'


# -- make mutate's survivors of the first run -------------------------------------------------
@pytest.fixture
def bounded():
    """Fail (not hang) a call that loops: SIGALRM after half a second of wall time."""
    def alarm(signum, frame):
        raise TimeoutError('looped')
    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, 0.5)
    yield
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, previous)


def test_command_line_parsing_ends_for_every_rule_kind(bounded):
    argv = ['f', '--ros-args', '--params-file', 'a.yaml', '-p', 'x:=1', '-p', 'noassign',
            'stray', '--', 'tail']
    assert command_line_params(argv) == [('file', 'a.yaml'), ('param', None, 'x', 1)]


def test_a_refused_sensor_is_logged_with_its_reason(nodes, capfd):
    nodes.refuse = {'/s0': {'calibrator': StateError('state locked')},
                    '/s1': {'calibrator': ValueError('bad window')}}
    Fleet(_specs(3))
    err = capfd.readouterr().err
    assert '[fleet]: sensor /s0 not started: state: state locked' in err
    assert '[fleet]: sensor /s1 not started: bad parameters: bad window' in err
    assert '[fleet]: fleet: 1 calibrators, 0 drivers; 2 sensors not started' in err


def test_the_diagnostics_stamp_is_the_first_calibrators_clock(nodes, monkeypatch):
    fleet = Fleet(_specs(2))
    for k, node in enumerate(fleet.calibrators.values()):
        node.get_clock = (lambda k: lambda: type('C', (), {'now': lambda self: type(
            'N', (), {'seconds_nanoseconds': lambda self: (100 + k, 7 + k)})()})())(k)
    ticks = iter([1.0, 1.5, 10.0, 10.25])
    monkeypatch.setattr(fleet_mod.time, 'thread_time', lambda: next(ticks, 99.0))
    fleet.publish_diagnostics()
    assert fleet.diagnostics_cpu_s == 0.5
    fleet.publish_diagnostics()
    assert fleet.diagnostics_cpu_s == 0.75
    (array, _) = _arrays(fleet.calibrators['/s0'].pubs[0])
    assert (array.header.stamp.sec, array.header.stamp.nanosec) == (100, 7)


def test_names_starting_with_x_keep_their_sections_and_state_files(tmp_path):
    _write(tmp_path / 'p.yaml', 'Xray/Xb/accel_calibrator:\n  ros__parameters: {k: 1}\n')
    text = ('fleet: {state_dir: s}\nsensors:\n'
            '  - {namespace: Xray/Xb, calibrator: {params_file: p.yaml}}\n')
    _, (a,) = load_fleet(_write(tmp_path / 'f.yaml', text))
    assert a.calibrator == {'k': 1, 'state_file': str(tmp_path / 's' /
                                                      'Xray_Xb_accel_calibrator_state.json')}


def test_driver_params_files_are_relative_to_the_fleet_file(tmp_path):
    (tmp_path / 'sub').mkdir()
    _write(tmp_path / 'sub' / 'fd.yaml', '/**:\n  ros__parameters: {port: /dev/f, a: 1}\n')
    _write(tmp_path / 'sub' / 'sd.yaml', 'w/zstar_driver:\n  ros__parameters: {port: /dev/s}\n'
           'w/accel_calibrator:\n  ros__parameters: {port: /dev/wrong}\n')
    text = ('fleet:\n  driver: {params_file: fd.yaml}\nsensors:\n'
            '  - {namespace: w, driver: {params_file: sd.yaml}}\n')
    _, (w,) = load_fleet(_write(tmp_path / 'sub' / 'f.yaml', text))
    assert w.driver == {'port': '/dev/s', 'a': 1}
