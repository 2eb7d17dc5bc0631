"""One way figures get into the docs: every bench writes its result file through this.

Usage in a bench script::

    from _results import Results
    with Results('bench_core') as res:      # tees stdout into docs/results/bench_core.txt
        print('batch: 40.0 M samples/s')
        res.figures['batch_samples_per_s'] = 40.0e6
    # on exit: docs/results/bench_core.json holds the figures and the run's metadata, and
    # the closing JSON line (figures + meta) is printed on stdout.

Each result file starts with the command, the commit, the UTC date, the load average and the
machine's cores, so a figure quoted in the README can be traced to the run that made it
(test/test_figures.py checks that they agree). ``ACCEL_SELFCAL_RESULTS_DIR`` redirects the
files (tests use a temporary folder); ``--no-results`` on a bench's command line (handled by
the bench) or ``ACCEL_SELFCAL_RESULTS_DIR=-`` writes none.
"""
import datetime
import io
import json
import math
import os
import pathlib
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _proc import loadavg  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_DIR = REPO / 'docs' / 'results'


def _commit():
    try:
        out = subprocess.run(['git', '-C', str(REPO), 'rev-parse', '--short=12', 'HEAD'],
                             capture_output=True, text=True, timeout=10)
        # result files themselves do not make a run dirty (a bench rewrites them)
        dirty = subprocess.run(['git', '-C', str(REPO), 'status', '--porcelain',
                                '--untracked-files=no', '--', '.', ':!docs/results'],
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    commit = out.stdout.strip() or 'unknown'
    return commit + ('-dirty' if dirty.stdout.strip() else '')


def _local(arg):
    """Return a command-line word as a result file keeps it: a path outside the repository
    (a scratch folder of this machine's) by its last part alone, ``.../NAME``."""
    if not os.path.isabs(arg):
        return arg
    here = os.path.abspath(os.getcwd())
    inside = os.path.commonpath([here, os.path.abspath(arg)]) == here
    return os.path.relpath(arg, here) if inside else '.../' + os.path.basename(arg.rstrip('/'))


def run_meta():
    """Return the metadata every result file carries (command, commit, date, load, cores)."""
    load = loadavg()
    return {
        'command': ' '.join([os.path.relpath(sys.argv[0], os.getcwd())]
                            + [_local(arg) for arg in sys.argv[1:]]),
        'commit': _commit(),
        'date_utc': datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ'),
        'loadavg': load,
        'cores': os.cpu_count(),
    }


def _clean(value):
    """Make ``value`` JSON-safe: NaN/inf become None, numpy scalars plain numbers."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, 'item') and not isinstance(value, (str, bytes)):
        try:
            value = value.item()
        except (TypeError, ValueError):
            pass
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class _Tee(io.TextIOBase):
    def __init__(self, *streams):
        self._streams = streams

    def write(self, text):
        for s in self._streams:
            s.write(text)
        return len(text)

    def flush(self):
        for s in self._streams:
            s.flush()


class Results:
    """Tee a bench's stdout into ``docs/results/<name>.txt`` and its figures into ``.json``.

    ``figures`` is a dict the bench fills; ``skipped`` a list of what it left out and why
    (printed and stored, so a run without ../shared/data says what it did not measure).
    """

    def __init__(self, name, directory=None, enabled=True):
        self.name = name
        env = os.environ.get('ACCEL_SELFCAL_RESULTS_DIR')
        self.enabled = enabled and env != '-'
        self.directory = pathlib.Path(directory or env or DEFAULT_DIR)
        self.figures = {}
        self.skipped = []
        self.meta = run_meta()
        self._buffer = io.StringIO()
        self._stdout = None

    def skip(self, what, why):
        """Record (and print) that ``what`` was not measured, with the reason."""
        self.skipped.append({'what': what, 'why': why})
        print(f'skipped: {what}: {why}')

    def report(self, figures):
        """Print each of ``figures`` as a line ``key: value`` and add them to ``figures``."""
        for key, value in figures.items():
            print(f'{key}: {value}')
        self.figures.update(figures)

    def __enter__(self):
        self._stdout = sys.stdout
        sys.stdout = _Tee(self._stdout, self._buffer)
        m = self.meta
        print(f"# {m['command']} | commit {m['commit']} | {m['date_utc']} | "
              f"load {' '.join(f'{v:.2f}' for v in m['loadavg'])} | {m['cores']} cores")
        return self

    def __exit__(self, exc_type, exc, tb):
        self.meta['loadavg_end'] = run_meta()['loadavg']
        record = {'name': self.name, 'meta': self.meta, 'figures': _clean(self.figures),
                  'skipped': self.skipped}
        if exc_type is None:
            print(json.dumps(_clean(dict(self.figures, skipped=[s['what'] for s in self.skipped])),
                             sort_keys=True))
        sys.stdout = self._stdout
        if exc_type is None and self.enabled:
            self.directory.mkdir(parents=True, exist_ok=True)
            (self.directory / f'{self.name}.txt').write_text(self._buffer.getvalue())
            (self.directory / f'{self.name}.json').write_text(
                json.dumps(record, indent=1, sort_keys=True) + '\n')
        return False


def bench_main(name, doc, fill, argv=None):
    """The command line of a bench whose one option is ``--no-results``; return 0.

    Parses ``argv`` (the description: the first line of ``doc``), then runs ``fill(res)``
    inside ``Results(name)``.
    """
    import argparse
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument('--no-results', action='store_true', help='write no result file')
    args = parser.parse_args(argv)
    with Results(name, enabled=not args.no_results) as res:
        fill(res)
    return 0
