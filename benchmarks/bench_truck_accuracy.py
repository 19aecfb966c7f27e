"""Heavy-truck total-mass accuracy on J1939 (issue 16): 30 simulated trips of 20-60 minutes.

    python benchmarks/bench_truck_accuracy.py [--trips N]

Trips: ``benchmarks/truck_trips.py`` (a 4x2 tractor with a 3-axle semitrailer, gross 15-44 t,
motorway, rural and urban driving, grades to 6 %, wind, a torque-map error of the truck's
own form, tyres warming up, fuel burn; a payload change at a stop on a third of them), each
read from its candump log through ``configs/j1939-truck.yaml``.  All trips are of one truck (its
torque-map bias and tyre radius the same on every trip); the estimator knows the
``tractor_semitrailer`` preset, and, in the ``calibrated`` rows, a calibration on 6 other trips
of this truck of known mass (``calibrate-longitudinal``'s fit).

Grade sources: ``imu+gnss`` (the IMU's grade with its offset measured against GNSS), ``imu``
(accel_x from VDC2: the paper's plain method), ``gnss`` (altitude from
VDS, ``longitudinal/grade.py``), ``joint`` (the grade an unknown of each 200 m of road, estimated
with the mass), ``joint_rls`` (grade and mass by Vahidi et al.'s 2005 two-forgetting RLS, the
published method: the baseline for ``joint``), ``flat`` (the grade taken as zero: what a truck without either
gives).  Per grade source, on the trips without a payload change (error against the mean true mass)
and on those with one (error against the mass at the end, since the estimator forgets):
error mean, sd and maximum [% of the true mass], 95 % interval coverage, median time from
the trip start until the estimate stays within 5 % of the truth; and how many payload changes
the segment test found (``longitudinal/segments.py``), with its false alarms.  Baselines in the same run:
the paper's plain method with the IMU, the grade taken as zero, and the weight the truck
itself reports (CVW, on the trips whose truck sends it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.truck_trips import CAL_SEED0, N_CAL, N_TRIPS, build_all, load  # noqa: E402


def _converge_s(t, values, truth_at) -> float | None:
    """The first time after which the estimate stays within 5 % of the truth (None: never)."""
    ok = np.abs(values - truth_at) <= 0.05 * truth_at
    if not ok.size or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[bad[-1] + 1]) if bad.size else float(t[0])


SOURCES = {"imu+gnss": "accel_x+altitude", "imu": "accel_x", "gnss": "altitude", "joint": "joint",
           "joint_rls": "joint_rls", "flat": "flat"}


def calibrated_model(cal_names: list[str], source: str, vehicle, options):
    """``vehest calibrate-longitudinal``'s fit (no hybrid network) on the calibration trips of this
    truck, whose true masses are known, with the grade from ``source``."""
    from vehest_cli.longitudinal.calibrate import calibrate, trip_for_calibration
    from vehest_cli.longitudinal.force_model import ForceModel
    from vehest_cli.longitudinal.selection import select
    from vehest_cli.longitudinal.signals import derive, powertrain

    pt = powertrain(vehicle.params())
    trips = []
    for name in cal_names:
        trip, truth = load(name)
        sig = derive(trip.columns, trip.rate_hz, pt, options.lowpass_hz, options.grade_lowpass_hz, options.rate_hz,
                     grade=source)
        trips.append(trip_for_calibration(name, truth["gross_kg_mean"], sig, select(sig, options.rules())))
    kw = {"memory_s": options.memory_s, "hac_lag_s": options.hac_lag_s, "report_s": options.report_s}
    fit = calibrate(trips, False, (10, 5, 2), kw)
    c = fit["calibrated"]
    return ForceModel("calibrated", np.array(list(c["theta"].values())), None, c["model_rel_sd"], None, "bench",
                      c["residual_ratio"]), c


def run_variant(trip, truth, variant: str, vehicle, options, model=None) -> dict:
    from vehest_cli.steps.longitudinal import run_longitudinal

    cols = dict(trip.columns)
    st = options.model_copy(update={"grade": SOURCES[variant.split(",")[0].split(" ")[0]],
                                    "estimate_offset": "fixed force model" not in variant})
    models = {"longitudinal": model} if model is not None else None
    res = run_longitudinal(cols, trip.rate_hz, vehicle, st, models)["longitudinal"]
    mass_grid = np.asarray(truth["mass_grid_kg"])
    t_grid = np.arange(mass_grid.size, dtype=float)
    changed = bool(truth["payload_changes"])
    target = float(mass_grid[-1]) if changed else float(truth["gross_kg_mean"])
    segs = res.details.get("mass_segments") or []
    out = {"value": res.value, "std": res.std, "target": target, "changed": changed, "flags": list(res.flags),
           "detected": any(g["payload_change"] for g in segs), "segments": len(segs)}
    if changed:
        out["true_change"] = sum(c["change_kg"] for c in truth["payload_changes"])
        found = [g["change_kg"] for g in segs if g["payload_change"]]
        out["found_change"] = sum(found) if found else None
    if res.value is not None:
        out["err_pct"] = 100 * (res.value - target) / target
        out["covered"] = abs(res.value - target) <= 1.96 * res.std
        truth_at = np.interp(res.trace_t, t_grid, mass_grid)
        ok = np.isfinite(res.trace_value)
        out["t5_s"] = _converge_s(res.trace_t[ok], res.trace_value[ok], truth_at[ok]) if ok.any() else None
    return out


def summarise(rows: list[dict]) -> dict:
    vals = [r for r in rows if r.get("err_pct") is not None]
    if not vals:
        return {"n": len(rows), "estimated": 0}
    e = np.array([r["err_pct"] for r in vals])
    t5 = [r["t5_s"] for r in vals if r.get("t5_s") is not None]
    return {"n": len(rows), "estimated": len(vals), "mean": float(e.mean()), "sd": float(e.std(ddof=1)) if e.size > 1 else 0.0,
            "max": float(np.abs(e).max()), "coverage": float(np.mean([r["covered"] for r in vals])),
            "t5_median_s": float(np.median(t5)) if t5 else None, "converged_5pct": len(t5)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trips", type=int, default=N_TRIPS)
    a = ap.parse_args()
    from vehest_cli.config import load_config
    from vehest_cli.steps.longitudinal import LongitudinalOptions

    t0 = time.perf_counter()
    names = build_all(a.trips, n_cal=N_CAL)
    cal = [n for n in names if int(n.split("_")[1]) >= CAL_SEED0]
    names = [n for n in names if n not in cal]
    print(f"{len(names)} test trips and {len(cal)} calibration trips of the same truck ready in "
          f"{time.perf_counter() - t0:.0f} s")
    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "j1939-truck.yaml")
    options = LongitudinalOptions()
    results: dict[str, list[dict]] = {"imu+gnss": [], "imu": [], "gnss": [], "joint": [], "joint_rls": [], "flat": [],
                                      "imu+gnss calibrated": [], "gnss calibrated": [],
                                      "imu+gnss, fixed force model": [], "imu, fixed force model": [],
                                      "gnss, fixed force model": []}
    t_cal = time.perf_counter()
    models = {}
    for variant in ("imu+gnss calibrated", "gnss calibrated"):
        models[variant], c = calibrated_model(cal, SOURCES[variant.split(" ")[0]], cfg.vehicle, options)
        print(f"{variant}: cross-validated rms {c['cv_rms_error_kg']:.0f} kg, model std {100 * c['model_rel_sd']:.2f} %, "
              "theta " + ", ".join(f"{k} {v:.4g}" for k, v in c["theta"].items()))
    print(f"calibration: {time.perf_counter() - t_cal:.0f} s")
    reported = []
    t1 = time.perf_counter()
    for name in names:
        trip, truth = load(name)
        for variant in results:
            results[variant].append(run_variant(trip, truth, variant, cfg.vehicle, options, models.get(variant)))
        if "vehicle_weight_reported" in trip.columns:
            w = trip.columns["vehicle_weight_reported"]
            w = w[np.isfinite(w)]
            if w.size and not truth["payload_changes"]:
                reported.append(100 * (np.median(w) - truth["gross_kg_mean"]) / truth["gross_kg_mean"])
    t_est = time.perf_counter() - t1
    print(f"estimation: {t_est:.1f} s for {len(names)} trips x {len(results)} grade sources\n")
    print("| grade source | trips | payload change | estimated | error mean % | error sd % | max abs % | "
          "95 % coverage | median t within 5 % s |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for variant, rows in results.items():
        for changed in (False, True):
            part = [r for r in rows if r["changed"] == changed]
            if not part:
                continue
            s = summarise(part)
            if not s.get("estimated"):
                print(f"| {variant} | {s['n']} | {'yes' if changed else 'no'} | 0 | - | - | - | - | - |")
                continue
            t5 = f"{s['t5_median_s']:.0f} ({s['converged_5pct']}/{s['estimated']})" if s["t5_median_s"] else "-"
            print(f"| {variant} | {s['n']} | {'yes' if changed else 'no'} | {s['estimated']} | {s['mean']:+.2f} | "
                  f"{s['sd']:.2f} | {s['max']:.2f} | {100 * s['coverage']:.0f} % | {t5} |")
    if reported:
        r = np.array(reported)
        print(f"| reported weight (CVW) | {r.size} | no | {r.size} | {r.mean():+.2f} | {r.std(ddof=1):.2f} | "
              f"{np.abs(r).max():.2f} | - | - |")
    print("\n| grade source | payload changes detected | false alarms (trips without a change) | "
          "change error median kg |")
    print("|---|---:|---:|---:|")
    for variant, rows in results.items():
        ch = [r for r in rows if r["changed"]]
        no = [r for r in rows if not r["changed"]]
        det = sum(r["detected"] for r in ch)
        fa = sum(r["detected"] for r in no)
        errs = [abs(r["found_change"] - r["true_change"]) for r in ch if r.get("found_change") is not None]
        print(f"| {variant} | {det}/{len(ch)} | {fa}/{len(no)} | {np.median(errs):.0f} |" if errs else
              f"| {variant} | {det}/{len(ch)} | {fa}/{len(no)} | - |")
    flags: dict[str, int] = {}
    for rows in results.values():
        for r in rows:
            for f in r["flags"]:
                flags[str(f)] = flags.get(str(f), 0) + 1
    print(f"\nflags raised: {flags or 'none'}")


if __name__ == "__main__":
    main()
