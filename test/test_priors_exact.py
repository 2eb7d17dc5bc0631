"""core/priors.py pinned by value: every spread from the datasheet numbers, every branch of
prior_for, the Prior's checks and its round trip (from make mutate's survivors)."""
import json
import math

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.priors import (datasheet_prior, datasheet_spread, factory_spread,
                                       guess_g_range, Prior, prior_for, volts_to_counts)
from accel_selfcal.core.units import nominal_counts_per_g

NOMINAL = CalibrationMap.nominal(4.0)


@pytest.mark.parametrize('g_range,volts', [(1.5, (0.740, 0.800, 0.860)),
                                           (2.0, (0.555, 0.600, 0.645)),
                                           (4.0, (0.276, 0.300, 0.324)),
                                           (6.0, (0.185, 0.200, 0.215))])
def test_datasheet_spread_from_the_datasheet_table_at_two_sigma(g_range, volts):
    off, gain = datasheet_spread(g_range)
    assert off == pytest.approx((1.815 - 1.485) / 2 / volts[1] / 2, rel=1e-12)
    assert gain == pytest.approx((volts[2] - volts[0]) / 2 / volts[1] / 2, rel=1e-12)
    prior = datasheet_prior(g_range)
    assert prior.source == 'datasheet'
    np.testing.assert_array_equal(prior.offset_std_g, [off] * 3)
    np.testing.assert_array_equal(prior.gain_std, [gain] * 3)
    np.testing.assert_allclose(prior.mean.sensitivity, nominal_counts_per_g(g_range))
    np.testing.assert_allclose(prior.mean.offset, 128.0)
    assert datasheet_prior(g_range, mean=NOMINAL).mean is NOMINAL


def test_factory_spread_in_quadrature():
    sens = np.array([23.0, -25.0, 21.5])
    off, gain = factory_spread(sens)
    quant = math.sqrt(1 / 12) / np.abs(sens)
    np.testing.assert_allclose(off, np.sqrt(quant ** 2 + 0.01 ** 2 + 0.01 ** 2), rtol=1e-12)
    np.testing.assert_allclose(gain, np.sqrt(2 * quant ** 2 + 0.005 ** 2 + 0.0015 ** 2),
                               rtol=1e-12)


def test_prior_for_each_source():
    factory = CalibrationMap.from_factory([128, 127, 129], [151, 150, 153])
    p = prior_for(factory)
    assert p.source == 'factory K answer' and p.mean is factory
    want_off, want_gain = factory_spread(factory.sensitivity)
    np.testing.assert_allclose(p.offset_std_g, want_off)
    np.testing.assert_allclose(p.gain_std, want_gain)
    # a factory map not in counts (in g): the datasheet at 4 g
    in_g = CalibrationMap([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], method='factory')
    p = prior_for(in_g)
    assert p.source == 'MMA7260Q datasheet at 4 g'
    np.testing.assert_allclose(p.offset_std_g, datasheet_spread(4.0)[0])
    # counts at another range: the nearest range's datasheet spread
    at2 = CalibrationMap.nominal(2.0)
    p = prior_for(at2)
    assert p.source == 'MMA7260Q datasheet at 2 g'
    np.testing.assert_allclose(p.offset_std_g, datasheet_spread(2.0)[0])
    np.testing.assert_allclose(p.gain_std, datasheet_spread(2.0)[1])
    # a gravity map without a posterior: the datasheet too
    bare = CalibrationMap(NOMINAL.offset, NOMINAL.sensitivity, method='gravity')
    assert prior_for(bare).source == 'MMA7260Q datasheet at 4 g'


def test_explicit_spreads_replace_and_say_where_they_came_from():
    p = prior_for(NOMINAL, offset_std_g=0.05)
    assert p.source == 'config'
    np.testing.assert_array_equal(p.offset_std_g, [0.05] * 3)
    np.testing.assert_allclose(p.gain_std, datasheet_spread(4.0)[1])
    p = prior_for(NOMINAL, gain_std=[0.01, 0.02, 0.03], source='profile zstar')
    assert p.source == 'profile zstar'
    np.testing.assert_array_equal(p.gain_std, [0.01, 0.02, 0.03])
    np.testing.assert_allclose(p.offset_std_g, datasheet_spread(4.0)[0])
    p = prior_for(NOMINAL, offset_std_g=[], gain_std=[])   # empty: nothing given
    assert p.source == 'MMA7260Q datasheet at 4 g'
    p = prior_for(NOMINAL, source='renamed')
    assert p.source == 'renamed'
    np.testing.assert_allclose(p.offset_std_g, datasheet_spread(4.0)[0])
    given = Prior(NOMINAL, 0.1, 0.2, 'mine')
    assert prior_for(given) is given


def test_with_std_keeps_what_is_not_given():
    base = Prior(NOMINAL, [0.1, 0.2, 0.3], [0.01, 0.02, 0.03], 'base')
    same = base.with_std()
    np.testing.assert_array_equal(same.offset_std_g, base.offset_std_g)
    np.testing.assert_array_equal(same.gain_std, base.gain_std)
    assert same.source == 'base'
    p = base.with_std([], 0.5, 'x')
    np.testing.assert_array_equal(p.offset_std_g, base.offset_std_g)
    np.testing.assert_array_equal(p.gain_std, [0.5] * 3)
    assert p.source == 'x'
    p = base.with_std(0.4, [])
    np.testing.assert_array_equal(p.offset_std_g, [0.4] * 3)
    np.testing.assert_array_equal(p.gain_std, base.gain_std)


def test_prior_checks_and_round_trip():
    p = Prior(NOMINAL, 0.1, [0.01, 0.02, 0.03], 'here')
    assert p.offset_std_g.tolist() == [0.1] * 3 and not p.offset_std_g.flags.writeable
    assert not p.gain_std.flags.writeable
    np.testing.assert_allclose(p.theta, [128.0] * 3 + [nominal_counts_per_g(4.0)] * 3)
    np.testing.assert_allclose(p.std, np.r_[[0.1] * 3, [0.01, 0.02, 0.03]]
                               * nominal_counts_per_g(4.0))
    back = Prior.from_dict(p.to_dict())
    assert back.source == 'here'
    np.testing.assert_array_equal(back.offset_std_g, p.offset_std_g)
    np.testing.assert_array_equal(back.gain_std, p.gain_std)
    np.testing.assert_array_equal(back.mean.offset, p.mean.offset)
    d = p.to_dict()
    del d['source']
    assert Prior.from_dict(d).source == 'unknown'
    for bad in ({}, {'mean': d['mean']}, None):
        with pytest.raises(ValueError, match='not a prior'):
            Prior.from_dict(bad)
    for bad in (0.0, -0.1, float('nan'), float('inf'), [0.1, 0.1, 0.0]):
        with pytest.raises(ValueError, match='positive finite'):
            Prior(NOMINAL, bad, 0.01)
        with pytest.raises(ValueError, match='positive finite'):
            Prior(NOMINAL, 0.1, bad)
    with pytest.raises(ValueError, match='CalibrationMap'):
        Prior('nominal', 0.1, 0.01)


def test_g_range_guess_and_counts():
    for g_range in (1.5, 2.0, 4.0, 6.0):
        assert guess_g_range(np.full(3, nominal_counts_per_g(g_range))) == g_range
        assert guess_g_range(-np.full(3, nominal_counts_per_g(g_range)) * 1.1) == g_range
    assert volts_to_counts(3.3) == pytest.approx(256.0)
    assert volts_to_counts(1.65) == pytest.approx(128.0)


def test_counts_like_is_within_a_quarter_of_a_nominal():
    six = nominal_counts_per_g(6.0)
    near = CalibrationMap([128.0] * 3, [0.76 * six] * 3, method='factory')
    assert prior_for(near).source == 'factory K answer'
    far = CalibrationMap([128.0] * 3, [0.74 * six] * 3, method='factory')
    assert prior_for(far).source == 'MMA7260Q datasheet at 4 g'
    np.testing.assert_allclose(prior_for(far).offset_std_g, datasheet_spread(4.0)[0])


def test_a_saved_calibration_carries_its_posterior_spread_aged_by_temperature():
    info = {'offset_sd_g': [0.03, 0.0, 1e-6], 'gain_sd': [0.004, 2e-6, 0.0]}
    saved = CalibrationMap(NOMINAL.offset, NOMINAL.sensitivity, method='gravity', info=info)
    p = prior_for(saved)
    assert p.source == 'saved calibration' and p.mean is saved
    # floors 1e-4 g and 1e-5, then the temperature part: 0.002 g/degC and 0.0003/degC over
    # 10 degC at 2 sigma
    np.testing.assert_allclose(p.offset_std_g, np.hypot([0.03, 1e-4, 1e-4], 0.01), rtol=1e-15)
    np.testing.assert_allclose(p.gain_std, np.hypot([0.004, 1e-5, 1e-5], 0.0015), rtol=1e-15)
    ints = CalibrationMap(NOMINAL.offset, NOMINAL.sensitivity, method='gravity',
                          info={'offset_sd_g': [1, 0, 2], 'gain_sd': [0, 1, 0]})
    p = prior_for(ints)
    np.testing.assert_allclose(p.offset_std_g, np.hypot([1, 1e-4, 2], 0.01), rtol=1e-15)
    np.testing.assert_allclose(p.gain_std, np.hypot([1e-5, 1, 1e-5], 0.0015), rtol=1e-15)
    p = prior_for(saved, gain_std=0.5)   # an explicit spread still replaces its own
    assert p.source == 'config'
    np.testing.assert_array_equal(p.gain_std, [0.5] * 3)
    np.testing.assert_allclose(p.offset_std_g, np.hypot([0.03, 1e-4, 1e-4], 0.01), rtol=1e-15)
    # a gravity map in g with a posterior: its own spread too, not the datasheet's
    in_g = CalibrationMap([0.0] * 3, [1.0] * 3, method='gravity', info=info)
    assert prior_for(in_g).source == 'saved calibration'


def test_the_datasheet_prior_of_a_map_keeps_the_map_and_names_its_range():
    for g_range in (1.5, 2.0, 4.0, 6.0):
        nominal = CalibrationMap.nominal(g_range)
        p = prior_for(nominal)
        assert p.mean is nominal and p.source == f'MMA7260Q datasheet at {g_range:g} g'
        off, gain = datasheet_spread(g_range)
        np.testing.assert_array_equal(p.offset_std_g, [off] * 3)
        np.testing.assert_array_equal(p.gain_std, [gain] * 3)


def test_the_defaults_are_the_papers_4_g_range():
    assert datasheet_spread() == datasheet_spread(4.0)
    p = datasheet_prior()
    assert p.source == 'datasheet'
    np.testing.assert_array_equal(p.mean.offset, CalibrationMap.nominal(4.0).offset)
    np.testing.assert_array_equal(p.mean.sensitivity, CalibrationMap.nominal(4.0).sensitivity)
    np.testing.assert_array_equal(p.offset_std_g, [datasheet_spread(4.0)[0]] * 3)
    np.testing.assert_array_equal(p.gain_std, [datasheet_spread(4.0)[1]] * 3)
    assert Prior(NOMINAL, 0.1, 0.1).source == 'datasheet'


def test_spreads_given_as_integers_are_kept_as_float64():
    p = Prior(NOMINAL, 1, [1, 2, 3], 'ints')
    assert p.offset_std_g.dtype == np.float64 and p.gain_std.dtype == np.float64
    assert json.dumps(p.to_dict()['gain_std']) == '[1.0, 2.0, 3.0]'


def test_a_quarter_off_every_nominal_is_not_counts_like():
    # exactly 25 % from the 1.5 g and the 6 g nominal (the float quotient is exactly 1.25
    # and 0.75) and farther from the others: not 8-bit counts, so not a factory K answer
    for sens in (1.25 * nominal_counts_per_g(1.5), 0.75 * nominal_counts_per_g(6.0)):
        edge = CalibrationMap([128.0] * 3, [sens] * 3, method='factory')
        assert prior_for(edge).source == 'MMA7260Q datasheet at 4 g'


def test_to_dict_names_every_field():
    p = Prior(NOMINAL, [0.1, 0.2, 0.3], [0.01, 0.02, 0.03], 'here')
    assert p.to_dict() == {'mean': NOMINAL.to_dict(), 'offset_std_g': [0.1, 0.2, 0.3],
                           'gain_std': [0.01, 0.02, 0.03], 'source': 'here'}


def test_both_spreads_given_replace_both_and_one_empty_one_replaces_nothing():
    p = prior_for(NOMINAL, offset_std_g=0.05, gain_std=[0.01, 0.02, 0.03])
    assert p.source == 'config'
    np.testing.assert_array_equal(p.offset_std_g, [0.05] * 3)
    np.testing.assert_array_equal(p.gain_std, [0.01, 0.02, 0.03])
    for empty in ({'offset_std_g': []}, {'gain_std': []}, {'gain_std': np.array([])}):
        p = prior_for(NOMINAL, **empty)   # an empty spread is none given: not 'config'
        assert p.source == 'MMA7260Q datasheet at 4 g'
        np.testing.assert_array_equal(p.offset_std_g, [datasheet_spread(4.0)[0]] * 3)
        np.testing.assert_array_equal(p.gain_std, [datasheet_spread(4.0)[1]] * 3)
