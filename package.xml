<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>accel_selfcal</name>
  <version>0.1.0</version>
  <description>
    Automatic self-calibration of body-worn triaxial accelerometers (Gietzelt, Wolf,
    Marschollek, Haux 2008) for ROS 2: a ZSTAR (MMA7260Q) serial driver, a calibration
    node running the paper's activity detector and online median self-calibration (and a
    detector-gated gravity method), bag tools and an evaluation tool.
    NOTE: accel/raw carries 8-bit counts and accel/calibrated carries g by default inside
    sensor_msgs/Imu; set output_units to m/s^2 for REP-145 consumers.
  </description>
  <maintainer email="accel-selfcal@example.org">accel_selfcal developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ament_python is a build type (the export below), not a rosdep key: no
       buildtool_depend for it, as ros2 pkg create writes for an ament_python package. -->

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pyarrow (CSV bodies, Parquet, the calibrated signal written) and actfast (device files) have no
       rosdep keys: requirements.txt installs them; without pyarrow CSVs are read by the
       numpy path, and Parquet in or out is refused with the reason. -->
  <!-- rosbags and mcap have no Debian packages: these keys resolve to pip installs
       (rosdep's python.yaml); mcap-ros2-support is the key that brings the mcap package.
       test/test_rosdep_keys.py checks every key here against the rosdep lists. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>ament_copyright</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- the lint (test/test_lint.py): ruff, with ament_flake8's and ament_pep257's checks -->
  <test_depend>python3-ruff-pip</test_depend>
  <test_depend>python3-pycodestyle</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
