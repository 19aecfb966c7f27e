"""Simulated labelled trips for the terrain benchmark, made once and cached in
benchmarks/.cache/terrain (``python benchmarks/terrain_trips.py`` builds them).

Each trip drives the five trained terrain types (and grass, never trained on) at one speed,
in a random order, 120-200 m per patch, with a pothole and a rail crossing on the way.
Training set: speeds 3, 8, 16, 25 m/s at 1296 kg (sprung), seeds 1xx; test set: speeds 5,
12, 20, 30 m/s at 1150 and 1600 kg, seeds 2xx (other roads).  Every trip goes through the
CAN bus into a BLF file and ``labels.csv`` like a user's labelled folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "terrain"
TRAINED = ("smooth_asphalt", "rough_asphalt", "gravel", "brick", "dirt_road")
UNTRAINED = "grass"
TRAIN = [(v, 1296.0, 100 + i) for i, v in enumerate((3.0, 8.0, 16.0, 25.0))]
SPEED_TRIP = (15.0, 1296.0, 300)  # 20 minutes for the classification speed
TEST = [(v, m, 200 + 10 * i + j) for i, v in enumerate((5.0, 12.0, 20.0, 30.0)) for j, m in enumerate((1150.0, 1600.0))]


def scenario(speed: float, mass: float, seed: int, repeat: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    order = [t for _ in range(repeat) for t in rng.permutation(list(TRAINED) + [UNTRAINED])]
    scale = 0.6 if speed < 4 else 1.0  # the slowest trips: shorter patches (time)
    route = [{"terrain": str(t), "length_m": float(rng.uniform(120, 200) * scale), "speed_kmh": speed * 3.6}
             for t in order]
    length = sum(s["length_m"] for s in route)
    events = [{"type": "pothole", "at_m": float(rng.uniform(0.2, 0.4) * length)},
              {"type": "rail_crossing", "at_m": float(rng.uniform(0.6, 0.8) * length)}]
    return {"name": f"v{speed:g}_m{mass:.0f}_s{seed}", "vehicle": {"preset": "altima", "sprung_mass_kg": mass},
            "route": route, "events": events, "messages": ["SUSP_ACCEL", "VEHICLE_CCVS", "WHEEL_SPEEDS", "IMU_DATA"],
            "physics_hz": 1000, "seed": seed}


def _build(args) -> str:
    import yaml

    from vehest_cli.sim.scenario import run_scenario

    kind, (speed, mass, seed) = args
    d = CACHE / kind
    repeat = 18 if kind == "speed" else 1
    name = scenario(speed, mass, seed, repeat)["name"]
    if (d / f"{name}.blf").exists():
        return name
    tmp = CACHE / "build" / name
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / "s.yaml").write_text(yaml.safe_dump(scenario(speed, mass, seed, repeat)))
    files = run_scenario(tmp / "s.yaml", tmp)
    d.mkdir(parents=True, exist_ok=True)
    for f in files:
        f.replace(d / (f.name if f.suffix == ".blf" else f"{name}.truth.json"))
    return name


def build_all(jobs: int = 2) -> None:
    import csv
    import json
    from concurrent.futures import ProcessPoolExecutor

    todo = [("train", s) for s in TRAIN] + [("test", s) for s in TEST] + [("speed", SPEED_TRIP)]
    with ProcessPoolExecutor(jobs) as ex:
        for name in ex.map(_build, todo):
            print(f"  {name}", flush=True)
    for kind in ("train", "test", "speed"):  # labels.csv from the truths
        d = CACHE / kind
        rows = []
        for truth in sorted(d.glob("*.truth.json")):
            tr = json.loads(truth.read_text())
            for seg in tr["terrain_segments"]:
                rows.append((truth.name.replace(".truth.json", ".blf"), round(seg["t_start_front"], 3),
                             round(seg["t_end_front"], 3), seg["label"]))
        with open(d / "labels.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["file", "t_start", "t_end", "label"])
            w.writerows(rows)


if __name__ == "__main__":
    build_all()
