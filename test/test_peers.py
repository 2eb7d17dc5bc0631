"""bench/peers.py's port of GGIR's g.calibrate: what it answers and when it refuses."""
import importlib.util
import pathlib

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location('peers', REPO / 'bench' / 'peers.py')
peers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(peers)

RATE = 20.0
OFFSET_G = np.array([0.04, -0.03, 0.05])
GAIN = np.array([1.03, 0.97, 1.02])


def _poses(directions, seconds_each, rng):
    """Still poses (10 s epochs aligned) in g as a miscalibrated sensor reads them."""
    n = int(seconds_each * RATE)
    still = np.repeat(directions, n, axis=0) + rng.normal(0, 0.003, (len(directions) * n, 3))
    return still * GAIN + OFFSET_G


def _unit(rng, k, upper=False):
    u = rng.normal(size=(k, 3))
    if upper:
        u[:, 2] = np.abs(u[:, 2]) + 0.5  # z never points down (a trunk sensor)
    return u / np.linalg.norm(u, axis=1)[:, None]


def test_ggir_port_recovers_the_map_on_a_covered_sphere():
    rng = np.random.default_rng(3)
    acc = _poses(_unit(rng, 400), 20.0, rng)   # 400 poses x 20 s: 2.2 h
    out = peers.ggir_calibrate(acc, RATE)       # as shipped: whole hours, coverage met
    assert out['status'] == 'ok', out
    assert 'possibly not good enough' in out['qc']   # GGIR wants more than 168 h for "done"
    g = peers.apply_answer(out, acc[:2000])
    truth = (acc[:2000] - OFFSET_G) / GAIN
    assert np.abs(g - truth).max() < 0.004


def test_ggir_port_refuses_as_shipped_and_answers_forced():
    rng = np.random.default_rng(4)
    short = _poses(_unit(rng, 100), 20.0, rng)  # 33 min: no whole hour
    assert peers.ggir_calibrate(short, RATE)['status'] == 'refused'
    assert peers.ggir_calibrate(short, RATE, forced=peers.FORCED_LADDER[0])['status'] == 'ok'
    half = _poses(_unit(rng, 400, upper=True), 20.0, rng)  # 2.2 h, z never below 0 g
    shipped = peers.ggir_calibrate(half, RATE)
    assert shipped['status'] == 'refused' and 'sides of the sphere' in shipped['reason']
    forced = peers._forced(peers.ggir_calibrate, half, RATE)
    assert forced['status'] == 'ok' and forced['step'] == 0


def test_ggir_port_needs_still_epochs():
    rng = np.random.default_rng(5)
    moving = rng.normal(0, 0.3, (int(2 * 3600 * RATE), 3)) + np.array([0, 0, 1.0])
    out = peers._forced(peers.ggir_calibrate, moving, RATE)
    assert out['status'] == 'refused' and out['step'] is None
    assert peers.apply_answer(out, moving) is None
