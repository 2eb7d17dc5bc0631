"""Start the ZSTAR driver and the calibrator with the params files in config/.

Usage (with a full ROS 2 install)::

    ros2 launch accel_selfcal accel_selfcal.launch.py port:=/dev/ttyACM0
    ros2 launch accel_selfcal accel_selfcal.launch.py output_units:=m/s^2

The calibrator publishes g by default (the user's spec); pass ``output_units:=m/s^2``
for consumers that expect REP-145 units.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'accel_selfcal'
DRIVER_EXECUTABLE = 'zstar_driver'
CALIBRATOR_EXECUTABLE = 'calibrator'
DRIVER_PARAMS = 'zstar_driver.yaml'
CALIBRATOR_PARAMS = 'calibrator.yaml'


def generate_launch_description():
    """Return the driver + calibrator launch description."""
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    port = LaunchConfiguration('port')
    units = LaunchConfiguration('output_units')
    namespace = LaunchConfiguration('namespace')
    return LaunchDescription([
        DeclareLaunchArgument('port', default_value='/dev/ttyACM0',
                              description='ZSTAR USB stick: device path or pyserial URL'),
        DeclareLaunchArgument('output_units', default_value='g',
                              description="calibrated output units: 'g' or 'm/s^2'"),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace for both nodes and their topics'),
        Node(package=PACKAGE, executable=DRIVER_EXECUTABLE, name='zstar_driver',
             namespace=namespace, output='screen',
             parameters=[os.path.join(config, DRIVER_PARAMS), {'port': port}]),
        Node(package=PACKAGE, executable=CALIBRATOR_EXECUTABLE, name='accel_calibrator',
             namespace=namespace, output='screen',
             parameters=[os.path.join(config, CALIBRATOR_PARAMS), {'output_units': units}]),
    ])
