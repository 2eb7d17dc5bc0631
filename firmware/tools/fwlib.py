"""Host side of the firmware: ctypes binding, the Python-core reference, the test vectors.

Used by test/test_firmware.py, tools/make_vectors.py, tools/sim_run.py and tools/report.py.
Not part of the accel_selfcal package (firmware/ is outside it on purpose).
"""
import ctypes
from fractions import Fraction
import pathlib
import subprocess

import numpy as np

FIRMWARE = pathlib.Path(__file__).resolve().parents[1]
REPO = FIRMWARE.parent
LIB = FIRMWARE / 'build' / 'host' / 'libaccel_fw.so'
SHARED_DATA = REPO.parent / 'shared' / 'data'

#: FW_MAX_WINDOW in accel_fw.h: the longest window the state buffers.
MAX_WINDOW = 40
#: Output fixed point of fw_sample (FW_Q in accel_fw.h).
Q = 10
#: ZSTAR counts per g used to turn recordings in g into 8-bit counts (bench/sweep_detector.py).
COUNTS_PER_G = 23.25


class FwConfig(ctypes.Structure):
    """Mirror of ``fw_config`` in include/accel_fw.h."""

    _fields_ = [('window', ctypes.c_uint8), ('s_num', ctypes.c_uint16),
                ('s_den', ctypes.c_uint16), ('min_d16', ctypes.c_uint32),
                ('horizon', ctypes.c_uint16), ('warmup', ctypes.c_uint16),
                ('prior_zero2', ctypes.c_uint16), ('prior_k', ctypes.c_uint32)]


class Settings:
    """One set of settings, in the Python core's terms and as ``fw_config``.

    The threshold becomes the fraction ``s_num / s_den`` (denominator <= 1000) and the
    floor ``min_m`` (counts) becomes ``min_d16 = round(16 * 3 W^2 min_m)``; the Python
    reference is run with exactly those values (``threshold_used``, ``min_m_used``).
    """

    def __init__(self, window=40, threshold=1.2, horizon=0, warmup=30, min_reference_g=0.02,
                 prior_zero=128.0, prior_counts_per_g=None):
        """Derive the firmware's integer settings."""
        from accel_selfcal.core.units import nominal_counts_per_g
        self.window = int(window)
        if not 2 <= self.window <= MAX_WINDOW:
            raise ValueError(f'window must be in [2, {MAX_WINDOW}] (FW_MAX_WINDOW), got {window}')
        self.horizon = int(horizon)
        self.warmup = int(warmup)
        self.min_reference_g = float(min_reference_g)
        self.prior_zero = float(prior_zero)
        self.prior_sens = float(prior_counts_per_g or nominal_counts_per_g(4.0))
        frac = Fraction(threshold).limit_denominator(1000)
        self.s_num, self.s_den = frac.numerator, frac.denominator
        self.threshold_used = self.s_num / self.s_den
        ww3 = 3 * self.window * self.window
        self.min_d16 = int(round(16 * ww3 * self.min_reference_g * self.prior_sens))
        self.min_m_used = self.min_d16 / (16.0 * ww3)

    def fw(self):
        """Return the ``fw_config`` ctypes struct."""
        return FwConfig(self.window, self.s_num, self.s_den, self.min_d16, self.horizon,
                        self.warmup, int(round(2 * self.prior_zero)),
                        int(round(2 ** (Q + 7) / self.prior_sens)))


def build_host(quiet=True):
    """Build the shared library with ``make -C firmware host``; return its path."""
    subprocess.run(['make', '-s', '-C', str(FIRMWARE), 'host'], check=True,
                   capture_output=quiet)
    return LIB


def load_lib(path=LIB):
    """Load libaccel_fw.so and declare ``fw_run``."""
    lib = ctypes.CDLL(str(path))
    u8p = ctypes.POINTER(ctypes.c_uint8)
    i16p = ctypes.POINTER(ctypes.c_int16)
    u32p = ctypes.POINTER(ctypes.c_uint32)
    lib.fw_run.restype = ctypes.c_long
    lib.fw_run.argtypes = [ctypes.POINTER(FwConfig), u8p, ctypes.c_long, u8p, i16p, i16p,
                           u8p, u32p, u32p, u8p, u32p, ctypes.c_long,
                           ctypes.c_void_p]
    lib.fw_state_size.restype = ctypes.c_size_t
    return lib


def _ptr(arr, ctype):
    return arr.ctypes.data_as(ctypes.POINTER(ctype))


def run_host(lib, settings, raw):
    """Run the host build over ``raw`` (N, 3) uint8; return a dict of arrays."""
    raw = np.ascontiguousarray(raw, dtype=np.uint8)
    n = raw.shape[0]
    k = n // settings.window + 1
    flags = np.zeros(n, np.uint8)
    out = np.zeros((n, 3), np.int16)
    med2 = np.zeros((k, 3), np.int16)
    exact = np.zeros(k, np.uint8)
    len16 = np.zeros(k, np.uint32)
    lerr16 = np.zeros(k, np.uint32)
    wact = np.zeros(k, np.uint8)
    lenn = np.zeros(k, np.uint32)
    cfg = settings.fw()
    got = lib.fw_run(ctypes.byref(cfg), _ptr(raw, ctypes.c_uint8), n,
                     _ptr(flags, ctypes.c_uint8), _ptr(out, ctypes.c_int16),
                     _ptr(med2, ctypes.c_int16), _ptr(exact, ctypes.c_uint8),
                     _ptr(len16, ctypes.c_uint32), _ptr(lerr16, ctypes.c_uint32),
                     _ptr(wact, ctypes.c_uint8), _ptr(lenn, ctypes.c_uint32), k, None)
    nlen = np.maximum(lenn[:got], 1)
    return {'flags': flags.astype(bool), 'out': out, 'med2': med2[:got], 'exact': exact[:got],
            'length': np.where(lenn[:got] > 0, len16[:got] / 16.0 / nlen, 0.0),
            'length_bound': lerr16[:got] / 16.0 / nlen, 'len_n': lenn[:got].astype(np.int64),
            'window_active': wact[:got].astype(bool)}


def run_python(settings, raw):
    """Run the Python core over ``raw``: the pipeline's outputs and per-window learner facts.

    ``out`` and ``flags`` come from StreamingPipeline (method ``gietzelt2008``, the same
    prior); ``med``/``length`` per closed window from ActivityDetector and
    OnlineSelfCalibrator driven the way the pipeline drives them.
    """
    from accel_selfcal.core.calibration import CalibrationMap
    from accel_selfcal.core.detector import ActivityDetector
    from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
    from accel_selfcal.core.selfcal import OnlineSelfCalibrator

    prior = CalibrationMap(np.full(3, settings.prior_zero), np.full(3, settings.prior_sens),
                           method='prior')
    min_g = settings.min_m_used / settings.prior_sens
    config = PipelineConfig(window_size=settings.window, threshold=settings.threshold_used,
                            method='gietzelt2008', horizon_windows=settings.horizon,
                            warmup_windows=settings.warmup, min_reference_g=min_g)
    pipe = StreamingPipeline(config, prior)
    # the pipeline's gravity learner is not in the firmware: only the paper's map is applied
    out, flags = pipe.process(np.asarray(raw, dtype=np.float64))
    det = ActivityDetector(settings.window, settings.threshold_used, settings.horizon,
                           min_m=settings.min_m_used)
    learner = OnlineSelfCalibrator(statistic='median', horizon_windows=0,
                                   warmup_windows=max(1, settings.warmup))
    _, closed = det.update_many(np.asarray(raw, dtype=np.float64))
    med = np.full((len(closed), 3), np.nan)
    length = np.full(len(closed), np.nan)
    for j, win in enumerate(closed):
        learner.on_window(win)
        stat = learner.current_statistic()
        if stat is not None:
            med[j] = stat
            length[j] = learner.mean_length()
    return {'out': out, 'flags': flags, 'med': med, 'length': length,
            'window_active': np.array([w.active for w in closed], dtype=bool),
            'map': pipe.calibration}


def count_equiv_error(settings, host, ref):
    """Return the per-sample output error in count-equivalents of the map the core applies.

    The core's map at sample k is the prior until warm-up, then the paper's map learned
    from the last closed window (its sensitivity 2L); an error of e calibrated units is
    e * sensitivity counts.
    """
    err = np.abs(host['out'].astype(np.float64) / 2 ** Q - ref['out']).max(axis=1)
    sens = np.full(err.shape[0], settings.prior_sens)
    w = settings.window
    length = ref['length']
    warm = (np.cumsum(ref['window_active']) >= max(1, settings.warmup)) \
        & np.isfinite(length) & (np.nan_to_num(length) > 0)
    for j in np.flatnonzero(warm):
        sens[(j + 1) * w - 1:] = 2.0 * length[j]
    return err * sens


def compare(settings, host, ref):
    """Return agreement figures of a host run against the Python reference."""
    learned = np.isfinite(ref['length'])
    med_py2 = np.rint(2 * ref['med'][learned]).astype(int)
    med_fw2 = host['med2'][learned].astype(int)
    same = np.all(med_fw2 == med_py2, axis=1)
    exact_flag = host['exact'][learned] == 7
    len_err = np.abs(host['length'][learned] - ref['length'][learned])
    # the windows whose map is applied: warm-up done (the pipeline's warmup_windows)
    warm = (np.cumsum(ref['window_active']) >= max(1, settings.warmup))[learned]
    len_rel = len_err / ref['length'][learned]
    ce = count_equiv_error(settings, host, ref)
    return {
        'samples': int(ce.shape[0]),
        'windows': int(len(ref['window_active'])),
        'active_windows': int(ref['window_active'].sum()),
        'flags_identical': bool(np.array_equal(host['flags'], ref['flags'])),
        'flag_mismatches': int(np.sum(host['flags'] != ref['flags'])),
        'window_verdicts_identical': bool(np.array_equal(host['window_active'],
                                                         ref['window_active'])),
        'medians_learned_windows': int(learned.sum()),
        'medians_identical_windows': int(same.sum()),
        'medians_identical_final': bool(same[-1]) if same.size else True,
        'medians_exact_flag_windows': int(exact_flag.sum()),
        'medians_exact_flag_wrong': int(np.sum(exact_flag & ~same)),
        'median_max_abs_error_counts': float(np.max(np.abs(med_fw2 - med_py2)) / 2.0)
        if med_fw2.size else 0.0,
        'medians_warm_windows': int(warm.sum()),
        'medians_identical_warm_windows': int(np.sum(same & warm)),
        'length_rel_error_max': float(np.max(len_rel)) if learned.any() else 0.0,
        'length_rel_error_max_warm': float(np.max(len_rel[warm])) if warm.any() else 0.0,
        'length_rel_error_final': float(len_err[-1] / ref['length'][learned][-1])
        if learned.any() else 0.0,
        # the runtime bound, plus the rounding of 16 ||a - m|| to an integer per sample
        'length_within_bound': bool(np.all(len_err <= host['length_bound'][learned]
                                           + 1.0 / 32)) if learned.any() else True,
        'out_err_count_equiv': float(ce.max()) if ce.size else 0.0,
        'out_within_1_fraction': float(np.mean(ce <= 1.0)) if ce.size else 1.0,
    }


# ---- test vectors --------------------------------------------------------------------

def g_to_counts(acc_g):
    """Return 8-bit counts of a recording in g (128 + 23.25 g, rounded and clipped)."""
    return np.clip(np.rint(128.0 + COUNTS_PER_G * np.asarray(acc_g)), 0, 255).astype(np.uint8)


def sim_vectors(duration_long=3600.0):
    """Return [(name, counts)] of the simulator's scenarios (seed 0)."""
    from accel_selfcal.sim.scenarios import simulate
    out = []
    for scen, dur in (('showcase', None), ('rotational', None), ('drift', duration_long),
                      ('freeliving', duration_long)):
        rec = simulate(scen, seed=0, duration=dur)
        out.append((f'sim_{scen}', np.clip(np.rint(rec.raw), 0, 255).astype(np.uint8)))
    return out


def real_vectors(folder=SHARED_DATA):
    """Return [(name, counts)] of the real recordings made into 8-bit counts ([] if absent).

    mobgap (100 Hz, g): means of 5 samples (20 Hz), then 128 + 23.25 g, all nine files
    concatenated; imucal (204.8 Hz, 2048 counts per g): 128 + 23.25 counts / 2048.
    """
    from accel_selfcal.realdata import load_imucal_session, load_mobgap
    folder = pathlib.Path(folder)
    out = []
    mob = folder / 'mobgap_lower_back'
    if mob.is_dir():
        parts = []
        for rec in load_mobgap(mob):
            n = rec['acc_g'].shape[0] // 5
            parts.append(rec['acc_g'][:n * 5].reshape(n, 5, 3).mean(axis=1))
        out.append(('real_mobgap', g_to_counts(np.vstack(parts))))
    imu = folder / 'imucal_six_position'
    if imu.is_dir():
        sess = load_imucal_session(imu)
        out.append(('real_imucal', g_to_counts(sess['counts'] / 2048.0)))
    return out
