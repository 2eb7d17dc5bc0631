"""Loaders for the real recordings in ``../shared/data`` (see its README.md).

Plain numpy parsing of their CSV files; nothing here is needed at run time by the nodes.
"""
import json
import os
import pathlib

import numpy as np

#: Environment variable that names the folder of the real recordings; default
#: ``../shared/data`` beside the repository (``shared_data_dir``).
SHARED_DATA_ENV = 'ACCEL_SELFCAL_SHARED_DATA'

#: imucal label codes -> the six-position labels of interfaces.md (7-9 are full turns).
IMUCAL_LABELS = {1: 'x_up', 2: 'x_down', 3: 'y_up', 4: 'y_down', 5: 'z_up', 6: 'z_down',
                 7: 'turn', 8: 'turn', 9: 'turn'}

#: imucal's gravity constant (its calibrated output is in m/s^2 with g = 9.81).
IMUCAL_G = 9.81


def shared_data_dir():
    """Return the folder of the real recordings (it may not exist: callers check).

    ``$ACCEL_SELFCAL_SHARED_DATA`` when set, else ``../shared/data`` beside the repository.
    Benches and tests read the recordings through this, so pointing the variable at an
    empty folder shows what runs without them.
    """
    env = os.environ.get(SHARED_DATA_ENV)
    if env:
        return pathlib.Path(env)
    return pathlib.Path(__file__).resolve().parents[2] / 'shared' / 'data'


def _read_csv(path):
    path = pathlib.Path(path)
    with path.open() as handle:
        header = handle.readline().strip().split(',')
    data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def load_imucal_session(folder):
    """Load imucal's annotated six-position session.

    Parameters
    ----------
    folder : path
        ``../shared/data/imucal_six_position``.

    Returns
    -------
    dict
        ``t_s`` (N,), ``counts`` (N, 3) raw integer counts (about 2048 per g),
        ``nominal_g`` (N, 3) counts / 2048, ``labels`` (N,) object array of
        ``x_up`` ... ``z_down`` / ``turn``, ``ref_g`` (N, 3) imucal's reference
        calibration applied, ``reference`` the parsed reference_calibration.json with
        per-axis ``offset_counts`` (3,) and ``counts_per_g`` (3,) and ``matrix`` R_a.
    """
    folder = pathlib.Path(folder)
    cols = _read_csv(folder / 'annotated_session.csv')
    ref = json.loads((folder / 'reference_calibration.json').read_text())
    k_a = np.asarray(ref['K_a'], dtype=float)
    reference = {
        'offset_counts': np.asarray(ref['b_a'], dtype=float).reshape(3),
        'counts_per_g': np.diag(k_a) * IMUCAL_G,
        'matrix': np.asarray(ref['R_a'], dtype=float),
        'raw': ref,
    }
    codes = cols['label'].astype(int)
    return {
        't_s': cols['t_s'],
        'counts': np.stack([cols['raw_x'], cols['raw_y'], cols['raw_z']], axis=1),
        'nominal_g': np.stack([cols['ax'], cols['ay'], cols['az']], axis=1),
        'labels': np.array([IMUCAL_LABELS.get(c, 'unknown') for c in codes], dtype=object),
        'ref_g': np.stack([cols['ax_ref'], cols['ay_ref'], cols['az_ref']], axis=1),
        'reference': reference,
    }


def load_mobgap(folder):
    """Load the mobgap lower-back recordings (100 Hz, in g).

    Returns
    -------
    list of dict
        One per CSV file, sorted by name: ``name``, ``t_s`` (N,), ``acc_g`` (N, 3),
        ``walking`` (N,) bool (inside a reference walking bout), ``rate_hz`` (100.0).
    """
    out = []
    for path in sorted(pathlib.Path(folder).glob('mobgap_*.csv')):
        cols = _read_csv(path)
        t_s = cols['t_s']
        rate = 1.0 / float(np.median(np.diff(t_s))) if len(t_s) > 1 else 100.0
        out.append({
            'name': path.stem,
            't_s': t_s,
            'acc_g': np.stack([cols['ax'], cols['ay'], cols['az']], axis=1),
            'walking': cols['label'].astype(int) == 1,
            'rate_hz': round(rate, 3),
        })
    return out


# -- the unit experiment: real recordings in g and m/s^2 through the calibrator -------------
#: A miscalibration typical of the ``generic_mems`` profile (config/sensors.yaml): one
#: profile standard deviation per axis, mixed signs (offsets in g, gains relative).
GENERIC_INJECT_OFFSET_G = (0.05, -0.05, 0.08)
GENERIC_INJECT_GAIN = (1.03, 0.97, 1.03)


def gravity_consistent(acc_g, window_size, threshold=1.2):
    """Return ``acc_g`` scaled so that its still windows read 1 g (median norm), and the scale.

    The recording's own calibration, made gravity-consistent: the reference an injected
    miscalibration is judged against (bench_gravity.py's mobgap figures do the same).
    """
    from accel_selfcal.core.calibration import CalibrationMap
    from accel_selfcal.core.windows import still_vectors
    vec = still_vectors(acc_g, window_size, threshold, CalibrationMap.identity())
    norm = float(np.median(np.linalg.norm(vec, axis=1)))
    return acc_g / norm, norm


def inject(ref_g, units_per_g, offset_g=GENERIC_INJECT_OFFSET_G, gain=GENERIC_INJECT_GAIN):
    """Return what a sensor with ``offset_g`` and ``gain`` errors reads for ``ref_g``, in units.

    ``raw = (ref_g * gain + offset_g) * units_per_g``; the true map in input units is
    offset ``offset_g * units_per_g``, sensitivity ``gain * units_per_g``.
    """
    return (np.asarray(ref_g, dtype=float) * np.asarray(gain) + np.asarray(offset_g)) \
        * float(units_per_g)


def identifiable_floor(raw, ref_g, prior, axes):
    """Return the best per-axis map given what the data identifies (the floor), in hindsight.

    Per axis, least squares of ``raw`` on ``ref_g``: offset and gain where the calibration
    estimated both (``axes[i] == 'offset+gain'``), the offset with the gain held at the
    prior where it estimated the offset only, the prior where it estimated nothing. No
    calibration that keeps the unidentified parameters at the prior does much better.
    """
    from accel_selfcal.core.calibration import CalibrationMap
    raw = np.asarray(raw, dtype=float)
    off = prior.offset.copy()
    sens = prior.sensitivity.copy()
    for i, state in enumerate(axes):
        if state == 'offset+gain':
            design = np.stack([ref_g[:, i], np.ones(len(ref_g))], axis=1)
            sens[i], off[i] = np.linalg.lstsq(design, raw[:, i], rcond=None)[0]
        elif state == 'offset':
            off[i] = float(np.mean(raw[:, i] - sens[i] * ref_g[:, i]))
    return CalibrationMap(off, sens, method='floor')
