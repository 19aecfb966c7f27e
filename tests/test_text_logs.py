"""candump ``.log`` and PCAN ``.trc`` (issue 15): frame for frame against python-can's readers,
on python-can's own TRC test files (every version), on files its writers wrote, and on
hand-written candump lines (standard and extended ids, CAN FD flags, remote and error frames,
garbage, a cut last line)."""

from __future__ import annotations

import random

import numpy as np
import pytest

from vehest_cli.errors import LogFormatError
from vehest_cli.io.candump import CandumpReader
from vehest_cli.io.formats import detect_format, open_reader
from vehest_cli.io.frames import FrameBatch
from vehest_cli.io.trc import TrcReader

from .conftest import REALDATA as SHARED

REALDATA = SHARED / "python-can"


def _frames(reader):
    return FrameBatch.concat(list(reader)), reader.report


def _same_as_python_can(got: FrameBatch, msgs, bus_of) -> None:
    ref = [m for m in msgs if not (m.is_error_frame or m.is_remote_frame)]
    assert len(got) == len(ref) > 0
    np.testing.assert_array_equal(got.can_id, [m.arbitration_id for m in ref])
    np.testing.assert_array_equal(got.extended, [m.is_extended_id for m in ref])
    np.testing.assert_array_equal(got.fd, [m.is_fd for m in ref])
    np.testing.assert_array_equal(got.length, [len(m.data) for m in ref])
    np.testing.assert_array_equal(got.bus, [bus_of(m.channel) for m in ref])
    for i, m in enumerate(ref):
        assert bytes(got.data[i, : got.length[i]]) == bytes(m.data), i
    # python-can's float seconds hold about 0.2 us at epoch times
    assert np.abs(got.t_ns - np.round(np.array([m.timestamp for m in ref]) * 1e9)).max() < 1000


def _random_messages(n: int, seed: int, fd: bool = True):
    import can

    rng = random.Random(seed)
    t, out = 1_639_837_704.0, []
    for _ in range(n):
        t += rng.uniform(1e-4, 5e-3)
        r = rng.random()
        ext = rng.random() < 0.3
        ident = rng.randrange(1 << (29 if ext else 11))
        ch = rng.choice([0, 1])
        if fd and r < 0.1:
            out.append(can.Message(timestamp=t, arbitration_id=ident, is_extended_id=ext, is_fd=True,
                                   bitrate_switch=rng.random() < 0.5, error_state_indicator=rng.random() < 0.2,
                                   data=rng.randbytes(rng.choice([12, 16, 20, 24, 32, 48, 64])), channel=ch))
        elif r < 0.13:
            out.append(can.Message(timestamp=t, arbitration_id=ident, is_extended_id=ext, is_remote_frame=True,
                                   dlc=rng.randrange(9), channel=ch))
        else:
            out.append(can.Message(timestamp=t, arbitration_id=ident, is_extended_id=ext,
                                   data=rng.randbytes(rng.randrange(9)), channel=ch))
    return out


@pytest.mark.skipif(not REALDATA.is_dir(), reason="../shared/realdata/python-can is not on this machine")
@pytest.mark.parametrize("name", sorted(p.name for p in REALDATA.glob("*.trc")) if REALDATA.is_dir() else ["none"])
def test_every_trc_version_of_python_cans_test_files_frame_for_frame(name):
    import can

    path = REALDATA / name
    assert detect_format(path) == "trc"
    got, rep = _frames(TrcReader(path))
    msgs = list(can.TRCReader(str(path)))
    _same_as_python_can(got, msgs, lambda c: c)
    assert rep.remote_frames == sum(m.is_remote_frame for m in msgs) and not rep.warnings


def test_a_trc_written_by_python_can_frame_for_frame(tmp_path):
    import can

    msgs = _random_messages(3000, seed=2, fd=False)  # python-can's TRC writer has no CAN FD
    p = tmp_path / "w.trc"
    with can.TRCWriter(str(p)) as w:
        for m in msgs:
            w.on_message_received(m)
    got, rep = _frames(open_reader(p))
    _same_as_python_can(got, list(can.TRCReader(str(p))), lambda c: c)


def test_a_trc_cut_anywhere_in_its_last_lines_says_so_or_lost_nothing(tmp_path):
    """A TRC cut at any byte of its last three frame lines: the frames of the complete lines
    are read exactly, and unless the cut lost nothing (at a line's end, or only its line feed),
    the report is truncated with a warning.  Before, a cut line python-can could not parse (too
    few fields) was skipped without a word."""
    import can

    msgs = [m for m in _random_messages(60, seed=4, fd=False) if not m.is_remote_frame]
    p = tmp_path / "w.trc"
    with can.TRCWriter(str(p)) as w:
        for m in msgs:
            w.on_message_received(m)
    blob = p.read_bytes()
    starts = [i + 1 for i in range(len(blob)) if blob[i:i + 1] == b"\n"]
    frame_lines = [a for a in starts if blob[a:a + 20].strip() and not blob[a:a + 20].lstrip().startswith(b";")]
    for a in frame_lines[-3:]:
        complete = len(frame_lines) - frame_lines[::-1].index(a) - 1  # frame lines before this one
        end = blob.index(b"\n", a) + 1
        for cut in range(a, end):
            q = tmp_path / "cut.trc"
            q.write_bytes(blob[:cut])
            got, rep = _frames(TrcReader(q))
            rest = blob[a:cut].strip()
            whole = cut >= end - 1  # the line with its \r (a complete line to universal newlines)
            assert len(got) == complete + whole, (cut, rest)
            if rest and not whole:
                assert rep.truncated and any("ends inside line" in w for w in rep.warnings), (cut, rest)


def test_a_candump_written_by_python_can_frame_for_frame(tmp_path):
    import can

    msgs = _random_messages(20000, seed=3)
    p = tmp_path / "w.log"
    with can.CanutilsLogWriter(str(p)) as w:
        for m in msgs:
            w.on_message_received(m)
    got, rep = _frames(open_reader(p))
    ref = list(can.CanutilsLogReader(str(p)))
    _same_as_python_can(got, ref, lambda c: int(c[-1]) + 1)  # "can0" is bus 1
    assert rep.remote_frames == sum(m.is_remote_frame for m in ref) and not rep.warnings


CANDUMP = b"""(1436509052.249713) vcan0 044#2A366C2BBA
(1436509052.449847) vcan0 0F6#7ADF97
(1436509052.650004) vcan1 1A2B3C4D#0102030405060708
(1436509052.850000) can0 123##1112233445566778899AABBCC
(1436509052.950000) can0 123##3
(1436509053.050000) vcan0 321#R
(1436509053.060000) vcan0 321#R4
(1436509053.070000) vcan0 20000080#0000000000000000
this is not a frame
(1436509053.080000) vcan0 7FF#
(1436509053.090000) vcan0 800#11
(1436509053.100000) vcan0 12#123
"""


def test_hand_written_candump_lines(tmp_path):
    import can

    p = tmp_path / "h.log"
    p.write_bytes(CANDUMP)
    got, rep = _frames(CandumpReader(p))
    assert got.can_id.tolist() == [0x044, 0x0F6, 0x1A2B3C4D, 0x123, 0x123, 0x7FF]
    assert got.extended.tolist() == [False, False, True, False, False, False]
    assert got.fd.tolist() == [False, False, False, True, True, False]
    assert got.bus.tolist() == [1, 1, 2, 1, 1, 1]
    assert got.length.tolist() == [5, 3, 8, 12, 0, 0]
    assert bytes(got.data[3, :12]) == bytes.fromhex("112233445566778899AABBCC")
    assert got.t_ns[0] == 1436509052_249713000
    assert rep.remote_frames == 2 and rep.error_frames == 1
    # the garbage line, an 11-bit id beyond 0x7FF written with 3 digits, odd data digits
    assert any("3 lines are not CAN frames" in w and "line 9" in w for w in rep.warnings), rep.warnings
    with pytest.raises(ValueError):  # where python-can's reader stops at the garbage line
        list(can.CanutilsLogReader(str(p)))


def test_a_candump_cut_inside_its_last_line_keeps_the_rest_and_says_so(tmp_path):
    p = tmp_path / "cut.log"
    p.write_bytes(CANDUMP[: CANDUMP.index(b"0F6#7ADF") + 6])
    got, rep = _frames(CandumpReader(p))
    assert got.can_id.tolist() == [0x044] and rep.truncated
    assert any("ends inside line 2" in w for w in rep.warnings)


def test_a_log_file_that_is_not_candump_is_refused_by_its_content(tmp_path):
    p = tmp_path / "server.log"
    p.write_text("2026-12-17 03:00:01 INFO started\n")
    with pytest.raises(LogFormatError, match="CANDUMP"):
        detect_format(p)


def test_one_huge_token_in_a_large_candump_costs_no_memory(tmp_path):
    """The columnar parser's matrices are lines x the longest token: a 4 MB token among 50,000
    lines must not size them (it would ask for 200 GB); the block is parsed line by line."""
    import tracemalloc

    good = [f"({1700000000 + k * 0.001:.6f}) can0 123#{k % 256:02X}" for k in range(50000)]
    good[25000] = "(1700000025.000000) can0 123#" + "AB" * (2 << 20)
    p = tmp_path / "huge.log"
    p.write_text("\n".join(good) + "\n")
    tracemalloc.start()
    got, rep = _frames(CandumpReader(p))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(got) == 49999 and peak < 120 << 20
    assert any("not CAN frames" in w for w in rep.warnings)
