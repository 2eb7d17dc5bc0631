"""core/kernels.py's choices by value: which dtypes, which env values, how many threads, which
path a call takes and what status() says (from make mutate's survivors)."""
import os

import numpy as np
import pytest

from accel_selfcal.core import kernels


@pytest.fixture
def numba_loaded():
    pytest.importorskip('numba')
    assert kernels.scan_kernel() is not None, kernels.status()


@pytest.mark.parametrize('dtype, ok', [
    (np.uint8, True), (np.int8, True), (np.int16, True), (np.uint16, True), (np.int32, True),
    (np.int64, True), (np.uint64, True), (np.float32, True), (np.float64, True),
    (np.float16, False), (bool, False), ('>f8', False), ('>i2', False), (np.complex128, False),
    (object, False), ('<f8', True)])
def test_supports(dtype, ok):
    assert kernels.supports(dtype) is ok


@pytest.mark.parametrize('value, want', [
    (None, True), ('auto', True), ('numba', True), ('1', True), ('numpy', False),
    (' NumPy ', False), ('off', False), ('OFF', False), ('0', False), ('none', False)])
def test_wanted_reads_the_environment(monkeypatch, value, want):
    if value is None:
        monkeypatch.delenv('ACCEL_SELFCAL_KERNEL', raising=False)
    else:
        monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', value)
    assert kernels.wanted() is want
    if not want:
        assert kernels.scan_kernel() is None and kernels.apply_kernel() is None
        assert kernels.compiled() is None and kernels.compiled(10 ** 6) is None
        assert kernels.threads() == 1
        assert kernels.status() == 'numpy (ACCEL_SELFCAL_KERNEL)'


def test_status_and_threads_without_numba(monkeypatch):
    monkeypatch.delenv('ACCEL_SELFCAL_KERNEL', raising=False)
    monkeypatch.setitem(kernels._STATE, 'tried', True)
    monkeypatch.setitem(kernels._STATE, 'scan', None)
    monkeypatch.setitem(kernels._STATE, 'error', 'numba not importable: gone')
    monkeypatch.setenv('ACCEL_SELFCAL_THREADS', '2')
    assert kernels.status() == 'numpy (numba not importable: gone)'
    assert kernels.threads() == 1


def test_threads_by_setting_and_process(monkeypatch, numba_loaded):
    # numba's own count faked: asking numba starts its thread pool, which a process forked
    # from a pool-holding parent (mutmut's workers) cannot
    import numba
    have = 4
    monkeypatch.setattr(numba, 'get_num_threads', lambda: have)
    monkeypatch.delenv('ACCEL_SELFCAL_KERNEL', raising=False)
    monkeypatch.setitem(kernels._STATE, 'pid', None)
    for value, want in ((None, 1), ('1', 1), ('x', 1), ('2', min(2, have)), ('0', have),
                        ('-3', have), (str(have + 5), have)):
        if value is None:
            monkeypatch.delenv('ACCEL_SELFCAL_THREADS', raising=False)
        else:
            monkeypatch.setenv('ACCEL_SELFCAL_THREADS', value)
        assert kernels.threads() == want, value
    # in this process (the pool's): as asked; in a process forked after it started: one
    monkeypatch.setenv('ACCEL_SELFCAL_THREADS', '0')
    monkeypatch.setitem(kernels._STATE, 'pid', os.getpid())
    assert kernels.threads() == have
    monkeypatch.setitem(kernels._STATE, 'pid', os.getpid() + 1)
    assert kernels.threads() == 1
    assert kernels.status() == f'numba {numba.__version__}, 1 thread(s)'
    monkeypatch.setitem(kernels._STATE, 'pid', os.getpid())
    assert kernels.status() == f'numba {numba.__version__}, {have} thread(s)'


def test_threaded_splits_only_long_inputs_and_one_caller_at_a_time(monkeypatch, numba_loaded):
    import numba
    monkeypatch.setattr(numba, 'get_num_threads', lambda: 2)
    monkeypatch.setitem(kernels._STATE, 'pid', os.getpid())
    monkeypatch.setenv('ACCEL_SELFCAL_THREADS', '2')
    seen = []

    def fn(parts):
        seen.append(parts)
        return parts
    assert kernels._threaded(fn, kernels.MIN_PARALLEL_SAMPLES - 1) == 1
    assert kernels._threaded(fn, kernels.MIN_PARALLEL_SAMPLES) == 2
    assert not kernels._THREAD_LOCK.locked()
    # another thread is in a threaded kernel: this call runs on one thread at once (it
    # must not wait for the lock)
    import threading
    got = []
    with kernels._THREAD_LOCK:
        caller = threading.Thread(
            target=lambda: got.append(kernels._threaded(fn, kernels.MIN_PARALLEL_SAMPLES)))
        caller.start()
        caller.join(timeout=5.0)
        waited = caller.is_alive()
    caller.join()
    assert not waited and got == [1]
    monkeypatch.setenv('ACCEL_SELFCAL_THREADS', '1')
    assert kernels._threaded(fn, 10 * kernels.MIN_PARALLEL_SAMPLES) == 1
    assert seen == [1, 2, 1, 1]


def test_compiled_only_for_enough_rows(monkeypatch, numba_loaded):
    monkeypatch.delenv('ACCEL_SELFCAL_KERNEL', raising=False)
    assert kernels.compiled(kernels.MIN_VECTOR_ROWS - 1) is None
    nk = kernels.compiled(kernels.MIN_VECTOR_ROWS)
    assert nk is not None and kernels.compiled() is nk and hasattr(nk, 'row_norms')


def test_row_norms_compiled_and_not(monkeypatch, numba_loaded):
    rng = np.random.default_rng(2)
    for n in (kernels.MIN_VECTOR_ROWS - 1, kernels.MIN_VECTOR_ROWS, 1000):
        g = rng.normal(size=(n, 3))
        got = kernels.row_norms(g)
        assert got.shape == (n,) and got.dtype == np.float64
        assert np.array_equal(got, np.linalg.norm(g, axis=1))
        for other in (g.astype(np.float32), g.astype('>f8'), np.asfortranarray(g),
                      g.tolist()):
            np.testing.assert_array_equal(kernels.row_norms(other),
                                          np.linalg.norm(np.asarray(other), axis=1))
    g4 = rng.normal(size=(300, 4))
    assert np.array_equal(kernels.row_norms(g4), np.linalg.norm(g4, axis=1))
    with pytest.raises(np.exceptions.AxisError):
        kernels.row_norms(rng.normal(size=3))   # one vector: numpy's own refusal


def _fresh_state(monkeypatch):
    for key, value in (('tried', False), ('scan', None), ('apply', None), ('error', None),
                       ('module', None)):
        monkeypatch.setitem(kernels._STATE, key, value)


def test_load_once_and_its_wrappers_give_the_numpy_numbers(monkeypatch, numba_loaded):
    # the kernels are loaded on first use in a process (here made the first again)
    from accel_selfcal.core import _kernels_numba
    from accel_selfcal.core.calibration import CalibrationMap
    from accel_selfcal.core.windows import scan_windows
    monkeypatch.delenv('ACCEL_SELFCAL_KERNEL', raising=False)
    _fresh_state(monkeypatch)
    scan = kernels.scan_kernel()
    assert scan is not None and kernels._STATE['tried'] is True
    assert kernels.apply_kernel() is kernels._STATE['apply'] is not None
    assert kernels._STATE['module'] is _kernels_numba and kernels.compiled() is _kernels_numba
    assert kernels._STATE['error'] is None
    kernels._load()
    assert kernels.scan_kernel() is scan                  # loaded once, not again
    rng = np.random.default_rng(4)
    raw = 128 + rng.normal(0, 1, (4000, 3)) * np.repeat(rng.uniform(0.1, 5, 100), 40)[:, None]
    for block in (raw, np.clip(np.round(raw), 0, 255).astype(np.uint8)):
        fast = scan_windows(block, 40, scale=23.0, limit=0.05, kernel=True)
        ref = scan_windows(block, 40, scale=23.0, limit=0.05, kernel=False)
        assert 0 < ref.index.size < 100
        assert np.array_equal(fast.index, ref.index)
        np.testing.assert_allclose(fast.deviation, ref.deviation, rtol=1e-12)
        np.testing.assert_allclose(fast.vectors, ref.vectors, rtol=1e-12)
    cal = CalibrationMap([128.0, 127.0, 129.0], [23.0, -22.0, 24.0],
                         matrix=[[1.0, 0.02, 0.0], [0.0, 1.0, -0.01], [0.01, 0.0, 0.99]])
    long = np.asfortranarray(raw)
    want = ((raw - cal.offset) / cal.sensitivity) @ cal.matrix.T
    np.testing.assert_allclose(cal.apply(long), want, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(cal.replace(matrix=None).apply(long),
                               (raw - cal.offset) / cal.sensitivity, rtol=1e-13, atol=1e-13)


def test_without_numba_the_reason_is_kept(monkeypatch):
    import sys
    monkeypatch.delenv('ACCEL_SELFCAL_KERNEL', raising=False)
    _fresh_state(monkeypatch)
    monkeypatch.setitem(sys.modules, 'numba', None)       # import numba fails
    assert kernels.scan_kernel() is None and kernels.apply_kernel() is None
    assert kernels.compiled() is None and kernels.threads() == 1
    assert kernels._STATE['tried'] is True
    assert kernels._STATE['error'].startswith('numba not importable: ')
    assert kernels.status() == f"numpy ({kernels._STATE['error']})"


def test_the_wrappers_pass_the_thread_split_on(monkeypatch, numba_loaded):
    import numba
    from accel_selfcal.core import _kernels_numba as nk
    monkeypatch.setattr(numba, 'get_num_threads', lambda: 2)
    monkeypatch.setenv('ACCEL_SELFCAL_THREADS', '2')
    monkeypatch.setitem(kernels._STATE, 'pid', os.getpid())
    _fresh_state(monkeypatch)
    seen = []
    monkeypatch.setattr(nk, 'scan_windows', lambda *a, **k: seen.append(('scan', a[-1])))
    applied = []
    monkeypatch.setattr(nk, 'apply_rows', lambda *a, **k: seen.append(('apply', a[-1]))
                        or applied.append(a))
    n = kernels.MIN_PARALLEL_SAMPLES
    x = np.zeros((n, 3))
    kernels.scan_kernel()(x, 4, 1.0, 1.0, None, None, None, 0)
    args = (object(), object(), object(), object(), object())   # offset ... out, as given
    kernels.apply_kernel()(x, *args)
    kernels.scan_kernel()(x[:n - 1], 4, 1.0, 1.0, None, None, None, 0)
    assert seen == [('scan', 2), ('apply', 2), ('scan', 1)]
    assert applied[0][0] is x and applied[0][1:6] == args
