"""The sphere model of a bin: residuals, their Jacobian and the noise model.

``r_b = |x_b| - 1 + tr(P C P) / (2 |x_b|) - 2 x^T S x / |x_b|`` per direction bin, with
``x_b = (mean_b - offset) / sensitivity`` (docs/algorithm.md section 8, items 4-6).
"""
import math
from typing import Optional

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, FloatArray

#: Noise of one still window's norm, g (8-bit quantisation and sensor noise after the
#: robust mean of a window, measured on the simulator's still windows: about 3 mg).
WINDOW_NOISE_G = 0.004
#: Model error of one direction, g: what a per-axis map cannot fit (cross-axis terms,
#: temperature within the session). Windows in the same direction share it, so a bin's
#: information saturates at 1 / MODEL_NOISE_G**2 (chosen for calibrated coverage,
#: bench/bench_gravity.py).
MODEL_NOISE_G = 0.008
#: Prior std of each symmetric cross-axis term: the MMA7260Q datasheet's cross-axis
#: sensitivity of +-5 % as 2 sigma for each of E_ab, E_ba, halved in variance by the
#: symmetrisation (a nuisance: estimated, marginalised, not applied).
CROSS_AXIS_STD = 0.025 / math.sqrt(2.0)

_AXIS_NAMES = ('x', 'y', 'z')


#: Prior std of each axis's temperature slopes (van Hees et al. 2014's temperature term):
#: the offset's in g per degC and the sensitivity's, relative, per degC. Twice the MMA7260Q
#: datasheet's typical coefficients (zero-g 2 mg/degC, sensitivity 0.03 %/degC) as one
#: sigma: "typical" is no bound, and a prior too narrow pulls a slope the data do determine
#: (a recording over many degC) toward 0 with false confidence.
TEMP_OFFSET_STD_G = 0.004
TEMP_GAIN_STD = 0.0006

#: Own error of a temperature band's bin mean, g: a still sensor's 8-bit reading sits on
#: one count while the temperature slides its true value across it, so the band means of
#: one direction follow a staircase, +-1/2 count (43 mg at 4 g) about the truth: 1 count
#: / sqrt(12) = 12 mg, independent from band to band (measured: the simulator's drift
#: scenario at the true map shows this sawtooth). For a finer converter it is generous.
BAND_NOISE_G = 0.012

#: Indices of the parameter vector: offsets, sensitivities (raw units), the symmetric
#: cross-axis terms (S_xy, S_xz, S_yz), then with a temperature term the offsets' slopes
#: (raw units per degC) and the sensitivities' relative slopes (per degC).
OFFSETS, GAINS, CROSS = (0, 1, 2), (3, 4, 5), (6, 7, 8)
TEMP_OFFSETS, TEMP_GAINS = (9, 10, 11), (12, 13, 14)


_PAIR_A, _PAIR_B = [0, 0, 1], [1, 2, 2]


def _full(prior, temperature=False):
    """Return the prior mean and std of all parameters.

    9 values: 6 of the map and the 3 cross-axis terms; with ``temperature`` 15, the 6
    temperature slopes after them (mean 0; std :data:`TEMP_OFFSET_STD_G` in raw units,
    :data:`TEMP_GAIN_STD`).
    """
    mean = np.concatenate([prior.theta, np.zeros(3)])
    std = np.concatenate([prior.std, np.full(3, CROSS_AXIS_STD)])
    if not temperature:
        return mean, std
    sens = np.abs(prior.mean.sensitivity)
    return (np.concatenate([mean, np.zeros(6)]),
            np.concatenate([std, TEMP_OFFSET_STD_G * sens, np.full(3, TEMP_GAIN_STD)]))


def _residuals(theta, mean, cov, with_jacobian=True, dt=None):
    """Return sphere residuals (g) of the bins and their Jacobian (B, len(theta)).

    ``theta`` = offsets, sensitivities (raw units) and the symmetric cross-axis terms
    ``(S_xy, S_xz, S_yz)``: the norm of ``(I + E)^-1 x`` is ``|x| - x^T S x / |x|`` to
    first order in ``E``, with ``S = (E + E^T) / 2`` (the antisymmetric part is a
    rotation, invisible in norms). With 15 values and ``dt`` (each bin's temperature less
    the reference, degC) the map of bin ``b`` is ``offset + a dt_b`` and
    ``sensitivity (1 + c dt_b)`` (``a`` = theta[9:12], ``c`` = theta[12:15]).
    ``with_jacobian=False`` returns ``(residuals, None)`` (a line search's trial costs
    need no Jacobian).
    """
    offset, sens = theta[:3], theta[3:6]
    full = len(theta) >= 9   # 6 values: no cross-axis
    warm = len(theta) >= 15 and dt is not None
    if warm:
        dtc = np.asarray(dt, dtype=float)[:, None]
        factor = 1.0 + theta[12:15] * dtc
        sens_b = sens * factor
        x = (mean - offset - theta[9:12] * dtc) / sens_b
    else:
        x = (mean - offset) / sens
    norm = np.sqrt(np.einsum('bi,bi->b', x, x))
    norm = np.maximum(norm, 1e-9)
    u = x / norm[:, None]
    # second-order correction for the spread of directions inside a bin: the mean of
    # norm(x) over the bin is norm(mean x) + tr(P C P) / (2 norm), P = I - u u^T, with
    # C the bin's covariance in calibrated units (cov / (s s^T)): tr C - u^T C u
    inv = 1.0 / sens_b if warm else 1.0 / sens
    v = u * inv
    if warm:
        trace = np.einsum('bi,bi->b', np.diagonal(cov, axis1=1, axis2=2), inv * inv)
    else:
        trace = np.diagonal(cov, axis1=1, axis2=2) @ (inv * inv)
    # v^T C v per bin (a batched matrix product: the refits' hot spot, cheaper than a
    # three-operand einsum); the pairs x_a x_b of the cross-axis terms by fancy index
    radial = np.einsum('bi,bi->b', v, np.matmul(cov, v[:, :, None])[:, :, 0])
    pairs = x[:, _PAIR_A] * x[:, _PAIR_B]
    resid = norm - 1.0 + 0.5 * (trace - radial) / norm
    if full:
        resid -= 2.0 * (pairs @ theta[6:9]) / norm
    if not with_jacobian:
        return resid, None
    jac = np.zeros((mean.shape[0], len(theta) if full else 6))
    jac[:, :3] = -v
    if warm:
        jac[:, 3:6] = -u * x / sens
        jac[:, 9:12] = -v * dtc
        jac[:, 12:15] = -u * x * dtc / factor
    else:
        jac[:, 3:6] = -v * x
    if full:
        jac[:, 6:9] = -2.0 * pairs / norm[:, None]
    return resid, jac


def bin_noise_var(weight: ArrayLike, window_noise_g: Optional[float] = None,
                  model_noise_g: Optional[float] = None) -> FloatArray:
    """Return the variance (g^2) of a bin's mean residual: ``s_w^2 / n + s_m^2``.

    The noise defaults are the module's :data:`WINDOW_NOISE_G` and :data:`MODEL_NOISE_G`.
    """
    sw = WINDOW_NOISE_G if window_noise_g is None else window_noise_g
    sm = MODEL_NOISE_G if model_noise_g is None else model_noise_g
    return sw ** 2 / np.maximum(np.asarray(weight, dtype=float), 1e-9) + sm ** 2
