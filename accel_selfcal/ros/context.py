"""rclpy contexts for in-process pipelines (replay, demo, bag recording)."""
import os

import rclpy
from rclpy.signals import SignalHandlerOptions

_DISCOVERY = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


def private_context(isolated=True, signal_handlers=True):
    """Return an initialised rclpy Context, by default one that discovers nobody outside.

    With ``isolated`` the context's participant is created with automatic discovery OFF
    (set only while it is created): the nodes on it reach each other inside this process
    and nothing outside sees them or feeds them, whatever domain is in force.

    Parameters
    ----------
    isolated : bool
        Discovery off (True) or as the environment says (False: ``ros2 topic echo`` can
        watch).
    signal_handlers : bool
        Whether rclpy installs its SIGINT handler (False when the caller handles signals).
    """
    before = os.environ.get(_DISCOVERY)
    if isolated:
        os.environ[_DISCOVERY] = 'OFF'
    try:
        ctx = rclpy.Context()
        options = SignalHandlerOptions.ALL if signal_handlers else SignalHandlerOptions.NO
        rclpy.init(context=ctx, signal_handler_options=options)
        ctx.accel_selfcal_isolated = bool(isolated)   # nodes on it claim no host-wide name
    finally:
        if before is None:
            os.environ.pop(_DISCOVERY, None)
        else:
            os.environ[_DISCOVERY] = before
    return ctx
