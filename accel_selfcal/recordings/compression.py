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
from typing import Any, Optional, TextIO, Union

from accel_selfcal.recordings.common import RecordingError

#: Compression suffixes read (a text file inside: ``walk.csv.xz``) -> the format's name.
COMPRESSIONS = {'.gz': 'gzip', '.xz': 'xz', '.bz2': 'bzip2', '.zst': 'zstd'}
#: Archive or compression suffixes that are not read, named in the error.
NOT_READ = {'.zip': 'zip', '.7z': '7-Zip', '.lz4': 'lz4'}
#: What :func:`open_binary` returns: a file, or a decompressor reading one.
BinaryStream = Union['io.BufferedReader[Any]', gzip.GzipFile, lzma.LZMAFile, bz2.BZ2File]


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
    disk = path.open('rb')
    reader = io.BufferedReader(_ZstdFrames(disk, zstandard), buffer_size=1 << 16)
    reader.fileobj = disk   # type: ignore[attr-defined]  # the bytes read from the disk
    return reader


class _ZstdFrames(io.RawIOBase):
    """The zstd frames of a file one after another; a file ending inside a frame is an error.

    zstandard's ``stream_reader`` ends without an error where a cut file ends, so a file
    cut short would read as a shorter recording (silent data loss); gzip, xz and bzip2
    raise EOFError there, and so does this reader (each frame's end is checked).
    """

    def __init__(self, disk, zstandard):
        self._disk = disk
        self._zstd = zstandard
        self._frame = None   # the decompressor of the frame being read
        self._out = memoryview(b'')
        self._ahead = b''    # bytes read past a frame's end: the next frame's start

    def readable(self):
        """Return True (a reader)."""
        return True

    def readinto(self, buffer):
        """Fill ``buffer`` with decompressed bytes; return how many (0 at the end)."""
        while not self._out:
            data = self._ahead or self._disk.read(1 << 17)
            self._ahead = b''
            if not data:
                if self._frame is not None and not self._frame.eof:
                    raise EOFError('Compressed file ended before the end-of-stream marker '
                                   'was reached')
                return 0
            if self._frame is None or self._frame.eof:
                self._frame = self._zstd.ZstdDecompressor().decompressobj()
            self._out = memoryview(self._frame.decompress(data))
            if self._frame.eof:
                self._ahead = self._frame.unused_data
        n = min(len(buffer), len(self._out))
        buffer[:n] = self._out[:n]
        self._out = self._out[n:]
        return n

    def close(self):
        """Close the file."""
        self._disk.close()
        super().close()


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
