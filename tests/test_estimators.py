"""Sprung-mass estimators: pieces against independent references, the whole on the simulator's
full car (a richer model than any estimator's: nonlinear dampers, progressive springs, ARB,
tyres, pitch and roll)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from vehest_cli.estimators.exact_ml import ExactMlEstimator
from vehest_cli.estimators.kalman import F_jacobian, H_jacobian, KalmanEstimator, fx, hx, step
from vehest_cli.estimators.pc_ml import PcMlEstimator, Prior, basis, galerkin, run_filter
from vehest_cli.estimators.regressors import RegressorEstimator, regressors, rls_recursive, rls_vectorized
from vehest_cli.models.base_excitation import RideGeometry, fourth_order, second_order
from vehest_cli.models.discretize import foh, zoh

GEO = RideGeometry(41_800.0, 31_700.0, 2.59 * 0.38, 2.59)
PRIOR = Prior(1400.0, 700.0, 6000.0, 5500.0)
FS = 100.0


def _direct(model, m, c, u):
    """The model at one parameter pair, by scipy's discrete simulation (independent of ours),
    the input linear between samples (first-order hold)."""
    A, B, C, D = model(GEO, m, c)
    sysd = signal.cont2discrete((A, B, C, D), 1 / FS, method="foh")
    _, y, _ = signal.dlsim(sysd, u)
    return y[:, 0]


@pytest.fixture(scope="module")
def excitation():
    rng = np.random.default_rng(0)
    n = 6000
    return signal.lfilter([1], [1, -0.9], rng.normal(0, 2, n))


@pytest.mark.parametrize("order", [2, 4])
def test_pc_output_at_a_fixed_parameter_converges_to_direct_simulation(excitation, order):
    model = second_order if order == 2 else fourth_order
    u = excitation[:, None] if order == 2 else np.column_stack([excitation, 0.2 * np.roll(excitation, 7)])
    xi = (0.3, -0.4)
    m, c = PRIOR.mass_mean + PRIOR.mass_spread * xi[0], PRIOR.damping_mean + PRIOR.damping_spread * xi[1]
    ref = _direct(model, m, c, u)
    errs = []
    for p in (1, 3, 11):
        Abar, Bbar, Cbar = galerkin(model, GEO, PRIOR, p)
        Ad, Bd, G1 = foh(Abar, Bbar, 1 / FS)
        y_pc = (run_filter(Ad, Bd, u, G1) @ Cbar.T) @ basis(np.array([xi[0]]), np.array([xi[1]]), p)[0]
        errs.append(np.sqrt(np.mean((y_pc - ref) ** 2)) / np.sqrt(np.mean(ref ** 2)))
    # wide prior (700-2100 kg) and 1/m in the dynamics: convergence is real but slow
    # (measured: 20 %, 12 %, 5 %, 4 % at p = 1, 3, 5, 11 for the 2nd order)
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.05


def test_pc_ml_and_exact_ml_recover_the_mass_of_their_own_model(excitation):
    y = _direct(second_order, 1296.0, 4000.0, excitation[:, None]) + np.random.default_rng(1).normal(0, 0.01, 6000)
    t = np.arange(6000) / FS
    pc = PcMlEstimator(GEO, PRIOR, p=7).run(t, excitation[:, None], y, FS)
    ex = ExactMlEstimator(GEO, PRIOR).run(t, excitation[:, None], y, FS)
    assert pc.value == pytest.approx(1296.0, rel=0.01)
    assert ex.value == pytest.approx(1296.0, rel=0.002)
    assert ex.final_extras["damping_nspm"] == pytest.approx(4000.0, rel=0.02)


def test_rls_vectorized_equals_recursive_and_batch_least_squares(excitation):
    y = _direct(second_order, 1296.0, 4000.0, excitation[:, None])
    phi, yy = regressors(y, excitation, GEO.K, FS, 9.0, 0.7)
    phi[1000:1100] = np.nan  # a gap
    for lam in (1.0, 0.999):
        vec, _, _ = rls_vectorized(phi, yy, lam, np.array([1400.0, 6000.0]), 1e6)
        rec = rls_recursive(phi, yy, lam, np.array([1400.0, 6000.0]), 1e6)
        np.testing.assert_allclose(vec[200:], rec[200:], rtol=1e-6)
    ok = ~np.isnan(phi).any(axis=1)
    batch, *_ = np.linalg.lstsq(phi[ok], yy[ok], rcond=None)
    vec, _, _ = rls_vectorized(phi, yy, 1.0, np.array([1400.0, 6000.0]), 1e12)
    np.testing.assert_allclose(vec[-1], batch, rtol=1e-5)
    # the model's own data: the regression holds (bilinear filters vs zero-order-hold data: ~1 %)
    assert batch[0] == pytest.approx(1296.0, rel=0.02)


def test_kalman_jacobians_match_finite_differences():
    x = np.array([0.01, -0.05, 60.0, 4.0])
    dt, h = 0.01, 1e-7
    u = (0.3, -0.2)
    Fn = np.column_stack([(fx(x + h * e, dt, u) - fx(x - h * e, dt, u)) / (2 * h) for e in np.eye(4)])
    Hn = np.column_stack([(hx(x + h * e) - hx(x - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(F_jacobian(x, dt, u), Fn, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(H_jacobian(x), Hn, rtol=1e-6, atol=1e-9)
    F, stepped = F_jacobian(x, dt, u, with_step=True)  # the EKF's predict: one pass for both
    np.testing.assert_allclose(stepped, fx(x, dt, u), rtol=1e-12, atol=1e-15)


def _frozen_filter_and_reference(kind: str, u, seed: int):
    """Our filter with the true parameters frozen, and filterpy's linear KalmanFilter for the
    same 2-state system (the reference), with the same Q, R, P; plus measurements.  The
    reference runs on scipy's first-order-hold discretisation in its shifted state
    ``xi_k = x_k - G1 u_k`` (``cont2discrete`` with the states as outputs gives ``G1 = Dd``)."""
    from filterpy.kalman import KalmanFilter

    m, c = 1296.0, 4000.0
    y = _direct(second_order, m, c, u[:, None]) + np.random.default_rng(seed).normal(0, 0.05, u.size)
    dt = 1 / FS
    p1, p2 = GEO.K / m, c / m
    f, _, _ = KalmanEstimator(GEO, kind, mass0_kg=m, damping0_nspm=c, q_param_rel_per_s=0.0, p_param_rel=1e-9, r_m2ps4=0.05)._filter(dt)
    A = np.array([[0.0, 1.0], [-p1, -p2]])
    Ad, Bd, _, G1, _ = signal.cont2discrete((A, np.array([[0.0], [-1.0]]), np.eye(2), np.zeros((2, 1))), dt,
                                            method="foh")
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.F, kf.B = Ad, Bd
    kf.H = np.array([[-p1, -p2]])
    kf.Q, kf.R, kf.P, kf.x = f.Q[:2, :2], f.R, f.P[:2, :2].copy(), np.zeros((2, 1))
    return f, kf, y, dt, G1


def _compare_with_linear_kf(kind: str, u, seed: int) -> None:
    """Run our filter and the reference side by side; the states agree at every step."""
    f, kf, y, dt, G1 = _frozen_filter_and_reference(kind, u, seed)
    kf.x = -G1 * u[0]  # both start from x_0 = 0
    for k in range(u.size):
        step(f, kind, dt, u[k - 1] if k else None, u[k], y[k])
        if k:
            kf.predict(u=np.array([[u[k - 1]]]))
        kf.update(np.array([[y[k] - float((kf.H @ G1)[0, 0]) * u[k]]]))
        assert f.x[:2] == pytest.approx(kf.x[:, 0] + G1[:, 0] * u[k], rel=1e-3, abs=1e-7)


def test_ekf_matches_filterpy_linear_kalman_filter_when_parameters_are_known(excitation):
    """With the parameters known and frozen the EKF is a linear Kalman filter: filterpy's own."""
    _compare_with_linear_kf("ekf", excitation[:600], 2)


# -- on the simulator's full car ---------------------------------------------------------------

RIDE = """
name: est
vehicle: {{preset: altima, sprung_mass_kg: {mass}}}
route:
  - {{terrain: rough_asphalt, length_m: 700, speed_kmh: 50}}
  - {{terrain: dirt_road, length_m: 600, speed_kmh: 40}}
physics_hz: 1000
seed: 5
"""


@pytest.fixture(scope="module")
def sim_trip(tmp_path_factory):
    """A 100 s full-car ride at 1296 kg, through the bus and the ingest like a real log."""
    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.sim.scenario import run_scenario

    from .conftest import DEFAULT_CONFIG

    d = tmp_path_factory.mktemp("est")
    (d / "s.yaml").write_text(RIDE.format(mass=1296.0))
    files = run_scenario(d / "s.yaml", d)
    trip = ingest_log(files[0], load_config(DEFAULT_CONFIG))
    return files[0], trip, json.loads(files[1].read_text())


def _inputs(trip):
    from vehest_cli.models.base_excitation import unsprung_inputs
    from vehest_cli.steps.prefilter import PrefilterOptions
    from vehest_cli.steps.sprung import condition

    t, acc = condition(trip.columns, 100.0, PrefilterOptions())
    zu, thu = unsprung_inputs(GEO, acc["accel_z_fl"], acc["accel_z_fr"], acc["accel_z_rl"], acc["accel_z_rr"])
    return t, zu, thu, acc["accel_z_body"]


def test_estimators_on_the_full_car(sim_trip):
    _, trip, truth = sim_trip
    m_true = truth["masses"]["sprung_kg"]
    t, zu, thu, y = _inputs(trip)
    pc = PcMlEstimator(GEO, PRIOR, p=5).run(t, zu[:, None], y, FS)
    ex = ExactMlEstimator(GEO, PRIOR).run(t, zu[:, None], y, FS)
    rls = RegressorEstimator(GEO, "rls").run(t, zu, y, FS)
    assert pc.value == pytest.approx(m_true, rel=0.05)
    assert ex.value == pytest.approx(m_true, rel=0.05)
    assert rls.value == pytest.approx(m_true, rel=0.2)
    assert pc.std is not None and pc.std > 0


def test_nan_gaps_are_skipped_not_propagated(sim_trip):
    _, trip, _ = sim_trip
    t, zu, _, y = _inputs(trip)
    full = PcMlEstimator(GEO, PRIOR, p=3).run(t, zu[:, None], y, FS).value
    y2 = y.copy()
    y2[3000:3300] = np.nan
    gapped = PcMlEstimator(GEO, PRIOR, p=3).run(t, zu[:, None], y2, FS)
    assert gapped.value is not None and np.isfinite(gapped.value)
    assert gapped.value == pytest.approx(full, rel=0.03)


def test_no_excitation_gives_no_number():
    t = np.arange(3000) / FS
    rng = np.random.default_rng(0)
    u = rng.normal(0, 1e-3, 3000)  # parked: sensor noise only
    y = rng.normal(0, 1e-3, 3000)
    for est in (PcMlEstimator(GEO, PRIOR), ExactMlEstimator(GEO, PRIOR, n_mass=11, n_damping=7)):
        res = est.run(t, u[:, None], y, FS)
        assert res.value is None and res.insufficient_excitation
        assert any("insufficient excitation" in n for n in res.notes)
    res = RegressorEstimator(GEO).run(t, u, y, FS)
    assert res.value is None


def test_estimate_command_writes_summary_and_traces(sim_trip, tmp_path, capsys):
    from vehest_cli.cli import main

    from .conftest import DEFAULT_CONFIG

    log, _, truth = sim_trip
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(log), "-c", str(DEFAULT_CONFIG), "-o", str(tmp_path), "--json"])
    assert exc.value.code == 0
    summ = json.loads(capsys.readouterr().out)
    assert summ["schema"] == "vehest.summary/1"
    assert set(summ["estimates"]) == {"pc_ml", "pc_ml_pitch", "rls", "ekf", "longitudinal"}
    for name, e in summ["estimates"].items():
        assert e["quantity"] == ("total_mass" if name == "longitudinal" else "sprung_mass")
    assert summ["estimates"]["pc_ml"]["value_kg"] == pytest.approx(truth["masses"]["sprung_kg"], rel=0.08)
    import pandas as pd

    traces = pd.read_csv(tmp_path / "traces.csv")
    assert list(traces.columns) == ["t", "estimator", "quantity", "value", "std", "damping"]
    assert set(traces["estimator"]) - {"longitudinal"} == {"pc_ml", "pc_ml_pitch", "rls", "ekf"}
    assert json.loads((tmp_path / "summary.json").read_text()) == summ


def test_missing_channel_and_bad_prior_messages(tmp_path, capsys, sim_trip):
    from vehest_cli.cli import main

    log, _, _ = sim_trip
    cfg = tmp_path / "c.yaml"
    cfg.write_text("vehicle: {preset: altima}\npipeline:\n  - {estimator: pc_ml, prior: {mass_mean: 500, "
                   "mass_spread: 600, damping_mean: 5000, damping_spread: 4000}}\n")
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(log), "-c", str(cfg), "-o", str(tmp_path)])
    assert exc.value.code == 2 and "lower bound" in capsys.readouterr().err


def test_ukf_matches_filterpy_linear_kalman_filter_when_parameters_are_known(excitation):
    """The UKF is exact on a linear system: with frozen parameters it is the linear KF."""
    _compare_with_linear_kf("ukf", excitation[:400], 3)


def test_trace_decimation_keeps_every_nth_row_and_the_last(sim_trip, tmp_path):
    import pandas as pd

    from vehest_cli.config import config_from_dict
    from vehest_cli.jobs.estimate import estimate_trip

    from .conftest import DEMO_DBC

    log, _, _ = sim_trip
    cfg = {"vehicle": {"preset": "altima"}, "pipeline": [{"estimator": "rls"}]}
    base = {"sources": {"dbc": [str(DEMO_DBC)]}, "channels": {
        c: {"signal": f"SUSP_ACCEL.AccZ_{s}"} for c, s in
        (("accel_z_body", "Body"), ("accel_z_fl", "FL"), ("accel_z_fr", "FR"), ("accel_z_rl", "RL"),
         ("accel_z_rr", "RR"))}}
    full, _ = estimate_trip(log, config_from_dict({**cfg, **base}), [], tmp_path / "a")
    dec, _ = estimate_trip(log, config_from_dict({**cfg, **base, "outputs": {"trace_decimation": 10}}), [],
                           tmp_path / "b")
    a = pd.read_csv(tmp_path / "a" / "traces.csv")
    b = pd.read_csv(tmp_path / "b" / "traces.csv")
    assert len(b) == len(a[::10]) + (0 if (len(a) - 1) % 10 == 0 else 1)
    assert b["value"].iloc[-1] == pytest.approx(a["value"].iloc[-1])
    assert full["estimates"]["rls"]["value_kg"] == pytest.approx(dec["estimates"]["rls"]["value_kg"])


def test_hard_braking_is_left_out_with_its_margin():
    from vehest_cli.steps.prefilter import PrefilterOptions as PrefilterStep
    from vehest_cli.steps.sprung import hard_longitudinal

    fs = 100.0
    t = np.arange(12000) / fs
    a = 0.3 * np.sin(2 * np.pi * 0.05 * t)  # gentle speed changes
    a[6000:6300] -= 4.0  # 3 s of hard braking
    speed = 15.0 + np.cumsum(a) / fs
    mask = hard_longitudinal({"speed": speed, "t": t}, fs, PrefilterStep(), t.size)
    assert mask[6050:6250].all()  # the braking
    assert mask[5900] and mask[6400]  # plus the margin (2 s, less the 1 Hz filter's spread)
    assert not mask[:5500].any() and not mask[7000:].any()
    assert hard_longitudinal({"t": t}, fs, PrefilterStep(), t.size) is None  # no speed: nothing left out
    assert hard_longitudinal({"speed": speed, "t": t}, fs, PrefilterStep(max_long_accel_mps2=None), t.size) is None


def test_default_config_on_a_trip_without_accelerometers_skips_optional_estimators(tmp_path, capsys):
    """The commute sample has no suspension accelerometers: the default pipeline's optional
    sprung-mass estimators are skipped with a warning, the longitudinal one runs, exit 0."""
    from vehest_cli.cli import main

    from .conftest import DEFAULT_CONFIG, REPO

    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(REPO / "sample_logs" / "commute" / "commute.blf"), "-c", str(DEFAULT_CONFIG),
              "-o", str(tmp_path), "--json"])
    assert exc.value.code == 0
    summ = json.loads(capsys.readouterr().out)
    assert list(summ["estimates"]) == ["longitudinal"]
    assert summ["estimates"]["longitudinal"]["quantity"] == "total_mass"
    assert summ["mass"]["method"].startswith("longitudinal")
    assert any("SUSP_ACCEL" in w for w in summ["warnings"])
    assert (tmp_path / "summary.json").exists() and (tmp_path / "traces.csv").exists()


def test_a_trip_no_estimator_can_use_still_gets_a_summary_saying_why(tmp_path, capsys):
    from vehest_cli.cli import main
    from vehest_cli.io.tripfile import TripTable, write_trip

    t = np.arange(3000) / 100.0
    write_trip(TripTable({"t": t, "speed": np.full(t.size, 10.0)}, {"rate_hz": 100.0}), tmp_path / "bare.parquet")
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(tmp_path / "bare.parquet"), "-o", str(tmp_path / "out"), "--json"])
    assert exc.value.code == 0
    summ = json.loads(capsys.readouterr().out)
    assert summ["estimates"] == {} and summ["mass"]["total_kg"] is None
    assert any("no estimator could run" in w for w in summ["warnings"])


def test_discretisations_match_scipy():
    A, B, C, D = fourth_order(GEO, 1296.0, 4000.0)
    for method, ours in (("zoh", zoh(A, B, 0.01)), ("foh", foh(A, B, 0.01))):
        Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), 0.01, method=method)
        np.testing.assert_allclose(ours[0], Ad, atol=1e-12)
        np.testing.assert_allclose(ours[1], Bd, atol=1e-12)
        if method == "foh":
            np.testing.assert_allclose(C @ ours[2], Dd, atol=1e-12)


@pytest.mark.parametrize("order", [2, 4])
def test_exact_ml_unbiased_on_a_continuous_simulation_sampled_at_100_hz(order):
    """Data from the continuous model (1 kHz, scipy lsim) low-passed and decimated to 100 Hz as
    the pipeline does: zero-order hold ended 1.7 % low here; first-order hold must not."""
    from vehest_cli.dsp.filters import decimate, lowpass

    fs, n, m, c = 1000.0, 60_000, 1296.0, 5000.0
    rng = np.random.default_rng(3)
    sos = signal.butter(4, [0.5, 15], "band", fs=fs, output="sos")
    u = np.column_stack([signal.sosfiltfilt(sos, rng.standard_normal(n)) * 3,
                         signal.sosfiltfilt(sos, rng.standard_normal(n))])[:, :order // 2]
    A, B, C, D = (second_order if order == 2 else fourth_order)(GEO, m, c)
    t = np.arange(n) / fs
    _, y, _ = signal.lsim(signal.StateSpace(A, B, C, D), u, t)

    def down(x):
        return decimate(lowpass(x, fs, 5.0, 0.7, False), 10)

    ud = np.column_stack([down(col) for col in u.T])
    r = ExactMlEstimator(GEO, Prior(1400.0, 700.0, 8000.0, 7500.0), order=order).run(down(t), ud, down(y), 100.0)
    assert r.value == pytest.approx(m, rel=0.005)


def test_pc_basis_matches_numpy_legendre():
    from numpy.polynomial import legendre

    from vehest_cli.estimators.pc_ml import multi_indices

    x1, x2 = np.linspace(-1, 1, 9), np.linspace(-0.9, 0.7, 9)
    for p in (1, 4, 9):
        ref = np.stack([legendre.legval(x1, np.eye(p + 1)[i]) * legendre.legval(x2, np.eye(p + 1)[k])
                        for i, k in multi_indices(p)], axis=1)
        np.testing.assert_allclose(basis(x1, x2, p), ref, atol=1e-13)


def test_pc_auto_order_keeps_the_answer_the_exact_likelihood_prefers(excitation):
    """``p: auto`` scores each order's answer by the exact model's cost and keeps the best: on
    data from the 2-state model itself, the kept order's cost is the lowest of the orders tried,
    its answer is the truth's, and the exact cost at the truth is lower than at a mass 5 % off
    (the cost is the likelihood the exact ML minimises, computed independently by its grid)."""
    from vehest_cli.steps.pc_ml import PcMlOptions, PcMlStep, exact_cost
    from vehest_cli.steps.sprung import SprungInputs

    n = 6000
    y = _direct(second_order, 1296.0, 4000.0, excitation[:, None]) + np.random.default_rng(1).normal(0, 0.01, n)
    t = np.arange(n) / FS
    x = SprungInputs(t, excitation, np.zeros(n), y, FS, None, GEO, PRIOR, None)
    res = PcMlStep().estimate(x, PRIOR, PcMlOptions(p="auto"))
    search = res.details["pc_order_search"]
    costs = dict(zip(search["orders"], search["exact_cost_rel"]))
    assert costs[search["kept"]] == min(costs.values())
    assert res.value == pytest.approx(1296.0, rel=0.01)
    assert search["stopped"]
    assert exact_cost(x, PRIOR, 2, 1296.0, 4000.0) < exact_cost(x, PRIOR, 2, 1296.0 * 1.05, 4000.0)
    ex = ExactMlEstimator(GEO, PRIOR, n_mass=3, n_damping=1)
    J, _, _, _, _ = ex._costs(np.array([1200.0, 1296.0, 1400.0]), np.array([4000.0]), t, excitation[:, None], y, FS,
                              report=False)
    assert exact_cost(x, PRIOR, 2, 1296.0, 4000.0) == pytest.approx(J[1], rel=1e-9)


@pytest.mark.parametrize("order", [2, 4])
def test_exact_cost_at_one_point_equals_the_grid_recursion_across_gaps_and_exclusions(excitation, order):
    """``cost_at`` (transfer functions through lfilter, run by run) against ``_costs`` (the
    grid's state recursion, sample by sample): NaN gaps restart the state, excluded samples
    propagate uncounted, each run's settling time is left out."""
    n = excitation.size
    u = excitation[:, None] if order == 2 else np.column_stack([excitation, 0.3 * np.roll(excitation, 11)])
    model = second_order if order == 2 else fourth_order
    y = _direct(model, 1250.0, 4500.0, u) + np.random.default_rng(2).normal(0, 0.02, n)
    y[1500:1530] = np.nan
    u = u.copy()
    u[4000:4003, -1] = np.nan
    exclude = np.zeros(n, bool)
    exclude[2500:2900] = True
    t = np.arange(n) / FS
    ex = ExactMlEstimator(GEO, PRIOR, order=order)
    J, _, _, _, _ = ex._costs(np.array([1180.0, 1320.0]), np.array([3900.0]), t, u, y, FS, report=False,
                              exclude=exclude)
    for k, m in enumerate((1180.0, 1320.0)):
        assert ex.cost_at(m, 3900.0, t, u, y, FS, exclude=exclude) == pytest.approx(J[k], rel=1e-8)


def test_pc_auto_order_never_reports_an_order_that_fits_worse(monkeypatch):
    """The sequence the independent check saw (p=3: 1040, 5: 1110, 7: 1132, 9: 1094 kg, still
    moving): when p=9's answer fits worse than p=7's, p=7 is kept and the search says why."""
    from vehest_cli.estimators.base import EstimateResult
    from vehest_cli.steps import pc_ml as step

    values = {3: 1040.0, 5: 1110.0, 7: 1132.0, 9: 1094.0}
    costs = {1040.0: 1.30, 1110.0: 1.10, 1132.0: 1.00, 1094.0: 1.05}

    def run(p):
        return EstimateResult(name="pc_ml", quantity="sprung_mass", value=values[p], std=10.0,
                              trace_t=np.zeros(1), trace_value=np.zeros(1), trace_std=np.zeros(1))

    monkeypatch.setattr(step, "exact_cost", lambda x, prior, order, m, c: costs[m])
    res = step.auto_order(None, PRIOR, step.PcMlOptions(p="auto"), run)
    assert res.value == 1132.0
    assert res.details["pc_order_search"]["kept"] == 7
    assert "stopped improving at p=9" in res.details["pc_order_search"]["stopped"]


@pytest.mark.parametrize("kind", ["rls", "rtls"])
def test_the_regressors_jackknife_std_matches_the_spread_of_repeated_trials(kind):
    """Regressors and noise both coloured (AR(1), 0.98 per sample, like filtered 100 Hz data): the
    block jackknife's std is within 35 % of the Monte Carlo spread of the estimates over 150
    independent trials, where the white-noise covariance is several times too small."""
    from scipy.signal import lfilter

    from vehest_cli.estimators.regressors import jackknife_sd

    rng = np.random.default_rng(3)
    n, theta = 4000, np.array([1300.0, 5000.0])
    est, jk, white = [], [], []
    for _ in range(150):
        phi = lfilter([1], [1, -0.98], rng.normal(size=(n, 2)), axis=0) * np.array([1.0, 0.2])
        e = lfilter([1], [1, -0.98], rng.normal(size=n)) * 20.0
        y = phi @ theta + e
        if kind == "rls":
            th = np.linalg.lstsq(phi, y, rcond=None)[0]
            R = phi.T @ phi
            white.append(np.sqrt(np.mean((y - phi @ th) ** 2) * np.linalg.inv(R)[0, 0]))
            jk.append(jackknife_sd(phi, y, "rls"))
        else:
            z = np.column_stack([phi, y])
            scale = np.sqrt(np.mean(z[:1000] ** 2, axis=0))
            _, vec = np.linalg.eigh((z / scale).T @ (z / scale))
            v = vec[:, 0] / scale
            th = -v[:2] / v[2]
            jk.append(jackknife_sd(phi, y, "rtls", scale))
        est.append(th[0])
    spread = np.std(est, ddof=1)
    assert np.median(jk) == pytest.approx(spread, rel=0.35)
    if kind == "rls":
        assert np.median(white) < 0.5 * spread


def test_a_trace_that_still_creeps_is_not_converged():
    """1 % a minute over a 10-minute trip moves under 2 % in any 30 s, but 2.5 % over the last
    quarter: not converged; the same trace flat at the end is."""
    from vehest_cli.estimators.base import converged_flag

    t = np.arange(0.0, 600.0, 1.0)
    creeping = 1300.0 * (1 + 0.01 * t / 60.0)
    assert np.ptp(creeping[-30:]) < 0.02 * creeping[-1]
    assert not converged_flag(t, creeping)
    settled = np.where(t < 300, 1300.0 * (1 + 0.01 * t / 60.0), 1300.0 * 1.05)
    assert converged_flag(t, settled)


def test_pc_ml_jackknife_std_matches_the_spread_of_repeated_trials():
    """The 2-state model's own output plus coloured noise (AR(1) 0.95 per sample: filtered 100 Hz
    data): over 30 independent trials, the median jackknife std of PC-ML is within 40 % of the
    spread of its estimates, where the white-noise curvature is several times too small."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(11)
    n = 3000
    t = np.arange(n) / FS
    est, jk = [], []
    for _ in range(30):
        u = lfilter([1], [1, -0.9], rng.normal(0, 2, n))
        y = _direct(second_order, 1296.0, 4000.0, u[:, None]) + lfilter([1], [1, -0.95], rng.normal(0, 0.05, n))
        res = PcMlEstimator(GEO, PRIOR, p=5).run(t, u[:, None], y, FS)
        est.append(res.value)
        jk.append(res.std)
        curvature = res.trace_std[-2]  # the trace before the final jackknife replaces it
    spread = np.std(est, ddof=1)
    assert np.median(jk) == pytest.approx(spread, rel=0.4)
    assert curvature < 0.5 * spread


def test_the_zoom_keeps_a_narrowed_answer_only_when_it_fits_better(monkeypatch):
    """``zoom``: the order search again on ``m +- 20 %`` (inside the configured mass range), re-centred
    on each better answer, kept only where the exact cost is lower; never a worse fit."""
    from vehest_cli.estimators.base import EstimateResult
    from vehest_cli.steps import pc_ml as step

    def result(m):
        r = EstimateResult(name="pc_ml", quantity="sprung_mass", value=m, std=10.0,
                           trace_t=np.zeros(1), trace_value=np.zeros(1), trace_std=np.zeros(1))
        r.final_extras["damping_nspm"] = 4000.0
        return r

    priors = []
    answers = {}  # the narrowed search's answer, by the narrowed prior's centre

    def fake_auto(x, prior, st, run):
        priors.append(prior)
        return result(answers[round(prior.mass_mean)])

    truth = 1400.0
    monkeypatch.setattr(step, "auto_order", fake_auto)
    monkeypatch.setattr(step, "exact_cost", lambda x, prior, order, m, c: (m - truth) ** 2 + 1.0)
    opts = step.PcMlOptions(p="auto")
    # the first answer 1200 kg; narrowed around it the search says 1350, around that 1398
    answers.update({1200: 1350.0, 1350: 1398.0, 1398: 1399.0})
    got = step.zoom(None, PRIOR, opts, lambda pr: None, result(1200.0))
    assert got.value == 1399.0 and got.details["pc_zoom"]["values_kg"] == [1350.0, 1398.0, 1399.0]
    lo, hi = PRIOR.mass_mean - PRIOR.mass_spread, PRIOR.mass_mean + PRIOR.mass_spread
    for p, centre in zip(priors, (1200.0, 1350.0, 1398.0)):
        assert p.mass_mean - p.mass_spread == pytest.approx(max(lo, 0.8 * centre))
        assert p.mass_mean + p.mass_spread == pytest.approx(min(hi, 1.2 * centre))
    # a narrowed answer that fits worse is not kept, and the search stops there
    priors.clear()
    answers.clear()
    answers.update({1390: 1300.0})
    got = step.zoom(None, PRIOR, opts, lambda pr: None, result(1390.0))
    assert got.value == 1390.0 and len(priors) == 1 and not got.details["pc_zoom"]["zoomed"]


def test_the_zoom_removes_the_truncation_error_of_a_wide_prior():
    """A light truck's geometry on its preset's prior (2600 +- 1300 kg), data from the 4-state
    model itself at a mass near either end of it: the order search alone stops 1.8-2.1 % off
    (truncation on the wide prior), the zoom ends within 0.3 % of the truth."""
    from vehest_cli.steps.pc_ml import PcMlOptions, PcMlStep
    from vehest_cli.steps.sprung import SprungInputs

    geo = RideGeometry(75_000.0, 110_000.0, 1.6, 3.45, pitch_gyration_m=1.5)
    prior = Prior(2600.0, 1300.0, 12000.0, 10000.0)
    rng = np.random.default_rng(4)
    n = 9000
    sos = signal.butter(2, [0.5, 12], "band", fs=FS, output="sos")
    zu = signal.sosfilt(sos, rng.standard_normal(n)) * 2
    thu = signal.sosfilt(sos, rng.standard_normal(n)) * 0.4
    for m_true in (1700.0, 3300.0):
        A, B, C, D = fourth_order(geo, m_true, 9000.0)
        _, y, _ = signal.dlsim(signal.cont2discrete((A, B, C, D), 1 / FS, method="foh"), np.column_stack([zu, thu]))
        x = SprungInputs(np.arange(n) / FS, zu, thu, y[:, 0] + rng.normal(0, 0.01, n), FS, None, geo, prior, None)
        plain = PcMlStep().estimate(x, prior, PcMlOptions(order=4, p="auto", zoom=False))
        zoomed = PcMlStep().estimate(x, prior, PcMlOptions(order=4, p="auto"))
        assert abs(plain.value - m_true) > 0.01 * m_true  # the case the zoom is for
        assert zoomed.value == pytest.approx(m_true, rel=0.003)
        assert zoomed.details["pc_zoom"]["zoomed"]


def test_a_damping_beyond_the_prior_is_followed_not_clipped():
    """The light-truck preset's prior once stopped at 23,000 N s/m, below its own 25,500: data
    from the 4-state model itself at a damping past the prior's top.  Exact ML's fine grid
    follows its minimum past the edge and PC-ML's zoom may widen the damping beyond the prior
    (the mass stays inside it), so both weigh the truth within 0.5 %; with the damping held
    to the prior, the mass came out low or not at all."""
    from vehest_cli.steps.pc_ml import PcMlOptions, PcMlStep
    from vehest_cli.steps.sprung import SprungInputs

    geo = RideGeometry(75_000.0, 110_000.0, 1.6, 3.45, pitch_gyration_m=1.5)
    prior = Prior(2600.0, 1300.0, 12000.0, 10000.0)  # damping 2,000-22,000 N s/m
    rng = np.random.default_rng(5)
    n = 9000
    sos = signal.butter(2, [0.5, 12], "band", fs=FS, output="sos")
    zu = signal.sosfilt(sos, rng.standard_normal(n)) * 2
    thu = signal.sosfilt(sos, rng.standard_normal(n)) * 0.4
    m_true, c_true = 2300.0, 27000.0
    A, B, C, D = fourth_order(geo, m_true, c_true)
    _, y, _ = signal.dlsim(signal.cont2discrete((A, B, C, D), 1 / FS, method="foh"), np.column_stack([zu, thu]))
    y = y[:, 0] + rng.normal(0, 0.01, n)
    t = np.arange(n) / FS
    exact = ExactMlEstimator(geo, prior, order=4).run(t, np.column_stack([zu, thu]), y, FS)
    assert exact.value == pytest.approx(m_true, rel=0.005)
    assert exact.final_extras["damping_nspm"] > 22_000.0
    assert any("beyond the prior" in note for note in exact.notes)
    x = SprungInputs(t, zu, thu, y, FS, None, geo, prior, None)
    zoomed = PcMlStep().estimate(x, prior, PcMlOptions(order=4, p="auto"))
    assert zoomed.value == pytest.approx(m_true, rel=0.005)
    assert any("beyond the prior" in note for note in zoomed.notes)


def test_the_order_search_runs_its_candidates_for_their_last_point_and_traces_the_one_kept(sim_trip, monkeypatch):
    """``trace=False`` (an order search's candidates): the last point of the traced run, and
    nothing before it; the step's answer is a traced run at the prior and order it kept, its
    trace whole, the search's notes and details on it."""
    from vehest_cli.steps import pc_ml as step
    from vehest_cli.steps.sprung import SprungInputs

    _, trip, _ = sim_trip
    t, zu, thu, y = _inputs(trip)
    traced = PcMlEstimator(GEO, PRIOR, p=5).run(t, zu[:, None], y, FS)
    last = PcMlEstimator(GEO, PRIOR, p=5, trace=False).run(t, zu[:, None], y, FS)
    assert (last.value, last.std, last.final_extras) == (traced.value, traced.std, traced.final_extras)
    assert last.trace_t.size == 1 and last.trace_t[0] == traced.trace_t[-1] and traced.trace_t.size > 100
    runs = []
    real = step.PcMlEstimator

    class Spy(real):
        def run(self, *a, **k):
            runs.append((self.prior, self.p, self.trace))
            return super().run(*a, **k)

    monkeypatch.setattr(step, "PcMlEstimator", Spy)
    x = SprungInputs(t, zu, thu, y, FS, None, GEO, PRIOR, None)
    got = step.PcMlStep().estimate(x, PRIOR, step.PcMlOptions(p="auto"))
    assert [r[2] for r in runs] == [False] * (len(runs) - 1) + [True]  # one traced run, the last
    kept_prior, kept_p, _ = runs[-1]
    assert (kept_prior, kept_p) in [r[:2] for r in runs[:-1]]
    ref = real(GEO, kept_prior, p=kept_p).run(t, zu[:, None], y, FS)
    np.testing.assert_array_equal(got.trace_value, ref.trace_value)
    assert got.value == ref.value and got.std == ref.std and got.converged == ref.converged
    assert got.final_extras["pc_order"] == kept_p and "pc_order_search" in got.details
    assert any("truncation order auto" in n for n in got.notes)


def test_the_ekf_update_is_filterpys_and_so_is_a_whole_run(sim_trip, monkeypatch):
    """``joseph_update`` against filterpy's ``ExtendedKalmanFilter.update`` on random states and
    covariances, then a whole EKF run on the full car with filterpy's update put back: the same
    trace (the reference is the library; ours only drops its bookkeeping)."""
    from filterpy.kalman import ExtendedKalmanFilter

    from vehest_cli.estimators import kalman

    rng = np.random.default_rng(3)
    for _ in range(50):
        f = ExtendedKalmanFilter(dim_x=4, dim_z=1)
        f.x = rng.normal(0, 1, 4) * [0.01, 0.1, 30, 3]
        L = rng.normal(0, 1, (4, 4)) * 0.1
        f.P = L @ L.T + np.eye(4) * 1e-4
        f.R = np.array([[rng.uniform(0.01, 1.0)]])
        y = float(rng.normal(0, 1))
        x_ours, P_ours = kalman.joseph_update(f.x.copy(), f.P.copy(), y, float(f.R[0, 0]))
        f.update(np.array([y]), H_jacobian, hx)
        np.testing.assert_allclose(x_ours, f.x, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(P_ours, f.P, rtol=1e-12, atol=1e-15)
    _, trip, _ = sim_trip
    t, zu, _, y = _inputs(trip)
    ours = KalmanEstimator(GEO, "ekf").run(t, zu, y, FS)

    def filterpy_update(x, P, y_k, r):
        f = ExtendedKalmanFilter(dim_x=4, dim_z=1)
        f.x, f.P, f.R = x, P, np.array([[r]])
        f.update(np.array([y_k]), H_jacobian, hx)
        return f.x, f.P

    monkeypatch.setattr(kalman, "joseph_update", filterpy_update)
    ref = KalmanEstimator(GEO, "ekf").run(t, zu, y, FS)
    np.testing.assert_allclose(ours.trace_value, ref.trace_value, rtol=1e-9)
    assert ours.value == pytest.approx(ref.value, rel=1e-9) and ours.std == pytest.approx(ref.std, rel=1e-9)


@pytest.mark.parametrize("spacing", [1.0, 2.5])
def test_the_grid_minimum_is_the_joint_one_whatever_the_damping_spacing(spacing):
    """Exact ML's grid refinement on a cost whose mass and damping correlate (an exact quadratic
    bowl, its minimum between the grid points): the joint minimum, the same for a fine and a
    coarse damping grid.  A parabola along the grid's damping column alone put the mass where the
    nearest column lay (here 5 and 9 kg off)."""
    from vehest_cli.estimators.exact_ml import _refine

    m0, c0 = 1327.0, 11_730.0
    masses = np.linspace(1200.0, 1400.0, 21)  # 10 kg cells
    damps = np.linspace(9000.0, 15000.0, int(round(6000 / (200.0 * spacing))) + 1)

    def cost(m, c):  # correlated: the valley runs along m/10 kg = -(c/200 N s/m) * 0.8
        dm, dc = (m - m0) / 10.0, (c - c0) / 200.0
        return 1.0 + dm * dm + 1.6 * dm * dc + dc * dc

    J = cost(masses[:, None], damps[None, :])
    m, c, sd = _refine(J, masses, damps, 10_000)
    assert m == pytest.approx(m0, abs=1e-6) and c == pytest.approx(c0, abs=1e-3)
    assert np.isfinite(sd)


def test_exact_ml_keeps_the_mass_inside_the_prior_while_the_damping_may_leave_it():
    """Only the damping follows the fine grid's minimum past the prior: data from the 4-state
    model at a mass beyond the prior's top gives no estimate (a mass on the prior's edge has no
    curvature), never a number outside the configured range."""
    geo = RideGeometry(75_000.0, 110_000.0, 1.6, 3.45, pitch_gyration_m=1.5)
    prior = Prior(1600.0, 400.0, 26000.0, 18000.0)  # 1200-2000 kg
    rng = np.random.default_rng(6)
    n = 9000
    sos = signal.butter(2, [0.5, 12], "band", fs=FS, output="sos")
    zu = signal.sosfilt(sos, rng.standard_normal(n)) * 2
    thu = signal.sosfilt(sos, rng.standard_normal(n)) * 0.4
    A, B, C, D = fourth_order(geo, 2600.0, 25000.0)
    _, y, _ = signal.dlsim(signal.cont2discrete((A, B, C, D), 1 / FS, method="foh"), np.column_stack([zu, thu]))
    res = ExactMlEstimator(geo, prior, order=4).run(np.arange(n) / FS, np.column_stack([zu, thu]),
                                                    y[:, 0] + rng.normal(0, 0.01, n), FS)
    assert res.value is None and res.insufficient_excitation
    assert res.trace_value[-1] <= 2000.0 + 1e-6
