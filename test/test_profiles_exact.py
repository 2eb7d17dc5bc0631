"""profiles.py by value: a user's sensors file over the bundled one, unit conversion of a
profile, the spreads handed to the pipeline, and each malformed entry refused by name
(from make mutate's survivors)."""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.units import nominal_counts_per_g, STANDARD_GRAVITY
from accel_selfcal.profiles import (get_profile, load_profiles, parse_profile, ProfileError,
                                    SensorProfile)

ENTRY = {'units': 'g', 'prior': {'offset': [0.01, -0.02, 0.0], 'sensitivity': 1.0},
         'offset_std_g': [0.05, 0.05, 0.05], 'gain_std': [0.01, 0.02, 0.03],
         'input_min': -8, 'input_max': 8, 'integer_input': False, 'noise_g': 0.002,
         'rate_hz': 100, 'description': '  a   test\n sensor ', 'source': 'here'}


def _entry(**changes):
    out = dict(ENTRY)
    out.update(changes)
    return {k: v for k, v in out.items() if v is not KeyError}


def test_a_parsed_profile_keeps_every_field():
    p = parse_profile('t', _entry())
    assert (p.name, p.units, p.input_min, p.input_max, p.integer_input) == \
        ('t', 'g', -8.0, 8.0, False)
    assert (p.noise_g, p.rate_hz, p.description, p.source) == (0.002, 100.0, 'a test sensor',
                                                               'here')
    np.testing.assert_array_equal(p.prior.offset, [0.01, -0.02, 0.0])
    np.testing.assert_array_equal(p.prior.sensitivity, [1.0, 1.0, 1.0])
    assert p.prior.method == 'profile'
    assert p.offset_std_g == (0.05, 0.05, 0.05) and p.gain_std == (0.01, 0.02, 0.03)
    d = parse_profile('t', _entry(noise_g=KeyError, rate_hz=KeyError, description=KeyError,
                                  source=KeyError))
    assert (d.noise_g, d.rate_hz, d.description, d.source) == (0.0, 20.0, '', '')
    assert parse_profile('t', _entry(offset_std_g='source')).offset_std_g is None


def test_pipeline_fields_give_one_number_when_the_axes_agree():
    p = parse_profile('t', _entry())
    assert p.pipeline_fields() == {'integer_input': False, 'input_min': -8.0,
                                   'input_max': 8.0, 'offset_std_g': 0.05,
                                   'gain_std': (0.01, 0.02, 0.03)}
    q = parse_profile('t', _entry(offset_std_g='source', gain_std=0.04))
    assert q.pipeline_fields()['offset_std_g'] is None
    assert q.pipeline_fields()['gain_std'] == 0.04


def test_in_units_converts_g_and_m_s2_exactly_and_refuses_counts():
    p = parse_profile('t', _entry())
    assert p.in_units('g') is p
    si = p.in_units('m/s^2')
    np.testing.assert_allclose(si.prior.offset, np.array([0.01, -0.02, 0.0]) * STANDARD_GRAVITY)
    np.testing.assert_allclose(si.prior.sensitivity, STANDARD_GRAVITY)
    assert (si.input_min, si.input_max) == (-8 * STANDARD_GRAVITY, 8 * STANDARD_GRAVITY)
    assert si.offset_std_g == p.offset_std_g and si.units == 'm/s^2'
    assert si.prior.method == 'profile'
    back = si.in_units('g')
    np.testing.assert_allclose(back.prior.offset, p.prior.offset, rtol=1e-15)
    assert back.input_max == pytest.approx(8.0, rel=1e-15)
    with pytest.raises(ProfileError, match='cannot serve input in counts'):
        p.in_units('counts')
    with pytest.raises(ProfileError, match='input_units must be one of'):
        p.in_units('mg')
    counts = get_profile('', 'counts')
    with pytest.raises(ProfileError, match="is in counts; it cannot serve input in g"):
        counts.in_units('g')


def test_defaults_per_unit_and_the_datasheet_prior():
    c = get_profile('', 'counts')
    assert c.name == 'mma7260q_4g' and c.units == 'counts' and c.integer_input
    np.testing.assert_allclose(c.prior.sensitivity, nominal_counts_per_g(4.0))
    np.testing.assert_allclose(c.prior.offset, 128.0)
    assert get_profile('', 'g').name == 'generic_mems'
    assert get_profile('', 'm/s^2').units == 'm/s^2'
    p = parse_profile('ds', _entry(units='counts', prior={'datasheet': 'mma7260q',
                                                          'g_range': 1.5},
                                   input_min=0, input_max=255, integer_input=True))
    np.testing.assert_allclose(p.prior.sensitivity, nominal_counts_per_g(1.5))
    assert p.prior.method == 'nominal'
    p = parse_profile('ds', _entry(units='counts', prior={'datasheet': 'mma7260q'},
                                   input_min=0, input_max=255, integer_input=True))
    np.testing.assert_allclose(p.prior.sensitivity, nominal_counts_per_g(4.0))
    with pytest.raises(ProfileError, match="unknown|no sensor profile 'nope'"):
        get_profile('nope', 'counts')
    with pytest.raises(ProfileError, match='input_units must be one of'):
        get_profile('', 'volts')


def test_a_users_sensors_file_adds_and_replaces_profiles(tmp_path, monkeypatch):
    bundled = load_profiles()
    path = tmp_path / 'mine.yaml'
    path.write_text('profiles:\n'
                    '  generic_mems:\n'
                    '    units: g\n    prior: {offset: 0.5, sensitivity: 2.0}\n'
                    '    offset_std_g: 0.1\n    gain_std: 0.2\n'
                    '    input_min: -2\n    input_max: 2\n    integer_input: false\n'
                    '  extra:\n'
                    '    units: m/s^2\n    prior: {offset: [0, 0, 0], sensitivity: 9.8}\n'
                    '    offset_std_g: source\n    gain_std: source\n'
                    '    input_min: -20\n    input_max: 20\n    integer_input: false\n')
    mine = load_profiles(path)
    assert set(mine) == set(bundled) | {'extra'}
    assert mine['generic_mems'].input_max == 2.0        # the user's replaces the bundled
    assert mine['mma7260q_4g'] == bundled['mma7260q_4g']
    np.testing.assert_array_equal(get_profile('', 'g', path).prior.offset, [0.5] * 3)
    monkeypatch.setenv('HOME', str(tmp_path))
    assert 'extra' in load_profiles('~/mine.yaml')
    for text, match in (('[1]', 'must have a "profiles:" mapping'),
                        ('profiles: 3', 'must have a "profiles:" mapping'),
                        ('profiles: {a: [1]}', "profile 'a' must be a mapping"),
                        (':\n  - :', 'not valid YAML')):
        path.write_text(text)
        with pytest.raises(ProfileError, match=match):
            load_profiles(path)
    with pytest.raises(ProfileError, match='cannot read sensors file'):
        load_profiles(tmp_path / 'absent.yaml')


@pytest.mark.parametrize('changes,match', [
    (dict(units='volts'), 'units must be one of'),
    (dict(input_min=KeyError), 'lacks input_min'),
    (dict(input_min=8, input_max=8), 'need input_min < input_max'),
    (dict(input_max=float('inf')), 'need input_min < input_max'),
    (dict(input_min='x'), "profile 't'"),
    (dict(integer_input=1), 'integer_input must be true or false'),
    (dict(rate_hz=0), 'need rate_hz > 0'),
    (dict(noise_g=-0.1), 'noise_g >= 0'),
    (dict(noise_g=float('nan')), 'noise_g >= 0'),
    (dict(offset_std_g=[0.1, 0.0, 0.1]), 'offset_std_g must be > 0'),
    (dict(gain_std=[0.1, 0.1]), 'one finite number or three'),
    (dict(gain_std=float('nan')), 'one finite number or three'),
    (dict(prior=[1, 2]), 'prior must be a mapping'),
    (dict(prior={'datasheet': 'other'}), "the only datasheet prior is 'mma7260q'"),
    (dict(prior={'datasheet': 'mma7260q'}), 'in counts'),
    (dict(prior={'offset': [0, 0], 'sensitivity': 1}), 'prior offset must be one'),
])
def test_malformed_entries_are_refused_by_name(changes, match):
    with pytest.raises(ProfileError, match=match):
        parse_profile('t', _entry(**changes))


def test_with_prior_replaces_only_what_is_given():
    p = parse_profile('t', _entry())
    prior = CalibrationMap([0.1] * 3, [1.1] * 3, method='params')
    q = p.with_prior(prior)
    assert q.prior is prior and q.offset_std_g == p.offset_std_g and q.gain_std == p.gain_std
    q = p.with_prior(prior, offset_std_g=0.3)
    assert q.offset_std_g == (0.3, 0.3, 0.3) and q.gain_std == p.gain_std
    q = p.with_prior(prior, gain_std=[0.1, 0.2, 0.3])
    assert q.gain_std == (0.1, 0.2, 0.3) and q.offset_std_g == p.offset_std_g
    with pytest.raises(ProfileError, match='must be > 0'):
        p.with_prior(prior, gain_std=-1.0)
    d = p.to_dict()
    assert d['offset_std_g'] == [0.05] * 3 and d['gain_std'] == [0.01, 0.02, 0.03]
    assert d['name'] == 't' and d['input_min'] == -8.0 and d['noise_g'] == 0.002
    assert isinstance(p, SensorProfile)
    none = parse_profile('t', _entry(offset_std_g='source', gain_std='source')).to_dict()
    assert none['offset_std_g'] is None and none['gain_std'] is None
