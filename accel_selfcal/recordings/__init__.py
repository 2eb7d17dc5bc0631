"""One input path -> one Recording: bags, CSV files, NumPy and Parquet files, device files.

:func:`read_input` is what ``calibrate`` and ``evaluate`` call. By input family:

- a rosbag2 directory or an ``.mcap``: the bag reader (:func:`accel_selfcal.bag.read_recording`);
- ``.csv``, ``.tsv``, ``.txt``, plain or ``.gz``/``.xz``/``.bz2``/``.zst``:
  :mod:`~accel_selfcal.recordings.csvfile` (the package's header, preamble and unit rules
  above pyarrow's parser; ActiGraph exports by :mod:`~accel_selfcal.recordings.actigraph`);
- ``.npy`` and ``.npz``: :mod:`~accel_selfcal.recordings.numpyfile`;
- ``.parquet``: :mod:`~accel_selfcal.recordings.parquetfile` (columns named as in a CSV);
- ``.cwa`` (Axivity), ``.gt3x`` (ActiGraph), ``.bin`` (GENEActiv): the device files,
  through actfast (:mod:`~accel_selfcal.recordings.devices`).

Whatever the format, the result is the same Recording, so the JSON and the exit codes
are the same: a file that cannot be used raises :class:`RecordingError` (a ValueError:
exit 2 with a one-line reason). Where the input carries a temperature (device files, a
CSV or Parquet ``temperature`` column) ``Recording.temperature`` holds it per sample in
degC. Times must increase strictly; shared checks in :mod:`~accel_selfcal.recordings.common`.
"""
import argparse
import pathlib
from typing import Any, Optional

from accel_selfcal.core.types import Recording
from accel_selfcal.core.units import INPUT_UNITS
from accel_selfcal.recordings.common import (PLAUSIBLE_RATE_HZ, RecordingError, StrPath,
                                             TIME_UNITS, TYPICAL_RATE_HZ)
from accel_selfcal.recordings.compression import COMPRESSIONS, NOT_READ
from accel_selfcal.recordings.csvfile import load_csv
from accel_selfcal.recordings.devices import DEVICE_SUFFIXES, load_device
from accel_selfcal.recordings.numpyfile import load_npy, load_npz
from accel_selfcal.recordings.parquetfile import load_parquet

__all__ = ['PLAUSIBLE_RATE_HZ', 'RecordingError', 'SUFFIXES', 'TIME_UNITS', 'TYPICAL_RATE_HZ',
           'add_input_arguments', 'load_csv', 'load_device', 'load_npy', 'load_npz',
           'load_parquet', 'read_input']

#: Text suffixes (also compressed: ``walk.csv.gz``, ``.xz``, ``.bz2``, ``.zst``).
TEXT_SUFFIXES = ('.csv', '.txt', '.tsv')
#: Suffixes read by the loaders here; anything else is handed to the bag reader.
SUFFIXES = TEXT_SUFFIXES + ('.npy', '.npz', '.parquet') + DEVICE_SUFFIXES


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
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


def input_kind(path: StrPath) -> str:
    """Return the loader of ``path``: csv, npy, npz, parquet, device, not-read or bag.

    A compressed text file (``walk.csv.xz``) is ``csv``; ``not-read`` a text file in a
    compression or archive that is not read (``.zip``, ``.7z``, ``.lz4``).
    """
    path = pathlib.Path(path)
    suffix = path.suffix.lower()
    inner = path.with_suffix('').suffix.lower()
    if suffix in COMPRESSIONS and inner in TEXT_SUFFIXES:
        return 'csv'
    if suffix in NOT_READ and inner in TEXT_SUFFIXES:
        return 'not-read'
    if suffix in TEXT_SUFFIXES:
        return 'csv'
    if suffix in DEVICE_SUFFIXES:
        return 'device'
    if suffix in ('.npy', '.npz', '.parquet'):
        return suffix[1:]
    return 'bag'


def read_input(path: StrPath, args: Any = None, progress: Optional[bool] = None) -> Recording:
    """Return the Recording at ``path`` (see the module's docstring for the formats).

    ``args`` may carry ``units``, ``columns`` and ``time_unit`` (:func:`add_input_arguments`),
    and ``sensor_profile`` / ``sensors_file`` (kept in ``meta`` where given: the profile
    ``evaluation.profile_of`` takes).
    ``progress``: a bar on standard error while a long file is read (None: only when
    standard error is a terminal; False never).

    Raises
    ------
    RecordingError, BagError
        Both ValueErrors: the command line answers exit 2 with the message.
    """
    units = getattr(args, 'units', None)
    columns = getattr(args, 'columns', None)
    time_unit = getattr(args, 'time_unit', None)
    rec = _read(pathlib.Path(path), units, columns, time_unit, progress)
    choice = profile_choice(args)
    if choice:
        rec.meta.update(choice)
    return rec


def profile_choice(args: Any) -> dict[str, str]:
    """Return the sensor profile ``args`` chose: the options given only.

    ``--sensor-profile`` and ``--sensors-file``, as a Recording's ``meta`` keeps them for
    ``evaluation.profile_of``.
    """
    return {name: getattr(args, name) for name in ('sensor_profile', 'sensors_file')
            if getattr(args, name, '')}


def _read(path, units, columns, time_unit, progress):
    kind = input_kind(path)
    if kind == 'bag' or path.is_dir():
        from accel_selfcal.bag import read_recording
        rec = read_recording(path, progress=progress)
        if units is not None:
            rec.meta['input_units'] = units
        return rec
    if not path.is_file():
        raise RecordingError(f'no file at {path}')
    if kind == 'not-read':
        raise RecordingError(f'{path}: {NOT_READ[path.suffix.lower()]}-compressed text is not '
                             'read; decompress it, or compress it with gzip, xz, bzip2 or '
                             'zstd (.csv.gz, .csv.xz, .csv.bz2, .csv.zst)')
    if kind == 'npy':
        return load_npy(path, units, time_unit)
    if kind == 'npz':
        return load_npz(path, units, columns, time_unit)
    if kind == 'parquet':
        return load_parquet(path, units, columns, time_unit)
    if kind == 'device':
        return load_device(path, units, progress=progress, columns=columns,
                           time_unit=time_unit)
    return load_csv(path, units, columns, time_unit, progress=progress)
