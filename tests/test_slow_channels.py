"""Slow channels (issue 13): a 1 Hz message beside 100 Hz ones keeps its values, because a gap
is judged against each channel's own interval; a channel that ends all-missing is named (and
is an error when required); a mostly-missing one is named in the warnings and metadata."""

from __future__ import annotations

import numpy as np
import pytest

from vehest_cli.io.align import Stream, align


def test_a_1_hz_channel_is_interpolated_not_dropped():
    fast_t = np.arange(0, 60_000_000_000, 10_000_000, dtype=np.int64)  # 100 Hz for 60 s
    slow_t = np.arange(0, 60_000_000_000, 1_000_000_000, dtype=np.int64)  # 1 Hz
    slow_v = np.arange(slow_t.size, dtype=float)  # a ramp: 1 unit per second
    _, grid, cols, stats = align([Stream("fast", fast_t, np.sin(fast_t / 1e9)), Stream("slow", slow_t, slow_v)],
                                 rate_hz=100.0, max_gap_s=0.5)
    t_s = (grid - grid[0]) / 1e9
    inside = t_s <= 59.0
    np.testing.assert_allclose(cols["slow"][inside], t_s[inside], atol=1e-9)  # linear between samples
    assert stats["slow"]["gaps"] == 0


def test_a_real_gap_in_a_slow_channel_is_still_a_gap():
    slow_t = np.r_[np.arange(0, 20), np.arange(40, 60)].astype(np.int64) * 1_000_000_000  # 20 s missing
    _, grid, cols, stats = align([Stream("slow", slow_t, np.ones(slow_t.size))], rate_hz=10.0, max_gap_s=0.5)
    t_s = (grid - grid[0]) / 1e9
    assert np.isnan(cols["slow"][(t_s > 20.5) & (t_s < 38.5)]).all()
    assert np.isfinite(cols["slow"][(t_s > 1) & (t_s < 18)]).all()
    assert stats["slow"]["gaps"] == 1


@pytest.fixture()
def slow_log(tmp_path):
    """The demo drive with its VEHICLE_CCVS (speed) frames thinned to 1 Hz, as a J1939 CCVS1 is."""
    import can

    from vehest_cli.sim.demo_bus import demo_frames
    from vehest_cli.sim.writers import to_messages

    from .conftest import REPO

    frames = demo_frames(duration_s=30.0, seed=2)
    msgs = list(to_messages(frames))
    speed_id = 0x18FEF1FE & 0x1FFFFFFF
    kept, last = [], {}
    for m in msgs:
        if m.arbitration_id == speed_id:
            if m.timestamp - last.get("t", -10) < 1.0:
                continue
            last["t"] = m.timestamp
        kept.append(m)
    p = tmp_path / "slow.blf"
    with can.BLFWriter(str(p)) as w:
        for m in kept:
            w.on_message_received(m)
    return p, REPO / "configs" / "default.yaml"


def test_a_1_hz_speed_message_survives_ingest(slow_log):
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log

    log, cfg = slow_log
    trip = ingest_log(log, load_config(cfg))
    assert "speed" in trip.columns
    assert np.isfinite(trip.columns["speed"]).mean() > 0.9
    assert trip.meta["channels"]["speed"]["rate_hz"] == pytest.approx(1.0, rel=0.05)


def test_a_required_channel_that_ends_all_missing_is_an_error(tmp_path):
    from vehest_cli.config import config_from_dict
    from vehest_cli.errors import MissingChannelError
    from vehest_cli.io.ingest import TripBuilder

    from .conftest import DEMO_DBC

    cfg = config_from_dict({"sources": {"dbc": [str(DEMO_DBC)]},
                            "channels": {"speed": {"signal": "VEHICLE_CCVS.VehSpeed"}}})
    b = TripBuilder(cfg, all_signals=False)
    with pytest.raises(MissingChannelError, match="speed"):
        b.check_columns({"speed": np.full(100, np.nan)}, {"speed": {}})
    cols, stats, warnings = b.check_columns({"speed": np.r_[np.ones(30), np.full(70, np.nan)]}, {"speed": {}})
    assert any("speed" in w and "70 %" in w for w in warnings)


def test_counters_checksums_and_value_tables_are_held_not_interpolated():
    """In every-signal mode an integer signal (scale 1, offset 0), a value table and a
    multiplexer hold their last value: interpolating a checksum invents values it never had."""
    from vehest_cli.io.dbc import SignalPlan
    from vehest_cli.io.ingest import signal_kind

    def plan(**kw):
        base = dict(name="S", byte0=0, nbytes=1, shift=0, length=8, big_endian=False, signed=False, is_float=False,
                    scale=1.0, offset=0.0, mux_signal=None, mux_ids=(), unit="", choices={})
        base.update(kw)
        return SignalPlan(**base)

    assert signal_kind(plan()) == "discrete"  # counter / checksum
    assert signal_kind(plan(choices={0: "off", 1: "on"}, scale=0.5)) == "discrete"
    assert signal_kind(plan(length=1, scale=2.0)) == "discrete"
    assert signal_kind(plan(scale=0.01)) == "continuous"  # a physical value
    assert signal_kind(plan(is_float=True)) == "continuous"
    assert signal_kind(plan(scale=0.01, is_multiplexer=True)) == "discrete"


def test_every_signal_mode_keeps_integers_integer(demo_logs):
    from vehest_cli.config import config_from_dict
    from vehest_cli.io.ingest import ingest_log

    from .conftest import DEMO_DBC

    trip = ingest_log(demo_logs["blf"], config_from_dict({"sources": {"dbc": [str(DEMO_DBC)]}}))
    ints = [c for c in trip.channels if "Counter" in c or "Checksum" in c or c.startswith("TRANSMISSION.Gear")]
    assert len(ints) >= 5
    assert ints
    for c in ints:
        v = trip.columns[c][np.isfinite(trip.columns[c])]
        np.testing.assert_array_equal(v, np.round(v))


def test_an_optional_channel_with_no_valid_sample_is_named_and_left_out():
    from vehest_cli.config import config_from_dict
    from vehest_cli.io.ingest import TripBuilder

    from .conftest import DEMO_DBC

    cfg = config_from_dict({"sources": {"dbc": [str(DEMO_DBC)]}, "channels": {
        "speed": {"signal": "VEHICLE_CCVS.VehSpeed"}, "gear": {"signal": "TRANSMISSION.Gear", "required": False}}})
    b = TripBuilder(cfg, all_signals=False)
    cols, stats, warnings = b.check_columns({"speed": np.ones(10), "gear": np.full(10, np.nan)},
                                            {"speed": {}, "gear": {}})
    assert list(cols) == ["speed"] and b.dropped == ["gear"]
    assert any("gear" in w and "no valid sample" in w for w in warnings)
