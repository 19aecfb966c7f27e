"""What the interactive report plots of the raw trip: each channel's envelope per time bin
(``signals.csv``) and the accelerometers' power spectra (``spectra.csv``).  Numerical only.

A one-hour trip at 500 Hz is 1.8 million samples a channel, more than a browser plots
smoothly; the page gets at most ``MAX_BINS`` bins a channel, each with its mean, minimum and
maximum, so a peak between two plotted points is never hidden (the band is the min-max
envelope, the line the mean).  Bins are ``ceil(duration / MAX_BINS)`` grid steps wide, so a
short trip keeps every sample.

The spectra are Welch's averaged periodogram (scipy.signal.welch, Hann window, 50 % overlap)
over each gap-free run of the channel long enough for one segment, the runs' PSDs averaged
weighted by their segment counts: a gap is never bridged.
"""

from __future__ import annotations

import math

import numpy as np

MAX_BINS = 4000
# channels the page shows when the trip has them (canonical names: units in channels.py)
SIGNALS = ("speed", "wheel_torque", "engine_torque", "accel_x", "accel_z_body", "accel_z_fl", "accel_z_fr",
           "accel_z_rl", "accel_z_rr", "pitch_rate", "roll_rate", "steering_angle")
SPECTRUM_CHANNELS = ("accel_z_body", "accel_z_fl", "accel_z_fr", "accel_z_rl", "accel_z_rr")
SEGMENT = 2048  # Welch segment (samples): 0.24 Hz resolution at 500 Hz
STATS = ("mean", "min", "max")


def bin_edges(t0_s: float, t1_s: float, step_s: float, max_bins: int = MAX_BINS) -> tuple[np.ndarray, float]:
    """Edges of at most ``max_bins`` bins, each a whole number of grid steps wide, covering the
    grid samples ``t0, t0 + step, ..., t1`` with each sample half a step inside its bin (one
    sample a bin gives bin centres on the samples)."""
    n_samples = max(1, int(round((t1_s - t0_s) / step_s)) + 1)
    per = max(1, math.ceil(n_samples / max_bins))
    width = per * step_s
    n = math.ceil(n_samples / per)
    return t0_s - 0.5 * step_s + width * np.arange(n + 1), width


def envelope(t: np.ndarray, x: np.ndarray, edges: np.ndarray) -> dict[str, np.ndarray]:
    """Mean, min and max of the finite ``x`` in each bin ``[edges[i], edges[i+1])`` (``t``
    ascending); NaN where a bin has no finite sample."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    n = edges.size - 1
    out = {s: np.full(n, np.nan) for s in STATS}
    ok = np.isfinite(x) & np.isfinite(t)
    t, x = t[ok], x[ok]
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n - 1)
    if idx.size == 0:
        return out
    count = np.bincount(idx, minlength=n)
    total = np.bincount(idx, weights=x, minlength=n)
    has = count > 0
    out["mean"][has] = total[has] / count[has]
    starts = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])  # idx is ascending: one run per bin
    bins = idx[starts]
    out["min"][bins] = np.minimum.reduceat(x, starts)
    out["max"][bins] = np.maximum.reduceat(x, starts)
    return out


def timeline(cols: dict, extra: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
             max_bins: int = MAX_BINS) -> dict[str, np.ndarray]:
    """``{"t_s": bin centres, "<name>_mean" / "_min" / "_max": ...}`` for every channel of
    ``SIGNALS`` in ``cols`` (on its time grid ``cols["t"]``) and every ``extra`` series
    (``name -> (t, values)``, e.g. the longitudinal step's grade, on their own times)."""
    t = np.asarray(cols.get("t", ()), float)
    if t.size < 2:
        return {}
    step = float(np.median(np.diff(t[: min(t.size, 1000)])))
    if not math.isfinite(step) or step <= 0:
        return {}
    edges, _ = bin_edges(float(t[0]), float(t[-1]), step, max_bins)
    out = {"t_s": 0.5 * (edges[:-1] + edges[1:])}
    series = [(name, t, cols[name]) for name in SIGNALS if name in cols]
    series += [(name, np.asarray(ts, float), xs) for name, (ts, xs) in (extra or {}).items()]
    width = edges[1] - edges[0]
    for name, ts, xs in series:
        if ts.size > 1 and np.median(np.diff(ts[: min(ts.size, 1000)])) > width:
            # slower than the bins (the longitudinal step's 10 Hz grade on 0.02 s bins): sampled at
            # the bin centres, NaN stays NaN, so the line is not broken into dots by empty bins
            v = np.interp(out["t_s"], ts, np.asarray(xs, float), left=np.nan, right=np.nan)
            env = {s: v for s in STATS}
        else:
            env = envelope(ts, xs, edges)
        if not np.isfinite(env["mean"]).any():
            continue
        for s in STATS:
            out[f"{name}_{s}"] = env[s]
    return out


def finite_runs(x: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of finite samples at least ``min_len`` long."""
    ok = np.isfinite(np.asarray(x, float))
    d = np.diff(np.r_[0, ok.astype(np.int8), 0])
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops) if b - a >= min_len]


def spectra(cols: dict, rate_hz: float, channels=SPECTRUM_CHANNELS, segment: int = SEGMENT
            ) -> dict[str, np.ndarray]:
    """``{"f_hz": ..., "<channel>_psd": (units^2 / Hz)}`` for each of ``channels`` with at
    least one gap-free run of ``segment`` samples (fewer samples: a shorter segment, down to
    256); ``{}`` when none has."""
    from scipy.signal import welch

    out: dict[str, np.ndarray] = {}
    if not rate_hz or rate_hz <= 0:
        return out
    present = [c for c in channels if c in cols]
    if not present:
        return out
    n = min(segment, max(np.asarray(cols[c]).size for c in present))
    n = 1 << int(math.floor(math.log2(max(n, 1))))
    if n < 256:
        return out
    for c in present:
        x = np.asarray(cols[c], float)
        acc, weight, f = None, 0, None
        for a, b in finite_runs(x, n):
            f, p = welch(x[a:b], fs=rate_hz, nperseg=n, detrend="constant")
            w = 1 + (b - a - n) // (n // 2)  # the run's segment count
            acc = p * w if acc is None else acc + p * w
            weight += w
        if acc is not None:
            out.setdefault("f_hz", f)
            out[f"{c}_psd"] = acc / weight
    return out
