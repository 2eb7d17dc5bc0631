# accel_calibrator (executable `calibrator`): every parameter with its default.
#   ros2 run accel_selfcal calibrator --ros-args --params-file config/calibrator.yaml
# Doubles are written 1.0, not 1 (a ROS 2 params file types them by how they are written).
# threshold and method are the core's defaults (PipelineConfig), chosen by a sweep
# (docs/algorithm.md); the window is 2 s at the rate of the stamps (40 samples at 20 Hz);
# input range and rate are the sensor profile's (config/sensors.yaml, docs/sensors.md).
# test_calibrator_node.py keeps this file equal to the declared defaults.
# See docs/calibrator.md for what each one does.
/**:
  ros__parameters:
    # Runtime-tunable (ros2 param set /accel_calibrator window_size 40)
    window_size: 0             # samples per detector window; 0 = window_seconds
    threshold: 1.2             # s of equation (3): passive when m_i / m < s
    method: gravity            # gravity | gietzelt2008 (the paper)
    # Start-up only (read-only)
    input_units: counts        # counts | g | m/s^2 (an IMU driver's imu/data_raw)
    sensor_profile: ''         # '' = mma7260q_4g for counts, generic_mems for g, m/s^2
    sensors_file: ''           # your own profiles (added to config/sensors.yaml)
    window_seconds: 2.0        # detector window in s when window_size is 0
    statistic: median          # median | mean
    output_units: g            # g (default, NOT REP-145) | m/s^2 (REP-145)
    horizon_windows: 0         # forgetting horizon in windows, 0 = remember everything
    warmup_windows: 30         # active windows before the paper's learned map replaces the prior
    gravity_warmup_windows: 0  # still windows before the gravity posterior replaces the prior
    prescale: active           # active | all: samples of the paper's equation (1)
    min_reference_g: 0.02      # floor under the detector's m in g (0 = the paper's)
    integer_input: true        # 8-bit counts: exact histogram medians (profile's)
    input_min: 0.0             # valid input range (profile's); outside is dropped, counted
    input_max: 255.0
    expected_rate_hz: 20.0     # diagnostics, gap detection, first window (profile's)
    gap_periods: 5.0           # a stamp step over this many periods resets the window
    frame_id: ''               # expected frame of accel/raw; '' = the first one seen
    state_file: ''             # '' = $ROS_HOME/accel_selfcal/accel_calibrator_state.json
    save_period_s: 60.0        # 0 = save only at shutdown and on ~/save_calibration
    input_qos_depth: 200       # accel/raw queue depth (best effort); a deeper burst is lost and counted
    active_per_sample: false   # true: accel/active as before (a Bool per sample, by order); else on change
    # The prior: three doubles each; not given = the driver's accel/factory_calibration,
    # else the datasheet nominal. `accel-selfcal calibrate --out FILE.yaml` writes these.
    # prior_offset: [128.0, 128.0, 128.0]
    # prior_sensitivity: [23.27, 23.27, 23.27]
    prior_offset_std_g: 0.0    # spread of the prior offsets in g; 0 = the profile's
    prior_gain_std: 0.0        # relative spread of the prior gains; 0 = the profile's
    prior_method: ''           # what made the prior (calibrate --out writes it); '' = prior
