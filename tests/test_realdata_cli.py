"""Every third-party log in ``../shared/realdata`` and every sample log through the commands a user
types (issue 15): ``vehest info --json``, ``vehest ingest --dbc`` and ``vehest batch`` over the
folders, against the reference libraries.

* CAN logs (BLF, ASC, TRC, candump, MF4): the frame count ``info`` reports is the reference
  reader's (python-can; asammdf for MF4); ``ingest --raw --dbc`` with a DBC made for the file's
  most frequent id (one 8-bit signal on byte 0) returns exactly the reference's frames of that id,
  at their times, with their first byte.
* MCAP: every topic ``info`` lists has the message count of the ``mcap`` library's reader;
  ``ingest`` of all fields exits 0 with rows, or 3 (documented: nothing usable) when no topic holds
  a numeric field.
* ``batch`` over the whole folder tree: every file is accounted for in ``fleet.parquet`` (done,
  failed with its reason, or unsupported by type); the exit code is 1 when a trip failed (the
  demo DBC matches none of these buses), as documented.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from .conftest import REALDATA, REPO, run_cli

CAN_SUFFIXES = (".blf", ".asc", ".asc.gz", ".trc", ".log", ".mf4")
LOGS = sorted(
    [p for p in REALDATA.rglob("*") if p.is_file() and p.name.lower().endswith((*CAN_SUFFIXES, ".mcap"))]
    if REALDATA.is_dir() else []) + sorted(p for p in (REPO / "sample_logs").glob("*.*")
                                            if p.name.lower().endswith((*CAN_SUFFIXES, ".mcap")))


def _id(p: Path) -> str:
    return str(p.relative_to(REALDATA if p.is_relative_to(REALDATA) else REPO))


def _reference_frames(path: Path) -> list[tuple[float, int, bool, bytes]]:
    """(time s, id, extended, data) of every data frame, read by the reference library."""
    if path.name.lower().endswith(".mf4"):
        from .test_mf4_reader import _asammdf_frames

        t, ident, data, length = _asammdf_frames(path)
        with_ext = _mf4_extended(path)
        return [(ti / 1e9, int(i), bool(e), bytes(d[:n])) for ti, i, e, d, n in zip(t, ident, with_ext, data, length)]
    import can

    with can.LogReader(str(path)) as reader:
        return [(m.timestamp, m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in reader
                if not (m.is_error_frame or m.is_remote_frame)]


def _mf4_extended(path: Path) -> np.ndarray:
    """IDE of every CAN_DataFrame record in asammdf's time order (as ``_asammdf_frames``)."""
    import logging

    from asammdf import MDF

    logging.getLogger("asammdf").setLevel(logging.CRITICAL)
    mdf = MDF(str(path))
    t_all, ext_all = [], []
    for gi, g in enumerate(mdf.groups):
        idx = {c.name: i for i, c in enumerate(g.channels)}
        if not g.channel_group.cycles_nr or "CAN_DataFrame.ID" not in idx:
            continue
        ident = mdf.get("CAN_DataFrame.ID", group=gi, index=idx["CAN_DataFrame.ID"])
        ide = (mdf.get("CAN_DataFrame.IDE", group=gi, index=idx["CAN_DataFrame.IDE"]).samples.astype(bool)
               if "CAN_DataFrame.IDE" in idx else np.zeros(ident.samples.size, bool))
        t_all.append(ident.timestamps)
        ext_all.append(ide | ((ident.samples.astype(np.int64) & 0x80000000) != 0))
    mdf.close()
    t, ext = np.concatenate(t_all), np.concatenate(ext_all)
    return ext[np.argsort(t, kind="stable")]


def _dbc_for(ident: int, extended: bool, path: Path) -> Path:
    frame_id = ident | (0x80000000 if extended else 0)
    path.write_text('VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\n'
                    f'BO_ {frame_id} REF: 1 ECU\n SG_ B0 : 0|8@1+ (1,0) [0|255] "" ECU\n\n')
    return path


@pytest.mark.skipif(not LOGS, reason="no logs found")
@pytest.mark.parametrize("path", [p for p in LOGS if not p.name.lower().endswith(".mcap")], ids=_id)
def test_a_can_log_through_info_and_ingest_matches_the_reference(path, tmp_path, capsys):
    ref = _reference_frames(path)
    code, out, err = run_cli(capsys, "info", path, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["data_frames"] == len(ref)
    assert sum(r["count"] for r in info["ids"]) == len(ref)
    # (python-can's test_CanMessage*.blf hold 11-bit frames with id 0x4444444, which no DBC can declare)
    ids = Counter((i, e) for _, i, e, d in ref if d and (e or i <= 0x7FF))
    if not ids:
        return
    (ident, ext), _ = ids.most_common(1)[0]
    want = [(t, d[0]) for t, i, e, d in ref if i == ident and e == ext and d]
    dbc = _dbc_for(ident, ext, tmp_path / "ref.dbc")
    code, out, err = run_cli(capsys, "ingest", path, "--dbc", dbc, "--raw", "-o", tmp_path / "raw", "--json", "--no-j1939")
    assert code == 0, err
    import pandas as pd

    parts = [pd.read_parquet(tmp_path / "raw" / f) for f in json.loads(out)["files"] if f.startswith("REF")]
    got = pd.concat(parts).sort_values("t_ns", kind="stable")
    assert len(got) == len(want)
    t_ref = np.array([t for t, _ in want])
    order = np.argsort(t_ref, kind="stable")
    np.testing.assert_array_equal(got["B0"].to_numpy(), np.array([v for _, v in want])[order])
    # times relative to the id's first frame (ASC and TRC files hold times since their start)
    rel_got = (got["t_ns"].to_numpy() - got["t_ns"].to_numpy()[0]) / 1e9
    rel_ref = t_ref[order] - t_ref[order][0]
    assert np.abs(rel_got - rel_ref).max() < 2e-6
    # the table: one column, the same values where the grid has them
    code, out, err = run_cli(capsys, "ingest", path, "--dbc", dbc, "-o", tmp_path / "t.parquet", "--json", "--no-j1939")
    assert code == 0, err
    assert json.loads(out)["channels"] and json.loads(out)["rows"] > 0


@pytest.mark.skipif(not LOGS, reason="no logs found")
@pytest.mark.parametrize("path", [p for p in LOGS if p.name.lower().endswith(".mcap")], ids=_id)
def test_an_mcap_through_info_and_ingest_matches_the_mcap_library(path, tmp_path, capsys):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        counts = Counter(ch.topic for _, ch, _ in make_reader(f).iter_messages())
    code, out, err = run_cli(capsys, "info", path, "--json")
    assert code == 0, err
    info = json.loads(out)
    listed = {t["topic"]: t["count"] for t in info["topics"]}
    assert {k: v for k, v in listed.items() if v} == dict(counts)
    can_topics = [t for t in info["topics"] if t["schema"] in ("can_msgs/msg/Frame", "vehest.CanFrame")]
    dbc = [] if not can_topics else ["--dbc", REPO / "configs" / "vehest_demo.dbc"]
    code, out, err = run_cli(capsys, "ingest", path, *dbc, "-o", tmp_path / "t.parquet", "--json")
    numeric = any(t["fields"] and t["count"] for t in info["topics"])
    if numeric or info["data_frames"]:
        assert code == 0, err
        assert json.loads(out)["rows"] > 0
    else:
        assert code == 3 and "Traceback" not in err and path.name in err
        assert not (tmp_path / "t.parquet").exists()


@pytest.mark.skipif(not REALDATA.is_dir(), reason="../shared/realdata is not on this machine")
def test_batch_over_every_folder_accounts_for_every_file(tmp_path, capsys):
    import pandas as pd

    dbc = REALDATA / "css-electronics" / "dbc_files" / "CSS-Electronics-SAE-J1939-DEMO.dbc"
    if not dbc.is_file():
        pytest.skip(f"{dbc} is not on this machine")
    cfg = tmp_path / "vehest.yaml"  # the J1939 demo DBC: one CANedge truck decodes, the other buses do not
    cfg.write_text(f"vehicle: {{preset: light_truck}}\nsources:\n  dbc: ['{dbc}']\nchannels:\n"
                   "  speed: {signal: CCVS1.WheelBasedVehicleSpeed, required: false}\n"
                   "  engine_speed: {signal: EEC1.EngineSpeed, required: false}\n"
                   "pipeline:\n  - longitudinal: {optional: true}\n")
    code, out, err = run_cli(capsys, "batch", REALDATA, "-c", cfg, "-o", tmp_path / "out", "-j", "2")
    assert code == 1, err  # trips whose bus the DBC does not decode failed, each with its reason
    fleet = pd.read_parquet(tmp_path / "out" / "fleet.parquet")
    logs = [p for p in LOGS if p.is_relative_to(REALDATA)]
    tried = fleet[fleet["status"] != "unsupported"]
    assert len(tried) == len(logs)
    assert tried["status"].isin(["ok", "failed"]).all()
    ok = tried.loc[tried["status"] == "ok", "source"].tolist()
    assert any("FCBF0606" in s for s in ok) and all("css-electronics" in s for s in ok)
    assert (tried.loc[tried["status"] == "failed", "error"].str.len() > 0).all()
    others = [p for p in REALDATA.rglob("*") if p.is_file() and p not in logs]
    assert (fleet["status"] == "unsupported").sum() == len(others)
    assert "not logs" in out + err
