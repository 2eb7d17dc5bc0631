"""Behaviour tests of the calibrator node that catch bench/mutations.py's node mutations.

They reuse the in-process harness of test_calibrator_node.py (one executor, bounded waits
on conditions).
"""
import json

import pytest
from test_calibrator_node import (base_overrides, counts_stream, harness_factory,  # noqa: F401
                                  PERIOD_NS, stamps)

pytestmark = pytest.mark.ros


def test_start_up_parameters_win_over_a_restored_state(harness_factory, tmp_path):  # noqa: F811
    """A restart with another threshold/window keeps the learned state but uses today's."""
    raw = counts_stream(200, seed=4)
    h1 = harness_factory(base_overrides(tmp_path))
    h1.feed(raw, stamps(len(raw)))
    h1.close()
    h2 = harness_factory(base_overrides(tmp_path, threshold=0.9, window_size=12))
    stats = h2.node._pipeline.stats()
    assert stats['samples'] == 200, 'the state was not restored'
    assert h2.node._pipeline.config.threshold == 0.9
    assert h2.node._pipeline.config.window_size == 12
    h2.feed(raw[:30], stamps(30, start=10 ** 12))
    det = h2.node._pipeline.detector
    assert det.threshold == 0.9 and det.window_size == 12


def test_structural_change_moves_the_state_aside(harness_factory, tmp_path):  # noqa: F811
    """A state saved with another horizon_windows is incompatible: moved aside, fresh start."""
    raw = counts_stream(200, seed=5)
    h1 = harness_factory(base_overrides(tmp_path))
    h1.feed(raw, stamps(len(raw)))
    h1.close()
    h2 = harness_factory(base_overrides(tmp_path, horizon_windows=5))
    assert list(tmp_path.glob('state.json.corrupt-*')), 'the state was not moved aside'
    assert h2.node._pipeline.stats()['samples'] == 0
    assert h2.node._pipeline.config.horizon_windows == 5


def test_small_step_back_dropped_large_one_is_a_clock_reset(harness_factory, tmp_path):  # noqa: F811,E501
    """A stamp a little back is dropped; one further back than a gap is a clock reset."""
    raw = counts_stream(8, seed=6)
    t = stamps(8)
    h = harness_factory(base_overrides(tmp_path))
    h.feed(raw[:5], t[:5])
    h.feed(raw[5:6], [t[4] - PERIOD_NS])            # 1 period back: dropped
    c = h.node.counters()
    assert c['backwards_stamp'] == 1 and c['published'] == 5
    h.feed(raw[6:7], [t[4] - 100 * 10 ** 9])          # 100 s back: the clock was reset
    c = h.node.counters()
    assert c['clock_reset'] == 1 and c['backwards_stamp'] == 1 and c['published'] == 6
    h.feed(raw[7:8], [t[4] - 100 * 10 ** 9 + PERIOD_NS])  # and the new clock goes on
    assert h.node.counters()['published'] == 7


def test_state_saved_periodically_without_shutdown(harness_factory, tmp_path):  # noqa: F811
    """save_period_s > 0 saves the state on a timer (no service call, no shutdown)."""
    raw = counts_stream(60, seed=7)
    state = tmp_path / 'state.json'
    h = harness_factory(base_overrides(tmp_path, save_period_s=0.2))
    h.feed(raw, stamps(len(raw)))
    h.wait(lambda: state.exists()
           and json.loads(state.read_text())['payload']['pipeline']['samples'] == 60,
           timeout=10.0, what='a periodic save with every sample')


def test_reset_service_forgets_what_was_learned(harness_factory, tmp_path):  # noqa: F811
    """~/reset_calibration starts over from the prior (samples counted from 0)."""
    from std_srvs.srv import Trigger
    raw = counts_stream(150, seed=8)
    h = harness_factory(base_overrides(tmp_path))
    h.feed(raw, stamps(len(raw)))
    assert h.node._pipeline.stats()['samples'] == 150
    client = h.peer.create_client(Trigger, '/accel_calibrator/reset_calibration')
    assert h.call(client, Trigger.Request()).success
    assert h.node._pipeline.stats()['samples'] == 0
    prior, _ = h.node.prior
    assert h.node.calibration == prior
