"""Reading a log: CAN frames streamed through the DBC decoder, MCAP topics decoded."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import MissingChannelError
from .dbc import DbcDecoder
from .dbc_cache import load_plans
from .formats import open_reader
from .frames import FrameBatch
from .j1939_tp import TpReassembler
from .prefetch import prefetch
from .reader import ReaderOptions
from .sources import LogSource, Source
from .timeguard import TimeGuard

if TYPE_CHECKING:  # the config's models (pydantic) are not imported to read a log
    from ..config import Config

Progress = Callable[[int, int], None]  # (bytes_done, bytes_total)


class LogContent:
    """What reading one log left behind: the decoder's counts, MCAP topics, reader counts."""

    def __init__(self, path, reader, decoder: DbcDecoder | None, t0_ns: int | None):
        self.path = path
        self.reader = reader
        self.decoder = decoder
        self.topics = reader.topics
        self.report = reader.report
        self.t0_ns = t0_ns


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
            raise MissingChannelError(f"channels.{name}: signal '{m.signal}' is not in the DBC files{hint}")


def read_log(path: Source, config: Config, extra_dbc: list[Path] = (), progress: Progress | None = None,
             frame_hook: Callable | None = None, sink=None, on_start: Callable[[int], None] | None = None,
             keep: bool = False, all_fields: bool = True) -> LogContent:
    """Read a log, streaming CAN frames through the DBC decoder into ``sink``.

    ``all_fields=False``: MCAP JSON topics named by the config's ``channels:`` parse only the
    mapped fields.  ``on_start(t0_ns)`` is called once, before the first frame reaches the sink, with the
    earliest time of the first batch (CAN logs) or of the whole file (MCAP, read at once).
    """
    path = LogSource(path)
    dbc_paths = list(config.sources.dbc) + [Path(p) for p in extra_dbc]
    decoder = None
    if dbc_paths:
        decoder = DbcDecoder(load_plans(dbc_paths), j1939=config.sources.j1939, buses=config.sources.buses,
                             sink=sink, keep=keep)
        check_mapping_against_dbc(config, decoder)
    fields: dict[str, set[str]] = {}
    for m in config.channels.values():
        if m.topic is not None:
            fields.setdefault(m.topic, set()).add(m.field)
    mdf = None if all_fields else frozenset(m.mdf_channel for m in config.channels.values() if m.mdf_channel)
    reader = open_reader(path, ReaderOptions(time_base=config.sources.mcap_time,
                                             fields=fields if not all_fields else None, mdf_channels=mdf))
    total = reader.bytes_total
    whole = reader.prepare(progress) is not None  # whole-file formats read now
    t0 = _guard_topics(reader) if whole else None
    guard = TimeGuard()
    tp = TpReassembler() if decoder is not None and decoder.j1939 else None

    def deliver(batch: FrameBatch) -> None:
        nonlocal t0
        if not len(batch):
            return
        if t0 is None:
            t0 = int(batch.t_ns.min())
            if on_start:
                on_start(t0)
        if frame_hook is not None:
            frame_hook(batch)
        if decoder is not None:
            decoder.feed(batch)
            whole_messages = tp.feed(batch) if tp is not None else None  # J1939 multi-packet messages
            if whole_messages is not None:
                decoder.feed(whole_messages)

    batches = prefetch(reader)
    if whole:  # every frame is read already: guard them first, so the start time is a frame's own
        batches = list(_guarded(list(batches), guard))
        firsts = [int(b.t_ns.min()) for b in batches if len(b)]
        if firsts:
            t0 = min(firsts) if t0 is None else min(t0, *firsts)
        if t0 is not None and on_start:
            on_start(t0)
        for batch in batches:
            deliver(batch)
    else:
        for batch in _guarded(batches, guard):
            deliver(batch)
            if progress is not None:
                progress(reader.bytes_done, total)
    reader.report.warnings.extend(guard.warnings(path.name))
    if tp is not None:
        reader.report.warnings.extend(f"{path.name}: {w}" for w in tp.finish())
        decoder.tp_counts = dict(tp.counts)
    if progress is not None:
        progress(total, total)
    return LogContent(path, reader, decoder, t0)


def _guarded(batches, guard: TimeGuard):
    """The batches with the guard's outliers and post-jump frames taken out (frames it cannot
    decide yet wait, at most ``MAX_RUN`` of them, for the next batch)."""
    held = None
    for batch in batches:
        if held is not None:
            batch = FrameBatch.concat([held, batch])
        keep, hold = guard.keep(batch.t_ns)
        decided = len(batch) - hold
        held = batch.take(np.arange(decided, len(batch))) if hold else None
        yield batch if keep[:decided].all() and not hold else batch.take(np.flatnonzero(keep[:decided]))
    if held is not None:
        keep, _ = guard.keep(held.t_ns, final=True)
        yield held.take(np.flatnonzero(keep))


def _guard_topics(reader) -> int | None:
    """Each topic's messages through a time guard of its own (in file order); the earliest
    time kept, or None."""
    first = None
    for name, td in list(reader.topics.items()):
        if not td.t_ns.size:
            continue
        g = TimeGuard()
        keep, _ = g.keep(td.t_ns, final=True)
        if not keep.all():
            td.t_ns = td.t_ns[keep]
            td.fields = {k: v[keep] for k, v in td.fields.items()}
            td.count = int(td.t_ns.size)
            reader.report.warnings.extend(g.warnings(f"topic {name}"))
        if td.t_ns.size:
            first = int(td.t_ns.min()) if first is None else min(first, int(td.t_ns.min()))
    return first


def decoder_stats(decoder: DbcDecoder | None) -> dict:
    if decoder is None:
        return {}
    return {
        "frames_seen": decoder.frames_seen, "frames_decoded": decoder.frames_decoded,
        "short_frames": dict(decoder.short_frames),
        "unknown_ids": {f"0x{k[0]:X}{'x' if k[1] else ''}@bus{k[2]}": v for k, v in sorted(decoder.unknown_ids.items())},
    }
