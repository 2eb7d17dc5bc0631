"""Rows of a delimited text file as the ``csv`` module splits them, with its limit said.

The ``csv`` module refuses a field over ``csv.field_size_limit()`` characters (128 KiB)
with ``_csv.Error``; here that is a :class:`RecordingError` naming the line (a recording's
cells are numbers and short labels: such a field is not one of its rows; issue 26 item 7).
"""
import csv
from pathlib import Path
from typing import Iterator

from accel_selfcal.recordings.common import RecordingError, StrPath
from accel_selfcal.recordings.compression import open_text


def too_long(path: StrPath, where: str = '') -> RecordingError:
    """Return the RecordingError of a field over the csv module's limit."""
    return RecordingError(f'{path}: {where}a field longer than {csv.field_size_limit()} '
                          'characters: not a row of a recording (cells are numbers or short '
                          'labels)')


def rows(path: Path, start: int, delim: str, enc: str) -> Iterator[tuple[int, list[str]]]:
    """Yield ``(line number, fields)`` of the data rows after line ``start`` (no comments)."""
    with open_text(path, enc) as handle:
        reader = csv.reader(handle, delimiter=delim)
        row_no = 0
        while True:
            try:
                row = next(reader)
            except StopIteration:
                return
            except csv.Error as exc:
                if 'field limit' in str(exc):
                    raise too_long(path, f'line {reader.line_num}: ') from None
                raise
            row_no += 1
            if row_no <= start + 1 or (len(row) <= 1 and not ''.join(row).strip()):
                continue   # a blank or whitespace-only line (',,,' is a row of empty cells)
            if row[0].lstrip().startswith('#'):
                continue
            yield row_no, row


def split(text: str, delim: str) -> list[str]:
    """Return the stripped fields of one line (``csv.Error`` past the field limit)."""
    return [f.strip() for f in next(csv.reader([text], delimiter=delim))]
