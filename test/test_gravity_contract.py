"""The gravity method's refusal, tested directly, and ``calibrate --method gravity``'s exit 3.

The contract (interfaces.md, README): ``calibrate`` exits 3 when the data cannot support
the calibration asked for. Since issue 10 the gravity method refuses only data that
contradict the model (still windows that no per-axis map puts on the sphere), with the
reason, and a recording without any still window; thin data is estimated (shrunk toward
the prior, its posterior sd says how far). The bundled ``drift`` bag is no longer refused:
its single batch map is the temperature cycle's mean, with the posterior sd published.
"""
import numpy as np
import pytest

from accel_selfcal import cli
from accel_selfcal.bag import read_recording, write_recording
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import InsufficientDataError
from accel_selfcal.core.gravity import calibrate_gravity
from accel_selfcal.core.types import Recording
from accel_selfcal.evaluation import prior_of

from conftest import BAGS

W, S = 40, 1.2


def _still(v, n, rng):
    return v + rng.normal(0, 0.01, (n, 3))


def _moving(v, n):
    t = np.arange(n) / 20.0
    return v + 0.6 * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.array([1.0, 0.7, 0.5])


def poses(shift_g=0.0, n_dirs=40, seed=0):
    """Return 8-bit counts: still poses in random directions, walking between them.

    With ``shift_g`` the z offset is -shift for the first visit of every direction and
    +shift for the second: the same direction at two norms, which no sphere fits.
    """
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n_dirs, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    segs = []
    for sign in ((-1, 1) if shift_g else (0,)):
        for k in range(n_dirs):
            v = d[k] + np.array([0.0, 0.0, sign * shift_g])
            segs += [_still(v, 2 * W, rng), _moving(v, 2 * W)]
    g = np.concatenate(segs)
    return np.clip(np.rint(128.0 + 23.27 * g), 0, 255).astype(np.uint8)


def _bag(tmp_path, raw):
    path = tmp_path / 'bag'
    write_recording(path, Recording(t_ns=np.arange(len(raw), dtype=np.int64) * 50_000_000,
                                    raw=raw))
    return path


def test_consistent_data_is_accepted_and_lowers_the_still_error():
    raw = poses()
    cal = calibrate_gravity(raw, W, S, CalibrationMap.nominal())
    assert cal.info['accepted'] is True
    assert cal.info['error_after_g'] <= cal.info['error_before_g']
    np.testing.assert_allclose(cal.offset, 128.0, atol=0.3)
    np.testing.assert_allclose(cal.sensitivity, 23.27, rtol=0.01)


def test_drift_bag_is_estimated_not_refused():
    rec = read_recording(BAGS / 'drift', progress=None)
    prior = prior_of(rec)
    cal = calibrate_gravity(rec.raw, W, S, prior)
    assert cal.info['accepted'] is True
    assert not np.array_equal(cal.offset, prior.offset)
    sd = np.asarray(cal.info['offset_sd_counts'] + cal.info['sensitivity_sd_counts'])
    assert np.all(np.isfinite(sd)) and np.all(sd > 0)
    # one map for a temperature cycle: within 3 posterior sd of the truth at the mean
    from accel_selfcal.sim.scenarios import sensor_params, temperature_c
    params, temp = sensor_params(rec), temperature_c(rec).mean()
    true = np.concatenate([params.offset_at([temp])[0], params.sensitivity_at([temp])[0]])
    est = np.concatenate([cal.offset, cal.sensitivity])
    assert np.all(np.abs(est - true) < 3 * sd), (est - true) / sd


def test_contradicting_data_is_refused_with_the_reason():
    with pytest.raises(InsufficientDataError, match='not gravity'):
        calibrate_gravity(poses(shift_g=0.3), W, S, CalibrationMap.nominal())


def test_calibrate_gravity_exits_3_without_a_still_window(tmp_path, capsys):
    rng = np.random.default_rng(1)
    raw = np.clip(np.rint(128 + 23.27 * rng.normal(0, 0.8, (4000, 3))), 0, 255)
    bag = _bag(tmp_path, raw.astype(np.uint8))
    with pytest.raises(InsufficientDataError):
        calibrate_gravity(raw, W, S, CalibrationMap.nominal())
    assert cli.main(['calibrate', str(bag), '--method', 'gravity']) == 3
    assert 'gravity' in capsys.readouterr().err


def test_calibrate_gravity_exits_0_on_consistent_data(tmp_path, capsys):
    assert cli.main(['calibrate', str(_bag(tmp_path, poses())), '--method', 'gravity']) == 0


def test_calibrate_gravity_exits_3_on_still_windows_no_sphere_fits(tmp_path, capsys):
    raw = poses(shift_g=0.3)
    assert cli.main(['calibrate', str(_bag(tmp_path, raw)), '--method', 'gravity']) == 3
    err = capsys.readouterr().err
    assert 'gravity' in err and 'sphere' in err
