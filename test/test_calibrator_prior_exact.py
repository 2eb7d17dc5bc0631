"""calibrator_prior by value: which prior the parameters give, its spread, the factory map.

No node: prior_from_params, prior_spread, prior_text and factory_map are called on the
parameter values the node would hold. The precedence within the parameters is pinned one
source at a time (each spread given alone, the other from the file's posterior sd); every
spread is checked in its unit (offset sd in g, gain sd relative) and to the last bit where
the division is exact.
"""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap, ImplausibleCalibration
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
from accel_selfcal.profiles import get_profile
from accel_selfcal.ros.calibrator_params import parameter_specs
from accel_selfcal.ros.calibrator_prior import (factory_map, MIN_GAIN_SD, MIN_OFFSET_SD_G,
                                                prior_from_params, prior_spread, prior_text,
                                                same_map)
from accel_selfcal.ros.calibrator_prior import (FACTORY_KEEP_PARAMS, FACTORY_SAME,
                                                FACTORY_WRONG_UNITS, factory_refusal,
                                                with_prior)

ZSTAR = get_profile('', 'counts')
GENERIC = get_profile('', 'g')


def values(profile=ZSTAR, **over):
    """Return the parameter values the node holds with nothing set (and ``over``)."""
    p = {s.name: s.default for s in parameter_specs(profile)}
    p.update(over)
    return p


POSTERIOR = dict(prior_offset=[120.0, 130.0, 125.0], prior_sensitivity=[16.0, -32.0, 64.0],
                 prior_offset_sd=[2.0, 4.0, 8.0], prior_sensitivity_sd=[0.5, 1.0, 0.25])


# -- which prior -----------------------------------------------------------------------
def test_without_prior_parameters_the_profiles_prior_and_its_source():
    prior, source = prior_from_params(values(), ZSTAR)
    assert prior is ZSTAR.prior and ZSTAR.prior.method == 'nominal' and source == 'nominal'
    prior, source = prior_from_params(values(GENERIC), GENERIC)
    assert prior is GENERIC.prior and GENERIC.prior.method == 'profile' and source == 'profile'


@pytest.mark.parametrize('given', [{'prior_offset_sd': [1.0] * 3},
                                   {'prior_sensitivity_sd': [0.1] * 3},
                                   {'prior_offset_sd': [1.0] * 3,
                                    'prior_sensitivity_sd': [0.1] * 3}])
def test_an_sd_without_its_prior_is_refused(given):
    with pytest.raises(ValueError, match='prior_offset_sd and prior_sensitivity_sd need '
                                         'prior_offset and prior_sensitivity'):
        prior_from_params(values(**given), ZSTAR)


def test_a_prior_sensitivity_sd_alone_is_refused_as_half_a_pair():
    p = values(prior_offset=[128.0] * 3, prior_sensitivity=[23.0] * 3,
               prior_sensitivity_sd=[0.1] * 3)
    with pytest.raises(ValueError, match='give both prior_offset_sd and prior_sensitivity_sd'):
        prior_from_params(p, ZSTAR)


def test_parameters_win_over_the_profile_and_carry_their_posterior_sd_in_g():
    prior, source = prior_from_params(values(**POSTERIOR, prior_method='rotational'), ZSTAR)
    assert source == 'params' and prior.method == 'rotational'
    assert prior.offset.tolist() == [120.0, 130.0, 125.0]
    assert prior.sensitivity.tolist() == [16.0, -32.0, 64.0]
    # sd / |sensitivity|: counts over counts per g is g; the gain sd is relative
    assert prior.info == {'offset_sd_counts': [2.0, 4.0, 8.0],
                          'sensitivity_sd_counts': [0.5, 1.0, 0.25],
                          'offset_sd_g': [0.125, 0.125, 0.125],
                          'gain_sd': [0.03125, 0.03125, 0.00390625],
                          'prior_source': 'params file'}
    assert prior.to_dict()['info']['prior_source'] == 'params file'   # kept in the state


def test_a_prior_without_sd_has_an_empty_info_and_the_default_method():
    prior, source = prior_from_params(values(prior_offset=[120.0] * 3,
                                             prior_sensitivity=[20.0] * 3), ZSTAR)
    assert source == 'params' and prior.method == 'prior'
    assert prior.info == {} and isinstance(prior.info, dict)
    assert prior.replace(method='copy').info == {}


# -- the learners' starting spread ------------------------------------------------------
def test_spread_from_the_posterior_sd_in_g_and_relative():
    p = values(**POSTERIOR)
    prior, _ = prior_from_params(p, ZSTAR)
    offset, gain = prior_spread(p, prior)
    assert offset == [0.125, 0.125, 0.125] and gain == [0.03125, 0.03125, 0.00390625]
    assert all(type(v) is float for v in offset + gain)


def test_each_given_spread_wins_alone_the_other_comes_from_the_posterior_sd():
    p = values(**POSTERIOR, prior_offset_std_g=0.3)
    prior, _ = prior_from_params(p, ZSTAR)
    assert prior_spread(p, prior) == (0.3, [0.03125, 0.03125, 0.00390625])
    p = values(**POSTERIOR, prior_gain_std=0.05)
    assert prior_spread(p, prior) == ([0.125, 0.125, 0.125], 0.05)
    p = values(**POSTERIOR, prior_offset_std_g=0.3, prior_gain_std=0.05)
    assert prior_spread(p, prior) == (0.3, 0.05)


def test_given_spreads_without_posterior_sd_and_none_without_either():
    assert prior_spread(values(prior_offset_std_g=0.2), ZSTAR.prior) == (0.2, None)
    assert prior_spread(values(prior_gain_std=0.04), ZSTAR.prior) == (None, 0.04)
    assert prior_spread(values(), ZSTAR.prior) == (None, None)
    bare = CalibrationMap([0.0] * 3, [1.0] * 3, info=None)
    assert prior_spread(values(), bare) == (None, None)


def test_spread_floors_are_a_tenth_of_a_milli_g_and_a_thousandth_of_a_percent():
    assert (MIN_OFFSET_SD_G, MIN_GAIN_SD) == (1e-4, 1e-5)
    prior = CalibrationMap([128.0] * 3, [16.0] * 3,
                           info={'offset_sd_g': [0.0, 5e-5, 2e-4], 'gain_sd': [0, 1e-6, 3e-5]})
    offset, gain = prior_spread(values(), prior)
    assert offset == [1e-4, 1e-4, 2e-4] and gain == [1e-5, 1e-5, 3e-5]


def test_a_saved_posterior_with_integer_sd_gives_float_spreads():
    info = {'offset_sd_g': [1, 2, 3], 'gain_sd': [1, 0, 2]}
    prior = CalibrationMap([128.0] * 3, [16.0] * 3, info=info)
    offset, gain = prior_spread(values(), prior)
    assert offset == [1.0, 2.0, 3.0] and gain == [1.0, 1e-5, 2.0]
    assert all(type(v) is float for v in offset + gain)


# -- the start-up log line ---------------------------------------------------------------
def test_prior_text_of_the_nominal_prior_names_source_method_map_and_spread():
    cfg = PipelineConfig(window_size=40, offset_std_g=0.05, gain_std=0.02)
    prior = CalibrationMap([128.0] * 3, [16.0, 16.0, 32.0], method='nominal')
    assert prior_text(prior, 'nominal', cfg) == (
        'prior from nominal (nominal): offset [128, 128, 128], sensitivity [16, 16, 32]; '
        'learners start with offset sd 0.05 g, gain sd 0.02')


def test_prior_text_without_a_spread_says_whose_the_learners_take():
    prior = CalibrationMap([128.0] * 3, [16.0, 16.0, 32.0], method='nominal')
    text = prior_text(prior, 'nominal', PipelineConfig(window_size=40))
    assert text.endswith("learners start with offset sd the nominal prior's own, gain sd "
                         "the nominal prior's own") and 'None' not in text
    half = prior_text(prior, 'factory', PipelineConfig(window_size=40, gain_std=0.02))
    assert half.endswith("offset sd the factory prior's own, gain sd 0.02")


def test_prior_text_of_a_params_prior_with_posterior_sd():
    p = values(**POSTERIOR, prior_method='gravity')
    prior, source = prior_from_params(p, ZSTAR)
    cfg = PipelineConfig(window_size=40, offset_std_g=0.125, gain_std=0.03125)
    assert prior_text(prior, source, cfg) == (
        'prior from params (gravity): offset [120, 130, 125], sensitivity [16, -32, 64]; '
        'its posterior sd from the params file: offset [0.125, 0.125, 0.125] g, gain '
        '[0.03125, 0.03125, 0.00390625]; learners start with offset sd 0.125 g, gain sd '
        '0.03125')


# -- the driver's factory calibration ------------------------------------------------------
def test_factory_map_is_offsets_then_sensitivities():
    factory = factory_map((126.0, 130.0, 124.0, 23.0, 22.0, 24.0), ZSTAR.prior)
    assert factory.method == 'factory'
    assert factory.offset.tolist() == [126.0, 130.0, 124.0]
    assert factory.sensitivity.tolist() == [23.0, 22.0, 24.0]
    with pytest.raises(ValueError, match='expected 6 values, got 7'):
        factory_map([23.0] * 7, ZSTAR.prior)


def test_an_implausible_factory_map_is_refused_naming_the_topic():
    with pytest.raises(ImplausibleCalibration,
                       match='^implausible accel/factory_calibration: x sensitivity 1e-300'):
        factory_map([128.0] * 3 + [1e-300] * 3, ZSTAR.prior)
    with pytest.raises(ImplausibleCalibration,
                       match=r'^implausible accel/factory_calibration: y offset 1e\+06 is '
                             r'more than 6 g'):
        factory_map([128.0, 1e6, 128.0] + [23.0] * 3, ZSTAR.prior)


def test_same_map_ignores_method_and_info():
    a = CalibrationMap([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], method='factory', info={'k': 1})
    assert same_map(a, CalibrationMap(np.array([1, 2, 3]), [4, 5, 6], method='x'))
    assert not same_map(a, a.replace(offset=[1.0, 2.0, 3.25]))
    assert not same_map(a, a.replace(sensitivity=[4.0, 5.25, 6.0]))


# -- the driver's map at runtime (moved out of the node, issue 30) -----------------------
FACTORY = CalibrationMap([126.0, 130.0, 124.0], [23.0, 22.0, 24.0])


def test_a_prior_from_parameters_stays_whatever_the_drivers_map():
    prior = CalibrationMap([120.0] * 3, [20.0] * 3)
    assert factory_refusal(FACTORY, prior, 'params', 'counts') == FACTORY_KEEP_PARAMS
    assert factory_refusal(prior, prior, 'params', 'counts') == FACTORY_KEEP_PARAMS
    assert factory_refusal(FACTORY, prior, 'params', 'g') == FACTORY_KEEP_PARAMS   # params first


def test_the_drivers_map_in_counts_is_refused_for_an_input_in_other_units():
    prior = ZSTAR.prior
    for units in ('g', 'm/s^2'):
        assert factory_refusal(FACTORY, prior, 'nominal', units) == FACTORY_WRONG_UNITS
        assert factory_refusal(FACTORY, prior, 'factory', units) == FACTORY_WRONG_UNITS


def test_the_drivers_map_replaces_the_profiles_prior_and_a_different_factory_one():
    assert factory_refusal(FACTORY, ZSTAR.prior, 'nominal', 'counts') is None
    assert factory_refusal(FACTORY, ZSTAR.prior, 'profile', 'counts') is None
    old = CalibrationMap([126.0, 130.0, 124.0], [23.0, 22.0, 25.0])
    assert factory_refusal(FACTORY, old, 'factory', 'counts') is None
    # the same numbers as the profile's prior, from the profile: still taken (source)
    assert factory_refusal(ZSTAR.prior, ZSTAR.prior, 'nominal', 'counts') is None


def test_the_same_drivers_map_again_changes_nothing():
    again = CalibrationMap([126.0, 130.0, 124.0], [23.0, 22.0, 24.0], method='factory')
    assert factory_refusal(again, FACTORY, 'factory', 'counts') == FACTORY_SAME


def _pipe(prior=None):
    return StreamingPipeline(PipelineConfig(window_size=10), prior or ZSTAR.prior)


def test_with_prior_before_any_sample_is_a_fresh_pipeline_under_the_new_prior():
    old = _pipe()
    new = with_prior(old, FACTORY)
    assert new is not old and new.prior is FACTORY and new.config == old.config
    assert new.detector.samples_seen == 0
    assert same_map(new.calibration, FACTORY)
    assert new.get_state() == _pipe(FACTORY).get_state()


def test_with_prior_keeps_what_was_learned():
    old = _pipe()
    for i in range(25):
        old.process_xyz(128.0 + i % 3, 128.0, 151.0)
    new = with_prior(old, FACTORY)
    assert new.prior is FACTORY and new.detector.samples_seen == 25
    state, kept = old.get_state(), new.get_state()
    assert kept['samples'] == state['samples'] == 25 and kept['windows'] == state['windows'] == 2
    assert kept['detector'] == state['detector']
