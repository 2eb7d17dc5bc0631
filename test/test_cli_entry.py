"""The ``accel-selfcal`` entry point: --version, lazy subcommands, node commands, --json.

The offline subcommands must work where the ROS 2 Python packages are not installed:
checked in a child process in which every ROS module is made unimportable.
"""
import json
import subprocess
import sys

import pytest

from accel_selfcal import __version__, cli

#: Run the CLI with rclpy and the message packages unimportable (None in sys.modules).
NO_ROS = ('import sys\n'
          'for m in {mods!r}: sys.modules[m] = None\n'
          'from accel_selfcal.cli import main\n'
          'sys.exit(main(sys.argv[1:]))\n')


#: ... and several command lines in turn in one such child: [exit code, stdout, stderr] each.
NO_ROS_RUNS = ('import contextlib, io, json, sys\n'
               'for m in {mods!r}: sys.modules[m] = None\n'
               'from accel_selfcal.cli import main\n'
               'runs = []\n'
               'for argv in json.loads(sys.argv[1]):\n'
               '    out, err = io.StringIO(), io.StringIO()\n'
               '    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):\n'
               '        try:\n'
               '            code = main(argv)\n'
               '        except SystemExit as exc:\n'
               '            code = exc.code\n'
               '    runs.append([code, out.getvalue(), err.getvalue()])\n'
               'print(json.dumps(runs))\n')


def _no_ros(*argv, cwd=None):
    code = NO_ROS.format(mods=cli.ROS_MODULES + ('ament_index_python',))
    return subprocess.run([sys.executable, '-c', code, *argv], capture_output=True,
                          text=True, timeout=120, cwd=cwd)


def _no_ros_runs(*argvs, cwd=None):
    """Run each argv in turn in one child without ROS; return [(code, stdout, stderr)]."""
    code = NO_ROS_RUNS.format(mods=cli.ROS_MODULES + ('ament_index_python',))
    proc = subprocess.run([sys.executable, '-c', code, json.dumps(argvs)],
                          capture_output=True, text=True, timeout=120, cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    return [tuple(run) for run in json.loads(proc.stdout)]


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(['--version'])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f'accel-selfcal {__version__} (')


def test_top_level_help_imports_no_subcommand():
    code = ('import sys\nfrom accel_selfcal import cli\n'
            'try:\n    cli.main(["--help"])\nexcept SystemExit:\n    pass\n'
            'print("LOADED", sorted(m for m in sys.modules if m.startswith("accel_selfcal.")))\n'
            'print("RCLPY", "rclpy" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60).stdout
    assert 'RCLPY False' in out
    loaded = out.split('LOADED', 1)[1]
    assert 'accel_selfcal.tools' not in loaded
    for name in list(cli.SUBCOMMANDS) + list(cli.NODES):
        assert f'    {name}' in out or name in out


def test_offline_subcommands_without_ros(tmp_path):
    # the four in one child without ROS (one interpreter's start, not four)
    bag = tmp_path / 'sim'
    sim, gravity, paper, evaluate = _no_ros_runs(
        ['simulate', 'showcase', '--out', str(bag), '--duration', '120'],
        ['calibrate', str(bag), '--method', 'gravity', '--json'],
        ['calibrate', str(bag), '--method', 'gietzelt2008', '--json'],
        ['evaluate', str(bag), '--methods', 'gravity', '--json'], cwd=tmp_path)
    assert sim[0] == 0, sim[2]
    assert gravity[0] == 0, gravity[2]
    assert json.loads(gravity[1])['method'] == 'gravity'
    # the paper's method on 2 minutes: an implausible map (exit 3, the reason), not a crash
    assert paper[0] == 3, paper[2]
    assert json.loads(paper[1])['exit_code'] == 3 and 'implausible' in paper[2]
    assert evaluate[0] == 0, evaluate[2]
    assert json.loads(evaluate[1])['samples'] > 0


@pytest.mark.parametrize('command, args', [('driver', ['--help']), ('calibrator', []),
                                           ('fleet', ['--help']), ('fleet', []),
                                           ('record', ['--help']),
                                           ('demo', ['--duration', '5'])])
def test_ros_subcommands_without_ros_say_what_to_install(command, args):
    proc = _no_ros(command, *args)
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith(f'accel-selfcal {command}: needs the ROS 2 Jazzy Python packages')
    assert 'Traceback' not in proc.stderr


@pytest.mark.parametrize('command, exe', [('driver', 'zstar_driver'),
                                          ('calibrator', 'calibrator')])
def test_node_subcommands_are_the_ros2_run_executables(command, exe, capsys):
    assert cli.main([command, '--help']) == 0
    assert capsys.readouterr().out.startswith(f'usage: ros2 run accel_selfcal {exe} ')


def test_emulator_subcommand_help(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(['emulator', '--help'])
    assert exc.value.code == 0
    assert '--scenario' in capsys.readouterr().out


def test_fleet_subcommand_is_the_fleet_executable(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(['fleet', '--help'])
    assert exc.value.code == 0
    assert '--sensors' in capsys.readouterr().out
    assert 'fleet' in cli.build_parser(None).format_help()


def test_usage_error_shows_usage_then_one_reason(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(['calibrate', 'x', '--method', 'magic'])
    assert exc.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines[0].startswith('usage: accel-selfcal calibrate')
    assert lines[-1].startswith('accel-selfcal calibrate: error: argument --method')
    assert captured.out == ''


@pytest.mark.parametrize('argv', [['calibrate', 'x', '--method', 'magic', '--json'],
                                  ['evaluate', '--json'],
                                  ['nosuch', '--json']])
def test_json_usage_error_is_one_object(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    captured = capsys.readouterr()
    failure = json.loads(captured.out)
    assert failure['exit_code'] == 2
    assert failure['error'] == captured.err.strip().splitlines()[-1]


def test_json_unreadable_input_is_one_object(tmp_path, capsys):
    assert cli.main(['calibrate', str(tmp_path / 'none'), '--method', 'gravity',
                     '--json']) == 2
    captured = capsys.readouterr()
    failure = json.loads(captured.out)
    assert failure == {'error': captured.err.strip(), 'exit_code': 2, 'command': 'calibrate'}
