"""``vehest info``: what a log holds (ids, topics, counts, rates, what the DBC decodes)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .dbc import pgn_of, sa_of
from .frames import FrameBatch
from .read import read_log

if TYPE_CHECKING:  # the config's models (pydantic) are not imported to read a log
    from ..config import Config


class IdCounter:
    """Per (id, extended, bus): frame count, first and last time."""

    def __init__(self):
        self.stats: dict[tuple[int, bool, int], list] = {}

    def __call__(self, batch: FrameBatch) -> None:
        if not len(batch):
            return
        key = batch.can_id.astype(np.uint64) | (batch.extended.astype(np.uint64) << np.uint64(32)) | (
            batch.bus.astype(np.uint64) << np.uint64(33))
        uniq, inv = np.unique(key, return_inverse=True)
        counts = np.bincount(inv)
        first = np.full(uniq.size, np.iinfo(np.int64).max)
        last = np.full(uniq.size, np.iinfo(np.int64).min)
        np.minimum.at(first, inv, batch.t_ns)
        np.maximum.at(last, inv, batch.t_ns)
        for k, c, a, b in zip(uniq.tolist(), counts.tolist(), first.tolist(), last.tolist()):
            slot = (k & 0xFFFFFFFF, bool((k >> 32) & 1), k >> 33)
            s = self.stats.get(slot)
            if s is None:
                self.stats[slot] = [c, a, b]
            else:
                s[0] += c
                s[1] = min(s[1], a)
                s[2] = max(s[2], b)


def _rate(count: int, first: int, last: int) -> float:
    return (count - 1) / ((last - first) / 1e9) if count > 1 and last > first else 0.0


def log_info(path: str | Path, config: Config, extra_dbc: list[Path] = (), progress=None) -> dict:
    counter = IdCounter()
    content = read_log(path, config, extra_dbc, progress, frame_hook=counter)
    rep = content.report
    names = {}
    if content.decoder is not None:
        for (fid, ext), plan in content.decoder.plans.items():
            names[(fid, ext)] = plan.name
    ids = []
    for (fid, ext, bus), (c, a, b) in sorted(counter.stats.items()):
        key = fid
        if content.decoder is not None and content.decoder.j1939 and ext:
            key = int(pgn_of(fid))
        row = {"id": f"0x{fid:X}", "extended": ext, "bus": bus, "count": c,
               "rate_hz": round(_rate(c, a, b), 3), "message": names.get((key, ext))}
        if ext:  # J1939 reading of a 29-bit id: parameter group and source address
            row.update(pgn=int(pgn_of(fid)), source_address=int(sa_of(fid)))
        ids.append(row)
    topics = []
    for topic, count in sorted(getattr(content.reader, "channel_counts", {}).items()):
        td = content.topics.get(topic)
        rate = 0.0
        if td is not None and td.t_ns.size > 1:
            rate = _rate(td.t_ns.size, int(td.t_ns.min()), int(td.t_ns.max()))
        topics.append({"topic": topic, "count": count, "rate_hz": round(rate, 3),
                       "schema": td.schema if td else None, "encoding": td.encoding if td else None,
                       "fields": len(td.fields) if td else 0,
                       "field_names": sorted(td.fields)[:500] if td else []})
    firsts = [v[1] for v in counter.stats.values()]
    lasts = [v[2] for v in counter.stats.values()]
    for td in content.topics.values():
        if td.t_ns.size:
            firsts.append(int(td.t_ns.min()))
            lasts.append(int(td.t_ns.max()))
    span = (min(firsts), max(lasts)) if firsts else None
    out = {
        "file": str(path), "format": rep.format,
        "duration_s": round((span[1] - span[0]) / 1e9, 6) if span else 0.0,
        "start_ns": span[0] if span else None,
        "data_frames": rep.data_frames, "error_frames": rep.error_frames, "remote_frames": rep.remote_frames,
        "ids": ids, "topics": topics, "truncated": rep.truncated, "warnings": rep.warnings,
    }
    if content.decoder is not None:
        d = content.decoder
        out["dbc"] = {
            "decoded_frames": d.frames_decoded, "unknown_frames": int(sum(d.unknown_ids.values())),
            "unknown_ids": sorted({f"0x{k[0]:X}" for k in d.unknown_ids}),
            "short_frames": dict(d.short_frames),
            "j1939": d.j1939, "j1939_from": "the DBC" if d.j1939_auto else "the config or --j1939",
            "j1939_tp": getattr(d, "tp_counts", None),
        }
    return out
