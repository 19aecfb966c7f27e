"""The trip table's parquet file (issue 13): gaps are NULL (a validity bitmap), so DuckDB's
avg() and Polars' mean() skip them as pandas does; every column carries its unit in its field
metadata; vehest reads its own files back with the gaps as NaN."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq

from vehest_cli.io.tripfile import TripTable, read_trip, write_trip


def _trip():
    t = np.arange(10) / 10.0
    speed = np.arange(10, dtype=float)
    speed[3:6] = np.nan
    return TripTable({"t": t, "speed": speed, "accel_x": np.ones(10)},
                     {"units": {"speed": "m/s", "accel_x": "m/s^2"}, "rate_hz": 10.0})


def test_gaps_are_null_and_units_are_field_metadata(tmp_path):
    p = tmp_path / "trip.parquet"
    write_trip(_trip(), p)
    table = pq.read_table(p)
    assert table.column("speed").null_count == 3 and table.column("accel_x").null_count == 0
    assert table.schema.field("speed").metadata[b"unit"] == b"m/s"
    assert table.schema.field("t").metadata[b"unit"] == b"s"
    # a reader that skips nulls (SQL avg, Polars mean) gets the mean of the valid samples
    import pyarrow.compute as pc

    assert pc.mean(table.column("speed")).as_py() == np.nanmean(_trip().columns["speed"])
    back = read_trip(p)
    np.testing.assert_array_equal(back.columns["speed"], _trip().columns["speed"])  # NaN again
    assert json.loads(table.schema.metadata[b"vehest"])["units"]["speed"] == "m/s"
