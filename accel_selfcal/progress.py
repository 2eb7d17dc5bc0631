"""A small progress bar on standard error, shown only on a terminal (or when forced).

Standard output stays clean for ``--json``; a bar that is not shown costs one integer
comparison per update.

Examples
--------
>>> import io
>>> out = io.StringIO()
>>> with Progress(100, 'reading', stream=out, enabled=True) as bar:
...     bar.update(50)
...     bar.update(50)
>>> 'reading' in out.getvalue()
True
"""
import os
import sys
import time

#: Set to 1 to show the bar even when standard error is not a terminal, 0 to hide it.
ENV_FORCE = 'ACCEL_SELFCAL_PROGRESS'


def progress_enabled(stream=None, enabled=None):
    """Return whether a bar should be drawn on ``stream`` (standard error by default).

    ``enabled`` True or False decides; None asks the environment variable
    ``ACCEL_SELFCAL_PROGRESS`` (1 shows, 0 hides), then whether the stream is a terminal.
    """
    if enabled is not None:
        return bool(enabled)
    forced = os.environ.get(ENV_FORCE, '').strip()
    if forced in ('0', '1'):
        return forced == '1'
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """A one-line progress bar: ``label [#####.....]  52%  31000/59000``.

    Parameters
    ----------
    total : int
        The count at completion (0 or less: only the count is shown).
    label : str
        What is being done.
    stream : file, optional
        Where to draw; standard error by default.
    enabled : bool, optional
        Force the bar on or off; None decides by :func:`progress_enabled`.
    min_interval : float
        Seconds between redraws.
    """

    WIDTH = 30

    def __init__(self, total, label='', stream=None, enabled=None, min_interval=0.1):
        self.total = int(total)
        self.label = str(label)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_enabled(self.stream, enabled)
        self.count = 0
        self._min_interval = float(min_interval)
        self._last = 0.0

    def update(self, n=1):
        """Advance by ``n`` and redraw if enough time has passed."""
        self.count += int(n)
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last >= self._min_interval:
            self._last = now
            self._draw()

    def close(self):
        """Draw the final state and end the line (once)."""
        if self.enabled:
            self._draw()
            self.stream.write('\n')
            self.stream.flush()
        self.enabled = False

    def _draw(self):
        if self.total > 0:
            frac = min(1.0, self.count / self.total)
            filled = int(round(frac * self.WIDTH))
            bar = '#' * filled + '.' * (self.WIDTH - filled)
            text = f'\r{self.label} [{bar}] {frac:4.0%}  {self.count}/{self.total}'
        else:
            text = f'\r{self.label} {self.count}'
        self.stream.write(text)
        self.stream.flush()

    def __enter__(self):
        """Return the bar."""
        return self

    def __exit__(self, *exc):
        """Close the bar."""
        self.close()
        return False
