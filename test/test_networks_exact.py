"""core/networks.py by value: Batcher's two sorting networks, the midmean's pruning, the lanes.

The networks are checked as networks (the 0-1 principle: a comparator network sorts, or
splits into groups, every input iff it does so for every input of 0s and 1s), their sizes
against the published counts, and their construction is bounded in CPU time so that a
loop that never ends fails here instead of hanging the suite.
"""
import contextlib
import signal

import numpy as np
import pytest

from accel_selfcal.core import networks
from accel_selfcal.core.networks import lanes_for, MAX_NETWORK_WINDOW, midmean_network

#: Knuth 5.3.4 / OEIS A006282: comparators of Batcher's merge exchange for n = 1 .. 32.
MERGE_EXCHANGE_SIZES = [0, 1, 3, 5, 9, 12, 16, 19, 26, 31, 37, 41, 48, 53, 59, 63, 74, 82,
                        91, 97, 107, 114, 122, 127, 138, 146, 155, 161, 171, 178, 186, 191]


@contextlib.contextmanager
def cpu_bound(seconds):
    """Raise TimeoutError once the block has used ``seconds`` of CPU (not wall) time."""
    def expire(signum, frame):
        raise TimeoutError(f'more than {seconds} s of CPU time')
    old = signal.signal(signal.SIGVTALRM, expire)
    signal.setitimer(signal.ITIMER_VIRTUAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_VIRTUAL, 0)
        signal.signal(signal.SIGVTALRM, old)


@pytest.fixture(autouse=True)
def loops_end():
    """Build small networks under a tight CPU bound before each test: a loop that never
    ends fails at once (the larger builds below have looser bounds)."""
    with cpu_bound(0.5):
        for w in (2, 3, 5, 8, 9):
            midmean_network(w)
            networks._odd_even_merge(w)
            networks._merge_exchange(w)


def build(fn, w):
    # each network of W <= 100 takes well under 10 ms: 1 CPU s bounds only a loop
    with cpu_bound(1.0):
        return fn(w)


def zero_one_inputs(w):
    """Every vector of w bits (w <= 16), one per row."""
    return ((np.arange(1 << w)[:, None] >> np.arange(w)) & 1).astype(np.int8)


def run(net, x):
    x = x.copy()
    for i, j in net:
        lo = np.minimum(x[:, i], x[:, j])
        x[:, j] = np.maximum(x[:, i], x[:, j])
        x[:, i] = lo
    return x


def check_indices(net, w):
    for i, j in net:
        assert 0 <= i < j < w, (i, j, w)


@pytest.mark.parametrize('w', range(1, 33))
def test_merge_exchange_is_a_sorting_network_of_the_published_size(w):
    net = build(networks._merge_exchange, w)
    assert len(net) == MERGE_EXCHANGE_SIZES[w - 1]
    check_indices(net, w)
    x = zero_one_inputs(w) if w <= 12 else np.random.default_rng(w).integers(0, 2, (4000, w))
    out = run(net, x)
    assert np.all(np.diff(out, axis=1) >= 0)


def test_odd_even_merge_sort_has_batchers_size_at_powers_of_two():
    # (p^2 - p + 4) 2^(p - 2) - 1 comparators for n = 2^p (Knuth 5.3.4 exercise 30)
    for p in range(1, 8):
        n = 1 << p
        net = build(networks._odd_even_merge, n)
        assert len(net) == (p * p - p + 4) * (1 << p) // 4 - 1, n
        check_indices(net, n)


@pytest.mark.parametrize('w', list(range(1, 21)) + [24, 31, 33, 40, 63, 65, 100])
def test_odd_even_merge_sort_sorts_every_width(w):
    # the network of the next power of two less the comparators that touch the padding
    net = build(networks._odd_even_merge, w)
    check_indices(net, w)
    x = zero_one_inputs(w) if w <= 12 else np.random.default_rng(w).integers(0, 2, (4000, w))
    if w <= 16:
        n = 1 << max(0, (w - 1).bit_length())
        # no longer than the padded network itself: the sizes at w and at the power of two
        assert len(net) <= len(networks._odd_even_merge(n))
    out = run(net, x)
    assert np.all(np.diff(out, axis=1) >= 0)


def test_odd_even_merge_sort_below_a_power_of_two_is_its_network_less_the_padding():
    # the network for w is the one for the next power of two n, in order, less every
    # comparator whose upper end is a padding position (>= w)
    for n in (2, 4, 8, 16, 32, 64):
        full = build(networks._odd_even_merge, n)
        for w in range(n // 2 + 1, n + 1):
            assert build(networks._odd_even_merge, w) == [c for c in full if c[1] < w], w


def groups(w):
    cut = w // 4
    return cut, w - cut


def check_midmean(net, w, x):
    """The lowest w//4 positions hold the smallest, the highest the largest, the middle sorted."""
    lo, hi = groups(w)
    out = run(net, x)
    ref = np.sort(x, axis=1)
    assert np.array_equal(out[:, lo:hi], ref[:, lo:hi])
    if lo:
        assert np.array_equal(np.sort(out[:, :lo], axis=1), ref[:, :lo])
        assert np.array_equal(np.sort(out[:, hi:], axis=1), ref[:, hi:])


@pytest.mark.parametrize('w', range(2, 17))
def test_midmean_network_splits_every_zero_one_input(w):
    net = build(midmean_network, w)
    check_indices(net, w)
    check_midmean(net, w, zero_one_inputs(w))


@pytest.mark.parametrize('w', [17, 20, 23, 40, 41, 42, 43, 64, 100, 129, 200])
def test_midmean_network_splits_random_values(w):
    with cpu_bound(5.0):
        net = midmean_network(w)
    check_indices(net, w)
    rng = np.random.default_rng(w)
    check_midmean(net, w, rng.integers(0, 2, (2000, w)))
    check_midmean(net, w, rng.normal(size=(500, w)))
    # ties between groups: few distinct values
    check_midmean(net, w, rng.integers(0, 4, (500, w)))


@pytest.mark.parametrize('w', range(2, 65))
def test_midmean_network_is_the_shorter_pruned_network(w):
    full = [build(networks._odd_even_merge, w), build(networks._merge_exchange, w)]
    pruned = [networks._pruned(net, w) for net in full]
    got = build(midmean_network, w)
    assert len(got) == min(len(p) for p in pruned)
    assert got in pruned
    lo, hi = groups(w)

    def group(t):
        return 0 if t < lo else (1 if t < hi else 2)

    for net, kept in zip(full, pruned):
        # kept is net less some comparators, in order; each dropped one lies within the
        # lowest or the highest group and no later kept comparator reads its outputs
        it = iter(kept)
        nxt = next(it, None)
        dropped = []
        for pos, c in enumerate(net):
            if c == nxt:
                nxt = next(it, None)
            else:
                dropped.append(pos)
        assert nxt is None
        kept_pos = [p for p in range(len(net)) if p not in set(dropped)]
        for pos in dropped:
            i, j = net[pos]
            assert group(i) == group(j) != 1
            assert not any(net[q][0] in (i, j) or net[q][1] in (i, j)
                           for q in kept_pos if q > pos)
        # and it drops every such comparator: each kept one within a low or high group
        # has its outputs read by a later kept comparator
        for n, pos in enumerate(kept_pos):
            i, j = net[pos]
            if group(i) == group(j) != 1:
                assert any(net[q][0] in (i, j) or net[q][1] in (i, j) for q in kept_pos[n + 1:])


def test_midmean_network_sizes_are_below_both_sorting_networks():
    for w in (40, 64, 100):
        got = len(midmean_network(w))
        assert got < len(networks._merge_exchange(w))
        assert got < len(networks._odd_even_merge(w))


def test_midmean_network_of_the_largest_window_is_built_in_bounded_time():
    with cpu_bound(20.0):
        net = midmean_network(MAX_NETWORK_WINDOW)
    check_indices(net, MAX_NETWORK_WINDOW)
    # Batcher's sorting networks of 1024 have 24063 comparators; pruning only removes
    assert 0 < len(net) <= 24063


@pytest.mark.parametrize('w, windows', [(1, 64), (2, 64), (10, 64), (20, 64), (21, 60),
                                        (25, 51), (30, 42), (39, 32), (40, 32), (41, 32),
                                        (200, 32), (1024, 32), (0, 64), (-3, 64)])
def test_lanes_are_32_to_64_whole_windows(w, windows):
    # 1280 // W windows of 3 axes each, clamped to [32, 64]
    got = lanes_for(w)
    assert got == 3 * windows


def test_lanes_block_of_40_sample_windows_fits_the_first_level_cache():
    # the docstring's figure: w x lanes float64 about 30 kB at W = 40, under 48 kB
    assert 40 * lanes_for(40) * 8 == 30720
