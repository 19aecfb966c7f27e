"""Road grade for the longitudinal regression when there is no IMU, and what its error does to
the mass (issue 16).

Sources, in the order ``signals.derive`` tries them:

0. ``accel_x+altitude`` (an IMU and GNSS): the IMU's grade, whose constant offset (sensor
   bias, mounting pitch) is measured against the GNSS grade over the whole trip and removed
   (:func:`fuse_imu_gnss`): the IMU's detail, GNSS's level.
1. ``accel_x``: ``alpha = asin((LP(accel_x) - x'') / g)`` (Randon et al.; ``signals.py``).  Its
   error is the accelerometer's offset along the road (bias plus mounting pitch), constant
   over a trip: ``IMU_OFFSET_SD`` (0.03 m/s^2, i.e. 0.3 % of grade) unless measured.  On a
   car that accelerates hard it matters little; on a heavy truck, whose accelerations are a
   few hundredths of g, it is the largest error there is.
2. ``altitude`` (GNSS): the slope of altitude over distance, by a local linear fit in a
   window of ``window_m`` metres of road around each sample::

       s(t) = integral of v dt,   h(s) ~ h0 + b (s - s_i)  for |s - s_i| <= W/2,
       b = (n S_sh - S_s S_h) / (n S_ss - S_s^2),   alpha = atan(b)

   (prefix sums over the samples sorted by distance, so one pass).  The receiver's altitude
   noise ``sigma_h`` is measured from the fits' residuals (1.4826 x their median absolute
   value, on samples 1 s apart, GNSS's usual rate); a window of ``n`` independent fixes spread
   over ``W`` metres then has a slope error ``sigma_b = sigma_h sqrt(12 / n) / W`` (the
   least-squares slope's standard error), correlated over about ``W`` of road.
3. ``joint`` (neither IMU nor GNSS): the grade as an unknown of each stretch of road, estimated
   with the mass.  Over a stretch ``b`` of ``STRETCH_M`` (200 m) the grade is taken as linear
   in distance; then ``m (x'' + g sin(alpha) + g C_rr) = f`` becomes ``m x'' - f = c_b + d_b s``
   with a constant and a slope per stretch, and the mass is the least-squares slope of the
   components with each stretch's linear trend in distance removed (:func:`within_stretches`,
   the "within" or fixed-effects estimator of panel regression).  The grade's level, rolling
   resistance, a constant force error and the day's mean wind all drop out; the mass comes
   from the accelerations inside each stretch, whose residuals, correlated within a stretch,
   are allowed for by the estimator's autocorrelation inflation.  What remains unknown is the
   torque's gain, in the force model's spread.
3b. ``joint_rls``: the same two unknowns by recursive least squares with two forgetting
   factors (Vahidi, Stefanopoulou and Peng, 2005, "Recursive least squares with forgetting for
   online estimation of vehicle mass and road grade"), the published method, kept as the
   baseline: its fast-forgetting grade absorbs every slow force-model error, biasing the mass
   (16 % sd and +19 % mean on the truck benchmark against 3-6 % for ``joint``).  With ``F = T_w / r - rho CdA v^2 / 2 - (J_w / r^2 + J_e R^2) x''`` and the
   nominal mass ``M0``::

       x'' + g C_rr = theta_1 (F / M0) + theta_2 (-g),   theta_1 = M0 / M,  theta_2 = sin(alpha)

   is linear in ``theta``; each parameter has its own RLS (the other held at its latest
   value), ``theta_1`` forgetting slowly (``lam_mass``, a mass is constant) and ``theta_2``
   quickly (``lam_grade``, the road changes), updated only where the powertrain model holds
   (driving torque, no shift, no brake).  The grade it tracks is the source; its error is
   the residual's level through ``theta_2``'s covariance, correlated over the distance the
   grade's memory spans.
4. ``assume_flat``: ``alpha = 0``; the error is the road's own grade, taken as
   ``FLAT_GRADE_SD`` (1.5 %, correlated over ``FLAT_CORR_M``, 1 km, as on rolling roads).

**Honest intervals.**  With ``f = m a`` fitted by least squares, ``m = S(a f) / S(a^2)``, a grade
error ``delta`` adds ``g delta`` to ``a``; to first order the relative mass error is
``-g S(a delta) / S(a^2)``.  With ``delta`` of standard deviation ``sigma`` equal within stretches
of road of the correlation length and independent between them::

    sd(dm / m) = g sigma sqrt(sum_b (S_b a)^2) / S(a^2)

(``S_b``: the sum over the selected samples of stretch ``b``); :func:`grade_mass_rel_sd` adds
this to the estimate's variance, so a noisier grade source gives a wider interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..channels import G0

IMU_OFFSET_SD = 0.03 / G0  # rad: an accelerometer's unmeasured offset along the road (bias, mounting pitch)
TRIP_M = 1e12  # "correlated over the whole trip"
FLAT_GRADE_SD = 0.015  # rad: the grade an "assume flat" trip ignores (rolling roads)
FLAT_CORR_M = 1000.0  # m
GNSS_RATE_HZ = 1.0  # fixes per second, for the count of independent samples in a window
STRETCH_M = 200.0  # m: the stretch of road over which ``joint`` takes the grade as linear
STRETCH_GAP_S = 10.0  # s: a gap in the selected driving this long starts a new stretch
STRETCH_MIN_SAMPLES = 20  # a stretch with fewer selected samples is left out


@dataclass
class GradeEstimate:
    """A grade signal and what is known of its error."""

    alpha: np.ndarray  # rad, at the trip's rate
    source: str  # "accel_x+altitude" | "accel_x" | "altitude" | "joint" | "joint_rls" | "assumed flat"
    sd_rad: float  # sd of the error of one stretch of ``corr_m``; 0 when not modelled
    corr_m: float  # correlation length of the error along the road [m]
    note: str = ""


def fuse_imu_gnss(imu: np.ndarray, gnss: GradeEstimate, distance: np.ndarray) -> GradeEstimate:
    """The IMU's grade less its offset against the GNSS grade (the median difference where both
    are valid); the offset's remaining error, ``sd(diff) / sqrt(stretches)`` with one stretch
    per GNSS window of road, is constant over the trip."""
    ok = np.isfinite(imu) & np.isfinite(gnss.alpha)
    if ok.sum() < 100:
        return GradeEstimate(imu, "accel_x", IMU_OFFSET_SD, TRIP_M, "grade from accel_x (IMU); too little GNSS to "
                             "measure its offset")
    diff = imu[ok] - gnss.alpha[ok]
    offset = float(np.median(diff))
    stretches = max(1.0, float(np.ptp(distance[ok])) / gnss.corr_m)
    sd = float(1.4826 * np.median(np.abs(diff - offset)) / np.sqrt(stretches))
    return GradeEstimate(imu - offset, "accel_x+altitude", sd, TRIP_M,
                         f"grade from accel_x (IMU) less its offset of {100 * offset:+.2f} % of grade measured against "
                         f"GNSS altitude over {np.ptp(distance[ok]) / 1000:.1f} km (to {100 * sd:.3f} %)")


def distance_m(speed: np.ndarray, fs_hz: float) -> np.ndarray:
    """Distance along the road [m]: the running integral of the speed (gaps count as standing)."""
    v = np.where(np.isfinite(speed) & (speed > 0), speed, 0.0)
    return np.cumsum(v) / fs_hz


def grade_from_altitude(altitude: np.ndarray, speed: np.ndarray, fs_hz: float,
                        window_m: float = 400.0) -> GradeEstimate:
    """``alpha`` from GNSS altitude by local linear fits over ``window_m`` of road (see the module
    docstring); NaN where the window holds under half its length of driving or no altitude."""
    s = distance_m(speed, fs_hz)
    h = np.asarray(altitude, float)
    ok = np.isfinite(h)
    n = h.size
    alpha = np.full(n, np.nan)
    if ok.sum() < 3:
        return GradeEstimate(alpha, "altitude", float("nan"), window_m, "too few altitude samples")
    si, hi = s[ok], h[ok]
    # prefix sums over the valid samples (s is non-decreasing, so windows are index ranges)
    c1 = np.r_[0.0, np.cumsum(np.ones_like(si))]
    cs, ch = np.r_[0.0, np.cumsum(si)], np.r_[0.0, np.cumsum(hi)]
    css, csh = np.r_[0.0, np.cumsum(si * si)], np.r_[0.0, np.cumsum(si * hi)]
    lo = np.searchsorted(si, s - window_m / 2, side="left")
    up = np.searchsorted(si, s + window_m / 2, side="right")
    cnt = c1[up] - c1[lo]
    S, H = cs[up] - cs[lo], ch[up] - ch[lo]
    SS, SH = css[up] - css[lo], csh[up] - csh[lo]
    den = cnt * SS - S * S
    span = np.where(up > lo, si[np.clip(up - 1, 0, si.size - 1)] - si[np.clip(lo, 0, si.size - 1)], 0.0)
    good = (cnt >= 3) & (den > 0) & (span >= window_m / 2)
    b = np.full(n, np.nan)
    b[good] = (cnt[good] * SH[good] - S[good] * H[good]) / den[good]
    alpha = np.arctan(b)
    # altitude noise from the residuals of the fits, at about the receiver's rate
    step = max(1, int(round(fs_hz / GNSS_RATE_HZ)))
    idx = np.flatnonzero(good & ok)[::step]
    if idx.size < 10:
        return GradeEstimate(alpha, "altitude", float("nan"), window_m, "too little driving to judge the altitude")
    h0 = (H[idx] - b[idx] * S[idx]) / cnt[idx]
    resid = h[idx] - (h0 + b[idx] * s[idx])
    sigma_h = 1.4826 * float(np.median(np.abs(resid - np.median(resid))))
    v_mean = float(np.nanmean(np.where(speed > 1.0, speed, np.nan))) if np.any(speed > 1.0) else 1.0
    fixes = max(3.0, window_m / v_mean * GNSS_RATE_HZ)
    sd_b = sigma_h * np.sqrt(12.0 / fixes) / window_m
    note = (f"grade from GNSS altitude: slope over {window_m:.0f} m of road, altitude noise {sigma_h:.2f} m, "
            f"grade error about {100 * sd_b:.2f} % per {window_m:.0f} m")
    return GradeEstimate(alpha, "altitude", float(sd_b), window_m, note)


def grade_mass_rel_sd(a: np.ndarray, distance: np.ndarray, sd_rad: float, corr_m: float) -> float:
    """``sd(dm / m)`` from a grade error of ``sd_rad`` correlated over ``corr_m`` of road, for the
    selected samples' ``a`` (the regression's acceleration term) at ``distance`` [m]."""
    ok = np.isfinite(a) & np.isfinite(distance)
    if not ok.any() or not np.isfinite(sd_rad) or sd_rad <= 0:
        return 0.0
    a, d = a[ok], distance[ok]
    saa = float(np.sum(a * a))
    if saa <= 0:
        return 0.0
    block = np.floor((d - d.min()) / max(corr_m, 1.0)).astype(np.int64)
    sums = np.bincount(block, weights=a)
    return float(G0 * sd_rad * np.sqrt(np.sum(sums * sums)) / saa)


def within_stretches(z: np.ndarray, distance: np.ndarray, t: np.ndarray, keep: np.ndarray,
                     stretch_m: float = STRETCH_M, gap_s: float = STRETCH_GAP_S,
                     min_samples: int = STRETCH_MIN_SAMPLES) -> np.ndarray:
    """The components ``z`` (n, k) with each stretch's linear trend in distance removed, over the
    ``keep`` samples (NaN elsewhere): ``z_i - zbar_b - beta_b (s_i - sbar_b)``,
    ``beta_b = S_b(z (s - sbar_b)) / S_b((s - sbar_b)^2)``.  A stretch is ``stretch_m`` of road;
    a gap of ``gap_s`` between selected samples starts a new one (a stop, where the payload may
    change, never shares a stretch); stretches with under ``min_samples`` samples are left out.
    Any force that is constant or linear in distance over a stretch (grade, rolling
    resistance, a constant offset) is then invisible to the regression."""
    out = np.full(z.shape, np.nan)
    k = np.asarray(keep, bool) & np.isfinite(z).all(axis=1) & np.isfinite(distance)
    idx = np.flatnonzero(k)
    if idx.size < min_samples:
        return out
    s, ts = np.asarray(distance, float)[idx], np.asarray(t, float)[idx]
    cell = np.floor(s / max(stretch_m, 1.0))
    new = np.r_[True, (np.diff(cell) != 0) | (np.diff(ts) > gap_s)]
    blk = np.cumsum(new) - 1
    n = np.bincount(blk).astype(float)
    sc = s - (np.bincount(blk, s) / n)[blk]
    sxx = np.bincount(blk, sc * sc)[blk]
    zz = z[idx]
    res = np.empty_like(zz)
    for j in range(zz.shape[1]):
        r = zz[:, j] - (np.bincount(blk, zz[:, j]) / n)[blk]
        slope = np.bincount(blk, sc * r)[blk]
        res[:, j] = r - np.divide(slope, sxx, out=np.zeros_like(slope), where=sxx > 1e-9) * sc
    res[n[blk] < min_samples] = np.nan
    out[idx] = res
    return out


def joint_mass_grade(force_n: np.ndarray, accel: np.ndarray, speed: np.ndarray, valid: np.ndarray, fs_hz: float,
                     m0_kg: float, rolling_resistance: float, lam_mass: float = 0.9995,
                     lam_grade: float = 0.98) -> tuple[np.ndarray, np.ndarray, GradeEstimate]:
    """Decoupled two-forgetting-factor RLS of Vahidi et al. (2005) (see the module docstring):
    ``(mass trace [kg], grade trace [rad], the grade as a source)``.  ``force_n``: the tractive
    force less drag and rotating inertia; ``valid``: where to update."""
    n = accel.size
    th1, th2 = 1.0, 0.0
    p1, p2 = 1.0, 1e-2
    mass = np.full(n, np.nan)
    alpha = np.full(n, np.nan)
    resid = []
    y_all = accel + G0 * rolling_resistance
    phi1_all = force_n / m0_kg
    for k in range(n):
        if valid[k] and np.isfinite(y_all[k]) and np.isfinite(phi1_all[k]):
            y, f1, f2 = y_all[k], phi1_all[k], -G0
            e = y - th1 * f1 - th2 * f2
            resid.append(e)
            k1 = p1 * f1 / (lam_mass + f1 * f1 * p1)
            th1 += k1 * e
            p1 = (p1 - k1 * f1 * p1) / lam_mass
            e2 = y - th1 * f1 - th2 * f2
            k2 = p2 * f2 / (lam_grade + f2 * f2 * p2)
            th2 += k2 * e2
            p2 = (p2 - k2 * f2 * p2) / lam_grade
            th2 = float(np.clip(th2, -0.15, 0.15))
        if th1 > 0:
            mass[k] = m0_kg / th1
        alpha[k] = np.arcsin(th2)
    sigma_e = float(np.std(resid)) if len(resid) > 10 else float("nan")
    # the grade's error: the residual level seen through the grade's own memory
    memory = 1.0 / (1.0 - lam_grade)
    sd = sigma_e / G0 / np.sqrt(memory) if np.isfinite(sigma_e) else float("nan")
    v_mean = float(np.nanmean(np.where(speed > 1.0, speed, np.nan))) if np.any(speed > 1.0) else 1.0
    corr = max(50.0, v_mean * memory / fs_hz)
    note = (f"grade estimated with the mass (two-forgetting RLS, Vahidi et al. 2005; grade memory {memory / fs_hz:.0f} s): "
            f"no IMU or GNSS; grade error about {100 * sd:.2f} % per {corr:.0f} m")
    return mass, alpha, GradeEstimate(alpha, "joint_rls", float(sd), float(corr), note)
