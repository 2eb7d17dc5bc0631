"""Which configuration source wins, for every pair of them (issue 30).

For one calibrator of a fleet, later wins: the fleet's params file, the fleet's
``parameters``, the sensor's params file, the sensor's ``parameters``, then the command
line (docs/fleet.md); a sensor's explicit ``state_file`` beats the fleet's ``state_dir``
default, which beats the calibrator's own default. Every level below sets the same
parameter to its own value, so each assertion names the one level that must win.
"""
from pathlib import Path

import pytest

from accel_selfcal.ros.fleet import (apply_command_line, FleetConfigError, load_fleet)


def _write(path, text):
    path.write_text(text)
    return path


def _params(path, **values):
    body = ''.join(f'    {k}: {v}\n' for k, v in values.items())
    return _write(path, f'/**:\n  ros__parameters:\n{body}')


LEVELS = ('fleet_file', 'fleet_params', 'sensor_file', 'sensor_params')


def _fleet(tmp_path, present):
    """A fleet file whose levels in ``present`` each set window_size to their own value."""
    value = {name: 10 + k for k, name in enumerate(LEVELS)}
    _params(tmp_path / 'fleet_p.yaml', window_size=value['fleet_file'], threshold=1.1)
    _params(tmp_path / 'sensor_p.yaml', window_size=value['sensor_file'])

    def section(file_level, params_level, params_file):
        parts = []
        if file_level in present:
            parts.append(f'params_file: {params_file}')
        if params_level in present:
            parts.append(f'parameters: {{window_size: {value[params_level]}}}')
        return '{' + ', '.join(parts) + '}'
    text = ('fleet:\n  calibrator: ' + section('fleet_file', 'fleet_params', 'fleet_p.yaml')
            + '\nsensors:\n  - namespace: w/a\n    calibrator: '
            + section('sensor_file', 'sensor_params', 'sensor_p.yaml') + '\n')
    return _write(tmp_path / 'fleet.yaml', text), value


@pytest.mark.parametrize('present', [LEVELS[:k] for k in range(1, 5)]
                         + [('fleet_file', 'sensor_file'), ('fleet_params', 'sensor_file'),
                            ('fleet_file', 'sensor_params'), ('fleet_params',
                                                              'sensor_params')])
def test_the_latest_level_of_a_fleet_file_wins(tmp_path, present):
    path, value = _fleet(tmp_path, present)
    _, (spec,) = load_fleet(path)
    last = max(present, key=LEVELS.index)
    assert spec.calibrator['window_size'] == value[last], (present, spec.calibrator)
    if 'fleet_file' in present:   # a key only the fleet's file sets survives the others
        assert spec.calibrator['threshold'] == 1.1


def test_the_command_line_beats_every_level_of_the_file(tmp_path):
    path, _ = _fleet(tmp_path, LEVELS)
    _, sensors = load_fleet(path)
    (spec,) = apply_command_line(sensors, ['fleet', '--ros-args', '-p', 'window_size:=99'])
    assert spec.calibrator['window_size'] == 99
    (spec,) = apply_command_line(load_fleet(path)[1], [
        'fleet', '--ros-args', '-p', '/w/a/accel_calibrator:window_size:=77',
        '-p', '/w/other/accel_calibrator:window_size:=55'])
    assert spec.calibrator['window_size'] == 77


def test_a_sensors_own_state_file_beats_the_fleets_state_dir(tmp_path):
    text = ('fleet:\n  state_dir: states\nsensors:\n'
            '  - namespace: w/own\n    calibrator: {parameters: {state_file: /tmp/x/own.json}}\n'
            '  - namespace: w/dflt\n')
    state_dir, (own, dflt) = load_fleet(_write(tmp_path / 'f.yaml', text))
    assert state_dir == tmp_path / 'states'
    assert own.calibrator['state_file'] == '/tmp/x/own.json'
    assert Path(dflt.calibrator['state_file']) == tmp_path / 'states' / \
        'w_dflt_accel_calibrator_state.json'


def test_a_state_file_from_the_sensors_params_file_beats_the_state_dir(tmp_path):
    _params(tmp_path / 'p.yaml', state_file='/tmp/y/from_file.json')
    text = ('fleet:\n  state_dir: /tmp/dir\nsensors:\n'
            '  - namespace: w/a\n    calibrator: {params_file: p.yaml}\n')
    _, (spec,) = load_fleet(_write(tmp_path / 'f.yaml', text))
    assert spec.calibrator['state_file'] == '/tmp/y/from_file.json'


def test_without_state_dir_or_state_file_the_calibrator_keeps_its_own_default(tmp_path):
    _, (spec,) = load_fleet(_write(tmp_path / 'f.yaml', 'sensors:\n  - namespace: w/a\n'))
    assert 'state_file' not in spec.calibrator   # the node's default_state_path applies


def test_two_sensors_given_one_state_file_are_refused(tmp_path):
    text = ('sensors:\n'
            '  - namespace: w/a\n    calibrator: {parameters: {state_file: /tmp/s.json}}\n'
            '  - namespace: w/b\n    calibrator: {parameters: {state_file: /tmp/s.json}}\n')
    with pytest.raises(FleetConfigError, match='also /w/a'):
        load_fleet(_write(tmp_path / 'f.yaml', text))


@pytest.mark.ros
def test_node_command_line_beats_params_file_beats_defaults(ros_context, tmp_path):
    """For a calibrator alone: ``-p`` over ``--params-file`` over the declared default."""
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    params = _params(tmp_path / 'p.yaml', window_size=33, threshold=1.7,
                     state_file=f"'{tmp_path / 's.json'}'")
    node = CalibratorNode(context=ros_context, diagnostics_timer=False, cli_args=[
        '--ros-args', '--params-file', str(params), '-p', 'window_size:=44'])
    try:
        from accel_selfcal.ros.calibrator_node import parameter_specs
        default = {spec.name: spec.default for spec in parameter_specs()}['warmup_windows']
        got = {n: node.get_parameter(n).value
               for n in ('window_size', 'threshold', 'warmup_windows', 'state_file')}
        assert got == {'window_size': 44, 'threshold': 1.7, 'warmup_windows': default,
                       'state_file': str(tmp_path / 's.json')}, got
    finally:
        node.destroy_node()


# -- the pieces the precedence is made of -----------------------------------------------------
def test_namespaces_are_normalised_or_refused():
    from accel_selfcal.ros.fleet import normalize_namespace
    assert normalize_namespace('ward3/bed1') == '/ward3/bed1'
    assert normalize_namespace(' //ward3//bed_1/ ') == '/ward3/bed_1'
    assert normalize_namespace('a') == '/a'
    for bad, match in (('', 'needs a namespace'), (None, 'needs a namespace'),
                       ('/', 'needs a namespace'), ('ward/3bed', "'3bed' is not a valid"),
                       ('ward/be-d', "'be-d' is not a valid"), ('_x', "'_x' is not")):
        with pytest.raises(FleetConfigError, match=match):
            normalize_namespace(bad)


def test_params_file_sections_in_order_and_nested_names(tmp_path):
    from accel_selfcal.ros.fleet import params_from_file
    path = _write(tmp_path / 'p.yaml', '\n'.join([
        '/**:', '  ros__parameters: {a: 1, b: 1, c: 1, d: 1, e: 1, f: 1, n: {x: 1, y: {z: 2}}}',
        '/**/accel_calibrator:', '  ros__parameters: {b: 2, c: 2, d: 2, e: 2, f: 2}',
        'accel_calibrator:', '  ros__parameters: {c: 3, d: 3, e: 3, f: 3}',
        '/accel_calibrator:', '  ros__parameters: {d: 4, e: 4, f: 4}',
        'w/a/accel_calibrator:', '  ros__parameters: {e: 5, f: 5}',
        '/w/a/accel_calibrator:', '  ros__parameters: {f: 6}',
        '/w/b/accel_calibrator:', '  ros__parameters: {a: 99}', '']))
    got = params_from_file(path, '/w/a/accel_calibrator')
    assert got == {'a': 1, 'b': 2, 'c': 3, 'd': 4, 'e': 5, 'f': 6, 'n.x': 1, 'n.y.z': 2}
    assert params_from_file(path, '/w/b/accel_calibrator')['a'] == 99
    for text, match in (('- 1\n', 'not a ROS 2 params file'), ('/**: 3\n', 'no ros__parameters'),
                        ('/**:\n  other: {}\n', 'no ros__parameters'), (': :\n', 'params file')):
        with pytest.raises(FleetConfigError, match=match):
            params_from_file(_write(tmp_path / 'bad.yaml', text), '/w/a/accel_calibrator')
    with pytest.raises(FleetConfigError, match='params file'):
        params_from_file(tmp_path / 'absent.yaml', '/w/a/accel_calibrator')


def test_command_line_rules_parsed_in_order(tmp_path):
    from accel_selfcal.ros.fleet import command_line_params
    argv = ['fleet', '-p', 'outside:=1', '--ros-args', '-p', 'a:=2', '--param', 'b:=[1, 2]',
            '-p', 'noassign', '--params-file', 'f.yaml', '-p', '/w/x/accel_calibrator:c:=x',
            '-p', 'd:=: bad', '--', '-p', 'after:=3', '--ros-args', '-p', 'e:=true', '-p']
    assert command_line_params(argv) == [
        ('param', None, 'a', 2), ('param', None, 'b', [1, 2]), ('file', 'f.yaml'),
        ('param', '/w/x/accel_calibrator', 'c', 'x'), ('param', None, 'd', ': bad'),
        ('param', None, 'e', True)]


def test_command_line_reaches_drivers_and_files_by_node_name(tmp_path):
    from accel_selfcal.ros.fleet import SensorSpec
    _params(tmp_path / 'cl.yaml', threshold=2.5)
    spec = SensorSpec('/w/a', {'threshold': 1.0}, {'port': '/dev/a'})
    other = SensorSpec('/w/b', {'threshold': 1.0})
    apply_command_line([spec, other], [
        'fleet', '--ros-args', '--params-file', str(tmp_path / 'cl.yaml'),
        '-p', 'zstar_driver:port:=/dev/z', '-p', 'w/b/accel_calibrator:window_size:=9'])
    assert spec.calibrator == {'threshold': 2.5}
    assert spec.driver == {'port': '/dev/z', 'threshold': 2.5}
    assert other.calibrator == {'threshold': 2.5, 'window_size': 9} and other.driver is None
    assert (spec.calibrator_fqn, spec.driver_fqn) == ('/w/a/accel_calibrator',
                                                      '/w/a/zstar_driver')


@pytest.mark.parametrize('text,match', [
    ('sensors: []\n', 'no sensor enabled'),
    ('sensors:\n  - {namespace: a, enabled: false}\n', 'no sensor enabled'),
    ('sensors: 3\n', 'needs a "sensors:" list'),
    ('other: 1\nsensors:\n  - namespace: a\n', 'unknown key'),
    ('fleet: {bad: 1}\nsensors:\n  - namespace: a\n', 'fleet: allowed keys'),
    ('fleet: 3\nsensors:\n  - namespace: a\n', 'fleet: allowed keys'),
    ('sensors:\n  - 3\n', r'sensors\[0\]: expected a mapping'),
    ('sensors:\n  - {namespace: a, speed: 1}\n', r'sensors\[0\]: unknown key\(s\) speed'),
    ('sensors:\n  - {namespace: a}\n  - {namespace: /a/}\n', 'listed twice'),
    ('sensors:\n  - {namespace: a, calibrator: 3}\n', 'expected a mapping with params_file'),
    ('sensors:\n  - {namespace: a, calibrator: {x: 1}}\n', r'unknown key\(s\) x'),
    ('sensors:\n  - {namespace: a, calibrator: {parameters: 3}}\n', 'expected a mapping of'),
])
def test_fleet_files_refused_with_the_key_named(tmp_path, text, match):
    with pytest.raises(FleetConfigError, match=match):
        load_fleet(_write(tmp_path / 'f.yaml', text))


def test_enabled_false_leaves_a_sensor_out_and_state_dir_is_expanded(tmp_path, monkeypatch):
    monkeypatch.setenv('HOME', str(tmp_path / 'home'))
    text = ('fleet: {state_dir: ~/states}\nsensors:\n  - {namespace: a, enabled: false}\n'
            '  - {namespace: b, enabled: true}\n  - {namespace: c/d}\n')
    state_dir, sensors = load_fleet(_write(tmp_path / 'f.yaml', text))
    assert state_dir == tmp_path / 'home' / 'states'
    assert [s.namespace for s in sensors] == ['/b', '/c/d']
    assert Path(sensors[1].calibrator['state_file']).name == 'c_d_accel_calibrator_state.json'
    text = 'fleet: {state_dir: /abs/dir}\nsensors:\n  - {namespace: a}\n'
    state_dir, _ = load_fleet(_write(tmp_path / 'g.yaml', text))
    assert state_dir == Path('/abs/dir')
    text = ('fleet: {driver: {parameters: {port: /dev/a, g: 1}}}\nsensors:\n'
            '  - {namespace: a, driver: {parameters: {g: 2}}}\n  - {namespace: b}\n')
    _, (a, b) = load_fleet(_write(tmp_path / 'h.yaml', text))
    assert a.driver == {'port': '/dev/a', 'g': 2} and b.driver is None


def test_command_line_edges():
    from accel_selfcal.ros.fleet import command_line_params, SensorSpec
    assert command_line_params(['--ros-args', '-p', 'a:=1']) == [('param', None, 'a', 1)]
    assert command_line_params(['x', '--ros-args', '--params-file']) == []
    assert command_line_params(['x', '--ros-args', '--params-file', 'f.yaml']) == [
        ('file', 'f.yaml')]
    assert command_line_params(['x', '--ros-args', '-p']) == []
    assert command_line_params(['x', '--ros-args', '-p', 'b:=2', '--', '--params-file',
                                'g.yaml']) == [('param', None, 'b', 2)]
    spec = SensorSpec('/Xray/a', {})
    apply_command_line([spec], ['x', '--ros-args', '-p', 'Xray/a/accel_calibrator:k:=1'])
    assert spec.calibrator == {'k': 1}


def test_fleet_check_prints_each_nodes_final_parameters(tmp_path, capsys):
    import json
    from accel_selfcal.ros.fleet import main
    path, value = _fleet(tmp_path, LEVELS)
    assert main(['--sensors', str(path), '--check', '--ros-args', '-p', 'threshold:=2.5']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out == {'/w/a': {'calibrator': {'window_size': value['sensor_params'],
                                           'threshold': 2.5}, 'driver': None}}
    assert main(['--sensors', str(tmp_path / 'absent.yaml'), '--check']) == 2
    err = capsys.readouterr().err
    assert err.startswith('fleet: fleet file ') and err.count('\n') == 1
