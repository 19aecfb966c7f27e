"""``vehest calibrate-longitudinal``: read trips of known mass, calibrate, write the model
folder (the I/O around ``longitudinal/calibrate.py``).

``masses.csv``: columns ``file,total_mass_kg`` (``file`` as given on the command line, or
just its name); every trip needs a row.
"""

from __future__ import annotations

import csv
import json
from datetime import datetime, timezone
from pathlib import Path

from ..errors import ConfigError, MissingChannelError
from ..longitudinal.artifact import save_model
from ..longitudinal.calibrate import NonPhysicalFit, calibrate, physical_values, trip_for_calibration
from ..longitudinal.selection import select
from ..longitudinal.signals import derive, powertrain
from ..pipeline import parse_pipeline
from ..steps.longitudinal import LongitudinalOptions
from .estimate import load_trip


def read_masses(path: Path) -> dict[str, float]:
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ConfigError(f"--masses: cannot read {path} ({exc})") from None
    if not rows or not {"file", "total_mass_kg"} <= set(rows[0]):
        raise ConfigError(f"--masses: {path} needs the columns file,total_mass_kg")
    out = {}
    for i, r in enumerate(rows, start=2):
        try:
            out[r["file"].strip()] = float(r["total_mass_kg"])
        except (TypeError, ValueError):
            raise ConfigError(f"--masses: {path} line {i}: total_mass_kg {r['total_mass_kg']!r} is not a number") \
                from None
    return out


def _mass_for(path: Path, masses: dict[str, float]) -> float:
    for key in (str(path), path.name, path.stem):
        if key in masses:
            return masses[key]
    raise ConfigError(f"--masses: no row for {path} (add `{path.name},<total mass kg>`)")


def unique_names(paths: list[Path]) -> list[str]:
    """Each trip's shortest trailing path that no other trip shares (``commute.blf``, or
    ``monday/commute.blf`` beside ``tuesday/commute.blf``), for the cross-validation table."""
    parts = [Path(p).parts for p in paths]
    out = []
    for i, pp in enumerate(parts):
        for k in range(1, len(pp) + 1):
            tail = pp[-k:]
            if all(q[-k:] != tail for j, q in enumerate(parts) if j != i):
                break
        out.append("/".join(tail))
    return out


def longitudinal_step(cfg) -> LongitudinalOptions:
    """The config's longitudinal step options (its signal settings and rules), else the defaults."""
    if cfg.pipeline is not None:
        for ps in parse_pipeline(cfg):
            if ps.step.name == "longitudinal":
                return ps.options
    return LongitudinalOptions()


def calibrate_logs(paths: list[Path], masses_csv: Path, cfg, out_dir: Path, hybrid: bool = True,
                   hidden: tuple[int, ...] = (10, 5, 2), progress=None, status=None) -> dict:
    if len(paths) < 3:
        raise ConfigError(f"calibrate-longitudinal: needs at least 3 trips of known mass (got {len(paths)}); "
                          "cross-validation holds each one out in turn")
    masses = read_masses(masses_csv)
    wanted = {p: _mass_for(p, masses) for p in paths}
    st = longitudinal_step(cfg)
    pt = powertrain(cfg.vehicle.params())
    trips, stats = [], []
    names = unique_names(list(wanted))
    for i, (p, mass) in enumerate(wanted.items()):
        if status:
            status(f"reading {p.name} ({i + 1}/{len(wanted)})")
        trip = load_trip(p, cfg, [])
        cols, rate = trip.columns, trip.rate_hz
        sig = derive(cols, rate, pt, st.lowpass_hz, st.grade_lowpass_hz, st.rate_hz, st.assume_flat)
        if sig.grade_source is not None and sig.grade_source.source in ("joint", "joint_rls"):
            raise MissingChannelError(f"calibrate-longitudinal: {p.name} has no accel_x or altitude: a calibration "
                                      "fits rolling resistance and the torque's gain, which needs a measured grade; "
                                      "calibrate on trips with an IMU or GNSS (the estimate itself works without)")
        sel = select(sig, st.rules())
        trips.append(trip_for_calibration(names[i], mass, sig, sel))
        stats.append({"file": str(p), "sha256": trip.meta.get("sha256"), "total_mass_kg": mass,
                      "selected_s": sel.kept_s, "duration_s": float(cols["t"][-1] - cols["t"][0])})
    if status:
        status("calibrating (leave-one-trip-out cross-validation)")
    kw = {"memory_s": st.memory_s, "hac_lag_s": st.hac_lag_s, "report_s": st.report_s}
    try:
        fit = calibrate(trips, hybrid, hidden, kw, progress)
    except NonPhysicalFit as exc:
        raise ConfigError(f"calibrate-longitudinal: no physical force model fits these {len(trips)} trips: {exc}") \
            from None
    for k in ("calibrated", "hybrid"):
        if k in fit:
            fit[k]["physical"] = physical_values(fit[k]["theta"], pt.air_density)
    network, probe = fit.pop("network"), fit.pop("probe_X")
    meta = {"created": datetime.now(timezone.utc).isoformat(timespec="seconds"), "vehicle": pt.fingerprint(),
            "settings": st.signal_settings(), "selection": st.selection.model_dump(),
            "estimator": kw, "calibrated": fit["calibrated"],
            "training": {"trips": stats, "n_samples": int(sum(t.keep.sum() for t in trips))}}
    if hybrid:
        meta["hybrid"] = fit["hybrid"]
    path = save_model(out_dir, json.loads(json.dumps(meta)), network, probe)
    return {"model": str(path), **meta}
