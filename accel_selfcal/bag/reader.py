"""Read a bag (rosbag2 directory or bare .mcap) into a Recording, fast.

rosbags iterates the raw records (no per-message deserialization); the Imu topics are
decoded in blocks with numpy (:func:`accel_selfcal.bag.schema.decode_imu_block`), and
only what that layout does not cover (another endianness, a malformed message) goes
through rosbags' deserializer. A bare .mcap that rosbags cannot open (another recorder's
file) is read with the mcap library, which also reads the MCAP metadata records.
"""
import json
import os
from pathlib import Path
import struct
import zlib

import numpy as np

from accel_selfcal.bag import schema
from accel_selfcal.bag.schema import BagError
from accel_selfcal.bag.writer import typestore
from accel_selfcal.core.calibration import CalibrationMap
from accel_selfcal.core.gravity.temperature import temperature_at
from accel_selfcal.core.types import Recording
from accel_selfcal.progress import Progress

_PROGRESS_STEP = 8192
#: Decompressed chunk bytes (fast path) or messages (iterating) decoded at a time.
_BATCH_BYTES = 64 * 1024 * 1024
_BATCH_MESSAGES = 262_144
_DEFAULT_RATE_HZ = 20.0


def read_recording(path, progress=False, fast=True):
    """Return the Recording stored in a bag.

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag directory or a bare .mcap file.
    progress : bool or None
        Draw a progress bar on standard error: False never, True always, None when
        standard error is a terminal.
    fast : bool
        Read an indexed MCAP file with numpy (:class:`IndexedMcap`); False always iterates
        the messages with rosbags (the same result, slower: for comparison).

    Returns
    -------
    Recording
        ``t_ns`` are the header stamps of ``/accel/raw`` in bag order; ``raw`` is uint8
        when every value is an integer in 0..255, else float64. ``truth_g``, ``labels``,
        ``factory``, ``calibrated`` and ``active`` are filled where the bag has them and
        they pair with the raw samples (truth and calibrated by stamp, active by order
        with calibrated; see docs/bags.md). ``meta`` holds ``source``, ``frame_id``,
        ``topics`` (message counts), ``dropped`` (undecodable messages per topic),
        ``reader`` (which path read it), the MCAP metadata records (``mcap_metadata``)
        and the recording's own meta.

    Raises
    ------
    BagError
        When the bag is missing, unreadable, or has no ``/accel/raw``.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'no bag at {path}')
    for file in ([path] if not path.is_dir() else sorted(path.glob('*.mcap'))
                 + sorted(path.glob('*.db3'))):
        if file.exists() and not file.is_file():   # a FIFO or a device: reading would block
            raise BagError(f'{file} is not a regular file')
        if file.suffix == '.mcap':
            check_mcap_crcs(file)
    records = read_metadata_records(path)
    data = None
    source = None
    mcap_file = _indexed_mcap_file(path) if fast else None
    counted = None   # messages per topic by the MCAP summary's statistics, where read
    if mcap_file is not None:
        try:
            source = IndexedMcap(mcap_file)
        except _NotIndexed:
            source = None
    if source is not None:
        counted = dict(source.counts)
        try:
            topics = _find_topics(source, path)
            data = _read_topics(source, topics, path, progress, counted)
        except _NotIndexed:
            data = None
        finally:
            source.close()
    if data is None:
        source = _open_source(path)
        if counted is None and isinstance(source, _McapSource):
            counted = dict(source.counts)
        try:
            topics = _find_topics(source, path)
            data = _read_topics(source, topics, path, progress, counted)
        finally:
            source.close()
    return _assemble(path, topics, data, records, source)


def _read_topics(source, topics, path, progress, counted=None):
    """Return {key: decoded topic}, decoding batch by batch (memory stays bounded).

    ``counted``: messages per topic by the file's own statistics (an MCAP summary); a
    reader that yields fewer (a damaged index hid a chunk) is a BagError. A rosbag2
    directory's metadata.yaml is not such a count: it is written apart from the data.
    """
    total = sum(source.counts.get(t, 0) for t in topics.values())
    collectors = {topic: _collector(source.types.get(topic)) for topic in topics.values()}
    read = dict.fromkeys(topics.values(), 0)
    try:
        with Progress(total, f'reading {path.name}', enabled=progress) as bar:
            for topic, batch in source.batches(list(topics.values()), bar):
                collectors[topic].add(batch)
                read[topic] += len(batch)
    except (BagError, _NotIndexed):
        raise
    except Exception as exc:  # the storage layer's own errors: corrupt chunks and the like
        raise BagError(f'{path}: unreadable bag ({type(exc).__name__}: {exc})') from None
    for topic, n in read.items():   # a damaged index can hide whole chunks from a reader
        if counted is not None and n < counted.get(topic, 0):
            raise BagError(f'{path}: {topic}: {n} messages could be read of the '
                           f'{counted[topic]} the bag counts (the file is damaged)')
    return {key: collectors[topic].result() for key, topic in topics.items()}


class Group:
    """Messages of one size inside one buffer: ``buf[starts[j]:starts[j] + size]``.

    ``idx`` are their positions in bag order.
    """

    __slots__ = ('idx', 'buf', 'starts', 'size')

    def __init__(self, idx, buf, starts, size):
        self.idx = np.asarray(idx, dtype=np.int64)
        self.buf = buf
        self.starts = np.asarray(starts, dtype=np.int64)
        self.size = int(size)

    def row(self, j):
        """Return message ``j`` of the group as bytes."""
        start = int(self.starts[j])
        return self.buf[start:start + self.size].tobytes()


class Serialized:
    """The serialized messages of one topic, in bag order, grouped by size.

    Attributes
    ----------
    stamps : ndarray of int64, shape (N,)
        Bag (log) time of each message.
    groups : list of Group
    """

    def __init__(self, stamps, groups):
        self.stamps = np.asarray(stamps, dtype=np.int64)
        self.groups = groups

    @classmethod
    def empty(cls):
        """Return a topic without messages."""
        return cls(np.zeros(0, np.int64), [])

    @classmethod
    def from_bytes(cls, datas, stamps):
        """Group a list of serialized messages by size (one join per size)."""
        n = len(datas)
        if n == 0:
            return cls.empty()
        lengths = np.fromiter(map(len, datas), dtype=np.int64, count=n)
        sizes = np.unique(lengths)
        groups = []
        for size in sizes:
            if len(sizes) == 1:
                idx = np.arange(n)
                buf = b''.join(datas)
            else:
                idx = np.flatnonzero(lengths == size)
                buf = b''.join([datas[i] for i in idx])
            groups.append(Group(idx, np.frombuffer(buf, dtype=np.uint8),
                                np.arange(idx.size, dtype=np.int64) * int(size), size))
        return cls(stamps, groups)

    def __len__(self):
        """Return the number of messages."""
        return int(self.stamps.shape[0])

    def datas(self):
        """Return the messages as a list of bytes, in bag order."""
        out = [b''] * len(self)
        for group in self.groups:
            for j, i in enumerate(group.idx.tolist()):
                out[i] = group.row(j)
        return out


_MCAP_MAGIC = b'\x89MCAP0\r\n'
_FOOTER = 1 + 8 + 8 + 8 + 4     # opcode, length, summary start, summary offset start, crc
_DATA_END = 1 + 8 + 4           # opcode, length, data section crc


def check_mcap_crcs(file):
    """Check an MCAP file's data-section and summary CRCs where the writer stored them.

    The data section holds the metadata records (``true_calibration``, the recording's
    rate...), which no chunk CRC covers: one changed byte there would change the numbers
    an evaluation is judged by. A file written with the CRCs (accel_selfcal writes them)
    is checked whole; a CRC of 0 (the writer computed none) checks nothing, and a file
    without a footer is left to the readers (which say what they find).

    Raises
    ------
    BagError
        When a stored CRC does not match, or the footer points at no data end.
    """
    size = os.path.getsize(file)
    if size < 2 * len(_MCAP_MAGIC) + _DATA_END + _FOOTER:
        return
    with open(file, 'rb') as handle:
        handle.seek(size - len(_MCAP_MAGIC) - _FOOTER)
        tail = handle.read(_FOOTER + len(_MCAP_MAGIC))
        if tail[_FOOTER:] != _MCAP_MAGIC or tail[0] != 0x02 or \
                struct.unpack_from('<Q', tail, 1)[0] != _FOOTER - 9:
            return   # no footer: a truncated file, for the readers to refuse or read
        summary_start, _, summary_crc = struct.unpack_from('<QQI', tail, 9)
        footer = size - len(_MCAP_MAGIC) - _FOOTER
        if not 0 <= summary_start <= footer:
            raise BagError(f'{file}: the MCAP footer points outside the file (damaged)')
        if summary_crc and summary_start and \
                _crc_of(handle, summary_start, footer + _FOOTER - 4) != summary_crc:
            raise BagError(f'{file}: the MCAP summary fails its CRC check (the file is '
                           'damaged)')
        end = (summary_start or footer) - _DATA_END
        if end < len(_MCAP_MAGIC):
            raise BagError(f'{file}: no MCAP data end record (the file is damaged)')
        handle.seek(end)
        record = handle.read(_DATA_END)
        if record[0] != 0x0F or struct.unpack_from('<Q', record, 1)[0] != 4:
            raise BagError(f'{file}: no MCAP data end record where the footer says (the '
                           'file is damaged)')
        (data_crc,) = struct.unpack_from('<I', record, 9)
        if data_crc and _crc_of(handle, 0, end) != data_crc:
            raise BagError(f'{file}: the MCAP data section (messages and metadata records) '
                           'fails its CRC check (the file is damaged)')


def _crc_of(handle, start, stop):
    handle.seek(start)
    crc, left = 0, stop - start
    while left > 0:
        block = handle.read(min(left, 1 << 22))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def read_metadata_records(path):
    """Return the MCAP metadata records of a bag: {name: {key: value}} ({} if none).

    ``path`` is a bag directory (every .mcap in it is read) or a bare .mcap; storage
    other than MCAP has no such records and gives {}.
    """
    from mcap.reader import make_reader

    path = Path(path)
    files = sorted(path.glob('*.mcap')) if path.is_dir() else [path]
    out = {}
    for file in files:
        if file.suffix != '.mcap':
            continue
        try:
            with open(file, 'rb') as handle:
                for record in make_reader(handle).iter_metadata():
                    out[record.name] = dict(record.metadata)
        except Exception:  # a damaged summary must not hide the messages
            continue
    return out


# -- sources ------------------------------------------------------------------------------
class _NotIndexed(Exception):
    """The fast path cannot read this file: use an iterating source instead."""


def _indexed_mcap_file(path):
    """Return the one .mcap holding the bag at ``path`` (a bare file or a bag directory)."""
    if path.is_file():
        return path if path.suffix == '.mcap' else None
    files = sorted(path.glob('*.mcap'))
    if len(files) == 1 and (path / 'metadata.yaml').is_file():
        return files[0]
    return None


class IndexedMcap:
    """Read whole topics of an indexed, chunked MCAP file with numpy (the fast path).

    The mcap library reads the summary (schemas, channels, statistics, chunk indexes);
    each chunk is then decompressed once and its Message Index records give the offset of
    every message of the wanted channels, so the messages of one size are gathered into
    rows of bytes by one numpy fancy index: no per-message Python at all. Anything
    unexpected (no summary, no index, counts that do not add up) raises _NotIndexed and
    the caller reads the file another way. A chunk whose records fail the CRC the writer
    stored is a damaged file: BagError (as rosbags' reader answers it).
    """

    _MESSAGE = 0x05
    _INDEX = 0x07
    _HEADER = 31  # opcode 1 + length 8 + channel 2 + sequence 4 + log time 8 + publish 8

    def __init__(self, path):
        from mcap.reader import make_reader
        self.path = path
        self.handle = open(path, 'rb')
        try:
            summary = make_reader(self.handle).get_summary()
        except Exception:
            self.handle.close()
            raise _NotIndexed('no readable summary') from None
        if summary is None or summary.statistics is None or not summary.chunk_indexes:
            self.handle.close()
            raise _NotIndexed('no summary, statistics or chunk index')
        self.summary = summary
        self.types = {}
        self.counts = {}
        self._channels = {}
        for cid, chan in summary.channels.items():
            sch = summary.schemas.get(chan.schema_id)
            self.types[chan.topic] = sch.name if sch is not None else ''
            self.counts[chan.topic] = (self.counts.get(chan.topic, 0)
                                       + summary.statistics.channel_message_counts.get(cid, 0))
            self._channels.setdefault(chan.topic, []).append(cid)

    def batches(self, topics, bar):
        """Yield ``(topic, Serialized)`` batch by batch (about 64 MB of chunks each)."""
        wanted = {cid: topic for topic in topics for cid in self._channels.get(topic, [])}
        got = dict.fromkeys(topics, 0)
        parts = {topic: [] for topic in topics}  # topic -> [(log_times, offsets, lo, hi)]
        chunks = []
        base = 0
        indexes = sorted(self.summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        for n, index in enumerate(indexes):
            cids = [cid for cid in index.message_index_offsets if cid in wanted]
            if cids:
                chunk, blob = self._load(index)
                chunks.append(chunk)
                for cid in cids:
                    times, offsets = self._message_index(blob, index, cid)
                    parts[wanted[cid]].append((times, offsets + base, base, base + chunk.size,
                                               cid))
                    got[wanted[cid]] += times.shape[0]
                    bar.update(times.shape[0])
                base += chunk.size
            if chunks and (base >= _BATCH_BYTES or n == len(indexes) - 1):
                # One buffer per batch: a topic's messages of one size are one group.
                buf = np.concatenate(chunks) if len(chunks) > 1 else chunks[0]
                for topic in topics:
                    if parts[topic]:
                        yield topic, self._gather(parts[topic], buf)
                parts = {topic: [] for topic in topics}
                chunks = []
                base = 0
        for topic in topics:
            expected = self.counts.get(topic, 0)
            if got[topic] != expected:
                raise _NotIndexed(f'{topic}: {got[topic]} indexed of {expected} messages')

    def _load(self, index):
        """Return (decompressed records of the chunk, bytes of its message indexes)."""
        self.handle.seek(index.chunk_start_offset)
        blob = self.handle.read(index.chunk_length + index.message_index_length)
        if len(blob) != index.chunk_length + index.message_index_length or blob[0] != 0x06:
            raise _NotIndexed('chunk index points at no chunk')
        pos = 9 + 8 + 8 + 8  # opcode, length, start, end, uncompressed size; then the crc
        (crc,) = struct.unpack_from('<I', blob, pos)
        pos += 4
        (name_len,) = struct.unpack_from('<I', blob, pos)
        compression = blob[pos + 4:pos + 4 + name_len].decode()
        pos += 4 + name_len
        (size,) = struct.unpack_from('<Q', blob, pos)
        data = blob[pos + 8:pos + 8 + size]
        if compression == 'zstd':
            import zstandard
            data = zstandard.ZstdDecompressor().decompress(
                data, max_output_size=index.uncompressed_size)
        elif compression == 'lz4':
            import lz4.frame
            data = lz4.frame.decompress(data)
        elif compression:
            raise _NotIndexed(f'chunk compression {compression!r}')
        if len(data) != index.uncompressed_size:
            raise _NotIndexed('chunk size mismatch')
        if crc and zlib.crc32(data) != crc:   # 0: the writer computed none
            raise BagError(f'{self.path}: the chunk at byte {index.chunk_start_offset} fails '
                           'its CRC check (the file is damaged)')
        return np.frombuffer(data, dtype=np.uint8), blob

    def _message_index(self, blob, index, cid):
        pos = index.message_index_offsets[cid] - index.chunk_start_offset
        if blob[pos] != self._INDEX:
            raise _NotIndexed('message index offset points at no message index')
        (n_bytes,) = struct.unpack_from('<I', blob, pos + 11)
        entries = np.frombuffer(blob, dtype='<u8', count=n_bytes // 8, offset=pos + 15)
        return entries[0::2].astype(np.int64), entries[1::2].astype(np.int64)

    def _gather(self, parts, buf):
        if not parts:
            return Serialized.empty()
        times = np.concatenate([p[0] for p in parts])
        offsets = np.concatenate([p[1] for p in parts])
        # each message's chunk bounds and channel, from its part's (one per chunk)
        sizes = [p[0].shape[0] for p in parts]
        low, high, cids = (np.repeat(np.array(col, dtype=np.int64), sizes)
                           for col in zip(*(p[2:5] for p in parts)))
        k = times.shape[0]
        rank = np.empty(k, dtype=np.int64)
        order = np.argsort(times, kind='stable')
        rank[order] = np.arange(k)
        if k == 0:
            return Serialized(times, [])
        if (np.any(offsets < low) or np.any(offsets + self._HEADER > high)
                or np.any(buf[offsets] != self._MESSAGE)):
            raise _NotIndexed('message index points at no message')
        # the index is outside the chunk's CRC: each message must be what it says
        channel = schema._take(buf, offsets, 9, 2).view('<u2').reshape(k)
        log_time = schema._take(buf, offsets, 15, 8).view('<u8').reshape(k)
        if np.any(channel != cids) or np.any(log_time.astype(np.int64) != times):
            raise _NotIndexed('message index disagrees with its messages')
        lengths = schema._take(buf, offsets, 1, 8).view('<u8').reshape(k)
        sizes = lengths.astype(np.int64) - (self._HEADER - 9)
        if np.any(sizes < 0) or np.any(offsets + self._HEADER + sizes > high):
            raise _NotIndexed('message runs past its chunk')
        groups = []
        for size in np.unique(sizes):
            sel = np.flatnonzero(sizes == size)
            groups.append(Group(rank[sel], buf, offsets[sel] + self._HEADER, size))
        return Serialized(times[order], groups)

    def close(self):
        self.handle.close()


class _Iterating:
    """batches() over a source's messages(): one Python step per message."""

    def batches(self, topics, bar):
        """Yield ``(topic, Serialized)`` every ``_BATCH_MESSAGES`` messages."""
        datas = {topic: [] for topic in topics}
        stamps = {topic: [] for topic in topics}
        pending = 0
        held = 0
        for topic, stamp, data in self.messages(topics):
            datas[topic].append(data)
            stamps[topic].append(stamp)
            pending += 1
            held += 1
            if pending == _PROGRESS_STEP:
                bar.update(pending)
                pending = 0
            if held == _BATCH_MESSAGES:
                yield from self._flush(datas, stamps)
                held = 0
        bar.update(pending)
        yield from self._flush(datas, stamps)

    @staticmethod
    def _flush(datas, stamps):
        for topic in datas:
            if datas[topic]:
                yield topic, Serialized.from_bytes(datas[topic], stamps[topic])
                datas[topic], stamps[topic] = [], []


class _RosbagsSource(_Iterating):
    def __init__(self, path):
        from rosbags.highlevel import AnyReader
        self.reader = AnyReader([path], default_typestore=typestore())
        self.reader.open()
        self.types = {}
        self.counts = {}
        for conn in self.reader.connections:
            self.types[conn.topic] = conn.msgtype
            self.counts[conn.topic] = self.counts.get(conn.topic, 0) + conn.msgcount

    def messages(self, topics):
        conns = [c for c in self.reader.connections if c.topic in topics]
        if not conns:
            return
        for conn, stamp, data in self.reader.messages(connections=conns):
            yield conn.topic, stamp, data

    def close(self):
        self.reader.close()


class _McapSource(_Iterating):
    def __init__(self, path):
        from mcap.reader import make_reader
        self.handle = open(path, 'rb')
        try:
            self.reader = make_reader(self.handle, validate_crcs=True)
            summary = self.reader.get_summary()
            self.types = {}
            self.counts = {}
            if summary is not None:
                stats = summary.statistics
                for cid, chan in summary.channels.items():
                    sch = summary.schemas.get(chan.schema_id)
                    self.types[chan.topic] = sch.name if sch is not None else ''
                    if stats is not None:
                        self.counts[chan.topic] = (self.counts.get(chan.topic, 0)
                                                   + stats.channel_message_counts.get(cid, 0))
        except Exception:
            self.handle.close()
            raise

    def messages(self, topics):
        for _, channel, message in self.reader.iter_messages(topics=topics):
            yield channel.topic, message.log_time, message.data

    def close(self):
        self.handle.close()


def _open_source(path):
    errors = []
    try:
        return _RosbagsSource(path)
    except Exception as exc:  # rosbags' reader errors share no base class worth naming
        errors.append(f'{type(exc).__name__}: {exc}')
    if path.is_file():
        try:
            return _McapSource(path)
        except Exception as exc:
            errors.append(f'mcap: {type(exc).__name__}: {exc}')
    raise BagError(f'{path}: not a readable bag ({"; ".join(errors)})')


def _find_topics(source, path):
    """Map what we read to the bag's topic names; a namespace prefix is accepted."""
    raw_topic = schema.RAW_TOPIC
    if source.types.get(raw_topic) != schema.IMU_TYPE:
        candidates = [t for t, typ in source.types.items()
                      if t.endswith(schema.RAW_TOPIC) and typ == schema.IMU_TYPE]
        if len(candidates) != 1:
            listed = ', '.join(sorted(source.types)) or 'none'
            raise BagError(f'{path}: no {schema.RAW_TOPIC} (sensor_msgs/msg/Imu) in the bag '
                           f'(topics: {listed})')
        raw_topic = candidates[0]
    prefix = raw_topic[:-len(schema.RAW_TOPIC)]
    topics = {'raw': raw_topic}
    for key, name in (('truth', schema.TRUTH_TOPIC), ('label', schema.LABEL_TOPIC),
                      ('factory', schema.FACTORY_TOPIC), ('calibrated', schema.CALIBRATED_TOPIC),
                      ('active', schema.ACTIVE_TOPIC), ('window', schema.WINDOW_TOPIC),
                      ('temperature', schema.TEMPERATURE_TOPIC)):
        wanted = schema.TOPIC_TYPES[name]
        for topic in (prefix + name, name):
            if source.types.get(topic) == wanted:
                topics[key] = topic
                break
    return topics


# -- decoding -----------------------------------------------------------------------------
class ImuData:
    """A decoded Imu topic: ``t_ns`` (header stamps), ``log_ns`` (bag times), ``xyz``..."""

    def __init__(self, t_ns, xyz, frame_id, bad, log_ns=None):
        self.t_ns, self.xyz, self.frame_id, self.bad = t_ns, xyz, frame_id, bad
        self.log_ns = t_ns if log_ns is None else log_ns


class BoolData:
    """A decoded Bool topic: ``flags`` and ``bad`` (messages that were no Bool)."""

    def __init__(self, flags, bad):
        self.flags, self.bad = flags, bad


class _ImuCollector:
    """Decode Imu batches as they come; keep 32 bytes per message, not the message."""

    def __init__(self):
        self.parts = []
        self.frame_id = None

    def add(self, batch):
        store = typestore()
        n = len(batch)
        t_ns = np.zeros(n, dtype=np.int64)
        xyz = np.zeros((n, 3), dtype=np.float64)
        ok = np.zeros(n, dtype=bool)
        first = None
        for group in batch.groups:
            idx = group.idx
            bt, bx, bok = schema.decode_imu_at(group.buf, group.starts, group.size)
            t_ns[idx], xyz[idx], ok[idx] = bt, bx, bok
            for j in np.flatnonzero(~bok):  # malformed or another layout: the deserializer
                try:
                    msg = store.deserialize_cdr(group.row(j), schema.IMU_TYPE)
                except Exception:  # a malformed message is counted, never fatal
                    continue
                acc = msg.linear_acceleration
                stamp = msg.header.stamp
                t_ns[idx[j]] = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
                xyz[idx[j]] = (acc.x, acc.y, acc.z)
                ok[idx[j]] = True
            good = np.flatnonzero(ok[idx])
            if good.size and (first is None or idx[good[0]] < first[0]):
                first = (idx[good[0]], group.row(good[0]))
        if self.frame_id is None and first is not None:
            self.frame_id = _frame_id(first[1])
        self.parts.append((batch.stamps, t_ns, xyz, ok))

    def result(self):
        if not self.parts:
            return ImuData(np.zeros(0, np.int64), np.zeros((0, 3)), '', 0)
        stamps, t_ns, xyz, ok = (np.concatenate(p) for p in zip(*self.parts))
        if len(self.parts) > 1:
            order = np.argsort(stamps, kind='stable')
            stamps, t_ns, xyz, ok = stamps[order], t_ns[order], xyz[order], ok[order]
        bad = int(ok.size - np.count_nonzero(ok))
        if bad:
            stamps, t_ns, xyz = stamps[ok], t_ns[ok], xyz[ok]
        return ImuData(t_ns, xyz, self.frame_id or '', bad, log_ns=stamps)


class _BoolCollector:
    """Decode Bool batches: 4 header bytes then one byte, 0 or 1."""

    def __init__(self):
        self.parts = []

    def add(self, batch):
        flags = np.zeros(len(batch), dtype=bool)
        ok = np.zeros(len(batch), dtype=bool)
        for group in batch.groups:
            if group.size >= 5:
                value = group.buf[group.starts + 4]
                flags[group.idx] = value == 1
                ok[group.idx] = value <= 1
        self.parts.append((batch.stamps, flags, ok))

    def result(self):
        if not self.parts:
            return BoolData(np.zeros(0, dtype=bool), 0)
        stamps, flags, ok = (np.concatenate(p) for p in zip(*self.parts))
        if len(self.parts) > 1:
            order = np.argsort(stamps, kind='stable')
            flags, ok = flags[order], ok[order]
        return BoolData(flags[ok], int(ok.size - np.count_nonzero(ok)))


class _BytesCollector:
    """Keep the messages of the small topics (labels, factory calibration) as bytes."""

    def __init__(self):
        self.datas = []
        self.stamps = []

    def add(self, batch):
        self.datas.extend(batch.datas())
        self.stamps.append(batch.stamps)

    def result(self):
        stamps = np.concatenate(self.stamps) if self.stamps else np.zeros(0, np.int64)
        order = np.argsort(stamps, kind='stable')
        return Serialized.from_bytes([self.datas[i] for i in order], stamps[order])


class TemperatureData:
    """A decoded Temperature topic: header stamps, bag times, degC, undecodable count."""

    def __init__(self, t_ns, log_ns, degc, bad):
        self.t_ns, self.log_ns, self.degc, self.bad = t_ns, log_ns, degc, bad


class _TemperatureCollector:
    """Decode sensor_msgs/Temperature batches with numpy (the rest with rosbags)."""

    def __init__(self):
        self.parts = []

    def add(self, batch):
        n = len(batch)
        t_ns = np.zeros(n, dtype=np.int64)
        degc = np.zeros(n, dtype=np.float64)
        ok = np.zeros(n, dtype=bool)
        for group in batch.groups:
            idx = group.idx
            bt, bd, _, bok = schema.decode_temperature_at(group.buf, group.starts, group.size)
            t_ns[idx], degc[idx], ok[idx] = bt, bd, bok
            for j in np.flatnonzero(~bok):  # another layout, or malformed: the deserializer
                try:
                    msg = typestore().deserialize_cdr(group.row(j), schema.TEMPERATURE_TYPE)
                except Exception:  # a malformed message is counted, never fatal
                    continue
                stamp = msg.header.stamp
                t_ns[idx[j]] = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
                degc[idx[j]] = float(msg.temperature)
                ok[idx[j]] = True
        self.parts.append((batch.stamps, t_ns, degc, ok))

    def result(self):
        if not self.parts:
            return TemperatureData(np.zeros(0, np.int64), np.zeros(0, np.int64),
                                   np.zeros(0), 0)
        stamps, t_ns, degc, ok = (np.concatenate(p) for p in zip(*self.parts))
        order = np.argsort(stamps, kind='stable')
        stamps, t_ns, degc, ok = stamps[order], t_ns[order], degc[order], ok[order]
        # a value that is not finite is no temperature: counted with the undecodable
        ok &= np.isfinite(degc)
        bad = int(ok.size - np.count_nonzero(ok))
        return TemperatureData(t_ns[ok], stamps[ok], degc[ok], bad)


def _collector(msgtype):
    if msgtype == schema.IMU_TYPE:
        return _ImuCollector()
    if msgtype == schema.TEMPERATURE_TYPE:
        return _TemperatureCollector()
    if msgtype == schema.BOOL_TYPE:
        return _BoolCollector()
    return _BytesCollector()


def decode_imus(messages):
    """Decode serialized Imu messages (a Serialized or a list of bytes).

    Returns
    -------
    t_ns, xyz, frame_id, bad
        Stamps (int64, ns) and linear_acceleration (float64, (K, 3)) of the K messages
        that decoded, in order; the frame_id of the first one ('' if none); the number
        that did not decode. Fixed layouts go through numpy, the rest through rosbags'
        deserializer.
    """
    if not isinstance(messages, Serialized):
        messages = Serialized.from_bytes(list(messages), np.zeros(len(messages), np.int64))
    collector = _ImuCollector()
    collector.add(messages)
    data = collector.result()
    return data.t_ns, data.xyz, data.frame_id, data.bad


def _frame_id(data):
    try:
        return typestore().deserialize_cdr(bytes(data), schema.IMU_TYPE).header.frame_id
    except Exception:
        return ''


def _deserialize_all(messages, msgtype):
    store = typestore()
    out = []
    bad = 0
    for data in messages.datas():
        try:
            out.append(store.deserialize_cdr(bytes(data), msgtype))
        except Exception:
            out.append(None)
            bad += 1
    return out, bad


def window_flags(messages, t_ns):
    """Return each stamp's activity flag from ``/accel/activity_window`` messages.

    A sample's flag is the verdict of the last window closed at or before its stamp (a
    window's stamp is its last sample's), False before the first: the per-sample flag
    of the form before release 3, which the calibrator no longer publishes by default.
    Returns ``(flags or None, undecodable messages)``; None when no window decoded.
    """
    windows, bad = _deserialize_all(messages, schema.VECTOR3_STAMPED_TYPE)
    good = [w for w in windows if w is not None]
    if not good:
        return None, bad
    ends = np.array([w.header.stamp.sec * 1_000_000_000 + w.header.stamp.nanosec
                     for w in good], dtype=np.int64)
    verdict = np.array([w.vector.x == 1.0 for w in good], dtype=bool)
    order = np.argsort(ends, kind='stable')
    ends, verdict = ends[order], verdict[order]
    k = np.searchsorted(ends, np.asarray(t_ns, dtype=np.int64), side='right') - 1
    return np.where(k >= 0, verdict[np.maximum(k, 0)], False), bad


def _pair_by_stamp(t_ref, t_other):
    """Return indices into t_other matching each t_ref exactly, or None if any is missing."""
    if t_other.size == 0:
        return None
    order = np.argsort(t_other, kind='stable')
    sorted_t = t_other[order]
    pos = np.searchsorted(sorted_t, t_ref)
    pos = np.clip(pos, 0, sorted_t.size - 1)
    if not np.all(sorted_t[pos] == t_ref):
        return None
    return order[pos]


def _assemble(path, topics, collected, records, source):
    counts = source.counts
    dropped = {}
    raw_data = collected['raw']
    t_ns, raw, frame_id = raw_data.t_ns, raw_data.xyz, raw_data.frame_id
    dropped['raw'] = raw_data.bad
    finite = np.isfinite(raw).all(axis=1)
    if raw.size and finite.all() and np.all((raw >= 0) & (raw <= 255) & (raw == np.round(raw))):
        raw = raw.astype(np.uint8)
    meta = {'source': str(path), 'frame_id': frame_id,
            'topics': {topic: int(counts.get(topic, 0)) for topic in topics.values()},
            'non_finite_raw': int(np.count_nonzero(~finite)),
            'reader': 'numpy-mcap' if isinstance(source, IndexedMcap) else 'iterating'}
    rec_record = records.get(schema.RECORDING_RECORD, {})
    meta.update(_json(rec_record.get('meta'), {}) or {})
    meta['source'] = str(path)
    meta['mcap_metadata'] = records
    rec = Recording(t_ns=t_ns, raw=raw, meta=meta)
    rec.true_calibration = _calibration(_json(rec_record.get('true_calibration'), None))
    stored_truth = rec_record.get('true_calibration')
    if rec.true_calibration is None and stored_truth not in (None, 'null'):
        # the evaluation's errors come from it: a record that does not read is an error
        raise BagError(f'{path}: the recording record\'s true_calibration does not read '
                       '(the bag is damaged)')
    rec.rate_hz = _rate(rec_record.get('rate_hz'), t_ns)

    if 'truth' in topics:
        data = collected['truth']
        tt, truth = data.t_ns, data.xyz
        dropped['truth'] = data.bad
        idx = _pair_by_stamp(t_ns, tt)
        if idx is not None and np.isfinite(truth[idx]).all():
            rec.truth_g = truth[idx]
        else:
            meta['truth_unpaired'] = True

    if 'calibrated' in topics:
        data = collected['calibrated']
        tc, cal = data.t_ns, data.xyz
        dropped['calibrated'] = data.bad
        flags = None
        if 'active' in topics:
            flags = collected['active'].flags
            dropped['active'] = collected['active'].bad
            if flags.shape[0] != tc.shape[0]:
                meta['active_unpaired'] = True
                flags = None
        if flags is None and 'window' in topics:
            # accel/active on change (release 3): each sample's flag from the windows
            flags, bad = window_flags(collected['window'], tc)
            dropped['window'] = bad
            if flags is not None:
                meta.pop('active_unpaired', None)
        idx = _pair_by_stamp(t_ns, tc)
        if idx is not None:
            rec.calibrated = cal[idx]
            rec.active = None if flags is None else flags[idx]
        else:
            # The calibrator dropped some samples: keep what it published, by raw index.
            raw_pos = _pair_by_stamp(tc, t_ns)
            meta['calibrated_stream'] = {'t_ns': tc, 'calibrated': cal, 'active': flags,
                                         'raw_index': raw_pos}

    if 'label' in topics:
        msgs, bad = _deserialize_all(collected['label'], schema.STRING_TYPE)
        dropped['label'] = bad
        stamps = collected['label'].stamps
        lt = np.asarray([s for s, m in zip(stamps, msgs) if m is not None], np.int64)
        texts = [str(m.data) for m in msgs if m is not None]
        if texts:
            order = np.argsort(lt, kind='stable')
            lt = lt[order]
            values = np.asarray([texts[i] for i in order] + [''], dtype=object)
            # Bag times on both sides: a String has no header, and a recorder's clock
            # need not be the one that stamped the samples.
            pos = np.searchsorted(lt, raw_data.log_ns, side='right') - 1
            rec.labels = values[np.where(pos >= 0, pos, len(texts))]

    if 'factory' in topics:
        msgs, bad = _deserialize_all(collected['factory'], schema.FLOAT64_ARRAY_TYPE)
        for msg in reversed(msgs):
            data = None if msg is None else np.asarray(msg.data, dtype=float)
            if data is not None and data.shape == (6,):
                try:
                    rec.factory = _richer(CalibrationMap(data[:3], data[3:], method='factory'),
                                          rec_record.get('factory_calibration'))
                    break
                except ValueError:
                    pass
            bad += 1
        dropped['factory'] = bad
    if 'temperature' in topics:
        data = collected['temperature']
        dropped['temperature'] = data.bad
        if data.degc.size and t_ns.size:
            rec.temperature = temperature_at(t_ns, data.t_ns, data.degc)
            span = np.sort(data.t_ns)
            gaps = np.diff(np.concatenate([[min(int(t_ns[0]), int(span[0]))], span,
                                           [max(int(t_ns[-1]), int(span[-1]))]]))
            meta['temperature'] = topics['temperature']
            # where a replay hands each message to the calibrator: before the first raw
            # message (bag order) later than it (evaluation.temperature_steps)
            index = np.searchsorted(raw_data.log_ns, data.log_ns, side='right')
            meta['temperature_messages'] = {
                't_ns': data.t_ns, 'log_ns': data.log_ns, 'degc': data.degc,
                'sample_index': index, 'max_gap_s': float(gaps.max()) * 1e-9}
    meta['dropped'] = dropped
    final = records.get(schema.CALIBRATION_RECORD)
    if final is not None:
        meta['final_calibration'] = _calibration(_json(final.get('json'), None))
    return rec


def _json(text, default):
    if text is None:
        return default
    try:
        return json.loads(text)
    except (TypeError, ValueError, RecursionError):   # too deep a nesting: RecursionError
        return default


def _calibration(data):
    if not isinstance(data, dict):
        return None
    try:
        return CalibrationMap.from_dict(data)
    except ValueError:
        return None


def _richer(cal, text):
    """Return the record's copy of ``cal`` (it keeps ``info``) when it is the same map."""
    stored = _calibration(_json(text, None))
    if (stored is not None and np.array_equal(stored.offset, cal.offset)
            and np.array_equal(stored.sensitivity, cal.sensitivity)):
        return stored
    return cal


def _rate(text, t_ns):
    try:
        rate = float(text)
        if rate > 0 and np.isfinite(rate):
            return rate
    except (TypeError, ValueError):
        pass
    if t_ns.size > 1:
        step = np.median(np.diff(t_ns))
        if step > 0:
            return float(1e9 / step)
    return _DEFAULT_RATE_HZ
