"""calibrator_state by value: the restore's precedence, the saves' counts, the negative cases.

No node: CalibratorState is given a name, a ``state_file`` and a logger that keeps its
lines; restored_pipeline a payload. Pinned: which source wins for each setting (the file's
accumulators, today's tunables, warm-ups, floor and prior spread), the default path
under ROS_HOME and the adoption of a legacy file, state versions older and newer than
this build's, a state that is implausible or cannot be moved aside, and the counters.
"""
import json
import os

import numpy as np
import pytest

from accel_selfcal import state_store
from accel_selfcal.core.calibration import CalibrationMap, ImplausibleCalibration
from accel_selfcal.core.errors import StateError
from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
from accel_selfcal.ros.calibrator_state import (CalibratorState, restored_pipeline,
                                                state_payload, STRUCTURAL)
from accel_selfcal.state_store import StateUnusable

PRIOR = CalibrationMap.nominal(4.0)


class Log:
    """A logger that keeps what it was told (rclpy's signature: throttle keywords)."""

    def __init__(self):
        self.lines = []

    def __getattr__(self, level):
        return lambda text, **kw: self.lines.append((level, text))


def _config(**kw):
    base = dict(window_size=40, threshold=0.6, warmup_windows=10, gravity_warmup_windows=4,
                integer_input=True)
    return PipelineConfig(**dict(base, **kw))


def _learned(cfg, n=200, seed=5):
    pipe = StreamingPipeline(cfg, PRIOR)
    rng = np.random.default_rng(seed)
    for x, y, z in rng.normal([128, 128, 151], 3.0, size=(n, 3)).round():
        pipe.process_xyz(float(x), float(y), float(z))
    return pipe


def _saved(path, cfg, name='/a', n=200):
    CalibratorState(name, str(path), Log()).save(
        state_payload(name, cfg, PRIOR, 'nominal', _learned(cfg, n)))


# -- what a save writes ----------------------------------------------------------------
def test_state_payload_holds_name_settings_prior_and_pipeline():
    cfg = _config(offset_std_g=(0.01, 0.02, 0.03))
    pipe = _learned(cfg, n=80)
    payload = state_payload('/ns/cal', cfg, PRIOR, 'factory', pipe)
    assert sorted(payload) == ['config', 'node', 'pipeline', 'prior', 'prior_source']
    assert payload['node'] == '/ns/cal' and payload['prior_source'] == 'factory'
    assert payload['config']['offset_std_g'] == (0.01, 0.02, 0.03)
    assert payload['config']['threshold'] == 0.6 and payload['prior'] == PRIOR.to_dict()
    assert payload['pipeline'] == pipe.get_state()


# -- precedence: the file's accumulators, today's tunables and policies ------------------
def test_todays_warmups_floor_spread_and_tunables_win_over_the_saved_ones():
    saved_cfg = _config(warmup_windows=3, gravity_warmup_windows=2, min_reference_g=0.02,
                        offset_std_g=0.05, gain_std=0.02, threshold=0.6, window_size=40,
                        method='gietzelt2008')
    pipe = _learned(saved_cfg)
    payload = state_payload('/a', saved_cfg, PRIOR, 'nominal', pipe)
    today = _config(warmup_windows=11, gravity_warmup_windows=9, min_reference_g=0.1,
                    offset_std_g=(0.01, 0.02, 0.03), gain_std=0.004, threshold=0.9,
                    window_size=12, method='gravity')
    restored = restored_pipeline(payload, today, PRIOR, PRIOR)
    c = restored.config
    assert (c.warmup_windows, c.gravity_warmup_windows, c.min_reference_g) == (11, 9, 0.1)
    assert (c.offset_std_g, c.gain_std) == ((0.01, 0.02, 0.03), 0.004)
    assert (c.threshold, c.window_size, c.method) == (0.9, 12, 'gravity')
    assert restored.stats()['samples'] == 200 == pipe.stats()['samples']
    assert restored.stats()['windows'] == pipe.stats()['windows'] == 5
    # the saved payload itself is left as it was (the restore works on copies)
    assert payload['pipeline']['config']['warmup_windows'] == 3
    assert payload['pipeline']['config']['offset_std_g'] == 0.05


def test_a_state_saved_under_todays_settings_restores_exactly():
    cfg = _config()
    pipe = _learned(cfg)
    restored = restored_pipeline(state_payload('/a', cfg, PRIOR, 'nominal', pipe), cfg,
                                 PRIOR, PRIOR)
    assert restored.get_state() == pipe.get_state()
    assert restored.calibration == pipe.calibration


@pytest.mark.parametrize('key, value', [('input_min', 1.0), ('input_max', 250.0)])
def test_the_input_range_is_structural_too(key, value):
    assert STRUCTURAL == ('statistic', 'integer_input', 'input_min', 'input_max',
                          'horizon_windows', 'prescale')
    cfg = _config()
    payload = state_payload('/a', cfg, PRIOR, 'nominal', _learned(cfg, n=40))
    now = PipelineConfig(**dict(cfg.to_dict(), **{key: value}))
    with pytest.raises(StateError, match=f'^saved with {key}=.*, now {value!r}$'):
        restored_pipeline(payload, now, PRIOR, PRIOR)


def test_a_saved_config_without_the_structural_keys_is_read_under_todays():
    cfg = _config()
    payload = state_payload('/a', cfg, PRIOR, 'nominal', _learned(cfg, n=40))
    for key in ('statistic', 'prescale'):
        del payload['pipeline']['config'][key]
    restored = restored_pipeline(payload, cfg, PRIOR, PRIOR)
    assert restored.config.statistic == 'median' and restored.stats()['samples'] == 40


def test_an_implausible_restored_map_is_refused_naming_the_state_file():
    cfg = _config()
    payload = state_payload('/a', cfg, PRIOR, 'nominal', _learned(cfg, n=40))
    far = CalibrationMap([128.0] * 3, [1000.0] * 3, method='reference')
    with pytest.raises(ImplausibleCalibration,
                       match='^implausible state file calibration: x sensitivity'):
        restored_pipeline(payload, cfg, PRIOR, far)


# -- the file: where it is, its lock, its restore ----------------------------------------
def test_an_empty_state_file_is_the_default_path_under_ros_home(tmp_path, monkeypatch):
    monkeypatch.setenv('ROS_HOME', str(tmp_path))
    state = CalibratorState('/robot/cal', '', Log())
    assert state.path == tmp_path / 'accel_selfcal' / 'robot' / 'cal_state.json'
    given = CalibratorState('/robot/cal', str(tmp_path / 'x.json'), Log())
    assert given.path == tmp_path / 'x.json'


def test_a_legacy_default_file_is_adopted_only_without_a_state_file(tmp_path, monkeypatch):
    monkeypatch.setenv('ROS_HOME', str(tmp_path))
    cfg = _config()
    legacy = tmp_path / 'accel_selfcal' / 'robot_cal_state.json'
    legacy.parent.mkdir()
    _saved(legacy, cfg, name='/robot/cal', n=40)
    CalibratorState('/robot/cal', str(tmp_path / 'own.json'), Log())  # its own file
    assert legacy.is_file()                                            # left alone
    state = CalibratorState('/robot/cal', '', Log())
    assert not legacy.exists() and state.path.is_file()
    restored = state.restore(cfg, PRIOR, PRIOR)
    assert restored.stats()['samples'] == 40


def test_fresh_state_has_no_save_and_no_error(tmp_path):
    state = CalibratorState('/a', str(tmp_path / 's.json'), Log())
    assert state.saves == 0 and state.save_failures == 0
    assert state.save_error is None and state.last_save is None
    assert state.values()['last_save_unix_s'] == 'never'


def test_saves_and_failures_are_counted_one_by_one(tmp_path):
    cfg = _config()
    pipe = _learned(cfg, n=40)
    log = Log()
    state = CalibratorState('/a', str(tmp_path / 's.json'), log)
    make = lambda: state_payload('/a', cfg, PRIOR, 'nominal', pipe)   # noqa: E731
    for _ in range(3):
        assert state.save_logged(make) == (True, f'saved to {tmp_path / "s.json"}')
    assert state.saves == 3 and state.save_failures == 0
    t = state.last_save
    assert isinstance(t, float) and state.values()['last_save_unix_s'] == t
    state.store.path = tmp_path / 'folder'
    (tmp_path / 'folder').mkdir()
    for _ in range(2):
        ok, why = state.save_logged(make)
        assert not ok and state.save_error == why and why
    assert (state.saves, state.save_failures) == (3, 2) and state.last_save == t
    assert [level for level, _ in log.lines] == ['error', 'error']
    assert log.lines[0][1] == f'could not save the calibration state: {why}'
    assert state.values() == {'state_file': str(tmp_path / 'folder'), 'last_save_unix_s': t,
                              'saves': 3, 'save_failures': 2, 'last_save_error': why}


def test_save_returns_the_path_and_writes_the_payload(tmp_path):
    state = CalibratorState('/a', str(tmp_path / 's.json'), Log())
    assert state.save({'node': '/a', 'k': 1}) == tmp_path / 's.json'
    envelope = json.loads((tmp_path / 's.json').read_text())
    assert envelope['payload'] == {'node': '/a', 'k': 1}


# -- negative cases: other versions, unusable files --------------------------------------
@pytest.mark.parametrize('version', [0, state_store.STATE_VERSION + 1])
def test_a_state_envelope_older_or_newer_is_moved_aside_and_starts_fresh(tmp_path, version):
    path = tmp_path / 's.json'
    _saved(path, _config(), n=40)
    envelope = json.loads(path.read_text())
    envelope['version'] = version
    path.write_text(json.dumps(envelope))
    log = Log()
    assert CalibratorState('/a', str(path), log).restore(_config(), PRIOR, PRIOR) is None
    assert not path.exists() and len(list(tmp_path.glob('s.json.corrupt-*'))) == 1
    assert log.lines[-1][0] == 'warning'
    assert log.lines[-1][1].startswith(f'state file unusable, starting fresh: {path} has '
                                       f'state version {version}, this build reads version')


@pytest.mark.parametrize('version', [0, 2])
def test_a_pipeline_state_older_or_newer_is_incompatible_and_moved_aside(tmp_path, version):
    cfg = _config()
    path = tmp_path / 's.json'
    payload = state_payload('/a', cfg, PRIOR, 'nominal', _learned(cfg, n=40))
    payload['pipeline']['version'] = version
    CalibratorState('/a', str(path), Log()).save(payload)
    log = Log()
    assert CalibratorState('/a', str(path), log).restore(cfg, PRIOR, PRIOR) is None
    moved = list(tmp_path.glob('s.json.corrupt-*'))
    assert not path.exists() and len(moved) == 1
    assert log.lines == [('warning', 'state file incompatible (not a pipeline state of '
                                     f'version 1); moved aside to {moved[0]}, starting fresh')]


def test_an_incompatible_file_that_cannot_be_moved_aside_names_the_reason(tmp_path,
                                                                          monkeypatch):
    cfg = _config()
    path = tmp_path / 's.json'
    _saved(path, cfg, n=40)

    def refuse(src, dst):
        raise PermissionError(13, 'Permission denied')
    monkeypatch.setattr(os, 'replace', refuse)
    now = PipelineConfig(**dict(cfg.to_dict(), statistic='mean'))
    with pytest.raises(StateUnusable, match=r"is unusable \(saved with statistic='median', "
                                            r"now 'mean'\) and cannot be moved aside"):
        CalibratorState('/a', str(path), Log()).restore(now, PRIOR, PRIOR)
    assert path.is_file()


def test_another_nodes_file_is_refused_and_left_in_place(tmp_path):
    path = tmp_path / 's.json'
    _saved(path, _config(), name='/left', n=40)
    state = CalibratorState('/right', str(path), Log())
    state.lock()
    with pytest.raises(StateUnusable, match='holds the calibration of /left, not /right'):
        state.restore(_config(), PRIOR, PRIOR)
    assert path.is_file() and not list(tmp_path.glob('s.json.corrupt-*'))


def test_a_second_calibrator_refused_the_lock_leaves_the_holders_save_in_progress(tmp_path):
    path = tmp_path / 's.json'
    log = Log()
    holder = CalibratorState('/a', str(path), log)
    holder.lock()
    in_progress = tmp_path / f'.s.json.{os.getpid()}.tmp'   # the holder's save, mid-write
    in_progress.write_text('{"partial": ')
    with pytest.raises(state_store.StateLocked):
        CalibratorState('/a', str(path), Log()).lock()
    assert in_progress.read_text() == '{"partial": '
    assert log.lines == []                       # the holder cleaned nothing at its lock
    holder.unlock()
    after = Log()
    CalibratorState('/a', str(path), after).lock()   # the next holder removes what is stale
    assert not in_progress.exists()
    assert after.lines == [('info', 'removed 1 temporary file(s) of interrupted saves')]
