"""Force models of the longitudinal mass regression (Randon et al., equations (4)-(5);
ALGORITHMS.md section 5).

    m a(t) = f(t),   a = x'' + g sin(alpha) + th_rr g cos(alpha)
    f = th0 + th1 T_w + th2 x'' + th2g x'' R^2 + th3 x'^2 [+ h(y_f)]

with ``R = i_g i_f / r`` (so ``-th2g R^2 = J_e R^2`` is the engine's equivalent rotating mass
in the engaged gear, ``-th2`` the wheels') and ``h`` the hybrid model's neural network on
CAN features.  Everything is linear in the *components* of each sample

    z = [x'' + g sin(alpha), g cos(alpha), 1, T_w, x'', x'' R^2, x'^2, h]

so ``a = p_a . z`` and ``f = p_f . z`` with coefficient vectors built from
``theta = [th_rr, th0, th1, th2, th2g, th3, th_h]``; the estimator keeps sums of ``z z^T`` and
can re-evaluate the mass for any ``theta`` (that is how parameter uncertainty propagates).

Physical values from the vehicle config: ``th1 = 1/r`` (``T_w`` is after the driveline
efficiency), ``th2 = -J_wheels/r^2``, ``th2g = -J_engine``, ``th3 = -rho CdA/2``,
``th_rr = C_rr``, ``th0 = 0``; without a gear channel ``th2 = -rotating_mass_kg``
(default: the wheels plus the engine in 3rd gear).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..channels import G0
from .signals import LongSignals, Powertrain

COMPONENTS = ("accel_plus_grade", "g_cos_grade", "one", "wheel_torque", "accel", "accel_ratio2", "speed2", "hybrid")
THETA = ("rolling_resistance", "constant_n", "per_wheel_torque", "wheel_rotating_mass", "engine_inertia",
         "aero", "hybrid_gain")
HYBRID_FEATURES = ("speed", "speed2", "wheel_torque", "ratio", "engine_speed", "torque_rate")


@dataclass(frozen=True)
class Uncertainty:
    """Relative (or absolute, ``constant_n``) standard deviations of the physical values."""

    torque_gain: float = 0.05
    rotating_mass: float = 0.2
    cda: float = 0.1
    rolling_resistance: float = 0.2
    constant_n: float = 30.0


@dataclass
class ForceModel:
    kind: str  # physical | calibrated | hybrid
    theta: np.ndarray
    theta_cov: np.ndarray | None = None  # propagated into the estimate's std
    model_rel_sd: float = 0.0  # extra relative std of the mass (calibration's cross-validation)
    network: object = None  # scikit-learn regressor on HYBRID_FEATURES (hybrid only)
    source: str = "vehicle config"
    expected_residual_ratio: float | None = None  # training fit quality, for the mismatch flag
    notes: list[str] = field(default_factory=list)

    def coefficients(self, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(p_a, p_f)`` with ``a = p_a . z`` and ``f = p_f . z``."""
        th = self.theta if theta is None else theta
        p_a = np.zeros(len(COMPONENTS))
        p_a[0], p_a[1] = 1.0, th[0]
        p_f = np.zeros(len(COMPONENTS))
        p_f[2:8] = th[1:7]
        return p_a, p_f


def physical_model(pt: Powertrain, unc: Uncertainty, has_gear: bool) -> ForceModel:
    r = pt.wheel_radius_m
    wheels = pt.wheel_inertia_kgm2 / r ** 2
    if has_gear and pt.gear_ratios and pt.final_drive:
        th2, th2g = -wheels, -pt.engine_inertia_kgm2
    else:
        third = pt.gear_ratios[min(2, len(pt.gear_ratios) - 1)] * (pt.final_drive or 1.0) if pt.gear_ratios else 0.0
        rot = pt.rotating_mass_kg if pt.rotating_mass_kg is not None else \
            wheels + pt.engine_inertia_kgm2 * (third / r) ** 2
        th2, th2g = -rot, 0.0
    theta = np.array([pt.rolling_resistance, 0.0, 1.0 / r, th2, th2g, -0.5 * pt.air_density * pt.cda_m2, 0.0])
    sd = np.array([unc.rolling_resistance * pt.rolling_resistance, unc.constant_n, unc.torque_gain / r,
                   unc.rotating_mass * abs(th2), unc.rotating_mass * abs(th2g), unc.cda * abs(theta[5]), 0.0])
    return ForceModel("physical", theta, np.diag(sd ** 2), 0.0, None, "vehicle config")


def components(sig: LongSignals, model: ForceModel | None = None) -> np.ndarray:
    """``z`` per sample: (n, 8)."""
    acc = sig.accel
    r2 = np.nan_to_num(sig.ratio) ** 2
    z = np.column_stack([acc + G0 * np.sin(sig.grade), G0 * np.cos(sig.grade), np.ones_like(acc),
                         sig.wheel_torque, acc, acc * r2, sig.speed ** 2, np.zeros_like(acc)])
    if model is not None and model.network is not None:
        X = hybrid_features(sig)
        ok = np.isfinite(X).all(axis=1)
        h = np.full(acc.shape, np.nan)
        if ok.any():
            h[ok] = model.network.predict(X[ok])
        z[:, 7] = h
    return z


def hybrid_features(sig: LongSignals) -> np.ndarray:
    """Engineered CAN features of the hybrid model (no acceleration or grade: the network must
    model gravity-independent forces only, or it learns the training trips' masses)."""
    v = sig.speed
    ratio = np.nan_to_num(sig.ratio)
    eng = sig.raw.get("engine_speed")
    eng = v * ratio if eng is None else eng  # rad/s, the gearbox ratio proxy of the paper's V/1000
    rate = np.gradient(sig.wheel_torque, 1.0 / sig.fs_hz) if sig.t.size > 2 else np.zeros_like(v)
    return np.column_stack([v, v ** 2, sig.wheel_torque, ratio, eng, rate])


def mass_from_sums(M: np.ndarray, p_a: np.ndarray, p_f: np.ndarray) -> float:
    """Least-squares slope ``argmin_m sum (m a - f)^2`` from ``M = sum z z^T``."""
    saa = p_a @ M @ p_a
    return float(p_a @ M @ p_f / saa) if saa > 0 else float("nan")
