"""accel_selfcal: automatic self-calibration of body-worn triaxial accelerometers.

The algorithms live in :mod:`accel_selfcal.core` (numpy only, no ROS); the ZSTAR
serial protocol, port and emulator in :mod:`accel_selfcal.zstar`; the simulator in
:mod:`accel_selfcal.sim`; bag I/O in :mod:`accel_selfcal.bag`; the ROS 2 nodes in
:mod:`accel_selfcal.ros`; the ``accel-selfcal`` command line in :mod:`accel_selfcal.cli`.

Reference: M. Gietzelt, K.-H. Wolf, M. Marschollek, R. Haux, "Automatic
Self-Calibration of Body Worn Triaxial-Accelerometers for Application in Healthcare",
2008.
"""

__version__ = '0.1.0'
