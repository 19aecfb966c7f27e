"""Simulated heavy-truck trips on J1939 for ``bench_truck_accuracy.py``, made once and cached in
benchmarks/.cache/truck (``python benchmarks/truck_trips.py [N]`` builds them).

Each trip: ``sim.truck.TruckTrip.random(seed, truck_seed=TRUCK)`` (one truck; 20-60 minutes of motorway, rural and urban
driving, grades to 6 %, gross 15-44 t, a payload change at a stop on a third of them, wind,
air density, tyre radius and torque-map bias of the day), driven by ``sim.truck`` and put
on a J1939 bus by ``sim.j1939_bus`` (candump), then read by vehest like any log:
``ingest_log(log, configs/j1939-truck.yaml)``.  The trip table and the truth are cached.
"""

from __future__ import annotations

import json
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "truck"
CONFIG = REPO / "configs" / "j1939-truck.yaml"
N_TRIPS = 30
SEED0 = 7000  # test trips: seeds 7000..; calibration trips of the same truck: 9000..
N_CAL = 6
CAL_SEED0 = 9000
TRUCK = 1  # one truck: its torque-map bias and tyre radius are the same on every trip


def build(seed: int) -> str:
    """One trip into the cache (skipped when there); its name.  Calibration trips (seeds from
    ``CAL_SEED0``) keep their payload: a calibration needs trips of known mass."""
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.io.tripfile import write_trip
    from vehest_cli.sim.j1939_bus import truck_frames, write_candump_fast
    from vehest_cli.sim.truck import TruckTrip, simulate_truck

    name = f"truck_{seed}"
    if (CACHE / f"{name}.parquet").exists() and (CACHE / f"{name}.truth.json").exists():
        return name
    CACHE.mkdir(parents=True, exist_ok=True)
    trip = TruckTrip.random(seed, truck_seed=TRUCK, change_payload=False if seed >= CAL_SEED0 else None)
    run = simulate_truck(trip)
    frames = truck_frames(run, trip)
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / f"{name}.log"
        write_candump_fast(frames, log)
        table = ingest_log(log, load_config(CONFIG))
    write_trip(table, CACHE / f"{name}.parquet")
    # the true mass at the grid's times (fuel burn and payload changes included)
    import numpy as np

    t_grid = table.columns["t"]
    mass = np.interp(t_grid, run.t, run.mass)
    truth = dict(frames.truth, gross_kg_mean=float(run.mass.mean()),
                 mass_grid_kg=[float(m) for m in mass[:: max(1, int(table.rate_hz))]])
    (CACHE / f"{name}.truth.json").write_text(json.dumps(truth))
    return name


def build_all(n: int = N_TRIPS, seed0: int = SEED0, workers: int = 2, n_cal: int = 0) -> list[str]:
    seeds = list(range(seed0, seed0 + n)) + list(range(CAL_SEED0, CAL_SEED0 + n_cal))
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(build, seeds))


def load(name: str):
    from vehest_cli.io.tripfile import read_trip

    return read_trip(CACHE / f"{name}.parquet"), json.loads((CACHE / f"{name}.truth.json").read_text())


if __name__ == "__main__":
    print(build_all(int(sys.argv[1]) if len(sys.argv) > 1 else N_TRIPS, n_cal=N_CAL))
