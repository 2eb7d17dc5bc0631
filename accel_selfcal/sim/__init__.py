"""accel_selfcal.sim."""
