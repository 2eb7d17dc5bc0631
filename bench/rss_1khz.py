"""Where the calibrator's RSS goes at 1 kHz: RSS growth against Python-heap growth.

One process: a publisher node -> CalibratorNode (EventsExecutor), 1 kHz paced, simulated
freeliving counts. RSS and a tracemalloc snapshot are taken after 30 k messages and at the
end; the difference between RSS growth and traced (Python) growth is native memory (rmw,
DDS, allocator). Also checks the calibrator's ``lost_estimate`` against the messages that
did not arrive. Run (about 4-6 minutes)::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=15 \\
        nice .venv/bin/python bench/rss_1khz.py [--messages 190000]
"""
import argparse
import pathlib
import sys
import tempfile
import time
import tracemalloc

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _proc import rss_bytes  # noqa: E402
from _results import Results  # noqa: E402


def main(argv=None):
    """Run the measurement; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--messages', type=int, default=190000)
    args = parser.parse_args(argv)
    import numpy as np
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu
    from accel_selfcal.ros.calibrator_node import CalibratorNode, make_executor
    from accel_selfcal.ros.context import private_context
    from accel_selfcal.ros.conversions import make_imu, RAW_QOS
    from accel_selfcal.sim.scenarios import simulate
    with Results('rss_1khz') as res:
        ctx = private_context(signal_handlers=False)
        raw = np.asarray(simulate('freeliving', seed=2).raw, float)
        cal = CalibratorNode(context=ctx, parameter_overrides=[
            Parameter('state_file', value=tempfile.mkdtemp() + '/s.json'),
            Parameter('expected_rate_hz', value=1000.0),
            Parameter('save_period_s', value=0.0)])
        pub_node = rclpy.create_node('rss_publisher', context=ctx)
        pub = pub_node.create_publisher(Imu, 'accel/raw', RAW_QOS)
        ex = make_executor(ctx)
        ex.add_node(cal)
        ex.add_node(pub_node)
        tracemalloc.start(5)
        t0 = time.monotonic()
        mark = 30000
        for k in range(args.messages):
            pub.publish(make_imu(10**9 + k * 1_000_000, 'accel_link', raw[k % len(raw)]))
            ex.spin_once(timeout_sec=0.0)
            if k == mark:
                rss0, traced0 = rss_bytes(), tracemalloc.get_traced_memory()[0]
            target = t0 + (k + 1) * 1e-3
            while time.monotonic() < target:
                ex.spin_once(timeout_sec=max(0.0, target - time.monotonic()))
        for _ in range(200):
            ex.spin_once(timeout_sec=0.005)
        elapsed = time.monotonic() - t0
        rss1, traced1 = rss_bytes(), tracemalloc.get_traced_memory()[0]
        c = cal.counters()
        cal.destroy_node()
        pub_node.destroy_node()
        ctx.try_shutdown()
        figures = {
            'messages': args.messages, 'measured_over': args.messages - mark,
            'elapsed_s': round(elapsed, 1), 'received': c['received'],
            'lost': args.messages - c['received'], 'lost_estimate': c['lost_estimate'],
            'rss_growth_bytes': rss1 - rss0, 'python_heap_growth_bytes': traced1 - traced0,
            'native_growth_bytes': (rss1 - rss0) - (traced1 - traced0)}
        res.report(figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
