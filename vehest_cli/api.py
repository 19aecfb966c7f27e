"""vehest's Python API: the commands' work for notebooks and scripts, on files or DataFrames.

    from vehest_cli import api

    df = api.read_log("sample_logs/ride/mixed_ride.blf")     # pandas, metadata in df.attrs
    res = api.estimate(df)                                     # or api.estimate("trip.blf")
    res.mass_kg, res.interval_95_kg                            # the fused total mass
    res.summary                                                # summary.json, as a dict
    res.traces                                                 # every estimator's trace
    res.terrain                                                # terrain segments (or None)
    res.write("out/ride")                                      # the command's output folder
    api.classify(df)                                           # terrain only
    api.simulate("sample_logs/ride/scenario.yaml", "sim/")     # logs with their truth

Configs: ``config=`` takes a YAML path, a ``Config`` (``api.load_config``) or a mapping of
the YAML's sections; without one, the commands' own lookup (``$VEHEST_CONFIG``, the nearest
``vehest.yaml`` to the log, ``./vehest.yaml``, the built-in default), and for a trip table
(a parquet file, or a DataFrame from ``read_log``) the config it was read with.  Errors are
the commands' ``VehestError`` subclasses (``ConfigError``, ``LogFormatError``,
``MissingChannelError``...), each with its message and exit code; nothing is printed.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import Config, config_from_dict
from .errors import ConfigError

__all__ = ["Result", "classify", "estimate", "load_config", "read_log", "result_html", "simulate"]


def load_config(path: str | Path | None = None, near: str | Path | None = None) -> Config:
    """A config as the commands load it: ``path``, else the lookup from ``near`` (a log)."""
    from .jobs.configs import find, load

    found, how = find(path, near)
    cfg = load(found)
    cfg._found_by = how
    return cfg


def _config(config, near=None, meta: dict | None = None) -> Config:
    from .jobs.configs import meta_config, validate_pipeline

    if isinstance(config, Config):
        return config
    if isinstance(config, dict):
        cfg = config_from_dict(config, source="config mapping", base_dir=Path.cwd())
        validate_pipeline(cfg, "config mapping")
        cfg._found_by = "given by the caller"
        return cfg
    if config is None and meta:
        found = meta_config(meta, "the table")
        if found:
            cfg, how = found
            cfg._found_by = how
            return cfg
    if config is None and isinstance(near, (str, Path)) and str(near).endswith(".parquet") and Path(near).is_file():
        from .jobs.configs import table_config

        found = table_config(near)
        if found:
            found[0]._found_by = found[1]
            return found[0]
    return load_config(config, near if isinstance(near, (str, Path)) else None)


def _dbc(dbc) -> list[Path]:
    if dbc is None:
        return []
    return [Path(p) for p in ([dbc] if isinstance(dbc, (str, Path)) else dbc)]


def read_log(path: str | Path, config=None, dbc=None):
    """The log at ``path`` (BLF, ASC, MF4, candump, TRC, MCAP, or a parquet trip table) as a
    ``pandas.DataFrame``: ``t`` [s since the first frame] and one column per canonical channel
    in SI units.  ``df.attrs["vehest"]`` holds the trip table's metadata (source, sha256,
    start time, rate, units, per-channel statistics, the reader's warnings, the config);
    ``df.attrs["units"]`` the unit of each column."""
    from .jobs.estimate import load_trip

    cfg = _config(config, path)
    trip = load_trip(path, cfg, _dbc(dbc))
    df = trip.data.copy()
    df.attrs["vehest"] = dict(trip.meta)
    df.attrs["units"] = {"t": "s", **(trip.meta.get("units") or {})}
    return df


def _trip_from_frame(df):
    """A ``TripTable`` from a DataFrame: a ``t`` column (seconds), a ``t`` index, or a
    DatetimeIndex (seconds since its first stamp); every other column as float64."""
    import pandas as pd

    from .io.tripfile import TripTable

    if "t" in df.columns:
        t = df["t"].to_numpy(float)
        data = df.drop(columns="t")
    elif isinstance(df.index, pd.DatetimeIndex):
        t = (df.index - df.index[0]).total_seconds().to_numpy(float)
        data = df
    elif df.index.name == "t":
        t = df.index.to_numpy(float)
        data = df
    else:
        raise ConfigError("the DataFrame needs a 't' column (seconds), a 't' index or a DatetimeIndex")
    if t.size < 2 or not np.all(np.diff(t) > 0):
        raise ConfigError("the DataFrame's time must increase strictly, on a uniform grid (read it with read_log, "
                          "or resample it first)")
    cols = {"t": t}
    bad = []
    for c in data.columns:
        try:
            cols[str(c)] = data[c].to_numpy(float)
        except (TypeError, ValueError):
            bad.append(str(c))
    meta = dict(df.attrs.get("vehest") or {})
    meta.setdefault("rate_hz", float(1.0 / np.median(np.diff(t))))
    meta.setdefault("source", "DataFrame")
    meta.setdefault("duration_s", float(t[-1] - t[0]))
    if bad:
        meta["warnings"] = list(meta.get("warnings", [])) + [f"non-numeric DataFrame columns left out: {', '.join(bad)}"]
    return TripTable(cols, meta)


def _table_reader(trip):
    """``context.read`` over a table already in memory (the terrain step reads its channels at the
    table's own rate, as for a parquet file)."""
    from .io.ingest import channels_of

    return lambda channels, rate_hz: channels_of(trip, channels, "the table")


def _trip_and_reader(trip_or_df, config, dbc):
    """``(trip table, config, reader, local path)`` for a path or a DataFrame."""
    import pandas as pd

    from .io.sources import LogSource
    from .jobs.estimate import load_trip_and_reader

    if isinstance(trip_or_df, pd.DataFrame):
        trip = _trip_from_frame(trip_or_df)
        cfg = _config(config, meta=trip.meta)
        return trip, cfg, _table_reader(trip), None
    if not isinstance(trip_or_df, (str, Path)):
        raise TypeError(f"expected a log path or a DataFrame, got {type(trip_or_df).__name__}")
    src = LogSource(trip_or_df)
    cfg = _config(config, trip_or_df)
    extra = _dbc(dbc)
    trip, reader = load_trip_and_reader(src, cfg, extra)
    return trip, cfg, reader, src.local


@dataclass
class Result:
    """One trip's estimates.  ``summary`` is summary.json's dict (DESIGN.md section 2);
    ``traces`` a DataFrame ``t, estimator, quantity, value, std, damping`` (traces.csv);
    ``terrain`` the terrain segments (terrain.csv) and ``impulses`` (impulses.csv), or None
    when the trip had no terrain step.  ``write(folder)`` writes what ``vehest estimate`` does."""

    summary: dict
    traces: Any
    terrain: Any = None
    impulses: Any = None
    _run: Any = field(default=None, repr=False)

    @property
    def mass_kg(self) -> float | None:
        """The total mass (the fusion of the suspension and powertrain estimates)."""
        return self.summary["mass"]["total_kg"]

    @property
    def interval_95_kg(self) -> tuple[float, float] | None:
        iv = self.summary["mass"].get("interval_95_kg")
        return tuple(iv) if iv else None

    @property
    def warnings(self) -> list[str]:
        return list(self.summary.get("warnings", []))

    @property
    def estimates(self):
        """One row per estimator: value, std, 95 % interval, converged, flags."""
        import pandas as pd

        rows = []
        for name, e in self.summary["estimates"].items():
            v, s = e["value_kg"], e["std_kg"]
            rows.append({"estimator": name, "quantity": e["quantity"], "value_kg": v, "std_kg": s,
                         "lo95_kg": None if v is None or s is None else v - 1.96 * s,
                         "hi95_kg": None if v is None or s is None else v + 1.96 * s,
                         "converged": e["converged"], "flags": list(e.get("flags", []))})
        return pd.DataFrame(rows).set_index("estimator") if rows else pd.DataFrame()

    def write(self, out_dir: str | Path, decimation: int = 1, report: str = "interactive") -> list[Path]:
        """summary.json, traces.csv, terrain.csv, impulses.csv, overview.csv, signals.csv,
        spectra.csv and report.html in ``out_dir``, as the command writes them (summary.json
        last); ``report``: "interactive", "static" (PNG plots) or "none" (no report.html)."""
        if report not in ("interactive", "static", "none"):
            raise ValueError(f"report: {report!r} is not interactive, static or none")
        return self._run.write(Path(out_dir), decimation, report)

    def _repr_html_(self) -> str:
        return result_html(self.summary)


def result_html(summ: dict) -> str:
    """The Jupyter view of a result: the headline with its kind of interval, the estimators and
    their flags in words, the warnings; every string from the trip escaped."""
    from .flags import describe

    e = html.escape

    def words(flags):
        out = [describe(f) for f in flags]
        return "; ".join(e(w) for w in out)

    m = summ["mass"]
    tr = summ["trip"]
    if m["total_kg"] is not None:
        lo, hi = m["interval_95_kg"]
        head = (f"<b>Total mass {m['total_kg']:.0f} kg</b> (95 % interval {lo:.0f}-{hi:.0f} kg, "
                f"&plusmn;{(hi - lo) / 2:.0f} kg) &middot; {e(str(m['method']))}")
    else:
        head = f"<b>No total mass</b>: {e(str(m['method']))}"
    rows = []
    for name, est in summ["estimates"].items():
        v, s = est["value_kg"], est["std_kg"]
        iv = "-" if v is None or s is None else f"{v - 1.96 * s:.0f}-{v + 1.96 * s:.0f}"
        rows.append(f"<tr><td>{e(name)}</td><td>{e(str(est['quantity']))}</td>"
                    f"<td style='text-align:right'>{'-' if v is None else f'{v:.0f}'}</td>"
                    f"<td style='text-align:right'>{'-' if s is None else f'{s:.1f}'}</td><td>{iv}</td>"
                    f"<td>{'yes' if est['converged'] else 'no'}</td><td>{words(est.get('flags', []))}</td></tr>")
    warn = "".join(f"<li>{e(str(w))}</li>" for w in summ.get("warnings", []))
    dist = f", {tr['distance_m'] / 1000:.1f} km" if tr.get("distance_m") else ""
    terr = summ.get("terrain")
    terrain = ("<p>Terrain: " + ", ".join(f"{e(str(k))} {100 * v:.0f} %" for k, v in terr["fractions"].items())
               + "</p>") if terr else ""
    return (f"<div class='vehest-result'><p>{e(str(tr.get('source')))} &middot; {tr.get('duration_s', 0):.0f} s{dist}</p>"
            f"<p>{head}</p><table><thead><tr><th>estimator</th><th>quantity</th><th>value kg</th><th>std kg</th>"
            f"<th>95 % interval kg</th><th>converged</th><th>flags</th></tr></thead><tbody>{''.join(rows)}</tbody>"
            f"</table>{terrain}" + (f"<details><summary>{len(summ.get('warnings', []))} warnings</summary>"
                                    f"<ul>{warn}</ul></details>" if warn else "") + "</div>")


def _traces_frame(results: dict):
    import pandas as pd

    parts = []
    for name, r in results.items():
        n = r.trace_t.size
        parts.append(pd.DataFrame({"t": r.trace_t, "estimator": name, "quantity": r.quantity, "value": r.trace_value,
                                   "std": r.trace_std, "damping": r.extras.get("damping", np.full(n, np.nan))}))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(
        columns=["t", "estimator", "quantity", "value", "std", "damping"])


def _terrain_frames(terrain):
    import pandas as pd

    from .report.outputs import IMPULSE_COLUMNS, TERRAIN_COLUMNS

    if terrain is None:
        return None, None
    return (pd.DataFrame(terrain.rows, columns=list(TERRAIN_COLUMNS)),
            pd.DataFrame(terrain.impulses, columns=list(IMPULSE_COLUMNS)))


def estimate(trip_or_df, config=None, dbc=None) -> Result:
    """Run the config's pipeline on a log path, a parquet trip table or a DataFrame (from
    ``read_log``, or your own: a ``t`` column in seconds and canonical channel columns in SI
    units on a uniform grid).  Nothing is written; ``Result.write`` writes the folder."""
    from .jobs.estimate import run_estimate

    trip, cfg, reader, local = _trip_and_reader(trip_or_df, config, dbc)
    run = run_estimate(trip, cfg, reader, local)
    terrain, impulses = _terrain_frames(run.terrain)
    return Result(run.summary, _traces_frame(run.results), terrain, impulses, run)


def classify(trip_or_df, model: str | Path | None = None, config=None, dbc=None, change_m: float | None = None):
    """The terrain along a trip: a DataFrame of segments ``t_start, t_end, x_start_m, x_end_m,
    label, probability, reason, segment_label, segment_probability`` (the label after the
    continuity prior along the road, and the segment's own); ``.attrs["summary"]`` the terrain
    summary (fractions, impulses) and ``.attrs["impulses"]`` the impulse rows.  ``model``: a
    terrain model folder (default: the config's terrain step's, else the shipped
    ``configs/terrain-model``); ``change_m``: the mean distance between surface changes of the
    continuity prior (default: the model's, 250 m; 0: each segment on its own)."""
    from .steps.terrain import TerrainOptions, classify_with

    trip, cfg, reader, _ = _trip_and_reader(trip_or_df, config, dbc)
    model = Path(model) if model is not None else _config_model(cfg)
    res = classify_with(reader, model, cfg.vehicle, TerrainOptions(model=str(model), change_m=change_m))
    rows, imp = _terrain_frames(res)
    rows.attrs["summary"] = res.summary
    rows.attrs["impulses"] = imp.to_dict("records")
    rows.attrs["notes"] = list(res.notes)
    return rows


def _config_model(cfg: Config) -> Path:
    from .jobs.configs import BUILTIN
    from .pipeline import parse_pipeline

    if cfg.pipeline is not None:
        for ps in parse_pipeline(cfg):
            if ps.step.name == "terrain":
                return Path(ps.options.model)
    shipped = BUILTIN.parent / "terrain-model"
    if shipped.is_dir():
        return shipped
    raise ConfigError("classify: no terrain model: pass model= (a folder from vehest train-terrain)")


def simulate(scenario: str | Path | dict, output: str | Path, seed: int | None = None,
             formats: list[str] | None = None) -> list[Path]:
    """Simulate a scenario (a YAML path, or its mapping) into ``output``: the logs, truth.json
    (and labels.csv for a set); returns the files written."""
    from .sim.scenario import run_scenario

    out = Path(output)
    if isinstance(scenario, dict):
        import yaml

        out.mkdir(parents=True, exist_ok=True)
        path = out / "scenario.yaml"
        path.write_text(yaml.safe_dump(scenario, sort_keys=False))
        scenario = path
    return list(run_scenario(Path(scenario), out, seed=seed, formats=formats))
