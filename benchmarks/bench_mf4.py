"""MF4 bus-log reading speed: vehest's reader against asammdf's own channel reads of the same
file, in the same run (the target: within 1.5x of asammdf per million frames).

The file is the real CANedge J1939 truck log of ``../shared/realdata/css-electronics``
(84,730 frames in 300 s) concatenated with itself by asammdf (``MDF.concatenate``) to about
``--frames``.  The baseline reads what a FrameBatch needs, per CAN_DataFrame group, with
asammdf's ``MDF.get(name, group, index)``: ID, IDE, DataLength, DataBytes, BusChannel, EDL.
vehest's figure adds building the columns and merging the groups in time order.  Median of
``--runs`` in-process reads, each opening the file anew.

    python benchmarks/bench_mf4.py [--frames 1000000] [--runs 3]
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import time
from pathlib import Path

CACHE = Path(__file__).resolve().parent / ".cache"
TRUCK = (Path(__file__).resolve().parents[2] / "shared" / "realdata" / "css-electronics" / "LOG" / "94C49784"
         / "00000005" / "00000017-6099D010.MF4")
FIELDS = ("ID", "IDE", "DataLength", "DataBytes", "BusChannel", "EDL")


def make(frames: int) -> Path:
    from asammdf import MDF

    copies = max(1, round(frames / 84_730))
    out = CACHE / f"truck_x{copies}.mf4"
    if not out.exists():
        CACHE.mkdir(parents=True, exist_ok=True)
        MDF.concatenate([str(TRUCK)] * copies).save(str(out), overwrite=True)
    return out


def asammdf_read(path: Path) -> int:
    from asammdf import MDF

    mdf = MDF(str(path))
    n = 0
    for gi, g in enumerate(mdf.groups):
        idx = {c.name: i for i, c in enumerate(g.channels)}
        if not g.channel_group.cycles_nr or "CAN_DataFrame.ID" not in idx:
            continue
        for f in FIELDS:
            name = f"CAN_DataFrame.{f}"
            if name in idx:
                s = mdf.get(name, group=gi, index=idx[name])
        n += len(s.samples)
    mdf.close()
    return n


def vehest_read(path: Path) -> int:
    from vehest_cli.io.frames import FrameBatch
    from vehest_cli.io.mf4 import Mf4Reader

    return len(FrameBatch.concat(list(Mf4Reader(path))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    if not TRUCK.is_file():
        raise SystemExit(f"needs {TRUCK}")
    logging.getLogger("asammdf").setLevel(logging.CRITICAL)
    import asammdf

    path = make(a.frames)
    print(f"machine: {os.cpu_count()} cores; python {sys.version.split()[0]}; asammdf {asammdf.__version__}; "
          f"{path.name} {path.stat().st_size / 2**20:.0f} MB")
    res = {}
    for name, fn in (("asammdf channel reads", asammdf_read), ("vehest Mf4Reader (FrameBatch)", vehest_read)):
        fn(path)  # warm the page cache and the imports
        times = []
        for _ in range(a.runs):
            t = time.perf_counter()
            n = fn(path)
            times.append(time.perf_counter() - t)
        res[name] = (statistics.median(times), n)
    base = res["asammdf channel reads"][0]
    print("\n| reader | frames | s | s / M frames | vs asammdf |")
    print("|---|---:|---:|---:|---:|")
    for name, (s, n) in res.items():
        print(f"| {name} | {n:,} | {s:.3f} | {s / n * 1e6:.3f} | {s / base:.2f}x |")


if __name__ == "__main__":
    main()
