"""The ZSTAR (STAR demo) serial protocol: commands, answer encoders and parsers.

Pure: no serial port, no ROS. The emulator builds every answer with the ``encode_*``
functions below and the driver decodes them with the parsers, so the two cannot drift.
See ``docs/zstar.md`` and ``docs/protocol.md``.

Framing of samples (``V``): ``x X y Y z Z``, six bytes, where X, Y, Z are binary and may
themselves equal ``x``, ``y`` or ``z``. :class:`FrameParser` accepts a frame only when all
three letters sit at their positions, and when several alignments are possible it takes
the earliest exact one.
"""
from dataclasses import dataclass
from typing import NamedTuple, Optional

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.errors import AccelSelfcalError
from accel_selfcal.core.units import G_RANGES

# -- commands (PC -> stick) --------------------------------------------------------------
CMD_HANDSHAKE = b'R'          #: answered ``N``; resets to 8-bit mode, debug off
CMD_EXT_HANDSHAKE = b'r'      #: answered ``Z`` (ZSTAR) or ``z`` (ZSTAR3, 16-bit mode on)
CMD_SAMPLE = b'V'             #: one sample, 6 bytes (9 in ZSTAR3 16-bit mode)
CMD_SAMPLE_BUTTONS = b'v'     #: one sample and the buttons, 8 bytes
CMD_FACTORY = b'K'            #: factory calibration, 9 bytes
CMD_GET_RANGE = b'G'          #: current g-range code, 1 byte
CMD_SET_RANGE = b'g'          #: followed by one digit '0'..'3'; no answer
CMD_INFO = b'I'               #: firmware text
CMD_DEBUG_ON = b'U'           #: debug text on
CMD_DEBUG_OFF = b'u'          #: debug text off
CMD_VENDOR_CAL = b'Q'         #: the vendor's own calibration (not used)

ANSWER_HANDSHAKE = b'N'
ANSWER_ZSTAR = b'Z'
ANSWER_ZSTAR3 = b'z'

#: Frame kinds: the poll command that asks for them and their length in bytes.
FRAME_SAMPLE = 'V'
FRAME_SAMPLE_BUTTONS = 'v'
FRAME_SAMPLE16 = 'V16'
FRAME_LENGTHS = {FRAME_SAMPLE: 6, FRAME_SAMPLE_BUTTONS: 8, FRAME_SAMPLE16: 9}
FACTORY_LENGTH = 9

# letter positions per frame kind: (offset, byte value)
_LETTERS = {
    FRAME_SAMPLE: ((0, 0x78), (2, 0x79), (4, 0x7A)),
    FRAME_SAMPLE_BUTTONS: ((0, 0x78), (2, 0x79), (4, 0x7A), (6, 0x62)),
    FRAME_SAMPLE16: ((0, 0x78), (3, 0x79), (6, 0x7A)),
}
_FACTORY_LETTERS = ((0, 0x58), (3, 0x59), (6, 0x5A))


class ProtocolError(AccelSelfcalError, ValueError):
    """An answer of the stick is malformed, or a value cannot be encoded."""


class Sample(NamedTuple):
    """One decoded sample: counts per axis (0..255, or 0..65535 in 16-bit mode)."""

    x: int
    y: int
    z: int
    buttons: Optional[int] = None

    @property
    def counts(self):
        """Return ``(x, y, z)``."""
        return (self.x, self.y, self.z)


@dataclass(frozen=True)
class FactoryCalibration:
    """The ``K`` answer: counts at 0 g and at 1 g per axis, as stored in the sensor's flash.

    Attributes
    ----------
    zero : tuple of 3 int
        Counts reading 0 g (x, y, z).
    one_g : tuple of 3 int
        Counts reading +1 g (x, y, z).
    """

    zero: tuple
    one_g: tuple

    @property
    def sensitivity(self):
        """Return counts per g per axis (``one_g - zero``)."""
        return tuple(float(b - a) for a, b in zip(self.zero, self.one_g))

    def is_valid(self):
        """Return True when every axis has a non-zero sensitivity (blank flash has not)."""
        return all(s != 0.0 for s in self.sensitivity)

    def as_list(self):
        """Return ``[offset_x, offset_y, offset_z, sens_x, sens_y, sens_z]`` (interfaces.md)."""
        return [float(v) for v in self.zero] + list(self.sensitivity)

    def to_calibration_map(self):
        """Return the :class:`CalibrationMap` of this answer (raises ValueError if invalid)."""
        return CalibrationMap.from_factory(self.zero, self.one_g)


# -- encoders (used by the emulator and by the tests) -----------------------------------
def _byte(value, name):
    value = int(value)
    if not 0 <= value <= 255:
        raise ProtocolError(f'{name} must be 0..255, got {value}')
    return value


def encode_sample(x, y, z):
    """Return the 6-byte ``V`` answer ``x X y Y z Z``."""
    return bytes((0x78, _byte(x, 'x'), 0x79, _byte(y, 'y'), 0x7A, _byte(z, 'z')))


def encode_sample_buttons(x, y, z, buttons=0):
    """Return the 8-byte ``v`` answer ``x X y Y z Z b B`` (buttons in the two low bits)."""
    return encode_sample(x, y, z) + bytes((0x62, _byte(buttons, 'buttons') & 0x03))


def encode_sample16(x, y, z):
    """Return the 9-byte ZSTAR3 16-bit ``V`` answer ``x XH XL y YH YL z ZH ZL``.

    The manuals do not state the byte order; this package uses big-endian (high byte
    first) in the emulator and the parser alike.
    """
    out = bytearray()
    for letter, value, name in ((0x78, x, 'x'), (0x79, y, 'y'), (0x7A, z, 'z')):
        value = int(value)
        if not 0 <= value <= 0xFFFF:
            raise ProtocolError(f'{name} must be 0..65535, got {value}')
        out += bytes((letter, value >> 8, value & 0xFF))
    return bytes(out)


def encode_factory(zero, one_g):
    """Return the 9-byte ``K`` answer ``X X0 X1 Y Y0 Y1 Z Z0 Z1``."""
    zero, one_g = list(zero), list(one_g)
    if len(zero) != 3 or len(one_g) != 3:
        raise ProtocolError('factory calibration needs 3 zero and 3 one-g counts')
    out = bytearray()
    for letter, a, b in zip((0x58, 0x59, 0x5A), zero, one_g):
        out += bytes((letter, _byte(a, 'zero'), _byte(b, 'one_g')))
    return bytes(out)


def encode_range(code, ascii_digit=True):
    """Return the 1-byte ``G`` answer for a g-select code 0..3 (ASCII digit or binary)."""
    code = int(code)
    if code not in G_RANGES:
        raise ProtocolError(f'g-range code must be 0..3, got {code}')
    return bytes((0x30 + code,)) if ascii_digit else bytes((code,))


def encode_set_range(code):
    """Return the ``g`` command with its ASCII digit for a g-select code 0..3."""
    return CMD_SET_RANGE + encode_range(code, ascii_digit=True)


def encode_info(text):
    """Return the ``I`` answer: ASCII text ended by CR LF."""
    return text.encode('ascii', errors='replace') + b'\r\n'


# -- parsers ----------------------------------------------------------------------------
def parse_range(answer):
    """Return the g-select code 0..3 of a ``G`` answer (ASCII digit or binary value).

    Raises
    ------
    ProtocolError
        When the answer is not exactly one byte in ``0..3`` or ``'0'..'3'``.
    """
    if isinstance(answer, int):
        answer = bytes((answer & 0xFF,))
    if len(answer) != 1:
        raise ProtocolError(f'G answer must be 1 byte, got {len(answer)}')
    value = answer[0]
    if value in G_RANGES:
        return value
    if 0x30 <= value <= 0x33:
        return value - 0x30
    raise ProtocolError(f'G answer {value:#04x} is neither 0..3 nor an ASCII digit 0..3')


def parse_factory(answer):
    """Return the :class:`FactoryCalibration` of an exact 9-byte ``K`` answer.

    Raises
    ------
    ProtocolError
        When the length or the ``X`` ``Y`` ``Z`` letters are wrong.
    """
    answer = bytes(answer)
    if len(answer) != FACTORY_LENGTH or not _letters_at(answer, 0, _FACTORY_LETTERS):
        raise ProtocolError(f'not a K answer: {answer!r}')
    return FactoryCalibration(zero=(answer[1], answer[4], answer[7]),
                              one_g=(answer[2], answer[5], answer[8]))


def find_factory(buffer):
    """Return ``(FactoryCalibration, end)`` for the earliest exact ``K`` frame, or None.

    ``end`` is the index just past the frame, so leftover bytes before it (an earlier
    answer, debug text) are skipped.
    """
    buffer = bytes(buffer)
    start = buffer.find(b'X')
    while 0 <= start <= len(buffer) - FACTORY_LENGTH:
        if _letters_at(buffer, start, _FACTORY_LETTERS):
            end = start + FACTORY_LENGTH
            return parse_factory(buffer[start:end]), end
        start = buffer.find(b'X', start + 1)
    return None


def parse_info(answer):
    """Return the ``I`` answer as one line of printable text (control bytes dropped)."""
    text = bytes(answer).decode('ascii', errors='replace')
    text = ''.join(ch if ch.isprintable() else ' ' for ch in text)
    return ' '.join(text.split())


def frame_at_end(buffer, kind=FRAME_SAMPLE):
    """Return the :class:`Sample` framed exactly by the last bytes of ``buffer``, or None.

    For a poll answer: the answer is the last thing the stick sends, so anchoring at the
    end survives leftovers before it (a late or cut earlier answer, garbage) that the
    stream rule (earliest exact frame) could misread. See docs/zstar.md.

    >>> frame_at_end(encode_sample(1, 2, 3)[:5] + encode_sample(4, 5, 6))
    Sample(x=4, y=5, z=6, buttons=None)
    """
    length = FRAME_LENGTHS[kind]
    if len(buffer) < length:
        return None
    start = len(buffer) - length
    if not _letters_at(buffer, start, _LETTERS[kind]):
        return None
    return FrameParser(kind)._decode(bytes(buffer[start:]))


def range_code_to_g(code):
    """Return the range in g (1.5, 2, 4, 6) of a g-select code."""
    return G_RANGES[int(code)][0]


def _letters_at(buf, start, letters):
    return all(buf[start + off] == val for off, val in letters)


class FrameParser:
    r"""Streaming parser of sample frames that resynchronises on the axis letters.

    Bytes are fed in any chunks; :meth:`feed` returns the samples completed so far.
    Rules: a frame is yielded only when every letter (``x`` ``y`` ``z``, and ``b`` for
    ``v`` frames) sits at its exact position; candidates are tried from the earliest
    ``x`` on, so of several possible alignments the earliest exact frame wins; bytes
    that cannot start a frame are discarded and counted; a partial frame whose letters
    so far are consistent is kept until more bytes arrive (or :meth:`reset`).

    Parameters
    ----------
    kind : str
        ``'V'`` (6-byte frames), ``'v'`` (8 bytes with buttons) or ``'V16'`` (ZSTAR3).

    Attributes
    ----------
    frames_ok : int
        Frames yielded.
    resyncs : int
        Times the stream lost framing (one or more bytes discarded between frames).
    bytes_discarded : int
        Bytes thrown away (not part of any yielded frame).

    Examples
    --------
    >>> p = FrameParser()
    >>> p.feed(b'\x01x\x80y\x78z')
    []
    >>> p.feed(b'\x97')
    [Sample(x=128, y=120, z=151, buttons=None)]
    >>> p.bytes_discarded, p.resyncs
    (1, 1)
    """

    def __init__(self, kind=FRAME_SAMPLE):
        if kind not in FRAME_LENGTHS:
            raise ValueError(f'frame kind must be one of {sorted(FRAME_LENGTHS)}, not {kind!r}')
        self.kind = kind
        self.frame_length = FRAME_LENGTHS[kind]
        self._letters = _LETTERS[kind]
        self._buf = bytearray()
        self._in_sync = True
        self.frames_ok = 0
        self.resyncs = 0
        self.bytes_discarded = 0

    @property
    def pending(self):
        """Return the number of buffered bytes (a partial frame)."""
        return len(self._buf)

    def reset(self):
        """Drop a buffered partial frame (counted as discarded); return how many bytes."""
        dropped = len(self._buf)
        if dropped:
            self._discard(dropped)
        return dropped

    def _discard(self, count):
        if count <= 0:
            return
        if self._in_sync:
            self.resyncs += 1
            self._in_sync = False
        self.bytes_discarded += count
        del self._buf[:count]

    def _consistent_prefix(self):
        n = len(self._buf)
        return all(self._buf[off] == val for off, val in self._letters if off < n)

    def feed(self, data):
        """Add bytes; return the list of :class:`Sample` completed by them."""
        self._buf += data
        out = []
        length = self.frame_length
        buf = self._buf
        while buf:
            if buf[0] != 0x78:
                nxt = buf.find(b'x')
                self._discard(nxt if nxt >= 0 else len(buf))
                continue
            if len(buf) < length:
                if self._consistent_prefix():
                    break
                nxt = buf.find(b'x', 1)
                self._discard(nxt if nxt >= 0 else len(buf))
                continue
            if _letters_at(buf, 0, self._letters):
                out.append(self._decode(buf))
                del buf[:length]
                self.frames_ok += 1
                self._in_sync = True
                continue
            nxt = buf.find(b'x', 1)
            self._discard(nxt if nxt >= 0 else len(buf))
        return out

    def _decode(self, buf):
        if self.kind == FRAME_SAMPLE:
            return Sample(buf[1], buf[3], buf[5])
        if self.kind == FRAME_SAMPLE_BUTTONS:
            return Sample(buf[1], buf[3], buf[5], buf[7] & 0x03)
        return Sample((buf[1] << 8) | buf[2], (buf[4] << 8) | buf[5], (buf[7] << 8) | buf[8])

    def stats(self):
        """Return the counters as a dict."""
        return {'frames_ok': self.frames_ok, 'resyncs': self.resyncs,
                'bytes_discarded': self.bytes_discarded}


# -- pairing an answer with its poll (docs/zstar.md "Pairing rule") ----------------------
#: Why a poll window yielded no sample.
PAIR_OK, PAIR_NONE, PAIR_AMBIGUOUS = 'ok', 'no_frame', 'ambiguous'


def _reads_as_cut_frame(tail, kind, first=0):
    """Return True when ``tail`` (one byte short of a frame) is a frame with a byte lost.

    ``first`` is the first lost position tried (1: not the leading letter, whose loss
    leaves the same values behind).
    """
    length = FRAME_LENGTHS[kind]
    letters = _LETTERS[kind]
    if len(tail) != length - 1:
        return False
    for lost in range(first, length):
        ok = True
        for off, val in letters:
            if off == lost:
                continue
            pos = off if off < lost else off - 1
            if tail[pos] != val:
                ok = False
                break
        if ok:
            return True
    return False


def pair_answer(window, kind=FRAME_SAMPLE):
    r"""Return ``(Sample or None, PAIR_*)`` for the bytes one poll's window received.

    Used with one poll outstanding and the link synchronised (nothing of an earlier poll
    can still arrive), the answer is the frame that ends the window: bytes before it are
    garbage. One thing stays ambiguous: when bytes precede the frame and the frame's last
    ``length - 1`` bytes also read as a frame that lost a byte after its leading letter,
    the "frame" may be a cut answer completed by a garbage byte in front of it (a sample
    the stick never sent: ``[120, B, C]`` from ``x A y B z C`` without ``A`` behind a
    garbage ``x``), so it is refused (``PAIR_AMBIGUOUS``).

    >>> pair_answer(b'\\x00\\x01' + encode_sample(1, 2, 3))
    (Sample(x=1, y=2, z=3, buttons=None), 'ok')
    >>> cut = encode_sample(9, 2, 3)[:1] + encode_sample(9, 2, 3)[2:]   # the 9 was lost
    >>> pair_answer(b'\x00x' + cut)   # garbage ending in 'x' completes it to (120, 2, 3)
    (None, 'ambiguous')
    """
    length = FRAME_LENGTHS[kind]
    sample = frame_at_end(window, kind)
    if sample is None:
        return None, PAIR_NONE
    if len(window) > length and _reads_as_cut_frame(bytes(window[-(length - 1):]), kind,
                                                    first=1):
        return None, PAIR_AMBIGUOUS
    return sample, PAIR_OK


def is_cut_answer(window, kind=FRAME_SAMPLE):
    """Return True when ``window`` ends in a frame with one byte lost (a damaged answer)."""
    length = FRAME_LENGTHS[kind]
    return len(window) >= length - 1 and _reads_as_cut_frame(bytes(window[-(length - 1):]),
                                                             kind)
