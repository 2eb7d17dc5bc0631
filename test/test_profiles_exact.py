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


# -- every field by value, every refusal by its whole message (make mutate's survivors) --

def test_to_dict_is_every_field_by_name_and_value():
    p = parse_profile('t', _entry(integer_input=True))
    assert p.to_dict() == {
        'name': 't', 'units': 'g', 'prior': p.prior.to_dict(),
        'offset_std_g': [0.05, 0.05, 0.05], 'gain_std': [0.01, 0.02, 0.03],
        'input_min': -8.0, 'input_max': 8.0, 'integer_input': True, 'noise_g': 0.002,
        'rate_hz': 100.0}
    assert p.to_dict()['prior']['offset'] == [0.01, -0.02, 0.0]


def test_pipeline_fields_are_plain_python_values():
    p = parse_profile('t', _entry(integer_input=True, offset_std_g=[0.1, 0.2, 0.3],
                                  gain_std=0.02))
    got = p.pipeline_fields()
    assert got == {'integer_input': True, 'input_min': -8.0, 'input_max': 8.0,
                   'offset_std_g': (0.1, 0.2, 0.3), 'gain_std': 0.02}
    assert [type(got[k]) for k in ('integer_input', 'input_min', 'input_max', 'gain_std')] \
        == [bool, float, float, float]
    assert all(type(v) is float for v in got['offset_std_g'])


def test_in_units_keeps_the_priors_method_and_info():
    p = parse_profile('t', _entry())
    prior = CalibrationMap([0.1, 0.2, 0.3], [1.0, 1.1, 1.2], method='params',
                           info={'from': 'test'})
    si = p.with_prior(prior).in_units('m/s^2')
    assert si.prior.method == 'params' and si.prior.info == {'from': 'test'}
    assert si.prior.info is not prior.info
    np.testing.assert_array_equal(si.prior.offset, np.array([0.1, 0.2, 0.3]) * STANDARD_GRAVITY)
    np.testing.assert_array_equal(si.prior.sensitivity,
                                  np.array([1.0, 1.1, 1.2]) * STANDARD_GRAVITY)
    assert (si.input_min, si.input_max) == (-8 * STANDARD_GRAVITY, 8 * STANDARD_GRAVITY)
    assert si.noise_g == p.noise_g and si.rate_hz == p.rate_hz and si.name == 't'


def test_with_prior_refusals_name_the_field_and_the_profile():
    p = parse_profile('t', _entry())
    prior = CalibrationMap([0.0] * 3, [1.0] * 3)
    with pytest.raises(ProfileError) as exc:
        p.with_prior(prior, offset_std_g=[0.1, -0.1, 0.1])
    assert str(exc.value) == "profile 't': offset_std_g must be > 0, got [0.1, -0.1, 0.1]"
    with pytest.raises(ProfileError) as exc:
        p.with_prior(prior, offset_std_g=[0.1, 0.1])
    assert str(exc.value) == ("profile 't': offset_std_g must be one finite number or three, "
                              "got [0.1, 0.1]")
    with pytest.raises(ProfileError) as exc:
        p.with_prior(prior, gain_std=0.0)
    assert str(exc.value) == "profile 't': gain_std must be > 0, got [0.0, 0.0, 0.0]"
    with pytest.raises(ProfileError) as exc:
        p.with_prior(prior, gain_std='x')
    assert str(exc.value).startswith("profile 't': could not convert string to float")
    assert p.with_prior(prior, offset_std_g='source').offset_std_g is None


def test_default_profile_per_unit_by_name():
    assert [get_profile('', u).name for u in ('counts', 'g', 'm/s^2')] == \
        ['mma7260q_4g', 'generic_mems', 'generic_mems']
    assert get_profile('generic_mems', 'm/s^2').units == 'm/s^2'
    with pytest.raises(ProfileError) as exc:
        get_profile('', 'volts')
    assert str(exc.value) == "input_units must be one of counts, g, m/s^2, got 'volts'"
    with pytest.raises(ProfileError) as exc:
        get_profile('generic_mems', 'mg')
    assert str(exc.value) == "input_units must be one of counts, g, m/s^2, got 'mg'"


def test_unknown_profile_lists_the_known_ones(tmp_path):
    with pytest.raises(ProfileError) as exc:
        get_profile('nope', 'counts')
    known = ', '.join(sorted(load_profiles()))
    assert str(exc.value) == f"no sensor profile 'nope'; known: {known}"


@pytest.mark.parametrize('key', ['units', 'prior', 'offset_std_g', 'gain_std', 'input_min',
                                 'input_max', 'integer_input'])
def test_each_required_key_is_named_when_missing(key):
    with pytest.raises(ProfileError) as exc:
        parse_profile('t', _entry(**{key: KeyError}), 'f.yaml')
    assert str(exc.value) == f"f.yaml: profile 't' lacks {key}"
    with pytest.raises(ProfileError) as exc:
        parse_profile('t', {'units': 'g'}, 'f.yaml')
    assert str(exc.value) == ("f.yaml: profile 't' lacks prior, offset_std_g, gain_std, "
                              "input_min, input_max, integer_input")


@pytest.mark.parametrize('changes,message', [
    (dict(units='volts'), "units must be one of counts, g, m/s^2, got 'volts'"),
    (dict(input_min=-float('inf')), 'need input_min < input_max, got -inf, 8.0'),
    (dict(input_min=float('nan')), 'need input_min < input_max, got nan, 8.0'),
    (dict(input_min=9), 'need input_min < input_max, got 9.0, 8.0'),
    (dict(rate_hz=float('inf')), 'need rate_hz > 0 and noise_g >= 0'),
    (dict(rate_hz=-1), 'need rate_hz > 0 and noise_g >= 0'),
    (dict(noise_g=float('inf')), 'need rate_hz > 0 and noise_g >= 0'),
    (dict(integer_input='yes'), 'integer_input must be true or false'),
    (dict(noise_g='x'), "could not convert string to float: 'x'"),
    (dict(rate_hz=None), 'float() argument must be a string or a real number, not '
                         "'NoneType'"),
    (dict(prior={'offset': 0}), "'sensitivity'"),
])
def test_refusals_of_parse_profile_by_their_whole_message(changes, message):
    with pytest.raises((ProfileError, KeyError)) as exc:
        parse_profile('t', _entry(**changes), 'f.yaml')
    if exc.type is KeyError:     # a prior without sensitivity: named by the key
        assert str(exc.value) == message
    else:
        assert str(exc.value) == f"f.yaml: profile 't': {message}"


def test_edges_parse_profile_accepts():
    p = parse_profile('t', _entry(noise_g=0.0, input_min=-1e-9, input_max=0.0))
    assert p.noise_g == 0.0 and (p.input_min, p.input_max) == (-1e-9, 0.0)
    p = parse_profile('t', _entry(rate_hz=1e-6, integer_input=True))
    assert p.rate_hz == 1e-6 and p.integer_input is True
    p = parse_profile('t', _entry(prior={'offset': [1, 2, 3], 'sensitivity': [4, 5, 6]},
                                  offset_std_g=0.5, gain_std=[1e-9, 2, 3]))
    np.testing.assert_array_equal(p.prior.offset, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(p.prior.sensitivity, [4.0, 5.0, 6.0])
    assert p.offset_std_g == (0.5, 0.5, 0.5) and p.gain_std == (1e-9, 2.0, 3.0)
    assert all(type(v) is float for v in p.offset_std_g + p.gain_std)
    assert parse_profile('t', _entry(description=3, source=None)).description == '3'
    assert parse_profile('t', _entry(source=None)).source == 'None'
    assert parse_profile(7, _entry()).name == 7


def test_the_datasheet_prior_is_the_nominal_zero_and_sensitivity():
    entry = dict(units='counts', input_min=0, input_max=255, integer_input=True)
    p = parse_profile('ds', _entry(prior={'datasheet': 'mma7260q'}, **entry))
    np.testing.assert_array_equal(p.prior.offset, [128.0] * 3)
    np.testing.assert_array_equal(p.prior.sensitivity, [nominal_counts_per_g(4.0)] * 3)
    assert p.prior.offset.shape == (3,) and p.prior.method == 'nominal'
    p = parse_profile('ds', _entry(prior={'datasheet': 'mma7260q', 'g_range': '6'}, **entry))
    np.testing.assert_array_equal(p.prior.sensitivity, [nominal_counts_per_g(6.0)] * 3)
    for prior in ({'datasheet': 'other'}, {'datasheet': 'MMA7260Q'}):
        with pytest.raises(ProfileError) as exc:
            parse_profile('ds', _entry(prior=prior, **entry))
        assert str(exc.value) == ("profile: profile 'ds': the only datasheet prior is "
                                  "'mma7260q', in counts")
    with pytest.raises(ProfileError) as exc:
        parse_profile('ds', _entry(prior={'offset': [0, 0], 'sensitivity': 1}))
    assert str(exc.value) == ("profile: profile 'ds': prior offset must be one finite number "
                              "or three, got [0, 0]")
    with pytest.raises(ProfileError) as exc:
        parse_profile('ds', _entry(prior={'offset': 0, 'sensitivity': [1, float('nan'), 1]}))
    assert str(exc.value) == ("profile: profile 'ds': prior sensitivity must be one finite "
                              "number or three, got [1, nan, 1]")
    with pytest.raises(ProfileError) as exc:
        parse_profile('ds', _entry(prior='x'))
    assert str(exc.value) == ("profile: profile 'ds': prior must be a mapping (offset and "
                              "sensitivity, or datasheet)")


def test_spreads_of_two_by_two_and_nested_vectors_are_refused():
    with pytest.raises(ProfileError) as exc:
        parse_profile('t', _entry(gain_std=[[0.1, 0.1], [0.1, 0.1]]))
    assert 'gain_std must be one finite number or three' in str(exc.value)
    assert parse_profile('t', _entry(gain_std=[[0.1, 0.2, 0.3]])).gain_std == (0.1, 0.2, 0.3)
    with pytest.raises(ProfileError) as exc:
        parse_profile('t', _entry(gain_std=[0.1, float('inf'), 0.1]))
    assert str(exc.value) == ("profile 't': gain_std must be one finite number or three, got "
                              "[0.1, inf, 0.1]")


def test_sensors_file_refusals_by_their_whole_message(tmp_path):
    import yaml
    path = tmp_path / 'mine.yaml'
    with pytest.raises(ProfileError) as exc:
        load_profiles(tmp_path / 'absent.yaml')
    assert str(exc.value) == (f"cannot read sensors file {tmp_path / 'absent.yaml'}: "
                              "No such file or directory")
    bad = 'profiles:\n  a: [1\n  b: 2\n'
    path.write_text(bad)
    try:
        yaml.safe_load(bad)
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0]
    with pytest.raises(ProfileError) as exc:
        load_profiles(path)
    assert str(exc.value) == f'sensors file {path} is not valid YAML: {first}'
    path.write_text('profiles: {a: 1}\n')
    with pytest.raises(ProfileError) as exc:
        load_profiles(path)
    assert str(exc.value) == f"{path}: profile 'a' must be a mapping"
    path.write_text('other: 1\n')
    with pytest.raises(ProfileError) as exc:
        load_profiles(path)
    assert str(exc.value) == f'sensors file {path} must have a "profiles:" mapping'
    path.write_text('profiles:\n  7:\n    units: g\n')
    with pytest.raises(ProfileError) as exc:
        load_profiles(path)
    assert str(exc.value).startswith(f"{path}: profile '7' lacks prior")


def test_an_empty_user_file_name_reads_the_bundled_file_only():
    assert load_profiles('') == load_profiles(None) == load_profiles()


def test_the_bundled_file_is_found_in_the_share_dirs_else_in_the_clone(tmp_path, monkeypatch):
    import pathlib
    import accel_selfcal.profiles as profiles
    import accel_selfcal.resources as resources
    clone = pathlib.Path(profiles.__file__).resolve().parents[1] / 'config' / 'sensors.yaml'
    empty, share = tmp_path / 'empty', tmp_path / 'share'
    (share / 'config').mkdir(parents=True)
    (empty / 'config').mkdir(parents=True)
    (empty / 'config' / 'other.yaml').write_text('x')
    (share / 'config' / 'sensors.yaml').write_text(clone.read_text())
    monkeypatch.setattr(resources, 'share_candidates', lambda: [empty, share])
    assert profiles.bundled_sensors_file() == share / 'config' / 'sensors.yaml'
    monkeypatch.setattr(resources, 'share_candidates', lambda: [empty])
    assert profiles.bundled_sensors_file() == clone
    assert clone.is_file()


def test_get_profile_without_arguments_is_the_counts_default():
    p = get_profile()
    assert (p.name, p.units) == ('mma7260q_4g', 'counts')
    assert get_profile(units='g').name == 'generic_mems'


def test_spread_refusals_of_a_parsed_entry_name_the_profile():
    for key in ('offset_std_g', 'gain_std'):
        with pytest.raises(ProfileError) as exc:
            parse_profile('t', _entry(**{key: [0.1, 0.0, 0.1]}))
        assert str(exc.value) == f"profile 't': {key} must be > 0, got [0.1, 0.0, 0.1]"


def test_description_and_source_are_folded_to_single_spaces():
    p = parse_profile('t', _entry(description='one\n  two', source=' a\tb  c '))
    assert (p.description, p.source) == ('one two', 'a b c')


def _loaders_used(monkeypatch):
    import yaml
    used, real = [], yaml.load

    def spy(text, Loader):   # noqa: N803 - PyYAML's own keyword
        used.append(Loader)
        return real(text, Loader=Loader)
    monkeypatch.setattr(yaml, 'load', spy)
    return used


def test_sensors_files_are_read_by_libyamls_safe_loader_where_pyyaml_has_it(
        tmp_path, monkeypatch):
    import yaml
    path = tmp_path / 'mine.yaml'
    plain = load_profiles()
    used = _loaders_used(monkeypatch)
    assert load_profiles() == plain
    want = yaml.CSafeLoader if yaml.__with_libyaml__ else yaml.SafeLoader
    assert used == [want]
    path.write_text('profiles: !!python/object/apply:os.getpid []\n')   # safe: no objects
    with pytest.raises(ProfileError, match='is not valid YAML: could not determine a '
                                           'constructor'):
        load_profiles(path)
    assert used == [want] * 3


def test_without_libyaml_the_pure_python_safe_loader_reads_the_same_profiles(monkeypatch):
    import yaml
    plain = load_profiles()
    monkeypatch.delattr(yaml, 'CSafeLoader', raising=False)
    used = _loaders_used(monkeypatch)
    assert load_profiles() == plain and used == [yaml.SafeLoader]
