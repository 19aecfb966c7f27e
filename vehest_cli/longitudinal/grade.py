"""Road grade for the longitudinal regression when there is no IMU, and what its error does to
the mass (issue 16).

Sources, in the order ``signals.derive`` tries them:

1. ``accel_x``: ``alpha = asin((LP(accel_x) - x'') / g)`` (Randon et al.; ``signals.py``).
2. ``altitude`` (GNSS): the slope of altitude over distance, by a local linear fit in a
   window of ``window_m`` metres of road around each sample::

       s(t) = integral of v dt,   h(s) ~ h0 + b (s - s_i)  for |s - s_i| <= W/2,
       b = (n S_sh - S_s S_h) / (n S_ss - S_s^2),   alpha = atan(b)

   (prefix sums over the samples sorted by distance, so one pass).  The receiver's altitude
   noise ``sigma_h`` is measured from the fits' residuals (1.4826 x their median absolute
   value, on samples 1 s apart, GNSS's usual rate); a window of ``n`` independent fixes spread
   over ``W`` metres then has a slope error ``sigma_b = sigma_h sqrt(12 / n) / W`` (the
   least-squares slope's standard error), correlated over about ``W`` of road.
3. ``assume_flat``: ``alpha = 0``; the error is the road's own grade, taken as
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

FLAT_GRADE_SD = 0.015  # rad: the grade an "assume flat" trip ignores (rolling roads)
FLAT_CORR_M = 1000.0  # m
GNSS_RATE_HZ = 1.0  # fixes per second, for the count of independent samples in a window


@dataclass
class GradeEstimate:
    """A grade signal and what is known of its error."""

    alpha: np.ndarray  # rad, at the trip's rate
    source: str  # "accel_x" | "altitude" | "assumed flat"
    sd_rad: float  # sd of the error of one stretch of ``corr_m``; 0 when not modelled
    corr_m: float  # correlation length of the error along the road [m]
    note: str = ""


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
