"""core/rotational.py by value on constructed recordings (from make mutate's survivors).

Noise-free integer plateaus (the poses) between alternating turns: the local spread is
exactly 0 inside a plateau and large within ``half`` samples of a turn, so every still run,
every label, every reading and every count is known exactly: ``[start + half, stop -
half)`` of each plateau, ``half = max(2, round(0.25 fs))``, a run kept when it is at least
``min_still_s * fs`` samples long. The spread rules themselves (the 25th and 10th
percentile floors, 3x, the tolerances) are pinned on designed spreads.
"""
import numpy as np
import pytest

from accel_selfcal.core import rotational
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.rotational import (_moving_std, _segments, _still_mask,
                                           calibrate_rotational, find_poses, POSES)

OFF = np.array([100.0, 130.0, 160.0])   # unequal per axis: a mid-range per axis, not overall
SENS = np.array([20.0, 22.0, 25.0])


def reading(pose, off=OFF, sens=SENS):
    g = np.zeros(3)
    g['xyz'.index(pose[0])] = 1.0 if pose.endswith('up') else -1.0
    return off + sens * g


def build(plateaus, turn=12, swing=40.0, centre=OFF):
    """Return (raw, bounds): plateaus of (vector, length) between alternating turns."""
    rows, bounds, pos = [], [], 0

    def add_turn():
        nonlocal pos
        sign = np.where(np.arange(turn) % 2 == 0, 1.0, -1.0)[:, None]
        rows.append(centre + swing * sign * np.ones(3))
        pos += turn
    add_turn()
    for vec, length in plateaus:
        rows.append(np.tile(np.asarray(vec, dtype=float), (length, 1)))
        bounds.append((pos, pos + length))
        pos += length
        add_turn()
    return np.vstack(rows), bounds


def expected_labels(n, bounds, kept, half):
    """Labels: the pose on [start + half, stop - half) of each kept plateau, '' elsewhere."""
    out = np.full(n, '', dtype=object)
    for pose, i in kept.items():
        a, b = bounds[i]
        out[a + half:b - half] = pose
    return out


def six(length=40, **kw):
    return [(reading(p, **kw), length) for p in POSES]


def test_moving_std_is_the_centred_window_std_clipped_at_the_ends():
    rng = np.random.default_rng(0)
    x = rng.integers(0, 4, (9, 3)).astype(float) * 0.25   # spreads under 1
    for half in (1, 2, 3, 5):
        want = [max(np.std(x[max(0, i - half):min(9, i + half + 1)], axis=0))
                for i in range(9)]
        np.testing.assert_allclose(_moving_std(x, half), want, rtol=1e-12, atol=1e-12)
    assert _moving_std(np.full((6, 3), 7.0), 2).tolist() == [0.0] * 6


def test_segments_are_the_runs_of_true():
    for mask, runs in (([1, 1, 0, 1], [(0, 2), (3, 4)]), ([0, 1], [(1, 2)]),
                       ([0, 0, 0], []), ([1, 1, 1], [(0, 3)]),
                       ([1, 0, 0, 1, 1, 0], [(0, 1), (3, 5)])):
        got = _segments(np.array(mask, dtype=bool))
        assert [(int(a), int(b)) for a, b in got] == runs


def test_still_mask_is_three_times_the_tenth_percentile(monkeypatch):
    spread = np.arange(1.0, 101.0)          # 10th percentile 10.9: still up to 32.7
    monkeypatch.setattr(rotational, '_moving_std', lambda x, half: spread)
    assert _still_mask(np.zeros((100, 3)), 2).tolist() == [True] * 32 + [False] * 68
    # the tolerance is 1e-9 of the input's magnitude (1 + max |x| = 1000 here)
    tol = 1e-9 * (1.0 + 999.0)
    values = np.array([1.0] * 60 + [3.0 + 0.5e-6, 3.0 * 1.0 + tol, 3.0 + 1.0005e-6, 50.0])
    monkeypatch.setattr(rotational, '_moving_std', lambda x, half: values)
    x = np.zeros((values.size, 3))
    x[0, 0] = -999.0
    assert _still_mask(x, 2).tolist() == [True] * 60 + [True, True, False, False]


def test_find_poses_labels_exactly():
    # fs 20: half 5, a run kept from 20 samples: a plateau of 30 gives a run of exactly 20
    plateaus = six(40)
    plateaus[0] = (reading('x_up'), 30)
    plateaus[3] = (reading('y_down'), 30)
    # x_up four times more: shorter (25), longer (35, kept), as long (35), shorter (28)
    plateaus += [(reading('x_up'), 35), (reading('x_up'), 35), (reading('x_up'), 28)]
    plateaus.insert(1, (reading('x_up'), 25))
    # a still run of 19 samples far out on x: too short to count, so it moves no mid-range
    plateaus.append((OFF + [3 * SENS[0], 0, 0], 29))
    raw, bounds = build(plateaus)
    kept = {'x_up': 7, 'x_down': 2, 'y_up': 3, 'y_down': 4, 'z_up': 5, 'z_down': 6}
    want = expected_labels(raw.shape[0], bounds, kept, 5)
    got = find_poses(raw)
    assert got.dtype == object and got.tolist() == want.tolist()
    assert find_poses(raw, 20.0, 1.0).tolist() == want.tolist()
    # min_still_s 1.05 (21 samples): y_down's 20-sample run is too short
    with pytest.raises(InsufficientDataError, match=r"lacks poses \['y_down'\]"):
        find_poses(raw, min_still_s=1.05)


def test_find_poses_at_other_rates():
    # fs 50: half round(12.5) = 12, runs from 50 samples; the 36-sample run far out does
    # not count (at fs 20 it would, and would move x's mid-range)
    plateaus = six(80) + [(OFF + [3 * SENS[0], 0, 0], 60)]
    raw, bounds = build(plateaus)
    kept = {p: i for i, p in enumerate(POSES)}
    assert find_poses(raw, 50).tolist() == expected_labels(raw.shape[0], bounds, kept,
                                                           12).tolist()
    cal = calibrate_rotational(raw, fs=50)
    np.testing.assert_array_equal(cal.offset, OFF)
    np.testing.assert_array_equal(cal.sensitivity, SENS)
    # fs 4: half max(2, round(1)) = 2, runs from 4 samples
    raw, bounds = build(six(20))
    assert find_poses(raw, 4).tolist() == expected_labels(raw.shape[0], bounds, kept,
                                                          2).tolist()
    # fs 10: half round(2.5) = 2; fs 14: half round(3.5) = 4
    raw, bounds = build(six(30))
    assert find_poses(raw, 10).tolist() == expected_labels(raw.shape[0], bounds, kept,
                                                           2).tolist()
    assert find_poses(raw, 14).tolist() == expected_labels(raw.shape[0], bounds, kept,
                                                           4).tolist()


def test_find_poses_in_g_with_readings_of_exactly_one():
    raw, bounds = build(six(40, off=np.zeros(3), sens=np.ones(3)), swing=0.5,
                        centre=np.zeros(3))
    kept = {p: i for i, p in enumerate(POSES)}
    assert find_poses(raw).tolist() == expected_labels(raw.shape[0], bounds, kept, 5).tolist()
    cal = calibrate_rotational(raw)
    assert cal.offset.tolist() == [0.0] * 3 and cal.sensitivity.tolist() == [1.0] * 3


def test_find_poses_refusals():
    raw, _ = build(six(40)[:5])
    with pytest.raises(InsufficientDataError, match=r"lacks poses \['z_down'\]"):
        find_poses(raw)
    with pytest.raises(InsufficientDataError, match='too few finite samples'):
        find_poses(np.zeros(100))
    # more than 2 * half finite rows are needed (half 5 at 20 Hz)
    ten = np.vstack([np.full((10, 3), 128.0), np.full((30, 3), np.nan)])
    with pytest.raises(InsufficientDataError, match='too few finite samples'):
        find_poses(ten)
    with pytest.raises(InsufficientDataError, match='no still segment'):
        find_poses(np.full((11, 3), 128.0))
    with pytest.raises(InsufficientDataError, match='no still segment'):
        find_poses(np.full((19, 3), 128.0))


def test_find_poses_still_rule_on_designed_spreads(monkeypatch):
    raw, bounds = build(six(40))
    n = raw.shape[0]
    kept = {p: i for i, p in enumerate(POSES)}
    want = expected_labels(n, bounds, kept, 5)
    spread = np.where(want != '', 1.0, 100.0)
    a, b = bounds[0][0] + 5, bounds[0][1] - 5     # x_up's run
    c, d = bounds[1][0] + 5, bounds[1][1] - 5     # x_down's run
    spread[a - 1] = 3.0                  # 3x the floor: still
    spread[b] = 3.0 * 1.0 + 1e-12        # at the tolerance: still
    spread[c - 1] = 3.0 + 3e-12          # past it: not
    spread[d] = 3.5                      # under 4x: not
    assert np.percentile(spread, 25) == 1.0
    monkeypatch.setattr(rotational, '_moving_std', lambda x, half: spread)
    want[a - 1] = want[b] = 'x_up'
    assert find_poses(raw).tolist() == want.tolist()
    # the floor is the 25th percentile: pad with spreads of 3.2 (not still) so that the
    # 26th percentile is 3.2 while the 25th stays 1
    more = int(np.count_nonzero(spread == 1.0) / 0.255) - n
    padded = np.concatenate([spread, np.full(more, 3.2)])
    raw2 = np.vstack([raw, np.tile(raw[:1], (more, 1))])
    assert np.percentile(padded, 25) == 1.0 and 3 * np.percentile(padded, 26) > 3.5
    monkeypatch.setattr(rotational, '_moving_std', lambda x, half: padded)
    got = find_poses(raw2)
    assert got[:n].tolist() == want.tolist()


def labelled(lengths=None, off=OFF, sens=SENS, turn=5):
    """Return (raw, labels): constant poses of the given lengths, 'turn' between them."""
    lengths = lengths or {}
    rows, labels = [], []
    for pose in POSES:
        n = lengths.get(pose, 30)
        rows.append(np.tile(reading(pose, off, sens), (n, 1)))
        labels += [pose] * n
        rows.append(np.tile(off + 40.0, (turn, 1)))
        labels += ['turn'] * turn
    return np.vstack(rows), np.array(labels, dtype=object)


def test_calibrate_rotational_exact_readings_and_info():
    raw, labels = labelled({'y_up': 17})
    cal = calibrate_rotational(raw, labels)
    assert cal.method == 'rotational' and cal.matrix is None
    assert cal.offset.tolist() == OFF.tolist() and cal.sensitivity.tolist() == SENS.tolist()
    assert cal.info == {'poses': {p: reading(p).tolist() for p in POSES},
                        'still_samples': {p: 17 if p == 'y_up' else 30 for p in POSES}}
    assert all(type(v) is int for v in cal.info['still_samples'].values())
    # a label's detail after the first colon is ignored
    detailed = np.array([f'{v}:hold:{i}' for i, v in enumerate(labels)], dtype=object)
    assert calibrate_rotational(raw, detailed) == cal
    assert calibrate_rotational(raw, list(labels)) == cal
    with pytest.raises(ValueError, match=r'shape \(N, 3\)'):
        calibrate_rotational(np.hstack([raw, raw[:, :1]]), labels)
    with pytest.raises(ValueError, match=r'shape \(N, 3\)'):
        calibrate_rotational(raw[:, 0], labels)
    with pytest.raises(ValueError, match='labels must have shape'):
        calibrate_rotational(raw, labels[:-1])


def test_a_touch_is_left_out_and_integers_read_as_floats():
    raw, labels = labelled({p: 60 for p in POSES})
    idx = np.flatnonzero(labels == 'z_up')
    raw[idx[20:26]] += [9.0, -7.0, 11.0]           # a hand on the sensor, 6 samples
    cal = calibrate_rotational(raw, labels)
    assert cal.offset.tolist() == OFF.tolist()
    used = cal.info['still_samples']
    # the touch and half (5) samples either side of it are not still
    assert used['z_up'] == 60 - 6 - 2 * 5 and used['x_up'] == 60
    for dtype in (np.uint8, np.int16, np.int64):
        as_int = calibrate_rotational(raw.astype(dtype), labels)
        assert as_int == cal and as_int.info == cal.info
    auto = calibrate_rotational(build(six(40))[0].astype(np.uint8))
    assert auto.offset.tolist() == OFF.tolist() and auto.sensitivity.tolist() == SENS.tolist()


def test_still_part_rule_by_pose_length_and_rate(monkeypatch):
    calls = []

    def record(seg, half):
        calls.append((seg.shape[0], half))
        return np.ones(seg.shape[0], bool)
    monkeypatch.setattr(rotational, '_still_mask', record)
    # half 5 at the default 20 Hz: a pose of 2 * 5 + 1 samples is used whole, unjudged
    raw, labels = labelled({'x_up': 11, 'x_down': 12, 'y_up': 3})
    cal = calibrate_rotational(raw, labels)
    assert sorted(calls) == sorted([(12, 5)] + [(30, 5)] * 3)
    assert cal.info['still_samples'] == {'x_up': 11, 'x_down': 12, 'y_up': 3, 'y_down': 30,
                                         'z_up': 30, 'z_down': 30}
    for fs, half in ((50.0, 12), (4.0, 2), (14.0, 4), (40.0, 10)):
        calls.clear()
        calibrate_rotational(raw, labels, fs=fs)
        assert {h for _, h in calls} == {half}, fs
        assert {n for n, _ in calls} == {n for n in (11, 12, 30) if n > 2 * half + 1}


def test_pose_sample_counts_and_bracketing():
    raw, labels = labelled({'z_down': 3})
    assert calibrate_rotational(raw, labels).info['still_samples']['z_down'] == 3
    raw, labels = labelled({'z_down': 2})
    with pytest.raises(InsufficientDataError, match='pose z_down is missing'):
        calibrate_rotational(raw, labels)
    for sens in ([20.0, 0.0, 25.0], [20.0, -22.0, 25.0]):
        raw, labels = labelled(sens=np.array(sens))
        with pytest.raises(InsufficientDataError, match='do not bracket zero'):
            calibrate_rotational(raw, labels)
    raw, labels = labelled(off=np.zeros(3), sens=np.array([1.0, 0.5, 2.0]))
    cal = calibrate_rotational(raw, labels)
    assert cal.sensitivity.tolist() == [1.0, 0.5, 2.0]


def test_least_squares_exact_and_in_any_unit():
    for off, sens in ((OFF, SENS), (np.array([5.0, -20.0, 10.0]), np.array([1000.0, 980.0,
                                                                            1010.0])),
                      (np.zeros(3), np.array([0.01, 0.02, 0.01]))):
        raw, labels = labelled(off=off, sens=sens)
        cal = calibrate_rotational(raw, labels, least_squares=True)
        assert cal.method == 'rotational'
        np.testing.assert_allclose(cal.offset, off, atol=1e-9 * np.abs(sens).max())
        np.testing.assert_allclose(cal.sensitivity, sens, rtol=1e-12)
        np.testing.assert_allclose(cal.matrix, np.eye(3), atol=1e-9)
        ls = cal.info['least_squares']
        assert set(ls) == {'A', 'c'}
        assert set(cal.info) == {'poses', 'still_samples', 'least_squares'}
        np.testing.assert_allclose(ls['A'], np.diag(1.0 / sens), rtol=1e-9,
                                   atol=1e-12 / sens.min())
        np.testing.assert_allclose(ls['c'], -off / sens, atol=1e-9)
        for pose in POSES:
            g = np.zeros(3)
            g['xyz'.index(pose[0])] = 1.0 if pose.endswith('up') else -1.0
            np.testing.assert_allclose(cal.apply(reading(pose, off, sens)), g, atol=1e-9)


def test_least_squares_weighs_each_pose_equally_whatever_its_length():
    # readings that no affine map fits exactly, so the weights decide the fit
    bent = {'x_up': [1.5, 0.8, -0.6], 'y_down': [-0.9, 1.1, 0.4], 'z_up': [0.3, -1.2, 0.7]}

    def session(lengths):
        raw, labels = labelled(lengths)
        for pose, delta in bent.items():
            raw[labels == pose] += delta
        return calibrate_rotational(raw, labels, least_squares=True)
    short = session({})
    long = session({'x_up': 90, 'z_up': 60})
    np.testing.assert_allclose(long.matrix, short.matrix, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(long.offset, short.offset, rtol=1e-10)
    assert np.abs(short.matrix - np.eye(3)).max() > 1e-3   # the bend shows


def test_find_poses_reads_integers_as_floats_and_a_centre_run_is_down():
    raw, bounds = build(six(40))
    kept = {p: i for i, p in enumerate(POSES)}
    want = expected_labels(raw.shape[0], bounds, kept, 5).tolist()
    for dtype in (np.uint8, np.int16):   # x * x of uint8 would wrap
        assert find_poses(raw.astype(dtype)).tolist() == want
    # a still run at the mid-range of every axis (deviation 0 everywhere): axis x, and
    # not above it, so down; the longest run of a pose wins, so it is x_down
    raw, bounds = build(six(40) + [(OFF, 60)])
    kept['x_down'] = 6
    assert find_poses(raw).tolist() == expected_labels(raw.shape[0], bounds, kept,
                                                       5).tolist()
