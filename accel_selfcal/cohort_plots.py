"""The cohort summary's figure (``errors.png``; matplotlib, imported lazily, Agg backend).

:func:`cohort_figure` builds and :func:`plot_cohort` writes two panels from the summary
object (:meth:`accel_selfcal.cohort.Cohort.summarise`, the ``cohort.json`` schema):

1. the distribution of the error over the recordings on a log axis, before calibration
   (the maps the recordings came with: ``nominal``, ``factory``) and after it, one column
   per calibration model chosen (each recording a dot, a box of its quartiles, the median
   written above);
2. a table of the worst recordings with the reason: the failed ones first (the error
   kind and message), then those whose best calibration is the worst (the smallest error
   after calibration over the methods: no method did better on that recording), with
   what the error was measured against and any method that could not run on it.
"""
import os
from typing import TYPE_CHECKING, Any, Union

import numpy as np

if TYPE_CHECKING:   # (matplotlib is imported when a figure is drawn)
    from matplotlib.figure import Figure

#: Methods whose error is the recording's before calibration.
BEFORE = ('nominal', 'factory')
#: The groups of a cohort without truth: each recording's still-window error with its
#: prior and with its map (cohort.still_errors).
STILL = '(still windows)'
STILL_PRIOR = f'prior {STILL}'
#: Rows of the worst-recordings table.
WORST_ROWS = 8
_REASON_CHARS = 70


def plot_cohort(summary: dict[str, Any], path: Union[str, 'os.PathLike[str]']) -> str:
    """Draw the cohort figure into a PNG.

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
    import matplotlib.pyplot as plt
    fig = cohort_figure(summary)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)


def errors_by_model(
        summary: dict[str, Any]) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Return ``(before, after)``: ``{method: [error per ok recording (g)]}`` each.

    Only finite positive errors are kept (a log axis cannot show 0; a recording whose
    error is exactly 0 is counted in :func:`worst_recordings`' table all the same).
    """
    before: dict[str, list[float]] = {}
    after: dict[str, list[float]] = {}
    for row in summary.get('rows') or ():
        if row.get('status') != 'ok':
            continue
        chosen = row.get('method')  # calibrate: the model chosen for that recording
        for method, value in (row.get('errors_g') or {}).items():
            if value is None or not np.isfinite(value) or value <= 0.0:
                continue
            name = chosen if (chosen and method == chosen) else method
            (before if name in BEFORE else after).setdefault(name, []).append(float(value))
    if before or after:
        return before, after
    # no recording has a truth (real ones): the still-window errors, prior and map
    for row in summary.get('rows') or ():
        pair = row.get('still_error_g') if row.get('status') == 'ok' else None
        if not pair:
            continue
        for when, group, name in (('before', before, STILL_PRIOR),
                                  ('after', after, f'{row.get("method")} {STILL}')):
            value = pair.get(when)
            if value is not None and np.isfinite(value) and value > 0.0:
                group.setdefault(name, []).append(float(value))
    return before, after


def worst_recordings(summary: dict[str, Any],
                     rows: int = WORST_ROWS) -> list[tuple[str, str, str, str]]:
    """Return ``[(recording, status, error text, reason), ...]``, worst first.

    The failed recordings first (their error kind and message), then the ok ones by their
    smallest error after calibration (the best any method did on it), largest first.
    """
    out = []
    for row in summary.get('rows') or ():
        if row.get('status') != 'ok':
            out.append((str(row.get('name')), str(row.get('status')), '-',
                        f'[{row.get("error_kind", "error")}] {row.get("error", "")}'))
    scored = []
    for row in summary.get('rows') or ():
        if row.get('status') != 'ok':
            continue
        errors = {m: v for m, v in (row.get('errors_g') or {}).items()
                  if v is not None and m not in BEFORE}
        pair = row.get('still_error_g') or {}
        if not errors and pair.get('after') is not None:   # no truth: the still windows
            errors = {f'{row.get("method")} {STILL}': pair['after']}
        if not errors:
            continue
        method, value = min(errors.items(), key=lambda kv: kv[1])
        why = [f'best: {method}']
        if row.get('error_against'):
            why.append(f'against {row["error_against"]}')
        why.extend(f'{m}: {e}' for m, e in (row.get('method_errors') or {}).items())
        scored.append((value, (str(row.get('name')), 'ok', f'{1000 * value:.1f} mg',
                               '; '.join(why))))
    out.extend(item for _, item in sorted(scored, key=lambda s: -s[0]))
    return [(n, s, e, r if len(r) <= _REASON_CHARS else r[:_REASON_CHARS - 3] + '...')
            for n, s, e, r in out[:rows]]


def cohort_figure(summary: dict[str, Any]) -> 'Figure':
    """Return the cohort's matplotlib Figure (two axes: distribution, table; not saved)."""
    import matplotlib
    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    before, after = errors_by_model(summary)
    groups = [(name, values, 'before') for name, values in before.items()]
    groups += [(name, values, 'after') for name, values in after.items()]
    fig, (ax, tab) = plt.subplots(2, 1, figsize=(max(9.0, 1.6 * len(groups) + 4.0), 8.0),
                                  height_ratios=(1.4, 1.0))
    fig.subplots_adjust(left=0.08, right=0.97, top=0.95, bottom=0.02, hspace=0.3)
    if groups:
        data = [values for _, values, _ in groups]
        pos = np.arange(1, len(groups) + 1)
        ax.boxplot(data, positions=pos, widths=0.45, showfliers=False)
        rng = np.random.default_rng(0)
        for k, (name, values, when) in zip(pos, groups):
            colour = '#7f7f7f' if when == 'before' else '#1f77b4'
            ax.plot(k + rng.uniform(-0.15, 0.15, len(values)), values, '.', ms=5, alpha=0.7,
                    color=colour, label=None if k > 1 and when == groups[k - 2][2] else
                    f'{when} calibration')
            ax.annotate(f'median\n{1000 * float(np.median(values)):.0f} mg',
                        (k + 0.25, float(np.median(values))), xytext=(4, 0),
                        textcoords='offset points', ha='left', va='center', fontsize=8)
        ax.set_xticks(pos, [f'{name}\n({when}, n={len(values)})'
                            for name, values, when in groups])
        from accel_selfcal.plots import log_axis
        log_axis(ax)
        ax.set_ylabel('error (g)')
        ax.legend(fontsize=8, loc='best')
        ax.grid(True, which='both', axis='y', lw=0.3, alpha=0.5)
    else:
        ax.text(0.5, 0.5, 'no recording gave an error figure', ha='center', va='center',
                transform=ax.transAxes)
    still = any(STILL in name for name, _, _ in groups)
    if still:
        ax.set_ylabel('still-window error (g): | |m| - 1 g |, no truth needed')
    total = summary.get('recordings', summary.get('ok', 0) + summary.get('failed', 0))
    ax.set_title(f'{summary.get("command", "")} cohort: {total} recordings '
                 f'({summary.get("failed", 0)} failed): error before and after, per model',
                 fontsize=10)
    worst = worst_recordings(summary)
    tab.set_axis_off()
    tab.set_title('worst recordings: failed first, then by the best error after calibration',
                  fontsize=10)
    if worst:
        table = tab.table(cellText=[list(r) for r in worst],
                          colLabels=['recording', 'status', 'error', 'reason'],
                          colLoc='left', cellLoc='left', loc='upper center',
                          colWidths=[0.22, 0.08, 0.1, 0.6])
        table.auto_set_font_size(False)
        table.set_fontsize(8)
        table.scale(1.0, 1.3)
    else:
        tab.text(0.5, 0.5, 'no recordings', ha='center', va='center', transform=tab.transAxes)
    return fig
