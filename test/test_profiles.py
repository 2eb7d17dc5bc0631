"""Sensor profiles (config/sensors.yaml), the generic SI simulator and the window in seconds."""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
from accel_selfcal.core.units import nominal_counts_per_g, STANDARD_GRAVITY, window_samples
from accel_selfcal.evaluation import evaluate_recording
from accel_selfcal.profiles import get_profile, load_profiles, ProfileError
from accel_selfcal.sim.scenarios import simulate


def test_zstar_profiles_are_todays_defaults():
    for g_range in (1.5, 2.0, 4.0, 6.0):
        prof = get_profile(f'mma7260q_{g_range:g}g', 'counts')
        assert np.all(prof.prior.sensitivity == nominal_counts_per_g(g_range))
    prof = get_profile('', 'counts')
    assert prof.name == 'mma7260q_4g' and prof.prior == CalibrationMap.nominal(4.0)
    fields = prof.pipeline_fields()
    defaults = PipelineConfig()
    for name, value in fields.items():
        assert getattr(defaults, name) == value, name


def test_generic_profile_serves_g_and_si_exactly():
    si = get_profile('', 'm/s^2')
    g = get_profile('', 'g')
    assert si.name == g.name == 'generic_mems' and si.units == 'm/s^2' and g.units == 'g'
    assert si.prior.sensitivity[0] == STANDARD_GRAVITY and g.prior.sensitivity[0] == 1.0
    assert si.offset_std_g == (0.05, 0.05, 0.08) and si.gain_std == (0.03,) * 3
    assert g.input_max == pytest.approx(16.0) and not si.integer_input
    # the live learner gets the per-axis spreads the batch fit gets (not the widest axis's)
    assert si.pipeline_fields()['offset_std_g'] == (0.05, 0.05, 0.08)
    assert si.pipeline_fields()['gain_std'] == 0.03
    with pytest.raises(ProfileError, match='cannot serve'):
        get_profile('mma7260q_4g', 'g')
    with pytest.raises(ProfileError, match='no sensor profile'):
        get_profile('nope', 'g')


def test_user_file_adds_and_replaces_profiles(tmp_path):
    path = tmp_path / 'mine.yaml'
    path.write_text('profiles:\n  my_imu:\n    units: m/s^2\n'
                    '    prior: {offset: [0.1, 0.0, -0.1], sensitivity: 9.7}\n'
                    '    offset_std_g: 0.01\n    gain_std: [0.01, 0.02, 0.03]\n'
                    '    input_min: -80.0\n    input_max: 80.0\n    integer_input: false\n')
    profiles = load_profiles(path)
    assert 'mma7260q_4g' in profiles and 'my_imu' in profiles
    mine = get_profile('my_imu', 'g', path)
    np.testing.assert_allclose(mine.prior.offset, np.array([0.1, 0.0, -0.1]) / STANDARD_GRAVITY)
    assert mine.gain_std == (0.01, 0.02, 0.03)
    path.write_text('profiles:\n  bad:\n    units: m/s^2\n    prior: {offset: 0.0}\n')
    with pytest.raises(ProfileError, match="'bad' lacks"):
        load_profiles(path)
    path.write_text('profiles: [1, 2')
    with pytest.raises(ProfileError, match='not valid YAML'):
        load_profiles(path)


def test_simulated_generic_si_sensor_at_100_hz():
    rec = simulate('showcase', seed=4, duration=300, rate_hz=100.0, sensor='generic_si')
    assert rec.raw.dtype == np.float64 and rec.meta['input_units'] == 'm/s^2'
    assert len(rec) == 30000 and rec.rate_hz == 100.0
    truth = rec.true_calibration
    assert np.all(np.abs(truth.sensitivity / STANDARD_GRAVITY - 1) < 0.1)
    still = rec.labels == 'stand'
    norm = np.linalg.norm(truth.apply(rec.raw[still]), axis=1)
    assert abs(np.median(norm) - 1.0) < 0.03
    assert rec.factory.method == 'nominal' and rec.factory.offset.tolist() == [0.0] * 3


@pytest.fixture(scope='module')
def agreements():
    out = {}
    for rate in (20.0, 100.0, 1000.0):
        rec = simulate('showcase', seed=1, duration=1400, rate_hz=rate, sensor='generic_si')
        report = evaluate_recording(rec, methods=['streaming']).report
        assert report['window_size'] == window_samples(2.0, rate)
        out[rate] = report['detector']
    return out


@pytest.mark.parametrize('rate', [100.0, 1000.0])
def test_detector_agrees_with_labels_at_any_rate_as_well_as_at_20_hz(agreements, rate):
    base = agreements[20.0]
    here = agreements[rate]
    assert base['agreement_with_labels'] > 0.9
    for key in ('agreement_with_labels', 'streaming_agreement_with_labels'):
        assert here[key] >= base[key] - 0.01, (rate, key, here[key], base[key])


def test_stream_in_seconds_is_rate_free():
    """The same motion at 20 and 100 Hz: the learned map agrees (window in seconds)."""
    cals = {}
    for rate in (20.0, 100.0):
        rec = simulate('showcase', seed=3, rate_hz=rate, sensor='generic_si')
        prof = get_profile('', 'm/s^2')
        config = PipelineConfig(window_size=window_samples(2.0, rate), rate_hz=rate,
                                **prof.pipeline_fields())
        pipe = StreamingPipeline(config, rec.factory)
        pipe.process(rec.raw)
        cals[rate] = pipe.calibration
    assert cals[20.0].method == cals[100.0].method == 'gravity'
    # Agreement to 0.01 g, or within half the combined posterior sd where the data leave
    # an offset mostly to the prior (here every axis: sd 0.03-0.08 g from the generic
    # profile's prior on a torso's 10 minutes, batch and streaming alike; the batch fits at
    # the two rates differ by 0.015 g on y).
    sd = np.hypot(cals[20.0].info['offset_sd_counts'], cals[100.0].info['offset_sd_counts'])
    diff = np.abs(cals[20.0].offset - cals[100.0].offset)
    assert np.all(diff <= np.maximum(0.01 * 9.80665, 0.5 * sd)), (diff, sd)


def test_restored_state_takes_todays_prior_spread(ros_context, tmp_path):
    # a state saved under another spread (here one 80 mg for every axis, as the node
    # passed before the per-axis spreads) is restored with the profile's per-axis spread
    from rclpy.parameter import Parameter

    from accel_selfcal.ros.calibrator_node import CalibratorNode
    path = str(tmp_path / 's.json')
    common = [Parameter('input_units', value='m/s^2'), Parameter('save_period_s', value=0.0),
              Parameter('state_file', value=path)]
    node = CalibratorNode(context=ros_context, parameter_overrides=common + [
        Parameter('prior_offset_std_g', value=0.08)])
    try:
        assert node._pipeline.config.offset_std_g == 0.08
        node.save_state()
    finally:
        node.destroy_node()
    node = CalibratorNode(context=ros_context, parameter_overrides=common)
    try:
        assert node._pipeline.config.offset_std_g == (0.05, 0.05, 0.08)
        prior = node._pipeline.learners['gravity'].prior
        np.testing.assert_allclose(prior.offset_std_g, [0.05, 0.05, 0.08])
    finally:
        node.destroy_node()


@pytest.mark.parametrize('rate', [20.0, 100.0, 1000.0])
def test_node_sizes_the_window_from_the_stamps(ros_context, tmp_path, rate):
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from accel_selfcal.ros.calibrator_node import CalibratorNode, RATE_PROBE
    from accel_selfcal.ros.conversions import make_imu
    node = CalibratorNode(context=ros_context, parameter_overrides=[
        Parameter('input_units', value='m/s^2'), Parameter('save_period_s', value=0.0),
        Parameter('state_file', value=str(tmp_path / 's.json'))])
    try:
        assert node.prior[1] == 'profile' and node.prior[0].sensitivity[0] == STANDARD_GRAVITY
        assert node._config.window_size == 200  # the profile's 100 Hz until measured
        assert node._config.offset_std_g == (0.05, 0.05, 0.08) and not node._config.integer_input
        step = int(round(1e9 / rate))
        rng = np.random.default_rng(0)
        for i in range(RATE_PROBE + 2):
            node._on_raw(serialize_message(make_imu(step * (i + 1), 'imu_link',
                                                    rng.normal(0, 0.1, 3) + [0, 0, 9.8])))
        assert node._config.window_size == window_samples(2.0, rate)
        assert node._pipeline.detector.window_size == window_samples(2.0, rate)
        assert node.counters()['published'] == RATE_PROBE + 2
        # runtime: N samples, then 0 = back to window_seconds at the measured rate
        res = node._on_set_parameters([Parameter('window_size', value=50)])
        assert res.successful and node._pipeline.detector.window_size == 50
        res = node._on_set_parameters([Parameter('window_size', value=0)])
        assert res.successful
        assert node._pipeline.detector.window_size == window_samples(2.0, rate)
        res = node._on_set_parameters([Parameter('window_size', value=1)])
        assert not res.successful and 'window_seconds' in res.reason
        # out of the generic range (16 g): dropped and counted
        node._on_raw(serialize_message(make_imu(step * 100, 'imu_link', [0.0, 0.0, 200.0])))
        assert node.counters()['out_of_range'] == 1
    finally:
        node.destroy_node()


def test_rate_probe_is_not_fooled_by_a_catch_up_burst(ros_context, tmp_path):
    """Stamps taken on arrival after a stall come 25 us apart: that probe is measured again."""
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from accel_selfcal.ros.calibrator_node import CalibratorNode, RATE_PROBE
    from accel_selfcal.ros.conversions import make_imu
    node = CalibratorNode(context=ros_context, parameter_overrides=[
        Parameter('input_units', value='m/s^2'), Parameter('save_period_s', value=0.0),
        Parameter('state_file', value=str(tmp_path / 's.json'))])
    try:
        t = 1_000_000_000
        stamps = [t + 1_000_000 * i for i in range(3)]      # 1 kHz
        t = stamps[-1] + 4_000_000                           # a 4 ms stall (not a gap) ...
        stamps += [t + 25_000 * i for i in range(RATE_PROBE)]  # ... then a burst at 40 kHz
        t = stamps[-1]
        stamps += [t + 1_000_000 * (i + 1) for i in range(3 * RATE_PROBE)]  # 1 kHz again
        for stamp in stamps:
            node._on_raw(serialize_message(make_imu(stamp, 'imu_link', [0.0, 0.0, 9.8])))
        assert node._rate_hz == pytest.approx(1000.0, rel=0.01)
        assert node._config.window_size == window_samples(2.0, 1000.0)
    finally:
        node.destroy_node()
    # a probe made only of a burst (a publisher catching up at start) is regular, but far
    # from expected_rate_hz (the profile's 100 Hz here) and from no probe before it
    node = CalibratorNode(context=ros_context, parameter_overrides=[
        Parameter('input_units', value='m/s^2'), Parameter('save_period_s', value=0.0),
        Parameter('state_file', value=str(tmp_path / 's2.json'))])
    try:
        stamps = [1_000_000_000 + 14_000 * i for i in range(RATE_PROBE + 1)]
        t = stamps[-1]
        stamps += [t + 10_000_000 * (i + 1) for i in range(3 * RATE_PROBE)]  # 100 Hz
        for stamp in stamps:
            node._on_raw(serialize_message(make_imu(stamp, 'imu_link', [0.0, 0.0, 9.8])))
        assert node._rate_hz == pytest.approx(100.0, rel=0.01)
    finally:
        node.destroy_node()


@pytest.mark.parametrize('units', ['counts', 'm/s^2'])
def test_process_xyz_is_process_bit_for_bit(units):
    """The node's per-message path (three floats) gives what process() gives, any split."""
    sensor = 'zstar' if units == 'counts' else 'generic_si'
    rec = simulate('showcase', seed=5, duration=600, rate_hz=20.0, sensor=sensor)
    prof = get_profile('', units)
    config = PipelineConfig(warmup_windows=2, **prof.pipeline_fields())
    raw = np.asarray(rec.raw, dtype=float)
    a = StreamingPipeline(config, rec.factory)
    b = StreamingPipeline(config, rec.factory)
    g_a, act_a = a.process(raw)
    rows = [b.process_xyz(x, y, z) for x, y, z in raw.tolist()]
    g_b = np.array([r[:3] for r in rows])
    act_b = np.array([r[3] for r in rows])
    np.testing.assert_array_equal(g_a, g_b)
    np.testing.assert_array_equal(act_a, act_b)
    assert a.calibration == b.calibration and a.stats()['windows'] == b.stats()['windows']
    with pytest.raises(ValueError):
        b.process_xyz(float('nan'), 0.0, 0.0)
    assert b.stats()['samples'] == len(raw)


def test_imu_params_file_starts_an_si_calibrator(ros_context, tmp_path):
    """config/calibrator_imu.yaml (the README's IMU-driver example) is a valid params file."""
    import pathlib
    import yaml
    from rclpy.parameter import Parameter

    from accel_selfcal.ros.calibrator_node import CalibratorNode
    path = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'calibrator_imu.yaml'
    values = yaml.safe_load(path.read_text())['/**']['ros__parameters']
    params = [Parameter(k, value=v) for k, v in values.items()]
    node = CalibratorNode(context=ros_context, parameter_overrides=params + [
        Parameter('state_file', value=str(tmp_path / 's.json'))])
    try:
        assert node._units == 'm/s^2' and node._profile.name == 'generic_mems'
        assert node._scale == STANDARD_GRAVITY
    finally:
        node.destroy_node()


def _g_csv(tmp_path):
    rec = simulate('showcase', seed=2, duration=300, rate_hz=100.0, sensor='generic_si')
    g = rec.raw / STANDARD_GRAVITY
    path = tmp_path / 'imu.csv'
    path.write_text('millis,accX,accY,accZ\n' + ''.join(
        f'{t / 1e6:.3f},{x:.6f},{y:.6f},{z:.6f}\n' for t, (x, y, z) in zip(rec.t_ns, g)))
    return path


def test_calibrate_and_evaluate_take_a_sensor_profile_offline(tmp_path, capsys):
    """--sensor-profile / --sensors-file: the calibrator's two parameters, offline; a user's
    profile gives the prior and its spread; Arduino's millis is a time column in ms."""
    import json

    from accel_selfcal import cli
    path = _g_csv(tmp_path)
    mine = tmp_path / 'mine.yaml'
    mine.write_text('profiles:\n  my_imu:\n    units: g\n    prior: {offset: 0.0, '
                    'sensitivity: 1.0}\n    offset_std_g: [0.075, 0.075, 0.125]\n'
                    '    gain_std: 0.05\n    input_min: -16.0\n    input_max: 16.0\n'
                    '    integer_input: false\n    noise_g: 0.004\n    rate_hz: 100.0\n')
    outs = {}
    for extra in ([], ['--sensor-profile', 'my_imu', '--sensors-file', str(mine)]):
        assert cli.main(['calibrate', str(path), '--method', 'gravity', '--units', 'g',
                         '--json', *extra]) == 0
        outs[bool(extra)] = json.loads(capsys.readouterr().out)
    assert outs[False]['prior_source'] == 'profile generic_mems'
    assert outs[True]['prior_source'] == 'profile my_imu'
    assert outs[True]['info']['prior_offset_sd_g'] == [0.075, 0.075, 0.125]
    assert outs[True]['columns']['time'] == 'millis' and outs[True]['rate_hz'] == \
        pytest.approx(100.0)
    assert cli.main(['evaluate', str(path), '--units', 'g', '--json', '--sensor-profile',
                     'my_imu', '--sensors-file', str(mine)]) == 0
    assert json.loads(capsys.readouterr().out)['methods']


@pytest.mark.parametrize('extra, words', [
    (['--sensor-profile', 'nosuch'], "no sensor profile 'nosuch'; known: generic_mems"),
    (['--sensor-profile', 'mma7260q_4g'], "profile 'mma7260q_4g' is in counts"),
])
def test_a_sensor_profile_that_cannot_serve_is_exit_2_with_the_reason(tmp_path, capsys, extra,
                                                                      words):
    from accel_selfcal import cli
    path = _g_csv(tmp_path)
    assert cli.main(['calibrate', str(path), '--method', 'gravity', '--units', 'g',
                     *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err
