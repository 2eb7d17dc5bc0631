"""Loaders for the real recordings in ``../shared/data`` (see its README.md).

Plain numpy parsing of their CSV files; nothing here is needed at run time by the nodes.
"""
import json
import pathlib

import numpy as np

#: imucal label codes -> the six-position labels of interfaces.md (7-9 are full turns).
IMUCAL_LABELS = {1: 'x_up', 2: 'x_down', 3: 'y_up', 4: 'y_down', 5: 'z_up', 6: 'z_down',
                 7: 'turn', 8: 'turn', 9: 'turn'}

#: imucal's gravity constant (its calibrated output is in m/s^2 with g = 9.81).
IMUCAL_G = 9.81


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
