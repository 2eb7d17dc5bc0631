# Sensor profiles of the calibrator (parameter `sensor_profile`); docs/sensors.md explains
# every field and where each number comes from. Extend without code: copy an entry, rename
# it, change the numbers, and give your file with `sensors_file:=/path/to/my_sensors.yaml`
# (its profiles are added to these; a profile of the same name replaces the bundled one).
#
# Fields (per profile):
#   units          counts | g | m/s^2: what the sensor publishes on accel/raw. A g or m/s^2
#                  profile serves both physical units (converted exactly); a counts profile
#                  serves input_units:=counts only.
#   prior          the calibration to start from, in `units`: offset (reads 0 g) and
#                  sensitivity (units per g), three numbers each or one for all axes;
#                  or `datasheet: mma7260q` with `g_range` (the ZSTAR's nominal).
#   offset_std_g   prior spread of each offset, in g (one number or three), or `source`:
#                  the spread the prior's source gives (accel_selfcal/core/priors.py: the
#                  MMA7260Q datasheet for the nominal, the factory spread for a K answer)
#   gain_std       prior spread of each sensitivity, relative (0.03 = 3 %; one or three)
#   input_min, input_max   valid input, in `units`; outside is dropped and counted
#   integer_input  inputs are integer ADC counts (exact histogram medians)
#   noise_g        white noise rms at rate_hz, in g (the simulator and docs use it)
#   rate_hz        nominal sample rate (default of expected_rate_hz)
#   source         where the numbers come from
profiles:
  mma7260q_1.5g:
    description: Freescale ZSTAR / MMA7260Q at 1.5 g, 8-bit ADC counts
    units: counts
    prior: {datasheet: mma7260q, g_range: 1.5}
    offset_std_g: source     # by the prior: datasheet (nominal) or factory K spread
    gain_std: source
    input_min: 0.0
    input_max: 255.0
    integer_input: true
    noise_g: 0.004
    rate_hz: 20.0
    source: &zstar_src >-
      nominal: MMA7260Q data sheet (Freescale, Rev 5, 2008), 0 g at VDD/2 = count 128,
      sensitivity 800/600/300/200 mV/g at 1.5/2/4/6 g over 3.3 V / 256 counts; spreads:
      by the prior's source (the data sheet's: 0.103/0.138/0.275/0.413 g and 3.75-4 %;
      a factory K map's: about 0.019 g and 1.8 %; docs/sensors.md, docs/gravity.md)
  mma7260q_2g:
    description: Freescale ZSTAR / MMA7260Q at 2 g, 8-bit ADC counts
    units: counts
    prior: {datasheet: mma7260q, g_range: 2.0}
    offset_std_g: source     # by the prior: datasheet (nominal) or factory K spread
    gain_std: source
    input_min: 0.0
    input_max: 255.0
    integer_input: true
    noise_g: 0.004
    rate_hz: 20.0
    source: *zstar_src
  mma7260q_4g:
    description: Freescale ZSTAR / MMA7260Q at 4 g (the paper's setting; the default)
    units: counts
    prior: {datasheet: mma7260q, g_range: 4.0}
    offset_std_g: source     # by the prior: datasheet (nominal) or factory K spread
    gain_std: source
    input_min: 0.0
    input_max: 255.0
    integer_input: true
    noise_g: 0.004
    rate_hz: 20.0
    source: *zstar_src
  mma7260q_6g:
    description: Freescale ZSTAR / MMA7260Q at 6 g, 8-bit ADC counts
    units: counts
    prior: {datasheet: mma7260q, g_range: 6.0}
    offset_std_g: source     # by the prior: datasheet (nominal) or factory K spread
    gain_std: source
    input_min: 0.0
    input_max: 255.0
    integer_input: true
    noise_g: 0.004
    rate_hz: 20.0
    source: *zstar_src
  generic_mems:
    description: >-
      a consumer MEMS accelerometer whose driver already scales to SI (imu/data_raw of
      an MPU-6050, BMI160, LSM6DS3, BNO055 board...), full scale up to 16 g
    units: m/s^2
    prior: {offset: 0.0, sensitivity: 9.80665}
    offset_std_g: [0.05, 0.05, 0.08]
    gain_std: 0.03
    input_min: -156.9064
    input_max: 156.9064
    integer_input: false
    noise_g: 0.003
    rate_hz: 100.0
    source: >-
      InvenSense MPU-6000/MPU-6050 Product Specification PS-MPU-6000A-00 rev 3.4
      (2013), section 6.2: zero-g initial calibration tolerance +-50 mg (x, y) and
      +-80 mg (z), sensitivity initial calibration tolerance +-3 %, full scale up to
      +-16 g, noise 400 ug/sqrt(Hz) (about 3 mg rms in a 50 Hz band); the tolerances are
      taken as one standard deviation
  user_prior_example:
    description: >-
      your own calibration with the spread you trust in it (for example what
      `accel-selfcal calibrate --out` found last week); copy and edit
    units: m/s^2
    prior: {offset: [0.12, -0.05, 0.20], sensitivity: [9.79, 9.83, 9.76]}
    offset_std_g: 0.01
    gain_std: 0.005
    input_min: -156.9064
    input_max: 156.9064
    integer_input: false
    noise_g: 0.003
    rate_hz: 100.0
    source: an example of a user-given prior (numbers made up for the example)
