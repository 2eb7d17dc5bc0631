"""Bench a cohort run: 200+ simulated recordings at 1 and 2 jobs, then on a Dask cluster.

The cohort (made once, into ``--cohort-dir`` or a temporary folder): 200 simulated
recordings, showcase, free-living and drift scenarios by sensors of their own (seeds),
5 to 20 minutes each at 20 Hz, some 40 hours of data in all. The same
:class:`accel_selfcal.cohort.Cohort` (``evaluate`` with the default methods, the code path
``accel-selfcal evaluate DIR`` runs) goes over it, each into a fresh summary folder:

- with 1 job and with 2 jobs (local worker processes), in that order, in this run: the
  wall times and the speed-up;
- through a Dask LocalCluster of 2 worker processes on loopback (``--scheduler``): the
  wall time, and whether every row equals the 1-job run's (identical results);
- once more over the 2-job summary: every row reused, nothing computed (the resume path).

The machine is shared: the load average is recorded before each phase.

Run (some 5 minutes)::

    nice .venv/bin/python bench/bench_cohort.py [--recordings 200] [--cohort-dir DIR]
"""
import argparse
import io
import json
import os
import pathlib
import shutil
import sys
import tempfile
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / 'bench'))
from _proc import loadavg as _loadavg, log as _log  # noqa: E402

SCENARIOS = ('showcase', 'freeliving', 'drift')


def make_cohort(folder, n):
    """Write ``n`` simulated recordings into ``folder`` (kept when already there)."""
    from accel_selfcal.bag import write_recording
    from accel_selfcal.sim.scenarios import simulate

    folder.mkdir(parents=True, exist_ok=True)
    seconds = 0.0
    t0 = time.perf_counter()
    for k in range(n):
        scenario = SCENARIOS[k % len(SCENARIOS)]
        duration = 300.0 + 60.0 * (k * 7 % 16)  # 5 .. 20 min
        seconds += duration
        path = folder / f'{scenario}_{k:04d}'
        if (path / 'metadata.yaml').is_file():
            continue
        write_recording(path, simulate(scenario, seed=1000 + k, duration=duration))
    return seconds, time.perf_counter() - t0


def comparable(summary):
    """Return the rows without what may differ between engines (worker, time, reuse)."""
    return [{k: v for k, v in r.items() if k not in ('worker_pid', 'seconds', 'cached')}
            for r in summary['rows']]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--recordings', type=int, default=200)
    parser.add_argument('--cohort-dir', default=None,
                        help='where the simulated cohort is made (kept); default a temp dir')
    parser.add_argument('--no-dask', action='store_true')
    parser.add_argument('--no-results', action='store_true')
    args = parser.parse_args()
    from _results import Results
    from accel_selfcal.cohort import Cohort, command_settings, expand
    settings = command_settings('evaluate')  # what `accel-selfcal evaluate DIR` uses

    work = pathlib.Path(tempfile.mkdtemp(prefix='bench_cohort_'))
    folder = pathlib.Path(args.cohort_dir) if args.cohort_dir else work / 'cohort'
    try:
        with Results('bench_cohort', enabled=not args.no_results) as res:
            seconds, made_s = make_cohort(folder, args.recordings)
            paths = expand([str(folder)])[:args.recordings]
            _log(f'cohort: {len(paths)} simulated recordings, {seconds / 3600:.1f} h of data '
                 f'at 20 Hz (made in {made_s:.0f} s)')

            def phase(name, **kwargs):
                load = _loadavg()
                cohort = Cohort('evaluate', paths, settings, work / name, progress=False,
                                stream=io.StringIO(), **kwargs)
                t0 = time.perf_counter()
                summary = cohort.run()
                wall = time.perf_counter() - t0
                _log(f'{name:8s}: {wall:6.1f} s wall, {summary["computed"]} computed, '
                     f'{summary["reused"]} reused, {summary["ok"]} ok, {summary["failed"]} '
                     f'failed (load {load[0]:.2f})')
                return summary, wall, load

            one, wall1, load1 = phase('jobs1', jobs=1)
            two, wall2, load2 = phase('jobs2', jobs=2)
            same_12 = comparable(one) == comparable(two)
            speedup = wall1 / wall2
            _log(f'speed-up at 2 jobs: {speedup:.2f} (rows identical: {same_12})')
            again = Cohort('evaluate', paths, settings, work / 'jobs2', jobs=2,
                           progress=False, stream=io.StringIO())
            t0 = time.perf_counter()
            resumed = again.run()
            wall_resume = time.perf_counter() - t0
            _log(f'resume  : {wall_resume:6.1f} s wall, {resumed["computed"]} computed, '
                 f'{resumed["reused"]} reused')
            res.figures.update({
                'recordings': len(paths), 'hours_of_data': round(seconds / 3600.0, 2),
                'wall_s_1_job': round(wall1, 2), 'wall_s_2_jobs': round(wall2, 2),
                'speedup_2_jobs': round(speedup, 3), 'rows_identical_1_vs_2_jobs': same_12,
                'resume_wall_s': round(wall_resume, 2),
                'resume_computed': resumed['computed'], 'resume_reused': resumed['reused'],
                'ok': one['ok'], 'failed': one['failed'],
                'recordings_per_s_2_jobs': round(len(paths) / wall2, 2),
                'loadavg_1_job': load1[0], 'loadavg_2_jobs': load2[0],
                'gravity_error_median_g': one['methods']['gravity']['median'],
                'gietzelt2008_error_median_g': one['methods']['gietzelt2008']['median'],
                'streaming_error_median_g': one['methods']['streaming']['median'],
            })
            shutil.copy(work / 'jobs1' / 'errors.png', work / 'errors.png')
            if args.no_dask:
                res.skip('dask', '--no-dask')
                return
            try:
                from accel_selfcal.cohort import local_cluster
                cluster = local_cluster(2)
            except ImportError as exc:
                res.skip('dask', f'distributed is not installed ({exc})')
                return
            try:
                dask, wall_dask, load_d = phase('dask', scheduler=cluster.scheduler_address)
            finally:
                cluster.close()
            same = comparable(dask) == comparable(one) and dask['methods'] == one['methods']
            _log(f'dask LocalCluster of 2 worker processes: {wall_dask:.1f} s wall; rows '
                 f'identical to the 1-job run: {same}')
            res.figures.update({'wall_s_dask_2_workers': round(wall_dask, 2),
                                'dask_rows_identical': same,
                                'loadavg_dask': load_d[0],
                                'dask_engine': dask['engine']})
            summary_line = {k: dask[k] for k in ('recordings', 'ok', 'failed', 'engine')}
            _log('dask summary: ' + json.dumps(summary_line))
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == '__main__':
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    main()
