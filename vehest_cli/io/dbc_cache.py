"""Decode plans of DBC files, cached as JSON by the file's content.

Parsing a DBC means importing cantools (0.13 s, with python-can) and parsing the file (0.05 s
for the demo DBC, seconds for a full J1939 one), in every process: a cron job over thousands
of logs pays it thousands of times.  The decoder needs only the plans (``dbc.MessagePlan``:
offsets, lengths, scale, multiplexing), so after the first parse they are kept in
``<cache>/dbc/<sha256 of the file>-<FORMAT>.json`` and later processes load that instead,
without cantools.  ``<cache>``: ``$VEHEST_CACHE_DIR``, else ``$XDG_CACHE_HOME/vehest``, else
``~/.cache/vehest``; ``VEHEST_CACHE_DIR=`` (empty) turns the cache off.

The key is the file's bytes, so an edited DBC is parsed again; ``FORMAT`` changes whenever
the plan's fields or their derivation change.  A cache file is data, never code (JSON), and
is checked as hostile input: a file that does not parse, has the wrong shape, or a signal
outside a 64-byte frame is ignored (the DBC is parsed again and the entry rewritten).  Writing
the cache is best effort: a read-only or full disk only costs the parse next time.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

from ..errors import ConfigError
from .dbc import MAX_FRAME_BYTES, MessagePlan, SignalPlan

log = logging.getLogger(__name__)

FORMAT = 1
DBC_LIMIT = 256 << 20  # a DBC larger than this is refused (the largest public J1939 DBCs are ~2 MB)
CACHE_LIMIT = 64 << 20


@dataclass
class DatabasePlans:
    """One database's decode plans (what ``DbcDecoder`` takes in place of a cantools database)."""

    path: str
    messages: list[MessagePlan]
    j1939: bool  # the database says J1939 (dbc.says_j1939)
    warnings: list[str]

    def to_json(self) -> dict:
        return {"format": FORMAT, "j1939": self.j1939, "warnings": self.warnings,
                "messages": [{**{k: v for k, v in asdict(m).items() if k not in ("signals", "j1939", "dropped")},
                              "signals": [{**asdict(s), "choices": {str(k): v for k, v in s.choices.items()}}
                                          for s in m.signals]} for m in self.messages]}

    @classmethod
    def from_json(cls, doc, path: str) -> "DatabasePlans":
        """Raises ``ValueError`` on anything but what ``to_json`` writes."""
        if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("messages"), list):
            raise ValueError("not a plan file of this version")
        msgs = [_message(m) for m in doc["messages"]]
        warnings = doc.get("warnings")
        if not isinstance(warnings, list) or not all(isinstance(w, str) for w in warnings):
            raise ValueError("bad warnings")
        return cls(path, msgs, _typed(doc.get("j1939"), bool), warnings)


def _typed(v, kind):
    if kind is float and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
        raise ValueError(f"{v!r} is not {kind.__name__}")
    return v


SIGNAL_FIELDS = {"name": str, "byte0": int, "nbytes": int, "shift": int, "length": int, "big_endian": bool,
                 "signed": bool, "is_float": bool, "scale": float, "offset": float, "unit": str,
                 "is_multiplexer": bool}


def _signal(d) -> SignalPlan:
    if not isinstance(d, dict):
        raise ValueError("a signal is a mapping")
    kw = {k: _typed(d.get(k), t) for k, t in SIGNAL_FIELDS.items()}
    mux = d.get("mux_signal")
    kw["mux_signal"] = None if mux is None else _typed(mux, str)
    kw["mux_ids"] = tuple(_typed(i, int) for i in _typed(d.get("mux_ids"), list))
    kw["choices"] = {int(k): _typed(v, str) for k, v in _typed(d.get("choices"), dict).items()}
    s = SignalPlan(**kw)
    if not (0 < s.length <= 64 and 0 <= s.byte0 and 0 < s.nbytes <= 9 and s.need_bytes <= MAX_FRAME_BYTES
            and 0 <= s.shift < 8 * s.nbytes):
        raise ValueError(f"signal {s.name!r} outside a {MAX_FRAME_BYTES}-byte frame")
    return s


def _message(d) -> MessagePlan:
    if not isinstance(d, dict):
        raise ValueError("a message is a mapping")
    senders = _typed(d.get("senders"), list)
    return MessagePlan(_typed(d.get("name"), str), _typed(d.get("frame_id"), int), _typed(d.get("extended"), bool),
                       _typed(d.get("length"), int), [_signal(s) for s in _typed(d.get("signals"), list)],
                       [_typed(x, str) for x in senders])


def cache_dir() -> Path | None:
    """Where plans are kept (``None``: caching off)."""
    env = os.environ.get("VEHEST_CACHE_DIR")
    if env is not None:
        return Path(env) / "dbc" if env else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "vehest" / "dbc"


def _parse(p: Path) -> DatabasePlans:
    """cantools' database (``dbc.load_one``) as plans."""
    from .dbc import load_one, says_j1939

    db, warning = load_one(p)
    warnings = [warning] if warning else []
    msgs = []
    for m in db.messages:
        plan = MessagePlan.from_cantools(m)
        warnings += plan.dropped
        msgs.append(plan)
    return DatabasePlans(str(p), msgs, says_j1939([db]), warnings)


def load_plans(paths: list[Path]) -> list[DatabasePlans]:
    """The plans of each DBC (KCD, ARXML, SYM: what cantools reads), from the cache when it
    holds this file's bytes; a file cantools cannot parse is a ``ConfigError`` naming it.
    Each database's warnings (a non-strict load, signals outside any frame) are logged on
    every load, cached or not."""
    out = []
    where = cache_dir()
    for p in map(Path, paths):
        if not p.is_file():
            raise ConfigError(f"DBC file not found: {p}")
        if p.stat().st_size > DBC_LIMIT:
            raise ConfigError(f"{p}: {p.stat().st_size / 1e6:.0f} MB, larger than any database vehest reads "
                              f"({DBC_LIMIT >> 20} MB)")
        data = p.read_bytes()
        key = hashlib.sha256(data).hexdigest()
        entry = where / f"{key}-{FORMAT}.json" if where is not None else None
        plans = _cached(entry, str(p)) if entry is not None else None
        if plans is None:
            plans = _parse(p)
            if entry is not None:
                _store(entry, plans)
        for w in plans.warnings:
            log.warning("%s: %s", p, w)
        out.append(plans)
    return out


def _cached(entry: Path, path: str) -> DatabasePlans | None:
    try:
        if not entry.is_file() or entry.stat().st_size > CACHE_LIMIT:
            return None
        return DatabasePlans.from_json(json.loads(entry.read_text()), path)
    except (OSError, ValueError, TypeError, AttributeError) as exc:  # JSONDecodeError is a ValueError
        log.debug("DBC plan cache %s ignored: %s", entry, exc)
        return None


def _store(entry: Path, plans: DatabasePlans) -> None:
    tmp = None
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".plan.", suffix=".tmp", dir=entry.parent)
        with os.fdopen(fd, "w") as fh:
            json.dump(plans.to_json(), fh, separators=(",", ":"))
        os.replace(tmp, entry)  # atomic: a concurrent process reads the old entry or the new one
    except OSError as exc:
        log.debug("DBC plan cache not written (%s): %s", entry, exc)
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
