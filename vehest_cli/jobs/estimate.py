"""``vehest estimate``: a log (or trip table) in, estimates and their traces out."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import Config
from ..io.ingest import channels_of, ingest_with_reads, read_channels, read_key
from ..io.sources import LogSource, Source
from ..io.tripfile import read_trip
from ..pipeline import parse_pipeline, run_config
from ..report.html import ReportInputError, read_truth_file, truth_terrain_file
from ..report.outputs import rounded, summary, write_outputs
from ..report.quality import data_quality, overview
from ..report.timeline import spectra, timeline

NO_ESTIMATOR = ("no estimator could run on this trip (each step's reason is in the warnings before this one): a mass "
                "needs the suspension accelerometers (accel_z_body, accel_z_fl ... accel_z_rr), or driving with the "
                "longitudinal channels: speed, a grade source (accel_x) and a torque (wheel_torque, or engine_torque "
                "or J1939's engine_torque_fraction, with gear or gear_ratio)")


def load_trip(path: Source, cfg: Config, extra_dbc: list[Path], progress=None):
    return load_trip_and_reader(path, cfg, extra_dbc, progress, reads=False)[0]


def planned_reads(cfg: Config) -> list[tuple[list[str], float]]:
    """What the config's ``pipeline:`` steps say they will read again (``Step.reads``), before
    the trip is read; none for the default pipeline, which depends on the trip's channels."""
    if cfg.pipeline is None:
        return []
    return [r for ps in parse_pipeline(cfg) for r in ps.step.reads(ps.options)]


def load_trip_and_reader(path: Source, cfg: Config, extra_dbc: list[Path], progress=None, reads: bool = True):
    """``(trip table, reader)``: the log read once, with what the pipeline's steps will read
    again at another rate (``planned_reads``) read in the same pass; ``reader(channels,
    rate_hz)`` hands each such table over once, and reads the log again for anything else."""
    src = LogSource(path)
    if src.suffix == ".parquet":
        trip, ready = read_trip(src.local or str(src)), {}
    else:
        trip, ready = ingest_with_reads(src, cfg, planned_reads(cfg) if reads else (), extra_dbc, progress)

    def reader(channels: list[str], rate_hz: float):
        table = ready.pop(read_key(channels, rate_hz), None)  # handed over once: its memory goes with it
        if table is not None:
            return channels_of(table, channels, src.name)
        return read_channels(src, cfg, channels, rate_hz, extra_dbc)

    return trip, reader


def _truth_path(log: Path) -> Path | None:
    for cand in (log.with_name(log.name.split(".")[0] + ".truth.json"), log.parent / "truth.json"):
        if cand.is_file():
            return cand
    return None


def _truth_beside(log: Path, warnings: list[str]) -> tuple[str | None, dict | None]:
    """A simulator's truth file next to the log, by name (``<name>.truth.json``, else
    ``truth.json``): its file name and masses; ``(None, None)`` when there is none or it is
    unreadable (a warning).  Copied into the output folder for the report, which reads
    nothing outside it."""
    cand = _truth_path(log)
    if cand is not None:
        try:
            return cand.name, read_truth_file(cand)
        except ReportInputError as exc:
            warnings.append(f"truth file not used: {exc}")
            return None, None
    return None, None


@dataclass
class EstimateRun:
    """What one trip's estimation produced, before anything is written: the summary.json dict,
    the estimators' results, the terrain, the 1 Hz overview and the simulator's truth (if any)."""

    summary: dict
    results: dict
    terrain: object = None
    overview: dict | None = None
    truth: dict | None = None
    truth_terrain: list[dict] | None = None
    signals: dict | None = None  # channel envelopes per time bin (report/timeline.py)
    spectra: dict | None = None  # the accelerometers' PSDs

    def write(self, out_dir: Path, decimation: int = 1, report: str = "interactive") -> list[Path]:
        """The command's output folder (summary.json last); ``report``: ``outputs.report``
        (interactive, static: PNG plots, none: no report.html)."""
        return write_outputs(out_dir, self.summary, self.results, decimation, self.terrain, self.overview, self.truth,
                             self.truth_terrain, self.signals, self.spectra, report)


def run_estimate(trip, cfg: Config, reader, local: Path | None = None, status=None) -> EstimateRun:
    """The pipeline over a trip table and the summary of what it found (no I/O but ``reader``,
    which reads channels again at another rate, and a truth file beside ``local``)."""
    res = run_config(trip, cfg, status=status, reader=reader)
    warnings = list(trip.meta.get("warnings", [])) + res.warnings
    results = res.results
    if not results:
        warnings.append(NO_ESTIMATOR)
    cols = trip.columns
    terrain = res.terrain
    summ = summary(cols, trip.meta, results, warnings, terrain.summary if terrain else None, res.mass)
    summ["data_quality"] = data_quality(cols, trip.meta)
    from .. import __version__

    summ["config"] = {"path": str(cfg.path) if getattr(cfg, "path", None) else None,
                      "found_by": getattr(cfg, "_found_by", None) or "given by the caller",
                      "vehest_version": __version__, "pipeline": list(res.ran)}
    truth_name, truth = _truth_beside(local, summ["warnings"]) if local is not None else (None, None)
    summ["trip"]["truth"] = truth_name
    over = overview(cols)
    for name, r in results.items():
        if "selected" in r.series:
            ts, keep = r.series["selected"]
            over[f"{name}_selected"] = np.interp(over["t"], ts, keep)
    extra = {}
    for r in results.values():  # the longitudinal step's derived grade and drive torque
        for key in ("grade_rad", "drive_torque_nm"):
            if key in r.series and key not in extra:
                extra[key] = r.series[key]
    tp = _truth_path(local) if truth is not None and terrain is not None else None
    return EstimateRun(rounded(summ), results, terrain, over, truth, truth_terrain_file(tp) if tp else None,
                       timeline(cols, extra), spectra(cols, trip.rate_hz))


def estimate_trip(path: Source, cfg: Config, extra_dbc: list[Path], out_dir: Path, progress=None, status=None,
                  source_name: str | None = None):
    """Read the trip, run the pipeline, write the outputs: ``(summary, files)``.
    ``path``: a local path, an fsspec URL or a binary file object; ``source_name``: what to
    call the log in the outputs (default: the path or URL)."""
    path = LogSource(path)
    trip, reader = load_trip_and_reader(path, cfg, extra_dbc, progress)
    if source_name:
        trip.meta["source"] = source_name
    run = run_estimate(trip, cfg, reader, path.local, status)
    if status is not None:
        status("writing the report and traces")
    return run.summary, run.write(out_dir, cfg.outputs.trace_decimation, cfg.outputs.report)
