"""recordings/common.py's shared checks by value: columns, the time checks and their
shortcuts, the unit check's rows and bounds, the values' non-finite count.

Constructed arrays and names only (no file), each answer exact; what the shortcuts save
(no copy of a nanosecond clock, no median of every step of a regular one, the steps taken
a block at a time) is pinned through spies on numpy.
"""
import warnings

import numpy as np
import pytest

from accel_selfcal.recordings import RecordingError, common

S = 1_000_000_000


def _time_steps(t):
    """The first bad step, else the median step, as ``_checked_times`` takes them."""
    bad, low, high = common._step_bounds(t)
    return (bad, None) if low is None else (None, common._median_step(t, low, high))


# -- columns ----------------------------------------------------------------------------------
def test_given_columns_have_a_unit_only_when_all_three_axes_share_it():
    pick = common._pick_columns
    names = ['t', 'ax_g', 'ay_ms2', 'az_ms2']
    want = ('t', ('ax_g', 'ay_ms2', 'az_ms2'), None)
    assert pick(names, 't,ax_g,ay_ms2,az_ms2', 'w') == want
    names = ['t', 'ax_ms2', 'ay_g', 'az_g']
    assert pick(names, 't,ax_ms2,ay_g,az_g', 'w') == ('t', ('ax_ms2', 'ay_g', 'az_g'), None)
    names = ['t', 'ax_g', 'ay_g', 'az_g']
    assert pick(names, 't,ax_g,ay_g,az_g', 'w') == ('t', ('ax_g', 'ay_g', 'az_g'), 'g')


@pytest.mark.parametrize('time', ['t (s)', 'T [ms]', 'time (us)', 'Timestamp [ns]',
                                  'timestamp(s)'])
def test_a_time_column_is_found_by_its_name_before_a_bracketed_unit(time):
    names = [time, 'acc_x', 'acc_y', 'acc_z']
    assert common._pick_columns(names, None, 'w') == (time, ('acc_x', 'acc_y', 'acc_z'), None)


@pytest.mark.parametrize('time, ns', [('millis', 1_000_000), ('micros', 1_000)])
def test_an_arduino_clock_name_is_a_time_column_in_its_own_unit(time, ns):
    names = [time, 'accX', 'accY', 'accZ']
    assert common._pick_columns(names, None, 'w') == (time, ('accX', 'accY', 'accZ'), None)
    assert common._time_scale(time) == (ns, True)


def test_one_triple_of_another_stem_is_taken_as_it_is():
    names = ['t', 'wrist_acc_x', 'wrist_acc_y', 'wrist_acc_z']
    assert common._pick_columns(names, None, 'w') == (
        't', ('wrist_acc_x', 'wrist_acc_y', 'wrist_acc_z'), None)


# -- times ------------------------------------------------------------------------------------
def test_an_implausible_rate_is_said_read_unless_the_unit_was_named():
    t, raw = np.array([0.0, 1000.0]), np.zeros((2, 3))
    with pytest.raises(RecordingError) as err:
        common._recording('p', t, raw, S, 'g', None, 'x', {'time': 't'})
    assert "times in 't' read as s give a sample rate of 0.001 Hz" in str(err.value)
    with pytest.raises(RecordingError) as err:
        common._checked_times('p', t, S, 't')
    assert "times in 't' read as s give" in str(err.value)
    with pytest.raises(RecordingError) as err:
        common._checked_times('p', t, S, 't', True)
    assert "times in 't' named as s give" in str(err.value)


def test_a_device_clock_rate_is_its_step_in_nanoseconds():
    t = np.array([0, 10_000, 20_000], np.int64)   # microseconds: 100 Hz
    t_ns, rate = common._checked_times('p', t, 1000, 't', clock='device')
    assert t_ns.tolist() == [0, 10_000_000, 20_000_000] and rate == 100.0
    with pytest.raises(RecordingError) as err:   # 1 us steps: 1 MHz
        common._checked_times('p', np.array([0, 1, 2], np.int64), 1000, 't',
                              clock='device')
    assert "the device clock's times give a sample rate of 1e+06 Hz" in str(err.value)


def test_the_rate_of_float_nanoseconds_is_that_of_the_rounded_times():
    t = np.array([0.0, 10_000.4, 20_000.8])   # ns as floats: rounded to 0, 10000, 20001
    t_ns, rate = common._checked_times('p', t, 1, 't', explicit=True)
    assert t_ns.tolist() == [0, 10_000, 20_001] and t_ns.dtype == np.int64
    assert rate == 1e9 / 10_000.5


def test_integer_times_in_another_unit_give_the_rate_in_hz():
    t = np.array([0, 10_000, 20_000, 30_000], np.int64)   # microseconds
    t_ns, rate = common._checked_times('p', t, 1000, 't')
    assert t_ns.tolist() == [0, 10_000_000, 20_000_000, 30_000_000] and rate == 100.0
    t = np.array([0, 10, 20], np.uint16)   # milliseconds, unsigned
    t_ns, rate = common._checked_times('p', t, 1_000_000, 't')
    assert t_ns.tolist() == [0, 10_000_000, 20_000_000] and rate == 100.0


class _Spy:
    """Records the size of every array a numpy function is called with."""

    def __init__(self, monkeypatch, name):
        self.sizes = []
        real = getattr(np, name)

        def spy(a, *args, **kw):
            self.sizes.append(np.asarray(a).size)
            return real(a, *args, **kw)
        monkeypatch.setattr(np, name, spy)


def test_a_nanosecond_clock_is_neither_copied_nor_given_a_median_of_every_step(monkeypatch):
    t = 1_700_000_000 * S + np.arange(1000, dtype=np.int64) * 10_000_000
    median = _Spy(monkeypatch, 'median')
    t_ns, rate = common._checked_times('p', t, 1, 't')
    assert np.shares_memory(t_ns, t) and t_ns.dtype == np.int64
    assert rate == 100.0 and median.sizes == []   # one step, known: nothing sorted
    # irregular: the least and greatest steps say the rate is plausible, so the median of
    # every step is taken once, for the rate
    t = np.array([0, 10_000_000, 30_000_000, 40_000_000, 60_000_000], np.int64)
    median.sizes.clear()
    t_ns, rate = common._checked_times('p', t, 1, 't')
    assert np.shares_memory(t_ns, t) and rate == 1e9 / 15_000_000
    assert median.sizes == [4]


def test_float_seconds_take_no_median_when_their_nanoseconds_are_regular(monkeypatch):
    t = np.arange(2000) * 0.01   # steps of 0.01 s that differ in float64, not in ns
    assert np.diff(t).min() != np.diff(t).max()
    median = _Spy(monkeypatch, 'median')
    t_ns, rate = common._checked_times('p', t, S, 't_s')
    assert median.sizes == [] and rate == 100.0
    assert t_ns.tolist() == (np.arange(2000) * 10_000_000).tolist()


def test_a_gap_takes_the_median_for_the_check_and_passes_as_before(monkeypatch):
    # one 10 s gap: the greatest step's rate (0.1 Hz) is not plausible, the median's is
    t = np.concatenate([np.arange(100) * 0.01, 11.0 + np.arange(100) * 0.01])
    median = _Spy(monkeypatch, 'median')
    t_ns, rate = common._checked_times('p', t, S, 't_s')
    assert median.sizes == [199, 199]   # the check's (seconds), the rate's (nanoseconds)
    assert rate == 1e9 / np.median(np.diff(np.round(t * S).astype(np.int64)))
    # a median that is not plausible either: the error as before, from the median
    with pytest.raises(RecordingError, match=r"read as s give a sample rate of 0\.25 Hz"):
        common._checked_times('p', np.array([0.0, 4.0, 8.0, 8.5]), S, 't')


@pytest.mark.parametrize('step', [1e-9 * 2e9, 1 / 100_000, 1 / 100_001, 2.0, 2.0001])
def test_the_bounds_shortcut_decides_as_the_median_would(step):
    """At and just past each end of the plausible range, with a regular clock (the bounds
    are the median) and a jittered one: the shortcut and the median agree."""
    for t in (np.arange(50) * step, np.cumsum(np.full(50, step) * (1 + 1e-9 * np.arange(50)))):
        rate = 1e9 / (float(np.median(np.diff(t))) * S)
        plausible = common.PLAUSIBLE_RATE_HZ[0] <= rate <= common.PLAUSIBLE_RATE_HZ[1]
        try:   # (the unit said: the typical-rate check is for an assumed one)
            common._checked_times('p', t, S, 't', explicit=True)
            ok = True
        except RecordingError:
            ok = False
        assert ok == plausible, (step, rate)


@pytest.mark.parametrize('dtype', [np.float64, np.float32])
def test_float_times_become_nanoseconds_as_the_whole_column_would(monkeypatch, dtype):
    monkeypatch.setattr(common, '_STEP_BLOCK', 7)   # many blocks, one partial
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.0095, 0.0105, 103)).astype(dtype) + dtype(1_700_000.0)
    for scale in (S, 1_000_000, 1):
        want = np.round(t.astype(np.float64) * scale).astype(np.int64)
        got = common._float_ns(t, scale)
        assert got.dtype == np.int64 and got.tolist() == want.tolist()
        strided = np.repeat(t, 2)[::2]   # (a column of a wider array)
        assert common._float_ns(strided, scale).tolist() == want.tolist()
    assert common._float_ns(np.zeros(0), S).shape == (0,)


def test_a_regular_clock_takes_no_median(monkeypatch):
    median = _Spy(monkeypatch, 'median')
    assert _time_steps(np.arange(0.0, 10.0, 0.5)) == (None, 0.5)
    assert _time_steps(np.arange(0, 700_000, 7, dtype=np.int32)) == (None, 7.0)
    assert median.sizes == []


def test_the_steps_are_taken_a_block_at_a_time(monkeypatch):
    monkeypatch.setattr(common, '_STEP_BLOCK', 4)
    diff = _Spy(monkeypatch, 'diff')
    assert _time_steps(np.arange(5, dtype=np.int64)) == (None, 1.0)   # one block
    assert diff.sizes == [5]
    diff.sizes.clear()
    assert _time_steps(np.arange(9, dtype=np.int64) * 3) == (None, 3.0)
    assert diff.sizes == [5, 5]   # two blocks of 4 steps, each with the next block's first time
    diff.sizes.clear()
    assert _time_steps(np.arange(10, dtype=np.int64)) == (None, 1.0)
    assert diff.sizes == [5, 5, 2]


def test_a_bad_step_at_a_block_boundary_is_found(monkeypatch):
    monkeypatch.setattr(common, '_STEP_BLOCK', 4)
    t = np.array([0, 1, 2, 3, 2, 5, 6, 7, 8], np.int64)   # step 3 goes back
    assert _time_steps(t) == (3, None)
    t = np.array([0, 1, 2, 3, 4, 4, 6, 7, 8], np.int64)   # step 4 (the second block's first)
    assert _time_steps(t) == (4, None)
    t = np.array([0, 1, 2, 3, 4, 5, 6, 7, 7], np.int64)   # the last step
    assert _time_steps(t) == (7, None)


def test_the_median_of_blocks_with_different_steps_is_every_steps(monkeypatch):
    monkeypatch.setattr(common, '_STEP_BLOCK', 4)
    up = np.concatenate([[0], np.cumsum([1, 1, 1, 1, 2, 2, 2, 2])]).astype(np.int64)
    assert _time_steps(up) == (None, 1.5)
    down = np.concatenate([[0], np.cumsum([2, 2, 2, 2, 1, 1, 1, 1])]).astype(np.int64)
    assert _time_steps(down) == (None, 1.5)
    mixed = np.concatenate([[0], np.cumsum([1, 3, 1, 3, 2, 2, 2, 2, 1])]).astype(np.int64)
    assert _time_steps(mixed) == (None, 2.0)


def test_a_regular_clock_at_an_implausible_rate_is_refused_without_a_median(monkeypatch):
    # every step the same: the refusal's median is that step, nothing sorted
    median = _Spy(monkeypatch, 'median')
    with pytest.raises(RecordingError, match=r"read as s give a sample rate of 0\.001 Hz"):
        common._checked_times('p', np.arange(5, dtype=np.int64) * 1000, S, 't')
    with pytest.raises(RecordingError, match=r"sample rate of 1e\+06 Hz"):   # 1 us steps
        common._checked_times('p', np.arange(5, dtype=np.int64), 1000, 't', clock='device')
    assert median.sizes == []


def test_two_times_give_their_own_rate():
    t_ns, rate = common._checked_times('p', np.array([0, 10_000_000], np.int64), 1, 't')
    assert t_ns.tolist() == [0, 10_000_000] and rate == 100.0
    t_ns, rate = common._checked_times('p', np.array([0.0, 0.004]), S, 't')   # 4 ms
    assert t_ns.tolist() == [0, 4_000_000] and rate == 250.0
    t_ns, rate = common._checked_times('p', np.array([7], np.int64), 1, 't')   # one: 20 Hz
    assert t_ns.tolist() == [7] and rate == 20.0


def test_a_step_at_either_end_of_the_plausible_range_is_plausible():
    # 0.5 Hz is a 2 s step, 100 kHz a 10 us step: both exact in float64
    assert common.PLAUSIBLE_RATE_HZ == (0.5, 100_000.0)
    assert common._plausible(2e9) and common._plausible(1e4)
    assert not common._plausible(2e9 + 1) and not common._plausible(1e4 - 1e-3)
    common._check_clock_rate('p', 't', 2e9, 'device')   # (no error)
    common._check_clock_rate('p', 't', 1e4, 'device')
    for step, rate in ((2e9 + 4e3, '0.499999'), (9_999.0, '100010')):
        with pytest.raises(RecordingError) as err:
            common._check_clock_rate('p', 't', step, 'device')
        assert f"the device clock's times give a sample rate of {rate} Hz" in str(err.value)


def test_date_times_at_an_implausible_rate_are_the_file_s_not_a_unit_s():
    t = np.arange(4, dtype=np.int64) * 4_000_000_000   # 4 s steps: 0.25 Hz
    with pytest.raises(RecordingError) as err:
        common._checked_times('p', t, 1, 'time', clock='date-time')
    assert str(err.value) == (
        "p: the date-times in 'time' give a sample rate of 0.25 Hz, outside 0.5 Hz to "
        '100000 Hz: date-times carry their unit (--time-unit is for numeric times)')
    with pytest.raises(RecordingError) as err:   # (the device's words, its own reason)
        common._checked_times('p', t, 1, 'time', clock='device')
    assert str(err.value) == (
        "p: the device clock's times give a sample rate of 0.25 Hz, outside 0.5 Hz to "
        "100000 Hz: the file's times are damaged (--time-unit is for CSV, NumPy and Parquet "
        'time columns)')


def test_the_median_step_of_small_signed_integers_does_not_wrap():
    # int8 steps of 130 wrap to -126 in int8: taken in int64 they do not
    t = np.array([-128, 2, 3, 127], np.int8)   # steps 130, 1, 124
    assert common._median_step(t, 1, 130) == 124.0
    assert common._median_step(t, None, None) == 124.0
    assert _time_steps(t) == (None, 124.0)


def test_the_median_step_of_epoch_nanoseconds_is_exact():
    # past 2^53 float64 holds only every 256th ns: the steps are taken in int64
    t = 1_700_000_000_000_000_000 + np.cumsum([0, 9_999_999, 10_000_001, 10_000_003])
    assert common._median_step(t.astype(np.int64), None, None) == 10_000_001.0
    assert common._median_step(t.astype(np.uint64), None, None) == 10_000_001.0


# -- values -----------------------------------------------------------------------------------
def test_non_finite_rows_are_counted_without_a_warning():
    raw = np.zeros((4, 3))
    raw[1] = [np.inf, -np.inf, 0.0]    # inf - inf: invalid in the sum
    raw[3, 0] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        got, non_finite = common._checked_values('p', raw, 'counts')
        assert non_finite == 2 and got.dtype == np.float64
        big = np.full((3, 3), 1e308)   # finite values whose sum overflows
        got, non_finite = common._checked_values('p', big, 'g')
        assert non_finite == 0
    np.testing.assert_array_equal(got, big)


def test_the_temperature_is_one_float64_per_sample():
    t = np.array([0.0, 0.01, 0.02])
    rec = common._recording('p', t, np.zeros((3, 3)), S, 'g', None, 'x', {'time': 't'},
                            temperature=[[20], [21], [22]])
    assert rec.temperature.shape == (3,) and rec.temperature.dtype == np.float64
    assert rec.temperature.tolist() == [20.0, 21.0, 22.0]
    with pytest.raises(RecordingError, match='2 temperatures for 3 samples'):
        common._recording('p', t, np.zeros((3, 3)), S, 'g', None, 'x', {'time': 't'},
                          temperature=[20, 21])


# -- the unit check ---------------------------------------------------------------------------
def test_the_unit_check_looks_at_ten_rows_or_more_of_g_or_m_s2():
    assert common.unit_checked('g', 10) and common.unit_checked('m/s^2', 10)
    assert not common.unit_checked('g', 9) and not common.unit_checked('m/s^2', 9)
    assert not common.unit_checked('counts', 10 ** 6)
    assert [common.unit_stride(n) for n in (0, 10, 99_999, 100_000, 199_999, 200_000,
                                            350_000)] == [1, 1, 1, 1, 1, 2, 3]


@pytest.mark.parametrize('units, norm, refused', [
    ('g', 4.99, False), ('g', 5.0, True), ('g', 20.0, True), ('g', 20.01, False),
    ('g', 1.0, False), ('m/s^2', 0.49, False), ('m/s^2', 0.5, True), ('m/s^2', 2.0, True),
    ('m/s^2', 2.01, False), ('m/s^2', 9.81, False)])
def test_the_unit_check_bounds(units, norm, refused):
    sub = np.tile([0.0, 0.0, norm], (11, 1))
    sub[0] = np.nan   # (a non-finite row is left out)
    other = 'm/s^2' if units == 'g' else 'g'
    if refused:
        with pytest.raises(RecordingError) as err:
            common._check_unit_rows('p', sub, units)
        assert str(err.value) == (f'p: the median |a| is {norm:.3g}, which is {other}, not '
                                  f'{units}: give --units {other} (or fix the header)')
        with pytest.raises(RecordingError):
            common._check_unit('p', sub, units)
    else:
        common._check_unit_rows('p', sub, units)
        common._check_unit('p', sub, units)


def test_the_unit_check_takes_every_strideth_row(monkeypatch):
    raw = np.tile([0.0, 0.0, 1.0], (200_000, 1))
    raw[::2] = [0.0, 0.0, 9.81]   # every second row (the stride at 200 000 rows)
    seen = []
    monkeypatch.setattr(common, '_check_unit_rows',
                        lambda path, sub, units: seen.append((path, sub.shape, units)))
    common._check_unit('p', raw, 'g')
    assert seen == [('p', (100_000, 3), 'g')]
    common._check_unit('p', raw[:9], 'g')
    common._check_unit('p', raw, 'counts')
    assert len(seen) == 1


def test_owned_float_times_become_their_nanoseconds_in_place(monkeypatch):
    monkeypatch.setattr(common, '_STEP_BLOCK', 5)   # blocks read before they are written
    t = np.arange(23) * 0.01 + 1_700_000_000.0
    want = np.round(t * S).astype(np.int64)
    mine = t.copy()
    t_ns, rate = common._checked_times('p', mine, S, 't_s', owned=True)
    assert t_ns.tolist() == want.tolist() and rate == 100.0
    assert np.shares_memory(t_ns, mine)   # no second array
    theirs = t.copy()
    t_ns, _ = common._checked_times('p', theirs, S, 't_s')
    assert t_ns.tolist() == want.tolist() and not np.shares_memory(t_ns, theirs)
    assert theirs.tolist() == t.tolist()   # not given: left as it was
    small = np.arange(23) * 0.01 + 1000.0   # (float32 holds these apart)
    for kept in (np.repeat(small, 2)[::2], small.astype(np.float32), small.copy()):
        if kept.dtype == np.float64 and kept.flags.c_contiguous:
            kept.flags.writeable = False   # (a read-only array is never written)
        before = kept.copy()
        t_ns, _ = common._checked_times('p', kept, S, 't_s', owned=True)
        assert not np.shares_memory(t_ns, kept) and np.array_equal(kept, before)
    # the checks read the seconds before anything is written
    bad = t.copy()
    bad[9] = bad[8]
    with pytest.raises(RecordingError, match=r'sample 10 repeated \(1700000000\.08 after '):
        common._checked_times('p', bad, S, 't_s', owned=True)
    assert bad[9] == bad[8] == t[8]


def test_a_csv_and_a_parquet_read_give_their_time_array_to_the_nanoseconds(tmp_path):
    pa = pytest.importorskip('pyarrow')
    pq = pytest.importorskip('pyarrow.parquet')
    from accel_selfcal.recordings import load_csv
    from accel_selfcal.recordings.parquetfile import load_parquet
    lines = ['t_s,ax_g,ay_g,az_g'] + [f'{k / 100:.2f},0.01,-0.02,1.0' for k in range(50)]
    (tmp_path / 'r.csv').write_text('\n'.join(lines) + '\n')
    seen = []
    real = common._checked_times

    def spy(*args, **kwargs):
        seen.append(args[-1] if len(args) > 6 else kwargs.get('owned'))
        return real(*args, **kwargs)
    import accel_selfcal.recordings.common as mod
    try:
        mod._checked_times = spy
        csv = load_csv(tmp_path / 'r.csv', progress=False)
        pq.write_table(pa.table({'t_s': np.arange(50) / 100, 'ax_g': np.full(50, 0.01),
                                 'ay_g': np.full(50, -0.02), 'az_g': np.ones(50)}),
                       tmp_path / 'r.parquet')
        par = load_parquet(tmp_path / 'r.parquet')
    finally:
        mod._checked_times = real
    assert seen == [True, True]
    assert csv.t_ns.tolist() == par.t_ns.tolist() == [k * 10_000_000 for k in range(50)]


def test_the_unit_check_s_norm_is_numpy_s_to_the_bit():
    """|a| of the rows looked at is x*x + y*y + z*z in that order, which is what
    np.linalg.norm(axis=1) computes: the same float64 bits, so the same median and the
    same refusal at every bound."""
    rng = np.random.default_rng(11)
    for scale in (1e-3, 1.0, 9.81, 1e5):
        sub = rng.normal(0.0, scale, (5000, 3))
        sub[::7] = np.nan   # (some rows not finite: left out of both)
        ok = np.isfinite(sub).all(axis=1)
        want = float(np.median(np.linalg.norm(sub[ok], axis=1)))
        for units, lo, hi in (('g', 5.0, 20.0), ('m/s^2', 0.5, 2.0)):
            # a recording whose median |a| is exactly a bound is refused, a hair past it not
            for bound in (lo, hi):
                scaled = sub * (bound / want)
                norm = float(np.median(np.linalg.norm(scaled[ok], axis=1)))
                refused = lo <= norm <= hi
                try:
                    common._check_unit_rows('p', scaled[::1], units)
                    said = False
                except RecordingError as exc:
                    said = True
                    assert f'the median |a| is {norm:.3g}' in str(exc)
                assert said == refused, (scale, units, bound)


def test_a_nanosecond_clock_with_a_gap_takes_its_median_once(monkeypatch):
    # the gap's 0.05 Hz step sends the check to the median; the rate then reuses it
    t = np.concatenate([np.arange(100), 2000 + np.arange(100)]).astype(np.int64) * 10_000_000
    median = _Spy(monkeypatch, 'median')
    t_ns, rate = common._checked_times('p', t, 1, 't_ns')
    assert median.sizes == [199] and rate == 100.0 and np.shares_memory(t_ns, t)


# -- a rate no body-worn accelerometer records at, in a unit that was assumed -----------------
@pytest.mark.parametrize('rate, scale, unit, other', [
    (0.5, S, 's', 'ms'),             # ms at 500 Hz read as s
    (1.0, S, 's', 'ms'),             # ms at 1 kHz
    (4.999, S, 's', 'ms'),
    (100_000.0, 1, 'ns', 'us'),      # us at 100 Hz read as ns
    (3.0, 1_000_000, 'ms', 'us'),    # us at 3 kHz read as ms
])
def test_an_atypical_rate_in_an_assumed_unit_names_the_typical_one(rate, scale, unit, other):
    with pytest.raises(RecordingError) as err:
        common._check_typical('p', 't', rate, scale)
    fixed = rate * scale / common.TIME_UNITS[other]
    assert str(err.value) == (
        f"p: times in 't' read as {unit} (their unit is not named) give {rate:.4g} Hz, "
        f'outside the 5-5000 Hz body-worn accelerometers record at; as {other} they give '
        f'{fixed:.4g} Hz: give --time-unit {other} (or --time-unit {unit} if {rate:.4g} Hz '
        'is right)')


@pytest.mark.parametrize('rate, scale', [
    (5.0, S), (5000.0, S), (100.0, S), (5000.0, 1),   # typical as read
    (5e6, 1),       # two others typical (us: 5000 Hz, ms: 5 Hz): which is unknown, no hint
    (1e-12, S),     # none typical
])
def test_a_typical_rate_or_no_one_typical_unit_passes(rate, scale):
    common._check_typical('p', 't', rate, scale)


def test_the_typical_check_is_for_assumed_units_and_numeric_times_alone():
    t = np.arange(20) * 2   # 2-steps: ms at 500 Hz, read as s
    with pytest.raises(RecordingError, match='give --time-unit ms'):
        common._checked_times('p', t, S, 't')
    assert common._checked_times('p', t, S, 't', explicit=True)[1] == 0.5   # said: kept
    assert common._checked_times('p', t, 1_000_000, 't')[1] == 500.0
    ns = np.arange(20, dtype=np.int64) * 2 * S
    assert common._checked_times('p', ns, 1, 't', clock='date-time')[1] == 0.5


def test_whole_float_times_past_2_53_ns_become_nanoseconds_exactly():
    t = 1_714_521_600_000.0 + np.arange(2000, dtype=np.float64)   # epoch ms, 1 kHz
    t_ns, rate = common._checked_times('p', t, 1_000_000, 't')
    assert t_ns.tolist() == (1_714_521_600_000 * 1_000_000
                             + 1_000_000 * np.arange(2000)).tolist() and rate == 1000.0
    assert common._integral(t) and not common._integral(t + 0.5)
    frac = t + 0.25   # not whole: the float path (as before), off by the float's grain
    t_ns, _ = common._checked_times('p', frac, 1_000_000, 't')
    assert t_ns.tolist() == common._float_ns(frac, 1_000_000).tolist()
    small = np.arange(2000, dtype=np.float64)   # (below 2^53 ns the float path is exact)
    assert common._checked_times('p', small, 1_000_000, 't')[0].tolist() == (
        1_000_000 * np.arange(2000)).tolist()


def test_integral_is_judged_on_every_block(monkeypatch):
    monkeypatch.setattr(common, '_STEP_BLOCK', 4)
    t = np.arange(10, dtype=np.float64)
    assert common._integral(t)
    t[9] = 9.5   # in the last, partial block
    assert not common._integral(t)
    t[9], t[0] = 9.0, 0.5   # the first time of the first block
    assert not common._integral(t)


def test_whole_float_times_of_a_scale_that_is_no_unit_are_exact_past_2_53():
    # 7 ns a unit: odd products past 2^53 ns, which float64 cannot hold (its grain is 2)
    step = 1_428_571   # (7 ns each: about 100 Hz)
    t = float(2 ** 53 // 7 + 1) + np.arange(200, dtype=np.float64) * step
    t_ns, _ = common._checked_times('p', t, 7, 't', explicit=True)
    want = (2 ** 53 // 7 + 1 + step * np.arange(200, dtype=np.int64)) * 7
    assert t_ns.tolist() == want.tolist()
    assert common._float_ns(t, 7).tolist() != want.tolist()   # (the float path is not)
    with pytest.raises(RecordingError, match=r"read as 7 ns \(their unit is not named\)"):
        common._check_typical('p', 't', 1e6, 7)   # (as ms: 7 Hz, the one typical unit)


def test_date_times_that_go_back_are_said_as_date_times():
    t = np.array([1729994399990000000, 1729994400000000000, 1729990800000000000])
    with pytest.raises(RecordingError) as err:
        common._checked_times('p', t, 1, 'time', clock='date-time')
    assert str(err.value) == (
        'p: times must increase: sample 3 goes back (2024-10-27T01:00:00 after '
        '2024-10-27T02:00:00) (a clock change? local times without a zone repeat an hour '
        'in autumn)')
    with pytest.raises(RecordingError) as err:
        common._checked_times('p', t[[0, 1, 1]], 1, 'time', clock='device')
    assert str(err.value) == ('p: times must increase: sample 3 repeated '
                              '(2024-10-27T02:00:00 after 2024-10-27T02:00:00)')
    with pytest.raises(RecordingError) as err:
        common._checked_times('p', np.array([0.0, 0.01, 0.005]), S, 't')
    assert str(err.value) == 'p: times must increase: sample 3 goes back (0.005 after 0.01)'
    assert common._said_time(1_500_000_000) == '1970-01-01T00:00:01.5'
    assert common._said_time(1_000_000_123) == '1970-01-01T00:00:01.000000123'


@pytest.mark.parametrize('norm, units, refused', [
    (1000.0, 'g', True), (50.01, 'g', True), (50.0, 'g', False), (20.01, 'g', False),
    (9810.0, 'm/s^2', True), (500.01, 'm/s^2', True), (500.0, 'm/s^2', False)])
def test_a_median_no_unit_reads_at_rest_is_said_to_be_mg_or_counts(norm, units, refused):
    raw = np.tile([0.0, 0.0, norm], (12, 1))
    if not refused:
        common._check_unit_rows('p', raw, units)
        return
    with pytest.raises(RecordingError) as err:
        common._check_unit_rows('p', raw, units)
    assert str(err.value) == (
        f'p: the median |a| is {norm:.4g}, where a body at rest reads 1 g (9.81 m/s^2): mg '
        '(about 1000 at rest)? divide by 1000 for g; the ADC counts of a sensor with no '
        'profile here? convert them to g')


def test_a_unit_the_header_names_but_is_not_read_is_said():
    with pytest.raises(RecordingError) as err:
        common._resolve_units(None, 'mg', ('acc_x [mg]', 'acc_y [mg]', 'acc_z [mg]'), 'f')
    assert str(err.value) == (
        "f: the header names the unit 'mg' for acc_x [mg], acc_y [mg], acc_z [mg], which is "
        'not one read here (counts | g | m/s^2): divide by 1000 for g; convert the columns, '
        'or give --units if the header is wrong')
    with pytest.raises(RecordingError, match="'mm/s2' for x, y, z, which is not one read "
                                             r'here \(counts \| g \| m/s\^2\); convert'):
        common._resolve_units(None, 'mm/s2', ('x', 'y', 'z'), 'f')
    with pytest.raises(RecordingError, match='is not in the header: give --units'):
        common._resolve_units(None, None, ('x', 'y', 'z'), 'f')
    assert common._resolve_units('g', 'mg', ('x', 'y', 'z'), 'f') == 'g'   # given: taken


def test_a_column_the_header_repeats_is_refused():
    names = ['t_s', 'ax', 'ay', 'az', 'ax']
    with pytest.raises(RecordingError) as err:
        common._pick_columns(names, None, 'f')
    assert str(err.value) == "f: the header names 'ax' more than once (fields 2, 5): rename one"
    with pytest.raises(RecordingError, match="'t_s' more than once"):
        common._pick_columns(['t_s', 'ax', 'ay', 'az', 't_s'], 't_s,ax,ay,az', 'f')
    assert common._pick_columns(['t_s', 'ax', 'ay', 'az', 'label', 'label'], None, 'f') == (
        't_s', ('ax', 'ay', 'az'), None)   # (a repeated column not read: no matter)
