"""CalibratorNode in-process under hostile inputs a probe found (docs/faults.md, C1-C6).

Each sample goes through the node's real callback (``_on_raw`` on serialized bytes,
``_on_temperature``); what is checked is what a user sees: the counters and statuses of
/diagnostics, the published messages, the state file. No executor, no DDS traffic.
"""
import json
import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, Temperature

from accel_selfcal.ros.calibrator_node import CalibratorNode, DROP_KINDS
from accel_selfcal.ros.conversions import make_imu

pytestmark = pytest.mark.ros

PERIOD = 50_000_000          # ns: 20 Hz, the default profile's rate
REST = (128.0, 128.0, 151.0)
POSES = [(128.0, 128.0, 151.0), (151.0, 128.0, 128.0), (128.0, 151.0, 128.0)]


@pytest.fixture
def make_node(ros_context, tmp_path):
    made = []

    def make(namespace='', **params):
        params.setdefault('state_file', str(tmp_path / f'state{len(made)}.json'))
        params.setdefault('save_period_s', 0.0)
        node = CalibratorNode(context=ros_context, diagnostics_timer=False, namespace=namespace,
                              parameter_overrides=[Parameter(k, value=v)
                                                   for k, v in params.items()])
        node.sent = []
        node._pub_cal.publish = node.sent.append
        made.append(node)
        return node
    yield make
    for node in made:
        node.destroy_node()


def _raw(t_ns, xyz=REST, frame='accel_link', cov=None):
    return serialize_message(make_imu(int(t_ns), frame, xyz, cov))


def _stream(node, t, count, xyz=REST):
    """Feed ``count`` samples at 20 Hz after stamp ``t`` (counts +-1 of ``xyz``); return
    the last stamp."""
    rng = np.random.default_rng(1)
    for _ in range(count):
        t += PERIOD
        node._on_raw(_raw(t, tuple(np.asarray(xyz) + rng.integers(-1, 2, 3))))
    return t


def _input(node):
    statuses = node.diagnostic_statuses(messages=False)
    (status,) = [s for s in statuses if s[1].endswith(': input')]
    return {k: int(v) if v.isdigit() else v for k, v in dict(status[4]).items()}


def _accounted(node):
    c = node.counters()
    return c['received'] == c['published'] + sum(c[k] for k in DROP_KINDS)


def _start():
    return time.time_ns() - 600 * 10**9


@pytest.mark.parametrize('bad', [dict(xyz=(math.nan, 128.0, 151.0)),
                                 dict(xyz=(300.0, 128.0, 151.0)), dict(frame='other')])
def test_a_dropped_sample_is_counted_once_not_also_as_lost(make_node, bad):
    node = make_node()
    t = _start()
    for k in range(400):
        t += PERIOD
        node._on_raw(_raw(t, **({'xyz': REST} | bad)) if k % 10 == 5 else _raw(t))
    values = _input(node)
    assert values['received'] == 400 and values['published'] == 360
    assert sum(values[k] for k in DROP_KINDS) == 40
    assert values['lost_estimate'] == 0
    # a sample that never came still counts, beside the dropped ones
    t += 3 * PERIOD                      # two missing
    node._on_raw(_raw(t))
    assert node.counters()['lost_estimate'] == 2


@pytest.mark.parametrize('step_ns', [1, 1000])
def test_a_start_up_burst_is_no_reason_to_count_losses(make_node, step_ns):
    node = make_node()
    t = _start()
    for _ in range(17):                  # a backlog flushed on connect
        t += step_ns
        node._on_raw(_raw(t))
    t = _stream(node, t, 40)
    assert node.counters()['lost_estimate'] == 0
    node.diagnostic_statuses(messages=False)   # the next measurement
    t = _stream(node, t, 40)
    assert _input(node)['lost_estimate'] == 0 and _accounted(node)


def test_stamps_one_nanosecond_apart_with_an_hour_window_are_taken(make_node):
    node = make_node(window_seconds=3600.0)
    t = _start()
    for _ in range(60):
        t += 1
        node._on_raw(_raw(t))            # the rate probe measures 1 GHz: no exception
    assert _accounted(node) and node.counters()['published'] == 60
    assert node._config.window_size == 100000   # an hour at 1 GHz, at the most


@pytest.mark.parametrize('reading', [1e308, 1e200, -300.0, 1000.0, math.inf])
def test_a_temperature_that_is_no_reading_is_a_counted_drop_and_saves_go_on(
        make_node, reading):
    node = make_node()
    learner = node._pipeline.learners['gravity']
    t = _start()
    for k in range(6):
        node._on_temperature(Temperature(temperature=reading))
        t = _stream(node, t, 60, POSES[k % 3])
    assert learner.temperature is None
    assert _input(node)['temperature_dropped'] == 6
    for k in range(30):
        node._on_temperature(Temperature(temperature=25.0))
        t = _stream(node, t, 60, POSES[k % 3])
    assert learner.temperature == 25.0
    ok, message = node._save_logged()
    assert ok, message
    saved = json.loads(open(node._state.path).read())
    assert saved['payload'] and _accounted(node)
    assert node.counters()['pipeline_error'] == 0


def test_a_temperature_at_the_ends_of_the_range_is_taken(make_node):
    node = make_node()
    learner = node._pipeline.learners['gravity']
    for reading in (-100.0, 200.0, 36.6):
        node._on_temperature(Temperature(temperature=reading))
        assert learner.temperature == reading
    assert node._bad_temperature == 0


@pytest.mark.parametrize('cov', [[-1e4, 0, 0, 0, -1e4, 0, 0, 0, -1e4],
                                 [-1.0] + [0.0] * 8,          # REP-145: no estimate
                                 [1.0, 0.5, 0, -0.5, 1.0, 0, 0, 0, 1.0],   # asymmetric
                                 [1.0, 2.0, 0, 2.0, 1.0, 0, 0, 0, 1.0]])   # eigenvalue -1
def test_an_input_covariance_that_is_no_covariance_is_ignored(make_node, cov):
    node = make_node()
    t = _stream(node, _start(), 40)
    own = deserialize_message(node.sent[-1], Imu).linear_acceleration_covariance
    node._on_raw(_raw(t + PERIOD, cov=cov))
    out = np.asarray(deserialize_message(node.sent[-1], Imu)
                     .linear_acceleration_covariance).reshape(3, 3)
    np.testing.assert_array_equal(out, np.asarray(own).reshape(3, 3))
    assert np.all(np.diag(out) >= 0) and np.array_equal(out, out.T)
    # a real one is carried: 16 counts^2 at about 23.3 counts per g
    node._on_raw(_raw(t + 2 * PERIOD, cov=[16.0, 0, 0, 0, 16.0, 0, 0, 0, 16.0]))
    carried = deserialize_message(node.sent[-1], Imu).linear_acceleration_covariance
    assert carried[0] > own[0] + 0.02


def _calibration(node):
    statuses = node.diagnostic_statuses(messages=False)
    (status,) = [s for s in statuses if s[1].endswith(': calibration')]
    return status[0], status[2]


@pytest.mark.parametrize('units,one_g,why', [('g', 9.80665, '0 far from 1 g'),
                                             ('m/s^2', 1.0, 'far from 1 g under the prior, 0')])
def test_a_stream_in_another_unit_than_input_units_warns(make_node, units, one_g, why):
    """m/s^2 data under input_units g (and g under m/s^2): no still window is usable, and
    the calibration status says to check input_units, where it stayed OK in warm-up."""
    node = make_node(input_units=units)
    rng = np.random.default_rng(0)
    t = _start()
    poses = [(0, 0, 1), (1, 0, 0), (0, 1, 0), (0, 0, -1)]
    for k in range(20):
        for _ in range(60):
            t += PERIOD
            node._on_raw(_raw(t, tuple(one_g * np.asarray(poses[k % 4])
                                       + rng.normal(0, 0.01 * one_g, 3))))
    level, message = _calibration(node)
    assert level == 1 and message.endswith('moving too much): is input_units right?')
    assert why in message
    # the same stream in the unit it is said to be in: OK
    right = make_node('right', input_units=units)
    t = _start()
    for k in range(20):
        for _ in range(60):
            t += PERIOD
            right._on_raw(_raw(t, tuple(np.asarray(poses[k % 4]) * (9.80665 if units ==
                                                                    'm/s^2' else 1.0)
                                        + rng.normal(0, 0.01, 3))))
    assert _calibration(right)[0] == 0


@pytest.mark.parametrize('field,value', [('mean_degc', -300.0), ('last', 1e9), ('now', 250.0)])
def test_a_saved_temperature_that_is_no_reading_moves_the_state_aside(make_node, tmp_path,
                                                                      field, value):
    """A state saved before readings were range-checked (-300 and 1e9 degC went in, and
    slopes fitted to them) is not restored: moved aside, the node starts fresh."""
    path = str(tmp_path / 'warm.json')
    node = make_node('warm', state_file=path)
    t = _start()
    for k in range(30):
        node._on_temperature(Temperature(temperature=20.0 + k / 3))
        t = _stream(node, t, 60, POSES[k % 3])
    assert node._save_logged()[0]
    node.destroy_node()
    envelope = json.loads(open(path).read())
    state = envelope['payload']['pipeline']['learners']['gravity']['temperature']
    assert 'bins' in state and state['mean_degc']
    if field == 'mean_degc':
        state['mean_degc'][0] = value
    else:
        state[field] = value
    open(path, 'w').write(json.dumps(envelope))
    again = make_node('warm', state_file=path)
    assert again._pipeline.learners['gravity'].temperature is None      # fresh
    moved = [p for p in tmp_path.iterdir() if p.name.startswith('warm.json.')]
    assert moved, sorted(p.name for p in tmp_path.iterdir())


def _at_rate(node, t, hz, seconds):
    """Feed ``seconds`` of samples at ``hz`` with a diagnostics period each second (the
    loss counter measures the rate again then, as the node's 1 Hz timer makes it)."""
    step = int(round(1e9 / hz))
    for _ in range(int(seconds)):
        for _ in range(int(hz)):
            t += step
            node._on_raw(_raw(t))
        node.diagnostic_statuses(messages=False)
    return t


def test_a_driver_rate_changed_at_runtime_resizes_the_window_and_loses_nothing(make_node):
    """20 Hz, then 50 Hz (``ros2 param set /zstar_driver rate_hz 50.0``), then 20 Hz: the
    2 s window follows (40, 100, 40 samples) and no sample is counted lost."""
    node = make_node()
    t = _at_rate(node, _start(), 20, 5)
    assert node._config.window_size == 40
    t = _at_rate(node, t, 50, 5)
    assert node._config.window_size == 100 and node._rate_hz == pytest.approx(50.0)
    learner = node._pipeline.learners['gravity']
    assert learner.rate_hz == pytest.approx(50.0)   # its seconds are the stream's
    t = _at_rate(node, t, 20, 5)
    assert node._config.window_size == 40 and node._rate_hz == pytest.approx(20.0)
    assert learner.rate_hz == pytest.approx(20.0)
    # 15 s of stream: the learner's clock says 15 s too, within the probes' windows
    assert learner._last_t == pytest.approx(15.0, abs=2.5)
    assert node.counters()['lost_estimate'] == 0
    # samples really lost at the new rate still count
    t += 3 * 50_000_000
    node._on_raw(_raw(t))
    assert node.counters()['lost_estimate'] == 2
    # a reset keeps counting the learner's seconds at the rate the stamps show
    other = make_node('other')
    _at_rate(other, _start(), 50, 3)
    other._srv_reset(None, SimpleNamespace(success=None, message=None))
    assert other._pipeline.learners['gravity'].rate_hz == pytest.approx(50.0)
    # a window given in samples stays as given
    fixed = make_node('fixed', window_size=40)
    t = _at_rate(fixed, _start(), 20, 3)
    _at_rate(fixed, t, 50, 4)
    assert fixed._config.window_size == 40
