"""Parquet recordings: columns named as a CSV's (``t_ns``/``t_s``..., ``ax_g``... or given).

Read with pyarrow, only the columns used; the time column may be numbers (its unit from
its name, ``--time-unit``, else seconds) or an Arrow timestamp. A ``label`` and a
``temperature`` column are read if present, as in a CSV. This is also the form
``calibrate --apply OUT.parquet`` writes (:mod:`accel_selfcal.signal_out`).
"""
import pathlib
from typing import Any, Iterator, NamedTuple, Optional

import numpy as np

from accel_selfcal.core.types import Recording
from accel_selfcal.recordings.common import (RecordingError, StrPath, TIME_UNITS,
                                             _UNIT_OF_SCALE, _checked_times, _pick_columns,
                                             _recording, _resolve_units, _time_scale,
                                             temperature_column)


class _File(NamedTuple):
    """A Parquet recording opened and its columns resolved (:func:`_open`)."""

    path: pathlib.Path
    handle: Any           # pyarrow.parquet.ParquetFile
    t_name: str
    axes: list[str]
    units: str
    extra: list[str]      # 'label' when present
    temp_name: Optional[str]
    wanted: list[str]     # the columns read: time, the axes, then extra and temperature
    rows: int
    time_type: Any        # the time column's Arrow type
    scale: int            # ns per time unit
    named: bool           # the unit was named (a timestamp, a suffix, --time-unit)


def _open(path, units, columns, time_unit) -> _File:
    """Open ``path`` and resolve its columns, units and time unit (the checks of a read)."""
    path = pathlib.Path(path)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise RecordingError(f'{path}: Parquet files are read by pyarrow: pip install '
                             'pyarrow') from None
    try:
        handle = pq.ParquetFile(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise RecordingError(f'{path}: not a Parquet file: {exc}') from None
    schema = handle.schema_arrow
    names = list(schema.names)
    t_name, axes, found_units = _pick_columns(names, columns, str(path))
    units = _resolve_units(units, found_units, axes, str(path))
    extra = [n for n in ('label',) if n in names]
    temp_name = temperature_column([n for n in names if n not in (t_name, *axes)])
    wanted = [t_name, *axes, *extra] + ([temp_name] if temp_name else [])
    n = handle.metadata.num_rows
    if n == 0:
        raise RecordingError(f'{path}: no samples')
    time_type = schema.field(t_name).type
    if pa.types.is_timestamp(time_type):
        scale, named = TIME_UNITS['ns'], True
    elif pa.types.is_integer(time_type) or pa.types.is_floating(time_type):
        default = TIME_UNITS['ns'] if pa.types.is_integer(time_type) else TIME_UNITS['s']
        scale, named = _time_scale(t_name, time_unit, default)
    else:
        raise RecordingError(f'{path}: {t_name!r} is {time_type}, not numbers or '
                             'timestamps')
    for name in axes:
        kind = schema.field(name).type
        if not (pa.types.is_integer(kind) or pa.types.is_floating(kind)):
            raise RecordingError(f'{path}: {name!r} is {kind}, not numbers')
    return _File(path, handle, t_name, list(axes), units, extra, temp_name, wanted, n,
                 time_type, scale, named)


def _direct_time(pa, time_type):
    """Return the numpy dtype the time column is copied into as it is, or None."""
    if time_type == pa.float64():
        return np.float64
    return np.int64 if time_type in (pa.timestamp('ns'), pa.int64()) else None


def _axes_into(pa, group, axes, out):
    """Copy a row group's axis columns into ``out`` (k, 3) float64; nulls become NaN."""
    for k, name in enumerate(axes):
        col = group.column(name)
        out[:, k] = col.to_numpy() if col.null_count == 0 else \
            col.cast(pa.float64()).fill_null(float('nan')).to_numpy()


def load_parquet(path: StrPath, units: Optional[str] = None, columns: Optional[str] = None,
                 time_unit: Optional[str] = None) -> Recording:
    """Return the Recording of a Parquet file."""
    import pyarrow as pa
    f = _open(path, units, columns, time_unit)
    path, handle, t_name, axes, units = f.path, f.handle, f.t_name, f.axes, f.units
    extra, temp_name, wanted, n, time_type = f.extra, f.temp_name, f.wanted, f.rows, f.time_type
    schema = handle.schema_arrow
    # row group by row group into an array made once: no whole table beside the array.
    # Each group is decoded by Arrow's own pool (its columns in parallel; one thread in a
    # cohort's workers): faster than one decoding thread ahead of the copy, measured in
    # docs/sensors.md
    xyz = np.empty((n, 3))
    # times of the common types (nanosecond timestamps, int64, float64) also go straight
    # into their array; any other type, or a null met, is gathered and converted below
    kind = _direct_time(pa, time_type)
    direct = kind is not None
    t = np.empty(n, kind) if direct else None
    parts: dict[str, list[Any]] = {name: [] for name in wanted[4:]}
    if not direct:
        parts[t_name] = []
    lo = 0
    try:
        for group in _row_groups(f, wanted):
            hi = lo + group.num_rows
            _axes_into(pa, group, axes, xyz[lo:hi])
            if t is not None:
                col = group.column(t_name)
                if col.null_count == 0:
                    t[lo:hi] = col.to_numpy().view(t.dtype)
                else:
                    t = None   # the time column is read again, whole, below
            for name, got in parts.items():
                got.extend(group.column(name).chunks)
            lo = hi
        if t is None and t_name not in parts:
            parts[t_name] = handle.read(columns=[t_name], use_threads=True).column(0).chunks
    except RecordingError:
        raise   # (_row_groups': the file's own reason, said once)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise RecordingError(f'{path}: cannot read: {exc}') from None
    rest = {name: pa.chunked_array(got, schema.field(name).type)
            for name, got in parts.items()}
    owned = t is not None   # (the array made above: its float times become ns in place)
    if t is None:
        time_col = rest[t_name]
        if pa.types.is_timestamp(time_type):
            t = time_col.cast(pa.timestamp('ns')).cast(pa.int64()).to_numpy()
        else:
            if time_col.null_count:
                raise RecordingError(f'{path}: {t_name!r} has empty times')
            t = time_col.to_numpy()
    labels = None
    if 'label' in extra:
        labels = np.asarray(rest['label'].cast(pa.string()).to_pylist(), dtype=object)
    temperature = None
    if temp_name is not None:
        col = rest[temp_name]
        if pa.types.is_integer(col.type) or pa.types.is_floating(col.type):
            temperature = col.cast(pa.float64()).fill_null(float('nan')).to_numpy()
    meta = {'time': t_name, 'axes': list(axes)}
    if temp_name is not None:
        meta['temperature'] = temp_name
    return _recording(path, t, xyz, f.scale, units, labels, 'parquet', meta,
                      explicit=f.named, temperature=temperature, times_owned=owned)


class ParquetPasses:
    """A Parquet recording read in passes, never whole (``calibrate --apply``'s long files).

    :func:`open_passes` opens one. :meth:`chunks` yields its samples row group by row
    group, each pass anew, the first pass also filling :attr:`t` (the time column as the
    file holds it); :meth:`head` then checks the times as a read does. The values are
    those :func:`load_parquet` gives.
    """

    def __init__(self, f: _File) -> None:
        self.file = f
        self.t: Optional[np.ndarray] = None   # the times, once a pass has read them all
        self.null_time = False                # a null time met: the file is read whole

    @property
    def rows(self) -> int:
        """The samples in the file (its footer's count)."""
        return self.file.rows

    def head(self) -> Recording:
        """Return the Recording's times, rate and metadata; its samples stay in the file.

        The times (:attr:`t`, read by a whole pass) are checked as :func:`load_parquet`
        checks them (the same errors). The samples, ``raw``, are a read-only stand-in of
        NaN rows of the file's length.
        """
        f = self.file
        assert self.t is not None, 'a whole pass reads the times first'
        t_ns, rate = _checked_times(f.path, self.t, f.scale, f.t_name, f.named)
        meta = {'source': str(f.path), 'reader': 'parquet', 'input_units': f.units,
                'columns': {'time': f.t_name, 'axes': list(f.axes),
                            'time_unit': _UNIT_OF_SCALE.get(f.scale)},
                'non_finite_raw': None}
        raw = np.broadcast_to(np.full(3, np.nan), (f.rows, 3))
        return Recording(t_ns=t_ns, raw=raw, rate_hz=rate, meta=meta)

    def chunks(self) -> Iterator[tuple[Optional[np.ndarray], np.ndarray]]:
        """Yield ``(times or None, samples (k, 3) float64)`` row group by row group.

        The times (as the file holds them, a view of :attr:`t`) come with every chunk of
        the first pass, which fills :attr:`t`; None after (or with a null time met:
        :attr:`null_time`). The samples are one buffer reused: valid until the next chunk.
        """
        import pyarrow as pa
        f = self.file
        first = self.t is None
        if first:
            t = np.empty(f.rows, _direct_time(pa, f.time_type))
        buf = None
        lo = 0
        for group in self._groups([f.t_name, *f.axes] if first else f.axes):
            k = group.num_rows
            if buf is None or buf.shape[0] < k:
                buf = np.empty((k, 3))
            _axes_into(pa, group, f.axes, buf[:k])
            times = None
            if first and not self.null_time:
                col = group.column(f.t_name)
                if col.null_count:
                    self.null_time = True
                else:
                    times = t[lo:lo + k]
                    times[...] = col.to_numpy().view(t.dtype)
            lo += k
            yield times, buf[:k]
        if first and not self.null_time:
            self.t = t

    def _groups(self, columns: list[str]) -> Iterator[Any]:
        """Yield the row groups of ``columns``, the next decoded while this one is used."""
        return _row_groups(self.file, columns, ahead=True)


def _row_groups(f: _File, columns: list[str], ahead: bool = False) -> Iterator[Any]:
    """Yield the row groups of ``columns``, their rows checked against the footer.

    Arrow's pool decodes each; ``ahead``: the next one in a thread while this one is used
    (the passes, which calibrate or write each; a whole read only copies each, and is
    faster without: docs/sensors.md). A damaged group, or rows other than the footer's
    count, is a RecordingError.
    """
    import concurrent.futures
    import contextlib
    import pyarrow as pa
    count = f.handle.num_row_groups

    def read(i):
        return f.handle.read_row_group(i, columns=columns, use_threads=True)
    lo = 0
    with (concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix='parquet-pass')
          if ahead else contextlib.nullcontext()) as pool:
        pending: Optional[concurrent.futures.Future] = None
        try:
            if pool is not None:
                pending = pool.submit(read, 0)
            for i in range(count):
                if pool is None:
                    group = read(i)
                else:
                    assert pending is not None   # (one is always ahead of the last)
                    group = pending.result()
                    pending = pool.submit(read, i + 1) if i + 1 < count else None
                lo += group.num_rows
                if lo > f.rows:
                    raise ValueError('more rows than the footer says')
                yield group
        except (pa.ArrowException, OSError, ValueError) as exc:
            raise RecordingError(f'{f.path}: cannot read: {exc}') from None
        finally:
            if pending is not None:
                pending.cancel()
    if lo != f.rows:
        raise RecordingError(f'{f.path}: cannot read: {lo} rows where the footer says '
                             f'{f.rows}')


def open_passes(path: StrPath, units: Optional[str] = None, columns: Optional[str] = None,
                time_unit: Optional[str] = None) -> Optional[ParquetPasses]:
    """Return ``path`` as :class:`ParquetPasses`, or None where it must be read whole.

    Read whole: a temperature column (the temperature fit takes every sample's), samples
    in counts (read whole as uint8 when they are whole counts), a time column of a type
    other than nanosecond timestamps, int64 or float64. Raises the errors
    :func:`load_parquet` raises for the file's columns and units.
    """
    import pyarrow as pa
    f = _open(path, units, columns, time_unit)
    if f.temp_name is not None or f.units == 'counts' or \
            _direct_time(pa, f.time_type) is None:
        return None
    return ParquetPasses(f)
