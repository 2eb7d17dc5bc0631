"""The serial port: the only module of accel_selfcal that imports pyserial.

Every failure (open, read, write, a vanished device) is raised as :class:`TransportError`
so the driver has one thing to catch before it reconnects.
"""
import select
import time

import serial

from accel_selfcal.core.errors import AccelSelfcalError


class TransportError(AccelSelfcalError):
    """The port could not be opened, or failed while in use (device gone)."""


class SerialTransport:
    """A serial port opened by device path or pyserial URL, read with timeouts.

    Parameters
    ----------
    port : str
        A device path (``/dev/ttyACM0``, a udev symlink, a pty) or a pyserial URL
        (``loop://``, ``socket://host:port``, ``rfc2217://...``).
    baud : int
        Baud rate (USB CDC ignores it; kept for real UARTs).

    Examples
    --------
    >>> t = SerialTransport('loop://')
    >>> t.open()
    >>> t.write(b'xAyBzC')
    >>> t.read(timeout=0.5)
    b'xAyBzC'
    >>> t.close()
    """

    def __init__(self, port, baud=115200):
        if not isinstance(port, str) or not port:
            raise ValueError(f'port must be a non-empty string, got {port!r}')
        self.port = port
        self.baud = int(baud)
        self._ser = None
        self._fd = None

    @property
    def is_open(self):
        """Return True while the port is open."""
        return self._ser is not None

    def open(self):
        """Open the port (non-blocking reads); raise TransportError on failure."""
        self.close()
        try:
            self._ser = serial.serial_for_url(self.port, baudrate=self.baud, timeout=0,
                                              write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._ser = None
            raise TransportError(f'cannot open {self.port}: {exc}') from None
        try:
            self._fd = self._ser.fileno()
        except (AttributeError, NotImplementedError, OSError, ValueError):
            self._fd = None

    def close(self):
        """Close the port (never raises)."""
        ser, self._ser, self._fd = self._ser, None, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # noqa: BLE001  closing a vanished device may fail any way
                pass

    def _check(self):
        if self._ser is None:
            raise TransportError(f'{self.port} is not open')
        return self._ser

    def write(self, data):
        """Write all of ``data``; raise TransportError on failure."""
        ser = self._check()
        try:
            ser.write(bytes(data))
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f'write to {self.port} failed: {exc}') from None

    def read_available(self):
        """Return whatever bytes are waiting, without blocking (maybe ``b''``)."""
        ser = self._check()
        try:
            waiting = ser.in_waiting
            return ser.read(waiting) if waiting else b''
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f'read from {self.port} failed: {exc}') from None

    def read(self, timeout=0.0):
        """Return the bytes available (waiting up to ``timeout`` s for one), or ``b''``."""
        ser = self._check()
        deadline = time.monotonic() + max(0.0, float(timeout))
        while True:
            data = self.read_available()
            if data:
                return data
            left = deadline - time.monotonic()
            if left <= 0.0:
                return b''
            if self._fd is not None:
                try:
                    ready, _, _ = select.select([self._fd], [], [], left)
                except (OSError, ValueError) as exc:
                    raise TransportError(f'{self.port} failed: {exc}') from None
                if ready:
                    try:
                        data = ser.read(max(1, ser.in_waiting))
                    except (serial.SerialException, OSError) as exc:
                        raise TransportError(f'read from {self.port} failed: {exc}') from None
                    if data:
                        return data
            else:
                time.sleep(min(left, 0.001))

    def flush_input(self):
        """Discard pending input; return how many bytes were dropped."""
        dropped = 0
        while True:
            data = self.read_available()
            if not data:
                return dropped
            dropped += len(data)

    def __enter__(self):
        """Open the port."""
        self.open()
        return self

    def __exit__(self, *exc):
        """Close the port."""
        self.close()
