"""Log formats: a registry from suffix to reader, checked against the file's magic bytes."""

from __future__ import annotations

from pathlib import Path

from ..errors import LogFormatError
from .asc import AscReader
from .blf import BlfReader
from .mcap_log import McapLog

READERS = {"blf": BlfReader, "asc": AscReader, "mcap": McapLog}
SUFFIXES = {".blf": "blf", ".asc": "asc", ".asc.gz": "asc", ".mcap": "mcap"}


def _sniff(head: bytes) -> str | None:
    if head.startswith(b"LOGG"):
        return "blf"
    if head.startswith(b"\x89MCAP"):
        return "mcap"
    if head.startswith(b"\x1f\x8b"):
        return "asc"  # gzip: only .asc.gz is supported
    text = head.lstrip(b"\xef\xbb\xbf").lstrip()
    if text[:4].lower() in (b"date", b"base", b"begi", b"// v", b"inte", b"no i") or text[:2] == b"//":
        return "asc"
    return None


def detect_format(path: str | Path) -> str:
    """Format name of ``path`` from its suffix, confirmed by its first bytes.

    Raises ``LogFormatError`` (exit 3) for a missing, empty or unrecognised file.
    """
    p = Path(path)
    if not p.exists():
        raise LogFormatError(f"{p}: no such file")
    if p.is_dir():
        raise LogFormatError(f"{p}: is a folder, expected a log file (.blf, .asc, .mcap)")
    try:
        with open(p, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read: {exc.strerror}") from None
    if not head:
        raise LogFormatError(f"{p}: file is empty")
    name = p.name.lower()
    by_suffix = next((fmt for suf, fmt in SUFFIXES.items() if name.endswith(suf)), None)
    sniffed = _sniff(head)
    if by_suffix and sniffed and by_suffix != sniffed:
        raise LogFormatError(f"{p}: suffix says {by_suffix} but the content looks like {sniffed}; rename the file")
    fmt = by_suffix or sniffed
    if fmt is None:
        raise LogFormatError(
            f"{p}: unknown log format (supported: {', '.join(sorted(SUFFIXES))}); "
            "pass a Vector BLF/ASC or an MCAP file")
    if fmt in ("blf", "mcap") and sniffed != fmt:
        raise LogFormatError(f"{p}: not a valid {fmt.upper()} file (wrong magic bytes; damaged or renamed?)")
    return fmt


def open_reader(path: str | Path, **options):
    fmt = detect_format(path)
    cls = READERS[fmt]
    if fmt == "mcap":
        return cls(path, **{k: v for k, v in options.items() if k in ("time_base", "topics", "fields")})
    return cls(path)
