"""A calibration as a per-axis affine map: the one form every method is expressed in.

``calibrated_g = (raw - offset) / sensitivity`` per axis, where ``offset`` is the input
value that reads 0 g and ``sensitivity`` the input units per g (interfaces.md). A fuller
model may ride beside it: ``matrix`` (3x3) is applied after the per-axis map,
``calibrated_g = matrix @ ((raw - offset) / sensitivity)``.
"""
from dataclasses import dataclass, field
import math
from typing import Any, Optional

import numpy as np

from accel_selfcal.core import kernels
from accel_selfcal.core.arrays import ArrayLike, FloatArray
from accel_selfcal.core.units import nominal_counts_per_g, NOMINAL_ZERO_COUNTS

_AXES = 3
_EYE = np.eye(3)


def _vec3(values, name):
    # a copy: the map is frozen, so it must not share memory with the caller's array
    arr = np.array(values, dtype=float).reshape(-1)
    if arr.shape != (_AXES,):
        raise ValueError(f'{name} must have 3 values, got {arr.size}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} must be finite, got {arr.tolist()}')
    return arr


@dataclass(frozen=True, eq=False)
class CalibrationMap:
    """Per-axis affine calibration: ``g = (raw - offset) / sensitivity``.

    Parameters
    ----------
    offset : array_like, shape (3,)
        Input value (counts, or whatever the input unit is) that reads 0 g, per axis.
    sensitivity : array_like, shape (3,)
        Input units per g, per axis; must be non-zero.
    method : str
        Which method produced it (``gietzelt2008``, ``gravity``, ``rotational``,
        ``factory``, ``nominal``, ``prior``...).
    matrix : array_like, shape (3, 3), optional
        A fuller model applied after the per-axis map (cross-axis terms).
    identified : tuple of 3 bool, optional
        Which axes the data identified (gravity method); None when not applicable.
    info : dict
        Free-form facts about the fit (counts of windows, source of the prior...).

    Examples
    --------
    >>> cal = CalibrationMap([128, 128, 128], [23.0, 23.0, 23.0])
    >>> cal.apply([[151.0, 128.0, 105.0]]).tolist()
    [[1.0, 0.0, -1.0]]
    """

    offset: FloatArray
    sensitivity: FloatArray
    method: str = 'unknown'
    matrix: Optional[FloatArray] = None
    identified: Optional[tuple[bool, ...]] = None
    info: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        """Validate and freeze the arrays."""
        offset = _vec3(self.offset, 'offset')
        sens = _vec3(self.sensitivity, 'sensitivity')
        if np.any(sens == 0.0):
            raise ValueError(f'sensitivity must be non-zero, got {sens.tolist()}')
        offset.setflags(write=False)
        sens.setflags(write=False)
        object.__setattr__(self, 'offset', offset)
        object.__setattr__(self, 'sensitivity', sens)
        if self.matrix is not None:
            mat = np.array(self.matrix, dtype=float)   # a copy, frozen below
            if mat.shape != (3, 3) or not np.all(np.isfinite(mat)):
                raise ValueError('matrix must be a finite 3x3 array')
            mat.setflags(write=False)
            object.__setattr__(self, 'matrix', mat)
        if self.identified is not None:
            object.__setattr__(self, 'identified', tuple(bool(v) for v in self.identified))

    def __eq__(self, other: object) -> bool:
        """Compare maps by value (arrays element-wise; ``info`` is not compared)."""
        if not isinstance(other, CalibrationMap):
            return NotImplemented
        return (self.method == other.method and self.identified == other.identified
                and np.array_equal(self.offset, other.offset)
                and np.array_equal(self.sensitivity, other.sensitivity)
                and (self.matrix is None) == (other.matrix is None)
                and (self.matrix is None or other.matrix is None
                     or np.array_equal(self.matrix, other.matrix)))

    __hash__ = None  # type: ignore[assignment]

    # -- construction -------------------------------------------------------------
    @classmethod
    def identity(cls) -> 'CalibrationMap':
        """Return the map that leaves data unchanged (input already in g)."""
        return cls(np.zeros(3), np.ones(3), method='identity')

    @classmethod
    def nominal(cls, g_range: float = 4.0) -> 'CalibrationMap':
        """Return the MMA7260Q datasheet nominal for 8-bit counts at ``g_range``."""
        return cls(np.full(3, NOMINAL_ZERO_COUNTS), np.full(3, nominal_counts_per_g(g_range)),
                   method='nominal')

    @classmethod
    def from_factory(cls, zero_counts: ArrayLike, one_g_counts: ArrayLike) -> 'CalibrationMap':
        """Return the map of a ZSTAR ``K`` answer: counts at 0 g and at 1 g per axis."""
        zero = _vec3(zero_counts, 'zero_counts')
        one = _vec3(one_g_counts, 'one_g_counts')
        return cls(zero, one - zero, method='factory')

    @classmethod
    def from_paper(cls, means: ArrayLike, half_length: float, rel_offset: ArrayLike,
                   method: str = 'gietzelt2008', **kw: Any) -> 'CalibrationMap':
        """Express the paper's ``a''' = (a - m) / (2 L) + off`` as an affine map.

        ``offset = m - 2 L off`` and ``sensitivity = 2 L`` on every axis.
        """
        means = _vec3(means, 'means')
        rel = _vec3(rel_offset, 'rel_offset')
        two_l = 2.0 * float(half_length)
        return cls(means - two_l * rel, np.full(3, two_l), method=method, **kw)

    # -- use ------------------------------------------------------------------------
    def apply(self, raw: ArrayLike, out: Optional[FloatArray] = None) -> FloatArray:
        """Map raw input (shape (3,) or (N, 3)) to g; returns float64 of the same shape.

        ``out`` (float64, ``raw``'s shape; ``raw`` itself for float64 input) receives the
        result. A long (N, 3) input is mapped in one compiled pass where numba is installed
        (:mod:`accel_selfcal.core.kernels`), bit-identical to the numpy form below.
        """
        arr = np.asarray(raw)
        if (arr.ndim == 2 and arr.shape[0] >= kernels.MIN_APPLY_SAMPLES and arr.shape[1] == 3
                and kernels.supports(arr.dtype)
                and (compiled := kernels.apply_kernel()) is not None):
            if out is None:
                out = np.empty(arr.shape)
            elif out.shape != arr.shape or out.dtype != np.float64:
                raise ValueError(f'out must be float64 of shape {arr.shape}')
            has_matrix = self.matrix is not None
            compiled(arr, self.offset, self.sensitivity,
                     self.matrix if has_matrix else _EYE, has_matrix, out)
            return out
        res = np.subtract(arr, self.offset, dtype=float)
        res /= self.sensitivity
        if self.matrix is not None:
            res = _matvec(self.matrix, res)
        if out is not None:
            out[...] = res
            return out
        return res

    def inverse(self, g: ArrayLike) -> FloatArray:
        """Map acceleration in g back to input units (the inverse of :meth:`apply`)."""
        g = np.asarray(g, dtype=float)
        if self.matrix is not None:
            g = _matvec(np.linalg.inv(self.matrix), g)
        return np.asarray(g) * self.sensitivity + self.offset

    def replace(self, **changes: Any) -> 'CalibrationMap':
        """Return a copy with some fields changed."""
        fields: dict[str, Any] = dict(offset=self.offset, sensitivity=self.sensitivity,
                                      method=self.method, matrix=self.matrix,
                                      identified=self.identified, info=dict(self.info))
        fields.update(changes)
        return CalibrationMap(**fields)

    # -- persistence ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict (the ``calibrate --json`` keys)."""
        out = {'method': self.method,
               'offset': [float(v) for v in self.offset],
               'sensitivity': [float(v) for v in self.sensitivity]}
        if self.matrix is not None:
            out['matrix'] = [[float(v) for v in row] for row in self.matrix]
        if self.identified is not None:
            out['identified'] = list(self.identified)
        if self.info:
            out['info'] = _jsonable(self.info)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> 'CalibrationMap':
        """Inverse of :meth:`to_dict`; raises ValueError on a malformed dict."""
        try:
            return cls(offset=data['offset'], sensitivity=data['sensitivity'],
                       method=str(data.get('method', 'unknown')),
                       matrix=data.get('matrix'), identified=data.get('identified'),
                       info=dict(data.get('info', {})))
        except (KeyError, TypeError) as exc:
            raise ValueError(f'not a calibration map: {exc}') from None

    def to_params_yaml(self, node_pattern: str = '/**',
                       input_units: Optional[str] = None) -> str:
        """Return a ROS 2 params file giving this map as the calibrator's prior.

        ``input_units`` (the unit the map was fitted in: counts, g or m/s^2) is written
        too when given, so the calibrator reads its input in the unit of the prior; so are
        the model (``prior_method``) and, for a fit with a posterior (gravity), its
        standard deviations (``prior_offset_sd``, ``prior_sensitivity_sd``, input units),
        which the calibrator starts its learners from.
        """
        def fmt(values):
            return '[' + ', '.join(repr(float(v)) for v in values) + ']'
        unit = '' if input_units is None else f"    input_units: '{input_units}'\n"
        info = self.info or {}
        sd = ''
        if 'offset_sd_counts' in info:   # the posterior sd of a fit (gravity), input units
            sd = (f"    prior_offset_sd: {fmt(info['offset_sd_counts'])}\n"
                  f"    prior_sensitivity_sd: {fmt(info['sensitivity_sd_counts'])}\n")
        note = ('' if self.matrix is None else
                '    # the fit also has a 3x3 matrix (calibrate --json "matrix"): the\n'
                '    # calibrator\'s prior is per axis, so it starts without it\n')
        return (f'{node_pattern}:\n'
                f'  ros__parameters:\n'
                f'{unit}'
                f"    prior_method: '{self.method}'\n"
                f'    prior_offset: {fmt(self.offset)}\n'
                f'    prior_sensitivity: {fmt(self.sensitivity)}\n'
                f'{sd}{note}')


def _matvec(matrix, rows):
    """Return ``rows @ matrix.T`` element-wise (a BLAS call is slower for (N, 3) x (3, 3))."""
    return (rows[..., 0, None] * matrix[:, 0] + rows[..., 1, None] * matrix[:, 1]
            + rows[..., 2, None] * matrix[:, 2])


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class ImplausibleCalibration(ValueError):
    """A finite calibration map that no real accelerometer could have."""


#: The one sanity rule's bounds (see :func:`check_plausible`).
MAX_GAIN_RATIO = 10.0
MAX_OFFSET_G = 6.0
MATRIX_SINGULAR_RANGE = (0.5, 2.0)


def check_plausible(cal: CalibrationMap, reference: CalibrationMap, what: str = 'calibration',
                    max_gain_ratio: float = MAX_GAIN_RATIO,
                    max_offset_g: float = MAX_OFFSET_G) -> CalibrationMap:
    """Return ``cal`` when it is a plausible calibration, else raise ImplausibleCalibration.

    The one sanity rule for every map, whatever its source (a factory answer, a state
    file, parameters, a learner): per axis, ``|sensitivity|`` within a factor
    ``max_gain_ratio`` of the reference's (the sensor's nominal, or the prior a learner
    started from), the offset within ``max_offset_g`` g (at the reference's sensitivity)
    of the reference's offset, and a ``matrix``, if any, with singular values in
    ``MATRIX_SINGULAR_RANGE``. A finite but absurd map (a sensitivity of 1e-300 turns
    counts into 1e301 g) fails it.

    Parameters
    ----------
    cal : CalibrationMap
        The map to check.
    reference : CalibrationMap
        What a real sensor of this kind reads (``CalibrationMap.nominal()`` for ZSTAR
        counts).
    what : str
        Named in the reason (``'accel/factory_calibration'``, ``'state file'``...).

    Raises
    ------
    ImplausibleCalibration
        With a reason naming the axis and the bound.

    Examples
    --------
    >>> ref = CalibrationMap.nominal()
    >>> check_plausible(CalibrationMap([128, 126, 131], [23, 22, 24]), ref).method
    'unknown'
    >>> try:
    ...     check_plausible(CalibrationMap([128] * 3, [1e-300] * 3), ref)
    ... except ImplausibleCalibration as exc:
    ...     print(exc)
    implausible calibration: x sensitivity 1e-300 is not within a factor 10 of 23.3 (the nominal)
    """
    for axis, name in enumerate('xyz'):
        sens = abs(float(cal.sensitivity[axis]))
        ref_sens = abs(float(reference.sensitivity[axis]))
        if not ref_sens / max_gain_ratio <= sens <= ref_sens * max_gain_ratio:
            raise ImplausibleCalibration(
                f'implausible {what}: {name} sensitivity {float(cal.sensitivity[axis]):.6g} '
                f'is not within a factor {max_gain_ratio:g} of {ref_sens:.3g} '
                f'(the {reference.method})')
        shift = abs(float(cal.offset[axis]) - float(reference.offset[axis]))
        if shift > max_offset_g * ref_sens:
            raise ImplausibleCalibration(
                f'implausible {what}: {name} offset {float(cal.offset[axis]):.6g} is more '
                f'than {max_offset_g:g} g from {float(reference.offset[axis]):.6g} '
                f'(the {reference.method})')
    if cal.matrix is not None:
        lo, hi = MATRIX_SINGULAR_RANGE
        singular = np.linalg.svd(cal.matrix, compute_uv=False)
        if not (lo <= singular.min() and singular.max() <= hi):
            raise ImplausibleCalibration(
                f'implausible {what}: matrix singular values {singular.round(4).tolist()} '
                f'outside [{lo:g}, {hi:g}]')
    return cal
