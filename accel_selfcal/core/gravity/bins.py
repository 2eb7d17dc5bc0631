"""Direction bins of still-window vectors: a cube map, each bin a robust running mean.

The batch fit and the streaming learner summarise their still windows here, so the fit's
cost is bounded by the bins, not the windows (docs/algorithm.md section 8, item 3).
"""
from typing import Any, Optional, cast

import numpy as np

from accel_selfcal.core import kernels
from accel_selfcal.core.arrays import ArrayLike, FloatArray, IntArray

#: A window further than this from its bin's mean (g) is down-weighted (Huber).
BIN_OUTLIER_G = 0.05


def direction_bin(g: ArrayLike, bins_per_face: int) -> IntArray:
    """Return the cube-map bin index (0 .. 6 n^2 - 1) of each vector of ``g`` (N, 3)."""
    g = np.atleast_2d(np.asarray(g, dtype=float))
    n = int(bins_per_face)
    nk = kernels.compiled(g.shape[0]) if g.ndim == 2 and g.shape[1] == 3 else None
    if nk is not None and np.isfinite(g).all():  # the same indices, compiled (kernels.py)
        out = np.empty(g.shape[0], dtype=np.int64)
        nk.direction_bins(g, n, out)
        return out
    mag = np.abs(g)
    face_axis = np.argmax(mag, axis=1)
    rows = np.arange(g.shape[0])
    major = g[rows, face_axis]
    safe = np.where(np.abs(major) > 0, np.abs(major), 1.0)
    face = 2 * face_axis + (major < 0)
    other1 = g[rows, (face_axis + 1) % 3] / safe
    other2 = g[rows, (face_axis + 2) % 3] / safe
    cell1 = np.clip(((other1 + 1.0) * 0.5 * n).astype(int), 0, n - 1)
    cell2 = np.clip(((other2 + 1.0) * 0.5 * n).astype(int), 0, n - 1)
    return (face * n + cell1) * n + cell2


def direction_bin_one(gx: float, gy: float, gz: float, bins_per_face: int) -> int:
    """Return :func:`direction_bin` of one vector, in plain Python (same index, ~10x faster).

    >>> direction_bin_one(0.1, -0.2, 0.97, 6) == int(direction_bin([[0.1, -0.2, 0.97]], 6)[0])
    True
    """
    g = (gx, gy, gz)
    mags = (abs(gx), abs(gy), abs(gz))
    axis = 0 if mags[0] >= mags[1] and mags[0] >= mags[2] else (1 if mags[1] >= mags[2] else 2)
    major = g[axis]
    safe = mags[axis] if mags[axis] > 0 else 1.0
    n = int(bins_per_face)
    cells = []
    for other in (g[(axis + 1) % 3], g[(axis + 2) % 3]):
        cell = int((other / safe + 1.0) * 0.5 * n)
        cells.append(0 if cell < 0 else (n - 1 if cell > n - 1 else cell))
    face = 2 * axis + (1 if major < 0 else 0)
    return (face * n + cells[0]) * n + cells[1]


def _weighted_bincount(indices: IntArray, weights: FloatArray, size: int) -> FloatArray:
    """Return ``np.bincount`` of ``indices`` with ``weights``: float64 (numpy's stub says intp)."""
    return cast(FloatArray, np.bincount(indices, weights=weights, minlength=size))


class BinSet:
    """Bounded direction bins, each a weighted running mean and scatter of raw vectors.

    Parameters
    ----------
    bins_per_face : int
        Cells along each edge of the cube map; the set holds at most ``6 * n**2`` bins.
    outlier_scale : float
        Distance from a bin's mean (input units) past which a new vector is down-weighted
        (Huber weight ``outlier_scale / distance``).
    bands : int
        Temperature bands per direction (1: no temperature). With more, bin ``k`` is
        direction ``k // bands`` in band ``k % bands``, and :attr:`temperature` holds each
        bin's mean temperature less :attr:`reference_degc` (set by the caller).
    """

    def __init__(self, bins_per_face: int = 6, outlier_scale: float = 1.0,
                 bands: int = 1) -> None:
        self.bands = int(bands)
        if self.bands < 1:
            raise ValueError(f'bands must be >= 1, got {bands}')
        self.temperature: Optional[FloatArray] = None
        self.reference_degc: Optional[float] = None
        self.bins_per_face = int(bins_per_face)
        if not 1 <= self.bins_per_face <= 16:
            raise ValueError(f'bins_per_face must be in 1..16, got {bins_per_face}')
        self.outlier_scale = float(outlier_scale)
        size = self.capacity
        self.weight: FloatArray = np.zeros(size)
        self.count: IntArray = np.zeros(size, dtype=np.int64)
        self.mean: FloatArray = np.zeros((size, 3))
        self.m2: FloatArray = np.zeros((size, 3, 3))

    @property
    def capacity(self) -> int:
        """Return the maximum number of bins."""
        return 6 * self.bins_per_face ** 2 * self.bands

    @property
    def occupied(self) -> IntArray:
        """Return the indices of the bins that hold data."""
        return np.flatnonzero(self.weight > 0)

    def decay(self, factor: float) -> None:
        """Multiply every bin's weight (and scatter) by ``factor`` (forgetting)."""
        self.weight *= factor
        self.m2 *= factor
        tiny = self.weight < 1e-6
        if np.any(tiny & (self.count > 0)):
            self.weight[tiny] = 0.0
            self.count[tiny] = 0
            self.m2[tiny] = 0.0

    def add(self, index: int, vector: FloatArray) -> bool:
        """Add one raw vector to bin ``index`` (weighted Welford update); return True if new."""
        new = self.weight[index] <= 0
        if new:
            weight = 1.0
        else:
            dist = float(np.linalg.norm(vector - self.mean[index]))
            weight = 1.0 if dist <= self.outlier_scale else self.outlier_scale / dist
        total = self.weight[index] + weight
        delta = vector - self.mean[index]
        self.mean[index] += (weight / total) * delta
        self.m2[index] += weight * np.outer(delta, vector - self.mean[index])
        self.weight[index] = total
        self.count[index] += 1
        return bool(new)

    def add_many(self, indices: ArrayLike, vectors: ArrayLike) -> None:
        """Add many vectors at once (batch form: two passes, robust to outliers per bin)."""
        indices = np.asarray(indices, dtype=np.int64)
        vectors = np.asarray(vectors, dtype=float)
        if indices.size == 0:
            return
        size = self.capacity
        nk = kernels.compiled(indices.size)
        if (nk is not None and vectors.shape == (indices.size, 3)
                and 0 <= indices.min() and indices.max() < size
                and np.isfinite(vectors).all()):
            # the same sums, in the same order, in one compiled pass (core/kernels.py)
            self.weight, self.count, self.mean, self.m2 = nk.bin_sums(
                indices, vectors, size, self.outlier_scale)
            return
        ones = np.ones(indices.size)
        for _ in range(2):
            wsum = _weighted_bincount(indices, ones, size)
            mean = np.stack([_weighted_bincount(indices, ones * vectors[:, k], size)
                             for k in range(3)], axis=1)
            mean /= np.where(wsum > 0, wsum, 1.0)[:, None]
            dist = np.linalg.norm(vectors - mean[indices], axis=1)
            ones = np.where(dist <= self.outlier_scale, 1.0,
                            self.outlier_scale / np.maximum(dist, 1e-300))
        centred = vectors - mean[indices]
        m2 = np.zeros((size, 3, 3))
        for a in range(3):
            for b in range(a, 3):
                vals = _weighted_bincount(indices, ones * centred[:, a] * centred[:, b], size)
                m2[:, a, b] = vals
                m2[:, b, a] = vals
        self.weight = wsum
        self.count = np.bincount(indices, minlength=size).astype(np.int64)
        self.mean = mean
        self.m2 = m2

    def add_temperatures(self, indices: ArrayLike, temperature_degc: ArrayLike,
                         reference_degc: float) -> None:
        """Set each occupied bin's mean temperature (degC less ``reference_degc``).

        ``indices`` and ``temperature_degc`` are those of the vectors of :meth:`add_many`
        (a plain mean per bin: the band is narrow, and one outlier's degC moves it little).
        """
        indices = np.asarray(indices, dtype=np.int64)
        temp = np.asarray(temperature_degc, dtype=float) - float(reference_degc)
        count = np.bincount(indices, minlength=self.capacity)
        total = np.bincount(indices, weights=temp, minlength=self.capacity)
        self.temperature = total / np.maximum(count, 1)
        self.reference_degc = float(reference_degc)

    def groups(self, idx: ArrayLike) -> IntArray:
        """Return each of bins ``idx``'s direction as a group number 0..G-1."""
        return np.unique(np.asarray(idx) // self.bands, return_inverse=True)[1].reshape(-1)

    def summary(self) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
        """Return ``(index, weight, mean, covariance)`` of the occupied bins."""
        idx = self.occupied
        w = self.weight[idx]
        cov = self.m2[idx] / w[:, None, None]
        return idx, w, self.mean[idx].copy(), cov

    def to_dict(self) -> dict[str, Any]:
        """Return the occupied bins as a JSON-ready dict."""
        idx = self.occupied
        return {'bins_per_face': self.bins_per_face, 'outlier_scale': self.outlier_scale,
                'bands': self.bands,
                'index': idx.tolist(), 'weight': self.weight[idx].tolist(),
                'count': self.count[idx].tolist(), 'mean': self.mean[idx].tolist(),
                'm2': self.m2[idx].reshape(-1, 9).tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> 'BinSet':
        """Inverse of :meth:`to_dict`; raises ValueError or KeyError on bad data."""
        out = cls(int(data['bins_per_face']), float(data['outlier_scale']),
                  int(data.get('bands', 1)))
        idx = np.asarray(data['index'], dtype=np.int64).reshape(-1)
        k = idx.size
        weight = np.asarray(data['weight'], dtype=float).reshape(k)
        count = np.asarray(data['count'], dtype=np.int64).reshape(k)
        mean = np.asarray(data['mean'], dtype=float).reshape(k, 3)
        m2 = np.asarray(data['m2'], dtype=float).reshape(k, 3, 3)
        if np.any(idx < 0) or np.any(idx >= out.capacity) or len(set(idx.tolist())) != k:
            raise ValueError('bin indices out of range or repeated')
        if not (np.all(np.isfinite(weight)) and np.all(np.isfinite(mean))
                and np.all(np.isfinite(m2)) and np.all(weight > 0)):
            raise ValueError('bin values must be finite with positive weights')
        out.weight[idx] = weight
        out.count[idx] = count
        out.mean[idx] = mean
        out.m2[idx] = m2
        return out
