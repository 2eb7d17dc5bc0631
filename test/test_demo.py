"""``accel-selfcal demo``: the whole chain on a short stretch of the showcase, and its helpers.

The end-to-end tests run the real emulator, driver, calibrator and bridge (a subprocess
for the command line, in-process for the thread check) on the first 30 s (600 samples)
of the showcase: ``bags/showcase`` when it is there, else the simulator's.
"""
import io
import json
import math
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from accel_selfcal.demo_status import format_status, format_summary, LiveError, StatusWriter

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DURATION_S = 30
SAMPLES = 600


def _demo(*args, timeout=60):
    """Run ``python -m accel_selfcal demo ARGS`` (conftest's LOCALHOST and domain)."""
    return subprocess.run([sys.executable, '-m', 'accel_selfcal', 'demo', *args],
                          cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def _finite_list(values, length=3):
    return len(values) == length and all(math.isfinite(v) for v in values)


# -- end to end --------------------------------------------------------------------------
@pytest.mark.ros
@pytest.mark.pty
def test_demo_json_loses_nothing_and_writes_the_plot(tmp_path):
    plot = tmp_path / 'demo.png'
    res = _demo('--duration', str(DURATION_S), '--json', '--plot', str(plot))
    assert res.returncode == 0, res.stderr[-2000:]
    lines = [line for line in res.stdout.splitlines() if line.strip()]
    assert len(lines) == 1, res.stdout          # exactly one JSON object, nothing else
    out = json.loads(lines[0])
    s = out['samples']
    assert s['requested'] == SAMPLES
    # every served sample was published by the driver, received by the calibrator and
    # seen calibrated, with its activity flag (from the stamped windows; accel/active
    # itself comes on change: the state at start, then each change)
    assert s['served'] == s['published_raw'] == s['received'] == s['calibrated'] == SAMPLES
    assert s['lost'] == 0 and s['unpaired_stamps'] == 0
    assert 1 <= s['active_flags'] < SAMPLES and s['activity_windows'] >= SAMPLES // 100
    assert out['timing']['sim_s'] == pytest.approx(DURATION_S)
    live = out['calibrations']['live calibrator']
    assert _finite_list(live['offset']) and _finite_list(live['sensitivity'])
    assert all(v > 0 for v in live['sensitivity'])
    methods = out['evaluation']['methods']
    err = methods['streaming']['error_vs_truth_g']
    assert err is not None and 0.0 <= err < methods['nominal']['error_vs_truth_g']
    assert out['plot'] == str(plot)
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    import matplotlib.image as mpimg
    assert mpimg.imread(plot).shape[:2] == (1500, 1300)  # the five-panel figure
    low = res.stderr.lower()
    assert 'traceback' not in low and 'rclerror' not in low and 'exception' not in low
    assert 'sim ' in res.stderr                 # the status line went to stderr


@pytest.mark.ros
@pytest.mark.pty
def test_run_demo_in_process_prints_a_summary_and_leaves_no_thread(tmp_path, monkeypatch):
    from figcheck import assert_png_shows_the_panels, legend_texts
    from accel_selfcal.plots import evaluation_figure
    from accel_selfcal.tools import demo
    from accel_selfcal.tools.demo import load_demo_recording, run_demo, truncate
    drawn = []
    view = demo.demo_view
    monkeypatch.setattr(demo, 'demo_view', lambda *a: drawn.append(view(*a)) or drawn[-1])

    before = set(threading.enumerate())
    recording, source = load_demo_recording()
    recording = truncate(recording, 20.0)
    stream = io.StringIO()
    status = StatusWriter(stream, tty=True, interval_s=0.0)
    summary = run_demo(recording, source=source, plot=str(tmp_path / 'p.png'),
                       status=status, method='gietzelt2008')
    left = [t for t in threading.enumerate() if t not in before and t.is_alive()]
    assert left == [], left
    assert summary['samples']['lost'] == 0 and summary['samples']['calibrated'] == 400
    assert '\r' in stream.getvalue() and stream.getvalue().endswith('\n')
    text = format_summary(summary)
    assert 'live calibrator' in text and 'lost' in text and str(tmp_path / 'p.png') in text
    json.dumps(summary, allow_nan=False)        # JSON-ready, no NaN
    # the plot: the live output with the spread its messages stated, the floor, the factory
    (ev,) = drawn
    sd = ev.output_sd_g['live calibrator']
    assert sd.shape == (400,) and np.all(np.isfinite(sd)) and np.all(sd > 0)
    assert ev.floor_g is not None and ev.floor_g.shape == (400, 3)
    fig = evaluation_figure(ev)
    live = fig.axes[2]
    assert live.get_yscale() == 'log'
    assert [t.split(':')[0] for t in legend_texts(live)] == [
        'posterior', 'live calibrator', 'floor', 'factory']
    assert [t.split(':')[0] for t in legend_texts(fig.axes[1])] == [
        'floor', 'factory', 'live calibrator', 'gietzelt2008', 'gravity']
    assert_png_shows_the_panels(tmp_path / 'p.png', fig)


@pytest.mark.ros
def test_unreadable_bag_exits_2_with_one_line():
    res = _demo('--bag', '/nonexistent/bag', '--json', timeout=30)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1
    # --json: the failure as one JSON object on stdout
    assert json.loads(res.stdout) == {'error': res.stderr.strip(), 'exit_code': 2,
                                      'command': 'demo'}


@pytest.mark.parametrize('args', [['--speed', '-1'], ['--duration', '0'],
                                  ['--duration', 'nan'], ['--method', 'rotational']])
def test_bad_arguments_exit_2(args):
    from accel_selfcal import cli
    with pytest.raises(SystemExit) as exc:
        cli.main(['demo', *args])
    assert exc.value.code == 2


def test_truncate_keeps_the_first_samples():
    from accel_selfcal.tools.demo import truncate
    from accel_selfcal.zstar.emulator import synthetic_recording
    rec = synthetic_recording(n=500)
    short = truncate(rec, 2.0)
    assert len(short) == 40 and np.array_equal(short.raw, rec.raw[:40])
    assert len(short.labels) == 40 and short.truth_g.shape == (40, 3)
    assert len(truncate(rec, 1e6)) == 500 and len(truncate(rec, 1e-6)) == 1


# -- pure helpers --------------------------------------------------------------------------
def test_live_error_folds_in_complete_samples_in_any_order():
    rng = np.random.default_rng(1)
    n = 50
    cal, truth = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    live = LiveError(n)
    assert live.update() is None
    order = rng.permutation(n)
    for k in order[:30]:
        live.truth[k], live.has_truth[k] = truth[k], True
    for k in range(n):
        live.calibrated[k], live.has_calibrated[k] = cal[k], True
    first = live.update()
    prefix = 0
    while prefix < n and live.has_truth[prefix]:
        prefix += 1
    if prefix:
        assert first == pytest.approx(np.linalg.norm(cal[:prefix] - truth[:prefix],
                                                     axis=1).mean())
    for k in order[30:]:
        live.truth[k], live.has_truth[k] = truth[k], True
    assert live.finish() == pytest.approx(np.linalg.norm(cal - truth, axis=1).mean())
    assert live.count == n


def test_live_error_horizon_skips_a_lost_sample():
    live = LiveError(10)
    live.calibrated[:] = 1.0
    live.has_calibrated[:] = True
    live.has_truth[:] = True
    live.has_calibrated[2] = False            # lost
    assert live.update() == pytest.approx(math.sqrt(3))
    assert live.count == 2                     # stuck before the gap without a horizon
    live.update(horizon=8)
    assert live.count == 7
    live.finish()
    assert live.count == 9
    with pytest.raises(ValueError):
        LiveError(-1)


def test_live_error_ignores_non_finite_values():
    live = LiveError(2)
    live.calibrated[0] = np.nan
    live.has_calibrated[:] = live.has_truth[:] = True
    assert live.finish() == 0.0 and live.count == 1


def test_format_status_shows_every_field():
    line = format_status(12.5, 60.0, 480.0, True, [128.0, 127.5, 130.0], [23.0, 22.5, 24.0],
                         0.0123, lost=2)
    for part in ('12.5/60 s', '480 samples/s', 'ACTIVE', '128.0', '22.50', '0.012 g',
                 'LOST 2'):
        assert part in line
    line = format_status(0.0, 60.0, None, None, None, None, None)
    assert 'waiting' in line and 'no calibration yet' in line and 'LOST' not in line
    assert 'passive' in format_status(1, 2, float('nan'), False, None, None, float('inf'))
    assert '\n' not in line


def test_status_writer_in_place_on_a_tty_and_throttled_otherwise():
    now = [0.0]
    tty = io.StringIO()
    w = StatusWriter(tty, tty=True, clock=lambda: now[0])
    assert w.due()
    w.write('long line here')
    w.write('short')
    w.close()
    assert tty.getvalue() == '\rlong line here\rshort         \n'
    log = io.StringIO()
    w = StatusWriter(log, tty=False, clock=lambda: now[0])
    assert w.interval_s >= 1.0
    w.write('a')
    assert not w.due()
    now[0] += w.interval_s
    assert w.due()
    w.write('b')
    w.close()
    assert log.getvalue() == 'a\nb\n'
    off = io.StringIO()
    w = StatusWriter(off, enabled=False)
    w.write('x')
    w.close()
    assert off.getvalue() == '' and not w.due()


def test_format_summary_of_a_made_up_run():
    entry = {'error_vs_truth_g': 0.05, 'lying_error_g': 0.04,
             'per_label': {'walk': 0.06, 'lie': 0.04}, 'error': None}
    summary = {
        'source': 'made up', 'plot': '/tmp/x.png',
        'samples': {'requested': 10, 'served': 10, 'published_raw': 10, 'received': 10,
                    'calibrated': 9, 'lost': 1},
        'timing': {'sim_s': 0.45, 'real_s': 0.1, 'samples_per_s': 90.0, 'speedup': 4.5},
        'calibrations': {'live calibrator': {'offset': [1, 2, 3],
                                             'sensitivity': [4, 5, 6]},
                         'gravity': None},
        'evaluation': {'methods': {'streaming': entry, 'nominal': dict(entry, per_label=None),
                                   'gietzelt2008': {'error': 'no active data'}},
                       'detector': {'streaming_agreement_with_labels': 0.9,
                                    'agreement_with_labels': 0.95, 'sensitivity': 1.0,
                                    'specificity': 0.9}}}
    text = format_summary(summary)
    assert '1 lost' in text and 'live calibrator' in text and '0.060' in text
    assert 'no active data' in text and '90%' in text and '/tmp/x.png' in text
    walk = text.index('walk')
    lie = text.index('lie', text.index('lying') + 1)
    assert walk < lie                          # the paper's column order
    assert format_summary(dict(summary, evaluation=None, calibrations={}))
