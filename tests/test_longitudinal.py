"""Longitudinal total-mass estimation (Randon et al.): each derived signal against the
simulator's truth, the selection against the simulated events, the estimator against exact
least squares and a Monte-Carlo coverage check, calibration against generating parameters,
artifacts refusing what they must, and the commands end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehest_cli.dsp.filters import lowpass
from vehest_cli.longitudinal.estimator import LongitudinalEstimator
from vehest_cli.longitudinal.force_model import THETA, Uncertainty, physical_model
from vehest_cli.longitudinal.selection import SelectionRules, select
from vehest_cli.longitudinal.signals import Powertrain, derive, powertrain
from vehest_cli.vehicles import VEHICLE_PRESETS

from .conftest import DEFAULT_CONFIG, REPO

PT = powertrain(VEHICLE_PRESETS["altima"])


def _scenario(payload: float, seed: int, length_scale: float = 1.0, gain: float = 0.0) -> dict:
    L = length_scale
    return {"name": "long", "vehicle": {"preset": "altima", "payload_kg": payload},
            "route": [{"terrain": "smooth_asphalt", "length_m": 1500 * L, "speed_kmh": 60},
                      {"terrain": "rough_asphalt", "length_m": 1500 * L, "speed_kmh": 90},
                      {"terrain": "smooth_asphalt", "length_m": 1000 * L, "speed_kmh": 40}],
            "grade": [[0, 0], [600 * L, 5], [1800 * L, -4], [3000 * L, 2]],
            "stops": [{"at_m": 1200 * L, "duration_s": 8}],
            "turns": [{"at_m": 2500 * L, "length_m": 80, "radius_m": 60, "direction": "left"}],
            "sensors": {"torque_gain_error": gain, "can_delay_ms": [50, 50]},
            "messages": ["IMU_DATA", "WHEEL_SPEEDS", "ENGINE_EEC1", "VEHICLE_CCVS", "TRANSMISSION", "STEERING",
                         "BRAKE", "WHEEL_TORQUE"],
            "physics_hz": 200, "seed": seed}


def _simulate(d, payload, seed, **kw):
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.sim.scenario import Trip, simulate_trip
    from vehest_cli.sim.writers import write_blf

    frames, truth, signals = simulate_trip(Trip.model_validate(_scenario(payload, seed, **kw)), seed)
    log = d / f"trip_{seed}.blf"
    write_blf(frames, log)
    return log, ingest_log(log, load_config(DEFAULT_CONFIG)), truth, signals


@pytest.fixture(scope="module")
def long_trip(tmp_path_factory):
    return _simulate(tmp_path_factory.mktemp("long"), 150.0, 1)


def _truth_on(trip, signals, key_or_array):
    """A true physical signal on the trip's grid, through the same 0.5 Hz low-pass."""
    x = signals[key_or_array] if isinstance(key_or_array, str) else key_or_array
    fs = 1.0 / (signals["t"][1] - signals["t"][0])
    return np.interp(trip.columns["t"], signals["t"], lowpass(np.asarray(x, float), fs, 0.5))


# -- derived signals against the simulator's truth ---------------------------------------------

def test_wheel_torque_from_engine_torque_and_gear_matches_the_true_wheel_torque(long_trip):
    _, trip, _, signals = long_trip
    cols = {k: v for k, v in trip.columns.items() if k != "wheel_torque"}
    sig = derive(cols, 100.0, PT, rate_hz=100.0)
    true = _truth_on(trip, signals, np.interp(signals["t"], signals["drive"].t, signals["drive"].wheel_torque))
    sel = select(sig, SelectionRules())
    rel = np.sqrt(np.mean((sig.wheel_torque[sel.keep] - true[sel.keep]) ** 2)) / np.sqrt(np.mean(true[sel.keep] ** 2))
    assert rel < 0.03
    assert "engine_torque" in sig.notes[0]


def test_acceleration_from_speed_matches_the_true_acceleration(long_trip):
    _, trip, _, signals = long_trip
    sig = derive(trip.columns, 100.0, PT, rate_hz=100.0)
    true = _truth_on(trip, signals, "accel")
    moving = sig.speed > 3
    assert np.sqrt(np.mean((sig.accel[moving] - true[moving]) ** 2)) < 0.03
    assert np.sqrt(np.mean(true[moving] ** 2)) > 0.2  # the trip does accelerate


def test_grade_from_the_imu_matches_the_true_grade(long_trip):
    _, trip, _, signals = long_trip
    sig = derive(trip.columns, 100.0, PT, rate_hz=100.0)
    true = np.interp(trip.columns["t"], signals["t"], signals["grade"])
    keep = select(sig, SelectionRules()).keep
    err = sig.grade[keep] - true[keep]
    assert np.sqrt(np.mean(err ** 2)) < 0.006  # 0.6 % of grade on the selected samples
    assert np.abs(true[keep]).max() > 0.03


def test_selection_leaves_out_braking_turns_and_shifts(long_trip):
    _, trip, _, signals = long_trip
    sig = derive(trip.columns, 10.0 * 10, PT)
    sel = select(sig, SelectionRules())
    d = signals["drive"]
    on_grid = lambda x: np.interp(sig.t, d.t, x) > 0.01  # noqa: E731
    assert not (sel.keep & on_grid(d.brake)).any()
    assert not (sel.keep & on_grid(d.clutch)).any()
    assert not (sel.keep & on_grid(np.abs(d.yaw_rate) > 0.05)).any()
    assert 0.15 < sel.kept_fraction < 0.9
    rep = sel.report()
    assert set(rep["removed_fraction"]) >= {"speed", "braking", "clutch_or_shift", "not_straight", "grade_unstable"}
    assert rep["removed_fraction"]["braking"] > 0 and rep["rules_not_applied"] == []


# -- the estimator ---------------------------------------------------------------------------

def _synthetic(rng, n=6000, m=1500.0, rho=0.97, noise=150.0, fs=10.0, grade_mean=0.0):
    """Components for which m a = f + AR(1) noise holds exactly (physical model's theta)."""
    fm = physical_model(PT, Uncertainty(), has_gear=False)
    fm.theta_cov = None
    t = np.arange(n) / fs
    v = 15 + 5 * np.sin(2 * np.pi * t / 300)
    acc = 0.5 * np.sin(2 * np.pi * t / 23) + 0.3 * np.sin(2 * np.pi * t / 61)
    grade = grade_mean + 0.03 * np.sin(2 * np.pi * t / 170)
    e = np.zeros(n)
    w = rng.normal(0, noise * np.sqrt(1 - rho ** 2), n)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + w[k]
    th = fm.theta
    a = acc + 9.80665 * np.sin(grade) + th[0] * 9.80665 * np.cos(grade)
    f_wo_torque = th[3] * acc + th[5] * v ** 2
    torque = (m * a - f_wo_torque + e) / th[2]
    z = np.column_stack([acc + 9.80665 * np.sin(grade), 9.80665 * np.cos(grade), np.ones(n), torque, acc,
                         np.zeros(n), v ** 2, np.zeros(n)])
    return t, z, fm


def test_rls_with_forgetting_equals_weighted_least_squares():
    t, z, fm = _synthetic(np.random.default_rng(0))
    keep = np.ones(t.size, bool)
    keep[1000:1500] = False
    est = LongitudinalEstimator(fm, memory_s=120.0, min_selected_s=0)
    res = est.run(t, z, 10.0, exclude=~keep)
    lam = 1 - 1 / (120.0 * 10.0)
    zi = z[keep]
    w = lam ** np.arange(zi.shape[0] - 1, -1, -1)
    p_a, p_f = fm.coefficients()
    a, f = zi @ p_a, zi @ p_f
    assert res.trace_value[-1] == pytest.approx(np.sum(w * a * f) / np.sum(w * a * a), rel=1e-9)


def test_interval_covers_the_true_mass_about_95_percent_of_the_time():
    """Monte Carlo with strongly autocorrelated residuals: the white-noise formula alone
    covered about 40 %; the Newey-West inflation must bring it near 95 %."""
    rng = np.random.default_rng(1)
    inside, errs = [], []
    for _ in range(120):
        t, z, fm = _synthetic(rng, n=3000)
        res = LongitudinalEstimator(fm, memory_s=None, min_selected_s=0).run(t, z, 10.0)
        errs.append(res.value - 1500.0)
        inside.append(abs(res.value - 1500.0) <= 1.96 * res.std)
    assert abs(np.mean(errs)) < 3 * np.std(errs) / np.sqrt(len(errs))  # unbiased
    assert 0.88 <= np.mean(inside) <= 0.995


def test_too_little_valid_driving_gives_no_number_and_says_so():
    t, z, fm = _synthetic(np.random.default_rng(2), n=3000)
    keep = np.zeros(t.size, bool)
    keep[:300] = True  # 30 s
    res = LongitudinalEstimator(fm, min_selected_s=60).run(t, z, 10.0, exclude=~keep)
    assert res.value is None and "too_little_data" in res.flags
    assert any("too little valid driving" in n for n in res.notes)


def test_drift_is_flagged_when_the_mass_changes_mid_trip():
    t, z, fm = _synthetic(np.random.default_rng(3), noise=30.0)
    _, z2, _ = _synthetic(np.random.default_rng(4), m=1800.0, noise=30.0)
    z[3000:] = z2[3000:]  # passengers got in
    res = LongitudinalEstimator(fm, memory_s=None).run(t, z, 10.0)
    assert "drift" in res.flags
    m1, m2 = res.details["halves_kg"]
    assert m1 == pytest.approx(1500, rel=0.03) and m2 == pytest.approx(1800, rel=0.03)


def test_physical_parameter_uncertainty_propagates_as_torque_gain():
    t, z, fm = _synthetic(np.random.default_rng(5), noise=1.0)
    fm.theta_cov = np.zeros((7, 7))
    fm.theta_cov[2, 2] = (0.05 * fm.theta[2]) ** 2  # 5 % on 1/r: the mass scales with it
    res = LongitudinalEstimator(fm).run(t, z, 10.0)
    # m = (th1 T + rest)/a: dm/dth1 = m_torque_part/th1; the torque carries most of f here
    assert res.details["uncertainty_kg"]["force_model"] == pytest.approx(0.05 * 1500, rel=0.35)


def test_estimated_constant_force_equals_least_squares_with_an_intercept():
    """With ``offset_ridge = 0`` and no forgetting, the mass is the slope of an ordinary least
    squares fit of f on (a, 1) (numpy's lstsq, the reference)."""
    t, z, fm = _synthetic(np.random.default_rng(6))
    z[:, 3] += 80.0 / fm.theta[2]  # a constant force the model does not know (80 N)
    res = LongitudinalEstimator(fm, memory_s=None, min_selected_s=0, offset_ridge=0.0).run(t, z, 10.0)
    p_a, p_f = fm.coefficients()
    X = np.column_stack([z @ p_a, np.ones(t.size)])
    slope = np.linalg.lstsq(X, z @ p_f, rcond=None)[0][0]
    assert res.value == pytest.approx(slope, rel=1e-9)
    plain = LongitudinalEstimator(fm, memory_s=None, min_selected_s=0).run(t, z, 10.0)
    assert abs(res.value - 1500.0) < 0.5 * abs(plain.value - 1500.0)  # the plain fit takes the force as mass


def test_a_constant_force_error_is_absorbed_and_its_sensitivity_leaves_the_interval():
    """A rolling resistance 30 % off and an accelerometer offset: the fixed model's mass moves
    by several sigma of its noise, the estimated constant's stays within its interval, and its
    force-model term (the rolling resistance's and constant drag's spreads) shrinks."""
    rng = np.random.default_rng(7)
    t, z, fm = _synthetic(rng, noise=60.0, grade_mean=0.03)  # uphill on average, as selected driving is
    fm.theta_cov = np.diag([(0.2 * fm.theta[0]) ** 2, 30.0 ** 2, 0, 0, 0, 0, 0])
    wrong = fm.theta.copy()
    wrong[0] *= 0.7  # the datasheet's C_rr is 30 % low
    from dataclasses import replace

    bad = replace(fm, theta=wrong)
    z = z.copy()
    z[:, 0] -= 0.03  # an IMU offset of -0.03 m/s^2 reaches a = accel + g sin(grade)
    keep = np.ones(t.size, bool)
    fixed = LongitudinalEstimator(bad, memory_s=None, min_selected_s=0).run(t, z, 10.0)
    est = LongitudinalEstimator(bad, memory_s=None, min_selected_s=0)
    est.offset_ridge = est.ridge_for(z, keep, 10.0, 9.80665 * 0.2 * fm.theta[0], 30.0)
    assert est.offset_ridge is not None and est.offset_ridge < 0.1 * t.size  # the data dominate the prior
    res = est.run(t, z, 10.0)
    assert abs(fixed.value - 1500.0) > 3 * fixed.details["uncertainty_kg"]["noise"]
    assert abs(res.value - 1500.0) < 1.96 * res.std
    assert res.details["uncertainty_kg"]["force_model"] < 0.2 * fixed.details["uncertainty_kg"]["force_model"]


def test_a_strong_prior_on_the_constant_gives_the_fixed_model_back():
    t, z, fm = _synthetic(np.random.default_rng(8))
    fixed = LongitudinalEstimator(fm, memory_s=120.0, min_selected_s=0).run(t, z, 10.0)
    stiff = LongitudinalEstimator(fm, memory_s=120.0, min_selected_s=0, offset_ridge=1e12).run(t, z, 10.0)
    assert stiff.value == pytest.approx(fixed.value, rel=1e-6)


# -- calibration -------------------------------------------------------------------------------

def _calibration_trips(rng, theta, masses):
    from vehest_cli.longitudinal.calibrate import CalibrationTrip

    trips = []
    p_a_th = theta
    for j, m in enumerate(masses):
        n = 4000
        t = np.arange(n) / 10.0
        acc = rng.normal(0, 0.4, n)
        grade = rng.normal(0, 0.03, n)
        v = rng.uniform(8, 30, n)
        r2 = rng.choice([0.0, 50.0, 120.0], n)
        a = acc + 9.80665 * np.sin(grade) + p_a_th[0] * 9.80665 * np.cos(grade)
        rest = p_a_th[1] + p_a_th[3] * acc + p_a_th[4] * acc * r2 + p_a_th[5] * v ** 2
        torque = (m * a - rest) / p_a_th[2]
        measured = acc + 9.80665 * np.sin(grade) + rng.normal(0, 0.02, n)  # accelerometer noise
        z = np.column_stack([measured, 9.80665 * np.cos(grade), np.ones(n), torque, acc,
                             acc * r2, v ** 2, np.zeros(n)])
        feats = np.column_stack([v, v ** 2, torque, np.sqrt(r2), v, np.gradient(torque)])
        trips.append(CalibrationTrip(f"t{j}", m, z, feats, np.ones(n, bool), t, 10.0))
    return trips


def test_robust_calibration_recovers_the_generating_parameters():
    from vehest_cli.longitudinal.calibrate import fit_theta

    theta = np.array([0.012, 40.0, 1 / 0.31, -45.0, -0.2, -0.4, 0.0])
    trips = _calibration_trips(np.random.default_rng(6), theta, [1300, 1450, 1600, 1700])
    trips[0].z[::50, 3] *= 3  # CAN glitches: the robust fit shrugs them off
    got = fit_theta(trips)
    np.testing.assert_allclose(got[[0, 2, 3, 5]], theta[[0, 2, 3, 5]], rtol=0.05)
    assert got[1] == pytest.approx(40.0, abs=25)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    from vehest_cli.longitudinal.artifact import save_model
    from vehest_cli.longitudinal.calibrate import calibrate

    theta = np.array([0.011, 0.0, 1 / 0.315, -44.0, -0.18, -0.41, 0.0])
    trips = _calibration_trips(np.random.default_rng(7), theta, [1350, 1500, 1650])
    fit = calibrate(trips, hybrid=True, hidden=(5,), estimator_kw={"memory_s": None})
    net, probe = fit.pop("network"), fit.pop("probe_X")
    d = tmp_path_factory.mktemp("model")
    save_model(d, {"vehicle": PT.fingerprint(), "settings": {"lowpass_hz": 0.5, "grade_lowpass_hz": 0.2,
                                                             "rate_hz": 10.0},
                   "calibrated": fit["calibrated"], "hybrid": fit["hybrid"]}, net, probe)
    return d, fit


def test_calibration_cross_validates_and_the_artifact_loads(model_dir):
    from vehest_cli.longitudinal.artifact import load_model

    d, fit = model_dir
    assert len(fit["calibrated"]["cv"]) == 3 and fit["calibrated"]["cv_rms_error_kg"] < 30
    meta = json.loads((d / "model.json").read_text())
    assert meta["schema"] == "vehest.longitudinal-model/1"
    assert {"numpy", "scikit-learn", "vehest"} <= set(meta["libraries"])
    assert list(meta["calibrated"]["theta"]) == list(THETA)
    models = load_model(d, PT, {"lowpass_hz": 0.5, "grade_lowpass_hz": 0.2, "rate_hz": 10.0})
    assert set(models) == {"longitudinal", "longitudinal_hybrid"}
    assert models["longitudinal_hybrid"].network is not None


@pytest.mark.parametrize("tamper,expect", [
    ("vehicle", "other vehicle values"), ("settings", "other signal settings"),
    ("probe", "do not reproduce the stored predictions"), ("arrays", "does not match the hash"),
    ("schema", "schema")])
def test_an_incompatible_artifact_is_refused_with_the_reason(model_dir, tmp_path, tamper, expect):
    import shutil

    from vehest_cli.longitudinal.artifact import ArtifactError, load_model

    d = tmp_path / "m"
    shutil.copytree(model_dir[0], d)
    meta = json.loads((d / "model.json").read_text())
    pt, settings = PT, {"lowpass_hz": 0.5, "grade_lowpass_hz": 0.2, "rate_hz": 10.0}
    if tamper == "vehicle":
        pt = Powertrain(0.33, gear_ratios=PT.gear_ratios, final_drive=PT.final_drive)
    elif tamper == "settings":
        settings = {**settings, "lowpass_hz": 1.0}
    elif tamper == "probe":  # arrays that no longer give the network's outputs
        meta["arrays"]["probe"]["outputs"][0] += 1.0
    elif tamper == "arrays":
        (d / "model.npz").write_bytes((d / "model.npz").read_bytes()[:-10])
    elif tamper == "schema":
        meta["schema"] = "vehest.longitudinal-model/0"
    (d / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=expect):
        load_model(d, pt, settings)


def test_a_model_written_by_another_library_version_loads_and_predicts_the_same(model_dir, tmp_path):
    """The arrays do not depend on scikit-learn's version (a pickle did)."""
    import shutil

    from vehest_cli.longitudinal.artifact import load_model

    d = tmp_path / "m"
    shutil.copytree(model_dir[0], d)
    meta = json.loads((d / "model.json").read_text())
    meta["libraries"]["scikit-learn"] = "1.3.0"
    (d / "model.json").write_text(json.dumps(meta))
    settings = {"lowpass_hz": 0.5, "grade_lowpass_hz": 0.2, "rate_hz": 10.0}
    a, b = load_model(d, PT, settings), load_model(model_dir[0], PT, settings)
    X = np.asarray(meta["arrays"]["probe"]["X"])
    assert np.array_equal(a["longitudinal_hybrid"].network.predict(X), b["longitudinal_hybrid"].network.predict(X))


# -- the commands --------------------------------------------------------------------------------

def test_the_step_estimates_the_constant_force_a_wrong_datasheet_leaves(long_trip):
    """The simulated Altima against a config whose rolling resistance is 40 % low (a datasheet
    for other tyres): the paper's fixed model reads the missing force as mass, the step's default
    estimates it with the mass and lands within its interval of the simulator's true mass."""
    from vehest_cli.config import config_from_dict
    from vehest_cli.steps.longitudinal import LongitudinalOptions, run_longitudinal

    _, trip, truth, _ = long_trip
    true = truth["masses"]["total_kg"]
    cfg = config_from_dict({"vehicle": {"preset": "altima", "rolling_resistance": 0.6 * 0.011}})
    got = {off: run_longitudinal(trip.columns, trip.rate_hz, cfg.vehicle, LongitudinalOptions(estimate_offset=off))
           ["longitudinal"] for off in (False, True)}
    fixed, ours = got[False], got[True]
    assert abs(ours.value - true) <= 1.96 * ours.std
    assert abs(ours.value - true) < 0.5 * abs(fixed.value - true)
    assert ours.std < fixed.std
    assert any("constant force" in n for n in ours.notes) and not any("constant force" in n for n in fixed.notes)
    # the force it found: the missing 40 % of the rolling resistance, 0.4 C_rr m g, a resistance
    missing = 0.4 * 0.011 * true * 9.80665
    assert ours.details["constant_force"]["extra_resistance_n"] == pytest.approx(missing, rel=0.5)
    assert "constant_force" not in fixed.details


def test_estimate_without_torque_names_the_missing_channel(long_trip, tmp_path, capsys):
    import yaml

    from vehest_cli.cli import main
    from vehest_cli.io.tripfile import TripTable, write_trip

    _, trip, _, _ = long_trip
    cols = {k: v for k, v in trip.columns.items() if k not in ("wheel_torque", "engine_torque")}
    write_trip(TripTable(cols, dict(trip.meta)), tmp_path / "t.parquet")
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({"vehicle": {"preset": "altima"}, "pipeline": [{"estimator": "longitudinal"}]}))
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(tmp_path / "t.parquet"), "-c", str(cfg), "-o", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "wheel_torque" in err and "Traceback" not in err


def test_calibrate_then_estimate_with_the_model(tmp_path, capsys):
    """Three short trips of known payload: calibrate-longitudinal writes a model folder, a config
    naming it gives `longitudinal` (calibrated) and `longitudinal_hybrid` in summary.json."""
    import yaml

    from vehest_cli.cli import main

    logs, rows = [], ["file,total_mass_kg"]
    for seed, payload in ((11, 90.0), (12, 250.0), (13, 375.0)):
        log, _, truth, _ = _simulate(tmp_path, payload, seed, gain=0.04, length_scale=0.5)
        logs.append(log)
        rows.append(f"{log.name},{truth['masses']['total_kg']}")
    (tmp_path / "masses.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(SystemExit) as exc:
        main(["calibrate-longitudinal", *map(str, logs), "--masses", str(tmp_path / "masses.csv"),
              "-c", str(DEFAULT_CONFIG), "-o", str(tmp_path / "model"), "--hidden", "5"])
    assert exc.value.code == 0, capsys.readouterr().err
    meta = json.loads((tmp_path / "model" / "model.json").read_text())
    assert [t["total_mass_kg"] for t in meta["training"]["trips"]] == [1550.0, 1710.0, 1835.0]
    # the torque gain error (+4 %) is learnt: th1 about 1/(1.04 r)
    assert meta["calibrated"]["theta"]["per_wheel_torque"] == pytest.approx(1 / (1.04 * 0.315), rel=0.05)
    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["sources"]["dbc"] = [str(REPO / "configs" / "vehest_demo.dbc")]
    cfg["pipeline"] = [{"estimator": "longitudinal", "model": str(tmp_path / "model")}]
    cfg["outputs"] = {"report": "none"}  # the page is tested elsewhere
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    log, _, truth, _ = _simulate(tmp_path, 200.0, 14, gain=0.04, length_scale=0.5)
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(log), "-c", str(tmp_path / "c.yaml"), "-o", str(tmp_path / "out"), "--json"])
    assert exc.value.code == 0
    est = json.loads(capsys.readouterr().out)["estimates"]
    assert set(est) == {"longitudinal", "longitudinal_hybrid"}
    for e in est.values():
        assert e["quantity"] == "total_mass"
        # a calibrated model learnt the body's pitch with its rotating mass: not corrected twice
        assert not any("pitch under acceleration" in n for n in e["notes"])
        lo, hi = e["interval_95_kg"]
        assert lo < e["value_kg"] < hi
        assert e["value_kg"] == pytest.approx(truth["masses"]["total_kg"], rel=0.08)


def test_a_calibration_keeps_every_parameter_physical_and_says_which_the_bounds_held():
    """Trips generated with a *negative* drag (air pushing the car, non-physical): the bounded
    fit holds aero at 0 and reports the free fit's value (other parameters the misfit pushes to
    a limit are reported too); every parameter is within its bounds; the torque gain stays
    near the generating one; the reported physical values follow from theta."""
    from vehest_cli.longitudinal.calibrate import BOUNDS
    from vehest_cli.longitudinal.calibrate import fit_theta, physical_values

    theta = np.array([0.012, 40.0, 1 / 0.31, -45.0, -0.2, +0.3, 0.0])
    trips = _calibration_trips(np.random.default_rng(16), theta, [1300, 1450, 1600, 1700])
    rep: dict = {}
    got = fit_theta(trips, rep)
    assert got[5] == pytest.approx(0.0, abs=1e-12) and rep["at_bounds"]["aero"] == pytest.approx(0.3, rel=0.1)
    for name, v in zip(THETA[:6], got):
        lo, hi = BOUNDS[name]
        assert lo <= v <= hi, name
    phys = physical_values(dict(zip(THETA, got)))
    assert phys["effective_wheel_radius_m"] == pytest.approx(0.31, rel=0.1)
    assert phys["rotating_mass_kg"] == pytest.approx(-got[3]) and phys["cda_m2"] == pytest.approx(0.0, abs=1e-12)


def test_a_torque_that_does_not_push_the_vehicle_is_refused():
    from vehest_cli.longitudinal.calibrate import NonPhysicalFit, fit_theta

    theta = np.array([0.012, 40.0, 1 / 0.31, -45.0, -0.2, -0.4, 0.0])
    trips = _calibration_trips(np.random.default_rng(17), theta, [1300, 1450, 1600])
    for tr in trips:
        tr.z[:, 3] *= -1  # the torque channel mapped with the wrong sign
    with pytest.raises(NonPhysicalFit, match="sign, unit and mapping"):
        fit_theta(trips)


def test_trips_of_the_same_name_from_different_folders_are_told_apart():
    from pathlib import Path

    from vehest_cli.jobs.calibrate import unique_names

    paths = [Path("fleet/mon/commute.blf"), Path("fleet/tue/commute.blf"), Path("fleet/tue/school.blf")]
    assert unique_names(paths) == ["mon/commute.blf", "tue/commute.blf", "school.blf"]


def test_calibrate_longitudinal_refuses_a_non_physical_fit_with_exit_2(tmp_path, monkeypatch, capsys):
    """The command turns the fit's refusal into exit 2 with the reason, and writes no model."""
    import shutil

    import vehest_cli.jobs.calibrate as jc
    from vehest_cli.cli import main
    from vehest_cli.longitudinal.calibrate import NonPhysicalFit

    logs = []
    for i in range(3):
        p = tmp_path / f"d{i}" / "demo.blf"
        p.parent.mkdir()
        shutil.copy(REPO / "sample_logs" / "demo_drive.blf", p)
        logs.append(p)
    (tmp_path / "m.csv").write_text("file,total_mass_kg\n" + "".join(f"{p},{1500 + 50 * i}\n" for i, p in enumerate(logs)))

    def refuse(*a, **k):
        raise NonPhysicalFit("the wheel torque does not push the vehicle as a torque does")

    monkeypatch.setattr(jc, "calibrate", refuse)
    with pytest.raises(SystemExit) as exc:
        main(["-q", "calibrate-longitudinal", *map(str, logs), "--masses", str(tmp_path / "m.csv"),
              "-c", str(DEFAULT_CONFIG), "-o", str(tmp_path / "model")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "no physical force model fits these 3 trips" in err and "Traceback" not in err
    assert not (tmp_path / "model").exists()


def test_the_pitch_per_acceleration_is_the_full_cars_own():
    """``VehicleConfig.pitch_per_accel`` (the load transfer's moment over the wheel rates' pitch
    stiffness, tyres in series) against the simulator's full car integrated under a step of
    2 m/s^2 on a flat road: its steady pitch per unit acceleration."""
    from vehest_cli.config import config_from_dict
    from vehest_cli.sim.fullcar import simulate_ride
    from vehest_cli.sim.vehicle import preset

    v = preset("altima")
    fs = 500.0
    n = int(20 * fs)
    ax = np.where(np.arange(n) / fs > 5, 2.0, 0.0)
    ride = simulate_ride(v, np.zeros((n, 4)), np.zeros((n, 4)), fs, accel_x=ax)
    sim = (ride.pitch[-1] - ride.pitch[int(4 * fs)]) / 2.0
    cfg = config_from_dict({"vehicle": {
        "spring_front_npm": v.spring_front_npm, "spring_rear_npm": v.spring_rear_npm, "wheelbase_m": v.wheelbase_m,
        "cg_to_front_m": v.cg_to_front_m, "cg_height_m": v.cg_height_m,
        "prior": {"mass_mean_kg": v.sprung_mass_kg, "mass_spread_kg": 100.0, "damping_mean_nspm": 5000.0,
                  "damping_spread_nspm": 1000.0},
        "quarter_car": {"sprung_kg": 300.0, "unsprung_kg": 40.0, "spring_npm": 30_000.0, "damper_nspm": 2_000.0,
                        "tyre_npm": v.tyre_stiffness_npm, "tyre_damping_nspm": 100.0}}})
    assert sim > 0  # nose up under acceleration
    assert cfg.vehicle.pitch_per_accel() == pytest.approx(sim, rel=0.05)
    assert config_from_dict({"vehicle": {"preset": "altima", "cg_height_m": None}}).vehicle.pitch_per_accel() is None
    measured = {"preset": "altima", "pitch_gradient_rad_per_mps2": 0.002}  # a measured one wins
    assert config_from_dict({"vehicle": measured}).vehicle.pitch_per_accel() == 0.002
    from vehest_cli.errors import ConfigError

    soft = config_from_dict({"vehicle": {"preset": "altima", "spring_front_npm": 50.0, "spring_rear_npm": 50.0}})
    with pytest.raises(ConfigError, match="cg_height_m .* pitch_gradient_rad_per_mps2"):
        soft.vehicle.pitch_per_accel()  # springs of 50 N/m: a unit slip, named with the values


def test_the_imu_pitch_correction_takes_the_bodys_pitch_out_of_the_mass(long_trip):
    """The IMU on the body reads its pitch under acceleration as grade, a term in the
    acceleration the mass cannot be told from: the trip's mass reads low without the
    correction, closer to the simulator's truth with it (the preset's typical c.g. height,
    not the simulator's)."""
    from vehest_cli.config import load_config
    from vehest_cli.steps.longitudinal import LongitudinalOptions, run_longitudinal

    _, trip, truth, _ = long_trip
    vehicle = load_config(DEFAULT_CONFIG).vehicle
    true = truth["masses"]["total_kg"]
    got = {pc: run_longitudinal(trip.columns, trip.rate_hz, vehicle, LongitudinalOptions(pitch_correction=pc))
           ["longitudinal"] for pc in (False, True)}
    assert got[False].value < true  # the body's pitch made it read low
    assert abs(got[True].value - true) < 0.7 * abs(got[False].value - true)
    assert any("pitch under acceleration" in n for n in got[True].notes)
    assert not any("pitch under acceleration" in n for n in got[False].notes)


def test_the_hybrid_network_trains_on_5_hz_samples_of_the_selected_driving():
    """``residual_target`` takes every 20th selected sample of a 100 Hz trip (the signals are
    low-passed at 0.5 Hz), and each residual is ``m a - f`` of those samples."""
    from vehest_cli.longitudinal.calibrate import CalibrationTrip, residual_target
    from vehest_cli.longitudinal.force_model import ForceModel

    rng = np.random.default_rng(8)
    n = 3000
    z = rng.standard_normal((n, 8))
    keep = rng.random(n) < 0.6
    trip = CalibrationTrip("t", 1500.0, z, rng.standard_normal((n, 6)), keep, np.arange(n) / 100.0, 100.0)
    theta = np.array([0.01, 5.0, 3.0, -10.0, -0.1, -0.4, 0.0, 0.0])
    X, r = residual_target([trip], theta)
    rows = np.flatnonzero(keep)[::20]
    assert X.shape == (rows.size, 6) and np.array_equal(X, trip.features[rows])
    p_a, p_f = ForceModel("calibrated", theta).coefficients()
    np.testing.assert_allclose(r, 1500.0 * (z[rows] @ p_a) - z[rows] @ p_f)
