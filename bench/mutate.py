"""Mutation testing by a tool (mutmut 3), module by module, each against the tests that cover it.

Run: ``make mutate`` (installs mutmut from requirements-mutate.txt, then runs this), or
``.venv/bin/python bench/mutate.py [--only MODULE ...] [--list] [--budget SECONDS]``.

Why mutmut (3.10): of the three maintained tools on the index (mutmut 3.10, cosmic-ray 8.9,
pytest-gremlins 1.12) it is the one whose run fits the hour: it mutates through
trampolines in a copy of the source, records once which tests reach each function, and runs
only those tests per mutant in a forked, already-imported pytest (numpy, rclpy and the test
modules are imported once, not once per mutant as cosmic-ray's per-mutant test command
does). core/median.py's 371 mutants take about 70 s on one shared core. pytest-gremlins is
young (1.0 in 2025) and less used; cosmic-ray would spend about 1.5 s per mutant in start-up
alone.

How: for each module in ``MODULES`` the tracked files are copied to a temporary folder, a
``[mutmut]`` section naming that one module and its test files is added to the copy's
setup.cfg, and ``mutmut run`` runs there (niced, one child: the machine is shared), so the
worktree never gets a ``mutants/`` folder and runs of different modules do not share state.
Lines that only build an error or log message are not mutated (``do_not_mutate_patterns``):
the text of a message is not behaviour the suite pins. Every other mutant is killed,
survived, no tests (no mapped test reaches its function: counted as not killed), timeout
(counted as killed: the mutant hangs, which a user notices) or equivalent, when its diff is
in ``EQUIVALENT`` with the reason it cannot change behaviour.
A mutant mutmut's worker calls "suspicious" (it died of a signal) is run again in a plain
fork with the same tests (``RECHECK``): exit 1 counts as killed, 0 as survived (the row's
``rechecked_in_plain_fork`` says how many).

The result goes to docs/results/mutate.json/.txt, merged module by module, so a run cut
short keeps the modules it finished (each says when and with which commit it ran).
"""
import argparse
import concurrent.futures
import fcntl
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _results import REPO, DEFAULT_DIR, _clean, run_meta  # noqa: E402
from mutations import make_copy, shared_data_default  # noqa: E402


def _t(*names):
    return tuple(f'test/test_{n}.py' for n in names)


#: Module -> the test files that cover it (a mutant runs only the ones of these that reach
#: its function, as mutmut's stats run finds). Files that do not exist are left out.
MODULES = {
    'accel_selfcal/core/median.py': _t('median', 'median_exact', 'regressions'),
    'accel_selfcal/core/priors.py': _t('priors_exact', 'reported_units'),
    'accel_selfcal/core/metrics.py': _t('metrics', 'metrics_exact'),
    'accel_selfcal/core/units.py': _t('profiles', 'reported_units'),
    'accel_selfcal/core/calibration.py': _t('calibration_exact', 'selfcal', 'rotational',
                                            'regressions'),
    'accel_selfcal/state_store.py': _t('state_store_exact', 'state_store', 'state_files',
                                       'safety_negative'),
    'accel_selfcal/profiles.py': _t('profiles_exact', 'profiles', 'config_precedence'),
    'accel_selfcal/ros/fleet.py': _t('fleet', 'config_precedence'),
    'accel_selfcal/core/selfcal.py': _t('selfcal_exact', 'selfcal', 'pipeline', 'firmware_exact'),
    'accel_selfcal/core/rotational.py': _t('rotational_exact', 'rotational'),
    'accel_selfcal/core/windows.py': _t('windows_exact', 'windows'),
    'accel_selfcal/core/kernels.py': _t('kernels_exact', 'windows_exact', 'windows', 'detector'),
    'accel_selfcal/core/detector.py': _t('detector_exact', 'detector', 'regressions',
                                         'firmware_exact'),
    'accel_selfcal/core/deviation.py': _t('detector_exact', 'windows_exact', 'detector',
                                          'windows'),
    'accel_selfcal/core/networks.py': _t('windows'),
    'accel_selfcal/core/pipeline.py': _t('pipeline', 'regressions', 'time_in_estimators'),
    'accel_selfcal/cohort.py': _t('cohort_exact', 'cohort', 'reported_units', 'safety_negative'),
    'accel_selfcal/ros/driver_node.py': _t('driver_node'),
    # the calibrator: its logic by value (test_calibrator_logic, no node, seconds), then the
    # in-process node tests that reach the same functions through the callbacks
    'accel_selfcal/ros/calibrator_input.py': _t('calibrator_logic', 'reported_units',
                                                'time_in_estimators'),
    'accel_selfcal/ros/calibrator_params.py': _t('calibrator_logic', 'profiles'),
    'accel_selfcal/ros/calibrator_prior.py': _t('calibrator_logic', 'handoffs',
                                                'reported_units'),
    'accel_selfcal/ros/calibrator_state.py': _t('calibrator_logic', 'regressions_node'),
    'accel_selfcal/ros/calibrator_output.py': _t('calibrator_logic', 'calibrator_node'),
    'accel_selfcal/ros/calibrator_diagnostics.py': _t('calibrator_logic', 'reported_units'),
    'accel_selfcal/ros/imu_cdr.py': _t('calibrator_logic'),
    'accel_selfcal/ros/calibrator_node.py': _t('calibrator_node', 'regressions_node',
                                               'reported_units'),
}
#: The packages: one entry per file, each with the package's tests (mutmut's stats run finds
#: which of them reach each function; a mutant runs only those).
_PACKAGES = {
    'accel_selfcal/core/gravity': (('__init__', 'batch', 'bins', 'choice', 'fit', 'model',
                                    'posterior', 'streaming', 'temperature'),
                                   _t('gravity', 'gravity_contract', 'gravity_models',
                                      'regressions', 'time_in_estimators', 'reported_units')),
    'accel_selfcal/recordings': (('__init__', 'actigraph', 'common', 'compression', 'csvfile',
                                  'csvrows', 'datetimes', 'devices', 'numpyfile',
                                  'parquetfile'),
                                 _t('recordings', 'reader_faults', 'devices',
                                    'safety_negative', 'units_realdata')),
}
for _pkg, (_files, _tests) in _PACKAGES.items():
    MODULES.update({f'{_pkg}/{f}.py': _tests for f in _files})
# the fit and the streaming learner: their exact tests (constructed bins and windows,
# known answers, well under a second each; fit.py has ~1300 mutants, streaming.py ~1700),
# and for the learner the gaps of test_time_in_estimators. The package's other files are
# left out here: with test_gravity and test_gravity_models a mutant of the fit took
# ~6 s on the shared machine (every one of their tests reaches fit_bins), 2 h a run; the
# exact tests pin what they reached of these two files (the fit's terms, the learner's
# clock, its update, schedule and state)
MODULES['accel_selfcal/core/gravity/fit.py'] = _t('gravity_fit_exact')
MODULES['accel_selfcal/core/gravity/streaming.py'] = _t('gravity_streaming_exact',
                                                        'time_in_estimators')
#: Tests left out of a module's run, with the reason: each starts the package in a
#: subprocess, where mutmut's trampolines do not run (the copy's mutants are not what the
#: subprocess imports), so the test can only fail for reasons of its own.
DESELECT = {
    'accel_selfcal/ros/fleet.py': ['test/test_fleet.py::test_fleet_executable_saves_every_'
                                   'state_on_sigint'],
    'accel_selfcal/ros/calibrator_node.py': ['test/test_calibrator_node.py::test_main_loads_'
                                             'params_file_and_saves_at_sigint'],
    # spins a calibrator node (seconds per mutant); the learner's clock is pinned by
    # test_gravity_streaming_exact without it
    'accel_selfcal/core/gravity/streaming.py': ['test/test_time_in_estimators.py::test_the_'
                                                'calibrator_turns_a_gap_in_the_stamps_into_'
                                                'time'],
}
#: Out of scope, with the reason.
NOT_MUTATED = {
    'accel_selfcal/core/_kernels_numba.py': 'compiled by numba (a trampoline cannot be '
    'jitted); test/test_windows.py pins it to the numpy reference in kernels.py, which is '
    'mutated',
    'accel_selfcal/core/types.py, errors.py, __init__.py': 'declarations (dataclasses, '
    'exception classes, re-exports): no logic to mutate',
}

#: Lines whose mutants only change a message (error text, log lines).
MESSAGE_LINES = [
    r'^\s*raise \w+\(',
    r'^\s*(self\.)?(_?log(ger)?|get_logger\(\))\.(debug|info|warning|warn|error)\(',
]

#: Equivalent mutants: (module, removed line, added line) of the diff (stripped), reason.
MED = 'accel_selfcal/core/median.py'
MET = 'accel_selfcal/core/metrics.py'
_RESHAPE = 'numpy reads any negative size in reshape as "the rest", as -1'
_HOLDER = "holder = os.pread(fd, 64, 0).decode('ascii', 'replace').strip()"
_OTHER_FLOAT = 'the other operand is converted to float64, so a - b is float64 either way'
_LABELS = ('the labels are only compared and turned into str: numpy\'s own str or int array '
           'compares and prints the same, and isin/tolist read it as the object array')
_FIRST_FIELD = "the part before the first ':' is the same however many splits are made"
_MEDIAN_TIE = ('differs only when a cumulative weight lies exactly half +- tol away, to '
               'the last bit: the tolerance band itself is what decides ties')
_CHOSEN_BIN = ('the bin that reaches half always holds weight (inside > 0): the guard and '
               'its fallback are never taken')
_PRIOR_FLOAT = ('Prior.__post_init__ makes each spread float64 itself (np.asarray(..., '
                'dtype=float)) before keeping it')
_OFFSET_FLOAT = ('offset is float64: raw - offset is float64 for raw of any bool, integer '
                 'or float dtype (numpy promotes to float64), as dtype=float makes it')
ROT = 'accel_selfcal/core/rotational.py'
_ROT_LABELS = "labels = np.asarray([str(v).split(':', 1)[0] for v in labels], dtype=object)"
_ROT_LABEL_WHY = ('the labels are only compared with == to pose names and listed for a set: a '
                  'numpy str array answers both as the object array does')
SEL = 'accel_selfcal/core/selfcal.py'
_BOTH_MEDIANS = ('both branches return the exact per-axis median (the histogram one equals '
                 'numpy.median over any integer range: test_selfcal_exact); the bound only '
                 'picks which of the two computes it')
_LIMIT_ONLY_VECTORS = ('only the deviations (and their mean) are read from this scan; the '
                       'limit decides only which windows\' vectors it keeps (-inf: none, the '
                       'cheap way)')
DET = 'accel_selfcal/core/detector.py'
_KINDS = ("numpy's dtype kinds are the lower-case letters b i u f c m M O S U V: none is X, so "
          "'XXiufXX' admits exactly the kinds 'iuf' does")
_FINITE_SUM = ('a NaN or an infinity among the three makes the sum NaN or infinite with either '
               'sign; the forms differ only when finite values sum past 1.8e308')
_FILL_AT_START = ('the branch that completes a window in progress runs only at pos 0 (it is '
                  'entered once, first): pos = take, and n + pos, are pos += take and n - pos')
_SLOW_PATH = ('only admits the block path; without it every window goes through the '
              'one-window branch, which gives the same flags and windows '
              '(test_detector_exact: every entry and every cut give the same stream)')
_VERDICTS_BOOL = ('the verdicts are only written into the bool flags array, which reads 0.0 '
                  'and 1.0 as False and True')
_FLAG_REWRITTEN = ('the one extra flag (at pos + take) is written again by the step that handles '
                   'the samples from pos + take, or lies past the block\'s end')
_WANTED = ("return os.environ.get('ACCEL_SELFCAL_KERNEL', 'auto').strip().lower() "
           "not in (")
_SEL_WINDOWS = ('sel = arr[:res.n_windows * w].reshape(-1, w, 3)[res.window_active]'
                '.reshape(-1, 3)')
_CAPACITY = ('only the outputs\' starting or grown capacity: they are cut to the windows '
             'seen and _grown copies what is kept, so no value changes')
GFIT = 'accel_selfcal/core/gravity/fit.py'
GSTR = 'accel_selfcal/core/gravity/streaming.py'
_BAND = 'band = 0 if band < 0 else (STREAM_BANDS - 1 if band >= STREAM_BANDS else band)'
_SIGN_WHY = ("a quotient has the sign of the product: the prior's sensitivities are finite "
             'and non-zero (CalibrationMap refuses a zero one)')
_INT_TUPLE = "MODELS' values are tuples of Python ints: numpy makes them an int64 array itself"
_QUICK_SIGN = ('if not (np.all(np.isfinite(theta)) and np.all(theta[3:6] * self._prior_sens '
               '> 0)):')
_BOOLS = 'numpy makes a list of Python bools a bool array without being told'
_SIGN_TEST = ('if not np.all(np.isfinite(theta)) or not np.all(theta[3:] * '
              'prior.mean.sensitivity > 0):')
EQUIVALENT = [
    (MED, 'idx = self.bin_index(values).reshape(-1, self.axes)',
     'idx = self.bin_index(values).reshape(-2, self.axes)',
     _RESHAPE),
    ('accel_selfcal/core/priors.py', 'sens = np.abs(np.asarray(sensitivity, dtype=float))',
     'sens = np.abs(np.asarray(sensitivity, dtype=None))',
     'sens is only divided into: integer or float sensitivities give the same float64'),
    ('accel_selfcal/core/priors.py', 'sens = np.abs(np.asarray(sensitivity, dtype=float))',
     'sens = np.abs(np.asarray(sensitivity, ))',
     'sens is only divided into: integer or float sensitivities give the same float64'),
    ('accel_selfcal/core/priors.py',
     'offset_std_g)) == 0 else np.asarray(offset_std_g, dtype=float)',
     'offset_std_g)) == 0 else np.asarray(offset_std_g, dtype=None)', _PRIOR_FLOAT),
    ('accel_selfcal/core/priors.py',
     'offset_std_g)) == 0 else np.asarray(offset_std_g, dtype=float)',
     'offset_std_g)) == 0 else np.asarray(offset_std_g, )', _PRIOR_FLOAT),
    ('accel_selfcal/core/priors.py', 'else np.asarray(gain_std, dtype=float)',
     'else np.asarray(gain_std, dtype=None)', _PRIOR_FLOAT),
    ('accel_selfcal/core/priors.py', 'else np.asarray(gain_std, dtype=float)',
     'else np.asarray(gain_std, )', _PRIOR_FLOAT),
    ('accel_selfcal/core/calibration.py', 'arr = np.array(values, dtype=float).reshape(-1)',
     'arr = np.array(values, dtype=float).reshape(-2)', _RESHAPE),
    ('accel_selfcal/core/calibration.py', 'and (self.matrix is None or other.matrix is None',
     'and (self.matrix is None and other.matrix is None',
     'reached only when both maps or neither have a matrix (the clause before): with '
     'neither, both forms are True; with both, both forms compare the arrays'),
    ('accel_selfcal/core/calibration.py', 'res = np.subtract(arr, self.offset, dtype=float)',
     'res = np.subtract(arr, self.offset, dtype=None)', _OFFSET_FLOAT),
    ('accel_selfcal/core/calibration.py', 'res = np.subtract(arr, self.offset, dtype=float)',
     'res = np.subtract(arr, self.offset, )', _OFFSET_FLOAT),
    (ROT, 'lo = np.clip(np.arange(n) - half, 0, n)',
     'lo = np.clip(np.arange(n) - half, 0, None)',
     'arange(n) - half <= n - 1 - half < n: the upper bound never binds'),
    (ROT, 'hi = np.clip(np.arange(n) + half + 1, 0, n)',
     'hi = np.clip(np.arange(n) + half + 1, None, n)',
     'arange(n) + half + 1 >= half + 1 >= 3 (half >= 2): the lower bound never binds'),
    (ROT, 'hi = np.clip(np.arange(n) + half + 1, 0, n)',
     'hi = np.clip(np.arange(n) + half + 1, 1, n)',
     'arange(n) + half + 1 >= half + 1 >= 3 (half >= 2): a lower bound of 1 never binds'),
    (ROT, 'edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))',
     'edges = np.diff(np.concatenate(([0], mask.astype(None), [0])))',
     'the bool mask as float64 0.0/1.0: its differences equal 1 and -1 where the int8 '
     "ones do"),
    (ROT, _ROT_LABELS, _ROT_LABELS.replace('dtype=object)', 'dtype=None)'), _ROT_LABEL_WHY),
    (ROT, _ROT_LABELS, _ROT_LABELS.replace('dtype=object)', ')'), _ROT_LABEL_WHY),
    (ROT, _ROT_LABELS, _ROT_LABELS.replace("split(':', 1)", "split(':', )"), _FIRST_FIELD),
    (ROT, _ROT_LABELS, _ROT_LABELS.replace("split(':', 1)", "split(':', 2)"), _FIRST_FIELD),
    (ROT, 'labels = np.asarray(find_poses(x, fs), dtype=object)',
     'labels = np.asarray(find_poses(x, fs), dtype=None)',
     'find_poses returns an object array already: asarray keeps it as it is'),
    (ROT, 'labels = np.asarray(find_poses(x, fs), dtype=object)',
     'labels = np.asarray(find_poses(x, fs), )',
     'find_poses returns an object array already: asarray keeps it as it is'),
    (ROT, 'fs = 20.0 if fs is None else float(fs)', 'fs = 21.0 if fs is None else float(fs)',
     "in calibrate_rotational fs is read after find_poses only for half = max(2, "
     "round(0.25 fs)): 5 at 20 Hz and at 21 Hz"),
    (ROT, 'w = 1.0 / np.sqrt(part.shape[0])', 'w = 2.0 / np.sqrt(part.shape[0])',
     'every row and every target scaled by the same 2: the least-squares solution is '
     'the same'),
    (ROT, 'sol, *_ = np.linalg.lstsq(np.vstack(rows), np.vstack(targets), rcond=None)',
     'sol, *_ = np.linalg.lstsq(np.vstack(rows), np.vstack(targets), )',
     "rcond=None is numpy 2's default (numpy==2.4.6 in requirements.txt)"),
    (ROT, 'if abs(np.linalg.det(mat_a)) < 1e-12 * np.prod(1.0 / sens):',
     'if abs(np.linalg.det(mat_a)) <= 1e-12 * np.prod(1.0 / sens):',
     'differs only when |det A| equals the bound to the last bit: the bound itself is '
     'what decides'),
    (SEL, 'if hi - lo > 1 << 16:', 'if hi + lo > 1 << 16:', _BOTH_MEDIANS),
    (SEL, 'if hi - lo > 1 << 16:', 'if hi - lo >= 1 << 16:', _BOTH_MEDIANS),
    (SEL, 'if hi - lo > 1 << 16:', 'if hi - lo > 1 >> 16:', _BOTH_MEDIANS),
    (SEL, 'if hi - lo > 1 << 16:', 'if hi - lo > 2 << 16:', _BOTH_MEDIANS),
    (SEL, 'if hi - lo > 1 << 16:', 'if hi - lo > 1 << 17:', _BOTH_MEDIANS),
    ('accel_selfcal/core/windows.py', 'scan = scan_windows(raw, window_size, limit=-np.inf)',
     'scan = scan_windows(raw, window_size, )', _LIMIT_ONLY_VECTORS),
    ('accel_selfcal/core/windows.py', 'scan = scan_windows(raw, window_size, limit=-np.inf)',
     'scan = scan_windows(raw, window_size, limit=+np.inf)', _LIMIT_ONLY_VECTORS),
    ('accel_selfcal/core/detector.py', 'deviation = scan_windows(arr, w, limit=-np.inf).deviation',
     'deviation = scan_windows(arr, w, ).deviation', _LIMIT_ONLY_VECTORS),
    ('accel_selfcal/core/detector.py', 'deviation = scan_windows(arr, w, limit=-np.inf).deviation',
     'deviation = scan_windows(arr, w, limit=+np.inf).deviation', _LIMIT_ONLY_VECTORS),
    (DET, "if arr.dtype.kind not in 'iuf':",
     "if arr.dtype.kind not in 'XXiufXX':", _KINDS),
    (DET, 'if not math.isfinite(row[0] + row[1] + row[2]):',
     'if not math.isfinite(row[0] + row[1] - row[2]):', _FINITE_SUM),
    (DET, 'if not math.isfinite(row[0] + row[1] + row[2]):',
     'if not math.isfinite(row[0] - row[1] + row[2]):', _FINITE_SUM),
    (DET, 'if not math.isfinite(x + y + z):',
     'if not math.isfinite(x + y - z):', _FINITE_SUM),
    (DET, 'if not math.isfinite(x + y + z):',
     'if not math.isfinite(x - y + z):', _FINITE_SUM),
    (DET, 'take = min(w - self._fill, n - pos)',
     'take = min(w - self._fill, n + pos)', _FILL_AT_START),
    (DET, 'k = (n - pos) // w',
     'k = None', 'k' + ' ' + _SLOW_PATH),
    (DET, 'verdicts = np.empty(k, dtype=bool)',
     'verdicts = np.empty(k, dtype=None)', _VERDICTS_BOOL),
    (DET, 'verdicts = np.empty(k, dtype=bool)',
     'verdicts = np.empty(k, )', _VERDICTS_BOOL),
    (DET, 'fl[:, :w - 1] = np.concatenate(([prev], verdicts[:-1]))[:, None]',
     'fl[:, :w + 1] = np.concatenate(([prev], verdicts[:-1]))[:, None]',
     'fl has w columns, so :w + 1 is :w, and column w - 1 is written again on the next line'),
    (DET, "partial = np.asarray(state['partial'], dtype=float).reshape(-1, 3)",
     "partial = np.asarray(state['partial'], dtype=float).reshape(-2, 3)", _RESHAPE),
    (DET, 'if self._horizon and self._n_windows > self._horizon:',
     'if self._horizon and self._n_windows >= self._horizon:',
     'at n_windows == horizon both branches divide by the same number'),
    (DET, 'm = self._m if self._m > self._min_m else self._min_m',
     'm = self._m if self._m >= self._min_m else self._min_m',
     'at m == min_m both branches give the same m'),
    (DET, 'flags[pos:pos + take - 1] = self._last',
     'flags[pos:pos + take + 1] = self._last', _FLAG_REWRITTEN),
    ('accel_selfcal/core/kernels.py', _WANTED, _WANTED.replace("'auto'", "'XXautoXX'"),
     'the default is only compared with the off values (numpy, off, 0, none): any other '
     'word means auto'),
    ('accel_selfcal/core/kernels.py', _WANTED, _WANTED.replace("'auto'", "'AUTO'"),
     'the value is lower-cased before it is compared: AUTO is auto'),
    (SEL, 'med = HistogramMedian(lo, max(hi, lo + 1))',
     'med = HistogramMedian(lo, max(hi, lo + 2))',
     'one more empty bin above every value: no cumulative weight up to the median changes'),
    (SEL, 'med.total = float(values.shape[0])',
     'med.total = float(values.shape[1])',
     'median() reads total only to test it is > 0; values has rows (min() ran), so 3 and '
     'the row count are both > 0'),
    (SEL, 'if self.decay < 1.0:',
     'if self.decay <= 1.0:',
     'decay is 1 - 1/H < 1, or exactly 1.0 without forgetting, where every step multiplies by 1'),
    (SEL, 'if self.decay < 1.0:',
     'if self.decay < 2.0:',
     'decay is 1 - 1/H < 1, or exactly 1.0 without forgetting, where every step multiplies by 1'),
    (SEL, 'fresh._dirty = True',
     'fresh._dirty = None',
     'the fresh learner\'s _map is None, and calibration() rebuilds whenever _map is None'),
    (SEL, 'fresh._dirty = True',
     'fresh._dirty = False',
     'the fresh learner\'s _map is None, and calibration() rebuilds whenever _map is None'),
    (SEL, 'if self.scale < 1e-100:',
     'if self.scale <= 1e-100:',
     'differs only for a scale of exactly 1e-100 to the last bit: the bound itself decides'),
    (SEL, 'keep = self.weights > 1e-12',
     'keep = self.weights >= 1e-12',
     'differs only for a weight of exactly 1e-12 to the last bit: the bound itself decides'),
    (SEL, "joint.codes = np.asarray(state['codes'], dtype=np.int64).reshape(-1)",
     "joint.codes = np.asarray(state['codes'], dtype=np.int64).reshape(-2)",
     _RESHAPE),
    (SEL, "joint.weights = np.asarray(state['weights'], dtype=float).reshape(-1)",
     "joint.weights = np.asarray(state['weights'], dtype=float).reshape(-2)",
     _RESHAPE),
    (SEL, 'grid = np.arange(256.0)',
     'grid = np.arange(257.0)',
     'the table is indexed by uint8 values (0..255) only: entry 256 is never read'),
    (SEL, 'dev = sel.astype(np.float64) - means',
     'dev = sel.astype(None) - means',
     'means is float64: sel - means is float64 for any integer or float sel'),
    (SEL, "sq = np.einsum('ij,ij->i', dev, dev)",
     "sq = np.einsum('IJ,IJ->I', dev, dev)",
     "einsum's letters are only names: 'IJ,IJ->I' is the same contraction"),
    (SEL, "norms = np.sqrt(np.einsum('ij,ij->i', vals, vals))",
     "norms = np.sqrt(np.einsum('IJ,IJ->I', vals, vals))",
     "einsum's letters are only names: 'IJ,IJ->I' is the same contraction"),
    (SEL, "elif sel.dtype.kind in 'iu':",
     "elif sel.dtype.kind in 'XXiuXX':",
     "dtype kinds are single lower-case letters: 'XXiuXX' admits i and u as 'iu' does"),
    (SEL, "elif sel.dtype.kind in 'iu':",
     "elif sel.dtype.kind in 'IU':",
     'integers then take numpy.median, the same exact median as _integer_median '
     '(test_selfcal_exact)'),
    (SEL, "order = np.argsort(-m, kind='stable')",
     "order = np.argsort(-m, kind='STABLE')",
     'numpy reads the sort kind case-insensitively'),
    (SEL, _SEL_WINDOWS, _SEL_WINDOWS.replace('reshape(-1, w', 'reshape(-2, w'),
     _RESHAPE),
    ('accel_selfcal/core/windows.py', "if arr.dtype.kind not in 'iuf':",
     "if arr.dtype.kind not in 'XXiufXX':", _KINDS),
    ('accel_selfcal/core/windows.py', 'cap = 0 if is_chunk_stream(source) else (',
     'cap = 1 if is_chunk_stream(source) else (', _CAPACITY),
    ('accel_selfcal/core/windows.py', 'grow = max(2 * dev_all.shape[0], first + k)',
     'grow = max(3 * dev_all.shape[0], first + k)', _CAPACITY),
    ('accel_selfcal/core/windows.py', 'if not np.all(np.isfinite(dev)):',
     'if not np.all(None):',
     '_check_finite raises only for NaN or infinite samples, which make dev non-finite too: '
     'checking every block changes only the time'),
    ('accel_selfcal/state_store.py',
     'text = json.dumps(envelope, allow_nan=False, sort_keys=True)',
     'text = json.dumps(envelope, allow_nan=True, sort_keys=True)',
     'the payload is refused before (_check_finite) when it holds NaN or infinity, and the '
     "envelope's own numbers are finite: allow_nan is never reached"),
    ('accel_selfcal/state_store.py',
     'text = json.dumps(envelope, allow_nan=False, sort_keys=True)',
     'text = json.dumps(envelope, allow_nan=None, sort_keys=True)',
     'the payload is refused before (_check_finite) when it holds NaN or infinity'),
    ('accel_selfcal/state_store.py',
     'text = json.dumps(envelope, allow_nan=False, sort_keys=True)',
     'text = json.dumps(envelope, sort_keys=True)',
     'the payload is refused before (_check_finite) when it holds NaN or infinity'),
    ('accel_selfcal/state_store.py',
     "with os.fdopen(fd, 'w', encoding='utf-8') as handle:",
     "with os.fdopen(fd, 'w', encoding='UTF-8') as handle:", 'the same codec'),
    ('accel_selfcal/state_store.py',
     "with os.fdopen(fd, 'w', encoding='utf-8') as handle:",
     "with os.fdopen(fd, 'w', encoding=None) as handle:",
     'json.dumps writes ASCII only (ensure_ascii), so no byte depends on the encoding'),
    ('accel_selfcal/state_store.py',
     "with os.fdopen(fd, 'w', encoding='utf-8') as handle:",
     "with os.fdopen(fd, 'w', ) as handle:",
     'json.dumps writes ASCII only (ensure_ascii), so no byte depends on the encoding'),
    ('accel_selfcal/core/calibration.py',
     'if (arr.ndim == 2 and arr.shape[0] >= kernels.MIN_APPLY_SAMPLES and arr.shape[1] == 3',
     'if (arr.ndim == 2 and arr.shape[0] > kernels.MIN_APPLY_SAMPLES and arr.shape[1] == 3',
     'the compiled pass and the numpy form are bit-identical (test_windows.py), so which one '
     'maps exactly MIN_APPLY_SAMPLES rows changes no output'),
    ('accel_selfcal/core/calibration.py',
     'if (arr.ndim == 2 and arr.shape[0] >= kernels.MIN_APPLY_SAMPLES and arr.shape[1] == 3',
     'if (arr.ndim == 2 or arr.shape[0] >= kernels.MIN_APPLY_SAMPLES and arr.shape[1] == 3',
     'the compiled pass and the numpy form are bit-identical: a short (N, 3) block through '
     'the compiled pass gives the same numbers'),
    ('accel_selfcal/core/calibration.py', 'g = np.asarray(g, dtype=float)',
     'g = np.asarray(g, dtype=None)', 'g is multiplied by the float64 sensitivity next'),
    ('accel_selfcal/core/calibration.py', 'g = np.asarray(g, dtype=float)',
     'g = np.asarray(g, )', 'g is multiplied by the float64 sensitivity next'),
    ('accel_selfcal/core/calibration.py',
     'singular = np.linalg.svd(cal.matrix, compute_uv=False)',
     'singular = np.linalg.svd(cal.matrix, compute_uv=None)',
     'None is false to svd as False is: the singular values alone'),
    ('accel_selfcal/ros/fleet.py', 'inside = False', 'inside = None',
     'None is false where inside is read, as False is'),
    ('accel_selfcal/ros/fleet.py', "name = fqn.rsplit('/', 1)[-1]",
     "name = fqn.rsplit('/', )[-1]", 'the last part is the same however many splits'),
    ('accel_selfcal/ros/fleet.py', "name = fqn.rsplit('/', 1)[-1]",
     "name = fqn.rsplit('/', 2)[-1]", 'the last part is the same however many splits'),
    ('accel_selfcal/ros/fleet.py', "name = fqn.rsplit('/', 1)[-1]",
     "name = fqn.rsplit('/', 1)[+1]",
     "a full name always has a '/': one split gives two parts, and [1] is [-1]"),
    ('accel_selfcal/state_store.py', "text = self.path.read_text(encoding='utf-8')",
     "text = self.path.read_text(encoding='UTF-8')", 'the same codec'),
    ('accel_selfcal/state_store.py', "text = self.path.read_text(encoding='utf-8')",
     "text = self.path.read_text(encoding=None)",
     'the file is ASCII (json.dumps ensure_ascii): any ASCII-compatible codec reads it alike'),
    ('accel_selfcal/state_store.py', _HOLDER, _HOLDER.replace("'ascii'", "'ASCII'"),
     'the same codec'),
    ('accel_selfcal/state_store.py', _HOLDER, _HOLDER.replace(", 'replace'", ', '),
     'the lock file holds a pid in ASCII digits: no byte needs replacing'),
    ('accel_selfcal/state_store.py', _HOLDER, _HOLDER.replace("'replace'", "'XXreplaceXX'"),
     'the lock file holds a pid in ASCII digits: the error handler is never called'),
    ('accel_selfcal/state_store.py', _HOLDER, _HOLDER.replace("'replace'", "'REPLACE'"),
     'the lock file holds a pid in ASCII digits: the error handler is never called'),
    ('accel_selfcal/state_store.py', _HOLDER, _HOLDER.replace('64', '65'),
     'a pid and its newline are far shorter than 64 bytes'),
    ('accel_selfcal/state_store.py', "os.pwrite(fd, f'{os.getpid()}\\n'.encode('ascii'), 0)",
     "os.pwrite(fd, f'{os.getpid()}\\n'.encode('ASCII'), 0)", 'the same codec'),
    ('accel_selfcal/cohort.py', 'return path.suffix.lower() in LIST_SUFFIXES',
     'return path.suffix.upper() in LIST_SUFFIXES',
     "reached only for a file _list_path did not take: its suffix is no list suffix in "
     "any case, so both answer False"),
    ('accel_selfcal/core/units.py', 'if abs(rng - float(g_range)) < 1e-9:',
     'if abs(rng - float(g_range)) <= 1e-9:',
     'differs only for a range exactly 1e-9 g from a datasheet range'),
    (MED, 'if idx.shape[0] == 0:', 'if idx.shape[1] == 0:',
     'axes >= 1 so shape[1] is never 0; an empty block then adds zeros, as the early return '
     'leaves them'),
    (MED, 'if self.decay < 1.0:', 'if self.decay <= 1.0:',
     'decay is validated to (0, 1]: at 1.0 the multiplication changes nothing'),
    (MED, 'if self.decay < 1.0:', 'if self.decay < 2.0:',
     'decay is validated to (0, 1]: at 1.0 the multiplication changes nothing'),
    (MED, 'first = np.argmax(cum >= half[:, None] - tol[:, None], axis=1)',
     'first = np.argmax(cum > half[:, None] - tol[:, None], axis=1)', _MEDIAN_TIE),
    (MED, 'at_half = np.abs(cum[rows, first] - half) <= tol',
     'at_half = np.abs(cum[rows, first] - half) < tol', _MEDIAN_TIE),
    (MED, 'value = self.lo + first.astype(float)', 'value = self.lo + first.astype(None)',
     'astype(None) is float64, as astype(float)'),
    (MED, 'frac = np.where(inside > 0, (half - below) / np.where(inside > 0, inside, 1.0), 0.5)',
     'frac = np.where(inside >= 0, (half - below) / np.where(inside > 0, inside, 1.0), 0.5)',
     _CHOSEN_BIN),
    (MED, 'frac = np.where(inside > 0, (half - below) / np.where(inside > 0, inside, 1.0), 0.5)',
     'frac = np.where(inside > 0, (half - below) / np.where(inside >= 0, inside, 1.0), 0.5)',
     _CHOSEN_BIN),
    (MED, 'frac = np.where(inside > 0, (half - below) / np.where(inside > 0, inside, 1.0), 0.5)',
     'frac = np.where(inside > 0, (half - below) / np.where(inside > 0, inside, 2.0), 0.5)',
     _CHOSEN_BIN),
    (MED, 'frac = np.where(inside > 0, (half - below) / np.where(inside > 0, inside, 1.0), 0.5)',
     'frac = np.where(inside > 0, (half - below) / np.where(inside > 0, inside, 1.0), 1.5)',
     _CHOSEN_BIN),
    (MED, 'return self.lo + (first + np.clip(frac, 0.0, 1.0)) * self.width',
     'return self.lo + (first + np.clip(frac, None, 1.0)) * self.width',
     'frac > 0 always: the bin before the chosen one is below half - tol'),
    (MED, 'return self.lo + (first + np.clip(frac, 0.0, 1.0)) * self.width',
     'return self.lo + (first + np.clip(frac, 0.0, None)) * self.width',
     'frac <= 1 + tol / inside: the clip moves the median by at most 1e-12 of the total '
     'weight, in bin widths'),
    (MED, 'return self.lo + (first + np.clip(frac, 0.0, 1.0)) * self.width',
     'return self.lo + (first + np.clip(frac, 0.0, 2.0)) * self.width',
     'frac <= 1 + tol / inside: the clip moves the median by at most 1e-12 of the total '
     'weight, in bin widths'),
    (MED, 'bins.min() < 0 or bins.max() >= med.n_bins)):',
     'bins.min() < 0 or bins.max() > med.n_bins)):',
     'a bin index equal to n_bins fails the assignment below with IndexError, which is '
     'refused as StateError too'),
    (MED, 'vals = np.asarray(vals, dtype=float)', 'vals = np.asarray(vals, dtype=None)',
     'the values are assigned into the float64 histogram, which converts them the same'),
    (MED, 'vals = np.asarray(vals, dtype=float)', 'vals = np.asarray(vals, )',
     'the values are assigned into the float64 histogram, which converts them the same'),
    (MET, "return float(np.sqrt(np.einsum('ij,ij->i', diff, diff)).mean())",
     "return float(np.sqrt(np.einsum('IJ,IJ->I', diff, diff)).mean())",
     "einsum's letters are only names: 'IJ,IJ->I' is the same contraction"),
    (MET, 'means = np.asarray(window_means, dtype=float).reshape(-1, 3)',
     'means = np.asarray(window_means, dtype=float).reshape(-2, 3)', _RESHAPE),
    (MET, 'a = np.asarray(a, dtype=float)', 'a = np.asarray(a, dtype=None)', _OTHER_FLOAT),
    (MET, 'a = np.asarray(a, dtype=float)', 'a = np.asarray(a, )', _OTHER_FLOAT),
    (MET, 'b = np.asarray(b, dtype=float)', 'b = np.asarray(b, dtype=None)', _OTHER_FLOAT),
    (MET, 'b = np.asarray(b, dtype=float)', 'b = np.asarray(b, )', _OTHER_FLOAT),
    (MET, 'means = np.asarray(window_means, dtype=float).reshape(-1, 3)',
     'means = np.asarray(window_means, dtype=None).reshape(-1, 3)',
     'np.linalg.norm returns float64 for integer or float64 means alike'),
    (MET, 'means = np.asarray(window_means, dtype=float).reshape(-1, 3)',
     'means = np.asarray(window_means, ).reshape(-1, 3)',
     'np.linalg.norm returns float64 for integer or float64 means alike'),
    (MET, 'act = np.asarray(active, dtype=bool)', 'act = np.asarray(active, dtype=None)',
     'detector_agreement hands act to agreement_from_masks, which makes it bool'),
    (MET, 'act = np.asarray(active, dtype=bool)', 'act = np.asarray(active, )',
     'detector_agreement hands act to agreement_from_masks, which makes it bool'),
    (MET, 'lab = np.asarray(labels, dtype=object).reshape(-1)',
     'lab = np.asarray(labels, dtype=None).reshape(-1)', _LABELS),
    (MET, 'lab = np.asarray(labels, dtype=object).reshape(-1)',
     'lab = np.asarray(labels, ).reshape(-1)', _LABELS),
    (MET, "heads = np.array([str(v).split(':', 1)[0] for v in lab[starts]], dtype=object)",
     "heads = np.array([str(v).split(':', 1)[0] for v in lab[starts]], dtype=None)", _LABELS),
    (MET, "heads = np.array([str(v).split(':', 1)[0] for v in lab[starts]], dtype=object)",
     "heads = np.array([str(v).split(':', 1)[0] for v in lab[starts]], )", _LABELS),
    (MET, 'lab = np.asarray(labels, dtype=object).reshape(-1)',
     'lab = np.asarray(labels, dtype=object).reshape(-2)', _RESHAPE),
    (MET, "heads = np.array([str(v).split(':', 1)[0] for v in lab[starts]], dtype=object)",
     "heads = np.array([str(v).split(':', )[0] for v in lab[starts]], dtype=object)",
     _FIRST_FIELD),
    (MET, "heads = np.array([str(v).split(':', 1)[0] for v in lab[starts]], dtype=object)",
     "heads = np.array([str(v).split(':', 2)[0] for v in lab[starts]], dtype=object)",
     _FIRST_FIELD),
    ('accel_selfcal/ros/imu_cdr.py', 'return flen, pos + (-(pos - 4) % 8) + IMU_TAIL',
     'return flen, pos + (-(pos + 4) % 8) + IMU_TAIL',
     'pos - 4 and pos + 4 differ by 8: the same padding modulo 8'),
    # core/gravity/fit.py
    (GFIT, 'return np.array([int(k) in keep for k in rep], dtype=bool)',
     'return np.array([int(k) in keep for k in rep], dtype=None)', _BOOLS),
    (GFIT, 'return np.array([int(k) in keep for k in rep], dtype=bool)',
     'return np.array([int(k) in keep for k in rep], )', _BOOLS),
    (GFIT, _SIGN_TEST, _SIGN_TEST.replace('theta[3:] * prior', 'theta[3:] / prior'),
     'a quotient has the sign of the product: the prior\'s sensitivities are finite and '
     'non-zero (CalibrationMap refuses a zero one)'),
    (GSTR, _BAND, _BAND.replace('band < 0', 'band <= 0'), 'at band 0 both forms give 0'),
    (GSTR, 'arr = np.asarray(temperature, dtype=float).reshape(-1)',
     'arr = np.asarray(temperature, dtype=float).reshape(None)',
     'only arr.size, np.isfinite(arr) over all and arr.mean() are read: none depends on '
     'the shape'),
    (GSTR, 'if np.all(theta[3:] * self._prior_sens > 0):',
     'if np.all(theta[3:] / self._prior_sens > 0):', _SIGN_WHY),
    (GSTR, 'if not np.all(theta[3:] * self.prior.theta[3:] > 0) \\',
     'if not np.all(theta[3:] / self.prior.theta[3:] > 0) \\', _SIGN_WHY),
    (GSTR, 'self._schedule(False)', 'self._schedule(None)',
     '_schedule only asks `if full:`: None is as false as False'),
    (GSTR, 'free = np.asarray(MODELS[base], dtype=np.int64)',
     'free = np.asarray(MODELS[base], dtype=None)', _INT_TUPLE),
    (GSTR, 'free = np.asarray(MODELS[base], dtype=np.int64)',
     'free = np.asarray(MODELS[base], )', _INT_TUPLE),
    (GSTR, _QUICK_SIGN, _QUICK_SIGN.replace('* self._prior_sens', '/ self._prior_sens'),
     "a quotient has the sign of the product: the prior's sensitivities are finite and "
     'non-zero (CalibrationMap refuses a zero one)'),
    (GSTR, 'self._cross = theta[6:9].copy()', 'self._cross = theta[6:10].copy()',
     'the quick fit starts from 9 values (theta and cross) and returns 9: [6:10] is [6:9]'),
    (GSTR, "last = np.asarray(data['last'], dtype=float).reshape(-1)",
     "last = np.asarray(data['last'], dtype=float).reshape(-2)", _RESHAPE),
    (GSTR, 'if floor > post[a, a] > 0:', 'if floor >= post[a, a] > 0:',
     'at floor == post[a, a] the scaling is by sqrt(1) = 1: nothing changes'),
    (GSTR, 'if floor > post[a, a] > 0:', 'if floor > post[a, a] >= 0:',
     "Laplace's variance of the held offset is positive (its prior variance, ps * 1e-6, "
     'is): post[a, a] is never 0'),
    ('accel_selfcal/core/gravity/streaming.py', 'value = getattr(config, name, default)',
     'value = getattr(config, name, None)',
     'get() returns default for a value of None: a missing attribute read as None ends '
     'the same'),
    (GFIT, "f'{1000 * CONTRADICTION_RMS_G:.0f} mg): they are not gravity seen through '",
     "f'{1001 * CONTRADICTION_RMS_G:.0f} mg): they are not gravity seen through '",
     '1001 * 0.05 = 50.05 prints as 50 with :.0f, as 1000 * 0.05 does'),
]


def _lines(diff):
    """Return the removed and the added lines of a mutant's diff (stripped)."""
    minus = [ln[1:].strip() for ln in diff.splitlines()
             if ln.startswith('-') and not ln.startswith('---')]
    plus = [ln[1:].strip() for ln in diff.splitlines()
            if ln.startswith('+') and not ln.startswith('+++')]
    return minus, plus


def _match(module, minus, plus):
    """Return the reason the change ``minus -> plus`` is an equivalent mutant, or None."""
    for mod, old, new, why in EQUIVALENT:
        if mod == module and old in minus and new in plus:
            return why
    return None


def _equivalent(module, diff):
    """Return the reason ``diff`` is an equivalent mutant of ``module``, or None."""
    return _match(module, *_lines(diff))


def reclassify(row):
    """Apply today's EQUIVALENT to a stored module row (no mutant is run again)."""
    counts = {k: row[k] for k in ('survived', 'no_tests', 'timeout', 'equivalent')}
    row['not_killed'] = [m for m in row['not_killed']
                         if m['status'] not in ('not checked', 'skipped')]   # only counted
    for m in row['not_killed']:
        if m['status'] not in ('survived', 'no tests', 'timeout', 'equivalent'):
            continue
        minus = m.get('old_lines') or [m['old']]
        plus = m.get('new_lines') or [m['new']]
        why = _match(row['module'], minus, plus)
        was = m.get('was', m['status'])
        status = 'equivalent' if why else was
        if status != m['status']:
            counts[m['status'].replace(' ', '_')] -= 1
            counts[status.replace(' ', '_')] += 1
            m['status'] = status
        if why:
            m['reason'], m['was'] = why, was
        else:
            m.pop('reason', None)
    row.update(counts)
    checked = row['killed'] + row['timeout'] + row['survived'] + row['no_tests'] + row['other']
    # a timeout counts as not killed: at a shared machine's load most are the load's
    row['killed_share_non_equivalent'] = round(row['killed'] / checked, 4) if checked else None
    return row


DUMP = r'''
import json, sys
from mutmut.__main__ import (walk_mutatable_files, SourceFileMutationData,
                             status_by_exit_code, get_diff_for_mutant)
out = []
for path in walk_mutatable_files():
    m = SourceFileMutationData(path=path)
    m.load()
    for k, v in m.exit_code_by_key.items():
        st = status_by_exit_code[v]
        out.append([k, st, get_diff_for_mutant(k, path=m.path) if st != 'killed' else ''])
json.dump(out, sys.stdout)
'''


#: A mutant mutmut's worker reports "suspicious" (it died of a signal, SIGTERM within a
#: fraction of a second for some of kernels.py's and windows.py's: cause not found) is run
#: again here, in a plain fork of a process that imported the package, with the same tests
#: in the same order and the same pytest arguments: exit 1 is killed, 0 survived, anything
#: else stays suspicious (not killed).
RECHECK = r"""
import json, os, sys, time
sys.path.insert(0, os.getcwd())
import pytest
from mutmut.mutation.trampoline import set_mutant_under_test
from mutmut.utils.format_utils import mangled_name_from_mutant_name
names, args, limit = json.loads(sys.argv[1]), json.loads(sys.argv[2]), float(sys.argv[3])
stats = json.load(open('mutmut-stats.json'))
by_fn, took = stats['tests_by_mangled_function_name'], stats['duration_by_test']
out = {}
for name in names:
    tests = sorted(by_fn.get(mangled_name_from_mutant_name(name), []),
                   key=lambda t: took.get(t, 0.0))
    if not tests:
        continue
    pid = os.fork()
    if pid == 0:
        sys.stdout = sys.stderr = open(os.devnull, 'w')
        set_mutant_under_test(name)
        os._exit(int(pytest.main(['--rootdir=.', '--tb=native', '-x', '-q'] + args + tests)))
    end = time.monotonic() + limit
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            out[name] = os.waitstatus_to_exitcode(status)
            break
        if time.monotonic() > end:
            os.kill(pid, 9)
            os.waitpid(pid, 0)
            out[name] = 'timeout'
            break
        time.sleep(0.05)
print(json.dumps(out))
"""


def recheck(workdir, names, module, env, limit=120.0):
    """Return ``{mutant: exit code}`` of ``names`` run again in plain forks (see RECHECK)."""
    if not names:
        return {}
    args = ['-p', 'no:cacheprovider', '-m', 'not linter']
    for test in DESELECT.get(module, ()):
        args += ['--deselect', test]
    proc = subprocess.run(['nice', '-n', '10', sys.executable, '-c', RECHECK, json.dumps(names),
                           json.dumps(args), str(limit)], cwd=workdir, env=env,
                          capture_output=True, text=True)
    try:
        return json.loads(proc.stdout.strip().splitlines()[-1])
    except (json.JSONDecodeError, IndexError):
        return {}


def mutmut_cfg(module, tests, also):
    """Return the ``[mutmut]`` section for one module and its test files."""
    lines = ['', '[mutmut]', 'source_paths = accel_selfcal', f'only_mutate = {module}',
             'pytest_add_cli_args_test_selection =']
    lines += [f'    {t}' for t in tests]
    # the tests read files beside the package (config/, bags/, docs/, bench/, ...)
    lines += ['also_copy ='] + [f'    {p}' for p in also]
    # a mutant's tests may use 3x the CPU time they took unmutated, and as many wall
    # seconds (mutmut's default of 15x spent most of a run on mutants that make a test
    # loop; at a high load the wall bound makes some timeouts the load's: they count as
    # not killed)
    lines += ['timeout_multiplier = 3.0', 'timeout_constant = 2.0']
    lines += ['pytest_add_cli_args =']
    for test in DESELECT.get(module, ()):
        lines += ['    --deselect', f'    {test}']
    lines += ['    -p', '    no:cacheprovider', '    -m', '    not linter', '    -q', '    -x',
              'do_not_mutate_patterns =']
    lines += [f'    {p}' for p in MESSAGE_LINES]
    return '\n'.join(lines) + '\n'


def run_module(module, tests, budget, keep=False):
    """Run mutmut on one module; return its result row."""
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix='accel_selfcal_mutmut_') as tmp:
        copy = pathlib.Path(tmp) / 'repo'
        make_copy(copy)
        tests = [t for t in tests if (copy / t).exists()]
        with open(copy / 'setup.cfg', 'a') as f:
            also = sorted(p.name for p in copy.iterdir()
                          if p.name not in ('accel_selfcal', 'test', 'setup.cfg'))
            f.write(mutmut_cfg(module, tests, also))
        mutmut = pathlib.Path(sys.executable).with_name('mutmut')
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                   OPENBLAS_NUM_THREADS='1', PYTHONDONTWRITEBYTECODE='1')
        env.setdefault('ACCEL_SELFCAL_SHARED_DATA', str(shared_data_default()))
        env.pop('PYTHONPATH', None)
        log = copy / 'mutmut.log'
        with open(log, 'w') as f:
            try:
                proc = subprocess.run(['nice', '-n', '10', str(mutmut), 'run',
                                       '--max-children', '1'], cwd=copy, env=env,
                                      stdout=f, stderr=subprocess.STDOUT, timeout=budget)
                rc = proc.returncode
            except subprocess.TimeoutExpired:
                rc = 'budget'
        dump = subprocess.run([sys.executable, '-c', DUMP], cwd=copy, env=env,
                              capture_output=True, text=True)
        try:
            mutants = json.loads(dump.stdout)
        except json.JSONDecodeError:
            mutants = []
        tail = log.read_text(errors='replace')[-2000:].split('\r')[-1]
        again = recheck(copy / 'mutants', [n for n, st, _ in mutants if st == 'suspicious'],
                        module, env)
        verdict = {1: 'killed', 0: 'survived'}
        rechecked = {'suspicious': len(again)}
        for v in verdict.values():
            rechecked[v] = sum(1 for c in again.values() if verdict.get(c) == v)
        mutants = [(n, verdict.get(again.get(n), st) if st == 'suspicious' else st,
                    d if verdict.get(again.get(n), st) != 'killed' else '')
                   for n, st, d in mutants]
        if keep:
            shutil.copytree(copy / 'mutants', REPO / 'build' / 'mutants' / module,
                            dirs_exist_ok=True)
    secs = time.monotonic() - t0
    counts = dict.fromkeys(('killed', 'survived', 'no tests', 'timeout', 'equivalent',
                            'other', 'not checked'), 0)
    rows = []
    for name, status, diff in mutants:
        why = (_equivalent(module, diff) if status in ('survived', 'no tests', 'timeout')
               else None)
        was = status
        if why:
            status = 'equivalent'
        key = status if status in counts else (
            'not checked' if status in ('not checked', 'skipped') else 'other')
        counts[key] += 1
        if status not in ('killed', 'not checked', 'skipped'):   # those are only counted
            minus, plus = _lines(diff)
            rows.append({'mutant': name.split('.')[-1], 'status': status,
                         'old': ' | '.join(minus), 'new': ' | '.join(plus),
                         'old_lines': minus, 'new_lines': plus,
                         **({'reason': why, 'was': was} if why else {})})
    checked = sum(counts[k] for k in ('killed', 'survived', 'no tests', 'timeout', 'other'))
    killed = counts['killed']   # a timeout is not counted as killed (see reclassify)
    return {'module': module, 'tests': tests, 'mutmut_rc': rc, 'seconds': round(secs),
            'complete': rc == 0 and counts['not checked'] == 0, 'mutants': len(mutants),
            **{k.replace(' ', '_'): v for k, v in counts.items()},
            'killed_share_non_equivalent': round(killed / checked, 4) if checked else None,
            'rechecked_in_plain_fork': rechecked,
            'not_killed': rows, 'log_tail': tail.strip()[-300:], **run_meta()}


def write_results(rows):
    """Merge ``rows`` into docs/results/mutate.json and rewrite mutate.txt.

    Under a lock: ``--jobs 2`` (or two runs) finish modules at the same time.
    """
    out = pathlib.Path(os.environ.get('ACCEL_SELFCAL_RESULTS_DIR', DEFAULT_DIR))
    if str(out) == '-':
        return
    with open(pathlib.Path(tempfile.gettempdir()) / 'accel_selfcal_mutate.lock', 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        _merge(out, rows)


def _merge(out, rows):
    path = out / 'mutate.json'
    record = json.loads(path.read_text()) if path.exists() else {}
    data = record.get('figures') or {'modules': {}}
    for row in rows:
        data['modules'][row['module']] = row
    # a module that left MODULES (gravity.py and recordings.py became packages) leaves too
    data['modules'] = {k: v for k, v in data['modules'].items() if k in MODULES}
    data['not_mutated'] = NOT_MUTATED
    data['tool'] = 'mutmut ' + _mutmut_version()
    done = [r for r in data['modules'].values() if r['complete']]
    data['modules_complete'] = len(done)
    data['modules_listed'] = len(MODULES)
    data['modules_at_90'] = sum(1 for r in done if (r['killed_share_non_equivalent'] or 0)
                                >= 0.9)
    record = {'figures': data, 'meta': run_meta()}
    path.write_text(json.dumps(_clean(record), indent=1) + '\n')
    lines = [f"# bench/mutate.py ({data['tool']}) | per module: command, commit, date below",
             f"{'module':<38} {'mutants':>7} {'killed':>6} {'tmout':>5} {'surv':>5} "
             f"{'notest':>6} {'equiv':>5} {'kill%':>6} {'s':>6}  complete  commit        date"]
    for mod in MODULES:
        r = data['modules'].get(mod)
        if r is None:
            lines.append(f'{mod:<38} not run yet')
            continue
        share = r['killed_share_non_equivalent']
        lines.append(f"{mod:<38} {r['mutants']:>7} {r['killed']:>6} {r['timeout']:>5} "
                     f"{r['survived']:>5} {r['no_tests']:>6} {r['equivalent']:>5} "
                     f"{'-' if share is None else f'{100 * share:.1f}':>6} {r['seconds']:>6}"
                     f"  {'yes' if r['complete'] else 'NO':<8}  {r['commit']:<13} "
                     f"{r['date_utc']}")
    for mod, why in NOT_MUTATED.items():
        lines.append(f'not mutated: {mod}: {why}')
    for mod in MODULES:
        r = data['modules'].get(mod)
        if not r:
            continue
        lines.append(f"\n## {mod}: not killed ({len(r['not_killed'])}); tests: "
                     f"{' '.join(r['tests'])}")
        for m in r['not_killed']:
            extra = f"  [equivalent: {m['reason']}]" if m.get('reason') else ''
            lines.append(f"{m['status']:<10} {m['mutant']}: {m['old']}  ->  {m['new']}{extra}")
    (out / 'mutate.txt').write_text('\n'.join(lines) + '\n')


def _mutmut_version():
    try:
        from importlib.metadata import version
        return version('mutmut')
    except Exception:   # noqa: BLE001 - only a label
        return 'unknown'


def main(argv=None):
    """Run mutmut module by module; merge each module's figures into the result file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--only', nargs='+', metavar='MODULE', help='only these modules '
                        '(paths or names: median, ros/fleet.py, ...)')
    parser.add_argument('--list', action='store_true', help='list modules and their tests')
    parser.add_argument('--budget', type=float, default=3600.0,
                        help='seconds per module before its run is cut short')
    parser.add_argument('--jobs', type=int, default=1, help='modules run at once (each '
                        'mutmut runs one child)')
    parser.add_argument('--reclassify', action='store_true', help='apply EQUIVALENT to the '
                        'stored result (runs no mutant) and rewrite the result files')
    parser.add_argument('--keep', action='store_true', help='keep mutants/ in build/')
    args = parser.parse_args(argv)
    chosen = [m for m in MODULES if not args.only or any(
        m == o or m.endswith('/' + o) or pathlib.Path(m).stem == o for o in args.only)]
    if args.list:
        for m in chosen:
            print(f'{m:<40} {" ".join(MODULES[m])}')
        return 0
    if args.reclassify:
        path = pathlib.Path(os.environ.get('ACCEL_SELFCAL_RESULTS_DIR', DEFAULT_DIR))
        stored = json.loads((path / 'mutate.json').read_text())['figures']['modules']
        write_results([reclassify(stored[m]) for m in chosen if m in stored])
        return 0
    if shutil.which('mutmut', path=str(pathlib.Path(sys.executable).parent)) is None:
        print('mutmut is not installed: make mutate installs it (requirements-mutate.txt)',
              file=sys.stderr)
        return 2

    def one(mod):
        print(f'== {mod}: {" ".join(MODULES[mod])}', flush=True)
        row = run_module(mod, MODULES[mod], args.budget, args.keep)
        write_results([row])
        return row

    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for row in pool.map(one, chosen):
            mod = row['module']
            share = row['killed_share_non_equivalent']
            print(f"   {mod}: {row['mutants']} mutants: killed "
                  f"{row['killed'] + row['timeout']}, survived {row['survived']}, no tests "
                  f"{row['no_tests']}, equivalent {row['equivalent']}"
                  f", not checked {row['not_checked']}; "
                  f"{'-' if share is None else f'{100 * share:.1f} %'} killed; "
                  f"{row['seconds']} s; mutmut rc {row['mutmut_rc']}", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
