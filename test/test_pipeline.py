"""Tests of the streaming pipeline (core/pipeline.py)."""
import json

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from accel_selfcal.core import pipeline as pipeline_mod
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import ActivityDetector
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.pipeline import apply_map, PipelineConfig, StreamingPipeline
from accel_selfcal.core.selfcal import calibrate_gietzelt

PRIOR = CalibrationMap.nominal()


def counts(n=6000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 20.0
    moving = ((np.arange(n) // 600) % 3 == 2)[:, None]
    sig = 128.0 + np.array([23.0, 1.0, -3.0]) + moving * [6.0, 3.0, 5.0] * np.sin(
        2 * np.pi * 1.8 * t[:, None] + [0.0, 1.0, 2.0])
    return np.clip(np.rint(sig + rng.normal(0, 0.8, (n, 3))), 0, 255).astype(np.uint8)


def run(pipe, data, cuts):
    outs, flags, pos = [], [], 0
    for cut in sorted(cuts) + [len(data)]:
        g, a = pipe.process(data[pos:cut])
        outs.append(g)
        flags.append(a)
        pos = cut
    return np.vstack(outs), np.concatenate(flags)


CONFIG = PipelineConfig(window_size=20, threshold=0.8, warmup_windows=3, method='gietzelt2008')


_WHOLE = {}


def _whole(n):
    """Return counts(n) and the unsplit run over it (computed once: every example's same)."""
    if n not in _WHOLE:
        data = counts(n)
        _WHOLE[n] = (data, *StreamingPipeline(CONFIG, PRIOR).process(data))
    return _WHOLE[n]


@settings(max_examples=15, deadline=None)
@given(cuts=st.lists(st.integers(0, 3000), max_size=12))
def test_block_and_any_split_give_identical_results(cuts):
    data, g_all, a_all = _whole(3000)
    g, a = run(StreamingPipeline(CONFIG, PRIOR), data, cuts)
    assert np.array_equal(g, g_all) and np.array_equal(a, a_all)


def test_per_sample_calls_equal_block():
    data = counts(1500)
    g_all, a_all = StreamingPipeline(CONFIG, PRIOR).process(data)
    pipe = StreamingPipeline(CONFIG, PRIOR)
    rows = [pipe.process(row) for row in data]
    assert np.array_equal(np.vstack([r[0] for r in rows]), g_all)
    assert np.array_equal(np.concatenate([r[1] for r in rows]), a_all)


def test_closing_sample_uses_the_map_learned_from_its_window():
    data = counts(6000)
    pipe = StreamingPipeline(CONFIG, PRIOR)
    g, _ = pipe.process(data)
    # recompute: map in force after each window close, applied from that sample on
    ref = StreamingPipeline(CONFIG, PRIOR)
    expect = np.empty_like(g)
    for k in range(len(data)):
        expect[k] = ref.process(data[k])[0]
        if (k + 1) % 20 == 0 and k + 1 < len(data):
            cal = ref.calibration
            assert np.array_equal(expect[k], cal.apply(data[k].astype(float)))
    assert np.array_equal(g, expect)


def test_prior_during_warmup_then_learned_map():
    data = counts(6000)
    pipe = StreamingPipeline(CONFIG, PRIOR)
    pipe.process(data[:40])      # two windows: fewer than warmup_windows
    assert pipe.stats()['applied'] == 'prior' and pipe.calibration is PRIOR
    g, _ = pipe.process(data[40:])
    stats = pipe.stats()
    assert stats['warmup_done'] and stats['applied'] == 'gietzelt2008'
    assert stats['windows'] == 300 and stats['samples'] == 6000
    assert pipe.calibration.method == 'gietzelt2008'
    assert np.all(np.isfinite(g))
    json.dumps(stats)


def test_streaming_vs_batch_on_showcase_is_exactly_the_running_m():
    """The paper's learner streamed equals the batch method given the streaming verdicts.

    Derived, not copied from a run: the online medians and prescale length are exact on
    integer counts (docs/algorithm.md section 6), so the streaming map must equal
    ``calibrate_gietzelt(..., active=<the streaming detector's window verdicts>)`` to
    rounding, and the whole streaming-vs-batch distance must be the distance the running
    ``m`` makes (batch with streaming verdicts vs batch with the final ``m``), nothing else.
    """
    sim = pytest.importorskip('accel_selfcal.sim.scenarios')
    rec = sim.simulate('showcase', seed=0)
    cfg = PipelineConfig(warmup_windows=1, method='gietzelt2008')
    pipe = StreamingPipeline(cfg, PRIOR)
    pipe.process(rec.raw)
    stream = pipe.learners['gietzelt2008'].calibration()
    det = ActivityDetector(cfg.window_size, cfg.threshold,
                           min_m=cfg.min_reference_g * float(np.mean(PRIOR.sensitivity)))
    _, closed = det.update_many(rec.raw)
    active = np.zeros(rec.raw.shape[0], dtype=bool)
    for win in closed:
        active[win.start:win.start + win.samples.shape[0]] = win.active
    same = calibrate_gietzelt(rec.raw, cfg.window_size, cfg.threshold, 'median', active=active)
    batch = calibrate_gietzelt(rec.raw, cfg.window_size, cfg.threshold, statistic='median')
    np.testing.assert_allclose(stream.offset, same.offset, rtol=1e-9, atol=0)
    np.testing.assert_allclose(stream.sensitivity, same.sensitivity, rtol=1e-9, atol=0)

    def dist(a, b):
        return float(np.linalg.norm(a.apply(rec.raw) - b.apply(rec.raw), axis=1).mean())
    gap = dist(stream, batch)
    print(f'showcase seed 0: streaming vs batch (gietzelt2008, median) {gap:.3f} g')
    assert gap == pytest.approx(dist(same, batch), rel=1e-9, abs=1e-12)


def test_runtime_settings_are_validated_and_keep_learning():
    pipe = StreamingPipeline(CONFIG, PRIOR)
    pipe.process(counts(3000))
    learned = pipe.stats()['windows_learned']['gietzelt2008']
    with pytest.raises(ValueError, match='window_size'):
        pipe.set_window_size(0)
    with pytest.raises(ValueError, match='threshold'):
        pipe.set_threshold(-1.0)
    with pytest.raises(ValueError, match='method'):
        pipe.set_method('magic')
    assert pipe.config == CONFIG
    pipe.set_window_size(40)
    pipe.set_threshold(1.0)
    assert pipe.stats()['windows_learned']['gietzelt2008'] == learned
    assert pipe.config.window_size == 40 and pipe.detector.window_size == 40


def test_method_switch_keeps_learners():
    pipe = StreamingPipeline(CONFIG, PRIOR)
    pipe.process(counts(6000))
    if 'gravity' not in pipe.learners:
        pytest.skip('gravity learner not available')
    pipe.learners['gravity'].calibration()  # run any refit that is due (they are lazy)
    before = pipe.get_state()['learners']
    pipe.set_method('gravity')
    assert pipe.config.method == 'gravity'
    pipe.set_method('gietzelt2008')
    assert pipe.get_state()['learners'] == before


def test_gravity_unavailable(monkeypatch):
    monkeypatch.setattr(pipeline_mod, '_gravity_class', lambda: None)
    pipe = StreamingPipeline(CONFIG, PRIOR)
    with pytest.raises(ValueError, match='gravity method unavailable'):
        pipe.set_method('gravity')
    with pytest.raises(ValueError, match='gravity method unavailable'):
        StreamingPipeline(PipelineConfig(method='gravity'), PRIOR)
    pipe.process(counts(600))


def test_state_round_trip_continues_identically():
    data = counts(6000)
    pipe = StreamingPipeline(CONFIG, PRIOR)
    pipe.process(data[:3111])
    copy = StreamingPipeline(PipelineConfig(), PRIOR)
    copy.set_state(json.loads(json.dumps(pipe.get_state())))
    assert copy.config == CONFIG
    ga, aa = pipe.process(data[3111:])
    gb, ab = copy.process(data[3111:])
    assert np.array_equal(ga, gb) and np.array_equal(aa, ab)


def test_bad_state_changes_nothing():
    pipe = StreamingPipeline(CONFIG, PRIOR)
    pipe.process(counts(3000))
    good = pipe.get_state()
    for breakage in ({'version': 99}, {'config': {'window_size': -3}}, {'samples': -1},
                     {'detector': {'format': 'x'}}):
        bad = dict(good, **breakage)
        with pytest.raises(StateError):
            pipe.set_state(bad)
        assert pipe.get_state() == good


@pytest.mark.parametrize('kwargs, word', [
    ({'window_size': 1}, 'window_size'), ({'window_size': 2.5}, 'window_size'),
    ({'threshold': 0.0}, 'threshold'), ({'threshold': True}, 'threshold'),
    ({'method': 'x'}, 'method'), ({'statistic': 'mode'}, 'statistic'),
    ({'horizon_windows': -1}, 'horizon'), ({'warmup_windows': -1}, 'warmup'),
    ({'input_min': 5.0, 'input_max': 5.0}, 'input_min'), ({'integer_input': 1}, 'integer'),
    ({'prescale': 'some'}, 'prescale'),
])
def test_config_validation(kwargs, word):
    with pytest.raises(ValueError, match=word):
        PipelineConfig(**kwargs)


def test_bad_samples_raise_and_leave_pipeline_usable():
    pipe = StreamingPipeline(CONFIG, PRIOR)
    with pytest.raises(ValueError):
        pipe.process(np.array([[np.nan, 1.0, 2.0]]))
    g, _ = pipe.process(counts(100))
    assert np.all(np.isfinite(g)) and pipe.stats()['samples'] == 100


def test_apply_map_is_bitwise_calibration_apply():
    raw = counts(500)
    cal = CalibrationMap([127.3, 128.9, 126.1], [23.1, 22.7, 24.2])
    assert np.array_equal(apply_map(cal, raw), cal.apply(raw))
    full = cal.replace(matrix=np.eye(3) + 0.01)
    np.testing.assert_allclose(apply_map(full, raw), full.apply(raw), rtol=1e-14, atol=1e-15)
    rows = np.vstack([apply_map(full, raw[i:i + 1]) for i in range(len(raw))])
    assert np.array_equal(rows, apply_map(full, raw))


def test_matrix_prior_per_sample_equals_block():
    prior = CalibrationMap.nominal().replace(matrix=np.eye(3) + 0.02)
    data = counts(300)
    g_all, _ = StreamingPipeline(CONFIG, prior).process(data)
    pipe = StreamingPipeline(CONFIG, prior)
    assert np.array_equal(np.vstack([pipe.process(row)[0] for row in data]), g_all)


def test_reference_floor_keeps_a_resting_start_passive():
    # A stream that starts with a long rest: 8-bit counts, noise well under one count
    # (a still MMA7260Q at 4 g: a few mg), so most windows are constant and a few flip.
    rng = np.random.default_rng(7)
    rest = np.clip(np.round(np.array([151.0, 128.0, 128.0])
                            + rng.normal(0.0, 0.25, (4000, 3))), 0, 255).astype(np.uint8)
    paper = StreamingPipeline(PipelineConfig(method='gietzelt2008', min_reference_g=0.0), PRIOR)
    floored = StreamingPipeline(PipelineConfig(method='gietzelt2008'), PRIOR)
    _, a_paper = paper.process(rest)
    _, a_floor = floored.process(rest)
    # Without the floor the rest is judged against its own noise: a good share is "active".
    assert a_paper.mean() > 0.15
    assert a_floor.mean() == 0.0
    # Real activity afterwards is still found (walking-sized deviations, ~0.2 g).
    t = np.arange(2000) / 20.0
    walk = np.array([151.0, 128.0, 128.0]) + 5.0 * np.sin(2 * np.pi * 1.8 * t)[:, None]
    _, a_walk = floored.process(np.clip(np.round(walk), 0, 255).astype(np.uint8))
    assert a_walk[200:].mean() > 0.9


def test_reference_floor_is_validated():
    with pytest.raises(ValueError, match='min_reference_g'):
        PipelineConfig(min_reference_g=-0.1)
