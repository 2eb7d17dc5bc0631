"""calibrator_params by value: every spec, the config the values give, runtime set requests.

No node: the specs are read as data, pipeline_config is given parameter values, and
tunable_changes / apply_changes a request. Pinned: each parameter's type, default, range,
choices and read-only flag (the contract docs/calibrator.md states), which defaults come
from PipelineConfig and which from the sensor profile (precedence: a set value over the
profile's over the core's), every parameter reaching its own PipelineConfig field, and
each refusal's result (successful False, its reason, nothing changed).
"""
import dataclasses
import pathlib

import pytest
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.parameter import Parameter

from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.units import STANDARD_GRAVITY
from accel_selfcal.profiles import get_profile
from accel_selfcal.ros import calibrator_params as cp, params
from accel_selfcal.ros.calibrator_params import (apply_changes, parameter_specs,
                                                 pipeline_config, profile_specs, TUNABLE,
                                                 tunable_changes)

T = Parameter.Type
ZSTAR = get_profile('', 'counts')

#: name: (type, default, (min, max) or None, choices, length, read_only, nonzero)
CONTRACT = {
    'input_units': (T.STRING, 'counts', None, ('counts', 'g', 'm/s^2'), None, True, False),
    'sensor_profile': (T.STRING, '', None, None, None, True, False),
    'sensors_file': (T.STRING, '', None, None, None, True, False),
    'window_size': (T.INTEGER, 0, (0, 100000), None, None, False, False),
    'window_seconds': (T.DOUBLE, 2.0, (0.01, 3600.0), None, None, True, False),
    'threshold': (T.DOUBLE, 1.2, (0.001, 100.0), None, None, False, False),
    'method': (T.STRING, 'gravity', None, ('gietzelt2008', 'gravity'), None, False, False),
    'statistic': (T.STRING, 'median', None, ('median', 'mean'), None, True, False),
    'output_units': (T.STRING, 'g', None, ('g', 'm/s^2'), None, True, False),
    'horizon_windows': (T.INTEGER, 0, (0, 10_000_000), None, None, True, False),
    'warmup_windows': (T.INTEGER, 30, (0, 10_000_000), None, None, True, False),
    'gravity_warmup_windows': (T.INTEGER, 0, (0, 10_000_000), None, None, True, False),
    'prior_offset': (T.DOUBLE_ARRAY, None, None, None, 3, True, False),
    'prior_sensitivity': (T.DOUBLE_ARRAY, None, None, None, 3, True, True),
    'prior_offset_sd': (T.DOUBLE_ARRAY, None, (0.0, 1e9), None, 3, True, False),
    'prior_sensitivity_sd': (T.DOUBLE_ARRAY, None, (0.0, 1e9), None, 3, True, False),
    'prior_method': (T.STRING, '', None, None, None, True, False),
    'prior_offset_std_g': (T.DOUBLE, 0.0, (0.0, 10.0), None, None, True, False),
    'prior_gain_std': (T.DOUBLE, 0.0, (0.0, 10.0), None, None, True, False),
    'prescale': (T.STRING, 'active', None, ('active', 'all'), None, True, False),
    'min_reference_g': (T.DOUBLE, 0.02, (0.0, 1.0), None, None, True, False),
    'integer_input': (T.BOOL, True, None, None, None, True, False),
    'input_min': (T.DOUBLE, 0.0, (-1e9, 1e9), None, None, True, False),
    'input_max': (T.DOUBLE, 255.0, (-1e9, 1e9), None, None, True, False),
    'expected_rate_hz': (T.DOUBLE, 20.0, (0.01, 100000.0), None, None, True, False),
    'gap_periods': (T.DOUBLE, 5.0, (1.5, 1e6), None, None, True, False),
    'frame_id': (T.STRING, '', None, None, None, True, False),
    'state_file': (T.STRING, '', None, None, None, True, False),
    'save_period_s': (T.DOUBLE, 60.0, (0.0, 86400.0), None, None, True, False),
    'active_per_sample': (T.BOOL, False, None, None, None, True, False),
    'input_qos_depth': (T.INTEGER, 200, (1, 100000), None, None, True, False),
}


def _row(spec):
    rng = None if spec.min_value is None else (spec.min_value, spec.max_value)
    return (spec.type, spec.default, rng, spec.choices, spec.length, spec.read_only,
            spec.nonzero)


def values(profile=ZSTAR, **over):
    p = {s.name: s.default for s in parameter_specs(profile)}
    p.update(over)
    return p


SPREAD = {'offset_std_g': 0.05, 'gain_std': 0.02}


# -- the specs -------------------------------------------------------------------------
def test_every_spec_is_the_contracts_in_its_order():
    specs = parameter_specs()
    assert [s.name for s in specs] == list(CONTRACT)
    for spec in specs:
        assert _row(spec) == CONTRACT[spec.name], spec.name
        assert type(spec.default) is type(CONTRACT[spec.name][1]), spec.name


def test_profile_specs_are_the_first_three_and_read_only():
    first = profile_specs()
    assert [s.name for s in first] == ['input_units', 'sensor_profile', 'sensors_file']
    assert [_row(s) for s in first] == [CONTRACT[s.name] for s in first]
    assert parameter_specs()[:3] == first


def test_every_spec_describes_itself_in_one_line_for_ros2_param_describe():
    for spec in parameter_specs():
        desc = spec.descriptor()
        assert isinstance(desc, ParameterDescriptor)
        assert isinstance(spec.description, str) and len(spec.description) > 20, spec.name
        assert '\n' not in spec.description and desc.description == spec.description
        assert desc.read_only == spec.read_only and desc.type == spec.type.value


DOC = pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'calibrator.md'


def test_docs_reference_table_is_the_specs_name_for_name_and_word_for_word():
    # what `ros2 param describe` and `calibrator --help` show: the docs cannot drift from it
    table = params.spec_table(parameter_specs())
    text = DOC.read_text(encoding='utf-8')
    assert table in text, ('docs/calibrator.md: the reference table differs from the specs; '
                           'regenerate it with params.spec_table(parameter_specs())')
    rows = table.splitlines()[2:]
    assert len(rows) == len(CONTRACT) and all(f'| `{n}` |' in text for n in CONTRACT)


def test_only_the_tunables_are_runtime_and_each_has_its_setter():
    assert TUNABLE == {'window_size': 'set_window_size', 'threshold': 'set_threshold',
                       'method': 'set_method'}
    runtime = [s.name for s in parameter_specs() if not s.read_only]
    assert runtime == ['window_size', 'threshold', 'method']
    for setter in TUNABLE.values():
        assert callable(getattr(StreamingPipeline, setter))


@pytest.mark.parametrize('units, integer, lo, hi, rate', [
    ('counts', True, 0.0, 255.0, 20.0),
    ('g', False, -16.0, 16.0, 100.0),
    ('m/s^2', False, -16 * STANDARD_GRAVITY, 16 * STANDARD_GRAVITY, 100.0),
])
def test_input_range_integer_input_and_rate_default_to_the_profiles(
        units, integer, lo, hi, rate):
    p = values(get_profile('', units))
    assert p['integer_input'] is integer
    assert (p['input_min'], p['input_max'], p['expected_rate_hz']) == (lo, hi, rate)
    assert type(p['input_min']) is float and type(p['expected_rate_hz']) is float
    # the core's detector defaults are the same for every profile
    assert (p['threshold'], p['method'], p['warmup_windows']) == (1.2, 'gravity', 30)


def test_without_a_profile_the_specs_are_the_zstars():
    assert [_row(s) for s in parameter_specs()] == [_row(s) for s in parameter_specs(ZSTAR)]


def test_detector_defaults_are_pipeline_configs_own():
    d = cp._pipeline_defaults()
    assert d == {f.name: getattr(PipelineConfig(), f.name)
                 for f in dataclasses.fields(PipelineConfig)}
    p = values()
    for name in ('threshold', 'method', 'statistic', 'horizon_windows', 'warmup_windows',
                 'gravity_warmup_windows', 'prescale', 'min_reference_g'):
        assert p[name] == d[name], name


@dataclasses.dataclass(frozen=True)
class _Core:
    """A core config with a required field, a factory default and no optional detector fields."""

    required: int
    threshold: float = 0.75
    method: str = 'gietzelt2008'
    prescale: str = 'all'
    min_reference_g: float = 0.5
    extra: list = dataclasses.field(default_factory=lambda: [1, 2])


def test_defaults_follow_whatever_the_core_declares(monkeypatch):
    monkeypatch.setattr(cp, 'PipelineConfig', _Core)
    assert cp._pipeline_defaults() == {'threshold': 0.75, 'method': 'gietzelt2008',
                                       'prescale': 'all', 'min_reference_g': 0.5,
                                       'extra': [1, 2]}
    p = values()
    assert (p['threshold'], p['method'], p['prescale'], p['min_reference_g']) == (
        0.75, 'gietzelt2008', 'all', 0.5)
    # what the core does not declare: the paper's median, no horizon, no warm-up
    assert (p['statistic'], p['horizon_windows'], p['warmup_windows'],
            p['gravity_warmup_windows']) == ('median', 0, 0, 0)


@dataclasses.dataclass(frozen=True)
class _Tuned:
    """A core config whose detector defaults differ from the paper's fallbacks."""

    threshold: float = 0.75
    method: str = 'gietzelt2008'
    statistic: str = 'mean'
    horizon_windows: int = 700
    warmup_windows: int = 5
    gravity_warmup_windows: int = 3
    prescale: str = 'all'
    min_reference_g: float = 0.5


def test_detector_defaults_that_the_core_declares_win_over_the_fallbacks(monkeypatch):
    monkeypatch.setattr(cp, 'PipelineConfig', _Tuned)
    p = values()
    assert (p['statistic'], p['horizon_windows'], p['warmup_windows'],
            p['gravity_warmup_windows']) == ('mean', 700, 5, 3)
    assert type(p['horizon_windows']) is int


# -- the PipelineConfig the values give ---------------------------------------------------
def test_each_parameter_reaches_its_own_config_field():
    p = values(window_size=17, threshold=0.7, method='gietzelt2008', statistic='mean',
               horizon_windows=900, warmup_windows=3, gravity_warmup_windows=6,
               integer_input=False, input_min=-3.5, input_max=250.5, prescale='all',
               min_reference_g=0.125, expected_rate_hz=50.0)
    cfg = pipeline_config(p, {'offset_std_g': (0.01, 0.02, 0.03), 'gain_std': 0.004})
    assert dataclasses.asdict(cfg) == dict(
        dataclasses.asdict(PipelineConfig()), window_size=17, threshold=0.7,
        method='gietzelt2008', statistic='mean', horizon_windows=900, warmup_windows=3,
        gravity_warmup_windows=6, integer_input=False, input_min=-3.5, input_max=250.5,
        prescale='all', min_reference_g=0.125, offset_std_g=(0.01, 0.02, 0.03),
        gain_std=0.004, rate_hz=50.0)


def test_window_size_0_is_window_seconds_at_the_expected_rate():
    cfg = pipeline_config(values(window_seconds=1.5, expected_rate_hz=40.0), SPREAD)
    assert cfg.window_size == 60 and cfg.rate_hz == 40.0 and type(cfg.rate_hz) is float
    cfg = pipeline_config(values(window_size=25, window_seconds=1.5), SPREAD)
    assert cfg.window_size == 25


def test_an_invalid_combination_is_the_cores_reason():
    with pytest.raises(ValueError, match='input_min < input_max'):
        pipeline_config(values(input_min=10.0, input_max=5.0), SPREAD)


# -- a set request ---------------------------------------------------------------------
SPECS = {s.name: s for s in parameter_specs()}


def test_refusals_change_nothing_and_are_unsuccessful():
    for request in ([Parameter('statistic', value='mean')],
                    [Parameter('threshold', value=0.5), Parameter('threshold', value=-1.0)],
                    [Parameter('window_size', value=1)],
                    [Parameter('window_size', value=1), Parameter('threshold', value=0.5)]):
        res, changes, seconds = tunable_changes(SPECS, request, 2.0, 20.0)
        assert res.successful is False and res.reason, request
        assert changes == {} and seconds is False, request


def test_a_request_without_tunables_passes_and_changes_nothing():
    res, changes, seconds = tunable_changes(SPECS, [Parameter('not_ours', value=1)], 2.0, 20.0)
    assert res.successful is True and changes == {} and seconds is False
    res, changes, seconds = tunable_changes(SPECS, [], 2.0, 20.0)
    assert res.successful is True and changes == {} and seconds is False


def test_window_size_0_resolves_at_the_rate_given_and_says_so():
    res, changes, seconds = tunable_changes(
        SPECS, [Parameter('window_size', value=0), Parameter('method', value='gietzelt2008')],
        1.5, 40.0)
    assert res.successful is True and seconds is True
    assert changes == {'window_size': 60, 'method': 'gietzelt2008'}
    res, changes, seconds = tunable_changes(SPECS, [Parameter('window_size', value=2)],
                                            1.5, 40.0)
    assert changes == {'window_size': 2} and seconds is False


def _config():
    return PipelineConfig(window_size=40, threshold=0.6, warmup_windows=10,
                          gravity_warmup_windows=4)


def test_apply_changes_returns_the_new_config_and_sets_the_pipeline():
    cfg = _config()
    pipe = StreamingPipeline(cfg, CalibrationMap.nominal(4.0))
    res, new = apply_changes(pipe, cfg, {'window_size': 30, 'threshold': 0.9,
                                         'method': 'gietzelt2008'})
    assert res.successful is True and res.reason == ''
    assert (new.window_size, new.threshold, new.method) == (30, 0.9, 'gietzelt2008')
    assert new == dataclasses.replace(cfg, window_size=30, threshold=0.9,
                                      method='gietzelt2008')
    assert pipe.config == new and cfg.window_size == 40


def test_a_change_the_config_refuses_is_its_reason_and_touches_nothing():
    cfg = _config()
    pipe = StreamingPipeline(cfg, CalibrationMap.nominal(4.0))
    with pytest.raises(ValueError) as exc:
        dataclasses.replace(cfg, threshold=-1.0)
    res, same = apply_changes(pipe, cfg, {'threshold': -1.0})
    assert res.successful is False and res.reason == str(exc.value) and same is cfg
    assert pipe.config == cfg


class _Refusing:
    """A pipeline whose set_method refuses; records every setter call."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, setter):
        def call(value):
            if setter == 'set_method':
                raise ValueError('gravity method unavailable')
            self.calls.append((setter, value))
        return call


def test_a_change_the_pipeline_refuses_undoes_those_applied_before_it():
    cfg = _config()
    fake = _Refusing()
    res, same = apply_changes(fake, cfg, {'window_size': 30, 'threshold': 0.9,
                                          'method': 'gravity'})
    assert res.successful is False and res.reason == 'gravity method unavailable'
    assert same is cfg
    assert fake.calls == [('set_window_size', 30), ('set_threshold', 0.9),
                          ('set_window_size', 40), ('set_threshold', 0.6)]


# -- moved out of the node (issue 30): the probe's end and the window's log text ----------
def test_a_window_size_in_samples_ends_the_rate_probe_one_from_seconds_does_not():
    assert cp.ends_probe({'window_size': 64}, False)
    assert not cp.ends_probe({'window_size': 40}, True)
    assert not cp.ends_probe({'threshold': 0.5}, False)
    assert not cp.ends_probe({}, False)
    assert cp.ends_probe({'window_size': 64, 'threshold': 0.5}, False)


def test_window_text_while_probing_at_the_measured_rate_and_in_samples():
    assert cp.window_text(40, 2.0, None, 20.0, True) == (
        '2 s = 40 samples at 20 Hz (expected; measured from the stamps next)')
    assert cp.window_text(200, 2.0, 100.0, 20.0, False) == '2 s = 200 samples at 100 Hz'
    assert cp.window_text(150, 1.5, 99.5, 20.0, False) == '1.5 s = 150 samples at 99.5 Hz'
    assert cp.window_text(64, 2.0, None, 20.0, False) == '64 samples'
    assert cp.window_text(64, 2.0, 100.0, 20.0, True) == (
        '2 s = 64 samples at 100 Hz (expected; measured from the stamps next)')


def test_output_scale_is_m_per_s2_per_g_or_one():
    assert cp.output_scale('m/s^2') == STANDARD_GRAVITY == 9.80665
    assert cp.output_scale('g') == 1.0
    default = {sp.name: sp.default for sp in parameter_specs(ZSTAR)}['output_units']
    assert default == 'g' and cp.output_scale(default) == 1.0
