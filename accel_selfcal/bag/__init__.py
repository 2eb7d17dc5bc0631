"""Bags: the package's only users of rosbags and mcap (see docs/bags.md).

:func:`write_recording` writes a :class:`~accel_selfcal.core.types.Recording` as a rosbag2
MCAP bag; :func:`read_recording` reads one back (a bag directory or a bare .mcap), fast;
:class:`BagWriter` writes serialized messages one by one (for record and replay).
Every failure to read or write is a :class:`BagError` (a ValueError).
"""
from accel_selfcal.bag.reader import read_metadata_records, read_recording
from accel_selfcal.bag.schema import BagError, CALIBRATION_RECORD, RECORDING_RECORD
from accel_selfcal.bag.writer import (add_metadata_records, BagWriter, calibration_record,
                                      write_recording)

__all__ = [
    'BagError',
    'BagWriter',
    'CALIBRATION_RECORD',
    'RECORDING_RECORD',
    'add_metadata_records',
    'calibration_record',
    'read_metadata_records',
    'read_recording',
    'write_recording',
]
