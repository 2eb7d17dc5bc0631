"""Generate the bundled bags of ``bags/``: ``python -m accel_selfcal.tools.make_bags [NAME ...]``.

``showcase``, ``rotational`` and ``drift`` are recorded through the real pipeline, in one
process and one private context (discovery off): the simulator's recording is served by
a :class:`ZstarEmulator` on a pty, read by the real :class:`ZstarDriverNode` with
``use_sim_time``, and stored by the real :class:`Recorder`, while an
:class:`EmulatorBridge` steps ``/clock`` in lockstep (faster than real time, stamps
exactly t_0 + k * 50 ms) and publishes ``/accel/truth``, ``/activity/label`` and, once a
simulated second, ``/accel/temperature`` (the simulated world's body thermistor: the
ZSTAR has no thermometer). The bridge waits at each step until the recorder has the
sample's raw, truth, label and temperature messages, so what the recorder stamps at
receipt on the sim clock (labels, the factory calibration) lands on the sample it
belongs to. Every bag is read back and checked against its source (samples, stamps,
counts, truth, labels, temperature, factory); a mismatch raises :class:`BagCheckError`
and the bag is removed.

``faults`` is written directly with :class:`accel_selfcal.bag.BagWriter`: good samples
with the bad input no driver would produce placed at the indices of :data:`FAULTS`.

Not an ``accel-selfcal`` subcommand: a maintainer's tool. bags/README.md says which
command regenerates which bag.
"""
import argparse
import json
import math
import shutil
import sys
import threading
import time
from pathlib import Path

import numpy as np

from accel_selfcal.bag import BagWriter, read_recording, schema
from accel_selfcal.bag.writer import add_metadata_records, typestore

#: Where the bags go by default (the repository's bags/).
DEFAULT_OUT = Path(__file__).resolve().parents[2] / 'bags'

#: The seed of the bundled sensor: the same sensor in every bag.
SEED = 1

#: Length of the drift bag (s): the scenario's temperature cycle spans the whole
#: duration (sin^2 from 21 degC up to the peak and back), so 1 h holds a whole cycle,
#: with two or three rest-and-wear rounds, in about 5 MB, replayed in seconds.
DRIFT_DURATION_S = 3600.0

#: bag name -> (scenario, duration in s or None for the natural length).
RECORDED = {
    'showcase': ('showcase', None),
    'rotational': ('rotational', None),
    'drift': ('drift', DRIFT_DURATION_S),
}

#: Where simulated time starts in recorded bags (the bridge's t_0).
START_NS = 1_000_000_000
PERIOD_NS = 50_000_000

#: Period of the recorded ``/accel/temperature`` (ns): 1 Hz, a wearable thermometer's
#: rate; the simulator's temperature is linear between knots 10 s apart, so the 1 Hz
#: messages interpolated linearly give back its value at every sample.
TEMPERATURE_PERIOD_NS = 1_000_000_000

#: The driver's answer timeout (s of wall time) while recording: under sim time the
#: clock waits for the answer, so a loaded host only slows the recording down.
READ_TIMEOUT_S = 1.0

#: Length of the faults bag's good data (s of the showcase, same sensor).
FAULTS_DURATION_S = 120.0

#: The faults bag: raw message index -> (kind the calibrator counts, what is wrong).
#: Indices are positions among the /accel/raw messages of the bag.
FAULTS = {
    300: ('non_finite', 'x is NaN'),
    301: ('non_finite', 'y is +inf'),
    302: ('non_finite', 'z is -inf'),
    400: ('out_of_range', 'x = 256.0 (above 255)'),
    401: ('out_of_range', 'y = -1.0 (below 0)'),
    402: ('out_of_range', 'z = 1e6'),
    500: ('frame_id', "frame_id 'other_link' instead of 'accel_link'"),
    600: ('backwards_stamp', 'stamp 20 ms before the previous one'),
    700: ('repeated_stamp', 'stamp equal to the previous one'),
    800: ('malformed', 'Imu CDR cut to 100 bytes'),
    801: ('malformed', '12 bytes of 0xff (not an Imu)'),
    900: ('gap', 'stamps jump 10 s ahead (an event, the sample itself is kept)'),
}

#: Every bag this tool makes, in order.
NAMES = tuple(RECORDED) + ('faults',)


class BagCheckError(RuntimeError):
    """A recorded bag does not match its source."""


def source_recording(name):
    """Return the simulated recording a recorded bag is made from."""
    from accel_selfcal.sim.scenarios import simulate
    scenario, duration = RECORDED[name]
    return simulate(scenario, seed=SEED, duration=duration)


# -- recording through the pipeline ---------------------------------------------------------


def _wait(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise BagCheckError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(0.0002)


def record_pipeline(recording, out, step_timeout_s=10.0, progress=None, calibrator=None):
    """Record ``recording`` through emulator -> driver -> recorder with the bridge's clock.

    Parameters
    ----------
    recording : Recording
        The source: served sample by sample by the emulator; its truth and labels are
        published by the bridge.
    out : str or Path
        Bag directory to create.
    step_timeout_s : float
        Real seconds one lockstep step (poll, answer, recorder) may take at most.
    progress : callable, optional
        ``progress(done, total)``, called every 1000 samples.
    calibrator : dict, optional
        When given, the real :class:`CalibratorNode` runs in the chain too, with these
        parameter overrides, and its ``/accel/calibrated``, ``/accel/active`` (on
        change) and ``/accel/activity_window`` are recorded (every step then waits for
        the calibrated sample and the windows published so far as well).

    Returns
    -------
    dict
        ``samples``, ``elapsed_s``, ``samples_per_s``, ``driver`` (its counters),
        ``bridge_timeouts``, ``recorded`` (messages per topic) and, with a calibrator,
        ``calibrator`` (its counters).

    Raises
    ------
    BagCheckError
        When the pipeline does not start, stalls, or loses a message.
    """
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from accel_selfcal.ros.driver_node import ZstarDriverNode
    from accel_selfcal.ros.emulator_bridge import EmulatorBridge
    from accel_selfcal.ros.recorder import Recorder
    from accel_selfcal.zstar.emulator import ZstarEmulator

    total = len(recording)
    sim = [Parameter('use_sim_time', value=True)]
    topics = ['accel/raw', 'accel/factory_calibration', 'accel/truth', 'activity/label',
              'accel/temperature']
    if calibrator is not None:
        topics += ['accel/calibrated', 'accel/active', 'accel/activity_window']
    from accel_selfcal.ros.context import private_context
    ctx = private_context()
    emulator = ZstarEmulator(recording).start()
    executor = SingleThreadedExecutor(context=ctx)
    chain = _Chain(ctx, executor)
    try:
        recorder = chain.add(Recorder(out, topics=topics, context=ctx,
                                      parameter_overrides=sim))
        if calibrator is not None:
            from accel_selfcal.ros.calibrator_node import CalibratorNode
            cal_node = chain.add(CalibratorNode(context=ctx, parameter_overrides=[
                Parameter(k, value=v) for k, v in calibrator.items()]))
        watch = _StepWatch(recording, recorder, step_timeout_s, progress)
        if calibrator is not None:
            watch.calibrator = cal_node
        bridge = chain.add(EmulatorBridge(emulator, start_ns=START_NS,
                                          step_timeout_s=step_timeout_s,
                                          on_sample=watch.on_sample, max_samples=total,
                                          temperature_period_s=TEMPERATURE_PERIOD_NS * 1e-9,
                                          context=ctx))
        watch.bridge = bridge
        chain.start()
        chain.set_recorder_clock(recorder, START_NS)
        # the driver connects now: its latched factory calibration is stamped t_0
        driver = chain.add(ZstarDriverNode(context=ctx, parameter_overrides=sim + [
            Parameter('port', value=emulator.port_path),
            Parameter('read_timeout_s', value=READ_TIMEOUT_S)]))
        watch.driver = driver
        _wait(lambda: driver.connected, 10.0, 'the driver to connect')
        _wait(lambda: len(recorder.subscribed()) == len(topics) and
              recorder.counts()['/accel/factory_calibration'] == 1, 10.0,
              'the recorder to subscribe to every topic')
        if calibrator is not None:
            from accel_selfcal.ros.replayer import node_calibration
            _wait(lambda: node_calibration(cal_node).method == 'factory', 5.0,
                  'the calibrator to take the factory calibration as its prior')
        t_start = time.monotonic()
        bridge.start()
        while not bridge.done.wait(0.5):
            pass
        elapsed = time.monotonic() - t_start
        if watch.failure:
            raise BagCheckError(watch.failure[0])
        if len(bridge.stamps) != total:
            raise BagCheckError(f'the bridge stopped after {len(bridge.stamps)} of '
                                f'{total} samples')
        result = {'samples': total, 'elapsed_s': round(elapsed, 2),
                  'samples_per_s': round(total / elapsed, 1),
                  'driver': dict(driver.counters), 'bridge_timeouts': bridge.timeouts,
                  'temperatures': bridge.temperatures, 'recorded': recorder.counts()}
        if calibrator is not None:
            result['calibrator'] = cal_node.counters()
    finally:
        chain.close()
        emulator.stop()
        ctx.try_shutdown()
    return result


class _Chain:
    """The nodes of a recording on one executor spun in a thread; closed in reverse."""

    def __init__(self, ctx, executor):
        self.ctx = ctx
        self.executor = executor
        self.nodes = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='make_bags_spin',
                                        daemon=True)

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def start(self):
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set() and self.ctx.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001  shutting down under the spin
                if not self._stop.is_set():
                    raise

    def set_recorder_clock(self, recorder, t_ns):
        """Publish ``/clock`` = t_ns until the recorder's sim clock reads it."""
        import rclpy
        from rosgraph_msgs.msg import Clock

        from accel_selfcal.ros.conversions import ns_to_stamp
        node = self.add(rclpy.create_node('make_bags_clock', context=self.ctx))
        pub = node.create_publisher(Clock, '/clock', 10)
        msg = Clock()
        msg.clock = ns_to_stamp(t_ns)
        deadline = time.monotonic() + 5.0
        while recorder.get_clock().now().nanoseconds != t_ns:
            pub.publish(msg)
            if time.monotonic() > deadline:
                raise BagCheckError('the recorder never took the first /clock')
            time.sleep(0.01)

    def close(self):
        for node in reversed(self.nodes):
            stop = getattr(node, 'stop', None)   # the bridge's loop
            if callable(stop):
                stop()
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        for node in reversed(self.nodes):
            node.destroy_node()                  # the recorder closes its bag here
        self.executor.shutdown(timeout_sec=1.0)


class _StepWatch:
    """The bridge's ``on_sample``: wait until the recorder has sample k on every topic."""

    def __init__(self, recording, recorder, timeout_s, progress):
        self.labels = (None if recording.labels is None
                       else np.asarray(recording.labels, dtype=object))
        self.total = len(recording)
        self.recorder = recorder
        self.timeout_s = timeout_s
        self.progress = progress
        self.label_changes = 0
        self.failure = []
        self.bridge = self.driver = self.calibrator = None

    def on_sample(self, t_ns, index):
        k = len(self.bridge.stamps)
        labels = self.labels
        if labels is not None and (index == 0 or labels[index] != labels[index - 1]):
            self.label_changes += 1
        want = {'/accel/raw': k, '/accel/truth': k, '/activity/label': self.label_changes,
                '/accel/calibrated': k, '/accel/temperature': self.bridge.temperatures}
        if self.calibrator is not None:   # accel/active is on change: no count to wait for
            want['/accel/activity_window'] = self.calibrator.windows_published
        counts = self.recorder.counts

        def done():
            got = counts()
            return all(got[name] >= n for name, n in want.items() if name in got)
        try:
            _wait(done, self.timeout_s, f'the recorder to have sample {k - 1} (t = {t_ns} ns)')
        except BagCheckError as exc:
            driver = None if self.driver is None else dict(self.driver.counters)
            self.failure.append(f'{exc}; recorded {counts()}, driver {driver}, bridge '
                                f'timeouts {self.bridge.timeouts}')
            return False
        if self.progress is not None and k % 1000 == 0:
            self.progress(k, self.total)
        return True


def recording_record(recording, start_ns=START_NS):
    """Return the ``accel_selfcal.recording`` MCAP record of a recorded bag."""
    meta = dict(recording.meta or {})
    meta['t0_ns'] = int(start_ns)     # samples are stamped from the bridge's t_0
    meta['recorded_by'] = ('accel_selfcal.tools.make_bags: ZstarEmulator (pty) -> '
                           'zstar_driver (use_sim_time) -> Recorder, EmulatorBridge clock')
    record = {'format': '1', 'samples': str(len(recording)),
              'rate_hz': repr(float(recording.rate_hz)), 'frame_id': schema.DEFAULT_FRAME_ID,
              'meta': json.dumps(meta)}
    if recording.true_calibration is not None:
        record['true_calibration'] = json.dumps(recording.true_calibration.to_dict())
    if recording.factory is not None:
        record['factory_calibration'] = json.dumps(recording.factory.to_dict())
    return record


def check_recorded(path, source, start_ns=START_NS):
    """Check a recorded bag against its source; return the Recording read back.

    Raises
    ------
    BagCheckError
        With every mismatch found: sample count, stamps not exactly t_0 + k * 50 ms,
        counts, truth not paired 1:1 or not equal, labels, temperature messages (count,
        stamps, values), factory calibration.
    """
    rec = read_recording(path)
    n = len(source)
    problems = []
    if len(rec) != n:
        problems.append(f'{len(rec)} raw samples, source has {n}')
    else:
        expected = start_ns + np.arange(n, dtype=np.int64) * PERIOD_NS
        bad = np.flatnonzero(rec.t_ns != expected)
        if bad.size:
            problems.append(f'{bad.size} stamps off the 20 Hz grid, first at index '
                            f'{bad[0]} ({rec.t_ns[bad[0]]} ns)')
        if not np.array_equal(np.asarray(rec.raw, dtype=float),
                              np.asarray(source.raw, dtype=float)):
            problems.append('raw counts differ from the source')
        if rec.truth_g is None or rec.meta.get('truth_unpaired'):
            problems.append(f'truth not paired 1:1 ({rec.meta.get("truth_unpaired")} '
                            'unpaired)')
        elif not np.allclose(rec.truth_g, source.truth_g, rtol=0, atol=1e-12):
            problems.append('truth differs from the source')
        if source.labels is not None:
            if rec.labels is None:
                problems.append('no labels')
            else:
                wrong = np.flatnonzero(np.asarray(rec.labels) != np.asarray(source.labels))
                if wrong.size:
                    problems.append(f'{wrong.size} labels differ, first at {wrong[0]}')
    problems += _check_temperature(rec, source, start_ns)
    topics = rec.meta.get('topics', {})
    if topics.get(schema.FACTORY_TOPIC) != 1:
        problems.append(f'{topics.get(schema.FACTORY_TOPIC)} factory messages, expected 1')
    if rec.factory is None or source.factory is None or not (
            np.allclose(rec.factory.offset, np.rint(source.factory.offset))
            and np.allclose(rec.factory.offset + rec.factory.sensitivity,
                            np.rint(source.factory.offset + source.factory.sensitivity))):
        problems.append('factory calibration differs from the device K answer')
    if any(rec.meta.get('dropped', {}).values()):
        problems.append(f'undecodable messages: {rec.meta["dropped"]}')
    if problems:
        raise BagCheckError(f'{path}: ' + '; '.join(problems))
    return rec


def _check_temperature(rec, source, start_ns):
    """Return the problems of a recorded bag's ``/accel/temperature`` (a list, [] if none).

    One message a :data:`TEMPERATURE_PERIOD_NS` from t_0, stamped on the sample grid,
    each value the simulator's temperature at its sample (exactly: both are float64),
    and the per-sample temperature read back within 1e-9 degC of the simulator's up to
    the last message (the simulator's is linear between knots 10 s apart, which the
    1 Hz messages include), the last value after it.
    """
    from accel_selfcal.ros.emulator_bridge import recording_temperature
    want = recording_temperature(source)
    if want is None:
        return []
    problems = []
    every = TEMPERATURE_PERIOD_NS // PERIOD_NS
    index = np.arange(0, len(source), every)
    got = rec.meta.get('temperature_messages')
    if got is None:
        return ['no /accel/temperature']
    if len(got['t_ns']) != index.size:
        return [f'{len(got["t_ns"])} temperature messages, expected {index.size}']
    if not np.array_equal(got['t_ns'], start_ns + index * PERIOD_NS):
        problems.append('temperature stamps off the 1 Hz grid')
    if not np.array_equal(got['degc'], want[index]):
        problems.append('temperature values differ from the simulator\'s')
    inside = slice(0, index[-1] + 1)   # after the last message the reader holds its value
    if rec.temperature is None or not (
            np.allclose(rec.temperature[inside], want[inside], rtol=0, atol=1e-9)
            and np.all(rec.temperature[inside.stop:] == want[index[-1]])):
        problems.append('the per-sample temperature read back differs from the simulator\'s')
    return problems


def make_recorded(name, out_dir, progress=None):
    """Record bag ``name`` (showcase, rotational, drift) into ``out_dir/name``; check it.

    Returns
    -------
    dict
        What :func:`record_pipeline` returns, plus ``path`` and ``bytes``.
    """
    source = source_recording(name)
    path = Path(out_dir) / name
    if path.exists():
        shutil.rmtree(path)
    try:
        result = record_pipeline(source, path, progress=progress)
        for mcap in sorted(path.glob('*.mcap')):
            add_metadata_records(mcap, {schema.RECORDING_RECORD: recording_record(source)})
        check_recorded(path, source)
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)
        raise
    result.update(path=str(path), bytes=_size(path))
    return result


# -- the faults bag ---------------------------------------------------------------------

def faults_messages(source):
    """Return the faults bag's ``/accel/raw`` messages: a list of (bag time ns, CDR bytes).

    Message ``i`` is the source's sample ``i`` at bag time t_0 + i * 50 ms (plus 10 s from
    the gap on), header stamp the same, except at the indices of :data:`FAULTS`, which
    carry the fault described there. Bag times always increase, so a reader or a replay
    delivers the messages in this order and the stamp faults reach the calibrator.
    """
    n = len(source)
    t_bag = START_NS + np.arange(n, dtype=np.int64) * PERIOD_NS
    gap_at = next(i for i, (kind, _) in FAULTS.items() if kind == 'gap')
    t_bag[gap_at:] += 10_000_000_000
    t_hdr = t_bag.copy()
    t_hdr[600] = t_hdr[599] - 20_000_000
    t_hdr[700] = t_hdr[699]
    raw = np.asarray(source.raw, dtype=float).copy()
    raw[300, 0] = math.nan
    raw[301, 1] = math.inf
    raw[302, 2] = -math.inf
    raw[400, 0] = 256.0
    raw[401, 1] = -1.0
    raw[402, 2] = 1e6
    good = schema.encode_imu_block(t_hdr, raw, schema.DEFAULT_FRAME_ID)
    other = schema.encode_imu_block(t_hdr[500:501], raw[500:501], 'other_link')
    out = []
    for i in range(n):
        data = good[i].tobytes()
        if i == 500:
            data = other[0].tobytes()
        elif i == 800:
            data = data[:100]
        elif i == 801:
            data = b'\xff' * 12
        out.append((int(t_bag[i]), data))
    return out


def make_faults(out_dir):
    """Write the ``faults`` bag into ``out_dir/faults``; return its figures.

    Besides ``/accel/raw`` it carries ``/accel/factory_calibration`` (once, first) and
    ``/activity/label`` (at each change); no truth, since the faulty stamps could not
    pair with it.
    """
    from accel_selfcal.sim.scenarios import simulate
    source = simulate('showcase', seed=SEED, duration=FAULTS_DURATION_S)
    path = Path(out_dir) / 'faults'
    if path.exists():
        shutil.rmtree(path)
    messages = faults_messages(source)
    store = typestore()
    t0 = time.monotonic()
    fac = source.factory
    array = store.types[schema.FLOAT64_ARRAY_TYPE](
        layout=store.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
        data=np.concatenate([fac.offset, fac.sensitivity]).astype(np.float64))
    labels = np.asarray(source.labels, dtype=object)
    string = store.types[schema.STRING_TYPE]
    meta = dict(source.meta)
    meta.update(t0_ns=START_NS, faults={str(i): list(v) for i, v in FAULTS.items()})
    record = recording_record(source)
    record['meta'] = json.dumps(meta)
    try:
        with BagWriter(path, {schema.RECORDING_RECORD: record}) as bag:
            for topic, msgtype in ((schema.FACTORY_TOPIC, schema.FLOAT64_ARRAY_TYPE),
                                   (schema.LABEL_TOPIC, schema.STRING_TYPE),
                                   (schema.RAW_TOPIC, schema.IMU_TYPE)):
                bag.add_topic(topic, msgtype)
            bag.write(schema.FACTORY_TOPIC, messages[0][0],
                      store.serialize_cdr(array, schema.FLOAT64_ARRAY_TYPE))
            for i, (t, data) in enumerate(messages):
                if i == 0 or labels[i] != labels[i - 1]:
                    bag.write(schema.LABEL_TOPIC, t, store.serialize_cdr(
                        string(data=str(labels[i])), schema.STRING_TYPE))
                bag.write(schema.RAW_TOPIC, t, data)
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)
        raise
    elapsed = time.monotonic() - t0
    return {'samples': len(messages), 'elapsed_s': round(elapsed, 2), 'path': str(path),
            'bytes': _size(path), 'faults': len(FAULTS)}


def _size(path):
    return sum(f.stat().st_size for f in Path(path).rglob('*') if f.is_file())


# -- the README table -----------------------------------------------------------------------

#: Columns of :func:`evaluation_table`: (header, key of a method's entry).
_TABLE_COLUMNS = (('vs truth', 'error_vs_truth_g'), ('vs reference', 'error_vs_reference_g'),
                  ('lying', 'lying_error_g'), ('still window', 'still_window_error_g'))


def evaluation_table(out_dir=DEFAULT_OUT, names=tuple(RECORDED)):
    """Return the markdown table of the bundled bags' evaluation (bags/README.md).

    Each bag is evaluated as ``accel-selfcal evaluate BAG --reference bags/rotational``
    does (the rotational bag itself without a reference); ``streaming`` is the core
    pipeline run as the calibrator node runs it. Errors in g; ``-`` where the bag cannot
    give a figure.
    """
    from accel_selfcal.evaluation import evaluate_recording
    out_dir = Path(out_dir)
    reference = read_recording(out_dir / 'rotational')
    head = ['bag', 'method'] + [h for h, _ in _TABLE_COLUMNS] + ['detector agreement']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + ' --- |' * len(head)]
    for name in names:
        rec = read_recording(out_dir / name)
        report = evaluate_recording(rec, reference=None if name == 'rotational'
                                    else reference, name=name).report
        det = report['detector']
        for method, entry in report['methods'].items():
            agree = det['streaming_agreement_with_labels' if method == 'streaming'
                        else 'agreement_with_labels']
            cells = [name, method] + [_cell(entry.get(key)) for _, key in _TABLE_COLUMNS]
            cells.append(_cell(agree))
            lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def _cell(value, digits=3):
    return '-' if value is None else f'{value:.{digits}f}'


# -- command line ---------------------------------------------------------------------------

def build_parser():
    """Return the argument parser of ``python -m accel_selfcal.tools.make_bags``."""
    p = argparse.ArgumentParser(
        prog='python -m accel_selfcal.tools.make_bags',
        description='Regenerate the bundled bags (all, or the ones named).')
    p.add_argument('names', nargs='*', metavar='NAME', help=f'any of {", ".join(NAMES)}')
    p.add_argument('--out', type=Path, default=DEFAULT_OUT,
                   help=f'directory of the bags (default {DEFAULT_OUT})')
    p.add_argument('--table', action='store_true',
                   help='make nothing: print the markdown evaluation table of the bags')
    return p


def main(argv=None):
    """Make the bags asked for; print one JSON line of figures per bag; return 0, 1 or 2."""
    args = build_parser().parse_args(argv)
    if args.table:
        try:
            sys.stdout.write(evaluation_table(args.out))
        except ValueError as exc:          # BagError: a bag is missing or unreadable
            sys.stderr.write(f'make_bags: {exc}\n')
            return 2
        return 0
    names = args.names or list(NAMES)
    unknown = [n for n in names if n not in NAMES]
    if unknown:
        sys.stderr.write(f'make_bags: unknown bag {", ".join(unknown)}; choose from '
                         f'{", ".join(NAMES)}\n')
        return 2
    args.out.mkdir(parents=True, exist_ok=True)

    def progress(done, total):
        sys.stderr.write(f'\r  {done}/{total} samples')
        sys.stderr.flush()

    for name in names:
        sys.stderr.write(f'{name}: ...\n')
        try:
            if name == 'faults':
                result = make_faults(args.out)
            else:
                result = make_recorded(name, args.out, progress=progress)
                sys.stderr.write('\n')
        except BagCheckError as exc:
            sys.stderr.write(f'\nmake_bags: {name}: {exc}\n')
            return 1
        print(json.dumps({'bag': name, **result}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
