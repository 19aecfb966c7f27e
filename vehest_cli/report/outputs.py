"""Per-trip outputs: ``summary.json`` and ``traces.csv`` (DESIGN.md section 2), written atomically.

``summary.json`` (schema ``vehest.summary/1``)::

    {"schema": "vehest.summary/1",
     "trip": {"source", "sha256", "start", "duration_s", "distance_m"},
     "estimates": {"<estimator>": {"quantity": "sprung_mass", "value_kg", "std_kg", "converged",
                                   "time_to_converge_s", "excitation", "insufficient_excitation",
                                   "damping_nspm", "notes": [...]},
                   "longitudinal": {"quantity": "total_mass", "value_kg", "std_kg", ...,
                                    "interval_95_kg": [lo, hi], "selected_s", "flags": [...],
                                    "uncertainty_kg": {"noise", "force_model", "calibration",
                                                       "autocorrelation_inflation"},
                                    "residual_ratio", "halves_kg": [first, second],
                                    "selection": {"kept_fraction", "kept_s",
                                                  "removed_fraction": {rule: fraction},
                                                  "rules_not_applied": [...]}}},
     "mass": {"total_kg", "std_kg", "method"},
     "terrain": null | {"segments", "fractions": {label: fraction}, "impulses", "model",
                 "channel", "rate_hz", "distance_m", "notes"},
     "warnings": [...]}

``traces.csv``: long format, one row per (time, estimator): ``t, estimator, quantity, value,
std, damping``.  ``terrain.csv``: ``t_start, t_end, x_start_m, x_end_m, label, probability,
reason`` (reason: why a segment is ``unknown``: low_probability, speed, gap); ``impulses.csv``:
``t_start, t_end, x_start_m, x_end_m, peak_to_peak_m, ratio``.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from ..estimators.base import EstimateResult
from ..io.tripfile import atomic_write_bytes

SCHEMA = "vehest.summary/1"


def trip_info(cols: dict, meta: dict) -> dict:
    t = np.asarray(cols["t"])
    dist = None
    if "speed" in cols:
        v = np.nan_to_num(np.asarray(cols["speed"], float))
        dist = float(np.sum(v) * (t[1] - t[0])) if t.size > 1 else 0.0
    return {"source": meta.get("source"), "sha256": meta.get("sha256"), "start": meta.get("start_utc"),
            "duration_s": float(t[-1] - t[0]) if t.size else 0.0, "distance_m": dist}


def mass_summary(results: dict[str, EstimateResult], unsprung_kg: float) -> dict:
    """Total mass from the best-supported sprung estimate plus the configured unsprung mass
    (the full fusion of all methods comes with the trip report)."""
    order = ["pc_ml_pitch", "pc_ml", "exact_ml_pitch", "exact_ml", "ekf", "ukf", "rls", "rtls",
             "longitudinal_hybrid", "longitudinal"]
    for name in order + [k for k in results if k not in order]:
        r = results.get(name)
        if r is not None and r.value is not None:
            if r.quantity == "total_mass":
                return {"total_kg": r.value, "std_kg": r.std, "method": f"{name} (longitudinal dynamics)"}
            return {"total_kg": r.value + unsprung_kg, "std_kg": r.std,
                    "method": f"{name} sprung mass + {unsprung_kg:g} kg configured unsprung mass"}
    return {"total_kg": None, "std_kg": None, "method": "none: no estimator produced a value"}


def summary(cols: dict, meta: dict, results: dict[str, EstimateResult], unsprung_kg: float,
            warnings: list[str], terrain: dict | None = None) -> dict:
    return {"schema": SCHEMA, "trip": trip_info(cols, meta),
            "estimates": {k: r.summary() for k, r in results.items()},
            "mass": mass_summary(results, unsprung_kg), "terrain": terrain, "warnings": list(warnings)}


TERRAIN_COLUMNS = ["t_start", "t_end", "x_start_m", "x_end_m", "label", "probability", "reason"]
IMPULSE_COLUMNS = ["t_start", "t_end", "x_start_m", "x_end_m", "peak_to_peak_m", "ratio"]


def write_terrain(out_dir: Path, terrain) -> list[Path]:
    """``terrain.csv`` (one row per segment) and ``impulses.csv`` (one row per impulse), atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, cols, rows in (("terrain.csv", TERRAIN_COLUMNS, terrain.rows),
                             ("impulses.csv", IMPULSE_COLUMNS, terrain.impulses)):
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])
        path = out_dir / name
        atomic_write_bytes(path, lambda tmp, text=buf.getvalue(): Path(tmp).write_text(text))
        written.append(path)
    return written


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not np.isfinite(v) else f"{v:.4f}"
    return v


def write_outputs(out_dir: Path, summ: dict, results: dict[str, EstimateResult], decimation: int = 1,
                  terrain=None) -> list[Path]:
    """Write the files atomically; ``decimation``: keep every n-th trace row (the last always).
    summary.json is written last, so its presence marks a complete output folder."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", "estimator", "quantity", "value", "std", "damping"])
    for name, r in results.items():
        damp = r.extras.get("damping", np.full(r.trace_t.size, np.nan))
        keep = np.zeros(r.trace_t.size, bool)
        keep[::max(1, decimation)] = True
        keep[-1:] = True
        for t, v, s, d in zip(r.trace_t[keep], r.trace_value[keep], r.trace_std[keep], damp[keep]):
            w.writerow([f"{t:.3f}", name, r.quantity, _num(v), _num(s), _num(d)])
    traces = out_dir / "traces.csv"
    atomic_write_bytes(traces, lambda tmp: Path(tmp).write_text(buf.getvalue()))
    extra = write_terrain(out_dir, terrain) if terrain is not None else []
    path = out_dir / "summary.json"
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(json.dumps(summ, indent=2)))
    return [path, traces, *extra]


def _num(x) -> str:
    return "" if x is None or not np.isfinite(x) else f"{float(x):.6g}"
