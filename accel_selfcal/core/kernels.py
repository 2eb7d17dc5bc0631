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

_STATE = {'tried': False, 'scan': None, 'apply': None, 'error': None}

#: Below this many samples the apply stays in numpy (nothing to gain, no import of numba).
MIN_APPLY_SAMPLES = 4096


#: Windows up to this length get their midmeans from a comparator network, longer ones
#: from a quickselect (a network grows as W log^2 W).
MAX_NETWORK_WINDOW = 128

#: Window-axes sorted side by side by the network (a multiple of 3).
LANES = 96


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
    scan, apply = _build()
    _STATE['scan'], _STATE['apply'] = scan, apply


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


def _build():
    import numba
    import numpy as np

    jit = numba.njit(cache=True, nogil=True, error_model='numpy')

    @jit
    def _select(buf, lo, hi, k):
        # Quickselect: afterwards buf[lo:k] <= buf[k] <= buf[k + 1:hi + 1].
        while hi > lo:
            mid = (lo + hi) >> 1
            # median of three into buf[mid], as the pivot
            if buf[mid] < buf[lo]:
                buf[mid], buf[lo] = buf[lo], buf[mid]
            if buf[hi] < buf[lo]:
                buf[hi], buf[lo] = buf[lo], buf[hi]
            if buf[hi] < buf[mid]:
                buf[hi], buf[mid] = buf[mid], buf[hi]
            pivot = buf[mid]
            i = lo
            j = hi
            while i <= j:
                while buf[i] < pivot:
                    i += 1
                while pivot < buf[j]:
                    j -= 1
                if i <= j:
                    buf[i], buf[j] = buf[j], buf[i]
                    i += 1
                    j -= 1
            if k <= j:
                hi = j
            elif k >= i:
                lo = i
            else:
                return

    @jit
    def _network_midmeans(x, w, cand, n_cand, net_i, net_j, vec_out, lanes):
        # Midmean of each axis of each candidate window, LANES window-axes at a time: the
        # samples are laid out (W, lanes) and a comparator network partitions every lane
        # into its cut smallest, central and cut largest values (min/max over all lanes
        # at once: vectorised, branch-free). Then the central rows are summed per lane.
        cut = w // 4
        keep = float(w - 2 * cut)
        per = lanes // 3
        tab = np.empty((w, lanes))
        n_net = net_i.shape[0]
        for b0 in range(0, n_cand, per):
            nb = min(per, n_cand - b0)
            for q in range(nb):
                base = cand[b0 + q] * w
                for t in range(w):
                    tab[t, 3 * q] = float(x[base + t, 0])
                    tab[t, 3 * q + 1] = float(x[base + t, 1])
                    tab[t, 3 * q + 2] = float(x[base + t, 2])
            for q in range(3 * nb, lanes):
                for t in range(w):
                    tab[t, q] = 0.0
            for c in range(n_net):
                ri = tab[net_i[c]]
                rj = tab[net_j[c]]
                for q in range(lanes):
                    a = ri[q]
                    b = rj[q]
                    ri[q] = a if a < b else b
                    rj[q] = b if a < b else a
            for q in range(3 * nb):
                acc = 0.0
                for t in range(cut, w - cut):
                    acc += tab[t, q]
                vec_out[b0 + q // 3, q % 3] = acc / keep

    @jit
    def _select_midmeans(x, w, cand, n_cand, vec_out):
        cut = w // 4
        keep = w - 2 * cut
        buf = np.empty(w)
        for c in range(n_cand):
            base = cand[c] * w
            for a in range(3):
                for t in range(w):
                    buf[t] = float(x[base + t, a])
                if cut:
                    _select(buf, 0, w - 1, cut)
                    _select(buf, cut, w - 1, w - cut - 1)
                mid = np.sort(buf[cut:w - cut])  # summed in order, as the reference
                acc = 0.0
                for t in range(mid.shape[0]):
                    acc += mid[t]
                vec_out[c, a] = acc / keep

    @jit
    def _deviations(x, w, scale, limit, dev_out, cand_out):
        k = x.shape[0] // w
        ww = float(w) * float(w)
        fw = float(w)
        c = 0
        for i in range(k):
            base = i * w
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for t in range(base, base + w):
                s0 += float(x[t, 0])
                s1 += float(x[t, 1])
                s2 += float(x[t, 2])
            d0 = 0.0
            d1 = 0.0
            d2 = 0.0
            for t in range(base, base + w):
                d0 += abs(fw * float(x[t, 0]) - s0)
                d1 += abs(fw * float(x[t, 1]) - s1)
                d2 += abs(fw * float(x[t, 2]) - s2)
            dev = (d0 / ww + d1 / ww + d2 / ww) / 3.0
            dev_out[i] = dev
            if dev / scale < limit:
                cand_out[c] = i
                c += 1
        return c

    @jit
    def scan(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i, net_j, use_net,
             lanes):
        """Scan the k = len(x) // w whole windows of x (any numeric dtype, shape (n, 3)).

        dev_out[i] = m_i; windows with m_i / scale < limit get their midmean vector in
        vec_out[c] and their index (first + i) in idx_out[c]. Returns the count c.
        """
        c = _deviations(x, w, scale, limit, dev_out, idx_out)
        if use_net:
            _network_midmeans(x, w, idx_out, c, net_i, net_j, vec_out, lanes)
        else:
            _select_midmeans(x, w, idx_out, c, vec_out)
        for q in range(c):
            idx_out[q] += first
        return c

    @jit
    def apply(x, offset, sensitivity, matrix, has_matrix, out):
        """out = matrix @ ((x - offset) / sensitivity) per row, the numpy reference's order."""
        o0, o1, o2 = offset[0], offset[1], offset[2]
        q0, q1, q2 = sensitivity[0], sensitivity[1], sensitivity[2]
        for i in range(x.shape[0]):
            g0 = (float(x[i, 0]) - o0) / q0
            g1 = (float(x[i, 1]) - o1) / q1
            g2 = (float(x[i, 2]) - o2) / q2
            if has_matrix:
                out[i, 0] = g0 * matrix[0, 0] + g1 * matrix[0, 1] + g2 * matrix[0, 2]
                out[i, 1] = g0 * matrix[1, 0] + g1 * matrix[1, 1] + g2 * matrix[1, 2]
                out[i, 2] = g0 * matrix[2, 0] + g1 * matrix[2, 1] + g2 * matrix[2, 2]
            else:
                out[i, 0] = g0
                out[i, 1] = g1
                out[i, 2] = g2

    nets = {}

    def scan_windows(x, w, scale, limit, dev_out, vec_out, idx_out, first):
        if w not in nets:
            pairs = midmean_network(w) if w <= MAX_NETWORK_WINDOW else []
            nets[w] = (np.array([p[0] for p in pairs], dtype=np.int64),
                       np.array([p[1] for p in pairs], dtype=np.int64),
                       w <= MAX_NETWORK_WINDOW)
        net_i, net_j, use_net = nets[w]
        return scan(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i, net_j,
                    use_net, LANES)

    return scan_windows, apply
