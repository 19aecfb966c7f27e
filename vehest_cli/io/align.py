"""Alignment of irregular signal streams onto one uniform time grid.

For each stream (times in int64 ns, float64 values):

1. invalid samples (NaN: e.g. a multiplexed signal in another page) are dropped;
2. out-of-order samples are sorted (counted as a repair); equal timestamps are resolved by
   the ``duplicates`` policy (``keep_last``, ``mean``, or ``error``);
3. continuous channels sampled faster than the grid are anti-alias filtered first: the
   stream is interpolated onto a uniform grid at its own rate and low-passed with a
   zero-phase 4th-order Butterworth at 0.4 x the target rate (``sosfiltfilt``), each
   contiguous run separately so a filter never crosses a gap;
4. continuous channels are then linearly interpolated at the grid times; discrete ones
   (gear, brake, clutch, value-table signals) hold the last value;
5. grid points farther than ``max_gap_s`` from data on either side, or outside the
   stream's time span, are NaN: gaps are never bridged silently.

Per-stream statistics (source rate, sample count, gaps) go into the TripTable metadata.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal as sps

from ..errors import TimestampError


@dataclass
class Stream:
    name: str
    t_ns: np.ndarray
    values: np.ndarray
    kind: str = "continuous"  # or "discrete"
    source: str = ""
    unit: str = ""


def clean_stream(s: Stream, duplicates: str = "keep_last") -> tuple[np.ndarray, np.ndarray, dict]:
    """Steps 1-2: drop NaN, sort, resolve duplicated timestamps.  Returns ``(t_ns, v, repairs)``."""
    ok = ~np.isnan(s.values)
    t, v = s.t_ns[ok], s.values[ok]
    repairs = {"nan_dropped": int((~ok).sum()), "sorted": 0, "duplicates": 0}
    if t.size > 1 and np.any(np.diff(t) < 0):
        order = np.argsort(t, kind="stable")
        repairs["sorted"] = int(np.sum(np.diff(t) < 0))
        t, v = t[order], v[order]
    if t.size > 1:
        dup = np.r_[np.diff(t) == 0, False]
        n_dup = int(dup.sum())
        if n_dup:
            repairs["duplicates"] = n_dup
            if duplicates == "error":
                at = int(t[np.flatnonzero(dup)[0]])
                raise TimestampError(
                    f"{s.name}: {n_dup} duplicated timestamps (first at {at} ns); set "
                    "resample.duplicates to keep_last or mean to repair")
            starts = np.flatnonzero(np.r_[True, ~dup[:-1]])
            if duplicates == "mean":
                sums = np.add.reduceat(v, starts)
                counts = np.diff(np.r_[starts, v.size])
                v = sums / counts
            else:
                ends = np.r_[starts[1:], t.size] - 1
                v = v[ends]
            t = t[starts]
    return t, v, repairs


def source_rate_hz(t_ns: np.ndarray) -> float:
    if t_ns.size < 2:
        return 0.0
    dt = np.median(np.diff(t_ns))
    return float(1e9 / dt) if dt > 0 else 0.0


def _antialias(t: np.ndarray, v: np.ndarray, src_hz: float, target_hz: float, gap_ns: int):
    """Low-pass each contiguous run on a uniform grid at its own rate; return (t, v) samples."""
    step = int(round(1e9 / src_hz))
    sos = sps.butter(4, 0.4 * target_hz, fs=src_hz, output="sos")
    breaks = np.flatnonzero(np.diff(t) > gap_ns) + 1
    out_t, out_v = [], []
    for a, b in zip(np.r_[0, breaks], np.r_[breaks, t.size]):
        tt, vv = t[a:b], v[a:b]
        n = int((tt[-1] - tt[0]) // step) + 1
        if n < 27:  # too short to filter (sosfiltfilt pad length); keep as is
            out_t.append(tt)
            out_v.append(vv)
            continue
        grid = tt[0] + step * np.arange(n, dtype=np.int64)
        u = np.interp((grid - tt[0]).astype(np.float64), (tt - tt[0]).astype(np.float64), vv)
        out_t.append(grid)
        out_v.append(sps.sosfiltfilt(sos, u))
    return np.concatenate(out_t), np.concatenate(out_v)


def resample_stream(t: np.ndarray, v: np.ndarray, grid_ns: np.ndarray, kind: str, target_hz: float,
                    max_gap_s: float) -> tuple[np.ndarray, dict]:
    """Steps 3-5 for one cleaned stream: values at ``grid_ns`` and gap statistics."""
    out = np.full(grid_ns.size, np.nan)
    gap_ns = int(max_gap_s * 1e9)
    stats = {"samples": int(t.size), "rate_hz": source_rate_hz(t), "gaps": 0, "gap_s": 0.0, "longest_gap_s": 0.0}
    if t.size == 0:
        return out, stats
    dts = np.diff(t)
    big = dts > gap_ns
    stats["gaps"] = int(big.sum())
    stats["gap_s"] = float(dts[big].sum() / 1e9) if big.any() else 0.0
    stats["longest_gap_s"] = float(dts.max() / 1e9) if dts.size else 0.0
    src = stats["rate_hz"]
    tf, vf = t, v
    if kind == "continuous" and src > 1.25 * target_hz:
        tf, vf = _antialias(t, v, src, target_hz, gap_ns)
    inside = (grid_ns >= t[0]) & (grid_ns <= t[-1])
    g = grid_ns[inside]
    # gap test on the original samples: the interval holding each grid point
    j = np.clip(np.searchsorted(t, g, side="right") - 1, 0, t.size - 1)
    nxt = np.minimum(j + 1, t.size - 1)
    ok = (t[nxt] - t[j] <= gap_ns) | (g == t[j])
    if kind == "continuous":
        base = tf[0]
        vals = np.interp((g - base).astype(np.float64), (tf - base).astype(np.float64), vf)
    else:
        vals = v[j]
    vals = np.where(ok, vals, np.nan)
    out[inside] = vals
    return out, stats


def make_grid(starts_ns: list[int], ends_ns: list[int], rate_hz: float) -> tuple[int, np.ndarray]:
    """Uniform grid (int64 ns) covering all streams; returns ``(t0_ns, grid_ns)``."""
    step = 1e9 / rate_hz
    t0 = min(starts_ns)
    t1 = max(ends_ns)
    n = int(np.floor((t1 - t0) / step)) + 1
    return t0, t0 + np.round(np.arange(n) * step).astype(np.int64)


def align(streams: list[Stream], rate_hz: float, max_gap_s: float, duplicates: str = "keep_last"):
    """Align ``streams`` onto one grid. Returns ``(t0_ns, grid_ns, columns, stats)``."""
    cleaned = []
    for s in streams:
        t, v, repairs = clean_stream(s, duplicates)
        cleaned.append((s, t, v, repairs))
    spans = [(t[0], t[-1]) for _, t, _, _ in cleaned if t.size]
    if not spans:
        raise TimestampError("no samples to align: every mapped channel is empty")
    t0, grid = make_grid([a for a, _ in spans], [b for _, b in spans], rate_hz)
    columns, stats = {}, {}
    for s, t, v, repairs in cleaned:
        col, st = resample_stream(t, v, grid, s.kind, rate_hz, max_gap_s)
        st.update(repairs)
        st.update({"source": s.source, "unit": s.unit, "kind": s.kind})
        columns[s.name] = col
        stats[s.name] = st
    return t0, grid, columns, stats
