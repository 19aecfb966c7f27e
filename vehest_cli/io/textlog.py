"""Text logs read through python-can's parsers (Vector ASC, PEAK TRC): the shared part.

python-can parses each dialect line by line into ``Message`` objects; here the text stream
under it is bounded (``CountingText``: blank-line runs skipped at C speed, over-long lines
skipped in pieces, line numbers kept for messages), lines no CAN frame can be are skipped and
named, a last line cut while writing is dropped and named, and the messages become columnar
``FrameBatch`` es.  A subclass gives python-can's reader (``_messages``), the absolute start
(``_start_ns``), the bus number of a message's channel (``_bus``) and its own end-of-file
checks (``_finish``).
"""

from __future__ import annotations

import gzip
import io
import re
from collections.abc import Iterator

import numpy as np

from .frames import FrameBatch
from .reader import Reader

BATCH = 65536


class CountingText(io.TextIOWrapper):
    """Text stream that remembers the line number python-can is reading, whether the last
    line read had its end of line, and the trigger-block markers seen.

    Lines are split here, from 1 MB pieces: runs of blank lines (which carry nothing in ASC)
    are skipped at C speed, so a gigabyte of newlines takes seconds, and a line longer than
    ``MAX_LINE_CHARS`` is skipped in pieces, so a 1 GB "line" costs no memory."""

    lineno = 0
    last_complete = True
    cut_line = ""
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
        buf, pos = self._buf, self._pos
        nl = buf.find("\n", pos)
        if 0 <= nl - pos < MAX_LINE_CHARS:  # the common case: a whole line in the buffer
            line = buf[pos:nl + 1]
            if not line.isspace():
                self._pos = nl + 1
                self.lineno += 1
                if "rigger" in line or "RIGGER" in line:
                    self._markers(line)
                return line
        return self._next_slow()

    def _markers(self, line: str) -> None:
        head = line.lstrip()[:20].lower()
        if head.startswith("begin triggerblock"):
            self.began = True
        elif head.startswith("end triggerblock"):
            self.ended = True

    def _next_slow(self) -> str:
        """Blank-line runs, over-long lines, the end of the buffer and of the file."""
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
        self.cut_line = "" if self.last_complete else line[:80]  # what a last line without its end held
        self._markers(line)
        return line


_NON_BLANK = re.compile(r"\S")
READ_CHARS = 1 << 20
MAX_LINE_CHARS = 1 << 16
MAX_DATA_BYTES = 64  # CAN FD
MAX_CHANNEL = 65534  # bus numbers are 1-based uint16
SHOW_LINES = 5  # line numbers named per kind of skipped line


class KeepOpen(io.RawIOBase):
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


def not_a_frame(msg) -> str | None:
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


class TextLogReader(Reader):
    """Base of the python-can text-log readers (module docstring)."""

    def __iter__(self) -> Iterator[FrameBatch]:
        with self.src.open() as raw:
            gz = gzip.GzipFile(fileobj=raw, mode="rb") if self.src.suffix == ".gz" else None
            # python-can closes the text stream when it finishes: through KeepOpen that leaves
            # the source open for its owner (a caller's file object)
            text = CountingText(io.BufferedReader(KeepOpen(gz or raw)), encoding="utf-8", errors="replace")
            try:
                yield from self._read(text)
            finally:
                text.close()
                if gz is not None:
                    gz.close()
        self.bytes_done = self.bytes_total

    def _messages(self, text):  # pragma: no cover - each subclass gives its parser
        raise NotImplementedError

    def _start_ns(self, reader) -> int:
        return 0

    def _bus(self, channel) -> int:
        return channel if isinstance(channel, int) and channel >= 1 else 1

    def _finish(self, text) -> None:
        """Checks at the end of the file (ASC: its end marker)."""

    def _read(self, text) -> Iterator[FrameBatch]:
        reader = self._messages(text)
        rows: list = []
        rows_line: list[int] = []
        skipped: dict[str, list[int]] = {}
        parsed_line = 0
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
            parsed_line = text.lineno  # the line of the newest message of any kind
            if self.report.start_ns is None:
                self.report.start_ns = self._start_ns(reader)
            if msg.is_error_frame:
                self.report.error_frames += 1
                continue
            if msg.is_remote_frame:
                self.report.remote_frames += 1
                continue
            why = not_a_frame(msg)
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
        elif (not text.last_complete and _NON_BLANK.search(text.cut_line) and not text.ended
              and parsed_line != text.lineno):
            # a cut last line the parser could not make a frame of (python-can skips it without a word)
            self.report.truncated = True
            self.report.warnings.append(f"{self.path.name}: the file ends inside line {text.lineno} (cut while "
                                        f"writing?): {text.cut_line.strip()[:40]!r} was not read, the frames "
                                        "before it were kept")
        if rows:
            yield self._batch(rows)
        for why, lines in skipped.items():
            shown = ", ".join(map(str, lines[:SHOW_LINES])) + (" ..." if len(lines) > SHOW_LINES else "")
            self.report.warnings.append(f"{self.path.name}: {len(lines)} lines skipped, {why} (line {shown})")
        if text.long_lines:
            self.report.warnings.append(f"{self.path.name}: {text.long_lines} lines longer than {MAX_LINE_CHARS} "
                                        f"characters skipped (no {self.format.upper()} line is that long: damaged?)")
        self._finish(text)

    def _batch(self, msgs: list) -> FrameBatch:
        n = len(msgs)
        width = 64 if any(len(m.data) > 8 for m in msgs) else 8
        data = np.zeros((n, width), np.uint8)
        for i, m in enumerate(msgs):
            d = bytes(m.data)
            data[i, : len(d)] = np.frombuffer(d, np.uint8)
        chan = [m.channel for m in msgs]
        bus = np.array([self._bus(c) for c in chan], np.uint16)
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
