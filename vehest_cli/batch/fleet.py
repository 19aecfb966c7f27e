"""Fleet tables written after a batch: ``fleet.parquet`` (one row per trip) and
``mass_history.parquet`` (per vehicle, trips in time order, with changes flagged), both
readable with pandas and DuckDB, written atomically.

A **payload change** is a step between consecutive successful trips of a vehicle larger than
both ``min_change_kg`` (50 kg) and 3 sigma of the two estimates; an **overload** is a trip
whose 95 % interval lies entirely above the configured limit (``--overload-kg``, or
``vehicle.max_total_mass_kg`` in the config).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.tripfile import atomic_write_bytes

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


def history_frame(fleet, overload_kg: float | None, min_change_kg: float = 50.0):
    import pandas as pd

    ok = fleet[(fleet["status"] == "ok") & fleet["total_mass_kg"].notna()].copy()
    out = []
    for vehicle, g in ok.groupby("vehicle", sort=True):
        g = g.sort_values(["start", "trip"])
        prev = None
        for _, r in g.iterrows():
            flags = []
            change = None
            if prev is not None:
                change = float(r["total_mass_kg"] - prev["total_mass_kg"])
                sigma = float(np.hypot(r["total_mass_std_kg"], prev["total_mass_std_kg"]))
                if abs(change) > max(min_change_kg, 3 * sigma):
                    flags.append("payload_change")
            if overload_kg is not None and r["total_mass_low_kg"] > overload_kg:
                flags.append("overload")
            out.append({"vehicle": vehicle, "start": r["start"], "trip": r["trip"],
                        "total_mass_kg": r["total_mass_kg"], "total_mass_std_kg": r["total_mass_std_kg"],
                        "change_kg": change, "flags": ",".join(flags)})
            prev = r
    return pd.DataFrame(out, columns=["vehicle", "start", "trip", "total_mass_kg", "total_mass_std_kg", "change_kg",
                                      "flags"])


def write_fleet(out_dir: Path, rows: list[dict], overload_kg: float | None) -> tuple[Path, Path]:
    fleet = fleet_frame(rows)
    p1, p2 = Path(out_dir) / "fleet.parquet", Path(out_dir) / "mass_history.parquet"
    _write_parquet(fleet, p1)
    _write_parquet(history_frame(fleet, overload_kg), p2)
    return p1, p2
