"""The sprung-mass paper's sensitivity findings, on the simulator's full car, as figures.

* PC-ML against its prior's mean and spread (the paper's figure 10: insensitive);
* RLS and RTLS against w from 6 to 12 rad/s (figure 11), and the w best on one terrain used
  on the others (figure 12);
* EKF and UKF against the measurement-noise variance r (figure 13) and, tuned, against PC-ML
  (figure 14);
* PC-ML against its truncation order p.

Writes ``docs/figures/sensitivity_*.png`` and prints the numbers behind them.

    python benchmarks/bench_sprung_sensitivity.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.sprung_trips import TERRAINS, trip  # noqa: E402
from vehest_cli.estimators.kalman import KalmanEstimator  # noqa: E402
from vehest_cli.estimators.pc_ml import PcMlEstimator, Prior  # noqa: E402
from vehest_cli.estimators.regressors import RegressorEstimator  # noqa: E402
from vehest_cli.models.base_excitation import unsprung_inputs  # noqa: E402
from vehest_cli.steps.prefilter import PrefilterOptions  # noqa: E402
from vehest_cli.steps.sprung import condition  # noqa: E402
from vehest_cli.config import config_from_dict  # noqa: E402

FIG = Path(__file__).resolve().parents[1] / "docs" / "figures"
SEEDS = {"smooth": 1, "dirt_gravel": 11, "rough": 21}


def inputs(terrain: str):
    tr, truth = trip(terrain, TERRAINS[terrain], 1296.0, SEEDS[terrain])
    vehicle = config_from_dict({"vehicle": {"preset": "altima"}}).vehicle
    geo, prior = vehicle.ride_geometry(), vehicle.ride_prior()
    t, acc = condition(tr.columns, 100.0, PrefilterOptions())
    zu, _ = unsprung_inputs(geo, acc["accel_z_fl"], acc["accel_z_fr"], acc["accel_z_rl"], acc["accel_z_rr"])
    return geo, prior, t, zu, acc["accel_z_body"], truth["masses"]["sprung_kg"]


def panel(ax, results, truth, title):
    for label, r in results:
        ax.plot(r.trace_t, r.trace_value, label=label, lw=1.2)
    ax.axhline(truth, color="k", ls="--", lw=1)
    for f in (0.9, 1.1):
        ax.axhline(truth * f, color="k", ls=":", lw=0.8)
    ax.set_ylim(truth * 0.6, truth * 1.4)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("sprung mass [kg]")
    ax.legend(fontsize=7)


def err(r, truth):
    return "no estimate" if r.value is None else f"{100 * (r.value - truth) / truth:+.1f} %"


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    FIG.mkdir(parents=True, exist_ok=True)
    data = {k: inputs(k) for k in TERRAINS}
    geo, prior, t, zu, y, m = data["dirt_gravel"]

    # figure 10: PC-ML prior mean and spread
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    means = [(lab, PcMlEstimator(geo, Prior(mm, 700, prior.damping_mean, prior.damping_spread), p=5).run(t, zu[:, None], y, 100))
             for lab, mm in (("mean 1100", 1100.0), ("mean 1400", 1400.0), ("mean 1700", 1700.0))]
    spreads = [(lab, PcMlEstimator(geo, Prior(1400, sp, prior.damping_mean, prior.damping_spread), p=5).run(t, zu[:, None], y, 100))
               for lab, sp in (("spread 500", 500.0), ("spread 700", 700.0), ("spread 1000", 1000.0))]
    panel(axes[0], means, m, "PC-ML (p=5): prior mean, spread 700 kg")
    panel(axes[1], spreads, m, "PC-ML (p=5): prior spread, mean 1400 kg")
    fig.tight_layout()
    fig.savefig(FIG / "sensitivity_pc_prior.png", dpi=110)
    print("PC-ML prior (dirt/gravel, 1296 kg):", "; ".join(f"{lab}: {err(r, m)}" for lab, r in means + spreads))

    # figure 11-12: RLS / RTLS against w, and the best w of one terrain on the others
    ws = (6.0, 8.0, 10.0, 12.0)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    table = {}
    for ax, method in zip(axes, ("rls", "rtls")):
        runs = [(f"w = {w:g}", RegressorEstimator(geo, method, w_radps=w).run(t, zu, y, 100)) for w in ws]
        panel(ax, runs, m, f"{method.upper()} on dirt/gravel: w [rad/s]")
        for terrain, (g2, p2, t2, zu2, y2, m2) in data.items():
            for w in ws:
                r = RegressorEstimator(g2, method, w_radps=w).run(t2, zu2, y2, 100)
                table[(method, terrain, w)] = None if r.value is None else 100 * (r.value - m2) / m2
    fig.tight_layout()
    fig.savefig(FIG / "sensitivity_regressors_w.png", dpi=110)
    print("\n| method | terrain | " + " | ".join(f"w={w:g}" for w in ws) + " |")
    print("|---|---|" + "---:|" * len(ws))
    for method in ("rls", "rtls"):
        for terrain in data:
            cells = ["-" if table[(method, terrain, w)] is None else f"{table[(method, terrain, w)]:+.1f}" for w in ws]
            print(f"| {method} | {terrain} | " + " | ".join(cells) + " |")
    for method in ("rls", "rtls"):
        best = min(ws, key=lambda w: abs(table[(method, "rough", w)] or 1e9))
        others = ", ".join(f"{tr}: {table[(method, tr, best)]:+.1f} %" for tr in data if tr != "rough"
                           if table[(method, tr, best)] is not None)
        print(f"{method}: best w on rough = {best:g} rad/s ({table[(method, 'rough', best)]:+.1f} %); on the others: {others}")

    # figure 13-14: EKF / UKF against r, and tuned against PC-ML
    rs = (0.02, 0.2, 2.0)
    n = int(150 * 100)
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    kal = {}
    for ax, kind in zip(axes[:2], ("ekf", "ukf")):
        runs = [(f"r = {r:g}", KalmanEstimator(geo, kind, prior.mass_mean, prior.damping_mean, r_m2ps4=r)
                 .run(t[:n], zu[:n], y[:n], 100)) for r in rs]
        panel(ax, runs, m, f"{kind.upper()} on dirt/gravel (150 s): measurement noise r")
        kal[kind] = runs
    print("\nEKF/UKF (dirt/gravel, first 150 s):", "; ".join(f"{k} {lab}: {err(r, m)}" for k, runs in kal.items()
                                                           for lab, r in runs))
    best_r = min(rs, key=lambda r: abs((dict(kal["ekf"])[f"r = {r:g}"].value or 1e9) - m))
    tuned = [("PC-ML p=7", PcMlEstimator(geo, prior, p=7).run(t[:n], zu[:n, None], y[:n], 100)),
             (f"EKF r={best_r:g}", KalmanEstimator(geo, "ekf", prior.mass_mean, prior.damping_mean, r_m2ps4=best_r)
              .run(t[:n], zu[:n], y[:n], 100)),
             (f"UKF r={best_r:g}", KalmanEstimator(geo, "ukf", prior.mass_mean, prior.damping_mean, r_m2ps4=best_r)
              .run(t[:n], zu[:n], y[:n], 100))]
    panel(axes[2], tuned, m, "tuned filters against PC-ML")
    fig.tight_layout()
    fig.savefig(FIG / "sensitivity_kalman_r.png", dpi=110)
    print("tuned:", "; ".join(f"{lab}: {err(r, m)}" for lab, r in tuned))

    # PC truncation order
    print("\n| terrain | p=3 | p=5 | p=7 | p=9 |")
    print("|---|---:|---:|---:|---:|")
    fig, ax = plt.subplots(figsize=(5, 3.4))
    for terrain, (g2, p2, t2, zu2, y2, m2) in data.items():
        vals = [PcMlEstimator(g2, p2, p=p).run(t2, zu2[:, None], y2, 100).value for p in (3, 5, 7, 9)]
        print(f"| {terrain} | " + " | ".join("-" if v is None else f"{100 * (v - m2) / m2:+.1f} %" for v in vals) + " |")
        ax.plot([3, 5, 7, 9], [np.nan if v is None else v for v in vals], "o-", label=terrain)
    ax.axhline(1296.0, color="k", ls="--", lw=1)
    ax.set_xlabel("PC order p")
    ax.set_ylabel("final estimate [kg]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(FIG / "sensitivity_pc_order.png", dpi=110)


if __name__ == "__main__":
    main()
