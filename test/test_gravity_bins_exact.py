"""core/gravity/bins.py by value: cube-map indices of constructed vectors at faces, ties and
cell boundaries (numpy, plain Python and compiled forms), and each BinSet step's exact sums
(Welford, Huber weights, forgetting, temperatures, the JSON form and its refusals)."""
import numpy as np
import pytest

from accel_selfcal.core import kernels
from accel_selfcal.core.gravity import bins as gbins
from accel_selfcal.core.gravity.bins import BinSet, direction_bin, direction_bin_one


def _index(face, c1, c2, n):
    return (face * n + c1) * n + c2


# (vector, n, expected index): face = 2 * axis + (major < 0); cells of the next two axes
# in cyclic order, (other / |major| + 1) / 2 * n, floored and clipped to 0..n-1
CASES = [
    ((1.0, 0.0, 0.0), 6, _index(0, 3, 3, 6)),
    ((-1.0, 0.0, 0.0), 6, _index(1, 3, 3, 6)),
    ((0.0, 1.0, 0.0), 6, _index(2, 3, 3, 6)),
    ((0.0, -1.0, 0.0), 6, _index(3, 3, 3, 6)),
    ((0.0, 0.0, 1.0), 6, _index(4, 3, 3, 6)),
    ((0.0, 0.0, -1.0), 6, _index(5, 3, 3, 6)),
    # cyclic order: on the y face the cells are of z then x
    ((0.1, 0.9, -0.5), 6, _index(2, 1, 3, 6)),
    ((0.5, -0.2, -0.9), 4, _index(5, 3, 1, 4)),
    ((-0.9, 0.45, -0.5), 6, _index(1, 4, 1, 6)),
    # cell boundaries: other == -major -> cell 0; other == major -> cell n (clipped to n-1)
    ((1.0, -1.0 + 1e-12, 0.999999), 6, _index(0, 0, 5, 6)),
    ((2.0, 1.0, -1.0), 4, _index(0, 3, 1, 4)),      # 0.5 -> exactly 3 of 4; -0.5 -> 1
    ((2.0, 0.0, -0.0), 1, _index(0, 0, 0, 1)),
    # ties of |components|: the first axis wins (numpy's argmax)
    ((1.0, 1.0, 0.0), 6, _index(0, 5, 3, 6)),
    ((1.0, -1.0, 0.5), 6, _index(0, 0, 4, 6)),
    ((0.2, 1.0, 1.0), 6, _index(2, 5, 3, 6)),
    ((-1.0, 0.0, 1.0), 6, _index(1, 3, 5, 6)),   # others over |major|
    ((0.7, -0.7, -0.7), 2, _index(0, 0, 0, 2)),
    ((-0.7, 0.7, 0.7), 2, _index(1, 1, 1, 2)),
    # no direction at all: face 0, the middle cell (never a division by zero)
    ((0.0, 0.0, 0.0), 6, _index(0, 3, 3, 6)),
    ((0.0, 0.0, 0.0), 5, _index(0, 2, 2, 5)),
]


@pytest.mark.parametrize('vec, n, want', CASES)
def test_direction_bin_of_constructed_vectors(vec, n, want):
    assert direction_bin_one(*vec, n) == want
    got = direction_bin(np.array([vec]), n)
    assert got.dtype.kind == 'i' and got.tolist() == [want]
    assert direction_bin(vec, n).tolist() == [want]       # one vector, (3,)


def test_direction_bin_compiled_equals_numpy_on_many_vectors(monkeypatch):
    rng = np.random.default_rng(5)
    g = rng.normal(size=(kernels.MIN_VECTOR_ROWS + 40, 3))
    six = [c[0] for c in CASES if c[1] == 6]
    g[:len(six)] = six
    want = [direction_bin_one(*row, 6) for row in g]
    got = direction_bin(g, 6)
    assert got.tolist() == want and got.dtype == np.int64
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    assert direction_bin(g, 6).tolist() == want


class _FakeKernels:
    """Record which compiled kernels a call asks for (the path taken)."""

    def __init__(self):
        self.calls = []

    def direction_bins(self, g, n, out):
        self.calls.append('direction_bins')
        out[:] = 7

    def bin_sums(self, indices, vectors, size, scale):
        self.calls.append('bin_sums')
        return (np.full(size, 2.0), np.full(size, 2, dtype=np.int64), np.ones((size, 3)),
                np.zeros((size, 3, 3)))


@pytest.fixture
def fake(monkeypatch):
    fk = _FakeKernels()
    rows = []

    def compiled(n=None):
        rows.append(n)
        return fk if n is None or n >= kernels.MIN_VECTOR_ROWS else None
    monkeypatch.setattr(kernels, 'compiled', compiled)
    fk.rows = rows
    return fk


def test_direction_bin_takes_the_compiled_path_only_for_finite_rows_of_three(fake):
    g = np.ones((kernels.MIN_VECTOR_ROWS, 3))
    assert direction_bin(g, 6).tolist() == [7] * g.shape[0]
    assert fake.calls == ['direction_bins'] and fake.rows == [g.shape[0]]
    g[3, 1] = np.nan
    out = direction_bin(g, 6)
    assert fake.calls == ['direction_bins'] and out[0] == _index(0, 5, 5, 6)
    with pytest.raises(Exception):
        direction_bin(np.ones((kernels.MIN_VECTOR_ROWS, 2)), 6)
    assert fake.calls == ['direction_bins'] and len(fake.rows) == 2
    assert direction_bin(np.ones((5, 3)), 6).tolist() == [_index(0, 5, 5, 6)] * 5
    assert fake.calls == ['direction_bins'] and fake.rows[-1] == 5


def test_add_many_takes_the_compiled_path_only_for_valid_input(fake):
    n = kernels.MIN_VECTOR_ROWS
    vec = np.tile([1.0, 2.0, 3.0], (n, 1))
    idx = np.zeros(n, dtype=np.int64)
    b = BinSet(1, 1.0)
    b.add_many(idx, vec)
    assert fake.calls == ['bin_sums'] and np.all(b.weight == 2.0)
    for bad_idx, bad_vec in ((idx, np.where(np.arange(n)[:, None] == 3, np.inf, vec)),
                             (idx - 1, vec), (idx + b.capacity, vec), (idx[:-1], vec[:-1, :2])):
        b = BinSet(1, 1.0)
        try:
            b.add_many(bad_idx, bad_vec)
        except (ValueError, IndexError):
            pass
        assert fake.calls == ['bin_sums']
    # in range at both ends: compiled
    b = BinSet(1, 1.0)
    b.add_many(np.arange(n) % b.capacity, vec)
    assert fake.calls == ['bin_sums'] * 2
    b = BinSet(1, 1.0)
    b.add_many([0], [[1.0, 2.0, 3.0]])
    assert fake.calls == ['bin_sums'] * 2 and fake.rows[-1] == 1 and b.weight[0] == 1.0


def test_binset_capacity_defaults_and_validation():
    b = BinSet()
    assert (b.bins_per_face, b.outlier_scale, b.bands, b.capacity) == (6, 1.0, 1, 216)
    assert b.temperature is None and b.reference_degc is None
    assert b.weight.shape == (216,) and b.count.shape == (216,) and b.count.dtype == np.int64
    assert b.mean.shape == (216, 3) and b.m2.shape == (216, 3, 3)
    assert not b.weight.any() and not b.mean.any() and not b.m2.any() and not b.count.any()
    assert BinSet(1).capacity == 6 and BinSet(16).capacity == 1536
    assert BinSet(2, 0.5, bands=3).capacity == 72 and BinSet(2, bands=1).capacity == 24
    assert isinstance(BinSet(2, 1).outlier_scale, float)
    for bad in (0, 17, -1):
        with pytest.raises(ValueError):
            BinSet(bad)
    for bad in (0, -2):
        with pytest.raises(ValueError):
            BinSet(2, bands=bad)
    assert len(BinSet().occupied) == 0


def test_add_is_a_weighted_welford_update_with_huber_weights():
    b = BinSet(1, outlier_scale=1.0)
    v1, v2, v3 = np.array([10.0, 0.0, 0.0]), np.array([10.5, 0.5, 0.0]), np.array([14.0, 0.5, 0.0])
    assert b.add(2, v1) is True
    assert b.weight[2] == 1.0 and b.count[2] == 1 and np.array_equal(b.mean[2], v1)
    assert not b.m2[2].any()
    assert b.add(2, v2) is False             # 0.707 from the mean: full weight
    np.testing.assert_array_equal(b.mean[2], (v1 + v2) / 2)
    np.testing.assert_allclose(b.m2[2], np.outer(v1 - (v1 + v2) / 2, v1 - (v1 + v2) / 2) * 2,
                               rtol=1e-15)
    # 3.75 from the mean (10.25, 0.25, 0): weight 1 / 3.758...
    m = b.mean[2].copy()
    dist = float(np.linalg.norm(v3 - m))
    w = 1.0 / dist
    b.add(2, v3)
    assert b.weight[2] == pytest.approx(2.0 + w, rel=1e-15) and b.count[2] == 3
    np.testing.assert_allclose(b.mean[2], m + w / (2 + w) * (v3 - m), rtol=1e-15)
    pts, wts = np.array([v1, v2, v3]), np.array([1.0, 1.0, w])
    mu = (wts[:, None] * pts).sum(0) / wts.sum()
    want = sum(wt * np.outer(p - mu, p - mu) for wt, p in zip(wts, pts))
    np.testing.assert_allclose(b.m2[2], want, rtol=1e-12, atol=1e-13)
    np.testing.assert_array_equal(b.occupied, [2])
    # a vector exactly at the scale gets full weight
    c = BinSet(1, outlier_scale=2.0)
    c.add(0, np.zeros(3))
    c.add(0, np.array([0.0, 2.0, 0.0]))
    assert c.weight[0] == 2.0
    # a first vector far from the origin is still weight 1
    d = BinSet(1, outlier_scale=0.1)
    d.add(5, np.array([100.0, 0.0, 0.0]))
    assert d.weight[5] == 1.0 and d.mean[5, 0] == 100.0


def _reference_add_many(indices, vectors, size, scale):
    """The batch sums written out: two passes of Huber weights about each bin's mean."""
    w = np.ones(len(indices))
    for _ in range(2):
        mean = np.zeros((size, 3))
        for k in set(indices):
            sel = indices == k
            mean[k] = (w[sel, None] * vectors[sel]).sum(0) / w[sel].sum()
        wsum = np.array([w[indices == k].sum() for k in range(size)])
        dist = np.linalg.norm(vectors - mean[indices], axis=1)
        w = np.where(dist <= scale, 1.0, scale / np.maximum(dist, 1e-300))
    m2 = np.zeros((size, 3, 3))
    for i, k in enumerate(indices):
        d = vectors[i] - mean[k]
        m2[k] += w[i] * np.outer(d, d)
    return wsum, mean, m2


def test_add_many_two_huber_passes_exactly():
    # bin 1: three close vectors and an outlier 0.6 away (weights matter below 1 unit)
    vec = np.array([[1.0, 0.0, 0.0], [1.02, 0.01, 0.0], [0.98, -0.01, 0.02], [1.6, 0.1, -0.1],
                    [0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.03, -1.0]])
    idx = np.array([1, 1, 1, 1, 3, 5, 5])
    b = BinSet(1, outlier_scale=0.05)
    b.add_many(idx, vec)
    wsum, mean, m2 = _reference_add_many(idx, vec, 6, 0.05)
    np.testing.assert_allclose(b.weight, wsum, rtol=1e-14)
    np.testing.assert_allclose(b.mean, mean, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(b.m2, m2, rtol=1e-12, atol=1e-16)
    assert b.count.tolist() == [0, 4, 0, 1, 0, 2] and b.count.dtype == np.int64
    assert b.weight.shape == (6,) and b.weight[5] == pytest.approx(2.0)
    assert b.weight[1] < 3.2           # the outlier down-weighted
    # a third pass would move the outlier's weight: the two passes are the definition
    w2 = b.weight[1]
    again = np.where(np.linalg.norm(vec[:4] - b.mean[1], axis=1) <= 0.05, 1.0,
                     0.05 / np.linalg.norm(vec[:4] - b.mean[1], axis=1))
    assert abs(again.sum() - w2) > 1e-6
    np.testing.assert_array_equal(b.occupied, [1, 3, 5])


def test_add_many_of_nothing_changes_nothing_and_the_last_bin_is_kept():
    b = BinSet(1, 1.0)
    b.add_many([], np.zeros((0, 3)))
    assert not b.weight.any() and b.weight.shape == (6,)
    b.add_many([0], [[1.0, 2.0, 3.0]])
    assert b.weight.shape == (6,) and b.mean.shape == (6, 3) and b.m2.shape == (6, 3, 3)
    assert b.weight[0] == 1.0 and b.mean[0].tolist() == [1.0, 2.0, 3.0]
    b.add_many([5, 5], [[1.0, 0.0, 0.0], [3.0, 0.0, 0.0]])   # 1 from the mean: weight 1 each
    assert b.weight[5] == 2.0 and b.mean[5, 0] == 2.0 and b.m2[5, 0, 0] == 2.0
    assert b.count.tolist() == [0, 0, 0, 0, 0, 2]   # add_many replaces, as a batch


def test_add_many_compiled_equals_numpy(monkeypatch):
    rng = np.random.default_rng(1)
    n = kernels.MIN_VECTOR_ROWS + 50
    idx = rng.integers(0, 24, n)
    vec = rng.normal(0, 1, (n, 3)) * 0.05 + np.eye(3)[idx % 3]
    vec[::17] += 0.5
    a = BinSet(2, 0.05)
    a.add_many(idx, vec)
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    b = BinSet(2, 0.05)
    b.add_many(idx, vec)
    for name in ('weight', 'count', 'mean', 'm2'):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-15)


def test_decay_forgets_and_empties_bins_below_one_millionth():
    b = BinSet(1, 1.0)
    b.add_many([0, 0, 1, 2], [[1.0, 0, 0], [1.2, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    m2 = b.m2.copy()
    b.decay(0.5)
    assert b.weight.tolist() == [1.0, 0.5, 0.5, 0, 0, 0]
    np.testing.assert_array_equal(b.m2, m2 * 0.5)
    assert b.count.tolist() == [2, 1, 1, 0, 0, 0]
    b.weight[1] = 2e-6           # stays (2e-6 * 0.5 is 1e-6 exactly, not below)
    b.weight[2] = 1.5e-6         # goes (below 1e-6 after the step)
    b.m2[2] = 1.0
    b.decay(0.5)
    assert b.weight[1] == 1e-6 and b.count[1] == 1
    assert b.weight[2] == 0.0 and b.count[2] == 0 and not b.m2[2].any()
    assert b.weight[0] == 0.5 and b.count[0] == 2
    assert b.m2[0, 0, 0] == pytest.approx(m2[0, 0, 0] / 4)
    np.testing.assert_array_equal(b.occupied, [0, 1])
    c = BinSet(1, 1.0)
    c.add(4, np.ones(3))
    c.decay(0.5)
    assert c.weight[4] == 0.5 and c.count[4] == 1
    c.decay(1.0)
    assert c.weight[4] == 0.5


def test_add_temperatures_is_each_bins_plain_mean_less_the_reference():
    b = BinSet(1, 1.0, bands=2)
    idx = [0, 0, 3, 11, 3]
    b.add_many(idx, np.ones((5, 3)))
    b.add_temperatures(idx, [20.0, 22.0, 30.0, 25.5, 31.0], 25)
    assert b.reference_degc == 25.0 and isinstance(b.reference_degc, float)
    assert b.temperature.shape == (12,)
    np.testing.assert_allclose(b.temperature, [-4.0, 0, 0, 5.5, 0, 0, 0, 0, 0, 0, 0, 0.5],
                               rtol=0, atol=1e-14)


def test_groups_number_the_directions_of_banded_bins():
    b = BinSet(1, bands=3)
    assert b.groups([0, 1, 5, 6, 7, 17]).tolist() == [0, 0, 1, 2, 2, 3]
    assert b.groups(np.array([4])).tolist() == [0]
    assert BinSet(1).groups([2, 4, 4]).tolist() == [0, 1, 1]


def test_summary_is_a_copy_with_each_bins_covariance():
    b = BinSet(1, 1.0)
    b.add_many([2, 2, 4], [[1.0, 0, 0], [1.5, 0.5, 0], [0, 0, 2.0]])
    idx, w, mean, cov = b.summary()
    assert idx.tolist() == [2, 4] and w.tolist() == [2.0, 1.0]
    np.testing.assert_allclose(cov[0], b.m2[2] / 2.0, rtol=1e-15)
    assert cov[0, 0, 1] == pytest.approx(0.0625) and not cov[1].any()
    mean[0] = 99.0
    w[0] = 99.0
    assert b.mean[2, 0] == 1.25 and b.weight[2] == 2.0


def test_to_dict_from_dict_round_trip_and_refusals():
    b = BinSet(2, 0.25, bands=2)
    b.add_many([0, 0, 47], [[1.0, 0, 0], [1.1, 0.1, 0], [0, 0, -1.0]])
    data = b.to_dict()
    assert data['bins_per_face'] == 2 and data['outlier_scale'] == 0.25 and data['bands'] == 2
    assert data['index'] == [0, 47] and data['count'] == [2, 1]
    assert data['weight'] == [2.0, 1.0] and len(data['m2'][0]) == 9
    back = BinSet.from_dict(data)
    assert (back.bins_per_face, back.outlier_scale, back.bands) == (2, 0.25, 2)
    for name in ('weight', 'count', 'mean', 'm2'):
        np.testing.assert_array_equal(getattr(back, name), getattr(b, name))
    old = dict(data)
    del old['bands']
    old['index'] = [0, 23]
    assert BinSet.from_dict(old).bands == 1 and BinSet.from_dict(old).capacity == 24

    def bad(**change):
        d = dict(data)
        d.update(change)
        with pytest.raises((ValueError, KeyError)):
            BinSet.from_dict(d)
    bad(index=[0, 48])       # == capacity
    bad(index=[-1, 47])
    bad(index=[47, 47])
    bad(weight=[2.0, 0.0])
    bad(weight=[2.0, -1.0])
    bad(weight=[2.0, float('nan')])
    bad(mean=[[1.0, 0, 0], [0, float('inf'), 0]])
    bad(m2=[[0.0] * 9, [float('nan')] + [0.0] * 8])
    bad(count=[2])
    bad(index=[0])
    ok = dict(data)
    ok['index'] = [0, 46]
    assert BinSet.from_dict(ok).occupied.tolist() == [0, 46]
    assert gbins.BIN_OUTLIER_G == 0.05


def test_direction_bin_of_float32_is_the_index_of_its_values():
    # 0.2f / 0.3f lies just under the edge of cell 5 of 6 in float64: computed in float32
    # it would round onto it
    g = np.array([[0.3, 0.2, 0.0]], dtype=np.float32)
    want = direction_bin_one(float(g[0, 0]), float(g[0, 1]), 0.0, 6)
    assert want == _index(0, 4, 3, 6)
    assert direction_bin(g, 6).tolist() == [want]


def test_add_many_reads_unsigned_indices_and_divides_weights_under_one():
    vec = np.array([[1.0, 0, 0], [1.02, 0, 0], [0, 1.0, 0]])
    a, b = BinSet(1, 0.05), BinSet(1, 0.05)
    a.add_many(np.array([1, 1, 3], dtype=np.uint64), vec)
    b.add_many([1, 1, 3], vec)
    for name in ('weight', 'count', 'mean', 'm2'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # two vectors 1.0 apart in one bin: both 0.5 from the first mean, weights 0.1 each;
    # the weighted mean is still their mean (weights summing under 1 are divided by)
    c = BinSet(1, 0.05)
    c.add_many([2, 2], [[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]])
    assert c.weight[2] == pytest.approx(0.2, rel=1e-14)
    np.testing.assert_allclose(c.mean[2], [0.0, 0.0, 1.5], rtol=1e-15)
    assert c.m2[2, 2, 2] == pytest.approx(0.1 * 0.25 * 2, rel=1e-14)


def test_add_temperatures_of_other_dtypes_and_an_empty_top_bin():
    b = BinSet(1, 1.0, bands=2)
    idx = np.array([0, 0, 3], dtype=np.uint64)
    b.add_many(idx, np.ones((3, 3)))
    t32 = np.array([20.1, 20.3, 19.7], dtype=np.float32)
    b.add_temperatures(idx, t32, 0.3)
    t64 = t32.astype(np.float64) - 0.3
    assert b.temperature.shape == (12,) and b.temperature.dtype == np.float64
    assert b.temperature[0] == (t64[0] + t64[1]) / 2 and b.temperature[3] == t64[2]
    assert not b.temperature[4:].any() and b.reference_degc == 0.3


def test_groups_of_any_shape_are_flat():
    assert BinSet(1, bands=2).groups(np.array([[0, 1], [4, 5]])).tolist() == [0, 0, 1, 1]


def test_from_dict_reads_columns_and_integral_floats_as_to_dict_wrote():
    b = BinSet(2, 0.25)
    b.add_many([0, 0, 23], [[1.0, 0, 0], [1.1, 0.1, 0], [0, 0, -1.0]])
    data = b.to_dict()
    other = dict(data, index=[[0.0], [23.0]], weight=[[2.0], [1.0]], count=[[2], [1]])
    back = BinSet.from_dict(other)
    for name in ('weight', 'count', 'mean', 'm2'):
        np.testing.assert_array_equal(getattr(back, name), getattr(b, name))
