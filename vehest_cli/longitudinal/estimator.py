"""Recursive least squares on the total mass with forgetting, and its uncertainty
(Randon et al., section 4.3; ALGORITHMS.md section 5), made "self-aware" (the paper's future
work): a standard deviation and 95 % interval on every estimate, and flags when data and
model disagree.

On the selected samples, with forgetting ``lambda`` (``memory_s`` of selected driving)::

    M_k = lambda M_{k-1} + z_k z_k^T,     m_k = p_a^T M_k p_f / p_a^T M_k p_a

(the scalar RLS with forgetting from a flat start is exactly this weighted least squares).
Variance of ``m_k``, three parts:

* noise: ``sigma_e^2 sum lambda^2(k-i) a_i^2 / (sum lambda^(k-i) a_i^2)^2`` with the weighted
  residual variance, times an inflation for the autocorrelation of ``a_i e_i`` (prewhitened
  Newey-West, ``hac_lag_s``): filtered 10 Hz residuals are far from white, and ignoring that
  made the interval several times too narrow;
* force-model parameters: ``g^T Sigma_theta g`` with ``g = dm/dtheta`` by central
  differences through ``M`` (physical model: the configured spreads of efficiency x torque
  gain, rotating mass, CdA, C_rr);
* model error measured in calibration (leave-one-trip-out), ``(model_rel_sd m)^2``.

A constant force error (the rolling resistance's, a constant drag's, an accelerometer offset's
``m g delta_alpha``: together most of the physical model's error) can be estimated with the mass
instead of assumed away (``offset_ridge``, vehest's, not the paper's): the model becomes
``m a = f + c`` with ``c`` a constant of the trip under a Gaussian prior, a ridge of ``lambda``
samples, ``lambda = sigma_e^2 inflation / sigma_c^2``.  Eliminating ``c`` replaces each
coefficient vector ``p`` by ``p - (p^T M q / (q^T M q + lambda)) q`` (``q`` picks the constant
component), so every formula above holds with the centred vectors: the mass comes from how force
and acceleration vary together, and the sensitivities to the rolling resistance and the
constant drag (their variance terms) shrink by ``lambda / (sum w + lambda)``.  ``lambda = 0``:
an unknown intercept; ``None``: the paper's fixed force model.

Flags: too little selected driving (no number), interval too wide (no number), drift (the
first and second half of the selected data disagree beyond 3 sigma of their noise), model
mismatch (residual rms beyond ``max_residual_ratio`` of ``m rms(a)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..estimators.base import EstimateResult, TraceRecorder, converged_flag, time_to_stay_within
from ..flags import Flag
from .force_model import COMPONENTS, ForceModel, mass_from_sums

ONE = COMPONENTS.index("one")


@dataclass
class LongitudinalEstimator:
    model: ForceModel
    memory_s: float | None = 600.0  # of selected driving; None: no forgetting
    report_s: float = 5.0
    hac_lag_s: float = 10.0
    min_selected_s: float = 60.0
    max_relative_std: float = 0.25
    max_residual_ratio: float = 0.6
    drift_sigma: float = 3.0
    name: str = "longitudinal"
    offset_ridge: float | None = None  # samples; None: no constant force estimated (the paper's model)

    def centred(self, M: np.ndarray, p_a: np.ndarray, p_f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(p_a, p_f)`` with the constant force eliminated (the module's docstring); unchanged
        without ``offset_ridge`` or without the constant component in ``M``."""
        if self.offset_ridge is None:
            return p_a, p_f
        s11 = M[ONE, ONE] + self.offset_ridge
        if not s11 > 0:
            return p_a, p_f
        q = np.zeros_like(p_a)
        q[ONE] = 1.0
        return p_a - (p_a @ M[:, ONE]) / s11 * q, p_f - (p_f @ M[:, ONE]) / s11 * q

    def mass(self, M: np.ndarray, p_a: np.ndarray, p_f: np.ndarray) -> float:
        return mass_from_sums(M, *self.centred(M, p_a, p_f))

    def run(self, t: np.ndarray, z: np.ndarray, fs_hz: float, exclude: np.ndarray | None = None) -> EstimateResult:
        """``z``: force-model components (n, k) on the selected samples' grid; ``exclude``:
        samples the selection rules leave out (the same argument as the sprung estimators')."""
        keep = np.isfinite(z).all(axis=1)
        if exclude is not None:
            keep &= ~exclude
        idx = np.flatnonzero(keep)
        lam = 1.0 if self.memory_s is None else 1.0 - 1.0 / (self.memory_s * fs_hz)
        p_a, p_f = self.model.coefficients()
        notes = [f"force model: {self.model.kind} ({self.model.source})"] + list(self.model.notes)
        trace = TraceRecorder(fs_hz, self.report_s)
        M = np.zeros((z.shape[1],) * 2)
        M2 = np.zeros_like(M)
        W1 = 0.0
        zs = z[idx]
        ends = trace.ends(t.size, partial=True) + 1
        bounds = np.searchsorted(idx, ends)
        start = 0
        infl = 1.0
        for k_end, end in zip(ends, bounds):
            end = int(end)
            if end > start:
                nb = end - start
                w = lam ** np.arange(nb - 1, -1, -1)
                zb = zs[start:end]
                M = lam ** nb * M + (zb * w[:, None]).T @ zb
                M2 = lam ** (2 * nb) * M2 + (zb * (w * w)[:, None]).T @ zb
                W1 = lam ** nb * W1 + w.sum()
                start = end
            if start == 0 or start / fs_hz < min(self.min_selected_s, 30.0):
                continue
            ca, cf = self.centred(M, p_a, p_f)
            m = mass_from_sums(M, ca, cf)
            if len(trace) % 6 == 0:  # the autocorrelation inflation every 6th report (30 s)
                infl = self._inflation(zs[:start], idx[:start], m, ca, cf, fs_hz, lam)
            sd = np.sqrt(self._noise_var(M, M2, W1, m, ca, cf) * infl + self._model_var(M, m))
            trace.add(t[k_end - 1], m, sd)
        tr_t, tr_m, tr_sd, _ = trace.arrays()
        sel_s = idx.size / fs_hz
        details: dict = {"selected_s": sel_s}
        res = EstimateResult(name=self.name, quantity="total_mass", trace_t=tr_t, trace_value=tr_m, trace_std=tr_sd,
                             notes=notes, details=details)
        if idx.size == 0 or sel_s < self.min_selected_s:
            res.insufficient_excitation = True
            res.flag(Flag.TOO_LITTLE_DATA, f"too little valid driving: {sel_s:.0f} s selected, needs "
                     f"{self.min_selected_s:g} s (min_selected_s); no estimate")
            return res
        ca, cf = self.centred(M, p_a, p_f)
        m = mass_from_sums(M, ca, cf)
        infl = self._inflation(zs, idx, m, ca, cf, fs_hz, lam)
        noise_var = self._noise_var(M, M2, W1, m, ca, cf) * infl
        theta_var, model_var = self._model_var(M, m, split=True)
        std = float(np.sqrt(noise_var + theta_var + model_var))
        tr_m[-1], tr_sd[-1] = m, std
        a = zs @ p_a
        excitation = float(np.sqrt(np.mean(a ** 2)))
        resid = zs @ cf - m * (zs @ ca)
        ratio = float(np.sqrt(np.mean(resid ** 2)) / (abs(m) * excitation)) if excitation > 0 else float("inf")
        details.update({
            "interval_95_kg": [m - 1.96 * std, m + 1.96 * std],
            "uncertainty_kg": {"noise": float(np.sqrt(noise_var)), "force_model": float(np.sqrt(theta_var)),
                               "calibration": float(np.sqrt(model_var)), "autocorrelation_inflation": float(infl)},
            "residual_ratio": ratio})
        if self.offset_ridge is not None and M[ONE, ONE] + self.offset_ridge > 0:
            # -c = sum(f - m a) / (sum w + lambda): a resistance the model did not know (+) or too much of (-)
            extra = (p_f @ M[:, ONE] - m * (p_a @ M[:, ONE])) / (M[ONE, ONE] + self.offset_ridge)
            details["constant_force"] = {"extra_resistance_n": float(extra), "ridge_samples": float(self.offset_ridge)}
        limit = self.max_residual_ratio
        if self.model.expected_residual_ratio is not None:
            limit = max(limit, 2.0 * self.model.expected_residual_ratio)
        if ratio > limit:
            res.flag(Flag.MODEL_MISMATCH, f"data and model disagree: residual rms is {ratio:.2f} of m rms(a) "
                     f"(limit {limit:.2f})")
        half = idx.size // 2
        if half >= 10 * fs_hz:
            m1, v1 = self._batch(zs[:half], idx[:half], p_a, p_f, fs_hz)
            m2, v2 = self._batch(zs[half:], idx[half:], p_a, p_f, fs_hz)
            zscore = abs(m1 - m2) / np.sqrt(v1 + v2) if v1 + v2 > 0 else 0.0
            details["halves_kg"] = [m1, m2]
            if zscore > self.drift_sigma and abs(m1 - m2) > 0.03 * abs(m):
                res.flag(Flag.DRIFT, f"the estimate drifts across the trip: {m1:.0f} kg on the first half of the selected "
                             f"data, {m2:.0f} kg on the second ({zscore:.1f} sigma)")
        poor = not np.isfinite(std) or std > self.max_relative_std * abs(m)
        if poor:
            res.flag(Flag.INTERVAL_TOO_WIDE, f"relative std {std / abs(m):.2f} beyond {self.max_relative_std:g}: "
                     "no estimate")
        res.value, res.std = (None, None) if poor else (m, std)
        res.converged = (not poor) and converged_flag(tr_t, tr_m)
        res.time_to_converge_s = None if poor else time_to_stay_within(tr_t, tr_m, m)
        res.excitation, res.insufficient_excitation = excitation, poor
        res.final_extras = {"interval_low_kg": m - 1.96 * std, "interval_high_kg": m + 1.96 * std, "selected_s": sel_s}
        return res

    def ridge_for(self, z: np.ndarray, keep: np.ndarray, fs_hz: float, sd_n_per_kg: float, sd_n: float
                  ) -> float | None:
        """``lambda = sigma_e^2 inflation / sigma_c^2`` for a constant force of prior std
        ``sigma_c = hypot(m sd_n_per_kg, sd_n)`` [N] (a rolling resistance's or an offset's part
        grows with the mass), with ``m``, ``sigma_e`` and the autocorrelation inflation (of
        ``a e``, an approximation for the mean of ``e``) of the fixed model's fit on the selected
        samples ``keep``; ``None`` when nothing is to be estimated."""
        idx = np.flatnonzero(keep & np.isfinite(z).all(axis=1))
        if idx.size < 3 or not (sd_n_per_kg > 0 or sd_n > 0):
            return None
        zs = z[idx]
        p_a, p_f = self.model.coefficients()
        M = zs.T @ zs
        m = mass_from_sums(M, p_a, p_f)
        if not np.isfinite(m):
            return None
        resid = zs @ p_f - m * (zs @ p_a)
        sigma2 = float(np.mean(resid ** 2))
        sd_c2 = (m * sd_n_per_kg) ** 2 + sd_n ** 2
        if not sd_c2 > 0:
            return None
        return sigma2 * self._inflation(zs, idx, m, p_a, p_f, fs_hz, 1.0) / sd_c2

    # -- variance parts --------------------------------------------------------------------
    @staticmethod
    def _noise_var(M, M2, W1, m, p_a, p_f) -> float:
        saa = p_a @ M @ p_a
        if saa <= 0 or W1 <= 1:
            return float("nan")
        rss = p_f @ M @ p_f - 2 * m * (p_a @ M @ p_f) + m * m * saa
        sigma2 = max(rss, 0.0) / W1
        return float(sigma2 * (p_a @ M2 @ p_a) / saa ** 2)

    def _model_var(self, M, m, split: bool = False):
        th = self.model.theta
        theta_var = 0.0
        cov = self.model.theta_cov
        if cov is not None:
            g = np.zeros(th.size)
            for j in np.flatnonzero(np.diag(cov) > 0):
                h = 1e-4 * max(abs(th[j]), np.sqrt(cov[j, j]))
                tp, tm = th.copy(), th.copy()
                tp[j] += h
                tm[j] -= h
                g[j] = (self.mass(M, *self.model.coefficients(tp)) - self.mass(M, *self.model.coefficients(tm))) / (2 * h)
            theta_var = float(g @ cov @ g)
        model_var = float((self.model.model_rel_sd * m) ** 2)
        return (theta_var, model_var) if split else theta_var + model_var

    def _inflation(self, zs, idx, m, p_a, p_f, fs_hz, lam) -> float:
        """Long-run variance of ``w = a e`` over its white-noise value, by the prewhitened
        Newey-West estimator (Andrews and Monahan, Econometrica 1992): fit an AR(1) to ``w``,
        Bartlett-kernel HAC (``hac_lag_s``) on its innovations, recolour by ``1/(1 - phi)^2``.
        Plain Newey-West covered 87 % instead of 95 % on AR(1) residuals with a 3 s
        correlation time (``tests/test_longitudinal.py``).  Lags only within contiguous
        selected runs; only the samples the forgetting still weighs."""
        if lam < 1.0:
            keep_n = int(3 / (1 - lam))
            zs, idx = zs[-keep_n:], idx[-keep_n:]
        a = zs @ p_a
        w = a * (zs @ p_f - m * a)
        s0 = float(w @ w)
        if s0 <= 0 or w.size < 3:
            return 1.0
        next_ok = (idx[1:] - idx[:-1]) == 1
        prev, cur = w[:-1][next_ok], w[1:][next_ok]
        phi = float(np.clip(prev @ cur / (prev @ prev), -0.5, 0.995)) if prev.size and prev @ prev > 0 else 0.0
        u = w.copy()
        u[1:][next_ok] = cur - phi * prev
        L = max(1, int(round(self.hac_lag_s * fs_hz)))
        omega = float(u @ u)
        for lag in range(1, min(L, u.size - 1) + 1):
            same = (idx[lag:] - idx[:-lag]) == lag
            omega += 2 * (1 - lag / (L + 1)) * float(np.sum(u[lag:][same] * u[:-lag][same]))
        return max(1.0, omega / (1 - phi) ** 2 / s0)

    def _batch(self, zs, idx, p_a, p_f, fs_hz) -> tuple[float, float]:
        """Mass and noise variance (with inflation) of one stretch, no forgetting."""
        M = zs.T @ zs
        p_a, p_f = self.centred(M, p_a, p_f)
        m = mass_from_sums(M, p_a, p_f)
        var = self._noise_var(M, M, float(zs.shape[0]), m, p_a, p_f)
        return m, var * self._inflation(zs, idx, m, p_a, p_f, fs_hz, 1.0)
