"""The paper's figures for an evaluation (matplotlib, imported lazily, Agg backend).

:func:`plot_evaluation` draws, in one PNG:

- figure II of the paper: the raw data with the activity labels shaded and the
  detector's active windows marked;
- figure III: the absolute error of each method over time (against the truth, or the
  rotational reference where there is no truth), averaged over short bins;
- calibrated against truth (or reference), per axis and method.
"""
import numpy as np

#: Shading per base label.
LABEL_COLOURS = {
    'stand': '#c6dbef', 'sit': '#fdd0a2', 'walk': '#c7e9c0', 'lie': '#dadaeb',
    'transition': '#f0f0f0', 'turn': '#f0f0f0',
}
_AXIS_COLOURS = ('#1f77b4', '#d62728', '#2ca02c')
_MAX_POINTS = 4000
_MAX_SCATTER = 3000


def plot_evaluation(evaluation, path, title=None):
    """Draw the figures of an :class:`~accel_selfcal.evaluation.Evaluation` into a PNG.

    Parameters
    ----------
    evaluation : Evaluation
        What :func:`~accel_selfcal.evaluation.evaluate_recording` returned.
    path : str or Path
        The PNG to write.
    title : str, optional
        Figure title; default the bag's name.

    Returns
    -------
    str
        ``path``.
    """
    import matplotlib
    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    ev = evaluation
    target, target_name = (ev.truth_g, 'truth') if ev.truth_g is not None else (
        ev.reference_g, 'reference')
    methods = list(ev.outputs)
    n_cols = max(1, len(methods))
    fig = plt.figure(figsize=(max(12.0, 4.0 * n_cols), 11.0))
    grid = fig.add_gridspec(3, n_cols, height_ratios=(1.2, 1.0, 1.1), hspace=0.45)
    minutes = ev.t_s / 60.0

    ax = fig.add_subplot(grid[0, :])
    _shade_labels(ax, minutes, ev.labels)
    for i, name in enumerate('xyz'):
        t, y = _decimate(minutes, np.asarray(ev.raw[:, i], dtype=float))
        ax.plot(t, y, lw=0.5, color=_AXIS_COLOURS[i], label=f'raw {name}')
    if ev.detector_active is not None:
        _mark_active(ax, minutes, ev.detector_active)
    ax.set_title('raw data, activity labels (shaded) and detector flags (bar: active)',
                 fontsize=10)
    ax.set_xlabel('time (min)')
    ax.set_ylabel('raw (input units)')
    ax.legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=7, borderaxespad=0.0)

    ax = fig.add_subplot(grid[1, :])
    if target is not None:
        for k, name in enumerate(methods):
            err = np.linalg.norm(ev.outputs[name] - target, axis=1)
            t, y = _bin_mean(minutes, err)
            ax.plot(t, y, lw=1.0, ls=('-', '--', ':', '-.')[k % 4], label=name)
        ax.set_ylabel(f'|error| vs {target_name} (g)')
        ax.legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=8,
                  borderaxespad=0.0)
    else:
        ax.text(0.5, 0.5, 'no truth and no reference: no error to draw',
                ha='center', va='center', transform=ax.transAxes)
    _shade_labels(ax, minutes, ev.labels)
    ax.set_title('absolute error over time (bin means)', fontsize=10)
    ax.set_xlabel('time (min)')

    for col, name in enumerate(methods):
        ax = fig.add_subplot(grid[2, col])
        if target is not None:
            idx = _subsample(target.shape[0], _MAX_SCATTER)
            for i, axis_name in enumerate('xyz'):
                ax.plot(target[idx, i], ev.outputs[name][idx, i], '.', ms=2,
                        color=_AXIS_COLOURS[i], label=axis_name)
            lo = float(min(target[idx].min(), ev.outputs[name][idx].min(), -1.2))
            hi = float(max(target[idx].max(), ev.outputs[name][idx].max(), 1.2))
            ax.plot([lo, hi], [lo, hi], 'k-', lw=0.6)
            ax.set_xlabel(f'{target_name} (g)')
            ax.legend(loc='upper left', fontsize=7, markerscale=4)
        ax.set_ylabel('calibrated (g)')
        ax.set_title(f'{name}: calibrated vs {target_name}', fontsize=10)

    fig.suptitle(title or str(ev.report.get('bag', '')), fontsize=11, y=0.93)
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return str(path)


def _bin_starts(n, bins):
    return np.unique(np.linspace(0, n, bins + 1).astype(int)[:-1])


def _decimate(t, y):
    """Min/max envelope per bin, so peaks survive the reduction to a few thousand points."""
    n = t.shape[0]
    if n <= _MAX_POINTS:
        return t, y
    starts = _bin_starts(n, _MAX_POINTS // 2)
    low = np.minimum.reduceat(y, starts)
    high = np.maximum.reduceat(y, starts)
    return np.repeat(t[starts], 2), np.column_stack([low, high]).reshape(-1)


def _bin_mean(t, y):
    n = t.shape[0]
    if n <= _MAX_POINTS:
        return t, y
    starts = _bin_starts(n, _MAX_POINTS)
    counts = np.diff(np.append(starts, n))
    return (np.add.reduceat(t, starts) / counts, np.add.reduceat(y, starts) / counts)


def _subsample(n, limit):
    if n <= limit:
        return np.arange(n)
    return np.linspace(0, n - 1, limit).astype(int)


def _runs(values):
    """Return ``[(start, stop, value), ...]`` of the runs of equal values."""
    values = np.asarray(values)
    if values.size == 0:
        return []
    change = np.flatnonzero(values[1:] != values[:-1]) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [values.size]])
    return [(int(a), int(b), values[a]) for a, b in zip(starts, stops)]


def _shade_labels(ax, t, labels):
    if labels is None or t.size == 0:
        return
    seen = set()
    for start, stop, label in _runs(labels):
        colour = LABEL_COLOURS.get(str(label))
        if colour is None:
            continue
        end = t[stop] if stop < t.size else t[-1]
        ax.axvspan(t[start], end, color=colour, alpha=0.6, lw=0,
                   label=None if label in seen else str(label), zorder=0)
        seen.add(label)


def _mark_active(ax, t, active):
    lo, hi = ax.get_ylim()
    height = 0.05 * (hi - lo)
    ax.fill_between(t, lo, lo + height, where=np.asarray(active, dtype=bool), step='post',
                    color='k', lw=0, label='detector: active')
    ax.set_ylim(lo, hi)


# -- cohorts (accel_selfcal.cohort) ---------------------------------------------------------
def plot_cohort_errors(summary, path):
    """Draw the distribution of the error per method over a cohort's recordings (PNG).

    One box per method (median, quartiles, 1.5 IQR whiskers) with every recording's value
    as a dot beside it; the failed recordings are counted in the title.

    Parameters
    ----------
    summary : dict
        The cohort summary (:meth:`accel_selfcal.cohort.Cohort.summarise`).
    path : str or Path
        The PNG to write.

    Returns
    -------
    str
        ``path``.
    """
    import matplotlib
    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    methods = list(summary.get('methods') or {})
    values = {m: [r['errors_g'][m] for r in summary['rows']
                  if r['status'] == 'ok' and (r.get('errors_g') or {}).get(m) is not None]
              for m in methods}
    methods = [m for m in methods if values[m]]
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(methods) + 2.0), 4.2))
    if methods:
        data = [values[m] for m in methods]
        ax.boxplot(data, positions=range(1, len(methods) + 1), widths=0.45, showfliers=False)
        rng = np.random.default_rng(0)
        for k, vals in enumerate(data, start=1):
            jitter = rng.uniform(-0.12, 0.12, len(vals))
            ax.plot(k + 0.32 + jitter, vals, '.', ms=3, alpha=0.6, color=_AXIS_COLOURS[0])
        ax.set_xticks(range(1, len(methods) + 1))
        ax.set_xticklabels([f'{m}\n(n={len(values[m])})' for m in methods])
        ax.set_ylabel('error (g)')
    else:
        ax.text(0.5, 0.5, 'no recording gave an error figure', ha='center', va='center',
                transform=ax.transAxes)
    ax.set_title(f'{summary.get("command", "")} cohort: {summary.get("ok", 0)} recordings '
                 f'({summary.get("failed", 0)} failed), error per method', fontsize=10)
    ax.grid(axis='y', lw=0.3)
    fig.savefig(path, dpi=100, bbox_inches='tight')
    plt.close(fig)
    return str(path)
