"""Several sensors in one graph: diagnostics names and hardware ids per diagnostic_updater.

Two namespaced driver + calibrator pairs (``/left``, ``/right``) on two emulated sticks
whose boards differ (another factory calibration), in one process and one context; every
status on /diagnostics must be ``<ns>/<node>: <task>`` and the two sensors' hardware ids
must differ: the left stick through a ``/dev/serial/by-id``-style link, the right one
through its identity (the ``I`` answer and the board's ``K``).
"""
import os
import threading
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from accel_selfcal.ros import diagnostics as diag  # noqa: E402
from accel_selfcal.ros.calibrator_node import CalibratorNode  # noqa: E402
from accel_selfcal.ros.context import private_context  # noqa: E402
from accel_selfcal.ros.driver_node import ZstarDriverNode  # noqa: E402
from accel_selfcal.sim.scenarios import simulate  # noqa: E402
from accel_selfcal.zstar.emulator import ZstarEmulator  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.pty]


class _FakeNode:
    def __init__(self, fqn):
        self._fqn = fqn

    def get_fully_qualified_name(self):
        return self._fqn


def test_status_prefix_is_the_fully_qualified_name_without_slash():
    assert diag.status_prefix(_FakeNode('/zstar_driver')) == 'zstar_driver'
    assert diag.status_prefix(_FakeNode('/left/arm/zstar_driver')) == 'left/arm/zstar_driver'


def test_port_hardware_id_prefers_by_id_then_identity(tmp_path):
    by_id = tmp_path / 'by-id'
    by_id.mkdir()
    tty = tmp_path / 'ttyACM0'
    tty.write_text('')
    link = by_id / 'usb-Freescale_ZSTAR_0001-if00'
    link.symlink_to(tty)
    assert diag.port_hardware_id(str(tty), 'v1', [1, 2, 3, 4, 5, 6], by_id) == str(link)
    other = tmp_path / 'ttyACM1'
    other.write_text('')
    ident = diag.port_hardware_id(str(other), 'ZSTAR  v1\n2008', [128, 127.5, 131, 23, 23.5, 22],
                                  by_id)
    assert ident == 'ZSTAR v1 2008 K[128,127.5,131,23,23.5,22]'
    assert diag.port_hardware_id(str(other), '', None, by_id) == str(other)
    assert diag.port_hardware_id('loop://', '', None, by_id) == 'loop://'


def test_two_namespaced_pairs_have_distinct_names_and_hardware_ids(tmp_path, monkeypatch):
    by_id = tmp_path / 'serial_by_id'
    by_id.mkdir()
    monkeypatch.setattr(diag, 'SERIAL_BY_ID', str(by_id))
    sticks = {ns: ZstarEmulator(simulate('showcase', seed=seed, duration=60.0)).start()
              for ns, seed in (('left', 1), ('right', 2))}
    left_link = by_id / 'usb-Freescale_ZSTAR_LEFT-if00'
    os.symlink(sticks['left'].port_path, left_link)
    ctx = private_context(isolated=True, signal_handlers=False)
    nodes, seen = [], {}
    lock = threading.Lock()
    try:
        for ns, stick in sticks.items():
            nodes.append(ZstarDriverNode(context=ctx, namespace=ns, parameter_overrides=[
                Parameter('port', value=stick.port_path),
                Parameter('read_timeout_s', value=1.0)]))
            nodes.append(CalibratorNode(context=ctx, namespace=ns, parameter_overrides=[
                Parameter('state_file', value=str(tmp_path / f'{ns}_state.json')),
                Parameter('save_period_s', value=0.0)]))
        listener = rclpy.create_node('diag_listener', context=ctx)

        def on_diag(msg):
            with lock:
                for status in msg.status:
                    seen[status.name] = status.hardware_id
        listener.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
        executor = SingleThreadedExecutor(context=ctx)
        for node in nodes + [listener]:
            executor.add_node(node)
        expected = {f'{ns}/{node}: {task}'
                    for ns in sticks
                    for node, tasks in (('zstar_driver', ('connection', 'sample rate')),
                                        ('accel_calibrator', ('calibration', 'input')))
                    for task in tasks}
        deadline = time.monotonic() + 30.0

        def done():
            with lock:
                if not expected <= set(seen):
                    return False
                # the right driver's id is its identity once connected, the calibrators'
                # once the first sample gave them the frame_id
                return ('K[' in seen['right/zstar_driver: connection']
                        and 'frame' in seen['left/accel_calibrator: input']
                        and 'frame' in seen['right/accel_calibrator: input'])
        while time.monotonic() < deadline and not done():
            executor.spin_once(timeout_sec=0.1)
        with lock:
            names = dict(seen)
        assert expected <= set(names), sorted(names)
        assert not any(n.startswith(('zstar_driver:', 'accel_calibrator:')) for n in names)
        # driver: by-id link on the left, the stick's identity on the right
        assert names['left/zstar_driver: connection'] == str(left_link)
        assert names['left/zstar_driver: sample rate'] == str(left_link)
        right = names['right/zstar_driver: connection']
        assert 'K[' in right and right != str(left_link)
        assert sticks['right'].port_path not in right
        # calibrators: the sensor they calibrate (their resolved input topic)
        assert names['left/accel_calibrator: input'] == '/left/accel/raw frame accel_link'
        assert names['right/accel_calibrator: input'] == '/right/accel/raw frame accel_link'
        hw = {names[f'{ns}/{n}: {t}'] for ns in sticks
              for n, t in (('zstar_driver', 'connection'), ('accel_calibrator', 'input'))}
        assert len(hw) == 4
    finally:
        for node in nodes:
            node.destroy_node()
        ctx.try_shutdown()
        for stick in sticks.values():
            stick.stop()
