"""Simulated trips for the sprung-mass benchmarks, made once and cached in benchmarks/.cache.

Each trip goes the whole way a real log does: the simulator's full car (nonlinear dampers,
progressive springs, anti-roll bars, tyres, pitch and roll), the CAN bus (quantization,
jitter, delays), a BLF file, ``vehest ingest`` with ``configs/default.yaml``.
"""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "sprung"

TERRAINS = {
    "smooth": [{"terrain": "smooth_asphalt", "length_m": 4000, "speed_kmh": 60}],
    "dirt_gravel": [{"terrain": "dirt_road", "length_m": 1500, "speed_kmh": 35},
                    {"terrain": "gravel", "length_m": 1500, "speed_kmh": 40}],
    "rough": [{"terrain": "rough_asphalt", "length_m": 3500, "speed_kmh": 50}],
}
MASSES = (1150.0, 1296.0, 1600.0)


def _scenario(route, mass: float, seed: int, events=()) -> str:
    import yaml

    return yaml.safe_dump({"name": "trip", "vehicle": {"preset": "altima", "sprung_mass_kg": mass},
                           "route": route, "events": list(events), "physics_hz": 1000, "seed": seed,
                           "sensors": {"accel_noise": 0.05, "accel_bias": 0.1, "can_delay_ms": [20, 10]}})


def trip(name: str, route, mass: float, seed: int, events=()):
    """(TripTable, truth) of one cached trip."""
    import json

    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.io.tripfile import read_trip, write_trip
    from vehest_cli.sim.scenario import run_scenario

    d = CACHE / f"{name}_{mass:.0f}"
    table = d / "trip.parquet"
    if not table.exists():
        d.mkdir(parents=True, exist_ok=True)
        (d / "scenario.yaml").write_text(_scenario(route, mass, seed, events))
        files = run_scenario(d / "scenario.yaml", d)
        write_trip(ingest_log(files[0], load_config(REPO / "configs" / "default.yaml")), table)
    return read_trip(table), json.loads((d / "truth.json").read_text())


def accuracy_trips():
    for i, (terrain, route) in enumerate(TERRAINS.items()):
        for j, mass in enumerate(MASSES):
            yield terrain, mass, *trip(terrain, route, mass, seed=10 * i + j)


def pitch_trip():
    """Speed bumps 30 cm high and 3 m long every 60 m at 20 km/h: about 8 deg of pitch."""
    route = [{"terrain": "smooth_asphalt", "length_m": 1500, "speed_kmh": 20}]
    events = [{"type": "bump", "at_m": float(x), "height_m": 0.30, "length_m": 3.0} for x in range(60, 1450, 60)]
    return trip("pitch_bumps", route, 1296.0, seed=77, events=events)


def pitch_mild_trip():
    """Long bumps (30 cm high, 8 m long) every 150 m at 15 km/h: pitch without wheel lift-off."""
    route = [{"terrain": "smooth_asphalt", "length_m": 1500, "speed_kmh": 15}]
    events = [{"type": "bump", "at_m": float(x), "height_m": 0.30, "length_m": 8.0} for x in range(150, 1450, 150)]
    return trip("pitch_mild", route, 1296.0, seed=78, events=events)
