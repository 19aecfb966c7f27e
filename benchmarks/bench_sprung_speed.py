"""Sprung-mass estimator speed: real-time factor (trip seconds per compute second) on a
one-hour trip at 100 Hz, PC-ML p=3 side by side with a filterpy UKF loop in the same run.

The data are the 2nd-order model's own response to a coloured random input (speed does not
depend on realism).  Targets (issue 4): PC-ML 2nd order at least 1000x real time; 4th order
at most 5x the cost of the 2nd (paper: about 4x).

    python benchmarks/bench_sprung_speed.py [--minutes 60] [--step-only]

Then the ``pc_ml`` step as the default config runs it (``p: auto`` with the zoom, 2nd and 4th
order) on the same trip, against its previous release's way in the same run: every candidate
of the order search and the zoom traced (the minimisation at every report), where now only the
one kept is (``PcMlEstimator.trace``); the answers must agree to the bit.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import signal

from vehest_cli.estimators.exact_ml import ExactMlEstimator
from vehest_cli.estimators.kalman import KalmanEstimator
from vehest_cli.estimators.pc_ml import PcMlEstimator, Prior, run_filter
from vehest_cli.models.discretize import foh
from vehest_cli.estimators.regressors import RegressorEstimator
from vehest_cli.models.base_excitation import RideGeometry, second_order


EKF_NOW = "ekf (filterpy's state, our update)"
EKF_BEFORE = "ekf, filterpy's own update (before)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--step-only", action="store_true", help="only the pc_ml step's comparison")
    a = ap.parse_args()
    fs = 100.0
    n = int(a.minutes * 60 * fs)
    geo = RideGeometry(41_800.0, 31_700.0, 2.59 * 0.38, 2.59)
    rng = np.random.default_rng(0)
    u = signal.lfilter([1], [1, -0.9], rng.normal(0, 2, n))
    A, B, C, _ = second_order(geo, 1296.0, 4000.0)
    Ad, Bd, G1 = foh(A, B, 1 / fs)
    y = run_filter(Ad, Bd, u[:, None], G1) @ C.ravel() + rng.normal(0, 0.02, n)
    t = np.arange(n) / fs
    thu = 0.3 * np.roll(u, 11)
    prior = Prior(1400.0, 700.0, 6000.0, 5500.0)
    runs = [
        ("pc_ml p=3 (2nd order)", lambda: PcMlEstimator(geo, prior, p=3).run(t, u[:, None], y, fs)),
        ("pc_ml p=3 (4th order)", lambda: PcMlEstimator(geo, prior, order=4, p=3).run(t, np.column_stack([u, thu]), y, fs)),
        ("pc_ml p=5 (2nd order)", lambda: PcMlEstimator(geo, prior, p=5).run(t, u[:, None], y, fs)),
        ("exact_ml (2nd order, 41 x 21 grid)", lambda: ExactMlEstimator(geo, prior).run(t, u[:, None], y, fs)),
        ("rls", lambda: RegressorEstimator(geo, "rls").run(t, u, y, fs)),
        ("rtls", lambda: RegressorEstimator(geo, "rtls").run(t, u, y, fs)),
        (EKF_NOW, lambda: KalmanEstimator(geo, "ekf").run(t, u, y, fs)),
        (EKF_BEFORE, lambda: filterpy_updates(lambda: KalmanEstimator(geo, "ekf").run(t, u, y, fs))),
        ("ukf (filterpy loop, baseline)", lambda: KalmanEstimator(geo, "ukf").run(t, u, y, fs)),
    ]
    print(f"{a.minutes:g} min trip at 100 Hz ({n:,} samples)\n")
    if not a.step_only:
        estimators(runs, n, fs)
    step_table(t, u, thu, y, fs, geo, prior)


def filterpy_updates(fn):
    """``fn()`` with the EKF's measurement update done by filterpy's ``ExtendedKalmanFilter.update``
    on the filter itself (the previous release's ``kalman.step``), for the comparison."""
    from vehest_cli.estimators import kalman

    def old_step(f, kind, dt, u_prev, u_k, y_k):
        if u_prev is not None:
            F, f.x = kalman.F_jacobian(f.x, dt, (u_prev, u_k), with_step=True)
            f.P = F @ f.P @ F.T + f.Q
        if y_k is not None:
            f.update(np.array([y_k]), kalman.H_jacobian, kalman.hx)

    ours, kalman.step = kalman.step, old_step
    try:
        return fn()
    finally:
        kalman.step = ours


def estimators(runs, n: int, fs: float) -> None:
    print("| estimator | compute s | x real time | final kg |")
    print("|---|---:|---:|---:|")
    times = {}
    for name, fn in runs:
        t0 = time.perf_counter()
        res = fn()
        dt = time.perf_counter() - t0
        times[name] = dt
        val = "-" if res.value is None else f"{res.value:.0f}"
        print(f"| {name} | {dt:.2f} | {n / fs / dt:.0f}x | {val} |")
    print(f"\nEKF: our scalar update {times[EKF_BEFORE] / times[EKF_NOW]:.2f}x faster than filterpy's "
          "ExtendedKalmanFilter.update in the same run")
    r = times["pc_ml p=3 (4th order)"] / times["pc_ml p=3 (2nd order)"]
    print(f"\n4th / 2nd order PC-ML cost: {r:.1f}x; PC-ML p=3 vs the filterpy UKF loop: "
          f"{times['ukf (filterpy loop, baseline)'] / times['pc_ml p=3 (2nd order)']:.0f}x faster")


def step_table(t, u, thu, y, fs: float, geo, prior) -> None:
    """The pc_ml step (``p: auto``, zoom) with its candidates traced (before) and not (now)."""
    from vehest_cli.steps import pc_ml as step
    from vehest_cli.steps.sprung import SprungInputs

    class Traced(PcMlEstimator):  # the previous release: every candidate run traced
        def run(self, *args, **kw):
            self.trace = True
            return super().run(*args, **kw)

    x = SprungInputs(t, u, thu, y, fs, None, geo, prior, None)
    n = t.size
    print("\n| pc_ml step (p: auto, zoom) | candidates traced s | kept one traced s | speed-up | x real time | "
          "same answer |")
    print("|---|---:|---:|---:|---:|---|")
    for order in (2, 4):
        got = {}
        for how, cls in (("before", Traced), ("now", PcMlEstimator)):
            step.PcMlEstimator = cls
            t0 = time.perf_counter()
            res = step.PcMlStep().estimate(x, prior, step.PcMlOptions(order=order, p="auto"))
            got[how] = (time.perf_counter() - t0, res)
        step.PcMlEstimator = PcMlEstimator
        (tb, rb), (tn, rn) = got["before"], got["now"]
        same = rb.value == rn.value and rb.std == rn.std and np.array_equal(rb.trace_value, rn.trace_value)
        print(f"| order {order}, kept p={rn.final_extras.get('pc_order', float('nan')):.0f} | {tb:.2f} | {tn:.2f} | "
              f"{tb / tn:.2f}x | {n / fs / tn:.0f}x | {'yes' if same else 'NO'} |")


if __name__ == "__main__":
    main()
