"""The ``vehest`` commands end to end: outputs against references, exit codes, messages."""

from __future__ import annotations

import hashlib
import json
import shutil

import can
import cantools
import numpy as np
import pandas as pd
import pytest

from vehest_cli.cli import main
from vehest_cli.io.tripfile import read_trip

from .conftest import DEFAULT_CONFIG, DEMO_DBC, realdata


def run(capsys, *args):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def test_ingest_default_config_gives_canonical_si_channels(tmp_path, capsys, demo_logs, demo_frames):
    out = tmp_path / "trip.parquet"
    code, stdout, err = run(capsys, "ingest", demo_logs["blf"], "-c", DEFAULT_CONFIG, "-o", out)
    assert code == 0, err
    trip = read_trip(out)
    df = pd.read_parquet(out)  # plain pandas reads the same table
    assert list(df.columns) == list(trip.columns)
    for c in df.columns:
        np.testing.assert_array_equal(df[c].to_numpy(), trip.columns[c])
    assert {"speed", "accel_z_body", "gear", "yaw_rate"} <= set(trip.channels)
    assert trip.meta["sha256"] == hashlib.sha256(demo_logs["blf"].read_bytes()).hexdigest()
    assert trip.meta["units"]["speed"] == "m/s"
    # speed: the DBC's km/h signal decoded by cantools at frame times, /3.6, interpolated
    db = cantools.database.load_file(str(DEMO_DBC))
    msg = db.get_message_by_name("VEHICLE_CCVS")
    frames = [m for m in can.BLFReader(str(demo_logs["blf"])) if m.arbitration_id == msg.frame_id]
    t_ref = np.array([m.timestamp for m in frames])
    v_ref = np.array([msg.decode(m.data)["VehSpeed"] for m in frames]) / 3.6
    t_grid = trip.meta["start_ns"] / 1e9 + trip.columns["t"]
    ok = ~np.isnan(trip.columns["speed"])
    np.testing.assert_allclose(trip.columns["speed"][ok], np.interp(t_grid[ok], t_ref, v_ref), atol=1e-6)
    # gear is held, never interpolated
    gears = trip.columns["gear"][~np.isnan(trip.columns["gear"])]
    assert np.array_equal(gears, np.round(gears))


def test_ingest_dbc_only_decodes_every_signal(tmp_path, capsys, demo_logs):
    out = tmp_path / "all.parquet"
    code, stdout, err = run(capsys, "ingest", demo_logs["blf"], "--dbc", DEMO_DBC, "-o", out, "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    db = cantools.database.load_file(str(DEMO_DBC))
    expect = {f"{m.name}.{s.name}" for m in db.messages for s in m.signals}
    assert set(summary["channels"]) == expect
    trip = read_trip(out)
    assert trip.meta["decoder"]["frames_decoded"] == summary["data_frames"]


@pytest.mark.parametrize("fmt", ["asc", "mcap", "candump"])
def test_same_drive_in_every_format_gives_the_same_table(tmp_path, capsys, demo_logs, fmt):
    a, b = tmp_path / "blf.parquet", tmp_path / f"{fmt}.parquet"
    assert run(capsys, "ingest", demo_logs["blf"], "-c", DEFAULT_CONFIG, "-o", a)[0] == 0
    assert run(capsys, "ingest", demo_logs[fmt], "-c", DEFAULT_CONFIG, "-o", b)[0] == 0
    ta, tb = read_trip(a), read_trip(b)
    # python-can's ASCWriter dates the log with the wall clock: there both tables start at the first frame
    shift = 0.0 if fmt == "asc" else (tb.meta["start_ns"] - ta.meta["start_ns"]) / 1e9
    for ch in ("speed", "engine_speed", "gear", "wheel_torque"):
        x = np.interp(ta.columns["t"], tb.columns["t"] + shift, tb.columns[ch])
        ok = ~np.isnan(ta.columns[ch]) & ~np.isnan(x)
        assert ok.sum() > 0.9 * ok.size
        scale = np.nanmax(np.abs(ta.columns[ch])) + 1
        # ASC has microsecond times and a wall-clock date: allow a grid sample of phase
        assert np.median(np.abs(ta.columns[ch][ok] - x[ok])) < 0.02 * scale


def test_info_json_counts_match_python_can(capsys):
    path = realdata("python-can", "logfile.asc")
    code, stdout, err = run(capsys, "info", path, "--json")
    assert code == 0, err
    info = json.loads(stdout)
    msgs = list(can.LogReader(str(path)))
    assert info["data_frames"] == sum(not m.is_error_frame and not m.is_remote_frame for m in msgs)
    assert info["error_frames"] == sum(m.is_error_frame for m in msgs)
    assert info["remote_frames"] == sum(m.is_remote_frame and not m.is_error_frame for m in msgs)
    assert sum(r["count"] for r in info["ids"]) == info["data_frames"]
    assert {"duration_s", "ids", "topics"} <= set(info)


def test_info_with_dbc_names_ids(capsys, demo_logs):
    code, stdout, _ = run(capsys, "info", demo_logs["blf"], "--dbc", DEMO_DBC, "--json")
    info = json.loads(stdout)
    assert code == 0
    names = {r["message"] for r in info["ids"]}
    assert "ENGINE_EEC1" in names and "SUSP_ACCEL" in names
    assert info["dbc"]["decoded_frames"] == info["data_frames"]
    susp = next(r for r in info["ids"] if r["message"] == "SUSP_ACCEL")
    assert susp["rate_hz"] == pytest.approx(500, rel=0.01)


def test_info_mcap_topics(capsys, demo_logs):
    code, stdout, _ = run(capsys, "info", demo_logs["mcap"], "--json")
    info = json.loads(stdout)
    topics = {r["topic"]: r for r in info["topics"]}
    assert code == 0 and topics["/imu"]["rate_hz"] == pytest.approx(100, rel=0.01)


# -- bad input: a clear line, the documented exit code, no traceback, nothing half-written -----

def _no_traceback(err):
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) <= 3


def test_unknown_format(tmp_path, capsys):
    p = tmp_path / "trip.xyz"
    p.write_bytes(b"\x00\x01garbage" * 10)
    code, _, err = run(capsys, "ingest", p, "--dbc", DEMO_DBC, "-o", tmp_path / "o.parquet")
    assert code == 3 and "unknown log format" in err
    _no_traceback(err)


def test_empty_file(tmp_path, capsys):
    p = tmp_path / "empty.blf"
    p.write_bytes(b"")
    code, _, err = run(capsys, "info", p)
    assert code == 3 and "empty" in err
    _no_traceback(err)


def test_renamed_file_is_refused(tmp_path, capsys, demo_logs):
    p = tmp_path / "really_mcap.blf"
    shutil.copy(demo_logs["mcap"], p)
    code, _, err = run(capsys, "info", p)
    assert code == 3 and "looks like mcap" in err


def test_config_error_exit_2(tmp_path, capsys, demo_logs):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("resample: {rate_hz: -5}\n")
    code, _, err = run(capsys, "ingest", demo_logs["blf"], "-c", cfg, "-o", tmp_path / "o.parquet")
    assert code == 2 and "resample.rate_hz" in err
    _no_traceback(err)


def test_signal_missing_from_dbc_lists_closest(tmp_path, capsys, demo_logs):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"sources: {{dbc: [{DEMO_DBC}]}}\nchannels:\n  speed: {{signal: VEHICLE_CCVS.VehSpeeed}}\n")
    code, _, err = run(capsys, "ingest", demo_logs["blf"], "-c", cfg, "-o", tmp_path / "o.parquet")
    assert code == 2 and "VEHICLE_CCVS.VehSpeed" in err and "channels.speed" in err


def test_message_absent_from_log(tmp_path, capsys, demo_logs):
    dbc = tmp_path / "extra.dbc"
    dbc.write_text(DEMO_DBC.read_text().replace("BO_ 2016 DIAG_MUX", "BO_ 2017 OTHER_MSG: 8 ENGINE\n"
                   ' SG_ Foo : 0|8@1+ (1,0) [0|255] "km/h" LOGGER\n\nBO_ 2016 DIAG_MUX'))
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"sources: {{dbc: [{dbc}]}}\nchannels:\n  speed: {{signal: OTHER_MSG.Foo}}\n")
    out = tmp_path / "o.parquet"
    code, _, err = run(capsys, "ingest", demo_logs["blf"], "-c", cfg, "-o", out)
    assert code == 2 and "no frames of message 'OTHER_MSG'" in err
    assert not out.exists()


def test_failed_ingest_leaves_existing_output_untouched(tmp_path, capsys, demo_logs):
    out = tmp_path / "o.parquet"
    out.write_bytes(b"previous result")
    bad = tmp_path / "bad.blf"
    bad.write_bytes(b"LOGG" + b"\0" * 10)
    code, _, err = run(capsys, "ingest", bad, "--dbc", DEMO_DBC, "-o", out)
    assert code == 3
    assert out.read_bytes() == b"previous result"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".o.parquet")]


def test_truncated_log_is_ingested_with_a_warning(tmp_path, capsys, demo_logs):
    src = demo_logs["blf"].read_bytes()
    cut = tmp_path / "cut.blf"
    cut.write_bytes(src[: len(src) // 2])
    out = tmp_path / "o.parquet"
    code, _, err = run(capsys, "ingest", cut, "-c", DEFAULT_CONFIG, "-o", out)
    assert code == 0
    assert "warning" in err and "reading stopped" in err
    trip = read_trip(out)
    assert trip.meta["reader"]["truncated"] and 0 < trip.meta["duration_s"] < 20


def test_can_log_without_dbc_is_a_usage_error(tmp_path, capsys, demo_logs):
    code, _, err = run(capsys, "ingest", demo_logs["blf"], "-o", tmp_path / "o.parquet")
    assert code == 2 and "--dbc" in err


def test_debug_shows_the_traceback(tmp_path, demo_logs):
    from vehest_cli.errors import LogFormatError

    p = tmp_path / "empty.blf"
    p.write_bytes(b"")
    with pytest.raises(LogFormatError):
        main(["--debug", "info", str(p)])


def _speed_log(tmp_path, times):
    db = cantools.database.load_file(str(DEMO_DBC))
    msg = db.get_message_by_name("VEHICLE_CCVS")
    path = tmp_path / "times.blf"
    with can.BLFWriter(str(path)) as w:
        for k, t in enumerate(times):
            data = msg.encode({"VehSpeed": 36.0 + k % 5, "BrakeSwitch": 0, "ClutchSwitch": 0, "ParkBrake": 0,
                               "CruiseActive": 0})
            w.on_message_received(can.Message(timestamp=1.7e9 + t, arbitration_id=msg.frame_id,
                                              is_extended_id=True, data=data))
    return path


def test_out_of_order_and_duplicated_timestamps_are_repaired_and_counted(tmp_path, capsys):
    times = [0.0, 0.05, 0.04, 0.1, 0.1, 0.15, 0.2, 0.25, 0.3]
    log = _speed_log(tmp_path, times)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"sources: {{dbc: [{DEMO_DBC}]}}\nchannels:\n  speed: {{signal: VEHICLE_CCVS.VehSpeed}}\n")
    out = tmp_path / "o.parquet"
    code, _, err = run(capsys, "ingest", log, "-c", cfg, "-o", out)
    assert code == 0, err
    stats = read_trip(out).meta["channels"]["speed"]
    assert stats["sorted"] == 1 and stats["duplicates"] == 1


def test_duplicated_timestamps_with_error_policy_exit_3(tmp_path, capsys):
    log = _speed_log(tmp_path, [0.0, 0.1, 0.1, 0.2])
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"sources: {{dbc: [{DEMO_DBC}]}}\nchannels:\n  speed: {{signal: VEHICLE_CCVS.VehSpeed}}\n"
                   "resample: {duplicates: error}\n")
    code, _, err = run(capsys, "ingest", log, "-c", cfg, "-o", tmp_path / "o.parquet")
    assert code == 3 and "duplicated timestamps" in err and "resample.duplicates" in err
    _no_traceback(err)
