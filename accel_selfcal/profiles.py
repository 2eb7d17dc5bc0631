"""Sensor profiles: the prior, its spread, the valid input range and the noise of a sensor.

The profiles live in one readable file, ``config/sensors.yaml`` (installed to the package's
share directory); a user adds or replaces profiles with a file of their own in the same
format (``sensors_file``), no code needed. docs/sensors.md describes the fields and the
source of every number.

A profile is written in its own unit: ``counts`` (an ADC's integer counts, the ZSTAR), or
``g`` / ``m/s^2`` (a driver that already scales to SI). A g or m/s^2 profile serves input in
either physical unit (converted exactly, :meth:`SensorProfile.in_units`); a counts profile
serves counts only. This module reads files, so it is not in the pure core; what it gives
the core is plain values (:meth:`SensorProfile.pipeline_fields`) and a CalibrationMap.
"""
from dataclasses import dataclass, replace
import os
import pathlib

import numpy as np

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.units import (INPUT_UNITS, NOMINAL_ZERO_COUNTS, nominal_counts_per_g,
                                      units_per_g)

#: The profile used when ``sensor_profile`` is empty, per input unit.
DEFAULT_PROFILE = {'counts': 'mma7260q_4g', 'g': 'generic_mems', 'm/s^2': 'generic_mems'}
_FILE_NAME = 'sensors.yaml'
_REQUIRED = ('units', 'prior', 'offset_std_g', 'gain_std', 'input_min', 'input_max',
             'integer_input')


class ProfileError(ValueError):
    """A sensors file or profile that cannot be used (the message says why)."""


@dataclass(frozen=True)
class SensorProfile:
    """One sensor's profile, in one unit.

    Attributes
    ----------
    name : str
    units : {'counts', 'g', 'm/s^2'}
        The unit every value below is in (the spreads excepted: g and relative).
    prior : CalibrationMap
        Offset (reads 0 g) and sensitivity (units per g), ``method='profile'``.
    offset_std_g : tuple of 3 float or None
        Prior spread of each offset, in g; None (``source`` in sensors.yaml): the spread
        the prior's source gives (core/priors.py: the datasheet for the nominal, the
        factory spread for a ``K`` answer).
    gain_std : tuple of 3 float or None
        Prior spread of each sensitivity, relative; None as above.
    input_min, input_max : float
        Valid input range.
    integer_input : bool
        Integer ADC counts.
    noise_g : float
        White noise rms at ``rate_hz``, in g.
    rate_hz : float
        Nominal rate.
    description, source : str
    """

    name: str
    units: str
    prior: CalibrationMap
    offset_std_g: tuple
    gain_std: tuple
    input_min: float
    input_max: float
    integer_input: bool
    noise_g: float = 0.0
    rate_hz: float = 20.0
    description: str = ''
    source: str = ''

    def in_units(self, units):
        """Return this profile expressed in ``units`` (g <-> m/s^2; counts only as counts).

        Raises
        ------
        ProfileError
            When the profile cannot serve that unit.
        """
        if units == self.units:
            return self
        if units not in INPUT_UNITS:
            raise ProfileError(f'input_units must be one of {", ".join(INPUT_UNITS)}, '
                               f'got {units!r}')
        if 'counts' in (units, self.units):
            raise ProfileError(f'profile {self.name!r} is in {self.units}; it cannot serve '
                               f'input in {units} (choose a profile in {units})')
        k = units_per_g(units) / units_per_g(self.units)
        prior = CalibrationMap(self.prior.offset * k, self.prior.sensitivity * k,
                               method=self.prior.method, info=dict(self.prior.info))
        return replace(self, units=units, prior=prior, input_min=self.input_min * k,
                       input_max=self.input_max * k)

    def with_prior(self, prior, offset_std_g=None, gain_std=None):
        """Return this profile with a user-given prior (same unit) and, optionally, spread."""
        out = replace(self, prior=prior)
        if offset_std_g is not None:
            out = replace(out, offset_std_g=_spread(offset_std_g, 'offset_std_g', self.name))
        if gain_std is not None:
            out = replace(out, gain_std=_spread(gain_std, 'gain_std', self.name))
        return out

    def pipeline_fields(self):
        """Return the PipelineConfig fields this profile sets (input range and spreads).

        The spreads per axis (``offset_std_g``, ``gain_std``: one number where the three
        are equal, else three), as the batch fit (:mod:`accel_selfcal.evaluation`) takes
        them: the live learner and ``calibrate`` start from the same prior.
        """
        def per_axis(spread):
            if spread is None:
                return None
            vals = tuple(float(v) for v in spread)
            return vals[0] if len(set(vals)) == 1 else vals
        return {'integer_input': bool(self.integer_input),
                'input_min': float(self.input_min), 'input_max': float(self.input_max),
                'offset_std_g': per_axis(self.offset_std_g),
                'gain_std': per_axis(self.gain_std)}

    def to_dict(self):
        """Return a JSON-ready dict (diagnostics, result files)."""
        return {'name': self.name, 'units': self.units, 'prior': self.prior.to_dict(),
                'offset_std_g': None if self.offset_std_g is None else list(self.offset_std_g),
                'gain_std': None if self.gain_std is None else list(self.gain_std),
                'input_min': self.input_min, 'input_max': self.input_max,
                'integer_input': self.integer_input, 'noise_g': self.noise_g,
                'rate_hz': self.rate_hz}


def bundled_sensors_file():
    """Return the path of the bundled ``sensors.yaml`` (``share/accel_selfcal/config``).

    Looked for where :func:`accel_selfcal.resources.share_candidates` says the package's
    data is (ament index, install prefixes, the clone); the first that has it wins.
    """
    from accel_selfcal.resources import share_candidates
    for root in share_candidates():
        path = root / 'config' / _FILE_NAME
        if path.is_file():
            return path
    return pathlib.Path(__file__).resolve().parents[1] / 'config' / _FILE_NAME


def load_profiles(user_file=None):
    """Return ``{name: SensorProfile}``: the bundled profiles, then those of ``user_file``.

    Raises
    ------
    ProfileError
        When a file is missing, not YAML, or a profile in it is malformed (names it).
    """
    profiles = _read_file(bundled_sensors_file())
    if user_file:
        profiles.update(_read_file(pathlib.Path(os.path.expanduser(str(user_file)))))
    return profiles


def get_profile(name='', units='counts', user_file=None):
    """Return the profile ``name`` in ``units`` (empty name: :data:`DEFAULT_PROFILE`).

    Raises
    ------
    ProfileError
        Unknown unit or profile, or a profile that cannot serve ``units``.
    """
    if units not in INPUT_UNITS:
        raise ProfileError(f'input_units must be one of {", ".join(INPUT_UNITS)}, '
                           f'got {units!r}')
    profiles = load_profiles(user_file)
    name = name or DEFAULT_PROFILE[units]
    if name not in profiles:
        raise ProfileError(f'no sensor profile {name!r}; known: {", ".join(sorted(profiles))}')
    return profiles[name].in_units(units)


def _read_file(path):
    import yaml
    try:
        text = pathlib.Path(path).read_text()
    except OSError as exc:
        raise ProfileError(f'cannot read sensors file {path}: {exc.strerror or exc}') from None
    try:   # libyaml's safe loader where PyYAML has it: 40 ms a read in pure Python
        data = yaml.load(text, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))
    except yaml.YAMLError as exc:
        raise ProfileError(f'sensors file {path} is not valid YAML: '
                           f'{str(exc).splitlines()[0]}') from None
    if not isinstance(data, dict) or not isinstance(data.get('profiles'), dict):
        raise ProfileError(f'sensors file {path} must have a "profiles:" mapping')
    return {str(name): parse_profile(str(name), entry, path)
            for name, entry in data['profiles'].items()}


def parse_profile(name, entry, where='profile'):
    """Return the SensorProfile of one ``profiles:`` entry (ProfileError when malformed)."""
    if not isinstance(entry, dict):
        raise ProfileError(f'{where}: profile {name!r} must be a mapping')
    missing = [key for key in _REQUIRED if key not in entry]
    if missing:
        raise ProfileError(f'{where}: profile {name!r} lacks {", ".join(missing)}')
    units = entry['units']
    if units not in INPUT_UNITS:
        raise ProfileError(f'{where}: profile {name!r}: units must be one of '
                           f'{", ".join(INPUT_UNITS)}, got {units!r}')
    try:
        prior = _prior(entry['prior'], units)
        lo, hi = float(entry['input_min']), float(entry['input_max'])
        noise = float(entry.get('noise_g', 0.0))
        rate = float(entry.get('rate_hz', 20.0))
    except (TypeError, ValueError) as exc:
        raise ProfileError(f'{where}: profile {name!r}: {exc}') from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ProfileError(f'{where}: profile {name!r}: need input_min < input_max, '
                           f'got {lo}, {hi}')
    if not isinstance(entry['integer_input'], bool):
        raise ProfileError(f'{where}: profile {name!r}: integer_input must be true or false')
    if not (np.isfinite(rate) and rate > 0 and np.isfinite(noise) and noise >= 0):
        raise ProfileError(f'{where}: profile {name!r}: need rate_hz > 0 and noise_g >= 0')
    return SensorProfile(
        name=name, units=units, prior=prior,
        offset_std_g=_spread(entry['offset_std_g'], 'offset_std_g', name),
        gain_std=_spread(entry['gain_std'], 'gain_std', name),
        input_min=lo, input_max=hi, integer_input=entry['integer_input'], noise_g=noise,
        rate_hz=rate, description=' '.join(str(entry.get('description', '')).split()),
        source=' '.join(str(entry.get('source', '')).split()))


def _vec3(value, what):
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f'{what} must be one finite number or three, got {value!r}')
    return arr


def _spread(value, what, name):
    if value == 'source':
        return None   # the spread the prior's source gives (core/priors.py)
    try:
        arr = _vec3(value, what)
    except (TypeError, ValueError) as exc:
        raise ProfileError(f'profile {name!r}: {exc}') from None
    if not np.all(arr > 0):
        raise ProfileError(f'profile {name!r}: {what} must be > 0, got {arr.tolist()}')
    return tuple(float(v) for v in arr)


def _prior(spec, units):
    if not isinstance(spec, dict):
        raise ValueError('prior must be a mapping (offset and sensitivity, or datasheet)')
    if 'datasheet' in spec:
        if spec['datasheet'] != 'mma7260q' or units != 'counts':
            raise ValueError("the only datasheet prior is 'mma7260q', in counts")
        sens = nominal_counts_per_g(float(spec.get('g_range', 4.0)))
        return CalibrationMap(np.full(3, NOMINAL_ZERO_COUNTS), np.full(3, sens),
                              method='nominal')
    return CalibrationMap(_vec3(spec['offset'], 'prior offset'),
                          _vec3(spec['sensitivity'], 'prior sensitivity'), method='profile')
