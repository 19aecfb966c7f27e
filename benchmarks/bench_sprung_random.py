"""Sprung-mass accuracy and interval coverage on randomised vehicles (issue 17).

    python benchmarks/bench_sprung_random.py [--trips N] [--workers 2]

Trips from ``benchmarks/sprung_random_trips.py``: 36 full-car trips, each its own vehicle (Altima
or light truck, suspension values +-20 %, loads to 1.3x nominal on springs whose rate grows with
the load), terrain, speed and sensors.  Every estimator runs twice on each, with the same
datasheet (rates with a 3 % tolerance error):

* ``linear``: the rates taken as constant, the paper's plain assumption and the previous
  release's only option (the baseline);
* ``law``: the rated loads and the load exponent in the config (``models/springs.py``): each
  estimator reruns at the rates its own answer implies, and the interval carries the rate's
  uncertainty.

Per estimator and variant: error mean, sd and worst [% of the true sprung mass], and the share
of 95 % intervals that hold the truth, on the 12 tuning trips and on the 24 held-out ones.
The tuning trips also give each estimator's model floor (the relative error its own interval
does not explain, ``sqrt(mean(e^2 - s^2))``), whose effect on the held-out coverage is shown.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.sprung_random_trips import N_TUNE, run_all  # noqa: E402

ESTIMATORS = [{"pc_ml": {"p": "auto"}}, {"pc_ml": {"order": 4, "p": "auto"}}, {"exact_ml": {"order": 4}},
              {"rls": {}}, {"rtls": {}}, {"ekf": {}}]


def run_trip(seed: int) -> list[dict]:
    from benchmarks.sprung_random_trips import trip
    from vehest_cli.config import config_from_dict
    from vehest_cli.pipeline import run_config

    table, truth, drawn = trip(seed)
    m_true = truth["masses"]["sprung_kg"]
    rows = []
    for variant in ("linear", "law"):
        spec = dict(drawn["spec"])
        if variant == "linear":
            for k in ("spring_rated_load_front_n", "spring_rated_load_rear_n", "spring_load_exponent"):
                spec.pop(k)
        cfg = config_from_dict({"vehicle": spec, "pipeline": [{"prefilter": {}}] + ESTIMATORS})
        t0 = time.perf_counter()
        results = run_config(table, cfg).results
        dt = time.perf_counter() - t0
        for key, res in results.items():
            if res.quantity != "sprung_mass":
                continue
            rows.append({"seed": seed, "variant": variant, "estimator": key, "truth": m_true, "value": res.value,
                         "std": res.std, "flags": [str(f) for f in res.flags], "preset": drawn["preset"],
                         "terrain": drawn["terrain"], "exponent": drawn["exponent"], "seconds": dt,
                         "iterations": res.details.get("springs", {}).get("iterations"),
                         **_interval_parts(res)})
    return rows


def _interval_parts(res) -> dict:
    """The terms of the reported interval (``steps/sprung.py`` ``at_operating_point``): the fit's
    own std, the rate tolerance, the load amplification and the shipped model floor, so that a
    floor can be measured on the tuning trips without the one it replaces."""
    sp = res.details.get("springs", {})
    return {"fit_std": sp.get("fit_std_kg"), "rate_sd": sp.get("rate_sd", 0.0),
            "amp": sp.get("amplification", 1.0), "shipped_floor": res.details.get("model_floor", 0.0)}


def _std_with_floor(r: dict, floor: float) -> float | None:
    """The interval's std with ``floor`` in place of the shipped floor."""
    if r["fit_std"] is None:
        return r["std"]
    return r["amp"] * float(np.sqrt(r["fit_std"] ** 2 + (r["rate_sd"] ** 2 + floor ** 2) * r["value"] ** 2))


def stats(rows: list[dict], floor: float | None = None) -> dict:
    got = [r for r in rows if r["value"] is not None]
    if not got:
        return {"n": len(rows), "estimated": 0}
    e = np.array([(r["value"] - r["truth"]) / r["truth"] for r in got])
    with_std = [r for r in got if r["std"] is not None]
    cov = None
    if with_std:
        cov = float(np.mean([abs(r["value"] - r["truth"]) <= 1.96 * (r["std"] if floor is None
                                                                     else _std_with_floor(r, floor))
                             for r in with_std]))
    return {"n": len(rows), "estimated": len(got), "mean": 100 * e.mean(), "sd": 100 * e.std(ddof=1) if e.size > 1
            else 0.0, "max": 100 * np.abs(e).max(), "coverage": cov, "with_std": len(with_std)}


def model_floor(rows: list[dict]) -> float:
    """The relative error the intervals without a floor do not explain on these trips,
    ``sqrt(mean(e^2 / a^2 - (s_fit / m)^2 - s_rate^2))`` with the load amplification ``a``: the
    value ``MODEL_FLOOR`` in ``steps/sprung.py`` is the larger of this and the fusion
    benchmark's."""
    got = [r for r in rows if r["value"] is not None and r["std"] is not None]
    if not got:
        return float("nan")
    ex = []
    for r in got:
        e = (r["value"] - r["truth"]) / r["value"]
        if r["fit_std"] is None:
            ex.append(e ** 2 - (r["std"] / r["value"]) ** 2)
        else:
            ex.append(e ** 2 / r["amp"] ** 2 - (r["fit_std"] / r["value"]) ** 2 - r["rate_sd"] ** 2)
    return float(np.sqrt(max(0.0, np.mean(ex))))


def _fmt(s: dict) -> str:
    if not s.get("estimated"):
        return f"{s['n']} | 0 | - | - | - | -"
    cov = "-" if s["coverage"] is None else f"{100 * s['coverage']:.0f} % ({s['with_std']})"
    return f"{s['n']} | {s['estimated']} | {s['mean']:+.2f} | {s['sd']:.2f} | {s['max']:.2f} | {cov}"


def main() -> None:
    rows, seconds, a = run_all(run_trip)
    print(f"{a.trips} randomised trips ({N_TUNE} tuning, {a.trips - N_TUNE} held out), "
          f"{seconds:.0f} s on {a.workers} workers")
    secs = {v: np.mean([r["seconds"] for r in rows if r["variant"] == v]) for v in ("linear", "law")}
    print(f"pipeline time per trip: linear {secs['linear']:.1f} s, law {secs['law']:.1f} s "
          f"(ratio {secs['law'] / secs['linear']:.2f})\n")
    keys = list(dict.fromkeys(r["estimator"] for r in rows))
    print("| estimator | springs | trips | group | estimated | error mean % | error sd % | worst % | 95 % coverage "
          "(with std) | shipped floor % | floor from tuning % | held-out coverage with it |")
    print("|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for key in keys:
        for variant in ("linear", "law"):
            part = [r for r in rows if r["estimator"] == key and r["variant"] == variant]
            tune = [r for r in part if r["seed"] < N_TUNE]
            held = [r for r in part if r["seed"] >= N_TUNE]
            floor = model_floor(tune)
            s_t, s_h = stats(tune), stats(held)
            s_f = stats(held, floor if np.isfinite(floor) else 0.0)
            cov_f = "-" if s_f.get("coverage") is None else f"{100 * s_f['coverage']:.0f} %"
            fl = "-" if not np.isfinite(floor) else f"{100 * floor:.1f}"
            shipped = next((r["shipped_floor"] for r in part if r["fit_std"] is not None), None)
            sh = "-" if shipped is None else f"{100 * shipped:.1f}"
            print(f"| {key} | {variant} | {_fmt(s_t).split(' | ')[0]} | tuning | " + " | ".join(_fmt(s_t).split(" | ")[1:])
                  + " | | | |")
            print(f"| {key} | {variant} | {_fmt(s_h).split(' | ')[0]} | held out | "
                  + " | ".join(_fmt(s_h).split(" | ")[1:]) + f" | {sh} | {fl} | {cov_f} |")
    print("\nHeld-out error mean % by preset and load exponent (law / linear):\n")
    print("| estimator | altima | light_truck | exponent < 0.25 | exponent >= 0.25 |")
    print("|---|---|---|---|---|")
    for key in keys:
        cells = []
        for sel in (lambda r: r["preset"] == "altima", lambda r: r["preset"] == "light_truck",
                    lambda r: r["exponent"] < 0.25, lambda r: r["exponent"] >= 0.25):
            out = []
            for variant in ("law", "linear"):
                part = [r for r in rows if r["estimator"] == key and r["variant"] == variant and r["seed"] >= N_TUNE
                        and sel(r) and r["value"] is not None]
                out.append(f"{100 * np.mean([(r['value'] - r['truth']) / r['truth'] for r in part]):+.1f}"
                           if part else "-")
            cells.append(" / ".join(out))
        print(f"| {key} | " + " | ".join(cells) + " |")
    flags: dict[str, int] = {}
    for r in rows:
        for f in r["flags"]:
            flags[f"{r['variant']}:{f}"] = flags.get(f"{r['variant']}:{f}", 0) + 1
    print(f"\nflags raised: {flags or 'none'}")


if __name__ == "__main__":
    main()
