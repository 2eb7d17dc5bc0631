"""The numba forms of core/kernels.py (imported only by it, only when numba is there).

Module-level functions so that numba's on-disk cache (``cache=True``) holds them across
processes. Each is the one-pass form of a numpy reference and equal to it bit for bit
(test/test_windows.py).
"""
from llvmlite import ir
import numba
from numba import types
from numba.extending import intrinsic
import numpy as np

from accel_selfcal.core.networks import lanes_for, MAX_NETWORK_WINDOW, midmean_network

jit = numba.njit(cache=True, nogil=True, error_model='numpy')
pjit = numba.njit(cache=True, nogil=True, error_model='numpy', parallel=True)
prange = numba.prange


@intrinsic
def _prefetch(typingctx, address):
    """Ask the CPU to fetch the cache line at ``address`` (an int), for reading; no result."""
    def codegen(context, builder, signature, args):
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = builder.module.declare_intrinsic(
            'llvm.prefetch', [i8p], ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]))
        builder.call(fn, [builder.inttoptr(args[0], i8p), ir.Constant(i32, 0),
                          ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()
    return types.void(types.intp), codegen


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
def _window_select(x, i, w, buf, vec_out, row):
    # the quickselect midmean of window i into vec_out[row]
    cut = w // 4
    keep = w - 2 * cut
    base = i * w
    for a in range(3):
        for t in range(w):
            buf[t] = float(x[base + t, a])
        if cut:
            _select(buf, 0, w - 1, cut)
            _select(buf, cut, w - 1, w - cut - 1)
        mid = buf[cut:w - cut]
        mid.sort()  # in place: summed in order, as the reference
        acc = 0.0
        for t in range(mid.shape[0]):
            acc += mid[t]
        vec_out[row, a] = acc / keep


@jit
def _window_deviation(x, i, w):
    base = i * w
    ww = float(w) * float(w)
    fw = float(w)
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
    return (d0 / ww + d1 / ww + d2 / ww) / 3.0


@jit
def _select_windows(x, w, lo, hi, scale, limit, dev_out, vec_out, flag):
    # windows lo .. hi - 1 one at a time: m_i, and the quickselect midmean of a candidate
    buf = np.empty(w)
    for i in range(lo, hi):
        dev = _window_deviation(x, i, w)
        dev_out[i] = dev
        flag[i] = dev / scale < limit
        if flag[i]:
            _window_select(x, i, w, buf, vec_out, i)


@jit
def _network_windows(x, w, lo, hi, scale, limit, dev_out, vec_out, flag, net_i, net_j,
                     lanes):
    # Windows lo .. hi - 1, lanes // 3 at a time, laid out (W, lanes): one lane per
    # window-axis. The sums, m_i and the comparator network all run across the lanes
    # (contiguous, vectorised), each lane still added in sample order (the numpy
    # reference's order). A candidate's vector goes to vec_out[i] (its window's row).
    cut = w // 4
    keep = float(w - 2 * cut)
    ww = float(w) * float(w)
    fw = float(w)
    per = lanes // 3
    tab = np.zeros((w, lanes))
    sums = np.empty(lanes)
    devs = np.empty(lanes)
    n_net = net_i.shape[0]
    address = x.ctypes.data
    row_bytes = x.strides[0] if x.strides[0] > 0 else 0
    for b0 in range(lo, hi, per):
        nb = min(per, hi - b0)
        nl = 3 * nb
        for q in range(nb):
            base = (b0 + q) * w
            for t in range(w):
                tab[t, 3 * q] = float(x[base + t, 0])
                tab[t, 3 * q + 1] = float(x[base + t, 1])
                tab[t, 3 * q + 2] = float(x[base + t, 2])
        for q in range(nl):
            sums[q] = 0.0
            devs[q] = 0.0
        for t in range(w):
            row = tab[t]
            for q in range(nl):
                sums[q] += row[q]
        for t in range(w):
            row = tab[t]
            for q in range(nl):
                devs[q] += abs(fw * row[q] - sums[q])
        found = False
        for q in range(nb):
            dev = (devs[3 * q] / ww + devs[3 * q + 1] / ww + devs[3 * q + 2] / ww) / 3.0
            dev_out[b0 + q] = dev
            flag[b0 + q] = dev / scale < limit
            found = found or flag[b0 + q]
        if not found:
            continue
        # the next block's rows are fetched from memory while the network runs
        nxt = min(hi, b0 + per) * w
        first_byte = address + nxt * row_bytes
        n_lines = (min(hi, b0 + 2 * per) * w - nxt) * row_bytes // 64
        per_comp = (n_lines + n_net - 1) // n_net if n_net else 0
        for e in range(n_net):
            for p in range(e * per_comp, min(n_lines, (e + 1) * per_comp)):
                _prefetch(first_byte + 64 * p)
            ri = tab[net_i[e]]
            rj = tab[net_j[e]]
            for q in range(nl):
                a = ri[q]
                b = rj[q]
                ri[q] = a if a < b else b
                rj[q] = b if a < b else a
        # the central half of every lane, added in order (t = cut, cut + 1, ...) across
        # the lanes at once (one lane's additions in a row would wait on each other)
        for q in range(nl):
            sums[q] = 0.0
        for t in range(cut, w - cut):
            row = tab[t]
            for q in range(nl):
                sums[q] += row[q]
        for q in range(nb):
            if flag[b0 + q]:
                vec_out[b0 + q, 0] = sums[3 * q] / keep
                vec_out[b0 + q, 1] = sums[3 * q + 1] / keep
                vec_out[b0 + q, 2] = sums[3 * q + 2] / keep


@jit
def _compact(flag, vec_out, idx_out, first):
    # the candidates' rows moved to the front, in window order (c <= i: forward is safe)
    c = 0
    for i in range(flag.shape[0]):
        if flag[i]:
            if c != i:
                vec_out[c, 0] = vec_out[i, 0]
                vec_out[c, 1] = vec_out[i, 1]
                vec_out[c, 2] = vec_out[i, 2]
            idx_out[c] = first + i
            c += 1
    return c


@jit
def _part(k, parts, p, unit):
    # window range of part p of ``parts``: whole blocks of ``unit`` windows
    blocks = (k + unit - 1) // unit
    lo = min(k, (blocks * p // parts) * unit)
    hi = min(k, (blocks * (p + 1) // parts) * unit)
    return lo, hi


@jit
def scan(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i, net_j, use_net,
         lanes):
    """Scan the k = len(x) // w whole windows of x (any numeric dtype, shape (n, 3)).

    dev_out[i] = m_i; windows with m_i / scale < limit get their midmean vector in
    vec_out[c] and their index (first + i) in idx_out[c] (vec_out has k rows). Returns c.
    """
    k = x.shape[0] // w
    flag = np.zeros(k, dtype=np.bool_)
    if use_net:
        _network_windows(x, w, 0, k, scale, limit, dev_out, vec_out, flag, net_i, net_j,
                         lanes)
    else:
        _select_windows(x, w, 0, k, scale, limit, dev_out, vec_out, flag)
    return _compact(flag, vec_out, idx_out, first)


@pjit
def scan_parallel(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i, net_j,
                  use_net, lanes, parts):
    """``scan`` with the windows cut into ``parts`` contiguous ranges run on threads.

    Every window is computed alone, as in ``scan``: the result is the same bit for bit
    whatever ``parts`` and the number of threads.
    """
    k = x.shape[0] // w
    flag = np.zeros(k, dtype=np.bool_)
    unit = lanes // 3
    for p in prange(parts):
        lo, hi = _part(k, parts, p, unit)
        if use_net:
            _network_windows(x, w, lo, hi, scale, limit, dev_out, vec_out, flag, net_i,
                             net_j, lanes)
        else:
            _select_windows(x, w, lo, hi, scale, limit, dev_out, vec_out, flag)
    return _compact(flag, vec_out, idx_out, first)


@jit
def _apply_rows(x, lo, hi, offset, sensitivity, matrix, has_matrix, out):
    o0, o1, o2 = offset[0], offset[1], offset[2]
    q0, q1, q2 = sensitivity[0], sensitivity[1], sensitivity[2]
    for i in range(lo, hi):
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


#: Rows per block of the flat (C-contiguous, no matrix) apply: its inner loop, over
#: 3 * APPLY_BLOCK contiguous values, is vectorised (the rows form's is not).
APPLY_BLOCK = 16


@jit
def _apply_flat(xf, lo, hi, off_t, sens_t, outf):
    # flat values lo .. hi - 1 (lo a multiple of the block), the block's pattern tiled
    size = off_t.shape[0]
    j = lo
    while j + size <= hi:
        for t in range(size):
            outf[j + t] = (float(xf[j + t]) - off_t[t]) / sens_t[t]
        j += size
    for t in range(j, hi):
        outf[t] = (float(xf[t]) - off_t[t - j]) / sens_t[t - j]


@jit
def apply(x, offset, sensitivity, matrix, has_matrix, out):
    """Write ``matrix @ ((x - offset) / sensitivity)`` per row of x into out (numpy order)."""
    _apply_rows(x, 0, x.shape[0], offset, sensitivity, matrix, has_matrix, out)


@jit
def apply_flat(xf, off_t, sens_t, outf):
    """``apply`` without a matrix on C-contiguous rows, flattened (the same values)."""
    _apply_flat(xf, 0, xf.shape[0], off_t, sens_t, outf)


@pjit
def apply_parallel(x, offset, sensitivity, matrix, has_matrix, out, parts):
    """``apply`` with the rows cut into ``parts`` ranges run on threads (same bits)."""
    n = x.shape[0]
    for p in prange(parts):
        _apply_rows(x, n * p // parts, n * (p + 1) // parts, offset, sensitivity, matrix,
                    has_matrix, out)


@pjit
def apply_flat_parallel(xf, off_t, sens_t, outf, parts):
    """``apply_flat`` with the blocks cut into ``parts`` ranges run on threads."""
    size = off_t.shape[0]
    blocks = (xf.shape[0] + size - 1) // size
    for p in prange(parts):
        lo = min(xf.shape[0], (blocks * p // parts) * size)
        hi = min(xf.shape[0], (blocks * (p + 1) // parts) * size)
        _apply_flat(xf, lo, hi, off_t, sens_t, outf)


_NETS = {}


def _net(w):
    if w not in _NETS:
        pairs = midmean_network(w) if w <= MAX_NETWORK_WINDOW else []
        _NETS[w] = (np.array([p[0] for p in pairs], dtype=np.int64),
                    np.array([p[1] for p in pairs], dtype=np.int64),
                    w <= MAX_NETWORK_WINDOW)
    return _NETS[w]


def scan_windows(x, w, scale, limit, dev_out, vec_out, idx_out, first, parts=1):
    """Scan the whole windows of ``x`` (see ``scan``), the comparator network chosen by W.

    ``parts`` > 1 runs ``scan_parallel`` (numba's threads; the same result bit for bit).
    """
    net_i, net_j, use_net = _net(w)
    if parts > 1:
        return scan_parallel(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i,
                             net_j, use_net, lanes_for(w), parts)
    return scan(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i, net_j,
                use_net, lanes_for(w))


def apply_rows(x, offset, sensitivity, matrix, has_matrix, out, parts=1):
    """Apply the map to the rows of ``x`` into ``out``; ``parts`` > 1 on numba's threads."""
    if not has_matrix and x.flags.c_contiguous and out.flags.c_contiguous:
        off_t = np.tile(np.asarray(offset, dtype=np.float64), APPLY_BLOCK)
        sens_t = np.tile(np.asarray(sensitivity, dtype=np.float64), APPLY_BLOCK)
        xf, outf = x.reshape(-1), out.reshape(-1)
        if parts > 1:
            apply_flat_parallel(xf, off_t, sens_t, outf, parts)
        else:
            apply_flat(xf, off_t, sens_t, outf)
    elif parts > 1:
        apply_parallel(x, offset, sensitivity, matrix, has_matrix, out, parts)
    else:
        apply(x, offset, sensitivity, matrix, has_matrix, out)


# -- the estimator's per-vector work (a few numbers per still window) ----------------------
@jit
def row_norms(g, out):
    """``out[i] = |g[i]|``, added as ``np.linalg.norm(g, axis=1)`` adds: (x^2 + y^2) + z^2."""
    for i in range(g.shape[0]):
        a = g[i, 0]
        b = g[i, 1]
        c = g[i, 2]
        out[i] = np.sqrt((a * a + b * b) + c * c)


@jit
def direction_bins(g, n, out):
    """``gravity.direction_bin`` of each row of g into out (the same index, in one pass)."""
    top = n - 1
    for i in range(g.shape[0]):
        m0 = abs(g[i, 0])
        m1 = abs(g[i, 1])
        m2 = abs(g[i, 2])
        axis = 0 if (m0 >= m1 and m0 >= m2) else (1 if m1 >= m2 else 2)
        major = g[i, axis]
        mag = abs(major)
        safe = mag if mag > 0 else 1.0
        face = 2 * axis + (1 if major < 0 else 0)
        cell1 = int((g[i, (axis + 1) % 3] / safe + 1.0) * 0.5 * n)
        cell2 = int((g[i, (axis + 2) % 3] / safe + 1.0) * 0.5 * n)
        cell1 = 0 if cell1 < 0 else (top if cell1 > top else cell1)
        cell2 = 0 if cell2 < 0 else (top if cell2 > top else cell2)
        out[i] = (face * n + cell1) * n + cell2


@jit
def bin_sums(indices, vectors, size, scale):
    """``gravity.BinSet.add_many``'s two robust passes and scatter, as its bincounts add.

    Every bin's sums run over the vectors in order (``np.bincount``'s order). Returns
    ``(weight, count, mean, m2)``; indices must lie in ``0 .. size - 1``.
    """
    n = indices.shape[0]
    ones = np.ones(n)
    wsum = np.zeros(size)
    mean = np.zeros((size, 3))
    for _ in range(2):
        wsum[:] = 0.0
        mean[:] = 0.0
        for i in range(n):
            b = indices[i]
            wi = ones[i]
            wsum[b] += wi
            mean[b, 0] += wi * vectors[i, 0]
            mean[b, 1] += wi * vectors[i, 1]
            mean[b, 2] += wi * vectors[i, 2]
        for b in range(size):
            d = wsum[b] if wsum[b] > 0 else 1.0
            mean[b, 0] /= d
            mean[b, 1] /= d
            mean[b, 2] /= d
        for i in range(n):
            b = indices[i]
            c0 = vectors[i, 0] - mean[b, 0]
            c1 = vectors[i, 1] - mean[b, 1]
            c2 = vectors[i, 2] - mean[b, 2]
            dist = np.sqrt((c0 * c0 + c1 * c1) + c2 * c2)
            ones[i] = 1.0 if dist <= scale else scale / max(dist, 1e-300)
    m2 = np.zeros((size, 3, 3))
    count = np.zeros(size, dtype=np.int64)
    for i in range(n):
        b = indices[i]
        wi = ones[i]
        c = (vectors[i, 0] - mean[b, 0], vectors[i, 1] - mean[b, 1],
             vectors[i, 2] - mean[b, 2])
        count[b] += 1
        for a in range(3):
            for e in range(a, 3):
                m2[b, a, e] += wi * c[a] * c[e]
    for b in range(size):
        for a in range(3):
            for e in range(a + 1, 3):
                m2[b, e, a] = m2[b, a, e]
    return wsum, count, mean, m2


@jit
def still_select(vectors, index, passive, offset, sensitivity, matrix, has_matrix, lo, hi):
    """Return the passive candidates' vectors whose norm under the map is in (lo, hi), in order.

    ``windows.still_vectors``'s selection in one pass: ``vectors[passive[index]]``, mapped
    row by row as ``apply`` maps, the norm added as ``row_norms`` adds.
    """
    out = np.empty((vectors.shape[0], 3))
    g = np.empty((1, 3))
    c = 0
    for r in range(vectors.shape[0]):
        if not passive[index[r]]:
            continue
        _apply_rows(vectors[r:r + 1], 0, 1, offset, sensitivity, matrix, has_matrix, g)
        a = g[0, 0]
        b = g[0, 1]
        e = g[0, 2]
        norm = np.sqrt((a * a + b * b) + e * e)
        if lo < norm < hi:
            out[c, 0] = vectors[r, 0]
            out[c, 1] = vectors[r, 1]
            out[c, 2] = vectors[r, 2]
            c += 1
    return out[:c]


# -- the signal written out: actipy's error before and after (signal_out.py) --------------
@jit
def _map_row(v0, v1, v2, offset, sensitivity, matrix, has_matrix):
    # one row as _apply_rows maps it (the same operations, the same order)
    g0 = (v0 - offset[0]) / sensitivity[0]
    g1 = (v1 - offset[1]) / sensitivity[1]
    g2 = (v2 - offset[2]) / sensitivity[2]
    if has_matrix:
        return (g0 * matrix[0, 0] + g1 * matrix[0, 1] + g2 * matrix[0, 2],
                g0 * matrix[1, 0] + g1 * matrix[1, 1] + g2 * matrix[1, 2],
                g0 * matrix[2, 0] + g1 * matrix[2, 1] + g2 * matrix[2, 2])
    return g0, g1, g2


@jit
def still_window_means(x, keep, has_keep, w, step, off_a, sens_a, mat_a, has_mat_a, off_b,
                       sens_b, mat_b, has_mat_b, sd_limit, means_after, means_before):
    """Return how many still windows ``signal_out.calibration_error_mg`` finds; one pass.

    Its numpy reference, row by row: ``x`` cut in blocks of ``step`` rows, each block's
    kept rows (``keep``, when ``has_keep``) in tumbling windows of ``w`` (a partial window
    at a block's end dropped); a window is still when every axis' sd under map A (the
    fit) is below ``sd_limit`` and every axis' mean is within +-2 g. For each, its mean
    under A and under map B (the input as found) go to ``means_after[c]`` and
    ``means_before[c]``. Sums are taken in row order, as numpy's ``mean(axis=1)`` of a
    (k, w, 3) array adds them, and the maps applied as ``apply`` applies them.
    """
    n = x.shape[0]
    g = np.empty((w, 3))
    rows = np.empty(w, dtype=np.int64)   # the window's rows of x
    c = 0
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        filled = 0
        for i in range(lo, hi):
            if has_keep and not keep[i]:
                continue
            g0, g1, g2 = _map_row(float(x[i, 0]), float(x[i, 1]), float(x[i, 2]), off_a,
                                  sens_a, mat_a, has_mat_a)
            g[filled, 0] = g0
            g[filled, 1] = g1
            g[filled, 2] = g2
            rows[filled] = i
            filled += 1
            if filled < w:
                continue
            filled = 0
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for t in range(w):
                s0 += g[t, 0]
                s1 += g[t, 1]
                s2 += g[t, 2]
            m0 = s0 / w
            m1 = s1 / w
            m2 = s2 / w
            if not (abs(m0) < 2.0 and abs(m1) < 2.0 and abs(m2) < 2.0):
                continue
            q0 = 0.0
            q1 = 0.0
            q2 = 0.0
            for t in range(w):
                d0 = g[t, 0] - m0
                d1 = g[t, 1] - m1
                d2 = g[t, 2] - m2
                q0 += d0 * d0
                q1 += d1 * d1
                q2 += d2 * d2
            if not (np.sqrt(q0 / w) < sd_limit and np.sqrt(q1 / w) < sd_limit
                    and np.sqrt(q2 / w) < sd_limit):
                continue
            b0 = 0.0
            b1 = 0.0
            b2 = 0.0
            for t in range(w):
                j = rows[t]
                v0, v1, v2 = _map_row(float(x[j, 0]), float(x[j, 1]), float(x[j, 2]), off_b,
                                      sens_b, mat_b, has_mat_b)
                b0 += v0
                b1 += v1
                b2 += v2
            means_after[c, 0] = m0
            means_after[c, 1] = m1
            means_after[c, 2] = m2
            means_before[c, 0] = b0 / w
            means_before[c, 1] = b1 / w
            means_before[c, 2] = b2 / w
            c += 1
    return c
