"""Bag speed: read + evaluate a 1-hour 20 Hz bag against a rosbags deserialize loop.

Simulates one hour of ``freeliving`` at 20 Hz into a bag under /tmp (raw, truth, labels,
factory calibration: about 144 k messages), then times, side by side in this one run:

- ours: ``read_recording`` (the indexed MCAP read with numpy CDR decode) followed by
  ``evaluate_recording`` (gietzelt2008 and gravity in batch, the streaming pipeline run
  over the raw samples, all the figures), and the same without the streaming pipeline
  (``speedup_vs_rosbags_loop_batch``);
- the baseline: a plain rosbags loop that deserializes every message of the bag
  (``AnyReader.deserialize``) and keeps the accelerations, nothing else.

Each is run ``--repeat`` times and the best time kept. Prints the figures and ends with
one JSON line: ``speedup_vs_rosbags_loop`` (target at least 5) and ``replay_msgs_per_s``
(target at least 2 000: :func:`measure_replay`). The output and the figures go to
docs/results/bench_bags.txt and .json (``bench/_results.py``; ``--no-results``: none).

Run: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=33 .venv/bin/python
bench/bench_bags.py`` (about a minute on 2 cores; the replay starts rclpy).
"""
import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import Results  # noqa: E402

#: The evaluation without the streaming pipeline run (gietzelt2008 and gravity in batch).
BATCH_METHODS = ('gietzelt2008', 'gravity')


def make_bag(path, duration_s=3600.0, seed=0):
    """Simulate ``duration_s`` of freeliving at 20 Hz and write it to ``path``."""
    from accel_selfcal.bag import write_recording
    from accel_selfcal.sim.scenarios import simulate
    recording = simulate('freeliving', seed=seed, duration=duration_s)
    write_recording(path, recording)
    return len(recording)


def ours(path, methods=None):
    """Read and evaluate the bag as ``accel-selfcal evaluate`` does; return (read, eval) s.

    ``methods`` None: the default methods (the streaming pipeline included, run over the
    raw samples since the bag has no /accel/calibrated).
    """
    from accel_selfcal.bag import read_recording
    from accel_selfcal.evaluation import DEFAULT_METHODS, evaluate_recording
    t0 = time.perf_counter()
    recording = read_recording(path)
    t1 = time.perf_counter()
    report = evaluate_recording(recording, methods=methods or DEFAULT_METHODS).report
    t2 = time.perf_counter()
    assert report['samples'] == len(recording)
    return t1 - t0, t2 - t1


def rosbags_loop(path):
    """Deserialize every message with rosbags; return (seconds, messages)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    t0 = time.perf_counter()
    count = 0
    acc = []
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, data in reader.messages():
            msg = reader.deserialize(data, conn.msgtype)
            count += 1
            if conn.topic == '/accel/raw':
                a = msg.linear_acceleration
                acc.append((a.x, a.y, a.z))
    np.asarray(acc)
    return time.perf_counter() - t0, count


def measure_replay(path):
    """Return replay throughput in messages/s over the bag at ``path``, or None.

    Runs ``accel-selfcal replay``'s engine (:func:`accel_selfcal.ros.replayer.replay_bag`:
    the real calibrator node over real rclpy pub/sub with flow control) over ``path`` and
    returns the raw messages per second it moved; refuses a replay that lost a message.
    """
    from accel_selfcal.ros.replayer import replay_bag
    out = Path(tempfile.mkdtemp(prefix='bench_replay_')) / 'out'
    try:
        result = replay_bag(path, out)
        if result.lost:
            raise RuntimeError(f'replay lost {result.lost} messages')
        return round(result.msgs_per_s)
    finally:
        shutil.rmtree(out.parent, ignore_errors=True)


def main(argv=None):
    """Run the benchmark; print figures and end with one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=3600.0, help='bag length in s')
    parser.add_argument('--repeat', type=int, default=3, help='runs of each, best kept')
    parser.add_argument('--keep', metavar='DIR', help='write the bag here and keep it')
    parser.add_argument('--no-results', action='store_true', help='write no result file')
    args = parser.parse_args(argv)
    with Results('bench_bags', enabled=not args.no_results) as res:
        run(args, res)


def run(args, res):
    """Measure; fill ``res.figures``."""
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='bench_bags_'))
    bag = root / 'freeliving_1h'
    try:
        if bag.exists():
            shutil.rmtree(bag)
        t0 = time.perf_counter()
        samples = make_bag(bag, args.duration)
        write_s = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in bag.iterdir())
        print(f'bag: {bag} ({samples} samples, {size / 1e6:.1f} MB, written in '
              f'{write_s:.2f} s)')
        best_read = best_eval = best_loop = best_batch = float('inf')
        messages = 0
        for k in range(max(1, args.repeat)):
            read_s, eval_s = ours(bag)
            read_b, eval_b = ours(bag, BATCH_METHODS)
            loop_s, messages = rosbags_loop(bag)
            print(f'run {k + 1}: ours read {read_s:.3f} s + evaluate {eval_s:.3f} s = '
                  f'{read_s + eval_s:.3f} s (batch methods only: {read_b + eval_b:.3f} s); '
                  f'rosbags deserialize loop {loop_s:.3f} s')
            if read_s + eval_s < best_read + best_eval:
                best_read, best_eval = read_s, eval_s
            best_batch = min(best_batch, read_b + eval_b)
            best_loop = min(best_loop, loop_s)
        ours_s = best_read + best_eval
        speedup = best_loop / ours_s
        figures = {
            'samples': samples,
            'bag_messages': messages,
            'bag_bytes': size,
            'write_s': round(write_s, 3),
            'read_s': round(best_read, 4),
            'evaluate_s': round(best_eval, 4),
            'read_evaluate_s': round(ours_s, 4),
            'read_msgs_per_s': round(messages / best_read),
            'rosbags_loop_s': round(best_loop, 4),
            'rosbags_loop_msgs_per_s': round(messages / best_loop),
            'speedup_vs_rosbags_loop': round(speedup, 2),
            'read_evaluate_batch_s': round(best_batch, 4),
            'speedup_vs_rosbags_loop_batch': round(best_loop / best_batch, 2),
            'replay_msgs_per_s': measure_replay(bag),
        }
        print(f'best: read + evaluate {ours_s:.3f} s vs rosbags loop {best_loop:.3f} s: '
              f'{speedup:.1f}x (target >= 5x); batch methods only {best_batch:.3f} s: '
              f'{best_loop / best_batch:.1f}x')
        res.figures.update(figures)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == '__main__':
    main()
