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

W = 20
RATE = 20.0
HOUR = int(3600 * RATE)          # samples in one hour
TRUE = CalibrationMap([131.0, 124.5, 133.0], [24.6, 21.9, 23.8])
NOMINAL = CalibrationMap.nominal(4.0)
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
