"""J1939 transport protocol (issue 15): hand-built BAM and RTS/CTS sessions reassemble into
the message the sender cut up (the reference is the payload itself), interleaved sessions and
ordinary frames do not disturb each other, aborted and cut sessions are counted, never half
emitted; through the DBC the 40-byte EC1 of css-electronics' tp_j1939.dbc decodes."""

from __future__ import annotations

import random

import numpy as np
import pytest

from vehest_cli.io.frames import FrameBatch
from vehest_cli.io.j1939_tp import TpReassembler

from .conftest import REALDATA


def _frames(rows):
    """rows: (t_s, id, bytes) -> a FrameBatch on bus 1."""
    n = len(rows)
    data = np.zeros((n, 8), np.uint8)
    for i, (_, _, d) in enumerate(rows):
        data[i, : len(d)] = np.frombuffer(d, np.uint8)
    return FrameBatch(t_ns=np.array([round(t * 1e9) for t, _, _ in rows], np.int64),
                      can_id=np.array([i for _, i, _ in rows], np.uint32), extended=np.ones(n, bool),
                      bus=np.ones(n, np.uint16), length=np.array([len(d) for _, _, d in rows], np.uint8),
                      fd=np.zeros(n, bool), data=data)


def session(payload: bytes, pgn: int, sa: int, da: int = 0xFF, t0: float = 0.0, rts: bool = False, prio: int = 7):
    """The TP.CM (BAM or RTS) and TP.DT frames a sender writes for ``payload``."""
    packets = -(-len(payload) // 7)
    ctrl = 16 if rts else 32
    cm = bytes([ctrl, len(payload) & 0xFF, len(payload) >> 8, packets, 0xFF if not rts else packets,
                pgn & 0xFF, (pgn >> 8) & 0xFF, pgn >> 16])
    rows = [(t0, prio << 26 | 0xEC << 16 | da << 8 | sa, cm)]
    if rts:  # the receiver's CTS (ignored: it does not carry data)
        rows.append((t0 + 0.001, prio << 26 | 0xEC << 16 | sa << 8 | da, bytes([17, packets, 1, 255, 255]) + cm[5:]))
    padded = payload + b"\xff" * (7 * packets - len(payload))
    for k in range(packets):
        rows.append((t0 + 0.05 * (k + 1), prio << 26 | 0xEB << 16 | da << 8 | sa, bytes([k + 1]) + padded[7 * k: 7 * k + 7]))
    return rows


@pytest.mark.parametrize("rts", [False, True])
def test_a_session_gives_back_the_payload_it_carried(rts):
    rng = random.Random(1)
    payload = rng.randbytes(40)
    rows = session(payload, 0xFEE3, sa=0x00, da=0x17 if rts else 0xFF, rts=rts)
    tp = TpReassembler()
    out = tp.feed(_frames(rows))
    assert len(out) == 1 and bytes(out.data[0, : out.length[0]]) == payload and int(out.length[0]) == 40
    assert int(out.can_id[0]) == 7 << 26 | 0xFEE3 << 8 | 0x00 and out.t_ns[0] == round(rows[-1][0] * 1e9)
    assert tp.finish() == [] and tp.counts["rts_cts" if rts else "bam"] == 1


def test_interleaved_sessions_from_two_senders_split_across_batches():
    rng = random.Random(2)
    a, b = rng.randbytes(23), rng.randbytes(1785)  # the largest a session carries: 255 packets
    rows = sorted(session(a, 0xFECA, sa=0x00) + session(b, 0xFEE3, sa=0x03, t0=0.01)
                  + [(0.02 * k, 0x0CF00400, bytes(8)) for k in range(100)], key=lambda r: r[0])
    tp = TpReassembler()
    outs = [tp.feed(_frames(rows[i:i + 37])) for i in range(0, len(rows), 37)]
    got = FrameBatch.concat([o for o in outs if o is not None])
    by_sa = {int(i) & 0xFF: bytes(got.data[k, : got.length[k]]) for k, i in enumerate(got.can_id)}
    assert by_sa == {0x00: a, 0x03: b}


def test_aborted_and_cut_sessions_are_counted_not_emitted():
    rng = random.Random(3)
    p = rng.randbytes(30)
    aborted = session(p, 0xFEE3, sa=0x00, da=0x17, rts=True)[:4] + [(0.3, 7 << 26 | 0xEC << 16 | 0x00 << 8 | 0x17,
                                                                      bytes([255, 1, 255, 255, 255, 0xE3, 0xFE, 0]))]
    cut = session(p, 0xFEE3, sa=0x05, t0=1.0)[:-1]  # the last packet never comes
    tp = TpReassembler()
    assert tp.feed(_frames(aborted + cut)) is None
    warnings = tp.finish()
    assert tp.counts["aborted"] == 1 and tp.counts["incomplete"] == 1
    assert warnings and "2 sessions left incomplete" in warnings[0]


TP_DBC = REALDATA / "css-electronics" / "dbc_files" / "tp_j1939.dbc"


@pytest.mark.skipif(not TP_DBC.is_file(), reason="../shared/realdata/css-electronics is not on this machine")
def test_the_40_byte_ec1_of_the_real_tp_dbc_decodes_from_a_bam_session(tmp_path, capsys):
    import cantools

    from vehest_cli.cli import main

    db = cantools.database.load_file(str(TP_DBC))
    ec1 = db.get_message_by_name("EC1")
    lines = []
    for j in range(5):
        rpm = 600 + 100 * j
        payload = ec1.encode({s.name: (rpm if s.name == "EngineSpeedAtPoint5" else 0) for s in ec1.signals})
        for t, ident, d in session(payload, 0xFEE3, sa=0x00, t0=10.0 * j):
            lines.append(f"({1700000000 + t:.6f}) can0 {ident:08X}#{d.hex().upper()}")
    (tmp_path / "tp.log").write_text("\n".join(lines) + "\n")
    with pytest.raises(SystemExit) as exc:
        main(["-q", "ingest", str(tmp_path / "tp.log"), "--dbc", str(TP_DBC), "--j1939", "--raw",
              "-o", str(tmp_path / "raw")])
    assert exc.value.code == 0
    import pyarrow.parquet as pq

    t = pq.read_table(tmp_path / "raw" / "EC1.parquet").to_pydict()
    assert t["EngineSpeedAtPoint5"] == [600.0, 700.0, 800.0, 900.0, 1000.0]


REAL_TP = REALDATA / "css-electronics" / "LOG" / "FCBF0606" / "00003482" / "00000001-60B621D9.MF4"


@pytest.mark.skipif(not REAL_TP.is_file(), reason="../shared/realdata/css-electronics is not on this machine")
def test_a_real_canedge_log_s_bam_sessions_all_complete(tmp_path):
    """The CANedge log with transport-protocol traffic: every BAM it announces (counted from
    its raw TP.CM frames) comes back whole, and EC1 decodes from each of its announcements."""
    import pyarrow.parquet as pq

    from vehest_cli.cli import main
    from vehest_cli.io.formats import open_reader

    frames = FrameBatch.concat(list(open_reader(REAL_TP)))
    cm = frames.extended & (((frames.can_id >> 16) & 0xFF) == 0xEC) & (frames.data[:, 0] == 32)
    announced = [int(d[5]) | int(d[6]) << 8 | int(d[7]) << 16 for d in frames.data[cm]]
    tp = TpReassembler()
    out = tp.feed(frames)
    assert len(out) == len(announced) > 0 and tp.finish() == []
    assert sorted((int(i) >> 8) & 0x3FFFF for i in out.can_id) == sorted(announced)
    with pytest.raises(SystemExit) as exc:
        main(["-q", "ingest", str(REAL_TP), "--dbc", str(TP_DBC), "--j1939", "--raw", "-o", str(tmp_path / "raw")])
    assert exc.value.code == 0
    ec1 = pq.read_table(tmp_path / "raw" / "EC1.parquet").to_pydict()
    assert len(ec1["t_ns"]) == announced.count(0xFEE3)
    assert all(500 < v < 3000 for v in ec1["EngineSpeedAtPoint5"])  # an engine speed, rpm


def test_open_sessions_are_bounded_whatever_a_log_announces():
    from vehest_cli.io.j1939_tp import MAX_OPEN

    cm = bytes([32, 40, 0, 6, 0xFF, 0xE3, 0xFE, 0])
    rows = [(k * 1e-4, 7 << 26 | 0xEC << 16 | (k >> 8 & 0xFF) << 8 | (k & 0xFF), cm) for k in range(MAX_OPEN + 1000)]
    frames = _frames(rows)
    frames.bus[:] = 1
    tp = TpReassembler()
    assert tp.feed(frames) is None
    assert len(tp.sessions) == MAX_OPEN and tp.counts["invalid"] == 1000
