"""state_store.py by value, second part: the legacy default path and its adoption, a state
file's owner, the umask and the modes written, the refusals' names (make mutate's
survivors and the functions its run found no test for)."""
import os
import stat

import pytest

from accel_selfcal import state_store
from accel_selfcal.state_store import (adopt_legacy, default_state_path, legacy_state_path,
                                       StateLocked, StateStore, StateUnusable,
                                       write_text_atomic)


def _env(tmp_path):
    return {'ROS_HOME': str(tmp_path / 'ros')}


def test_legacy_path_flattens_the_namespace(tmp_path):
    env = _env(tmp_path)
    root = tmp_path / 'ros' / 'accel_selfcal'
    assert legacy_state_path('/robot/accel_calibrator', env) == \
        root / 'robot_accel_calibrator_state.json'
    assert legacy_state_path('//a//b/', env) == root / 'a_b_state.json'
    assert legacy_state_path('/', env) == root / 'calibrator_state.json'
    assert legacy_state_path('', env) == root / 'calibrator_state.json'
    # a plain name's legacy path is its default path (nothing to adopt)
    assert legacy_state_path('calib', env) == default_state_path('calib', env)


def _legacy(tmp_path, node, saved_by):
    path = legacy_state_path(node, _env(tmp_path))
    StateStore(path).save({'node': saved_by, 'n': 7})
    return path


def test_adopt_legacy_moves_the_nodes_own_file_into_a_private_folder(tmp_path):
    env = _env(tmp_path)
    old = _legacy(tmp_path, '/robot/accel_calibrator', '/robot/accel_calibrator')
    new = adopt_legacy('/robot/accel_calibrator', env)
    assert new == default_state_path('/robot/accel_calibrator', env)
    assert new.is_file() and not old.exists()
    assert StateStore(new).read() == {'node': '/robot/accel_calibrator', 'n': 7}
    assert stat.S_IMODE(new.parent.stat().st_mode) == 0o700


def test_adopt_legacy_leaves_what_is_not_the_nodes(tmp_path):
    env = _env(tmp_path)
    # saved by /robot_accel/calibrator, whose flattened name is the same: never taken
    old = _legacy(tmp_path, '/robot/accel_calibrator', '/robot_accel/calibrator')
    assert adopt_legacy('/robot/accel_calibrator', env) is None and old.is_file()
    # no node in the payload: not provably this node's
    StateStore(old).save({'n': 1})
    assert adopt_legacy('/robot/accel_calibrator', env) is None and old.is_file()
    # an empty payload
    StateStore(old).save({})
    assert adopt_legacy('/robot/accel_calibrator', env) is None and old.is_file()
    # an unreadable legacy file is left as it is
    old.write_text('not json')
    assert adopt_legacy('/robot/accel_calibrator', env) is None
    assert old.read_text() == 'not json'


def test_adopt_legacy_never_overwrites_a_new_file(tmp_path):
    env = _env(tmp_path)
    old = _legacy(tmp_path, '/r/c', '/r/c')
    new = default_state_path('/r/c', env)
    StateStore(new).save({'node': '/r/c', 'n': 99})
    assert adopt_legacy('/r/c', env) is None
    assert old.is_file() and StateStore(new).read()['n'] == 99


def test_adopt_legacy_with_no_file_or_a_plain_name(tmp_path):
    env = _env(tmp_path)
    assert adopt_legacy('/r/c', env) is None                    # nothing there
    legacy_state_path('/r/c', env).parent.mkdir(parents=True)
    legacy_state_path('/r/c', env).mkdir()                      # a folder, not a file
    assert adopt_legacy('/r/c', env) is None
    StateStore(default_state_path('plain', env)).save({'node': 'plain'})
    assert adopt_legacy('plain', env) is None                  # the same path: nothing moved
    assert default_state_path('plain', env).is_file()


def test_check_owner_refuses_another_nodes_state_and_unlocks(tmp_path):
    store = StateStore(tmp_path / 's.json')
    assert store.lock()
    with pytest.raises(StateUnusable) as err:
        store.check_owner({'node': '/a/calibrator'}, '/b/calibrator')
    assert str(err.value) == (f"{tmp_path / 's.json'} holds the calibration of "
                              '/a/calibrator, not /b/calibrator: give each calibrator its '
                              'own state_file')
    other = StateStore(tmp_path / 's.json')
    assert other.lock()        # the refused store let its lock go
    other.unlock()


@pytest.mark.parametrize('payload', [{'node': '/b/calibrator'}, {'n': 1}, None, [1, 2]])
def test_check_owner_passes_the_nodes_own_or_an_unnamed_payload(tmp_path, payload):
    store = StateStore(tmp_path / 's.json')
    assert store.lock()
    store.check_owner(payload, '/b/calibrator')
    with pytest.raises(StateLocked):   # still held by this store
        StateStore(tmp_path / 's.json').lock()
    store.unlock()


def test_umask_is_the_processes_own():
    old = os.umask(0o027)
    try:
        assert state_store._umask() == 0o027
        os.umask(0o002)
        assert state_store._umask() == 0o002
    finally:
        os.umask(old)


def test_umask_without_proc_is_022(monkeypatch):
    def no_proc(*args, **kwargs):
        raise OSError('no /proc')
    monkeypatch.setattr('builtins.open', no_proc)
    assert state_store._umask() == 0o022


@pytest.mark.parametrize('umask, mode, want', [(0o022, 0o666, 0o644), (0o002, 0o666, 0o664),
                                               (0o077, 0o666, 0o600), (0o022, 0o640, 0o640),
                                               (0o022, None, 0o600)])
def test_write_text_atomic_mode_less_the_umask(tmp_path, umask, mode, want):
    old = os.umask(umask)
    try:
        path = tmp_path / 'f.txt'
        if mode == 0o666:
            write_text_atomic(path, 'x')          # the default mode
        else:
            write_text_atomic(path, 'x', mode=mode)
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == want and path.read_text() == 'x'


def test_the_state_file_is_0600_whatever_the_umask(tmp_path):
    old = os.umask(0o002)
    try:
        StateStore(tmp_path / 's.json').save({'n': 1})
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / 's.json').stat().st_mode) == 0o600


def test_private_mkdir_makes_each_missing_level_0700(tmp_path):
    old = os.umask(0o022)
    try:
        state_store._private_mkdir(tmp_path / 'a' / 'b' / 'c')
        state_store._private_mkdir(tmp_path / 'a' / 'b' / 'c')    # there already: no error
    finally:
        os.umask(old)
    for level in ('a', 'a/b', 'a/b/c'):
        assert stat.S_IMODE((tmp_path / level).stat().st_mode) == 0o700


def test_trusted_uid_is_this_user_or_root():
    assert state_store._trusted_uid(os.geteuid()) and state_store._trusted_uid(0)
    assert not state_store._trusted_uid(os.geteuid() + 12345)
    assert not state_store._trusted_uid(1) or os.geteuid() == 1


@pytest.mark.parametrize('what', ['state file', 'lock file'])
def test_a_foreign_files_refusal_names_it_and_its_owner(tmp_path, monkeypatch, what):
    path = tmp_path / ('s.json' if what == 'state file' else 's.json.lock')
    path.write_text('{}')
    real = os.stat(path)
    fake = os.stat_result((real.st_mode, real.st_ino, real.st_dev, real.st_nlink,
                           real.st_uid + 4242, real.st_gid, real.st_size, 0, 0, 0))
    with pytest.raises(StateUnusable) as err:
        state_store._refuse_foreign(path, fake, what)
    assert str(err.value) == (f'{path}: the {what} belongs to uid {real.st_uid + 4242}, not '
                              f'this user ({os.geteuid()}); it is never read or written '
                              'through (remove it, or give state_file a folder of your own)')
    state_store._refuse_foreign(path, real, what)   # this user's: passes


def test_check_kind_and_lock_name_a_foreign_file_by_its_kind(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(state_store, '_refuse_foreign',
                        lambda path, info, what: calls.append((path, what)))
    store = StateStore(tmp_path / 's.json')
    (tmp_path / 's.json').write_text('{}')
    store.check_kind()
    assert calls == [(tmp_path / 's.json', 'state file')]
    calls.clear()
    assert store.lock()
    store.unlock()
    assert (tmp_path / 's.json.lock', 'lock file') in calls
    assert (tmp_path / 's.json', 'state file') in calls


def test_a_fifo_is_not_a_regular_file(tmp_path):
    os.mkfifo(tmp_path / 's.json')
    with pytest.raises(StateUnusable) as err:
        StateStore(tmp_path / 's.json').check_kind()
    assert str(err.value) == (f"{tmp_path / 's.json'} is not a regular file (a device node, "
                              'folder or FIFO is never used or moved aside); give state_file '
                              'a file path')


def test_a_new_store_has_no_problem_yet(tmp_path):
    assert StateStore(tmp_path / 's.json').last_problem is None
