"""ASAM MDF 4 bus-logging reader (CANedge, Vector, ETAS and other loggers) through asammdf.

An MF4 bus log holds CAN frames as records of a ``CAN_DataFrame`` channel group
(``BusChannel``, ``ID``, ``IDE``, ``DLC``, ``DataLength``, ``DataBytes``, ``Dir``, ``EDL``,
``BRS``, ``ESI``), often one group per bus or direction or id (CANedge "multi-group" files),
beside ``CAN_ErrorFrame``, ``CAN_RemoteFrame`` and ``LIN_*`` groups.  Each data-frame group is
read field by field with asammdf (``MDF.get(name, group, index)``: numpy arrays) and becomes
``FrameBatch`` columns: no object per frame.  Times are the file's start time (int64
ns) plus the records' float seconds.  Groups are merged in time order (stable), since several
groups interleave in time.

Files of decoded signals (CANape, INCA and other measurement tools write MDF this way): each
group with a time master and no bus-logging channel becomes a topic ``mdf/<group>`` whose
fields are its channels' physical values (asammdf applies the file's conversions), with the
units the file declares; ``channels:`` maps them with ``{mdf_channel: NAME}``.

Counted, not decoded: error and remote frames (as in BLF) and LIN frames (a warning says how
many).  Damage: an unfinalised file (``UnFinMF``: the logger lost power or the card was pulled)
is read as far as asammdf recovers it, with a warning (a group whose last record the cut left
shorter in some fields than in the time channel: the whole records); a file asammdf cannot open at all is
exit 3 with its reason.  A group whose declared size is beyond what the file can hold (a
hostile or damaged cycle count, or compressed blocks inflating past ``INFLATE_LIMIT`` times
the file) is skipped with a warning.
"""

from __future__ import annotations

import gc
import io
import logging
import sys
from collections.abc import Iterator
from types import SimpleNamespace

import numpy as np

from ..errors import LogFormatError
from .frames import FrameBatch, TopicData
from .reader import Reader, library_stdout

INFLATE_LIMIT = 200  # records may be deflated (DZ blocks); CAN data compresses 5-10x, not 200x
INFLATE_FLOOR = 256 << 20
MAX_TIME_S = 1e9  # record times are seconds from the file's start: beyond 31 years they are damage
BUS_GROUPS = ("CAN_DataFrame", "CAN_ErrorFrame", "CAN_RemoteFrame", "LIN_Frame")


def _asammdf():
    try:
        import asammdf
    except ImportError:  # pragma: no cover - a dependency; a broken install gets a message
        raise LogFormatError("reading MF4 needs asammdf: pip install asammdf") from None
    return asammdf


class Mf4Reader(Reader):
    format = "mf4"
    suffixes = (".mf4", ".mdf")

    def __init__(self, source, options=None):
        super().__init__(source, options)
        self._mdf = None
        self.channel_counts: dict[str, int] = {}  # decoded-signal topics (as the MCAP reader's)
        self.mdf_catalog: dict[str, list[str]] = {}  # decoded-signal group topic -> every channel name, read or not

    @staticmethod
    def sniff(head: bytes) -> bool:
        return head.startswith((b"MDF     4", b"UnFinMF 4"))

    def _open(self):
        asammdf = _asammdf()
        logging.getLogger("asammdf").setLevel(logging.CRITICAL)
        # asammdf's half-built MDF4 raises in its __del__ when opening fails, which Python prints
        # as a traceback on stderr: while opening, such errors from asammdf's objects are dropped
        previous = sys.unraisablehook

        def quiet(unraisable):
            if "asammdf" not in getattr(unraisable.object, "__module__", "") + repr(unraisable.object):
                previous(unraisable)

        sys.unraisablehook = quiet
        try:
            try:
                with library_stdout("asammdf"):
                    if self.src.local is not None:
                        return asammdf.MDF(str(self.src.local))
                    with self.src.open() as f:
                        return asammdf.MDF(io.BytesIO(f.read()))
            except Exception as exc:  # noqa: BLE001 - asammdf raises many types on damaged files
                what = ("cut: a block lies past the end of the file" if "seek" in str(exc)
                        else f"{type(exc).__name__}: {exc}")
            gc.collect()  # the half-built object is garbage now: let it go while errors are quiet
        finally:
            sys.unraisablehook = previous
        raise LogFormatError(f"{self.path}: asammdf cannot read this MF4 file ({what}); nothing could be "
                             "recovered from it")

    def prepare(self, progress=None) -> int | None:
        """Open the file; read its decoded-signal groups (if any) into ``topics``, one per
        group (``mdf/<group>``, fields its channel names).  Their earliest time [ns], or
        ``None`` for a bus log, whose frames are then streamed by ``__iter__``."""
        if self._mdf is None:
            self._mdf = self._open()
            self._header(self._mdf)
            self._read_signals(self._mdf)
        firsts = [int(td.t_ns.min()) for td in self.topics.values() if td.t_ns.size]
        return min(firsts) if firsts else None

    def _limit(self) -> int:
        return max(INFLATE_FLOOR, INFLATE_LIMIT * max(self.bytes_total or 0, 1))

    def _kind(self, group) -> str | None:
        names = {ch.name for ch in group.channels}
        return next((k for k in BUS_GROUPS if k in names), None)

    def _header(self, mdf) -> None:
        """The file's start time, and the warning for a file its logger never closed."""
        if self.src.head(16).startswith(b"UnFinMF"):
            self.report.truncated = True
            self.report.warnings.append(f"{self.path.name}: an unfinalised MF4 (the logger did not close it: "
                                        "power lost or card pulled?); read as far as its records go")
        start = mdf.start_time
        self.report.start_ns = int(start.timestamp() * 1_000_000) * 1000 if start is not None else 0

    def _read_signals(self, mdf) -> None:
        """Decoded signals (CANape, INCA, any MDF of measured values): each group with a
        master (time) channel and no bus-logging channel becomes a topic of physical values
        (asammdf applies the file's conversions).  ``options.mdf_channels`` limits what is
        read (names, or the part before a CANape ``\\`` source suffix); channels that are
        not numbers (texts, arrays) are left out, and named when asked for."""
        wanted = self.options.mdf_channels
        masters = getattr(mdf, "masters_db", {})
        for gi, group in enumerate(mdf.groups):
            n = int(group.channel_group.cycles_nr)
            if n == 0 or self._kind(group) is not None or gi not in masters:
                continue
            self.mdf_catalog[f"mdf/{gi}"] = [ch.name for i, ch in enumerate(group.channels) if i != masters[gi]]
            picks = [(i, ch.name) for i, ch in enumerate(group.channels)
                     if i != masters[gi] and (wanted is None or ch.name in wanted or ch.name.split("\\")[0] in wanted)]
            if not picks:
                continue
            if n * max(int(group.channel_group.samples_byte_nr), 1) > self._limit():
                self.report.warnings.append(f"{self.path.name}: group {gi} declares {n} records, more than the file "
                                            "can hold; skipped (damaged?)")
                continue
            fields, units, t, skipped = {}, {}, None, []
            for i, name in picks:
                try:
                    with library_stdout("asammdf"):
                        sig = mdf.get(name, group=gi, index=i)
                except Exception as exc:  # noqa: BLE001 - one damaged channel: say so, keep the rest
                    self.report.warnings.append(f"{self.path.name}: group {gi} channel {name} unreadable "
                                                f"({type(exc).__name__}: {exc}); skipped")
                    continue
                values = np.asarray(sig.samples)
                if values.ndim != 1 or values.dtype.kind not in "biuf":
                    skipped.append(name)
                    continue
                if t is None:
                    t = np.asarray(sig.timestamps, np.float64)
                if values.size != t.size or name in fields:
                    skipped.append(name)
                    continue
                fields[name] = values.astype(np.float64)
                if sig.unit:
                    units[name] = str(sig.unit)
            if skipped and wanted is not None:
                self.report.warnings.append(f"{self.path.name}: group {gi}: channels {', '.join(skipped[:10])} are "
                                            "not numbers (text or arrays) and were left out")
            if not fields:
                continue
            ok = np.isfinite(t) & (np.abs(t) < MAX_TIME_S)
            if not ok.all():
                self.report.warnings.append(f"{self.path.name}: group {gi}: {int((~ok).sum())} samples without a "
                                            "valid time; skipped")
                t = t[ok]
                fields = {k: v[ok] for k, v in fields.items()}
            topic = f"mdf/{gi}"
            t_ns = self.report.start_ns + np.round(t * 1e9).astype(np.int64)
            self.topics[topic] = TopicData(topic, "mdf", str(group.channel_group.acq_name or ""), t_ns, fields,
                                           int(t_ns.size), units)
            self.channel_counts[topic] = int(t_ns.size)

    def __iter__(self) -> Iterator[FrameBatch]:
        if self._mdf is None:
            self.prepare()
        mdf, self._mdf = self._mdf, None
        try:
            limit = self._limit()
            batches = []
            lin = 0
            for gi, group in enumerate(mdf.groups):
                cg = group.channel_group
                n = int(cg.cycles_nr)
                if n == 0:
                    continue
                kind = self._kind(group)
                if kind is None:
                    if f"mdf/{gi}" not in self.topics:
                        self.report.other_objects += n
                    continue
                if n * max(int(cg.samples_byte_nr), 1) > limit:
                    self.report.warnings.append(f"{self.path.name}: group {gi} ({kind}) declares {n} records, more "
                                                "than the file can hold; skipped (damaged?)")
                    continue
                if kind == "CAN_ErrorFrame":
                    self.report.error_frames += n
                elif kind == "CAN_RemoteFrame":
                    self.report.remote_frames += n
                elif kind == "LIN_Frame":
                    lin += n
                else:
                    b = self._group(mdf, gi, n)
                    if b is not None:
                        batches.append(b)
            if lin:
                self.report.other_objects += lin
                self.report.warnings.append(f"{self.path.name}: {lin} LIN frames counted, not decoded (vehest decodes "
                                            "CAN)")
        finally:
            mdf.close()
        if not batches:
            return
        frames = FrameBatch.concat(batches)
        if len(batches) > 1:
            frames = frames.take(np.argsort(frames.t_ns, kind="stable"))
        self.report.data_frames += len(frames)
        self.bytes_done = self.bytes_total
        yield frames

    def _group(self, mdf, gi: int, declared: int) -> FrameBatch | None:
        """One ``CAN_DataFrame`` group as columns.  Each field is read by its group and index,
        as physical values: loggers store constant fields (the bus of a one-bus group, IDE of
        an 11-bit group) as MDF *virtual* channels, whose raw value is the record number."""
        g = "CAN_DataFrame"
        index = {ch.name: i for i, ch in enumerate(mdf.groups[gi].channels)}

        names = ("ID", "DataBytes", "IDE", "DataLength", "DLC", "EDL", "BusChannel")

        def field(name: str, samples_only: bool = False):
            i = index.get(f"{g}.{name}")
            if i is None:
                return None
            with library_stdout("asammdf"):
                if samples_only:  # no check that the field's records match the time channel's
                    return SimpleNamespace(samples=mdf.get(f"{g}.{name}", group=gi, index=i, samples_only=True)[0])
                return mdf.get(f"{g}.{name}", group=gi, index=i)

        try:
            got = {k: field(k) for k in names}
        except Exception as exc:  # noqa: BLE001 - a cut last record (fields of unequal length), or damage
            try:  # the fields and the time channel as far as every one of them has records
                got = {k: field(k, samples_only=True) for k in names}
                with library_stdout("asammdf"):
                    master = np.asarray(mdf.get_master(gi))
                n = min([master.size] + [len(v.samples) for v in got.values() if v is not None])
                for v in got.values():
                    if v is not None:
                        v.samples = v.samples[:n]
                if got["ID"] is not None:
                    got["ID"].timestamps = master[:n]
                why = f"{type(exc).__name__}: {exc}"
            except Exception as exc2:  # noqa: BLE001 - a damaged group: say so, keep the others
                self.report.warnings.append(f"{self.path.name}: group {gi} ({g}) unreadable "
                                            f"({type(exc2).__name__}: {exc2}); skipped")
                return None
        else:
            why = "the rest of its data is cut or damaged"
        ident, payload_sig = got["ID"], got["DataBytes"]
        if ident is None or payload_sig is None:
            self.report.warnings.append(f"{self.path.name}: group {gi} ({g}) lacks the ID or DataBytes field; skipped")
            return None
        ide, length, dlc, edl, bus = (got[k] for k in names[2:])
        n = len(ident.samples)
        if n < declared:  # asammdf stops at a cut or damaged data block (and prints why: kept off stdout)
            self.report.truncated = True
            self.report.warnings.append(f"{self.path.name}: group {gi} ({g}): {n} of the {declared} records it "
                                        f"declares could be read ({why})")
        raw_id = np.asarray(ident.samples).astype(np.uint64)
        extended = (np.asarray(ide.samples).astype(bool) if ide is not None else np.zeros(n, bool)) \
            | ((raw_id & np.uint64(0x80000000)) != 0)
        can_id = (raw_id & np.where(extended, np.uint64(0x1FFFFFFF), np.uint64(0x7FF))).astype(np.uint32)
        payload = np.asarray(payload_sig.samples, np.uint8)
        if payload.ndim == 1:
            payload = payload.reshape(n, -1)
        n_len = length if length is not None else dlc
        lens = np.asarray(n_len.samples, np.int64) if n_len is not None else np.full(n, payload.shape[1])
        lens = np.clip(lens, 0, payload.shape[1])
        fd = np.asarray(edl.samples).astype(bool) if edl is not None else (lens > 8)
        buses = (np.clip(np.asarray(bus.samples, np.int64), 1, 65535).astype(np.uint16) if bus is not None
                 else np.ones(n, np.uint16))
        width = 64 if payload.shape[1] > 8 else 8
        data = np.zeros((n, width), np.uint8)
        data[:, : min(width, payload.shape[1])] = payload[:, :width]
        data *= np.arange(width)[None, :] < lens[:, None]  # bytes past the frame's length are padding
        t = np.asarray(ident.timestamps, np.float64)
        ok = np.isfinite(t) & (np.abs(t) < MAX_TIME_S)
        if not ok.all():
            self.report.warnings.append(f"{self.path.name}: group {gi}: {int((~ok).sum())} records without a valid "
                                        "time; skipped")
        t_ns = self.report.start_ns + np.round(np.where(ok, t, 0.0) * 1e9).astype(np.int64)
        b = FrameBatch(t_ns=t_ns, can_id=can_id, extended=extended, bus=buses, length=lens.astype(np.uint8), fd=fd,
                       data=data)
        return b if ok.all() else b.take(np.flatnonzero(ok))
