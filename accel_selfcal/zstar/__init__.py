"""The paper's sensor, the Freescale ZSTAR: protocol (pure), transport (pyserial), emulator.

Only :mod:`accel_selfcal.zstar.protocol` is re-exported here, so importing the package
does not import pyserial; see ``docs/zstar.md``.
"""
from accel_selfcal.zstar.protocol import (FactoryCalibration, FrameParser, ProtocolError,
                                          Sample)

__all__ = ['FactoryCalibration', 'FrameParser', 'ProtocolError', 'Sample']
