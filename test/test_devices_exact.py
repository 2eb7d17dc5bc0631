"""Device files by value (issue 30): what load_device makes of what actfast returns.

Most cases give load_device a stand-in for ``actfast.read``'s result (the dict of numpy
arrays it returns: ``timeseries`` of ``datetime`` int64 ns with ``acceleration`` in g or a
slow channel such as ``temperature``, ``metadata`` sections of header strings,
``warnings``), so each is milliseconds and exact: the names, units, times, rate, start
and end, temperature, the device's calibration, the damage, and each refusal's message.
A few read the real files in ../shared/data/devices (actfast decodes them in
milliseconds) and pin what their headers say.
"""
import re
import sys

import numpy as np
import pytest

from accel_selfcal.recordings import devices, read_input
from accel_selfcal.recordings.common import RecordingError
from accel_selfcal.recordings.devices import _describe, _iso, _number, load_device

from conftest import SHARED_DATA

actfast = pytest.importorskip('actfast')

T0 = 1_700_000_000_000_000_000          # 2023-11-14T22:13:20 UTC, in ns
STEP = 10_000_000                       # 100 Hz


def _acc(n):
    """n samples at rest-ish in g: 1 g on z plus a ramp that tells rows apart."""
    a = np.zeros((n, 3), dtype=np.float32)
    a[:, 0] = np.arange(n, dtype=np.float32) / 1024
    a[:, 2] = 1.0
    return a


def _data(n=50, t0=T0, step=STEP, temperature=None, metadata=None, warnings=(), acc=None):
    """A stand-in for actfast.read's result (the CWA/BIN layout: high and low frequency)."""
    t = t0 + step * np.arange(n, dtype=np.int64)
    series = {'high_frequency': {'datetime': t, 'acceleration': _acc(n) if acc is None
                                 else acc}}
    if temperature is not None:
        stamps, values = temperature
        series['low_frequency'] = {'datetime': np.asarray(stamps, dtype=np.int64),
                                   'temperature': np.asarray(values, dtype=np.float32),
                                   'battery_voltage': np.zeros(len(stamps), np.float32)}
    return {'format': 'x', 'timeseries': series, 'metadata': metadata or {},
            'warnings': list(warnings)}


@pytest.fixture
def fake(monkeypatch):
    """Make actfast.read return ``fake.data`` (set by the test); record its calls."""
    class Fake:
        data = _data()
        calls = []
        error = None

    def read(path, lenient=False):
        Fake.calls.append((path, lenient))
        if Fake.error is not None:
            raise Fake.error
        return Fake.data
    monkeypatch.setattr(actfast, 'read', read)
    return Fake


def _load(tmp_path, name='rec.cwa', **kwargs):
    return load_device(tmp_path / name, **kwargs)


# -- what is read: times, values, units, names -------------------------------------------

def test_samples_times_and_units_exact(fake, tmp_path):
    rec = _load(tmp_path)
    assert fake.calls == [(str(tmp_path / 'rec.cwa'), True)]   # read leniently
    np.testing.assert_array_equal(rec.t_ns, T0 + STEP * np.arange(50))
    assert rec.t_ns.dtype == np.int64
    assert rec.raw.dtype == np.float64
    np.testing.assert_array_equal(rec.raw, _acc(50).astype(np.float64))
    assert rec.rate_hz == 100.0
    assert rec.labels is None and rec.temperature is None
    meta = rec.meta
    assert meta['source'] == str(tmp_path / 'rec.cwa')
    assert meta['reader'] == 'actfast' and meta['input_units'] == 'g'
    assert meta['non_finite_raw'] == 0
    device = meta['device']
    assert meta['columns'] == {'time': 'device clock', 'axes': ['x', 'y', 'z'],
                               'device': device, 'time_unit': 'ns'}
    assert device == {
        'format': 'Axivity CWA', 'reader': 'actfast', 'model': None, 'serial': None,
        'configured_rate_hz': None, 'range_g': None, 'calibration': None,
        'temperature': False, 'start': '2023-11-14T22:13:20.000',
        'end': '2023-11-14T22:13:20.490'}


@pytest.mark.parametrize('name, fmt', [('a.cwa', 'Axivity CWA'), ('a.CWA', 'Axivity CWA'),
                                       ('a.gt3x', 'ActiGraph GT3X'),
                                       ('a.bin', 'GENEActiv BIN'), ('a.dat', 'device')])
def test_format_named_by_suffix(fake, tmp_path, name, fmt):
    assert _load(tmp_path, name).meta['device']['format'] == fmt


def test_gt3x_layout_one_series_named_acceleration(fake, tmp_path):
    t = T0 + STEP * np.arange(20, dtype=np.int64)
    fake.data = {'timeseries': {
        'light': {'datetime': t[:2], 'light': np.zeros(2, np.uint16)},
        'acceleration': {'datetime': t, 'acceleration': _acc(20)}}, 'metadata': {},
        'warnings': []}
    rec = _load(tmp_path, 'a.gt3x')
    assert len(rec) == 20 and rec.temperature is None
    assert rec.meta['device']['temperature'] is False


def test_times_are_cast_to_int64_nanoseconds(fake, tmp_path):
    # a reader giving float stamps: cast as numpy casts (toward zero), not rounded
    t = np.arange(30) * float(STEP) + 0.75
    fake.data = {'timeseries': {'hf': {'datetime': t, 'acceleration': _acc(30)}}}
    rec = _load(tmp_path)
    np.testing.assert_array_equal(rec.t_ns, STEP * np.arange(30, dtype=np.int64))
    assert rec.meta['device']['start'] == '1970-01-01T00:00:00.000'
    assert rec.meta['device']['end'] == '1970-01-01T00:00:00.290'


def test_one_sample_is_read(fake, tmp_path):
    fake.data = _data(n=1)
    rec = _load(tmp_path)
    assert len(rec) == 1 and rec.t_ns.tolist() == [T0]
    assert rec.meta['device']['start'] == rec.meta['device']['end'] == \
        '2023-11-14T22:13:20.000'


def test_start_end_are_the_first_and_last_sample_exact_to_the_ms(fake, tmp_path):
    # microseconds rounded (not floored) would carry .999999600 into the next second
    fake.data = _data(n=3, t0=T0 + 999_999_600, step=STEP)
    device = _load(tmp_path).meta['device']
    assert device['start'] == '2023-11-14T22:13:20.999'
    assert device['end'] == '2023-11-14T22:13:21.019'


@pytest.mark.parametrize('step, rate', [(1, '1e+09'), (9_999, '100010'),
                                        (2_100_000_000, '0.47619'), (10 ** 10, '0.1')])
def test_a_device_clock_out_of_range_is_the_files_not_a_unit(fake, tmp_path, step, rate):
    # the device's own clock: --time-unit cannot change it, so no unit is suggested
    fake.data = _data(n=20, step=step)
    with pytest.raises(RecordingError) as err:
        _load(tmp_path)
    assert str(err.value) == (
        f"{tmp_path / 'rec.cwa'}: the device clock's times give a sample rate of {rate} Hz, "
        "outside 0.5 Hz to 100000 Hz: the file's times are damaged (--time-unit is for "
        'CSV, NumPy and Parquet time columns)')


@pytest.mark.parametrize('step', [10_000, 2_000_000_000])
def test_a_device_clock_at_the_rate_bounds_reads(fake, tmp_path, step):
    fake.data = _data(n=20, step=step)                  # exactly 100 kHz and 0.5 Hz
    assert _load(tmp_path).rate_hz == 1e9 / step


# -- refusals, each with its message -------------------------------------------------------

@pytest.mark.parametrize('name, fmt', [('a.gt3x', 'ActiGraph GT3X'), ('a.dat', 'device')])
def test_units_other_than_g_refused(fake, tmp_path, name, fmt):
    with pytest.raises(RecordingError) as err:
        _load(tmp_path, name, units='counts')
    assert str(err.value) == (
        f"{tmp_path / name}: {fmt} files are read in g (the device's own calibration "
        'applied); --units counts is for CSV, NumPy and Parquet inputs')
    assert fake.calls == []


@pytest.mark.parametrize('flag, kwargs', [('--columns', {'columns': '1,2,3,4'}),
                                          ('--time-unit', {'time_unit': 'ms'})])
def test_columns_and_time_unit_refused_not_ignored(fake, tmp_path, flag, kwargs):
    with pytest.raises(RecordingError) as err:
        _load(tmp_path, 'a.cwa', **kwargs)
    assert str(err.value) == (f'{tmp_path / "a.cwa"}: Axivity CWA files name their own '
                              f'channels and clock; {flag} is for CSV, NumPy and Parquet '
                              'inputs')
    assert fake.calls == []
    _load(tmp_path, 'b.cwa', columns='', time_unit=None)   # (nothing given: read)
    import argparse
    from accel_selfcal.recordings import read_input
    (tmp_path / 'c.cwa').write_bytes(b'x')
    with pytest.raises(RecordingError, match=f'; {flag} is for CSV'):   # the command line's
        read_input(tmp_path / 'c.cwa', argparse.Namespace(units=None, **dict(
            {'columns': None, 'time_unit': None}, **kwargs)))


@pytest.mark.parametrize('units', ['G', 'm/s^2'])
def test_only_lower_case_g_accepted(fake, tmp_path, units):
    with pytest.raises(RecordingError, match=re.escape(f'--units {units} is for CSV')):
        _load(tmp_path, units=units)


def test_units_g_or_none_accepted(fake, tmp_path):
    assert len(_load(tmp_path, units='g')) == len(_load(tmp_path, units=None)) == 50


def test_without_actfast_the_fix_is_named(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, 'actfast', None)
    with pytest.raises(RecordingError) as err:
        _load(tmp_path, 'a.bin')
    assert str(err.value) == (f'{tmp_path / "a.bin"}: GENEActiv BIN files are read by '
                              'actfast: pip install "accel_selfcal[devices]" (or pip '
                              'install actfast)')
    assert err.value.__suppress_context__


@pytest.mark.parametrize('exc, reason', [
    (ValueError('bad header\nat byte 12'), 'bad header'),
    (OSError('no such file'), 'no such file'),
    (RuntimeError('Genea BIN is not supported'), 'Genea BIN is not supported'),
    (ValueError(), 'ValueError'),
    (RuntimeError(''), 'RuntimeError')])
def test_unreadable_file_gives_actfasts_first_line(fake, tmp_path, exc, reason):
    fake.error = exc
    with pytest.raises(RecordingError) as err:
        _load(tmp_path, 'a.bin')
    assert str(err.value) == f'{tmp_path / "a.bin"}: not a readable GENEActiv BIN file: ' \
        f'{reason}'
    assert err.value.__suppress_context__


def test_other_errors_are_not_taken_for_a_bad_file(fake, tmp_path):
    fake.error = KeyError('bug')
    with pytest.raises(KeyError):
        _load(tmp_path)


@pytest.mark.parametrize('timeseries', [
    {}, None, {'hf': 'not a dict'}, {'hf': {'datetime': np.arange(3)}},
    {'hf': {'acceleration': _acc(3)}}])
def test_no_acceleration_series_refused(fake, tmp_path, timeseries):
    fake.data = {'timeseries': timeseries}
    with pytest.raises(RecordingError) as err:
        _load(tmp_path)
    assert str(err.value) == f'{tmp_path / "rec.cwa"}: the Axivity CWA file holds no ' \
        'acceleration samples'


@pytest.mark.parametrize('acc, times, shape', [
    (np.zeros((10, 3)), 9, '(10, 3)'),        # one time fewer
    (np.zeros((10, 4)), 10, '(10, 4)'),       # four axes
    (np.zeros(10), 10, '(10,)'),              # one axis, flat
    (np.zeros((10, 3, 1)), 10, '(10, 3, 1)')])
def test_acceleration_shape_refused(fake, tmp_path, acc, times, shape):
    fake.data = {'timeseries': {'hf': {'datetime': T0 + STEP * np.arange(times),
                                       'acceleration': acc}}}
    with pytest.raises(RecordingError) as err:
        _load(tmp_path)
    assert str(err.value) == (f"{tmp_path / 'rec.cwa'}: the Axivity CWA file's "
                              f'acceleration has shape {shape} for {times} times')


@pytest.mark.parametrize('warnings, note', [
    ([], ''), (None, ''),
    (['sector 0 failed checksum', 'sector 13 failed checksum'],
     ' (2 damaged blocks: sector 0 failed checksum)')])
def test_no_readable_sample_refused_with_the_damage(fake, tmp_path, warnings, note):
    fake.data = {'timeseries': {'hf': {'datetime': np.zeros(0, np.int64),
                                       'acceleration': np.zeros((0, 3), np.float32)}},
                 'warnings': warnings}
    with pytest.raises(RecordingError) as err:
        _load(tmp_path)
    assert str(err.value) == f'{tmp_path / "rec.cwa"}: no readable samples in the ' \
        f'Axivity CWA file{note}'


# -- damage read around --------------------------------------------------------------------

def test_damage_listed_and_said(fake, tmp_path):
    fake.data = _data(warnings=['sector 0 failed checksum', 3])
    device = _load(tmp_path).meta['device']
    assert device['damage'] == ['sector 0 failed checksum', '3']
    assert device['damage_handling'] == 'damaged blocks skipped (read around, as GGIR does)'


def test_no_damage_no_damage_keys(fake, tmp_path):
    device = _load(tmp_path).meta['device']
    assert 'damage' not in device and 'damage_handling' not in device


# -- temperature ---------------------------------------------------------------------------

def test_temperature_interpolated_on_the_samples_and_held_at_the_ends(fake, tmp_path):
    # readings at samples 10 and 30 (20.0, 30.0 degC): linear between, held outside
    fake.data = _data(n=50, temperature=([T0 + 10 * STEP, T0 + 30 * STEP], [20.0, 30.0]))
    rec = _load(tmp_path)
    expected = np.clip(20.0 + (np.arange(50) - 10) * 0.5, 20.0, 30.0)
    np.testing.assert_allclose(rec.temperature, expected, rtol=0, atol=1e-12)
    assert rec.temperature.dtype == np.float64
    assert rec.meta['device']['temperature'] is True


def test_temperature_skips_non_finite_readings(fake, tmp_path):
    fake.data = _data(n=50, temperature=([T0, T0 + 20 * STEP, T0 + 40 * STEP],
                                         [20.0, np.nan, 24.0]))
    rec = _load(tmp_path)
    assert rec.temperature[20] == pytest.approx(22.0, abs=1e-12)   # between 20 and 24
    assert rec.temperature[49] == 24.0


def test_temperature_readings_as_a_list_with_gaps(fake, tmp_path):
    # None is a missing reading (numpy's float cast makes it NaN), not an error
    fake.data = _data(n=20)
    fake.data['timeseries']['lf'] = {'datetime': [T0, T0 + 10 * STEP, T0 + 19 * STEP],
                                     'temperature': [20.0, None, 29.0]}
    rec = _load(tmp_path)
    assert rec.temperature[0] == 20.0 and rec.temperature[19] == 29.0
    assert rec.temperature[10] == pytest.approx(20.0 + 9.0 * 10 / 19, abs=1e-12)


@pytest.mark.parametrize('first', [
    {'datetime': np.array([T0, T0 + STEP, T0 + 2 * STEP]),
     'temperature': np.array([1.0, 2.0])},                          # shapes differ
    {'datetime': np.array([T0, T0 + STEP]), 'temperature': np.array([np.nan, np.nan])},
    {'temperature': np.array([1.0, 2.0])}, 'not a dict'])
def test_an_unusable_temperature_series_is_passed_over(fake, tmp_path, first):
    fake.data = _data(n=20)
    ts = fake.data['timeseries']
    fake.data['timeseries'] = {'bad': first, **ts,
                               'lf': {'datetime': np.array([T0]), 'temperature':
                                      np.array([31.5], np.float32)}}
    rec = _load(tmp_path)
    np.testing.assert_array_equal(rec.temperature, np.full(20, 31.5))
    assert rec.meta['device']['temperature'] is True


def test_all_temperatures_missing_is_no_temperature(fake, tmp_path):
    fake.data = _data(n=20, temperature=([T0, T0 + STEP], [np.nan, np.inf]))
    rec = _load(tmp_path)
    assert rec.temperature is None and rec.meta['device']['temperature'] is False


# -- progress ------------------------------------------------------------------------------

@pytest.mark.parametrize('progress', [True, False, None])
def test_progress_bar_label_and_switch(fake, tmp_path, recorded_bars, progress):
    _load(tmp_path, 'x.gt3x', progress=progress)
    assert [bar.given for bar in recorded_bars] == [((0, 'reading x.gt3x (actfast)'),
                                                     {'enabled': progress})]


# -- what the header says ------------------------------------------------------------------

def _t(n=3):
    return T0 + STEP * np.arange(n, dtype=np.int64)


def _base(fmt, **kw):
    out = {'format': fmt, 'reader': 'actfast', 'model': None, 'serial': None,
           'configured_rate_hz': None, 'range_g': None, 'calibration': None,
           'temperature': False, 'start': '2023-11-14T22:13:20.000',
           'end': '2023-11-14T22:13:20.020'}
    out.update(kw)
    return out


def test_cwa_header():
    meta = {'device': {'hardware_type': 'AX6', 'device_id': '39434', 'Session_ID': '26'},
            'configuration': {'sample_rate_hz': '100', 'accelerometer_range_g': '8',
                              'hardware_type': 'not the first'}}
    got = _describe({'metadata': meta}, 'Axivity CWA', _t(), True)
    assert got == _base('Axivity CWA', model='AX6', serial='39434', configured_rate_hz=100.0,
                        range_g=8.0, temperature=True)
    assert type(got['configured_rate_hz']) is float


def test_cwa_header_absent_or_not_numbers():
    meta = {'device': 'not a section',
            'configuration': {'sample_rate_hz': 'fast', 'accelerometer_range_g': 'nan'}}
    got = _describe({'metadata': meta}, 'Axivity CWA', _t(), 1)
    assert got == _base('Axivity CWA', temperature=True)
    assert _describe({}, 'Axivity CWA', _t(), 0) == _base('Axivity CWA')


def test_gt3x_header():
    info = {'Serial Number': 'MOS2E17210537', 'Device Type': 'wGT3XBT', 'Sample Rate': '30',
            'Acceleration Scale': '341.0', 'Acceleration Max': '6.0'}
    got = _describe({'metadata': {'info': info}}, 'ActiGraph GT3X', _t(), False)
    assert got == _base('ActiGraph GT3X', model='wGT3XBT', serial='MOS2E17210537',
                        configured_rate_hz=30.0, range_g=6.0,
                        calibration={'counts_per_g': 341.0, 'applied_by': 'actfast'})


@pytest.mark.parametrize('metadata', [
    {}, {'info': 'not a section'}, {'info': {'Acceleration Scale': '0'}},
    {'info': {'Acceleration Scale': 'inf'}},
    # the keys are ActiGraph's own spelling; lower-case ones (a CWA's flat keys) are not read
    {'info': {'serial number': 'x', 'device type': 'y', 'sample rate': '30',
              'acceleration max': '8', 'acceleration scale': '256'}}])
def test_gt3x_header_absent(metadata):
    got = _describe({'metadata': metadata}, 'ActiGraph GT3X', _t(), False)
    assert got == _base('ActiGraph GT3X')


def test_geneactiv_header():
    meta = {'Device Identity': {'Device Unique Serial Code': '101806',
                                'Device Type': 'GENEActiv',
                                'Calibration Date': '2023-09-08 14:14:04:000'},
            'Configuration Info': {'Measurement Frequency': '85.7 Hz'},
            'Calibration Data': {'x gain': '25270', 'x offset': '-1846', 'y gain': '25100',
                                 'y offset': '-474', 'z gain': '24829', 'z offset': '1167',
                                 'Volts': '54'}}
    got = _describe({'metadata': meta}, 'GENEActiv BIN', _t(), True)
    assert got == _base('GENEActiv BIN', model='GENEActiv', serial='101806',
                        configured_rate_hz=85.7, temperature=True, calibration={
                            'offset_counts': [-1846.0, -474.0, 1167.0],
                            'gain_counts_per_g': [25270.0, 25100.0, 24829.0],
                            'calibration_date': '2023-09-08 14:14:04:000',
                            'applied_by': 'actfast'})


@pytest.mark.parametrize('freq, rate', [('60 Hz', 60.0), ('100', 100.0), (' 50\tHz', 50.0),
                                        ('', None), ('Hz 60', None), (None, None),
                                        ('nan Hz', None)])
def test_geneactiv_rate_is_the_number_its_header_starts_with(freq, rate):
    meta = {'Configuration Info': {} if freq is None else {'Measurement Frequency': freq}}
    got = _describe({'metadata': meta}, 'GENEActiv BIN', _t(), False)
    assert got['configured_rate_hz'] == rate


@pytest.mark.parametrize('cal', [{}, 'not a section', None])
def test_geneactiv_without_calibration(cal):
    got = _describe({'metadata': {'Calibration Data': cal}}, 'GENEActiv BIN', _t(), False)
    assert got == _base('GENEActiv BIN')


def test_geneactiv_partial_calibration():
    cal = {'X Gain': '1', 'y gain': 'n/a', 'z gain': '3', 'x offset': '4'}
    got = _describe({'metadata': {'Calibration Data': cal}}, 'GENEActiv BIN', _t(), False)
    assert got['calibration'] == {'offset_counts': [4.0, None, None],
                                  'gain_counts_per_g': [None, None, 3.0],
                                  'calibration_date': None, 'applied_by': 'actfast'}


def test_unknown_format_reads_no_header():
    meta = {'info': {'Device Type': 'wGT3XBT'}, 'device': {'hardware_type': 'AX3'}}
    assert _describe({'metadata': meta}, 'device', _t(), False) == _base('device')


def test_no_samples_no_start():
    got = _describe({}, 'Axivity CWA', np.zeros(0, np.int64), False)
    assert got['start'] is None and got['end'] is None


@pytest.mark.parametrize('value, out', [('8', 8.0), (3, 3.0), ('-1.5', -1.5), (None, None),
                                        ('x', None), ('nan', None), ('inf', None),
                                        (float('-inf'), None), ([1], None)])
def test_number(value, out):
    assert _number(value) == out


@pytest.mark.parametrize('ns, text', [
    (0, '1970-01-01T00:00:00.000'), (999_999, '1970-01-01T00:00:00.000'),
    (1_000_000, '1970-01-01T00:00:00.001'), (1_999_999_999, '1970-01-01T00:00:01.999'),
    (T0 + 123_456_789, '2023-11-14T22:13:20.123'),
    (T0 + 86_400 * 10**9 * 31, '2023-12-15T22:13:20.000'),
    (-1_000_000_000, '1969-12-31T23:59:59.000')])
def test_iso(ns, text):
    assert _iso(ns) == text


# -- the real files (actfast decodes each in milliseconds) ---------------------------------

def _real(name):
    path = SHARED_DATA / 'devices' / name
    if not path.is_file():
        pytest.skip(f'the real recordings are not present ({path})')
    return path


def test_real_geneactiv_exact():
    rec = read_input(_real('actfast_geneactiv.bin'))
    assert len(rec) == 6000 and rec.raw.dtype == np.float64
    assert rec.t_ns[0] == 1_714_490_010_000_000_000
    assert rec.rate_hz == pytest.approx(60.0, rel=1e-6)
    device = rec.meta['device']
    assert device == {
        'format': 'GENEActiv BIN', 'reader': 'actfast', 'model': 'GENEActiv',
        'serial': '101806', 'configured_rate_hz': 60.0, 'range_g': None,
        'calibration': {'offset_counts': [-1846.0, -474.0, 1167.0],
                        'gain_counts_per_g': [25270.0, 25100.0, 24829.0],
                        'calibration_date': '2023-09-08 14:14:04:000',
                        'applied_by': 'actfast'},
        'temperature': True, 'start': '2024-04-30T15:13:30.000',
        'end': '2024-04-30T15:15:09.983'}
    assert rec.temperature.shape == (6000,) and 35.0 < rec.temperature[0] < 36.0


def test_real_gt3x_and_cwa_exact():
    rec = read_input(_real('actfast_actigraph.gt3x'))
    assert len(rec) == 4860 and rec.temperature is None
    device = rec.meta['device']
    assert (device['model'], device['serial'], device['configured_rate_hz'],
            device['range_g'], device['calibration'], device['start']) == (
        'wGT3XBT', 'MOS2E17210537', 60.0, 8.0,
        {'counts_per_g': 256.0, 'applied_by': 'actfast'}, '2024-04-30T14:53:00.000')
    rec = read_input(_real('actfast_axivity_ax3.cwa'))
    device = rec.meta['device']
    assert len(rec) == 3600 and rec.temperature.shape == (3600,)
    assert (device['model'], device['serial'], device['configured_rate_hz'],
            device['range_g'], device['calibration'], device['start'], device['end']) == (
        'AX3', '39434', 100.0, 8.0, None, '2019-02-26T10:55:06.000',
        '2019-02-26T10:55:42.393')


def test_real_damaged_cwa_lists_its_six_blocks():
    rec = load_device(_real('ggirread_ax3_testfile_corrupt_blocks_0_13_14_142_143_144.cwa'))
    device = rec.meta['device']
    assert [d.split(' (')[0] for d in device['damage']] == [
        f'sector {s}' for s in (0, 13, 14, 142, 143, 144)]
    assert device['damage_handling'] == 'damaged blocks skipped (read around, as GGIR does)'
    assert len(rec) == 17400 - 6 * 120


def test_module_names_its_suffixes():
    assert devices.DEVICE_SUFFIXES == ('.cwa', '.gt3x', '.bin')
