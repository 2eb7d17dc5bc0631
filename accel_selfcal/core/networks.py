"""Comparator networks for the compiled window scan's midmean (core/_kernels_numba.py).

Which pairs of a window's ``W`` samples to compare-and-swap so that the central half ends
up sorted between the lowest and the highest quarter (:func:`midmean_network`), and how
many window-axes the kernel lays side by side (:func:`lanes_for`). Pure Python, no numba:
:mod:`accel_selfcal.core.kernels` (the dispatcher) and :mod:`._kernels_numba` (the
compiled code) both import it, so neither imports the other's module at import time.
"""

#: Windows up to this length get their midmeans from a comparator network, longer ones
#: from a quickselect (a network grows as W log^2 W).
MAX_NETWORK_WINDOW = 1024


def lanes_for(w: int) -> int:
    """Return how many window-axes the kernel lays side by side for windows of ``w``.

    A multiple of 3 (whole windows): 32 to 64 windows, the block (``w x lanes`` float64)
    about 30 kB at ``W = 40``, in the first-level data cache (48 kB here) for the sums and
    the comparator network; longer windows keep 32 (fewer lanes made each comparator's
    loop too short to pay for itself: measured at ``W = 200``).
    """
    return 3 * max(32, min(64, 1280 // max(int(w), 1)))


def midmean_network(w: int) -> list[tuple[int, int]]:
    """Return comparators ``(i, j)``, i < j, that split ``w`` values into the midmean's groups.

    Applied in order (``x[i], x[j] = min, max``), positions ``0 .. w//4 - 1`` end up holding
    the ``w//4`` smallest values, ``w - w//4 ..`` the largest (in no particular order) and
    the middle the central half, sorted (so that its sum, in order, is the numpy
    reference's bit for bit). The shorter of two of Batcher's sorting networks (the
    odd-even merge sort for the next power of two, less the comparators that touch padding:
    +inf beyond ``w`` never moves; and the merge exchange for ``w`` itself, Knuth's
    algorithm 5.2.2M), less, from the end backwards, the comparators within the lowest or
    the highest group whose outputs are not read again.
    """
    return min((_pruned(net, w) for net in (_odd_even_merge(w), _merge_exchange(w))), key=len)


def _odd_even_merge(w):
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
    return net


def _merge_exchange(w):
    t = max(1, (w - 1).bit_length())
    net: list[tuple[int, int]] = []
    p = 1 << (t - 1)
    while p > 0:
        q, r, d = 1 << (t - 1), 0, p
        while True:
            net.extend((i, i + d) for i in range(w - d) if i & p == r)
            if q == p:
                break
            d, q, r = q - p, q >> 1, p
        p >>= 1
    return net


def _pruned(net, w):
    cut = w // 4

    def group(t):
        return 0 if t < cut else (1 if t < w - cut else 2)

    kept: list[tuple[int, int]] = []
    touched: set[int] = set()
    for i, j in reversed(net):
        if group(i) == group(j) != 1 and i not in touched and j not in touched:
            continue
        kept.append((i, j))
        touched.update((i, j))
    return kept[::-1]
