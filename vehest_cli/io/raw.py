"""``vehest ingest --raw``: every message at its own timestamps, no resampling, one parquet
file per message (as asammdf's export keeps each group's own time base).

The output is a folder::

    OUT/
      VEHICLE_CCVS.parquet          one file per DBC message (``MESSAGE@busN`` when it is on
      ENGINE_EEC1@bus2.parquet      several buses): t [s since the log's first frame], t_ns
      topic__imu.parquet            [ns since the epoch], one column per signal; MCAP topics
      index.json                    as ``topic__<name>``; index.json lists files, rows, units

Why one file per message rather than one long table: messages have different signals, so a
long table is either very wide and mostly NULL or needs a signal/value pair per row; one file
per message is what pandas (``pd.read_parquet(OUT / "VEHICLE_CCVS.parquet")``), Polars
(``pl.read_parquet``) and DuckDB (``SELECT * FROM 'OUT/VEHICLE_CCVS.parquet'``, or
``read_parquet('OUT/*.parquet', union_by_name=true)`` for all of them) read most naturally.
Signals absent from a frame (multiplexed pages) are NULL; every field carries its unit.
With J1939 matching, 29-bit messages have a ``source_address`` column (the sender of each
frame: a parameter group may come from several ECUs).

The folder is built beside the output and renamed into place: a failed run leaves no
half-written folder.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import LogFormatError
from .read import read_log
from .sources import LogSource, Source, sha256_of

if TYPE_CHECKING:  # the config's models (pydantic) are not imported to read a log
    from ..config import Config

_SAFE = re.compile(r"[^A-Za-z0-9_.@-]+")


def safe_name(name: str, limit: int = 100) -> str:
    """A file name from a message or topic name (names come from the file: no separators, no
    ``..``, bounded length)."""
    out = _SAFE.sub("_", name).strip("._") or "unnamed"
    return out[:limit]


def _table(t_ns: np.ndarray, t0_ns: int, columns: dict[str, np.ndarray], units: dict[str, str],
           source: np.ndarray | None = None):
    import pyarrow as pa

    order = np.argsort(t_ns, kind="stable")
    fields, arrays = [pa.field("t", pa.float64(), metadata={"unit": "s"}),
                      pa.field("t_ns", pa.int64(), metadata={"unit": "ns since the epoch"})], []
    arrays.append(pa.array((t_ns[order] - t0_ns) / 1e9))
    arrays.append(pa.array(t_ns[order].astype(np.int64)))
    if source is not None:  # J1939: the sender of each frame
        fields.append(pa.field("source_address", pa.uint8()))
        arrays.append(pa.array(np.asarray(source, np.uint8)[order]))
    for name, v in columns.items():
        v = np.asarray(v, np.float64)[order]
        arrays.append(pa.array(v, mask=np.isnan(v)))
        unit = units.get(name)
        fields.append(pa.field(name, pa.float64(), metadata={"unit": unit} if unit else None))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def ingest_raw(path: Source, config: Config, out_dir: Path, extra_dbc=(), progress=None) -> dict:
    """Decode ``path`` into ``out_dir`` (see the module docstring); the index as a dict."""
    import pyarrow.parquet as pq

    src = LogSource(path)
    content = read_log(src, config, list(extra_dbc), progress, keep=True)
    decoded = content.decoder.result() if content.decoder is not None else {}
    topics = {k: td for k, td in content.topics.items() if td.t_ns.size and td.fields}
    firsts = [int(m.t_ns.min()) for m in decoded.values() if m.t_ns.size]
    firsts += [int(td.t_ns.min()) for td in topics.values()]
    if not firsts:
        raise LogFormatError(f"{src}: nothing decoded: no frame the DBC knows and no numeric topic "
                             f"(vehest info {src.name} --dbc ...)")
    t0 = min(firsts)
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    index = {"schema": "vehest.raw/1", "source": str(src), "sha256": sha256_of(src), "t0_ns": t0,
             "files": {}, "warnings": list(content.report.warnings)}
    try:
        buses: dict[str, int] = {}
        for (msg, _bus) in decoded:
            buses[msg] = buses.get(msg, 0) + 1
        used: set[str] = set()
        items = [((f"{msg}@bus{bus}" if buses[msg] > 1 else msg), m.t_ns, m.values, m.units, m.source_address)
                 for (msg, bus), m in sorted(decoded.items())]
        items += [(f"topic_{topic}", td.t_ns, td.fields, {}, None) for topic, td in sorted(topics.items())]
        for name, t_ns, values, units, source in items:
            fname = safe_name(name)
            while fname in used:
                fname += "_"
            used.add(fname)
            pq.write_table(_table(t_ns, t0, values, units, source), work / f"{fname}.parquet", compression="zstd")
            index["files"][f"{fname}.parquet"] = {"name": name, "rows": int(t_ns.size),
                                                  "columns": list(values), "units": dict(units)}
        (work / "index.json").write_text(json.dumps(index, indent=1))
        if out_dir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.old.", dir=out_dir.parent))
            os.replace(out_dir, old / "x")
            os.replace(work, out_dir)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(work, out_dir)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return index
