"""Parquet recordings: columns named as a CSV's (``t_ns``/``t_s``..., ``ax_g``... or given).

Read with pyarrow, only the columns used; the time column may be numbers (its unit from
its name, ``--time-unit``, else seconds) or an Arrow timestamp. A ``label`` and a
``temperature`` column are read if present, as in a CSV. This is also the form
``calibrate --apply OUT.parquet`` writes (:mod:`accel_selfcal.signal_out`).
"""
import pathlib
from typing import Any, Optional

import numpy as np

from accel_selfcal.core.types import Recording
from accel_selfcal.recordings.common import (RecordingError, StrPath, TIME_UNITS,
                                             _pick_columns, _recording, _resolve_units,
                                             _time_scale, temperature_column)


def load_parquet(path: StrPath, units: Optional[str] = None, columns: Optional[str] = None,
                 time_unit: Optional[str] = None) -> Recording:
    """Return the Recording of a Parquet file."""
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
    # row group by row group into an array made once: no whole table beside the array.
    # Each group is decoded by Arrow's own pool (its columns in parallel; one thread in a
    # cohort's workers): faster than one decoding thread ahead of the copy, measured in
    # docs/sensors.md
    xyz = np.empty((n, 3))
    # times of the common types (nanosecond timestamps, int64, float64) also go straight
    # into their array; any other type, or a null met, is gathered and converted below
    direct = time_type in (pa.timestamp('ns'), pa.int64(), pa.float64())
    t = np.empty(n, np.float64 if time_type == pa.float64() else np.int64) if direct else None
    parts: dict[str, list[Any]] = {name: [] for name in wanted[4:]}
    if not direct:
        parts[t_name] = []
    lo = 0
    try:
        for i in range(handle.num_row_groups):
            group = handle.read_row_group(i, columns=wanted, use_threads=True)
            hi = lo + group.num_rows
            if hi > n:
                raise ValueError('more rows than the footer says')
            for k, name in enumerate(axes):
                col = group.column(name)
                xyz[lo:hi, k] = col.to_numpy() if col.null_count == 0 else \
                    col.cast(pa.float64()).fill_null(float('nan')).to_numpy()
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
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise RecordingError(f'{path}: cannot read: {exc}') from None
    if lo != n:
        raise RecordingError(f'{path}: cannot read: {lo} rows where the footer says {n}')
    rest = {name: pa.chunked_array(got, schema.field(name).type)
            for name, got in parts.items()}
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
    return _recording(path, t, xyz, scale, units, labels, 'parquet', meta, explicit=named,
                      temperature=temperature)
