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
     "mass": {"total_kg", "std_kg", "interval_95_kg", "method", "methods": [...],
              "consistency": {"difference_kg", "z", "limit_z"} | null, "flags": [...]},
     "terrain": null | {"segments", "fractions": {label: fraction}, "impulses", "model",
                 "channel", "rate_hz", "distance_m", "notes"},
     "warnings": [...]}

``traces.csv``: long format, one row per (time, estimator): ``t, estimator, quantity, value,
std, damping``.  ``terrain.csv``: ``t_start, t_end, x_start_m, x_end_m, label, probability,
reason, segment_label, segment_probability`` (reason: why a segment is ``unknown``:
low_probability, novel, speed, gap; ``label`` after the continuity prior along the road,
``segment_label`` the segment's own, ``terrain/continuity.py``); ``impulses.csv``:
``t_start, t_end, x_start_m, x_end_m, peak_to_peak_m, ratio``.  ``overview.csv``: 1 Hz
``t, speed_mps, distance_m, <estimator>_selected``; ``signals.csv``: ``t_s`` and
``<channel>_mean / _min / _max`` per time bin (at most 4000 bins); ``spectra.csv``: ``f_hz,
<channel>_psd`` (report/timeline.py).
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


def summary(cols: dict, meta: dict, results: dict[str, EstimateResult], warnings: list[str],
            terrain: dict | None = None, mass: dict | None = None) -> dict:
    """summary.json's content; ``mass``: the fusion step's section (``None``: no fusion ran)."""
    estimates = {k: r.summary() for k, r in results.items()}
    mass = mass if mass is not None else NO_FUSION
    segs = mass_segments(results)
    changed = [g for g in (segs or {}).get("segments", []) if g["payload_change"]]
    since = changed[-1]["start_s"] if changed else None  # the weight now: after the last payload change
    return {"schema": SCHEMA, "trip": trip_info(cols, meta), "estimates": estimates,
            "mass": mass, "mass_segments": segs, "reported_weight": reported_weight(cols, mass.get("total_kg"), since),
            "terrain": terrain, "warnings": list(warnings)}


SEGMENT_KEYS = ("start_s", "end_s", "value_kg", "std_kg", "interval_95_kg", "change_kg", "change_z", "payload_change")


def mass_segments(results: dict[str, EstimateResult]) -> dict | None:
    """The total mass between long stops, from the best longitudinal estimate that has them
    (hybrid before physical), each segment's change against the previous one and its z."""
    for name in ("longitudinal_hybrid", "longitudinal"):
        r = results.get(name)
        if r is not None and r.details.get("mass_segments"):
            return {"estimator": name, "segments": [{k: s.get(k) for k in SEGMENT_KEYS}
                                                    for s in r.details["mass_segments"]]}
    return None


def reported_weight(cols: dict, total_kg: float | None, since_s: float | None = None) -> dict | None:
    """What the vehicle says it weighs (``vehicle_weight_reported``: J1939 CVW, from the air
    suspension's pressures) beside vehest's total: the median over the trip (from ``since_s``,
    the last payload change, when there was one), its range and the difference; ``None``
    when the trip has no such channel."""
    if "vehicle_weight_reported" not in cols:
        return None
    v = np.asarray(cols["vehicle_weight_reported"], float)
    if since_s is not None and "t" in cols:
        v = v[np.asarray(cols["t"], float) >= since_s]
    v = v[np.isfinite(v) & (v > 0)]
    if not v.size:
        return None
    value = float(np.median(v))
    out = {"value_kg": value, "min_kg": float(v.min()), "max_kg": float(v.max()), "samples": int(v.size),
           "source": "vehicle_weight_reported (J1939 CVW gross combination weight)",
           "difference_kg": None, "difference_pct": None}
    if total_kg is not None:
        out["difference_kg"] = float(total_kg) - value
        out["difference_pct"] = 100.0 * (float(total_kg) - value) / value
    return out


NO_FUSION = {"total_kg": None, "std_kg": None, "interval_95_kg": None, "method": "none: no fusion step ran",
             "methods": [], "consistency": None, "flags": []}


TERRAIN_COLUMNS = ["t_start", "t_end", "x_start_m", "x_end_m", "label", "probability", "reason", "segment_label",
                   "segment_probability"]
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


def write_columns(out_dir: Path, name: str, cols: dict) -> Path:
    """A CSV of equal-length columns (``overview.csv``: the 1 Hz trip overview, t, speed,
    distance, selections; ``signals.csv`` and ``spectra.csv``: the interactive report's channel
    envelopes and spectra, ``report/timeline.py``), written atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(cols)
    w.writerow(names)
    for row in zip(*(cols[n] for n in names)):
        w.writerow([_num(v) for v in row])
    path = Path(out_dir) / name
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(buf.getvalue()))
    return path


def rounded(x, digits: int = 9):
    """Floats to ``digits`` significant digits, recursively: the last bits of a finite-difference
    curvature differ between processes (SIMD paths depend on memory alignment), and a summary
    should be the same file whichever worker wrote it."""
    if isinstance(x, float):
        return float(f"{x:.{digits}g}") if np.isfinite(x) else x
    if isinstance(x, dict):
        return {k: rounded(v, digits) for k, v in x.items()}
    if isinstance(x, list):
        return [rounded(v, digits) for v in x]
    return x


def write_outputs(out_dir: Path, summ: dict, results: dict[str, EstimateResult], decimation: int = 1,
                  terrain=None, over: dict | None = None, truth: dict | None = None,
                  truth_terrain: list[dict] | None = None, signals: dict | None = None,
                  spectra: dict | None = None, report: str = "interactive") -> list[Path]:
    """Write the files atomically; ``decimation``: keep every n-th trace row (the last always).
    summary.json is written last, so its presence marks a complete output folder: a failure
    writing any file before it (report.html included) raises, and the folder has no new
    summary.json."""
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
    for name, cols in (("overview.csv", over), ("signals.csv", signals), ("spectra.csv", spectra)):
        if cols:
            extra.append(write_columns(out_dir, name, cols))
    if truth is not None:  # the simulator's masses, for the report (which reads only this folder)
        tp = out_dir / "truth.json"
        doc = {"masses": truth, **({"terrain_segments": truth_terrain} if truth_terrain else {})}
        atomic_write_bytes(tp, lambda tmp: Path(tmp).write_text(json.dumps(doc, indent=1)))
        extra.append(tp)
    pages = []
    if report != "none":
        from .html import write_report

        # from the summary in memory: it is not on disk yet
        pages.append(write_report(out_dir, summ, static=report == "static"))
    path = out_dir / "summary.json"  # last: its presence marks a complete folder
    atomic_write_bytes(path, lambda tmp: Path(tmp).write_text(json.dumps(summ, indent=2)))
    return [path, traces, *extra, *pages]


def _num(x) -> str:
    return "" if x is None or not np.isfinite(x) else f"{float(x):.6g}"
