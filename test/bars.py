"""Stand-ins for the progress bar, ``accel_selfcal.progress.Progress``, in tests.

- :class:`StepBar`, a bar handed to the code by hand, records each update's ``n``;
- the ``recorded_bars`` fixture (conftest.py, through :func:`record_bars`) puts
  :class:`RecordedBar` in ``Progress``'s place and gives the list of the bars made, in
  order. Each is made through the real ``Progress``'s signature, so a call the real bar
  would refuse is refused here too; it draws nothing.
"""
import inspect
import itertools

#: The real Progress.__init__'s signature, taken before the first stand-in replaces it.
_REAL = {}


class StepBar:
    """A bar that records each update's ``n`` (``steps``) and draws nothing."""

    def __init__(self):
        self.steps = []

    def update(self, n=1):
        self.steps.append(n)

    @property
    def counts(self):
        """The count after each update (a bar set back shows its count falling)."""
        return list(itertools.accumulate(self.steps))


class RecordedBar(StepBar):
    """A stand-in for ``Progress``: how it was made (``given``: the call's args and kwargs;
    ``args``: total, label, enabled, unit as the real bar reads them) and its steps."""

    def __init__(self, *args, **kwargs):
        super().__init__()
        bound = _REAL['signature'].bind(None, *args, **kwargs)
        bound.apply_defaults()
        named = bound.arguments
        self.given = (args, kwargs)
        self.args = (named['total'], named['label'], named['enabled'], named['unit'])

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def record_bars(monkeypatch):
    """Put a :class:`RecordedBar` in ``Progress``'s place; return the list of bars made."""
    from accel_selfcal import progress
    if 'signature' not in _REAL:
        assert not issubclass(progress.Progress, RecordedBar)
        _REAL['signature'] = inspect.signature(progress.Progress.__init__)
    bars = []

    class Recorder(RecordedBar):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            bars.append(self)
    monkeypatch.setattr(progress, 'Progress', Recorder)
    return bars
