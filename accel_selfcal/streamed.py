"""``calibrate IN.parquet --method gravity --apply OUT`` in passes over the file, never whole.

A week at 100 Hz is 1.45 GB of float64 samples. Read whole, each run touches that much
fresh memory before it computes anything, and on a VM that returns freed pages to its
host that first touch costs about a second per GB (docs/sensors.md). So a Parquet input
the gravity fit calibrates and writes out is read in three passes instead, each row group
decoded by Arrow's pool into one buffer reused:

1. the times and the samples: every finite row into the gravity fit's window scan (the
   scan's result is the same however the samples are cut), the rows the unit check looks
   at and the non-finite rows counted on the way; at its end the times are checked as a
   read checks them (the same errors, in the same order) and give the rate. The window
   scanned with is the detector's default at the rate of the first row group's times;
   when the whole recording's rate gives another, the pass is made again with that one
   (a clock whose first row group is unlike the rest; never with ``--window-size`` and
   ``--threshold`` given);
2. the samples again: calibrated and written :data:`~accel_selfcal.signal_out.CHUNK` rows
   at a time, and the error before and after taken from the same blocks.

Each row group is decoded by Arrow's pool, the next one in a thread while this one is
used.

The answers (the JSON, the file written) are those of the whole read, bit for bit
(test/test_streamed.py compares both). The other inputs, and Parquet files this cannot
take (:func:`~accel_selfcal.recordings.parquetfile.open_passes`: a temperature column,
counts, another time type, a null time), are read whole.
"""
from typing import Any, Iterable, Iterator, Optional

import numpy as np


def open_streamed(args: Any) -> Optional['Streamed']:
    """Return ``calibrate``'s input as :class:`Streamed`, or None to read it whole.

    Streamed: ``--method gravity --apply`` to a CSV or Parquet file, of a Parquet input
    that :func:`~accel_selfcal.recordings.parquetfile.open_passes` takes. Raises the read's
    errors (RecordingError) for a Parquet input's columns and units.
    """
    from accel_selfcal.recordings import input_kind
    from accel_selfcal.signal_out import output_format
    if getattr(args, 'method', None) != 'gravity' or not getattr(args, 'apply', None):
        return None
    if input_kind(args.bag) != 'parquet' or output_format(args.apply)[0] == 'mcap':
        return None
    import pathlib
    if not pathlib.Path(args.bag).is_file():
        return None   # (the whole read's own error)
    from accel_selfcal.recordings import profile_choice
    from accel_selfcal.recordings.parquetfile import open_passes
    passes = open_passes(args.bag, getattr(args, 'units', None),
                         getattr(args, 'columns', None), getattr(args, 'time_unit', None))
    return None if passes is None else Streamed(passes, profile_choice(args))


class _Rescan(Exception):
    """The window scanned with is not the recording's: scan again with ``settings``."""

    def __init__(self, settings):
        super().__init__(settings)
        self.settings = settings


class _NullTime(Exception):
    """A null time: the file is read whole instead (whose read says what is wrong)."""


class Streamed:
    """A Parquet recording calibrated by the gravity fit and written out in passes.

    After :meth:`calibrate`, ``head`` is the Recording's times and metadata
    (:meth:`ParquetPasses.head`, ``meta['non_finite_raw']`` filled in).
    """

    def __init__(self, passes: Any, profile: Optional[dict[str, str]] = None) -> None:
        self.passes = passes
        #: The sensor profile chosen (recordings.profile_choice), kept in the head's meta.
        self._profile = dict(profile or {})
        self.head: Any = None

    def calibrate(self, window_size: Optional[int], threshold: Optional[float],
                  progress: Optional[bool] = None) -> Optional[tuple[Any, int, int, float]]:
        """Return ``(CalibrationMap, samples used, window_size, threshold)``, or None.

        As ``calibrate_recording`` (whose ``check_result`` the caller makes) with
        ``calibrate``'s settings: ``window_size`` and ``threshold``
        None take the detector's defaults at the recording's rate. None when a null time
        is met: the file is then read whole (which says what is wrong with it).
        """
        from accel_selfcal.core.gravity import calibrate_gravity
        from accel_selfcal.core.types import Recording
        from accel_selfcal.evaluation import default_settings, gravity_prior_of
        from accel_selfcal.progress import Progress

        def settings(rate):
            return default_settings(rate, window_size, threshold)
        # the prior depends on the units alone (a Parquet file has no factory calibration)
        units = self.passes.file.units
        prior = gravity_prior_of(Recording(t_ns=np.zeros(0, np.int64), raw=np.zeros((0, 3)),
                                           meta={'input_units': units, **self._profile}))
        name = self.passes.file.path.name
        wanted = None
        while True:
            counts = {'used': 0, 'non_finite': 0}
            chunks = self.passes.chunks()
            first = next(chunks, None)
            if wanted is None:   # the default window at the first row group's rate
                wanted = settings(_first_rate(first, self.passes.file.scale))
            try:
                with Progress(self.passes.rows, f'fitting {name}', enabled=progress) as bar:
                    cal = calibrate_gravity(
                        self._finite_rows(first, chunks, counts, bar, settings, wanted),
                        *wanted, prior)
            except _Rescan as again:
                wanted = again.settings
                continue
            except _NullTime:
                return None
            break
        return (cal, counts['used'], *wanted)

    def _finite_rows(self, first, chunks, counts, bar, settings,
                     wanted) -> Iterator[np.ndarray]:
        """Yield the finite samples; at the end, the read's checks and the fit's own.

        At the end, in the order the whole read makes them: the times (the read's errors),
        the unit check (``recordings.common._check_unit``, on the same rows of the whole
        recording), then ``calibrate_recording``'s refusal of a recording with no finite
        row. A window other than the recording's default is :class:`_Rescan`.
        """
        import itertools
        from accel_selfcal.core.errors import InsufficientDataError
        from accel_selfcal.recordings.common import _check_unit_rows, unit_checked, unit_stride
        n, units = self.passes.rows, self.passes.file.units
        stride = unit_stride(n)
        looked = [] if unit_checked(units, n) else None
        lo = 0
        for _, chunk in itertools.chain([] if first is None else [first], chunks):
            k = chunk.shape[0]
            if looked is not None:
                looked.append(chunk[(-lo) % stride::stride].copy())
            with np.errstate(all='ignore'):
                finite = np.isfinite(np.add.reduce(chunk, axis=None))
            rows = chunk if finite else chunk[np.isfinite(chunk).all(axis=1)]
            counts['non_finite'] += k - rows.shape[0]
            counts['used'] += rows.shape[0]
            lo += k
            bar.update(k)
            if rows.shape[0]:
                yield rows
        if self.passes.null_time:
            raise _NullTime()
        if self.head is None:
            self.head = self.passes.head()   # the read's time errors
            self.head.meta.update(self._profile)
        if looked is not None:
            _check_unit_rows(self.passes.file.path, np.concatenate(looked), units)
        self.head.meta['non_finite_raw'] = counts['non_finite']
        if counts['used'] == 0:
            raise InsufficientDataError('the bag has no finite raw sample')
        right = settings(self.head.rate_hz)
        if right != wanted:
            raise _Rescan(right)

    def apply(self, cal: Any, out_path: Any, progress: Optional[bool] = None) -> dict:
        """Write the calibrated signal; return what ``apply_calibration`` returns."""
        from accel_selfcal.evaluation import prior_of
        from accel_selfcal.signal_out import CHUNK, BlockErrors, write_calibrated
        head = self.head
        errors = BlockErrors(head.rate_hz, self.passes.rows, prior_of(head), cal,
                             finite=head.meta['non_finite_raw'] == 0)
        by_step = Regroup(errors.step)

        def blocks():
            lo = 0
            for block in Regroup(CHUNK).over(chunk for _, chunk in self.passes.chunks()):
                for part in by_step.push(block):
                    errors.block(part)
                hi = lo + block.shape[0]
                yield head.t_ns[lo:hi], block, None
                lo = hi
            for part in by_step.rest():
                errors.block(part)
        written = write_calibrated(out_path, head, cal, progress=progress, blocks=blocks())
        before, after, windows = errors.result()
        return {'apply': written, 'error_before_mg': before, 'error_after_mg': after,
                'still_windows': windows}


def _first_rate(first, scale):
    """Return the rate of a first chunk's times (its median step), or None."""
    times = None if first is None else first[0]
    if times is None or times.shape[0] < 2:
        return None
    step = float(np.median(np.diff(times))) * scale
    return 1e9 / step if step > 0 else None


class Regroup:
    """Consecutive rows, pushed in chunks of any length, handed on in blocks of ``size``.

    A block inside one chunk is a view of it; one across chunks is assembled in a buffer
    of ``size`` rows, reused. Each block is valid until the next one is asked for.
    """

    def __init__(self, size: int) -> None:
        self.size = int(size)
        self._buf: Optional[np.ndarray] = None
        self._filled = 0

    def push(self, rows: np.ndarray) -> Iterator[np.ndarray]:
        """Yield the blocks that ``rows`` completes; keep what is left for the next push."""
        size, k = self.size, rows.shape[0]
        i = 0
        if self._filled:
            assert self._buf is not None
            i = min(size - self._filled, k)
            self._buf[self._filled:self._filled + i] = rows[:i]
            self._filled += i
            if self._filled < size:
                return
            self._filled = 0
            yield self._buf
        while k - i >= size:
            yield rows[i:i + size]
            i += size
        if i < k:
            if self._buf is None:
                self._buf = np.empty((size,) + rows.shape[1:], rows.dtype)
            self._buf[:k - i] = rows[i:]
            self._filled = k - i

    def over(self, chunks: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
        """Yield every block of ``chunks`` pushed in turn, then the rest."""
        for rows in chunks:
            yield from self.push(rows)
        yield from self.rest()

    def rest(self) -> Iterator[np.ndarray]:
        """Yield the last, shorter block, if any rows are left."""
        if self._filled:
            assert self._buf is not None
            filled, self._filled = self._filled, 0
            yield self._buf[:filled]
