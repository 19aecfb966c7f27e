"""candump and PCAN TRC reading speed, against python-can's readers in the same run.

The candump reader parses columnar (one regular-expression pass per 8 MB block, hex by a
lookup table over the block); the target is at least 3x python-can's ``CanutilsLogReader``
per million frames.  The TRC reader is python-can's ``TRCReader`` under a bounded text stream,
so about 1x is expected there.  Both files hold the demo bus's frames (``sim/demo_bus``,
classic and CAN FD; the TRC without FD, which python-can cannot write).  Each figure is the
median of ``--runs`` in-process reads to columnar frames / to a list of python-can messages.

    python benchmarks/bench_text_logs.py [--frames 1000000] [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

CACHE = Path(__file__).resolve().parent / ".cache"


def make(frames: int) -> tuple[Path, Path]:
    from vehest_cli.sim.demo_bus import demo_frames
    from vehest_cli.sim.writers import write_candump, write_trc

    log, trc = CACHE / f"demo_{frames}.log", CACHE / f"demo_{frames}.trc"
    if not (log.exists() and trc.exists()):
        CACHE.mkdir(parents=True, exist_ok=True)
        f = demo_frames(duration_s=frames / 1050, seed=3)
        write_candump(f, log)
        write_trc(f, trc)
    return log, trc


def timed(fn, runs: int) -> tuple[float, int]:
    out = []
    for _ in range(runs):
        t = time.perf_counter()
        n = fn()
        out.append(time.perf_counter() - t)
    return statistics.median(out), n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    import can

    from vehest_cli.io.candump import CandumpReader
    from vehest_cli.io.frames import FrameBatch
    from vehest_cli.io.trc import TrcReader

    log, trc = make(a.frames)
    print(f"machine: {os.cpu_count()} cores; python {sys.version.split()[0]}; python-can {can.__version__}")
    rows = []
    for name, path, ours, theirs in (
            ("candump", log, lambda: len(FrameBatch.concat(list(CandumpReader(log)))),
             lambda: len(list(can.CanutilsLogReader(str(log))))),
            ("PCAN TRC 2.1", trc, lambda: len(FrameBatch.concat(list(TrcReader(trc)))),
             lambda: len(list(can.TRCReader(str(trc)))))):
        s_ref, n_ref = timed(theirs, a.runs)
        s_us, n_us = timed(ours, a.runs)
        rows.append((name, path.stat().st_size / 2**20, n_ref, n_us, s_ref, s_us))
    print("\n| format | file MB | python-can messages | vehest frames | python-can s | vehest s | "
          "python-can s / M frames | vehest s / M frames | speed-up |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, mb, n_ref, n_us, s_ref, s_us in rows:
        print(f"| {name} | {mb:.0f} | {n_ref:,} | {n_us:,} | {s_ref:.2f} | {s_us:.2f} | {s_ref / n_ref * 1e6:.2f} | "
              f"{s_us / max(n_us, 1) * 1e6:.2f} | {s_ref / s_us:.1f}x |")


if __name__ == "__main__":
    main()
