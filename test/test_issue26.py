"""Issue 26: the second adversarial round's reproductions, one test (or more) per item.

Items 1, 7 and 9 (the CSV and .npy readers) and 6 (DDS on loopback) are tested with their
own fixes; docs/faults.md names every test. The offline fuzz harness is
test/test_fuzz_offline.py, the live one test/test_fuzz_live.py.
"""
import json
import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest

from accel_selfcal import state_store as ss
from accel_selfcal.state_store import StateStore

REPO = pathlib.Path(__file__).resolve().parents[1]


def _imu(t_ns, counts=(128, 128, 151), frame='accel_link'):
    from rclpy.serialization import serialize_message
    from accel_selfcal.ros.conversions import make_imu
    return serialize_message(make_imu(int(t_ns), frame, counts))


def _calibrator(ctx, tmp_path, namespace=None, **params):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    params.setdefault('state_file', str(tmp_path / 's.json'))
    kw = {'namespace': namespace} if namespace else {}
    return CalibratorNode(context=ctx, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()], **kw)


# -- item 3: one sensor's unusable state never stops the fleet ---------------------------
@pytest.mark.ros
def test_3_fleet_leaves_out_a_sensor_whose_state_is_locked(ros_context, tmp_path):
    from accel_selfcal.ros.fleet import Fleet, SensorSpec
    held = StateStore(tmp_path / 'a.json')
    assert held.lock()    # another holder of sensor a's state file
    sensors = [SensorSpec('/a', {'state_file': str(tmp_path / 'a.json')}),
               SensorSpec('/b', {'state_file': str(tmp_path / 'b.json')})]
    fleet = Fleet(sensors, context=ros_context)
    try:
        assert list(fleet.calibrators) == ['/b']
        assert 'in use' in fleet.failed['/a']
    finally:
        fleet.destroy()
        held.unlock()


@pytest.mark.ros
def test_3_fleet_leaves_out_a_sensor_whose_state_path_is_unusable(ros_context, tmp_path):
    from accel_selfcal.ros.fleet import Fleet, SensorSpec
    (tmp_path / 'file.txt').write_text('x')
    sensors = [SensorSpec('/a', {'state_file': str(tmp_path / 'file.txt' / 's.json')}),
               SensorSpec('/b', {'state_file': str(tmp_path / 'b.json')})]
    fleet = Fleet(sensors, context=ros_context)
    try:
        assert list(fleet.calibrators) == ['/b'] and '/a' in fleet.failed
    finally:
        fleet.destroy()


# -- item 4: two namespaces, two state files; a file names its node ----------------------
def test_4_default_state_paths_are_one_to_one():
    env = {'ROS_HOME': '/r'}
    names = ['/a/b/accel_calibrator', '/a_b/accel_calibrator', '/a/b_accel_calibrator',
             '/accel_calibrator', '/a/accel_calibrator']
    paths = {ss.default_state_path(n, env) for n in names}
    assert len(paths) == len(names)
    assert ss.default_state_path('/accel_calibrator', env) == \
        pathlib.Path('/r/accel_selfcal/accel_calibrator_state.json')


@pytest.mark.ros
def test_4_state_of_another_node_is_refused_and_left_alone(ros_context, tmp_path):
    first = _calibrator(ros_context, tmp_path, namespace='/a/b')
    first.destroy_node()       # saves, naming /a/b/accel_calibrator
    before = (tmp_path / 's.json').read_bytes()
    assert json.loads(before)['payload']['node'] == '/a/b/accel_calibrator'
    with pytest.raises(ss.StateUnusable, match='/a/b/accel_calibrator'):
        _calibrator(ros_context, tmp_path, namespace='/a_b')
    assert (tmp_path / 's.json').read_bytes() == before
    assert not list(tmp_path.glob('s.json.corrupt-*'))
    # and the refused node released the lock: /a/b starts again on its own file
    _calibrator(ros_context, tmp_path, namespace='/a/b').destroy_node()


def test_4_legacy_default_file_moves_only_for_the_node_that_saved_it(tmp_path):
    env = {'ROS_HOME': str(tmp_path)}
    old = ss.legacy_state_path('/a/b/accel_calibrator', env)
    assert old == ss.legacy_state_path('/a_b/accel_calibrator', env)   # the old collision
    old.parent.mkdir(parents=True)
    StateStore(old).save({'node': '/a/b/accel_calibrator', 'x': 1})
    assert ss.adopt_legacy('/a_b/accel_calibrator', env) is None and old.exists()
    new = ss.adopt_legacy('/a/b/accel_calibrator', env)
    assert new == ss.default_state_path('/a/b/accel_calibrator', env)
    assert StateStore(new).load() == {'node': '/a/b/accel_calibrator', 'x': 1}
    assert not old.exists()


# -- item 5: no symlink or other user redirects a write ----------------------------------
def test_5_lock_file_symlink_is_never_followed(tmp_path):
    victim = tmp_path / 'victim'
    victim.write_text('precious\n')
    (tmp_path / 's.json.lock').symlink_to(victim)
    with pytest.raises(ss.StateUnusable, match='symlink'):
        StateStore(tmp_path / 's.json').lock()
    assert victim.read_text() == 'precious\n'


def test_5_atomic_writes_never_follow_a_planted_temporary_name(tmp_path):
    victim = tmp_path / 'victim'
    victim.write_text('precious\n')
    for pid in range(os.getpid() - 5, os.getpid() + 5):   # the old predictable names
        (tmp_path / f'.cohort.json.tmp{pid}').symlink_to(victim)
    ss.write_text_atomic(tmp_path / 'cohort.json', '{}\n')
    assert victim.read_text() == 'precious\n'
    assert (tmp_path / 'cohort.json').read_text() == '{}\n'


@pytest.mark.skipif(os.geteuid() != 0, reason='needs root to make files of another uid')
def test_5_files_and_links_of_another_user_are_refused(tmp_path):
    other = 54321
    victim = tmp_path / 'victim'
    victim.write_text('precious\n')
    # another user's lock file: refused, not truncated
    lock = tmp_path / 's.json.lock'
    lock.write_text('theirs\n')
    os.chown(lock, other, other)
    with pytest.raises(ss.StateUnusable, match='uid 54321'):
        StateStore(tmp_path / 's.json').lock()
    assert lock.read_text() == 'theirs\n'
    # another user's symlink as the state file: never followed for a write or a read
    link = tmp_path / 'l.json'
    link.symlink_to(victim)
    os.lchown(link, other, other)
    store = StateStore(link)
    for call in (store.lock, lambda: store.save({'n': 1}), store.load):
        with pytest.raises(ss.StateUnusable, match='symlink of uid'):
            call()
    assert victim.read_text() == 'precious\n'
    # another user's state file: never taken as this node's state
    theirs = tmp_path / 't.json'
    StateStore(theirs).save({'node': '/x', 'n': 1})
    os.chown(theirs, other, other)
    with pytest.raises(ss.StateUnusable, match='belongs to uid'):
        StateStore(theirs).load()


def test_5_default_state_folder_is_private(tmp_path):
    path = ss.default_state_path('/r/accel_calibrator', {'ROS_HOME': str(tmp_path / 'h')})
    store = StateStore(path)
    assert store.lock()
    store.unlock()
    assert (path.parent.stat().st_mode & 0o777) == 0o700
    assert ((tmp_path / 'h' / 'accel_selfcal').stat().st_mode & 0o777) == 0o700


# -- item 10: a far-future stamp is dropped, and never poisons lost_estimate --------------
@pytest.mark.ros
def test_10_far_future_stamp_dropped_and_loss_bounded(ros_context, tmp_path):
    node = _calibrator(ros_context, tmp_path, expected_rate_hz=20.0)
    published = []
    node._pub_cal.publish = published.append
    node._pub_active.publish = lambda data: None
    try:
        t0 = time.time_ns() - 10**9
        for k in range(100):
            node._on_raw(_imu(t0 + k * 50_000_000))
        node._on_raw(_imu(2147483647 * 10**9))
        for k in range(100, 110):
            node._on_raw(_imu(t0 + k * 50_000_000))
        c = node.counters()
        assert c['future_stamp'] == 1
        assert c['lost_estimate'] == 0
        assert len(published) == 110 == c['published']
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_10_clock_jump_forward_counts_no_decades_of_loss(ros_context, tmp_path):
    node = _calibrator(ros_context, tmp_path, expected_rate_hz=20.0)
    try:
        t_past = 10**9    # a sender whose clock starts in 1970, then is set right
        for k in range(40):
            node._on_raw(_imu(t_past + k * 50_000_000))
        now = time.time_ns()
        for k in range(40):
            node._on_raw(_imu(now + k * 50_000_000))
        c = node.counters()
        assert c['published'] == 80
        assert c['lost_estimate'] <= 1 and c['clock_jump'] == 1
    finally:
        node.destroy_node()


# -- item 11: losses at 2 kHz counted at the stamps' rate --------------------------------
@pytest.mark.ros
def test_11_losses_at_2khz_counted_with_default_parameters(ros_context, tmp_path):
    node = _calibrator(ros_context, tmp_path)   # the profile's 20 Hz expected
    try:
        rng = np.random.default_rng(11)
        n = 20000
        lost = np.sort(rng.choice(np.arange(50, n), 69, replace=False))
        keep = np.ones(n, bool)
        keep[lost] = False
        t0 = time.time_ns() - 20 * 10**9
        for k in np.flatnonzero(keep):
            node._on_raw(_imu(t0 + int(k) * 500_000))
            if k % 2000 == 0:
                node.diagnostic_statuses(messages=False)   # once a period: measure again
        c = node.counters()
        assert c['received'] == n - 69
        assert 60 <= c['lost_estimate'] <= 75, c['lost_estimate']
    finally:
        node.destroy_node()


# -- item 13: one sensor, one host: a second process with its name refuses ---------------
@pytest.mark.ros
def test_13_second_calibrator_of_one_name_refused_across_processes(ros_context, tmp_path):
    from accel_selfcal.ros.name_claim import NameInUse
    domain = ros_context.get_domain_id()
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import sys, time\n'
         'from accel_selfcal.ros.name_claim import claim_name\n'
         f'c = claim_name("calibrator", "/fleet1/accel_calibrator", {domain})\n'
         'print("held", flush=True); time.sleep(60)'],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'held'
        with pytest.raises(NameInUse, match=f'pid {holder.pid}'):
            _calibrator(ros_context, tmp_path, namespace='/fleet1')
        # the refused node left its state file unlocked for whoever runs the sensor
        store = StateStore(tmp_path / 's.json')
        assert store.lock()
        store.unlock()
    finally:
        holder.kill()
        holder.wait()
    # the holder's death (kill -9) frees the name
    _calibrator(ros_context, tmp_path, namespace='/fleet1').destroy_node()


@pytest.mark.ros
def test_13_two_fleets_one_namespace_second_fleet_runs_nothing(ros_context, tmp_path):
    from accel_selfcal.ros.fleet import Fleet, SensorSpec
    one = Fleet([SensorSpec('/s1', {'state_file': str(tmp_path / '1.json')})],
                context=ros_context)
    try:
        two = Fleet([SensorSpec('/s1', {'state_file': str(tmp_path / '2.json')}),
                     SensorSpec('/s2', {'state_file': str(tmp_path / '3.json')})],
                    context=ros_context)
        try:
            assert list(two.calibrators) == ['/s2']
            assert 'already runs' in two.failed['/s1']
        finally:
            two.destroy()
    finally:
        one.destroy()


@pytest.mark.ros
def test_13_isolated_contexts_claim_nothing(tmp_path):
    from accel_selfcal.ros.context import private_context
    ctxs = [private_context(signal_handlers=False) for _ in range(2)]
    try:
        nodes = [_calibrator(c, tmp_path, state_file=str(tmp_path / f'{i}.json'))
                 for i, c in enumerate(ctxs)]
        assert len(nodes) == 2
        for node in nodes:
            node.destroy_node()
    finally:
        for c in ctxs:
            c.try_shutdown()


# -- item 14: a bag's metadata records are covered by a CRC -------------------------------
@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    from accel_selfcal.bag import write_recording
    from accel_selfcal.sim.scenarios import simulate
    root = tmp_path_factory.mktemp('bag14')
    write_recording(root / 'b', simulate('showcase', seed=1, duration=30.0))
    return root / 'b'


def test_14_one_byte_of_true_calibration_changed_is_an_error(small_bag, tmp_path):
    import shutil
    from accel_selfcal.bag.reader import read_recording
    from accel_selfcal.bag.schema import BagError
    bag = tmp_path / 'b'
    shutil.copytree(small_bag, bag)
    mcap = bag / 'b.mcap'
    data = bytearray(mcap.read_bytes())
    truth = read_recording(bag).true_calibration
    text = f'{truth.offset[0]:.2f}'[:5].encode()
    at = data.find(text, data.find(b'true_calibration'))
    assert at > 0
    data[at + 1] = ord('5') if data[at + 1] != ord('5') else ord('6')
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match='CRC'):
        read_recording(bag)
    proc = subprocess.run([sys.executable, '-m', 'accel_selfcal', 'evaluate', str(bag),
                           '--json'], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and 'CRC' in json.loads(proc.stdout)['error']
    assert len(proc.stderr.strip().splitlines()) == 1 and 'CRC' in proc.stderr


def test_14_random_flips_in_the_metadata_never_drop_the_truth_silently(small_bag, tmp_path):
    import shutil
    from accel_selfcal.bag.reader import read_recording
    from accel_selfcal.bag.schema import BagError
    truth = read_recording(small_bag).true_calibration
    data = (small_bag / 'b.mcap').read_bytes()
    lo = data.find(b'accel_selfcal.recording') - 64
    hi = data.find(b'true_calibration') + 400
    rng = np.random.default_rng(14)
    outcomes = {'error': 0, 'same': 0}
    for k in range(100):
        bag = tmp_path / f'b{k}'
        shutil.copytree(small_bag, bag)
        flipped = bytearray(data)
        flipped[int(rng.integers(lo, hi))] ^= 1 << int(rng.integers(8))
        (bag / 'b.mcap').write_bytes(bytes(flipped))
        try:
            got = read_recording(bag).true_calibration
        except BagError:
            outcomes['error'] += 1
        else:
            assert got is not None and np.array_equal(got.offset, truth.offset)
            outcomes['same'] += 1
        shutil.rmtree(bag)
    assert outcomes['error'] >= 95


def test_14_unreadable_true_calibration_without_crc_is_an_error(small_bag, tmp_path):
    from accel_selfcal.bag.reader import _assemble  # noqa: F401 - the path under test
    from accel_selfcal.bag import reader
    from accel_selfcal.bag.schema import BagError, RECORDING_RECORD
    records = reader.read_metadata_records(small_bag)
    records[RECORDING_RECORD]['true_calibration'] = '{"offset": [1, 2'
    real = reader.read_metadata_records
    try:
        reader.read_metadata_records = lambda path: records
        reader.check_mcap_crcs, saved = (lambda file: None), reader.check_mcap_crcs
        with pytest.raises(BagError, match='true_calibration'):
            reader.read_recording(small_bag)
    finally:
        reader.read_metadata_records = real
        reader.check_mcap_crcs = saved
