"""``vehest classify``: the terrain along one log, without the mass estimators."""

from __future__ import annotations

from pathlib import Path

from ..config import Config
from ..io.ingest import read_channels
from ..steps.terrain import TerrainOptions, classify_with
from ..terrain.run import TerrainResult


def classify_log(path: Path, model_dir: Path, cfg: Config, extra_dbc=(), change_m: float | None = None
                 ) -> TerrainResult:
    """``change_m``: the continuity prior (``terrain/continuity.py``); None: the model's."""
    return classify_with(lambda ch, rate: read_channels(path, cfg, ch, rate, list(extra_dbc)),
                         Path(model_dir), cfg.vehicle, TerrainOptions(model=str(model_dir), change_m=change_m))
