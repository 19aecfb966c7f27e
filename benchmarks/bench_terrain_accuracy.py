"""Terrain classification accuracy, speed independence and speed.

    python benchmarks/bench_terrain_accuracy.py [--segment-m 4] [--speed-only]

Train (``vehest train-terrain``'s code) on ``benchmarks/terrain_trips.py``'s training set
(speeds 3, 8, 16, 25 m/s, 1296 kg, grass left out), test on the other trips (speeds 5, 12,
20, 30 m/s, 1150 and 1600 kg, other roads): the paper's table (correct / unknown / wrong,
correct among labelled), per terrain and per speed, the untrained terrain's share called
``unknown``; with and without impulse removal.  Speed: classification (reading the log at
500 Hz included) against the trip's duration, with the same run's floor for the read (walking
the BLF and inflating it with zlib, nothing else); the same with the accelerometers read in the
trip table's pass, as ``vehest estimate`` does (``Step.reads``); training on ``sample_logs/terrain``.
``--speed-only``: the speed alone (the 19-minute trip, a model trained on the sample set).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.terrain_trips import CACHE, UNTRAINED, build_all  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def evaluate(model_dir: Path, cfg, folder: Path):
    from vehest_cli.terrain.labels import label_of, read_labels
    from vehest_cli.jobs.classify import classify_log

    import json

    rows = read_labels(folder)
    out, t_cls, t_trip = [], 0.0, 0.0
    imp = {"true": 0, "found": 0, "false": 0, "km": 0.0}
    for name, rs in sorted(rows.items()):
        speed = float(name.split("_")[0][1:])
        t0 = time.perf_counter()
        res = classify_log(folder / name, model_dir, cfg)
        t_cls += time.perf_counter() - t0
        t_trip += max(r["t_end"] for r in res.rows) if res.rows else 0.0
        for r in res.rows:
            truth = label_of(rs, r["t_start"], r["t_end"])
            if truth is not None and r["reason"] != "gap":
                out.append((truth, r["label"], speed))
        tr = json.loads((folder / name.replace(".blf", ".truth.json")).read_text())
        hits = set()
        for e in res.impulses:  # when the front wheels met it (within 2 m of travel)
            near = [i for i, ti in enumerate(tr["impulses"])
                    if e["t_start"] - 2.0 / speed - 0.05 <= ti["t_front_s"] <= e["t_end"] + 2.0 / speed + 0.05]
            hits.update(near)
            imp["false"] += not near
        imp["true"] += len(tr["impulses"])
        imp["found"] += len(hits)
        imp["km"] += res.summary["distance_m"] / 1000
    return out, t_trip / max(t_cls, 1e-9), imp


def table(results, title: str) -> None:
    from vehest_cli.terrain.classifier import scores

    res = [r for r in results if r[0] != UNTRAINED]
    s = scores([r[0] for r in res], [r[1] for r in res])
    grass = [r for r in results if r[0] == UNTRAINED]
    g_unknown = np.mean([r[1] == "unknown" for r in grass]) if grass else float("nan")
    print(f"\n{title}: {s['segments']} trained-terrain segments: {100 * s['correct']:.1f} % correct, "
          f"{100 * s['unknown']:.1f} % unknown, {100 * s['wrong']:.1f} % wrong, "
          f"{100 * s['correct_of_labelled']:.1f} % of labelled correct; untrained ({UNTRAINED}, {len(grass)} "
          f"segments): {100 * g_unknown:.0f} % unknown\n")
    print("| | segments | correct | unknown | wrong | correct of labelled |")
    print("|---|---:|---:|---:|---:|---:|")
    for key, sel in [*((f"terrain {c}", lambda r, c=c: r[0] == c) for c in sorted({r[0] for r in res})),
                     *((f"speed {v:g} m/s", lambda r, v=v: r[2] == v) for v in sorted({r[2] for r in res}))]:
        sub = [r for r in res if sel(r)]
        q = scores([r[0] for r in sub], [r[1] for r in sub])
        print(f"| {key} | {q['segments']} | {100 * q['correct']:.1f} % | {100 * q['unknown']:.1f} % | "
              f"{100 * q['wrong']:.1f} % | {100 * q['correct_of_labelled']:.1f} % |")


def inflate_floor_s(log: Path) -> float:
    """The read's floor on the same machine in the same run: the BLF walked and inflated with
    zlib, nothing decoded (``inflate_floor.py``), best of three."""
    from benchmarks.inflate_floor import main as floor

    import contextlib
    import io

    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            floor(str(log))
        best = min(best, time.perf_counter() - t0)
    return best


def speed_table(cfg, model_dir: Path) -> None:
    """Classification speed on the 19-minute trip: the read at 500 Hz and the chain (profile,
    impulses, features, classifier), best of three each, against the trip's duration."""
    from vehest_cli.jobs.classify import classify_log

    long_log = next((CACHE / "speed").glob("*.blf"))
    from vehest_cli.terrain.model import classify, load_terrain_model, trip_settings
    from vehest_cli.io.ingest import read_channels
    from vehest_cli.terrain.trip import analyse

    model = load_terrain_model(model_dir)
    classify_log(long_log, model_dir, cfg)  # warm caches
    best_read, best_cls = np.inf, np.inf
    for _ in range(3):  # the best of three: this machine is noisy
        t0 = time.perf_counter()
        cols, rate, source = read_channels(long_log, cfg, model.channels, model.rate_hz)
        t1 = time.perf_counter()
        tt = analyse(cols, rate, model.quarter_car, trip_settings(model, rate, source)[0], model.impulses,
                     model.channels)
        rows = classify(model, tt)
        t2 = time.perf_counter()
        best_read, best_cls = min(best_read, t1 - t0), min(best_cls, t2 - t1)
    dur = max(r["t_end"] for r in rows)
    print(f"\nClassification speed on a {dur / 60:.0f}-minute trip ({tt.profile.x[-1] / 1000:.1f} km, {len(rows)} "
          f"segments, four wheels; best of 3): profile, impulses, features and classifier {best_cls:.2f} s = "
          f"{dur / best_cls:.0f}x real time; with reading the accelerometers again at 500 Hz "
          f"({best_read:.2f} s) {dur / (best_cls + best_read):.0f}x")
    floor = inflate_floor_s(long_log)
    print(f"Read floor in the same run (walk + zlib inflate only): {floor:.2f} s; the read is {best_read / floor:.2f}x it")
    extra = same_pass_cost_s(long_log, cfg, model)
    print(f"In vehest estimate the accelerometers are read in the trip table's pass (Step.reads): +{extra:.3f} s over "
          f"the table alone (median of 7 alternating pairs), so the chain with its read is "
          f"{dur / (best_cls + extra):.0f}x real time")


def same_pass_cost_s(log: Path, cfg, model) -> float:
    """What reading the model's channels in the trip table's pass adds to that pass: the
    median over alternating pairs of (table and accelerometers) minus (table alone)."""
    from vehest_cli.io.ingest import ingest_log, ingest_with_reads

    reads = [(list(model.channels), model.rate_hz)]
    ingest_with_reads(log, cfg, reads)  # warm
    diffs = []
    for _ in range(7):
        t0 = time.perf_counter()
        ingest_log(log, cfg)
        t1 = time.perf_counter()
        ingest_with_reads(log, cfg, reads)
        diffs.append(time.perf_counter() - t1 - (t1 - t0))
    return max(float(np.median(diffs)), 0.0)


def main() -> None:
    from vehest_cli.config import load_config
    from vehest_cli.terrain.training import TrainSettings, train_terrain

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segment-m", type=float, default=8.0)
    ap.add_argument("--channels", default="accel_z_fl,accel_z_fr,accel_z_rl,accel_z_rr",
                    help="comma-separated wheel channels")
    ap.add_argument("--max-speed", type=float, default=33.0)
    ap.add_argument("--speed-only", action="store_true", help="only the classification speed")
    a = ap.parse_args()
    cfg = load_config(REPO / "configs" / "default.yaml")
    out = REPO / "benchmarks" / ".cache" / "terrain_models"
    if a.speed_only:
        from benchmarks.terrain_trips import SPEED_TRIP, _build

        _build(("speed", SPEED_TRIP))
        train_terrain(REPO / "sample_logs" / "terrain", cfg, out / "speed_only", TrainSettings(exclude=[UNTRAINED]))
        speed_table(cfg, out / "speed_only")
        return
    build_all()
    for impulses in (True, False):
        ts = TrainSettings(a.channels.split(","), segment_m=a.segment_m, impulses=impulses, exclude=[UNTRAINED],
                           max_speed_mps=a.max_speed)
        t0 = time.perf_counter()
        rep = train_terrain(CACHE / "train", cfg, out / f"imp{int(impulses)}", ts)
        t_train = time.perf_counter() - t0
        results, speed, imp = evaluate(out / f"imp{int(impulses)}", cfg, CACHE / "test")
        cv = rep["cv"]
        print(f"\n## segments {a.segment_m:g} m, wheels {a.channels}, impulse removal {'on' if impulses else 'off'}: trained in "
              f"{t_train:.0f} s on {rep['segments']} segments (band {rep['band_cpm'][0]:.2f}-{rep['band_cpm'][1]:.2f}"
              f" cycles/m, cross-validated {100 * cv['correct']:.1f} % correct); classification "
              f"{speed:.0f}x real time")
        table(results, "Held-out speeds and masses")
        if impulses:
            print(f"\nImpulses (a pothole and a rail crossing per trip): {imp['found']} of {imp['true']} found, "
                  f"{imp['false']} other events over {imp['km']:.1f} km ({imp['false'] / imp['km']:.1f} per km)")
    speed_table(cfg, out / "imp1")
    t0 = time.perf_counter()
    train_terrain(REPO / "sample_logs" / "terrain", cfg, out / "sample", TrainSettings(exclude=[UNTRAINED]))
    print(f"Training on sample_logs/terrain (default settings): {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
