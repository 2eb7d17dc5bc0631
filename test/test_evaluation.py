"""The evaluation logic (numbers from a Recording), the plots and the progress bar."""
import io
import json
import math

import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.types import Recording
from accel_selfcal.core.units import STANDARD_GRAVITY
from accel_selfcal.evaluation import base_labels, evaluate_recording
from accel_selfcal.progress import Progress, progress_enabled


@pytest.fixture(scope='module')
def showcase():
    from accel_selfcal.sim.scenarios import simulate
    return simulate('showcase', seed=2), simulate('rotational', seed=2)


@pytest.fixture(scope='module')
def evaluated(showcase):
    show, rot = showcase
    return evaluate_recording(show, reference=rot,
                              methods=('gietzelt2008', 'gravity', 'streaming', 'nominal',
                                       'oracle'))


def _walk(obj):
    if isinstance(obj, dict):
        for value in obj.values():
            yield from _walk(value)
    elif isinstance(obj, (list, tuple)):
        for value in obj:
            yield from _walk(value)
    else:
        yield obj


def test_report_is_json_and_finite(evaluated):
    report = evaluated.report
    text = json.dumps(report, allow_nan=False)  # raises on NaN or infinity
    assert json.loads(text) == report
    for value in _walk(report):
        assert not (isinstance(value, float) and not math.isfinite(value))


def test_figures_are_sane_on_the_showcase(evaluated):
    report = evaluated.report
    methods = report['methods']
    for name in ('gietzelt2008', 'gravity', 'streaming', 'nominal', 'oracle'):
        entry = methods[name]
        assert entry['error'] is None
        for key in ('error_vs_truth_g', 'error_vs_reference_g', 'lying_error_g'):
            assert entry[key] >= 0.0
        assert set(entry['per_label']) <= {'stand', 'sit', 'walk', 'lie', 'transition'}
        assert {'stand', 'sit', 'walk', 'lie'} <= set(entry['per_label'])
        assert entry['lying_error_g'] == entry['per_label']['lie']
    # the simulator's own map is the floor; the rotational reference is close to truth
    assert methods['oracle']['error_vs_truth_g'] < 0.06
    assert methods['oracle']['error_vs_truth_g'] <= methods['nominal']['error_vs_truth_g']
    assert 0.0 < report['reference_vs_truth_g'] < 0.15
    assert 0.0 < report['reference_on_own_recording_vs_truth_g'] < 0.15
    det = report['detector']
    assert 0.5 < det['agreement_with_labels'] <= 1.0
    assert det['sensitivity'] > 0.8  # walking is flagged active
    assert report['samples'] == 59000


def test_errors_recomputed_from_outputs_and_bounded_by_the_oracle(evaluated, showcase):
    """Each figure is what its output gives, within the floor of the truth's own map.

    Derived bounds instead of a loose ``< 3 g``: with d = mean ||g_m - g_oracle|| (the
    method's output against the true map's on the same counts) and f the oracle's own
    error against the truth (quantisation and noise), the triangle inequality gives
    d - f <= e(m, truth) <= d + f for every method; and a batch method's figure must be
    exactly the mean error of its calibration map applied to the raw counts.
    """
    from accel_selfcal.core.metrics import mean_abs_error
    show, _ = showcase
    report = evaluated.report
    truth = evaluated.truth_g
    oracle = evaluated.outputs['oracle']
    floor = report['methods']['oracle']['error_vs_truth_g']
    lie = evaluated.labels == 'lie'
    for name, entry in report['methods'].items():
        g = evaluated.outputs[name]
        d = float(np.linalg.norm(g - oracle, axis=1).mean())
        assert d - floor - 1e-12 <= entry['error_vs_truth_g'] <= d + floor + 1e-12, name
        assert entry['error_vs_truth_g'] == pytest.approx(mean_abs_error(g, truth), rel=1e-12)
        assert entry['lying_error_g'] == pytest.approx(
            mean_abs_error(g, truth, mask=lie), rel=1e-12)
        if name != 'streaming':
            cal = CalibrationMap.from_dict(entry['calibration'])
            np.testing.assert_allclose(cal.apply(show.raw), g, rtol=0, atol=1e-9)


def test_errors_obey_the_triangle_inequality(evaluated):
    """|e(m, truth) - e(m, ref)| <= e(ref, truth) holds for every method (norm mode)."""
    report = evaluated.report
    bound = report['reference_vs_truth_g']
    for entry in report['methods'].values():
        gap = abs(entry['error_vs_truth_g'] - entry['error_vs_reference_g'])
        assert gap <= bound + 1e-12


def test_series_for_the_plots(evaluated):
    n = evaluated.raw.shape[0]
    assert evaluated.t_s.shape == (n,) and evaluated.t_s[0] == 0.0
    assert evaluated.detector_active.shape == (n,)
    for g in evaluated.outputs.values():
        assert g.shape == (n, 3) and np.all(np.isfinite(g))


def test_no_truth_no_reference_gives_nulls(showcase):
    show, _ = showcase
    rec = Recording(t_ns=show.t_ns, raw=show.raw, rate_hz=show.rate_hz)
    report = evaluate_recording(rec, methods=('gravity',)).report
    entry = report['methods']['gravity']
    assert entry['error_vs_truth_g'] is None and entry['error_vs_reference_g'] is None
    assert entry['per_label'] is None and entry['lying_error_g'] is None
    assert entry['still_window_error_g'] is not None
    assert report['reference_vs_truth_g'] is None
    assert report['detector']['agreement_with_labels'] is None


def test_bag_calibrated_stream_is_used_and_units_converted(showcase):
    show, _ = showcase
    n = 4000
    rec = Recording(t_ns=show.t_ns[:n], raw=show.raw[:n], truth_g=show.truth_g[:n],
                    labels=show.labels[:n], calibrated=show.truth_g[:n] * STANDARD_GRAVITY,
                    active=np.zeros(n, dtype=bool))
    report = evaluate_recording(rec, methods=('streaming',)).report
    assert report['streaming_source'] == 'bag'
    assert report['methods']['streaming']['error_vs_truth_g'] == pytest.approx(0.0, abs=1e-12)


def test_non_finite_samples_are_left_out(showcase):
    show, _ = showcase
    raw = show.raw[:6000].astype(float)
    raw[100:110] = np.nan
    rec = Recording(t_ns=show.t_ns[:6000], raw=raw, truth_g=show.truth_g[:6000],
                    labels=show.labels[:6000])
    report = evaluate_recording(rec, methods=('gravity', 'streaming', 'nominal')).report
    assert report['evaluated_samples'] == 5990 and report['samples'] == 6000
    json.dumps(report, allow_nan=False)


def test_nothing_to_calibrate_raises_and_unknown_method(showcase):
    n = 3000
    const = Recording(t_ns=np.arange(n, dtype=np.int64) * 50_000_000,
                      raw=np.full((n, 3), 128, dtype=np.uint8))
    with pytest.raises(InsufficientDataError, match='no method'):
        evaluate_recording(const, methods=('gietzelt2008',))
    with pytest.raises(ValueError, match='unknown method'):
        evaluate_recording(const, methods=('magic',))
    report = evaluate_recording(const, methods=('gietzelt2008', 'nominal')).report
    assert report['methods']['gietzelt2008']['error']
    assert report['methods']['nominal']['error'] is None


def test_reference_may_be_a_calibration(showcase):
    show, _ = showcase
    rec = Recording(t_ns=show.t_ns[:2000], raw=show.raw[:2000], truth_g=show.truth_g[:2000])
    ref = CalibrationMap.nominal()
    report = evaluate_recording(rec, reference=ref, methods=('nominal',)).report
    assert report['methods']['nominal']['error_vs_reference_g'] == 0.0
    assert report['reference_on_own_recording_vs_truth_g'] is None


def test_base_labels():
    assert base_labels(np.array(['lie:left', 'walk', 'lie'], dtype=object)).tolist() == [
        'lie', 'walk', 'lie']


def test_streaming_gives_its_posterior_spread_and_the_floor(evaluated, showcase):
    from accel_selfcal.sim.scenarios import oracle_g
    sd = evaluated.output_sd_g['streaming']
    n = evaluated.raw.shape[0]
    assert sd.shape == (n,) and np.all(np.isfinite(sd)) and np.all(sd > 0)
    # from the prior's spread at the start to a smaller one once gravity was learned
    assert sd[-1] < sd[0]
    assert np.array_equal(evaluated.floor_g, oracle_g(showcase[0]))
    assert 'gravity' not in evaluated.output_sd_g  # only what a method stated


def test_plot_draws_every_panel_on_log_axes(evaluated, tmp_path):
    from figcheck import assert_png_shows_the_panels, assert_texts_apart, legend_texts
    from accel_selfcal.plots import evaluation_figure, PANELS, plot_evaluation
    fig = evaluation_figure(evaluated, title='showcase')
    raw, error, live, per_method, per_label = fig.axes
    assert len(fig.axes) == len(PANELS) == 5
    assert raw.get_yscale() == 'linear' and raw.get_ylabel() == 'raw (input units)'
    for ax in (error, live, per_label):
        assert ax.get_yscale() == 'log' and ax.get_ylabel() == '|error| vs truth (g)' or (
            ax is per_label and ax.get_ylabel() == 'mean |error| vs truth (g)')
    assert per_method.get_xscale() == 'log'
    names = [t.split(':')[0] for t in legend_texts(error)]
    assert names == ['floor', 'gietzelt2008', 'gravity', 'streaming', 'nominal']
    # the live panel: the posterior's band, the live error, the floor (and no factory here)
    assert [t.split(':')[0] for t in legend_texts(live)] == [
        'posterior', 'streaming', 'floor']
    band = [c for c in live.collections if c.get_label().startswith('posterior')]
    assert len(band) == 1
    # the band starts at the prior's 2 sd and ends at the learned map's
    top = band[0].get_paths()[0].vertices[:, 1].max()
    sd = evaluated.output_sd_g['streaming']
    assert top == pytest.approx(2 * sd[:sd.size // 240].mean(), rel=0.05)
    # floor, live and paper's method apart: each legend's mean is the method's own
    means = {t.split(':')[0]: float(t.split(':')[1].split()[0]) for t in legend_texts(error)}
    assert means['floor'] < means['streaming'] < means['nominal']
    assert means['gietzelt2008'] > 5 * means['streaming']
    assert [t.get_text() for t in per_method.get_yticklabels()] == [
        'floor', 'gietzelt2008', 'gravity', 'streaming', 'nominal']
    assert [t.get_text() for t in per_label.get_xticklabels()] == [
        'stand', 'sit', 'walk', 'lie', 'transition']
    assert_texts_apart(fig)
    path = plot_evaluation(evaluated, tmp_path / 'ev.png')
    assert_png_shows_the_panels(path, fig)


def test_plot_without_truth_or_reference_says_so(showcase, tmp_path):
    from figcheck import assert_png_shows_the_panels
    from accel_selfcal.plots import evaluation_figure, plot_evaluation
    show, _ = showcase
    rec = Recording(t_ns=show.t_ns[:6000], raw=show.raw[:6000], rate_hz=show.rate_hz)
    ev = evaluate_recording(rec, methods=('gravity', 'streaming'))
    fig = evaluation_figure(ev)
    assert len(fig.axes) == 5 and [ax.axison for ax in fig.axes] == [True] + [False] * 4
    assert 'no truth and no reference' in fig.axes[1].texts[0].get_text()
    assert_png_shows_the_panels(plot_evaluation(ev, tmp_path / 'none.png'), fig)


def test_progress_bar_only_when_enabled(monkeypatch):
    out = io.StringIO()
    with Progress(10, 'x', stream=out) as bar:  # StringIO is no terminal
        bar.update(10)
    assert out.getvalue() == ''
    with Progress(10, 'work', stream=out, enabled=True, min_interval=0.0) as bar:
        bar.update(5)
    assert 'work' in out.getvalue() and '5/10' in out.getvalue()
    assert out.getvalue().endswith('\n')
    monkeypatch.setenv('ACCEL_SELFCAL_PROGRESS', '1')
    assert progress_enabled(io.StringIO())
    monkeypatch.setenv('ACCEL_SELFCAL_PROGRESS', '0')
    assert not progress_enabled(io.StringIO())


def test_segments_are_the_paper_table(evaluated):
    segments = evaluated.report['segments']
    assert sum(s['samples'] for s in segments) == evaluated.report['evaluated_samples']
    walks = [s for s in segments if s['label'] == 'walk']
    assert len(walks) == 2
    assert abs(walks[0]['begin_s'] - 500) < 10 and abs(walks[1]['end_s'] - 2250) < 10
    for a, b in zip(segments, segments[1:]):
        assert a['end_s'] == b['begin_s'] and a['label'] != b['label']
    # the sample-weighted mean over a label's segments is that label's figure
    for method, entry in evaluated.report['methods'].items():
        for label, value in entry['per_label'].items():
            rows = [s for s in segments if s['label'] == label]
            weighted = sum(s['errors_g'][method] * s['samples'] for s in rows)
            assert weighted / sum(s['samples'] for s in rows) == pytest.approx(value)


def test_the_recorded_bar_takes_what_the_real_bar_takes(recorded_bars):
    """The suite's stand-in (test/bars.py) reads a call as Progress does and refuses what
    Progress refuses, so a test with it cannot pass on a call the real bar would not take."""
    import accel_selfcal.progress as progress
    with progress.Progress(7, 'x', unit='B', enabled=False) as bar:
        bar.update(3)
        bar.update(-1)
    made = recorded_bars[0]
    assert made.args == (7, 'x', False, 'B') and made.given == ((7, 'x'),
                                                                {'unit': 'B', 'enabled': False})
    assert made.steps == [3, -1] and made.counts == [3, 2]
    assert progress.Progress(0).args == (0, '', None, 'it')
    with pytest.raises(TypeError):
        progress.Progress(7, colour='red')
    with pytest.raises(TypeError):
        progress.Progress()
    assert len(recorded_bars) == 2
