"""kernels.preload: numba loaded in a thread beside a read, the same kernels after it."""
import pytest

from accel_selfcal.core import kernels


@pytest.fixture
def fresh_state(monkeypatch):
    """A kernels state as in a new process (restored after the test)."""
    monkeypatch.setattr(kernels, '_STATE', dict(kernels._STATE, tried=False, scan=None,
                                                apply=None, module=None, error=None))
    monkeypatch.delenv('ACCEL_SELFCAL_KERNEL', raising=False)
    return kernels._STATE


def test_preload_loads_what_the_caller_would(fresh_state):
    pytest.importorskip('numba', reason='numba not installed')
    thread = kernels.preload()
    assert thread is not None
    thread.join(120)
    assert fresh_state['tried'] and fresh_state['module'] is not None
    from accel_selfcal.core import _kernels_numba
    assert kernels.compiled() is _kernels_numba
    assert kernels.preload() is None   # loaded already: no second thread


def test_preload_is_off_when_numpy_is_asked_for(fresh_state, monkeypatch):
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    assert kernels.preload() is None
    assert not fresh_state['tried']


def test_an_error_in_the_thread_is_met_again_by_the_caller(fresh_state, monkeypatch):
    def broken():
        raise RuntimeError('broken numba')
    monkeypatch.setattr(kernels, '_load_locked', broken)
    thread = kernels.preload()
    thread.join(60)
    assert not fresh_state['tried']   # left for the caller, not silently numpy
    with pytest.raises(RuntimeError, match='broken numba'):
        kernels.compiled()
    assert fresh_state['tried'] and fresh_state['module'] is None


def test_a_fork_during_the_preload_waits_for_it(fresh_state, monkeypatch):
    # the cohort forks its workers: a child forked while the thread held the load's lock
    # would block on its first kernel for ever (the thread is not in the child)
    import os
    import threading
    import time
    started = threading.Event()

    def slow():
        started.set()
        time.sleep(0.5)
    monkeypatch.setattr(kernels, '_load_locked', slow)
    thread = kernels.preload()
    assert started.wait(10) and kernels._LOAD_LOCK.locked()
    pid = os.fork()
    if pid == 0:   # the child: the load is over and its lock free
        os._exit(0 if fresh_state['tried'] and not kernels._LOAD_LOCK.locked() else 1)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.01)
    else:
        os.kill(pid, 9)
        os.waitpid(pid, 0)
        pytest.fail('the forked child hung')
    assert os.waitstatus_to_exitcode(status) == 0
    assert not thread.is_alive() and kernels._PRELOAD == []


def test_the_fork_hook_is_registered_once(fresh_state, monkeypatch):
    calls = []
    monkeypatch.setattr(kernels, '_FORK_HOOK', [])
    monkeypatch.setattr(kernels.os, 'register_at_fork', lambda **kw: calls.append(kw))
    monkeypatch.setattr(kernels, '_load_locked', lambda: None)
    kernels.preload().join(10)
    monkeypatch.setitem(fresh_state, 'tried', False)
    kernels.preload().join(10)
    assert calls == [{'before': kernels.finish_preload}]


def test_an_error_in_the_thread_clears_what_it_had_set(fresh_state, monkeypatch):
    def half_loaded():
        kernels._STATE.update(scan='s', apply='a', module='m', error='e')
        raise RuntimeError('half loaded')
    monkeypatch.setattr(kernels, '_load_locked', half_loaded)
    kernels.preload().join(10)
    assert {k: fresh_state[k] for k in ('scan', 'apply', 'module', 'error', 'tried')} == \
        {'scan': None, 'apply': None, 'module': None, 'error': None, 'tried': False}


def test_the_preload_is_a_named_daemon_making_one_tiny_kernel_call(fresh_state, monkeypatch):
    calls = []

    class Kernels:
        @staticmethod
        def row_norms(g, out):
            calls.append((g.copy(), out.shape))
    monkeypatch.setattr(kernels, '_load_locked',
                        lambda: kernels._STATE.update(module=Kernels))
    thread = kernels.preload()
    thread.join(10)
    assert thread.name == 'accel_selfcal-kernels' and thread.daemon
    assert len(calls) == 1 and calls[0][0].shape == (1, 3) and not calls[0][0].any()
    assert calls[0][1] == (1,)
