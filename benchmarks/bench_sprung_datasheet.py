"""How much of the sprung-mass scatter on randomised vehicles is the datasheet's (issue 17).

    python benchmarks/bench_sprung_datasheet.py [--trips N] [--workers 2]

The 36 randomised trips of ``bench_sprung_random.py`` (``sprung_random_trips.py``), each
estimated three times with the springs' law, differing only in what the config is told:

* ``datasheet``: what that benchmark tells it: the spring rates with a 3 % tolerance error
  and the dampers' front share from axle slopes with a 5 % error each;
* ``true rates``: the drawn rates themselves, the dampers' share still the datasheet's;
* ``true rates and split``: the dampers' true share too.

Nothing else changes (dampers, tyres, unsprung masses and the springs' cubic stiffening stay
unknown to the estimator).  The mass follows the rate one for one (the base-excitation response
depends on ``k/m`` and ``c/m`` only), and a spring whose rate follows the load amplifies that by
``1/(1-e)``, so the difference between the rows is the part of the scatter no estimator can
remove without a better datasheet, and the last row is the estimator's own error on a car richer
than its model.  4th-order exact ML in every row; the shipped pitch PC-ML (``p: auto``) in the
first and last rows (its run is the slow part).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.sprung_random_trips import run_all  # noqa: E402

VARIANTS = ("datasheet", "true rates", "true rates and split")
EXACT = {"exact_ml": {"order": 4}}
PITCH_PC = {"pc_ml": {"order": 4, "p": "auto"}}


def specs(drawn: dict) -> dict[str, dict]:
    """The three vehicle configs of one trip (``VARIANTS``)."""
    over = drawn["scenario"]["vehicle"]["overrides"]
    sheet = dict(drawn["spec"])
    rates = dict(sheet, spring_front_npm=over["spring_front_npm"], spring_rear_npm=over["spring_rear_npm"])
    c_front = 0.5 * (over["damper_front_comp"] + over["damper_front_reb"])
    c_rear = 0.5 * (over["damper_rear_comp"] + over["damper_rear_reb"])
    return {"datasheet": sheet, "true rates": rates,
            "true rates and split": dict(rates, damping_front_share=c_front / (c_front + c_rear))}


def run_trip(seed: int) -> list[dict]:
    from benchmarks.sprung_random_trips import trip
    from vehest_cli.config import config_from_dict
    from vehest_cli.pipeline import run_config

    table, truth, drawn = trip(seed)
    m_true = truth["masses"]["sprung_kg"]
    over = drawn["scenario"]["vehicle"]["overrides"]
    rate_err = max(abs(drawn["spec"]["spring_front_npm"] / over["spring_front_npm"] - 1),
                   abs(drawn["spec"]["spring_rear_npm"] / over["spring_rear_npm"] - 1))
    rows = []
    for variant, spec in specs(drawn).items():
        steps = [EXACT, PITCH_PC] if variant != "true rates" else [EXACT]
        cfg = config_from_dict({"vehicle": spec, "pipeline": [{"prefilter": {}}, *steps]})
        for key, res in run_config(table, cfg).results.items():
            if res.quantity != "sprung_mass":
                continue
            rows.append({"seed": seed, "variant": variant, "estimator": key, "truth": m_true, "value": res.value,
                         "std": res.std, "flags": [str(f) for f in res.flags], "preset": drawn["preset"],
                         "terrain": drawn["terrain"], "rate_err": rate_err})
    return rows


def summary(rows: list[dict]) -> str:
    got = [r for r in rows if r["value"] is not None]
    if not got:
        return f"{len(rows)} | 0 | - | - | - | - | -"
    e = 100 * np.array([(r["value"] - r["truth"]) / r["truth"] for r in got])
    cov = [abs(r["value"] - r["truth"]) <= 1.96 * r["std"] for r in got if r["std"] is not None]
    c = f"{100 * np.mean(cov):.0f} %" if cov else "-"
    return (f"{len(rows)} | {len(got)} | {e.mean():+.2f} | {e.std(ddof=1) if e.size > 1 else 0.0:.2f} | "
            f"{np.sqrt(np.mean(e ** 2)):.2f} | {np.abs(e).max():.2f} | {c}")


def main() -> None:
    rows, seconds, a = run_all(run_trip)
    print(f"{a.trips} randomised trips, {seconds:.0f} s on {a.workers} workers\n")
    print("| estimator | config told | trips | estimated | error mean % | sd % | rms % | worst % | 95 % coverage |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    keys = list(dict.fromkeys(r["estimator"] for r in rows))
    for key in keys:
        for variant in VARIANTS:
            part = [r for r in rows if r["estimator"] == key and r["variant"] == variant]
            if part:
                print(f"| {key} | {variant} | {summary(part)} |")
    print("\nError mean % (trips) by preset, terrain and the datasheet's larger rate error, "
          "datasheet / true rates and split:\n")
    print("| estimator | group | datasheet | true rates and split |")
    print("|---|---|---:|---:|")
    groups = [(f"preset {p}", lambda r, p=p: r["preset"] == p) for p in sorted({r["preset"] for r in rows})]
    groups += [(f"terrain {t}", lambda r, t=t: r["terrain"] == t) for t in sorted({r["terrain"] for r in rows})]
    groups += [("rate error < 3 %", lambda r: r["rate_err"] < 0.03),
               ("rate error >= 3 %", lambda r: r["rate_err"] >= 0.03)]
    for key in keys:
        for gname, sel in groups:
            cells = []
            for variant in ("datasheet", "true rates and split"):
                got = [r for r in rows if r["estimator"] == key and r["variant"] == variant and sel(r)
                       and r["value"] is not None]
                e = [100 * (r["value"] - r["truth"]) / r["truth"] for r in got]
                cells.append(f"{np.mean(e):+.2f} ({len(e)})" if e else "-")
            print(f"| {key} | {gname} | " + " | ".join(cells) + " |")
    missing: dict[str, int] = {}
    for r in rows:
        if r["value"] is None:
            for f in r["flags"] or ["(no flag)"]:
                k = f"{r['estimator']}, {r['variant']}: {f}"
                missing[k] = missing.get(k, 0) + 1
    print(f"\nno estimate, by flag: {missing or 'none'}")


if __name__ == "__main__":
    main()
