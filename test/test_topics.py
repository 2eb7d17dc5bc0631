"""The topic table of docs/interfaces.md against a running driver and calibrator.

The driver (on the emulator) and the calibrator run as processes of their own, as a user
runs them. A probe node reads the ROS graph (rclpy's graph API, what ``ros2 topic info
-v`` prints): every topic the two nodes publish is in the table, with its type, its
publishers, its reliability and durability; the streaming topics come at their rates. On
each topic a default subscriber (reliable, volatile, depth 10: ``ros2 topic echo``'s) and
a sensor-data subscriber (best effort) connect without an incompatible-QoS event
(REP-2003), and receive messages where the topic streams.
"""
import importlib
import os
import pathlib
import re
import subprocess
import sys
import time

import pytest

from spinning import spin_until

rclpy = pytest.importorskip('rclpy')

from rclpy.qos import (DurabilityPolicy, qos_profile_sensor_data, QoSProfile,  # noqa: E402
                       ReliabilityPolicy)
from rclpy.event_handler import SubscriptionEventCallbacks  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[1]
NS = '/tt'

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: ROS's own topics, on every node; not this package's contract.
ROS_OWN = {'/rosout', '/parameter_events'}
#: Topics that stream, so every subscriber gets messages within the test's wait.
STREAMING = {'accel/raw', 'accel/calibrated', 'accel/activity_window', '/diagnostics'}


def topic_table():
    """Return ``{topic: {'type', 'reliability', 'durability', 'depth', 'rate', 'nodes'}}``."""
    text = (REPO / 'docs' / 'interfaces.md').read_text(encoding='utf-8')
    head = '| topic | type | QoS | rate | published by |'
    assert head in text, 'docs/interfaces.md has no topic/QoS/rate table'
    rows = {}
    for line in text[text.index(head):].splitlines()[2:]:
        if not line.startswith('|'):
            break
        topic, kind, qos, rate, nodes = [c.strip() for c in line.strip('|').split('|')]
        reliability, durability, history = [q.strip() for q in qos.split(',')]
        rows[topic.strip('`')] = {
            'type': kind.strip('`'), 'reliability': reliability, 'durability': durability,
            'depth': int(history.removeprefix('keep last ')), 'rate': rate,
            'nodes': {n.strip().strip('`') for n in nodes.split(',')}}
    return rows


_RELIABILITY = {ReliabilityPolicy.RELIABLE: 'reliable',
                ReliabilityPolicy.BEST_EFFORT: 'best effort'}
_DURABILITY = {DurabilityPolicy.VOLATILE: 'volatile',
               DurabilityPolicy.TRANSIENT_LOCAL: 'transient local'}
DEFAULT_QOS = QoSProfile(depth=10)   # reliable, volatile: rclpy's and ros2 topic echo's


def get_message(name):
    """Return the message class of ``pkg/msg/Type``."""
    package, _, kind = name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), kind)


def _full(topic):
    return topic if topic.startswith('/') else f'{NS}/{topic}'


@pytest.fixture(scope='module')
def running_nodes(tmp_path_factory):
    """The driver on an emulated stick and the calibrator, each in its own process."""
    from accel_selfcal.zstar.emulator import ZstarEmulator
    tmp = tmp_path_factory.mktemp('topics')
    stick = ZstarEmulator().start()
    procs = []
    logs = []
    for args in (['driver', '--ros-args', '-r', f'__ns:={NS}', '-p',
                  f'port:={stick.port_path}'],
                 ['calibrator', '--ros-args', '-r', f'__ns:={NS}', '-p',
                  f'state_file:={tmp / "state.json"}']):
        log = open(tmp / f'{args[0]}.log', 'w')
        logs.append(log)
        procs.append(subprocess.Popen([sys.executable, '-m', 'accel_selfcal', *args],
                                      stdout=log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, env=dict(os.environ)))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('topic_probe', context=ctx)
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        for log in logs:
            log.close()
        stick.stop()


def test_the_table_matches_the_graph(running_nodes):
    node, executor = running_nodes
    table = topic_table()
    names = {'zstar_driver', 'accel_calibrator'}

    def published():
        out = {}
        for name in names:
            try:
                pairs = node.get_publisher_names_and_types_by_node(name, NS)
            except Exception:  # noqa: BLE001  not discovered yet
                return None
            out.update(dict(pairs))
        return out
    assert spin_until(executor, lambda: (published() or {}).keys() >= {
        _full(t) for t in table}, 30.0), f'graph: {published()}'
    graph = published()
    # every topic the nodes publish is in the table (ROS's own aside), and the reverse
    assert {t for t in graph if t not in ROS_OWN} == {_full(t) for t in table}
    for topic, row in table.items():
        assert graph[_full(topic)] == [row['type']], topic
        infos = [i for i in node.get_publishers_info_by_topic(_full(topic))
                 if i.node_name in names]
        assert {i.node_name for i in infos} == row['nodes'], topic
        for info in infos:
            qos = info.qos_profile
            assert _RELIABILITY[qos.reliability] == row['reliability'], topic
            assert _DURABILITY[qos.durability] == row['durability'], topic
    # the calibrator's input: sensor-data (best effort), as REP-2003 asks of consumers
    subs = [i for i in node.get_subscriptions_info_by_topic(_full('accel/raw'))
            if i.node_name == 'accel_calibrator']
    assert [_RELIABILITY[i.qos_profile.reliability] for i in subs] == ['best effort']


def test_default_and_sensor_data_subscribers_connect_to_every_topic(running_nodes):
    node, executor = running_nodes
    table = topic_table()
    got, incompatible, subs = {}, [], {}
    for topic, row in table.items():
        kind = get_message(row['type'])
        for label, qos in (('default', DEFAULT_QOS), ('sensor data', qos_profile_sensor_data)):
            key = (topic, label)
            got[key] = []
            events = SubscriptionEventCallbacks(
                incompatible_qos=lambda e, k=key: incompatible.append(k))
            subs[key] = node.create_subscription(kind, _full(topic), got[key].append, qos,
                                                 event_callbacks=events)
    t0 = time.monotonic()
    streaming = [k for k in got if k[0] in STREAMING]
    assert spin_until(executor, lambda: all(len(got[k]) >= 2 for k in streaming)
                      and all(s.get_publisher_count() > 0 for s in subs.values()), 30.0), \
        {k: (len(v), subs[k].get_publisher_count()) for k, v in got.items()}
    spin_until(executor, lambda: False, 1.0)
    assert incompatible == []
    # the rates the table states, over the time both streams ran (from discovery on)
    span = time.monotonic() - t0
    for topic in ('accel/raw', 'accel/calibrated'):
        hz = float(re.search(r'\((\d+(?:\.\d+)?) Hz\)', table[topic]['rate']).group(1))
        n = len(got[topic, 'default'])
        assert n <= hz * span * 1.2 + 5, (topic, n, span)
        assert n >= hz * (span - 5.0) * 0.5, (topic, n, span)
    for key in list(subs):
        node.destroy_subscription(subs.pop(key))


def test_latched_topics_reach_a_late_subscriber(running_nodes):
    node, executor = running_nodes
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    table = topic_table()
    got = {}
    for topic, row in table.items():
        if row['durability'] == 'transient local':
            got[topic] = []
            node.create_subscription(get_message(row['type']), _full(topic),
                                     got[topic].append, latched)
    assert set(got) == {'accel/factory_calibration', 'accel/active', 'accel/calibration'}
    assert spin_until(executor, lambda: all(got.values()), 20.0), \
        {k: len(v) for k, v in got.items()}


def test_a_best_effort_publisher_is_what_a_default_subscriber_misses(running_nodes):
    """The check above can fail: the driver's former QoS is refused by echo's profile."""
    node, executor = running_nodes
    from std_msgs.msg import Bool
    incompatible = []
    pub = node.create_publisher(Bool, f'{NS}/qos_probe', qos_profile_sensor_data)
    sub = node.create_subscription(
        Bool, f'{NS}/qos_probe', lambda m: None, DEFAULT_QOS,
        event_callbacks=SubscriptionEventCallbacks(
            incompatible_qos=lambda e: incompatible.append(e)))
    assert spin_until(executor, lambda: incompatible, 10.0)
    assert sub.get_publisher_count() == 0
    node.destroy_subscription(sub)
    node.destroy_publisher(pub)


def test_no_warn_at_start_at_rest_or_in_warm_up(running_nodes):
    """A normal start: the stick connects, the calibrator warms up; every status OK.

    The emulated stick serves the showcase recording, which starts with the wearer
    standing still (8-bit counts repeating for seconds), and the calibrator is in its
    warm-up (publishing the prior) for the whole test.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    node, executor = running_nodes
    got = []
    sub = node.create_subscription(DiagnosticArray, '/diagnostics', got.append, 50)
    spin_until(executor, lambda: False, 8.0)
    node.destroy_subscription(sub)
    statuses = [s for a in got for s in a.status if s.name.startswith(NS.strip('/'))]
    names = {s.name for s in statuses}
    assert {f'{NS[1:]}/zstar_driver: connection', f'{NS[1:]}/zstar_driver: sample rate',
            f'{NS[1:]}/accel_calibrator: calibration',
            f'{NS[1:]}/accel_calibrator: input'} <= names, names
    # A poll answered late on a loaded machine is a true transport WARN ("faulty answers
    # in the last second"), not one of rest or warm-up: it is left out here and the
    # driver's own tests judge it; every other status must be OK.
    bad = [(s.name, s.level, s.message) for s in statuses if s.level != b'\x00'
           and not s.message.startswith('faulty answers in the last second')]
    assert bad == []
    rest = [s for s in statuses if 'frozen' in s.message or 'warm' in s.message.lower()]
    assert all(s.level == b'\x00' for s in rest)
    warm = [s for s in statuses if s.name.endswith('accel_calibrator: calibration')]
    assert all('warm-up' in s.message for s in warm)   # it is in warm-up, and says so
