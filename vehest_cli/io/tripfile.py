"""TripTable: the time-aligned table every later stage reads, and its parquet file.

Columns: ``t`` [s since trip start] then one float64 column per channel.  The parquet
schema metadata key ``vehest`` holds JSON: source path and sha256, absolute start
(``start_ns``, ``start_utc``), grid rate, units, per-channel statistics (source rate,
samples, gaps, repairs), the reader's counts and warnings, and the config used.
Files are written atomically (temporary file, then rename); plain ``pandas.read_parquet``
reads the same columns.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import LogFormatError, output_error

SCHEMA = "vehest.trip/1"
META_KEY = b"vehest"


@dataclass
class TripTable:
    """Columns (``t`` first, float64 numpy arrays) and metadata; ``data`` is the pandas view."""

    columns: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    @property
    def channels(self) -> list[str]:
        return [c for c in self.columns if c != "t"]

    def __len__(self) -> int:
        return int(self.columns["t"].size) if "t" in self.columns else 0

    @property
    def rate_hz(self) -> float:
        """The grid rate: from the metadata, else from the first two time stamps."""
        rate = self.meta.get("rate_hz")
        if rate:
            return float(rate)
        t = self.columns["t"]
        return float(1.0 / (t[1] - t[0])) if len(t) > 1 else 1.0

    def channel_rate_hz(self, name: str) -> float | None:
        """The source rate of one channel, when the reader measured it."""
        return (self.meta.get("channels", {}).get(name) or {}).get("rate_hz")

    @property
    def data(self):
        """The table as a pandas DataFrame (built on first use)."""
        if getattr(self, "_df", None) is None:
            import pandas as pd

            self._df = pd.DataFrame(self.columns, copy=False)
        return self._df


def atomic_write_bytes(path: Path, writer) -> None:
    """Call ``writer(tmp_path)`` then rename onto ``path``; never leaves a partial file.  A
    write that fails (disk full, read-only, no permission) leaves the old file as it was and
    raises ``OutputError`` naming the path."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise output_error(path, exc) from None
    os.close(fd)
    try:
        writer(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, FileNotFoundError):
            raise output_error(path, exc) from None  # pyarrow's write errors are OSErrors too
        raise


def write_trip(trip: TripTable, path: str | Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    # from_buffers: zero-copy for the values, and (unlike pa.table) never imports pandas (0.2 s).
    # A gap (NaN) is also NULL in the validity bitmap, so SQL avg() and Polars mean() skip it as
    # pandas does; each field carries its unit.
    units = {"t": "s", **(trip.meta.get("units") or {})}
    arrays, fields = [], []
    for name, v in trip.columns.items():
        v = np.ascontiguousarray(v, np.float64)
        missing = np.isnan(v)
        valid = pa.py_buffer(np.packbits(~missing, bitorder="little")) if missing.any() else None
        arrays.append(pa.Array.from_buffers(pa.float64(), v.size, [valid, pa.py_buffer(v)],
                                            null_count=int(missing.sum())))
        unit = units.get(name)
        fields.append(pa.field(name, pa.float64(), metadata={"unit": unit} if unit is not None else None))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    meta = {META_KEY: json.dumps({"schema": SCHEMA, **trip.meta}, default=_json_default).encode()}
    table = table.replace_schema_metadata(meta)
    atomic_write_bytes(Path(path), lambda tmp: pq.write_table(table, tmp, compression="zstd", use_dictionary=False,
                                                                       row_group_size=131072))


def read_trip(path: str | Path) -> TripTable:
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except Exception as exc:
        raise LogFormatError(f"{path}: not a readable parquet trip table: {exc}") from None
    raw = (table.schema.metadata or {}).get(META_KEY)
    meta = json.loads(raw) if raw else {}
    if "t" not in table.column_names:
        raise LogFormatError(f"{path}: parquet file has no 't' column; write it with 'vehest ingest'")
    columns = {name: _float_column(table.column(name)) for name in table.column_names}
    return TripTable(columns, meta)


def _float_column(col) -> np.ndarray:
    """A float64 column with its NULLs as NaN (vehest's own gaps)."""
    import pyarrow.compute as pc

    if col.null_count:
        col = pc.fill_null(col, float("nan"))
    return np.asarray(col.to_numpy(), dtype=np.float64)


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)
