"""Randomised full-car trips for ``bench_sprung_random.py`` (issue 17), made once and cached in
benchmarks/.cache/sprung_random.

Each trip draws its own vehicle from a preset family instead of reusing one parameter set:
the Altima or the light truck, with every suspension value off its nominal (spring rates and
dampers +-20 %, tyre and unsprung masses +-20 %, the springs' cubic stiffening 0.5-1.5x) and a
load the preset never had (sprung mass 0.85-1.30x nominal) on springs whose rate grows with the
load (exponent 0-0.5, rated at the nominal corner loads).  Terrain, speed, accelerometer noise
and bias are drawn too.  Then the whole way a real log goes: the full car, the CAN bus, a BLF,
``vehest ingest``.

What the estimator is told (``spec``): the datasheet, i.e. the drawn spring rates with a
tolerance error (sd 3 %) and that tolerance (``spring_rate_sd: 0.03``; before 2026-12-18 the
config kept the 5 % default, which made every interval wider than this world's errors), the
rated loads and the exponent; the geometry; the preset's prior.  It is never told the dampers,
tyres, unsprung masses or the cubic stiffening.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "sprung_random"
N_TRIPS = 36
N_TUNE = 12  # seeds 0..11 measure the interval floors; 12.. are scored (held out)
TERRAINS = ("rough_asphalt", "dirt_road", "gravel", "brick", "grass")
RATE_TOLERANCE = 0.03  # the datasheet rates' 1-sigma error, drawn and stated


def draw(seed: int) -> dict:
    """The trip's scenario (the simulator's truth) and the spec a user would write."""
    from vehest_cli.sim.fullcar import static_loads
    from vehest_cli.sim.vehicle import preset

    rng = np.random.default_rng(1000 + seed)
    name = "light_truck" if rng.random() < 1 / 3 else "altima"
    base = preset(name)
    wf0, _, wr0, _ = static_loads(base)

    def u(lo=0.8, hi=1.2):
        return float(rng.uniform(lo, hi))

    kf, kr = base.spring_front_npm * u(), base.spring_rear_npm * u()
    exponent = float(rng.uniform(0.0, 0.5))
    over = {"spring_front_npm": kf, "spring_rear_npm": kr, "spring_load_exponent": exponent,
            "spring_rated_load_front_n": wf0, "spring_rated_load_rear_n": wr0,
            "spring_progression": base.spring_progression * u(0.5, 1.5),
            "tyre_stiffness_npm": base.tyre_stiffness_npm * u(),
            "unsprung_front_kg": base.unsprung_front_kg * u(), "unsprung_rear_kg": base.unsprung_rear_kg * u()}
    for k in ("damper_front_comp", "damper_front_reb", "damper_rear_comp", "damper_rear_reb"):
        over[k] = getattr(base, k) * u()
    mass = base.sprung_mass_kg * u(0.85, 1.30)
    terrain = TERRAINS[int(rng.integers(len(TERRAINS)))]
    speed = float(rng.uniform(30, 55))
    scenario = {"name": f"r{seed}", "vehicle": {"preset": name, "sprung_mass_kg": mass, "overrides": over},
                "route": [{"terrain": terrain, "length_m": float(speed / 3.6 * 120), "speed_kmh": speed}],
                "physics_hz": 1000, "seed": 5000 + seed,
                "sensors": {"accel_noise": float(rng.uniform(0.02, 0.08)), "accel_bias": float(rng.uniform(0.05, 0.15)),
                            "can_delay_ms": [20, 10]}}
    tol = rng.normal(0.0, RATE_TOLERANCE, 2)
    spec = {"preset": name, "spring_front_npm": kf * (1 + tol[0]), "spring_rear_npm": kr * (1 + tol[1]),
            "spring_rated_load_front_n": wf0, "spring_rated_load_rear_n": wr0, "spring_load_exponent": exponent,
            "spring_rate_sd": RATE_TOLERANCE}
    # the dampers' datasheet (drawn after everything above, which stays as it was): each axle's
    # low-speed slope, the mean of compression and rebound, with a 5 % tolerance error
    c_tol = rng.normal(0.0, 0.05, 2)
    c_front = 0.5 * (over["damper_front_comp"] + over["damper_front_reb"]) * (1 + c_tol[0])
    c_rear = 0.5 * (over["damper_rear_comp"] + over["damper_rear_reb"]) * (1 + c_tol[1])
    spec["damping_front_share"] = c_front / (c_front + c_rear)
    return {"scenario": scenario, "spec": spec, "preset": name, "terrain": terrain, "speed_kmh": speed,
            "exponent": exponent}


def trip(seed: int):
    """(TripTable, truth, draw) of one cached trip."""
    import yaml

    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.io.tripfile import read_trip, write_trip
    from vehest_cli.sim.scenario import run_scenario

    d = CACHE / f"r{seed}"
    table = d / "trip.parquet"
    drawn = draw(seed)
    if not table.exists():
        d.mkdir(parents=True, exist_ok=True)
        (d / "scenario.yaml").write_text(yaml.safe_dump(drawn["scenario"]))
        files = run_scenario(d / "scenario.yaml", d)
        write_trip(ingest_log(files[0], load_config(REPO / "configs" / "default.yaml")), table)
        for f in files:
            if f.suffix == ".blf":
                f.unlink()  # the table is what the benchmark reads
    truth = json.loads(next(p for p in d.glob("*.json") if "truth" in p.name).read_text())
    return read_trip(table), truth, drawn


def run_all(run_trip) -> tuple[list[dict], float, object]:
    """The benchmarks' common ``main`` opening: ``--trips`` (default all) and ``--workers`` (2)
    from the command line, ``run_trip(seed)`` (a list of rows) over the seeds on a process pool;
    ``(rows, seconds, arguments)``."""
    import argparse
    import time
    from concurrent.futures import ProcessPoolExecutor

    ap = argparse.ArgumentParser()
    ap.add_argument("--trips", type=int, default=N_TRIPS)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as pool:
        rows = [r for part in pool.map(run_trip, range(a.trips)) for r in part]
    return rows, time.perf_counter() - t0, a
