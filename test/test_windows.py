"""The chunked still-window pass: equal to the whole-array form, kernel equal to numpy."""
import os
import subprocess
import sys

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from accel_selfcal.core import kernels, networks
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.detector import detect_activity, window_stats
from accel_selfcal.core.gravity import calibrate_gravity
from accel_selfcal.core.windows import (apply_chunks, iter_chunks, NORM_BAND_G,
                                        robust_vectors, scan_windows, still_vectors)

W, S = 40, 1.2
PRIOR = CalibrationMap([0.02, -0.03, 0.01], [1.02, 0.97, 1.0], method='factory')


def _kernel():
    """Skip only where numba is absent (it is pinned in requirements.txt)."""
    pytest.importorskip('numba')
    assert kernels.scan_kernel() is not None, kernels.status()


def recording(n=48_000, seed=0, quantised=False):
    """Still poses all over the sphere with movement between them, in g (float64)."""
    rng = np.random.default_rng(seed)
    out = np.empty((n, 3))
    pos = 0
    while pos < n:
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        hold = int(rng.integers(100, 1200))
        out[pos:pos + hold] = u + rng.normal(0, 0.004, 3)
        pos += hold
        move = int(rng.integers(40, 400))
        out[pos:pos + move] = u + rng.normal(0, 0.3, (len(out[pos:pos + move]), 3))
        pos += move
    raw = PRIOR.inverse(out)
    if quantised:  # 8-bit count grid in g, many ties in each window
        raw = np.round(raw * 23.0) / 23.0
    return raw


def reference_still_vectors(raw, w, s, prior, statistic='midmean', max_deviation_g=0.06):
    """The whole-array form as it was before the chunked pass (the reference)."""
    raw = np.asarray(raw)
    k = raw.shape[0] // w
    blocks = raw[:k * w].reshape(k, w, 3)
    _, dev = window_stats(blocks)
    m = dev.mean()
    passive = dev / m < s
    if max_deviation_g is not None:
        passive &= dev / np.mean(np.abs(prior.sensitivity)) < max_deviation_g
    vec = robust_vectors(blocks[passive], statistic)
    norm = np.linalg.norm(prior.apply(vec), axis=1)
    return vec[(norm > NORM_BAND_G[0]) & (norm < NORM_BAND_G[1])]


def split(raw, cuts):
    """Yield ``raw`` cut at the sorted positions ``cuts`` (copies, as a reader would give)."""
    bounds = [0, *sorted(cuts), raw.shape[0]]
    for a, b in zip(bounds[:-1], bounds[1:]):
        yield np.array(raw[a:b])


# -- chunked == whole array ---------------------------------------------------------------
@pytest.mark.parametrize('kernel', [False, None])
@pytest.mark.parametrize('chunk', [40, 41, 999, 4000, 1 << 18])
def test_chunked_equals_whole_array_for_any_chunk_size(chunk, kernel):
    raw = recording()
    ref = reference_still_vectors(raw, W, S, PRIOR)
    assert ref.shape[0] > 200, 'the recording must have still windows'
    got = still_vectors(raw, W, S, PRIOR, chunk_samples=chunk, kernel=kernel)
    assert np.array_equal(got, ref)
    # the same chunk size as an iterable of chunks that are not whole windows
    stream = still_vectors(iter_chunks(raw, chunk + 7), W, S, PRIOR, kernel=kernel)
    assert np.array_equal(stream, ref)


@settings(max_examples=25, deadline=None)
@given(cuts=st.lists(st.integers(0, 48_000), max_size=12), window=st.integers(2, 150),
       statistic=st.sampled_from(['midmean', 'median']))
def test_windows_straddling_chunk_boundaries(cuts, window, statistic):
    raw = recording(quantised=True)
    ref = reference_still_vectors(raw, window, S, PRIOR, statistic)
    got = still_vectors(split(raw, cuts), window, S, PRIOR, statistic)
    assert np.array_equal(got, ref)
    whole = scan_windows(raw, window)
    parts = scan_windows(split(raw, cuts), window)
    assert np.array_equal(whole.deviation, parts.deviation)
    assert np.array_equal(whole.vectors, parts.vectors)
    assert parts.n_samples == raw.shape[0]


def test_scan_keeps_only_candidates_and_counts_the_tail():
    raw = recording(4_019)
    scan = scan_windows(raw, W, scale=1.0, limit=0.06)
    k = raw.shape[0] // W
    assert scan.deviation.shape == (k,) and scan.n_samples == 4_019
    assert np.array_equal(scan.index, np.flatnonzero(scan.deviation < 0.06))
    assert scan.m == pytest.approx(scan.deviation.mean())
    none = scan_windows(raw, W, limit=-np.inf)
    assert none.index.size == 0 and none.vectors.shape == (0, 3)
    assert scan_windows(raw[:W - 1], W).m == 0.0


def test_detector_batch_path_unchanged():
    raw = recording(20_000)
    res = detect_activity(raw, W, S)
    _, dev = window_stats(raw[:(20_000 // W) * W].reshape(-1, W, 3))
    assert np.array_equal(res.deviation, dev)
    assert np.array_equal(res.window_active, ~(dev / dev.mean() < S))


def test_memmap_input_equals_in_memory(tmp_path):
    raw = recording(60_000, seed=3)
    path = tmp_path / 'rec.npy'
    np.save(path, raw)
    mapped = np.load(path, mmap_mode='r')
    assert np.array_equal(still_vectors(mapped, W, S, PRIOR, chunk_samples=5_000),
                          reference_still_vectors(raw, W, S, PRIOR))
    a = calibrate_gravity(mapped, W, S, PRIOR)
    b = calibrate_gravity(raw, W, S, PRIOR)
    assert np.array_equal(a.offset, b.offset) and np.array_equal(a.sensitivity, b.sensitivity)
    out = np.lib.format.open_memmap(tmp_path / 'out.npy', mode='w+', shape=raw.shape)
    pos = 0
    for chunk in apply_chunks(a, mapped, chunk_samples=7_000):
        out[pos:pos + chunk.shape[0]] = chunk
        pos += chunk.shape[0]
    assert pos == raw.shape[0] and np.array_equal(out, a.apply(raw))


def test_bad_input_is_refused_in_any_chunk():
    raw = recording(4_000)
    bad = raw.copy()
    bad[2_345, 1] = np.nan
    for source in (bad, split(bad, [1_000, 2_350])):
        with pytest.raises(ValueError, match='NaN or infinite'):
            still_vectors(source, W, S, PRIOR)
    tail = raw.copy()
    tail[3_990, 0] = np.inf  # in the trailing partial window: never judged, still refused
    with pytest.raises(ValueError, match='NaN or infinite'):
        scan_windows(tail[:4_000 - 3], W)
    with pytest.raises(ValueError, match='shape'):
        still_vectors(split(raw[:, :2], [10]), W, S, PRIOR)
    with pytest.raises(ValueError, match='statistic'):
        scan_windows(raw, W, statistic='mode')
    with pytest.raises(ValueError, match='window_size'):
        scan_windows(raw, 1)


# -- compiled kernel == numpy reference ---------------------------------------------------
@pytest.mark.parametrize('dtype', [np.uint8, np.int16, np.float32, np.float64])
@pytest.mark.parametrize('window', [2, 3, 4, 7, 40, 64, 127, 128, 129, 200, 1024, 1100])
def test_kernel_scan_is_bit_identical_to_numpy(dtype, window):
    _kernel()
    if dtype == np.float64:
        raw = recording(30_003, seed=window)
    elif dtype == np.float32:
        raw = recording(30_003, seed=window, quantised=True).astype(np.float32)
    else:  # 8-bit counts
        raw = np.round(recording(30_003, seed=window) * 23.0 + 128.0).astype(dtype)
    scale = 23.0 if raw.dtype.kind in 'iu' else 1.0
    fast = scan_windows(raw, window, scale=scale, limit=0.06, chunk_samples=7_001, kernel=True)
    ref = scan_windows(raw, window, scale=scale, limit=0.06, chunk_samples=7_001, kernel=False)
    assert fast.index.size > 0
    assert np.array_equal(fast.deviation, ref.deviation)
    assert np.array_equal(fast.index, ref.index)
    assert np.array_equal(fast.vectors, ref.vectors)


def test_kernel_takes_any_layout_and_leaves_other_dtypes_to_numpy():
    _kernel()
    raw = recording(12_000, seed=6)
    ref = scan_windows(raw, W, limit=0.06, kernel=False)
    wide = np.hstack([raw, raw[:, :1]])[:, :3]  # a strided view
    for variant in (np.asfortranarray(raw), wide, raw.astype('>f8'), raw.astype(np.float16)):
        exact = variant.dtype != np.float16
        got = scan_windows(variant, W, limit=0.06)
        want = ref if exact else scan_windows(variant, W, limit=0.06, kernel=False)
        assert np.array_equal(got.deviation, want.deviation)
        assert np.array_equal(got.vectors, want.vectors)
    cal = CalibrationMap([0.1, 0.0, -0.1], [1.1, 0.9, 1.0])
    assert np.array_equal(cal.apply(raw.astype('>f8')), cal.apply(raw))
    assert np.array_equal(cal.apply(wide), cal.apply(raw))


def test_kernel_calibration_equals_numpy_calibration(monkeypatch):
    _kernel()
    raw = recording(80_000, seed=4)
    fast = calibrate_gravity(raw, W, S, PRIOR)
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    assert kernels.scan_kernel() is None and kernels.apply_kernel() is None
    ref = calibrate_gravity(raw, W, S, PRIOR)
    assert np.array_equal(fast.offset, ref.offset)
    assert np.array_equal(fast.sensitivity, ref.sensitivity)
    with pytest.raises(RuntimeError, match='unavailable'):
        scan_windows(raw, W, kernel=True)


@pytest.mark.parametrize('matrix', [None, [[1.0, 0.01, -0.02], [0.0, 0.99, 0.03],
                                           [0.02, -0.01, 1.01]]])
@pytest.mark.parametrize('dtype', [np.uint8, np.float64])
def test_kernel_apply_is_bit_identical_to_numpy(monkeypatch, matrix, dtype):
    _kernel()
    rng = np.random.default_rng(1)
    raw = rng.normal(128, 30, (20_000, 3)).clip(0, 255).astype(dtype)
    cal = CalibrationMap([127.0, 129.5, 128.2], [23.1, -22.9, 23.4], matrix=matrix)
    fast = cal.apply(raw)
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    ref = cal.apply(raw)
    assert fast.dtype == ref.dtype == np.float64
    assert np.array_equal(fast, ref)
    monkeypatch.delenv('ACCEL_SELFCAL_KERNEL')
    if dtype == np.float64:  # in place
        inplace = raw.copy()
        assert cal.apply(inplace, out=inplace) is inplace
        assert np.array_equal(inplace, ref)
    with pytest.raises(ValueError, match='out must be'):
        cal.apply(raw, out=np.empty((10, 3)))


def test_midmean_network_partitions_and_sorts_the_middle():
    rng = np.random.default_rng(2)
    for w in (2, 3, 5, 8, 13, 40, 64, 100, 128):
        pairs = networks.midmean_network(w)
        assert all(0 <= i < j < w for i, j in pairs)
        cut = w // 4
        for _ in range(200):
            x = list(rng.choice([0.0, 0.5, 1.0, rng.normal()], size=w))
            for i, j in pairs:
                if x[j] < x[i]:
                    x[i], x[j] = x[j], x[i]
            ordered = sorted(x)
            assert x[cut:w - cut] == ordered[cut:w - cut]
            assert sorted(x[:cut]) == ordered[:cut]


def test_without_numba_the_numpy_reference_is_selected():
    code = ('import sys; sys.modules["numba"] = None\n'
            'import numpy as np\n'
            'from accel_selfcal.core import kernels\n'
            'from accel_selfcal.core.windows import scan_windows\n'
            'print(kernels.status())\n'
            'print(scan_windows(np.zeros((100, 3)), 10).index.size)\n')
    env = dict(os.environ)
    env.pop('ACCEL_SELFCAL_KERNEL', None)
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    status, count = out.stdout.split('\n')[:2]
    assert status.startswith('numpy (numba not importable')
    assert count == '10'


# -- threads and the estimator's compiled steps ---------------------------------------------
@pytest.mark.parametrize('window', [4, 40, 200, 1100])
def test_threaded_scan_is_the_same_for_any_number_of_parts(window):
    _kernel()
    from accel_selfcal.core import _kernels_numba as nk
    raw = recording(90_001, seed=window)
    k = raw.shape[0] // window
    outs = []
    for parts in (1, 2, 3, 7):
        dev, vec, idx = np.empty(k), np.empty((k, 3)), np.empty(k, np.int64)
        c = nk.scan_windows(raw, window, 1.0, 0.06, dev, vec, idx, 5, parts)
        outs.append((dev, vec[:c], idx[:c]))
    ref = scan_windows(raw, window, limit=0.06, kernel=False)
    assert ref.index.size > 0
    for dev, vec, idx in outs:
        assert np.array_equal(dev, ref.deviation)
        assert np.array_equal(vec, ref.vectors)
        assert np.array_equal(idx, ref.index + 5)


@pytest.mark.parametrize('band', [None, (0.9, 1.1), (0.5, 1.5)])
def test_compiled_selection_honours_the_norm_band(monkeypatch, band):
    _kernel()
    raw = recording(60_000, seed=9)
    fast = still_vectors(raw, W, S, PRIOR, norm_band=band)
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    ref = still_vectors(raw, W, S, PRIOR, norm_band=band)
    assert ref.shape[0] > 0
    assert np.array_equal(fast, ref)


def test_one_thread_unless_asked(monkeypatch):
    _kernel()
    monkeypatch.delenv('ACCEL_SELFCAL_THREADS', raising=False)
    assert kernels.threads() == 1
    monkeypatch.setenv('ACCEL_SELFCAL_THREADS', 'x')
    assert kernels.threads() == 1
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    monkeypatch.setenv('ACCEL_SELFCAL_THREADS', '0')
    assert kernels.threads() == 1


def test_one_or_two_numba_threads_give_the_same_calibration(monkeypatch):
    _kernel()
    import numba
    raw = recording(200_000, seed=8)
    assert raw.shape[0] >= kernels.MIN_PARALLEL_SAMPLES
    saved = numba.get_num_threads()
    got = []
    try:
        for n in (1, numba.config.NUMBA_NUM_THREADS):
            numba.set_num_threads(n)
            monkeypatch.setenv('ACCEL_SELFCAL_THREADS', str(n))
            assert kernels.threads() == n
            cal = calibrate_gravity(raw, W, S, PRIOR)
            got.append((cal.offset, cal.sensitivity, cal.apply(raw)))
    finally:
        numba.set_num_threads(saved)
    for a, b in zip(*got):
        assert np.array_equal(a, b)


@pytest.mark.parametrize('parts', [1, 2, 5])
@pytest.mark.parametrize('layout', ['C', 'F', 'int16'])
def test_threaded_and_flat_apply_are_bit_identical_to_numpy(parts, layout):
    _kernel()
    from accel_selfcal.core import _kernels_numba as nk
    rng = np.random.default_rng(3)
    raw = rng.normal(0.1, 1.0, (10_007, 3))
    if layout == 'F':
        raw = np.asfortranarray(raw)
    elif layout == 'int16':
        raw = np.round(raw * 1000).astype(np.int16)
    cal = CalibrationMap([0.01, -0.2, 0.03], [1.01, 0.98, -1.02])
    ref = (raw - cal.offset) / cal.sensitivity
    out = np.empty(raw.shape)
    nk.apply_rows(raw, cal.offset, cal.sensitivity, np.eye(3), False, out, parts)
    assert np.array_equal(out, ref)


def test_estimator_steps_compiled_equal_their_numpy_forms(monkeypatch):
    _kernel()
    from accel_selfcal.core import gravity
    rng = np.random.default_rng(4)
    g = rng.normal(size=(20_000, 3))
    g[:8] = [[1, 1, 0], [0, 0, 0], [-1, -1, -1], [1, -1, 1], [0, 1, 1], [0, 0, -1],
             [0.5, 0.5, -0.5], [2, -2, 2]]  # ties between axes, the origin
    vec = 1.0 + 0.03 * rng.normal(size=g.shape)
    vec[::97] += 0.4  # outliers within their bins
    cal = CalibrationMap([0.01, 0.02, -0.01], [1.01, 0.99, 1.0])

    def run():
        out = {n: gravity.direction_bin(g, n) for n in (1, 2, 6, 16)}
        bins = gravity.BinSet(6, 0.05)
        bins.add_many(out[6], vec)
        out['bins'] = (bins.weight, bins.count, bins.mean, bins.m2)
        out['error'] = gravity.calibration_error(vec, cal)
        return out

    assert kernels.compiled(g.shape[0]) is not None
    fast = run()
    monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
    assert kernels.compiled(g.shape[0]) is None
    ref = run()
    for key in (1, 2, 6, 16):
        assert fast[key].dtype == ref[key].dtype
        assert np.array_equal(fast[key], ref[key])
    for a, b in zip(fast['bins'], ref['bins']):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    assert fast['error'] == ref['error']
    g[5] = np.nan  # not finite: the numpy form answers (the kernels take finite input)
    monkeypatch.delenv('ACCEL_SELFCAL_KERNEL')
    with np.errstate(invalid='ignore'):
        nan_fast = gravity.direction_bin(g, 6)
        monkeypatch.setenv('ACCEL_SELFCAL_KERNEL', 'numpy')
        assert np.array_equal(nan_fast, gravity.direction_bin(g, 6))


def test_a_forked_worker_after_threaded_kernels_runs_them_on_one_thread(tmp_path):
    _kernel()
    code = (
        'import concurrent.futures, multiprocessing, numpy as np\n'
        'from accel_selfcal.core import kernels\n'
        'from accel_selfcal.core.calibration import CalibrationMap\n'
        'def work(_):\n'
        '    x = np.ones((200_000, 3))\n'
        '    cal = CalibrationMap([1, 0, 0], [2, 2, 2])\n'
        '    return kernels.threads(), float(cal.apply(x)[0, 1])\n'
        'if __name__ == "__main__":\n'
        '    print(kernels.threads(), work(0))\n'
        '    ctx = multiprocessing.get_context("fork")\n'
        '    with concurrent.futures.ProcessPoolExecutor(2, mp_context=ctx) as pool:\n'
        '        print(list(pool.map(work, range(2))))\n')
    script = tmp_path / 'fork.py'
    script.write_text(code)
    env = dict(os.environ, NUMBA_NUM_THREADS='2', ACCEL_SELFCAL_THREADS='0')
    env.pop('ACCEL_SELFCAL_KERNEL', None)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    first, children = out.stdout.strip().splitlines()[-2:]
    assert first.startswith('2 ')
    assert children == '[(1, 0.5), (1, 0.5)]'
