"""The launch file parses and names executables and params files that exist.

There is no ``launch`` package in the pip route, so this reads the file's syntax tree
instead of importing it (test_launch_run.py runs it where launch is installed).
"""
import ast
import configparser
import pathlib
import re

REPO = pathlib.Path(__file__).resolve().parents[1]
LAUNCH = REPO / 'launch' / 'accel_selfcal.launch.py'


def _constants():
    tree = ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))
    out = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    out[target.id] = node.value.value
    return tree, out


def _console_scripts():
    text = (REPO / 'setup.py').read_text()
    return set(re.findall(r"'([\w\-]+) = accel_selfcal[\w.]*:main'", text))


def test_launch_file_parses_and_defines_generate():
    tree, _ = _constants()
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in names


def test_launch_names_existing_executables_and_params():
    _, const = _constants()
    scripts = _console_scripts()
    assert const['PACKAGE'] == 'accel_selfcal'
    for key in ('DRIVER_EXECUTABLE', 'CALIBRATOR_EXECUTABLE'):
        assert const[key] in scripts, f'{const[key]} is not a console script in setup.py'
    for key in ('DRIVER_PARAMS', 'CALIBRATOR_PARAMS'):
        assert (REPO / 'config' / const[key]).is_file(), f'config/{const[key]} is missing'


def test_setup_cfg_puts_scripts_where_ros2_run_looks():
    cfg = configparser.ConfigParser()
    cfg.read(REPO / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/accel_selfcal'
    assert cfg['install']['install_scripts'] == '$base/lib/accel_selfcal'


def test_package_xml_is_format_3_with_runtime_dependencies():
    import xml.etree.ElementTree as ET
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    deps = {e.text for e in root.iter('exec_depend')}
    for dep in ('rclpy', 'sensor_msgs', 'std_msgs', 'geometry_msgs', 'diagnostic_msgs',
                'std_srvs', 'python3-numpy', 'python3-serial'):
        assert dep in deps, dep
    assert root.find('export/build_type').text == 'ament_python'


def test_launch_declares_the_documented_arguments():
    tree, _ = _constants()
    declared = {call.args[0].value for call in ast.walk(tree)
                if isinstance(call, ast.Call) and getattr(call.func, 'id', '')
                == 'DeclareLaunchArgument'}
    assert declared == {'namespace', 'driver', 'input_topic', 'port', 'output_units',
                        'use_sim_time', 'driver_params_file', 'calibrator_params_file'}
    doc = ast.get_docstring(tree)
    for name in declared:
        assert f'``{name}``' in doc, f'{name} is not documented in the launch file'
