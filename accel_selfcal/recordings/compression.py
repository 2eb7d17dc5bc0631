"""Compressed text inputs: ``walk.csv.gz``, ``.xz``, ``.bz2`` and ``.zst`` read alike.

gzip, xz and bzip2 are Python's own modules; zstd is the ``zstandard`` package (installed
with ``mcap``). Damage inside a stream surfaces as a bad row or an early end; the CSV
reader then calls :func:`check_stream`, which reads the stream to its end and names the
damage, so the error is "damaged xz data", not a puzzling cell.
"""
import bz2
import gzip
import io
import lzma
import zlib
from pathlib import Path
from typing import Optional, TextIO, Union

from accel_selfcal.recordings.common import RecordingError

#: Compression suffixes read (a text file inside: ``walk.csv.xz``) -> the format's name.
COMPRESSIONS = {'.gz': 'gzip', '.xz': 'xz', '.bz2': 'bzip2', '.zst': 'zstd'}
#: Archive or compression suffixes that are not read, named in the error.
NOT_READ = {'.zip': 'zip', '.7z': '7-Zip', '.lz4': 'lz4'}
#: What :func:`open_binary` returns: a file, or a decompressor reading one.
BinaryStream = Union[io.BufferedReader, gzip.GzipFile, lzma.LZMAFile, bz2.BZ2File]


def _zstd_errors() -> tuple[type[Exception], ...]:
    try:
        import zstandard
    except ImportError:
        return ()
    return (zstandard.ZstdError,)


#: What a damaged stream raises while it is read (gzip.BadGzipFile is an OSError).
STREAM_ERRORS = (OSError, EOFError, zlib.error, lzma.LZMAError) + _zstd_errors()


def compression_of(path: Path) -> Optional[str]:
    """Return the compression of ``path`` by its suffix (``'gzip'``...) or None."""
    return COMPRESSIONS.get(path.suffix.lower())


def open_binary(path: Path) -> BinaryStream:
    """Open ``path`` for reading bytes, through its decompressor if its suffix names one."""
    kind = compression_of(path)
    if kind is None:
        return path.open('rb')
    if kind == 'gzip':
        return gzip.open(path, 'rb')
    if kind == 'xz':
        return lzma.open(path, 'rb')
    if kind == 'bzip2':
        return bz2.open(path, 'rb')
    try:
        import zstandard
    except ImportError:
        raise RecordingError(f'{path}: zstd-compressed text needs the zstandard package '
                             '(pip install zstandard)') from None
    return io.BufferedReader(zstandard.ZstdDecompressor().stream_reader(path.open('rb'),
                                                                        closefd=True))


def open_text(path: Path, enc: str) -> TextIO:
    """Open ``path`` as text in ``enc`` (rows as the csv module wants them)."""
    if compression_of(path) is None:
        return path.open(encoding=enc, newline='')
    return io.TextIOWrapper(open_binary(path), encoding=enc, newline='')


def check_stream(path: Path) -> None:
    """Raise RecordingError when the compressed stream at ``path`` is damaged."""
    try:
        with open_binary(path) as handle:
            while handle.read(1 << 20):
                pass
    except STREAM_ERRORS as exc:
        raise RecordingError(f'{path}: damaged {compression_of(path)} data ({exc})') from None
