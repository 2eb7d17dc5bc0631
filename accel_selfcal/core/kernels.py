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
"""
import os

import numpy as np

_STATE = {'tried': False, 'scan': None, 'apply': None, 'error': None}

#: Below this many samples the apply stays in numpy (nothing to gain, no import of numba).
MIN_APPLY_SAMPLES = 4096


#: Windows up to this length get their midmeans from a comparator network, longer ones
#: from a quickselect (a network grows as W log^2 W).
MAX_NETWORK_WINDOW = 1024


def lanes_for(w):
    """Return how many window-axes the kernel lays side by side for windows of ``w``.

    A multiple of 3 (whole windows), the block (``w x lanes`` float64) about 60 kB: in the
    first-level caches for the sums and the comparator network.
    """
    return 3 * max(8, min(64, 2400 // max(int(w), 1)))


def midmean_network(w):
    """Return comparators ``(i, j)``, i < j, that split ``w`` values into the midmean's groups.

    Applied in order (``x[i], x[j] = min, max``), positions ``0 .. w//4 - 1`` end up holding
    the ``w//4`` smallest values, ``w - w//4 ..`` the largest (in no particular order) and
    the middle the central half, sorted (so that its sum, in order, is the numpy
    reference's bit for bit). Batcher's odd-even merge sort for the next power of two, less
    the comparators that touch padding (+inf beyond ``w`` never moves) and, from the end
    backwards, those within the lowest or the highest group whose outputs are not read
    again.
    """
    n = 1
    while n < w:
        n *= 2
    net = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (p * 2) == (i + j + k) // (p * 2) and i + j + k < w:
                        net.append((i + j, i + j + k))
            k //= 2
        p *= 2
    cut = w // 4

    def group(t):
        return 0 if t < cut else (1 if t < w - cut else 2)

    kept, touched = [], set()
    for i, j in reversed(net):
        if group(i) == group(j) != 1 and i not in touched and j not in touched:
            continue
        kept.append((i, j))
        touched.update((i, j))
    return kept[::-1]


def supports(dtype):
    """Return True if the kernels take arrays of ``dtype`` (native ints and float32/64)."""
    dtype = np.dtype(dtype)
    return dtype.isnative and (dtype.kind in 'iu' or dtype in (np.float32, np.float64))


def wanted():
    """Return True unless ``ACCEL_SELFCAL_KERNEL`` asks for the numpy reference."""
    return os.environ.get('ACCEL_SELFCAL_KERNEL', 'auto').strip().lower() not in (
        'numpy', 'off', '0', 'none')


def _load():
    if _STATE['tried']:
        return
    _STATE['tried'] = True
    try:
        import numba  # noqa: F401 - optional accelerator
    except ImportError as exc:  # the numpy reference is used instead
        _STATE['error'] = f'numba not importable: {exc}'
        return
    from accel_selfcal.core import _kernels_numba
    _STATE['scan'], _STATE['apply'] = _kernels_numba.scan_windows, _kernels_numba.apply


def scan_kernel():
    """Return the compiled window scan, or None (numba absent or not wanted)."""
    if not wanted():
        return None
    _load()
    return _STATE['scan']


def apply_kernel():
    """Return the compiled affine apply, or None (numba absent or not wanted)."""
    if not wanted():
        return None
    _load()
    return _STATE['apply']


def status():
    """Return ``'numba <version>'`` when the kernels are in use, else why not."""
    if not wanted():
        return 'numpy (ACCEL_SELFCAL_KERNEL)'
    _load()
    if _STATE['scan'] is None:
        return f"numpy ({_STATE['error']})"
    import numba
    return f'numba {numba.__version__}'
