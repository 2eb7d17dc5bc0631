"""CSV and NumPy inputs of calibrate and evaluate: round trips, detection, bad files (exit 2)."""
import json

import numpy as np
import pytest

from accel_selfcal import cli
from accel_selfcal.recordings import read_input, RecordingError
from accel_selfcal.sim.scenarios import simulate


@pytest.fixture(scope='module')
def si_rec():
    return simulate('showcase', seed=2, duration=900, rate_hz=100.0, sensor='generic_si')


def _write_csv(path, header, rows):
    path.write_text(header + '\n' + '\n'.join(','.join(str(v) for v in r) for r in rows)
                    + ('\n' if rows else ''))
    return path


def _run(capsys, argv):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_csv_round_trip_gives_the_bag_answer(si_rec, tmp_path, capsys):
    t_s = si_rec.t_ns / 1e9
    path = tmp_path / 'rec.csv'
    np.savetxt(path, np.column_stack([t_s, si_rec.raw]), delimiter=',', comments='',
               header='time_s,acc_x_mps2,acc_y_mps2,acc_z_mps2', fmt='%.17g')
    rec = read_input(path)
    assert rec.meta['input_units'] == 'm/s^2' and abs(rec.rate_hz - 100.0) < 1e-6
    np.testing.assert_array_equal(rec.raw, si_rec.raw)
    np.testing.assert_array_equal(rec.t_ns, si_rec.t_ns)
    from dataclasses import replace

    from accel_selfcal.bag import write_recording
    # the bag of what the CSV holds, the stamps and the samples (the simulator's truth
    # topic beside them was most of this test's CPU, and calibrate reads none of it)
    write_recording(tmp_path / 'bag', replace(si_rec, truth_g=None))
    results = []
    for src in (path, tmp_path / 'bag'):
        extra = [] if src == path else ['--units', 'm/s^2']
        code, out, err = _run(capsys, ['calibrate', str(src), '--method', 'gravity', '--json']
                              + extra)
        assert code == 0, err
        results.append(json.loads(out))
    assert results[0]['offset'] == results[1]['offset']
    assert results[0]['sensitivity'] == results[1]['sensitivity']
    assert results[0]['window_size'] == 200  # 2 s at the stamps' 100 Hz
    truth = si_rec.true_calibration
    assert np.all(np.abs(np.asarray(results[0]['offset'])[[0, 2]] - truth.offset[[0, 2]])
                  < 0.05 * 9.80665)


def test_npy_and_npz_round_trips(si_rec, tmp_path, capsys):
    t_s = si_rec.t_ns / 1e9
    np.save(tmp_path / 'r.npy', np.column_stack([t_s, si_rec.raw]))
    np.savez(tmp_path / 'r.npz', t_ns=si_rec.t_ns, acc=si_rec.raw, units='m/s^2')
    a = read_input(tmp_path / 'r.npz')
    np.testing.assert_array_equal(a.t_ns, si_rec.t_ns)
    np.testing.assert_array_equal(a.raw, si_rec.raw)
    outs = []
    for argv in (['calibrate', str(tmp_path / 'r.npy'), '--units', 'm/s^2'],
                 ['calibrate', str(tmp_path / 'r.npz')]):
        code, out, err = _run(capsys, argv + ['--method', 'gravity', '--json'])
        assert code == 0, err
        outs.append(json.loads(out))
    np.testing.assert_allclose(outs[0]['offset'], outs[1]['offset'], rtol=1e-9, atol=1e-9)
    code, out, err = _run(capsys, ['evaluate', str(tmp_path / 'r.npz'), '--json'])
    assert code == 0, err
    report = json.loads(out)
    assert report['window_size'] == 200 and report['streaming_source'] == 'pipeline'


def test_header_detection_and_ambiguity(tmp_path):
    rows = [[0.00, 0.01, 0.02, 1.0], [0.01, 0.0, 0.01, 0.99], [0.02, 0.0, 0.0, 1.01]]
    rec = read_input(_write_csv(tmp_path / 'a.csv', 't,ax_g,ay_g,az_g', rows))
    assert rec.meta['input_units'] == 'g' and rec.meta['columns']['axes'] == ['ax_g', 'ay_g',
                                                                              'az_g']
    rec = read_input(_write_csv(tmp_path / 'b.csv', 'timestamp_ms,x [m/s^2],y [m/s^2],'
                                'z [m/s^2]', [[r[0] * 1000] + r[1:] for r in rows]))
    assert rec.meta['input_units'] == 'm/s^2' and rec.t_ns[1] == 10_000_000
    rows6 = [r + r[1:] for r in rows]
    with pytest.raises(RecordingError, match='ambiguous.*--columns'):
        read_input(_write_csv(tmp_path / 'c.csv', 't,ax_g,ay_g,az_g,acc_x_g,acc_y_g,acc_z_g',
                              rows6))

    class Args:
        units = None
        columns = 't,acc_x_g,acc_y_g,acc_z_g'
    assert read_input(tmp_path / 'c.csv', Args).meta['columns']['axes'][0] == 'acc_x_g'
    with pytest.raises(RecordingError, match='unit.*--units'):
        read_input(_write_csv(tmp_path / 'd.csv', 't,ax,ay,az', rows))
    with pytest.raises(RecordingError, match='no unit'):
        np.save(tmp_path / 'e.npy', np.asarray(rows))
        read_input(tmp_path / 'e.npy')
    # gyro columns are not acceleration
    with pytest.raises(RecordingError, match='missing columns'):
        read_input(_write_csv(tmp_path / 'f.csv', 't,gyro_x,gyro_y,gyro_z', rows))


BAD = {
    'missing columns': ('t,ax_g,ay_g', [[0.0, 0.1, 0.2], [0.1, 0.1, 0.2]], 'missing columns'),
    'text in a number column': ('t,ax_g,ay_g,az_g',
                                [[0.0, 0.0, 0.0, 1.0], [0.1, 'abc', 0.0, 1.0]],
                                "line 3, column 'ax_g': 'abc' is not a number"),
    'unsorted times': ('t,ax_g,ay_g,az_g', [[0.0, 0, 0, 1], [0.2, 0, 0, 1], [0.1, 0, 0, 1]],
                       'sample 3 goes back'),
    'repeated times': ('t,ax_g,ay_g,az_g', [[0.0, 0, 0, 1], [0.1, 0, 0, 1], [0.1, 0, 0, 1]],
                       'sample 3 repeated'),
    'header only': ('t,ax_g,ay_g,az_g', [], 'no samples'),
}


@pytest.mark.parametrize('case', sorted(BAD))
@pytest.mark.parametrize('command', ['calibrate', 'evaluate'])
def test_bad_csv_exits_2_with_one_line(case, command, tmp_path, capsys):
    header, rows, reason = BAD[case]
    path = _write_csv(tmp_path / 'bad.csv', header, rows)
    argv = [command, str(path)] + (['--method', 'gravity'] if command == 'calibrate' else [])
    code, out, err = _run(capsys, argv)
    assert code == 2
    assert err.count('\n') == 1 and reason in err, err


@pytest.mark.parametrize('content', ['', '\n\n'])
def test_empty_file_exits_2(content, tmp_path, capsys):
    (tmp_path / 'empty.csv').write_text(content)
    np.save(tmp_path / 'empty.npy', np.zeros((0, 4)))
    for name in ('empty.csv', 'empty.npy'):
        code, out, err = _run(capsys, ['calibrate', str(tmp_path / name), '--method', 'gravity',
                                       '--units', 'g'])
        assert code == 2 and err.count('\n') == 1 and 'empty' in err, err


def _text_variants(t_s, acc):
    """The same samples as CSV text the way other tools write it (name -> text)."""
    rows = [(f'{t:.3f}', *(f'{v:.6f}' for v in a)) for t, a in zip(t_s, acc)]
    plain = 't_s,ax_g,ay_g,az_g\n' + ''.join(','.join(r) + '\n' for r in rows)
    mid = len(rows) // 2
    return {
        'plain.csv': plain,
        'bom_crlf.csv': '\ufeff' + plain.replace('\n', '\r\n'),
        'preamble.csv': '\n# exported by a phone app\n# rate: 100 Hz\nDevice: demo\n' + plain,
        'quoted.csv': 't_s,ax_g,ay_g,az_g\n' + ''.join(
            ','.join(f'"{c}"' for c in r) + '\n' for r in rows),
        'excel_eu.csv': 't_s;ax_g;ay_g;az_g\n' + ''.join(
            ';'.join(c.replace('.', ',') for c in r) + '\n' for r in rows),
        'tabs.tsv': plain.replace(',', '\t'),
        'comment_inside.csv': plain.replace(
            ','.join(rows[mid]) + '\n', '# pause\n' + ','.join(rows[mid]) + '\n', 1),
    }


def test_csv_dialects_read_the_same_samples(tmp_path):
    """BOM, CRLF, preamble and comments, quotes, semicolons with decimal commas, tabs."""
    rng = np.random.default_rng(4)
    t_s = np.arange(400) / 100.0
    acc = rng.normal(0, 0.3, (400, 3)) + [0.0, 0.0, 1.0]
    expect = None
    for name, text in _text_variants(t_s, acc).items():
        (tmp_path / name).write_text(text, encoding='utf-8', newline='')
        rec = read_input(tmp_path / name)
        assert rec.meta['input_units'] == 'g', name
        if expect is None:
            expect = rec
            continue
        np.testing.assert_array_equal(rec.t_ns, expect.t_ns, err_msg=name)
        np.testing.assert_array_equal(rec.raw, expect.raw, err_msg=name)


def test_labels_stay_aligned_past_a_comment_line(tmp_path):
    lines = ['t_s,ax_g,ay_g,az_g,label'] + [f'{i / 50:.2f},0,0,1,{"still" if i < 5 else "walk"}'
                                            for i in range(10)]
    lines.insert(4, '# a note in the middle')
    (tmp_path / 'l.csv').write_text('\n'.join(lines) + '\n')
    rec = read_input(tmp_path / 'l.csv')
    assert list(rec.labels) == ['still'] * 5 + ['walk'] * 5


def test_time_unit_misread_is_refused_with_the_fix(tmp_path, capsys):
    """Milliseconds in a plain ``timestamp`` column: exit 2 naming --time-unit ms."""
    rows = [[10 * i, 0.0, 0.02 * (i % 3), 1.0] for i in range(500)]
    path = _write_csv(tmp_path / 'ms.csv', 'timestamp,ax_g,ay_g,az_g', rows)
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gietzelt2008'])
    assert code == 2 and err.count('\n') == 1
    assert 'give --time-unit ms' in err and '0.1 Hz' in err, err
    rec = read_input(path, type('A', (), {'time_unit': 'ms'})())
    assert abs(rec.rate_hz - 100.0) < 1e-9 and rec.t_ns[1] == 10_000_000
    # epoch nanoseconds in integer .npz times: no silent int64 overflow
    t_ns = 1_700_000_000_000_000_000 + 10_000_000 * np.arange(500)
    np.savez(tmp_path / 'ns.npz', t=t_ns, acc=np.tile([0.0, 0.0, 1.0], (500, 1)), units='g')
    with pytest.raises(RecordingError, match='give --time-unit ns'):
        read_input(tmp_path / 'ns.npz')
    rec = read_input(tmp_path / 'ns.npz', type('A', (), {'time_unit': 'ns'})())
    np.testing.assert_array_equal(rec.t_ns, t_ns)


@pytest.mark.parametrize('header,scale,said', [('t_s,ax_g,ay_g,az_g', 9.80665, 'm/s^2'),
                                               ('t_s,ax_mps2,ay_mps2,az_mps2', 1.0, 'g')])
def test_values_that_contradict_the_unit_are_refused(header, scale, said, tmp_path, capsys):
    rng = np.random.default_rng(5)
    acc = (rng.normal(0, 0.05, (300, 3)) + [0.0, 0.0, 1.0]) * scale
    rows = [[i / 100.0, *a] for i, a in enumerate(acc)]
    path = _write_csv(tmp_path / 'u.csv', header, rows)
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gietzelt2008'])
    assert code == 2 and f'which is {said}' in err and err.count('\n') == 1, err


def test_params_file_carries_the_unit_of_the_prior(tmp_path, capsys):
    """``calibrate --out`` on an input in g writes input_units beside the prior."""
    import yaml
    rng = np.random.default_rng(6)
    poses = np.repeat(np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1],
                                [0, 0, -1]], dtype=float), 400, axis=0)
    acc = 0.02 + 1.03 * poses + rng.normal(0, 0.01, poses.shape)
    rows = [[i / 50.0, *a] for i, a in enumerate(acc)]
    path = _write_csv(tmp_path / 'p.csv', 't_s,ax_g,ay_g,az_g', rows)
    out = tmp_path / 'prior.yaml'
    code, _, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity', '--out',
                                 str(out)])
    assert code == 0, err
    params = yaml.safe_load(out.read_text())['/**']['ros__parameters']
    assert params['input_units'] == 'g'
    assert abs(params['prior_sensitivity'][0] - 1.03) < 0.02


def test_latin1_export_and_binary_data(tmp_path, capsys):
    """A Windows export (Latin-1, m/s² in the header) reads; binary data is named as such."""
    rows = ''.join(f'{i / 50:.2f};0,1;0,2;9,8;Gehen über\n' for i in range(300))
    (tmp_path / 'win.csv').write_bytes(('time (s);ax (m/s²);ay (m/s²);az (m/s²);Notiz\n'
                                        + rows).encode('latin-1'))
    rec = read_input(tmp_path / 'win.csv')
    assert rec.meta['input_units'] == 'm/s^2' and rec.raw[0, 2] == 9.8
    (tmp_path / 'bin.csv').write_bytes(bytes(np.random.default_rng(7).integers(0, 256, 5000,
                                                                               np.uint8)))
    code, out, err = _run(capsys, ['calibrate', str(tmp_path / 'bin.csv'), '--method',
                                   'gravity'])
    assert code == 2 and 'not a text file' in err and err.count('\n') == 1, err


def test_empty_cells_are_missing_values_like_nan(tmp_path, capsys):
    """An empty acceleration cell is a missing value (as NaN is), not a broken file."""
    lines = ['t_s,ax_g,ay_g,az_g'] + [f'{i / 50:.2f},0.01,0.02,1.0' for i in range(300)]
    holes = list(lines)
    holes[10] = '0.18,,0.02,1.0'
    holes[20] = '0.38,nan,0.02,1.0'
    (tmp_path / 'holes.csv').write_text('\n'.join(holes) + '\n')
    rec = read_input(tmp_path / 'holes.csv')
    assert rec.meta['non_finite_raw'] == 2 and len(rec) == 300
    # text is still an error, found past the empty cell
    holes[30] = '0.58,abc,0.02,1.0'
    (tmp_path / 'text.csv').write_text('\n'.join(holes) + '\n')
    code, out, err = _run(capsys, ['calibrate', str(tmp_path / 'text.csv'), '--method',
                                   'gravity'])
    assert code == 2 and "line 31, column 'ax_g': 'abc' is not a number" in err, err
    # an empty time is not a missing value: the time must be there
    holes[30] = ',0.01,0.02,1.0'
    (tmp_path / 'notime.csv').write_text('\n'.join(holes) + '\n')
    with pytest.raises(RecordingError, match='the time is not finite'):
        read_input(tmp_path / 'notime.csv')


def test_unreadable_numpy_files_say_so_without_python_advice(tmp_path, capsys):
    np.save(tmp_path / 'obj.npy', np.array([{'a': 1}], dtype=object), allow_pickle=True)
    (tmp_path / 'junk.npz').write_bytes(b'PK\x03\x04 not really a zip' * 10)
    for name in ('obj.npy', 'junk.npz'):
        code, out, err = _run(capsys, ['calibrate', str(tmp_path / name), '--units', 'g',
                                       '--method', 'gravity'])
        assert code == 2 and err.count('\n') == 1, err
        assert 'allow_pickle' not in err and 'NumPy' in err, err


def _stamp(t_ns, sep=' ', digits=3, zone=''):
    """Return t_ns as an ISO-8601 date-time with ``digits`` of fraction (0: none)."""
    import datetime
    whole, part = divmod(int(t_ns), 1_000_000_000)
    text = datetime.datetime(1970, 1, 1) + datetime.timedelta(seconds=whole)
    out = text.strftime(f'%Y-%m-%d{sep}%H:%M:%S')
    return out + (f'.{part:09d}'[:digits + 1] if digits else '') + zone


def test_date_time_columns_read_as_the_same_samples(si_rec, tmp_path):
    """ISO-8601 times (T or space, a zone, GENEActiv's ':ms'), and .csv.gz, read the samples."""
    import gzip
    n = 3000
    t_ns = 1_714_000_000_000_000_000 + (si_rec.t_ns[:n] - si_rec.t_ns[0])   # 2024, 100 Hz
    g = si_rec.raw[:n]
    plain = read_input(_write_csv(tmp_path / 'plain.csv', 'timestamp_ns,ax_mps2,ay_mps2,az_mps2',
                                  [[t, *v] for t, v in zip(t_ns, g.tolist())]))
    np.testing.assert_array_equal(plain.t_ns, t_ns)
    forms = {'iso_T': dict(sep='T'), 'iso_space_us': dict(digits=6),
             'zone_z': dict(sep='T', zone='Z')}
    for name, form in forms.items():
        rows = [[_stamp(t, **form), *v] for t, v in zip(t_ns, g.tolist())]
        rec = read_input(_write_csv(tmp_path / f'{name}.csv', 'Timestamp,ax_mps2,ay_mps2,az_mps2',
                                    rows))
        np.testing.assert_array_equal(rec.t_ns, t_ns, err_msg=name)
        np.testing.assert_array_equal(rec.raw, plain.raw, err_msg=name)
        assert rec.meta['columns']['time_format'] == 'date-time'
    # a zone moves every sample alike; GENEActiv writes milliseconds after a colon
    rows = [[_stamp(t - 3_600_000_000_000, zone='-01:00'), *v] for t, v in zip(t_ns, g.tolist())]
    rec = read_input(_write_csv(tmp_path / 'zone.csv', 'time,ax_mps2,ay_mps2,az_mps2', rows))
    np.testing.assert_array_equal(rec.t_ns, t_ns)
    rows = [[_stamp(t)[:19] + ':' + _stamp(t)[20:], *v] for t, v in zip(t_ns, g.tolist())]
    rec = read_input(_write_csv(tmp_path / 'geneactiv.csv', 'time,ax_mps2,ay_mps2,az_mps2', rows))
    np.testing.assert_array_equal(rec.t_ns, t_ns)
    # fractions of varying length (an exporter that trims zeros): the row-by-row path
    rows = [[_stamp(t).rstrip('0').rstrip('.'), *v] for t, v in zip(t_ns, g.tolist())]
    rec = read_input(_write_csv(tmp_path / 'trimmed.csv', 'time,ax_mps2,ay_mps2,az_mps2', rows))
    np.testing.assert_array_equal(rec.t_ns, t_ns)
    # the same file gzip-compressed
    gz = tmp_path / 'iso_T.csv.gz'
    gz.write_bytes(gzip.compress((tmp_path / 'iso_T.csv').read_bytes()))
    rec = read_input(gz)
    np.testing.assert_array_equal(rec.t_ns, t_ns)
    np.testing.assert_array_equal(rec.raw, plain.raw)


@pytest.mark.parametrize('cell,reason', [
    ('5/1/2024 10:00:00.000', "line 4, column 'time': '5/1/2024 10:00:00.000' is not a number "
                              'or an ISO-8601 date-time'),
    ('2024-13-01 10:00:00.000', "'2024-13-01 10:00:00.000' is not a number or an ISO-8601"),
    ('2024-05-01 10:61:00.000', "'2024-05-01 10:61:00.000' is not a number or an ISO-8601")])
def test_bad_date_times_exit_2_naming_the_line(cell, reason, tmp_path, capsys):
    rows = [[_stamp(1_714_000_000_000_000_000 + 10_000_000 * i), 0.0, 0.0, 1.0]
            for i in range(200)]
    rows[2][0] = cell
    path = _write_csv(tmp_path / 'bad_time.csv', 'time,ax_g,ay_g,az_g', rows)
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'])
    assert code == 2 and err.count('\n') == 1 and reason in err, err
    rows[2][0] = rows[1][0]   # a repeated date-time is a repeated time
    path = _write_csv(tmp_path / 'repeated.csv', 'time,ax_g,ay_g,az_g', rows)
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'])
    assert code == 2 and 'sample 3 repeated' in err, err
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity',
                                   '--time-unit', 'ms'])
    assert code == 2 and 'holds date-times' in err, err
    rows[0][0] = cell   # the first cell not a date-time: the same help
    path = _write_csv(tmp_path / 'first.csv', 'time,ax_g,ay_g,az_g', rows)
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'])
    assert code == 2 and err.count('\n') == 1, err
    assert f"line 2, column 'time': {cell!r} is not a number or an ISO-8601" in err, err


def test_damaged_gzip_exits_2(tmp_path, capsys):
    import gzip
    rows = [[0.01 * i, 0.0, 0.0, 1.0] for i in range(20000)]
    body = gzip.compress(_write_csv(tmp_path / 'a.csv', 't,ax_g,ay_g,az_g', rows).read_bytes())
    flipped = bytearray(body)
    flipped[len(body) // 2] ^= 0xFF   # damage inside the stream: garbage rows, then a bad CRC
    for name, data in (('cut.csv.gz', body[:len(body) // 2]), ('junk.csv.gz', b'not gzip'),
                       ('flip.csv.gz', bytes(flipped))):
        (tmp_path / name).write_bytes(data)
        code, out, err = _run(capsys, ['calibrate', str(tmp_path / name), '--method', 'gravity'])
        assert code == 2 and err.count('\n') == 1, err
        if name != 'junk.csv.gz':
            assert 'damaged gzip data' in err, err
    # bzip2 is read now (issue 28): a cut stream is named as damage; zip is named, not
    # handed to the bag reader
    (tmp_path / 'a.csv.bz2').write_bytes(b'BZh91AY&SY')
    code, out, err = _run(capsys, ['calibrate', str(tmp_path / 'a.csv.bz2'), '--method',
                                   'gravity'])
    assert code == 2 and 'damaged bzip2 data' in err, err
    (tmp_path / 'a.csv.zip').write_bytes(b'PK\x03\x04')
    code, out, err = _run(capsys, ['calibrate', str(tmp_path / 'a.csv.zip'), '--method',
                                   'gravity'])
    assert code == 2 and 'zip-compressed text is not read' in err, err


def test_semicolons_with_whole_numbers_first_read_the_decimal_comma_later(tmp_path):
    """European Excel: counts and a time that starts at a whole 0, fractions from row 2."""
    path = tmp_path / 'de.csv'
    path.write_text('t_s;raw_x;raw_y;raw_z\n0;512;498;530\n'
                    + ''.join(f'0,{k:02d};51{k % 3};497;531\n' for k in range(1, 60)))
    rec = read_input(path)
    np.testing.assert_array_equal(rec.t_ns, 10_000_000 * np.arange(60))
    assert rec.raw[1].tolist() == [511.0, 497.0, 531.0]


def _actigraph_file(path, g, rate=100, date_format='M/d/yyyy', timestamps=False,
                    epoch='00:00:00', drop=None):
    """Write ``g`` as ActiLife writes a raw-data CSV: its ten-line preamble, g to 3 decimals."""
    import datetime
    start = datetime.datetime(2023, 8, 18, 9, 6, 0)

    def day(when):
        if date_format == 'M/d/yyyy':
            return f'{when.month}/{when.day}/{when.year}'
        return f'{when.day:02d}/{when.month:02d}/{when.year}'
    lines = [f'------------ Data File Created By ActiGraph GT3X+ ActiLife v6.13.5 Firmware '
             f'v1.7.2 date format {date_format} at {rate} Hz  Filter Normal -----------',
             'Serial Number: TAS1H45190074', f'Start Time {start:%H:%M:%S}',
             f'Start Date {day(start)}', f'Epoch Period (hh:mm:ss) {epoch}',
             'Download Time 15:16:26', 'Download Date 8/30/2023', 'Current Memory Address: 0',
             'Current Battery Voltage: 3.75     Mode = 12',
             '--------------------------------------------------',
             ('Timestamp,' if timestamps else '')
             + 'Accelerometer X,Accelerometer Y,Accelerometer Z']
    for k, row in enumerate(g):
        if drop is not None and k in drop:
            continue
        cells = [f'{v:.3f}' for v in row]
        if timestamps:
            when = start + datetime.timedelta(microseconds=round(k * 1e6 / rate))
            cells.insert(0, f'{day(when)} {when:%H:%M:%S}.{when.microsecond // 1000:03d}')
        lines.append(','.join(cells))
    path.write_text('\r\n'.join(lines) + '\r\n')
    return path


def test_actigraph_raw_csv_reads_as_it_is(si_rec, tmp_path, capsys):
    """ActiLife's raw export: clock and rate from the preamble, g, a Timestamp column checked."""
    import gzip
    g = np.round(si_rec.raw[:6000] / 9.80665, 3)
    start_ns = 1_692_349_560_000_000_000   # 2023-08-18 09:06:00
    want_t = start_ns + 10_000_000 * np.arange(g.shape[0])
    for name, kwargs in (('plain', {}), ('stamped', dict(timestamps=True)),
                         ('dmy', dict(timestamps=True, date_format='dd/MM/yyyy'))):
        rec = read_input(_actigraph_file(tmp_path / f'{name}.csv', g, **kwargs))
        np.testing.assert_array_equal(rec.t_ns, want_t, err_msg=name)
        np.testing.assert_array_equal(rec.raw, g, err_msg=name)
        assert rec.meta['input_units'] == 'g' and rec.rate_hz == pytest.approx(100.0)
        assert rec.meta['columns']['time_format'] == 'actigraph preamble'
    gz = tmp_path / 'stamped.csv.gz'
    gz.write_bytes(gzip.compress((tmp_path / 'stamped.csv').read_bytes()))
    np.testing.assert_array_equal(read_input(gz).t_ns, want_t)
    code, out, err = _run(capsys, ['calibrate', str(gz), '--method', 'gravity', '--json'])
    assert code == 0, err
    assert json.loads(out)['method'] == 'gravity'
    code, out, err = _run(capsys, ['calibrate', str(gz), '--method', 'gravity',
                                   '--time-unit', 'ms'])
    assert code == 2 and 'the ActiGraph preamble gives the times' in err, err
    # a file that only mentions ActiGraph (not ActiLife's first line) is an ordinary CSV
    text = '# resampled from a data file created by ActiGraph GT3X+\n' + '\n'.join(
        ['t,ax_g,ay_g,az_g'] + [f'{0.01 * k:.2f},{x},{y},{z}' for k, (x, y, z)
                                in enumerate(g[:300].tolist())]) + '\n'
    (tmp_path / 'mention.csv').write_text(text)
    assert len(read_input(tmp_path / 'mention.csv')) == 300
    # rows missing from a stamped file: the last Timestamp disagrees with the clock
    path = _actigraph_file(tmp_path / 'gap.csv', g, timestamps=True, drop=set(range(100, 150)))
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'])
    assert code == 2 and err.count('\n') == 1 and 'rows are missing' in err, err
    assert 'row 5950 is stamped 8/18/2023 09:06:59.990' in err, err
    # saved again by Excel: every preamble line padded with delimiters to the widest row
    text = (tmp_path / 'plain.csv').read_text().split('\n')
    (tmp_path / 'excel.csv').write_text('\n'.join(
        line.rstrip('\r') + ',,\r' if k < 10 else line for k, line in enumerate(text)))
    np.testing.assert_array_equal(read_input(tmp_path / 'excel.csv').t_ns, want_t)
    # an epoch file holds activity counts, not acceleration
    path = _actigraph_file(tmp_path / 'epoch.csv', g[:100], epoch='00:01:00')
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'])
    assert code == 2 and 'epoch file' in err and 'export the raw data' in err, err


@pytest.mark.parametrize('cells,reason', [
    (['2300-01-01 00:00:00.000'] * 2, 'the year is outside 1678-2261'),   # numpy would wrap
    (['1600-01-01 00:00:00.0+01:00'] * 2, 'the year is outside 1678-2261'),
    (['2024-05-01 10:00:00.000', '2024-05-01 10:00:00.010-05:00'],
     'mixes cells with and without a zone'),
    (['2024-05-01 10:00:00.000+99:99'] * 2, '+99:99 is not a zone'),
    (['2016-12-31 23:59:60.000'] * 2, 'is not a number or an ISO-8601')])   # a leap second
def test_date_times_that_cannot_be_read_exactly_are_refused(cells, reason, tmp_path, capsys):
    rows = [[_stamp(1_714_000_000_000_000_000 + 10_000_000 * i), 0.0, 0.0, 1.0]
            for i in range(200)]
    rows[3][0], rows[4][0] = cells
    if 'mixes' not in reason:
        for row in rows:   # the whole column in that form
            row[0] = cells[0]
    path = _write_csv(tmp_path / 'times.csv', 'time,ax_g,ay_g,az_g', rows)
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'])
    assert code == 2 and err.count('\n') == 1 and reason in err, err
    assert "line 6, column 'time'" in err if 'mixes' in reason else 'line 2' in err, err


def test_blank_and_empty_rows_keep_line_numbers_and_samples(tmp_path, capsys):
    """Whitespace-only and indented comment lines hold no sample; ',,,' is a row of empties.

    Every value differs, so a time read apart from its values (date-times) that shifted
    by a row would show.
    """
    n = 300
    values = [[0.001 * i, -0.002 * i, 1.0 + 0.0005 * i] for i in range(n)]
    stamps = [f'2024-05-01 10:00:{i // 100:02d}.{i % 100:02d}0' for i in range(n)]

    def write(name, times, extra):
        body = [f'{t},' + ','.join(f'{v:.4f}' for v in row) for t, row in zip(times, values)]
        lines = ['t,ax_g,ay_g,az_g'] + body
        for at, line in extra:   # (index in the list, line) from the top down
            lines.insert(at, line)
        (tmp_path / name).write_text('\n'.join(lines) + '\n')
        return tmp_path / name
    blanks = [(5, '   '), (9, '  # a note')]
    numeric = [f'{0.01 * i:.2f}' for i in range(n)]
    want_t = 1_714_557_600_000_000_000 + 10_000_000 * np.arange(n)   # 2024-05-01 10:00
    for name, times in (('numeric.csv', numeric), ('dated.csv', stamps)):
        rec = read_input(write(name, times, blanks))
        np.testing.assert_array_equal(rec.raw, np.round(values, 4), err_msg=name)
        np.testing.assert_array_equal(rec.t_ns - rec.t_ns[0], want_t - want_t[0],
                                      err_msg=name)
    assert rec.t_ns[0] == want_t[0]
    # a ',,,' row (file line 13, sample 10) has no time: named on its own line
    extra = blanks + [(12, ',,,')]
    for name, times, reason in (('numeric_gap.csv', numeric, 'sample 10: the time is not '
                                 'finite'), ('dated_gap.csv', stamps, "line 13, column 't': ''")):
        code, out, err = _run(capsys, ['calibrate', str(write(name, times, extra)),
                                       '--method', 'gravity'])
        assert code == 2 and err.count('\n') == 1 and reason in err, err
    # a row too short for the columns read is named as such, empty or not
    for short in ('0.06,0.0', ',,'):
        path = write('short.csv', stamps, [(8, short)])
        code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'])
        assert code == 2 and err.count('\n') == 1 and f'line 9: {short.count(",") + 1} fields' \
            in err, err


def _geneactiv_csv(path, g, rate=100):
    """Write ``g`` as GENEActiv's CSV export: a 100-line preamble, no header, :ms times."""
    import datetime
    start = datetime.datetime(2016, 10, 17, 11, 0, 0)
    pre = ['Device Identity', 'Device Type,GENEActiv', 'Device Model,1.1',
           'Device Unique Serial Code,034403', f'Measurement Frequency,{rate} Hz',
           'Calibration Date,2015-07-20 13:58:36:000', 'Subject Code,P01']
    pre += [f'Extra Field {k},' for k in range(100 - len(pre))]
    rows = []
    for k, (x, y, z) in enumerate(g.tolist()):
        when = start + datetime.timedelta(microseconds=round(k * 1e6 / rate))
        rows.append(f'{when:%Y-%m-%d %H:%M:%S}:{when.microsecond // 1000:03d},'
                    f'{x:.4f},{y:.4f},{z:.4f},0,0,22.7')
    path.write_text('\r\n'.join(pre + rows) + '\r\n')
    return path


def test_files_without_a_header_read_by_field_position(si_rec, tmp_path, capsys):
    """GENEActiv (100-line preamble, :ms) and Axivity OmGui (bare rows) exports."""
    g = np.round(si_rec.raw[:3000] / 9.80665, 4)
    want_t = 1_476_702_000_000_000_000 + 10_000_000 * np.arange(g.shape[0])
    path = _geneactiv_csv(tmp_path / 'gene.csv', g)

    class Args:
        units, columns, time_unit = 'g', '1,2,3,4', None
    rec = read_input(path, Args())
    np.testing.assert_array_equal(rec.t_ns, want_t)
    np.testing.assert_array_equal(rec.raw, g)
    assert rec.meta['input_units'] == 'g'
    omgui = tmp_path / 'omgui.csv'
    omgui.write_text(''.join(f'2016-10-17 11:00:{k / 100:06.3f},{x},{y},{z}\n'
                             for k, (x, y, z) in enumerate(g[:2000].tolist())))
    rec = read_input(omgui, Args())
    np.testing.assert_array_equal(rec.t_ns, want_t[:2000])
    np.testing.assert_array_equal(rec.raw, g[:2000])
    # European Excel without a header: semicolons and decimal commas
    euro = tmp_path / 'euro.csv'
    euro.write_text(''.join(f'{k / 100:.2f};{x};{y};{z}\n'.replace('.', ',')
                            for k, (x, y, z) in enumerate(g[:2000].tolist())))
    rec = read_input(euro, Args())
    np.testing.assert_array_equal(rec.raw, g[:2000])
    assert rec.rate_hz == pytest.approx(100.0)
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity', '--columns',
                                   '1,2,3,4', '--units', 'g', '--json'])
    assert code == 0, err
    assert json.loads(out)['method'] == 'gravity'
    assert json.loads(out)['columns']['first_data_line'] == 101   # past the preamble
    # without positions the header search says what to give
    code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'])
    assert code == 2 and 'field positions 1,2,3,4' in err, err
    # where the data start: rows with empty cells are samples (counted), a line of four
    # numbers above them is not, nor is one of another kind of time; tabs keep empty fields
    body = [f'{k / 100:.2f},{x},{y},{z}' for k, (x, y, z) in enumerate(g[:50].tolist())]
    for name, lines, n, missing in (
            ('empty', ['0.00,,,', '0.01,,,'] + body[2:], 50, 2),
            ('calib', ['Logger v2', '0.98,1.01,0.99,1.00'] + [
                f'{1.7e9 + k / 100:.2f},{x},{y},{z}' for k, (x, y, z)
                in enumerate(g[:50].tolist())], 50, 0),
            ('zeros', ['0,0,0,0'] + [
                f'2016-10-17 11:00:{k / 100:06.3f},{x},{y},{z}' for k, (x, y, z)
                in enumerate(g[:50].tolist())], 50, 0),
            ('tabs', ['\t' + b.replace(',', '\t') for b in body], 50, 0)):
        (tmp_path / f'{name}.csv').write_text('\n'.join(lines) + '\n')

        class Pos(Args):
            columns = '2,3,4,5' if name == 'tabs' else '1,2,3,4'
        rec = read_input(tmp_path / f'{name}.csv', Pos())
        assert len(rec.t_ns) == n, name
        assert rec.meta['non_finite_raw'] == missing, name
        np.testing.assert_array_equal(rec.raw[-1], g[49], err_msg=name)
    assert rec.meta['columns']['first_data_line'] == 1
    # what follows the start is checked as any CSV's data: nothing dropped in silence

    def times(name, ts, extra=()):
        lines = [f'{t},0.01,0.02,1.0' + (',press' if k in extra else '')
                 for k, t in enumerate(ts)]
        (tmp_path / f'{name}.csv').write_text('\n'.join(lines) + '\n')
        return tmp_path / f'{name}.csv'
    jitter = np.round(np.cumsum(np.tile([0.001, 0.009], 500)), 6)   # batched phone stamps
    for name, ts, extra, n in (('pause', [0.0] + list(0.2 + np.arange(200) / 100), (), 201),
                               ('event', np.arange(100) / 100, range(1, 100, 2), 100),
                               ('jitter', jitter, (), 1000)):
        assert len(read_input(times(name, ts, extra), Args()).t_ns) == n, name
    for name, ts in (('backward', np.arange(50)[::-1] / 100),
                     ('repeat', [0.0, 0.0] + list(np.arange(1, 50) / 100))):
        code, out, err = _run(capsys, ['calibrate', str(times(name, ts)), '--method', 'gravity',
                                       '--columns', '1,2,3,4', '--units', 'g'])
        assert code == 2 and 'increase' in err and err.count('\n') == 1, (name, err)
    # a header that names its columns with numbers is read by those names, as before
    (tmp_path / 'numbered.csv').write_text('1,2,3,4\n' + '\n'.join(body) + '\n')

    rec = read_input(tmp_path / 'numbered.csv', Args())
    assert len(rec.t_ns) == 50 and rec.meta['columns']['time'] == '1'
    # a run of rows judged preamble ends on a row that has the fields
    lines = (['0,0,0,1', '2024-01-01 10:00:00.00,0,0,1', '1,0,0,1', 'Marker']
             + [f'2024-01-01 10:00:{k / 100:05.2f},0,0,1' for k in range(1, 41)])
    (tmp_path / 'marker.csv').write_text('\n'.join(lines) + '\n')
    code, out, err = _run(capsys, ['calibrate', str(tmp_path / 'marker.csv'), '--method',
                                   'gravity', '--columns', '1,2,3,4', '--units', 'g'])
    assert code in (2, 3) and err.count('\n') == 1, err
    # date-times do not decide the decimal comma (their fraction is the time's)
    rows = [f'2024-01-01 10:00:{k / 100:06.3f};'
            + ';'.join(str(v).replace('.', ',') for v in xyz)
            for k, xyz in enumerate(g[1:50].tolist(), start=1)]
    (tmp_path / 'semidt.csv').write_text(
        'time;ax_g;ay_g;az_g\n2024-01-01 10:00:00.000;0;0;1\n' + '\n'.join(rows) + '\n')
    rec = read_input(tmp_path / 'semidt.csv')
    np.testing.assert_array_equal(rec.raw[1:], g[1:50])
    for extra, said in ((['--columns', '1,2,3,4'], 'give --units'),
                        (['--columns', '1,01,2,3', '--units', 'g'], 'four different'),
                        (['--columns', '\u00b2,2,3,4', '--units', 'g'], 'no column'),
                        (['--columns', '1,2,3,9', '--units', 'g'], 'no line among the first'),
                        (['--columns', '0,1,2,3', '--units', 'g'], 'count from 1'),
                        (['--columns', '1,2,2,3', '--units', 'g'], 'four different')):
        code, out, err = _run(capsys, ['calibrate', str(path), '--method', 'gravity'] + extra)
        assert code == 2 and said in err and err.count('\n') == 1, (extra, err)


def test_rows_shorter_than_the_top_of_the_file_all_read(tmp_path):
    """A plain CSV's arrays are reserved from its first MB; shorter rows below still fit."""
    from accel_selfcal.recordings import csvfile
    n_long, n_short = 20000, 400000
    path = tmp_path / 'short_below.csv'
    with open(path, 'w') as out:
        out.write('t_s,ax_g,ay_g,az_g,temperature\n')
        for i in range(n_long):
            out.write(f'{i * 0.01:.2f},0.0001234567890123,0.0009876543210987,'
                      f'1.0001234567890123,25.125\n')
        out.write(''.join(f'{(n_long + i) * 0.01:.2f},0,0,1,25\n' for i in range(n_short)))
    long_row = len('199.99,0.0001234567890123,0.0009876543210987,1.0001234567890123,25.125\n')
    reserved = path.stat().st_size / (csvfile._SHORTER * long_row)
    assert reserved < n_long + n_short   # the reservation is too small: the arrays grow
    rec = read_input(path, progress=False)
    assert len(rec) == n_long + n_short
    assert rec.raw.flags['C_CONTIGUOUS'] and rec.raw.shape == (n_long + n_short, 3)
    np.testing.assert_array_equal(rec.raw[-1], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(rec.raw[0], [0.0001234567890123, 0.0009876543210987,
                                               1.0001234567890123])
    assert rec.temperature[0] == 25.125 and rec.temperature[-1] == 25.0
    np.testing.assert_array_equal(np.diff(rec.t_ns[-3:]), [10_000_000, 10_000_000])
