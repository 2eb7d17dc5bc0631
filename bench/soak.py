"""Soak: every serial fault at 10 % plus an unplug every 30 s, through driver and calibrator.

emulator (garbage, lost byte, late, missing, frozen answers at 10 % each; unplugged for 1 s
every 30 s) -> zstar_driver -> calibrator -> a checker that compares every published raw
sample and every calibrated sample with what the stick served for that poll. All in one
process on a private (discovery-off) context. The state is saved every 5 s and restored
by a calibrator restarted half-way. Ends with one JSON line (bench/_results.py) holding
``served``, ``published``, ``calibrated``, ``misframed``, ``stale``, ``lost_counted``,
``lost_uncounted`` (must be 0: every served answer's poll published or counted by the
driver, every published sample received or counted by the calibrator's stamps, every
received one published or dropped and counted), ``saves``, ``restores``, ``rss_start_bytes``,
``rss_end_bytes``. 10 minutes by default::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=15 \\
        nice .venv/bin/python bench/soak.py [--duration SECONDS] [--rate HZ]
"""
import argparse
import pathlib
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _proc import rss_bytes  # noqa: E402
from _results import Results  # noqa: E402


def indexed_recording(n=20000):
    """A source whose x, y counts encode the sample index (a wrong sample shows)."""
    from accel_selfcal.zstar.emulator import synthetic_recording
    rec = synthetic_recording(n=n)
    k = np.arange(n)
    rec.raw[:, 0] = 100 + k % 50
    rec.raw[:, 1] = 100 + (k // 50) % 50
    return rec


#: Driver counters that account for a poll whose answer was not published (and published).
_POLL_OUTCOMES = ('published', 'timeouts', 'unpaired')


def _keep_by_stamp(store):
    """Return an Imu callback that keeps the message's acceleration in ``store`` by stamp."""
    from accel_selfcal.ros.conversions import stamp_to_ns

    def keep(msg):
        a = msg.linear_acceleration
        store[stamp_to_ns(msg.header.stamp)] = (a.x, a.y, a.z)
    return keep


class Chain:
    """Emulator, driver, calibrator and checker on one executor."""

    def __init__(self, ctx, rate, state_file, faults):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import Imu
        from accel_selfcal.ros.conversions import calibrated_qos, sensor_sub_qos
        from accel_selfcal.ros.driver_node import ZstarDriverNode
        from accel_selfcal.zstar.emulator import ZstarEmulator
        self.ctx, self.state_file = ctx, state_file
        # a stable link, as udev makes: after an unplug the pty number may be reused by
        # another program's pty, and the driver must follow this stick, not that one
        link = str(pathlib.Path(state_file).parent / 'zstar')
        self.emu = ZstarEmulator(indexed_recording(), link=link, faults=faults).start()
        self.driver = ZstarDriverNode(context=ctx, parameter_overrides=[
            Parameter('port', value=self.emu.port_path), Parameter('rate_hz', value=rate)])
        self.poll_of_stamp = {}        # driver stamp -> (connection, poll in connection)
        self._poll0 = 0
        # The stick's side of a poll: (its plug, its poll count in that plug). The driver
        # may connect twice in one plug (2 s of silence reconnects), so its own connect
        # count is not the stick's; at a connect no poll is in flight, so the stick's
        # count then is where this connection's polls start.
        # (the first connect may run before _connect is wrapped: the stick's first plug)
        self._plug, self._stick_polls0 = self.emu._plugs, 0
        connect, emit = self.driver._connect, self.driver._emit

        def on_connect():
            connect()
            self._poll0 = self.driver.counters['polls']
            self._plug, self._stick_polls0 = self.emu._plugs, self.emu._polls

        def on_emit(stamp, sample):
            emit(stamp, sample)
            self.poll_of_stamp[self.driver._last_stamp] = (
                *self.poll_key(), tuple(sample.counts))
        self.driver._connect, self.driver._emit = on_connect, on_emit
        # Each poll's outcome, by the driver's own counters: published, or a counted
        # timeout, unpaired answer or disconnect (None: a poll no counter accounts for).
        self.poll_outcome = {}
        poll_once = self.driver._poll_once

        def on_poll():
            c = self.driver.counters
            before = {k: c[k] for k in _POLL_OUTCOMES + ('polls',)}
            failed = False
            try:
                poll_once()
            except BaseException:
                failed = True       # the driver's worker counts it as a disconnect
                raise
            finally:
                if c['polls'] > before['polls']:
                    moved = [k for k in _POLL_OUTCOMES if c[k] > before[k]]
                    self.poll_outcome[self.poll_key()] = (
                        moved[0] if moved else 'disconnects' if failed else None)
        self.driver._poll_once = on_poll
        self.checker = rclpy.create_node('soak_checker', context=ctx)
        self.raw, self.cal = {}, {}
        self.checker.create_subscription(Imu, 'accel/raw', _keep_by_stamp(self.raw),
                                         sensor_sub_qos(5000))
        self.checker.create_subscription(Imu, 'accel/calibrated', _keep_by_stamp(self.cal),
                                         calibrated_qos(5000))
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.driver)
        self.executor.add_node(self.checker)
        self.calibrator = None
        self.cal_totals = {'received': 0, 'published': 0, 'dropped': 0, 'lost_estimate': 0,
                           'saves': 0, 'save_failures': 0}
        self.restores = 0
        self.start_calibrator()

    def poll_key(self):
        """Return the stick's (plug, poll) of the driver's latest poll."""
        return (self._plug,
                self._stick_polls0 + self.driver.counters['polls'] - self._poll0)

    def start_calibrator(self):
        from rclpy.parameter import Parameter
        from accel_selfcal.ros.calibrator_node import CalibratorNode, DROP_KINDS
        self._drop_kinds = DROP_KINDS
        existed = pathlib.Path(self.state_file).exists()
        self.calibrator = CalibratorNode(context=self.ctx, parameter_overrides=[
            Parameter('state_file', value=self.state_file),
            Parameter('save_period_s', value=5.0), Parameter('warmup_windows', value=2)])
        self.restores += int(existed and self.calibrator._pipeline.detector.samples_seen > 0)
        self.executor.add_node(self.calibrator)

    def stop_calibrator(self):
        node, self.calibrator = self.calibrator, None
        self.executor.remove_node(node)
        node.destroy_node()         # saves
        c = node.counters()
        self.cal_totals['received'] += c['received']
        self.cal_totals['published'] += c['published']
        self.cal_totals['dropped'] += sum(c[k] for k in self._drop_kinds)
        self.cal_totals['lost_estimate'] += c['lost_estimate']
        self.cal_totals['saves'] += node._saves
        self.cal_totals['save_failures'] += node._save_failures

    def spin(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        self.stop_calibrator()
        self.driver.destroy_node()
        self.spin(0.5)
        self.executor.shutdown(timeout_sec=1.0)
        self.checker.destroy_node()
        self.emu.stop()


def check(chain):
    """Return the soak's figures from what was served, published and calibrated."""
    answers = dict(chain.emu.poll_answers)
    intact_by_conn = {}
    for (conn, _), (counts, ok) in chain.emu.poll_answers:
        if ok:
            intact_by_conn.setdefault(conn, set()).add(counts)
    misframed = stale = 0
    examples = []
    for stamp, (conn, poll, counts) in sorted(chain.poll_of_stamp.items()):
        answer = answers.get((conn, poll))
        if answer == (counts, True):
            continue
        if counts in intact_by_conn.get(conn, ()):
            stale += 1        # a real answer, published for the wrong poll (wrong stamp)
        else:
            misframed += 1    # a sample the stick never sent
        if len(examples) < 5:
            examples.append({'connection': conn, 'poll': poll, 'published': list(counts),
                             'served': None if answer is None else [list(answer[0]),
                                                                    answer[1]]})
    # every calibrated sample: its stamp is a published raw one, its value finite and sane
    bad_cal = sum(1 for stamp, g in chain.cal.items()
                  if stamp not in chain.poll_of_stamp or not np.all(np.isfinite(g))
                  or np.max(np.abs(g)) > 20.0)
    d = chain.driver.counters
    served = len(chain.emu.served)
    published = d['published']
    tot = chain.cal_totals
    # stick -> driver, poll by poll: every served answer belongs to a poll the driver
    # published, or counted as a timeout (a cut, lost or late answer), an unpaired or
    # ambiguous answer, or a disconnect. (Counting frames instead, late + cut + ambiguous
    # + a guess per unplug, missed answers garbled past recognition under heavy faults:
    # their polls were counted as timeouts all along.)
    outcomes = chain.poll_outcome
    driver_uncounted = sum(1 for key, _ in chain.emu.poll_answers
                           if outcomes.get(key, None) is None)
    polls_uncounted = sum(1 for v in outcomes.values() if v is None)
    # driver -> calibrator -> checker
    transport_lost = max(0, published - tot['received'])
    transport_uncounted = max(0, transport_lost - tot['lost_estimate'])
    cal_uncounted = max(0, tot['received'] - tot['published'] - tot['dropped'])
    checker_uncounted = max(0, tot['published'] - len(chain.cal))
    lost_counted = (sum(1 for key, _ in chain.emu.poll_answers
                        if outcomes.get(key) not in (None, 'published'))
                    + (transport_lost - transport_uncounted) + tot['dropped'])
    return {
        'served': served, 'published': published, 'calibrated': len(chain.cal),
        'misframed': misframed, 'stale': stale, 'calibrated_not_sane': bad_cal,
        'lost_counted': int(lost_counted),
        'lost_uncounted': int(driver_uncounted + transport_uncounted + cal_uncounted
                              + checker_uncounted),
        'polls_uncounted': int(polls_uncounted),
        'uncounted_by_stage': {'driver': int(driver_uncounted),
                               'transport': int(transport_uncounted),
                               'calibrator': int(cal_uncounted),
                               'checker': int(checker_uncounted)},
        'saves': tot['saves'], 'save_failures': tot['save_failures'],
        'restores': chain.restores, 'wrong_examples': examples,
        'driver': {k: d[k] for k in ('polls', 'timeouts', 'unpaired', 'late_frames',
                                     'cut_answers', 'ambiguous', 'resyncs', 'polls_held',
                                     'disconnects', 'connects')},
        'emulator': dict(chain.emu.counters),
    }


def main(argv=None):
    """Run the soak; return 0 (the figures say whether it held)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0, metavar='SECONDS',
                        help='soak length (default 600 s = 10 minutes)')
    parser.add_argument('--rate', type=float, default=20.0, help='poll rate in Hz (20)')
    parser.add_argument('--fault', type=float, default=0.1, help='each fault rate (0.1)')
    parser.add_argument('--unplug-every', type=float, default=30.0, help='seconds (30)')
    parser.add_argument('--name', default=None,
                        help='result file name (default: soak, or soak_heavy when a fault '
                             'or unplug option differs from its default)')
    args = parser.parse_args(argv)
    name = args.name or ('soak' if (args.fault, args.unplug_every) == (0.1, 30.0)
                         else 'soak_heavy')
    from accel_selfcal.ros.context import private_context
    from accel_selfcal.zstar.emulator import FaultRates
    faults = FaultRates(garbage=args.fault, lost=args.fault, late=args.fault,
                        missing=args.fault, freeze=args.fault, seed=15)
    with Results(name) as res:
        ctx = private_context(signal_handlers=False)
        state = str(pathlib.Path(tempfile.mkdtemp(prefix='soak_')) / 'state.json')
        chain = Chain(ctx, args.rate, state, faults)
        rss_start = None
        t0 = time.monotonic()
        next_unplug = t0 + args.unplug_every
        restarted = False
        try:
            while time.monotonic() - t0 < args.duration:
                chain.spin(0.5)
                now = time.monotonic()
                if rss_start is None and now - t0 > min(30.0, args.duration / 4):
                    rss_start = rss_bytes()   # after start-up allocations settled
                if now >= next_unplug:
                    chain.emu.unplug(1.0)
                    next_unplug = now + args.unplug_every
                if not restarted and now - t0 > args.duration / 2:
                    chain.stop_calibrator()   # saves; the new one restores
                    chain.start_calibrator()
                    restarted = True
        finally:
            rss_end = rss_bytes()
            chain.close()
            ctx.try_shutdown()
        figures = check(chain)
        figures.update(rss_start_bytes=rss_start or rss_end, rss_end_bytes=rss_end,
                       duration_s=args.duration, rate_hz=args.rate, fault_rate=args.fault)
        res.report(figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
