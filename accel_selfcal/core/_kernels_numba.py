"""The numba forms of core/kernels.py (imported only by it, only when numba is there).

Module-level functions so that numba's on-disk cache (``cache=True``) holds them across
processes. Each is the one-pass form of a numpy reference and equal to it bit for bit
(test/test_windows.py).
"""
import numba
import numpy as np

from accel_selfcal.core.kernels import lanes_for, MAX_NETWORK_WINDOW, midmean_network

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
            mid = buf[cut:w - cut]
            mid.sort()  # in place: summed in order, as the reference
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
def _fused_network_scan(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i, net_j,
                        lanes):
    # Windows lanes // 3 at a time, laid out (W, lanes): one lane per window-axis. The
    # sums, m_i and the comparator network all run across the lanes (contiguous,
    # vectorised), each lane still added in sample order (the numpy reference's order).
    k = x.shape[0] // w
    cut = w // 4
    keep = float(w - 2 * cut)
    ww = float(w) * float(w)
    fw = float(w)
    per = lanes // 3
    tab = np.zeros((w, lanes))
    sums = np.empty(lanes)
    devs = np.empty(lanes)
    cand = np.empty(per, dtype=np.bool_)
    n_net = net_i.shape[0]
    c = 0
    for b0 in range(0, k, per):
        nb = min(per, k - b0)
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
            cand[q] = dev / scale < limit
            found = found or cand[q]
        if not found:
            continue
        for e in range(n_net):
            ri = tab[net_i[e]]
            rj = tab[net_j[e]]
            for q in range(nl):
                a = ri[q]
                b = rj[q]
                ri[q] = a if a < b else b
                rj[q] = b if a < b else a
        for q in range(nb):
            if cand[q]:
                for a in range(3):
                    acc = 0.0
                    for t in range(cut, w - cut):
                        acc += tab[t, 3 * q + a]
                    vec_out[c, a] = acc / keep
                idx_out[c] = first + b0 + q
                c += 1
    return c


@jit
def scan(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i, net_j, use_net,
         lanes):
    """Scan the k = len(x) // w whole windows of x (any numeric dtype, shape (n, 3)).

    dev_out[i] = m_i; windows with m_i / scale < limit get their midmean vector in
    vec_out[c] and their index (first + i) in idx_out[c]. Returns the count c.
    """
    if use_net:
        return _fused_network_scan(x, w, scale, limit, dev_out, vec_out, idx_out, first,
                                   net_i, net_j, lanes)
    c = _deviations(x, w, scale, limit, dev_out, idx_out)
    _select_midmeans(x, w, idx_out, c, vec_out)
    for q in range(c):
        idx_out[q] += first
    return c


@jit
def apply(x, offset, sensitivity, matrix, has_matrix, out):
    """Write ``matrix @ ((x - offset) / sensitivity)`` per row of x into out (numpy order)."""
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


_NETS = {}


def scan_windows(x, w, scale, limit, dev_out, vec_out, idx_out, first):
    """Scan the whole windows of ``x`` (see ``scan``), the comparator network chosen by W."""
    if w not in _NETS:
        pairs = midmean_network(w) if w <= MAX_NETWORK_WINDOW else []
        _NETS[w] = (np.array([p[0] for p in pairs], dtype=np.int64),
                    np.array([p[1] for p in pairs], dtype=np.int64),
                    w <= MAX_NETWORK_WINDOW)
    net_i, net_j, use_net = _NETS[w]
    return scan(x, w, scale, limit, dev_out, vec_out, idx_out, first, net_i, net_j,
                use_net, lanes_for(w))
