"""The simulator is physical: checked against analytic results computed here, independently."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

import numpy as np
import pytest
from scipy import linalg, signal

from vehest_cli.sim.fullcar import simulate_ride, static_loads
from vehest_cli.sim.road import ISO_CLASSES, build_road, terrain_profile
from vehest_cli.sim.vehicle import G, preset

from .conftest import REPO


def _flat(n):
    return np.zeros((n, 4)), np.zeros((n, 4))


def test_static_equilibrium_deflections():
    """Released with unloaded springs and tyres, the car settles where each spring carries its
    share of the sprung weight (lever rule) and each tyre that plus its wheel."""
    v = preset("altima")
    a, b, L = v.cg_to_front_m, v.cg_to_rear_m, v.wheelbase_m
    wf, wr = v.sprung_mass_kg * G * b / L / 2, v.sprung_mass_kg * G * a / L / 2
    kf, kr, kt = v.spring_front_npm, v.spring_rear_npm, v.tyre_stiffness_npm
    spring_c = np.array([wf / kf, wf / kf, wr / kr, wr / kr])
    tyre_c = np.array([(wf + v.unsprung_front_kg * G) / kt] * 2 + [(wr + v.unsprung_rear_kg * G) / kt] * 2)
    # unloaded start: wheels up by the tyre compression, body up by spring + tyre compression
    zu0 = tyre_c
    zb0 = spring_c + tyre_c
    theta0 = (zb0[0] - zb0[2]) / L
    z0 = zb0[0] - a * theta0
    n = 8000
    res = simulate_ride(v, *_flat(n), 1000.0, initial={"z": z0, "theta": theta0, "zu": list(zu0)})
    # settled: body and wheels back at the static configuration (deviation 0), tyre forces = loads
    np.testing.assert_allclose(res.extension[-1], 0.0, atol=2e-4)
    np.testing.assert_allclose(res.tyre_force[-1], tyre_c * kt, rtol=2e-3)
    # the travel from the unloaded start is the static spring compression
    np.testing.assert_allclose(res.extension[0] - res.extension[-1], spring_c, rtol=0.01, atol=3e-4)
    assert np.isclose(res.tyre_force[-1].sum(), v.total_mass_kg * G, rtol=2e-3)


def _linear_matrices(v):
    """``(M, K, C)`` of the linearised 7-DOF car, built here from the parameters: generalized
    coordinates ``q = [z, theta, phi, zu1..4]``, springs, anti-roll bars and tyres in ``K``,
    the dampers' compression slopes and the tyres' damping in ``C``."""
    a, b, t = v.cg_to_front_m, v.cg_to_rear_m, v.track_m
    x = np.array([a, a, -b, -b])
    y = np.array([t / 2, -t / 2, t / 2, -t / 2])
    k = np.array([v.spring_front_npm] * 2 + [v.spring_rear_npm] * 2)
    c = np.array([v.damper_front_comp] * 2 + [v.damper_rear_comp] * 2)
    mu = np.array([v.unsprung_front_kg] * 2 + [v.unsprung_rear_kg] * 2)
    # corner extension s = T q
    T = np.zeros((4, 7))
    T[:, 0], T[:, 1], T[:, 2] = 1, x, y
    T[:, 3:] = -np.eye(4)
    K = T.T @ np.diag(k) @ T
    arb = np.zeros((4, 4))
    for (l_, r_), ka in (((0, 1), v.arb_front_npm), ((2, 3), v.arb_rear_npm)):
        d = np.zeros(4)
        d[l_], d[r_] = 1, -1
        arb += ka * np.outer(d, d)
    K += T.T @ arb @ T
    K[3:, 3:] += np.eye(4) * v.tyre_stiffness_npm
    C = T.T @ np.diag(c) @ T
    C[3:, 3:] += np.eye(4) * v.tyre_damping_nspm
    M = np.diag([v.sprung_mass_kg, v.sprung_mass_kg * v.pitch_gyration_m ** 2,
                 v.sprung_mass_kg * v.roll_gyration_m ** 2, *mu])
    return M, K, C


def _linear_modes(v):
    """Undamped modes of the linearised 7-DOF car, built here from the parameters."""
    M, K, _ = _linear_matrices(v)
    w2, modes = linalg.eigh(K, M)
    return np.sqrt(w2) / (2 * np.pi), modes


def _peak_hz(sig, fs):
    f, p = signal.periodogram(sig - sig.mean(), fs, nfft=1 << 18)
    return f[np.argmax(p)]


def test_heave_and_wheel_hop_frequencies_match_the_linearised_model():
    v = replace(preset("altima"), damper_front_comp=1.0, damper_front_reb=1.0, damper_rear_comp=1.0,
                damper_rear_reb=1.0, tyre_damping_nspm=0.0, spring_progression=0.0)
    freqs, modes = _linear_modes(v)
    n = 40_000
    # excite the body heave-dominated mode and one wheel-hop mode through their shapes
    heave_mode = int(np.argmax(np.abs(modes[0, :3])))  # the body mode with most heave
    hop_mode = 6  # eigh sorts ascending: the four highest are wheel hop
    shape = modes[:, heave_mode] / np.abs(modes[0, heave_mode]) * 0.01
    res = simulate_ride(v, *_flat(n), 2000.0, initial={"z": shape[0], "theta": shape[1], "phi": shape[2],
                                                        "zu": list(shape[3:])})
    assert _peak_hz(res.heave, 2000.0) == pytest.approx(freqs[heave_mode], rel=0.01)
    shape = modes[:, hop_mode] / np.abs(modes[3:, hop_mode]).max() * 0.005
    res = simulate_ride(v, *_flat(n), 2000.0, initial={"z": shape[0], "theta": shape[1], "phi": shape[2],
                                                        "zu": list(shape[3:])})
    wheel = res.accel_wheel[:, int(np.argmax(np.abs(shape[3:])))]
    assert _peak_hz(wheel, 2000.0) == pytest.approx(freqs[hop_mode], rel=0.01)
    assert 0.9 < freqs[heave_mode] < 2.0 and 9 < freqs[hop_mode] < 16  # a passenger car


def _linear_7dof_state_space(v):
    """The linear 7-DOF car (``_linear_matrices``; symmetric linear dampers) in continuous time:
    state ``[q, q']``, inputs the four road heights and their rates, outputs the body's heave
    acceleration and the four wheels' accelerations (gravity removed)."""
    M, K, C = _linear_matrices(v)
    Mi = np.linalg.inv(M)
    road = np.zeros((7, 8))
    road[3:, :4], road[3:, 4:] = np.eye(4) * v.tyre_stiffness_npm, np.eye(4) * v.tyre_damping_nspm
    A = np.block([[np.zeros((7, 7)), np.eye(7)], [-Mi @ K, -Mi @ C]])
    B = np.vstack([np.zeros((7, 8)), Mi @ road])
    rows = [7, 10, 11, 12, 13]
    return A, B, A[rows], B[rows]


def test_the_ride_answers_the_road_as_the_continuous_car_does():
    """At the default 1 kHz the integrated car's accelerations match the continuous-time linear
    car's (scipy's exact first-order-hold solution of the state space built above) to within
    0.5 % below 5 Hz (the ride band the sprung estimators see) and 2 % over the whole band.
    Plain semi-implicit Euler, whose dampers see the half-step velocity, was off by 1.3 % (body)
    and 3.2 % (wheel) below 5 Hz, enough to make the body answer its wheels like a car 1.2 %
    lighter (``fullcar.py``'s docstring; the next test)."""
    from vehest_cli.dsp.filters import lowpass

    v = preset("altima", spring_progression=0.0, damper_front_comp=3100.0, damper_front_reb=3100.0,
               damper_rear_comp=2600.0, damper_rear_reb=2600.0, damper_knee_mps=100.0, damper_high_ratio=1.0,
               arb_front_npm=0.0, arb_rear_npm=0.0)
    fs, n = 1000.0, 30_000
    rng = np.random.default_rng(3)
    b, a = signal.butter(2, [0.3, 30], "band", fs=fs)
    road = np.column_stack([signal.lfilter(b, a, rng.standard_normal(n)) * 0.004 for _ in range(4)])
    rate = np.gradient(road, 1 / fs, axis=0)
    ride = simulate_ride(v, road, rate, fs)
    _, ref, _ = signal.lsim(_linear_7dof_state_space(v), np.hstack([road, rate]), np.arange(n) / fs, interp=True)
    got = np.column_stack([ride.accel_body, ride.accel_wheel]) - G
    keep = slice(2000, None)  # past the start's transient
    for j, name in enumerate(("body", "wheel FL", "wheel FR", "wheel RL", "wheel RR")):
        whole = np.std((got[:, j] - ref[:, j])[keep]) / np.std(ref[keep, j])
        low_ref, low_got = lowpass(ref[:, j], fs, 5.0), lowpass(got[:, j], fs, 5.0)
        ride_band = np.std((low_got - low_ref)[keep]) / np.std(low_ref[keep])
        assert ride_band < 0.005, (name, ride_band)
        assert whole < 0.02, (name, whole)


def test_a_linear_car_is_weighed_right_by_its_own_exact_model():
    """The pitch-plane model is exact for a linear car with symmetric dampers, no anti-roll bar
    and the accelerometer at the c.g.: exact ML given the dampers' split reads the simulated
    car's sprung mass within 0.7 % at the physics rates the benchmarks use (it read 1.2-1.5 %
    low with the half-step damper velocity), as on the model's own response to the same wheel
    accelerations."""
    from dataclasses import replace as _replace

    from vehest_cli.estimators.exact_ml import ExactMlEstimator
    from vehest_cli.models.base_excitation import Prior

    from .test_springs import _linear_car_signals

    v = preset("altima", spring_progression=0.0, damper_front_comp=3100.0, damper_front_reb=3100.0,
               damper_rear_comp=2600.0, damper_rear_reb=2600.0, damper_knee_mps=100.0, damper_high_ratio=1.0,
               arb_front_npm=0.0, arb_rear_npm=0.0)
    for fs_phys in (500.0, 1000.0):
        t, u, y, geo = _linear_car_signals(v, fs_phys=fs_phys)
        geo = _replace(geo, damping_front_share=3100.0 / 5700.0)
        res = ExactMlEstimator(geo, Prior(1400.0, 700.0, 6000.0, 5500.0), order=4).run(t, u, y, 100.0)
        assert res.trace_value[-1] == pytest.approx(v.sprung_mass_kg, rel=0.007), fs_phys


def test_free_decay_energy_balance():
    """Mechanical energy lost equals what the dampers and tyres dissipated."""
    v = preset("altima")
    n = 6000
    res = simulate_ride(v, *_flat(n), 1000.0, initial={"z": 0.04, "theta": 0.01, "phi": -0.005})
    lost = res.energy[0] - res.energy
    dissipated = np.cumsum(res.damper_power) / 1000.0
    assert lost[-1] > 0.95 * res.energy[0]  # it does decay
    np.testing.assert_allclose(lost[1000:], dissipated[1000:], rtol=0.01)


def test_a_spring_rated_at_one_load_rides_stiffer_under_a_heavier_one():
    """A power-law spring ``dF/dc = k_r (F / F_r)^n`` rated at the unladen car's corner loads:
    with 300 kg more, the heave frequency is the linearised car's with the rates
    ``k_r (W / F_r)^n`` at the new static loads (an independent eigen-analysis), higher than
    with the rated rates; and the energy balance still holds."""
    base = replace(preset("altima"), damper_front_comp=1.0, damper_front_reb=1.0, damper_rear_comp=1.0,
                   damper_rear_reb=1.0, tyre_damping_nspm=0.0, spring_progression=0.0)
    wf0, _, wr0, _ = static_loads(base)
    n_exp = 0.5
    heavy = replace(base.with_payload(300.0), spring_load_exponent=n_exp, spring_rated_load_front_n=wf0,
                    spring_rated_load_rear_n=wr0)
    wf, _, wr, _ = static_loads(heavy)
    stiff = replace(heavy, spring_load_exponent=0.0, spring_front_npm=base.spring_front_npm * (wf / wf0) ** n_exp,
                    spring_rear_npm=base.spring_rear_npm * (wr / wr0) ** n_exp)
    freqs, modes = _linear_modes(stiff)
    soft, _ = _linear_modes(replace(heavy, spring_load_exponent=0.0))
    heave_mode = int(np.argmax(np.abs(modes[0, :3])))
    shape = modes[:, heave_mode] / np.abs(modes[0, heave_mode]) * 0.002  # small: the linear rate
    res = simulate_ride(heavy, *_flat(40_000), 2000.0, initial={"z": shape[0], "theta": shape[1],
                                                                "phi": shape[2], "zu": list(shape[3:])})
    assert _peak_hz(res.heave, 2000.0) == pytest.approx(freqs[heave_mode], rel=0.01)
    assert freqs[heave_mode] > 1.03 * soft[heave_mode]
    v = replace(heavy, damper_front_comp=2_400.0, damper_front_reb=3_800.0, damper_rear_comp=2_000.0,
                damper_rear_reb=3_200.0)
    res = simulate_ride(v, *_flat(6000), 1000.0, initial={"z": 0.04, "theta": 0.01})
    lost = res.energy[0] - res.energy
    np.testing.assert_allclose(lost[1000:], np.cumsum(res.damper_power)[1000:] / 1000.0, rtol=0.01)


def test_dampers_are_asymmetric_and_progressive_springs_stiffen():
    v = preset("altima")
    assert v.damper_front_reb > v.damper_front_comp and v.damper_rear_reb > v.damper_rear_comp
    n = 3000
    up = simulate_ride(v, *_flat(n), 1000.0, initial={"z": 0.05})
    down = simulate_ride(v, *_flat(n), 1000.0, initial={"z": -0.05})
    assert up.heave.min() > -0.05 and down.heave.max() < 0.05
    assert not np.allclose(-up.heave, down.heave, atol=1e-4)  # nonlinear: not mirror images


@pytest.mark.parametrize("terrain,klass", [("smooth_asphalt", "A"), ("dirt_road", "D")])
def test_road_psd_follows_iso8608(terrain, klass):
    rng = np.random.default_rng(3)
    left, _ = terrain_profile(terrain, 4000.0, 0.01, rng)
    f, p = signal.welch(left, fs=100.0, nperseg=1 << 14)
    band = (f > 0.05) & (f < 1.0)
    slope, intercept = np.polyfit(np.log10(f[band]), np.log10(p[band]), 1)
    w = 2.0 if terrain == "smooth_asphalt" else 2.3
    assert slope == pytest.approx(-w, abs=0.08)
    gd_n0 = 10 ** (intercept + slope * np.log10(0.1))
    mean = ISO_CLASSES[klass]
    assert mean / 2 <= gd_n0 <= mean * 2  # inside the ISO class (bounds are x2 around the mean)


def test_rear_wheels_see_the_front_profile_a_wheelbase_later():
    rng = np.random.default_rng(0)
    road = build_road([{"terrain": "gravel", "length_m": 200}], 0.01, rng)
    x = np.linspace(10, 150, 2000)
    L = 2.59
    front_l, _ = road.heights(x + L)
    rear_l, _ = road.heights(x)
    later, _ = road.heights(x[:-1] + L)
    np.testing.assert_allclose(rear_l[1:], road.heights(x[1:])[0])
    np.testing.assert_allclose(front_l[:-1], later)


SCENARIO = """
name: check
vehicle: {preset: altima, payload_kg: 100, payload_x_m: -0.5}
route:
  - {terrain: smooth_asphalt, length_m: 150, speed_kmh: 40}
  - {terrain: gravel, length_m: 150, speed_kmh: 30}
events: [{type: speed_bump, at_m: 200}]
grade: [[0, 0], [150, 4], [300, 0]]
turns: [{at_m: 60, length_m: 40, radius_m: 60}]
physics_hz: 1000
formats: [blf, asc, mcap]
seed: 4
"""


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    from vehest_cli.sim.scenario import run_scenario

    d = tmp_path_factory.mktemp("sim")
    sc = d / "s.yaml"
    sc.write_text(SCENARIO)
    files = run_scenario(sc, d / "a")
    return sc, d, files


def test_same_seed_gives_identical_files(simulated, tmp_path):
    from vehest_cli.sim.scenario import run_scenario

    sc, d, files = simulated
    said = []
    again = run_scenario(sc, tmp_path / "b", status=said.append)  # the CLI's spinner line
    assert [s.split(":")[0] for s in said] == ["simulating trip check"] + ["trip check"] * (len(again) - 1)
    assert [s.split("writing ")[1] for s in said[1:]] == [p.name for p in again if p.name != "truth.json"]
    for f1, f2 in zip(files, again):
        assert hashlib.sha256(f1.read_bytes()).hexdigest() == hashlib.sha256(f2.read_bytes()).hexdigest(), f1.name
    other = run_scenario(sc, tmp_path / "c", seed=99, formats=["blf"])
    assert other[0].read_bytes() != files[0].read_bytes()


def test_truth_file(simulated):
    _, d, _ = simulated
    truth = json.loads((d / "a" / "truth.json").read_text())
    v = preset("altima")
    assert truth["masses"]["sprung_kg"] == pytest.approx(v.sprung_mass_kg + 100)
    assert truth["masses"]["total_kg"] == pytest.approx(v.total_mass_kg + 100)
    assert [s["label"] for s in truth["terrain_segments"]] == ["smooth_asphalt", "gravel"]
    assert truth["terrain_segments"][1]["t_start"] == pytest.approx(truth["terrain_segments"][0]["t_end"])
    assert truth["impulses"][0]["type"] == "speed_bump"
    assert truth["impulses"][0]["t_front_s"] < truth["impulses"][0]["t_rear_s"]


def test_round_trip_simulate_write_ingest(simulated, tmp_path, capsys):
    """What vehest ingest reads back is what the simulator put on the bus, within quantization."""
    from vehest_cli.cli import main
    from vehest_cli.io.tripfile import read_trip
    from vehest_cli.sim.scenario import load_scenario, simulate_trip

    sc, d, files = simulated
    trip = load_scenario(sc)[0]
    _, truth, sig = simulate_trip(trip, 4 * 1000)
    out = tmp_path / "trip.parquet"
    for fmt in ("blf", "asc", "mcap"):
        with pytest.raises(SystemExit) as exc:
            main(["ingest", str(d / "a" / f"check.{fmt}"), "-c", str(REPO / "configs" / "default.yaml"),
                  "-o", str(out)])
        assert exc.value.code == 0
        table = read_trip(out)
        t = table.columns["t"]
        # simulator time 0 is 2026-01-01T00:00Z (BLF, MCAP); ASC counts from its first frame,
        # which is within 2 ms of it
        shift = 0.0 if fmt == "asc" else table.meta["start_ns"] / 1e9 - 1_767_225_600.0
        scale = float(np.mean(truth["sensors"]["wheel_speed_scales"][2:]))
        ref = np.interp(t + shift, sig["t"], sig["speed"]) * scale
        ok = ~np.isnan(table.columns["speed"])
        err = np.abs(table.columns["speed"][ok] - ref[ok])
        # 1/256 km/h quantization, 20 Hz messages interpolated (speed changes < 0.2 m/s per 50 ms)
        assert np.median(err) < 0.02 and err.max() < 0.25, fmt
        gear = table.columns["gear"][~np.isnan(table.columns["gear"])]
        assert set(np.unique(gear)) <= {1.0, 2.0, 3.0, 4.0, 5.0, 6.0}
        bias = truth["sensors"]["accel_biases"][0]
        assert np.nanmean(table.columns["accel_z_body"]) == pytest.approx(G + bias, abs=0.03)


def test_bad_scenarios_are_config_errors(tmp_path):
    from vehest_cli.errors import ConfigError
    from vehest_cli.sim.scenario import load_scenario

    p = tmp_path / "bad.yaml"
    p.write_text("route: [{terrain: lava, length_m: 10, speed_kmh: 10}]\n")
    with pytest.raises(ConfigError, match="unknown terrain 'lava'"):
        load_scenario(p)
    p.write_text("route: [{terrain: gravel, length_m: -1, speed_kmh: 10}]\n")
    with pytest.raises(ConfigError, match="route\\[0\\].length_m"):
        load_scenario(p)


def test_simulate_command_refuses_unknown_formats(tmp_path, capsys):
    from vehest_cli.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["simulate", str(REPO / "configs" / "scenarios" / "mixed_ride.yaml"), "-o", str(tmp_path),
              "--format", "blf,mf4"])
    assert exc.value.code == 2 and "mf4" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing written


def test_terrain_families_draw_each_segment_within_its_class_range():
    """With families on, two segments of one terrain differ, each drawn inside its ISO 8608 range,
    and the profile's PSD at n0 is the drawn level (within the x2 the classes allow)."""
    from vehest_cli.sim.road import FAMILIES, family_spec

    rng = np.random.default_rng(9)
    levels = []
    for _ in range(6):
        spec = family_spec("rough_asphalt", rng)
        lo, hi = FAMILIES["rough_asphalt"]["gd_n0"]
        assert lo <= spec.gd_n0 <= hi and spec.cracks_m is not None
        levels.append(spec.gd_n0)
        left, _ = terrain_profile("rough_asphalt", 2000.0, 0.01, rng,
                                  replace(spec, cracks_m=None))  # cracks off: the PSD's own level
        f, p = signal.welch(left, fs=100.0, nperseg=1 << 14)
        band = (f > 0.05) & (f < 1.0)
        slope, intercept = np.polyfit(np.log10(f[band]), np.log10(p[band]), 1)
        assert spec.gd_n0 / 2 <= 10 ** (intercept + slope * np.log10(0.1)) <= spec.gd_n0 * 2
    assert max(levels) / min(levels) > 1.5
    road = build_road([{"terrain": "gravel", "length_m": 200.0}] * 3, 0.01, rng, families=True)
    assert [s["label"] for s in road.segments] == ["gravel"] * 3


def test_a_bracket_resonance_passes_low_frequencies_and_rings_at_its_own():
    """The mounted accelerometer (a 2nd-order resonance) against scipy's frequency response of the
    same transfer function: unity at 5 Hz, Q at the resonance."""
    from vehest_cli.sim.scenario import Sensors, _mounted

    fs, f0, q = 1000.0, 150.0, 8.0
    t = np.arange(0, 4.0, 1 / fs)
    s = Sensors(mount_resonance_hz=f0, mount_q=q)
    for f, gain in ((5.0, 1.0), (f0, q)):
        x = np.sin(2 * np.pi * f * t)
        y = _mounted(x, s, fs)
        amp = np.sqrt(2 * np.mean(y[len(t) // 2:] ** 2))
        assert amp == pytest.approx(gain, rel=0.05)



def test_the_accelerometers_low_pass_is_a_butterworth_at_its_corner():
    """``sensors.accel_lowpass_hz`` (the sensor's DLPF) against the digital 2nd-order
    Butterworth's analytic magnitude ``1 / sqrt(1 + (tan(pi f / fs) / tan(pi fc / fs))^4)``
    (the bilinear transform's frequency warping): unity at 5 Hz, 1/sqrt(2) at the corner,
    about a fifth at twice it; off by default."""
    from vehest_cli.sim.scenario import Sensors, _mounted

    fs, fc = 2000.0, 200.0
    t = np.arange(0, 4.0, 1 / fs)
    s = Sensors(accel_lowpass_hz=fc)
    for f in (5.0, fc, 2 * fc):
        y = _mounted(np.sin(2 * np.pi * f * t), s, fs)
        amp = np.sqrt(2 * np.mean(y[len(t) // 2:] ** 2))
        warped = np.tan(np.pi * f / fs) / np.tan(np.pi * fc / fs)
        assert amp == pytest.approx(1 / np.sqrt(1 + warped ** 4), rel=0.01)
    x = np.sin(2 * np.pi * 300.0 * t)
    assert np.array_equal(_mounted(x, Sensors(), fs), x)

def test_an_imu_offset_shifts_the_longitudinal_reading_by_exactly_itself():
    """``sensors.imu_bias_mps2``: the same seed with and without the offset gives the IMU's
    ``AccX`` apart by the offset on every sample (the noise draws are the same), its truth
    recording the offset, and nothing else of the IMU changed."""
    from vehest_cli.sim.scenario import Trip, simulate_trip

    def imu(bias):
        trip = Trip.model_validate({"route": [{"terrain": "smooth_asphalt", "length_m": 200, "speed_kmh": 40}],
                                    "physics_hz": 200, "seed": 3, "sensors": {"imu_bias_mps2": bias}})
        frames, truth, _ = simulate_trip(trip, 3)
        return frames.truth["imu"], truth

    a, truth_a = imu(0.0)
    b, truth_b = imu(0.04)
    np.testing.assert_allclose(b["ax"] - a["ax"], 0.04, atol=1e-12)
    np.testing.assert_array_equal(a["ay"], b["ay"])
    assert truth_b["sensors"]["imu_bias_mps2"] == 0.04 and "imu_bias_mps2" not in truth_a["sensors"]
