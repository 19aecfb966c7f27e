"""J1939 transport protocol (SAE J1939-21): multi-packet messages reassembled into whole
frames, so a DBC message of more than 8 bytes (``EC1``, 40 bytes; DM1 with many faults)
decodes like a single frame.

    TP.CM (PGN 0xEC00, PF 236): control byte 32 = BAM (broadcast), 16 = RTS (to one node),
        17 = CTS, 19 = end-of-message ack, 255 = abort; for BAM and RTS bytes 1-2 are the
        message size (9-1785, little-endian), byte 3 the number of packets (size / 7 rounded
        up), bytes 5-7 the PGN of the message carried (little-endian)
    TP.DT (PGN 0xEB00, PF 235): byte 0 the sequence number (1...packets), bytes 1-7 data

A session is keyed by (bus, source address, destination address) of its frames (255 for
BAM).  When every packet of a session has arrived, one frame is emitted at the time of the
last packet, with id ``priority << 26 | PGN << 8 | source`` (a PDU1 PGN carries the
destination in its PS byte) and the message's size as its length.  A session that is
aborted, replaced by a new announcement before it completes, or still open at the end of the
log is counted (``counts``), never emitted half; at most ``MAX_OPEN`` sessions are open at
once.  Only the TP frames are looked at one by one
(they are a small share of a bus); every other frame passes through untouched.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .frames import FrameBatch

PF_CM, PF_DT = 0xEC, 0xEB
BAM, RTS, ABORT = 32, 16, 255
MAX_SIZE = 1785  # 255 packets x 7 bytes
MAX_OPEN = 4096  # open sessions at once (a bus has at most 254 senders): a hostile log cannot grow memory


@dataclass
class _Session:
    pgn: int
    size: int
    packets: int
    priority: int
    kind: str
    got: dict[int, bytes] = field(default_factory=dict)


class TpReassembler:
    def __init__(self):
        self.sessions: dict[tuple[int, int, int], _Session] = {}
        self.counts = {"bam": 0, "rts_cts": 0, "aborted": 0, "replaced": 0, "incomplete": 0, "invalid": 0}

    def feed(self, batch: FrameBatch) -> FrameBatch | None:
        """The messages completed by this batch's TP frames (in time order), or None."""
        if not len(batch):
            return None
        pf = (batch.can_id >> 16) & 0xFF
        tp = np.flatnonzero(batch.extended & ((pf == PF_CM) | (pf == PF_DT)))
        if not tp.size:
            return None
        out_t, out_id, out_bus, out_data = [], [], [], []
        ids, buses, data, lengths, times = (batch.can_id[tp].tolist(), batch.bus[tp].tolist(), batch.data[tp],
                                            batch.length[tp].tolist(), batch.t_ns[tp].tolist())
        for k, (ident, bus, n, t) in enumerate(zip(ids, buses, lengths, times)):
            if n < 8:
                self.counts["invalid"] += 1
                continue
            d = bytes(data[k, :8])
            sa, da, frame_pf = ident & 0xFF, (ident >> 8) & 0xFF, (ident >> 16) & 0xFF
            key = (bus, sa, da)
            if frame_pf == PF_CM:
                self._control(key, d, ident >> 26)
                continue
            s = self.sessions.get(key)
            seq = d[0]
            if s is None or not 1 <= seq <= s.packets:
                self.counts["invalid"] += 1
                continue
            s.got[seq] = d[1:8]
            if len(s.got) == s.packets:
                del self.sessions[key]
                payload = b"".join(s.got[i] for i in range(1, s.packets + 1))[: s.size]
                pgn = s.pgn | (da if (s.pgn >> 8) & 0xFF < 240 else 0)
                out_t.append(t)
                out_id.append((s.priority & 7) << 26 | (pgn & 0x3FFFF) << 8 | sa)
                out_bus.append(bus)
                out_data.append(payload)
                self.counts["bam" if s.kind == "bam" else "rts_cts"] += 1
        if not out_t:
            return None
        width = max(8, -(-max(len(p) for p in out_data) // 8) * 8)
        arr = np.zeros((len(out_t), width), np.uint8)
        for i, p in enumerate(out_data):
            arr[i, : len(p)] = np.frombuffer(p, np.uint8)
        return FrameBatch(t_ns=np.array(out_t, np.int64), can_id=np.array(out_id, np.uint32),
                          extended=np.ones(len(out_t), bool), bus=np.array(out_bus, np.uint16),
                          length=np.array([len(p) for p in out_data], np.uint16), fd=np.zeros(len(out_t), bool),
                          data=arr)

    def _control(self, key, d: bytes, priority: int) -> None:
        ctrl = d[0]
        if ctrl in (BAM, RTS):
            size, packets = d[1] | d[2] << 8, d[3]
            pgn = d[5] | d[6] << 8 | d[7] << 16
            if not 9 <= size <= MAX_SIZE or packets != -(-size // 7) or pgn > 0x3FFFF:
                self.counts["invalid"] += 1
                return
            if key in self.sessions:
                self.counts["replaced"] += 1
            elif len(self.sessions) >= MAX_OPEN:
                self.counts["invalid"] += 1
                return
            self.sessions[key] = _Session(pgn, size, packets, priority, "bam" if ctrl == BAM else "rts")
        elif ctrl == ABORT:
            bus, sa, da = key  # either side may abort: the session runs from da to sa or sa to da
            for k in (key, (bus, da, sa)):
                if self.sessions.pop(k, None) is not None:
                    self.counts["aborted"] += 1

    def finish(self) -> list[str]:
        """Warnings for what did not complete (the sessions still open count as incomplete)."""
        self.counts["incomplete"] += len(self.sessions)
        self.sessions.clear()
        c = self.counts
        lost = c["aborted"] + c["replaced"] + c["incomplete"]
        if not lost and not c["invalid"]:
            return []
        return [f"J1939 transport protocol: {c['bam'] + c['rts_cts']} messages reassembled; {lost} sessions left "
                f"incomplete ({c['aborted']} aborted, {c['replaced']} replaced by a new announcement, "
                f"{c['incomplete']} open at the end) and {c['invalid']} TP frames not part of a session: their "
                "messages are missing"]
