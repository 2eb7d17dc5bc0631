"""Device files (issue 28): every file in ../shared/data/devices read, or refused with its reason.

The expectations are what each file's README row and its own header say (format, rate,
sample count, temperature), checked through ``calibrate --json`` as a user sees them.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import SHARED_DATA

DEVICES = SHARED_DATA / 'devices'

#: file -> (format, samples, configured rate Hz, has temperature, the device's calibration)
READ = {
    'actfast_actigraph.gt3x': ('ActiGraph GT3X', 4860, 60.0, False, 'counts_per_g'),
    'actfast_axivity_ax3.cwa': ('Axivity CWA', 3600, 100.0, True, None),
    'actfast_axivity_ax6.cwa': ('Axivity CWA', 1200, 100.0, True, None),
    'actfast_geneactiv.bin': ('GENEActiv BIN', 6000, 60.0, True, 'gain_counts_per_g'),
    'ggirread_ax3_testfile.cwa': ('Axivity CWA', 17400, 100.0, True, None),
    'ggirread_ax6_testfile.cwa': ('Axivity CWA', 11320, 100.0, True, None),
    'ggirread_GENEActiv_testfile.bin': ('GENEActiv BIN', 5031, 85.7, True,
                                        'gain_counts_per_g'),
}
#: Read around its damage, as GGIR does: the damaged blocks are skipped and listed.
DAMAGED = 'ggirread_ax3_testfile_corrupt_blocks_0_13_14_142_143_144.cwa'
#: Refused, with the reason the user is given.
REFUSED = {'ggirread_genea_testfile.bin': 'Genea BIN'}


def _devices():
    if not DEVICES.is_dir():
        pytest.skip(f'the real recordings are not present ({DEVICES})')
    return DEVICES


def _calibrate(path, *extra):
    proc = subprocess.run([sys.executable, '-m', 'accel_selfcal', 'calibrate', str(path),
                           '--method', 'gravity', '--json', *extra],
                          capture_output=True, text=True, timeout=300)
    return proc.returncode, json.loads(proc.stdout), proc.stderr


def test_every_device_file_is_covered_here():
    files = {p.name for p in _devices().iterdir() if p.suffix in ('.cwa', '.gt3x', '.bin')}
    assert files == set(READ) | {DAMAGED} | set(REFUSED)


@pytest.mark.parametrize('name', sorted(READ))
def test_device_file_is_read(name):
    from accel_selfcal.recordings import read_input
    fmt, samples, rate, has_temp, cal_key = READ[name]
    rec = read_input(_devices() / name)
    assert len(rec) == samples
    assert rec.meta['input_units'] == 'g' and rec.raw.dtype == np.float64
    device = rec.meta['device']
    assert device['format'] == fmt and device['configured_rate_hz'] == pytest.approx(rate)
    assert rec.rate_hz == pytest.approx(rate, rel=0.02)
    assert np.all(np.diff(rec.t_ns) > 0)
    # in g: a good share of the samples read |a| near 1 g (the AX6 test files also hold
    # a start-up near 0 g and shaking past 10 g)
    norm = np.linalg.norm(rec.raw, axis=1)
    assert np.mean((norm > 0.8) & (norm < 1.2)) > 0.1
    if has_temp:
        assert rec.temperature is not None and rec.temperature.shape == (samples,)
        assert np.all(np.isfinite(rec.temperature))
        assert 0.0 < np.median(rec.temperature) < 45.0   # degC, a worn or desk device
    else:
        assert rec.temperature is None
    if cal_key is None:
        assert device['calibration'] is None
    else:
        assert cal_key in device['calibration']
    assert device['start'].startswith(('20', '19'))


@pytest.mark.parametrize('name', ['actfast_geneactiv.bin', 'ggirread_ax3_testfile.cwa'])
def test_device_json_reports_units_rate_start_temperature(name, capsys):
    # in this process (a good file read, its report): what the command prints is the same
    from accel_selfcal.cli import main
    code = main(['calibrate', str(_devices() / name), '--method', 'gravity', '--json'])
    out, err = capsys.readouterr()
    body = json.loads(out)
    assert 'Traceback' not in err
    assert code == 0, err
    device = body['device']
    assert body['input_units'] == 'g' and body['rate_hz'] > 0
    assert device['temperature'] is True and 10 < body['temperature_c']['median'] < 45
    assert device['start'] and body['start'] == device['start']
    assert device['calibration'] is None or device['calibration']['applied_by'] == 'actfast'


def test_damaged_cwa_is_read_around_its_damage():
    from accel_selfcal.recordings import read_input
    good = read_input(_devices() / 'ggirread_ax3_testfile.cwa')
    rec = read_input(_devices() / DAMAGED)
    device = rec.meta['device']
    assert len(device['damage']) == 6 and 'checksum' in device['damage'][0]
    assert 'skipped' in device['damage_handling']
    # six 120-sample blocks fewer, the rest the same samples at the same times
    assert len(rec) == len(good) - 6 * 120
    common, a, b = np.intersect1d(good.t_ns, rec.t_ns, return_indices=True)
    assert common.size == len(rec)
    np.testing.assert_array_equal(good.raw[a], rec.raw[b])


@pytest.mark.parametrize('name', sorted(REFUSED))
def test_unsupported_device_file_is_exit_2_with_reason(name):
    code, body, err = _calibrate(_devices() / name)
    assert code == 2 and 'Traceback' not in err
    assert REFUSED[name] in body['error'] and err.strip().count('\n') == 0


def test_a_file_that_is_not_its_suffix_is_exit_2(tmp_path):
    for suffix in ('.cwa', '.gt3x', '.bin'):
        path = tmp_path / f'junk{suffix}'
        path.write_bytes(b'not a device file at all\n' * 50)
        code, body, err = _calibrate(path)
        assert code == 2 and 'Traceback' not in err, err
        assert body['error'].count('\n') == 0


def test_units_other_than_g_are_refused_for_a_device_file():
    code, body, err = _calibrate(_devices() / 'actfast_geneactiv.bin', '--units', 'counts')
    assert code == 2 and 'read in g' in body['error']
