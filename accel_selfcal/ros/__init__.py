"""accel_selfcal.ros."""
