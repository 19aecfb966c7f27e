"""Longitudinal total-mass accuracy: physical (config; with the constant force; with the body's
pitch taken out of the grade too, the step's default) vs calibrated vs hybrid force model.

    python benchmarks/bench_longitudinal_accuracy.py

Trips: ``benchmarks/longitudinal_trips.py`` (a 1300 kg car, payloads 90-375 kg, grades to
6 %, stops, turns, CAN delays, a +4 % torque gain error; 6 calibration trips, 30 test trips on
other routes).  Each test trip goes through the pipeline's own steps (derive, select, RLS with
the default 600 s memory); the calibrated and hybrid models are fitted on the calibration
trips only (``vehest calibrate-longitudinal``'s code path).  Per model: the final error, its
mean and standard deviation over trips, the mean 95 % half-width and the fraction of trips
whose true mass lies inside it (coverage), the R^2 of the mass traces across load cases
(trace points after 5 minutes of selected driving), and how many trips were flagged.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.longitudinal_trips import build_all, load  # noqa: E402


def main() -> None:
    from vehest_cli.config import load_config
    from vehest_cli.longitudinal.estimator import LongitudinalEstimator
    from vehest_cli.longitudinal.calibrate import calibrate, trip_for_calibration
    from vehest_cli.longitudinal.force_model import ForceModel, Uncertainty, components, physical_model
    from vehest_cli.longitudinal.selection import select
    from vehest_cli.longitudinal.signals import derive, powertrain
    from vehest_cli.steps.longitudinal import LongitudinalOptions, constant_force_ridge

    t0 = time.perf_counter()
    names = build_all()
    print(f"trips ready in {time.perf_counter() - t0:.0f} s")
    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "default.yaml")
    st = LongitudinalOptions()
    pt = powertrain(cfg.vehicle.params())
    prepared, pitched = {}, {}
    pitch = cfg.vehicle.pitch_per_accel() or 0.0  # the step's pitch_correction (physical model only)
    for name in names:
        trip, truth = load(name)
        sig = derive(trip.columns, 100.0, pt, st.lowpass_hz, st.grade_lowpass_hz, st.rate_hz)
        prepared[name] = (sig, select(sig, st.rules()), truth["masses"]["total_kg"], truth["duration_s"])
        if name.startswith("test"):
            sig = derive(trip.columns, 100.0, pt, st.lowpass_hz, st.grade_lowpass_hz, st.rate_hz, pitch_per_accel=pitch)
            pitched[name] = (sig, select(sig, st.rules()), truth["masses"]["total_kg"], truth["duration_s"])
    cal = [n for n in names if n.startswith("cal")]
    test = [n for n in names if n.startswith("test")]
    kw = {"memory_s": st.memory_s, "hac_lag_s": st.hac_lag_s, "report_s": st.report_s}
    t1 = time.perf_counter()
    fit = calibrate([trip_for_calibration(n, prepared[n][2], prepared[n][0], prepared[n][1]) for n in cal],
                    True, (10, 5, 2), kw)
    t_cal = time.perf_counter() - t1
    net = fit.pop("network")
    fit.pop("probe_X")
    models = {
        "physical (config)": physical_model(pt, Uncertainty(), True),
        "physical, constant force estimated": physical_model(pt, Uncertainty(), True),
        "physical, constant force estimated, body pitch out of the grade (vehest's default)":
            physical_model(pt, Uncertainty(), True),
        "calibrated": ForceModel("calibrated", np.array(list(fit["calibrated"]["theta"].values())), None,
                                 fit["calibrated"]["model_rel_sd"], None, "bench",
                                 fit["calibrated"]["residual_ratio"]),
        "hybrid": ForceModel("hybrid", np.array(list(fit["hybrid"]["theta"].values())), None,
                             fit["hybrid"]["model_rel_sd"], net, "bench", fit["hybrid"]["residual_ratio"]),
    }
    rows = []
    sel_min = [prepared[n][1].kept_s / 60 for n in test]
    dur_min = [prepared[n][3] / 60 for n in test]
    rules = {}
    for n in test:
        for k, v in prepared[n][1].removed.items():
            rules.setdefault(k, []).append(v)
    for label, fm in models.items():
        err, half, inside, flagged, tr_err, tr_true = [], [], [], 0, [], []
        err10, half10, inside10 = [], [], []
        for n in test:
            sig, sel, mass, _ = (pitched if "pitch" in label else prepared)[n]
            est = LongitudinalEstimator(fm, st.memory_s, st.report_s, st.hac_lag_s, st.min_selected_s,
                                        st.max_relative_std, st.max_residual_ratio)
            z = components(sig, fm)
            if "constant force" in label:  # as the step does
                est.offset_ridge = constant_force_ridge(est, z, sel.keep, sig, learnt=False)
            res = est.run(sig.t, z, sig.fs_hz, exclude=~sel.keep)
            m, sd = res.trace_value[-1], res.trace_std[-1]
            err.append(m - mass)
            half.append(1.96 * sd)
            inside.append(abs(m - mass) <= 1.96 * sd)
            flagged += bool(res.flags)
            t10 = _time_at_selected(sig.t, sel.keep, 600.0, sig.fs_hz)
            if t10 <= sig.t[-1] and (res.trace_t >= t10).any():  # the estimate at 10 min of selected driving
                j = int(np.argmax(res.trace_t >= t10))
                err10.append(res.trace_value[j] - mass)
                half10.append(1.96 * res.trace_std[j])
                inside10.append(abs(err10[-1]) <= half10[-1])
            # trace points after 5 minutes of selected driving
            late = res.trace_t >= _time_at_selected(sig.t, sel.keep, 300.0, sig.fs_hz)
            tr_err += list(res.trace_value[late] - mass)
            tr_true += [mass] * int(late.sum())
        err, tr_err, tr_true = np.array(err), np.array(tr_err), np.array(tr_true)
        r2 = 1 - np.sum(tr_err ** 2) / np.sum((tr_true - tr_true.mean()) ** 2)
        rows.append((label, err.mean(), err.std(ddof=1), np.sqrt(np.mean(err ** 2)), np.abs(err).max(),
                     np.mean(half), np.mean(inside), r2, flagged, len(err10), np.std(err10, ddof=1),
                     np.mean(half10), np.mean(inside10)))
    print(f"\n{len(test)} test trips ({np.mean(dur_min):.0f} min each on average, {np.min(sel_min):.1f}-"
          f"{np.max(sel_min):.1f} min selected), {len(cal)} calibration trips (calibration + leave-one-trip-out "
          f"cross-validation {t_cal:.0f} s); true total mass {min(prepared[n][2] for n in test):.0f}-"
          f"{max(prepared[n][2] for n in test):.0f} kg\n")
    print("Final estimate (end of trip):\n")
    print("| force model | mean error kg | error sd kg | rms kg | worst kg | mean 95 % half-width kg | coverage | "
          "R^2 of traces | trips flagged |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r[0]} | {r[1]:+.1f} | {r[2]:.1f} | {r[3]:.1f} | {r[4]:.0f} | {r[5]:.0f} | {100 * r[6]:.0f} % | "
              f"{r[7]:.2f} | {r[8]} |")
    print(f"\nAt 10 minutes of selected driving ({rows[0][9]} of the {len(test)} trips get that far):\n")
    print("| force model | error sd kg | mean 95 % half-width kg | coverage |")
    print("|---|---:|---:|---:|")
    for r in rows:
        print(f"| {r[0]} | {r[10]:.1f} | {r[11]:.0f} | {100 * r[12]:.0f} % |")
    print("\nCross-validation on the calibration trips (leave one out): "
          + ", ".join(f"{k} rms {fit[k]['cv_rms_error_kg']:.1f} kg, model std {100 * fit[k]['model_rel_sd']:.2f} %"
                      for k in ("calibrated", "hybrid")))
    th = fit["calibrated"]["theta"]
    print("Calibrated parameters: " + ", ".join(f"{k} {v:.4g}" for k, v in th.items()))
    print("\nSelection (mean over test trips, fraction of the trip each rule marks; rules overlap): "
          + ", ".join(f"{k} {100 * np.mean(v):.0f} %" for k, v in rules.items())
          + f"; kept {100 * np.mean([prepared[n][1].kept_fraction for n in test]):.0f} %")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


def _time_at_selected(t, keep, seconds, fs):
    idx = np.flatnonzero(keep)
    k = int(seconds * fs)
    return t[idx[k]] if idx.size > k else t[-1] + 1


if __name__ == "__main__":
    main()
