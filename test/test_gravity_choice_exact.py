"""core/gravity/choice.py by value: the candidates, Laplace's log evidence and Savage-Dickey
factors on constructed posteriors against the Gaussian densities written out, and the choice
with its margin (a Bayes factor of 3) at the edge, its ties and its reason."""
import math

import numpy as np
import pytest

from accel_selfcal.core.gravity import choice
from accel_selfcal.core.gravity.choice import (MODEL_CHOICES, MODEL_MARGIN, MODELS, candidates,
                                               choose, log_evidence, reported, savage_dickey)

RICH = 'offset+gain+cross'


def test_models_and_choices():
    assert MODELS == {
        'offset': (0, 1, 2),
        'offset+gain': (0, 1, 2, 3, 4, 5),
        'offset+gain+cross': tuple(range(9)),
        'offset+gain+temperature': (0, 1, 2, 3, 4, 5) + tuple(range(9, 15)),
        'offset+gain+cross+temperature': tuple(range(15)),
    }
    assert MODEL_CHOICES == ('auto',) + tuple(MODELS)
    assert MODEL_MARGIN == math.log(3.0)


def test_candidates():
    assert candidates('auto', False) == [RICH, 'offset+gain', 'offset']
    assert candidates('auto', True) == ['offset+gain+cross+temperature',
                                        'offset+gain+temperature', RICH, 'offset+gain',
                                        'offset']
    for name in MODELS:
        assert candidates(name, True) == [name]
        if 'temperature' not in name:
            assert candidates(name, False) == [name]
        else:
            with pytest.raises(ValueError):
                candidates(name, False)
    for bad in ('offsets', '', 'AUTO', None):
        with pytest.raises(ValueError):
            candidates(bad, True)


def test_reported_is_the_free_ones_and_always_the_map():
    assert reported(MODELS['offset']).tolist() == [0, 1, 2, 3, 4, 5]
    assert reported([12, 9, 3]).tolist() == [0, 1, 2, 3, 4, 5, 9, 12]
    assert reported(range(15)).tolist() == list(range(15))
    assert reported(()).dtype == np.int64
    # unsigned indices (numpy's own): still int64 indices, not float64
    got = reported(np.arange(9, 11, dtype=np.uint64))
    assert got.dtype == np.int64 and got.tolist() == [0, 1, 2, 3, 4, 5, 9, 10]


def _spd(k, seed):
    a = np.random.default_rng(seed).normal(0, 0.3, (k, k))
    return a @ a.T + 0.1 * np.eye(k)


def test_log_evidence_is_laplaces_at_the_map():
    prior_theta = np.arange(9.0)
    prior_std = np.array([0.5, 1.0, 2.0, 0.1, 0.2, 0.4, 0.01, 0.02, 0.03])
    theta = prior_theta + np.array([0.5, -1.0, 1.0, 0.2, 0.0, -0.2, 0.01, 0.0, 0.0])
    free = [0, 2, 3, 6]
    post = _spd(4, 1) * np.outer(prior_std[free], prior_std[free])
    z = (theta[free] - prior_theta[free]) / prior_std[free]
    ratio = post / np.outer(prior_std[free], prior_std[free])
    want = -12.0 / 4.0 - 0.5 * float(z @ z) + 0.5 * math.log(np.linalg.det(ratio))
    got = log_evidence(12.0, 4.0, theta, prior_theta, prior_std, post, free)
    assert isinstance(got, float) and got == pytest.approx(want, abs=1e-12)
    assert z @ z == pytest.approx(1 + 0 + 0.25 + 4 + 1)
    # the data cost over the scale, the prior cost, the Occam factor: each by itself
    assert log_evidence(0.0, 1.0, prior_theta, prior_theta, prior_std,
                        np.diag(prior_std[free] ** 2), free) == 0.0
    assert log_evidence(6.0, 3.0, prior_theta, prior_theta, prior_std,
                        np.diag(prior_std[free] ** 2) / 4.0, free) == pytest.approx(
        -2.0 + 0.5 * math.log(4.0 ** -4), abs=1e-12)


def _sd_reference(theta, post, prior_theta, prior_std, free, restricted):
    """log N(prior mean; theta, post restricted) - log N(prior mean; prior mean, prior)."""
    at = [free.index(k) for k in restricted]
    c = list(restricted)
    d = prior_theta[c] - theta[c]
    cov = post[np.ix_(at, at)]
    k = len(c)
    log_post = (-0.5 * float(d @ np.linalg.inv(cov) @ d) - 0.5 * math.log(np.linalg.det(cov))
                - 0.5 * k * math.log(2 * math.pi))
    log_prior = -float(np.sum(np.log(prior_std[c]))) - 0.5 * k * math.log(2 * math.pi)
    return log_post - log_prior


def test_savage_dickey_is_the_density_ratio_at_the_nested_point():
    prior_theta = np.array([0.5, -0.3, 0.2, 1.0, 1.1, 0.9, 0.001, -0.002, 0.003])
    prior_std = np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.02, 0.03, 0.04])
    theta = prior_theta + np.array([0.1, -0.2, 0.3, 0.05, 0.0, 0.01, 0.004, -0.006, 0.002])
    free = [0, 1, 2, 3, 4, 5, 6, 7, 8]
    post = _spd(9, 2) * 1e-4
    for restricted in ([6, 7, 8], [8, 6], [3, 4, 5], [7], list(range(3, 9))):
        got = savage_dickey(theta, post, prior_theta, prior_std, free, restricted)
        want = _sd_reference(theta, post, prior_theta, prior_std, free, restricted)
        assert isinstance(got, float) and got == pytest.approx(want, abs=1e-9), restricted
    # one term: -d^2 / (2 v) - log(sd_post) + log(sd_prior)
    v = post[7, 7]
    assert savage_dickey(theta, post, prior_theta, prior_std, free, [7]) == pytest.approx(
        -0.5 * 0.006 ** 2 / v - 0.5 * math.log(v) + math.log(0.03), abs=1e-10)
    # ``free`` in another order: the restricted terms are found by name, not by place
    order = [8, 0, 7, 1, 6, 2, 3, 4, 5]
    perm = post[np.ix_(order, order)]
    assert savage_dickey(theta, perm, prior_theta, prior_std, order, [6, 8]) == pytest.approx(
        _sd_reference(theta, post, prior_theta, prior_std, free, [6, 8]), abs=1e-9)
    # numpy ints as indices
    assert savage_dickey(theta, post, prior_theta, prior_std, np.arange(9),
                         np.array([7])) == pytest.approx(
        _sd_reference(theta, post, prior_theta, prior_std, free, [7]), abs=1e-10)


def test_savage_dickey_of_a_degenerate_posterior_is_minus_infinity():
    prior_theta, prior_std, theta = np.zeros(3), np.ones(3), np.full(3, 0.1)
    singular = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    assert savage_dickey(theta, singular, prior_theta, prior_std, [0, 1, 2], [0, 1]) == -np.inf
    negative = np.diag([1.0, -1.0, 1.0])
    assert savage_dickey(theta, negative, prior_theta, prior_std, [0, 1, 2], [1]) == -np.inf
    assert savage_dickey(theta, negative, prior_theta, prior_std, [0, 1, 2], [0]) == (
        pytest.approx(-0.005))


def test_savage_dickey_is_exact_for_a_linear_gaussian_model():
    # y = a + b t + noise, prior a, b ~ N(0, 1): the nested model b = 0 by its evidence
    t = np.linspace(-1.0, 1.0, 7)
    y = 0.3 + 0.5 * t + np.array([0.01, -0.02, 0.0, 0.03, -0.01, 0.02, -0.03])
    s = 0.2

    def log_z(design):
        cov = s * s * np.eye(len(t)) + design @ design.T
        _, ld = np.linalg.slogdet(2 * math.pi * cov)
        return -0.5 * float(y @ np.linalg.solve(cov, y)) - 0.5 * ld
    full = np.stack([np.ones_like(t), t], 1)
    prec = full.T @ full / s ** 2 + np.eye(2)
    post = np.linalg.inv(prec)
    theta = post @ full.T @ y / s ** 2
    got = savage_dickey(theta, post, np.zeros(2), np.ones(2), [0, 1], [1])
    assert got == pytest.approx(log_z(full[:, :1]) - log_z(full), abs=1e-10)


def test_choose_keeps_the_richest_below_the_margin():
    assert choose({'offset+gain': -3.0}) == (
        'offset+gain', 'offset+gain: the only candidate (set by the caller)')
    name, why = choose({'offset': 7.5, RICH: 7.0, 'offset+gain': 8.0})
    assert name == RICH
    assert why == (f'{RICH}: no smaller model has positive evidence over it (log Bayes factor '
                   '>= 1.1); theirs: offset+gain +1.0, offset +0.5')
    just_under = math.log(3.0) - 1e-12
    assert choose({RICH: 10.0, 'offset': 10.0 + just_under})[0] == RICH


def test_choose_takes_a_smaller_model_at_the_margin_and_the_best_of_them():
    assert choose({RICH: 0.0, 'offset': math.log(3.0)})[0] == 'offset'
    assert choose({RICH: 0.0, 'offset': math.log(3.0), 'offset+gain': 1.0})[0] == 'offset'
    name, why = choose({'offset': -3.0, 'offset+gain': -4.0, RICH: -6.0})
    assert name == 'offset'
    assert why == (f'offset: log Bayes factor +3.0 over {RICH} (>= 1.1: the data say the terms '
                   f'it leaves out are not there); all against {RICH}: offset+gain +2.0, '
                   'offset +3.0')
    assert choose({'offset': 2.0, 'offset+gain': 3.0, RICH: 0.0})[0] == 'offset+gain'
    # a tie between two smaller models: the smaller one
    assert choose({'offset+gain': 2.0, 'offset': 2.0, RICH: 0.0})[0] == 'offset'
    # the richest is the one with the most parameters, whatever the dict's order
    five = {'offset': -1.0, 'offset+gain+temperature': 4.0, RICH: 3.0,
            'offset+gain+cross+temperature': 0.0, 'offset+gain': 0.5}
    name, why = choose(five)
    assert name == 'offset+gain+temperature'
    assert why.endswith('all against offset+gain+cross+temperature: offset+gain+temperature '
                        '+4.0, offset+gain+cross +3.0, offset+gain +0.5, offset -1.0')
    assert choice.choose({RICH: 0.0, 'offset': -np.inf})[0] == RICH


def test_no_free_and_no_restricted_terms():
    # no free parameter: the evidence is the likelihood at the prior's mean alone; a nested
    # model that restricts nothing is the fitted one (log Bayes factor 0)
    prior_theta, prior_std = np.arange(9.0), np.ones(9)
    theta = prior_theta + 0.1
    assert log_evidence(6.0, 2.0, theta, prior_theta, prior_std, np.zeros((0, 0)), []) == -3.0
    post = _spd(9, 3) * 1e-3
    assert savage_dickey(theta, post, prior_theta, prior_std, range(9), []) == 0.0
