"""Command line: parse, load config, call one library function, map errors to exit codes.

Exit codes: 0 success, 1 a trip failed, 2 usage or config error, 3 unreadable or corrupt
input with nothing usable, 4 another batch holds the output folder, 5 an output cannot be
written (disk full, read-only, permission, a link inside the output folder).  User errors print one or two lines; ``--debug`` shows the
traceback.

Each command imports its job (``jobs/``, ``io/``, ``batch/``) inside its function: the
pipeline and its libraries cost 0.3-0.5 s to import, which ``vehest --help`` (0.06 s) and
``vehest info`` (0.3 s) would otherwise pay.  These are the package's only local imports
besides the optional C scanner and heavy third-party libraries.
"""

from __future__ import annotations

import json
import logging
import os
import sys
from contextlib import contextmanager
from pathlib import Path

import click

from . import __version__
from .console import emit, is_tty, setup as setup_console
from .errors import EXIT_OUTPUT, EXIT_TRIP_FAILED, EXIT_USAGE, WRITE_ERRNOS, ConfigError, VehestError, output_error
from .terrain.settings import WHEELS, TrainSettings

log = logging.getLogger("vehest")


class State:
    debug = False
    quiet = False


def _say_config(path, how: str) -> None:
    """One line on stderr naming the config a command found (nothing when ``-c`` gave it)."""
    if how != "-c" and path is not None:
        emit("config", how if "own config" in how else f"{path} ({how})")


def _load(config: str | None, pipeline: bool = True, near=None, light: bool = False):
    """The config for a command (``jobs/configs.py``: ``-c``, ``$VEHEST_CONFIG``, a parquet trip
    table's own (the config it was ingested with, kept in its metadata), the nearest
    ``vehest.yaml`` to the log, ``./vehest.yaml``, the built-in default), its pipeline parsed
    when the command runs one; one line on stderr says which (``light``: with no config file, the
    pydantic-free defaults of ``noconfig.py``, for ``info`` and ``ingest``).  Imported here, not at the top:
    pydantic and the pipeline's imports (scipy, filterpy, the step models) cost 0.1 s and 0.3 s
    that ``vehest --help`` and ``vehest info`` / ``ingest`` (``pipeline=False``) do not need."""
    from .jobs.configs import find

    if pipeline and not config and not os.environ.get("VEHEST_CONFIG") and isinstance(near, Path) \
            and near.suffix == ".parquet" and near.is_file():
        from .jobs.configs import table_config

        found = table_config(near)  # a trip table keeps the config it was ingested with
        if found:
            cfg, how = found
            _say_config(near, how)
            cfg._found_by = how
            return cfg
    path, how = find(config, near if not isinstance(near, str) or "://" not in near else None, builtin=pipeline)
    _say_config(path, how)
    if not pipeline and not path and light:  # read-only commands with no config: no pydantic (noconfig.py)
        from .noconfig import NoConfig

        cfg = NoConfig()
    elif not pipeline:
        from .config import config_from_dict, load_config

        cfg = load_config(path) if path else config_from_dict({}, source="(no config)")
    else:
        from .jobs.configs import load

        cfg = load(path)
    cfg._found_by = how
    return cfg


class _LogArg(click.ParamType):
    """A log: a local path (a ``Path``) or an fsspec URL such as ``s3://b/trip.blf`` or
    ``memory://x.mcap`` (kept as the string; the readers open it without a local copy)."""

    name = "LOG"

    def convert(self, value, param, ctx):
        text = str(value)
        if "://" in text and not text.startswith("file://"):
            return text
        return Path(text.removeprefix("file://"))


LOG = _LogArg()


def _name(log) -> str:
    return str(log).rstrip("/").split("/")[-1]


def _preload(module: str):
    """Import ``module`` on a daemon thread and return the thread (``join`` before use).  The
    import overlaps the read: the main thread spends much of it in numpy loops that release the
    GIL (1 M-frame ``ingest --dbc``: 0.75 -> 0.71 s, median of 9 alternating runs).  A failure
    is left to the real import, which reports it."""
    import threading

    def run():
        try:
            __import__(module)
        except BaseException:  # noqa: BLE001 - the caller's own import raises it where it is handled
            pass

    thread = threading.Thread(target=run, name="vehest-preload", daemon=True)
    thread.start()
    return thread


@contextmanager
def _progress(label: str, enabled: bool):
    """A byte-based progress bar on stderr; silent when not a TTY or with --quiet."""
    if not enabled or State.quiet or not is_tty():
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, DownloadColumn, Progress, TimeRemainingColumn, TransferSpeedColumn

    with Progress("[progress.description]{task.description}", BarColumn(), DownloadColumn(),
                  TransferSpeedColumn(), TimeRemainingColumn(), console=Console(stderr=True),
                  transient=True) as bar:
        task = bar.add_task(label, total=None)

        def update(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total or None)

        yield update


@contextmanager
def _status():
    """A spinner with a line of status on stderr (TTY only, not with --quiet)."""
    if State.quiet or not is_tty():
        yield None
        return
    from rich.console import Console

    with Console(stderr=True).status("working") as st:
        yield lambda text: st.update(text)


def _warn(warnings: list[str]) -> None:
    for w in warnings:
        emit("warning", w)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vehest")
@click.option("--debug", is_flag=True, help="Show tracebacks and debug logging.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bars or warnings on stderr.")
@click.option("--log-json", is_flag=True, help="Warnings and errors on stderr as one JSON object per line (for cron).")
@click.pass_context
def cli(ctx: click.Context, debug: bool, quiet: bool, log_json: bool) -> None:
    """vehest: vehicle logs (BLF, ASC, MCAP, MF4, candump, TRC) to trip tables, mass estimates
    and terrain maps."""
    State.debug, State.quiet = debug, quiet
    setup_console(debug, quiet, log_json, ctx.invoked_subcommand)


J1939_OPTION = click.option(
    "--j1939/--no-j1939", "j1939", default=None,
    help="Match 29-bit ids by J1939 PGN (ignoring priority and source address). Default: when a DBC says J1939 "
         "(ProtocolType J1939, or J1939PG frames), or sources.j1939 in the config.")


def _with_j1939(cfg, j1939: bool | None):
    return cfg if j1939 is None else cfg.with_overrides({"sources": {"j1939": j1939}}, source="--j1939")


@cli.command()
@click.argument("log_file", metavar="LOG", type=LOG)
@click.option("-c", "--config", type=click.Path(dir_okay=False), help="YAML config (channels, sources, resample).")
@click.option("--dbc", "dbc", multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              help="DBC/KCD/ARXML file (repeatable); with no channel mapping, every signal becomes a column.")
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path),
              help="Parquet file to write (atomically); with --raw, a folder.")
@click.option("--rate", type=float, help="Grid rate in Hz (overrides resample.rate_hz).")
@click.option("--all-signals", is_flag=True, help="Decode every DBC signal even when the config maps channels.")
@click.option("--raw", is_flag=True, help="Every message at its own timestamps, no resampling: -o is a folder "
              "with one parquet file per message (and per MCAP topic) and index.json.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary instead of text.")
@J1939_OPTION
def ingest(log_file, config: str | None, dbc: tuple[Path, ...], output: Path, rate: float | None,
           all_signals: bool, raw: bool, as_json: bool, j1939: bool | None) -> None:
    """Decode LOG into a time-aligned parquet trip table."""
    from .io.ingest import ingest_log
    from .io.tripfile import write_trip

    cfg = _with_j1939(_load(config, pipeline=False, near=log_file, light=True), j1939)
    if rate is not None:  # validated like the file's resample.rate_hz (> 0, at most 100 kHz)
        cfg = cfg.with_overrides({"resample": {"rate_hz": rate}}, source="--rate")
    if not cfg.sources.dbc and not dbc and not _name(log_file).lower().endswith((".mcap", ".mf4", ".mdf")):
        raise click.UsageError("CAN logs need a DBC: pass --dbc FILE or set sources.dbc in the config")
    if not raw and output.is_dir():
        raise click.UsageError(f"-o {output} is a folder; give a .parquet file (or use --raw for a folder)")
    if raw and output.exists() and not output.is_dir():
        raise click.UsageError(f"-o {output} is a file; --raw writes a folder (give a new or folder path)")
    if raw:
        from .io.raw import ingest_raw

        with _progress(f"reading {_name(log_file)}", True) as progress:
            index = ingest_raw(log_file, cfg, output, list(dbc), progress)
        _warn(index["warnings"])
        if as_json:
            click.echo(json.dumps(index, indent=2))
        else:
            rows = sum(f["rows"] for f in index["files"].values())
            click.echo(f"{output}/: {len(index['files'])} tables, {rows} rows at their own timestamps")
        return
    preload = _preload("pyarrow.parquet")  # the writer's (0.07 s), imported while the log is read
    with _progress(f"reading {_name(log_file)}", True) as progress:
        trip = ingest_log(log_file, cfg, list(dbc), progress, all_signals=True if all_signals else None)
    preload.join()
    write_trip(trip, output)
    rep = trip.meta["reader"]
    _warn(trip.meta["warnings"])
    summary = {"output": str(output), "rows": len(trip), "channels": trip.channels,
               "duration_s": trip.meta["duration_s"], "rate_hz": trip.meta["rate_hz"],
               "data_frames": rep["data_frames"], "truncated": rep["truncated"], "warnings": trip.meta["warnings"]}
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        click.echo(f"{output}: {len(trip)} rows x {len(trip.channels)} channels, "
                   f"{trip.meta['duration_s']:.1f} s at {trip.meta['rate_hz']:g} Hz "
                   f"({rep['data_frames']} data frames read)")


@cli.command()
@click.argument("log_file", metavar="LOG", type=LOG)
@click.option("-c", "--config", type=click.Path(dir_okay=False), help="YAML config (for its DBC files).")
@click.option("--dbc", "dbc", multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              help="DBC file (repeatable): name the ids and count what it decodes.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (duration_s, data_frames, error_frames, "
              "remote_frames, ids[], topics[], dbc{}).")
@J1939_OPTION
def info(log_file, config: str | None, dbc: tuple[Path, ...], as_json: bool, j1939: bool | None) -> None:
    """Show what LOG holds: duration, ids/topics with counts and rates (29-bit ids also as J1939
    PGN and source address), DBC coverage."""
    from .io.info import log_info

    cfg = _with_j1939(_load(config, pipeline=False, near=log_file, light=True), j1939)
    with _progress(f"reading {_name(log_file)}", True) as progress:
        out = log_info(log_file, cfg, list(dbc), progress)
    if as_json:
        click.echo(json.dumps(out, indent=2))
        return
    _warn(out["warnings"])
    _print_info(out)


@cli.command()
@click.argument("log_file", metavar="LOG|TRIP.parquet", type=LOG)
@click.option("-c", "--config", type=click.Path(dir_okay=False), help="YAML config (vehicle, channels, pipeline).")
@click.option("--dbc", "dbc", multiple=True, type=click.Path(dir_okay=False, path_type=Path), help="Extra DBC files.")
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Output folder (default: out/<log name>).")
@click.option("--json", "as_json", is_flag=True, help="Print summary.json instead of the table.")
@J1939_OPTION
def estimate(log_file, config: str | None, dbc: tuple[Path, ...], out_dir: Path | None, as_json: bool,
             j1939: bool | None) -> None:
    """Estimate mass from LOG (or a trip table): summary.json and traces.csv in OUTDIR."""
    from .jobs.estimate import estimate_trip

    cfg = _with_j1939(_load(config, near=log_file), j1939)
    out_dir = out_dir or Path("out") / _name(log_file).split(".")[0]
    with _progress(f"reading {_name(log_file)}", True) as progress, _status() as status:
        summ, files = estimate_trip(log_file, cfg, list(dbc), out_dir, progress, status)
    if as_json:
        click.echo(json.dumps(summ, indent=2))
        return
    _warn(summ["warnings"])
    _print_estimates(summ, files)


def _interval(value, std) -> str:
    return "-" if value is None or std is None else f"{value - 1.96 * std:.0f}-{value + 1.96 * std:.0f}"


def _print_estimates(summ: dict, files: list[Path]) -> None:
    """The estimates as a table that fits 80 columns: the numbers never wrap (only the flags
    do), the quantity shortened to what the mass is of."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    con = Console(width=None if sys.stdout.isatty() else 100)
    tr = summ["trip"]
    dist = f", {tr['distance_m'] / 1000:.1f} km" if tr.get("distance_m") else ""
    con.print(f"[bold]{tr['source']}[/bold]  {tr['duration_s']:.0f} s{dist}", soft_wrap=True)
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False, show_edge=False)
    for name, kw in (("estimator", {}), ("of", {}), ("kg", {"justify": "right"}),
                     ("95 % kg", {"justify": "right"}), ("conv.", {}), ("t 5 % s", {"justify": "right"}),
                     ("flags", {"overflow": "fold", "ratio": 1})):
        table.add_column(name, no_wrap=name != "flags", **kw)
    of = {"sprung_mass": "sprung", "total_mass": "total"}
    for name, e in summ["estimates"].items():
        val = "-" if e["value_kg"] is None else f"{e['value_kg']:.0f}"
        ttc = "-" if e["time_to_converge_s"] is None else f"{e['time_to_converge_s']:.0f}"
        table.add_row(name, of.get(e["quantity"], e["quantity"]), val, _interval(e["value_kg"], e["std_kg"]),
                      "yes" if e["converged"] else "no", ttc, ", ".join(e.get("flags", [])))
    m = summ["mass"]
    if m["total_kg"] is not None:
        lo, hi = m["interval_95_kg"]
        table.add_row("[bold]fused[/bold]", "total", f"[bold]{m['total_kg']:.0f}[/bold]", f"{lo:.0f}-{hi:.0f}", "",
                      "", ", ".join(m.get("flags", [])))
    if table.row_count:
        con.print(table)
    else:
        con.print("no estimator ran on this trip (the warnings say why; summary.json keeps them)")
    if m["total_kg"] is None:
        con.print(f"no total mass: {m['method'].removeprefix('none: ')}")
    else:
        lo, hi = m["interval_95_kg"]
        con.print(f"total mass {m['total_kg']:.0f} kg, 95 % interval {lo:.0f}-{hi:.0f} kg ({m['method']})")
    r = summ.get("reported_weight")
    if r:
        diff = (f"; vehest's total differs by {r['difference_kg']:+.0f} kg ({r['difference_pct']:+.1f} %)"
                if r["difference_kg"] is not None else "")
        con.print(f"the vehicle reports {r['value_kg']:.0f} kg (J1939 CVW){diff}")
    ter = summ.get("terrain")
    if ter:
        con.print("terrain: " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in ter["fractions"].items())
                  + f"; {ter['impulses']} impulses")
    con.print("wrote " + ", ".join(str(p) for p in files), soft_wrap=True)


@cli.command()
@click.argument("inputs", nargs=-1, required=True)
@click.option("-c", "--config", type=click.Path(dir_okay=False),
              help="YAML config for every trip (default: $VEHEST_CONFIG, the nearest vehest.yaml to the first input, "
                   "./vehest.yaml, the built-in default).")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Output folder: OUT/<vehicle>/<trip>/, fleet.parquet, mass_history.parquet, manifest.json.")
@click.option("--jobs", "-j", type=int, default=1, show_default=True, help="Local worker processes.")
@click.option("--dask", "dask", metavar="ADDRESS", help="Run on a Dask scheduler (tcp://host:8786), or 'local' for "
              "a LocalCluster of --jobs workers.")
@click.option("--vehicle-pattern", help="Regex with a named group 'vehicle' searched in each log's path "
              "(default: the log's folder name).")
@click.option("--overload-kg", type=float, help="Flag trips whose 95 % interval is above this total mass.")
@click.option("--dry-run", is_flag=True, help="List what would run, skip or be redone; change nothing.")
@click.option("--json", "as_json", is_flag=True, help="Print the run's report as JSON.")
def batch(inputs: tuple[str, ...], config: str | None, out_dir: Path, jobs: int, dask: str | None, vehicle_pattern: str | None,
          overload_kg: float | None, dry_run: bool, as_json: bool) -> None:
    """Estimate every log in INPUTS (files, folders, globs, fsspec URLs) into OUT; safe to rerun,
    to kill and to overlap."""
    from .batch.run import BatchOptions, run_batch

    if jobs < 1:
        raise ConfigError("--jobs must be >= 1")
    from .jobs.configs import find

    path, how = find(config, inputs[0] if "://" not in inputs[0] and not any(c in inputs[0] for c in "*?[") else None)
    _say_config(path, how)
    config = str(path) if path else None
    opts = BatchOptions(jobs, dask, dry_run, vehicle_pattern, overload_kg)
    if dry_run:
        run_batch(list(inputs), config, out_dir, opts, echo=click.echo)
        return
    with _batch_progress() as progress:
        rep = run_batch(list(inputs), config, out_dir, opts, progress)
    if as_json:
        click.echo(json.dumps({"done": rep.done, "skipped": rep.skipped, "failed": rep.failed,
                               "unsupported": rep.unsupported, "seconds": rep.seconds, "files": rep.files},
                              indent=2, default=str))
    else:
        unsupported = sum(rep.unsupported.values())
        kinds = ", ".join(f"{n} {k}" for k, n in rep.unsupported.items())
        click.echo(f"{rep.done} done, {rep.skipped} skipped (unchanged), {len(rep.failed)} failed"
                   + (f", {unsupported} not logs ({kinds})" if unsupported else "")
                   + f" in {rep.seconds:.1f} s; wrote {', '.join(rep.files[:3])}")
        for f in rep.failed:
            emit("failed", f"{f.get('vehicle') or '-'}/{f.get('trip')}: {f.get('error')}")
    if rep.failed:
        sys.exit(EXIT_TRIP_FAILED)


@contextmanager
def _batch_progress():
    """A progress bar with trips done, failed, skipped and throughput (TTY, not --quiet)."""
    if State.quiet or not is_tty():
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn("batch"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.description}"),
                  TimeRemainingColumn(), transient=True) as bar:
        task = bar.add_task("", total=None)

        def update(done, failed, skipped, total, per_min):
            bar.update(task, completed=done + failed, total=total,
                       description=f"{failed} failed, {skipped} skipped, {per_min:.1f} trips/min")

        yield update


@cli.command()
@click.argument("out_dir", metavar="OUTDIR", type=click.Path(file_okay=False, path_type=Path))
@click.option("--fleet", is_flag=True, help="OUTDIR is a `vehest batch` folder: rebuild its fleet.html from "
              "fleet.parquet and mass_history.parquet.")
@click.option("--static", is_flag=True, help="Plots as PNG images (matplotlib) instead of zoomable ones.")
def report(out_dir: Path, fleet: bool, static: bool) -> None:
    """Rebuild OUTDIR/report.html from the files `vehest estimate` wrote there (with --fleet,
    OUTDIR/fleet.html from a batch's fleet tables).  The plots are interactive (zoom, pan,
    linked time axes, hover; BokehJS inlined, so the page works offline) unless --static."""
    if fleet:
        from .report.fleet import write_fleet_page

        click.echo(f"wrote {write_fleet_page(out_dir)}")
        return
    from .report.html import write_report

    click.echo(f"wrote {write_report(out_dir, static=static)}")


@cli.command("init-config")
@click.argument("log_file", metavar="LOG", type=LOG)
@click.option("--dbc", "dbc", multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              help="DBC file (repeatable): its signals are matched to the canonical channels.")
@J1939_OPTION
def init_config(log_file, dbc: tuple[Path, ...], j1939: bool | None) -> None:
    """Print a commented starting config for LOG (vehest init-config LOG > vehest.yaml):
    standard ROS 2 topics and recognisable DBC signals mapped, the rest listed."""
    from .config import config_from_dict
    from .jobs.init_config import init_config as make

    cfg = _with_j1939(config_from_dict({}, source="(no config)"), j1939)
    with _progress(f"reading {_name(log_file)}", True) as progress:
        click.echo(make(log_file, cfg, list(dbc), progress), nl=False)


@cli.command("convert-model")
@click.argument("model_dir", metavar="MODEL_DIR", type=click.Path(file_okay=False, path_type=Path))
@click.option("--trust-pickle", is_flag=True, help="Load the folder's pickle (this runs whatever code it holds): "
              "only for a folder you made or whose origin you trust.")
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Write the converted folder here instead of in place (in place removes the pickle).")
def convert_model(model_dir: Path, trust_pickle: bool, out_dir: Path | None) -> None:
    """Convert a model folder of vehest 0.1 (model.pkl) to arrays (model.npz), which load
    without running code."""
    from .jobs.convert import convert_model as convert

    r = convert(model_dir, trust_pickle, out_dir)
    click.echo(f"wrote {r['model']} ({r['kind']} model, arrays reproduce the pickle on {r['probe_rows']} probe rows"
               + ("; model.pkl removed)" if r["pickle_removed"] else ")"))


@cli.command("calibrate-longitudinal")
@click.argument("trips", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--masses", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="CSV with columns file,total_mass_kg (one row per trip).")
@click.option("-c", "--config", type=click.Path(dir_okay=False), help="YAML config (vehicle, channels, the "
              "longitudinal step's settings).")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Model folder to write (model.json, model.npz).")
@click.option("--hybrid/--no-hybrid", default=True, help="Also train the hybrid neural-network model (default: yes).")
@click.option("--hidden", default="10,5,2", help="Hidden layer sizes of the hybrid network (default 10,5,2).")
@click.option("--json", "as_json", is_flag=True, help="Print the model's metadata as JSON.")
def calibrate_longitudinal(trips: tuple[Path, ...], masses: Path, config: str | None, out_dir: Path, hybrid: bool,
                           hidden: str, as_json: bool) -> None:
    """Fit the longitudinal force model on TRIPS of known mass; write a model folder that
    `longitudinal` pipeline steps load with `model: <folder>`."""
    from .jobs.calibrate import calibrate_logs

    try:
        layers = tuple(int(x) for x in hidden.split(",") if x.strip())
    except ValueError:
        raise ConfigError("--hidden: comma-separated layer sizes, e.g. 10,5,2") from None
    cfg = _load(config)
    with _progress("cross-validating", True) as progress, _status() as status:
        meta = calibrate_logs(list(trips), masses, cfg, out_dir, hybrid, layers, progress, status)
    if as_json:
        click.echo(json.dumps(meta, indent=2))
        return
    for kind in ("calibrated", "hybrid"):
        if kind in meta:
            k = meta[kind]
            click.echo(f"{kind:10s} leave-one-trip-out rms error {k['cv_rms_error_kg']:.1f} kg, "
                       f"model std {100 * k['model_rel_sd']:.1f} %")
    for c in meta["calibrated"]["cv"]:
        click.echo(f"  held out {c['trip']}: {c['mass_kg']:.0f} kg, estimated {c['estimate_kg']:.0f} kg "
                   f"({c['error_kg']:+.0f} kg)")
    units = {"rolling_resistance": "", "constant_force_n": " N", "effective_wheel_radius_m": " m",
             "rotating_mass_kg": " kg", "cda_m2": " m^2", "engine_inertia_kgm2": " kg m^2"}
    phys = meta["calibrated"]["physical"]
    click.echo("fitted: " + ", ".join(f"{(n.rsplit('_', 1)[0] if units[n].strip() else n).replace('_', ' ')} {v:.4g}{units[n]}"
                                      for n, v in phys.items() if v is not None))
    for name, free in meta["calibrated"].get("at_bounds", {}).items():
        emit("warning", f"{name} was held at its physical limit (the unconstrained fit gave {free:.4g}): these trips "
                        "do not separate it from the other forces; add trips at other speeds and loads")
    click.echo(f"wrote {meta['model']}")


_TS = TrainSettings()  # train-terrain's defaults live in terrain/settings.py


@cli.command("train-terrain")
@click.argument("folder", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("-c", "--config", type=click.Path(dir_okay=False), help="YAML config (vehicle quarter car, channels).")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Model folder to write (model.json, model.npz).")
@click.option("--channel", "channels", multiple=True, help="Wheel-carrier accelerometer channel (repeatable: "
              "features averaged over the wheels; default: all four accel_z_fl/fr/rl/rr).")
@click.option("--rate", "rate_hz", type=float, default=_TS.rate_hz, show_default=True,
              help="Rate the accelerometer is read at [Hz].")
@click.option("--segment-m", type=float, default=_TS.segment_m, show_default=True,
              help="Segment length [m] (the paper: 4).")
@click.option("--overlap", type=float, default=_TS.overlap, show_default=True, help="Segment overlap (0-0.9).")
@click.option("--max-speed", "max_speed_mps", type=float, default=_TS.max_speed_mps, show_default=True,
              help="Top speed the model must handle [m/s]; sets the feature band.")
@click.option("--no-impulses", is_flag=True, help="Do not cut impulses out of the profile.")
@click.option("--threshold", type=float, default=_TS.threshold, show_default=True, help="Probability below "
              "which a segment is 'unknown'.")
@click.option("--change-m", type=click.FloatRange(0, 1e7), default=_TS.change_m, show_default=True,
              help="Mean distance between surface changes [m], the continuity prior stored in the model (0: each "
              "segment on its own).")
@click.option("--level-augment-db", type=click.FloatRange(0, 20), default=_TS.level_augment_db, show_default=True,
              help="Train also on copies of each segment through an unknown gain of this sd [dB], so that another "
              "car's level does not decide its class (0: none).")
@click.option("--folds", type=int, default=_TS.folds, show_default=True, help="Cross-validation folds.")
@click.option("--exclude", multiple=True, help="A label to leave out of training (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Print the training report as JSON.")
def train_terrain(folder: Path, config: str | None, out_dir: Path, channels: tuple[str, ...], rate_hz: float,
                  segment_m: float,
                  overlap: float, max_speed_mps: float, no_impulses: bool, threshold: float, change_m: float,
                  level_augment_db: float, folds: int, exclude: tuple[str, ...], as_json: bool) -> None:
    """Train a terrain classifier on the logs of FOLDER and its labels.csv
    (file,t_start,t_end,label; seconds since each log's first frame)."""
    from .terrain.training import train_terrain as train

    if not 0 <= overlap < 0.95:
        raise ConfigError("--overlap must be in [0, 0.95)")
    if folds < 2:
        raise ConfigError("--folds must be >= 2")
    cfg = _load(config, near=folder)
    ts = TrainSettings(list(channels) or list(WHEELS), rate_hz, segment_m, overlap, max_speed_mps=max_speed_mps, impulses=not no_impulses,
                       threshold=threshold, folds=folds, exclude=list(exclude), change_m=change_m,
                       level_augment_db=level_augment_db)
    with _progress("reading logs", True) as p_logs, _progress("grid search", True) as p_fit:
        report = train(folder, cfg, out_dir, ts, p_logs, p_fit)
    if as_json:
        click.echo(json.dumps(report, indent=2))
        return
    _print_training(report)


def _print_training(r: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console(width=None if sys.stdout.isatty() else 110)
    cv = r["cv"]
    con.print(f"{r['segments']} segments from {len(r['logs'])} logs, band {r['band_cpm'][0]:.2f}-"
              f"{r['band_cpm'][1]:.2f} cycles/m; best of the grid search: "
              + ", ".join(f"{k.rsplit('__', 1)[-1]} = {v:g}" for k, v in r["best_params"].items()))
    _warn(r.get("notes", []))
    grouping = r["cv_grouping"]
    held = "ungrouped: optimistic" if "ungrouped" in grouping else f"each holding out whole {grouping.split(' ', 1)[-1]}"
    con.print(f"cross-validated ({r['cv_folds']} folds, {held}): "
              f"{100 * cv['correct']:.1f} % correct, {100 * cv['unknown']:.1f} % unknown, "
              f"{100 * cv['wrong']:.1f} % wrong, {100 * cv['correct_of_labelled']:.1f} % of labelled correct")
    own = r.get("cv_each_segment")
    if own and r.get("change_m"):
        con.print(f"  (with the continuity prior, one change per {r['change_m']:g} m; each segment on its own: "
                  f"{100 * own['correct']:.1f} % correct, {100 * own['correct_of_labelled']:.1f} % of labelled)")
    cm = r["cv_confusion"]
    t = Table("true \\ predicted", *cm["columns"], "correct")
    for name, row in zip(cm["rows"], cm["counts"]):
        t.add_row(name, *[str(v) for v in row], f"{100 * r['cv_per_class_correct'][name]:.1f} %")
    con.print(t)
    con.print(f"wrote {r['model']}")


@cli.command()
@click.argument("log_file", metavar="LOG|TRIP.parquet", type=LOG)
@click.option("--model", "model_dir", required=True, type=click.Path(path_type=Path), help="Terrain model folder.")
@click.option("-c", "--config", type=click.Path(dir_okay=False), help="YAML config (channels, vehicle).")
@click.option("--dbc", "dbc", multiple=True, type=click.Path(dir_okay=False, path_type=Path), help="Extra DBC files.")
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Output folder (default: out/<log name>).")
@click.option("--change-m", type=click.FloatRange(0, 1e7), help="Mean distance between surface changes [m]: the "
              "continuity prior along the road (default: the model's, 250 m; 0: each segment on its own).")
@click.option("--json", "as_json", is_flag=True, help="Print the terrain summary as JSON.")
def classify(log_file, model_dir: Path, config: str | None, dbc: tuple[Path, ...], out_dir: Path | None,
             change_m: float | None, as_json: bool) -> None:
    """Classify the terrain along LOG: OUTDIR/terrain.csv and OUTDIR/impulses.csv."""
    from .jobs.classify import classify_log
    from .report.outputs import write_terrain

    cfg = _load(config, near=log_file)
    out_dir = out_dir or Path("out") / _name(log_file).split(".")[0]
    with _status() as status:
        if status is not None:
            status("classifying terrain")
        res = classify_log(log_file, model_dir, cfg, list(dbc), change_m)
    files = write_terrain(out_dir, res)
    if as_json:
        click.echo(json.dumps(res.summary, indent=2))
        return
    _warn(res.notes)
    fr = ", ".join(f"{k} {100 * v:.0f} %" for k, v in res.summary["fractions"].items())
    click.echo(f"{res.summary['segments']} segments over {res.summary['distance_m'] / 1000:.2f} km: {fr}; "
               f"{res.summary['impulses']} impulses")
    click.echo("wrote " + ", ".join(str(p) for p in files))


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the logs, truth.json (and labels.csv for a set).")
@click.option("--seed", type=int, help="Random seed (default: the scenario's); same seed, identical files.")
@click.option("--format", "formats", help="Comma-separated formats: blf,asc,mcap (default: the scenario's).")
@click.option("--json", "as_json", is_flag=True, help="Print the written files as JSON.")
def simulate(scenario: Path, out_dir: Path, seed: int | None, formats: str | None, as_json: bool) -> None:
    """Simulate the trips of SCENARIO (YAML) into log files with their ground truth."""
    from .sim.scenario import run_scenario

    fmts = None
    if formats:
        fmts = [f.strip().lower() for f in formats.split(",") if f.strip()]
        bad = [f for f in fmts if f not in ("blf", "asc", "mcap")]
        if bad:
            raise click.UsageError(f"--format: unknown {', '.join(bad)} (use blf, asc, mcap)")
    with _status() as status:
        written = run_scenario(scenario, out_dir, seed=seed, formats=fmts, status=status)
    if as_json:
        click.echo(json.dumps([str(p) for p in written], indent=2))
    else:
        for p in written:
            click.echo(str(p))


@cli.command("simulate-truck")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the candump log of the J1939 bus and its truth.json.")
@click.option("--seed", type=int, default=1, show_default=True, help="Random seed: the route, mass, wind ...")
@click.option("--minutes", type=click.FloatRange(1, 240), help="Trip length (default: 20-60 min, random).")
@click.option("--gross-kg", type=click.FloatRange(5_000, 60_000), help="Gross mass (default: 15-44 t, random).")
@click.option("--payload-change/--no-payload-change", default=None, help="Load or unload at a stop (default: a "
              "third of the seeds do).")
@click.option("--imu/--no-imu", default=True, show_default=True, help="Send VDC2's longitudinal acceleration.")
def simulate_truck(out_dir: Path, seed: int, minutes: float | None, gross_kg: float | None,
                   payload_change: bool | None, imu: bool) -> None:
    """Simulate a heavy truck's trip on its J1939 bus (estimate it with -c configs/j1939-truck.yaml)."""
    from .sim.j1939_bus import write_truck_trip

    with _status() as status:
        if status is not None:
            status(f"simulating the truck's trip (seed {seed})")
        written = write_truck_trip(out_dir, seed, minutes, gross_kg, payload_change, imu)
    for p in written:
        click.echo(str(p))


def _print_info(out: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    con.print(f"[bold]{out['file']}[/bold]  format {out['format']}, {out['duration_s']:.3f} s, "
              f"{out['data_frames']} data frames, {out['error_frames']} error frames, "
              f"{out['remote_frames']} remote frames" + (" [red](truncated)[/red]" if out["truncated"] else ""))
    if out["ids"]:
        t = Table("id", "ext", "J1939 PGN / SA", "bus", "count", "rate Hz", "message")
        for r in out["ids"]:
            j = f"{r['pgn']} (0x{r['pgn']:05X}) / {r['source_address']}" if "pgn" in r else ""
            t.add_row(r["id"], "x" if r["extended"] else "", j, str(r["bus"]), str(r["count"]), f"{r['rate_hz']:.2f}",
                      r["message"] or "-")
        con.print(t)
    if out["topics"]:
        t = Table("topic", "count", "rate Hz", "schema", "encoding", "fields")
        for r in out["topics"]:
            t.add_row(r["topic"], str(r["count"]), f"{r['rate_hz']:.2f}", r["schema"] or "-", r["encoding"] or "-",
                      str(r["fields"]))
        con.print(t)
    if "dbc" in out:
        d = out["dbc"]
        con.print(f"DBC decodes {d['decoded_frames']} frames; {d['unknown_frames']} frames of "
                  f"{len(d['unknown_ids'])} unknown ids" + ("; frames shorter than the DBC says: "
                                                             + ", ".join(f"{n} {k}" for k, n in d["short_frames"].items())
                                                             if d["short_frames"] else ""))


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the click group, turning errors into messages and exit codes."""
    args = argv if argv is not None else sys.argv[1:]
    debug = "--debug" in args
    from .console import Style

    Style.json = "--log-json" in args  # before click parses: a usage error is JSON too
    try:
        cli.main(args=argv, prog_name="vehest", standalone_mode=False)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        if Style.json:
            emit("error", exc.format_message(), exit_code=EXIT_USAGE)
        else:
            exc.show()
        sys.exit(EXIT_USAGE)
    except click.exceptions.Abort:
        emit("error", "aborted", exit_code=EXIT_TRIP_FAILED)
        sys.exit(EXIT_TRIP_FAILED)
    except VehestError as exc:
        if debug:
            raise
        emit("error", exc, exit_code=exc.exit_code)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        emit("error", "interrupted", exit_code=130)
        sys.exit(130)
    except OSError as exc:
        if debug or exc.errno not in WRITE_ERRNOS:
            if debug:
                raise
            emit("internal error", f"{type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
                 exit_code=EXIT_TRIP_FAILED)
            sys.exit(EXIT_TRIP_FAILED)
        emit("error", output_error(exc.filename or "an output", exc), exit_code=EXIT_OUTPUT)
        sys.exit(EXIT_OUTPUT)
    except Exception as exc:  # an internal error: short message unless --debug
        if debug:
            raise
        emit("internal error", f"{type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
             exit_code=EXIT_TRIP_FAILED)
        sys.exit(EXIT_TRIP_FAILED)
    sys.exit(0)


if __name__ == "__main__":
    main()
