"""The MMA7260Q at 4 g read by the ZSTAR's 8-bit ADC: errors, temperature, quantisation.

``raw = clip(round(offset(T) + sensitivity(T) * (C @ truth) + noise), 0, 255)`` per axis,
with ``offset(T) = offset_ref + offset_tc * (T - t_ref)`` (counts) and
``sensitivity(T) = sensitivity_ref * (1 + sensitivity_tc * (T - t_ref))`` (counts per g).
``C`` has a unit diagonal (the gain lives in ``sensitivity``) and small cross-axis terms.
The ranges are in :func:`draw_sensor` and docs/simulator.md.

:func:`draw_generic_sensor` draws the other kind: a consumer MEMS accelerometer whose
driver already scales to m/s^2 (the ``generic_mems`` profile of config/sensors.yaml:
16-bit at +-16 g, offset and gain errors of the MPU-6050 data sheet's size), read the
same way with ``units='m/s^2'``: float output quantised to one LSB, no 0..255 clip.
"""
from dataclasses import dataclass

import numpy as np

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.units import (ADC_COUNTS, NOMINAL_ZERO_COUNTS, nominal_counts_per_g,
                                      STANDARD_GRAVITY)
from accel_selfcal.sim.body import random_rotation, transform

#: Temperature (degC) at which the true calibration (``Recording.true_calibration``) holds.
T_REF_DEGC = 25.0

_FIELDS_3 = ('offset_counts', 'sensitivity', 'noise_g', 'offset_tc_g_per_degc',
             'sensitivity_tc_per_degc', 'factory_zero', 'factory_one_g')


@dataclass(frozen=True)
class SensorParams:
    """One simulated sensor: everything the seed picks.

    Attributes
    ----------
    offset_counts : ndarray (3,)
        Count that reads 0 g at ``t_ref_degc`` (nominal 128).
    sensitivity : ndarray (3,)
        Counts per g at ``t_ref_degc`` (nominal 23.27 at 4 g).
    cross_axis : ndarray (3, 3)
        ``C``, unit diagonal, off-diagonal cross-axis sensitivity (fractions).
    mounting : ndarray (3, 3)
        Rotation from the wearer's body axes to the sensor's axes (worn scenarios).
    noise_g : ndarray (3,)
        White noise rms before quantisation, in g.
    offset_tc_g_per_degc : ndarray (3,)
        Zero-offset drift, g per degC.
    sensitivity_tc_per_degc : ndarray (3,)
        Relative sensitivity drift per degC.
    factory_zero, factory_one_g : ndarray (3,) of int
        What the flash reports for ``K``: counts at 0 g and at 1 g.
    factory_temp_degc : float
        Temperature the factory calibration was made at.
    t_ref_degc : float
        Reference temperature of ``offset_counts`` and ``sensitivity``.
    g_range : float
        The selected range in g.
    units : {'counts', 'm/s^2'}
        What the sensor outputs: 8-bit counts (the ZSTAR) or m/s^2 (a driver's SI output;
        then ``offset_counts`` is in m/s^2 and ``sensitivity`` in m/s^2 per g).
    lsb : float
        Output quantum in output units (1 count; for m/s^2 the driver's LSB).
    """

    offset_counts: np.ndarray
    sensitivity: np.ndarray
    cross_axis: np.ndarray
    mounting: np.ndarray
    noise_g: np.ndarray
    offset_tc_g_per_degc: np.ndarray
    sensitivity_tc_per_degc: np.ndarray
    factory_zero: np.ndarray
    factory_one_g: np.ndarray
    factory_temp_degc: float
    t_ref_degc: float = T_REF_DEGC
    g_range: float = 4.0
    units: str = 'counts'
    lsb: float = 1.0

    def offset_at(self, temp_c):
        """Return the zero offset in counts at each temperature: shape (N, 3)."""
        dt = np.asarray(temp_c, dtype=float).reshape(-1, 1) - self.t_ref_degc
        return self.offset_counts + dt * (self.offset_tc_g_per_degc * self.sensitivity)

    def sensitivity_at(self, temp_c):
        """Return the sensitivity in counts per g at each temperature: shape (N, 3)."""
        dt = np.asarray(temp_c, dtype=float).reshape(-1, 1) - self.t_ref_degc
        return self.sensitivity * (1.0 + dt * self.sensitivity_tc_per_degc)

    def to_dict(self):
        """Return a JSON-ready dict (inverse: :meth:`from_dict`)."""
        out = {name: [float(v) for v in getattr(self, name)] for name in _FIELDS_3}
        cast = int if self.units == 'counts' else float
        out['factory_zero'] = [cast(v) for v in self.factory_zero]
        out['factory_one_g'] = [cast(v) for v in self.factory_one_g]
        out['cross_axis'] = [[float(v) for v in row] for row in self.cross_axis]
        out['mounting'] = [[float(v) for v in row] for row in self.mounting]
        out['factory_temp_degc'] = float(self.factory_temp_degc)
        out['t_ref_degc'] = float(self.t_ref_degc)
        out['g_range'] = float(self.g_range)
        out['units'] = self.units
        out['lsb'] = float(self.lsb)
        return out

    @classmethod
    def from_dict(cls, data):
        """Rebuild from :meth:`to_dict`; raises ValueError on a malformed dict."""
        try:
            kw = {name: np.asarray(data[name], dtype=float).reshape(3) for name in _FIELDS_3}
            kw['units'] = str(data.get('units', 'counts'))
            kw['lsb'] = float(data.get('lsb', 1.0))
            if kw['units'] == 'counts':
                kw['factory_zero'] = kw['factory_zero'].astype(int)
                kw['factory_one_g'] = kw['factory_one_g'].astype(int)
            kw['cross_axis'] = np.asarray(data['cross_axis'], dtype=float).reshape(3, 3)
            kw['mounting'] = np.asarray(data['mounting'], dtype=float).reshape(3, 3)
            kw['factory_temp_degc'] = float(data['factory_temp_degc'])
            kw['t_ref_degc'] = float(data.get('t_ref_degc', T_REF_DEGC))
            kw['g_range'] = float(data.get('g_range', 4.0))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f'not simulated sensor parameters: {exc}') from None
        return cls(**kw)

    def true_calibration(self):
        """Return the true per-axis map at the reference temperature (method ``truth``).

        Cross-axis terms are left out (the map is per-axis, as every method's result);
        they are in ``info['cross_axis']``.
        """
        return CalibrationMap(self.offset_counts, self.sensitivity, method='truth',
                              info={'t_ref_degc': self.t_ref_degc,
                                    'cross_axis': self.cross_axis.tolist()})

    def factory_calibration(self):
        """Return the calibration the device's flash reports for ``K`` (method ``factory``)."""
        cal = CalibrationMap.from_factory(self.factory_zero, self.factory_one_g)
        if self.units != 'counts':  # the driver's own scaling: the nominal, no flash
            cal = cal.replace(method='nominal')
        return cal.replace(info={'factory_temp_degc': self.factory_temp_degc})


def draw_sensor(seed, g_range=4.0):
    """Return the sensor that ``seed`` picks (its own random stream ``[seed, 0]``).

    Ranges: zero offset 128 counts +- U(0.3 g); sensitivity nominal * (1 + U(+-8 %));
    cross-axis terms N(0, 1.2 %) clipped to +-2.5 %; mounting rotation U(2, 5) deg about
    a random axis; noise U(2, 5) mg rms; offset drift N(0, 2.5) mg/degC clipped to
    +-5; sensitivity drift N(0, 0.02) %/degC; factory calibration made at U(18, 32) degC
    with +-0.02 g offset and +-1 % gain errors, stored as integer counts.
    """
    rng = np.random.default_rng([_seed_int(seed), 0])
    nominal = nominal_counts_per_g(g_range)
    sens = nominal * (1.0 + rng.uniform(-0.08, 0.08, 3))
    offset = NOMINAL_ZERO_COUNTS + rng.uniform(-0.3, 0.3, 3) * nominal
    cross = np.eye(3) + np.clip(rng.normal(0.0, 0.012, (3, 3)), -0.025, 0.025) * (1 - np.eye(3))
    mounting = random_rotation(rng, 2.0, 5.0)
    noise = rng.uniform(0.002, 0.005, 3)
    off_tc = np.clip(rng.normal(0.0, 0.0025, 3), -0.005, 0.005)
    sens_tc = rng.normal(0.0, 0.0002, 3)
    fac_temp = float(rng.uniform(18.0, 32.0))
    params = SensorParams(offset, sens, cross, mounting, noise, off_tc, sens_tc,
                          np.zeros(3, int), np.zeros(3, int), fac_temp)
    zero_true = params.offset_at([fac_temp])[0]
    sens_true = params.sensitivity_at([fac_temp])[0]
    zero = zero_true + rng.uniform(-0.02, 0.02, 3) * sens_true
    one = zero + sens_true * (1.0 + rng.uniform(-0.01, 0.01, 3))
    fac_zero = np.clip(np.round(zero), 0, ADC_COUNTS - 1).astype(int)
    fac_one = np.clip(np.round(one), 0, ADC_COUNTS - 1).astype(int)
    return SensorParams(offset, sens, cross, mounting, noise, off_tc, sens_tc,
                        fac_zero, fac_one, fac_temp, g_range=float(g_range))


#: Full scale and resolution of the simulated generic SI sensor (16-bit at +-16 g).
GENERIC_FULL_SCALE_G = 16.0
GENERIC_LSB = 2 * GENERIC_FULL_SCALE_G * STANDARD_GRAVITY / 65536


def draw_generic_sensor(seed):
    """Return a consumer MEMS sensor already scaled to m/s^2 that ``seed`` picks.

    Its own random stream ``[seed, 2]``. Ranges (``generic_mems`` in config/sensors.yaml,
    the MPU-6050 data sheet's tolerances as one standard deviation): zero offset
    N(0, 50 / 50 / 80 mg); sensitivity 9.80665 m/s^2 per g * (1 + N(0, 3 %)) clipped to
    +-9 %; cross-axis N(0, 1 %) clipped to +-2 %; mounting U(2, 5) deg; noise U(2, 4) mg
    rms; offset drift N(0, 0.5) mg/degC; sensitivity drift N(0, 0.02) %/degC. The
    "factory" calibration is the driver's nominal scaling (offset 0, 9.80665 per g).
    """
    rng = np.random.default_rng([_seed_int(seed), 2])
    unit = STANDARD_GRAVITY
    offset = rng.normal(0.0, 1.0, 3) * np.array([0.05, 0.05, 0.08]) * unit
    sens = unit * (1.0 + np.clip(rng.normal(0.0, 0.03, 3), -0.09, 0.09))
    cross = np.eye(3) + np.clip(rng.normal(0.0, 0.01, (3, 3)), -0.02, 0.02) * (1 - np.eye(3))
    mounting = random_rotation(rng, 2.0, 5.0)
    noise = rng.uniform(0.002, 0.004, 3)
    off_tc = rng.normal(0.0, 0.0005, 3)
    sens_tc = rng.normal(0.0, 0.0002, 3)
    return SensorParams(offset, sens, cross, mounting, noise, off_tc, sens_tc,
                        np.zeros(3), np.full(3, unit), 25.0, g_range=GENERIC_FULL_SCALE_G,
                        units='m/s^2', lsb=GENERIC_LSB)


def measure(params, truth_g, temp_c, rng):
    """Return what the sensor reads for ``truth_g`` (N, 3) in g.

    8-bit counts (N, 3) uint8 for the ZSTAR; float64 m/s^2 quantised to ``params.lsb``
    and clipped to the full scale for a generic SI sensor.

    ``temp_c`` is the temperature per sample (N,) or a scalar; ``rng`` draws the noise.
    """
    truth = np.asarray(truth_g, dtype=float)
    if truth.ndim != 2 or truth.shape[1] != 3:
        raise ValueError(f'truth_g must have shape (N, 3), got {truth.shape}')
    if not np.all(np.isfinite(truth)):
        raise ValueError('truth_g must be finite')
    temp = np.broadcast_to(np.asarray(temp_c, dtype=float), (truth.shape[0],))
    if not np.all(np.isfinite(temp)):
        raise ValueError('temp_c must be finite')
    mixed = transform(truth, params.cross_axis)
    sens = params.sensitivity_at(temp)
    counts = params.offset_at(temp) + sens * mixed
    counts += rng.standard_normal(truth.shape) * (params.noise_g * sens)
    if params.units != 'counts':
        full = params.g_range * STANDARD_GRAVITY
        out = np.round(counts / params.lsb) * params.lsb
        return np.clip(out, -full, full - params.lsb)
    np.round(counts, out=counts)
    np.clip(counts, 0, ADC_COUNTS - 1, out=counts)
    return counts.astype(np.uint8)


def _seed_int(seed):
    try:
        value = int(seed)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f'seed must be a non-negative integer, not {seed!r}') from None
    if value < 0 or value != seed:
        raise ValueError(f'seed must be a non-negative integer, not {seed!r}')
    return value
