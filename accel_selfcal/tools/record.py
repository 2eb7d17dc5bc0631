"""``accel-selfcal record --out BAG [--topics ...] [--duration S]``: live topics -> MCAP bag.

A :class:`~accel_selfcal.ros.recorder.Recorder` node on the calibrator's executor until
``--duration`` seconds of wall time have passed or Ctrl-C (SIGINT or SIGTERM); the bag
is closed cleanly either way. Imu topics are stored at their header stamp unless
``--receipt-stamps``; see docs/replay.md.
"""
import json
import signal
import sys
import time

from accel_selfcal.ros.recorder import DEFAULT_TOPICS
from accel_selfcal.tools.argtypes import positive_float


def add_arguments(parser):
    """Register the arguments of ``record``."""
    parser.add_argument('--out', required=True, metavar='BAG',
                        help='bag directory to write (must not exist)')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='topics to record, relative to --namespace or absolute '
                             f'(default: {" ".join(DEFAULT_TOPICS)})')
    parser.add_argument('--duration', type=positive_float, default=None, metavar='S',
                        help='stop after S seconds of wall time (default: until Ctrl-C)')
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='namespace the relative topics resolve in (default: root)')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='stamp receipt with the /clock time (same as -p use_sim_time:=true)')
    parser.add_argument('-p', '--param', action='append', default=[], dest='params',
                        metavar='NAME:=VALUE', help='recorder node parameter (use_sim_time)')
    parser.add_argument('--receipt-stamps', action='store_true',
                        help='store Imu and Temperature messages at the time of receipt, '
                             'not their header stamp')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object (counts per topic, path)')


def run(args):
    """Record until --duration or Ctrl-C; return the exit status."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from accel_selfcal.ros.calibrator_node import make_executor
    from accel_selfcal.ros.recorder import Recorder
    from accel_selfcal.ros.replayer import parse_overrides

    overrides = parse_overrides(args.params)
    unknown = sorted(set(overrides) - {'use_sim_time'})
    if unknown:
        raise ValueError(f'unknown recorder parameter {unknown[0]!r} (known: use_sim_time)')
    use_sim_time = args.use_sim_time or overrides.get('use_sim_time', False)
    if not isinstance(use_sim_time, bool):
        raise ValueError(f'use_sim_time must be true or false, got {use_sim_time!r}')
    stop = []

    def on_signal(signum, frame):
        stop.append(signum)

    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    recorder = executor = None
    try:
        recorder = Recorder(args.out, topics=args.topics, context=ctx,
                            namespace=args.namespace,
                            header_stamps=not args.receipt_stamps,
                            parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        executor = make_executor(ctx)
        executor.add_node(recorder)
        sys.stderr.write(f'record: recording into {args.out} '
                         f'({"until Ctrl-C" if args.duration is None else f"{args.duration} s"})'
                         '\n')
        deadline = None if args.duration is None else time.monotonic() + args.duration
        while not stop and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
        drain(executor, recorder)
        summary = recorder.close()
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if recorder is not None:
            if executor is not None:
                executor.remove_node(recorder)
                executor.shutdown()
            recorder.destroy_node()
        ctx.try_shutdown()
    counts = ', '.join(f'{t} {v["count"]}' for t, v in summary['topics'].items())
    sys.stderr.write(f'record: wrote {summary["path"]} ({summary["messages"]} messages: '
                     f'{counts})\n')
    if args.json:
        sys.stdout.write(json.dumps(summary, allow_nan=False) + '\n')
    return 0


def drain(executor, recorder, quiet_s=0.1, max_s=1.0):
    """Spin until no message has come in for ``quiet_s`` (at most ``max_s``).

    Messages already delivered to the recorder's readers are written before the bag is
    closed, so a stop loses nothing that had arrived.
    """
    now = time.monotonic()
    end = now + max_s
    last = sum(recorder.counts().values())
    quiet_since = now
    while now < end and now - quiet_since < quiet_s:
        executor.spin_once(timeout_sec=0.02)
        now = time.monotonic()
        total = sum(recorder.counts().values())
        if total != last:
            last, quiet_since = total, now
