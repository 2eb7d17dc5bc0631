"""Compile the optional numba kernels once, at install, for the inputs the package takes.

numba compiles a kernel for each argument type (dtype and memory layout) on its first call
and keeps the machine code in its cache beside the source (``cache=True``). In a fresh
clone that cache is empty, so the first calibration of a session, and the first test run,
would pay about 30 s of compiling. ``make venv`` runs ``python -m accel_selfcal.core.warmup``
once, so it is paid there. What is warmed is the package's own public calls (the batch
pass, the map's apply, the estimator's steps) on small inputs of every dtype and layout a
reader hands them; nothing here changes a result. Without numba it does nothing.
"""
import sys
import time
from typing import Optional

import numpy as np
import numpy.typing as npt

from accel_selfcal.core import kernels
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.windows import scan_windows, still_vectors

#: The dtypes the readers hand the kernels: 8-bit counts (the ZSTAR, bags), 16-bit counts
#: (device files, other sensors) and floats in g or m/s^2 (CSV, Parquet, NumPy files).
DTYPES = (np.uint8, np.int16, np.float32, np.float64)


def _inputs(dtype: npt.DTypeLike, n: int) -> tuple[np.ndarray, ...]:
    """Return raw (n, 3) arrays of ``dtype`` in the layouts readers give.

    C order, Fortran order, a strided view (a column subset) and read-only (as a
    memory-mapped file is).
    """
    rng = np.random.default_rng(0)
    g = rng.normal(0.0, 0.02, (n, 3)) + np.array([0.0, 0.0, 1.0])
    raw = np.round(128.0 + 23.0 * g) if np.dtype(dtype).kind in 'iu' else g
    raw = raw.astype(dtype)
    wide = np.hstack([raw, raw[:, :1]])[:, :3]
    frozen = raw.copy()
    frozen.flags.writeable = False
    return raw, np.asfortranarray(raw), wide, frozen


#: The input sizes warmed, in samples. numba compiles per layout, and the layout a kernel
#: sees depends on the size: an array of whole windows (of 40 samples) within one block of
#: ``windows.CHUNK_SAMPLES`` is handed over as it is (Fortran order stays Fortran order),
#: a longer one in row slices (Fortran order becomes strided), and only a call of at least
#: ``kernels.MIN_PARALLEL_SAMPLES`` rows takes the threaded kernels. One size of each kind
#: (with one, at ``MIN_PARALLEL_SAMPLES``, the threaded scan and the Fortran-order scan were
#: left to the first test run: 22 s of compiling on a fresh clone).
SIZES = (300 * 40, 2 * kernels.MIN_PARALLEL_SAMPLES)


def warm(n: Optional[int] = None) -> tuple[int, float]:
    """Call every kernel once per dtype, layout, thread count and size; return ``(calls, s)``.

    ``n`` samples, or each of :data:`SIZES` (None). ``(0, 0.0)`` when numba is not
    installed or ``ACCEL_SELFCAL_KERNEL=numpy``. One and two threads
    (``ACCEL_SELFCAL_THREADS``): the threaded kernels are compiled apart.
    """
    if kernels.scan_kernel() is None:
        return 0, 0.0
    t0 = time.perf_counter()
    calls = 0
    for size in SIZES if n is None else (n,):
        calls += _warm_size(size)
    return calls, time.perf_counter() - t0


def _warm_size(n: int) -> int:
    import os
    calls = 0
    cal = CalibrationMap(np.full(3, 128.0), np.full(3, 23.0))
    tilted = CalibrationMap(np.full(3, 128.0), np.full(3, 23.0),
                            matrix=np.eye(3) + 0.01 * np.ones((3, 3)))
    before = os.environ.get('ACCEL_SELFCAL_THREADS')
    try:
        for threads in ('1', '2'):
            os.environ['ACCEL_SELFCAL_THREADS'] = threads
            for dtype in DTYPES:
                for raw in _inputs(dtype, n):
                    scan_windows(raw, 40, limit=0.06)
                    still_vectors(raw, 40, 1.2, cal)
                    cal.apply(raw)
                    tilted.apply(raw)
                    calls += 4
    finally:
        if before is None:
            os.environ.pop('ACCEL_SELFCAL_THREADS', None)
        else:
            os.environ['ACCEL_SELFCAL_THREADS'] = before
    # the calibrated signal's still-window errors (signal_out.calibration_error_mg)
    nk = kernels.compiled()
    for dtype in DTYPES:
        for raw in _inputs(dtype, n):
            means = np.empty((n // 40 + 1, 3))
            nk.still_window_means(raw, np.ones(n, dtype=bool), True, 40, 4000,
                                  cal.offset, cal.sensitivity, np.eye(3), False,
                                  cal.offset, cal.sensitivity, np.eye(3), False, 0.013,
                                  means, means.copy())
            calls += 1
    # the estimator's per-vector steps (direction bins, bin sums, norms) on float64 vectors
    from accel_selfcal.core.gravity import calibrate_gravity
    try:
        calibrate_gravity(_inputs(np.uint8, n)[0], 40, 1.2, CalibrationMap.nominal(4.0))
    except ValueError:   # (InsufficientDataError included) the steps ran; the fit may refuse
        pass
    return calls + 1


def main() -> int:
    """Warm the kernels and say so on standard error; exit 0."""
    calls, seconds = warm()
    if calls:
        print(f'numba kernels warmed: {calls} calls in {seconds:.1f} s ({kernels.status()})',
              file=sys.stderr)
    else:
        print(f'numba kernels not warmed: {kernels.status()}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
