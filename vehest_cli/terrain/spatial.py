"""Time to distance: the road profile resampled at constant spatial spacing (Ward and
Iagnemma, section 3; ALGORITHMS.md section 6.2).

Distance ``x(t) = int |V| dt`` (trapezoid); samples taken below ``min_speed_mps`` are dropped
(a stop collapses to a point instead of a stretch of repeated road).  Each grid point
``x_k = k dx`` (default 0.02 m) inside a moving run gets its time ``t(x_k)`` by inverting the
distance, and its height by cubic convolution on the uniformly sampled profile (Keys, IEEE
Trans. ASSP 29(6), 1981, a = -0.5: third-order accurate like a cubic spline, but four taps
per point, so all wheels are resampled at once in O(n); a scipy ``CubicSpline`` per run took
half of the classification time).  Grid points no run covers are NaN.  The time and speed
at every grid point come along, so segments and impulses can be reported in both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SpatialProfile:
    x: np.ndarray  # m, uniform spacing dx
    z: np.ndarray  # road height [m], NaN where unknown
    t: np.ndarray  # s, when the wheel was at x
    v: np.ndarray  # m/s, speed there
    dx: float


def distance(t: np.ndarray, speed: np.ndarray) -> np.ndarray:
    v = np.abs(np.nan_to_num(np.asarray(speed, float)))
    d = np.zeros(t.size)
    d[1:] = np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))
    return d


def keys_weights(u: np.ndarray) -> np.ndarray:
    """Cubic-convolution weights of the taps at offsets -1, 0, 1, 2 for fractions ``u`` in [0, 1)."""
    a = -0.5
    u2, u3 = u * u, u * u * u
    return np.stack([a * (u3 - 2 * u2 + u), (a + 2) * u3 - (a + 3) * u2 + 1,
                     -(a + 2) * u3 + (2 * a + 3) * u2 - a * u, -a * (u3 - u2)], axis=-1)


def spatial_profile(t: np.ndarray, height: np.ndarray, speed: np.ndarray, dx: float = 0.02,
                    min_speed_mps: float = 0.5) -> SpatialProfile:
    """One wheel's profile; see :func:`spatial_profiles` for several wheels at once."""
    return spatial_profiles(t, np.asarray(height, float)[:, None], speed, dx, min_speed_mps)[0]


def spatial_profiles(t: np.ndarray, heights: np.ndarray, speed: np.ndarray, dx: float = 0.02,
                     min_speed_mps: float = 0.5) -> list[SpatialProfile]:
    """Profiles of several wheels ``heights`` (n, wheels), sampled uniformly in time, on one
    distance axis."""
    t = np.asarray(t, float)
    heights = np.asarray(heights, float)
    speed = np.asarray(speed, float)
    d = distance(t, speed)
    n = int(np.floor(d[-1] / dx)) + 1 if t.size else 0
    x = np.arange(n) * dx
    z = np.full((n, heights.shape[1]), np.nan)
    going = (np.abs(np.nan_to_num(speed)) > min_speed_mps) & np.isfinite(speed)
    if not going.any() or t.size < 4:
        nan = np.full(n, np.nan)
        return [SpatialProfile(x, z[:, j].copy(), nan, nan, dx) for j in range(heights.shape[1])]
    tt = np.interp(x, d[going], t[going])  # time and speed need no height
    vv = np.interp(x, d[going], np.abs(speed)[going])
    # the sample at or before each grid point's time, and whether its neighbours are inside the
    # same moving run (not across a stop or a gap)
    fs = 1.0 / (t[1] - t[0])
    pos = (tt - t[0]) * fs
    i0 = np.clip(np.floor(pos).astype(np.int64), 1, t.size - 3)
    run_id = np.cumsum(np.r_[True, ~going[1:] | ~going[:-1]])
    ok = going[i0 - 1] & going[i0 + 2] & (run_id[i0 - 1] == run_id[i0 + 2]) & (pos >= 1) & (pos < t.size - 2)
    k = np.flatnonzero(ok)
    w = keys_weights(pos[k] - i0[k])  # (m, 4)
    taps = i0[k][:, None] + np.arange(-1, 3)[None, :]
    z[k] = np.einsum("mt,mtw->mw", w, heights[taps])  # NaN taps stay NaN
    return [SpatialProfile(x, z[:, j].copy(), tt, vv, dx) for j in range(heights.shape[1])]
