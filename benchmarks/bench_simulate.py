"""Simulator speed: ten minutes of driving with physics at 1 kHz, stage by stage.

Target (issue 3): under 30 s on this machine.  Baseline in the same run: scipy's
``signal.dlsim`` stepping the *linearised* 7-DOF car (14 states, the same 1 kHz inputs) -
a library doing the plainest version of the same integration.

    python benchmarks/bench_simulate.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def scenario_text(minutes: float) -> str:
    # about 11.5 m/s on average with stops: the route length for the requested duration
    length = minutes * 60 * 11.0
    seg = length / 5
    return f"""
name: bench
vehicle: {{preset: altima}}
route:
  - {{terrain: smooth_asphalt, length_m: {seg:.0f}, speed_kmh: 60}}
  - {{terrain: rough_asphalt, length_m: {seg:.0f}, speed_kmh: 45}}
  - {{terrain: dirt_road, length_m: {seg:.0f}, speed_kmh: 35}}
  - {{terrain: gravel, length_m: {seg:.0f}, speed_kmh: 40}}
  - {{terrain: brick, length_m: {seg:.0f}, speed_kmh: 30}}
events: [{{type: pothole, at_m: 500}}, {{type: speed_bump, at_m: 1500}}]
stops: [{{at_m: {length / 2:.0f}, duration_s: 10}}]
grade: [[0, 0], [{length / 3:.0f}, 4], [{2 * length / 3:.0f}, -3], [{length:.0f}, 0]]
turns: [{{at_m: 800, length_m: 60, radius_m: 80}}]
physics_hz: 1000
seed: 1
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    a = ap.parse_args()
    import vehest_cli.sim.fullcar as fullcar
    import vehest_cli.sim.scenario as sc
    from vehest_cli.sim.writers import write_blf

    stage: dict[str, float] = {}
    orig_ride = fullcar.simulate_ride

    def timed_ride(*args, **kw):
        t = time.perf_counter()
        out = orig_ride(*args, **kw)
        stage["full-car ride (7-DOF, nonlinear)"] = time.perf_counter() - t
        return out

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(scenario_text(a.minutes))
        trip = sc.load_scenario(path)[0]
        fullcar.simulate_ride = timed_ride
        t0 = time.perf_counter()
        frames, truth, sig = sc.simulate_trip(trip, 1)
        total_sim = time.perf_counter() - t0
        fullcar.simulate_ride = orig_ride
        t1 = time.perf_counter()
        write_blf(frames, Path(tmp) / "bench.blf")
        t_write = time.perf_counter() - t1
    duration = truth["duration_s"]
    n = sig["t"].size

    # baseline: scipy dlsim on the linearised car over the same samples
    from scipy import signal

    v = sc._vehicle(trip.vehicle)
    A, B = _linear_state_space(v)
    sysd = signal.cont2discrete((A, B, np.eye(14), np.zeros((14, 4))), 1e-3)
    u = np.zeros((n, 4))
    t2 = time.perf_counter()
    signal.dlsim(sysd, u)
    t_base = time.perf_counter() - t2

    print(f"trip: {duration:.0f} s simulated, {truth['distance_m'] / 1000:.1f} km, {n:,} physics steps at 1 kHz, "
          f"{len(frames.data):,} CAN frames\n")
    print("| stage | s | x real time |")
    print("|---|---:|---:|")
    ride = stage["full-car ride (7-DOF, nonlinear)"]
    print(f"| full-car ride (7-DOF, nonlinear) | {ride:.2f} | {duration / ride:.0f}x |")
    print(f"| driver, powertrain, road, sensors, CAN encoding | {total_sim - ride:.2f} | {duration / (total_sim - ride):.0f}x |")
    print(f"| BLF writing (python-can BLFWriter) | {t_write:.2f} | {duration / t_write:.0f}x |")
    print(f"| **total** | **{total_sim + t_write:.2f}** | **{duration / (total_sim + t_write):.0f}x** |")
    print(f"| baseline: scipy dlsim, linearised car, same steps | {t_base:.2f} | {duration / t_base:.0f}x |")
    print(f"\nnonlinear ride / linear library baseline: {ride / t_base:.2f}; "
          f"target: 10 min in < 30 s -> {(total_sim + t_write) * 600 / duration:.1f} s per 10 min")


def _linear_state_space(v):
    """x = [q, q'], q = [z, theta, phi, zu1..4]: linear springs, tyres, ARB; mean dampers."""
    a, b, t = v.cg_to_front_m, v.cg_to_rear_m, v.track_m
    x = np.array([a, a, -b, -b])
    y = np.array([t / 2, -t / 2, t / 2, -t / 2])
    T = np.zeros((4, 7))
    T[:, 0], T[:, 1], T[:, 2] = 1, x, y
    T[:, 3:] = -np.eye(4)
    k = np.array([v.spring_front_npm] * 2 + [v.spring_rear_npm] * 2)
    c = np.array([(v.damper_front_comp + v.damper_front_reb) / 2] * 2 + [(v.damper_rear_comp + v.damper_rear_reb) / 2] * 2)
    K = T.T @ np.diag(k) @ T
    C = T.T @ np.diag(c) @ T
    K[3:, 3:] += np.eye(4) * v.tyre_stiffness_npm
    mu = [v.unsprung_front_kg] * 2 + [v.unsprung_rear_kg] * 2
    M = np.diag([v.sprung_mass_kg, v.sprung_mass_kg * v.pitch_gyration_m ** 2,
                 v.sprung_mass_kg * v.roll_gyration_m ** 2, *mu])
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((7, 7)), np.eye(7)], [-Mi @ K, -Mi @ C]])
    Bq = np.zeros((7, 4))
    Bq[3:, :] = np.eye(4) * v.tyre_stiffness_npm
    B = np.vstack([np.zeros((7, 4)), Mi @ Bq])
    return A, B


if __name__ == "__main__":
    main()
