"""One trip's terrain from columns already read: the chain of ``trip.py`` and the model's
classification, as the ``terrain`` step and ``vehest classify`` both run it."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import MissingChannelError
from .model import TerrainModel, classify, fractions, load_terrain_model, trip_settings
from .trip import analyse, quarter_car


@dataclass
class TerrainResult:
    rows: list[dict]
    impulses: list[dict]
    summary: dict
    notes: list[str] = field(default_factory=list)


def load_for_vehicle(path: Path, vehicle) -> TerrainModel:
    """The model at ``path``, checked against the vehicle's quarter car when it has one."""
    return load_terrain_model(path, quarter_car(vehicle) if vehicle.quarter_car is not None else None)


def classify_columns(model: TerrainModel, model_path: Path, cols: dict, rate_hz: float,
                     source_rate_hz: float | None, channels: list[str]) -> TerrainResult:
    lacking = [c for c in (*channels, "speed") if c not in cols]
    if lacking:
        raise MissingChannelError(f"terrain: the trip has no {' or '.join(lacking)}")
    settings, note = trip_settings(model, rate_hz, source_rate_hz)
    tt = analyse(cols, rate_hz, model.quarter_car, settings, model.impulses, channels)
    rows = classify(model, tt)
    impulses = [i.as_dict() for i in tt.impulses]
    notes = list(model.notes) + ([note] if note else [])
    summary = {"segments": len(rows), "fractions": fractions(rows), "impulses": len(impulses),
               "model": str(model_path), "channels": channels, "rate_hz": rate_hz,
               "distance_m": float(tt.profile.x[-1]) if tt.profile.x.size else 0.0, "notes": notes}
    return TerrainResult(rows, impulses, summary, notes)
