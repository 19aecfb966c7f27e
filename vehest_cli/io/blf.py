"""Vector BLF reader: columnar, container by container, validated against python-can.

Layout (no official spec; the same reverse-engineered layout python-can's ``can/io/blf.py``
and Toby Lorenz' vector_blf use): a file header (``LOGG``), then objects (``LOBJ``), mostly
``LOG_CONTAINER`` objects holding a zlib-deflated stream of inner objects that may straddle
container boundaries.

Why not python-can's ``BLFReader``: it builds one ``can.Message`` per frame (about 2.4 s per
million frames here) and gives float seconds.  This reader inflates containers with ``zlib``,
joins them into a working buffer of a few MB, finds every inner object header at once with
numpy (signature scan, then a vectorised check that each object ends where the next begins),
and gathers the fields of all objects of a type with fancy indexing.  Buffers whose chain does
not check out (a ``LOBJ`` byte pattern inside a payload) are walked one object at a time.

Frames are identical to python-can's (the tests compare every file frame for frame), with
two deliberate differences: timestamps are int64 nanoseconds, and ``bus`` is 1-based like the
BLF channel field (python-can subtracts one).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from datetime import datetime, timezone
from typing import BinaryIO

import numpy as np

from ..errors import LogFormatError
from .frames import FrameBatch
from .reader import Reader, ReaderOptions
from .sources import Source

MAGIC = b"LOGG"
FILE_HEADER = struct.Struct("<4sLBBBBBBBBQQLL8H8H")
OBJ_BASE = struct.Struct("<4sHHLL")
CONTAINER = struct.Struct("<H6xL4x")

CAN_MESSAGE = 1
CAN_ERROR = 2
LOG_CONTAINER = 10
CAN_ERROR_EXT = 73
CAN_MESSAGE2 = 86
CAN_FD_MESSAGE = 100
CAN_FD_MESSAGE_64 = 101
ERROR_TYPES = (CAN_ERROR, CAN_ERROR_EXT)

NO_COMPRESSION = 0
ZLIB_DEFLATE = 2

# Bounds on sizes claimed inside the file, so a crafted file cannot exhaust memory.
MAX_OBJECT_BYTES = 64 * 1024 * 1024
WORK_BUFFER_BYTES = 4 * 1024 * 1024

try:  # the C object scanner (setup.py builds it; optional)
    from . import _blfscan
except ImportError:  # no compiler at install time: the numpy scanner gives the same frames
    _blfscan = None
ACCELERATED = _blfscan is not None


class BlfDamage(Exception):
    """Internal: the inner object stream is inconsistent at ``offset`` of the working buffer."""


# absolute start times a logger can have written: int64 ns from the epoch holds 1678-2262, and
# a year outside this range is a damaged or unset header, not a time
START_YEARS = (1980, 2200)


def systemtime_to_ns(st: tuple[int, ...]) -> int | None:
    """Windows SYSTEMTIME (year, month, weekday, day, h, m, s, ms) -> ns since epoch, UTC;
    ``None`` for an invalid date or a year outside ``START_YEARS``."""
    if not START_YEARS[0] <= st[0] <= START_YEARS[1]:
        return None
    try:
        dt = datetime(st[0], st[1], st[3], st[4], st[5], st[6], st[7] * 1000, tzinfo=timezone.utc)
    except ValueError:
        return None
    return int(dt.timestamp()) * 1_000_000_000 + st[7] * 1_000_000


_SIG_U32 = int.from_bytes(b"LOBJ", "little")


def signatures(b: np.ndarray) -> np.ndarray:
    """Every offset of ``b`` where the bytes ``LOBJ`` start, ascending.

    Compared as 32-bit words at each of the four alignments: four passes over a quarter of
    the elements each, exact matches straight away.
    """
    n = b.shape[0]
    found = []
    for k in range(4):
        count = (n - k) // 4
        if count <= 0:
            continue
        words = np.frombuffer(b.data, "<u4", count=count, offset=k)
        hits = np.flatnonzero(words == _SIG_U32)
        if hits.size:
            found.append(hits * 4 + k)
    if not found:
        return np.empty(0, np.int64)
    out = np.concatenate(found)
    out.sort()
    return out


def find_objects(b: np.ndarray) -> tuple[np.ndarray, int]:
    """Positions of the complete inner objects of buffer ``b`` and where its unparsed tail starts.

    Fast path: all ``LOBJ`` signatures found at once, accepted when every object ends within
    8 bytes (padding) before the next signature, exactly the rule python-can applies one
    object at a time.  Otherwise an object-by-object walk over the same candidates.
    Raises ``BlfDamage`` where the stream is inconsistent.
    """
    n = b.shape[0]
    if n < 16:
        return np.empty(0, np.int64), 0
    cand = signatures(b)
    if cand.size == 0 or cand[0] > 7:
        raise BlfDamage(0)
    whole = cand[cand + 16 <= n]
    if whole.size:
        sizes = _Buf(b).u(whole + 8, 4).astype(np.int64)
        ends = whole + sizes
        gaps = whole[1:] - ends[:-1]
        if np.all((gaps >= 0) & (gaps < 8)) and np.all((sizes >= 16) & (sizes <= MAX_OBJECT_BYTES)):
            # A consistent chain: only its last object can be incomplete.
            if ends[-1] > n:
                return whole[:-1], int(whole[-1])
            if whole.size < cand.size:
                nxt = int(cand[whole.size])
                if 0 <= nxt - ends[-1] < 8:
                    return whole, nxt
            return whole, int(min(ends[-1], n))
    elif cand.size:
        return np.empty(0, np.int64), int(cand[0])
    return _walk(b, cand)


def _walk(b: np.ndarray, cand: np.ndarray) -> tuple[np.ndarray, int]:
    """Object-by-object walk (the reference for :func:`find_objects`'s fast path)."""
    n = b.shape[0]
    out = []
    pos = int(cand[0])
    while True:
        if pos + 16 > n:
            return np.asarray(out, np.int64), pos
        size = int(b[pos + 8]) | int(b[pos + 9]) << 8 | int(b[pos + 10]) << 16 | int(b[pos + 11]) << 24
        if size < 16 or size > MAX_OBJECT_BYTES:
            raise BlfDamage(pos)
        end = pos + size
        if end > n:
            return np.asarray(out, np.int64), pos
        out.append(pos)
        i = int(np.searchsorted(cand, end))
        if i < cand.size and cand[i] < end + 8:
            pos = int(cand[i])
        elif end + 8 + 16 >= n:  # padding and the next header not yet in this buffer
            return np.asarray(out, np.int64), min(end, n)
        else:
            raise BlfDamage(end)


class BlfReader(Reader):
    """Iterate a BLF file as :class:`FrameBatch` es; counts land in ``self.report``.

    A damaged or truncated file yields every intact frame before the damage and records
    in ``report.warnings`` the byte offset where reading stopped.
    """

    format = "blf"
    suffixes = (".blf",)

    def __init__(self, source: Source, options: ReaderOptions | None = None, accelerated: bool | None = None):
        super().__init__(source, options)
        self.use_c = ACCELERATED if accelerated is None else (accelerated and ACCELERATED)

    @staticmethod
    def sniff(head: bytes) -> bool:
        return head.startswith(MAGIC)

    # -- outer level: file header and containers -------------------------------------------
    def _header(self, f: BinaryIO) -> None:
        raw = f.read(FILE_HEADER.size)
        if len(raw) < FILE_HEADER.size or raw[:4] != MAGIC:
            raise LogFormatError(f"{self.path}: not a BLF file (no 'LOGG' header)")
        header = FILE_HEADER.unpack(raw)
        self.header_size = header[1]
        self.claimed_bytes = int(header[10])  # the file size the writer recorded at close (0: never closed)
        self.report.start_ns = systemtime_to_ns(header[14:22])
        if self.report.start_ns is None and any(header[14:22]):
            st = header[14:22]
            self.report.warnings.append(
                f"{self.path.name}: the file header's start time ({st[0]:04d}-{st[1]:02d}-{st[3]:02d}) is not a "
                f"valid date in {START_YEARS[0]}-{START_YEARS[1]}; times are relative to the log start")
        start = max(self.header_size, FILE_HEADER.size)
        if self.bytes_total < start + OBJ_BASE.size:
            self._stop(f"file ends at byte {self.bytes_total}, inside or right after the {start}-byte header")
        f.seek(start)

    def _inflated(self, f: BinaryIO) -> Iterator[bytes]:
        """Yield the inner object stream, container by container."""
        while True:
            at = f.tell()
            base = f.read(OBJ_BASE.size)
            if not base:
                return
            if len(base) < OBJ_BASE.size:
                self._stop(f"file ends inside an object header at byte {at}")
                return
            sig, _hsize, _hver, size, otype = OBJ_BASE.unpack(base)
            if sig != b"LOBJ" or size < OBJ_BASE.size or size > MAX_OBJECT_BYTES:
                self._stop(f"corrupt object header at byte {at}")
                return
            body = f.read(size - OBJ_BASE.size)
            short = len(body) < size - OBJ_BASE.size
            if short and (otype != LOG_CONTAINER or len(body) < CONTAINER.size):
                self._stop(f"file ends inside an object at byte {at} ({size} bytes claimed, "
                           f"{len(body) + OBJ_BASE.size} present)")
                return
            f.read(size % 4)
            self.bytes_done = f.tell()
            if otype != LOG_CONTAINER:
                yield base + body + b"\0" * (size % 4)  # a top-level object outside containers
                continue
            if len(body) < CONTAINER.size:
                self._stop(f"corrupt container at byte {at}: {size} bytes cannot hold its {CONTAINER.size}-byte header")
                return
            ok = yield from self._container(body, at, size if short else None)
            if not ok:
                return
            if short:  # the file ends inside this container: the part present was kept
                self._stop(f"file ends inside the container at byte {at} ({size} bytes claimed, "
                           f"{len(body) + OBJ_BASE.size} present; the complete objects of that part were kept)")
                return

    def _container(self, body: bytes, at: int, claimed: int | None):
        """Yield a container's inner bytes in pieces of at most ``WORK_BUFFER_BYTES`` (a 64 MB
        container, real or a zip bomb, never sits in memory whole); returns False when reading
        must stop.  The claimed uncompressed size is a hint, not a limit: the inflate is bounded
        by ``MAX_OBJECT_BYTES`` alone, and a container holding more than it claims keeps all of
        it, with a warning.  ``claimed`` (the object size, for a container the file cuts short):
        inflate the prefix present."""
        method, usize = CONTAINER.unpack_from(body)
        payload = memoryview(body)[CONTAINER.size:]
        if method == NO_COMPRESSION:
            yield bytes(payload)
            return True
        if method != ZLIB_DEFLATE:
            self.report.warnings.append(f"unknown container compression {method} at byte {at}; skipped")
            return True
        z = zlib.decompressobj()
        pending, total = payload, 0
        while pending and not z.eof:
            try:
                piece = z.decompress(pending, WORK_BUFFER_BYTES)
            except zlib.error as exc:
                if claimed is None:
                    self._stop(f"corrupt zlib container at byte {at}: {exc}")
                    return False
                break  # a truncated stream: what zlib could inflate of the prefix
            pending = z.unconsumed_tail
            total += len(piece)
            if piece:
                yield piece
            if total >= MAX_OBJECT_BYTES and pending:
                self.report.warnings.append(f"container at byte {at} inflates beyond {MAX_OBJECT_BYTES} bytes; "
                                            "the rest of it was dropped")
                return True
            if not piece and pending:  # no progress: damaged
                break
        if claimed is not None:
            try:
                tail = z.flush()
            except zlib.error:
                tail = b""
            if tail:
                yield tail
            return True
        if total > usize:
            self.report.warnings.append(f"container at byte {at} holds {total} bytes but claims {usize}; "
                                        "all of it was kept")
        return True

    def _stop(self, why: str) -> None:
        self.report.truncated = True
        self.report.warnings.append(f"{self.path.name}: reading stopped: {why}; frames before it were kept")

    # -- inner level: objects to frames ------------------------------------------------------
    def __iter__(self) -> Iterator[FrameBatch]:
        with self.src.open() as f:
            self._header(f)
            start = self.report.start_ns or 0
            tail = b""
            pending: list[bytes] = []
            pending_bytes = 0
            stream = self._inflated(f)
            exhausted = False
            while not exhausted:
                try:
                    chunk = next(stream)
                    pending.append(chunk)
                    pending_bytes += len(chunk)
                except StopIteration:
                    exhausted = True
                if pending_bytes < WORK_BUFFER_BYTES and not exhausted:
                    continue
                buf = tail + b"".join(pending)
                pending, pending_bytes = [], 0
                if not buf:
                    continue
                if self.use_c:
                    batches, cut, damage = self._scan_c(buf, start)
                    yield from batches
                    if damage >= 0:
                        self._stop(f"inconsistent object stream (about {len(buf) - damage} bytes "
                                   f"before byte {self.bytes_done})")
                        return
                    tail = buf[cut:]
                    continue
                b = np.frombuffer(buf, np.uint8)
                try:
                    pos, cut = find_objects(b)
                except BlfDamage as exc:
                    pos, cut = _walk_until(b, int(exc.args[0]))
                    self._stop(f"inconsistent object stream (about {len(buf) - int(exc.args[0])} bytes "
                               f"before byte {self.bytes_done})")
                    yield from self._frames(b, pos, start)
                    return
                tail = buf[cut:]
                yield from self._frames(b, pos, start)
            if len(tail) >= 16 and not self.report.truncated:
                self._stop("file ends inside an object (last container incomplete)")
            if not self.report.truncated and self.bytes_total and self.claimed_bytes > self.bytes_total:
                # cut between two containers (a copy or download that stopped): nothing inside
                # the file shows it, its header does
                self._stop(f"the file has {self.bytes_total} bytes where its header records {self.claimed_bytes}: "
                           "the rest of the log is missing")

    def _scan_c(self, buf: bytes, start_ns: int) -> tuple[list[FrameBatch], int, int]:
        """The C scanner over one working buffer: (batches, tail start, damage offset or -1)."""
        cap = len(buf) // 16 + 1
        t = np.empty(cap, np.int64)
        ids = np.empty(cap, np.uint32)
        bus = np.empty(cap, np.uint16)
        length = np.empty(cap, np.uint8)
        kind = np.empty(cap, np.uint8)
        data = np.empty((cap, 64), np.uint8)
        k, cut, damage, n_err, n_rtr, n_other, n_badver = _blfscan.scan(buf, start_ns, t, ids, bus, length, kind,
                                                                         data)
        rep = self.report
        rep.error_frames += n_err
        rep.remote_frames += n_rtr
        rep.other_objects += n_other
        rep.data_frames += k
        if n_badver:
            rep.warnings.append(f"{n_badver} objects with unknown header version skipped")
        if k == 0:
            return [], cut, damage
        t, ids, bus, length, kind, data = t[:k], ids[:k], bus[:k], length[:k], kind[:k], data[:k]
        wide = (length > 8) | ((kind & 2) != 0)
        out = []
        for sel, width in ((~wide, 8), (wide, _width(length[wide]) if wide.any() else 8)):
            if not sel.any():
                continue
            idx = np.flatnonzero(sel) if not sel.all() else slice(None)
            out.append(FrameBatch(t[idx], ids[idx], (kind[idx] & 1) != 0, bus[idx], length[idx],
                                  (kind[idx] & 2) != 0, np.ascontiguousarray(data[idx, :width])))
        return out, cut, damage

    def _frames(self, b: np.ndarray, pos: np.ndarray, start_ns: int) -> list[FrameBatch]:
        """Frames of the objects at ``pos``: one batch per object kind, time order within each.

        Object header words (``<4sHHLL`` then ``<LHHQ``/``<LBxHQ8x``) are gathered as four
        64-bit words per object and split with shifts: header version, size, type, flags,
        timestamp.
        """
        rep = self.report
        if pos.size == 0:
            return []
        buf = _Buf(b)
        head = buf.words(pos, 4)
        hver = (head[:, 0] >> np.uint64(48)).astype(np.int64)
        otype = (head[:, 1] >> np.uint64(32)).astype(np.int64)
        is_err = (otype == CAN_ERROR) | (otype == CAN_ERROR_EXT)
        rep.error_frames += int(is_err.sum())
        known = ((otype == CAN_MESSAGE) | (otype == CAN_MESSAGE2) | (otype == CAN_FD_MESSAGE)
                 | (otype == CAN_FD_MESSAGE_64))
        rep.other_objects += int((~known & ~is_err).sum())
        keep = known & ((hver == 1) | (hver == 2))
        if (known & ~keep).any():
            rep.warnings.append(f"{int((known & ~keep).sum())} objects with unknown header version skipped")
        out = []
        for kinds, fn in (((CAN_MESSAGE, CAN_MESSAGE2), _classic), ((CAN_FD_MESSAGE,), _fd),
                          ((CAN_FD_MESSAGE_64,), _fd64)):
            sel = keep & ((otype == kinds[0]) | (otype == kinds[-1]))
            if not sel.any():
                continue
            p = pos[sel]
            h = head[sel]
            flags = h[:, 2] & np.uint64(0xFFFFFFFF)
            ts = h[:, 3].view(np.int64)
            t_ns = start_ns + np.where(flags == 1, ts * 10_000, ts)
            payload = p + np.where(hver[sel] == 1, 32, 40)
            cols = fn(buf, p, payload)
            remote = cols.pop("remote")
            n_remote = int(remote.sum())
            rep.remote_frames += n_remote
            if n_remote:
                ok = ~remote
                batch = FrameBatch(t_ns=t_ns[ok], **{k: v[ok] for k, v in cols.items()})
            else:
                batch = FrameBatch(t_ns=t_ns, **cols)
            rep.data_frames += len(batch)
            out.append(batch)
        return out


class _Buf:
    """A working buffer with little-endian integer views at each byte alignment.

    Gathering ``u4`` values at arbitrary offsets through a view of the right alignment is
    one fancy index, several times cheaper than gathering bytes and reassembling them.
    """

    def __init__(self, b: np.ndarray):
        self.b = b
        self._views: dict[tuple[int, int], np.ndarray] = {}

    def _view(self, nbytes: int, k: int) -> np.ndarray:
        v = self._views.get((nbytes, k))
        if v is None:
            count = (self.b.size - k) // nbytes
            v = self._views[(nbytes, k)] = np.frombuffer(self.b.data, f"<u{nbytes}", count=count, offset=k)
        return v

    def u(self, offsets: np.ndarray, nbytes: int) -> np.ndarray:
        if offsets.size == 0:
            return np.empty(0, f"<u{nbytes}")
        r = offsets % nbytes
        r0 = int(r[0])
        if np.all(r == r0):
            return self._view(nbytes, r0)[(offsets - r0) // nbytes]
        out = np.empty(offsets.size, f"<u{nbytes}")
        for k in range(nbytes):
            m = r == k
            if m.any():
                out[m] = self._view(nbytes, k)[(offsets[m] - k) // nbytes]
        return out

    def words(self, offsets: np.ndarray, count: int) -> np.ndarray:
        """``count`` consecutive little-endian 64-bit words at each offset: (n, count) uint64."""
        out = np.empty((offsets.size, count), np.uint64)
        if offsets.size == 0:
            return out
        r = offsets & 7
        classes = np.flatnonzero(np.bincount(r, minlength=8))
        for k in classes:
            # rows of `count` words starting at every word: taking whole rows copies
            # contiguous bytes, much cheaper than a 2-D fancy index
            rows = np.lib.stride_tricks.sliding_window_view(self._view(8, int(k)), count)
            if classes.size == 1:
                out[:] = rows[(offsets - k) >> 3]
            else:
                m = r == k
                out[m] = rows[(offsets[m] - k) >> 3]
        return out

    def rows(self, offsets: np.ndarray, width: int) -> np.ndarray:
        """``width`` bytes (a multiple of 8) at each offset, as an (n, width) uint8 array."""
        return self.words(offsets, width // 8).view(np.uint8).reshape(offsets.size, width)


def _walk_until(b: np.ndarray, damage_at: int) -> tuple[np.ndarray, int]:
    """Objects of a damaged buffer that lie wholly before the damage."""
    cand = signatures(b)
    cand = cand[cand < damage_at]
    if cand.size == 0:
        return np.empty(0, np.int64), 0
    try:
        pos, cut = _walk(b[:damage_at], cand)
    except BlfDamage as exc:
        return _walk_until(b, int(exc.args[0])) if int(exc.args[0]) < damage_at else (np.empty(0, np.int64), 0)
    return pos, cut


def _classic(buf: _Buf, p: np.ndarray, q: np.ndarray) -> dict:
    """CAN_MESSAGE / CAN_MESSAGE2: channel u16, flags u8, dlc u8, id u32, data[8]."""
    w = buf.words(q, 2)
    head = w[:, 0]  # channel | flags << 16 | dlc << 24 | id << 32
    raw_id = (head >> np.uint64(32)).astype(np.uint32)
    length = np.minimum((head >> np.uint64(24)) & np.uint64(0xFF), 8).astype(np.uint8)
    data = w[:, 1:].view(np.uint8).reshape(q.size, 8)
    return dict(
        can_id=raw_id & np.uint32(0x1FFFFFFF), extended=(raw_id & np.uint32(0x80000000)) != 0,
        bus=(head & np.uint64(0xFFFF)).astype(np.uint16), length=length, fd=np.zeros(p.size, bool),
        data=_mask_bytes(data, length), remote=(head & np.uint64(0x800000)) != 0,
    )


def _fd(buf: _Buf, p: np.ndarray, q: np.ndarray) -> dict:
    """CAN_FD_MESSAGE: channel u16, flags u8, dlc u8, id u32, frame_len u32, bits u8,
    fd_flags u8, valid_bytes u8, 5 pad, data[64]."""
    head = buf.u(q, 4)
    raw_id = buf.u(q + 4, 4)
    word = buf.u(q + 12, 4)  # bit_count | fd_flags << 8 | valid_bytes << 16
    valid = np.minimum((word >> 16) & 0xFF, 64).astype(np.uint8)
    return dict(
        can_id=raw_id & 0x1FFFFFFF, extended=(raw_id & 0x80000000) != 0,
        bus=(head & 0xFFFF).astype(np.uint16), length=valid, fd=((word >> 8) & 0x1) != 0,
        data=_mask_bytes(buf.rows(q + 20, _width(valid)), valid), remote=(head & 0x800000) != 0,
    )


def _fd64(buf: _Buf, p: np.ndarray, q: np.ndarray) -> dict:
    """CAN_FD_MESSAGE_64 (struct ``<BBBBLLLLLLLHBBL``, 40 bytes, then the data).

    As python-can (its issue 1905): the data field may hold fewer than ``valid_bytes``
    bytes; the missing ones read as zero, as in CANoe.
    """
    b = buf.b
    head = buf.u(q, 4)  # channel | dlc << 8 | valid << 16 | tx_count << 24
    raw_id = buf.u(q + 4, 4)
    flags = buf.u(q + 12, 4)
    valid = ((head >> 16) & 0xFF).astype(np.int64)
    obj_size = buf.u(p + 8, 4).astype(np.int64)
    header_size = buf.u(p + 4, 2).astype(np.int64)
    ext_off = b[q + 35].astype(np.int64)
    room = np.where(ext_off != 0, ext_off, obj_size) - header_size - 40
    present = np.clip(np.minimum(valid, room), 0, 64)
    idx = np.minimum(q[:, None] + 40 + np.arange(_width(valid)), b.shape[0] - 1)
    return dict(
        can_id=raw_id & 0x1FFFFFFF, extended=(raw_id & 0x80000000) != 0,
        bus=(head & 0xFF).astype(np.uint16), length=np.minimum(valid, 64).astype(np.uint8),
        fd=(flags & 0x1000) != 0, data=_mask_bytes(b[idx], present), remote=(flags & 0x0010) != 0,
    )


def _width(valid: np.ndarray) -> int:
    """Batch payload width: the longest valid length, rounded up to 8 bytes."""
    longest = int(valid.max(initial=0))
    return max(8, min(64, (longest + 7) // 8 * 8))


_BYTE_MASKS = (np.arange(64)[None, :] < np.arange(65)[:, None]).astype(np.uint8) * np.uint8(0xFF)


def _mask_bytes(data: np.ndarray, n_valid: np.ndarray) -> np.ndarray:
    """Zero every byte at or beyond each row's valid length (untouched when all are full)."""
    n_valid = np.asarray(n_valid)
    if n_valid.size == 0 or int(n_valid.min()) >= data.shape[1]:
        return data
    return data & _BYTE_MASKS[np.minimum(n_valid, 64)][:, : data.shape[1]]
