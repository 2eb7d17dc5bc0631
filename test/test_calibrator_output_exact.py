"""calibrator_output by value: the covariance bytes, the activity window, the map message.

No node, no rclpy spin: the functions are called on constructed inputs and their
outputs read back (the covariance in the output unit, g^2 or (m/s^2)^2; the window's span
in seconds; the map in input units), exactly where the arithmetic is exact.
"""
import collections
import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from geometry_msgs.msg import Vector3Stamped
from std_msgs.msg import Float64MultiArray

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
from accel_selfcal.core.units import STANDARD_GRAVITY
from accel_selfcal.ros.calibrator_input import read_layout
from accel_selfcal.ros.calibrator_output import (ActiveLatch, is_covariance, map_message,
                                                 MapLatch,
                                                 MAX_INPUT_COVARIANCES, output_covariance,
                                                 OutputCovariance, scaled, window_message,
                                                 WindowSpan)
from accel_selfcal.ros.imu_cdr import CDR_BE, CDR_LE, COV_FROM_END, ZERO_COV
from imu_bytes import imu_cdr

MS = 1_000_000


class _Pipe:
    """What OutputCovariance reads of a pipeline: its map and its covariance in g^2."""

    def __init__(self, cov, sens=(16.0, 16.0, 16.0)):
        self.calibration = CalibrationMap([128.0] * 3, list(sens))
        self.cov = np.asarray(cov, dtype=float)
        self.calls = 0

    def output_covariance(self):
        self.calls += 1
        return self.cov


def _cov(blob, cdr=CDR_LE):
    return np.array(cdr.cov.unpack(blob)).reshape(3, 3)


# -- output_covariance: the input's covariance carried into the output unit ---------------
def test_output_covariance_of_integer_inputs_is_the_float_quotient():
    # integer sensitivity, scale and counts^2: 1 / 4 per axis, not 0 (floor division)
    cov = output_covariance(np.zeros((3, 3)), [[16, 0, 0], [0, 64, 0], [0, 0, 4]],
                            [4, 8, -2], 1)
    assert cov.dtype == np.float64
    assert np.diag(cov).tolist() == [1.0, 1.0, 1.0]
    cross = output_covariance(np.zeros((3, 3)), np.ones((3, 3)), [2, 4, 8], 1)
    assert cross[0, 1] == 1 / 8 and cross[1, 2] == 1 / 32 and cross[0, 2] == 1 / 16


def test_output_covariance_scales_by_the_unit_per_g_squared():
    own = np.eye(3) * 0.5
    cov = output_covariance(own, np.eye(3) * 256.0, [16.0] * 3, 2.0)   # 2 units per g
    assert np.diag(cov).tolist() == [4.5, 4.5, 4.5]   # 256 * (2 / 16)^2 + 0.5
    nan = np.eye(3)
    nan[2, 0] = np.nan
    assert output_covariance(own, nan, [16.0] * 3, 1.0) is own


def test_an_input_matrix_that_is_no_covariance_leaves_the_own_one():
    own = np.eye(3) * 0.5
    for bad in ([[-1, 0, 0], [0, 0, 0], [0, 0, 0]],                 # REP-145: no estimate
                [[1, 0.5, 0], [-0.5, 1, 0], [0, 0, 1]],             # not symmetric
                [[1, 2, 0], [2, 1, 0], [0, 0, 1]]):                 # an eigenvalue -1
        assert output_covariance(own, bad, [16.0] * 3, 1.0) is own
    # integers are read as floats (an integer matrix's eigenvalues, its quotient)
    got = output_covariance(own, [[256, 0, 0], [0, 256, 0], [0, 0, 256]], [16, 16, 16], 1)
    assert np.diag(got).tolist() == [1.5, 1.5, 1.5]


def test_is_covariance_to_rounding_at_any_scale():
    assert is_covariance(np.zeros((3, 3)))                            # all zero: a covariance
    assert is_covariance(np.zeros((0, 0)))                            # nothing to refuse
    assert is_covariance(np.diag([1e300, 1e300, 0.0]))                # no overflow
    assert is_covariance(np.diag([1e-300, 2e-300, 3e-300]))           # no underflow to "0"
    assert not is_covariance(np.diag([1e-300, 1e-300, -1e-300]))
    assert is_covariance([[1, 0.5, 0], [0.5, 1, 0], [0, 0, 0]])
    assert is_covariance([[4, 2, 0], [2, 1, 0], [0, 0, 1]])           # singular, PSD
    # rounding: off by 1e-10 of the largest passes, by 1e-8 does not
    m = np.array([[1.0, 0.5, 0], [0.5 + 1e-10, 1.0, 0], [0, 0, 1.0]])
    assert is_covariance(m) and is_covariance(m * 1e6)
    m[1, 0] = 0.5 + 1e-8
    assert not is_covariance(m) and not is_covariance(m * 1e6)
    assert is_covariance([[1, 0, 0], [1e-9, 1, 0], [0, 0, 1]])      # 1e-9 off: still taken
    # an eigenvalue down to -1e-9 of the largest passes, below it does not (at any scale)
    for scale in (1.0, 1e-6, 1e6):
        assert is_covariance(np.diag([1.0, 1.0, -1e-10]) * scale)
        assert is_covariance(np.diag([1.0, 1.0, -5e-10]) * scale)
        assert not is_covariance(np.diag([1.0, 1.0, -1.2e-9]) * scale)
        assert not is_covariance(np.diag([1.0, 1.0, -1e-8]) * scale)
    assert is_covariance(np.diag([1.0, 1.0, -1e-9]))
    assert not is_covariance([[np.nan, 0], [0, 1]]) and not is_covariance([[np.inf]])
    assert not is_covariance(np.ones((2, 3))) and not is_covariance(np.ones(3))
    assert not is_covariance(np.ones((3, 3, 3)))
    # a matrix whose symmetric part is PSD but whose skew part is not zero: refused
    assert not is_covariance([[1, 1, 0], [-1, 1, 0], [0, 0, 1]])
    assert is_covariance([[2, 1, 0], [1, 2, 0], [0, 0, 2]])
    assert not is_covariance([[1, 1.5, 0], [1.5, 1, 0], [0, 0, 1]])   # eigenvalue -0.5
    assert type(is_covariance(np.eye(3))) is bool


# -- the cached blob -------------------------------------------------------------------
def test_blob_in_m_per_s2_is_the_g_covariance_times_g_squared_exactly():
    own = np.diag([1e-4, 2e-4, 3e-4])
    pipe = _Pipe(own)
    data = imu_cdr(0, 'f', (1, 2, 3))
    lay = read_layout(data)
    si = _cov(OutputCovariance().blob(pipe, STANDARD_GRAVITY, lay, data))
    assert np.diag(si).tolist() == (np.diag(own) * STANDARD_GRAVITY ** 2).tolist()
    three = _cov(OutputCovariance().blob(pipe, 3.0, lay, data))
    np.testing.assert_allclose(np.diag(three), np.diag(own) * 9.0, rtol=1e-15)


def test_blob_of_a_real_pipeline_is_its_output_covariance_in_the_output_unit():
    real = StreamingPipeline(PipelineConfig(window_size=10), CalibrationMap.nominal(4.0))
    data = imu_cdr(0, 'f', (128, 128, 151))
    lay = read_layout(data)
    g = _cov(OutputCovariance().blob(real, 1.0, lay, data))
    np.testing.assert_allclose(g, real.output_covariance(), rtol=1e-15)
    assert g[0, 0] > 0
    si = _cov(OutputCovariance().blob(real, STANDARD_GRAVITY, lay, data))
    np.testing.assert_allclose(si, g * STANDARD_GRAVITY ** 2, rtol=1e-12)


def test_blob_adds_the_input_covariance_to_the_pipelines_in_either_byte_order():
    pipe = _Pipe(np.eye(3) * 1e-4)
    out = OutputCovariance()
    cov_in = [4.0, 0, 0, 0, 4.0, 0, 0, 0, 4.0]
    for order, cdr in (('<', CDR_LE), ('>', CDR_BE)):
        data = imu_cdr(0, 'f', (1, 2, 3), cov=cov_in, order=order)
        cov = _cov(out.blob(pipe, 1.0, read_layout(data), data), cdr)
        np.testing.assert_allclose(np.diag(cov), [4.0 / 256 + 1e-4] * 3, rtol=1e-15)


def test_blob_of_the_same_zero_covariance_bytes_follows_each_messages_byte_order():
    pipe = _Pipe(np.diag([1e-4, 2e-4, 3e-4]))
    out = OutputCovariance()
    le = imu_cdr(0, 'f', (1, 2, 3), order='<')
    be = imu_cdr(0, 'f', (1, 2, 3), order='>')
    assert le[-COV_FROM_END:] == be[-COV_FROM_END:] == ZERO_COV   # the same 72 bytes
    a = out.blob(pipe, 1.0, read_layout(le), le)
    b = out.blob(pipe, 1.0, read_layout(be), be)
    assert np.diag(_cov(a, CDR_LE)).tolist() == [1e-4, 2e-4, 3e-4]
    assert np.diag(_cov(b, CDR_BE)).tolist() == [1e-4, 2e-4, 3e-4]
    assert a != b and pipe.calls == 1
    assert len(out._cache[4]) == 2


def test_blob_keeps_one_entry_per_input_covariance_and_recomputes_nothing_cached():
    pipe = _Pipe(np.zeros((3, 3)))
    out = OutputCovariance()
    first = imu_cdr(0, 'f', (1, 2, 3), cov=[4.0] + [0.0] * 8)
    second = imu_cdr(5 * MS, 'f', (9, 9, 9), cov=[8.0] + [0.0] * 8)
    a = out.blob(pipe, 1.0, read_layout(first), first)
    b = out.blob(pipe, 1.0, read_layout(second), second)
    assert _cov(a)[0, 0] == 4.0 / 256 and _cov(b)[0, 0] == 8.0 / 256
    assert out.blob(pipe, 1.0, read_layout(first), first) is a      # cached, same bytes
    assert pipe.calls == 1 and len(out._cache[4]) == 2


def test_blob_cache_holds_at_most_one_more_than_its_bound_then_starts_over():
    pipe = _Pipe(np.zeros((3, 3)))
    out = OutputCovariance()
    sizes = []
    for k in range(MAX_INPUT_COVARIANCES + 3):
        data = imu_cdr(0, 'f', (1, 2, 3), cov=[float(k + 1)] + [0.0] * 8)
        assert _cov(out.blob(pipe, 1.0, read_layout(data), data))[0, 0] == (k + 1) / 256
        sizes.append(len(out._cache[4]))
    # filled to MAX + 1 entries; the next new covariance clears it and is the only one
    assert MAX_INPUT_COVARIANCES == 64
    assert sizes[MAX_INPUT_COVARIANCES] == MAX_INPUT_COVARIANCES + 1
    assert sizes[MAX_INPUT_COVARIANCES + 1:] == [1, 2]
    assert pipe.calls == 1


def test_blob_recomputes_for_a_new_scale_pipeline_or_map_only():
    pipe = _Pipe(np.eye(3))
    out = OutputCovariance()
    data = imu_cdr(0, 'f', (1, 2, 3))
    lay = read_layout(data)
    out.blob(pipe, 1.0, lay, data)
    out.blob(pipe, 1.0, lay, data)
    assert pipe.calls == 1
    assert _cov(out.blob(pipe, 3.0, lay, data))[1, 1] == 9.0 and pipe.calls == 2
    assert _cov(out.blob(pipe, 3.0, lay, data))[1, 1] == 9.0 and pipe.calls == 2
    pipe.calibration = CalibrationMap([128.0] * 3, [32.0] * 3)
    given = imu_cdr(0, 'f', (1, 2, 3), cov=[1024.0] + [0.0] * 8)
    assert _cov(out.blob(pipe, 1.0, read_layout(given), given))[0, 0] == 2.0   # 1 + 1024/32^2
    assert pipe.calls == 3
    # another pipeline holding the same map object (a reset starts from the same prior)
    other = _Pipe(np.eye(3) * 3.0)
    other.calibration = pipe.calibration
    assert _cov(out.blob(other, 1.0, read_layout(given), given))[0, 0] == 4.0
    assert other.calls == 1


# -- accel/activity_window -------------------------------------------------------------
def test_window_message_span_is_exact_in_seconds_and_round_trips():
    msg = window_message(12 * 10**9 + 250 * MS, 'imu', False, 0.5, first_ns=10 * 10**9)
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (0.0, 0.5, 2.25)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 250 * MS)
    back = deserialize_message(serialize_message(msg), Vector3Stamped)
    assert back.header.frame_id == 'imu' and back.vector.z == 2.25
    zero = window_message(3 * 10**9, '', True, 2, first_ns=0)
    assert zero.vector.z == 3.0 and zero.vector.y == 2.0 and zero.vector.x == 1.0
    assert isinstance(zero.vector.y, float)
    same = window_message(3 * 10**9, 'x', True, 1.0, first_ns=3 * 10**9)
    assert same.vector.z == 0.0


@pytest.mark.parametrize('active, x', [(True, 1.0), (False, 0.0), (1, 1.0), (0, 0.0),
                                       (None, 0.0)])
def test_window_message_verdict_is_one_or_zero(active, x):
    assert window_message(10**9, 'f', active, 0.0).vector.x == x


# -- accel/calibration -----------------------------------------------------------------
def test_map_message_holds_six_floats_in_input_units():
    cal = CalibrationMap([127.5, 128, 126.25], [23, -22.5, 24])
    msg = map_message(cal)
    assert list(msg.data) == [127.5, 128.0, 126.25, 23.0, -22.5, 24.0]
    assert all(type(v) is float for v in msg.data)
    back = deserialize_message(serialize_message(msg), Float64MultiArray)
    assert list(back.data) == [127.5, 128.0, 126.25, 23.0, -22.5, 24.0]


# -- what moved out of the node (issue 30): scaling, accel/active, windows, the map -------
def test_scaled_is_the_output_unit_exactly():
    assert scaled(0.5, -1.0, 2.0, 1.0) == (0.5, -1.0, 2.0)
    assert scaled(0.5, -1.0, 2.0, 2.0) == (1.0, -2.0, 4.0)
    assert scaled(1.0, 0.25, -0.5, STANDARD_GRAVITY) == (
        STANDARD_GRAVITY, 0.25 * STANDARD_GRAVITY, -0.5 * STANDARD_GRAVITY)
    assert scaled(1.0, 3.0, 0.0, 0.5) == (0.5, 1.5, 0.0)


def test_scaled_refuses_what_is_not_finite_on_every_axis_and_after_scaling():
    for bad in (math.nan, math.inf, -math.inf):
        assert scaled(bad, 1.0, 1.0, 1.0) is None
        assert scaled(1.0, bad, 1.0, 1.0) is None
        assert scaled(1.0, 1.0, bad, 1.0) is None
    assert scaled(1e308, 1.0, 1.0, 10.0) is None            # overflows in the output unit
    assert scaled(1.0, 1e308, 1.0, 10.0) is None
    assert scaled(1.0, 1.0, 1e308, 10.0) is None
    assert scaled(1e308, 1.0, 1.0, 1.0) == (1e308, 1.0, 1.0)


def test_active_latch_on_change_publishes_the_first_verdict_and_each_change():
    latch = ActiveLatch(per_sample=False)
    assert not latch.per_sample and latch.last is None and list(latch.changes) == []
    assert [latch.publishes(v) for v in (False, False, True, True, True, False, True)] == [
        True, False, True, False, False, True, True]
    assert list(latch.changes) == [False, True, False, True] and latch.last is True


def test_active_latch_first_verdict_true_is_published():
    latch = ActiveLatch(0)
    assert latch.publishes(True) and not latch.publishes(True)
    assert list(latch.changes) == [True]


def test_active_latch_keeps_the_last_100_changes():
    latch = ActiveLatch(per_sample=False)
    for k in range(150):
        assert latch.publishes(k % 2 == 0)
    assert len(latch.changes) == 100 and latch.changes[0] is True and latch.changes[-1] is False


def test_active_latch_per_sample_publishes_every_verdict_and_keeps_none():
    latch = ActiveLatch(per_sample=1)
    assert latch.per_sample is True
    assert all(latch.publishes(v) for v in (False, False, True, True))
    assert list(latch.changes) == [] and latch.last is None


class _WinPipe:
    """What WindowSpan reads of a pipeline: its last window and that window's score."""

    def __init__(self):
        self.last_window = None
        self.last_score = 0.0


Win = collections.namedtuple('Win', 'active')


def test_window_span_publishes_each_closed_window_once_with_its_span():
    span, pipe = WindowSpan(), _WinPipe()
    span.start(1_000 * MS)
    assert span.first == 1_000 * MS
    span.start(1_050 * MS)                                   # the first stays the first
    assert span.first == 1_000 * MS
    assert span.closed(pipe, 1_050 * MS, 'imu') is None       # no window yet
    pipe.last_window, pipe.last_score = Win(True), 2.5
    msg = span.closed(pipe, 2_950 * MS, 'imu')
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (1.0, 2.5, 1.95)
    assert msg.header.frame_id == 'imu'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (2, 950 * MS)
    assert span.first is None and span.seen is pipe.last_window
    assert span.closed(pipe, 3_000 * MS, 'imu') is None       # the same window: once
    span.start(3_000 * MS)
    pipe.last_window, pipe.last_score = Win(False), 0.25
    msg = span.closed(pipe, 4_000 * MS, 'imu')
    assert (msg.vector.x, msg.vector.y, msg.vector.z) == (0.0, 0.25, 1.0)


def test_window_span_restart_forgets_the_first_stamp():
    span, pipe = WindowSpan(), _WinPipe()
    span.start(1_000 * MS)
    span.restart()
    assert span.first is None
    span.start(1_500 * MS)
    pipe.last_window = Win(False)
    assert span.closed(pipe, 2_000 * MS, None).vector.z == 0.5


def test_window_span_of_a_new_pipeline_publishes_nothing_and_starts_over():
    """A reset or a factory prior brings a pipeline whose last window is None again."""
    span, pipe = WindowSpan(), _WinPipe()
    pipe.last_window = Win(True)
    span.start(1_000 * MS)
    assert span.closed(pipe, 2_000 * MS, 'a') is not None
    span.start(2_050 * MS)
    pipe.last_window = None
    assert span.closed(pipe, 2_100 * MS, 'a') is None
    assert span.seen is None and span.first is None


def test_window_span_without_a_first_stamp_has_no_span():
    span, pipe = WindowSpan(), _WinPipe()
    pipe.last_window = Win(True)
    assert span.closed(pipe, 2_000 * MS, 'a').vector.z == 0.0


def test_map_latch_publishes_a_map_once_and_each_new_one():
    latch = MapLatch()
    a = CalibrationMap([128.0] * 3, [16.0] * 3)
    b = CalibrationMap([128.0] * 3, [16.0] * 3)              # equal, but another map
    assert latch.published is None
    assert latch.changed(a) and latch.published is a
    assert not latch.changed(a)
    assert latch.changed(b) and latch.published is b
    assert latch.changed(a)
