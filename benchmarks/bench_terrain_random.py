"""Terrain classification that has to generalise (issue 17): held-out vehicles, road
realisations and speeds, on terrain families, against the paper's plain pipeline.

    python benchmarks/bench_terrain_random.py            # the set the features were chosen on
    python benchmarks/bench_terrain_random.py --fresh    # new vehicles and roads (looked at for a few choices since)
    python benchmarks/bench_terrain_random.py --unseen   # a third set, scored once with the final chain
    python benchmarks/bench_terrain_random.py --variant ideal   # the same with part of the chain ideal
    python benchmarks/bench_terrain_random.py --shipped-only    # without the paper's pipeline (diagnosis only)
    python benchmarks/bench_terrain_random.py --shipped-only --told-own   # the inverse told each car's own quarter car

Trips (cached in benchmarks/.cache/terrain_random): 4 vehicles (Altima and BMW 325 presets,
each with spring, damper, tyre and masses drawn +-20 %, half of them with the wheel
accelerometers on a bracket resonating at 150-400 Hz, accelerometer noise 0.02-0.1 m/s^2) x 3
road realisations (seeds).  Each trip drives the five trained terrains and grass (untrained),
each twice: once at a "training" speed (4, 9, 16 or 25 m/s) and once at a "held-out" speed
(6, 12, 20 or 29 m/s), 140 m per patch.  The roads are terrain *families* (``sim/road.py``
FAMILIES: roughness level, waviness, stone size, cobble pitch, cracks, ruts drawn per patch;
a third of the patches contain a stretch of a neighbouring surface).  The estimator is told the
preset's nominal quarter car only.

Protocols, the classifier frozen before its held-out trip is scored:

* held-out vehicle and realisation: for each (vehicle v, seed r), train on the trips of the
  other vehicles *and* other seeds, test on trip (v, r), all speeds;
* held-out speeds: the same folds, trained on training-speed patches only, tested on the
  held-out-speed patches.

Two pipelines on exactly the same data: the shipped chain (``vehest train-terrain``'s
defaults: four wheels, 8 m segments, impulse removal, left-right coherence with speed
augmentation, level augmentation (copies through a 3 dB-sd unknown gain), the novelty gate, the continuity prior along the road: ``terrain/continuity.py``,
one surface change per 250 m) and the paper's plain pipeline (one wheel, 4 m segments, impulse
removal, PCA to 10, RBF SVM, 65 % threshold, no novelty gate, each segment on its own), both on
the fixed spatial band.  "shipped chain, each segment" is the shipped classifier without the
continuity prior (``change_m: 0``).  A test trip's every classified segment is labelled, as
``vehest classify`` would (those straddling two patches too: they carry the prior along), and
the scores count the segments inside one patch.  Each fold's training also reports its own cross-validation, grouped by vehicle
as ``train-terrain`` groups it by labels.csv's ``group`` column, beside the held-out score it
should predict.

Each class's correct share comes with a 95 % interval from a bootstrap over the class's
patches (``class_share``): whole patches go wrong together, and with 24 patches of a class per
protocol one patch moves the share by about 4 points.

The coherence bands, the augmentation factors, the level augmentation's 3 dB and the band's
lower edge were chosen looking at the default set's held-out scores; ``--fresh`` draws four
other vehicles and three other road realisations (other seeds), which was looked at to confirm
some of those choices (the level copies, the band's edge: docs/benchmarks.md); ``--unseen``
draws a third set (seed offset 100), scored once, with the chain as it was shipped then.

``--variant``: the same draws with one part of the measurement chain taken out, in its own
cache: ``ideal_sensors`` (no noise, no bias, rigid mounts), ``linear_dampers`` (symmetric,
no knee), ``ideal`` (both), ``dlpf`` (each wheel accelerometer low-passed at 200 Hz, as a
MEMS sensor's digital filter does, before the bus samples it at 500 Hz).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

REPO = Path(__file__).resolve().parents[1]
FRESH = "--fresh" in sys.argv
# --unseen: a third set, drawn in the sixteenth session and scored once with the chain as shipped then
# (the fresh set had been looked at for several choices by then)
UNSEEN = "--unseen" in sys.argv and not FRESH
# --variant NAME: the same vehicles and roads with part of the measurement chain made ideal
# (a diagnosis of where the accuracy goes, bench_terrain_ceiling.py being the road side alone)
VARIANTS = ("ideal_sensors", "linear_dampers", "ideal", "dlpf")
VARIANT = sys.argv[sys.argv.index("--variant") + 1] if "--variant" in sys.argv else None
if VARIANT is not None and VARIANT not in VARIANTS:
    sys.exit(f"--variant: one of {', '.join(VARIANTS)}")
CACHE = REPO / "benchmarks" / ".cache" / ("terrain_random" + ("_fresh" if FRESH else "_unseen" if UNSEEN else "")
                                          + (f"_{VARIANT}" if VARIANT else ""))
# --told-own: the inverse told each trip's own quarter car instead of the preset's (a diagnosis of
# what a per-trip calibration of the quarter car could gain at most)
TOLD_OWN = "--told-own" in sys.argv
SEED_OFFSET = 50 if FRESH else 100 if UNSEEN else 0  # vehicle and road draws of the fresh and unseen sets
TRAINED = ("smooth_asphalt", "rough_asphalt", "gravel", "brick", "dirt_road")
UNTRAINED = "grass"
TRAIN_SPEEDS = (4.0, 9.0, 16.0, 25.0)
HELD_SPEEDS = (6.0, 12.0, 20.0, 29.0)
VEHICLES = 4
SEEDS = 3


def vehicle(v: int) -> dict:
    rng = np.random.default_rng(700 + v + SEED_OFFSET)
    name = "altima" if v % 2 == 0 else "bmw325"
    from vehest_cli.sim.vehicle import preset

    base = preset(name)
    over = {k: getattr(base, k) * float(rng.uniform(0.8, 1.2))
            for k in ("spring_front_npm", "spring_rear_npm", "damper_front_comp", "damper_front_reb",
                      "damper_rear_comp", "damper_rear_reb", "tyre_stiffness_npm", "unsprung_front_kg",
                      "unsprung_rear_kg")}
    sensors = {"accel_noise": float(rng.uniform(0.02, 0.1)), "accel_bias": 0.1}
    if v >= VEHICLES // 2:
        sensors.update(mount_resonance_hz=float(rng.uniform(150, 400)), mount_q=float(rng.uniform(4, 12)))
    if VARIANT in ("linear_dampers", "ideal"):  # symmetric, no blow-off knee
        for axle in ("front", "rear"):
            over[f"damper_{axle}_comp"] = over[f"damper_{axle}_reb"] = 0.5 * (over[f"damper_{axle}_comp"]
                                                                              + over[f"damper_{axle}_reb"])
        over["damper_high_ratio"] = 1.0
    if VARIANT in ("ideal_sensors", "ideal"):  # no noise, no bias, rigid mounts
        sensors = {"accel_noise": 0.0, "accel_bias": 0.0}
    if VARIANT == "dlpf":  # every wheel accelerometer with a 200 Hz low-pass before the bus samples it at 500 Hz
        sensors["accel_lowpass_hz"] = 200.0
    return {"preset": name, "sprung_mass_kg": base.sprung_mass_kg * float(rng.uniform(0.85, 1.2)), "overrides": over,
            "sensors": sensors}


def own_quarter_car(qc, scen: dict):
    """The preset's quarter car scaled by the vehicle's drawn ratios (front and rear averaged)."""
    from dataclasses import replace

    from vehest_cli.sim.vehicle import preset

    base, over = preset(scen["preset"]), scen["overrides"]

    def ratio(*keys):
        return float(np.mean([over[k] / getattr(base, k) for k in keys]))

    return replace(qc, sprung_kg=qc.sprung_kg * scen["sprung_mass_kg"] / base.sprung_mass_kg,
                   unsprung_kg=qc.unsprung_kg * ratio("unsprung_front_kg", "unsprung_rear_kg"),
                   spring_npm=qc.spring_npm * ratio("spring_front_npm", "spring_rear_npm"),
                   damper_nspm=qc.damper_nspm * ratio("damper_front_comp", "damper_front_reb", "damper_rear_comp",
                                                      "damper_rear_reb"),
                   tyre_npm=qc.tyre_npm * ratio("tyre_stiffness_npm"))


def scenario(v: int, r: int) -> dict:
    rng = np.random.default_rng(9000 + 100 * v + r + 7 * SEED_OFFSET)
    patches = [(t, float(rng.choice(TRAIN_SPEEDS))) for t in (*TRAINED, UNTRAINED)] + \
              [(t, float(rng.choice(HELD_SPEEDS))) for t in (*TRAINED, UNTRAINED)]
    order = rng.permutation(len(patches))
    route = [{"terrain": patches[i][0], "length_m": 140.0, "speed_kmh": patches[i][1] * 3.6} for i in order]
    veh = vehicle(v)
    return {"name": f"v{v}_r{r}", "vehicle": {k: veh[k] for k in ("preset", "sprung_mass_kg", "overrides")},
            "route": route, "sensors": veh["sensors"], "terrain_families": True,
            "messages": ["SUSP_ACCEL", "VEHICLE_CCVS", "WHEEL_SPEEDS", "IMU_DATA"], "physics_hz": 1000,
            "seed": 40_000 + 10 * r + 1000 * SEED_OFFSET}  # the road's seed: the same realisation number, the same road family draw


def build(args) -> str:
    import yaml

    from vehest_cli.sim.scenario import run_scenario

    v, r = args
    name = f"v{v}_r{r}"
    d = CACHE / name
    if (d / "done").exists():
        return name
    d.mkdir(parents=True, exist_ok=True)
    (d / "s.yaml").write_text(yaml.safe_dump(scenario(v, r)))
    files = run_scenario(d / "s.yaml", d)
    truth = json.loads(next(f for f in files if f.suffix == ".json").read_text())
    blf = next(f for f in files if f.suffix == ".blf")
    speeds = {i: seg["speed_kmh"] / 3.6 for i, seg in enumerate(truth["scenario"]["route"])}
    with open(d / "labels.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "t_start", "t_end", "label"])
        for i, seg in enumerate(truth["terrain_segments"]):
            w.writerow([blf.name, round(seg["t_start_front"], 3), round(seg["t_end_front"], 3), seg["label"]])
    (d / "speeds.json").write_text(json.dumps([speeds[i] for i in range(len(speeds))]))
    (d / "done").write_text("")
    return name


def features(name: str, settings: dict) -> dict:
    """Every classified segment of one trip under one pipeline's settings, in road order: X,
    labels ("" where a segment straddles two patches), speeds, which patch (training or
    held-out speed) each began in and its number on the route, its start and end and its place
    in the trip's segment list (what its chain along the road follows from), as ``vehest
    classify`` would see the trip."""
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import read_channels
    from vehest_cli.terrain.features import FeatureSettings, band_for
    from vehest_cli.terrain.labels import label_of, read_labels
    from vehest_cli.terrain.model import usable_hz
    from vehest_cli.terrain.trip import ImpulseSettings, analyse, quarter_car
    from vehest_cli.vehicles import VehicleConfig

    import yaml

    d = CACHE / name
    scen = yaml.safe_load((d / "s.yaml").read_text())["vehicle"]
    told = VehicleConfig(preset=scen["preset"])
    cfg = load_config(REPO / "configs" / "default.yaml")
    rows = read_labels(d)
    (log, rs), = rows.items()
    cols, rate, source = read_channels(d / log, cfg, settings["channels"], 500.0)
    lo, hi = band_for(usable_hz(rate, source, 0.35), 33.0, settings["segment_m"])
    fs = FeatureSettings(settings["segment_m"], 0.0, 0.02, 12, lo, hi, 2.0, 33.0, coherence=settings["coherence"],
                         coherence_layout=settings.get("coherence_layout", 1))
    qc = quarter_car(told)
    if TOLD_OWN:  # diagnosis: the inverse told this vehicle's own quarter car (the preset's scaled by its draws)
        qc = own_quarter_car(qc, scen)
    tt = analyse(cols, rate, qc, fs, ImpulseSettings(enabled=True), settings["channels"],
                 copy_factors=settings["augment"] if fs.coherence else ())
    speeds = json.loads((d / "speeds.json").read_text())
    X, y, v, held, x, x_end, pos, patch = [], [], [], [], [], [], [], []
    faster = {f: [] for f in tt.coherence_at}  # the speed copies' coherence, as train-terrain makes it
    k = 0
    for at, (t0, t1, x0, x1, vel, reason) in enumerate(tt.info):
        if reason:
            continue
        lab = label_of(rs, t0, t1)
        seg = next((i for i, r_ in enumerate(rs) if r_.start <= t0 < r_.end), len(rs) - 1)
        X.append(tt.X[k])
        for f, rows_f in faster.items():
            rows_f.append(tt.coherence_at[f][k])
        y.append("" if lab is None else lab)
        v.append(vel)
        held.append(speeds[seg] in HELD_SPEEDS)
        patch.append(seg)
        x.append(x0)
        x_end.append(x1)
        pos.append(at)
        k += 1
    return {"X": np.array(X), "y": np.array(y, dtype=object), "speed": np.array(v), "held": np.array(held),
            "x": np.array(x), "x_end": np.array(x_end), "at": np.array(pos), "settings": fs,
            "patch": np.array(patch),
            "vehicle": int(name[1:].split("_")[0]), "faster": {f: np.array(c) for f, c in faster.items()}}


def _shipped():
    from vehest_cli.terrain.settings import TrainSettings

    ts = TrainSettings()
    return {"channels": ts.channels, "segment_m": ts.segment_m, "novelty": ts.novelty_quantile,
            "coherence": ts.coherence, "coherence_layout": ts.coherence_layout, "augment": ts.speed_augment,
            "change_m": ts.change_m,
            "level_db": ts.level_augment_db, "level_copies": ts.level_copies, "n_components": ts.n_components}


PIPELINES = {
    "shipped chain": _shipped(),
    "paper plain": {"channels": ["accel_z_fl"], "segment_m": 4.0, "novelty": None, "coherence": False, "augment": [],
                    "change_m": 0.0, "level_db": 0.0, "level_copies": 0, "n_components": 10},
}
if "--shipped-only" in sys.argv:  # a diagnosis run: the paper's pipeline left out (its figures need the full run)
    del PIPELINES["paper plain"]


def _road(t: dict, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and chains of the segments ``m`` of trip ``t``, as ``vehest classify`` chains them
    (``continuity.road_chains``): a chain also ends where a segment outside ``m`` lay between
    two of them."""
    from vehest_cli.terrain.continuity import road_chains

    return t["x"][m], road_chains(t["at"][m], t["x"][m], t["x_end"][m])


def fit_predict(args):
    """One fold: train on ``train`` (grouped cross-validation by vehicle, as train-terrain's),
    score ``test``; ``(truth, labels, speeds, cross-validated correct of the training, each
    segment's own labels)``: ``labels`` after the continuity prior of ``change_m`` along the
    test trip's road (and, for the cross-validation, along each training trip's)."""
    from vehest_cli.terrain.classifier import label, train as fit
    from vehest_cli.terrain.continuity import smooth
    from vehest_cli.terrain.training import training_copies

    train, test, held_out_speeds, novelty, augment, change_m, level_db, n_level, n_components = args
    # trained and cross-validated on labelled segments; a test trip's every segment is classified
    def mask_train(t):
        m = (t["y"] != "") & (t["y"] != UNTRAINED)
        return m & ~t["held"] if held_out_speeds else m

    mask_test = (lambda t: t["held"]) if held_out_speeds else (lambda t: np.ones(t["y"].size, bool))
    X = np.concatenate([t["X"][mask_train(t)] for t in train])
    y = np.concatenate([t["y"][mask_train(t)] for t in train])
    v = np.concatenate([t["speed"][mask_train(t)] for t in train])
    g = np.concatenate([np.full(mask_train(t).sum(), t["vehicle"]) for t in train])
    roads = [_road(t, mask_train(t)) for t in train]
    rx = np.concatenate([r[0] for r in roads])
    rc = np.concatenate([r[1] + 1_000_000 * i for i, r in enumerate(roads)])
    faster = {f: np.concatenate([t["faster"][f][mask_train(t)] for t in train]) for f in train[0]["faster"]}
    copies, n_speed = training_copies(X, v, train[0]["settings"], augment, level_db, n_level, faster)
    gated, search, proba, nov = fit(X, y, g, n_components, 5, novelty_quantile=novelty, copies=copies, threshold=0.65,
                                       gate_copies=n_speed)
    cv_labels, _ = label(smooth(proba, rx, rc, change_m), search.classes_, 0.65, nov if novelty else None)
    m = mask_test(test)
    Xt = test["X"][m]
    P, nt = gated.predict_proba(Xt), (gated.novelty(Xt) if novelty else None)
    own, _ = label(P, gated.classes_, 0.65, nt)
    tx, tc = _road(test, m)
    labels, best = label(smooth(P, tx, tc, change_m), gated.classes_, 0.65, nt)
    return test["y"][m], labels, test["speed"][m], float(np.mean(cv_labels == y)), own, best, nt, test["patch"][m]


def class_share(truth, pred, patch, c: str, draws: int = 2000) -> tuple[float, float, float]:
    """Share of class ``c``'s segments labelled ``c``, and its 95 % interval by a bootstrap over
    the class's patches (a patch's segments are not independent draws: whole patches go wrong
    together, so the patch is the unit of resampling)."""
    sel = truth == c
    ids, inv = np.unique(patch[sel], return_inverse=True)
    right = np.bincount(inv, weights=(pred[sel] == c).astype(float), minlength=ids.size)
    total = np.bincount(inv, minlength=ids.size).astype(float)
    pick = np.random.default_rng(0).integers(0, ids.size, (draws, ids.size))
    boot = right[pick].sum(axis=1) / total[pick].sum(axis=1)
    return float(right.sum() / total.sum()), float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))


def score(truth, pred) -> dict:
    trained = (truth != UNTRAINED) & (truth != "")
    t, p = truth[trained], pred[trained]
    correct = float(np.mean(t == p)) if t.size else float("nan")
    unknown = float(np.mean(p == "unknown")) if t.size else float("nan")
    labelled = p != "unknown"
    of_lab = float(np.mean(t[labelled] == p[labelled])) if labelled.any() else float("nan")
    grass = pred[truth == UNTRAINED]
    return {"n": int(t.size), "correct": correct, "unknown": unknown, "of_labelled": of_lab,
            "grass_unknown": float(np.mean(grass == "unknown")) if grass.size else float("nan")}


def main() -> None:
    t0 = time.perf_counter()
    pairs = [(v, r) for v in range(VEHICLES) for r in range(SEEDS)]
    with ProcessPoolExecutor(2) as pool:
        names = list(pool.map(build, pairs))
        t1 = time.perf_counter()
        feats = {}
        for pname, settings in PIPELINES.items():
            feats[pname] = dict(zip(names, pool.map(features, names, [settings] * len(names))))
    t2 = time.perf_counter()
    print(f"{len(names)} trips ({VEHICLES} vehicles x {SEEDS} road realisations) built in {t1 - t0:.0f} s, "
          f"features in {t2 - t1:.0f} s\n")
    results, cv_pred, sweeps, patches = {}, {}, {}, {}
    with ProcessPoolExecutor(2) as pool:
        for pname, settings in PIPELINES.items():
            F = feats[pname]
            for proto in ("held-out vehicle+realisation", "held-out speeds"):
                jobs = [([F[f"v{a}_r{b}"] for a, b in pairs if a != v and b != r], F[f"v{v}_r{r}"],
                         proto == "held-out speeds", settings["novelty"], settings["augment"], settings["change_m"],
                         settings["level_db"], settings["level_copies"], settings["n_components"])
                        for v, r in pairs]
                out = list(pool.map(fit_predict, jobs))
                truth, speed, veh = (np.concatenate(x) for x in ([o[0] for o in out], [o[2] for o in out],
                                                                  [np.full(o[0].size, v) for o, (v, _r) in zip(out, pairs)]))
                results[(pname, proto)] = (truth, np.concatenate([o[1] for o in out]), speed, veh)
                # each segment's patch, numbered across the trips (the bootstrap's unit)
                patches[(pname, proto)] = np.concatenate([o[7] + 1000 * i for i, o in enumerate(out)])
                sweeps[(pname, proto)] = (np.concatenate([o[5] for o in out]),
                                          None if out[0][6] is None else np.concatenate([o[6] for o in out]))
                cv_pred[(pname, proto)] = float(np.mean([o[3] for o in out]))
                if settings["change_m"]:  # the same classifier, each segment on its own (no continuity prior)
                    results[(f"{pname}, each segment", proto)] = (truth, np.concatenate([o[4] for o in out]), speed, veh)
                    cv_pred[(f"{pname}, each segment", proto)] = float("nan")
                    patches[(f"{pname}, each segment", proto)] = patches[(pname, proto)]
    print(f"{'fresh set' if FRESH else 'unseen set' if UNSEEN else 'default set'}{f', variant {VARIANT}' if VARIANT else ''}; training and scoring: {time.perf_counter() - t2:.0f} s\n")
    print("| pipeline | protocol | segments | correct | unknown | of labelled correct | grass unknown | worst class "
          "| training's grouped CV |")
    print("|---|---|---:|---:|---:|---:|---:|---|---:|")
    for (pname, proto), (truth, pred, _, _) in results.items():
        s = score(truth, pred)
        per = {c: class_share(truth, pred, patches[(pname, proto)], c) for c in TRAINED if (truth == c).any()}
        worst = min(per, key=lambda c: per[c][0])
        share, lo, hi = per[worst]
        print(f"| {pname} | {proto} | {s['n']} | {100 * s['correct']:.1f} % | {100 * s['unknown']:.1f} % | "
              f"{100 * s['of_labelled']:.1f} % | {100 * s['grass_unknown']:.0f} % | {worst} {100 * share:.0f} % "
              f"[{100 * lo:.0f}-{100 * hi:.0f}] | "
              + ("- |" if np.isnan(cv_pred[(pname, proto)]) else f"{100 * cv_pred[(pname, proto)]:.1f} % |"))
    print("\nwhat the trained classes are taken for (share of each class's segments; the three largest per row)\n")
    print("| pipeline | protocol | " + " | ".join(TRAINED) + " |")
    print("|---|---|" + "---|" * len(TRAINED))
    for (pname, proto), (truth, pred, _, _) in results.items():
        cells = []
        for c in TRAINED:
            wrong = pred[(truth == c) & (pred != c)]
            names, counts = np.unique(wrong, return_counts=True)
            top = sorted(zip(counts, names), reverse=True)[:3]
            cells.append(", ".join(f"{n} {100 * k / max((truth == c).sum(), 1):.0f} %" for k, n in top) or "-")
        print(f"| {pname} | {proto} | " + " | ".join(cells) + " |")
    print("\nif the gates were stricter (diagnosis: the best probability after the prior below a threshold, "
          "or the novelty distance above a fraction of the gate's, made unknown): correct / unknown / "
          "of labelled correct / grass unknown\n")
    thresholds, gates = (0.65, 0.8, 0.9, 0.95, 0.98), (1.0, 0.8, 0.6)
    print("| pipeline | protocol | novelty gate | " + " | ".join(f"p >= {th:g}" for th in thresholds) + " |")
    print("|---|---|---|" + "---|" * len(thresholds))
    for key, (best, nov) in sweeps.items():
        truth, pred = results[key][:2]
        for gate in (gates if nov is not None else (None,)):
            cells = []
            for th in thresholds:
                strict = np.where((best < th) | ((nov > gate) if nov is not None else False), "unknown", pred)
                sc = score(truth, strict)
                cells.append(f"{100 * sc['correct']:.1f} / {100 * sc['unknown']:.1f} / {100 * sc['of_labelled']:.1f} "
                             f"/ {100 * sc['grass_unknown']:.0f}")
            print(f"| {key[0]} | {key[1]} | {'-' if gate is None else f'{gate:g}'} | " + " | ".join(cells) + " |")
    for proto in ("held-out vehicle+realisation", "held-out speeds"):
        cols = [k for k in results if k[1] == proto]
        print(f"\n{proto}: correct per class, per speed and per vehicle\n")
        print("| | " + " | ".join(k[0] for k in cols) + " |")
        print("|---|" + "---:|" * len(cols))
        groups = [(f"class {c}", lambda t, s, v, c=c: t == c) for c in TRAINED]
        speeds = sorted(set(np.round(np.concatenate([results[k][2] for k in cols])).astype(int)))
        groups += [(f"speed {sp} m/s", lambda t, s, v, sp=sp: (np.round(s) == sp) & (t != UNTRAINED) & (t != ""))
                   for sp in speeds]
        groups += [(f"vehicle {v}", lambda t, s, v_, v=v: (v_ == v) & (t != UNTRAINED) & (t != ""))
                   for v in range(VEHICLES)]
        # each class at each patch speed (the route's nominal speeds; a segment's own speed rounded to the nearest)
        nominal = np.array(HELD_SPEEDS if proto == "held-out speeds" else sorted(TRAIN_SPEEDS + HELD_SPEEDS))
        def at_speed(c, sp):
            return lambda t, s, v: (t == c) & (nominal[np.argmin(np.abs(s[:, None] - nominal[None, :]), axis=1)] == sp)

        groups += [(f"{c} at {sp:g} m/s", at_speed(c, sp)) for c in TRAINED for sp in nominal]
        for gname, sel in groups:
            cells = []
            for k in cols:
                truth, pred, sp, veh = results[k]
                m = sel(truth, sp, veh)
                if gname.startswith("class ") and m.any():  # with its 95 % interval over the class's patches
                    share, lo, hi = class_share(truth, pred, patches[k], gname[6:])
                    cells.append(f"{100 * share:.0f} % [{100 * lo:.0f}-{100 * hi:.0f}] ({m.sum()})")
                else:
                    cells.append(f"{100 * np.mean(pred[m] == truth[m]):.0f} % ({m.sum()})" if m.any() else "-")
            if any(c != "-" for c in cells):
                print(f"| {gname} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
