# A fleet: many sensors in one process (executable `fleet`, docs/fleet.md).
#   ros2 run accel_selfcal fleet --sensors config/fleet.yaml
#   ros2 run accel_selfcal fleet --sensors FILE --check   (each node's parameters; starts nothing)
# Each sensor gets its own namespace: <ns>/accel/raw -> <ns>/accel/calibrated, <ns>/accel/active,
# node /<ns>/accel_calibrator (its own parameters, services, state file and diagnostics
# status "<ns>/accel_calibrator: calibration"). Removing a sensor here and restarting leaves
# its state file where it is; adding one starts it fresh; no other sensor's file is touched.
# For each node, later wins: the fleet's params_file, the fleet's parameters, the sensor's
# params_file, the sensor's parameters, then --ros-args --params-file / -p on the command
# line. Paths are relative to this file.
fleet:
  state_dir: ''                  # '' = $ROS_HOME/accel_selfcal/<ns>/accel_calibrator_state.json
  calibrator:                    # every calibrator
    params_file: calibrator.yaml # the single-node params file works as it is
    parameters:
      save_period_s: 60.0
      input_qos_depth: 200       # accel/raw queued per sensor while the process is busy (10 s at 20 Hz)
  driver:                        # every ZSTAR driver (only sensors with a driver section)
    params_file: zstar_driver.yaml
sensors:
  # A ZSTAR stick with its driver in this process.
  - namespace: ward3/bed1
    driver:
      parameters:
        port: /dev/ttyACM0       # a udev symlink per stick is better: /dev/zstar_bed1
        frame_id: bed1_wrist
    calibrator:
      parameters:
        frame_id: bed1_wrist
  - namespace: ward3/bed2
    driver:
      parameters:
        port: /dev/ttyACM1
        frame_id: bed2_wrist
    calibrator:
      parameters:
        frame_id: bed2_wrist
        method: gietzelt2008     # runtime-tunable, per sensor
  # A sensor whose accel/raw comes from another process (another driver, a replay).
  - namespace: ward3/bed3
    calibrator:
      parameters:
        expected_rate_hz: 100.0
        input_min: -100000.0
        input_max: 100000.0
        integer_input: false
  # Left out without deleting its entry (its state file stays as it is).
  - namespace: ward3/bed4
    enabled: false
