"""``accel-selfcal replay IN_BAG --out OUT_BAG [-p NAME:=VALUE ...]``: the real calibrator.

Runs IN_BAG's ``/accel/raw`` through the real CalibratorNode over real rclpy publishers
and subscribers, in this process, with flow control so nothing is lost, and writes
OUT_BAG: the input topics plus ``/accel/calibrated``, ``/accel/active`` and the
calibration the replay ended with (MCAP metadata record ``accel_selfcal.calibration``).
The engine is :func:`accel_selfcal.ros.replayer.replay_bag`; see docs/replay.md.
"""
import json
import sys


def add_arguments(parser):
    """Register the arguments of ``replay``."""
    parser.add_argument('in_bag', metavar='IN_BAG',
                        help='rosbag2 bag directory or bare .mcap with /accel/raw')
    parser.add_argument('--out', required=True, metavar='OUT_BAG',
                        help='bag directory to write (must not exist)')
    parser.add_argument('-p', '--param', action='append', default=[], dest='params',
                        metavar='NAME:=VALUE',
                        help='calibrator parameter, value read as YAML (repeatable), e.g. '
                             '-p window_size:=40 -p prior_offset:=[128,127,131]; state_file '
                             'defaults to a temporary file, never ~/.ros')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object (counts, msgs_per_s, final calibration)')
    bar = parser.add_mutually_exclusive_group()
    bar.add_argument('--progress', dest='progress', action='store_true', default=None,
                     help='always draw the progress bar (default: when stderr is a terminal)')
    bar.add_argument('--no-progress', dest='progress', action='store_false',
                     help='never draw the progress bar')


def run(args):
    """Replay the bag; return the exit status (2 on bad input or -p syntax)."""
    from accel_selfcal.ros.replayer import parse_overrides, replay_bag

    overrides = parse_overrides(args.params)  # ReplayError (a ValueError): exit 2
    result = replay_bag(args.in_bag, args.out, overrides=overrides, progress=args.progress)
    cal = result.calibration
    sys.stderr.write(
        f'replay: {result.messages_in} raw -> {result.calibrated_out} calibrated, '
        f'{result.active_out} active, {result.windows_out} windows in '
        f'{result.elapsed_s:.2f} s '
        f'({result.msgs_per_s:.0f} msgs/s); lost {result.lost}, undecodable '
        f'{result.undecodable}; wrote {result.out_path}\n'
        f'replay: final {cal.method} offset {_fmt(cal.offset)} sensitivity '
        f'{_fmt(cal.sensitivity)}\n')
    if args.json:
        sys.stdout.write(json.dumps(result.to_dict(), allow_nan=False) + '\n')
    return 0


def _fmt(values):
    return '[' + ', '.join(f'{float(v):.3f}' for v in values) + ']'
