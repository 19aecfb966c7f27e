"""One batch run per output folder at a time: an exclusive ``flock`` on ``OUT/.vehest-batch.lock``
(released by the kernel when the process dies, even by SIGKILL, so a stale lock cannot block
the next cron run).  The holder's pid and start time are written in the file for the message
the second run prints.

The lock file is created exclusively when it is new and otherwise opened with ``O_NOFOLLOW``
and checked to be a plain file with one link, so a symlink or hard link planted in OUT cannot
make the run truncate another file (``/etc/passwd`` when run as root).  Its descriptor is
close-on-exec, and the local pool's workers are started before it is taken (``run.py``), so no
worker holds it after the main process dies.
"""

from __future__ import annotations

import fcntl
import json
import os
import stat
import time
from pathlib import Path

from ..errors import OutputError, VehestError, output_error

LOCK_NAME = ".vehest-batch.lock"


class BusyError(VehestError):
    """Another vehest batch holds the output folder."""

    exit_code = 4


def _open_lock(path: Path) -> int:
    flags = os.O_RDWR | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        return os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        pass
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        if exc.errno == 40:  # ELOOP: a symlink
            raise OutputError(f"{path} is a symbolic link; vehest never writes through links in its output folder: "
                              "remove it") from None
        raise output_error(path, exc) from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
        os.close(fd)
        raise OutputError(f"{path} is not a plain file of its own ({'hard-linked' if st.st_nlink != 1 else 'special'}); "
                          "remove it")
    return fd


class OutputLock:
    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / LOCK_NAME
        self.fd: int | None = None

    def __enter__(self) -> "OutputLock":
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise output_error(self.path.parent, exc) from None
        fd = _open_lock(self.path)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                who = json.loads(os.pread(fd, 4096, 0) or b"{}")
            except (json.JSONDecodeError, UnicodeDecodeError):
                who = {}
            os.close(fd)
            raise BusyError(f"{self.path.parent}: another vehest batch is writing here (pid {who.get('pid', '?')}, "
                            f"started {who.get('started', '?')}); this run did nothing. Wait for it, or use "
                            "another -o folder") from None
        info = json.dumps({"pid": os.getpid(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}).encode()
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, info, 0)
        except OSError:
            pass  # the pid is only for the message; the lock itself is held
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None
