"""One input path -> one Recording: bags, CSV files and NumPy ``.npy`` / ``.npz`` files.

:func:`read_input` is what ``calibrate`` and ``evaluate`` call: a rosbag2 directory or an
``.mcap`` goes to the bag reader (:func:`accel_selfcal.bag.read_recording`), a ``.csv``
(or ``.txt``), ``.npy`` or ``.npz`` to the loaders here. Whatever the format, the result is
the same Recording, so the JSON and the exit codes are the same: a file that cannot be
used raises :class:`RecordingError` (a ValueError: exit 2 with a one-line reason).

CSV: a header row, then one row per sample; a time column and three acceleration columns.
Column names and the unit are found in the header (``t_s``/``time``/``timestamp``...,
``ax ay az``/``acc_x``/``x``...; a unit in the names such as ``ax_g``, ``acc_x[m/s^2]``,
``raw_x``) or given (``--columns T,X,Y,Z``, ``--units``; for a file without a header,
as GENEActiv and Axivity exports are, 1-based field positions ``--columns 1,2,3,4``: the
data start at the first line that has those fields with a time in the first of them,
past any preamble); when the header allows more than
one reading, or says no unit, the error says what to give. Time is in seconds unless the
column's name says ``_ms``, ``_us`` or ``_ns`` (or ``--time-unit``), or the column holds
ISO-8601 date-times (``2024-03-01 10:00:00.125``, a zone if any). The header may follow
blank lines, ``#`` comments or a preamble; the delimiter is a comma, a semicolon (a decimal
comma then read too) or a tab. A ``label`` column, if present, becomes the labels. A
median sample rate outside :data:`PLAUSIBLE_RATE_HZ`, or values whose magnitude says the
other of g and m/s^2, is refused with the fix in the reason. A name ending in ``.gz``
(``walk.csv.gz``) is read through gzip. An ActiGraph (ActiLife) raw-data export is read as
it is: its preamble gives the clock, the rate and the unit (:func:`_actigraph`).

``.npy``: an (N, 4) array ``[t, x, y, z]`` (t in s, or integer ns), unit given.
``.npz``: arrays named as the CSV columns (or ``t``/``t_s``/``t_ns`` and ``acc`` (N, 3)),
optionally ``units`` and ``labels``. Times must increase strictly.
"""
import csv
import datetime
import gzip
import pathlib
import re
import warnings
import zipfile
import zlib

import numpy as np

from accel_selfcal.core.types import Recording
from accel_selfcal.core.units import INPUT_UNITS

#: Suffixes read by the loaders here; anything else is handed to the bag reader.
SUFFIXES = ('.csv', '.txt', '.tsv', '.npy', '.npz')
#: Text suffixes that may also come gzip-compressed (``walk.csv.gz``).
_TEXT_SUFFIXES = ('.csv', '.txt', '.tsv')
#: Delimiters a CSV header is tried with (the one giving the most fields wins).
_DELIMITERS = (',', ';', '\t')
#: How many lines from the top are searched for the header (preambles, comments, blanks).
_HEADER_SEARCH_LINES = 60
#: How many lines from the top are searched for the first data row of a file without a
#: header (``--columns`` as positions; a GENEActiv export has a 100-line preamble).
_DATA_SEARCH_LINES = 1000
#: A median sample rate outside this (Hz) means the time unit was misread.
PLAUSIBLE_RATE_HZ = (0.5, 100_000.0)
#: Where body-worn accelerometers' rates are (Hz): the unit suggested when two would do.
TYPICAL_RATE_HZ = (5.0, 5_000.0)
#: Nanoseconds per unit of ``--time-unit``.
TIME_UNITS = {'s': 1_000_000_000, 'ms': 1_000_000, 'us': 1_000, 'ns': 1}
#: Words a time column's name may end in (``t_ms``, ``time [s]``): nanoseconds per unit.
_TIME_WORDS = dict(TIME_UNITS, sec=TIME_UNITS['s'])
_UNIT_OF_SCALE = {ns: unit for unit, ns in TIME_UNITS.items()}

_TIME_NAMES = ('t', 't_s', 'time', 'time_s', 'timestamp', 'stamp', 'seconds', 'sec', 'ts',
               't_ms', 'time_ms', 'timestamp_ms', 't_us', 'time_us', 'timestamp_us',
               't_ns', 'time_ns', 'timestamp_ns', 'stamp_ns')
#: Axis-name stems: the name with the axis letter and any unit removed.
_STEMS = ('a', 'acc', 'accel', 'acceleration', 'linear_acceleration', 'raw', '')
_UNIT_WORDS = {'g': 'g', 'm/s^2': 'm/s^2', 'm/s2': 'm/s^2', 'ms2': 'm/s^2', 'mps2': 'm/s^2',
               'ms-2': 'm/s^2', 'm_s2': 'm/s^2', 'm_s^2': 'm/s^2', 'counts': 'counts',
               'count': 'counts', 'lsb': 'counts', 'raw': 'counts', 'm/s²': 'm/s^2'}


#: A date-time time cell: ISO 8601 (``2024-03-01T10:00:00.125``, a space for the ``T``, a
#: zone ``Z`` or ``+01:00``), and GENEActiv's ``2013-05-13 10:51:35:500`` (milliseconds after
#: a colon). Groups: date, time, fraction, zone.
_DATETIME = re.compile(r'^\s*(\d{4}-\d{2}-\d{2})[T ](\d{2}:\d{2}:\d{2})(?:[.,:](\d+))?'
                       r'\s*(Z|[+-]\d{2}(?::?\d{2})?)?\s*$')
#: Years whose every instant fits int64 nanoseconds since 1970 (1677-09-21 to 2262-04-11).
_DATETIME_YEARS = (1678, 2261)
_EPOCH = datetime.datetime(1970, 1, 1)
#: What a time column that is neither numbers nor such date-times is told.
_DATETIME_HELP = ('a number or an ISO-8601 date-time (YYYY-MM-DD hh:mm:ss[.fff][Z|+hh:mm]); '
                  'convert the column, or name a numeric one with --columns T,X,Y,Z')


#: Compressions of a text file that are not read (gzip is), by suffix: named in the error.
_OTHER_COMPRESSION = {'.bz2': 'bzip2', '.xz': 'xz', '.zip': 'zip', '.7z': '7-Zip',
                      '.zst': 'zstd', '.lz4': 'lz4'}
#: What ``np.load`` raises on a file that is not what its suffix says (a bad zip: npz).
_NUMPY_LOAD_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError)


class RecordingError(ValueError):
    """An input file that cannot be read as a recording (one-line reason; exit 2)."""


def add_input_arguments(parser):
    """Register ``--units`` and ``--columns`` (used for CSV and NumPy inputs)."""
    parser.add_argument('--units', choices=INPUT_UNITS, default=None,
                        help='unit of the acceleration in a CSV or NumPy input (default: '
                             'from the header; bags: counts)')
    parser.add_argument('--columns', default=None, metavar='T,X,Y,Z',
                        help='CSV/npz column names of time and the three axes (default: '
                             'found in the header); for a CSV without a header, their '
                             '1-based field positions (1,2,3,4), with --units')
    parser.add_argument('--time-unit', choices=sorted(TIME_UNITS), default=None,
                        help='unit of the time column of a CSV or NumPy input (default: '
                             'from its name, e.g. t_ms; else s, or ns for integer .npy '
                             'times)')


def read_input(path, args=None, progress=None):
    """Return the Recording at ``path``: a bag, a CSV, a ``.npy`` or a ``.npz`` file.

    ``args`` may carry ``units`` and ``columns`` (:func:`add_input_arguments`).

    Raises
    ------
    RecordingError, BagError
        Both ValueErrors: the command line answers exit 2 with the message.
    """
    units = getattr(args, 'units', None)
    columns = getattr(args, 'columns', None)
    time_unit = getattr(args, 'time_unit', None)
    path = pathlib.Path(path)
    suffix = path.suffix.lower()
    if _gzipped(path) and path.with_suffix('').suffix.lower() in _TEXT_SUFFIXES:
        suffix = '.csv'   # a compressed CSV: read through gzip (_open_text)
    if suffix in _OTHER_COMPRESSION and path.with_suffix('').suffix.lower() in _TEXT_SUFFIXES:
        if not path.is_file():
            raise RecordingError(f'no file at {path}')
        raise RecordingError(f'{path}: {_OTHER_COMPRESSION[suffix]}-compressed text is not '
                             'read; decompress it, or gzip it (.csv.gz)')
    if suffix not in SUFFIXES or path.is_dir():
        from accel_selfcal.bag import read_recording
        rec = read_recording(path, progress=progress)
        if units is not None:
            rec.meta['input_units'] = units
        return rec
    if not path.is_file():
        raise RecordingError(f'no file at {path}')
    if suffix == '.npy':
        return load_npy(path, units, time_unit)
    if suffix == '.npz':
        return load_npz(path, units, columns, time_unit)
    return load_csv(path, units, columns, time_unit)


# -- CSV --------------------------------------------------------------------------------------
def load_csv(path, units=None, columns=None, time_unit=None):
    """Return the Recording of a CSV file (see the module's docstring for the format).

    The header is the first line (of the first ``_HEADER_SEARCH_LINES``, past blank lines,
    ``#`` comments and a preamble) whose names hold a time and three acceleration columns
    (or ``columns``); its delimiter is a comma, a semicolon or a tab, whichever splits it
    into the most fields. Quoted fields, a UTF-8 byte-order mark and, with semicolons, a
    decimal comma are read.
    """
    path = pathlib.Path(path)
    try:
        with _open_binary(path) as handle:
            head = handle.read(4096)
    except (OSError, EOFError, zlib.error) as exc:   # gzip.BadGzipFile is an OSError
        raise RecordingError(f'{path}: cannot read: {exc}') from None
    control = sum(b < 9 or 13 < b < 32 for b in head)
    if b'\x00' in head or control > 0.05 * max(len(head), 1):
        raise RecordingError(f'{path}: not a text file (binary data); a CSV needs a header '
                             'row and one row per sample')
    try:
        try:
            return _load_csv(path, units, columns, time_unit, 'utf-8-sig')
        except UnicodeDecodeError:   # not UTF-8: a Windows export (Latin-1 decodes any byte)
            return _load_csv(path, units, columns, time_unit, 'latin-1')
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:   # a damaged .gz, past its head
        raise RecordingError(f'{path}: damaged gzip data ({exc})') from None
    except RecordingError:
        if _gzipped(path):
            _check_gzip(path)   # damage inside the stream reads as a bad row: name the damage
        raise


def _check_gzip(path):
    """Raise RecordingError when the gzip stream at ``path`` is damaged (read to its end)."""
    try:
        with gzip.open(path, 'rb') as handle:
            while handle.read(1 << 20):
                pass
    except (OSError, EOFError, zlib.error) as exc:   # gzip.BadGzipFile is an OSError
        raise RecordingError(f'{path}: damaged gzip data ({exc})') from None


def _load_csv(path, units, columns, time_unit, enc):
    head = _head_lines(path, enc)
    positions = _positions(columns)
    clock = _actigraph(path, head) if positions is None else None
    try:
        found = _find_header(path, head, columns, clock)
        positions = None   # (numbers that a header names, 1, 2...: read by name)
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

    mended = False   # blank lines dropped (and, for numbers, empty cells NaN): _mended

    def read(fill_empty, cols=num_idx, dtype=np.float64):
        with warnings.catch_warnings(), _open_text(path, enc) as handle:
            warnings.simplefilter('ignore', UserWarning)  # an empty body: answered below
            lines = handle if not (decimal_comma or mended) else _mended(
                handle, line_no, delim, decimal_comma, mended, fill_empty)
            return np.loadtxt(lines, delimiter=delim, skiprows=line_no + 1, usecols=cols,
                              ndmin=2, dtype=dtype, quotechar='"', comments='#')
    try:
        data = read(False)
    except UnicodeDecodeError:
        raise
    except ValueError as exc:
        time_col = idx[0] if t_name is not None and not dated else None
        problem = _number_problem(path, line_no, delim, header, num_idx, enc, time_col)
        if problem is None:   # empty cells or blank lines: missing values, read again
            mended = True
            try:
                data = read(True)   # empty cells NaN: counted and dropped like NaN
            except ValueError as exc2:
                problem = str(exc2).splitlines()[0] or str(exc).splitlines()[0]
        if problem is not None:
            raise RecordingError(f'{path}: {problem}') from None
    if data.shape[0] == 0:
        raise RecordingError(f'{path}: no samples after the header')
    labels = None
    if 'label' in header:
        labels = _labels(path, line_no, delim, header.index('label'), data.shape[0], enc)
    meta = {'time': t_name, 'axes': list(axes)}
    if isinstance(header, _FieldNames):   # no header: say where the data were taken to start
        meta['first_data_line'] = header.first_line
    if clock is not None:
        t = _actigraph_times(path, clock, data.shape[0], line_no, delim, enc,
                             None if t_name is None else header.index(t_name))
        meta.update(time_format='actigraph preamble', rate_hz=clock['rate_hz'])
        return _recording(path, t, data, TIME_UNITS['ns'], units, labels, 'csv', meta,
                          explicit=True)
    if dated:
        try:   # bytes: a quarter of the memory of str (date-times are ASCII)
            cells = read(False, [idx[0]], 'S')[:, 0]
        except (UnicodeError, ValueError):   # a cell that is not ASCII: named below
            cells = read(False, [idx[0]], str)[:, 0]
        t, bad, why = _datetimes_ns(cells)
        if bad is not None:
            where = _data_line(path, line_no, delim, enc, bad)
            reason = f': {why}' if why else f' is not {_DATETIME_HELP}'
            raise RecordingError(f'{path}: line {where}, column {t_name!r}: '
                                 f'{_text(cells[bad])!r}{reason}')
        meta['time_format'] = 'date-time'
        return _recording(path, t, data, TIME_UNITS['ns'], units, labels, 'csv', meta,
                          explicit=True)
    scale, named = _time_scale(t_name, time_unit)
    t = data[:, 0]
    if t.size and np.all(np.isfinite(t)) and np.max(np.abs(t)) >= 2.0 ** 53:
        try:   # integers past float64's 53 bits (epoch nanoseconds): read them exactly
            t = read(False, [idx[0]], np.int64)[:, 0]
        except ValueError:
            pass   # not integers: float64 it is
    return _recording(path, t, data[:, 1:4], scale, units, labels, 'csv', meta,
                      explicit=named)


def _actigraph_times(path, clock, n, line_no, delim, enc, col):
    """Return the times of ``n`` ActiLife rows: the preamble's start plus k / rate.

    ActiLife writes the rows contiguously from its start; a ``Timestamp`` column (``col``)
    is checked against that clock at its first row and (for a file not compressed) its
    last, so missing rows or a wrong rate are an error, not a silent shift.
    """
    period = 1e9 / clock['rate_hz']
    t = clock['start_ns'] + np.round(np.arange(n) * period).astype(np.int64)
    if col is None or n == 0:
        return t
    ends = []
    for k, (_, row) in enumerate(_rows(path, line_no, delim, enc)):
        if col < len(row) and row[col].strip():   # the first row with a Timestamp
            ends.append((k, row))
            break
    if not _gzipped(path):
        back, row = _last_row(path, delim, enc, col)
        ends.append((n - 1 - back, row))
    for k, row in ends:
        if not row or not 0 <= k < n:
            continue   # no row with a Timestamp at that end
        cell = row[col].strip() if col < len(row) else ''
        got = _actigraph_time(cell, clock['date_format'])
        if got is None:
            raise RecordingError(f'{path}: Timestamp {cell!r} is not in the preamble\'s date '
                                 f'format {clock["date_format"]} hh:mm:ss.fff')
        if abs(got - int(t[k])) > 0.5 * period + 1e6:
            raise RecordingError(
                f'{path}: row {k + 1} is stamped {cell} but the preamble\'s start and '
                f'{clock["rate_hz"]:g} Hz put it {(got - int(t[k])) / 1e9:+.3f} s away: rows '
                'are missing or the rate is wrong')
    return t


def _last_row(path, delim, enc, col):
    """Return ``(rows after it, fields)`` of a plain file's last row with a cell ``col``.

    Read from the file's end; rows of empty cells after it (``,,,``) are counted.
    """
    with path.open('rb') as handle:
        handle.seek(0, 2)
        size = handle.tell()
        handle.seek(max(0, size - 65536))
        tail = handle.read().decode(enc, errors='replace')
    back = 0
    for line in reversed(tail.splitlines()):
        if line.strip() and not line.lstrip().startswith('#'):
            row = next(csv.reader([line], delimiter=delim))
            if col < len(row) and row[col].strip():
                return back, row
            back += 1
    return back, []


def _gzipped(path):
    """Return whether ``path`` names a gzip-compressed file (``walk.csv.gz``)."""
    return path.suffix.lower() == '.gz'


def _open_binary(path):
    """Open a CSV for reading bytes; a ``.gz`` name is read through gzip."""
    return gzip.open(path, 'rb') if _gzipped(path) else path.open('rb')


def _open_text(path, enc):
    """Open a CSV as text in ``enc`` (rows as the csv module wants them); ``.gz`` too."""
    if _gzipped(path):
        return gzip.open(path, 'rt', encoding=enc, newline='')
    return path.open(encoding=enc, newline='')


def _dated(path, line_no, delim, col, enc):
    """Return whether the time column's first non-empty cell is a date-time, not a number."""
    for _, row in _rows(path, line_no, delim, enc):
        cell = row[col].strip() if col < len(row) else ''
        if not cell:
            continue
        try:
            float(cell.replace(',', '.'))
            return False
        except ValueError:
            return _DATETIME.match(cell) is not None
    return False


def _datetimes_ns(cells):
    """Return ``(int64 ns, index of the first cell that is not a usable date-time, why)``.

    Nanoseconds since 1970-01-01, in UTC where the cells name their zone, else as written
    (a calibration needs only the steps between samples). Either every cell names a zone
    or none does; the years are those int64 nanoseconds hold (:data:`_DATETIME_YEARS`);
    a fraction past nanoseconds is cut. Cells of one width, with no zone or ``Z`` on every
    one, are parsed by numpy in one pass; any other column row by row (:data:`_DATETIME`).
    The index and ``why`` are None when every cell is read.
    """
    cells = np.asarray(cells)
    if cells.dtype.kind not in 'SU':
        cells = cells.astype(str)
    n = cells.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64), None, None
    first = _DATETIME.match(_text(cells[0]))
    width = len(cells[0])
    kind = cells.dtype.kind
    lo, hi = _DATETIME_YEARS
    if first is not None and first.group(4) in (None, 'Z') \
            and np.all(np.char.str_len(cells) == width):
        try:
            codes = cells.copy().view(np.uint8 if kind == 'S' else np.uint32).reshape(n, -1)
            digits = codes[:, :4].astype(np.int64) - ord('0')
            if np.any((digits < 0) | (digits > 9)):
                raise ValueError('not a year first')   # a leading space: the row path
            years = digits @ np.array([1000, 100, 10, 1])
            if width > 19 and codes[0, 19] == ord(':'):   # GENEActiv's ms after a colon
                if not np.all(codes[:, 19] == ord(':')):
                    raise ValueError('separators differ')
                codes[:, 19] = ord('.')
            fast = codes.reshape(-1).view(cells.dtype)
            if first.group(4) == 'Z':   # UTC throughout: cut the Z off (same width)
                if not np.all(np.char.endswith(cells, b'Z' if kind == 'S' else 'Z')):
                    raise ValueError('zones differ')
                fast = fast.astype(f'{kind}{width - 1}')
            if years.min() >= lo and years.max() <= hi:
                with warnings.catch_warnings():
                    warnings.simplefilter('error')
                    out = fast.astype('datetime64[ns]')
                if not np.any(np.isnat(out)):
                    return out.astype(np.int64), None, None
        except (ValueError, Warning):
            pass   # a cell numpy does not read: the row-by-row pass says which
    out = np.empty(n, dtype=np.int64)
    hours = {}
    zoned = first is not None and first.group(4) is not None
    for i, cell in enumerate(cells.tolist()):
        m = _DATETIME.match(_text(cell))
        if m is None:
            return out, i, None
        day, hms, frac, zone = m.groups()
        if (zone is not None) != zoned:
            return out, i, ('the column mixes cells with and without a zone; give every '
                            'cell its zone, or none')
        if not lo <= int(day[:4]) <= hi:
            return out, i, (f'the year is outside {lo}-{hi}, the span 64-bit nanoseconds '
                            'since 1970 hold')
        base = hours.get((day, hms[:2]))
        if base is None:
            try:
                when = datetime.datetime.strptime(f'{day} {hms[:2]}', '%Y-%m-%d %H')
            except ValueError:   # month 13, hour 25
                return out, i, None
            base = (when - _EPOCH) // datetime.timedelta(microseconds=1) * 1000
            hours[(day, hms[:2])] = base
        minute, second = int(hms[3:5]), int(hms[6:8])
        if minute > 59 or second > 59:   # a leap second (23:59:60) too: times must increase
            return out, i, None
        ns = base + (minute * 60 + second) * 1_000_000_000
        if frac:
            ns += int(frac[:9].ljust(9, '0'))
        if zone and zone != 'Z':
            digits = zone[1:].replace(':', '')
            hours_off, minutes_off = int(digits[:2]), int(digits[2:4] or 0)
            if hours_off > 14 or minutes_off > 59:
                return out, i, f'{zone} is not a zone (UTC-14:00 to UTC+14:00)'
            shift = hours_off * 3600 + minutes_off * 60
            ns -= (shift if zone[0] == '+' else -shift) * 1_000_000_000
        out[i] = ns
    return out, None, None


def _text(cell):
    """Return a cell as str (the date-time reader holds ASCII cells as bytes)."""
    return cell.decode('latin-1') if isinstance(cell, (bytes, np.bytes_)) else str(cell)


def _data_line(path, line_no, delim, enc, k):
    """Return the line number of data row ``k`` (0-based) after the header."""
    for j, (row_no, _) in enumerate(_rows(path, line_no, delim, enc)):
        if j == k:
            return row_no
    return '?'


def _rows(path, start, delim, enc):
    """Yield ``(line number, fields)`` of the data rows after line ``start`` (no comments)."""
    with _open_text(path, enc) as handle:
        for row_no, row in enumerate(csv.reader(handle, delimiter=delim), start=1):
            if row_no <= start + 1 or (len(row) <= 1 and not ''.join(row).strip()):
                continue   # a blank or whitespace-only line (',,,' is a row of empty cells)
            if row[0].lstrip().startswith('#'):
                continue
            yield row_no, row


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
        delim = max(_DELIMITERS, key=lambda d: len(_split(text, d)))
        names = _split(text, delim)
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
    raise first_error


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

    first_line = None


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
        with _open_text(path, enc) as handle:
            for line_no in range(_DATA_SEARCH_LINES + 2 * _LEAD_ROWS):
                text = handle.readline()
                if not text:
                    break
                text = text.rstrip('\r\n')   # leading tabs are empty fields: kept
                if text.strip() and not text.lstrip().startswith('#'):
                    lines.append((line_no, {d: _split(text, d) for d in _DELIMITERS}))
    except OSError as exc:
        raise RecordingError(f'{path}: cannot read: {exc}') from None

    def shaped(fields):
        return len(fields) > max(positions) and _is_time(fields[positions[0]])
    for j, (line_no, split) in enumerate(lines):
        if line_no >= _DATA_SEARCH_LINES:
            break
        order = sorted(_DELIMITERS, key=lambda d: -len(split[d]))
        delim = next((d for d in order if _reads_as_data(split[d], positions, d)),
                     None) or next((d for d in order if shaped(split[d])), None)
        if delim is None or not all(shaped(f[delim]) for _, f in lines[j + 1:j + _DATA_RUN]):
            continue
        # the lead rows judged and moved over are rows that have the fields
        run = [k for k in range(j, min(len(lines), j + 2 * _LEAD_ROWS))
               if shaped(lines[k][1][delim])]
        while len(run) > 1 and _lead_is_preamble(
                [lines[k][1][delim][positions[0]] for k in run[:_LEAD_ROWS]]):
            run = run[1:]
        line_no, split = lines[run[0]]
        names = _FieldNames(f'field {k + 1}' for k in range(len(split[delim])))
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


def _split(text, delim):
    return [f.strip() for f in next(csv.reader([text], delimiter=delim))]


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
        with _open_text(path, enc) as handle:
            return [handle.readline() for _ in range(_HEADER_SEARCH_LINES)]
    except OSError as exc:
        raise RecordingError(f'{path}: cannot read: {exc}') from None


def _actigraph(path, lines):
    """Return the clock an ActiLife raw-data CSV's preamble gives, or None for other files.

    ActiLife writes ten lines above the header: the first names the software, the date
    format and the rate (``... ActiGraph GT3X+ ActiLife v6.13.4 Firmware v3.2.1 date
    format M/d/yyyy at 80 Hz  Filter Normal ---``), then ``Start Time 09:06:00``, ``Start
    Date 8/18/2023`` and ``Epoch Period (hh:mm:ss) 00:00:00`` (raw data; any other epoch
    is activity counts, refused). Returns ``{'rate_hz', 'start_ns', 'date_format'}``;
    the data are in g.
    """
    first = next((line for line in lines if line.strip()), '')
    if not re.match(r'^\ufeff?-+\s*Data File Created By ActiGraph', first, re.IGNORECASE):
        return None   # ActiLife's first line; a mention of ActiGraph elsewhere is not one
    text = ''.join(lines[:12])
    rate = re.search(r'\bat\s+(\d+(?:\.\d+)?)\s*Hz', text)
    fmt = re.search(r'date format\s+(\S+)', text)
    start_time = re.search(r'^Start Time\s+(\d{1,2}:\d{2}:\d{2})', text, re.MULTILINE)
    # (a cell ends at a delimiter: Excel pads every preamble line to the widest row)
    start_date = re.search(r'^Start Date\s+([^\s,;\t]+)', text, re.MULTILINE)
    epoch = re.search(r'^Epoch Period \(hh:mm:ss\)\s+(\d{2}:\d{2}:\d{2})', text, re.MULTILINE)
    if epoch and epoch.group(1) != '00:00:00':
        raise RecordingError(f'{path}: an ActiGraph epoch file (activity counts per '
                             f'{epoch.group(1)}), not raw acceleration: export the raw data')
    missing = [what for what, m in (('the rate (at N Hz)', rate), ('the date format', fmt),
                                    ('Start Time', start_time), ('Start Date', start_date))
               if m is None]
    if missing:
        raise RecordingError(f'{path}: an ActiGraph preamble without {", ".join(missing)}')
    rate_hz = float(rate.group(1))
    if not rate_hz > 0:
        raise RecordingError(f'{path}: the ActiGraph preamble gives a rate of {rate_hz:g} Hz')
    start = _actigraph_time(f'{start_date.group(1)} {start_time.group(1)}', fmt.group(1))
    if start is None:
        raise RecordingError(f'{path}: Start Date {start_date.group(1)!r} is not in the '
                             f'preamble\'s date format {fmt.group(1)}')
    return {'rate_hz': rate_hz, 'start_ns': start, 'date_format': fmt.group(1)}


def _actigraph_pattern(fmt):
    """Return the regex of an ActiLife date format (``M/d/yyyy``, ``dd/MM/yyyy``) + time."""
    parts = []
    for token in re.split(r'([^A-Za-z]+)', fmt):
        if re.fullmatch(r'M{1,2}', token):
            parts.append(r'(?P<month>\d{1,2})')
        elif re.fullmatch(r'd{1,2}', token):
            parts.append(r'(?P<day>\d{1,2})')
        elif token == 'yyyy':
            parts.append(r'(?P<year>\d{4})')
        elif token and token.isalpha():
            return None
        else:
            parts.append(re.escape(token))
    return re.compile(r'^\s*' + ''.join(parts)
                      + r'\s+(?P<hms>\d{1,2}:\d{2}:\d{2})(?:\.(?P<frac>\d{1,9}))?\s*$')


def _actigraph_time(text, fmt):
    """Return nanoseconds (as written, no zone) of ``text`` in ActiLife's ``fmt``, or None."""
    pattern = _actigraph_pattern(fmt)
    m = pattern.match(text) if pattern is not None else None
    if m is None:
        return None
    hms = m.group('hms').zfill(8)
    iso = (f"{m.group('year')}-{int(m.group('month')):02d}-{int(m.group('day')):02d} {hms}"
           + (f".{m.group('frac')}" if m.group('frac') else ''))
    out, bad, _ = _datetimes_ns([iso])
    return None if bad is not None else int(out[0])


#: Rows :func:`_decimal_comma` looks through for one that writes a fraction.
_DECIMAL_SEARCH_ROWS = 100000


def _decimal_comma(path, line_no, idx, enc):
    """Return whether a semicolon-separated file writes its numbers with a decimal comma.

    The first row that writes a fraction (a comma or a point in a column read) decides,
    as a cell with a comma and no point; rows of whole numbers (counts, a time starting at
    0) say nothing either way, nor do date-times (their fraction is the time's).
    """
    for k, (_, row) in enumerate(_rows(path, line_no, ';', enc)):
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
    for row_no, row in _rows(path, line_no, delim, enc):   # not UTF-8: load_csv retries
        if len(row) < need:
            has = (f'the first data row has {len(header)}' if isinstance(header, _FieldNames)
                   else f'the header has {len(header)}')
            return (f'line {row_no}: {len(row)} fields, where the columns read need '
                    f'{need} ({has})')
        for i in idx:
            cell = row[i].strip()
            if cell and not _reads_number(cell, delim):
                wanted = _DATETIME_HELP if i == time_col else 'a number'
                return f'line {row_no}, column {header[i]!r}: {cell!r} is not {wanted}'
    return None


def _mended(handle, line_no, delim, decimal_comma, drop_blank, fill_empty):
    """Yield the lines of ``handle`` as loadtxt reads them when a plain read failed.

    Past the header (line ``line_no``): a decimal comma becomes a point; with
    ``drop_blank``, whitespace-only and ``#`` lines are left out (as :func:`_rows` leaves
    them); with ``fill_empty`` an empty cell reads ``nan`` (a sensor that did not report).
    Every column of one file is read with the same ``drop_blank``, so rows stay aligned.
    """
    for k, line in enumerate(handle):
        if k > line_no:
            if drop_blank and (not line.strip() or line.lstrip().startswith('#')):
                continue
            if decimal_comma:
                line = line.replace(',', '.')
            if fill_empty:
                line = delim.join(f if f.strip() else 'nan'
                                  for f in line.rstrip('\r\n').split(delim))
        yield line


def _labels(path, line_no, delim, col, n, enc):
    values = [row[col].strip() if col < len(row) else ''
              for _, row in _rows(path, line_no, delim, enc)]
    return np.asarray(values[:n], dtype=object) if len(values) >= n else None


# -- NumPy ------------------------------------------------------------------------------------
def load_npy(path, units=None, time_unit=None):
    """Return the Recording of an (N, 4) ``[t, x, y, z]`` ``.npy`` array (unit given)."""
    path = pathlib.Path(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except _NUMPY_LOAD_ERRORS as exc:
        raise RecordingError(f'{path}: not a NumPy array file: {_npy_reason(exc)}') from None
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise RecordingError(f'{path}: need an (N, 4) array [t, x, y, z], got shape '
                             f'{arr.shape}')
    if arr.shape[0] == 0:
        raise RecordingError(f'{path}: empty array (no samples)')
    if arr.dtype.kind not in 'iuf':
        raise RecordingError(f'{path}: need numbers, got dtype {arr.dtype}')
    if units is None:
        raise RecordingError(f'{path}: a .npy file carries no unit: give --units '
                             f'({" | ".join(INPUT_UNITS)})')
    default = TIME_UNITS['ns'] if arr.dtype.kind in 'iu' else TIME_UNITS['s']
    scale, named = _time_scale('', time_unit, default)
    return _recording(path, arr[:, 0], arr[:, 1:4].astype(np.float64), scale, units, None,
                      'npy', {'time': f'column 0 ({_UNIT_OF_SCALE[scale]})',
                              'axes': ['column 1', 'column 2', 'column 3']},
                      explicit=named)


def load_npz(path, units=None, columns=None, time_unit=None):
    """Return the Recording of a ``.npz`` file (arrays named like CSV columns)."""
    path = pathlib.Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except _NUMPY_LOAD_ERRORS as exc:
        raise RecordingError(f'{path}: not a NumPy .npz file: {_npy_reason(exc)}') from None
    if not arrays:
        raise RecordingError(f'{path}: empty .npz (no arrays)')
    if units is None and 'units' in arrays:
        units = str(np.asarray(arrays.pop('units')).reshape(-1)[0])
    labels = arrays.pop('labels', arrays.pop('label', None))
    if 'acc' in arrays and columns is None:
        acc = np.asarray(arrays.pop('acc'))
        if acc.ndim != 2 or acc.shape[1] != 3:
            raise RecordingError(f'{path}: "acc" must have shape (N, 3), got {acc.shape}')
        for i, axis in enumerate('xyz'):
            arrays[f'acc_{axis}'] = acc[:, i]
    names = list(arrays)
    t_name, axes, found_units = _pick_columns(names, columns, str(path))
    units = _resolve_units(units, found_units, axes, str(path))
    cols = [np.asarray(arrays[n]) for n in (t_name, *axes)]
    if any(c.ndim != 1 for c in cols) or len({c.shape[0] for c in cols}) != 1:
        raise RecordingError(f'{path}: {t_name}, {", ".join(axes)} must be 1-D arrays of '
                             'the same length')
    for name, col in zip((t_name, *axes), cols):
        if col.dtype.kind not in 'iuf':
            raise RecordingError(f'{path}: {name!r} is not numeric (dtype {col.dtype})')
    if cols[0].shape[0] == 0:
        raise RecordingError(f'{path}: no samples')
    scale, named = _time_scale(t_name, time_unit)
    t = cols[0]
    if labels is not None:
        labels = np.asarray(labels).astype(str).astype(object).reshape(-1)
        if labels.shape[0] != cols[0].shape[0]:
            labels = None
    return _recording(path, t, np.stack(cols[1:], axis=1).astype(np.float64), scale, units,
                      labels, 'npz', {'time': t_name, 'axes': list(axes)}, explicit=named)


def _npy_reason(exc):
    """Return numpy's reason for an unreadable file, in a command-line user's words."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    if 'pickle' in text:  # numpy suggests allow_pickle=, a Python option, not ours
        return 'it holds Python objects (or is not a NumPy file at all), not numeric arrays'
    return text


# -- shared -----------------------------------------------------------------------------------
def _time_scale(name, time_unit=None, default=TIME_UNITS['s']):
    """Return ``(nanoseconds per unit, named)`` of a time column.

    ``time_unit`` (``--time-unit``) if given, else the unit its name ends in (``t_ms``,
    ``time [s]``), else ``default`` (``named`` False: the unit was assumed).
    """
    if time_unit:
        return TIME_UNITS[time_unit], True
    low = name.lower().replace(' ', '')
    for word, scale in _TIME_WORDS.items():
        if low.endswith((f'_{word}', f'[{word}]', f'({word})')):
            return scale, True
    return default, False


def _split_unit(name):
    """Return ``(name without unit, unit or None)`` for a column name."""
    low = name.strip().lower()
    m = re.match(r'^(.*?)\s*[\[(]\s*([^\])]+?)\s*[\])]\s*$', low)
    if m:
        return m.group(1), _UNIT_WORDS.get(m.group(2).replace(' ', ''), m.group(2))
    for word in sorted(_UNIT_WORDS, key=len, reverse=True):
        for sep in ('_', ' '):
            if low.endswith(sep + word):
                return low[:-len(word) - 1], _UNIT_WORDS[word]
    if low.startswith('raw_') or low.startswith('raw '):
        return 'raw' + low[3:], 'counts'
    return low, None


def _axis_triples(names):
    """Yield ``(stem, (x, y, z) names, unit)`` for every x/y/z acceleration triple."""
    parsed = {}
    for name in names:
        base, unit = _split_unit(name)
        m = re.match(r'^(.*?)[_ .\-]?([xyz])$', base)
        if not m:
            continue
        stem = m.group(1).strip('_ .-')
        if stem in _STEMS or 'acc' in stem:
            parsed.setdefault((stem, unit), {})[m.group(2)] = name
    for (stem, unit), found in parsed.items():
        if len(found) == 3:
            yield stem, (found['x'], found['y'], found['z']), unit


def _pick_columns(names, columns, where, need_time=True):
    """Return ``(time name, (x, y, z) names, unit from the names or None)``.

    ``need_time`` False: a header without a time column is fine (time None).
    """
    if columns is not None:
        chosen = [c.strip() for c in str(columns).split(',')]
        if len(chosen) != 4:
            raise RecordingError(f'--columns needs four names T,X,Y,Z, got {columns!r}')
        missing = [c for c in chosen if c not in names]
        if missing:
            raise RecordingError(f'{where}: no column {", ".join(map(repr, missing))}; '
                                 f'the header has {", ".join(names)}')
        units = {_split_unit(c)[1] for c in chosen[1:]}
        return chosen[0], tuple(chosen[1:]), units.pop() if len(units) == 1 else None
    times = [n for n in names if n.strip().lower() in _TIME_NAMES
             or _split_unit(n)[0] in ('t', 'time', 'timestamp')]
    triples = list(_axis_triples([n for n in names if n not in times]))
    if len(triples) > 1:  # prefer the plain acceleration names over e.g. a reference
        plain = [t for t in triples if t[0] in _STEMS]
        triples = plain if len(plain) == 1 else triples
    if not times and not need_time and len(triples) == 1:
        return None, triples[0][1], triples[0][2]
    if not times or not triples:
        lacks = ' and '.join(w for w, ok in (('time column', times or not need_time),
                                             ('three acceleration columns', triples)) if not ok)
        raise RecordingError(f'{where}: missing columns: no {lacks} found in '
                             f'{", ".join(names) or "an empty header"}; give --columns '
                             'T,X,Y,Z (names, or field positions 1,2,3,4 and --units for a '
                             'file without a header)')
    if len(times) > 1 or len(triples) > 1:
        opts = ', '.join('+'.join(t[1]) for t in triples)
        raise RecordingError(f'{where}: ambiguous columns (time: {", ".join(times)}; axes: '
                             f'{opts}); give --columns T,X,Y,Z')
    return times[0], triples[0][1], triples[0][2]


def _resolve_units(given, found, axes, where):
    if given is not None:
        if given not in INPUT_UNITS:
            raise RecordingError(f'units must be one of {", ".join(INPUT_UNITS)}, '
                                 f'got {given!r}')
        return given
    if found in INPUT_UNITS:
        return found
    raise RecordingError(f'{where}: the unit of {", ".join(axes)} is not in the header: '
                         f'give --units ({" | ".join(INPUT_UNITS)})')


def _recording(path, t, xyz, scale, units, labels, reader, columns, explicit=False):
    """Check times and values; return the Recording.

    The times must increase strictly, and their median step must give a rate within
    :data:`PLAUSIBLE_RATE_HZ` in the unit they are read in (``scale`` ns per unit): else
    the error says which unit would (``--time-unit``). ``explicit``: the unit was named
    (column suffix or ``--time-unit``), so the error says so rather than guessing.
    """
    t = np.asarray(t)
    if t.dtype.kind == 'f' and not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise RecordingError(f'{path}: sample {bad + 1}: the time is not finite')
    # in the column's own unit (integers as int64: no wrap-around of a small or unsigned type)
    dt = np.diff(t.astype(np.int64) if t.dtype.kind in 'iu' else t)
    if dt.size and not np.all(dt > 0):
        bad = int(np.flatnonzero(dt <= 0)[0])
        what = 'repeated' if dt[bad] == 0 else 'goes back'
        raise RecordingError(f'{path}: times must increase: sample {bad + 2} {what} '
                             f'({t[bad + 1]} after {t[bad]})')
    name = columns['time']
    if dt.size:
        _check_rate(path, name, float(np.median(dt)), scale, explicit)
        span_ns = max(abs(float(t[0])), abs(float(t[-1]))) * scale  # increasing: the ends
        if span_ns >= 2.0 ** 63:
            raise RecordingError(f'{path}: times in {name!r} overflow 64-bit nanoseconds; '
                                 'give --time-unit')
    del dt
    if t.dtype.kind == 'f':
        t_ns = np.round(t * scale).astype(np.int64)
    else:
        t_ns = t.astype(np.int64) * scale
    steps = np.diff(t_ns)
    raw = np.asarray(xyz, dtype=np.float64)
    _check_unit(path, raw, units)
    non_finite = int(np.count_nonzero(~np.isfinite(raw).all(axis=1)))
    if units == 'counts' and non_finite == 0 and np.all(
            (raw >= 0) & (raw <= 255) & (raw == np.round(raw))):
        raw = raw.astype(np.uint8)
    rate = float(1e9 / np.median(steps)) if steps.size else 20.0
    if columns is not None:
        columns = dict(columns, time_unit=_UNIT_OF_SCALE.get(scale))
    meta = {'source': str(path), 'reader': reader, 'input_units': units,
            'columns': columns, 'non_finite_raw': non_finite}
    return Recording(t_ns=t_ns, raw=raw, labels=labels, rate_hz=rate, meta=meta)


def _check_rate(path, name, step, scale, explicit):
    """Refuse a median time step ``step`` (column units) whose rate is not plausible."""
    lo, hi = PLAUSIBLE_RATE_HZ
    rate = 1e9 / (step * scale)
    if lo <= rate <= hi:
        return
    fits = [u for u, ns_per in TIME_UNITS.items() if lo <= 1e9 / (step * ns_per) <= hi]
    typical = [u for u in fits if TYPICAL_RATE_HZ[0] <= 1e9 / (step * TIME_UNITS[u])
               <= TYPICAL_RATE_HZ[1]]
    fits = typical if len(typical) == 1 else fits
    hint = (f'; as {fits[0]} they give {1e9 / (step * TIME_UNITS[fits[0]]):.4g} Hz: give '
            f'--time-unit {fits[0]}' if len(fits) == 1 else
            f'; give --time-unit ({" | ".join(TIME_UNITS)})')
    read_as = _UNIT_OF_SCALE.get(scale, f'{scale} ns')
    raise RecordingError(f'{path}: times in {name!r} {"named" if explicit else "read"} as '
                         f'{read_as} give a sample rate of {rate:.4g} Hz, outside {lo:g} Hz '
                         f'to {hi:g} Hz{hint}')


def _check_unit(path, raw, units):
    """Refuse values that cannot be in ``units``: a body at rest reads 1 g, 9.81 m/s^2."""
    if units not in ('g', 'm/s^2') or raw.shape[0] < 10:
        return
    sub = raw[::max(1, raw.shape[0] // 100_000)]   # a long recording: every k-th row
    ok = np.all(np.isfinite(sub), axis=1)
    if not np.any(ok):
        return
    norm = float(np.median(np.linalg.norm(sub[ok], axis=1)))
    if units == 'g' and 5.0 <= norm <= 20.0:
        other = 'm/s^2'
    elif units == 'm/s^2' and 0.5 <= norm <= 2.0:
        other = 'g'
    else:
        return
    raise RecordingError(f'{path}: the median |a| is {norm:.3g}, which is {other}, not '
                         f'{units}: give --units {other} (or fix the header)')
