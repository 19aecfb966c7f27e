"""J1939 without asking (issue 15): a DBC that says J1939 (``ProtocolType`` or ``J1939PG``
frames) matches 29-bit frames by PGN whatever their priority and source address;
``--no-j1939`` turns it off, ``--j1939`` on; ``vehest info`` shows PGN and source address."""

from __future__ import annotations

import json

import pytest

from vehest_cli.io.dbc import pgn_of, sa_of, says_j1939

from .conftest import REPO

J1939_DBC = '''VERSION ""
NS_ :
BS_:
BU_: ECU
BO_ 2364540158 EEC1: 8 Vector__XXX
 SG_ EngineSpeed : 24|16@1+ (0.125,0) [0|8031.875] "rpm" Vector__XXX
BA_DEF_  "ProtocolType" STRING ;
BA_DEF_ BO_  "VFrameFormat" ENUM  "StandardCAN","ExtendedCAN","reserved","J1939PG";
BA_DEF_DEF_  "ProtocolType" "";
BA_DEF_DEF_  "VFrameFormat" "J1939PG";
BA_ "ProtocolType" "J1939";
BA_ "VFrameFormat" BO_ 2364540158 3;
'''


def _plain(dbc: str) -> str:
    return dbc.replace('BA_ "ProtocolType" "J1939";\n', "").replace('BA_ "VFrameFormat" BO_ 2364540158 3;\n', "") \
        .replace('BA_DEF_DEF_  "VFrameFormat" "J1939PG";', 'BA_DEF_DEF_  "VFrameFormat" "ExtendedCAN";')


def test_pgn_and_source_address_of_29_bit_ids():
    # EEC1 from engine #1 (SA 0x00), priority 3: 0x0CF00400; the same PGN from SA 0x17 at priority 6
    assert int(pgn_of(0x0CF00400)) == 61444 == int(pgn_of(0x18F00417)) and int(sa_of(0x18F00417)) == 0x17
    # PDU1 (PF < 240): the destination byte is not part of the PGN (TP.CM 0xEC00 to 0xFF from 0x00)
    assert int(pgn_of(0x1CECFF00)) == 0xEC00


def test_a_dbc_says_j1939_by_its_protocol_type_or_its_frames(tmp_path):
    import cantools

    (tmp_path / "j.dbc").write_text(J1939_DBC)
    (tmp_path / "p.dbc").write_text(_plain(J1939_DBC))
    assert says_j1939([cantools.database.load_file(str(tmp_path / "j.dbc"))])
    assert not says_j1939([cantools.database.load_file(str(tmp_path / "p.dbc"))])


def _truck_log(path):
    """EEC1 from two source addresses at two priorities, candump format."""
    lines = []
    for k in range(200):
        rpm = 800 + 5 * k
        raw = int(rpm / 0.125).to_bytes(2, "little")
        data = bytes([0xF0, 0x7D, 0x7D]) + raw + bytes([0x00, 0xF0, 0x7D])
        ident = 0x0CF00400 if k % 2 == 0 else 0x18F00417
        lines.append(f"({1700000000 + k * 0.01:.6f}) can0 {ident:08X}#{data.hex().upper()}")
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("flag,decoded", [(None, 200), ("--no-j1939", 0), ("--j1939", 200)])
def test_a_j1939_dbc_decodes_every_source_address_without_being_told(tmp_path, capsys, flag, decoded):
    from vehest_cli.cli import main

    _truck_log(tmp_path / "truck.log")
    (tmp_path / "j.dbc").write_text(J1939_DBC if flag != "--j1939" else _plain(J1939_DBC))
    args = ["info", str(tmp_path / "truck.log"), "--dbc", str(tmp_path / "j.dbc"), "--json"] + ([flag] if flag else [])
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["dbc"]["decoded_frames"] == decoded
    rows = {r["id"]: r for r in out["ids"]}
    assert rows["0x18F00417"]["pgn"] == 61444 and rows["0x18F00417"]["source_address"] == 0x17
    if decoded:
        assert {r["message"] for r in out["ids"]} == {"EEC1"}


def test_the_decoded_values_are_the_engine_speed_written(tmp_path, capsys):
    import pyarrow.parquet as pq

    from vehest_cli.cli import main

    _truck_log(tmp_path / "truck.log")
    (tmp_path / "j.dbc").write_text(J1939_DBC)
    with pytest.raises(SystemExit) as exc:
        main(["-q", "ingest", str(tmp_path / "truck.log"), "--dbc", str(tmp_path / "j.dbc"), "--raw", "-o",
              str(tmp_path / "raw")])
    assert exc.value.code == 0
    t = pq.read_table(tmp_path / "raw" / "EEC1.parquet").to_pydict()
    assert t["EngineSpeed"] == [800.0 + 5 * k for k in range(200)]


def test_a_dbc_that_matches_nothing_is_exit_2_with_the_ids_on_both_sides(tmp_path, capsys):
    from vehest_cli.cli import main

    _truck_log(tmp_path / "truck.log")
    (tmp_path / "p.dbc").write_text(_plain(J1939_DBC))  # the same message, matched by exact id: nothing
    with pytest.raises(SystemExit) as exc:
        main(["ingest", str(tmp_path / "truck.log"), "--dbc", str(tmp_path / "p.dbc"), "-o", str(tmp_path / "t.parquet")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    assert "0xCF00400" in err and "0x18F00417" in err and "0xCF004FE" in err and "--j1939" in err


def _two_senders(path):
    """EEC1 every 10 ms from the engine (SA 0, 800 -> 1795 rpm) and every 20 ms from a second
    sender (SA 0x17, a constant 1500 rpm): one parameter group, two ECUs."""
    lines = []
    for k in range(200):
        for sa, rpm in ((0x00, 800 + 5 * k), (0x17, 1500)):
            if sa == 0x17 and k % 2:
                continue
            data = bytes([0xF0, 0x7D, 0x7D]) + int(rpm / 0.125).to_bytes(2, "little") + bytes([0x00, 0xF0, 0x7D])
            lines.append(f"({1700000000 + k * 0.01 + sa * 1e-5:.6f}) can0 {0x0CF00400 | sa:08X}#{data.hex().upper()}")
    path.write_text("\n".join(lines) + "\n")


def test_one_parameter_group_from_two_senders_is_never_interleaved(tmp_path, capsys):
    import numpy as np
    import pyarrow.parquet as pq

    from vehest_cli.config import Config
    from vehest_cli.errors import ConfigError
    from vehest_cli.io.ingest import ingest_log

    from .conftest import run_cli

    _two_senders(tmp_path / "truck.log")
    dbc = tmp_path / "j.dbc"
    dbc.write_text(J1939_DBC)
    trip = ingest_log(tmp_path / "truck.log", Config.model_validate({"sources": {"dbc": [str(dbc)]}}))
    assert {"EEC1.EngineSpeed@sa0", "EEC1.EngineSpeed@sa23"} <= set(trip.channels)
    assert np.nanmax(np.abs(trip.columns["EEC1.EngineSpeed@sa23"] - 1500)) < 1e-9
    t = trip.columns["t"]
    sa0 = trip.columns["EEC1.EngineSpeed@sa0"]
    ok = np.isfinite(sa0)
    np.testing.assert_allclose(sa0[ok], 800 + 500 * t[ok], atol=1e-6)  # the engine's ramp, no 1500 in it

    mapped = {"sources": {"dbc": [str(dbc)]}, "channels": {"engine_speed": {"signal": "EEC1.EngineSpeed"}}}
    with pytest.raises(ConfigError, match=r"source addresses 0, 23.*source_address"):
        ingest_log(tmp_path / "truck.log", Config.model_validate(mapped))
    mapped["channels"]["engine_speed"]["source_address"] = 23
    trip = ingest_log(tmp_path / "truck.log", Config.model_validate(mapped))
    assert np.nanmax(np.abs(trip.columns["engine_speed"] - 1500 * np.pi / 30)) < 1e-9

    code, _, err = run_cli(capsys, "ingest", tmp_path / "truck.log", "--dbc", dbc, "--raw", "-o", tmp_path / "raw")
    assert code == 0, err
    raw = pq.read_table(tmp_path / "raw" / "EEC1.parquet").to_pydict()
    assert len(raw["EngineSpeed"]) == 300
    assert [v for v, sa in zip(raw["EngineSpeed"], raw["source_address"]) if sa == 0] == [800.0 + 5 * k for k in range(200)]
    assert {v for v, sa in zip(raw["EngineSpeed"], raw["source_address"]) if sa == 0x17} == {1500.0}


def test_j1939_error_and_not_available_values_are_missing_not_numbers(tmp_path):
    """SAE J1939-71 parameter ranges: a byte of 0xFB..0xFF, a word of 0xFB00..0xFFFF and a 2-bit
    state of 2 (error) or 3 (not available) are not data; the top valid values are."""
    import numpy as np

    from vehest_cli.io.dbc import DbcDecoder, j1939_valid_limit, load_databases
    from vehest_cli.io.frames import FrameBatch

    assert (j1939_valid_limit(8), j1939_valid_limit(16), j1939_valid_limit(2), j1939_valid_limit(4)) == \
        (0xFB, 0xFB00, 2, 14)
    plan = DbcDecoder(load_databases([REPO / "configs" / "j1939-truck.dbc"])).by_name["EEC1"]
    assert plan.j1939
    torque = [0x00, 0xFA, 0xFB, 0xFE, 0xFF]  # -125 %, 125 %, reserved, error, not available
    speed = [0x0000, 0xFAFF, 0xFB00, 0xFE00, 0xFFFF]
    data = np.zeros((5, 8), np.uint8)
    data[:, 2] = torque
    data[:, 3] = [s & 0xFF for s in speed]
    data[:, 4] = [s >> 8 for s in speed]
    values, _ = plan.decode(data, np.full(5, 8))
    np.testing.assert_array_equal(values["ActualEngPercentTorque"], [-125, 125, np.nan, np.nan, np.nan])
    np.testing.assert_array_equal(values["EngSpeed"], [0, 0xFAFF * 0.125, np.nan, np.nan, np.nan])
    ccvs = DbcDecoder(load_databases([REPO / "configs" / "j1939-truck.dbc"])).by_name["CCVS1"]
    data = np.zeros((4, 8), np.uint8)
    data[:, 3] = [0 << 4, 1 << 4, 2 << 4, 3 << 4]  # BrakeSwitch: bits 5-6 of byte 4
    values, _ = ccvs.decode(data, np.full(4, 8))
    np.testing.assert_array_equal(values["BrakeSwitch"], [0, 1, np.nan, np.nan])
    # the same DBC matched exactly (no J1939): raw values are values, as cantools gives them
    plain = DbcDecoder(load_databases([REPO / "configs" / "j1939-truck.dbc"]), j1939=False).by_name["CCVS1"]
    values, _ = plain.decode(data, np.full(4, 8))
    np.testing.assert_array_equal(values["BrakeSwitch"], [0, 1, 2, 3])
