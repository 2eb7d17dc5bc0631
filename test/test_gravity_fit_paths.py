"""core/gravity/fit.py's paths pinned step by step (issue 30: fast tests for mutmut).

test_gravity_fit_exact pins the fit's terms; this file pins its paths on constructed bins:
the damped Gauss-Newton's every evaluated point against the method written out from
docs/algorithm.md (section 8, "Batch: MAP and posterior"), the profile's visiting order,
warm starts and cut-off, the nested model's refit, the temperature bands' branch of
fit_bins and what fit_bins reports, each by value. A spy on ``fit._residuals`` or
``fit._map_fit`` records what the fit evaluates; the spy only records (or, in the
negative cases, replaces one result with a diverged one).
"""
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity import fit as F
from accel_selfcal.core.gravity.bins import BinSet
from accel_selfcal.core.gravity.choice import (MODELS, choose, log_evidence, reported,
                                               savage_dickey)
from accel_selfcal.core.gravity.model import (BAND_NOISE_G, MODEL_NOISE_G, _full, _residuals,
                                              bin_noise_var)
from accel_selfcal.core.gravity.posterior import bins_error, calibration_error
from accel_selfcal.core.gravity.temperature import temperature_info
from accel_selfcal.core.priors import Prior
from test_gravity_fit_exact import DIRS, NARROW, NOMINAL, PRIOR, TRUE, _binset, _trunk_bins

#: the temperature slopes of the warm bins: offsets (counts / degC), gains (relative / degC)
SLOPE_A = np.array([0.3, -0.2, 0.25])
SLOPE_C = np.array([0.002, -0.0015, 0.001])
WARM = 'offset+gain+temperature'
#: a map in g (sensitivities below 1, so are their products with the prior's)
G_CAL = CalibrationMap([0.02, -0.01, 0.03], [0.95, 0.85, 0.92])
G_PRIOR = Prior(CalibrationMap([0.0, 0.0, 0.0], [0.9, 0.9, 0.9]), np.full(3, 0.1),
                np.full(3, 0.1), 'g')


def _warm_bins(dirs=DIRS, temps=(-4.0, 0.0, 4.0), weight=20.0, cal=TRUE):
    """Bins of ``dirs`` in one band per temperature (degC less the reference, 25 degC)."""
    nb = len(temps)
    bins = BinSet(6, 1.0, bands=nb)
    bins.temperature = np.zeros(bins.capacity)
    bins.reference_degc = 25.0
    for k, g in enumerate(dirs):
        for b, t in enumerate(temps):
            i = k * nb + b
            bins.weight[i] = weight
            bins.count[i] = int(weight)
            bins.mean[i] = cal.offset + SLOPE_A * t + cal.sensitivity * (1 + SLOPE_C * t) * g
            bins.temperature[i] = t
    return bins


def _trunk_dirs():
    """test_gravity_fit_exact's trunk: 12 directions round the horizon, z within 0.3 g."""
    a = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
    dirs = np.stack([np.cos(a), np.sin(a), 0.3 * np.sin(3.0 * a)], 1)
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def _warm_trunk(weight=20.0):
    """The trunk's directions in 3 temperature bands."""
    return _warm_bins(_trunk_dirs(), weight=weight)


def _inputs(bins, prior=PRIOR):
    idx, weight, mean, cov = bins.summary()
    warm = bins.temperature is not None and bins.bands > 1
    pt, ps = _full(prior, temperature=warm)
    dt = bins.temperature[idx] if warm else None
    group = bins.groups(idx) if warm else None
    return pt, ps, weight, mean, cov, dt, group


def _outlier_bins():
    shift = np.zeros(DIRS.shape[0])
    shift[7] = 0.3
    return _binset(weight=50.0, shift=shift)


# -- the damped Gauss-Newton, written out --------------------------------------------------------
def _reference_fit(theta0, pt, ps, mean, cov, bw, max_iter=40, tol=1e-10, free=None, dt=None,
                   group=None):
    """docs/algorithm.md's MAP: Levenberg-Marquardt damping ``lam diag(H)``, from 1e-3,
    times 10 on a refused trial (12 tries: a trial costing more, or turning a
    sensitivity's sign from the prior's, is refused), over 10 (not below 1e-9) after an
    accepted one; stop when the full step's predicted gain or a step's actual gain is at
    most ``tol max(cost, 1)``. Huber weights (corner 3 sd), or for banded bins the shared
    model error (Sherman-Morrison, own variance ``max(var - s_m^2, 1e-12) + s_b^2``).
    The expressions are the fit's own (the same rounding): returns ``(theta, r, cost,
    evaluated points, events)``; events are ('gain', predicted, cost) and ('trial',
    damping, trial cost, cost)."""
    theta = np.array(theta0, dtype=float)
    free = np.arange(theta.size) if free is None else np.asarray(free)
    prec = 1.0 / ps ** 2
    var = bin_noise_var(bw)
    cut = 3.0 * np.sqrt(var)
    grouped = group is not None
    if grouped:
        groups = int(np.max(group)) + 1
        d = np.maximum(var - MODEL_NOISE_G ** 2, 1e-12) + BAND_NOISE_G ** 2

    def cost_of(th, r):
        prior = 0.5 * np.sum(prec * (th - pt) ** 2)
        if grouped:
            return float(0.5 * F._grouped_terms(r, None, d, group, groups)[0] + prior)
        a = np.abs(r)
        rho = np.where(a <= cut, 0.5 * r * r, cut * (a - 0.5 * cut))
        return float(np.sum(rho / var) + prior)

    def terms(th, r, jac):
        if grouped:
            _, g, h = F._grouped_terms(r, jac, d, group, groups)
            return g + prec * (th - pt), h + np.diag(prec)
        a = np.abs(r)
        w = np.where(a <= cut, 1.0, cut / np.maximum(a, 1e-300)) / var
        return jac.T @ (w * r) + prec * (th - pt), jac.T @ (jac * w[:, None]) + np.diag(prec)

    points, events = [theta.copy()], []
    r, jac = _residuals(theta, mean, cov, dt=dt)
    cost = cost_of(theta, r)
    lam = 1e-3
    sub = np.ix_(free, free)
    for _ in range(max_iter):
        g, h = terms(theta, r, jac)
        g, h = g[free], h[sub]
        full = np.linalg.solve(h, -g)
        gain = -(g @ full + 0.5 * full @ h @ full)
        events.append(('gain', gain, cost))
        if gain <= tol * max(cost, 1.0):
            break
        ok = False
        for _ in range(12):
            step = np.linalg.solve(h + lam * np.diag(np.diag(h)), -g)
            trial = theta.copy()
            trial[free] += step
            if np.all(trial[3:6] * pt[3:6] > 0):
                points.append(trial.copy())
                tr, tj = _residuals(trial, mean, cov, dt=dt)
                tc = cost_of(trial, tr)
                events.append(('trial', lam, tc, cost))
                if tc <= cost:
                    ok = True
                    break
            lam *= 10.0
        if not ok:
            break
        done = cost - tc <= tol * max(cost, 1.0)
        theta, cost, r, jac = trial, tc, tr, tj
        lam = max(lam / 10.0, 1e-9)
        if done:
            break
    return theta, r, cost, points, events


def _spied_fit(monkeypatch, *args, **kw):
    """Return ``(_map_fit's result, the points it evaluated)``."""
    seen = []
    real = F._residuals

    def spy(theta, *a, **k):
        seen.append(np.array(theta, dtype=float))
        return real(theta, *a, **k)
    monkeypatch.setattr(F, '_residuals', spy)
    try:
        out = F._map_fit(*args, **kw)
    finally:
        monkeypatch.setattr(F, '_residuals', real)
    return out, seen


#: a start 0.7-2.6 prior sd from the prior (of PRIOR's, about the nominal map)
FAR = np.array([132.8, 139.5, 132.6, 17.2, 27.5, 25.35, -0.0095, 0.0103, 0.0064])


def _case(name):
    """Return ``(args, kw, check)`` of a constructed fit; ``check(events)`` says why."""
    if name == 'huber from the prior':        # the last step: all 12 dampings refused
        pt, ps, w, mean, cov, _, _ = _inputs(_outlier_bins())
        return ((pt.copy(), pt, ps, mean, cov, w), {},
                lambda ev: sum(e[0] == 'trial' and e[2] > e[3] for e in ev) >= 12)
    if name == 'huber, offsets and gains':
        pt, ps, w, mean, cov, _, _ = _inputs(_outlier_bins())
        return ((pt.copy(), pt, ps, mean, cov, w), {'free': np.arange(6)},
                lambda ev: len(ev) > 6)
    if name == 'tol 0':                        # ends on a trial of equal cost, accepted
        pt, ps, w, mean, cov, _, _ = _inputs(_binset(weight=50.0))
        return ((pt.copy(), pt, ps, mean, cov, w), {'tol': 0.0, 'max_iter': 60},
                lambda ev: ev[-1][0] == 'trial' and ev[-1][2] == ev[-1][3])
    if name == 'converged early':              # a step gains <= 0.2 cost, the next would not
        pt, ps, w, mean, cov, _, _ = _inputs(_outlier_bins())

        def check(ev):
            full = _reference_fit(FAR, pt, ps, mean, cov, w, tol=0.0)[4]
            nxt = [e for e in full if e[0] == 'gain'][1]
            return (ev[0][1] > 0.2 * ev[0][2] and ev[-1][3] - ev[-1][2] <= 0.2 * ev[-1][3]
                    and nxt[1] > 0.2 * nxt[2] and len(ev) == 2)
        return (FAR, pt, ps, mean, cov, w), {'tol': 0.2}, check
    if name == 'banded, temperature':
        pt, ps, w, mean, cov, dt, group = _inputs(_warm_bins())
        return ((pt.copy(), pt, ps, mean, cov, w),
                {'free': np.asarray(MODELS[WARM]), 'dt': dt, 'group': group},
                lambda ev: len(ev) > 4)
    if name == 'a map in g':                   # sensitivities below 1: products below 1
        pt, ps, w, mean, cov, _, _ = _inputs(_binset(cal=G_CAL, weight=50.0), G_PRIOR)
        return ((pt.copy(), pt, ps, mean, cov, w), {},
                lambda ev: len(ev) > 4 and np.all(pt[3:6] * G_CAL.sensitivity < 1))
    raise KeyError(name)


CASES = ['huber from the prior', 'huber, offsets and gains', 'tol 0', 'converged early',
         'banded, temperature', 'a map in g']


@pytest.mark.parametrize('name', CASES)
def test_map_fit_evaluates_the_documented_points(monkeypatch, name):
    args, kw, check = _case(name)
    theta_r, r_r, cost_r, points, events = _reference_fit(*args, **kw)
    assert check(events), events
    (theta, info, r, cost), seen = _spied_fit(monkeypatch, *args, **kw)
    assert len(seen) == len(points)
    for got, want in zip(seen, points):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(theta, theta_r, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(r, r_r, rtol=1e-12, atol=1e-15)
    if kw.get('group') is None:
        var = bin_noise_var(args[5])
        cut = 3.0 * np.sqrt(var)
        a = np.abs(r)
        want_cost = float(np.sum(np.where(a <= cut, 0.5 * r * r, cut * (a - 0.5 * cut)) / var))
        prior = 0.5 * float(np.sum(((theta - args[1]) / args[2]) ** 2))
        assert cost == pytest.approx(want_cost, rel=1e-12)
        assert cost_r == pytest.approx(want_cost + prior, rel=1e-12)


def test_map_fit_stops_when_the_full_step_gains_too_little(monkeypatch):
    """The start is returned as it is (one evaluation) when its Gauss-Newton step's
    predicted gain is at most tol * max(cost, 1): above 1 the cost scales the tolerance,
    below 1 it is the tolerance itself."""
    pt, ps, w, mean, cov, _, _ = _inputs(_outlier_bins())
    pt0, ps0, w0, mean0, cov0, _, _ = _inputs(_binset(weight=50.0))
    theta_map = F._map_fit(pt0.copy(), pt0, ps0, mean0, cov0, w0)[0]
    near = theta_map + np.r_[0.004, -0.003, 0.002, 0.001, 0.0, -0.001, 0.0, 0.0, 0.0]
    costs = []
    for start, args in ((pt.copy(), (pt, ps, mean, cov, w)), (near, (pt0, ps0, mean0, cov0, w0))):
        _, _, _, _, ev = _reference_fit(start, *args, max_iter=1, tol=0.0)
        gain, cost = ev[0][1], ev[0][2]
        costs.append(cost)
        assert gain > 0
        at = gain / max(cost, 1.0)
        (theta, _, _, _), seen = _spied_fit(monkeypatch, start, *args, tol=1.01 * at)
        assert len(seen) == 1
        np.testing.assert_array_equal(theta, start)
        (theta, _, _, _), seen = _spied_fit(monkeypatch, start, *args, tol=0.99 * at,
                                            max_iter=1)
        assert len(seen) == 2 and not np.array_equal(theta, start)
    assert costs[0] > 100.0 and costs[1] < 1.0


def test_map_fit_takes_an_integer_start_as_floats():
    pt, ps, w, mean, cov, _, _ = _inputs(_binset(weight=50.0))
    start = np.round(pt).astype(np.int64)
    np.testing.assert_array_equal(start[3:6], 23)
    got = F._map_fit(start, pt, ps, mean, cov, w)
    want = F._map_fit(start.astype(float), pt, ps, mean, cov, w)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(got[0][:3], TRUE.offset, atol=2e-3)


@pytest.mark.parametrize('sign', [-1.0, 0.0])
def test_map_fit_refuses_every_trial_off_the_priors_sign(monkeypatch, sign):
    """A prior whose x sensitivity is negative (or 0) and a start whose is positive: no
    trial keeps the product positive, so none is evaluated and the start is returned with
    its own residuals, information and cost."""
    pt, ps, w, mean, cov, _, _ = _inputs(_binset(weight=50.0))
    prior = pt.copy()
    prior[3] *= sign
    start = pt.copy()
    (theta, info, r, cost), seen = _spied_fit(monkeypatch, start, prior, ps, mean, cov, w)
    assert len(seen) == 1
    np.testing.assert_array_equal(theta, start)
    r0, jac = _residuals(start, mean, cov)
    np.testing.assert_array_equal(r, r0)
    var = bin_noise_var(w)
    a = np.abs(r0)
    cut = 3.0 * np.sqrt(var)
    wt = np.where(a <= cut, 1.0, cut / a) / var
    np.testing.assert_allclose(info, jac.T @ (jac * wt[:, None]), rtol=1e-12)
    assert cost == pytest.approx(float(np.sum(np.where(a <= cut, 0.5 * r0 * r0,
                                                       cut * (a - 0.5 * cut)) / var)), rel=1e-12)


def test_map_fit_banded_start_is_evaluated_at_the_bins_temperatures():
    """max_iter=0: the start's residuals at each bin's temperature, the grouped cost."""
    pt, ps, w, mean, cov, dt, group = _inputs(_warm_bins())
    start = pt.copy()
    start[9:12] = SLOPE_A
    theta, info, r, cost = F._map_fit(start, pt, ps, mean, cov, w, max_iter=0, dt=dt,
                                      group=group)
    r0, jac = _residuals(start, mean, cov, dt=dt)
    np.testing.assert_array_equal(r, r0)
    assert not np.allclose(r0, _residuals(start, mean, cov)[0], atol=1e-3)
    d = np.maximum(bin_noise_var(w) - MODEL_NOISE_G ** 2, 1e-12) + BAND_NOISE_G ** 2
    q, _, want_info = F._grouped_terms(r0, jac, d, group, int(group.max()) + 1)
    assert cost == pytest.approx(0.5 * q, rel=1e-12)
    np.testing.assert_allclose(info, want_info, rtol=1e-12, atol=1e-9)


# -- the profile: visiting order, warm starts, cut-off, the mixture -------------------------------
def _spied_profile(monkeypatch, *args, replace=None, **kw):
    """Return ``(_profile's result, the _map_fit calls it made)``; ``replace(k, out)`` may
    return another result for grid point ``k`` (a fault injected)."""
    calls = []
    real = F._map_fit
    values = args[2][args[0]] + args[3][args[0]] * np.linspace(-4.0, 4.0, 17)

    def spy(*a, **k):
        out = real(*a, **k)
        grid = int(np.argmin(np.abs(values - a[1][args[0]])))
        if replace is not None:
            out = replace(grid, out)
        calls.append((grid, a, k, out))
        return out
    monkeypatch.setattr(F, '_map_fit', spy)
    try:
        got = F._profile(*args, **kw)
    finally:
        monkeypatch.setattr(F, '_map_fit', real)
    return got, calls


def _expected_profile(calls, axis, theta, pt, ps, scale, free, rep, dt=None, group=None):
    """Check each recorded grid fit against the documented rule; return the mixture."""
    values = pt[axis] + ps[axis] * np.linspace(-4.0, 4.0, 17)
    order = list(np.argsort(np.abs(values - theta[axis])))
    held = ps.copy()
    held[axis] = ps[axis] * 1e-6
    sub = np.ix_(rep, rep)
    fits, done, best, visited = {}, set(), -np.inf, []
    calls = list(calls)
    for k in order:
        side = int(np.sign(k - order[0]))
        if side in done:
            continue
        grid, a, kw, out = calls.pop(0)
        assert grid == k
        visited.append(k)
        near = [j for j in fits if abs(j - k) == 1]
        start = (fits[near[0]][0] if near else theta).copy()
        start[axis] = values[k]
        centre = pt.copy()
        centre[axis] = values[k]
        np.testing.assert_array_equal(a[0], start)
        np.testing.assert_array_equal(a[1], centre)
        np.testing.assert_array_equal(a[2], held)
        assert kw['max_iter'] == 8 and kw['tol'] == F.PROFILE_TOL
        np.testing.assert_array_equal(kw['free'], free)
        assert kw['dt'] is dt and kw['group'] is group
        th, info, _, data_cost = out
        if not np.all(np.isfinite(th)) or not np.all(th[3:6] * pt[3:6] > 0):
            continue
        post = F.consider_covariance(info[sub], held[rep], scale, F._member(rep, free))
        logdet = np.linalg.slogdet(post / np.outer(held[rep], held[rep]))[1]
        logw = (-data_cost / scale - 0.5 * np.sum(((th[rep] - pt[rep]) / ps[rep]) ** 2)
                + 0.5 * logdet)
        fits[k] = (th, post, logw)
        best = max(best, logw)
        if side and logw < best - 20.0:
            done.add(side)
    assert not calls
    keys = sorted(fits)
    logw = np.array([fits[k][2] for k in keys])
    w = np.exp(logw - logw.max())
    w /= w.sum()
    mu = w @ np.array([fits[k][0] for k in keys])
    cov = sum(wk * (fits[k][1] + np.outer(fits[k][0][rep] - mu[rep], fits[k][0][rep] - mu[rep]))
              for wk, k in zip(w, keys))
    at = int(np.flatnonzero(rep == axis)[0])
    cov[at, at] += (values[1] - values[0]) ** 2 / 12.0
    return mu, cov, len(keys), visited, w


#: a prior wide on z's offset (0.6 g): the grid's step (0.3 g) is many posterior sd
WIDE_Z = Prior(NOMINAL, np.array([0.3, 0.3, 0.6]), np.full(3, 0.1), 'wide z')


def _profile_case(prior=PRIOR, free=np.arange(6), warm=False):
    if prior is G_PRIOR:
        bins = _binset(cal=G_CAL, dirs=_trunk_dirs(), weight=30.0)
    else:
        bins = _warm_trunk() if warm else _trunk_bins()
    pt, ps, w, mean, cov, dt, group = _inputs(bins, prior)
    th = F._map_fit(pt.copy(), pt, ps, mean, cov, w, free=free, dt=dt, group=group)[0]
    return th, pt, ps, w, mean, cov, dt, group


@pytest.mark.parametrize('label, prior, scale', [
    ('nominal prior', PRIOR, 1.0), ('narrow z prior', NARROW, 1.0),
    ('noise scaled', NARROW, 2.5), ('sharp: the neighbours cut', WIDE_Z, 1.0),
    ('a map in g', G_PRIOR, 1.0)])
def test_profile_visits_from_the_map_outward_and_mixes_the_points(monkeypatch, label, prior,
                                                                  scale):
    th, pt, ps, w, mean, cov, _, _ = _profile_case(prior)
    free = np.arange(6)
    (mu, post, points), calls = _spied_profile(monkeypatch, 2, th, pt, ps, scale, mean, cov, w,
                                               free=free)
    want_mu, want_cov, n, visited, wk = _expected_profile(calls, 2, th, pt, ps, scale, free,
                                                          free)
    assert points == n == len(visited)
    np.testing.assert_allclose(mu, want_mu, rtol=1e-12)
    np.testing.assert_allclose(post, want_cov, rtol=1e-10, atol=1e-15)
    np.testing.assert_array_equal(post, post.T)
    if label == 'sharp: the neighbours cut':   # both neighbours of the MAP's point cut
        assert n == 3 and max(wk) > 1.0 - 1e-8
    if label == 'narrow z prior':
        assert n >= 8                          # many points weigh
    if label == 'noise scaled':                # the data cost over the scale: wider
        one = F._profile(2, th, pt, ps, 1.0, mean, cov, w, free=free)
        assert post[2, 2] > 1.5 * one[1][2, 2]


def test_profile_default_free_and_rep_are_every_parameter(monkeypatch):
    th, pt, ps, w, mean, cov, _, _ = _profile_case(NARROW, free=None)
    every = np.arange(9)
    (mu, post, points), calls = _spied_profile(monkeypatch, 2, th, pt, ps, 1.0, mean, cov, w)
    want_mu, want_cov, n, _, _ = _expected_profile(calls, 2, th, pt, ps, 1.0, every, every)
    assert post.shape == (9, 9) and points == n
    np.testing.assert_allclose(mu, want_mu, rtol=1e-12)
    np.testing.assert_allclose(post, want_cov, rtol=1e-10, atol=1e-15)
    explicit = F._profile(2, th, pt, ps, 1.0, mean, cov, w, free=every, rep=every)
    np.testing.assert_array_equal(explicit[0], mu)
    np.testing.assert_array_equal(explicit[1], post)


def test_profile_of_banded_bins_fits_each_point_at_the_bins_temperatures(monkeypatch):
    free = np.asarray(MODELS[WARM])
    th, pt, ps, w, mean, cov, dt, group = _profile_case(NARROW, free=free, warm=True)
    assert F._horizontal_axis(th, mean, w) == 2
    rep = reported(free)
    (mu, post, points), calls = _spied_profile(monkeypatch, 2, th, pt, ps, 1.0, mean, cov, w,
                                               free=free, rep=rep, dt=dt, group=group)
    want_mu, want_cov, n, _, _ = _expected_profile(calls, 2, th, pt, ps, 1.0, free, rep, dt,
                                                   group)
    assert points == n >= 3
    np.testing.assert_allclose(mu, want_mu, rtol=1e-12)
    np.testing.assert_allclose(post, want_cov, rtol=1e-10, atol=1e-15)
    # x's and y's offset slopes are seen in first order (z's, horizontal, in second)
    np.testing.assert_allclose(mu[9:11], SLOPE_A[:2], atol=0.03)


@pytest.mark.parametrize('fault', ['nan offset', 'inf offset', 'sign-flipped gain',
                                   'zero gain'])
def test_profile_leaves_out_a_diverged_point_and_goes_on(monkeypatch, fault):
    """The MAP's neighbour on one side diverges: it is left out, and the points beyond it
    are still visited (from the MAP's fit, their neighbour being gone)."""
    th, pt, ps, w, mean, cov, _, _ = _profile_case(NARROW)
    free = np.arange(6)
    (_, _, clean), _ = _spied_profile(monkeypatch, 2, th, pt, ps, 1.0, mean, cov, w, free=free)
    values = pt[2] + ps[2] * np.linspace(-4.0, 4.0, 17)
    centre = int(np.argmin(np.abs(values - th[2])))
    bad_k = centre + 1

    def replace(k, out):
        if k != bad_k:
            return out
        t = out[0].copy()
        if fault == 'nan offset':
            t[0] = np.nan
        elif fault == 'inf offset':
            t[1] = np.inf
        elif fault == 'sign-flipped gain':
            t[4] = -t[4]
        else:
            t[5] = 0.0
        return (t,) + tuple(out[1:])
    (mu, post, points), calls = _spied_profile(monkeypatch, 2, th, pt, ps, 1.0, mean, cov, w,
                                               free=free, replace=replace)
    want_mu, want_cov, n, visited, _ = _expected_profile(calls, 2, th, pt, ps, 1.0, free, free)
    assert bad_k in visited and bad_k + 1 in visited
    assert points == n == clean - 1
    np.testing.assert_allclose(mu, want_mu, rtol=1e-12)
    assert np.all(np.isfinite(mu)) and np.all(np.isfinite(post))


def test_profile_leaves_one_side_and_goes_on_with_the_other(monkeypatch):
    """The MAP's neighbour below weighs nothing (its cost made 1000 higher): the points
    below it are skipped, those above are still visited until their own weight falls."""
    th, pt, ps, w, mean, cov, _, _ = _profile_case(NARROW)
    free = np.arange(6)
    values = pt[2] + ps[2] * np.linspace(-4.0, 4.0, 17)
    centre = int(np.argmin(np.abs(values - th[2])))

    def replace(k, out):
        return out[:3] + (out[3] + 1000.0,) if k == centre - 1 else out
    (mu, post, points), calls = _spied_profile(monkeypatch, 2, th, pt, ps, 1.0, mean, cov, w,
                                               free=free, replace=replace)
    want_mu, want_cov, n, visited, _ = _expected_profile(calls, 2, th, pt, ps, 1.0, free, free)
    assert min(visited) == centre - 1 and max(visited) >= centre + 3
    assert points == n
    np.testing.assert_allclose(mu, want_mu, rtol=1e-12)


# -- fit_bins: what it is given and what it reports -----------------------------------------------
def _spied_fit_bins(monkeypatch, *args, **kw):
    """Return ``(fit_bins' map, the _map_fit calls it made: (args, kwargs, result))``."""
    calls = []
    real = F._map_fit

    def spy(*a, **k):
        out = real(*a, **k)
        calls.append((a, k, out))
        return out
    monkeypatch.setattr(F, '_map_fit', spy)
    try:
        cal = F.fit_bins(*args, **kw)
    finally:
        monkeypatch.setattr(F, '_map_fit', real)
    return cal, calls


def test_fit_bins_takes_the_priors_spreads_and_source_from_its_arguments():
    bins = _binset(weight=50.0)
    info = F.fit_bins(bins, PRIOR, model='offset+gain', gain_std=0.05).info
    np.testing.assert_array_equal(info['prior_gain_sd'], [0.05, 0.05, 0.05])
    np.testing.assert_array_equal(info['prior_offset_sd_g'], [0.3, 0.3, 0.3])
    assert info['prior_source'] == 'config'
    info = F.fit_bins(bins, PRIOR, model='offset+gain', gain_std=[0.05, 0.06, 0.07],
                      prior_source='bench').info
    np.testing.assert_array_equal(info['prior_gain_sd'], [0.05, 0.06, 0.07])
    assert info['prior_source'] == 'bench'
    info = F.fit_bins(bins, PRIOR, model='offset+gain', prior_source='a saved map').info
    assert info['prior_source'] == 'a saved map'
    np.testing.assert_array_equal(info['prior_gain_sd'], [0.1, 0.1, 0.1])
    assert F.fit_bins(bins, PRIOR, model='offset+gain').info['prior_source'] == 'test prior'


def test_fit_bins_without_bins_says_why_it_is_the_prior():
    info = F.fit_bins(BinSet(6, 1.0), PRIOR).info
    assert info['model'] == {'chosen': 'prior', 'reason': 'no still window in the bins'}


def test_fit_bins_starts_at_the_given_start(monkeypatch):
    """A start in any shape is read flat, its first values over the prior's mean."""
    bins = _binset(weight=50.0)
    start = np.array([[130.0, 125.0, 132.0], [24.0, 22.0, 24.0]])
    cal, calls = _spied_fit_bins(monkeypatch, bins, PRIOR, model='offset+gain', start=start)
    pt, _ = _full(PRIOR)
    want = pt.copy()
    want[:6] = start.reshape(-1)
    np.testing.assert_array_equal(calls[0][0][0], want)
    assert cal.method == 'gravity'
    np.testing.assert_allclose(cal.offset, TRUE.offset, atol=0.01)
    # a longer start (a previous fit with its cross-axis terms): only what the model frees
    cal, calls = _spied_fit_bins(monkeypatch, bins, PRIOR, model='offset+gain',
                                 start=np.r_[start.reshape(-1), 0.01, 0.02, 0.03, 9.0])
    np.testing.assert_array_equal(calls[0][0][0], want)


def test_fit_bins_reports_the_error_before_on_the_given_vectors():
    bins = _binset(weight=50.0)
    vec = TRUE.inverse(DIRS * 1.01)
    info = F.fit_bins(bins, PRIOR, vectors=vec, model='offset+gain').info
    assert info['error_before_g'] == pytest.approx(calibration_error(vec, NOMINAL), rel=1e-12)
    assert info['error_before_g'] != pytest.approx(bins_error(bins, NOMINAL), rel=1e-3)


def _cross_bins():
    """Bins through TRUE with symmetric cross-axis terms S: x = (I + S) g."""
    s = np.array([[0.0, 0.01, -0.008], [0.01, 0.0, 0.006], [-0.008, 0.006, 0.0]])
    bins = BinSet(6, 1.0)
    for k, g in enumerate(DIRS):
        bins.weight[k] = 50.0
        bins.count[k] = 50
        bins.mean[k] = TRUE.offset + TRUE.sensitivity * ((np.eye(3) + s) @ g)
    return bins


def test_fit_bins_reports_the_cross_axis_terms_of_its_fit():
    bins = _cross_bins()
    cal = F.fit_bins(bins, PRIOR, model='offset+gain+cross')
    pt, ps, w, mean, cov, _, _ = _inputs(bins)
    free = np.asarray(MODELS['offset+gain+cross'])
    theta, di, r, _ = F._map_fit(pt.copy(), pt, ps, mean, cov, w, free=free)
    scale = F._noise_scale(r, w)
    post = F.posterior_covariance(di, ps, scale)
    info = cal.info
    assert len(info['cross_axis_xy_xz_yz']) == 3 and len(info['cross_axis_sd']) == 3
    np.testing.assert_allclose(info['cross_axis_xy_xz_yz'], theta[6:9], rtol=1e-12)
    # the model's first order in S and the prior's pull: within 10 % of the terms
    np.testing.assert_allclose(info['cross_axis_xy_xz_yz'], [0.01, -0.008, 0.006], rtol=0.1)
    np.testing.assert_allclose(info['cross_axis_sd'], np.sqrt(np.diag(post)[6:9]), rtol=1e-12)
    cov6 = np.array(info['covariance'])
    assert cov6.shape == (6, 6)
    np.testing.assert_allclose(cov6, post[:6, :6], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(cal.offset, theta[:3], rtol=1e-12)
    assert cal.method == 'gravity'


def test_fit_bins_identifies_an_axis_only_when_offset_and_gain_are_learned():
    """Offsets only: the offsets are learned, the gains stay at the prior (learned 0)."""
    bins = _binset(cal=CalibrationMap(TRUE.offset, NOMINAL.sensitivity), weight=50.0)
    cal = F.fit_bins(bins, PRIOR, model='offset')
    learned = np.array(cal.info['learned'])
    assert np.all(learned[:3] > 0.9) and np.all(learned[3:] == 0.0)
    assert cal.identified == (False, False, False)
    assert cal.method == 'gravity'
    full = F.fit_bins(bins, PRIOR, model='offset+gain')
    assert full.identified == (True, True, True)


def test_fit_bins_evidence_uses_the_noise_scale(monkeypatch):
    """Bins off the sphere (scale > 1): the richest model's log evidence is Laplace's
    with the scaled posterior; the model's reason is choose's."""
    rng = np.random.default_rng(8)
    bins = _binset(weight=50.0, shift=rng.normal(0.0, 0.02, DIRS.shape[0]))
    cal, calls = _spied_fit_bins(monkeypatch, bins, PRIOR)
    pt, ps, w, mean, cov, _, _ = _inputs(bins)
    free = np.asarray(MODELS['offset+gain+cross'])
    th, di, r, dc = calls[0][2]
    scale = F._noise_scale(r, w)
    assert scale > 2.0 and cal.info['noise_scale'] == scale
    post = F.posterior_covariance(di[np.ix_(free, free)], ps[free], scale)
    ev = cal.info['model']['log_evidence']
    assert ev['offset+gain+cross'] == pytest.approx(
        log_evidence(dc, scale, th, pt, ps, post, free), rel=1e-12)
    assert ev['offset'] == pytest.approx(ev['offset+gain+cross'] + savage_dickey(
        th, post, pt, ps, free, [3, 4, 5, 6, 7, 8]), rel=1e-12)
    chosen, why = choose(ev)
    assert cal.info['model']['chosen'] == chosen and cal.info['model']['reason'] == why


@pytest.mark.parametrize('units', ['counts', 'g'])
def test_fit_bins_refits_a_chosen_nested_model_from_the_conditional_mean(monkeypatch, units):
    """'auto' on bins 10 mg off the sphere at random (no cross-axis terms, but the richest
    fit's are a few 1e-3) chooses offset+gain: it is fitted again from the richest
    posterior conditioned on the cross terms at their prior means (0), for
    NESTED_ITERATIONS steps at tol 1e-7, and the published map is that fit's."""
    shift = np.random.default_rng(1).normal(0.0, 0.01, DIRS.shape[0])
    bins, prior = ((_binset(weight=50.0, shift=shift), PRIOR) if units == 'counts' else
                   (_binset(cal=G_CAL, weight=50.0, shift=shift), G_PRIOR))
    cal, calls = _spied_fit_bins(monkeypatch, bins, prior)
    assert cal.info['model']['chosen'] == 'offset+gain'
    assert len(calls) == 2          # the richest, the nested (no axis is horizontal)
    pt, ps, w, mean, cov, _, _ = _inputs(bins, prior)
    free = np.asarray(MODELS['offset+gain+cross'])
    keep = np.asarray(MODELS['offset+gain'])
    theta, di, r, _ = calls[0][2]
    post = F.posterior_covariance(di[np.ix_(free, free)], ps[free], F._noise_scale(r, w))
    f, c = np.arange(6), np.arange(6, 9)
    shift = post[np.ix_(f, c)] @ np.linalg.solve(post[np.ix_(c, c)], pt[c] - theta[c])
    assert np.max(np.abs(theta[6:9])) > 3e-3 and np.max(np.abs(shift / ps[:6])) > 5e-5
    start = pt.copy()
    start[keep] = theta[keep] + shift
    a, k, out = calls[1]
    np.testing.assert_allclose(a[0], start, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(a[1], pt)
    np.testing.assert_array_equal(k['free'], keep)
    assert (k['tol'], k['max_iter'], k['dt'], k['group']) == (1e-7, F.NESTED_ITERATIONS,
                                                              None, None)
    np.testing.assert_array_equal(cal.offset, out[0][:3])
    np.testing.assert_array_equal(cal.sensitivity, out[0][3:6])
    np.testing.assert_array_equal(out[0][6:9], 0.0)
    # the polished point is the nested model's MAP (to 1e-5 prior sd)
    alone = F._map_fit(pt.copy(), pt, ps, mean, cov, w, free=keep)[0]
    assert np.max(np.abs(out[0] - alone) / ps) < 1e-5
    assert cal.info['cross_axis_xy_xz_yz'] == [0.0, 0.0, 0.0]


def test_fit_bins_profiles_an_axis_horizontal_under_the_prior_only():
    """z reaches 0.51 g under the fit but 0.41 g under the prior's mean (its gain 20 %
    under the prior's): judged under the prior, z is profiled."""
    a = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
    dirs = np.stack([np.cos(a), np.sin(a), 0.6 * np.sin(3.0 * a)], 1)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    cal = CalibrationMap([129.0, 127.0, 128.0], NOMINAL.sensitivity * np.array([1.02, 0.98, 0.8]))
    bins = _binset(cal=cal, dirs=dirs, weight=30.0)
    pt, ps, w, mean, cov, _, _ = _inputs(bins)
    th = F._map_fit(pt.copy(), pt, ps, mean, cov, w, free=np.arange(6))[0]
    assert F._horizontal_axis(th, mean, w) is None and F._horizontal_axis(pt, mean, w) == 2
    got = F.fit_bins(bins, PRIOR, model='offset+gain')
    assert got.info['profiled_axis'] == 'z' and got.info['profile_points'] >= 2
    mu, post, n = F._profile(2, th, pt, ps, 1.0, mean, cov, w, free=np.arange(6))
    np.testing.assert_allclose(got.offset, mu[:3], rtol=1e-12)
    assert got.info['profile_points'] == n


# -- fit_bins with temperature bands ------------------------------------------------------------
def _assert_info_equal(got, want):
    assert set(got) == set(want)
    for key, value in want.items():
        if value is None or isinstance(value, (bool, str)):
            assert got[key] == value, key
        else:
            np.testing.assert_allclose(got[key], value, rtol=1e-12, atol=1e-15, err_msg=key)


@pytest.mark.parametrize('model', [WARM, 'offset+gain+cross+temperature'])
def test_fit_bins_with_bands_fits_the_slopes_at_the_bins_temperatures(monkeypatch, model):
    """Three bands of 14 directions through TRUE with offset and gain slopes: the fit is
    the grouped MAP at each bin's temperature, its scale the grouped quadratic form's, its
    report the slopes (temperature_info), the error after at the bins' temperatures."""
    bins = _warm_bins()
    cal, calls = _spied_fit_bins(monkeypatch, bins, PRIOR, model=model)
    pt, ps, w, mean, cov, dt, group = _inputs(bins)
    assert pt.size == 15 and group.max() == DIRS.shape[0] - 1
    free = np.asarray(MODELS[model])
    theta, di, r, dc = F._map_fit(pt.copy(), pt, ps, mean, cov, w, free=free, dt=dt,
                                  group=group)
    assert len(calls) == 1
    np.testing.assert_array_equal(calls[0][2][0], theta)
    np.testing.assert_array_equal(calls[0][1]['dt'], dt)
    np.testing.assert_array_equal(calls[0][1]['group'], group)
    scale = F._noise_scale_q(2.0 * dc, r.size)
    rep = reported(free)
    post = F.consider_covariance(di[np.ix_(rep, rep)], ps[rep], scale, F._member(rep, free))
    info = cal.info
    assert cal.method == 'gravity' and info['model']['chosen'] == model
    np.testing.assert_allclose(cal.offset, theta[:3], rtol=1e-12)
    np.testing.assert_allclose(cal.sensitivity, theta[3:6], rtol=1e-12)
    assert info['noise_scale'] == pytest.approx(scale, rel=1e-12)
    np.testing.assert_allclose(info['covariance'], post[:6, :6], rtol=1e-12, atol=1e-15)
    assert np.array(info['covariance']).shape == (6, 6)
    _assert_info_equal(info['temperature'], temperature_info(theta, post, rep, 25.0))
    assert info['temperature']['used'] is True
    np.testing.assert_allclose(info['temperature']['offset_slope_counts_per_degc'], SLOPE_A,
                               atol=0.03)
    after = bins_error(bins, CalibrationMap(theta[:3], theta[3:6]), theta)
    assert info['error_after_g'] == pytest.approx(after, rel=1e-12)
    assert info['error_after_g'] != pytest.approx(
        bins_error(bins, CalibrationMap(theta[:3], theta[3:6])), rel=0.1)
    assert info['error_before_g'] == pytest.approx(bins_error(bins, NOMINAL), rel=1e-12)
    rms = float(np.sqrt(np.sum(w * r ** 2) / np.sum(w)))
    assert info['rms_residual_g'] == pytest.approx(rms, rel=1e-12)
    post_f = F.posterior_covariance(di[np.ix_(free, free)], ps[free], scale)
    assert info['model']['log_evidence'][model] == pytest.approx(
        log_evidence(dc, scale, theta, pt, ps, post_f, free), rel=1e-12)
    cross = 'cross' in model
    assert len(info['cross_axis_xy_xz_yz']) == 3 and len(info['cross_axis_sd']) == 3
    if cross:
        np.testing.assert_allclose(info['cross_axis_xy_xz_yz'], theta[6:9], rtol=1e-12)
        at = [list(rep).index(k) for k in (6, 7, 8)]
        np.testing.assert_allclose(info['cross_axis_sd'], np.sqrt(np.diag(post)[at]),
                                   rtol=1e-12)


def test_fit_bins_with_bands_scales_the_noise_by_the_grouped_form(monkeypatch):
    """Without the slopes the banded bins misfit: the scale is the grouped quadratic
    form over the degrees of freedom, not the ungrouped chi-square."""
    bins = _warm_bins()
    cal, calls = _spied_fit_bins(monkeypatch, bins, PRIOR, model='offset+gain')
    _, _, w, _, _, dt, group = _inputs(bins)
    np.testing.assert_array_equal(calls[0][1]['group'], group)
    theta, di, r, dc = calls[0][2]
    b = r.size
    want = 2.0 * dc / (b - 6.0 * b / (b + 6.0))
    assert want > 3.0
    assert cal.info['noise_scale'] == pytest.approx(want, rel=1e-12)
    assert abs(F._noise_scale(r, w) / want - 1.0) > 0.1
    # a banded fit without a temperature model: the slopes are reported unused
    t = cal.info['temperature']
    assert t['used'] is False and t['offset_slope_counts_per_degc'] == [0.0, 0.0, 0.0]
    assert t['reference_degc'] == 25.0 and t['covariance_map_slopes'] is None


def test_fit_bins_auto_with_bands_chooses_among_the_temperature_models(monkeypatch):
    bins = _warm_bins()
    cal, calls = _spied_fit_bins(monkeypatch, bins, PRIOR)
    info = cal.info['model']
    assert list(info['log_evidence']) == ['offset+gain+cross+temperature', WARM,
                                          'offset+gain+cross', 'offset+gain', 'offset']
    assert info['chosen'] == WARM
    assert len(calls) == 2
    pt, ps, w, mean, cov, dt, group = _inputs(bins)
    for a, k, _ in calls:
        np.testing.assert_array_equal(k['dt'], dt)
        np.testing.assert_array_equal(k['group'], group)
    a, k, out = calls[1]
    np.testing.assert_array_equal(k['free'], MODELS[WARM])
    np.testing.assert_array_equal(cal.offset, out[0][:3])
    alone = F.fit_bins(bins, PRIOR, model=WARM)
    assert np.max(np.abs(cal.offset - alone.offset) / ps[:3]) < 1e-5
    assert np.max(np.abs(cal.sensitivity - alone.sensitivity) / ps[3:6]) < 1e-5
    t = cal.info['temperature']
    assert t['used'] is True
    np.testing.assert_allclose(t['offset_slope_counts_per_degc'], out[0][9:12], rtol=1e-12)
    after = bins_error(bins, CalibrationMap(out[0][:3], out[0][3:6]), out[0])
    assert cal.info['error_after_g'] == pytest.approx(after, rel=1e-12)


def test_fit_bins_uses_temperature_only_with_more_than_one_band():
    two = _warm_bins(temps=(-2.0, 2.0))
    assert two.bands == 2
    assert 'temperature' in F.fit_bins(two, PRIOR).info
    assert F.fit_bins(two, PRIOR, model=WARM).info['temperature']['used'] is True
    # one band with temperatures set: no temperature model
    one = _binset(weight=50.0, temperature=True)
    assert one.bands == 1 and one.temperature is not None
    with pytest.raises(ValueError, match='needs a temperature input'):
        F.fit_bins(one, PRIOR, model=WARM)
    cal = F.fit_bins(one, PRIOR)
    assert 'temperature' not in cal.info and len(cal.info['model']['log_evidence']) == 3
    # bands without temperatures: none either
    bare = _warm_bins()
    bare.temperature = None
    with pytest.raises(ValueError, match='needs a temperature input'):
        F.fit_bins(bare, PRIOR, model=WARM)
    cal = F.fit_bins(bare, PRIOR, model='offset+gain')
    assert 'temperature' not in cal.info


def test_fit_bins_with_bands_profiles_a_horizontal_axis_at_the_bins_temperatures():
    bins = _warm_trunk()
    cal = F.fit_bins(bins, NARROW, model=WARM)
    pt, ps, w, mean, cov, dt, group = _inputs(bins, NARROW)
    free = np.asarray(MODELS[WARM])
    theta, di, r, dc = F._map_fit(pt.copy(), pt, ps, mean, cov, w, free=free, dt=dt,
                                  group=group)
    scale = F._noise_scale_q(2.0 * dc, r.size)
    rep = reported(free)
    mu, post, n = F._profile(2, theta, pt, ps, scale, mean, cov, w, free=free, rep=rep, dt=dt,
                             group=group)
    assert cal.info['profiled_axis'] == 'z' and cal.info['profile_points'] == n >= 3
    np.testing.assert_allclose(cal.offset, mu[:3], rtol=1e-12)
    np.testing.assert_allclose(cal.info['covariance'], post[:6, :6], rtol=1e-12, atol=1e-15)
    _assert_info_equal(cal.info['temperature'], temperature_info(mu, post, rep, 25.0))


def test_contradiction_calls_a_zero_sensitivity_diverged():
    """A sensitivity of exactly 0 has no sign: the fit diverged (a product of 0 is not > 0)."""
    th = PRIOR.theta.copy()
    th[4] = 0.0
    assert F._contradiction(th, PRIOR, 0.0) == ('the fit diverged (non-finite or '
                                                'sign-flipped sensitivity)')
    th[4] = 1e-300                  # positive: not diverged, but far from the prior
    assert F._contradiction(th, PRIOR, 0.0).startswith('sensitivity y 10.0 prior sd')


def test_map_fit_at_a_stationary_start_evaluates_nothing_more(monkeypatch):
    """Six faces exactly on the sphere of the prior's map (offsets 128, 32 counts per g:
    every residual exactly 0) and the start at the prior's mean: the gradient is exactly
    0, so is the predicted gain, and even at tol 0 no trial is evaluated (0 <= 0)."""
    cal = CalibrationMap([128.0, 128.0, 128.0], [32.0, 32.0, 32.0])
    prior = Prior(cal, np.full(3, 0.3), np.full(3, 0.1), 'exact')
    bins = _binset(cal=cal, dirs=DIRS[:6], weight=50.0)
    pt, ps, w, mean, cov, _, _ = _inputs(bins, prior)
    np.testing.assert_array_equal(_residuals(pt, mean, cov)[0], 0.0)
    _, _, _, _, events = _reference_fit(pt, pt, ps, mean, cov, w, tol=0.0)
    assert events == [('gain', 0.0, 0.0)]
    (theta, _, r, cost), seen = _spied_fit(monkeypatch, pt.copy(), pt, ps, mean, cov, w,
                                           tol=0.0)
    assert len(seen) == 1 and cost == 0.0
    np.testing.assert_array_equal(theta, pt)
    np.testing.assert_array_equal(r, 0.0)


def test_profile_goes_on_past_a_point_weighing_exactly_the_cut_off(monkeypatch):
    """A side is left once a point weighs LESS than e^-20 of the best: the MAP's neighbour
    above made to weigh exactly e^-20 of it (its cost set to the float that gives
    logw == best - 20) does not end its side."""
    th, pt, ps, w, mean, cov, _, _ = _profile_case(NARROW)
    free = np.arange(6)
    values = pt[2] + ps[2] * np.linspace(-4.0, 4.0, 17)
    centre = int(np.argmin(np.abs(values - th[2])))
    held = ps.copy()
    held[2] = ps[2] * 1e-6
    best = []

    def parts(out):
        post = F.consider_covariance(out[1][np.ix_(free, free)], held[free], 1.0,
                                     F._member(free, free))
        logdet = np.linalg.slogdet(post / np.outer(held[free], held[free]))[1]
        return 0.5 * float(np.sum(((out[0][free] - pt[free]) / ps[free]) ** 2)), logdet

    def replace(k, out):
        prior_cost, logdet = parts(out)
        if k == centre:
            best.append(-out[3] / 1.0 - prior_cost + 0.5 * logdet)
        if k != centre + 1:
            return out
        target = best[0] - F.PROFILE_CUTOFF
        cost = -(target + prior_cost - 0.5 * logdet)
        for _ in range(200):
            got = -cost / 1.0 - prior_cost + 0.5 * logdet
            if got == target:
                return out[:3] + (cost,)
            cost = np.nextafter(cost, np.inf if got > target else -np.inf)
        raise AssertionError('no cost gives the cut-off exactly')
    (mu, _, points), calls = _spied_profile(monkeypatch, 2, th, pt, ps, 1.0, mean, cov, w,
                                            free=free, replace=replace)
    assert calls[0][0] == centre and calls[1][0] == centre + 1
    want_mu, _, n, visited, _ = _expected_profile(calls, 2, th, pt, ps, 1.0, free, free)
    assert centre + 2 in visited and points == n
    np.testing.assert_allclose(mu, want_mu, rtol=1e-12)
