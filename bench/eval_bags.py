"""``evaluate`` on the bundled bags, every row saying what ran; one result file for the docs.

For each bag in ``bags/`` (showcase, drift, rotational) this runs what
``accel-selfcal evaluate bags/NAME --reference bags/rotational`` runs (the same
:func:`accel_selfcal.evaluation.evaluate_recording`), and labels each row by what made it:

- ``gietzelt2008 (mean)``: the paper's method in batch with the statistic named
  (``--statistic``, default ``mean`` as ``evaluate``);
- ``gravity``: the gravity method in batch;
- ``streaming (pipeline)``: the in-process StreamingPipeline over the raw samples (what
  ``evaluate`` does on a bag without ``/accel/calibrated``);
- ``streaming (node)``: the bag replayed through the real calibrator node
  (:func:`accel_selfcal.ros.replayer.replay_bag`, real rclpy pub/sub), then evaluated
  from the replayed ``/accel/calibrated`` (``--no-node`` leaves it out).

Every row records whether the rotational reference was used (``reference_used``). The
output and the figures go to docs/results/eval_bags.txt and .json (``bench/_results.py``),
which the README's bag table quotes (``bench/update_docs.py``).

Run: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=17 .venv/bin/python
bench/eval_bags.py`` (about a minute; the node replay starts rclpy).
"""
import argparse
import pathlib
import shutil
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from _results import REPO, Results  # noqa: E402

BAGS = ('showcase', 'drift', 'rotational')
REFERENCE = 'rotational'
FIELDS = ('error_vs_truth_g', 'error_vs_reference_g', 'lying_error_g', 'still_window_error_g')


def evaluate(bag, reference, statistic, methods=('gietzelt2008', 'gravity', 'streaming')):
    """Return the evaluate report of ``bag`` (a path) with ``reference`` (a Recording)."""
    from accel_selfcal.bag import read_recording
    from accel_selfcal.evaluation import evaluate_recording
    recording = read_recording(bag, progress=None)
    return evaluate_recording(recording, reference=reference, methods=list(methods),
                              statistic=statistic, name=str(bag)).report


def rows_of(report, names=None):
    """Return {row label: figures} of a report, each with its source and the reference use."""
    out = {}
    det = report['detector']
    for method, entry in report['methods'].items():
        if entry.get('error'):
            continue
        label = (names or {}).get(method) or report['method_labels'][method]
        row = {f: entry[f] for f in FIELDS}
        agree = det['agreement_with_labels']
        if method == 'streaming' and det.get('streaming_agreement_with_labels') is not None:
            agree = det['streaming_agreement_with_labels']
        row.update(detector_agreement=agree, method=method,
                   source=report['streaming_source'] if method == 'streaming' else 'batch',
                   statistic=report['statistic'] if method == 'gietzelt2008' else None,
                   reference_used=report['reference_used'])
        out[label] = row
    return out


def main(argv=None):
    """Evaluate every bundled bag; print a table and write the result file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--statistic', choices=('mean', 'median'), default='mean')
    parser.add_argument('--no-node', action='store_true', help='skip the node replay rows')
    parser.add_argument('--no-results', action='store_true', help='write no result file')
    args = parser.parse_args(argv)
    from accel_selfcal.bag import read_recording
    with Results('eval_bags', enabled=not args.no_results) as res:
        reference = read_recording(REPO / 'bags' / REFERENCE, progress=None)
        table = {}
        for name in BAGS:
            bag = REPO / 'bags' / name
            if not bag.exists():
                res.skip(name, f'no bag at {bag}')
                continue
            report = evaluate(bag, reference, args.statistic)
            rows = rows_of(report, {'streaming': 'streaming (pipeline)'})
            if not args.no_node:
                rows.update(node_rows(bag, reference, args.statistic, res))
            table[name] = {'reference_vs_truth_g': report['reference_vs_truth_g'],
                           'reference_bag': f'bags/{REFERENCE}', 'rows': rows}
            print_bag(name, table[name])
        res.figures.update(statistic=args.statistic, bags=table)


def node_rows(bag, reference, statistic, res):
    """Replay ``bag`` through the real node; return its streaming row (or skip, said)."""
    try:
        from accel_selfcal.ros.replayer import replay_bag
    except ImportError as exc:
        res.skip(f'streaming (node) on {bag.name}', f'rclpy unavailable: {exc}')
        return {}
    tmp = pathlib.Path(tempfile.mkdtemp(prefix='eval_bags_'))
    try:
        result = replay_bag(bag, tmp / 'out')
        if result.lost:
            raise RuntimeError(f'replay of {bag} lost {result.lost} messages')
        report = evaluate(tmp / 'out', reference, statistic, methods=('streaming',))
        if report['streaming_source'] != 'bag':
            raise RuntimeError('the replayed bag has no /accel/calibrated')
        return rows_of(report, {'streaming': 'streaming (node)'})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _g(value):
    return '-' if value is None else f'{value:.3f}'


def print_bag(name, entry):
    """Print one bag's rows."""
    print(f'{name}: reference bags/{REFERENCE} (vs truth {_g(entry["reference_vs_truth_g"])})')
    for label, row in entry['rows'].items():
        print(f'  {label:<24} vs truth {_g(row["error_vs_truth_g"])}  vs ref '
              f'{_g(row["error_vs_reference_g"])}  lying {_g(row["lying_error_g"])}  still '
              f'{_g(row["still_window_error_g"])}  detector {_g(row["detector_agreement"])}'
              f'  [{row["source"]}]')


if __name__ == '__main__':
    main()
