"""Where the sprung-mass bias comes from, one suspect at a time (issue 17).

    python benchmarks/bench_sprung_suspects.py

A linearised Altima (linear springs, symmetric linear dampers, no anti-roll bar, the body
accelerometer at the c.g.; the tyre as built, since the model's input is the measured unsprung
acceleration, and a rigid tyre puts the road's raw texture into it, aliased by the 500 Hz bus)
is the base: on it the estimators' model is nearly exact.  Each row switches on one thing a real car has, alone, on the same two roads (rough
asphalt at 50 km/h, dirt at 35 km/h, 1296 kg, the same seeds), and reports the error of the
2nd-order PC-ML (p = 5) and the 4th-order exact ML, the estimators' spring rates being the
datasheet's.  The prefilter rows change only the estimation side, on the base car's data; the
motion-ratio row gives the wheel rate to the simulator and the spring rate to the estimator, as
a user who copies a spring's datasheet without the ratio would.
"""

from __future__ import annotations

import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

BASE = {"spring_progression": 0.0, "damper_front_comp": 3100.0, "damper_front_reb": 3100.0,
        "damper_rear_comp": 2600.0, "damper_rear_reb": 2600.0, "damper_knee_mps": 100.0, "damper_high_ratio": 1.0,
        "arb_front_npm": 0.0, "arb_rear_npm": 0.0}
SUSPECTS = {
    "base (linearised car)": ({}, {}, {}),
    "progressive spring (cubic, k3/k = 40 /m^2)": ({"spring_progression": 40.0}, {}, {}),
    "spring rate follows the load (n = 0.4, 1600 kg, rate as rated)": (
        {"spring_load_exponent": 0.4, "spring_rated_load_front_n": 3941.0, "spring_rated_load_rear_n": 2415.0},
        {}, {"mass": 1600.0}),
    "damper asymmetry (rebound 1.6x compression)": ({"damper_front_comp": 2400.0, "damper_front_reb": 3800.0,
                                                     "damper_rear_comp": 2000.0, "damper_rear_reb": 3200.0}, {}, {}),
    "damper blow-off (slope 0.45x above 0.25 m/s)": ({"damper_knee_mps": 0.25, "damper_high_ratio": 0.45}, {}, {}),
    "tyre 1.5x stiffer (330 kN/m)": ({"tyre_stiffness_npm": 330_000.0}, {}, {}),
    "anti-roll bars": ({"arb_front_npm": 18_000.0, "arb_rear_npm": 8_000.0}, {}, {}),
    "body accelerometer 0.5 m ahead of the c.g.": ({}, {"body_accel_x_m": 0.5}, {}),
    "no accelerometer noise or bias": ({}, {"accel_noise": 0.0, "accel_bias": 0.0}, {}),
    "accelerometer noise 0.1 m/s^2 (not 0.03)": ({}, {"accel_noise": 0.1}, {}),
    "motion ratio 0.9 not in the config": ({}, {}, {"config_rate_scale": 1 / 0.81}),
    "prefilter 3 Hz (not 5)": ({}, {}, {"prefilter": {"cutoff_hz": 3.0}}),
    "prefilter 10 Hz": ({}, {}, {"prefilter": {"cutoff_hz": 10.0}}),
    "prefilter zero-phase": ({}, {}, {"prefilter": {"zero_phase": True}}),
    "the real car (all of the above but the config errors)": (
        {"spring_progression": 40.0, "damper_front_comp": 2400.0, "damper_front_reb": 3800.0,
         "damper_rear_comp": 2000.0, "damper_rear_reb": 3200.0, "damper_knee_mps": 0.25, "damper_high_ratio": 0.45,
         "arb_front_npm": 18_000.0, "arb_rear_npm": 8_000.0}, {}, {}),
}
ROADS = {"rough": {"terrain": "rough_asphalt", "length_m": 1700, "speed_kmh": 50},
         "dirt": {"terrain": "dirt_road", "length_m": 1200, "speed_kmh": 35}}


def run_case(args) -> tuple[str, str, float, dict, dict]:
    label, road = args
    import json

    import yaml

    from vehest_cli.config import config_from_dict, load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.pipeline import run_config
    from vehest_cli.sim.scenario import run_scenario

    car, sensors, est = SUSPECTS[label]
    over = {**BASE, **car}
    scen = {"name": "s", "vehicle": {"preset": "altima", "sprung_mass_kg": est.get("mass", 1296.0), "overrides": over},
            "route": [ROADS[road]], "physics_hz": 1000, "seed": 31 if road == "rough" else 32,
            "sensors": {"accel_noise": 0.03, "accel_bias": 0.1, **sensors}}
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "s.yaml").write_text(yaml.safe_dump(scen))
        files = run_scenario(Path(d) / "s.yaml", d)
        trip = ingest_log(files[0], load_config(Path(__file__).resolve().parents[1] / "configs" / "default.yaml"))
        truth = json.loads(files[1].read_text())
    vehicle = {"preset": "altima"}
    if "config_rate_scale" in est:
        vehicle.update(spring_front_npm=41_800.0 * est["config_rate_scale"],
                       spring_rear_npm=31_700.0 * est["config_rate_scale"])
    pipeline = [{"prefilter": est.get("prefilter", {})}, {"pc_ml": {"p": 5, "check_order": False}},
                {"exact_ml": {"order": 4}}]
    res = run_config(trip, config_from_dict({"vehicle": vehicle, "pipeline": pipeline})).results
    return label, road, est.get("mass", 1296.0), {k: r.value for k, r in res.items()}, truth


def main() -> None:
    t0 = time.perf_counter()
    cases = [(label, road) for label in SUSPECTS for road in ROADS]
    with ProcessPoolExecutor(2) as pool:
        out = list(pool.map(run_case, cases))
    print(f"{len(cases)} trips, {time.perf_counter() - t0:.0f} s\n")
    print("| what is switched on | pc_ml rough % | pc_ml dirt % | exact_ml_pitch rough % | exact_ml_pitch dirt % |")
    print("|---|---:|---:|---:|---:|")
    for label in SUSPECTS:
        cells = []
        for key in ("pc_ml", "exact_ml_pitch"):
            for road in ROADS:
                _, _, mass, vals, truth = next(o for o in out if o[0] == label and o[1] == road)
                m_true = truth["masses"]["sprung_kg"]
                v = vals.get(key)
                cells.append("-" if v is None else f"{100 * (v - m_true) / m_true:+.1f}")
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
