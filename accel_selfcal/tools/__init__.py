"""Subcommands of the accel-selfcal command line (one module each)."""
