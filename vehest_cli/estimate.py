"""``vehest estimate``: a log (or trip table) in, estimates and their traces out."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import Config
from .errors import VehestError
from .io.tripfile import read_trip
from .longitudinal.step import LongitudinalStep
from .pipeline import parse_pipeline, run_sprung, vehicle_geometry
from .report.outputs import summary, write_outputs


def load_trip(path: Path, cfg: Config, extra_dbc: list[Path], progress=None):
    if path.suffix.lower() == ".parquet":
        return read_trip(path)
    from .io.ingest import ingest_log

    return ingest_log(path, cfg, extra_dbc, progress)


def _longitudinal(cols, rate, cfg, st, warnings, status):
    from .errors import MissingChannelError
    from .longitudinal.step import run_longitudinal

    if status is not None:
        status("estimating: longitudinal")
    from .artifacts import ArtifactError

    try:
        return run_longitudinal(cols, rate, cfg, st, cfg.path.parent if cfg.path else None)
    except (MissingChannelError, ArtifactError) as exc:
        if not st.optional:
            raise
        warnings.append(f"longitudinal skipped (optional): {exc}".split("\n")[0])
        return {}


def _terrain(path, cfg, st, extra_dbc, warnings, status):
    from .artifacts import ArtifactError
    from .errors import MissingChannelError
    from .terrain.step import run_terrain

    if status is not None:
        status("classifying terrain")
    try:
        res = run_terrain(path, cfg, st, cfg.path.parent if cfg.path else None, extra_dbc)
    except (MissingChannelError, ArtifactError) as exc:  # optional: the estimates still come out
        if not st.optional:
            raise
        warnings.append(f"terrain skipped (optional): {exc}".split("\n")[0])
        return None
    warnings.extend(res.notes)
    return res


def _truth_beside(log: Path) -> str | None:
    """A simulator's truth file next to the log (``truth.json`` or ``<name>.truth.json``)."""
    for cand in (log.with_name(log.name.split(".")[0] + ".truth.json"), log.parent / "truth.json"):
        if cand.is_file():
            return str(cand.resolve())
    return None


def estimate_trip(path: Path, cfg: Config, extra_dbc: list[Path], out_dir: Path, progress=None, status=None,
                  source_name: str | None = None):
    """``source_name``: what to call the log in the outputs (a URL the file was copied from)."""
    trip = load_trip(Path(path), cfg, extra_dbc, progress)
    if source_name:
        trip.meta["source"] = source_name
    cols = trip.columns
    rate = float(trip.meta.get("rate_hz") or 1.0 / (cols["t"][1] - cols["t"][0]))
    prefilter, steps = parse_pipeline(cfg, trip.channels)
    warnings = list(trip.meta.get("warnings", []))
    from .terrain.step import TerrainStep

    sprung = [st for st in steps if not isinstance(st, (LongitudinalStep, TerrainStep))]
    results = {}
    if sprung:
        results = run_sprung(cols, rate, cfg, prefilter, sprung, status)
    for st in steps:
        if isinstance(st, LongitudinalStep):
            results.update(_longitudinal(cols, rate, cfg, st, warnings, status))
    terrain = None
    for st in steps:
        if isinstance(st, TerrainStep):
            terrain = _terrain(Path(path), cfg, st, extra_dbc, warnings, status)
    if not results:
        warnings.append("no estimator could run: the trip lacks the suspension accelerometers "
                        "(accel_z_body, accel_z_fl ... accel_z_rr) and the longitudinal channels "
                        "(speed, accel_x, wheel_torque or engine_torque + gear)")
    try:
        _, _, unsprung = vehicle_geometry(cfg)
    except VehestError:
        unsprung = 0.0
    from .report.quality import data_quality, overview

    summ = summary(cols, trip.meta, results, unsprung, warnings, terrain.summary if terrain else None)
    summ["data_quality"] = data_quality(cols, trip.meta)
    summ["trip"]["truth"] = _truth_beside(Path(path))
    over = overview(cols)
    for name, r in results.items():
        if "selected" in r.series:
            ts, keep = r.series["selected"]
            over[f"{name}_selected"] = np.interp(over["t"], ts, keep)
    from .report.outputs import rounded

    summ = rounded(summ)
    files = write_outputs(out_dir, summ, results, cfg.outputs.trace_decimation, terrain, over)
    return summ, files
