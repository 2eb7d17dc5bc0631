"""core/gravity/batch.py by value: which still windows reach the fit (the deviation limit in
g, the norm band at its edges, judged again under each fit at most BAND_REFITS times), how
they are binned (direction under the prior, temperature bands about the recording's mean),
what each fit starts from, and the counts reported. The fit itself is replaced by a
recorder where only the windows' path is under test."""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.gravity import batch
from accel_selfcal.core.gravity.bins import direction_bin
from accel_selfcal.core.gravity.temperature import bands_of
from accel_selfcal.core.priors import Prior
from accel_selfcal.core.windows import still_vectors

W = 10
S = 0.5
TRUE = CalibrationMap([128.0, 126.0, 131.0], [24.0, 22.0, 25.0])
SCALE = float(np.mean(TRUE.sensitivity))
# a window's motion, g, alternating sample by sample: 'slight' has a mean absolute
# deviation of 0.04 g (kept under the 0.06 g limit; 0.96 counts, so it would not be in
# counts), 'noisy' 0.10 g (passive, but over the limit), 'walk' active
AMP = {'still': 0.0, 'slight': 0.12, 'noisy': 0.3, 'walk': 1.0}
DIRS = np.vstack([np.eye(3), -np.eye(3)])
KINDS = ['still', 'slight', 'noisy', 'still', 'still', 'slight']


def _raw(dirs=DIRS, kinds=KINDS, cal=TRUE):
    """Return raw counts: each direction held for one window of its kind, then a walk."""
    alt = np.where(np.arange(W) % 2 == 0, 1.0, -1.0)[:, None]
    out = []
    for d, k in zip(dirs, kinds):
        for kind in (k, 'walk'):
            axis = np.array([1.0, 0.7, 0.4]) if kind == 'walk' else np.array([1.0, 0.0, 0.0])
            out.append(np.repeat(np.asarray(d, float)[None], W, 0) + alt * AMP[kind] * axis)
    return cal.inverse(np.vstack(out))


def _prior(mean=TRUE):
    return Prior(mean, np.full(3, 0.1), np.full(3, 0.05), 'test')


class _Fits:
    """Stand-in for fit_bins: records each call, returns the next of the maps given."""

    def __init__(self, maps):
        self.maps, self.calls = list(maps), []

    def __call__(self, bins, prior, vectors=None, start=None, model='auto', **kw):
        self.calls.append({'bins': bins, 'prior': prior, 'vectors': np.array(vectors),
                           'start': None if start is None else np.array(start),
                           'model': model, 'kw': kw})
        cal = self.maps[min(len(self.calls), len(self.maps)) - 1]
        return CalibrationMap(cal.offset, cal.sensitivity, info=dict(cal.info or {}))


@pytest.fixture
def fits(monkeypatch):
    def install(*maps):
        f = _Fits(maps)
        monkeypatch.setattr(batch, 'fit_bins', f)
        return f
    return install


def test_the_still_windows_under_the_deviation_limit_in_g(fits):
    f = fits(TRUE)
    cal = batch.calibrate_gravity(_raw(), W, S, _prior())
    assert len(f.calls) == 1 and cal.info['still_windows'] == 5 and cal.info['band_refits'] == 0
    want = still_vectors(_raw(), W, S, TRUE, norm_band=None)
    assert want.shape == (5, 3)
    np.testing.assert_array_equal(f.calls[0]['vectors'], want)
    assert f.calls[0]['start'] is None and f.calls[0]['model'] == 'auto'
    f = fits(TRUE)
    cal = batch.calibrate_gravity(_raw(), W, S, _prior(), max_deviation_g=None)
    assert cal.info['still_windows'] == 6 and f.calls[0]['vectors'].shape == (6, 3)
    f = fits(TRUE)
    assert batch.calibrate_gravity(_raw(), W, S, _prior(), max_deviation_g=0.03).info[
        'still_windows'] == 3


def test_the_norm_band_is_judged_again_under_the_fit(fits):
    # the prior's x offset 0.6 g off: the +x and -x windows read 0.4 g and 1.6 g under it
    off = TRUE.offset + [0.6 * 24.0, 0.0, 0.0]
    prior = _prior(CalibrationMap(off, TRUE.sensitivity))
    f = fits(TRUE)
    cal = batch.calibrate_gravity(_raw(), W, S, prior)
    assert [c['vectors'].shape[0] for c in f.calls] == [3, 5]
    np.testing.assert_array_equal(f.calls[1]['start'],
                                  np.concatenate([TRUE.offset, TRUE.sensitivity]))
    assert cal.info['still_windows'] == 5 and cal.info['band_refits'] == 1
    # a fit that keeps changing the kept set: judged again at most BAND_REFITS (2) times
    assert batch.BAND_REFITS == 2
    f = fits(TRUE, prior.mean, TRUE, prior.mean)
    cal = batch.calibrate_gravity(_raw(), W, S, prior)
    assert [c['vectors'].shape[0] for c in f.calls] == [3, 5, 3]
    assert cal.info['band_refits'] == 2 and cal.info['still_windows'] == 3
    # a fit under which no window is in the band: the set is kept, no refit
    f = fits(CalibrationMap(TRUE.offset, TRUE.sensitivity * 10.0))
    cal = batch.calibrate_gravity(_raw(), W, S, prior)
    assert len(f.calls) == 1 and cal.info['band_refits'] == 0
    assert cal.info['still_windows'] == 3


def test_no_window_in_the_band_is_refused_and_bad_models_before_the_pass(fits):
    fits(TRUE)
    far = _prior(CalibrationMap(TRUE.offset + 60.0, TRUE.sensitivity))
    with pytest.raises(InsufficientDataError):
        batch.calibrate_gravity(_raw(), W, S, far)
    walking = _raw(kinds=['walk'] * 6)
    with pytest.raises(InsufficientDataError):
        batch.calibrate_gravity(walking, W, S, _prior())
    with pytest.raises(ValueError):
        batch.calibrate_gravity(walking, W, S, _prior(), model='bogus')
    with pytest.raises(ValueError):
        batch.calibrate_gravity(walking, W, S, _prior(), model='offset+gain+temperature')


def test_the_prior_model_and_start_reach_the_fit(fits):
    f = fits(TRUE)
    batch.calibrate_gravity(_raw(), W, S, TRUE, offset_std_g=[0.2, 0.2, 0.2],
                            gain_std=[0.01, 0.02, 0.03], prior_source='cli', model='offset+gain')
    prior = f.calls[0]['prior']
    assert prior.source == 'cli' and f.calls[0]['model'] == 'offset+gain'
    np.testing.assert_array_equal(prior.offset_std_g, [0.2, 0.2, 0.2])
    np.testing.assert_array_equal(prior.gain_std, [0.01, 0.02, 0.03])
    bins = f.calls[0]['bins']
    assert bins.bins_per_face == 6 and bins.bands == 1
    f = fits(TRUE)
    batch.calibrate_gravity(_raw(), W, S, TRUE, bins_per_face=3, statistic='median')
    assert f.calls[0]['bins'].bins_per_face == 3


def test_fit_windows_bins_by_direction_under_the_prior(fits):
    mean = CalibrationMap(TRUE.offset, [24.0, -22.0, 25.0])
    prior = _prior(mean)
    vec = mean.inverse(np.array([[1.0, 0, 0], [0.99, 0.05, 0], [0, 1.0, 0], [0, 0, -1.0],
                                 [0.6, 0.8, 0.0]]))
    f = fits(TRUE)
    batch._fit_windows(vec, prior, 2)
    bins = f.calls[0]['bins']
    assert bins.outlier_scale == pytest.approx(0.05 * (24 + 22 + 25) / 3, rel=1e-15)
    assert bins.bins_per_face == 2 and bins.bands == 1 and bins.temperature is None
    index = direction_bin(mean.apply(vec), 2)
    assert bins.occupied.tolist() == sorted(set(index.tolist()))
    assert bins.count[index[0]] == np.count_nonzero(index == index[0])
    assert int(bins.count.sum()) == 5
    np.testing.assert_array_equal(f.calls[0]['vectors'], vec)
    assert f.calls[0]['start'] is None and f.calls[0]['model'] == 'auto'
    f = fits(TRUE)
    start = np.arange(6.0)
    batch._fit_windows(vec, prior, 2, start=start, model='offset')
    np.testing.assert_array_equal(f.calls[0]['start'], start)
    assert f.calls[0]['model'] == 'offset'
    # temperature bands: bin = direction * bands + band, each with its mean degC less ref
    temps = np.array([20.0, 21.5, 22.0, 20.2, 23.0])
    f = fits(TRUE)
    batch._fit_windows(vec, prior, 2, temps=temps, reference_degc=21.0)
    bins = f.calls[0]['bins']
    band, bands, _ = bands_of(temps, 21.0)
    assert bins.bands == bands == 4 and bins.reference_degc == 21.0
    want = index * bands + band
    assert bins.occupied.tolist() == sorted(set(want.tolist()))
    for k in set(want.tolist()):
        assert bins.temperature[k] == pytest.approx(np.mean(temps[want == k]) - 21.0)
    assert bins.outlier_scale == pytest.approx(0.05 * 71 / 3, rel=1e-15)


def test_the_temperature_reference_is_the_recordings_mean(fits):
    raw = _raw()
    n = raw.shape[0]
    temperature = np.repeat(np.array([20.0, 40.0] * 6) + np.repeat(np.arange(6.0), 2), W)
    assert temperature.size == n
    f = fits(TRUE)
    cal = batch.calibrate_gravity(raw, W, S, _prior(), temperature=temperature)
    bins = f.calls[0]['bins']
    assert bins.reference_degc == pytest.approx(float(np.mean(temperature)))
    # the still windows' own degC: 20, 21, 23, 24, 25 (the noisy third is not used)
    _, vecs = f.calls[0]['bins'], f.calls[0]['vectors']
    assert vecs.shape == (5, 3) and cal.info['still_windows'] == 5
    occupied = bins.occupied
    got = sorted(np.round(bins.temperature[occupied] + bins.reference_degc, 9).tolist())
    assert got == [20.0, 21.0, 23.0, 24.0, 25.0]
    assert bins.bands == bands_of([20.0, 21.0, 23.0, 24.0, 25.0])[1] == 6
    # with temperature and no deviation limit: the noisy window too, at 22 degC
    f = fits(TRUE)
    batch.calibrate_gravity(raw, W, S, _prior(), temperature=temperature, max_deviation_g=None)
    assert f.calls[0]['vectors'].shape == (6, 3)
    b = f.calls[0]['bins']
    assert sorted(np.round(b.temperature[b.occupied] + b.reference_degc, 9).tolist()) == [
        20.0, 21.0, 22.0, 23.0, 24.0, 25.0]
    f = fits(TRUE)
    batch.calibrate_gravity(raw, W, S, _prior(), temperature=temperature, max_deviation_g=0.03)
    assert f.calls[0]['vectors'].shape == (3, 3)


def test_still_with_temperature_equals_still_vectors():
    raw = _raw()
    temperature = np.arange(raw.shape[0], dtype=float) / 10.0
    for limit in (0.06, None, 0.03):
        vec, temps = batch._still_with_temperature(raw, W, S, TRUE, 'midmean', limit,
                                                   temperature)
        want = still_vectors(raw, W, S, TRUE, 'midmean', limit, norm_band=None)
        np.testing.assert_array_equal(vec, want)
        assert temps.shape == (want.shape[0],)
    vec, temps = batch._still_with_temperature(raw, W, S, TRUE, 'midmean', 0.06, temperature)
    # windows 0, 2, 6, 8, 10 (each followed by a walk): the mean of samples 10 k .. 10 k + 9
    np.testing.assert_allclose(temps, [0.45, 2.45, 6.45, 8.45, 10.45], rtol=1e-14)
    med, _ = batch._still_with_temperature(raw, W, S, TRUE, 'median', 0.06, temperature)
    np.testing.assert_array_equal(med, still_vectors(raw, W, S, TRUE, 'median', 0.06,
                                                     norm_band=None))
    with pytest.raises(ValueError):
        batch._still_with_temperature(raw, W, -1.0, TRUE, 'midmean', 0.06, temperature)


def test_in_band_is_strict_at_both_edges():
    ident = CalibrationMap.identity()
    vec = np.array([[0.5, 0, 0], [0, 0.5000001, 0], [1.5, 0, 0], [0, 0, -1.4999999],
                    [0, 0, 1.0], [0.1, 0, 0], [2.0, 0, 0]])
    assert batch._in_band(vec, ident).tolist() == [False, True, False, True, True, False,
                                                   False]
    empty = batch._in_band(np.zeros((0, 3)), ident)
    assert empty.shape == (0,) and empty.dtype == bool
    # with temperatures: the map at each vector's own degC
    info = {'used': True, 'reference_degc': 20.0, 'offset_slope_counts_per_degc': [0.1, 0, 0],
            'gain_slope_per_degc': [0.0, 0.0, 0.0]}
    warm = CalibrationMap([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], info={'temperature': info})
    one = np.array([[1.0, 0, 0]] * 3)
    at = batch._in_band(one, warm, np.array([20.0, 26.0, 14.0]))
    assert at.tolist() == [True, False, False]
    assert batch._in_band(one, warm).tolist() == [True, True, True]


def test_start_of_a_fit():
    plain = CalibrationMap([1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    assert batch._start_of(plain).tolist() == [1, 2, 3, 4, 5, 6]
    temp = {'offset_slope_counts_per_degc': [7.0, 8.0, 9.0], 'gain_slope_per_degc': [
        0.1, 0.2, 0.3], 'used': True, 'reference_degc': 0.0}
    warm = CalibrationMap([1.0, 2.0, 3.0], [4.0, 5.0, 6.0],
                          info={'temperature': temp, 'cross_axis_xy_xz_yz': [0.01, 0.02, 0.03]})
    assert batch._start_of(warm).tolist() == [1, 2, 3, 4, 5, 6, 0.01, 0.02, 0.03, 7, 8, 9,
                                              0.1, 0.2, 0.3]
    no_cross = CalibrationMap([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], info={'temperature': temp})
    assert batch._start_of(no_cross).tolist() == [1, 2, 3, 4, 5, 6, 0, 0, 0, 7, 8, 9, 0.1,
                                                  0.2, 0.3]
    assert batch._take(None, np.array([True])) is None
    assert batch._take(np.array([1.0, 2.0, 3.0]), np.array([True, False, True])).tolist() == [
        1.0, 3.0]


def test_a_whole_small_recording_recovers_the_map():
    # 26 directions (faces, edges, corners), each still 3 windows, then a walk: the real fit
    rng = np.random.default_rng(4)
    dirs = np.array([[a, b, c] for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                     if (a, b, c) != (0, 0, 0)], dtype=float)
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    blocks = []
    for d in dirs:
        blocks.append(np.repeat(d[None], 3 * W, 0) + rng.normal(0, 0.004, (3 * W, 3)))
        blocks.append(d + np.outer(np.sin(np.arange(W) * 0.9), [0.5, 0.3, 0.4]))
    raw = TRUE.inverse(np.vstack(blocks))
    cal = batch.calibrate_gravity(raw, W, S, CalibrationMap(TRUE.offset + 3.0,
                                                            TRUE.sensitivity * 1.05))
    assert cal.method == 'gravity'
    np.testing.assert_allclose(cal.offset, TRUE.offset, atol=0.15)
    np.testing.assert_allclose(cal.sensitivity, TRUE.sensitivity, rtol=0.005)
    assert cal.info['still_windows'] == 78 and cal.info['band_refits'] == 0


def test_with_temperature_the_refit_keeps_the_bands_the_model_and_the_reference(fits):
    raw = _raw()
    temperature = np.repeat(np.array([20.0, 40.0] * 6) + np.repeat(np.arange(6.0), 2), W)
    temperature = temperature.astype(np.float32) + np.float32(0.1)
    off = TRUE.offset + [0.6 * 24.0, 0.0, 0.0]
    prior = _prior(CalibrationMap(off, TRUE.sensitivity))
    f = fits(TRUE)
    cal = batch.calibrate_gravity(raw, W, S, prior, temperature=temperature,
                                  model='offset+gain+temperature')
    assert [c['vectors'].shape[0] for c in f.calls] == [3, 5]
    assert [c['model'] for c in f.calls] == ['offset+gain+temperature'] * 2
    ref = float(np.mean(temperature.astype(np.float64)))
    for call, degc in zip(f.calls, ([21.1, 24.1, 25.1], [20.1, 21.1, 23.1, 24.1, 25.1])):
        bins = call['bins']
        assert bins.reference_degc == ref
        got = sorted(np.round(bins.temperature[bins.occupied] + ref, 5).tolist())
        assert got == degc
        assert bins.bands == bands_of(degc, ref)[1]
    assert cal.info['band_refits'] == 1


def test_the_band_under_a_fit_with_a_temperature_term_is_judged_at_each_degc(fits):
    # the fit's x offset slope moves the +x and -x windows out of the band above 23 degC
    raw = _raw()
    temperature = np.repeat(np.array([20.0, 40.0] * 6) + np.repeat(np.arange(6.0), 2), W)
    info = {'used': True, 'reference_degc': 20.0,
            'offset_slope_counts_per_degc': [0.7 * 24.0 / 3.0, 0.0, 0.0],
            'gain_slope_per_degc': [0.0, 0.0, 0.0]}
    warm = CalibrationMap(TRUE.offset, TRUE.sensitivity, info={'temperature': info})
    f = fits(warm, warm)
    cal = batch.calibrate_gravity(raw, W, S, _prior(), temperature=temperature)
    # the windows at 20, 21, 23, 24, 25 degC; 0.23 g/degC: at 23 degC -x reads 1.70 g (out),
    # at 24 -y sqrt(0.93^2 + 1) = 1.37 g (in), at 25 -z sqrt(1.17^2 + 1) = 1.54 g (out)
    assert [c['vectors'].shape[0] for c in f.calls] == [5, 3]
    assert cal.info['band_refits'] == 1 and cal.info['still_windows'] == 3


def test_in_band_of_one_vector():
    ident = CalibrationMap.identity()
    assert batch._in_band(np.array([[0.0, 1.0, 0.0]]), ident).tolist() == [True]
    assert batch._in_band(np.array([[0.0, 0.2, 0.0]]), ident).tolist() == [False]
