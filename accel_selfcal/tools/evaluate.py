"""``accel-selfcal evaluate BAG``: the paper's figures and ours for a bag.

A thin command line over :func:`accel_selfcal.evaluation.evaluate_recording`: a readable
table (or ``--json``, the interfaces.md schema), and ``--plot`` for the paper's figures.
"""
import argparse
import json
import sys

from accel_selfcal import cohort
from accel_selfcal.evaluation import DEFAULT_METHODS, METHODS
from accel_selfcal.core.units import INPUT_UNITS
from accel_selfcal.recordings import add_input_arguments, read_input, TIME_UNITS
from accel_selfcal.tools.argtypes import add_detector_options, add_profile_options

#: Order of the per-label columns of the table (the paper's Table I, then the rest).
_LABEL_ORDER = ('stand', 'sit', 'walk', 'lie', 'transition')
_MAX_SEGMENT_ROWS = 40


def add_arguments(parser):
    """Register the arguments of ``evaluate``."""
    parser.add_argument('bag', help='bag directory or .mcap file with /accel/raw, or a '
                                    '.csv, .npy or .npz recording (docs/calibrator.md)')
    add_input_arguments(parser)
    parser.add_argument('--reference', metavar='ROTATIONAL_BAG',
                        help='a six-position bag of the same sensor: its rotational '
                             'calibration is the reference')
    parser.add_argument('--reference-units', choices=INPUT_UNITS, default=None,
                        help='--units for a CSV or NumPy --reference (INPUT\'s --units, '
                             '--columns and --time-unit are not applied to it)')
    parser.add_argument('--reference-columns', default=None, metavar='T,X,Y,Z',
                        help='--columns for a CSV or npz --reference')
    parser.add_argument('--reference-time-unit', choices=sorted(TIME_UNITS), default=None,
                        help='--time-unit for a CSV or NumPy --reference')
    parser.add_argument('--json', action='store_true',
                        help='print exactly one JSON object on standard output')
    cohort.add_arguments(parser)  # a directory, glob or list file: accel_selfcal/cohort.py
    parser.add_argument('--plot', metavar='FILE.png',
                        help='draw the raw data and flags, every method\'s error against time '
                             '(log axis), the streaming error with its posterior\'s 2 sd, and '
                             'the error per method and per activity')
    parser.add_argument('--methods', nargs='+', choices=METHODS, default=list(DEFAULT_METHODS),
                        metavar='METHOD',
                        help=f'methods to evaluate (default: {" ".join(DEFAULT_METHODS)}; '
                             f'also {" ".join(m for m in METHODS if m not in DEFAULT_METHODS)})')
    add_detector_options(parser)
    add_profile_options(parser)
    parser.add_argument('--mode', choices=('norm', 'sum'), default='norm',
                        help='a triaxial error as the norm of the error vector (default) or '
                             'the sum of its absolute components')


def run(args):
    """Evaluate the bag and report; return the exit status."""
    if cohort.wanted(args):
        return cohort.run_cli('evaluate', args)
    from accel_selfcal.evaluation import evaluate_recording
    from accel_selfcal.progress import Progress

    from accel_selfcal.progress import cli_progress
    reading = cli_progress(args.json)   # a read's bar: a terminal's stderr, not --json
    recording = read_input(args.bag, args, progress=reading)
    reference = None
    if args.reference:
        reference = read_input(args.reference, argparse.Namespace(
            units=args.reference_units, columns=args.reference_columns,
            time_unit=args.reference_time_unit), progress=reading)
    methods = list(dict.fromkeys(args.methods))
    show = 'streaming' in methods and recording.calibrated is None
    with Progress(len(recording) if show else 0, 'streaming pipeline',
                  enabled=None if show else False) as bar:
        evaluation = evaluate_recording(recording, reference=reference, methods=methods,
                                        window_size=args.window_size,
                                        threshold=args.threshold, statistic=args.statistic,
                                        mode=args.mode, name=args.bag, progress=bar,
                                        posterior=bool(args.plot))
    report = evaluation.report
    if args.reference:
        report['reference_bag'] = str(args.reference)
    if args.plot:
        from accel_selfcal.plots import plot_evaluation
        plot_evaluation(evaluation, args.plot)
        report['plot'] = str(args.plot)
    if args.json:
        sys.stdout.write(json.dumps(report, allow_nan=False) + '\n')
    else:
        sys.stdout.write(format_report(report))
    return 0


def format_report(report):
    """Return the readable table of an evaluation report."""
    lines = [f'bag: {report["bag"]} ({report["samples"]} samples, '
             f'{report["duration_s"]:.0f} s); detector window {report["window_size"]}, '
             f'threshold {report["threshold"]:g}']
    if report.get('reference') is not None:
        lines.append(f'reference: rotational calibration of '
                     f'{report.get("reference_bag", "the reference")}; against truth '
                     f'{_g(report["reference_vs_truth_g"])} on this bag, '
                     f'{_g(report["reference_on_own_recording_vs_truth_g"])} on its own')
    methods = report['methods']
    labels = set()
    for entry in methods.values():
        labels.update((entry.get('per_label') or {}).keys())
    cols = [lab for lab in _LABEL_ORDER if lab in labels] + sorted(labels - set(_LABEL_ORDER))
    head = (['method', 'vs truth', 'vs ref', 'lying', 'still (GGIR)']
            + [f'{c}' for c in cols])
    rows = []
    notes = []
    labels_of = report.get('method_labels') or {}
    for name, entry in methods.items():
        if entry.get('error'):
            notes.append(f'{name}: not evaluated: {entry["error"]}')
            continue
        per = entry.get('per_label') or {}
        rows.append([labels_of.get(name, name), _g(entry['error_vs_truth_g']),
                     _g(entry['error_vs_reference_g']), _g(entry['lying_error_g']),
                     _g(entry['still_window_error_g'])]
                    + [_g(per.get(c)) for c in cols])
    widths = [max(len(str(r[i])) for r in [head] + rows) for i in range(len(head))]
    lines.append('')
    lines.append('  '.join(h.ljust(w) for h, w in zip(head, widths)))
    for row in rows:
        lines.append('  '.join(str(v).ljust(w) for v, w in zip(row, widths)))
    lines.extend(notes)
    lines.extend(_segment_table(report.get('segments'), [n for n in methods
                                                         if not methods[n].get('error')]))
    det = report['detector']
    lines.append('')
    if det.get('agreement_with_labels') is not None:
        lines.append(f'detector: agrees with the labels on {_pct(det["agreement_with_labels"])}'
                     f' of labelled samples (walking flagged active {_pct(det["sensitivity"])},'
                     f' still flagged passive {_pct(det["specificity"])}); active '
                     f'{_pct(det["active_fraction"])} of the time')
    else:
        lines.append(f'detector: active {_pct(det["active_fraction"])} of the time '
                     f'(no walk, stand, sit or lie labels to compare with)')
    against = next((e.get('per_label_against') for e in methods.values()
                    if e.get('per_label_against')), None)
    how = ('norm of the error vector' if report['error_mode'] == 'norm'
           else 'sum of the absolute component errors')
    lines.append(f'mean absolute error per triaxial value in g ({how}); per label and lying '
                 f'against {against or "truth"}; "-": the bag cannot give it')
    if not report.get('reference_used', report.get('reference') is not None):
        lines.append('no --reference: the "vs ref" column and the rotational method need one')
    if report.get('plot'):
        lines.append(f'plot: {report["plot"]}')
    return '\n'.join(lines) + '\n'


def _segment_table(segments, names):
    """Return the lines of the per-segment table (the paper's Table I), if short enough."""
    if not segments:
        return []
    if len(segments) > _MAX_SEGMENT_ROWS:
        return ['', f'{len(segments)} activity segments: see --json "segments"']
    head = ['begin s', 'end s', 'duration s', 'action'] + list(names)
    rows = [[f'{s["begin_s"]:.0f}', f'{s["end_s"]:.0f}', f'{s["end_s"] - s["begin_s"]:.0f}',
             s['label']] + [_g(s['errors_g'].get(n)) for n in names] for s in segments]
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    out = ['', 'per activity segment (the paper\'s Table I), error in g:',
           '  '.join(h.ljust(w) for h, w in zip(head, widths))]
    out.extend('  '.join(v.ljust(w) for v, w in zip(row, widths)) for row in rows)
    return out


def _g(value):
    return '-' if value is None else f'{value:.3f}'


def _pct(value):
    return '-' if value is None else f'{100 * value:.0f}%'
