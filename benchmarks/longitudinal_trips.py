"""Simulated fleet trips for the longitudinal-mass benchmark, made once and cached in
benchmarks/.cache/longitudinal (``python benchmarks/longitudinal_trips.py`` builds them).

The vehicle: the simulator's Altima lightened to 1300 kg total (Randon et al.'s car) with a
payload of 90-375 kg at a random position; per trip a random route of 6-9 segments (30-110
km/h, smooth and rough asphalt, about 20 km), grades up to +-6 %, 3-6 stops, 5-9 turns; on the
bus: a +4 % torque gain error (the vehicle's, the same on every trip), wheel-speed scale
errors of up to 1 %, CAN delays of 50 +- 50 ms on the powertrain messages.  Calibration
trips (known payloads 90, 155, 200, 255, 325, 375 kg) and test trips (payloads drawn
uniformly) use different routes and seeds.  No suspension accelerometers (a fleet car).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "longitudinal"
BASE_TOTAL_KG = 1300.0
UNSPRUNG_KG = 164.0  # the Altima's four corners
CAL_PAYLOADS = (90.0, 155.0, 200.0, 255.0, 325.0, 375.0)
N_TEST = 30
MESSAGES = ["IMU_DATA", "IMU_RATES", "WHEEL_SPEEDS", "ENGINE_EEC1", "VEHICLE_CCVS", "TRANSMISSION", "STEERING",
            "BRAKE", "WHEEL_TORQUE"]


def scenario(payload: float, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 10))
    route = [{"terrain": str(rng.choice(["smooth_asphalt", "rough_asphalt"])),
              "length_m": float(rng.uniform(1500, 3500)), "speed_kmh": float(rng.choice([30, 50, 70, 90, 110]))}
             for _ in range(n)]
    length = sum(s["length_m"] for s in route)
    xs = np.sort(rng.uniform(200, length - 200, int(length // 600)))
    grade = [[0.0, 0.0]] + [[float(x), float(rng.uniform(-6, 6))] for x in xs]
    stops = [{"at_m": float(x), "duration_s": float(rng.uniform(5, 30))}
             for x in np.sort(rng.uniform(300, length - 300, int(rng.integers(3, 7))))]
    turns = [{"at_m": float(x), "length_m": float(rng.uniform(30, 150)), "radius_m": float(rng.uniform(20, 300)),
              "direction": str(rng.choice(["left", "right"]))}
             for x in np.sort(rng.uniform(100, length - 200, int(rng.integers(5, 10))))]
    return {"name": "trip", "route": route, "grade": grade, "stops": stops, "turns": turns,
            "vehicle": {"preset": "altima", "sprung_mass_kg": BASE_TOTAL_KG - UNSPRUNG_KG, "payload_kg": payload,
                        "payload_x_m": float(rng.uniform(-0.8, 0.4))},
            "sensors": {"torque_gain_error": 0.04, "wheel_speed_scale_error": 0.01, "can_delay_ms": [50, 50]},
            "messages": MESSAGES, "physics_hz": 200, "seed": seed}


def trip_specs() -> list[tuple[str, float, int]]:
    specs = [(f"cal_{i:02d}", p, 100 + i) for i, p in enumerate(CAL_PAYLOADS)]
    payloads = np.random.default_rng(7).uniform(90, 375, N_TEST)
    specs += [(f"test_{i:02d}", float(p), 500 + i) for i, p in enumerate(payloads)]
    return specs


def _build(spec: tuple[str, float, int]) -> str:
    import yaml

    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.io.tripfile import write_trip
    from vehest_cli.sim.scenario import run_scenario

    name, payload, seed = spec
    d = CACHE / name
    if (d / "trip.parquet").exists():
        return name
    d.mkdir(parents=True, exist_ok=True)
    (d / "scenario.yaml").write_text(yaml.safe_dump(scenario(payload, seed)))
    files = run_scenario(d / "scenario.yaml", d)
    write_trip(ingest_log(files[0], load_config(REPO / "configs" / "default.yaml")), d / "trip.parquet")
    files[0].unlink()  # the table is what the benchmark reads; the BLF is re-made on demand
    return name


def build_all(jobs: int = 2) -> list[str]:
    from concurrent.futures import ProcessPoolExecutor

    specs = trip_specs()
    todo = [s for s in specs if not (CACHE / s[0] / "trip.parquet").exists()]
    if todo:
        with ProcessPoolExecutor(jobs) as ex:
            for name in ex.map(_build, todo):
                print(f"  simulated {name}", flush=True)
    return [s[0] for s in specs]


def load(name: str):
    from vehest_cli.io.tripfile import read_trip

    d = CACHE / name
    return read_trip(d / "trip.parquet"), json.loads((d / "truth.json").read_text())


if __name__ == "__main__":
    build_all()
