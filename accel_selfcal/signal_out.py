"""The calibrated signal written out: ``calibrate INPUT --apply OUT``.

One row per sample: the time ``t_ns`` (int64 nanoseconds, as read) and the calibrated
acceleration ``ax_g, ay_g, az_g`` in g (float64), plus ``temperature_c`` where the
recording has one. The format follows OUT's name:

- ``.csv`` (optionally ``.gz``, ``.xz``, ``.bz2``, ``.zst``): pyarrow's CSV writer, through
  the compressor the suffix names; ``.tsv`` with tabs;
- ``.parquet``: pyarrow's Parquet writer (snappy-compressed row groups, the floats
  byte-stream-split, no dictionary pages, the times delta-coded: :data:`PARQUET_OPTIONS`);
- ``.mcap`` or a directory name (a rosbag2 bag; for a bag input): ``/accel/raw`` as read
  and ``/accel/calibrated`` (sensor_msgs/Imu in g, the same stamps).

Written in chunks of :data:`CHUNK` samples (only one chunk's calibrated copy exists at a
time), to a temporary name beside OUT (``.OUT.HOST.PID.part``) that is renamed when
complete: a failed or interrupted write leaves no partial file at OUT, and a temporary
file left by a process that was killed (``kill -9``) is removed by the next write of the
same OUT on that host. An existing CSV or Parquet OUT is replaced (atomically, by the
rename); an existing bag (``.mcap`` or a directory) is never written over, as rosbag2's
recorder refuses; OUT may not be the input (:func:`check_target`, before any read).
Both files read back with ``calibrate``/``read_input``.

:func:`calibration_error_mg` is the error before and after as actipy reports it
(``CalibErrorBefore(mg)``/``CalibErrorAfter(mg)``): the mean of ``| |m| - 1 g |`` over
the still 10 s windows (every axis' sd below 13 mg), in mg, where ``m`` is a window's mean
acceleration; before = the input as the calibration found it (in g by the prior's
nominal map for counts), after = calibrated.
"""
import errno
import glob
import os
import pathlib
import socket

import numpy as np

#: Samples calibrated and written at a time (6 MiB of float64 calibrated values).
CHUNK = 1 << 18
#: Still windows as actipy and GGIR take them: 10 s, every axis' sd below 13 mg.
STILL_WINDOW_S = 10.0
STILL_SD_G = 0.013
#: gzip level of a ``.csv.gz`` written (1: zlib's fastest; the file is ~9 % larger than at 9).
GZIP_LEVEL = 1
#: Output suffixes -> format.
FORMATS = {'.csv': 'csv', '.tsv': 'csv', '.parquet': 'parquet', '.mcap': 'mcap'}
_COMPRESSED = {'.gz': 'gzip', '.bz2': 'bz2', '.zst': 'zstd', '.xz': 'xz'}


class OutputError(ValueError):
    """An ``--apply`` target that cannot be written (one-line reason; exit 2)."""


def output_format(path):
    """Return ``(format, compression or None)`` of an output path, or raise OutputError."""
    path = pathlib.Path(path)
    suffix = path.suffix.lower()
    compression = _COMPRESSED.get(suffix)
    if compression is not None:
        suffix = path.with_suffix('').suffix.lower()
    fmt = FORMATS.get(suffix)
    if fmt is None and compression is None and suffix == '':
        fmt = 'mcap'   # a directory name: a rosbag2 bag
    if fmt is None or (compression is not None and fmt != 'csv'):
        raise OutputError(f'--apply {path}: name a .csv (.csv.gz, .csv.xz, .csv.bz2, '
                          '.csv.zst), .tsv, .parquet or .mcap file (or a bag directory)')
    return fmt, compression


def check_target(path, inputs=()):
    """Return OUT's ``(format, compression)``, or raise OutputError where it cannot be written.

    Checked before any read (a bad OUT is exit 2 at once, not after the fit): the name's
    format, the folder it goes in, an existing bag (never written over), and OUT being one
    of ``inputs`` (the same file by any spelling: writing it would replace the raw data).
    """
    path = pathlib.Path(path)
    fmt, compression = output_format(path)
    if path.exists() and (path.is_dir() or fmt == 'mcap'):
        raise OutputError(f'--apply {path} exists already; not overwriting (a bag is never '
                          'written over)')
    if not path.parent.is_dir():
        raise OutputError(f'--apply {path}: no folder {path.parent}')
    for item in inputs:
        if same_path(path, item):
            raise OutputError(f'--apply {path} is the input {item}: writing it would replace '
                              'the raw recording; name another file')
    return fmt, compression


def same_path(a, b):
    """Return whether paths ``a`` and ``b`` name the same file (or would, once made)."""
    a, b = pathlib.Path(a), pathlib.Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except OSError:
        return False


def write_calibrated(path, recording, calibration, progress=None, blocks=None):
    """Write ``recording``'s samples calibrated by ``calibration`` to ``path``.

    ``blocks``: the samples as ``(t_ns, raw, temperature or None)`` of :data:`CHUNK` rows
    each (the last shorter), for a recording whose samples were not read whole
    (:mod:`accel_selfcal.streamed`; CSV and Parquet outputs); None: the recording's own.
    Returns the dict the JSON reports: ``path``, ``format``, ``samples``, ``columns``.
    """
    from accel_selfcal.progress import Progress
    path = pathlib.Path(path)
    fmt, compression = check_target(path)
    if fmt == 'mcap' and blocks is not None:
        raise OutputError(f'--apply {path}: a bag is written from a recording read whole')
    if fmt != 'mcap':
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise OutputError(f'--apply {path}: CSV and Parquet are written by pyarrow: '
                              'pip install pyarrow') from None
    n = len(recording)
    _remove_stale_parts(path)
    tmp = path.with_name(f'.{path.name}.{_HOST}.{os.getpid()}.part')
    writer = {'csv': _write_csv, 'parquet': _write_parquet, 'mcap': _write_mcap}[fmt]
    try:
        with Progress(n, f'writing {path.name}', enabled=progress) as bar:
            if fmt == 'mcap':   # a bag directory made in a folder of its own, then moved
                tmp.mkdir()
                bag = tmp / path.stem
                columns = writer(bag, recording, calibration, bar)
                if path.suffix.lower() == '.mcap':   # one .mcap file, as recorders write
                    os.replace(bag / f'{path.stem}.mcap', path)
                else:
                    os.replace(bag, path)
                _remove(tmp)
            else:
                columns = writer(tmp, recording, calibration, bar, compression,
                                 delimiter='\t' if _is_tsv(path, compression) else ',',
                                 blocks=blocks)
                os.replace(tmp, path)
    except BaseException as exc:
        _remove(tmp)
        if _writing_error(exc, tmp, path):   # the disk's reason, said of OUT
            raise OutputError(f'--apply {path}: {os.strerror(exc.errno)}') from exc
        raise
    return {'path': str(path), 'format': fmt + (f'+{compression}' if compression else ''),
            'samples': n, 'columns': columns,
            'bytes': path.stat().st_size if path.is_file() else None}


#: This host's name in a temporary file's name (PIDs are one host's: the stale check).
_HOST = socket.gethostname().replace('.', '_').replace(os.sep, '_') or 'host'


def _is_tsv(path, compression):
    """Return whether OUT names a ``.tsv`` (its format suffix, under any compression's)."""
    name = path.with_suffix('') if compression else path
    return name.suffix.lower() == '.tsv'


def _writing_error(exc, tmp, path):
    """Return whether ``exc`` is the file system refusing the write (not a read's error)."""
    if not isinstance(exc, OSError) or exc.errno is None:
        return False
    named = [f for f in (exc.filename, exc.filename2) if f is not None]
    if named:   # a write's error names the temporary file (or OUT, at the rename)
        return any(str(f) in (str(tmp), str(path)) or str(f).startswith(str(tmp))
                   for f in named)
    return exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EACCES,
                         errno.EPERM)


def _remove_stale_parts(path):
    """Remove the temporary files of earlier writes of ``path`` whose process is gone.

    Only this host's (a ``kill -9``, a killed cohort worker); a live writer's is kept.
    """
    prefix = f'.{path.name}.{_HOST}.'
    for old in path.parent.glob(glob.escape(prefix) + '*.part'):
        pid = old.name[len(prefix):-len('.part')]
        if pid.isdigit() and not _alive(int(pid)):
            _remove(old)


def _alive(pid):
    """Return whether a process ``pid`` runs on this host (one of another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(path):
    try:
        if path.is_dir():
            import shutil
            shutil.rmtree(path)
        else:
            path.unlink()
    except FileNotFoundError:
        pass


def _blocks(recording):
    """Yield ``recording``'s ``(t_ns, raw, temperature or None)`` :data:`CHUNK` rows at a time."""
    t_ns = np.asarray(recording.t_ns, dtype=np.int64)
    raw = recording.raw
    temp = recording.temperature
    for lo in range(0, t_ns.shape[0], CHUNK):
        hi = min(lo + CHUNK, t_ns.shape[0])
        yield t_ns[lo:hi], raw[lo:hi], \
            None if temp is None else np.asarray(temp[lo:hi], np.float64)


def _chunks(recording, calibration, bar, blocks=None):
    """Yield ``(t_ns, calibrated g (k, 3), temperature or None)`` chunk by chunk.

    ``blocks``: as :func:`write_calibrated` takes them (None: :func:`_blocks`). The
    calibrated chunk is column-major (each axis contiguous, handed to Arrow without a
    copy), in one of two buffers taken in turn: a chunk is valid until the one after the
    next is asked for (:func:`_written_beside` writes one while the next is made).
    """
    bufs = [np.empty((3, min(CHUNK, len(recording)))) for _ in range(2)]
    for i, (t_ns, raw, temp) in enumerate(_blocks(recording) if blocks is None else blocks):
        k = t_ns.shape[0]
        yield t_ns, _apply(calibration, raw, temp, bufs[i % 2][:, :k].T), temp
        bar.update(k)


def _written_beside(write, chunks):
    """Call ``write(chunk)`` for each of ``chunks`` in a thread while the next is made.

    One write at a time, in order: Arrow's encoders and the compressors release the GIL,
    so the next chunk's read, error pass and calibration run beside the last one's
    encoding. A write's error is raised here, after the write before it has ended.
    """
    import concurrent.futures
    with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix='apply-write') as pool:
        pending = None
        for chunk in chunks:
            if pending is not None:
                pending.result()
            pending = pool.submit(write, chunk)
        if pending is not None:
            pending.result()


def _apply(calibration, raw, temperature, out=None):
    """Return ``raw`` in g under ``calibration``, at each sample's temperature if given.

    ``out``: a float64 array of ``raw``'s shape that receives the result (any layout).
    """
    raw = np.asarray(raw)
    if temperature is None and out is not None and calibration.matrix is None:
        # axis by axis into out's columns: (raw - offset) / sensitivity as apply computes it
        for a in range(3):
            np.subtract(raw[:, a], calibration.offset[a], out=out[:, a], dtype=np.float64)
            np.divide(out[:, a], calibration.sensitivity[a], out=out[:, a])
        return out
    if temperature is None:
        return calibration.apply(raw, out=out)
    from accel_selfcal.core.gravity.temperature import apply_temperature
    res = apply_temperature(calibration, raw, temperature)
    if out is None:
        return res
    out[...] = res
    return out


def _names(recording):
    names = ['t_ns', 'ax_g', 'ay_g', 'az_g']
    return names + (['temperature_c'] if recording.temperature is not None else [])


def _schema(names):
    """Return the Arrow schema of the columns ``names``: ``t_ns`` int64, the rest float64."""
    import pyarrow as pa
    return pa.schema([(name, pa.int64() if name == 't_ns' else pa.float64())
                      for name in names])


def _table(names, t, g, temp):
    import pyarrow as pa
    arrays = [pa.array(t, pa.int64()), pa.array(g[:, 0]), pa.array(g[:, 1]),
              pa.array(g[:, 2])]
    if temp is not None:
        arrays.append(pa.array(temp))
    return pa.table(arrays, names=names)


def _write_csv(tmp, recording, calibration, bar, compression, delimiter, blocks=None):
    import contextlib
    import pyarrow.csv as pacsv
    names = _names(recording)
    # the header written here (Arrow's writer quotes its names); the cells are numbers,
    # which no quoting style quotes
    options = pacsv.WriteOptions(include_header=False, delimiter=delimiter)
    schema = _schema(names)
    with contextlib.ExitStack() as stack:
        sink = _csv_sink(stack, tmp, compression)
        sink.write((delimiter.join(names) + '\n').encode('ascii'))
        with pacsv.CSVWriter(sink, schema, write_options=options) as writer:
            _written_beside(lambda chunk: writer.write_table(_table(names, *chunk)),
                            _chunks(recording, calibration, bar, blocks))
    return names


def _csv_sink(stack, tmp, compression):
    """Return the binary stream a CSV is written to, closed by ``stack``, for ``compression``.

    gzip at zlib's level 1 (13x the speed of Arrow's level 9, the file 9 % larger), with no
    name or time in its header, so the same signal is the same bytes whatever the temporary
    name and the hour; xz at preset 1; bz2 and zstd by Arrow.
    """
    import pyarrow as pa
    if compression == 'gzip':
        import gzip
        disk = stack.enter_context(open(tmp, 'wb'))
        return stack.enter_context(gzip.GzipFile(filename='', mode='wb', fileobj=disk,
                                                 compresslevel=GZIP_LEVEL, mtime=0))
    if compression in ('bz2', 'zstd'):
        return stack.enter_context(pa.CompressedOutputStream(str(tmp), compression))
    if compression == 'xz':
        import lzma
        return stack.enter_context(lzma.open(tmp, 'wb', preset=1))
    return stack.enter_context(pa.OSFile(str(tmp), 'wb'))


#: How the Parquet columns are written (measured on a day at 100 Hz, bench/bench_devices.py
#: and docs/results/bench_devices_e2e.txt): the float columns byte-stream-split (their
#: exponent bytes apart from the noisy mantissas) under snappy, Parquet's default codec that
#: every reader has: 177 MB in 0.30 s of CPU where plain zstd took 191 MB in 0.45 s, plain
#: uncompressed 208 MB in 0.26 s; no dictionary pages (float samples barely repeat: trying
#: one first made the write 6x slower); the increasing times delta-coded; statistics (each
#: page's min and max) for the times alone, which a reader filters on (those of the float
#: columns took 13 % of the write: 0.38 s against 0.33 s a day, best of 3).
PARQUET_OPTIONS = {'compression': 'snappy', 'use_dictionary': False,
                   'write_statistics': ['t_ns']}
PARQUET_ENCODING = {'t_ns': 'DELTA_BINARY_PACKED', 'ax_g': 'BYTE_STREAM_SPLIT',
                    'ay_g': 'BYTE_STREAM_SPLIT', 'az_g': 'BYTE_STREAM_SPLIT',
                    'temperature_c': 'BYTE_STREAM_SPLIT'}


def _write_parquet(tmp, recording, calibration, bar, compression=None, delimiter=None,
                   blocks=None):
    import pyarrow.parquet as pq
    names = _names(recording)
    schema = _schema(names)
    encoding = {name: PARQUET_ENCODING[name] for name in names}
    with pq.ParquetWriter(str(tmp), schema, column_encoding=encoding,
                          **PARQUET_OPTIONS) as writer:
        _written_beside(lambda chunk: writer.write_table(_table(names, *chunk),   # a group
                                                         row_group_size=CHUNK),   # a chunk
                        _chunks(recording, calibration, bar, blocks))
    return names


def _write_mcap(tmp, recording, calibration, bar, compression=None, delimiter=None,
                blocks=None):
    from accel_selfcal.bag import schema
    from accel_selfcal.bag.writer import BagWriter, _recording_record
    frame = recording.meta.get('frame_id') or schema.DEFAULT_FRAME_ID
    records = {schema.RECORDING_RECORD: _recording_record(recording, frame),
               'accel_selfcal.calibration': {'calibration': _json(calibration.to_dict())}}
    raw_rows = np.asarray(recording.raw)
    with BagWriter(tmp, records) as writer:
        writer.add_topic(schema.RAW_TOPIC, schema.IMU_TYPE)
        writer.add_topic(schema.CALIBRATED_TOPIC, schema.IMU_TYPE)
        lo = 0
        for t, g, _ in _chunks(recording, calibration, bar):
            raw = schema.encode_imu_block(t, np.asarray(raw_rows[lo:lo + t.shape[0]],
                                                        dtype=np.float64), frame)
            cal = schema.encode_imu_block(t, g, frame)
            for i, stamp in enumerate(t.tolist()):
                writer.write(schema.RAW_TOPIC, stamp, raw[i].tobytes())
                writer.write(schema.CALIBRATED_TOPIC, stamp, cal[i].tobytes())
            lo += t.shape[0]
    return [schema.RAW_TOPIC, schema.CALIBRATED_TOPIC]


def _json(value):
    import json
    return json.dumps(value, allow_nan=False, default=float)


def calibration_error_mg(recording, before, after, keep=None):
    """Return ``(before mg, after mg, still windows)`` as actipy reports them (None: none).

    ``before`` and ``after`` are CalibrationMaps to g (the input as found, the fit). The
    still windows (:data:`STILL_WINDOW_S` s of the finite samples ``keep``, every axis' sd
    below :data:`STILL_SD_G` g, as actipy) are chosen on the calibrated signal and the
    same windows measured before; chunk by chunk, so the recording is never all in g.
    One compiled pass where numba is installed (``_kernels_numba.still_window_means``, a
    recording without temperature); :func:`_still_window_means` is its numpy reference.
    """
    w, step = error_windows(recording.rate_hz)
    raw = np.asarray(recording.raw)
    from accel_selfcal.core import kernels
    nk = None
    if recording.temperature is None and raw.ndim == 2 and kernels.supports(raw.dtype):
        nk = kernels.compiled(raw.shape[0])
    if nk is not None:
        found_after, found_before = _compiled_means(nk, raw, keep, w, step, before, after)
    else:
        found_after, found_before = _still_window_means(recording, before, after, keep, w,
                                                        step)
    return _errors(found_before, found_after)


def _compiled_means(nk, raw, keep, w, step, before, after):
    """Return the still windows' means ``(after, before)`` of ``raw`` by the kernel."""
    size = raw.shape[0] // w + 1
    found_after, found_before = np.empty((size, 3)), np.empty((size, 3))
    has_keep = keep is not None
    mask = np.asarray(keep, dtype=bool) if has_keep else np.zeros(0, dtype=bool)
    count = nk.still_window_means(raw, mask, has_keep, w, step, *_map_args(after),
                                  *_map_args(before), STILL_SD_G, found_after, found_before)
    return found_after[:count], found_before[:count]


def error_windows(rate_hz):
    """Return ``(w, step)``: the still windows' samples and the block they are cut in."""
    rate = float(rate_hz) if rate_hz else 20.0
    w = max(2, int(round(STILL_WINDOW_S * rate)))
    return w, max(w, (CHUNK // w) * w)


def _errors(found_before, found_after):
    """Return ``(before mg, after mg, windows)`` of the still windows' means found."""
    count = found_after.shape[0]
    if count == 0:
        return None, None, 0

    def error(means):
        return float(np.mean(np.abs(np.linalg.norm(means, axis=1) - 1.0)) * 1000.0)
    return error(found_before), error(found_after), int(count)


class BlockErrors:
    """:func:`calibration_error_mg` of a recording not read whole, fed block by block.

    Each block is ``step`` consecutive samples (:func:`error_windows`; the last one
    shorter), float64, no temperature; ``finite``: the recording has only finite rows
    (else each block's rows with a NaN or an infinity are left out, as ``keep`` does).
    The windows and their means are those of the whole recording's pass, so
    :meth:`result` equals :func:`calibration_error_mg` of the recording.
    """

    def __init__(self, rate_hz, rows, before, after, finite=True):
        from accel_selfcal.core import kernels
        self.w, self.step = error_windows(rate_hz)
        self.maps = (before, after)
        self.finite = finite
        self.nk = kernels.compiled(rows) if kernels.supports(np.dtype(np.float64)) else None
        self.found_before, self.found_after = [np.zeros((0, 3))], [np.zeros((0, 3))]

    def block(self, raw):
        """Take the next block of samples (k, 3)."""
        before, after = self.maps
        keep = None if self.finite else np.isfinite(raw).all(axis=1)
        if self.nk is not None:
            found_after, found_before = _compiled_means(self.nk, raw, keep, self.w,
                                                        self.step, before, after)
        else:
            found_after, found_before = _block_means(
                raw if keep is None else raw[keep], None, before, after, self.w)
        self.found_after.append(found_after)
        self.found_before.append(found_before)

    def result(self):
        """Return ``(before mg, after mg, still windows)`` of the blocks taken."""
        return _errors(np.concatenate(self.found_before), np.concatenate(self.found_after))


def _map_args(cal):
    """Return a CalibrationMap as the compiled apply takes it: offset, sensitivity, matrix."""
    has_matrix = cal.matrix is not None
    return (np.asarray(cal.offset, dtype=np.float64),
            np.asarray(cal.sensitivity, dtype=np.float64),
            np.asarray(cal.matrix if has_matrix else np.eye(3), dtype=np.float64), has_matrix)


def _still_window_means(recording, before, after, keep, w, step):
    """Return the still windows' means ``(after (k, 3), before (k, 3))``: numpy, by chunk."""
    found_before, found_after = [np.zeros((0, 3))], [np.zeros((0, 3))]
    for lo in range(0, len(recording), step):
        block = np.asarray(recording.raw[lo:lo + step])
        temp = recording.temperature
        temp = None if temp is None else np.asarray(temp[lo:lo + step], np.float64)
        if keep is not None:
            block = block[keep[lo:lo + step]]
            temp = None if temp is None else temp[keep[lo:lo + step]]
        after_means, before_means = _block_means(block, temp, before, after, w)
        found_after.append(after_means)
        found_before.append(before_means)
    return np.concatenate(found_after), np.concatenate(found_before)


def _block_means(block, temp, before, after, w):
    """Return one block's still windows' means ``(after (k, 3), before (k, 3))`` (numpy)."""
    k = block.shape[0] // w
    if k == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    win = _apply(after, block[:k * w],
                 None if temp is None else temp[:k * w]).reshape(k, w, 3)
    mean = win.mean(axis=1)
    # the sd as np.std takes it (the same sum, mean, squares), the mean taken once
    dev = win - mean[:, None, :]
    np.multiply(dev, dev, out=dev)
    sd = np.sqrt(np.add.reduce(dev, axis=1) / w)
    del dev
    still = np.all(sd < STILL_SD_G, axis=1) & np.all(np.abs(mean) < 2.0, axis=1)
    return mean[still], before.apply(block[:k * w].reshape(k, w, 3)[still]
                                     .reshape(-1, 3)).reshape(-1, w, 3).mean(axis=1)
