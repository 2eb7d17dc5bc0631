"""Pure helpers of ``accel-selfcal demo``: the live status line and the summary table.

No rclpy, no I/O of its own: :class:`LiveError` keeps the running error against the
truth from arrays the demo fills, :func:`format_status` builds the status line,
:class:`StatusWriter` decides when and how to write it (rewritten in place on a
terminal, one line every few seconds otherwise) and :func:`format_summary` the table
printed at the end.
"""
import math
import time

import numpy as np

#: Order of the per-label columns (the paper's Table I first).
LABEL_ORDER = ('stand', 'sit', 'walk', 'lie', 'transition')
#: Rows of the summary's method table: (report key, what to call it).
SUMMARY_ROWS = (('nominal', 'uncalibrated (datasheet nominal)'),
                ('factory', 'factory (K answer)'),
                ('streaming', 'live calibrator (accel/calibrated)'),
                ('gietzelt2008', 'gietzelt2008 batch (whole run)'),
                ('gravity', 'gravity batch (whole run)'))


class LiveError:
    """Running mean absolute error of calibrated samples against the truth, in g.

    The demo writes sample ``k`` of the run into ``calibrated[k]`` and ``truth[k]`` (and
    sets ``has_calibrated[k]`` / ``has_truth[k]``) in whatever order they arrive;
    :meth:`update` folds in the samples that have both, from where it stopped, so the
    cost of a status line is the number of new samples, not the run's length.

    Parameters
    ----------
    n : int
        Samples in the run (>= 0).
    """

    def __init__(self, n):
        n = int(n)
        if n < 0:
            raise ValueError(f'n must be >= 0, got {n}')
        self.calibrated = np.zeros((n, 3))
        self.truth = np.zeros((n, 3))
        self.has_calibrated = np.zeros(n, dtype=bool)
        self.has_truth = np.zeros(n, dtype=bool)
        self._upto = 0
        self._sum = 0.0
        self._count = 0

    def update(self, horizon=None):
        """Fold in the samples complete so far; return the running error (None if none).

        Parameters
        ----------
        horizon : int, optional
            Samples before this index are final: those still missing a side are skipped
            for good (lost or late). Without it, the scan stops at the first incomplete
            sample.
        """
        n = self.has_calibrated.shape[0]
        start = self._upto
        if horizon is not None:
            stop = min(n, max(start, int(horizon)))
            index = np.flatnonzero(self.has_calibrated[start:stop]
                                   & self.has_truth[start:stop]) + start
            if index.size:
                self._add(index)
        else:
            rest = self.has_calibrated[start:] & self.has_truth[start:]
            stop = start + (rest.size if rest.all() else int(np.argmin(rest)))
            if stop > start:
                self._add(slice(start, stop))
        self._upto = stop
        return self.value

    def finish(self):
        """Fold in every remaining sample that has both sides; return the error."""
        rest = np.flatnonzero(self.has_calibrated[self._upto:] & self.has_truth[self._upto:])
        if rest.size:
            self._add(rest + self._upto)
        self._upto = self.has_calibrated.shape[0]
        return self.value

    def _add(self, index):
        diff = self.calibrated[index] - self.truth[index]
        err = np.sqrt(np.einsum('ij,ij->i', diff, diff))
        err = err[np.isfinite(err)]
        self._sum += float(err.sum())
        self._count += int(err.size)

    @property
    def value(self):
        """Return the running mean absolute error in g (None before the first sample)."""
        return self._sum / self._count if self._count else None

    @property
    def count(self):
        """Return the number of samples folded in."""
        return self._count


def format_status(sim_s, total_s, rate, active, offset, sensitivity, error_g, lost=0):
    """Return one status line (no line end).

    Parameters
    ----------
    sim_s, total_s : float
        Simulated seconds done and in the run.
    rate : float or None
        Samples per real second over the last interval.
    active : bool or None
        The last ``accel/active`` flag (None before the first).
    offset, sensitivity : sequence of 3 float or None
        The calibration in force.
    error_g : float or None
        Running mean absolute error against the truth.
    lost : int
        Samples served but not (yet) seen calibrated, when non-zero.
    """
    state = 'waiting' if active is None else ('ACTIVE ' if active else 'passive')
    parts = [f'sim {sim_s:7.1f}/{total_s:.0f} s', f'{_num(rate, "{:5.0f}")} samples/s', state]
    if offset is not None and sensitivity is not None:
        parts.append(f'offset {_vec(offset, "{:.1f}")} sens {_vec(sensitivity, "{:.2f}")}')
    else:
        parts.append('no calibration yet')
    parts.append(f'err vs truth {_num(error_g, "{:.3f}")} g')
    if lost:
        parts.append(f'LOST {lost}')
    return '  '.join(parts)


class StatusWriter:
    """Write status lines to a stream: in place on a terminal, else every few seconds.

    Parameters
    ----------
    stream : file
        Where to write (standard error).
    tty : bool, optional
        Rewrite in place; default ``stream.isatty()``.
    interval_s : float, optional
        Seconds between lines; default 0.25 on a terminal, 5 otherwise.
    enabled : bool
        False writes nothing (``--no-status``).
    clock : callable
        Monotonic seconds (a test hook).
    """

    def __init__(self, stream, tty=None, interval_s=None, enabled=True, clock=time.monotonic):
        if tty is None:
            try:
                tty = bool(stream.isatty())
            except (AttributeError, ValueError):
                tty = False
        self.stream = stream
        self.tty = bool(tty)
        self.interval_s = float(interval_s if interval_s is not None
                                else (0.25 if self.tty else 5.0))
        self.enabled = bool(enabled)
        self._clock = clock
        self._last = None
        self._width = 0
        self.lines = 0

    def due(self):
        """Return whether a line should be written now."""
        return self.enabled and (self._last is None
                                 or self._clock() - self._last >= self.interval_s)

    def write(self, line):
        """Write ``line`` now (in place on a terminal)."""
        if not self.enabled:
            return
        self._last = self._clock()
        if self.tty:
            pad = max(0, self._width - len(line))
            self.stream.write('\r' + line + ' ' * pad)
            self._width = len(line)
        else:
            self.stream.write(line + '\n')
        self.stream.flush()
        self.lines += 1

    def close(self):
        """End the in-place line, if one was written."""
        if self.enabled and self.tty and self._width:
            self.stream.write('\n')
            self.stream.flush()
            self._width = 0


def error_over_time(t_s, truth, outputs, bins=8):
    """Return the mean absolute error per value (g) in ``bins`` equal spans of the run.

    Parameters
    ----------
    t_s : array_like, shape (N,)
        Time of each sample (s).
    truth : array_like, shape (N, 3)
    outputs : dict
        Name -> calibrated samples (N, 3) in g (e.g. the live output, the factory map,
        the oracle floor).
    bins : int

    Returns
    -------
    dict
        ``{'t_end_s': [...], name: [...]}``: each span's end time and each output's error
        (norm of the error vector, averaged) over that span.

    >>> t = np.arange(8.0)
    >>> out = error_over_time(t, np.zeros((8, 3)), {'a': np.ones((8, 3))}, bins=2)
    >>> out['t_end_s'], [round(v, 3) for v in out['a']]
    ([3.0, 7.0], [1.732, 1.732])
    """
    t = np.asarray(t_s, dtype=float)
    truth = np.asarray(truth, dtype=float)
    n = t.size
    bins = max(1, min(int(bins), n))
    edges = np.linspace(0, n, bins + 1).astype(int)
    out = {'t_end_s': [float(t[e - 1]) for e in edges[1:] if e > 0]}
    for name, g in outputs.items():
        err = np.linalg.norm(np.asarray(g, dtype=float) - truth, axis=1)
        out[name] = [float(err[a:b].mean()) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    return out


def format_summary(summary):
    """Return the readable end-of-run table of a demo summary (see ``tools/demo.py``).

    Parameters
    ----------
    summary : dict
        The ``--json`` object of the demo: ``source``, ``samples``, ``timing``,
        ``calibrations``, ``evaluation`` (an ``evaluate`` report) and ``plot``.
    """
    s = summary['samples']
    timing = summary['timing']
    lines = [f'source: {summary["source"]}',
             f'samples: {s["requested"]} requested, {s["served"]} served by the emulator, '
             f'{s["published_raw"]} published by the driver, {s["received"]} received by '
             f'the calibrator, {s["calibrated"]} calibrated and seen, {s["lost"]} lost',
             f'time: {timing["sim_s"]:.0f} s simulated in {timing["real_s"]:.1f} s real '
             f'({timing["samples_per_s"]:.0f} samples/s, {timing["speedup"]:.1f}x real '
             f'time)']
    cals = summary.get('calibrations') or {}
    if cals:
        lines += ['', 'final calibration (offset counts, sensitivity counts/g):']
        width = max(len(k) for k in cals)
        for name, cal in cals.items():
            if cal is None:
                lines.append(f'  {name.ljust(width)}  -')
                continue
            lines.append(f'  {name.ljust(width)}  offset {_vec(cal["offset"], "{:.2f}")}  '
                         f'sensitivity {_vec(cal["sensitivity"], "{:.3f}")}')
    report = summary.get('evaluation') or {}
    methods = report.get('methods') or {}
    labels = set()
    for entry in methods.values():
        labels.update((entry.get('per_label') or {}).keys())
    cols = [c for c in LABEL_ORDER if c in labels] + sorted(labels - set(LABEL_ORDER))
    head = ['error vs truth (g)', 'all', 'lying'] + cols
    rows, notes = [], []
    for key, name in SUMMARY_ROWS:
        entry = methods.get(key)
        if entry is None:
            continue
        if entry.get('error'):
            notes.append(f'{name}: not available: {entry["error"]}')
            continue
        per = entry.get('per_label') or {}
        rows.append([name, _num(entry.get('error_vs_truth_g'), '{:.3f}'),
                     _num(entry.get('lying_error_g'), '{:.3f}')]
                    + [_num(per.get(c), '{:.3f}') for c in cols])
    if rows:
        widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
        lines += ['', '  '.join(h.ljust(w) for h, w in zip(head, widths))]
        lines += ['  '.join(v.ljust(w) for v, w in zip(row, widths)) for row in rows]
    lines += notes
    det = report.get('detector') or {}
    if det.get('streaming_agreement_with_labels') is not None:
        lines += ['', f'detector: the live accel/active flag agrees with the labels on '
                      f'{_pct(det["streaming_agreement_with_labels"])} of labelled samples '
                      f'(batch detector {_pct(det.get("agreement_with_labels"))}, walking '
                      f'active {_pct(det.get("sensitivity"))}, still passive '
                      f'{_pct(det.get("specificity"))})']
    over = summary.get('error_over_time')
    if over:
        names = [k for k in over if k != 't_end_s']
        lines += ['', 'error vs truth (g) over the run, from the prior to the end:',
                  '  until (s)  ' + '  '.join(f'{k:>16s}' for k in names)]
        for i, t_end in enumerate(over['t_end_s']):
            cells = [f'{_num(over[k][i], "{:.4f}"):>16s}' for k in names]
            lines.append(f'  {t_end:9.0f}  ' + '  '.join(cells))
    lines.append('errors: mean absolute error per triaxial value (norm of the error '
                 'vector) against the simulated truth; "-": not available')
    if summary.get('plot'):
        lines.append(f'plot: {summary["plot"]}')
    return '\n'.join(lines) + '\n'


def _num(value, fmt):
    if value is None:
        return '-'
    value = float(value)
    return fmt.format(value) if math.isfinite(value) else '-'


def _vec(values, fmt):
    return '[' + ', '.join(_num(v, fmt) for v in values) + ']'


def _pct(value):
    return '-' if value is None else f'{100 * float(value):.0f}%'
