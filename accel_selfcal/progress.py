"""Progress bars on standard error (tqdm), shown only on a terminal (or when forced).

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


def cli_progress(json_output):
    """Return the ``enabled`` of a command's bars: off under ``--json`` unless forced.

    ``ACCEL_SELFCAL_PROGRESS=1`` draws them even then (on standard error; standard output
    keeps its one JSON object); otherwise None: a terminal's standard error decides.
    """
    forced = os.environ.get(ENV_FORCE, '').strip()
    if forced in ('0', '1'):
        return forced == '1'
    return False if json_output else None


class Progress:
    """A progress bar with a rate and the time left, drawn by tqdm on standard error.

    Parameters
    ----------
    total : int
        The count at completion (0 or less: only the count and the rate are shown).
    label : str
        What is being done.
    stream : file, optional
        Where to draw; standard error by default.
    enabled : bool, optional
        Force the bar on or off; None decides by :func:`progress_enabled` (so ``--json``
        runs, whose standard error is rarely a terminal, and pipes draw nothing).
    min_interval : float
        Seconds between redraws.
    unit : str
        What is counted (``it``, ``B`` for bytes, shown scaled: kB, MB).
    """

    def __init__(self, total, label='', stream=None, enabled=None, min_interval=0.1,
                 unit='it'):
        self.total = int(total)
        self.label = str(label)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_enabled(self.stream, enabled)
        self.count = 0
        self._bar = None
        if self.enabled:
            try:
                from tqdm import tqdm
            except ImportError:   # (a workspace without tqdm: no bar, the work goes on)
                self.enabled = False
                return
            self._bar = tqdm(total=self.total if self.total > 0 else None, desc=self.label,
                             file=self.stream, mininterval=float(min_interval), unit=unit,
                             unit_scale=unit == 'B', dynamic_ncols=True, leave=True)

    def update(self, n=1):
        """Advance by ``n`` (the bar redraws at most every ``min_interval`` seconds)."""
        self.count += int(n)
        if self._bar is not None:
            self._bar.update(int(n))

    def close(self):
        """Draw the final state and end the line (once)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        self.enabled = False

    def __enter__(self):
        """Return the bar."""
        return self

    def __exit__(self, *exc):
        """Close the bar."""
        self.close()
        return False
