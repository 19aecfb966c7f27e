"""Sprung-mass accuracy on the simulator's full car: 3 terrains x 3 masses, and a pitch-heavy trip.

Per estimator and model order: final error [%] and the time after which the estimate stays
within 10 % of the truth.  Targets (issue 4): PC-ML (2nd order) and exact ML within 5 % on
every terrain and mass; 4th-order PC-ML within 2 % on the pitch-heavy trip (30 cm bumps)
where the 2nd order is visibly worse.  The baseline in the same run is RLS with the paper's
nominal tuning.

    python benchmarks/bench_sprung_accuracy.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.sprung_trips import accuracy_trips, pitch_mild_trip, pitch_trip  # noqa: E402
from vehest_cli.config import config_from_dict  # noqa: E402
from vehest_cli.pipeline import run_config  # noqa: E402

ESTIMATORS = [{"estimator": "pc_ml", "p": 3, "check_order": False}, {"estimator": "pc_ml", "p": "auto"},
              {"estimator": "pc_ml", "order": 4, "p": "auto"}, {"estimator": "exact_ml"},
              {"estimator": "exact_ml", "order": 4}, {"estimator": "rls"}, {"estimator": "rtls"},
              {"estimator": "ekf"}, {"estimator": "ukf"}]
LABELS = ["pc_ml p=3", "pc_ml p=auto", "pc_ml_pitch p=auto", "exact_ml", "exact_ml_pitch", "rls", "rtls", "ekf", "ukf"]


def within_time(res, truth, band=0.10):
    m = res.trace_value
    if m.size == 0:
        return None
    out = np.abs(m - truth) > band * truth
    if not out.any():
        return float(res.trace_t[0])
    last = int(np.flatnonzero(out)[-1])
    return float(res.trace_t[last + 1]) if last + 1 < m.size else None


def run(trip, truth):
    cfg = config_from_dict({"vehicle": {"preset": "altima"}, "pipeline": [{"prefilter": {}}] + ESTIMATORS})
    return list(run_config(trip, cfg).results.values())


def main() -> None:
    rows = []
    t0 = time.perf_counter()
    for terrain, mass, trip, truth in accuracy_trips():
        m_true = truth["masses"]["sprung_kg"]
        for label, res in zip(LABELS, run(trip, truth)):
            err = None if res.value is None else 100 * (res.value - m_true) / m_true
            rows.append((terrain, mass, label, err, within_time(res, m_true), truth["duration_s"]))
    print(f"9 trips (3 terrains x 3 sprung masses), {time.perf_counter() - t0:.0f} s\n")
    print("Final error [%] (time to stay within 10 % [s])\n")
    header = "| estimator | " + " | ".join(f"{t} {m:.0f}" for t in ("smooth", "dirt_gravel", "rough")
                                          for m in (1150, 1296, 1600)) + " | worst abs % |"
    print(header)
    print("|---" * (header.count("|") - 1) + "|")
    for label in LABELS:
        cells, worst = [], 0.0
        for terrain in ("smooth", "dirt_gravel", "rough"):
            for mass in (1150.0, 1296.0, 1600.0):
                r = next(x for x in rows if x[0] == terrain and x[1] == mass and x[2] == label)
                if r[3] is None:
                    cells.append("no estimate")
                    worst = float("inf")
                else:
                    cells.append(f"{r[3]:+.1f} ({'-' if r[4] is None else f'{r[4]:.0f}'})")
                    worst = max(worst, abs(r[3]))
        print(f"| {label} | " + " | ".join(cells) + f" | {worst:.1f} |")

    for title, (trip, truth) in (
            ("30 cm x 3 m bumps every 60 m at 20 km/h (wheels lift off)", pitch_trip()),
            ("30 cm x 8 m bumps every 150 m at 15 km/h (no lift-off)", pitch_mild_trip())):
        m_true = truth["masses"]["sprung_kg"]
        pitch = np.degrees(np.nanmax(np.abs(np.cumsum(np.nan_to_num(trip.columns["pitch_rate"])) / 100.0)))
        print(f"\nPitch-heavy trip: {title} ({truth['duration_s']:.0f} s, peak body pitch about {pitch:.1f} deg, "
              f"lift-off {100 * truth['lift_off_fraction']:.1f} % of the time)\n")
        print("| estimator | final error % | within 10 % after s |")
        print("|---|---:|---:|")
        for label, res in zip(LABELS, run(trip, truth)):
            err = "no estimate" if res.value is None else f"{100 * (res.value - m_true) / m_true:+.1f}"
            w = within_time(res, m_true)
            print(f"| {label} | {err} | {'-' if w is None else f'{w:.0f}'} |")


if __name__ == "__main__":
    main()
