"""Paired comparison of two methods over the same seeds, and its words (bench_gravity,
update_docs)."""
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


def paired_text(ours, peer, name):
    """Return the same-seed comparison of ours with the peer ``name``, in words."""
    gmean, lo, hi = paired_ratio(ours, peer)
    verdict = ('the seeds cannot tell them apart' if lo <= 1.0 <= hi
               else ('ours better' if hi < 1.0 else f'{name} better'))
    return (f'paired over the {len(ours)} seeds, ours / {name} {gmean:.3f} (95 % {lo:.3f}-'
            f'{hi:.3f}): {verdict}')


def won_text(ours, peer, name):
    """Return why ours wins a row: the best forced peer's figures and the same-seed ratio.

    ``ours`` and ``peer`` are a row's cells (``median``, ``worst``, ``per_seed``).
    """
    return (f"{name} next, median {peer['median']:.2f} / worst seed {peer['worst']:.2f} "
            f"against ours' {ours['median']:.2f} / {ours['worst']:.2f}; "
            + paired_text(ours['per_seed'], peer['per_seed'], name))
