"""The pipeline a user writes by hand: python-can BLFReader + cantools decode_message per
frame + pandas (one frame per message, resampled onto a 100 Hz grid) + parquet.

Baseline for ``bench_ingest.py``; output comparable to ``vehest ingest --dbc``.

    python benchmarks/naive_blf_pipeline.py LOG.blf DBC OUT.parquet
"""

import sys

import can
import cantools
import pandas as pd


def main(log, dbc, out):
    db = cantools.database.load_file(dbc)
    rows = {}
    for msg in can.BLFReader(log):
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        try:
            m = db.get_message_by_frame_id(msg.arbitration_id)
        except KeyError:
            continue
        try:
            values = m.decode(msg.data, decode_choices=False)
        except Exception:
            continue
        values["t"] = msg.timestamp
        rows.setdefault(m.name, []).append(values)
    frames = []
    t0 = min(r[0]["t"] for r in rows.values())
    for name, recs in rows.items():
        df = pd.DataFrame.from_records(recs)
        df.index = pd.to_datetime(df.pop("t") - t0, unit="s")
        df.columns = [f"{name}.{c}" for c in df.columns]
        frames.append(df.resample("10ms").mean().interpolate(limit=50))
    table = pd.concat(frames, axis=1)
    table.insert(0, "t", (table.index - table.index[0]).total_seconds())
    table.reset_index(drop=True).to_parquet(out)


if __name__ == "__main__":
    main(*sys.argv[1:4])
