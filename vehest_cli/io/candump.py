"""candump ``.log`` reader (SocketCAN ``candump -L`` / ``-l`` format), parsed columnar.

One line per frame::

    (1436509052.249713) can0 12345678#DEADBEEF      classic CAN, 29-bit id (8 hex digits)
    (1436509052.250000) can1 123#R                   remote frame (optionally #R<dlc>)
    (1436509052.251000) can0 123##3112233            CAN FD: '##', a flags nibble (BRS 1, ESI 2), data

An id with ``CAN_ERR_FLAG`` (0x20000000) set is an error frame (counted, as in BLF).  The
file is the bulk format of Linux rigs, so it is parsed a block at a time: one regular
expression pass finds the fields of every line, and the hex of ids and data is decoded by a
lookup table over the whole block's bytes (numpy), never one Python object per frame's
bytes.  ``benchmarks/bench_text_logs.py`` measures it against python-can's
``CanutilsLogReader``.

Bus numbers: an interface name ending in a number gives that number + 1 (``can0`` -> 1,
``vcan1`` -> 2, as CANoe counts from 1); others are numbered in order of appearance after
them.  Lines that are not frames are skipped, counted and named by line number; a last line
without its end of line (cut while writing) is dropped with a warning, as in ASC.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np

from .frames import FrameBatch
from .reader import Reader

BLOCK_BYTES = 8 << 20
MAX_LINE_BYTES = 1 << 12  # a CAN FD line is under 200 bytes
MAX_TOKEN_BYTES = 160  # the longest field: an FD frame, 8 + 3 + 128 characters
SHOW_LINES = 5
CAN_ERR_FLAG = 0x20000000
CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000

LINE = re.compile(rb"^[ \t]*\((\d{1,12})\.(\d{1,9})\)[ \t]+(\S{1,32})[ \t]+([0-9A-Fa-f]{1,8})#(#[0-9A-Fa-f]|R\d{0,2})?"
                  rb"([0-9A-Fa-f]*)[ \t]*[RT]?[ \t]*\r?$", re.M)
NON_BLANK = re.compile(rb"^[ \t]*[^ \t\r\n]", re.M)

_HEX = np.full(256, 255, np.uint8)
for _i, _c in enumerate(b"0123456789abcdef"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"ABCDEF"):
    _HEX[_c] = 10 + _i


def _hex_rows(values: list[bytes], width: int) -> np.ndarray:
    """Hex strings (each at most ``width`` digits) as nibble rows, right-aligned when
    ``width`` is the id's 8 digits (callers left-align data by padding after)."""
    arr = np.array(values, dtype=f"S{width}")  # bytes strings, NUL-padded on the right
    return _HEX[arr.view(np.uint8).reshape(len(values), width)]


def _ids(values: list[bytes]) -> np.ndarray:
    nib = _hex_rows(values, 8)  # left-aligned, NUL (255) after the last digit
    n_digits = (nib != 255).sum(axis=1)
    nib = np.where(nib == 255, 0, nib).astype(np.uint64)
    weights = np.uint64(16) ** np.arange(7, -1, -1, dtype=np.uint64)
    raw = (nib * weights).sum(axis=1)
    return (raw >> (np.uint64(4) * (8 - n_digits).astype(np.uint64))).astype(np.uint64)


def _data(values: list[bytes], width: int) -> tuple[np.ndarray, np.ndarray]:
    """``(bytes (n, width), length)``; a row with an odd number of digits has length -1."""
    n = len(values)
    digits = np.fromiter((len(v) for v in values), np.int64, n)
    out = np.zeros((n, width), np.uint8)
    if n and digits.max() > 0:
        nib = _hex_rows(values, 2 * width)
        nib = np.where(nib == 255, 0, nib)
        out = (nib[:, 0::2] << 4 | nib[:, 1::2]).astype(np.uint8)
    length = np.where(digits % 2 == 0, digits // 2, -1)
    return out, length


_POW16 = (np.uint64(1) << (np.uint64(4) * np.arange(8, dtype=np.uint64)))  # 16**k
_POW10 = 10 ** np.arange(19, dtype=np.int64)


def _char_matrix(values: list[bytes]) -> np.ndarray:
    arr = np.array(values)  # dtype S<longest>, NUL-padded
    return arr.view(np.uint8).reshape(len(values), arr.dtype.itemsize)


def fast_fields(block: bytes):
    """The columns of a block whose every line is a well-formed frame, parsed on character
    matrices (no per-line Python); ``None`` when any line is not (the caller then uses the
    regular expression, which also names the bad lines).

    Returns ``(t_ns, iface list, raw id, id digits, fd, remote, data nibble matrix, digits)``."""
    tokens = block.split()
    lines = block.count(b"\n") + (0 if block.endswith(b"\n") else 1)
    k = len(tokens) // lines if lines else 0
    if k not in (3, 4) or len(tokens) != k * lines or lines < 2:
        return None
    if max(map(len, tokens)) > MAX_TOKEN_BYTES:  # the matrices are n x the longest token: never from a damaged line
        return None
    ts, frames = _char_matrix(tokens[0::k]), _char_matrix(tokens[2::k])
    if k == 4 and not np.isin(_char_matrix(tokens[3::k])[:, 0], (ord("R"), ord("T"))).all():
        return None
    n, tw = ts.shape
    col = np.arange(tw)
    dot = np.argmax(ts == ord("."), axis=1)
    close = np.argmax(ts == ord(")"), axis=1)
    digit = (ts >= ord("0")) & (ts <= ord("9"))
    sec_part = (col >= 1) & (col < dot[:, None])
    frac_part = (col > dot[:, None]) & (col < close[:, None])
    if not ((ts[:, 0] == ord("(")) & (dot > 1) & (close > dot + 1) & (close - dot - 1 <= 9) & (dot <= 13)).all() \
            or not (digit | ~(sec_part | frac_part)).all():
        return None
    d = ts.astype(np.int64) - ord("0")
    sec = np.where(sec_part, d * _POW10[np.clip(dot[:, None] - 1 - col, 0, 18)], 0).sum(axis=1)
    frac = np.where(frac_part, d * _POW10[np.clip(9 - (col - dot[:, None]), 0, 18)], 0).sum(axis=1)
    t_ns = sec * 1_000_000_000 + frac
    fw = frames.shape[1]
    fcol = np.arange(fw)
    hash_pos = np.argmax(frames == ord("#"), axis=1)
    rows = np.arange(n)
    if not ((frames[rows, hash_pos] == ord("#")) & (hash_pos >= 1) & (hash_pos <= 8)).all():
        return None
    nib = _HEX[frames]
    id_part = fcol < hash_pos[:, None]
    if (nib[:, :8][id_part[:, :8]] == 255).any():
        return None
    exp = np.clip(hash_pos[:, None] - 1 - fcol[:8], 0, 7)
    raw_id = np.where(id_part[:, :8], nib[:, :8].astype(np.uint64) * _POW16[exp], np.uint64(0)).sum(axis=1)
    after = np.where(hash_pos + 1 < fw, frames[rows, np.minimum(hash_pos + 1, fw - 1)], 0)
    fd = after == ord("#")
    remote = after == ord("R")
    if fd.any() and (nib[rows[fd], np.minimum(hash_pos[fd] + 2, fw - 1)] == 255).any():
        return None  # the FD flags nibble
    start = np.where(fd, hash_pos + 3, hash_pos + 1)
    strlen = (frames != 0).sum(axis=1)
    digits = np.where(remote, 0, np.maximum(strlen - start, 0))
    width = 128 if digits.max(initial=0) > 16 else 16
    padded = np.full((n, fw + width), 255, np.uint8)
    padded[:, :fw] = nib
    data_nib = np.empty((n, width), np.uint8)
    for s0 in np.unique(start):  # a few: 3- or 8-digit ids, classic or FD
        sel = start == s0
        data_nib[sel] = padded[sel, s0:s0 + width]
    in_data = np.arange(width) < digits[:, None]
    if (data_nib[in_data] == 255).any() or (digits > 128).any():
        return None
    data_nib = np.where(in_data, data_nib, 0)
    return t_ns, tokens[1::k], raw_id, hash_pos, fd, remote, data_nib, digits


class CandumpReader(Reader):
    format = "candump"
    suffixes = (".log",)

    @staticmethod
    def sniff(head: bytes) -> bool:
        return re.match(rb"\s*\(\d+\.\d+\)\s+\S+\s+[0-9A-Fa-f]+#", head) is not None

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self._buses: dict[bytes, int] = {}
        self._skipped: list[int] = []
        self._n_skipped = 0

    def _bus_numbers(self, names: list[bytes]) -> np.ndarray:
        for name in dict.fromkeys(names):
            if name not in self._buses:
                m = re.search(rb"(\d+)$", name)
                self._buses[name] = int(m.group(1)) + 1 if m and int(m.group(1)) < 65000 else 0
        known = [b for b in self._buses.values() if b]
        nxt = max(known, default=0)
        for name, b in self._buses.items():
            if b == 0:
                nxt += 1
                self._buses[name] = nxt
        return np.array([self._buses[n] for n in names], np.uint16)

    def _block(self, block: bytes, first_line: int) -> FrameBatch | None:
        fields = fast_fields(block)
        if fields is not None:
            t_ns, iface, raw_id, id_digits, fd, remote, nib, digits = fields
            width = 64 if fd.any() else 8
            payload = (nib[:, 0:2 * width:2] << 4 | nib[:, 1:2 * width:2]).astype(np.uint8)
            length = np.where(digits % 2 == 0, digits // 2, -1)
        else:
            rows = LINE.findall(block)
            lines = len(NON_BLANK.findall(block))
            if len(rows) < lines:  # some lines are not frames: find which, for the message
                self._n_skipped += lines - len(rows)
                if len(self._skipped) < SHOW_LINES:
                    for k, line in enumerate(block.split(b"\n")):
                        if line.strip() and not LINE.match(line):
                            self._skipped.append(first_line + k)
                            if len(self._skipped) >= SHOW_LINES:
                                break
            if not rows:
                return None
            sec, frac, iface, ident, kind, data = zip(*rows)
            t_ns = np.array(sec, dtype="S12").astype(np.int64) * 1_000_000_000
            frac_a = np.array(frac, dtype="S9")
            scale = 10 ** (9 - np.char.str_len(frac_a)).astype(np.int64)
            t_ns += frac_a.astype(np.int64) * scale
            raw_id = _ids(list(ident))
            id_digits = np.fromiter((len(x) for x in ident), np.int64, len(ident))
            kinds = np.array(kind, dtype="S3")
            fd = np.char.startswith(kinds, b"#")
            remote = np.char.startswith(kinds, b"R")
            width = 64 if fd.any() else 8
            payload, length = _data(list(data), width)
        error = (raw_id & CAN_ERR_FLAG) != 0
        classic_long = ~fd & (length > 8)
        bad = (length < 0) | (length > 64) | classic_long
        self._n_skipped += int((bad & ~remote & ~error).sum())  # odd digits, or more bytes than CAN carries
        self.report.error_frames += int(error.sum())
        self.report.remote_frames += int((remote & ~error).sum())
        keep = ~error & ~remote & ~bad
        extended = id_digits > 3
        can_id = (raw_id & 0x1FFFFFFF).astype(np.uint32)
        too_big = ~extended & (can_id > 0x7FF)
        keep &= ~too_big
        self._n_skipped += int((too_big & ~error & ~remote & ~bad).sum())
        if not keep.any():
            return None
        k = np.flatnonzero(keep)
        names = [iface[i] for i in k]
        batch = FrameBatch(t_ns=t_ns[k], can_id=can_id[k], extended=extended[k], bus=self._bus_numbers(names),
                           length=length[k].astype(np.uint8), fd=fd[k], data=np.ascontiguousarray(payload[k]))
        self.report.data_frames += len(batch)
        return batch

    def __iter__(self) -> Iterator[FrameBatch]:
        line_no, carry = 1, b""
        with self.src.open() as f:
            while True:
                piece = f.read(BLOCK_BYTES)
                if not piece:
                    break
                buf = carry + piece
                end = buf.rfind(b"\n")
                if end < 0:
                    if len(buf) > MAX_LINE_BYTES:  # no frame line is this long: skip it
                        self._n_skipped += 1
                        carry = b""
                    else:
                        carry = buf
                    continue
                block, carry = buf[: end + 1], buf[end + 1:]
                if len(carry) > MAX_LINE_BYTES:
                    self._n_skipped += 1
                    carry = b""
                batch = self._block(block, line_no)
                line_no += block.count(b"\n")
                self.bytes_done = min(self.bytes_total, self.bytes_done + len(piece))
                if batch is not None:
                    yield batch
        if carry.strip():  # a last line without its end of line: cut while writing (candump ends each line)
            self.report.truncated = True
            self.report.warnings.append(f"{self.path.name}: the file ends inside line {line_no} (cut while "
                                        "writing?); that line was dropped, the frames before it were kept")
        self.bytes_done = self.bytes_total
        if self._n_skipped:
            shown = ", ".join(map(str, self._skipped[:SHOW_LINES]))
            self.report.warnings.append(f"{self.path.name}: {self._n_skipped} lines are not CAN frames and were "
                                        f"skipped" + (f" (line {shown} ...)" if shown else ""))
