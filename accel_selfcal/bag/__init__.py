"""accel_selfcal.bag."""
