"""The figure of an evaluation (matplotlib, imported lazily, Agg backend).

:func:`evaluation_figure` builds and :func:`plot_evaluation` writes one figure of five
panels, the errors on log axes so that the floor, the factory map and the live calibration
(a few hundredths of a g apart) stay apart beside the paper's method (up to 1 g and more):

1. figure II of the paper: the raw data with the activity labels shaded and the
   detector's active windows marked;
2. figure III: each method's error against time (bin means of the per-sample error
   against the truth, or the rotational reference where there is no truth), with the
   floor (the simulator's true map at each sample's temperature) where it is known;
3. the live (streaming) error against time from the prior to the end, inside the band
   its posterior states: 2 sd of one calibrated sample (the square root of the trace of
   the output covariance the calibrator publishes), and the floor;
4. the mean error per method over the recording;
5. the mean error per activity label and method (the paper's Table I).

The cohort's figure is in :mod:`accel_selfcal.cohort_plots`.
"""
import numpy as np

#: Shading per base label.
LABEL_COLOURS = {
    'stand': '#c6dbef', 'sit': '#fdd0a2', 'walk': '#c7e9c0', 'lie': '#dadaeb',
    'transition': '#f0f0f0', 'turn': '#f0f0f0',
}
_AXIS_COLOURS = ('#1f77b4', '#d62728', '#2ca02c')
_MAX_POINTS = 4000
#: Bins of the error-against-time panels (the per-sample error is noise at this scale).
ERROR_BINS = 240
#: The names the live output goes by (``evaluate``: streaming; the demo: live calibrator).
LIVE = ('streaming', 'live calibrator')
FLOOR = 'floor'
#: Colour, line style and width per method (others get matplotlib's cycle).
METHOD_STYLE = {
    FLOOR: ('k', '--', 1.2), 'oracle': ('k', '--', 1.2),
    'factory': ('#7f7f7f', '-', 1.4), 'nominal': ('#bcbd22', ':', 1.4),
    'streaming': ('#1f77b4', '-', 1.8), 'live calibrator': ('#1f77b4', '-', 1.8),
    'gravity': ('#ff7f0e', '-', 1.1), 'gietzelt2008': ('#d62728', '-', 0.9),
    'rotational': ('#9467bd', '-.', 1.1),
}
#: The figure's panels, in order (``fig.axes``).
PANELS = ('raw', 'error', 'live', 'per_method', 'per_label')


def plot_evaluation(evaluation, path, title=None):
    """Draw the figure of an :class:`~accel_selfcal.evaluation.Evaluation` into a PNG.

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
    import matplotlib.pyplot as plt
    fig = evaluation_figure(evaluation, title)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)


def evaluation_figure(evaluation, title=None):
    """Return the evaluation's matplotlib Figure (five axes, :data:`PANELS`; not saved)."""
    import matplotlib
    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    ev = evaluation
    target, target_name = (ev.truth_g, 'truth') if ev.truth_g is not None else (
        ev.reference_g, 'reference')
    minutes = ev.t_s / 60.0
    # Fixed margins, not a layout engine (constrained layout took 4 of 6 s on 60 000
    # samples): the legends in the right margin, the y-labels at one distance left of
    # their axes (so they line up and cannot reach the next panel), the bottom row moved
    # right for the method names.
    fig = plt.figure(figsize=(13.0, 15.0))
    top = fig.add_gridspec(3, 1, left=0.075, right=0.80, top=0.945, bottom=0.31, hspace=0.42)
    low = fig.add_gridspec(1, 2, left=0.135, right=0.97, top=0.245, bottom=0.045,
                           wspace=0.28)
    axes = [fig.add_subplot(top[0]), fig.add_subplot(top[1]), fig.add_subplot(top[2]),
            fig.add_subplot(low[0]), fig.add_subplot(low[1])]
    _raw_panel(axes[0], ev, minutes)
    errors = {} if target is None else _method_errors(ev, target)
    if errors:
        _error_panel(axes[1], ev, minutes, errors, target_name)
        _live_panel(axes[2], ev, minutes, errors, target_name)
        _per_method_panel(axes[3], errors, target_name)
        _per_label_panel(axes[4], ev, errors, target_name)
    else:
        for ax in axes[1:]:
            ax.text(0.5, 0.5, 'no truth and no reference: no error to draw', ha='center',
                    va='center', transform=ax.transAxes)
            ax.set_axis_off()
    fig.suptitle(title or str(ev.report.get('bag', '')), fontsize=12, y=0.985)
    for ax in axes[:3]:
        ax.yaxis.set_label_coords(-0.06, 0.5)
    return fig


def _method_errors(ev, target):
    """Return ``{name: per-sample |error| (g)}``: the floor first, then each method."""
    errors = {}
    floor = ev.floor_g if ev.floor_g is not None else ev.outputs.get('oracle')
    if floor is not None:
        errors[FLOOR] = _norm(floor - target)
    for name, g in ev.outputs.items():
        if name != 'oracle':
            errors[name] = _norm(g - target)
    return errors


def _norm(diff):
    return np.sqrt(np.einsum('ij,ij->i', diff, diff))


def _style(name):
    colour, ls, lw = METHOD_STYLE.get(name, (None, '-', 1.0))
    return {'color': colour, 'ls': ls, 'lw': lw}


def _mg(value):
    return f'{1000 * value:.0f} mg' if value >= 0.0095 else f'{1000 * value:.1f} mg'


def log_axis(ax, which='y'):
    """Put a log scale on ``ax``'s ``which`` axis (``'x'``, ``'y'``), ticks at 1, 2, 5 a decade.

    The labels are plain numbers (``0.02``) and minor ticks are unlabelled: matplotlib's
    default labels the minor ticks of an axis spanning less than a decade
    (``4x10^-2``), which are wide enough to run into the axis label.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    getattr(ax, f'set_{which}scale')('log')
    axis = ax.yaxis if which == 'y' else ax.xaxis
    axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f'{v:g}'))
    axis.set_minor_formatter(NullFormatter())


def _raw_panel(ax, ev, minutes):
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


def _error_panel(ax, ev, minutes, errors, target_name):
    _shade_labels(ax, minutes, ev.labels, legend=False)
    for name, err in errors.items():
        t, y = _bin_mean(minutes, err, ERROR_BINS)
        ax.plot(t, y, label=f'{name}: {_mg(float(err.mean()))}', **_style(name))
    log_axis(ax)
    ax.set_title(f'error against time (bin means), each method against the {target_name}; '
                 'legend: mean over the recording', fontsize=10)
    ax.set_xlabel('time (min)')
    ax.set_ylabel(f'|error| vs {target_name} (g)')
    ax.grid(True, which='both', axis='y', lw=0.3, alpha=0.5)
    ax.legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=8, borderaxespad=0.0)


def _live_panel(ax, ev, minutes, errors, target_name):
    live = next((name for name in LIVE if name in errors), None)
    if live is None:
        ax.text(0.5, 0.5, 'no live (streaming) output in this evaluation', ha='center',
                va='center', transform=ax.transAxes)
        ax.set_axis_off()
        return
    t, y = _bin_mean(minutes, errors[live], ERROR_BINS)
    drawn = [live] + [name for name in (FLOOR, 'factory') if name in errors]
    lows = [1e-3]
    for name in drawn:
        values = _bin_mean(minutes, errors[name], ERROR_BINS)[1]
        if np.any(values > 0):
            lows.append(float(np.min(values[values > 0])))
    lows = lows[1:] or lows
    sd = ev.output_sd_g.get('streaming', ev.output_sd_g.get(live))
    if sd is not None:
        ts, band = _bin_mean(minutes, 2.0 * np.asarray(sd, dtype=float), ERROR_BINS)
        lows.append(float(np.min(band[band > 0])) if np.any(band > 0) else lows[0])
    bottom = 0.5 * min(lows)
    if sd is not None:
        ax.fill_between(ts, bottom, band, color=METHOD_STYLE['streaming'][0], alpha=0.18,
                        lw=0, label='posterior: 2 sd of a calibrated sample')
        ax.plot(ts, band, color=METHOD_STYLE['streaming'][0], lw=0.6, alpha=0.6)
    ax.plot(t, y, label=f'{live}: {_mg(float(errors[live].mean()))}', **_style(live))
    if FLOOR in errors:
        tf, yf = _bin_mean(minutes, errors[FLOOR], ERROR_BINS)
        ax.plot(tf, yf, label=f'{FLOOR}: {_mg(float(errors[FLOOR].mean()))}',
                **_style(FLOOR))
    if 'factory' in errors:
        tf, yf = _bin_mean(minutes, errors['factory'], ERROR_BINS)
        ax.plot(tf, yf, label=f'factory: {_mg(float(errors["factory"].mean()))}',
                **_style('factory'))
    log_axis(ax)
    ax.set_ylim(bottom=bottom)
    ax.set_title(f'{live}: error against time from the prior to the end'
                 + ('' if sd is not None else ' (no posterior recorded)'), fontsize=10)
    ax.set_xlabel('time (min)')
    ax.set_ylabel(f'|error| vs {target_name} (g)')
    ax.grid(True, which='both', axis='y', lw=0.3, alpha=0.5)
    ax.legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=8, borderaxespad=0.0)


def _per_method_panel(ax, errors, target_name):
    names = list(errors)
    means = [float(errors[n].mean()) for n in names]
    pos = np.arange(len(names))
    ax.barh(pos, means, color=[_style(n)['color'] or '#1f77b4' for n in names], alpha=0.8)
    for k, value in enumerate(means):
        ax.text(value * 1.08, k, _mg(value), va='center', fontsize=8)
    ax.set_yticks(pos, names)
    ax.invert_yaxis()
    log_axis(ax, 'x')
    ax.set_xlim(min(means) / 2.0, max(means) * 4.0)
    ax.set_xlabel(f'mean |error| vs {target_name} (g)')
    ax.set_title('mean error per method', fontsize=10)
    ax.grid(True, which='both', axis='x', lw=0.3, alpha=0.5)


def _per_label_panel(ax, ev, errors, target_name):
    if ev.labels is None or np.asarray(ev.labels).size == 0:
        ax.text(0.5, 0.5, 'no activity labels', ha='center', va='center',
                transform=ax.transAxes)
        ax.set_axis_off()
        return
    labels = np.asarray(ev.labels).astype(str)
    kinds = [k for k in LABEL_COLOURS if np.any(labels == k)]
    kinds += sorted(set(labels.tolist()) - set(kinds))
    names = list(errors)
    width = 0.8 / max(1, len(names))
    for j, name in enumerate(names):
        means = [float(errors[name][labels == k].mean()) for k in kinds]
        style = _style(name)
        ax.bar(np.arange(len(kinds)) + (j - (len(names) - 1) / 2) * width, means, width,
               color=style['color'], alpha=0.8, label=name)
    ax.set_xticks(np.arange(len(kinds)), kinds)
    log_axis(ax)
    ax.set_ylabel(f'mean |error| vs {target_name} (g)')
    ax.set_title("per activity label (the paper's Table I)", fontsize=10)
    ax.grid(True, which='both', axis='y', lw=0.3, alpha=0.5)
    ax.legend(fontsize=7, ncols=2)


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


def _bin_mean(t, y, bins=_MAX_POINTS):
    n = t.shape[0]
    if n <= bins:
        return t, y
    starts = _bin_starts(n, bins)
    counts = np.diff(np.append(starts, n))
    return (np.add.reduceat(t, starts) / counts, np.add.reduceat(y, starts) / counts)


def _runs(values):
    """Return ``[(start, stop, value), ...]`` of the runs of equal values."""
    values = np.asarray(values)
    if values.size == 0:
        return []
    change = np.flatnonzero(values[1:] != values[:-1]) + 1
    starts = np.concatenate([[0], change])
    stops = np.concatenate([change, [values.size]])
    return [(int(a), int(b), values[a]) for a, b in zip(starts, stops)]


def _shade_labels(ax, t, labels, legend=True):
    if labels is None or t.size == 0:
        return
    seen = set()
    for start, stop, label in _runs(labels):
        colour = LABEL_COLOURS.get(str(label))
        if colour is None:
            continue
        end = t[stop] if stop < t.size else t[-1]
        ax.axvspan(t[start], end, color=colour, alpha=0.6, lw=0,
                   label=None if (label in seen or not legend) else str(label), zorder=0)
        seen.add(label)


def _mark_active(ax, t, active):
    lo, hi = ax.get_ylim()
    height = 0.05 * (hi - lo)
    ax.fill_between(t, lo, lo + height, where=np.asarray(active, dtype=bool), step='post',
                    color='k', lw=0, label='detector: active')
    ax.set_ylim(lo, hi)
