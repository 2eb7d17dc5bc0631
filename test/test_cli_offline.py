"""The offline subcommands simulate, calibrate and evaluate: output and exit codes."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from accel_selfcal import cli
from accel_selfcal.bag import read_recording, write_recording
from accel_selfcal.core.types import Recording
from accel_selfcal.tools import simulate as simulate_tool

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CAL_KEYS = {'method', 'offset', 'sensitivity'}
ENTRY_KEYS = {'error_vs_truth_g', 'error_vs_reference_g', 'lying_error_g',
              'still_window_error_g', 'per_label'}


def _one_json(text):
    """Return the one JSON object ``text`` holds, failing if it holds anything else."""
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1, text
    obj = json.loads(lines[0])
    assert isinstance(obj, dict)
    return obj


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """A short simulated showcase (15 min) and the same sensor's rotational."""
    root = tmp_path_factory.mktemp('cli')
    show, rot = root / 'show', root / 'rot'
    assert cli.main(['simulate', 'showcase', '--out', str(show), '--seed', '4',
                     '--duration', '900']) == 0
    assert cli.main(['simulate', 'rotational', '--out', str(rot), '--seed', '4']) == 0
    return show, rot


@pytest.fixture(scope='module')
def constant_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('const') / 'const'
    n = 2000
    write_recording(path, Recording(t_ns=np.arange(n, dtype=np.int64) * 50_000_000,
                                    raw=np.full((n, 3), 128, dtype=np.uint8)))
    return path


def test_scenarios_match_the_simulator():
    from accel_selfcal.sim.scenarios import SCENARIOS
    assert tuple(simulate_tool.SCENARIOS) == tuple(SCENARIOS)


def test_simulate_writes_a_bag_and_refuses_to_overwrite(bags, tmp_path, capsys):
    show, _ = bags
    rec = read_recording(show)
    assert len(rec) == 18000 and rec.truth_g is not None and rec.factory is not None
    assert rec.meta['scenario'] == 'showcase' and rec.meta['seed'] == 4
    out = tmp_path / 'b'
    assert cli.main(['simulate', 'drift', '--out', str(out), '--duration', '30']) == 0
    capsys.readouterr()
    assert cli.main(['simulate', 'drift', '--out', str(out), '--duration', '30']) == 2
    err = capsys.readouterr().err
    assert 'exists' in err and len(err.strip().splitlines()) == 1
    assert cli.main(['simulate', 'freeliving', '--out', str(out), '--duration', '30',
                     '--force']) == 0
    assert read_recording(out).meta['scenario'] == 'freeliving'
    other = tmp_path / 'not_a_bag'
    other.mkdir()
    (other / 'precious.txt').write_text('keep me')
    assert cli.main(['simulate', 'drift', '--out', str(other), '--force']) == 2
    assert (other / 'precious.txt').exists()


@pytest.mark.parametrize('argv', [
    ['simulate', 'nowhere', '--out', 'x'],
    ['simulate', 'showcase', '--out', 'x', '--seed', '-1'],
    ['simulate', 'showcase', '--out', 'x', '--duration', '0'],
    ['calibrate', 'x', '--method', 'magic'],
    ['calibrate', 'x', '--method', 'gietzelt2008', '--window-size', '1'],
    ['evaluate', 'x', '--methods', 'magic'],
])
def test_bad_arguments_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    assert 'error' in capsys.readouterr().err


@pytest.mark.parametrize('command', [['calibrate', '--method', 'gravity'], ['evaluate']])
def test_missing_bag_exits_2(command, tmp_path, capsys):
    argv = command[:1] + [str(tmp_path / 'none')] + command[1:]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert 'no bag at' in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize('method', ['gietzelt2008', 'gravity'])
def test_calibrate_json_and_params_file(bags, method, tmp_path, capsys):
    show, _ = bags
    out = tmp_path / 'prior.yaml'
    assert cli.main(['calibrate', str(show), '--method', method, '--json',
                     '--out', str(out)]) == 0
    result = _one_json(capsys.readouterr().out)
    assert CAL_KEYS <= set(result) and result['method'] == method
    assert all(np.isfinite(result['offset'])) and all(np.isfinite(result['sensitivity']))
    if method == 'gravity':
        assert len(result['identified']) == 3
    text = out.read_text()
    assert 'ros__parameters:' in text
    offset_line = [ln for ln in text.splitlines() if 'prior_offset' in ln][0]
    values = json.loads(offset_line.split(':', 1)[1])
    np.testing.assert_allclose(values, result['offset'])


def test_calibrate_rotational_recovers_the_sensor(bags, capsys):
    _, rot = bags
    assert cli.main(['calibrate', str(rot), '--method', 'rotational', '--json']) == 0
    result = _one_json(capsys.readouterr().out)
    true = result['true_calibration']
    # six poses on a slightly uneven surface: within a few counts of the truth
    assert np.max(np.abs(np.subtract(result['offset'], true['offset']))) < 3.0
    assert np.max(np.abs(np.divide(result['sensitivity'], true['sensitivity']) - 1)) < 0.1


def test_calibrate_readable_summary(bags, capsys):
    show, _ = bags
    assert cli.main(['calibrate', str(show), '--method', 'gravity']) == 0
    out = capsys.readouterr().out
    assert 'method: gravity' in out and 'true calibration' in out
    assert len([ln for ln in out.splitlines() if ln[:2] in ('x ', 'y ', 'z ')]) == 3


@pytest.mark.parametrize('method', ['gietzelt2008', 'rotational'])
def test_unsupported_data_exits_3(constant_bag, method, capsys):
    assert cli.main(['calibrate', str(constant_bag), '--method', method, '--json']) == 3
    captured = capsys.readouterr()
    assert len(captured.err.strip().splitlines()) == 1
    # --json: one JSON object on stdout even on failure, with the reason and the status
    failure = _one_json(captured.out)
    assert failure['exit_code'] == 3 and failure['command'] == 'calibrate'
    assert failure['error'] == captured.err.strip()


def test_evaluate_json_schema(bags, capsys):
    show, rot = bags
    assert cli.main(['evaluate', str(show), '--reference', str(rot), '--json']) == 0
    report = _one_json(capsys.readouterr().out)
    assert {'bag', 'samples', 'reference_vs_truth_g', 'methods', 'detector'} <= set(report)
    assert report['samples'] == 18000
    assert set(report['methods']) == {'gietzelt2008', 'gravity', 'streaming'}
    for entry in report['methods'].values():
        assert ENTRY_KEYS <= set(entry)
        assert entry['error_vs_reference_g'] is not None
    assert 0.0 <= report['detector']['agreement_with_labels'] <= 1.0
    assert 0.0 < report['reference_vs_truth_g'] < 0.3


def test_evaluate_without_reference_gives_nulls_and_table(bags, capsys):
    show, _ = bags
    assert cli.main(['evaluate', str(show), '--methods', 'gravity', '--json']) == 0
    report = _one_json(capsys.readouterr().out)
    assert report['reference_vs_truth_g'] is None
    assert report['methods']['gravity']['error_vs_reference_g'] is None
    assert cli.main(['evaluate', str(show), '--methods', 'gravity', 'nominal']) == 0
    out = capsys.readouterr().out
    assert 'gravity' in out and 'nominal' in out and 'detector' in out


def test_evaluate_constant_bag_exits_3(constant_bag, capsys):
    assert cli.main(['evaluate', str(constant_bag), '--methods', 'gietzelt2008',
                     '--json']) == 3
    failure = _one_json(capsys.readouterr().out)   # the failure as one JSON object
    assert failure['exit_code'] == 3 and 'no method could calibrate' in failure['error']


def test_json_stdout_is_clean_in_a_real_process(bags):
    """Through ``python -m``: stdout holds the JSON object and nothing else."""
    show, _ = bags
    env = dict(os.environ, ACCEL_SELFCAL_PROGRESS='1')  # the bar must go to stderr
    proc = subprocess.run([sys.executable, '-m', 'accel_selfcal', 'evaluate', str(show),
                           '--methods', 'gietzelt2008', 'streaming', '--json'],
                          capture_output=True, text=True, cwd=REPO, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = _one_json(proc.stdout)
    assert report['methods']['streaming']['error_vs_truth_g'] is not None
    assert 'reading' in proc.stderr


def test_evaluate_reference_csv_is_read_with_its_own_options(bags, tmp_path, capsys):
    """INPUT's --columns/--units are not applied to --reference (it has its own).

    Before, both went to the reference too: a reference with other column names failed.
    """
    from accel_selfcal.bag import read_recording
    show, rot = bags

    def to_csv(bag, path, names):
        rec = read_recording(bag)
        cols = [rec.t_ns / 1e9, *np.asarray(rec.raw, dtype=float).T]
        lines = [','.join(names + (['label'] if rec.labels is not None else []))]
        for i in range(len(rec)):
            row = [f'{c[i]:.9f}' if k == 0 else f'{c[i]:g}' for k, c in enumerate(cols)]
            if rec.labels is not None:
                row.append(str(rec.labels[i]))
            lines.append(','.join(row))
        path.write_text('\n'.join(lines) + '\n')
        return path
    main = to_csv(show, tmp_path / 'show.csv', ['time_s', 'ax', 'ay', 'az'])
    ref = to_csv(rot, tmp_path / 'rot.csv', ['t_s', 'raw_x', 'raw_y', 'raw_z'])
    argv = ['evaluate', str(main), '--columns', 'time_s,ax,ay,az', '--units', 'counts',
            '--reference', str(ref), '--json']
    assert cli.main(argv) == 0, capsys.readouterr().err
    from_csv = _one_json(capsys.readouterr().out)
    assert cli.main(argv[:-3] + ['--reference', str(rot), '--json']) == 0
    from_bags = _one_json(capsys.readouterr().out)   # the same reference, from its bag
    for name in ('gietzelt2008', 'gravity'):
        assert from_csv['methods'][name]['error_vs_reference_g'] == pytest.approx(
            from_bags['methods'][name]['error_vs_reference_g'], rel=1e-6, abs=1e-9)
    # and a reference of another dialect gets its options by name
    assert cli.main(argv[:-3] + ['--reference', str(ref), '--reference-columns',
                                 'nope,raw_x,raw_y,raw_z', '--json']) == 2
    assert "no column 'nope'" in capsys.readouterr().err


def test_unusable_bag_files_are_one_line_errors(bags, tmp_path, capsys):
    """A symlink loop, a FIFO (reading would block) and a multi-line reason: exit 2, one line."""
    import shutil
    show, _ = bags
    loop = tmp_path / 'loop'
    loop.mkdir()
    shutil.copy(show / 'metadata.yaml', loop / 'metadata.yaml')
    mcap = next(show.glob('*.mcap')).name
    (loop / mcap).symlink_to(loop / mcap)   # ELOOP on open: an OSError of its own kind
    fifo = tmp_path / 'pipe.mcap'
    os.mkfifo(fifo)
    for path in (loop, fifo):
        code = cli.main(['calibrate', str(path), '--method', 'gravity', '--json'])
        captured = capsys.readouterr()
        assert code == 2, captured.err
        assert len(captured.err.strip().splitlines()) == 1, captured.err
        assert _one_json(captured.out)['exit_code'] == 2


def test_rotational_reference_without_finite_samples_exits_3(bags, tmp_path, capsys):
    show, _ = bags
    empty = tmp_path / 'nan_rot'
    n = 400
    write_recording(empty, Recording(t_ns=np.arange(n, dtype=np.int64) * 50_000_000,
                                     raw=np.full((n, 3), np.nan)))
    code = cli.main(['evaluate', str(show), '--reference', str(empty), '--json'])
    captured = capsys.readouterr()
    assert code == 3 and len(captured.err.strip().splitlines()) == 1, captured.err


def _result(**info):
    base = {'bag': 'r.csv', 'samples': 100, 'used_samples': 100, 'method': 'gravity',
            'offset': [0.0] * 3, 'sensitivity': [1.0] * 3}
    return dict(base, info=info) if info else base


def test_the_text_says_how_good_the_map_is_and_what_the_data_could_not_give():
    from accel_selfcal.tools.calibrate import quality_notes, summary, THIN_STILL_WINDOWS
    assert THIN_STILL_WINDOWS == 6
    good = _result(error_before_g=0.048, error_after_g=0.003, still_windows=53,
                   axes={'x': 'offset+gain', 'y': 'prior', 'z': 'offset+gain'})
    assert quality_notes(good) == [
        'still-window error: 48.0 mg with the prior, 3.0 mg with this map over 53 still '
        'windows',
        'note: y not identified by the still windows: it leans on the prior (record in '
        'more orientations)']
    text = summary(good)
    assert text.startswith('recording: r.csv (100 samples, 100 used)\n')
    assert 'still-window error: 48.0 mg' in text
    thin = _result(error_before_g=0.0053, error_after_g=0.0013, still_windows=1)
    assert quality_notes(thin)[1] == (
        'note: the fit rests on 1 still window: record longer, or still in more '
        'orientations, for a calibration to trust')
    assert 'rests on 5 still windows' in quality_notes(dict(thin, info=dict(
        thin['info'], still_windows=5)))[1]
    assert not any('rests on' in n for n in quality_notes(dict(thin, info=dict(
        thin['info'], still_windows=6))))
    worse = _result(error_before_g=0.01, error_after_g=0.07, still_windows=40)
    assert quality_notes(worse)[1] == (
        'note: this map raises the still-window error: keep the prior')
    two = _result(axes={'x': 'prior', 'y': 'prior', 'z': 'offset'})
    assert quality_notes(two) == ['note: x, y not identified by the still windows: they lean '
                                  'on the prior (record in more orientations)']
    damaged = dict(_result(), device={'damage': ['sector 3: checksum', 'sector 9: x']})
    assert quality_notes(damaged) == [
        'note: 2 damaged blocks read around (the times have gaps there): sector 3: checksum']
    assert quality_notes(_result()) == []
    # another method: actipy's 10 s windows (what --apply reports), and none still enough
    median = dict(_result(), method='gietzelt2008', error_before_mg=2.9, error_after_mg=28.6,
                  still_windows=20)
    assert quality_notes(median) == [
        'still-window error: 2.9 mg with the prior, 28.6 mg with this map over 20 still 10 s '
        'windows', 'note: this map raises the still-window error: keep the prior']
    none = dict(_result(), error_before_mg=None, error_after_mg=None, still_windows=0)
    assert quality_notes(none) == ['note: no 10 s window is still enough (sd under 13 mg on '
                                   'every axis) to measure how good this map is']
    assert quality_notes(dict(none, apply={'path': 'x'})) == []   # said on the apply line
    crossed = dict(good, model={'chosen': 'offset+gain+cross', 'reason': 'r'})
    assert '(the cross-axis terms are marginalised, not applied' in summary(crossed)
    assert 'marginalised' not in summary(dict(good, model={'chosen': 'offset+gain'}))


def test_start_is_a_date_only_where_the_times_carry_one():
    from types import SimpleNamespace
    from accel_selfcal.tools.calibrate import ABSOLUTE_TIME_NS, describe_input

    class Rec(SimpleNamespace):
        def __len__(self):
            return len(self.t_ns)
    assert ABSOLUTE_TIME_NS == 10**17
    for t0, start in ((0, None), (ABSOLUTE_TIME_NS - 1, None),
                      (ABSOLUTE_TIME_NS, '1973-03-03T09:46:40.000'),
                      (1_714_557_600_000_000_000, '2024-05-01T10:00:00.000')):
        r = Rec(meta={'input_units': 'g'}, rate_hz=20.0, temperature=None,
                t_ns=np.array([t0, t0 + 50_000_000]))
        assert describe_input(r)['start'] == start, t0


def test_calibrate_reports_the_still_window_error_of_every_method(bags, capsys):
    show, _ = bags
    assert cli.main(['calibrate', str(show), '--method', 'gietzelt2008', '--json']) == 0
    result = _one_json(capsys.readouterr().out)
    assert result['still_windows'] > 0
    assert result['error_before_mg'] > 0 and result['error_after_mg'] > 0
    assert cli.main(['calibrate', str(show), '--method', 'gravity', '--json']) == 0
    gravity = _one_json(capsys.readouterr().out)
    assert 'error_before_mg' not in gravity and gravity['info']['error_after_g'] > 0
