"""Honest hand-offs: what `calibrate --out` writes is what the calibrator starts from.

The offline gravity fit writes its posterior standard deviations and its model beside the
map; a calibrator started from that file says so (log and diagnostics show the file's sd,
not the datasheet's 0.275 g). A result that fails the plausibility rule the calibrator
applies to every prior is exit 3 with the reason, and nothing is written.
"""
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.tools.calibrate import check_result

BAG = 'bags/showcase'


def _cli(*args, cwd):
    return subprocess.run([sys.executable, '-m', 'accel_selfcal', *args], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def _cli_here(*args):
    """Run ``accel-selfcal ARGS`` in this process; return (exit code, stdout)."""
    import contextlib
    import io

    from accel_selfcal.cli import main
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main([str(a) for a in args])
    return code, out.getvalue()


@pytest.fixture(scope='module')
def gravity_prior(tmp_path_factory):
    # in this process: what is under test is the file written, not the process
    import pathlib
    repo = pathlib.Path(__file__).resolve().parents[1]
    tmp = tmp_path_factory.mktemp('handoff')
    out = tmp / 'prior.yaml'
    code, text = _cli_here('calibrate', repo / BAG, '--method', 'gravity', '--json', '--out',
                           out)
    assert code == 0
    return json.loads(text), yaml.safe_load(out.read_text()), out


def test_calibrate_out_writes_the_posterior_sd_and_the_model(gravity_prior):
    result, params, _ = gravity_prior
    p = params['/**']['ros__parameters']
    assert p['prior_method'] == 'gravity'
    assert p['prior_offset'] == pytest.approx(result['offset'])
    assert p['prior_sensitivity'] == pytest.approx(result['sensitivity'])
    assert p['prior_offset_sd'] == pytest.approx(result['offset_sd'])
    assert p['prior_sensitivity_sd'] == pytest.approx(result['sensitivity_sd'])
    # the fit's spread, far tighter than the datasheet's 0.275 g
    assert max(result['offset_sd_g']) < 0.05


@pytest.mark.ros
def test_the_calibrator_starts_from_the_file_and_says_so(gravity_prior, ros_context,
                                                         tmp_path):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    result, params, _ = gravity_prior
    p = dict(params['/**']['ros__parameters'], state_file=str(tmp_path / 's.json'))
    node = CalibratorNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in p.items()])
    try:
        assert node.prior[1] == 'params'
        cal_status = node.diagnostic_statuses(messages=False)[0]
        values = dict(cal_status[4])
        assert values['sd_source'] == 'posterior'
        shown = [float(v) for v in values['offset_sd_g'].strip('[]').split(',')]
        assert shown == pytest.approx(result['offset_sd_g'], rel=1e-5)
        assert max(shown) < 0.05          # not the datasheet's 0.275 g
        # the learners start with that spread too
        cfg = node._config
        assert np.allclose(np.atleast_1d(cfg.offset_std_g), result['offset_sd_g'])
        assert np.allclose(np.atleast_1d(cfg.gain_std), result['gain_sd'])
        assert 'posterior sd from the params file' in node._prior_text()
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_a_prior_without_sd_keeps_the_profile_spread(ros_context, tmp_path):
    from rclpy.parameter import Parameter
    from accel_selfcal.ros.calibrator_node import CalibratorNode
    node = CalibratorNode(context=ros_context, parameter_overrides=[
        Parameter('prior_offset', value=[128.4, 126.9, 131.2]),
        Parameter('prior_sensitivity', value=[23.1, 23.6, 22.9]),
        Parameter('state_file', value=str(tmp_path / 's.json'))])
    try:
        values = dict(node.diagnostic_statuses(messages=False)[0][4])
        assert values['sd_source'] == 'prior'
        assert 'posterior sd' not in node._prior_text()
    finally:
        node.destroy_node()


def test_an_implausible_result_is_exit_3_and_never_written(tmp_path):
    bag = tmp_path / 'short'
    assert _cli_here('simulate', 'showcase', '--out', bag, '--duration', '60')[0] == 0
    out = tmp_path / 'p.yaml'
    proc = _cli('calibrate', str(bag), '--method', 'gietzelt2008', '--out', str(out),
                cwd=tmp_path)
    assert proc.returncode == 3, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'implausible' in lines[0] and 'not written' in lines[0]
    assert 'Traceback' not in proc.stderr
    assert not out.exists()


def test_the_rule_is_the_calibrators():
    from accel_selfcal.core.errors import InsufficientDataError
    check_result(CalibrationMap([128.0] * 3, [23.3] * 3, method='gravity'), 'counts')
    with pytest.raises(InsufficientDataError, match='sensitivity 0.698'):
        check_result(CalibrationMap([128.0] * 3, [0.698, 23.3, 23.3]), 'counts')
    # m/s^2 input: judged against the generic MEMS profile (9.80665 per g)
    check_result(CalibrationMap([0.1] * 3, [9.8] * 3), 'm/s^2')
    with pytest.raises(InsufficientDataError):
        check_result(CalibrationMap([0.1] * 3, [0.5, 9.8, 9.8]), 'm/s^2')
