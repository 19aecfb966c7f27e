"""Columnar decoding of ROS 2 CDR messages whose layout repeats from message to message.

``mcap_ros2`` decodes one message at a time into Python objects (tens of microseconds per
``sensor_msgs/msg/Imu``).  Sensor topics almost always repeat one layout: the only
variable parts are strings (``header.frame_id``) and sequences whose lengths do not change.
So messages are grouped by payload length; for each group the byte offset of every numeric
field is computed once by walking the first message against the ``ros2msg`` schema (CDR
rules: each primitive aligned to its own size, counted from the end of the 4-byte
encapsulation header; strings and sequences are a uint32 length then the elements); the
length prefixes are checked to be identical across the group; and every field is read for
all messages at once as a strided column.  The first message of each group is also
decoded by ``mcap_ros2`` and must give the same values, else the group falls back to it.
"""

from __future__ import annotations

import numpy as np

PRIMITIVES = {
    "bool": ("u1", 1), "byte": ("u1", 1), "char": ("u1", 1), "uint8": ("u1", 1), "int8": ("i1", 1),
    "uint16": ("u2", 2), "int16": ("i2", 2), "uint32": ("u4", 4), "int32": ("i4", 4),
    "uint64": ("u8", 8), "int64": ("i8", 8), "float32": ("f4", 4), "float64": ("f8", 8),
}


class LayoutError(Exception):
    """The payload does not follow the schema (or uses something this decoder does not cover)."""


class BadPayload(LayoutError):
    """A message no decoder should be given: a sequence of a type that takes no bytes (an
    empty message type) claiming more than ``EMPTY_ELEMENTS_LIMIT`` elements, which makes a
    decoder loop for hours over nothing (any other oversized length prefix runs out of bytes
    and fails fast)."""


EMPTY_ELEMENTS_LIMIT = 1_000_000


def parse_schema(text: str) -> tuple[str, dict[str, list[tuple[str, str]]]]:
    """``ros2msg`` text -> (top-level key, {type key: [(type, field name)]})."""
    sections = [[]]
    for line in text.splitlines():
        if line.startswith("====="):
            sections.append([])
        else:
            sections[-1].append(line)
    types: dict[str, list[tuple[str, str]]] = {}
    top = None
    for i, lines in enumerate(sections):
        name = "__top__"
        fields = []
        for raw in lines:
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            if line.startswith("MSG:"):
                name = line[4:].strip()
                continue
            parts = line.split()
            if len(parts) < 2 or "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
                continue  # constants
            fields.append((parts[0], parts[1]))
        key = name.split("/")[-1]
        types[key] = fields
        if i == 0:
            top = key
    return top, types


class _Walker:
    def __init__(self, types, payload: bytes):
        self.types = types
        self.p = payload
        self.pos = 4  # after the encapsulation header
        self.fields: list[tuple[str, int, str]] = []  # (path, offset, dtype)
        self.prefixes: list[int] = []  # offsets of uint32 length prefixes
        # elements a payload can hold: every element takes a byte, but for empty types; the
        # budget bounds those too, so a length prefix can never make the walk loop for long
        self.budget = len(payload) + 1024

    def align(self, n: int) -> None:
        rel = self.pos - 4
        self.pos += (-rel) % n

    def u32(self) -> int:
        self.align(4)
        if self.pos + 4 > len(self.p):
            raise LayoutError("payload too short")
        self.prefixes.append(self.pos)
        v = int.from_bytes(self.p[self.pos:self.pos + 4], "little")
        self.pos += 4
        return v

    def walk(self, type_key: str, prefix: str) -> None:
        for ftype, fname in self.types[type_key]:
            path = f"{prefix}.{fname}" if prefix else fname
            base, count = ftype, None
            if "[" in ftype:
                base, rest = ftype.split("[", 1)
                rest = rest.rstrip("]")
                count = int(rest) if rest.isdigit() else -1  # -1: unbounded or bounded sequence
            base = base.split("<=")[0]
            n = count if count is not None and count >= 0 else (self.u32() if count == -1 else None)
            if n is None:
                self.one(base, path)
            else:
                for i in range(n):
                    before = self.pos
                    self.one(base, f"{path}[{i}]")
                    if self.pos == before:  # an element of no bytes: the rest are the same nothing
                        if n > EMPTY_ELEMENTS_LIMIT:
                            raise BadPayload(f"{path}: {n} elements of a type that holds nothing")
                        break

    def one(self, base: str, path: str) -> None:
        self.budget -= 1
        if self.budget < 0:
            raise LayoutError(f"{path}: more elements than the payload's {len(self.p)} bytes can hold")
        if base in PRIMITIVES:
            dt, size = PRIMITIVES[base]
            self.align(size)
            if self.pos + size > len(self.p):
                raise LayoutError("payload too short")
            self.fields.append((path, self.pos, "<" + dt))
            self.pos += size
        elif base in ("string", "wstring"):
            n = self.u32()
            self.pos += n * (1 if base == "string" else 4)
            if self.pos > len(self.p):
                raise LayoutError(f"{path}: a string of {n} characters past the end of the payload")
        else:
            key = base.split("/")[-1]
            if key not in self.types:
                raise LayoutError(f"type {base} not defined in the schema")
            self.walk(key, path)


def layout(schema_text: str, payload: bytes) -> tuple[list[tuple[str, int, str]], list[int]]:
    """Numeric field offsets and length-prefix offsets for one CDR message."""
    if len(payload) < 4 or payload[1] != 0x01:
        raise LayoutError("not little-endian CDR")
    top, types = parse_schema(schema_text)
    w = _Walker(types, payload)
    w.walk(top, "")
    return w.fields, w.prefixes


def plausible(schema_text: str, payload: bytes) -> bool:
    """False when the payload cannot be a message of the schema (``BadPayload``); True when it
    may be (also when this module cannot tell, e.g. a type it does not cover)."""
    try:
        layout(schema_text, payload)
    except BadPayload:
        return False
    except (LayoutError, KeyError, ValueError, IndexError):
        return True
    return True


def decode_blocks(schema_text: str, blocks: list[tuple[np.ndarray, np.ndarray]], n: int,
                  reference=None) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Columns (length ``n``) for the messages whose layout verifies, and a mask of them.

    ``blocks``: (row indices, 2-D payload array of one width).  ``reference(payload) ->
    dict`` (one message flattened by the library decoder) checks each layout's first message.
    """
    handled = np.zeros(n, bool)
    columns: dict[str, np.ndarray] = {}
    layouts: dict[int, tuple | None] = {}
    for idx, block in blocks:
        width = block.shape[1]
        if width not in layouts:
            layouts[width] = _verified_layout(schema_text, block[0].tobytes(), reference)
        found = layouts[width]
        if found is None:
            continue
        fields, prefixes, head = found
        if not (block[:, :4] == head[:4]).all():
            continue
        if not all((block[:, o:o + 4] == head[o:o + 4]).all() for o in prefixes):
            continue
        for path, off, dt in fields:
            size = np.dtype(dt).itemsize
            col = columns.get(path)
            if col is None:
                col = columns[path] = np.full(n, np.nan)
            col[idx] = np.ascontiguousarray(block[:, off:off + size]).view(dt).ravel()
        handled[idx] = True
    return columns, handled


def _verified_layout(schema_text: str, first: bytes, reference):
    """(fields, length-prefix offsets, first payload) for one payload width, or None."""
    try:
        fields, prefixes = layout(schema_text, first)
    except (LayoutError, KeyError, ValueError):
        return None
    head = np.frombuffer(first, np.uint8)
    if reference is not None:
        ref = reference(first)
        mine = {path: float(np.frombuffer(first, dt, count=1, offset=off)[0]) for path, off, dt in fields}
        if set(ref) != set(mine) or any(not (ref[k] == mine[k] or (np.isnan(ref[k]) and np.isnan(mine[k])))
                                        for k in ref):
            return None
    return fields, prefixes, head
