"""Model choice from the data: which terms a recording supports (Laplace evidence).

The candidates, nested (Frosio et al. 2009 choose between 2-, 6-, 9- and 12-parameter
models the same way): offsets only (the gains held at the prior's mean), offsets and
gains, offsets, gains and the symmetric cross-axis terms; with a temperature input each of
the last two with a temperature slope per axis for the offset and the gain (van Hees et
al. 2014). The richest candidate is fitted; its log evidence (Laplace's approximation at
its MAP, over its free parameters)

    log Z = -data_cost / scale - prior_cost + 1/2 log det(posterior / prior covariance),

and each nested candidate's is that plus its Savage-Dickey log Bayes factor (the richest
posterior's density where the nested model holds its left-out terms, at their prior
means, over the prior's density there: :func:`savage_dickey`), so one fit serves all, and
the noise scale is the richest's for every candidate (a poorer model's misfit counts
against it). The richest stands unless a smaller one has positive evidence over it
(:data:`MODEL_MARGIN`); only a chosen smaller model is fitted again. The evidence carries
its own Occam factor: a term the data do not determine costs the prior volume it leaves
unused. See docs/algorithm.md section 8, "Model choice".
"""
import math
from typing import Iterable, Sequence

import numpy as np

from accel_selfcal.core.arrays import ArrayLike, FloatArray, IntArray
from accel_selfcal.core.gravity.model import CROSS, GAINS, OFFSETS, TEMP_GAINS, TEMP_OFFSETS

#: The candidate models: name -> indices of the free parameters (order of size).
MODELS = {
    'offset': OFFSETS,
    'offset+gain': OFFSETS + GAINS,
    'offset+gain+cross': OFFSETS + GAINS + CROSS,
    'offset+gain+temperature': OFFSETS + GAINS + TEMP_OFFSETS + TEMP_GAINS,
    'offset+gain+cross+temperature': OFFSETS + GAINS + CROSS + TEMP_OFFSETS + TEMP_GAINS,
}
#: ``model=`` values: 'auto' (chosen from the data) or one of :data:`MODELS`.
MODEL_CHOICES = ('auto',) + tuple(MODELS)


def candidates(model: str, temperature: bool) -> list[str]:
    """Return the candidate model names for ``model`` ('auto' or one name), richest first.

    Without a temperature input the temperature models are not candidates (and naming
    one is a ValueError).
    """
    if model not in MODEL_CHOICES:
        raise ValueError(f'model must be one of {", ".join(MODEL_CHOICES)}, not {model!r}')
    if model != 'auto':
        if 'temperature' in model and not temperature:
            raise ValueError(f'model {model!r} needs a temperature input')
        return [model]
    names = [m for m in MODELS if temperature or 'temperature' not in m]
    return sorted(names, key=lambda m: -len(MODELS[m]))


def reported(free: Iterable[int]) -> IntArray:
    """Return the parameters reported for a model: its free ones and always the 6 of the map.

    A gain outside the model (offsets only) stays at the prior's mean, its uncertainty in
    the published covariance with the others' (Laplace's at that point).
    """
    return np.array(sorted(set(free) | set(OFFSETS + GAINS)), dtype=np.int64)


def log_evidence(data_cost: float, scale: float, theta: FloatArray, prior_theta: FloatArray,
                 prior_std: FloatArray, post: FloatArray, free: ArrayLike) -> float:
    """Return Laplace's log evidence of a model at its MAP ``theta`` (free parameters only).

    ``post`` is the posterior covariance of the free parameters (in their order).
    """
    free = np.asarray(free, dtype=np.int64)
    z = (theta[free] - prior_theta[free]) / prior_std[free]
    _, logdet = np.linalg.slogdet(post / np.outer(prior_std[free], prior_std[free]))
    return float(-data_cost / scale - 0.5 * np.sum(z * z) + 0.5 * logdet)


#: A smaller model replaces the richest candidate only when its log Bayes factor over it is
#: at least this: a Bayes factor of 3, Kass & Raftery's (1995) "positive" evidence. Below
#: it the data do not say that a term is absent, and the richer model (the estimator of
#: earlier releases, whose posterior covers a term that may be there) is kept: a near tie
#: on a few direction bins otherwise dropped the gains of a sensor whose gains were off.
MODEL_MARGIN = math.log(3.0)


def savage_dickey(theta: FloatArray, post: FloatArray, prior_theta: FloatArray,
                  prior_std: FloatArray, free: Iterable[int],
                  restricted: Sequence[int]) -> float:
    """Return the log Bayes factor of a nested model over the one fitted (Savage-Dickey).

    The nested model holds ``restricted`` (indices among the fitted ``free``) at their
    prior means; its Bayes factor is the fitted model's posterior density there over its
    prior density there (Dickey 1971), the posterior Laplace's Gaussian ``N(theta,
    post)`` (``post`` over ``free``, in its order): no second fit. Exact for a linear
    Gaussian model; to the same order as Laplace's evidence here.
    """
    free = list(int(k) for k in free)
    at = [free.index(int(k)) for k in restricted]
    c = np.asarray(restricted, dtype=np.int64)
    d = prior_theta[c] - theta[c]
    cov = post[np.ix_(at, at)]
    sign, logdet = np.linalg.slogdet(cov)
    if sign <= 0:
        return -np.inf
    log_post = -0.5 * float(d @ np.linalg.solve(cov, d)) - 0.5 * logdet
    log_prior = -float(np.sum(np.log(prior_std[c])))   # at its own mean
    return float(log_post - log_prior)


def choose(evidence: dict[str, float]) -> tuple[str, str]:
    """Return ``(name, reason)``: the chosen model and why.

    ``evidence``: {name: log evidence}. The richest candidate stands unless a smaller one
    has a log Bayes factor of :data:`MODEL_MARGIN` or more over it; then the smaller of
    largest evidence (ties: the smaller). The reason gives the log Bayes factors.
    """
    names = sorted(evidence, key=lambda m: (-len(MODELS[m]), m))
    rich = names[0]
    if len(names) == 1:
        return rich, f'{rich}: the only candidate (set by the caller)'
    smaller = [m for m in names[1:] if evidence[m] - evidence[rich] >= MODEL_MARGIN]
    factors = ', '.join(f'{m} {evidence[m] - evidence[rich]:+.1f}' for m in names[1:])
    if not smaller:
        return rich, (f'{rich}: no smaller model has positive evidence over it (log Bayes '
                      f'factor >= {MODEL_MARGIN:.1f}); theirs: {factors}')
    best = sorted(smaller, key=lambda m: (-evidence[m], len(MODELS[m])))[0]
    return best, (f'{best}: log Bayes factor {evidence[best] - evidence[rich]:+.1f} over '
                  f'{rich} (>= {MODEL_MARGIN:.1f}: the data say the terms it leaves out '
                  f'are not there); all against {rich}: {factors}')
