"""Negative safety cases: what must be refused, kept or left alone (issue 30).

Lock ordering (a refused second calibrator touches nothing of the holder's), state files of
an older or newer version, stray bytes in the serial stream, compressed recordings whose
end cannot be checked, and a cohort worker's death that must never become a cached result.
"""
import datetime
import gzip
import json
import os

import numpy as np
import pytest

from accel_selfcal.state_store import StateLocked, StateStore, STATE_FORMAT, STATE_VERSION


# -- the state file's lock -----------------------------------------------------------------
def test_a_refused_second_calibrator_leaves_the_holders_temporary_file(tmp_path):
    """The holder is saving (its ``.state.json.<random>.tmp`` exists); a second store on
    the same file is refused with StateLocked and must not remove that file; once the
    holder is gone, the next locker cleans it up."""
    path = tmp_path / 'state.json'
    holder = StateStore(path)
    assert holder.lock()
    saving = tmp_path / '.state.json.k2j3h4.tmp'
    saving.write_text('{"partial": ')
    second = StateStore(path)
    with pytest.raises(StateLocked, match='in use by another calibrator'):
        second.lock()
    assert saving.read_text() == '{"partial": ' and not second.locked
    assert second.removed_tmp == []
    holder.save({'n': 1})
    assert saving.exists() and StateStore(path).load() == {'n': 1}
    holder.unlock()
    third = StateStore(path)
    assert third.lock()
    assert third.removed_tmp == [saving.name] and not saving.exists()
    assert third.load() == {'n': 1}
    third.unlock()


def test_the_holders_pid_is_named_in_the_refusal(tmp_path):
    holder = StateStore(tmp_path / 's.json')
    assert holder.lock()
    with pytest.raises(StateLocked, match=f'pid {os.getpid()}'):
        StateStore(tmp_path / 's.json').lock()
    holder.unlock()


# -- state versions ------------------------------------------------------------------------
@pytest.mark.parametrize('version', [STATE_VERSION - 1, STATE_VERSION + 1, '1', None])
def test_older_or_newer_state_versions_are_moved_aside_not_read(tmp_path, version):
    path = tmp_path / 'state.json'
    envelope = {'format': STATE_FORMAT, 'version': version, 'payload': {'n': 2}}
    path.write_text(json.dumps(envelope))
    store = StateStore(path)
    assert store.load() is None
    assert f'state version {version!r}' in store.last_problem
    assert not path.exists()
    (moved,) = tmp_path.glob('state.json.corrupt-*')
    assert json.loads(moved.read_text()) == envelope   # kept byte for byte for a human


def test_a_pipeline_state_of_another_version_is_refused():
    from accel_selfcal.core.errors import StateError
    from accel_selfcal.core.pipeline import PipelineConfig, StreamingPipeline
    from accel_selfcal.core.calibration import CalibrationMap
    pipe = StreamingPipeline(PipelineConfig(window_size=10), CalibrationMap.nominal(4.0))
    state = pipe.get_state()
    for version in (state['version'] - 1, state['version'] + 1):
        with pytest.raises(StateError, match='version'):
            pipe.set_state(dict(state, version=version))
    pipe.set_state(state)   # its own version still loads


# -- stray bytes in the serial stream ------------------------------------------------------
def _frame(x, y, z):
    return bytes([0x78, x, 0x79, y, 0x7A, z])


# (not a frame cut one byte short, 'x?y?z': with the next frame's 'x' it is an exact frame,
# and the earliest exact frame wins, as documented in FrameParser)
@pytest.mark.parametrize('junk', [b'\x00', b'x', b'xx', b'x\x01y', b'x\x01y\x02',
                                  b'\xff\x78\x10\x79', b'zyx', b'\x00' * 40])
def test_stray_bytes_between_frames_are_counted_never_a_sample(junk):
    """Junk between frames (including letters that start a frame that never completes)
    costs only its own bytes: every real frame after it is read, in order, exactly."""
    from accel_selfcal.zstar.protocol import FrameParser
    frames = [(128, 120, 151), (1, 2, 3), (0x78, 0x79, 0x7A), (255, 0, 128)]
    stream = _frame(*frames[0]) + junk + b''.join(_frame(*f) for f in frames[1:])
    for chunk in (1, 2, 5, len(stream)):
        p = FrameParser()
        got = []
        for k in range(0, len(stream), chunk):
            got += p.feed(stream[k:k + chunk])
        assert [(s.x, s.y, s.z) for s in got] == frames, (junk, chunk)
        assert p.frames_ok == 4 and p.pending == 0
        assert p.bytes_discarded == len(junk) and p.resyncs == 1, (junk, chunk, p.stats())


# -- compressed recordings: no end check ---------------------------------------------------
def _actilife(path, rate, n, drop_first):
    start = datetime.datetime(2023, 8, 18, 9, 6, 0)
    lines = ['------------ Data File Created By ActiGraph GT3X+ ActiLife v6.13.5 Firmware '
             f'v1.7.2 date format M/d/yyyy at {rate} Hz  Filter Normal -----------',
             'Serial Number: TAS1H45190074', 'Start Time 09:06:00', 'Start Date 8/18/2023',
             'Epoch Period (hh:mm:ss) 00:00:00', 'Download Time 15:16:26',
             'Download Date 8/30/2023', 'Current Memory Address: 0',
             'Current Battery Voltage: 3.75     Mode = 12',
             '--------------------------------------------------',
             'Timestamp,Accelerometer X,Accelerometer Y,Accelerometer Z']
    rng = np.random.default_rng(3)
    for k in range(drop_first, n):
        when = start + datetime.timedelta(microseconds=round(k * 1e6 / rate))
        x, y, z = np.round([0.01, -0.02, 1.0] + rng.normal(0, 0.01, 3), 3)
        lines.append(f'8/18/2023 {when:%H:%M:%S}.{when.microsecond // 1000:03d},'
                     f'{x:.3f},{y:.3f},{z:.3f}')
    text = ('\r\n'.join(lines) + '\r\n').encode()
    path.write_bytes(gzip.compress(text) if path.suffix == '.gz' else text)
    return path


@pytest.mark.parametrize('name', ['rec.csv.gz', 'rec.csv'])
def test_actilife_file_missing_its_first_rows_is_refused(tmp_path, name):
    """A gzip file is not read from its end, so its last Timestamp is not checked: the
    first row's is the only check, and a file missing its first 50 rows (each stamp
    0.5 s after the preamble's clock) must be refused, not read shifted."""
    from accel_selfcal.recordings import read_input, RecordingError
    path = _actilife(tmp_path / name, 100, 3000, drop_first=50)
    with pytest.raises(RecordingError, match='rows are missing') as err:
        read_input(path)
    assert 'row 1 is stamped 8/18/2023 09:06:00.500' in str(err.value)
    whole = read_input(_actilife(tmp_path / ('ok_' + name), 100, 3000, drop_first=0))
    assert whole.t_ns[0] == 1_692_349_560_000_000_000 and len(whole) == 3000


# -- the cohort's resume cache -------------------------------------------------------------
def _die_on_dead(task):
    if os.path.basename(task['path']).startswith('dead'):
        os._exit(7)   # the worker process dies, as under the OOM killer
    from accel_selfcal import cohort
    return cohort._ORIGINAL_RUN_ONE(task)   # noqa: SLF001


def test_a_worker_death_is_never_written_to_the_resume_cache(tmp_path, monkeypatch):
    """A worker that dies: the row says so (with its exit status), and nothing is
    stored for it, so the next run computes the recording instead of reusing the crash."""
    from accel_selfcal import cohort
    rec = tmp_path / 'dead.csv'
    rec.write_text('t,ax_g,ay_g,az_g\n'
                   + ''.join(f'{k * 0.05:.2f},0,0,1\n' for k in range(40)))
    settings = cohort.command_settings('calibrate', ['--method', 'gravity'])
    monkeypatch.setattr(cohort, '_ORIGINAL_RUN_ONE', cohort.run_one, raising=False)
    monkeypatch.setattr(cohort, 'run_one', _die_on_dead)
    run = cohort.Cohort('calibrate', [rec], settings, tmp_path / 's', jobs=2, progress=False)
    (row,) = run.run()['rows']
    assert row['status'] == 'failed' and row['error_kind'] == 'worker'
    # the worker is a process of its own (issue 26 item 2): its exit is named
    assert 'the worker process running this recording exited with status 7' in row['error']
    assert not list((tmp_path / 's').glob('rows/*.json'))
    monkeypatch.setattr(cohort, 'run_one', cohort._ORIGINAL_RUN_ONE)   # noqa: SLF001
    again = cohort.Cohort('calibrate', [rec], settings, tmp_path / 's', jobs=1,
                          progress=False)
    summary = again.run()
    (row,) = summary['rows']
    assert (summary['computed'], summary['reused']) == (1, 0)
    assert row['error_kind'] != 'worker' and not row['cached']
