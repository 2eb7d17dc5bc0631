"""The sphere model of a bin: residuals, their Jacobian and the noise model.

``r_b = |x_b| - 1 + tr(P C P) / (2 |x_b|) - 2 x^T S x / |x_b|`` per direction bin, with
``x_b = (mean_b - offset) / sensitivity`` (docs/algorithm.md section 8, items 4-6).
"""
import math

import numpy as np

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


def _full(prior):
    """Return the prior mean and std of all 9 parameters (6 of the map, 3 cross-axis)."""
    return (np.concatenate([prior.theta, np.zeros(3)]),
            np.concatenate([prior.std, np.full(3, CROSS_AXIS_STD)]))


def _residuals(theta, mean, cov, with_jacobian=True):
    """Return sphere residuals (g) of the bins and their Jacobian (B, 9).

    ``theta`` = offsets, sensitivities (raw units) and the symmetric cross-axis terms
    ``(S_xy, S_xz, S_yz)``: the norm of ``(I + E)^-1 x`` is ``|x| - x^T S x / |x|`` to
    first order in ``E``, with ``S = (E + E^T) / 2`` (the antisymmetric part is a
    rotation, invisible in norms). ``with_jacobian=False`` returns ``(residuals, None)``
    (a line search's trial costs need no Jacobian).
    """
    offset, sens = theta[:3], theta[3:6]
    full = len(theta) >= 9   # 6 values: no cross-axis
    x = (mean - offset) / sens
    norm = np.sqrt(np.einsum('bi,bi->b', x, x))
    norm = np.maximum(norm, 1e-9)
    u = x / norm[:, None]
    # second-order correction for the spread of directions inside a bin: the mean of
    # norm(x) over the bin is norm(mean x) + tr(P C P) / (2 norm), P = I - u u^T, with
    # C the bin's covariance in calibrated units (cov / (s s^T)): tr C - u^T C u
    inv = 1.0 / sens
    v = u * inv
    trace = np.diagonal(cov, axis1=1, axis2=2) @ (inv * inv)
    radial = np.einsum('bi,bij,bj->b', v, cov, v)
    pairs = np.stack([x[:, 0] * x[:, 1], x[:, 0] * x[:, 2], x[:, 1] * x[:, 2]], axis=1)
    resid = norm - 1.0 + 0.5 * (trace - radial) / norm
    if full:
        resid -= 2.0 * (pairs @ theta[6:9]) / norm
    if not with_jacobian:
        return resid, None
    jac = np.empty((mean.shape[0], 9 if full else 6))
    jac[:, :3] = -v
    jac[:, 3:6] = -v * x
    if full:
        jac[:, 6:] = -2.0 * pairs / norm[:, None]
    return resid, jac


def bin_noise_var(weight, window_noise_g=None, model_noise_g=None):
    """Return the variance (g^2) of a bin's mean residual: ``s_w^2 / n + s_m^2``.

    The noise defaults are the module's :data:`WINDOW_NOISE_G` and :data:`MODEL_NOISE_G`.
    """
    sw = WINDOW_NOISE_G if window_noise_g is None else window_noise_g
    sm = MODEL_NOISE_G if model_noise_g is None else model_noise_g
    return sw ** 2 / np.maximum(np.asarray(weight, dtype=float), 1e-9) + sm ** 2
