"""From a log file to a TripTable: read, decode, map onto canonical channels, align.

``ingest_log`` is what ``vehest ingest`` and (later) ``vehest estimate`` call.  With a
``channels:`` mapping the table holds canonical channels in SI units; without one (and DBC
files given) it holds every decoded signal as ``MESSAGE.SIGNAL`` (``MESSAGE.SIGNAL@busN``
when a message is seen on several buses) and every numeric MCAP field as ``/topic:field``.

Mapping rule, per channel: ``si = sign * (convert(value, unit) * scale + offset)`` with
``sign = -1`` when ``invert``; ``unit`` defaults to the DBC signal's unit when it is a known
unit, else the value is taken as already SI.

Frames stay encoded until their message's aligner group processes them, so memory is the
output table plus a bounded buffer per message, whatever the log's length.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..channels import CANONICAL, UNITS, unit_conversion
from ..errors import ConfigError, LogFormatError, MissingChannelError, VehestError
from .align import ChannelSpec, Grid, GroupAligner, assemble
from .read import Progress, decoder_stats, read_log
from .sources import LogSource, Source, sha256_of
from .tripfile import TripTable, read_trip

if TYPE_CHECKING:  # the config's models (pydantic) are not imported to read a log
    from ..config import ChannelMap, Config


def conversion(m: ChannelMap, source_unit: str, channel: str) -> Callable[[np.ndarray], np.ndarray]:
    """``si = sign * (convert(value, unit) * scale + offset)`` for one mapped channel."""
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
    sign = -1.0 if m.invert else 1.0
    a = factor * m.scale * sign
    b = (offset * m.scale + m.offset) * sign
    if a == 1.0 and b == 0.0:
        return lambda v: v
    return lambda v: v * a + b


def signal_kind(s) -> str:
    """``discrete`` (the last value is held) for what interpolation would falsify: value
    tables, one-bit flags, multiplexers, and integer signals (scale 1, offset 0: counters,
    checksums, enums, gear); ``continuous`` for physical values."""
    if s.choices or s.length == 1 or s.is_multiplexer:
        return "discrete"
    if not s.is_float and s.scale == 1.0 and s.offset == 0.0:
        return "discrete"
    return "continuous"


class TripBuilder:
    """One :class:`GroupAligner` per CAN message (and bus) or MCAP topic, made as data arrives.

    Mapped mode: a group holds the canonical channels the ``channels:`` section maps onto
    that message or topic, converted to SI.  All-signals mode: every signal / numeric field.
    """

    def __init__(self, config: Config, all_signals: bool):
        self.config = config
        self.all_signals = all_signals
        self.grid: Grid | None = None
        self.groups: dict[tuple, GroupAligner | None] = {}
        self.by_message: dict[str, list[tuple[str, str, ChannelMap]]] = {}
        self.warnings: list[str] = []
        self.dropped: list[str] = []  # channels with no valid sample, named in the metadata
        self.mdf_catalog: dict[str, list[str]] = {}  # an MF4 reader's decoded-signal groups: every channel name
        for name, m in config.channels.items():
            if m.signal is not None:
                msg, sig = m.signal.split(".")
                self.by_message.setdefault(msg, []).append((name, sig, m))

    def start(self, t0_ns: int) -> None:
        self.grid = Grid(t0_ns, self.config.resample.rate_hz)

    def _group(self, specs: list[ChannelSpec], decode) -> GroupAligner:
        return GroupAligner(self.grid, specs, decode, self.config.resample.max_gap_s,
                            self.config.resample.duplicates)

    # -- CAN ---------------------------------------------------------------------------------
    def can_sink(self, plan, bus: int, t_ns: np.ndarray, data: np.ndarray, lengths: np.ndarray,
                 source: int | None = None) -> None:
        key = ("can", plan.name, bus, source)
        if key not in self.groups:
            self.groups[key] = self._can_group(plan, bus, source)
        group = self.groups[key]
        if group is not None:
            group.push(t_ns, {"data": data, "length": lengths})

    @staticmethod
    def _where(bus: int, source: int | None) -> str:
        return f"@bus{bus}" + (f"@sa{source}" if source is not None else "")

    def _can_group(self, plan, bus: int, source: int | None = None) -> GroupAligner | None:
        where = self._where(bus, source)
        if self.all_signals:
            specs = [ChannelSpec(f"{plan.name}.{s.name}{where}", signal_kind(s), s.unit,
                                 f"{plan.name}.{s.name}{where}") for s in plan.signals]
            names = [sp.name for sp in specs]

            def decode_all(rows):
                values, _ = plan.decode(rows["data"], rows["length"])
                return dict(zip(names, values.values()))

            return self._group(specs, decode_all)
        wanted = [(c, sig, m) for c, sig, m in self.by_message.get(plan.name, [])
                  if m.bus in (None, bus) and m.source_address in (None, source)]
        if not wanted:
            return None
        sigs = {s.name: s for s in plan.signals}
        specs, convs = [], []
        for c, sig, m in wanted:
            kind = "discrete" if sigs[sig].choices else CANONICAL[c].kind
            specs.append(ChannelSpec(c, kind, CANONICAL[c].unit, f"{plan.name}.{sig}{where}"))
            convs.append((c, sig, conversion(m, sigs[sig].unit, c)))
        needed = {sig for _, sig, _ in wanted}

        def decode_mapped(rows):
            values, _ = plan.decode(rows["data"], rows["length"], names=needed)
            return {c: conv(values[sig]) for c, sig, conv in convs}

        return self._group(specs, decode_mapped)

    # -- MCAP topics -------------------------------------------------------------------------
    def add_topics(self, topics: dict) -> None:
        """One group per topic: all numeric fields, or the mapped ones (``topic:`` + ``field:``
        for MCAP, ``mdf_channel:`` for an MF4 file's decoded signals)."""
        if self.all_signals:
            mdf_names: dict[str, int] = {}
            for td in topics.values():
                if td.schema == "mdf":
                    for f in td.fields:
                        mdf_names[f] = mdf_names.get(f, 0) + 1
            for topic, td in sorted(topics.items()):
                if not td.fields or td.t_ns.size == 0:
                    continue
                if td.schema == "mdf":  # MF4 channels by their names, the group added only when two share one
                    cols = {f: f if mdf_names[f] == 1 else f"{f}@{topic}" for f in td.fields}
                else:
                    cols = {f: f"{topic}:{f}" for f in td.fields}
                specs = [ChannelSpec(c, "continuous", td.units.get(f, ""), f"{topic}:{f}") for f, c in cols.items()]
                group = self._group(specs, lambda rows, cols=cols: {cols[k]: v for k, v in rows.items()})
                group.push(td.t_ns, td.fields)
                self.groups[("topic", topic)] = group
            return
        by_topic: dict[str, list[tuple[str, str, ChannelMap]]] = {}
        for name, m in self.config.channels.items():
            if m.topic is not None:
                td = topics.get(m.topic)
                if td is None:
                    if not m.required:
                        self.warnings.append(f"topic '{m.topic}' not in this log; optional channel {name} is left out")
                        continue
                    close = difflib.get_close_matches(m.topic, list(topics), n=3, cutoff=0.3)
                    hint = (f"; closest topics: {', '.join(close)}" if close
                            else f"; topics present: {', '.join(sorted(topics)[:12]) or 'none'}")
                    raise MissingChannelError(f"channels.{name}: topic '{m.topic}' is not in the log{hint}")
                if m.field not in td.fields:
                    close = difflib.get_close_matches(m.field, list(td.fields), n=3, cutoff=0.3)
                    hint = f"; closest fields: {', '.join(close)}" if close else ""
                    raise MissingChannelError(f"channels.{name}: topic '{m.topic}' has no field '{m.field}'{hint}")
                by_topic.setdefault(m.topic, []).append((name, m.field, m))
            elif m.mdf_channel is not None:
                found = self._mdf_source(name, m, topics)
                if found is not None:
                    by_topic.setdefault(found[0], []).append((name, found[1], m))
        for topic, maps in by_topic.items():
            td = topics[topic]
            convs = [(name, f, conversion(m, td.units.get(f, ""), name)) for name, f, m in maps]
            specs = [ChannelSpec(n, CANONICAL[n].kind, CANONICAL[n].unit, f"{topic}:{f}") for n, f, _ in convs]
            group = self._group(specs, lambda rows, convs=convs: {n: conv(rows[f]) for n, f, conv in convs})
            group.push(td.t_ns, {f: td.fields[f] for _, f, _ in convs})
            self.groups[("topic", topic)] = group

    def check_mdf_channels(self) -> None:
        """When nothing was read: a required ``mdf_channel`` the file lacks is named, with the
        closest names it has."""
        for name, m in self.config.channels.items():
            if m.mdf_channel is not None:
                self._mdf_source(name, m, {})

    def _mdf_source(self, name: str, m: ChannelMap, topics: dict) -> tuple[str, str] | None:
        """The (group topic, channel) an ``mdf_channel:`` mapping names: the channel's full name,
        or its name before a CANape ``\\`` source suffix; ``mdf_group`` picks among groups, else
        the group sampling it fastest is taken, and the others are named in a warning."""
        mdf = {t: td for t, td in topics.items() if td.schema == "mdf"}
        found = [(t, f) for t, td in sorted(mdf.items()) for f in td.fields
                 if f == m.mdf_channel or f.split("\\")[0] == m.mdf_channel]
        if m.mdf_group is not None:
            found = [(t, f) for t, f in found if t == f"mdf/{m.mdf_group}"]
        if not found:
            where = f" in group {m.mdf_group}" if m.mdf_group is not None else ""
            if not m.required:
                self.warnings.append(f"MF4 channel '{m.mdf_channel}'{where} not in this log; optional channel "
                                     f"{name} is left out")
                return None
            every = sorted({f for names in self.mdf_catalog.values() for f in names})
            if not every:
                raise MissingChannelError(f"channels.{name}: mdf_channel '{m.mdf_channel}' needs an MF4 file of "
                                          "decoded signals; this log has none (a bus log: map DBC signals instead)")
            close = difflib.get_close_matches(m.mdf_channel, every, n=3, cutoff=0.3)
            hint = f"; closest: {', '.join(close)}" if close else f"; channels present: {', '.join(every[:12])}"
            raise MissingChannelError(f"channels.{name}: the MF4 file has no channel '{m.mdf_channel}'{where}{hint}")

        def rate(t: str) -> float:
            ts = mdf[t].t_ns
            return (ts.size - 1) / ((ts[-1] - ts[0]) / 1e9) if ts.size > 1 and ts[-1] > ts[0] else 0.0

        best = max(found, key=lambda tf: rate(tf[0]))
        if len(found) > 1:
            others = ", ".join(f"{t.split('/')[1]} ({rate(t):.3g} Hz)" for t, _ in found if (t, _) != best)
            self.warnings.append(f"channels.{name}: MF4 channel '{m.mdf_channel}' is in several groups; took group "
                                 f"{best[0].split('/')[1]} ({rate(best[0]):.3g} Hz), not {others}; set mdf_group: N "
                                 "to choose")
        return best

    # -- the table -----------------------------------------------------------------------------
    MOSTLY_MISSING = 0.5  # a channel missing on more of the grid than this is named in the warnings

    def check_columns(self, columns: dict, stats: dict) -> tuple[dict, dict, list[str]]:
        """Channels with no valid sample are left out and named (a required mapped one is an
        error); channels missing on most of the grid are named, with the fraction, in the
        warnings and in their metadata (``missing_fraction``)."""
        warnings, empty = [], []
        for name, v in columns.items():
            finite = np.isfinite(v)
            frac = 1.0 - float(finite.mean()) if v.size else 1.0
            if name in stats:
                stats[name]["missing_fraction"] = frac
            if not finite.any():
                m = self.config.channels.get(name)
                if m is not None and m.required and not self.all_signals:
                    raise MissingChannelError(
                        f"channels.{name}: no valid sample in this log ({stats.get(name, {}).get('samples', 0)} "
                        f"samples read, all missing or out of range); check the mapping, or set required: false")
                empty.append(name)
            elif frac > self.MOSTLY_MISSING:
                warnings.append(f"channel {name} is missing on {100 * frac:.0f} % of the trip "
                                f"(longest gap {stats.get(name, {}).get('longest_gap_s', 0):.1f} s)")
        if empty:
            shown = ", ".join(empty[:20]) + (f" and {len(empty) - 20} more" if len(empty) > 20 else "")
            warnings.append(f"{len(empty)} channels have no valid sample and were left out: {shown}")
            self.dropped.extend(empty)
        return ({k: v for k, v in columns.items() if k not in empty},
                {k: v for k, v in stats.items() if k not in empty}, warnings)

    def _check_mapped(self) -> None:
        """Every mapped CAN channel has frames, from exactly one bus (optional ones may lack them)."""
        absent: dict[str, list[str]] = {}
        for name, m in self.config.channels.items():
            if m.signal is None:
                continue
            msg = m.signal.split(".")[0]
            slots = [k for k, g in self.groups.items()
                     if k[0] == "can" and k[1] == msg and g is not None and name in g.channels]
            if not slots and not m.required:
                absent.setdefault(msg, []).append(name)
                continue
            if not slots:
                seen = sorted({f"{k[1]} (bus {k[2]}" + (f", source {k[3]})" if k[3] is not None else ")")
                               for k in self.groups if k[0] == "can"})
                where = f" on bus {m.bus}" if m.bus is not None else ""
                where += f" from source address {m.source_address}" if m.source_address is not None else ""
                raise MissingChannelError(
                    f"channels.{name}: the log has no frames of message '{msg}'{where}; "
                    f"messages present: {', '.join(seen[:12]) or 'none'}")
            if len({k[2] for k in slots}) > 1:
                raise ConfigError(f"channels.{name}: message '{msg}' is on buses "
                                  f"{', '.join(str(k[2]) for k in slots)}; add 'bus: N' to the mapping")
            if len(slots) > 1:  # J1939: one parameter group from several ECUs
                raise ConfigError(f"channels.{name}: J1939 message '{msg}' comes from source addresses "
                                  f"{', '.join(str(k[3]) for k in slots)} (vehest info shows which ECU sends "
                                  "what); add 'source_address: N' to the mapping")
        if absent:
            self.warnings.append("optional channels left out, their messages are not in this log: " + "; ".join(
                f"{msg} ({', '.join(names)})" for msg, names in absent.items()))

    def finish(self) -> tuple[dict[str, np.ndarray], dict[str, dict], int]:
        if not self.all_signals:
            self._check_mapped()
        n, columns, stats = assemble([g for g in self.groups.values() if g is not None])
        if not self.all_signals:
            return columns, stats, n
        # MESSAGE.SIGNAL@busN@saS: the bus kept only for messages on several buses, the J1939
        # source address only for messages from several senders
        places: dict[str, set[tuple[str, str]]] = {}
        for name in columns:
            if "@bus" in name:
                base, *tags = name.split("@")
                places.setdefault(base.split(".")[0], set()).add(
                    (tags[0], tags[1] if len(tags) > 1 else ""))
        out_cols, out_stats = {}, {}
        for name, col in columns.items():
            new = name
            if "@bus" in name:
                base, *tags = name.split("@")
                seen = places[base.split(".")[0]]
                keep_bus = len({b for b, _ in seen}) > 1
                keep_sa = len({sa for _, sa in seen}) > 1
                new = base + (f"@{tags[0]}" if keep_bus else "") + (
                    f"@{tags[1]}" if keep_sa and len(tags) > 1 else "")
            out_cols[new] = col
            out_stats[new] = stats[name]
        return out_cols, out_stats, n


def _ids(keys, limit: int = 8) -> str:
    shown = [f"0x{k:X}" for k in keys[:limit]]
    return ", ".join(shown) + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def no_match_message(path, decoder) -> str:
    """A DBC that decodes none of a log's frames: the ids on each side, so the user sees
    whether it is the wrong DBC, another bus, or J1939 ids matched exactly."""
    from .dbc import pgn_of

    found = sorted({k[0] for k in decoder.unknown_ids})  # PGNs for 29-bit frames when matching J1939
    expected = sorted({int(pgn_of(p.frame_id)) if decoder.j1939 and p.extended else p.frame_id
                       for p in decoder.by_name.values()})
    all_29_bit = all(k[1] for k in decoder.unknown_ids) and any(p.extended for p in decoder.by_name.values())
    hint = "; all are 29-bit: if they are J1939, try --j1939 (matching by PGN)" if all_29_bit and not decoder.j1939 else ""
    what = "ids (29-bit ones as J1939 PGNs)" if decoder.j1939 else "ids"
    return (f"{path}: the DBC matches none of the log's {len(found)} {what} (the log has {_ids(found)}; the DBC "
            f"expects {_ids(expected)}){hint}. Check that this is the DBC of this bus (vehest info {path.name} "
            "--dbc ...)")


def ingest_log(path: Source, config: Config, extra_dbc: list[Path] = (), progress: Progress | None = None,
               all_signals: bool | None = None) -> TripTable:
    """Read ``path`` (a local path, an fsspec URL or a binary file object) and return its
    TripTable (see the module docstring for the columns)."""
    return ingest_with_reads(path, config, (), extra_dbc, progress, all_signals)[0]


def read_key(channels, rate_hz: float) -> tuple:
    """How a read of ``channels`` at ``rate_hz`` is named in ``ingest_with_reads``' answer."""
    return tuple(dict.fromkeys([*channels, "speed"])), float(rate_hz)


def narrowed(cfg: Config, channels, rate_hz: float) -> Config:
    """The config that reads ``channels`` and ``speed`` only (each required), at ``rate_hz``."""
    wanted = list(read_key(channels, rate_hz)[0])
    missing = [c for c in wanted if c not in cfg.channels]
    if missing:
        raise MissingChannelError(f"the config maps no {' or '.join(missing)}; add it under channels:")
    return cfg.model_copy(update={
        "channels": {c: cfg.channels[c].model_copy(update={"required": True}) for c in wanted},
        "resample": cfg.resample.model_copy(update={"rate_hz": rate_hz})})


def ingest_with_reads(path: Source, config: Config, reads=(), extra_dbc: list[Path] = (),
                      progress: Progress | None = None, all_signals: bool | None = None
                      ) -> tuple[TripTable, dict[tuple, TripTable]]:
    """``ingest_log``, and in the same pass over the file the tables ``read_channels`` would
    give for each ``(channels, rate_hz)`` of ``reads`` (what a pipeline step will read again at
    another rate, e.g. the terrain step's accelerometers at 500 Hz): the frames are inflated and
    decoded once and each table gets its own aligners.  Answer: ``(table, {read_key: table})``;
    a read the config cannot serve (an unmapped channel, no sample) is left out, and the
    step's own read then reads the log again and says why."""
    path = LogSource(path)
    if all_signals is None:
        all_signals = not config.channels
    if not all_signals and not config.sources.dbc and not extra_dbc and any(
            m.signal for m in config.channels.values()):
        raise ConfigError("channels map DBC signals but no DBC is given: add sources.dbc to the config or pass --dbc")
    builder = TripBuilder(config, all_signals)
    sides: dict[tuple, TripBuilder] = {}
    if not all_signals and path.suffix != ".parquet":
        for channels, rate_hz in reads:
            try:
                sides[read_key(channels, rate_hz)] = TripBuilder(narrowed(config, channels, rate_hz), False)
            except MissingChannelError:
                continue
    builders = [builder, *sides.values()]

    def sink(*frames) -> None:
        for b in builders:
            b.can_sink(*frames)

    def start(t0_ns: int) -> None:
        for b in builders:
            b.start(t0_ns)

    # a local log's hash on a thread beside the read, from its own handle (hashlib releases the
    # GIL; 0.04 s of a 71 MB log).  A file object passed in is the reader's, and an fsspec file
    # system may hand both opens one object (memory:// does): those are hashed after the read
    with ThreadPoolExecutor(1, thread_name_prefix="vehest-hash") as pool:
        hashing = pool.submit(sha256_of, path) if path.local is not None else None
        content = read_log(path, config, extra_dbc, progress, sink=sink if sides else builder.can_sink,
                           on_start=start, all_fields=all_signals)
        rep = content.report
        d = content.decoder
        if d is not None and rep.data_frames and d.frames_decoded == 0 and not content.topics:
            raise ConfigError(no_match_message(path, d))  # frames there, none the DBC knows: not damage
        digest = hashing.result() if hashing is not None else sha256_of(path)
    trip = _table(path, config, builder, content, all_signals, digest)
    tables = {}
    for key, side in sides.items():
        try:
            tables[key] = _table(path, side.config, side, content, False, digest)
        except VehestError:
            continue  # a read made ahead never fails the trip: the step's own read says why
    return trip, tables


def _table(path: LogSource, config: Config, builder: TripBuilder, content, all_signals: bool,
           digest: str) -> TripTable:
    """The TripTable of one builder once the log is read (its columns, checked, and metadata)."""
    rep = content.report
    d = content.decoder
    columns, stats, n = {}, {}, 0
    builder.mdf_catalog = getattr(content.reader, "mdf_catalog", {})
    if builder.grid is not None:
        builder.add_topics(content.topics)
        columns, stats, n = builder.finish()
    elif not all_signals:
        builder.check_mdf_channels()
    columns, stats, missing_warnings = builder.check_columns(columns, stats)
    if not columns:
        if d is None and rep.data_frames and not content.topics:
            raise ConfigError(f"{path}: {rep.data_frames} CAN frames and no DBC to decode them: pass --dbc FILE or "
                              "set sources.dbc in the config")
        if rep.truncated:
            raise LogFormatError(f"{path}: damaged before any usable data: {'; '.join(rep.warnings)}")
        what = "no data frames" if rep.data_frames == 0 and not content.topics else "nothing the DBC/mapping decodes"
        raise LogFormatError(f"{path}: {what} in the log; check the file and the DBC "
                             f"(vehest info {path.name} --dbc ...)")
    t0 = builder.grid.t0_ns
    table = {"t": (builder.grid.times(0, n) - t0) / 1e9, **columns}
    choices = {}
    if content.decoder is not None:
        for plan in content.decoder.by_name.values():
            for sig in plan.signals:
                if sig.choices:
                    choices[f"{plan.name}.{sig.name}"] = {str(k): v for k, v in sig.choices.items()}
    meta = {
        "source": str(path), "sha256": digest, "format": rep.format,
        "start_ns": int(t0),
        "start_utc": datetime.fromtimestamp(t0 / 1e9, tz=timezone.utc).isoformat() if t0 > 10**17 else None,
        "duration_s": float(table["t"][-1]) if n else 0.0,
        "rate_hz": config.resample.rate_hz, "max_gap_s": config.resample.max_gap_s,
        "units": {k: stats[k]["unit"] for k in columns}, "channels": {k: stats[k] for k in columns},
        "choices": choices, "reader": rep.as_dict(), "decoder": decoder_stats(content.decoder),
        "warnings": rep.warnings + builder.warnings + missing_warnings,
        "dropped_channels": builder.dropped,
        "config": config.model_dump(mode="json", exclude={"path"}),
        "config_path": str(config.path) if config.path else None,
        "mapped": not all_signals,
    }
    return TripTable(table, meta)


def read_channels(path: Source, cfg: Config, channels: list[str], rate_hz: float, extra_dbc=()):
    """``(columns, table rate, slowest source rate of the channels)`` of ``channels`` and
    ``speed`` only, aligned at ``rate_hz`` (a parquet trip table: as it is).  What a step asks
    ``context.read`` for (the terrain step reads the wheel accelerometers at 500 Hz)."""
    path = LogSource(path)
    if path.suffix == ".parquet":
        trip = read_trip(path.local or str(path))
    else:
        trip = ingest_log(path, narrowed(cfg, channels, rate_hz), list(extra_dbc))
    return channels_of(trip, channels, path.name)


def channels_of(trip: TripTable, channels: list[str], name: str = "the trip table"):
    """``read_channels``' answer from a table already read: its columns, its rate and the
    slowest source rate of ``channels`` (``MissingChannelError`` naming what it lacks)."""
    lacking = [c for c in dict.fromkeys([*channels, "speed"]) if c not in trip.columns]
    if lacking:
        raise MissingChannelError(f"{name} has no {' or '.join(lacking)}")
    rates = [r for r in (trip.channel_rate_hz(c) for c in channels) if r]
    return trip.columns, trip.rate_hz, (min(rates) if rates else None)
