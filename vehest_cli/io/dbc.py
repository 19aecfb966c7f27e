"""DBC decoding, vectorised per arbitration id over numpy payload arrays.

The database comes from cantools (DBC, KCD, ARXML, SYM: whatever ``cantools.database.load_file``
reads); the decoding does not call ``decode_message`` per frame.  For each signal a decode
plan is computed once (the idea of cantools' ``conversion.py``: choose the cheapest strategy
per signal up front) and then applied to all frames of its message at once:

* little endian (Intel): the LSB is DBC bit ``start``; with ``b0 = start // 8`` the bytes
  ``b0..b1`` are combined little-endian into a uint64, shifted right by ``start % 8``, masked;
* big endian (Motorola): the MSB is at network bit ``m0 = 8*(start//8) + 7 - start%8``
  (cantools ``utils.start_bit``); the bytes are combined big-endian and shifted right by
  ``8*nbytes - (m0 % 8) - length``;
* two's-complement sign extension, IEEE float signals viewed as float32/float64;
* physical value ``raw * scale + offset`` in float64, as cantools' linear conversion;
* multiplexed signals are valid only where their multiplexer's raw value is one of their
  ``multiplexer_ids`` (recursively, for nested multiplexing): elsewhere NaN;
* a frame shorter than the bytes a signal needs leaves that signal NaN in that frame
  (the other signals still decode) and is counted.

J1939 matching (``j1939=True``, or by default when a DBC says J1939: ``says_j1939``): 29-bit
frames match a DBC message by PGN, ignoring priority
and source address; for PDU1 (PF < 240) the destination byte is not part of the PGN.
"""

from __future__ import annotations

import difflib
import logging
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .frames import FrameBatch

log = logging.getLogger(__name__)


def load_databases(paths: list[Path]):
    """Load DBC/KCD/ARXML files with cantools into one list of databases (``load_one`` each,
    its warning logged).  The readers take the cached plans instead (``dbc_cache.load_plans``)."""
    dbs = []
    for p in paths:
        db, warning = load_one(Path(p))
        if warning:
            log.warning("%s: %s", p, warning)
        dbs.append(db)
    return dbs


def load_one(p: Path):
    """``(cantools database, warning or None)``: strict, else (overlapping signals, signals
    outside the frame) non-strict with a warning; a file cantools cannot parse at all is a
    ``ConfigError`` naming the file and cantools' reason."""
    import cantools

    if not p.is_file():
        raise ConfigError(f"DBC file not found: {p}")
    try:
        return cantools.database.load_file(str(p), strict=True), None
    except Exception as strict_exc:  # cantools raises several unrelated types
        try:
            db = cantools.database.load_file(str(p), strict=False)
        except Exception as exc:
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ConfigError(f"{p}: cantools cannot load this database: {reason}") from None
        return db, f"loaded non-strict ({str(strict_exc).splitlines()[0][:200]})"


def says_j1939(databases) -> bool:
    """A database says J1939 when its ``ProtocolType`` attribute is J1939 or one of its
    messages is a ``J1939PG`` frame (cantools: ``message.protocol == "j1939"``)."""
    for db in databases:
        attrs = getattr(getattr(db, "dbc", None), "attributes", None) or {}
        proto = attrs.get("ProtocolType")
        if proto is not None and str(getattr(proto, "value", proto)).strip().upper() == "J1939":
            return True
        if any(getattr(m, "protocol", None) == "j1939" for m in db.messages):
            return True
    return False


def _says_j1939(db) -> bool:
    return db.j1939 if hasattr(db, "j1939") and isinstance(db.j1939, bool) else says_j1939([db])


def _plan_logged(msg) -> "MessagePlan":
    plan = MessagePlan.from_cantools(msg)
    for d in plan.dropped:
        log.warning("%s", d)
    return plan


def sa_of(frame_id: np.ndarray | int):
    """J1939 source address: the low byte of a 29-bit id."""
    return (np.asarray(frame_id, dtype=np.uint32) & 0xFF).astype(np.uint32)


def pgn_of(frame_id: np.ndarray | int):
    """J1939 PGN of 29-bit frame ids: bits 8-25, with PS dropped for PDU1 (PF < 240)."""
    fid = np.asarray(frame_id, dtype=np.uint32)
    pgn = (fid >> 8) & 0x3FFFF
    pf = (pgn >> 8) & 0xFF
    return np.where(pf < 240, pgn & 0x3FF00, pgn).astype(np.uint32)


def j1939_valid_limit(length_bits: int) -> int:
    """The first raw value that is not data, for a J1939 parameter of ``length_bits`` (SAE
    J1939-71, parameter ranges): of a byte or more, ``0xFB`` in the top byte and above are
    reserved, error (``0xFE..``) or not available (``0xFF..``); of 2 to 7 bits the top two
    values are error and not available (a 2-bit state: 0 off, 1 on, 2 error, 3 not
    available).  A 1-bit signal is always data."""
    if length_bits >= 8:
        return 0xFB << (length_bits - 8)
    return (1 << length_bits) - 2 if length_bits >= 2 else 2


MAX_FRAME_BYTES = 64  # CAN FD: a signal beyond this byte is in no frame


@dataclass
class SignalPlan:
    name: str
    byte0: int
    nbytes: int
    shift: int
    length: int
    big_endian: bool
    signed: bool
    is_float: bool
    scale: float
    offset: float
    mux_signal: str | None
    mux_ids: tuple[int, ...]
    unit: str
    choices: dict[int, str]
    is_multiplexer: bool = False

    @property
    def need_bytes(self) -> int:
        return self.byte0 + self.nbytes

    @classmethod
    def from_cantools(cls, sig) -> "SignalPlan":
        length = int(sig.length)
        if sig.byte_order == "big_endian":
            m0 = 8 * (sig.start // 8) + (7 - sig.start % 8)
            byte0, last = m0 // 8, (m0 + length - 1) // 8
            nbytes = last - byte0 + 1
            shift = 8 * nbytes - (m0 % 8) - length
        else:
            byte0, last = sig.start // 8, (sig.start + length - 1) // 8
            nbytes = last - byte0 + 1
            shift = sig.start % 8
        choices = {int(k): str(v) for k, v in (sig.choices or {}).items()}
        return cls(
            name=sig.name, byte0=byte0, nbytes=nbytes, shift=shift, length=length,
            big_endian=sig.byte_order == "big_endian", signed=bool(sig.is_signed),
            is_float=bool(sig.is_float), scale=float(sig.scale), offset=float(sig.offset),
            mux_signal=sig.multiplexer_signal, mux_ids=tuple(sig.multiplexer_ids or ()),
            unit=sig.unit or "", choices=choices, is_multiplexer=bool(sig.is_multiplexer),
        )

    def raw(self, le: np.ndarray, be: np.ndarray) -> np.ndarray:
        """Raw field (uint64) of every row, from the payload seen as 64-bit words.

        ``le[:, w]``: bytes ``8w..8w+7`` as a little-endian integer; ``be[:, w]``: the same
        bytes big-endian.  A field inside one word is one shift and mask; a field
        straddling two words joins the two parts.
        """
        n = self.length
        mask = np.uint64((1 << n) - 1)
        if not self.big_endian:
            start = self.byte0 * 8 + self.shift  # LSB position, Intel numbering
            w, s = divmod(start, 64)
            if s + n <= 64:
                return (le[:, w] >> np.uint64(s)) & mask
            return ((le[:, w] >> np.uint64(s)) | (le[:, w + 1] << np.uint64(64 - s))) & mask
        m0 = self.byte0 * 8 + (8 * self.nbytes - self.shift - n)  # MSB, network (msb-first) numbering
        w, r = divmod(m0, 64)
        if r + n <= 64:
            return (be[:, w] >> np.uint64(64 - r - n)) & mask
        nh = 64 - r
        nl = n - nh
        return (((be[:, w] & np.uint64((1 << nh) - 1)) << np.uint64(nl)) | (be[:, w + 1] >> np.uint64(64 - nl))) & mask

    def physical(self, raw: np.ndarray) -> np.ndarray:
        """Signed / float interpretation, then ``raw * scale + offset`` in float64."""
        if self.is_float:
            if self.length == 32:
                with np.errstate(invalid="ignore"):  # signalling NaNs in random payloads
                    value = raw.astype(np.uint32).view(np.float32).astype(np.float64)
            else:
                value = raw.view(np.float64).copy()
        elif self.signed:
            k = np.uint64(64 - self.length)  # sign-extend: shift up, arithmetic shift down
            value = ((raw << k).view(np.int64) >> np.int64(k)).astype(np.float64)
        else:
            value = raw.astype(np.float64)
        if self.scale != 1.0 or self.offset != 0.0:
            # a float signal's huge raw value times its scale is inf, as in cantools: no numpy warning on stderr
            with np.errstate(over="ignore", invalid="ignore"):
                value = value * self.scale + self.offset
        return value


@dataclass
class MessagePlan:
    name: str
    frame_id: int
    extended: bool
    length: int
    signals: list[SignalPlan]
    senders: list[str] = field(default_factory=list)
    j1939: bool = False  # J1939 parameter ranges: "error" and "not available" raw values are NaN
    dropped: list[str] = field(default_factory=list)  # why a DBC signal has no plan (from_cantools)

    @property
    def need_bytes(self) -> int:
        """Bytes a frame must carry for every signal to decode."""
        return max((s.need_bytes for s in self.signals), default=0)

    @classmethod
    def from_cantools(cls, msg) -> "MessagePlan":
        """The message's plan; a signal the DBC places beyond a 64-byte frame (or longer than
        64 bits) is in no frame and gets no plan, named in ``dropped`` (a hostile start bit
        would otherwise size the decoder's padded payload array)."""
        plans, dropped = [], []
        for s in msg.signals:
            p = SignalPlan.from_cantools(s)
            if p.need_bytes > MAX_FRAME_BYTES or not 0 < p.length <= 64 or p.byte0 < 0:
                dropped.append(f"{msg.name}.{s.name}: bits {s.start}+{s.length} lie outside any CAN frame "
                               f"({MAX_FRAME_BYTES} bytes); not decoded")
                continue
            plans.append(p)
        return cls(msg.name, int(msg.frame_id), bool(msg.is_extended_frame), int(msg.length), plans,
                   list(msg.senders or []), dropped=dropped)

    def decode(self, data: np.ndarray, lengths: np.ndarray,
               names: set[str] | None = None) -> tuple[dict[str, np.ndarray], int]:
        """Physical values of the signals (all, or ``names``) for the given frames, NaN where absent.

        Returns ``(values, short_frames)`` where ``short_frames`` counts frames too short
        for at least one signal.
        """
        words = max(1, -(-max(data.shape[1], self.need_bytes) // 8))
        if data.shape[1] != words * 8 or not data.flags.c_contiguous:
            padded = np.zeros((data.shape[0], words * 8), np.uint8)
            padded[:, :data.shape[1]] = data
            data = padded
        le = data.view("<u8")
        be = le.byteswap()
        raws: dict[str, np.ndarray] = {}
        valid: dict[str, np.ndarray] = {}
        values: dict[str, np.ndarray] = {}
        short = np.zeros(data.shape[0], bool)
        for s in self.signals:
            if names is not None and s.name not in names:
                continue
            ok = self._valid(s, le, be, lengths, raws, valid)
            short |= lengths < s.need_bytes
            if self.j1939 and not (s.signed or s.is_float or s.is_multiplexer):
                ok = ok & (raws[s.name] < np.uint64(j1939_valid_limit(s.length)))
            values[s.name] = np.where(ok, s.physical(raws[s.name]), np.nan)
        return values, int(short.sum())

    def _valid(self, s: SignalPlan, le, be, lengths, raws: dict, valid: dict) -> np.ndarray:
        """Frames in which ``s`` is present: long enough, and (multiplexed signals) their
        multiplexer, itself present, selects one of their pages.  Fills ``raws``."""
        if s.name in valid:
            return valid[s.name]
        if s.name not in raws:
            raws[s.name] = s.raw(le, be)
        ok = lengths >= s.need_bytes
        if s.mux_signal is not None:
            mux = self._by_name().get(s.mux_signal)
            if mux is None or not mux.is_multiplexer:
                ok = np.zeros_like(ok)  # cantools' codec drops signals whose multiplexer is not one
            else:
                mux_ok = self._valid(mux, le, be, lengths, raws, valid)
                ok = ok & mux_ok & np.isin(raws[mux.name], np.asarray(s.mux_ids, np.uint64))
        valid[s.name] = ok
        return ok

    def _by_name(self) -> dict[str, SignalPlan]:
        if not hasattr(self, "_names"):
            self._names = {s.name: s for s in self.signals}
        return self._names


@dataclass
class DecodedMessage:
    """Decoded signal streams of one message on one bus (at the frames' own times)."""

    message: str
    bus: int
    t_ns: np.ndarray
    values: dict[str, np.ndarray]
    units: dict[str, str]
    choices: dict[str, dict[int, str]]
    source_address: np.ndarray | None = None  # J1939: each frame's sender


Sink = Callable[["MessagePlan", int, np.ndarray, np.ndarray, np.ndarray, "int | None"], None]


class DbcDecoder:
    """Streaming frame router: ``feed`` frame batches; the frames of each DBC message go to
    ``sink(plan, bus, t_ns, data, lengths, source)`` (still encoded: the aligner decodes them
    when it processes), or, with ``keep=True``, are decoded and kept for ``result()``.  Without
    either it only counts (``vehest info``).

    With J1939 matching, a parameter group sent by several ECUs (CCVS1 from the engine and from
    the instrument cluster, ERC1 from the engine brake, SA 15, and from the driveline retarder,
    SA 16) reaches the sink once per source address (``source``, the id's low byte; ``None``
    for 11-bit frames and without J1939), so their values are never interleaved.
    """

    def __init__(self, databases, j1939: bool | None = None, buses: list[int] | None = None,
                 only: set[str] | None = None, sink: Sink | None = None, keep: bool = False):
        """``databases``: cantools databases, or their plans (``dbc_cache.DatabasePlans``)."""
        databases = list(databases)
        self.j1939_auto = j1939 is None
        self.j1939 = any(_says_j1939(db) for db in databases) if j1939 is None else bool(j1939)
        self.tp_counts: dict | None = None  # J1939 transport-protocol sessions (io/j1939_tp.py), set by read_log
        self.buses = None if buses is None else np.asarray(sorted(buses), np.uint16)
        self.plans: dict[tuple[int, bool], MessagePlan] = {}
        self.by_name: dict[str, MessagePlan] = {}
        for db in databases:
            for msg in db.messages:
                if only is not None and msg.name not in only:
                    continue
                plan = replace(msg) if isinstance(msg, MessagePlan) else _plan_logged(msg)  # a copy: j1939 is set below
                fid = plan.frame_id
                if self.j1939 and plan.extended:
                    fid = int(pgn_of(fid))
                    plan.j1939 = True
                self.plans[(fid, plan.extended)] = plan
                self.by_name[plan.name] = plan
        self.sink = sink
        self.keep = keep
        self.seen_slots: dict[tuple[str, int], int] = {}
        self._t: dict[tuple[str, int], list[np.ndarray]] = {}
        self._v: dict[tuple[str, int], dict[str, list[np.ndarray]]] = {}
        self._sa: dict[tuple[str, int], list[np.ndarray]] = {}  # J1939: each kept frame's source address
        self.frames_seen = 0
        self.frames_decoded = 0
        self.short_frames: dict[str, int] = {}
        self.unknown_ids: dict[tuple[int, bool, int], int] = {}

    def feed(self, batch: FrameBatch) -> None:
        if not len(batch):
            return
        if self.buses is not None:
            batch = batch.take(np.isin(batch.bus, self.buses))
        self.frames_seen += len(batch)
        fid = batch.can_id.astype(np.uint64)
        if self.j1939:
            fid = np.where(batch.extended, pgn_of(batch.can_id), batch.can_id).astype(np.uint64)
        key = fid | (batch.extended.astype(np.uint64) << np.uint64(32)) | (
            batch.bus.astype(np.uint64) << np.uint64(33))
        if self.j1939:  # source address + 1 (0: no source) in bits 49-57
            src = np.where(batch.extended, (batch.can_id.astype(np.uint64) & np.uint64(0xFF)) + np.uint64(1), 0)
            key |= src.astype(np.uint64) << np.uint64(49)
        order = np.argsort(key, kind="stable")
        skey = key[order]
        starts = np.flatnonzero(np.r_[True, skey[1:] != skey[:-1]])
        ends = np.r_[starts[1:], skey.size]
        for a, e in zip(starts, ends):
            k = int(skey[a])
            fid_k, ext_k, bus_k = k & 0xFFFFFFFF, bool((k >> 32) & 1), (k >> 33) & 0xFFFF
            src_k = (k >> 49) - 1 if k >> 49 else None
            plan = self.plans.get((fid_k, ext_k))
            rows = order[a:e]
            if plan is None:
                uk = (int(batch.can_id[rows[0]]) if not self.j1939 else fid_k, ext_k, bus_k)
                self.unknown_ids[uk] = self.unknown_ids.get(uk, 0) + int(e - a)
                continue
            self.frames_decoded += int(e - a)
            slot = (plan.name, bus_k)
            self.seen_slots[slot] = self.seen_slots.get(slot, 0) + int(e - a)
            lengths = batch.length[rows]
            short = int((lengths < plan.need_bytes).sum())
            if short:
                self.short_frames[plan.name] = self.short_frames.get(plan.name, 0) + short
            if self.sink is not None:
                self.sink(plan, bus_k, batch.t_ns[rows], batch.data[rows], lengths, src_k)
            if not self.keep:
                continue
            values, _ = plan.decode(batch.data[rows], lengths)
            self._t.setdefault(slot, []).append(batch.t_ns[rows])
            if src_k is not None:
                self._sa.setdefault(slot, []).append(np.full(len(rows), src_k, np.uint8))
            store = self._v.setdefault(slot, {s.name: [] for s in plan.signals})
            for name, v in values.items():
                store[name].append(v)

    def result(self) -> dict[tuple[str, int], DecodedMessage]:
        out = {}
        for slot, ts in self._t.items():
            plan = self.by_name[slot[0]]
            t_ns = np.concatenate(ts)
            values = {n: np.concatenate(v) for n, v in self._v[slot].items()}
            sa = np.concatenate(self._sa[slot]) if slot in self._sa else None
            if sa is not None and sa.size != t_ns.size:  # some frames 11-bit: no source for any
                sa = None
            if t_ns.size > 1 and (np.diff(t_ns) < 0).any():  # several J1939 sources of one batch, each in order
                order = np.argsort(t_ns, kind="stable")
                t_ns, values = t_ns[order], {n: v[order] for n, v in values.items()}
                sa = sa[order] if sa is not None else None
            out[slot] = DecodedMessage(
                message=slot[0], bus=slot[1], t_ns=t_ns, values=values, source_address=sa,
                units={s.name: s.unit for s in plan.signals},
                choices={s.name: s.choices for s in plan.signals if s.choices},
            )
        return out

    def signal_names(self) -> list[str]:
        return [f"{p.name}.{s.name}" for p in self.by_name.values() for s in p.signals]

    def closest(self, wanted: str, n: int = 3) -> list[str]:
        return difflib.get_close_matches(wanted, self.signal_names(), n=n, cutoff=0.4)
