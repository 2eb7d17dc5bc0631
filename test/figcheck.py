"""Checks shared by the figure tests: the PNG as written, and its panels' texts apart."""
import itertools

import numpy as np


def legend_texts(ax):
    """Return the texts of ``ax``'s legend ([] without one)."""
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def assert_png_shows_the_panels(path, fig, dpi=100):
    """Open the PNG: the figure's size, and ink (not the background) inside every panel."""
    import matplotlib.image as mpimg
    with open(path, 'rb') as handle:
        assert handle.read(8) == b'\x89PNG\r\n\x1a\n'
    img = mpimg.imread(path)
    width, height = fig.get_size_inches() * dpi
    assert img.shape[:2] == (round(height), round(width)), img.shape
    grey = img[..., :3].mean(axis=2)
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        x0, y0, x1, y1 = ax.get_position().extents
        rows = slice(round((1 - y1) * img.shape[0]) + 2, round((1 - y0) * img.shape[0]) - 2)
        cols = slice(round(x0 * img.shape[1]) + 2, round(x1 * img.shape[1]) - 2)
        inside = grey[rows, cols]
        assert inside.size and np.mean(inside < 0.97) > 0.005, (ax.get_title(), 'blank')


def assert_texts_apart(fig):
    """No axis label or title of a panel overlaps another panel (its ticks and labels).

    Drawn once; each panel's y-label, x-label and title are compared with every other
    visible panel's full extent (:meth:`Axes.get_tightbbox`: frame, tick labels, labels).
    """
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    visible = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
    boxes = {ax: ax.get_tightbbox(renderer) for ax in visible}
    for ax, other in itertools.permutations(visible, 2):
        for text in (ax.yaxis.label, ax.xaxis.label, ax.title):
            if not text.get_text():
                continue
            box = text.get_window_extent(renderer)
            assert not box.overlaps(boxes[other]), (
                f'{text.get_text()!r} of {ax.get_title()!r} runs into {other.get_title()!r}')
    # and within a panel: the y-label clear of its own tick labels
    for ax in visible:
        if not ax.yaxis.label.get_text():
            continue
        label = ax.yaxis.label.get_window_extent(renderer)
        for tick in ax.yaxis.get_ticklabels(which='both'):
            if tick.get_visible() and tick.get_text():
                assert not label.overlaps(tick.get_window_extent(renderer)), (
                    ax.get_title(), tick.get_text())
