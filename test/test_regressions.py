"""Behaviour tests that catch the hand mutations of bench/mutations.py (core, no rclpy).

Each test names the mutation it was written for; ``bench/mutations.py`` applies every
mutation to a copy of the repository and reports which ones the suite catches. These are
exact checks of what the code promises (an equation, a tie, a round trip), not figures of
one run.
"""
import numpy as np
import pytest

from accel_selfcal.core import gravity
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import ActivityDetector, detect_activity
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.median import HistogramMedian
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline

# A 4-sample window whose deviation m_i is exactly 1.0 on every axis (and so overall):
# mean 1, |x - 1| = 1 for every sample.
TIE_WINDOW = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [2.0, 2.0, 2.0], [2.0, 2.0, 2.0]])


def test_window_exactly_at_threshold_is_active_batch():
    """Equation (3): passive <=> m_i / m < s, so m_i / m == s is active (batch)."""
    det = detect_activity(TIE_WINDOW, 4, 1.0, m=1.0)
    assert det.deviation.tolist() == [1.0]
    assert det.window_active.tolist() == [True]


def test_window_exactly_at_threshold_is_active_streaming():
    """The same tie through the streaming detector (mutation detector_threshold_tie_stream)."""
    det = ActivityDetector(4, 1.0, fixed_m=1.0)
    flags, closed = det.update_many(TIE_WINDOW)
    assert [w.deviation for w in closed] == [1.0]
    assert [w.active for w in closed] == [True]
    assert bool(flags[-1])


def _windows_with_deviations(devs, w=4):
    """Return samples whose consecutive w-windows have exactly the deviations ``devs``."""
    out = []
    for d in devs:
        out.append(np.repeat([[0.0] * 3, [2.0 * d] * 3], w // 2, axis=0))
    return np.concatenate(out)


def test_forgetting_horizon_recursion_is_exact():
    """m is the running mean for the first H windows, then an exponential average 1/H.

    m_n = m_{n-1} + (m_i - m_{n-1}) / min(n, H) (docs/algorithm.md); a horizon that
    forgets from the first window on (mutation detector_horizon_condition) starts m near 0.
    """
    rng = np.random.default_rng(3)
    devs = rng.uniform(0.5, 3.0, 40).round(3)
    horizon = 8
    det = ActivityDetector(4, 1.0, horizon_windows=horizon)
    data = _windows_with_deviations(devs)
    m = 0.0
    for n, d in enumerate(devs, start=1):
        _, closed = det.update_many(data[4 * (n - 1):4 * n])
        assert closed[0].deviation == pytest.approx(d, rel=1e-12)
        m += (d - m) / (horizon if n > horizon else n)
        assert det.m == pytest.approx(m, rel=1e-12), f'window {n}'


def test_min_m_floor_keeps_small_movements_passive():
    """Windows are judged against max(m, min_m): with a floor above every m_i, all passive."""
    data = _windows_with_deviations([0.5, 1.0, 1.0])
    floored = ActivityDetector(4, 1.0, min_m=10.0)
    _, closed = floored.update_many(data)
    assert [w.active for w in closed] == [False, False, False]
    plain = ActivityDetector(4, 1.0)
    _, closed = plain.update_many(data)
    assert [w.active for w in closed] == [True, True, True]


def test_float_median_interpolates_inside_its_bin():
    """Linear interpolation in the bin holding half the weight, not the bin's middle."""
    med = HistogramMedian(0.0, 1.0, integer=False, n_bins=10)
    med.update(np.array([[0.11] * 3] + [[0.35] * 3] * 3))
    # 4 samples, half weight 2: bin 3 holds cumulative 1..4, so 1/3 of the way in
    np.testing.assert_allclose(med.median(), 0.3 + 0.1 / 3, rtol=0, atol=1e-12)


def test_median_state_with_negative_bin_is_refused():
    """A state naming a bin outside [0, n_bins) is refused (numpy would wrap -1 silently)."""
    med = HistogramMedian(0, 255)
    med.update(np.array([[10, 20, 30]] * 3))
    state = med.get_state()
    state['bins'][0] = [-1]
    with pytest.raises(StateError):
        HistogramMedian.from_state(state)
    state['bins'][0] = [256]
    with pytest.raises(StateError):
        HistogramMedian.from_state(state)


def test_median_clips_above_range_on_its_own_axis():
    """A value above the last bin lands in the last bin of its own axis, counted."""
    med = HistogramMedian(0, 255)
    med.update(np.array([[300, 10, 10]] * 5))
    assert med.out_of_range == 5
    assert med.median().tolist() == [255.0, 10.0, 10.0]


MATRIX = np.array([[1.0, 0.02, -0.01], [0.03, 0.98, 0.04], [-0.02, 0.01, 1.05]])


def test_calibration_matrix_applied_and_inverted():
    """calibrated = M @ ((raw - offset) / sensitivity); inverse undoes exactly that."""
    cal = CalibrationMap([128.0, 126.0, 131.0], [23.0, 24.0, 22.5], matrix=MATRIX)
    raw = np.array([[140.0, 110.0, 150.0], [128.0, 126.0, 154.5], [100.0, 200.0, 50.0]])
    expect = ((raw - cal.offset) / cal.sensitivity) @ MATRIX.T
    np.testing.assert_allclose(cal.apply(raw), expect, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cal.apply(raw[0]), expect[0], rtol=0, atol=1e-12)
    g = np.array([[0.0, 0.0, 1.0], [0.3, -0.4, 0.8]])
    expect_raw = np.linalg.solve(MATRIX, g.T).T * cal.sensitivity + cal.offset
    np.testing.assert_allclose(cal.inverse(g), expect_raw, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cal.apply(cal.inverse(g)), g, rtol=0, atol=1e-12)
    # a long input takes the compiled path where numba is installed: the same map
    long = np.tile(raw, (4000, 1))
    np.testing.assert_allclose(cal.apply(long), np.tile(expect, (4000, 1)), rtol=0, atol=1e-12)


def test_calibration_without_matrix_subtracts_offset():
    cal = CalibrationMap([128.0, 126.0, 131.0], [23.0, 24.0, 22.5])
    np.testing.assert_allclose(cal.apply([151.0, 126.0, 108.5]), [1.0, 0.0, -1.0],
                               rtol=0, atol=1e-12)


def _cap_points(direction, half_angle, n, seed=0):
    """Return n unit vectors spread uniformly over a spherical cap around ``direction``."""
    rng = np.random.default_rng(seed)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    a = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    cos_t = rng.uniform(np.cos(half_angle), 1.0, n)
    sin_t = np.sqrt(1.0 - cos_t ** 2)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    across = np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b
    return cos_t[:, None] * d + sin_t[:, None] * across


def test_gravity_residual_corrects_for_spread_inside_a_bin():
    """Vectors on the unit sphere give a bin residual ~0 at the true map, to second order.

    The mean of unit vectors spread over a cap of half-angle 0.35 rad has a norm about
    1 - 0.03 (the bias the second-order term removes); with the term the residual at the
    true map is below 1e-3 g (the neglected term is fourth order in the spread). Written
    against core/gravity/model.py's ``_residuals(theta, mean, cov)``.
    """
    residuals = getattr(gravity, '_residuals')
    means, covs = [], []
    for k, direction in enumerate(([0, 0, 1], [1, 0, 0], [0.6, -0.8, 0.0], [-1, 1, 1])):
        pts = _cap_points(direction, 0.35, 4000, seed=k)
        means.append(pts.mean(axis=0))
        covs.append(np.cov(pts.T, bias=True))
    means, covs = np.array(means), np.array(covs)
    theta = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    uncorrected = np.linalg.norm(means, axis=1) - 1.0
    assert np.all(uncorrected < -0.02)
    resid, _ = residuals(theta, means, covs)
    assert np.all(np.abs(resid) < 1e-3), resid
    # the same in counts: offset 128, 23 counts per g
    scaled, _ = residuals(np.array([128.0, 128.0, 128.0, 23.0, 23.0, 23.0]),
                          128.0 + 23.0 * means, covs * 23.0 ** 2)
    np.testing.assert_allclose(scaled, resid, rtol=0, atol=1e-9)


def _stream(n, seed=2):
    rng = np.random.default_rng(seed)
    poses = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0],
                      [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    g = np.empty((n, 3))
    for start in range(0, n, 60):
        k = start // 60
        part = np.tile(poses[k % len(poses)], (min(60, n - start), 1))
        if k % 2:
            t = np.arange(part.shape[0]) / 20.0
            part = part + 0.5 * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.array([1, .5, .8])
        g[start:start + part.shape[0]] = part
    g += rng.normal(0, 0.02, g.shape)
    return np.clip(np.round(np.array([131.0, 126.0, 132.0]) + 23.0 * g), 0, 255)


def test_method_switch_carries_the_learned_state():
    """set_method changes which learner is applied; nothing learned or counted is lost."""
    config = PipelineConfig(window_size=10, threshold=0.6, warmup_windows=2,
                            method='gietzelt2008')
    pipe = StreamingPipeline(config, CalibrationMap.nominal(4.0))
    pipe.process(_stream(1500))
    before = pipe.stats()
    grav = pipe.learners['gravity'].calibration()
    assert before['windows'] == 150 and before['samples'] == 1500
    pipe.set_method('gravity')
    after = pipe.stats()
    for key in ('samples', 'windows', 'active_windows', 'windows_learned', 'm'):
        assert after[key] == before[key], key
    assert after['method'] == 'gravity'
    assert grav is not None and after['warmup_done']
    assert pipe.calibration == grav


@pytest.mark.parametrize('method, knob', [
    ('gietzelt2008', 'warmup_windows'), ('gravity', 'gravity_warmup_windows')])
def test_warmup_keeps_the_prior_until_enough_windows(method, knob):
    """Before a learner's warm-up windows are learned the prior is in force."""
    prior = CalibrationMap.nominal(4.0)
    raw = _stream(1500)
    config = PipelineConfig(window_size=10, threshold=0.6, method=method, **{knob: 10 ** 6})
    pipe = StreamingPipeline(config, prior)
    g, _ = pipe.process(raw)
    assert pipe.stats()['windows_learned'][method] > 0    # learning, only not in force
    assert pipe.calibration == prior and not pipe.stats()['warmup_done']
    np.testing.assert_allclose(g, prior.apply(raw), rtol=0, atol=1e-12)


def test_the_gravity_posterior_replaces_the_prior_at_its_first_still_window():
    """The gravity map carries its prior, so (by default) no warm-up holds it back.

    The paper's warm-up (30 active windows) does not gate it: a six-position session
    shorter than 30 still windows is calibrated, from the first still window's end on,
    and each later sample uses a map at least as close to the truth as the prior's.
    """
    prior = CalibrationMap.nominal(4.0)
    truth = CalibrationMap([131.0, 126.0, 129.5], [24.1, 22.4, 23.9])   # within the datasheet
    rng = np.random.default_rng(3)
    poses = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0],
                      [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    g = np.repeat(poses, 100, axis=0)                       # 6 poses x 5 s at 20 Hz
    raw = np.round(truth.inverse(g + rng.normal(0, 0.01, g.shape)))
    config = PipelineConfig(window_size=20, threshold=0.6, warmup_windows=30)
    assert config.gravity_warmup_windows == 0
    pipe = StreamingPipeline(config, prior)
    out, _ = pipe.process(raw)
    used = pipe.learners['gravity'].counts['used']
    assert 0 < used < config.warmup_windows      # fewer still windows than the paper's warm-up
    assert pipe.calibration != prior and pipe.stats()['warmup_done']
    first = pipe.calibration
    # the first 20 samples (one window) are the prior's; the learned map is closer after
    np.testing.assert_allclose(out[:19], prior.apply(raw[:19]), rtol=0, atol=1e-12)

    def err(cal):
        return np.abs(cal.apply(raw) - g).mean()
    assert err(first) < 0.5 * err(prior)
    held = StreamingPipeline(PipelineConfig(window_size=20, threshold=0.6,
                                            gravity_warmup_windows=used + 1), prior)
    held.process(raw)
    assert held.calibration == prior and not held.stats()['warmup_done']


@pytest.mark.parametrize('knob', ['warmup_windows', 'gravity_warmup_windows'])
@pytest.mark.parametrize('value', [-1, 1.5, True, '3'])
def test_warmup_counts_must_be_integers_at_least_zero(knob, value):
    with pytest.raises(ValueError, match=f'{knob} must be an integer >= 0'):
        PipelineConfig(**{knob: value})


def test_ggir_error_is_the_mean_absolute_norm_error():
    """GGIR: mean |norm(window mean) - 1|, so +0.1 g and -0.1 g do not cancel."""
    from accel_selfcal.core.metrics import ggir_calibration_error
    means = [[0.0, 0.0, 1.1], [0.0, 0.9, 0.0], [0.6, 0.8, 0.0]]
    assert ggir_calibration_error(window_means=means) == pytest.approx(0.2 / 3, abs=1e-12)


def test_evaluate_labels_say_what_ran():
    """The report names the statistic, the reference use and the streaming source."""
    import dataclasses
    from accel_selfcal.evaluation import evaluate_recording
    from accel_selfcal.sim.scenarios import simulate
    from accel_selfcal.tools.evaluate import format_report
    rec = simulate('showcase', seed=0, duration=600)
    report = evaluate_recording(rec, methods=('gietzelt2008', 'streaming'),
                                statistic='median').report
    assert report['statistic'] == 'median' and report['reference_used'] is False
    assert report['streaming_source'] == 'pipeline'
    assert report['method_labels'] == {'gietzelt2008': 'gietzelt2008 (median)',
                                       'streaming': 'streaming (pipeline, in process)'}
    text = format_report(report)
    assert 'gietzelt2008 (median)' in text and 'no --reference' in text
    replayed = dataclasses.replace(rec, calibrated=CalibrationMap.nominal().apply(rec.raw))
    report = evaluate_recording(replayed, reference=CalibrationMap.nominal(),
                                methods=('streaming',)).report
    assert report['streaming_source'] == 'bag' and report['reference_used'] is True
    assert report['method_labels']['streaming'].startswith('streaming (node')
