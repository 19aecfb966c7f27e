"""MCAP reader through the ``mcap`` library: sensor topics to columns, CAN topics to frames.

Records are read in file order with ``mcap``'s stream reader (so a truncated file still
yields every message before the damage, where the seeking reader would need the summary
at the end).  Decoding by message encoding:

* ``json``: a channel's payloads are joined as newline-delimited JSON and parsed at once
  by ``pyarrow.json`` (raw newlines cannot occur inside JSON strings, so replacing them
  is safe); nested objects become dotted columns (``linear_acceleration.z``).
  Payloads pyarrow refuses fall back to ``json.loads``.
* ``cdr`` (ROS 2): ``mcap_ros2``'s decoder from the ``ros2msg`` schema in the file.
* ``protobuf``: ``mcap_protobuf``'s decoder when that package is installed.

Numeric fields (and fixed arrays, as ``field[i]``) become float64 columns; strings are
dropped.  Topics whose schema is a CAN frame (``can_msgs/msg/Frame`` or a JSON object with
``id`` and ``data``) become :class:`FrameBatch` es for the DBC decoder.  Time base: the
record's ``log_time`` (default) or the message's header stamp (``header.stamp`` for ROS 2,
``timestamp`` or ``header.stamp`` for JSON).
"""

from __future__ import annotations

import base64
import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from ..errors import LogFormatError
from .cdr_columns import decode_blocks, plausible
from .frames import FrameBatch, TopicData
from .mcap_chunks import ChunkError, chunk_contents, top_records
from .reader import Reader, ReaderOptions, library_stdout
from .sources import Source

log = logging.getLogger(__name__)
MAGIC = b"\x89MCAP0\r\n"
RECORD_LIMIT = 256 * 1024 * 1024  # bound on a record's claimed size (crafted files)
CAN_SCHEMAS = {"can_msgs/msg/Frame", "can_msgs/Frame", "vehest.CanFrame", "foxglove_can/CanFrame"}


@dataclass
class _Pending:
    """One channel's messages as read: parts of (log times, payloads), payloads being a
    2-D uint8 array (a run of equal-length messages) or a list of bytes."""

    schema: object
    channel: object
    parts: list = field(default_factory=list)

    def add(self, log_ns: np.ndarray, payloads) -> None:
        self.parts.append((log_ns, payloads))

    @property
    def count(self) -> int:
        return sum(t.size for t, _ in self.parts)

    def log_ns(self) -> np.ndarray:
        return np.concatenate([t for t, _ in self.parts]) if self.parts else np.empty(0, np.int64)

    def payloads(self) -> list[bytes]:
        out: list[bytes] = []
        for _, pl in self.parts:
            out.extend(pl if isinstance(pl, list) else [row.tobytes() for row in pl])
        return out

    def blocks(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(row indices, 2-D payload block) covering every message; each block one width."""
        out, start = [], 0
        for t, pl in self.parts:
            if isinstance(pl, np.ndarray):
                out.append((np.arange(start, start + t.size), pl))
            else:
                lengths = np.fromiter((len(x) for x in pl), np.int64, len(pl))
                for width in np.unique(lengths):
                    idx = np.flatnonzero(lengths == width)
                    rows = np.frombuffer(b"".join(pl[i] for i in idx), np.uint8).reshape(idx.size, int(width))
                    out.append((start + idx, rows))
            start += t.size
        return out

    def json_lines(self) -> bytes:
        """All payloads as newline-delimited JSON (raw newlines cannot occur inside strings)."""
        pieces = []
        for _, pl in self.parts:
            if isinstance(pl, np.ndarray):
                block = np.where((pl == 10) | (pl == 13), np.uint8(32), pl)
                pieces.append(np.hstack([block, np.full((block.shape[0], 1), 10, np.uint8)]).tobytes())
            else:
                pieces.append(b"".join(x.replace(b"\n", b" ").replace(b"\r", b" ") + b"\n" for x in pl))
        return b"".join(pieces)


def _flatten(obj, prefix: str, out: dict[str, float]) -> None:
    """Numbers of a decoded ROS 2 / protobuf / JSON object, by dotted path."""
    if isinstance(obj, bool):
        out[prefix] = float(obj)
    elif isinstance(obj, (int, float)):
        out[prefix] = float(obj)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    elif isinstance(obj, (list, tuple, np.ndarray)):
        if len(obj) <= 64:
            for i, v in enumerate(obj):
                _flatten(v, f"{prefix}[{i}]", out)
    elif isinstance(obj, (str, bytes)):
        return
    elif hasattr(obj, "__slots__"):
        for k in obj.__slots__:
            _flatten(getattr(obj, k), f"{prefix}.{k}" if prefix else k, out)
    elif hasattr(obj, "ListFields"):  # protobuf
        for fd, v in obj.ListFields():
            _flatten(v, f"{prefix}.{fd.name}" if prefix else fd.name, out)


def _header_stamp(fields: dict[str, np.ndarray]) -> np.ndarray | None:
    for sec, nsec in (("header.stamp.sec", "header.stamp.nanosec"), ("timestamp.sec", "timestamp.nsec"),
                      ("header.stamp.sec", "header.stamp.nsec"), ("timestamp.sec", "timestamp.nanosec")):
        if sec in fields and nsec in fields:
            return fields[sec].astype(np.int64) * 1_000_000_000 + fields[nsec].astype(np.int64)
    return None


class McapLog(Reader):
    """Read an MCAP file: ``topics`` (sensor data) and CAN ``frames``; counts in ``report``.
    The whole file is read by :meth:`prepare` (topics are decoded at once, per channel)."""

    format = "mcap"
    suffixes = (".mcap",)

    def __init__(self, source: Source, options: ReaderOptions | None = None, *, time_base: str | None = None,
                 topics: set[str] | None = None, fields: dict[str, set[str]] | None = None):
        """``time_base``, ``topics``, ``fields``: as in :class:`ReaderOptions` (given here, they win)."""
        super().__init__(source, options)
        o = self.options
        self.time_base = time_base or o.time_base
        self.wanted = topics if topics is not None else o.topics
        self.fields = fields if fields is not None else (o.fields or {})
        self.frames: list[FrameBatch] = []
        self.channel_counts: dict[str, int] = {}
        self._read_done = False

    @staticmethod
    def sniff(head: bytes) -> bool:
        return head.startswith(b"\x89MCAP")

    def prepare(self, progress=None) -> int | None:
        """Read the file; the earliest time of any frame or topic message [ns] (None: empty)."""
        self.read(progress=(lambda d: progress(self.bytes_done, self.bytes_total)) if progress else None)
        firsts = [int(b.t_ns.min()) for b in self.frames if len(b)]
        firsts += [int(td.t_ns.min()) for td in self.topics.values() if td.t_ns.size]
        return min(firsts) if firsts else None

    def read(self, progress=None) -> "McapLog":
        if self._read_done:
            return self
        self._read_done = True
        from mcap.records import Schema

        with self.src.open() as f:
            head = f.read(8)
            if head != MAGIC:
                raise LogFormatError(f"{self.path}: not an MCAP file (bad magic bytes)")
            schemas: dict[int, object] = {}
            channels: dict[int, object] = {}
            pending: dict[int, _Pending] = {}

            def take(ch_ids: np.ndarray, log_ns: np.ndarray, payloads) -> None:
                for cid in np.unique(ch_ids).tolist() if ch_ids.size > 1 else ch_ids.tolist():
                    ch = channels.get(cid)
                    if ch is None:
                        continue
                    sel = ch_ids == cid
                    count = int(sel.sum())
                    self.channel_counts[ch.topic] = self.channel_counts.get(ch.topic, 0) + count
                    if self.wanted is not None and ch.topic not in self.wanted:
                        continue
                    p = pending.get(cid)
                    if p is None:
                        p = pending[cid] = _Pending(schemas.get(ch.schema_id), ch)
                    if count == ch_ids.size:
                        p.add(log_ns, payloads)
                    elif isinstance(payloads, np.ndarray):
                        p.add(log_ns[sel], payloads[sel])
                    else:
                        p.add(log_ns[sel], [payloads[i] for i in np.flatnonzero(sel)])

            def meta(rec) -> None:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                else:
                    channels[rec.id] = rec
                    self.channel_counts.setdefault(rec.topic, 0)

            damaged: list[str] = []  # one line per chunk that was (partly) dropped
            try:
                f.seek(8)
                for item in top_records(f, self.bytes_total, RECORD_LIMIT):
                    kind = item[0]
                    if kind == "chunk":
                        at = f.tell()
                        items, why = [], None
                        try:  # a damaged chunk costs its own records only
                            for inner in chunk_contents(item[1]):
                                items.append(inner)
                        except Exception as exc:  # noqa: BLE001 - mcap and numpy raise several types
                            why = f"{type(exc).__name__}: {exc}" if not isinstance(exc, ChunkError) else str(exc)
                        for inner in items:
                            if inner[0] == "messages":
                                take(*inner[1:])
                            else:
                                meta(inner[1])
                        if why:
                            kept = sum(it[1].size for it in items if it[0] == "messages")
                            damaged.append(f"before byte {at}: {why}" + (f" ({kept} messages before it kept)"
                                                                        if kept else ""))
                    elif kind == "messages":
                        take(*item[1:])
                    else:
                        meta(item[1])
                    if progress is not None:
                        pos = f.tell()
                        progress(pos - self.bytes_done)
                        self.bytes_done = pos
            except Exception as exc:  # mcap raises several types on damaged input
                self.report.truncated = True
                self.report.warnings.append(
                    f"{self.path.name}: reading stopped near byte {f.tell()}: {type(exc).__name__}: {exc}; "
                    "messages before it were kept")
        if damaged:
            self.report.truncated = True
            self.report.warnings.append(f"{self.path.name}: {len(damaged)} damaged chunks skipped, the rest was "
                                        f"read (first {damaged[0]})")
        for p in pending.values():
            self._decode(p)
        return self

    # -- decoding ------------------------------------------------------------------------------
    def _decode(self, p: _Pending) -> None:
        ch, schema = p.channel, p.schema
        schema_name = getattr(schema, "name", "") or ""
        enc = ch.message_encoding
        log_ns = p.log_ns()
        try:
            first = p.parts[0][1][0]
            first = first.tobytes() if isinstance(first, np.ndarray) else first
            if enc == "json" and _looks_like_can_json(first):
                raw_rows, ok = self._json_each(ch.topic, p.payloads())
                rows_fields, log_ns = None, log_ns[ok]
                schema_name = schema_name or "vehest.CanFrame"
            elif enc == "json":
                rows_fields, raw_rows, ok = self._decode_json(p, self.fields.get(ch.topic))
                if ok is not None:
                    log_ns = log_ns[ok]
            elif enc == "cdr" and schema_name not in CAN_SCHEMAS:
                (rows_fields, ok), raw_rows = self._decode_cdr(schema, p), None
                log_ns = log_ns[ok]
            elif enc in ("cdr", "protobuf"):
                raw_rows = self._decode_objects(enc, schema, p.payloads())
                rows_fields = None
            else:
                self.report.warnings.append(f"topic {ch.topic}: message encoding '{enc}' not supported; skipped")
                return
        except Exception as exc:
            self.report.warnings.append(f"topic {ch.topic}: cannot decode ({type(exc).__name__}: {exc}); skipped")
            return
        if schema_name in CAN_SCHEMAS:
            self._can_frames(ch.topic, log_ns, raw_rows, rows_fields)
            return
        if rows_fields is None:
            rows_fields = _columns([_flat(o) for o in raw_rows])
        t_ns = log_ns
        if self.time_base == "header":
            stamp = _header_stamp(rows_fields)
            if stamp is None:
                self.report.warnings.append(f"topic {ch.topic}: no header stamp; using log_time")
            else:
                t_ns = stamp
        self.topics[ch.topic] = TopicData(ch.topic, schema_name, enc, t_ns, rows_fields, int(t_ns.size))

    def _decode_json(self, p: _Pending, only: set[str] | None = None):
        import pyarrow as pa
        import pyarrow.json as pj

        parse = pj.ParseOptions()
        if only and not any("[" in f for f in only):
            if self.time_base == "header":
                only = set(only) | {"header.stamp.sec", "header.stamp.nanosec", "timestamp.sec", "timestamp.nsec"}
            parse = pj.ParseOptions(explicit_schema=_arrow_schema(only), unexpected_field_behavior="ignore")
        try:
            table = pj.read_json(pa.py_buffer(p.json_lines()), read_options=pj.ReadOptions(block_size=1 << 24),
                                 parse_options=parse)
            if table.num_rows != p.count:
                raise ValueError("row count mismatch")
            return _arrow_columns(table), None, None
        except Exception:  # noqa: BLE001 - pyarrow refuses the block: message by message
            objs, ok = self._json_each(p.channel.topic, p.payloads())
            return _columns([_flat(o) for o in objs]), objs, ok

    def _json_each(self, topic: str, payloads: list[bytes]) -> tuple[list, np.ndarray]:
        """Each payload parsed alone: (the objects that parse, a mask of them); the others are
        counted in one warning (one malformed message never costs its topic)."""
        objs, ok = [], np.zeros(len(payloads), bool)
        for i, pl in enumerate(payloads):
            try:
                obj = json.loads(pl)
            except (ValueError, UnicodeDecodeError, RecursionError):
                continue
            if isinstance(obj, dict):
                objs.append(obj)
                ok[i] = True
        bad = int((~ok).sum())
        if bad:
            first = int(np.flatnonzero(~ok)[0])
            self.report.warnings.append(f"topic {topic}: {bad} message{'s' if bad > 1 else ''} not valid JSON "
                                        f"objects, skipped (the first is message {first + 1})")
        return objs, ok

    def _decode_cdr(self, schema, p: _Pending) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """ROS 2 CDR: columnar where the layout repeats (see ``cdr_columns``), else per message;
        ``(columns, mask of the messages kept)``: a message that cannot be one of its schema is
        left out (it could make a decoder loop for hours), with a warning."""
        decoder = self._decoder("cdr", schema)
        text = schema.data.decode("utf-8", "replace")
        n = p.count
        columns, handled = decode_blocks(text, p.blocks(), n, reference=lambda pl: _flat(decoder(pl)))
        keep = np.ones(n, bool)
        rest = np.flatnonzero(~handled)
        if rest.size:
            payloads = p.payloads()
            ok = np.array([plausible(text, payloads[i]) for i in rest], bool)
            if not ok.all():
                self.report.warnings.append(
                    f"topic {p.channel.topic}: {int((~ok).sum())} messages with a sequence of millions of empty "
                    f"elements (damaged or hostile) were left out (the first is message {int(rest[~ok][0]) + 1})")
                keep[rest[~ok]] = False
                rest = rest[ok]
            slow = _columns([_flat(decoder(payloads[i])) for i in rest])
            for k, v in slow.items():
                if k not in columns:
                    columns[k] = np.full(n, np.nan)
                columns[k][rest] = v
        if not keep.all():
            columns = {k: v[keep] for k, v in columns.items()}
        return columns, keep

    def _decoder(self, enc: str, schema):
        if enc == "cdr":
            from mcap_ros2.decoder import DecoderFactory
        else:
            try:
                from mcap_protobuf.decoder import DecoderFactory
            except ImportError:
                raise RuntimeError("protobuf topics need 'pip install mcap-protobuf-support'") from None
        with library_stdout("mcap_ros2"):  # it prints schema errors
            decoder = DecoderFactory().decoder_for(enc, schema)
        if decoder is None:
            raise RuntimeError(f"no decoder for schema '{getattr(schema, 'name', '?')}'")
        return decoder

    def _decode_objects(self, enc: str, schema, payloads: list[bytes]) -> list:
        decoder = self._decoder(enc, schema)
        return [decoder(pl) for pl in payloads]

    def _can_frames(self, topic: str, log_ns: np.ndarray, objs, fields) -> None:
        n = log_ns.size
        data = np.zeros((n, 64), np.uint8)
        length = np.zeros(n, np.uint8)
        can_id = np.zeros(n, np.uint32)
        ext = np.zeros(n, bool)
        err = np.zeros(n, bool)
        rtr = np.zeros(n, bool)
        bus = np.ones(n, np.uint16)
        bad = np.zeros(n, bool)
        why: dict[str, int] = {}
        for i, o in enumerate(objs):
            get = (o.get if isinstance(o, dict) else lambda k, d=None, o=o: getattr(o, k, d))
            try:
                fields = _can_fields(get)
            except (TypeError, ValueError, OverflowError) as exc:
                bad[i] = True
                why[str(exc)] = why.get(str(exc), 0) + 1
                continue
            payload, k, can_id[i], ext[i], err[i], rtr[i], bus[i] = fields
            data[i, :k] = np.frombuffer(payload[:k], np.uint8)
            length[i] = k
        if bad.any():
            reasons = "; ".join(f"{r} ({c})" for r, c in list(why.items())[:3])
            self.report.warnings.append(f"topic {topic}: {int(bad.sum())} messages are not CAN frames and were "
                                        f"skipped: {reasons}")
        self.report.error_frames += int((err & ~bad).sum())
        self.report.remote_frames += int((rtr & ~err & ~bad).sum())
        keep = ~err & ~rtr & ~bad
        self.report.data_frames += int(keep.sum())
        width = 64 if length.max(initial=0) > 8 else 8
        self.frames.append(FrameBatch(log_ns[keep], can_id[keep], ext[keep], bus[keep], length[keep],
                                      length[keep] > 8, np.ascontiguousarray(data[keep, :width])))

    def __iter__(self) -> Iterator[FrameBatch]:
        self.read()
        yield from self.frames


def _bounded_int(v, lo: int, hi: int, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer)) or not float(v).is_integer():
        raise ValueError(f"{what} {v!r} is not an integer")
    if not lo <= int(v) <= hi:
        raise ValueError(f"{what} {int(v)} outside {lo}-{hi}")
    return int(v)


def _can_fields(get) -> tuple:
    """One CAN-in-JSON (or can_msgs) message's fields, validated: ``(payload, valid length,
    id, extended, error, remote, bus)``; ``ValueError`` naming what no CAN frame can have."""
    payload = get("data", b"")
    if isinstance(payload, str):
        try:
            payload = bytes.fromhex(payload)
        except ValueError:
            payload = base64.b64decode(payload, validate=True)
    if isinstance(payload, (list, tuple)):
        payload = bytes(_bounded_int(b, 0, 255, "data byte") for b in payload[:65])
    payload = bytes(bytearray(payload))
    if len(payload) > 64:
        raise ValueError(f"{len(payload)} data bytes (CAN FD has at most 64)")
    dlc = _bounded_int(get("dlc", get("len", len(payload))) or 0, 0, 64, "dlc")
    k = min(len(payload), dlc if dlc else len(payload))
    ext_given = get("is_extended", get("extended", None))
    can_id = _bounded_int(get("id", 0), 0, (1 << 29) - 1 if ext_given is not False else (1 << 11) - 1, "id")
    bus = _bounded_int(get("bus", get("channel", 1)) or 1, 1, 65535, "bus")
    ext = bool(ext_given) if ext_given is not None else can_id > 0x7FF
    return payload, k, can_id, ext, bool(get("is_error", get("error", False))), \
        bool(get("is_rtr", get("remote", False))), bus


def _looks_like_can_json(payload: bytes) -> bool:
    try:
        obj = json.loads(payload)
    except ValueError:
        return False
    return isinstance(obj, dict) and "id" in obj and "data" in obj


def _flat(obj) -> dict[str, float]:
    out: dict[str, float] = {}
    _flatten(obj, "", out)
    return out


def _columns(rows: list[dict[str, float]]) -> dict[str, np.ndarray]:
    names: dict[str, None] = {}
    for r in rows:
        for k in r:
            names.setdefault(k, None)
    return {k: np.array([r.get(k, np.nan) for r in rows], np.float64) for k in names}


def _arrow_schema(paths: set[str]):
    """A nested pyarrow schema holding only ``paths`` (dotted), all float64."""
    import pyarrow as pa

    tree: dict = {}
    for path in paths:
        node = tree
        parts = path.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node.setdefault(parts[-1], None)

    def build(node: dict) -> list:
        return [pa.field(k, pa.float64() if v is None else pa.struct(build(v))) for k, v in node.items()]

    return pa.schema(build(tree))


def _arrow_columns(table) -> dict[str, np.ndarray]:
    import pyarrow as pa

    out: dict[str, np.ndarray] = {}

    def walk(arr, name):
        t = arr.type
        if pa.types.is_struct(t):
            for i in range(t.num_fields):
                walk(arr.field(i), f"{name}.{t.field(i).name}" if name else t.field(i).name)
        elif pa.types.is_integer(t) or pa.types.is_floating(t) or pa.types.is_boolean(t):
            out[name] = arr.to_numpy(zero_copy_only=False).astype(np.float64) if arr.null_count == 0 else \
                arr.cast(pa.float64()).fill_null(float("nan")).to_numpy(zero_copy_only=False)
        elif pa.types.is_list(t) or pa.types.is_large_list(t):
            lengths = arr.value_lengths().to_numpy(zero_copy_only=False)
            if arr.null_count == 0 and lengths.size and (lengths == lengths[0]).all() and 0 < lengths[0] <= 64:
                flat = arr.flatten()
                if pa.types.is_integer(flat.type) or pa.types.is_floating(flat.type):
                    mat = flat.to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, int(lengths[0]))
                    for i in range(mat.shape[1]):
                        out[f"{name}[{i}]"] = mat[:, i].copy()

    for name, col in zip(table.column_names, table.columns):
        walk(col.combine_chunks(), name)
    return out
