"""Polynomial-chaos maximum-likelihood sprung-mass estimator (Pence et al., section 3;
ALGORITHMS.md section 2).

Uniform priors ``m = mu_m + v_m xi1``, ``C = mu_c + v_c xi2``, ``xi ~ U[-1, 1]^2``.  Basis
``phi_j(xi) = P_i(xi1) P_k(xi2)`` (Legendre) with total degree ``i + k <= p``
(``N = (p+1)(p+2)/2`` terms).  Each state is expanded ``x(t, xi) = sum_j X_j(t) phi_j(xi)``;
Galerkin projection of ``x' = A(xi) x + B u`` gives the deterministic system

    X' = Abar X + Bbar u,   Abar_ij = <phi_i A(xi) phi_j> / <phi_i^2>,

the inner products under the uniform density computed by Gauss-Legendre quadrature.  The
output expands the same way, ``y(t, xi) ~ c(t) . phi(xi)`` with ``c = Cbar X``.  With Gaussian
measurement noise the negative log-likelihood up to time k is the integrated cost

    J_k(xi) = r - 2 s . phi(xi) + phi(xi)^T S phi(xi),   r = sum y^2, s = sum y c, S = sum c c^T,

updated exactly and recursively.  The estimate is the argmin of ``J_k`` over ``[-1, 1]^2``
(coarse grid, then two finer local grids).  Its standard deviation (beyond the paper) comes
from the curvature: ``cov(xi) = 2 sigma^2 H^-1`` with ``sigma^2 = J_min / (k - 2)``; it assumes
white residuals, which filtered 100 Hz data are not, so it is optimistic (several times too
small).  The final value's std is therefore the larger of that and a delete-a-block jackknife
(Künsch 1989): the sums ``r, s, S`` are kept per block of ``JACKKNIFE_BLOCKS`` contiguous blocks
of the used samples, each block left out in turn, ``m_(-b)`` minimised from the rest, and
``var(m) = (B - 1) / B sum_b (m_(-b) - mean m_(-b))^2``.

``Abar`` is discretised once (first-order hold, ``models/discretize.py``: zero-order hold's
half-sample input lag biased the estimate about 1.7 % low at 100 Hz) and run as an ordinary
linear filter; the
eigenvalues of ``Abar`` are checked at construction (a lower prior bound <= 0 can make the
expanded system unstable, and is refused).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import legendre

from ..dsp.runs import true_runs
from ..errors import ConfigError
from ..models.base_excitation import MODELS, RideGeometry
from ..models.discretize import foh
from .base import JACKKNIFE_BLOCKS, EstimateResult, Prior, TraceRecorder, jackknife_std, sprung_result


def multi_indices(p: int) -> list[tuple[int, int]]:
    return [(i, d - i) for d in range(p + 1) for i in range(d, -1, -1)]


def _legendre_table(x: np.ndarray, p: int) -> np.ndarray:
    """``P_0 .. P_p`` at ``x`` by the three-term recurrence (Bonnet):
    ``(k+1) P_{k+1} = (2k+1) x P_k - k P_{k-1}``: (n, p+1)."""
    out = np.empty((x.size, p + 1))
    out[:, 0] = 1.0
    if p >= 1:
        out[:, 1] = x
    for k in range(1, p):
        out[:, k + 1] = ((2 * k + 1) * x * out[:, k] - k * out[:, k - 1]) / (k + 1)
    return out


def basis(xi1: np.ndarray, xi2: np.ndarray, p: int) -> np.ndarray:
    """phi_j at the points: (n_points, N)."""
    xi1, xi2 = np.atleast_1d(np.asarray(xi1, float)), np.atleast_1d(np.asarray(xi2, float))
    idx = np.array(multi_indices(p))
    return _legendre_table(xi1, p)[:, idx[:, 0]] * _legendre_table(xi2, p)[:, idx[:, 1]]


def norms(p: int) -> np.ndarray:
    """<phi_j^2> under the uniform density on [-1, 1]^2."""
    return np.array([1.0 / ((2 * i + 1) * (2 * k + 1)) for i, k in multi_indices(p)])


def galerkin(model, geo: RideGeometry, prior: Prior, p: int, quad: int | None = None):
    """(Abar, Bbar, Cbar) of the expanded system."""
    q = quad or (p + 8)
    nodes, weights = legendre.leggauss(q)
    x1, x2 = np.meshgrid(nodes, nodes, indexing="ij")
    w = (np.outer(weights, weights) / 4.0).ravel()  # uniform density: weights / 2 per dimension
    x1, x2 = x1.ravel(), x2.ravel()
    phi = basis(x1, x2, p)
    N = phi.shape[1]
    mats = [model(geo, prior.mass_mean + prior.mass_spread * a, prior.damping_mean + prior.damping_spread * b)
            for a, b in zip(x1, x2)]
    A = np.stack([m[0] for m in mats])
    C = np.stack([m[2] for m in mats])
    B = mats[0][1]
    ns, ni = B.shape
    nrm = norms(p)
    Abar = np.einsum("q,qi,qj,qab->iajb", w, phi, phi, A) / nrm[:, None, None, None]
    Cbar = np.einsum("q,ql,qj,qb->ljb", w, phi, phi, C[:, 0, :]) / nrm[:, None, None]
    Bbar = np.zeros((N, ns, ni))
    Bbar[0] = B
    return Abar.reshape(N * ns, N * ns), Bbar.reshape(N * ns, ni), Cbar.reshape(N, N * ns)


def run_filter(Ad: np.ndarray, Bd: np.ndarray, u: np.ndarray, G1: np.ndarray | None = None) -> np.ndarray:
    """States of ``xi_{k+1} = Ad xi_k + Bd u_k`` from rest, returned as ``x_k = xi_k + G1 u_k``
    (the first-order-hold output map; ``G1=None`` for zero-order hold): (n, dim)."""
    n = u.shape[0]
    bu = u @ Bd.T
    out = np.empty((n, Ad.shape[0]))
    x = np.zeros(Ad.shape[0])
    AdT = Ad.T.copy()
    for k in range(n):
        out[k] = x
        x = x @ AdT + bu[k]
    if G1 is not None:
        out += u @ G1.T
    return out


class CostGrid:
    """Evaluate and minimise ``J(xi) = r - 2 s.phi + phi^T S phi`` over [-1, 1]^2."""

    def __init__(self, p: int, coarse: int = 33):
        self.p = p
        g = np.linspace(-1, 1, coarse)
        self.g1, self.g2 = [a.ravel() for a in np.meshgrid(g, g, indexing="ij")]
        self.phi = basis(self.g1, self.g2, p)
        self.step = g[1] - g[0]

    def cost(self, r, s, S, phi):
        return r - 2 * phi @ s + ((phi @ S) * phi).sum(axis=1)

    def argmin(self, r, s, S) -> tuple[float, float, float]:
        J = self.cost(r, s, S, self.phi)
        i = int(np.argmin(J))
        c1, c2, step = self.g1[i], self.g2[i], self.step
        for _ in range(2):  # two local refinements: 11 x 11 around the best point
            loc = np.linspace(-step, step, 11)
            a, b = [x.ravel() for x in np.meshgrid(np.clip(c1 + loc, -1, 1), np.clip(c2 + loc, -1, 1), indexing="ij")]
            Jl = self.cost(r, s, S, basis(a, b, self.p))
            j = int(np.argmin(Jl))
            c1, c2 = a[j], b[j]
            step = step / 5
        jmin = float(self.cost(r, s, S, basis(np.array([c1]), np.array([c2]), self.p))[0])
        return float(c1), float(c2), jmin

    def hessian(self, r, s, S, x1: float, x2: float, h: float = 1e-3) -> np.ndarray:
        pts = np.array([[x1 + h, x2], [x1 - h, x2], [x1, x2 + h], [x1, x2 - h], [x1, x2],
                        [x1 + h, x2 + h], [x1 - h, x2 - h], [x1 + h, x2 - h], [x1 - h, x2 + h]])
        J = self.cost(r, s, S, basis(pts[:, 0], pts[:, 1], self.p))
        h11 = (J[0] - 2 * J[4] + J[1]) / h ** 2
        h22 = (J[2] - 2 * J[4] + J[3]) / h ** 2
        h12 = (J[5] + J[6] - J[7] - J[8]) / (4 * h ** 2)
        return np.array([[h11, h12], [h12, h22]])


@dataclass
class PcMlEstimator:
    """Options only; ``run`` does the work (scikit-learn style)."""

    geometry: RideGeometry
    prior: Prior = Prior()
    order: int = 2  # model order: 2 or 4
    p: int = 3  # polynomial chaos order
    report_s: float = 1.0
    settle_s: float = 2.0  # skip the filter's start-up after each gap
    min_excitation: float = 0.05  # m/s^2 rms of the (filtered) unsprung input
    max_relative_std: float = 0.25
    trace: bool = True  # False: the final point only (an order search's candidates): the same value,
    # std and damping, without the minimisation at every report (40 % of a run)

    def run(self, t: np.ndarray, u: np.ndarray, y: np.ndarray, fs_hz: float,
            exclude: np.ndarray | None = None) -> EstimateResult:
        """``u``: inputs (n, 1) for order 2 ``[z_u'']``, (n, 2) for order 4 ``[z_u'', th_u'']``;
        ``y``: c.g. acceleration; all gravity-free and filtered; NaN rows are gaps.
        ``exclude``: samples the filter runs through but the cost leaves out (hard braking)."""
        self.prior.check()
        name = "pc_ml" if self.order == 2 else "pc_ml_pitch"
        model = MODELS[self.order]
        Abar, Bbar, Cbar = galerkin(model, self.geometry, self.prior, self.p)
        eig = np.linalg.eigvals(Abar)
        if eig.real.max() >= 0:
            raise ConfigError(f"{name}: the expanded system is unstable for this prior "
                              f"(max Re(eig) = {eig.real.max():.3g}); narrow the prior or raise its lower bounds")
        Ad, Bd, G1 = foh(Abar, Bbar, 1.0 / fs_hz)
        u = np.asarray(u, float).reshape(len(t), -1)
        N = Cbar.shape[0]
        valid = ~np.isnan(y) & ~np.isnan(u).any(axis=1)
        c = np.full((len(t), N), np.nan)
        settle = int(self.settle_s * fs_hz)
        for a, b in true_runs(valid):
            if b - a <= settle:
                continue
            X = run_filter(Ad, Bd, u[a:b], G1)
            seg = X @ Cbar.T
            seg[:settle] = np.nan  # transient from the unknown initial state
            c[a:b] = seg
        use = ~np.isnan(c).any(axis=1) & valid
        if exclude is not None:
            use &= ~exclude
        grid = CostGrid(self.p)
        # recursive sums, reported every report_s (and at the last sample); the same sums per
        # jackknife block of the used samples
        trace = TraceRecorder(fs_hz, self.report_s)
        r, s, S, n_used = 0.0, np.zeros(N), np.zeros((N, N)), 0
        n_total = int(use.sum())
        B = JACKKNIFE_BLOCKS
        block = np.minimum((np.cumsum(use) - 1) * B // max(n_total, 1), B - 1)
        rb, sb, Sb = np.zeros(B), np.zeros((B, N)), np.zeros((B, N, N))
        prior = self.prior
        k0 = 0
        ends = trace.ends(len(t), partial=True) + 1
        for k_end in ends:
            sel = use[k0:k_end]
            if sel.any():
                cb = c[k0:k_end][sel]
                yb = y[k0:k_end][sel]
                r += float(yb @ yb)
                s += cb.T @ yb
                S += cb.T @ cb
                n_used += int(sel.sum())
                for b in np.unique(block[k0:k_end][sel]):
                    inb = block[k0:k_end][sel] == b
                    rb[b] += float(yb[inb] @ yb[inb])
                    sb[b] += cb[inb].T @ yb[inb]
                    Sb[b] += cb[inb].T @ cb[inb]
            k0 = k_end
            if n_used < 50 or not (self.trace or k_end == ends[-1]):
                continue
            x1, x2, jmin = grid.argmin(r, s, S)
            trace.add(t[k_end - 1], prior.mass_mean + prior.mass_spread * x1,
                      self._std(grid, r, s, S, x1, x2, jmin, n_used),
                      damping=prior.damping_mean + prior.damping_spread * x2)
        excitation = float(np.sqrt(np.nanmean(u[use, 0] ** 2))) if use.any() else 0.0
        notes = [f"PC order p={self.p}, model order {self.order}"]
        jk = float("nan")
        if len(trace) and n_total >= 10 * B:
            leave = [grid.argmin(r - rb[b], s - sb[b], S - Sb[b])[0] for b in range(B)]
            jk = jackknife_std(prior.mass_mean + prior.mass_spread * np.asarray(leave))
            if np.isfinite(jk) and jk > trace.std[-1]:
                notes.append(f"std by a {B}-block jackknife: {jk:.1f} kg (the curvature says {trace.std[-1]:.1f})")
                trace.std[-1] = jk
        return sprung_result(name, trace, excitation, self.min_excitation, self.max_relative_std, notes)

    def _std(self, grid, r, s, S, x1, x2, jmin, n):
        try:
            H = grid.hessian(r, s, S, x1, x2)
            sigma2 = max(jmin, 0.0) / max(n - 2, 1)
            cov = 2 * sigma2 * np.linalg.inv(H)
            return float(self.prior.mass_spread * np.sqrt(max(cov[0, 0], 0.0)))
        except np.linalg.LinAlgError:
            return float("nan")


