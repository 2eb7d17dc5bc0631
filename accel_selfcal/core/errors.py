"""The core's error classes: one base, a few specific kinds."""


class AccelSelfcalError(Exception):
    """Base of every error raised on purpose by accel_selfcal."""


class InsufficientDataError(AccelSelfcalError):
    """The data cannot support the calibration asked for (no active data, poses missing...).

    The command line maps it to exit status 3.
    """


class StateError(AccelSelfcalError):
    """A saved state is corrupt or was written by an incompatible version."""
