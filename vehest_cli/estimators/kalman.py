"""EKF and UKF on the augmented state, with filterpy (Pence et al., sections 5 and 9;
ALGORITHMS.md section 4).

State ``[x1, x2, p1, p2]`` with ``p1 = K/m`` and ``p2 = C/m`` (bilinear dynamics, which
converge better than ``m``, ``C`` themselves), the parameters as random walks; the 2nd-order
base-excitation model

    x1' = x2,   x2' = -p1 x1 - p2 x2 - u,   y = -p1 x1 - p2 x2

is stepped from sample k-1 to k by one classical Runge-Kutta (RK4) step with the input linear
between the two samples (first-order hold, as in ``models/discretize.py``).  Forward Euler at
100 Hz, the textbook choice, biased the mass 5 % high on the estimator's own model
(``tests/test_estimators.py``); RK4 at ``w dt ~ 0.08`` is exact to ~1e-7.  The EKF's state
Jacobian of the RK4 map is exact: for the states the map is linear in them, for the two
parameters by forward-mode derivatives through the RK4 stages (``F_jacobian``).

so ``m = K / p1`` and ``C = p2 m``.  Tuning: process noise on the states and parameters,
measurement noise ``r``, initial covariance and state (the paper counts at least 25 scalars;
here the defaults are exposed and the rest derived).  EKF: filterpy's
``ExtendedKalmanFilter`` holds the state, with the Jacobians below and its update written out
for the scalar measurement (``joseph_update``: the same arithmetic, 1.7x faster than filterpy's
update and the whole EKF 1.4-1.5x, ``benchmarks/bench_sprung_speed.py``);
UKF: ``UnscentedKalmanFilter`` with Merwe scaled sigma points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..flags import Flag
from ..models.base_excitation import RideGeometry
from .base import DEFAULT_PRIOR, EstimateResult, TraceRecorder, converged_flag, time_to_stay_within


def fx(x, dt, u=(0.0, 0.0)):
    """RK4 step of the augmented state over ``dt``; ``u = (u_{k-1}, u_k)``, linear between."""
    x1, x2, p1, p2 = x
    u0, u1 = u
    um = 0.5 * (u0 + u1)

    def f(a, b, w):
        return b, -p1 * a - p2 * b - w

    k1 = f(x1, x2, u0)
    k2 = f(x1 + 0.5 * dt * k1[0], x2 + 0.5 * dt * k1[1], um)
    k3 = f(x1 + 0.5 * dt * k2[0], x2 + 0.5 * dt * k2[1], um)
    k4 = f(x1 + dt * k3[0], x2 + dt * k3[1], u1)
    return np.array([x1 + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
                     x2 + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]), p1, p2])


def hx(x):
    return np.array([-x[2] * x[0] - x[3] * x[1]])


def F_jacobian(x, dt, u=(0.0, 0.0), with_step: bool = False):
    """d fx / d x, exactly: the RK4 stages carried forward for the state, its derivatives
    with respect to ``p1`` and ``p2`` (forward mode: ``d f = (db, -a dp1 - p1 da - p2 db - b dp2)``)
    and the unit states ``e_0``, ``e_1`` at zero input (fx is linear in the states), in plain
    floats (numpy's per-call cost on 2-vectors was most of the EKF's time).  ``with_step``: also
    return ``fx(x)`` from the same stages."""
    x1, x2, p1, p2 = (float(v) for v in x)
    u0, u1 = float(u[0]), float(u[1])
    um = 0.5 * (u0 + u1)
    h = 0.5 * dt
    # lanes: state (a, b), d/dp1 (a1, b1), d/dp2 (a2, b2), e_0 (c, d), e_1 (e, g)
    lanes = (x1, x2, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
    acc = [0.0] * 10
    stage = lanes
    for w, c, wt in ((u0, h, 1.0), (um, h, 2.0), (um, dt, 2.0), (u1, 0.0, 1.0)):
        a, b, a1, b1, a2, b2, cc, d, e, g = stage
        k = (b, -p1 * a - p2 * b - w, b1, -a - p1 * a1 - p2 * b1, b2, -b - p1 * a2 - p2 * b2,
             d, -p1 * cc - p2 * d, g, -p1 * e - p2 * g)
        for i in range(10):
            acc[i] += wt * k[i]
        stage = tuple(lanes[i] + c * k[i] for i in range(10))
    out = [lanes[i] + dt / 6.0 * acc[i] for i in range(10)]
    F = np.array([[out[6], out[8], out[2], out[4]], [out[7], out[9], out[3], out[5]],
                  [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    if with_step:
        return F, np.array([out[0], out[1], p1, p2])
    return F


def H_jacobian(x):
    return np.array([[-x[2], -x[3], -x[0], -x[1]]])


_I4 = np.eye(4)


def joseph_update(x: np.ndarray, P: np.ndarray, y: float, r: float) -> tuple[np.ndarray, np.ndarray]:
    """The EKF's measurement update for one scalar ``y = h(x) + v``, ``v ~ N(0, r)``, with
    ``h(x) = -p1 x1 - p2 x2``: filterpy's ``ExtendedKalmanFilter.update``, the same operations
    in the same order (``K = P H^T / S``, ``x + K (y - h(x))``, the Joseph form
    ``(I - K H) P (I - K H)^T + K r K^T``), without its per-call bookkeeping (a deepcopy of the
    measurement, copies of the posterior, argument checks: 28 against 17 us a call here).
    Checked against filterpy in ``tests/test_estimators.py``."""
    x1, x2, p1, p2 = x
    H = np.array([-p1, -p2, -x1, -x2])
    PHT = P @ H
    K = PHT * (1.0 / (H @ PHT + r))
    x_new = x + K * (y - (-p1 * x1 - p2 * x2))
    I_KH = _I4 - np.outer(K, H)
    return x_new, I_KH @ P @ I_KH.T + np.outer(K * r, K)


def step(f, kind: str, dt: float, u_prev: float | None, u_k: float, y_k: float | None) -> None:
    """One sample: predict from k-1 to k (skipped at the first sample of a run, ``u_prev=None``),
    then update with ``y_k`` unless it is None."""
    if u_prev is not None:
        uu = (u_prev, u_k)
        if kind == "ekf":
            F, f.x = F_jacobian(f.x, dt, uu, with_step=True)
            f.P = F @ f.P @ F.T + f.Q
        else:
            f.predict(u=uu)
    elif kind == "ukf":  # first sample of a run: sigma points without a step
        f.sigmas_f = f.points_fn.sigma_points(f.x, f.P)
    if y_k is not None:
        if kind == "ekf":
            f.x, f.P = joseph_update(f.x, f.P, float(y_k), float(f.R[0, 0]))
        else:
            f.update(np.array([y_k]))


@dataclass
class KalmanEstimator:
    geometry: RideGeometry
    kind: str = "ekf"  # or "ukf"
    mass0_kg: float = DEFAULT_PRIOR.mass_mean
    damping0_nspm: float = DEFAULT_PRIOR.damping_mean
    r_m2ps4: float = 0.2  # measurement noise variance [(m/s^2)^2]; model error counts here too
    q_state: float = 1e-6
    q_param_rel_per_s: float = 1e-5  # relative random-walk variance of the parameters per second
    p_param_rel: float = 0.02  # initial relative std of the parameters: larger ones diverged on the
    #                        full car's data (the first innovations drive K/m negative)
    report_s: float = 1.0
    min_excitation: float = 0.05

    def _filter(self, dt: float):
        from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter

        K = self.geometry.K
        x0 = np.array([0.0, 0.0, K / self.mass0_kg, self.damping0_nspm / self.mass0_kg])
        P0 = np.diag([1e-4, 1e-2, (self.p_param_rel * x0[2]) ** 2, (self.p_param_rel * x0[3]) ** 2])
        Q = np.diag([self.q_state, self.q_state, self.q_param_rel_per_s * x0[2] ** 2 * dt, self.q_param_rel_per_s * x0[3] ** 2 * dt])
        if self.kind == "ekf":
            f = ExtendedKalmanFilter(dim_x=4, dim_z=1)
        else:
            pts = MerweScaledSigmaPoints(4, alpha=0.1, beta=2.0, kappa=-1.0)
            f = UnscentedKalmanFilter(dim_x=4, dim_z=1, dt=dt, hx=hx, fx=fx, points=pts)
        f.x = x0.copy()
        f.P = P0
        f.Q = Q
        f.R = np.array([[self.r_m2ps4]])
        return f, x0, P0

    def run(self, t: np.ndarray, u: np.ndarray, y: np.ndarray, fs_hz: float,
            exclude: np.ndarray | None = None) -> EstimateResult:
        dt = 1.0 / fs_hz
        f, x0, P0 = self._filter(dt)
        trace = TraceRecorder(fs_hz, self.report_s)
        K = self.geometry.K
        n_ok = 0
        u_prev = None  # the previous sample's input; None after a gap
        # per-sample values as Python floats and flags (numpy scalar indexing and isnan per sample:
        # 12 % of the run)
        gap = (np.isnan(u) | np.isnan(y)).tolist()
        skips = np.zeros(len(t), bool).tolist() if exclude is None else np.asarray(exclude, bool).tolist()
        due = np.zeros(len(t), bool)
        due[trace.ends(len(t))] = True
        due = due.tolist()
        uk_list, yk_list = np.asarray(u, float).tolist(), np.asarray(y, float).tolist()
        for k in range(len(t)):
            if gap[k]:
                f.x[:2] = 0.0  # a gap: restart the states, keep the parameters
                u_prev = None
            else:  # excluded samples: predict through, no update
                step(f, self.kind, dt, u_prev, uk_list[k], None if skips[k] else yk_list[k])
                u_prev = uk_list[k]
                n_ok += 1
            if due[k] and n_ok >= 50:
                p1, p2 = f.x[2], f.x[3]
                m = K / p1 if p1 > 0 else np.nan
                trace.add(t[k], m, abs(K / p1 ** 2) * np.sqrt(max(f.P[2, 2], 0.0)) if p1 > 0 else np.nan,
                          damping=p2 * m)
        t_arr, m_arr, sd_arr, ex = trace.arrays()
        c_arr = ex.get("damping", np.empty(0))
        excitation = float(np.sqrt(np.nanmean(np.asarray(u) ** 2))) if np.isfinite(u).any() else 0.0
        notes = [f"{self.kind.upper()} (filterpy): r = {self.r_m2ps4:g}, q_param = {self.q_param_rel_per_s:g}"]
        res = EstimateResult(name=self.kind, quantity="sprung_mass", trace_t=t_arr, trace_value=m_arr,
                             trace_std=sd_arr, excitation=excitation, notes=notes)
        diverged = m_arr.size > 0 and not (0.2 * self.mass0_kg < m_arr[-1] < 5.0 * self.mass0_kg)
        if diverged:
            res.flag(Flag.DIVERGED, f"diverged (final {m_arr[-1]:.3g} kg, outside 0.2-5 x the initial "
                     f"{self.mass0_kg:g} kg): tune r and q_param")
        if m_arr.size == 0 or not np.isfinite(m_arr[-1]) or excitation < self.min_excitation or diverged:
            res.insufficient_excitation = True
            if not diverged:
                res.flag(Flag.INSUFFICIENT_EXCITATION)
            res.notes.append("insufficient excitation or diverged: no estimate")
            return res
        value = float(m_arr[-1])
        res.value, res.std = value, float(sd_arr[-1])
        res.converged, res.time_to_converge_s = converged_flag(t_arr, m_arr), time_to_stay_within(t_arr, m_arr, value)
        res.extras, res.final_extras = {"damping": c_arr}, {"damping_nspm": float(c_arr[-1])}
        return res
