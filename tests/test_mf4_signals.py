"""MF4 files of decoded signals (CANape, INCA): channels mapped by name with ``mdf_channel:``.

The reference: the same simulated drive as a BLF bus log through the default config (DBC
decoding in vehest), against an MF4 whose signals cantools decoded and asammdf wrote
(``sim.writers.write_mf4_signals``): the two trip tables must agree channel for channel.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from asammdf import MDF, Signal

from vehest_cli.config import Config, load_config
from vehest_cli.errors import ConfigError, MissingChannelError
from vehest_cli.io.ingest import ingest_log
from vehest_cli.sim.writers import write_blf, write_mf4_signals

from .conftest import DEFAULT_CONFIG, DEMO_DBC, run_cli


@pytest.fixture(scope="module")
def signal_mf4(tmp_path_factory, demo_frames):
    d = tmp_path_factory.mktemp("mf4sig")
    write_mf4_signals(demo_frames, d / "canape.mf4", DEMO_DBC)
    write_blf(demo_frames, d / "drive.blf")
    return d


def _mdf_config(tmp_path) -> Config:
    """The default config with each ``signal: MSG.SIG`` turned into ``mdf_channel: SIG`` (the
    name before CANape's ``\\CAN1`` suffix) and no DBC."""
    raw = yaml.safe_load(DEFAULT_CONFIG.read_text())
    raw["sources"].pop("dbc")
    for m in raw["channels"].values():
        m["mdf_channel"] = m.pop("signal").split(".")[1]
    raw.pop("pipeline")
    p = tmp_path / "vehest.yaml"
    p.write_text(yaml.safe_dump(raw))
    return load_config(p)


def test_mapped_mdf_channels_match_the_bus_log_through_the_dbc(signal_mf4, tmp_path):
    bus = ingest_log(signal_mf4 / "drive.blf", load_config(DEFAULT_CONFIG))
    sig = ingest_log(signal_mf4 / "canape.mf4", _mdf_config(tmp_path))
    assert sig.meta["format"] == "mf4" and sig.meta["mapped"]
    assert set(sig.channels) == set(bus.channels)
    n = min(len(bus), len(sig))
    assert n > 0.95 * len(bus)
    for ch in bus.channels:
        a, b = bus.columns[ch][:n], sig.columns[ch][:n]
        both = np.isfinite(a) & np.isfinite(b)
        assert both.mean() > 0.95, ch
        # same samples, decoded by cantools (MF4) and by vehest (BLF), units converted from the file's;
        # interpolated at the grid from times stored as float seconds (MF4) and as BLF's integer ns
        scale = max(float(np.max(np.abs(a[both]))), 1e-9)
        np.testing.assert_allclose(b[both], a[both], rtol=1e-4, atol=1e-4 * scale, err_msg=ch)
    # km/h in the file, m/s in the table: the unit came from the MF4 channel
    assert sig.meta["units"]["speed"] == "m/s"
    assert np.nanmax(sig.columns["speed"]) < 60


def test_all_signals_are_columns_named_by_channel(signal_mf4):
    trip = ingest_log(signal_mf4 / "canape.mf4", Config())
    assert "VehSpeed\\CAN1" in trip.channels and "AccZ_FL\\CAN1" in trip.channels
    assert trip.meta["units"]["VehSpeed\\CAN1"] == "km/h"


def _two_rasters(path):
    """``v`` sampled at 100 Hz in group 0 and at 10 Hz in group 1 (different values)."""
    mdf = MDF(version="4.10")
    t1, t2 = np.arange(0, 5, 0.01), np.arange(0, 5, 0.1)
    mdf.append([Signal(np.full(t1.size, 10.0), t1, name="v", unit="km/h"),
                Signal(np.arange(t1.size) % 7, t1, name="label_text_like", unit="")], acq_name="10ms")
    mdf.append([Signal(np.full(t2.size, 36.0), t2, name="v", unit="km/h")], acq_name="100ms")
    mdf.save(str(path), overwrite=True)
    mdf.close()


def test_a_channel_in_several_groups_takes_the_fastest_and_says_so(tmp_path):
    _two_rasters(tmp_path / "r.mf4")
    cfg = Config.model_validate({"channels": {"speed": {"mdf_channel": "v"}}})
    trip = ingest_log(tmp_path / "r.mf4", cfg)
    assert np.nanmedian(trip.columns["speed"]) == pytest.approx(10 / 3.6)
    assert any("several groups" in w and "mdf_group" in w for w in trip.meta["warnings"])
    cfg = Config.model_validate({"channels": {"speed": {"mdf_channel": "v", "mdf_group": 1}}})
    trip = ingest_log(tmp_path / "r.mf4", cfg)
    assert np.nanmedian(trip.columns["speed"]) == pytest.approx(36 / 3.6)
    assert not any("several groups" in w for w in trip.meta["warnings"])


def test_a_missing_channel_names_the_closest(tmp_path):
    _two_rasters(tmp_path / "r.mf4")
    cfg = Config.model_validate({"channels": {"speed": {"mdf_channel": "vv"}}})
    with pytest.raises(MissingChannelError, match=r"no channel 'vv'.*closest: v"):
        ingest_log(tmp_path / "r.mf4", cfg)
    optional = Config.model_validate({"channels": {"speed": {"mdf_channel": "v"},
                                                   "brake": {"mdf_channel": "nope", "required": False}}})
    trip = ingest_log(tmp_path / "r.mf4", optional)
    assert "brake" not in trip.channels and any("nope" in w for w in trip.meta["warnings"])


def _bus_mf4(demo_logs):
    if "mf4" not in demo_logs:
        pytest.skip("no real CANedge MF4 here (../shared/realdata, or VEHEST_REALDATA)")
    return demo_logs["mf4"]


def test_mdf_channel_on_a_bus_log_says_what_to_map_instead(demo_logs):
    mf4 = _bus_mf4(demo_logs)
    cfg = Config.model_validate({"channels": {"speed": {"mdf_channel": "VehSpeed"}}})
    with pytest.raises(MissingChannelError, match="decoded signals"):
        ingest_log(mf4, cfg)


def test_a_mapping_gives_exactly_one_source():
    with pytest.raises(Exception, match="exactly one"):
        Config.model_validate({"channels": {"speed": {"mdf_channel": "v", "signal": "A.B"}}})
    with pytest.raises(Exception, match="mdf_group"):
        Config.model_validate({"channels": {"speed": {"signal": "A.B", "mdf_group": 2}}})


def test_cli_ingest_and_info_need_no_dbc_for_decoded_signals(signal_mf4, tmp_path, capsys):
    code, out, err = run_cli(capsys, "ingest", signal_mf4 / "canape.mf4", "-o", tmp_path / "t.parquet", "--json")
    assert code == 0, err
    assert "VehSpeed\\CAN1" in json.loads(out)["channels"]
    code, out, err = run_cli(capsys, "info", signal_mf4 / "canape.mf4", "--json")
    assert code == 0, err
    info = json.loads(out)
    topics = {t["topic"]: t for t in info["topics"]}
    assert topics["mdf/10"]["schema"] == "mdf" and "VehSpeed\\CAN1" in topics["mdf/10"]["field_names"]
    assert topics["mdf/10"]["rate_hz"] == pytest.approx(20, rel=0.1)


def test_a_bus_mf4_without_a_dbc_is_exit_2(demo_logs, tmp_path, capsys):
    mf4 = _bus_mf4(demo_logs)
    with pytest.raises(ConfigError, match="no DBC"):
        ingest_log(mf4, Config())
    code, _, err = run_cli(capsys, "ingest", mf4, "-o", tmp_path / "t.parquet")
    assert code == 2 and "--dbc" in err and "Traceback" not in err
    assert not (tmp_path / "t.parquet").exists()


def test_init_config_maps_decoded_signals_as_the_hand_written_config_does(signal_mf4, tmp_path, capsys):
    code, text, err = run_cli(capsys, "init-config", signal_mf4 / "canape.mf4")
    assert code == 0, err
    got = yaml.safe_load(text)["channels"]
    want = yaml.safe_load(DEFAULT_CONFIG.read_text())["channels"]
    both = set(got) & set(want)
    assert len(both) >= 18
    assert {c: got[c]["mdf_channel"] for c in both} == {c: want[c]["signal"].split(".")[1] + "\\CAN1" for c in both}
    (tmp_path / "vehest.yaml").write_text(text)
    trip = ingest_log(signal_mf4 / "canape.mf4", load_config(tmp_path / "vehest.yaml"))
    assert set(both) <= set(trip.channels)


@pytest.mark.filterwarnings("error:invalid value encountered in cast:RuntimeWarning")  # no garbage times
@pytest.mark.parametrize("seed", range(12))
def test_a_damaged_mf4_of_decoded_signals_is_read_or_refused_cleanly(signal_mf4, tmp_path, seed):
    """Cuts and byte flips anywhere in a CANape-style file: a VehestError (its exit code) or a
    table, never another exception; the whole of what survives, bounded by the file's size."""
    import tracemalloc

    from vehest_cli.errors import VehestError

    rng = np.random.default_rng(seed)
    blob = bytearray((signal_mf4 / "canape.mf4").read_bytes())
    if seed % 2:
        blob = blob[: int(rng.uniform(0.05, 0.98) * len(blob))]
    else:
        for at in rng.integers(0, len(blob), 8):
            blob[at] ^= int(rng.integers(1, 256))
    p = tmp_path / "damaged.mf4"
    p.write_bytes(bytes(blob))
    tracemalloc.start()
    try:
        ingest_log(p, Config())
    except VehestError:
        pass
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < 200 * len(blob) + (64 << 20)
