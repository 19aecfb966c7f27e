"""BLF reader against python-can's BLFReader, frame for frame, and on damaged files."""

from __future__ import annotations

import shutil

import can
import numpy as np
import pytest

from vehest_cli.io.blf import ACCELERATED, BlfReader, _walk, find_objects
from vehest_cli.io.frames import FrameBatch

from .conftest import realdata


@pytest.fixture(params=["c", "numpy"])
def scanner(request):
    """Both object scanners must give python-can's frames."""
    if request.param == "c" and not ACCELERATED:
        pytest.skip("the C scanner was not built (no compiler at install time)")
    return request.param == "c"


def _reference(path):
    msgs = list(can.BLFReader(str(path)))
    data = [m for m in msgs if not m.is_error_frame and not m.is_remote_frame]
    return data, sum(m.is_error_frame for m in msgs), sum(m.is_remote_frame and not m.is_error_frame for m in msgs)


def assert_same_frames(batch: FrameBatch, ref: list[can.Message]) -> None:
    """Same frames; vehest batches group frames by object kind, so compare in time order."""
    assert len(batch) == len(ref)
    batch = batch.take(np.lexsort((batch.can_id, np.round(batch.t_ns / 1e3))))
    ref = sorted(ref, key=lambda m: (round(m.timestamp * 1e6), m.arbitration_id))
    for i, m in enumerate(ref):
        assert batch.can_id[i] == m.arbitration_id, i
        assert bool(batch.extended[i]) == m.is_extended_id, i
        assert int(batch.bus[i]) == m.channel + 1, i  # vehest buses are 1-based, python-can's 0-based
        assert int(batch.length[i]) == len(m.data), i
        assert bytes(batch.data[i, : batch.length[i]]) == bytes(m.data), i
        assert bool(batch.fd[i]) == m.is_fd, i
        # python-can: float seconds (about 0.2 us resolution at epoch 1.7e9); vehest: int ns
        assert abs(batch.t_ns[i] / 1e9 - m.timestamp) < 1e-6, i


BLF_FILES = ["issue_1905.blf", "old_logfile_e12db336.blf", "test_CanErrorFrameExt.blf", "test_CanFdMessage.blf",
             "test_CanFdMessage64.blf", "test_CanMessage.blf", "test_CanMessage2.blf"]


@pytest.mark.parametrize("name", BLF_FILES)
def test_third_party_blf_matches_python_can(name, scanner):
    path = realdata("python-can", name)
    reader = BlfReader(path, accelerated=scanner)
    batch = FrameBatch.concat(list(reader))
    ref, n_err, n_rtr = _reference(path)
    assert_same_frames(batch, ref)
    assert reader.report.error_frames == n_err
    assert reader.report.remote_frames == n_rtr
    assert not reader.report.truncated


def test_demo_blf_matches_python_can(demo_logs, scanner):
    reader = BlfReader(demo_logs["blf"], accelerated=scanner)
    batch = FrameBatch.concat(list(reader))
    ref, _, _ = _reference(demo_logs["blf"])
    assert len(batch) > 10000
    assert_same_frames(batch, ref)


def test_fast_object_scan_agrees_with_walk_when_payload_contains_signature(demo_logs):
    """A payload holding the bytes 'LOBJ' must not derail the vectorised scan."""
    import zlib

    raw = demo_logs["blf"].read_bytes()
    # build an uncompressed inner stream from the first container
    pos = 144
    size = int.from_bytes(raw[pos + 8:pos + 12], "little")
    body = raw[pos + 16:pos + size]
    stream = bytearray(zlib.decompress(body[16:]))
    b0 = np.frombuffer(bytes(stream), np.uint8)
    good, _ = find_objects(b0)
    # plant the signature in the data bytes of the 3rd CAN object
    p = int(good[2])
    stream[p + 40:p + 44] = b"LOBJ"
    b = np.frombuffer(bytes(stream), np.uint8)
    pos_fast, tail_fast = find_objects(b)
    cand = np.flatnonzero(b[:-3] == ord("L"))
    cand = cand[(b[cand + 1] == ord("O")) & (b[cand + 2] == ord("B")) & (b[cand + 3] == ord("J"))]
    pos_walk, tail_walk = _walk(b, cand)
    assert np.array_equal(pos_fast, pos_walk)
    assert np.array_equal(pos_fast, good)
    assert tail_fast == tail_walk


@pytest.mark.parametrize("cut_fraction", [0.3, 0.6, 0.95])
def test_truncated_blf_keeps_intact_frames(tmp_path, demo_logs, cut_fraction, scanner):
    src = demo_logs["blf"].read_bytes()
    damaged = tmp_path / "cut.blf"
    damaged.write_bytes(src[: int(len(src) * cut_fraction)])
    reader = BlfReader(damaged, accelerated=scanner)
    batch = FrameBatch.concat(list(reader))
    ref, _, _ = _reference(demo_logs["blf"])
    assert reader.report.truncated
    assert any("reading stopped" in w for w in reader.report.warnings)
    assert 0 < len(batch) < len(ref)
    assert_same_frames(batch, ref[: len(batch)])  # a prefix of the true frames, nothing invented


def test_flipped_bytes_in_container_keep_frames_before_damage(tmp_path, demo_logs, scanner):
    src = bytearray(demo_logs["blf"].read_bytes())
    at = len(src) // 2
    for k in range(64):
        src[at + k] ^= 0xA5
    damaged = tmp_path / "flipped.blf"
    damaged.write_bytes(bytes(src))
    reader = BlfReader(damaged, accelerated=scanner)
    batch = FrameBatch.concat(list(reader))
    ref, _, _ = _reference(demo_logs["blf"])
    assert reader.report.truncated
    assert len(batch) > 0
    assert_same_frames(batch, ref[: len(batch)])


def test_corrupt_header_is_a_format_error(tmp_path, demo_logs, scanner):
    from vehest_cli.errors import LogFormatError

    p = tmp_path / "bad.blf"
    shutil.copy(demo_logs["blf"], p)
    data = bytearray(p.read_bytes())
    data[:4] = b"XXXX"
    p.write_bytes(bytes(data))
    with pytest.raises(LogFormatError, match="not a BLF"):
        list(BlfReader(p, accelerated=scanner))


def test_signature_bytes_inside_payloads(tmp_path, scanner):
    """Frames whose data spell 'LOBJ' (and objects straddling containers) read like python-can."""
    path = tmp_path / "lobj.blf"
    with can.BLFWriter(str(path), max_container_size=1000) as w:  # tiny containers: many straddles
        for i in range(3000):
            data = b"LOBJ" + bytes([i % 256, 7, 0x4C, 0x4F]) if i % 3 == 0 else bytes([i % 256] * (i % 9))
            fd = i % 5 == 0
            w.on_message_received(can.Message(timestamp=1.7e9 + i * 1e-3, arbitration_id=0x100 + i % 7,
                                              is_extended_id=i % 4 == 0, is_fd=fd,
                                              data=(data * 8)[:24] if fd else data, channel=i % 3))
    reader = BlfReader(path, accelerated=scanner)
    batch = FrameBatch.concat(list(reader))
    ref, _, _ = _reference(path)
    assert_same_frames(batch, ref)
