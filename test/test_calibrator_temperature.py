"""CalibratorNode in-process: the sensor temperature on accel/temperature (issue 28).

The node hands each sensor_msgs/Temperature to its pipeline's gravity learner; a value
that is not finite is a counted, logged drop. Launch-free, bounded waits as in
test_calibrator_node.py.
"""
import math
import time

import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import Temperature

from accel_selfcal.ros.calibrator_node import CalibratorNode, make_executor

pytestmark = pytest.mark.ros


def _wait(executor, cond, timeout=10.0, what='condition'):
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out waiting for {what}')
        executor.spin_once(timeout_sec=0.02)


def test_temperature_topic_reaches_the_gravity_learner(ros_context, tmp_path):
    overrides = [Parameter('save_period_s', value=0.0),
                 Parameter('state_file', value=str(tmp_path / 'state.json'))]
    node = CalibratorNode(context=ros_context, parameter_overrides=overrides)
    peer = rclpy.create_node('temperature_peer', context=ros_context)
    pub = peer.create_publisher(Temperature, 'accel/temperature', 10)
    executor = make_executor(ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        _wait(executor, lambda: pub.get_subscription_count() > 0, what='discovery')
        learner = node._pipeline.learners['gravity']
        pub.publish(Temperature(temperature=31.5, variance=0.0))
        _wait(executor, lambda: learner._temp_now == 31.5, what='the temperature')
        pub.publish(Temperature(temperature=math.nan, variance=0.0))
        _wait(executor, lambda: node._bad_temperature == 1, what='the drop')
        assert learner._temp_now == 31.5    # the bad value changed nothing
    finally:
        executor.remove_node(node)
        executor.remove_node(peer)
        node.destroy_node()
        peer.destroy_node()
        executor.shutdown()
