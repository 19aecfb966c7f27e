"""How much a progressive spring moves the pitch model's mass, by road and vehicle (issue 17).

    python benchmarks/bench_sprung_progression.py [--workers 2]

The simulator's full car (no bus: the estimators' inputs as the prefilter leaves them, like
``tests/test_springs.py``), each preset made linear (symmetric dampers at the mean of
compression and rebound, no anti-roll bar, linear springs), then with the preset's cubic
stiffening ``F = k s + k3 s^3`` (``k3 = spring_progression x k``) switched back on, on 2 minutes
of one terrain (the simulator's nominal family member) at one speed.  4th-order exact ML is
given the rates at the static load and the dampers' split, so on the linear car its model is
exact: what the stiffening adds is the stiffening's.  Beside the error: the suspension's rms
extension and the rate increase a least-squares linearisation of the cubic predicts,
``dk/k = progression E[s^4] / E[s^2]`` (``3 progression sigma^2`` for Gaussian travel), which
would read the mass low by about as much.

``--randomised``: the randomised trips' own vehicles instead (``sprung_random_trips.py``, five
dirt-road and three rough-asphalt trips, each vehicle as drawn: springs that follow the load and
stiffen, asymmetric dampers that blow off, anti-roll bars), on a member of that terrain's
family, no bus, exact ML told the true static rates and the dampers' split; then each
nonlinearity switched off alone, and all of them.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

CASES = [("altima", "rough_asphalt", 50.0), ("altima", "dirt_road", 40.0), ("altima", "gravel", 40.0),
         ("light_truck", "rough_asphalt", 50.0), ("light_truck", "dirt_road", 40.0), ("light_truck", "gravel", 40.0)]
SECONDS, FS_PHYS, FS = 120.0, 1000.0, 100.0


def ride_inputs(v, x: np.ndarray, left: np.ndarray, right: np.ndarray, speed_mps: float):
    """``(ride, wheel accelerations, body acceleration)``: the full car ``v`` over the two tracks
    (heights at ``x``) at ``speed_mps`` for ``SECONDS``, the accelerations as the prefilter leaves
    them (gravity off, the 5 Hz low-pass, decimated to ``FS``), no bus."""
    from vehest_cli.dsp.filters import lowpass
    from vehest_cli.sim.fullcar import simulate_ride
    from vehest_cli.sim.vehicle import G

    xs = speed_mps * np.arange(int(SECONDS * FS_PHYS)) / FS_PHYS
    road = np.column_stack([np.interp(xs + v.wheelbase_m, x, left), np.interp(xs + v.wheelbase_m, x, right),
                            np.interp(xs, x, left), np.interp(xs, x, right)])
    ride = simulate_ride(v, road, np.gradient(road, 1 / FS_PHYS, axis=0), FS_PHYS)
    step = int(FS_PHYS / FS)
    wheels = [lowpass(ride.accel_wheel[:, i] - G, FS_PHYS, 5.0)[::step] for i in range(4)]
    return ride, wheels, lowpass(ride.accel_body - G, FS_PHYS, 5.0)[::step]


def run_case(case: tuple[str, str, float]) -> list[dict]:
    from vehest_cli.estimators.exact_ml import ExactMlEstimator
    from vehest_cli.models.base_excitation import Prior, RideGeometry, unsprung_inputs
    from vehest_cli.sim.road import terrain_profile
    from vehest_cli.sim.vehicle import preset

    name, terrain, speed_kmh = case
    base = preset(name)
    speed = speed_kmh / 3.6
    cf = 0.5 * (base.damper_front_comp + base.damper_front_reb)
    cr = 0.5 * (base.damper_rear_comp + base.damper_rear_reb)
    linear = dict(spring_progression=0.0, damper_front_comp=cf, damper_front_reb=cf, damper_rear_comp=cr,
                  damper_rear_reb=cr, damper_knee_mps=100.0, damper_high_ratio=1.0, arb_front_npm=0.0, arb_rear_npm=0.0)
    dx = 0.01
    left, right = terrain_profile(terrain, speed * SECONDS + 10, dx, np.random.default_rng(7))
    x = np.arange(left.size) * dx
    rows = []
    for variant, over in (("linear", linear), ("cubic", {**linear, "spring_progression": base.spring_progression})):
        v = replace(base, **over)
        ride, wheels, y = ride_inputs(v, x, left, right, speed)
        geo = RideGeometry(v.spring_front_npm, v.spring_rear_npm, v.cg_to_front_m, v.wheelbase_m, v.pitch_gyration_m,
                           damping_front_share=cf / (cf + cr))
        u = np.column_stack(unsprung_inputs(geo, *wheels))
        prior = Prior(v.sprung_mass_kg, 0.5 * v.sprung_mass_kg, 2 * (cf + cr), 1.9 * (cf + cr))
        res = ExactMlEstimator(geo, prior, order=4).run(np.arange(y.size) / FS, u, y, FS)
        ext = ride.extension[int(2 * FS_PHYS):]
        k = np.array([v.spring_front_npm] * 2 + [v.spring_rear_npm] * 2)
        ls = base.spring_progression * np.sum(k * (ext ** 4).mean(axis=0) / (ext ** 2).mean(axis=0)) / k.sum()
        rows.append({"vehicle": name, "terrain": terrain, "speed": speed_kmh, "variant": variant,
                     "error": 100 * (res.trace_value[-1] / v.sprung_mass_kg - 1),
                     "ext_front_mm": 1000 * ext[:, :2].std(), "ext_rear_mm": 1000 * ext[:, 2:].std(),
                     "predicted": 100 * ls, "progression": base.spring_progression})
    return rows


RANDOMISED = [(s, "dirt_road") for s in (1, 13, 20, 22, 29)] + [(s, "rough_asphalt") for s in (21, 25, 3)]
SUSPECTS = ("as drawn", "no cubic", "no load law", "symmetric dampers", "no blow-off", "no anti-roll bars",
            "all linear")


def run_randomised(case: tuple[int, str]) -> dict:
    """One randomised trip's vehicle (``sprung_random_trips.draw``) on ``terrain``: exact ML pitch's
    error [%] as drawn and with each nonlinearity off (``SUSPECTS``)."""
    from benchmarks.sprung_random_trips import draw
    from vehest_cli.estimators.exact_ml import ExactMlEstimator
    from vehest_cli.models.base_excitation import Prior, RideGeometry, unsprung_inputs
    from vehest_cli.sim.fullcar import static_loads
    from vehest_cli.sim.road import family_spec, terrain_profile
    from vehest_cli.sim.vehicle import preset

    seed, terrain = case
    d = draw(seed)
    sc = d["scenario"]
    v0 = replace(preset(d["preset"]), sprung_mass_kg=sc["vehicle"]["sprung_mass_kg"], **sc["vehicle"]["overrides"])
    speed = sc["route"][0]["speed_kmh"] / 3.6
    rng = np.random.default_rng(100 + seed)
    left, right = terrain_profile(terrain, speed * SECONDS + 10, 0.01, rng, family_spec(terrain, rng))
    x = np.arange(left.size) * 0.01
    w = static_loads(v0)
    n = v0.spring_load_exponent
    kf = v0.spring_front_npm * (w[0] / v0.spring_rated_load_front_n) ** n  # the rates at the static load
    kr = v0.spring_rear_npm * (w[2] / v0.spring_rated_load_rear_n) ** n
    cf = 0.5 * (v0.damper_front_comp + v0.damper_front_reb)
    cr = 0.5 * (v0.damper_rear_comp + v0.damper_rear_reb)
    sym = dict(damper_front_comp=cf, damper_front_reb=cf, damper_rear_comp=cr, damper_rear_reb=cr)
    knee = dict(damper_knee_mps=100.0, damper_high_ratio=1.0)
    law = dict(spring_load_exponent=0.0, spring_front_npm=kf, spring_rear_npm=kr)
    arb = dict(arb_front_npm=0.0, arb_rear_npm=0.0)
    off = {"as drawn": {}, "no cubic": dict(spring_progression=0.0), "no load law": law, "symmetric dampers": sym,
           "no blow-off": knee, "no anti-roll bars": arb,
           "all linear": dict(spring_progression=0.0, **law, **sym, **knee, **arb)}
    out = {"seed": seed, "preset": d["preset"], "terrain": terrain, "speed": speed * 3.6}
    for name in SUSPECTS:
        v = replace(v0, **off[name])
        ride, wheels, y = ride_inputs(v, x, left, right, speed)
        geo = RideGeometry(kf, kr, v.cg_to_front_m, v.wheelbase_m, v.pitch_gyration_m,
                           damping_front_share=cf / (cf + cr))
        u = np.column_stack(unsprung_inputs(geo, *wheels))
        prior = Prior(v.sprung_mass_kg, 0.5 * v.sprung_mass_kg, 2 * (cf + cr), 1.9 * (cf + cr))
        res = ExactMlEstimator(geo, prior, order=4).run(np.arange(y.size) / FS, u, y, FS)
        out[name] = 100 * (res.trace_value[-1] / v.sprung_mass_kg - 1)
        if name == "as drawn":
            out["ext_mm"] = 1000 * ride.extension[int(2 * FS_PHYS):].std()
            out["progression"] = v.spring_progression
    return out


def randomised(workers: int) -> None:
    with ProcessPoolExecutor(workers) as ex:
        rows = list(ex.map(run_randomised, RANDOMISED))
    print("| trip | vehicle | terrain, speed | progression /m^2 | rms extension mm | " + " | ".join(SUSPECTS) + " |")
    print("|---|---|---|---:|---:|" + "---:|" * len(SUSPECTS))
    for r in rows:
        print(f"| r{r['seed']} | {r['preset']} | {r['terrain']} {r['speed']:.0f} km/h | {r['progression']:.0f} | "
              f"{r['ext_mm']:.1f} | " + " | ".join(f"{r[k]:+.2f}" for k in SUSPECTS) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--randomised", action="store_true", help="the randomised trips' vehicles, one suspect at a time")
    a = ap.parse_args()
    if a.randomised:
        randomised(a.workers)
        return
    with ProcessPoolExecutor(a.workers) as ex:
        rows = [r for rs in ex.map(run_case, CASES) for r in rs]
    print("| vehicle | terrain, speed | progression /m^2 | rms extension front / rear mm | exact ML pitch, linear car % "
          "| with the cubic % | the cubic's own % | least-squares linearisation's dk/k % |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for case in CASES:
        lin, cub = (next(r for r in rows if (r["vehicle"], r["terrain"], r["speed"]) == case and r["variant"] == v)
                    for v in ("linear", "cubic"))
        print(f"| {case[0]} | {case[1]} {case[2]:g} km/h | {cub['progression']:g} | {cub['ext_front_mm']:.1f} / "
              f"{cub['ext_rear_mm']:.1f} | {lin['error']:+.2f} | {cub['error']:+.2f} | {cub['error'] - lin['error']:+.2f} | "
              f"{cub['predicted']:.2f} |")


if __name__ == "__main__":
    main()
