"""Log formats: the reader registry, found by suffix and confirmed by the file's magic bytes
(as python-can's ``LogReader`` does); a file with no known suffix is recognised by its bytes.

Adding a reader: a :class:`~.reader.Reader` subclass with ``format``, ``suffixes`` and
``sniff``, and one entry in ``READERS`` (``docs/architecture.md``, "How to add a reader").
"""

from __future__ import annotations

from ..errors import LogFormatError
from .asc import AscReader
from .blf import BlfReader
from .candump import CandumpReader
from .mcap_log import McapLog
from .mf4 import Mf4Reader
from .reader import Reader, ReaderOptions
from .sources import LogSource, Source
from .trc import TrcReader

READERS: dict[str, type[Reader]] = {r.format: r for r in (BlfReader, AscReader, McapLog, CandumpReader, TrcReader,
                                                                 Mf4Reader)}
SUFFIXES = {suf: fmt for fmt, r in READERS.items() for suf in r.suffixes}
# formats whose magic bytes are mandatory (text formats have none worth insisting on)
# (and candump: ".log" is every tool's suffix, so its content must say it is candump)
STRICT_MAGIC = {"blf", "mcap", "candump", "mf4"}


def register_reader(cls: type[Reader]) -> type[Reader]:
    """Add a reader (a plug-in, or a test's toy format) under its ``format`` and ``suffixes``."""
    if cls.format in READERS:
        raise ValueError(f"a reader for '{cls.format}' is registered already")
    clash = [s for s in cls.suffixes if s in SUFFIXES]
    if clash:
        raise ValueError(f"suffixes {', '.join(clash)} belong to another reader")
    READERS[cls.format] = cls
    SUFFIXES.update({s: cls.format for s in cls.suffixes})
    return cls


def _sniff(head: bytes) -> str | None:
    return next((fmt for fmt, r in READERS.items() if r.sniff(head)), None)


def detect_format(source: Source) -> str:
    """Format name of ``source`` from its suffix, confirmed by its first bytes.

    Raises ``LogFormatError`` (exit 3) for a missing, empty or unrecognised file.
    """
    src = LogSource(source)
    try:
        if not src.exists():
            raise LogFormatError(f"{src}: no such file")
        if src.is_dir():
            raise LogFormatError(f"{src}: is a folder, expected a log file ({', '.join(sorted(SUFFIXES))})")
        if not src.is_regular():
            raise LogFormatError(f"{src}: not a regular file (a device, FIFO or socket); copy the log to a file")
        head = src.head(64)
    except OSError as exc:
        raise LogFormatError(f"{src}: cannot read: {exc.strerror or exc}") from None
    if not head:
        raise LogFormatError(f"{src}: file is empty")
    name = src.name.lower()
    by_suffix = next((fmt for suf, fmt in sorted(SUFFIXES.items(), key=lambda kv: -len(kv[0]))
                      if name.endswith(suf)), None)
    sniffed = _sniff(head)
    if by_suffix and sniffed and by_suffix != sniffed:
        raise LogFormatError(f"{src}: suffix says {by_suffix} but the content looks like {sniffed}; rename the file")
    fmt = by_suffix or sniffed
    if fmt is None:
        raise LogFormatError(
            f"{src}: unknown log format (supported: {', '.join(sorted(SUFFIXES))}); "
            "pass a Vector BLF/ASC, an MCAP, an ASAM MF4, a candump .log or a PCAN .trc file")
    if fmt in STRICT_MAGIC and sniffed != fmt:
        raise LogFormatError(f"{src}: not a valid {fmt.upper()} file (wrong magic bytes; damaged or renamed?)")
    return fmt


def open_reader(source: Source, options: ReaderOptions | None = None) -> Reader:
    """The registered reader for ``source`` (a path, an fsspec URL or a binary file object)."""
    return READERS[detect_format(source)](source, options)
