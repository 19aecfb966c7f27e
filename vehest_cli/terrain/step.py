"""The ``terrain`` pipeline step and ``vehest classify``: read the wheel accelerometer at the
model's rate, analyse, classify.

    pipeline:
      - terrain: {model: terrain-model/, channels: [accel_z_fl], rate_hz: 500, optional: true}

The trip table is usually 100 Hz, which resolves road wavelengths only down to about 3 m at
30 m/s; the terrain chain needs the accelerometer near its sensor rate (0.5-7 cycles/m at 30
m/s is 15-175 Hz).  So for a log the step reads just the accelerometer and the speed again at
``rate_hz`` (default: the model's); a trip table given as parquet is used as it is, and
segments faster than its rate supports are ``unknown`` with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from ..errors import MissingChannelError


class TerrainStep(BaseModel):
    model_config = ConfigDict(extra="forbid")
    model: str
    channels: list[str] | None = None  # wheel accelerometers; default: the model's
    rate_hz: float | None = Field(None, gt=0)  # default: the model's
    threshold: float | None = Field(None, gt=0, lt=1)
    optional: bool = False


@dataclass
class TerrainResult:
    rows: list[dict]
    impulses: list[dict]
    summary: dict
    notes: list[str] = field(default_factory=list)


def read_for_terrain(path: Path, cfg, channels: list[str], rate_hz: float, extra_dbc=()):
    """``(columns, table rate, slowest sensor rate of the channels)`` of ``channels`` and
    ``speed`` only, aligned at ``rate_hz`` (a parquet trip table: as it is)."""
    from ..io.ingest import ingest_log
    from ..io.tripfile import read_trip

    path = Path(path)
    if path.suffix.lower() == ".parquet":
        trip = read_trip(path)
    else:
        missing = [c for c in (*channels, "speed") if c not in cfg.channels]
        if missing:
            raise MissingChannelError(f"terrain: the config maps no {' or '.join(missing)}; add it under channels:")
        narrow = cfg.model_copy(update={
            "channels": {c: cfg.channels[c].model_copy(update={"required": True}) for c in (*channels, "speed")},
            "resample": cfg.resample.model_copy(update={"rate_hz": rate_hz})})
        trip = ingest_log(path, narrow, list(extra_dbc))
    cols = trip.columns
    lacking = [c for c in (*channels, "speed") if c not in cols]
    if lacking:
        raise MissingChannelError(f"terrain: {path.name} has no {' or '.join(lacking)}")
    rate = float(trip.meta.get("rate_hz") or 1.0 / (cols["t"][1] - cols["t"][0]))
    rates = [(trip.meta.get("channels", {}).get(c) or {}).get("rate_hz") for c in channels]
    rates = [r for r in rates if r]
    return cols, rate, (min(rates) if rates else None)


def run_terrain(path: Path, cfg, st: TerrainStep, base_dir: Path | None = None, extra_dbc=()) -> TerrainResult:
    from ..vehicles import vehicle_params
    from .model import classify, fractions, load_terrain_model, trip_settings
    from .trip import analyse, quarter_car

    mpath = Path(st.model)
    if not mpath.is_absolute() and base_dir is not None:
        mpath = base_dir / mpath
    try:
        qc_cfg = quarter_car(vehicle_params(cfg))
    except Exception:  # noqa: BLE001 - a config without a quarter car: use the model's, no warning
        qc_cfg = None
    model = load_terrain_model(mpath, qc_cfg)
    if st.threshold is not None:
        model.threshold = st.threshold
    channels = st.channels or model.channels
    cols, rate, source = read_for_terrain(path, cfg, channels, st.rate_hz or model.rate_hz, extra_dbc)
    settings, note = trip_settings(model, rate, source)
    tt = analyse(cols, rate, model.quarter_car, settings, model.impulses, channels)
    rows = classify(model, tt)
    impulses = [i.as_dict() for i in tt.impulses]
    notes = list(model.notes) + ([note] if note else [])
    summary = {"segments": len(rows), "fractions": fractions(rows), "impulses": len(impulses),
               "model": str(mpath), "channels": channels, "rate_hz": rate,
               "distance_m": float(tt.profile.x[-1]) if tt.profile.x.size else 0.0, "notes": notes}
    return TerrainResult(rows, impulses, summary, notes)


__all__ = ["TerrainStep", "TerrainResult", "run_terrain", "read_for_terrain"]
