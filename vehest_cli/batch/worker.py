"""One trip of a batch, in a worker process (local pool or Dask): never raises, returns a row.

Outputs are built in ``OUT/.tmp/`` and moved into ``OUT/<vehicle>/<trip>/`` with a rename, so
the trip folder is either the previous complete result or the new complete one.  Nothing is
written through a symbolic link inside OUT (a linked ``OUT/<vehicle>`` or ``OUT/.tmp`` fails
the trip, naming it), and the row lists every output file with its size, so the manifest can
tell a complete folder from one damaged since.
"""

from __future__ import annotations

import json

import os
import shutil
import time
import traceback
import uuid
from pathlib import Path

from ..errors import OutputError, VehestError
from ..jobs.configs import load as _load
from ..jobs.estimate import estimate_trip


def die_with_parent(parent_pid: int) -> None:
    """A pool worker's initializer: ask Linux to kill this process when the batch's main
    process dies (``PR_SET_PDEATHSIG``), so a killed run leaves no orphan still working."""
    import signal

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: the executor's own shutdown still applies
        pass
    if os.getppid() != parent_pid:  # the parent died before the signal was set
        os._exit(1)


def no_links(root: Path, *parts: str) -> Path:
    """``root/parts...``, refusing a symbolic link at any level below ``root``."""
    p = Path(root)
    for part in parts:
        p = p / part
        if p.is_symlink():
            raise OutputError(f"{p} is a symbolic link; vehest never writes through links inside its output "
                              "folder: remove it")
    return p


def _swap_in(new: Path, final: Path, tmp_dir: Path) -> None:
    final.parent.mkdir(parents=True, exist_ok=True)
    old = None
    if final.exists():
        old = tmp_dir / f"old_{uuid.uuid4().hex}"
        os.replace(final, old)
    os.replace(new, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def row_from_summary(summ: dict) -> dict:
    tr = summ["trip"]
    row = {"start": tr.get("start"), "duration_s": tr.get("duration_s"), "distance_m": tr.get("distance_m")}
    for name, e in summ["estimates"].items():
        row[f"{name}_kg"] = e.get("value_kg")
        row[f"{name}_std_kg"] = e.get("std_kg")
    m = summ["mass"]
    row["total_mass_kg"] = m.get("total_kg")
    row["total_mass_std_kg"] = m.get("std_kg")
    iv = m.get("interval_95_kg") or [None, None]
    row["total_mass_low_kg"], row["total_mass_high_kg"] = iv
    row["mass_flags"] = ",".join(m.get("flags", []))
    segs = (summ.get("mass_segments") or {}).get("segments")
    row["payload_changes"] = sum(1 for x in segs if x.get("payload_change")) if segs else 0
    row["mass_segments"] = json.dumps(segs) if segs else None  # JSON text: mass_history.parquet has a row each
    for label, frac in ((summ.get("terrain") or {}).get("fractions") or {}).items():
        row[f"terrain_{label}"] = frac
    row["warnings"] = len(summ.get("warnings", []))
    return row


def process_trip(job: dict, config_path: str | None, out_root: str, log_sha256: str, threads: int | None = None) -> dict:
    """Estimate one trip into ``out_root/<vehicle>/<trip>``; the row for the fleet table.
    ``threads``: BLAS/OpenMP threads for this trip (the driver gives each of N workers its share
    of the cores: two workers each starting two BLAS threads on two cores only contend)."""
    if threads:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=threads):
            return _process_trip(job, config_path, out_root, log_sha256)
    return _process_trip(job, config_path, out_root, log_sha256)


def _process_trip(job: dict, config_path: str | None, out_root: str, log_sha256: str) -> dict:
    t0 = time.perf_counter()
    out_root = Path(out_root)
    base = {"vehicle": job["vehicle"], "trip": job["trip"], "source": job["source"], "log_sha256": log_sha256}
    work = None
    try:
        tmp_dir = no_links(out_root, ".tmp")
        final = no_links(out_root, job["vehicle"], job["trip"])
        tmp_dir.mkdir(parents=True, exist_ok=True)
        work = tmp_dir / f"{job['vehicle']}__{job['trip']}__{uuid.uuid4().hex}"
        src = job["source"]  # a path or an fsspec URL: the readers open either, no local copy
        cfg = _load(config_path)
        summ, files = estimate_trip(src, cfg, [], work)
        outputs = {Path(f).name: Path(f).stat().st_size for f in files}
        no_links(out_root, job["vehicle"], job["trip"])  # again: nothing was planted meanwhile
        _swap_in(work, final, tmp_dir)
        return {**base, "status": "ok", "error": None, **row_from_summary(summ), "outputs": outputs,
                "max_gross_kg": cfg.vehicle.max_gross_kg, "seconds": time.perf_counter() - t0}
    except VehestError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return {**base, "status": "failed", "error": msg, "exit_code": exc.exit_code,
                "seconds": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 - one trip failing never stops the others
        last = traceback.extract_tb(exc.__traceback__)[-1]
        return {**base, "status": "failed", "exit_code": 1, "seconds": time.perf_counter() - t0,
                "error": f"internal error: {type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})"}
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
