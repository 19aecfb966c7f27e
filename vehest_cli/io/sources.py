"""Where a log comes from: a local path, an fsspec URL (``s3://``, ``memory://``, ...), or an
open binary file object.  Readers take any of them (:class:`LogSource` wraps it), so
``vehest ingest s3://bucket/trip.blf`` reads the object without a temporary copy.

A reader reads its source front to back; BLF and ASC also seek back over a few bytes, which
every local file, fsspec file and ``io.BytesIO`` allows.  A file object passed in is never
closed by vehest (its owner closes it) and is read from its start.
"""

from __future__ import annotations

import hashlib
import os
import stat
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO, Iterator, Union

Source = Union[str, "os.PathLike[str]", BinaryIO]


def is_url(text: str) -> bool:
    return "://" in text and not text.startswith("file://")


class LogSource:
    """One log to read.  ``name``: the file name (for messages and suffixes); ``str()``: the
    path or URL as the user gave it; ``local``: the local path, when there is one."""

    def __init__(self, source: Source):
        self.fileobj: BinaryIO | None = None
        self.url: str | None = None
        self.local: Path | None = None
        if isinstance(source, LogSource):
            self.fileobj, self.url, self.local = source.fileobj, source.url, source.local
        elif hasattr(source, "read"):
            self.fileobj = source  # type: ignore[assignment]
        elif isinstance(source, str) and is_url(source):
            self.url = source
        else:
            self.local = Path(str(source).removeprefix("file://"))

    # -- naming ----------------------------------------------------------------------------
    def __str__(self) -> str:
        if self.local is not None:
            return str(self.local)
        if self.url is not None:
            return self.url
        return str(getattr(self.fileobj, "name", None) or getattr(self.fileobj, "path", None) or "<file object>")

    __fspath__ = None  # not a path: code that needs one asks for ``local``

    @property
    def name(self) -> str:
        return str(self).rstrip("/").replace("\\", "/").split("/")[-1]

    @property
    def suffix(self) -> str:
        n = self.name
        return n[n.rfind("."):].lower() if "." in n else ""

    # -- access ----------------------------------------------------------------------------
    def exists(self) -> bool:
        if self.local is not None:
            return self.local.exists()
        if self.url is not None:
            fs, p = _fs(self.url)
            return fs.exists(p)
        return True

    def is_dir(self) -> bool:
        if self.local is not None:
            return self.local.is_dir()
        if self.url is not None:
            fs, p = _fs(self.url)
            return fs.isdir(p)
        return False

    def is_regular(self) -> bool:
        """A local source must be a regular file (after links): ``/dev/zero``, a FIFO or a socket
        never ends, and no reader should wait on it.  URLs and file objects count as regular."""
        if self.local is None:
            return True
        return stat.S_ISREG(os.stat(self.local).st_mode)

    def size(self) -> int:
        if self.local is not None:
            return self.local.stat().st_size
        if self.url is not None:
            fs, p = _fs(self.url)
            return int(fs.size(p) or 0)
        f = self.fileobj
        pos = f.tell()
        end = f.seek(0, os.SEEK_END)
        f.seek(pos)
        return int(end)

    @contextmanager
    def open(self) -> Iterator[BinaryIO]:
        """A binary file positioned at the start (a caller's file object is rewound, not closed)."""
        if self.local is not None:
            with open(self.local, "rb") as f:
                yield f
        elif self.url is not None:
            import fsspec

            with fsspec.open(self.url, "rb") as f:
                yield f
        else:
            self.fileobj.seek(0)
            yield self.fileobj

    def head(self, n: int = 64) -> bytes:
        with self.open() as f:
            return f.read(n)


def _fs(url: str):
    """fsspec's filesystem for ``url``; a protocol it does not know, or whose package is not
    installed (``s3://`` needs ``s3fs``: ``pip install 'vehest[s3]'``), is a config error."""
    import fsspec

    try:
        return fsspec.core.url_to_fs(url)
    except (ImportError, ValueError) as exc:
        from ..errors import ConfigError

        raise ConfigError(f"{url}: cannot open this URL ({exc}); install the fsspec package for its protocol, "
                          "e.g. pip install 'vehest[s3]' for s3://") from None


def sha256_of(source: Source, chunk: int = 1 << 20) -> str:
    """The sha256 of a log's bytes (path, URL or file object): the one hash every part uses
    (trip metadata, the batch manifest)."""
    h = hashlib.sha256()
    with LogSource(source).open() as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()
