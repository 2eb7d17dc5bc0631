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
    from accel_selfcal.bag import write_recording
    write_recording(tmp_path / 'bag', si_rec)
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
