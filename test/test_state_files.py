"""issue 15 items 1, 2 and 9: the state file's lock, stale temp files, links and odd paths."""
import os
import subprocess
import sys

import pytest

from accel_selfcal.state_store import StateLocked, StateStore, StateUnusable


def test_second_store_on_the_same_file_is_refused(tmp_path):
    first = StateStore(tmp_path / 'state.json')
    assert first.lock()
    second = StateStore(tmp_path / 'state.json')
    with pytest.raises(StateLocked, match=f'pid {os.getpid()}'):
        second.lock()
    first.unlock()
    assert second.lock()
    second.unlock()


def test_lock_held_by_another_process_and_freed_by_its_death(tmp_path):
    path = tmp_path / 'state.json'
    code = ('import sys, time; from accel_selfcal.state_store import StateStore; '
            f's = StateStore({str(path)!r}); s.lock(); print("locked", flush=True); '
            'time.sleep(60)')
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'locked'
        with pytest.raises(StateLocked, match=f'pid {proc.pid}'):
            StateStore(path).lock()
    finally:
        proc.kill()   # kill -9 frees an flock: no stale lock survives a crash
        proc.wait()
    assert StateStore(path).lock()


def test_stale_temp_files_removed_under_the_lock(tmp_path):
    path = tmp_path / 'state.json'
    stale = [tmp_path / '.state.json.abc123.tmp', tmp_path / '.state.json.zz.tmp']
    for p in stale:
        p.write_text('{"half": ')
    other = tmp_path / '.other.json.x.tmp'
    other.write_text('not ours')
    store = StateStore(path)
    assert store.lock()
    assert sorted(store.removed_tmp) == sorted(p.name for p in stale)
    assert not any(p.exists() for p in stale) and other.exists()


def test_symlinked_state_file_written_through(tmp_path):
    real = tmp_path / 'real' / 'state.json'
    real.parent.mkdir()
    link = tmp_path / 'state.json'
    link.symlink_to(real)
    store = StateStore(link)
    store.save({'n': 1})
    assert link.is_symlink() and real.is_file()
    store.save({'n': 2})
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert StateStore(real).load() == {'n': 2}
    real.write_text('garbage')
    assert store.load() is None        # the target is moved aside, the link stays
    assert link.is_symlink() and list(real.parent.glob('state.json.corrupt-*'))


@pytest.mark.parametrize('path', ['/dev/null', '/dev/zero'])
def test_device_node_refused_and_never_renamed(path):
    before = os.stat(path)
    store = StateStore(path)
    for call in (store.load, store.lock, lambda: store.save({'n': 1}), store.quarantine):
        with pytest.raises(StateUnusable, match='not a regular file'):
            call()
    after = os.stat(path)
    assert (after.st_ino, after.st_rdev) == (before.st_ino, before.st_rdev)


def test_folder_as_state_file_refused(tmp_path):
    (tmp_path / 'state.json').mkdir()
    with pytest.raises(StateUnusable, match='folder'):
        StateStore(tmp_path / 'state.json').load()
    assert (tmp_path / 'state.json').is_dir()


def test_parent_is_a_regular_file(tmp_path):
    (tmp_path / 'plain').write_text('x')
    store = StateStore(tmp_path / 'plain' / 'state.json')
    with pytest.raises(StateUnusable, match='not a folder'):
        store.load()
    with pytest.raises(StateUnusable, match='not a folder'):
        store.lock()


def test_unusable_and_unmovable_file(tmp_path, monkeypatch):
    path = tmp_path / 'state.json'
    path.write_text('garbage')

    def refuse(src, dst):
        raise PermissionError(13, 'Permission denied')
    monkeypatch.setattr(os, 'replace', refuse)   # a folder not writable (tests run as root)
    with pytest.raises(StateUnusable, match='cannot be moved aside: Permission denied'):
        StateStore(path).load()
    assert path.read_text() == 'garbage'
