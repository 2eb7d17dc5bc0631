"""NumPy inputs: an (N, 4) ``.npy`` array ``[t, x, y, z]``, or a ``.npz`` of named arrays.

Each array's header is checked against the bytes the file holds before anything is
allocated (a crafted header claiming 10^11 rows is a refusal, not a 3 TiB allocation:
issue 26 item 9); a ``.npy`` is then memory-mapped, not read whole.
"""
import pathlib
import tokenize
import zipfile
from typing import Optional

import numpy as np

from accel_selfcal.core.types import Recording
from accel_selfcal.core.units import INPUT_UNITS
from accel_selfcal.recordings.common import (RecordingError, StrPath, TIME_UNITS,
                                             _UNIT_OF_SCALE, _pick_columns, _recording,
                                             _resolve_units, _time_scale)

#: What ``np.load`` raises on a file that is not what its suffix says (a bad zip: npz; a
#: header dict cut short is a tokenize.TokenError from numpy's header filter).
_NUMPY_LOAD_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError,
                      SyntaxError, tokenize.TokenError)


def load_npy(path: StrPath, units: Optional[str] = None,
             time_unit: Optional[str] = None) -> Recording:
    """Return the Recording of an (N, 4) ``[t, x, y, z]`` ``.npy`` array (unit given)."""
    path = pathlib.Path(path)
    try:
        with path.open('rb') as handle:
            _check_header(handle, path.stat().st_size, path)
        arr = np.load(path, allow_pickle=False, mmap_mode='r')
    except RecordingError:
        raise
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
    return _recording(path, np.array(arr[:, 0]), arr[:, 1:4].astype(np.float64), scale, units,
                      None,
                      'npy', {'time': f'column 0 ({_UNIT_OF_SCALE[scale]})',
                              'axes': ['column 1', 'column 2', 'column 3']},
                      explicit=named)


def load_npz(path: StrPath, units: Optional[str] = None, columns: Optional[str] = None,
             time_unit: Optional[str] = None) -> Recording:
    """Return the Recording of a ``.npz`` file (arrays named like CSV columns)."""
    path = pathlib.Path(path)
    try:
        _check_members(path)
        with np.load(path, allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except RecordingError:
        raise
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


def _check_header(handle, size, where):
    """Refuse an array header whose shape needs more bytes than ``size`` holds.

    Read before numpy allocates: a crafted header (shape (10^11, 4)) is a one-line
    reason, not a memory error. Object arrays (pickles) are refused too.
    """
    try:
        version = np.lib.format.read_magic(handle)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
        else:
            shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
    except (ValueError, EOFError, OSError, SyntaxError, TypeError, tokenize.TokenError) as exc:
        raise RecordingError(f'{where}: not a NumPy array file: {_npy_reason(exc)}') from None
    if dtype.hasobject:
        raise RecordingError(f'{where}: not a NumPy array file: '
                             f'{_npy_reason(ValueError("pickle"))}')
    need = int(np.prod(shape, dtype=object)) * dtype.itemsize
    have = size - handle.tell()
    if need > have:
        raise RecordingError(f'{where}: the array header says shape {tuple(shape)} of '
                             f'{dtype} ({need} bytes), but the file holds {have} bytes '
                             'after it: truncated or not a NumPy file')


def _check_members(path):
    """Check each ``.npy`` member of a ``.npz`` against its size (:func:`_check_header`)."""
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            if info.filename.endswith('.npy'):
                with archive.open(info) as member:
                    _check_header(member, info.file_size, f'{path} ({info.filename})')
