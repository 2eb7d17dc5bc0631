"""Paired comparison of two methods over the same seeds (bench_gravity, update_docs)."""
import numpy as np


def paired_ratio(a, b, resamples=10000, seed=27):
    """Return ``(gmean, lo, hi)`` of the same seed's ratio ``a / b``.

    The geometric mean over the seeds, with a 95 % interval of the mean of the log ratios
    by a seeded bootstrap over the seeds (``resamples`` draws). ``a`` is worse than ``b``
    only when ``lo > 1``; better only when ``hi < 1``; otherwise the seeds cannot tell.
    """
    log = np.log(np.asarray(a, dtype=float) / np.asarray(b, dtype=float))
    n = log.size
    means = log[np.random.default_rng(seed).integers(0, n, size=(resamples, n))].mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return float(np.exp(log.mean())), float(np.exp(lo)), float(np.exp(hi))
