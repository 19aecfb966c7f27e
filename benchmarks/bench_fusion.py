"""Fused total mass against each method alone, on trips that carry both the suspension
accelerometers and the powertrain signals.

    python benchmarks/bench_fusion.py

Six 12-minute trips (cached in benchmarks/.cache/fusion): the Altima at total masses from
about 1300 to 1760 kg (payload behind the c.g.), mixed rough asphalt, dirt road and gravel at
30-70 km/h, grades to 5 %, stops and turns, a +3 % torque gain error; through the bus, a BLF
file and ``vehest estimate`` with ``configs/default.yaml`` (PC-ML, RLS, EKF, the physical
longitudinal model, terrain).  Per method: mean and rms error of the total mass, its 95 %
interval's half-width and coverage; how often the consistency test flagged the pair.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "fusion"
PAYLOADS = (0.0, 80.0, 160.0, 240.0, 300.0, 150.0)


def scenario(payload: float, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    terr = ["rough_asphalt", "dirt_road", "gravel", "rough_asphalt", "dirt_road", "gravel"]
    route = [{"terrain": str(t), "length_m": float(rng.uniform(900, 1300)), "speed_kmh": float(rng.choice([30, 40, 50, 70]))}
             for t in rng.permutation(terr)]
    length = sum(r["length_m"] for r in route)
    grade = [[0.0, 0.0]] + [[float(x), float(rng.uniform(-5, 5))] for x in np.sort(rng.uniform(300, length - 300, 8))]
    stops = [{"at_m": float(x), "duration_s": 10.0} for x in np.sort(rng.uniform(500, length - 500, 2))]
    turns = [{"at_m": float(x), "length_m": 60.0, "radius_m": 50.0} for x in np.sort(rng.uniform(200, length - 200, 3))]
    return {"name": "fusion", "vehicle": {"preset": "altima", "payload_kg": payload, "payload_x_m": -0.5},
            "route": route, "grade": grade, "stops": stops, "turns": turns,
            "sensors": {"torque_gain_error": 0.03, "can_delay_ms": [50, 50]}, "physics_hz": 1000, "seed": seed}


def _build(i: int) -> Path:
    import yaml

    from vehest_cli.sim.scenario import run_scenario

    d = CACHE / f"trip_{i}"
    if (d / "fusion.blf").exists():
        return d
    d.mkdir(parents=True, exist_ok=True)
    (d / "s.yaml").write_text(yaml.safe_dump(scenario(PAYLOADS[i], 40 + i)))
    run_scenario(d / "s.yaml", d)
    return d


def main() -> None:
    from concurrent.futures import ProcessPoolExecutor

    from vehest_cli.config import load_config
    from vehest_cli.jobs.estimate import estimate_trip

    with ProcessPoolExecutor(2) as ex:
        dirs = list(ex.map(_build, range(len(PAYLOADS))))
    cfg = load_config(REPO / "configs" / "default.yaml")
    rows = {"suspension": [], "longitudinal": [], "fused": []}
    flagged = 0
    for d in dirs:
        summ, _ = estimate_trip(d / "fusion.blf", cfg, [], d / "out")
        truth = json.loads((d / "truth.json").read_text())["masses"]["total_kg"]
        m = summ["mass"]
        for x in m["methods"]:
            rows[x["method"]].append((x["total_kg"] - truth, x["std_kg"]))
        if m["total_kg"] is not None:
            rows["fused"].append((m["total_kg"] - truth, m["std_kg"]))
        flagged += "methods_disagree" in m["flags"]
    print(f"{len(dirs)} trips, total mass {1460 + min(PAYLOADS):.0f}-{1460 + max(PAYLOADS):.0f} kg; "
          f"consistency test flagged {flagged}\n")
    print("| method | trips | mean error kg | rms error kg | mean 95 % half-width kg | coverage |")
    print("|---|---:|---:|---:|---:|---:|")
    for k, v in rows.items():
        if not v:
            continue
        e, s = np.array(v).T
        print(f"| {k} | {len(v)} | {e.mean():+.0f} | {np.sqrt(np.mean(e ** 2)):.0f} | {np.mean(1.96 * s):.0f} | "
              f"{100 * np.mean(np.abs(e) <= 1.96 * s):.0f} % |")


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
