"""Grade without an IMU (issue 16): GNSS altitude's slope against the true grade of a known road,
the altitude noise measured back, the mass error a grade error causes against a Monte Carlo of
the regression, and a simulated truck on its J1939 bus read back channel for channel."""

from __future__ import annotations

import numpy as np
import pytest

from vehest_cli.longitudinal.grade import distance_m, grade_from_altitude, grade_mass_rel_sd


def _road(fs=20.0, minutes=20.0, v=22.0, seed=0):
    """A road of sinusoidal grade (2 % amplitude, 2 km wavelength) driven at ``v``; GNSS altitude
    at 1 Hz (held between fixes, as an aligner's interpolation would not be: linear instead)
    with white noise of 1.5 m."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(minutes * 60 * fs)) / fs
    s = v * t
    grade = 0.02 * np.sin(2 * np.pi * s / 2000.0)
    h = 300 + np.cumsum(np.tan(grade)) * v / fs
    fix_t = np.arange(0, t[-1], 1.0)
    fix_h = np.interp(fix_t, t, h) + rng.normal(0, 1.5, fix_t.size)
    return t, np.full(t.size, v), grade, np.interp(t, fix_t, fix_h)


def test_gnss_grade_follows_the_road_and_measures_the_receiver_noise():
    t, v, grade, alt = _road()
    g = grade_from_altitude(alt, v, 20.0, window_m=400.0)
    ok = np.isfinite(g.alpha)
    assert ok.mean() > 0.97
    # a 400 m local fit of a 2 km sine: the slope's attenuation is sinc-like, about 6.4 % here
    k = 2 * np.pi / 2000.0
    w = 400.0
    gain = 3 * (np.sin(k * w / 2) - (k * w / 2) * np.cos(k * w / 2)) / (k * w / 2) ** 3
    err = g.alpha[ok] - gain * grade[ok]
    assert abs(np.mean(err)) < 1e-3
    # the error's size is what the module says: sigma_h sqrt(12 / n) / W, n = W / v fixes
    predicted = 1.5 * np.sqrt(12 / (w / 22.0)) / w
    assert np.std(err) == pytest.approx(predicted, rel=0.35)
    assert g.sd_rad == pytest.approx(predicted, rel=0.35)  # measured from the data, not told


def test_no_altitude_or_no_driving_gives_no_grade():
    g = grade_from_altitude(np.full(100, np.nan), np.full(100, 20.0), 20.0)
    assert np.isnan(g.alpha).all()
    g = grade_from_altitude(np.full(2000, 300.0), np.zeros(2000), 20.0)  # standing: no window of road
    assert np.isnan(g.alpha).all()


def test_the_mass_error_a_grade_error_causes_matches_a_monte_carlo_of_the_regression():
    rng = np.random.default_rng(1)
    n, fs = 20_000, 10.0
    v = 15 + 5 * np.sin(np.arange(n) / 300.0)
    d = distance_m(v, fs)
    a = 0.3 * np.sin(np.arange(n) / 40.0) + 0.1 + 0.05 * rng.normal(size=n)
    f = 30_000.0 * a
    sd, corr = 0.004, 500.0
    block = np.floor(d / corr).astype(int)
    rel = []
    for _ in range(400):
        delta = rng.normal(0, sd, block.max() + 1)[block]
        am = a + 9.80665 * delta
        rel.append(np.sum(am * f) / np.sum(am * am) / 30_000.0 - 1)
    assert grade_mass_rel_sd(a, d, sd, corr) == pytest.approx(np.std(rel), rel=0.15)


@pytest.fixture(scope="module")
def truck_trip(tmp_path_factory):
    from vehest_cli.sim.j1939_bus import truck_frames, write_candump_fast
    from vehest_cli.sim.truck import TruckTrip, simulate_truck

    trip = TruckTrip.random(11, minutes=12, change_payload=False, gross_kg=30_000.0)
    run = simulate_truck(trip)
    frames = truck_frames(run, trip)
    log = tmp_path_factory.mktemp("truck") / "truck.log"
    write_candump_fast(frames, log)
    return trip, run, log


def test_the_simulated_truck_s_bus_reads_back_as_the_ecus_sent_it(truck_trip):
    """candump written fast, read by python-can's reader: the same frames; through the truck
    config the channels are the simulated values (speed with the nominal radius, whole-percent
    torque, the reference torque from its BAM sessions, gear ratio, retarder fraction)."""
    import can

    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log

    from .conftest import REPO

    trip, run, log = truck_trip
    with can.LogReader(str(log)) as r:
        n_ref = sum(1 for _ in r)
    trip_table = ingest_log(log, load_config(REPO / "configs" / "j1939-truck.yaml"))
    assert trip_table.meta["reader"]["data_frames"] == n_ref
    c = trip_table.columns
    t = c["t"]
    ref_v = np.interp(t, run.t - run.t[0], run.v / (1 + trip.radius_error))
    moving = np.isfinite(c["speed"]) & (ref_v > 2)
    assert np.median(np.abs(c["speed"][moving] - ref_v[moving])) < 0.05
    assert np.nanmedian(c["engine_reference_torque"]) == 2600.0
    assert np.nanmax(c["retarder_reference_torque"]) == 3500.0 and np.nanmax(c["engine_brake_reference_torque"]) == 2600.0
    ratios = set(np.round(np.unique(c["gear_ratio"][np.isfinite(c["gear_ratio"])]), 3))
    assert ratios <= {0.0, *np.round(np.array([16.69, 12.92, 9.93, 7.67, 5.90, 4.57, 3.66, 2.83, 2.17, 1.68, 1.29, 1.00]), 3)}
    assert "altitude" in c and "accel_x" in c
    import pandas as pd

    from vehest_cli.io.raw import ingest_raw

    ingest_raw(log, load_config(REPO / "configs" / "j1939-truck.yaml"), log.parent / "raw")
    eec1 = pd.read_parquet(log.parent / "raw" / "EEC1.parquet")
    pct = eec1["ActualEngPercentTorque"].to_numpy()
    assert np.array_equal(pct, np.round(pct)) and set(eec1["source_address"]) == {0}  # whole percent, the engine
    erc1 = pd.read_parquet(log.parent / "raw" / "ERC1.parquet")
    assert set(erc1["source_address"]) == {15, 16}  # the engine brake and the driveline retarder


def test_a_simulated_truck_s_mass_from_each_grade_source_is_near_the_truth(truck_trip):
    """One 12-minute trip (the benchmark measures the accuracy on 30 longer ones): the IMU's, GNSS's
    and the flat assumption's intervals hold the true mass, a wrong unit or sign anywhere in the J1939 chain
    (percent, reference torque, ratio, retarder) would put it 20 % off or more, and the grade
    source's own error (the IMU's offset, GNSS's noise) is part of the interval."""
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.steps.longitudinal import LongitudinalOptions, run_longitudinal

    from .conftest import REPO

    trip, run, log = truck_trip
    cfg = load_config(REPO / "configs" / "j1939-truck.yaml")
    table = ingest_log(log, cfg)
    true = float(run.mass.mean())
    for grade in ("accel_x", "altitude", "joint", "joint_rls", "flat"):
        res = run_longitudinal(table.columns, table.rate_hz, cfg.vehicle, LongitudinalOptions(grade=grade))
        r = res["longitudinal"]
        assert r.details["grade"]["source"] == {"flat": "assumed flat"}.get(grade, grade)
        if r.value is None:
            assert grade == "flat"
            continue
        if grade != "joint_rls":  # Vahidi's RLS: its (poor) coverage is measured in the benchmark
            assert abs(r.value - true) < 1.96 * r.std, grade
        if grade != "flat":
            assert abs(r.value - true) / true < 0.20, grade
        if grade in ("accel_x", "altitude"):  # the grade's own error is part of the interval
            assert r.details["grade"]["mass_rel_sd"] > 0
            assert r.std >= r.details["grade"]["mass_rel_sd"] * r.value


def test_simulate_truck_writes_a_log_and_its_truth_the_same_for_the_same_seed(tmp_path, capsys):
    from .conftest import REPO, run_cli

    for d in ("a", "b"):
        code, out, err = run_cli(capsys, "simulate-truck", "-o", tmp_path / d, "--seed", 4, "--minutes", 3,
                                 "--gross-kg", 20_000, "--no-payload-change")
        assert code == 0, err
    log_a, log_b = tmp_path / "a" / "truck_4.log", tmp_path / "b" / "truck_4.log"
    assert log_a.read_bytes() == log_b.read_bytes()
    truth = __import__("json").loads((tmp_path / "a" / "truck_4.truth.json").read_text())
    assert truth["masses"]["total_kg"] == pytest.approx(20_000, rel=0.01)  # less the fuel burnt
    code, _, err = run_cli(capsys, "estimate", log_a, "-c", REPO / "configs" / "j1939-truck.yaml", "-o", tmp_path / "o")
    assert code == 0, err
    assert (tmp_path / "o" / "truth.json").exists()  # found beside the log, for the report


def test_the_imu_offset_is_measured_against_gnss_and_removed():
    from vehest_cli.longitudinal.grade import fuse_imu_gnss

    t, v, grade, alt = _road(seed=2)
    gnss = grade_from_altitude(alt, v, 20.0)
    offset = 0.006  # 0.06 m/s^2 of accelerometer offset along the road
    fused = fuse_imu_gnss(grade + offset, gnss, distance_m(v, 20.0))
    assert fused.source == "accel_x+altitude"
    # GNSS's 400 m fit attenuates a 2 km sine by about 6 %: the median difference is still the offset
    assert np.median(fused.alpha - grade) == pytest.approx(0.0, abs=5e-4)
    assert 0 < fused.sd_rad < 5e-4


def test_the_joint_rls_recovers_mass_and_grade_on_its_own_model():
    """Data made from the model the joint RLS assumes (Vahidi et al. 2005): x'' + g C_rr =
    F / M - g sin(alpha), a 30 t truck on a slowly changing grade with varying traction force."""
    from vehest_cli.longitudinal.grade import joint_mass_grade

    rng = np.random.default_rng(4)
    fs, n, m, crr = 10.0, 30_000, 30_000.0, 0.006
    t = np.arange(n) / fs
    alpha = 0.02 * np.sin(2 * np.pi * t / 600.0)
    force = 20_000 + 15_000 * np.sin(2 * np.pi * t / 37.0) + 5_000 * rng.normal(size=n)
    accel = force / m - 9.80665 * np.sin(alpha) - 9.80665 * crr + 0.01 * rng.normal(size=n)
    mass, grade, est = joint_mass_grade(force, accel, np.full(n, 20.0), np.ones(n, bool), fs, 20_000.0, crr)
    assert mass[-1] == pytest.approx(m, rel=0.03)
    late = t > 600
    assert np.sqrt(np.mean((grade[late] - alpha[late]) ** 2)) < 0.003
    assert est.source == "joint_rls" and est.sd_rad > 0


def test_the_grade_of_each_stretch_drops_out_of_the_within_regression():
    """A 30 t truck on a road whose grade is piecewise linear in distance (a new level and slope
    every 200 m stretch) and a constant force the model does not know (a wrong rolling
    resistance): with each stretch's trend removed, the least-squares mass is the true one;
    with the raw components and grade taken as zero it is far off."""
    from vehest_cli.longitudinal.estimator import LongitudinalEstimator
    from vehest_cli.longitudinal.force_model import ForceModel
    from vehest_cli.longitudinal.grade import STRETCH_M, within_stretches

    rng = np.random.default_rng(7)
    fs, n, m, g = 10.0, 20_000, 30_000.0, 9.80665
    t = np.arange(n) / fs
    v = 20.0 + 2.0 * np.sin(2 * np.pi * t / 45.0)
    s = np.cumsum(v) / fs
    stretch = np.floor(s / STRETCH_M)
    level = rng.uniform(-0.04, 0.04, int(stretch.max()) + 1)[stretch.astype(int)]
    slope = rng.uniform(-1e-4, 1e-4, int(stretch.max()) + 1)[stretch.astype(int)]
    sin_alpha = level + slope * (s - stretch * STRETCH_M)  # the grade's force linear in distance
    accel = np.gradient(v, 1 / fs)
    force = m * (accel + g * sin_alpha) + 900.0  # 900 N the model does not know
    torque = force * 0.5  # wheel torque at r = 0.5 m
    # components [accel + g sin(grade), g cos(grade), 1, T_w, accel, accel R^2, v^2, h], grade taken as 0
    z = np.column_stack([accel, np.full(n, g), np.ones(n), torque, accel, np.zeros(n), v ** 2, np.zeros(n)])
    fm = ForceModel("physical", np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0]))
    zw = within_stretches(z, s, t, np.ones(n, bool))
    assert np.nanmax(np.abs(zw[:, 1])) < 1e-9 and np.nanmax(np.abs(zw[:, 2])) < 1e-9  # constants drop out
    est = LongitudinalEstimator(fm, None)
    within = est.run(t, zw, fs)
    raw = est.run(t, z, fs)
    assert within.value == pytest.approx(m, rel=1e-6)
    assert abs(raw.value - m) / m > 0.04  # the grade ignored: several percent off
    # a gap of selected driving (a stop) starts a new stretch: nothing is demeaned across it
    keep = np.ones(n, bool)
    keep[5000:5200] = False
    zg = within_stretches(z, s, t, keep)
    assert np.isnan(zg[5000:5200]).all() and est.run(t, zg, fs, exclude=~keep).value == pytest.approx(m, rel=1e-6)


def test_a_calibrated_model_does_not_count_the_imu_offset_again(truck_trip):
    """A calibration on the vehicle absorbs a constant accelerometer offset (it looks like
    rolling resistance), so only the physical model's interval carries the offset term."""
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.longitudinal.force_model import physical_model
    from vehest_cli.longitudinal.signals import powertrain
    from vehest_cli.steps.longitudinal import LongitudinalOptions, run_longitudinal

    from .conftest import REPO

    _, _, log = truck_trip
    cfg = load_config(REPO / "configs" / "j1939-truck.yaml")
    table = ingest_log(log, cfg)
    st = LongitudinalOptions(grade="accel_x")
    physical = physical_model(powertrain(cfg.vehicle.params()), __import__(
        "vehest_cli.longitudinal.force_model", fromlist=["Uncertainty"]).Uncertainty(), True)
    from dataclasses import replace

    calibrated = replace(physical, kind="calibrated", theta_cov=None)
    for fm, expect in ((physical, True), (calibrated, False)):
        r = run_longitudinal(table.columns, table.rate_hz, cfg.vehicle, st, {"longitudinal": fm})["longitudinal"]
        assert (r.details["grade"]["mass_rel_sd"] > 0) is expect


def test_calibration_refuses_trips_without_a_measured_grade(truck_trip, tmp_path, capsys):
    """Without accel_x or altitude the estimate still runs (grade: joint), but a calibration fits
    rolling resistance and the torque's gain, which a grade estimated with the mass cannot
    separate: exit 2, naming the trip and what to do."""
    from .conftest import REPO, run_cli

    _, _, log = truck_trip
    text = (REPO / "configs" / "j1939-truck.yaml").read_text()
    cfg = tmp_path / "truck.yaml"
    cfg.write_text("\n".join(ln for ln in text.splitlines() if not ln.startswith(("  accel_x:", "  altitude:")))
                   .replace("dbc: [j1939-truck.dbc]", f"dbc: [{REPO / 'configs' / 'j1939-truck.dbc'}]"))
    logs = []
    for i in range(3):
        p = tmp_path / f"t{i}.log"
        p.write_bytes(log.read_bytes())
        logs.append(p)
    masses = tmp_path / "masses.csv"
    masses.write_text("file,total_mass_kg\n" + "".join(f"{p.name},30000\n" for p in logs))
    code, _, err = run_cli(capsys, "calibrate-longitudinal", *logs, "--masses", masses, "-c", cfg, "-o", tmp_path / "m")
    assert code == 2, err
    assert "t0.log has no accel_x or altitude" in err and "measured grade" in err
    assert not (tmp_path / "m").exists()
