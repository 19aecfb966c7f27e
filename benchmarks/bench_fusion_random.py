"""Fused total mass on randomised vehicles, against each of its inputs, on trips nothing was
tuned on (issue 17: "the fused error must never be worse than the best single input's").

    python benchmarks/bench_fusion_random.py [--trips 30] [--jobs 2]

Each trip draws its vehicle as ``sprung_random_trips.draw`` does (the Altima or the light truck,
springs, dampers, tyres and unsprung masses +-20 %, the springs' stiffening 0.5-1.5x, sprung
mass 0.85-1.30x nominal on load-progressive springs; the config gets the datasheet: rates with
a 3 % tolerance error, rated loads, exponent), with seeds 200.. that no benchmark ever tuned
on, and drives an 8-minute route for both methods: five terrains at 30-70 km/h, grades to
+-5 %, two stops, turns.  The powertrain side is drawn too, as a datasheet would be wrong about
it: a torque gain error of +-4 %, drag area +-15 %, rolling resistance +-30 %, driveline
efficiency +-3 %, wheel and engine inertias +-20 % (uniform) and an IMU offset of +-0.05 m/s^2
(bias and mounting pitch), none of them told to the config.  Cached in
benchmarks/.cache/fusion_random (the trips; the summaries only while the package's sources and
the default config are unchanged, ``code_stamp``).  Through the bus, a BLF and ``vehest estimate`` with
``configs/default.yaml``'s channels and pipeline and the drawn vehicle; each trip twice: the
longitudinal step with its constant force estimated (the default) and with the paper's fixed
force model (``estimate_offset: false``), the baseline.

Seeds 200-223 were the first run, with the powertrain exact; what it showed shaped the constant
force, so the scored run uses seeds 300-329, drawn after the change.

The interval's honesty: the default config states a 5 % torque gain (with the driveline
efficiency), 10 % drag area, 20 % rolling resistance and rotating mass, wider than this world
draws; so each trip runs a third time, the longitudinal step alone with the spreads this world
draws them with stated in its ``uncertainty:`` (``WORLD_SPREADS``, a uniform +-a has sd a/sqrt 3),
as a user who knows their torque signal's accuracy would state it; its coverage says whether the
rest of the interval (noise, grade, the constant force) is honest.

Four variants from the same estimates (the longitudinal step with its constant force estimated
or the paper's fixed force model; the fusion selecting the better-supported input or averaging
by inverse variance), fused by the fusion step's own code.  Per variant and method: mean, rms
and worst error in percent of the true total mass, the 95 % interval's coverage, on all trips
and on each half (the first half is where the fusion rule was chosen, the second held out);
then trip by trip whether the fused value is further from the truth than the better input.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
CACHE = REPO / "benchmarks" / ".cache" / "fusion_random"
FIRST_SEED = 300
TERRAINS = ("smooth_asphalt", "rough_asphalt", "dirt_road", "gravel", "brick")
SQRT3 = np.sqrt(3.0)
# the spreads ``scenario`` draws the powertrain with, as the longitudinal step's 1-sigma
# ``uncertainty``: torque gain +-4 % and driveline efficiency +-3 % multiply (the step's
# torque_gain is their product's), drag area +-15 %, rolling resistance +-30 %, inertias +-20 %
WORLD_SPREADS = {"torque_gain": float(np.hypot(0.04, 0.03) / SQRT3), "cda": 0.15 / SQRT3,
                 "rolling_resistance": 0.30 / SQRT3, "rotating_mass": 0.20 / SQRT3}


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
    sc["sensors"]["imu_bias_mps2"] = float(rng.uniform(-0.05, 0.05))
    from vehest_cli.sim.vehicle import preset

    base = preset(drawn["preset"])
    sc["vehicle"]["overrides"].update({
        "cda_m2": base.cda_m2 * float(rng.uniform(0.85, 1.15)),
        "rolling_resistance": base.rolling_resistance * float(rng.uniform(0.7, 1.3)),
        "driveline_efficiency": base.driveline_efficiency * float(rng.uniform(0.97, 1.03)),
        "wheel_inertia_kgm2": base.wheel_inertia_kgm2 * float(rng.uniform(0.8, 1.2)),
        "engine_inertia_kgm2": base.engine_inertia_kgm2 * float(rng.uniform(0.8, 1.2))})
    return sc, drawn


def build(seed: int) -> Path:
    import yaml

    from vehest_cli.sim.scenario import run_scenario

    d = CACHE / f"s{seed}"
    sc, drawn = scenario(seed)
    spec = json.dumps({"spec": drawn["spec"], "preset": drawn["preset"]})
    if (d / "fusion.blf").exists():
        if (d / "spec.json").read_text() != spec:  # the datasheet grew (the dampers' split): estimate again
            (d / "spec.json").write_text(spec)
            shutil.rmtree(d / "out", ignore_errors=True)  # out_fixed, the previous release's baseline, stays
        return d
    d.mkdir(parents=True, exist_ok=True)
    (d / "s.yaml").write_text(yaml.safe_dump(sc))
    (d / "spec.json").write_text(spec)
    run_scenario(d / "s.yaml", d)
    return d


def estimate(d: Path, kind: str = "default") -> dict:
    """summary.json of ``vehest estimate`` on the trip: ``default``, the default pipeline;
    ``fixed``, the longitudinal step alone with the paper's fixed force model (the baseline's
    powertrain input); ``stated``, the longitudinal step alone with ``WORLD_SPREADS`` stated."""
    from vehest_cli import yamlsafe
    from vehest_cli.config import config_from_dict
    from vehest_cli.jobs.estimate import estimate_trip

    out = d / {"default": "out", "fixed": "out_fixed", "stated": "out_stated"}[kind]
    stamp = code_stamp()
    if (out / "summary.json").exists() and (out / "code.txt").exists() and (out / "code.txt").read_text() == stamp:
        return json.loads((out / "summary.json").read_text())
    raw = yamlsafe.load((REPO / "configs" / "default.yaml").read_text(), "default.yaml")
    raw["vehicle"] = json.loads((d / "spec.json").read_text())["spec"]
    raw["sources"]["dbc"] = [str(REPO / "configs" / p) for p in raw["sources"]["dbc"]]
    if kind == "fixed":
        raw["pipeline"] = [{"longitudinal": {"estimate_offset": False}}]
    elif kind == "stated":
        raw["pipeline"] = [{"longitudinal": {"uncertainty": dict(WORLD_SPREADS)}}]
    raw.setdefault("outputs", {})["report"] = "none"
    cfg = config_from_dict(raw, source="bench_fusion_random")
    summ, _ = estimate_trip(d / "fusion.blf", cfg, [], out)
    (out / "code.txt").write_text(stamp)
    return summ


@lru_cache(maxsize=1)
def code_stamp() -> str:
    """A digest of the package's sources and the default config: a cached summary made by other
    code is estimated again, never reprinted as this code's."""
    import hashlib

    h = hashlib.sha256()
    for f in sorted([*(REPO / "vehest_cli").rglob("*.py"), REPO / "configs" / "default.yaml"]):
        h.update(f.relative_to(REPO).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def refuse(summ: dict, longitudinal: dict | None, combine: str, sprung_model_rel_sd: float | None = None) -> dict:
    """The fusion step's mass section from the trip's sprung estimates (as the pipeline left
    them, flags included) and the given longitudinal estimate, with ``combine``: the step's own
    code (``estimators/fusion.py``), so the variants share everything else; ``sprung_model_rel_sd``:
    the suspension input's extra relative sd (None: the shipped default)."""
    from vehest_cli.estimators.fusion import FusionSettings, fuse

    susp = next((x for x in summ["mass"]["methods"] if x["method"] == "suspension"), None)
    est = {k: v for k, v in summ["estimates"].items() if k != "longitudinal"}
    est["longitudinal"] = longitudinal
    unsprung = susp["total_kg"] - summ["estimates"][susp["estimator"]]["value_kg"] if susp else 0.0
    extra = {} if sprung_model_rel_sd is None else {"sprung_model_rel_sd": sprung_model_rel_sd}
    return fuse(est, unsprung, FusionSettings(unsprung_sd_kg=10.0, z=2.58, combine=combine, **extra))


SPRUNG_REL_SD = (0.0, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.10)  # candidates for fusion.sprung_model_rel_sd


def print_sprung_rel_sd(done, half: int) -> None:
    """The fused rms (vehest defaults otherwise) for each candidate ``sprung_model_rel_sd`` on
    the trips where both inputs gave a number, per half: the first half chooses it (the smallest
    rms there), the second scores the choice."""
    rms: dict = {}
    for seed, summ, _fixed, _stated, truth, _ in done:
        lon = summ["estimates"].get("longitudinal")
        m0 = refuse(summ, lon, "select")
        methods = {x["method"] for x in m0["methods"] if x["total_kg"] is not None}
        if not {"suspension", "longitudinal"} <= methods:
            continue
        part = "first" if seed < half else "second"
        for r in SPRUNG_REL_SD:
            m = refuse(summ, lon, "select", r)
            rms.setdefault((part, r), []).append(100 * (m["total_kg"] - truth) / truth)
    if not rms:
        return
    best = min(SPRUNG_REL_SD, key=lambda r: np.sqrt(np.mean(np.square(rms.get(("first", r), [np.inf])))))
    print("\nThe suspension input's extra relative sd (`fusion.sprung_model_rel_sd`), chosen on the first half "
          f"(fused rms %, select; shipped {100 * _shipped_rel_sd():g} %, the first half's choice {100 * best:g} %):\n")
    print("| half | trips | " + " | ".join(f"{100 * r:g} %" for r in SPRUNG_REL_SD) + " |")
    print("|---|---:|" + "---:|" * len(SPRUNG_REL_SD))
    for part in ("first", "second"):
        n = len(rms.get((part, SPRUNG_REL_SD[0]), []))
        print(f"| {part} | {n} | " + " | ".join(f"{np.sqrt(np.mean(np.square(rms[(part, r)]))):.2f}"
                                              for r in SPRUNG_REL_SD) + " |")


def _shipped_rel_sd() -> float:
    from vehest_cli.estimators.fusion import FusionSettings

    return FusionSettings().sprung_model_rel_sd


VARIANTS = {  # name -> (longitudinal estimate: "offset", "stated" or "fixed", combine)
    "vehest defaults (constant force estimated, select)": ("offset", "select"),
    "constant force estimated, inverse-variance average": ("offset", "inverse_variance"),
    "constant force estimated, the world's spreads stated, select": ("stated", "select"),
    "paper's fixed force model, select": ("fixed", "select"),
    "paper's fixed force model, inverse-variance average (the previous release)": ("fixed", "inverse_variance"),
}


def _one(seed: int) -> tuple[int, dict, dict, dict, float, str]:
    d = build(seed)
    summ, fixed, stated = estimate(d), estimate(d, "fixed"), estimate(d, "stated")
    truth = json.loads((d / "truth.json").read_text())["masses"]["total_kg"]
    return seed, summ, fixed, stated, truth, json.loads((d / "spec.json").read_text())["preset"]


def _errors(m: dict, truth: float) -> dict:
    got = {x["method"]: (x["total_kg"], x["std_kg"]) for x in m["methods"] if x["total_kg"] is not None}
    if m["total_kg"] is not None:
        got["fused"] = (m["total_kg"], m["std_kg"])
    return {k: (100 * (v - truth) / truth, 100 * s / truth) for k, (v, s) in got.items()}


def per_estimator(done) -> dict:
    """``name -> [(error %, std %)]`` of every estimate with a value (vehest's defaults; the
    fixed-model longitudinal as ``longitudinal (fixed force model)``, the one with the world's
    spreads as ``longitudinal (the world's spreads stated)``)."""
    out: dict = {}
    for seed, summ, fixed, stated, truth, _ in done:
        masses = json.loads((CACHE / f"s{seed}" / "truth.json").read_text())["masses"]
        for src, suffix in ((summ, ""), (fixed, " (fixed force model)"), (stated, " (the world's spreads stated)")):
            for name, e in src["estimates"].items():
                if e.get("value_kg") is None or e.get("std_kg") is None or (suffix and name != "longitudinal"):
                    continue
                ref = masses["sprung_kg"] if e["quantity"] == "sprung_mass" else truth
                out.setdefault(name + suffix, []).append((100 * (e["value_kg"] - ref) / ref, 100 * e["std_kg"] / ref))
    return out


def print_floors(done, half: int) -> None:
    """Each sprung estimator's model floor from the first half (the relative error its interval
    without a floor does not explain: ``benchmarks/bench_sprung_random.py`` ``model_floor``, the
    same formula over the interval's terms in the summary), and the second half's coverage with
    the shipped floor and with that one: ``MODEL_FLOOR`` in ``steps/sprung.py`` is the larger of
    this and the sprung benchmark's."""
    rows: dict = {}
    for seed, summ, _fixed, _stated, _truth, _ in done:
        m_true = json.loads((CACHE / f"s{seed}" / "truth.json").read_text())["masses"]["sprung_kg"]
        for name, e in summ["estimates"].items():
            sp = e.get("springs") or {}
            if e.get("quantity") != "sprung_mass" or e.get("value_kg") is None or sp.get("fit_std_kg") is None:
                continue
            rows.setdefault(name, []).append({"seed": seed, "value": e["value_kg"], "truth": m_true, "std": e["std_kg"],
                                              "fit_std": sp["fit_std_kg"], "rate_sd": sp.get("rate_sd", 0.0),
                                              "amp": sp.get("amplification", 1.0),
                                              "shipped_floor": e.get("model_floor", 0.0)})
    from benchmarks.bench_sprung_random import model_floor, stats

    print("\nModel floors from the first half, scored on the second (sprung estimators, their own intervals):\n")
    print("| estimator | shipped floor % | floor from the first half % | second half: coverage with the shipped floor "
          "| with the first half's |")
    print("|---|---:|---:|---:|---:|")
    for name, rs in rows.items():
        tune, held = [r for r in rs if r["seed"] < half], [r for r in rs if r["seed"] >= half]
        f = model_floor(tune)
        if not np.isfinite(f) or not held:
            continue
        a, b = stats(held), stats(held, f)
        print(f"| {name} | {100 * rs[0]['shipped_floor']:.1f} | {100 * f:.1f} | {100 * a['coverage']:.0f} % "
              f"({a['with_std']}) | {100 * b['coverage']:.0f} % |")


def main() -> None:
    from concurrent.futures import ProcessPoolExecutor

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trips", type=int, default=30)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    seeds = range(FIRST_SEED, FIRST_SEED + a.trips)
    with ProcessPoolExecutor(a.jobs) as ex:
        done = list(ex.map(_one, seeds))
    half = FIRST_SEED + a.trips // 2
    per_trip, flagged = [], 0
    rows = {name: {"suspension": [], "longitudinal": [], "fused": []} for name in VARIANTS}
    for seed, summ, fixed, stated, truth, preset in done:
        own = {"offset": summ["estimates"].get("longitudinal"), "fixed": fixed["estimates"].get("longitudinal"),
               "stated": stated["estimates"].get("longitudinal")}
        for name, (lon, combine) in VARIANTS.items():
            m = refuse(summ, own[lon], combine)
            err = _errors(m, truth)
            for k, v in err.items():
                rows[name][k].append((seed, *v))
            if name.startswith("vehest"):
                flagged += "methods_disagree" in m["flags"]
                per_trip.append((seed, preset, truth, err))
    print(f"{len(done)} trips (seeds {seeds.start}-{seeds.stop - 1}), randomised Altima / light truck, "
          f"total {min(t for _, _, t, _ in per_trip):.0f}-{max(t for _, _, t, _ in per_trip):.0f} kg; "
          f"the consistency test flagged {flagged} (vehest defaults)")
    for part, keep in (("all trips", lambda s: True), (f"first half (seeds {seeds.start}-{half - 1}, where the "
                                                      "fusion rule was chosen)", lambda s: s < half),
                       (f"second half (seeds {half}-{seeds.stop - 1}, held out)", lambda s: s >= half)):
        print(f"\n{part}:\n")
        print("| variant | method | trips | mean error % | rms error % | worst % | mean 95 % half-width % | coverage |")
        print("|---|---|---:|---:|---:|---:|---:|---:|")
        for name, by in rows.items():
            for k, v in by.items():
                v = [r[1:] for r in v if keep(r[0])]
                if not v or (k == "suspension" and not name.startswith("vehest")):
                    continue
                e, sd = np.array(v).T
                print(f"| {name} | {k} | {len(v)} | {e.mean():+.2f} | {np.sqrt(np.mean(e ** 2)):.2f} | "
                      f"{np.abs(e).max():.2f} | {np.mean(1.96 * sd):.2f} | {100 * np.mean(np.abs(e) <= 1.96 * sd):.0f} % |")
    worse = []
    print("\nvehest defaults, trip by trip:\n")
    print("| seed | vehicle | truth kg | suspension % | longitudinal % | fused % | fused worse than the better input |")
    print("|---:|---|---:|---:|---:|---:|---|")
    for seed, preset, truth, err in per_trip:
        err = {k: v[0] for k, v in err.items()}
        inputs = [abs(err[k]) for k in ("suspension", "longitudinal") if k in err]
        bad = "fused" in err and inputs and abs(err["fused"]) > min(inputs) + 1e-9
        if bad:
            worse.append(abs(err["fused"]) - min(inputs))
        cell = lambda k: f"{err[k]:+.2f}" if k in err else "-"  # noqa: E731
        print(f"| {seed} | {preset} | {truth:.0f} | {cell('suspension')} | {cell('longitudinal')} | {cell('fused')} | "
              f"{'yes, by %.2f points' % worse[-1] if bad else 'no'} |")
    print("\nEvery estimator's own 95 % interval against the truth (sprung estimators against the true sprung "
          "mass):\n")
    print("(rms z: the rms of error / std, 1 for an honest std; a finer measure than 30 trips' coverage)\n")
    print("| estimator | trips with a number | mean error % | rms error % | mean 95 % half-width % | rms z | coverage |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, recs in per_estimator(done).items():
        e, sd = np.array(recs).T
        print(f"| {name} | {len(recs)} | {e.mean():+.2f} | {np.sqrt(np.mean(e ** 2)):.2f} | {np.mean(1.96 * sd):.2f} | "
              f"{np.sqrt(np.mean((e / sd) ** 2)):.2f} | {100 * np.mean(np.abs(e) <= 1.96 * sd):.0f} % |")
    print_floors(done, half)
    print_sprung_rel_sd(done, half)
    both = [(seed, err) for seed, _, _, err in per_trip if "suspension" in err and "longitudinal" in err]
    print("\nOn the trips where both inputs gave a number (the fused value is the suspension's alone on the others):\n")
    print("| trips | n | suspension rms % | longitudinal rms % | " + " | ".join(f"fused rms %, {n}" for n in VARIANTS) + " |")
    print("|---|---:|---:|---:|" + "---:|" * len(VARIANTS))
    for part, keep in (("all", lambda s: True), ("first half", lambda s: s < half), ("second half (held out)",
                                                                                      lambda s: s >= half)):
        sel = {seed for seed, _ in both if keep(seed)}

        def rms_of(name, k):
            e = [r[1] for r in rows[name][k] if r[0] in sel]
            return np.sqrt(np.mean(np.square(e)))

        first = next(iter(VARIANTS))
        print(f"| {part} | {len(sel)} | {rms_of(first, 'suspension'):.2f} | {rms_of(first, 'longitudinal'):.2f} | "
              + " | ".join(f"{rms_of(n, 'fused'):.2f}" for n in VARIANTS) + " |")
    print(f"\nvehest defaults: the fused value is further from the truth than the better input on {len(worse)} of "
          f"{len(per_trip)} trips (by at most {max(worse, default=0):.2f} points)")


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
