"""Wearables' own files: Axivity ``.cwa``, ActiGraph ``.gt3x``, GENEActiv ``.bin``, via actfast.

actfast (Rust, MIT; childmindresearch) decodes the three formats into acceleration in g
with its timestamps, plus the slow channels (temperature, battery, light). Here: which
arrays are the samples, the temperature put on the samples' times (the devices record it
once per block or page: linear interpolation between those stamps, held at the ends), and
what the file says about itself reported in ``meta['device']`` (format, model, serial,
configured rate and range, start time, the device's own calibration where the file has
one, the damage read around).

Damage: the file is read leniently, as GGIR reads Axivity files: a block whose checksum
fails is skipped (its samples are a gap in the times, which the calibration does not
need), and each skipped block is listed in ``meta['device']['damage']``; a file with no
readable sample, an unsupported variant (the old Genea ``.bin``) or a file that is not
the format its suffix says is exit 2 with actfast's reason.

actfast is the ``devices`` extra (``pip install accel_selfcal[devices]``); without it a
device file is refused with that fix.
"""
import datetime
import pathlib
from typing import Any, Optional

import numpy as np

from accel_selfcal.core.gravity.temperature import temperature_at
from accel_selfcal.core.types import Recording
from accel_selfcal.recordings.common import RecordingError, StrPath, TIME_UNITS, _recording

#: Device file suffixes -> the format's name.
DEVICES = {'.cwa': 'Axivity CWA', '.gt3x': 'ActiGraph GT3X', '.bin': 'GENEActiv BIN'}
DEVICE_SUFFIXES = tuple(DEVICES)


def load_device(path: StrPath, units: Optional[str] = None,
                progress: Optional[bool] = None, columns: Optional[str] = None,
                time_unit: Optional[str] = None) -> Recording:
    """Return the Recording of a device file (acceleration in g, temperature in degC).

    ``columns`` and ``time_unit`` (``--columns``, ``--time-unit``) are refused, as
    ``units`` other than g: a device file's channels and clock are its own.
    """
    path = pathlib.Path(path)
    name = DEVICES.get(path.suffix.lower(), 'device')
    if units not in (None, 'g'):
        raise RecordingError(f'{path}: {name} files are read in g (the device\'s own '
                             f'calibration applied); --units {units} is for CSV, NumPy and '
                             'Parquet inputs')
    for flag, given in (('--columns', columns), ('--time-unit', time_unit)):
        if given:
            raise RecordingError(f'{path}: {name} files name their own channels and clock; '
                                 f'{flag} is for CSV, NumPy and Parquet inputs')
    try:
        import actfast
    except ImportError:
        raise RecordingError(f'{path}: {name} files are read by actfast: pip install '
                             '"accel_selfcal[devices]" (or pip install actfast)') from None
    from accel_selfcal.progress import Progress
    try:
        with Progress(0, f'reading {path.name} (actfast)', enabled=progress):
            data = actfast.read(str(path), lenient=True)
    except (ValueError, OSError, RuntimeError) as exc:
        raise RecordingError(f'{path}: not a readable {name} file: {_reason(exc)}') from None
    series = _acceleration_series(data)
    if series is None:
        raise RecordingError(f'{path}: the {name} file holds no acceleration samples')
    t_ns = np.asarray(series['datetime'], dtype=np.int64)
    # float64 by _recording (actfast's float32 is converted once, there)
    acc = np.asarray(series['acceleration'])
    if acc.ndim != 2 or acc.shape[1] != 3 or acc.shape[0] != t_ns.shape[0]:
        raise RecordingError(f'{path}: the {name} file\'s acceleration has shape '
                             f'{acc.shape} for {t_ns.shape[0]} times')
    if acc.shape[0] == 0:
        raise RecordingError(f'{path}: no readable samples in the {name} file'
                             + _damage_note(data.get('warnings')))
    temperature = _temperature(data, t_ns)
    device = _describe(data, name, t_ns, temperature is not None)
    meta = {'time': 'device clock', 'axes': ['x', 'y', 'z'], 'device': device}
    rec = _recording(path, t_ns, acc, TIME_UNITS['ns'], 'g', None, 'actfast', meta,
                     temperature=temperature, clock='device')
    rec.meta['device'] = device
    return rec


def _reason(exc):
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text


def _damage_note(warnings):
    return f' ({len(warnings)} damaged blocks: {warnings[0]})' if warnings else ''


def _acceleration_series(data):
    """Return the timeseries dict that holds ``acceleration`` (CWA/BIN: high_frequency)."""
    for series in (data.get('timeseries') or {}).values():
        if isinstance(series, dict) and 'acceleration' in series and 'datetime' in series:
            return series
    return None


def _temperature(data, t_ns):
    """Return the temperature (degC) at each of ``t_ns``, or None when the file has none."""
    for series in (data.get('timeseries') or {}).values():
        if isinstance(series, dict) and 'temperature' in series and 'datetime' in series:
            stamps = np.asarray(series['datetime'])   # int64 ns by temperature_at
            values = np.asarray(series['temperature'], dtype=np.float64)
            ok = np.isfinite(values)
            if stamps.shape != values.shape or not np.any(ok):
                continue
            return temperature_at(t_ns, stamps[ok], values[ok])
    return None


def _describe(data, name, t_ns, has_temperature):
    """Return what the file says about itself, in a form the JSON can carry."""
    meta = data.get('metadata') or {}
    flat: dict[str, Any] = {}
    for section in meta.values():
        if isinstance(section, dict):
            for key, value in section.items():
                flat.setdefault(str(key).lower(), value)
    out: dict[str, Any] = {
        'format': name, 'reader': 'actfast', 'model': None, 'serial': None,
        'configured_rate_hz': None, 'range_g': None, 'calibration': None,
        'temperature': bool(has_temperature),
        'start': _iso(int(t_ns[0])) if t_ns.size else None,
        'end': _iso(int(t_ns[-1])) if t_ns.size else None}
    info = meta.get('info')
    if not isinstance(info, dict):
        info = {}
    if name == 'Axivity CWA':
        out.update(model=flat.get('hardware_type'), serial=flat.get('device_id'),
                   configured_rate_hz=_number(flat.get('sample_rate_hz')),
                   range_g=_number(flat.get('accelerometer_range_g')))
    elif name == 'ActiGraph GT3X':
        out.update(model=info.get('Device Type'), serial=info.get('Serial Number'),
                   configured_rate_hz=_number(info.get('Sample Rate')),
                   range_g=_number(info.get('Acceleration Max')))
        scale = _number(info.get('Acceleration Scale'))
        if scale:
            out['calibration'] = {'counts_per_g': scale, 'applied_by': 'actfast'}
    elif name == 'GENEActiv BIN':
        out.update(model=flat.get('device type'), serial=flat.get('device unique serial code'),
                   configured_rate_hz=_leading_number(flat.get('measurement frequency')))
        cal = meta.get('Calibration Data') or {}
        if isinstance(cal, dict) and cal:
            out['calibration'] = {
                'offset_counts': [_number(cal.get(f'{a} offset')) for a in 'xyz'],
                'gain_counts_per_g': [_number(cal.get(f'{a} gain')) for a in 'xyz'],
                'calibration_date': flat.get('calibration date'),
                'applied_by': 'actfast'}
    if data.get('warnings'):
        out['damage'] = [str(w) for w in data['warnings']]
        out['damage_handling'] = 'damaged blocks skipped (read around, as GGIR does)'
    return out


def _number(value):
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if np.isfinite(out) else None


def _leading_number(text):
    """Return the number a header value such as ``'60 Hz'`` starts with, or None."""
    words = str(text).split()
    return _number(words[0]) if words else None


def _iso(ns):
    """Return the ISO-8601 form of ``ns`` since 1970 (the device's clock, no zone)."""
    return (datetime.datetime(1970, 1, 1) + datetime.timedelta(microseconds=ns // 1000)
            ).isoformat(timespec='milliseconds')
