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
import re
from collections.abc import Iterator

import numpy as np

from .frames import FrameBatch
from .reader import Reader

BATCH = 65536


class _CountingText(io.TextIOWrapper):
    """Text stream that remembers the line number python-can is reading, whether the last
    line read had its end of line, and the trigger-block markers seen.

    Lines are split here, from 1 MB pieces: runs of blank lines (which carry nothing in ASC)
    are skipped at C speed, so a gigabyte of newlines takes seconds, and a line longer than
    ``MAX_LINE_CHARS`` is skipped in pieces, so a 1 GB "line" costs no memory."""

    lineno = 0
    last_complete = True
    began = False
    ended = False
    long_lines = 0
    _buf = ""
    _pos = 0
    _eof = False

    def _fill(self) -> bool:
        """Append the next piece to the buffer; False at the end of the file."""
        if self._eof:
            return False
        piece = self.read(READ_CHARS)
        if not piece:
            self._eof = True
            return False
        self._buf = self._buf[self._pos:] + piece
        self._pos = 0
        return True

    def _skip_long_line(self) -> None:
        # no ASC line is this long (a CAN FD frame is about 400 characters): drop it up to its end
        self.long_lines += 1
        self.lineno += 1
        while True:
            nl = self._buf.find("\n", self._pos)
            if nl >= 0:
                self._pos = nl + 1
                return
            self._buf, self._pos = "", 0
            if not self._fill():
                return

    def __next__(self) -> str:  # python-can iterates the file line by line
        while True:
            if self._buf[self._pos:self._pos + 1].isspace():  # blank lines, perhaps many: skip them all
                m = _NON_BLANK.search(self._buf, self._pos)
                end = self._buf.rfind("\n", self._pos, m.start() if m else len(self._buf)) + 1
                if end > self._pos:
                    self.lineno += self._buf.count("\n", self._pos, end)
                    self._pos = end
            nl = self._buf.find("\n", self._pos)
            if nl < 0:
                if len(self._buf) - self._pos > MAX_LINE_CHARS:
                    self._skip_long_line()
                    continue
                if self._fill():
                    continue
                if self._pos >= len(self._buf):
                    raise StopIteration
                line, self._buf, self._pos = self._buf[self._pos:], "", 0  # the last line, without its end
            elif nl - self._pos >= MAX_LINE_CHARS:
                self._pos = nl + 1
                self.long_lines += 1
                self.lineno += 1
                continue
            else:
                line, self._pos = self._buf[self._pos:nl + 1], nl + 1
            break
        self.lineno += 1
        self.last_complete = line.endswith("\n")
        head = line.lstrip()[:20].lower()
        if head.startswith("begin triggerblock"):
            self.began = True
        elif head.startswith("end triggerblock"):
            self.ended = True
        return line


_NON_BLANK = re.compile(r"\S")
READ_CHARS = 1 << 20
MAX_LINE_CHARS = 1 << 16
MAX_DATA_BYTES = 64  # CAN FD
MAX_CHANNEL = 65534  # bus numbers are 1-based uint16
SHOW_LINES = 5  # line numbers named per kind of skipped line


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


def _not_a_frame(msg) -> str | None:
    """Why a parsed line cannot be a CAN frame, or None."""
    if len(msg.data) > MAX_DATA_BYTES:
        return f"more than {MAX_DATA_BYTES} data bytes"
    ch = msg.channel
    if isinstance(ch, int) and not 0 <= ch <= MAX_CHANNEL:
        return f"a channel beyond {MAX_CHANNEL + 1}"
    limit = 1 << (29 if msg.is_extended_id else 11)
    if not 0 <= msg.arbitration_id < limit:
        return f"an id beyond {29 if msg.is_extended_id else 11} bits"
    return None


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
        rows_line: list[int] = []
        skipped: dict[str, list[int]] = {}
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
            why = _not_a_frame(msg)
            if why:
                skipped.setdefault(why, []).append(text.lineno)
                continue
            rows.append(msg)
            rows_line.append(text.lineno)
            if len(rows) > BATCH:  # the newest row stays back: it may be a cut last line
                yield self._batch(rows[:-1])
                rows, rows_line = rows[-1:], rows_line[-1:]
                self.bytes_done = text.buffer.tell() if hasattr(text.buffer, "tell") else 0
        if rows and not text.last_complete and rows_line[-1] == text.lineno:
            rows.pop()
            self.report.truncated = True
            self.report.warnings.append(f"{self.path.name}: the file ends inside line {text.lineno} (cut while "
                                        "writing?); that line was dropped, the frames before it were kept")
        if rows:
            yield self._batch(rows)
        for why, lines in skipped.items():
            shown = ", ".join(map(str, lines[:SHOW_LINES])) + (" ..." if len(lines) > SHOW_LINES else "")
            self.report.warnings.append(f"{self.path.name}: {len(lines)} lines skipped, {why} (line {shown})")
        if text.long_lines:
            self.report.warnings.append(f"{self.path.name}: {text.long_lines} lines longer than {MAX_LINE_CHARS} "
                                        "characters skipped (no ASC line is that long: damaged?)")
        if text.began and not text.ended and not self.report.truncated:
            self.report.truncated = True
            self.report.warnings.append(f"{self.path.name}: no 'End TriggerBlock' after line {text.lineno}: the "
                                        "file ends early (cut while writing?); the frames before it were kept")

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
