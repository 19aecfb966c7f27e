"""One batch run per output folder at a time: an exclusive ``flock`` on ``OUT/.vehest-batch.lock``
(released by the kernel when the process dies, even by SIGKILL, so a stale lock cannot block
the next cron run).  The holder's pid and start time are written in the file for the message
the second run prints."""

from __future__ import annotations

import fcntl
import json
import os
import time
from pathlib import Path

from ..errors import VehestError


class BusyError(VehestError):
    """Another vehest batch holds the output folder."""

    exit_code = 4


class OutputLock:
    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / ".vehest-batch.lock"
        self.fh = None

    def __enter__(self) -> "OutputLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(self.path, "a+")
        try:
            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fh.seek(0)
            try:
                who = json.loads(self.fh.read() or "{}")
            except json.JSONDecodeError:
                who = {}
            self.fh.close()
            raise BusyError(f"{self.path.parent}: another vehest batch is writing here (pid {who.get('pid', '?')}, "
                            f"started {who.get('started', '?')}); this run did nothing. Wait for it, or use "
                            "another -o folder") from None
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(json.dumps({"pid": os.getpid(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}))
        self.fh.flush()
        return self

    def __exit__(self, *exc) -> None:
        if self.fh:
            fcntl.flock(self.fh.fileno(), fcntl.LOCK_UN)
            self.fh.close()
