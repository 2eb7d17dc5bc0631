"""The launch file run for real: driver + calibrator in a namespace, and calibrator only.

Needs ``launch`` and ``launch_ros`` (a ROS 2 Jazzy install: there are no pip wheels of
them) and accel_selfcal built and sourced (``ros2 run`` must find its executables through
the ament index); skipped with the reason otherwise. Runs in a sourced workspace as::

    source /opt/ros/jazzy/setup.bash && source install/setup.sh
    python3 -m pytest src/accel_selfcal/test/test_launch_run.py
"""
import os
import pathlib
import threading
import time

import pytest

if not os.environ.get('AMENT_PREFIX_PATH'):
    # no sourced workspace: nothing to launch, and launch, launch_ros and rclpy are not
    # imported into a plain test run at all
    pytest.skip('accel_selfcal is not in the ament index: build it with colcon and source '
                'install/setup.sh (AMENT_PREFIX_PATH is not set)', allow_module_level=True)

REPO = pathlib.Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / 'launch' / 'accel_selfcal.launch.py'

launch = pytest.importorskip(
    'launch', reason='launch is not installed (it comes with ROS 2 Jazzy; no pip wheel)')
if not hasattr(launch, 'LaunchService'):   # the clone's launch/ folder, a namespace package
    pytest.skip('launch is not installed (it comes with ROS 2 Jazzy; no pip wheel)',
                allow_module_level=True)
launch_ros = pytest.importorskip(
    'launch_ros', reason='launch_ros is not installed (it comes with ROS 2 Jazzy; no pip '
                         'wheel: ros-jazzy-launch-ros is not on PyPI)')
rclpy = pytest.importorskip('rclpy')


def _installed():
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        prefix = pathlib.Path(get_package_prefix('accel_selfcal'))
    except (PackageNotFoundError, KeyError, ValueError, OSError):   # OSError: no AMENT_PREFIX_PATH
        return None
    lib = prefix / 'lib' / 'accel_selfcal'
    return lib if (lib / 'calibrator').is_file() else None


pytestmark = [pytest.mark.ros, pytest.mark.pty, pytest.mark.slow,
              pytest.mark.skipif(_installed() is None,
                                 reason='accel_selfcal is not in the ament index: build it '
                                        'with colcon and source install/setup.sh')]

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402

from accel_selfcal.ros.conversions import SENSOR_SUB_QOS  # noqa: E402


def _launched(args, probe):
    """Run the launch file with ``args`` (main thread, as launch requires) while ``probe``
    runs in a thread; shut the launch down when the probe returns; return its result."""
    from launch.actions import IncludeLaunchDescription
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    service = launch.LaunchService()
    # as `ros2 launch accel_selfcal accel_selfcal.launch.py k:=v ...` includes it
    service.include_launch_description(launch.LaunchDescription([IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(LAUNCH_FILE)), launch_arguments=args.items())]))
    result = {}

    def run_probe():
        try:
            result['value'] = probe()
        except BaseException as exc:  # noqa: BLE001  re-raised in the test's thread
            result['error'] = exc
        finally:
            service.shutdown()
    thread = threading.Thread(target=run_probe, daemon=True)
    thread.start()
    service.run(shutdown_when_idle=False)
    thread.join(timeout=30.0)
    if 'error' in result:
        raise result['error']
    return result['value']


def _collect(ctx, topics, until, timeout=60.0, publish=None, sample=(128.0, 128.0, 151.0)):
    node = rclpy.create_node('launch_test_probe', context=ctx)
    got = {t: [] for t in topics}
    for topic, kind in topics.items():
        qos = SENSOR_SUB_QOS if kind is Imu else 50
        node.create_subscription(kind, topic, got[topic].append, qos)
    pub = node.create_publisher(Imu, publish, SENSOR_SUB_QOS) if publish else None
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    i = 0
    while time.monotonic() < deadline and not until(got):
        executor.spin_once(timeout_sec=0.05)
        if pub is not None:
            msg = Imu()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = 'imu_link'
            msg.linear_acceleration.x = sample[0] + (i % 7) * 0.01 * sample[2]
            msg.linear_acceleration.y = sample[1]
            msg.linear_acceleration.z = sample[2]
            pub.publish(msg)
            i += 1
    node.destroy_node()
    return got


def _names(arrays):
    return {s.name for a in arrays for s in a.status}


def test_driver_and_calibrator_in_a_namespace(ros_context, tmp_path):
    from accel_selfcal.zstar.emulator import ZstarEmulator
    stick = ZstarEmulator().start()
    prior = tmp_path / 'prior.yaml'
    prior.write_text('/**:\n  ros__parameters:\n'
                     f'    state_file: {tmp_path / "state.json"}\n'
                     '    prior_offset: [128.4, 126.9, 131.2]\n'
                     '    prior_sensitivity: [23.1, 23.6, 22.9]\n')
    try:
        got = _launched({'namespace': 'lt1', 'port': stick.port_path,
                         'calibrator_params_file': str(prior)},
                        lambda: _collect(ros_context, {'/lt1/accel/calibrated': Imu,
                                                       '/diagnostics': DiagnosticArray},
                                         lambda g: len(g['/lt1/accel/calibrated']) >= 20
                                         and {'lt1/zstar_driver: connection',
                                              'lt1/accel_calibrator: calibration'}
                                         <= _names(g['/diagnostics'])))
    finally:
        stick.stop()
    assert len(got['/lt1/accel/calibrated']) >= 20
    assert {'lt1/zstar_driver: connection', 'lt1/accel_calibrator: calibration'} \
        <= _names(got['/diagnostics'])
    cal = [s for a in got['/diagnostics'] for s in a.status
           if s.name == 'lt1/accel_calibrator: calibration'][-1]
    assert dict((kv.key, kv.value) for kv in cal.values)['prior_source'] == 'params'


def test_calibrator_only_with_a_remapped_input(ros_context, tmp_path):
    params = tmp_path / 'cal.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    state_file: {tmp_path / "s.json"}\n')
    got = _launched({'namespace': 'lt2', 'driver': 'false', 'input_topic': '/imu/data_raw',
                     'calibrator_params_file': str(params)},
                    lambda: _collect(ros_context, {'/lt2/accel/calibrated': Imu,
                                                   '/diagnostics': DiagnosticArray},
                                     lambda g: len(g['/lt2/accel/calibrated']) >= 20
                                     and any('/imu/data_raw' in s.hardware_id
                                             for a in g['/diagnostics'] for s in a.status),
                                     publish='/imu/data_raw'))
    assert len(got['/lt2/accel/calibrated']) >= 20
    names = _names(got['/diagnostics'])
    assert 'lt2/accel_calibrator: input' in names
    assert not any(n.startswith('lt2/zstar_driver') for n in names)


IMU_PARAMS = REPO / 'config' / 'calibrator_imu.yaml'


def _calibrated_z(ctx, args, tag):
    """Launch the calibrator alone on an m/s^2 stream at 1 g; return the mean output z."""
    topic = f'/{tag}/accel/calibrated'
    got = _launched({'namespace': tag, 'driver': 'false', 'input_topic': '/imu/data_raw',
                     **args},
                    lambda: _collect(ctx, {topic: Imu}, lambda g: len(g[topic]) >= 20,
                                     publish='/imu/data_raw', sample=(0.0, 0.0, 9.80665)))
    return sum(m.linear_acceleration.z for m in got[topic]) / len(got[topic])


def test_a_params_file_value_stands_unless_the_argument_is_given(ros_context, tmp_path):
    """calibrator_imu.yaml says output_units: m/s^2; no launch default may undo it."""
    params = tmp_path / 'imu.yaml'
    params.write_text(IMU_PARAMS.read_text() + f'    state_file: {tmp_path / "s.json"}\n')
    z = _calibrated_z(ros_context, {'calibrator_params_file': str(params)}, 'lt3')
    assert 9.3 < z < 10.3, z                       # m/s^2, as the file says
    params2 = tmp_path / 'imu2.yaml'
    params2.write_text(IMU_PARAMS.read_text() + f'    state_file: {tmp_path / "s2.json"}\n')
    z = _calibrated_z(ros_context, {'calibrator_params_file': str(params2),
                                    'output_units': 'g'}, 'lt4')
    assert 0.95 < z < 1.05, z                      # the argument given wins over the file
