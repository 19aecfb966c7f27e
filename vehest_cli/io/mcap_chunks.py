"""Message records inside MCAP chunks, read without one Python object per message.

The ``mcap`` library's stream reader returns each message as a dataclass (about 10 us per
message here); the chunk's records are a flat sequence ``opcode u8, length u64, body``
(MCAP specification, "Records"), a Message body being ``channel_id u16, sequence u32,
log_time u64, publish_time u64, data``.  Sensor topics write runs of records of one length,
so a run is checked at once with numpy (every record of the run has opcode 0x05 and the
same length) and sliced as a 2-D array: channel ids, log times and payload rows come out as
columns.  Anything else (Schema and Channel records inside chunks, irregular lengths) is
read one record at a time; Schema and Channel bodies are parsed by the library's own
record classes.
"""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np

OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x03, 0x04, 0x05
_HEAD = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
MIN_RUN = 16


# A chunk's records, inflated.  Writers cut chunks at 1-4 MB (the mcap library's default is
# 1 MB, rosbag2's about 768 KB); 64 MB is headroom, and a bound on what one chunk may cost.
CHUNK_BYTES_LIMIT = 64 << 20


class ChunkError(Exception):
    """A chunk's records do not add up (damaged data)."""


def decompress(chunk, limit: int = CHUNK_BYTES_LIMIT) -> bytes:
    """Chunk payload: at most the size the chunk claims, which must be at most ``limit``, and
    checked against the chunk's CRC when it has one.  zstd frames that declare their own
    content size and lz4 frames are read through bounded streams (``max_output_size`` alone
    does not bound a frame that declares its size)."""
    size = int(chunk.uncompressed_size)
    if size > limit:
        raise ChunkError(f"chunk claims {size} uncompressed bytes, more than the {limit}-byte bound")
    if chunk.compression == "zstd":
        import zstandard

        try:
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)) as r:
                data = r.read(size + 1)
        except zstandard.ZstdError as exc:
            raise ChunkError(f"zstd: {exc}") from None
    elif chunk.compression == "lz4":
        import lz4.frame

        try:
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)
        except RuntimeError as exc:
            raise ChunkError(f"lz4: {exc}") from None
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ChunkError(f"unsupported chunk compression '{chunk.compression}'")
    if len(data) > size:
        raise ChunkError(f"chunk inflates beyond the {size} bytes it claims")
    if len(data) < size:
        raise ChunkError(f"chunk inflates to {len(data)} of the {size} bytes it claims")
    crc = int(getattr(chunk, "crc", 0) or 0)
    if crc and zlib.crc32(data) != crc:
        raise ChunkError("chunk CRC mismatch (damaged data)")
    return data


def split_indexed(data: bytes, offsets: np.ndarray):
    """Messages of a chunk at the offsets its MessageIndex records give: all at once.

    Yields ``("messages", channel_ids, log_times, payloads)`` (payloads a 2-D block when all
    have one length, else a list of bytes); raises ``ChunkError`` if an offset does not hold a
    message record inside the chunk (then the caller walks the chunk instead).
    """
    n = len(data)
    arr = np.frombuffer(data, np.uint8)
    pos = np.unique(offsets.astype(np.int64))
    if pos.size == 0:
        return
    if pos[0] < 0 or pos[-1] + 31 > n:
        raise ChunkError("message index points outside the chunk")
    if not (arr[pos] == OP_MESSAGE).all():
        raise ChunkError("message index points at a record that is not a message")
    head = np.lib.stride_tricks.sliding_window_view(arr, 31)[pos]
    length = np.ascontiguousarray(head[:, 1:9]).view("<u8").ravel().astype(np.int64)
    if ((pos + 9 + length) > n).any() or (length < 22).any():
        raise ChunkError("message record runs past the chunk")
    ch = np.ascontiguousarray(head[:, 9:11]).view("<u2").ravel().astype(np.int64)
    t = np.ascontiguousarray(head[:, 15:23]).view("<u8").ravel().astype(np.int64)
    size = length - 22
    if (size == size[0]).all():
        rows = np.lib.stride_tricks.sliding_window_view(arr, int(size[0]))[pos + 31] if size[0] else \
            np.empty((pos.size, 0), np.uint8)
        yield ("messages", ch, t, np.ascontiguousarray(rows))
    else:
        starts = (pos + 31).tolist()
        ends = (pos + 31 + size).tolist()
        yield ("messages", ch, t, [data[a:b] for a, b in zip(starts, ends)])


def split_records(data: bytes):
    """Yield ``("schema"|"channel", record)`` and ``("messages", channel_ids, log_times, payloads)``.

    ``payloads`` is a 2-D uint8 array (a run of equal-length messages) or a list of bytes.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema

    n = len(data)
    arr = np.frombuffer(data, np.uint8)
    pos = 0
    single_ch: list[int] = []
    single_t: list[int] = []
    single_p: list[bytes] = []
    skip_runs_until = 0

    def flush_singles():
        if single_ch:
            out = ("messages", np.asarray(single_ch, np.int64), np.asarray(single_t, np.int64), list(single_p))
            single_ch.clear()
            single_t.clear()
            single_p.clear()
            return out
        return None

    while pos < n:
        if pos + 9 > n:
            raise ChunkError(f"record header cut at chunk offset {pos}")
        op, length = _HEAD.unpack_from(data, pos)
        end = pos + 9 + length
        if end > n:
            raise ChunkError(f"record at chunk offset {pos} runs past the chunk ({length} bytes claimed)")
        if op == OP_MESSAGE:
            if length < 22:
                raise ChunkError(f"message record too short at chunk offset {pos}")
            rec = 9 + length
            if pos >= skip_runs_until and end + 9 <= n and data[end] == OP_MESSAGE and \
                    _HEAD.unpack_from(data, end)[1] == length:
                count = (n - pos) // rec
                starts = pos + rec * np.arange(count)
                ok = arr[starts] == OP_MESSAGE
                lens = np.ascontiguousarray(arr[starts[:, None] + 1 + np.arange(8)]).view("<u8").ravel()
                ok &= lens == length
                run = count if ok.all() else int(np.argmin(ok))
                if run >= MIN_RUN:
                    pending = flush_singles()
                    if pending:
                        yield pending
                    block = np.lib.stride_tricks.as_strided(arr[pos:], shape=(run, rec), strides=(rec, 1))
                    ch = np.ascontiguousarray(block[:, 9:11]).view("<u2").ravel().astype(np.int64)
                    t = np.ascontiguousarray(block[:, 15:23]).view("<u8").ravel().astype(np.int64)
                    payload = np.ascontiguousarray(block[:, 31:rec])
                    yield ("messages", ch, t, payload)
                    pos += run * rec
                    continue
                skip_runs_until = pos + 64 * rec  # irregular here: do not retry at every record
            ch, _seq, log_time, _pub = _MSG.unpack_from(data, pos + 9)
            single_ch.append(ch)
            single_t.append(log_time)
            single_p.append(data[pos + 31:end])
        elif op in (OP_SCHEMA, OP_CHANNEL):
            pending = flush_singles()
            if pending:
                yield pending
            stream = ReadDataStream(io.BytesIO(data[pos + 9:end]))
            yield ("schema", Schema.read(stream)) if op == OP_SCHEMA else ("channel", Channel.read(stream))
        pos = end
    pending = flush_singles()
    if pending:
        yield pending


OP_HEADER, OP_FOOTER, OP_CHUNK, OP_MESSAGE_INDEX, OP_DATA_END = 0x01, 0x02, 0x06, 0x07, 0x0F
_CHUNK_HEAD = struct.Struct("<QQQI")


class TopChunk:
    """The fields of a Chunk record this reader needs (``decompress`` takes it)."""

    __slots__ = ("uncompressed_size", "compression", "data", "crc", "message_offsets", "schema_or_channel")

    def __init__(self, uncompressed_size: int, compression: str, data: bytes, crc: int = 0):
        self.uncompressed_size, self.compression, self.data, self.crc = uncompressed_size, compression, data, crc
        self.message_offsets: list[np.ndarray] = []  # from the MessageIndex records after it


def top_records(f, file_size: int, record_limit: int):
    """Data-section records of an MCAP file, from just after the magic bytes.

    Yields ``("schema"|"channel", record)``, ``("chunk", TopChunk)`` (with the message offsets
    of the MessageIndex records that follow it) and ``("messages", ...)`` for messages outside
    chunks; other index records (the summary section) are skipped unparsed.  Raises
    ``ChunkError`` on damage.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema

    while True:
        at = f.tell()
        head = f.read(9)
        if not head:
            return
        if len(head) < 9:
            raise ChunkError(f"file ends inside a record header at byte {at}")
        op, length = _HEAD.unpack(head)
        if length > record_limit or at + 9 + length > file_size:
            raise ChunkError(f"record at byte {at} claims {length} bytes, past the end of the file")
        if op in (OP_DATA_END, OP_FOOTER):
            return
        if op in (OP_SCHEMA, OP_CHANNEL, OP_CHUNK, OP_MESSAGE):
            body = f.read(length)
            if len(body) < length:
                raise ChunkError(f"file ends inside the record at byte {at}")
            if op == OP_CHUNK:
                _start, _end, usize, crc = _CHUNK_HEAD.unpack_from(body, 0)
                clen = struct.unpack_from("<I", body, 28)[0]
                compression = body[32:32 + clen].decode()
                rlen = struct.unpack_from("<Q", body, 32 + clen)[0]
                data = body[40 + clen:40 + clen + rlen]
                if len(data) != rlen:
                    raise ChunkError(f"chunk at byte {at} is shorter than it claims")
                chunk = TopChunk(usize, compression, data, crc)
                # MessageIndex records follow their chunk: channel_id u16, then u32 byte
                # length of (log_time u64, offset u64) pairs
                while True:
                    mark = f.tell()
                    nxt = f.read(9)
                    if len(nxt) < 9:
                        f.seek(mark)
                        break
                    op2, len2 = _HEAD.unpack(nxt)
                    if op2 != OP_MESSAGE_INDEX or len2 > record_limit or mark + 9 + len2 > file_size:
                        f.seek(mark)
                        break
                    body2 = f.read(len2)
                    count = struct.unpack_from("<I", body2, 2)[0] // 16 if len2 >= 6 else 0
                    if count:
                        pairs = np.frombuffer(body2, "<u8", count=2 * count, offset=6).reshape(count, 2)
                        chunk.message_offsets.append(pairs[:, 1])
                yield "chunk", chunk
            elif op == OP_MESSAGE:
                ch, _seq, log_time, _pub = _MSG.unpack_from(body, 0)
                yield "messages", np.array([ch]), np.array([log_time], np.int64), [body[22:]]
            else:
                stream = ReadDataStream(io.BytesIO(body))
                yield ("schema", Schema.read(stream)) if op == OP_SCHEMA else ("channel", Channel.read(stream))
        else:
            f.seek(length, 1)


def _has_meta_records(data: bytes, offsets: np.ndarray) -> bool:
    """Whether the chunk holds records besides the indexed messages (Schema, Channel)."""
    arr = np.frombuffer(data, np.uint8)
    pos = np.unique(offsets.astype(np.int64))
    if pos.size and (pos[0] < 0 or pos[-1] >= len(data)):
        raise ChunkError("message index points outside the chunk")
    first = int(pos[0]) if pos.size else len(data)
    return first != 0 or not (arr[pos] == OP_MESSAGE).all()


def chunk_contents(chunk: TopChunk, limit: int = CHUNK_BYTES_LIMIT):
    """Records of a chunk: by its message index when it has one, holds only messages and
    checks out, else by walking it (a damaged index costs speed, not data)."""
    data = decompress(chunk, limit)
    if chunk.message_offsets:
        try:
            offsets = np.concatenate(chunk.message_offsets)
            if not _has_meta_records(data, offsets):
                items = list(split_indexed(data, offsets))
                # the index must account for every byte: else there are other records too
                covered = sum(it[1].size for it in items)
                if covered == _count_records(data):
                    yield from items
                    return
        except (ChunkError, IndexError, ValueError, OverflowError):
            pass
    yield from split_records(data)


def _count_records(data: bytes) -> int:
    """Number of records in a chunk, by walking the length prefixes (cheap: no payloads)."""
    n, pos, count = len(data), 0, 0
    unpack = _HEAD.unpack_from
    while pos + 9 <= n:
        pos += 9 + unpack(data, pos)[1]
        count += 1
    return count
