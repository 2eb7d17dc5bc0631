"""Tests of accel_selfcal.zstar.protocol: encoders, answer parsers, the FrameParser."""
import random

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.zstar import protocol as proto

LETTERS = (0x78, 0x79, 0x7A)


def oracle(stream, kind='V'):
    """Reference framing on a whole buffer: the earliest exact frame, then continue."""
    length = proto.FRAME_LENGTHS[kind]
    letters = proto._LETTERS[kind]
    out, i = [], 0
    while i + length <= len(stream):
        if all(stream[i + off] == val for off, val in letters):
            out.append((i, proto.FrameParser(kind)._decode(stream[i:i + length])))
            i += length
        else:
            i += 1
    return out


def feed_in_chunks(parser, stream, rng):
    out, i = [], 0
    while i < len(stream):
        n = rng.randint(1, 9)
        out += parser.feed(stream[i:i + n])
        i += n
    return out


def test_sample_roundtrip_including_letter_values():
    parser = proto.FrameParser()
    values = [(0x78, 0x79, 0x7A), (0x7A, 0x78, 0x78), (0, 255, 128), (0x79, 0x79, 0x79)]
    stream = b''.join(proto.encode_sample(*v) for v in values)
    assert [s.counts for s in parser.feed(stream)] == values
    assert parser.stats() == {'frames_ok': 4, 'resyncs': 0, 'bytes_discarded': 0}


def test_buttons_and_16bit_frames():
    p8 = proto.FrameParser('v')
    s = p8.feed(proto.encode_sample_buttons(1, 2, 3, buttons=0xFF))
    assert s == [proto.Sample(1, 2, 3, 3)]
    p16 = proto.FrameParser('V16')
    frame = proto.encode_sample16(0x7879, 0x7A00, 65535)
    assert len(frame) == 9
    assert p16.feed(frame) == [proto.Sample(0x7879, 0x7A00, 65535)]


def test_encoders_reject_out_of_range():
    with pytest.raises(proto.ProtocolError):
        proto.encode_sample(256, 0, 0)
    with pytest.raises(proto.ProtocolError):
        proto.encode_sample16(0, -1, 0)
    with pytest.raises(proto.ProtocolError):
        proto.encode_range(4)
    with pytest.raises(ValueError):
        proto.FrameParser('W')


def test_garbage_prefix_and_split_frame_resync():
    parser = proto.FrameParser()
    frame = proto.encode_sample(0x78, 0x7A, 0x79)
    out = parser.feed(b'\x00zy' + frame[:3])
    assert out == []
    out = parser.feed(frame[3:] + b'\x01' + proto.encode_sample(5, 6, 7))
    assert [s.counts for s in out] == [(0x78, 0x7A, 0x79), (5, 6, 7)]
    assert parser.bytes_discarded == 4
    assert parser.resyncs == 2
    assert parser.pending == 0


def test_cut_answer_then_reset_drops_it():
    parser = proto.FrameParser()
    assert parser.feed(proto.encode_sample(1, 2, 3)[:5]) == []
    assert parser.pending == 5
    assert parser.reset() == 5
    assert parser.feed(proto.encode_sample(4, 5, 6)) == [proto.Sample(4, 5, 6)]
    assert parser.bytes_discarded == 5


def test_earliest_exact_frame_wins_over_the_true_one():
    # A cut answer directly followed by a full one frames exactly at the earlier
    # alignment: the parser cannot know; the driver resets between polls (docs/zstar.md).
    stream = proto.encode_sample(1, 2, 3)[:5] + proto.encode_sample(4, 5, 6)
    assert proto.FrameParser().feed(stream)[0] == proto.Sample(1, 2, 0x78)


def test_range_answer_ascii_and_binary():
    for code in range(4):
        assert proto.parse_range(proto.encode_range(code, ascii_digit=True)) == code
        assert proto.parse_range(proto.encode_range(code, ascii_digit=False)) == code
        assert proto.parse_range(code) == code
    for bad in (b'4', b'\x04', b'', b'22', b'N'):
        with pytest.raises(proto.ProtocolError):
            proto.parse_range(bad)
    assert proto.encode_set_range(2) == b'g2'
    assert proto.range_code_to_g(2) == 4.0


def test_factory_roundtrip_and_map():
    zero, one = (126, 130, 124), (149, 152, 148)
    answer = proto.encode_factory(zero, one)
    fc = proto.parse_factory(answer)
    assert fc.zero == zero and fc.one_g == one
    assert fc.as_list() == [126.0, 130.0, 124.0, 23.0, 22.0, 24.0]
    expected = CalibrationMap.from_factory(zero, one)
    got = fc.to_calibration_map()
    assert np.allclose(got.offset, expected.offset)
    assert np.allclose(got.sensitivity, expected.sensitivity)
    found, end = proto.find_factory(b'xNX\x00' + answer + b'zz')
    assert found == fc and end == 4 + 9
    assert proto.find_factory(answer[:8]) is None
    with pytest.raises(proto.ProtocolError):
        proto.parse_factory(b'A' + answer[1:])
    blank = proto.parse_factory(proto.encode_factory((255,) * 3, (255,) * 3))
    assert not blank.is_valid()
    with pytest.raises(ValueError):
        blank.to_calibration_map()


def test_info_text_is_cleaned():
    assert proto.parse_info(b'ZSTAR  v1.2\r\n\x00\xffbuild 5\r\n') == 'ZSTAR v1.2 \ufffdbuild 5'
    assert proto.parse_info(proto.encode_info('hello')) == 'hello'


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=80), st.lists(st.integers(1, 12), max_size=20))
def test_chunking_never_changes_the_result(stream, cuts):
    whole = proto.FrameParser().feed(stream)
    parser, out, i = proto.FrameParser(), [], 0
    for n in cuts + [len(stream)]:
        out += parser.feed(stream[i:i + n])
        i += n
    assert out == whole
    assert parser.bytes_discarded + 6 * parser.frames_ok + parser.pending == len(stream)


def _random_stream(rng, kind):
    """Frames, cut frames, letter-rich garbage and lone letters, mixed."""
    encode = {'V': lambda v: proto.encode_sample(*v),
              'v': lambda v: proto.encode_sample_buttons(*v, rng.randrange(4)),
              'V16': lambda v: proto.encode_sample16(*(c * 257 for c in v))}[kind]
    pool = list(LETTERS) + [0x62, 0x00, 0xFF, 0x80]
    parts = []
    for _ in range(rng.randint(0, 8)):
        r = rng.random()
        values = tuple(rng.choice(pool) if rng.random() < 0.4 else rng.randrange(256)
                       for _ in range(3))
        frame = encode(values)
        if r < 0.5:
            parts.append(frame)
        elif r < 0.7:
            cut = rng.randrange(len(frame))
            parts.append(frame[:cut] + frame[cut + 1:])
        else:
            junk = [rng.choice(pool) if rng.random() < 0.5 else rng.randrange(256)
                    for _ in range(rng.randint(1, 6))]
            parts.append(bytes(junk))
    return b''.join(parts)


@pytest.mark.parametrize('kind', ['V', 'v', 'V16'])
def test_fuzz_every_sample_was_framed_exactly(kind):
    rng = random.Random(20261214)
    length = proto.FRAME_LENGTHS[kind]
    cases = 4000
    for _ in range(cases):
        stream = _random_stream(rng, kind)
        parser = proto.FrameParser(kind)
        out = feed_in_chunks(parser, stream, rng)
        expected = oracle(stream, kind)
        assert out == [s for _, s in expected]
        for pos, _ in expected:   # every yielded sample sits on exact letters
            assert all(stream[pos + off] == val for off, val in proto._LETTERS[kind])
        accounted = parser.bytes_discarded + length * parser.frames_ok + parser.pending
        assert accounted == len(stream)
        assert parser.frames_ok == len(out)


def test_clean_frames_with_letter_free_garbage_are_all_recovered():
    rng = random.Random(7)
    parser = proto.FrameParser()
    values, stream = [], bytearray()
    non_letters = [b for b in range(256) if b not in (0x78,)]
    for _ in range(500):
        v = tuple(rng.randrange(256) for _ in range(3))
        values.append(v)
        if rng.random() < 0.3:
            stream += bytes(rng.choice(non_letters) for _ in range(rng.randint(1, 5)))
        stream += proto.encode_sample(*v)
    out = feed_in_chunks(parser, bytes(stream), rng)
    assert [s.counts for s in out] == values


def test_frame_at_end_anchors_on_the_last_bytes():
    good = proto.encode_sample(4, 5, 0x78)
    assert proto.frame_at_end(proto.encode_sample(1, 2, 3)[:5] + good) == proto.Sample(4, 5, 0x78)
    assert proto.frame_at_end(b'\x00garbage' + good) == proto.Sample(4, 5, 0x78)
    assert proto.frame_at_end(good + b'\x00') is None
    assert proto.frame_at_end(good[:5]) is None
    frame_v = proto.encode_sample_buttons(9, 8, 7, 1)
    assert proto.frame_at_end(b'x' + frame_v, 'v') == proto.Sample(9, 8, 7, 1)
