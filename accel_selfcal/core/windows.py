"""Still-window front end of the batch calibrations: detector verdicts and window vectors.

The per-sample pass over a recording: the paper's activity detector on tumbling windows,
then one robust vector (raw units) per usable still window. Everything after it (the
gravity estimator) works on those few vectors. See docs/algorithm.md and docs/gravity.md.

The pass streams over its input in bounded chunks (:func:`scan_windows`): the paper's
batch ``m`` is the data set's average deviation, known only at the end, so one pass keeps
per window its deviation ``m_i`` (one float) and, for the windows still enough to be
gravity whatever ``m`` turns out to be (``m_i`` under ``max_deviation_g``), their robust
vector (three floats): about ``N / W`` numbers in all. The verdicts ``m_i / m < s`` come
after the pass, on those numbers, exactly as the whole-array form computes them. The input
may be an array, a memory-mapped ``.npy`` or any iterable of ``(n, 3)`` chunks (windows
may straddle chunk boundaries). A compiled kernel (:mod:`accel_selfcal.core.kernels`)
does the pass when numba is installed; the numpy form here is the reference.
"""
from dataclasses import dataclass
from typing import Any, Iterable, Iterator, Optional, Union

import numpy as np

from accel_selfcal.core import kernels
from accel_selfcal.core.arrays import AnyArray, ArrayLike, BoolArray, FloatArray, IntArray
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.deviation import (check_threshold as _check_threshold,
                                          check_window_size as _check_window_size,
                                          verdicts as _verdicts, window_stats)

#: What the batch pass takes: an (N, 3) array_like or memmap, or an iterable of chunks.
Source = Union[ArrayLike, Iterable[ArrayLike]]

#: Windows whose norm under the prior is outside this band are not gravity (g).
NORM_BAND_G = (0.5, 1.5)

#: Samples per chunk of the streaming pass (rounded down to whole windows): 6 MB of float64.
CHUNK_SAMPLES = 1 << 18


def robust_vectors(blocks: ArrayLike, statistic: str = 'midmean') -> FloatArray:
    """Return one robust vector per window of ``blocks`` (shape (K, W, 3)).

    Parameters
    ----------
    blocks : ndarray, shape (K, W, 3)
        Samples of K windows.
    statistic : {'midmean', 'median'}
        ``median`` is the per-axis median; ``midmean`` (default) the mean of the central
        half of the sorted samples, a median-family estimator as robust to a quarter of
        outliers on either side but not stuck on the 8-bit count grid.

    Returns
    -------
    ndarray, shape (K, 3)
    """
    blocks = np.asarray(blocks, dtype=float)
    if blocks.ndim != 3 or blocks.shape[2] != 3 or blocks.shape[1] < 1:
        raise ValueError(f'blocks must have shape (K, W, 3), got {blocks.shape}')
    _check_statistic(statistic)
    if statistic == 'median':
        return np.median(blocks, axis=1)
    return midmean(blocks, axis=1)


def midmean(samples: FloatArray, axis: int = 0) -> FloatArray:
    """Return the mean of the central half of ``samples`` sorted along ``axis``, unchecked.

    :func:`robust_vectors`' midmean, for a caller that has checked its float array (the
    streaming gravity learner, one window at a time).
    """
    width = samples.shape[axis]
    cut = width // 4
    ordered = np.sort(samples, axis=axis)
    return ordered[(slice(None),) * axis + (slice(cut, width - cut),)].mean(axis=axis)


def _check_statistic(statistic):
    if statistic not in ('midmean', 'median'):
        raise ValueError(f"statistic must be 'midmean' or 'median', not {statistic!r}")


@dataclass(frozen=True)
class WindowScan:
    """What one pass over a recording keeps: a few numbers per window.

    Attributes
    ----------
    deviation : ndarray of float64, shape (K,)
        ``m_i`` of every full window, in input units.
    index : ndarray of int64, shape (C,)
        The candidate windows (``m_i`` under the deviation limit), in order.
    vectors : ndarray of float64, shape (C, 3)
        Their robust vectors, in input units.
    n_samples : int
        Samples seen (the trailing ``n_samples % W`` were not judged).
    window_size : int
        ``W``.
    """

    deviation: FloatArray
    index: IntArray
    vectors: FloatArray
    n_samples: int
    window_size: int

    @property
    def m(self) -> float:
        """Return the paper's batch reference ``m``: the mean ``m_i`` (0 without windows)."""
        return float(self.deviation.mean()) if self.deviation.size else 0.0


def _check_chunk(chunk):
    arr = np.asarray(chunk)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f'raw must have shape (N, 3), got {arr.shape}')
    if arr.dtype.kind not in 'iuf':
        raise ValueError(f'raw must be numeric, got dtype {arr.dtype}')
    return arr


def _check_finite(block):
    if block.dtype.kind == 'f' and not np.all(np.isfinite(block)):
        raise ValueError('raw contains NaN or infinite values')


def is_chunk_stream(source: Any) -> bool:
    """Return True if ``source`` is an iterable of chunks, False if it is one array_like.

    Arrays, memmaps, lists and tuples (nested rows) are one array; generators, iterators
    and other iterables yield chunks.
    """
    return not (isinstance(source, (np.ndarray, list, tuple)) or hasattr(source, '__array__')
                or not hasattr(source, '__iter__'))


def iter_chunks(raw: ArrayLike, chunk_samples: Optional[int] = None) -> Iterator[AnyArray]:
    """Yield ``raw`` (an (N, 3) array or memmap) as views of ``chunk_samples`` rows each."""
    arr = _check_chunk(raw)
    step = max(1, int(chunk_samples or CHUNK_SAMPLES))
    for start in range(0, arr.shape[0], step):
        yield arr[start:start + step]


def _whole_window_blocks(source, w, chunk_samples):
    """Yield blocks of whole windows from ``source``; return the trailing partial window.

    An array (or memmap) is cut into views of whole windows; the chunks of an iterable are
    re-cut so that a window straddling two chunks is assembled from both (a copy of at most
    one window).
    """
    if not is_chunk_stream(source):
        arr = _check_chunk(source)
        step = max(1, int(chunk_samples or CHUNK_SAMPLES) // w) * w
        full = (arr.shape[0] // w) * w
        for start in range(0, full, step):
            yield arr[start:min(start + step, full)]
        return arr[full:]
    carry = None
    for chunk in source:
        arr = _check_chunk(chunk)
        if carry is not None and carry.shape[0]:
            need = w - carry.shape[0]
            if arr.shape[0] < need:
                carry = np.concatenate([carry, arr])
                continue
            yield np.concatenate([carry, arr[:need]])
            arr = arr[need:]
        full = (arr.shape[0] // w) * w
        if full:
            yield arr[:full]
        carry = np.array(arr[full:])  # a copy: the producer may reuse its buffer
    return carry if carry is not None else np.zeros((0, 3))


def scan_windows(source: Source, window_size: int, statistic: str = 'midmean',
                 scale: float = 1.0, limit: float = np.inf, chunk_samples: Optional[int] = None,
                 kernel: Optional[bool] = None) -> WindowScan:
    """One pass over a recording: ``m_i`` of every window, vectors of the still candidates.

    Parameters
    ----------
    source : array_like (N, 3), memmap, or iterable of (n, 3) arrays
        Raw input in any units; chunks of an iterable may have any lengths.
    window_size : int
        ``W``, samples per tumbling window (>= 2).
    statistic : {'midmean', 'median'}
        Robust vector of a candidate window (see :func:`robust_vectors`).
    scale, limit : float
        A window is a candidate (its vector is kept) when ``m_i / scale < limit``; the
        default keeps every window. ``scale`` is the input units per g, ``limit`` in g.
    chunk_samples : int, optional
        Samples per chunk for an array input (bounds the temporaries); default
        ``CHUNK_SAMPLES``.
    kernel : bool, optional
        Use the compiled kernel (default: when available and ``statistic='midmean'``);
        False forces the numpy reference.

    Returns
    -------
    WindowScan

    Raises
    ------
    ValueError
        On a bad shape or dtype, non-finite input or a bad setting.
    """
    w = _check_window_size(window_size)
    _check_statistic(statistic)
    scale = float(scale)
    limit = float(limit)
    fast = kernels.scan_kernel() if kernel is not False and statistic == 'midmean' else None
    if kernel and fast is None and statistic == 'midmean':
        raise RuntimeError(f'kernel requested but unavailable: {kernels.status()}')
    # Outputs sized once for an array (K known), grown by doubling for a stream of chunks.
    cap = 0 if is_chunk_stream(source) else (
        np.shape(source)[0] // w)  # type: ignore[arg-type, misc]
    dev_all, vec_all, idx_all = np.empty(cap), np.empty((cap, 3)), np.empty(cap, np.int64)
    first = n_cand = 0
    blocks = _whole_window_blocks(source, w, chunk_samples)
    while True:
        try:
            block = next(blocks)
        except StopIteration as stop:
            tail = stop.value
            break
        k = block.shape[0] // w
        if first + k > dev_all.shape[0]:
            grow = max(2 * dev_all.shape[0], first + k)
            dev_all = _grown(dev_all, grow, first)
            vec_all = _grown(vec_all, grow, n_cand)
            idx_all = _grown(idx_all, grow, n_cand)
        dev = dev_all[first:first + k]
        if fast is not None and kernels.supports(block.dtype):
            c = fast(np.asarray(block), w, scale, limit, dev, vec_all[n_cand:n_cand + k],
                     idx_all[n_cand:n_cand + k], first)
        else:
            stack = block.reshape(k, w, 3)
            dev[:] = window_stats(stack)[1]
            cand = np.flatnonzero(dev / scale < limit)
            c = cand.size
            if c:
                vec_all[n_cand:n_cand + c] = robust_vectors(stack[cand], statistic)
                idx_all[n_cand:n_cand + c] = cand + first
        if not np.all(np.isfinite(dev)):
            _check_finite(block)  # raises on NaN/inf; else huge values overflowed, as before
        first += k
        n_cand += c
    _check_finite(tail)
    return WindowScan(deviation=dev_all[:first], index=idx_all[:n_cand],
                      vectors=vec_all[:n_cand], n_samples=first * w + tail.shape[0],
                      window_size=w)


def _grown(arr, size, keep):
    out = np.empty((size,) + arr.shape[1:], dtype=arr.dtype)
    out[:keep] = arr[:keep]
    return out


def passive_windows(raw: Source, window_size: int,
                    threshold: float) -> tuple[BoolArray, FloatArray]:
    """Return the paper's detector verdicts on the tumbling windows of ``raw``.

    The verdicts of :func:`accel_selfcal.core.detector.detect_activity` (the trailing
    partial window is left out), computed in one chunked pass (:func:`scan_windows`).

    Returns
    -------
    passive : ndarray of bool, shape (K,)
    deviation : ndarray of float, shape (K,)
        ``m_i`` per window, in input units.
    """
    s = _check_threshold(threshold)
    scan = scan_windows(raw, window_size, limit=-np.inf)
    return ~_verdicts(scan.deviation, scan.m, s), scan.deviation


def still_vectors(raw: Source, window_size: int, threshold: float, prior: CalibrationMap,
                  statistic: str = 'midmean', max_deviation_g: Optional[float] = 0.06,
                  chunk_samples: Optional[int] = None, kernel: Optional[bool] = None,
                  norm_band: Optional[tuple[float, float]] = NORM_BAND_G) -> FloatArray:
    """Return the robust vectors (raw units) of the usable still windows of ``raw``.

    A window is used when the paper's detector calls it passive, its mean absolute
    deviation is below ``max_deviation_g`` under the prior, and its norm under the prior
    is within ``norm_band`` (default 0.5..1.5 g: not free fall, not a clipped or
    saturated reading; None: no norm test, for a caller that judges the norm under a
    better map than ``prior``, as :func:`accel_selfcal.core.gravity.calibrate_gravity`
    does).

    ``raw`` is an (N, 3) array, a memory-mapped ``.npy`` or an iterable of (n, 3) chunks
    (see :func:`scan_windows`); the result is the same whichever way it is cut.
    """
    s = _check_threshold(threshold)
    scale = float(np.mean(np.abs(prior.sensitivity)))
    limit = np.inf if max_deviation_g is None else float(max_deviation_g)
    if max_deviation_g is None:
        scale = 1.0
    scan = scan_windows(raw, window_size, statistic, scale, limit, chunk_samples, kernel)
    passive = ~_verdicts(scan.deviation, scan.m, s)
    nk = kernels.compiled(scan.index.size) if kernel is not False else None
    if nk is not None:  # the same selection in one compiled pass (core/kernels.py)
        lo, hi = (-np.inf, np.inf) if norm_band is None else (float(norm_band[0]),
                                                              float(norm_band[1]))
        has_matrix = prior.matrix is not None
        return nk.still_select(scan.vectors, scan.index, passive, prior.offset,
                               prior.sensitivity,
                               prior.matrix if has_matrix else np.eye(3), has_matrix, lo, hi)
    vec = scan.vectors[passive[scan.index]]
    if vec.shape[0] == 0:
        return np.zeros((0, 3))
    if norm_band is None:
        return vec
    norm = np.linalg.norm(prior.apply(vec), axis=1)
    return vec[(norm > norm_band[0]) & (norm < norm_band[1])]


def apply_chunks(cal: CalibrationMap, source: Source,
                 chunk_samples: Optional[int] = None) -> Iterator[FloatArray]:
    """Yield ``cal.apply`` of ``source`` (array, memmap or iterable of chunks) chunk by chunk.

    Write each into a memory-mapped output, or reduce it, to apply a recording larger than
    memory; the chunks concatenated equal ``cal.apply(whole array)`` bit for bit.
    """
    chunks: Iterable[ArrayLike]
    if is_chunk_stream(source):
        chunks = source  # type: ignore[assignment]
    else:
        chunks = iter_chunks(source, chunk_samples)  # type: ignore[arg-type]
    for chunk in chunks:
        yield cal.apply(_check_chunk(chunk))
