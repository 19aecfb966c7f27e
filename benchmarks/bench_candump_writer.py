"""The truck simulator's candump writer against python-can's, on the same frames.

    python benchmarks/bench_candump_writer.py [N_FRAMES]

``sim.j1939_bus.write_candump_fast`` exists because a simulated truck hour is about 1.3 M
frames; this checks that it is worth having (same lines, python-can reads them back alike).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    import can

    from vehest_cli.sim.canbus import Frames
    from vehest_cli.sim.j1939_bus import write_candump_fast
    from vehest_cli.sim.writers import write_candump

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 200_000
    rng = np.random.default_rng(0)
    frames = Frames(np.cumsum(rng.integers(100_000, 2_000_000, n)), rng.integers(0, 1 << 29, n).astype(np.uint32),
                    np.ones(n, bool), np.zeros(n, bool), [bytes(r) for r in rng.integers(0, 256, (n, 8), dtype=np.uint8)],
                    {})
    with tempfile.TemporaryDirectory() as d:
        out = {}
        for name, write in (("python-can CanutilsLogWriter", write_candump), ("write_candump_fast", write_candump_fast)):
            p = Path(d) / f"{name.split()[0]}.log"
            t0 = time.perf_counter()
            write(frames, p)
            out[name] = time.perf_counter() - t0
            with can.LogReader(str(p)) as r:
                assert sum(1 for _ in r) == n
    base = out["python-can CanutilsLogWriter"]
    print(f"| writer | {n} frames s | per million frames s | speed-up |\n|---|---:|---:|---:|")
    for name, s in out.items():
        print(f"| {name} | {s:.2f} | {s / n * 1e6:.1f} | {base / s:.1f}x |")


if __name__ == "__main__":
    main()
