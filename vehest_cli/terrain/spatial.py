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

BLOCK = 32_768  # grid points resampled together: their weights and taps fit in the L2 cache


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


def keys_weights(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cubic-convolution weights of the taps at offsets -1, 0, 1, 2 for fractions ``u`` in [0, 1)
    (Keys 1981, a = -0.5: ``w(-1) = a (u^3 - 2u^2 + u)``, ``w(0) = (a+2) u^3 - (a+3) u^2 + 1``,
    ``w(1) = -(a+2) u^3 + (2a+3) u^2 - a u``, ``w(2) = -a (u^3 - u^2)``)."""
    um1 = u - 1.0
    t = u * um1  # the same polynomials factored: fewer passes over the arrays
    w0 = -0.5 * um1 * t
    w3 = 0.5 * u * t
    w1 = u * u * (1.5 * u - 2.5) + 1.0
    return w0, w1, 1.0 - w0 - w1 - w3, w3  # the four sum to one


def spatial_profile(t: np.ndarray, height: np.ndarray, speed: np.ndarray, dx: float = 0.02,
                    min_speed_mps: float = 0.5) -> SpatialProfile:
    """One wheel's profile; see :func:`spatial_profiles` for several wheels at once."""
    return spatial_profiles(t, np.asarray(height, float)[:, None], speed, dx, min_speed_mps)[0]


def spatial_profiles(t: np.ndarray, heights: np.ndarray, speed: np.ndarray, dx: float = 0.02,
                     min_speed_mps: float = 0.5, mapper=None) -> list[SpatialProfile]:
    """Profiles of several wheels ``heights`` (n, wheels), sampled uniformly in time, on one
    distance axis (``mapper``: a ``map`` to resample the blocks of grid points with, e.g. a thread pool's)."""
    t = np.asarray(t, float)
    heights = np.asarray(heights, float)
    speed = np.asarray(speed, float)
    d = distance(t, speed)
    n = int(np.floor(d[-1] / dx)) + 1 if t.size else 0
    x = np.arange(n) * dx
    z = np.full((n, heights.shape[1]), np.nan, order="F")  # a wheel per contiguous column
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
    cols = [np.ascontiguousarray(heights[:, j]) for j in range(heights.shape[1])]

    # block by block (the weights and each wheel's taps stay in cache; 1.5x faster than whole
    # arrays on a 17 km trip), wheel by wheel and tap by tap, each a 1-D take: a (m, taps,
    # wheels) gather and einsum made a 16-wide temporary and took 2.5x as long; NaN taps stay NaN
    def block(a: int) -> None:
        kb = k[a:a + BLOCK]
        i0k = i0[kb]
        w = keys_weights(pos[kb] - i0k)
        tmp = np.empty(kb.size)
        for j, h in enumerate(cols):
            zj = w[0] * h.take(i0k - 1)
            for tap in (0, 1, 2):
                zj += np.multiply(w[tap + 1], h.take(i0k + tap), out=tmp)
            z[kb, j] = zj

    (mapper or (lambda fn, items: [fn(i) for i in items]))(block, range(0, k.size, BLOCK))
    return [SpatialProfile(x, z[:, j], tt, vv, dx) for j in range(heights.shape[1])]
