"""Payload changes inside a trip (issue 16): stops found, segments compared, a simulated truck that
loads 11 t at a stop detected at that stop with about the right change, a trip without one not
flagged, and mass_history.parquet with a row per segment."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehest_cli.longitudinal.segments import compare, long_stops, segment_bounds


def test_long_stops_and_the_driving_between_them():
    t = np.arange(0, 1000, 0.1)
    v = np.full(t.size, 20.0)
    v[(t > 100) & (t < 130)] = 0.0  # a 30 s traffic light: not a long stop
    v[(t > 400) & (t < 600)] = 0.0  # 200 s: loading
    stops = long_stops(t, v, 90.0)
    assert len(stops) == 1 and stops[0][0] == pytest.approx(400.1) and stops[0][1] == pytest.approx(599.9)
    assert segment_bounds(t, stops) == [(0.0, stops[0][0]), (stops[0][1], pytest.approx(999.9))]


def test_a_change_is_significant_by_the_errors_that_differ_between_segments():
    segs = [{"value_kg": 20_000.0, "noise_kg": 600.0, "model_kg": 0.0},
            {"value_kg": 22_000.0, "noise_kg": 400.0, "model_kg": 0.0},  # z = 2000 / 721 = 2.77: not at z 3
            {"value_kg": 30_000.0, "noise_kg": 500.0, "model_kg": 300.0},
            {"value_kg": None, "noise_kg": 0.0, "model_kg": 0.0}]
    out = compare(segs, 3.0)
    assert out[0]["change_kg"] is None and not out[0]["payload_change"]
    assert out[1]["change_z"] == pytest.approx(2000 / np.hypot(600, 400)) and not out[1]["payload_change"]
    assert out[2]["change_kg"] == 8000 and out[2]["payload_change"]
    assert out[3]["change_kg"] is None and not out[3]["payload_change"]


@pytest.fixture(scope="module")
def loaded_truck(tmp_path_factory):
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.sim.j1939_bus import truck_frames, write_candump_fast
    from vehest_cli.sim.truck import TruckTrip, simulate_truck

    from .conftest import REPO

    trip = TruckTrip.random(3, minutes=20)  # loads about 11 t at a stop after 12.7 min
    run = simulate_truck(trip)
    log = tmp_path_factory.mktemp("loaded") / "truck.log"
    write_candump_fast(truck_frames(run, trip), log)
    cfg = load_config(REPO / "configs" / "j1939-truck.yaml")
    return run, log, cfg, ingest_log(log, cfg)


def test_a_truck_loaded_at_a_stop_is_seen_to_change_there(loaded_truck, tmp_path, capsys):
    from vehest_cli.steps.longitudinal import LongitudinalOptions, run_longitudinal

    from .conftest import run_cli

    run, log, cfg, table = loaded_truck
    (change,) = run.truth["payload_changes"]
    r = run_longitudinal(table.columns, table.rate_hz, cfg.vehicle, LongitudinalOptions())["longitudinal"]
    segs = r.details["mass_segments"]
    flagged = [s for s in segs if s["payload_change"]]
    assert len(flagged) == 1
    seg = flagged[0]
    assert seg["start_s"] == pytest.approx(change["t_s"], abs=5.0)  # the stop it was loaded at
    assert seg["change_kg"] == pytest.approx(change["change_kg"], rel=0.3)
    lo, hi = seg["interval_95_kg"]
    assert lo < change["mass_after_kg"] < hi and r.value == seg["value_kg"]  # the value is the mass now
    # the same through the command: summary.json, the report, and the weight the truck reports after loading
    code, _, err = run_cli(capsys, "estimate", log, "-c", cfg.path, "-o", tmp_path / "o")
    assert code == 0, err
    summ = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert [s["payload_change"] for s in summ["mass_segments"]["segments"]] == [s["payload_change"] for s in segs]
    if summ["reported_weight"] is not None:
        assert summ["reported_weight"]["value_kg"] == pytest.approx(change["mass_after_kg"], rel=0.05)
    assert "Between long stops" in (tmp_path / "o" / "report.html").read_text()


def test_a_trip_without_a_payload_change_is_not_flagged(tmp_path):
    """Two long stops, no loading: the segments agree (the 12-minute trip of the grade tests,
    with two 2-minute stops added)."""
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.sim.j1939_bus import truck_frames, write_candump_fast
    from vehest_cli.sim.truck import TruckTrip, simulate_truck
    from vehest_cli.steps.longitudinal import LongitudinalOptions, run_longitudinal

    from .conftest import REPO

    trip = TruckTrip.random(11, minutes=16, change_payload=False, gross_kg=30_000.0)
    trip.stops = sorted(trip.stops + [(0.3 * trip.length_m, 120.0, 0.0), (0.65 * trip.length_m, 120.0, 0.0)])
    run = simulate_truck(trip)
    log = tmp_path / "t.log"
    write_candump_fast(truck_frames(run, trip), log)
    cfg = load_config(REPO / "configs" / "j1939-truck.yaml")
    table = ingest_log(log, cfg)
    r = run_longitudinal(table.columns, table.rate_hz, cfg.vehicle, LongitudinalOptions())["longitudinal"]
    segs = r.details["mass_segments"]
    assert len(segs) == 3 and not any(s["payload_change"] for s in segs)


def test_mass_history_has_a_row_per_segment():
    import pandas as pd

    from vehest_cli.batch.fleet import history_frame

    segs = [{"start_s": 0.0, "value_kg": 18_000.0, "std_kg": 500.0, "interval_95_kg": [17_020.0, 18_980.0],
             "change_kg": None, "payload_change": False},
            {"start_s": 900.0, "value_kg": 29_000.0, "std_kg": 700.0, "interval_95_kg": [27_628.0, 30_372.0],
             "change_kg": 11_000.0, "payload_change": True}]
    fleet = pd.DataFrame([
        {"vehicle": "T1", "trip": "a", "start": "2026-01-01", "status": "ok", "total_mass_kg": 18_100.0,
         "total_mass_std_kg": 400.0, "total_mass_low_kg": 17_300.0, "mass_segments": None},
        {"vehicle": "T1", "trip": "b", "start": "2026-01-02", "status": "ok", "total_mass_kg": 29_000.0,
         "total_mass_std_kg": 700.0, "total_mass_low_kg": 27_628.0, "mass_segments": json.dumps(segs)}])
    h = history_frame(fleet, overload_kg=28_000.0)
    assert list(h["trip"]) == ["a", "b", "b"] and list(h["segment"].fillna(-1)) == [-1, 0, 1]
    assert h["flags"].tolist() == ["", "", "payload_change"]  # trip b's first segment matches trip a
    assert h["change_kg"].iloc[2] == 11_000.0
    fleet.loc[1, "mass_segments"] = None  # without segments: a row per trip, compared between trips
    h = history_frame(fleet, overload_kg=28_000.0)
    assert h["flags"].tolist() == ["", "payload_change"]
