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
    # priors by value alone: test_reported_units reaches it through spun nodes, and mutmut
    # runs a mutant's tests in no set order: with it first, 59 mutants test_priors_exact
    # kills timed out (83 %); test_priors_exact pins every branch of prior_for by value
    'accel_selfcal/core/priors.py': _t('priors_exact'),
    'accel_selfcal/core/metrics.py': _t('metrics', 'metrics_exact'),
    # units by value (test_units_exact: every code, count per g, unit and window bound, in
    # under a second); test_profiles and test_reported_units are left out: they reach it
    # through spun nodes (587 s a run), and mutmut runs a mutant's tests in no set order,
    # so a spun node's test that went first timed out where the exact one would kill
    'accel_selfcal/core/units.py': _t('units_exact'),
    'accel_selfcal/core/calibration.py': _t('calibration_exact', 'selfcal', 'rotational',
                                            'regressions'),
    # (state_store_legacy_exact: the legacy path's adoption, the owner check, modes and
    # umask, the refusals' names: the functions the last run found no test for)
    'accel_selfcal/state_store.py': _t('state_store_exact', 'state_store_legacy_exact',
                                       'state_store', 'state_files', 'safety_negative'),
    # profiles by value alone: test_profiles.py and test_config_precedence.py reach it only
    # through spun nodes and the detector (minutes per run, timeouts under load), and
    # test_profiles_exact pins every field, default and refusal they touch
    'accel_selfcal/profiles.py': _t('profiles_exact'),
    # the fleet by value (test_fleet_exact: stand-in nodes, main with rclpy stubbed), then
    # the precedence tests; test_fleet.py's spun fleets are left out (a second per test,
    # the timeouts of the last run) as test_fleet_exact reaches every function they do
    'accel_selfcal/ros/fleet.py': _t('fleet_exact', 'config_precedence'),
    'accel_selfcal/core/selfcal.py': _t('selfcal_exact', 'selfcal', 'pipeline', 'firmware_exact'),
    'accel_selfcal/core/rotational.py': _t('rotational_exact', 'rotational'),
    'accel_selfcal/core/windows.py': _t('windows_exact', 'windows'),
    # (kernels_preload: the load in a thread, a fork waiting for it; calibration_exact: the
    # compiled apply against the numpy map on every layout)
    'accel_selfcal/core/kernels.py': _t('kernels_exact', 'kernels_preload', 'calibration_exact',
                                        'windows_exact', 'windows', 'detector'),
    'accel_selfcal/core/detector.py': _t('detector_exact', 'detector', 'regressions',
                                         'firmware_exact'),
    # deviation and networks: their exact files pin every function directly (test_detector
    # and test_windows, a minute together, reach them only through the detector, the
    # batch scan and the compiled kernel, whose agreement with them those files pin)
    'accel_selfcal/core/deviation.py': _t('deviation_exact', 'detector_exact', 'windows_exact'),
    'accel_selfcal/core/networks.py': _t('networks_exact'),
    'accel_selfcal/core/pipeline.py': _t('pipeline_exact', 'pipeline', 'regressions',
                                         'time_in_estimators'),
    # the cohort's logic on constructed rows, tasks and a trivial worker task (no real
    # recording but one tiny CSV, no process pool but the workers' own test): seconds.
    # test_cohort, test_reported_units' and test_safety_negative's cohort runs fork workers
    # over real files (minutes per mutant): what they check of cohort.py (errors_g in g, a
    # dead worker's row never cached, resume, exit 3, --out/--plot refused, the Dask path)
    # test_cohort_logic checks by value, so they are left out of this module's run; so are
    # test_apply_faults' cohort runs (test_cohort_apply_exact: the same planning by value)
    'accel_selfcal/cohort.py': _t('cohort_logic', 'cohort_exact', 'cohort_apply_exact'),
    # the driver's decisions by value (no node, no port); the node itself is wiring
    # (NOT_MUTATED)
    'accel_selfcal/ros/driver_logic.py': _t('driver_logic'),
    # the calibrator: its logic by value (test_calibrator_logic, no node, seconds), then the
    # in-process node tests that reach the same functions through the callbacks
    # (test_calibrator_input_exact first: the counters and lost_estimate by value. The
    # node-spinning tests that followed, test_reported_units and test_time_in_estimators'
    # calibrator test, timed out in the forked workers; the exact file pins by value what
    # they read through the node: lost_estimate, a gap's skipped samples, the bounds)
    'accel_selfcal/ros/calibrator_input.py': _t('calibrator_input_exact', 'calibrator_logic'),
    # params, prior, state and output: their functions called directly (no node, no rclpy
    # spin, seconds). The node-spinning files that used to follow (profiles, handoffs,
    # reported_units, regressions_node, calibrator_node) reach the same functions through
    # the callbacks; in mutmut's forked workers they timed out (counted as not killed), and
    # the fast files pin what they pinned by value.
    'accel_selfcal/ros/calibrator_params.py': _t('calibrator_params_exact', 'calibrator_logic'),
    'accel_selfcal/ros/calibrator_prior.py': _t('calibrator_prior_exact', 'calibrator_logic'),
    'accel_selfcal/ros/calibrator_state.py': _t('calibrator_state_exact', 'calibrator_logic'),
    'accel_selfcal/ros/calibrator_output.py': _t('calibrator_output_exact', 'calibrator_logic'),
    # (test_calibrator_diagnostics_exact: offset_sd_g in g, the input values; it pins by
    # value what the node-spinning test_reported_units read through diagnostic_statuses)
    'accel_selfcal/ros/calibrator_diagnostics.py': _t('calibrator_diagnostics_exact',
                                                      'calibrator_logic'),
    'accel_selfcal/ros/imu_cdr.py': _t('calibrator_logic'),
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
                                 # recordings_exact first (constructed files, by value,
                                 # seconds); units_realdata left out: it spins the node on
                                 # real recordings (27 s), and what it reads of this package
                                 # (CSV units, rates, times) recordings_exact pins exactly
                                 _t('recordings_exact', 'recordings', 'devices',
                                    'safety_negative', 'reader_faults')),
}
for _pkg, (_files, _tests) in _PACKAGES.items():
    MODULES.update({f'{_pkg}/{f}.py': _tests for f in _files if f != '__init__'
                    or _pkg != 'accel_selfcal/core/gravity'})
# the gravity package's smaller files (not fit.py, streaming.py): their exact tests alone
# (constructed bins, vectors and posteriors, exact values: seconds a file). The package's
# slow files (test_gravity, _contract, _models, ...; minutes each, every survivor ran them
# all) are left out: what they reached in these files (indices, bin sums, residuals, the
# noise model, the choice, the bands) the exact tests pin by value.
MODULES.update({
    'accel_selfcal/core/gravity/model.py': _t('gravity_model_exact'),
    'accel_selfcal/core/gravity/posterior.py': _t('gravity_model_exact'),
    'accel_selfcal/core/gravity/bins.py': _t('gravity_bins_exact'),
    'accel_selfcal/core/gravity/choice.py': _t('gravity_choice_exact'),
    'accel_selfcal/core/gravity/temperature.py': _t('gravity_temperature_exact'),
    'accel_selfcal/core/gravity/batch.py': _t('gravity_batch_exact'),
})
# recordings: test_devices reads device files through actfast (seconds each) and only
# devices.py (and the shared checks) needs it; reader_faults runs the command line in
# subprocesses, which mutants do not reach, but for its in-process NumPy reads
_REC = 'accel_selfcal/recordings'
MODULES.update({f'{_REC}/devices.py': _t('devices_exact', 'recordings_exact', 'devices'),
                f'{_REC}/numpyfile.py': _t('recordings_exact', 'reader_faults')})
MODULES.update({f'{_REC}/{f}.py': _t('recordings_exact', 'recordings', 'safety_negative')
                for f in ('csvrows',)})
# these read nothing test_recordings_exact does not pin by value (the date-time parsers on
# constructed cells, the ActiLife clock and its checks with issue 30's named survivor,
# read_input's dispatch, the shared time and unit checks): each mutant's fork collects one
# file, not three (at this machine's load the collection was most of a mutant's 10 s)
MODULES.update({f'{_REC}/{f}.py': _t('recordings_exact')
                for f in ('__init__', 'actigraph', 'compression', 'datetimes')})
# common.py too, and test_devices_exact for the device clock's rate check (a stand-in for
# actfast's result: milliseconds a test); test_common_exact first (the time checks, their
# shortcuts through spies on numpy, the unit check's rows and bounds: under a second)
MODULES[f'{_REC}/common.py'] = _t('common_exact', 'recordings_exact', 'devices_exact')
# the Parquet reader: its exact tests (constructed files of every time type, nulls in the
# first and a later row group, a spy on the reads; 3 s), recordings_exact's dispatch and
# test_streamed for the passes (ParquetPasses).
# test_recordings, _devices, _safety_negative and _reader_faults write and read no Parquet
# file (none reaches load_parquet): left out
# (test_parquet_passes_exact first: open_passes and ParquetPasses by value on constructed
# files: the times of the first pass, the buffer reused, a null time, the head, each pass's
# columns and thread, the footer's count; under a second)
MODULES[f'{_REC}/parquetfile.py'] = _t('parquet_passes_exact', 'parquet_exact',
                                       'recordings_exact', 'streamed')
# the passes over a long Parquet file: each case run both ways, the JSON and the file
# compared byte for byte with the whole read's (2 s)
# (test_streamed_exact first: Regroup with every loop bounded, the first row group's rate)
MODULES['accel_selfcal/streamed.py'] = _t('streamed_exact', 'streamed')
# the calibrated signal written out: test_signal_out_exact first (every format's file read
# back, OUT's checks, the chunks, the write thread, the bag, the error against a plain
# reference; 3 s), then test_apply_faults (OUT under faults through the command line) and
# test_signal_out; test_streamed_exact for BlockErrors, the streamed path's error
MODULES['accel_selfcal/signal_out.py'] = _t('signal_out_exact', 'apply_faults', 'signal_out',
                                            'streamed_exact')
# the CSV reader: test_csvfile_exact (which path reads what, the rows reserved, the progress
# bar's bytes, the date-time columns pyarrow may parse, the numpy path's reads; 6 s), then
# test_recordings_exact (headers, preambles, delimiters, units, times, ActiLife, refusals
# by value). test_recordings (the command line on real recordings), _devices (actfast's
# files), _safety_negative and _reader_faults (a mutant took ~2 s with them; the run did
# not finish in 30 min) are left out: what they read of csvfile.py (dialects, date-times,
# empty cells, blank rows, headerless files, ActiLife gaps, the field limit, damaged gzip)
# test_recordings_exact pins by value on constructed files
# (and test_recordings_chunks: the chunked read on every core against the stream, its
# quote search, chunk ends, long lines and bad rows in a later chunk)
MODULES[f'{_REC}/csvfile.py'] = _t('csvfile_exact', 'recordings_chunks', 'recordings_exact')
# the fit and the streaming learner: their exact tests (constructed bins and windows,
# known answers, well under a second each; fit.py has ~1300 mutants, streaming.py ~1700),
# and for the learner the gaps of test_time_in_estimators. The package's other files are
# left out here: with test_gravity and test_gravity_models a mutant of the fit took
# ~6 s on the shared machine (every one of their tests reaches fit_bins), 2 h a run; the
# exact tests pin what they reached of these two files (the fit's terms, the learner's
# clock, its update, schedule and state)
# (fit.py: test_gravity_fit_paths first: the MAP's every evaluated point against the method
# written out, the profile's visits and the nested refit through spies, the temperature
# bands' branch of fit_bins; then test_gravity_fit_exact's terms. Both by value, ~10 s)
MODULES['accel_selfcal/core/gravity/fit.py'] = _t('gravity_fit_paths', 'gravity_fit_exact')
# streaming.py: its refits, triggers, thresholds and state replayed by hand first (1.4 s),
# then the clock, update and schedule pins (3 s), then test_time_in_estimators' gaps
# through the pipeline (its calibrator-node test is deselected below)
MODULES['accel_selfcal/core/gravity/streaming.py'] = _t('gravity_streaming_refits_exact',
                                                        'gravity_streaming_exact',
                                                        'time_in_estimators')
#: Tests left out of a module's run, with the reason: each starts the package in a
#: subprocess, where mutmut's trampolines do not run (the copy's mutants are not what the
#: subprocess imports), so the test can only fail for reasons of its own.
DESELECT = {
    'accel_selfcal/ros/fleet.py': ['test/test_fleet.py::test_fleet_executable_saves_every_'
                                   'state_on_sigint'],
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
    'accel_selfcal/core/types.py, errors.py, __init__.py, gravity/__init__.py':
    'declarations (dataclasses, exception classes, re-exports): no logic to mutate',
    'accel_selfcal/ros/driver_node.py': 'the driver\'s wiring: parameter declarations, '
    'timers, the serial worker thread, the connect sequence\'s I/O, publishers and main; '
    'every decision it takes from numbers (parameter checks, backoff, poll timeout, stamps, '
    'answer accounting, pairing rule, rate, jitter, link level, values) is in '
    'ros/driver_logic.py, which is mutated; test/test_driver_node.py and the integration '
    'tests drive the node against the emulator',
    'accel_selfcal/ros/calibrator_node.py': 'wiring only (issue 30): the subscriptions, '
    'publishers, services, timers and parameter callback, each handing its values to the '
    'logic modules, which are mutated (calibrator_input: structure, range, stamps, losses, '
    'counters, the rate probe and the window it gives; calibrator_output: scaling and the '
    'non-finite drop, accel/active on change, the window span, the map latch; '
    'calibrator_diagnostics: every status value and level; calibrator_params: specs, '
    'runtime sets, the probe\'s end; calibrator_prior: the factory-map rule; '
    'calibrator_state: lock, restore, saves). Its tests spin nodes, which time out in '
    'mutmut\'s forked workers; test_calibrator_node, test_regressions_node and '
    'test_reported_units run the wiring end to end',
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
_SD_FLOOR = ('np.maximum of the spreads (numbers: a gravity map\'s info) and the float '
             'floor is float64 for integer or float spreads alike, and Prior.__post_init__ '
             'makes each spread float64 again')
_OFFSET_FLOAT = ('offset is float64: raw - offset is float64 for raw of any bool, integer '
                 'or float dtype (numpy promotes to float64), as dtype=float makes it')
ROT = 'accel_selfcal/core/rotational.py'
DRL = 'accel_selfcal/ros/driver_logic.py'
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
GB = 'accel_selfcal/core/gravity/bins.py'
_ZERO_MAJOR = ('the largest |component| is 0 only for the zero vector, whose other components '
               'are 0 too: 0 over any safe divisor is 0, the same cell')
_CELL_LOW = ('other / |major| >= -1 (|major| is the largest |component|), so the cell is '
             '>= 0: the lower clip never binds')
_CELL_TOP = 'the forms differ only at cell == n - 1, where both give n - 1'
_CELLS = 'cells.append(0 if cell < 0 else (n - 1 if cell > n - 1 else cell))'
_EMPTY_BIN = ('a bin with count 0 has weight 0 and m2 0 (add, add_many and decay set them '
              'together; from_dict refuses a weight <= 0): resetting it changes nothing')
_HUBER_EDGE = ('at dist == scale the down-weight is scale / dist = 1.0 exactly, the full '
               'weight')
_INT_INDICES = ('np.bincount and fancy indexing read any integer dtype as they read int64; '
                'every caller passes int64 bin numbers (direction_bin, index * bands + band)')
_VEC_FLOAT = ('every use of the vectors meets a float64 operand first (the weights, the '
              'means), so int or float32 vectors give the same float64 sums')
_ASSIGNED = ("the values are assigned into the set's own float64 (count: int64) arrays, which "
             "convert any numeric input as asarray(dtype=...) would; isfinite and > 0 read "
             "int and float alike")
GBA = 'accel_selfcal/core/gravity/batch.py'
_REF = 'ref = None if temps is None else float(np.mean(np.asarray(temperature, dtype=float)))'
_IN_BAND = 'g = cal.apply(vec) if temps is None else apply_temperature(cal, vec, temps)'
GM = 'accel_selfcal/core/gravity/model.py'
_EINSUM = "einsum's letters are only names: 'BI,BI->B' is the same contraction"
_LAST_SLOPES = ('theta has 15 values when the slopes are in (TEMP_GAINS, 12..14, are the '
                'last): [12:16] is [12:15]')
GT = 'accel_selfcal/core/gravity/temperature.py'
_INTERP = 'return np.interp((t - t0).astype(np.float64), (at - t0).astype(np.float64), values)'
_DEGC = 'values = np.asarray(degc, np.float64)[order]'
_BAND = 'band = np.clip(np.floor((temps - lo) / width).astype(np.int64), 0, bands - 1)'
_BAND_CLIP = ('lo <= temps <= hi and floor is monotone: the band lies in 0 .. floor((hi - lo) '
              '/ width) = bands - 1, so neither bound binds')
_RAW_T = 'raw = np.asarray(raw, dtype=float)'
_TEMP_T = 'temp = np.asarray(temperature, dtype=float).reshape(-1)'
GP = 'accel_selfcal/core/gravity/posterior.py'
_CAL_VEC = 'vec = np.asarray(raw_vectors, dtype=float).reshape(-1, 3)'
_BE_THETA = 'theta = np.asarray(theta, dtype=float).copy()'
_BE_RESID = 'resid, _ = _residuals(theta, mean, cov, with_jacobian=False, dt=dt)'
_NO_JAC = 'the Jacobian is discarded (resid, _): only the residuals are read'
GFIT = 'accel_selfcal/core/gravity/fit.py'
GSTR = 'accel_selfcal/core/gravity/streaming.py'
_STREAM_BAND = 'band = 0 if band < 0 else (STREAM_BANDS - 1 if band >= STREAM_BANDS else band)'
_SIGN_WHY = ("a quotient has the sign of the product: the prior's sensitivities are finite "
             'and non-zero (CalibrationMap refuses a zero one)')
_INT_TUPLE = "MODELS' values are tuples of Python ints: numpy makes them an int64 array itself"
_QUICK_SIGN = ('if not (np.all(np.isfinite(theta)) and np.all(theta[3:6] * self._prior_sens '
               '> 0)):')
_BOOLS = 'numpy makes a list of Python bools a bool array without being told'
_SIGN_TEST = ('if not np.all(np.isfinite(theta)) or not np.all(theta[3:] * '
              'prior.mean.sensitivity > 0):')
_KEEP = 'keep = 1.0 if math.isinf(self.tau_s) or age <= 0 else math.exp(-age / self.tau_s)'
_WNOW = 'if w <= 0 or math.isinf(self.tau_s):'
_WNOW_WHY = ('weights are never negative: at w == 0 the other branch gives 0.0 * exp(..) = '
             '0.0, and at an infinite tau w * exp(-max(dt, 0) / inf) = w * exp(-0.0) = w')
_VALIDATES = ('the call only validates the statistic (its result is dropped): any (K, W, 3) '
              'block of zeros passes or fails alike')
_MIDMEAN = "if self.statistic == 'midmean':   # robust_vectors' midmean, without its checks"
_MIDMEAN_WHY = ("the else branch, robust_vectors(samples[None], 'midmean')[0], is "
                'midmean(samples[None], axis=1)[0]: the same sort and mean of the same float64 '
                'samples (bitwise equal on 1580 random windows of 1 to 79 samples)')
_WALK = 'if self._last_t is not None and self._q_on and t > self._last_t:'
_FALSY = ('the flag is read only by truth value (`or self._refit_wanted`, `self._full_wanted '
          "and ...`, get_state's bool()): None is as false as False")
_MAP_THETA = ('self._map_theta (the array) is only assigned, never read: _update reads '
              '_map_theta_list, which the next line sets from snap[0]')
_VEC_FLOATS = ('vec is a list of Python floats (midmean(..).tolist() or robust_vectors(..)'
               '.tolist()): numpy makes it float64 itself')
_REFIT_COV = "cov = np.asarray(cal.info['covariance'], dtype=float)"
_REFIT_CROSS = ("self._cross = np.asarray(cal.info.get('cross_axis_xy_xz_yz', np.zeros(3)), "
                'dtype=float)')
_INFO_LISTS = ("fit_bins' info holds these as lists of Python floats (posterior_info's "
               "cov.tolist(), fit.py's theta[6:9].tolist() or [0.0] * 3) or the default "
               'np.zeros(3): numpy makes float64 of them itself')
_SET_MODEL = "self._set_model(cal.info.get('model', {}).get('chosen'))"
_HAS_MODEL = ("fit_bins' info always has 'model' (fit.py: the empty bins' prior answer and "
              'the fit): the default is never read')
_BUILD_ID = ('identified = tuple(bool(learned[i] > 0.5 and learned[i + 3] > 0.5) for i in '
             'range(3))')
_SLOPE_LISTS = ("temperature_info gives the slopes as lists of Python floats ([float(..)] or "
                '[0.0] * 3) and covariance_map_slopes as .tolist(): numpy makes float64 of '
                'them itself')
_SIGNS = 'new[3] * s0 > 0 and new[4] * s1 > 0 and new[5] * s2 > 0):'
_UPDATE_SIGN = ('s0, s1, s2 divide earlier in _update (x0 = (vec[0] - t0) / s0, Python '
                'floats): at a zero one it raises before this line; elsewhere a quotient has '
                'the sign of the product')
_RESOLVED_ONCE = ('the same resolved paths: apply_targets hands over the ones it resolved '
                  'already (speed only), _unique_names resolves them itself without')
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
    ('accel_selfcal/core/priors.py',
     "return Prior(mean, np.full(3, off), np.full(3, gain), 'datasheet')",
     'return Prior(mean, np.full(3, off), np.full(3, gain), )',
     "Prior's source field defaults to 'datasheet' (test_priors_exact pins the default)"),
    ('accel_selfcal/core/priors.py',
     "off = np.maximum(np.asarray(cal.info['offset_sd_g'], dtype=float), 1e-4)",
     "off = np.maximum(np.asarray(cal.info['offset_sd_g'], dtype=None), 1e-4)", _SD_FLOOR),
    ('accel_selfcal/core/priors.py',
     "off = np.maximum(np.asarray(cal.info['offset_sd_g'], dtype=float), 1e-4)",
     "off = np.maximum(np.asarray(cal.info['offset_sd_g'], ), 1e-4)", _SD_FLOOR),
    ('accel_selfcal/core/priors.py',
     "gain = np.maximum(np.asarray(cal.info['gain_sd'], dtype=float), 1e-5)",
     "gain = np.maximum(np.asarray(cal.info['gain_sd'], dtype=None), 1e-5)", _SD_FLOOR),
    ('accel_selfcal/core/priors.py',
     "gain = np.maximum(np.asarray(cal.info['gain_sd'], dtype=float), 1e-5)",
     "gain = np.maximum(np.asarray(cal.info['gain_sd'], ), 1e-5)", _SD_FLOOR),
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
    ('accel_selfcal/core/kernels.py', '_FORK_HOOK.append(True)', '_FORK_HOOK.append(None)',
     'the list is only tested for being empty: holding None or True it is not'),
    ('accel_selfcal/core/kernels.py', '_FORK_HOOK.append(True)', '_FORK_HOOK.append(False)',
     'the list is only tested for being empty: holding False or True it is not'),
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
    ('accel_selfcal/profiles.py', 'arr = np.asarray(value, dtype=float).reshape(-1)',
     'arr = np.asarray(value, dtype=float).reshape(-2)', _RESHAPE),
    ('accel_selfcal/profiles.py', 'return vals[0] if len(set(vals)) == 1 else vals',
     'return vals[1] if len(set(vals)) == 1 else vals',
     'a spread is three values (_spread makes every one): when they are all equal, '
     'vals[1] is vals[0]'),
    ('accel_selfcal/ros/fleet.py', "if entry.get('enabled', True) is False:",
     "if entry.get('enabled', None) is False:",
     'only an explicit false leaves a sensor out (is False): a missing key reads None or '
     'True, neither of which is False'),
    ('accel_selfcal/ros/fleet.py', "if entry.get('enabled', True) is False:",
     "if entry.get('enabled', ) is False:",
     'only an explicit false leaves a sensor out (is False): a missing key reads None or '
     'True, neither of which is False'),
    (DRL, "frame_id=str(p['frame_id']), poll_cmd=p['poll_command'].encode('ascii'),",
     "frame_id=str(p['frame_id']), poll_cmd=p['poll_command'].encode('ASCII'),",
     'the same codec'),
    (DRL, 'self.lose(now, owed=False)', 'self.lose(None, owed=False)',
     'take_stray sets doubt_since = now right after (the branch falls through to it): '
     'the time lose() was given is overwritten'),
    (DRL, 'if len(stamps) > 1 and stamps[-1] > stamps[0]:',
     'if len(stamps) >= 1 and stamps[-1] > stamps[0]:',
     'with one stamp, stamps[-1] is stamps[0]: not greater, the same 0.0'),
    (DRL, 'if len(stamps) > 1 and stamps[-1] > stamps[0]:',
     'if len(stamps) > 1 and stamps[+1] > stamps[0]:',
     'the stamps are strictly increasing (clamp_stamp makes them so before they are kept): '
     'stamps[1] > stamps[0] exactly when stamps[-1] > stamps[0]'),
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
    ('accel_selfcal/cohort.py', 'names = _unique_names(kept, resolved)',
     'names = _unique_names(kept, None)', _RESOLVED_ONCE),
    ('accel_selfcal/cohort.py', 'names = _unique_names(kept, resolved)',
     'names = _unique_names(resolved)', _RESOLVED_ONCE),
    ('accel_selfcal/cohort.py', 'names = _unique_names(kept, resolved)',
     'names = _unique_names(kept, )', _RESOLVED_ONCE),
    ('accel_selfcal/cohort.py', 'return path.suffix.lower() in LIST_SUFFIXES',
     'return path.suffix.upper() in LIST_SUFFIXES',
     "reached only for a file _list_path did not take: its suffix is no list suffix in "
     "any case, so both answer False"),
    *[('accel_selfcal/cohort.py', old, new, why) for old, new, why in [
        (f"group.add_argument('{opt}', {kw}default=None,{tail}",
         f"group.add_argument('{opt}', {kw}{rest}",
         "argparse's default for an option given no default is None")
        for opt, kw, tail, rest in (
            ('--jobs', "type=_positive_int, ", " metavar='N',", "metavar='N',"),
            ('--summary', "metavar='DIR', ", '', "help='summary folder: rows, summary.txt, "
             "cohort.json, errors.png '"),
            ('--scheduler', "metavar='ADDRESS', ", '', "help='run on this Dask distributed "
             "scheduler (tcp://host:port) '"))]],
    *[('accel_selfcal/cohort.py', old, new, why) for old, new, why in (
        ("if getattr(args, 'cohort_item', False):", "if getattr(args, 'cohort_item', None):",
         'the default is only tested for truth: False and None are both false'),
        ("line = line.split('#', 1)[0].strip()", "line = line.split('#', )[0].strip()",
         "the part before the first '#' is the same however many splits are made"),
        ("line = line.split('#', 1)[0].strip()", "line = line.split('#', 2)[0].strip()",
         "the part before the first '#' is the same however many splits are made"),
        ('block = handle.read(_HASH_BLOCK)', 'block = handle.read(None)',
         'read(None) reads the rest in one block: the same bytes are digested (only the '
         'memory used differs)'),
        ('parser = argparse.ArgumentParser(add_help=False)',
         'parser = argparse.ArgumentParser(add_help=None)',
         'the parser only parses the tool\'s own options (no -h given: a -h of a tool '
         'would clash at add_argument); the help action\'s default is SUPPRESS, so the '
         'namespace is the same'),
        ('parser = argparse.ArgumentParser(add_help=False)',
         'parser = argparse.ArgumentParser(add_help=True)',
         'the parser only parses the tool\'s own options (no -h given: a -h of a tool '
         'would clash at add_argument); the help action\'s default is SUPPRESS, so the '
         'namespace is the same'),
        ("return settings_of(parser.parse_args(['-'] + list(argv)))",
         "return settings_of(parser.parse_args(['XX-XX'] + list(argv)))",
         'the placeholder fills the recording positional (bag), which settings_of leaves out'),
        ("args = parser.parse_args([str(path)] + (['--method', settings['method']]",
         "args = parser.parse_args([str(None)] + (['--method', settings['method']]",
         'the positional only satisfies the parser: args.bag is set to the path below'),
        ('row.update(_figures(self.command, None))', 'row.update(_figures(None, None))',
         '_figures returns its empty figures before it reads the command when there is no '
         'result'),
        ("row.update(_figures(task['command'], None))", 'row.update(_figures(None, None))',
         '_figures returns its empty figures before it reads the command when there is no '
         'result'),
        ('row = None', 'row = ""',
         "_load_row: valid_row refuses any non-dict, '' as None; compute_isolated's first "
         "one: read only when poll() is False, but wait() gave this worker, so its pipe "
         "has a row or is at EOF (the worker alone holds its end and its sentinel's); the "
         "row = None in its except is killed (test_cohort_logic's dead workers)"),
        ("stored = {k: v for k, v in row.items() if k not in ('cached', 'row_sha256')}",
         "stored = {k: v for k, v in row.items() if k not in ('cached', 'XXrow_sha256XX')}",
         "stored['row_sha256'] is set on the next line and _row_digest leaves that key out: "
         "a row_sha256 kept here is overwritten, the digest the same"),
        ("stored = {k: v for k, v in row.items() if k not in ('cached', 'row_sha256')}",
         "stored = {k: v for k, v in row.items() if k not in ('cached', 'ROW_SHA256')}",
         "stored['row_sha256'] is set on the next line and _row_digest leaves that key out: "
         "a row_sha256 kept here is overwritten, the digest the same"),
        *[(f'{head}allow_nan=False, sort_keys=True){end}', f'{head}{new}sort_keys=True){end}',
           '_store_row dumps the row twice, in _row_digest and to the file, each with '
           'allow_nan=False: either alone refuses a NaN with the same ValueError in '
           '_store_row (and a cached row with a NaN is refused at parse_constant)')
          for head, end in (('json.dumps(stored, ', ')'),
                            ('return hashlib.sha256(json.dumps(body, ', ''))
          for new in ('allow_nan=None, ', '', 'allow_nan=True, ')],
        *[("sys.stdout.write(json.dumps(summary, allow_nan=False) + '\\n')",
           f"sys.stdout.write(json.dumps(summary, {new}) + '\\n')",
           'run() has written cohort.json from this summary with allow_nan=False already: a '
           'NaN raises there first (test_the_summary_never_holds_a_nan)')
          for new in ('allow_nan=None', '', 'allow_nan=True')],
        ('proc.join(5.0)', 'proc.join(None)',
         "reached once the worker's pipe or sentinel said it ended: it has exited or is "
         "exiting, and join returns when it has; the bound only caps a stuck exit"),
        ('proc.join(5.0)', 'proc.join(6.0)',
         "reached once the worker's pipe or sentinel said it ended: it has exited or is "
         "exiting, and join returns when it has; the bound only caps a stuck exit"),
        *[('arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], '
           'dtype=float)',
           f'arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], '
           f'{new})',
           'the values are finite numbers (valid_row and _figures): numpy\'s mean, median '
           'and percentile of an integer array are the float64 ones of the float array, '
           'and float() of its max the same value')
          for new in ('dtype=None', '')],
        ('fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW)',
         'fd = os.open(path, os.O_RDONLY & os.O_CLOEXEC | os.O_NOFOLLOW)',
         'O_RDONLY is 0, so only O_CLOEXEC is lost: it matters only to an exec in another '
         'thread while the descriptor is open, and it is closed before the function returns'),
        ("return handle.read().decode('utf-8')", "return handle.read().decode('UTF-8')",
         'the same codec'),
        ("json.dumps(summary, allow_nan=False, indent=1) + '\\n')",
         "json.dumps(summary, allow_nan=None, indent=1) + '\\n')",
         'json reads allow_nan only for truth: None refuses a NaN as False does'),
    )],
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
    # core/gravity/bins.py
    (GB, 'safe = np.where(np.abs(major) > 0, np.abs(major), 1.0)',
     'safe = np.where(np.abs(major) > 0, np.abs(major), 2.0)', _ZERO_MAJOR),
    (GB, 'safe = mags[axis] if mags[axis] > 0 else 1.0',
     'safe = mags[axis] if mags[axis] > 0 else 2.0', _ZERO_MAJOR),
    (GB, 'cell1 = np.clip(((other1 + 1.0) * 0.5 * n).astype(int), 0, n - 1)',
     'cell1 = np.clip(((other1 + 1.0) * 0.5 * n).astype(int), None, n - 1)', _CELL_LOW),
    (GB, 'cell2 = np.clip(((other2 + 1.0) * 0.5 * n).astype(int), 0, n - 1)',
     'cell2 = np.clip(((other2 + 1.0) * 0.5 * n).astype(int), None, n - 1)', _CELL_LOW),
    (GB, _CELLS, 'cells.append(0 if (cell < 0) and False else (n - 1 if cell > n - 1 else cell))',
     _CELL_LOW),
    (GB, _CELLS, 'cells.append(1 if cell < 0 else (n - 1 if cell > n - 1 else cell))', _CELL_LOW),
    (GB, _CELLS, 'cells.append(0 if cell <= 0 else (n - 1 if cell > n - 1 else cell))',
     _CELL_LOW),
    (GB, _CELLS, 'cells.append(0 if cell < 1 else (n - 1 if cell > n - 1 else cell))', _CELL_LOW),
    (GB, _CELLS, 'cells.append(0 if cell < 0 else (n - 1 if cell >= n - 1 else cell))',
     _CELL_TOP),
    (GB, _CELLS, 'cells.append(0 if cell < 0 else (n - 1 if cell > n - 2 else cell))',
     _CELL_TOP),
    (GB, 'return cast(FloatArray, np.bincount(indices, weights=weights, minlength=size))',
     'return cast(None, np.bincount(indices, weights=weights, minlength=size))',
     'typing.cast returns its value whatever the type named'),
    (GB, 'if np.any(tiny & (self.count > 0)):', 'if np.any(tiny | (self.count > 0)):', _EMPTY_BIN),
    (GB, 'if np.any(tiny & (self.count > 0)):', 'if np.any(tiny & (self.count >= 0)):',
     _EMPTY_BIN),
    (GB, 'weight = 1.0 if dist <= self.outlier_scale else self.outlier_scale / dist',
     'weight = 1.0 if dist < self.outlier_scale else self.outlier_scale / dist', _HUBER_EDGE),
    (GB, 'ones = np.where(dist <= self.outlier_scale, 1.0,',
     'ones = np.where(dist < self.outlier_scale, 1.0,', _HUBER_EDGE),
    (GB, 'indices = np.asarray(indices, dtype=np.int64)',
     'indices = np.asarray(indices, dtype=None)', _INT_INDICES),
    (GB, 'indices = np.asarray(indices, dtype=np.int64)', 'indices = np.asarray(indices, )',
     _INT_INDICES),
    (GB, 'vectors = np.asarray(vectors, dtype=float)', 'vectors = np.asarray(vectors, dtype=None)',
     _VEC_FLOAT),
    (GB, 'vectors = np.asarray(vectors, dtype=float)', 'vectors = np.asarray(vectors, )',
     _VEC_FLOAT),
    (GB, 'mean /= np.where(wsum > 0, wsum, 1.0)[:, None]',
     'mean /= np.where(wsum > 0, wsum, 2.0)[:, None]',
     'an empty bin (wsum 0) has a mean of 0, and 0 / 2 is 0 / 1'),
    (GB, 'for a in range(3):', 'for a in range(4):',
     'a = 3 makes range(3, 3), empty: nothing more is written'),
    (GB, 'for b in range(a, 3):', 'for b in range(3):',
     'the sums are symmetric: b < a writes m2[:, a, b] and m2[:, b, a] with the value the '
     'pass for (b, a) wrote there already'),
    (GB, 'return np.unique(np.asarray(idx) // self.bands, return_inverse=True)[1].reshape(-1)',
     'return np.unique(np.asarray(idx) // self.bands, return_inverse=True)[1].reshape(-2)',
     _RESHAPE),
    (GB, "'m2': self.m2[idx].reshape(-1, 9).tolist()}",
     "'m2': self.m2[idx].reshape(-2, 9).tolist()}", _RESHAPE),
    (GB, "idx = np.asarray(data['index'], dtype=np.int64).reshape(-1)",
     "idx = np.asarray(data['index'], dtype=np.int64).reshape(-2)", _RESHAPE),
    (GB, "count = np.asarray(data['count'], dtype=np.int64).reshape(k)",
     "count = np.asarray(data['count'], dtype=None).reshape(k)", _ASSIGNED),
    (GB, "count = np.asarray(data['count'], dtype=np.int64).reshape(k)",
     "count = np.asarray(data['count'], ).reshape(k)", _ASSIGNED),
    (GB, "weight = np.asarray(data['weight'], dtype=float).reshape(k)",
     "weight = np.asarray(data['weight'], dtype=None).reshape(k)", _ASSIGNED),
    (GB, "weight = np.asarray(data['weight'], dtype=float).reshape(k)",
     "weight = np.asarray(data['weight'], ).reshape(k)", _ASSIGNED),
    (GB, "mean = np.asarray(data['mean'], dtype=float).reshape(k, 3)",
     "mean = np.asarray(data['mean'], dtype=None).reshape(k, 3)", _ASSIGNED),
    (GB, "mean = np.asarray(data['mean'], dtype=float).reshape(k, 3)",
     "mean = np.asarray(data['mean'], ).reshape(k, 3)", _ASSIGNED),
    (GB, "m2 = np.asarray(data['m2'], dtype=float).reshape(k, 3, 3)",
     "m2 = np.asarray(data['m2'], dtype=None).reshape(k, 3, 3)", _ASSIGNED),
    (GB, "m2 = np.asarray(data['m2'], dtype=float).reshape(k, 3, 3)",
     "m2 = np.asarray(data['m2'], ).reshape(k, 3, 3)", _ASSIGNED),
    # core/gravity/batch.py
    (GBA, _REF, 'ref = None if (temps is None) and False else float(np.mean(np.asarray('
     'temperature, dtype=float)))',
     'without a temperature (temps None) ref reaches only _fit_windows, which reads '
     'reference_degc only with temps'),
    (GBA, 'scale = 1.0', 'scale = 2.0',
     'set only when max_deviation_g is None, where the limit is inf: m_i / scale < inf for '
     'any positive scale, and the passive verdict is m_i / m, free of the scale'),
    (GBA, 'if vec.shape[0] == 0:', 'if vec.shape[1] == 0:',
     'the early return gives what the general path gives for no rows: an empty bool array'),
    (GBA, _IN_BAND, 'g = cal.apply(vec) if (temps is None) and False else apply_temperature('
     'cal, vec, temps)',
     'temps is None only for a recording without temperature, whose maps carry no used '
     'temperature term: apply_temperature of such a map is cal.apply'),
    # core/gravity/model.py
    (GM, 'dtc = np.asarray(dt, dtype=float)[:, None]', 'dtc = np.asarray(dt, dtype=None)[:, None]',
     'dtc meets the float64 theta first in every use (theta[12:15] * dtc, theta[9:12] * dtc, '
     '-v * dtc): int or float32 dt give the same float64 values'),
    (GM, 'dtc = np.asarray(dt, dtype=float)[:, None]', 'dtc = np.asarray(dt, )[:, None]',
     'dtc meets the float64 theta first in every use: int or float32 dt give the same values'),
    (GM, 'factor = 1.0 + theta[12:15] * dtc', 'factor = 1.0 + theta[12:16] * dtc', _LAST_SLOPES),
    (GM, 'jac[:, 12:15] = -u * x * dtc / factor', 'jac[:, 12:16] = -u * x * dtc / factor',
     _LAST_SLOPES),
    (GM, "norm = np.sqrt(np.einsum('bi,bi->b', x, x))",
     "norm = np.sqrt(np.einsum('BI,BI->B', x, x))", _EINSUM),
    (GM, "trace = np.einsum('bi,bi->b', np.diagonal(cov, axis1=1, axis2=2), inv * inv)",
     "trace = np.einsum('BI,BI->B', np.diagonal(cov, axis1=1, axis2=2), inv * inv)", _EINSUM),
    (GM, "radial = np.einsum('bi,bi->b', v, np.matmul(cov, v[:, :, None])[:, :, 0])",
     "radial = np.einsum('BI,BI->B', v, np.matmul(cov, v[:, :, None])[:, :, 0])", _EINSUM),
    (GM, 'jac = np.zeros((mean.shape[0], len(theta) if full else 6))',
     'jac = np.zeros((mean.shape[0], len(theta) if (full) or True else 6))',
     'not full means fewer than 9 values, i.e. the 6 of the map: len(theta) is 6'),
    # core/gravity/temperature.py
    (GT, "order = np.argsort(stamps, kind='stable')", "order = np.argsort(stamps, kind='STABLE')",
     'numpy reads the sort kind case-insensitively'),
    (GT, _DEGC, 'values = np.asarray(degc, None)[order]',
     'np.interp converts its fp to float64 itself'),
    (GT, _DEGC, 'values = np.asarray(degc, )[order]',
     'np.interp converts its fp to float64 itself'),
    (GT, 't0 = int(t[0]) if t.size else 0', 't0 = int(t[0]) if t.size else 1',
     'no query time: the result is empty whatever t0 is'),
    (GT, _INTERP, _INTERP.replace('(t - t0).astype(np.float64)', '(t - t0).astype(None)'),
     'astype(None) is float64'),
    (GT, _INTERP, _INTERP.replace('(at - t0).astype(np.float64)', '(at - t0).astype(None)'),
     'astype(None) is float64'),
    (GT, _TEMP_T, _TEMP_T.replace('reshape(-1)', 'reshape(None)'),
     'temp is only sized (size) and then reshaped to (-1, w), which flattens any layout alike'),
    (GT, _TEMP_T, _TEMP_T.replace('reshape(-1)', 'reshape(-2)'), _RESHAPE),
    (GT, 'means = temp[:whole].reshape(-1, w).mean(axis=1)',
     'means = temp[:whole].reshape(-2, w).mean(axis=1)', _RESHAPE),
    (GT, _BAND, _BAND.replace(', 0, bands - 1)', ', None, bands - 1)'), _BAND_CLIP),
    (GT, _BAND, _BAND.replace(', 0, bands - 1)', ', 0, None)'), _BAND_CLIP),
    (GT, _BAND, _BAND.replace(', 0, bands - 1)', ', 0, bands + 1)'), _BAND_CLIP),
    (GT, 'on = TEMP_OFFSETS[0] in rep', 'on = TEMP_OFFSETS[1] in rep',
     'every model frees the offset slopes 9, 10, 11 together or none (choice.MODELS), and '
     'the reported set is a model\'s free set and the map'),
    (GT, _RAW_T, 'raw = np.asarray(raw, dtype=None)',
     'raw meets the float64 (N, 3) offset first: int or float32 raw give the same float64'),
    (GT, _RAW_T, 'raw = np.asarray(raw, )',
     'raw meets the float64 (N, 3) offset first: int or float32 raw give the same float64'),
    (GT, "dt = np.asarray(temperature_degc, dtype=float).reshape(-1, 1) - info['reference_degc']",
     "dt = np.asarray(temperature_degc, dtype=float).reshape(-2, 1) - info['reference_degc']",
     _RESHAPE),
    # core/gravity/posterior.py
    (GP, _CAL_VEC, _CAL_VEC.replace('dtype=float', 'dtype=None'), _OFFSET_FLOAT),
    (GP, _CAL_VEC, _CAL_VEC.replace('dtype=float', ''), _OFFSET_FLOAT),
    (GP, _CAL_VEC, _CAL_VEC.replace('reshape(-1, 3)', 'reshape(-2, 3)'), _RESHAPE),
    (GP, 'dt = None', 'dt = ""',
     'that branch hands _residuals 9 values, and _residuals reads dt only with 15'),
    (GP, _BE_THETA, _BE_THETA.replace('dtype=float', 'dtype=None'),
     "every use of theta in _residuals meets a float64 operand first (the bins' means, their "
     'dt): int or float32 values give the same float64 residuals'),
    (GP, _BE_THETA, _BE_THETA.replace('dtype=float', ''),
     "every use of theta in _residuals meets a float64 operand first (the bins' means, their "
     'dt): int or float32 values give the same float64 residuals'),
    (GP, 'theta = np.concatenate([cal.offset, cal.sensitivity, np.zeros(3)])',
     'theta = np.concatenate([cal.offset, cal.sensitivity, np.zeros(4)])',
     '_residuals reads theta[6:9] as the cross terms and the slopes only with 15 values: a '
     '10th is read by nothing'),
    (GP, _BE_RESID, _BE_RESID.replace('with_jacobian=False', 'with_jacobian=None'), _NO_JAC),
    (GP, _BE_RESID, _BE_RESID.replace('with_jacobian=False, ', ''), _NO_JAC),
    (GP, _BE_RESID, _BE_RESID.replace('with_jacobian=False', 'with_jacobian=True'), _NO_JAC),
    (GP, '(learned[i] > 0.5, learned[i + 3] > 0.5)]', '(learned[i] > 0.5, learned[i - 3] > 0.5)]',
     'learned has 6 entries: for i in 0..2, i - 3 and i + 3 name the same one'),
]


# the calibrator's parameters, prior, state and output (issue 30, test_calibrator_*_exact)
CPA, CPR = 'accel_selfcal/ros/calibrator_params.py', 'accel_selfcal/ros/calibrator_prior.py'
CST, COU = 'accel_selfcal/ros/calibrator_state.py', 'accel_selfcal/ros/calibrator_output.py'
_DEFAULT_PROFILE = ("get_profile reads an empty or None name as DEFAULT_PROFILE[units] "
                    "(name = name or ...) and its units default to 'counts'")
_TRUE_DIV = ('true division and np.maximum with a float floor give float64 for integer or '
             'float inputs, with the same values (integers are exact in float64): '
             'test_calibrator_prior_exact gives integer sds')
_LINALG_GUARD = ('the LinAlgError branch of is_covariance: eigvalsh of a finite symmetric '
                 'matrix scaled to entries of at most 1 converges (kept against a LAPACK '
                 'build that would not)')
_COV_FLOAT = ('float64 either way: the other operand is float64 (inv, the outer product) and '
              'numpy promotes int or float32 to it exactly; test_calibrator_output_exact '
              'gives integer sensitivities and covariances')
EQUIVALENT += [
    (CPA, "profile = get_profile('', 'counts')", "profile = get_profile(None, 'counts')",
     _DEFAULT_PROFILE),
    (CPA, "profile = get_profile('', 'counts')", "profile = get_profile('', )",
     _DEFAULT_PROFILE),
    (CPA, 'return SetParametersResult(successful=False, reason=reason)',
     'return SetParametersResult(reason=reason)',
     "SetParametersResult's successful defaults to False (rosidl's bool default)"),
    (CPR, 'scale = np.abs(np.asarray(sens, dtype=float))',
     'scale = np.abs(np.asarray(sens, dtype=None))', _TRUE_DIV),
    (CPR, 'scale = np.abs(np.asarray(sens, dtype=float))',
     'scale = np.abs(np.asarray(sens, ))', _TRUE_DIV),
    (CPR, "offset = np.maximum(np.asarray(info['offset_sd_g'], dtype=float),",
     "offset = np.maximum(np.asarray(info['offset_sd_g'], dtype=None),", _TRUE_DIV),
    (CPR, "offset = np.maximum(np.asarray(info['offset_sd_g'], dtype=float),",
     "offset = np.maximum(np.asarray(info['offset_sd_g'], ),", _TRUE_DIV),
    (CPR, "gain = np.maximum(np.asarray(info['gain_sd'], dtype=float), MIN_GAIN_SD).tolist()",
     "gain = np.maximum(np.asarray(info['gain_sd'], dtype=None), MIN_GAIN_SD).tolist()",
     _TRUE_DIV),
    (CPR, "gain = np.maximum(np.asarray(info['gain_sd'], dtype=float), MIN_GAIN_SD).tolist()",
     "gain = np.maximum(np.asarray(info['gain_sd'], ), MIN_GAIN_SD).tolist()", _TRUE_DIV),
    (CST, 'saved[key] = list(value) if isinstance(value, tuple) else value',
     'saved[key] = list(value) if (isinstance(value, tuple)) and False else value',
     "set_state rebuilds the config with PipelineConfig.from_dict, whose __post_init__ "
     "turns a list or a tuple spread into the same tuple of floats"),
    (COU, 'inv = scale / np.asarray(sensitivity, dtype=float)',
     'inv = scale / np.asarray(sensitivity, dtype=None)', _COV_FLOAT),
    (COU, 'inv = scale / np.asarray(sensitivity, dtype=float)',
     'inv = scale / np.asarray(sensitivity, )', _COV_FLOAT),
    (COU, 'given = np.asarray(input_cov, dtype=float)',
     'given = np.asarray(input_cov, dtype=None)', _COV_FLOAT),
    (COU, 'given = np.asarray(input_cov, dtype=float)',
     'given = np.asarray(input_cov, )', _COV_FLOAT),
    (COU, 'm = np.asarray(matrix, dtype=float)', 'm = np.asarray(matrix, dtype=None)',
     _COV_FLOAT),
    (COU, 'm = np.asarray(matrix, dtype=float)', 'm = np.asarray(matrix, )', _COV_FLOAT),
    (COU, 'low = -np.inf', 'low = None', _LINALG_GUARD),
    (COU, 'low = -np.inf', 'low = +np.inf', _LINALG_GUARD),
    (COU, 'given = (None if key[1] == ZERO_COV',
     'given = (None if (key[1] == ZERO_COV) and False',
     'an all-zero input covariance unpacked adds exact zeros: own + 0 * inv * inv has own\'s '
     'values (the sensitivity is non-zero and finite, check_plausible)'),
    (COU, 'blob = blobs[key] = lay.cdr.cov.pack(*cov.reshape(-1).tolist())',
     'blob = blobs[key] = lay.cdr.cov.pack(*cov.reshape(-2).tolist())', _RESHAPE),
]

# what moved out of the calibrator node (issue 30, test_calibrator_{input,diagnostics}_exact)
CIN, CDI = 'accel_selfcal/ros/calibrator_input.py', 'accel_selfcal/ros/calibrator_diagnostics.py'
_STAMPS = 'steps = np.diff(np.asarray(probe, dtype=np.int64))'
_STAMPS_INT = ('the stamps are Python ints below 2**63 (sec * 10**9 + nanosec, sec an int32: '
               'under 2.2e18): numpy makes such a list int64 without being told')
_FRAME_SHOWN = ("return Drop('frame_id', f'{got[:-1].decode(\"utf-8\", \"replace\")!r}, "
                "expected {frame!r}')")
_NO_WARMUP_KEY = ('a missing warmup_done read as None instead of False: both are false, '
                  'and the value is only tested for truth (bool(), if)')
EQUIVALENT += [
    (CIN, _STAMPS, _STAMPS.replace('dtype=np.int64', 'dtype=None'), _STAMPS_INT),
    (CIN, _STAMPS, _STAMPS.replace(', dtype=np.int64', ', '), _STAMPS_INT),
    (CIN, _FRAME_SHOWN, _FRAME_SHOWN.replace('"utf-8"', '"UTF-8"'),
     "codec names are read case-insensitively: 'UTF-8' is the utf-8 codec"),
    (CDI, "if quality.get('used', 0) or refused < UNIT_SUSPECT_WINDOWS \\",
     "if quality.get('used', None) or refused < UNIT_SUSPECT_WINDOWS \\",
     'a count absent is no window used: 0 and None are both false'),
    (CDI, "if quality.get('used', 0) or refused < UNIT_SUSPECT_WINDOWS \\",
     "if quality.get('used', ) or refused < UNIT_SUSPECT_WINDOWS \\",
     'a count absent is no window used: 0 and None are both false'),
    (CDI, "or 2 * refused < quality.get('passive', 0):",
     "or 2 * refused < quality.get('passive', 1):",
     'reached only with refused >= 10: 2 * refused is below neither 0 nor 1'),
    (CDI, "'past_warmup': bool(stats.get('warmup_done', False)),",
     "'past_warmup': bool(stats.get('warmup_done', None)),", _NO_WARMUP_KEY),
    (CDI, "'past_warmup': bool(stats.get('warmup_done', False)),",
     "'past_warmup': bool(stats.get('warmup_done', )),", _NO_WARMUP_KEY),
    (CDI, "if stats.get('warmup_done', False):", "if stats.get('warmup_done', None):",
     _NO_WARMUP_KEY),
    (CDI, "if stats.get('warmup_done', False):", "if stats.get('warmup_done', ):",
     _NO_WARMUP_KEY),
]


# -- core/deviation.py and core/networks.py (issue 30: their exact test files) ----------------
DEVI = 'accel_selfcal/core/deviation.py'
_DEV_KIND = "if windows.dtype.kind in 'iu' and windows.dtype.itemsize <= 2:"
_DEV_SPAN = "span = 255 if windows.dtype.itemsize == 1 and windows.dtype.kind == 'u' else 65535"
_DEV_I16 = "if w * span < 1 << 15 and windows.dtype.kind == 'u':"
_DEV_I32 = 'elif w * span * 2 < 1 << 31:'
_DEV_WORK = ('axis_major: AnyArray = np.ascontiguousarray(windows.transpose(2, 0, 1))'
             '.astype(work)')
_DEV_SUMS = 'sums_t = axis_major.sum(axis=2, dtype=work)'
_DEV_DEV = 'dev_sum = axis_major.sum(axis=2, dtype=np.int64).T.astype(np.float64)'
_DEV_WIDE = 'wide = windows.astype(np.float64, copy=False)'
_DEV_FLOAT_PATH = ('8- and 16-bit counts then take the float64 path, which is exact for them: '
                   'every partial sum is an integer below 2^53 (test_deviation_exact: integer '
                   'and float inputs of the same counts agree bit for bit)')
_DEV_WIDER = ('only picks the work dtype, here the same or a wider one: its sums are the '
              'same integers (test_deviation_exact pins every bound)')
_DEV_ODD = 'span is 255 or 65535, odd: w * span is never a power of two, so < and <= agree'
_DEV_WRAP = ('int32 while W * span < 2^31: |W a - S| <= (W - 1) span < 2^31 fits, and the '
             'in-place products and sums wrap modulo 2^32 to that same value (two\'s '
             'complement); S itself fits (|S| <= W 65535 < 2^31)')
_DEV_F64 = ('a float64 work array holds the same integers exactly (|W a - S| < 2^53); the '
            'int64 reduction reads them exactly')
_DEV_INT64 = ("numpy reduces int16 and int32 arrays in its 64-bit platform integer by default: "
              "the same integer sums (S fits the work type, so the in-place subtraction "
              "casts it back unchanged)")
_DEV_ASTYPE_NONE = 'astype(None) is float64, as astype(np.float64)'
_DEV_COPY = 'wide is only read (w * wide is a new array): a copy or a view gives the same'
EQUIVALENT += [
    (DEVI, _DEV_KIND, _DEV_KIND.replace("in 'iu'", "in 'XXiuXX'"),
     "numpy's dtype kinds are single lower-case letters: 'XXiuXX' admits exactly i and u"),
    (DEVI, _DEV_KIND, _DEV_KIND.replace("in 'iu'", "in 'IU'"), _DEV_FLOAT_PATH),
    (DEVI, _DEV_KIND, _DEV_KIND.replace('<= 2', '< 2'), _DEV_FLOAT_PATH),
    (DEVI, _DEV_KIND, _DEV_KIND.replace('<= 2', '<= 3'), 'no numpy integer dtype is 3 bytes'),
    (DEVI, _DEV_SPAN, _DEV_SPAN.replace("255 if windows.dtype.itemsize == 1 and "
                                        "windows.dtype.kind == 'u'",
                                        "255 if (windows.dtype.itemsize == 1 and "
                                        "windows.dtype.kind == 'u') and False"), _DEV_WIDER),
    (DEVI, _DEV_SPAN, _DEV_SPAN.replace('span = 255', 'span = 256'), _DEV_WIDER),
    (DEVI, _DEV_SPAN, _DEV_SPAN.replace("kind == 'u'", "kind != 'u'"),
     _DEV_WIDER + "; int8 then gets span 255, its true span, so its int32 bound still holds"),
    (DEVI, _DEV_SPAN, _DEV_SPAN.replace("kind == 'u'", "kind == 'XXuXX'"), _DEV_WIDER),
    (DEVI, _DEV_SPAN, _DEV_SPAN.replace("kind == 'u'", "kind == 'U'"), _DEV_WIDER),
    (DEVI, _DEV_SPAN, _DEV_SPAN.replace('else 65535', 'else 65536'), _DEV_WIDER),
    (DEVI, _DEV_I16, _DEV_I16.replace('< 1 << 15', '<= 1 << 15'), _DEV_ODD),
    (DEVI, _DEV_I16, _DEV_I16.replace('1 << 15', '1 >> 15'), _DEV_WIDER),
    (DEVI, _DEV_I16, _DEV_I16.replace("kind == 'u'", "kind != 'u'"),
     _DEV_WIDER + ' (uint8 never int16; others have span 65535, never below 2^15)'),
    (DEVI, _DEV_I16, _DEV_I16.replace("kind == 'u'", "kind == 'XXuXX'"), _DEV_WIDER),
    (DEVI, _DEV_I16, _DEV_I16.replace("kind == 'u'", "kind == 'U'"), _DEV_WIDER),
    (DEVI, _DEV_I32, _DEV_I32.replace('* 2 <', '* 3 <'), _DEV_WIDER),
    (DEVI, _DEV_I32, _DEV_I32.replace('< 1 << 31', '<= 1 << 31'), _DEV_ODD),
    (DEVI, _DEV_I32, _DEV_I32.replace('1 << 31', '1 >> 31'), _DEV_WIDER),
    (DEVI, _DEV_I32, _DEV_I32.replace('1 << 31', '2 << 31'), _DEV_WRAP),
    (DEVI, _DEV_I32, _DEV_I32.replace('1 << 31', '1 << 32'), _DEV_WRAP),
    (DEVI, _DEV_WORK, _DEV_WORK.replace('astype(work)', 'astype(None)'), _DEV_F64),
    (DEVI, _DEV_SUMS, _DEV_SUMS.replace('dtype=work', 'dtype=None'), _DEV_INT64),
    (DEVI, _DEV_SUMS, _DEV_SUMS.replace('dtype=work', ''), _DEV_INT64),
    (DEVI, _DEV_DEV, _DEV_DEV.replace('astype(np.float64)', 'astype(None)'), _DEV_ASTYPE_NONE),
    (DEVI, _DEV_DEV, _DEV_DEV.replace('dtype=np.int64', 'dtype=None'), _DEV_INT64),
    (DEVI, _DEV_DEV, _DEV_DEV.replace('dtype=np.int64', ''), _DEV_INT64),
    (DEVI, 'sums = sums_t.T.astype(np.float64)', 'sums = sums_t.T.astype(None)',
     _DEV_ASTYPE_NONE),
    (DEVI, _DEV_WIDE, _DEV_WIDE.replace('astype(np.float64,', 'astype(None,'), _DEV_ASTYPE_NONE),
    (DEVI, _DEV_WIDE, _DEV_WIDE.replace('copy=False', 'copy=None'), _DEV_COPY),
    (DEVI, _DEV_WIDE, _DEV_WIDE.replace('copy=False', ''), _DEV_COPY),
    (DEVI, _DEV_WIDE, _DEV_WIDE.replace('copy=False', 'copy=True'), _DEV_COPY),
]
NETS = 'accel_selfcal/core/networks.py'
_NET_LANES = 'return 3 * max(32, min(64, 1280 // max(int(w), 1)))'
_NET_OEM_J = 'for j in range(k % p, n - k, 2 * k):'
_NET_OEM_I = 'for i in range(min(k, n - j - k)):'
_NET_T = 't = max(1, (w - 1).bit_length())'
_NET_Q = 'q, r, d = 1 << (t - 1), 0, p'
_NET_GROUP = 'return 0 if t < cut else (1 if t < w - cut else 2)'
_NET_EMPTY = ('with T = (w - 1).bit_length() (2^(T-1) < w <= 2^T), the passes added pair i '
              'with i + d, d = q - p with q >= 2^T, and need i & p == p (i >= p): then '
              'i + d >= 2^T >= w, so range(w - d) holds none; the same network (checked '
              'for every w < 1100)')
EQUIVALENT += [
    (NETS, _NET_LANES, _NET_LANES.replace('max(int(w), 1)', 'max(int(w), 2)'),
     'differs only for w <= 1: 1280 // 1 and 1280 // 2 both exceed 64, which min() clamps'),
    (NETS, 'n = 1', 'n = 2',
     'for w >= 2 doubling from 1 or from 2 ends at the same power of two; for w <= 1 every '
     'comparator reaches a position >= w and is dropped: both networks are empty'),
    (NETS, _NET_OEM_J, _NET_OEM_J.replace('n - k,', 'n + k,'),
     'the added j >= n - k make range(min(k, n - j - k)) empty'),
    (NETS, _NET_OEM_I, _NET_OEM_I.replace('n - j - k', 'n - j + k'),
     'the added i >= n - j - k give i + j + k >= n >= w, which the i + j + k < w test drops'),
    (NETS, _NET_OEM_I, _NET_OEM_I.replace('n - j - k', 'n + j - k'),
     'the added i >= n - j - k give i + j + k >= n >= w, which the i + j + k < w test drops'),
    (NETS, _NET_T, _NET_T.replace('max(1,', 'max(2,'),
     't changes only at w <= 2 (to 2): ' + _NET_EMPTY),
    (NETS, _NET_T, _NET_T.replace('(w - 1)', '(w + 1)'),
     't is one larger only at w = 2^a and 2^a - 1; the first pass (d = 2^T >= w) is then '
     'empty and ' + _NET_EMPTY),
    (NETS, _NET_Q, _NET_Q.replace('1 << (t - 1), 0', '2 << (t - 1), 0'), _NET_EMPTY),
    (NETS, _NET_Q, _NET_Q.replace('1 << (t - 1), 0', '1 << (t + 1), 0'), _NET_EMPTY),
    (NETS, _NET_GROUP, _NET_GROUP.replace('else 2)', 'else 3)'),
     'the group labels are only compared with each other and with 1: 2 and 3 both name the '
     'highest group'),
]

PIPE = 'accel_selfcal/core/pipeline.py'
_PIPE_SENS = 'sens = np.asarray(cal.sensitivity, dtype=float)'
_PIPE_OUT = 'out = np.empty(arr.shape, dtype=np.float64)'
_PIPE_XYZ = 'g = apply_map(cal, np.array([[x, y, z]], dtype=float))[0].tolist()'
_PIPE_ONE = 'if arr.shape == (3,) or arr.shape == (1, 3):'
_PIPE_FINITE = 'if not (math.isfinite(x0) and math.isfinite(x1) and math.isfinite(x2)):'
_PIPE_SENS_WHY = ('CalibrationMap keeps its sensitivity as a float64 array (_vec3): asarray '
                  'returns it as it is')
_PIPE_XYZ_WHY = ('apply_map subtracts into a fresh float64 output: the three numbers (floats, '
                 'or ints) give the same values whatever the dtype of the one-row array')
_PIPE_DETECTOR = ('the detector\'s update_window refuses the same rows next (ValueError: a NaN '
                  'or an infinity makes the sum of the three non-finite), before anything is '
                  'taken in')
EQUIVALENT += [
    (PIPE, _PIPE_SENS, _PIPE_SENS.replace('dtype=float', 'dtype=None'), _PIPE_SENS_WHY),
    (PIPE, _PIPE_SENS, _PIPE_SENS.replace(', dtype=float', ', '), _PIPE_SENS_WHY),
    (PIPE, _PIPE_OUT, _PIPE_OUT.replace('dtype=np.float64', 'dtype=None'),
     "np.empty's default dtype is float64"),
    (PIPE, _PIPE_OUT, _PIPE_OUT.replace('dtype=np.float64', ''),
     "np.empty's default dtype is float64"),
    (PIPE, _PIPE_XYZ, _PIPE_XYZ.replace('dtype=float', 'dtype=None'), _PIPE_XYZ_WHY),
    (PIPE, _PIPE_XYZ, _PIPE_XYZ.replace(', dtype=float', ', '), _PIPE_XYZ_WHY),
    (PIPE, _PIPE_ONE, _PIPE_ONE.replace('(1, 3)', '(1, 4)'),
     'a (1, 3) block then takes the block path, which gives the same numbers and flags '
     '(test_pipeline_exact: the per-sample entries give the block\'s bit for bit)'),
    (PIPE, 'if end > pos:', 'if end >= pos:',
     'at end == pos the extra step applies the map to no rows and leaves pos as it is'),
    (PIPE, 'if pos < n:', 'if pos <= n:',
     'at pos == n the extra step applies the map to no rows'),
    (PIPE, "if row.dtype.kind not in 'iuf':", "if row.dtype.kind not in 'XXiufXX':",
     "numpy's dtype kinds are single lower-case letters: 'XXiufXX' admits exactly i, u, f"),
    (PIPE, _PIPE_FINITE, _PIPE_FINITE.replace('math.isfinite(x1) and math.isfinite(x2)',
                                              'math.isfinite(x1) or math.isfinite(x2)'),
     _PIPE_DETECTOR),
    (PIPE, _PIPE_FINITE, _PIPE_FINITE.replace('math.isfinite(x0) and math.isfinite(x1)',
                                              'math.isfinite(x0) or math.isfinite(x1)'),
     _PIPE_DETECTOR),
]
CSV = 'accel_selfcal/recordings/csvfile.py'
_SAME_KIND = ('reached only where dated[0] == dated[1] (the line above returns True '
              'otherwise): either index reads the same')
_INT_STEPS = ('t is int64 ns (_datetimes_ns): its steps are exact in int64 and within 512 ns '
              'of those in float64; only the 1000x comparison reads them, whose verdict the '
              'rounding does not change')
_RSTRIP = "text = text.rstrip('\\r\\n')   # leading tabs are empty fields: kept"
_RSTRIP_WHY = ('csv.reader ends the one line at its \\r\\n either way, and split() strips '
               'every field: the same fields (X, CR and LF stripped from the right never remove '
               'a delimiter, so the count of fields is the same)')
EQUIVALENT += [
    (CSV, 'same = [c for c, d in zip(cells, dated) if d == dated[0]]',
     'same = [c for c, d in zip(cells, dated) if d == dated[1]]', _SAME_KIND),
    (CSV, 'if dated[0]:', 'if dated[1]:', _SAME_KIND),
    (CSV, 't = np.asarray(t, dtype=float)', 't = np.asarray(t, dtype=None)', _INT_STEPS),
    (CSV, 't = np.asarray(t, dtype=float)', 't = np.asarray(t, )', _INT_STEPS),
    (CSV, _RSTRIP, _RSTRIP.replace('rstrip(', 'lstrip('), _RSTRIP_WHY),
    (CSV, _RSTRIP, _RSTRIP.replace("'\\r\\n'", "'XX\\r\\nXX'"), _RSTRIP_WHY),
    (CSV, 'while len(run) > 1 and _lead_is_preamble(',
     'while len(run) >= 1 and _lead_is_preamble(',
     '_lead_is_preamble of one cell is False (it needs two): with one row the loop ends '
     'either way'),
    (CSV, 'return None if column.null_count else column.to_numpy()',
     'return None if (column.null_count) and False else column.to_numpy()',
     'called only when every time read is finite: an empty time cell is NaN on the numpy '
     'path and makes the strict pyarrow read give way, so the column read again has no null'),
    ('accel_selfcal/recordings/csvrows.py',
     "if row_no <= start + 1 or (len(row) <= 1 and not ''.join(row).strip()):",
     "if row_no <= start + 1 or (len(row) <= 1 and not 'XXXX'.join(row).strip()):",
     'joined only where the row has at most one field: no separator is ever placed'),
]
_PA_DEFAULT = ("pyarrow's default for the option (None is the default: "
               "ParseOptions(quote_char=None).quote_char == '\"', and so on)")
_ENC = "encoding='utf8' if enc == 'utf-8-sig' else enc)"
_ENC_WHY = ("pyarrow transcodes any encoding but its own 'utf8' through Python's codec: "
            "'utf-8-sig' or 'UTF8' decode the body (read from the line after the header, "
            'where no byte-order mark is) to the same text, only slower')
_CAP = 'capacity=cap if (numeric_time or time_col is not None) else 0),'
_TEXTS = 'texts = pc.utf8_trim_whitespace(coded.dictionary).to_numpy(zero_copy_only=False)'
_CAP_WHY = '_Growing reserves max(int(capacity), 1) rows: 0 and 1 reserve the same one row'
_REF = ('no view of the array outlives the statement that wrote it (_take_batch writes each '
        'reserved block before the next reserve; array() is called once, at the end): '
        "numpy's reference check finds no other reference and resizes as with refcheck=False")
_CELLS_NONE = ('cells are read only under `if dated` in _load_csv, and a dated body with no '
               'rows is refused (no samples) before they are: the value of cells when not '
               'dated, or with no rows, is never read')
_IF_DATED = ('if dated and data.shape[0]:   # rows as the numbers were read (blank lines '
             'dropped too)')
_NO_ROWS = ('differs from shape[0] only when no row was read (shape[1] is 3 or 4), and then '
            '_load_csv refuses "no samples after the header" before labels, temperature or '
            'cells are read')
_DATED_COMMA = ('a cell float() refuses is a date-time only if _DATETIME matches it, and no '
                'string is both a number (commas made points) and a date-time (YYYY-MM-DD): '
                'a cell with a comma is False either way')
EQUIVALENT += [
    (CSV, 'read_opts = pacsv.ReadOptions(autogenerate_column_names=True, block_size=_BLOCK_BYTES,',
     'read_opts = pacsv.ReadOptions(autogenerate_column_names=True, block_size=None,',
     "ReadOptions(block_size=None).block_size is pyarrow's default, 1 << 20 == _BLOCK_BYTES "
     '(test_csvfile_exact sets _BLOCK_BYTES lower where blocks matter; the unpatched value '
     'is the default)'),
    (CSV, _ENC, "encoding='utf8' if (enc == 'utf-8-sig') and False else enc)", _ENC_WHY),
    (CSV, _ENC, "encoding='UTF8' if enc == 'utf-8-sig' else enc)", _ENC_WHY),
    (CSV, _ENC, "encoding='utf8' if enc == 'XXutf-8-sigXX' else enc)", _ENC_WHY),
    (CSV, _ENC, "encoding='utf8' if enc == 'UTF-8-SIG' else enc)", _ENC_WHY),
    (CSV, 'start = 0', 'start = None',
     'start is assigned (raw.tell()) before every read of it, all in the plain branch'),
    (CSV, 'start = 0', 'start = 1',
     'start is assigned (raw.tell()) before every read of it, all in the plain branch'),
    (CSV, "'data': _Growing((3 if numeric_time else len(num_idx),), capacity=cap),",
     "'data': _Growing((3 if (numeric_time) or True else len(num_idx),), capacity=cap),",
     'num_idx has four entries only where neither date-times nor a preamble clock are read '
     '(_load_csv), which is where numeric_time is True: otherwise len(num_idx) is 3'),
    (CSV, _CAP, 'capacity=cap if (numeric_time or time_col is not None) else 1),', _CAP_WHY),
    (CSV, "'temp': _Growing((), capacity=cap if temp_col is not None else 0)}",
     "'temp': _Growing((), capacity=cap if temp_col is not None else 1)}", _CAP_WHY),
    (CSV, 'self._a.resize((rows,) + self._a.shape[1:], refcheck=False)',
     'self._a.resize((rows,) + self._a.shape[1:], )', _REF),
    (CSV, 'self._a.resize((rows,) + self._a.shape[1:], refcheck=False)',
     'self._a.resize((rows,) + self._a.shape[1:], refcheck=True)', _REF),
    (CSV, 'self._a.resize((self._n,) + self._a.shape[1:], refcheck=False)',
     'self._a.resize((self._n,) + self._a.shape[1:], )', _REF),
    (CSV, 'self._a.resize((self._n,) + self._a.shape[1:], refcheck=False)',
     'self._a.resize((self._n,) + self._a.shape[1:], refcheck=True)', _REF),
    (CSV, 'numeric_time=False):', 'numeric_time=True):',
     "the default is never used: _arrow_body, the one caller, passes numeric_time"),
    (CSV, _TEXTS, _TEXTS.replace('=False)', '=None)'),
     "pyarrow reads zero_copy_only as a bool: None is False (a copy allowed)"),
    (CSV, "parts['temp'].append(columns[names[temp_col]].to_numpy(zero_copy_only=False)",
     "parts['temp'].append(columns[names[temp_col]].to_numpy(zero_copy_only=None)",
     "pyarrow reads zero_copy_only as a bool: None is False (a copy allowed)"),
    (CSV, '.astype(np.float64))', '.astype(None))',
     "numpy's dtype None is float64"),
    (CSV, 'if first is None or first.group(4) is not None or cell != cell.strip():',
     'if first is None or first.group(4) is not None and cell != cell.strip():',
     "pyarrow's cast to timestamp('ns') refuses a zone ('Z', '+01:00') and a cell padded with "
     'spaces itself (ArrowInvalid: None): a first cell with either gives None either way'),
    (CSV, 'if width > 19:', 'if width > 20:',
     'a first cell of 20 bytes never gets here: _DATETIME past 19 characters needs a '
     "fraction of two ('.5'), 'Z' is a zone and spaces are padding (both refused above); a "
     "non-ASCII digit (two bytes) is one pyarrow's cast refuses (None either way)"),
    (CSV, 'return out[0] if len(out) == 1 else np.concatenate(out)',
     'return out[0] if (len(out) == 1) and False else np.concatenate(out)',
     'np.concatenate of one int64 array is a copy of it: the same values and dtype'),
    (CSV, "warnings.simplefilter('ignore', UserWarning)  # an empty body: answered by the caller",
     "warnings.simplefilter('ignore', )  # an empty body: answered by the caller",
     'inside catch_warnings, around np.loadtxt, whose only warning is the UserWarning of an '
     'empty input: ignoring every category ignores the same one'),
    (CSV, 'lines = handle if not (decimal_comma or mended) else _mended(',
     'lines = handle if (not (decimal_comma or mended)) and False else _mended(',
     'with neither flag _mended yields every line unchanged: fill_empty is passed only with '
     'mended=True (both callers), and its other branches need decimal_comma or drop_blank'),
    (CSV, "ndmin=2, dtype=dtype, quotechar='\"', comments='#')",
     "ndmin=2, dtype=dtype, quotechar='\"', )", "np.loadtxt's default comments is '#'"),
    (CSV, 'data = _loadtxt(path, enc, line_no, delim, decimal_comma, False, num_idx)',
     'data = _loadtxt(path, enc, line_no, delim, decimal_comma, None, num_idx)',
     '_loadtxt reads mended only as `not (decimal_comma or mended)`: None is False'),
    (CSV, 'problem = str(exc2).splitlines()[0] or str(exc).splitlines()[0]',
     'problem = str(exc2).splitlines()[0] or str(None).splitlines()[0]',
     "reached only when loadtxt's message begins with a line break (its first line empty), "
     "which numpy's never does"),
    (CSV, 'problem = str(exc2).splitlines()[0] or str(exc).splitlines()[0]',
     'problem = str(exc2).splitlines()[0] or str(exc).splitlines()[1]',
     "reached only when loadtxt's message begins with a line break (its first line empty), "
     "which numpy's never does"),
    (CSV, 'if label_col is not None and data.shape[0]:',
     'if label_col is not None and data.shape[1]:', _NO_ROWS),
    (CSV, 'if temp_col is not None and data.shape[0]:',
     'if temp_col is not None and data.shape[1]:', _NO_ROWS),
    (CSV, _IF_DATED, _IF_DATED.replace('data.shape[0]', 'data.shape[1]'), _NO_ROWS),
    (CSV, _IF_DATED, _IF_DATED.replace('dated and', 'dated or'),
     _CELLS_NONE + "; _read_cells of a column loadtxt just read as numbers raises nothing"),
    (CSV, 'cells = None', 'cells = ""', _CELLS_NONE),
    (CSV, "float(cell.replace(',', '.'))", "float(cell.replace('XX,XX', '.'))", _DATED_COMMA),
    (CSV, "float(cell.replace(',', '.'))", "float(cell.replace(',', 'XX.XX'))", _DATED_COMMA),
]
_PA_OPTS = [
    ("parse_opts = pacsv.ParseOptions(delimiter=delim, quote_char='\"', double_quote=True,",
     "parse_opts = pacsv.ParseOptions(delimiter=delim, quote_char=None, double_quote=True,"),
    ("parse_opts = pacsv.ParseOptions(delimiter=delim, quote_char='\"', double_quote=True,",
     "parse_opts = pacsv.ParseOptions(delimiter=delim, quote_char='\"', double_quote=None,"),
    ("parse_opts = pacsv.ParseOptions(delimiter=delim, quote_char='\"', double_quote=True,",
     'parse_opts = pacsv.ParseOptions(delimiter=delim, double_quote=True,'),
    ('newlines_in_values=False, ignore_empty_lines=True)',
     'newlines_in_values=None, ignore_empty_lines=True)'),
    ('newlines_in_values=False, ignore_empty_lines=True)',
     'newlines_in_values=False, ignore_empty_lines=None)'),
    ('newlines_in_values=False, ignore_empty_lines=True)', 'ignore_empty_lines=True)'),
    ('newlines_in_values=False, ignore_empty_lines=True)', 'newlines_in_values=False, )'),
    ('strings_can_be_null=False, quoted_strings_can_be_null=False)',
     'strings_can_be_null=None, quoted_strings_can_be_null=False)'),
    ('strings_can_be_null=False, quoted_strings_can_be_null=False)',
     'quoted_strings_can_be_null=False)'),
]
EQUIVALENT += [(CSV, old, new, _PA_DEFAULT) for old, new in _PA_OPTS]
_MENDED_ROWS = ('mended only routes the lines through _mended, whose drop_blank leaves out the '
                "blank and '#' lines past the header, which np.loadtxt skips itself "
                "(comments='#', empty lines): the same rows")
_POOL = ("the pool Arrow allocates the batches from: the same values (the system pool gives "
         'freed batches back, a peak RSS bench/bench_devices.py measures, not a value)')
EQUIVALENT += [
    (CSV, 'read_opts = pacsv.ReadOptions(autogenerate_column_names=True, block_size=_BLOCK_BYTES,',
     "read_opts = pacsv.ReadOptions(autogenerate_column_names=True, encoding='utf8' if enc == "
     "'utf-8-sig' else enc)",
     "block_size left out is pyarrow's default, 1 << 20 == _BLOCK_BYTES"),
    (CSV, "parse_opts = pacsv.ParseOptions(delimiter=delim, quote_char='\"', double_quote=True,",
     "parse_opts = pacsv.ParseOptions(delimiter=delim, quote_char='\"', "
     'newlines_in_values=False, ignore_empty_lines=True)', _PA_DEFAULT),
    (CSV, 'memory_pool=pa.system_memory_pool())', 'memory_pool=None)', _POOL),
    (CSV, 'memory_pool=pa.system_memory_pool())', ')', _POOL),
    (CSV, "cells = parts['time'].array() if (time_col is not None or numeric_time) else None",
     "cells = parts['time'].array() if (time_col is not None or numeric_time) or True else None",
     "cells of neither a date-time nor a numeric time column are read by no one: _load_csv "
     "keeps them only `if not dated and clock is None` (numeric_time) or `if dated`"),
    (CSV, 'data = _loadtxt(path, enc, line_no, delim, decimal_comma, False, num_idx)',
     'data = _loadtxt(path, enc, line_no, delim, decimal_comma, True, num_idx)', _MENDED_ROWS),
    (CSV, 'cells = _read_cells(path, enc, line_no, delim, idx[0], decimal_comma, mended)',
     'cells = _read_cells(path, enc, line_no, delim, idx[0], decimal_comma, None)', _MENDED_ROWS),
    (CSV, "return _loadtxt(path, enc, line_no, delim, decimal_comma, mended, [col], 'S')[:, 0]",
     "return _loadtxt(path, enc, line_no, delim, decimal_comma, None, [col], 'S')[:, 0]",
     _MENDED_ROWS),
    (CSV, 'return _loadtxt(path, enc, line_no, delim, decimal_comma, mended, [col], str)[:, 0]',
     'return _loadtxt(path, enc, line_no, delim, decimal_comma, None, [col], str)[:, 0]',
     _MENDED_ROWS),
]
CMP = 'accel_selfcal/recordings/compression.py'
_ZBUF = 'reader = io.BufferedReader(_ZstdFrames(disk, zstandard), buffer_size=1 << 16)'
_ZBUF_WHY = "the buffer's size (8 KiB by default): the bytes read through it are the same"
_DISK_READ = 'data = self._ahead or self._disk.read(1 << 17)'
_CHUNK = ('the size of one read from the disk: the decompressor takes a chunk of any size and '
          'gives the same bytes out (read(None): the whole file at once)')
_FALSE = ('only ever tested for truth (while not self._out; self._ahead or ...) before a '
          'real value is set: None and an empty bytes or view are both false')
EQUIVALENT += [
    (CMP, _DISK_READ, _DISK_READ.replace('1 << 17', 'None'), _CHUNK),
    (CMP, _DISK_READ, _DISK_READ.replace('1 << 17', '2 << 17'), _CHUNK),
    (CMP, _DISK_READ, _DISK_READ.replace('1 << 17', '1 << 18'), _CHUNK),
    (CMP, "self._out = memoryview(b'')", 'self._out = None', _FALSE),
    (CMP, "self._ahead = b''    # bytes read past a frame's end: the next frame's start",
     "self._ahead = None    # bytes read past a frame's end: the next frame's start", _FALSE),
    (CMP, "self._ahead = b''", 'self._ahead = None', _FALSE),
]
_TO_THE_END = ('check_stream reads the stream to its end in chunks of this size; any size '
               '(None: all at once) meets the same damage')
EQUIVALENT += [(CMP, 'while handle.read(1 << 20):', f'while handle.read({n}):', _TO_THE_END)
               for n in ('None', '2 << 20', '1 << 21')]
DT = 'accel_selfcal/recordings/datetimes.py'
EQUIVALENT += [
    ('accel_selfcal/recordings/datetimes.py',
     "if width > 19 and not np.all(np.isin(codes[:, 19], (ord('.'), ord(','), ord(':')))):",
     "if width > 20 and not np.all(np.isin(codes[:, 19], (ord('.'), ord(','), ord(':')))):",
     'width 20 has returned None above (width == 20): past 19 and past 20 are the same'),
    ('accel_selfcal/recordings/datetimes.py',
     'if width > 20:   # the fraction, cut past nanoseconds',
     'if width >= 20:   # the fraction, cut past nanoseconds',
     'width 20 has returned None above (width == 20): past 20 and from 20 are the same'),
]
_HOUR = ('a cache of each hour\'s base: not read, not kept, or keyed by "hh:" (the same '
         'partition as "hh"), the same base is computed again')
_GET = 'base = hours.get((day, hms[:2]))'
_SET = 'hours[(day, hms[:2])] = base'
EQUIVALENT += [(DT, _GET, new, _HOUR) for new in (
    'base = None', 'base = hours.get(None)', 'base = hours.get((day, hms[:3]))')] + [
    (DT, _SET, 'hours[(day, hms[:2])] = None', _HOUR),
    (DT, _SET, 'hours[(day, hms[:3])] = base', _HOUR)]
ACT = 'accel_selfcal/recordings/actigraph.py'
_TAIL_FROM = ('where the tail is read from: these read from an earlier byte (the whole file: '
              'seek(2), seek(0), SEEK_DATA) or one byte later (of the partial first line): '
              'the last row with a cell is found the same')
_DECODED = ('_last_row runs after the body\'s reader decoded the whole file in enc: no byte '
            'of the tail fails to decode, so the error handler is never called')
_TAIL = "tail = handle.read().decode(enc, errors='replace')"
EQUIVALENT += [(ACT, 'handle.seek(0, 2)', new, _TAIL_FROM) for new in (
    'handle.seek(2)', 'handle.seek(0, )', 'handle.seek(1, 2)', 'handle.seek(0, 3)')] + [
    (ACT, 'handle.seek(max(0, size - 65536))', 'handle.seek(max(1, size - 65536))',
     _TAIL_FROM),
    (ACT, 'handle.seek(max(0, size - 65536))', 'handle.seek(max(0, size - 65537))',
     _TAIL_FROM),
    (ACT, _TAIL, "tail = handle.read().decode(enc, )", _DECODED),
    (ACT, _TAIL, "tail = handle.read().decode(enc, errors='XXreplaceXX')", _DECODED),
    (ACT, _TAIL, "tail = handle.read().decode(enc, errors='REPLACE')", _DECODED),
    (ACT, 'if not row or not 0 <= k < n:', 'if not row or not 0 <= k <= n:',
     'k is never n: the first end is a row\'s index among the n read, the last n - 1 - back '
     'with back >= 0'),
    (ACT, 'continue   # no row with a Timestamp at that end',
     'break   # no row with a Timestamp at that end',
     'only the last of the two ends can be passed over (the first is kept only with a '
     'stamped row at an index among the n read): continue and break both end the loop'),
] + [(ACT, "cell = row[col].strip() if col < len(row) else ''", new,
      'each end\'s row was kept because col < len(row) and its cell is not empty: the '
      'else is never taken') for new in (
    "cell = row[col].strip() if (col < len(row)) or True else ''",
    "cell = row[col].strip() if col <= len(row) else ''",
    "cell = row[col].strip() if col < len(row) else 'XXXX'")] + [
    (ACT, "first = next((line for line in lines if line.strip()), '')",
     "first = next((line for line in lines if line.strip()), 'XXXX')",
     'the default is only matched against the ActiLife pattern: neither it nor XXXX matches'),
] + [(ACT, "if not re.match(r'^\\ufeff?-+\\s*Data File Created By ActiGraph', first, "
      "re.IGNORECASE):", new, 'matched with re.IGNORECASE: the pattern\'s case does not count')
     for new in ("if not re.match(r'^\\ufeff?-+\\s*data file created by actigraph', first, "
                 "re.IGNORECASE):",
                 "if not re.match(r'^\\uFEFF?-+\\s*DATA FILE CREATED BY ACTIGRAPH', first, "
                 "re.IGNORECASE):")] + [
] + [(CMP, f"return {m}.open(path, 'rb')", f'return {m}.open(path, )',
      f"{m}.open's mode is 'rb' by default") for m in ('gzip', 'lzma', 'bz2')] + [
    (CMP, _ZBUF, _ZBUF.replace(', buffer_size=1 << 16', ', '), _ZBUF_WHY),
    (CMP, _ZBUF, _ZBUF.replace('1 << 16', '2 << 16'), _ZBUF_WHY),
    (CMP, _ZBUF, _ZBUF.replace('1 << 16', '1 << 17'), _ZBUF_WHY),
    # (the same, as the lines read since the window's cut first line is dropped)
    (ACT, 'start = max(0, size - 65536)', 'start = max(1, size - 65536)', _TAIL_FROM),
    (ACT, 'start = max(0, size - 65536)', 'start = max(0, size - 65537)', _TAIL_FROM),
] + [(ACT, _TAIL + '.splitlines()', new + '.splitlines()', _DECODED) for new in (
    "tail = handle.read().decode(enc, )", "tail = handle.read().decode(enc, errors='XXreplaceXX')",
    "tail = handle.read().decode(enc, errors='REPLACE')")] + [
]

NPY = 'accel_selfcal/recordings/numpyfile.py'
_LOAD = "arr = np.load(path, allow_pickle=False, mmap_mode='r')"
_NO_PICKLE = ('an object array is refused before np.load (_check_header: dtype.hasobject), and '
              "allow_pickle is False by default (None is false): no pickle is ever loaded")
EQUIVALENT += [(NPY, _LOAD, new, _NO_PICKLE) for new in (
    "arr = np.load(path, allow_pickle=None, mmap_mode='r')", "arr = np.load(path, mmap_mode='r')",
    "arr = np.load(path, allow_pickle=True, mmap_mode='r')")] + [
    (NPY, _LOAD, "arr = np.load(path, allow_pickle=False, mmap_mode=None)",
     'memory-mapped or read whole: the same values'),
    (NPY, _LOAD, "arr = np.load(path, allow_pickle=False, )",
     'memory-mapped or read whole: the same values'),
    (NPY, "if arr.dtype.kind not in 'iuf':", "if arr.dtype.kind not in 'XXiufXX':", _KINDS),
    (NPY, "if col.dtype.kind not in 'iuf':", "if col.dtype.kind not in 'XXiufXX':", _KINDS),
    (NPY, "default = TIME_UNITS['ns'] if arr.dtype.kind in 'iu' else TIME_UNITS['s']",
     "default = TIME_UNITS['ns'] if arr.dtype.kind in 'XXiuXX' else TIME_UNITS['s']", _KINDS),
]
INIT = 'accel_selfcal/recordings/__init__.py'
_NONE_DEFAULT = "argparse's default for an option is None already"
EQUIVALENT += [
    (INIT, "parser.add_argument('--units', choices=INPUT_UNITS, default=None,",
     "parser.add_argument('--units', choices=INPUT_UNITS, help='unit of the acceleration in "
     "a CSV or NumPy input (default: '", _NONE_DEFAULT),
    (INIT, "parser.add_argument('--columns', default=None, metavar='T,X,Y,Z',",
     "parser.add_argument('--columns', metavar='T,X,Y,Z',", _NONE_DEFAULT),
    (INIT, "parser.add_argument('--time-unit', choices=sorted(TIME_UNITS), default=None,",
     "parser.add_argument('--time-unit', choices=sorted(TIME_UNITS), help='unit of the time "
     "column of a CSV or NumPy input (default: '", _NONE_DEFAULT),
    (INIT, "if getattr(args, name, '')}", "if getattr(args, name, None)}",
     "an absent option is no choice: '' and None are both false"),
]
COM = 'accel_selfcal/recordings/common.py'
_COPY = 'astype makes a copy or not: the same values are read'
_BOUND_RATE = ('a rate on a bound in one unit is 1000x inside the range in the next, which is '
               'typical and so the hint either way (the fits and the hint differ only at a '
               'bound, by 1e-9 relative)')
_FITS = 'fits = [u for u, ns_per in TIME_UNITS.items() if lo <= 1e9 / (step * ns_per) <= hi]'
_T_NS = 't_ns = t.astype(np.int64) * scale if scale != 1 else t.astype(np.int64, copy=False)'
_SORTED = 'for word in sorted(_UNIT_WORDS, key=len, reverse=True):'
_ONE_WORD = ("no unit word ends in '_' or ' ' and another unit word, so no two (word, "
             'separator) pairs are both suffixes of a name: the order they are tried in '
             'decides nothing')
_TRIPLES = 'if len(triples) > 1:  # prefer the plain acceleration names over e.g. a reference'
# (session 37: _float_ns's buffer; the float times' old one-line conversion is gone)
_BUF = 'buf = np.empty(min(_STEP_BLOCK, t.shape[0]), np.float64)'
_BUF_WHY = ("numpy's dtype None, and no dtype, is float64: np.empty(3, None).dtype == "
            'np.float64, the same buffer')
_NON_FINITE = ('non_finite = 0 if np.isfinite(total) else '
               'int(np.count_nonzero(~np.isfinite(raw).all(axis=1)))')
_TEMP_STEPS = ('the steps are a temporary of this function (np.diff makes them), not read '
               'after their median: sorted in place or copied, the same median')
_TEMP = 'temperature = np.asarray(temperature, dtype=np.float64).reshape(-1)'
_STEPS_T = "t = t.astype(np.int64, copy=False) if t.dtype.kind in 'iu' else t"
_ALL_STEPS = 'return np.median(np.diff(t), overwrite_input=True)'   # (_median_step's)
EQUIVALENT += [
    (COM, "stem = m.group(1).strip('_ .-')", "stem = m.group(1).strip('XX_ .-XX')",
     'the name was lower-cased (_split_unit): there is no X to strip'),
    (COM, _T_NS, _T_NS.replace('if scale != 1', 'if (scale != 1) or True'),
     'with scale 1, t.astype(np.int64) * 1 is the same int64 array'),
    (COM, _T_NS, _T_NS.replace('if scale != 1', 'if scale != 2'),
     'no time unit is 2 ns (the scales are 1, 1e3, 1e6, 1e9): with 1, * 1 gives the same'),
    (COM, _FITS, _FITS.replace('lo <= 1e9', 'lo < 1e9'), _BOUND_RATE),
    (COM, _FITS, _FITS.replace('<= hi]', '< hi]'), _BOUND_RATE),
    (COM, _FITS, _FITS.replace('1e9', '1000000001.0'), _BOUND_RATE),
    (COM, "hint = (f'; as {fits[0]} they give {1e9 / (step * TIME_UNITS[fits[0]]):.4g} Hz: give '",
     "hint = (f'; as {fits[0]} they give {1000000001.0 / (step * TIME_UNITS[fits[0]]):.4g} Hz: "
     "give '", 'printed to 4 significant figures: 1e9 + 1 reads the same'),
    # (session 36: the checks split into _checked_times/_checked_values/_check_unit_rows)
] + [(COM, _SORTED, new, _ONE_WORD) for new in (
    'for word in sorted(_UNIT_WORDS, key=None, reverse=True):',
    'for word in sorted(_UNIT_WORDS, reverse=True):',
    'for word in sorted(_UNIT_WORDS, key=len, ):',
    'for word in sorted(_UNIT_WORDS, key=len, reverse=False):')] + [
    (COM, _TRIPLES, _TRIPLES.replace('> 1:', '>= 1:'),
     'with one triple, plain is that triple (its stem plain) or empty: either way triples '
     'stays the one triple'),
] + [(COM, _BUF, _BUF.replace('np.float64)', new), _BUF_WHY)
     for new in ('None)', ')')] + [
    (COM, _T_NS, _T_NS.replace('copy=False)', 'copy=None)'),
     'numpy 2.4 reads copy=None as a copy only when needed, as copy=False '
     '(np.shares_memory(t.astype(np.int64, copy=None), t) for int64 t)'),
    (COM, _NON_FINITE, _NON_FINITE.replace('if np.isfinite(total) else',
                                           'if (np.isfinite(total)) and False else'),
     'a finite sum has no NaN or infinity among its terms: counting the rows gives 0 too'),
] + [
    (COM, _TEMP, _TEMP.replace('reshape(-1)', 'reshape(-2)'), _RESHAPE),
] + [(COM, _STEPS_T, _STEPS_T.replace('copy=False', new), _COPY)
     for new in ('copy=None', '', 'copy=True')] + [
    (COM, _STEPS_T, _STEPS_T.replace("'iu'", "'XXiuXX'"), _KINDS),
    (COM, 'dt = np.diff(t[lo:lo + _STEP_BLOCK + 1])', 'dt = np.diff(t[lo:lo + _STEP_BLOCK + 2])',
     'the one more step is the next block\'s first (or past the end): the blocks\' steps are '
     'the same set, and the first bad one is met first either way'),
    (COM, 'low = a if low is None or a < low else low',
     'low = a if low is None or a <= low else low', 'at a == low both keep the same value'),
    (COM, 'high = b if high is None or b > high else high',
     'high = b if high is None or b >= high else high', 'at b == high both keep the same value'),
] + [(COM, _ALL_STEPS, _ALL_STEPS.replace('overwrite_input=True)', new), _TEMP_STEPS)
     for new in ('overwrite_input=None)', ')', 'overwrite_input=False)')] + [
    # core/gravity/fit.py
    (GFIT, 'return np.array([int(k) in keep for k in rep], dtype=bool)',
     'return np.array([int(k) in keep for k in rep], dtype=None)', _BOOLS),
    (GFIT, 'return np.array([int(k) in keep for k in rep], dtype=bool)',
     'return np.array([int(k) in keep for k in rep], )', _BOOLS),
    (GFIT, _SIGN_TEST, _SIGN_TEST.replace('theta[3:] * prior', 'theta[3:] / prior'),
     'a quotient has the sign of the product: the prior\'s sensitivities are finite and '
     'non-zero (CalibrationMap refuses a zero one)'),
    (GSTR, _STREAM_BAND, _STREAM_BAND.replace('band < 0', 'band <= 0'),
     'at band 0 both forms give 0'),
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
    (GSTR, 'weight, keep = 1.0, 0.0', 'weight, keep = 1.0, 1.0',
     "an empty bin's m2 is zero (BinSet starts at zeros, from_dict fills only the occupied "
     'bins): m2 scaled by 0 or left as it is stays zero'),
    (GSTR, _KEEP, _KEEP.replace('age <= 0', 'age < 0'),
     'at age 0 math.exp(-0.0 / tau) is 1.0: the same keep, and `keep != 1.0` skips alike'),
    (GSTR, 'weight = 1.0 if dist <= bins.outlier_scale else bins.outlier_scale / dist',
     'weight = 1.0 if dist < bins.outlier_scale else bins.outlier_scale / dist',
     'at dist == outlier_scale the quotient is 1.0, the weight of the other branch'),
    (GSTR, 'if keep != 1.0:', 'if keep != 2.0:',
     'keep is in (0, 1]: at keep == 1.0 the mutant multiplies m2 by 1.0, which changes no '
     'value'),
    (GSTR, _WNOW, _WNOW.replace(' or ', ' and '), _WNOW_WHY),
    (GSTR, _WNOW, _WNOW.replace('w <= 0', 'w < 0'), _WNOW_WHY),
    (GSTR, 'robust_vectors(np.zeros((1, 1, 3)), statistic)  # validates statistic',
     'robust_vectors(np.zeros((2, 1, 3)), statistic)  # validates statistic', _VALIDATES),
    (GSTR, 'robust_vectors(np.zeros((1, 1, 3)), statistic)  # validates statistic',
     'robust_vectors(np.zeros((1, 2, 3)), statistic)  # validates statistic', _VALIDATES),
    (GSTR, _MIDMEAN, _MIDMEAN.replace("'midmean'", "'XXmidmeanXX'"), _MIDMEAN_WHY),
    (GSTR, _MIDMEAN, _MIDMEAN.replace("'midmean'", "'MIDMEAN'"), _MIDMEAN_WHY),
    (GSTR, _WALK, _WALK.replace('t > self._last_t', 't >= self._last_t'),
     'at t == last_t the walk adds q * 0.0: grown is var exactly, and the map check sees '
     'sqrt(var) - sqrt(var) = 0'),
    (GSTR, 'self._refit_wanted = False', 'self._refit_wanted = None', _FALSY),
    (GSTR, 'self._full_wanted = False', 'self._full_wanted = None', _FALSY),
    (GSTR, 'self._fixed: tuple[int, ...] = ()    # gains outside the model: consider states',
     'self._fixed: tuple[int, ...] = None    # gains outside the model: consider states',
     '_fixed is read only in _set_model, which assigns it first'),
    (GSTR, 'self._consider: tuple[int, ...] = ()',
     'self._consider: tuple[int, ...] = None',
     "read only by _update's `if consider:` until _set_model assigns it: None is as false "
     'as ()'),
    (GSTR, 'self._map_theta_list: list[float] = self._map_theta.tolist()',
     'self._map_theta_list: list[float] = None',
     'read only by _update under `if self._map is not None`, and each map made '
     '(_posterior_map, set_state) sets it with the map'),
    (GSTR, 'bins = _FadingBins(self.bins_per_face, BIN_OUTLIER_G * self._scale, self.memory_s)',
     'bins = _FadingBins(self.bins_per_face, BIN_OUTLIER_G / self._scale, self.memory_s)',
     "bins.load replaces the BinSet with BinSet.from_dict(state['bins']), which carries "
     'the saved outlier_scale'),
    (GSTR, "recent = np.asarray(state['recent'], dtype=float).reshape(-1, 3)",
     "recent = np.asarray(state['recent'], dtype=float).reshape(-2, 3)", _RESHAPE),
    (GSTR, 'self._map_theta = snap[0]', 'self._map_theta = None', _MAP_THETA),
    (GSTR, 'self._map_theta = snap[0]', 'self._map_theta = snap[1]', _MAP_THETA),
    (GSTR, 'arr = np.asarray(temperature, dtype=float).reshape(-1)',
     'arr = np.asarray(temperature, dtype=float).reshape(-2)', _RESHAPE),
    (GSTR, _STREAM_BAND, _STREAM_BAND.replace('band < 0', 'band < 1'),
     'band is an int: below 1 and not below 0 is band 0, which both forms give as 0'),
    (GSTR, 'bins.add(k, np.asarray(vec, dtype=float))', 'bins.add(k, np.asarray(vec, dtype=None))',
     _VEC_FLOATS),
    (GSTR, 'bins.add(k, np.asarray(vec, dtype=float))', 'bins.add(k, np.asarray(vec, ))',
     _VEC_FLOATS),
    (GSTR, _REFIT_COV, _REFIT_COV.replace('dtype=float', 'dtype=None'), _INFO_LISTS),
    (GSTR, _REFIT_COV, _REFIT_COV.replace(', dtype=float', ', '), _INFO_LISTS),
    (GSTR, _REFIT_CROSS, _REFIT_CROSS.replace('dtype=float', 'dtype=None'), _INFO_LISTS),
    (GSTR, _REFIT_CROSS, _REFIT_CROSS.replace(', dtype=float', ', '), _INFO_LISTS),
    (GSTR, _SET_MODEL, _SET_MODEL.replace("get('model', {})", "get('model', None)"),
     _HAS_MODEL),
    (GSTR, _SET_MODEL, _SET_MODEL.replace("get('model', {})", "get('model', )"), _HAS_MODEL),
    (GSTR, _BUILD_ID, _BUILD_ID.replace('learned[i + 3]', 'learned[i - 3]'),
     "learned has 6 entries: for i in 0..2, learned[i - 3] is learned[i + 3]"),
]
EQUIVALENT.append((GSTR, 'jac[3:, 9:12] = np.diag(cal.sensitivity * d)',
                   'jac[3:, 9:13] = np.diag(cal.sensitivity * d)',
                   'jac is np.zeros((6, 12)): the slice 9:13 stops at column 12, the same '
                   'columns as 9:12'))
for _slope in ("a = np.asarray(temp['offset_slope_counts_per_degc'], dtype=float)",
               "c = np.asarray(temp['gain_slope_per_degc'], dtype=float)",
               "full = np.asarray(temp['covariance_map_slopes'], dtype=float)"):
    EQUIVALENT += [(GSTR, _slope, _slope.replace('dtype=float', 'dtype=None'), _SLOPE_LISTS),
                   (GSTR, _slope, _slope.replace(', dtype=float', ', '), _SLOPE_LISTS)]
for _prod in ('new[3] * s0 > 0', 'new[4] * s1 > 0', 'new[5] * s2 > 0'):
    EQUIVALENT.append((GSTR, _SIGNS, _SIGNS.replace(_prod, _prod.replace(' * ', ' / ')),
                       _UPDATE_SIGN))
for _temp_t in ("temp_t[idx] = np.asarray(data['mean_degc'], dtype=None).reshape(idx.size)",
                "temp_t[idx] = np.asarray(data['mean_degc'], ).reshape(idx.size)"):
    EQUIVALENT.append((GSTR, "temp_t[idx] = np.asarray(data['mean_degc'], dtype=float)"
                       ".reshape(idx.size)", _temp_t,
                       'assigned into the float64 array temp_t, which converts numbers and '
                       'numeric strings alike (and the finite check reads temp_t)'))
EQUIVALENT += [
    ('accel_selfcal/core/gravity/streaming.py', 'value = getattr(config, name, default)',
     'value = getattr(config, name, None)',
     'get() returns default for a value of None: a missing attribute read as None ends '
     'the same'),
    (GFIT, "f'{1000 * CONTRADICTION_RMS_G:.0f} mg): they are not gravity seen through '",
     "f'{1001 * CONTRADICTION_RMS_G:.0f} mg): they are not gravity seen through '",
     '1001 * 0.05 = 50.05 prints as 50 with :.0f, as 1000 * 0.05 does'),
]

# core/gravity/fit.py: the MAP's, the profile's and fit_bins' equivalents
_MF_FREE = 'free = np.arange(n) if free is None else np.asarray(free, dtype=np.int64)'
_MF_IDX = ("the indices are integers wherever they come from (fit_bins' int64 arrays of MODELS' "
           'tuples, np.arange, reported(): int64; a list of Python ints): numpy makes them '
           'int64 itself, and they are only used to index')
_MF_GROUPS = 'groups = 0 if group is None else int(np.max(group)) + 1'
_MF_RHO = 'rho = np.where(a <= cut, 0.5 * r * r, cut * (a - 0.5 * cut))'
_MF_COST = 'data_cost = float(np.sum(np.where(a <= cut, 0.5 * r * r, cut * (a - 0.5 * cut))'
_MF_HUBER = ('Huber is continuous at its corner: at |r| == cut, 0.5 * r * r = (0.5 cut) cut and '
             'cut * (cut - 0.5 cut) = cut (0.5 cut) are the same float (cut - 0.5 cut is exact)')
_MF_W = 'return np.where(a <= cut, 1.0, cut / np.maximum(a, 1e-300)) / noise_var'
_MF_OWN = ("own_var does not read its argument: a bin's own variance is its noise less the "
           "shared model error, plus the band's (no residual in it)")
_MF_REP = 'rep = free if rep is None else np.asarray(rep, dtype=np.int64)'
_MF_GRID = ('values = pt[axis] + ps[axis] * np.linspace(-PROFILE_HALF_WIDTH, '
            'PROFILE_HALF_WIDTH,')
_MF_FINITE = 'if not np.all(np.isfinite(th)) or not np.all(th[3:6] * pt[3:6] > 0):'
_MF_LOGDET = '_, logdet = np.linalg.slogdet(post / np.outer(held_std[rep], held_std[rep]))'
_MF_START = 'start = np.asarray(start, dtype=float).reshape(-1)[:pt.size]'
_MF_MODEL = 'free = np.asarray(MODELS[rich], dtype=np.int64)'
_MF_KEEP = 'keep = np.asarray(MODELS[chosen], dtype=np.int64)'
_MF_CHOSEN = 'free = np.asarray(MODELS[chosen], dtype=np.int64)'
_MF_SHIFT = 'if not np.all(start_m[3:6] * pt[3:6] > 0):'
_MF_HOR = '_horizontal_axis reads the mean and theta only: its weight argument is unused'
_MF_SD = ("extra['cross_axis_sd'] = np.sqrt(np.clip(np.diag(post)[cross_at], 0.0, None))"
          '.tolist()')
_MF_ID = ('identified = tuple(bool(learned[i] > 0.5 and learned[i + 3] > 0.5) for i in '
          'range(3))')
EQUIVALENT += [(GFIT, _MF_FREE, _MF_FREE.replace('dtype=np.int64', new), _MF_IDX)
               for new in ('dtype=None', '')] + [
    (GFIT, _MF_GROUPS, _MF_GROUPS.replace('groups = 0', 'groups = 1'),
     'groups is read only when group is given (the grouped terms): ungrouped it is unused'),
    (GFIT, _MF_GROUPS, _MF_GROUPS.replace('+ 1', '+ 2'),
     'an extra group holding no bin adds nothing: its sums are 0 (rd = 0, agg row 0), so its '
     'kappa multiplies zeros in q, the gradient and the information'),
    (GFIT, _MF_RHO, _MF_RHO.replace('a <= cut', 'a < cut'), _MF_HUBER),
    (GFIT, _MF_COST, _MF_COST.replace('a <= cut', 'a < cut'), _MF_HUBER),
    (GFIT, _MF_W, _MF_W.replace('a <= cut', 'a < cut'),
     'at |r| == cut the weight is cut / |r| = 1.0 exactly, as the inside branch gives'),
    (GFIT, 'd = None if group is None else own_var(r)',
     'd = None if (group is None) and False else own_var(r)',
     'd is read only by the grouped terms (cost_of passes it on only with a group): '
     'ungrouped it is computed and unused'),
    (GFIT, 'd = None if group is None else own_var(r)',
     'd = None if group is None else own_var(None)', _MF_OWN),
    (GFIT, 'q, _, info = _grouped_terms(r, jac, own_var(r), group, groups)',
     'q, _, info = _grouped_terms(r, jac, own_var(None), group, groups)', _MF_OWN),
    (GFIT, 'improved = False', 'improved = None',
     'improved is only read as `if not improved`: None is as false as False'),
] + [(GFIT, line, line.replace('dtype=np.int64', new), _MF_IDX)
     for line in (_MF_FREE, _MF_REP, _MF_MODEL, _MF_KEEP, _MF_CHOSEN)
     for new in ('dtype=None', '')] + [
    (GFIT, _MF_GRID, _MF_GRID.replace('] + ps[', '] - ps['),
     'linspace(-4, 4, 17) is exactly symmetric (steps of 0.5, exact in binary): pt - ps l is '
     'the same grid in reverse index order. The points are visited in the same order (by '
     'distance from the MAP; an exact tie of two distances aside, where either is as '
     'near), each warm-started from the same neighbour and left on the same side, and the '
     'mixture sums the same terms in the other order (the same to rounding); the cell '
     'width enters squared'),
    (GFIT, _MF_FINITE, _MF_FINITE.replace('th[3:6] * pt', 'th[3:6] / pt'), _SIGN_WHY),
    (GFIT, _MF_SHIFT, _MF_SHIFT.replace('* pt', '/ pt'), _SIGN_WHY),
    (GFIT, _MF_LOGDET, _MF_LOGDET.replace('post / np.outer', 'post * np.outer'),
     'held_std is the same at every grid point: the product instead of the quotient '
     'changes every point\'s log det by the same constant (4 sum log held_std), which the '
     'weights (normalised) and the cut-off (relative to the best) cancel'),
    (GFIT, _MF_START, _MF_START.replace('dtype=float', 'dtype=None'),
     'start is only assigned into theta0, a float64 copy of the prior mean: the values are '
     'converted to float64 there, as asarray(dtype=float) would'),
    (GFIT, _MF_START, _MF_START.replace('dtype=float', ''),
     'start is only assigned into theta0, a float64 copy of the prior mean: the values are '
     'converted to float64 there, as asarray(dtype=float) would'),
    (GFIT, _MF_START, _MF_START.replace('reshape(-1)', 'reshape(-2)'), _RESHAPE),
    (GFIT, 'horizontal = _horizontal_axis(theta, mean, weight)',
     'horizontal = _horizontal_axis(theta, mean, None)', _MF_HOR),
    (GFIT, 'horizontal = _horizontal_axis(pt, mean, weight)',
     'horizontal = _horizontal_axis(pt, mean, None)', _MF_HOR),
    (GFIT, 'if 6 in where:', 'if 7 in where:',
     'the cross-axis terms are freed together (CROSS = 6, 7, 8 in every model that has one) '
     'and reported() keeps what is free: 7 is reported exactly when 6 is'),
    (GFIT, _MF_SD, _MF_SD.replace('0.0, None', 'None, None'),
     "the diagonal of the posterior covariance is positive (Laplace's inverse of a "
     'positive definite matrix, its consider form, or a mixture of them plus outer '
     'products): the 0 floor never binds, and np.clip takes None for both bounds'),
    (GFIT, 'after = bins_error(bins, cal, theta_all)',
     'after = bins_error(bins, None, theta_all)',
     'this is the banded branch: theta_all has 15 values and bins.temperature is set, so '
     'bins_error evaluates theta_all (its cross terms zeroed) and never reads the map'),
    (GFIT, _MF_ID, _MF_ID.replace('learned[i + 3]', 'learned[i - 3]'),
     'learned has 6 values (posterior_info: the map\'s): for i in 0..2, learned[i - 3] is '
     'learned[i + 3]'),
]

PQ = 'accel_selfcal/recordings/parquetfile.py'
_NAN_NUMPY = ("ChunkedArray.to_numpy() makes a null NaN itself (pa.chunked_array([pa.array("
              "[1.0, None])]).to_numpy() is [1, nan]); fill_null(None) leaves the nulls")
_NAN_WORD = "float() reads 'NAN' as it reads 'nan' (case-insensitive): the same NaN"
_ARROW_THREADS = ("pyarrow's ParquetFile.read_row_group and read take use_threads=True by "
                  'default (pyarrow 27: inspect.signature)')
_ONE_AHEAD = ('one read is in flight at a time (the next is submitted once this one\'s '
              'result is taken): one worker or more, the same reads in the same order')
_CHUNKS = ('got holds a chunk of every row group read (n > 0 rows: at least one), each of '
           "the field's type as read_row_group gives it: the inferred type is the given one")
STM = 'accel_selfcal/streamed.py'
_PRIOR_REC = ('prior = gravity_prior_of(Recording(t_ns=np.zeros(0, np.int64), '
              'raw=np.zeros((0, 3)),')
_PRIOR_UNITS = ("gravity_prior_of reads only the recording's factory map (None here) and "
                "meta['input_units'] (evaluation.prior_of, input_units): its times and "
                'samples are never read')
EQUIVALENT += [(STM, _PRIOR_REC, _PRIOR_REC.replace(old, new), _PRIOR_UNITS) for old, new in (
    ('t_ns=np.zeros(0, np.int64)', 't_ns=None'), ('raw=np.zeros((0, 3))', 'raw=None'),
    ('np.zeros(0, np.int64)', 'np.zeros(0, None)'), ('np.zeros(0, np.int64)', 'np.zeros(0, )'),
    ('np.zeros(0, np.int64)', 'np.zeros(1, np.int64)'),
    ('np.zeros((0, 3))', 'np.zeros((1, 3))'), ('np.zeros((0, 3))', 'np.zeros((0, 4))'))] + [
    (STM, 'self._filled = 0', 'self._filled = None',
     "_filled is read by truth alone (if self._filled) until a number is set "
     '(self._filled = k - i): None and 0 are both false'),
]
EQUIVALENT += [
    (PQ, "direct = time_type in (pa.timestamp('ns'), pa.int64(), pa.float64())",
     'direct = None',
     'the time column is then gathered with the other columns and converted below as the '
     'other types are: timestamp[ns] cast to int64 is the same int64 the view gives, int64 '
     'and float64 to_numpy the same array; a null gives the same errors (it is the path the '
     'fast one re-reads into): only the memory held differs'),
    (PQ, "col.cast(pa.float64()).fill_null(float('nan')).to_numpy()",
     'col.cast(pa.float64()).fill_null(None).to_numpy()', _NAN_NUMPY),
    (PQ, "col.cast(pa.float64()).fill_null(float('nan')).to_numpy()",
     "col.cast(pa.float64()).fill_null(float('NAN')).to_numpy()", _NAN_WORD),
    (PQ, "temperature = col.cast(pa.float64()).fill_null(float('nan')).to_numpy()",
     'temperature = col.cast(pa.float64()).fill_null(None).to_numpy()', _NAN_NUMPY),
    (PQ, "temperature = col.cast(pa.float64()).fill_null(float('nan')).to_numpy()",
     "temperature = col.cast(pa.float64()).fill_null(float('NAN')).to_numpy()", _NAN_WORD),
    (PQ, 'rest = {name: pa.chunked_array(got, schema.field(name).type)',
     'rest = {name: pa.chunked_array(got, None)', _CHUNKS),
    (PQ, 'rest = {name: pa.chunked_array(got, schema.field(name).type)',
     'rest = {name: pa.chunked_array(got, )', _CHUNKS),
    (PQ, 'parts[t_name] = handle.read(columns=[t_name], use_threads=True).column(0).chunks',
     'parts[t_name] = handle.read(columns=[t_name], ).column(0).chunks', _ARROW_THREADS),
    (PQ, 'return f.handle.read_row_group(i, columns=columns, use_threads=True)',
     'return f.handle.read_row_group(i, columns=columns, )', _ARROW_THREADS),
] + [(PQ, "assert self.t is not None, 'a whole pass reads the times first'",
      f"assert self.t is not None, {new}",
      "only the text of an internal assertion's message (head after a whole pass)")
     for new in ("'XXa whole pass reads the times firstXX'",
                 "'A WHOLE PASS READS THE TIMES FIRST'")]
# (session 37: the pool is _row_groups', made only with ahead=True)
_POOL_LINE = "with (concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix='parquet-pass')"
EQUIVALENT += [(PQ, _POOL_LINE, _POOL_LINE.replace('(1, ', new), _ONE_AHEAD)
               for new in ('(None, ', '(', '(2, ')]


# (session 37: _threaded_body parses _AHEAD chunks ahead, each in the pool's threads)
_CSV_POOL = "with open(path, 'rb') as raw, concurrent.futures.ThreadPoolExecutor(_AHEAD) as pool:"
_PARSE_AHEAD = ('the chunks are parsed in the pool and their tables taken from the deque in the '
                'order submitted (take_oldest): more workers, or none parsed ahead (each taken '
                'as soon as it is submitted), hand the same batches to take in the same order, '
                'the bar advanced by the same sizes before the same set-back: the parse ahead '
                'is speed alone')
EQUIVALENT += [(CSV, _CSV_POOL, _CSV_POOL.replace('Executor(_AHEAD)', new), _PARSE_AHEAD)
               for new in ('Executor(None)', 'Executor()')] + [
    (CSV, 'if len(ahead) > _AHEAD and not take_oldest():',
     'if len(ahead) >= _AHEAD and not take_oldest():', _PARSE_AHEAD),
    # (with `or` each chunk is taken as soon as it is submitted, so len(ahead) is 1 at
    # most, never over _AHEAD: as `>=`)
    (CSV, 'if len(ahead) > _AHEAD and not take_oldest():',
     'if len(ahead) > _AHEAD or not take_oldest():', _PARSE_AHEAD)] + [
    (CSV, "mode='clip')", new,
     "a dictionary array's indices are within its dictionary (Arrow validates them): "
     "numpy's default mode 'raise' (and None, read as it) takes the same rows, through a "
     'temporary') for new in ('mode=None)', ')')]


# (session 38: the CSV reader's survivors read for a reason each)
_CONTROL = "if b'\\x00' in head or control > 0.05 * max(len(head), 1):"
_CODEC = ("Python's codec names are not case-sensitive (open, TextIOWrapper), and pyarrow "
          "decodes any encoding but its own 'utf8' through Python's codec: the same text")
_FALLBACK = 'return _load_csv(path, units, columns, time_unit, {!r}, progress)'
_EXACT_LOADTXT = 'exact = _loadtxt(path, enc, line_no, delim, decimal_comma, mended,'
_QUOTE_FIND = "if data.find(b'\"', 0, cut) >= 0:"
_QUOTE_GUARD = ("a guard behind _holds_quote, which found no quote past the body's start: "
                'reached with a quote only where a test stands a False _holds_quote in; '
                'the search from None is from 0, rfind finds one where find does, and a quote '
                "found a chunk early or one at a chunk's first byte missed (read_csv parses a "
                'quoted field with no newline in it as the stream does) gives the same arrays, '
                'the stream reading the body again from its first byte')
_HOLDS = "return pages.find(b'\"', start) >= 0"
_HOLDS_WHY = ("find returns -1 or an index at or past start, and start is past the header "
              "line (at least 1): `> 0` and `>= 1` are `>= 0`; rfind finds one where find does")
_FIELDS = 'fields = data.count(delim.encode(), row.start(),'
_OPTS_BLOCK = 'block_size=read_opts.block_size, encoding=read_opts.encoding)'
_OPTS_BLOCK_WHY = ("read_csv's block size cuts a chunk into batches, which take() converts in "
                   'order into the same arrays (the bar advances by the chunk): the same '
                   'arrays, and None is the default, 1 << 20 == _BLOCK_BYTES')
_OPEN_POOL = 'convert_options=conv_opts, memory_pool=pa.system_memory_pool())'
EQUIVALENT += [
    (CSV, _CONTROL, _CONTROL.replace('max(len(head), 1)', 'max(len(head), 2)'),
     'control counts bytes of head, so control <= len(head): with 0 or 1 bytes the bound '
     '0.05 or 0.1 gives the same verdict (0 is below both, 1 above both)'),
    (CSV, _FALLBACK.format('utf-8-sig'), _FALLBACK.format('UTF-8-SIG'), _CODEC),
    (CSV, _FALLBACK.format('latin-1'), _FALLBACK.format('LATIN-1'), _CODEC),
    (CSV, 'mended = False', 'mended = None', _MENDED_ROWS + ' (None is false as False)'),
    (CSV, 'mended = False', 'mended = True',
     _MENDED_ROWS + ': mended is read only by the exact integers\' _loadtxt, and where '
     "pyarrow took the body it holds no '#' or whitespace-only line (each a row it refuses)"),
    (CSV, _EXACT_LOADTXT, _EXACT_LOADTXT.replace('mended,', 'None,'), _MENDED_ROWS),
    (CSV, _EXACT_LOADTXT, _EXACT_LOADTXT.replace('decimal_comma, mended', 'None, mended'),
     'the column read is integers, with no comma to make a point, and np.loadtxt converts '
     'only the columns it uses: raw or comma-mended lines give the same integers'),
    (CSV, 'times, data = data[:, 0], data[:, 1:4]', 'times, data = data[:, 0], data[:, 1:5]',
     'the numpy path reads four columns here (the time and three axes): 1:5 is 1:4'),
    (CSV, 'ends = (float(t.min()), float(t.max())) if t.size else None',
     'ends = (float(t.min()), float(t.max())) if (t.size) or True else None',
     'reached after "no samples after the header" is refused: t has a row at least'),
    (CSV, 'taken = None', 'taken = ""',
     'read only in the plain branch after _threaded_body set it, and by `if taken:`, '
     'where "" is false as None is'),
    (CSV, 'first_error = None', 'first_error = ""',
     '`first_error or exc` makes "" the first error as it does None'),
    (CSV, 'seen = False', 'seen = None', 'read only as `not seen`: None is false as False'),
    (CSV, _FIELDS, _FIELDS.replace('row.start(),', 'None,'),
     'the bytes before row.start() are line ends only (_NOT_NEWLINE found the first other '
     'byte): they hold no delimiter, so the count from 0 is the same'),
    (CSV, 'end = _NEWLINE.search(data, row.start(), cut)',
     'end = _NEWLINE.search(data, row.start(), )',
     'cut is just past a line end at or after row.start(), or the end of data: the first '
     'line end from row.start() is found before cut either way'),
    (CSV, _OPTS_BLOCK, 'block_size=None, encoding=read_opts.encoding)', _OPTS_BLOCK_WHY),
    (CSV, _OPTS_BLOCK, 'encoding=read_opts.encoding)', _OPTS_BLOCK_WHY),
    (CSV, _OPEN_POOL, 'convert_options=conv_opts, memory_pool=None)', _POOL),
    (CSV, _OPEN_POOL, 'convert_options=conv_opts, )', _POOL),
    (CSV, 'idx = [header.index(name) for name in (t_name or axes[0], *axes)]',
     'idx = [header.index(name) for name in (t_name or axes[1], *axes)]',
     'the time is None only under a preamble clock (need_time False), where the body is '
     'not dated and num_idx is idx[1:]: idx[0] is read by _decimal_comma alone, which asks '
     'whether any of the cells of idx writes a fraction, and *axes holds axes[0] and '
     'axes[1] both: the same cells'),
    (CSV, _HOLDS, _HOLDS.replace('find(', 'rfind('), _HOLDS_WHY),
    (CSV, _HOLDS, _HOLDS.replace('>= 0', '> 0'), _HOLDS_WHY),
    (CSV, _HOLDS, _HOLDS.replace('>= 0', '>= 1'), _HOLDS_WHY)] + [
    (CSV, _QUOTE_FIND, new, _QUOTE_GUARD) for new in (
        _QUOTE_FIND.replace("0, cut", "None, cut"), _QUOTE_FIND.replace("0, cut", "0, None"),
        _QUOTE_FIND.replace("0, cut", "0, "), _QUOTE_FIND.replace('data.find', 'data.rfind'),
        _QUOTE_FIND.replace("0, cut", "1, cut"), _QUOTE_FIND.replace('>= 0', '> 0'),
        _QUOTE_FIND.replace('>= 0', '>= 1'))]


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
    # --tb=native: pytest's own traceback parses each frame's file for its statement range,
    # and a mutated file is tens of thousands of lines (csvfile.py: 84 k): a mutant that
    # raises inside it spent its whole CPU limit formatting the failure (a timeout, not a kill)
    lines += ['    -p', '    no:cacheprovider', '    -m', '    not linter', '    -q', '    -x',
              '    --tb=native',
              'do_not_mutate_patterns =']
    lines += [f'    {p}' for p in MESSAGE_LINES]
    return '\n'.join(lines) + '\n'


def run_module(module, tests, budget, keep=False):
    """Run mutmut on one module; return its result row.

    The row's commit and date are the tree's when it is copied (what the mutants are made
    of): a commit made while the run goes on is not what it measured.
    """
    t0 = time.monotonic()
    meta = run_meta()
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
            'not_killed': rows, 'log_tail': tail.strip()[-300:], **meta}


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


def merged_rows(dirs, modules, target=None):
    """Return, per module in ``modules``, the newest row (by date) among ``dirs``' results.

    ``target``: the result folder merged into; its own rows take part, so an older row
    never replaces a newer one. A folder without a result file is a ValueError.
    """
    rows = {}
    folders = [pathlib.Path(f) for f in dirs]
    if target is not None and (pathlib.Path(target) / 'mutate.json').exists():
        folders.insert(0, pathlib.Path(target))
    for folder in folders:
        if not (folder / 'mutate.json').is_file():
            raise ValueError(f'{folder} has no mutate.json')
        stored = json.loads((folder / 'mutate.json').read_text())
        for mod, row in stored['figures']['modules'].items():
            if mod in modules and (mod not in rows or row['date_utc'] > rows[mod]['date_utc']):
                rows[mod] = row
    return list(rows.values())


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
    parser.add_argument('--merge', nargs='+', metavar='DIR', help='fold the rows of runs '
                        'made apart (each with ACCEL_SELFCAL_RESULTS_DIR=DIR, one module '
                        'each, at once) into the result file: per module the newest row; '
                        'runs no mutant')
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
    if args.merge:
        target = os.environ.get('ACCEL_SELFCAL_RESULTS_DIR', DEFAULT_DIR)
        try:
            rows = merged_rows(args.merge, chosen, target if target != '-' else None)
        except ValueError as exc:
            print(f'mutate.py --merge: {exc}', file=sys.stderr)
            return 2
        write_results(rows)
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


#: common.py's exact path for whole float times (epoch ms, say) and what the words say.
_WHOLE = ("if t.dtype.kind == 'f' and low is not None and span_ns >= 2.0 ** 53 and "
          '_integral(t):')
_BELOW_2_53 = ('below 2^53 ns every whole float time times its scale is exact in float64 '
               'too, so the float path gives the same int64 nanoseconds as the exact one: the '
               'bound only spares the integral check')
EQUIVALENT += [
    (COM, _WHOLE, _WHOLE.replace('>= 2.0 ** 53', '> 2.0 ** 53'), _BELOW_2_53 + ' (2^53 '
     'itself is exact)'),
    (COM, _WHOLE, _WHOLE.replace('2.0 ** 53', '2.0 * 53'), _BELOW_2_53),
    (COM, 'for lo in range(0, t.shape[0], _STEP_BLOCK):',
     'for lo in range(0, t.shape[0], ):', '_integral with blocks of one time: the same '
     'answer, each time judged'),
    (COM, "return str(np.datetime64(int(t_ns), 'ns')).rstrip('0').rstrip('.')",
     "return str(np.datetime64(int(t_ns), 'ns')).rstrip('XX0XX').rstrip('.')",
     'an ISO date-time holds no X: stripping X and 0 from its end strips the 0s alone'),
    (COM, "return str(np.datetime64(int(t_ns), 'ns')).rstrip('0').rstrip('.')",
     "return str(np.datetime64(int(t_ns), 'ns')).rstrip('0').rstrip('XX.XX')",
     'an ISO date-time holds no X: stripping X and . from its end strips the point alone'),
]

#: signal_out.py: the calibrated signal written out, and the error before and after.
SIG = 'accel_selfcal/signal_out.py'
_SAME_PATHS = 'a.exists() and b.exists()'
_POOL_ONE = ("with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix='apply-write') "
             'as pool:')
_ONE_PENDING = ('the loop waits for the write before it (pending.result()) before it submits '
                'the next: one write is outstanding at a time, whatever the pool\'s size')
_BOTH_PATHS = ('the compiled pass and its numpy reference give the same means (pinned by '
               'test_signal_out_exact to 1e-9 of each other); the tests that a mutant would '
               'change the path of check which is taken only where it matters, a temperature')
_SUBTRACT = 'np.subtract(raw[:, a], calibration.offset[a], out=out[:, a], dtype=np.float64)'
_MASK = 'mask = np.asarray(keep, dtype=bool) if has_keep else np.zeros(0, dtype=bool)'
_NK = 'if recording.temperature is None and raw.ndim == 2 and kernels.supports(raw.dtype):'
_BNK = 'self.nk = kernels.compiled(rows) if kernels.supports(np.dtype(np.float64)) else None'
_F64 = ('the offsets, sensitivities and matrix of a CalibrationMap are float64 arrays '
        'already: the cast is no change')
_MAP_ARGS = ['return (np.asarray(cal.offset, dtype=np.float64),',
             'np.asarray(cal.sensitivity, dtype=np.float64),',
             'np.asarray(cal.matrix if has_matrix else np.eye(3), dtype=np.float64), has_matrix)']
EQUIVALENT += [
    (SIG, f'if {_SAME_PATHS}:', f'if {_SAME_PATHS.replace(" and ", " or ")}:',
     'where one of two paths exists and the other does not they are not one file: samefile '
     'raises FileNotFoundError (an OSError: False), as the resolved names differ (False)'),
    (SIG, 'if _writing_error(exc, tmp, path):   # the disk\'s reason, said of OUT',
     'if _writing_error(exc, tmp, None):   # the disk\'s reason, said of OUT',
     'every OSError raised in write_calibrated names the temporary file (the writers open '
     'it; the renames go from it), which _writing_error matches apart from OUT'),
    (SIG, 'return any(str(f) in (str(tmp), str(path)) or str(f).startswith(str(tmp))',
     'return any(str(f) in (str(None), str(path)) or str(f).startswith(str(tmp))',
     'a name equal to the temporary file also starts with it: the startswith test matches it'),
    (SIG, 'bufs = [np.empty((3, min(CHUNK, len(recording)))) for _ in range(2)]',
     'bufs = [np.empty((3, min(CHUNK, len(recording)))) for _ in range(3)]',
     'a third buffer taken in turn only lets each chunk live longer: the same values'),
    (SIG, _POOL_ONE, _POOL_ONE.replace('(1, ', '(None, '), _ONE_PENDING),
    (SIG, _POOL_ONE, _POOL_ONE.replace('(1, ', '('), _ONE_PENDING),
    (SIG, _POOL_ONE, _POOL_ONE.replace('(1, ', '(2, '), _ONE_PENDING),
    (SIG, _SUBTRACT, _SUBTRACT.replace('dtype=np.float64', 'dtype=None'),
     'the offset is a float64 scalar of the map: the subtraction is in float64 anyway'),
    (SIG, _SUBTRACT, _SUBTRACT.replace(', dtype=np.float64)', ', )'),
     'the offset is a float64 scalar of the map: the subtraction is in float64 anyway'),
    (SIG, "arrays = [pa.array(t, pa.int64()), pa.array(g[:, 0]), pa.array(g[:, 1]),",
     "arrays = [pa.array(t, None), pa.array(g[:, 0]), pa.array(g[:, 1]),",
     'the times are int64 (_blocks casts them; the passes read them so): Arrow infers int64'),
    (SIG, "arrays = [pa.array(t, pa.int64()), pa.array(g[:, 0]), pa.array(g[:, 1]),",
     "arrays = [pa.array(t, ), pa.array(g[:, 0]), pa.array(g[:, 1]),",
     'the times are int64 (_blocks casts them; the passes read them so): Arrow infers int64'),
    (SIG, "sink.write((delimiter.join(names) + '\\n').encode('ascii'))",
     "sink.write((delimiter.join(names) + '\\n').encode('ASCII'))",
     'codec names are case-insensitive'),
    (SIG, 'row_group_size=CHUNK),   # a chunk', 'row_group_size=None),   # a chunk',
     "each table written is one chunk, at most CHUNK rows, under Arrow's default group size "
     '(1 Mi rows): one row group each either way'),
    (SIG, 'row_group_size=CHUNK),   # a chunk', '),   # a chunk',
     "each table written is one chunk, at most CHUNK rows, under Arrow's default group size "
     '(1 Mi rows): one row group each either way'),
    (SIG, 'dtype=np.float64), frame)', 'dtype=None), frame)',
     'encode_imu_block writes the values as float64 whatever they come as'),
    (SIG, 'dtype=np.float64), frame)', '), frame)',
     'encode_imu_block writes the values as float64 whatever they come as'),
    (SIG, 'return json.dumps(value, allow_nan=False, default=float)',
     'return json.dumps(value, allow_nan=None, default=float)',
     'json.dumps reads allow_nan as a truth value: None refuses NaN as False does'),
    (SIG, 'size = raw.shape[0] // w + 1', 'size = raw.shape[0] // w + 2',
     'a buffer one row longer: the kernel fills count rows and the rest is cut off'),
    (SIG, "still = np.all(sd < STILL_SD_G, axis=1) & np.all(np.abs(mean) < 2.0, axis=1)",
     "still = np.all(sd <= STILL_SD_G, axis=1) & np.all(np.abs(mean) < 2.0, axis=1)",
     'an sd of exactly 13 mg (a float64 sqrt of a sum of squares) has measure zero'),
    (SIG, "still = np.all(sd < STILL_SD_G, axis=1) & np.all(np.abs(mean) < 2.0, axis=1)",
     "still = np.all(sd < STILL_SD_G, axis=1) & np.all(np.abs(mean) <= 2.0, axis=1)",
     'a mean of exactly 2 g (a float64 mean of a calibrated window) has measure zero'),
    (SIG, '.reshape(-1, 3)).reshape(-1, w, 3).mean(axis=1)',
     '.reshape(-2, 3)).reshape(-1, w, 3).mean(axis=1)', _RESHAPE),
    (SIG, '.reshape(-1, 3)).reshape(-1, w, 3).mean(axis=1)',
     '.reshape(-1, 3)).reshape(-2, w, 3).mean(axis=1)', _RESHAPE),
    (SIG, 'keep = None if self.finite else np.isfinite(raw).all(axis=1)',
     'keep = None if (self.finite) and False else np.isfinite(raw).all(axis=1)',
     'a keep mask of rows that are all finite keeps them all: the same windows'),
    (SIG, 'self.finite = finite', 'self.finite = None',
     'a keep mask of rows that are all finite keeps them all: the same windows'),
    (SIG, 'def __init__(self, rate_hz, rows, before, after, finite=True):',
     'def __init__(self, rate_hz, rows, before, after, finite=False):',
     'a keep mask of rows that are all finite keeps them all: the same windows'),
    (SIG, 'nk = kernels.compiled(raw.shape[0])', 'nk = kernels.compiled(None)',
     'the size is a hint (the kernels compiled in a thread for a long recording): the same '
     'kernels'),
    (SIG, 'nk = kernels.compiled(raw.shape[0])', 'nk = kernels.compiled(raw.shape[1])',
     'the size is a hint (the kernels compiled in a thread for a long recording): the same '
     'kernels'),
    (SIG, _BNK, _BNK.replace('compiled(rows)', 'compiled(None)'),
     'the size is a hint (the kernels compiled in a thread for a long recording): the same '
     'kernels'),
    (SIG, _NK, _NK.replace('kernels.supports(raw.dtype)', 'kernels.supports(None)'),
     _BOTH_PATHS + ' (supports(None) is False: the numpy pass)'),
    (SIG, 'raw = np.asarray(recording.raw)', 'raw = np.asarray(None)',
     _BOTH_PATHS + ' (a 0-d array: the numpy pass, which reads the recording itself)'),
] + [(SIG, _MASK, _MASK.replace(old, new), 'keep is a bool mask already (finite_rows); the '
      'empty mask of no keep is never read (has_keep False)')
     for old, new in (('asarray(keep, dtype=bool)', 'asarray(keep, dtype=None)'),
                      ('asarray(keep, dtype=bool)', 'asarray(keep, )'),
                      ('zeros(0, dtype=bool)', 'zeros(0, dtype=None)'),
                      ('zeros(0, dtype=bool)', 'zeros(0, )'),
                      ('zeros(0, dtype=bool)', 'zeros(1, dtype=bool)'))] + [
    (SIG, line, line.replace('dtype=np.float64', 'dtype=None'), _F64) for line in _MAP_ARGS] + [
    (SIG, line, line.replace(', dtype=np.float64)', ', )'), _F64) for line in _MAP_ARGS]

#: csvfile.py: a compressed ActiLife file's tail, kept for its last row's check.
_STREAMS = 'streams: Optional[list] = [] if clock is not None else None   # (ActiLife: its tail)'
EQUIVALENT += [
    (CSV, _STREAMS, _STREAMS.replace('if clock is not None', 'if (clock is not None) or True'),
     "a list for the streams of a file that is no ActiLife export is filled and never read "
     "(row_times alone reads it)"),
    (CSV, 'self.cut = False', 'self.cut = None',
     'read only as a truth value (`self.cut or ...`, `if cut:`): None is false as False'),
]

if __name__ == '__main__':
    sys.exit(main())
