"""Priors of the gravity estimator: a mean map, a standard deviation per parameter, a source.

The MMA7260Q datasheet numbers live here and nowhere else. A datasheet min/max is read
as **2 sigma** of a Gaussian (not 3): the datasheet gives no distribution, and the wider
reading is the safe one (a prior that is too narrow pulls a thinly observed parameter to a
wrong value, as the old 0.1 g guard did; one that is too wide only costs a little
shrinkage). Every number's source is in docs/gravity.md, section "Priors".
"""
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, FloatArray
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.units import ADC_VOLTS_PER_COUNT, G_RANGES, nominal_counts_per_g

#: How many sigma a datasheet min/max is taken to be (see the module docstring).
DATASHEET_SIGMAS = 2.0
#: MMA7260Q zero-g level at 3.3 V: min / typ / max, volts (datasheet table 2).
ZERO_G_VOLTS = (1.485, 1.65, 1.815)
#: MMA7260Q sensitivity per g-range: min / typ / max, V/g (datasheet table 2).
SENSITIVITY_VOLTS = {1.5: (0.740, 0.800, 0.860), 2.0: (0.555, 0.600, 0.645),
                     4.0: (0.276, 0.300, 0.324), 6.0: (0.185, 0.200, 0.215)}
#: MMA7260Q typical temperature coefficients (datasheet table 2): zero-g g/degC and
#: sensitivity 1/degC.
ZERO_G_TC_G = 0.002
SENSITIVITY_TC = 0.0003
#: Temperature difference (2 sigma, degC) between a factory calibration and its use.
FACTORY_DELTA_T_C = 10.0
#: Error of the ZSTAR factory procedure itself (2 sigma): offset g, gain relative. The
#: DRM078 manual does not state one; these are the simulator's (docs/simulator.md).
FACTORY_PROCEDURE = (0.02, 0.01)


@dataclass(frozen=True, eq=False)
class Prior:
    """A Gaussian prior over the 6 parameters of a :class:`CalibrationMap`.

    Attributes
    ----------
    mean : CalibrationMap
        The prior's centre.
    offset_std_g : ndarray (3,)
        Standard deviation of each offset, in g.
    gain_std : ndarray (3,)
        Standard deviation of each sensitivity, relative.
    source : str
        Where the numbers come from (``datasheet``, ``factory``, ``saved``, ``config``...).
    """

    mean: CalibrationMap
    offset_std_g: FloatArray
    gain_std: FloatArray
    source: str = 'datasheet'

    def __post_init__(self) -> None:
        """Validate: three positive finite values each."""
        if not isinstance(self.mean, CalibrationMap):
            raise ValueError('Prior.mean must be a CalibrationMap')
        for name in ('offset_std_g', 'gain_std'):
            arr = np.broadcast_to(np.asarray(getattr(self, name), dtype=float),
                                  (3,)).copy()
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ValueError(f'{name} must be 3 positive finite values, got {arr}')
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def theta(self) -> FloatArray:
        """Return the prior mean as ``[offset x3, sensitivity x3]`` (raw units)."""
        return np.concatenate([self.mean.offset, self.mean.sensitivity])

    @property
    def std(self) -> FloatArray:
        """Return the prior std of ``theta`` in raw units (counts, counts per g)."""
        scale = np.abs(self.mean.sensitivity)
        return np.concatenate([self.offset_std_g * scale, self.gain_std * scale])

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict."""
        return {'mean': self.mean.to_dict(), 'offset_std_g': self.offset_std_g.tolist(),
                'gain_std': self.gain_std.tolist(), 'source': self.source}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> 'Prior':
        """Inverse of :meth:`to_dict` (ValueError when malformed)."""
        try:
            return cls(CalibrationMap.from_dict(data['mean']), data['offset_std_g'],
                       data['gain_std'], str(data.get('source', 'unknown')))
        except (KeyError, TypeError) as exc:
            raise ValueError(f'not a prior: {exc}') from None

    def with_std(self, offset_std_g: Optional[ArrayLike] = None,
                 gain_std: Optional[ArrayLike] = None, source: Optional[str] = None) -> 'Prior':
        """Return a copy with some spreads replaced (None or empty keeps them)."""
        off = self.offset_std_g if offset_std_g is None or len(np.atleast_1d(
            offset_std_g)) == 0 else np.asarray(offset_std_g, dtype=float)
        gain = self.gain_std if gain_std is None or len(np.atleast_1d(gain_std)) == 0 \
            else np.asarray(gain_std, dtype=float)
        return Prior(self.mean, off, gain, source or self.source)


def datasheet_spread(g_range: float = 4.0) -> tuple[float, float]:
    """Return ``(offset std g, gain std)`` of the MMA7260Q datasheet at ``g_range``.

    The zero-g spread is the same in volts at every range (0.165 V half-width), so in
    8-bit counts it is 0.165 / 12.9 mV / 2 = 6.4 counts at 2 sigma; in g it is that over
    the range's counts per g.

    >>> [round(v, 3) for v in datasheet_spread(4.0)]
    [0.275, 0.04]
    """
    volts = SENSITIVITY_VOLTS[float(g_range)]
    zero_half = (ZERO_G_VOLTS[2] - ZERO_G_VOLTS[0]) / 2.0
    offset_g = zero_half / volts[1] / DATASHEET_SIGMAS
    gain = (volts[2] - volts[0]) / 2.0 / volts[1] / DATASHEET_SIGMAS
    return offset_g, gain


def datasheet_prior(g_range: float = 4.0, mean: Optional[CalibrationMap] = None) -> 'Prior':
    """Return the datasheet prior: the nominal map (or ``mean``) with the datasheet spread."""
    off, gain = datasheet_spread(g_range)
    mean = CalibrationMap.nominal(g_range) if mean is None else mean
    return Prior(mean, np.full(3, off), np.full(3, gain), 'datasheet')


def factory_spread(sensitivity: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Return ``(offset std g, gain std)`` per axis of a ZSTAR factory ``K`` answer.

    In quadrature: the integer storage of the zero count (uniform +-0.5 count) and of the
    1 g count (the gain is their difference: two roundings), the procedure's own error
    (:data:`FACTORY_PROCEDURE`, 2 sigma) and the datasheet's typical temperature
    coefficients over :data:`FACTORY_DELTA_T_C` (2 sigma) between calibration and use.
    """
    sens = np.abs(np.asarray(sensitivity, dtype=float))
    quant = np.sqrt(1.0 / 12.0) / sens
    off = np.sqrt(quant ** 2 + (FACTORY_PROCEDURE[0] / 2) ** 2
                  + (ZERO_G_TC_G * FACTORY_DELTA_T_C / 2) ** 2)
    gain = np.sqrt(2.0 * quant ** 2 + (FACTORY_PROCEDURE[1] / 2) ** 2
                   + (SENSITIVITY_TC * FACTORY_DELTA_T_C / 2) ** 2)
    return off, gain


def _counts_like(sensitivity):
    """Return whether ``sensitivity`` is within 25 % of a MMA7260Q 8-bit nominal."""
    mean = float(np.mean(np.abs(sensitivity)))
    return any(abs(mean / nominal_counts_per_g(G_RANGES[c][0]) - 1.0) < 0.25 for c in G_RANGES)


def guess_g_range(sensitivity: ArrayLike) -> float:
    """Return the g-range whose nominal counts per g is nearest the mean ``sensitivity``."""
    mean = float(np.mean(np.abs(sensitivity)))
    ranges = [G_RANGES[c][0] for c in sorted(G_RANGES)]
    return min(ranges, key=lambda r: abs(np.log(mean / nominal_counts_per_g(r))))


def prior_for(cal: CalibrationMap, offset_std_g: Optional[ArrayLike] = None,
              gain_std: Optional[ArrayLike] = None, source: Optional[str] = None) -> 'Prior':
    """Return the honest prior of a map, by where it came from (``cal.method``).

    ``factory`` (in 8-bit counts) gets :func:`factory_spread`; ``gravity`` (a saved
    calibration) the
    posterior std it carries in ``info``; anything else (``nominal``, ``params``, a
    factory map of input not in counts...) the datasheet spread at the nearest g-range, in
    g (for input in g or m/s^2: the datasheet spread at 4 g). Explicit
    ``offset_std_g`` / ``gain_std`` (3 values, or one for all axes) replace the spreads,
    and then ``source`` says where they came from (default ``config``).
    """
    if isinstance(cal, Prior):
        prior = cal
    else:
        method = cal.method
        counts_like = _counts_like(cal.sensitivity)
        if method == 'factory' and counts_like:
            off, gain = factory_spread(cal.sensitivity)
            prior = Prior(cal, off, gain, 'factory K answer')
        elif method == 'gravity' and 'offset_sd_g' in cal.info:
            off = np.maximum(np.asarray(cal.info['offset_sd_g'], dtype=float), 1e-4)
            gain = np.maximum(np.asarray(cal.info['gain_sd'], dtype=float), 1e-5)
            # a saved calibration ages: never tighter than the temperature part alone
            off = np.sqrt(off ** 2 + (ZERO_G_TC_G * FACTORY_DELTA_T_C / 2) ** 2)
            gain = np.sqrt(gain ** 2 + (SENSITIVITY_TC * FACTORY_DELTA_T_C / 2) ** 2)
            prior = Prior(cal, off, gain, 'saved calibration')
        else:
            # input not in ZSTAR counts (g, m/s^2): the datasheet spread in g at 4 g
            g_range = guess_g_range(cal.sensitivity) if counts_like else 4.0
            sheet_off, sheet_gain = datasheet_spread(g_range)
            prior = Prior(cal, np.full(3, sheet_off), np.full(3, sheet_gain),
                          f'MMA7260Q datasheet at {g_range:g} g')
    if offset_std_g is not None or gain_std is not None:
        given = [v is not None and len(np.atleast_1d(v)) > 0
                 for v in (offset_std_g, gain_std)]
        if any(given):
            prior = prior.with_std(offset_std_g, gain_std, source or 'config')
    elif source:
        prior = Prior(prior.mean, prior.offset_std_g, prior.gain_std, source)
    return prior


def volts_to_counts(volts: float) -> float:
    """Return a voltage as 8-bit counts of the ZSTAR ADC (3.3 V over 256 counts)."""
    return float(volts) / ADC_VOLTS_PER_COUNT
