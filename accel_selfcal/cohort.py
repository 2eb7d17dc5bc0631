"""Cohort runs: ``evaluate`` or ``calibrate`` over many recordings, in parallel, resumable.

A cohort is a directory, a glob or a list file of recordings (or several of them on the
command line). Each recording goes through the command's own one-recording code path
(``tools/evaluate.py`` or ``tools/calibrate.py`` ``run`` with ``--json``), in a pool of
worker processes (``--jobs``, default the cores) or on a Dask distributed cluster
(``--scheduler ADDRESS``). One row per recording is written to ``ROWS/<key>.json`` as soon
as it is known, the key being the recording's content hash and the settings' hash, so a
second run over the same summary folder (an interrupted one included) reuses every row
already written and computes only the rest. A recording that cannot be read or
calibrated gives a row with its reason; the run fails (exit 3) only when every recording
does.

Isolation (docs/faults.md): each local worker is a process of its own that takes one task
at a time, so a worker killed by a signal (a crash in a library, the OOM killer) fails
only the recording it was running (``error_kind: worker``, the signal named), never the
others, whatever ``--jobs`` (1 included: the parent never runs a recording itself). Workers
die with the parent (``PR_SET_PDEATHSIG``, and they stop at the end of their pipe), so a
``kill -9`` of the parent leaves no orphans. A cached row is used only when it is a
well-formed row of this key whose ``row_sha256`` matches its content, in this user's
file, read without following a symlink; anything else is computed again.

The summary (docs/cohort.md): ``summary.txt`` (the table also printed), ``cohort.json``
(one object, ``rows`` one per recording) and ``errors.png`` (the error distribution per
method). No rclpy here; Dask is imported only for ``--scheduler``.
"""
import argparse
import contextlib
import glob
import hashlib
import io
import json
import math
import os
import signal
import stat
import sys
import time
from pathlib import Path
from typing import Any, Iterable, Iterator, Optional, Sequence, TextIO, Union

#: Version of the row and summary schema (docs/cohort.md).
SCHEMA_VERSION = 1
#: File suffixes taken as recordings when a directory is scanned.
RECORDING_SUFFIXES = ('.mcap', '.db3', '.npy', '.npz', '.parquet', '.cwa', '.gt3x',
                      '.bin') + tuple(
    text + packed for text in ('.csv', '.tsv') for packed in ('', '.gz', '.xz', '.bz2', '.zst'))
#: Suffixes of a list file (one recording per line, ``#`` comments); ``@FILE`` names a
#: list file of any name (``.txt`` alone is a CSV recording to the loaders).
LIST_SUFFIXES = ('.list', '.lst')
#: Arguments of the cohort itself: not part of a recording's settings.
_COHORT_ARGS = ('jobs', 'summary', 'scheduler', 'force', 'more_bags', 'json', 'plot', 'bag',
                'out', '_run', 'command', 'cohort_item')
_HASH_BLOCK = 1 << 20

#: A path as the cohort takes it (``str`` or ``pathlib.Path``).
StrPath = Union[str, 'os.PathLike[str]']
#: A row (``ROWS/<key>.json``, one of ``cohort.json``'s ``rows``) and a task of one recording.
Row = dict[str, Any]
Task = dict[str, Any]


class CohortError(ValueError):
    """A cohort that cannot be run (no recording found, a bad option): exit 2."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the cohort options on a ``evaluate``/``calibrate`` parser."""
    parser.add_argument('more_bags', nargs='*', metavar='MORE',
                        help='more recordings, directories, globs or list files: a cohort')
    group = parser.add_argument_group(
        'cohort', 'BAG may be a directory of recordings, a glob or a list file (.list, '
        'or @FILE); '
        'then every recording is run and one summary written (docs/cohort.md)')
    group.add_argument('--jobs', type=_positive_int, default=None, metavar='N',
                       help='worker processes (default: the cores)')
    group.add_argument('--summary', metavar='DIR', default=None,
                       help='summary folder: rows, summary.txt, cohort.json, errors.png '
                            '(default: ./cohort_<command>)')
    group.add_argument('--scheduler', metavar='ADDRESS', default=None,
                       help='run on this Dask distributed scheduler (tcp://host:port) '
                            'instead of local processes (pip install accel_selfcal[dask])')
    group.add_argument('--force', action='store_true',
                       help='recompute every recording (default: reuse rows already written)')


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def wanted(args: argparse.Namespace) -> bool:
    """Return whether ``args`` ask for a cohort rather than one recording."""
    if getattr(args, 'cohort_item', False):
        return False
    if args.more_bags or args.jobs is not None or args.scheduler or args.summary:
        return True
    return _is_collection(args.bag)


def _list_path(item):
    """Return the list file ``item`` names (``@FILE`` or a list suffix), or None."""
    text = str(item)
    if text.startswith('@') and len(text) > 1:
        return Path(text[1:])
    path = Path(text)
    return path if path.suffix.lower() in LIST_SUFFIXES and path.is_file() else None


def _is_collection(item):
    if _list_path(item) is not None:
        return True
    path = Path(item)
    if path.exists():
        if path.is_dir():
            return not is_recording_dir(path)
        return path.suffix.lower() in LIST_SUFFIXES
    return glob.has_magic(str(item))


def is_recording_dir(path: StrPath) -> bool:
    """Return whether a directory is one recording (a rosbag2 bag: it has metadata.yaml)."""
    return (Path(path) / 'metadata.yaml').is_file()


def expand(items: Sequence[StrPath]) -> list[str]:
    """Return the recordings named by ``items`` (paths, directories, globs, list files).

    A directory that is a bag is one recording; any other directory is scanned (recursively)
    for bags and files ending in :data:`RECORDING_SUFFIXES`. A list file (``@FILE``, or a
    name ending in :data:`LIST_SUFFIXES`) names one recording per line (relative to the
    list's folder; ``#`` starts a comment). A path that
    does not exist is kept, so it gets a row saying so. Order: as given, each directory
    and glob sorted; duplicates once.

    Raises
    ------
    CohortError
        When nothing is found.
    """
    out = []
    for item in items:
        out.extend(_expand_one(str(item)))
    unique = list(dict.fromkeys(out))   # the first of each, in order
    if not unique:
        raise CohortError(f'no recording found in {", ".join(map(str, items))}')
    return unique


def _expand_one(item: str) -> list[str]:
    listing = _list_path(item)
    if listing is not None:
        if not listing.is_file():
            raise CohortError(f'no list file {listing}')
        return _read_list(listing)
    path = Path(item)
    if path.is_dir():
        return [str(path)] if is_recording_dir(path) else _scan(path)
    if path.is_file():
        return [str(path)]
    if glob.has_magic(item):
        found: list[str] = []
        for hit in sorted(glob.glob(item)):
            hit_path = Path(hit)
            found.extend([hit] if hit_path.is_file() or is_recording_dir(hit_path)
                         else _scan(hit_path))
        if not found:
            raise CohortError(f'the glob {item!r} matches nothing')
        return found
    return [str(path)]  # missing: a row will say so


def _scan(folder):
    found = []
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        root_path = Path(root)
        keep_dirs = []
        for d in dirs:
            if d.startswith('.') or (root_path / d / 'rows').is_dir() and \
                    (root_path / d / 'cohort.json').exists():
                continue  # hidden, or a cohort summary folder
            if is_recording_dir(root_path / d):
                found.append(str(root_path / d))
            else:
                keep_dirs.append(d)
        dirs[:] = keep_dirs
        found.extend(str(root_path / f) for f in sorted(files)
                     if not f.startswith('.') and f.lower().endswith(RECORDING_SUFFIXES))
    return found


def _read_list(path):
    out = []
    for line in path.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        entry = Path(line).expanduser()
        if not entry.is_absolute():
            entry = path.parent / entry
        out.extend(_expand_one(str(entry)))
    return out


# -- where --apply writes each recording ---------------------------------------------------
def recording_name(path: StrPath) -> str:
    """Return a recording's NAME: its file name without the suffix that makes it one.

    Only a suffix of :data:`RECORDING_SUFFIXES` goes (``.csv.gz`` whole), so a dotted name
    keeps its dots (``P01_2024.05.01.csv.gz``: ``P01_2024.05.01``); a bag folder keeps its
    name.
    """
    name = Path(path).name or str(path)
    lower = name.lower()
    for suffix in RECORDING_SUFFIXES:   # (none ends another: at most one matches)
        if lower.endswith(suffix) and len(name) > len(suffix):
            return name[:-len(suffix)]
    return name


def apply_targets(target: StrPath, paths: Sequence[StrPath]
                  ) -> tuple[list[str], dict[str, str], list[str]]:
    """Plan a cohort's ``--apply``: ``(recordings kept, {recording: its output}, left out)``.

    ``target`` is a folder (each recording's ``NAME.calibrated.parquet`` in it) or a pattern
    with ``{name}`` (``out/{name}.csv.gz``); NAME is :func:`recording_name`. Where several
    recordings would share a NAME, each of them is named by its path below the folder they
    all lie in, its folders joined by ``__`` (``s1/a.csv``, ``s2/a.csv``: ``s1__a``,
    ``s2__a``), and where that still clashes (``a.csv`` beside ``a.csv.gz``) by its whole
    file name (``a.csv``, ``a.csv.gz``): no two recordings write one file. A recording that
    is this run's output (found below the folder, or another recording's output: a run
    before wrote it into the scanned folder) is left out, not calibrated again.

    Raises
    ------
    CohortError
        A name that is no output format, a file name without ``{name}`` (one file cannot
        hold every recording), or a recording that would be written over by its output.
    """
    from accel_selfcal.signal_out import OutputError, output_format
    text = str(target)
    pattern = '{name}' in text
    if pattern:
        try:
            output_format(text.replace('{name}', 'NAME'))
        except OutputError as exc:
            raise CohortError(str(exc)) from None
    folder = None if pattern else Path(text)
    if folder is not None and not folder.is_dir():
        try:
            fmt = output_format(folder)[0]
        except OutputError:
            fmt = None
        if fmt is not None and folder.suffix:
            raise CohortError(f'--apply {text}: a cohort writes one file per recording: name '
                              f"a folder, or a pattern with {{name}} ('out/{{name}}"
                              f"{''.join(folder.suffixes)}')")
    resolved_folder = folder.resolve() if folder is not None else None
    # (each path resolved once; compared by resolved name in sets, not pair by pair)
    resolved = {str(p): Path(p).resolve() for p in paths}

    def plan(kept):
        names = _unique_names(kept, resolved)
        return {p: text.replace('{name}', names[p]) if pattern
                else os.path.join(text, f'{names[p]}.calibrated.parquet') for p in kept}
    first = plan(list(resolved))
    outputs: dict[str, list[str]] = {}
    for p, out in first.items():
        outputs.setdefault(str(Path(out).resolve()), []).append(p)
    left_out = [p for p in first
                if (resolved_folder is not None and resolved_folder in resolved[p].parents)
                or any(q != p for q in outputs.get(str(resolved[p]), ()))]
    dropped = set(left_out)
    kept = [p for p in first if p not in dropped]
    targets = plan(kept)
    inputs = {str(resolved[p]) for p in kept}
    for p, out in targets.items():
        if str(Path(out).resolve()) in inputs:
            raise CohortError(f'--apply {text}: {p} would be written to {out}, which is a '
                              'recording of this run; name another folder or pattern')
    return kept, targets, left_out


def _unique_names(paths, resolved=None):
    """Return each recording's NAME, made longer where two would be the same (see above).

    ``resolved``: each path's resolved form, where the caller has it.
    """
    if not paths:
        return {}
    resolved = resolved or {p: Path(p).resolve() for p in paths}
    root = Path(os.path.commonpath([str(resolved[p].parent) for p in paths]))

    def below(p, name):
        rel = resolved[p].parent.relative_to(root)
        return '__'.join(rel.parts + (name,))
    levels = (lambda p: recording_name(p), lambda p: below(p, recording_name(p)),
              lambda p: below(p, Path(p).name))
    names = {p: levels[0](p) for p in paths}
    for level in levels[1:]:
        counts: dict[str, int] = {}
        for name in names.values():
            counts[name] = counts.get(name, 0) + 1
        clashing = [p for p, name in names.items() if counts[name] > 1]
        if not clashing:
            break
        for p in clashing:
            names[p] = level(p)
    seen: dict[str, str] = {}
    for p, name in names.items():
        if name in seen:   # the same file by two spellings
            raise CohortError(f'{seen[name]} and {p} would write the same --apply output '
                              f'({name}): name each recording once')
        seen[name] = p
    return names


def content_hash(path: StrPath) -> str:
    """Return the SHA-256 (hex) of a recording's content: a file's bytes, or a folder's files.

    A folder hashes each file's relative path and bytes in sorted order, so renaming or
    moving the recording keeps its hash and any change of its data changes it.

    Raises
    ------
    OSError
        When the recording cannot be read.
    """
    path = Path(path)
    digest = hashlib.sha256()
    if path.is_dir():
        for file in sorted(p for p in path.rglob('*') if p.is_file()):
            digest.update(str(file.relative_to(path)).encode() + b'\0')
            _hash_file(digest, file)
    else:
        _hash_file(digest, path)
    return digest.hexdigest()


def _hash_file(digest, path):
    with open(path, 'rb') as handle:
        while True:
            block = handle.read(_HASH_BLOCK)
            if not block:
                return
            digest.update(block)


def settings_of(args: argparse.Namespace) -> dict[str, Any]:
    """Return the settings that decide a row's result (every option but the cohort's own)."""
    out = {}
    for key, value in sorted(vars(args).items()):
        if key in _COHORT_ARGS or key.startswith('_') or callable(value):
            continue
        out[key] = value
    return out


def command_settings(command: str, argv: Sequence[str] = ()) -> dict[str, Any]:
    """Return the settings of ``command`` run with ``argv`` (its defaults without).

    What ``accel-selfcal COMMAND DIR ARGV...`` would use for each recording; for callers
    of :class:`Cohort` that do not come through the command line.
    """
    import importlib
    module = importlib.import_module(f'accel_selfcal.tools.{command}')
    parser = argparse.ArgumentParser(add_help=False)
    module.add_arguments(parser)
    return settings_of(parser.parse_args(['-'] + list(argv)))


def settings_hash(command: str, settings: dict[str, Any]) -> str:
    """Return a short hash of the command, the settings and the package version."""
    from accel_selfcal import __version__
    text = json.dumps({'command': command, 'settings': settings, 'version': __version__,
                       'schema': SCHEMA_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# -- one recording (runs in a worker process) --------------------------------------------
def run_one(task: Task) -> Row:
    """Run one recording through the command's own code path; return its row (a dict).

    ``task`` is ``{'command', 'path', 'settings', 'content_sha256', 'key'}``. Never raises:
    an error becomes the row's ``status: failed`` with ``error`` (the reason) and
    ``error_kind`` (``unreadable``: exit 2 of the one-recording command; ``insufficient``:
    exit 3; ``crash``: anything else, with the exception's type).
    """
    os.environ['ACCEL_SELFCAL_PROGRESS'] = '0'  # no worker draws a bar of its own
    t0 = time.perf_counter()
    row = {'recording': task['path'], 'name': _name(task['path']),
           'content_sha256': task['content_sha256'], 'key': task['key'],
           'command': task['command'], 'status': 'ok', 'error': None, 'error_kind': None,
           'exit': 0, 'worker_pid': os.getpid()}
    try:
        result = _call_tool(task['command'], task['path'], task['settings'],
                            task.get('apply'))
        row['result'] = result
    except Exception as exc:  # noqa: BLE001 - one bad recording is one row, never a failed run
        from accel_selfcal.core.errors import InsufficientDataError
        from accel_selfcal.signal_out import OutputError
        if isinstance(exc, InsufficientDataError):
            kind, code = 'insufficient', 3
        elif isinstance(exc, OutputError):   # the output's fault: not the recording's
            kind, code = 'output', 2
        elif isinstance(exc, (OSError, ValueError, EOFError)):
            kind, code = 'unreadable', 2
        else:
            kind, code = 'crash', 1
        reason = str(exc).strip() or type(exc).__name__
        if kind == 'crash':
            reason = f'{type(exc).__name__}: {reason}'
        row.update(status='failed', error=reason, error_kind=kind, exit=code, result=None)
    row['seconds'] = round(time.perf_counter() - t0, 4)
    row.update(_figures(task['command'], row.get('result')))
    return row


def _call_tool(command, path, settings, target=None):
    """Return the one JSON object the ``command --json`` prints for one recording.

    ``target``: its ``--apply`` output (:func:`apply_targets`; planned here for a lone
    recording where the settings have ``apply`` and no target is given).
    """
    import importlib
    module = importlib.import_module(f'accel_selfcal.tools.{command}')
    parser = argparse.ArgumentParser(add_help=False)
    module.add_arguments(parser)
    args = parser.parse_args([str(path)] + (['--method', settings['method']]
                                            if command == 'calibrate' else []))
    for key, value in settings.items():
        setattr(args, key, value)
    args.bag = str(path)
    args.json = True
    args.cohort_item = True
    if hasattr(args, 'plot'):
        args.plot = None
    if hasattr(args, 'out'):
        args.out = None
    if getattr(args, 'apply', None):   # a folder (or a {name} pattern): one file each
        if target is None:
            target = apply_targets(args.apply, [str(path)])[1][str(path)]
        Path(target).parent.mkdir(parents=True, exist_ok=True)
        args.apply = target
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        status = module.run(args)
    if status:
        raise RuntimeError(f'{command} exited with status {status}')
    text = buffer.getvalue().strip().splitlines()
    if not text:
        raise RuntimeError(f'{command} printed no JSON')
    return json.loads(text[-1])


def _name(path):
    return Path(path).name or str(path)


def _figures(command, result):
    """Return the row's flat figures taken from the one-recording JSON."""
    out: dict[str, Any] = {'samples': None, 'duration_s': None, 'errors_g': {}}
    if not result:
        return out
    out['samples'] = result.get('samples')
    if command == 'evaluate':
        out['duration_s'] = result.get('duration_s')
        out['error_against'] = None
        out['method_errors'] = {}
        for method, entry in (result.get('methods') or {}).items():
            value, against = _method_error(entry)
            out['errors_g'][method] = value
            if entry and entry.get('error'):
                out['method_errors'][method] = entry['error']
            if against and out['error_against'] is None:
                out['error_against'] = against
    else:
        true = result.get('true_calibration')
        out['method'] = result.get('method')
        out['offset'] = result.get('offset')
        out['sensitivity'] = result.get('sensitivity')
        rate, samples = result.get('rate_hz'), result.get('samples')
        if rate and samples:   # the samples over the rate (a recording's gaps not counted)
            out['duration_s'] = samples / rate
        out['still_error_g'] = still_errors(result)
        if true:
            off = [abs(a - b) for a, b in zip(result['offset'], true['offset'])]
            gain = [abs(a / b - 1.0) for a, b in zip(result['sensitivity'],
                                                     true['sensitivity'])]
            out['offset_error_counts'] = max(off)
            out['sensitivity_error'] = max(gain)
            # The error of the map in g at rest, worst axis: |offset error| / sensitivity
            # plus the gain error at 1 g.
            out['errors_g'][result.get('method')] = max(
                o / abs(s) + g for o, s, g in zip(off, true['sensitivity'], gain))
    return out


def still_errors(result: dict[str, Any]) -> Optional[dict[str, Optional[float]]]:
    """Return ``{'before', 'after'}``: a ``calibrate`` result's still-window error (g).

    With the prior and with the map: the gravity fit's own (``info.error_before_g`` /
    ``error_after_g``, over the still windows it used), else ``--apply``'s (actipy's
    ``error_before_mg`` / ``error_after_mg``); None without either. No truth is needed:
    it is how far the still windows' norms are from 1 g, the figure a real recording
    can give.
    """
    info = result.get('info') or {}
    before, after = info.get('error_before_g'), info.get('error_after_g')
    if before is None or after is None:
        mg_before, mg_after = result.get('error_before_mg'), result.get('error_after_mg')
        if mg_before is None or mg_after is None:
            return None
        before, after = mg_before / 1000.0, mg_after / 1000.0
    return {'before': float(before), 'after': float(after)}


def _method_error(entry):
    """Return ``(error in g, against)`` of one evaluate method: truth, else reference."""
    if not entry or entry.get('error'):
        return None, None
    for key, against in (('error_vs_truth_g', 'truth'), ('error_vs_reference_g', 'reference'),
                         ('still_window_error_g', 'still windows')):
        value = entry.get(key)
        if value is not None:
            return value, against
    return None, None


# -- the cohort ---------------------------------------------------------------------------
class Cohort:
    """A cohort run: the recordings, where the rows go, and how they are computed.

    Parameters
    ----------
    command : {'evaluate', 'calibrate'}
    paths : list of str
        The recordings (see :func:`expand`).
    settings : dict
        The one-recording options (see :func:`settings_of`).
    summary_dir : str or Path
        The summary folder; rows go to its ``rows/``.
    jobs : int
        Worker processes (local runs).
    scheduler : str, optional
        A Dask distributed scheduler address; None runs local processes.
    force : bool
        Recompute rows already written.
    progress : bool or None
        Draw a bar on standard error (None: when it is a terminal).
    """

    def __init__(self, command: str, paths: Iterable[StrPath], settings: dict[str, Any],
                 summary_dir: StrPath, jobs: Optional[int] = None,
                 scheduler: Optional[str] = None, force: bool = False,
                 progress: Optional[bool] = None, stream: Optional[TextIO] = None) -> None:
        if command not in ('evaluate', 'calibrate'):
            raise CohortError(f'no cohort run for {command!r}')
        self.command = command
        self.paths = list(paths)
        self.settings = dict(settings)
        self.summary_dir = Path(summary_dir)
        self.rows_dir = self.summary_dir / 'rows'
        self.jobs = int(jobs or default_jobs())
        self.scheduler = scheduler
        self.force = bool(force)
        self.progress = progress
        self.stream = sys.stderr if stream is None else stream
        #: Each recording's ``--apply`` output (planned before any work: no two write one
        #: file), and the recordings left out as this run's own outputs.
        self.targets: dict[str, str] = {}
        self.left_out: list[str] = []
        if command == 'calibrate' and self.settings.get('apply'):
            kept, self.targets, self.left_out = apply_targets(self.settings['apply'],
                                                              self.paths)
            self.paths = [p for p in kept]
            if not self.paths:
                raise CohortError(f'no recording left: every one is an output of --apply '
                                  f'{self.settings["apply"]}')
        self.settings_key = settings_hash(command, self.settings)
        self.computed = 0
        self.reused = 0
        #: Cached rows found damaged (not a row of their key): computed again.
        self.rejected = 0

    # -- tasks and rows ---------------------------------------------------------------------
    def tasks(self) -> tuple[dict[int, Row], list[tuple[int, Task]]]:
        """Return ``(rows known without computing, tasks to compute)`` in input order.

        A recording that cannot be hashed (missing, unreadable) gets its failed row here.
        """
        known: dict[int, Row] = {}
        todo: list[tuple[int, Task]] = []
        for index, path in enumerate(self.paths):
            try:
                digest = content_hash(path)
            except OSError as exc:
                known[index] = self._unreadable_row(path, exc)
                continue
            target = self.targets.get(str(path))
            key = f'{digest[:24]}-{self.settings_key}'
            if target is not None:   # the output's place decides the row too
                key += '-' + hashlib.sha256(str(Path(target).resolve()).encode()).hexdigest()[:8]
            cached = None if self.force else self._load_row(key)
            if cached is not None and target is not None and not _written(cached, target):
                cached = None   # its output was removed or replaced since: written again
            if cached is not None:
                cached = dict(cached, recording=str(path), name=_name(path), cached=True)
                known[index] = cached
                continue
            task = {'command': self.command, 'path': str(path), 'settings': self.settings,
                    'content_sha256': digest, 'key': key}
            if target is not None:
                task['apply'] = target
            todo.append((index, task))
        return known, todo

    def _unreadable_row(self, path, exc):
        reason = exc.strerror or str(exc) if isinstance(exc, OSError) else str(exc)
        row = {'recording': str(path), 'name': _name(path), 'content_sha256': None,
               'key': None, 'command': self.command, 'status': 'failed',
               'error': f'cannot read {path}: {reason}', 'error_kind': 'unreadable',
               'exit': 2, 'result': None, 'seconds': 0.0, 'cached': False}
        row.update(_figures(self.command, None))
        return row

    def _row_path(self, key):
        return self.rows_dir / f'{key}.json'

    def _load_row(self, key):
        """Return the cached row of ``key``, or None (absent, or not to be trusted)."""
        text = _read_own_file(self._row_path(key))
        if text is None:
            return None
        try:
            row = json.loads(text, parse_constant=_refuse_constant)
        except (ValueError, RecursionError):
            row = None
        if not valid_row(row, key, self.command) or row.pop('row_sha256', None) != \
                _row_digest(row):
            self.rejected += 1
            return None
        return row

    def _store_row(self, row):
        """Write one row atomically (temporary file, fsync, rename)."""
        if not row.get('key') or row.get('error_kind') in ('worker', 'output'):
            return  # not a result of the recording: computed again next time
        self.rows_dir.mkdir(parents=True, exist_ok=True)
        stored = {k: v for k, v in row.items() if k not in ('cached', 'row_sha256')}
        stored['row_sha256'] = _row_digest(stored)   # a changed byte is never reused
        _atomic_write(self._row_path(row['key']),
                      json.dumps(stored, allow_nan=False, sort_keys=True))

    # -- running ---------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Compute what is missing, write the summary, and return it (a dict)."""
        from accel_selfcal.progress import Progress

        t0 = time.perf_counter()
        for folder in (self.summary_dir, self.rows_dir):
            _check_own_folder(folder)
        known, todo = self.tasks()
        self.reused = sum(1 for r in known.values() if r.get('cached'))
        if self.rejected:
            self.stream.write(f'{self.command} cohort: {self.rejected} cached row(s) in '
                              f'{self.rows_dir} damaged: computed again\n')
        if self.left_out:
            self.stream.write(f'{self.command} cohort: {len(self.left_out)} file(s) left out, '
                              f'outputs of --apply {self.settings["apply"]}: '
                              + ', '.join(self.left_out[:3])
                              + (' ...' if len(self.left_out) > 3 else '') + '\n')
        rows = dict(known)
        label = f'{self.command} cohort'
        with Progress(len(self.paths), label, stream=self.stream,
                      enabled=self.progress) as bar:
            bar.update(len(known))
            for index, row in self._compute(todo):
                row['cached'] = False
                self._store_row(row)
                rows[index] = row
                self.computed += 1
                bar.update(1)
        ordered = [rows[i] for i in range(len(self.paths))]
        summary = self.summarise(ordered, time.perf_counter() - t0)
        self.write_summary(summary)
        self.stream.write(
            f'{label}: {len(ordered)} recordings, {summary["ok"]} ok, {summary["failed"]} '
            f'failed; {self.computed} computed, {self.reused} reused in '
            f'{summary["wall_s"]:.1f} s; summary in {self.summary_dir}\n')
        self.stream.flush()
        return summary

    def _compute(self, todo):
        """Yield ``(index, row)`` as rows arrive (any order)."""
        if not todo:
            return
        if self.scheduler:
            yield from self._compute_dask(todo)
        else:
            yield from compute_isolated(todo, self.jobs)

    def _compute_dask(self, todo):
        """Yield ``(index, row)`` from a Dask distributed cluster (``run_one`` on its workers)."""
        try:
            from distributed import as_completed, Client
        except ImportError as exc:
            raise CohortError('--scheduler needs Dask: pip install "accel_selfcal[dask]" '
                              f'({exc})') from None
        try:
            client = Client(self.scheduler, timeout=30, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise CohortError(f'cannot reach the Dask scheduler {self.scheduler}: {exc}') \
                from None
        try:
            futures = {}
            for index, task in todo:
                future = client.submit(run_one, task, key=f'accel-selfcal-{task["key"]}-'
                                       f'{index}', pure=False, retries=1)
                futures[future] = (index, task)
            for future in as_completed(list(futures), loop=client.loop):
                index, task = futures[future]
                try:
                    yield index, future.result()
                except Exception as exc:  # noqa: BLE001 - a lost worker is that row's error
                    yield index, _worker_row(task, exc)
        finally:
            client.close()

    # -- the summary -----------------------------------------------------------------------
    def summarise(self, rows: list[Row], wall_s: float) -> dict[str, Any]:
        """Return the summary object (``cohort.json``) of the rows."""
        ok = [r for r in rows if r['status'] == 'ok']
        methods: dict[str, list[Optional[float]]] = {}
        for row in ok:
            for method, value in (row.get('errors_g') or {}).items():
                methods.setdefault(method, []).append(value)
        stats = {m: _stats(v) for m, v in methods.items()}
        still = [r['still_error_g'] for r in ok if r.get('still_error_g')]
        return {
            'schema': 'accel_selfcal/cohort', 'version': SCHEMA_VERSION,
            'command': self.command, 'settings': _jsonable(self.settings),
            'settings_key': self.settings_key,
            'recordings': len(rows), 'ok': len(ok), 'failed': len(rows) - len(ok),
            'computed': self.computed, 'reused': self.reused,
            'engine': 'dask' if self.scheduler else 'processes',
            'scheduler': self.scheduler, 'jobs': None if self.scheduler else self.jobs,
            'wall_s': round(wall_s, 3),
            'hours_of_data': round(sum(r.get('duration_s') or 0.0 for r in ok) / 3600.0, 4),
            'methods': stats,
            'still_window_error_g': {'before': _stats([e['before'] for e in still]),
                                     'after': _stats([e['after'] for e in still])},
            'left_out': list(self.left_out),
            'summary_dir': str(self.summary_dir),
            'files': {'table': str(self.summary_dir / 'summary.txt'),
                      'json': str(self.summary_dir / 'cohort.json'),
                      'plot': str(self.summary_dir / 'errors.png')},
            'rows': rows,
        }

    def write_summary(self, summary: dict[str, Any]) -> None:
        """Write summary.txt, cohort.json and errors.png into the summary folder."""
        self.summary_dir.mkdir(parents=True, exist_ok=True)
        _atomic_write(self.summary_dir / 'summary.txt', format_table(summary))
        _atomic_write(self.summary_dir / 'cohort.json',
                      json.dumps(summary, allow_nan=False, indent=1) + '\n')
        from accel_selfcal.cohort_plots import plot_cohort
        plot_cohort(summary, self.summary_dir / 'errors.png')


def local_cluster(workers: int = 2) -> Any:
    """Return a Dask LocalCluster of ``workers`` processes that listens on loopback only.

    One thread per worker (a recording's run redirects that process's standard output),
    the scheduler, its HTTP server and every worker and nanny on 127.0.0.1 with random
    ports, no worker dashboard. ``cluster.scheduler_address`` is what ``--scheduler``
    takes; close it with ``cluster.close()``.
    """
    from distributed import LocalCluster
    return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                        host='127.0.0.1', dashboard_address='127.0.0.1:0',
                        worker_dashboard_address=None, silence_logs=40)


def _worker_row(task, exc):
    return _dead_worker_row(task, f'the worker process died: {type(exc).__name__}: {exc}')


def _dead_worker_row(task, reason):
    row = {'recording': task['path'], 'name': _name(task['path']),
           'content_sha256': task['content_sha256'], 'key': task['key'],
           'command': task['command'], 'status': 'failed', 'error': reason,
           'error_kind': 'worker', 'exit': 1, 'result': None, 'seconds': None}
    row.update(_figures(task['command'], None))
    return row


# -- isolated local workers ---------------------------------------------------------------
def compute_isolated(todo: Sequence[tuple[int, Task]],
                     jobs: int) -> Iterator[tuple[int, Row]]:
    """Yield ``(index, row)`` for ``todo`` from ``jobs`` worker processes, one task each.

    A worker that dies (a signal, ``os._exit``) fails only the task it held, with the
    signal or status in the row's error; a new worker takes the next task. The workers
    are forked (the modules already imported are shared), ignore SIGINT (the parent
    stops them), and are killed when the parent dies or this generator is closed.
    """
    import multiprocessing
    from multiprocessing.connection import Connection, wait
    from multiprocessing.context import BaseContext
    from multiprocessing.process import BaseProcess

    from accel_selfcal.core import kernels

    mp: BaseContext
    try:
        mp = multiprocessing.get_context('fork')
    except ValueError:   # no fork (not POSIX): each worker starts its own interpreter
        mp = multiprocessing.get_context('spawn')
    # a worker forked while numba loads in a thread (a calibrate just before, in this
    # process) would inherit its locks held and block on its first kernel
    kernels.finish_preload()
    pending = list(reversed(todo))
    busy: dict[Connection, tuple[BaseProcess, int, Task]] = {}   # -> (process, index, task)
    idle: list[tuple[BaseProcess, Connection]] = []              # (process, connection)
    try:
        while pending or busy:
            while pending and len(busy) < max(1, int(jobs)):
                if idle:
                    proc, conn = idle.pop()
                else:
                    conn, child = mp.Pipe()
                    proc = mp.Process(target=_worker_main,
                                      args=(child, os.getpid(), int(jobs) > 1),
                                      daemon=True)
                    _start_frozen(proc)
                    child.close()
                index, task = pending.pop()
                try:
                    conn.send(task)
                except OSError:   # died before it took the task: another one takes it
                    pending.append((index, task))
                    _reap(proc, conn)
                    continue
                busy[conn] = (proc, index, task)
            ready = wait(list(busy) + [p.sentinel for p, _, _ in busy.values()])
            for conn in [c for c in busy if c in ready
                         or busy[c][0].sentinel in ready]:
                proc, index, task = busy.pop(conn)
                row = None
                try:
                    if conn.poll():
                        row = conn.recv()
                except (EOFError, OSError):
                    row = None
                if row is None:
                    proc.join(5.0)
                    yield index, _dead_worker_row(task, _death_reason(proc))
                    _reap(proc, conn)
                    continue
                idle.append((proc, conn))
                yield index, row
    finally:
        for proc, conn in idle + [(p, c) for c, (p, _, _) in busy.items()]:
            _reap(proc, conn)


def _start_frozen(proc):
    """Start ``proc`` with every object of this process frozen out of the collector.

    A forked worker inherits this process's uncollected garbage: a ROS node nobody
    destroyed, say, whose finalizer joins DDS threads that only exist here. Collected in
    the worker, it crashed it (SIGSEGV inside the collector, seen in the test suite after
    the driver node's tests, as rclpy#328 describes). Frozen (``gc.freeze``, the pattern
    the gc module documents for fork), the worker's collector never visits what it
    inherited, and the parent collects it as before once it is unfrozen here. The pages
    of the inherited objects also stay shared: the worker's collections never write them.
    """
    import gc
    gc.freeze()
    try:
        proc.start()
    finally:
        gc.unfreeze()


def _worker_main(conn, parent, one_core=False):
    """Run tasks from ``conn`` until it closes (a worker); die with the parent.

    ``one_core``: one of several workers, whose processes fill the cores; Arrow's reads
    then decode on one thread instead of a pool as wide as the machine.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    if one_core:
        _one_arrow_thread()
    try:
        sys.stdout.flush()
        os.dup2(2, 1)   # whatever a library prints never lands in the parent's --json
    except OSError:
        pass
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            os._exit(0)
        row = run_one(task)
        try:
            conn.send(row)
        except (OSError, ValueError):
            os._exit(0)


def _one_arrow_thread():
    """Size Arrow's CPU pool to one thread, now or (not imported yet) when it is imported."""
    os.environ['OMP_NUM_THREADS'] = '1'   # Arrow's pool takes its size from it at import
    arrow = sys.modules.get('pyarrow')
    if arrow is not None:
        arrow.set_cpu_count(1)


def _die_with_parent(parent):
    """Ask the kernel for SIGKILL when the parent dies (Linux); exit if it already has."""
    if sys.platform.startswith('linux'):
        import ctypes
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)    # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:
        os._exit(0)


def _death_reason(proc):
    code = proc.exitcode
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f'signal {-code}'
        return (f'the worker process running this recording was killed by {name} '
                f'(the recording was not read; the other recordings are not affected)')
    return (f'the worker process running this recording exited with status {code} '
            f'before it gave a row')


def _reap(proc, conn):
    try:
        conn.close()
    except OSError:
        pass
    if proc.is_alive():
        proc.kill()
    proc.join(5.0)


def _stats(values):
    """Return n, mean, median, p90 and max of the finite values (None where empty)."""
    import numpy as np
    arr = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if arr.size == 0:
        return {'n': 0, 'mean': None, 'median': None, 'p90': None, 'max': None}
    return {'n': int(arr.size), 'mean': float(arr.mean()), 'median': float(np.median(arr)),
            'p90': float(np.percentile(arr, 90)), 'max': float(arr.max())}


def _written(row, target):
    """Return whether a cached ok row's ``--apply`` output is still the file it wrote."""
    if row.get('status') != 'ok':
        return True   # (a recording's own failure: nothing was written)
    apply = (row.get('result') or {}).get('apply') or {}
    path = Path(target)
    if apply.get('path') != str(target) or not path.exists():
        return False
    size = apply.get('bytes')
    return size is None or path.is_dir() or path.stat().st_size == size


def _row_digest(row):
    """Return the SHA-256 of a row's canonical JSON (``row_sha256`` itself left out)."""
    body = {k: v for k, v in row.items() if k != 'row_sha256'}
    return hashlib.sha256(json.dumps(body, allow_nan=False, sort_keys=True)
                          .encode()).hexdigest()


def _refuse_constant(name):
    raise ValueError(f'{name} in a cached row')


def _finite_or_none(value):
    return value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)
                             and math.isfinite(value))


def valid_row(row: object, key: str, command: str) -> bool:
    """Return whether ``row`` is a well-formed row of ``key`` (a cached row is checked).

    Every field the summary and the table read has its type: ``status`` ok or failed,
    ``errors_g`` a dict of finite numbers (or None), ``samples`` an integer or None,
    ``duration_s`` finite or None, ``error`` and ``error_kind`` text or None, an ok
    row's ``result`` an object; no NaN or infinity anywhere (the reader refused those).
    """
    if not isinstance(row, dict) or row.get('key') != key:
        return False
    if row.get('command', command) != command or row.get('status') not in ('ok', 'failed'):
        return False
    errors = row.get('errors_g')
    if not isinstance(errors, dict) or not all(
            isinstance(m, str) and _finite_or_none(v) for m, v in errors.items()):
        return False
    samples = row.get('samples')
    if samples is not None and (not isinstance(samples, int) or isinstance(samples, bool)):
        return False
    if not _finite_or_none(row.get('duration_s')) or not _finite_or_none(row.get('seconds')):
        return False
    for field in ('error', 'error_kind'):
        if row.get(field) is not None and not isinstance(row[field], str):
            return False
    if row['status'] == 'ok' and not isinstance(row.get('result'), dict):
        return False
    if row['status'] == 'failed' and not isinstance(row.get('error_kind'), str):
        return False
    still = row.get('still_error_g')
    if still is not None and not (isinstance(still, dict) and set(still) == {'before', 'after'}
                                  and all(_finite_or_none(v) for v in still.values())):
        return False
    method_errors = row.get('method_errors')
    return method_errors is None or isinstance(method_errors, dict)


def _check_own_folder(folder):
    """Raise CohortError when ``folder`` (or a link to it) is another user's.

    The summary's files are renamed into it: another user's folder, or their symlink at
    its name, would redirect them (over this user's files wherever it points).
    """
    try:
        info = os.lstat(folder)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise CohortError(f'cannot use {folder}: {exc.strerror or exc}') from None
    if stat.S_ISLNK(info.st_mode) and info.st_uid not in (os.geteuid(), 0):
        raise CohortError(f'{folder} is a symlink of uid {info.st_uid}: never followed for '
                          f'the summary (give --summary a folder of your own)')
    try:
        target = os.stat(folder)
    except OSError as exc:
        raise CohortError(f'cannot use {folder}: {exc.strerror or exc}') from None
    if not stat.S_ISDIR(target.st_mode):
        raise CohortError(f'{folder} exists and is not a folder')
    if target.st_uid not in (os.geteuid(), 0):
        raise CohortError(f'{folder} belongs to uid {target.st_uid}: give --summary a folder '
                          f'of your own')


def _read_own_file(path):
    """Return a file's text when it is this user's regular file (no symlink), else None."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_uid != os.geteuid() \
                or info.st_size > 64 << 20:
            return None
        with os.fdopen(os.dup(fd), 'rb') as handle:
            return handle.read().decode('utf-8')
    except (OSError, UnicodeDecodeError):
        return None
    finally:
        os.close(fd)


def _jsonable(value):
    return json.loads(json.dumps(value, default=str))


def _atomic_write(path, text):
    from accel_selfcal.state_store import write_text_atomic
    write_text_atomic(path, text)


def default_jobs() -> int:
    """Return the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def format_table(summary: dict[str, Any]) -> str:
    """Return the readable table: one line per recording, then the per-method figures."""
    methods = list(summary['methods'])
    still = any(r.get('still_error_g') for r in summary['rows'])
    head = ['recording', 'status', 'samples', 'hours'] + methods
    if still:
        head += ['still mg prior', 'still mg map']
    rows = []
    for row in summary['rows']:
        hours = row.get('duration_s')
        line = [row['name'], row['status'] + (' (reused)' if row.get('cached') else ''),
                '-' if row.get('samples') is None else str(row['samples']),
                '-' if hours is None else f'{hours / 3600:.2f}']
        errors = row.get('errors_g') or {}
        line += [_g(errors.get(m)) for m in methods]
        if still:
            pair = row.get('still_error_g') or {}
            line += [_mg(pair.get('before')), _mg(pair.get('after'))]
        rows.append(line)
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    out = [f'{summary["command"]} cohort: {summary["recordings"]} recordings, '
           f'{summary["ok"]} ok, {summary["failed"]} failed ({summary["computed"]} computed, '
           f'{summary["reused"]} reused; {summary["hours_of_data"]:.1f} h of data; '
           f'{summary["wall_s"]:.1f} s on {summary["engine"]})', '',
           '  '.join(h.ljust(w) for h, w in zip(head, widths))]
    out.extend('  '.join(v.ljust(w) for v, w in zip(r, widths)) for r in rows)
    failed = [r for r in summary['rows'] if r['status'] != 'ok']
    if failed:
        out.append('')
        out.append('failed:')
        out.extend(f'  {r["name"]}: [{r["error_kind"]}] {r["error"]}' for r in failed)
    if methods:
        out.append('')
        out.append('error in g per method over the recordings (against truth where the '
                   'recording has it, else the reference, else GGIR\'s still windows):')
        out.append('  method        n     mean    median  p90     max')
        for m, s in summary['methods'].items():
            out.append(f'  {m:12s}  {s["n"]:<4d}  {_g(s["mean"]):6s}  {_g(s["median"]):6s}  '
                       f'{_g(s["p90"]):6s}  {_g(s["max"])}')
    errors = summary.get('still_window_error_g') or {}
    if (errors.get('after') or {}).get('n'):
        out.append('')
        out.append('still-window error in mg (| |m| - 1 g | over the still windows, no truth '
                   'needed) over the recordings:')
        out.append('  with          n     mean    median  p90     max')
        for when, name in (('before', 'the prior'), ('after', 'the map')):
            s = errors[when]
            out.append(f'  {name:12s}  {s["n"]:<4d}  {_mg(s["mean"]):6s}  '
                       f'{_mg(s["median"]):6s}  {_mg(s["p90"]):6s}  {_mg(s["max"])}')
    return '\n'.join(out) + '\n'


def _g(value):
    return '-' if value is None else f'{value:.3f}'


def _mg(value):
    return '-' if value is None else f'{1000 * value:.1f}'


# -- the command line ---------------------------------------------------------------------
def run_cli(command: str, args: argparse.Namespace) -> int:
    """Run ``evaluate``/``calibrate`` as a cohort from parsed arguments; return the exit code.

    Prints the table (or, with ``--json``, the summary object) on standard output and
    returns 0 when at least one recording gave a result. When every one failed, the
    summary files are written all the same and InsufficientDataError (exit 3) says so.
    """
    if getattr(args, 'out', None):
        raise CohortError('--out names one params file: in a cohort each calibration is in '
                          'cohort.json (rows[].result)')
    if getattr(args, 'plot', None):
        raise CohortError('--plot draws one recording: a cohort always writes errors.png '
                          'into its --summary folder')
    paths = expand([args.bag] + list(args.more_bags or []))
    summary_dir = args.summary or os.path.join(os.getcwd(), f'cohort_{command}')
    cohort = Cohort(command, paths, settings_of(args), summary_dir, jobs=args.jobs,
                    scheduler=args.scheduler, force=args.force)
    summary = cohort.run()
    if not summary['ok']:
        # Exit 3 the command line's way: the reason (and with --json its one error object);
        # the rows, each with its reason, are in cohort.json.
        from accel_selfcal.core.errors import InsufficientDataError
        if not args.json:
            sys.stdout.write(format_table(summary))
        reasons = sorted({r['error_kind'] for r in summary['rows']})
        raise InsufficientDataError(
            f'every recording failed ({summary["failed"]}: {", ".join(reasons)}); the rows '
            f'and their reasons are in {summary["files"]["json"]}')
    if args.json:
        sys.stdout.write(json.dumps(summary, allow_nan=False) + '\n')
    else:
        sys.stdout.write(format_table(summary))
    return 0
