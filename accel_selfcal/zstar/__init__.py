"""accel_selfcal.zstar."""
