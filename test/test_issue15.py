"""Regression tests of issue 15 (one or more per numbered defect; docs/faults.md)."""
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from accel_selfcal.core.calibration import (CalibrationMap, check_plausible,
                                            ImplausibleCalibration)
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline

REPO = pathlib.Path(__file__).resolve().parents[1]
CAL = 'import sys; from accel_selfcal.ros.calibrator_node import main; sys.exit(main())'


def _run(argv, tmp_path, timeout=40, **kw):
    env = dict(os.environ, ROS_HOME=str(tmp_path / 'ros_home'), PYTHONUNBUFFERED='1')
    return subprocess.run(argv, env=env, cwd=REPO, capture_output=True, text=True,
                          timeout=timeout, **kw)


def _one_line_exit_2(proc, *words):
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if 'cannot start' in ln]
    assert len(lines) == 1, proc.stderr
    for word in words:
        assert word in lines[0], lines[0]


# -- item 1: unusable and unmovable state file ----------------------------------------------
@pytest.mark.ros
def test_1_state_file_under_a_regular_file_is_one_line_exit_2(tmp_path):
    (tmp_path / 'plain').write_text('x')
    proc = _run([sys.executable, '-c', CAL, '--ros-args', '-p',
                 f'state_file:={tmp_path}/plain/state.json'], tmp_path)
    _one_line_exit_2(proc, 'calibrator', 'not a folder')


@pytest.mark.ros
def test_1_device_node_state_file_refused_and_left_alone(tmp_path):
    proc = _run([sys.executable, '-c', CAL, '--ros-args', '-p', 'state_file:=/dev/null'],
                tmp_path)
    _one_line_exit_2(proc, 'not a regular file')
    assert os.path.exists('/dev/null') and not os.path.isfile('/dev/null')


# -- item 2: two calibrators, one state file --------------------------------------------------
@pytest.mark.ros
def test_2_second_calibrator_on_the_same_state_file_refuses(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    from accel_selfcal.state_store import StateLocked
    over = [Parameter('state_file', value=str(tmp_path / 'state.json'))]
    first = CalibratorNode(context=ros_context, parameter_overrides=over, namespace='a')
    try:
        with pytest.raises(StateLocked, match='in use by another calibrator'):
            CalibratorNode(context=ros_context, parameter_overrides=over, namespace='b')
    finally:
        first.destroy_node()
    # the lock is freed with the node (the file is /a's: another node may not take it,
    # test_issue26.py test_4_state_of_another_node_is_refused_and_left_alone)
    again = CalibratorNode(context=ros_context, parameter_overrides=over, namespace='a')
    again.destroy_node()


# -- item 3: one sanity rule for every map ------------------------------------------------------
def test_3_absurd_finite_maps_fail_the_rule():
    ref = CalibrationMap.nominal()
    for offset, sens in (([128] * 3, [1e-300] * 3), ([128] * 3, [1e300] * 3),
                         ([1e9, 128, 128], [23] * 3), ([128] * 3, [23, 23, 0.5])):
        with pytest.raises(ImplausibleCalibration):
            check_plausible(CalibrationMap(offset, sens), ref)
    check_plausible(CalibrationMap([126, 130, 124], [23, 22, 24]), ref)
    check_plausible(CalibrationMap([128] * 3, [85.3] * 3), ref)     # a 1.5 g range
    with pytest.raises(ImplausibleCalibration, match='matrix'):
        check_plausible(CalibrationMap([128] * 3, [23] * 3, matrix=np.eye(3) * 1e-9), ref)


@pytest.mark.ros
def test_3_factory_topic_and_params_prior_checked(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    over = [Parameter('state_file', value=str(tmp_path / 'state.json'))]
    node = CalibratorNode(context=ros_context, parameter_overrides=over)
    try:
        node._on_factory(Float64MultiArray(data=[128.0, 128.0, 128.0, 1e-300, 1e-300,
                                                 1e-300]))
        assert node.prior[1] == 'nominal'
        assert np.allclose(node.calibration.sensitivity, CalibrationMap.nominal().sensitivity)
        node._on_factory(Float64MultiArray(data=[126.0, 130.0, 124.0, 23.0, 22.0, 24.0]))
        assert node.prior[1] == 'factory'
    finally:
        node.destroy_node()
    bad = over + [Parameter('prior_offset', value=[128.0] * 3),
                  Parameter('prior_sensitivity', value=[1e-300] * 3)]
    with pytest.raises(ImplausibleCalibration, match='prior from parameters'):
        CalibratorNode(context=ros_context, parameter_overrides=bad)


def test_3_learned_map_checked_against_the_prior(monkeypatch):
    prior = CalibrationMap.nominal()
    pipe = StreamingPipeline(PipelineConfig(window_size=10, warmup_windows=0), prior)
    absurd = CalibrationMap([128] * 3, [1e-300] * 3, method='gietzelt2008')
    monkeypatch.setattr(pipe, '_warm', lambda name: (True, absurd))
    rng = np.random.default_rng(0)
    g, _ = pipe.process(128 + rng.normal(0, 3, size=(200, 3)))   # windows close: refresh
    assert pipe.implausible_learned > 0 and 'learned' in pipe.last_implausible
    assert pipe.calibration is prior and np.all(np.abs(g) < 10)


# -- item 4: poll-answer pairing ------------------------------------------------------------------
def _indexed_recording(n=3000):
    from accel_selfcal.zstar.emulator import synthetic_recording
    rec = synthetic_recording(n=n)
    k = np.arange(n)
    rec.raw[:, 0] = k % 251
    rec.raw[:, 1] = (k // 251) % 251
    return rec


@pytest.mark.ros
@pytest.mark.parametrize('rate, faults, wanted', [
    # (a sample costs a poll period of real time, a late answer its delay, a missing one
    # the answer horizon: 20 at 20 Hz meet ~4 late answers, 50 at 100 Hz 3 or more of
    # each fault; the run goes on until 3 of each fault were met, whatever the load)
    (20.0, dict(late=0.2, late_s=0.2, seed=3), 20),
    (100.0, dict(late=0.1, late_s=0.05, garbage=0.1, lost=0.1, missing=0.05, seed=4), 50),
])
def test_4_no_late_answer_published_for_a_later_poll(ros_context, rate, faults, wanted):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.driver_node import ZstarDriverNode
    from accel_selfcal.zstar.emulator import FaultRates, ZstarEmulator
    from rclpy.executors import SingleThreadedExecutor
    with ZstarEmulator(_indexed_recording(), faults=FaultRates(**faults)) as emu:
        node = ZstarDriverNode(context=ros_context, parameter_overrides=[
            Parameter('port', value=emu.port_path), Parameter('rate_hz', value=rate)])
        published = []
        emit = node._emit

        def spy(stamp, sample):
            published.append(((1, node.counters['polls']), sample.counts))
            emit(stamp, sample)
        node._emit = spy
        ex = SingleThreadedExecutor(context=ros_context)
        ex.add_node(node)
        # the emulator's counter of each fault asked for (garbage: 4 bytes an answer)
        met = {'late': ('late', 1), 'garbage': ('garbage_bytes', 4),
               'lost': ('lost_bytes', 1), 'missing': ('missing', 1)}
        met = [met[k] for k in met if faults.get(k, 0) > 0]

        def done():
            return len(published) >= wanted and all(emu.counters[name] >= 3 * size
                                                    for name, size in met)
        deadline = time.monotonic() + 25.0
        try:
            while not done() and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
        finally:
            node.destroy_node()
            ex.shutdown(timeout_sec=1.0)
        answers = dict(emu.poll_answers)
    assert len(published) >= wanted and all(emu.counters[name] >= 3 * size
                                            for name, size in met)
    stale = [(poll, counts) for poll, counts in published
             if answers.get(poll) != (tuple(int(v) for v in counts), True)]
    assert stale == []
    assert node.counters['unpaired'] + node.counters['timeouts'] > 0


def test_4_cut_answer_behind_garbage_x_is_never_a_sample():
    from accel_selfcal.zstar import protocol as proto
    answer = proto.encode_sample(145, 131, 77)
    for lost in range(1, 6):
        cut = answer[:lost] + answer[lost + 1:]
        # (a lone junk byte 'x' before a cut answer is the documented residual)
        for junk in (b'\x00x', b'zx', b'\x01\x02\x03x', b'x\x00\x00x'):
            sample, why = proto.pair_answer(junk + cut)
            assert sample is None or sample.counts == (145, 131, 77), (lost, junk, sample)


# -- item 5: state saved on SIGHUP and SIGTERM; wall-clock timers under sim time ---------------
@pytest.mark.ros
@pytest.mark.parametrize('sig', [signal.SIGHUP, signal.SIGTERM])
def test_5_signal_saves_state(tmp_path, sig):
    env = dict(os.environ, ROS_HOME=str(tmp_path / 'rh'), PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([sys.executable, '-c', CAL, '--ros-args', '-p',
                             'save_period_s:=0.0'], env=env, cwd=REPO,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        line = ''
        while 'REP-145' not in line:
            assert time.monotonic() < deadline and proc.poll() is None
            line = proc.stderr.readline()
        proc.send_signal(sig)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (tmp_path / 'rh' / 'accel_selfcal' / 'accel_calibrator_state.json').is_file()


@pytest.mark.ros
def test_5_sim_time_without_clock_still_saves_and_reports(ros_context, tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    from accel_selfcal.ros.driver_node import ZstarDriverNode
    sim = Parameter('use_sim_time', value=True)
    cal = CalibratorNode(context=ros_context, parameter_overrides=[
        sim, Parameter('state_file', value=str(tmp_path / 's.json')),
        Parameter('save_period_s', value=0.5)])
    drv = ZstarDriverNode(context=ros_context, parameter_overrides=[
        sim, Parameter('port', value=str(tmp_path / 'no_such_port'))])
    listener = rclpy.create_node('diag_listener', context=ros_context)
    got = []
    listener.create_subscription(DiagnosticArray, '/diagnostics', got.append, 10)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (cal, drv, listener):
        ex.add_node(n)
    try:
        deadline = time.monotonic() + 8
        while time.monotonic() < deadline and not (
                (tmp_path / 's.json').exists()
                and {s.name.split(':')[0] for a in got for s in a.status}
                >= {'accel_calibrator', 'zstar_driver'}):
            ex.spin_once(timeout_sec=0.05)
    finally:
        for n in (cal, drv, listener):
            n.destroy_node()
        ex.shutdown(timeout_sec=1.0)
    assert (tmp_path / 's.json').exists()
    names = {s.name.split(':')[0] for a in got for s in a.status}
    assert {'accel_calibrator', 'zstar_driver'} <= names


def test_5_driver_says_why_it_is_silent_under_sim_time_without_clock():
    from accel_selfcal.ros import diagnostics as diag
    from accel_selfcal.ros.driver_node import ZstarDriverNode

    class Clock:
        ros_time_is_active = True

        def now(self):
            class T:
                nanoseconds = 0
            return T()

    class Fake:
        counters = dict.fromkeys(('polls', 'published', 'timeouts', 'unpaired', 'resyncs'), 0)
        _diag_mark = {}
        connected = True
        _problem = ''
        _last_rx = time.monotonic()

        def get_clock(self):
            return Clock()
    level, message = ZstarDriverNode._link_level(Fake())
    assert level == diag.ERROR and '/clock' in message


# -- item 6: input loss counted; QoS depth a parameter -----------------------------------------
@pytest.mark.ros
def test_6_loss_from_stamps_in_diagnostics_and_depth_parameter(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode, parameter_specs
    from accel_selfcal.ros.conversions import make_imu
    from rclpy.serialization import serialize_message
    assert 'input_qos_depth' in {s.name for s in parameter_specs()}
    node = CalibratorNode(context=ros_context, parameter_overrides=[
        Parameter('state_file', value=str(tmp_path / 's.json')),
        Parameter('input_qos_depth', value=7), Parameter('expected_rate_hz', value=20.0)])
    try:
        stamps = [k * 50_000_000 for k in range(10)] + [k * 50_000_000 for k in range(20, 30)]
        for t in stamps:
            node._on_raw(serialize_message(make_imu(t + 10**9, 'accel_link', (128, 128, 151))))
        assert node.counters()['lost_estimate'] == 10
        sub = [s for s in node.subscriptions if s.topic_name.endswith('accel/raw')][0]
        assert sub.qos_profile.depth == 7
    finally:
        node.destroy_node()


# -- item 7: diagnostics state the faults ---------------------------------------------
def test_7_per_kind_throttle_logs_a_second_kind():
    from accel_selfcal.ros.health import KindThrottle
    t = KindThrottle(5.0)
    assert t.ready('non_finite') and t.ready('out_of_range')
    assert not t.ready('non_finite')


@pytest.mark.ros
def test_7_calibrator_warns_when_saves_fail(ros_context, tmp_path):
    from accel_selfcal.ros import diagnostics as diag
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    node = CalibratorNode(context=ros_context, parameter_overrides=[
        Parameter('state_file', value=str(tmp_path / 's.json')),
        Parameter('warmup_windows', value=0)])
    sent = []
    node._pub_diag.publish = sent.append
    try:
        node._on_diagnostics()
        (tmp_path / 's.json').mkdir()     # every save fails from now on
        ok, _ = node._save_logged()
        assert not ok
        node._on_diagnostics()
    finally:
        node._store.path = tmp_path / 'elsewhere.json'
        node.destroy_node()
    status = [s for s in sent[-1].status if s.name.endswith('calibration')][0]
    assert status.level[0] >= diag.WARN and 'saves fail' in status.message
    assert {kv.key: kv.value for kv in status.values}['save_failures'] == '1'


@pytest.mark.ros
def test_7_driver_counts_resyncs_per_event_and_warns_under_garbage(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from accel_selfcal.ros import diagnostics as diag
    from accel_selfcal.ros.driver_node import ZstarDriverNode
    from accel_selfcal.zstar.emulator import FaultRates, ZstarEmulator
    with ZstarEmulator(_indexed_recording(), faults=FaultRates(garbage=0.5, seed=1)) as emu:
        node = ZstarDriverNode(context=ros_context, parameter_overrides=[
            Parameter('port', value=emu.port_path), Parameter('rate_hz', value=100.0)])
        ex = SingleThreadedExecutor(context=ros_context)
        ex.add_node(node)
        try:
            # until 30 published and 24 answers behind garbage (half of them over 10)
            deadline = time.monotonic() + 15
            while ((node.counters['published'] < 30 or emu.counters['garbage_bytes'] < 4 * 24)
                   and time.monotonic() < deadline):
                ex.spin_once(timeout_sec=0.05)
            node._diag_mark = {}       # the whole run as one diagnostics period
            level, message = node._link_level()
        finally:
            node.destroy_node()
            ex.shutdown(timeout_sec=1.0)
        garbage_answers = emu.counters['garbage_bytes'] // 4
    assert node.counters['resyncs'] >= 0.5 * garbage_answers > 10
    assert level == diag.WARN and 'faulty answers' in message


def test_7_frozen_and_silence_lower_the_link_level():
    from accel_selfcal.ros import diagnostics as diag
    from accel_selfcal.ros.driver_node import ZstarDriverNode
    from accel_selfcal.ros.health import FrozenRule

    class Clock:
        ros_time_is_active = False

    class Fake:
        counters = dict.fromkeys(('polls', 'published', 'timeouts', 'unpaired', 'resyncs'), 0)
        _diag_mark = {}
        connected = True
        _problem = ''
        _rate_hz = 20.0
        _frozen = FrozenRule(2.0, 20.0)   # frozen_warn_s:=2.0 (the default is 600 s)

        def get_clock(self):
            return Clock()
    fake = Fake()
    fake._frozen.identical = 100
    fake._last_rx = time.monotonic()
    level, message = ZstarDriverNode._link_level(fake)
    assert level == diag.WARN and 'frozen' in message
    fake._last_rx = time.monotonic() - 2.0
    level, message = ZstarDriverNode._link_level(fake)
    assert level == diag.ERROR and 'no byte' in message


# -- item 8: messages -----------------------------------------------------------------
@pytest.mark.ros
@pytest.mark.parametrize('argv, words', [
    (['--ros-args', '--params-file', '/nonexistent.yaml'], ['params file']),
    (['--ros-args', '-p', 'window_size'], ['window_size']),
])
def test_8_calibrator_bad_arguments_one_line_exit_2(tmp_path, argv, words):
    _one_line_exit_2(_run([sys.executable, '-c', CAL] + argv, tmp_path), *words)


@pytest.mark.ros
@pytest.mark.parametrize('argv', [['--ros-args', '-p', 'port:='],
                                  ['--ros-args', '-p', 'g_range:=5.0']])
def test_8_driver_module_bad_value_exits_2(tmp_path, argv):
    proc = _run([sys.executable, '-m', 'accel_selfcal.ros.driver_node'] + argv, tmp_path)
    _one_line_exit_2(proc, 'zstar_driver')


@pytest.mark.ros
def test_8_unknown_parameter_warned_with_the_closest_name(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    from accel_selfcal.ros.startup import unknown_parameters
    node = CalibratorNode(context=ros_context, parameter_overrides=[
        Parameter('state_file', value=str(tmp_path / 's.json')),
        Parameter('windowsize', value=60)])
    try:
        assert unknown_parameters(node) == [('windowsize', 'window_size')]
    finally:
        node.destroy_node()


@pytest.mark.parametrize('argv', [['--rate', '0'], ['--rate', '-5'], ['--unplug-every', '0']])
def test_8_emulator_bad_rate_is_a_usage_error(argv, capsys):
    from accel_selfcal.zstar.emulator import main
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert 'must be > 0' in capsys.readouterr().err


def test_8_calibrate_constant_recording_says_what_moved(tmp_path, capsys):
    from accel_selfcal import cli
    from accel_selfcal.bag import write_recording
    from accel_selfcal.core.types import Recording
    n = 4000
    path = tmp_path / 'const'
    write_recording(path, Recording(
        t_ns=np.arange(n, dtype=np.int64) * 50_000_000,
        raw=np.tile(np.array([128, 128, 151], dtype=np.uint8), (n, 1)), rate_hz=20.0,
        factory=CalibrationMap([128, 128, 128], [23, 23, 23], method='factory')))
    assert cli.main(['calibrate', str(path), '--method', 'gravity', '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert cli.main(['calibrate', str(path), '--method', 'gravity']) == 0
    text = capsys.readouterr().out
    prior = np.array([128.0, 128.0, 128.0])
    rows = [ln for ln in text.splitlines() if ln[:2] in ('x ', 'y ', 'z ')]
    for axis, line in zip('xyz', rows):
        i = 'xyz'.index(axis)
        if 'kept from the prior' in line and 'offset estimated' not in line:
            assert result['offset'][i] == pytest.approx(prior[i]), line
