"""Every executable answers --help at once, without a device and without starting rclpy."""
import pytest

from accel_selfcal import cli
from accel_selfcal.ros import calibrator_node, driver_node
from accel_selfcal.zstar import emulator


@pytest.mark.parametrize('main, expected', [
    (driver_node.main, ['port', 'rate_hz', 'g_range', 'read-only']),
    (calibrator_node.main, ['window_size', 'threshold', 'output_units', 'state_file']),
])
def test_node_help_lists_parameters(main, expected, capsys):
    assert main(['--help']) == 0
    out = capsys.readouterr().out
    assert out.startswith('usage: ros2 run accel_selfcal ')
    for word in expected:
        assert word in out


def test_help_after_ros_args_is_not_ours():
    from accel_selfcal.ros.params import wants_help
    assert wants_help(['--help'])
    assert not wants_help(['--ros-args', '-p', 'x:=--help'])


@pytest.mark.parametrize('main', [emulator.main, cli.main])
def test_argparse_executables_help(main, capsys):
    with pytest.raises(SystemExit) as exc:
        main(['--help'])
    assert exc.value.code == 0
    assert 'usage:' in capsys.readouterr().out


@pytest.mark.parametrize('setting', ['g_range:=2', 'rate_hz:=5000.0', 'g_range:=3.0'])
def test_driver_refuses_a_bad_parameter_with_exit_2(setting, capsys):
    code = driver_node.main(['--ros-args', '-p', 'port:=loop://', '-p', setting])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith('zstar_driver: ')
