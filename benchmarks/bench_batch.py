"""Batch throughput: 1 and 2 local workers and a 2-worker Dask LocalCluster on the same trips,
and a rerun over the unchanged set, in one run.

    python benchmarks/bench_batch.py

Trips: the six 12-minute simulated trips of ``bench_fusion.py`` (suspension accelerometers and
powertrain; cached in benchmarks/.cache/fusion), each as two vehicles' logs (12 trips), through
``vehest batch -c configs/default.yaml`` (every estimator, terrain included) as a user runs it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WORK = REPO / "benchmarks" / ".cache" / "batch"


def main() -> None:
    sys.path.insert(0, str(REPO))
    from benchmarks.bench_fusion import PAYLOADS, _build

    dirs = [_build(i) for i in range(len(PAYLOADS))]
    fleet = WORK / "fleet"
    shutil.rmtree(WORK, ignore_errors=True)
    for v in ("VAN01", "VAN02"):
        (fleet / v).mkdir(parents=True)
        for d in dirs:
            shutil.copy(d / "fusion.blf", fleet / v / f"{d.name}.blf")
    n = len(dirs) * 2

    def run(out: str, *extra) -> float:
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "vehest_cli.cli", "-q", "batch", str(fleet), "-c",
                            str(REPO / "configs" / "default.yaml"), "-o", str(WORK / out), "--json", *extra],
                           capture_output=True, text=True)
        dt = time.perf_counter() - t0
        rep = json.loads(r.stdout)
        assert not rep["failed"], rep["failed"]
        return dt

    rows = [("local pool, 1 worker", run("j1", "-j", "1")), ("local pool, 2 workers", run("j2", "-j", "2")),
            ("Dask LocalCluster, 2 workers", run("dask", "-j", "2", "--dask", "local")),
            ("rerun, nothing changed (1 worker)", run("j1", "-j", "1"))]
    base = rows[0][1]
    print(f"{n} trips of 12 minutes (simulated, every estimator and terrain)\n")
    print("| run | wall s | trips/min | vs 1 worker |")
    print("|---|---:|---:|---:|")
    for name, dt in rows:
        print(f"| {name} | {dt:.1f} | {60 * n / dt:.1f} | {base / dt:.2f}x |")
    print(f"\n2 workers / 1 worker: {rows[0][1] / rows[1][1]:.2f}x; Dask / local pool (2 workers): "
          f"{rows[2][1] / rows[1][1]:.2f}x the time; rerun {rows[0][1] / rows[3][1]:.0f}x faster than the first run")


if __name__ == "__main__":
    main()
