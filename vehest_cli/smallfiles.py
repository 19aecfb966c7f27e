"""Reading a small file named by a user or a data file: a config, a scenario, a model's
manifest or arrays, a summary, a truth file.  Whatever the path is, nothing is read before it
is known to be a regular file of at most ``limit`` bytes, so ``/dev/zero``, a FIFO, a folder
or a huge file is refused with a message instead of filling memory or blocking."""

from __future__ import annotations

import os
import stat
from pathlib import Path


def read_regular(path: Path, limit: int, error: type[Exception], what: str, follow_links: bool = True) -> bytes:
    """The bytes of ``path``; ``error(message)`` when it is missing, unreadable, not a regular
    file (or, with ``follow_links=False``, a link) or over ``limit`` bytes."""
    try:
        st = os.stat(path) if follow_links else os.lstat(path)
    except FileNotFoundError:
        raise error(f"{what} file not found: {path}") from None
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a link" if stat.S_ISLNK(st.st_mode) else "a folder, device or FIFO"
        raise error(f"{what} {path} is not a regular file ({kind}); give a plain file")
    if st.st_size > limit:
        raise error(f"{what} {path} is larger than {limit >> 20} MB ({st.st_size} bytes)")
    try:
        with open(path, "rb") as f:
            return f.read(limit + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
