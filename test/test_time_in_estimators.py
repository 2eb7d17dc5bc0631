"""Time in the streaming estimators: gaps, uneven windows, revisits after drift (issue 30).

The other tests feed back-to-back windows, where every step is one window (dt about 1 s)
and a term that forgets to multiply by dt is invisible. Here the same windows arrive with
gaps of an hour and more, so the random walk between them, the fading of the direction
bins and the widening of the prior must each scale with the time that passed.
"""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity import GravityLearner
from gravity_sensor import W, TRUE, NOMINAL

RATE = 20.0
HOUR = int(3600 * RATE)          # samples in one hour
DRIFT = 0.02                     # the learner's default offset random walk, g per sqrt(h)


def _sphere(rng, count):
    v = rng.normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


class _Win:
    active = False
    deviation = 0.1

    def __init__(self, samples, start):
        self.samples, self.start = samples, start


def _windows(poses, rng, cal=TRUE, start=0, per_pose=3, noise_g=0.004):
    out = []
    for u in poses:
        for _ in range(per_pose):
            out.append(_Win(cal.inverse(u + rng.normal(0.0, noise_g, (W, 3))), start))
            start += W
    return out, start


def _learned(seed=1):
    rng = np.random.default_rng(seed)
    learner = GravityLearner(NOMINAL, rate_hz=RATE)
    wins, end = _windows(_sphere(rng, 60), rng)
    for w in wins:
        learner.on_window(w)
    return learner, end, rng


def _sd_after_gap(hours):
    learner, end, rng = _learned()
    before = np.array(learner.quality()['offset_sd_g'])
    (win,), _ = _windows(np.array([[0.0, 0.0, 1.0]]), rng, start=end + int(hours * HOUR),
                         per_pose=1)
    learner.on_window(win)
    return before, np.array(learner.quality()['offset_sd_g'])


def test_offset_sd_grows_by_the_random_walk_over_a_gap():
    """After an hour without a still window the x and y offsets (not seen by the one z-up
    window that ends the gap) are as uncertain as an hour of 20 mg/sqrt(h) drift makes
    them: sd^2 grows by about DRIFT^2, so the sd goes from ~3 mg to ~20 mg (a random walk
    added per window, not per second, leaves it at ~3 mg)."""
    before, after = _sd_after_gap(1.0)
    assert np.all(before < 0.005), before
    for ax in (0, 1):
        gained = after[ax] ** 2 - before[ax] ** 2
        assert gained == pytest.approx(DRIFT ** 2, rel=0.25), (ax, after, before)
    assert after[2] > 2 * before[2]   # the z window only partly restores z


def test_random_walk_scales_with_the_length_of_the_gap():
    """Uneven windows: a gap four times as long adds four times the variance."""
    b1, one = _sd_after_gap(1.0)
    b4, four = _sd_after_gap(4.0)
    np.testing.assert_array_equal(b1, b4)
    for ax in (0, 1):
        ratio = (four[ax] ** 2 - b4[ax] ** 2) / (one[ax] ** 2 - b1[ax] ** 2)
        assert ratio == pytest.approx(4.0, rel=0.15), (ax, ratio)


def test_back_to_back_and_spread_out_windows_differ_only_by_the_time():
    """The same windows spread over ten hours end less certain than back to back."""
    rng = np.random.default_rng(5)
    wins, _ = _windows(_sphere(rng, 40), rng)
    tight = GravityLearner(NOMINAL, rate_hz=RATE)
    spread = GravityLearner(NOMINAL, rate_hz=RATE)
    for k, w in enumerate(wins):
        tight.on_window(w)
        spread.on_window(_Win(w.samples, k * (10 * HOUR // len(wins))))
    sd_tight = np.array(tight.quality()['offset_sd_g'])
    sd_spread = np.array(spread.quality()['offset_sd_g'])
    assert np.all(sd_spread > 1.5 * sd_tight), (sd_tight, sd_spread)


def test_revisit_after_drift_during_a_gap_follows_the_new_offset():
    """The x offset drifts by +3 counts during a one-hour gap; the whole sphere is then
    seen again. The old bins fade (time constant memory_s, minutes), so the estimate moves
    to the new offset, not halfway (bins that never fade read about 133.1)."""
    learner, end, rng = _learned()
    assert learner.calibration().offset[0] == pytest.approx(131.0, abs=0.1)
    drifted = CalibrationMap([134.0, 124.5, 133.0], TRUE.sensitivity)
    wins, _ = _windows(_sphere(rng, 60), rng, cal=drifted, start=end + HOUR)
    for w in wins:
        learner.on_window(w)
    off = learner.calibration().offset
    assert off[0] == pytest.approx(134.0, abs=0.4), off
    np.testing.assert_allclose(off[1:], [124.5, 133.0], atol=0.2)


# -- the live path: a gap in the stamps is time for the learners -----------------------------
def _sphere_samples(seed, poses=60, per_pose=60, noise_g=0.01):
    rng = np.random.default_rng(seed)
    g = np.repeat(_sphere(rng, poses), per_pose, axis=0)
    return np.clip(np.round(TRUE.inverse(g + rng.normal(0.0, noise_g, g.shape))), 0, 255)


def _pipeline_sd_after(skipped):
    from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
    pipe = StreamingPipeline(PipelineConfig(window_size=W, method='gravity'), NOMINAL)
    pipe.process(_sphere_samples(7))
    before = np.array(pipe.stats()['gravity_quality']['offset_sd_g'])
    pipe.reset_window(skipped)
    up = np.clip(np.round(TRUE.inverse(np.tile([0.0, 0.0, 1.0], (W, 1)))), 0, 255)
    pipe.process(up)
    return before, np.array(pipe.stats()['gravity_quality']['offset_sd_g'])


def test_a_gap_given_to_the_pipeline_widens_the_offset_sd():
    """StreamingPipeline.reset_window(skipped): the gap's samples run the learners' clock,
    so an hour's gap (72000 samples at 20 Hz) adds an hour of random walk; a gap of no
    samples adds none."""
    before, none = _pipeline_sd_after(0)
    _, hour = _pipeline_sd_after(HOUR)
    assert np.all(none[:2] < 1.5 * before[:2]), (before, none)
    for ax in (0, 1):
        assert hour[ax] ** 2 - before[ax] ** 2 == pytest.approx(DRIFT ** 2, rel=0.3), hour


@pytest.mark.ros
def test_the_calibrator_turns_a_gap_in_the_stamps_into_time(ros_context, tmp_path):
    """The node counts the samples a gap lost (lost_estimate) and hands them to the
    pipeline: after an hour without samples the published offset sd has grown by an
    hour's random walk, after a 2 s gap it has not."""
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    from accel_selfcal.ros.conversions import make_imu
    import ast

    raw = _sphere_samples(7)
    up = np.clip(np.round(TRUE.inverse(np.tile([0.0, 0.0, 1.0], (2 * W, 1)))), 0, 255)
    out = {}
    for name, gap_s in (('short', 2.0), ('hour', 3600.0)):
        node = CalibratorNode(context=ros_context, diagnostics_timer=False,
                              parameter_overrides=[
                                  Parameter('state_file', value=str(tmp_path / f'{name}.json')),
                                  Parameter('save_period_s', value=0.0),
                                  Parameter('window_size', value=W)])
        try:
            t = 1_000_000_000 + 50_000_000 * np.arange(raw.shape[0])
            for k in range(raw.shape[0]):
                node._on_raw(serialize_message(make_imu(int(t[k]), 'a', raw[k])))  # noqa
            t_after = int(t[-1] + gap_s * 1e9) + 50_000_000 * np.arange(up.shape[0])
            for k in range(up.shape[0]):
                node._on_raw(serialize_message(make_imu(int(t_after[k]), 'a', up[k])))  # noqa
            status = [s for s in node.diagnostic_statuses(messages=False)
                      if s[1].endswith(': calibration')][0]
            values = dict(status[4])
            out[name] = np.array(ast.literal_eval(values['gravity_quality.offset_sd_g']))
            assert node.counters()['gap'] == 1
            assert node.counters()['lost_estimate'] == round(gap_s * 20) - 1
        finally:
            node.destroy_node()
    for ax in (0, 1):
        gained = out['hour'][ax] ** 2 - out['short'][ax] ** 2
        assert gained == pytest.approx(DRIFT ** 2, rel=0.3), out
