"""Fleet tables written after a batch: ``fleet.parquet`` (one row per trip) and
``mass_history.parquet`` (per vehicle, trips in time order, with changes flagged), both
readable with pandas and DuckDB, written atomically.

``mass_history`` has a row per trip, or per *segment* of a trip that stopped long enough to
load (``mass_segments`` in its summary: the mass estimated again after each long stop).  A
**payload change** is a step between consecutive rows of a vehicle: within a trip, the
segments' own test (``longitudinal/segments.py``); between trips, larger than both
``min_change_kg`` (50 kg) and 3 sigma of the two estimates.  An **overload** is a row whose
95 % interval lies entirely above the vehicle's limit (``--overload-kg`` for every trip, else
``vehicle.max_gross_kg`` of the config the trip was estimated with, kept in its row).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.tripfile import atomic_write_bytes
from ..report.fleet import finite_or_none

ORDER = ["vehicle", "trip", "source", "start", "duration_s", "distance_m", "total_mass_kg", "total_mass_std_kg",
         "total_mass_low_kg", "total_mass_high_kg", "mass_flags", "status", "error", "log_sha256", "seconds"]


def _write_parquet(df, path: Path) -> None:
    atomic_write_bytes(path, lambda tmp: df.to_parquet(tmp, index=False))


def fleet_frame(rows: list[dict]):
    import pandas as pd

    df = pd.DataFrame([{k: v for k, v in r.items() if k != "outputs"} for r in rows])
    if df.empty:
        return pd.DataFrame(columns=ORDER)
    for c in ORDER:
        if c not in df:
            df[c] = None
    rest = sorted(c for c in df.columns if c not in ORDER)
    df = df[ORDER + rest].sort_values(["vehicle", "start", "trip"], na_position="last").reset_index(drop=True)
    for c in df.columns:
        if c.endswith(("_kg", "_s", "_m")) or c.startswith("terrain_"):
            df[c] = pd.to_numeric(df[c], errors="coerce")
    return df


HISTORY = ["vehicle", "start", "trip", "segment", "segment_start_s", "total_mass_kg", "total_mass_std_kg", "change_kg",
           "limit_kg", "flags"]


def _rows_of_trip(r) -> list[dict]:
    """A trip's mass rows: one per segment when it has them, else the trip's total."""
    import json

    segs = json.loads(r["mass_segments"]) if isinstance(r.get("mass_segments"), str) else None
    segs = [x for x in segs or [] if x.get("value_kg") is not None]
    if not segs:
        return [{"segment": None, "segment_start_s": None, "total_mass_kg": r["total_mass_kg"],
                 "total_mass_std_kg": r["total_mass_std_kg"], "low": r["total_mass_low_kg"], "within": None}]
    return [{"segment": i, "segment_start_s": x["start_s"], "total_mass_kg": x["value_kg"],
             "total_mass_std_kg": x["std_kg"], "low": (x.get("interval_95_kg") or [None])[0],
             "within": (x.get("change_kg"), bool(x.get("payload_change"))) if i else None}
            for i, x in enumerate(segs)]


def history_frame(fleet, overload_kg: float | None, min_change_kg: float = 50.0):
    import pandas as pd

    ok = fleet[(fleet["status"] == "ok") & fleet["total_mass_kg"].notna()].copy()
    if "mass_segments" not in ok:
        ok["mass_segments"] = None
    out = []
    for vehicle, g in ok.groupby("vehicle", sort=True):
        g = g.sort_values(["start", "trip"])
        prev = None
        for _, r in g.iterrows():
            for row in _rows_of_trip(r):
                flags = []
                change = None
                if row["within"] is not None:  # a later segment of the same trip: its own test
                    change, changed = row["within"]
                    if changed:
                        flags.append("payload_change")
                elif prev is not None:
                    change = float(row["total_mass_kg"] - prev["total_mass_kg"])
                    sigma = float(np.hypot(row["total_mass_std_kg"], prev["total_mass_std_kg"]))
                    if abs(change) > max(min_change_kg, 3 * sigma):
                        flags.append("payload_change")
                limit = overload_kg if overload_kg is not None else finite_or_none(r.get("max_gross_kg"))
                if limit is not None and row["low"] is not None and row["low"] > limit:
                    flags.append("overload")
                out.append({"vehicle": vehicle, "start": r["start"], "trip": r["trip"], "segment": row["segment"],
                            "segment_start_s": row["segment_start_s"], "total_mass_kg": row["total_mass_kg"],
                            "total_mass_std_kg": row["total_mass_std_kg"], "change_kg": change,
                            "limit_kg": limit, "flags": ",".join(flags)})
                prev = row
    return pd.DataFrame(out, columns=HISTORY)


def write_fleet(out_dir: Path, rows: list[dict], overload_kg: float | None) -> tuple[Path, Path]:
    fleet = fleet_frame(rows)
    p1, p2 = Path(out_dir) / "fleet.parquet", Path(out_dir) / "mass_history.parquet"
    _write_parquet(fleet, p1)
    _write_parquet(history_frame(fleet, overload_kg), p2)
    return p1, p2
