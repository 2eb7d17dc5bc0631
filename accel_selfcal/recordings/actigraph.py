"""ActiGraph (ActiLife) raw-data CSV exports: the preamble's clock, rate and date format.

ActiLife writes the rows contiguously from the preamble's start at its rate; a
``Timestamp`` column is checked against that clock at both ends, so missing rows or a
wrong rate are an error, not a silent shift.
"""
import csv
import re
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from accel_selfcal.core.arrays import IntArray
from accel_selfcal.recordings.common import PLAUSIBLE_RATE_HZ, RecordingError
from accel_selfcal.recordings.compression import compression_of
from accel_selfcal.recordings.csvrows import rows
from accel_selfcal.recordings.datetimes import _datetimes_ns


def clock(path: Path, lines: Sequence[str]) -> Optional[dict[str, Any]]:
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
    if rate is None or fmt is None or start_time is None or start_date is None:   # missing
        raise RecordingError(f'{path}: an ActiGraph preamble without {", ".join(missing)}')
    rate_hz = float(rate.group(1))
    lo, hi = PLAUSIBLE_RATE_HZ
    if not lo <= rate_hz <= hi:   # (a rate the times would give: said as the preamble's)
        raise RecordingError(f'{path}: the ActiGraph preamble gives a rate of {rate_hz:g} Hz, '
                             f'outside {lo:g} Hz to {hi:g} Hz')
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


def row_times(path: Path, clock: dict[str, Any], n: int, line_no: int, delim: str, enc: str,
              col: Optional[int], tail: Optional[tuple[bytes, bool]] = None) -> IntArray:
    """Return the times of ``n`` ActiLife rows: the preamble's start plus k / rate.

    ActiLife writes the rows contiguously from its start; a ``Timestamp`` column (``col``)
    is checked against that clock at its first row and its last, so missing rows or a
    wrong rate are an error, not a silent shift. A plain file's last row is read from its
    end; a compressed file's from ``tail``, the last bytes of its decompressed stream as
    it was parsed (and whether bytes came before them), where the caller has it.
    """
    period = 1e9 / clock['rate_hz']
    t = clock['start_ns'] + np.round(np.arange(n) * period).astype(np.int64)
    if col is None or n == 0:
        return t
    ends = []
    for k, (_, row) in enumerate(rows(path, line_no, delim, enc)):
        if col < len(row) and row[col].strip():   # the first row with a Timestamp
            ends.append((k, row))
            break
    if compression_of(path) is None:
        back, row = _last_row(path, delim, enc, col)
        ends.append((n - 1 - back, row))
    elif tail is not None:
        back, row = _last_row_of(tail[0].decode(enc, errors='replace').splitlines(), tail[1],
                                 delim, col)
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
        start = max(0, size - 65536)
        handle.seek(start)
        tail = handle.read().decode(enc, errors='replace').splitlines()
    return _last_row_of(tail, start > 0, delim, col)


def _last_row_of(tail, cut, delim, col):
    """Return ``(rows after it, fields)`` of the last row with a cell ``col`` in ``tail``.

    ``tail``: the last lines of a file; ``cut``: its first line may be a part, not a row.
    """
    if cut:   # the window's first line is cut: not a row ('0,-0.020,...' of a number)
        tail = tail[1:]
    back = 0
    for line in reversed(tail):
        if line.strip() and not line.lstrip().startswith('#'):
            row = next(csv.reader([line], delimiter=delim))
            if col < len(row) and row[col].strip():
                return back, row
            back += 1
    return back, []
