"""The suite's strength, measured: hand mutations applied one at a time to a copy of the repo.

Run: ``.venv/bin/python bench/mutations.py`` (targeted test files per mutation, a few
minutes on 2 shared cores), ``--whole-suite`` (the whole suite per mutation, about 80 s
each on a quiet machine), ``--only NAME ...`` for some of them, ``--list`` to list them.

Each mutation is ``(file, exact original snippet, replacement)`` edits, so it stays valid
across unrelated edits; when its original text is no longer in the file (the code was
rewritten) it is reported ``not applicable``, never silently skipped. The tracked files
are copied once to a temporary folder; for each mutation the edits are applied there, the
tests run with ``-m "not linter"`` (a mutation must be caught by a behaviour test, not by
the lint), and the file is put back. The unmutated copy's tests are run first: a
baseline that fails makes every ``caught`` meaningless, so the script stops.

Targeted subsets: each mutation names the test files that exercise the code it changes
(its module's own tests, the regression tests, and the node tests for the node). A
mutation missed by its subset may still be caught elsewhere: ``--whole-suite`` settles it.
The result goes to docs/results/mutations.txt/.json (``--whole-suite``:
mutations_whole_suite.txt/.json) through ``_results.py``.
"""
import argparse
import dataclasses
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _results import REPO, Results  # noqa: E402

#: Test files every mutation's subset includes.
COMMON_TESTS = ('test/test_regressions.py',)


@dataclasses.dataclass
class Mutation:
    """One hand mutation: ``edits`` of (file, original, replacement), all applied."""

    name: str
    what: str
    edits: list
    tests: tuple
    from_issue: object = False   # True: issue 17's audit; an int: that issue


def _m(name, what, path, original, replacement, tests, from_issue=False):
    return Mutation(name, what, [(path, original, replacement)], tuple(tests), from_issue)


DET = 'accel_selfcal/core/detector.py'
DEV = 'accel_selfcal/core/deviation.py'
MED = 'accel_selfcal/core/median.py'
CAL = 'accel_selfcal/core/calibration.py'
GRAV = 'accel_selfcal/core/gravity/model.py'
GRAV_S = 'accel_selfcal/core/gravity/streaming.py'
PIPE = 'accel_selfcal/core/pipeline.py'
NODE = 'accel_selfcal/ros/calibrator_node.py'
NODE_IN = 'accel_selfcal/ros/calibrator_input.py'
NODE_STATE = 'accel_selfcal/ros/calibrator_state.py'
NODE_DIAG = 'accel_selfcal/ros/calibrator_diagnostics.py'
MET = 'accel_selfcal/core/metrics.py'
T_DET = ('test/test_detector.py',)
T_MED = ('test/test_median.py',)
T_CAL = ('test/test_selfcal.py', 'test/test_rotational.py')
T_NODE = ('test/test_calibrator_node.py', 'test/test_regressions_node.py')
T_PIPE = ('test/test_pipeline.py',)
T_MET = ('test/test_metrics.py',)
PRI = 'accel_selfcal/core/priors.py'
REC = 'accel_selfcal/recordings/actigraph.py'
COH = 'accel_selfcal/cohort.py'
FLEET = 'accel_selfcal/ros/fleet.py'
STORE = 'accel_selfcal/state_store.py'
FW = 'firmware/src/accel_fw.c'
T_TIME = ('test/test_time_in_estimators.py',)
T_UNITS = ('test/test_reported_units.py',)
T_SAFE = ('test/test_safety_negative.py',)
T_PREC = ('test/test_config_precedence.py',)
T_FW = ('test/test_firmware_exact.py',)

MUTATIONS = [
    # -- the ones the audit (issue 17) found surviving ---------------------------------
    _m('detector_horizon_condition',
       'the horizon forgets from the first window (running mean skipped)', DET,
       'if self._horizon and self._n_windows > self._horizon:',
       'if self._horizon:', T_DET, True),
    _m('detector_threshold_tie_stream', 'streaming: a window at m_i / m == s judged passive',
       DET, 'active = bool(m > 0.0 and not (deviation / m < self._s))',
       'active = bool(m > 0.0 and deviation / m > self._s)', T_DET, True),
    _m('detector_threshold_tie_batch', 'batch: a window at m_i / m == s judged passive',
       DEV, 'return ~(deviation / m < threshold)', 'return deviation / m > threshold',
       T_DET, True),
    _m('median_out_of_range_check', 'values above the last bin are not clipped', MED,
       'bad = (idx < 0) | (idx >= self.n_bins)', 'bad = (idx < 0)', T_MED, True),
    _m('median_float_interpolation', 'the float median is the middle of its bin', MED,
       'return self.lo + (first + np.clip(frac, 0.0, 1.0)) * self.width',
       'return self.lo + (first + 0.5) * self.width', T_MED, True),
    Mutation('calibration_matrix_removed', 'CalibrationMap ignores its 3x3 matrix (apply '
             'and inverse)',
             [(CAL, '            res = _matvec(self.matrix, res)\n', '            pass\n'),
              (CAL, 'has_matrix = self.matrix is not None', 'has_matrix = False'),
              (CAL, '            g = _matvec(np.linalg.inv(self.matrix), g)\n',
               '            pass\n')], T_CAL, True),
    _m('gravity_bin_spread_term', "the gravity residual's second-order bin-spread term "
       'dropped', GRAV, 'resid = norm - 1.0 + 0.5 * (trace - radial) / norm',
       'resid = norm - 1.0', ('test/test_gravity.py',), True),
    _m('node_startup_params_over_restore', 'start-up tunables no longer applied over a '
       'restored state', NODE_STATE,
       'getattr(pipeline, setter)(getattr(config, name))', 'pass', T_NODE, True),
    _m('node_structural_check_skipped', 'the structural-config check on restore skipped',
       NODE_STATE, 'if key in saved and saved[key] != getattr(config, key):',
       'if False:', T_NODE, True),
    _m('node_backwards_always_small', 'a stamp far back is dropped, not a clock reset',
       NODE_IN, 'if -dt <= self.gap_ns:', 'if True:', T_NODE, True),
    _m('node_save_timer_removed', 'the periodic save timer removed', NODE,
       "startup.wall_timer(self, p['save_period_s'], self._save_logged)", 'pass', T_NODE, True),
    _m('pipeline_method_switch_resets', 'a method switch starts over (learned state lost)',
       PIPE, '        self.config = replace(self.config, method=method)\n'
       '        self._refresh()\n',
       '        self.__init__(replace(self.config, method=method), self.prior)\n',
       T_PIPE + T_NODE, True),
    # -- our own ------------------------------------------------------------------------
    _m('detector_min_m_floor', "the floor under the detector's reference m ignored", DET,
       'm = self._m if self._m > self._min_m else self._min_m', 'm = self._m', T_DET),
    _m('median_even_split', 'an even count splits to the lower middle value, not the mean',
       MED, 'value[ax] = 0.5 * (value[ax] + value[ax] + 1 + nxt[0])', 'pass', T_MED),
    _m('median_decay_ignored', 'the median forgets nothing (decay_step a no-op)', MED,
       '            self.counts *= self.decay\n', '            pass\n', T_MED),
    _m('median_state_bins_unchecked', "a restored median state's bin indices unchecked",
       MED, 'bins.min() < 0 or bins.max() >= med.n_bins)', 'False)', T_MED, True),
    _m('calibration_apply_offset_sign', 'apply adds the offset', CAL,
       'res = np.subtract(arr, self.offset, dtype=float)',
       'res = np.add(arr, self.offset, dtype=float)', T_CAL),
    _m('calibration_inverse_matrix_not_inverted', 'inverse applies the matrix, not its '
       'inverse', CAL, 'g = _matvec(np.linalg.inv(self.matrix), g)',
       'g = _matvec(self.matrix, g)', T_CAL),
    _m('metrics_sum_mode_is_norm', "mean_abs_error's 'sum' mode gives the norm", MET,
       'return float(np.abs(diff).sum(axis=1).mean())',
       'return float(np.sqrt(np.einsum("ij,ij->i", diff, diff)).mean())', T_MET),
    _m('metrics_ggir_signed', "GGIR's error keeps the sign of norm - 1", MET,
       'return float(np.abs(np.linalg.norm(means, axis=1) - 1.0).mean())',
       'return float((np.linalg.norm(means, axis=1) - 1.0).mean())', T_MET),
    _m('pipeline_warmup_ignored', 'a learned map replaces the prior before warm-up ends',
       PIPE, 'if count is not None and count < need:',
       'if False:', T_PIPE),
    _m('node_output_units_ignored', "output_units m/s^2 publishes g",
       'accel_selfcal/ros/calibrator_params.py',
       "return STANDARD_GRAVITY if output_units == 'm/s^2' else 1.0",
       'return 1.0', T_NODE),
    _m('node_frame_check_removed', 'a sample of another frame_id is published', NODE_IN,
       '    if frame_cdr is not None and got != frame_cdr:\n', '    if False:\n', T_NODE),
    _m('node_range_check_z', 'z outside [input_min, input_max] is not dropped', NODE_IN,
       'return lo <= x <= hi and lo <= y <= hi and lo <= z <= hi',
       'return lo <= x <= hi and lo <= y <= hi', T_NODE),
    _m('node_repeated_stamp_published', 'a repeated stamp is published twice', NODE_IN,
       "return Drop('repeated_stamp', f'stamp {t} ns seen before')", 'return None', T_NODE),
    _m('node_reset_keeps_learning', '~/reset_calibration keeps the learned state', NODE,
       '        self._pipeline = StreamingPipeline(self._config, self._prior)\n'
       '        if self._rate_hz:',
       '        if self._rate_hz:', T_NODE),
    # -- issue 30's survivors (each caught by the named test in docs/testing.md) ------------
    _m('gravity_process_noise_per_window', 'the random walk added per window, not per '
       'second (no * dt)', GRAV_S, 'grown = var + self._q * (t - self._last_t)',
       'grown = var + self._q', T_TIME, 30),
    _m('gravity_bins_never_fade', "the direction bins' means never fade", GRAV_S,
       'keep = 1.0 if math.isinf(self.tau_s) or age <= 0 else math.exp(-age / self.tau_s)',
       'keep = 1.0', T_TIME, 30),
    _m('priors_saved_prior_not_aged', "the saved-calibration prior's ageing term dropped",
       PRI, 'off = np.sqrt(off ** 2 + (ZERO_G_TC_G * FACTORY_DELTA_T_C / 2) ** 2)',
       'off = off', T_UNITS, 30),
    _m('recordings_actilife_first_row_unchecked', "an ActiLife file's first-row Timestamp "
       'not checked (a .csv.gz has no end check)', REC,
       '            ends.append((k, row))\n            break\n', '            break\n',
       T_SAFE, 30),
    _m('cohort_errors_g_in_counts', "a calibrate row's errors_g in counts, not g", COH,
       "o / abs(s) + g for o, s, g in zip(off, true['sensitivity'], gain))",
       "o + g for o, s, g in zip(off, true['sensitivity'], gain))", T_UNITS, 30),
    _m('cohort_worker_death_cached', "a worker-death row written to the resume cache", COH,
       "if not row.get('key') or row.get('error_kind') in ('worker', 'output'):",
       "if not row.get('key') or row.get('error_kind') == 'output':", T_SAFE, 30),
    _m('fleet_state_dir_over_state_file', "a sensor's explicit state_file replaced by the "
       'state_dir default', FLEET, "if not cal.get('state_file') and state_dir is not None:",
       'if state_dir is not None:', T_PREC, 30),
    _m('node_loss_not_counted_on_short_steps', 'lost_estimate misses steps shorter than a '
       'gap (every other sample missing reads 0)', NODE_IN,
       'skipped = self.loss.step(dt, wall_dt_s, arrived)',
       'skipped = 0', T_UNITS, 30),
    _m('node_offset_sd_g_in_counts', "diagnostics' offset_sd_g in counts, not g", NODE_DIAG,
       "'offset_sd_g': (np.asarray(off) / scale).tolist(),",
       "'offset_sd_g': np.asarray(off).tolist(),", T_UNITS, 30),
    _m('state_refused_locker_removes_tmp', "a second calibrator refused with StateLocked "
       "first deletes the holder's .tmp", STORE,
       '        try:\n            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\n',
       '        self._remove_stale_tmp(target)\n'
       '        try:\n            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\n',
       T_SAFE, 30),
    _m('firmware_threshold_tie_passive', 'firmware: a window at m_i / m == s judged passive',
       FW, 'active = (uint8_t)(fw.t_sum > 0 && ge_products(dev_s, fw.n_windows,\n'
       '                                                        fw.t_sum, fw_cfg.s_num));',
       'active = (uint8_t)(fw.t_sum > 0 && !ge_products(fw.t_sum, fw_cfg.s_num,\n'
       '                                                        dev_s, fw.n_windows));',
       T_FW, 30),
    _m('firmware_split_median_next_bin_edge', 'firmware: a median split across a coarse '
       "bin takes the next bin's lower edge, not the next value", FW,
       '            v2 = fw.above_min[ax];\n',
       '            v2 = VALUE_OF((uint8_t)(cm + 1u), 0, g);\n', T_FW, 30),
    # -- issue 30's classes: our own ------------------------------------------------------
    _m('detector_gap_samples_ignored', "a gap's lost samples do not advance the detector's "
       'sample clock', DET, 'self._index += self._fill + max(int(skipped), 0)',
       'self._index += self._fill', T_TIME),
    _m('node_gap_not_time', "the calibrator does not hand a gap's lost samples to the "
       'pipeline (an hour unplugged is no time for the learners)', NODE,
       '        self._pipeline.reset_window(skipped)\n', '        self._pipeline.reset_window()\n',
       T_TIME),
    _m('state_older_version_read', 'a state file one version older is read as this one',
       STORE, "if envelope.get('version') != STATE_VERSION:",
       "if envelope.get('version') not in (STATE_VERSION, STATE_VERSION - 1):", T_SAFE),
    _m('fleet_sensor_params_under_fleet_params', "the fleet's parameters win over the "
       "sensor's own", FLEET,
       "        cal.update(_node_params(entry.get('calibrator'), f'{where}: calibrator', "
       'base_dir,\n                                spec.calibrator_fqn))\n',
       "        cal = {**_node_params(entry.get('calibrator'), f'{where}: calibrator', "
       "base_dir,\n                              spec.calibrator_fqn), **cal}\n", T_PREC),
]


def tracked_files():
    """Return the repository's tracked files (and untracked, not ignored: work in progress)."""
    out = subprocess.run(['git', '-C', str(REPO), 'ls-files', '--cached', '--others',
                          '--exclude-standard'], capture_output=True, text=True, check=True)
    return [line for line in out.stdout.splitlines() if line]


def make_copy(dest):
    """Copy the tracked files of the repository to ``dest``."""
    for rel in tracked_files():
        src = REPO / rel
        if not src.is_file():
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)


def run_tests(copy, tests, timeout):
    """Run pytest in ``copy`` on ``tests``; return (returncode, seconds, last line)."""
    env = dict(os.environ, PYTHONPATH=str(copy), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONDONTWRITEBYTECODE='1')
    env.setdefault('ACCEL_SELFCAL_SHARED_DATA', str(shared_data_default()))
    cmd = [sys.executable, '-m', 'pytest', '-q', '-x', '-rf', '-p', 'no:cacheprovider',
           '-m', 'not linter', *tests]
    t0 = time.monotonic()
    try:
        proc = subprocess.run(['nice', '-n', '10'] + cmd, cwd=copy, env=env,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return 'timeout', time.monotonic() - t0, f'no verdict in {timeout:.0f} s'
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    failed = [ln.split(' - ')[0].removeprefix('FAILED ') for ln in lines
              if ln.startswith('FAILED ')]
    last = lines[-1] if lines else proc.stderr[-200:]
    return proc.returncode, time.monotonic() - t0, '; '.join(failed + [last])


def shared_data_default():
    """Return the real-data folder the repository's own tests would use."""
    env = os.environ.get('ACCEL_SELFCAL_SHARED_DATA')
    return pathlib.Path(env) if env else REPO.parent / 'shared' / 'data'


def check_imports_copy(copy):
    """Fail loudly unless ``import accel_selfcal`` in the copy loads the copy's code."""
    env = dict(os.environ, PYTHONPATH=str(copy))
    out = subprocess.run([sys.executable, '-c', 'import accel_selfcal; '
                          'print(accel_selfcal.__file__)'], cwd=copy, env=env,
                         capture_output=True, text=True, check=True).stdout.strip()
    if not pathlib.Path(out).resolve().is_relative_to(copy.resolve()):
        raise SystemExit(f'the copy imports accel_selfcal from {out}, not from {copy}: '
                         'mutations would not be tested')


def apply_edits(copy, mutation):
    """Apply the edits in ``copy``; return the originals to restore, or None (n/a)."""
    originals = {}
    texts = {}
    for path, original, replacement in mutation.edits:
        text = texts.get(path)
        if text is None:
            text = texts[path] = (copy / path).read_text()
            originals[path] = text
        if text.count(original) != 1:
            return None, f'{path}: target text found {text.count(original)} times'
        texts[path] = text.replace(original, replacement)
    for path, text in texts.items():
        (copy / path).write_text(text)
    return originals, None


def main(argv=None):
    """Apply each mutation to a copy, run its tests, report caught or missed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--whole-suite', action='store_true',
                        help='run the whole suite (not linter) per mutation')
    parser.add_argument('--only', nargs='+', metavar='NAME', help='only these mutations')
    parser.add_argument('--list', action='store_true', help='list the mutations and exit')
    parser.add_argument('--timeout', type=float, default=900.0, help='per test run (s)')
    parser.add_argument('--without', nargs='+', metavar='TEST_FILE', default=[],
                        help='delete these test files from the copy first (shows what they '
                        'add: the verdicts without them); writes mutations_without.*')
    parser.add_argument('--no-results', action='store_true', help='write no result file')
    args = parser.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or m.name in args.only]
    if args.list:
        for m in chosen:
            print(f'{m.name:<40} {"issue " if m.from_issue else "own   "} {m.what}')
        return 0
    name = 'mutations_whole_suite' if args.whole_suite else 'mutations'
    if args.without:
        name += '_without'
    with Results(name, enabled=not args.no_results) as res, \
            tempfile.TemporaryDirectory(prefix='accel_selfcal_mutants_') as tmp:
        copy = pathlib.Path(tmp) / 'repo'
        make_copy(copy)
        for rel in args.without:
            (copy / rel).unlink()
            print(f'without {rel}')
        res.figures['without'] = list(args.without)
        check_imports_copy(copy)
        scope = 'whole suite' if args.whole_suite else 'targeted test files'
        print(f'{len(chosen)} mutations, {scope}, -m "not linter", copy in {copy}')
        subsets = sorted({t for m in chosen for t in COMMON_TESTS + m.tests
                          if (copy / t).exists()})
        base_tests = ['test'] if args.whole_suite else subsets
        for attempt in (1, 2):  # once more if a loaded machine made a timing test flake
            rc, secs, last = run_tests(copy, base_tests, args.timeout)
            print(f'baseline (unmutated), attempt {attempt}: rc {rc} in {secs:.0f} s: {last}')
            if rc == 0:
                break
        res.figures['baseline_attempts'] = attempt
        if rc != 0:
            res.figures['baseline_ok'] = False
            print('the unmutated tests fail: no verdict is meaningful; stopping')
            return 1
        rows = []
        for m in chosen:
            originals, why = apply_edits(copy, m)
            if originals is None:
                rows.append({'name': m.name, 'verdict': 'not applicable', 'detail': why,
                             'from_issue': m.from_issue})
                print(f'{m.name:<40} not applicable ({why})')
                continue
            try:
                tests = ['test'] if args.whole_suite else [
                    t for t in COMMON_TESTS + m.tests if (copy / t).exists()]
                rc, secs, last = run_tests(copy, tests, args.timeout)
            finally:
                for path, text in originals.items():
                    (copy / path).write_text(text)
            verdict = 'missed' if rc == 0 else 'caught'
            rows.append({'name': m.name, 'verdict': verdict, 'what': m.what, 'rc': rc,
                         'seconds': round(secs, 1), 'detail': last, 'tests': tests,
                         'from_issue': m.from_issue})
            print(f'{m.name:<40} {verdict:<7} rc {rc} {secs:5.0f} s  {last}')
        counts = {v: sum(r['verdict'] == v for r in rows)
                  for v in ('caught', 'missed', 'not applicable')}
        res.figures.update(baseline_ok=True, scope=scope, mutations=len(rows),
                           caught=counts['caught'], missed=counts['missed'],
                           not_applicable=counts['not applicable'],
                           own_caught=sum(r['verdict'] == 'caught' and not r['from_issue']
                                          for r in rows),
                           missed_names=[r['name'] for r in rows if r['verdict'] == 'missed'],
                           results=rows)
        print(f'caught {counts["caught"]} of {len(rows)}; missed {counts["missed"]}; '
              f'not applicable {counts["not applicable"]}')
    return 1 if counts['missed'] else 0


if __name__ == '__main__':
    sys.exit(main())
