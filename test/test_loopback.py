"""DDS on loopback for real: the sockets of running nodes, read from /proc.

test/conftest.py points FASTRTPS_DEFAULT_PROFILES_FILE at config/dds/fastdds_loopback.xml
(as the Makefile and the demo do). This starts the driver (on the emulator) and the
calibrator as their own processes and reads every socket they hold: a socket bound to
an address other than 127.0.0.1 fails the test unless it is provably never read (a
datagram sent to it stays in its receive queue: a send-only socket of the UDP transport
that Jazzy's rmw_fastrtps adds under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). The same
check on a node started without the profile finds its receiving sockets on 0.0.0.0, so
the check can fail.
"""
import os
import pathlib
import socket
import subprocess
import sys
import time

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PROFILE = REPO / 'config' / 'dds' / 'fastdds_loopback.xml'

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest.importorskip('rclpy')

#: /proc/net files and whether they hold IPv6 addresses.
TABLES = (('udp', False), ('udp6', True), ('tcp', False), ('tcp6', True))
LOOPBACK = ('127.0.0.1', '::1', '::ffff:127.0.0.1')


def _socket_inodes(pid):
    out = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if target.startswith('socket:['):
            out.add(target[8:-1])
    return out


def _address(hexaddr, v6):
    ip, port = hexaddr.split(':')
    raw = bytes.fromhex(ip)
    if v6:
        raw = b''.join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
        return socket.inet_ntop(socket.AF_INET6, raw), int(port, 16)
    return socket.inet_ntoa(raw[::-1]), int(port, 16)


def sockets(pid):
    """Return ``[(table, address, port, rx_queue_bytes, inode)]`` of a process's sockets."""
    inodes = _socket_inodes(pid)
    out = []
    for table, v6 in TABLES:
        try:
            with open(f'/proc/{pid}/net/{table}') as handle:
                next(handle)
                rows = [line.split() for line in handle]
        except OSError:
            continue
        for row in rows:
            if row[9] in inodes:
                address, port = _address(row[1], v6)
                out.append((table, address, port, int(row[4].split(':')[1], 16), row[9]))
    return out


def _rx_queue(pid, inode):
    for table, _, _, rx, ino in sockets(pid):
        if ino == inode:
            return rx
    return None


def exposed(pid):
    """Return the sockets of ``pid`` that something off this machine could feed.

    A socket bound to loopback is not; one bound elsewhere is, unless a datagram sent to
    it is still in its receive queue a second later (no thread of the node reads it).
    """
    found = []
    probes = []
    for table, address, port, rx, inode in sockets(pid):
        if address in LOOPBACK:
            continue
        if not table.startswith('udp') or address.startswith(('224.', '239.', 'ff')):
            found.append((table, address, port, 'bound (not UDP, or a multicast group)'))
            continue
        # to the socket's own address (0.0.0.0: loopback reaches it): stays on this host
        target = '127.0.0.1' if address == '0.0.0.0' else address
        family = socket.AF_INET6 if ':' in target else socket.AF_INET
        with socket.socket(family, socket.SOCK_DGRAM) as probe:
            probe.sendto(b'accel_selfcal loopback probe', (target, port))
        probes.append((table, address, port, rx, inode))
    time.sleep(1.0)
    for table, address, port, rx, inode in probes:
        after = _rx_queue(pid, inode)
        if after is not None and after <= rx:
            found.append((table, address, port, 'read by the node'))
    return found


def _wait_for_dds(pid, timeout=30.0):
    """Wait until ``pid`` holds its DDS receive sockets (a participant exists)."""
    domain = int(os.environ['ROS_DOMAIN_ID'])
    base = 7400 + 250 * domain
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ports = {port for table, _, port, _, _ in sockets(pid) if table == 'udp'}
        if any(base + 10 <= p < base + 250 for p in ports):
            time.sleep(1.0)   # the rest of the transports open their sockets
            return
        time.sleep(0.2)
    raise AssertionError(f'process {pid} opened no DDS socket of domain {domain}')


def _start(args, env, tmp_path, name):
    log = open(tmp_path / f'{name}.log', 'w')
    return subprocess.Popen([sys.executable, '-m', 'accel_selfcal', *args], env=env,
                            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


def _stop(proc):
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def test_the_profile_is_what_the_tests_use():
    assert os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') == str(PROFILE)
    assert PROFILE.is_file()


def test_driver_and_calibrator_bind_nothing_but_loopback(tmp_path):
    from accel_selfcal.zstar.emulator import ZstarEmulator
    stick = ZstarEmulator().start()
    env = dict(os.environ)
    procs = []
    try:
        procs.append(_start(['driver', '--ros-args', '-p', f'port:={stick.port_path}'],
                            env, tmp_path, 'driver'))
        procs.append(_start(['calibrator', '--ros-args', '-p',
                             f'state_file:={tmp_path / "state.json"}'], env, tmp_path,
                            'calibrator'))
        for proc in procs:
            _wait_for_dds(proc.pid)
        for proc in procs:
            held = sockets(proc.pid)
            assert any(addr == '127.0.0.1' for _, addr, _, _, _ in held), held
            assert exposed(proc.pid) == [], held
            assert proc.poll() is None
            # the shared-memory transport: segments in /dev/shm, of this machine only
            with open(f'/proc/{proc.pid}/maps') as handle:
                assert '/dev/shm/fastrtps_' in handle.read()
    finally:
        for proc in procs:
            _stop(proc)
        stick.stop()


def test_without_the_profile_the_check_finds_the_open_sockets(tmp_path):
    env = dict(os.environ)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE')
    proc = _start(['calibrator', '--ros-args', '-p', f'state_file:={tmp_path / "s.json"}'],
                  env, tmp_path, 'calibrator')
    try:
        _wait_for_dds(proc.pid)
        found = exposed(proc.pid)
    finally:
        _stop(proc)
    assert any(addr == '0.0.0.0' and why == 'read by the node'
               for _, addr, _, why in found), found
