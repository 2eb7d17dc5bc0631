"""The ZSTAR USB stick on a pseudo-terminal: answers the STAR protocol, injects faults.

Run ``zstar_emulator`` (first stdout line: the path to open) or use :class:`ZstarEmulator`
in-process. Every answer is built with :mod:`accel_selfcal.zstar.protocol`, the module the
driver decodes with. Flags and fault semantics: ``docs/zstar.md``.
"""
import argparse
from dataclasses import dataclass
import heapq
import os
import random
import select
import signal
import sys
import threading
import time
import tty

import numpy as np

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.types import Recording
from accel_selfcal.core.units import DEFAULT_G_RANGE, g_range_code
from accel_selfcal.zstar import protocol as proto

#: The ``I`` answer of the emulator.
INFO_TEXT = 'ZSTAR emulator (accel_selfcal) FW 1.0 build 2026-12-14 by accel_selfcal'


def synthetic_recording(n=1200, seed=0, rate_hz=20.0):
    """Return a small deterministic recording (8-bit counts) for when no simulator exists.

    The counts sweep through 0x78..0x7A (the letters ``x`` ``y`` ``z``) on purpose so that
    framing is exercised; the factory calibration is plausible but not nominal.
    """
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    zero = np.array([126.0, 130.0, 124.0])
    sens = np.array([23.0, 22.0, 24.0])
    g = np.stack([0.3 * np.sin(2 * np.pi * k / 97.0),
                  0.3 * np.cos(2 * np.pi * k / 61.0),
                  1.0 + 0.2 * np.sin(2 * np.pi * k / 43.0)], axis=1)
    raw = zero + sens * g + rng.normal(0.0, 0.6, size=(n, 3))
    raw[::7, 0] = 0x78   # data bytes equal to the framing letters
    raw[3::11, 1] = 0x7A
    raw[5::13, 2] = 0x79
    raw = np.clip(np.rint(raw), 0, 255).astype(np.uint8)
    labels = np.array(['stand' if (i // 200) % 2 == 0 else 'walk' for i in k], dtype=object)
    t_ns = (k * round(1e9 / rate_hz)).astype(np.int64)
    return Recording(t_ns=t_ns, raw=raw, truth_g=g, labels=labels,
                     factory=CalibrationMap(zero, sens, method='factory'),
                     rate_hz=rate_hz, meta={'source': 'synthetic', 'seed': seed})


def load_source(scenario='showcase', seed=0, bag=None):
    """Return the Recording to serve: a bag's ``/accel/raw``, the simulator, or a fallback."""
    if bag is not None:
        from accel_selfcal.bag import read_recording
        return read_recording(bag)
    try:
        from accel_selfcal.sim.scenarios import simulate
    except ImportError:
        return synthetic_recording(seed=seed)
    return simulate(scenario, seed=seed)


@dataclass
class FaultRates:
    """Probabilities per sample answer of each random fault (all 0 by default).

    ``garbage``: random bytes before the answer; ``lost``: one byte of the answer lost;
    ``late``: answer delayed by ``late_s``; ``missing``: no answer; ``freeze``: the
    answer repeats the previous sample. ``seed`` makes the faults reproducible.
    """

    garbage: float = 0.0
    garbage_bytes: int = 4
    lost: float = 0.0
    late: float = 0.0
    late_s: float = 0.2
    missing: float = 0.0
    freeze: float = 0.0
    seed: int = 0


class ZstarEmulator:
    """A ZSTAR USB stick on a pseudo-terminal, serving a Recording's raw counts.

    Parameters
    ----------
    recording : Recording, optional
        The source (raw (N, 3) counts; ``factory`` answers ``K``); the synthetic
        recording when None. Served in a loop.
    link : str, optional
        A stable symlink to the pty (as a udev rule makes), re-pointed after an unplug.
    zstar3 : bool
        Answer ``r`` with ``z`` and switch ``V`` to 9-byte 16-bit frames until ``R``.
    g_answer : {'ascii', 'binary'}
        How ``G`` is answered.
    rate_hz : float, optional
        Advance the sample on a clock (as the board does) instead of one per ``V``.
    faults : FaultRates, optional
        Random faults.
    g_range : float
        The initial g-range.
    info_text : str
        The ``I`` answer.

    Attributes
    ----------
    served : list of (int, bool)
        For each sample answer written: the source index and whether it went out intact.
    counters : dict
        ``answers``, ``garbage_bytes``, ``lost_bytes``, ``late``, ``missing``, ``frozen``,
        ``unplugs``, ``commands``, ``unknown``, ``babble_bytes``.
    """

    def __init__(self, recording=None, link=None, zstar3=False, g_answer='ascii',
                 rate_hz=None, faults=None, g_range=DEFAULT_G_RANGE, info_text=INFO_TEXT):
        if g_answer not in ('ascii', 'binary'):
            raise ValueError(f"g_answer must be 'ascii' or 'binary', not {g_answer!r}")
        if rate_hz is not None and not rate_hz > 0:
            raise ValueError(f'rate_hz must be > 0, got {rate_hz!r}')
        self.recording = recording if recording is not None else synthetic_recording()
        raw = np.asarray(self.recording.raw, dtype=float)
        if raw.ndim != 2 or raw.shape[1] != 3 or raw.shape[0] == 0:
            raise ValueError(f'recording.raw must be (N, 3) with N > 0, got {raw.shape}')
        raw = np.nan_to_num(raw, nan=128.0, posinf=255.0, neginf=0.0)
        self._counts = np.clip(np.rint(raw), 0, 255).astype(np.uint8)
        self.link = link
        self.zstar3 = bool(zstar3)
        self.g_answer = g_answer
        self.rate_hz = rate_hz
        self.faults = faults or FaultRates()
        self.info_text = info_text
        self.g_code = g_range_code(g_range)
        self.buttons = 0
        factory = self.recording.factory or CalibrationMap.nominal(g_range)
        zero = np.clip(np.rint(factory.offset), 0, 255)
        one = np.clip(np.rint(factory.offset + factory.sensitivity), 0, 255)
        self.factory_answer = proto.encode_factory(zero.astype(int), one.astype(int))
        self.served = []
        #: ``((plug, poll), ((x, y, z), intact))`` per sample answer written: ``poll`` k
        #: (1-based) is the k-th sample command received since plug number ``plug``
        #: (1-based), so a checker can tell which poll an answer belongs to (``missing``
        #: polls have none).
        self.poll_answers = []
        self._polls = 0
        self._plugs = 0
        self.counters = dict.fromkeys(('answers', 'garbage_bytes', 'lost_bytes', 'late',
                                       'missing', 'frozen', 'unplugs', 'commands',
                                       'unknown', 'babble_bytes'), 0)
        self._rng = random.Random(self.faults.seed)
        self._next = 0
        self._last = None
        self._mode16 = False
        self._await_range_digit = False
        self._once = {'garbage': 0, 'lost': 0, 'late': 0, 'missing': 0, 'freeze': 0}
        self._late_s = self.faults.late_s
        self._garbage_data = None
        self._pending = []          # heap of (due, seq, bytes)
        self._seq = 0
        self._cond = threading.Condition()
        self._master = self._slave = None
        self._slave_path = None
        self._wake_r, self._wake_w = os.pipe()
        self._thread = None
        self._stop = False
        self._unplug_until = None
        self._babble = None         # (until, every, next due, bytes) of babble(); monotonic s
        self._release = False       # release_delayed() asked: send the held answers now
        self._t0 = None

    # -- life cycle -------------------------------------------------------------------
    @property
    def port_path(self):
        """Return the path a driver should open (the link when given, else the pty)."""
        return self.link if self.link else self._slave_path

    @property
    def pty_path(self):
        """Return the current pty slave path (None while unplugged)."""
        return self._slave_path if self._master is not None else None

    @property
    def connected(self):
        """Return True while the pty exists (not unplugged)."""
        return self._master is not None

    def start(self):
        """Create the pty (and link) and start serving in a thread; return self."""
        if self._thread is not None:
            raise RuntimeError('emulator already started')
        self._plug()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name='zstar_emulator', daemon=True)
        self._thread.start()
        return self

    def stop(self):
        """Stop serving, close the pty and remove the link."""
        self._stop = True
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._unplug_now()
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._wake_r = self._wake_w = -1

    def __enter__(self):
        """Start the emulator."""
        return self.start()

    def __exit__(self, *exc):
        """Stop the emulator."""
        self.stop()

    def _plug(self):
        master, slave = os.openpty()
        self._plugs += 1
        self._polls = 0
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_path = os.ttyname(slave)
        if self.link:
            tmp = f'{self.link}.tmp{os.getpid()}'
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            os.symlink(self._slave_path, tmp)
            os.replace(tmp, self.link)

    def _unplug_now(self):
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None
        self._pending.clear()
        self._await_range_digit = False
        self._mode16 = False
        if self.link:
            try:
                os.unlink(self.link)
            except FileNotFoundError:
                pass

    def _wake(self):
        try:
            os.write(self._wake_w, b'!')
        except OSError:
            pass

    # -- fault API (thread-safe; applies to the next sample answers) ------------------
    def inject_garbage(self, count=1, data=None):
        """Precede the next ``count`` sample answers with random bytes (or ``data``)."""
        with self._cond:
            self._once['garbage'] += int(count)
            self._garbage_data = None if data is None else bytes(data)

    def drop_bytes(self, count=1):
        """Lose one random byte of each of the next ``count`` sample answers."""
        with self._cond:
            self._once['lost'] += int(count)

    def delay_answers(self, count=1, seconds=0.2):
        """Delay the next ``count`` sample answers by ``seconds``."""
        with self._cond:
            self._once['late'] += int(count)
            self._late_s = float(seconds)

    def release_delayed(self):
        """Send every delayed answer now, whatever its delay (or the next, if none is held).

        A readiness signal for a test: delay answers by far more than they need, then
        release them once the program under test shows it is running (instead of guessing
        how long it takes to start on a loaded machine).
        """
        with self._cond:
            self._release = True
        self._wake()

    def miss_answers(self, count=1):
        """Do not answer the next ``count`` sample polls."""
        with self._cond:
            self._once['missing'] += int(count)

    def freeze(self, count=1):
        """Repeat the previous sample in the next ``count`` sample answers."""
        with self._cond:
            self._once['freeze'] += int(count)

    def unplug(self, seconds=1.0):
        """Pull the stick out now: the pty and the link vanish, back after ``seconds``."""
        with self._cond:
            self._unplug_until = time.monotonic() + max(0.0, float(seconds))
        self._wake()

    def babble(self, seconds=1.0, every_s=0.01, data=b'?'):
        """Write ``data`` unasked every ``every_s`` for ``seconds`` from now.

        Noise on the line, or a stick stuck in a debug mode: whatever the polls, and the
        answers go on as well. ``seconds`` 0 stops it.
        """
        now = time.monotonic()
        with self._cond:
            self._babble = (now + max(0.0, float(seconds)), max(1e-4, float(every_s)), now,
                            bytes(data))
        self._wake()

    def wait_served(self, count, timeout=1.0):
        """Block until ``count`` sample answers were written; return True if they were."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while len(self.served) < count:
                left = deadline - time.monotonic()
                if left <= 0 or self._stop:
                    return False
                self._cond.wait(left)
        return True

    def served_counts(self, intact_only=True):
        """Return the served samples' counts, (M, 3) uint8, in order of serving."""
        with self._cond:
            idx = [i for i, ok in self.served if ok or not intact_only]
        return self._counts[np.asarray(idx, dtype=int)].reshape(-1, 3)

    def counts(self, index):
        """Return the source counts of sample ``index`` (modulo the length)."""
        return self._counts[int(index) % len(self._counts)]

    # -- the I/O thread ---------------------------------------------------------------
    def _run(self):
        while not self._stop:
            now = time.monotonic()
            if self._unplug_until is not None:
                if self._master is not None:
                    self._unplug_now()
                    self.counters['unplugs'] += 1
                if now < self._unplug_until:
                    self._sleep_wake(self._unplug_until - now)
                    continue
                self._unplug_until = None
                self._plug()
                continue
            timeout = 0.5
            if self._pending:
                timeout = max(0.0, min(timeout, self._pending[0][0] - now))
            timeout = min(timeout, self._babble_now(now))
            try:
                ready, _, _ = select.select([self._master, self._wake_r], [], [], timeout)
            except (OSError, ValueError):
                ready = []
            if self._wake_r in ready:
                try:
                    os.read(self._wake_r, 4096)
                except OSError:
                    pass
            with self._cond:   # (kept until something is held: none is lost)
                release = self._release and bool(self._pending)
                if release:
                    self._release = False
            if release:
                # due now, in the order they were queued (the heap's second key)
                self._pending = [(now, seq, data, record)
                                 for _, seq, data, record in self._pending]
                heapq.heapify(self._pending)
            if self._master is not None and self._master in ready:
                try:
                    data = os.read(self._master, 4096)
                except BlockingIOError:
                    data = b''
                except OSError:
                    data = b''
                for byte in data:
                    self._command(byte)
            self._flush_pending()

    def _babble_now(self, now):
        """Write the babble due by ``now``; return the seconds to its next byte (0.5: none)."""
        with self._cond:
            babble = self._babble
        if babble is None:
            return 0.5
        until, every, due, data = babble
        if now >= until:
            with self._cond:
                self._babble = None
            return 0.5
        if now >= due and self._master is not None:
            try:
                os.write(self._master, data)
                self.counters['babble_bytes'] += len(data)
            except OSError:
                pass
            due = now + every
            with self._cond:
                if self._babble is babble:
                    self._babble = (until, every, due, data)
        return max(0.0, due - now)

    def _sleep_wake(self, seconds):
        try:
            ready, _, _ = select.select([self._wake_r], [], [], seconds)
            if ready:
                os.read(self._wake_r, 4096)
        except (OSError, ValueError):
            time.sleep(min(seconds, 0.05))

    def _send(self, data, delay=0.0, record=None):
        due = time.monotonic() + delay
        self._seq += 1
        heapq.heappush(self._pending, (due, self._seq, bytes(data), record))
        if delay <= 0.0:
            self._flush_pending()

    def _flush_pending(self):
        now = time.monotonic()
        while self._pending and self._pending[0][0] <= now and self._master is not None:
            _, _, data, record = heapq.heappop(self._pending)
            try:
                os.write(self._master, data)
            except OSError:
                continue
            if record is not None:
                with self._cond:
                    self.served.append(record[:2])
                    self.poll_answers.append((record[2], (record[3], record[1])))
                    self.counters['answers'] += 1
                    self._cond.notify_all()

    def _take_fault(self, name, rate):
        """Return 'once' (asked through the API), 'random', or '' (no fault)."""
        if self._once[name] > 0:
            self._once[name] -= 1
            return 'once'
        return 'random' if rate > 0.0 and self._rng.random() < rate else ''

    def _command(self, byte):
        self.counters['commands'] += 1
        if self._await_range_digit:
            self._await_range_digit = False
            try:
                self.g_code = proto.parse_range(bytes((byte,)))
            except proto.ProtocolError:
                self.counters['unknown'] += 1
            return
        cmd = bytes((byte,))
        if cmd == proto.CMD_HANDSHAKE:
            self._mode16 = False
            self._send(proto.ANSWER_HANDSHAKE)
        elif cmd == proto.CMD_EXT_HANDSHAKE:
            if self.zstar3:
                self._mode16 = True
                self._send(proto.ANSWER_ZSTAR3)
            else:
                self._send(proto.ANSWER_ZSTAR)
        elif cmd in (proto.CMD_SAMPLE, proto.CMD_SAMPLE_BUTTONS):
            self._sample(cmd)
        elif cmd == proto.CMD_FACTORY:
            self._send(self.factory_answer)
        elif cmd == proto.CMD_GET_RANGE:
            self._send(proto.encode_range(self.g_code, ascii_digit=self.g_answer == 'ascii'))
        elif cmd == proto.CMD_SET_RANGE:
            self._await_range_digit = True
        elif cmd == proto.CMD_INFO:
            self._send(proto.encode_info(self.info_text))
        elif cmd == proto.CMD_DEBUG_ON:
            self._send(b'debug on\r\n')
        elif cmd == proto.CMD_VENDOR_CAL:
            self._send(b'calibration not supported by the emulator\r\n')
        elif cmd != proto.CMD_DEBUG_OFF:
            self.counters['unknown'] += 1

    def _sample_index(self):
        if self.rate_hz is not None:
            return int((time.monotonic() - self._t0) * self.rate_hz)
        return self._next

    def _sample(self, cmd):
        rates = self.faults
        self._polls += 1
        with self._cond:
            if self._take_fault('missing', rates.missing):
                self.counters['missing'] += 1
                return
            frozen = self._last is not None and self._take_fault('freeze', rates.freeze)
            garbage = self._take_fault('garbage', rates.garbage)
            lost = self._take_fault('lost', rates.lost)
            late = self._take_fault('late', rates.late)
            late_s = self._late_s
        if frozen:
            index = self._last
            self.counters['frozen'] += 1
        else:
            index = self._sample_index() % len(self._counts)
            if self.rate_hz is None:
                self._next += 1
        self._last = index
        x, y, z = (int(v) for v in self._counts[index])
        if self._mode16:
            answer = proto.encode_sample16(x << 8, y << 8, z << 8)
        elif cmd == proto.CMD_SAMPLE_BUTTONS:
            answer = proto.encode_sample_buttons(x, y, z, self.buttons)
        else:
            answer = proto.encode_sample(x, y, z)
        if lost:
            cut = self._rng.randrange(len(answer))
            answer = answer[:cut] + answer[cut + 1:]
            self.counters['lost_bytes'] += 1
        if garbage:
            junk = self._garbage_data if garbage == 'once' else None
            if junk is None:
                junk = bytes(self._rng.randrange(256) for _ in range(max(1, rates.garbage_bytes)))
            answer = junk + answer
            self.counters['garbage_bytes'] += len(junk)
        delay = 0.0
        if late:
            self.counters['late'] += 1
            delay = late_s
        record = (index, not lost, (self._plugs, self._polls), (x, y, z))
        self._send(answer, delay=delay, record=record)


def build_parser():
    """Return the ``zstar_emulator`` argument parser."""
    p = argparse.ArgumentParser(
        prog='zstar_emulator',
        description='A ZSTAR USB stick on a pseudo-terminal. The first line of stdout is '
                    'the path a driver should open.')
    p.add_argument('--scenario', default='showcase', help='simulator scenario (showcase)')
    p.add_argument('--seed', type=int, default=0, help='simulator seed (0)')
    p.add_argument('--bag', default=None, help="serve this bag's /accel/raw instead")
    p.add_argument('--link', default=None, help='stable symlink to the pty (as udev makes)')
    p.add_argument('--rate', type=float, default=None, metavar='HZ',
                   help='advance samples on a clock at HZ (default: one per V answer)')
    p.add_argument('--zstar3', action='store_true',
                   help="answer 'r' with 'z' and switch V to 16-bit frames until 'R'")
    p.add_argument('--g-answer', choices=('ascii', 'binary'), default='ascii',
                   help="answer 'G' with an ASCII digit or a binary value")
    p.add_argument('--garbage', type=float, default=0.0, metavar='P',
                   help='probability of random bytes before a sample answer')
    p.add_argument('--lost', type=float, default=0.0, metavar='P',
                   help='probability of losing one byte of a sample answer')
    p.add_argument('--late', type=float, default=0.0, metavar='P',
                   help='probability of a late sample answer')
    p.add_argument('--late-s', type=float, default=0.2, help='delay of a late answer (s)')
    p.add_argument('--missing', type=float, default=0.0, metavar='P',
                   help='probability of no answer to a poll')
    p.add_argument('--freeze', type=float, default=0.0, metavar='P',
                   help='probability of repeating the previous sample')
    p.add_argument('--fault-seed', type=int, default=0, help='seed of the random faults')
    p.add_argument('--unplug-every', type=float, default=None, metavar='S',
                   help='unplug the stick every S seconds')
    p.add_argument('--unplug-for', type=float, default=1.0, metavar='S',
                   help='stay unplugged for S seconds (1.0)')
    p.add_argument('--bridge', action='store_true',
                   help='also publish /clock, /accel/truth and /activity/label (rclpy, '
                        'simulated time in lockstep with the served samples)')
    p.add_argument('--speed', type=float, default=0.0,
                   help='with --bridge: simulated seconds per real second (0 = as fast as '
                        'the driver polls)')
    return p


def _check_prob(parser, name, value):
    if not 0.0 <= value <= 1.0:
        parser.error(f'--{name} must be a probability in [0, 1], got {value}')


def main(argv=None):
    """Run ``zstar_emulator`` until SIGINT or SIGTERM; return the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    for name in ('garbage', 'lost', 'late', 'missing', 'freeze'):
        _check_prob(parser, name, getattr(args, name))
    for name in ('rate', 'unplug_every'):
        value = getattr(args, name)
        if value is not None and not value > 0:
            parser.error(f'--{name.replace("_", "-")} must be > 0, got {value}')
    for name in ('late_s', 'unplug_for', 'speed'):
        if not getattr(args, name) >= 0:
            parser.error(f'--{name.replace("_", "-")} must be >= 0, got {getattr(args, name)}')
    try:
        recording = load_source(args.scenario, args.seed, args.bag)
    except Exception as exc:  # noqa: BLE001  any unreadable source: one-line reason, exit 2
        sys.stderr.write(f'zstar_emulator: cannot load the source: {exc}\n')
        return 2
    faults = FaultRates(garbage=args.garbage, lost=args.lost, late=args.late,
                        late_s=args.late_s, missing=args.missing, freeze=args.freeze,
                        seed=args.fault_seed)
    emu = ZstarEmulator(recording, link=args.link, zstar3=args.zstar3,
                        g_answer=args.g_answer, rate_hz=args.rate, faults=faults)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    emu.start()
    sys.stdout.write(emu.port_path + '\n')
    sys.stdout.flush()
    bridge = None
    if args.bridge:
        from accel_selfcal.ros.emulator_bridge import run_bridge_in_thread
        bridge = run_bridge_in_thread(emu, speed=args.speed)
    next_unplug = (time.monotonic() + args.unplug_every) if args.unplug_every else None
    try:
        while not stop.is_set():
            stop.wait(0.1)
            if next_unplug is not None and time.monotonic() >= next_unplug:
                emu.unplug(args.unplug_for)
                next_unplug = time.monotonic() + args.unplug_every + args.unplug_for
    finally:
        if bridge is not None:
            bridge.stop()
        emu.stop()
        sys.stderr.write(f'zstar_emulator: served {len(emu.served)} samples, '
                         f'counters {emu.counters}\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
