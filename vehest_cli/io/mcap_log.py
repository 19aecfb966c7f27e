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
from .cdr_columns import decode_blocks
from .frames import FrameBatch
from .mcap_chunks import chunk_contents, top_records
from .reader import Reader, ReaderOptions
from .sources import Source

log = logging.getLogger(__name__)
MAGIC = b"\x89MCAP0\r\n"
RECORD_LIMIT = 256 * 1024 * 1024  # bound on a record's claimed size (crafted files)
CHUNK_LIMIT = 1024 * 1024 * 1024  # bound on a chunk's claimed uncompressed size
CAN_SCHEMAS = {"can_msgs/msg/Frame", "can_msgs/Frame", "vehest.CanFrame", "foxglove_can/CanFrame"}


@dataclass
class TopicData:
    topic: str
    schema: str
    encoding: str
    t_ns: np.ndarray
    fields: dict[str, np.ndarray]
    count: int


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

            try:
                f.seek(8)
                for item in top_records(f, self.bytes_total, RECORD_LIMIT):
                    kind = item[0]
                    if kind == "chunk":
                        for inner in chunk_contents(item[1]):
                            if inner[0] == "messages":
                                take(*inner[1:])
                            else:
                                meta(inner[1])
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
        for p in pending.values():
            self._decode(p)
        return self

    # -- decoding ------------------------------------------------------------------------------
    def _decode(self, p: _Pending) -> None:
        ch, schema = p.channel, p.schema
        schema_name = getattr(schema, "name", "") or ""
        enc = ch.message_encoding
        try:
            first = p.parts[0][1][0]
            first = first.tobytes() if isinstance(first, np.ndarray) else first
            if enc == "json" and _looks_like_can_json(first):
                rows_fields, raw_rows = None, [json.loads(pl) for pl in p.payloads()]
                schema_name = schema_name or "vehest.CanFrame"
            elif enc == "json":
                rows_fields, raw_rows = self._decode_json(p, self.fields.get(ch.topic))
            elif enc == "cdr" and schema_name not in CAN_SCHEMAS:
                rows_fields, raw_rows = self._decode_cdr(schema, p), None
            elif enc in ("cdr", "protobuf"):
                raw_rows = self._decode_objects(enc, schema, p.payloads())
                rows_fields = None
            else:
                self.report.warnings.append(f"topic {ch.topic}: message encoding '{enc}' not supported; skipped")
                return
        except Exception as exc:
            self.report.warnings.append(f"topic {ch.topic}: cannot decode ({type(exc).__name__}: {exc}); skipped")
            return
        log_ns = p.log_ns()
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
        self.topics[ch.topic] = TopicData(ch.topic, schema_name, enc, t_ns, rows_fields, p.count)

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
            return _arrow_columns(table), None
        except Exception:
            objs = [json.loads(pl) for pl in p.payloads()]
            return _columns([_flat(o) for o in objs]), objs

    def _decode_cdr(self, schema, p: _Pending) -> dict[str, np.ndarray]:
        """ROS 2 CDR: columnar where the layout repeats (see ``cdr_columns``), else per message."""
        decoder = self._decoder("cdr", schema)
        text = schema.data.decode("utf-8", "replace")
        n = p.count
        columns, handled = decode_blocks(text, p.blocks(), n, reference=lambda pl: _flat(decoder(pl)))
        rest = np.flatnonzero(~handled)
        if rest.size:
            payloads = p.payloads()
            slow = _columns([_flat(decoder(payloads[i])) for i in rest])
            for k, v in slow.items():
                if k not in columns:
                    columns[k] = np.full(n, np.nan)
                columns[k][rest] = v
        return columns

    def _decoder(self, enc: str, schema):
        import contextlib
        import io

        if enc == "cdr":
            from mcap_ros2.decoder import DecoderFactory
        else:
            try:
                from mcap_protobuf.decoder import DecoderFactory
            except ImportError:
                raise RuntimeError("protobuf topics need 'pip install mcap-protobuf-support'") from None
        with contextlib.redirect_stdout(io.StringIO()):  # mcap_ros2 prints schema errors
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
        for i, o in enumerate(objs):
            get = (o.get if isinstance(o, dict) else lambda k, d=None, o=o: getattr(o, k, d))
            payload = get("data", b"")
            if isinstance(payload, str):
                try:
                    payload = bytes.fromhex(payload)
                except ValueError:
                    payload = base64.b64decode(payload)
            payload = bytes(bytearray(payload))
            dlc = int(get("dlc", get("len", len(payload))) or 0)
            k = min(len(payload), dlc if dlc else len(payload), 64)
            data[i, :k] = np.frombuffer(payload[:k], np.uint8)
            length[i] = k
            can_id[i] = int(get("id", 0)) & 0x1FFFFFFF
            ext[i] = bool(get("is_extended", get("extended", can_id[i] > 0x7FF)))
            err[i] = bool(get("is_error", get("error", False)))
            rtr[i] = bool(get("is_rtr", get("remote", False)))
            bus[i] = int(get("bus", get("channel", 1)) or 1)
        self.report.error_frames += int(err.sum())
        self.report.remote_frames += int((rtr & ~err).sum())
        keep = ~err & ~rtr
        self.report.data_frames += int(keep.sum())
        width = 64 if length.max(initial=0) > 8 else 8
        self.frames.append(FrameBatch(log_ns[keep], can_id[keep], ext[keep], bus[keep], length[keep],
                                      length[keep] > 8, np.ascontiguousarray(data[keep, :width])))

    def __iter__(self) -> Iterator[FrameBatch]:
        self.read()
        yield from self.frames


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
