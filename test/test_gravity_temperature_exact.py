"""core/gravity/temperature.py by value: interpolation of constructed readings (order, ties,
nanosecond stamps), window means, the band edges and their count, the reported slopes with
their units, and the map applied at each sample's temperature."""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity import temperature as temp
from accel_selfcal.core.gravity.temperature import (apply_temperature, bands_of,
                                                    check_temperature, temperature_at,
                                                    temperature_info, TEMPERATURE_RANGE_C,
                                                    window_temperatures)

BASE = 1_700_000_000_123_456_789


def test_temperature_at_interpolates_and_holds_the_ends():
    stamps = BASE + np.array([3, 1, 2]) * 1_000_000_000
    degc = [30.0, 10.0, 20.0]
    t = BASE + np.array([0.5e9, 1.5e9, 2.25e9, 3e9, 9e9]).astype(np.int64)
    np.testing.assert_allclose(temperature_at(t, stamps, degc), [10.0, 15.0, 22.5, 30.0, 30.0],
                               rtol=0, atol=1e-12)
    one = temperature_at(np.array([BASE + 1_500_000_000]), stamps, degc)
    assert one.tolist() == [15.0]
    assert temperature_at(np.zeros(0, dtype=np.int64), stamps, degc).shape == (0,)


def test_temperature_at_keeps_nanoseconds_at_epoch_stamps():
    # float64 of the stamps themselves resolves 256 ns here: the offsets keep every ns
    stamps = np.array([BASE, BASE + 2], dtype=np.int64)
    t = np.array([BASE + 1, BASE, BASE + 2], dtype=np.int64)
    assert temperature_at(t, stamps, [0.0, 2.0]).tolist() == [1.0, 0.0, 2.0]
    assert temperature_at(t[:1], stamps, [0.0, 2.0]).tolist() == [1.0]


def test_temperature_at_keeps_the_order_of_readings_with_one_stamp():
    # readings that share a stamp stay in the order given (a stable sort)
    rng = np.random.default_rng(0)
    stamps = np.repeat(np.arange(20), 2) * 10
    values = np.arange(40.0)
    p = rng.permutation(40)
    stamps, values = stamps[p], values[p]
    order = sorted(range(40), key=lambda i: stamps[i])
    t = np.arange(0, 200, 5)
    want = np.interp(t.astype(float), stamps[order].astype(float), values[order])
    np.testing.assert_array_equal(temperature_at(t, stamps, values), want)


def test_a_temperature_is_a_finite_degc_within_the_range_ends_included():
    assert TEMPERATURE_RANGE_C == (-100.0, 200.0)
    for ok in (-100.0, 200.0, 0, 36.6, np.float32(21.5)):
        got = check_temperature(ok)
        assert got == float(ok) and type(got) is float
    for bad in (-100.0000001, 200.0000001, float('nan'), float('inf'), -float('inf'), 1e308):
        with pytest.raises(ValueError) as err:
            check_temperature(bad)
        assert str(err.value) == (f'temperature must be a finite degC in [-100, 200], got '
                                  f'{bad!r}')
    with pytest.raises((TypeError, ValueError)):
        check_temperature(None)


def test_window_temperatures_refuse_readings_outside_the_range_ends_included():
    ends = np.array([-100.0, 200.0, 20.0, 20.0])
    np.testing.assert_allclose(window_temperatures(ends, [0, 1], 2, 4), [50.0, 20.0])
    for bad, text in ((-100.5, '-100.5 to 20'), (200.5, '20 to 200.5')):
        with pytest.raises(ValueError) as err:
            window_temperatures(np.array([bad, 20.0, 20.0, 20.0]), [0], 2, 4)
        assert str(err.value) == f'temperature must lie in [-100, 200] degC, got {text}'
    assert window_temperatures(np.zeros(0), [], 2, 0).tolist() == []


def test_window_temperatures_are_the_means_of_whole_windows():
    t = np.arange(10.0)
    np.testing.assert_allclose(window_temperatures(t, [2, 0, 1], 3, 10), [7.0, 1.0, 4.0])
    np.testing.assert_allclose(window_temperatures(t.reshape(10, 1), [0], 5, 10), [2.0])
    with pytest.raises(IndexError):
        window_temperatures(t, [3], 3, 10)   # the partial last window is no window
    with pytest.raises(ValueError):
        window_temperatures(t[:9], [0], 3, 10)
    with pytest.raises(ValueError):
        window_temperatures(np.where(t == 4, np.nan, t), [0], 3, 10)
    with pytest.raises(ValueError):
        window_temperatures(np.where(t == 9, np.inf, t), [0], 3, 10)


def test_bands_of_one_degree_bands_and_their_edges():
    band, bands, ref = bands_of([20.0, 20.999, 21.0, 22.5])
    assert band.tolist() == [0, 0, 1, 2] and band.dtype == np.int64
    assert bands == 3 and isinstance(bands, int)
    assert ref == pytest.approx(21.12475) and isinstance(ref, float)
    assert bands_of([20.0, 22.5], reference_degc=21)[2] == 21.0
    band, bands, ref = bands_of([25.0, 25.0])
    assert band.tolist() == [0, 0] and bands == 1 and ref == 25.0
    # 2.0 degC exactly: three bands, the top value alone in the third
    assert bands_of([18.0, 19.0, 20.0])[0].tolist() == [0, 1, 2]
    assert bands_of([18.0, 19.0, 20.0])[1] == 3


def test_bands_of_never_more_than_48():
    assert temp.TEMPERATURE_BAND_C == 1.0 and temp.MAX_BANDS == 48
    # 47.5 degC: 48 bands of 1 degC
    band, bands, _ = bands_of([0.0, 47.5, 10.2])
    assert bands == 48 and band.tolist() == [0, 47, 10]
    # 48 and 96 degC: bands a hair wider than 1 and 2 degC, so the top value stays in 48
    for span in (48.0, 96.0):
        band, bands, _ = bands_of([0.0, span, span / 2])
        assert bands == 48 and band.tolist() == [0, 47, 23]
    band, bands, _ = bands_of([0.0, 200.0, 100.0])
    assert bands == 48 and band.tolist() == [0, 47, 23]


def _theta():
    return np.concatenate([[130.0, 126.0, 128.0], [24.0, -22.0, 25.0], [0.01, 0.02, 0.03],
                           [0.24, -0.11, 0.5], [3e-4, -2e-4, 1e-4]])


def test_temperature_info_reports_the_slopes_in_counts_and_g():
    theta = _theta()
    rep = list(range(6)) + list(range(9, 15))        # no cross terms: 12 reported
    var = np.arange(1.0, 13.0) * 1e-4
    post = np.diag(var)
    post[0, 6] = post[6, 0] = 5e-5
    post[11, 11] = -1e-12                            # round-off: sd 0, never NaN
    info = temperature_info(theta, post, rep, 24)
    assert info['used'] is True and info['reference_degc'] == 24.0
    sd = np.sqrt(var)
    assert info['offset_slope_counts_per_degc'] == [0.24, -0.11, 0.5]
    np.testing.assert_allclose(info['offset_slope_sd_counts_per_degc'], sd[6:9], rtol=1e-15)
    np.testing.assert_allclose(info['offset_slope_g_per_degc'],
                               [0.24 / 24.0, -0.11 / 22.0, 0.5 / 25.0], rtol=1e-15)
    np.testing.assert_allclose(info['offset_slope_sd_g_per_degc'], sd[6:9] / [24, 22, 25],
                               rtol=1e-15)
    assert info['gain_slope_per_degc'] == [3e-4, -2e-4, 1e-4]
    np.testing.assert_allclose(info['gain_slope_sd_per_degc'], [sd[9], sd[10], 0.0], rtol=1e-15)
    cov = np.asarray(info['covariance_map_slopes'])
    assert cov.shape == (12, 12)
    np.testing.assert_array_equal(cov, post)
    # with the cross terms in the reported set the 12x12 block skips them
    rep15 = list(range(15))
    post15 = np.diag(np.arange(1.0, 16.0))
    info = temperature_info(theta, post15, rep15, 20.0)
    np.testing.assert_array_equal(np.diag(info['covariance_map_slopes']),
                                  [1, 2, 3, 4, 5, 6, 10, 11, 12, 13, 14, 15])
    assert info['offset_slope_sd_counts_per_degc'] == pytest.approx(np.sqrt([10, 11, 12]))


def test_temperature_info_without_the_term():
    info = temperature_info(_theta(), np.eye(9), range(9), 21.5)
    assert info == {'used': False, 'reference_degc': 21.5,
                    'offset_slope_counts_per_degc': [0.0] * 3,
                    'offset_slope_sd_counts_per_degc': [0.0] * 3,
                    'offset_slope_g_per_degc': [0.0] * 3,
                    'offset_slope_sd_g_per_degc': [0.0] * 3,
                    'gain_slope_per_degc': [0.0] * 3, 'gain_slope_sd_per_degc': [0.0] * 3,
                    'covariance_map_slopes': None}


def test_apply_temperature_maps_each_sample_at_its_temperature():
    info = {'used': True, 'reference_degc': 25.0,
            'offset_slope_counts_per_degc': [0.5, 0.0, -0.2],
            'gain_slope_per_degc': [0.0, 0.01, 0.0]}
    cal = CalibrationMap([100.0, 110.0, 120.0], [20.0, 21.0, 22.0], info={'temperature': info})
    raw = np.array([[120.0, 131.0, 142.0]] * 4)
    got = apply_temperature(cal, raw, [25.0, 27.0, np.nan, 15.0])
    want = []
    for dt in (0.0, 2.0, 0.0, -10.0):
        off = np.array([100.0 + 0.5 * dt, 110.0, 120.0 - 0.2 * dt])
        sens = np.array([20.0, 21.0 * (1 + 0.01 * dt), 22.0])
        want.append((raw[0] - off) / sens)
    np.testing.assert_allclose(got, want, rtol=1e-14)
    assert np.all(np.isfinite(got))
    plain = CalibrationMap([100.0, 110.0, 120.0], [20.0, 21.0, 22.0])
    for c in (plain, CalibrationMap([100.0, 110.0, 120.0], [20.0, 21.0, 22.0],
                                    info={'temperature': {'used': False,
                                                          'reference_degc': 0.0}}),
              CalibrationMap([100.0, 110.0, 120.0], [20.0, 21.0, 22.0],
                             info={'temperature': None})):
        np.testing.assert_array_equal(apply_temperature(c, raw, [0.0, 50.0, 1.0, 2.0]),
                                      plain.apply(raw))


def test_unsigned_stamps_before_the_first_query_do_not_wrap():
    # uint64 stamps (as a ROS time is held) earlier than the first query time: the offsets
    # are signed, never 2^64 - k
    stamps = (BASE + np.array([0, 10, 20])).astype(np.uint64)
    t = (BASE + np.array([15, 5, 20])).astype(np.uint64)
    assert temperature_at(t, stamps, [10.0, 20.0, 30.0]).tolist() == [25.0, 15.0, 30.0]


def test_float32_degc_are_read_in_float64():
    t32 = np.array([20.1, 20.3, 20.6, 25.7, 25.9, 26.4], dtype=np.float32)
    t64 = t32.astype(np.float64)
    got = window_temperatures(t32, [1, 0], 3, 6)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, [t64[3:].mean(), t64[:3].mean()])
    band, bands, ref = bands_of(t32)
    assert ref == float(np.mean(t64)) and bands == 7
    info = {'used': True, 'reference_degc': 0.3, 'offset_slope_counts_per_degc': [0.5, 0, 0],
            'gain_slope_per_degc': [0.0, 0.0, 0.01]}
    cal = CalibrationMap([100.0, 110.0, 120.0], [20.0, 21.0, 22.0], info={'temperature': info})
    raw = np.full((6, 3), 130.0)
    np.testing.assert_array_equal(apply_temperature(cal, raw, t32),
                                  apply_temperature(cal, raw, t64))


def test_no_window_has_no_temperature():
    got = window_temperatures(np.arange(10.0), [], 3, 10)
    assert got.shape == (0,) and got.dtype == np.float64


def test_band_width_over_a_range_that_does_not_start_at_zero():
    for lo in (-20.0, 10.0):
        for span in (48.0, 96.0):
            band, bands, _ = bands_of([lo, lo + span, lo + span / 2])
            assert bands == 48 and band.tolist() == [0, 47, 23]
    band, bands, _ = bands_of([30.0, 32.5, 31.0])
    assert bands == 3 and band.tolist() == [0, 2, 1]
