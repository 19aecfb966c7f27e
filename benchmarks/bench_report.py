"""report.html on a one-hour trip: the interactive page's size and build time against the static
(matplotlib PNG) page built from the same output folder in the same run.

    python benchmarks/bench_report.py

The trip (cached in benchmarks/.cache/report_hour): one hour of the Altima over five terrains
repeated, with stops, grades, turns and impulses, simulated to a BLF and estimated once with
``configs/default.yaml`` (every estimator and terrain).  Then ``vehest report OUT`` and
``vehest report --static OUT`` as whole processes (median of 3 each): wall time, page size,
and what the interactive page's bytes are (BokehJS, the plot data, the rest).  Target: under
5 MB for the hour (issue 18).
"""

from __future__ import annotations

import json
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "report_hour"
TERRAINS = ("smooth_asphalt", "rough_asphalt", "dirt_road", "gravel", "brick")


def scenario(seconds: float = 3600.0) -> dict:
    import numpy as np

    rng = np.random.default_rng(7)
    route, t, x = [], 0.0, 0.0
    while t < seconds:
        terrain = TERRAINS[len(route) % len(TERRAINS)]
        v_kmh = float(rng.choice([30, 40, 50, 60]))
        length = float(rng.uniform(400, 900))
        route.append({"terrain": terrain, "length_m": length, "speed_kmh": v_kmh})
        t += length / (v_kmh / 3.6) + 6  # the speed changes between segments
        x += length
    stops = [{"at_m": float(s), "duration_s": 8.0} for s in np.linspace(2000, x - 2000, 6)]
    events = [{"type": e, "at_m": float(s)} for e, s in zip(["pothole", "speed_bump", "rail_crossing"] * 8,
                                                             np.linspace(800, x - 800, 24))]
    grade = [[0.0, 0.0]] + [[float(s), float(rng.uniform(-4, 4))] for s in np.linspace(1000, x - 1000, 30)]
    turns = [{"at_m": float(s), "length_m": 60.0, "radius_m": 80.0} for s in np.linspace(1500, x - 1500, 20)]
    return {"name": "hour", "vehicle": {"preset": "altima"}, "route": route, "events": events, "stops": stops,
            "grade": grade, "turns": turns, "physics_hz": 1000, "formats": ["blf"], "seed": 3}


def _vehest(*args) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "vehest_cli", "-q", *map(str, args)], check=True, cwd=REPO,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    from vehest_cli.api import simulate

    logs = sorted(CACHE.glob("*.blf"))
    if not logs:
        t0 = time.perf_counter()
        simulate(scenario(), CACHE)
        print(f"simulated the hour in {time.perf_counter() - t0:.0f} s")
        logs = sorted(CACHE.glob("*.blf"))
    out = CACHE / "out"
    if not (out / "summary.json").exists():
        t = _vehest("estimate", logs[0], "-c", REPO / "configs" / "default.yaml", "-o", out)
        print(f"estimated in {t:.0f} s")
    summ = json.loads((out / "summary.json").read_text())
    rows = []
    for label, extra in (("static (matplotlib PNG), baseline", ["--static"]), ("interactive (Bokeh, inlined)", [])):
        times = [_vehest("report", *extra, out) for _ in range(3)]
        text = (out / "report.html").read_text()
        rows.append((label, statistics.median(times), len(text.encode())))
        if not extra:
            from vehest_cli.report.interactive import bokeh_js

            bokeh = len(bokeh_js().encode())
            data = sum(len(m.encode()) for m in re.findall(r'<script type="application/json"[^>]*>(.*?)</script>',
                                                           text, flags=re.S))
            parts = (bokeh, data, len(text.encode()) - bokeh - data)
    print(f"trip: {summ['trip']['duration_s']:.0f} s, {summ['trip']['distance_m'] / 1000:.1f} km, "
          f"{(summ.get('terrain') or {}).get('segments', 0)} terrain segments, "
          f"{sum(1 for _ in open(out / 'traces.csv')) - 1} trace rows, "
          f"{sum(1 for _ in open(out / 'signals.csv')) - 1} signal bins")
    print()
    print("| page | build s (median of 3, whole process) | page MB | vs static build |")
    print("|---|---:|---:|---:|")
    base = rows[0][1]
    for label, t, size in rows:
        print(f"| {label} | {t:.2f} | {size / 1e6:.2f} | {t / base:.2f}x |")
    print()
    print(f"interactive page: BokehJS {parts[0] / 1e6:.2f} MB, plot data {parts[1] / 1e6:.2f} MB, "
          f"the rest {parts[2] / 1e6:.2f} MB; target under 5 MB: {'met' if rows[1][2] < 5e6 else 'NOT met'}")


if __name__ == "__main__":
    main()
