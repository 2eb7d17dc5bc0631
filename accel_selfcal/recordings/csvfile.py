"""CSV recordings: the package's own rules above pyarrow's parser for the body.

The rules: the header and preamble search, units, ActiGraph's clock checks, clear errors.

A header row, then one row per sample; a time column and three acceleration columns.
Column names and the unit are found in the header (``t_s``/``time``/``timestamp``...,
``ax ay az``/``acc_x``/``x``...; a unit in the names such as ``ax_g``, ``acc_x[m/s^2]``,
``raw_x``) or given (``--columns T,X,Y,Z``, ``--units``; for a file without a header,
as GENEActiv and Axivity exports are, 1-based field positions ``--columns 1,2,3,4``: the
data start at the first line that has those fields with a time in the first of them,
past any preamble); when the header allows more than one reading, or says no unit, the
error says what to give. Time is in seconds unless the column's name says ``_ms``,
``_us`` or ``_ns`` (or ``--time-unit``), or the column holds ISO-8601 date-times
(``2024-03-01 10:00:00.125``, a zone if any). The header may follow blank lines, ``#``
comments or a preamble; the delimiter is a comma, a semicolon (a decimal comma then read
too) or a tab. A ``label`` column, if present, becomes the labels; a ``temperature``
column (``temp``, ``temperature_c``, ``temperature [degC]``...) the per-sample
temperature in degC. A median sample rate outside ``PLAUSIBLE_RATE_HZ``, or values whose
magnitude says the other of g and m/s^2, is refused with the fix in the reason. A name
ending in ``.gz``, ``.xz``, ``.bz2`` or ``.zst`` is read through its decompressor. An
ActiGraph (ActiLife) raw-data export is read as it is: its preamble gives the clock,
the rate and the unit (:mod:`accel_selfcal.recordings.actigraph`).

The body is parsed by ``pyarrow.csv`` (:func:`_arrow_body`) with strict options: every
cell read a number (or a date-time, a label, a temperature) and every row as long as the
first. Whatever that strict read does not take (comment lines inside the body, cells
padded with spaces, empty cells, rows of another length, text where a number should be)
is read by the numpy reference path below it (``np.loadtxt`` and the row-by-row checks),
which gives the answer or the one-line reason as before; the two agree bit for bit on
every file both read (bench/bench_devices.py checks a 4.32 M-row file).
"""
import contextlib
import csv
import mmap
import pathlib
import re
import warnings
from typing import Any, Optional

import numpy as np

from accel_selfcal.core.types import Recording
from accel_selfcal.core.units import INPUT_UNITS
from accel_selfcal.recordings import actigraph
from accel_selfcal.recordings.common import (RecordingError, StrPath, TIME_UNITS,
                                             _pick_columns, _recording, _resolve_units,
                                             _time_scale, temperature_column)
from accel_selfcal.recordings.compression import (STREAM_ERRORS, check_stream,
                                                  compression_of, open_binary, open_text)
from accel_selfcal.recordings.csvrows import rows, split, too_long
from accel_selfcal.recordings.datetimes import (_DATETIME, _DATETIME_HELP, _datetimes_ns,
                                                _text)


#: Delimiters a CSV header is tried with (the one giving the most fields wins).
_DELIMITERS = (',', ';', '\t')


#: How many lines from the top are searched for the header (preambles, comments, blanks).
_HEADER_SEARCH_LINES = 60


#: How many lines from the top are searched for the first data row of a file without a
#: header (``--columns`` as positions; a GENEActiv export has a 100-line preamble).
_DATA_SEARCH_LINES = 1000


def load_csv(path: StrPath, units: Optional[str] = None, columns: Optional[str] = None,
             time_unit: Optional[str] = None, progress: Optional[bool] = None) -> Recording:
    """Return the Recording of a CSV file (see the module's docstring for the format).

    The header is the first line (of the first ``_HEADER_SEARCH_LINES``, past blank lines,
    ``#`` comments and a preamble) whose names hold a time and three acceleration columns
    (or ``columns``); its delimiter is a comma, a semicolon or a tab, whichever splits it
    into the most fields. Quoted fields, a UTF-8 byte-order mark and, with semicolons, a
    decimal comma are read. ``progress``: draw a bar of the bytes read (None: on a
    terminal only).
    """
    path = pathlib.Path(path)
    try:
        with open_binary(path) as handle:
            head = handle.read(4096)
    except STREAM_ERRORS as exc:   # gzip.BadGzipFile is an OSError
        if compression_of(path) is None:
            raise RecordingError(f'{path}: cannot read: {exc}') from None
        raise RecordingError(f'{path}: damaged {compression_of(path)} data ({exc})') from None
    control = sum(b < 9 or 13 < b < 32 for b in head)
    if b'\x00' in head or control > 0.05 * max(len(head), 1):
        raise RecordingError(f'{path}: not a text file (binary data); a CSV needs a header '
                             'row and one row per sample')
    try:
        try:
            return _load_csv(path, units, columns, time_unit, 'utf-8-sig', progress)
        except UnicodeDecodeError:   # not UTF-8: a Windows export (Latin-1 decodes any byte)
            return _load_csv(path, units, columns, time_unit, 'latin-1', progress)
    except csv.Error as exc:   # the field limit where no line number was at hand
        if 'field limit' in str(exc):
            raise too_long(path) from None
        raise RecordingError(f'{path}: {exc}') from None
    except STREAM_ERRORS as exc:   # a damaged stream, past its head
        if compression_of(path) is None:
            raise RecordingError(f'{path}: cannot read: {exc}') from None
        raise RecordingError(f'{path}: damaged {compression_of(path)} data ({exc})') from None
    except RecordingError:
        if compression_of(path) is not None:
            check_stream(path)   # damage inside the stream reads as a bad row: name the damage
        raise


def _load_csv(path, units, columns, time_unit, enc, progress=None):
    head = _head_lines(path, enc)
    positions = _positions(columns)
    clock = actigraph.clock(path, head) if positions is None else None
    try:
        found = _find_header(path, head, columns, clock)   # (numbers it names: by name)
    except RecordingError:
        if positions is None:
            raise
        # no header: the fields are named by where they are
        found = _find_data(path, enc, positions)
        if units is None:
            raise RecordingError(f'{path}: columns given by position carry no unit: give '
                                 f'--units ({" | ".join(INPUT_UNITS)})') from None
    line_no, delim, header, t_name, axes, found_units = found
    if clock is not None:
        found_units = found_units or 'g'   # ActiLife writes g
        if time_unit:
            raise RecordingError(f'{path}: the ActiGraph preamble gives the times; '
                                 '--time-unit is for a numeric time column')
    units = _resolve_units(units, found_units, axes, str(path))
    idx = [header.index(name) for name in (t_name or axes[0], *axes)]
    decimal_comma = delim == ';' and _decimal_comma(path, line_no, idx, enc)
    dated = clock is None and _dated(path, line_no, delim, idx[0], enc)
    if dated and time_unit:
        raise RecordingError(f'{path}: {t_name!r} holds date-times, which carry their unit; '
                             '--time-unit is for numeric times')
    # date-times are read apart (_datetimes_ns); a preamble's clock needs no time column
    num_idx = idx[1:] if dated or clock is not None else idx
    label_col = header.index('label') if 'label' in header else None
    temp_name = temperature_column([h for h in header if h not in (t_name, *axes)])
    temp_col = None if temp_name is None else header.index(temp_name)

    streams: Optional[list] = [] if clock is not None else None   # (ActiLife: its tail)
    body = _arrow_body(path, enc, line_no, delim, decimal_comma, num_idx,
                       idx[0] if dated else None, label_col, temp_col, progress, streams)
    mended = False
    times = None   # a numeric time column pyarrow read apart from the axes
    if body is not None:
        data, cells, labels, temperature = body
        if not dated and clock is None:
            times, cells = cells, None
    else:
        data, cells, labels, temperature, mended = _numpy_body(
            path, enc, line_no, delim, decimal_comma, header, t_name, idx, num_idx, dated,
            label_col, temp_col)
    if data.shape[0] == 0:
        raise RecordingError(f'{path}: no samples after the header')
    meta = {'time': t_name, 'axes': list(axes)}
    if temp_name is not None:
        meta['temperature'] = temp_name
    if isinstance(header, _FieldNames):   # no header: say where the data were taken to start
        meta['first_data_line'] = header.first_line
    if clock is not None:
        read = streams[-1] if body is not None and streams else None
        t = actigraph.row_times(path, clock, data.shape[0], line_no, delim, enc,
                                None if t_name is None else header.index(t_name),
                                tail=None if read is None else (read.tail, read.cut))
        meta.update(time_format='actigraph preamble', rate_hz=clock['rate_hz'])
        # (the preamble's rate is in range, actigraph.clock: the times' rate is too)
        return _recording(path, t, data, TIME_UNITS['ns'], units, labels, 'csv', meta,
                          temperature=temperature)
    if dated:
        if cells.dtype == np.int64:   # parsed by pyarrow (_arrow_datetimes)
            t, bad, why = cells, None, None
        else:
            t, bad, why = _datetimes_ns(cells)
        if bad is not None:
            where = _data_line(path, line_no, delim, enc, bad)
            reason = f': {why}' if why else f' is not {_DATETIME_HELP}'
            raise RecordingError(f'{path}: line {where}, column {t_name!r}: '
                                 f'{_text(cells[bad])!r}{reason}')
        meta['time_format'] = 'date-time'
        return _recording(path, t, data, TIME_UNITS['ns'], units, labels, 'csv', meta,
                          temperature=temperature, clock='date-time')
    scale, named = _time_scale(t_name, time_unit)
    if times is None:   # (the numpy path: the time is the first column read)
        times, data = data[:, 0], data[:, 1:4]
    t = times   # (our own array: its float64 times become the nanoseconds in place)
    # the ends alone (no array made): a NaN makes both NaN, so finite ends are finite times
    ends = (float(t.min()), float(t.max())) if t.size else None
    if ends and np.all(np.isfinite(ends)) and max(-ends[0], ends[1]) >= 2.0 ** 53:
        # integers past float64's 53 bits (epoch nanoseconds): read them exactly
        exact = _arrow_int_column(path, line_no, delim, idx[0])
        if exact is None:
            try:
                exact = _loadtxt(path, enc, line_no, delim, decimal_comma, mended,
                                 [idx[0]], np.int64)[:, 0]
            except ValueError:
                pass   # not integers: float64 it is
        t = t if exact is None else exact
    return _recording(path, t, data, scale, units, labels, 'csv', meta,
                      explicit=named, temperature=temperature, times_owned=True)


# -- the body: pyarrow, strict ----------------------------------------------------------------
#: Bytes per block pyarrow parses at a time (and between progress updates). 1 MiB: at
#: 4 MiB the same CPU time, but the peak RSS of a 4.32 M-row read was 474 MB, not 336 MB
#: (glibc keeps freed blocks of that size in its heap rather than giving them back).
_BLOCK_BYTES = 1 << 20


#: A plain file's arrays are reserved for its rows as estimated from this many bytes at
#: the top of its body, taking the rows below :data:`_SHORTER` times as long: pages never
#: written are never memory, and arrays this size are never moved or zero-filled while
#: they fill (rows shorter still: the arrays grow as for a compressed file).
_SAMPLE_BYTES = 1 << 20
_SHORTER = 0.75


def _arrow_body(path, enc, line_no, delim, decimal_comma, num_idx, time_col, label_col,
                temp_col, progress=None, tail=None):
    """Return ``(numbers (N, k) float64, time cells or None, labels, temperature)``.

    ``tail``: a list that a compressed file's last bytes (:data:`_TAIL_BYTES` of its
    decompressed stream, as parsed) are appended to, for a check of its last row.

    Read by pyarrow from the line after the header: ``num_idx`` as float64, the date-time
    column ``time_col`` (if any) parsed to int64 ns (:func:`_arrow_datetimes`), the label
    and temperature columns if any. None when pyarrow's strict read does not take the body
    (any error or empty cell): the numpy path decides then, with its own answer or reason.
    A numeric time column (the first of four ``num_idx``) comes back apart, as the time
    cells (float64), the numbers then being the three axes: two arrays, each contiguous.
    """
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:   # the numpy path reads every file, only slower
        return None
    wanted = {i: pa.float64() for i in num_idx}
    if time_col is not None:
        wanted[time_col] = pa.string()
    if label_col is not None:   # (a few distinct labels: one str object each, _take_batch)
        wanted[label_col] = pa.dictionary(pa.int32(), pa.string())
    if temp_col is not None:
        wanted.setdefault(temp_col, pa.float64())
    names = {i: f'f{i}' for i in wanted}
    read_opts = pacsv.ReadOptions(autogenerate_column_names=True, block_size=_BLOCK_BYTES,
                                  encoding='utf8' if enc == 'utf-8-sig' else enc)
    parse_opts = pacsv.ParseOptions(delimiter=delim, quote_char='"', double_quote=True,
                                    newlines_in_values=False, ignore_empty_lines=True)
    conv_opts = pacsv.ConvertOptions(
        column_types={names[i]: kind for i, kind in wanted.items()},
        include_columns=[names[i] for i in sorted(wanted)],
        decimal_point=',' if decimal_comma else '.', null_values=[''],
        strings_can_be_null=False, quoted_strings_can_be_null=False)
    from accel_selfcal.progress import Progress
    size = _size(path)
    plain = compression_of(path) is None
    # batch by batch into arrays made once: a batch's text (date-times, labels) is dropped
    # as soon as it is converted; the system allocator gives freed batches back (Arrow's
    # own pools keep them, which raised the peak RSS by the whole table)
    numeric_time = time_col is None and len(num_idx) == 4
    start = 0
    if plain:
        try:
            with open(path, 'rb') as raw:
                for _ in range(line_no + 1):
                    raw.readline()
                start = raw.tell()
                sample = raw.read(_SAMPLE_BYTES)
        except OSError:
            return None
        lines = sample.count(b'\n')
        cap = None if lines < 16 else int((size - start) / (_SHORTER * len(sample) / lines))
    else:
        cap = None

    def fresh() -> dict[str, Any]:
        return {
            'data': _Growing((3 if numeric_time else len(num_idx),), capacity=cap),
            'time': _Growing((), np.float64 if numeric_time else np.int64,
                             capacity=cap if (numeric_time or time_col is not None) else 0),
            'label': None if label_col is None else _Growing((), object, capacity=cap),
            'temp': _Growing((), capacity=cap if temp_col is not None else 0)}
    parts = fresh()
    try:
        with Progress(size, f'reading {path.name}', enabled=progress, unit='B') as bar, \
                contextlib.ExitStack() as stack:
            taken = None
            if plain:   # on every core, a chunk at a time (None: quotes, streamed below)
                taken = _threaded_body(path, start, read_opts, parse_opts, conv_opts, delim,
                                       lambda batch: _take_batch(
                                           batch, names, num_idx, time_col, label_col,
                                           temp_col, parts, numeric_time), bar)
                if taken is False:
                    return None
                if taken is None:
                    parts = fresh()
            if taken:
                pass
            elif plain:   # read by Arrow itself from the body's first byte
                source = stack.enter_context(pa.OSFile(str(path)))
                source.seek(start)
            else:   # through Python's decompressor, the bar advanced as it reads the disk
                stream = stack.enter_context(open_binary(path))
                for _ in range(line_no + 1):
                    stream.readline()
                source = _Counted(stream, bar)
                if tail is not None:
                    tail.append(source)   # (its tail once the stream is read)
            reader = () if taken else pacsv.open_csv(
                source, read_options=read_opts, parse_options=parse_opts,
                convert_options=conv_opts, memory_pool=pa.system_memory_pool())
            last = 0
            for batch in reader:
                if not _take_batch(batch, names, num_idx, time_col, label_col, temp_col,
                                   parts, numeric_time):
                    return None
                if plain:
                    where = source.tell()
                    bar.update(where - last)
                    last = where
    except (pa.ArrowException, ValueError, OSError, EOFError):
        return None
    data = parts['data'].array()
    cells = parts['time'].array() if (time_col is not None or numeric_time) else None
    labels = None
    if label_col is not None:
        labels = parts['label'].array()
    temperature = parts['temp'].array() if temp_col is not None else None
    return data, cells, labels, temperature


#: A plain file's body is parsed this many bytes at a time by ``pyarrow.csv.read_csv``,
#: which spreads a chunk's blocks over every core (``open_csv``, the streaming reader, is
#: single-threaded; bench/bench_devices.py times pyarrow's parse on one thread and on all);
#: the peak RSS grows by about one chunk and its table (16 MiB of text, about as much
#: again in columns).
_CHUNK_BYTES = 16 << 20


#: Chunks parsed ahead of the one converted (each in its own thread). Two ahead were no
#: faster than one on the issue's 4.32 M-row file (best of 12 alternating fresh runs: 0.468 s
#: against 0.480 s, medians 0.58 s and 0.64 s, within this machine's noise) and hold one
#: chunk more.
_AHEAD = 1


#: The first byte of a line that is not empty, and the end of a line.
_NOT_NEWLINE = re.compile(rb'[^\r\n]')
_NEWLINE = re.compile(rb'[\r\n]')


def _threaded_body(path, start, read_opts, parse_opts, conv_opts, delim, take, bar):
    """Parse a plain file's body from byte ``start``, chunk by chunk on every core.

    Each chunk (:data:`_CHUNK_BYTES`, more where one line is longer) ends at a line's end
    and is parsed by ``read_csv`` with ``read_opts``' block size and encoding, its batches
    handed in order to ``take`` (False: the strict read gives way). Every row must have the
    fields of the body's first row, as in the stream (named ``f0``... as pyarrow names
    them), so a row of another length is pyarrow's error, as there. Returns True when the
    whole body was taken, False when ``take`` refused a batch, None when the body holds a
    quote character: a quoted field may hold a newline, which the streaming reader reads
    by its own block boundaries; the caller streams such a body (the bar set back to
    0). The bar counts the file's bytes from its first, as the stream's does.
    pyarrow's errors are raised, in the order of the chunks.

    The next :data:`_AHEAD` chunks are parsed (each in a thread: pyarrow's parse holds no
    lock) while ``take`` converts this one's batches, so neither the conversion nor the
    end of one chunk's parse leaves a core idle: that many chunks more of text and
    columns in memory.
    """
    import collections
    import concurrent.futures
    import pyarrow as pa
    import pyarrow.csv as pacsv
    options = None
    pos = start   # the file's byte where the next chunk starts (the bar counts from 0)
    want = _CHUNK_BYTES
    # (a chunk's parse, its bytes), oldest first
    ahead: collections.deque[tuple[concurrent.futures.Future, int]] = collections.deque()

    def parse(data, cut):
        return pacsv.read_csv(pa.py_buffer(memoryview(data)[:cut]), read_options=options,
                              parse_options=parse_opts, convert_options=conv_opts,
                              memory_pool=pa.system_memory_pool())

    def take_oldest():
        parsed, size = ahead.popleft()
        table = parsed.result()   # (its parse's error raised here, in the chunks' order)
        for batch in table.to_batches():
            if not take(batch):
                return False
        bar.update(size)
        return True

    def take_all():   # (every chunk parsed ahead, oldest first; False: a batch refused)
        while ahead:
            if not take_oldest():
                return False
        return True

    with open(path, 'rb') as raw, concurrent.futures.ThreadPoolExecutor(_AHEAD) as pool:
        if _holds_quote(raw, start):   # before any chunk is parsed: none parsed twice
            return None
        bar.update(start)
        raw.seek(start)
        while True:
            data = raw.read(want)
            if not data:
                return take_all()
            cut = len(data)
            if cut == want:   # (a shorter read is the file's end)
                cut = max(data.rfind(b'\n'), data.rfind(b'\r')) + 1
                if cut == 0:   # one line longer than the chunk: read more of it
                    raw.seek(pos)
                    want *= 2
                    continue
                raw.seek(pos + cut)
                want = _CHUNK_BYTES
            if data.find(b'"', 0, cut) >= 0:
                if not take_all():   # (what was parsed before it comes first, as it would)
                    return False
                bar.update(-pos)
                return None
            if options is None:
                row = _NOT_NEWLINE.search(data, 0, cut)
                if row is None:   # blank lines only, so far
                    pos += cut
                    bar.update(cut)
                    continue
                end = _NEWLINE.search(data, row.start(), cut)
                fields = data.count(delim.encode(), row.start(),
                                    cut if end is None else end.start()) + 1
                options = pacsv.ReadOptions(
                    column_names=[f'f{i}' for i in range(fields)],
                    block_size=read_opts.block_size, encoding=read_opts.encoding)
            ahead.append((pool.submit(parse, data, cut), cut))
            if len(ahead) > _AHEAD and not take_oldest():
                return False
            pos += cut


def _holds_quote(raw, start):
    """Return whether the open file ``raw`` holds a quote character at or past ``start``.

    Searched in the file's pages mapped read-only (memchr over the page cache: about 8 ms
    for 184 MB here), so a body with a quote is streamed from its first byte without a
    chunk parsed first and thrown away.
    """
    try:
        with mmap.mmap(raw.fileno(), 0, access=mmap.ACCESS_READ) as pages:
            return pages.find(b'"', start) >= 0
    except (ValueError, OSError):   # an empty file (nothing to map), or not mappable
        return False


class _Growing:
    """An array appended to batch by batch, grown in place.

    ``ndarray.resize`` reallocates (on Linux a large block is moved by ``mremap``, not
    copied), so the peak is the result plus one batch, not twice the result as with a
    list of parts and ``np.concatenate``. ``capacity``: the rows reserved at the start
    (an upper bound where one is known: the array is then never moved).
    """

    def __init__(self, row_shape, dtype=np.float64, capacity=None):
        rows = 1 << 16 if capacity is None else max(int(capacity), 1)
        try:
            self._a = np.empty((rows,) + tuple(row_shape), dtype=dtype)
        except MemoryError:   # a reservation the system refuses: grown as needed
            self._a = np.empty((1 << 16,) + tuple(row_shape), dtype=dtype)
        self._n = 0

    def reserve(self, k):
        """Return the next ``k`` rows to be written (a view), counted as appended."""
        if self._n + k > self._a.shape[0]:
            # (numpy zero-fills what resize adds: grown by a quarter, not doubled, so
            # the untouched spare is never more than a quarter of the result)
            rows = max(self._a.shape[0] + self._a.shape[0] // 4, self._n + k)
            self._a.resize((rows,) + self._a.shape[1:], refcheck=False)
        view = self._a[self._n:self._n + k]
        self._n += k
        return view

    def append(self, block):
        """Append the rows of ``block``."""
        self.reserve(block.shape[0])[...] = block

    def array(self):
        """Return the rows appended (the spare capacity given back)."""
        self._a.resize((self._n,) + self._a.shape[1:], refcheck=False)
        return self._a


#: Distinct labels of a batch up to which they are trimmed by ``str.strip`` (which trims
#: exactly what pyarrow's ``utf8_trim_whitespace`` does, the characters ``str.isspace``
#: holds: every code point was compared), so that a file of a few labels needs no import
#: of ``pyarrow.compute`` (about 0.1 s); more are trimmed by pyarrow.
_FEW_LABELS = 1 << 10


def _take_batch(batch, names, num_idx, time_col, label_col, temp_col, parts,
                numeric_time=False):
    """Convert one record batch into ``parts``; False when the strict read must give way.

    ``numeric_time``: the first of ``num_idx`` is the time, kept apart from the axes.
    """
    columns = dict(zip(batch.schema.names, batch.columns))
    for i, name in names.items():
        if columns[name].null_count and i != temp_col:
            return False   # an empty cell: the numpy path's missing values
    if time_col is not None:   # checked first: a refused batch writes nothing
        stamps = _arrow_datetimes(columns[names[time_col]])
        if stamps is None:
            return False
        parts['time'].append(stamps)
    axes = num_idx
    if numeric_time:
        parts['time'].append(columns[names[num_idx[0]]].to_numpy())
        axes = num_idx[1:]
    block = parts['data'].reserve(batch.num_rows)
    for k, i in enumerate(axes):
        block[:, k] = columns[names[i]].to_numpy()
    if label_col is not None:   # each distinct label trimmed once, the rows index it
        coded = columns[names[label_col]]
        if len(coded.dictionary) <= _FEW_LABELS:   # (without pyarrow.compute's import)
            texts = np.array([v.strip() for v in coded.dictionary.to_pylist()], dtype=object)
        else:
            import pyarrow.compute as pc
            texts = pc.utf8_trim_whitespace(coded.dictionary).to_numpy(zero_copy_only=False)
        # into the labels' array itself ('clip': a dictionary's indices are in range, and
        # 'raise' would index into a temporary first)
        np.take(texts, coded.indices.to_numpy(), out=parts['label'].reserve(batch.num_rows),
                mode='clip')
    if temp_col is not None:
        parts['temp'].append(columns[names[temp_col]].to_numpy(zero_copy_only=False)
                             .astype(np.float64))
    return True


def _size(path):
    """Return the bytes on disk of ``path`` (what the progress bar counts; compressed too)."""
    try:
        return path.stat().st_size
    except OSError:
        return 0


#: The last bytes of a compressed stream kept as it is read (a row's worth many times over).
_TAIL_BYTES = 1 << 16


class _Counted:
    """A binary reader that advances a progress bar by the bytes read from the disk.

    ``tail``: the last :data:`_TAIL_BYTES` (at most) of what was read; ``cut``: whether
    bytes were read before them (so the tail's first line may be a part).
    """

    def __init__(self, handle, bar):
        self._handle = handle
        self._bar = bar
        self._disk = getattr(handle, 'fileobj', None) or getattr(handle, '_fp', None)
        self._last = 0
        self.closed = False
        self.tail = b''
        self.cut = False

    def read(self, n=-1):
        """Return up to ``n`` bytes; advance the bar; keep the tail."""
        chunk = self._handle.read(n)
        self.cut = self.cut or len(self.tail) + len(chunk) > _TAIL_BYTES
        # (only the chunk's end is copied: the stream passes through here once, whole)
        self.tail = (self.tail + chunk[-_TAIL_BYTES:])[-_TAIL_BYTES:]
        where = self._where()
        if where is not None:
            self._bar.update(where - self._last)
            self._last = where
        return chunk

    def _where(self):
        for handle in (self._disk, self._handle):
            try:
                return handle.tell() if handle is not None else None
            except (OSError, AttributeError, ValueError):
                continue
        return None

    def readable(self):
        """Return True (a reader)."""
        return True

    def close(self):
        """Do nothing: the caller closes the file."""
        self.closed = True


def _arrow_datetimes(column):
    """Return int64 ns of a date-time column parsed by pyarrow, or None.

    pyarrow's ISO-8601 parser takes more forms than the package's (a time without seconds,
    a date alone) and reads a fraction after a comma as none, so it is used only where the
    two must agree: every cell of one width, with a ``.`` fraction or none, and no zone in
    the first cell; a cell it cannot parse (an impossible date, a zone, a GENEActiv
    ``:`` fraction, past nanoseconds or 2262) gives None, and the package's own parser
    (:func:`~accel_selfcal.recordings.datetimes._datetimes_ns`) reads or names it.
    """
    import pyarrow as pa
    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    chunks = [c for c in chunks if len(c)]
    if not chunks:
        return np.zeros(0, dtype=np.int64)
    cell = chunks[0][0].as_py()
    first = _DATETIME.match(cell)
    if first is None or first.group(4) is not None or cell != cell.strip():
        return None
    width = len(cell.encode())
    out = []
    for arr in chunks:   # chunk by chunk: no copy of the whole column
        n = len(arr)
        offsets = np.frombuffer(arr.buffers()[1], dtype=np.int32, count=n + 1,
                                offset=arr.offset * 4)
        if offsets[-1] - offsets[0] != n * width or np.any(np.diff(offsets) != width):
            return None
        if width > 19:
            data = np.frombuffer(arr.buffers()[2], dtype=np.uint8, count=n * width,
                                 offset=int(offsets[0]))
            if not np.all(data[19::width] == ord('.')):
                return None
        try:
            stamps = arr.cast(pa.timestamp('ns'))
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
            return None
        if stamps.null_count:
            return None
        out.append(stamps.cast(pa.int64()).to_numpy())
    return out[0] if len(out) == 1 else np.concatenate(out)


def _arrow_int_column(path, line_no, delim, col):
    """Return column ``col`` read as int64 by pyarrow, or None.

    In no encoding but pyarrow's own: the column's digits are ASCII, the same bytes in
    either encoding the reader takes (UTF-8, Latin-1), and pyarrow decodes no column it
    does not convert (a Latin-1 label beside them is not read).
    """
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
        with open_binary(path) as raw:
            for _ in range(line_no + 1):
                raw.readline()
            table = pacsv.read_csv(
                raw, read_options=pacsv.ReadOptions(autogenerate_column_names=True),
                parse_options=pacsv.ParseOptions(delimiter=delim),
                convert_options=pacsv.ConvertOptions(column_types={f'f{col}': pa.int64()},
                                                     include_columns=[f'f{col}']))
    except (ImportError, ValueError, OSError, EOFError) as exc:
        del exc
        return None
    except Exception as exc:   # pyarrow.ArrowException subclasses
        if type(exc).__module__.startswith('pyarrow'):
            return None
        raise
    column = table.column(0)
    return None if column.null_count else column.to_numpy()


# -- the body: numpy, the reference path -------------------------------------------------------
def _loadtxt(path, enc, line_no, delim, decimal_comma, mended, cols, dtype=np.float64,
             fill_empty=False):
    """Return ``np.loadtxt`` of columns ``cols`` of the body (after line ``line_no``)."""
    with warnings.catch_warnings(), open_text(path, enc) as handle:
        warnings.simplefilter('ignore', UserWarning)  # an empty body: answered by the caller
        lines = handle if not (decimal_comma or mended) else _mended(
            handle, line_no, delim, decimal_comma, mended, fill_empty)
        return np.loadtxt(lines, delimiter=delim, skiprows=line_no + 1, usecols=cols,
                          ndmin=2, dtype=dtype, quotechar='"', comments='#')


def _numpy_body(path, enc, line_no, delim, decimal_comma, header, t_name, idx, num_idx,
                dated, label_col, temp_col):
    """Return :func:`_arrow_body`'s tuple by ``np.loadtxt`` and the row-by-row checks.

    Empty cells and blank lines are missing values (NaN, counted and dropped downstream);
    anything else that is not a number is the one-line reason (:func:`_number_problem`).
    """
    mended = False   # blank lines dropped (and, for numbers, empty cells NaN): _mended
    try:
        data = _loadtxt(path, enc, line_no, delim, decimal_comma, False, num_idx)
    except UnicodeDecodeError:
        raise
    except ValueError as exc:
        time_col = idx[0] if t_name is not None and not dated else None
        problem = _number_problem(path, line_no, delim, header, num_idx, enc, time_col)
        if problem is None:   # empty cells or blank lines: missing values, read again
            mended = True
            try:   # empty cells NaN: counted and dropped like NaN
                data = _loadtxt(path, enc, line_no, delim, decimal_comma, True, num_idx,
                                fill_empty=True)
            except ValueError as exc2:
                problem = str(exc2).splitlines()[0] or str(exc).splitlines()[0]
        if problem is not None:
            raise RecordingError(f'{path}: {problem}') from None
    labels = None
    if label_col is not None and data.shape[0]:
        labels = _labels(path, line_no, delim, label_col, data.shape[0], enc)
    temperature = None
    if temp_col is not None and data.shape[0]:
        try:
            temperature = _loadtxt(path, enc, line_no, delim, decimal_comma, True,
                                   [temp_col], fill_empty=True)[:, 0]
        except ValueError:   # (else one per row: the same rows, mended alike)
            temperature = None   # a temperature column that is not numbers: left out
    cells = None
    if dated and data.shape[0]:   # rows as the numbers were read (blank lines dropped too)
        cells = _read_cells(path, enc, line_no, delim, idx[0], decimal_comma, mended)
    return data, cells, labels, temperature, mended


def _read_cells(path, enc, line_no, delim, col, decimal_comma, mended):
    """Return the date-time cells of column ``col`` (bytes where ASCII, else str)."""
    try:   # bytes: a quarter of the memory of str (date-times are ASCII)
        return _loadtxt(path, enc, line_no, delim, decimal_comma, mended, [col], 'S')[:, 0]
    except (UnicodeError, ValueError):   # a cell that is not ASCII: named by the caller
        return _loadtxt(path, enc, line_no, delim, decimal_comma, mended, [col], str)[:, 0]


def _dated(path, line_no, delim, col, enc):
    """Return whether the time column's first non-empty cell is a date-time, not a number."""
    for _, row in rows(path, line_no, delim, enc):
        cell = row[col].strip() if col < len(row) else ''
        if not cell:
            continue
        try:
            float(cell.replace(',', '.'))
            return False
        except ValueError:
            return _DATETIME.match(cell) is not None
    return False


def _data_line(path, line_no, delim, enc, k):
    """Return the line number of data row ``k`` (0-based) after the header."""
    for j, (row_no, _) in enumerate(rows(path, line_no, delim, enc)):
        if j == k:
            return row_no
    return '?'


def _find_header(path, lines, columns, clock=None):
    """Return ``(line index, delimiter, names, time, axes, unit)`` of the header line.

    ``lines``: the top of the file (:func:`_head_lines`). ``clock``: the preamble gives the
    sample times (:func:`_actigraph`), so a header of three acceleration columns and no
    time column will do (time None).
    """
    first_error = None
    seen = False
    for line_no, line in enumerate(lines):
        text = line.strip()
        if not text or text.startswith('#'):
            continue
        seen = True
        delim = max(_DELIMITERS, key=lambda d: len(split(text, d)))
        names = split(text, delim)
        try:
            t_name, axes, unit = _pick_columns(names, columns, str(path),
                                               need_time=clock is None)
        except RecordingError as exc:
            if 'ambiguous' in str(exc):
                raise
            first_error = first_error or exc
            continue
        return line_no, delim, names, t_name, axes, unit
    if not seen:
        raise RecordingError(f'{path}: empty file (need a header row and samples)')
    raise first_error  # type: ignore[misc]  # (seen: a line was tried, and it failed)


def _positions(columns):
    """Return ``--columns`` as four 0-based field positions when it gives numbers, else None."""
    if columns is None:
        return None
    chosen = [c.strip() for c in str(columns).split(',')]
    if len(chosen) != 4 or not all(re.fullmatch(r'[0-9]+', c) for c in chosen):
        return None
    numbers = [int(c) for c in chosen]
    if min(numbers) < 1 or len(set(numbers)) != 4:
        raise RecordingError(f'--columns positions count from 1 and name four different '
                             f'fields, got {columns!r}')
    return tuple(n - 1 for n in numbers)


class _FieldNames(list):
    """The column names of a file without a header (``field 1``...) and its first data line."""

    first_line: Optional[int] = None


#: Rows, the first data row included, that must have the shape of a sample before the data
#: are taken to start there (a preamble line that happens to have it is not followed by
#: more such lines).
_DATA_RUN = 3


#: A first row whose step to the next exceeds this many times the median step of the rows
#: below is a preamble line of numbers (calibration values above epoch times), not a sample.
_LEAD_JUMP = 1000.0


#: Rows (that have the fields) :func:`_lead_is_preamble` judges a first row among; the
#: search reads twice as many past a candidate, so the window slides as rows are dropped.
_LEAD_ROWS = 12


def _find_data(path, enc, positions):
    """Return :func:`_find_header`'s tuple for a file without a header (fields by position).

    A row has the shape of a sample when it has the fields ``positions`` and the first of
    them reads as a time (a number or a date-time). The data start at the first line (of
    :data:`_DATA_SEARCH_LINES`) with that shape whose next rows have it too (up to
    :data:`_DATA_RUN` in all, fewer at the end of the file), split by the delimiter whose
    fields read as numbers there (else the one splitting the most fields). A first row
    with another kind of time than the rows below, or a time step past :data:`_LEAD_JUMP`
    times theirs, is preamble too. Whatever follows is read and checked as any CSV's data
    (a bad cell, repeated or backward times: exit 2 naming the line). The fields are named
    ``field N``; the names carry the first data line (1-based, ``first_line``).
    """
    lines = []   # (line index, {delimiter: fields}) of the lines that are not blank or #
    try:
        with open_text(path, enc) as handle:
            for line_no in range(_DATA_SEARCH_LINES + 2 * _LEAD_ROWS):
                text = handle.readline()
                if not text:
                    break
                text = text.rstrip('\r\n')   # leading tabs are empty fields: kept
                if text.strip() and not text.lstrip().startswith('#'):
                    lines.append((line_no, {d: split(text, d) for d in _DELIMITERS}))
    except OSError as exc:
        raise RecordingError(f'{path}: cannot read: {exc}') from None

    def shaped(fields):
        return len(fields) > max(positions) and _is_time(fields[positions[0]])
    for j, (line_no, by_delim) in enumerate(lines):
        if line_no >= _DATA_SEARCH_LINES:
            break
        order = sorted(_DELIMITERS, key=lambda d: -len(by_delim[d]))
        delim = next((d for d in order if _reads_as_data(by_delim[d], positions, d)),
                     None) or next((d for d in order if shaped(by_delim[d])), None)
        if delim is None or not all(shaped(f[delim]) for _, f in lines[j + 1:j + _DATA_RUN]):
            continue
        # the lead rows judged and moved over are rows that have the fields
        run = [k for k in range(j, min(len(lines), j + 2 * _LEAD_ROWS))
               if shaped(lines[k][1][delim])]
        while len(run) > 1 and _lead_is_preamble(
                [lines[k][1][delim][positions[0]] for k in run[:_LEAD_ROWS]]):
            run = run[1:]
        line_no, by_delim = lines[run[0]]
        names = _FieldNames(f'field {k + 1}' for k in range(len(by_delim[delim])))
        names.first_line = line_no + 1
        return (line_no - 1, delim, names, names[positions[0]],
                tuple(names[i] for i in positions[1:]), None)
    raise RecordingError(f'{path}: no line among the first {_DATA_SEARCH_LINES} has fields '
                         f'{", ".join(str(i + 1) for i in positions)} with a time in field '
                         f'{positions[0] + 1}, and rows below it alike (--columns counts '
                         'fields from 1)')


def _lead_is_preamble(cells):
    """Return whether the first of these time cells is a preamble line, not a sample.

    It is when its kind of time (number or date-time) is not the next row's, or when its
    step to the next exceeds :data:`_LEAD_JUMP` times the median step of the rest (at least
    two steps of them needed to judge).
    """
    if len(cells) < 2:
        return False
    dated = [bool(_DATETIME.match(c)) for c in cells]
    if dated[0] != dated[1]:
        return True
    same = [c for c, d in zip(cells, dated) if d == dated[0]]
    if dated[0]:
        t, bad, _ = _datetimes_ns(same)
        if bad is not None:
            return False
        t = np.asarray(t, dtype=float)
    else:
        t = np.array([float(c.replace(',', '.')) for c in same])
    steps = np.abs(np.diff(t))
    rest = steps[1:][steps[1:] > 0]
    return rest.size >= 2 and steps[0] > _LEAD_JUMP * float(np.median(rest))


def _reads_as_data(fields, positions, delim):
    """Return whether ``fields`` hold a time and three numbers (or empties) at ``positions``."""
    if len(fields) <= max(positions) or not _is_time(fields[positions[0]]):
        return False
    return all(not fields[i] or _reads_number(fields[i], delim) for i in positions[1:])


def _reads_number(cell, delim):
    """Return whether a cell reads as a number (with ``;`` a decimal comma too)."""
    try:
        float(cell.replace(',', '.') if delim == ';' else cell)
    except ValueError:
        return False
    return True


def _is_time(cell):
    """Return whether a cell reads as a time: a number or an ISO-8601 date-time."""
    if _DATETIME.match(cell):
        return True
    try:
        float(cell.replace(',', '.'))
    except ValueError:
        return False
    return True


def _head_lines(path, enc):
    """Return the first ``_HEADER_SEARCH_LINES`` lines (where header and preamble are)."""
    try:
        with open_text(path, enc) as handle:
            return [handle.readline() for _ in range(_HEADER_SEARCH_LINES)]
    except OSError as exc:
        raise RecordingError(f'{path}: cannot read: {exc}') from None


#: Rows :func:`_decimal_comma` looks through for one that writes a fraction.
_DECIMAL_SEARCH_ROWS = 100000


def _decimal_comma(path, line_no, idx, enc):
    """Return whether a semicolon-separated file writes its numbers with a decimal comma.

    The first row that writes a fraction (a comma or a point in a column read) decides,
    as a cell with a comma and no point; rows of whole numbers (counts, a time starting at
    0) say nothing either way, nor do date-times (their fraction is the time's).
    """
    for k, (_, row) in enumerate(rows(path, line_no, ';', enc)):
        cells = [row[i] for i in idx if i < len(row) and not _DATETIME.match(row[i])]
        if any(',' in c or '.' in c for c in cells):
            return any(',' in c and '.' not in c for c in cells)
        if k >= _DECIMAL_SEARCH_ROWS:
            return False
    return False


def _number_problem(path, line_no, delim, header, idx, enc, time_col=None):
    """Return which line and column hold what is not a number, or None (one-line error).

    Empty cells are missing values, not the problem; a row too short for the columns
    read is named as such. Text in the time column (``time_col``; a US date, say) is
    told what that column may hold (:data:`_DATETIME_HELP`).
    """
    need = max(idx) + 1
    named = not isinstance(header, _FieldNames)
    for row_no, row in rows(path, line_no, delim, enc):   # not UTF-8: load_csv retries
        if len(row) < need:
            has = (f'the first data row has {len(header)}' if not named
                   else f'the header has {len(header)}')
            return (f'line {row_no}: {len(row)} fields, where the columns read need '
                    f'{need} ({has})')
        if named and all(row[i].strip() == str(header[i]).strip() for i in idx):
            return (f'line {row_no} repeats the header: two files joined? remove the line '
                    '(and check the times go on across it)')
        for i in idx:
            cell = row[i].strip()
            if cell and not _reads_number(cell, delim):
                wanted = _DATETIME_HELP if i == time_col else 'a number'
                hint = (' (a missing value is an empty cell or nan)'
                        if cell.lower() in _MISSING_WORDS and i != time_col else '')
                return (f'line {row_no}, column {header[i]!r}: {cell!r} is not '
                        f'{wanted}{hint}')
    return None


#: How other tools write a missing value (R's NA, SQL's NULL, ...): not read as one here.
_MISSING_WORDS = ('na', 'n/a', '#n/a', 'null', 'none', '-', '?')


def _mended(handle, line_no, delim, decimal_comma, drop_blank, fill_empty):
    """Yield the lines of ``handle`` as loadtxt reads them when a plain read failed.

    Past the header (line ``line_no``): a decimal comma becomes a point; with
    ``drop_blank``, whitespace-only and ``#`` lines are left out (as :func:`_rows` leaves
    them); with ``fill_empty`` an empty cell, quoted (``""``) or not, reads ``nan`` (a
    sensor that did not report).
    Every column of one file is read with the same ``drop_blank``, so rows stay aligned.
    """
    for k, line in enumerate(handle):
        if k > line_no:
            if drop_blank and (not line.strip() or line.lstrip().startswith('#')):
                continue
            if decimal_comma:
                line = line.replace(',', '.')
            if fill_empty:
                line = delim.join(f if f.strip() not in ('', '""') else 'nan'
                                  for f in line.rstrip('\r\n').split(delim))
        yield line


def _labels(path, line_no, delim, col, n, enc):
    values = [row[col].strip() if col < len(row) else ''
              for _, row in rows(path, line_no, delim, enc)]
    return np.asarray(values[:n], dtype=object) if len(values) >= n else None
