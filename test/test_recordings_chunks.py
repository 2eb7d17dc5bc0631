"""A plain CSV's body parsed chunk by chunk on every core (csvfile._threaded_body).

Each case reads a constructed file twice, in-process: by the chunked read with chunks of a
few dozen bytes (so rows, blank lines and long lines fall across chunk ends), and by the
streaming reader it stands beside (``_threaded_body`` switched off). The two must give the
same recording bit for bit (times, values, labels, temperature) or the same one-line
reason; and the chunked read must be the one that read the body where it can.
"""
import numpy as np
import pytest

from accel_selfcal.recordings import RecordingError, load_csv
from accel_selfcal.recordings import csvfile
from bars import StepBar

_THREADED = csvfile._threaded_body   # (the real one: _both switches it off in turn)


def _outcome(path, **kwargs):
    """Return the recording's arrays, or the reason it was refused."""
    try:
        rec = load_csv(path, progress=False, **kwargs)
    except RecordingError as exc:
        return ('refused', str(exc))
    labels = None if rec.labels is None else [str(v) for v in rec.labels]
    return (rec.t_ns.dtype.str, rec.t_ns.tobytes(), rec.raw.dtype.str, rec.raw.tobytes(),
            labels, None if rec.temperature is None else rec.temperature.tobytes(),
            rec.rate_hz, rec.meta)


def _both(monkeypatch, path, chunk=40, **kwargs):
    """Return ``(chunked outcome, streamed outcome, how many chunked reads were taken)``."""
    taken = []

    def spy(*args):
        try:
            got = _THREADED(*args)
        except Exception:   # pyarrow's refusal: the strict read gives way
            taken.append('raised')
            raise
        taken.append(got)
        return got
    monkeypatch.setattr(csvfile, '_CHUNK_BYTES', chunk)
    monkeypatch.setattr(csvfile, '_threaded_body', spy)
    chunked = _outcome(path, **kwargs)
    monkeypatch.setattr(csvfile, '_threaded_body', lambda *a, **k: None)
    streamed = _outcome(path, **kwargs)
    return chunked, streamed, taken


def _counts(bars):
    """The count of every bar made after each of its updates, bar after bar."""
    return [c for bar in bars for c in bar.counts]


def _rows(n, label=True, temp=False):
    rng = np.random.default_rng(5)
    xyz = np.round(rng.normal(0.0, 0.3, (n, 3)) + (0.0, 0.0, 1.0), 6)
    out = []
    for k, (x, y, z) in enumerate(xyz.tolist()):
        row = f'{k / 100:.3f},{x:.6f},{y:.6f},{z:.6f}'
        if label:
            row += f',{"walk" if (k // 7) % 2 else "rest"}'
        if temp:
            row += f',{25 + k / 1000:.3f}'
        out.append(row)
    return out


def _write(tmp_path, header, rows, name='c.csv', eol='\n', encoding='utf-8'):
    path = tmp_path / name
    path.write_bytes((eol.join([header] + rows) + eol).encode(encoding))
    return path


@pytest.mark.parametrize('chunk', [1, 17, 40, 64, 1000, 1 << 20])
def test_chunks_of_any_size_read_the_stream_s_answer(tmp_path, monkeypatch, chunk):
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label,temp', _rows(300, temp=True))
    chunked, streamed, taken = _both(monkeypatch, path, chunk)
    assert taken == [True]
    assert chunked == streamed
    assert chunked[4][:8] == ['rest'] * 7 + ['walk']
    assert len(chunked[4]) == 300


def test_a_file_without_a_final_newline_and_with_crlf_or_cr_lines(tmp_path, monkeypatch):
    rows = _rows(50, label=False)
    for k, eol in enumerate(['\r\n', '\r', '\n']):
        path = tmp_path / f'e{k}.csv'
        path.write_bytes(eol.join(['t_s,ax_g,ay_g,az_g'] + rows).encode())   # no final eol
        if eol == '\r':   # (the header is found by lines that end in \n: one more line)
            path.write_bytes(b't_s,ax_g,ay_g,az_g\n' + '\r'.join(rows).encode())
        chunked, streamed, taken = _both(monkeypatch, path, 33)
        assert taken == [True], eol
        assert chunked == streamed, eol
        assert chunked[0] != 'refused' and len(chunked[1]) == 8 * 50, eol


def test_blank_lines_at_the_top_of_the_body_and_between_rows(tmp_path, monkeypatch):
    rows = _rows(60)
    rows = [''] * 30 + rows[:20] + [''] * 15 + rows[20:] + ['', '']
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    chunked, streamed, taken = _both(monkeypatch, path, 8)
    assert taken == [True] and chunked == streamed and len(chunked[4]) == 60


def test_a_line_longer_than_the_chunk_is_read_whole(tmp_path, monkeypatch):
    rows = _rows(40)
    rows[10] = rows[10].rsplit(',', 1)[0] + ',' + 'x' * 500
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    chunked, streamed, taken = _both(monkeypatch, path, 16)
    assert taken == [True] and chunked == streamed
    assert chunked[4][10] == 'x' * 500


def test_quotes_anywhere_leave_the_body_to_the_stream(tmp_path, monkeypatch):
    rows = _rows(80)
    rows[70] = rows[70].rsplit(',', 1)[0] + ',"walk, slow"'
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    chunked, streamed, taken = _both(monkeypatch, path, 50)
    assert taken == [None]   # found past the first chunks: read again by the stream
    assert chunked == streamed and chunked[4][70] == 'walk, slow'


def test_the_bar_is_set_back_when_the_stream_reads_the_body_again(
        tmp_path, monkeypatch, recorded_bars):
    rows = _rows(80)
    rows[75] = rows[75].rsplit(',', 1)[0] + ',"rest"'
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    monkeypatch.setattr(csvfile, '_CHUNK_BYTES', 64)
    rec = load_csv(path)
    assert rec.labels[75] == 'rest'
    size = path.stat().st_size   # (both count the file's bytes, the header's too)
    # the quote is found before any chunk is read: the stream's own count, never set back
    counts = _counts(recorded_bars)
    assert counts == sorted(counts) and counts[-1] == size
    recorded_bars.clear()
    monkeypatch.setattr(csvfile, '_CHUNK_BYTES', 1 << 20)
    path.write_text(path.read_text().replace('"', ''))
    assert load_csv(path).labels[75] == 'rest'
    counts = _counts(recorded_bars)
    assert counts[-1] == size - 2 and 0 not in counts


def test_a_quote_past_every_chunk_is_found_before_any_chunk_is_parsed(tmp_path, monkeypatch):
    import pyarrow.csv as pacsv
    calls = []
    real = pacsv.read_csv
    monkeypatch.setattr(pacsv, 'read_csv', lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(csvfile, '_CHUNK_BYTES', 64)
    rows = _rows(80)
    rows[79] = rows[79].rsplit(',', 1)[0] + ',"rest"'   # the last line's label
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    assert load_csv(path).labels[79] == 'rest' and calls == []   # streamed, none parsed twice
    path.write_text(path.read_text().replace('"', ''))
    assert load_csv(path).labels[79] == 'rest' and len(calls) > 1  # chunk by chunk


@pytest.mark.parametrize('edit', ['longer', 'shorter', 'empty', 'text', 'comment',
                                  'longer below'])
def test_a_bad_row_in_a_later_chunk_gives_the_stream_s_answer(tmp_path, monkeypatch, edit):
    rows = _rows(120)
    row = rows[100].split(',')
    rows[100] = {'longer': ','.join(row + ['7']), 'shorter': ','.join(row[:4]),
                 'empty': ','.join(row[:1] + [''] + row[2:]),
                 'text': ','.join(row[:2] + ['n/a'] + row[3:]),
                 'comment': '# a note', 'longer below': rows[100]}[edit]
    if edit == 'longer below':   # a chunk then starts with a row of six fields: refused
        rows[100:] = [r + ',7' for r in rows[100:]]   # as in the stream, by the first's five
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    chunked, streamed, taken = _both(monkeypatch, path, 64)
    # the strict read gave way (a null refused by _take_batch, or pyarrow's error); the
    # numpy path answered
    assert taken == ([False] if edit == 'empty' else ['raised'])
    assert chunked == streamed


def test_an_empty_body_and_a_body_of_blank_lines(tmp_path, monkeypatch):
    for k, rows in enumerate([[], [''] * 40]):
        path = _write(tmp_path, 't_s,ax_g,ay_g,az_g', rows, name=f'z{k}.csv')
        chunked, streamed, _ = _both(monkeypatch, path, 16)
        assert chunked == streamed == ('refused', f'{path}: no samples after the header')


def test_latin_1_labels_and_semicolons_with_decimal_commas(tmp_path, monkeypatch):
    rows = [r.replace(',', ';').replace('.', ',').replace('walk', 'gehen').replace(
        'rest', 'Ruhe \u00e4') for r in _rows(90)]
    path = _write(tmp_path, 't_s;ax_g;ay_g;az_g;label', rows, encoding='latin-1')
    chunked, streamed, taken = _both(monkeypatch, path, 70)
    assert taken == [True] and chunked == streamed
    assert set(chunked[4]) == {'gehen', 'Ruhe \u00e4'}


def test_labels_trimmed_as_the_stream_trims_them_and_many_distinct(tmp_path, monkeypatch):
    rows = [r.rsplit(',', 1)[0] + (f', l{k} ' if k % 3 else ',  ') for k, r in
            enumerate(_rows(200))]
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    chunked, streamed, taken = _both(monkeypatch, path, 100)
    assert taken == [True] and chunked == streamed
    assert chunked[4][:4] == ['', 'l1', 'l2', '']
    rec = load_csv(path)
    assert rec.labels.dtype == object and type(rec.labels[1]) is str


def test_a_dated_and_an_epoch_nanosecond_file(tmp_path, monkeypatch):
    stamps = [f'2024-03-01 10:00:{k // 100:02d}.{k % 100:02d}0' for k in range(150)]
    rows = [s + r[r.index(','):] for s, r in zip(stamps, _rows(150, label=False))]
    path = _write(tmp_path, 'time,ax_g,ay_g,az_g', rows, name='d.csv')
    chunked, streamed, taken = _both(monkeypatch, path, 90)
    assert taken == [True] and chunked == streamed and chunked[0] == '<i8'
    base = 1_700_000_000_123_456_789
    rows = [f'{base + k * 10_000_000}' + r[r.index(','):]
            for k, r in enumerate(_rows(150, label=False))]
    path = _write(tmp_path, 't_ns,ax_g,ay_g,az_g', rows, name='n.csv')
    chunked, streamed, taken = _both(monkeypatch, path, 90)
    assert taken == [True] and chunked == streamed
    assert np.frombuffer(chunked[1], dtype=np.int64)[-1] == base + 149 * 10_000_000


def test_labels_trimmed_alike_by_str_strip_by_pyarrow_and_by_the_numpy_path(
        tmp_path, monkeypatch):
    """A few distinct labels are trimmed by ``str.strip``, many by pyarrow's
    ``utf8_trim_whitespace``, the numpy path's by ``str.strip`` row by row: the same text,
    every kind of white space at either end (none of them ends a line of a CSV)."""
    spaces = [chr(c) for c in range(0x3001) if chr(c).isspace() and chr(c) not in '\r\n']
    assert len(spaces) == 27   # (\t \v \f \x1c-\x1f \x20 \x85 \xa0, the Unicode spaces...)
    rows = [r.rsplit(',', 1)[0] + f',{s}l{k % 3}{s}\u00a0' for k, (r, s) in
            enumerate(zip(_rows(92), spaces * 4))]
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    want = [f'l{k % 3}' for k in range(92)]
    few = load_csv(path).labels.tolist()
    monkeypatch.setattr(csvfile, '_FEW_LABELS', 0)
    numpy_reads = []
    real = csvfile._numpy_body
    monkeypatch.setattr(csvfile, '_numpy_body', lambda *a: numpy_reads.append(1) or real(*a))
    many = load_csv(path).labels.tolist()
    assert numpy_reads == []   # (pyarrow's trim took them, not the numpy path)
    monkeypatch.setattr(csvfile, '_arrow_body', lambda *a, **k: None)
    slow = load_csv(path).labels.tolist()
    assert few == many == slow == want


def test_a_quote_met_in_a_chunk_sets_the_bar_back_past_the_chunks_in_flight(
        tmp_path, monkeypatch, recorded_bars):
    """Where the file's map shows no quote (not mappable) and a chunk then holds one, the
    chunk parsed ahead is taken first (its error, or its refusal, would come first), the
    bar is set back to 0 by all it was advanced, and the stream reads the body again."""
    rows = _rows(80)
    rows[70] = rows[70].rsplit(',', 1)[0] + ',"walk, slow"'
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    monkeypatch.setattr(csvfile, '_holds_quote', lambda raw, start: False)
    chunked, streamed, taken = _both(monkeypatch, path, 64)
    assert taken == [None] and chunked == streamed and chunked[4][70] == 'walk, slow'
    recorded_bars.clear()
    monkeypatch.setattr(csvfile, '_threaded_body', _THREADED)
    load_csv(path)
    counts = _counts(recorded_bars)
    back = counts.index(0)   # set back once, after the chunks read before the quote's
    assert back > 2 and counts[:back] == sorted(counts[:back])
    assert counts[back:] == sorted(counts[back:]) and counts[-1] == path.stat().st_size


def test_a_later_chunk_s_error_comes_after_the_chunks_before_it_are_taken(
        tmp_path, monkeypatch):
    """The chunk parsed ahead raises only when its turn comes: the batches before it are
    all handed to ``take`` first, in order, as when each chunk was parsed in turn."""
    rows = _rows(120, label=False)
    rows[100] = rows[100] + ',7'   # a row too long, in a later chunk: pyarrow's error
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g', rows)
    monkeypatch.setattr(csvfile, '_CHUNK_BYTES', 200)
    seen = []
    import pyarrow as pa
    import pyarrow.csv as pacsv
    header = len(b't_s,ax_g,ay_g,az_g\n')

    with pytest.raises(pa.ArrowInvalid):
        csvfile._threaded_body(
            path, header, pacsv.ReadOptions(block_size=1 << 20), pacsv.ParseOptions(),
            pacsv.ConvertOptions(), ',',
            lambda batch: seen.append(batch.column(0).to_pylist()) or True, StepBar())
    taken = [t for part in seen for t in part]
    assert taken == [k / 100 for k in range(len(taken))] and 50 < len(taken) <= 100


def _refusing_body(path, header, after, monkeypatch):
    """Run the threaded body with a ``take`` that refuses after ``after`` batches."""
    import pyarrow as pa  # noqa: F401  (the body's own import)
    import pyarrow.csv as pacsv
    monkeypatch.setattr(csvfile, '_CHUNK_BYTES', 200)
    seen = []

    def take(batch):
        seen.append(batch.num_rows)
        return len(seen) <= after
    got = csvfile._threaded_body(path, header, pacsv.ReadOptions(block_size=1 << 20),
                                 pacsv.ParseOptions(), pacsv.ConvertOptions(), ',', take,
                                 StepBar())
    return got, seen


@pytest.mark.parametrize('quote', [False, True])
def test_a_batch_refused_in_a_chunk_taken_late_is_false(tmp_path, monkeypatch, quote):
    """A chunk still in flight at the file's end, or when a later chunk holds a quote, is
    taken then: its batch refused makes the body False (the stream reads it), not done
    (True) nor streamed for the quote (None)."""
    # (rows of about 31 bytes, chunks of 200: one chunk of 5 rows, the file's end next; or
    # two of 10, the quote in the second)
    rows = _rows(10 if quote else 5, label=False)
    if quote:
        rows[-1] = rows[-1] + ',"x"'
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g', rows)
    monkeypatch.setattr(csvfile, '_holds_quote', lambda raw, start: False)
    header = len(b't_s,ax_g,ay_g,az_g\n')
    got, seen = _refusing_body(path, header, 0, monkeypatch)   # the first batch refused
    assert got is False and len(seen) == 1


@pytest.mark.parametrize('eol', ['\n', '\r\n', '\r'])
def test_each_chunk_is_the_longest_run_of_whole_lines_that_fits(tmp_path, monkeypatch, eol):
    """A chunk ends at the last line end within the chunk's bytes, or within twice, four
    times... as many where one line is longer: never shorter, never longer."""
    import pyarrow.csv as pacsv
    sizes = []
    real = pacsv.read_csv
    monkeypatch.setattr(pacsv, 'read_csv',
                        lambda source, **k: sizes.append(source.size) or real(source, **k))
    chunk = 64
    monkeypatch.setattr(csvfile, '_CHUNK_BYTES', chunk)
    rows = _rows(40)
    rows[20] = rows[20].rsplit(',', 1)[0] + ',' + 'x' * 150   # longer than two chunks
    path = tmp_path / 'c.csv'
    path.write_bytes(b't_s,ax_g,ay_g,az_g,label\n' + eol.join(rows).encode() + b'\n')
    rec = load_csv(path)
    assert len(rec) == 40 and rec.labels[20] == 'x' * 150
    body = path.read_bytes()[len('t_s,ax_g,ay_g,az_g,label\n'):]
    assert sum(sizes) == len(body) and len(sizes) > 10
    pos = 0
    for size in sizes[:-1]:
        part = body[pos:pos + size]
        assert part[-1:] in (b'\n', b'\r')
        window = chunk   # the least chunk * 2^k that holds a line end, from pos
        while not any(c in body[pos:pos + window] for c in (b'\n', b'\r')):
            window *= 2
        rest = body[pos + size:pos + window]
        assert b'\n' not in rest and b'\r' not in rest, (pos, size, window)
        pos += size


def test_up_to_the_few_labels_pyarrow_compute_is_not_asked(tmp_path, monkeypatch):
    import pyarrow.compute as pc
    asked = []
    real = pc.utf8_trim_whitespace
    monkeypatch.setattr(pc, 'utf8_trim_whitespace', lambda a: asked.append(len(a)) or real(a))
    rows = [r.rsplit(',', 1)[0] + f', {"abc"[k % 3]}' for k, r in enumerate(_rows(30))]
    path = _write(tmp_path, 't_s,ax_g,ay_g,az_g,label', rows)
    for few, want in ((3, []), (2, [3])):   # three distinct labels in the one batch
        monkeypatch.setattr(csvfile, '_FEW_LABELS', few)
        asked.clear()
        assert load_csv(path).labels.tolist() == ['a', 'b', 'c'] * 10
        assert asked == want, few
