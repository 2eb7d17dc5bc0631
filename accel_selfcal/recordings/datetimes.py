"""Date-time time columns: ISO 8601 and GENEActiv's ``hh:mm:ss:fff``, to int64 nanoseconds.

A column of cells of one width is parsed from its digit codes in one vectorised pass
(fields checked: month, day of that month, hour, minute, second); anything else, or a
cell that fails a check, goes row by row, which names the cell and why. numpy's own
``bytes -> datetime64`` cast is not used: on numpy 2.4 it crashes the process (SIGSEGV)
when a cell of a long column is not a date (issue 26 item 1).
"""
import datetime
import re

import numpy as np

#: A date-time time cell: ISO 8601 (``2024-03-01T10:00:00.125``, a space for the ``T``, a
#: zone ``Z`` or ``+01:00``; RFC 3339's lower-case ``t`` and ``z`` too), and GENEActiv's
#: ``2013-05-13 10:51:35:500`` (milliseconds after a colon). Groups: date, time, fraction,
#: zone.
_DATETIME = re.compile(r'^\s*(\d{4}-\d{2}-\d{2})[Tt ](\d{2}:\d{2}:\d{2})(?:[.,:](\d+))?'
                       r'\s*([Zz]|[+-]\d{2}(?::?\d{2})?)?\s*$')


#: Years whose every instant fits int64 nanoseconds since 1970 (1677-09-21 to 2262-04-11).
_DATETIME_YEARS = (1678, 2261)


_EPOCH = datetime.datetime(1970, 1, 1)


#: What a time column that is neither numbers nor such date-times is told.
_DATETIME_HELP = ('a number or an ISO-8601 date-time (YYYY-MM-DD hh:mm:ss[.fff][Z|+hh:mm]); '
                  'convert the column, or name a numeric one with --columns T,X,Y,Z')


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
    zulu = first is not None and first.group(4) in ('Z', 'z')
    if first is not None and (first.group(4) is None or zulu) \
            and np.all(np.char.str_len(cells) == width):
        codes = np.ascontiguousarray(cells).view(np.uint8 if kind == 'S' else np.uint32)
        codes = codes.reshape(n, -1)
        fast = _fixed_width_ns(codes, zulu)
        if fast is not None:
            return fast, None, None
        # a cell the one-pass parse does not take: the row-by-row pass says which
    out = np.empty(n, dtype=np.int64)
    hours: dict[tuple[str, str], int] = {}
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
        if zone and zone not in ('Z', 'z'):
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


#: Where the digits of ``YYYY-MM-DD hh:mm:ss`` are, by field.
_FIELDS = {'year': (0, 4), 'month': (5, 7), 'day': (8, 10), 'hour': (11, 13),
           'minute': (14, 16), 'second': (17, 19)}
_DAYS_IN_MONTH = np.array([31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31])


def _fixed_width_ns(codes, zulu):
    """Return int64 ns of cells of one width (character codes, (N, width)), or None.

    Every cell must be ``YYYY-MM-DD[Tt ]hh:mm:ss`` with an optional fraction after ``.``,
    ``,`` or ``:`` (GENEActiv) and, with ``zulu``, a final ``Z`` or ``z``; the fields must name a
    real instant (month 1-12, the day within its month, hour 0-23, minute and second
    0-59) in the years :data:`_DATETIME_YEARS`. None when any cell is not such: the caller
    then goes row by row and names it.
    """
    width = codes.shape[1] - (1 if zulu else 0)
    if width < 19 or width == 20 \
            or (zulu and not np.all(np.isin(codes[:, width], (ord('Z'), ord('z'))))):
        return None
    for pos, char in ((4, '-'), (7, '-'), (13, ':'), (16, ':')):
        if not np.all(codes[:, pos] == ord(char)):
            return None
    if not np.all(np.isin(codes[:, 10], (ord('T'), ord('t'), ord(' ')))):
        return None
    if width > 19 and not np.all(np.isin(codes[:, 19], (ord('.'), ord(','), ord(':')))):
        return None
    fields = {}
    for name, (lo, hi) in _FIELDS.items():
        digits = codes[:, lo:hi].astype(np.int64) - ord('0')
        if np.any((digits < 0) | (digits > 9)):
            return None
        fields[name] = digits @ (10 ** np.arange(hi - lo - 1, -1, -1))
    year, month, day = fields['year'], fields['month'], fields['day']
    if year.min() < _DATETIME_YEARS[0] or year.max() > _DATETIME_YEARS[1] \
            or month.min() < 1 or month.max() > 12 or day.min() < 1:
        return None
    leap = ((year % 4 == 0) & (year % 100 != 0)) | (year % 400 == 0)
    if np.any(day > _DAYS_IN_MONTH[month - 1] + (leap & (month == 2))):
        return None
    if fields['hour'].max() > 23 or fields['minute'].max() > 59 \
            or fields['second'].max() > 59:
        return None
    ns = np.zeros(codes.shape[0], dtype=np.int64)
    if width > 20:   # the fraction, cut past nanoseconds
        digits = codes[:, 20:min(width, 29)].astype(np.int64) - ord('0')
        if np.any((digits < 0) | (digits > 9)):
            return None
        ns = digits @ (10 ** np.arange(8, 8 - digits.shape[1], -1))
    # days since 1970-01-01 of the proleptic Gregorian date (H. Hinnant's days_from_civil)
    y = year - (month <= 2)
    era = y // 400
    yoe = y - era * 400
    doy = (153 * (month + np.where(month > 2, -3, 9)) + 2) // 5 + day - 1
    days = era * 146097 + yoe * 365 + yoe // 4 - yoe // 100 + doy - 719468
    seconds = ((days * 24 + fields['hour']) * 60 + fields['minute']) * 60 + fields['second']
    return seconds * 1_000_000_000 + ns
