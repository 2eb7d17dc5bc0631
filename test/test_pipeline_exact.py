"""core/pipeline.py by value, with scripted learners where the learners' own maths is not the
point (from make mutate's survivors).

A scripted learner returns a known map after each window, so every output row pins which
map was in force when its sample was taken in (the closing sample of a window gets the
map of that window), whatever the cut of the stream, after a gap (``reset_window``: the
learners' clock runs through it) and after a change of window size. The output
covariance is pinned on constructed covariances; the configuration at each bound; the
state's every refusal and what a restore keeps.
"""
import json
import sys

import numpy as np
import pytest

from accel_selfcal.core import pipeline as pipeline_mod
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.pipeline import (apply_map, DEFAULT_WINDOW_S, METHODS, PipelineConfig,
                                         StreamingPipeline)
from accel_selfcal.core.priors import Prior, prior_for

PRIOR = CalibrationMap.nominal()
W = 4


def scripted(n):
    """The scripted learner's map after n windows: a distinct plausible map per n."""
    return CalibrationMap([128.0 + n, 127.0 - 0.5 * n, 130.0],
                          [23.0 + 0.25 * n, 22.0, 24.0 - 0.125 * n], method=f'map{n}')


def learner_class(script=scripted, **extra):
    """A learner class with the interface the pipeline uses, and a record of its calls."""
    class Fake:
        made: list = []

        def __init__(self, config, prior):
            self.config, self.given = config, prior
            self.windows, self.loaded, self.temps = [], None, []
            self.__dict__.update(extra)
            Fake.made.append(self)

        @classmethod
        def from_config(cls, config, prior=None):
            return cls(config, prior)

        @property
        def windows_learned(self):
            return len(self.windows)

        def on_window(self, win):
            self.windows.append(win)

        def calibration(self):
            return script(len(self.windows))

        def get_state(self):
            return {'n': len(self.windows)}

        def set_state(self, state):
            if state.get('bad'):
                raise StateError('bad learner state')
            self.loaded = state

        def set_temperature(self, degc):
            self.temps.append(degc)

    return Fake


@pytest.fixture
def fake(monkeypatch):
    """Install scripted learner classes: fake(paper_cls, gravity_cls or None)."""
    def install(paper=None, gravity=None):
        paper = paper or learner_class()
        monkeypatch.setattr(pipeline_mod, 'OnlineSelfCalibrator', paper)
        monkeypatch.setattr(pipeline_mod, '_gravity_class', lambda: gravity)
        return paper, gravity
    return install


def raw_counts(n, seed=0):
    return np.random.default_rng(seed).integers(100, 156, size=(n, 3)).astype(np.float64)


def want_rows(raw, maps_in_force):
    """Rows calibrated each with its map: (raw - offset) / sensitivity in float64."""
    return np.array([(r - m.offset) / m.sensitivity for r, m in zip(raw, maps_in_force)])


def config(**kw):
    base = dict(window_size=W, threshold=1.0, warmup_windows=0, method='gietzelt2008',
                min_reference_g=0.0)
    base.update(kw)
    return PipelineConfig(**base)


# -- which map calibrates which sample ------------------------------------------------------
def expected_maps(n, warmup=0, start=0):
    """Map in force after each sample of a back-to-back stream of W-sample windows."""
    out = []
    for i in range(start, start + n):
        k = (i + 1) // W
        out.append(scripted(k) if k >= warmup else PRIOR)
    return out


@pytest.mark.parametrize('cuts', [[], [1], [3], [4], [5, 6, 7], [2, 9, 13], list(range(1, 23))])
def test_each_sample_is_calibrated_with_the_map_after_it(fake, cuts):
    fake()
    raw = raw_counts(23)
    pipe = StreamingPipeline(config(), PRIOR)
    outs, flags, pos = [], [], 0
    for cut in cuts + [23]:
        g, a = pipe.process(raw[pos:cut])
        assert g.shape == (cut - pos, 3) and a.shape == (cut - pos,) and a.dtype == bool
        outs.append(g)
        flags.append(a)
        pos = cut
    got = np.vstack(outs)
    assert np.array_equal(got, want_rows(raw, expected_maps(23)))
    assert pipe.calibration == scripted(5) and pipe.calibration.method == 'map5'
    stats = pipe.stats()
    assert stats['samples'] == 23 and stats['windows'] == 5


@pytest.mark.parametrize('entry', ['process', 'row13', 'xyz'])
def test_per_sample_entries_give_the_block_numbers_bit_for_bit(fake, entry):
    fake()
    raw = raw_counts(18)
    block = StreamingPipeline(config(), PRIOR)
    g_all, a_all = block.process(raw)
    pipe = StreamingPipeline(config(), PRIOR)
    rows, flags = [], []
    for r in raw:
        if entry == 'xyz':
            gx, gy, gz, act = pipe.process_xyz(float(r[0]), float(r[1]), float(r[2]))
            assert type(gx) is float and type(act) is bool
            rows.append([gx, gy, gz])
            flags.append(act)
        else:
            g, a = pipe.process(r if entry == 'process' else r.reshape(1, 3))
            assert g.shape == (1, 3) and a.shape == (1,)
            rows.append(g[0])
            flags.append(bool(a[0]))
    assert np.array_equal(np.array(rows), g_all)
    assert flags == a_all.tolist()
    assert pipe.stats()['samples'] == 18 and pipe.stats()['windows'] == 4


def test_warmup_keeps_the_prior_until_enough_windows(fake):
    fake()
    raw = raw_counts(20)
    pipe = StreamingPipeline(config(warmup_windows=3), PRIOR)
    g, _ = pipe.process(raw)
    assert np.array_equal(g, want_rows(raw, expected_maps(20, warmup=3)))
    # 2 windows learned of 3: the prior; exactly 3: the learned map
    pipe2 = StreamingPipeline(config(warmup_windows=3), PRIOR)
    pipe2.process(raw[:8])
    assert pipe2.calibration is PRIOR and pipe2.stats()['applied'] == 'prior'
    assert pipe2.stats()['warmup_done'] is False
    pipe2.process(raw[8:12])
    assert pipe2.calibration == scripted(3)
    assert pipe2.stats()['applied'] == 'gietzelt2008' and pipe2.stats()['warmup_done'] is True


def test_gravity_warmup_is_its_own_knob(fake):
    fake(gravity=learner_class(lambda n: scripted(10 + n) if n else None))
    raw = raw_counts(12)
    pipe = StreamingPipeline(config(method='gravity', warmup_windows=50,
                                    gravity_warmup_windows=2), PRIOR)
    pipe.process(raw[:4])
    assert pipe.calibration is PRIOR
    pipe.process(raw[4:8])
    assert pipe.calibration == scripted(12)
    # the paper's learner is gated by warmup_windows (50) even with 3 windows
    pipe.process(raw[8:12])
    pipe.set_method('gietzelt2008')
    assert pipe.calibration is PRIOR and pipe.stats()['applied'] == 'prior'
    pipe.set_method('gravity')
    assert pipe.calibration == scripted(13)


def test_a_gap_runs_the_learners_clock_and_drops_the_window_in_progress(fake):
    paper, _ = fake()
    raw = raw_counts(40)
    pipe = StreamingPipeline(config(), PRIOR)
    pipe.process(raw[:6])                 # one window (0..3), two samples in progress
    pipe.reset_window(1000)               # a gap of 1000 samples at the nominal rate
    g, _ = pipe.process(raw[6:15])        # windows at 1006 and 1010, one sample left
    pipe.reset_window(0)                  # a gap that lost nothing: the partial goes
    pipe.reset_window(-5)                 # a negative count is no time
    pipe.reset_window()                   # by default: no time either
    pipe.process(raw[15:19])              # one window at 1015
    starts = [w.start for w in paper.made[0].windows]
    assert starts == [0, 1006, 1010, 1015]
    assert [w.samples.shape[0] for w in paper.made[0].windows] == [W] * 4
    assert np.array_equal(paper.made[0].windows[1].samples, raw[6:10])
    # the samples after the gap: map 1 until the closing sample of each window
    maps = [scripted(1)] * 3 + [scripted(2)] * 4 + [scripted(3)] * 2
    assert np.array_equal(g, want_rows(raw[6:15], maps))
    stats = pipe.stats()
    assert stats['samples'] == 19 and stats['windows'] == 4   # the gap is no sample taken in
    # seen: every sample taken in (the dropped partials too) and the gap's 1000
    assert pipe.detector.samples_seen == 19 + 1000


def test_uneven_windows_after_a_size_change_close_where_the_new_size_says(fake):
    paper, _ = fake()
    raw = raw_counts(30)
    pipe = StreamingPipeline(config(), PRIOR)
    pipe.process(raw[:6])
    pipe.set_window_size(6)               # from the next window on
    assert pipe.config.window_size == 6
    g, _ = pipe.process(raw[6:30])
    starts = [(w.start, w.samples.shape[0]) for w in paper.made[0].windows]
    assert starts == [(0, 4), (4, 4), (8, 6), (14, 6), (20, 6)]
    assert pipe.stats()['window_size'] == 6
    closes = [7, 13, 19, 25]              # sample indices that close windows 2..5
    maps = [scripted(1 + sum(i >= c for c in closes)) for i in range(6, 30)]
    assert np.array_equal(g, want_rows(raw[6:30], maps))


def test_every_learner_sees_every_window_and_the_last_one_is_kept(fake):
    paper, grav = fake(gravity=learner_class())
    pipe = StreamingPipeline(config(threshold=0.5), PRIOR)
    assert pipe.last_window is None and pipe.last_score == 0.0
    quiet = np.full((W, 3), 128.0)
    moving = quiet + np.array([[0, 0, 0], [4, 0, 0], [0, 0, 0], [4, 0, 0]])
    pipe.process(np.vstack([quiet, moving, moving, quiet]))
    assert len(paper.made[0].windows) == 4 and len(grav.made[0].windows) == 4
    assert paper.made[0].windows == grav.made[0].windows
    assert pipe.last_window is paper.made[0].windows[-1]
    assert pipe.last_score == pipe.detector.last_score
    stats = pipe.stats()
    actives = [bool(w.active) for w in paper.made[0].windows]
    assert stats['active_windows'] == sum(actives) and sum(actives) >= 1
    assert stats['passive_windows'] == 4 - sum(actives)
    # the score of the last moving window: m_i / m, with m the running mean (no floor)
    pipe.process(moving)
    dev = pipe.last_window.deviation
    assert pipe.last_score == pytest.approx(dev / pipe.detector.m, rel=1e-15)
    assert pipe.last_score > 1.0


# -- the one sanity rule ---------------------------------------------------------------------
def absurd(n):
    return CalibrationMap([128.0, 128.0, 128.0], [1e-3, 23.0, 23.0], method='absurd')


def test_an_implausible_learned_map_never_replaces_the_one_in_force(fake):
    fake(paper=learner_class(lambda n: scripted(n) if n < 2 else absurd(n)))
    raw = raw_counts(16)
    pipe = StreamingPipeline(config(), PRIOR)
    g, _ = pipe.process(raw)
    # window 1: map 1; windows 2..4: absurd, refused each time, map 1 stays
    assert np.array_equal(g, want_rows(raw, [scripted(0)] * 3 + [scripted(1)] * 13))
    assert pipe.calibration == scripted(1)
    assert pipe.implausible_learned == 3
    assert pipe.stats()['implausible_learned'] == 3
    assert 'x sensitivity' in pipe.last_implausible and 'learned gietzelt2008' in \
        pipe.last_implausible
    assert pipe.stats()['applied'] == 'gietzelt2008'   # the learner is warm; its map refused
    x = pipe.process_xyz(151.0, 128.0, 105.0)
    assert x[:3] == ((151.0 - 129.0) / 23.25, (128.0 - 126.5) / 22.0, (105.0 - 130.0) / 23.875)


def test_an_implausible_first_map_keeps_the_prior(fake):
    fake(paper=learner_class(absurd))
    pipe = StreamingPipeline(config(), PRIOR)
    assert pipe.implausible_learned == 1 and pipe.calibration is PRIOR
    pipe.process(raw_counts(4))
    assert pipe.implausible_learned == 2 and pipe.calibration is PRIOR


# -- the reading side ------------------------------------------------------------------------
class Bare:
    """A learner that says how much it learned in one of the three ways, or not at all."""

    def __init__(self, cal=None, **attrs):
        self.cal = cal
        self.__dict__.update(attrs)

    def calibration(self):
        return self.cal


@pytest.mark.parametrize('attrs, count', [
    ({'windows_learned': 5, 'counts': {'used': 7}, 'active_windows': 3}, 5),
    ({'counts': {'used': 7}, 'active_windows': 3}, 7),
    ({'counts': {'windows': 9}, 'active_windows': 3}, 3),
    ({'active_windows': 4}, 4),
    ({'windows_learned': None, 'active_windows': 6}, 6),
    ({}, None)])
def test_how_much_a_learner_learned_is_read_in_order(fake, attrs, count):
    fake()
    pipe = StreamingPipeline(config(warmup_windows=5), PRIOR)
    pipe._learners['gietzelt2008'] = Bare(scripted(1), **attrs)
    assert pipe.stats()['windows_learned']['gietzelt2008'] == count
    # None (it does not say): warm; else warm from 5 on
    warm = count is None or count >= 5
    assert pipe.stats()['warmup_done'] is warm
    pipe.set_method('gietzelt2008')
    assert pipe.calibration == (scripted(1) if warm else PRIOR)


def test_a_learner_without_a_map_or_missing_is_not_warm(fake):
    fake(gravity=learner_class(lambda n: None))
    pipe = StreamingPipeline(config(method='gravity'), PRIOR)
    assert pipe.stats()['warmup_done'] is False and pipe.calibration is PRIOR
    del pipe._learners['gravity']
    assert pipe.stats()['warmup_done'] is False
    assert pipe.stats()['methods_available'] == ['gietzelt2008']


def test_stats_report_every_counter_by_value(fake):
    class Grav(learner_class()):
        def quality(self):
            return {'offset_sd_g': [0.01, 0.02, 0.03]}
    fake(gravity=Grav)
    pipe = StreamingPipeline(config(threshold=1.5, warmup_windows=2, method='gravity',
                                    gravity_warmup_windows=1), PRIOR)
    pipe.process(np.vstack([np.full((W, 3), 128.0), raw_counts(W + 1)]))
    stats = pipe.stats()
    assert stats == {
        'samples': 9, 'windows': 2, 'active_windows': pipe.detector.n_active,
        'passive_windows': 2 - pipe.detector.n_active,
        'windows_learned': {'gietzelt2008': 2, 'gravity': 2}, 'warmup_done': True,
        'method': 'gravity', 'applied': 'gravity', 'm': pipe.detector.m, 'window_size': W,
        'threshold': 1.5, 'methods_available': ['gietzelt2008', 'gravity'],
        'implausible_learned': 0, 'gravity_quality': {'offset_sd_g': [0.01, 0.02, 0.03]}}
    assert json.loads(json.dumps(stats)) == stats


def test_stats_survive_a_quality_that_raises(fake):
    class Grav(learner_class()):
        def quality(self):
            raise RuntimeError('no fit yet')
    fake(gravity=Grav)
    pipe = StreamingPipeline(config(), PRIOR)
    assert pipe.stats()['gravity_quality'] == {'error': 'no fit yet'}
    fake(gravity=learner_class())   # no quality(): no entry
    assert 'gravity_quality' not in StreamingPipeline(config(), PRIOR).stats()


def test_temperature_goes_to_every_learner_that_takes_one(fake):
    paper, grav = fake(gravity=learner_class(temperature=None))
    pipe = StreamingPipeline(config(), PRIOR)
    assert pipe.temperature is None
    pipe.set_temperature(31.5)
    pipe.set_temperature(None)
    assert paper.made[0].temps == [31.5, None] and grav.made[0].temps == [31.5, None]
    grav.made[0].temperature = np.float32(30.25)
    assert pipe.temperature == 30.25 and type(pipe.temperature) is float
    paper.made[0].temperature = 12
    assert pipe.temperature == 12.0    # the first learner that holds one
    pipe._learners['gietzelt2008'] = Bare()   # a learner without the setter is skipped
    pipe.set_temperature(5.0)
    assert grav.made[0].temps[-1] == 5.0


def test_learners_and_detector_are_for_reading(fake):
    paper, grav = fake(gravity=learner_class())
    pipe = StreamingPipeline(config(), PRIOR)
    got = pipe.learners
    assert got == {'gietzelt2008': paper.made[0], 'gravity': grav.made[0]}
    got.clear()
    assert sorted(pipe.learners) == ['gietzelt2008', 'gravity']
    assert pipe.detector.window_size == W


def test_construction_hands_each_learner_its_prior(fake):
    paper, grav = fake(gravity=learner_class())
    prior = Prior(PRIOR, [0.05] * 3, [0.02] * 3, 'test')
    cfg = config()
    pipe = StreamingPipeline(cfg, prior)
    assert pipe.prior is PRIOR and pipe.config is cfg
    assert paper.made[0].given is PRIOR and paper.made[0].config is cfg
    assert grav.made[0].given is prior and grav.made[0].config is cfg
    pipe2 = StreamingPipeline(cfg, PRIOR)
    assert grav.made[1].given is PRIOR and pipe2.prior is PRIOR


def test_construction_refuses_what_is_not_a_config_or_a_map(fake):
    fake()
    with pytest.raises(ValueError, match='PipelineConfig'):
        StreamingPipeline({'window_size': 4}, PRIOR)
    with pytest.raises(ValueError, match='CalibrationMap'):
        StreamingPipeline(config(), {'offset': [128] * 3})
    with pytest.raises(ValueError, match='gravity method unavailable'):
        StreamingPipeline(config(method='gravity'), PRIOR)


def test_the_detector_floor_is_min_reference_g_in_counts(fake):
    fake()
    prior = CalibrationMap([128.0] * 3, [20.0, -25.0, 30.0])
    pipe = StreamingPipeline(config(min_reference_g=0.1, horizon_windows=7, threshold=2.5),
                             prior)
    det = pipe.detector
    assert det._min_m == pytest.approx(0.1 * 25.0, rel=1e-15)
    assert det.threshold == 2.5 and det.get_state()['horizon_windows'] == 7
    assert det.window_size == W


# -- the output covariance ------------------------------------------------------------------
SENS = np.array([2.0, 4.0, 5.0])
COV6 = np.diag([1.0, 4.0, 9.0, 3.0, 6.0, 12.0])
COV6[0, 1], COV6[1, 0] = 0.5, 0.3
SENS_PLAUSIBLE = np.array([20.0, 23.0, 25.0])


def want_cov(cov6, noise, sens=SENS):
    out = cov6[:3, :3] + np.diag(np.diag(cov6)[3:] / 3.0)
    out = out / np.outer(sens, sens) + np.diag(np.asarray(noise) ** 2)
    return 0.5 * (out + out.T)


def test_output_covariance_of_a_posterior_and_its_noise_by_value():
    cal = CalibrationMap([1.0, 2.0, 3.0], SENS, method='gravity',
                         info={'covariance': COV6.tolist(), 'noise_g': [0.1, 0.2, 0.3]})
    got = pipeline_mod._output_covariance(cal, None)
    # (1 + 3/3)/4, (0.5 + 0.3)/2/8, (4 + 6/3)/16, (9 + 12/3)/25, plus the noise squared
    assert got[0, 0] == pytest.approx(0.5 + 0.01, rel=1e-15)
    assert got[0, 1] == got[1, 0] == pytest.approx(0.4 / 8.0, rel=1e-15)
    assert got[1, 1] == pytest.approx(6.0 / 16.0 + 0.04, rel=1e-15)
    assert got[2, 2] == pytest.approx(13.0 / 25.0 + 0.09, rel=1e-15)
    assert got[0, 2] == got[2, 0] == 0.0 and got.shape == (3, 3)
    np.testing.assert_allclose(got, want_cov(COV6, [0.1, 0.2, 0.3]), rtol=1e-15, atol=0)


def test_output_covariance_reads_a_float32_posterior_in_float64():
    # a posterior or noise held in float32 is widened first: the sums are float64's
    cov32 = COV6.astype(np.float32) * np.float32(1.1)
    noise32 = np.array([0.1, 0.2, 0.3], dtype=np.float32)
    cal = CalibrationMap([1.0, 2.0, 3.0], SENS, info={'covariance': cov32, 'noise_g': noise32})
    got = pipeline_mod._output_covariance(cal, None)
    assert got.dtype == np.float64
    want = want_cov(cov32.astype(np.float64), noise32.astype(np.float64))
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=0)


class Grav:
    def __init__(self, std=None, noise=None):
        if std is not None:
            self.prior = type('P', (), {'std': np.asarray(std, dtype=float)})()
        if noise is not None:
            self.noise_g = lambda: noise


def test_output_covariance_without_a_posterior_takes_the_learners_prior_and_noise():
    cal = CalibrationMap([1.0, 2.0, 3.0], SENS)
    std = [1.0, 2.0, 3.0, 1.5, 3.0, 6.0]
    got = pipeline_mod._output_covariance(cal, Grav(std, [0.0, 0.1, 0.0]))
    np.testing.assert_allclose(got, want_cov(np.diag(np.square(std)), [0.0, 0.1, 0.0]),
                               rtol=1e-15, atol=0)
    # a noise given as a column is read as its 3 values
    cal_col = CalibrationMap([1.0, 2.0, 3.0], SENS, info={'noise_g': [[0.0], [0.1], [0.0]]})
    got_col = pipeline_mod._output_covariance(cal_col, Grav(std))
    np.testing.assert_allclose(got_col, got, rtol=1e-15, atol=0)
    # a noise in the map's info wins over the learner's
    cal2 = CalibrationMap([1.0, 2.0, 3.0], SENS, info={'noise_g': [0.5, 0.5, 0.5]})
    got2 = pipeline_mod._output_covariance(cal2, Grav(std, [0.0, 0.1, 0.0]))
    np.testing.assert_allclose(got2, want_cov(np.diag(np.square(std)), [0.5] * 3),
                               rtol=1e-15, atol=0)


def test_output_covariance_of_a_map_without_info():
    # info=None is a map's own "no facts": no posterior, no noise of its own
    cal = CalibrationMap([1.0, 2.0, 3.0], SENS, info=None)
    std = [1.0, 2.0, 3.0, 1.5, 3.0, 6.0]
    got = pipeline_mod._output_covariance(cal, Grav(std, [0.0, 0.1, 0.0]))
    np.testing.assert_allclose(got, want_cov(np.diag(np.square(std)), [0.0, 0.1, 0.0]),
                               rtol=1e-15, atol=0)
    got = pipeline_mod._output_covariance(cal, None)
    np.testing.assert_allclose(got, pipeline_mod._output_covariance(
        CalibrationMap([1.0, 2.0, 3.0], SENS), None), rtol=1e-15, atol=0)


@pytest.mark.parametrize('gravity', [None, Grav(), Grav(noise=None)])
def test_output_covariance_without_a_learner_prior_takes_the_maps_own(gravity):
    cal = PRIOR
    std = prior_for(cal).std
    got = pipeline_mod._output_covariance(cal, gravity)
    want = (np.diag(std[:3] ** 2) + np.diag(std[3:] ** 2 / 3.0)) / np.outer(
        cal.sensitivity, cal.sensitivity)
    np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)
    # in g^2: the datasheet's offset spread at 4 g is tens of mg, so 1e-4 .. 1e-2 g^2
    assert np.all(np.diag(got) > 1e-5) and np.all(np.diag(got) < 1e-1)


def test_output_covariance_falls_back_to_one_counts_quantisation():
    quant = (1.0 / 23.27) ** 2 / 12.0
    zero = CalibrationMap([1.0, 2.0, 3.0], SENS, info={'covariance': np.zeros((6, 6)).tolist()})
    nan = CalibrationMap([1.0, 2.0, 3.0], SENS,
                         info={'covariance': np.full((6, 6), np.nan).tolist()})
    one_zero = COV6.copy()
    one_zero[2, 2] = one_zero[5, 5] = 0.0
    part = CalibrationMap([1.0, 2.0, 3.0], SENS, info={'covariance': one_zero.tolist()})
    for cal in (zero, nan, part):
        got = pipeline_mod._output_covariance(cal, None)
        assert got.tolist() == np.diag([quant] * 3).tolist()
    # a noise alone makes the diagonal positive: no fallback
    noisy = CalibrationMap([1.0, 2.0, 3.0], SENS, info={'covariance': np.zeros((6, 6)).tolist(),
                                                        'noise_g': [0.1, 0.1, 0.1]})
    got = pipeline_mod._output_covariance(noisy, None)
    np.testing.assert_allclose(got, np.diag([0.01] * 3), rtol=1e-15, atol=0)


def test_output_covariance_is_cached_per_map_in_force(fake):
    def script(n):
        if n == 0:
            return None
        cov = COV6 * n
        return CalibrationMap([128.0, 127.0, 126.0], SENS_PLAUSIBLE,
                              info={'covariance': cov.tolist()})
    fake(paper=learner_class(script))
    pipe = StreamingPipeline(config(), PRIOR)
    first = pipe.output_covariance()
    assert pipe.output_covariance() is first
    np.testing.assert_allclose(first, pipeline_mod._output_covariance(PRIOR, None),
                               rtol=1e-15, atol=0)
    pipe.process(np.full((W, 3), 128.0))
    one = pipe.output_covariance()
    np.testing.assert_allclose(one, want_cov(COV6, [0, 0, 0], SENS_PLAUSIBLE), rtol=1e-15,
                               atol=0)
    assert pipe.output_covariance() is one
    pipe.process(np.full((W, 3), 128.0))
    np.testing.assert_allclose(pipe.output_covariance(),
                               want_cov(2 * COV6, [0, 0, 0], SENS_PLAUSIBLE), rtol=1e-15, atol=0)


def test_output_covariance_reads_the_gravity_learner(fake):
    class G(learner_class(lambda n: None)):
        prior = type('P', (), {'std': np.array([1.0, 2.0, 3.0, 1.5, 3.0, 6.0])})()

        def noise_g(self):
            return [0.01, 0.02, 0.03]
    fake(gravity=G)
    pipe = StreamingPipeline(config(), CalibrationMap([1.0, 2.0, 3.0], SENS))
    np.testing.assert_allclose(pipe.output_covariance(),
                               want_cov(np.diag(np.square(G.prior.std)), [0.01, 0.02, 0.03]),
                               rtol=1e-15, atol=0)


# -- apply ----------------------------------------------------------------------------------
def test_apply_map_by_value_with_and_without_a_matrix():
    cal = CalibrationMap([1.0, 2.0, 3.0], [2.0, 4.0, 8.0])
    raw = np.array([[5, 10, 19], [1, 2, 3]], dtype=np.uint8)
    got = apply_map(cal, raw)
    assert got.dtype == np.float64 and got.tolist() == [[2.0, 2.0, 2.0], [0.0, 0.0, 0.0]]
    mat = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.25, 0.0, 1.0]])
    calm = CalibrationMap([1.0, 2.0, 3.0], [2.0, 4.0, 8.0], matrix=mat)
    gm = apply_map(calm, np.array([[5.0, 10.0, 19.0], [3.0, 2.0, 11.0]]))
    assert gm.tolist() == [[3.0, 2.0, 2.5], [1.0, 0.0, 1.25]]
    np.testing.assert_allclose(gm, calm.apply([[5.0, 10.0, 19.0], [3.0, 2.0, 11.0]]),
                               rtol=1e-15)
    raw_in = raw.copy()
    apply_map(calm, raw)
    assert np.array_equal(raw, raw_in)


def test_a_matrix_map_calibrates_per_sample_and_xyz_as_the_block(fake):
    mat = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, -0.1], [0.05, 0.0, 1.0]])
    fake(paper=learner_class(lambda n: CalibrationMap([128.0 + n] * 3, [23.0] * 3, matrix=mat)
                             if n else None))
    raw = raw_counts(9)
    g_all, a_all = StreamingPipeline(config(), PRIOR).process(raw)
    pipe = StreamingPipeline(config(), PRIOR)
    pipe2 = StreamingPipeline(config(), PRIOR)
    for i, r in enumerate(raw):
        g, a = pipe.process(r)
        gx = pipe2.process_xyz(*map(float, r))
        assert np.array_equal(g[0], g_all[i]) and list(gx[:3]) == g_all[i].tolist()
        assert a.dtype == bool and a.tolist() == [bool(a_all[i])] == [gx[3]]
    want = apply_map(CalibrationMap([130.0] * 3, [23.0] * 3, matrix=mat), raw[8:9])
    assert np.array_equal(g_all[8:9], want)


def test_bad_samples_are_refused_and_nothing_is_taken_in(fake):
    paper, _ = fake()
    pipe = StreamingPipeline(config(), PRIOR)
    pipe.process(raw_counts(3))
    for bad in (np.array([np.nan, 1.0, 2.0]), np.array([[1.0, np.inf, 2.0]]),
                np.array([1.0, 2.0, -np.inf])):
        with pytest.raises(ValueError, match='NaN or infinite'):
            pipe.process(bad)
    with pytest.raises(ValueError, match='numeric'):
        pipe.process(np.array(['1', '2', '3']))
    with pytest.raises(ValueError, match='numeric'):
        pipe.process(np.array([True, False, True]))
    with pytest.raises(ValueError):
        pipe.process_xyz(1.0, float('nan'), 2.0)
    assert pipe.stats()['samples'] == 3 and pipe.detector.samples_seen == 3
    g, _ = pipe.process(np.array([128, 128, 128], dtype=np.uint8))
    assert len(paper.made[0].windows) == 1 and np.array_equal(
        g, want_rows([[128.0] * 3], [scripted(1)]))


# -- tuning ---------------------------------------------------------------------------------
def test_runtime_settings_change_config_and_detector_or_nothing(fake):
    fake(gravity=learner_class())
    pipe = StreamingPipeline(config(), PRIOR)
    pipe.set_threshold(2.5)
    assert pipe.config.threshold == 2.5
    pipe.process(raw_counts(W))
    assert pipe.detector.threshold == 2.5
    pipe.set_window_size(8)
    assert pipe.config.window_size == 8
    for bad in (0.0, -1.0, float('nan'), 101.0):
        with pytest.raises(ValueError):
            pipe.set_threshold(bad)
    for bad in (1, 2.5, 100001):
        with pytest.raises(ValueError):
            pipe.set_window_size(bad)
    assert pipe.config.threshold == 2.5 and pipe.config.window_size == 8
    with pytest.raises(ValueError):
        pipe.set_method('kalman')
    assert pipe.config.method == 'gietzelt2008'
    pipe.set_method('gravity')
    assert pipe.config.method == 'gravity' and pipe.stats()['applied'] == 'gravity'
    assert pipe.calibration == scripted(1)


def test_switching_to_an_unavailable_gravity_is_refused(fake):
    fake()
    pipe = StreamingPipeline(config(), PRIOR)
    with pytest.raises(ValueError, match='gravity method unavailable'):
        pipe.set_method('gravity')
    assert pipe.config.method == 'gietzelt2008'


# -- state ----------------------------------------------------------------------------------
def test_state_holds_every_part_by_value(fake):
    fake(gravity=learner_class())
    pipe = StreamingPipeline(config(), PRIOR)
    pipe.process(raw_counts(10))
    state = pipe.get_state()
    assert state['format'] == 'accel_selfcal.pipeline' and state['version'] == 1
    assert state['config'] == config().to_dict() and state['prior'] == PRIOR.to_dict()
    assert (state['samples'], state['windows']) == (10, 2)
    assert state['active_windows'] == pipe.detector.n_active
    assert state['detector'] == pipe.detector.get_state()
    assert state['learners'] == {'gietzelt2008': {'n': 2}, 'gravity': {'n': 2}}
    assert json.loads(json.dumps(state)) == state


def test_a_restore_replaces_config_and_counters_and_keeps_the_prior(fake):
    paper, grav = fake(gravity=learner_class())
    src = StreamingPipeline(config(threshold=2.0, window_size=6, method='gravity'), PRIOR)
    src.process(raw_counts(20))
    state = json.loads(json.dumps(src.get_state()))
    other = CalibrationMap([120.0] * 3, [22.0] * 3)
    dst = StreamingPipeline(config(), other)
    dst.implausible_learned, dst.last_implausible = 4, 'the reason'
    dst.set_state(state)
    assert dst.config == src.config and dst.prior is other
    assert dst.stats()['samples'] == 20 and dst.stats()['windows'] == 3
    assert dst.detector.get_state() == src.detector.get_state()
    assert dst.implausible_learned == 4 and dst.last_implausible == 'the reason'
    assert dst.stats()['implausible_learned'] == 4
    assert sorted(dst.learners) == ['gietzelt2008', 'gravity']
    assert dst.learners['gietzelt2008'].loaded == {'n': 3}
    assert dst.learners['gravity'].loaded == {'n': 3}
    assert dst.learners['gravity'].given is other
    assert dst.calibration == scripted(0)     # the scripted learners have seen no window
    cov = dst.output_covariance()
    assert cov.shape == (3, 3) and np.all(np.diag(cov) > 0)
    # a learner missing from the state starts fresh; the restored pipeline goes on
    del state['learners']['gravity']
    dst.set_state(state)
    assert dst.learners['gravity'].loaded is None
    g, _ = dst.process(raw_counts(6, seed=3))
    assert g.shape == (6, 3) and dst.stats()['windows'] == 4


@pytest.mark.parametrize('samples, windows, active', [(0, 0, 0), (5, 3, 3), (5, 3, 0)])
def test_counters_at_their_bounds_are_restored(fake, samples, windows, active):
    fake(gravity=learner_class())
    pipe = StreamingPipeline(config(), PRIOR)
    state = dict(pipe.get_state(), samples=samples, windows=windows, active_windows=active)
    pipe.set_state(state)
    stats = pipe.stats()
    assert (stats['samples'], stats['windows'], stats['active_windows']) == (
        samples, windows, active)


@pytest.mark.parametrize('breakage', [
    {'format': 'x'}, {'version': 2}, {'version': None}, {'samples': -1}, {'windows': -1},
    {'active_windows': -1}, {'active_windows': 9}, {'samples': 'many'}, {'learners': 5},
    {'config': {'window_size': 1}}, {'config': 'x'}, {'detector': {'format': 'x'}},
    {'learners': {'gietzelt2008': {'bad': True}}}])
def test_a_bad_state_is_refused_and_changes_nothing(fake, breakage):
    fake(gravity=learner_class())
    pipe = StreamingPipeline(config(), PRIOR)
    pipe.process(raw_counts(10))
    good = pipe.get_state()
    bad = dict(good, windows=8, **{k: v for k, v in breakage.items() if k != 'windows'})
    if 'windows' in breakage:
        bad['windows'] = breakage['windows']
    with pytest.raises(StateError):
        pipe.set_state(bad)
    assert pipe.get_state() == good


def test_missing_keys_are_refused(fake):
    fake()
    pipe = StreamingPipeline(config(), PRIOR)
    good = pipe.get_state()
    for key in ('config', 'samples', 'windows', 'active_windows', 'learners', 'detector'):
        bad = {k: v for k, v in good.items() if k != key}
        with pytest.raises(StateError):
            pipe.set_state(bad)
    with pytest.raises(StateError):
        pipe.set_state([])
    assert pipe.get_state() == good


def test_a_gravity_state_without_gravity_is_refused_and_a_paper_state_restored(fake):
    fake(gravity=learner_class())
    with_g = StreamingPipeline(config(method='gravity'), PRIOR)
    with_g.process(raw_counts(8))
    grav_state = with_g.get_state()
    paper_state = dict(grav_state, config=dict(grav_state['config'], method='gietzelt2008'))
    with_g.set_state(grav_state)          # available: restored
    assert with_g.config.method == 'gravity'
    fake()                                # a pipeline built without the gravity module
    bare = StreamingPipeline(config(), PRIOR)
    with pytest.raises(StateError, match='gravity'):
        bare.set_state(grav_state)
    assert bare.stats()['windows'] == 0
    bare.set_state(paper_state)
    assert bare.stats()['windows'] == 2 and bare.config.method == 'gietzelt2008'
    assert sorted(bare.learners) == ['gietzelt2008']


def test_gravity_class_is_none_without_its_module(monkeypatch):
    assert pipeline_mod._gravity_class() is not None
    monkeypatch.setitem(sys.modules, 'accel_selfcal.core.gravity', None)
    assert pipeline_mod._gravity_class() is None
    with pytest.raises(ValueError, match='gravity method unavailable'):
        StreamingPipeline(PipelineConfig(method='gravity'), PRIOR)
    pipe = StreamingPipeline(PipelineConfig(method='gietzelt2008'), PRIOR)
    assert sorted(pipe.learners) == ['gietzelt2008']


# -- the configuration at its bounds ----------------------------------------------------------
def test_defaults_by_value():
    cfg = PipelineConfig()
    assert cfg.to_dict() == {
        'window_size': 40, 'threshold': 1.2, 'method': 'gravity', 'statistic': 'median',
        'horizon_windows': 0, 'warmup_windows': 30, 'gravity_warmup_windows': 0,
        'integer_input': True, 'input_min': 0.0, 'input_max': 255.0, 'prescale': 'active',
        'min_reference_g': 0.02, 'offset_std_g': None, 'gain_std': None,
        'drift_offset_g': 0.02, 'drift_gain': 0.003, 'rate_hz': 20.0}
    assert METHODS == ('gietzelt2008', 'gravity')
    assert DEFAULT_WINDOW_S * cfg.rate_hz == cfg.window_size


@pytest.mark.parametrize('kwargs', [
    {'window_size': 2}, {'window_size': 100000}, {'window_size': np.int64(7)},
    {'threshold': 100.0}, {'threshold': 1e-9}, {'threshold': 2}, {'threshold': np.float32(0.5)},
    {'method': 'gietzelt2008'}, {'statistic': 'mean'}, {'horizon_windows': 0},
    {'horizon_windows': 5}, {'warmup_windows': 0}, {'gravity_warmup_windows': 3},
    {'integer_input': np.bool_(False)}, {'integer_input': False, 'input_max': 1e6},
    {'input_min': -32768, 'input_max': 32767}, {'input_min': np.int16(-3), 'input_max': 4.5},
    {'min_reference_g': 0.0}, {'min_reference_g': 1.0}, {'min_reference_g': 1},
    {'prescale': 'all'}, {'offset_std_g': 10.0}, {'gain_std': [0.1, 0.2, 0.3]},
    {'drift_offset_g': 0.0}, {'drift_gain': 0}, {'rate_hz': 1e-3}, {'rate_hz': np.float64(50)},
    {'min_reference_g': np.float32(0.5)}, {'drift_offset_g': np.float32(0.5)},
    {'drift_gain': np.float32(0.25)}, {'rate_hz': np.float32(8)},
    {'input_min': np.float32(-1.5), 'input_max': np.int64(300)}, {'offset_std_g': 1},
    {'gain_std': np.float32(0.5)}, {'input_min': 40000, 'input_max': 60000},
    {'input_min': 65535.0, 'input_max': 131070.0}])
def test_config_accepts_each_bound(kwargs):
    cfg = PipelineConfig(**kwargs)
    for k, v in kwargs.items():
        got = getattr(cfg, k)
        assert got == (tuple(v) if isinstance(v, list) else v)


@pytest.mark.parametrize('kwargs, word', [
    ({'window_size': 1}, 'window_size'), ({'window_size': 100001}, 'window_size'),
    ({'window_size': True}, 'window_size'), ({'window_size': 4.0}, 'window_size'),
    ({'window_size': np.bool_(True)}, 'window_size'),
    ({'threshold': 0.0}, 'threshold'), ({'threshold': 100.5}, 'threshold'),
    ({'threshold': -1.0}, 'threshold'), ({'threshold': float('nan')}, 'threshold'),
    ({'threshold': float('inf')}, 'threshold'), ({'threshold': '1.2'}, 'threshold'),
    ({'threshold': False}, 'threshold'), ({'method': 'GRAVITY'}, 'method'),
    ({'statistic': 'Median'}, 'statistic'), ({'horizon_windows': -1}, 'horizon'),
    ({'horizon_windows': 2.0}, 'horizon'), ({'horizon_windows': False}, 'horizon'),
    ({'warmup_windows': -1}, 'warmup_windows'), ({'gravity_warmup_windows': -1},
                                                 'gravity_warmup_windows'),
    ({'warmup_windows': 1.5}, 'warmup_windows'), ({'gravity_warmup_windows': True},
                                                  'gravity_warmup_windows'),
    ({'integer_input': 1}, 'integer_input'), ({'integer_input': 'yes'}, 'integer_input'),
    ({'input_min': 5.0, 'input_max': 5.0}, 'input_min'),
    ({'input_min': 6.0, 'input_max': 5.0}, 'input_min'),
    ({'input_min': float('-inf')}, 'input_min'), ({'input_max': float('nan')}, 'input_min'),
    ({'input_min': True}, 'input_min'), ({'input_max': '255'}, 'input_min'),
    ({'input_min': 0, 'input_max': 65536}, 'integer_input'),
    ({'input_min': -40000, 'input_max': 30000}, 'integer_input'),
    ({'min_reference_g': -0.01}, 'min_reference_g'), ({'min_reference_g': 1.01},
                                                      'min_reference_g'),
    ({'min_reference_g': float('nan')}, 'min_reference_g'),
    ({'min_reference_g': True}, 'min_reference_g'), ({'min_reference_g': '0.1'},
                                                     'min_reference_g'),
    ({'prescale': 'ALL'}, 'prescale'),
    ({'offset_std_g': 0.0}, 'offset_std_g'), ({'offset_std_g': 10.5}, 'offset_std_g'),
    ({'offset_std_g': [0.1, 0.2]}, 'offset_std_g'), ({'offset_std_g': 'x'}, 'offset_std_g'),
    ({'offset_std_g': [0.1] * 4}, 'offset_std_g'), ({'offset_std_g': []}, 'offset_std_g'),
    ({'offset_std_g': [0.1, float('nan'), 0.1]}, 'offset_std_g'),
    ({'gain_std': True}, 'gain_std'), ({'gain_std': [0.1, -0.1, 0.1]}, 'gain_std'),
    ({'gain_std': 5}, None),
    ({'drift_offset_g': -0.1}, 'drift_offset_g'), ({'drift_gain': float('inf')}, 'drift_gain'),
    ({'drift_gain': True}, 'drift_gain'), ({'drift_offset_g': '0.1'}, 'drift_offset_g'),
    ({'rate_hz': 0.0}, 'rate_hz'), ({'rate_hz': -20.0}, 'rate_hz'),
    ({'rate_hz': float('nan')}, 'rate_hz')])
def test_config_refuses_each_bad_value_with_its_name(kwargs, word):
    if word is None:      # an int spread is a number
        assert PipelineConfig(**kwargs).gain_std == 5.0
        return
    with pytest.raises(ValueError, match=word):
        PipelineConfig(**kwargs)


def test_spreads_are_kept_as_a_float_or_a_tuple_of_three():
    cfg = PipelineConfig(offset_std_g=np.float32(0.25), gain_std=(1, 2, 3))
    assert cfg.offset_std_g == 0.25 and type(cfg.offset_std_g) is float
    assert cfg.gain_std == (1.0, 2.0, 3.0) and all(type(v) is float for v in cfg.gain_std)
    one = PipelineConfig(gain_std=[0.5])
    assert one.gain_std == (0.5,)
    assert cfg.to_dict()['gain_std'] == [1.0, 2.0, 3.0]


def test_config_round_trips_through_json_and_ignores_unknown_keys():
    cfg = PipelineConfig(window_size=8, gain_std=[0.1, 0.2, 0.3], offset_std_g=0.05,
                         method='gietzelt2008', rate_hz=50.0)
    data = json.loads(json.dumps(cfg.to_dict()))
    assert data['gain_std'] == [0.1, 0.2, 0.3]
    back = PipelineConfig.from_dict(dict(data, unknown=1, another='x'))
    assert back == cfg
    with pytest.raises(ValueError, match='window_size'):
        PipelineConfig.from_dict(dict(data, window_size=1))


@pytest.mark.parametrize('script, implausible', [(lambda n: None, 0), (absurd, 1)])
def test_a_restore_whose_learners_have_no_usable_map_applies_the_prior(fake, script,
                                                                       implausible):
    # not warm (no map yet) or an absurd map: the prior is applied, with its covariance
    fake(paper=learner_class(script))
    src = StreamingPipeline(config(), PRIOR)
    src.process(raw_counts(8))
    state = src.get_state()
    other = CalibrationMap([120.0] * 3, [22.0] * 3)
    dst = StreamingPipeline(config(), other)
    before = dst.implausible_learned
    dst.output_covariance()
    dst.set_state(state)
    assert dst.calibration is other
    assert dst.implausible_learned == before + implausible
    cov = dst.output_covariance()
    np.testing.assert_allclose(cov, pipeline_mod._output_covariance(other, None), rtol=1e-15,
                               atol=0)
    x = dst.process_xyz(142.0, 120.0, 98.0)
    assert x[:3] == (1.0, 0.0, -1.0)


def test_a_fresh_pipeline_has_refused_nothing(fake):
    fake()
    pipe = StreamingPipeline(config(), PRIOR)
    assert pipe.implausible_learned == 0 and pipe.last_implausible is None


def test_the_covariance_is_kept_while_the_map_in_force_stays(fake):
    # windows that leave the map as it was (warm-up not reached) reuse the cached matrix;
    # the first window past warm-up changes the map and the matrix with it
    fake()
    pipe = StreamingPipeline(config(warmup_windows=3), PRIOR)
    first = pipe.output_covariance()
    pipe.process(raw_counts(8))
    assert pipe.calibration is PRIOR and pipe.output_covariance() is first
    pipe.process(raw_counts(4))
    assert pipe.calibration == scripted(3)
    assert pipe.output_covariance() is not first
    np.testing.assert_allclose(pipe.output_covariance(),
                               pipeline_mod._output_covariance(scripted(3), None), rtol=1e-15,
                               atol=0)


def test_set_rate_reaches_the_gravity_learner_at_the_samples_seen():
    pipe = StreamingPipeline(PipelineConfig(window_size=W, rate_hz=20.0), PRIOR)
    pipe.process(np.full((10, 3), 128.0))              # 10 samples: 0.5 s at 20 Hz
    pipe.set_rate(100.0)
    learner = pipe.learners['gravity']
    assert learner.rate_hz == 100.0 and learner._clock == (0.5, 10)
    pipe.set_rate(100.0)
    assert learner._clock == (0.5, 10)
    with pytest.raises(ValueError):
        pipe.set_rate(0.0)
    median = StreamingPipeline(PipelineConfig(window_size=W, method='gietzelt2008'), PRIOR)
    median.set_rate(50.0)                              # a learner without a clock: nothing
