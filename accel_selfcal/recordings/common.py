"""What every recording format shares: column names, units, and the checks on times and values.

:func:`_recording` is where each reader ends: the times must increase strictly, their
median step must give a plausible rate in the unit they are read in, values must be in
the unit said (a body at rest reads 1 g or 9.81 m/s^2), and the result is the package's
:class:`~accel_selfcal.core.types.Recording` (with ``temperature`` in degC where the input
carries one).
"""
import os
import re
from typing import Iterable, Optional, Union

import numpy as np

from accel_selfcal.core.types import Recording
from accel_selfcal.core.units import INPUT_UNITS

#: A path as the readers take it (``str`` or ``pathlib.Path``).
StrPath = Union[str, 'os.PathLike[str]']

#: A median sample rate outside this (Hz) means the time unit was misread.
PLAUSIBLE_RATE_HZ = (0.5, 100_000.0)


#: Where body-worn accelerometers' rates are (Hz): the unit suggested when two would do.
TYPICAL_RATE_HZ = (5.0, 5_000.0)


#: Nanoseconds per unit of ``--time-unit``.
TIME_UNITS = {'s': 1_000_000_000, 'ms': 1_000_000, 'us': 1_000, 'ns': 1}


#: Words a time column's name may end in (``t_ms``, ``time [s]``): nanoseconds per unit.
_TIME_WORDS = dict(TIME_UNITS, sec=TIME_UNITS['s'])


_UNIT_OF_SCALE = {ns: unit for unit, ns in TIME_UNITS.items()}


#: Times that carry their own unit (``_recording(clock=)``), which ``--time-unit`` does not
#: change: the words an implausible rate is said in, and why it is the file's, not a unit's.
_CLOCKS = {
    'device': ("the device clock's times", "the file's times are damaged (--time-unit is for "
               'CSV, NumPy and Parquet time columns)'),
    'date-time': ('the date-times in {name!r}', 'date-times carry their unit (--time-unit is '
                  'for numeric times)')}


_TIME_NAMES = ('t', 't_s', 'time', 'time_s', 'timestamp', 'stamp', 'seconds', 'sec', 'ts',
               't_ms', 'time_ms', 'timestamp_ms', 't_us', 'time_us', 'timestamp_us',
               't_ns', 'time_ns', 'timestamp_ns', 'stamp_ns', 'millis', 'micros')
#: Time names that are a unit in themselves (Arduino's ``millis()`` and ``micros()``).
_TIME_NAME_UNITS = {'millis': 'ms', 'micros': 'us'}


#: Axis-name stems: the name with the axis letter and any unit removed.
_STEMS = ('a', 'acc', 'accel', 'acceleration', 'linear_acceleration', 'raw', '')


_UNIT_WORDS = {'g': 'g', 'm/s^2': 'm/s^2', 'm/s2': 'm/s^2', 'ms2': 'm/s^2', 'mps2': 'm/s^2',
               'ms-2': 'm/s^2', 'm_s2': 'm/s^2', 'm_s^2': 'm/s^2', 'counts': 'counts',
               'count': 'counts', 'lsb': 'counts', 'raw': 'counts', 'm/s²': 'm/s^2'}


class RecordingError(ValueError):
    """An input file that cannot be read as a recording (one-line reason; exit 2)."""


def _time_scale(name, time_unit=None, default=TIME_UNITS['s']):
    """Return ``(nanoseconds per unit, named)`` of a time column.

    ``time_unit`` (``--time-unit``) if given, else the unit its name ends in (``t_ms``,
    ``time [s]``), else ``default`` (``named`` False: the unit was assumed).
    """
    if time_unit:
        return TIME_UNITS[time_unit], True
    low = name.lower().replace(' ', '')
    if low in _TIME_NAME_UNITS:
        return TIME_UNITS[_TIME_NAME_UNITS[low]], True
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
    parsed: dict[tuple[str, Optional[str]], dict[str, str]] = {}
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

    ``need_time`` False: a header without a time column is fine (time None). A column
    picked whose name the header holds twice is refused: which one was meant is unknown.
    """
    time, axes, unit = _picked_columns(names, columns, where, need_time)
    for name in (time, *axes):
        if name is not None and list(names).count(name) > 1:
            where_ = [k + 1 for k, n in enumerate(names) if n == name]
            raise RecordingError(f'{where}: the header names {name!r} more than once '
                                 f'(fields {", ".join(map(str, where_))}): rename one')
    return time, axes, unit


def _picked_columns(names, columns, where, need_time):
    """:func:`_pick_columns` before the check of names the header repeats."""
    if columns is not None:
        chosen = [c.strip() for c in str(columns).split(',')]
        if len(chosen) != 4:
            raise RecordingError(f'--columns needs four names T,X,Y,Z, got {columns!r}')
        chosen = [_header_name(c, names) for c in chosen]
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


def _header_name(name, names):
    """Return the header's spelling of a ``--columns`` name.

    The name itself where the header holds it, else the one header name equal to it but for
    case and surrounding spaces (``--columns time,x,y,z`` for ``Time,X,Y,Z``); else the
    name as given (the caller names it missing). Two header names equal but for case
    leave the choice to an exact name.
    """
    if name in names:
        return name
    alike = [n for n in names if n.strip().lower() == name.lower()]
    return alike[0] if len(alike) == 1 else name


def _resolve_units(given, found, axes, where):
    if given is not None:
        if given not in INPUT_UNITS:
            raise RecordingError(f'units must be one of {", ".join(INPUT_UNITS)}, '
                                 f'got {given!r}')
        return given
    if found in INPUT_UNITS:
        return found
    if found:   # a unit named that is none of the package's ('mg', 'mm/s^2', ...)
        hint = ': divide by 1000 for g' if found == 'mg' else ''
        raise RecordingError(f'{where}: the header names the unit {found!r} for '
                             f'{", ".join(axes)}, which is not one read here '
                             f'({" | ".join(INPUT_UNITS)}){hint}; convert the columns, or '
                             'give --units if the header is wrong')
    raise RecordingError(f'{where}: the unit of {", ".join(axes)} is not in the header: '
                         f'give --units ({" | ".join(INPUT_UNITS)})')


def _recording(path, t, xyz, scale, units, labels, reader, columns, explicit=False,
               temperature=None, clock=None, times_owned=False):
    """Check times and values; return the Recording.

    The times must increase strictly, and their median step must give a rate within
    :data:`PLAUSIBLE_RATE_HZ` in the unit they are read in (``scale`` ns per unit): else
    the error says which unit would (``--time-unit``). ``explicit``: the unit was named
    (column suffix or ``--time-unit``), so the error says so rather than guessing.
    ``clock``: the times carry their own unit (a key of :data:`_CLOCKS`: a device file's
    clock, a CSV's date-times), which ``--time-unit`` does not change, so an implausible
    rate is said to be the file's, with no unit hint.
    ``times_owned``: ``t`` is the reader's own array, read by nothing else: float64 times
    become the nanoseconds in its memory (:func:`_checked_times`).
    """
    t_ns, rate = _checked_times(path, t, scale, columns['time'], explicit, clock,
                                times_owned)
    raw, non_finite = _checked_values(path, xyz, units)
    if columns is not None:
        columns = dict(columns, time_unit=_UNIT_OF_SCALE.get(scale))
    meta = {'source': str(path), 'reader': reader, 'input_units': units,
            'columns': columns, 'non_finite_raw': non_finite}
    if temperature is not None:
        temperature = np.asarray(temperature, dtype=np.float64).reshape(-1)
        if temperature.shape[0] != raw.shape[0]:
            raise RecordingError(f'{path}: {temperature.shape[0]} temperatures for '
                                 f'{raw.shape[0]} samples')
    return Recording(t_ns=t_ns, raw=raw, labels=labels, rate_hz=rate, meta=meta,
                     temperature=temperature)


#: Times checked and converted a block at a time (cache-sized: no array of every step,
#: nor any float array of the whole column, is made).
_STEP_BLOCK = 1 << 16


def _checked_times(path, t, scale, name, explicit=False, clock=None, owned=False):
    """Return ``(t_ns int64, rate Hz)`` of the times ``t`` (``scale`` ns per unit), checked.

    The checks of :func:`_recording` on the time column ``name``: finite, strictly
    increasing, a plausible median rate, no 64-bit overflow in nanoseconds. The steps are
    taken block by block (no array of every step); their median only where the least and
    the greatest step do not already say the rate is plausible (the rate falls as the step
    grows, so the median's lies between theirs), and for the rate only where the
    nanosecond steps are not all the same. ``owned``: ``t`` is the caller's to give up, so
    float64 times (contiguous, writeable) are turned into the nanoseconds in place, after
    every check has read them: no second array of the whole column is made.
    """
    t = np.asarray(t)
    if t.dtype.kind == 'f' and not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise RecordingError(f'{path}: sample {bad + 1}: the time is not finite')
    bad, low, high = _step_bounds(t)
    if bad is not None:
        what = 'repeated' if t[bad + 1] == t[bad] else 'goes back'
        said = (_said_time if clock is not None else str)
        raise RecordingError(f'{path}: times must increase: sample {bad + 2} {what} '
                             f'({said(t[bad + 1])} after {said(t[bad])})'
                             + (' (a clock change? local times without a zone repeat an '
                                'hour in autumn)' if clock == 'date-time'
                                and what == 'goes back' else ''))
    step = None   # the median step, where the check needed it
    if low is not None:
        if not (_plausible(float(low) * scale) and _plausible(float(high) * scale)):
            step = _median_step(t, low, high)
            if clock is not None:
                _check_clock_rate(path, name, float(step) * scale, clock)
            else:
                _check_rate(path, name, float(step), scale, explicit)
        span_ns = max(abs(float(t[0])), abs(float(t[-1]))) * scale  # increasing: the ends
        if span_ns >= 2.0 ** 63:
            raise RecordingError(f'{path}: times in {name!r} overflow 64-bit nanoseconds; '
                                 'give --time-unit')
    if t.dtype.kind == 'f' and low is not None and span_ns >= 2.0 ** 53 and _integral(t):
        # whole numbers (epoch ms, say): exact in int64, where their product with the
        # scale in float64 would be off by up to 2^-53 of it (hundreds of ns at epoch ms)
        t_ns = t.astype(np.int64) * scale
    elif t.dtype.kind == 'f':
        reuse = owned and t.dtype == np.float64 and t.flags.c_contiguous and t.flags.writeable
        t_ns = _float_ns(t, scale, t.view(np.int64) if reuse else None)
    else:
        t_ns = t.astype(np.int64) * scale if scale != 1 else t.astype(np.int64, copy=False)
    if t_ns.shape[0] < 2:
        return t_ns, 20.0
    if t_ns is not t:   # (an int64 nanosecond clock: its steps, and median, were just taken)
        _, low, high = _step_bounds(t_ns)   # (None: rounding made two times one)
        step = None
    if step is None:
        step = _median_step(t_ns, low, high)
    rate = float(1e9 / step)
    if not explicit and clock is None:
        _check_typical(path, name, rate, scale)
    return t_ns, rate


def _integral(t):
    """Return whether float times ``t`` are all whole numbers (block by block, no copy)."""
    for lo in range(0, t.shape[0], _STEP_BLOCK):
        block = t[lo:lo + _STEP_BLOCK]
        if not np.array_equal(block, np.floor(block)):
            return False
    return True


def _check_typical(path, name, rate, scale):
    """Refuse an atypical rate in an assumed time unit where one other unit is typical.

    Milliseconds read as seconds at 500 Hz give 0.5 Hz, microseconds read as nanoseconds
    at 100 Hz give 100 kHz: both plausible, both wrong. A unit that was named (a column
    suffix, ``--time-unit``) is taken as said.
    """
    lo, hi = TYPICAL_RATE_HZ
    if lo <= rate <= hi:
        return
    typical = [u for u, ns_per in TIME_UNITS.items()
               if ns_per != scale and lo <= rate * scale / ns_per <= hi]
    if len(typical) != 1:
        return
    unit, read_as = typical[0], _UNIT_OF_SCALE.get(scale, f'{scale} ns')
    raise RecordingError(
        f'{path}: times in {name!r} read as {read_as} (their unit is not named) give '
        f'{rate:.4g} Hz, outside the {lo:g}-{hi:g} Hz body-worn accelerometers record at; '
        f'as {unit} they give {rate * scale / TIME_UNITS[unit]:.4g} Hz: give --time-unit '
        f'{unit} (or --time-unit {read_as} if {rate:.4g} Hz is right)')


def _said_time(t_ns):
    """Return an int64 nanosecond time as the date-time it is (UTC, to the nanosecond)."""
    return str(np.datetime64(int(t_ns), 'ns')).rstrip('0').rstrip('.')


def _plausible(step_ns):
    """Return whether a step of ``step_ns`` nanoseconds gives a rate in :data:`PLAUSIBLE_RATE_HZ`.

    The rate as :func:`_check_rate` and :func:`_check_clock_rate` compute it.
    """
    return PLAUSIBLE_RATE_HZ[0] <= 1e9 / step_ns <= PLAUSIBLE_RATE_HZ[1]


def _float_ns(t, scale, out=None):
    """Return float times ``t`` times ``scale`` rounded to int64 nanoseconds.

    A block at a time through one float64 buffer, where ``np.round(t * scale)`` makes two
    float arrays of the whole column: half its time here (4.32 M times: 9.9 ms against
    18.5 ms, in one process). In float64 first: float32 seconds times 1e9 in float32 are
    off by up to tens of us. ``out``: the int64 array written (``t``'s own memory may be
    it: each block is read into the buffer before its nanoseconds are written).
    """
    t_ns = np.empty(t.shape[0], np.int64) if out is None else out
    buf = np.empty(min(_STEP_BLOCK, t.shape[0]), np.float64)
    for lo in range(0, t.shape[0], _STEP_BLOCK):
        part = buf[:min(_STEP_BLOCK, t.shape[0] - lo)]
        part[...] = t[lo:lo + part.shape[0]]
        np.multiply(part, scale, out=part)
        np.round(part, out=part)
        t_ns[lo:lo + part.shape[0]] = part
    return t_ns


def _checked_values(path, xyz, units):
    """Return ``(raw, non-finite rows)``: the samples as float64 (uint8 for whole counts).

    The unit's check (:func:`_check_unit`), then the rows with a NaN or an infinity
    counted (none when the finite sum says so, in one pass).
    """
    raw = np.asarray(xyz, dtype=np.float64)
    _check_unit(path, raw, units)
    # a finite sum has no NaN or inf in it (one pass; else the rows are counted)
    with np.errstate(all='ignore'):
        total = np.add.reduce(raw, axis=None)
    non_finite = 0 if np.isfinite(total) else int(np.count_nonzero(~np.isfinite(raw).all(axis=1)))
    if units == 'counts' and non_finite == 0 and np.all(
            (raw >= 0) & (raw <= 255) & (raw == np.round(raw))):
        raw = raw.astype(np.uint8)
    return raw, non_finite


def _step_bounds(t):
    """Return ``(first bad index or None, least step, greatest step)`` of increasing times ``t``.

    Bad: the first ``i`` with ``t[i + 1] <= t[i]`` (the steps are then None, as they are
    for fewer than two times). The steps are taken in the column's own unit (integers as
    int64: no wrap-around of a small or unsigned type), block by block.
    """
    t = t.astype(np.int64, copy=False) if t.dtype.kind in 'iu' else t
    if t.shape[0] < 2:
        return None, None, None
    low = high = None
    for lo in range(0, t.shape[0] - 1, _STEP_BLOCK):
        dt = np.diff(t[lo:lo + _STEP_BLOCK + 1])
        if not np.all(dt > 0):
            return lo + int(np.flatnonzero(dt <= 0)[0]), None, None
        a, b = dt.min(), dt.max()
        low = a if low is None or a < low else low
        high = b if high is None or b > high else high
    return None, low, high


def _median_step(t, low, high):
    """Return the median step (float64) of times ``t`` whose steps lie in ``[low, high]``.

    When every step is the same (a regular clock) that is the median, without sorting;
    else, or when the bounds are None, the median of all of them (``np.median``).
    """
    if low is not None and low == high:
        return np.float64(low)
    t = t.astype(np.int64, copy=False) if t.dtype.kind in 'iu' else t
    return np.median(np.diff(t), overwrite_input=True)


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


def _check_clock_rate(path, name, step_ns, clock):
    """Refuse times of their own unit (``clock``: :data:`_CLOCKS`) at an implausible rate.

    ``step_ns``: their median step. The rate is the file's, said with no unit hint.
    """
    lo, hi = PLAUSIBLE_RATE_HZ
    rate = 1e9 / step_ns
    if not lo <= rate <= hi:
        what, why = _CLOCKS[clock]
        raise RecordingError(f'{path}: {what.format(name=name)} give a sample rate of '
                             f'{rate:.6g} Hz, outside {lo:g} Hz to {hi:g} Hz: {why}')


def _check_unit(path, raw, units):
    """Refuse values that cannot be in ``units``: a body at rest reads 1 g, 9.81 m/s^2."""
    if unit_checked(units, raw.shape[0]):
        _check_unit_rows(path, raw[::unit_stride(raw.shape[0])], units)


def unit_checked(units: str, rows: int) -> bool:
    """Return whether :func:`_check_unit` looks at a recording of ``rows`` in ``units``."""
    return units in ('g', 'm/s^2') and rows >= 10


def unit_stride(rows: int) -> int:
    """Return the step between the rows :func:`_check_unit` looks at (about 100 000)."""
    return max(1, rows // 100_000)


def _check_unit_rows(path, sub, units):
    """:func:`_check_unit` on the rows it looks at, ``sub`` (every :func:`unit_stride`-th)."""
    sub = np.ascontiguousarray(sub)   # (gathered once: the rows are far apart)
    ok = np.isfinite(sub).all(axis=1)
    if not np.any(ok):
        return
    if not ok.all():
        sub = sub[ok]
    # |a| as np.linalg.norm(sub, axis=1) computes it, x*x + y*y + z*z in that order (the
    # same float64 bits), without its reduction over rows of three: a third of its time
    norm = float(np.median(np.sqrt(sub[:, 0] * sub[:, 0] + sub[:, 1] * sub[:, 1]
                                   + sub[:, 2] * sub[:, 2])))
    if units == 'g' and 5.0 <= norm <= 20.0:
        other = 'm/s^2'
    elif units == 'm/s^2' and 0.5 <= norm <= 2.0:
        other = 'g'
    elif norm > (50.0 if units == 'g' else 500.0):   # (no unit here reads 50 g at rest)
        raise RecordingError(
            f'{path}: the median |a| is {norm:.4g}, where a body at rest reads 1 g (9.81 '
            f'm/s^2): mg (about 1000 at rest)? divide by 1000 for g; the ADC counts of a '
            f'sensor with no profile here? convert them to g')
    else:
        return
    raise RecordingError(f'{path}: the median |a| is {norm:.3g}, which is {other}, not '
                         f'{units}: give --units {other} (or fix the header)')


#: A temperature column's name: ``temp``/``temperature``, a unit of degrees Celsius if any.
_TEMPERATURE = re.compile(r'^(temp|temperature)(?:[\s_]*[\[(]?\s*(c|degc|deg_c|deg c|°c|'
                          r'celsius)\s*[\])]?)?$')


def temperature_column(names: Iterable[str]) -> Optional[str]:
    """Return the one name among ``names`` that is a temperature in degC, or None.

    ``temperature``, ``temp``, ``temperature_c``, ``temp [degC]``, ``Temperature (°C)``;
    none when two columns would do (the reader does not guess).
    """
    found = [n for n in names if _TEMPERATURE.match(n.strip().lower())]
    return found[0] if len(found) == 1 else None
