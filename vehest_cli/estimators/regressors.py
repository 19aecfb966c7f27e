"""RLS and RTLS on filtered regressors (Pence et al., sections 4 and 8; ALGORITHMS.md section 3).

Multiplying the 2nd-order base-excitation model by ``s^2`` and dividing by a stable
``Lambda(s) = s^2 + 2 zeta w s + w^2`` makes every term a proper filter of measured
accelerations (``a_s`` the c.g. acceleration, ``a_u`` the unsprung input):

    K F0(a_u - a_s) = m F2(a_s) - C F1(a_u - a_s),   F_i = s^i / Lambda(s)

so ``y = phi^T theta`` with ``y = K F0(a_u - a_s)``, ``phi = [F2(a_s), -F1(a_u - a_s)]``,
``theta = [m, C]``.  The filters are discretised by the bilinear transform.

RLS with forgetting ``lambda`` and initial covariance ``P0 = p0 I`` at ``theta0``: its estimate
at step k is exactly

    theta_k = (lambda^k P0^-1 + sum_i lambda^(k-i) phi_i phi_i^T)^-1
              (lambda^k P0^-1 theta0 + sum_i lambda^(k-i) phi_i y_i),

so the exponentially weighted sums are computed for all k at once with a first-order IIR
filter and the 2 x 2 systems solved for every step - the recursion's result, vectorised
(the tests check it against the textbook recursive update and against batch least squares).
RTLS: the smallest eigenvector ``v`` of the weighted covariance of ``[phi, y]`` (columns
scaled by their RMS over the first seconds), ``theta = -v[:2] / v[2]``.

Standard deviation (issue 17): the filtered residuals are strongly coloured, so the RLS
covariance ``sigma^2 P`` (white noise) is far too small, and RTLS has none.  Both final values
get a delete-a-group jackknife over ``B`` contiguous blocks of the used samples (Künsch 1989;
blocks of ``N / B`` samples, seconds long, much longer than the residuals' correlation):
each block's sums are taken out in turn, ``theta_(-b)`` solved from the rest, and

    var(theta) = (B - 1) / B  sum_b (theta_(-b) - mean_b theta_(-b))^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dsp.runs import true_runs
from ..flags import Flag
from ..models.base_excitation import RideGeometry
from .base import (DEFAULT_PRIOR, JACKKNIFE_BLOCKS, EstimateResult, TraceRecorder, converged_flag,
                   jackknife_std, time_to_stay_within)


def lambda_filters(fs_hz: float, w: float, zeta: float):
    """(b, a) of F0 = 1/Lambda, F1 = s/Lambda, F2 = s^2/Lambda, bilinear transform."""
    k = 2 * fs_hz
    a0 = k * k + 2 * zeta * w * k + w * w
    a = np.array([1.0, (2 * w * w - 2 * k * k) / a0, (k * k - 2 * zeta * w * k + w * w) / a0])
    f0 = np.array([1.0, 2.0, 1.0]) / a0
    f1 = np.array([k, 0.0, -k]) / a0
    f2 = np.array([k * k, -2 * k * k, k * k]) / a0
    return (f0, a), (f1, a), (f2, a)


def regressors(a_s: np.ndarray, a_u: np.ndarray, K: float, fs_hz: float, w: float, zeta: float):
    """(phi (n, 2), y (n,)) per run of valid samples (filters restarted after each gap)."""
    from scipy.signal import lfilter

    (b0, a), (b1, _), (b2, _) = lambda_filters(fs_hz, w, zeta)
    n = a_s.size
    phi = np.full((n, 2), np.nan)
    y = np.full(n, np.nan)
    valid = ~np.isnan(a_s) & ~np.isnan(a_u)
    for s, e in true_runs(valid):
        d = a_u[s:e] - a_s[s:e]
        phi[s:e, 0] = lfilter(b2, a, a_s[s:e])
        phi[s:e, 1] = -lfilter(b1, a, d)
        y[s:e] = K * lfilter(b0, a, d)
    return phi, y


def weighted_sums(x: np.ndarray, lam: float) -> np.ndarray:
    """``S_k = sum_{i<=k} lam^(k-i) x_i`` along axis 0 (NaN rows contribute nothing)."""
    from scipy.signal import lfilter

    x = np.where(np.isnan(x), 0.0, x)
    return lfilter([1.0], [1.0, -lam], x, axis=0)


def rls_vectorized(phi: np.ndarray, y: np.ndarray, lam: float, theta0: np.ndarray, p0: float):
    """RLS estimates at every step (see the module docstring), shape (n, 2)."""
    ok = ~np.isnan(y) & ~np.isnan(phi).any(axis=1)
    phi0 = np.where(ok[:, None], phi, 0.0)
    y0 = np.where(ok, y, 0.0)
    R = weighted_sums(np.stack([phi0[:, 0] ** 2, phi0[:, 0] * phi0[:, 1], phi0[:, 1] ** 2], axis=1), lam)
    r = weighted_sums(phi0 * y0[:, None], lam)
    decay = lam ** np.arange(1, len(y) + 1)
    reg = decay / p0
    a11, a12, a22 = R[:, 0] + reg, R[:, 1], R[:, 2] + reg
    b1, b2 = r[:, 0] + reg * theta0[0], r[:, 1] + reg * theta0[1]
    det = a11 * a22 - a12 * a12
    th = np.stack([(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det], axis=1)
    cov = np.stack([a22 / det, a11 / det], axis=1)  # diagonal of P_k
    return th, cov, np.cumsum(ok)


def rls_recursive(phi: np.ndarray, y: np.ndarray, lam: float, theta0: np.ndarray, p0: float) -> np.ndarray:
    """Textbook RLS one step at a time (reference for :func:`rls_vectorized`)."""
    th = theta0.astype(float).copy()
    P = np.eye(2) * p0
    out = np.empty((len(y), 2))
    for k in range(len(y)):
        if not (np.isnan(y[k]) or np.isnan(phi[k]).any()):
            f = phi[k]
            g = P @ f / (lam + f @ P @ f)
            th = th + g * (y[k] - f @ th)
            P = (P - np.outer(g, f @ P)) / lam
        else:
            P = P / lam
        out[k] = th
    return out


def rtls_vectorized(phi: np.ndarray, y: np.ndarray, lam: float, scale: np.ndarray):
    ok = ~np.isnan(y) & ~np.isnan(phi).any(axis=1)
    z = np.where(ok[:, None], np.column_stack([phi, y]) / scale, 0.0)
    pairs = [(i, j) for i in range(3) for j in range(i, 3)]
    W = weighted_sums(np.stack([z[:, i] * z[:, j] for i, j in pairs], axis=1), lam)
    M = np.zeros((len(y), 3, 3))
    for c, (i, j) in enumerate(pairs):
        M[:, i, j] = W[:, c]
        M[:, j, i] = W[:, c]
    _, vec = np.linalg.eigh(M + 1e-12 * np.eye(3))
    v = vec[:, :, 0] / scale  # back to unscaled coordinates
    with np.errstate(divide="ignore", invalid="ignore"):  # rows before any data
        th = -v[:, :2] / v[:, 2:3]
    return th, np.cumsum(ok)


def _solve_rls(R: np.ndarray, r: np.ndarray) -> np.ndarray:
    return np.linalg.solve(R, r)


def _solve_rtls(M: np.ndarray, scale: np.ndarray) -> np.ndarray:
    _, vec = np.linalg.eigh(M + 1e-12 * np.eye(3))
    v = vec[:, 0] / scale
    return -v[:2] / v[2]


def jackknife_sd(phi: np.ndarray, y: np.ndarray, kind: str, scale: np.ndarray | None = None,
                 blocks: int = JACKKNIFE_BLOCKS) -> float:
    """Delete-a-block jackknife standard deviation of the final (unforgotten) mass estimate."""
    ok = ~np.isnan(y) & ~np.isnan(phi).any(axis=1)
    idx = np.flatnonzero(ok)
    if idx.size < 10 * blocks:
        return float("nan")
    group = np.minimum((np.arange(idx.size) * blocks) // idx.size, blocks - 1)
    if kind == "rls":
        z = np.column_stack([phi[idx], y[idx]])
    else:
        z = np.column_stack([phi[idx], y[idx]]) / scale
    parts = np.stack([z[group == b].T @ z[group == b] for b in range(blocks)])
    total = parts.sum(axis=0)
    est = []
    for b in range(blocks):
        Mb = total - parts[b]
        try:
            th = _solve_rls(Mb[:2, :2], Mb[:2, 2]) if kind == "rls" else _solve_rtls(Mb, scale)
        except np.linalg.LinAlgError:
            return float("nan")
        est.append(th[0])
    return jackknife_std(np.asarray(est))


@dataclass
class RegressorEstimator:
    geometry: RideGeometry
    kind: str = "rls"  # or "rtls"
    w_radps: float = 9.0  # the Lambda filter's natural frequency
    zeta: float = 0.7
    forgetting: float = 1.0
    mass0_kg: float = DEFAULT_PRIOR.mass_mean
    damping0_nspm: float = DEFAULT_PRIOR.damping_mean
    p0: float = 1e6
    report_s: float = 1.0
    scale_s: float = 10.0
    min_excitation: float = 0.05

    def run(self, t: np.ndarray, a_u: np.ndarray, a_s: np.ndarray, fs_hz: float,
            exclude: np.ndarray | None = None) -> EstimateResult:
        phi, y = regressors(a_s, a_u, self.geometry.K, fs_hz, self.w_radps, self.zeta)
        if exclude is not None:  # filtered through, left out of the sums
            phi[exclude] = np.nan
            y[exclude] = np.nan
        if self.kind == "rls":
            th, cov, n_ok = rls_vectorized(phi, y, self.forgetting, np.array([self.mass0_kg, self.damping0_nspm]), self.p0)
        else:
            z = np.column_stack([phi, y])
            first = z[~np.isnan(z).any(axis=1)][: int(self.scale_s * fs_hz)]  # the first valid seconds
            scale = np.sqrt(np.mean(first ** 2, axis=0)) if first.size else np.ones(3)
            scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
            th, n_ok = rtls_vectorized(phi, y, self.forgetting, scale)
            cov = None
        idx = TraceRecorder(fs_hz, self.report_s).ends(len(t))
        idx = idx[n_ok[idx] >= 50]
        m, c = th[idx, 0], th[idx, 1]
        resid = y - np.einsum("ij,ij->i", phi, th)
        sigma2 = np.nanmean(resid ** 2) if np.isfinite(resid).any() else np.nan
        sd = np.sqrt(np.abs(cov[idx, 0]) * sigma2) if cov is not None else np.full(idx.size, np.nan)
        excitation = float(np.sqrt(np.nanmean(a_u ** 2))) if np.isfinite(a_u).any() else 0.0
        notes = [f"Lambda: w = {self.w_radps:g} rad/s, zeta = {self.zeta:g}; forgetting {self.forgetting:g}"]
        res = EstimateResult(name=self.kind, quantity="sprung_mass", trace_t=t[idx], trace_value=m, trace_std=sd,
                             excitation=excitation, notes=notes)
        if m.size == 0 or excitation < self.min_excitation:
            res.insufficient_excitation = True
            res.flag(Flag.INSUFFICIENT_EXCITATION, "insufficient excitation: no estimate")
            return res
        value = float(m[-1])
        jk = jackknife_sd(phi, y, self.kind, None if self.kind == "rls" else scale) if self.forgetting == 1.0 \
            else float("nan")
        std = jk if np.isfinite(jk) else (float(sd[-1]) if np.isfinite(sd[-1]) else None)
        if std is not None and np.isfinite(sd[-1]):
            std = max(std, float(sd[-1]))
        res.value, res.std = value, std
        if np.isfinite(jk):
            res.notes.append(f"std by a {JACKKNIFE_BLOCKS}-block jackknife: {jk:.1f} kg"
                             + (f" (the white-noise covariance says {sd[-1]:.1f})" if np.isfinite(sd[-1]) else ""))
        res.converged, res.time_to_converge_s = converged_flag(t[idx], m), time_to_stay_within(t[idx], m, value)
        res.extras, res.final_extras = {"damping": c}, {"damping_nspm": float(c[-1])}
        return res
