"""Spinning an rclpy executor until something holds, for the tests that drive nodes.

One loop for every harness: spin with a short timeout (so a message is served as soon as
it comes), check the condition before each spin, give up at a deadline on the monotonic
clock.
"""
import time


def spin_until(executor, cond, timeout, period=0.02):
    """Spin ``executor`` until ``cond()`` holds (True) or ``timeout`` seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=period)
    return True


def wait_for(executor, cond, timeout=10.0, what='condition'):
    """:func:`spin_until`, failing the test with ``what`` when ``cond()`` never holds."""
    if not spin_until(executor, cond, timeout):
        raise AssertionError(f'timed out waiting for {what}')


def spin_for(executor, seconds):
    """Serve ``executor``'s callbacks for ``seconds``."""
    spin_until(executor, lambda: False, seconds)
