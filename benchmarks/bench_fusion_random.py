"""Fused total mass on randomised vehicles, against each of its inputs, on trips nothing was
tuned on (issue 17: "the fused error must never be worse than the best single input's").

    python benchmarks/bench_fusion_random.py [--trips 24] [--jobs 2]

Each trip draws its vehicle as ``sprung_random_trips.draw`` does (the Altima or the light truck,
springs, dampers, tyres and unsprung masses +-20 %, the springs' stiffening 0.5-1.5x, sprung
mass 0.85-1.30x nominal on load-progressive springs; the config gets the datasheet: rates with
a 3 % tolerance error, rated loads, exponent), with seeds 200.. that no benchmark ever tuned
on, and drives an 8-minute route for both methods: five terrains at 30-70 km/h, grades to
+-5 %, two stops, turns, a torque gain error of +-4 % (uniform).  Cached in
benchmarks/.cache/fusion_random.  Through the bus, a BLF and ``vehest estimate`` with
``configs/default.yaml``'s channels and pipeline and the drawn vehicle.

Per method: mean, rms and worst error in percent of the true total mass, the 95 % interval's
coverage; then trip by trip whether the fused value is further from the truth than the better
of its two inputs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "fusion_random"
FIRST_SEED = 200
TERRAINS = ("smooth_asphalt", "rough_asphalt", "dirt_road", "gravel", "brick")


def scenario(seed: int) -> tuple[dict, dict]:
    sys.path.insert(0, str(REPO / "benchmarks"))
    from sprung_random_trips import draw

    drawn = draw(seed)
    rng = np.random.default_rng(7000 + seed)
    route = [{"terrain": str(t), "length_m": float(rng.uniform(500, 900)),
              "speed_kmh": float(rng.choice([30, 40, 50, 60, 70]))} for t in rng.permutation(TERRAINS)]
    length = sum(r["length_m"] for r in route)
    grade = [[0.0, 0.0]] + [[float(x), float(rng.uniform(-5, 5))] for x in np.sort(rng.uniform(300, length - 300, 6))]
    stops = [{"at_m": float(x), "duration_s": 8.0} for x in np.sort(rng.uniform(500, length - 500, 2))]
    turns = [{"at_m": float(x), "length_m": 60.0, "radius_m": 60.0} for x in np.sort(rng.uniform(200, length - 200, 3))]
    sc = drawn["scenario"]
    sc.update(name="fusion", route=route, grade=grade, stops=stops, turns=turns, formats=["blf"])
    sc["sensors"]["torque_gain_error"] = float(rng.uniform(-0.04, 0.04))
    return sc, drawn


def build(seed: int) -> Path:
    import yaml

    from vehest_cli.sim.scenario import run_scenario

    d = CACHE / f"s{seed}"
    if (d / "fusion.blf").exists():
        return d
    d.mkdir(parents=True, exist_ok=True)
    sc, drawn = scenario(seed)
    (d / "s.yaml").write_text(yaml.safe_dump(sc))
    (d / "spec.json").write_text(json.dumps({"spec": drawn["spec"], "preset": drawn["preset"]}))
    run_scenario(d / "s.yaml", d)
    return d


def estimate(d: Path) -> dict:
    from vehest_cli import yamlsafe
    from vehest_cli.config import config_from_dict
    from vehest_cli.jobs.estimate import estimate_trip

    if (d / "out" / "summary.json").exists():
        return json.loads((d / "out" / "summary.json").read_text())
    raw = yamlsafe.load((REPO / "configs" / "default.yaml").read_text(), "default.yaml")
    raw["vehicle"] = json.loads((d / "spec.json").read_text())["spec"]
    raw["sources"]["dbc"] = [str(REPO / "configs" / p) for p in raw["sources"]["dbc"]]
    cfg = config_from_dict(raw, source="bench_fusion_random")
    summ, _ = estimate_trip(d / "fusion.blf", cfg, [], d / "out")
    return summ


def _one(seed: int) -> tuple[int, dict, float, str]:
    d = build(seed)
    summ = estimate(d)
    truth = json.loads((d / "truth.json").read_text())["masses"]["total_kg"]
    return seed, summ, truth, json.loads((d / "spec.json").read_text())["preset"]


def main() -> None:
    from concurrent.futures import ProcessPoolExecutor

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trips", type=int, default=24)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    seeds = range(FIRST_SEED, FIRST_SEED + a.trips)
    with ProcessPoolExecutor(a.jobs) as ex:
        done = list(ex.map(_one, seeds))
    rows = {"suspension": [], "longitudinal": [], "fused": []}
    per_trip = []
    flagged = 0
    for seed, summ, truth, preset in done:
        m = summ["mass"]
        got = {x["method"]: (x["total_kg"], x["std_kg"]) for x in m["methods"] if x["total_kg"] is not None}
        if m["total_kg"] is not None:
            got["fused"] = (m["total_kg"], m["std_kg"])
        for k, (v, s) in got.items():
            rows[k].append((100 * (v - truth) / truth, 100 * s / truth))
        flagged += "methods_disagree" in m["flags"]
        per_trip.append((seed, preset, truth, got, m["method"]))
    print(f"{len(done)} trips (seeds {seeds.start}-{seeds.stop - 1}), randomised Altima / light truck, "
          f"total {min(t for _, _, t, _, _ in per_trip):.0f}-{max(t for _, _, t, _, _ in per_trip):.0f} kg; "
          f"the consistency test flagged {flagged}\n")
    print("| method | trips | mean error % | rms error % | worst % | mean 95 % half-width % | coverage |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for k, v in rows.items():
        if not v:
            continue
        e, s = np.array(v).T
        print(f"| {k} | {len(v)} | {e.mean():+.2f} | {np.sqrt(np.mean(e ** 2)):.2f} | {np.abs(e).max():.2f} | "
              f"{np.mean(1.96 * s):.2f} | {100 * np.mean(np.abs(e) <= 1.96 * s):.0f} % |")
    worse = []
    print("\n| seed | vehicle | truth kg | suspension % | longitudinal % | fused % | fused worse than the better input |")
    print("|---:|---|---:|---:|---:|---:|---|")
    for seed, preset, truth, got, how in per_trip:
        err = {k: 100 * (v - truth) / truth for k, (v, _) in got.items()}
        inputs = [abs(err[k]) for k in ("suspension", "longitudinal") if k in err]
        bad = "fused" in err and inputs and abs(err["fused"]) > min(inputs) + 1e-9
        if bad:
            worse.append(abs(err["fused"]) - min(inputs))
        cell = lambda k: f"{err[k]:+.2f}" if k in err else "-"  # noqa: E731
        print(f"| {seed} | {preset} | {truth:.0f} | {cell('suspension')} | {cell('longitudinal')} | {cell('fused')} | "
              f"{'yes, by %.2f points' % worse[-1] if bad else 'no'} |")
    rms = {k: np.sqrt(np.mean(np.array(v)[:, 0] ** 2)) for k, v in rows.items() if v}
    best = min((k for k in ("suspension", "longitudinal") if k in rms), key=rms.get)
    print(f"\nfused rms {rms.get('fused', float('nan')):.2f} % against the best single input's ({best}) "
          f"{rms[best]:.2f} %; fused further from the truth than the better input on {len(worse)} of "
          f"{len(per_trip)} trips (by at most {max(worse, default=0):.2f} points)")


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
