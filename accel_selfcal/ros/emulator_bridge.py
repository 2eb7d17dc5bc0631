"""Publish what the emulator knows: /clock, truth, labels and temperature (sim time).

Topics: ``/clock``, ``/accel/truth``, ``/activity/label`` and ``/accel/temperature``.

Lockstep simulated time (docs/zstar.md): publish ``/clock`` = t_k, wait until the
emulator has served sample k (its answer to a ``V``) or a timeout, publish that sample's
truth stamped t_k (its label when it changed, and once a ``temperature_period_s`` its
temperature), then advance to t_{k+1}.

The temperature is not the ZSTAR's (the stick has no thermometer): it is the simulated
world's body-temperature channel, as a separate thermistor on the wearer beside the
sensor would give it (``sensor_msgs/Temperature``, degC, frame ``accel_link``). It is
the simulator's own sensor temperature (:func:`accel_selfcal.sim.scenarios.temperature_c`,
or ``Recording.temperature`` of another recording), with ``variance`` 0 (unknown, the
message's convention): the simulator models no thermistor noise. A driver with
``use_sim_time`` polls from a timer on its node clock and stamps each sample with the
clock at the poll, which is exactly t_k; so recordings run as fast as the driver answers
(or at ``speed`` simulated seconds per real second), with exact sample times.
"""
import threading
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, Temperature
from std_msgs.msg import String

from accel_selfcal.ros.conversions import calibrated_qos, make_imu, ns_to_stamp, RAW_QOS

#: Where simulated time starts (1 s, so that 0 still means "no clock yet").
DEFAULT_START_NS = 1_000_000_000

#: Period of ``/accel/temperature`` (s of simulated time): 1 Hz, what a wearable's
#: thermometer gives (or slower), and enough for a temperature that changes over minutes.
#: The simulator's temperature is linear between knots every 10 s, so linear
#: interpolation of the 1 Hz messages gives back its value at every sample.
DEFAULT_TEMPERATURE_PERIOD_S = 1.0

_LABEL_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class EmulatorBridge(Node):
    """A node that drives simulated time in lockstep with an emulator's served samples.

    Parameters
    ----------
    emulator : ZstarEmulator
        A started emulator (its ``served`` log and ``recording`` are read).
    start_ns : int
        t_0 of simulated time.
    speed : float
        Simulated seconds per real second; 0 means as fast as the driver polls.
    step_timeout_s : float
        Real seconds to wait for the answer to a poll before advancing anyway.
    frame_id : str
        header.frame_id of ``/accel/truth``.
    on_sample : callable, optional
        ``on_sample(t_ns, index)``, called in the loop's thread after a served sample's
        truth (and label) went out and before the clock advances; a recorder's owner
        waits there until it has them, so receipt stamps on the sim clock are exactly t_k.
        Returning False ends the loop.
    max_samples : int, optional
        Stop after this many served samples (the loop's end is :attr:`done`).
    temperature_period_s : float or None
        Publish ``/accel/temperature`` at the first step and then every this many
        simulated seconds (at the steps whose t_k reaches the next due time), when the
        recording has a temperature; None (default): never. ``make_bags`` records with
        :data:`DEFAULT_TEMPERATURE_PERIOD_S`.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``...).

    Attributes
    ----------
    steps, timeouts : int
        Clock steps published, and those the driver did not answer in time.
    temperatures : int
        ``/accel/temperature`` messages published.
    done : threading.Event
        Set when the loop has ended (stopped, ``max_samples`` reached, context gone).
    """

    def __init__(self, emulator, start_ns=DEFAULT_START_NS, speed=0.0, step_timeout_s=0.5,
                 frame_id='accel_link', on_sample=None, max_samples=None,
                 temperature_period_s=None, **kwargs):
        super().__init__('zstar_emulator_bridge', **kwargs)
        if speed < 0:
            raise ValueError(f'speed must be >= 0, got {speed}')
        if max_samples is not None and int(max_samples) < 1:
            raise ValueError(f'max_samples must be >= 1, got {max_samples}')
        self.emulator = emulator
        rec = emulator.recording
        self.period_ns = int(round(1e9 / float(rec.rate_hz or 20.0)))
        self.start_ns = int(start_ns)
        self.speed = float(speed)
        self.step_timeout_s = float(step_timeout_s)
        self.frame_id = frame_id
        self.on_sample = on_sample
        self.max_samples = None if max_samples is None else int(max_samples)
        self.done = threading.Event()
        self._truth = None if rec.truth_g is None else np.asarray(rec.truth_g, dtype=float)
        self._labels = None if rec.labels is None else np.asarray(rec.labels, dtype=object)
        self._temperature = None
        if temperature_period_s is not None:
            period = float(temperature_period_s)
            if not (np.isfinite(period) and period > 0):
                raise ValueError(f'temperature_period_s must be > 0, got {temperature_period_s}')
            self._temperature = recording_temperature(rec)
            self._temp_period_ns = int(round(period * 1e9))
        self._temp_due = None
        self.temperatures = 0
        self._clock_pub = self.create_publisher(
            Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._truth_pub = self.create_publisher(Imu, '/accel/truth', calibrated_qos())
        self._label_pub = self.create_publisher(String, '/activity/label', _LABEL_QOS)
        self._temp_pub = (None if self._temperature is None else
                          self.create_publisher(Temperature, '/accel/temperature', RAW_QOS))
        self._last_label = None
        self.steps = 0
        self.timeouts = 0
        self.stamps = []          # t_k of every step whose sample was served
        self._stop = threading.Event()
        self._thread = None

    def start(self):
        """Run the lockstep loop in a thread; return self."""
        self._thread = threading.Thread(target=self._run, name='zstar_bridge', daemon=True)
        self._thread.start()
        return self

    def stop(self):
        """Stop the loop, ending a step's wait at once (the caller destroys the node)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _publish_clock(self, t_ns):
        msg = Clock()
        msg.clock = ns_to_stamp(t_ns)
        self._clock_pub.publish(msg)

    def _run(self):
        t_real0 = time.monotonic()
        k = 0
        try:
            while not self._stop.is_set() and self.context.ok():
                if self.max_samples is not None and len(self.stamps) >= self.max_samples:
                    break
                t_k = self.start_ns + k * self.period_ns
                n = len(self.emulator.served)
                self._publish_clock(t_k)
                self.steps += 1
                served = self._wait_served(n + 1)
                if not served and not self._stop.is_set():
                    self.timeouts += 1
                    self._publish_clock(t_k)   # once more, in case it was missed
                    served = self._wait_served(n + 1)
                if served:
                    index = self.emulator.served[n][0]
                    self._publish_sample(t_k, index)
                    if self.on_sample is not None and self.on_sample(t_k, index) is False:
                        break
                if self.speed > 0:
                    due = t_real0 + (k + 1) * self.period_ns * 1e-9 / self.speed
                    self._stop.wait(max(0.0, due - time.monotonic()))
                k += 1
        except Exception:  # noqa: BLE001  the context went away while publishing
            if self.context.ok() and not self._stop.is_set():
                raise
        finally:
            self.done.set()

    def _wait_served(self, count):
        """Wait up to ``step_timeout_s`` for the emulator's ``count``-th answer.

        In slices, so that :meth:`stop` ends the wait (a stopped driver answers no more
        polls: without it, a stop would wait out two step timeouts).
        """
        deadline = time.monotonic() + self.step_timeout_s
        while True:
            now = time.monotonic()
            wait = max(0.0, min(deadline - now, 0.05))
            if self.emulator.wait_served(count, timeout=wait):
                return True
            end = time.monotonic()
            # (False before its slice's end: the emulator is stopping)
            if end >= deadline or end < now + wait or self._stop.is_set():
                return False

    def _publish_sample(self, t_ns, index):
        self.stamps.append(t_ns)
        if self._truth is not None:
            g = self._truth[index % len(self._truth)]
            self._truth_pub.publish(make_imu(t_ns, self.frame_id, g))
        if self._labels is not None:
            label = str(self._labels[index % len(self._labels)])
            if label != self._last_label:
                self._last_label = label
                msg = String()
                msg.data = label
                self._label_pub.publish(msg)
        if self._temperature is not None and (self._temp_due is None
                                              or t_ns >= self._temp_due):
            self._temp_due = t_ns + self._temp_period_ns
            msg = Temperature()
            msg.header.stamp = ns_to_stamp(t_ns)
            msg.header.frame_id = self.frame_id
            msg.temperature = float(self._temperature[index % len(self._temperature)])
            msg.variance = 0.0     # unknown: the simulator models no thermistor noise
            self._temp_pub.publish(msg)
            self.temperatures += 1


def recording_temperature(recording):
    """Return the temperature (degC per sample) to publish for a recording, or None.

    ``Recording.temperature`` when it has one, else the simulator's sensor temperature
    (:func:`accel_selfcal.sim.scenarios.temperature_c`) for a simulated recording, else
    None (nothing is published). Non-finite values are not published as such: None.
    """
    temp = getattr(recording, 'temperature', None)
    if temp is None:
        from accel_selfcal.sim.scenarios import temperature_c
        try:
            temp = temperature_c(recording)
        except (ValueError, KeyError):
            return None
    temp = np.asarray(temp, dtype=float).reshape(-1)
    if temp.size == 0 or not np.all(np.isfinite(temp)):
        return None
    return temp


class _BridgeRunner:
    def __init__(self, emulator, speed):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = EmulatorBridge(emulator, speed=speed, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spin = threading.Thread(target=self._spin_loop, daemon=True)
        self._spin.start()
        self.node.start()

    def _spin_loop(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001  shutting down
                return

    def stop(self):
        self.node.stop()
        self.context.try_shutdown()
        self._spin.join(timeout=2.0)


def run_bridge_in_thread(emulator, speed=0.0):
    """Start an :class:`EmulatorBridge` in its own context and threads; ``.stop()`` ends it."""
    return _BridgeRunner(emulator, speed)
