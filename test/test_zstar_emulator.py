"""Tests of the ZSTAR emulator on a pty, driven through the real SerialTransport."""
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.types import Recording
from accel_selfcal.zstar import protocol as proto
from accel_selfcal.zstar.emulator import FaultRates, synthetic_recording, ZstarEmulator
from accel_selfcal.zstar.transport import SerialTransport, TransportError

pytestmark = pytest.mark.pty


def ask(transport, command, n_bytes, timeout=1.0):
    """Write a command, read until ``n_bytes`` arrived or ``timeout``."""
    transport.write(command)
    buf = b''
    deadline = time.monotonic() + timeout
    while len(buf) < n_bytes and time.monotonic() < deadline:
        buf += transport.read(timeout=deadline - time.monotonic())
    return buf


def quiet(transport, seconds=0.15):
    """Return whatever arrives within ``seconds``."""
    buf, deadline = b'', time.monotonic() + seconds
    while time.monotonic() < deadline:
        buf += transport.read(timeout=deadline - time.monotonic())
    return buf


@pytest.fixture
def small_recording():
    raw = np.array([[0x78, 0x79, 0x7A], [1, 2, 3], [255, 0, 128], [120, 121, 122]],
                   dtype=np.uint8)
    return Recording(t_ns=np.arange(4, dtype=np.int64) * 50_000_000, raw=raw,
                     factory=CalibrationMap([127.4, 129.0, 126.0], [23.2, 22.0, 24.0]))


@pytest.fixture
def emulator(small_recording):
    emu = ZstarEmulator(small_recording).start()
    yield emu
    emu.stop()


@pytest.fixture
def port(emulator):
    transport = SerialTransport(emulator.port_path)
    transport.open()
    yield transport
    transport.close()


def test_handshakes_info_and_factory(emulator, port):
    assert ask(port, b'R', 1) == b'N'
    assert ask(port, b'r', 1) == b'Z'
    info = answer_of(port, b'I', len(emulator.info_text) + 2)   # text, CR LF
    assert proto.parse_info(info) == emulator.info_text
    fc = proto.parse_factory(ask(port, b'K', 9))
    assert fc.zero == (127, 129, 126) and fc.one_g == (151, 151, 150)


def test_lockstep_order_and_loop(emulator, port):
    parser = proto.FrameParser()
    got = [parser.feed(ask(port, b'V', 6)) for _ in range(6)]
    assert all(len(g) == 1 for g in got)
    counts = [g[0].counts for g in got]
    src = emulator.recording.raw.tolist()
    assert counts == [tuple(src[i % 4]) for i in range(6)]
    assert emulator.wait_served(6)     # recorded just after the write: may lag the read
    assert [i for i, _ in emulator.served] == [0, 1, 2, 3, 0, 1]
    assert np.array_equal(emulator.served_counts(), np.array(counts))


def test_buttons_answer(emulator, port):
    emulator.buttons = 2
    parser = proto.FrameParser('v')
    assert parser.feed(ask(port, b'v', 8)) == [proto.Sample(0x78, 0x79, 0x7A, 2)]


@pytest.mark.parametrize('g_answer,expected', [('ascii', b'3'), ('binary', b'\x03')])
def test_range_set_and_read(small_recording, g_answer, expected):
    with ZstarEmulator(small_recording, g_answer=g_answer) as emu:
        with SerialTransport(emu.port_path) as port:
            assert ask(port, b'G', 1) == proto.encode_range(2, g_answer == 'ascii')
            port.write(b'g')
            time.sleep(0.02)            # the digit may come in a later read
            assert quiet(port, 0.05) == b''
            assert ask(port, b'3G', 1) == expected
            assert proto.parse_range(expected) == 3
            assert ask(port, b'g9G', 1) == expected   # a bad digit is ignored


def test_zstar3_mode_switches_to_16_bit_until_reset(small_recording):
    with ZstarEmulator(small_recording, zstar3=True) as emu:
        with SerialTransport(emu.port_path) as port:
            assert ask(port, b'r', 1) == b'z'
            frame = ask(port, b'V', 9)
            assert proto.FrameParser('V16').feed(frame) == [
                proto.Sample(0x7800, 0x7900, 0x7A00)]
            assert ask(port, b'R', 1) == b'N'
            assert proto.FrameParser().feed(ask(port, b'V', 6)) == [proto.Sample(1, 2, 3)]


def test_one_shot_faults(emulator, port):
    emulator.drop_bytes(1)
    assert len(answer_of(port, b'V', 5)) == 5
    emulator.inject_garbage(1)
    answer = answer_of(port, b'V', 6 + emulator.faults.garbage_bytes)
    assert len(answer) == 6 + emulator.faults.garbage_bytes
    assert proto.FrameParser().feed(answer) == [proto.Sample(1, 2, 3)]
    emulator.miss_answers(1)
    assert quiet_after(port, b'V') == b''
    emulator.freeze(1)
    assert proto.FrameParser().feed(answer_of(port, b'V', 6)) == [proto.Sample(1, 2, 3)]
    emulator.delay_answers(1, seconds=0.3)
    assert quiet_after(port, b'V', 0.1) == b''
    assert proto.FrameParser().feed(answer_of(port, b'', 6)) == [proto.Sample(255, 0, 128)]
    assert emulator.wait_served(4)
    assert [i for i, _ in emulator.served] == [0, 1, 1, 2]
    assert [ok for _, ok in emulator.served] == [False, True, True, True]
    c = emulator.counters
    assert (c['lost_bytes'], c['missing'], c['frozen'], c['late']) == (1, 1, 1, 1)


def quiet_after(port, command, seconds=0.25):
    port.write(command)
    return quiet(port, seconds)


def answer_of(port, command, n_bytes, timeout=1.0, then=0.05):
    """Write ``command``; read until ``n_bytes`` came (or ``timeout``), then ``then`` s more.

    An answer is written at once: what comes after its bytes (the quiet ``then``) is
    a byte too many.
    """
    return ask(port, command, n_bytes, timeout) + quiet(port, then)


def test_random_faults_are_reproducible(small_recording):
    def run():
        faults = FaultRates(garbage=0.3, lost=0.3, missing=0.2, freeze=0.2, seed=3)
        with ZstarEmulator(small_recording, faults=faults) as emu:
            with SerialTransport(emu.port_path) as port:
                stream = b''
                for k in range(1, 21):        # one poll at a time, each one handled
                    port.write(b'V')
                    deadline = time.monotonic() + 2.0
                    while (emu.counters['answers'] + emu.counters['missing'] < k
                           and time.monotonic() < deadline):
                        time.sleep(0.002)
                    stream += port.read_available()
                # what a loaded host delivers late: every byte served (intact answers,
                # cut ones, garbage), then a quiet 0.05 s for a byte too many
                intact = sum(ok for _, ok in emu.served)
                n_bytes = (6 * intact + 5 * (len(emu.served) - intact)
                           + emu.counters['garbage_bytes'])
                stream += answer_of(port, b'', n_bytes - len(stream))
            return stream, list(emu.served)
    first, second = run(), run()
    assert first == second
    assert len(first[1]) < 20 or any(not ok for _, ok in first[1])


def test_unplug_removes_and_restores_the_link(small_recording, tmp_path):
    link = str(tmp_path / 'zstar')
    with ZstarEmulator(small_recording, link=link) as emu:
        old_target = os.readlink(link)
        port = SerialTransport(link)
        port.open()
        assert ask(port, b'R', 1) == b'N'
        emu.unplug(60.0)               # out until plugged in again below
        deadline = time.monotonic() + 1.0
        while os.path.lexists(link) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not os.path.lexists(link)
        with pytest.raises(TransportError):
            for _ in range(10):
                port.write(b'V')
                port.read(timeout=0.05)
        port.close()
        emu.unplug(0.0)
        deadline = time.monotonic() + 2.0
        while not os.path.lexists(link) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert os.path.exists(link) and emu.counters['unplugs'] == 1
        with SerialTransport(link) as port2:
            assert ask(port2, b'R', 1) == b'N'
        assert os.readlink(link) == emu.pty_path
        assert old_target  # the pty name may be reused; what counts is that it answers


def test_rate_mode_advances_on_a_clock():
    rec = synthetic_recording(n=400)
    with ZstarEmulator(rec, rate_hz=100.0) as emu:
        with SerialTransport(emu.port_path) as port:
            parser = proto.FrameParser()
            parser.feed(ask(port, b'V', 6))
            time.sleep(0.3)
            parser.feed(ask(port, b'V', 6))
            parser.feed(ask(port, b'V', 6))
    first, second, third = (i for i, _ in emu.served)
    assert second - first >= 10        # 0.3 s at 100 Hz: about 30 samples later
    assert third - second < second - first


def test_bad_arguments():
    with pytest.raises(ValueError):
        ZstarEmulator(g_answer='hex')
    with pytest.raises(ValueError):
        ZstarEmulator(Recording(t_ns=np.zeros(0, dtype=np.int64), raw=np.zeros((0, 3))))


def test_cli_prints_the_path_first(tmp_path):
    link = str(tmp_path / 'ttyZSTAR')
    proc = subprocess.Popen([sys.executable, '-m', 'accel_selfcal.zstar.emulator',
                             '--link', link, '--g-answer', 'binary'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline().strip()
        assert line == link and os.path.islink(link)
        with SerialTransport(line) as port:
            assert ask(port, b'R', 1) == b'N'
            assert ask(port, b'G', 1) == b'\x02'
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    assert proc.returncode == 0
    assert not os.path.lexists(link)


def test_cli_rejects_a_bad_probability():
    proc = subprocess.run([sys.executable, '-m', 'accel_selfcal.zstar.emulator',
                           '--lost', '2'], capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2 and 'probability' in proc.stderr
