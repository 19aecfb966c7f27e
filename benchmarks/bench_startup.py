"""Start-up: whole-process wall time of the quick commands, against the interpreter and the
imports they cannot avoid, in the same run.

    python benchmarks/bench_startup.py [--runs 7]

Each command runs ``--runs`` times (median); byte-code caching on (``PYTHONDONTWRITEBYTECODE``
removed from the children's environment: a user's installed package has its .pyc files) and
one warm-up run first.  The floors: ``python -c pass``, and importing what any command that
reads a log needs (numpy, click, rich, pydantic).  ``vehest info`` reads the 60 s demo BLF
(63,000 frames); ``--dbc`` decodes it with the demo DBC, the plan cache warm (a cron job's
every run after the first) and cold (``VEHEST_CACHE_DIR=``: cantools imported and the DBC
parsed).  ``ingest`` writes the demo drive's parquet table.  Targets (issue 18): ``vehest
--help`` under 0.2 s, ``vehest info`` on a small log under 0.4 s.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LOG = REPO / "sample_logs" / "demo_drive.blf"
DBC = REPO / "configs" / "vehest_demo.dbc"


def wall(cmd: list[str], runs: int, env: dict) -> float:
    subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)  # warm-up
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    a = ap.parse_args()
    py = sys.executable
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    cache = tempfile.mkdtemp(prefix="vehest-bench-cache-")
    warm = {**env, "VEHEST_CACHE_DIR": cache}
    cold = {**env, "VEHEST_CACHE_DIR": ""}
    out = Path(cache) / "t.parquet"
    vehest = [py, "-m", "vehest_cli"]
    rows = [
        ("python -c pass (floor)", [py, "-c", "pass"], env),
        ("import numpy, click, rich.console, pydantic (floor)",
         [py, "-c", "import numpy, click, rich.console, pydantic"], env),
        ("vehest --help", vehest + ["--help"], env),
        ("vehest info demo_drive.blf", vehest + ["info", str(LOG)], env),
        ("vehest info demo_drive.blf --dbc (plans cached)", vehest + ["info", str(LOG), "--dbc", str(DBC)], warm),
        ("vehest info demo_drive.blf --dbc (no cache: cantools)", vehest + ["info", str(LOG), "--dbc", str(DBC)], cold),
        ("vehest -q ingest demo_drive.blf --dbc (plans cached)",
         vehest + ["-q", "ingest", str(LOG), "--dbc", str(DBC), "-o", str(out)], warm),
        ("vehest -q ingest demo_drive.blf --dbc (no cache: cantools)",
         vehest + ["-q", "ingest", str(LOG), "--dbc", str(DBC), "-o", str(out)], cold),
    ]
    print(f"machine: {os.cpu_count()} cores; python {sys.version.split()[0]}; median of {a.runs} runs\n")
    print("| command | wall s | minus the interpreter s | vs imports floor |")
    print("|---|---:|---:|---:|")
    res = {}
    for label, cmd, e in rows:
        res[label] = wall(cmd, a.runs, e)
    base = res["python -c pass (floor)"]
    floor = res["import numpy, click, rich.console, pydantic (floor)"]
    for label, s in res.items():
        print(f"| {label} | {s:.3f} | {s - base:.3f} | {s / floor:.2f}x |")


if __name__ == "__main__":
    main()
