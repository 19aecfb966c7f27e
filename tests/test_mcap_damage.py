"""MCAP damage that lost data, read garbage or hung (issue 13), each reproduced before the
fix: a bad message index falls back to scanning its chunk, a chunk whose CRC fails is
dropped alone, one malformed message never costs its topic, hostile CAN-in-JSON fields and
CDR sequence lengths are refused per message, and a chunk cannot inflate past its bound."""

from __future__ import annotations

import json
import struct
import time

import numpy as np
import pytest

from vehest_cli.io.mcap_log import McapLog


def _can_json_mcap(path, n=1000, bad=(), compression="zstd", chunk_size=4096, extra=None):
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}[compression]
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=comp)
        w.start()
        sid = w.register_schema("vehest.CanFrame", "jsonschema", b"{}")
        cid = w.register_channel("/can/frames", "json", sid)
        for i in range(n):
            msg = {"id": 0x310, "data": [i % 256, 1, 2, 3, 4, 5, 6, 7], "bus": 1}
            if extra and i in extra:
                msg.update(extra[i])
            data = b'{"id": 784, "data": [1, 2' if i in bad else json.dumps(msg).encode()
            w.add_message(cid, log_time=10**9 + i * 10**6, publish_time=10**9 + i * 10**6, data=data)
        w.finish()


def _chunks(blob: bytes) -> list[tuple[int, int]]:
    """(offset, length) of each Chunk record (op 0x06) in the data section."""
    pos, out = 8, []
    while pos + 9 <= len(blob):
        op, length = struct.unpack_from("<BQ", blob, pos)
        if op == 0x06:
            out.append((pos, length))
        if op in (0x0F, 0x02):
            break
        pos += 9 + length
    return out


def test_one_malformed_json_message_costs_only_itself(tmp_path):
    p = tmp_path / "bad1.mcap"
    _can_json_mcap(p, bad={500})
    log = McapLog(p).read()
    n = sum(len(b) for b in log.frames)
    assert n == 999
    assert any("1 message" in w and "/can/frames" in w for w in log.report.warnings)


@pytest.mark.parametrize("bus", ["one", 70000, -1, 1.5e300])
def test_a_hostile_bus_field_is_refused_per_message(tmp_path, bus):
    p = tmp_path / "bus.mcap"
    _can_json_mcap(p, extra={10: {"bus": bus}})
    log = McapLog(p).read()
    assert sum(len(b) for b in log.frames) == 999
    assert any("/can/frames" in w for w in log.report.warnings)


def test_a_flipped_chunk_fails_its_crc_and_only_that_chunk_is_dropped(tmp_path):
    p = tmp_path / "crc.mcap"
    _can_json_mcap(p, compression="")
    blob = bytearray(p.read_bytes())
    chunks = _chunks(bytes(blob))
    assert len(chunks) > 4
    off, length = chunks[2]
    blob[off + 9 + length - 20] ^= 0x01  # a byte of the uncompressed records: JSON still parses
    q = tmp_path / "flipped.mcap"
    q.write_bytes(bytes(blob))
    full = McapLog(p).read()
    log = McapLog(q).read()
    n_full = sum(len(b) for b in full.frames)
    n = sum(len(b) for b in log.frames)
    assert 0 < n < n_full and any("CRC" in w for w in log.report.warnings)
    got = np.concatenate([b.t_ns for b in log.frames])
    ref = np.concatenate([b.t_ns for b in full.frames])
    assert set(got.tolist()) < set(ref.tolist())  # the rest intact, nothing garbled kept


def test_a_bad_message_index_falls_back_to_scanning_the_chunk(tmp_path):
    p = tmp_path / "idx.mcap"
    _can_json_mcap(p)
    blob = bytearray(p.read_bytes())
    off, length = _chunks(bytes(blob))[1]
    mi = off + 9 + length  # the MessageIndex record after the chunk
    assert blob[mi] == 0x07
    struct.pack_into("<Q", blob, mi + 9 + 6 + 8, 10**9)  # first entry's offset: far outside the chunk
    q = tmp_path / "badidx.mcap"
    q.write_bytes(bytes(blob))
    full = McapLog(p).read()
    log = McapLog(q).read()
    assert sum(len(b) for b in log.frames) == sum(len(b) for b in full.frames)


def test_a_zstd_chunk_cannot_inflate_past_the_bound(tmp_path, monkeypatch):
    import zstandard

    from vehest_cli.io import mcap_chunks

    monkeypatch.setattr(mcap_chunks, "CHUNK_BYTES_LIMIT", 1 << 20)
    bomb = zstandard.ZstdCompressor().compress(b"\0" * (8 << 20))  # declares its 8 MB content size

    class C:
        uncompressed_size, compression, data, crc = 1000, "zstd", bomb, 0

    with pytest.raises(mcap_chunks.ChunkError, match="inflates"):
        mcap_chunks.decompress(C, mcap_chunks.CHUNK_BYTES_LIMIT)
    C.compression, C.data = "lz4", __import__("lz4.frame").frame.compress(b"\0" * (8 << 20))
    with pytest.raises(mcap_chunks.ChunkError, match="inflates"):
        mcap_chunks.decompress(C, mcap_chunks.CHUNK_BYTES_LIMIT)


def test_a_cdr_sequence_of_an_empty_type_with_a_huge_count_does_not_hang(tmp_path):
    from mcap.writer import Writer

    schema = "Empty[] items\n================================================================================\nMSG: pkg/Empty\n"
    p = tmp_path / "cdr.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("pkg/msg/Holder", "ros2msg", schema.encode())
        cid = w.register_channel("/h", "cdr", sid)
        for i in range(3):
            w.add_message(cid, log_time=i, publish_time=i, data=b"\x00\x01\x00\x00" + struct.pack("<I", 0xFFFFFFFF))
        w.finish()
    t0 = time.perf_counter()
    log = McapLog(p).read()
    assert time.perf_counter() - t0 < 10
    assert any("/h" in w for w in log.report.warnings)
