"""core/units.py pinned by value: g-select codes, counts per g, unit sizes, window bounds.

Each g-select code and its tolerance, the datasheet counts per g, the physical units' size
in g and the detector window's bounds and refusals: what test_profiles.py reached only
through spun nodes (minutes per mutmut run).
"""
import math

import pytest

from accel_selfcal.core.units import (ADC_COUNTS, g_range_code, nominal_counts_per_g,
                                      STANDARD_GRAVITY, units_per_g, window_samples)


@pytest.mark.parametrize('g_range,code', [(1.5, 0), (2.0, 1), (4.0, 2), (6.0, 3),
                                          (2, 1), (6, 3), (4.0 + 1e-10, 2), (1.5 - 1e-10, 0)])
def test_g_range_code_of_each_datasheet_range(g_range, code):
    got = g_range_code(g_range)
    assert got == code and type(got) is int


@pytest.mark.parametrize('g_range', [4.0 + 1e-8, 1.5 - 1e-8, 3.0, 1.0, 0.0, -4.0, 8.0])
def test_g_range_code_refuses_a_range_not_on_the_datasheet(g_range):
    with pytest.raises(ValueError) as err:
        g_range_code(g_range)
    assert str(err.value) == f'g_range must be one of 1.5, 2, 4, 6, not {g_range!r}'


@pytest.mark.parametrize('g_range,volts_per_g', [(1.5, 0.800), (2.0, 0.600), (4.0, 0.300),
                                                 (6.0, 0.200)])
def test_nominal_counts_per_g_is_the_sensitivity_over_one_count_in_volts(g_range, volts_per_g):
    got = nominal_counts_per_g(g_range)
    assert got == pytest.approx(volts_per_g * ADC_COUNTS / 3.3, rel=1e-14)
    assert ADC_COUNTS == 256


def test_nominal_counts_per_g_defaults_to_the_papers_4_g_range():
    assert nominal_counts_per_g() == nominal_counts_per_g(4.0)
    assert nominal_counts_per_g() == pytest.approx(0.3 * 256 / 3.3, rel=1e-14)   # 23.27


def test_units_per_g_of_the_physical_units():
    assert units_per_g('g') == 1.0 and type(units_per_g('g')) is float
    assert units_per_g('m/s^2') == 9.80665 == STANDARD_GRAVITY


@pytest.mark.parametrize('units', ['counts', 'G', 'm/s2', '', None])
def test_units_per_g_refuses_counts_and_unknown_units(units):
    with pytest.raises(ValueError) as err:
        units_per_g(units)
    assert str(err.value) == f"units_per_g needs 'g' or 'm/s^2', got {units!r}"


@pytest.mark.parametrize('seconds,rate,n', [
    (2.0, 20.0, 40), (2.0, 100.0, 200), (2.0, 1000.0, 2000),
    (0.5, 20.0, 10),            # under a second
    (10.0, 0.5, 5),             # under one sample a second
    (1.5, 2.0, 3), (1.0, 2.0, 2), (0.01, 1.0, 2), (1e-9, 1e-9, 2),   # at least 2
    (1.25, 2.0, 2),             # 2.5 rounds half to even
    (1.75, 2.0, 4),             # 3.5 rounds half to even
    (100.0, 1000.0, 100000), (100.001, 1000.0, 100000), (1e5, 1e6, 100000),   # at most
    (99.999, 1000.0, 99999),
    (2, 20, 40)])
def test_window_samples_rounds_seconds_times_rate_between_2_and_100000(seconds, rate, n):
    got = window_samples(seconds, rate)
    assert got == n and type(got) is int


@pytest.mark.parametrize('seconds,rate', [(1e6, 1e6), (1e12, 1.0), (1.0, 1e12),
                                          (3600.0, 1e9), (1e154, 1e154)])
def test_window_samples_of_any_finite_span_is_at_most_the_cap(seconds, rate):
    """An hour of stamps 1 ns apart (a rate probe's 1 GHz) is a window, not an error."""
    got = window_samples(seconds, rate)
    assert got == 100000 and type(got) is int


@pytest.mark.parametrize('seconds,rate', [(0.0, 20.0), (0, 20), (-1.0, 20.0), (2.0, 0.0),
                                          (2.0, -5.0), (math.nan, 20.0), (2.0, math.nan),
                                          (1e155, 1e155), (math.inf, 20.0), (2.0, math.inf)])
def test_window_samples_refuses_a_window_or_rate_not_positive_or_not_finite(seconds, rate):
    with pytest.raises(ValueError) as err:
        window_samples(seconds, rate)
    assert str(err.value) == (f'need window_seconds > 0 and rate_hz > 0, got {seconds!r}, '
                              f'{rate!r}')


def test_window_samples_just_under_the_sample_cap_is_taken():
    assert window_samples(1e6, 1e6 * (1 - 1e-12)) == 100000
