"""state_store: atomic save, tolerant load, quarantine of unusable files (no rclpy)."""
import json
import pathlib

import pytest

from accel_selfcal.core.errors import StateError
from accel_selfcal.state_store import (default_state_path, STATE_FORMAT, STATE_VERSION,
                                       StateStore)


def test_roundtrip_and_no_temp_files_left(tmp_path):
    store = StateStore(tmp_path / 'sub' / 'state.json')
    payload = {'pipeline': {'hist': [1, 2, 3], 'm': 0.25}, 'name': 'x'}
    store.save(payload)
    assert store.load() == payload
    store.save({'n': 2})
    assert store.load() == {'n': 2}
    assert sorted(p.name for p in (tmp_path / 'sub').iterdir()) == ['state.json']
    envelope = json.loads(store.path.read_text())
    assert envelope['format'] == STATE_FORMAT and envelope['version'] == STATE_VERSION


def test_missing_file_is_none_without_problem(tmp_path):
    store = StateStore(tmp_path / 'absent.json')
    assert store.load() is None
    assert store.last_problem is None


@pytest.mark.parametrize('text, why', [
    ('{"format": "accel_selfcal/calibrator_state", "vers', 'JSON'),
    ('[1, 2]', 'not an accel_selfcal'),
    ('{"format": "other", "version": 1, "payload": {}}', 'not an accel_selfcal'),
    (json.dumps({'format': STATE_FORMAT, 'version': STATE_VERSION + 1, 'payload': {}}),
     'version'),
    (json.dumps({'format': STATE_FORMAT, 'version': STATE_VERSION, 'payload': [1]}),
     'payload'),
])
def test_unusable_file_moved_aside(tmp_path, text, why):
    path = tmp_path / 'state.json'
    path.write_text(text)
    store = StateStore(path)
    with pytest.raises(StateError, match=why):
        store.read()
    assert store.load() is None
    assert why in store.last_problem
    aside = list(tmp_path.glob('state.json.corrupt-*'))
    assert len(aside) == 1 and aside[0].read_text() == text
    assert not path.exists()
    store.save({'fresh': True})
    assert store.load() == {'fresh': True}


def test_binary_garbage_survived(tmp_path):
    path = tmp_path / 'state.json'
    path.write_bytes(b'\xff\xfe\x00garbage')
    store = StateStore(path)
    assert store.load() is None and store.last_problem


def test_quarantine_names_are_unique(tmp_path):
    store = StateStore(tmp_path / 'state.json')
    names = set()
    for _ in range(3):
        store.path.write_text('x')
        names.add(store.quarantine().name)
    assert len(names) == 3
    assert store.quarantine() is None  # nothing left to move


@pytest.mark.parametrize('payload, why', [
    ({'m': float('nan')}, 'non-finite'),
    ({'a': [1.0, float('inf')]}, 'non-finite'),
    ({'obj': object()}, 'JSON-ready'),
    ([1, 2], 'dict'),
])
def test_bad_payload_refused_and_old_file_kept(tmp_path, payload, why):
    store = StateStore(tmp_path / 'state.json')
    store.save({'good': 1})
    with pytest.raises(StateError, match=why):
        store.save(payload)
    assert store.load() == {'good': 1}
    assert [p.name for p in tmp_path.iterdir()] == ['state.json']


def test_unwritable_directory_raises_oserror(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('')
    store = StateStore(blocker / 'state.json')  # a file where the directory should be
    with pytest.raises((OSError, StateError)):
        store.save({'a': 1})


def test_default_state_path():
    env = {'ROS_HOME': '/r', 'HOME': '/h'}
    assert default_state_path('accel_calibrator', env) == \
        pathlib.Path('/r/accel_selfcal/accel_calibrator_state.json')
    assert default_state_path('/robot/accel_calibrator', {'HOME': '/h'}) == \
        pathlib.Path('/h/.ros/accel_selfcal/robot/accel_calibrator_state.json')
