"""The cohort figure (errors.png): error before and after per model on a log axis, worst table."""
import numpy as np

from figcheck import assert_png_shows_the_panels, assert_texts_apart, legend_texts

from accel_selfcal.cohort_plots import (cohort_figure, errors_by_model, plot_cohort,
                                        worst_recordings)


def _summary():
    rng = np.random.default_rng(4)
    rows = []
    for k in range(12):
        rows.append({'name': f'rec{k:02d}', 'status': 'ok', 'error_against': 'truth',
                     'errors_g': {'nominal': float(rng.uniform(0.2, 0.4)),
                                  'factory': float(rng.uniform(0.05, 0.08)),
                                  'gietzelt2008': float(rng.uniform(0.1, 1.4)),
                                  'gravity': float(rng.uniform(0.02, 0.05)),
                                  'streaming': None if k == 3 else float(rng.uniform(0.03, 0.06))},
                     'method_errors': {'streaming': 'too short to stream'} if k == 3 else {}})
    # the worst after calibration: no method did better than 0.9 g on it
    rows[7]['errors_g'].update(gietzelt2008=1.3, gravity=0.9, streaming=0.95)
    rows.append({'name': 'broken.mcap', 'status': 'error', 'error_kind': 'unreadable',
                 'error': 'not a readable bag: truncated chunk', 'errors_g': {}})
    return {'command': 'evaluate', 'ok': 12, 'failed': 1, 'rows': rows,
            'methods': {m: {} for m in ('nominal', 'factory', 'gietzelt2008', 'gravity',
                                        'streaming')}}


def test_before_and_after_per_model():
    before, after = errors_by_model(_summary())
    assert list(before) == ['nominal', 'factory']
    assert list(after) == ['gietzelt2008', 'gravity', 'streaming']
    assert len(after['streaming']) == 11 and len(before['factory']) == 12
    # calibrate rows: the error goes to the model the recording chose
    calibrate = {'rows': [{'status': 'ok', 'method': 'gravity', 'errors_g': {'gravity': 0.01}},
                          {'status': 'ok', 'method': 'gietzelt2008',
                           'errors_g': {'gietzelt2008': 0.2}},
                          {'status': 'ok', 'method': 'gravity', 'errors_g': {'gravity': 0.0}}]}
    assert errors_by_model(calibrate) == ({}, {'gravity': [0.01], 'gietzelt2008': [0.2]})


def _real_summary():
    rows = [{'name': f'r{k}', 'status': 'ok', 'method': 'gravity', 'errors_g': {},
             'still_error_g': {'before': 0.01 * (k + 1), 'after': 0.001 * (k + 1)}}
            for k in range(3)]
    rows.append({'name': 'bad.cwa', 'status': 'failed', 'error_kind': 'insufficient',
                 'error': 'no usable still window', 'errors_g': {}})
    return {'command': 'calibrate', 'recordings': 4, 'ok': 3, 'failed': 1, 'rows': rows,
            'methods': {}}


def test_a_cohort_without_truth_shows_its_still_window_errors():
    before, after = errors_by_model(_real_summary())
    assert before == {'prior (still windows)': [0.01, 0.02, 0.03]}
    assert after == {'gravity (still windows)': [0.001, 0.002, 0.003]}
    worst = worst_recordings(_real_summary())
    assert worst[0][0] == 'bad.cwa' and worst[1] == (
        'r2', 'ok', '3.0 mg', 'best: gravity (still windows)')
    # a truth anywhere: the errors against it, not the still windows
    mixed = _real_summary()
    mixed['rows'][0]['errors_g'] = {'gravity': 0.05}
    assert errors_by_model(mixed) == ({}, {'gravity': [0.05]})
    fig = cohort_figure(_real_summary())
    dist = fig.axes[0]
    assert dist.get_ylabel() == 'still-window error (g): | |m| - 1 g |, no truth needed'
    assert dist.get_title().startswith('calibrate cohort: 4 recordings (1 failed)')


def test_worst_recordings_failed_first_then_largest_error_with_reasons():
    worst = worst_recordings(_summary())
    assert worst[0][:2] == ('broken.mcap', 'error') and 'unreadable' in worst[0][3]
    assert worst[1][0] == 'rec07' and worst[1][2] == '900.0 mg'
    assert 'best: gravity' in worst[1][3] and 'against truth' in worst[1][3]
    errors = [float(w[2].split()[0]) for w in worst[1:]]
    assert errors == sorted(errors, reverse=True) and len(worst) == 8
    assert any('too short to stream' in w[3] for w in worst_recordings(_summary(), 13))


def test_figure_has_a_log_distribution_and_a_table(tmp_path):
    summary = _summary()
    fig = cohort_figure(summary)
    dist, table_ax = fig.axes
    assert dist.get_yscale() == 'log' and dist.get_ylabel() == 'error (g)'
    ticks = [t.get_text() for t in dist.get_xticklabels()]
    assert ticks == ['nominal\n(before, n=12)', 'factory\n(before, n=12)',
                     'gietzelt2008\n(after, n=12)', 'gravity\n(after, n=12)',
                     'streaming\n(after, n=11)']
    assert legend_texts(dist) == ['before calibration', 'after calibration']
    assert 'before and after' in dist.get_title()
    table = table_ax.tables[0]
    cells = table.get_celld()
    assert [cells[0, c].get_text().get_text() for c in range(4)] == [
        'recording', 'status', 'error', 'reason']
    assert cells[1, 0].get_text().get_text() == 'broken.mcap'
    assert max(r for r, _ in cells) == 8
    assert_texts_apart(fig)
    path = plot_cohort(summary, tmp_path / 'errors.png')
    assert_png_shows_the_panels(path, fig)


def test_no_error_figure_says_so(tmp_path):
    summary = {'command': 'calibrate', 'ok': 0, 'failed': 1, 'rows': [
        {'name': 'x', 'status': 'error', 'error_kind': 'insufficient', 'error': 'no data'}]}
    fig = cohort_figure(summary)
    assert fig.axes[0].texts[0].get_text() == 'no recording gave an error figure'
    assert fig.axes[1].tables[0].get_celld()[1, 0].get_text().get_text() == 'x'
    plot_cohort(summary, tmp_path / 'e.png')
