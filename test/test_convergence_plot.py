"""bench/convergence.py's figure: per scenario, errors on log axes and the posterior's band."""
import pathlib
import sys

import pytest

from figcheck import assert_png_shows_the_panels, assert_texts_apart, legend_texts

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'bench'))

convergence = pytest.importorskip('convergence')


@pytest.fixture(scope='module')
def results():
    """The short waist protocol (12.5 min) from both priors, at a few checkpoints."""
    return {f'shortwaist / {prior} prior':
            convergence.run('shortwaist', 1, None, [0.02, 2, 12.5], prior)
            for prior in ('factory', 'nominal')}


def test_rows_carry_the_posterior_spread(results):
    rows = results['shortwaist / nominal prior']
    assert [round(r['minutes'], 1) for r in rows] == [0.0, 2.0, 12.5]
    sd = [r['gravity_value_sd_g'] for r in rows]
    assert all(s > 0 for s in sd) and sd[-1] < sd[0]  # the nominal prior's spread shrinks
    # 1.2 s in, before the first window closes: the live map is the prior
    assert rows[0]['gravity'] == pytest.approx(rows[0]['prior'])
    assert rows[-1]['gravity'] < 0.5 * rows[-1]['prior']


def test_figure_panels_log_axes_band_and_floor(results, tmp_path):
    fig = convergence.figure(results)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 2
    for ax, key in zip(axes, results):
        assert ax.get_title() == key
        assert ax.get_xscale() == 'log' and ax.get_yscale() == 'log'
        assert ax.get_ylabel() == 'mean abs error vs truth (g)'
        assert legend_texts(ax) == []  # one legend for all, above the panels
        (band,) = [c for c in ax.collections if c.get_label().startswith('live posterior')]
        top = band.get_paths()[0].vertices[:, 1].max()
        assert top == pytest.approx(max(r['oracle'] + 2 * r['gravity_value_sd_g']
                                        for r in results[key]))
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [
        'live posterior: floor + 2 sd', 'gravity (live)', 'gietzelt2008', 'prior', 'factory',
        'floor (oracle)']
    assert_texts_apart(fig)
    path = tmp_path / 'conv.png'
    convergence.plot(results, path)
    assert_png_shows_the_panels(path, fig)
