"""One process's own wall time and peak RSS, measured through a small launcher.

``os.wait4`` on a child started straight from the benchmark reports a maximum RSS that
includes the *benchmark's* memory at the fork (Linux keeps the high-water mark across exec:
a 500 MB parent makes ``python -c pass`` report 513 MB).  A benchmark that built its inputs
in-process therefore inflated every figure it measured after.  Here a small Python launcher
(about 10 MB) forks the command, so its peak is the command's own.
"""

from __future__ import annotations

import json
import subprocess
import sys

LAUNCH = r"""
import json, os, sys, time
t = time.perf_counter()
pid = os.fork()
if pid == 0:
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.execvp(sys.argv[1], sys.argv[1:])
_, status, usage = os.wait4(pid, 0)
print(json.dumps({"rc": os.waitstatus_to_exitcode(status), "s": time.perf_counter() - t,
                  "peak_mb": usage.ru_maxrss / 1024.0}))
"""


def measure_process(cmd: list[str], timeout_s: float | None = None) -> dict:
    """``{"rc", "s", "peak_mb", "err"}`` of ``cmd`` (its stdout discarded, the last line of its
    stderr kept); a run over ``timeout_s`` is killed and reported as rc ``"timeout"``."""
    try:
        p = subprocess.run([sys.executable, "-c", LAUNCH, *cmd], capture_output=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"rc": "timeout", "s": timeout_s, "peak_mb": float("nan"), "err": f"over {timeout_s} s"}
    out = json.loads(p.stdout.decode().strip().splitlines()[-1])
    err = p.stderr.decode(errors="replace").strip().splitlines()
    out["err"] = err[-1] if err else ""
    return out
