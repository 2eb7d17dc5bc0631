"""Optional compiled kernels (numba) for the per-sample batch passes; numpy is the reference.

Two loops dominate an offline calibration of a long recording: the window scan (the
paper's deviation ``m_i`` per tumbling window and, for the windows still enough to be
gravity, the robust midmean vector) and the affine apply. Written in numpy each takes
several passes and temporaries; compiled they take one pass each over the samples.

The kernels are an accelerator only: :mod:`accel_selfcal.core.windows` and
:meth:`CalibrationMap.apply` hold the numpy reference they are tested against (equal to
1e-12 relative: only the order of the additions differs; bit-identical for integer-valued
input and for the apply). numba is imported on first use, never at import of the core.
``ACCEL_SELFCAL_KERNEL=numpy`` selects the reference everywhere; without numba installed it
is selected automatically. Compiled code is cached on disk (numba's ``cache=True``: beside
this file where writable, else numba's per-user cache, or ``NUMBA_CACHE_DIR``).

Threads: one by default. ``ACCEL_SELFCAL_THREADS=N`` (``0``: numba's thread count,
``NUMBA_NUM_THREADS`` or ``numba.set_num_threads``) cuts an input of at least
``MIN_PARALLEL_SAMPLES`` rows into one contiguous range of whole windows (rows for the
apply) per thread. Every window and every row is computed alone, so the result is the same
bit for bit whatever the thread count. One thread is the default because a static split
waits for its slowest thread: on a machine whose cores are busy with other processes (a
cohort's worker processes, the ROS graph, other jobs) two threads were measured several
times slower than one (bench/throughput.py prints both). Two cases run on one thread
whatever the setting: a call while another thread of the process is in a threaded kernel
(numba's workqueue layer takes one caller at a time), and a process forked after numba's
thread pool started (GNU OpenMP cannot start threads there; e.g. a ``ProcessPoolExecutor``
worker).
"""
import os
import threading

from typing import Any, Callable, Optional

import numpy as np
import numpy.typing as npt

_STATE: dict[str, Any] = {'tried': False, 'scan': None, 'apply': None, 'error': None,
                          'pid': None, 'module': None}
_THREAD_LOCK = threading.Lock()
#: Held while numba and the kernels are imported (:func:`preload` does it in a thread).
_LOAD_LOCK = threading.Lock()
#: The preload's thread while it runs: a fork waits for it (:func:`finish_preload`).
_PRELOAD: list[threading.Thread] = []
_FORK_HOOK: list[bool] = []


def finish_preload() -> None:
    """Wait for a running :func:`preload`; call it before forking workers.

    A child forked while the thread holds the load's lock (or numba's import locks, or
    logging's) would inherit them held by a thread it does not have, and block on its
    first kernel for ever; the cohort forks its workers. Waiting (about a second at most,
    once a process) gives the child the kernels loaded and no lock held. Every fork waits
    too (``os.register_at_fork``), but only after the hooks registered later than the
    preload's, logging's among them, have run: a caller that forks calls this first.
    """
    for thread in list(_PRELOAD):
        thread.join()


#: Below this many rows a kernel runs on one thread (starting threads costs more).
MIN_PARALLEL_SAMPLES = 1 << 16

#: Below this many still-window vectors the estimator's per-vector steps stay in numpy.
MIN_VECTOR_ROWS = 256

#: Below this many samples the apply stays in numpy (nothing to gain, no import of numba).
MIN_APPLY_SAMPLES = 4096


def supports(dtype: npt.DTypeLike) -> bool:
    """Return True if the kernels take arrays of ``dtype`` (native ints and float32/64)."""
    dtype = np.dtype(dtype)
    return dtype.isnative and (dtype.kind in 'iu' or dtype in (np.float32, np.float64))


def wanted() -> bool:
    """Return True unless ``ACCEL_SELFCAL_KERNEL`` asks for the numpy reference."""
    return os.environ.get('ACCEL_SELFCAL_KERNEL', 'auto').strip().lower() not in (
        'numpy', 'off', '0', 'none')


def threads() -> int:
    """Return the number of threads a large kernel call uses now (1 without numba)."""
    if not wanted():
        return 1
    _load()
    if _STATE['scan'] is None:
        return 1
    if _STATE['pid'] is not None and _STATE['pid'] != os.getpid():
        return 1  # forked after numba's thread pool started
    try:
        want = int(os.environ.get('ACCEL_SELFCAL_THREADS', '1'))
    except ValueError:
        want = 1
    if want == 1:
        return 1
    import numba
    _STATE['pid'] = os.getpid()  # numba's thread pool starts in this process
    have = numba.get_num_threads()
    return max(1, min(want, have) if want > 0 else have)


def _threaded(numba_fn, rows):
    """Call ``numba_fn(parts)`` on the threads when worth it, else with one part."""
    parts = threads() if rows >= MIN_PARALLEL_SAMPLES else 1
    if parts > 1 and _THREAD_LOCK.acquire(blocking=False):
        try:
            return numba_fn(parts)
        finally:
            _THREAD_LOCK.release()
    return numba_fn(1)


def _load():
    if _STATE['tried']:   # set once loading is over, either way (preload's thread too)
        return
    with _LOAD_LOCK:
        if _STATE['tried']:
            return
        try:
            _load_locked()
        finally:
            _STATE['tried'] = True


def _load_locked():
    try:
        import numba  # noqa: F401 - optional accelerator
    except ImportError as exc:  # the numpy reference is used instead
        _STATE['error'] = f'numba not importable: {exc}'
        return
    from accel_selfcal.core import _kernels_numba as nk

    def scan(x, w, scale, limit, dev_out, vec_out, idx_out, first):
        return _threaded(lambda parts: nk.scan_windows(
            x, w, scale, limit, dev_out, vec_out, idx_out, first, parts), x.shape[0])

    def apply(x, offset, sensitivity, matrix, has_matrix, out):
        return _threaded(lambda parts: nk.apply_rows(
            x, offset, sensitivity, matrix, has_matrix, out, parts), x.shape[0])

    _STATE['scan'], _STATE['apply'], _STATE['module'] = scan, apply, nk


def preload() -> Optional[threading.Thread]:
    """Import numba and load the cached kernels in a daemon thread; return it (or None).

    For a caller about to spend a while in a read that releases the GIL (pyarrow's decode,
    numpy's copies): numba's import and its first cached call (LLVM's start, about 0.4 s
    and 0.4 s of CPU here) then run beside it instead of after it. Nothing else changes:
    the kernels are the same, a caller that needs them first waits on the load's lock, and
    an error in the thread leaves the load to be tried again (and raise) in the caller.
    """
    if _STATE['tried'] or not wanted():
        return None
    if not _FORK_HOOK:   # after logging's own hook (it locks logging): this one runs first
        import logging  # noqa: F401 - imported so that its fork hook is registered before
        os.register_at_fork(before=finish_preload)
        _FORK_HOOK.append(True)

    def run() -> None:
        with _LOAD_LOCK:
            if _STATE['tried']:
                return
            try:
                _load_locked()
            except BaseException:  # noqa: B036 - left for the caller's own load to meet
                _STATE.update(scan=None, apply=None, module=None, error=None)
                return
            _STATE['tried'] = True
        nk = _STATE['module']
        if nk is not None:   # one tiny call: LLVM's start and the cache's first load
            try:
                nk.row_norms(np.zeros((1, 3)), np.empty(1))
            except Exception:  # noqa: BLE001 - the caller's own calls meet it again
                pass

    def tracked() -> None:
        try:
            run()
        finally:
            _PRELOAD.remove(thread)
    thread = threading.Thread(target=tracked, name='accel_selfcal-kernels', daemon=True)
    _PRELOAD.append(thread)
    thread.start()
    return thread


def compiled(rows: Optional[int] = None) -> Any:
    """Return the numba kernel module (for ``rows`` >= ``MIN_VECTOR_ROWS``), else None.

    The estimator's per-vector steps (``gravity.direction_bin``, ``BinSet.add_many``,
    ``calibration_error``) and the still-window norm band call its ``direction_bins``,
    ``bin_sums`` and ``row_norms``, each equal bit for bit to the numpy form it replaces.
    """
    if (rows is not None and rows < MIN_VECTOR_ROWS) or not wanted():
        return None
    _load()
    return _STATE['module']


def row_norms(g: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Return ``np.linalg.norm(g, axis=1)`` of an (N, 3) array (compiled when long)."""
    g = np.asarray(g)
    nk = compiled(g.shape[0]) if (g.ndim == 2 and g.shape[1] == 3 and g.dtype.isnative
                                  and g.dtype == np.float64) else None
    if nk is None:
        return np.linalg.norm(g, axis=1)
    out = np.empty(g.shape[0])
    nk.row_norms(g, out)
    return out


def scan_kernel() -> Optional[Callable[..., Any]]:
    """Return the compiled window scan, or None (numba absent or not wanted)."""
    if not wanted():
        return None
    _load()
    return _STATE['scan']


def apply_kernel() -> Optional[Callable[..., Any]]:
    """Return the compiled affine apply, or None (numba absent or not wanted)."""
    if not wanted():
        return None
    _load()
    return _STATE['apply']


def status() -> str:
    """Return ``'numba <version>'`` when the kernels are in use, else why not."""
    if not wanted():
        return 'numpy (ACCEL_SELFCAL_KERNEL)'
    _load()
    if _STATE['scan'] is None:
        return f"numpy ({_STATE['error']})"
    import numba
    return f'numba {numba.__version__}, {threads()} thread(s)'
