"""Exact maximum likelihood on the base-excitation model, over a parameter grid (the reference
for PC-ML: the same likelihood without polynomial truncation; ALGORITHMS.md section 2).

For every ``(m, C)`` of a grid the model (2nd or 4th order) is discretised (first-order hold,
``models/discretize.py``)
and run on the measured inputs - all grid points at once, one time step at a time, so the
estimator stays recursive - and the squared output error is accumulated:
``J_k(m, C) = sum_{t<=k} (y_t - yhat_t(m, C))^2``.  The estimate at each report time is the
joint minimum of the quadratic through the grid argmin's 3 x 3 neighbourhood (``_refine``); a
second pass on a finer grid around the first pass's answer gives the final value.  Where the fine grid's minimum lies on
its edge it is moved there and run again (at most ``FINE_SHIFTS`` times), so a damping beyond
the prior's range is followed, not clipped: the damping is a nuisance the prior only guesses
(the light-truck preset's prior stopped at 23,000 N s/m below its own 25,500, and exact ML gave
no estimate on 4 of 13 randomised light trucks), and a note says so.  The mass stays inside the
prior: a minimum on the prior's mass edge gives no estimate, as before.  Standard deviation
from the fitted curvature, ``var(m) = 2 sigma^2 / d2J/dm2`` with ``sigma^2 = J_min / (k - 2)``,
or, when larger (coloured residuals make the curvature's several times too small), a
delete-a-block jackknife over ``JACKKNIFE_BLOCKS`` contiguous blocks of the trip on the fine
grid's costs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..models.base_excitation import MODELS, RideGeometry
from ..models.discretize import foh
from .base import JACKKNIFE_BLOCKS, EstimateResult, Prior, TraceRecorder, jackknife_std, sprung_result


FINE_SHIFTS = 4  # at most this many moves of the fine grid after a minimum on its edge


def _discretize_many(mats, dt: float):
    """Stacked first-order-hold models: ``xi+ = Ad xi + Bd u``, ``yhat = C xi + D u``."""
    A = np.stack([m[0] for m in mats])
    B = np.stack([m[1] for m in mats])
    C = np.stack([m[2][0] for m in mats])
    Ad, Bd, G1 = foh(A, B, dt)
    return Ad, Bd, C, np.einsum("gi,gij->gj", C, G1)


@dataclass
class ExactMlEstimator:
    geometry: RideGeometry
    prior: Prior = Prior()
    order: int = 2
    n_mass: int = 41
    n_damping: int = 21
    report_s: float = 1.0
    settle_s: float = 2.0
    min_excitation: float = 0.05
    max_relative_std: float = 0.25

    def _costs(self, masses, dampings, t, u, y, fs_hz, report, exclude=None, blocks: int = 0,
               block_costs: list | None = None):
        """Costs of every grid point; with ``blocks``, each block's share is appended to ``block_costs``."""
        model = MODELS[self.order]
        mm, cc = [a.ravel() for a in np.meshgrid(masses, dampings, indexing="ij")]
        Ad, Bd, C, D = _discretize_many([model(self.geometry, m, c) for m, c in zip(mm, cc)], 1.0 / fs_hz)
        G, ns = Ad.shape[0], Ad.shape[1]
        valid = ~np.isnan(y) & ~np.isnan(u).any(axis=1)
        counted = valid if exclude is None else valid & ~exclude
        settle = int(self.settle_s * fs_hz)
        J = np.zeros(G)
        Jb = np.zeros((max(blocks, 1), G))  # the same cost per contiguous block of the trip (jackknife)
        blk = (np.arange(len(t)) * max(blocks, 1)) // max(len(t), 1)
        n_used = 0
        x = np.zeros((G, ns))
        run_len = 0
        trace = TraceRecorder(fs_hz, self.report_s)
        out_t, out_J, out_n = [], [], []
        AdT = np.transpose(Ad, (0, 2, 1))
        for k in range(len(t)):
            if not valid[k]:
                x[:] = 0.0
                run_len = 0
            else:
                yhat = np.einsum("gi,gi->g", C, x) + D @ u[k]
                if run_len >= settle and counted[k]:
                    e = y[k] - yhat
                    e2 = e * e
                    J += e2
                    if blocks:
                        Jb[blk[k]] += e2
                    n_used += 1
                x = np.einsum("gi,gij->gj", x, AdT) + Bd @ u[k]
                run_len += 1
            if report and trace.due(k) and n_used >= 50:
                out_t.append(t[k])
                out_J.append(J.copy())
                out_n.append(n_used)
        if blocks and block_costs is not None:
            block_costs.extend(Jb)
        return J, n_used, out_t, out_J, out_n

    def cost_at(self, mass_kg: float, damping_nspm: float, t, u, y, fs_hz: float, exclude=None) -> float:
        """``_costs`` at one point: the same recursion (a zero state at the start of each run of
        valid samples, ``settle_s`` left out of each run, excluded samples propagated but not
        counted) as each input's transfer function ``C (zI - Ad)^-1 Bd + D`` through
        scipy.signal.lfilter, run by run: 150-200x faster than ``_costs`` stepping one point in
        Python (20 000 samples: 6-8 ms against 1.2 s, measured once the first call has imported
        scipy.signal)."""
        from scipy.signal import lfilter, ss2tf

        Ad, Bd, C, D = (a[0] for a in _discretize_many([MODELS[self.order](self.geometry, mass_kg, damping_nspm)],
                                                        1.0 / fs_hz))
        u = np.asarray(u, float).reshape(len(t), -1)
        y = np.asarray(y, float)
        tfs = [ss2tf(Ad, Bd, C[None, :], D[None, :], input=j) for j in range(Bd.shape[1])]
        valid = ~np.isnan(y) & ~np.isnan(u).any(axis=1)
        counted = valid if exclude is None else valid & ~np.asarray(exclude, bool)
        settle = int(self.settle_s * fs_hz)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], valid.astype(np.int8), [0]])))
        J = 0.0
        for a, b in zip(edges[::2], edges[1::2]):
            yhat = sum(lfilter(num[0], den, u[a:b, j]) for j, (num, den) in enumerate(tfs))
            use = counted[a:b].copy()
            use[:settle] = False
            e = y[a:b][use] - yhat[use]
            J += float(e @ e)
        return J

    def run(self, t: np.ndarray, u: np.ndarray, y: np.ndarray, fs_hz: float,
            exclude: np.ndarray | None = None) -> EstimateResult:
        name = "exact_ml" if self.order == 2 else "exact_ml_pitch"
        p = self.prior
        u = np.asarray(u, float).reshape(len(t), -1)
        masses = np.linspace(p.mass_mean - p.mass_spread, p.mass_mean + p.mass_spread, self.n_mass)
        damps = np.linspace(p.damping_mean - p.damping_spread, p.damping_mean + p.damping_spread, self.n_damping)
        _, n_used, tr_t, tr_J, tr_n = self._costs(masses, damps, t, u, y, fs_hz, report=True, exclude=exclude)
        tr_m, tr_c, tr_sd = [], [], []
        for J, n in zip(tr_J, tr_n):
            m, c, sd = _refine(J.reshape(self.n_mass, self.n_damping), masses, damps, n)
            tr_m.append(m)
            tr_c.append(c)
            tr_sd.append(sd)
        notes = [f"grid {self.n_mass} x {self.n_damping}, model order {self.order}"]
        if tr_m:  # second pass: a finer grid around the answer, moved on while its best lies on an edge
            dm, dc = masses[1] - masses[0], damps[1] - damps[0]
            cm, cc = tr_m[-1], tr_c[-1]
            lo_m, hi_m, tol = masses[0], masses[-1], 1e-9 * masses[-1]
            for shift in range(FINE_SHIFTS + 1):
                fm = np.linspace(cm - 2 * dm, cm + 2 * dm, 21)
                fm = fm[(fm >= lo_m - tol) & (fm <= hi_m + tol)]  # the mass stays inside the prior
                fc = np.linspace(max(cc - 2 * dc, 1.0), cc + 2 * dc, 11)
                parts: list = []
                J, n_used, _, _, _ = self._costs(fm, fc, t, u, y, fs_hz, report=False, exclude=exclude,
                                                 blocks=JACKKNIFE_BLOCKS, block_costs=parts)
                i, j = np.unravel_index(int(np.argmin(J)), (fm.size, fc.size))
                on_edge = ((i == fm.size - 1 and fm[-1] < hi_m - tol) or (i == 0 and fm[0] > lo_m + tol)
                           or j == fc.size - 1 or (j == 0 and fc[0] > 1.0))
                if not on_edge or shift == FINE_SHIFTS:
                    break
                cm, cc = float(fm[i]), float(fc[j])
            m, c, sd = _refine(J.reshape(fm.size, fc.size), fm, fc, n_used)
            leave = [_refine((J - Jb).reshape(fm.size, fc.size), fm, fc, n_used)[0] for Jb in parts]
            jk = jackknife_std(np.asarray(leave))
            notes.append("refined on a 21 x 11 grid" + (f", moved {shift} time(s) after its minimum" if shift else ""))
            if c > damps[-1]:
                notes.append(f"the likelihood's best damping ({c:.0f} N s/m) lies beyond the prior's "
                             f"{damps[0]:.0f}-{damps[-1]:.0f} N s/m: widen vehicle.prior")
            if np.isfinite(jk) and np.isfinite(sd) and jk > sd:  # no curvature: the minimum is at the grid's edge
                notes.append(f"std by a {JACKKNIFE_BLOCKS}-block jackknife: {jk:.1f} kg (the curvature says {sd:.1f})")
                sd = jk
            tr_m[-1], tr_c[-1], tr_sd[-1] = m, c, sd
        trace = TraceRecorder(fs_hz, self.report_s)
        for point in zip(tr_t, tr_m, tr_sd, tr_c):
            trace.add(*point[:3], damping=point[3])
        valid = ~np.isnan(u).any(axis=1)
        excitation = float(np.sqrt(np.nanmean(u[valid, 0] ** 2))) if valid.any() else 0.0
        return sprung_result(name, trace, excitation, self.min_excitation, self.max_relative_std, notes)

def _refine(J: np.ndarray, masses: np.ndarray, damps: np.ndarray, n: int) -> tuple[float, float, float]:
    """``(mass, damping, std)`` at the cost grid's minimum: the minimum of the quadratic through
    the argmin's 3 x 3 neighbourhood (the joint one: mass and damping correlate, and a parabola
    along the grid's damping column put the mass where that column happened to lie, which moved
    the answer by up to a point with the damping grid's spacing), or along each axis where the
    neighbourhood has no joint minimum or it lies more than two cells away; the std from the
    curvature along the mass, ``2 sigma^2 / d2J/dm2``."""
    i, j = np.unravel_index(int(np.argmin(J)), J.shape)
    m, c = float(masses[i]), float(damps[j])
    sd = float("nan")
    inner_m, inner_c = 0 < i < masses.size - 1, 0 < j < damps.size - 1
    if inner_m:
        y0, y1, y2 = J[i - 1, j], J[i, j], J[i + 1, j]
        h = masses[1] - masses[0]
        curv = (y0 - 2 * y1 + y2) / h ** 2
        if curv > 0:
            m = float(masses[i] + 0.5 * h * (y0 - y2) / (y0 - 2 * y1 + y2))
            sigma2 = max(J[i, j], 0.0) / max(n - 2, 1)
            sd = float(np.sqrt(2 * sigma2 / curv))
    if inner_c:
        y0, y1, y2 = J[i, j - 1], J[i, j], J[i, j + 1]
        if y0 - 2 * y1 + y2 > 0:
            c = float(damps[j] + 0.5 * (damps[1] - damps[0]) * (y0 - y2) / (y0 - 2 * y1 + y2))
    if inner_m and inner_c:  # the joint minimum, in cell units from (i, j)
        hmm = J[i - 1, j] - 2 * J[i, j] + J[i + 1, j]
        hcc = J[i, j - 1] - 2 * J[i, j] + J[i, j + 1]
        hmc = 0.25 * (J[i + 1, j + 1] - J[i + 1, j - 1] - J[i - 1, j + 1] + J[i - 1, j - 1])
        gm, gc = 0.5 * (J[i + 1, j] - J[i - 1, j]), 0.5 * (J[i, j + 1] - J[i, j - 1])
        det = hmm * hcc - hmc * hmc
        if hmm > 0 and det > 0:
            step_m = -(hcc * gm - hmc * gc) / det
            step_c = -(hmm * gc - hmc * gm) / det
            if abs(step_m) <= 2.0 and abs(step_c) <= 2.0:
                m = float(masses[i] + step_m * (masses[1] - masses[0]))
                c = float(damps[j] + step_c * (damps[1] - damps[0]))
    return m, c, sd
