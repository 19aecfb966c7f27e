"""Reading what a step will read again in the same pass as the trip table
(``io.ingest.ingest_with_reads``, ``jobs.estimate.load_trip_and_reader``): each table must be
exactly what a separate ``read_channels`` of the log gives (the reference: the old second
read), the main table exactly ``ingest_log``'s, and a read the config cannot serve must fall
back to reading the log again, not fail the trip."""

from __future__ import annotations

import numpy as np
import pytest

from vehest_cli.config import load_config
from vehest_cli.errors import MissingChannelError
from vehest_cli.io.ingest import channels_of, ingest_log, ingest_with_reads, read_channels, read_key
from vehest_cli.jobs import estimate as estimate_job
from vehest_cli.steps import STEPS

from .conftest import DEFAULT_CONFIG, REPO

WHEELS = ["accel_z_fl", "accel_z_fr", "accel_z_rl", "accel_z_rr"]


def _same_columns(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k], equal_nan=True), k


def _with_imu(cfg):
    """The default config with two channels from the MCAP's JSON IMU topic as well."""
    chans = dict(cfg.channels)
    chans["accel_z_body"] = chans["accel_z_fl"].model_copy(update={"signal": None, "topic": "/imu",
                                                                   "field": "linear_acceleration.z"})
    return cfg.model_copy(update={"channels": chans})


@pytest.mark.parametrize("log, rate_hz", [("demo_drive.blf", 500.0), ("demo_drive.blf", 250.0),
                                          ("demo_drive.mcap", 500.0), ("ride/mixed_ride.blf", 500.0),
                                          ("damaged/demo_drive_truncated.blf", 500.0)])
def test_a_read_in_the_same_pass_is_the_separate_read_exactly(log, rate_hz):
    cfg = load_config(DEFAULT_CONFIG)
    path = REPO / "sample_logs" / log
    channels = WHEELS
    if log.endswith(".mcap"):
        cfg, channels = _with_imu(cfg), ["accel_z_body", "accel_z_fl"]
    trip, tables = ingest_with_reads(path, cfg, [(channels, rate_hz)])
    ref = ingest_log(path, cfg)
    _same_columns(trip.columns, ref.columns)
    assert trip.meta["warnings"] == ref.meta["warnings"] and trip.meta["channels"] == ref.meta["channels"]
    cols, rate, source = channels_of(tables[read_key(channels, rate_hz)], channels)
    ref_cols, ref_rate, ref_source = read_channels(path, cfg, channels, rate_hz)
    assert rate == ref_rate == rate_hz and source == ref_source
    _same_columns(cols, ref_cols)
    assert cols["t"].size > 0.99 * rate_hz * ref.columns["t"][-1]


def test_a_read_the_config_cannot_serve_is_left_to_the_step():
    """An unmapped channel, or one whose message the log lacks: the trip is read as without
    the request, and no table is offered (the step's own read then says why)."""
    cfg = load_config(DEFAULT_CONFIG)
    path = REPO / "sample_logs" / "terrain" / "terrain_00.blf"  # no torque messages in it
    trip, tables = ingest_with_reads(path, cfg, [(["altitude"], 500.0), (["wheel_torque"], 500.0),
                                                 (WHEELS, 500.0)])
    assert list(tables) == [read_key(WHEELS, 500.0)]
    _same_columns(trip.columns, ingest_log(path, cfg).columns)
    with pytest.raises(MissingChannelError, match="wheel_torque"):  # what the step's own read then says
        read_channels(path, cfg, ["wheel_torque"], 500.0)


def test_a_read_ahead_that_fails_never_fails_the_trip(monkeypatch):
    """Whatever error the table read ahead meets (here a timestamp error from its aligners
    only), the trip is read as without it and no table is offered."""
    from vehest_cli.errors import TimestampError
    from vehest_cli.io import ingest

    cfg = load_config(DEFAULT_CONFIG)
    path = REPO / "sample_logs" / "demo_drive.blf"
    real = ingest.TripBuilder.finish

    def finish(self):
        if self.config.resample.rate_hz == 500.0:
            raise TimestampError("no samples to align")
        return real(self)

    monkeypatch.setattr(ingest.TripBuilder, "finish", finish)
    trip, tables = ingest_with_reads(path, cfg, [(WHEELS, 500.0)])
    assert tables == {}
    _same_columns(trip.columns, ingest_log(path, cfg).columns)


def test_every_step_says_what_it_reads_again_as_a_list():
    for name, step in STEPS.items():
        opts = step.Options.model_validate({"model": str(REPO / "configs" / "terrain-model")} if name == "terrain"
                                           else {})
        reads = step.reads(opts)
        assert isinstance(reads, list) and all(isinstance(c, list) and isinstance(r, float) for c, r in reads)
    assert STEPS["terrain"].reads(STEPS["terrain"].Options(model=str(REPO / "configs" / "terrain-model"))) == \
        [(WHEELS, 500.0)]
    assert STEPS["terrain"].reads(STEPS["terrain"].Options(model=str(REPO / "no-such-model"))) == []


def test_estimate_reads_the_log_once_and_classifies_the_terrain_as_with_two_reads(monkeypatch, tmp_path):
    cfg = load_config(DEFAULT_CONFIG)
    log = REPO / "sample_logs" / "ride" / "mixed_ride.blf"
    second_reads = []
    real = estimate_job.read_channels

    def spy(*a, **k):
        second_reads.append(a[2])
        return real(*a, **k)

    monkeypatch.setattr(estimate_job, "read_channels", spy)
    trip, reader = estimate_job.load_trip_and_reader(log, cfg, [])
    once = estimate_job.run_estimate(trip, cfg, reader)
    assert second_reads == []  # served from the same pass
    twice = estimate_job.run_estimate(trip, cfg, lambda ch, rate: real(log, cfg, ch, rate))
    assert once.terrain.rows == twice.terrain.rows and once.terrain.impulses == twice.terrain.impulses
    assert once.summary["terrain"] == twice.summary["terrain"]
    # a table is handed over once: asked again, the log is read again
    reader(WHEELS, 500.0)
    assert second_reads == [WHEELS]
