"""Vector ASC reader: python-can's ``ASCReader`` parses the text, batches become columnar.

ASC is text, rarely the bulk of a fleet's data, and its dialects (locales, CANoe versions,
missing ``Begin Triggerblock``) are what python-can's parser already handles, so it is
used as is.  ``.asc.gz`` is read through ``gzip``.  Timestamps: python-can gives float
seconds relative to the ``date`` line; vehest adds that absolute start (milliseconds in the
header) as int64 ns, so long logs keep their microseconds.
"""

from __future__ import annotations

import gzip
import io
import logging
from collections.abc import Iterator

import numpy as np

from .frames import FrameBatch
from .reader import Reader

BATCH = 65536


class _CountingText(io.TextIOWrapper):
    """Text stream that remembers the line number python-can is reading."""

    lineno = 0

    def __next__(self) -> str:  # python-can iterates the file line by line
        line = super().__next__()
        self.lineno += 1
        return line


class _KeepOpen(io.RawIOBase):
    """A raw stream over ``f`` whose ``close`` does not close ``f``."""

    def __init__(self, f):
        self._f = f

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        data = self._f.read(len(b))
        b[: len(data)] = data
        return len(data)

    def tell(self) -> int:
        return self._f.tell()


def _start_ns(reader) -> int:
    """Absolute start from the ASC ``date`` line (millisecond resolution), 0 when absent."""
    date = getattr(reader, "date", None)
    if not date:
        return 0
    try:
        return int(round(reader._datetime_to_timestamp(date) * 1000)) * 1_000_000
    except Exception:  # python-can raises on dates it cannot parse
        return 0


class AscReader(Reader):
    format = "asc"
    suffixes = (".asc", ".asc.gz")

    @staticmethod
    def sniff(head: bytes) -> bool:
        if head.startswith(b"\x1f\x8b"):
            return True  # gzip: only .asc.gz is supported
        text = head.lstrip(b"\xef\xbb\xbf").lstrip()
        return text[:4].lower() in (b"date", b"base", b"begi", b"// v", b"inte", b"no i") or text[:2] == b"//"

    def __iter__(self) -> Iterator[FrameBatch]:
        with self.src.open() as raw:
            gz = gzip.GzipFile(fileobj=raw, mode="rb") if self.src.suffix == ".gz" else None
            # python-can closes the text stream when it finishes: through _KeepOpen that leaves
            # the source open for its owner (a caller's file object)
            text = _CountingText(io.BufferedReader(_KeepOpen(gz or raw)), encoding="utf-8", errors="replace")
            try:
                yield from self._read(text)
            finally:
                text.close()
                if gz is not None:
                    gz.close()
        self.bytes_done = self.bytes_total

    def _read(self, text) -> Iterator[FrameBatch]:
        import can

        logging.getLogger("can.io.asc").setLevel(logging.ERROR)
        reader = can.ASCReader(text)  # relative seconds: small floats keep microseconds exactly
        rows: list = []
        it = iter(reader)
        while True:
            try:
                msg = next(it)
            except StopIteration:
                break
            except Exception as exc:  # python-can raises bare ValueError etc. on damaged lines
                self.report.truncated = True
                self.report.warnings.append(
                    f"{self.path.name}: reading stopped at line {text.lineno}: {exc}; frames before it were kept")
                break
            if self.report.start_ns is None:
                self.report.start_ns = _start_ns(reader)
            if msg.is_error_frame:
                self.report.error_frames += 1
                continue
            if msg.is_remote_frame:
                self.report.remote_frames += 1
                continue
            rows.append(msg)
            if len(rows) >= BATCH:
                yield self._batch(rows)
                rows = []
                self.bytes_done = text.buffer.tell() if hasattr(text.buffer, "tell") else 0
        if rows:
            yield self._batch(rows)

    def _batch(self, msgs: list) -> FrameBatch:
        n = len(msgs)
        width = 64 if any(len(m.data) > 8 for m in msgs) else 8
        data = np.zeros((n, width), np.uint8)
        for i, m in enumerate(msgs):
            d = bytes(m.data)
            data[i, : len(d)] = np.frombuffer(d, np.uint8)
        chan = [m.channel for m in msgs]
        bus = np.array([(c + 1) if isinstance(c, int) else 1 for c in chan], np.uint16)
        batch = FrameBatch(
            t_ns=(self.report.start_ns or 0)
            + np.round(np.array([m.timestamp for m in msgs], np.float64) * 1e9).astype(np.int64),
            can_id=np.array([m.arbitration_id for m in msgs], np.uint32),
            extended=np.array([m.is_extended_id for m in msgs], bool), bus=bus,
            length=np.array([len(m.data) for m in msgs], np.uint8),
            fd=np.array([m.is_fd for m in msgs], bool), data=data,
        )
        self.report.data_frames += n
        return batch
