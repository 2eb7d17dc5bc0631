# accel_calibrator for a robot's IMU driver (imu/data_raw in m/s^2, REP-145), no ZSTAR:
#   ros2 launch accel_selfcal accel_selfcal.launch.py driver:=false \
#       input_topic:=imu/data_raw output_units:=m/s^2 \
#       calibrator_params_file:=$(ros2 pkg prefix accel_selfcal)/share/accel_selfcal/config/calibrator_imu.yaml
# Everything not given here keeps its default (config/calibrator.yaml); the sensor profile
# (config/sensors.yaml, docs/sensors.md) sets the prior, its spread and the input range.
/**:
  ros__parameters:
    input_units: m/s^2         # counts | g | m/s^2
    sensor_profile: generic_mems   # or your own, with sensors_file
    output_units: m/s^2        # REP-145 consumers
    expected_rate_hz: 100.0    # the driver's nominal rate (the window follows the stamps)
