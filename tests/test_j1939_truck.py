"""Heavy trucks on J1939 (issue 16, first part): the shipped DBC against the J1939 definitions other
parties wrote (CSS Electronics' DBCs) and against cantools, the wheel torque from percent
torques against the formula worked by hand, the reported weight beside the estimate, and the
real CANedge truck logs through ``vehest estimate -c configs/j1939-truck.yaml``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehest_cli.longitudinal.signals import Powertrain, flywheel_torque, wheel_torque

from .conftest import REALDATA, REPO, run_cli

TRUCK_DBC = REPO / "configs" / "j1939-truck.dbc"
TRUCK_CONFIG = REPO / "configs" / "j1939-truck.yaml"
CSS = REALDATA / "css-electronics"


def _db(path):
    import cantools

    return cantools.database.load_file(str(path))


def test_the_dbc_matches_the_j1939_definitions_in_css_electronics_dbcs():
    """Every signal the CSS Electronics DBCs define for the same parameter groups (by PGN) sits at the
    same bits with the same scaling: an independent transcription of SAE J1939-71."""
    from vehest_cli.io.dbc import pgn_of

    if not (CSS / "dbc_files").is_dir():
        pytest.skip(f"{CSS} is not on this machine")
    ours = {int(pgn_of(m.frame_id)): m for m in _db(TRUCK_DBC).messages}
    compared = 0
    for ref_path in sorted((CSS / "dbc_files").glob("*.dbc")):
        for ref in _db(ref_path).messages:
            mine = ours.get(int(pgn_of(ref.frame_id)))
            if mine is None or not ref.is_extended_frame:
                continue
            for rs in ref.signals:
                same = [s for s in mine.signals if (s.start, s.length) == (rs.start, rs.length)]
                assert same, f"{ref_path.name} {ref.name}.{rs.name} at {rs.start}|{rs.length} has no signal here"
                s = same[0]
                assert (s.scale, s.offset, s.byte_order) == (rs.scale, rs.offset, rs.byte_order), (ref.name, rs.name)
                compared += 1
    assert compared >= 3  # EEC1 engine speed, CCVS1 vehicle speed, EC1 engine speed at point 5


def test_the_dbc_is_j1939_every_signal_has_its_spn_and_decodes_as_cantools_does():
    from vehest_cli.io.dbc import DbcDecoder, j1939_valid_limit, load_databases, says_j1939

    db = _db(TRUCK_DBC)
    assert says_j1939([db])
    names = {m.name for m in db.messages}
    assert {"EEC1", "EC1", "EEC3", "CCVS1", "ETC1", "ETC2", "EBC1", "ERC1", "RC", "HRW", "VDC2", "CVW", "VW"} <= names
    decoder = DbcDecoder(load_databases([TRUCK_DBC]))
    rng = np.random.default_rng(3)
    for msg in db.messages:
        assert all(s.dbc.attributes["SPN"].value > 0 for s in msg.signals), msg.name
        assert max(s.start + s.length for s in msg.signals) <= 8 * msg.length
        plan = decoder.by_name[msg.name]
        # random frames of data values only (not J1939's error / not-available codes)
        data = rng.integers(0, 256, (50, msg.length), dtype=np.uint8)
        for s in msg.signals:
            for row in data:
                raw = int(rng.integers(0, j1939_valid_limit(s.length) if s.length > 1 else 2))
                bits = np.unpackbits(row, bitorder="little")
                bits[s.start:s.start + s.length] = [(raw >> i) & 1 for i in range(s.length)]
                row[:] = np.packbits(bits, bitorder="little")
        got, _ = plan.decode(data, np.full(len(data), msg.length))
        for i, row in enumerate(data):
            want = msg.decode(bytes(row), decode_choices=False)
            for s in msg.signals:
                assert got[s.name][i] == pytest.approx(want[s.name], rel=1e-12, abs=1e-9), (msg.name, s.name)


PT = Powertrain(wheel_radius_m=0.5, driveline_efficiency=0.95, gear_ratios=(16.69, 12.92, 1.0), final_drive=2.64,
                engine_reference_torque_nm=2600.0, retarder_reference_torque_nm=3500.0)


def test_wheel_torque_from_j1939_percent_torques_is_the_formula_worked_by_hand():
    cols = {"engine_torque_fraction": np.array([0.80, 0.30, 0.05]),      # 80 %, 30 %, 5 % indicated
            "friction_torque_fraction": np.array([0.10, 0.10, 0.10]),    # 10 % friction
            "engine_reference_torque": np.array([2500.0, np.nan, 2500.0]),  # the bus's value wins
            "gear_ratio": np.array([12.92, 1.0, 1.0]),
            "retarder_torque_fraction": np.array([0.0, 0.0, -0.5]),      # retarder at half its torque
            "retarder_reference_torque": np.array([3000.0, 3000.0, 3000.0])}
    tw, how = wheel_torque(cols, PT)
    # (0.8 - 0.1) * 2500 = 1750 N m driving, through 12.92 x 2.64 at 95 %
    # (0.3 - 0.1) * 2500 = 500 N m in direct drive: 500 x 2.64 x 0.95
    # (0.05 - 0.1) * 2500 = -125 N m overrun (divided by the efficiency) and -1500 N m of retarder x 2.64 / 0.95
    want = [1750 * 12.92 * 2.64 * 0.95, 500 * 2.64 * 0.95, -125 * 2.64 / 0.95 - 1500 * 2.64 / 0.95]
    np.testing.assert_allclose(tw, want, rtol=1e-12)
    assert "friction" in how and "2500 N m (engine_reference_torque from the bus)" in how and "retarder" in how


def test_without_the_bus_reference_torque_the_configured_one_is_used_and_friction_missing_is_said():
    te, how = flywheel_torque({"engine_torque_fraction": np.array([0.5])}, PT)
    assert te[0] == pytest.approx(0.5 * 2600.0)
    assert "friction taken as zero" in " ".join(how) and "vehicle.engine_reference_torque_nm" in " ".join(how)
    from vehest_cli.errors import MissingChannelError

    bare = Powertrain(wheel_radius_m=0.5, final_drive=2.64)
    with pytest.raises(MissingChannelError, match="engine_reference_torque"):
        flywheel_torque({"engine_torque_fraction": np.array([0.5])}, bare)


def test_the_configured_gear_is_used_where_the_gearbox_sends_no_ratio():
    cols = {"engine_torque": np.array([1000.0, 1000.0]), "gear": np.array([2.0, 2.0]),
            "gear_ratio": np.array([np.nan, 1.0])}
    tw, _ = wheel_torque(cols, PT)
    np.testing.assert_allclose(tw, [1000 * 12.92 * 2.64 * 0.95, 1000 * 1.0 * 2.64 * 0.95])


def test_the_reported_weight_is_beside_the_estimate_with_the_difference():
    from vehest_cli.report.outputs import reported_weight

    cols = {"vehicle_weight_reported": np.r_[np.full(90, 38_000.0), np.full(10, 38_400.0), np.nan]}
    r = reported_weight(cols, 39_140.0)
    assert r["value_kg"] == 38_000.0 and r["max_kg"] == 38_400.0 and r["samples"] == 100
    assert r["difference_kg"] == pytest.approx(1140.0) and r["difference_pct"] == pytest.approx(3.0)
    assert reported_weight({}, 39_140.0) is None
    assert reported_weight(cols, None)["difference_kg"] is None


TRUCKS = sorted(p for p in CSS.glob("**/*.MF4")) if CSS.is_dir() else []


@pytest.mark.skipif(not TRUCKS, reason=f"{CSS} is not on this machine")
@pytest.mark.parametrize("rel", ["LOG/FCBF0606/00003482/00000001-60B621D9.MF4", "multi-group/00000001.MF4"])
def test_real_j1939_truck_logs_decode_and_say_why_no_mass_came_out(rel, tmp_path, capsys):
    code, out, err = run_cli(capsys, "estimate", CSS / rel, "-c", TRUCK_CONFIG, "-o", tmp_path / "o", "--json")
    assert code == 0, err
    summ = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summ["mass"]["total_kg"] is None and summ["reported_weight"] is None
    reasons = " ".join(summ["warnings"])
    assert "did not drive" in reasons or "longitudinal skipped" in reasons
    code, out, err = run_cli(capsys, "ingest", CSS / rel, "-c", TRUCK_CONFIG, "-o", tmp_path / "t.parquet", "--json")
    assert code == 0, err
    channels = set(json.loads(out)["channels"])
    assert {"speed", "engine_speed", "engine_torque_fraction"} <= channels


@pytest.mark.skipif(not TRUCKS, reason=f"{CSS} is not on this machine")
def _bam_payloads(path, pgn: int) -> list[bytes]:
    """Payloads of ``pgn`` carried by BAM sessions (SAE J1939-21): TP.CM (PF 0xEC, control byte
    32: size, packets, PGN) then TP.DT (PF 0xEB: sequence number + 7 bytes), reassembled from
    the frames as asammdf reads them."""
    from .test_mf4_reader import _asammdf_frames

    _, ident, data, _ = _asammdf_frames(path)
    open_, out = {}, []
    for i, d in zip(ident.tolist(), data):
        pf, sa = (i >> 16) & 0xFF, i & 0xFF
        if pf == 0xEC and d[0] == 32:
            open_[sa] = [int(d[1]) | int(d[2]) << 8, int(d[3]), int(d[5]) | int(d[6]) << 8 | int(d[7]) << 16, b""]
        elif pf == 0xEB and sa in open_:
            size, packets, p, buf = open_[sa]
            buf += bytes(d[1:8])
            open_[sa][3] = buf
            if d[0] == packets:
                if p == pgn:
                    out.append(buf[:size])
                del open_[sa]
    return out


@pytest.mark.skipif(not TRUCKS, reason=f"{CSS} is not on this machine")
def test_the_engine_reference_torque_comes_from_ec1_reassembled_from_the_transport_protocol(tmp_path):
    """EC1 is 40 bytes: only the J1939 transport protocol carries it.  The reference torque decoded
    by vehest equals cantools' decoding of the same bytes reassembled by hand from asammdf's frames."""
    import cantools

    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log

    log = CSS / "LOG/FCBF0606/00003482/00000001-60B621D9.MF4"
    trip = ingest_log(log, load_config(TRUCK_CONFIG))
    ref = trip.columns["engine_reference_torque"]
    payloads = _bam_payloads(log, 0xFEE3)
    assert payloads
    ec1 = _db(TRUCK_DBC).get_message_by_name("EC1")
    want = {ec1.decode(p[:40].ljust(40, b"\xff"), decode_choices=False)["EngReferenceTorque"] for p in payloads}
    assert set(np.unique(ref[np.isfinite(ref)])) == want


@pytest.mark.skipif(not TRUCKS, reason=f"{CSS} is not on this machine")
def test_a_log_of_another_bus_with_the_truck_config_is_exit_2_naming_the_ids(tmp_path, capsys):
    code, _, err = run_cli(capsys, "estimate", CSS / "LOG/17BD1DB7/00000006/00000170.MF4", "-c", TRUCK_CONFIG,
                           "-o", tmp_path / "o")
    assert code == 2 and "matches none" in err and "0x7EC" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
