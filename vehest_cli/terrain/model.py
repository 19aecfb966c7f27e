"""Terrain model folders (``vehest train-terrain``) and classifying a trip with one.

``model.json`` (schema ``vehest.terrain-model/1``, written by ``vehest_cli/artifacts.py``):
library versions, classes, feature and impulse settings, the quarter-car values the profile
was computed with, the accelerometer channels and rate, the probability threshold, training
statistics (logs, segments per class, cross-validated confusion matrix).  A model whose
quarter-car values differ from the config's vehicle still loads, with a warning (the profile
scales differently, so the classes may shift): the user may classify another car on purpose.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..artifacts import load_estimator, read_meta, save
from .classifier import UNKNOWN, label
from .features import FeatureSettings
from .quarter_car import QuarterCar
from .trip import ImpulseSettings, TripTerrain

SCHEMA = "vehest.terrain-model/1"
WHAT = "terrain model"


@dataclass
class TerrainModel:
    classifier: object
    classes: list[str]
    features: FeatureSettings
    impulses: ImpulseSettings
    quarter_car: QuarterCar
    channels: list[str] = field(default_factory=lambda: ["accel_z_fl"])
    rate_hz: float = 500.0
    threshold: float = 0.65
    source: str = ""
    notes: list[str] = field(default_factory=list)


def save_terrain_model(out_dir: Path, model: TerrainModel, training: dict, probe_X: np.ndarray) -> Path:
    from dataclasses import asdict

    meta = {"classes": list(model.classes), "features": model.features.as_dict(),
            "impulses": asdict(model.impulses), "quarter_car": model.quarter_car.as_dict(),
            "channels": list(model.channels), "rate_hz": model.rate_hz, "threshold": model.threshold,
            "training": training}
    return save(out_dir, SCHEMA, meta, model.classifier, probe_X)


def load_terrain_model(path: Path, qc: QuarterCar | None = None) -> TerrainModel:
    mj, meta = read_meta(path, SCHEMA, WHAT)
    est, notes = load_estimator(mj, meta, WHAT)
    feats = FeatureSettings(**meta["features"])
    mqc = QuarterCar(**meta["quarter_car"])
    if qc is not None and qc != mqc:
        diff = ", ".join(f"{k} model {v:g} / config {getattr(qc, k):g}" for k, v in mqc.as_dict().items()
                         if getattr(qc, k) != v)
        notes.append(f"the terrain model's quarter car differs from the config's vehicle ({diff}): "
                     "the profile is computed with the model's values; retrain for this vehicle if labels look wrong")
    return TerrainModel(est, list(meta["classes"]), feats, ImpulseSettings(**meta["impulses"]), mqc,
                        list(meta.get("channels", ["accel_z_fl"])), float(meta.get("rate_hz", 500.0)),
                        float(meta.get("threshold", 0.65)), str(path), notes)


def usable_hz(table_rate_hz: float, source_rate_hz: float | None, fraction: float) -> float:
    """Temporal bandwidth the accelerometer column resolves: the table's anti-alias filter and
    the sensor's own sampling."""
    hz = fraction * table_rate_hz
    if source_rate_hz:
        hz = min(hz, 0.4 * source_rate_hz)
    return hz


def trip_settings(model: TerrainModel, table_rate_hz: float, source_rate_hz: float | None) -> tuple[FeatureSettings, str | None]:
    """The model's feature settings, with the top speed lowered when this trip's accelerometer
    does not resolve the model's band at the model's top speed."""
    s = model.features
    vmax = usable_hz(table_rate_hz, source_rate_hz, s.usable_fraction) / s.band_hi
    if vmax < s.max_speed_mps:
        return replace(s, max_speed_mps=vmax), (f"the accelerometer ({table_rate_hz:g} Hz table"
                                                 + (f", {source_rate_hz:.0f} Hz sensor" if source_rate_hz else "")
                                                 + f") resolves the model's band only up to {vmax:.1f} m/s; faster "
                                                 "segments are unknown")
    return s, None


def classify(model: TerrainModel, tt: TripTerrain) -> list[dict]:
    """One row per segment: t_start, t_end, x_start_m, x_end_m, label, probability, reason."""
    if tt.X.shape[0]:
        nov = model.classifier.novelty(tt.X) if hasattr(model.classifier, "novelty") else None
        labels, probs = label(model.classifier.predict_proba(tt.X), model.classifier.classes_, model.threshold, nov)
    else:
        labels, probs = np.array([]), np.array([])
    rows, k = [], 0
    for t0, t1, x0, x1, _v, reason in tt.info:
        if reason:
            rows.append({"t_start": t0, "t_end": t1, "x_start_m": x0, "x_end_m": x1, "label": UNKNOWN,
                         "probability": None, "reason": reason})
            continue
        p = float(probs[k])
        reason = "" if labels[k] != UNKNOWN else ("novel" if p >= model.threshold else "low_probability")
        rows.append({"t_start": t0, "t_end": t1, "x_start_m": x0, "x_end_m": x1, "label": str(labels[k]),
                     "probability": p, "reason": reason})
        k += 1
    return rows


def fractions(rows: list[dict]) -> dict[str, float]:
    if not rows:
        return {}
    labs = [r["label"] for r in rows]
    return {c: round(labs.count(c) / len(labs), 4) for c in sorted(set(labs))}
