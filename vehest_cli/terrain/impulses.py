"""Impulse detection and removal on the spatial profile (Ward and Iagnemma, section 3.3;
ALGORITHMS.md section 6.3): potholes, rail crossings, speed bumps.

A moving standard deviation over ``short_m`` (1 m) is compared with its own moving average
over ``long_m`` (16 m); where it exceeds ``threshold`` (3) times that average there is an
impulse, grown by ``grow_m`` (0.2 m) on each side.  Removal cuts the impulses out and shifts
each following piece so the profile stays continuous.  Every impulse is an event with its
distance, time, length and severity (peak-to-peak height and the std ratio).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dsp.runs import true_runs


@dataclass
class Impulse:
    x_start_m: float
    x_end_m: float
    t_start: float
    t_end: float
    peak_to_peak_m: float
    ratio: float  # short-window std over the long-window average, at its peak

    def as_dict(self) -> dict:
        return {k: round(float(v), 4) for k, v in self.__dict__.items()}


def _odd(n: int) -> int:
    """The centred window of about ``n`` samples: ``n`` rounded up to odd."""
    return 2 * (n // 2) + 1


def _moving_mean(x: np.ndarray, n: int, ok: np.ndarray | None = None,
                 count: np.ndarray | None = None) -> np.ndarray:
    """Centred moving mean over ``n`` samples ignoring NaN (NaN where the window is empty);
    ``ok``, ``count``: ``x``'s finite mask and its moving count, when already known."""
    from scipy.ndimage import uniform_filter1d

    size = _odd(n)
    if ok is None:
        ok = np.isfinite(x)
    if count is None:
        count = uniform_filter1d(ok.astype(float), size, mode="constant")
    total = uniform_filter1d(np.where(ok, x, 0.0), size, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0.5 / size, total / count, np.nan)


BLOCK = 65_536  # profile samples per block: half a megabyte a pass, inside this machine's 1 MB L2


def detect(z: np.ndarray, dx: float, short_m: float = 1.0, long_m: float = 16.0, threshold: float = 3.0,
           grow_m: float = 0.2, block: int = BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """(impulse mask, short-over-long ratio) per profile sample.

    Worked in blocks of ``block`` samples, each with the ``halo`` its windows reach on both
    sides, so every pass stays in cache (a 17 km trip's 850,000 samples are 6.8 MB an array; 1.6x
    faster than one pass over the whole in the terrain chain).  The same as one block over the whole profile but for
    the running sums' rounding (``tests/test_terrain_chain.py``)."""
    ns = max(3, int(round(short_m / dx)))
    nl = max(ns, int(round(long_m / dx)))
    g = int(round(grow_m / dx))
    halo = _odd(ns) // 2 + _odd(nl) // 2 + g + 1
    n = z.size
    if n <= block + 2 * halo:
        return _detect(z, ns, nl, threshold, g)
    hit, ratio = np.empty(n, bool), np.empty(n)
    for a in range(0, n, block):
        b = min(n, a + block)
        lo, hi = max(0, a - halo), min(n, b + halo)
        h, r = _detect(z[lo:hi], ns, nl, threshold, g)
        hit[a:b], ratio[a:b] = h[a - lo:b - lo], r[a - lo:b - lo]
    return hit, ratio


def _detect(z: np.ndarray, ns: int, nl: int, threshold: float, g: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`detect` on one block: windows of ``ns`` and ``nl`` samples, growth ``g``."""
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    ok = np.isfinite(z)
    count = uniform_filter1d(ok.astype(float), _odd(ns), mode="constant")  # z and z^2 share it
    m1 = _moving_mean(z, ns, ok, count)
    m2 = _moving_mean(z * z, ns, ok, count)
    sd = np.sqrt(np.maximum(m2 - m1 * m1, 0.0))
    ref = _moving_mean(sd, nl)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = sd / ref
    hit = np.nan_to_num(ratio) > threshold
    if g and hit.any():  # grown by g samples each side: any hit within the window
        hit = maximum_filter1d(hit.view(np.uint8), 2 * g + 1, mode="constant", cval=0).view(bool)
    return hit, ratio


def events(mask: np.ndarray, z: np.ndarray, ratio: np.ndarray, x: np.ndarray, t: np.ndarray,
           merge_m: float = 2.0) -> list[Impulse]:
    """One event per impulse; stretches closer than ``merge_m`` are one event (a speed bump's
    two edges)."""
    m = mask.copy()
    if merge_m > 0 and m.any() and x.size > 1:
        gap = int(round(merge_m / (x[1] - x[0])))
        r = true_runs(m)
        for b, a in zip(r[:-1, 1], r[1:, 0]):  # end of one stretch, start of the next
            if a - b <= gap:
                m[b:a] = True
    out = []
    for a, b in true_runs(m):
        seg = z[a:b]
        ptp = float(np.nanmax(seg) - np.nanmin(seg)) if np.isfinite(seg).any() else float("nan")
        out.append(Impulse(float(x[a]), float(x[b - 1]), float(t[a]), float(t[b - 1]), ptp,
                           float(np.nanmax(ratio[a:b]))))
    return out


def remove(z: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(stitched profile, index of each kept sample in the input): masked samples cut out, each
    following piece shifted to start where the previous one ended."""
    keep = np.flatnonzero(~mask)
    out = z[keep].copy()
    if keep.size < 2:
        return out, keep
    jump = np.flatnonzero(np.diff(keep) > 1)  # out[j] | out[j + 1] straddle a cut
    step = np.zeros(out.size)
    step[jump + 1] = np.nan_to_num(out[jump] - out[jump + 1])  # earlier shifts move both alike
    return out + np.cumsum(step), keep
