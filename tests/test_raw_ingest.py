"""``vehest ingest --raw``: every message at its own timestamps, one parquet file per message,
checked against cantools decoding python-can's frames of the same log."""

from __future__ import annotations

import json

import can
import cantools
import numpy as np
import pyarrow.parquet as pq

from vehest_cli.cli import main

from .conftest import DEMO_DBC, REPO

LOG = REPO / "sample_logs" / "demo_drive.blf"


def test_raw_tables_hold_every_frame_decoded_as_cantools_does(tmp_path):
    out = tmp_path / "raw"
    try:
        main(["-q", "ingest", str(LOG), "--dbc", str(DEMO_DBC), "--raw", "-o", str(out)])
    except SystemExit as exc:
        assert exc.code == 0
    index = json.loads((out / "index.json").read_text())
    db = cantools.database.load_file(str(DEMO_DBC))
    frames = [m for m in can.BLFReader(str(LOG)) if not (m.is_error_frame or m.is_remote_frame)]
    msg = db.get_message_by_name("VEHICLE_CCVS")
    ref = [m for m in frames if m.arbitration_id == msg.frame_id]
    table = pq.read_table(out / "VEHICLE_CCVS.parquet")
    assert index["files"]["VEHICLE_CCVS.parquet"]["rows"] == table.num_rows == len(ref)
    speed = np.array([msg.decode(bytes(m.data))["VehSpeed"] for m in ref], float)
    np.testing.assert_allclose(table.column("VehSpeed").to_numpy(), speed, rtol=1e-12)
    t_ns = table.column("t_ns").to_numpy()
    np.testing.assert_allclose(t_ns / 1e9, [m.timestamp for m in ref], atol=2e-6)
    assert table.schema.field("VehSpeed").metadata[b"unit"] == b"km/h"
    assert len(index["files"]) == len({m.arbitration_id for m in frames})  # one table per message


def test_a_failed_raw_ingest_leaves_no_folder(tmp_path):
    out = tmp_path / "raw"
    bad = tmp_path / "x.blf"
    bad.write_bytes(b"LOGG" + b"\0" * 200)
    try:
        main(["-q", "ingest", str(bad), "--dbc", str(DEMO_DBC), "--raw", "-o", str(out)])
    except SystemExit as exc:
        assert exc.code == 3
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".raw")]


def test_names_from_the_file_cannot_leave_the_folder():
    from vehest_cli.io.raw import safe_name

    assert safe_name("../../etc/passwd") == "etc_passwd"
    assert safe_name("topic_/imu/data") == "topic__imu_data"
    assert "/" not in safe_name("a/" * 200) and len(safe_name("x" * 500)) == 100
