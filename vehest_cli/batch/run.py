"""Running a batch: discover, plan against the manifest, execute on a local process pool or a
Dask cluster, record each finished trip, write the fleet tables.

Only this (main) process writes the manifest, the logs and the fleet tables; workers write
their trip folder (atomically) and return a row.  The same rows come back whatever runs them,
so a local pool and Dask give identical files.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import LogFormatError, output_error
from ..io.formats import SUFFIXES
from ..io.sources import sha256_of
from ..jobs.configs import load as _load
from .discover import TripJob, discover
from .fleet import write_fleet
from .lock import OutputLock
from .manifest import Manifest, config_hash
from .worker import die_with_parent, no_links, process_trip


@dataclass
class BatchOptions:
    jobs: int = 1
    dask: str | None = None  # scheduler address, or "local" for a LocalCluster
    dry_run: bool = False
    vehicle_pattern: str | None = None
    overload_kg: float | None = None


@dataclass
class BatchReport:
    planned: list[tuple[str, str]] = field(default_factory=list)  # (key, action)
    done: int = 0
    skipped: int = 0
    failed: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    files: list[str] = field(default_factory=list)
    unsupported: dict[str, int] = field(default_factory=dict)  # files found that are not logs, by suffix


class _Log:
    """Structured log: one JSON object per line in ``OUT/batch.log.jsonl``.  A log line that
    cannot be written (disk full) is dropped and ``lost`` counted: the log must not stop the
    trips, whose results the manifest records."""

    def __init__(self, path: Path):
        no_links(path.parent, path.name)
        try:
            self.fh = open(path, "a", buffering=1)
        except OSError as exc:
            raise output_error(path, exc) from None
        self.lost = 0

    def __call__(self, event: str, **kw) -> None:
        try:
            self.fh.write(json.dumps({"time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "event": event, **kw},
                                     default=str) + "\n")
        except OSError:
            self.lost += 1

    def close(self) -> None:
        try:
            self.fh.close()
        except OSError:
            self.lost += 1


def _clean_stale(out_dir: Path) -> int:
    """Remove what killed runs left in ``OUT/.tmp`` (under the lock: no other run is writing)."""
    tmp = no_links(out_dir, ".tmp")
    if not tmp.is_dir():
        return 0
    n = 0
    for entry in tmp.iterdir():
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        n += 1
    return n


def _local_pool(jobs: int):
    """A process pool whose workers all exist before the batch takes its lock (forked workers
    would otherwise inherit the lock's descriptor and hold it after the main process is
    killed), and which die with the main process (``worker.die_with_parent``)."""
    from concurrent.futures import ProcessPoolExecutor

    _warm_imports()  # forked workers inherit them instead of each importing for seconds
    ex = ProcessPoolExecutor(jobs, initializer=die_with_parent, initargs=(os.getpid(),))
    for f in [ex.submit(os.getpid) for _ in range(jobs)]:  # forks every worker now
        f.result()
    return ex


def _warm_imports() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401
    import sklearn.svm  # noqa: F401

    from ..jobs import estimate  # noqa: F401
    from ..report import html  # noqa: F401
    from ..steps import terrain  # noqa: F401


TRIM_KEY = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"
DASK_TRIM_DEFAULT = 65536  # what distributed's own config sets


def cluster_settings() -> dict:
    """The dask config for ``local_cluster``: distributed's default trim threshold dropped."""
    import dask

    return {TRIM_KEY: None} if dask.config.get(TRIM_KEY, None) == DASK_TRIM_DEFAULT else {}


def local_cluster(workers: int):
    """A ``LocalCluster`` of single-threaded worker processes with glibc's own allocator
    settings.  Distributed's nannies start their workers with ``MALLOC_TRIM_THRESHOLD_=65536``
    (``distributed.nanny.pre-spawn-environ``), which returns freed memory to the system at once:
    numpy's large temporaries are then faulted in afresh every time.  A trip took 1.2x longer on
    a Dask worker than on the local pool's (`benchmarks/bench_batch.py`); a loop of 1.6 MB numpy
    temporaries 18.9 s against 14.0 s without the setting.  A value the user configured is kept."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(cluster_settings()):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)


def _completed(opts: BatchOptions, tasks: list[tuple[object, tuple]], pool=None):
    """Run ``process_trip(*args)`` for each ``(tag, args)``; yield ``(tag, row)`` as each one
    finishes (so the manifest records it at once), on Dask, a local pool, or in this process."""
    if opts.dask:
        from distributed import Client, as_completed

        cluster = None
        if opts.dask == "local":
            cluster = local_cluster(max(1, opts.jobs))
            client = Client(cluster)
        else:
            client = Client(opts.dask, timeout="10s")
        try:
            futures = {client.submit(process_trip, *args, pure=False): tag for tag, args in tasks}
            for fut in as_completed(list(futures)):
                yield futures[fut], fut.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    elif pool is not None:
        from concurrent.futures import as_completed

        futures = {pool.submit(process_trip, *args): tag for tag, args in tasks}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
    else:
        for tag, args in tasks:
            yield tag, process_trip(*args)


def _log_hash(job: TripJob, man: Manifest, key: str) -> tuple[str | None, dict, str | None]:
    """``(sha256, stat fields, error)`` of a log."""
    try:
        if job.is_url:
            return sha256_of(job.source), {}, None
        p = Path(job.source.removeprefix("file://"))
        st = p.stat()
        if not os.access(p, os.R_OK):
            return None, {}, f"{p}: permission denied"
        sha = man.log_hash(key, p) if man.trips.get(key) else sha256_of(p)
        return sha, {"size": st.st_size, "mtime_ns": st.st_mtime_ns}, None
    except OSError as exc:
        return None, {}, f"{job.source}: cannot read ({exc.strerror or exc})"


def run_batch(inputs: list[str], config_path: str | None, out_dir: Path, opts: BatchOptions, progress=None,
              echo=print) -> BatchReport:
    t0 = time.perf_counter()
    cfg = _load(config_path)  # a bad config stops the run before any trip (exit 2)
    cfg_sha = config_hash(cfg)
    disc = discover(inputs, opts.vehicle_pattern)
    jobs, bad = disc.jobs, disc.bad
    out_dir = Path(out_dir)
    rep = BatchReport(unsupported=disc.unsupported_by_type())
    if not jobs:
        kinds = ", ".join(f"{n} {k}" for k, n in rep.unsupported.items())
        why = "; ".join(f"{src}: {w}" for src, w in bad)
        raise LogFormatError("nothing to process: no log file vehest reads in " + ", ".join(inputs)
                             + (f" (found {kinds}: not log formats vehest reads)" if kinds else "")
                             + (f" ({why})" if why else "") + f"; readable: {', '.join(sorted(SUFFIXES))}")
    if opts.dry_run:
        man = Manifest(out_dir)
        for job in jobs:
            key = f"{job.vehicle}/{job.trip}"
            sha, _, err = _log_hash(job, man, key)
            prev = man.trips.get(key, {})
            action = "fail (unreadable)" if err else (
                "skip (done)" if man.is_done(key, sha, cfg_sha, out_dir / key) else
                "retry (failed last time)" if prev.get("status") == "failed" else
                "redo (log or config changed)" if prev else "run")
            rep.planned.append((key, action))
            echo(f"{action:30s} {key}  <- {job.source}")
        for src, why in bad:
            rep.planned.append((src, f"fail ({why})"))
            echo(f"{'fail (' + why + ')':30s} {src}")
        for src in disc.unsupported:
            rep.planned.append((src, "unsupported"))
            echo(f"{'unsupported (not a log)':30s} {src}")
        return rep
    pool = _local_pool(opts.jobs) if opts.jobs > 1 and not opts.dask else None
    try:
        return _run_locked(disc, inputs, config_path, cfg_sha, out_dir, opts, rep, t0, pool, progress)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)


def _run_locked(disc, inputs, config_path, cfg_sha, out_dir: Path, opts: BatchOptions, rep: BatchReport, t0,
                pool, progress) -> BatchReport:
    jobs, bad = disc.jobs, disc.bad
    with OutputLock(out_dir):
        man = Manifest(out_dir)
        stale = _clean_stale(out_dir)
        log = _Log(out_dir / "batch.log.jsonl")
        log("start", inputs=inputs, config=config_path, config_sha256=cfg_sha, jobs=opts.jobs, dask=opts.dask,
            stale_work_folders_removed=stale)
        this_run: list[dict] = [{"vehicle": None, "trip": Path(src).name, "source": src, "status": "unsupported",
                                 "error": f"not a log format vehest reads ({Path(src).suffix.lower() or 'no suffix'})"}
                                for src in disc.unsupported]
        if rep.unsupported:
            log("unsupported", files=len(disc.unsupported), by_type=rep.unsupported)
        for src, why in bad:
            row = {"vehicle": None, "trip": Path(src).name, "source": src, "status": "failed", "error": why}
            this_run.append(row)
            rep.failed.append(row)
            log("failed", source=src, error=why)
        todo, seen = [], {}
        for job in jobs:
            key = f"{job.vehicle}/{job.trip}"
            if key in seen:
                row = {"vehicle": job.vehicle, "trip": job.trip, "source": job.source, "status": "failed",
                       "error": f"same vehicle/trip name as {seen[key]}: rename one, or use --vehicle-pattern"}
                this_run.append(row)
                rep.failed.append(row)
                continue
            seen[key] = job.source
            sha, stat, err = _log_hash(job, man, key)
            if err:
                row = {"vehicle": job.vehicle, "trip": job.trip, "source": job.source, "status": "failed", "error": err}
                man.put(key, {**row, "config_sha256": cfg_sha})
                rep.failed.append(row)
                log("failed", trip=key, error=err)
                continue
            if man.is_done(key, sha, cfg_sha, out_dir / key):
                rep.skipped += 1
                continue
            todo.append((job, key, sha, stat))
        total = len(todo)
        if progress:
            progress(0, 0, rep.skipped, total, 0.0)
        threads = max(1, (os.cpu_count() or 1) // max(1, opts.jobs))
        tasks = [((key, stat), ({"source": j.source, "vehicle": j.vehicle, "trip": j.trip}, config_path,
                                str(out_dir), sha, threads)) for j, key, sha, stat in todo]
        for (key, stat), row in _completed(opts, tasks, pool):
            man.put(key, {**row, **stat, "config_sha256": cfg_sha})
            if row["status"] == "ok":
                rep.done += 1
                log("done", trip=key, seconds=round(row["seconds"], 3))
            else:
                rep.failed.append(row)
                log("failed", trip=key, error=row["error"])
            if progress:
                el = time.perf_counter() - t0
                progress(rep.done, len([f for f in rep.failed if f.get("vehicle")]), rep.skipped, total,
                         60 * (rep.done + len(rep.failed)) / el if el > 0 else 0.0)
        rows = [dict(v) for v in man.trips.values()] + [r for r in this_run if r not in man.trips.values()]
        fleet, hist = write_fleet(out_dir, rows, opts.overload_kg)
        from ..report.fleet import write_fleet_page

        page = write_fleet_page(out_dir)
        rep.files = [str(fleet), str(hist), str(page), str(man.path), str(out_dir / "batch.log.jsonl")]
        rep.seconds = time.perf_counter() - t0
        log("end", done=rep.done, skipped=rep.skipped, failed=len(rep.failed), unsupported=sum(rep.unsupported.values()),
            seconds=round(rep.seconds, 3))
        log.close()
    return rep
