"""Time to distance: the road profile resampled at constant spatial spacing (Ward and
Iagnemma, section 3; ALGORITHMS.md section 6.2).

Distance ``x(t) = int |V| dt`` (trapezoid); samples taken below ``min_speed_mps`` are dropped
(a stop collapses to a point instead of a stretch of repeated road); each moving, gap-free run
is interpolated by a cubic spline onto the grid ``x_k = k dx`` (default 0.02 m).  Grid points
no run covers are NaN.  The time and speed at every grid point come along, so segments and
impulses can be reported in both.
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


def spatial_profile(t: np.ndarray, height: np.ndarray, speed: np.ndarray, dx: float = 0.02,
                    min_speed_mps: float = 0.5) -> SpatialProfile:
    from scipy.interpolate import CubicSpline

    t = np.asarray(t, float)
    d = distance(t, speed)
    moving = (np.abs(np.nan_to_num(speed)) > min_speed_mps) & np.isfinite(height) & np.isfinite(speed)
    n = int(np.floor(d[-1] / dx)) + 1 if t.size else 0
    x = np.arange(n) * dx
    z = np.full(n, np.nan)
    edges = np.flatnonzero(np.diff(np.r_[False, moving, False].astype(np.int8)))
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a < 4:
            continue
        k0, k1 = int(np.ceil(d[a] / dx)), int(np.floor(d[b - 1] / dx)) + 1
        if k1 <= k0:
            continue
        dd = d[a:b]
        keep = np.r_[True, np.diff(dd) > 1e-9]  # strictly increasing for the spline
        z[k0:k1] = CubicSpline(dd[keep], np.asarray(height, float)[a:b][keep])(x[k0:k1])
    going = (np.abs(np.nan_to_num(speed)) > min_speed_mps) & np.isfinite(speed)  # time and speed need no height
    tt = np.interp(x, d[going], t[going]) if going.any() else np.full(n, np.nan)
    vv = np.interp(x, d[going], np.abs(np.asarray(speed, float))[going]) if going.any() else np.full(n, np.nan)
    return SpatialProfile(x, z, tt, vv, dx)
