"""Offline fuzz harness (issue 26): every input form, damaged, through ``accel-selfcal``.

Each case takes one undamaged input (a CSV in each dialect, an ActiGraph export, a
.csv.gz, a rosbag2 directory, a bare .mcap, .npy, .npz, a cohort directory, a cohort's
resume cache), damages it with a seeded mutation, and runs ``accel-selfcal calibrate ...
--json`` on it in a process of its own, forked from this one (the modules, numba's
kernels and matplotlib already loaded, so a case costs tens of milliseconds, not an
interpreter start). The contract every case is held to:

- never a signal, never a traceback, never a hang (a case has ``--timeout`` seconds);
- exit 0, 2 or 3 only; with ``--json`` standard output is exactly one JSON object
  (a result, or with exit 2/3 the error object);
- exit 2 or 3: one line on standard error (a cohort: its status line, then the reason);
- exit 0: finite numbers, and the same numbers as the undamaged input wherever the
  damage cannot be a valid input of other numbers: a compressed or checksummed
  container (.gz, .npz, .mcap, a bag), a preserving edit (line endings, a BOM), a
  cohort's undamaged recordings and every row of a resumed cohort. A CSV or .npy whose
  digits changed is another valid recording: its numbers may differ.

Run ``python test/fuzz_harness.py --cases 12000`` (``make fuzz``) for the counts per
input form and outcome in docs/results/fuzz.{txt,json}; ``--no-results`` writes none.
Failures are kept (input, command, output) under ``--keep`` for reproduction.
test/test_fuzz_offline.py runs a short seeded run of it in ``make test``.
"""
import argparse
import contextlib
import gzip
import io
import json
import math
import os
import pathlib
import random
import re
import resource
import select
import shutil
import signal
import sys
import tempfile
import time
import traceback

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
#: gravity: the paper's method on the one-minute inputs is implausible (exit 3, issue 25's
#: plausibility rule), and a fuzz baseline must calibrate.
METHOD = ['--method', 'gravity']
#: Tracebacks raised inside the CSV/.npy reader (accel_selfcal/recordings.py), which
#: issue 28's new reader replaces (issue 26 items 1, 7, 9 and what this harness found
#: there): counted apart as ``known_issue28`` and listed, never hidden; they do not fail
#: the run while this is True. The issue-28 reader (accel_selfcal/recordings/) is merged,
#: so it is False: they fail like any other traceback. Of signals only item 1's is counted so:
#: a segmentation fault on a text input whose time column holds date-times.
KNOWN_ISSUE28 = False

JUNK_FIELDS = ['', ' ', 'nan', 'NaN', 'inf', '-inf', 'Infinity', '1e309', '-1e309',
               '1e-320', '99999999999999999999999', '-0', '0x1F', '"', '""', '"1"', 'a',
               '1,5', '1.5.5', '--1', '+', '٣', '\u00e9', '\x00', '\x7f', '1e', 'e1',
               '2024-02-30 10:08:20.000', '2024-13-01 00:00:00', '9999-12-31 23:59:59.999',
               '1970-01-01T00:00:00Z', '12:00:00', 'None', 'null', 'true', '1' * 400,
               '0' * 64 + '1', '-' * 30, '1/0', '1e308', '-1e308', '4294967296',
               '18446744073709551617', '1e-9', '0.000000001', '255', '256', '-1']


# -- the undamaged inputs ---------------------------------------------------------------
def _recording(seed, duration=60.0):
    from accel_selfcal.sim.scenarios import simulate
    return simulate('showcase', seed=seed, duration=duration)


def _csv_text(t_s, cols, header, delim=',', fmt=('%.6f', '%d', '%d', '%d'), comma=False):
    out = io.StringIO()
    if header:
        out.write(delim.join(header) + '\n')
    for row in zip(t_s, *cols):
        cells = [f % v for f, v in zip(fmt, row)]
        if comma:
            cells = [c.replace('.', ',') for c in cells]
        out.write(delim.join(cells) + '\n')
    return out.getvalue()


def _actigraph_text(g, rate):
    import datetime
    start = datetime.datetime(2023, 8, 18, 9, 6, 0)
    lines = [f'------------ Data File Created By ActiGraph GT3X+ ActiLife v6.13.5 Firmware '
             f'v1.7.2 date format M/d/yyyy at {rate} Hz  Filter Normal -----------',
             'Serial Number: TAS1H45190074', f'Start Time {start:%H:%M:%S}',
             'Start Date 8/18/2023', 'Epoch Period (hh:mm:ss) 00:00:00',
             'Download Time 15:16:26', 'Download Date 8/30/2023', 'Current Memory Address: 0',
             'Current Battery Voltage: 3.75     Mode = 12',
             '--------------------------------------------------',
             'Timestamp,Accelerometer X,Accelerometer Y,Accelerometer Z']
    for k, row in enumerate(g):
        when = start + datetime.timedelta(microseconds=round(k * 1e6 / rate))
        stamp = f'8/18/2023 {when:%H:%M:%S}.{when.microsecond // 1000:03d}'
        lines.append(','.join([stamp] + [f'{v:.3f}' for v in row]))
    return '\n'.join(lines) + '\n'


class Form:
    """One input form: its undamaged files, the command's arguments, how it is damaged."""

    def __init__(self, name, files, args, kind, strict, target):
        self.name = name
        self.files = files     # relative path -> bytes (a folder: several)
        self.args = args       # argv after 'calibrate' (the path first)
        self.kind = kind       # what the mutators do: text, gz, npy, npz, mcap, bag, ...
        self.strict = strict   # exit 0 must give the undamaged numbers
        self.target = target   # the file mutated (relative path)


def make_forms(seed=7):
    """Return the forms, each with its undamaged input (bytes), built from one simulation."""
    from accel_selfcal.bag import write_recording
    rec = _recording(seed)
    t_s = (rec.t_ns - rec.t_ns[0]) / 1e9
    raw = rec.raw.astype(float)
    x, y, z = raw.T
    g = (raw - 128.0) / 23.0
    forms = []
    csv = _csv_text(t_s, (x, y, z), ['t_s', 'ax', 'ay', 'az']).encode()
    forms.append(Form('csv', {'rec.csv': csv}, ['rec.csv', '--units', 'counts'], 'text',
                      False, 'rec.csv'))
    semi = _csv_text(t_s, g.T, ['time', 'acc_x_g', 'acc_y_g', 'acc_z_g'], ';',
                     ('%.3f', '%.5f', '%.5f', '%.5f'), comma=True).encode()
    forms.append(Form('csv_semicolon_decimal_comma', {'rec.csv': semi}, ['rec.csv'], 'text',
                      False, 'rec.csv'))
    tsv = _csv_text(np.round(t_s * 1000), (x, y, z), ['t_ms', 'x', 'y', 'z'], '\t',
                    ('%d', '%d', '%d', '%d')).encode()
    forms.append(Form('tsv_ms', {'rec.tsv': tsv}, ['rec.tsv', '--units', 'counts'], 'text',
                      False, 'rec.tsv'))
    bare = ('Device: test\nSerial: 1234\n\n'
            + _csv_text(t_s, (x, y, z), None)).encode()
    forms.append(Form('csv_headerless', {'rec.csv': bare},
                      ['rec.csv', '--columns', '1,2,3,4', '--units', 'counts'], 'text',
                      False, 'rec.csv'))
    start = np.datetime64('2024-03-01T10:00:00.000', 'ms')
    stamps = [str(start + np.timedelta64(int(round(v * 1000)), 'ms')).replace('T', ' ')
              for v in t_s]
    dated = ('timestamp,x,y,z\n' + ''.join(
        f'{s},{int(a)},{int(b)},{int(c)}\n' for s, a, b, c in zip(stamps, x, y, z))).encode()
    forms.append(Form('csv_datetime', {'rec.csv': dated}, ['rec.csv', '--units', 'counts'],
                      'text', False, 'rec.csv'))
    forms.append(Form('actigraph', {'rec.csv': _actigraph_text(g, 20).encode()},
                      ['rec.csv'], 'text', False, 'rec.csv'))
    forms.append(Form('csv_gz', {'rec.csv.gz': gzip.compress(csv, mtime=0)},
                      ['rec.csv.gz', '--units', 'counts'], 'gz', True, 'rec.csv.gz'))
    buf = io.BytesIO()
    np.save(buf, np.column_stack([t_s, raw]))
    forms.append(Form('npy', {'rec.npy': buf.getvalue()}, ['rec.npy', '--units', 'counts'],
                      'npy', False, 'rec.npy'))
    buf = io.BytesIO()
    np.savez(buf, t_ns=rec.t_ns.astype(np.int64), acc=raw, units=np.array('counts'))
    forms.append(Form('npz', {'rec.npz': buf.getvalue()}, ['rec.npz'], 'npz', True,
                      'rec.npz'))
    with tempfile.TemporaryDirectory() as tmp:
        write_recording(pathlib.Path(tmp) / 'bag', rec)
        bag = {f'bag/{p.name}': p.read_bytes() for p in (pathlib.Path(tmp) / 'bag').iterdir()}
    forms.append(Form('rosbag2_dir', bag, ['bag'], 'bag', True, 'bag/bag.mcap'))
    forms.append(Form('mcap', {'rec.mcap': bag['bag/bag.mcap']}, ['rec.mcap'], 'mcap', True,
                      'rec.mcap'))
    npy = next(f for f in forms if f.name == 'npy').files['rec.npy']
    cohort = {'cohort/a.csv': csv, 'cohort/b.npy': npy,
              'cohort/c.csv.gz': gzip.compress(csv, mtime=0)}
    cohort.update({f'cohort/{k}': v for k, v in bag.items()})
    args = ['cohort', '--units', 'counts', '--summary', 'summary', '--jobs', '2']
    forms.append(Form('cohort_dir', cohort, args, 'cohort', True, None))
    forms.append(Form('resume_cache', cohort, args, 'resume', True, None))
    return forms


# -- mutations ----------------------------------------------------------------------------
def _byte_mutation(data, rng, lo=0):
    data = bytearray(data)
    n = len(data)
    if n <= lo:
        return bytes(data), 'empty'
    op = rng.choice(['flip', 'flip', 'flip', 'set', 'delete', 'insert', 'truncate',
                     'duplicate', 'zero_run'])
    at = rng.randrange(lo, n)
    if op == 'flip':
        data[at] ^= 1 << rng.randrange(8)
    elif op == 'set':
        data[at] = rng.randrange(256)
    elif op == 'delete':
        del data[at:at + rng.randint(1, 16)]
    elif op == 'insert':
        data[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
    elif op == 'truncate':
        del data[at:]
    elif op == 'duplicate':
        span = data[at:at + rng.randint(1, 256)]
        data[at:at] = span
    else:
        data[at:at + rng.randint(1, 64)] = bytes(min(64, n - at))
    return bytes(data), op


def _text_mutation(data, rng):
    """Return (damaged bytes, what was done, preserving?) for a CSV-like file."""
    text = data.decode('utf-8', 'surrogateescape')
    lines = text.split('\n')
    op = rng.choice(['field', 'field', 'field', 'line_delete', 'line_dup', 'line_swap',
                     'line_junk', 'header', 'bytes', 'crlf', 'bom', 'long_field', 'columns',
                     'empty', 'only_header', 'blank_lines', 'date'])
    body = [i for i, line in enumerate(lines) if line.strip()]
    pick = rng.choice(body) if body else 0
    preserving = False
    if op in ('field', 'header', 'long_field'):
        i = body[0] if op == 'header' else pick
        delim = max((',', ';', '\t'), key=lambda d: lines[i].count(d))
        cells = lines[i].split(delim)
        j = rng.randrange(len(cells))
        junk = rng.choice(JUNK_FIELDS) if op != 'long_field' else 'x' * rng.choice(
            [1000, 70_000, 140_000])
        if op == 'header' and rng.random() < 0.5:
            junk = rng.choice(['t_s', 'time', 'ax', 'x', 'label', 't_ms', 'timestamp',
                               'acc_x[m/s^2]', 'ax_g', ''])
        cells[j] = junk
        lines[i] = delim.join(cells)
        op = f'{op}={junk[:24]!r}'
    elif op == 'date':   # a date-time cell made impossible, or out of order (item 1)
        i = pick
        cell = re.match(r'^(\d{4})-(\d\d)-(\d\d)', lines[i])
        if cell:
            day = rng.choice(['02-30', '02-31', '04-31', '13-01', '00-10', '06-00'])
            lines[i] = f'{cell.group(1)}-{day}' + lines[i][10:]
            op = f'date={day}'
    elif op == 'line_delete':
        del lines[pick]
    elif op == 'line_dup':
        lines.insert(pick, lines[pick])
    elif op == 'line_swap' and len(body) > 2:
        other = rng.choice(body)
        lines[pick], lines[other] = lines[other], lines[pick]
    elif op == 'line_junk':
        lines.insert(pick, rng.choice(['#', '...', '1,2', ',,,', ';;;', '\t\t\t',
                                       'garbage line', '1,2,3,4,5,6,7', '"unterminated']))
    elif op == 'bytes':
        damaged, what = _byte_mutation(data, rng)
        return damaged, f'bytes:{what}', False
    elif op == 'crlf':
        return data.replace(b'\n', b'\r\n'), op, True
    elif op == 'bom':
        return b'\xef\xbb\xbf' + data, op, True
    elif op == 'columns':
        i = pick
        lines[i] = lines[i] + ',' * rng.choice([1, 5, 500])
    elif op == 'empty':
        return b'', op, False
    elif op == 'only_header':
        return ('\n'.join(lines[:body[0] + 1]) + '\n').encode(), op, False
    elif op == 'blank_lines':
        lines.insert(pick, '')
        preserving = False
    return '\n'.join(lines).encode('utf-8', 'surrogateescape'), op, preserving


def _npy_mutation(data, rng):
    header_len = 10 + int.from_bytes(data[8:10], 'little')
    op = rng.choice(['header', 'header_edit', 'data', 'truncate', 'append', 'magic'])
    if op == 'header':
        damaged, what = _byte_mutation(data[:header_len], rng)
        return damaged + data[header_len:], f'header:{what}'
    if op == 'header_edit':
        head = data[:header_len].decode('latin-1')
        edits = [("'<f8'", rng.choice(["'<f4'", "'|O'", "'<c16'", "'>f8'", "'<i8'",
                                       "'|S4'", "'<U2'", "'<M8[ns]'", "'V8'"])),
                 ("False", "True"),
                 ("(1200, 4)", rng.choice(["(1200, 3)", "(4800,)", "(1200, 4, 1)",
                                           "(100000000000, 4)", "(0, 4)", "(-1, 4)",
                                           "(1199, 4)", "(1200, 5)", "()"]))]
        old, new = rng.choice(edits)
        head = head.replace(old, new)
        body = head.rstrip('\n').rstrip(' ')
        pad = header_len - len(body) - 1
        head = (body + ' ' * max(pad, 0) + '\n') if pad >= 0 else body + '\n'
        return head.encode('latin-1') + data[header_len:], f'edit:{old}->{new}'
    if op == 'data':
        damaged, what = _byte_mutation(data, rng, lo=header_len)
        return damaged, f'data:{what}'
    if op == 'truncate':
        return data[:rng.randrange(len(data))], op
    if op == 'append':
        return data + bytes(rng.randrange(256) for _ in range(rng.randint(1, 40))), op
    return b'\x93NUMPZ' + data[6:], op


def _yaml_mutation(text, rng):
    lines = text.split('\n')
    i = rng.randrange(len(lines))
    op = rng.choice(['delete', 'value', 'indent', 'junk'])
    if op == 'delete':
        del lines[i]
    elif op == 'value' and ':' in lines[i]:
        key = lines[i].split(':', 1)[0]
        lines[i] = f'{key}: {rng.choice(["-1", "99999999999999999999", "[]", "{}", "~", "x"])}'
    elif op == 'indent':
        lines[i] = '  ' + lines[i]
    else:
        lines.insert(i, rng.choice(['{', ']', ': :', '- - -', '\t']))
    return '\n'.join(lines), f'yaml:{op}'


def mutate(form, rng, folder):
    """Write ``form``'s input damaged into ``folder``.

    Returns (what was done, strict?, the cohort rows not compared: the damaged one's).
    """
    for rel, data in form.files.items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    if form.kind == 'resume':
        return None, True, ()   # the caller runs the clean cohort, then damages its rows
    if form.kind == 'cohort':
        victim = rng.choice(sorted(form.files))
        sub = _SUB_KIND.get(pathlib.Path(victim).suffix, 'mcap')
        what, _ = _mutate_file(folder / victim, sub, rng, form.files[victim], strict=False)
        parts = pathlib.Path(victim).parts   # cohort/a.csv, cohort/bag/bag.mcap
        return f'{victim}:{what}', True, {parts[1], parts[-1]}
    what, strict = _mutate_file(folder / form.target, form.kind, rng,
                                form.files[form.target], strict=form.strict)
    return what, strict, ()


_SUB_KIND = {'.csv': 'text', '.gz': 'gz', '.npy': 'npy', '.mcap': 'mcap', '.yaml': 'yaml'}


def _mutate_file(path, kind, rng, data, strict):
    if kind == 'text':
        damaged, what, preserving = _text_mutation(data, rng)
        path.write_bytes(damaged)
        return what, strict or preserving
    if kind == 'npy':
        damaged, what = _npy_mutation(data, rng)
        path.write_bytes(damaged)
        return what, strict
    if kind == 'yaml':
        text, what = _yaml_mutation(data.decode(), rng)
        path.write_text(text)
        return what, strict
    if kind == 'bag' and rng.random() < 0.3:
        meta = path.parent / 'metadata.yaml'
        if rng.random() < 0.2:
            meta.unlink()
            return 'yaml:removed', strict
        text, what = _yaml_mutation(meta.read_text(), rng)
        meta.write_text(text)
        return what, strict
    damaged, what = _byte_mutation(data, rng)
    path.write_bytes(damaged)
    return f'{kind}:{what}', strict


def damage_rows(rows_dir, rng):
    """Damage the cached rows of a cohort's summary folder; return what was done."""
    files = sorted(rows_dir.glob('*.json'))
    done = []
    for path in rng.sample(files, rng.randint(1, len(files))):
        row = json.loads(path.read_text())
        op = rng.choice(['drop_key', 'type', 'nan', 'truncate', 'bytes', 'empty', 'symlink',
                         'folder', 'list', 'wrong_key', 'huge', 'deep'])
        if op == 'drop_key':
            row.pop(rng.choice(sorted(row)))
            path.write_text(json.dumps(row))
        elif op == 'type':
            key = rng.choice(['status', 'errors_g', 'samples', 'result', 'error_kind',
                              'duration_s', 'seconds', 'key', 'method_errors', 'exit'])
            row[key] = rng.choice(['x', 3, [], {}, None, True, 1.5, {'m': 'x'}])
            path.write_text(json.dumps(row))
        elif op == 'nan':
            text = json.dumps(row)
            path.write_text(text.replace('"samples": ', '"samples": NaN, "_": ', 1)
                            if rng.random() < 0.5 else text.replace('}', ', "x": Infinity}', 1))
        elif op == 'truncate':
            text = path.read_text()
            path.write_text(text[:rng.randrange(len(text))])
        elif op == 'bytes':
            damaged, _ = _byte_mutation(path.read_bytes(), rng)
            path.write_bytes(damaged)
        elif op == 'empty':
            path.write_text('')
        elif op == 'symlink':
            other = rows_dir.parent / 'elsewhere.json'
            other.write_text(json.dumps(dict(row, result={'offset': [0, 0, 0]})))
            path.unlink()
            path.symlink_to(other)
        elif op == 'folder':
            path.unlink()
            path.mkdir()
        elif op == 'list':
            path.write_text(json.dumps([row]))
        elif op == 'wrong_key':
            row['key'] = 'x' + row['key']
            path.write_text(json.dumps(row))
        elif op == 'huge':
            row['errors_g'] = {'gietzelt2008': 1e308 * 10 if False else 1e308}
            path.write_text(json.dumps(row))
        else:
            path.write_text('[' * 100_000 + ']' * 100_000)
        done.append(op)
    return ','.join(done)


# -- running one case in a forked process ----------------------------------------------------
class Outcome:
    def __init__(self, code, sig, out, err, seconds, timed_out=False):
        self.code, self.signal, self.out, self.err = code, sig, out, err
        self.seconds, self.timed_out = seconds, timed_out


def run_forked(argv, cwd, timeout, memory_bytes=6 << 30):
    """Run ``accel-selfcal ARGV`` in a forked child in ``cwd``; return its Outcome."""
    out_path, err_path = cwd / '.stdout', cwd / '.stderr'
    t0 = time.monotonic()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:   # the child: as `python -m accel_selfcal ARGV` would run
        code = 1
        try:
            os.setpgid(0, 0)
            os.chdir(cwd)
            resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
            for fd, name in ((1, out_path), (2, err_path)):
                handle = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
                os.dup2(handle, fd)
                os.close(handle)
            sys.stdin = open(os.devnull)
            from accel_selfcal.cli import main
            try:
                code = main(list(argv))
            except SystemExit as exc:
                code = exc.code
                if isinstance(code, str):
                    sys.stderr.write(code + '\n')
                    code = 1
            except BaseException:   # noqa: BLE001 - what the interpreter would print
                traceback.print_exc()
                code = 1
            code = 0 if code is None else int(code)
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                os._exit(code if isinstance(code, int) and 0 <= code < 256 else 1)
    status, timed_out = _wait(pid, t0 + timeout)
    if timed_out:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pid, signal.SIGKILL)    # a cohort's workers, if any were left
    code = os.WEXITSTATUS(status) if os.WIFEXITED(status) else None
    sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None

    def read(path):
        return path.read_text(errors='replace') if path.exists() else ''
    return Outcome(code, sig, read(out_path), read(err_path), time.monotonic() - t0,
                   timed_out)


def _wait(pid, deadline):
    """Wait for child ``pid`` until ``deadline``; return (its status, timed out?).

    Woken the moment the child ends (a pidfd, Linux 5.3), else polled with a growing pause.
    """
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        fd = None
    pause = 0.002
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return status, False
            left = deadline - time.monotonic()
            if left <= 0:
                return None, True
            if fd is not None:
                select.select([fd], [], [], left)
            else:
                time.sleep(min(pause, left))
                pause = min(pause * 1.5, 0.05)
    finally:
        if fd is not None:
            os.close(fd)


# -- the contract ---------------------------------------------------------------------------
def _numbers(result):
    """Return the figures compared with the undamaged input's (None: no result)."""
    if not isinstance(result, dict):
        return None
    if 'rows' in result:
        return {r['name']: _numbers(r.get('result')) for r in result['rows']
                if r.get('status') == 'ok'}
    return [float(v) for v in list(result['offset']) + list(result['sensitivity'])]


def _same(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and all(k in b and _same(v, b[k]) for k, v in a.items())
    return a is not None and b is not None and len(a) == len(b) and all(
        math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12) for x, y in zip(a, b))


def _finite(value):
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    return not isinstance(value, float) or math.isfinite(value)


def judge(outcome, baseline, strict, cohort, damaged=(), impossible_date=False):
    """Return the case's outcome: ok_same, ok_changed, exit2, exit3, or a failure kind."""
    err_lines = [line for line in outcome.err.splitlines() if line.strip()]
    if outcome.timed_out:
        return 'timeout'
    if outcome.signal is not None:
        if KNOWN_ISSUE28 and outcome.signal == signal.SIGSEGV and impossible_date:
            return 'known_issue28'   # item 1: numpy's datetime64 cast of an impossible date
        return f'signal_{signal.Signals(outcome.signal).name}'
    if 'Traceback (most recent call last)' in outcome.err:
        known = KNOWN_ISSUE28 and 'accel_selfcal/recordings.py' in outcome.err
        return 'known_issue28' if known else 'traceback'
    if outcome.code not in (0, 2, 3):
        return f'exit_{outcome.code}'
    lines = outcome.out.splitlines()
    if len(lines) != 1:
        return 'stdout_not_one_line'
    try:
        obj = json.loads(lines[0], parse_constant=lambda c: (_ for _ in ()).throw(
            ValueError(c)))
    except ValueError:
        return 'stdout_not_json'
    if not isinstance(obj, dict):
        return 'stdout_not_object'
    if outcome.code in (2, 3):
        if not err_lines or (not cohort and len(err_lines) != 1):
            return 'stderr_not_one_line'
        if 'error' not in obj:
            return 'error_object_missing'
        return f'exit{outcome.code}'
    if not _finite(obj):
        return 'non_finite_numbers'
    try:
        got = _numbers(obj)
    except (KeyError, TypeError, ValueError):
        return 'result_incomplete'
    if not cohort and isinstance(got, dict):
        # a bag folder without its metadata.yaml is a folder of recordings: one row
        if len(got) != 1 or obj.get('recordings') != 1:
            return 'wrong_numbers' if strict else 'ok_changed'
        got = next(iter(got.values()))
    if cohort:
        if obj.get('recordings') != len(baseline) or obj['ok'] + obj['failed'] != len(
                baseline):
            return 'cohort_rows_missing'
        want = {k: v for k, v in baseline.items() if k not in damaged}
        return 'ok_same' if _same(want, got) else 'wrong_numbers'
    if _same(baseline, got):
        return 'ok_same'
    return 'wrong_numbers' if strict else 'ok_changed'


FAILURES = ('timeout', 'traceback', 'stdout_not_one_line', 'stdout_not_json',
            'stdout_not_object', 'stderr_not_one_line', 'error_object_missing',
            'non_finite_numbers', 'result_incomplete', 'cohort_rows_missing',
            'wrong_numbers')


def is_failure(outcome, known_allowed=True):
    if outcome == 'known_issue28':
        return not known_allowed
    return outcome in FAILURES or outcome.startswith(('signal_', 'exit_'))


def _impossible_date(folder, form):
    """Return whether the case is a damaged text input whose times are date-times.

    numpy 2.4 crashes (SIGSEGV) casting a malformed date-time (item 1): while
    KNOWN_ISSUE28 such a crash is counted apart; the harness's own check that the date
    was at fault is the case kept for reproduction.
    """
    if form.kind != 'text':
        return False
    try:
        head = (folder / form.target).read_bytes()[:4096]
    except OSError:
        return False
    return bool(re.search(rb'\n\d{4}-\d\d-\d\d[ T]\d\d:', head))


# -- the run ------------------------------------------------------------------------------
def warm_up(forms, work):
    """Load every module a case needs in this process (numba kernels, matplotlib...)."""
    from accel_selfcal.cli import main
    for form in forms:
        if form.kind in ('resume',):
            continue
        folder = work / f'warm_{form.name}'
        mutate_clean(form, folder)
        with contextlib.redirect_stdout(io.StringIO()), \
                contextlib.redirect_stderr(io.StringIO()):
            with contextlib.suppress(SystemExit):
                cwd = os.getcwd()
                os.chdir(folder)
                try:
                    main(['calibrate'] + form.args + METHOD + ['--json'])
                finally:
                    os.chdir(cwd)
        shutil.rmtree(folder, ignore_errors=True)


def mutate_clean(form, folder):
    for rel, data in form.files.items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


def baselines(forms, work, timeout):
    """Return each form's undamaged numbers (and the clean cohort's rows to resume)."""
    out, clean_cohort = {}, None
    for form in forms:
        if form.kind == 'resume' and clean_cohort is not None:
            out[form.name] = clean_cohort   # the same recordings and arguments
            continue
        folder = work / f'base_{form.name}'
        mutate_clean(form, folder)
        res = run_forked(['calibrate'] + form.args + METHOD + ['--json'], folder, timeout)
        if res.code != 0:
            raise RuntimeError(f'the undamaged {form.name} input fails: {res.err[-2000:]}')
        out[form.name] = _numbers(json.loads(res.out))
        if form.kind in ('cohort', 'resume'):   # the summary every resume case starts from
            clean_cohort = out[form.name]
            shutil.copytree(folder / 'summary', work / CLEAN_SUMMARY, symlinks=True)
        shutil.rmtree(folder, ignore_errors=True)
    return out


#: The clean cohort's summary folder (under the run's work folder), kept from its baseline:
#: a resume case copies it instead of running the same clean cohort again (its rows name
#: the recordings by relative path, so a copy is what a clean run beside them writes).
CLEAN_SUMMARY = 'clean_cohort_summary'


def run(cases, seed, timeout=60.0, keep=None, forms_only=None, progress=None,
        known_allowed=True, cycle=False):
    """Run ``cases`` seeded cases; return the counts and the failures (a dict).

    ``cycle``: the forms in turn (a short run covers each), else drawn at random
    (cohort forms at 0.4 the weight: a case costs several recordings).
    """
    rng = random.Random(seed)
    every = make_forms()
    forms = [f for f in every if f.name in forms_only] if forms_only else every
    weights = [0.4 if f.kind in ('cohort', 'resume') else 1.0 for f in forms]
    work = pathlib.Path(tempfile.mkdtemp(prefix='accel_fuzz_'))
    t0 = time.monotonic()
    try:
        # every form, whichever are run: a cohort's workers fork from this process and
        # find the readers and kernels a single recording loads already here; the cohort
        # forms themselves (a cohort run, its summary plot: 1.7 CPU-s) only where a
        # cohort form is run
        cohorts = any(f.kind in ('cohort', 'resume') for f in forms)
        warm_up([f for f in every if cohorts or f.kind not in ('cohort', 'resume')], work)
        base = baselines(forms, work, timeout)
        counts = {f.name: {} for f in forms}
        failures = []
        ops = {}
        for n in range(cases):
            form = forms[n % len(forms)] if cycle else rng.choices(forms, weights)[0]
            case_seed = rng.randrange(1 << 30)
            case_rng = random.Random(case_seed)
            folder = work / f'case{n}'
            what, strict, damaged = mutate(form, case_rng, folder)
            argv = ['calibrate'] + form.args + METHOD + ['--json']
            if form.kind == 'resume':
                shutil.copytree(work / CLEAN_SUMMARY, folder / 'summary', symlinks=True)
                what = damage_rows(folder / 'summary' / 'rows', case_rng)
            res = run_forked(argv, folder, timeout)
            verdict = judge(res, base[form.name], strict, form.kind in ('cohort', 'resume'),
                            damaged, _impossible_date(folder, form))
            counts[form.name][verdict] = counts[form.name].get(verdict, 0) + 1
            ops.setdefault(form.name, set()).add(str(what).split('=')[0].split(':')[0])
            if is_failure(verdict, known_allowed) or verdict == 'known_issue28':
                entry = {'case': n, 'form': form.name, 'seed': seed, 'case_seed': case_seed,
                         'mutation': what, 'outcome': verdict, 'exit': res.code,
                         'signal': res.signal, 'stderr_tail': res.err[-600:],
                         'stdout_head': res.out[:300], 'argv': argv}
                failures.append(entry)
                if keep is not None:
                    dest = pathlib.Path(keep) / f'{form.name}-case{n}'
                    shutil.rmtree(dest, ignore_errors=True)
                    shutil.copytree(folder, dest, symlinks=True)
                    (dest / 'case.json').write_text(json.dumps(entry, indent=1))
            shutil.rmtree(folder, ignore_errors=True)
            if progress and (n + 1) % progress == 0:
                sys.stderr.write(f'fuzz: {n + 1}/{cases} cases, {len(failures)} failures or '
                                 f'known, {time.monotonic() - t0:.0f} s\n')
                sys.stderr.flush()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    total = {}
    for per in counts.values():
        for k, v in per.items():
            total[k] = total.get(k, 0) + v
    bad = [f for f in failures if is_failure(f['outcome'], known_allowed)]
    return {'cases': cases, 'seed': seed, 'seconds': round(time.monotonic() - t0, 1),
            'per_form': counts, 'outcomes': total,
            'mutations_per_form': {k: sorted(v) for k, v in ops.items()},
            'failures': len(bad), 'known_issue28': total.get('known_issue28', 0),
            'failure_cases': failures[:200]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cases', type=int, default=12000)
    parser.add_argument('--seed', type=int, default=26)
    parser.add_argument('--timeout', type=float, default=60.0, help='seconds per case')
    parser.add_argument('--keep', default=None, help='folder for failing cases')
    parser.add_argument('--forms', nargs='*', default=None, help='only these forms')
    parser.add_argument('--json', action='store_true', help='print the counts as JSON only')
    parser.add_argument('--no-results', action='store_true', help='write no result file')
    parser.add_argument('--progress', type=int, default=0, help='report every N cases')
    parser.add_argument('--cycle', action='store_true', help='the forms in turn')
    args = parser.parse_args(argv)
    os.environ.setdefault('ACCEL_SELFCAL_PROGRESS', '0')
    if args.json or args.no_results:
        out = run(args.cases, args.seed, args.timeout, args.keep, args.forms, args.progress,
                  cycle=args.cycle)
        sys.stdout.write(json.dumps(out) + '\n')
        return 0
    sys.path.insert(0, str(REPO / 'bench'))
    from _results import Results
    with Results('fuzz') as res:
        out = run(args.cases, args.seed, args.timeout, args.keep, args.forms, args.progress)
        print(f'fuzz: {out["cases"]} cases (seed {out["seed"]}) in {out["seconds"]} s; '
              f'{out["failures"]} contract failures; {out["known_issue28"]} known issue-28 '
              f'reader crashes')
        print('outcomes:', json.dumps(out['outcomes'], sort_keys=True))
        for form, per in out['per_form'].items():
            print(f'  {form:28s} {sum(per.values()):6d}  {json.dumps(per, sort_keys=True)}')
        for case in out['failure_cases'][:40]:
            print(f'  case {case["case"]} {case["form"]} {case["mutation"]!r}: '
                  f'{case["outcome"]}: {case["stderr_tail"].strip().splitlines()[-1:]}')
        res.figures.update({k: v for k, v in out.items() if k != 'failure_cases'})
        res.figures['failure_cases'] = out['failure_cases'][:40]
    return 0


if __name__ == '__main__':
    sys.exit(main())
