"""``vehest calibrate-longitudinal``: fit the force model on trips of known mass (Randon et al.,
section 3.3, equation (6)).

Per selected sample of trip j (mass ``m_j``) the model is linear in ``theta``::

    m_j (x'' + g sin alpha) = th0 + th1 T_w + th2 x'' + th2g x'' R^2 + th3 x'^2 - th_rr m_j g cos alpha

fitted by robust regression (Huber loss: CAN glitches and unmodelled stretches get linear, not
quadratic, weight) **within physical bounds** (``BOUNDS``: a rolling-resistance coefficient in
[0, 0.05], an effective wheel radius ``1/th1`` of 0.1-5 m, rotating masses, engine inertia
and ``rho CdA / 2`` that cannot be negative; scipy's ``least_squares`` with ``loss="huber"``
and bounds).  A parameter the free fit put outside its bounds is reported
(``at_bounds``: the data did not identify it, for instance trips too alike in speed to
separate aerodynamic drag from rolling resistance); a torque gain at its bound is refused
(``NonPhysicalFit``): the torque does not push the vehicle as a torque can, so its channel's
sign, unit or mapping is wrong.  The **hybrid** model
then trains a small ``MLPRegressor`` (the paper's 10-5-2 ReLU by default) on the residual
``m_j a - f_theta`` from CAN features without acceleration or grade
(``force_model.HYBRID_FEATURES``), so it models gravity-independent forces only.

Honest uncertainty: every trip is held out in turn (leave-one-trip-out), the model refitted
on the rest and the held-out trip's mass estimated with the pipeline's own estimator; the
rms of those relative errors is the model's relative std ``model_rel_sd``, added to every
later estimate's variance.  It includes the held-out trips' own noise (so it is somewhat
conservative); the first version subtracted that noise, found no excess on 6 trips, and its
intervals covered 73-87 % of 30 test trips: per-trip systematic errors (a wheel-speed scale
error of up to 1 % moves the mass by as much) do not shrink with more data and the noise
std cannot see them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .estimator import LongitudinalEstimator
from .force_model import COMPONENTS, HYBRID_FEATURES, THETA, ForceModel, components, hybrid_features


@dataclass
class CalibrationTrip:
    name: str
    mass_kg: float
    z: np.ndarray  # components (n, 8)
    features: np.ndarray  # hybrid features (n, k)
    keep: np.ndarray
    t: np.ndarray
    fs_hz: float


def _design(trips: list[CalibrationTrip], with_gear: bool):
    rows, target, groups = [], [], []
    for j, tr in enumerate(trips):
        z = tr.z[tr.keep]
        m = tr.mass_kg
        cols = [-m * z[:, 1], z[:, 2], z[:, 3], z[:, 4]] + ([z[:, 5]] if with_gear else []) + [z[:, 6]]
        rows.append(np.column_stack(cols))
        target.append(m * z[:, 0])
        groups.append(np.full(z.shape[0], j))
    return np.vstack(rows), np.concatenate(target), np.concatenate(groups)


# physical bounds of theta (THETA order, without hybrid_gain): lower, upper.  th2 = -rotating
# mass, th2g = -engine inertia, th3 = -rho CdA / 2; th0 (a constant force) is free.
BOUNDS = {"rolling_resistance": (0.0, 0.05), "constant_n": (-np.inf, np.inf), "per_wheel_torque": (0.2, 10.0),
          "wheel_rotating_mass": (-np.inf, 0.0), "engine_inertia": (-50.0, 0.0), "aero": (-8.0, 0.0)}


class NonPhysicalFit(ValueError):
    """The calibration's best physical fit is not a vehicle's (its message says what to check)."""


def fit_theta(trips: list[CalibrationTrip], report: dict | None = None) -> np.ndarray:
    """Robust fit of ``theta`` (THETA order; ``hybrid_gain`` 0) within ``BOUNDS``.  ``report``
    (a dict) receives ``at_bounds``: ``{name: the free fit's value}`` of each parameter the
    bounds held."""
    from scipy.optimize import least_squares

    with_gear = any(np.any(tr.z[tr.keep, 5] != 0) for tr in trips)
    X, y, _ = _design(trips, with_gear)
    ok = np.isfinite(X).all(axis=1) & np.isfinite(y)
    X, y = X[ok], y[ok]
    names = [n for n in THETA[:6] if with_gear or n != "engine_inertia"]
    lo = np.array([BOUNDS[n][0] for n in names])
    hi = np.array([BOUNDS[n][1] for n in names])
    lo[names.index("wheel_rotating_mass")] = -0.5 * max(tr.mass_kg for tr in trips)  # half the vehicle at most
    free = np.linalg.lstsq(X, y, rcond=None)[0]
    r0 = y - X @ free
    scale = 1.4826 * float(np.median(np.abs(r0 - np.median(r0)))) or float(np.std(r0)) or 1.0
    with np.errstate(invalid="ignore"):  # infinite bounds: no margin needed
        margin_lo = np.where(np.isfinite(lo), 1e-9 * (np.abs(lo) + 1), 0.0)
        margin_hi = np.where(np.isfinite(hi), 1e-9 * (np.abs(hi) + 1), 0.0)
    x0 = np.clip(np.where(np.isfinite(free), free, 0.0), lo + margin_lo, hi - margin_hi)
    fit = least_squares(lambda th: X @ th - y, x0, jac=lambda th: X, bounds=(lo, hi), loss="huber",
                        f_scale=1.35 * scale, x_scale="jac", method="trf", max_nfev=2000)
    coef = fit.x
    held = {n: float(free[i]) for i, n in enumerate(names) if fit.active_mask[i] != 0}
    if "per_wheel_torque" in held:
        raise NonPhysicalFit(
            f"the fit wants a torque gain of {held['per_wheel_torque']:.3g} 1/m (an effective wheel radius of "
            f"{1 / held['per_wheel_torque'] if held['per_wheel_torque'] else float('inf'):.3g} m): the wheel torque does "
            "not push the vehicle as a torque does. Check wheel_torque's (or engine_torque's) sign, unit and "
            "mapping, and the gear ratios")
    if report is not None:
        report["at_bounds"] = held
    if not with_gear:
        coef = np.insert(coef, 4, 0.0)
    return np.r_[coef, 0.0]


def physical_values(theta: dict, air_density: float = 1.2) -> dict:
    """The fitted theta as the quantities a datasheet gives (for the user, with units)."""
    out = {"rolling_resistance": theta["rolling_resistance"], "constant_force_n": theta["constant_n"],
           "effective_wheel_radius_m": 1.0 / theta["per_wheel_torque"] if theta["per_wheel_torque"] else None,
           "rotating_mass_kg": -theta["wheel_rotating_mass"], "cda_m2": -2.0 * theta["aero"] / air_density}
    if theta.get("engine_inertia"):
        out["engine_inertia_kgm2"] = -theta["engine_inertia"]
    return {k: (float(v) if v is not None else None) for k, v in out.items()}


NETWORK_RATE_HZ = 5.0  # the network's training samples: 10x the signals' 0.5 Hz low-pass


def residual_target(trips: list[CalibrationTrip], theta: np.ndarray, rate_hz: float = NETWORK_RATE_HZ):
    """Features and residual ``m_j a - f_theta`` on the selected samples, for the network, taken
    at ``rate_hz``: every signal has passed the 0.5 Hz low-pass (``signals.derive``), so
    samples at 100 Hz repeat each other; at 5 Hz the fit costs a twentieth and the network's
    early-stopping validation split is no longer its training samples' next neighbours."""
    fm = ForceModel("calibrated", theta)
    p_a, p_f = fm.coefficients()
    X, r = [], []
    for tr in trips:
        rows = np.flatnonzero(tr.keep)[::max(1, int(round(tr.fs_hz / rate_hz)))]
        z = tr.z[rows]
        X.append(tr.features[rows])
        r.append(tr.mass_kg * (z @ p_a) - z @ p_f)
    X, r = np.vstack(X), np.concatenate(r)
    ok = np.isfinite(X).all(axis=1) & np.isfinite(r)
    return X[ok], r[ok]


def fit_network(X: np.ndarray, r: np.ndarray, hidden: tuple[int, ...], seed: int = 0):
    import warnings

    from sklearn.compose import TransformedTargetRegressor
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.neural_network import MLPRegressor
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    mlp = MLPRegressor(hidden_layer_sizes=hidden, activation="relu", alpha=1e-3, early_stopping=True,
                       max_iter=1000, random_state=seed, n_iter_no_change=20)
    net = TransformedTargetRegressor(regressor=make_pipeline(StandardScaler(), mlp), transformer=StandardScaler())
    with warnings.catch_warnings():  # recorded in the artifact (hybrid.converged) instead
        warnings.simplefilter("ignore", ConvergenceWarning)
        return net.fit(X, r)


def _with_network(tr: CalibrationTrip, net) -> np.ndarray:
    z = tr.z.copy()
    ok = np.isfinite(tr.features).all(axis=1)
    z[:, 7] = np.nan
    if ok.any():
        z[ok, 7] = net.predict(tr.features[ok])
    return z


def estimate_with(tr: CalibrationTrip, model: ForceModel, estimator_kw: dict):
    z = _with_network(tr, model.network) if model.network is not None else tr.z
    return LongitudinalEstimator(model, **estimator_kw).run(tr.t, z, tr.fs_hz, exclude=~tr.keep)


def calibrate(trips: list[CalibrationTrip], hybrid: bool = True, hidden: tuple[int, ...] = (10, 5, 2),
              estimator_kw: dict | None = None, progress=None) -> dict:
    """Fit on all trips, cross-validate by leaving each trip out; the artifact's content."""
    kw = dict(estimator_kw or {})
    kw.setdefault("min_selected_s", 0.0)
    kw.setdefault("max_relative_std", 10.0)
    bounds_report: dict = {}
    theta = fit_theta(trips, bounds_report)
    net, probe = None, None
    if hybrid:
        X, r = residual_target(trips, theta)
        net = fit_network(X, r, hidden)
        probe = X[:: max(1, X.shape[0] // 16)][:16]
    kinds = ["calibrated"] + (["hybrid"] if hybrid else [])
    cv = {k: [] for k in kinds}
    for j, tr in enumerate(trips):
        if progress:
            progress(j, len(trips))
        rest = [t for i, t in enumerate(trips) if i != j]
        th_j = fit_theta(rest)
        models = {"calibrated": ForceModel("calibrated", th_j)}
        if hybrid:
            Xj, rj = residual_target(rest, th_j)
            models["hybrid"] = ForceModel("hybrid", np.r_[th_j[:6], 1.0], network=fit_network(Xj, rj, hidden))
        for k, fm in models.items():
            res = estimate_with(tr, fm, kw)
            m = res.trace_value[-1] if res.trace_value.size else float("nan")
            sd = res.trace_std[-1] if res.trace_std.size else float("nan")
            cv[k].append({"trip": tr.name, "mass_kg": tr.mass_kg, "estimate_kg": float(m), "noise_std_kg": float(sd),
                          "error_kg": float(m - tr.mass_kg)})
    if progress:
        progress(len(trips), len(trips))
    out = {}
    for k in kinds:
        rel = np.array([c["error_kg"] / c["mass_kg"] for c in cv[k]])
        ok = np.isfinite(rel)
        mse = float(np.mean(rel[ok] ** 2)) if ok.any() else float("nan")
        th = theta if k == "calibrated" else np.r_[theta[:6], 1.0]
        fm = ForceModel(k, th, network=net if k == "hybrid" else None)
        ratios = [estimate_with(tr, fm, kw).details.get("residual_ratio") for tr in trips]
        ratios = [r for r in ratios if r is not None and np.isfinite(r)]
        out[k] = {"theta": {n: float(v) for n, v in zip(THETA, th)}, "model_rel_sd": float(np.sqrt(mse)),
                  "cv": cv[k], "cv_rms_error_kg": float(np.sqrt(np.nanmean([c["error_kg"] ** 2 for c in cv[k]]))),
                  "residual_ratio": float(np.median(ratios)) if ratios else None,
                  "at_bounds": bounds_report["at_bounds"]}
    if hybrid:
        mlp = net.regressor_[-1]
        out["hybrid"].update({"features": list(_features()), "hidden_layers": list(hidden),
                              "training_iterations": int(mlp.n_iter_), "converged": bool(mlp.n_iter_ < mlp.max_iter)})
    out["network"] = net
    out["probe_X"] = probe
    return out


def _features():
    return HYBRID_FEATURES


def trip_for_calibration(name: str, mass: float, sig, sel) -> CalibrationTrip:
    return CalibrationTrip(name, float(mass), components(sig), hybrid_features(sig), sel.keep, sig.t, sig.fs_hz)


__all__ = ["BOUNDS", "CalibrationTrip", "NonPhysicalFit", "calibrate", "fit_theta", "physical_values",
           "trip_for_calibration", "COMPONENTS"]
