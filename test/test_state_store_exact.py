"""state_store.py by value: the default path, the envelope written, the payload checks, the
quarantine names and the atomic text writer (from make mutate's survivors)."""
import json
import os
import pathlib
import time

import pytest

from accel_selfcal.core.errors import StateError
from accel_selfcal.state_store import (default_state_path, STATE_FORMAT, STATE_VERSION,
                                       StateStore, StateUnusable, write_text_atomic)


def test_default_state_path_from_ros_home_or_home():
    # one folder per namespace level, so /a/b and /a_b never share a file (issue 26 item 4)
    assert default_state_path('/robot/accel_calibrator', {'ROS_HOME': '/r'}) == \
        pathlib.Path('/r/accel_selfcal/robot/accel_calibrator_state.json')
    assert default_state_path('accel_calibrator', {'HOME': '/h'}) == \
        pathlib.Path('/h/.ros/accel_selfcal/accel_calibrator_state.json')
    assert default_state_path('//a//b/', {'ROS_HOME': '', 'HOME': '/h'}) == \
        pathlib.Path('/h/.ros/accel_selfcal/a/b_state.json')
    assert default_state_path('/', {'ROS_HOME': '/r'}).name == 'calibrator_state.json'
    assert default_state_path('x', {}).parent == pathlib.Path(
        os.path.expanduser('~'), '.ros', 'accel_selfcal')


def test_the_envelope_on_disk(tmp_path):
    store = StateStore(tmp_path / 'sub' / 'state.json')
    t0 = time.time()
    store.save({'n': 1, 'v': [1.5, {'x': 2}]})
    env = json.loads((tmp_path / 'sub' / 'state.json').read_text())
    assert set(env) == {'format', 'version', 'saved_unix_s', 'payload'}
    assert env['format'] == STATE_FORMAT == 'accel_selfcal/calibrator_state'
    assert env['version'] == STATE_VERSION == 1
    assert t0 - 1 <= env['saved_unix_s'] <= time.time() + 1
    assert env['payload'] == {'n': 1, 'v': [1.5, {'x': 2}]}
    assert list(json.loads(json.dumps(env, sort_keys=True))) == sorted(env)
    assert not list((tmp_path / 'sub').glob('.state.json.*.tmp'))
    assert store.read() == {'n': 1, 'v': [1.5, {'x': 2}]}


@pytest.mark.parametrize('payload,match', [
    ({'a': float('nan')}, 'payload.a holds a non-finite'),
    ({'a': {'b': [1.0, float('inf')]}}, 'payload.a.b holds a non-finite'),
    ({'a': (1.0, -float('inf'))}, 'payload.a holds a non-finite'),
    ({'a': [{'c': float('nan')}]}, 'payload.a.c holds a non-finite'),
    ([1, 2], 'payload must be a dict, not list'),
    ({'a': object()}, 'not JSON-ready'),
    ({'a': {1, 2}}, 'not JSON-ready'),
])
def test_bad_payloads_are_refused_and_nothing_is_written(tmp_path, payload, match):
    store = StateStore(tmp_path / 'state.json')
    with pytest.raises(StateError, match=match):
        store.save(payload)
    assert not (tmp_path / 'state.json').exists()
    assert not list(tmp_path.glob('.state.json.*'))


@pytest.mark.parametrize('text,match', [
    ('not json', 'not valid JSON'), ('[1, 2]', 'not an accel_selfcal calibrator state'),
    ('[' * 100_000 + ']' * 100_000, 'not valid JSON'),   # json's RecursionError
    (json.dumps({'format': 'other', 'version': 1, 'payload': {}}), 'not an accel_selfcal'),
    (json.dumps({'format': STATE_FORMAT, 'version': 1, 'payload': [1]}), 'has no payload'),
    (json.dumps({'format': STATE_FORMAT, 'version': 1}), 'has no payload'),
])
def test_unreadable_envelopes(tmp_path, text, match):
    path = tmp_path / 'state.json'
    path.write_text(text)
    with pytest.raises(StateError, match=match):
        StateStore(path).read()
    store = StateStore(path)
    assert store.load() is None and match.split()[0] in store.last_problem
    assert 'moved aside to' in store.last_problem and not path.exists()


def test_bytes_that_are_not_utf8_are_a_state_error(tmp_path):
    path = tmp_path / 'state.json'
    path.write_bytes(b'\xff\xfe{')
    with pytest.raises(StateError, match='cannot read'):
        StateStore(path).read()


def test_quarantine_names_never_collide(tmp_path):
    path = tmp_path / 'state.json'
    moved = []
    for k in range(3):
        path.write_text(str(k))
        moved.append(StateStore(path).quarantine('test'))
    assert len(set(moved)) == 3 and all(m.parent == tmp_path for m in moved)
    assert moved[0].name.startswith('state.json.corrupt-')
    stamp = moved[0].name[len('state.json.corrupt-'):]
    assert len(stamp) == 16 and stamp.endswith('Z') and stamp[8] == 'T'
    assert sorted(m.read_text() for m in moved) == ['0', '1', '2']
    assert StateStore(tmp_path / 'absent.json').quarantine() is None


def test_quarantine_suffixes_count_up_within_one_second(tmp_path, monkeypatch):
    import accel_selfcal.state_store as ss
    monkeypatch.setattr(ss.time, 'gmtime', lambda *a: time.struct_time(
        (2026, 1, 2, 3, 4, 5, 4, 2, 0)))
    path = tmp_path / 'state.json'
    names = []
    for k in range(3):
        path.write_text(str(k))
        names.append(StateStore(path).quarantine().name)
    assert names == ['state.json.corrupt-20260102T030405Z',
                     'state.json.corrupt-20260102T030405Z-1',
                     'state.json.corrupt-20260102T030405Z-2']


def test_a_folder_as_state_file_is_unusable(tmp_path):
    (tmp_path / 'dir.json').mkdir()
    store = StateStore(tmp_path / 'dir.json')
    for call in (store.read, store.load, lambda: store.save({}), store.quarantine):
        with pytest.raises(StateUnusable, match='is a folder'):
            call()
    assert (tmp_path / 'dir.json').is_dir()


def test_write_text_atomic_replaces_whole_files(tmp_path):
    path = tmp_path / 'rows.json'
    write_text_atomic(path, 'first')
    write_text_atomic(str(path), 'second')
    assert path.read_text() == 'second'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['rows.json']


def test_default_state_path_reads_the_process_environment(monkeypatch):
    monkeypatch.setenv('ROS_HOME', '/from/env')
    assert default_state_path('/n/c') == pathlib.Path('/from/env/accel_selfcal/n/c_state.json')


def test_the_file_is_written_with_sorted_keys_through_nested_new_folders(tmp_path):
    store = StateStore(tmp_path / 'a' / 'b' / 'state.json')
    store.save({'z': 1, 'a': {'y': 2, 'b': 3}})
    text = (tmp_path / 'a' / 'b' / 'state.json').read_text()
    assert text.index('"format"') < text.index('"payload"') < text.index('"saved_unix_s"') \
        < text.index('"version"')
    assert text.index('"a"') < text.index('"z"') and text.index('"b"') < text.index('"y"')


def test_a_failed_rename_leaves_no_temporary_file(tmp_path, monkeypatch):
    """The temporary file is ``.<name>.<random>.tmp`` in the state file's own folder (so
    the next locker recognises it) and is removed when the rename fails."""
    import accel_selfcal.state_store as ss
    seen = []

    def failing(src, dst):
        seen.append(pathlib.Path(src))
        assert pathlib.Path(src).read_text().startswith('{')
        raise OSError(28, 'No space left on device')
    monkeypatch.setattr(ss.os, 'replace', failing)
    store = StateStore(tmp_path / 'state.json')
    with pytest.raises(OSError, match='No space left'):
        store.save({'n': 1})
    (tmp,) = seen
    assert tmp.parent == tmp_path
    assert tmp.name.startswith('.state.json.') and tmp.name.endswith('.tmp')
    assert not tmp.exists() and not (tmp_path / 'state.json').exists()
    (tmp_path / 'state.json').write_text('{}')
    with pytest.raises(StateUnusable, match=r'is unusable \(unusable\) and cannot be moved '
                                            r'aside: No space left'):
        store.quarantine()
    with pytest.raises(StateUnusable, match=r'\(bad version\)'):
        store.quarantine('bad version')


def test_the_lock_file_and_when_no_lock_can_be_made(tmp_path, monkeypatch):
    import errno
    import accel_selfcal.state_store as ss
    store = StateStore(tmp_path / 'n1' / 'n2' / 'state.json')
    assert store.lock()                            # folders made on the way
    lock = tmp_path / 'n1' / 'n2' / 'state.json.lock'
    umask = os.umask(0)
    os.umask(umask)
    # only its owner may read or write it (issue 26 item 5: O_NOFOLLOW, mode 0600)
    assert os.stat(lock).st_mode & 0o777 == 0o600 & ~umask
    assert lock.read_text() == f'{os.getpid()}\n'
    store.unlock()

    def no_open(*a, **k):
        raise PermissionError(errno.EACCES, 'denied')
    monkeypatch.setattr(ss.os, 'open', no_open)
    assert StateStore(tmp_path / 'x' / 's.json').lock() is False
    monkeypatch.undo()

    # folders are made level by level with os.mkdir, private (0700: issue 26 item 5)
    def read_only(*a, **k):
        raise OSError(errno.EROFS, 'read-only file system')
    monkeypatch.setattr(ss.os, 'mkdir', read_only)
    assert StateStore(tmp_path / 'ro' / 's.json').lock() is False
    monkeypatch.undo()

    def other(*a, **k):
        raise OSError(errno.EIO, 'i/o error')
    monkeypatch.setattr(ss.os, 'mkdir', other)
    with pytest.raises(StateUnusable, match='cannot create'):
        StateStore(tmp_path / 'io' / 's.json').lock()


def test_a_bad_file_that_cannot_be_moved_names_why_it_is_bad(tmp_path, monkeypatch):
    import accel_selfcal.state_store as ss
    path = tmp_path / 'state.json'
    path.write_text('not json')
    monkeypatch.setattr(ss.os, 'replace', lambda a, b: (_ for _ in ()).throw(
        PermissionError(13, 'Permission denied')))
    with pytest.raises(StateUnusable, match=r'is unusable \(.*is not valid JSON.*\) and '
                                            r'cannot be moved aside'):
        StateStore(path).load()
