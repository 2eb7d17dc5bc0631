"""The C firmware (firmware/) against the Python core, through its host build (ctypes).

The host library is built with ``make -C firmware host`` (gcc); the tests skip only when
gcc or make is missing. Vectors: the simulator's four scenarios (seed 0; drift and
freeliving 1 h) and the real recordings made into 8-bit counts (shared_data fixture).
"""
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
TOOLS = REPO / 'firmware' / 'tools'
sys.path.insert(0, str(TOOLS))

import fwlib  # noqa: E402


@pytest.fixture(scope='module')
def libs():
    """Build the host libraries; return {'default': lib, 's08': lib}."""
    if shutil.which('gcc') is None or shutil.which('make') is None:
        pytest.skip('gcc or make is not installed: the firmware host build needs both')
    fwlib.build_host()
    return {'default': fwlib.load_lib(fwlib.LIB),
            's08': fwlib.load_lib(fwlib.LIB.with_name('libaccel_fw_s08.so'))}


@pytest.fixture(scope='module')
def sim_vectors():
    """Return the simulator's vectors."""
    return fwlib.sim_vectors()


@pytest.fixture
def real_vectors(shared_data):
    """Return the real recordings as 8-bit counts (shared_data skips where absent)."""
    vecs = fwlib.real_vectors(shared_data)
    if not vecs:
        pytest.skip('no recording found in ../shared/data')
    return vecs


#: FW_FINE_SHIFT of each build: the median is always inside its coarse bin of 2^shift counts.
#: 'default' is the host and Cortex-M build (cluster model of the mean length, FW_CLUSTERS=8);
#: 's08' the MC9S08QG8 image's settings (FW_FINE_SHIFT=4, FW_CLUSTERS=0: the lagged length).
SHIFT = {'default': 5, 's08': 4}


def _check_vector(lib, build, name, raw, settings=None):
    settings = settings or fwlib.Settings()
    host = fwlib.run_host(lib, settings, raw)
    ref = fwlib.run_python(settings, raw)
    res = fwlib.compare(settings, host, ref)
    # detector: identical flags per sample and verdicts per window
    assert res['flags_identical'], (name, build, res['flag_mismatches'])
    assert res['window_verdicts_identical'], (name, build)
    # median: never wrong where the firmware says exact; always within the coarse bin
    assert res['medians_exact_flag_wrong'] == 0, (name, build, res)
    assert res['median_max_abs_error_counts'] < 2 ** SHIFT[build], (name, build, res)
    # mean length: within the firmware's own runtime bound
    assert res['length_within_bound'], (name, build, res)
    return res, host, ref


def _check_default_output(name, res):
    # the host and Cortex-M build (FW_FINE_SHIFT=5, the cluster model of the mean length):
    # once the map applies, the medians are the core's and every sample is within one
    # count-equivalent of the core's output
    assert res['medians_identical_warm_windows'] == res['medians_warm_windows'], (name, res)
    assert res['length_rel_error_max_warm'] <= 0.04, (name, res)
    assert res['out_err_count_equiv'] <= 1.0, (name, res)
    assert res['out_within_1_fraction'] == 1.0, (name, res)


@pytest.mark.parametrize('build', ['default', 's08'])
def test_simulator_vectors_agree(libs, sim_vectors, build):
    results = {}
    for name, raw in sim_vectors:
        results[name], _, _ = _check_vector(libs[build], build, name, raw)
        if build == 'default':
            _check_default_output(name, results[name])
    # the paper's showcase: medians identical in every window and output within 1 count
    show = results['sim_showcase']
    assert show['medians_identical_windows'] == show['medians_learned_windows']
    assert show['out_err_count_equiv'] <= 1.0, show
    for name, res in results.items():
        # the final medians equal the core's wherever the stream saw enough activity
        if res['active_windows'] >= 30:
            assert res['medians_identical_final'], (name, res)
        # the S08 build (16-value fine bins, lagged length: its RAM holds no more) is not
        # within 1 on every sample of every vector: see firmware/README.md
        assert res['out_within_1_fraction'] >= 0.95, (name, res)


@pytest.mark.parametrize('build', ['default', 's08'])
def test_real_recordings_agree(libs, real_vectors, build):
    for name, raw in real_vectors:
        res, _, _ = _check_vector(libs[build], build, name, raw)
        if build == 'default':
            _check_default_output(name, res)
        if name == 'real_mobgap':
            assert res['medians_identical_windows'] == res['medians_learned_windows']
            assert res['out_err_count_equiv'] <= 1.0, res


def test_cluster_model_follows_a_median_jump(libs):
    # a few windows around one posture, then many around another 22 counts away (a sensor
    # turned over): the median leaves the first posture, and the lengths summed while it was
    # there grow from about 4 counts to about 30. The lagged sum (the S08 build) keeps the
    # old lengths; the cluster model moves them with the median
    rng = np.random.default_rng(7)
    w = 40
    settings = fwlib.Settings(window=w, threshold=0.01, warmup=1, min_reference_g=0.0)
    parts = [np.clip(rng.normal((150, 128, 128) if k < 8 else (128, 128, 150), 3.0,
                                size=(w, 3)), 0, 255) for k in range(60)]
    raw = np.rint(np.vstack(parts)).astype(np.uint8)

    def rel_error(lib):
        host = fwlib.run_host(lib, settings, raw)
        assert host['window_active'].all()
        # the exact mean length at the build's own median, after every window
        errs = []
        for j in range(len(host['length'])):
            med = host['med2'][j] / 2.0
            exact = np.linalg.norm(raw[:(j + 1) * w] - med, axis=1).mean()
            errs.append(abs(host['length'][j] - exact) / exact)
        return max(errs)

    assert rel_error(libs['default']) <= 0.01
    assert rel_error(libs['s08']) >= 0.03


def _long_active_stream(windows=1100, w=40):
    """Return (settings, counts): active windows of samples near one point.

    With 1100 windows (44 000 samples) some cluster passes 2^15 samples, so every sum of
    step 2 is halved.
    """
    rng = np.random.default_rng(3)
    settings = fwlib.Settings(window=w, threshold=0.01, warmup=1, min_reference_g=0.0)
    centres = rng.integers(126, 131, size=(windows, 3))
    raw = np.rint(np.clip(np.repeat(centres, w, axis=0)
                          + rng.normal(0, 4.0, size=(windows * w, 3)), 0, 255)).astype(np.uint8)
    return settings, raw


def test_length_sums_halved_on_a_long_stream(libs):
    # the halving keeps L the exact mean length
    settings, raw = _long_active_stream()
    host = fwlib.run_host(libs['default'], settings, raw)
    assert host['window_active'].all()
    assert np.any(np.diff(host['len_n']) < 0), 'no halving happened'
    med = host['med2'][-1] / 2.0
    assert np.array_equal(med, np.median(raw, axis=0))
    exact = np.linalg.norm(raw - med, axis=1).mean()
    assert abs(host['length'][-1] - exact) <= 0.01 * exact, (host['length'][-1], exact)


def test_detector_with_horizon_and_other_windows(libs, sim_vectors):
    # forgetting in the detector's reference and other W / s: flags stay identical
    for window, threshold, horizon in ((20, 0.8, 50), (10, 1.5, 0), (33, 1.0, 7)):
        settings = fwlib.Settings(window=window, threshold=threshold, horizon=horizon,
                                  warmup=5)
        for name, raw in sim_vectors[:2]:
            host = fwlib.run_host(libs['default'], settings, raw)
            from accel_selfcal.core.detector import ActivityDetector
            det = ActivityDetector(window, settings.threshold_used, horizon,
                                   min_m=settings.min_m_used)
            flags, _ = det.update_many(raw.astype(np.float64))
            assert np.array_equal(host['flags'], flags), (name, window, threshold, horizon)


def test_exact_median_rule_on_synthetic_windows(libs):
    # integer data whose medians sit on even splits: the firmware's rule is numpy's
    rng = np.random.default_rng(14)
    settings = fwlib.Settings(window=8, threshold=0.01, warmup=1, min_reference_g=0.0)
    raw = rng.integers(100, 110, size=(8 * 40, 3)).astype(np.uint8)
    host = fwlib.run_host(libs['default'], settings, raw)
    active = host['window_active']
    for j in np.flatnonzero(active)[:25]:
        chosen = np.vstack([raw[k * 8:(k + 1) * 8] for k in np.flatnonzero(active[:j + 1])])
        assert np.array_equal(host['med2'][j], np.rint(2 * np.median(chosen, axis=0))), j
        assert host['exact'][j] == 7


def test_fixed_point_apply_matches_the_map(libs, sim_vectors):
    # the calibrated output of the last sample equals the core map within Q10 rounding
    name, raw = sim_vectors[0]
    settings = fwlib.Settings()
    host = fwlib.run_host(libs['default'], settings, raw)
    ref = fwlib.run_python(settings, raw)
    cal = ref['map']
    assert cal.method == 'gietzelt2008'
    fw_g = host['out'][-200:] / 2 ** fwlib.Q
    py_g = (raw[-200:] - cal.offset) / cal.sensitivity
    assert np.max(np.abs(fw_g - py_g) * cal.sensitivity) <= 1.0


def test_firmware_is_not_installed_with_the_package():
    # firmware/ is C and tooling: neither a Python package nor in setup.py's data_files
    sys_path = str(REPO)
    code = ('import setuptools, sys; sys.argv=["setup.py", "--name"]; '
            'from setuptools import find_packages; '
            'print(sorted(find_packages(exclude=["test", "test.*", "bench", "bench.*"])))')
    out = subprocess.run([sys.executable, '-c', code], cwd=sys_path, capture_output=True,
                         text=True, check=True).stdout
    assert 'firmware' not in out
    assert 'firmware' not in (REPO / 'setup.py').read_text()
    assert not (REPO / 'firmware' / '__init__.py').exists()


def _busy_vector(seed=3, windows=36, width=40):
    """Return 8-bit counts in which most windows are active, in ever new postures.

    More active windows than clusters (so they merge), and postures far apart (so the
    median moves): every step of the learner runs within a few hundred samples.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for w in range(windows):
        posture = 128 + rng.integers(-23, 24, size=3)
        moving = (w % 5) != 4
        t = np.arange(width)[:, None]
        sig = posture + (8.0 * np.sin(0.9 * t + rng.uniform(0, 6, size=3)) if moving else 0)
        rows.append(np.clip(np.rint(sig + rng.normal(0, 0.6, (width, 3))), 0, 255))
    return np.vstack(rows).astype(np.uint8)


@pytest.mark.slow
@pytest.mark.parametrize('target,bench', [('sim', 'fw_bench_s08'), ('sim-full', 'fw_bench')])
def test_simulator_run_is_identical_to_the_host(libs, target, bench):
    # vectors inside uCsim's HCS08 simulator against the host runner of the same settings:
    # the QG8 image's ('sim') and the host's own settings on the same core ('sim-full';
    # its first run found an SDCC struct-copy bug that the host build did not have).
    # The full runs: make -C firmware sim-test sim-full-test
    if shutil.which('sdcc') is None or shutil.which('shc08') is None:
        pytest.skip('sdcc / sdcc-ucsim not installed (make -C firmware deps)')
    subprocess.run(['make', '-s', '-C', str(REPO / 'firmware'), target], check=True,
                   capture_output=True)
    import sim_run
    import tempfile
    image = REPO / 'firmware' / 'build' / target.replace('-', '') / 'sim.ihx'
    host_bench = REPO / 'firmware' / 'build' / 'host' / bench
    _, raw = fwlib.sim_vectors()[0]
    for name, vec in (('showcase', raw[:200]), ('busy', _busy_vector())):
        with tempfile.TemporaryDirectory() as tmp:
            res = sim_run.run_vector(fwlib.Settings(), vec, tmp, 0x7C00, 0x7EF0, 0x7F00,
                                     image=image, host_bench=host_bench)
        assert res['identical_to_host'], (name, res)
        assert res['cycles_measured'] == len(vec)
        assert 0 < res['stack_bytes'] < 400


@pytest.mark.slow
def test_simulator_halving_is_identical_to_the_host(libs):
    # the halving of step 2's sums (rare: a cluster past 2^15 samples) on the HCS08 build
    # with the host's settings, against the host runner (about 40 s in the simulator)
    if shutil.which('sdcc') is None or shutil.which('shc08') is None:
        pytest.skip('sdcc / sdcc-ucsim not installed (make -C firmware deps)')
    subprocess.run(['make', '-s', '-C', str(REPO / 'firmware'), 'sim-full'], check=True,
                   capture_output=True)
    import sim_run
    import tempfile
    settings, raw = _long_active_stream()
    host = fwlib.run_host(libs['default'], settings, raw)
    assert np.any(np.diff(host['len_n']) < 0), 'no halving happened'
    build = REPO / 'firmware' / 'build'
    with tempfile.TemporaryDirectory() as tmp:
        res = sim_run.run_vector(settings, raw, tmp, 0x7C00, 0x7EF0, 0x7F00,
                                 image=build / 'simfull' / 'sim.ihx',
                                 host_bench=build / 'host' / 'fw_bench')
    assert res['identical_to_host'], res
