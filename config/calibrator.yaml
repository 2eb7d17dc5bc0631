# accel_calibrator (executable `calibrator`): every parameter with its default.
#   ros2 run accel_selfcal calibrator --ros-args --params-file config/calibrator.yaml
# Doubles are written 1.0, not 1 (a ROS 2 params file types them by how they are written).
# window_size, threshold and method are the core's defaults (PipelineConfig), chosen by a
# sweep (docs/algorithm.md); test_calibrator_node.py keeps this file equal to them.
# See docs/calibrator.md for what each one does.
/**:
  ros__parameters:
    # Runtime-tunable (ros2 param set /accel_calibrator window_size 40)
    window_size: 40            # samples per detector window
    threshold: 1.2             # s of equation (3): passive when m_i / m < s
    method: gravity            # gravity | gietzelt2008 (the paper)
    # Start-up only (read-only)
    statistic: median          # median | mean
    output_units: g            # g (default, NOT REP-145) | m/s^2 (REP-145)
    horizon_windows: 0         # forgetting horizon in windows, 0 = remember everything
    warmup_windows: 30         # windows before the learned map replaces the prior
    prescale: active           # active | all: samples of the paper's equation (1)
    min_reference_g: 0.02      # floor under the detector's m in g (0 = the paper's)
    integer_input: true        # 8-bit counts: exact histogram medians
    input_min: 0.0             # valid input range; outside is dropped and counted
    input_max: 255.0
    expected_rate_hz: 20.0     # diagnostics frequency check and gap detection
    gap_periods: 5.0           # a stamp step over this many periods resets the window
    frame_id: ''               # expected frame of accel/raw; '' = the first one seen
    state_file: ''             # '' = $ROS_HOME/accel_selfcal/accel_calibrator_state.json
    save_period_s: 60.0        # 0 = save only at shutdown and on ~/save_calibration
    # The prior: three doubles each; not given = the driver's accel/factory_calibration,
    # else the datasheet nominal. `accel-selfcal calibrate --out FILE.yaml` writes these.
    # prior_offset: [128.0, 128.0, 128.0]
    # prior_sensitivity: [23.27, 23.27, 23.27]
