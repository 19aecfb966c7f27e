"""From a log file to a TripTable: read, decode, map onto canonical channels, align.

``ingest_log`` is what ``vehest ingest`` and (later) ``vehest estimate`` call.  With a
``channels:`` mapping the table holds canonical channels in SI units; without one (and DBC
files given) it holds every decoded signal as ``MESSAGE.SIGNAL`` (``MESSAGE.SIGNAL@busN``
when a message is seen on several buses) and every numeric MCAP field as ``/topic:field``.

Mapping rule, per channel: ``si = sign * (convert(value, unit) * scale + offset)`` with
``sign = -1`` when ``invert``; ``unit`` defaults to the DBC signal's unit when it is a known
unit, else the value is taken as already SI.
"""

from __future__ import annotations

import difflib
import hashlib
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd

from ..channels import CANONICAL, UNITS, unit_conversion
from ..config import ChannelMap, Config
from ..errors import ConfigError, LogFormatError, MissingChannelError
from .align import Stream, align
from .dbc import DbcDecoder, load_databases
from .formats import open_reader
from .tripfile import TripTable

Progress = Callable[[int, int], None]  # (bytes_done, bytes_total)


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class LogContent:
    """Everything read from one log: decoded CAN streams, MCAP topics, reader counts."""

    def __init__(self, path: Path, reader, decoder: DbcDecoder | None):
        self.path = path
        self.reader = reader
        self.decoder = decoder
        self.messages = decoder.result() if decoder is not None else {}
        self.topics = getattr(reader, "topics", {})
        self.report = reader.report

    def time_span_ns(self) -> tuple[int, int] | None:
        firsts, lasts = [], []
        for m in self.messages.values():
            if m.t_ns.size:
                firsts.append(int(m.t_ns.min()))
                lasts.append(int(m.t_ns.max()))
        for t in self.topics.values():
            if t.t_ns.size:
                firsts.append(int(t.t_ns.min()))
                lasts.append(int(t.t_ns.max()))
        return (min(firsts), max(lasts)) if firsts else None


def read_log(path: str | Path, config: Config, extra_dbc: list[Path] = (), progress: Progress | None = None,
             topics: set[str] | None = None, frame_hook: Callable | None = None) -> LogContent:
    """Read and decode a log: CAN frames through the DBC decoder, MCAP topics to columns."""
    path = Path(path)
    dbc_paths = list(config.sources.dbc) + [Path(p) for p in extra_dbc]
    decoder = None
    if dbc_paths:
        decoder = DbcDecoder(load_databases(dbc_paths), j1939=config.sources.j1939, buses=config.sources.buses)
        check_mapping_against_dbc(config, decoder)
    reader = open_reader(path, time_base=config.sources.mcap_time, topics=topics)
    total = getattr(reader, "bytes_total", 0)
    if hasattr(reader, "read"):  # MCAP: whole-file read, then frames
        reader.read(progress=(lambda d: progress(reader.bytes_done, total)) if progress else None)
    for batch in reader:
        if frame_hook is not None:
            frame_hook(batch)
        if decoder is not None:
            decoder.feed(batch)
        if progress is not None:
            progress(reader.bytes_done, total)
    if progress is not None:
        progress(total, total)
    return LogContent(path, reader, decoder)


def check_mapping_against_dbc(config: Config, decoder: DbcDecoder) -> None:
    """Before any reading: every ``signal:`` mapping must name a signal the DBC defines."""
    for name, m in config.channels.items():
        if m.signal is None:
            continue
        msg, sig = m.signal.split(".")
        plan = decoder.by_name.get(msg)
        if plan is None or sig not in {s.name for s in plan.signals}:
            close = decoder.closest(m.signal)
            hint = f"; closest in the DBC: {', '.join(close)}" if close else ""
            raise MissingChannelError(
                f"channels.{name}: signal '{m.signal}' is not in the DBC files{hint}")


def _convert(values: np.ndarray, m: ChannelMap, source_unit: str, channel: str) -> tuple[np.ndarray, str]:
    target = CANONICAL[channel].unit
    unit = m.unit
    if unit is None and source_unit and source_unit.strip() in UNITS:
        unit = source_unit.strip()
    factor, offset = (1.0, 0.0)
    if unit is not None:
        try:
            factor, offset = unit_conversion(unit, target)
        except ValueError as exc:
            raise ConfigError(f"channels.{channel}: {exc}; set 'unit:' to the source's unit") from None
    v = (values * factor + offset) * m.scale + m.offset
    return (-v if m.invert else v), unit or target


def mapped_streams(content: LogContent, config: Config) -> list[Stream]:
    """Canonical-channel streams from the config's ``channels:`` mapping."""
    streams = []
    for name, m in config.channels.items():
        kind = CANONICAL[name].kind
        if m.signal is not None:
            msg, sig = m.signal.split(".")
            cands = [d for (mn, bus), d in content.messages.items() if mn == msg and (m.bus is None or bus == m.bus)]
            if not cands:
                seen = sorted({f"{mn} (bus {b})" for mn, b in content.messages})
                where = f" on bus {m.bus}" if m.bus is not None else ""
                raise MissingChannelError(
                    f"channels.{name}: the log has no frames of message '{msg}'{where}; "
                    f"messages present: {', '.join(seen[:12]) or 'none'}")
            if len(cands) > 1:
                buses = ", ".join(str(d.bus) for d in cands)
                raise ConfigError(f"channels.{name}: message '{msg}' is on buses {buses}; add 'bus: N' to the mapping")
            d = cands[0]
            values, unit = _convert(d.values[sig], m, d.units.get(sig, ""), name)
            if d.choices.get(sig):
                kind = "discrete"
            streams.append(Stream(name, d.t_ns, values, kind, f"{msg}.{sig}@bus{d.bus}", CANONICAL[name].unit))
        else:
            topic = content.topics.get(m.topic)
            if topic is None:
                close = difflib.get_close_matches(m.topic, list(content.topics), n=3, cutoff=0.3)
                hint = f"; closest topics: {', '.join(close)}" if close else \
                    f"; topics present: {', '.join(sorted(content.topics)[:12]) or 'none'}"
                raise MissingChannelError(f"channels.{name}: topic '{m.topic}' is not in the log{hint}")
            if m.field not in topic.fields:
                close = difflib.get_close_matches(m.field, list(topic.fields), n=3, cutoff=0.3)
                hint = f"; closest fields: {', '.join(close)}" if close else ""
                raise MissingChannelError(f"channels.{name}: topic '{m.topic}' has no field '{m.field}'{hint}")
            values, unit = _convert(topic.fields[m.field], m, "", name)
            streams.append(Stream(name, topic.t_ns, values, kind, f"{m.topic}:{m.field}", CANONICAL[name].unit))
    return streams


def all_signal_streams(content: LogContent) -> list[Stream]:
    """Every decoded DBC signal and MCAP numeric field, under its source name."""
    streams = []
    buses_of: dict[str, set[int]] = {}
    for mn, bus in content.messages:
        buses_of.setdefault(mn, set()).add(bus)
    plans = content.decoder.by_name if content.decoder else {}
    for (mn, bus), d in sorted(content.messages.items()):
        suffix = f"@bus{bus}" if len(buses_of[mn]) > 1 else ""
        lengths = {s.name: s.length for s in plans[mn].signals} if mn in plans else {}
        for sig, v in d.values.items():
            kind = "discrete" if (d.choices.get(sig) or lengths.get(sig) == 1) else "continuous"
            streams.append(Stream(f"{mn}.{sig}{suffix}", d.t_ns, v, kind, f"{mn}.{sig}@bus{bus}", d.units.get(sig, "")))
    for topic, td in sorted(content.topics.items()):
        for fname, v in td.fields.items():
            streams.append(Stream(f"{topic}:{fname}", td.t_ns, v, "continuous", f"{topic}:{fname}", ""))
    return streams


def ingest_log(path: str | Path, config: Config, extra_dbc: list[Path] = (), progress: Progress | None = None,
               all_signals: bool | None = None) -> TripTable:
    """Read ``path`` and return its TripTable (see the module docstring for the columns)."""
    path = Path(path)
    if all_signals is None:
        all_signals = not config.channels
    if not all_signals and not config.sources.dbc and not extra_dbc and any(
            m.signal for m in config.channels.values()):
        raise ConfigError("channels map DBC signals but no DBC is given: add sources.dbc to the config or pass --dbc")
    content = read_log(path, config, extra_dbc, progress)
    rep = content.report
    streams = all_signal_streams(content) if all_signals else mapped_streams(content, config)
    streams = [s for s in streams if np.isfinite(s.values).any()]
    if not streams:
        if rep.truncated:
            raise LogFormatError(f"{path}: damaged before any usable data: {'; '.join(rep.warnings)}")
        what = "no data frames" if rep.data_frames == 0 and not content.topics else "nothing the DBC/mapping decodes"
        raise LogFormatError(f"{path}: {what} in the log; check the file and the DBC (vehest info {path.name} --dbc ...)")
    t0, grid, columns, stats = align(streams, config.resample.rate_hz, config.resample.max_gap_s,
                                     config.resample.duplicates)
    df = pd.DataFrame({"t": (grid - t0) / 1e9, **columns})
    start_utc = datetime.fromtimestamp(t0 / 1e9, tz=timezone.utc).isoformat() if t0 > 10**17 else None
    units = {s.name: s.unit for s in streams}
    choices = {}
    for (mn, bus), d in content.messages.items():
        for sig, ch in d.choices.items():
            choices[f"{mn}.{sig}"] = {str(k): v for k, v in ch.items()}
    meta = {
        "source": str(path), "sha256": sha256_of(path), "format": rep.format,
        "start_ns": int(t0), "start_utc": start_utc, "duration_s": float(df["t"].iloc[-1]) if len(df) else 0.0,
        "rate_hz": config.resample.rate_hz, "max_gap_s": config.resample.max_gap_s,
        "units": units, "channels": stats, "choices": choices, "reader": rep.as_dict(),
        "decoder": _decoder_stats(content.decoder),
        "config": config.model_dump(mode="json", exclude={"path"}),
        "config_path": str(config.path) if config.path else None,
        "mapped": not all_signals,
    }
    return TripTable(df, meta)


def _decoder_stats(decoder: DbcDecoder | None) -> dict:
    if decoder is None:
        return {}
    return {
        "frames_seen": decoder.frames_seen, "frames_decoded": decoder.frames_decoded,
        "short_frames": dict(decoder.short_frames),
        "unknown_ids": {f"0x{k[0]:X}{'x' if k[1] else ''}@bus{k[2]}": v for k, v in sorted(decoder.unknown_ids.items())},
    }
