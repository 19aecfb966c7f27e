"""One trip of a batch, in a worker process (local pool or Dask): never raises, returns a row.

Outputs are built in ``OUT/.tmp/`` and moved into ``OUT/<vehicle>/<trip>/`` with a rename, so
the trip folder is either the previous complete result or the new complete one.
"""

from __future__ import annotations

import os
import shutil
import time
import traceback
import uuid
from pathlib import Path

from ..errors import VehestError
from ..jobs.configs import load as _load
from ..jobs.estimate import estimate_trip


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
    tmp_dir = out_root / ".tmp"
    tmp_dir.mkdir(parents=True, exist_ok=True)
    base = {"vehicle": job["vehicle"], "trip": job["trip"], "source": job["source"], "log_sha256": log_sha256}
    work = tmp_dir / f"{job['vehicle']}__{job['trip']}__{uuid.uuid4().hex}"
    try:
        src = job["source"]  # a path or an fsspec URL: the readers open either, no local copy
        cfg = _load(config_path)
        summ, _ = estimate_trip(src, cfg, [], work)
        _swap_in(work, out_root / job["vehicle"] / job["trip"], tmp_dir)
        return {**base, "status": "ok", "error": None, **row_from_summary(summ),
                "seconds": time.perf_counter() - t0}
    except VehestError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return {**base, "status": "failed", "error": msg, "exit_code": exc.exit_code,
                "seconds": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 - one trip failing never stops the others
        last = traceback.extract_tb(exc.__traceback__)[-1]
        return {**base, "status": "failed", "exit_code": 1, "seconds": time.perf_counter() - t0,
                "error": f"internal error: {type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})"}
    finally:
        shutil.rmtree(work, ignore_errors=True)
