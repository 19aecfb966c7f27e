"""Spring rates at the operating point (issue 17): the rate laws against their closed forms,
and the sprung-mass estimate on the full car with springs that stiffen under load, with and
without the law in the config, against the simulator's truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehest_cli.models.springs import SpringLaw, amplification, curve_rate, load_elasticity

from .conftest import REPO, run_cli


def test_a_datasheet_table_gives_the_rate_of_the_law_it_was_made_from():
    """A force-deflection table sampled from the power-law spring ``F(c) = (A c)^(1/(1-n))`` has,
    at any load inside it, the law's rate ``k_r (F / F_r)^n`` (the closed-form derivative)."""
    k_r, f_r, n = 40_000.0, 3_000.0, 0.4
    A = (1 - n) * k_r / f_r ** n
    c = np.linspace(0.01, 0.2, 40)
    table = tuple((float(ci), float((A * ci) ** (1 / (1 - n)))) for ci in c)
    law = SpringLaw(k_r, f_r, n)
    for load in (2_000.0, 3_000.0, 4_500.0):
        assert curve_rate(table, load) == pytest.approx(law.spring_rate(load), rel=2e-3)
    # a motion ratio of 0.8: the spring carries F / 0.8 and the wheel sees 0.64 of its rate
    assert SpringLaw(k_r, f_r, n, motion_ratio=0.8).wheel_rate(2_400.0) == pytest.approx(
        0.64 * law.spring_rate(3_000.0))
    assert not SpringLaw(k_r).load_dependent and SpringLaw(curve=table).load_dependent


def test_the_rate_error_grows_as_the_rate_follows_the_load():
    """``m ∝ k(m)`` at fixed ``k/m``: with ``k ∝ m^e``, ``m ∝ (k_r)^(1/(1-e))``, so a relative rate
    error ``d`` is ``d / (1 - e)`` in the mass; the elasticity of a power law is its exponent."""
    front, rear = SpringLaw(40_000.0, 3_000.0, 0.3), SpringLaw(30_000.0, 2_500.0, 0.3)
    assert load_elasticity(front, rear, 1400.0, 1.0, 2.6) == pytest.approx(0.3, abs=1e-6)
    assert amplification(0.3) == pytest.approx(1 / 0.7)
    e = 0.3
    m = lambda k_r: k_r ** (1 / (1 - e))  # noqa: E731 - the fixed point, up to a constant
    assert (m(1.05) / m(1.0) - 1) == pytest.approx(0.05 * amplification(e), rel=0.05)


RIDE = """
name: springs
vehicle: {{preset: altima, sprung_mass_kg: 1600, overrides: {{spring_load_exponent: 0.5,
  spring_rated_load_front_n: {wf}, spring_rated_load_rear_n: {wr}, spring_progression: 0.0}}}}
route:
  - {{terrain: rough_asphalt, length_m: 700, speed_kmh: 50}}
  - {{terrain: dirt_road, length_m: 600, speed_kmh: 40}}
physics_hz: 1000
seed: 5
"""


def test_a_loaded_car_on_progressive_springs_is_weighed_at_its_own_rates(tmp_path, capsys):
    """The Altima's springs rated at its 1296 kg corner loads, stiffening as load^0.5, carrying
    1600 kg (the independent check's pattern: heavier, stiffer, and every estimator low; the
    springs' cubic stiffening with travel is off, to measure the load's effect alone). With the
    rated rates alone the 2nd-order PC-ML reads low by about the rate ratio; with the law in the
    config, rerun at the rates of its own answer, the error is less than half as large and the
    interval, which now carries the 5 % rate uncertainty amplified by 1 / (1 - 0.5), holds the truth."""
    from vehest_cli.sim.fullcar import static_loads
    from vehest_cli.sim.vehicle import preset

    wf, _, wr, _ = static_loads(preset("altima"))
    (tmp_path / "s.yaml").write_text(RIDE.format(wf=wf, wr=wr))
    code, _, err = run_cli(capsys, "simulate", tmp_path / "s.yaml", "-o", tmp_path / "sim")
    assert code == 0, err
    log = next((tmp_path / "sim").glob("*.blf"))
    truth = json.loads(next((tmp_path / "sim").glob("*truth*.json")).read_text())
    m_true = truth["masses"]["sprung_kg"]
    base = (REPO / "configs" / "default.yaml").read_text().replace("vehest_demo.dbc", str(REPO / "configs" /
                                                                                            "vehest_demo.dbc"))
    pipeline = "pipeline:\n  - prefilter: {cutoff_hz: 5, zeta: 0.7, rate_hz: 100, bias_tau_s: 20}\n" \
               "  - pc_ml: {order: 2, p: 5, check_order: false}\n"
    base = base[:base.index("pipeline:")] + pipeline + "outputs: {report: none}\n"  # the page has its own tests
    results = {}
    rated_at = f"  spring_rated_load_front_n: {wf}\n  spring_rated_load_rear_n: {wr}\n"
    for name, extra in (("rated", ""), ("law", "  spring_load_exponent: 0.5\n" + rated_at),
                        ("air", "  spring_load_exponent: 0.9\n" + rated_at)):
        cfg = tmp_path / f"{name}.yaml"
        cfg.write_text(base.replace("  preset: altima", "  preset: altima\n" + extra, 1))
        code, _, err = run_cli(capsys, "estimate", log, "-c", cfg, "-o", tmp_path / name)
        assert code == 0, err
        results[name] = json.loads((tmp_path / name / "summary.json").read_text())["estimates"]["pc_ml"]
    rated, law, air = results["rated"], results["law"], results["air"]
    # an air spring's ride frequency does not depend on the load: no number, and why
    assert air["value_kg"] is None and "ride_cannot_weigh" in air["flags"]
    err_rated, err_law = (rated["value_kg"] - m_true) / m_true, (law["value_kg"] - m_true) / m_true
    assert err_rated < -0.08  # the rate at 1600 kg is sqrt(1600 / 1296) = 1.11 times the rated one
    # what remains is the 2nd-order model's own error on the full car (1-3 % low on linear springs,
    # docs/benchmarks.md), doubled by 1 / (1 - 0.5) once the rate follows the mass
    assert abs(err_law) < 0.05 and abs(err_law) < abs(err_rated) / 2
    assert abs(law["value_kg"] - m_true) < 1.96 * law["std_kg"]
    springs = law["springs"]
    assert springs["iterations"] >= 1 and springs["load_elasticity"] == pytest.approx(0.5, abs=1e-3)
    assert law["std_kg"] >= 2 * 0.05 * law["value_kg"]  # the rate's 5 %, doubled by 1 / (1 - 0.5)
    m = law["value_kg"]  # fit, rate and the estimator's model floor in quadrature, amplified by 1 / (1 - e)
    assert law["std_kg"] == pytest.approx(2 * np.sqrt(springs["fit_std_kg"] ** 2 + (0.05 * m) ** 2
                                                      + (law["model_floor"] * m) ** 2), rel=1e-6)
    assert law["model_floor"] > 0
    expect_front = preset("altima").spring_front_npm * (law["value_kg"] / preset("altima").sprung_mass_kg) ** 0.5
    assert springs["front_wheel_rate_npm"] == pytest.approx(expect_front, rel=0.01)


def test_a_spring_table_must_rise(tmp_path, capsys):
    """A force-deflection table that does not rise point to point is a config error (exit 2)
    naming the key, before any log is read."""
    base = (REPO / "configs" / "default.yaml").read_text().replace(
        "  preset: altima", "  preset: altima\n  spring_front_curve: [[0.0, 0], [0.05, 2000], [0.04, 2500]]", 1)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(base.replace("vehest_demo.dbc", str(REPO / "configs" / "vehest_demo.dbc")))
    code, _, err = run_cli(capsys, "estimate", REPO / "sample_logs" / "demo_drive.blf", "-c", cfg, "-o", tmp_path / "o")
    assert code == 2, err
    assert "spring_front_curve" in err and "increase" in err
    assert not (tmp_path / "o").exists()
    from vehest_cli.vehicles import VehicleConfig

    with pytest.raises(ValueError, match="finite"):
        VehicleConfig(preset="altima", spring_front_curve=[[0.0, 0.0], [0.05, float("nan")], [0.1, 4000.0]])


def test_a_body_accelerometer_ahead_of_the_cg_is_allowed_for_by_the_4th_order_model(tmp_path, capsys):
    """The body accelerometer 0.5 m ahead of the c.g. reads its pitch acceleration as heave (the
    suspects benchmark: -20 to -40 %); with ``body_accel_x_m: 0.5`` in the config the 4th-order
    exact ML is within 3 % of what it gives on the same road with the accelerometer at the c.g.
    (the two simulations differ in their noise draws; the told and untold runs share a log)."""
    import yaml

    results = {}
    for name, x_m, told in (("cg", 0.0, 0.0), ("ahead", 0.5, 0.0), ("ahead_told", 0.5, 0.5)):
        d = tmp_path / name
        d.mkdir()
        if name != "ahead_told":  # the same log as "ahead", the config told where the sensor is
            scen = {"name": "a", "vehicle": {"preset": "altima"}, "physics_hz": 1000, "seed": 31,
                    "route": [{"terrain": "rough_asphalt", "length_m": 900, "speed_kmh": 50}],
                    "sensors": {"accel_noise": 0.03, "body_accel_x_m": x_m}}
            (d / "s.yaml").write_text(yaml.safe_dump(scen))
            code, _, err = run_cli(capsys, "simulate", d / "s.yaml", "-o", d / "sim")
            assert code == 0, err
            log = next((d / "sim").glob("*.blf"))
        base = (REPO / "configs" / "default.yaml").read_text().replace(
            "vehest_demo.dbc", str(REPO / "configs" / "vehest_demo.dbc"))
        base = base[:base.index("pipeline:")] + "pipeline:\n  - prefilter: {}\n  - exact_ml: {order: 4}\n" \
            "outputs: {report: none}\n"
        cfg = d / "c.yaml"
        cfg.write_text(base.replace("  preset: altima", f"  preset: altima\n  body_accel_x_m: {told}", 1))
        code, _, err = run_cli(capsys, "estimate", log, "-c", cfg, "-o", d / "out")
        assert code == 0, err
        results[name] = json.loads((d / "out" / "summary.json").read_text())["estimates"]["exact_ml_pitch"]["value_kg"]
    assert abs(results["ahead"] / results["cg"] - 1) > 0.2  # pitch read as heave: far off
    assert results["ahead_told"] == pytest.approx(results["cg"], rel=0.03)


def _linear_car_signals(v, seconds: float = 60.0, fs_phys: float = 500.0, fs: float = 100.0, seed: int = 1):
    """The simulator's full car (linear springs and dampers, no anti-roll bar) over two
    independent random tracks at 15 m/s: the estimators' inputs and output as the prefilter
    leaves them (gravity removed, the 5 Hz low-pass, decimated to ``fs``), no bus in between."""
    from scipy import signal

    from vehest_cli.dsp.filters import lowpass
    from vehest_cli.models.base_excitation import RideGeometry, unsprung_inputs
    from vehest_cli.sim.fullcar import simulate_ride
    from vehest_cli.sim.vehicle import G

    rng = np.random.default_rng(seed)
    dx, speed = 0.01, 15.0
    x = np.arange(int((speed * seconds + 10) / dx)) * dx
    b, a = signal.butter(1, [0.05, 20], "band", fs=1 / dx)
    tracks = [signal.lfilter(b, a, np.cumsum(rng.standard_normal(x.size)) * 4e-4) for _ in range(2)]
    xs = speed * np.arange(int(seconds * fs_phys)) / fs_phys
    road = np.column_stack([np.interp(xs + v.wheelbase_m, x, tracks[0]), np.interp(xs + v.wheelbase_m, x, tracks[1]),
                            np.interp(xs, x, tracks[0]), np.interp(xs, x, tracks[1])])
    ride = simulate_ride(v, road, np.gradient(road, 1 / fs_phys, axis=0), fs_phys)
    step = int(fs_phys / fs)
    aw = [lowpass(ride.accel_wheel[:, i] - G, fs_phys, 5.0)[::step] for i in range(4)]
    y = lowpass(ride.accel_body - G, fs_phys, 5.0)[::step]
    geo = RideGeometry(v.spring_front_npm, v.spring_rear_npm, v.cg_to_front_m, v.wheelbase_m, v.pitch_gyration_m)
    return np.arange(y.size) / fs, np.column_stack(unsprung_inputs(geo, *aw)), y, geo


def test_the_pitch_models_weigh_right_when_told_how_the_dampers_split():
    """Pence et al.'s 4th-order model splits the damping between the axles like the springs; a
    car whose dampers split otherwise (here 0.544 of it at the front against the springs' 0.569,
    the simulator's Altima) is weighed low by exact ML with that split, and close to the
    simulator's truth with the dampers' own (``vehicle.damping_front_share``)."""
    from dataclasses import replace

    from vehest_cli.estimators.exact_ml import ExactMlEstimator
    from vehest_cli.models.base_excitation import Prior
    from vehest_cli.sim.vehicle import preset

    v = preset("altima", spring_progression=0.0, damper_front_comp=3100.0, damper_front_reb=3100.0,
               damper_rear_comp=2600.0, damper_rear_reb=2600.0, damper_knee_mps=100.0, damper_high_ratio=1.0,
               arb_front_npm=0.0, arb_rear_npm=0.0)
    t, u, y, geo = _linear_car_signals(v)
    share = 3100.0 / (3100.0 + 2600.0)
    assert abs(share - geo.front_damping_share) > 0.02  # the springs say otherwise
    err = {}
    for name, g in (("springs", geo), ("dampers", replace(geo, damping_front_share=share))):
        res = ExactMlEstimator(g, Prior(1400.0, 700.0, 6000.0, 5500.0), order=4).run(t, u, y, 100.0)
        err[name] = res.trace_value[-1] / v.sprung_mass_kg - 1
    assert err["springs"] < -0.02  # the springs' split reads low
    assert abs(err["dampers"]) < 0.01 and abs(err["dampers"]) < abs(err["springs"]) - 0.015
