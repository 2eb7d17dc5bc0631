"""accel_selfcal/streamed.py's pieces by value: Regroup's blocks (every loop bounded, so a
mutant that loops fails at once), the first row group's rate, and the fit's pass over a
stand-in for ParquetPasses (constructed chunks, no file).
"""
import itertools
import warnings

import numpy as np
import pytest

from accel_selfcal import streamed
from bars import StepBar


def _take(gen, most):
    """The items of ``gen``, failing if it yields more than ``most`` (a loop bounded)."""
    got = [b.copy() for b in itertools.islice(gen, most + 1)]
    assert len(got) <= most, f'more than {most} blocks'
    return got


def test_regroup_blocks_by_value_with_every_loop_bounded():
    rows = np.arange(30.0).reshape(10, 3)
    regroup = streamed.Regroup(4)
    assert regroup.size == 4
    got = _take(regroup.push(rows[:3]), 0)              # 3 rows kept
    assert got == [] and regroup._filled == 3
    got = _take(regroup.push(rows[3:4]), 1)              # the 4th completes the block
    assert len(got) == 1 and got[0].tolist() == rows[:4].tolist()
    assert regroup._filled == 0
    got = _take(regroup.push(rows[4:10]), 1)             # one block of 4, 2 rows kept
    assert len(got) == 1 and got[0].tolist() == rows[4:8].tolist()
    assert regroup._filled == 2
    got = _take(regroup.rest(), 1)
    assert len(got) == 1 and got[0].tolist() == rows[8:10].tolist()
    assert _take(regroup.rest(), 0) == [] and regroup._filled == 0


def test_regroup_a_chunk_that_completes_a_block_and_holds_more():
    rows = np.arange(45.0).reshape(15, 3)
    regroup = streamed.Regroup(4)
    assert _take(regroup.push(rows[:2]), 0) == []
    got = _take(regroup.push(rows[2:13]), 3)             # 2 + 11 rows: blocks of 4, 4, 4; 1 kept
    assert [b.tolist() for b in got] == [rows[0:4].tolist(), rows[4:8].tolist(),
                                         rows[8:12].tolist()]
    assert regroup._filled == 1
    got = _take(regroup.push(rows[13:15]), 0)            # 1 + 2 < 4
    assert got == [] and regroup._filled == 3
    got = _take(regroup.rest(), 1)
    assert [b.tolist() for b in got] == [rows[12:15].tolist()]


def test_regroup_exact_blocks_keep_nothing_and_the_buffer_is_made_once():
    rows = np.arange(24.0).reshape(8, 3)
    regroup = streamed.Regroup(4)
    got = _take(regroup.push(rows), 2)
    assert [b.tolist() for b in got] == [rows[:4].tolist(), rows[4:].tolist()]
    assert regroup._filled == 0 and regroup._buf is None
    assert _take(regroup.rest(), 0) == []
    _take(regroup.push(rows[:1]), 0)
    buf = regroup._buf
    assert buf.shape == (4, 3) and buf.dtype == rows.dtype
    _take(regroup.push(rows[1:6]), 1)
    assert regroup._buf is buf and regroup._filled == 2
    ints = streamed.Regroup(3)
    _take(ints.push(np.arange(4, dtype=np.int16)), 1)
    assert ints._buf.shape == (3,) and ints._buf.dtype == np.int16
    assert [b.tolist() for b in _take(ints.rest(), 1)] == [[3]]


def test_regroup_size_one_and_an_empty_push():
    rows = np.arange(9.0).reshape(3, 3)
    regroup = streamed.Regroup(1)
    got = _take(regroup.push(rows), 3)
    assert [b.tolist() for b in got] == [[r.tolist()] for r in rows]
    assert _take(regroup.push(rows[:0]), 0) == [] and _take(regroup.rest(), 0) == []
    regroup = streamed.Regroup(2.0)   # (a size given as a float: an int)
    assert regroup.size == 2 and isinstance(regroup.size, int)


def test_the_first_row_groups_rate():
    scale = 1
    t = np.arange(5, dtype=np.int64) * 10_000_000
    assert streamed._first_rate((t, None), scale) == 100.0
    assert streamed._first_rate((np.array([0.0, 0.02, 0.04, 0.05]), None), 10 ** 9) == \
        pytest.approx(50.0, rel=1e-12)
    assert streamed._first_rate((np.array([0, 5, 10], np.int64), None), 2) == 1e8
    assert streamed._first_rate(None, scale) is None
    assert streamed._first_rate((None, None), scale) is None
    assert streamed._first_rate((np.array([7], np.int64), None), scale) is None
    assert streamed._first_rate((np.array([0, 10], np.int64), None), scale) == 1e8
    assert streamed._first_rate((np.array([3, 3, 3], np.int64), None), scale) is None
    assert streamed._first_rate((np.array([0, 1, 2], np.int64), None), scale) == 1e9


# -- the fit's pass and the write's, over a stand-in for ParquetPasses ------------------------
class _File:
    def __init__(self, units='g', scale=1):
        import pathlib
        self.path, self.units, self.scale = pathlib.Path('/data/rec.parquet'), units, scale


class _Passes:
    """ParquetPasses' surface: ``rows``, ``file``, ``null_time``, ``chunks()``, ``head()``.

    ``chunks()`` yields (the times on the first pass, None after; a chunk of samples) and
    counts the passes; more than ``most`` passes fail (a loop bounded).
    """

    def __init__(self, parts, t_ns=None, units='g', rate=100.0, most=4, null_time=False):
        self.parts = [np.asarray(p, dtype=np.float64) for p in parts]
        self.rows = sum(p.shape[0] for p in self.parts)
        self.file = _File(units)
        self.null_time = null_time
        self.t_ns = np.arange(self.rows, dtype=np.int64) * 10_000_000 if t_ns is None else t_ns
        self.rate, self.most, self.passes, self.heads = rate, most, 0, 0

    def chunks(self):
        self.passes += 1
        assert self.passes <= self.most, 'more passes than the bound'
        lo = 0
        for p in self.parts:
            times = self.t_ns[lo:lo + p.shape[0]] if self.passes == 1 else None
            lo += p.shape[0]
            yield times, p

    def head(self):
        from accel_selfcal.core.types import Recording
        self.heads += 1
        return Recording(t_ns=self.t_ns, raw=np.zeros((self.rows, 3)), rate_hz=self.rate,
                         meta={'input_units': self.file.units, 'non_finite_raw': None})


def _rows(n, seed=0):
    return np.random.default_rng(seed).normal(0.0, 0.01, (n, 3)) + [0.0, 0.0, 1.0]


def _finite(passes, wanted=(200, 0.5), settings=None):
    s = streamed.Streamed(passes)
    counts = {'used': 0, 'non_finite': 0}
    chunks = passes.chunks()
    first = next(chunks, None)
    bar = StepBar()
    settings = settings or (lambda rate: wanted)
    got = [r for r in itertools.islice(
        s._finite_rows(first, chunks, counts, bar, settings, wanted), 50)]
    return s, counts, bar, got


def test_the_fit_is_given_the_finite_rows_of_each_chunk_and_they_are_counted():
    parts = [_rows(5, 1), _rows(4, 2), np.full((3, 3), np.nan), _rows(6, 3)]
    parts[1][[0, 2], 1] = np.nan
    parts[3][5, 0] = np.inf
    parts[3][1] = [np.inf, -np.inf, 0.0]   # (inf - inf: no warning)
    passes = _Passes(parts)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        s, counts, bar, got = _finite(passes)
    assert counts == {'used': 5 + 2 + 0 + 4, 'non_finite': 0 + 2 + 3 + 2}
    assert [g.shape[0] for g in got] == [5, 2, 4]   # an all-NaN chunk gives nothing
    assert got[0] is passes.parts[0]                # a finite chunk is handed on as it is
    np.testing.assert_array_equal(got[1], passes.parts[1][[1, 3]])
    np.testing.assert_array_equal(got[2], passes.parts[3][[0, 2, 3, 4]])
    assert bar.steps == [5, 4, 3, 6]
    assert s.head.meta['non_finite_raw'] == 7 and passes.heads == 1


def test_the_unit_check_sees_every_strideth_row_of_the_whole_recording(monkeypatch):
    from accel_selfcal.recordings import common
    seen = []
    monkeypatch.setattr(common, '_check_unit_rows',
                        lambda path, sub, units: seen.append((str(path), sub.copy(), units)))
    monkeypatch.setattr(common, 'unit_stride', lambda n: 3)
    parts = [_rows(k, k) for k in (4, 5, 7, 2, 1, 6)]
    whole = np.concatenate(parts)
    _finite(_Passes(parts))
    assert len(seen) == 1 and seen[0][0] == '/data/rec.parquet' and seen[0][2] == 'g'
    np.testing.assert_array_equal(seen[0][1], whole[::3])
    seen.clear()
    _finite(_Passes(parts, units='counts'))   # counts: no unit check
    _finite(_Passes([_rows(9)]))              # under ten rows: none
    assert seen == []


def test_a_wrong_unit_is_the_reads_error_after_the_pass():
    from accel_selfcal.recordings import RecordingError
    passes = _Passes([_rows(20) * 9.80665])
    with pytest.raises(RecordingError, match='which is m/s.2, not g'):
        _finite(passes)


def test_no_rows_at_all_or_none_finite_is_no_finite_sample():
    from accel_selfcal.core.errors import InsufficientDataError
    for parts in ([], [np.full((12, 3), np.nan)]):
        passes = _Passes(parts)
        with pytest.raises(InsufficientDataError, match='no finite raw sample'):
            _finite(passes)


def test_a_null_time_gives_way_to_the_whole_read():
    passes = _Passes([_rows(12)], null_time=True)
    with pytest.raises(streamed._NullTime):
        _finite(passes)
    assert passes.heads == 0


def test_a_window_other_than_the_recordings_is_scanned_again():
    passes = _Passes([_rows(12)], rate=50.0)
    with pytest.raises(streamed._Rescan) as again:
        _finite(passes, wanted=(200, 0.5), settings=lambda rate: (int(rate), 0.25))
    assert again.value.settings == (50, 0.25) and again.value.args == ((50, 0.25),)
    s, counts, _, got = _finite(passes, wanted=(50, 0.25),
                                settings=lambda rate: (int(rate), 0.25))
    assert counts['used'] == 12


@pytest.fixture
def fit(monkeypatch, recorded_bars):
    """calibrate_gravity replaced: it takes every row and records what it was given (and no
    bar draws)."""
    import accel_selfcal.core.gravity as gravity
    calls = []

    def calibrate_gravity(rows, window_size, threshold, prior):
        calls.append([None, window_size, threshold, prior])   # (a rescan raises in the rows)
        calls[-1][0] = sum(r.shape[0] for r in rows)
        calls[-1] = tuple(calls[-1])
        return 'CAL'
    monkeypatch.setattr(gravity, 'calibrate_gravity', calibrate_gravity)
    return calls


def test_calibrate_with_the_defaults_at_the_rate_of_the_first_row_group(fit, recorded_bars):
    from accel_selfcal.evaluation import default_settings, gravity_prior_of
    from accel_selfcal.core.types import Recording
    parts = [_rows(30, 1), _rows(30, 2)]
    parts[1][3] = np.nan
    passes = _Passes(parts, rate=100.0)
    s = streamed.Streamed(passes)
    ws, th = default_settings(100.0)
    assert s.calibrate(None, None, progress=True) == ('CAL', 59, ws, th)
    want_prior = gravity_prior_of(Recording(t_ns=np.zeros(0, np.int64), raw=np.zeros((0, 3)),
                                            meta={'input_units': 'g'}))
    assert [c[:3] for c in fit] == [(59, ws, th)]
    assert fit[0][3].mean == want_prior.mean and fit[0][3].source == want_prior.source
    assert [b.args[:3] for b in recorded_bars] == [(60, 'fitting rec.parquet', True)]
    assert s.head.meta['non_finite_raw'] == 1 and passes.passes == 1
    s = streamed.Streamed(_Passes(parts))
    assert s.calibrate(7, 0.125, progress=False) == ('CAL', 59, 7, 0.125)
    assert recorded_bars[-1].args[:3] == (60, 'fitting rec.parquet', False)
    assert s.head.meta['non_finite_raw'] == 1


def test_calibrate_scans_again_once_at_the_recordings_rate(fit):
    from accel_selfcal.evaluation import default_settings
    t_ns = np.concatenate([np.arange(30) * 20_000_000,     # the first chunk at 50 Hz
                           600_000_000 + np.arange(1, 31) * 10_000_000]).astype(np.int64)
    passes = _Passes([_rows(30, 1), _rows(30, 2)], t_ns=t_ns, rate=100.0)
    s = streamed.Streamed(passes)
    ws, th = default_settings(100.0)
    assert default_settings(50.0) != (ws, th)
    assert s.calibrate(None, None) == ('CAL', 60, ws, th)
    assert [tuple(c[1:3]) for c in fit] == [default_settings(50.0), (ws, th)]
    assert passes.passes == 2 and passes.heads == 1
    assert s.head.meta['non_finite_raw'] == 0
    # given both: no default taken, no second scan
    fit.clear()
    passes = _Passes([_rows(30, 1), _rows(30, 2)], t_ns=t_ns, rate=100.0)
    assert streamed.Streamed(passes).calibrate(40, 0.2) == ('CAL', 60, 40, 0.2)
    assert passes.passes == 1


def test_calibrate_of_no_rows_and_of_a_null_time(fit):
    from accel_selfcal.core.errors import InsufficientDataError
    with pytest.raises(InsufficientDataError):
        streamed.Streamed(_Passes([])).calibrate(None, None)
    null = streamed.Streamed(_Passes([_rows(12)], null_time=True))
    assert null.calibrate(None, None) is None


def test_apply_gives_the_error_blocks_the_rows_the_finite_flag_and_progress(monkeypatch):
    from accel_selfcal import signal_out
    from accel_selfcal.core.calibration import CalibrationMap
    made, written = [], []

    class Errors(signal_out.BlockErrors):
        def __init__(self, rate_hz, rows, before, after, finite=True):
            made.append((rate_hz, rows, finite))
            super().__init__(rate_hz, rows, before, after, finite)

    def write(out_path, head, cal, progress=None, blocks=None):
        written.append(progress)
        return {'rows': sum(b[1].shape[0] for b in blocks)}
    monkeypatch.setattr(signal_out, 'BlockErrors', Errors)
    monkeypatch.setattr(signal_out, 'write_calibrated', write)
    cal = CalibrationMap(offset=[0.0, 0.0, 0.0], sensitivity=[1.0, 1.0, 1.0])
    for nan, progress in ((False, True), (True, False)):
        parts = [_rows(30, 1), _rows(30, 2)]
        if nan:
            parts[0][4, 2] = np.nan
        s = streamed.Streamed(_Passes(parts))
        _finite(s.passes)
        s.head = s.passes.head()
        s.head.meta['non_finite_raw'] = int(nan)
        s.passes.passes = 1
        got = s.apply(cal, '/tmp/unused.parquet', progress=progress)
        assert got['apply'] == {'rows': 60}
        assert made[-1] == (100.0, 60, not nan) and written[-1] is progress


# -- which calibrate runs are streamed ---------------------------------------------------------
def _parquet(path, time_name='time', time=None):
    pa = pytest.importorskip('pyarrow')
    pq = pytest.importorskip('pyarrow.parquet')
    n = 12
    raw = _rows(n)
    if time is None:
        time = pa.array(np.arange(n, dtype=np.int64) * 10_000_000, pa.timestamp('ns'))
    pq.write_table(pa.table({time_name: time, 'ax_g': raw[:, 0], 'ay_g': raw[:, 1],
                             'az_g': raw[:, 2]}), path, row_group_size=5)
    return path


class _Args:
    """calibrate's arguments: only those given are attributes (getattr's defaults)."""

    def __init__(self, **given):
        self.__dict__.update(given)


def test_open_streamed_takes_a_gravity_apply_of_a_parquet_file(tmp_path):
    src = _parquet(tmp_path / 'r.parquet')
    out = tmp_path / 'o.parquet'
    got = streamed.open_streamed(_Args(bag=src, method='gravity', apply=out))
    assert isinstance(got, streamed.Streamed) and got.head is None
    f = got.passes.file
    assert (f.units, f.t_name, f.axes, f.scale) == ('g', 'time', ['ax_g', 'ay_g', 'az_g'], 1)
    assert streamed.open_streamed(_Args(bag=src, method='gravity', apply=tmp_path / 'o.csv'))
    for args in (_Args(bag=src, apply=out),                                # no method
                 _Args(bag=src, method='rotational', apply=out),
                 _Args(bag=src, method='gravity'),                         # no apply
                 _Args(bag=src, method='gravity', apply=None),
                 _Args(bag=src, method='gravity', apply=''),
                 _Args(bag=src, method='gravity', apply=tmp_path / 'o.mcap'),
                 _Args(bag=tmp_path / 'gone.parquet', method='gravity', apply=out)):
        assert streamed.open_streamed(args) is None


def test_open_streamed_passes_on_the_units_columns_and_time_unit(tmp_path):
    pa = pytest.importorskip('pyarrow')
    src = _parquet(tmp_path / 'r.parquet', 'stamp', pa.array(np.arange(12) * 10, pa.int64()))
    got = streamed.open_streamed(_Args(bag=src, method='gravity', apply=tmp_path / 'o.parquet',
                                       units='m/s^2', columns='stamp,az_g,ay_g,ax_g',
                                       time_unit='ms'))
    f = got.passes.file
    assert (f.units, f.t_name, f.axes, f.scale, f.named) == (
        'm/s^2', 'stamp', ['az_g', 'ay_g', 'ax_g'], 1_000_000, True)
    got = streamed.open_streamed(_Args(bag=src, method='gravity', apply=tmp_path / 'o.parquet',
                                       units=None, columns=None, time_unit=None))
    f = got.passes.file
    assert (f.units, f.t_name, f.scale, f.named) == ('g', 'stamp', 1, False)
