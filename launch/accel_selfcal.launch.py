"""Start the ZSTAR driver and the calibrator, or the calibrator alone, in one namespace.

Usage (a sourced ROS 2 Jazzy workspace in which accel_selfcal is built)::

    ros2 launch accel_selfcal accel_selfcal.launch.py port:=/dev/ttyACM0
    ros2 launch accel_selfcal accel_selfcal.launch.py output_units:=m/s^2
    # a prior from `accel-selfcal calibrate BAG --method gravity --out prior.yaml`:
    ros2 launch accel_selfcal accel_selfcal.launch.py calibrator_params_file:=prior.yaml
    # calibrator only (another IMU driver, or `ros2 bag play` with use_sim_time):
    ros2 launch accel_selfcal accel_selfcal.launch.py driver:=false input_topic:=/imu/data_raw
    ros2 launch accel_selfcal accel_selfcal.launch.py driver:=false use_sim_time:=true
    # two sensors: one launch per namespace (topics, node names and diagnostics move)
    ros2 launch accel_selfcal accel_selfcal.launch.py namespace:=left port:=/dev/ttyACM0
    ros2 launch accel_selfcal accel_selfcal.launch.py namespace:=right port:=/dev/ttyACM1

Arguments (``ros2 launch accel_selfcal accel_selfcal.launch.py --show-args``):

- ``namespace``: pushed onto both nodes; their relative topics (``accel/raw``,
  ``accel/calibrated``, ...) become ``/<namespace>/accel/...``, the nodes
  ``/<namespace>/zstar_driver`` and ``/<namespace>/accel_calibrator``, their diagnostics
  ``<namespace>/zstar_driver: ...`` (``/diagnostics`` itself stays global), and the
  calibrator's default state file ``$ROS_HOME/accel_selfcal/<namespace>/
  accel_calibrator_state.json`` (one folder per namespace level);
- ``driver``: ``true`` starts the driver; ``false`` is the calibrator-only mode;
- ``input_topic``: what the calibrator subscribes to as ``accel/raw`` (a remap; raw
  counts or uncalibrated g in ``sensor_msgs/Imu.linear_acceleration``);
- ``driver_params_file``, ``calibrator_params_file``: a params file per node (defaults:
  the package's ``config/``; a file may set only some parameters, the others keep
  their defaults, and ``/**:`` matches the node in any namespace);
- ``port``, ``output_units``: the most common parameters, applied over the file only
  when given on the command line (their default, empty, leaves the params file's value:
  ``calibrator_params_file:=.../calibrator_imu.yaml`` publishes its m/s^2);
- ``use_sim_time``: both nodes on /clock (bag playback with ``--clock``); empty (the
  default): as the params files say (false when they say nothing).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'accel_selfcal'
DRIVER_EXECUTABLE = 'zstar_driver'
CALIBRATOR_EXECUTABLE = 'calibrator'
DRIVER_NAME = 'zstar_driver'
CALIBRATOR_NAME = 'accel_calibrator'
DRIVER_PARAMS = 'zstar_driver.yaml'
CALIBRATOR_PARAMS = 'calibrator.yaml'
#: The calibrator's input, relative: the namespace moves it; ``input_topic`` remaps it.
RAW_TOPIC = 'accel/raw'
#: Launch arguments that set one node parameter, only when given (empty: the file's).
DRIVER_OVERRIDES = ('port', 'use_sim_time')
CALIBRATOR_OVERRIDES = ('output_units', 'use_sim_time')


def launch_arguments(config):
    """Return the DeclareLaunchArgument actions (``config``: the package's config dir)."""
    return [
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of both nodes and their topics'),
        DeclareLaunchArgument('driver', default_value='true', choices=['true', 'false'],
                              description="start the ZSTAR driver; 'false': calibrator only, "
                                          'fed by input_topic'),
        DeclareLaunchArgument('input_topic', default_value=RAW_TOPIC,
                              description='sensor_msgs/Imu topic the calibrator reads '
                                          '(relative names are in the namespace)'),
        DeclareLaunchArgument('port', default_value='',
                              description='ZSTAR USB stick: device path, /dev/serial/by-id '
                                          "link or pyserial URL (empty: the driver's params "
                                          'file, /dev/ttyACM0 by default)'),
        DeclareLaunchArgument('output_units', default_value='', choices=['', 'g', 'm/s^2'],
                              description="calibrated output units: 'g' or 'm/s^2' (REP-145); "
                                          "empty: the calibrator's params file (g by "
                                          'default)'),
        DeclareLaunchArgument('use_sim_time', default_value='',
                              choices=['', 'true', 'false'],
                              description='use /clock (bag playback) for both nodes; empty: '
                                          'as the params files say (false)'),
        DeclareLaunchArgument('driver_params_file',
                              default_value=os.path.join(config, DRIVER_PARAMS),
                              description='params file of the driver'),
        DeclareLaunchArgument('calibrator_params_file',
                              default_value=os.path.join(config, CALIBRATOR_PARAMS),
                              description='params file of the calibrator (e.g. the prior '
                                          'that `accel-selfcal calibrate --out` writes)'),
    ]


def overrides(context, names):
    """Return ``{parameter: value}`` for the launch arguments in ``names`` that were given.

    An argument left at its default (empty) sets nothing, so the params file's value
    stands; ``use_sim_time`` becomes a bool, the others stay strings.
    """
    out = {}
    for name in names:
        value = LaunchConfiguration(name).perform(context)
        if value == '':
            continue
        out[name] = (value == 'true') if name == 'use_sim_time' else value
    return out


def _nodes(context):
    namespace = LaunchConfiguration('namespace')
    driver = [LaunchConfiguration('driver_params_file')]
    calibrator = [LaunchConfiguration('calibrator_params_file')]
    for params, names in ((driver, DRIVER_OVERRIDES), (calibrator, CALIBRATOR_OVERRIDES)):
        given = overrides(context, names)
        if given:
            params.append(given)
    return [
        Node(package=PACKAGE, executable=DRIVER_EXECUTABLE, name=DRIVER_NAME,
             namespace=namespace, output='screen',
             condition=IfCondition(LaunchConfiguration('driver')), parameters=driver),
        Node(package=PACKAGE, executable=CALIBRATOR_EXECUTABLE, name=CALIBRATOR_NAME,
             namespace=namespace, output='screen',
             remappings=[(RAW_TOPIC, LaunchConfiguration('input_topic'))],
             parameters=calibrator),
    ]


def generate_launch_description():
    """Return the driver + calibrator launch description."""
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    return LaunchDescription([*launch_arguments(config), OpaqueFunction(function=_nodes)])
