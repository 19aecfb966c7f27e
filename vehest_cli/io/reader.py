"""The reader contract: what every log reader is, takes and yields.

A reader is a class in the registry (``io/formats.py``: ``READERS``, found by suffix and
confirmed by magic bytes, as python-can's ``LogReader`` does).  It

* is built from a source (a path, an fsspec URL or a binary file object; ``io/sources.py``)
  and :class:`ReaderOptions`;
* declares ``format``, ``suffixes`` and ``sniff(head) -> bool`` (the first 64 bytes);
* has ``prepare(progress)``: formats read whole (MCAP, whose topics are decoded at once) read
  here and return their earliest time [ns]; streaming formats return ``None``;
* iterates :class:`~.frames.FrameBatch` es (CAN and CAN FD data frames, columnar, in file order);
* leaves sensor topics in ``topics`` (topic -> ``TopicData``; empty for CAN-only formats) and
  its counts and warnings in ``report`` (:class:`~.frames.ReadReport`); ``bytes_done`` /
  ``bytes_total`` drive progress bars.

``tests/test_reader_contract.py`` runs every registered reader through the contract: the same
frames from a path and from a file object, a report, a sniff that knows its own files.
"""

from __future__ import annotations

import contextlib
import io
import logging
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import ClassVar

from .frames import FrameBatch, ReadReport
from .sources import LogSource, Source


@dataclass(frozen=True)
class ReaderOptions:
    """Options a reader may use (each ignores those that do not apply to its format).

    ``time_base``: MCAP ``log_time`` or ``header`` stamps; ``topics``: MCAP topics to decode
    (``None``: all); ``fields``: per topic, the only field paths needed (JSON topics then parse
    only those); ``mdf_channels``: the only decoded-signal channels an MF4 reader reads
    (``None``: all of them)."""

    time_base: str = "log_time"
    topics: frozenset[str] | None = None
    fields: dict[str, set[str]] | None = None
    mdf_channels: frozenset[str] | None = None


class Reader:
    """Base of the registered readers (see the module docstring for the contract)."""

    format: ClassVar[str]
    suffixes: ClassVar[tuple[str, ...]]

    def __init__(self, source: Source, options: ReaderOptions | None = None):
        self.src = LogSource(source)
        self.path = self.src  # for messages: str() is the path or URL, .name the file name
        self.options = options or ReaderOptions()
        self.report = ReadReport(path=str(self.src), format=self.format)
        self.bytes_total = self.src.size()
        self.bytes_done = 0
        self.topics: dict = {}

    @staticmethod
    def sniff(head: bytes) -> bool:  # pragma: no cover - every reader overrides it
        return False

    def prepare(self, progress=None) -> int | None:
        """Read what must be read before frames are yielded; the earliest time [ns] or None."""
        return None

    def __iter__(self) -> Iterator[FrameBatch]:  # pragma: no cover
        raise NotImplementedError


@contextlib.contextmanager
def library_stdout(library: str):
    """Run a library that prints to stdout (asammdf's tracebacks and channel dumps on a cut
    block, mcap_ros2's schema errors) with stdout in a buffer, shown only as debug logging
    (``--debug``): on stdout it would spoil ``vehest info --json`` and put a traceback before the
    user; the reader's own warnings say what was lost.  ``sys.stdout`` is the process's, so two
    threads doing this at once (a Dask worker's) would restore each other's buffers: one at a
    time."""
    buf = io.StringIO()
    with _STDOUT_LOCK:
        try:
            with contextlib.redirect_stdout(buf):
                yield
        finally:
            if buf.getvalue():
                logging.getLogger(__name__).debug("%s printed: %s", library, buf.getvalue()[:4000])


_STDOUT_LOCK = threading.RLock()
